//! `write_synthetic_bundle`: procedural scenes, planned episodes (start and goal in different
//! rooms, shortest path, greedy follower), generated instructions, and rendered replays.

use std::path::Path;

use cofls_bundle::BundleLayout;
use rayon::prelude::*;
use serde_json::json;

use crate::annotations;
use crate::error::SynthError;
use crate::follower::{self, Follow, Motion};
use crate::language::{self, Instruction, PathFacts};
use crate::output;
use crate::path::{self, Route};
use crate::pose::Pose;
use crate::prepared::{check_split, meta_for, PreparedScene};
use crate::render::Camera;
use crate::rng::{KeyedRng, Purpose};
use crate::{floorplan, SynthOptions, SynthReport};

/// Episode length bounds in frames (= actions), as in R2R-CE's typical episodes.
pub(crate) const MIN_FRAMES: usize = 40;
pub(crate) const MAX_FRAMES: usize = 80;
/// Cost-weighted shortest-path distance bounds for goals, metres.
const GOAL_MIN_M: f64 = 5.0;
const GOAL_MAX_M: f64 = 16.0;
/// Goals on another floor may lie farther (the stairs are a detour).
const CROSS_FLOOR_GOAL_MAX_M: f64 = 20.0;
/// Start and goal cells keep this clearance, so episodes do not begin against a wall.
const ENDPOINT_CLEARANCE_M: f32 = 0.35;
const ATTEMPTS: u64 = 40;
const GOALS_PER_START: usize = 3;
/// Spacing of reference-path points, like R2R viewpoints.
const REFERENCE_SPACING_M: f64 = 2.0;

/// One planned synthetic episode.
pub(crate) struct Planned {
    pub scene: usize,
    pub geodesic_m: f64,
    pub start_yaw_rad: f64,
    pub follow: Follow,
    /// The end of the path on the walking surface (Y up).
    pub goal: [f64; 3],
    /// Reference-path points on the walking surface (Y up).
    pub reference: Vec<[f64; 3]>,
    pub instructions: [Instruction; 3],
    pub own: usize,
    pub viewpoints: Vec<String>,
}

pub(crate) fn synth_scene_name(index: usize) -> String {
    format!("synth_{index:03}")
}

fn check_options(opts: &SynthOptions) -> Result<(), SynthError> {
    if opts.scenes == 0 || opts.scenes > 999 {
        return Err(SynthError::Options(format!("scenes must be in 1..=999, got {}", opts.scenes)));
    }
    if !(16..=2048).contains(&opts.image_size) {
        return Err(SynthError::Options(format!("image_size must be in 16..=2048, got {}", opts.image_size)));
    }
    if opts.multi_floor_scenes > opts.scenes {
        return Err(SynthError::Options(format!("multi_floor_scenes ({}) exceeds scenes ({})", opts.multi_floor_scenes, opts.scenes)));
    }
    if !(0.5..=4.0).contains(&opts.room_scale) {
        return Err(SynthError::Options(format!("room_scale must be in 0.5..=4, got {}", opts.room_scale)));
    }
    check_split(&opts.split)
}

/// Candidate endpoint nodes per region (with its level): walkable with comfortable clearance.
fn endpoint_nodes(ctx: &PreparedScene) -> Vec<(u16, usize, Vec<usize>)> {
    let walk = &ctx.walk;
    ctx.scene
        .regions
        .iter()
        .map(|r| {
            let n = walk.cells();
            let nodes = (r.level * n..(r.level + 1) * n)
                .filter(|&k| walk.walkable[k] && walk.clearance_m[k] >= ENDPOINT_CLEARANCE_M && ctx.region_of(k) == r.id)
                .collect();
            (r.id, r.level, nodes)
        })
        .filter(|(_, _, c): &(u16, usize, Vec<usize>)| !c.is_empty())
        .collect()
}

/// A start/goal pair's path and follower run, if the follower reaches the goal.
fn try_pair(ctx: &PreparedScene, nodes: &[usize], start_yaw_rad: f64, motion: &Motion) -> Option<(Route, Follow)> {
    let route = path::smooth(&ctx.walk, nodes);
    let follow = follower::follow(&route.points, *route.nodes.first()?, start_yaw_rad, motion, &ctx.walk)?;
    Some((route, follow))
}

/// A planned route: the node path, its smoothing and the follower's run.
struct Planning {
    nodes: Vec<usize>,
    route: Route,
    follow: Follow,
    yaw: f64,
}

