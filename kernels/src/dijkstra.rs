//! Exact 8-connected single-source shortest paths on a grid, with a bucket queue.
//!
//! Inputs: a row-major `rows x cols` mask `passable`, per-cell costs `cost` (>= 1 and finite on
//! passable cells), the cell size `res_m` in metres and a passable `goal` cell. Outputs: `dist[i]`
//! (metres, `f32::INFINITY` when unreachable or impassable), `pred[i]` (code into [`STEPS`] of the
//! next cell toward the goal, [`PRED_NONE`] at the goal and at unreachable cells) and `settled`
//! (reachable cells in settle order, goal first); [`GridDijkstra::run_from_into`] adds the length
//! in metres of each cell's predecessor chain (as [`tree_path_lengths`] times `res_m`), and
//! [`GridDijkstra::run_onto`] writes the same outputs indexed by a set of cells (prepared once
//! per grid by [`GridDijkstra::prepare_onto`]) instead of the grid.
//!
//! Invariants:
//! - The graph: every in-grid passable neighbour among the 8 is an edge (no corner-cutting rule),
//!   weighted by [`edge_weight`], the single definition of the f32 operation order.
//! - `dist` is the exact fixed point of `dist[v] = min_u(dist[u] + w(u, v))` evaluated in f32, so it
//!   is bit-identical to a textbook binary-heap Dijkstra (and to Bellman-Ford iterated to its fixed
//!   point) that uses the same [`edge_weight`].
//! - `dist[v] == dist[p] + edge_weight(res_m, diagonal, cost[p], cost[v])` exactly for `p` the
//!   predecessor of `v`, and `p` precedes `v` in `settled`.
//! - Deterministic: same inputs, same `pred` and `settled`. A predecessor is the first settled
//!   neighbour that produced the final distance (later equal candidates do not replace it); which
//!   of several equidistant cells settles first is decided by the queue (LIFO within a bucket),
//!   deterministically.
//!
//! Algorithm: [`GridDijkstra::prepare`] validates the grid and copies it, once for all the goals
//! of a grid, into a layout with a one-cell blocked border, so the 8 neighbours sit at fixed
//! index offsets; per cell it holds `[distance, cost / 2]`, where the distance also encodes
//! passability (-inf blocked, +inf open) and, during a run, settlement (negated). Each
//! [`GridDijkstra::run_from`] runs Dial's algorithm on a circular array of buckets whose width is
//! strictly below the smallest edge weight (see [`GridDijkstra`]'s `run_buckets` for why that is
//! exact), with LIFO buckets and lazy deletion of stale entries; the 8 relaxations of a settled
//! cell are branch-free (their outcomes are close calls between nearly equal paths), and its
//! improvements are queued once the bucket is done (or the buffer of improvements is nearly
//! full), in the same order; a cell's predecessor travels with its queue entry. Only the settled
//! cells are written out and reset. Cost ratios that would need too many buckets, a bucket ring
//! beyond its memory bound, or distances beyond the proven-exact key range fall back to a binary
//! heap over the same relaxation, which yields the same distances.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// (d_row, d_col) of the 8 moves; a predecessor code k means "my predecessor is at
/// `(r + STEPS[k].0, c + STEPS[k].1)`". `STEPS[(k + 4) % 8]` is the opposite move of `STEPS[k]`.
pub const STEPS: [(i8, i8); 8] = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];

/// Predecessor code of the goal and of unreachable or impassable cells.
pub const PRED_NONE: u8 = 255;

/// Whether move `k` of [`STEPS`] is diagonal.
pub fn step_is_diagonal(k: usize) -> bool {
    k % 2 == 1
}

/// Length of move `k` in cells: 1, or sqrt(2) for a diagonal (D_pix's increments).
fn step_cells(k: usize) -> f32 {
    if step_is_diagonal(k) {
        std::f32::consts::SQRT_2
    } else {
        1.0
    }
}

/// Length of one step in metres: `res_m` or `res_m * sqrt(2)`, rounded to f32.
fn step_length_m(res_m: f32, diagonal: bool) -> f32 {
    if diagonal {
        res_m * std::f32::consts::SQRT_2
    } else {
        res_m
    }
}

/// The one f32 formula of an edge weight given its step length; [`edge_weight`] and the hot loop
/// both go through here, so they round identically.
#[inline(always)]
fn weight_from_step_m(step_m: f32, cost_a: f32, cost_b: f32) -> f32 {
    step_m * ((cost_a + cost_b) * 0.5)
}

/// Weight of the edge between neighbouring cells a and b: `res_m * step * (cost_a + cost_b) / 2`,
/// step = 1 or sqrt(2) for diagonals. Exact f32 operation order: `s = res_m * SQRT_2` (diagonal) or
/// `s = res_m` (straight), then `s * ((cost_a + cost_b) * 0.5)`. Symmetric in `cost_a, cost_b`
/// (f32 addition commutes), and monotone non-decreasing in each cost (rounding is monotone).
pub fn edge_weight(res_m: f32, diagonal: bool, cost_a: f32, cost_b: f32) -> f32 {
    weight_from_step_m(step_length_m(res_m, diagonal), cost_a, cost_b)
}

/// Why [`GridDijkstra::prepare`], [`GridDijkstra::run`], [`GridDijkstra::run_from`] or
/// [`GridDijkstra::run_from_into`] refused their inputs. On error the outputs are left unchanged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DijkstraError {
    /// A slice length differs from `rows * cols`.
    LengthMismatch {
        cells: usize,
    },
    /// `rows * cols` exceeds `u32::MAX` (cells are reported as `u32`).
    GridTooLarge {
        rows: usize,
        cols: usize,
    },
    GoalOutOfRange {
        goal: usize,
        cells: usize,
    },
    GoalImpassable {
        goal: usize,
    },
    /// `res_m` must be positive and finite.
    InvalidResolution {
        res_m: f32,
    },
    /// A passable cell has a cost below 1, or a non-finite cost.
    InvalidCost {
        index: usize,
        cost: f32,
    },
    /// [`GridDijkstra::run_from`] without a successful [`GridDijkstra::prepare`].
    NotPrepared,
    /// [`GridDijkstra::run_onto`]: the goal reaches this many cells off the output set.
    OffTheSet {
        cells: usize,
    },
}

impl std::fmt::Display for DijkstraError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::LengthMismatch { cells } => {
                write!(f, "a grid slice does not have rows * cols = {cells} cells")
            }
            Self::GridTooLarge { rows, cols } => {
                write!(f, "grid {rows}x{cols} has more than u32::MAX cells")
            }
            Self::GoalOutOfRange { goal, cells } => {
                write!(f, "goal {goal} is outside the grid of {cells} cells")
            }
            Self::GoalImpassable { goal } => write!(f, "goal {goal} is not passable"),
            Self::InvalidResolution { res_m } => {
                write!(f, "resolution {res_m} m is not positive and finite")
            }
            Self::InvalidCost { index, cost } => {
                write!(f, "passable cell {index} has cost {cost}, not finite and >= 1")
            }
            Self::NotPrepared => write!(f, "no grid prepared"),
            Self::OffTheSet { cells } => write!(f, "the goal reaches {cells} cells off the output set"),
        }
    }
}

impl std::error::Error for DijkstraError {}

/// Largest circular bucket array the bucket queue uses; cost ratios needing more buckets go to the
/// binary-heap path (same distances, slower).
const MAX_BUCKETS: usize = 1 << 16;

/// Bucket keys (distance / bucket width) must stay below this for the f64 key error to be at most
/// 2^-11 of a bucket (relative error of two f64 roundings, 2^-52, times 2^41); see
/// [`GridDijkstra::run_buckets`]. Runs that exceed it restart on the heap path.
const KEY_LIMIT: u64 = 1 << 40;

/// `d * inv_width` rounded to the nearest integer, branch-free: adding 2^52 leaves the rounded
/// integer in the low mantissa bits. Valid for products below 2^52, which bucket-path distances
/// always satisfy (an f32 sum stops growing near 2^25 times its largest term, and `bucket_plan`
/// caps `max_weight * inv_width` at 2^16); `run_buckets` checks keys against `KEY_LIMIT` anyway.
/// The saturating `as u64` cast would cost compares and a branch per push.
#[inline(always)]
fn bucket_key(d: f32, inv_width: f64) -> u64 {
    const SHIFT: f64 = (1u64 << 52) as f64;
    (f64::from(d) * inv_width + SHIFT).to_bits() & ((1u64 << 52) - 1)
}

/// Bucket width = minimum edge weight / (1 + 2^-8): strictly narrower than any edge, with a margin
/// far above the f64 key rounding (see [`GridDijkstra::run_buckets`]).
const WIDTH_SHRINK: f64 = 1.0 + 1.0 / 256.0;

/// The first passable cell with a cost below 1 or non-finite (slow path of the validation).
fn first_invalid_cost(passable: &[bool], cost: &[f32]) -> DijkstraError {
    let index = passable.iter().zip(cost).position(|(&open, &c)| open && !(c >= 1.0 && c.is_finite())).unwrap_or(0);
    DijkstraError::InvalidCost { index, cost: cost.get(index).copied().unwrap_or(f32::NAN) }
}

/// Bit pattern of 1.0f32. Valid costs (finite, >= 1) are exactly the bit patterns in
/// `[ONE_BITS, +inf bits)` as u32 (NaN and negative values fall outside), and on them the bit
/// order is the value order.
const ONE_BITS: u32 = 0x3F80_0000;

/// Reductions over the passable cells' costs.
#[derive(Debug, Clone, Copy)]
struct CostSummary {
    max_bits: u32,
    any_invalid: bool,
    open_cells: usize,
}

/// Fold one row into `summary` and write its padded cells (`[distance, cost / 2]`, distance +inf,
/// or -inf when blocked), branch-free on bit patterns (vectorises; float compares and selects on
/// loaded flags would not). A separate function so that its slices cannot alias.
#[inline(never)]
fn load_row(passable: &[bool], cost: &[f32], out: &mut [[f32; 2]], summary: &mut CostSummary) {
    const VALID_SPAN: u32 = 0x7F80_0000 - ONE_BITS;
    let (mut max_bits, mut invalid, mut open) = (summary.max_bits, 0u32, 0u32);
    for ((&p, &c), o) in passable.iter().zip(cost).zip(out) {
        let bits = c.to_bits();
        let open_mask = u32::from(p).wrapping_neg();
        invalid |= u32::from(bits.wrapping_sub(ONE_BITS) >= VALID_SPAN) & open_mask;
        max_bits = max_bits.max(bits & open_mask);
        open = open.wrapping_add(u32::from(p));
        // The sign bit of -inf cleared when passable.
        *o = [f32::from_bits(f32::NEG_INFINITY.to_bits() & !(u32::from(p) << 31)), c * 0.5];
    }
    summary.max_bits = max_bits;
    summary.any_invalid |= invalid != 0;
    summary.open_cells += open as usize;
}

