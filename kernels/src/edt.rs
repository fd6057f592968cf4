//! Exact Euclidean distance transform with a nearest-site map.
//!
//! Input: a row-major `rows x cols` mask `is_site`. Outputs: `dist[i]`, the Euclidean distance in
//! cells from cell `i` to the nearest site (0 at sites, `f32::INFINITY` when the grid has no site),
//! and optionally `nearest[i]`, the index of one nearest site (`u32::MAX` when there is none).
//! Cells outside the grid are never sites.
//!
//! Invariants:
//! - Squared distances are computed in exact integer arithmetic, and `dist[i]` is bit-identical to
//!   `((dr * dr + dc * dc) as f64).sqrt() as f32` of the minimal integer squared distance.
//! - Tie-breaking (documented rule, followed exactly): among all sites at the minimal distance,
//!   `nearest` picks the one with the smallest column, and among those the smallest row. In other
//!   words the chosen site minimises the key `(squared distance, site column, site row)`.
//!
//! Algorithm: two separable passes. Pass 1 runs down and up every column (row by row, so it walks
//! memory contiguously and vectorises) and records, per cell, the row of the nearest site in the
//! cell's own column (ties to the upper one). Pass 2 runs along every row and takes, per cell, the
//! lower envelope of the parabolas `h(c') + (c - c')^2` over the columns `c'` that hold a site,
//! where `h(c')` is the squared vertical distance found in pass 1 (the Felzenszwalb-Huttenlocher
//! envelope, with exact rational breakpoints compared by integer cross-multiplication instead of
//! floats, ties to the smaller column). Speed comes from keeping unpredictable branches out of
//! the per-cell work: a branch-free pre-filter drops parabolas that provably never win (most of the
//! stack pops), and each column's owner comes from a histogram of integer start columns and a
//! prefix sum instead of a data-dependent scan.

/// "No site above" in the downward sweep: so far above that any real site below is nearer.
const NO_SITE_ABOVE: i32 = -(1 << 30);
/// "No site below" in the upward sweep.
const NO_SITE_BELOW: i32 = 1 << 30;

/// Grids with a side of this many cells or more are rejected: with it the sentinels above stay
/// farther than any real site, and every squared distance stays below 2^59, so envelope numerators
/// fit `i64` (cross products use `i128`). The hot loops rely on these bounds and use wrapping
/// arithmetic, which never actually wraps but spares the dev profile's overflow checks (they
/// block vectorisation and branch-free selects).
const MAX_SIDE_CELLS: usize = 1 << 29;

/// Squared distances below this are exact in `f32`, which enables the vectorised `f32` square
/// root (see [`Edt::run`]).
const F32_EXACT_INT_LIMIT: i64 = 1 << 24;

/// Integers of smaller magnitude are exact in `f64` (see [`floor_div`]).
const F64_EXACT_INT_LIMIT: i64 = 1 << 53;

/// Height of a column without sites (and of the two virtual columns beside the grid) in the
/// candidate filter: the sum of two of them stays far above twice any real height (< 2^59) and
/// below `i64::MAX`.
const FAR_HEIGHT_SQ: i64 = 1 << 61;

/// Reusable scratch buffers of the distance transform (no allocation once warmed up for a size).
///
/// Measured speed: dev profile (opt-level 3) on the 2-core Xeon build VM, shared with other jobs;
/// temporary example binary (since deleted) taking the minimum over 600 batches of 4 runs while
/// cycling through 8 different masks of each kind, so that the branch predictor cannot memorise
/// one input. With `nearest` / without:
/// - 101x201, clustered walls covering 75 % of the grid (a clearance map): ~110 / ~99 us;
/// - 101x201, uniform random sites at 2 / 10 / 50 / 75 %: ~162 / ~172 / ~136 / ~118 us (with);
/// - 51x101: 28-41 us; 201x401: 420-690 us.
///
/// So the 100 us target holds for wall-like masks only: sparse random sites make the envelope
/// construction pop often, and each pop decision is an unpredictable branch.
#[derive(Debug, Default, Clone)]
pub struct Edt {
    /// Per cell: row of the chosen nearest site in the cell's own column (a sentinel in columns
    /// without sites, which pass 2 ignores).
    column_site_row: Vec<i32>,
    /// Per column: last site row seen by the current vertical sweep.
    sweep_site_row: Vec<i32>,
    /// Per column: whether it holds at least one site.
    column_has_site: Vec<bool>,
    /// Per column: all ones when it holds no site, else zero.
    column_no_site_mask: Vec<i64>,
    row: RowScratch,
    /// Tests: use the i128 and integer-division paths that only large grids need.
    #[cfg(test)]
    force_wide: bool,
}

