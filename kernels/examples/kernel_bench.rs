//! Benchmark of the kernels on product-like inputs (the figures quoted in the module docs).
//!
//! Inputs mimic one replayed frame: the effective free space is a sector (a wedge of +-45 degrees
//! from the middle of row 0, radius K = rows - 1 cells, as the bev stage builds it) with a few
//! random rectangular obstacles (sides K/8..K/3), about 25 % of the grid passable; the cost map is the geodesic stage's
//! `1 + 10 * max(0, 0.5 - d_free_m)` from the EDT of the non-free cells; Dijkstra goals are random
//! cells of the agent's component (as the geodesic stage's goals are). Two shapes: 51x101 (res 0.1 m) and 101x201 (res 0.05 m).
//!
//! Each timed round runs a kernel once on each of 8 different inputs (so that the branch
//! predictor cannot learn one input), and the per-call time is the round's time divided by its
//! calls; the report gives the minimum and the median over many rounds (the machine is shared,
//! so the minimum is the figure to compare).
//!
//! Usage:
//! - `cargo run --release -p cofls-kernels --example kernel_bench` — wall-time table.
//! - `kernel_bench quick` — fewer rounds; `kernel_bench [quick] <substring>` — only the kernels
//!   whose name contains it.
//! - `kernel_bench count <kernel> <rows> <rounds>` — runs one kernel for `rounds` rounds only,
//!   for `valgrind --tool=callgrind --collect-atstart=no --toggle-collect='kernel_bench::batch*'`.
//!   Instructions per call = (Ir of 11 rounds - Ir of 1 round) / (calls of 10 rounds): the
//!   difference removes the first round's buffer allocation and zeroing.

use std::hint::black_box;
use std::time::{Duration, Instant};

use cofls_kernels::dijkstra::{tree_path_lengths, GridDijkstra, PRED_NONE};
use cofls_kernels::edt::Edt;
use cofls_kernels::grid::{dilate8, reachable_from};

/// Different inputs per size (masks; each with [`GOALS_PER_MASK`] goals).
const MASKS: usize = 8;
/// Dijkstra runs per frame in the product.
const GOALS_PER_MASK: usize = 4;
/// Target share of passable cells.
const PASSABLE_SHARE: f64 = 0.25;

