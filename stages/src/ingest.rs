//! Stage 1, ingest: validation, pose reconstruction and sub-instruction alignment of one episode.
//!
//! Inputs: the episode's VLN-CE entry, its ground-truth actions and logged locations, its
//! sub-instruction annotation (FG-R2R or Landmark-RxR, already read), its replay rows and the
//! bundle's sensor and action settings. Outputs: one `episodes` row, one `frames` row per
//! usable frame (with the decoded depth and semantic images kept for the stages that follow),
//! and `rejects` rows.
//!
//! Invariants: an episode is either in `episodes` or has exactly one episode-level reject; a
//! frame of an accepted episode is either in `frames` or has a frame-level reject; the
//! sub-instruction index never decreases along an episode, frame 0 takes the first
//! sub-instruction and the final STOP frame the last.

use cofls_bundle::images::{decode_gray16, decode_rgb8, ImageError};
use cofls_bundle::meta::BundleMeta;
use cofls_bundle::subinstr::{normalize_text, AnnotatedPath, SubInstruction};
use cofls_bundle::vlnce::{EpisodeRecord, GtEntry};
use cofls_bundle::ReasonCode;
use cofls_schemas::{EpisodeRow, FrameRow, RejectRow, ReplayRow};
use serde::{Deserialize, Serialize};

use crate::pose::{wrap_angle, yaw_from_quaternion, Pose};

pub const NAME: &str = "ingest";
/// Bump when the output of this stage changes meaning.
pub const VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IngestConfig {
    /// Largest distance between a replay pose and the pose replayed from the GT actions.
    pub pose_tolerance_m: f64,
    pub yaw_tolerance_deg: f64,
    /// Largest | |q| - 1 | of a rotation quaternion.
    pub quaternion_norm_tolerance: f64,
    /// A sub-instruction counts as done once the agent's progress is this close to its end.
    pub subgoal_reach_m: f64,
    /// How many reference-path segments ahead the monotone projection may look.
    pub projection_lookahead_segments: usize,
}

impl Default for IngestConfig {
    fn default() -> Self {
        Self {
            pose_tolerance_m: 0.05,
            yaw_tolerance_deg: 2.0,
            quaternion_norm_tolerance: 1e-3,
            subgoal_reach_m: 0.5,
            projection_lookahead_segments: 3,
        }
    }
}

impl IngestConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.pose_tolerance_m > 0.0 && self.yaw_tolerance_deg > 0.0 && self.quaternion_norm_tolerance > 0.0) {
            return Err("ingest tolerances must be positive".into());
        }
        if !(self.subgoal_reach_m >= 0.0) || self.projection_lookahead_segments == 0 {
            return Err("ingest.subgoal_reach_m must be >= 0 and projection_lookahead_segments >= 1".into());
        }
        Ok(())
    }
}

/// Relative paths of the files an episode came from, for messages.
#[derive(Debug, Clone, Copy)]
pub struct SourceFiles<'a> {
    pub gt: &'a str,
    pub subinstructions: &'a str,
    pub replay: &'a str,
}

/// Everything one episode's ingest reads.
pub struct EpisodeSources<'a> {
    pub split: &'a str,
    pub scene: &'a str,
    pub meta: &'a BundleMeta,
    pub episode: &'a EpisodeRecord,
    pub gt: &'a GtEntry,
    pub annotation: &'a AnnotatedPath,
    pub replay: &'a [ReplayRow],
    pub files: SourceFiles<'a>,
}

/// Decoded observations of a frame, kept so later stages need not decode the PNGs again.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameObs {
    pub depth_mm: Vec<u16>,
    pub semantic: Vec<u16>,
}

#[derive(Debug, Default)]
pub struct IngestedEpisode {
    pub episode: Option<EpisodeRow>,
    pub frames: Vec<FrameRow>,
    /// Parallel to `frames`.
    pub obs: Vec<FrameObs>,
    pub rejects: Vec<RejectRow>,
}

struct Reject {
    reason: ReasonCode,
    message: String,
    file: String,
}

fn reject(reason: ReasonCode, message: impl Into<String>, file: &str) -> Reject {
    Reject { reason, message: message.into(), file: file.to_string() }
}