/// Pass-2 buffers for one row (all sized once per run).
#[derive(Debug, Default, Clone)]
struct RowScratch {
    /// Squared vertical distance of every column to its nearest site, at index `c + 1`, with
    /// `FAR_HEIGHT_SQ` for columns without sites and for the virtual columns -1 and `cols`.
    padded_height_sq: Vec<i64>,
    /// Columns entering the envelope construction (a prefix; one spare slot for the branch-free
    /// compaction).
    candidates: Vec<u32>,
    /// Lower envelope by increasing column: `[col, height_sq, break_num, break_den]` for the
    /// parabola `height_sq + (x - col)^2` and its left breakpoint `break_num / break_den`
    /// (`break_den > 0`) where the previous envelope parabola stops winning. One array (one bounds
    /// check and one cache line per push or pop).
    envelope: Vec<[i64; 4]>,
    /// Per column (plus one overflow slot): number of envelope parabolas (after the first) whose
    /// owned interval starts there; turned in place into the owner of each column.
    owner: Vec<u32>,
    /// Per column: all ones off sites, zero on sites.
    off_site_mask: Vec<u64>,
    /// Left breakpoint numerator (denominator 1) of the first envelope parabola: below every real
    /// breakpoint, so the first parabola is never popped.
    first_break_num: i64,
}

/// Real abscissa where parabola `p` (left) and `q` (right, `q_col > p_col`) are equal, as
/// `(num, den)`. `p` wins (ties included) left of it and `q` right of it.
fn breakpoint(p_col: i64, p_height_sq: i64, q_col: i64, q_height_sq: i64) -> (i64, i64) {
    let dcol = q_col.wrapping_sub(p_col);
    let num = q_height_sq.wrapping_sub(p_height_sq).wrapping_add(dcol.wrapping_mul(q_col.wrapping_add(p_col)));
    (num, dcol.wrapping_mul(2))
}

/// `a_num / a_den <= b_num / b_den` for positive denominators, exactly. `WIDE` selects i128
/// products; without it the caller guarantees that the i64 products cannot overflow.
fn rational_le<const WIDE: bool>(a_num: i64, a_den: i64, b_num: i64, b_den: i64) -> bool {
    if WIDE {
        // A product of two i64 always fits i128, so wrapping never wraps.
        let lhs = i128::from(a_num).wrapping_mul(i128::from(b_den));
        let rhs = i128::from(b_num).wrapping_mul(i128::from(a_den));
        lhs <= rhs
    } else {
        a_num.wrapping_mul(b_den) <= b_num.wrapping_mul(a_den)
    }
}

/// `if choose_a { a } else { b }` as bit arithmetic, which vectorises in the sweeps (a scalar
/// select on a loaded flag tends to be compiled into a mispredicting branch).
fn select_i32(choose_a: bool, a: i32, b: i32) -> i32 {
    let mask = i32::from(choose_a).wrapping_neg();
    (a & mask) | (b & !mask)
}

