//! Renderer throughput on one thread:
//!
//! ```text
//! cargo run --release -p cofls-synth --example render_bench -- [frames [scenes [seed]]]
//! ```
//! (defaults: 600 frames over 3 scenes, seed 0, 224 x 224). The digests identify the poses and
//! the rendered depth and semantic images, so two builds can be compared on the same frames.

use cofls_synth::{render_benchmark, SynthOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let frames: usize = args.first().map(|a| a.parse()).transpose()?.unwrap_or(600);
    let mut opts = SynthOptions::default();
    if let Some(s) = args.get(1) {
        opts.scenes = s.parse()?;
    }
    if let Some(seed) = args.get(2) {
        opts.seed = seed.parse()?;
    }
    let b = render_benchmark(&opts, frames)?;
    println!(
        "{} frames in {:.3} s: {:.1} frames/s (1 thread, {}x{}); poses {:016x}, images {:016x}",
        b.frames,
        b.seconds,
        b.frames as f64 / b.seconds,
        opts.image_size,
        opts.image_size,
        b.pose_digest,
        b.image_digest
    );
    Ok(())
}
