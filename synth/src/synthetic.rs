//! `write_synthetic_bundle`: procedural scenes, planned episodes (start and goal in different
//! rooms, shortest path, greedy follower), generated instructions, and rendered replays.

use std::path::Path;

use cofls_bundle::meta::{BundleMeta, Dataset, Source};
use cofls_bundle::BundleLayout;
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::error::SynthError;
use crate::follower::{self, Follow, Motion};
use crate::language::{self, Instruction, PathFacts};
use crate::output;
use crate::path::{self, NavGrid};
use crate::pose::{quat_from_yaw, Pose};
use crate::render::Camera;
use crate::rng::{KeyedRng, Purpose};
use crate::scene::{ObjectKind, Scene};
use crate::{floorplan, walk, SynthOptions, SynthReport};

/// Episode length bounds in frames (= actions), as in R2R-CE's typical episodes.
pub(crate) const MIN_FRAMES: usize = 40;
pub(crate) const MAX_FRAMES: usize = 80;
/// Cost-weighted shortest-path distance bounds for goals, metres.
const GOAL_MIN_M: f64 = 5.0;
const GOAL_MAX_M: f64 = 16.0;
/// Start and goal cells keep this clearance, so episodes do not begin against a wall.
const ENDPOINT_CLEARANCE_M: f32 = 0.35;
const ATTEMPTS: u64 = 40;
const GOALS_PER_START: usize = 3;
/// Spacing of reference-path points, like R2R viewpoints.
const REFERENCE_SPACING_M: f64 = 2.0;
/// VLN-CE success radius written into every goal.
const GOAL_RADIUS_M: f64 = 3.0;
/// R2R-CE pads instruction token lists to this length.
const TOKEN_LEN: usize = 200;

/// A scene with what planning and rendering need.
pub(crate) struct SceneCtx {
    pub scene: Scene,
    pub walkable: Vec<bool>,
    pub clearance_m: Vec<f32>,
    /// Allow-list furniture: (category, region name, centre XZ).
    pub furniture: Vec<(String, String, [f64; 2])>,
}

impl SceneCtx {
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
                let region = scene
                    .region(o.region)
                    .map(|r| r.category.clone())
                    .unwrap_or_default();
                (
                    o.category.clone(),
                    region,
                    [s.aabb.center[0], s.aabb.center[2]],
                )
            })
            .collect();
        Self {
            scene,
            walkable,
            clearance_m,
            furniture,
        }
    }

    pub(crate) fn nav(&self) -> NavGrid<'_> {
        NavGrid {
            grid: &self.scene.grid,
            walkable: &self.walkable,
            clearance_m: &self.clearance_m,
        }
    }

    pub(crate) fn walkable_at(&self, x: f64, z: f64) -> bool {
        self.scene
            .grid
            .idx_at(x, z)
            .is_some_and(|k| self.walkable[k])
    }
}

/// One planned synthetic episode.
pub(crate) struct Planned {
    pub scene: usize,
    pub path: Vec<[f64; 2]>,
    pub geodesic_m: f64,
    pub start_yaw_rad: f64,
    pub follow: Follow,
    pub reference: Vec<[f64; 2]>,
    pub instructions: [Instruction; 3],
    pub own: usize,
    pub viewpoints: Vec<String>,
}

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

pub(crate) fn scene_name(index: usize) -> String {
    format!("synth_{index:03}")
}

pub(crate) fn scene_id(name: &str) -> String {
    format!("synth/{name}/{name}.glb")
}

fn check_options(opts: &SynthOptions) -> Result<(), SynthError> {
    if opts.scenes == 0 || opts.scenes > 999 {
        return Err(SynthError::Options(format!(
            "scenes must be in 1..=999, got {}",
            opts.scenes
        )));
    }
    if !(16..=2048).contains(&opts.image_size) {
        return Err(SynthError::Options(format!(
            "image_size must be in 16..=2048, got {}",
            opts.image_size
        )));
    }
    if opts.split.is_empty() || opts.split.contains(['/', '\\']) || opts.split.starts_with('.') {
        return Err(SynthError::Options(format!(
            "split {:?} is not a plain file-name part",
            opts.split
        )));
    }
    Ok(())
}

/// Candidate endpoint cells per region: walkable with comfortable clearance.
fn endpoint_cells(ctx: &SceneCtx) -> Vec<(u16, Vec<usize>)> {
    let g = &ctx.scene.grid;
    ctx.scene
        .regions
        .iter()
        .map(|r| {
            let cells = (0..g.len())
                .filter(|&k| {
                    ctx.walkable[k]
                        && ctx.clearance_m[k] >= ENDPOINT_CLEARANCE_M
                        && g.cells[k].region == r.id
                })
                .collect();
            (r.id, cells)
        })
        .filter(|(_, c): &(u16, Vec<usize>)| !c.is_empty())
        .collect()
}

