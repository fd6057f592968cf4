//! `cofls`: the command line. A thin layer: parse arguments, call the pipeline library, print.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::builder::RangedU64ValueParser;
use clap::{Parser, Subcommand};
use cofls_pipeline::build::{build, BuildOptions};
use cofls_pipeline::config::load_config;
use cofls_pipeline::default_bundle::{default_bundle_state, ensure_default_bundle, DefaultBundle};
use cofls_pipeline::inputs::plural;
use cofls_pipeline::plan::parse_shard_spec;
use cofls_pipeline::store::OutputLayout;
use cofls_pipeline::{manifest, status, verify};
use cofls_synth::SynthOptions;

#[derive(Parser)]
#[command(name = "cofls", version, about = "Compile VLN-CE replay bundles into CoFL-S supervision datasets (sharded Parquet).")]
struct Cli {
    /// Only warnings and errors on stderr.
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

/// A directory that exists (a bundle).
fn existing_dir(s: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(s);
    if !p.exists() {
        Err(format!("{s} does not exist"))
    } else if !p.is_dir() {
        Err(format!("{s} is not a directory (give the directory that holds bundle.json)"))
    } else {
        Ok(p)
    }
}

fn shard_spec(s: &str) -> Result<(u32, u32), String> {
    parse_shard_spec(s)
}

/// A count of at least one.
fn positive(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("must be at least 1".to_string()),
        Ok(n) => Ok(n),
        Err(_) => Err("not a whole number".to_string()),
    }
}

#[derive(clap::Args, Clone)]
struct BuildArgs {
    /// Replay bundle directory [default: the embedded synthetic bundle, generated in
    /// OUT/.cofls/default-bundle]
    #[arg(long, value_parser = existing_dir)]
    bundle: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// TOML configuration, see `cofls config` [default: the built-in defaults]
    #[arg(long)]
    config: Option<PathBuf>,
}

