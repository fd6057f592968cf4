//! What both bundle writers share: the bundle metadata they write and a scene prepared for
//! planning and rendering (walking nodes, furniture positions, the mesh in its BVH).

use cofls_bundle::meta::{BundleMeta, Dataset, Source};

use crate::error::SynthError;
use crate::render::RenderScene;
use crate::scene::{ObjectKind, Scene};
use crate::walk::Walk;

/// A scene with what planning and rendering need.
pub(crate) struct PreparedScene {
    pub scene: Scene,
    pub walk: Walk,
    pub render: RenderScene,
    /// Allow-list furniture: (category, region name, centre XZ).
    pub furniture: Vec<(String, String, [f64; 2])>,
}

impl PreparedScene {
    pub(crate) fn new(scene: Scene, meta: &BundleMeta) -> Self {
        let walk = Walk::new(&scene, meta.agent.radius_m, meta.agent.height_m);
        let render = RenderScene::new(&scene);
        let sem = scene.semantics();
        let furniture = scene
            .objects
            .iter()
            .zip(&sem.objects)
            .filter(|(o, _)| o.kind == ObjectKind::Furniture)
            .map(|(o, s)| {
                let region = scene.region(o.region).map(|r| r.category.clone()).unwrap_or_default();
                (o.category.clone(), region, [s.aabb.center[0], s.aabb.center[2]])
            })
            .collect();
        Self { scene, walk, render, furniture }
    }

    /// Region of a node's cell on its level.
    pub(crate) fn region_of(&self, node: usize) -> u16 {
        let level = self.walk.level_of(node);
        self.scene.grid(level).cells[self.walk.cell_of(node)].region
    }
}

/// `bundle.json`: R2R-CE defaults with the synthetic source and the requested image size; RxR
/// turns by 30 degrees.
pub(crate) fn meta_for(dataset: Dataset, image_size: u32) -> BundleMeta {
    let mut meta = BundleMeta::r2r_default(Source::Synth);
    meta.dataset = dataset;
    meta.sensor.rgb = [image_size, image_size];
    meta.sensor.depth = [image_size, image_size];
    if dataset == Dataset::Rxr {
        meta.actions.turn_deg = 30.0;
    }
    meta
}

/// A split name must be usable as a file-name part.
pub(crate) fn check_split(split: &str) -> Result<(), SynthError> {
    if split.is_empty() || split.contains(['/', '\\']) || split.starts_with('.') {
        return Err(SynthError::Options(format!("split {split:?} is not a plain file-name part")));
    }
    Ok(())
}
