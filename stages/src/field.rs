//! Stage 5, field: the stored velocity field of a slot (SPEC 5.5).
//!
//! Inputs: a slot's `geodesic` row and its frame's `bev` row. Output: one `fields` row, V of shape
//! (rows, cols, 2) with components (v_fwd, v_lft), computed in f32 and stored as f16 or f32; held as the
//! frame's escape field (shared by its slots) with the slot's values on its reachable cells.
//!
//! On reachable cells (finite D_w): u = -grad Phi / (|grad Phi| + eps) with Phi = w_g D_w, the
//! gradient taken from reachable values only (central differences where both neighbours on an
//! axis are reachable, one-sided where one is; where an axis has none, or the gradient vanishes,
//! the unit step toward the predecessor), and V = D_m u / v_norm. Elsewhere (obstacles, unseen
//! cells, M_eff cells not connected to the agent): V = s_esc u with u the unit vector toward the
//! nearest reachable cell, which is -grad D_obs where D_obs is differentiable and all of M_eff
//! is reachable (the common case), and of the EDT of the slot's unreachable set otherwise. That
//! EDT is bev's (the geodesic row's memo, the offsets to the nearest cells) when all of M_eff is
//! reachable and the memo is held, else the stage's own: the same kernel on the same cells, so
//! the same field.
//!
//! Invariants: V = 0 at the goal (D_m = 0), hence at the agent cell of a stop-snapped slot; |u| is
//! 1 (up to eps) on every reachable cell but the goal and on every unreachable cell.

use cofls_kernels::dijkstra::{PRED_NONE, STEPS};
use cofls_kernels::edt::Edt;
use cofls_schemas::{Background, CellSet, CellValues, FieldRow, FieldValues, GeodesicRow, RasterGeometry, SchemaError};
use half::{f16, slice::HalfFloatSliceExt};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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
    /// Normaliser of stored velocities (V = D_m u / v_norm); SPEC: v_norm = x_max (the pipeline's
    /// config sets it to `bev.x_max_m` unless the file gives it).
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
        let finite = [self.v_norm, self.escape_speed, self.epsilon].iter().all(|v| v.is_finite());
        if !(finite && self.v_norm > 0.0 && self.escape_speed >= 0.0 && self.epsilon > 0.0) {
            return Err("field: v_norm and epsilon must be finite and > 0, escape_speed finite and >= 0".into());
        }
        Ok(())
    }
}

/// Reusable buffers of one worker. Everything that depends only on the reachable set (which all
/// slots of a frame share), the geometry and the escape speed is cached for them: the scaled
/// escape vectors (every slot's field off the reachable set) and the stencil of each reachable
/// cell. So is the last slot's stored field, for a next slot that holds the same geodesic run
/// (slots of a frame with one goal cell).
#[derive(Default)]
pub struct FieldScratch {
    /// The reachable set the cache is for.
    reachable: Option<Arc<CellSet>>,
    /// `s_esc` times the unit vectors (v_fwd, v_lft) toward the nearest reachable cell; zero on
    /// reachable cells (in f32 and in f16, the stored backgrounds).
    escape: Arc<Vec<f32>>,
    escape_f16: Arc<Vec<f16>>,
    /// The stencils of the reachable cells, in the set's order.
    stencils: Vec<Stencil>,
    reach: Vec<bool>,
    /// The offsets to the nearest reachable cells and the distances, of the stage's own EDT.
    offsets: Vec<[i16; 2]>,
    dist: Vec<f32>,
    edt: Edt,
    /// The field at the reachable cells of the slot being computed, in the set's order.
    reachable_v: Vec<f32>,
    /// What the cache is for: (rows, cols, res_m bits, escape speed bits).
    cached_key: Option<(usize, usize, u64, u32)>,
    /// The last slot's stored values and what they were made from (on the cached reachable
    /// set): a slot holding the same geodesic buffers (one goal cell) gets the same field.
    last_slot: Option<(SlotInputs, FieldValues)>,
}

