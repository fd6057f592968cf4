//! Exact Euclidean distance transform with a nearest-site map.
//!
//! Input: a row-major `rows x cols` mask `is_site` and a distance unit. Outputs: `dist[i]`, the
//! Euclidean distance in cells from cell `i` to the nearest site, times the unit (0 at sites,
//! `f32::INFINITY` when the grid has no site), and with [`Edt::run_offsets`] one nearest site of
//! every cell, as its offset `(site row - row, site column - column)` (`[0, 0]` when there is
//! none). Cells outside the grid are never sites.
//!
//! Invariants:
//! - Squared distances are computed in exact integer arithmetic, and `dist[i]` is bit-identical to
//!   `((dr * dr + dc * dc) as f64).sqrt() as f32 * unit` of the minimal integer squared distance.
//! - Tie-breaking (documented rule, followed exactly): among all sites at the minimal distance,
//!   the nearest site is the one with the smallest column, and among those the smallest row. In
//!   other words the chosen site minimises the key `(squared distance, site column, site row)`.
//!
//! Algorithm (Meijster-style, two separable passes):
//! - Pass 1, per column: the distance to the nearest site above and below in the cell's own
//!   column (ties to the upper one), from an upward sweep stored per cell and a downward sweep
//!   fused with pass 2. Both run row by row over all columns at once with branch-free saturating
//!   arithmetic, so they vectorise: bytes for grids of fewer than 256 rows (16 columns per SSE2
//!   instruction), 16-bit or 32-bit lanes for taller ones.
//! - Pass 2, per row (top-down): the lower envelope of the parabolas `h(c) + (x - c)^2` over the
//!   columns `c` that hold a site (`h` = squared vertical distance from pass 1), built with
//!   Meijster's integer test (a newcomer pops the top parabola when it is strictly better at the
//!   top's first owned column; ties stay with the smaller column) and integer starts
//!   `floor(num / den) + 1`, the division done exactly as a multiplication by a precomputed
//!   reciprocal. Candidates come from bit masks of the row (a `trailing_zeros` walk) and leave
//!   out two kinds of parabolas that provably own no column but possibly their own site: run
//!   interiors (sites whose row neighbours are sites) and parabolas dominated by a pair of nearby
//!   columns (a vectorised 16-bit test); both keep every other owner unchanged and spare most
//!   of the envelope's pops, whose branches mispredict. Every kept parabola owns at least one
//!   column; each writes its values in fixed 8-wide vector blocks from its start straight into
//!   the output (the next parabola, or the next row written afterwards, overwrites the excess),
//!   and run interiors get 0 and themselves by one fill per run.
//!
//! Measured speed: see [`Edt`].

/// Lane type of the vertical pass: the distance from a cell to the nearest site above (or
/// below) in its column, saturating at `FAR` ("no site that way"). `FAR` exceeds every real
/// distance (`rows - 1`) for the grids a type is chosen for, so saturation never loses one.
trait Dist: Copy + Default + Ord + std::fmt::Debug {
    const FAR: Self;
    /// Columns per sweep block (two SSE2 registers).
    const BLOCK: usize;
    /// Whether the type has the dominance filter.
    const DOMINANCE: bool;
    /// The distance one row farther, or 0 on a site; bit arithmetic, which vectorises (a select
    /// on a loaded flag tends to be compiled into a mispredicting branch).
    fn step(self, site: bool) -> Self;
    fn get(self) -> i64;
    /// A row index (below `FAR` for the grids the type is chosen for).
    fn from_row(r: usize) -> Self;
    fn wrapping_add(self, other: Self) -> Self;
    fn wrapping_sub(self, other: Self) -> Self;
    /// Dominance flags of a row (see [`RowPass::drop_dominated`]) from the squared heights padded by
    /// `G_PAD` `FAR` columns on each side, into `out` (one 0/1 byte per column). Called only for
    /// types with the filter ([`Dist::DOMINANCE`]).
    fn dominance_flags(heights: &[u16], rows: usize, out: &mut [u8]);
    /// `self^2` for the dominance filter, `u16::MAX` for `FAR` (only meaningful for bytes).
    fn height16(self) -> u16;
}

macro_rules! dist_impl {
    ($t:ty, $far:expr, $dominance:expr, $dominance_flags:expr) => {
        impl Dist for $t {
            const FAR: Self = $far;
            const DOMINANCE: bool = $dominance;
            const BLOCK: usize = 32 / std::mem::size_of::<$t>();
            fn step(self, site: bool) -> Self {
                self.saturating_add(1) & <$t>::from(site).wrapping_sub(1)
            }
            fn get(self) -> i64 {
                i64::from(self)
            }
            fn from_row(r: usize) -> Self {
                r as $t
            }
            fn wrapping_add(self, other: Self) -> Self {
                <$t>::wrapping_add(self, other)
            }
            fn wrapping_sub(self, other: Self) -> Self {
                <$t>::wrapping_sub(self, other)
            }
            fn dominance_flags(heights: &[u16], rows: usize, out: &mut [u8]) {
                $dominance_flags(heights, rows, out)
            }
            fn height16(self) -> u16 {
                if self == Self::FAR {
                    u16::MAX
                } else {
                    (self as u16).wrapping_mul(self as u16)
                }
            }
        }
    };
}

// Rows < 256: bytes, 16 columns per SSE2 instruction (saturating add, unsigned min), with the
// dominance filter.
dist_impl!(u8, u8::MAX, true, |heights: &[u16], rows: usize, out: &mut [u8]| {
    // With rows <= 128 a real `4 h(c)` (h <= 127^2) cannot saturate, which spares a test.
    if rows <= 128 {
        dominance_flags_u8::<false>(heights, out)
    } else {
        dominance_flags_u8::<true>(heights, out)
    }
});
// Rows < 2^15: signed 16-bit lanes (SSE2 has a signed, not an unsigned, 16-bit min).
dist_impl!(i16, i16::MAX, false, |_: &[u16], _: usize, _: &mut [u8]| {});
// Otherwise (rows < 2^29).
dist_impl!(i32, i32::MAX, false, |_: &[u16], _: usize, _: &mut [u8]| {});