/// One row of the downward sweep: `last` (per column, the last site row at or above) is updated
/// and copied into `out`. Separate slice arguments of a non-inlined function tell the optimiser
/// that they do not alias, so the loop is vectorised without a runtime overlap check (whose
/// scalar fallback turns the selects into mispredicting branches).
#[inline(never)]
fn sweep_down_row(row: i32, sites: &[bool], last: &mut [i32], out: &mut [i32]) {
    for ((o, l), &site) in out.iter_mut().zip(last.iter_mut()).zip(sites) {
        *l = select_i32(site, row, *l);
        *o = *l;
    }
}

/// One row of the upward sweep: `next` (per column, the next site row at or below) is updated
/// and merged into `out` (the downward result); `<=` sends ties to the upper site, which makes the
/// final rule "smallest row".
#[inline(never)]
fn sweep_up_row(row: i32, sites: &[bool], next: &mut [i32], out: &mut [i32]) {
    for ((o, n), &site) in out.iter_mut().zip(next.iter_mut()).zip(sites) {
        *n = select_i32(site, row, *n);
        let up = *o;
        let up_gap = row.wrapping_sub(up);
        let down_gap = n.wrapping_sub(row);
        *o = select_i32(up_gap <= down_gap, up, *n);
    }
}

/// How `floor(num / den)` is evaluated; the cheapest exact choice is made once per run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Division {
    /// `|num| < 2^24`: one f32 division.
    F32,
    /// `|num| < 2^53`: one f64 division.
    F64,
    Integer,
}

/// `floor(num / den)` for `den > 0`.
///
/// The float paths are exact: with `|num| < 2^p` (p = 24 or 53) both operands are exact and the
/// rounding error `|num / den| * 2^-p` is below `1 / den`, the smallest distance from a
/// non-integer quotient to an integer, so the rounded quotient stays in the same open unit
/// interval (or is the exact integer). Truncation then rounds negative non-integers up, which the
/// product test corrects. Both are far cheaper than `idiv`, and baseline x86-64 has no float floor.
fn floor_div(num: i64, den: i64, division: Division) -> i64 {
    let truncated = match division {
        Division::F32 => (num as f32 / den as f32) as i64,
        Division::F64 => (num as f64 / den as f64) as i64,
        Division::Integer => return num.div_euclid(den),
    };
    truncated.wrapping_sub(i64::from(truncated.wrapping_mul(den) > num))
}

/// How pass 2 writes a row.
#[derive(Debug, Clone, Copy)]
struct RowMode {
    /// Store squared distances (exact in f32) for the later vectorised square root.
    store_squared: bool,
    division: Division,
    /// Breakpoint cross products fit i64.
    narrow_products: bool,
}

impl Edt {
    pub fn new() -> Self {
        Self::default()
    }