/// What a slot's stored values are made from, beyond the cached escape field, stencils and
/// geometry: the reachable set and the geodesic buffers (by identity: the `Arc`s are held, so an
/// address is never reused while compared) and the scalars.
struct SlotInputs {
    reachable: Arc<CellSet>,
    d_w: Arc<Vec<f32>>,
    d_m: Arc<Vec<f32>>,
    pred: Arc<Vec<u8>>,
    /// w_g, 1 / v_norm and epsilon (bits), and the stored dtype.
    scalars: ([u32; 3], StoredDtype),
}

impl SlotInputs {
    fn of(geo: &GeodesicRow, cfg: &FieldConfig) -> Self {
        let scalars = [geo.w_g.to_bits(), ((1.0 / cfg.v_norm) as f32).to_bits(), (cfg.epsilon as f32).to_bits()];
        SlotInputs {
            reachable: geo.reachable().clone(),
            d_w: geo.d_w.shared_values().clone(),
            d_m: geo.d_m.shared_values().clone(),
            pred: geo.pred.shared_values().clone(),
            scalars: (scalars, cfg.dtype),
        }
    }

    fn same_as(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.reachable, &other.reachable)
            && Arc::ptr_eq(&self.d_w, &other.d_w)
            && Arc::ptr_eq(&self.d_m, &other.d_m)
            && Arc::ptr_eq(&self.pred, &other.pred)
            && self.scalars == other.scalars
    }
}

/// A reachable cell's gradient stencil, in positions of the reachable set: along each axis
/// (rows = x_fwd, columns = y_lft) the component is `(d_w[b] - d_w[a]) * scale`, central over
/// the two reachable neighbours (`scale` = 1 / (2 res)), one-sided with the cell itself where
/// one neighbour is reachable (1 / res), and `scale` = 0 where none is (the predecessor
/// direction is used instead).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stencil {
    row: [u32; 2],
    col: [u32; 2],
    row_scale: f32,
    col_scale: f32,
}

impl FieldScratch {
    /// Escape vectors and stencils for `reachable`, whose offsets to the nearest reachable
    /// cells are given when known (the geodesic row's memo), else found by an EDT.
    fn update_for(&mut self, reachable: &Arc<CellSet>, offsets: Option<&Arc<Vec<[i16; 2]>>>, g: &RasterGeometry, escape_speed: f32) {
        let n = g.cells();
        // The previous frame's rows hold the last escape field: a fresh one (reusing the old
        // buffer only if no row kept it, nor the last slot's cached field).
        self.last_slot = None;
        let mut escape = Arc::get_mut(&mut self.escape).map(std::mem::take).unwrap_or_default();
        let offsets = match offsets {
            Some(offsets) if offsets.len() == n => &offsets[..],
            _ => {
                self.reach.clear();
                self.reach.resize(n, false);
                for &c in reachable.cells() {
                    self.reach[c as usize] = true;
                }
                self.offsets.resize(n, [0, 0]);
                self.dist.resize(n, 0.0);
                self.edt.run_offsets(&self.reach, g.rows, g.cols, 1.0, &mut self.dist, &mut self.offsets);
                &self.offsets[..]
            }
        };
        // The EDT's distance: squared lengths are exact in f32 below 2^24 (as in its narrow
        // mode), where the f32 square root is correctly rounded; beyond, the f64 one rounded.
        let max_d2 = (g.rows - 1).pow(2) + (g.cols - 1).pow(2);
        if max_d2 < 1 << 24 {
            escape_vectors(offsets, escape_speed, norm_f32, &mut escape);
        } else {
            escape_vectors(offsets, escape_speed, norm_f64, &mut escape);
        }
        let mut escape_f16 = vec![f16::ZERO; escape.len()];
        escape_f16.convert_from_f32_slice(&escape);
        (self.escape, self.escape_f16) = (Arc::new(escape), Arc::new(escape_f16));
        stencils(reachable, g, (1.0 / g.res_m) as f32, &mut self.stencils);
        self.reachable = Some(reachable.clone());
    }
}