/// Dominance flags for byte distances from their squares (padded like `g`, see
/// [`Dist::height16`]: exact, `254^2 < 2^16`, and `u16::MAX` for a `FAR` column, one without
/// sites), in 16-bit lanes with saturating sums. Column `c` is flagged when a pair of site
/// columns `a = c - da`, `b = c + db` leaves it no real abscissa, i.e. `bp(c, b) <= bp(a, c)`
/// for the breakpoints `bp`, which multiplies out to
/// `da h(b) + db h(a) + da db (da + db) <= (da + db) h(c)`; pairs (1, 1), (2, 1), (1, 2), (3, 1)
/// and (1, 3) (the nearer ones catch the most). The test is conservative (keeping a candidate is
/// always correct): a saturated right side never flags (`SATURATING`: it can happen with 129
/// rows or more), and a saturated left side (which includes every `FAR` neighbour) exceeds any
/// unsaturated right side; otherwise both sides are exact.
#[inline(never)]
fn dominance_flags_u8<const SATURATING: bool>(heights: &[u16], out: &mut [u8]) {
    let n = out.len();
    let h = &heights[..n + 2 * G_PAD];
    let at = |offset: usize| &h[offset..offset + n];
    let (m3, m2, m1, c0, p1, p2, p3) = (at(0), at(1), at(2), at(3), at(4), at(5), at(6));
    for (i, o) in out.iter_mut().enumerate() {
        let (a3, a2, a1, hc, b1, b2, b3) = (m3[i], m2[i], m1[i], c0[i], p1[i], p2[i], p3[i]);
        let twice = hc.saturating_add(hc);
        let thrice = twice.saturating_add(hc);
        let four = twice.saturating_add(twice);
        let flag = |lhs: u16, rhs: u16| (lhs <= rhs) & (!SATURATING || rhs != u16::MAX);
        let d11 = flag(a1.saturating_add(b1).saturating_add(2), twice);
        let d21 = flag(a2.saturating_add(b1).saturating_add(b1).saturating_add(6), thrice);
        let d12 = flag(a1.saturating_add(a1).saturating_add(b2).saturating_add(6), thrice);
        let d31 = flag(a3.saturating_add(b1).saturating_add(b1).saturating_add(b1).saturating_add(12), four);
        let d13 = flag(a1.saturating_add(a1).saturating_add(a1).saturating_add(b3).saturating_add(12), four);
        *o = u8::from(d11 | d21 | d12 | d31 | d13);
    }
}

/// Grids with a side of this many cells or more are rejected: with it the `i32` sentinels stay
/// farther than any real site, and every squared distance and envelope numerator stays below
/// 2^61, so i64 never overflows. The hot loops rely on these bounds and use wrapping arithmetic,
/// which never actually wraps but spares the dev profile's overflow checks (they block
/// vectorisation and branch-free selects).
const MAX_SIDE_CELLS: usize = 1 << 29;

/// Squared distances below this are exact in `f32`, which enables the narrow mode (see
/// [`Edt::run`]).
const F32_EXACT_INT_LIMIT: i64 = 1 << 24;

/// `FAR` columns padding the per-row `g` buffer on each side (column c at index c + G_PAD), for
/// the dominance filter's neighbours up to 3 columns away.
const G_PAD: usize = 3;

/// Width of the vector blocks of the narrow-mode writer.
const BLOCK: usize = 8;
/// Lane offsets of a block.
const LANES: [f32; BLOCK] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];

/// One parabola `h + (x - col)^2` of a row's lower envelope, owning the integer columns from
/// `start` to the next parabola's start.
#[derive(Debug, Default, Clone, Copy)]
struct Parabola {
    col: i64,
    /// `h + col^2`.
    f: i64,
    start: i64,
}

/// The nearest-site output of a run: none ([`NoSite`]) or a site offset (`[i16; 2]`), written
/// per cell from the cell's and the site's row and column.
trait Site: Copy + Default {
    /// Whether the run writes this output at all.
    const WRITTEN: bool;
    /// The value of a grid without sites.
    const NONE: Self;
    /// The value at cell `(row, col)` whose nearest site is `(site_row, site_col)`.
    fn of(row: i64, col: i64, site_row: i64, site_col: i64) -> Self;
    /// The writer's scratch row of this type (see `RowPass::row_dist`).
    fn scratch(rows: &mut SiteRows) -> &mut Vec<Self>;
}

/// The writer's scratch rows of the site outputs, one per type.
#[derive(Debug, Default, Clone)]
struct SiteRows {
    none: Vec<NoSite>,
    offset: Vec<[i16; 2]>,
}

/// No nearest-site output.
#[derive(Debug, Default, Clone, Copy)]
struct NoSite;

impl Site for NoSite {
    const WRITTEN: bool = false;
    const NONE: Self = NoSite;
    #[inline(always)]
    fn of(_: i64, _: i64, _: i64, _: i64) -> Self {
        NoSite
    }
    fn scratch(rows: &mut SiteRows) -> &mut Vec<Self> {
        &mut rows.none
    }
}

impl Site for [i16; 2] {
    const WRITTEN: bool = true;
    const NONE: Self = [0, 0];
    #[inline(always)]
    fn of(row: i64, col: i64, site_row: i64, site_col: i64) -> Self {
        [site_row.wrapping_sub(row) as i16, site_col.wrapping_sub(col) as i16]
    }
    fn scratch(rows: &mut SiteRows) -> &mut Vec<Self> {
        &mut rows.offset
    }
}

