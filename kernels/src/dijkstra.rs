//! Exact 8-connected single-source shortest paths on a grid, with a bucket queue.
//!
//! Inputs: a row-major `rows x cols` mask `passable`, per-cell costs `cost` (>= 1 and finite on
//! passable cells), the cell size `res_m` in metres and a passable `goal` cell. Outputs: `dist[i]`
//! (metres, `f32::INFINITY` when unreachable or impassable), `pred[i]` (code into [`STEPS`] of the
//! next cell toward the goal, [`PRED_NONE`] at the goal and at unreachable cells) and `settled`
//! (reachable cells in settle order, goal first).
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
//! Algorithm: the grid is copied into a layout with a one-cell blocked border, so the 8
//! neighbours sit at fixed index offsets. Dial's algorithm runs on a circular array of buckets
//! whose width is strictly below the smallest edge weight (see [`GridDijkstra`]'s `run_buckets`
//! for why that is exact), with lazy deletion of stale entries; a cell's predecessor travels with
//! its queue entry and is written when the cell settles. Cost ratios that would need too many
//! buckets, or distances beyond the proven-exact key range, fall back to a binary heap over the
//! same relaxation, which yields the same distances.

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

/// Why [`GridDijkstra::run`] refused its inputs. On error the outputs are left unchanged.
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

/// Padded grid state: the grid plus a one-cell impassable border, so that the 8 neighbours of every
/// interior cell are at fixed index offsets and need no row/column bounds tests.
#[derive(Debug, Default, Clone)]
struct PaddedGrid {
    rows: usize,
    cols: usize,
    padded_cols: usize,
    /// Tentative distance; `-inf` marks impassable and border cells, which makes the relaxation
    /// test `nd < dist[v]` fail for them without a separate passability test.
    dist: Vec<f32>,
    /// Cost as given (also on impassable cells, where it is never used).
    cost: Vec<f32>,
    pred: Vec<u8>,
    done: Vec<bool>,
    /// Padded index -> grid index (`u32::MAX` on the border).
    cell_of_padded: Vec<u32>,
    /// Padded index offset of each move in [`STEPS`].
    offsets: [isize; 8],
    /// Step length of each move for the current `res_m`.
    step_m: [f32; 8],
    /// Passable cells of the current run.
    open_cells: usize,
}

/// The error of the first passable cell with a cost below 1 or non-finite (slow path).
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

/// Fold one row into `summary`, branch-free on bit patterns (vectorises; float compares and
/// selects on loaded flags would not). A separate function so that its slices cannot alias.
#[inline(never)]
fn summarize_costs(passable: &[bool], cost: &[f32], summary: &mut CostSummary) {
    const VALID_SPAN: u32 = 0x7F80_0000 - ONE_BITS;
    let (mut max_bits, mut invalid, mut open) = (summary.max_bits, 0u32, 0u32);
    for (&p, &c) in passable.iter().zip(cost) {
        let bits = c.to_bits();
        let open_mask = u32::from(p).wrapping_neg();
        invalid |= u32::from(bits.wrapping_sub(ONE_BITS) >= VALID_SPAN) & open_mask;
        max_bits = max_bits.max(bits & open_mask);
        open = open.wrapping_add(u32::from(p));
    }
    summary.max_bits = max_bits;
    summary.any_invalid |= invalid != 0;
    summary.open_cells += open as usize;
}

/// Initial distances (+inf when passable, -inf when blocked) and settled flags of one row.
#[inline(never)]
fn reset_row(passable: &[bool], dist: &mut [f32], done: &mut [bool]) {
    for ((d, f), &p) in dist.iter_mut().zip(done.iter_mut()).zip(passable) {
        *d = f32::from_bits(f32::NEG_INFINITY.to_bits() & !(u32::from(p) << 31));
        *f = !p;
    }
}

/// Predecessor code stored in the neighbour reached by move `k`: the opposite move.
const BACK: [u8; 8] = [4, 5, 6, 7, 0, 1, 2, 3];

impl PaddedGrid {
    fn padded_index(&self, cell: usize) -> usize {
        (cell / self.cols + 1) * self.padded_cols + cell % self.cols + 1
    }