/// The length of an offset by an f32 square root: the EDT's distance while squared lengths are
/// below 2^24.
fn norm_f32(dx: f32, dy: f32) -> f32 {
    (dx * dx + dy * dy).sqrt()
}

/// The length of an offset by an f64 square root rounded to f32: the EDT's distance.
fn norm_f64(dx: f32, dy: f32) -> f32 {
    (f64::from(dx) * f64::from(dx) + f64::from(dy) * f64::from(dy)).sqrt() as f32
}

/// `escape_speed` times the unit vector of every cell's offset to its nearest site, into
/// `escape` (interleaved); zero where the offset is zero (the sites, and every cell of a grid
/// without one). `norm` is the EDT's distance of an offset (rows, columns).
fn escape_vectors(offsets: &[[i16; 2]], escape_speed: f32, norm: impl Fn(f32, f32) -> f32, escape: &mut Vec<f32>) {
    escape.clear();
    escape.resize(2 * offsets.len(), 0.0);
    for (out, &[dr, dc]) in escape.chunks_exact_mut(2).zip(offsets) {
        let (dx, dy) = (f32::from(dr), f32::from(dc));
        let d = norm(dx, dy);
        let inv_d = 1.0 / if d > 0.0 { d } else { 1.0 };
        out[0] = escape_speed * (dx * inv_d);
        out[1] = escape_speed * (dy * inv_d);
    }
}

/// The stencils of the reachable cells, in the set's order. The cells are ascending, so a cell's
/// row follows from a cursor, its own position is its index, its column neighbours are the
/// adjacent entries when they are the adjacent cells, and its row neighbours are found by two
/// more cursors that move forward with it (no lookups).
fn stencils(reachable: &CellSet, g: &RasterGeometry, inv_res: f32, out: &mut Vec<Stencil>) {
    let cells = reachable.cells();
    let cols = g.cols;
    let axis = |at: u32, prev: Option<u32>, next: Option<u32>| match (prev, next) {
        (Some(a), Some(b)) => ([a, b], 0.5 * inv_res),
        (None, Some(b)) => ([at, b], inv_res),
        (Some(a), None) => ([a, at], inv_res),
        (None, None) => ([at, at], 0.0),
    };
    // The position of `target` if it is a cell, with `cursor` moved to the first cell >= it
    // (targets only grow, so each cursor passes over the cells once).
    let seek = |cursor: &mut usize, target: usize| {
        while cells.get(*cursor).is_some_and(|&c| (c as usize) < target) {
            *cursor += 1;
        }
        cells.get(*cursor).is_some_and(|&c| c as usize == target).then_some(*cursor as u32)
    };
    let (mut row_start, mut r) = (0usize, 0usize);
    let (mut up_cursor, mut down_cursor) = (0usize, 0usize);
    out.clear();
    out.extend(cells.iter().enumerate().map(|(k, &i)| {
        let i = i as usize;
        while i >= row_start + cols {
            row_start += cols;
            r += 1;
        }
        let c = i - row_start;
        let at = k as u32;
        let up = if r > 0 { seek(&mut up_cursor, i - cols) } else { None };
        let down = if r + 1 < g.rows { seek(&mut down_cursor, i + cols) } else { None };
        let left = (c > 0 && k > 0 && cells[k - 1] as usize == i - 1).then(|| at - 1);
        let right = (c + 1 < cols && cells.get(k + 1).is_some_and(|&n| n as usize == i + 1)).then_some(at + 1);
        let (row, row_scale) = axis(at, up, down);
        let (col, col_scale) = axis(at, left, right);
        Stencil { row, col, row_scale, col_scale }
    }));
}