/// Predecessor code stored in the neighbour reached by move `k`: the opposite move.
const BACK: [u8; 8] = [4, 5, 6, 7, 0, 1, 2, 3];

/// Padded index offset of move `k` of [`STEPS`] for `padded_cols` columns, as a wrapping `usize`
/// (a constant `k` folds into one address computation).
#[inline(always)]
fn move_offset(k: usize, padded_cols: usize) -> usize {
    let (dr, dc) = STEPS[k];
    let row = match dr {
        1 => padded_cols,
        -1 => padded_cols.wrapping_neg(),
        _ => 0,
    };
    row.wrapping_add(dc as isize as usize)
}

/// A grid prepared for runs from several goals: the grid plus a one-cell blocked border, so that
/// the 8 neighbours of every interior cell are at fixed index offsets (no row/column tests).
#[derive(Debug, Default, Clone)]
struct Prepared {
    rows: usize,
    cols: usize,
    padded_cols: usize,
    /// Per padded cell `[distance, cost / 2]`: one array, so a relaxation reads both from one
    /// cache line, in a power-of-two sized buffer (indices are masked with `len - 1`, a no-op on
    /// valid indices that lets the optimiser drop the bounds checks).
    ///
    /// Between runs the distance is +inf on passable cells and -inf on blocked and border cells
    /// (and on the unused tail), which makes the relaxation test `nd < dist[v]` fail for them
    /// without a passability test. During a run, settled cells hold their negated distance
    /// (<= 0): the test fails for them too, and a popped entry of a settled cell is recognised by
    /// the sign. The half cost folds the `* 0.5` of [`edge_weight`] into the table:
    /// `step * (cost_u / 2 + cost_v / 2)` equals `step * ((cost_u + cost_v) * 0.5)` bit for bit
    /// while `cost_u + cost_v` does not overflow (halving is exact for normal numbers, as costs
    /// are at least 1, and rounding commutes with scaling by a power of two), which the bucket
    /// path's cost ratio bound guarantees (see `bucket_plan`); the heap path doubles them back.
    cells: Vec<[f32; 2]>,
    /// Padded index -> grid index (`u32::MAX` on the border); same length as `cells`.
    cell_of_padded: Vec<u32>,
    /// Padded index -> position in the output set of [`GridDijkstra::prepare_onto`]
    /// (`u32::MAX` off it, and on the border); same length as `cells` when `set_len` is some.
    set_of_padded: Vec<u32>,
    /// Size of the output set, if one is prepared.
    set_len: Option<usize>,
    /// Step length of each move for `res_m`.
    step_m: [f32; 8],
    res_m: f32,
    max_cost: f32,
    open_cells: usize,
    /// `prepare` succeeded (and no later call failed half-way).
    valid: bool,
}

impl Prepared {
    fn padded_index(&self, cell: usize) -> usize {
        (cell / self.cols + 1) * self.padded_cols + cell % self.cols + 1
    }

    /// Rebuild the layout (border included) only when the shape changes.
    fn ensure_layout(&mut self, rows: usize, cols: usize) {
        if self.rows == rows && self.cols == cols && !self.cells.is_empty() {
            return;
        }
        self.rows = rows;
        self.cols = cols;
        self.padded_cols = cols + 2;
        // `prepare_onto` refills it for the new border (a shape of the same padded size would
        // otherwise keep old positions there).
        self.set_of_padded.clear();
        let padded = ((rows + 2) * self.padded_cols).next_power_of_two();
        self.cells.clear();
        self.cells.resize(padded, [f32::NEG_INFINITY, 0.5]);
        self.cell_of_padded.clear();
        self.cell_of_padded.resize(padded, u32::MAX);
        for r in 0..rows {
            let base = (r + 1) * self.padded_cols + 1;
            for c in 0..cols {
                self.cell_of_padded[base + c] = (r * cols + c) as u32;
            }
        }
    }

    /// Validate and load the grid (the border and the unused tail stay blocked).
    fn load(&mut self, passable: &[bool], cost: &[f32], res_m: f32) -> Result<(), DijkstraError> {
        let (rows, cols, pc) = (self.rows, self.cols, self.padded_cols);
        let mut summary = CostSummary { max_bits: ONE_BITS, any_invalid: false, open_cells: 0 };
        for r in 0..rows {
            let dst = (r + 1) * pc + 1..(r + 1) * pc + 1 + cols;
            let src = r * cols..(r + 1) * cols;
            load_row(&passable[src.clone()], &cost[src], &mut self.cells[dst], &mut summary);
        }
        if summary.any_invalid {
            self.valid = false;
            return Err(first_invalid_cost(passable, cost));
        }
        for k in 0..8 {
            self.step_m[k] = step_length_m(res_m, step_is_diagonal(k));
        }
        self.res_m = res_m;
        self.max_cost = f32::from_bits(summary.max_bits);
        self.open_cells = summary.open_cells;
        self.valid = true;
        Ok(())
    }

    /// Back to the between-runs state after an aborted run: every finite distance (settled,
    /// negated, or still queued) becomes +inf again.
    fn reset_all(&mut self) {
        for cell in self.cells.iter_mut() {
            if cell[0].is_finite() {
                cell[0] = f32::INFINITY;
            }
        }
    }
}

/// The state of one bucket-path run: the padded cells, the geometry, and the settled cells (the
/// outputs are written from them after the run, which keeps the hot loop's registers for the
/// search).
struct Run<'a> {
    cells: &'a mut [[f32; 2]],
    padded_cols: usize,
    straight_m: f32,
    diagonal_m: f32,
    visited: &'a mut [Packed],
    visited_len: usize,
}

impl<'a> Run<'a> {
    fn new(g: &'a mut Prepared, visited: &'a mut [Packed]) -> Self {
        Run { cells: &mut g.cells, padded_cols: g.padded_cols, straight_m: g.step_m[0], diagonal_m: g.step_m[1], visited, visited_len: 0 }
    }

    /// Settle the entries of `bucket` from its top until none is left or `pending` has fewer than
    /// 8 free slots; returns the number of entries left and of improvements written to
    /// `pending`. Not inlined, and working on locals: its loop gets the registers to itself.
    #[inline(never)]
    fn settle_bucket(&mut self, bucket: &[Packed], pending: &mut [Pending; PENDING_CAP]) -> (usize, usize) {
        let cells = &mut *self.cells;
        let visited = &mut *self.visited;
        let (pc, straight_m, diagonal_m) = (self.padded_cols, self.straight_m, self.diagonal_m);
        let Some(mask) = cells.len().checked_sub(1) else { return (0, 0) };
        let mut visited_len = self.visited_len;
        let mut offered = 0usize;
        let mut remaining = bucket.len();
        while remaining > 0 && offered <= PENDING_CAP - 8 {
            remaining -= 1;
            let entry = bucket[remaining];
            let u = (entry & CELL_MASK) as usize;
            let [du, hu] = cells[u & mask];
            if du.is_sign_negative() {
                // Already settled: a stale entry.
                continue;
            }
            cells[u & mask][0] = -du;
            // Every passable cell settles at most once: `visited` has room for all of them.
            if let Some(slot) = visited.get_mut(visited_len) {
                *slot = entry;
            }
            visited_len += 1;
            // Branch-free relaxations (the improvement tests are close calls between nearly
            // equal paths, which a predictor cannot learn): every neighbour's distance is
            // rewritten (unchanged unless improved) and its offer written to `pending`, counted
            // only when it improved. Settled neighbours (<= 0), blocked and border cells (-inf)
            // never improve. (The index mask changes nothing: at least 8 slots are free.)
            macro_rules! relax {
                ($k:expr) => {
                    let v = u.wrapping_add(move_offset($k, pc));
                    let [dv, hv] = cells[v & mask];
                    let step_m = if step_is_diagonal($k) { diagonal_m } else { straight_m };
                    let nd = du + step_m * (hu + hv);
                    let better = nd < dv;
                    cells[v & mask][0] = if better { nd } else { dv };
                    pending[offered & (PENDING_CAP - 1)] = Pending { entry: pack(v, u32::from(BACK[$k])), dist: nd };
                    offered += usize::from(better);
                };
            }
            relax!(0);
            relax!(1);
            relax!(2);
            relax!(3);
            relax!(4);
            relax!(5);
            relax!(6);
            relax!(7);
        }
        self.visited_len = visited_len;
        (remaining, offered)
    }
}

/// Bucket width and count of a run (see [`GridDijkstra::run_buckets`]).
struct BucketPlan {
    inv_width: f64,
    bucket_count: usize,
}

/// A queue entry: a padded cell in the low [`CELL_BITS`] bits and, above them, the predecessor
/// code the cell gets if this entry settles it (the entry carrying its final distance: pushes
/// only improve, so it is the last one pushed, and the first one popped); `PACKED_NONE` for the
/// goal. One word per entry: one store per push.
type Packed = u32;

/// Padded cells of the bucket path fit this many bits (larger grids take the heap path).
const CELL_BITS: u32 = 28;
const CELL_MASK: u32 = (1 << CELL_BITS) - 1;
/// Predecessor field of the goal's entry.
const PACKED_NONE: u32 = 0xF;

/// Entry of `cell` reached through move code `pred` (0..8, or `PACKED_NONE`).
#[inline(always)]
fn pack(cell: usize, pred: u32) -> Packed {
    cell as u32 | (pred << CELL_BITS)
}

/// The bucket ring: `count` stacks of equal capacity `1 << cap_shift` in one array (a push is a
/// store and a length update), grown before a flush could overflow one, up to `limit` entries in
/// all: a run that needs more (many buckets, each sized for the whole queue, which the cost
/// ratios near [`MAX_BUCKETS`] can ask for) goes to the heap instead of allocating gigabytes.
/// Grown, never shrunk below the limit (while the bucket count stays).
#[derive(Debug, Default, Clone)]
struct Ring {
    data: Vec<Packed>,
    lens: Vec<usize>,
    cap_shift: u32,
}

/// Smallest bucket capacity (as a shift).
const MIN_CAP_SHIFT: u32 = 4;

