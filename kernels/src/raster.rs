//! Scanline rasterisation of triangles onto cell centres.
//!
//! Input: a triangle with vertices in continuous cell coordinates `(row, col)` (cell `(r, c)` has
//! its centre at `(r as f64, c as f64)`) and a `rows x cols` grid. Output: one callback per covered
//! in-grid cell with the barycentric weights of its centre.
//!
//! Invariants:
//! - The covered set is exactly `{(r, c) in grid : triangle_covers_point(v, [r, c]).is_some()}`,
//!   with bit-identical barycentric weights: the scanline computes the same f64 predicate, only
//!   without testing cells outside each row's covered interval.
//! - The predicate is the closed triangle (boundary included) evaluated in f64: the centre must lie
//!   in the vertices' bounding box and on the inner side (or on) each edge line. Each edge line is
//!   evaluated from its endpoints in a canonical order (lexicographically smaller endpoint first),
//!   so two triangles sharing an edge compute the very same value for it and a centre on the shared
//!   edge passes in at least one of them (no gaps; both is possible).
//! - Epsilon policy: none inside the kernel. Versus exact geometry, a centre within f64 rounding of
//!   an edge (about `2^-50 * coordinate magnitude` cells) may fall on either side; the tests check
//!   agreement with an independent barycentric test outside a band of `1e-9 * (1 + max|coord|)^2 /
//!   area` barycentric units.
//! - Degenerate triangles visit nothing: the three f64 orientation evaluations (each edge against
//!   its opposite vertex) must be non-zero with one sign, else the area is treated as zero.
//!   Non-finite coordinates or magnitudes above [`MAX_COORD`] also visit nothing.
//!
//! Work is proportional to the covered cells plus the triangle's row span inside the grid: per
//! row, each edge's column bound is its analytic crossing rounded to a column when the crossing
//! is provably clear of every column (see [`clear_crossing`]; no predicate evaluation, no
//! branch that mispredicts), and otherwise found from the crossing and confirmed by the
//! predicate, which is monotone along a row (every f64 operation in it is monotone).

/// Vertices with a coordinate of larger magnitude visit nothing: this keeps every product of the
/// edge functions finite (`(2 * 1e150)^2 < f64::MAX`).
pub const MAX_COORD: f64 = 1e150;

/// One edge line `E(p) = dr * (p.c - c0) - dc * (p.r - r0)` from its canonical origin.
#[derive(Debug, Clone, Copy)]
struct Edge {
    r0: f64,
    c0: f64,
    dr: f64,
    dc: f64,
    /// +1 when the triangle lies where `E >= 0`, -1 when it lies where `E <= 0`.
    inside_sign: f64,
    /// `dc / dr` (0 when `dr` is 0): the analytic crossing of a row.
    slope: f64,
    /// A crossing this far from the nearest column decides the edge's bound in the row without a
    /// predicate evaluation (infinite: never; see [`clear_crossing`]).
    clear_margin: f64,
}

impl Edge {
    /// Canonical edge of `a -> b` and the sign relating it to the traversal direction.
    fn canonical(a: [f64; 2], b: [f64; 2]) -> (Self, f64) {
        let (p0, p1, traversal) = if (a[0], a[1]) <= (b[0], b[1]) { (a, b, 1.0) } else { (b, a, -1.0) };
        let (dr, dc) = (p1[0] - p0[0], p1[1] - p0[1]);
        let slope = if dr == 0.0 { 0.0 } else { dc / dr };
        // Edges this steep in f64 terms (`|dr|` below 2^-900) always search: see `clear_crossing`
        // on underflow.
        let clear_margin = if dr.abs() >= CLEAR_MIN_DR { CLEAR_MARGIN_UNIT * (1.0 + slope.abs()) } else { f64::INFINITY };
        let edge = Self { r0: p0[0], c0: p0[1], dr, dc, inside_sign: 0.0, slope, clear_margin };
        (edge, traversal)
    }

    /// The part of `E` that depends on the row only.
    fn row_term(&self, r: f64) -> f64 {
        self.dc * (r - self.r0)
    }

    fn value_in_row(&self, row_term: f64, c: f64) -> f64 {
        self.dr * (c - self.c0) - row_term
    }

    fn value(&self, r: f64, c: f64) -> f64 {
        self.value_in_row(self.row_term(r), c)
    }

    /// Inner side or on the line (`-0.0` counts as on it). Multiplying by the sign (+-1) is exact,
    /// and branch-free: the sign differs from edge to edge, which a predictor cannot learn.
    fn is_inside(&self, value: f64) -> bool {
        self.inside_sign * value >= 0.0
    }
}

/// A validated, non-degenerate triangle ready for point tests.
#[derive(Debug, Clone, Copy)]
struct Triangle {
    /// Edge `i` runs from vertex `i` to vertex `(i + 1) % 3`, so it is opposite vertex `(i + 2) % 3`.
    edges: [Edge; 3],
    min_r: f64,
    max_r: f64,
    min_c: f64,
    max_c: f64,
}