/// `ceil(2^64 / d)` for `d >= 2`. With `m = ceil(2^64 / d) = (2^64 + e) / d`, `0 <= e < d`:
/// `n * m / 2^64 = n / d + n e / (d 2^64)`, and the excess is below `1 / d` (the smallest gap
/// between the fraction of `n / d` and the next integer) when `n e < 2^64`, in particular when
/// `n d <= 2^64`; then `(n * m) >> 64 = floor(n / d)` exactly.
fn reciprocal(d: u64) -> u64 {
    u64::MAX / d + 1
}

/// Runs `$body` on fixed-length column ranges of `$block` columns (the optimiser sees the length,
/// so each is straight vector code without a scalar remainder loop) and, when `$cols` is no
/// multiple of the block, once more on the last `$block` columns. The sweep updates are pure
/// functions of other rows' values, so recomputing the overlap is harmless. Rows shorter than a
/// block are one short range.
macro_rules! for_blocks {
    ($cols:expr, $block:expr, |$range:ident| $body:block) => {{
        let (cols, block) = ($cols, $block);
        if cols < block {
            let $range = 0..cols;
            $body
        } else {
            let mut x = 0;
            while x + block <= cols {
                let $range = x..x + block;
                $body
                x += block;
            }
            if x < cols {
                let $range = cols - block..cols;
                $body
            }
        }
    }};
}

/// One row of a sweep: distance to the nearest site at or on the far side of this row, from the
/// previous row's (above for the downward sweep, below for the upward one). Separate slice
/// arguments of a non-inlined function tell the optimiser that they do not alias, so the loop is
/// vectorised without a runtime overlap check.
#[inline(never)]
fn sweep_row<D: Dist>(sites: &[bool], prev: &[D], out: &mut [D]) {
    for_blocks!(sites.len(), D::BLOCK, |range| {
        for ((o, &p), &site) in out[range.clone()].iter_mut().zip(&prev[range.clone()]).zip(&sites[range]) {
            *o = p.step(site);
        }
    });
}

/// One row of the downward sweep merged with the stored upward one: `above` (distance to the
/// nearest site at or above) from the previous row's `prev_above`, then `g` = the smaller of it
/// and `below`, and `site_row` = the row of that site, the upper one on ties (which makes the
/// final rule "smallest row"; garbage in columns without sites, which are never read).
#[allow(clippy::too_many_arguments)]
#[inline(never)]
fn sweep_merge_row<D: Dist, const HEIGHTS: bool>(
    row: D,
    sites: &[bool],
    below: &[D],
    prev_above: &[D],
    above: &mut [D],
    g: &mut [D],
    site_row: &mut [D],
    heights: &mut [u16],
) {
    for_blocks!(sites.len(), D::BLOCK, |range| {
        let (sites, below, prev_above) = (&sites[range.clone()], &below[range.clone()], &prev_above[range.clone()]);
        let (above, g, site_row) = (&mut above[range.clone()], &mut g[range.clone()], &mut site_row[range.clone()]);
        for (((((a, gg), sr), &pa), &b), &site) in above.iter_mut().zip(g.iter_mut()).zip(site_row).zip(prev_above).zip(below).zip(sites) {
            *a = pa.step(site);
            let up = *a <= b;
            *gg = if up { *a } else { b };
            *sr = if up { row.wrapping_sub(*a) } else { row.wrapping_add(b) };
        }
        if HEIGHTS {
            // Squared heights for the dominance filter, from the values just computed (read
            // back well after they were written, unlike a separate pass right before the
            // filter, whose shifted loads would wait on the stores).
            for (hh, &gg) in heights[range].iter_mut().zip(g.iter()) {
                *hh = gg.height16();
            }
        }
    });
}

/// A 0/1 byte.
trait Flag: Copy {
    fn byte(self) -> u8;
}

impl Flag for bool {
    fn byte(self) -> u8 {
        u8::from(self)
    }
}

impl Flag for u8 {
    fn byte(self) -> u8 {
        self
    }
}

/// Eight 0/1 bytes as bits 0..8: one (load-combined) word, whose multiplication moves byte k's
/// bit to bit 56 + k without carries (all partial products land on distinct bits).
fn pack8<F: Flag>(c8: &[F]) -> u64 {
    let bytes: [u8; 8] = std::array::from_fn(|k| c8[k].byte());
    u64::from_le_bytes(bytes).wrapping_mul(0x0102_0408_1020_4080) >> 56
}

/// Sixty-four bools as a word.
fn pack64<F: Flag>(c64: &[F]) -> u64 {
    c64.chunks_exact(8).enumerate().fold(0, |word, (i, c8)| word | (pack8(c8) << (8 * i)))
}

/// Bit `x % 64` of `words[x / 64]` = `flags[x]` (`words.len() == flags.len() / 64 + 1`); bits past
/// the row are zero.
fn pack_bits<F: Flag>(flags: &[F], words: &mut [u64]) {
    let mut chunks = flags.chunks_exact(64);
    for (w, c64) in words.iter_mut().zip(chunks.by_ref()) {
        *w = pack64(c64);
    }
    let tail = chunks.remainder();
    let mut eights = tail.chunks_exact(8);
    let mut word = 0u64;
    for (i, c8) in eights.by_ref().enumerate() {
        word |= pack8(c8) << (8 * i);
    }
    let done = tail.len() - eights.remainder().len();
    for (k, &b) in eights.remainder().iter().enumerate() {
        word |= u64::from(b.byte()) << (done + k);
    }
    words[flags.len() / 64] = word;
}

/// Resize `v` to `n` only when its length differs: every buffer is fully overwritten before it
/// is read, so a warmed-up instance neither allocates nor zeroes.
fn fit<T: Clone + Default>(v: &mut Vec<T>, n: usize) {
    if v.len() != n {
        v.clear();
        v.resize(n, T::default());
    }
}