/// A start/goal pair's path and follower run, if the follower reaches the goal.
fn try_pair(
    ctx: &SceneCtx,
    cells: &[usize],
    start_yaw_rad: f64,
    motion: &Motion,
) -> Option<(Vec<[f64; 2]>, Follow)> {
    let nav = ctx.nav();
    let waypoints = path::smooth(&nav, cells);
    let follow = follower::follow(&waypoints, start_yaw_rad, motion, &|x, z| {
        ctx.walkable_at(x, z)
    })?;
    Some((waypoints, follow))
}

/// Plans episode `k` of scene `scene_index`: random start in one room, random goal in another
/// at a moderate distance, retried until the episode has MIN_FRAMES..=MAX_FRAMES frames (else
/// the attempt closest to that range).
fn plan_route(
    ctx: &SceneCtx,
    endpoints: &[(u16, Vec<usize>)],
    seed: u64,
    scene_index: usize,
    k: usize,
    motion: &Motion,
) -> Result<(Vec<[f64; 2]>, Follow, f64), String> {
    let nav = ctx.nav();
    let mut best: Option<(usize, Vec<[f64; 2]>, Follow, f64)> = None;
    for attempt in 0..ATTEMPTS {
        let mut rng =
            KeyedRng::new(seed, scene_index as u64, k as u64, Purpose::StartGoal).child(attempt);
        let Some((start_region, starts)) = rng.pick(endpoints) else {
            break;
        };
        let Some(&start) = rng.pick(starts) else {
            continue;
        };
        let (dist, pred) = path::dijkstra(&nav, start);
        let goals: Vec<usize> = endpoints
            .iter()
            .filter(|(r, _)| r != start_region)
            .flat_map(|(_, c)| c.iter().copied())
            .filter(|&c| (GOAL_MIN_M..=GOAL_MAX_M).contains(&dist[c]))
            .collect();
        for _ in 0..GOALS_PER_START {
            let Some(&goal) = rng.pick(&goals) else { break };
            let cells = path::extract(&pred, &dist, goal);
            let yaw = rng.range_f64(-std::f64::consts::PI, std::f64::consts::PI);
            let Some((waypoints, follow)) = try_pair(ctx, &cells, yaw, motion) else {
                continue;
            };
            let frames = follow.actions.len();
            let miss = MIN_FRAMES.saturating_sub(frames) + frames.saturating_sub(MAX_FRAMES);
            if miss == 0 {
                return Ok((waypoints, follow, yaw));
            }
            if best.as_ref().is_none_or(|b| miss < b.0) {
                best = Some((miss, waypoints, follow, yaw));
            }
        }
    }
    best.map(|(_, w, f, y)| (w, f, y)).ok_or_else(|| {
        "no start and goal in different rooms are connected at a suitable distance".to_string()
    })
}

fn viewpoint_ids(seed: u64, scene_index: usize, k: usize, n: usize) -> Vec<String> {
    let mut rng = KeyedRng::new(seed, scene_index as u64, k as u64, Purpose::Viewpoints);
    (0..n)
        .map(|_| format!("{:016x}{:016x}", rng.next_u64(), rng.next_u64()))
        .collect()
}

fn plan_episode(
    ctx: &SceneCtx,
    endpoints: &[(u16, Vec<usize>)],
    seed: u64,
    scene_index: usize,
    k: usize,
    motion: &Motion,
) -> Result<Planned, String> {
    let (path, follow, start_yaw_rad) = plan_route(ctx, endpoints, seed, scene_index, k, motion)?;
    let geodesic_m = path::polyline_length(&path);
    let n = ((geodesic_m / REFERENCE_SPACING_M).round() as usize + 1).max(2);
    let reference = path::resample(&path, n);
    let ref_s: Vec<f64> = (0..n)
        .map(|i| geodesic_m * i as f64 / (n - 1) as f64)
        .collect();
    let ref_regions: Vec<String> = reference
        .iter()
        .map(|p| {
            ctx.scene
                .region(ctx.scene.region_at(p[0], p[1]))
                .map(|r| r.category.clone())
                .unwrap_or_default()
        })
        .collect();
    let facts = PathFacts {
        path: &path,
        ref_s: &ref_s,
        ref_regions: &ref_regions,
        furniture: &ctx.furniture,
    };
    let mut rng = KeyedRng::new(seed, scene_index as u64, k as u64, Purpose::Language);
    let (instructions, own) = language::annotate(&facts, &mut rng);
    let viewpoints = viewpoint_ids(seed, scene_index, k, n);
    Ok(Planned {
        scene: scene_index,
        path,
        geodesic_m,
        start_yaw_rad,
        follow,
        reference,
        instructions,
        own,
        viewpoints,
    })
}

