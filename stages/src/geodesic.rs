//! Stage 4, geodesic: goal grounding and cost-weighted distance-to-go per slot (SPEC 5.4).
//!
//! Inputs: a frame's `bev` row and its candidate pool (`slots`, candidate 0 = anchor). Outputs:
//! one `geodesic` row per retained slot (slot 0 = anchor, slots 1..K-1 = the first alternatives
//! in rank order whose goals ground) and `rejects` rows for candidates that fail. A frame whose
//! pool grounds fewer than K-1 alternatives keeps fewer slots.
//!
//! Per slot: the goal snaps to a cell reachable from the agent over M_eff (anchor: the farthest
//! sample of the remaining sub-path, every res, before the path first leaves the reachable set,
//! else the reachable cell nearest the sub-goal; alternatives: the reachable cell nearest their
//! goal within the snap radius); stop-snap slots whose goal is within the stop-snap radius
//! (geodesic: the agent's D_m from the goal is within it on a run that ends once the agent
//! settles, or on the whole run; the two agree but where a whole run restarts on the heap after
//! the agent settled, see `GridDijkstra::run_onto_until`; VERSION 2 added the early run) take
//! the agent cell instead. Cost C = 1 + lambda * max(0, rho - D_free); exact 8-connected
//! Dijkstra from the goal gives D_w and the predecessor map; D_m = res * D_pix along the
//! predecessor tree. The potential is Phi = w_g D_w on reachable M_eff and
//! w_obs D_obs + b_obs elsewhere with b_obs = max finite w_g D_w + 1 (stored as its three scalars).
//!
//! Invariants: every retained slot's agent cell reaches its goal (finite D_w); D_w >= D_m; the
//! predecessor chain of every reachable cell ends at the goal.
//!
//! A row's rasters are held by the frame's reachable set (every slot's goal is in it, so the
//! Dijkstra settles exactly that set), which its slots share. Slots whose goals ground on one
//! cell (the region families of one region, most often) share that goal's run, buffers and all:
//! a run depends on the frame's grid and the goal cell alone.

use cofls_bundle::ReasonCode;
use cofls_kernels::dijkstra::{GridDijkstra, PRED_NONE};
use cofls_kernels::grid::reachable_from;
use cofls_schemas::{mask_bits, BevRow, CellSet, CellValues, Family, GeodesicRow, Memo, RasterGeometry, RejectRow, SlotRow};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

pub const NAME: &str = "geodesic";
pub const VERSION: u32 = 2;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeodesicConfig {
    /// Safety radius rho_safe of the cost map.
    pub rho_safe_m: f64,
    /// Cost slope lambda_safe inside the safety radius, per metre.
    pub lambda_safe_per_m: f64,
    /// Potential weights: Phi = w_g D_w on reachable M_eff, w_obs D_obs + b_obs elsewhere.
    pub w_g: f64,
    pub w_obs: f64,
    /// A stop-snap slot whose goal is this close (geodesic) collapses to the agent cell.
    pub stop_snap_radius_m: f64,
    /// An alternative's goal snaps to the nearest reachable cell within this distance.
    pub alternative_snap_radius_m: f64,
}

impl Default for GeodesicConfig {
    fn default() -> Self {
        Self { rho_safe_m: 0.5, lambda_safe_per_m: 10.0, w_g: 1.0, w_obs: 5.0, stop_snap_radius_m: 1.0, alternative_snap_radius_m: 0.5 }
    }
}

impl GeodesicConfig {
    pub fn validate(&self) -> Result<(), String> {
        let all = [self.rho_safe_m, self.lambda_safe_per_m, self.w_obs, self.stop_snap_radius_m, self.alternative_snap_radius_m];
        if all.iter().any(|v| !(v.is_finite() && *v >= 0.0)) || !(self.w_g > 0.0 && self.w_g.is_finite()) {
            return Err("geodesic: parameters must be finite and >= 0, and w_g > 0".into());
        }
        Ok(())
    }
}

/// Reusable buffers of one worker.
#[derive(Default)]
pub struct GeodesicScratch {
    eff: Vec<bool>,
    cost: Vec<f32>,
    reach: Vec<bool>,
    /// The cells reachable from the agent: the cells of every slot's rasters.
    reachable: Arc<CellSet>,
    dijkstra: GridDijkstra,
    /// The runs of the frame by goal cell: slots of a frame often share one (the region
    /// families of a region), and a run is a function of the grid and the goal alone.
    solved: Vec<(usize, Solved)>,
    /// Outputs of the runs that end at the agent cell (D_w, pred, D_m; see `solve_slot`).
    partial: (Vec<f32>, Vec<u8>, Vec<f32>),
}