pub fn ingest_episode(src: &EpisodeSources<'_>, cfg: &IngestConfig) -> IngestedEpisode {
    match accept_episode(src, cfg) {
        Ok(out) => out,
        Err(r) => IngestedEpisode {
            rejects: vec![RejectRow {
                stage: NAME.to_string(),
                split: src.split.to_string(),
                episode_id: Some(src.episode.episode_id.clone()),
                frame_idx: None,
                candidate: None,
                reason: r.reason.as_str().to_string(),
                message: r.message,
                file: Some(r.file),
            }],
            ..Default::default()
        },
    }
}

fn accept_episode(src: &EpisodeSources<'_>, cfg: &IngestConfig) -> Result<IngestedEpisode, Reject> {
    let ep = src.episode;
    let actions = check_actions(&src.gt.actions, src.files.gt)?;
    let start_yaw = yaw_from_quaternion(ep.start_rotation);
    let recon = reconstruct_poses(
        Pose { position: ep.start_position, yaw_rad: start_yaw },
        &actions,
        &src.gt.locations,
        src.meta.actions.forward_step_m,
        src.meta.actions.turn_deg.to_radians(),
        cfg.pose_tolerance_m,
    )
    .map_err(|m| reject(ReasonCode::GtInconsistent, m, src.files.gt))?;
    let subs = find_subinstructions(src)?;
    check_replay_shape(src.replay, &actions, src.files.replay)?;

    let poses: Vec<Result<Pose, Reject>> = src.replay.iter().map(|row| replay_pose(row, cfg, src.files.replay)).collect();
    for (t, pose) in poses.iter().enumerate() {
        if let Ok(p) = pose {
            check_pose_against_gt(p, &recon.poses[t], t, cfg, src.files.replay)?;
        }
    }
    // Frames whose replay pose is unusable are rejected below; their GT pose keeps the
    // alignment of the frames around them continuous.
    let align_poses: Vec<Pose> = poses.iter().zip(&recon.poses).map(|(p, gt)| *p.as_ref().unwrap_or(gt)).collect();
    let alignments = align_episode(&ep.reference_path, &subs, &align_poses, actions[actions.len() - 1] == 0, cfg);
    let mut out = IngestedEpisode::default();
    for ((row, pose), a) in src.replay.iter().zip(poses).zip(alignments) {
        let obs = pose.and_then(|p| decode_observations(row, src.meta, src.files.replay).map(|o| (p, o)));
        match obs {
            Ok((pose, obs)) => {
                out.frames.push(frame_row(src, row, &pose, a, &subs));
                out.obs.push(obs);
            }
            Err(r) => out.rejects.push(frame_reject(src, row.frame_idx, r)),
        }
    }
    out.episode = Some(episode_row(src, &subs, start_yaw, recon.max_slide_m, out.rejects.len() as u32));
    Ok(out)
}

fn frame_reject(src: &EpisodeSources<'_>, frame_idx: u32, r: Reject) -> RejectRow {
    RejectRow {
        stage: NAME.to_string(),
        split: src.split.to_string(),
        episode_id: Some(src.episode.episode_id.clone()),
        frame_idx: Some(frame_idx),
        candidate: None,
        reason: r.reason.as_str().to_string(),
        message: r.message,
        file: Some(r.file),
    }
}

/// Actions must be in 0..=3 and end in exactly one STOP.
fn check_actions(actions: &[i64], gt_file: &str) -> Result<Vec<u8>, Reject> {
    let bad = |m: String| reject(ReasonCode::ActionsInvalid, m, gt_file);
    if actions.is_empty() {
        return Err(bad("the action list is empty".into()));
    }
    if let Some((i, a)) = actions.iter().enumerate().find(|(_, a)| !(0..=3).contains(*a)) {
        return Err(bad(format!("action {a} at step {i} is not one of 0..=3")));
    }
    let stops = actions.iter().filter(|&&a| a == 0).count();
    if actions.last() != Some(&0) || stops != 1 {
        return Err(bad(format!("actions must end in exactly one STOP (found {stops} STOPs, last action {})", actions[actions.len() - 1])));
    }
    Ok(actions.iter().map(|&a| a as u8).collect())
}

/// Per-frame poses replayed from the GT actions.
#[derive(Debug, Clone, PartialEq)]
pub struct Reconstruction {
    /// Pose of frame t, i.e. before action t; one per action.
    pub poses: Vec<Pose>,
    /// Largest distance between a blind forward step and the logged location after it.
    pub max_slide_m: f64,
}