/// Pass-1 buffers for one lane type.
#[derive(Debug, Default, Clone)]
struct VerticalPass<D> {
    /// Per cell: distance to the nearest site at or below in its column (`FAR` if none).
    below: Vec<D>,
    /// A row of `FAR`: the upward sweep's row `rows` and the downward sweep's row -1.
    far: Vec<D>,
    /// The downward sweep's distances to the nearest site at or above, for the current and the
    /// previous row, alternating.
    above: [Vec<D>; 2],
    /// Per column of the current row: distance to the chosen nearest site of the column.
    g: Vec<D>,
    /// Per column of the current row: row of that site.
    site_row: Vec<D>,
}

/// Pass-2 buffers.
#[derive(Debug, Default, Clone)]
struct RowPass {
    /// Bit per column: the column holds at least one site.
    has_site: Vec<u64>,
    /// Bit per column of the current row: site; one extra word so that the virtual site right of
    /// the row has a bit.
    site_bits: Vec<u64>,
    /// Bit per column: envelope candidate of the current row.
    candidates: Vec<u64>,
    /// Bit per column: site of the current row whose row neighbours are sites too.
    interiors: Vec<u64>,
    /// Dominance filter: squared heights of the current row (padded like `g`, written by the
    /// downward sweep), flags per column and their bits.
    heights16: Vec<u16>,
    dominated: Vec<u8>,
    dominated_bits: Vec<u64>,
    /// The current row's lower envelope.
    envelope: Vec<Parabola>,
    /// The writer's output for the last row (`cols + BLOCK`: blocks run past the row end; the
    /// other rows run into the next row, which is written later).
    row_dist: Vec<f32>,
    row_sites: SiteRows,
    /// `reciprocal(2 k)` at index `k` (index 0 unused), for `k` up to the current `cols` rounded
    /// up to a power of two.
    reciprocals: Vec<u64>,
}

/// Reusable buffers of the distance transform (no allocation once warmed up for a size).
///
/// Measured speed: release profile on the 2-core Xeon VM shared with other jobs (its speed
/// drifts by 10 % over minutes, so compare figures from one session); `examples/kernel_bench.rs`
/// (minimum over rounds that each cycle through 8 sector masks of the product's shape, a few
/// rectangular holes, ~25 % passable) and callgrind instructions per call. D_free (sites = the
/// ~75 % cells outside the free space) / D_free with the nearest sites / D_obs (sites = the ~25 %
/// free cells) / D_obs with the nearest sites (written as indices then; as offsets, in a later
/// session: 11.1 / 13.0 / 14.8 / 17.5 us at 51x101, 44 / 49 / 61 / 70 us at 101x201):
/// - 51x101: 12.0 / 14.3 / 16.3 / 18.6 us, 202k / 226k / 264k / 289k instructions (the previous
///   Felzenszwalb-style kernel, same session: 26.6 / 29.7 / 29.7 / 33.4 us, 464k / 536k / 522k /
///   595k);
/// - 101x201: 48 / 50 / 66 / 71 us, 0.65M / 0.73M / 0.94M / 1.03M instructions (before: 104 / 114
///   / 117 / 126 us, 1.76M / 2.05M / 2.05M / 2.33M).
///
/// The 12 us (51x101) target holds for D_free only, and the 45 us (101x201) one for none (D_free
/// misses it by ~7 %): the D_obs rows hold about
/// twice the envelope candidates (most columns have sites, few are run interiors), and the
/// envelope build plus the block writer cost ~40 instructions per candidate and ~25 per kept
/// parabola, with one mispredicted branch per pop; the remaining third is the vectorised passes.
#[derive(Debug, Default, Clone)]
pub struct Edt {
    bytes: VerticalPass<u8>,
    shorts: VerticalPass<i16>,
    ints: VerticalPass<i32>,
    rows: RowPass,
    /// Tests: use the integer-division, f64 square-root and 32-bit sweep paths that only large
    /// grids need.
    #[cfg(test)]
    force_wide: bool,
}

impl Edt {
    pub fn new() -> Self {
        Self::default()
    }

    /// Distance transform of `is_site` (see the module doc for the exact contract and tie rule),
    /// in units of `unit` cells: `dist[i]` is the f32 distance in cells times `unit`, the same
    /// f32 product a separate pass would give (`unit = 1` gives cells, the cell size metres).
    ///
    /// # Panics
    /// If a slice length differs from `rows * cols`, if a side is `2^29` cells or more, or if
    /// `unit` is not positive and finite.
    pub fn run(&mut self, is_site: &[bool], rows: usize, cols: usize, unit: f32, dist: &mut [f32]) {
        self.run_with::<NoSite>(is_site, rows, cols, unit, dist, &mut []);
    }

    /// [`Edt::run`] with the offset `(site row - row, site column - column)` of every cell's
    /// nearest site (by the module's tie rule) into `offsets`; `[0, 0]` at the sites, and
    /// everywhere when the grid has no site.
    ///
    /// # Panics
    /// As [`Edt::run`], and if a side is more than `2^15` cells (offsets must fit `i16`).
    pub fn run_offsets(&mut self, is_site: &[bool], rows: usize, cols: usize, unit: f32, dist: &mut [f32], offsets: &mut [[i16; 2]]) {
        const MAX_OFFSET_SIDE: usize = i16::MAX as usize + 1;
        assert!(rows <= MAX_OFFSET_SIDE && cols <= MAX_OFFSET_SIDE, "grid side too large for i16 offsets");
        self.run_with(is_site, rows, cols, unit, dist, offsets);
    }