impl Ring {
    /// Empty ring of `count` (a power of two) buckets, within `limit` entries if the smallest
    /// capacity allows.
    fn reset(&mut self, count: usize, limit: usize) {
        self.cap_shift = self.cap_shift.max(MIN_CAP_SHIFT);
        while self.cap_shift > MIN_CAP_SHIFT && count << self.cap_shift > limit {
            self.cap_shift -= 1;
        }
        self.lens.clear();
        self.lens.resize(count, 0);
        let len = count << self.cap_shift;
        if self.data.len() != len {
            self.data.clear();
            self.data.resize(len, 0);
        }
    }

    /// Make every bucket hold at least `entries` entries (doubling the capacity as needed); false
    /// if that would take more than `limit` entries in all (the ring is then unchanged).
    #[inline(always)]
    fn fit(&mut self, entries: usize, limit: usize) -> bool {
        entries >> self.cap_shift == 0 || self.grow(entries, limit)
    }

    #[cold]
    fn grow(&mut self, entries: usize, limit: usize) -> bool {
        let old = self.cap_shift;
        let shift = (entries + 1).next_power_of_two().trailing_zeros();
        if self.lens.len() << shift > limit {
            return false;
        }
        let mut data = vec![0; self.lens.len() << shift];
        for (slot, &len) in self.lens.iter().enumerate() {
            data[slot << shift..(slot << shift) + len].copy_from_slice(&self.data[slot << old..(slot << old) + len]);
        }
        self.data = data;
        self.cap_shift = shift;
        true
    }
}

/// Capacity of the buffer of improvements (a power of two; it is flushed into the buckets when
/// fewer than 8 slots are left). Small in tests, so that they exercise the early flushes.
#[cfg(not(test))]
const PENDING_CAP: usize = 1024;
#[cfg(test)]
const PENDING_CAP: usize = 32;

/// An improvement found while settling a bucket: its entry and distance.
#[derive(Debug, Default, Clone, Copy)]
struct Pending {
    entry: Packed,
    dist: f32,
}

/// Reusable buffers of the grid Dijkstra (no allocation once warmed up for a size).
///
/// Use [`GridDijkstra::prepare`] once per grid and [`GridDijkstra::run_from`] per goal (the
/// validation and the padded copy of the grid are then paid once), or [`GridDijkstra::run`] for
/// both at once.
///
/// Measured speed: release profile on the 2-core Xeon VM shared with other jobs (its speed drifts
/// by 10 % over minutes, so compare figures from one session); `examples/kernel_bench.rs`
/// (minimum over rounds that each cycle through 8 sector maps of the product's shape, ~25 %
/// passable, the geodesic stage's cost map, 4 random goals each) and callgrind instructions.
/// Per settled cell, per-run setup included, `prepare` once per 4 goals with `run_from` (the
/// product's pattern when measured) / [`GridDijkstra::run`] every time:
/// - 51x101 (~1210 settled cells per run): 17.9 / 19.3 ns, 267 / 298 instructions (the previous
///   kernel, same session: 33.9 ns, 276 instructions);
/// - 101x201 (~4670 settled cells): 18.2 / 19.9 ns, 264 / 295 instructions (before: 34.4 ns,
///   269 instructions).
///
/// The product's call since then, `prepare_onto` once per frame (the agent's component) and
/// `run_onto` per goal in it, with the path lengths and fresh compact outputs (`kernel_bench`'s
/// `dijkstra_frame`): 17.3 ns at 51x101 (~1210 settled cells), 17.8 ns at 101x201 (~4120), where
/// `run_from_into` with its dense outputs took 18.7 and 20.6 ns in the same session.
///
/// The instruction count barely moved: the gain is mispredictions (callgrind's branch simulation:
/// ~2700 per run at 51x101 before, ~770 now, mostly stale entries and bucket ends). The 16 ns
/// target is not reached: the 8 relaxations cost ~155 instructions per settled cell, and its
/// pop, output, and the queueing of ~1.3 improvements ~100 more.
#[derive(Debug, Clone)]
pub struct GridDijkstra {
    grid: Prepared,
    /// Circular array of buckets, each a LIFO stack of entries; lazy deletion: stale entries are
    /// skipped when popped.
    ring: Ring,
    /// Improvements found while settling the current bucket (see `run_buckets`).
    pending: Box<[Pending; PENDING_CAP]>,
    heap: BinaryHeap<Reverse<(u32, u32, u8)>>,
    /// Settled cells of a heap-path run: (padded cell, predecessor field), in settle order.
    heap_order: Vec<(u32, u8)>,
    /// Settled cells of the current run (as their settling entries).
    visited: Vec<Packed>,
    /// Tree path lengths in cells of the current run, by padded index (read only at settled
    /// predecessors, which are written first).
    tree_cells: Vec<f32>,
    #[cfg(test)]
    force_heap: bool,
    #[cfg(test)]
    key_limit_override: Option<u64>,
    /// Runs that used the heap path.
    #[cfg(test)]
    heap_runs: usize,
    /// Flushes of `pending` before the bucket being settled was done.
    #[cfg(test)]
    early_flushes: usize,
}

impl Default for GridDijkstra {
    fn default() -> Self {
        Self {
            grid: Prepared::default(),
            ring: Ring::default(),
            pending: Box::new([Pending::default(); PENDING_CAP]),
            heap: BinaryHeap::new(),
            heap_order: Vec::new(),
            visited: Vec::new(),
            tree_cells: Vec::new(),
            #[cfg(test)]
            force_heap: false,
            #[cfg(test)]
            key_limit_override: None,
            #[cfg(test)]
            heap_runs: 0,
            #[cfg(test)]
            early_flushes: 0,
        }
    }
}

impl GridDijkstra {
    pub fn new() -> Self {
        Self::default()
    }