/// What the stage produced for one frame.
#[derive(Debug, Default)]
pub struct FrameGeodesics {
    pub rows: Vec<GeodesicRow>,
    pub rejects: Vec<RejectRow>,
}

/// Grounds and solves the slots of one frame. `candidates` are that frame's `slots` rows in
/// candidate order; `k_slots` is K (anchor included).
pub fn geodesic_frame(
    bev: &BevRow,
    candidates: &[SlotRow],
    split: &str,
    k_slots: usize,
    g: &RasterGeometry,
    cfg: &GeodesicConfig,
    s: &mut GeodesicScratch,
) -> FrameGeodesics {
    prepare_frame(bev, g, cfg, s);
    let mut out = FrameGeodesics::default();
    let agent = g.idx(bev.agent_row as usize, bev.agent_col as usize);
    for cand in candidates {
        if out.rows.len() >= k_slots {
            break;
        }
        let family = Family::parse(&cand.family);
        let is_anchor = family == Some(Family::Anchor);
        if is_anchor != out.rows.is_empty() {
            // Slot 0 must be the anchor; an alternative before it (or a second anchor) is skipped.
            continue;
        }
        let goal =
            if is_anchor { Ok(anchor_goal(cand, g, &s.reach)) } else { alternative_goal(cand, g, &s.reach, cfg.alternative_snap_radius_m) };
        let solved = goal.and_then(|goal| {
            let row = solve_slot(bev, cand, out.rows.len() as u8, goal, agent, g, cfg, s)?;
            // Goals are chosen among the cells the agent reaches, so this holds by construction;
            // checked all the same, as SPEC states it as the rule.
            if row.agent_d_w.is_finite() {
                Ok(row)
            } else {
                Err(format!("the agent cell does not reach the goal cell ({}, {})", row.goal_row, row.goal_col))
            }
        });
        match solved {
            Ok(row) => out.rows.push(row),
            Err(message) => out.rejects.push(reject(bev, split, cand.candidate, ReasonCode::CandidateGoalUnreachable, message)),
        }
    }
    out
}

fn reject(bev: &BevRow, split: &str, candidate: u16, reason: ReasonCode, message: String) -> RejectRow {
    RejectRow {
        stage: NAME.to_string(),
        split: split.to_string(),
        episode_id: Some(bev.episode_id.clone()),
        frame_idx: Some(bev.frame_idx),
        candidate: Some(candidate),
        reason: reason.as_str().to_string(),
        message,
        file: None,
    }
}

/// M_eff, the safety cost map and the set reachable from the agent cell; the Dijkstra grid of
/// the frame (validated and padded once for all its slots).
fn prepare_frame(bev: &BevRow, g: &RasterGeometry, cfg: &GeodesicConfig, s: &mut GeodesicScratch) {
    let n = g.cells();
    s.eff.clear();
    s.eff.extend(bev.mask.iter().map(|m| m & mask_bits::EFF != 0));
    let (rho, lambda) = (cfg.rho_safe_m as f32, cfg.lambda_safe_per_m as f32);
    s.cost.clear();
    // `max(0, rho - d)` as a compare and select (it vectorises; `f32::max` with its NaN rule
    // does not). D_free is never NaN, and either form gives 0 for it.
    s.cost.extend(bev.d_free.iter().map(|&d| {
        let inside = rho - d;
        1.0 + lambda * if inside > 0.0 { inside } else { 0.0 }
    }));
    s.reach.resize(n, false);
    let agent = g.idx(bev.agent_row as usize, bev.agent_col as usize);
    reachable_from(&s.eff, g.rows, g.cols, agent, &mut s.reach);
    s.reachable = Arc::new(CellSet::from_mask(&s.reach));
    s.solved.clear();
    // Costs are >= 1 and finite by construction, so this cannot fail; if it did (a bug), every
    // run of the frame fails, which `dijkstra_from` handles. The outputs are the reachable
    // cells in row-major order, as in `reachable`.
    let _ = s.dijkstra.prepare_onto(&s.eff, &s.cost, g.rows, g.cols, g.res_m as f32, &s.reach);
}