impl Triangle {
    fn new(v: [[f64; 2]; 3]) -> Option<Self> {
        let valid = v.iter().flatten().all(|x| x.is_finite() && x.abs() <= MAX_COORD);
        if !valid {
            return None;
        }
        let mut edges = [Edge::canonical(v[0], v[1]).0; 3];
        let mut traversal = [0.0; 3];
        let mut orientation = [0.0; 3];
        for i in 0..3 {
            let (edge, t) = Edge::canonical(v[i], v[(i + 1) % 3]);
            let opposite = v[(i + 2) % 3];
            edges[i] = edge;
            traversal[i] = t;
            orientation[i] = t * edge.value(opposite[0], opposite[1]);
        }
        let sign = if orientation.iter().all(|&o| o > 0.0) {
            1.0
        } else if orientation.iter().all(|&o| o < 0.0) {
            -1.0
        } else {
            return None;
        };
        let near = v.iter().flatten().all(|x| x.abs() <= CLEAR_LIMIT);
        for i in 0..3 {
            edges[i].inside_sign = traversal[i] * sign;
            if !near {
                edges[i].clear_margin = f64::INFINITY;
            }
        }
        let rs = [v[0][0], v[1][0], v[2][0]];
        let cs = [v[0][1], v[1][1], v[2][1]];
        Some(Self {
            edges,
            min_r: rs.iter().copied().fold(f64::INFINITY, f64::min),
            max_r: rs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            min_c: cs.iter().copied().fold(f64::INFINITY, f64::min),
            max_c: cs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        })
    }

    /// Barycentric weights from the three oriented edge values (all >= 0 for a covered point).
    /// Normalising by their sum makes the weights non-negative and sum to 1 up to rounding; the
    /// sum is zero only under underflow, where equal weights are returned.
    fn barycentric(oriented: [f64; 3]) -> [f64; 3] {
        let sum = oriented[0] + oriented[1] + oriented[2];
        if sum > 0.0 {
            // Weight of vertex j comes from the edge opposite it: edge (j + 1) % 3.
            [oriented[1] / sum, oriented[2] / sum, oriented[0] / sum]
        } else {
            [1.0 / 3.0; 3]
        }
    }

    /// Oriented edge values at `(r, c)` given the per-row terms, if the point is covered by the
    /// edge tests (the caller has checked the bounding box).
    fn oriented_values(&self, row_terms: &[f64; 3], c: f64) -> Option<[f64; 3]> {
        let mut oriented = [0.0; 3];
        for i in 0..3 {
            let e = &self.edges[i];
            let value = e.value_in_row(row_terms[i], c);
            if !e.is_inside(value) {
                return None;
            }
            oriented[i] = e.inside_sign * value;
        }
        Some(oriented)
    }

    fn row_terms(&self, r: f64) -> [f64; 3] {
        [self.edges[0].row_term(r), self.edges[1].row_term(r), self.edges[2].row_term(r)]
    }

    fn covers(&self, r: f64, c: f64) -> Option<[f64; 3]> {
        let in_box = r >= self.min_r && r <= self.max_r && c >= self.min_c && c <= self.max_c;
        if !in_box {
            return None;
        }
        self.oriented_values(&self.row_terms(r), c).map(Self::barycentric)
    }

    /// Inclusive column interval of covered centres in row `r`, intersected with `[lo, hi]`.
    fn row_interval(&self, r: f64, row_terms: &[f64; 3], mut lo: i64, mut hi: i64) -> (i64, i64) {
        for (e, &t) in self.edges.iter().zip(row_terms) {
            if lo > hi {
                break;
            }
            let inside_at = |c: i64| e.is_inside(e.value_in_row(t, c as f64));
            if e.dr == 0.0 {
                // Edge parallel to the rows: the value does not depend on the column.
                if !inside_at(lo) {
                    return (1, 0);
                }
                continue;
            }
            let crossing = e.c0 + (r - e.r0) * e.slope;
            let increasing = e.inside_sign * e.dr > 0.0;
            if let Some(k) = clear_crossing(crossing, e.clear_margin) {
                // The inside is `c >= k + 1` (increasing) or `c <= k`: the clamps below are what
                // the searches return for that threshold.
                if increasing {
                    lo = lo.max((k + 1).min(hi + 1));
                } else {
                    hi = hi.min(k.max(lo - 1));
                }
            } else if increasing {
                // Value increases with the column: the inside is a right half-line.
                lo = first_true_near(lo, hi, crossing, inside_at);
            } else {
                hi = first_true_near(lo, hi, crossing, |c| !inside_at(c)) - 1;
            }
        }
        (lo, hi)
    }
}