#[derive(Subcommand)]
enum Command {
    /// Write a synthetic replay bundle.
    Synth {
        /// Directory to write the bundle into (new, empty, or an earlier synthetic bundle).
        #[arg(long)]
        out: PathBuf,
        /// Number of procedural scenes.
        #[arg(long, default_value_t = SynthOptions::default().scenes, value_parser = RangedU64ValueParser::<usize>::new().range(1..=999), conflicts_with = "episodes_from")]
        scenes: usize,
        /// Total number of episodes, spread evenly over the scenes.
        #[arg(long, default_value_t = SynthOptions::default().episodes, value_parser = positive, conflicts_with = "episodes_from")]
        episodes: usize,
        /// Seed of every random draw (scenes, episodes, carved rooms).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// How many scenes (the last ones) have two floors joined by a stair.
        #[arg(long, default_value_t = SynthOptions::default().multi_floor_scenes, conflicts_with = "episodes_from")]
        multi_floor_scenes: usize,
        /// Width and height of every image, pixels.
        #[arg(long, default_value_t = SynthOptions::default().image_size, value_parser = clap::value_parser!(u32).range(16..=4096), conflicts_with = "episodes_from")]
        image_size: u32,
        /// Carve scenes around the real episodes in this directory (VLN-CE episode and GT files and
        /// FG-R2R files) instead of generating floor plans [default: procedural floor plans]
        #[arg(long)]
        episodes_from: Option<PathBuf>,
        /// Split of the real files to use with --episodes-from.
        #[arg(long, default_value = "val_unseen", requires = "episodes_from")]
        split: String,
        /// At most this many served episodes, with --episodes-from [default: all]
        #[arg(long, value_parser = positive, requires = "episodes_from")]
        limit: Option<usize>,
    },
    /// Compile a bundle into the dataset (reusing every up-to-date shard).
    Build {
        #[command(flatten)]
        args: BuildArgs,
        /// Worker threads [default: all cores]
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
        threads: Option<u32>,
        /// Build only part I of N of the shards, for clusters; combine with `cofls merge`
        /// [default: all shards]
        #[arg(long, value_name = "I/N", value_parser = shard_spec)]
        shard: Option<(u32, u32)>,
        /// Build and write the dataset whatever it loses: input files that take out a whole
        /// split or scene (episode, GT or sub-instruction file, navmesh, semantics; without it
        /// such a bundle fails before anything is written), and more rejected episodes or frames
        /// than pipeline.max_reject_fraction. The losses are still reported.
        #[arg(long)]
        keep_going: bool,
    },
    /// Print the complete resolved configuration (the defaults, or FILE's values).
    Config {
        /// TOML configuration to resolve [default: the built-in defaults]
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Explain, per stage and shard, what a build would recompute and why. Writes nothing.
    Status {
        #[command(flatten)]
        args: BuildArgs,
    },
    /// Re-hash every dataset file against the manifest.
    Verify {
        /// Output directory.
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Combine the part manifests of `build --shard I/N` runs into one manifest.
    Merge {
        /// Output directory.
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
        #[arg(long, default_value_t = 2000, value_parser = positive)]
        frames: usize,
        /// Thread counts to measure, comma-separated [default: 1 and all cores]
        #[arg(long, value_delimiter = ',', value_parser = clap::value_parser!(u32).range(1..=1024))]
        threads: Vec<u32>,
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
        #[arg(long, default_value_t = 3, value_parser = positive)]
        rounds: usize,
        /// A Python interpreter with numpy, scipy, pyarrow and pillow: also run the NumPy/SciPy
        /// reference of stages 3-6 on the same frames, cross-checked, and report the ratio
        /// [default: no reference run]
        #[arg(long, value_name = "PYTHON")]
        reference: Option<PathBuf>,
    },
}

/// Log lines as a command-line tool prints them: `warning: ...` and `error: ...` with no level
/// column, plain text for progress and information.
struct PlainFormat;

impl<S, N> tracing_subscriber::fmt::FormatEvent<S, N> for PlainFormat
where
    S: tracing::Subscriber + for<'a> tracing_subscriber::registry::LookupSpan<'a>,
    N: for<'a> tracing_subscriber::fmt::FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &tracing_subscriber::fmt::FmtContext<'_, S, N>,
        mut writer: tracing_subscriber::fmt::format::Writer<'_>,
        event: &tracing::Event<'_>,
    ) -> std::fmt::Result {
        match *event.metadata().level() {
            tracing::Level::ERROR => write!(writer, "error: ")?,
            tracing::Level::WARN => write!(writer, "warning: ")?,
            _ => {}
        }
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

fn init_logging(quiet: bool) {
    let level = if quiet { tracing::Level::WARN } else { tracing::Level::INFO };
    tracing_subscriber::fmt().with_writer(std::io::stderr).with_max_level(level).event_format(PlainFormat).init();
}

fn bundle_or_default(args: &BuildArgs) -> Result<PathBuf> {
    match &args.bundle {
        Some(b) => Ok(b.clone()),
        None => Ok(ensure_default_bundle(&OutputLayout::new(&args.out))?),
    }
}

fn synth(cli: SynthCli) -> Result<ExitCode> {
    let SynthCli { out, scenes, episodes, seed, multi_floor_scenes, image_size, episodes_from, split, limit } = cli;
    let report = match episodes_from {
        Some(dir) => {
            cofls_synth::write_bundle_from_episodes(&out, &cofls_synth::FromEpisodesOptions { episodes_dir: dir, split, limit, seed })
        }
        None => {
            let opts = SynthOptions { scenes, episodes, seed, multi_floor_scenes, image_size, ..SynthOptions::default() };
            cofls_synth::write_synthetic_bundle(&out, &opts)
        }
    }
    .with_context(|| format!("cofls synth into {}", out.display()))?;
    println!(
        "wrote {}, {}, {} to {}",
        plural(report.episodes_written, "episode"),
        plural(report.frames_written, "frame"),
        plural(report.scenes_written, "scene"),
        out.display()
    );
    for (id, why) in &report.unserved {
        println!("not served: episode {id}: {why}");
    }
    Ok(ExitCode::SUCCESS)
}

/// The arguments of `synth`, by name.
struct SynthCli {
    out: PathBuf,
    scenes: usize,
    episodes: usize,
    seed: u64,
    multi_floor_scenes: usize,
    image_size: u32,
    episodes_from: Option<PathBuf>,
    split: String,
    limit: Option<usize>,
}

fn run_build(args: BuildArgs, threads: Option<u32>, part: Option<(u32, u32)>, keep_going: bool) -> Result<ExitCode> {
    let config = load_config(args.config.as_deref())?;
    let bundle = bundle_or_default(&args)?;
    let threads = threads.map_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()), |t| t as usize);
    let started = std::time::Instant::now();
    let report = build(BuildOptions {
        bundle: bundle.clone(),
        out: args.out.clone(),
        config,
        threads,
        part,
        progress: std::io::stderr().is_terminal(),
        keep_going,
    })?;
    for line in report.summary_lines() {
        println!("{line}");
    }
    for line in report.losses.lines() {
        println!("{line}");
    }
    let counts = &report.counts;
    let get = |k: &str| counts.get(k).and_then(|v| v.as_u64()).unwrap_or(0) as usize;
    println!(
        "{}, {}, {} in {:.2} s -> {}",
        plural(get("episodes"), "episode"),
        plural(get("frames"), "frame"),
        plural(get("slots"), "slot"),
        started.elapsed().as_secs_f64(),
        if report.manifest_written {
            args.out.join("manifest.json").display().to_string()
        } else {
            format!("{} (part manifest)", args.out.join("parts").display())
        }
    );
    Ok(ExitCode::SUCCESS)
}