    /// Distance transform of `is_site` (see the module doc for the exact contract and tie rule).
    ///
    /// # Panics
    /// If a slice length differs from `rows * cols`, if a side is `2^29` cells or more, or if
    /// `rows * cols > u32::MAX` (site indices must fit `u32` with `u32::MAX` kept for "none").
    pub fn run(&mut self, is_site: &[bool], rows: usize, cols: usize, dist: &mut [f32], mut nearest: Option<&mut [u32]>) {
        let cells = rows.saturating_mul(cols);
        assert!(rows < MAX_SIDE_CELLS && cols < MAX_SIDE_CELLS, "grid side too large");
        assert!(cells <= u32::MAX as usize, "grid has more than u32::MAX cells");
        assert_eq!(is_site.len(), cells, "is_site length");
        assert_eq!(dist.len(), cells, "dist length");
        if let Some(n) = nearest.as_deref() {
            assert_eq!(n.len(), cells, "nearest length");
        }
        if cells == 0 {
            return;
        }
        self.vertical_pass(is_site, rows, cols);
        if !self.column_has_site.contains(&true) {
            dist.fill(f32::INFINITY);
            if let Some(n) = nearest.as_deref_mut() {
                n.fill(u32::MAX);
            }
            return;
        }
        // Bounds every squared distance and every envelope breakpoint numerator.
        let max_d2 = ((rows - 1) * (rows - 1) + (cols - 1) * (cols - 1)) as i64;
        let division = if self.force_wide() {
            Division::Integer
        } else if max_d2 < F32_EXACT_INT_LIMIT {
            Division::F32
        } else if max_d2 < F64_EXACT_INT_LIMIT {
            Division::F64
        } else {
            Division::Integer
        };
        // Breakpoint numerators (sentinel included) are at most max_d2 + 1 in magnitude and
        // denominators at most 2 cols: decide whether their cross products fit i64.
        let narrow_products = (max_d2 as i128 + 1) * (2 * cols as i128) < i128::from(i64::MAX) && !self.force_wide();
        let mode = RowMode { store_squared: max_d2 < F32_EXACT_INT_LIMIT, division, narrow_products };
        self.row.prepare(cols, max_d2);
        for r in 0..rows {
            let span = r * cols..(r + 1) * cols;
            let site_rows = &self.column_site_row[span.clone()];
            let row = &mut self.row;
            row.fill_heights(r, site_rows, &self.column_no_site_mask);
            let candidate_count = row.select_candidates(&self.column_has_site);
            let envelope_len = if mode.narrow_products {
                row.build_envelope::<false>(candidate_count)
            } else {
                row.build_envelope::<true>(candidate_count)
            };
            row.find_owners(envelope_len, cols, mode.division);
            row.fill_site_masks(&is_site[span.clone()]);
            match nearest.as_deref_mut() {
                Some(n) => row.write_row::<true>(r, site_rows, &mut dist[span.clone()], &mut n[span], mode.store_squared),
                None => row.write_row::<false>(r, site_rows, &mut dist[span], &mut [], mode.store_squared),
            }
        }
        if mode.store_squared {
            // For integers below 2^24 `(d2 as f32).sqrt()` equals `(d2 as f64).sqrt() as f32`:
            // rounding sqrt to 53 bits and then to 24 is innocuous because 53 >= 2 * 24 + 2
            // (Figueroa), and a unit test checks it exhaustively. This loop vectorises.
            for d in dist.iter_mut() {
                *d = d.sqrt();
            }
        }
    }

    fn force_wide(&self) -> bool {
        #[cfg(test)]
        if self.force_wide {
            return true;
        }
        false
    }

    /// Pass 1: `column_site_row[i]` = row of the nearest site in cell `i`'s column (ties to the
    /// smaller row), and `column_has_site`. Branch-free selects with far sentinels, so the loops
    /// vectorise and random masks cost no mispredictions.
    fn vertical_pass(&mut self, is_site: &[bool], rows: usize, cols: usize) {
        self.column_site_row.clear();
        self.column_site_row.resize(rows * cols, 0);
        self.sweep_site_row.clear();
        self.sweep_site_row.resize(cols, NO_SITE_ABOVE);
        // Downward sweep: nearest site at or above.
        for r in 0..rows {
            let span = r * cols..(r + 1) * cols;
            sweep_down_row(r as i32, &is_site[span.clone()], &mut self.sweep_site_row, &mut self.column_site_row[span]);
        }
        self.column_has_site.clear();
        self.column_has_site.extend(self.sweep_site_row.iter().map(|&last| last != NO_SITE_ABOVE));
        self.column_no_site_mask.clear();
        self.column_no_site_mask.extend(self.column_has_site.iter().map(|&has| i64::from(has) - 1));
        // Upward sweep: nearest site at or below, merged with the downward result.
        self.sweep_site_row.fill(NO_SITE_BELOW);
        for r in (0..rows).rev() {
            let span = r * cols..(r + 1) * cols;
            sweep_up_row(r as i32, &is_site[span.clone()], &mut self.sweep_site_row, &mut self.column_site_row[span]);
        }
    }
}