    /// Rebuild the layout (border included) only when the shape changes.
    fn ensure_layout(&mut self, rows: usize, cols: usize) {
        if self.rows == rows && self.cols == cols && !self.dist.is_empty() {
            return;
        }
        self.rows = rows;
        self.cols = cols;
        self.padded_cols = cols + 2;
        let padded_cells = (rows + 2) * self.padded_cols;
        self.dist.clear();
        self.dist.resize(padded_cells, f32::NEG_INFINITY);
        self.cost.clear();
        self.cost.resize(padded_cells, 1.0);
        self.pred.clear();
        self.pred.resize(padded_cells, PRED_NONE);
        self.done.clear();
        self.done.resize(padded_cells, true);
        self.cell_of_padded.clear();
        self.cell_of_padded.resize(padded_cells, u32::MAX);
        for r in 0..rows {
            let base = (r + 1) * self.padded_cols + 1;
            for c in 0..cols {
                self.cell_of_padded[base + c] = (r * cols + c) as u32;
            }
        }
        let pc = self.padded_cols as isize;
        for (k, &(dr, dc)) in STEPS.iter().enumerate() {
            self.offsets[k] = isize::from(dr) * pc + isize::from(dc);
        }
    }

    /// Reset the interior for a run and validate costs. Returns bounds (min, max) on the passable
    /// costs. Impassable cells keep their given cost, which never matters because their internal
    /// distance `-inf` fails every relaxation test, whatever the candidate (even NaN).
    fn load(&mut self, passable: &[bool], cost: &[f32], res_m: f32) -> Result<(f32, f32), DijkstraError> {
        let (rows, cols, pc) = (self.rows, self.cols, self.padded_cols);
        let mut summary = CostSummary { max_bits: ONE_BITS, any_invalid: false, open_cells: 0 };
        for r in 0..rows {
            let src = r * cols..(r + 1) * cols;
            let dst = (r + 1) * pc + 1..(r + 1) * pc + 1 + cols;
            let row_passable = &passable[src.clone()];
            let row_cost = &cost[src];
            summarize_costs(row_passable, row_cost, &mut summary);
            reset_row(row_passable, &mut self.dist[dst.clone()], &mut self.done[dst.clone()]);
            self.cost[dst.clone()].copy_from_slice(row_cost);
            self.pred[dst].fill(PRED_NONE);
        }
        if summary.any_invalid {
            return Err(first_invalid_cost(passable, cost));
        }
        for k in 0..8 {
            self.step_m[k] = step_length_m(res_m, step_is_diagonal(k));
        }
        self.open_cells = summary.open_cells;
        // 1 bounds every valid cost from below; a tighter minimum would only widen the buckets.
        Ok((1.0, f32::from_bits(summary.max_bits)))
    }

    /// The arrays as a [`GridView`] for one run.
    fn view(&mut self) -> GridView<'_> {
        GridView {
            dist: &mut self.dist,
            cost: &self.cost,
            done: &mut self.done,
            pred: &mut self.pred,
            cell_of_padded: &self.cell_of_padded,
            offsets: self.offsets,
            step_m: self.step_m,
        }
    }

    fn store(&self, dist: &mut [f32], pred: &mut [u8]) {
        let (rows, cols, pc) = (self.rows, self.cols, self.padded_cols);
        for r in 0..rows {
            let src = (r + 1) * pc + 1..(r + 1) * pc + 1 + cols;
            let dst = r * cols..(r + 1) * cols;
            for (out, &d) in dist[dst.clone()].iter_mut().zip(&self.dist[src.clone()]) {
                // Impassable cells hold -inf internally; distances are never -0.
                *out = d.abs();
            }
            pred[dst].copy_from_slice(&self.pred[src]);
        }
    }
}

/// The padded grid's arrays of one bucket-queue run as plain slices and copied constants: the
/// optimiser keeps their pointers and lengths in registers across the stores of the relaxation
/// (through `&mut PaddedGrid` they are reloaded after every store, which might alias them).
struct GridView<'a> {
    dist: &'a mut [f32],
    cost: &'a [f32],
    done: &'a mut [bool],
    pred: &'a mut [u8],
    cell_of_padded: &'a [u32],
    offsets: [isize; 8],
    step_m: [f32; 8],
}