    /// Single-source shortest paths from `goal` (see the module doc for the contract): the same
    /// as [`GridDijkstra::prepare`] followed by [`GridDijkstra::run_from`].
    ///
    /// `passable`, `cost`, `dist` and `pred` have `rows * cols` cells; `settled` is cleared and
    /// refilled. Errors (outputs untouched): wrong lengths, goal out of range or impassable,
    /// `res_m` not positive and finite, a passable cost below 1 or non-finite.
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        passable: &[bool],
        cost: &[f32],
        rows: usize,
        cols: usize,
        res_m: f32,
        goal: usize,
        dist: &mut [f32],
        pred: &mut [u8],
        settled: &mut Vec<u32>,
    ) -> Result<(), DijkstraError> {
        // The checks of `run_from` first, so that errors keep their precedence.
        let cells = rows.checked_mul(cols).filter(|&n| n <= u32::MAX as usize).ok_or(DijkstraError::GridTooLarge { rows, cols })?;
        if [passable.len(), cost.len(), dist.len(), pred.len()].iter().any(|&len| len != cells) {
            return Err(DijkstraError::LengthMismatch { cells });
        }
        if goal >= cells {
            return Err(DijkstraError::GoalOutOfRange { goal, cells });
        }
        if !passable[goal] {
            return Err(DijkstraError::GoalImpassable { goal });
        }
        self.prepare(passable, cost, rows, cols, res_m)?;
        self.run_from(goal, dist, pred, settled)
    }

    /// Validate and load a grid for [`GridDijkstra::run_from`] (see the module doc for the
    /// contract). Errors: wrong lengths, `res_m` not positive and finite, a passable cost below 1
    /// or non-finite; after an error, `run_from` refuses to run until a `prepare` succeeds.
    pub fn prepare(&mut self, passable: &[bool], cost: &[f32], rows: usize, cols: usize, res_m: f32) -> Result<(), DijkstraError> {
        self.grid.valid = false;
        let cells = rows.checked_mul(cols).filter(|&n| n <= u32::MAX as usize).ok_or(DijkstraError::GridTooLarge { rows, cols })?;
        if passable.len() != cells || cost.len() != cells {
            return Err(DijkstraError::LengthMismatch { cells });
        }
        if !(res_m > 0.0 && res_m.is_finite()) {
            return Err(DijkstraError::InvalidResolution { res_m });
        }
        self.grid.set_len = None;
        self.grid.ensure_layout(rows, cols);
        self.grid.load(passable, cost, res_m)
    }

    /// [`GridDijkstra::prepare`] plus the output set of [`GridDijkstra::run_onto`]: the cells
    /// where `in_set` is true, whose outputs are stored in row-major order (the k-th such cell's
    /// at index k). Errors: those of `prepare`, an `in_set` of the wrong length.
    pub fn prepare_onto(
        &mut self,
        passable: &[bool],
        cost: &[f32],
        rows: usize,
        cols: usize,
        res_m: f32,
        in_set: &[bool],
    ) -> Result<(), DijkstraError> {
        self.prepare(passable, cost, rows, cols, res_m)?;
        let g = &mut self.grid;
        if in_set.len() != rows * cols {
            g.valid = false;
            return Err(DijkstraError::LengthMismatch { cells: rows * cols });
        }
        if g.set_of_padded.len() != g.cells.len() {
            g.set_of_padded.clear();
            g.set_of_padded.resize(g.cells.len(), u32::MAX);
        }
        let mut next = 0u32;
        for r in 0..rows {
            let start = (r + 1) * g.padded_cols + 1;
            for (p, &inside) in g.set_of_padded[start..start + cols].iter_mut().zip(&in_set[r * cols..(r + 1) * cols]) {
                *p = if inside { next } else { u32::MAX };
                next += u32::from(inside);
            }
        }
        g.set_len = Some(next as usize);
        Ok(())
    }

    /// Shortest paths from `goal` over the grid of the last successful
    /// [`GridDijkstra::prepare`]. `dist` and `pred` have `rows * cols` cells; `settled` is
    /// cleared and refilled. Errors (outputs untouched): no prepared grid, wrong lengths, goal
    /// out of range or impassable.
    pub fn run_from(&mut self, goal: usize, dist: &mut [f32], pred: &mut [u8], settled: &mut Vec<u32>) -> Result<(), DijkstraError> {
        let cells = self.grid.rows * self.grid.cols;
        if self.grid.valid && (dist.len() != cells || pred.len() != cells) {
            return Err(DijkstraError::LengthMismatch { cells });
        }
        let goal_p = self.check_goal(goal)?;
        dist.fill(f32::INFINITY);
        pred.fill(PRED_NONE);
        self.solve(goal_p, None, OutputIndex::Grid, dist, pred, None, Some(settled));
        Ok(())
    }

    /// [`GridDijkstra::run_from`] into vectors it clears and sizes itself (for fresh outputs,
    /// which are then written in one pass instead of two), plus `path_m`: the length in metres of
    /// each settled cell's predecessor chain, `res_m * D_pix` with `D_pix` exactly as
    /// [`tree_path_lengths`] accumulates it, `f32::INFINITY` elsewhere; computed while the
    /// outputs are written. Errors (outputs untouched): no prepared grid, goal out of range or
    /// impassable.
    pub fn run_from_into(
        &mut self,
        goal: usize,
        dist: &mut Vec<f32>,
        pred: &mut Vec<u8>,
        path_m: &mut Vec<f32>,
        settled: &mut Vec<u32>,
    ) -> Result<(), DijkstraError> {
        let goal_p = self.check_goal(goal)?;
        let cells = self.grid.rows * self.grid.cols;
        fresh_outputs(cells, dist, pred, path_m);
        self.solve(goal_p, None, OutputIndex::Grid, dist, pred, Some(path_m), Some(settled));
        Ok(())
    }

    /// [`GridDijkstra::run_from_into`] onto the output set of the last successful
    /// [`GridDijkstra::prepare_onto`]: the vectors are cleared and sized to the set, and hold the
    /// outputs of each set cell at its position (+inf and [`PRED_NONE`] for set cells the goal
    /// does not reach); there is no settle order. Errors: those of `run_from_into`, no prepared
    /// set (`NotPrepared`; outputs untouched), and [`DijkstraError::OffTheSet`] when the goal
    /// reaches cells off the set (the outputs then hold the set's cells).
    pub fn run_onto(&mut self, goal: usize, dist: &mut Vec<f32>, pred: &mut Vec<u8>, path_m: &mut Vec<f32>) -> Result<(), DijkstraError> {
        self.onto(goal, None, dist, pred, path_m)
    }

    /// [`GridDijkstra::run_onto`] that ends once the cell `stop` is settled: the outputs hold the
    /// cells settled by then (`stop` and its predecessor chain among them), +inf and
    /// [`PRED_NONE`] elsewhere. A `stop` the goal does not reach (or off the grid) runs to the
    /// end. The grid is left as after a whole run.
    ///
    /// The run is a whole run's up to there, so its values are a whole run's, with one
    /// exception: a whole run that leaves the bucket queue after `stop` settles (a bucket ring
    /// beyond its memory bound at large cost ratios, or distances beyond the exact key range)
    /// starts again on the binary heap, which gives the same distances but may break ties
    /// differently (other predecessors, hence other path lengths).
    pub fn run_onto_until(
        &mut self,
        goal: usize,
        stop: usize,
        dist: &mut Vec<f32>,
        pred: &mut Vec<u8>,
        path_m: &mut Vec<f32>,
    ) -> Result<(), DijkstraError> {
        let stop_p = (stop < self.grid.rows * self.grid.cols).then(|| self.grid.padded_index(stop));
        self.onto(goal, stop_p, dist, pred, path_m)
    }

    fn onto(
        &mut self,
        goal: usize,
        stop_p: Option<usize>,
        dist: &mut Vec<f32>,
        pred: &mut Vec<u8>,
        path_m: &mut Vec<f32>,
    ) -> Result<(), DijkstraError> {
        let goal_p = self.check_goal(goal)?;
        let set_len = self.grid.set_len.ok_or(DijkstraError::NotPrepared)?;
        fresh_outputs(set_len, dist, pred, path_m);
        let (written, settled) = self.solve(goal_p, stop_p, OutputIndex::Set, dist, pred, Some(path_m), None);
        match settled - written {
            0 => Ok(()),
            off => Err(DijkstraError::OffTheSet { cells: off }),
        }
    }

    /// The padded index of a valid goal of the prepared grid.
    fn check_goal(&self, goal: usize) -> Result<usize, DijkstraError> {
        if !self.grid.valid {
            return Err(DijkstraError::NotPrepared);
        }
        let cells = self.grid.rows * self.grid.cols;
        if goal >= cells {
            return Err(DijkstraError::GoalOutOfRange { goal, cells });
        }
        let goal_p = self.grid.padded_index(goal);
        if self.grid.cells[goal_p][0] != f32::INFINITY {
            return Err(DijkstraError::GoalImpassable { goal });
        }
        Ok(goal_p)
    }

    /// The run from a checked goal into outputs that hold +inf and [`PRED_NONE`] (and +inf in
    /// `path_m`, when given), indexed by `index`, with the settled grid cells into `settled` when
    /// given, ending early once the padded cell `stop_p` is settled; returns the numbers of
    /// settled cells written (those with an index in range) and of settled cells.
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &mut self,
        goal_p: usize,
        stop_p: Option<usize>,
        index: OutputIndex,
        dist: &mut [f32],
        pred: &mut [u8],
        path_m: Option<&mut [f32]>,
        settled: Option<&mut Vec<u32>>,
    ) -> (usize, usize) {
        if self.visited.len() < self.grid.open_cells {
            self.visited.resize(self.grid.open_cells, 0);
        }
        let visited = match self.bucket_plan() {
            Some(plan) => self.run_buckets(goal_p, stop_p, &plan),
            None => None,
        };
        let mut out = Outputs { index, dist, pred, path_m, settled };
        let unpack = |visit: Packed| ((visit & CELL_MASK) as usize, (visit >> CELL_BITS) as usize & 15);
        match visited {
            Some(visited) => {
                write_outputs(&mut self.grid, &mut self.tree_cells, self.visited[..visited].iter().map(|&v| unpack(v)), &mut out)
            }
            None => {
                // Cost ratio too large for the bucket array, or keys out of the proven-exact
                // range: start again on the binary heap, which gives the same distances.
                self.grid.reset_all();
                self.run_heap(goal_p, stop_p);
                // The cells the heap queued were settled, or (a run with a stop) put back to
                // +inf by its drain, so writing the settled cells out leaves the grid as
                // `reset_all` would.
                let order = self.heap_order.iter().map(|&(u, field)| (u as usize, usize::from(field)));
                write_outputs(&mut self.grid, &mut self.tree_cells, order, &mut out)
            }
        }
    }

    fn key_limit(&self) -> u64 {
        #[cfg(test)]
        if let Some(limit) = self.key_limit_override {
            return limit;
        }
        KEY_LIMIT
    }

    /// Bucket width and count for the bucket queue, or None to use the heap.
    fn bucket_plan(&self) -> Option<BucketPlan> {
        #[cfg(test)]
        if self.force_heap {
            return None;
        }
        let res_m = self.grid.res_m;
        // Every edge weight is >= min_weight and <= max_weight: edge_weight is monotone in the
        // costs and the diagonal step is never shorter than the straight one, even rounded; 1
        // bounds every valid cost from below (a tighter minimum would only widen the buckets).
        let min_weight = f64::from(edge_weight(res_m, false, 1.0, 1.0));
        let max_weight = f64::from(edge_weight(res_m, true, self.grid.max_cost, self.grid.max_cost));
        let inv_width = WIDTH_SHRINK / min_weight;
        // The span bound also keeps costs far below f32::MAX / 2, where the half costs of the
        // hot loop are exact (a larger cost makes max_weight huge or infinite).
        let span = (max_weight * inv_width).ceil();
        if !(span.is_finite() && span + 2.0 <= MAX_BUCKETS as f64) {
            return None;
        }
        Some(BucketPlan { inv_width, bucket_count: (span as usize + 2).next_power_of_two() })
    }

    /// Dial's algorithm on a circular array of `bucket_count` (a power of two) buckets, bucket key
    /// [`bucket_key`] = `d * inv_width` rounded to nearest. Returns the number of settled cells,
    /// or None (state to be discarded) if a key leaves the range in which the exactness argument
    /// below holds.
    ///
    /// Why it is exact. Let W = 1 / inv_width = min_weight / (1 + 2^-8). The key is monotone in d,
    /// and with keys below 2^40 the f64 roundings shift `d * inv_width` by at most 2^-11 buckets,
    /// so if key(d_v) >= key(d_u) then d_u / W - 1/2 - 2^-11 <= key(d_u) <= key(d_v) <=
    /// d_v / W + 1/2 + 2^-11, i.e. d_u - d_v <= W (1 + 2^-10) < min_weight <= w for every edge
    /// weight w. Hence when a
    /// node u is popped from the lowest non-empty bucket, every node v popped later (same bucket or
    /// later) offers u a real candidate d_v + w > d_u, whose f32 rounding is >= d_u because d_u is
    /// itself an f32 (rounding is monotone); so `nd < dist[u]` can never fire again: a node in
    /// bucket k is never improved by another node of bucket k, and u's label is final, exactly as
    /// in a binary-heap Dijkstra. Labels pushed from bucket k have keys > k while the f32 sum
    /// d_u + w keeps more than 2^-8 W of w (d / W below ~2^14; a key equal to k aborts to the
    /// heap, see the flush), and while
    /// d / W < 2^20 they are below k + ceil(max_weight / W) + 2 <= k + bucket_count, so the circular
    /// array never aliases two live keys; larger keys are checked and trigger the heap restart.
    ///
    /// Settle order: buckets by key, LIFO within a bucket. With `stop_p`, the run ends after the
    /// bucket that settles that cell, and the cells still queued go back to +inf.
    fn run_buckets(&mut self, goal_p: usize, stop_p: Option<usize>, plan: &BucketPlan) -> Option<usize> {
        let bucket_count = plan.bucket_count;
        let key_limit = self.key_limit();
        if self.grid.cells.len() > CELL_MASK as usize {
            return None;
        }
        // The ring may hold a few times the grid (a megabyte-scale bound for the product's grids).
        let ring_limit = (8 * self.grid.cells.len()).max(1 << 16);
        let ring = &mut self.ring;
        ring.reset(bucket_count, ring_limit);
        let pending = &mut *self.pending;
        let inv_width = plan.inv_width;
        let g = &mut self.grid;
        g.cells[goal_p][0] = 0.0;
        let mut run = Run::new(g, &mut self.visited);
        ring.data[0] = pack(goal_p, PACKED_NONE);
        ring.lens[0] = 1;
        // Entries in the ring (the current bucket included).
        let mut queued = 1usize;
        let mut current_key = 0u64;
        loop {
            // Keys this far above the current one (or more) leave the ring or the exact range.
            let key_span = (bucket_count as u64).min(key_limit.saturating_sub(current_key));
            let slot = current_key as usize & (bucket_count - 1);
            // Settle the current bucket, popping from its top (LIFO); improvements go to
            // `pending` first and into their buckets when it is done or `pending` nearly full:
            // they belong to later buckets (see above), and queueing them in the order found
            // gives every bucket the same contents and order as pushing them at once.
            let mut remaining = ring.lens[slot];
            loop {
                let base = slot << ring.cap_shift;
                let (rest, offered) = run.settle_bucket(&ring.data[base..base + remaining], pending);
                remaining = rest;
                // No bucket can overflow: it holds at most the queued entries plus these.
                if !ring.fit(queued + offered, ring_limit) {
                    return None;
                }
                let (shift, data, lens) = (ring.cap_shift, &mut ring.data[..], &mut ring.lens[..]);
                let (Some(data_mask), Some(lens_mask)) = (data.len().checked_sub(1), lens.len().checked_sub(1)) else { return None };
                for p in &pending[..offered] {
                    let key = bucket_key(p.dist, inv_width);
                    // `key >= current_key` holds (nd >= the settling distance; wrapping would make
                    // a violation huge). `key == current_key` happens only where f32 rounding of
                    // d + w loses most of w (distances above ~2^14 bucket widths): such an entry
                    // would be written past the part of the bucket being popped and lost, so the
                    // run restarts on the heap, as it does past the ring or the exact key range.
                    let ahead = key.wrapping_sub(current_key);
                    if ahead == 0 || ahead >= key_span {
                        return None;
                    }
                    let s = key as usize & lens_mask;
                    let len = lens[s];
                    data[((s << shift) | len) & data_mask] = p.entry;
                    lens[s] = len + 1;
                }
                queued += offered;
                if remaining == 0 {
                    break;
                }
                #[cfg(test)]
                {
                    self.early_flushes += 1;
                }
            }
            queued -= ring.lens[slot];
            ring.lens[slot] = 0;
            if queued == 0 {
                return Some(run.visited_len);
            }
            // Settled: negated and finite (blocked and border cells hold -inf).
            if stop_p.is_some_and(|p| run.cells.get(p).is_some_and(|c| c[0].is_sign_negative() && c[0].is_finite())) {
                unqueue(run.cells, ring);
                return Some(run.visited_len);
            }
            current_key = current_key.wrapping_add(1);
        }
    }

    /// Textbook lazy-deletion binary-heap Dijkstra over the same padded grid, ordered by
    /// (distance, padded cell, code): non-negative f32 bit patterns order like the values. Leaves
    /// the settled cells negated, as the bucket path does, and their (padded cell, predecessor
    /// field) in settle order in `heap_order`. With `stop_p`, the run ends once that cell is
    /// settled, and the cells still queued go back to +inf.
    fn run_heap(&mut self, goal_p: usize, stop_p: Option<usize>) {
        #[cfg(test)]
        {
            self.heap_runs += 1;
        }
        let heap = &mut self.heap;
        heap.clear();
        self.heap_order.clear();
        let g = &mut self.grid;
        let (cells, pc) = (&mut g.cells, g.padded_cols);
        cells[goal_p][0] = 0.0;
        heap.push(Reverse((0, goal_p as u32, PACKED_NONE as u8)));
        while let Some(Reverse((_, u, field))) = heap.pop() {
            let [du, hu] = cells[u as usize];
            if du.is_sign_negative() {
                continue;
            }
            cells[u as usize][0] = -du;
            self.heap_order.push((u, field));
            if stop_p == Some(u as usize) {
                for Reverse((_, v, _)) in heap.drain() {
                    let d = &mut cells[v as usize][0];
                    if *d > 0.0 {
                        *d = f32::INFINITY;
                    }
                }
                return;
            }
            for (k, (&step_m, &back)) in g.step_m.iter().zip(&BACK).enumerate() {
                let v = (u as usize).wrapping_add(move_offset(k, pc));
                let [dv, hv] = cells[v];
                // The exact edge_weight formula from the doubled half costs (doubling a half cost
                // gives the cost back), since huge costs may overflow the half-cost sum.
                let nd = du + weight_from_step_m(step_m, hu * 2.0, hv * 2.0);
                // Settled neighbours (<= 0), blocked and border cells (-inf) never pass.
                if nd < dv {
                    cells[v][0] = nd;
                    heap.push(Reverse((nd.to_bits(), v as u32, back)));
                }
            }
        }
    }
}

