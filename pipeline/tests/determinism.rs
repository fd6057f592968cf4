//! Same bundle and config, same bytes: across thread counts, across shard execution orders and
//! part builds merged, and across repeated builds into fresh directories.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use cofls_pipeline::build::{build, BuildOptions};
use cofls_pipeline::manifest::merge;
use cofls_pipeline::store::OutputLayout;
use common::*;

#[test]
fn thread_counts_and_shard_orders_give_identical_bytes() {
    let dir = scratch("determinism");
    let bundle = dir.join("bundle");
    synth(&bundle, &small_synth_options(11));
    let cfg = config("[pipeline]\nepisodes_per_shard = 1\n");
    run_build(&bundle, &dir.join("t1"), &cfg, 1);
    run_build(&bundle, &dir.join("t2"), &cfg, 2);
    assert_same_dataset(&dir.join("t1"), &dir.join("t2"));

    // Parts built in reverse order, then merged, equal the single build.
    let parts = dir.join("parts");
    for i in [2u32, 0, 1] {
        build(BuildOptions {
            bundle: bundle.clone(),
            out: parts.clone(),
            config: cfg.clone(),
            threads: 2,
            part: Some((i, 3)),
            progress: false,
            keep_going: false,
        })
        .unwrap();
    }
    merge(&OutputLayout::new(&parts)).unwrap();
    assert_same_dataset(&dir.join("t1"), &parts);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn merge_refuses_missing_parts_and_mismatched_configs() {
    let dir = scratch("merge-refusals");
    let bundle = dir.join("bundle");
    synth(&bundle, &small_synth_options(12));
    let cfg = config("[pipeline]\nepisodes_per_shard = 1\n");
    let out = dir.join("out");
    let part = |i: u32, cfg: &cofls_pipeline::config::ResolvedConfig| {
        build(BuildOptions {
            bundle: bundle.clone(),
            out: out.clone(),
            config: cfg.clone(),
            threads: 1,
            part: Some((i, 2)),
            progress: false,
            keep_going: false,
        })
        .unwrap()
    };
    part(0, &cfg);
    let err = merge(&OutputLayout::new(&out)).unwrap_err().to_string();
    assert!(err.contains("part 1 of 2 is missing"), "{err}");
    part(1, &config("[pipeline]\nepisodes_per_shard = 1\n[field]\nescape_speed = 2.0\n"));
    let err = merge(&OutputLayout::new(&out)).unwrap_err().to_string();
    assert!(err.contains("different configs"), "{err}");
    assert!(!out.join("manifest.json").exists());
    part(1, &cfg);
    merge(&OutputLayout::new(&out)).unwrap();
    assert!(out.join("manifest.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
