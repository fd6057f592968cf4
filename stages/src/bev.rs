//! Stage 3, bev: the ego BEV raster of a frame (SPEC 5.3).
//!
//! Inputs: the frame's pose, its decoded depth image, the scene's navmesh index, the sensor and
//! the raster geometry. Outputs: one `bev` row per frame with M_free (navmesh triangles
//! scanline-rasterised, height within tolerance of the agent's floor), M_vis (in-sector cells no
//! farther than the depth-derived free range of their image column, plus margin, dilated),
//! M_eff = M_free and M_vis, the exact EDTs D_free (to the nearest cell outside M_eff) and D_obs
//! (to the nearest M_eff cell, with the nearest cells themselves as an in-memory memo for the
//! field stage), and the agent cell; or a reject when no M_eff cell lies within
//! the search radius of the agent ("insufficient local BEV support").
//!
//! Invariants: D_free = 0 exactly outside M_eff and D_obs = 0 exactly inside; the agent cell is
//! in M_eff; all arrays are row-major over the raster geometry.

use cofls_bundle::ReasonCode;
use cofls_kernels::edt::Edt;
use cofls_kernels::grid::dilate8;
use cofls_schemas::{mask_bits, BevRow, FrameRow, Memo, RasterGeometry, RejectRow};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

use crate::camera::Camera;
use crate::navindex::NavIndex;
use crate::pose::Pose;

pub const NAME: &str = "bev";
pub const VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BevConfig {
    /// Forward extent of the raster and radius of the sector (z_max = x_max).
    pub x_max_m: f64,
    /// Cell size.
    pub res_m: f64,
    /// A navmesh triangle counts at a cell if its height there is this close to the agent's floor.
    pub height_tolerance_m: f64,
    /// Slack added to the depth-derived free range.
    pub visibility_margin_m: f64,
    /// Half-height of the band of depth rows around the horizon: max(min, H_img / divisor).
    pub horizon_band_min_rows: u32,
    pub horizon_band_divisor: u32,
    /// Dilation of the visible mask, in cells.
    pub visibility_dilation_cells: u32,
    /// Radius in which an agent outside M_eff looks for the nearest M_eff cell.
    pub agent_cell_search_m: f64,
}

impl Default for BevConfig {
    fn default() -> Self {
        Self {
            x_max_m: 5.0,
            res_m: 0.1,
            height_tolerance_m: 0.5,
            visibility_margin_m: 0.1,
            horizon_band_min_rows: 2,
            horizon_band_divisor: 14,
            visibility_dilation_cells: 1,
            agent_cell_search_m: 0.3,
        }
    }
}

impl BevConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.res_m > 0.0 && self.x_max_m >= 10.0 * self.res_m && self.x_max_m <= 50.0) {
            return Err(format!(
                "bev: need 0 < res_m and 10 * res_m <= x_max_m <= 50 (got res_m {}, x_max_m {})",
                self.res_m, self.x_max_m
            ));
        }
        if self.horizon_band_divisor == 0 || !(self.height_tolerance_m > 0.0) || !(self.agent_cell_search_m >= 0.0) {
            return Err("bev: horizon_band_divisor and height_tolerance_m must be positive, agent_cell_search_m >= 0".into());
        }
        Ok(())
    }
}

/// Per-run precomputation: the cells that lie in the sector (as runs of row-major indices), and
/// for every cell its range and the image column that sees it.
pub struct BevContext {
    pub geometry: RasterGeometry,
    pub camera: Camera,
    pub cfg: BevConfig,
    /// Maximal runs `start..end` of consecutive in-sector cells, ascending.
    sector_runs: Vec<std::ops::Range<usize>>,
    range_m: Vec<f32>,
    column: Vec<u16>,
}

impl BevContext {
    pub fn new(geometry: RasterGeometry, camera: Camera, cfg: BevConfig) -> Self {
        let n = geometry.cells();
        let (mut in_sector, mut range_m, mut column) = (vec![false; n], vec![0f32; n], vec![0u16; n]);
        let half_fov = 0.5 * camera.hfov_rad;
        for r in 0..geometry.rows {
            for c in 0..geometry.cols {
                let (x, y) = geometry.center(r, c);
                let range = x.hypot(y);
                let theta = if range == 0.0 { 0.0 } else { y.atan2(x) };
                let i = geometry.idx(r, c);
                // A small epsilon keeps cells exactly on the sector's edges inside it.
                in_sector[i] = x >= 0.0 && theta.abs() <= half_fov + 1e-9 && range <= geometry.x_max_m + 1e-9;
                range_m[i] = range as f32;
                column[i] = camera.column_of_bearing(theta) as u16;
            }
        }
        Self { geometry, camera, cfg, sector_runs: true_runs(&in_sector), range_m, column }
    }
}