/// The reachable cell nearest an ego point (ties: lowest row, then column), with its distance:
/// windowed searches of growing radius (the first that finds a cell has found the nearest),
/// then, for points far outside the raster, the whole raster.
fn nearest_reachable(p: [f64; 2], g: &RasterGeometry, reach: &[bool]) -> Option<(usize, f64)> {
    let mut radius_m = 8.0 * g.res_m;
    while radius_m < 4.0 * g.x_max_m {
        if let Some(found) = nearest_reachable_within(p, g, reach, radius_m) {
            return Some(found);
        }
        radius_m *= 2.0;
    }
    nearest_reachable_in(p, g, reach, 0..g.rows, 0..g.cols)
}

/// [`nearest_reachable`] if that cell is within `radius_m` of `p`. It lies in the window of rows
/// and columns whose centres are within the radius (plus a cell), as does every cell tied with
/// it, so a row-major scan of the window finds the same cell as a scan of the whole raster.
fn nearest_reachable_within(p: [f64; 2], g: &RasterGeometry, reach: &[bool], radius_m: f64) -> Option<(usize, f64)> {
    let span = |centre_cells: f64, len: usize| {
        let lo = (centre_cells - radius_m / g.res_m - 1.0).floor().clamp(0.0, len as f64) as usize;
        let hi = (centre_cells + radius_m / g.res_m + 2.0).ceil().clamp(0.0, len as f64) as usize;
        lo..hi
    };
    let rows = span(p[0] / g.res_m, g.rows);
    let cols = span(p[1] / g.res_m + g.k as f64, g.cols);
    nearest_reachable_in(p, g, reach, rows, cols).filter(|&(_, d)| d <= radius_m)
}

fn nearest_reachable_in(
    p: [f64; 2],
    g: &RasterGeometry,
    reach: &[bool],
    rows: std::ops::Range<usize>,
    cols: std::ops::Range<usize>,
) -> Option<(usize, f64)> {
    let mut best: Option<(f64, usize)> = None;
    for r in rows {
        for c in cols.clone() {
            let i = g.idx(r, c);
            if !reach[i] {
                continue;
            }
            let (x, y) = g.center(r, c);
            let d2 = (x - p[0]).powi(2) + (y - p[1]).powi(2);
            if best.is_none_or(|b| d2 < b.0) {
                best = Some((d2, i));
            }
        }
    }
    best.map(|(d2, i)| (i, d2.sqrt()))
}

/// The anchor's goal: walking the remaining sub-path every res, the last sample whose cell is
/// reachable before the first one that is not; if even the first is not, the reachable cell
/// nearest the sub-goal.
pub fn anchor_goal(cand: &SlotRow, g: &RasterGeometry, reach: &[bool]) -> usize {
    let path: Vec<[f64; 2]> = if cand.subpath_ego.is_empty() {
        vec![cand.goal_ego.map(f64::from)]
    } else {
        cand.subpath_ego.iter().map(|p| p.map(f64::from)).collect()
    };
    let in_reach = |p: [f64; 2]| g.cell_of(p[0], p[1]).map(|(r, c)| g.idx(r, c)).filter(|&i| reach[i]);
    let mut last_inside = None;
    'walk: for (k, w) in path.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]);
        let steps = (len / g.res_m).ceil().max(1.0) as usize;
        for j in usize::from(k > 0)..=steps {
            let t = j as f64 / steps as f64;
            match in_reach([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]) {
                Some(i) => last_inside = Some(i),
                None => break 'walk,
            }
        }
    }
    if path.len() == 1 {
        last_inside = in_reach(path[0]);
    }
    let sub_goal = path[path.len() - 1];
    last_inside.or_else(|| nearest_reachable(sub_goal, g, reach).map(|(i, _)| i)).unwrap_or_else(|| g.idx(0, g.k))
}

fn alternative_goal(cand: &SlotRow, g: &RasterGeometry, reach: &[bool], radius_m: f64) -> Result<usize, String> {
    let goal = cand.goal_ego.map(f64::from);
    let limit_m = radius_m + 1e-9;
    match nearest_reachable(goal, g, reach) {
        Some((i, d)) if d <= limit_m => Ok(i),
        Some((_, d)) => {
            Err(format!("goal ({:.2}, {:.2}) m is {d:.2} m from the nearest reachable cell (limit {radius_m} m)", goal[0], goal[1]))
        }
        None => Err("no reachable cell".into()),
    }
}