    /// The checks and the dispatch by lane type and mode, for one site output (`nearest` is
    /// empty for [`NoSite`]).
    fn run_with<S: Site>(&mut self, is_site: &[bool], rows: usize, cols: usize, unit: f32, dist: &mut [f32], nearest: &mut [S]) {
        let cells = rows.saturating_mul(cols);
        assert!(rows < MAX_SIDE_CELLS && cols < MAX_SIDE_CELLS, "grid side too large");
        assert!(unit > 0.0 && unit.is_finite(), "distance unit {unit} is not positive and finite");
        assert_eq!(is_site.len(), cells, "is_site length");
        assert_eq!(dist.len(), cells, "dist length");
        if S::WRITTEN {
            assert_eq!(nearest.len(), cells, "nearest length");
        }
        if cells == 0 {
            return;
        }
        // Narrow mode: squared distances exact in f32 (vector arithmetic and square roots) and
        // exact reciprocal division: envelope numerators are below rows^2 + 2 cols^2 and
        // denominators below 2 cols, so `max_d2 < 2^24` (sides < 4097) gives `num * den < 2^64`.
        let max_d2 = ((rows - 1) * (rows - 1) + (cols - 1) * (cols - 1)) as i64;
        let wide = max_d2 >= F32_EXACT_INT_LIMIT || self.force_wide();
        let p = &mut self.rows;
        match (rows <= usize::from(u8::MAX), rows <= i16::MAX as usize, wide) {
            (true, _, false) => run_passes::<u8, S, false>(&mut self.bytes, p, is_site, rows, cols, unit, dist, nearest),
            (false, _, false) => run_passes::<i16, S, false>(&mut self.shorts, p, is_site, rows, cols, unit, dist, nearest),
            (_, true, true) => run_passes::<i16, S, true>(&mut self.shorts, p, is_site, rows, cols, unit, dist, nearest),
            (_, false, true) => run_passes::<i32, S, true>(&mut self.ints, p, is_site, rows, cols, unit, dist, nearest),
        }
    }

    fn force_wide(&self) -> bool {
        #[cfg(test)]
        if self.force_wide {
            return true;
        }
        false
    }
}

/// Both passes for one lane type and site output; `WIDE`: integer divisions and scalar f64
/// square roots.
#[allow(clippy::too_many_arguments)]
fn run_passes<D: Dist, S: Site, const WIDE: bool>(
    v: &mut VerticalPass<D>,
    p: &mut RowPass,
    is_site: &[bool],
    rows: usize,
    cols: usize,
    unit: f32,
    dist: &mut [f32],
    nearest: &mut [S],
) {
    let cells = rows * cols;
    let words = cols / 64 + 1;
    // Pass 1, upward half, stored per cell.
    fit(&mut v.below, cells);
    if v.far.len() != cols {
        v.far.clear();
        v.far.resize(cols, D::FAR);
    }
    for r in (0..rows).rev() {
        let (head, done) = v.below.split_at_mut((r + 1) * cols);
        let prev = if r + 1 == rows { &v.far[..] } else { &done[..cols] };
        sweep_row(&is_site[r * cols..(r + 1) * cols], prev, &mut head[r * cols..]);
    }
    // Row 0's distances are FAR exactly in the columns without sites.
    p.has_site.clear();
    p.has_site.resize(words, 0);
    let mut any_site = false;
    for (c, &d) in v.below[..cols].iter().enumerate() {
        let has = d != D::FAR;
        p.has_site[c / 64] |= u64::from(has) << (c % 64);
        any_site |= has;
    }
    if !any_site {
        dist.fill(f32::INFINITY);
        nearest.fill(S::NONE);
        return;
    }
    // Power-of-two sizes: see `RowPass::build_envelope`.
    let pow2_cols = cols.next_power_of_two();
    if p.reciprocals.len() != pow2_cols {
        p.reciprocals.clear();
        p.reciprocals.push(0);
        p.reciprocals.extend((1..pow2_cols as u64).map(|k| reciprocal(2 * k)));
    }
    // `g` is padded by `G_PAD` FAR columns on each side (column c at index c + G_PAD).
    fit(&mut v.g, (cols + 2 * G_PAD).next_power_of_two());
    v.g[..G_PAD].fill(D::FAR);
    v.g[cols + G_PAD..cols + 2 * G_PAD].fill(D::FAR);
    fit(&mut v.site_row, pow2_cols);
    fit(&mut v.above[0], cols);
    fit(&mut v.above[1], cols);
    fit(&mut p.site_bits, words + 1);
    fit(&mut p.candidates, words);
    fit(&mut p.interiors, words);
    fit(&mut p.dominated, cols);
    // Squared heights padded like `g` (the pads `u16::MAX`, as for `FAR`).
    if p.heights16.len() != cols + 2 * G_PAD {
        p.heights16.clear();
        p.heights16.resize(cols + 2 * G_PAD, u16::MAX);
    }
    fit(&mut p.dominated_bits, words);
    fit(&mut p.envelope, (cols + 1).next_power_of_two());
    fit(&mut p.row_dist, cols + BLOCK);
    if S::WRITTEN {
        fit(S::scratch(&mut p.row_sites), cols + BLOCK);
    }
    // Pass 2 top-down, fused with the downward sweep: a row's blocks may run into the next row,
    // which is written afterwards.
    for r in 0..rows {
        let span = r * cols..(r + 1) * cols;
        let sites = &is_site[span.clone()];
        let [above_a, above_b] = &mut v.above;
        let (prev_above, above) = if r % 2 == 0 { (&*above_b, above_a) } else { (&*above_a, above_b) };
        let prev_above = if r == 0 { &v.far[..] } else { &prev_above[..] };
        let (g, heights) = (&mut v.g[G_PAD..cols + G_PAD], &mut p.heights16[G_PAD..cols + G_PAD]);
        // Squared heights only where the dominance filter runs (bytes, narrow mode).
        let (d_row, below, site_row) = (D::from_row(r), &v.below[span.clone()], &mut v.site_row[..cols]);
        if WIDE || !D::DOMINANCE {
            sweep_merge_row::<D, false>(d_row, sites, below, prev_above, above, g, site_row, heights);
        } else {
            sweep_merge_row::<D, true>(d_row, sites, below, prev_above, above, g, site_row, heights);
        }
        p.select_candidates(sites);
        if !WIDE && D::DOMINANCE {
            p.drop_dominated::<D>(rows);
        }
        let len = p.build_envelope::<D, WIDE>(&v.g, cols);
        // Where the writer's blocks may go: on into the next rows, or the scratch row at the end.
        let direct = WIDE || span.end + BLOCK <= cells;
        let out_end = if WIDE { span.end } else { span.end + BLOCK };
        emit_row::<D, S, WIDE>(p, len, &v.site_row, span, direct, out_end, unit, dist, nearest);
    }
}