/// Replays `actions` from `start`: turns change the yaw by `turn_rad`, each forward step lands
/// on the next logged location (re-anchoring absorbs sliding). The first location must be the
/// start, and there must be one location per forward step.
pub fn reconstruct_poses(
    start: Pose,
    actions: &[u8],
    locations: &[[f64; 3]],
    step_m: f64,
    turn_rad: f64,
    start_tolerance_m: f64,
) -> Result<Reconstruction, String> {
    let forward = actions.iter().filter(|&&a| a == 1).count();
    if locations.len() != forward + 1 {
        return Err(format!("{} logged locations for {forward} forward steps (expected {})", locations.len(), forward + 1));
    }
    if dist3(locations[0], start.position) > start_tolerance_m {
        return Err("the first logged location is not the start position".into());
    }
    let mut poses = Vec::with_capacity(actions.len());
    let mut pose = start;
    let mut next_loc = 1;
    let mut max_slide_m: f64 = 0.0;
    for &a in actions {
        poses.push(pose);
        match a {
            1 => {
                let f = pose.forward_xz();
                let blind = [pose.position[0] + step_m * f[0], pose.position[1], pose.position[2] + step_m * f[1]];
                let logged = locations[next_loc];
                next_loc += 1;
                max_slide_m = max_slide_m.max(dist_xz(blind, logged));
                pose.position = logged;
            }
            2 => pose.yaw_rad = wrap_angle(pose.yaw_rad + turn_rad),
            3 => pose.yaw_rad = wrap_angle(pose.yaw_rad - turn_rad),
            _ => {}
        }
    }
    Ok(Reconstruction { poses, max_slide_m })
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn dist_xz(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).hypot(a[2] - b[2])
}

fn find_subinstructions(src: &EpisodeSources<'_>) -> Result<Vec<SubInstruction>, Reject> {
    let file = src.files.subinstructions;
    let ann = src.annotation;
    if ann.path_len != src.episode.reference_path.len() {
        return Err(reject(
            ReasonCode::ChunksInvalid,
            format!("annotated path has {} viewpoints but reference_path has {}", ann.path_len, src.episode.reference_path.len()),
            file,
        ));
    }
    let want = normalize_text(&src.episode.instruction_text);
    let instr = match ann.instructions.as_slice() {
        [only] if src.episode.instruction_id.is_some() => only,
        all => all.iter().find(|i| normalize_text(&i.text) == want).ok_or_else(|| {
            reject(
                ReasonCode::InstructionNotAnnotated,
                "the episode's instruction_text matches none of the path's annotated instructions",
                file,
            )
        })?,
    };
    instr.subs.clone().map_err(|m| reject(ReasonCode::ChunksInvalid, m, file))
}

fn check_replay_shape(replay: &[ReplayRow], actions: &[u8], file: &str) -> Result<(), Reject> {
    if replay.len() != actions.len() {
        return Err(reject(
            ReasonCode::FrameCountMismatch,
            format!("replay has {} frames but the episode has {} actions", replay.len(), actions.len()),
            file,
        ));
    }
    for (t, (row, &a)) in replay.iter().zip(actions).enumerate() {
        if row.frame_idx as usize != t {
            return Err(reject(
                ReasonCode::FrameCountMismatch,
                format!("row {t} has frame_idx {} (frames must be 0, 1, 2, ...)", row.frame_idx),
                file,
            ));
        }
        if row.action != a {
            return Err(reject(
                ReasonCode::GtInconsistent,
                format!("frame {t} records action {} but the GT action is {a}", row.action),
                file,
            ));
        }
    }
    Ok(())
}

fn replay_pose(row: &ReplayRow, cfg: &IngestConfig, file: &str) -> Result<Pose, Reject> {
    let f = |x: f32| f64::from(x);
    if row.position.iter().chain(row.rotation.iter()).any(|v| !v.is_finite()) {
        return Err(reject(ReasonCode::PoseNonFinite, format!("frame {} has a non-finite position or rotation", row.frame_idx), file));
    }
    let q = row.rotation.map(f);
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (norm - 1.0).abs() > cfg.quaternion_norm_tolerance {
        return Err(reject(
            ReasonCode::QuaternionNotUnit,
            format!("frame {} has a rotation quaternion of norm {norm:.6}", row.frame_idx),
            file,
        ));
    }
    Ok(Pose { position: row.position.map(f), yaw_rad: yaw_from_quaternion(q) })
}