/// D_w, D_m and the predecessor codes on the reachable cells (in the set's order), held by
/// every slot of the frame with this goal.
#[derive(Clone)]
struct Solved {
    d_w: Arc<Vec<f32>>,
    d_m: Arc<Vec<f32>>,
    pred: Arc<Vec<u8>>,
}

/// The run from `goal` on the frame's grid: the frame's earlier one from that goal if any.
fn dijkstra_from(goal: usize, s: &mut GeodesicScratch) -> Solved {
    if let Some((_, solved)) = s.solved.iter().find(|(g, _)| *g == goal) {
        return solved.clone();
    }
    let (mut d_w, mut pred, mut d_m) = (Vec::new(), Vec::new(), Vec::new());
    // On the frame's grid, prepared onto the reachable set, the solver fails only for an
    // impassable goal or one whose component is not the agent's (goals are reachable cells, so
    // neither happens but through a bug), and a failure leaves every cell unreachable rather
    // than panicking. D_m = res * D_pix comes with the run (the grid was prepared with `res` as
    // f32).
    if s.dijkstra.run_onto(goal, &mut d_w, &mut pred, &mut d_m).is_err() {
        let m = s.reachable.len();
        (d_w, pred, d_m) = (vec![f32::INFINITY; m], vec![PRED_NONE; m], vec![f32::INFINITY; m]);
    }
    let solved = Solved { d_w: Arc::new(d_w), d_m: Arc::new(d_m), pred: Arc::new(pred) };
    s.solved.push((goal, solved.clone()));
    solved
}

/// Whether the tree path from `goal` to `agent` may be `radius_m` long or shorter: it is never
/// shorter than the straight line between their cell centres (every step is at least as long as
/// its displacement; the margin covers the f32 sums).
fn may_be_within(goal: usize, agent: usize, g: &RasterGeometry, radius_m: f64) -> bool {
    let (a, b) = (g.center(goal / g.cols, goal % g.cols), g.center(agent / g.cols, agent % g.cols));
    (a.0 - b.0).hypot(a.1 - b.1) <= radius_m * (1.0 + 1e-3) + g.res_m
}

/// The agent's D_m from `goal`, by a run that ends once the agent settles (+inf if the run
/// fails, as a whole run's would).
fn agent_d_m_early(goal: usize, agent: usize, agent_at: usize, s: &mut GeodesicScratch) -> f64 {
    let p = &mut s.partial;
    match s.dijkstra.run_onto_until(goal, agent, &mut p.0, &mut p.1, &mut p.2) {
        Ok(()) => p.2.get(agent_at).map_or(f64::INFINITY, |&d| f64::from(d)),
        Err(_) => f64::INFINITY,
    }
}

/// A raster of the slot from its values on the reachable set.
fn on_cells<T: Copy>(fill: T, set: &Arc<CellSet>, values: Arc<Vec<T>>) -> Result<CellValues<T>, String> {
    CellValues::on_cells_shared(fill, set, values).map_err(|e| e.to_string())
}

/// The largest finite value (0 if none) of non-NaN distances. Eight independent running maxima
/// (a maximum is exact, so the order does not matter): the compiler keeps them in one vector
/// register, where a single accumulator is a serial chain it may not reorder.
#[inline(never)]
fn max_finite(d: &[f32]) -> f32 {
    let finite_or_zero = |x: f32| if x < f32::INFINITY { x } else { 0.0 };
    let select_max = |m: f32, x: f32| if x > m { x } else { m };
    let mut lanes = [0f32; 8];
    let chunks = d.chunks_exact(8);
    let tail = chunks.remainder().iter().fold(0f32, |m, &x| select_max(m, finite_or_zero(x)));
    for chunk in chunks {
        for (m, &x) in lanes.iter_mut().zip(chunk) {
            *m = select_max(*m, finite_or_zero(x));
        }
    }
    lanes.iter().fold(tail, |m, &x| select_max(m, x))
}