/// How many episodes each scene gets: an even split, the first scenes taking the remainder.
fn episodes_per_scene(total: usize, scenes: usize) -> Vec<usize> {
    (0..scenes)
        .map(|s| total / scenes + usize::from(s < total % scenes))
        .collect()
}

fn xyz(p: [f64; 2], y: f64) -> [f64; 3] {
    [p[0], y, p[1]]
}

/// An episode's id in the JSON: an int for R2R, a string for RxR (as in the real datasets).
fn json_id(dataset: Dataset, n: usize) -> Value {
    match dataset {
        Dataset::R2r => json!(n),
        Dataset::Rxr => json!(n.to_string()),
    }
}

fn trajectory_id(n: usize) -> usize {
    10_000 + n
}

fn instruction_id(n: usize) -> usize {
    50_000 + n
}

fn episode_json(p: &Planned, n: usize, scene: &Scene, dataset: Dataset, vocab: &[String]) -> Value {
    let y = scene.floor_y;
    let start = p.follow.locations[0];
    let goal = *p.path.last().unwrap_or(&start);
    let text = p.instructions[p.own].text();
    let instruction = match dataset {
        Dataset::R2r => {
            json!({"instruction_text": text, "instruction_tokens": language::token_ids(&text, vocab, TOKEN_LEN)})
        }
        Dataset::Rxr => {
            json!({"instruction_id": instruction_id(n), "instruction_text": text, "language": "en-US", "annotator_id": 0})
        }
    };
    json!({
        "episode_id": json_id(dataset, n),
        "trajectory_id": trajectory_id(n),
        "scene_id": scene_id(&scene.name),
        "start_position": xyz(start, y),
        "start_rotation": quat_from_yaw(p.start_yaw_rad),
        "info": {"geodesic_distance": p.geodesic_m},
        "goals": [{"position": xyz(goal, y), "radius": GOAL_RADIUS_M}],
        "instruction": instruction,
        "reference_path": p.reference.iter().map(|&q| xyz(q, y)).collect::<Vec<_>>(),
    })
}

fn vocab_json(vocab: &[String]) -> Value {
    let index: serde_json::Map<String, Value> = vocab
        .iter()
        .enumerate()
        .map(|(i, w)| (w.clone(), json!(i)))
        .collect();
    json!({
        "word_list": vocab,
        "word2idx_dict": index,
        "itos": vocab,
        "stoi": index,
        "num_vocab": vocab.len(),
        "UNK_INDEX": 1,
        "PAD_INDEX": 0,
    })
}

fn gt_json(p: &Planned, y: f64) -> Value {
    let forward_steps = p.follow.locations.len() - 1;
    json!({
        "actions": p.follow.actions,
        "locations": p.follow.locations.iter().map(|&q| xyz(q, y)).collect::<Vec<_>>(),
        "forward_steps": forward_steps,
    })
}

/// R2R's heading: clockwise from the scan's +Y seen from above, i.e. the negated Habitat yaw,
/// in [0, 2pi) rounded like the released files.
fn r2r_heading(yaw_rad: f64) -> f64 {
    ((-yaw_rad).rem_euclid(std::f64::consts::TAU) * 1000.0).round() / 1000.0
}

fn fgr2r_json(p: &Planned, n: usize, scene: &Scene) -> Value {
    let tokens: Vec<Vec<Vec<String>>> = p
        .instructions
        .iter()
        .map(|i| i.subs.iter().map(|s| s.tokens.clone()).collect())
        .collect();
    let chunks: Vec<Vec<[usize; 2]>> = p
        .instructions
        .iter()
        .map(|i| i.subs.iter().map(|s| [s.start + 1, s.end + 1]).collect())
        .collect();
    json!({
        "distance": (p.geodesic_m * 100.0).round() / 100.0,
        "scan": scene.name,
        "path_id": trajectory_id(n),
        "path": p.viewpoints,
        "heading": r2r_heading(p.start_yaw_rad),
        "instructions": p.instructions.iter().map(Instruction::text).collect::<Vec<_>>(),
        "new_instructions": language::py_repr_nested(&tokens),
        "chunk_view": chunks,
    })
}

fn landmark_json(p: &Planned, n: usize, scene: &Scene) -> Value {
    let own = &p.instructions[p.own];
    json!({
        "instruction_id": instruction_id(n),
        "path_id": trajectory_id(n),
        "scan": scene.name,
        "path": p.viewpoints,
        "heading": r2r_heading(p.start_yaw_rad),
        "instruction": own.text().trim_end(),
        "sub_instructions": own.subs.iter().map(|s| s.sentence()).collect::<Vec<_>>(),
        "sub_paths": own.subs.iter().map(|s| p.viewpoints[s.start..=s.end].to_vec()).collect::<Vec<_>>(),
    })
}