fn check_pose_against_gt(pose: &Pose, gt: &Pose, t: usize, cfg: &IngestConfig, file: &str) -> Result<(), Reject> {
    let d = dist3(pose.position, gt.position);
    let dyaw = wrap_angle(pose.yaw_rad - gt.yaw_rad).abs().to_degrees();
    if d > cfg.pose_tolerance_m || dyaw > cfg.yaw_tolerance_deg {
        return Err(reject(
            ReasonCode::PoseGtMismatch,
            format!("frame {t} pose is {d:.3} m and {dyaw:.1} deg from the pose replayed from the GT actions"),
            file,
        ));
    }
    Ok(())
}

fn image_reject(e: ImageError, what: &str, frame: u32, file: &str) -> Reject {
    let reason = match e {
        ImageError::Undecodable(_) => ReasonCode::ImageUndecodable,
        ImageError::Shape { .. } => ReasonCode::ImageSize,
    };
    reject(reason, format!("frame {frame} {what}: {e}"), file)
}

fn decode_observations(row: &ReplayRow, meta: &BundleMeta, file: &str) -> Result<FrameObs, Reject> {
    let [rw, rh] = meta.sensor.rgb;
    let [dw, dh] = meta.sensor.depth;
    decode_rgb8(&row.rgb, rw, rh).map_err(|e| image_reject(e, "rgb", row.frame_idx, file))?;
    let depth = decode_gray16(&row.depth, dw, dh).map_err(|e| image_reject(e, "depth", row.frame_idx, file))?;
    let semantic = decode_gray16(&row.semantic, dw, dh).map_err(|e| image_reject(e, "semantic", row.frame_idx, file))?;
    Ok(FrameObs { depth_mm: depth.data, semantic: semantic.data })
}

// ---------------------------------------------------------------------------------------------
// alignment

/// The alignment of one frame to the annotated path.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    pub sub_idx: usize,
    pub progress_m: f64,
    pub path_offset_m: f64,
    /// Remaining sub-path (world): the point at `progress_m`, then reference points to the
    /// sub-instruction's end.
    pub subpath: Vec<[f64; 3]>,
}

/// Aligns every frame pose of an episode (frame t observed before action t). `ends_with_stop`
/// says the last frame is the STOP frame, which takes the last sub-instruction.
pub fn align_episode(
    path: &[[f64; 3]],
    subs: &[SubInstruction],
    poses: &[Pose],
    ends_with_stop: bool,
    cfg: &IngestConfig,
) -> Vec<Alignment> {
    let aligner = Aligner::new(path, subs, cfg);
    let mut state = AlignState::default();
    let last = poses.len().saturating_sub(1);
    poses.iter().enumerate().map(|(t, p)| aligner.align(&mut state, p, t == 0, ends_with_stop && t == last)).collect()
}

#[derive(Debug, Default)]
struct AlignState {
    segment: usize,
    progress_m: f64,
    sub_idx: usize,
}

/// Projects the agent onto the reference polyline (XZ) monotonically and picks the active
/// sub-instruction: the first whose end viewpoint the progress has not come within
/// `subgoal_reach_m` of.
struct Aligner<'a> {
    path: &'a [[f64; 3]],
    /// Arc length at each path point.
    arc_m: Vec<f64>,
    subs: &'a [SubInstruction],
    reach_m: f64,
    lookahead: usize,
}

impl<'a> Aligner<'a> {
    fn new(path: &'a [[f64; 3]], subs: &'a [SubInstruction], cfg: &IngestConfig) -> Self {
        let mut arc_m = vec![0.0];
        for w in path.windows(2) {
            arc_m.push(arc_m[arc_m.len() - 1] + dist_xz(w[0], w[1]));
        }
        Self { path, arc_m, subs, reach_m: cfg.subgoal_reach_m, lookahead: cfg.projection_lookahead_segments }
    }

    fn align(&self, st: &mut AlignState, pose: &Pose, first: bool, final_stop: bool) -> Alignment {
        let (segment, along_m, offset_m) = self.project(pose.position, st.segment);
        st.segment = segment;
        st.progress_m = st.progress_m.max(along_m);
        let by_progress = self.subs.iter().position(|s| st.progress_m < self.arc_m[s.end_vp] - self.reach_m).unwrap_or(self.subs.len() - 1);
        st.sub_idx = if first {
            0
        } else if final_stop {
            self.subs.len() - 1
        } else {
            st.sub_idx.max(by_progress)
        };
        Alignment {
            sub_idx: st.sub_idx,
            progress_m: st.progress_m,
            path_offset_m: offset_m,
            subpath: self.remaining(st.progress_m, st.sub_idx),
        }
    }