#[allow(clippy::too_many_arguments)]
fn solve_slot(
    bev: &BevRow,
    cand: &SlotRow,
    slot: u8,
    goal: usize,
    agent: usize,
    g: &RasterGeometry,
    cfg: &GeodesicConfig,
    s: &mut GeodesicScratch,
) -> Result<GeodesicRow, String> {
    // The agent cell is in M_eff (bev's invariant), hence in the set reachable from it.
    let agent_at = s.reachable.position(agent).ok_or("the agent cell is not effective free space")?;
    let radius_m = cfg.stop_snap_radius_m;
    // A stop-snap goal that may be within the radius: the agent's D_m first, from a run that
    // ends once the agent settles, so that a slot that snaps makes one whole run (from the
    // agent) instead of two. One that does not snap is decided again on its whole run's D_m
    // (the same value but where that run restarts on the heap after the agent settled), so no
    // stored row holds a stop-snap D_m within the radius.
    let snaps_early =
        cand.stop_snap && goal != agent && may_be_within(goal, agent, g, radius_m) && agent_d_m_early(goal, agent, agent_at, s) <= radius_m;
    let mut goal = if snaps_early { agent } else { goal };
    let mut sol = dijkstra_from(goal, s);
    let stop_snapped = snaps_early || (cand.stop_snap && f64::from(sol.d_m[agent_at]) <= radius_m);
    if stop_snapped && goal != agent {
        goal = agent;
        sol = dijkstra_from(goal, s);
    }
    let w_g = cfg.w_g as f32;
    let max_dw = max_finite(&sol.d_w);
    let (agent_d_w, agent_d_m) = (sol.d_w[agent_at], sol.d_m[agent_at]);
    let set = &s.reachable;
    let (d_w, d_m) = (on_cells(f32::INFINITY, set, sol.d_w)?, on_cells(f32::INFINITY, set, sol.d_m)?);
    let pred = on_cells(PRED_NONE, set, sol.pred)?;
    // The reachable set lies in M_eff (a flood fill over it): of the same size, it is all of it.
    let all_of_eff = set.len() == bev.n_eff as usize;
    let nearest_reachable = if all_of_eff { bev.nearest_eff.clone() } else { Memo::none() };
    Ok(GeodesicRow {
        episode_id: bev.episode_id.clone(),
        frame_idx: bev.frame_idx,
        slot,
        candidate: cand.candidate,
        family: cand.family.clone(),
        agent_row: bev.agent_row,
        agent_col: bev.agent_col,
        goal_row: (goal / g.cols) as u16,
        goal_col: (goal % g.cols) as u16,
        stop_snapped,
        agent_d_w,
        agent_d_m,
        w_g,
        w_obs: cfg.w_obs as f32,
        b_obs: w_g * max_dw + 1.0,
        d_w,
        d_m,
        pred,
        nearest_reachable,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn max_finite_is_the_largest_finite_value() {
        for n in [0usize, 1, 7, 8, 9, 23, 64, 101] {
            let d: Vec<f32> = (0..n).map(|i| if i % 3 == 0 { f32::INFINITY } else { ((i * 37) % 101) as f32 * 0.25 }).collect();
            let want = d.iter().copied().filter(|x| x.is_finite()).fold(0f32, f32::max);
            assert_eq!(max_finite(&d), want, "n {n}");
        }
        assert_eq!(max_finite(&[f32::INFINITY; 20]), 0.0);
    }

    fn splitmix(state: &mut u64) -> u64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    #[test]
    fn windowed_nearest_agrees_with_the_full_scan() {
        let g = RasterGeometry::new(2.0, 0.1, std::f64::consts::FRAC_PI_2, 2.0).unwrap();
        let mut state = 7u64;
        let mut unit = || (splitmix(&mut state) >> 11) as f64 / (1u64 << 53) as f64;
        for trial in 0..2000 {
            let density = [0.0, 0.002, 0.02, 0.3, 1.0][trial % 5];
            let reach: Vec<bool> = (0..g.cells()).map(|_| unit() < density).collect();
            // Points on cell centres and edges (ties), inside and beyond the raster.
            let p = if trial % 3 == 0 {
                [(unit() * 24.0).round() * 0.05 - 0.1, (unit() * 88.0).round() * 0.05 - 2.2]
            } else {
                [unit() * 2.6 - 0.3, unit() * 4.6 - 2.3]
            };
            // Some far beyond the raster (the growing windows give up and scan it all).
            let p = if trial % 11 == 0 { [p[0] * 10.0, p[1] * 10.0] } else { p };
            let radius_m = [0.0, 0.05, 0.1, 0.5, 3.0][trial % 7 % 5] + 1e-9;
            let full_scan = nearest_reachable_in(p, &g, &reach, 0..g.rows, 0..g.cols);
            let expected = full_scan.filter(|&(_, d)| d <= radius_m);
            assert_eq!(nearest_reachable_within(p, &g, &reach, radius_m), expected, "{p:?} r {radius_m}");
            assert_eq!(nearest_reachable(p, &g, &reach), full_scan, "{p:?}");
        }
    }
}