impl RowScratch {
    fn prepare(&mut self, cols: usize, max_d2: i64) {
        // Real breakpoints are >= -max_d2 / 2 (|num| <= max_d2, den >= 2).
        self.first_break_num = -(max_d2 + 1);
        self.padded_height_sq.clear();
        self.padded_height_sq.resize(cols + 2, FAR_HEIGHT_SQ);
        self.candidates.clear();
        self.candidates.resize(cols + 1, 0);
        self.envelope.clear();
        self.envelope.resize(cols, [0; 4]);
        self.owner.clear();
        self.owner.resize(cols + 1, 0);
        self.off_site_mask.clear();
        self.off_site_mask.resize(cols, 0);
    }

    /// Heights of row `r`; `no_site_mask[c]` is all ones for columns without sites.
    fn fill_heights(&mut self, r: usize, site_rows: &[i32], no_site_mask: &[i64]) {
        let row = r as i64;
        let cols = site_rows.len();
        let heights = &mut self.padded_height_sq[1..cols + 1];
        let masks = &no_site_mask[..cols];
        for c in 0..cols {
            let dr = row.wrapping_sub(i64::from(site_rows[c]));
            heights[c] = (dr.wrapping_mul(dr) & !masks[c]) | (FAR_HEIGHT_SQ & masks[c]);
        }
    }

    /// The columns worth feeding to the envelope: those with a site, minus two kinds that are
    /// provably never the minimum anywhere except possibly at their own column (so dropping them
    /// leaves every other column's minimum unchanged). This branch-free filter removes most pops,
    /// whose unpredictable branches dominate the envelope cost.
    /// - "Bumps": for columns `c - 1, c, c + 1` the middle parabola wins nowhere iff
    ///   `bp(c, c + 1) <= bp(c - 1, c)`, which simplifies to `2 h(c) >= h(c - 1) + h(c + 1) + 2`.
    /// - Interiors of site runs (`h = 0` at `c - 1, c, c + 1`): the middle parabola owns only its
    ///   own column, a site whose answer [`RowScratch::write_row`] sets directly.
    ///
    /// Returns the number of candidates. (Index loops with wrapping arithmetic: iterator adapters
    /// such as `enumerate` carry overflow checks in the dev profile.)
    fn select_candidates(&mut self, column_has_site: &[bool]) -> usize {
        let cols = column_has_site.len();
        let heights = &self.padded_height_sq[..cols + 2];
        let candidates = &mut self.candidates[..cols + 1];
        let mut count = 0usize;
        for c in 0..cols {
            let left = heights[c];
            let h = heights[c.wrapping_add(1)];
            let right = heights[c.wrapping_add(2)];
            let bump = h.wrapping_mul(2) >= left.wrapping_add(right).wrapping_add(2);
            let run_interior = (left | h | right) == 0;
            candidates[count] = c as u32;
            let keep = column_has_site[c] & !bump & !run_interior;
            count = count.wrapping_add(usize::from(keep));
        }
        count
    }

    /// Lower envelope of the candidate parabolas (Felzenszwalb-Huttenlocher with exact rational
    /// breakpoints); returns its length. Keeps only parabolas that win on a non-empty real
    /// interval, so consecutive breakpoints strictly increase; ties go to the smaller column.
    fn build_envelope<const WIDE: bool>(&mut self, candidate_count: usize) -> usize {
        let mut len = 0usize;
        // The top of the stack lives in registers: the next push compares against it without
        // waiting for a store to be forwarded.
        let (mut top_col, mut top_h, mut top_num, mut top_den) = (0i64, 0i64, 0i64, 1i64);
        for &c in &self.candidates[..candidate_count] {
            let q_col = i64::from(c);
            let q_h = self.padded_height_sq[c as usize + 1];
            let (mut q_num, mut q_den) = (self.first_break_num, 1i64);
            if len > 0 {
                loop {
                    let (num, den) = breakpoint(top_col, top_h, q_col, q_h);
                    if !rational_le::<WIDE>(num, den, top_num, top_den) {
                        (q_num, q_den) = (num, den);
                        break;
                    }
                    // `q` beats the top everywhere right of the top's left breakpoint, so the
                    // top wins nowhere (an equal breakpoint is a single three-way tie point,
                    // which the smaller column takes). The first parabola is never popped.
                    len -= 1;
                    [top_col, top_h, top_num, top_den] = self.envelope[len - 1];
                }
            }
            self.envelope[len] = [q_col, q_h, q_num, q_den];
            len += 1;
            (top_col, top_h, top_num, top_den) = (q_col, q_h, q_num, q_den);
        }
        len
    }

