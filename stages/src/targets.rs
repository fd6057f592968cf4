//! Stage 6, targets: the baseline supervision of a slot (SPEC 5.6).
//!
//! Inputs: a slot's `geodesic` row, its `slots` candidate (family, instruction) and its frame's
//! official action. Output: one `targets` row: the Dijkstra trajectory (the predecessor chain from
//! the agent cell to the goal as cell centres, starting at the exact origin, resampled to N points
//! uniform in arc length, Gaussian-smoothed with edges held and endpoints pinned), its raw length,
//! and a discrete action: slot 0 keeps the official replay action; terminal slots STOP;
//! toward-object slots that were stop-snapped or whose path is shorter than the stop length
//! STOP; otherwise the bearing of the first trajectory point at the lookahead radius (else the
//! farthest) buckets into FORWARD / TURN_LEFT / TURN_RIGHT. A degenerate trajectory of any other
//! alternative gets no label and is not training-eligible.
//!
//! Invariants: the trajectory starts at (0, 0) and ends at the goal cell's centre; a zero-length
//! path gives an all-zero trajectory.

use cofls_kernels::dijkstra::STEPS;
use cofls_schemas::{Family, GeodesicRow, RasterGeometry, TargetRow};
use serde::{Deserialize, Serialize};

pub const NAME: &str = "targets";
pub const VERSION: u32 = 2;

pub const STOP: u8 = 0;
pub const FORWARD: u8 = 1;
pub const TURN_LEFT: u8 = 2;
pub const TURN_RIGHT: u8 = 3;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TargetsConfig {
    /// Points of the resampled trajectory.
    pub trajectory_points: usize,
    /// Gaussian smoothing sigma, in samples.
    pub smoothing_sigma_samples: f64,
    /// Radius of the lookahead point that buckets an alternative's action.
    pub lookahead_m: f64,
    /// Bearing within which the action is FORWARD.
    pub forward_threshold_deg: f64,
    /// A path shorter than this is a STOP (toward-object) or degenerate.
    pub stop_path_length_m: f64,
}

impl Default for TargetsConfig {
    fn default() -> Self {
        Self {
            trajectory_points: 101,
            smoothing_sigma_samples: 1.5,
            lookahead_m: 1.0,
            forward_threshold_deg: 15.0,
            stop_path_length_m: 0.01,
        }
    }
}

impl TargetsConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(2..=10_000).contains(&self.trajectory_points) {
            return Err("targets.trajectory_points must be in 2..=10000".into());
        }
        if !(self.smoothing_sigma_samples >= 0.0
            && self.lookahead_m > 0.0
            && self.forward_threshold_deg > 0.0
            && self.stop_path_length_m >= 0.0)
        {
            return Err("targets: need sigma >= 0, lookahead_m > 0, forward_threshold_deg > 0, stop_path_length_m >= 0".into());
        }
        Ok(())
    }
}

/// The predecessor chain from the agent cell to the goal as ego points (x_fwd, y_lft), starting at
/// the exact origin.
pub fn backtrack(geo: &GeodesicRow, g: &RasterGeometry) -> Vec<[f64; 2]> {
    let mut pts = vec![[0.0, 0.0]];
    let (mut r, mut c) = (geo.agent_row as usize, geo.agent_col as usize);
    let push = |r: usize, c: usize, pts: &mut Vec<[f64; 2]>| {
        let (x, y) = g.center(r, c);
        if pts.last() != Some(&[x, y]) {
            pts.push([x, y]);
        }
    };
    push(r, c, &mut pts);
    for _ in 0..g.cells() {
        // Codes and their targets were checked when the row was made or read, so a step that
        // would leave the raster ends the chain rather than being followed.
        let Some(&(dr, dc)) = STEPS.get(usize::from(geo.pred.at(r * g.cols + c, 0))) else { break };
        let (Some(nr), Some(nc)) = (r.checked_add_signed(isize::from(dr)), c.checked_add_signed(isize::from(dc))) else { break };
        if nr >= g.rows || nc >= g.cols {
            break;
        }
        (r, c) = (nr, nc);
        push(r, c, &mut pts);
    }
    pts
}

/// Segment lengths of a polyline, in order.
fn segment_lengths(pts: &[[f64; 2]]) -> impl Iterator<Item = f64> + '_ {
    pts.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
}

/// `n` points uniform in arc length along the polyline (first and last are its endpoints), given
/// its segment lengths.
fn resample(pts: &[[f64; 2]], lengths: &[f64], n: usize) -> Vec<[f64; 2]> {
    let total: f64 = lengths.iter().sum();
    if total == 0.0 || pts.len() < 2 {
        return vec![pts.first().copied().unwrap_or([0.0, 0.0]); n];
    }
    let mut out = Vec::with_capacity(n);
    let (mut seg, mut seg_start) = (0, 0.0);
    for k in 0..n {
        let s = total * k as f64 / (n - 1) as f64;
        loop {
            let len = lengths[seg];
            if s <= seg_start + len || seg + 2 >= pts.len() {
                let t = if len > 0.0 { ((s - seg_start) / len).clamp(0.0, 1.0) } else { 0.0 };
                out.push([pts[seg][0] + t * (pts[seg + 1][0] - pts[seg][0]), pts[seg][1] + t * (pts[seg + 1][1] - pts[seg][1])]);
                break;
            }
            seg_start += len;
            seg += 1;
        }
    }
    out[n - 1] = pts[pts.len() - 1];
    out
}

