//! `cofls-synth`: writes complete replay bundles (SPEC section 3) with synthetic scenes, in
//! exactly the layout `cofls-bundle` reads, so that the real ingest code paths get exercised.
//!
//! Two entry points:
//! - [`write_synthetic_bundle`]: procedural houses, planned episodes, generated instructions
//!   (FG-R2R format, or Landmark-RxR for [`Dataset::Rxr`]) and rendered replays.
//! - [`write_bundle_from_episodes`]: real VLN-CE episodes (R2R-CE + FG-R2R files, copied
//!   byte-for-byte) replayed through synthetic scenes carved around their ground-truth paths.
//!
//! # Conventions
//! - World frame: Habitat, +Y up, metres. Procedural scenes have their (lower) floor at y = 0,
//!   a second floor 2.8 m above; real-episode scenes have floors at the heights of their
//!   episodes' ground truth. Grid x/z are world X/Z. Poses stand on the walking surface (the
//!   navmesh), so their Y follows floors and stairs.
//! - Yaw about +Y; the agent faces (-sin yaw, 0, -cos yaw) and its right is
//!   (cos yaw, 0, -sin yaw). Rotations are (x, y, z, w) = (0, sin(yaw/2), 0, cos(yaw/2)) and
//!   yaw = 2·atan2(q_y, q_w). TURN_LEFT (2) adds the turn angle (15°, RxR 30°), TURN_RIGHT (3)
//!   subtracts it, MOVE_FORWARD (1) moves 0.25 m forward, STOP (0) ends the episode.
//! - Frames: frame t is observed at the pose *before* action t; a replay has one frame per GT
//!   action, the last action is the only STOP. GT `locations[0]` is the start and one location
//!   is logged after each forward step (len = forward_steps + 1), as in the real files.
//! - Camera: pinhole at the agent foot + (0, camera_height_m = 1.25, 0), the agent's yaw, zero
//!   pitch and roll, HFOV 90°, square pixels, focal f = (W/2)/tan(hfov/2), principal point
//!   (W/2, H/2). Pixel (u, v) (column, row from the top) has the camera-frame ray
//!   ((u+0.5-W/2)/f, -(v+0.5-H/2)/f, -1), camera x right, y up, looking down -z: image column u
//!   grows to the agent's right.
//! - Depth: 16-bit PNG, millimetres, z-depth along the optical axis (not ray length), rounded,
//!   clipped to depth_max_m = 10 m; 0 only where a ray finds no surface.
//! - Semantic: 16-bit PNG of `semantic.json` object ids (0 = none). Every region has its own
//!   floor, wall and ceiling objects, so every pixel maps to a region.
//! - Determinism: all randomness comes from a counter-based generator keyed by (seed, scene,
//!   episode, purpose); rendering runs in parallel but is collected in order; gzip has mtime 0.
//!   The same options give byte-identical bundles on any thread count.
//!
//! # Output directory
//! A missing directory is created and an empty one used. A non-empty directory is accepted only
//! when it holds an earlier synthetic bundle (`bundle.json` + `synth_report.json` and only
//! bundle entries); its bundle entries are deleted first so no stale file survives. Anything
//! else is refused with [`SynthError::OutputNotEmpty`] and left untouched.

use std::path::{Path, PathBuf};

pub use cofls_bundle::meta::Dataset;

mod annotations;
mod bench;
mod bvh;
mod carve;
mod error;
mod floorplan;
mod follower;
mod furnish;
mod grid;
mod language;
mod mesh;
mod output;
mod palette;
mod path;
mod pose;
mod prepared;
mod real;
mod render;
mod rng;
mod scene;
mod synthetic;
mod walk;

pub use bench::{render_benchmark, RenderBench};
pub use error::SynthError;
pub use palette::ALLOWED_OBJECT_CATEGORIES;

/// Options of [`write_synthetic_bundle`].
#[derive(Debug, Clone, PartialEq)]
pub struct SynthOptions {
    /// Number of procedural scenes (1..=999), named `synth_000`, `synth_001`, ...
    pub scenes: usize,
    /// Total number of episodes, spread evenly over the scenes.
    pub episodes: usize,
    pub seed: u64,
    /// Split name used in every file name (default "train").
    pub split: String,
    /// R2R (FG-R2R annotations, int ids, 15° turns) or RxR (Landmark-RxR, string ids, 30°).
    pub dataset: Dataset,
    /// Width and height of every image (default 224).
    pub image_size: u32,
    /// Scale of room sizes (1 = 3-4.8 m rooms; 2 gives open, mostly visible floor, e.g. for
    /// benchmarks).
    pub room_scale: f64,
    /// How many scenes (the last ones) have two floors joined by a stair; every other episode
    /// of such a scene climbs it.
    pub multi_floor_scenes: usize,
}

impl Default for SynthOptions {
    /// Small: 3 scenes (the last with two floors) x 6 episodes of 40-80 frames, about 1000
    /// frames in all.
    fn default() -> Self {
        Self {
            scenes: 3,
            episodes: 18,
            seed: 0,
            split: "train".to_string(),
            dataset: Dataset::R2r,
            image_size: 224,
            room_scale: 1.0,
            multi_floor_scenes: 1,
        }
    }
}

/// Options of [`write_bundle_from_episodes`].
#[derive(Debug, Clone, PartialEq)]
pub struct FromEpisodesOptions {
    /// Searched recursively for exactly `<split>.json.gz`, `<split>_gt.json.gz` and
    /// `FGR2R_<split>.json` (each must occur once).
    pub episodes_dir: PathBuf,
    pub split: String,
    /// Stop after this many episodes are served (None: all). Episodes after that point are
    /// not examined, so they are not listed as unserved either.
    pub limit: Option<usize>,
    /// Keys the carved rooms and furniture.
    pub seed: u64,
}

/// What a bundle run wrote. Also written to `synth_report.json`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SynthReport {
    pub episodes_written: usize,
    pub frames_written: usize,
    pub scenes_written: usize,
    /// Episodes examined but not replayed: (episode id, reason). For a synthetic bundle, an
    /// episode that could not be planned (no start and goal in different rooms at a suitable
    /// distance) appears as `<scene>#<index within the scene>`; normally there are none.
    pub unserved: Vec<(String, String)>,
}

/// Writes a complete synthetic bundle into `out_dir` (see the crate doc for the directory
/// policy and conventions).
pub fn write_synthetic_bundle(out_dir: &Path, opts: &SynthOptions) -> Result<SynthReport, SynthError> {
    synthetic::write(out_dir, opts)
}

/// Writes a bundle that replays real R2R-CE episodes through scenes carved around their
/// ground-truth paths (one scene per scan). The episode, GT and FG-R2R files are copied
/// unchanged; episodes that cannot be served (several floors, unusable ground truth) are listed
/// in the report with their reason.
pub fn write_bundle_from_episodes(out_dir: &Path, opts: &FromEpisodesOptions) -> Result<SynthReport, SynthError> {
    real::write(out_dir, opts)
}
