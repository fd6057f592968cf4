//! `write_bundle_from_episodes`: real R2R-CE episodes replayed through carved scenes.
//!
//! Episodes are examined in file order until `limit` are served. An episode is served when its
//! ground truth is usable (entry present, actions in 0..=3 ending in the only STOP, one location
//! per forward step plus the start, which equals `start_position`), it stays on one floor (GT
//! locations and reference path within `MAX_HEIGHT_SPAN_M` in height) and that floor is the one
//! already carved for its scan (within `MAX_HEIGHT_SPAN_M`; the first served episode of a scan
//! sets it, at the median height of its GT locations). Every other examined episode is listed
//! in the report with its reason. The three input files are copied byte-for-byte, so the
//! bundle also holds episodes without a replay (the downstream build rejects those).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cofls_bundle::layout::scene_name;
use cofls_bundle::meta::{BundleMeta, Dataset};
use cofls_bundle::vlnce::{read_episode_file, read_gt_file, EpisodeRecord, GtFile};
use cofls_bundle::BundleLayout;
use rayon::prelude::*;
use serde_json::json;

use crate::carve::{self, CarveInput};
use crate::error::SynthError;
use crate::output;
use crate::pose::{self, Pose, STOP};
use crate::prepared::{check_split, meta_for, PreparedScene};
use crate::render::Camera;
use crate::{FromEpisodesOptions, SynthReport};

/// Height span above which an episode is taken to use stairs or change floors.
pub(crate) const MAX_HEIGHT_SPAN_M: f64 = 0.3;
/// GT `locations[0]` must be this close to `start_position`.
const START_TOLERANCE_M: f64 = 0.05;

/// The three input files of a split.
struct Inputs {
    episodes: PathBuf,
    gt: PathBuf,
    fgr2r: PathBuf,
}

/// Every file under `dir` (recursively) named exactly `name`, sorted.
fn find_named(dir: &Path, name: &str, out: &mut Vec<PathBuf>) -> Result<(), SynthError> {
    let entries = std::fs::read_dir(dir).map_err(|e| SynthError::io("list the episodes directory", dir, e))?;
    let mut paths = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| SynthError::io("list the episodes directory", dir, e))?;
        paths.push(entry.path());
    }
    paths.sort();
    for p in paths {
        if p.is_dir() {
            find_named(&p, name, out)?;
        } else if p.file_name().is_some_and(|n| n == name) {
            out.push(p);
        }
    }
    Ok(())
}

fn find_one(dir: &Path, name: String) -> Result<PathBuf, SynthError> {
    let mut found = Vec::new();
    find_named(dir, &name, &mut found)?;
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(SynthError::InputMissing { name, dir: dir.to_path_buf() }),
        count => Err(SynthError::InputAmbiguous { name, count, dir: dir.to_path_buf() }),
    }
}

fn find_inputs(dir: &Path, split: &str) -> Result<Inputs, SynthError> {
    Ok(Inputs {
        episodes: find_one(dir, format!("{split}.json.gz"))?,
        gt: find_one(dir, format!("{split}_gt.json.gz"))?,
        fgr2r: find_one(dir, format!("FGR2R_{split}.json"))?,
    })
}

/// An episode that will be replayed.
struct Served {
    id: String,
    scan: String,
    floor_y: f64,
    actions: Vec<u8>,
    poses: Vec<Pose>,
    locations: Vec<[f64; 3]>,
    reference: Vec<[f64; 3]>,
}