/// Writes the VLN-CE episode and GT files and the sub-instruction file.
fn write_annotations(
    layout: &BundleLayout,
    opts: &SynthOptions,
    planned: &[(usize, Planned)],
    ctxs: &[SceneCtx],
) -> Result<(), SynthError> {
    let vocab = language::vocabulary();
    let episodes: Vec<Value> = planned
        .iter()
        .map(|(n, p)| episode_json(p, *n, &ctxs[p.scene].scene, opts.dataset, &vocab))
        .collect();
    let root = match opts.dataset {
        Dataset::R2r => json!({"episodes": episodes, "instruction_vocab": vocab_json(&vocab)}),
        Dataset::Rxr => json!({"episodes": episodes}),
    };
    output::write_json_gz(&layout.episodes(&opts.split), &root)?;
    let gt: serde_json::Map<String, Value> = planned
        .iter()
        .map(|(n, p)| (n.to_string(), gt_json(p, ctxs[p.scene].scene.floor_y)))
        .collect();
    output::write_json_gz(&layout.gt(&opts.split), &Value::Object(gt))?;
    let sub: Vec<Value> = planned
        .iter()
        .map(|(n, p)| match opts.dataset {
            Dataset::R2r => fgr2r_json(p, *n, &ctxs[p.scene].scene),
            Dataset::Rxr => landmark_json(p, *n, &ctxs[p.scene].scene),
        })
        .collect();
    output::write_json(&layout.subinstructions(opts.dataset, &opts.split), &sub)
}

pub(crate) fn write(out_dir: &Path, opts: &SynthOptions) -> Result<SynthReport, SynthError> {
    check_options(opts)?;
    let meta = meta_for(opts.dataset, opts.image_size);
    output::prepare_out_dir(out_dir)?;
    let layout = BundleLayout::new(out_dir);
    let ctxs: Vec<SceneCtx> = (0..opts.scenes)
        .into_par_iter()
        .map(|s| {
            let name = scene_name(s);
            let scene = floorplan::generate(
                &name,
                opts.seed,
                s as u64,
                meta.agent.radius_m,
                meta.agent.height_m,
            )
            .map_err(|_| SynthError::TooManyObjects {
                scene: name.clone(),
            })?;
            Ok(SceneCtx::new(scene, &meta))
        })
        .collect::<Result<_, SynthError>>()?;
    let endpoints: Vec<Vec<(u16, Vec<usize>)>> = ctxs.par_iter().map(endpoint_cells).collect();
    let motion = Motion {
        step_m: meta.actions.forward_step_m,
        turn_rad: meta.actions.turn_deg.to_radians(),
        max_actions: 4 * MAX_FRAMES,
    };
    let jobs: Vec<(usize, usize)> = episodes_per_scene(opts.episodes, opts.scenes)
        .into_iter()
        .enumerate()
        .flat_map(|(s, n)| (0..n).map(move |k| (s, k)))
        .collect();
    let results: Vec<Result<Planned, String>> = jobs
        .par_iter()
        .map(|&(s, k)| plan_episode(&ctxs[s], &endpoints[s], opts.seed, s, k, &motion))
        .collect();
    let mut planned = Vec::with_capacity(results.len());
    for (&(s, k), r) in jobs.iter().zip(results) {
        let p = r.map_err(|reason| SynthError::Planning {
            scene: scene_name(s),
            index: k,
            reason,
        })?;
        planned.push((planned.len() + 1, p));
    }

    output::write_meta(&layout, &meta)?;
    write_annotations(&layout, opts, &planned, &ctxs)?;
    for ctx in &ctxs {
        output::write_scene(&layout, &ctx.scene, &ctx.walkable)?;
    }
    let cam = Camera::from_meta(&meta);
    let frames: Vec<usize> = planned
        .par_iter()
        .map(|(n, p)| {
            let scene = &ctxs[p.scene].scene;
            let poses: Vec<Pose> = follower::poses_at(&p.follow, scene.floor_y);
            output::write_replay(
                &layout,
                &opts.split,
                &n.to_string(),
                scene,
                &poses,
                &p.follow.actions,
                &cam,
            )
        })
        .collect::<Result<_, _>>()?;
    let report = SynthReport {
        episodes_written: planned.len(),
        frames_written: frames.iter().sum(),
        scenes_written: ctxs.len(),
        unserved: Vec::new(),
    };
    let generator = json!({
        "mode": "procedural",
        "seed": opts.seed,
        "scenes": opts.scenes,
        "episodes": opts.episodes,
        "split": opts.split,
        "dataset": opts.dataset,
        "image_size": opts.image_size,
    });
    output::write_report(out_dir, &report, generator)?;
    Ok(report)
}
