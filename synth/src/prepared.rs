//! What both bundle writers share: the bundle metadata they write and a scene prepared for
//! planning and rendering (walkable mask, clearance, furniture positions).

use cofls_bundle::meta::{BundleMeta, Dataset, Source};

use crate::error::SynthError;
use crate::path::NavGrid;
use crate::scene::{ObjectKind, Scene};
use crate::walk;

/// A scene with what planning and rendering need.
pub(crate) struct PreparedScene {
    pub scene: Scene,
    pub walkable: Vec<bool>,
    pub clearance_m: Vec<f32>,
    /// Allow-list furniture: (category, region name, centre XZ).
    pub furniture: Vec<(String, String, [f64; 2])>,
}

impl PreparedScene {
    pub(crate) fn new(scene: Scene, meta: &BundleMeta) -> Self {
        let walkable = walk::walkable_mask(&scene.grid, meta.agent.radius_m, meta.agent.height_m);
        let clearance_m = walk::clearance_m(&scene.grid, meta.agent.height_m);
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
        Self { scene, walkable, clearance_m, furniture }
    }

    pub(crate) fn nav(&self) -> NavGrid<'_> {
        NavGrid { grid: &self.scene.grid, walkable: &self.walkable, clearance_m: &self.clearance_m }
    }

    pub(crate) fn walkable_at(&self, x: f64, z: f64) -> bool {
        self.scene.grid.idx_at(x, z).is_some_and(|k| self.walkable[k])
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