/// The distances (and the nearest sites, if `S` is written) of the row at `span` from the first
/// `len + 1` entries of the envelope: written in place up to `out_end` when `direct` (the blocks
/// may run into the next rows, written afterwards), else through the scratch row; then the run
/// interiors.
#[allow(clippy::too_many_arguments)]
fn emit_row<D: Dist, S: Site, const WIDE: bool>(
    p: &mut RowPass,
    len: usize,
    site_row: &[D],
    span: std::ops::Range<usize>,
    direct: bool,
    out_end: usize,
    unit: f32,
    dist: &mut [f32],
    nearest: &mut [S],
) {
    let (cols, r) = (span.len(), span.start / span.len().max(1));
    let envelope = &p.envelope[..=len];
    if direct {
        let n_out = if S::WRITTEN { &mut nearest[span.start..out_end] } else { &mut [] };
        write_row::<D, S, WIDE>(envelope, site_row, r, unit, &mut dist[span.start..out_end], n_out);
    } else {
        let row_sites = S::scratch(&mut p.row_sites);
        let n_out = if S::WRITTEN { &mut row_sites[..] } else { &mut [] };
        write_row::<D, S, WIDE>(envelope, site_row, r, unit, &mut p.row_dist, n_out);
        dist[span.clone()].copy_from_slice(&p.row_dist[..cols]);
        if S::WRITTEN {
            nearest[span.clone()].copy_from_slice(&row_sites[..cols]);
        }
    }
    let n_row = if S::WRITTEN { &mut nearest[span.clone()] } else { &mut [] };
    p.fill_interiors::<S>(r, &mut dist[span], n_row);
}

impl RowPass {
    /// Candidate bits of a row: columns with a site, minus run interiors. A site whose row
    /// neighbours are both sites (outside the grid counts as a site here) owns only its own
    /// column: elsewhere a neighbour site is strictly nearer. Leaving it out of the envelope
    /// changes no other column's owner, and [`RowPass::fill_interiors`] writes its own answer.
    fn select_candidates(&mut self, sites: &[bool]) {
        let cols = sites.len();
        let words = self.candidates.len();
        pack_bits(sites, &mut self.site_bits[..words]);
        self.site_bits[words] = 0;
        // The virtual site right of the row.
        self.site_bits[cols / 64] |= 1 << (cols % 64);
        let mut carry_left = 1u64; // the virtual site left of the row
        for w in 0..words {
            let s = self.site_bits[w];
            let left = (s << 1) | carry_left;
            let right = (s >> 1) | (self.site_bits[w + 1] << 63);
            carry_left = s >> 63;
            let interior = s & left & right;
            self.interiors[w] = interior;
            self.candidates[w] = self.has_site[w] & !interior;
        }
    }

    /// Dominance filter (byte distances, narrow mode): column `c` wins nowhere when, for two site
    /// columns `a < c < b`, `bp(c, b) <= bp(a, c)` for the breakpoints (e.g. with the neighbours,
    /// `2 h(c) >= h(c - 1) + h(c + 1) + 2`): up to the first breakpoint `a` is at least as near
    /// (and the smaller column), beyond it `b` is nearer. Such a parabola never minimises
    /// `(f, column)`, so leaving it out changes no owner (even with its dominators left out too:
    /// the owner of a column never is one). It saves envelope candidates and most pops, whose
    /// branches mispredict. See [`dominance_flags_u8`].
    fn drop_dominated<D: Dist>(&mut self, rows: usize) {
        D::dominance_flags(&self.heights16, rows, &mut self.dominated);
        pack_bits(&self.dominated, &mut self.dominated_bits);
        for (c, &b) in self.candidates.iter_mut().zip(&self.dominated_bits) {
            *c &= !b;
        }
    }