/// Reusable buffers of one worker.
#[derive(Default)]
pub struct BevScratch {
    free: Vec<bool>,
    vis: Vec<bool>,
    vis_dilated: Vec<bool>,
    eff: Vec<bool>,
    not_eff: Vec<bool>,
    tris: Vec<u32>,
    tri_seen: Vec<bool>,
    edt: Edt,
}

/// The BEV of one frame, or the reject that says why it has none.
pub fn bev_frame(frame: &FrameRow, depth_mm: &[u16], nav: &NavIndex, ctx: &BevContext, s: &mut BevScratch) -> Result<BevRow, RejectRow> {
    let g = &ctx.geometry;
    let n = g.cells();
    let pose = Pose { position: frame.position.map(f64::from), yaw_rad: f64::from(frame.yaw_rad) };
    rasterize_free(&pose, nav, ctx, s);
    let free_range = column_free_ranges(depth_mm, ctx);
    mark_visible(&free_range, ctx, s);
    s.eff.clear();
    s.eff.extend(s.free.iter().zip(&s.vis).map(|(&free, &vis)| free & vis));
    let Some((agent_row, agent_col)) = agent_cell(&s.eff, g, ctx.cfg.agent_cell_search_m) else {
        return Err(RejectRow {
            stage: NAME.to_string(),
            split: frame.split.clone(),
            episode_id: Some(frame.episode_id.clone()),
            frame_idx: Some(frame.frame_idx),
            candidate: None,
            reason: ReasonCode::InsufficientLocalBevSupport.as_str().to_string(),
            message: format!("no effective free cell within {} m of the agent", ctx.cfg.agent_cell_search_m),
            file: None,
        });
    };
    let res = g.res_m as f32;
    s.not_eff.clear();
    s.not_eff.extend(s.eff.iter().map(|e| !e));
    let mut d_free = vec![0f32; n];
    let mut d_obs = vec![0f32; n];
    // D_obs's sites are the field's escape sites when all of M_eff is reachable (nearly every
    // frame): kept for it, at a fraction of the cost of its own EDT.
    let mut nearest_eff = vec![[0i16; 2]; n];
    s.edt.run(&s.not_eff, g.rows, g.cols, res, &mut d_free);
    s.edt.run_offsets(&s.eff, g.rows, g.cols, res, &mut d_obs, &mut nearest_eff);
    let mask: Vec<u8> = s
        .free
        .iter()
        .zip(&s.vis)
        .map(|(&free, &vis)| u8::from(free) * mask_bits::FREE + u8::from(vis) * mask_bits::VIS + u8::from(free & vis) * mask_bits::EFF)
        .collect();
    let count = |cells: &[bool]| cells.iter().filter(|&&b| b).count() as u32;
    Ok(BevRow {
        episode_id: frame.episode_id.clone(),
        frame_idx: frame.frame_idx,
        agent_row: agent_row as u16,
        agent_col: agent_col as u16,
        n_free: count(&s.free),
        n_vis: count(&s.vis),
        n_eff: count(&s.eff),
        mask,
        d_free,
        d_obs,
        nearest_eff: Memo::new(Arc::new(nearest_eff)),
    })
}