/// Barycentric weights of `p = (row, col)` w.r.t. `v[0], v[1], v[2]` if the closed triangle covers
/// `p` under this module's f64 predicate (see the module doc), else None. This is the exact
/// per-point definition that [`rasterize_triangle`] follows.
pub fn triangle_covers_point(v: [[f64; 2]; 3], p: [f64; 2]) -> Option<[f64; 3]> {
    Triangle::new(v)?.covers(p[0], p[1])
}

/// Vertex coordinates, grid indices and crossings within this magnitude (2^20) may take the
/// clear-crossing path.
const CLEAR_LIMIT: f64 = (1u64 << 20) as f64;

/// `clear_margin = CLEAR_MARGIN_UNIT * (1 + |slope|)`, with `CLEAR_MARGIN_UNIT = 2^-24`.
const CLEAR_MARGIN_UNIT: f64 = 1.0 / (1u64 << 24) as f64;

/// Edges with `|dr|` below this (2^-900: biased exponent 1023 - 900) never take the
/// clear-crossing path.
const CLEAR_MIN_DR: f64 = f64::from_bits(123 << 52);

/// `k = floor(x)` if `x` lies more than `margin` from every integer (and within [`CLEAR_LIMIT`]).
///
/// Why this decides the edge test at every column without evaluating it. Take the edge's stored
/// `r0, c0, dr != 0, dc`, `s = dc / dr`, a grid row `r` and the integer columns `c = k, k + 1`:
/// vertex coordinates, rows and `x` are at most 2^20 in magnitude (so `|c|` at most 2^20 + 1),
/// every difference in the predicate is at most `L = 2^21` (give or take the 1, which the slack
/// below absorbs), and let `u = 2^-53`. The predicate's value `fl(fl(dr fl(c - c0)) - fl(dc
/// fl(r - r0)))` has the sign of the exact `V(c) = dr (c - X)`, `X = c0 + s (r - r0)`, whenever
/// `|V| > 2.01 u L (|dr| + |dc|) + 2^-1073` (four relative roundings before the final
/// subtraction, which cannot flip a sign, plus the absolute error of a product that underflows
/// into the subnormals), that is whenever `|c - X| > 4.02 u L (1 + |s|)` once `|dr| >= 2^-900`
/// makes the absolute term negligible (smaller `|dr|` never take this path). The computed
/// crossing `x = fl(c0 + fl(fl(r - r0) fl(s)))` is within `6.02 u L |s| + 0.51 u L` of `X`. So
/// `|c - x| > 16 u L (1 + |s|) = 2^-28 (1 + |s|)` gives the sign at `c = k` and `k + 1` (hence,
/// by monotonicity, at every column): the inside is `c > X`, i.e. `c >= k + 1`, or `c < X`,
/// i.e. `c <= k`, depending on the edge's direction. The margin used, 2^-24 (1 + |slope|), is
/// 16 times that bound. Non-finite crossings and margins (near-horizontal edges) fail the test
/// and take the search.
#[inline(always)]
fn clear_crossing(x: f64, margin: f64) -> Option<i64> {
    if !(x.abs() <= CLEAR_LIMIT) {
        return None;
    }
    // Truncation, then one down for negative non-integers: floor without a libm call. `x -
    // floor(x)` is exact for `x >= 0` and `x <= -1`, and within 2^-53 for `x` in (-1, 0),
    // far inside any margin.
    let t = x as i64;
    let k = t - i64::from((t as f64) > x);
    let frac = x - k as f64;
    (frac > margin && frac < 1.0 - margin).then_some(k)
}

/// Smallest `c` in `[lo, hi]` with `pred(c)`, or `hi + 1` if none, for `pred` monotone
/// (false then true). Gallops from `guess` (truncated and clamped: any start gives the same
/// answer), so the cost is logarithmic in the guess error, O(1) when the analytic guess is right
/// to within a few cells.
fn first_true_near(lo: i64, hi: i64, guess: f64, pred: impl Fn(i64) -> bool) -> i64 {
    if lo > hi {
        return hi + 1;
    }
    // `as` saturates (NaN gives 0): a cheap integer guess, no libm `floor` call.
    let start = (guess as i64).clamp(lo, hi);
    // Fast path: when the guess is right to within a cell (the usual case), the answer is
    // `start` (pred(start), not pred(start - 1)) or `start + 1` (not pred(start), but
    // pred(start + 1)): two evaluations of the predicate.
    if lo < start && start < hi {
        let at = pred(start);
        let (neighbour, answer) = if at { (start - 1, start) } else { (start + 1, start + 1) };
        if pred(neighbour) != at {
            return answer;
        }
    }
    // Bracket: `below` is false (or lo - 1), `above` is true (or hi + 1).
    let (mut below, mut above);
    let mut step = 1i64;
    if pred(start) {
        above = start;
        loop {
            let probe = above - step;
            if probe < lo {
                below = lo - 1;
                break;
            }
            if pred(probe) {
                above = probe;
                step *= 2;
            } else {
                below = probe;
                break;
            }
        }
    } else {
        below = start;
        loop {
            let probe = below + step;
            if probe > hi {
                above = hi + 1;
                break;
            }
            if pred(probe) {
                above = probe;
                break;
            }
            below = probe;
            step *= 2;
        }
    }
    while above - below > 1 {
        let mid = below + (above - below) / 2;
        if pred(mid) {
            above = mid;
        } else {
            below = mid;
        }
    }
    above
}