    /// Lower envelope of the candidate parabolas over the whole row (`g`: per column, the
    /// vertical distance to its chosen site, at index `column + G_PAD` of a power-of-two sized
    /// buffer); returns its length and appends a sentinel starting at `cols`. `WIDE` selects an integer division for the
    /// exact floor division (else the multiplication by a reciprocal).
    ///
    /// Pop test (Meijster): the newcomer `u` removes the top `p` when `f_u(t_p) < f_p(t_p)` at the
    /// top's first owned column `t_p`; then `u` beats `p` on all of `p`'s columns, which are all
    /// right of the parabola below. With `k = u - p` and `F(c) = h(c) + c^2`,
    /// `f_u(x) - f_p(x) = num - 2 k x` for `num = F(u) - F(p)`, so the test is `num < 2 k t_p`,
    /// and otherwise `u` starts at the first integer where it is strictly better,
    /// `floor(num / 2k) + 1`, with `num >= 2 k t_p >= 0`. Ties at integers stay with the smaller
    /// column, so every column's owner minimises `(f, column)` over the candidates, and a kept
    /// parabola owns at least one column.
    ///
    /// Indices are masked with `len - 1` of power-of-two buffers: a no-op on valid indices that
    /// lets the optimiser drop the bounds checks.
    #[inline(always)]
    fn build_envelope<D: Dist, const WIDE: bool>(&mut self, g: &[D], cols: usize) -> usize {
        let last_col = cols as i64 - 1;
        let envelope = &mut self.envelope[..];
        let reciprocals = &self.reciprocals[..];
        let (env_mask, g_mask, recip_mask) = (envelope.len() - 1, g.len() - 1, reciprocals.len() - 1);
        let mut len = 0usize;
        // The top of the stack lives in registers: the next pop test does not wait for a store
        // to be forwarded.
        let mut top = Parabola::default();
        for (w, &word) in self.candidates.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                let c = (w * 64) | bits.trailing_zeros() as usize;
                bits &= bits - 1;
                let col = c as i64;
                let dr = g[(c + G_PAD) & g_mask].get();
                let f = dr.wrapping_mul(dr).wrapping_add(col.wrapping_mul(col));
                let mut start = 0i64;
                while len > 0 {
                    let k = col.wrapping_sub(top.col);
                    let num = f.wrapping_sub(top.f);
                    if num < k.wrapping_mul(top.start).wrapping_mul(2) {
                        len -= 1;
                        if len > 0 {
                            top = envelope[(len - 1) & env_mask];
                        }
                        continue;
                    }
                    let floor = if WIDE {
                        num / k.wrapping_mul(2)
                    } else {
                        ((u128::from(num as u64) * u128::from(reciprocals[k as usize & recip_mask])) >> 64) as i64
                    };
                    start = floor.wrapping_add(1);
                    break;
                }
                if start <= last_col {
                    top = Parabola { col, f, start };
                    envelope[len & env_mask] = top;
                    len += 1;
                }
            }
        }
        envelope[len & env_mask] = Parabola { col: 0, f: 0, start: cols as i64 };
        len
    }

    /// Run interiors (left out of the envelope): distance 0, nearest = the cell itself. One fill
    /// per run of interior bits (a run crossing a word boundary takes two).
    #[inline(always)]
    fn fill_interiors<S: Site>(&self, r: usize, dist_row: &mut [f32], nearest_row: &mut [S]) {
        let row = r as i64;
        for (w, &word) in self.interiors.iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                let first = bits.trailing_zeros() as usize;
                let len = (!(bits >> first)).trailing_zeros() as usize;
                // Clear the lowest run of ones: adding its lowest bit carries through it.
                bits &= bits.wrapping_add(bits & bits.wrapping_neg());
                let run = w * 64 + first..w * 64 + first + len;
                dist_row[run.clone()].fill(0.0);
                if S::WRITTEN {
                    for (c, n) in (run.start as i64..).zip(&mut nearest_row[run]) {
                        *n = S::of(row, c, row, c);
                    }
                }
            }
        }
    }
}

