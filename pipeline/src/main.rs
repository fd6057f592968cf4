//! `cofls`: the command line. A thin layer: parse arguments, call the pipeline library, print.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use cofls_pipeline::build::{build, BuildOptions};
use cofls_pipeline::config::load_config;
use cofls_pipeline::default_bundle::ensure_default_bundle;
use cofls_pipeline::plan::parse_shard_spec;
use cofls_pipeline::store::OutputLayout;
use cofls_pipeline::{manifest, status, verify};

#[derive(Parser)]
#[command(name = "cofls", version, about = "Compile VLN-CE replay bundles into CoFL-S supervision datasets (sharded Parquet).")]
struct Cli {
    /// Only warnings and errors on stderr.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args, Clone)]
struct BuildArgs {
    /// Replay bundle to compile (default: the embedded synthetic bundle).
    #[arg(long)]
    bundle: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// TOML configuration (see `cofls config`).
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Write a synthetic replay bundle.
    Synth {
        #[arg(long)]
        out: PathBuf,
        /// Number of procedural scenes.
        #[arg(long)]
        scenes: Option<usize>,
        /// Total number of episodes.
        #[arg(long)]
        episodes: Option<usize>,
        #[arg(long)]
        seed: Option<u64>,
        /// Carve scenes around the real episodes in this directory (VLN-CE episode and GT files and
        /// FG-R2R files) instead of generating floor plans.
        #[arg(long)]
        episodes_from: Option<PathBuf>,
        /// Split of the real files to use with --episodes-from.
        #[arg(long, default_value = "val_unseen")]
        split: String,
        /// At most this many served episodes (with --episodes-from).
        #[arg(long)]
        limit: Option<usize>,
    },
    /// Compile a bundle into the dataset (reusing every up-to-date shard).
    Build {
        #[command(flatten)]
        args: BuildArgs,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Build only part I of N of the shards (for clusters; combine with `cofls merge`).
        #[arg(long)]
        shard: Option<String>,
    },
    /// Print the complete resolved configuration (defaults, or FILE's values).
    Config {
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Explain, per stage and shard, what a build would recompute and why.
    Status {
        #[command(flatten)]
        args: BuildArgs,
    },
    /// Re-hash every dataset file against the manifest.
    Verify {
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Combine the part manifests of `build --shard I/N` runs into one manifest.
    Merge {
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Measure stages 3-6 (frame-slots/s) and whole builds (frames/s, peak memory) on a
    /// synthetic bundle. Run it from a release build.
    Bench {
        /// Working directory for the bundle and the bench builds (reused between runs).
        #[arg(long, default_value = "out/bench")]
        work: PathBuf,
        /// Approximate frames of the synthetic bundle.
        #[arg(long, default_value_t = 2000)]
        frames: usize,
        /// Thread counts to measure (default: 1 and all cores).
        #[arg(long, value_delimiter = ',')]
        threads: Vec<usize>,
        /// Raster resolutions to measure, metres.
        #[arg(long, value_delimiter = ',', default_values_t = [0.1, 0.05])]
        res: Vec<f64>,
        /// Room size scale of the synthetic scenes (2 gives about a quarter of the raster as
        /// effective free space).
        #[arg(long, default_value_t = 2.0)]
        room_scale: f64,
        /// Skip the whole-build runs.
        #[arg(long)]
        kernels_only: bool,
        /// Timed passes of stages 3-6 per shard; each stage counts with its fastest pass.
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// A Python interpreter with numpy, scipy, pyarrow and pillow: also run the NumPy/SciPy
        /// reference of stages 3-6 on the same frames, cross-checked, and report the ratio.
        #[arg(long, value_name = "PYTHON")]
        reference: Option<PathBuf>,
    },
}

fn init_logging(quiet: bool) {
    let level = if quiet { tracing::Level::WARN } else { tracing::Level::INFO };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_max_level(level)
        .with_target(false)
        .without_time()
        .init();
}

fn bundle_or_default(args: &BuildArgs) -> Result<PathBuf> {
    match &args.bundle {
        Some(b) => Ok(b.clone()),
        None => Ok(ensure_default_bundle(&OutputLayout::new(&args.out))?),
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Synth { out, scenes, episodes, seed, episodes_from, split, limit } => {
            let report = match episodes_from {
                Some(dir) => {
                    let opts = cofls_synth::FromEpisodesOptions { episodes_dir: dir, split, limit, seed: seed.unwrap_or(0) };
                    cofls_synth::write_bundle_from_episodes(&out, &opts)
                }
                None => {
                    let mut opts = cofls_synth::SynthOptions::default();
                    opts.scenes = scenes.unwrap_or(opts.scenes);
                    opts.episodes = episodes.unwrap_or(opts.episodes);
                    opts.seed = seed.unwrap_or(opts.seed);
                    cofls_synth::write_synthetic_bundle(&out, &opts)
                }
            }
            .with_context(|| format!("cofls synth into {}", out.display()))?;
            println!(
                "wrote {} episodes, {} frames, {} scenes to {}",
                report.episodes_written,
                report.frames_written,
                report.scenes_written,
                out.display()
            );
            for (id, why) in &report.unserved {
                println!("not served: episode {id}: {why}");
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Build { args, threads, shard } => {
            let config = load_config(args.config.as_deref())?;
            let part = shard.as_deref().map(parse_shard_spec).transpose().map_err(anyhow::Error::msg)?;
            let bundle = bundle_or_default(&args)?;
            let threads = threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let started = std::time::Instant::now();
            let report = build(BuildOptions {
                bundle: bundle.clone(),
                out: args.out.clone(),
                config,
                threads,
                part,
                progress: std::io::stderr().is_terminal(),
            })
            .with_context(|| format!("cofls build of {}", bundle.display()))?;
            for line in report.summary_lines() {
                println!("{line}");
            }
            let counts = &report.counts;
            let get = |k: &str| counts.get(k).and_then(|v| v.as_u64()).unwrap_or(0);
            println!(
                "{} episodes, {} frames, {} slots, {} rejects in {:.2} s -> {}",
                get("episodes"),
                get("frames"),
                get("slots"),
                counts.get("rejects").and_then(|r| r.as_object()).map_or(0, |m| m.values().filter_map(|v| v.as_u64()).sum::<u64>()),
                started.elapsed().as_secs_f64(),
                if report.manifest_written {
                    args.out.join("manifest.json").display().to_string()
                } else {
                    format!("{} (part manifest)", args.out.join("parts").display())
                }
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Config { config } => {
            print!("{}", load_config(config.as_deref())?.to_toml());
            Ok(ExitCode::SUCCESS)
        }
        Command::Status { args } => {
            let config = load_config(args.config.as_deref())?;
            let bundle = bundle_or_default(&args)?;
            let st = status::status(&bundle, &OutputLayout::new(&args.out), config)?;
            for line in st.lines() {
                println!("{line}");
            }
            println!("{}", if st.all_fresh() { "everything is fresh" } else { "a build would recompute the stale shards above" });
            Ok(ExitCode::SUCCESS)
        }
        Command::Verify { out } => {
            let v = verify::verify(&OutputLayout::new(&out))?;
            for line in v.lines() {
                println!("{line}");
            }
            Ok(if v.ok() { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Command::Bench { work, frames, threads, res, room_scale, kernels_only, rounds, reference } => {
            let all = std::thread::available_parallelism().map_or(1, |n| n.get());
            let threads = if threads.is_empty() {
                if all > 1 {
                    vec![1, all]
                } else {
                    vec![1]
                }
            } else {
                threads
            };
            let exe = std::env::current_exe().context("cannot locate the cofls executable")?;
            let opts = cofls_pipeline::bench::BenchOptions {
                work: work.clone(),
                frames,
                threads,
                resolutions_m: res,
                room_scale,
                exe,
                whole_builds: !kernels_only,
                rounds,
                reference_python: reference,
            };
            let report = cofls_pipeline::bench::bench(&opts)?;
            for line in report.lines() {
                println!("{line}");
            }
            let json = work.join("bench.json");
            std::fs::write(&json, serde_json::to_vec_pretty(&report)?).with_context(|| format!("cannot write {}", json.display()))?;
            println!("report: {}", json.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Merge { out } => {
            let m = manifest::merge(&OutputLayout::new(&out))?;
            println!("merged {} shards into {}", m.shards.len(), out.join("manifest.json").display());
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Size of the block [`keep_freed_memory`] frees: below glibc's DEFAULT_MMAP_THRESHOLD_MAX
/// (32 MiB on 64-bit), which caps the dynamic threshold, with room for the chunk header.
const THRESHOLD_BLOCK_BYTES: usize = 31 << 20;

/// Raises glibc's malloc mmap threshold to ~31 MiB and its trim threshold to twice that, through
/// the documented dynamic threshold (mallopt(3): freeing an mmapped block larger than the
/// threshold raises it to the block's size): a shard's rows are then freed back to the heap, not
/// to the kernel, and the next shard reuses them instead of faulting fresh zeroed pages in
/// (a quarter of the page faults, a few per cent faster builds; each arena may keep up to ~62 MiB
/// of freed memory, see ARCHITECTURE.md). No effect with other allocators.
fn keep_freed_memory() {
    drop(std::hint::black_box(vec![0u8; THRESHOLD_BLOCK_BYTES]));
}

fn main() -> ExitCode {
    keep_freed_memory();
    let cli = Cli::parse();
    init_logging(cli.quiet);
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