    /// Nearest point on segments `from..=from+lookahead`: (segment, arc length, distance).
    fn project(&self, p: [f64; 3], from: usize) -> (usize, f64, f64) {
        if self.path.len() < 2 {
            return (0, 0.0, dist_xz(p, self.path[0]));
        }
        let last = (from + self.lookahead).min(self.path.len() - 2);
        let mut best = (from, self.arc_m[from], f64::INFINITY);
        for j in from..=last {
            let (a, b) = (self.path[j], self.path[j + 1]);
            let (dx, dz) = (b[0] - a[0], b[2] - a[2]);
            let len2 = dx * dx + dz * dz;
            let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[2] - a[2]) * dz) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let d = (p[0] - a[0] - t * dx).hypot(p[2] - a[2] - t * dz);
            if d < best.2 {
                best = (j, self.arc_m[j] + t * (self.arc_m[j + 1] - self.arc_m[j]), d);
            }
        }
        best
    }

    fn point_at(&self, s: f64) -> [f64; 3] {
        let j = self.arc_m.partition_point(|&a| a <= s).clamp(1, self.path.len()) - 1;
        if j + 1 >= self.path.len() {
            return self.path[self.path.len() - 1];
        }
        let len = self.arc_m[j + 1] - self.arc_m[j];
        let t = if len > 0.0 { ((s - self.arc_m[j]) / len).clamp(0.0, 1.0) } else { 0.0 };
        let (a, b) = (self.path[j], self.path[j + 1]);
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2])]
    }

    fn remaining(&self, progress_m: f64, sub_idx: usize) -> Vec<[f64; 3]> {
        let end = self.subs[sub_idx].end_vp;
        if progress_m >= self.arc_m[end] {
            return vec![self.path[end]];
        }
        let mut pts = vec![self.point_at(progress_m)];
        pts.extend((0..=end).filter(|&i| self.arc_m[i] > progress_m).map(|i| self.path[i]));
        pts
    }
}

fn to_f32<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

fn frame_row(src: &EpisodeSources<'_>, row: &ReplayRow, pose: &Pose, a: Alignment, subs: &[SubInstruction]) -> FrameRow {
    let sub = &subs[a.sub_idx];
    FrameRow {
        episode_id: src.episode.episode_id.clone(),
        frame_idx: row.frame_idx,
        split: src.split.to_string(),
        scene: src.scene.to_string(),
        position: row.position,
        rotation: row.rotation,
        yaw_rad: pose.yaw_rad as f32,
        action: row.action,
        sub_idx: a.sub_idx as u16,
        sub_count: subs.len() as u16,
        sub_text: sub.text.clone(),
        sub_is_last: a.sub_idx + 1 == subs.len(),
        subgoal: to_f32(src.episode.reference_path[sub.end_vp]),
        subpath: a.subpath.into_iter().map(to_f32).collect(),
        progress_m: a.progress_m as f32,
        path_offset_m: a.path_offset_m as f32,
        rgb_png: row.rgb.clone(),
        depth_png: row.depth.clone(),
        semantic_png: row.semantic.clone(),
    }
}

fn episode_row(src: &EpisodeSources<'_>, subs: &[SubInstruction], start_yaw: f64, max_slide_m: f64, rejected: u32) -> EpisodeRow {
    let ep = src.episode;
    let path_len: f64 = ep.reference_path.windows(2).map(|w| dist_xz(w[0], w[1])).sum();
    let goal = ep.goals.first().map(|g| g.position).unwrap_or(ep.reference_path[ep.reference_path.len() - 1]);
    EpisodeRow {
        episode_id: ep.episode_id.clone(),
        split: src.split.to_string(),
        scene: src.scene.to_string(),
        trajectory_id: ep.trajectory_id.clone(),
        instruction_text: ep.instruction_text.clone(),
        instruction_id: ep.instruction_id.clone(),
        language: ep.language.clone(),
        num_frames: src.replay.len() as u32,
        num_frames_rejected: rejected,
        sub_texts: subs.iter().map(|s| s.text.clone()).collect(),
        sub_goals: subs.iter().map(|s| to_f32(ep.reference_path[s.end_vp])).collect(),
        start_position: to_f32(ep.start_position),
        start_yaw_rad: start_yaw as f32,
        goal_position: to_f32(goal),
        geodesic_distance_m: ep.geodesic_distance.map(|d| d as f32),
        reference_path: ep.reference_path.iter().copied().map(to_f32).collect(),
        reference_path_length_m: path_len as f32,
        max_slide_m: max_slide_m as f32,
    }
}
