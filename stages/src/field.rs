//! Stage 5, field: the stored velocity field of a slot (SPEC 5.5).
//!
//! Inputs: a slot's `geodesic` row and its frame's `bev` row. Output: one `fields` row, V of shape
//! (rows, cols, 2) with components (v_fwd, v_lft), computed in f32 and stored as f16 or f32.
//!
//! On reachable cells (finite D_w): u = -grad Phi / (|grad Phi| + eps) with Phi = w_g D_w, the
//! gradient taken from reachable values only (central differences where both neighbours on an
//! axis are reachable, one-sided where one is; where an axis has none, or the gradient vanishes,
//! the unit step toward the predecessor), and V = D_m u / v_norm. Elsewhere (obstacles, unseen
//! cells, M_eff cells not connected to the agent): V = s_esc u with u the unit vector toward the
//! nearest reachable cell, which is -grad D_obs where D_obs is differentiable and all of M_eff
//! is reachable (the common case), and of the EDT of the slot's unreachable set otherwise.
//!
//! Invariants: V = 0 at the goal (D_m = 0), hence at the agent cell of a stop-snapped slot; |u| is
//! 1 (up to eps) on every reachable cell but the goal and on every unreachable cell.

use cofls_kernels::dijkstra::{PRED_NONE, STEPS};
use cofls_kernels::edt::Edt;
use cofls_schemas::{FieldRow, FieldValues, GeodesicRow, RasterGeometry};
use half::f16;
use serde::{Deserialize, Serialize};

pub const NAME: &str = "field";
pub const VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StoredDtype {
    F16,
    F32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FieldConfig {
    /// Escape magnitude s_esc outside reachable M_eff, in stored units.
    pub escape_speed: f64,
    /// Normaliser of stored velocities (V = D_m u / v_norm); SPEC: v_norm = x_max.
    pub v_norm: f64,
    pub epsilon: f64,
    pub dtype: StoredDtype,
}

impl Default for FieldConfig {
    fn default() -> Self {
        Self { escape_speed: 1.0, v_norm: 5.0, epsilon: 1e-8, dtype: StoredDtype::F16 }
    }
}

impl FieldConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.v_norm > 0.0 && self.escape_speed >= 0.0 && self.epsilon > 0.0) {
            return Err("field: v_norm and epsilon must be > 0, escape_speed >= 0".into());
        }
        Ok(())
    }
}

/// Reusable buffers of one worker; the nearest-reachable map is cached per reachable set, which
/// all slots of a frame share.
#[derive(Default)]
pub struct FieldScratch {
    reach: Vec<bool>,
    cached_reach: Vec<bool>,
    nearest: Vec<u32>,
    dist: Vec<f32>,
    edt: Edt,
}

/// The velocity field of one slot, in f32 (components interleaved (v_fwd, v_lft)).
pub fn velocity_field(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) -> Vec<f32> {
    let n = g.cells();
    s.reach.clear();
    s.reach.extend(geo.d_w.iter().map(|d| d.is_finite()));
    if s.cached_reach != s.reach {
        s.nearest.resize(n, u32::MAX);
        s.dist.resize(n, 0.0);
        s.edt.run(&s.reach, g.rows, g.cols, &mut s.dist, Some(&mut s.nearest));
        s.cached_reach.clone_from(&s.reach);
    }
    let mut v = vec![0f32; 2 * n];
    let inv_norm = (1.0 / cfg.v_norm) as f32;
    let esc = cfg.escape_speed as f32;
    for r in 0..g.rows {
        for c in 0..g.cols {
            let i = r * g.cols + c;
            let u = if s.reach[i] { descent_direction(geo, g, r, c, cfg.epsilon as f32) } else { escape_direction(s.nearest[i], g, r, c) };
            let scale = if s.reach[i] { geo.d_m[i] * inv_norm } else { esc };
            v[2 * i] = scale * u[0];
            v[2 * i + 1] = scale * u[1];
        }
    }
    v
}

/// Unit step from (r, c) toward its predecessor, as (v_fwd, v_lft); zero at the goal.
fn predecessor_direction(pred: u8) -> [f32; 2] {
    if pred == PRED_NONE {
        return [0.0, 0.0];
    }
    let (dr, dc) = STEPS[pred as usize];
    let norm = (f32::from(dr).powi(2) + f32::from(dc).powi(2)).sqrt();
    [f32::from(dr) / norm, f32::from(dc) / norm]
}

/// One component of grad D_w at (r, c) from reachable neighbours `lo` and `hi` along an axis.
fn axis_gradient(d_w: &[f32], center: usize, lo: Option<usize>, hi: Option<usize>, res: f32) -> Option<f32> {
    let ok = |j: Option<usize>| j.filter(|&j| d_w[j].is_finite());
    match (ok(lo), ok(hi)) {
        (Some(a), Some(b)) => Some((d_w[b] - d_w[a]) / (2.0 * res)),
        (None, Some(b)) => Some((d_w[b] - d_w[center]) / res),
        (Some(a), None) => Some((d_w[center] - d_w[a]) / res),
        (None, None) => None,
    }
}

/// -grad Phi / (|grad Phi| + eps) on a reachable cell, Phi = w_g D_w.
fn descent_direction(geo: &GeodesicRow, g: &RasterGeometry, r: usize, c: usize, eps: f32) -> [f32; 2] {
    let i = r * g.cols + c;
    let res = g.res_m as f32;
    let up = (r + 1 < g.rows).then(|| i + g.cols);
    let down = (r > 0).then(|| i - g.cols);
    let left = (c + 1 < g.cols).then(|| i + 1);
    let right = (c > 0).then(|| i - 1);
    let gx = axis_gradient(&geo.d_w, i, down, up, res);
    let gy = axis_gradient(&geo.d_w, i, right, left, res);
    let (Some(gx), Some(gy)) = (gx, gy) else { return predecessor_direction(geo.pred[i]) };
    let (gx, gy) = (geo.w_g * gx, geo.w_g * gy);
    let norm = (gx * gx + gy * gy).sqrt();
    if norm <= eps {
        return predecessor_direction(geo.pred[i]);
    }
    [-gx / (norm + eps), -gy / (norm + eps)]
}

/// Unit vector from (r, c) to its nearest reachable cell; zero when nothing is reachable.
fn escape_direction(nearest: u32, g: &RasterGeometry, r: usize, c: usize) -> [f32; 2] {
    if nearest == u32::MAX {
        return [0.0, 0.0];
    }
    let (nr, nc) = (nearest as usize / g.cols, nearest as usize % g.cols);
    let (dx, dy) = (nr as f32 - r as f32, nc as f32 - c as f32);
    let norm = (dx * dx + dy * dy).sqrt();
    if norm == 0.0 {
        return [0.0, 0.0];
    }
    [dx / norm, dy / norm]
}

/// The stored `fields` row of a slot.
pub fn field_row(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) -> FieldRow {
    let v = velocity_field(geo, g, cfg, s);
    let field = match cfg.dtype {
        StoredDtype::F32 => FieldValues::F32(v),
        StoredDtype::F16 => FieldValues::F16(v.iter().map(|&x| f16::from_f32(x)).collect()),
    };
    FieldRow { episode_id: geo.episode_id.clone(), frame_idx: geo.frame_idx, slot: geo.slot, candidate: geo.candidate, field }
}
