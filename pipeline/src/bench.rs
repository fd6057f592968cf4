//! `cofls bench`: throughput of stages 3-6 (frame-slots per second, per stage, 1 thread and all
//! threads, at several raster resolutions), of whole builds (frames per second), and peak
//! resident memory, on a synthetic bundle of a requested size.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use serde::Serialize;

use crate::build::{prepare, Prepared};
use crate::config::{Config, ResolvedConfig};
use crate::error::PipelineError;
use crate::registry::stage_def;
use crate::store::{OutputLayout, StatCache};
use crate::work::{rows, ShardWork};

pub struct BenchOptions {
    /// Where the bundle and the bench builds live (reused between runs).
    pub work: PathBuf,
    /// Approximate number of frames of the synthetic bundle.
    pub frames: usize,
    pub threads: Vec<usize>,
    pub resolutions_m: Vec<f64>,
    /// Scale of the synthetic rooms (larger rooms: more effective free space per frame).
    pub room_scale: f64,
    /// The `cofls` executable, for whole-build runs in child processes.
    pub exe: PathBuf,
    pub whole_builds: bool,
    /// Timed passes of stages 3-6 per shard (the fastest counts).
    pub rounds: usize,
    /// A Python with numpy, scipy, pyarrow and pillow: also run the NumPy/SciPy reference of
    /// stages 3-6 on the same frames and report the ratio (SPEC 11).
    pub reference_python: Option<PathBuf>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct StageTimes {
    pub bev_s: f64,
    pub geodesic_s: f64,
    pub field_s: f64,
    pub targets_s: f64,
}

impl StageTimes {
    fn total_s(&self) -> f64 {
        self.bev_s + self.geodesic_s + self.field_s + self.targets_s
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct KernelRun {
    pub res_m: f64,
    pub threads: usize,
    pub frames: usize,
    pub frame_slots: usize,
    pub mean_eff_fraction: f64,
    pub times: StageTimes,
    pub frame_slots_per_s: f64,
    pub frame_slots_per_s_per_thread: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BuildRun {
    pub res_m: f64,
    pub threads: usize,
    pub frames: u64,
    pub wall_s: f64,
    pub frames_per_s: f64,
    pub peak_rss_mib: f64,
}

/// The NumPy/SciPy reference of stages 3-6 against cofls on the same frames.
#[derive(Debug, Clone, Serialize)]
pub struct ReferenceRun {
    pub res_m: f64,
    /// Retained slots of the reference (its check requires the same slots as cofls's on
    /// 99.9 % of frames; so far always all).
    pub frame_slots: usize,
    pub reference_frame_slots_per_s: f64,
    /// cofls's slots and stages 3-6 rate on one thread (the kernel run just before).
    pub cofls_frame_slots: usize,
    pub cofls_frame_slots_per_s: f64,
    pub ratio: f64,
    /// The reference's own report (per-stage seconds, the cross-check).
    pub report: serde_json::Value,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub bundle: String,
    pub kernels: Vec<KernelRun>,
    pub builds: Vec<BuildRun>,
    pub references: Vec<ReferenceRun>,
}

impl BenchReport {
    pub fn lines(&self) -> Vec<String> {
        let mut out = vec![format!("bundle {}", self.bundle)];
        out.push("stages 3-6 (in memory, after ingest and expand), frame-slots per second of each stage and of all four:".into());
        out.push(format!(
            "{:>6} {:>3} {:>7} {:>8} {:>5} | {:>8} {:>8} {:>8} {:>8} | {:>10} {:>12}",
            "res", "thr", "frames", "slots", "eff", "bev", "geodesic", "field", "targets", "stages 3-6", "per thread"
        ));
        for k in &self.kernels {
            let per_s = |t: f64| k.frame_slots as f64 / t.max(1e-9);
            out.push(format!(
                "{:>6} {:>3} {:>7} {:>8} {:>5.2} | {:>8.0} {:>8.0} {:>8.0} {:>8.0} | {:>10.0} {:>12.0}",
                k.res_m,
                k.threads,
                k.frames,
                k.frame_slots,
                k.mean_eff_fraction,
                per_s(k.times.bev_s),
                per_s(k.times.geodesic_s),
                per_s(k.times.field_s),
                per_s(k.times.targets_s),
                k.frame_slots_per_s,
                k.frame_slots_per_s_per_thread
            ));
        }
        out.push("(stage seconds are in bench.json)".into());
        if !self.references.is_empty() {
            out.push("NumPy/SciPy reference of stages 3-6 on the same frames (1 thread, cross-checked against the cofls tables):".into());
            out.push(format!("{:>6} {:>8} {:>12} {:>8} {:>12} {:>7}", "res", "slots", "reference/s", "slots", "cofls/s", "ratio"));
            for r in &self.references {
                out.push(format!(
                    "{:>6} {:>8} {:>12.0} {:>8} {:>12.0} {:>6.1}x",
                    r.res_m, r.frame_slots, r.reference_frame_slots_per_s, r.cofls_frame_slots, r.cofls_frame_slots_per_s, r.ratio
                ));
            }
        }
        if !self.builds.is_empty() {
            out.push("whole builds (all stages, PNG decode, Parquet writing; fresh output directory):".into());
            out.push(format!("{:>6} {:>3} {:>7} {:>8} {:>9} {:>10}", "res", "thr", "frames", "wall s", "frames/s", "peak MiB"));
            for b in &self.builds {
                out.push(format!(
                    "{:>6} {:>3} {:>7} {:>8.2} {:>9.0} {:>10.0}",
                    b.res_m, b.threads, b.frames, b.wall_s, b.frames_per_s, b.peak_rss_mib
                ));
            }
        }
        out
    }
}

/// Synthesises (or reuses) a bundle of about `frames` frames.
pub fn bench_bundle(work: &Path, frames: usize, room_scale: f64) -> Result<PathBuf, PipelineError> {
    let episodes = frames.div_ceil(55).max(1);
    let dir = work.join(format!("bundle-{episodes}ep-scale{room_scale}"));
    if dir.join("bundle.json").is_file() {
        return Ok(dir);
    }
    let opts = cofls_synth::SynthOptions { scenes: episodes.div_ceil(6).max(2), episodes, seed: 7, room_scale, ..Default::default() };
    cofls_synth::write_synthetic_bundle(&dir, &opts).map_err(|e| PipelineError::Build(format!("bench bundle: {e}")))?;
    Ok(dir)
}

fn res_config(res_m: f64) -> Result<ResolvedConfig, PipelineError> {
    let mut c = Config::default();
    c.bev.res_m = res_m;
    c.resolve().map_err(PipelineError::Build)
}

pub fn bench(opts: &BenchOptions) -> Result<BenchReport, PipelineError> {
    std::fs::create_dir_all(&opts.work).map_err(|e| PipelineError::io_err(e, "cannot create", &opts.work))?;
    let bundle = bench_bundle(&opts.work, opts.frames, opts.room_scale)?;
    if opts.reference_python.is_some() && !opts.threads.contains(&1) {
        return Err(PipelineError::Build("--reference compares with a 1-thread run: add 1 to --threads".into()));
    }
    let mut report = BenchReport { bundle: bundle.display().to_string(), kernels: Vec::new(), builds: Vec::new(), references: Vec::new() };
    for &res in &opts.resolutions_m {
        for &t in &opts.threads {
            report.kernels.push(kernel_run(&bundle, &opts.work, res, t, opts.rounds)?);
        }
        if let Some(python) = &opts.reference_python {
            // Right after cofls's own run, so that both see the same phase of a shared machine.
            let cofls = report.kernels.iter().find(|k| k.res_m == res && k.threads == 1);
            let cofls = cofls.ok_or_else(|| PipelineError::Build("no 1-thread run to compare the reference with".into()))?;
            let (slots, per_s) = (cofls.frame_slots, cofls.frame_slots_per_s);
            report.references.push(reference_run(opts, python, &bundle, res, slots, per_s)?);
        }
    }
    for &res in opts.resolutions_m.iter().filter(|_| opts.whole_builds) {
        for &t in &opts.threads {
            report.builds.push(build_run(opts, &bundle, res, t)?);
        }
    }
    Ok(report)
}

fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let v = f();
    *acc += start.elapsed().as_secs_f64();
    v
}

/// Stages 3-6 shard by shard in memory, each stage timed over whole shards in a pool of
/// `threads` workers. Each shard's stages run `rounds` times and each stage counts with its
/// fastest round (on a shared machine the minimum is the figure least disturbed by neighbours).
fn kernel_run(bundle: &Path, work: &Path, res_m: f64, threads: usize, rounds: usize) -> Result<KernelRun, PipelineError> {
    let out = OutputLayout::new(work.join("kernel-scratch"));
    let cache = StatCache::load(out.private_dir().join("stat-cache.json"));
    let Prepared { run, shards, .. } = prepare(bundle, &out, res_config(res_m)?, cache)?;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().map_err(|e| PipelineError::Build(e.to_string()))?;
    let (ingest, expand) = (stage_def("ingest"), stage_def("expand"));
    let (Some(ingest), Some(expand)) = (ingest, expand) else { return Err(PipelineError::Build("registry lacks ingest/expand".into())) };
    let mut times = StageTimes::default();
    let mut totals = ShardCounts::default();
    for shard in &shards {
        let mut w = ShardWork::new(&run, shard);
        pool.install(|| -> Result<(), PipelineError> {
            (ingest.run)(&mut w)?;
            (expand.run)(&mut w)?;
            Ok(())
        })?;
        let mut best = pool.install(|| time_stages(&mut w))?;
        for _ in 1..rounds {
            best = best.min(&pool.install(|| time_stages(&mut w))?);
        }
        times.add(&best);
        totals.add(&shard_counts(&w));
    }
    let per_s = totals.slots as f64 / times.total_s().max(1e-9);
    Ok(KernelRun {
        res_m,
        threads,
        frames: totals.frames,
        frame_slots: totals.slots,
        mean_eff_fraction: totals.eff_fraction_sum / totals.frames.max(1) as f64,
        frame_slots_per_s: per_s,
        frame_slots_per_s_per_thread: per_s / threads as f64,
        times,
    })
}

#[derive(Debug, Default)]
struct ShardCounts {
    frames: usize,
    slots: usize,
    eff_fraction_sum: f64,
}

impl ShardCounts {
    fn add(&mut self, o: &ShardCounts) {
        self.frames += o.frames;
        self.slots += o.slots;
        self.eff_fraction_sum += o.eff_fraction_sum;
    }
}

impl StageTimes {
    fn add(&mut self, o: &StageTimes) {
        self.bev_s += o.bev_s;
        self.geodesic_s += o.geodesic_s;
        self.field_s += o.field_s;
        self.targets_s += o.targets_s;
    }

    fn min(&self, o: &StageTimes) -> StageTimes {
        StageTimes {
            bev_s: self.bev_s.min(o.bev_s),
            geodesic_s: self.geodesic_s.min(o.geodesic_s),
            field_s: self.field_s.min(o.field_s),
            targets_s: self.targets_s.min(o.targets_s),
        }
    }
}

/// One timed pass of stages 3-6 over a shard whose ingest and expansion are done (in the
/// current rayon pool): the registry's own adapters, each stage's output dropped untimed.
fn time_stages(w: &mut ShardWork<'_>) -> Result<StageTimes, PipelineError> {
    let mut seconds = [0.0; 4];
    for (name, s) in ["bev", "geodesic", "field", "targets"].into_iter().zip(&mut seconds) {
        let def = stage_def(name).ok_or_else(|| PipelineError::Build(format!("registry lacks {name}")))?;
        let output = timed(s, || (def.run)(w))?;
        drop(output);
    }
    let [bev_s, geodesic_s, field_s, targets_s] = seconds;
    Ok(StageTimes { bev_s, geodesic_s, field_s, targets_s })
}

/// Frames, retained slots and effective-free fractions of a shard after [`time_stages`].
fn shard_counts(w: &ShardWork<'_>) -> ShardCounts {
    let (bevs, geo) = (rows(&w.data.bev), rows(&w.data.geodesic));
    let cells = w.run.tables.geometry.cells() as f64;
    ShardCounts { frames: bevs.len(), slots: geo.len(), eff_fraction_sum: bevs.iter().map(|b| f64::from(b.n_eff) / cells).sum() }
}

/// `cofls build` of `bundle` at `res_m` in a child process into `out` (incremental if `out`
/// holds a build), with the config written to `cfg_path`; returns the wall time.
fn run_build(
    opts: &BenchOptions,
    bundle: &Path,
    res_m: f64,
    threads: usize,
    out: &Path,
    cfg_path: &Path,
) -> Result<Duration, PipelineError> {
    std::fs::create_dir_all(out).map_err(|e| PipelineError::io_err(e, "cannot create", out))?;
    std::fs::write(cfg_path, res_config(res_m)?.to_toml()).map_err(|e| PipelineError::io_err(e, "cannot write", cfg_path))?;
    let start = Instant::now();
    let status = std::process::Command::new(&opts.exe)
        .args(["-q", "build", "--threads", &threads.to_string()])
        .arg("--bundle")
        .arg(bundle)
        .arg("--out")
        .arg(out)
        .arg("--config")
        .arg(cfg_path)
        .stdout(std::process::Stdio::null())
        .status()
        .map_err(|e| PipelineError::io_err(e, "cannot run", &opts.exe))?;
    let wall = start.elapsed();
    if !status.success() {
        return Err(PipelineError::Build(format!("bench build into {} failed ({status})", out.display())));
    }
    Ok(wall)
}

/// A whole `cofls build` in a child process, into a fresh output directory.
fn build_run(opts: &BenchOptions, bundle: &Path, res_m: f64, threads: usize) -> Result<BuildRun, PipelineError> {
    let (out, cfg_path) = build_run_paths(&opts.work, res_m, threads);
    let _ = std::fs::remove_dir_all(&out);
    let wall = run_build(opts, bundle, res_m, threads, &out, &cfg_path)?;
    let record = OutputLayout::new(&out).build_record();
    let report: serde_json::Value = std::fs::read(&record).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default();
    let frames = report["counts"]["frames"].as_u64().unwrap_or(0);
    let peak = report["peak_rss_bytes"].as_u64().unwrap_or(0) as f64 / (1024.0 * 1024.0);
    Ok(BuildRun {
        res_m,
        threads,
        frames,
        wall_s: wall.as_secs_f64(),
        frames_per_s: frames as f64 / wall.as_secs_f64(),
        peak_rss_mib: peak,
    })
}

/// The NumPy/SciPy reference of stages 3-6 (SPEC 11's side-by-side method), embedded so that the
/// bench runs it from any directory.
const REFERENCE_SCRIPT: &str = include_str!("../../tools/reference/stages_ref.py");

/// Runs the reference on a build of the same bundle at `res_m` (kept up to date by an incremental
/// build in a directory of its own, so that it is never one of another bundle, configuration or
/// stage version), with
/// its cross-check against that build's tables; it times its stages as [`kernel_run`] does
/// (shard by shard, inputs decoded first, each stage's fastest of `rounds`).
fn reference_run(
    opts: &BenchOptions,
    python: &Path,
    bundle: &Path,
    res_m: f64,
    cofls_slots: usize,
    cofls_per_s: f64,
) -> Result<ReferenceRun, PipelineError> {
    let bundle_name = bundle.file_name().map_or_else(|| "bundle".into(), |n| n.to_string_lossy().into_owned());
    let name = format!("reference-{bundle_name}-res{res_m}");
    let (dataset, cfg_path) = (opts.work.join(&name), opts.work.join(format!("{name}.toml")));
    let threads = opts.threads.iter().copied().max().unwrap_or(1);
    run_build(opts, bundle, res_m, threads, &dataset, &cfg_path)?;
    let script = opts.work.join("stages_ref.py");
    std::fs::write(&script, REFERENCE_SCRIPT).map_err(|e| PipelineError::io_err(e, "cannot write", &script))?;
    let json = opts.work.join(format!("reference-res{res_m}.json"));
    // Never a previous run's report.
    let _ = std::fs::remove_file(&json);
    let output = std::process::Command::new(python)
        .arg(&script)
        .arg("--bundle")
        .arg(bundle)
        .arg("--dataset")
        .arg(&dataset)
        .arg("--json")
        .arg(&json)
        .arg("--check")
        .args(["--rounds", &opts.rounds.to_string()])
        .output()
        .map_err(|e| PipelineError::io_err(e, "cannot run", python))?;
    if !output.status.success() {
        return Err(PipelineError::Build(format!(
            "the NumPy/SciPy reference failed ({}) on {}:\n{}{}",
            output.status,
            dataset.display(),
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        )));
    }
    let bytes = std::fs::read(&json).map_err(|e| PipelineError::io_err(e, "cannot read", &json))?;
    let report: serde_json::Value = serde_json::from_slice(&bytes)
        .map_err(|e| PipelineError::Build(format!("reference report is not JSON ({e}): {}", json.display())))?;
    let per_s = report["frame_slots_per_s"].as_f64().filter(|v| *v > 0.0);
    let per_s = per_s.ok_or_else(|| PipelineError::Build(format!("reference report lacks frame_slots_per_s: {}", json.display())))?;
    Ok(ReferenceRun {
        res_m,
        frame_slots: report["frame_slots"].as_u64().unwrap_or(0) as usize,
        reference_frame_slots_per_s: per_s,
        cofls_frame_slots: cofls_slots,
        cofls_frame_slots_per_s: cofls_per_s,
        ratio: cofls_per_s / per_s,
        report,
    })
}

/// The output directory and the config file of a whole-build run.
fn build_run_paths(work: &Path, res_m: f64, threads: usize) -> (PathBuf, PathBuf) {
    let name = format!("build-res{res_m}-t{threads}");
    (work.join(&name), work.join(format!("{name}.toml")))
}

/// Peak resident set size of this process (Linux `VmHWM`), if known.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn times(s: [f64; 4]) -> StageTimes {
        StageTimes { bev_s: s[0], geodesic_s: s[1], field_s: s[2], targets_s: s[3] }
    }