fn height_span(points: impl Iterator<Item = f64>) -> f64 {
    let (lo, hi) = points.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
    hi - lo
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// Checks an episode's ground truth and floor; Ok(served) or the reason it is not served.
fn classify(ep: &EpisodeRecord, gt: &GtFile, turn_rad: f64) -> Result<Served, String> {
    if ep.episode_id.is_empty() || ep.episode_id.contains(['/', '\\']) || ep.episode_id.starts_with('.') {
        return Err("the episode id cannot name a replay file".into());
    }
    let entry = match gt.get(&ep.episode_id) {
        None => return Err("no ground-truth entry for this episode".into()),
        Some(Err(m)) => return Err(format!("ground-truth entry unusable: {m}")),
        Some(Ok(e)) => e,
    };
    let actions: Vec<u8> = entry
        .actions
        .iter()
        .map(|&a| u8::try_from(a).ok().filter(|a| *a <= 3))
        .collect::<Option<_>>()
        .ok_or("an action is not in 0..=3")?;
    if actions.last() != Some(&STOP) || actions.iter().filter(|&&a| a == STOP).count() != 1 {
        return Err("actions do not end in exactly one STOP".into());
    }
    let all_finite =
        entry.locations.iter().flatten().chain(&ep.start_position).chain(ep.reference_path.iter().flatten()).all(|c| c.is_finite());
    if !all_finite || !ep.start_rotation.iter().all(|c| c.is_finite()) {
        return Err("a position or rotation is not finite".into());
    }
    let first = entry.locations.first().ok_or("no GT locations")?;
    let off =
        ((first[0] - ep.start_position[0]).powi(2) + (first[1] - ep.start_position[1]).powi(2) + (first[2] - ep.start_position[2]).powi(2))
            .sqrt();
    if off > START_TOLERANCE_M {
        return Err(format!("GT locations[0] is {off:.3} m from start_position"));
    }
    let start_yaw = pose::yaw_from_quat(ep.start_rotation);
    let poses = pose::replay_poses(start_yaw, &actions, &entry.locations, turn_rad).map_err(|e| e.0)?;
    let span = height_span(entry.locations.iter().map(|p| p[1]));
    if span > MAX_HEIGHT_SPAN_M {
        return Err(format!(
            "GT locations span {span:.2} m in height (stairs or a change of floor); only single-floor episodes are served"
        ));
    }
    let ref_span = height_span(ep.reference_path.iter().chain(&entry.locations).map(|p| p[1]));
    if ref_span > MAX_HEIGHT_SPAN_M {
        return Err(format!(
            "reference path spans {ref_span:.2} m in height (stairs or a change of floor); only single-floor episodes are served"
        ));
    }
    Ok(Served {
        id: ep.episode_id.clone(),
        scan: scene_name(&ep.scene_id),
        floor_y: median(entry.locations.iter().map(|p| p[1]).collect()),
        actions,
        poses,
        locations: entry.locations.clone(),
        reference: ep.reference_path.clone(),
    })
}

fn copy_input(from: &Path, to: &Path) -> Result<(), SynthError> {
    if let Some(parent) = to.parent() {
        output::create_dir(parent)?;
    }
    std::fs::copy(from, to).map(|_| ()).map_err(|e| SynthError::io("copy an input file", from, e))
}

/// Picks the served episodes in file order; fills `unserved` with the rest that were examined.
fn select(
    episodes: &[EpisodeRecord],
    bad: &[(usize, String, String)],
    gt: &GtFile,
    limit: usize,
    turn_rad: f64,
    unserved: &mut Vec<(String, String)>,
) -> Vec<Served> {
    let mut served: Vec<Served> = Vec::new();
    let mut floors: BTreeMap<String, f64> = BTreeMap::new();
    let mut good = episodes.iter();
    let mut bad = bad.iter().peekable();
    let total = episodes.len() + bad.len();
    for index in 0..total {
        if served.len() >= limit {
            break;
        }
        if let Some((_, id, message)) = bad.next_if(|(i, _, _)| *i == index) {
            unserved.push((id.clone(), format!("unreadable episode entry: {message}")));
            continue;
        }
        let Some(ep) = good.next() else { break };
        match classify(ep, gt, turn_rad) {
            Ok(s) => {
                let floor = *floors.entry(s.scan.clone()).or_insert(s.floor_y);
                if (s.floor_y - floor).abs() > MAX_HEIGHT_SPAN_M {
                    unserved.push((
                        s.id,
                        format!(
                            "lies on another floor (y = {:.2} m) than the one carved for scan {} (y = {floor:.2} m)",
                            s.floor_y, s.scan
                        ),
                    ));
                } else {
                    served.push(s);
                }
            }
            Err(reason) => unserved.push((ep.episode_id.clone(), reason)),
        }
    }
    served
}

/// The carve input of one scan: its episodes' GT polylines (smoothed over +-1 m) and
/// reference paths, every GT location, and the reference points as room seeds.
fn carve_input(episodes: &[&Served]) -> CarveInput {
    let xz = |p: &[f64; 3]| [p[0], p[2]];
    let mut input = CarveInput { polylines: Vec::new(), points: Vec::new(), ref_points: Vec::new() };
    for e in episodes {
        let locations: Vec<[f64; 2]> = e.locations.iter().map(xz).collect();
        input.polylines.push(carve::smooth_polyline(&locations, 4));
        input.polylines.push(e.reference.iter().map(xz).collect());
        input.points.extend(locations);
        input.ref_points.extend(e.reference.iter().map(xz));
    }
    input
}

/// One scene per scan with a served episode, in order of the scan's first served episode.
fn carve_scans(served: &[Served], seed: u64, meta: &BundleMeta) -> Result<(Vec<String>, Vec<PreparedScene>), SynthError> {
    let mut scans: Vec<String> = Vec::new();
    for s in served {
        if !scans.contains(&s.scan) {
            scans.push(s.scan.clone());
        }
    }
    let scenes = scans
        .par_iter()
        .map(|scan| {
            let eps: Vec<&Served> = served.iter().filter(|s| &s.scan == scan).collect();
            let floor_y = eps.first().map_or(0.0, |e| e.floor_y);
            let scene = carve::carve(scan, floor_y, &carve_input(&eps), seed, meta.agent.height_m)
                .map_err(|_| SynthError::TooManyObjects { scene: scan.clone() })?;
            Ok(PreparedScene::new(scene, meta))
        })
        .collect::<Result<_, SynthError>>()?;
    Ok((scans, scenes))
}

/// The served episodes whose every pose is walkable in their carved scene. By construction
/// all are, but an episode that is not goes to `unserved` rather than into a broken replay.
fn on_navmesh<'a>(
    served: &'a [Served],
    scans: &[String],
    scenes: &'a [PreparedScene],
    unserved: &mut Vec<(String, String)>,
) -> Vec<(&'a Served, &'a PreparedScene)> {
    let mut out = Vec::new();
    for s in served {
        let Some(scene) = scans.iter().position(|x| x == &s.scan).map(|k| &scenes[k]) else {
            continue;
        };
        if s.poses.iter().all(|p| scene.walk.locate(p.position[0], p.position[1], p.position[2], MAX_HEIGHT_SPAN_M).is_some()) {
            out.push((s, scene));
        } else {
            unserved.push((s.id.clone(), "a GT location is not walkable in the carved scene".into()));
        }
    }
    out
}