/// The velocity field of one slot, in f32 (components interleaved (v_fwd, v_lft)); errors as
/// [`field_row`].
pub fn velocity_field(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) -> Result<Vec<f32>, SchemaError> {
    check_rasters(geo, g)?;
    fill_reachable_values(geo, g, cfg, s);
    let (background, cells) = (Background::Shared(s.escape.clone()), geo.reachable().clone());
    Ok(CellValues::new(background, cells, std::mem::take(&mut s.reachable_v), 2)?.to_dense())
}

/// `d_w`, `d_m` and `pred` are held by one cell set (the values are read by its positions) of
/// the geometry's raster.
fn check_rasters(geo: &GeodesicRow, g: &RasterGeometry) -> Result<(), SchemaError> {
    let set = geo.reachable();
    let same = |other: &Arc<CellSet>| Arc::ptr_eq(other, set) || other == set;
    if set.raster_cells() != g.cells() || !same(geo.d_m.cells()) || !same(geo.pred.cells()) {
        return Err(SchemaError::Invalid(format!(
            "geodesic row of {} frame {} slot {}: d_w, d_m and pred are not held by one set of the {} raster cells",
            geo.episode_id,
            geo.frame_idx,
            geo.slot,
            g.cells()
        )));
    }
    Ok(())
}

/// The cache for the slot's reachable set, and the field at its reachable cells into
/// `s.reachable_v`.
fn fill_reachable_values(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) {
    cache_reachable_set(geo, g, cfg, s);
    compute_reachable_values(geo, cfg, s);
}

/// Escape vectors and stencils for the slot's reachable set, unless the cache holds them.
fn cache_reachable_set(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) {
    let esc = cfg.escape_speed as f32;
    let key = Some((g.rows, g.cols, g.res_m.to_bits(), esc.to_bits()));
    let reachable = geo.reachable();
    let cached = s.reachable.as_ref().is_some_and(|c| Arc::ptr_eq(c, reachable) || c == reachable);
    if s.cached_key != key || !cached {
        s.update_for(reachable, geo.nearest_reachable.get(), g, esc);
        s.cached_key = key;
    }
}

/// The field at the reachable cells into `s.reachable_v`, the reachable set being cached.
fn compute_reachable_values(geo: &GeodesicRow, cfg: &FieldConfig, s: &mut FieldScratch) {
    let inv_norm = (1.0 / cfg.v_norm) as f32;
    let eps = cfg.epsilon as f32;
    let (d_w, d_m, pred) = (geo.d_w.values(), geo.d_m.values(), geo.pred.values());
    let at = |j: u32| d_w.get(j as usize).copied().unwrap_or(0.0);
    // Sized once and written in place: an `extend` from a flattened iterator would check the
    // capacity per value. `d_m` and `pred` are on the stencils' set (`check_rasters`).
    debug_assert!(d_m.len() == s.stencils.len() && pred.len() == s.stencils.len(), "rasters off the stencils' set");
    s.reachable_v.clear();
    s.reachable_v.resize(2 * s.stencils.len(), 0.0);
    let cells = s.stencils.iter().zip(d_m).zip(pred);
    for (((st, &d_m), &pred), out) in cells.zip(s.reachable_v.chunks_exact_mut(2)) {
        let gx = geo.w_g * ((at(st.row[1]) - at(st.row[0])) * st.row_scale);
        let gy = geo.w_g * ((at(st.col[1]) - at(st.col[0])) * st.col_scale);
        let norm = (gx * gx + gy * gy).sqrt();
        let u = if st.row_scale == 0.0 || st.col_scale == 0.0 || norm <= eps {
            predecessor_direction(pred)
        } else {
            let inv = -1.0 / (norm + eps);
            [gx * inv, gy * inv]
        };
        let scale = d_m * inv_norm;
        out[0] = scale * u[0];
        out[1] = scale * u[1];
    }
}