/// Puts the cells still queued in `ring` (labelled, not settled: finite and positive) back to
/// +inf and empties it, after a run that ended early; settled cells are reset with the outputs.
fn unqueue(cells: &mut [[f32; 2]], ring: &mut Ring) {
    let shift = ring.cap_shift;
    for (slot, len) in ring.lens.iter_mut().enumerate() {
        for &entry in ring.data.get(slot << shift..(slot << shift) + *len).unwrap_or(&[]) {
            if let Some(cell) = cells.get_mut((entry & CELL_MASK) as usize) {
                if cell[0] > 0.0 {
                    cell[0] = f32::INFINITY;
                }
            }
        }
        *len = 0;
    }
}

/// Which index the outputs of a run use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum OutputIndex {
    /// The grid cell.
    Grid,
    /// The position in the prepared output set.
    Set,
}

/// Outputs of a run: each settled cell's at its [`OutputIndex`] in `dist`, `pred` and `path_m`
/// (skipped when out of range), and the settled grid cells in settle order into `settled`.
struct Outputs<'a> {
    index: OutputIndex,
    dist: &'a mut [f32],
    pred: &'a mut [u8],
    path_m: Option<&'a mut [f32]>,
    settled: Option<&'a mut Vec<u32>>,
}

/// Clears and sizes fresh outputs of `len` entries: +inf, [`PRED_NONE`], +inf.
fn fresh_outputs(len: usize, dist: &mut Vec<f32>, pred: &mut Vec<u8>, path_m: &mut Vec<f32>) {
    for out in [&mut *dist, &mut *path_m] {
        out.clear();
        out.resize(len, f32::INFINITY);
    }
    pred.clear();
    pred.resize(len, PRED_NONE);
}

/// The outputs from the settled cells, given as (padded cell, predecessor field) in settle
/// order; also puts the settled cells back to +inf (no other cell was touched). With `path_m`,
/// the tree path lengths too, from those of the predecessors (settled earlier), kept unscaled in
/// padded layout in `tree`. Returns the numbers of settled cells written and of settled cells.
fn write_outputs(
    g: &mut Prepared,
    tree: &mut Vec<f32>,
    order: impl ExactSizeIterator<Item = (usize, usize)>,
    out: &mut Outputs<'_>,
) -> (usize, usize) {
    let settled_len = order.len();
    let written = match (out.path_m.take(), out.settled.take()) {
        (Some(path_m), Some(settled)) => write_outputs_with::<true, true>(g, tree, order, out, path_m, settled),
        (Some(path_m), None) => write_outputs_with::<true, false>(g, tree, order, out, path_m, &mut Vec::new()),
        // Every run without lengths (`run_from`) asks for the settle order.
        (None, settled) => write_outputs_with::<false, true>(g, tree, order, out, &mut [], settled.unwrap_or(&mut Vec::new())),
    };
    (written, settled_len)
}

fn write_outputs_with<const LENGTHS: bool, const SETTLED: bool>(
    g: &mut Prepared,
    tree: &mut Vec<f32>,
    order: impl ExactSizeIterator<Item = (usize, usize)>,
    out: &mut Outputs<'_>,
    path_m: &mut [f32],
    settled: &mut Vec<u32>,
) -> usize {
    let n = g.cells.len();
    if LENGTHS && tree.len() != n {
        tree.clear();
        tree.resize(n, 0.0);
    }
    settled.clear();
    if SETTLED {
        settled.resize(order.len(), 0);
    }
    let index_of = match out.index {
        OutputIndex::Grid => &g.cell_of_padded[..n],
        OutputIndex::Set => &g.set_of_padded[..n],
    };
    let (g_cells, cell_of, tree) = (&mut g.cells[..], &g.cell_of_padded[..n], &mut tree[..]);
    let Some(mask) = n.checked_sub(1) else { return 0 };
    // Per packed predecessor field: the output code, and (for the lengths) the padded offset
    // of the predecessor and the step length in cells (0 and 0 for the goal's field).
    let codes: [u8; 16] = std::array::from_fn(|f| if f as u32 == PACKED_NONE { PRED_NONE } else { f as u8 });
    let offsets: [usize; 16] = std::array::from_fn(|f| if f < 8 { move_offset(f, g.padded_cols) } else { 0 });
    let steps: [f32; 16] = std::array::from_fn(|f| if f < 8 { step_cells(f) } else { 0.0 });
    let res_m = g.res_m;
    let mut written = 0usize;
    for (k, (u, field)) in order.enumerate() {
        let (i, field) = (u & mask, field & 15);
        let at = index_of[i] as usize;
        if let (Some(d), Some(p)) = (out.dist.get_mut(at), out.pred.get_mut(at)) {
            *d = -g_cells[i][0];
            *p = codes[field];
            written += 1;
        }
        g_cells[i][0] = f32::INFINITY;
        if SETTLED {
            if let Some(s) = settled.get_mut(k) {
                *s = cell_of[i];
            }
        }
        if LENGTHS {
            // The goal (settled first) is the root: length 0, whatever the scratch holds.
            let before = if k == 0 { 0.0 } else { tree[i.wrapping_add(offsets[field]) & mask] };
            let length = before + steps[field];
            tree[i] = length;
            if let Some(m) = path_m.get_mut(at) {
                *m = length * res_m;
            }
        }
    }
    written
}