/// Plans episode `k` of scene `scene_index`: random start in one room, random goal in another
/// at a moderate distance, retried until the episode has MIN_FRAMES..=MAX_FRAMES frames (else
/// the attempt closest to that range). In a scene of several floors every other episode
/// starts on the lowest floor and ends on another, so that the stairs are climbed.
fn plan_route(
    ctx: &PreparedScene,
    endpoints: &[(u16, usize, Vec<usize>)],
    seed: u64,
    scene_index: usize,
    k: usize,
    motion: &Motion,
) -> Result<Planning, String> {
    let cross_floor = ctx.scene.levels.len() > 1 && k.is_multiple_of(2);
    let starts: Vec<&(u16, usize, Vec<usize>)> = endpoints.iter().filter(|e| !cross_floor || e.1 == 0).collect();
    let goal_max_m = if cross_floor { CROSS_FLOOR_GOAL_MAX_M } else { GOAL_MAX_M };
    let mut best: Option<(usize, Planning)> = None;
    for attempt in 0..ATTEMPTS {
        let mut rng = KeyedRng::new(seed, scene_index as u64, k as u64, Purpose::StartGoal).child(attempt);
        let Some(&&(start_region, start_level, ref start_nodes)) = rng.pick(&starts) else {
            break;
        };
        let Some(&start) = rng.pick(start_nodes) else {
            continue;
        };
        let (dist, pred) = path::dijkstra(&ctx.walk, start);
        let goals: Vec<usize> = endpoints
            .iter()
            .filter(|(r, level, _)| *r != start_region && (!cross_floor || *level != start_level))
            .flat_map(|(_, _, c)| c.iter().copied())
            .filter(|&c| (GOAL_MIN_M..=goal_max_m).contains(&dist[c]))
            .collect();
        for _ in 0..GOALS_PER_START {
            let Some(&goal) = rng.pick(&goals) else { break };
            let nodes = path::extract(&pred, &dist, goal);
            let yaw = rng.range_f64(-std::f64::consts::PI, std::f64::consts::PI);
            let Some((route, follow)) = try_pair(ctx, &nodes, yaw, motion) else {
                continue;
            };
            let frames = follow.actions.len();
            let miss = MIN_FRAMES.saturating_sub(frames) + frames.saturating_sub(MAX_FRAMES);
            let planning = Planning { nodes, route, follow, yaw };
            if miss == 0 {
                return Ok(planning);
            }
            if best.as_ref().is_none_or(|b| miss < b.0) {
                best = Some((miss, planning));
            }
        }
    }
    best.map(|(_, p)| p).ok_or_else(|| "no start and goal in different rooms are connected at a suitable distance".to_string())
}

/// The node of every point of a polyline along a node path: the nearest node in XZ, searched
/// forward from the previous point's (so a path that passes over itself on another floor
/// keeps to its own part).
fn nodes_along(ctx: &PreparedScene, nodes: &[usize], points: &[[f64; 2]]) -> Vec<usize> {
    let mut from = 0;
    points
        .iter()
        .map(|p| {
            let d = |k: usize| path::dist2(ctx.walk.centre(nodes[k]), *p);
            // Forward while the next node is no farther (a path point lies on the node path's
            // smoothing, so the nearest node comes before the distance grows for long).
            let mut best = from;
            for k in from..nodes.len() {
                if d(k) < d(best) {
                    best = k;
                }
                if d(k) > d(best) + 2.0 {
                    break;
                }
            }
            from = best;
            nodes[best]
        })
        .collect()
}

fn viewpoint_ids(seed: u64, scene_index: usize, k: usize, n: usize) -> Vec<String> {
    let mut rng = KeyedRng::new(seed, scene_index as u64, k as u64, Purpose::Viewpoints);
    (0..n).map(|_| format!("{:016x}{:016x}", rng.next_u64(), rng.next_u64())).collect()
}