/// splitmix64: a tiny deterministic generator (the inputs depend on the seed only).
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, n)`, `n > 0`.
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// One frame's inputs.
struct Frame {
    /// Effective free space (passable for Dijkstra, sites of the D_obs EDT).
    eff: Vec<bool>,
    /// Its complement (sites of the D_free EDT).
    not_eff: Vec<bool>,
    cost: Vec<f32>,
    goals: Vec<usize>,
    agent: usize,
    /// The agent's component: the output set of `run_onto`, as the geodesic stage prepares it.
    agent_set: Vec<bool>,
    /// Outputs of one Dijkstra run per goal, for `tree_path_lengths`.
    preds: Vec<Vec<u8>>,
    settled: Vec<Vec<u32>>,
    /// Rectangles cut out of the sector.
    holes: usize,
}

struct Size {
    rows: usize,
    cols: usize,
    res_m: f32,
    frames: Vec<Frame>,
}

/// The sector of the bev stage: x = r, y = c - k, |y| <= x (45 degrees), x^2 + y^2 <= k^2.
fn sector(rows: usize, cols: usize) -> Vec<bool> {
    let k = (cols / 2) as i64;
    let mut mask = vec![false; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let (x, y) = (r as i64, c as i64 - k);
            mask[r * cols + c] = y.abs() <= x && x * x + y * y <= k * k;
        }
    }
    mask
}

fn make_frame(rows: usize, cols: usize, res_m: f32, seed: u64, edt: &mut Edt, dijkstra: &mut GridDijkstra) -> Frame {
    let mut rng = Rng(seed);
    let cells = rows * cols;
    let mut eff = sector(rows, cols);
    let k = cols / 2;
    // A few rectangles of K/8..K/3 on a side, centred in the sector but away from the agent, until
    // the passable share drops to the target.
    let (min_side, max_side) = ((k / 8).max(1), (k / 3).max(2));
    let target = (PASSABLE_SHARE * cells as f64) as usize;
    let mut holes = 0;
    while eff.iter().filter(|&&e| e).count() > target {
        let (r0, c0) = (rng.below(rows), rng.below(cols));
        if !eff[r0 * cols + c0] || r0 < rows / 8 {
            continue;
        }
        holes += 1;
        let h = min_side + rng.below(max_side - min_side + 1);
        let w = min_side + rng.below(max_side - min_side + 1);
        for r in r0.saturating_sub(h / 2)..(r0 + h.div_ceil(2)).min(rows) {
            for c in c0.saturating_sub(w / 2)..(c0 + w.div_ceil(2)).min(cols) {
                eff[r * cols + c] = false;
            }
        }
    }
    let not_eff: Vec<bool> = eff.iter().map(|e| !e).collect();
    // The geodesic stage's cost map from the bev stage's D_free.
    let mut d_free = vec![0.0f32; cells];
    edt.run(&not_eff, rows, cols, 1.0, &mut d_free);
    let (rho, lambda) = (0.5f32, 10.0f32);
    let cost: Vec<f32> = d_free.iter().map(|&d| 1.0 + lambda * (rho - d * res_m).max(0.0)).collect();
    let free: Vec<usize> = (0..cells).filter(|&i| eff[i]).collect();
    // The agent cell, or the free cell nearest to it; goals are cells of its component.
    let agent = free.iter().copied().min_by_key(|&i| ((i / cols) * (i / cols) + (i % cols).abs_diff(k).pow(2), i)).unwrap_or(k);
    let mut agent_set = vec![false; cells];
    reachable_from(&eff, rows, cols, agent, &mut agent_set);
    let component: Vec<usize> = (0..cells).filter(|&i| agent_set[i]).collect();
    let goals: Vec<usize> = (0..GOALS_PER_MASK).map(|_| component[rng.below(component.len())]).collect();
    let mut preds = Vec::new();
    let mut settled_all = Vec::new();
    for &goal in &goals {
        let (mut dist, mut pred, mut settled) = (vec![0.0f32; cells], vec![PRED_NONE; cells], Vec::new());
        if let Err(e) = dijkstra.run(&eff, &cost, rows, cols, res_m, goal, &mut dist, &mut pred, &mut settled) {
            eprintln!("dijkstra failed: {e}");
        }
        preds.push(pred);
        settled_all.push(settled);
    }
    Frame { eff, not_eff, cost, goals, agent, agent_set, preds, settled: settled_all, holes }
}

fn make_size(rows: usize, cols: usize, res_m: f32) -> Size {
    let (mut edt, mut dijkstra) = (Edt::new(), GridDijkstra::new());
    let frames =
        (0..MASKS).map(|m| make_frame(rows, cols, res_m, 0xC0F1_5000 + (rows * 100 + m) as u64, &mut edt, &mut dijkstra)).collect();
    Size { rows, cols, res_m, frames }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kernel {
    /// EDT to the non-free cells (D_free; ~75 % sites), without / with the nearest-site offsets.
    EdtFree,
    EdtFreeNearest,
    /// EDT to the free cells (D_obs; ~25 % sites).
    EdtObs,
    EdtObsNearest,
    /// `GridDijkstra::run` per goal (validation and padded copy of the grid every time).
    DijkstraRun,
    /// The product's pattern: `GridDijkstra::prepare_onto` once per frame (the agent's
    /// component), `run_onto` (with the path lengths) per goal (the per-run figures include a
    /// quarter of the prepare).
    DijkstraFrame,
    TreePathLengths,
    ReachableFrom,
    Dilate8,
}

const KERNELS: [(Kernel, &str); 9] = [
    (Kernel::EdtFree, "edt_free"),
    (Kernel::EdtFreeNearest, "edt_free_nearest"),
    (Kernel::EdtObs, "edt_obs"),
    (Kernel::EdtObsNearest, "edt_obs_nearest"),
    (Kernel::DijkstraRun, "dijkstra_run"),
    (Kernel::DijkstraFrame, "dijkstra_frame"),
    (Kernel::TreePathLengths, "tree_path_lengths"),
    (Kernel::ReachableFrom, "reachable_from"),
    (Kernel::Dilate8, "dilate8"),
];

/// Reused buffers of all kernels.
struct Scratch {
    edt: Edt,
    dijkstra: GridDijkstra,
    dist: Vec<f32>,
    nearest: Vec<[i16; 2]>,
    pred: Vec<u8>,
    path_m: Vec<f32>,
    settled: Vec<u32>,
    flags: Vec<bool>,
}

impl Scratch {
    fn new(cells: usize) -> Self {
        Self {
            edt: Edt::new(),
            dijkstra: GridDijkstra::new(),
            dist: vec![0.0; cells],
            nearest: vec![[0, 0]; cells],
            pred: vec![0; cells],
            path_m: vec![0.0; cells],
            settled: Vec::new(),
            flags: vec![false; cells],
        }
    }
}

/// What one round did: calls, and settled cells of the Dijkstra calls.
#[derive(Debug, Default, Clone, Copy)]
struct Work {
    calls: usize,
    settled: usize,
}

/// One round: `kernel` on every frame of `size`. Not inlined, so that callgrind can collect
/// exactly its instructions (`--toggle-collect='kernel_bench::batch*'`).
#[inline(never)]
fn batch(kernel: Kernel, size: &Size, s: &mut Scratch) -> Work {
    let (rows, cols) = (size.rows, size.cols);
    let mut work = Work::default();
    for f in &size.frames {
        match kernel {
            Kernel::EdtFree | Kernel::EdtFreeNearest | Kernel::EdtObs | Kernel::EdtObsNearest => {
                let sites = if matches!(kernel, Kernel::EdtFree | Kernel::EdtFreeNearest) { &f.not_eff } else { &f.eff };
                if matches!(kernel, Kernel::EdtFreeNearest | Kernel::EdtObsNearest) {
                    s.edt.run_offsets(sites, rows, cols, 1.0, &mut s.dist, &mut s.nearest);
                } else {
                    s.edt.run(sites, rows, cols, 1.0, &mut s.dist);
                }
                work.calls += 1;
            }
            Kernel::DijkstraRun => {
                for &goal in &f.goals {
                    let result = s.dijkstra.run(&f.eff, &f.cost, rows, cols, size.res_m, goal, &mut s.dist, &mut s.pred, &mut s.settled);
                    black_box(&result);
                    work.calls += 1;
                    work.settled += s.settled.len();
                }
            }
            Kernel::DijkstraFrame => {
                black_box(&s.dijkstra.prepare_onto(&f.eff, &f.cost, rows, cols, size.res_m, &f.agent_set));
                for (&goal, settled) in f.goals.iter().zip(&f.settled) {
                    black_box(&s.dijkstra.run_onto(goal, &mut s.dist, &mut s.pred, &mut s.path_m));
                    work.calls += 1;
                    work.settled += settled.len();
                }
            }
            Kernel::TreePathLengths => {
                for (pred, settled) in f.preds.iter().zip(&f.settled) {
                    tree_path_lengths(pred, settled, rows, cols, &mut s.dist);
                    work.calls += 1;
                }
            }
            Kernel::ReachableFrom => {
                black_box(reachable_from(&f.eff, rows, cols, f.agent, &mut s.flags));
                work.calls += 1;
            }
            Kernel::Dilate8 => {
                dilate8(&f.eff, rows, cols, &mut s.flags);
                work.calls += 1;
            }
        }
        black_box(&s.dist);
    }
    work
}

/// Per-call times (and per settled cell, when there are any) over rounds.
struct Timing {
    per_call: Vec<Duration>,
    per_settled_ns: Vec<f64>,
}

fn time_kernel(kernel: Kernel, size: &Size, budget: Duration, max_rounds: usize) -> Timing {
    let mut s = Scratch::new(size.rows * size.cols);
    batch(kernel, size, &mut s);
    let mut timing = Timing { per_call: Vec::new(), per_settled_ns: Vec::new() };
    let start = Instant::now();
    while timing.per_call.len() < max_rounds && (start.elapsed() < budget || timing.per_call.len() < 20) {
        let t0 = Instant::now();
        let work = batch(kernel, size, &mut s);
        let elapsed = t0.elapsed();
        timing.per_call.push(elapsed / work.calls.max(1) as u32);
        if work.settled > 0 {
            timing.per_settled_ns.push(elapsed.as_secs_f64() * 1e9 / work.settled as f64);
        }
    }
    timing.per_call.sort();
    timing.per_settled_ns.sort_by(f64::total_cmp);
    timing
}

fn describe(size: &Size) {
    let cells = size.rows * size.cols;
    let holes = size.frames.iter().map(|f| f.holes).sum::<usize>() as f64 / size.frames.len() as f64;
    let passable: usize = size.frames.iter().map(|f| f.eff.iter().filter(|&&e| e).count()).sum();
    let settled: usize = size.frames.iter().flat_map(|f| &f.settled).map(Vec::len).sum();
    let runs = size.frames.len() * GOALS_PER_MASK;
    println!(
        "{}x{} (res {} m): {:.1} % passable ({:.1} rectangles per mask), {:.0} settled cells per Dijkstra run on average",
        size.rows,
        size.cols,
        size.res_m,
        100.0 * passable as f64 / (cells * size.frames.len()) as f64,
        holes,
        settled as f64 / runs as f64
    );
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let shapes = [(51, 101, 0.1f32), (101, 201, 0.05f32)];
    if args.first().map(String::as_str) == Some("count") {
        let parse = |i: usize| args.get(i).and_then(|r| r.parse::<usize>().ok());
        let (Some(name), Some(rows), Some(rounds)) = (args.get(1), parse(2), parse(3)) else {
            eprintln!("usage: kernel_bench count <kernel> <rows> <rounds>");
            std::process::exit(2);
        };
        let Some(&(kernel, _)) = KERNELS.iter().find(|(_, n)| n == name) else {
            eprintln!("unknown kernel {name}; one of {:?}", KERNELS.map(|(_, n)| n));
            std::process::exit(2);
        };
        let Some(&(rows, cols, res_m)) = shapes.iter().find(|s| s.0 == rows) else {
            eprintln!("rows must be 51 or 101");
            std::process::exit(2);
        };
        let size = make_size(rows, cols, res_m);
        let mut s = Scratch::new(rows * cols);
        let mut total = Work::default();
        for _ in 0..rounds {
            let w = batch(kernel, &size, &mut s);
            total.calls += w.calls;
            total.settled += w.settled;
        }
        println!("{name} {rows}x{cols}: calls {} settled {}", total.calls, total.settled);
        return;
    }
    let quick = args.first().map(String::as_str) == Some("quick");
    let filter = args.get(usize::from(quick)).cloned().unwrap_or_default();
    let (budget, max_rounds) = if quick { (Duration::from_millis(150), 300) } else { (Duration::from_secs(2), 4000) };
    for &(rows, cols, res_m) in &shapes {
        let size = make_size(rows, cols, res_m);
        describe(&size);
        println!("  {:<20} {:>12} {:>12} {:>16} {:>16}", "kernel", "min us/call", "median", "min ns/settled", "median");
        for &(kernel, name) in KERNELS.iter().filter(|(_, n)| n.contains(filter.as_str())) {
            let t = time_kernel(kernel, &size, budget, max_rounds);
            let (min, median) = (t.per_call[0], t.per_call[t.per_call.len() / 2]);
            let settled = if t.per_settled_ns.is_empty() {
                String::new()
            } else {
                format!("{:>16.1} {:>16.1}", t.per_settled_ns[0], t.per_settled_ns[t.per_settled_ns.len() / 2])
            };
            println!("  {name:<20} {:>12.2} {:>12.2} {settled}", us(min), us(median));
        }
    }
}