/// M_free: cells whose centre lies in a navmesh triangle at the agent's floor level.
fn rasterize_free(pose: &Pose, nav: &NavIndex, ctx: &BevContext, s: &mut BevScratch) {
    let g = &ctx.geometry;
    s.free.clear();
    s.free.resize(g.cells(), false);
    let (lo, hi) = raster_world_box(pose, g);
    // Unsorted: M_free is a union (every triangle only sets cells), so the order is immaterial.
    nav.triangles_in_box(lo, hi, &mut s.tris, &mut s.tri_seen);
    let floor_y = pose.position[1];
    let tol = ctx.cfg.height_tolerance_m;
    let inv_res = 1.0 / g.res_m;
    let ego_from_world = pose.ego_from_world_basis();
    for &t in &s.tris {
        let tri = &nav.triangles[t as usize];
        let heights = tri.map(|v| v[1] - floor_y);
        if heights.iter().all(|&h| h > tol) || heights.iter().all(|&h| h < -tol) {
            continue;
        }
        let cells = tri.map(|v| {
            let e = ego_from_world.apply(v);
            [e[0] * inv_res, e[1] * inv_res + g.k as f64]
        });
        if outside_raster(&cells, g) {
            continue;
        }
        let free = &mut s.free;
        // Heights interpolate linearly, so a triangle whose corners are all within tolerance is
        // within it everywhere; otherwise its plane is evaluated per cell.
        let flat = heights.iter().all(|h| h.abs() <= tol);
        let plane = HeightPlane::new(&cells, &heights);
        cofls_kernels::raster::triangle_row_spans(cells, g.rows, g.cols, |r, c_lo, c_hi| {
            let Some(span) = free.get_mut(r * g.cols + c_lo..=r * g.cols + c_hi) else { return };
            match (flat, &plane) {
                (true, _) => span.fill(true),
                (false, Some(p)) => {
                    for (c, cell) in (c_lo..).zip(span.iter_mut()) {
                        *cell |= p.at(r as f64, c as f64).abs() <= tol;
                    }
                }
                (false, None) => {}
            }
        });
    }
}

/// The height above the agent's floor over a triangle, as a plane in cell coordinates.
struct HeightPlane {
    h0: f64,
    r0: f64,
    c0: f64,
    dh_dr: f64,
    dh_dc: f64,
}

impl HeightPlane {
    fn new(cells: &[[f64; 2]; 3], heights: &[f64; 3]) -> Option<Self> {
        let (a, b, c) = (cells[0], cells[1], cells[2]);
        let (ur, uc, uh) = (b[0] - a[0], b[1] - a[1], heights[1] - heights[0]);
        let (vr, vc, vh) = (c[0] - a[0], c[1] - a[1], heights[2] - heights[0]);
        let det = ur * vc - uc * vr;
        if det == 0.0 {
            return None;
        }
        Some(Self { h0: heights[0], r0: a[0], c0: a[1], dh_dr: (uh * vc - uc * vh) / det, dh_dc: (ur * vh - uh * vr) / det })
    }

    fn at(&self, r: f64, c: f64) -> f64 {
        self.h0 + self.dh_dr * (r - self.r0) + self.dh_dc * (c - self.c0)
    }
}

/// Whether a triangle in cell coordinates misses the raster entirely (the world query box is
/// axis-aligned in the world, so it holds triangles beside the rotated raster).
fn outside_raster(cells: &[[f64; 2]; 3], g: &RasterGeometry) -> bool {
    let (rmin, rmax) =
        (cells.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min), cells.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max));
    let (cmin, cmax) =
        (cells.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min), cells.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max));
    rmax < -0.5 || rmin > g.rows as f64 - 0.5 || cmax < -0.5 || cmin > g.cols as f64 - 0.5
}

/// World XZ bounding box of the raster rectangle (plus a cell of margin).
fn raster_world_box(pose: &Pose, g: &RasterGeometry) -> ([f64; 2], [f64; 2]) {
    let m = g.res_m;
    let corners = [[-m, -g.x_max_m - m], [-m, g.x_max_m + m], [g.x_max_m + m, -g.x_max_m - m], [g.x_max_m + m, g.x_max_m + m]];
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for c in corners {
        let w = pose.world_xz_from_ego(c);
        lo = [lo[0].min(w[0]), lo[1].min(w[1])];
        hi = [hi[0].max(w[0]), hi[1].max(w[1])];
    }
    (lo, hi)
}