/// Calls `f(r, c, bary)` once for every cell (r, c) inside the grid whose centre point
/// (r as f64, c as f64) lies inside or on the boundary of the triangle with vertices `v` given in
/// continuous cell coordinates (row, col); bary are the barycentric weights of the centre w.r.t.
/// `v[0]`, `v[1]`, `v[2]`. Degenerate (zero-area) triangles visit nothing. Rows are visited in
/// increasing order, columns increasing within a row. See the module doc for the exact predicate.
pub fn rasterize_triangle(v: [[f64; 2]; 3], rows: usize, cols: usize, mut f: impl FnMut(usize, usize, [f64; 3])) {
    let Some(tri) = Triangle::new(v) else { return };
    for_each_row_interval(&tri, rows, cols, |r, row_terms, lo, hi| {
        for c in lo..=hi {
            if let Some(oriented) = tri.oriented_values(row_terms, c as f64) {
                f(r, c, Triangle::barycentric(oriented));
            }
        }
    });
}

/// The same cell set as [`rasterize_triangle`], as row spans: calls `f(r, c_lo, c_hi)` once per
/// row with at least one covered centre, columns `c_lo..=c_hi` inclusive. For callers that need
/// no barycentric weights (or evaluate a plane themselves), this skips the per-cell edge tests.
pub fn triangle_row_spans(v: [[f64; 2]; 3], rows: usize, cols: usize, mut f: impl FnMut(usize, usize, usize)) {
    let Some(tri) = Triangle::new(v) else { return };
    for_each_row_interval(&tri, rows, cols, |r, _, lo, hi| f(r, lo, hi));
}