/// D_pix: length along the predecessor tree in cells (1 per straight step, sqrt(2) per diagonal),
/// accumulated in f32 in settle order (`out[v] = out[pred(v)] + step`); 0 at the root (the goal,
/// the settled cell without predecessor), `f32::INFINITY` at cells not in `settled`.
///
/// `pred` and `settled` must come from one [`GridDijkstra::run`] on a `rows x cols` grid; a
/// predecessor that points outside the grid yields INFINITY rather than a panic.
///
/// # Panics
/// If `pred` or `out` does not have `rows * cols` cells.
pub fn tree_path_lengths(pred: &[u8], settled: &[u32], rows: usize, cols: usize, out: &mut [f32]) {
    let cells = rows * cols;
    assert_eq!(pred.len(), cells, "pred length");
    assert_eq!(out.len(), cells, "out length");
    out.fill(f32::INFINITY);
    // Per code (the low 3 bits): index offset of the predecessor and step length.
    let offsets = STEPS.map(|(dr, dc)| isize::from(dr) * cols as isize + isize::from(dc));
    let steps: [f32; 8] = std::array::from_fn(step_cells);
    for &cell in settled {
        let i = cell as usize;
        let Some(&code) = pred.get(i) else { continue };
        let length = if code == PRED_NONE {
            0.0
        } else {
            let k = usize::from(code & 7);
            match i.checked_add_signed(offsets[k]).and_then(|p| out.get(p)) {
                Some(&before) => before + steps[k],
                None => f32::INFINITY,
            }
        };
        if let Some(o) = out.get_mut(i) {
            *o = length;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_rng::SplitMix64;
    use std::collections::BinaryHeap;

    struct Case {
        rows: usize,
        cols: usize,
        passable: Vec<bool>,
        cost: Vec<f32>,
        res_m: f32,
        goal: usize,
    }

    fn neighbours(i: usize, rows: usize, cols: usize) -> impl Iterator<Item = (usize, usize)> {
        let (r, c) = ((i / cols) as i64, (i % cols) as i64);
        STEPS.iter().enumerate().filter_map(move |(k, &(dr, dc))| {
            let (nr, nc) = (r + i64::from(dr), c + i64::from(dc));
            (nr >= 0 && nc >= 0 && nr < rows as i64 && nc < cols as i64).then(|| (k, nr as usize * cols + nc as usize))
        })
    }

    fn reference_heap(case: &Case) -> Vec<f32> {
        let n = case.rows * case.cols;
        let mut dist = vec![f32::INFINITY; n];
        let mut done = vec![false; n];
        let mut heap = BinaryHeap::new();
        dist[case.goal] = 0.0;
        heap.push(Reverse((0.0f32.to_bits(), case.goal)));
        while let Some(Reverse((_, u))) = heap.pop() {
            if done[u] {
                continue;
            }
            done[u] = true;
            for (k, v) in neighbours(u, case.rows, case.cols) {
                if !case.passable[v] {
                    continue;
                }
                let w = edge_weight(case.res_m, step_is_diagonal(k), case.cost[u], case.cost[v]);
                let nd = dist[u] + w;
                if nd < dist[v] {
                    dist[v] = nd;
                    heap.push(Reverse((nd.to_bits(), v)));
                }
            }
        }
        dist
    }

    fn reference_bellman_ford(case: &Case) -> Vec<f32> {
        let n = case.rows * case.cols;
        let mut dist = vec![f32::INFINITY; n];
        dist[case.goal] = 0.0;
        loop {
            let mut changed = false;
            for v in 0..n {
                if !case.passable[v] {
                    continue;
                }
                for (k, u) in neighbours(v, case.rows, case.cols) {
                    if !case.passable[u] || dist[u] == f32::INFINITY {
                        continue;
                    }
                    let w = edge_weight(case.res_m, step_is_diagonal(k), case.cost[u], case.cost[v]);
                    let nd = dist[u] + w;
                    if nd < dist[v] {
                        dist[v] = nd;
                        changed = true;
                    }
                }
            }
            if !changed {
                return dist;
            }
        }
    }

    struct Output {
        dist: Vec<f32>,
        pred: Vec<u8>,
        settled: Vec<u32>,
    }

    fn run_kernel(dijkstra: &mut GridDijkstra, case: &Case) -> Output {
        let n = case.rows * case.cols;
        let mut out = Output { dist: vec![-7.0; n], pred: vec![77; n], settled: vec![123] };
        let result = dijkstra.run(
            &case.passable,
            &case.cost,
            case.rows,
            case.cols,
            case.res_m,
            case.goal,
            &mut out.dist,
            &mut out.pred,
            &mut out.settled,
        );
        assert_eq!(result, Ok(()));
        out
    }

    fn predecessor(i: usize, code: u8, case: &Case) -> usize {
        let (dr, dc) = STEPS[usize::from(code)];
        let r = (i / case.cols) as i64 + i64::from(dr);
        let c = (i % case.cols) as i64 + i64::from(dc);
        assert!(r >= 0 && c >= 0 && r < case.rows as i64 && c < case.cols as i64);
        r as usize * case.cols + c as usize
    }

    /// Cells from the goal out to `v` along the predecessor chain.
    fn chain_from_goal(v: usize, out: &Output, case: &Case) -> Vec<usize> {
        let mut chain = vec![v];
        let mut cur = v;
        while cur != case.goal {
            assert!(chain.len() <= case.rows * case.cols, "pred cycle at {v}");
            let code = out.pred[cur];
            assert!(code < 8, "reachable cell {cur} without predecessor");
            let p = predecessor(cur, code, case);
            assert!(case.passable[p]);
            chain.push(p);
            cur = p;
        }
        chain.reverse();
        chain
    }

    fn check_case(dijkstra: &mut GridDijkstra, case: &Case) {
        let n = case.rows * case.cols;
        let out = run_kernel(dijkstra, case);
        let heap = reference_heap(case);
        let bellman_ford = reference_bellman_ford(case);
        for i in 0..n {
            assert_eq!(out.dist[i].to_bits(), heap[i].to_bits(), "heap mismatch at {i}");
            assert_eq!(out.dist[i].to_bits(), bellman_ford[i].to_bits(), "BF mismatch at {i}");
        }
        // Settled: reachable cells exactly, goal first, predecessors first.
        assert_eq!(out.settled.first().copied(), Some(case.goal as u32));
        let mut position = vec![usize::MAX; n];
        for (j, &cell) in out.settled.iter().enumerate() {
            assert_eq!(position[cell as usize], usize::MAX, "settled twice");
            position[cell as usize] = j;
        }
        let mut lengths = vec![0.0f32; n];
        tree_path_lengths(&out.pred, &out.settled, case.rows, case.cols, &mut lengths);
        for v in 0..n {
            let reachable = out.dist[v] != f32::INFINITY;
            assert_eq!(reachable, position[v] != usize::MAX);
            if !reachable {
                assert_eq!(out.pred[v], PRED_NONE);
                assert_eq!(lengths[v], f32::INFINITY);
                continue;
            }
            if v == case.goal {
                assert_eq!(out.pred[v], PRED_NONE);
                assert_eq!(out.dist[v], 0.0);
                assert_eq!(lengths[v], 0.0);
                continue;
            }
            let p = predecessor(v, out.pred[v], case);
            assert!(position[p] < position[v], "predecessor settled after {v}");
            let chain = chain_from_goal(v, &out, case);
            let (mut metres, mut cells) = (0.0f32, 0.0f32);
            for pair in chain.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                let diagonal = a / case.cols != b / case.cols && a % case.cols != b % case.cols;
                metres += edge_weight(case.res_m, diagonal, case.cost[a], case.cost[b]);
                cells += if diagonal { std::f32::consts::SQRT_2 } else { 1.0 };
            }
            assert_eq!(metres.to_bits(), out.dist[v].to_bits(), "chain sum at {v}");
            assert_eq!(cells.to_bits(), lengths[v].to_bits(), "tree length at {v}");
        }
        // Deterministic, also with a fresh instance and on the heap path.
        let again = run_kernel(dijkstra, case);
        assert_eq!(again.pred, out.pred);
        assert_eq!(again.settled, out.settled);
        let fresh = run_kernel(&mut GridDijkstra::new(), case);
        assert_eq!(fresh.pred, out.pred);
        let mut heap_kernel = GridDijkstra { force_heap: true, ..GridDijkstra::new() };
        let heap_out = run_kernel(&mut heap_kernel, case);
        assert!(heap_out.dist.iter().zip(&out.dist).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    fn random_case(rng: &mut SplitMix64, rows: usize, cols: usize, density: f64) -> Case {
        let n = rows * cols;
        let mut passable: Vec<bool> = (0..n).map(|_| rng.chance(density)).collect();
        let cost: Vec<f32> = (0..n).map(|_| rng.range_f64(1.0, 6.0) as f32).collect();
        let goal = rng.below(n);
        passable[goal] = true;
        let res_m = [0.05f32, 0.1, 0.25, 1.0, 0.37][rng.below(5)];
        Case { rows, cols, passable, cost, res_m, goal }
    }

    #[test]
    fn random_grids_match_heap_and_bellman_ford() {
        let mut rng = SplitMix64::new(0xD1);
        let mut dijkstra = GridDijkstra::new();
        let sizes = [(1, 1), (1, 9), (9, 1), (2, 3), (7, 7), (13, 21), (30, 17), (25, 40)];
        for &(rows, cols) in &sizes {
            for density in [0.25, 0.5, 0.7, 0.9, 1.0] {
                for _ in 0..3 {
                    check_case(&mut dijkstra, &random_case(&mut rng, rows, cols, density));
                }
            }
        }
    }

    #[test]
    fn product_sized_grid_matches_heap_and_bellman_ford() {
        let mut rng = SplitMix64::new(0xD6);
        let mut dijkstra = GridDijkstra::new();
        for density in [0.45, 0.7] {
            check_case(&mut dijkstra, &random_case(&mut rng, 101, 201, density));
        }
    }

    #[test]
    fn unit_costs_and_special_layouts() {
        let mut rng = SplitMix64::new(0xD2);
        let mut dijkstra = GridDijkstra::new();
        for &(rows, cols) in &[(1, 12), (12, 1), (10, 15), (19, 11)] {
            let n = rows * cols;
            for goal in [0, cols - 1, n - cols, n - 1, n / 2] {
                // Costs exactly 1 (many exact ties).
                let mut case = Case { rows, cols, passable: vec![true; n], cost: vec![1.0; n], res_m: 0.1, goal };
                check_case(&mut dijkstra, &case);
                // All blocked except the goal.
                case.passable = vec![false; n];
                case.passable[goal] = true;
                check_case(&mut dijkstra, &case);
                // Disconnected components: a blocked wall through the middle column and row.
                case.passable = (0..n).map(|i| i == goal || (i % cols != cols / 2 && i / cols != rows / 2)).collect();
                case.cost = (0..n).map(|_| rng.range_f64(1.0, 6.0) as f32).collect();
                check_case(&mut dijkstra, &case);
                // Integer costs (exactly representable sums, more ties).
                case.passable = (0..n).map(|i| i == goal || rng.chance(0.7)).collect();
                case.cost = (0..n).map(|_| (1 + rng.below(5)) as f32).collect();
                check_case(&mut dijkstra, &case);
            }
        }
    }

    #[test]
    fn large_cost_ratio_uses_heap_and_still_matches() {
        let mut rng = SplitMix64::new(0xD3);
        let mut dijkstra = GridDijkstra::new();
        let mut case = random_case(&mut rng, 20, 30, 0.8);
        for c in case.cost.iter_mut() {
            if rng.chance(0.1) {
                *c = 1.0e6;
            }
        }
        check_case(&mut dijkstra, &case);
        assert_eq!(dijkstra.heap_runs, 2, "both runs of check_case take the heap path");
        // Costs whose sums overflow f32 (edges of infinite weight): the heap path too.
        for c in case.cost.iter_mut().step_by(7) {
            *c = f32::MAX;
        }
        check_case(&mut dijkstra, &case);
        assert_eq!(dijkstra.heap_runs, 4);
    }

    /// Regression: at distances where `fl(d + w)` rounds back into d's bucket, an improvement
    /// used to be queued into the bucket being settled, past the entries still to pop, and lost
    /// (cells beyond came back unreachable, and a stale label survived into the next run).
    #[test]
    fn improvements_rounding_into_the_current_bucket_restart_on_the_heap() {
        let cols = 800;
        let cost: Vec<f32> = (0..cols).map(|c| if c < 740 { 46_000.0 } else { 1.0 }).collect();
        let case = Case { rows: 1, cols, passable: vec![true; cols], cost, res_m: 1.0, goal: 0 };
        let mut dijkstra = GridDijkstra::new();
        check_case(&mut dijkstra, &case);
        assert!(dijkstra.heap_runs >= 1, "the bucket run must have given up");
        // The instance is clean afterwards: a run from a far cell reaches everything.
        let from_far = Case { goal: 741, ..case };
        check_case(&mut dijkstra, &from_far);
    }

    #[test]
    fn bucket_overflow_restarts_on_the_heap() {
        let mut rng = SplitMix64::new(0xD5);
        let case = random_case(&mut rng, 15, 25, 0.9);
        let reference = run_kernel(&mut GridDijkstra::new(), &case);
        // Keys above 40 (a few cells from the goal) abort the bucket run half-way.
        let mut restarted = GridDijkstra { key_limit_override: Some(40), ..GridDijkstra::new() };
        let out = run_kernel(&mut restarted, &case);
        assert_eq!(restarted.heap_runs, 1, "the bucket run must hit the key limit");
        assert!(out.dist.iter().zip(&reference.dist).all(|(a, b)| a.to_bits() == b.to_bits()));
        assert_eq!(out.settled.first().copied(), Some(case.goal as u32));
        assert_eq!(out.settled.len(), reference.settled.len());
        // Reused after a restart, the instance is clean.
        restarted.key_limit_override = None;
        check_case(&mut restarted, &case);
        assert_eq!(restarted.heap_runs, 1, "without the override the bucket path completes");
    }

    /// Regression: with a cost ratio near the bucket limit (65536 buckets) every bucket was sized
    /// for the whole queue, about a gigabyte; the ring now stays within its bound (the run goes
    /// to the heap when it would not), with the same distances.
    #[test]
    fn many_buckets_keep_the_ring_bounded() {
        let mut rng = SplitMix64::new(0xD8);
        let mut dijkstra = GridDijkstra::new();
        for _ in 0..2 {
            let mut case = random_case(&mut rng, 101, 201, 0.9);
            case.cost.iter_mut().for_each(|c| *c = if rng.chance(0.5) { 40_000.0 } else { 1.0 });
            check_case(&mut dijkstra, &case);
            let buckets = dijkstra.ring.lens.len();
            let bound = (8 * dijkstra.grid.cells.len()).max(1 << 16).max(buckets << MIN_CAP_SHIFT);
            assert!(dijkstra.ring.lens.len() > 30_000, "the case must need many buckets");
            assert!(dijkstra.ring.data.len() <= bound, "ring of {} entries", dijkstra.ring.data.len());
        }
    }

    #[test]
    fn reuse_across_shapes() {
        let mut rng = SplitMix64::new(0xD4);
        let mut dijkstra = GridDijkstra::new();
        for &(rows, cols) in &[(20, 30), (5, 5), (20, 30), (31, 2), (1, 1)] {
            check_case(&mut dijkstra, &random_case(&mut rng, rows, cols, 0.6));
        }
    }

    #[test]
    fn errors() {
        let mut d = GridDijkstra::new();
        let passable = [true, true, false, true];
        let mut cost = [1.0, 2.0, 0.0, 3.0];
        let (mut dist, mut pred, mut settled) = ([0.0f32; 4], [0u8; 4], Vec::new());
        let mut run = |d: &mut GridDijkstra, cost: &[f32], goal: usize, res_m: f32| {
            d.run(&passable, cost, 2, 2, res_m, goal, &mut dist, &mut pred, &mut settled)
        };
        // Impassable cells may have any cost.
        assert_eq!(run(&mut d, &cost, 0, 0.1), Ok(()));
        assert_eq!(run(&mut d, &cost, 2, 0.1), Err(DijkstraError::GoalImpassable { goal: 2 }));
        assert_eq!(run(&mut d, &cost, 4, 0.1), Err(DijkstraError::GoalOutOfRange { goal: 4, cells: 4 }));
        assert!(matches!(run(&mut d, &cost, 0, 0.0), Err(DijkstraError::InvalidResolution { .. })));
        assert!(matches!(run(&mut d, &cost, 0, f32::NAN), Err(DijkstraError::InvalidResolution { .. })));
        for bad in [0.999, 0.0, -1.0, f32::NAN, f32::INFINITY] {
            cost[3] = bad;
            let err = run(&mut d, &cost, 0, 0.1);
            assert!(matches!(err, Err(DijkstraError::InvalidCost { index: 3, .. })), "{bad}");
        }
        assert_eq!(run(&mut d, &cost[..3], 0, 0.1), Err(DijkstraError::LengthMismatch { cells: 4 }));
    }

    /// `prepare` once and `run_from` per goal gives `run`'s outputs exactly, also after other
    /// grids were prepared in between.
    #[test]
    fn prepared_runs_match_run() {
        let mut rng = SplitMix64::new(0xD7);
        let mut prepared = GridDijkstra::new();
        let mut single = GridDijkstra::new();
        for &(rows, cols) in &[(30, 40), (7, 3), (30, 40), (51, 101)] {
            let case = random_case(&mut rng, rows, cols, 0.6);
            assert_eq!(prepared.prepare(&case.passable, &case.cost, rows, cols, case.res_m), Ok(()));
            let open: Vec<usize> = (0..rows * cols).filter(|&i| case.passable[i]).collect();
            for _ in 0..4 {
                let goal = open[rng.below(open.len())];
                let n = rows * cols;
                let (mut d1, mut p1, mut s1) = (vec![0.0f32; n], vec![0u8; n], vec![9]);
                let (mut d2, mut p2, mut s2) = (vec![1.0f32; n], vec![1u8; n], Vec::new());
                assert_eq!(prepared.run_from(goal, &mut d1, &mut p1, &mut s1), Ok(()));
                let r = single.run(&case.passable, &case.cost, rows, cols, case.res_m, goal, &mut d2, &mut p2, &mut s2);
                assert_eq!(r, Ok(()));
                assert!(d1.iter().zip(&d2).all(|(a, b)| a.to_bits() == b.to_bits()));
                // Into vectors of another length and content: cleared, sized and filled; the
                // path lengths are tree_path_lengths' in metres, on the bucket and heap paths.
                let mut lengths = vec![0f32; n];
                tree_path_lengths(&p2, &s2, rows, cols, &mut lengths);
                let want_m: Vec<u32> = lengths.iter().map(|l| (l * case.res_m).to_bits()).collect();
                for heap in [false, true] {
                    prepared.force_heap = heap;
                    let (mut d3, mut p3, mut m3, mut s3) = (vec![7.0f32; 5], vec![3u8; n + 9], vec![2.0f32; 1], vec![1, 2]);
                    assert_eq!(prepared.run_from_into(goal, &mut d3, &mut p3, &mut m3, &mut s3), Ok(()));
                    assert!(d3.len() == n && d3.iter().zip(&d2).all(|(a, b)| a.to_bits() == b.to_bits()));
                    assert_eq!(p3, p2);
                    // The heap settles ties in another order.
                    if heap {
                        s3.sort_unstable();
                        assert_eq!(s3, {
                            let mut s = s2.clone();
                            s.sort_unstable();
                            s
                        });
                    } else {
                        assert_eq!(s3, s2);
                    }
                    assert_eq!(m3.iter().map(|m| m.to_bits()).collect::<Vec<_>>(), want_m, "heap path {heap}");
                }
                prepared.force_heap = false;
                assert_eq!((p1, s1), (p2, s2));
            }
        }
    }

    /// A run that stops once a cell is settled gives that cell (and every cell it settled) the
    /// values of the whole run, settles a prefix of the whole run's cells, and leaves the grid
    /// clean (the next bucket-queue run equals a fresh solver's); on the bucket path, on the heap
    /// path, and on runs that leave the buckets for the heap mid-way (a low key limit: there only
    /// the distances must agree, ties may fall otherwise), with stops near, far, unreached and at
    /// the goal itself.
    #[test]
    fn runs_ending_at_a_settled_cell_agree_with_whole_runs() {
        let mut rng = SplitMix64::new(0x5709);
        let mut d = GridDijkstra::new();
        let mut early = 0;
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for trial in 0..150 {
            let (rows, cols) = [(1, 1), (7, 9), (20, 31), (51, 101)][trial % 4];
            let case = random_case(&mut rng, rows, cols, [0.4, 0.7, 1.0][trial % 3]);
            let n = rows * cols;
            assert_eq!(d.prepare(&case.passable, &case.cost, rows, cols, case.res_m), Ok(()));
            let (mut dist, mut pred, mut path, mut settled) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            assert_eq!(d.run_from_into(case.goal, &mut dist, &mut pred, &mut path, &mut settled), Ok(()));
            let in_set: Vec<bool> = dist.iter().map(|x| x.is_finite()).collect();
            let position = |cell: usize| in_set[..cell].iter().filter(|&&b| b).count();
            assert_eq!(d.prepare_onto(&case.passable, &case.cost, rows, cols, case.res_m, &in_set), Ok(()));
            let (mut whole_d, mut whole_p, mut whole_m) = (Vec::new(), Vec::new(), Vec::new());
            assert_eq!(d.run_onto(case.goal, &mut whole_d, &mut whole_p, &mut whole_m), Ok(()));
            let mut fresh = GridDijkstra::new();
            assert_eq!(fresh.prepare_onto(&case.passable, &case.cost, rows, cols, case.res_m, &in_set), Ok(()));
            let (mut fresh_d, mut fresh_p, mut fresh_m) = (Vec::new(), Vec::new(), Vec::new());
            assert_eq!(fresh.run_onto(case.goal, &mut fresh_d, &mut fresh_p, &mut fresh_m), Ok(()));
            let stop = match trial % 5 {
                0 => case.goal,
                1 => rng.below(n),
                _ => settled[rng.below(settled.len())] as usize,
            };
            for mode in 0..3 {
                d.force_heap = mode == 1;
                d.key_limit_override = (mode == 2).then(|| 1 + rng.below(40) as u64);
                let (mut ds, mut ps, mut ms) = (Vec::new(), Vec::new(), Vec::new());
                assert_eq!(d.run_onto_until(case.goal, stop, &mut ds, &mut ps, &mut ms), Ok(()));
                let got: Vec<usize> = (0..ds.len()).filter(|&i| ds[i].is_finite()).collect();
                early += usize::from(got.len() < whole_d.len());
                if !in_set[stop] {
                    assert_eq!(got.len(), whole_d.len(), "an unreached stop runs to the end");
                }
                for &i in &got {
                    assert_eq!(ds[i].to_bits(), whole_d[i].to_bits(), "trial {trial} mode {mode}");
                    if mode < 2 {
                        assert_eq!((ps[i], ms[i].to_bits()), (whole_p[i], whole_m[i].to_bits()), "trial {trial} mode {mode}");
                    }
                }
                // Every cell nearer the goal than the stop was settled before it.
                if in_set[stop] {
                    let limit = whole_d[position(stop)];
                    assert!(ds[position(stop)].is_finite(), "trial {trial}: the stop is settled");
                    assert!(whole_d.iter().zip(&ds).all(|(w, e)| *w >= limit || e.is_finite()), "trial {trial}");
                }
                // The grid is clean: the next bucket-queue run equals a fresh solver's.
                d.force_heap = false;
                d.key_limit_override = None;
                let (mut again_d, mut again_p, mut again_m) = (Vec::new(), Vec::new(), Vec::new());
                assert_eq!(d.run_onto(case.goal, &mut again_d, &mut again_p, &mut again_m), Ok(()));
                assert_eq!(
                    (bits(&again_d), &again_p, bits(&again_m)),
                    (bits(&fresh_d), &fresh_p, bits(&fresh_m)),
                    "trial {trial} mode {mode}"
                );
            }
        }
        assert!(early > 60, "runs that ended early: {early}");
    }

    /// Outputs onto a set of cells are the dense outputs at the set's cells: for the goal's
    /// component itself, for a superset (cells the goal does not reach stay +inf), and for a set
    /// missing reached cells (an error counting them, the other cells still right); bucket and
    /// heap paths. A plain `prepare` forgets the set, and a set of the wrong size is refused.
    #[test]
    fn outputs_onto_a_set_are_the_dense_outputs_there() {
        let mut rng = SplitMix64::new(0xDA);
        let mut d = GridDijkstra::new();
        for &(rows, cols, density) in &[(1, 1, 1.0), (9, 13, 0.5), (30, 40, 0.6), (51, 101, 0.3)] {
            let case = random_case(&mut rng, rows, cols, density);
            let n = rows * cols;
            assert_eq!(d.prepare(&case.passable, &case.cost, rows, cols, case.res_m), Ok(()));
            let (mut dist, mut pred, mut path, mut settled) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
            assert_eq!(d.run_from_into(case.goal, &mut dist, &mut pred, &mut path, &mut settled), Ok(()));
            assert_eq!(d.run_onto(case.goal, &mut dist, &mut pred, &mut path), Err(DijkstraError::NotPrepared));
            let reached: Vec<bool> = dist.iter().map(|x| x.is_finite()).collect();
            let dropped = reached.iter().position(|&r| r && rng.chance(0.5));
            let sets: Vec<(Vec<bool>, usize)> = vec![
                (reached.clone(), 0),
                (case.passable.iter().zip(&reached).map(|(&p, &r)| r || (p && rng.chance(0.5))).collect(), 0),
                (reached.iter().enumerate().map(|(i, &r)| r && Some(i) != dropped).collect(), usize::from(dropped.is_some())),
            ];
            for (in_set, off) in sets {
                let cells: Vec<usize> = (0..n).filter(|&i| in_set[i]).collect();
                assert_eq!(d.prepare_onto(&case.passable, &case.cost, rows, cols, case.res_m, &in_set), Ok(()));
                for heap in [false, true] {
                    d.force_heap = heap;
                    let (mut ds, mut ps, mut ms) = (vec![3.0], vec![1u8; 900], Vec::new());
                    let r = d.run_onto(case.goal, &mut ds, &mut ps, &mut ms);
                    assert_eq!(r, if off == 0 { Ok(()) } else { Err(DijkstraError::OffTheSet { cells: off }) });
                    assert_eq!((ds.len(), ps.len(), ms.len()), (cells.len(), cells.len(), cells.len()));
                    for (p, &c) in cells.iter().enumerate() {
                        assert_eq!((ds[p].to_bits(), ps[p], ms[p].to_bits()), (dist[c].to_bits(), pred[c], path[c].to_bits()), "cell {c}");
                    }
                    // The grid is clean for the next run: the dense outputs again.
                    let (mut d2, mut p2, mut m2, mut s2) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
                    assert_eq!(d.run_from_into(case.goal, &mut d2, &mut p2, &mut m2, &mut s2), Ok(()));
                    assert!(d2.iter().zip(&dist).all(|(a, b)| a.to_bits() == b.to_bits()));
                }
                d.force_heap = false;
            }
            let bad = d.prepare_onto(&case.passable, &case.cost, rows, cols, case.res_m, &[true; 3]);
            assert_eq!(bad, Err(DijkstraError::LengthMismatch { cells: n }));
            assert_eq!(d.run_onto(case.goal, &mut dist, &mut pred, &mut path), Err(DijkstraError::NotPrepared));
        }
    }

    #[test]
    fn run_from_errors() {
        let mut d = GridDijkstra::new();
        let (mut dist, mut pred, mut settled) = ([5.0f32; 4], [9u8; 4], vec![3u32]);
        assert_eq!(d.run_from(0, &mut dist, &mut pred, &mut settled), Err(DijkstraError::NotPrepared));
        let passable = [true, true, false, true];
        assert_eq!(d.prepare(&passable, &[1.0, 2.0, 0.0, 3.0], 2, 2, 0.1), Ok(()));
        assert_eq!(d.run_from(2, &mut dist, &mut pred, &mut settled), Err(DijkstraError::GoalImpassable { goal: 2 }));
        assert_eq!(d.run_from(4, &mut dist, &mut pred, &mut settled), Err(DijkstraError::GoalOutOfRange { goal: 4, cells: 4 }));
        assert_eq!(d.run_from(0, &mut dist[..3], &mut pred, &mut settled), Err(DijkstraError::LengthMismatch { cells: 4 }));
        assert_eq!((dist, pred, settled.clone()), ([5.0; 4], [9; 4], vec![3]));
        let (mut dist_v, mut pred_v, mut path_v) = (vec![5.0f32; 2], vec![9u8; 2], vec![4.0f32]);
        let r = d.run_from_into(2, &mut dist_v, &mut pred_v, &mut path_v, &mut settled);
        assert_eq!(r, Err(DijkstraError::GoalImpassable { goal: 2 }));
        let r = d.run_from_into(4, &mut dist_v, &mut pred_v, &mut path_v, &mut settled);
        assert_eq!(r, Err(DijkstraError::GoalOutOfRange { goal: 4, cells: 4 }));
        assert_eq!((dist_v, pred_v, path_v, settled.clone()), (vec![5.0; 2], vec![9; 2], vec![4.0], vec![3]));
        // A failed prepare leaves no grid behind.
        assert!(matches!(d.prepare(&passable, &[1.0, 0.5, 0.0, 3.0], 2, 2, 0.1), Err(DijkstraError::InvalidCost { index: 1, .. })));
        assert_eq!(d.run_from(0, &mut dist, &mut pred, &mut settled), Err(DijkstraError::NotPrepared));
        assert_eq!(d.prepare(&passable, &[1.0, 2.0], 2, 2, 0.1), Err(DijkstraError::LengthMismatch { cells: 4 }));
        assert_eq!(d.run_from(0, &mut dist, &mut pred, &mut settled), Err(DijkstraError::NotPrepared));
        assert_eq!(d.prepare(&passable, &[1.0; 4], 2, 2, -1.0), Err(DijkstraError::InvalidResolution { res_m: -1.0 }));
        assert_eq!((dist, pred, settled), ([5.0; 4], [9; 4], vec![3]));
    }

    /// Wide wavefronts: buckets holding more offers than the buffer of improvements (flushed
    /// before the bucket is done; the buffer is small in tests) and bucket stacks that have to
    /// grow.
    #[test]
    fn wide_open_grid_matches_heap_and_bellman_ford() {
        let (rows, cols) = (120, 150);
        let n = rows * cols;
        let mut dijkstra = GridDijkstra::new();
        for cost in [vec![1.0f32; n], (0..n).map(|i| if i % 7 == 0 { 2.0 } else { 1.0 }).collect()] {
            let case = Case { rows, cols, passable: vec![true; n], cost, res_m: 0.1, goal: n / 2 + cols / 3 };
            check_case(&mut dijkstra, &case);
        }
        assert!(dijkstra.early_flushes > 0, "the buffer of improvements never filled up");
    }

    #[test]
    fn outputs_untouched_on_error() {
        let mut d = GridDijkstra::new();
        let (mut dist, mut pred, mut settled) = ([5.0f32; 2], [9u8; 2], vec![3u32]);
        let err = d.run(&[true, true], &[1.0, 0.5], 1, 2, 1.0, 0, &mut dist, &mut pred, &mut settled);
        assert!(err.is_err());
        assert_eq!((dist, pred, settled), ([5.0; 2], [9; 2], vec![3]));
    }

    #[test]
    fn steps_and_back_codes_are_opposite() {
        for k in 0..8 {
            let (a, b) = (STEPS[k], STEPS[usize::from(BACK[k])]);
            assert_eq!((a.0 + b.0, a.1 + b.1), (0, 0));
            assert_eq!(step_is_diagonal(k), a.0 != 0 && a.1 != 0);
        }
    }

    #[test]
    fn edge_weight_values() {
        assert_eq!(edge_weight(0.1, false, 1.0, 3.0), 0.1 * 2.0);
        assert_eq!(edge_weight(0.1, true, 2.0, 2.0), (0.1f32 * std::f32::consts::SQRT_2) * 2.0);
        assert_eq!(edge_weight(0.3, true, 1.7, 4.2), edge_weight(0.3, true, 4.2, 1.7));
    }
}