impl GridView<'_> {
    /// Relax the edge from `u` (distance `du`, cost `cu`) along move `k`. A branch-free variant
    /// (min, queue entry always written and counted only when improved) measured slower.
    #[inline(always)]
    fn relax(&mut self, u: usize, du: f32, cu: f32, k: usize, queue: &mut impl Frontier) {
        let v = u.wrapping_add_signed(self.offsets[k]);
        let nd = du + weight_from_step_m(self.step_m[k], cu, self.cost[v]);
        // Settled neighbours never pass: their distance is final, so nd >= dist[v]. Blocked and
        // border cells hold -inf and never pass either.
        if nd < self.dist[v] {
            self.dist[v] = nd;
            queue.push(v, nd, BACK[k]);
        }
    }

    /// Settle `u` (its predecessor code comes with the queue entry, which is the one carrying its
    /// final distance: the first of its entries to be popped) and relax its 8 neighbours, written
    /// out so that each relaxation test is its own, better predicted, branch. Stale entries (`u`
    /// already settled) do nothing.
    #[inline(always)]
    fn settle(&mut self, u: usize, pred_code: u8, settled: &mut Vec<u32>, queue: &mut impl Frontier) {
        if self.done[u] {
            return;
        }
        self.done[u] = true;
        self.pred[u] = pred_code;
        settled.push(self.cell_of_padded[u]);
        let du = self.dist[u];
        let cu = self.cost[u];
        self.relax(u, du, cu, 0, queue);
        self.relax(u, du, cu, 1, queue);
        self.relax(u, du, cu, 2, queue);
        self.relax(u, du, cu, 3, queue);
        self.relax(u, du, cu, 4, queue);
        self.relax(u, du, cu, 5, queue);
        self.relax(u, du, cu, 6, queue);
        self.relax(u, du, cu, 7, queue);
    }
}

/// Where improved cells go: the bucket queue, or the binary heap of the fallback path.
trait Frontier {
    /// Queue `cell` with tentative distance `d`, reached through predecessor code `pred_code`.
    fn push(&mut self, cell: usize, d: f32, pred_code: u8);
}

/// The binary heap of the fallback path, ordered by (distance, cell): non-negative f32 bit
/// patterns order like the values, so the key is exact.
struct HeapFrontier<'a> {
    heap: &'a mut BinaryHeap<Reverse<(u32, u32, u8)>>,
}

impl Frontier for HeapFrontier<'_> {
    fn push(&mut self, cell: usize, d: f32, pred_code: u8) {
        self.heap.push(Reverse((d.to_bits(), cell as u32, pred_code)));
    }
}

/// One bucket-list entry: the queued padded cell, the next entry of its bucket, and the
/// predecessor code the cell gets if this entry settles it.
#[derive(Debug, Default, Clone, Copy)]
struct QueueEntry {
    cell: u32,
    next: u32,
    pred: u8,
}

/// Empty bucket / end of a bucket list.
const NIL: u32 = u32::MAX;

/// The bucket queue of one run, over [`GridDijkstra`]'s buffers: entries are appended to a
/// pre-sized pool and linked into their bucket's singly linked list (LIFO), which costs fewer
/// operations per push than a `Vec` per bucket.
struct BucketQueue<'a> {
    head: &'a mut [u32],
    entries: &'a mut [QueueEntry],
    /// Entries pushed so far (the pool prefix in use).
    len: usize,
    current_key: u64,
    mask: u64,
    inv_width: f64,
    bucket_count: u64,
    /// `KEY_LIMIT` (lowered by tests to exercise the restart).
    key_limit: u64,
    /// A pushed key left the range where the bucket queue is proven exact.
    out_of_range: bool,
}