    /// `owner[x]` = envelope index owning column `x`. Parabola `j` owns the columns `x` with
    /// `b_j < x <= b_{j+1}` (ties to the left), i.e. from `s_j = floor(b_j) + 1`. The starts are
    /// non-decreasing in `j`, so the owner of `x` is the number of `j >= 1` with `s_j <= x`: a
    /// histogram of the starts and a prefix sum, with no data-dependent branch or select (the x86
    /// backend turns a prefix-max `cmov` chain into mispredicting branches). Parabolas owning no
    /// column are skipped naturally.
    fn find_owners(&mut self, envelope_len: usize, cols: usize, division: Division) {
        let owner = &mut self.owner[..cols + 1];
        owner.fill(0);
        let last_slot = cols as i64;
        for &[_, _, num, den] in &self.envelope[1..envelope_len] {
            let floor = floor_div(num, den, division);
            let start = floor.wrapping_add(1).clamp(0, last_slot) as usize;
            owner[start] = owner[start].wrapping_add(1);
        }
        let mut count = 0u32;
        for o in owner.iter_mut() {
            count = count.wrapping_add(*o);
            *o = count;
        }
    }

    /// Per column of row `r`: all ones off sites, zero on sites. Kept in memory so that the masks
    /// below stay bit operations (a select on a loaded flag is compiled into a branch).
    fn fill_site_masks(&mut self, sites_row: &[bool]) {
        let cols = sites_row.len();
        let masks = &mut self.off_site_mask[..cols];
        for x in 0..cols {
            masks[x] = u64::from(sites_row[x]).wrapping_sub(1);
        }
    }

    /// Outputs of row `r` from the owners: squared distances (or distances) and, when
    /// `NEAREST`, nearest-site indices. A site gets 0 and itself directly (its own parabola may
    /// have been dropped as a run interior).
    fn write_row<const NEAREST: bool>(
        &self,
        r: usize,
        site_rows: &[i32],
        dist_row: &mut [f32],
        nearest_row: &mut [u32],
        store_squared: bool,
    ) {
        let cols = dist_row.len();
        let owner = &self.owner[..cols];
        let masks = &self.off_site_mask[..cols];
        let cols_u32 = cols as u32;
        let row_base = (r as u32).wrapping_mul(cols_u32);
        for x in 0..cols {
            let [col, height_sq, _, _] = self.envelope[owner[x] as usize];
            let dx = (x as i64).wrapping_sub(col);
            let d2 = height_sq.wrapping_add(dx.wrapping_mul(dx));
            let d2 = (d2 as u64 & masks[x]) as i64;
            dist_row[x] = if store_squared { d2 as f32 } else { (d2 as f64).sqrt() as f32 };
            if NEAREST {
                let via_envelope = (site_rows[col as usize] as u32).wrapping_mul(cols_u32).wrapping_add(col as u32);
                let itself = row_base.wrapping_add(x as u32);
                let off_site = masks[x] as u32;
                nearest_row[x] = (via_envelope & off_site) | (itself & !off_site);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::SplitMix64;

    /// Brute force: minimise `(d2, site column, site row)` over all sites.
    fn brute_force(is_site: &[bool], rows: usize, cols: usize) -> (Vec<f32>, Vec<u32>) {
        let mut sites: Vec<(i64, i64)> = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                if is_site[r * cols + c] {
                    sites.push((r as i64, c as i64));
                }
            }
        }
        let mut dist = vec![f32::INFINITY; rows * cols];
        let mut nearest = vec![u32::MAX; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                let mut best: Option<(i64, i64, i64)> = None;
                for &(sr, sc) in &sites {
                    let (dr, dc) = (r as i64 - sr, c as i64 - sc);
                    let key = (dr * dr + dc * dc, sc, sr);
                    if best.is_none_or(|b| key < b) {
                        best = Some(key);
                    }
                }
                if let Some((d2, sc, sr)) = best {
                    dist[r * cols + c] = (d2 as f64).sqrt() as f32;
                    nearest[r * cols + c] = (sr as usize * cols + sc as usize) as u32;
                }
            }
        }
        (dist, nearest)
    }

