//! Crash safety: `cofls build` killed with SIGKILL at many moments leaves a readable dataset
//! (a parseable manifest, only complete Parquet files), and the next build resumes to exactly the
//! bytes of an uninterrupted build; stale temporary files are cleaned up.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cofls_manifests::Manifest;
use cofls_pipeline::store::TMP_SUFFIX;
use common::*;

fn cofls_build(bundle: &Path, out: &Path, cfg: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cofls"));
    c.args(["-q", "build", "--threads", "2"]).arg("--bundle").arg(bundle).arg("--out").arg(out).arg("--config").arg(cfg);
    c.stdout(Stdio::null()).stderr(Stdio::null());
    c
}

fn run_to_end(bundle: &Path, out: &Path, cfg: &Path) -> Duration {
    let start = Instant::now();
    let status = cofls_build(bundle, out, cfg).status().unwrap();
    assert!(status.success());
    start.elapsed()
}

/// What a reader may see at any moment: a parseable manifest (if any) and only complete
/// Parquet files outside temporary names.
fn assert_readable(out: &Path) {
    if let Ok(text) = std::fs::read_to_string(out.join("manifest.json")) {
        Manifest::from_json(&text).expect("the manifest is always complete");
    }
    for f in cofls_pipeline::build::list_files(&out.join("data")) {
        if f.to_string_lossy().ends_with(TMP_SUFFIX) {
            continue;
        }
        cofls_schemas::parquet_io::decode_parquet(std::fs::read(&f).unwrap())
            .unwrap_or_else(|e| panic!("a partial file is visible: {} ({e})", f.display()));
    }
}

/// Deterministic delays (splitmix64).
struct Delays(u64);

impl Delays {
    fn next(&mut self, max: Duration) -> Duration {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        max.mul_f64((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

#[test]
fn killed_builds_resume_to_the_bytes_of_an_uninterrupted_build() {
    let dir = scratch("crash");
    let bundle = dir.join("bundle");
    synth(&bundle, &cofls_synth::SynthOptions { scenes: 1, episodes: 3, seed: 41, ..Default::default() });
    // Two configs that differ in ingest and expansion, so every stage rewrites its files when
    // the build switches between them.
    let cfgs = [dir.join("a.toml"), dir.join("b.toml")];
    std::fs::write(&cfgs[0], "[pipeline]\nepisodes_per_shard = 1\n").unwrap();
    std::fs::write(&cfgs[1], "[pipeline]\nepisodes_per_shard = 1\n[ingest]\nsubgoal_reach_m = 0.6\n[expand]\nseed = 5\n").unwrap();
    let refs = [dir.join("ref-a"), dir.join("ref-b")];
    let durations = [run_to_end(&bundle, &refs[0], &cfgs[0]), run_to_end(&bundle, &refs[1], &cfgs[1])];

    let out = dir.join("out");
    run_to_end(&bundle, &out, &cfgs[0]);
    let mut delays = Delays(7);
    let mut interrupted = 0;
    let mut round = 0;
    while interrupted < 24 && round < 48 {
        round += 1;
        let which = round % 2;
        let mut child = cofls_build(&bundle, &out, &cfgs[which]).spawn().unwrap();
        std::thread::sleep(delays.next(durations[which].mul_f64(0.95)));
        if child.try_wait().unwrap().is_none() {
            interrupted += 1;
        }
        child.kill().unwrap_or(()); // SIGKILL
        child.wait().unwrap();
        assert_readable(&out);
        run_to_end(&bundle, &out, &cfgs[which]);
        assert_same_dataset(&out, &refs[which]);
        let stale: Vec<_> =
            cofls_pipeline::build::list_files(&out).into_iter().filter(|p| p.to_string_lossy().ends_with(TMP_SUFFIX)).collect();
        assert!(stale.is_empty(), "stale temporaries left: {stale:?}");
    }
    assert!(interrupted >= 20, "only {interrupted} of {round} builds were killed before they finished");
    let _ = std::fs::remove_dir_all(&dir);
}