/// Calls `f(r, row_terms, c_lo, c_hi)` for every grid row with a non-empty covered interval.
fn for_each_row_interval(tri: &Triangle, rows: usize, cols: usize, mut f: impl FnMut(usize, &[f64; 3], usize, usize)) {
    if rows == 0 || cols == 0 {
        return;
    }
    let (last_row, last_col) = ((rows - 1) as f64, (cols - 1) as f64);
    if tri.max_r < 0.0 || tri.min_r > last_row || tri.max_c < 0.0 || tri.min_c > last_col {
        return;
    }
    // The clear-crossing bound assumes grid indices within its limit.
    let mut local;
    let tri = if last_row.max(last_col) + 1.0 > CLEAR_LIMIT {
        local = *tri;
        local.edges.iter_mut().for_each(|e| e.clear_margin = f64::INFINITY);
        &local
    } else {
        tri
    };
    // Clamped to the grid first, so the conversions cannot saturate.
    let first_r = tri.min_r.max(0.0).ceil() as usize;
    let last_r = tri.max_r.min(last_row).floor() as usize;
    let box_lo = tri.min_c.max(0.0).ceil() as i64;
    let box_hi = tri.max_c.min(last_col).floor() as i64;
    for r in first_r..=last_r {
        let rf = r as f64;
        let row_terms = tri.row_terms(rf);
        let (lo, hi) = tri.row_interval(rf, &row_terms, box_lo, box_hi);
        if lo <= hi {
            f(r, &row_terms, lo as usize, hi as usize);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::SplitMix64;

    #[test]
    fn row_spans_cover_exactly_the_rasterized_cells() {
        let mut rng = SplitMix64::new(99);
        for _ in 0..3000 {
            let v = [0, 1, 2].map(|_| [rng.range_f64(-8.0, 30.0), rng.range_f64(-8.0, 45.0)]);
            let mut from_cells = Vec::new();
            rasterize_triangle(v, 23, 37, |r, c, _| from_cells.push((r, c)));
            let mut from_spans = Vec::new();
            triangle_row_spans(v, 23, 37, |r, lo, hi| from_spans.extend((lo..=hi).map(|c| (r, c))));
            assert_eq!(from_spans, from_cells, "{v:?}");
        }
    }

    type Visit = (usize, usize, [u64; 3]);

    fn bits(b: [f64; 3]) -> [u64; 3] {
        [b[0].to_bits(), b[1].to_bits(), b[2].to_bits()]
    }

    fn rasterized(v: [[f64; 2]; 3], rows: usize, cols: usize) -> Vec<Visit> {
        let mut out = Vec::new();
        rasterize_triangle(v, rows, cols, |r, c, b| out.push((r, c, bits(b))));
        out
    }

    fn brute_force(v: [[f64; 2]; 3], rows: usize, cols: usize) -> Vec<Visit> {
        let mut out = Vec::new();
        for r in 0..rows {
            for c in 0..cols {
                if let Some(b) = triangle_covers_point(v, [r as f64, c as f64]) {
                    out.push((r, c, bits(b)));
                }
            }
        }
        out
    }

    /// Textbook barycentrics from the signed area, independent of the kernel's formulas.
    fn independent_barycentric(v: [[f64; 2]; 3], p: [f64; 2]) -> ([f64; 3], f64) {
        let area2 = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        let total = area2(v[0], v[1], v[2]);
        let l0 = area2(p, v[1], v[2]) / total;
        let l1 = area2(v[0], p, v[2]) / total;
        ([l0, l1, 1.0 - l0 - l1], total.abs() / 2.0)
    }

    fn check_triangle(v: [[f64; 2]; 3], rows: usize, cols: usize) {
        let got = rasterized(v, rows, cols);
        let want = brute_force(v, rows, cols);
        assert_eq!(got, want, "triangle {v:?} on {rows}x{cols}");
        let Some(_) = Triangle::new(v) else {
            assert!(got.is_empty());
            return;
        };
        let scale = v.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
        let (_, area) = independent_barycentric(v, [0.0, 0.0]);
        for &(r, c, b) in &got {
            let b = b.map(f64::from_bits);
            assert!(b.iter().all(|&x| x >= 0.0));
            assert!((b[0] + b[1] + b[2] - 1.0).abs() < 1e-12, "{b:?}");
            // Reproduces the centre (loose for slivers, where the weights are ill-conditioned).
            if area > 1e-3 && scale < 1e6 {
                for axis in 0..2 {
                    let p = b[0] * v[0][axis] + b[1] * v[1][axis] + b[2] * v[2][axis];
                    let want = if axis == 0 { r as f64 } else { c as f64 };
                    let tol = 1e-13 * (1.0 + scale) * (1.0 + scale * scale / area);
                    assert!((p - want).abs() <= tol, "{p} vs {want} for {v:?}");
                }
            }
        }
        // Independent geometric check outside the epsilon band.
        if area > 1e-6 {
            let eps = 1e-9 * (1.0 + scale) * (1.0 + scale) / area;
            let visited: std::collections::HashSet<(usize, usize)> = got.iter().map(|&(r, c, _)| (r, c)).collect();
            for r in 0..rows {
                for c in 0..cols {
                    let (l, _) = independent_barycentric(v, [r as f64, c as f64]);
                    let min = l[0].min(l[1]).min(l[2]);
                    if min > eps {
                        assert!(visited.contains(&(r, c)), "missed ({r},{c}) of {v:?}");
                    }
                    if min < -eps {
                        assert!(!visited.contains(&(r, c)), "extra ({r},{c}) of {v:?}");
                    }
                }
            }
        }
    }

    fn random_point(rng: &mut SplitMix64, lo: f64, hi: f64) -> [f64; 2] {
        [rng.range_f64(lo, hi), rng.range_f64(lo, hi)]
    }

    #[test]
    fn random_triangles_match_brute_force() {
        let mut rng = SplitMix64::new(0x7A);
        let (rows, cols) = (23, 31);
        for i in 0..3000 {
            let v = match i % 6 {
                // Inside the grid.
                0 => [0; 3].map(|_| random_point(&mut rng, -0.5, 30.5)),
                // Partially outside.
                1 => [0; 3].map(|_| random_point(&mut rng, -20.0, 50.0)),
                // Larger than the grid.
                2 => [0; 3].map(|_| random_point(&mut rng, -500.0, 500.0)),
                // Small.
                3 => {
                    let base = random_point(&mut rng, 0.0, 30.0);
                    [0; 3].map(|_| {
                        let d = random_point(&mut rng, -1.5, 1.5);
                        [base[0] + d[0], base[1] + d[1]]
                    })
                }
                // Sliver: third vertex close to the segment of the first two.
                4 => {
                    let a = random_point(&mut rng, -5.0, 35.0);
                    let b = random_point(&mut rng, -5.0, 35.0);
                    let t = rng.next_f64();
                    let off = rng.range_f64(-1e-3, 1e-3) * 10f64.powi(-(rng.below(12) as i32));
                    let m = [a[0] + t * (b[0] - a[0]) + off, a[1] + t * (b[1] - a[1]) - off];
                    [a, b, m]
                }
                // Integer and half-integer vertices: centres exactly on edges.
                _ => [0; 3].map(|_| [(rng.below(70) as f64 - 20.0) / 2.0, (rng.below(90) as f64 - 20.0) / 2.0]),
            };
            check_triangle(v, rows, cols);
        }
    }

    #[test]
    fn huge_and_far_triangles_match_brute_force() {
        let mut rng = SplitMix64::new(0x7B);
        for scale in [1e3, 1e6, 1e9, 1e12, 1e15, 1e100, 1e149] {
            for _ in 0..100 {
                let v = [0; 3].map(|_| random_point(&mut rng, -scale, scale));
                check_triangle(v, 9, 13);
            }
            // A huge triangle that surely covers the grid.
            check_triangle([[-scale, -scale], [-scale, 3.0 * scale], [3.0 * scale, -scale]], 9, 13);
        }
        assert!(rasterized([[0.0, 0.0], [1e151, 0.0], [0.0, 1e151]], 5, 5).is_empty());
        assert!(rasterized([[0.0, 0.0], [f64::NAN, 0.0], [0.0, 5.0]], 5, 5).is_empty());
        assert!(rasterized([[0.0, 0.0], [f64::INFINITY, 0.0], [0.0, 5.0]], 5, 5).is_empty());
    }

    #[test]
    fn degenerate_triangles_visit_nothing() {
        let cases = [
            [[1.0, 1.0], [1.0, 1.0], [3.0, 4.0]],
            [[1.0, 1.0], [3.0, 4.0], [3.0, 4.0]],
            [[2.0, 2.0], [2.0, 2.0], [2.0, 2.0]],
            [[0.0, 0.0], [2.0, 2.0], [4.0, 4.0]],
            [[1.0, 0.0], [1.0, 3.0], [1.0, 7.0]],
            [[0.0, 2.0], [5.0, 2.0], [3.0, 2.0]],
        ];
        for v in cases {
            assert!(rasterized(v, 10, 10).is_empty(), "{v:?}");
            check_triangle(v, 10, 10);
        }
        assert!(rasterized([[0.0, 0.0], [0.0, 5.0], [5.0, 0.0]], 0, 5).is_empty());
    }

    #[test]
    fn closed_boundary_and_orientation() {
        // Right triangle with integer vertices: edges pass through centres exactly.
        let v = [[0.0, 0.0], [0.0, 4.0], [4.0, 0.0]];
        let cells: Vec<(usize, usize)> = rasterized(v, 10, 10).iter().map(|x| (x.0, x.1)).collect();
        let want: Vec<(usize, usize)> = (0..5).flat_map(|r| (0..5 - r).map(move |c| (r, c))).collect();
        assert_eq!(cells, want);
        // Same set for every vertex order and orientation.
        for perm in [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]] {
            let p = [v[perm[0]], v[perm[1]], v[perm[2]]];
            let cells_p: Vec<(usize, usize)> = rasterized(p, 10, 10).iter().map(|x| (x.0, x.1)).collect();
            assert_eq!(cells_p, want);
        }
        // Vertex weights at the vertices.
        let mut at_vertex = None;
        rasterize_triangle(v, 10, 10, |r, c, b| {
            if (r, c) == (0, 4) {
                at_vertex = Some(b);
            }
        });
        assert_eq!(at_vertex, Some([0.0, 1.0, 0.0]));
    }

    /// Every centre of the closed convex quad `q` (exact integer test) is covered by one of the two
    /// triangles of the split along the diagonal q0-q2.
    fn check_split_quad_exact(q: [[f64; 2]; 4], rows: usize, cols: usize) {
        let mut covered = vec![false; rows * cols];
        for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
            rasterize_triangle(tri, rows, cols, |r, c, _| covered[r * cols + c] = true);
        }
        let qi = q.map(|p| [(p[0] * 2.0) as i64, (p[1] * 2.0) as i64]);
        let orient = |a: [i64; 2], b: [i64; 2], p: [i64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        let sign = orient(qi[0], qi[1], qi[2]).signum();
        for r in 0..rows {
            for c in 0..cols {
                let p = [2 * r as i64, 2 * c as i64];
                let inside = (0..4).all(|i| sign * orient(qi[i], qi[(i + 1) % 4], p) >= 0);
                if inside {
                    assert!(covered[r * cols + c], "gap at ({r},{c}) in {q:?}");
                }
            }
        }
    }

    fn is_strictly_convex(q: [[f64; 2]; 4]) -> bool {
        let cross = |a: [f64; 2], b: [f64; 2], c: [f64; 2]| (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
        let s: Vec<f64> = (0..4).map(|i| cross(q[i], q[(i + 1) % 4], q[(i + 2) % 4])).collect();
        s.iter().all(|&x| x > 0.0) || s.iter().all(|&x| x < 0.0)
    }

    #[test]
    fn split_quads_leave_no_gap() {
        let mut rng = SplitMix64::new(0x7C);
        // Half-integer quads: every f64 operation is exact, so the test is exact.
        let mut tested = 0;
        while tested < 400 {
            let q = [0; 4].map(|_| [(rng.below(60) as f64 - 15.0) / 2.0, (rng.below(60) as f64 - 15.0) / 2.0]);
            if is_strictly_convex(q) {
                check_split_quad_exact(q, 17, 19);
                tested += 1;
            }
        }
        // Axis-aligned square split along its diagonal through centres (k, k).
        check_split_quad_exact([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 0.0]], 12, 12);
    }

    #[test]
    fn split_float_quads_cover_their_diagonal_and_interior() {
        let mut rng = SplitMix64::new(0x7D);
        let (rows, cols) = (21, 21);
        for _ in 0..1000 {
            // A diagonal through the centre (pr, pc) in real arithmetic; the f64 endpoints put the
            // centre within rounding of the shared edge, which both triangles evaluate identically.
            let (pr, pc) = ((3 + rng.below(15)) as f64, (3 + rng.below(15)) as f64);
            let dir = [[1.0, 2.0], [1.0, 0.0], [0.0, 1.0], [3.0, -1.0], [0.7, 0.3]][rng.below(5)];
            let (t0, t1) = (rng.range_f64(0.3, 3.0), rng.range_f64(0.3, 3.0));
            let a = [pr - t0 * dir[0], pc - t0 * dir[1]];
            let b = [pr + t1 * dir[0], pc + t1 * dir[1]];
            let normal = [-dir[1], dir[0]];
            let (s0, s1) = (rng.range_f64(0.5, 4.0), rng.range_f64(0.5, 4.0));
            let (u0, u1) = (rng.range_f64(0.1, 0.9), rng.range_f64(0.1, 0.9));
            let side = |s: f64, u: f64| [a[0] + u * (b[0] - a[0]) + s * normal[0], a[1] + u * (b[1] - a[1]) + s * normal[1]];
            let q = [a, side(s0, u0), b, side(-s1, u1)];
            let mut covered = vec![false; rows * cols];
            for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                rasterize_triangle(tri, rows, cols, |r, c, _| covered[r * cols + c] = true);
            }
            assert!(covered[pr as usize * cols + pc as usize], "diagonal centre {q:?}");
            // Centres inside the quad by a clear margin are covered.
            for r in 0..rows {
                for c in 0..cols {
                    let p = [r as f64, c as f64];
                    let margin = (0..4)
                        .map(|i| {
                            let (e0, e1) = (q[i], q[(i + 1) % 4]);
                            let len = ((e1[0] - e0[0]).powi(2) + (e1[1] - e0[1]).powi(2)).sqrt();
                            ((e1[0] - e0[0]) * (p[1] - e0[1]) - (e1[1] - e0[1]) * (p[0] - e0[0])) / len
                        })
                        .collect::<Vec<f64>>();
                    let inside = margin.iter().all(|&m| m > 1e-9) || margin.iter().all(|&m| m < -1e-9);
                    if inside {
                        assert!(covered[r * cols + c], "gap at ({r},{c}) in {q:?}");
                    }
                }
            }
        }
    }

    /// Crossings within rounding of a column: vertices a hair off integer and half-integer
    /// positions, so that edge lines pass within 1e-6..1e-16 cells of many centres (where the
    /// clear-crossing path must give way to the search).
    #[test]
    fn near_integer_crossings_match_brute_force() {
        let mut rng = SplitMix64::new(0x7E);
        for _ in 0..3000 {
            let hair = |rng: &mut SplitMix64| rng.range_f64(-1.0, 1.0) * 10f64.powi(-(6 + rng.below(11) as i32));
            let v = [0; 3].map(|_| {
                let base = [(rng.below(60) as f64 - 10.0) / 2.0, (rng.below(80) as f64 - 10.0) / 2.0];
                [base[0] + hair(&mut rng), base[1] + hair(&mut rng)]
            });
            check_triangle(v, 23, 31);
        }
    }

    /// If the crossing of edge `e` with row `r` is declared clear, asserts that the edge test
    /// agrees at the two columns around it (outside at `k`, inside at `k + 1` for an increasing
    /// edge; the reverse otherwise); returns whether it was declared clear.
    fn check_clear_verdict(e: &Edge, r: f64) -> bool {
        let Some(k) = clear_crossing(e.c0 + (r - e.r0) * e.slope, e.clear_margin) else { return false };
        let t = e.row_term(r);
        let inside = |c: i64| e.is_inside(e.value_in_row(t, c as f64));
        let increasing = e.inside_sign * e.dr > 0.0;
        assert_eq!((inside(k), inside(k + 1)), (!increasing, increasing), "row {r} edge {e:?}");
        true
    }

    /// Whenever the crossing is declared clear of every column, the edge test itself agrees at the
    /// two columns around it (so, by monotonicity, at all of them); and it is declared clear for
    /// crossings well away from a column.
    #[test]
    fn clear_crossings_agree_with_the_edge_test() {
        let mut rng = SplitMix64::new(0x7F);
        let mut clear = 0;
        for i in 0..20_000 {
            let scale = [2.0, 60.0, 1e4, 1e6][i % 4];
            let v = [0; 3].map(|_| random_point(&mut rng, -scale, scale));
            let Some(tri) = Triangle::new(v) else { continue };
            for _ in 0..8 {
                let r = rng.below(1 << 12) as f64;
                for e in tri.edges.iter().filter(|e| e.dr != 0.0) {
                    clear += usize::from(check_clear_verdict(e, r));
                }
            }
        }
        assert!(clear > 100_000, "{clear}");
        assert_eq!(clear_crossing(3.5, 1e-9), Some(3));
        assert_eq!(clear_crossing(-3.5, 1e-9), Some(-4));
        assert_eq!(clear_crossing(-0.25, 1e-9), Some(-1));
        for unclear in [3.0, -2.0, 0.0, 3.0 + 1e-12, 4.0 - 1e-12, f64::NAN, f64::INFINITY, 2e6] {
            assert_eq!(clear_crossing(unclear, 1e-9), None, "{unclear}");
        }
        assert_eq!(clear_crossing(3.5, f64::INFINITY), None);
    }

    /// The regime where the margin is tight: vertices, rows and crossings up to the 2^20 limit,
    /// slopes up to 2^24, crossings placed 2^-60..2^-2 from a column. Every "clear" verdict must
    /// agree with the edge test; and the limit itself: the constants are what the doc derives
    /// from, and 2^-900 is the smallest `|dr|` let through.
    #[test]
    fn clear_crossings_agree_at_the_limits() {
        let mut rng = SplitMix64::new(0x80);
        let pow2 = |rng: &mut SplitMix64, lo: i32, hi: i32| {
            let sign = if rng.chance(0.5) { -1.0 } else { 1.0 };
            sign * (1.0 + rng.next_f64()) * 2f64.powi(lo + rng.below((hi - lo + 1) as usize) as i32)
        };
        let mut clear = 0;
        for _ in 0..300_000 {
            let (r0, r) = (rng.range_f64(-CLEAR_LIMIT, CLEAR_LIMIT), rng.below(1 << 20) as f64);
            let (dr, slope) = (pow2(&mut rng, -30, 21), pow2(&mut rng, -40, 24));
            let column = rng.below(1 << 21) as f64 - CLEAR_LIMIT;
            let c0 = column + pow2(&mut rng, -60, -2) - (r - r0) * slope;
            let (p0, p1) = ([r0, c0], [r0 + dr, c0 + slope * dr]);
            if !p0.iter().chain(&p1).all(|x| x.abs() <= CLEAR_LIMIT) {
                continue;
            }
            let (mut e, _) = Edge::canonical(p0, p1);
            e.inside_sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
            clear += usize::from(check_clear_verdict(&e, r));
        }
        assert!(clear > 100_000, "{clear}");
        assert_eq!((CLEAR_LIMIT, CLEAR_MARGIN_UNIT, CLEAR_MIN_DR), (2f64.powi(20), 2f64.powi(-24), 2f64.powi(-900)));
        let steep = Edge::canonical([0.0, 0.0], [2f64.powi(-901), 3.0]).0;
        assert_eq!(steep.clear_margin, f64::INFINITY);
    }

    /// Beyond the limits (a row longer than 2^20 cells, vertices beyond 2^20) the search alone
    /// decides, and still agrees with the per-cell predicate.
    #[test]
    fn rows_and_vertices_beyond_the_clear_limit_match_brute_force() {
        let cols = (1usize << 20) + 9;
        let mut rng = SplitMix64::new(0x81);
        for _ in 0..20 {
            let v = [0; 3].map(|_| [rng.range_f64(-3.0, 4.0), rng.range_f64(-8.0, cols as f64 + 8.0)]);
            let mut spans = Vec::new();
            triangle_row_spans(v, 2, cols, |r, lo, hi| spans.push((r, lo, hi)));
            let mut want = Vec::new();
            for r in 0..2usize {
                let covered: Vec<usize> = (0..cols).filter(|&c| triangle_covers_point(v, [r as f64, c as f64]).is_some()).collect();
                if let (Some(&lo), Some(&hi)) = (covered.first(), covered.last()) {
                    assert_eq!(hi + 1 - lo, covered.len(), "one interval per row");
                    want.push((r, lo, hi));
                }
            }
            assert_eq!(spans, want, "{v:?}");
        }
        for scale in [2f64.powi(21), 1e9] {
            for _ in 0..200 {
                let v = [0; 3].map(|_| random_point(&mut rng, -scale, scale));
                check_triangle(v, 9, 13);
            }
        }
    }

    #[test]
    fn first_true_near_finds_the_threshold() {
        for lo in -3..3i64 {
            for hi in lo - 1..lo + 12 {
                for threshold in lo - 2..hi + 3 {
                    for guess in [-1e300, -5.0, -2.5, -0.5, 0.0, 0.99, 2.5, 7.0, 11.5, 1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                        let got = first_true_near(lo, hi, guess, |c| c >= threshold);
                        let want = threshold.clamp(lo, hi + 1).max(lo);
                        let want = if lo > hi { hi + 1 } else { want };
                        assert_eq!(got, want, "lo {lo} hi {hi} t {threshold} g {guess}");
                    }
                }
            }
        }
    }
}