impl BucketQueue<'_> {
    fn push_goal(&mut self, goal_p: usize) {
        self.entries[0] = QueueEntry { cell: goal_p as u32, next: NIL, pred: PRED_NONE };
        self.head[0] = 0;
        self.len = 1;
    }

    #[inline(always)]
    fn pop(&mut self, slot: usize) -> Option<(usize, u8)> {
        let entry = self.head[slot];
        if entry == NIL {
            return None;
        }
        let QueueEntry { cell, next, pred } = self.entries[entry as usize];
        self.head[slot] = next;
        Some((cell as usize, pred))
    }
}

impl Frontier for BucketQueue<'_> {
    /// Link `cell` with distance `d` into its bucket.
    #[inline(always)]
    fn push(&mut self, cell: usize, d: f32, pred_code: u8) {
        let key = bucket_key(d, self.inv_width);
        // `key >= current_key` holds (d >= the settling distance); wrapping makes a violation huge.
        if key.wrapping_sub(self.current_key) >= self.bucket_count || key >= self.key_limit {
            self.out_of_range = true;
            return;
        }
        let slot = (key & self.mask) as usize;
        let entry = self.len;
        self.entries[entry] = QueueEntry { cell: cell as u32, next: self.head[slot], pred: pred_code };
        self.head[slot] = entry as u32;
        self.len = entry.wrapping_add(1);
    }
}

/// Reusable buffers of the grid Dijkstra (no allocation once warmed up for a size).
///
/// Measured speed: dev profile (opt-level 3) on the 2-core Xeon build VM, shared with other jobs;
/// temporary example binary (since deleted) taking the minimum over 300 batches, each running 8
/// different maps, so that the branch predictor cannot memorise one input. Maps: random-walk
/// carved corridors, 26 % passable in one component, costs uniform in [1, 6], `res_m` 0.1, random
/// goal. Per settled cell, including the O(cells) setup and copy-out (~16 us at 101x201):
/// - 51x101: ~30 ns (~40 us per run, 1341 settled cells);
/// - 101x201: ~32 ns (~170 us per run, 5279 settled cells); fully passable 101x201: ~30 ns.
///
/// That is above the ~25 ns target. A large share is mispredicted `nd < dist[v]` branches;
/// branch-free relaxation variants (min plus masked queue pushes) measured slower, as did an early
/// exit on settled neighbours.
#[derive(Debug, Default, Clone)]
pub struct GridDijkstra {
    grid: PaddedGrid,
    /// Circular array of buckets: head entry of each bucket's list in the entry pool (`NIL` when
    /// empty). Lazy deletion: stale entries are skipped when popped.
    bucket_head: Vec<u32>,
    /// Entry pool of the bucket lists.
    entries: Vec<QueueEntry>,
    heap: BinaryHeap<Reverse<(u32, u32, u8)>>,
    #[cfg(test)]
    force_heap: bool,
    #[cfg(test)]
    key_limit_override: Option<u64>,
    /// Runs that used the heap path.
    #[cfg(test)]
    heap_runs: usize,
}

impl GridDijkstra {
    pub fn new() -> Self {
        Self::default()
    }