/// Gaussian smoothing along the sequence (kernel truncated at 4 sigma, edges held by
/// replicating the end samples), then the endpoints pinned back to their original values.
pub fn smooth(pts: &[[f64; 2]], sigma: f64) -> Vec<[f64; 2]> {
    if sigma <= 0.0 || pts.len() < 3 {
        return pts.to_vec();
    }
    let radius = (4.0 * sigma).ceil() as isize;
    let weights: Vec<f64> = (-radius..=radius).map(|k| (-0.5 * (k as f64 / sigma).powi(2)).exp()).collect();
    let total: f64 = weights.iter().sum();
    let last = pts.len() as isize - 1;
    let mut out: Vec<[f64; 2]> = (0..pts.len() as isize)
        .map(|i| {
            let mut acc = [0.0, 0.0];
            for (w, k) in weights.iter().zip(-radius..=radius) {
                let p = pts[(i + k).clamp(0, last) as usize];
                acc[0] += w * p[0];
                acc[1] += w * p[1];
            }
            [acc[0] / total, acc[1] / total]
        })
        .collect();
    out[0] = pts[0];
    out[last as usize] = pts[last as usize];
    out
}

/// The action of an alternative from its trajectory: the first point at `lookahead_m` (else the
/// farthest) gives the bearing.
pub fn bucket_action(traj: &[[f64; 2]], cfg: &TargetsConfig) -> (u8, f64) {
    let radius = |p: &[f64; 2]| p[0].hypot(p[1]);
    let look = traj
        .iter()
        .find(|p| radius(p) >= cfg.lookahead_m)
        .or_else(|| traj.iter().max_by(|a, b| radius(a).total_cmp(&radius(b))))
        .copied()
        .unwrap_or([0.0, 0.0]);
    let theta = look[1].atan2(look[0]);
    let action = if theta.abs() <= cfg.forward_threshold_deg.to_radians() {
        FORWARD
    } else if theta > 0.0 {
        TURN_LEFT
    } else {
        TURN_RIGHT
    };
    (action, theta)
}

/// The `targets` row of a slot.
pub fn target_row(geo: &GeodesicRow, instruction: &str, official_action: u8, g: &RasterGeometry, cfg: &TargetsConfig) -> TargetRow {
    let raw = backtrack(geo, g);
    let lengths: Vec<f64> = segment_lengths(&raw).collect();
    let length: f64 = lengths.iter().sum();
    let traj = smooth(&resample(&raw, &lengths, cfg.trajectory_points), cfg.smoothing_sigma_samples);
    let family = Family::parse(&geo.family);
    let short = length < cfg.stop_path_length_m;
    let (action, theta, eligible) = match family {
        Some(Family::Anchor) => (Some(official_action), None, geo.stop_snapped || !short),
        Some(Family::Terminal) => (Some(STOP), None, true),
        // Stop-snapped: the goal is where the agent stands (the path is at most the stub from the
        // origin to an agent cell displaced into M_eff, whose bearing means nothing).
        Some(Family::TowardObject) if short || geo.stop_snapped => (Some(STOP), None, true),
        _ if short => (None, None, false),
        _ => {
            let (a, th) = bucket_action(&traj, cfg);
            (Some(a), Some(th as f32), true)
        }
    };
    TargetRow {
        episode_id: geo.episode_id.clone(),
        frame_idx: geo.frame_idx,
        slot: geo.slot,
        candidate: geo.candidate,
        family: geo.family.clone(),
        instruction: instruction.to_string(),
        trajectory: traj.iter().flat_map(|p| [p[0] as f32, p[1] as f32]).collect(),
        path_length_m: length as f32,
        action,
        training_eligible: eligible,
        lookahead_theta_rad: theta,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cofls_schemas::CellSet;
    use std::sync::Arc;

    /// Regression (review): a predecessor stepping off the raster made the walk compute
    /// `usize::MAX * cols` (a panic in debug builds, a point 4.6e18 m away in release).
    #[test]
    fn a_chain_that_would_leave_the_raster_ends_there() {
        let g = RasterGeometry::new(1.0, 0.25, std::f64::consts::FRAC_PI_2, 1.0).unwrap();
        let agent = g.idx(0, g.k);
        let mut mask = vec![false; g.cells()];
        mask[agent] = true;
        let set = Arc::new(CellSet::from_mask(&mask));
        // Code 4 steps to row -1.
        let geo = GeodesicRow {
            agent_col: g.k as u16,
            goal_col: g.k as u16,
            ..cofls_schemas::testing::geodesic_row(&set, vec![0.0], vec![0.0], vec![4]).unwrap()
        };
        let pts = backtrack(&geo, &g);
        assert!(pts.iter().all(|p| p[0].abs() <= g.x_max_m && p[1].abs() <= g.x_max_m), "{pts:?}");
        assert!(pts.len() <= 2);
    }
}
