//! Times `write_synthetic_bundle`: `cargo run -p cofls-synth --example synth_timing -- <out_dir>
//! [scenes episodes [seed]]` (defaults: the default options). Prints the report and wall time.

use std::path::PathBuf;
use std::time::Instant;

use cofls_synth::{write_synthetic_bundle, SynthOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = PathBuf::from(
        args.first()
            .ok_or("usage: synth_timing <out_dir> [scenes episodes [seed]]")?,
    );
    let mut opts = SynthOptions::default();
    if let (Some(s), Some(e)) = (args.get(1), args.get(2)) {
        opts.scenes = s.parse()?;
        opts.episodes = e.parse()?;
    }
    if let Some(seed) = args.get(3) {
        opts.seed = seed.parse()?;
    }
    // Wall time is only reported, never fed into the bundle.
    let started = Instant::now();
    let report = write_synthetic_bundle(&out, &opts)?;
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{} scenes, {} episodes, {} frames in {secs:.2} s ({:.2} ms per frame, {} threads)",
        report.scenes_written,
        report.episodes_written,
        report.frames_written,
        1000.0 * secs / report.frames_written.max(1) as f64,
        rayon::current_num_threads()
    );
    Ok(())
}