    fn check_against_brute_force(edt: &mut Edt, is_site: &[bool], rows: usize, cols: usize) {
        let (want_dist, want_nearest) = brute_force(is_site, rows, cols);
        let mut dist = vec![-1.0f32; rows * cols];
        let mut nearest = vec![7u32; rows * cols];
        edt.run(is_site, rows, cols, &mut dist, Some(&mut nearest));
        for i in 0..rows * cols {
            assert_eq!(dist[i].to_bits(), want_dist[i].to_bits(), "dist at {i} of {rows}x{cols}");
            assert_eq!(nearest[i], want_nearest[i], "nearest at {i} of {rows}x{cols}");
            if want_nearest[i] != u32::MAX {
                assert!(is_site[nearest[i] as usize]);
            }
        }
        // Without `nearest` the distances are the same.
        let mut dist2 = vec![-1.0f32; rows * cols];
        edt.run(is_site, rows, cols, &mut dist2, None);
        assert!(dist.iter().zip(&dist2).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    fn random_mask(rng: &mut SplitMix64, cells: usize, density: f64) -> Vec<bool> {
        (0..cells).map(|_| rng.chance(density)).collect()
    }

    #[test]
    fn random_masks_match_brute_force() {
        let mut rng = SplitMix64::new(0xED7);
        let mut edt = Edt::new();
        let sizes = [(1, 1), (1, 2), (2, 1), (1, 17), (23, 1), (2, 2), (3, 5), (7, 3), (8, 8), (13, 29), (31, 17), (37, 53)];
        let densities = [0.0, 0.001, 0.02, 0.1, 0.3, 0.5, 0.9, 1.0];
        for &(rows, cols) in &sizes {
            for &density in &densities {
                for _ in 0..3 {
                    let mask = random_mask(&mut rng, rows * cols, density);
                    check_against_brute_force(&mut edt, &mask, rows, cols);
                }
            }
        }
    }

    #[test]
    fn random_sizes_and_single_sites_match_brute_force() {
        let mut rng = SplitMix64::new(42);
        let mut edt = Edt::new();
        for _ in 0..300 {
            let rows = 1 + rng.below(40);
            let cols = 1 + rng.below(40);
            let mut mask = vec![false; rows * cols];
            let sites = rng.below(4);
            for _ in 0..sites {
                mask[rng.below(rows * cols)] = true;
            }
            check_against_brute_force(&mut edt, &mask, rows, cols);
        }
    }

    #[test]
    fn special_layouts_match_brute_force() {
        let mut edt = Edt::new();
        for &(rows, cols) in &[(1, 1), (1, 9), (9, 1), (6, 11), (12, 7)] {
            let cells = rows * cols;
            let corners = [0, cols - 1, (rows - 1) * cols, cells - 1];
            for &corner in &corners {
                let mut mask = vec![false; cells];
                mask[corner] = true;
                check_against_brute_force(&mut edt, &mask, rows, cols);
            }
            check_against_brute_force(&mut edt, &vec![true; cells], rows, cols);
            check_against_brute_force(&mut edt, &vec![false; cells], rows, cols);
            // Border ring, and a checkerboard (many exact ties).
            let ring: Vec<bool> = (0..cells)
                .map(|i| {
                    let (r, c) = (i / cols, i % cols);
                    r == 0 || c == 0 || r == rows - 1 || c == cols - 1
                })
                .collect();
            check_against_brute_force(&mut edt, &ring, rows, cols);
            let checker: Vec<bool> = (0..cells).map(|i| (i / cols + i % cols) % 2 == 0).collect();
            check_against_brute_force(&mut edt, &checker, rows, cols);
            // Sites on a sparse lattice: many equidistant candidates in both axes.
            let lattice: Vec<bool> = (0..cells).map(|i| (i / cols) % 3 == 0 && (i % cols) % 4 == 1).collect();
            check_against_brute_force(&mut edt, &lattice, rows, cols);
        }
    }

    #[test]
    fn no_site_gives_infinity_and_none() {
        let mut edt = Edt::new();
        let mut dist = vec![0.0; 12];
        let mut nearest = vec![0; 12];
        edt.run(&[false; 12], 3, 4, &mut dist, Some(&mut nearest));
        assert!(dist.iter().all(|d| *d == f32::INFINITY));
        assert!(nearest.iter().all(|n| *n == u32::MAX));
    }

    #[test]
    fn big_grid_matches_brute_force_on_samples() {
        // 201x401 is too slow for the full brute force in a test; check a strided sample of cells
        // against a brute force over all sites, with the exact tie rule.
        let (rows, cols) = (201, 401);
        let mut rng = SplitMix64::new(7);
        let mut edt = Edt::new();
        for density in [0.0005, 0.01, 0.2] {
            let mask = random_mask(&mut rng, rows * cols, density);
            let mut dist = vec![0.0; rows * cols];
            let mut nearest = vec![0; rows * cols];
            edt.run(&mask, rows, cols, &mut dist, Some(&mut nearest));
            let sites: Vec<(i64, i64)> = (0..rows * cols).filter(|&i| mask[i]).map(|i| ((i / cols) as i64, (i % cols) as i64)).collect();
            for i in (0..rows * cols).step_by(97) {
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                let best = sites.iter().map(|&(sr, sc)| ((r - sr).pow(2) + (c - sc).pow(2), sc, sr)).min();
                let (want_d, want_n) = match best {
                    Some((d2, sc, sr)) => ((d2 as f64).sqrt() as f32, (sr as usize * cols + sc as usize) as u32),
                    None => (f32::INFINITY, u32::MAX),
                };
                assert_eq!(dist[i].to_bits(), want_d.to_bits());
                assert_eq!(nearest[i], want_n);
            }
        }
    }

    #[test]
    fn wide_arithmetic_paths_match_brute_force() {
        let mut rng = SplitMix64::new(0x51DE);
        let mut edt = Edt { force_wide: true, ..Edt::new() };
        for &(rows, cols) in &[(1, 1), (1, 30), (30, 1), (17, 23), (37, 53)] {
            for density in [0.01, 0.1, 0.5, 0.9] {
                let mask = random_mask(&mut rng, rows * cols, density);
                check_against_brute_force(&mut edt, &mask, rows, cols);
            }
        }
    }

    #[test]
    fn reuse_across_sizes_is_clean() {
        let mut rng = SplitMix64::new(99);
        let mut edt = Edt::new();
        for &(rows, cols) in &[(30, 40), (3, 2), (17, 33), (1, 1), (40, 30)] {
            let mask = random_mask(&mut rng, rows * cols, 0.05);
            check_against_brute_force(&mut edt, &mask, rows, cols);
        }
    }

    #[test]
    fn f32_sqrt_equals_f64_sqrt_rounded_below_2_pow_24() {
        for d2 in 0..F32_EXACT_INT_LIMIT {
            let via_f64 = (d2 as f64).sqrt() as f32;
            let via_f32 = (d2 as f32).sqrt();
            assert_eq!(via_f64.to_bits(), via_f32.to_bits(), "d2 = {d2}");
        }
    }
}