fn run_status(args: BuildArgs) -> Result<ExitCode> {
    let config = load_config(args.config.as_deref())?;
    let out = OutputLayout::new(&args.out);
    let build_it = format!("`cofls build --out {}` builds it", args.out.display());
    let has_output = out.manifest().is_file() || out.private_dir().join("journal").is_dir() || out.parts_dir().is_dir();
    if !has_output {
        println!("no dataset at {} yet: {build_it}", args.out.display());
        return Ok(ExitCode::SUCCESS);
    }
    let bundle = match (&args.bundle, default_bundle_state(&out)) {
        (Some(b), _) => b.clone(),
        (None, DefaultBundle::Current(dir)) => dir,
        (None, DefaultBundle::Outdated(_)) => {
            println!("the embedded default bundle of {} was made by another version of cofls: the next build regenerates it and recomputes what changed", args.out.display());
            return Ok(ExitCode::SUCCESS);
        }
        (None, DefaultBundle::Missing) => {
            println!("{} has no default bundle (was it built from another bundle? pass --bundle): {build_it}", args.out.display());
            return Ok(ExitCode::SUCCESS);
        }
    };
    let st = status::status(&bundle, &out, config)?;
    for line in st.lines() {
        println!("{line}");
    }
    println!("{}", if st.all_fresh() { "everything is fresh" } else { "a build would recompute the stale shards above" });
    Ok(ExitCode::SUCCESS)
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Synth { out, scenes, episodes, seed, multi_floor_scenes, image_size, episodes_from, split, limit } => {
            synth(SynthCli { out, scenes, episodes, seed, multi_floor_scenes, image_size, episodes_from, split, limit })
        }
        Command::Build { args, threads, shard, keep_going } => run_build(args, threads, shard, keep_going),
        Command::Config { config } => {
            print!("{}", load_config(config.as_deref())?.to_toml());
            Ok(ExitCode::SUCCESS)
        }
        Command::Status { args } => run_status(args),
        Command::Verify { out } => {
            let v = verify::verify(&OutputLayout::new(&out))?;
            for line in v.lines() {
                println!("{line}");
            }
            Ok(if v.ok() { ExitCode::SUCCESS } else { ExitCode::from(1) })
        }
        Command::Bench { work, frames, threads, res, room_scale, kernels_only, rounds, reference } => {
            if cfg!(debug_assertions) {
                tracing::warn!("this cofls is a debug build: its figures mean little; run `cargo run --release -p cofls -- bench`");
            }
            let all = std::thread::available_parallelism().map_or(1, |n| n.get());
            let threads: Vec<usize> = if threads.is_empty() {
                if all > 1 {
                    vec![1, all]
                } else {
                    vec![1]
                }
            } else {
                threads.into_iter().map(|t| t as usize).collect()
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
            println!("merged {} into {}", plural(m.shards.len(), "shard"), out.join("manifest.json").display());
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