/// Per image column: the minimum valid horizontal range over the horizon band, or z_max when the
/// column has no valid depth there.
pub fn column_free_ranges(depth_mm: &[u16], ctx: &BevContext) -> Vec<f64> {
    let cam = &ctx.camera;
    let (w, h) = (cam.width as usize, cam.height as usize);
    let half = (ctx.cfg.horizon_band_min_rows as usize).max(h / ctx.cfg.horizon_band_divisor as usize);
    let (top, bottom) = ((h / 2).saturating_sub(half), (h / 2 + half).min(h));
    // Minimum over the band in raw millimetres, row by row (contiguous reads); invalid samples
    // (0, or below the sensor's minimum) never win.
    let min_valid_mm = (cam.depth_min_m * 1000.0).ceil().max(1.0) as u16;
    let mut col_min = vec![u16::MAX; w];
    for row in depth_mm[top * w..bottom * w].chunks_exact(w) {
        for (m, &d) in col_min.iter_mut().zip(row) {
            // A select and a minimum, not a branch per sample: it vectorises.
            *m = (*m).min(if d >= min_valid_mm { d } else { u16::MAX });
        }
    }
    let z_max = ctx.geometry.x_max_m;
    col_min
        .iter()
        .enumerate()
        .map(|(u, &mm)| match cam.depth_m(mm) {
            Some(z) if mm != u16::MAX => cam.horizontal_range(u as u32, z),
            _ => z_max,
        })
        .collect()
}

/// The maximal runs of true values of `mask`, ascending.
fn true_runs(mask: &[bool]) -> Vec<std::ops::Range<usize>> {
    let mut runs = Vec::new();
    let mut start = None;
    for (i, &m) in mask.iter().chain([&false]).enumerate() {
        match (m, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push(s..i);
                start = None;
            }
            _ => {}
        }
    }
    runs
}

/// M_vis: in-sector cells within their column's free range plus margin, then dilated.
fn mark_visible(free_range: &[f64], ctx: &BevContext, s: &mut BevScratch) {
    let g = &ctx.geometry;
    let n = g.cells();
    let margin = ctx.cfg.visibility_margin_m;
    let limits: Vec<f64> = free_range.iter().map(|r| r + margin).collect();
    s.vis.clear();
    s.vis.resize(n, false);
    // Only the sector's cells are tested (most of the raster lies outside it).
    for run in &ctx.sector_runs {
        let cells = s.vis[run.clone()].iter_mut().zip(&ctx.range_m[run.clone()]).zip(&ctx.column[run.clone()]);
        for ((vis, &range), &column) in cells {
            *vis = limits.get(usize::from(column)).is_some_and(|&limit| f64::from(range) <= limit);
        }
    }
    for _ in 0..ctx.cfg.visibility_dilation_cells {
        s.vis_dilated.resize(n, false);
        dilate8(&s.vis, g.rows, g.cols, &mut s.vis_dilated);
        std::mem::swap(&mut s.vis, &mut s.vis_dilated);
    }
}

/// (0, K) if it is effective free space, else the nearest M_eff cell within `search_m`
/// (ties: lowest row, then lowest column).
pub fn agent_cell(eff: &[bool], g: &RasterGeometry, search_m: f64) -> Option<(usize, usize)> {
    let (r0, c0) = g.origin_cell();
    if eff[g.idx(r0, c0)] {
        return Some((r0, c0));
    }
    let reach = (search_m / g.res_m + 1e-9).floor() as usize;
    let reach2 = (search_m / g.res_m + 1e-9).powi(2);
    let mut best: Option<(usize, usize, usize)> = None;
    for r in 0..=reach.min(g.rows - 1) {
        for c in c0.saturating_sub(reach)..=(c0 + reach).min(g.cols - 1) {
            let d2 = r * r + c.abs_diff(c0).pow(2);
            if (d2 as f64) <= reach2 && eff[g.idx(r, c)] && best.is_none_or(|b| d2 < b.0) {
                best = Some((d2, r, c));
            }
        }
    }
    best.map(|(_, r, c)| (r, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn true_runs_are_the_maximal_runs() {
        let mask = |bits: &str| bits.chars().map(|c| c == '1').collect::<Vec<bool>>();
        assert_eq!(true_runs(&mask("")), Vec::<std::ops::Range<usize>>::new());
        assert_eq!(true_runs(&mask("000")), vec![]);
        assert_eq!(true_runs(&mask("111")), vec![0..3]);
        assert_eq!(true_runs(&mask("0110100111")), vec![1..3, 4..5, 7..10]);
        assert_eq!(true_runs(&mask("1")), vec![0..1]);
    }
}