    /// Regression: the config file was the output directory's name `with_extension("toml")`,
    /// which replaced the ".1-t1" of "build-res0.1-t1": every run shared "build-res0.toml".
    #[test]
    fn each_build_run_has_its_own_config_file() {
        let work = Path::new("w");
        let (out, cfg) = build_run_paths(work, 0.1, 1);
        assert_eq!((out.as_path(), cfg.as_path()), (Path::new("w/build-res0.1-t1"), Path::new("w/build-res0.1-t1.toml")));
        assert_ne!(build_run_paths(work, 0.05, 2).1, cfg);
    }

    /// `--rounds` keeps each stage's fastest pass, stage by stage; shards add up.
    #[test]
    fn rounds_keep_each_stage_minimum_and_shards_add() {
        let best = times([3.0, 1.0, 2.0, 5.0]).min(&times([2.0, 4.0, 2.5, 1.0]));
        assert_eq!([best.bev_s, best.geodesic_s, best.field_s, best.targets_s], [2.0, 1.0, 2.0, 1.0]);
        let mut total = times([1.0, 1.0, 1.0, 1.0]);
        total.add(&best);
        assert_eq!([total.bev_s, total.geodesic_s, total.field_s, total.targets_s], [3.0, 2.0, 3.0, 2.0]);
        assert_eq!(total.total_s(), 10.0);
    }
}
