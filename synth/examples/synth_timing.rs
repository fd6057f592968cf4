//! Times the bundle writers and prints the report:
//!
//! ```text
//! cargo run -p cofls-synth --example synth_timing -- <out_dir> [scenes episodes [seed]]
//! cargo run -p cofls-synth --example synth_timing -- <out_dir> from <episodes_dir> <split> [limit]
//! ```
//! (without counts: the default options).

use std::path::PathBuf;
use std::time::Instant;

use cofls_synth::{write_bundle_from_episodes, write_synthetic_bundle, FromEpisodesOptions, SynthOptions, SynthReport};

const USAGE: &str = "usage: synth_timing <out_dir> [scenes episodes [seed]] | <out_dir> from <episodes_dir> <split> [limit]";

fn run(args: &[String]) -> Result<SynthReport, Box<dyn std::error::Error>> {
    let out = PathBuf::from(args.first().ok_or(USAGE)?);
    if args.get(1).map(String::as_str) == Some("from") {
        let opts = FromEpisodesOptions {
            episodes_dir: PathBuf::from(args.get(2).ok_or(USAGE)?),
            split: args.get(3).ok_or(USAGE)?.clone(),
            limit: args.get(4).map(|l| l.parse()).transpose()?,
            seed: 0,
        };
        return Ok(write_bundle_from_episodes(&out, &opts)?);
    }
    let mut opts = SynthOptions::default();
    if let (Some(s), Some(e)) = (args.get(1), args.get(2)) {
        opts.scenes = s.parse()?;
        opts.episodes = e.parse()?;
    }
    if let Some(seed) = args.get(3) {
        opts.seed = seed.parse()?;
    }
    Ok(write_synthetic_bundle(&out, &opts)?)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // Wall time is only reported, never fed into the bundle.
    let started = Instant::now();
    let report = run(&args)?;
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{} scenes, {} episodes ({} unserved), {} frames in {secs:.2} s ({:.2} ms per frame, {} threads)",
        report.scenes_written,
        report.episodes_written,
        report.unserved.len(),
        report.frames_written,
        1000.0 * secs / report.frames_written.max(1) as f64,
        rayon::current_num_threads()
    );
    Ok(())
}