    /// Single-source shortest paths from `goal` (see the module doc for the contract).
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
        if !(res_m > 0.0 && res_m.is_finite()) {
            return Err(DijkstraError::InvalidResolution { res_m });
        }
        self.grid.ensure_layout(rows, cols);
        let (min_cost, max_cost) = self.grid.load(passable, cost, res_m)?;
        let goal_p = self.grid.padded_index(goal);
        settled.clear();
        let completed = match self.bucket_plan(res_m, min_cost, max_cost) {
            Some((inv_width, bucket_count)) => self.run_buckets(goal_p, inv_width, bucket_count, settled),
            None => false,
        };
        if !completed {
            // Cost ratio too large for the bucket array, or keys out of the proven-exact range:
            // restart on the binary heap, which gives the same distances.
            self.grid.load(passable, cost, res_m)?;
            settled.clear();
            self.run_heap(goal_p, settled);
        }
        self.grid.store(dist, pred);
        Ok(())
    }

    fn key_limit(&self) -> u64 {
        #[cfg(test)]
        if let Some(limit) = self.key_limit_override {
            return limit;
        }
        KEY_LIMIT
    }

    /// `(1 / bucket width, bucket count)` for the bucket queue, or None to use the heap.
    fn bucket_plan(&self, res_m: f32, min_cost: f32, max_cost: f32) -> Option<(f64, usize)> {
        #[cfg(test)]
        if self.force_heap {
            return None;
        }
        // Every edge weight is >= min_weight and <= max_weight: edge_weight is monotone in the
        // costs and the diagonal step is never shorter than the straight one, even rounded.
        let min_weight = f64::from(edge_weight(res_m, false, min_cost, min_cost));
        let max_weight = f64::from(edge_weight(res_m, true, max_cost, max_cost));
        let inv_width = WIDTH_SHRINK / min_weight;
        let span = (max_weight * inv_width).ceil();
        if !(span.is_finite() && span + 2.0 <= MAX_BUCKETS as f64) {
            return None;
        }
        Some((inv_width, (span as usize + 2).next_power_of_two()))
    }

    /// Dial's algorithm on a circular array of `bucket_count` (a power of two) buckets, bucket key
    /// [`bucket_key`] = `d * inv_width` rounded to nearest. Returns false (state to be discarded)
    /// if a key leaves the range in which the exactness argument below holds.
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
    /// in a binary-heap Dijkstra. Labels pushed from bucket k have keys >= k (nd >= d_u), and while
    /// d / W < 2^20 they are below k + ceil(max_weight / W) + 2 <= k + bucket_count, so the circular
    /// array never aliases two live keys; larger keys are checked and trigger the heap restart.
    fn run_buckets(&mut self, goal_p: usize, inv_width: f64, bucket_count: usize, settled: &mut Vec<u32>) -> bool {
        // Every settle pushes at most 8 entries, so this many always suffice; grown, never shrunk.
        let entries = 8 * self.grid.open_cells + 9;
        if self.entries.len() < entries {
            self.entries.resize(entries, QueueEntry::default());
        }
        self.bucket_head.clear();
        self.bucket_head.resize(bucket_count, NIL);
        let key_limit = self.key_limit();
        let mut view = self.grid.view();
        let mut queue = BucketQueue {
            head: &mut self.bucket_head,
            entries: &mut self.entries,
            len: 0,
            current_key: 0,
            mask: bucket_count as u64 - 1,
            inv_width,
            bucket_count: bucket_count as u64,
            key_limit,
            out_of_range: false,
        };
        view.dist[goal_p] = 0.0;
        queue.push_goal(goal_p);
        let mut popped = 0usize;
        loop {
            let slot = (queue.current_key & queue.mask) as usize;
            while let Some((u, pred_code)) = queue.pop(slot) {
                popped += 1;
                view.settle(u, pred_code, settled, &mut queue);
                if queue.out_of_range {
                    return false;
                }
            }
            if popped == queue.len {
                return true;
            }
            queue.current_key = queue.current_key.wrapping_add(1);
        }
    }

    /// Textbook lazy-deletion binary-heap Dijkstra over the same padded grid and relaxation.
    fn run_heap(&mut self, goal_p: usize, settled: &mut Vec<u32>) {
        #[cfg(test)]
        {
            self.heap_runs += 1;
        }
        let mut frontier = HeapFrontier { heap: &mut self.heap };
        frontier.heap.clear();
        let mut view = self.grid.view();
        view.dist[goal_p] = 0.0;
        frontier.push(goal_p, 0.0, PRED_NONE);
        while let Some(Reverse((_, u, pred_code))) = frontier.heap.pop() {
            view.settle(u as usize, pred_code, settled, &mut frontier);
        }
    }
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
    let row_stride = cols as isize;
    for &cell in settled {
        let i = cell as usize;
        let Some(&code) = pred.get(i) else { continue };
        let length = if code == PRED_NONE {
            0.0
        } else {
            let k = usize::from(code & 7);
            let (dr, dc) = STEPS[k];
            let offset = isize::from(dr) * row_stride + isize::from(dc);
            let step = if step_is_diagonal(k) { std::f32::consts::SQRT_2 } else { 1.0 };
            match i.checked_add_signed(offset).and_then(|p| out.get(p)) {
                Some(&before) => before + step,
                None => f32::INFINITY,
            }
        };
        out[i] = length;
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