/// The stored raster: the frame's escape field with `s.reachable_v` on the reachable cells.
fn stored_values(cells: &Arc<CellSet>, dtype: StoredDtype, s: &FieldScratch) -> Result<FieldValues, SchemaError> {
    let cells = cells.clone();
    Ok(match dtype {
        StoredDtype::F32 => FieldValues::F32(CellValues::new(Background::Shared(s.escape.clone()), cells, s.reachable_v.clone(), 2)?),
        StoredDtype::F16 => {
            let mut values = vec![f16::ZERO; s.reachable_v.len()];
            values.convert_from_f32_slice(&s.reachable_v);
            FieldValues::F16(CellValues::new(Background::Shared(s.escape_f16.clone()), cells, values, 2)?)
        }
    })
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

/// The stored `fields` row of a slot: the frame's escape field with the slot's values on its
/// reachable cells. Errors if the geodesic row's rasters do not share one cell set of the
/// geometry's raster.
pub fn field_row(geo: &GeodesicRow, g: &RasterGeometry, cfg: &FieldConfig, s: &mut FieldScratch) -> Result<FieldRow, SchemaError> {
    check_rasters(geo, g)?;
    cache_reachable_set(geo, g, cfg, s);
    let inputs = SlotInputs::of(geo, cfg);
    let field = match &s.last_slot {
        Some((last, field)) if last.same_as(&inputs) => field.clone(),
        _ => {
            compute_reachable_values(geo, cfg, s);
            let field = stored_values(geo.reachable(), cfg.dtype, s)?;
            s.last_slot = Some((inputs, field.clone()));
            field
        }
    };
    Ok(FieldRow { episode_id: geo.episode_id.clone(), frame_idx: geo.frame_idx, slot: geo.slot, candidate: geo.candidate, field })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row whose rasters are held by different sets (or are of another raster) is an error,
    /// not a field read at the wrong positions.
    #[test]
    fn rasters_on_different_sets_are_an_error() {
        let g = RasterGeometry::new(1.0, 0.25, std::f64::consts::FRAC_PI_2, 1.0).unwrap();
        let set = |cells: &[usize], n: usize| {
            let mut mask = vec![false; n];
            cells.iter().for_each(|&c| mask[c] = true);
            Arc::new(CellSet::from_mask(&mask))
        };
        let (a, b) = (set(&[4, 13], g.cells()), set(&[4, 5, 13], g.cells()));
        let row = |d_m_set: &Arc<CellSet>, d_m: Vec<f32>| GeodesicRow {
            d_m: CellValues::on_cells(f32::INFINITY, d_m_set, d_m).unwrap(),
            ..cofls_schemas::testing::geodesic_row(&a, vec![1.0, 0.0], vec![0.25, 0.0], vec![0, PRED_NONE]).unwrap()
        };
        let cfg = FieldConfig::default();
        assert!(field_row(&row(&a, vec![0.25, 0.0]), &g, &cfg, &mut FieldScratch::default()).is_ok());
        let err = field_row(&row(&b, vec![0.25, 0.5, 0.0]), &g, &cfg, &mut FieldScratch::default()).unwrap_err();
        assert!(err.to_string().contains("not held by one set"), "{err}");
        let other = RasterGeometry::new(2.0, 0.25, std::f64::consts::FRAC_PI_2, 2.0).unwrap();
        assert!(velocity_field(&row(&a, vec![0.25, 0.0]), &other, &cfg, &mut FieldScratch::default()).is_err());
    }

    /// The stencils from the sorted cells equal the per-cell definition (each neighbour looked
    /// up by its raster index), on random sets including rows, columns and borders.
    #[test]
    fn stencils_match_their_per_cell_definition() {
        let g = RasterGeometry::new(1.5, 0.25, std::f64::consts::FRAC_PI_2, 1.5).unwrap();
        let inv_res = 4.0f32;
        let mut state = 11u64;
        let mut next = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as f64 / (1u64 << 31) as f64
        };
        for trial in 0..300 {
            let density = [0.05, 0.3, 0.7, 1.0][trial % 4];
            let mask: Vec<bool> = (0..g.cells()).map(|_| next() < density).collect();
            let set = CellSet::from_mask(&mask);
            let mut got = Vec::new();
            stencils(&set, &g, inv_res, &mut got);
            let want: Vec<Stencil> = set
                .cells()
                .iter()
                .map(|&i| {
                    let i = i as usize;
                    let (r, c) = (i / g.cols, i % g.cols);
                    let at = set.position(i).unwrap() as u32;
                    let pos = |ok: bool, j: usize| if ok { set.position(j).map(|p| p as u32) } else { None };
                    let axis = |prev: Option<u32>, next: Option<u32>| match (prev, next) {
                        (Some(a), Some(b)) => ([a, b], 0.5 * inv_res),
                        (None, Some(b)) => ([at, b], inv_res),
                        (Some(a), None) => ([a, at], inv_res),
                        (None, None) => ([at, at], 0.0),
                    };
                    let (row, row_scale) = axis(pos(r > 0, i.wrapping_sub(g.cols)), pos(r + 1 < g.rows, i + g.cols));
                    let (col, col_scale) = axis(pos(c > 0, i.wrapping_sub(1)), pos(c + 1 < g.cols, i + 1));
                    Stencil { row, col, row_scale, col_scale }
                })
                .collect();
            assert_eq!(got, want, "trial {trial}");
        }
    }

    /// The escape vectors are `s_esc (offset / d)` with `d` the EDT's distance (the f64 square
    /// root of the exact squared length, rounded to f32), with either norm: the f32 square root
    /// agrees with it wherever squared lengths are exact in f32, and the f64 one everywhere.
    #[test]
    fn escape_vectors_divide_by_the_edt_distance() {
        let mut state = 5u64;
        let mut next = |below: u64| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((state >> 33) % below) as i16
        };
        let small: Vec<[i16; 2]> = (0..4000).map(|k| if k % 9 == 0 { [0, 0] } else { [next(201) - 100, next(401) - 200] }).collect();
        let large: Vec<[i16; 2]> = (0..4000).map(|_| [next(4001) - 2000, next(8001) - 4000]).collect();
        let esc = 0.75f32;
        let edt_distance = |[dr, dc]: [i16; 2]| ((i64::from(dr).pow(2) + i64::from(dc).pow(2)) as f64).sqrt() as f32;
        let (mut via_f32, mut via_f64) = (Vec::new(), Vec::new());
        for (offsets, f32_exact) in [(&small, true), (&large, false)] {
            escape_vectors(offsets, esc, norm_f32, &mut via_f32);
            escape_vectors(offsets, esc, norm_f64, &mut via_f64);
            for (k, &o) in offsets.iter().enumerate() {
                let d = edt_distance(o);
                let inv_d = 1.0 / if d > 0.0 { d } else { 1.0 };
                let want = [esc * (f32::from(o[0]) * inv_d), esc * (f32::from(o[1]) * inv_d)];
                let got = [via_f64[2 * k], via_f64[2 * k + 1]];
                assert_eq!(got.map(f32::to_bits), want.map(f32::to_bits), "offset {o:?}");
                if f32_exact {
                    assert_eq!([via_f32[2 * k], via_f32[2 * k + 1]].map(f32::to_bits), want.map(f32::to_bits), "offset {o:?}");
                }
                if o == [0, 0] {
                    assert_eq!(got.map(f32::to_bits), [0, 0], "a zero offset (a site) escapes nowhere");
                }
            }
        }
    }

    /// Regression: an infinite escape speed (TOML `inf`) passed validation and gave NaN fields.
    #[test]
    fn non_finite_parameters_are_rejected() {
        assert!(FieldConfig::default().validate().is_ok());
        for bad in [
            FieldConfig { escape_speed: f64::INFINITY, ..FieldConfig::default() },
            FieldConfig { v_norm: f64::INFINITY, ..FieldConfig::default() },
            FieldConfig { epsilon: f64::NAN, ..FieldConfig::default() },
            FieldConfig { escape_speed: -1.0, ..FieldConfig::default() },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
