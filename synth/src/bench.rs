//! The renderer benchmark: frames rendered one after another on the calling thread, from poses
//! that depend only on the options (not on episode planning), so that two renderers can be
//! compared on the same frames.
//!
//! Poses: scene `s` of the procedural generator (one floor, as [`crate::write_synthetic_bundle`]
//! makes it),
//! frame `k` stands on a walkable cell drawn by a stream keyed (seed, s, k), facing a drawn yaw.

use std::time::Instant;

use crate::floorplan;
use crate::pose::Pose;
use crate::prepared::{meta_for, PreparedScene};
use crate::render::{self, Camera};
use crate::rng::{key_of_str, KeyedRng, Purpose};
use crate::{SynthError, SynthOptions};

/// What [`render_benchmark`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderBench {
    pub frames: usize,
    /// Wall time of the rendering alone (scene generation excluded).
    pub seconds: f64,
    /// FNV-1a of the poses (x, y, z, yaw as f64 bits): equal between two runs iff the frames are.
    pub pose_digest: u64,
    /// FNV-1a of every rendered depth and semantic value.
    pub image_digest: u64,
}

/// Renders `frames` frames spread evenly over `opts.scenes` scenes on the calling thread.
pub fn render_benchmark(opts: &SynthOptions, frames: usize) -> Result<RenderBench, SynthError> {
    let meta = meta_for(opts.dataset, opts.image_size);
    let cam = Camera::from_meta(&meta);
    let mut scenes = Vec::with_capacity(opts.scenes);
    for s in 0..opts.scenes {
        let name = format!("synth_{s:03}");
        let scene = floorplan::generate(&name, opts.seed, s as u64, meta.agent.radius_m, meta.agent.height_m, opts.room_scale, 1)
            .map_err(|_| SynthError::TooManyObjects { scene: name.clone() })?;
        scenes.push(PreparedScene::new(scene, &meta));
    }
    let mut poses: Vec<(usize, Pose)> = Vec::with_capacity(frames);
    for k in 0..frames {
        let s = k % scenes.len().max(1);
        let ctx = &scenes[s];
        let nodes: Vec<usize> = (0..ctx.walk.walkable.len()).filter(|&c| ctx.walk.walkable[c]).collect();
        let mut rng = KeyedRng::new(opts.seed, s as u64, k as u64, Purpose::Bench);
        let Some(&node) = rng.pick(&nodes) else { continue };
        let c = ctx.walk.centre(node);
        let yaw = rng.range_f64(-std::f64::consts::PI, std::f64::consts::PI);
        poses.push((s, Pose { position: [c[0], ctx.walk.surface_y(node, c[0], c[1]), c[1]], yaw_rad: yaw }));
    }
    let mut pose_digest = key_of_str("");
    for (_, p) in &poses {
        for v in [p.position[0], p.position[1], p.position[2], p.yaw_rad] {
            pose_digest = fnv_u64(pose_digest, v.to_bits());
        }
    }
    let mut image_digest = key_of_str("");
    // Wall time of the render calls only (not of the digest); only reported, never written
    // into a bundle.
    let mut seconds = 0.0;
    for (s, pose) in &poses {
        let started = Instant::now();
        let frame = render::render(&scenes[*s].render, pose, &cam);
        seconds += started.elapsed().as_secs_f64();
        for (&d, &id) in frame.depth_mm.iter().zip(&frame.semantic) {
            image_digest = fnv_u64(image_digest, u64::from(d) << 16 | u64::from(id));
        }
    }
    Ok(RenderBench { frames: poses.len(), seconds, pose_digest, image_digest })
}

fn fnv_u64(h: u64, v: u64) -> u64 {
    v.to_le_bytes().iter().fold(h, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3))
}