fn plan_episode(
    ctx: &PreparedScene,
    endpoints: &[(u16, usize, Vec<usize>)],
    seed: u64,
    scene_index: usize,
    k: usize,
    motion: &Motion,
) -> Result<Planned, String> {
    let Planning { nodes, route, follow, yaw: start_yaw_rad } = plan_route(ctx, endpoints, seed, scene_index, k, motion)?;
    let path = route.points;
    let geodesic_m = path::polyline_length(&path);
    let n = ((geodesic_m / REFERENCE_SPACING_M).round() as usize + 1).max(2);
    let reference_xz = path::resample(&path, n);
    let ref_nodes = nodes_along(ctx, &nodes, &reference_xz);
    let on_surface = |node: usize, p: [f64; 2]| [p[0], ctx.walk.surface_y(node, p[0], p[1]), p[1]];
    let reference: Vec<[f64; 3]> = ref_nodes.iter().zip(&reference_xz).map(|(&node, &p)| on_surface(node, p)).collect();
    let goal_xz = *path.last().unwrap_or(&[0.0, 0.0]);
    let goal = on_surface(*route.nodes.last().unwrap_or(&0), goal_xz);
    let ref_s: Vec<f64> = (0..n).map(|i| geodesic_m * i as f64 / (n - 1) as f64).collect();
    let ref_regions: Vec<String> =
        ref_nodes.iter().map(|&node| ctx.scene.region(ctx.region_of(node)).map(|r| r.category.clone()).unwrap_or_default()).collect();
    let facts = PathFacts { path: &path, ref_s: &ref_s, ref_regions: &ref_regions, furniture: &ctx.furniture };
    let mut rng = KeyedRng::new(seed, scene_index as u64, k as u64, Purpose::Language);
    let (instructions, own) = language::annotate(&facts, &mut rng);
    let viewpoints = viewpoint_ids(seed, scene_index, k, n);
    Ok(Planned { scene: scene_index, geodesic_m, start_yaw_rad, follow, goal, reference, instructions, own, viewpoints })
}

/// How many episodes each scene gets: an even split, the first scenes taking the remainder.
fn episodes_per_scene(total: usize, scenes: usize) -> Vec<usize> {
    (0..scenes).map(|s| total / scenes + usize::from(s < total % scenes)).collect()
}

pub(crate) fn write(out_dir: &Path, opts: &SynthOptions) -> Result<SynthReport, SynthError> {
    check_options(opts)?;
    let meta = meta_for(opts.dataset, opts.image_size);
    output::prepare_out_dir(out_dir)?;
    let layout = BundleLayout::new(out_dir);
    let ctxs: Vec<PreparedScene> = (0..opts.scenes)
        .into_par_iter()
        .map(|s| {
            let name = synth_scene_name(s);
            let floors = if s + opts.multi_floor_scenes >= opts.scenes { 2 } else { 1 };
            let scene = floorplan::generate(&name, opts.seed, s as u64, meta.agent.radius_m, meta.agent.height_m, opts.room_scale, floors)
                .map_err(|_| SynthError::TooManyObjects { scene: name.clone() })?;
            Ok(PreparedScene::new(scene, &meta))
        })
        .collect::<Result<_, SynthError>>()?;
    let endpoints: Vec<Vec<(u16, usize, Vec<usize>)>> = ctxs.par_iter().map(endpoint_nodes).collect();
    let motion = Motion { step_m: meta.actions.forward_step_m, turn_rad: meta.actions.turn_deg.to_radians(), max_actions: 4 * MAX_FRAMES };
    let jobs: Vec<(usize, usize)> =
        episodes_per_scene(opts.episodes, opts.scenes).into_iter().enumerate().flat_map(|(s, n)| (0..n).map(move |k| (s, k))).collect();
    let results: Vec<Result<Planned, String>> =
        jobs.par_iter().map(|&(s, k)| plan_episode(&ctxs[s], &endpoints[s], opts.seed, s, k, &motion)).collect();
    // A planning failure (no suitable start and goal) costs that episode only; it is reported.
    let mut planned = Vec::with_capacity(results.len());
    let mut unserved = Vec::new();
    for (&(s, k), r) in jobs.iter().zip(results) {
        match r {
            Ok(p) => planned.push((planned.len() + 1, p)),
            Err(reason) => unserved.push((format!("{}#{k}", synth_scene_name(s)), reason)),
        }
    }

    output::write_meta(&layout, &meta)?;
    annotations::write_annotations(&layout, opts, &planned, &ctxs)?;
    for ctx in &ctxs {
        output::write_scene(&layout, ctx)?;
    }
    let cam = Camera::from_meta(&meta);
    let frames: Vec<usize> = planned
        .par_iter()
        .map(|(n, p)| {
            let poses: Vec<Pose> = follower::poses(&p.follow);
            output::write_replay(&layout, &opts.split, &n.to_string(), &ctxs[p.scene].render, &poses, &p.follow.actions, &cam)
        })
        .collect::<Result<_, _>>()?;
    let report = SynthReport { episodes_written: planned.len(), frames_written: frames.iter().sum(), scenes_written: ctxs.len(), unserved };
    let generator = json!({
        "mode": "procedural",
        "seed": opts.seed,
        "scenes": opts.scenes,
        "episodes": opts.episodes,
        "split": opts.split,
        "dataset": opts.dataset,
        "image_size": opts.image_size,
        "multi_floor_scenes": opts.multi_floor_scenes,
    });
    output::write_report(out_dir, &report, generator)?;
    Ok(report)
}