/// A found input's path relative to the searched directory, for the report (so the report
/// does not depend on where the inputs live).
fn relative(path: &Path, dir: &Path) -> String {
    path.strip_prefix(dir).unwrap_or(path).display().to_string()
}

pub(crate) fn write(out_dir: &Path, opts: &FromEpisodesOptions) -> Result<SynthReport, SynthError> {
    check_split(&opts.split)?;
    let inputs = find_inputs(&opts.episodes_dir, &opts.split)?;
    let file = read_episode_file(&inputs.episodes)?;
    let gt = read_gt_file(&inputs.gt)?;
    // Only checked to be readable: it is copied, never rewritten.
    cofls_bundle::subinstr::read_fgr2r(&inputs.fgr2r)?;
    let meta = meta_for(Dataset::R2r, 224);
    let turn_rad = meta.actions.turn_deg.to_radians();

    let bad: Vec<(usize, String, String)> = file
        .bad_entries
        .iter()
        .map(|b| (b.index, b.episode_id.clone().unwrap_or_else(|| format!("entry #{}", b.index)), b.message.clone()))
        .collect();
    let mut unserved = Vec::new();
    let served = select(&file.episodes, &bad, &gt, opts.limit.unwrap_or(usize::MAX), turn_rad, &mut unserved);

    output::prepare_out_dir(out_dir)?;
    let layout = BundleLayout::new(out_dir);
    output::write_meta(&layout, &meta)?;
    copy_input(&inputs.episodes, &layout.episodes(&opts.split))?;
    copy_input(&inputs.gt, &layout.gt(&opts.split))?;
    copy_input(&inputs.fgr2r, &layout.subinstructions(Dataset::R2r, &opts.split))?;

    let (scans, ctxs) = carve_scans(&served, opts.seed, &meta)?;
    let replayed = on_navmesh(&served, &scans, &ctxs, &mut unserved);
    for ctx in &ctxs {
        output::write_scene(&layout, ctx)?;
    }
    let cam = Camera::from_meta(&meta);
    let frames: Vec<usize> = replayed
        .par_iter()
        .map(|&(s, ctx)| output::write_replay(&layout, &opts.split, &s.id, &ctx.render, &s.poses, &s.actions, &cam))
        .collect::<Result<_, _>>()?;
    output::write_served(&layout, &opts.split, replayed.iter().map(|(s, _)| s.id.clone()).collect(), &unserved)?;
    let report =
        SynthReport { episodes_written: replayed.len(), frames_written: frames.iter().sum(), scenes_written: ctxs.len(), unserved };
    let generator = json!({
        "mode": "from_episodes",
        "seed": opts.seed,
        "split": opts.split,
        "limit": opts.limit,
        "inputs": {
            "episodes": relative(&inputs.episodes, &opts.episodes_dir),
            "gt": relative(&inputs.gt, &opts.episodes_dir),
            "fgr2r": relative(&inputs.fgr2r, &opts.episodes_dir),
        },
    });
    output::write_report(out_dir, &report, generator)?;
    Ok(report)
}