/// Every parabola of `envelope` (plus its end sentinel) writes its distances (times `unit`) and
/// sites over the
/// columns it owns, into `row_dist` / `row_nearest` (narrow mode: `cols + BLOCK` long). Narrow
/// mode: whole blocks of `BLOCK` columns from its start in f32 vector arithmetic (exact:
/// integers below 2^24) with the square root, the excess being overwritten by the next parabola
/// or landing past the row; a parabola owning more than a block loops. Wide mode: one exact
/// scalar value per column. `site_row` (power-of-two length) gives each column's site row.
#[inline(never)]
fn write_row<D: Dist, S: Site, const WIDE: bool>(
    envelope: &[Parabola],
    site_row: &[D],
    r: usize,
    unit: f32,
    row_dist: &mut [f32],
    row_nearest: &mut [S],
) {
    let Some(sr_mask) = site_row.len().checked_sub(1) else { return };
    let row = r as i64;
    for pair in envelope.windows(2) {
        let (p, next) = (pair[0], pair[1]);
        let (start, end) = (p.start as usize, next.start as usize);
        let h = p.f.wrapping_sub(p.col.wrapping_mul(p.col));
        let s_row = if S::WRITTEN { site_row[p.col as usize & sr_mask].get() } else { 0 };
        let site_at = |x: usize| S::of(row, x as i64, s_row, p.col);
        if WIDE {
            for x in start..end {
                let dx = (x as i64).wrapping_sub(p.col);
                let d2 = h.wrapping_add(dx.wrapping_mul(dx));
                row_dist[x] = (d2 as f64).sqrt() as f32 * unit;
                if S::WRITTEN {
                    row_nearest[x] = site_at(x);
                }
            }
            continue;
        }
        let h = h as f32;
        let mut x = start;
        let mut dx0 = (x as i64).wrapping_sub(p.col) as f32;
        loop {
            for (d, lane) in row_dist[x..x + BLOCK].iter_mut().zip(LANES) {
                let dx = dx0 + lane;
                *d = (h + dx * dx).sqrt() * unit;
            }
            if S::WRITTEN {
                for (k, n) in row_nearest[x..x + BLOCK].iter_mut().enumerate() {
                    *n = site_at(x + k);
                }
            }
            x += BLOCK;
            if x >= end {
                break;
            }
            dx0 += BLOCK as f32;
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
        edt.run(is_site, rows, cols, 1.0, &mut dist);
        for i in 0..rows * cols {
            assert_eq!(dist[i].to_bits(), want_dist[i].to_bits(), "dist at {i} of {rows}x{cols}");
        }
        // In other units: the distance in cells times the unit, rounded once.
        let unit = 0.05f32;
        edt.run(is_site, rows, cols, unit, &mut dist);
        for i in 0..rows * cols {
            assert_eq!(dist[i].to_bits(), (want_dist[i] * unit).to_bits(), "dist in units of {unit} at {i} of {rows}x{cols}");
        }
        if rows.max(cols) <= 1 << 15 {
            check_offsets(edt, is_site, rows, cols, &want_dist, &want_nearest);
        }
    }

    /// `run_offsets` gives the same distances and the offsets of the brute force's nearest sites
    /// (`[0, 0]` when there is none).
    fn check_offsets(edt: &mut Edt, is_site: &[bool], rows: usize, cols: usize, want_dist: &[f32], want_nearest: &[u32]) {
        let mut dist = vec![-1.0f32; rows * cols];
        let mut offsets = vec![[7i16, -7]; rows * cols];
        edt.run_offsets(is_site, rows, cols, 1.0, &mut dist, &mut offsets);
        for i in 0..rows * cols {
            assert_eq!(dist[i].to_bits(), want_dist[i].to_bits(), "offsets run: dist at {i} of {rows}x{cols}");
            let want = match want_nearest[i] {
                u32::MAX => [0, 0],
                site => {
                    let (site, i) = (site as usize, i);
                    [((site / cols) as i64 - (i / cols) as i64) as i16, ((site % cols) as i64 - (i % cols) as i64) as i16]
                }
            };
            assert_eq!(offsets[i], want, "offset at {i} of {rows}x{cols}");
        }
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
        edt.run(&[false; 12], 3, 4, 1.0, &mut dist);
        assert!(dist.iter().all(|d| *d == f32::INFINITY));
        let mut offsets = vec![[1, 1]; 12];
        dist.fill(0.0);
        edt.run_offsets(&[false; 12], 3, 4, 1.0, &mut dist, &mut offsets);
        assert!(dist.iter().all(|d| *d == f32::INFINITY));
        assert!(offsets.iter().all(|o| *o == [0, 0]));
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
            let (mut dist, mut offsets) = (vec![0.0; rows * cols], vec![[0i16; 2]; rows * cols]);
            edt.run_offsets(&mask, rows, cols, 1.0, &mut dist, &mut offsets);
            let sites: Vec<(i64, i64)> = (0..rows * cols).filter(|&i| mask[i]).map(|i| ((i / cols) as i64, (i % cols) as i64)).collect();
            for i in (0..rows * cols).step_by(97) {
                let (r, c) = ((i / cols) as i64, (i % cols) as i64);
                let best = sites.iter().map(|&(sr, sc)| ((r - sr).pow(2) + (c - sc).pow(2), sc, sr)).min();
                let want_d = best.map_or(f32::INFINITY, |(d2, _, _)| (d2 as f64).sqrt() as f32);
                assert_eq!(dist[i].to_bits(), want_d.to_bits());
                let want_offset = best.map_or([0, 0], |(_, sc, sr)| [(sr - r) as i16, (sc - c) as i16]);
                assert_eq!(offsets[i], want_offset);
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

    /// The bev stage's sector (a +-45 degree wedge from the middle of row 0) with rectangular
    /// holes, at the product's 51x101 shape, both ways round.
    #[test]
    fn sector_masks_match_brute_force() {
        let (rows, cols) = (51, 101);
        let k = (cols / 2) as i64;
        let mut rng = SplitMix64::new(0x5EC);
        let mut edt = Edt::new();
        for _ in 0..2 {
            let mut eff: Vec<bool> = (0..rows * cols)
                .map(|i| {
                    let (x, y) = ((i / cols) as i64, (i % cols) as i64 - k);
                    y.abs() <= x && x * x + y * y <= k * k
                })
                .collect();
            for _ in 0..12 {
                let (r0, c0, h, w) = (rng.below(rows), rng.below(cols), 1 + rng.below(8), 1 + rng.below(8));
                for r in r0..(r0 + h).min(rows) {
                    for c in c0..(c0 + w).min(cols) {
                        eff[r * cols + c] = false;
                    }
                }
            }
            let not_eff: Vec<bool> = eff.iter().map(|e| !e).collect();
            check_against_brute_force(&mut edt, &eff, rows, cols);
            check_against_brute_force(&mut edt, &not_eff, rows, cols);
        }
    }

    /// Every lane type of the vertical pass and both variants of the dominance filter: byte
    /// distances up to 128 rows and beyond, 16-bit ones from 256 rows, 32-bit ones from 2^15.
    #[test]
    fn tall_grids_match_brute_force() {
        let mut rng = SplitMix64::new(0x7A11);
        let mut edt = Edt::new();
        for &(rows, cols, density) in &[(129, 9, 0.05), (200, 13, 0.02), (255, 7, 0.3), (256, 5, 0.01), (700, 3, 0.005)] {
            let mask = random_mask(&mut rng, rows * cols, density);
            check_against_brute_force(&mut edt, &mask, rows, cols);
        }
        // Few sites far apart (the brute force stays cheap): 32-bit lanes (with offsets up to
        // the largest side they allow).
        for &(rows, cols) in &[(1 << 15, 1), (33_000, 1), (40_000, 2)] {
            let mut mask = vec![false; rows * cols];
            for _ in 0..3 {
                mask[rng.below(rows * cols)] = true;
            }
            check_against_brute_force(&mut edt, &mask, rows, cols);
        }
        let mut wide = Edt { force_wide: true, ..Edt::new() };
        let mask = random_mask(&mut rng, 300 * 4, 0.03);
        check_against_brute_force(&mut wide, &mask, 300, 4);
    }

    #[test]
    fn reciprocal_division_is_exact() {
        let mut rng = SplitMix64::new(0xD1F);
        for d in (2..5000u64).step_by(2) {
            let m = reciprocal(d);
            // Numerators up to the bound of the narrow mode, where `n d <= 2^64` holds.
            let limit = (1u64 << 26).min(u64::MAX / d);
            for n in [0, 1, d - 1, d, d + 1, limit - 1, limit, rng.next_u64() % limit, rng.next_u64() % (d * 3)] {
                let q = ((u128::from(n) * u128::from(m)) >> 64) as u64;
                assert_eq!(q, n / d, "{n} / {d}");
            }
        }
    }

    #[test]
    fn pack_bits_matches_flags() {
        let mut rng = SplitMix64::new(0xB175);
        for len in [0, 1, 7, 8, 9, 63, 64, 65, 101, 128, 201, 401] {
            let flags: Vec<bool> = (0..len).map(|_| rng.chance(0.5)).collect();
            let mut words = vec![u64::MAX; len / 64 + 1];
            pack_bits(&flags, &mut words);
            for (x, &f) in flags.iter().enumerate() {
                assert_eq!((words[x / 64] >> (x % 64)) & 1 == 1, f);
            }
            let tail = len % 64;
            assert_eq!(words[len / 64] >> tail, 0, "bits past the end");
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
