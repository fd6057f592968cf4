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
use half::{f16, slice::HalfFloatSliceExt};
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

/// Reusable buffers of one worker. The escape directions depend only on the reachable set,
/// which all slots of a frame share, so they are cached per reachable set.
#[derive(Default)]
pub struct FieldScratch {
    reach: Vec<bool>,
    cached_reach: Vec<bool>,
    /// Unit vectors (v_fwd, v_lft) toward the nearest reachable cell; zero on reachable cells.
    escape: Vec<f32>,
    nearest: Vec<u32>,
    dist: Vec<f32>,
    edt: Edt,
}

impl FieldScratch {
    fn update_escape(&mut self, g: &RasterGeometry) {
        if self.cached_reach == self.reach {
            return;
        }
        let n = g.cells();
        self.nearest.resize(n, u32::MAX);
        self.dist.resize(n, 0.0);
        self.edt.run(&self.reach, g.rows, g.cols, &mut self.dist, Some(&mut self.nearest));
        self.escape.clear();
        self.escape.resize(2 * n, 0.0);
        for i in 0..n {
            if !self.reach[i] {
                let u = escape_direction(self.nearest[i], g, i / g.cols, i % g.cols);
                self.escape[2 * i] = u[0];
                self.escape[2 * i + 1] = u[1];
            }
        }
        self.cached_reach.clone_from(&self.reach);
    }
}

/// The velocity field of one slot, in f32 (components interleaved (v_fwd, v_lft)).
pub fn velocity_field(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) -> Vec<f32> {
    s.reach.clear();
    s.reach.extend(geo.d_w.iter().map(|d| d.is_finite()));
    s.update_escape(g);
    let esc = cfg.escape_speed as f32;
    let mut v: Vec<f32> = s.escape.iter().map(|e| esc * e).collect();
    let inv_norm = (1.0 / cfg.v_norm) as f32;
    let grad = Gradient { d_w: &geo.d_w, rows: g.rows, cols: g.cols, inv_res: (1.0 / g.res_m) as f32 };
    for i in (0..g.cells()).filter(|&i| s.reach[i]) {
        let u = match grad.at(i) {
            Some((gx, gy)) => {
                let (gx, gy) = (geo.w_g * gx, geo.w_g * gy);
                let norm = (gx * gx + gy * gy).sqrt();
                let eps = cfg.epsilon as f32;
                if norm <= eps {
                    predecessor_direction(geo.pred[i])
                } else {
                    [-gx / (norm + eps), -gy / (norm + eps)]
                }
            }
            None => predecessor_direction(geo.pred[i]),
        };
        let scale = geo.d_m[i] * inv_norm;
        v[2 * i] = scale * u[0];
        v[2 * i + 1] = scale * u[1];
    }
    v
}

/// Unit step from a cell toward its predecessor, as (v_fwd, v_lft); zero at the goal.
fn predecessor_direction(pred: u8) -> [f32; 2] {
    if pred == PRED_NONE {
        return [0.0, 0.0];
    }
    let (dr, dc) = STEPS[pred as usize];
    let norm = (f32::from(dr).powi(2) + f32::from(dc).powi(2)).sqrt();
    [f32::from(dr) / norm, f32::from(dc) / norm]
}

/// grad D_w from reachable (finite) values only.
struct Gradient<'a> {
    d_w: &'a [f32],
    rows: usize,
    cols: usize,
    inv_res: f32,
}

impl Gradient<'_> {
    /// One axis: central difference when both neighbours are reachable, one-sided when one is,
    /// `None` when neither is.
    fn axis(&self, center: usize, lo: Option<usize>, hi: Option<usize>) -> Option<f32> {
        let d = self.d_w;
        let lo = lo.filter(|&j| d[j].is_finite());
        let hi = hi.filter(|&j| d[j].is_finite());
        match (lo, hi) {
            (Some(a), Some(b)) => Some(0.5 * (d[b] - d[a]) * self.inv_res),
            (None, Some(b)) => Some((d[b] - d[center]) * self.inv_res),
            (Some(a), None) => Some((d[center] - d[a]) * self.inv_res),
            (None, None) => None,
        }
    }

    /// (d/dx_fwd, d/dy_lft) at cell i (rows grow with x_fwd, columns with y_lft).
    fn at(&self, i: usize) -> Option<(f32, f32)> {
        let (r, c) = (i / self.cols, i % self.cols);
        let gx = self.axis(i, (r > 0).then(|| i - self.cols), (r + 1 < self.rows).then(|| i + self.cols))?;
        let gy = self.axis(i, (c > 0).then(|| i - 1), (c + 1 < self.cols).then(|| i + 1))?;
        Some((gx, gy))
    }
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
        StoredDtype::F16 => {
            let mut h = vec![f16::ZERO; v.len()];
            h.convert_from_f32_slice(&v);
            FieldValues::F16(h)
        }
    };
    FieldRow { episode_id: geo.episode_id.clone(), frame_idx: geo.frame_idx, slot: geo.slot, candidate: geo.candidate, field }
}
