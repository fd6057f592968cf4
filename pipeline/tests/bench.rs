//! `cofls bench` measures the product: its in-memory pass over stages 3-6 produces exactly the
//! frames and slots a `cofls build` of the same bundle writes, at every resolution and thread
//! count, and its report is consistent.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use cofls_pipeline::bench::{bench, bench_bundle, BenchOptions};
use cofls_pipeline::manifest::read_manifest;
use cofls_pipeline::store::OutputLayout;
use common::*;

#[test]
fn bench_counts_match_a_build_and_the_report_is_consistent() {
    let work = scratch("bench");
    let opts = BenchOptions {
        work: work.clone(),
        frames: 150,
        threads: vec![1, 2],
        resolutions_m: vec![0.1, 0.2],
        room_scale: 2.0,
        exe: std::path::PathBuf::new(),
        whole_builds: false,
        rounds: 2,
        reference_python: None,
    };
    let report = bench(&opts).unwrap();
    assert_eq!(report.kernels.len(), 4);
    let bundle = bench_bundle(&work, opts.frames, opts.room_scale).unwrap();
    for k in &report.kernels {
        let out = work.join(format!("build-{}", k.res_m));
        if !out.join("manifest.json").exists() {
            run_build(&bundle, &out, &config(&format!("[bev]\nres_m = {}\n", k.res_m)), 2);
        }
        let counts = read_manifest(&OutputLayout::new(&out)).unwrap().counts;
        assert_eq!(k.frames as u64, counts["bev_frames"].as_u64().unwrap(), "frames at res {}", k.res_m);
        assert_eq!(k.frame_slots as u64, counts["slots"].as_u64().unwrap(), "slots at res {}", k.res_m);
        let t = &k.times;
        let total = t.bev_s + t.geodesic_s + t.field_s + t.targets_s;
        assert!(t.bev_s > 0.0 && t.geodesic_s > 0.0 && t.field_s > 0.0 && t.targets_s > 0.0);
        assert!((k.frame_slots_per_s - k.frame_slots as f64 / total).abs() <= 1e-6 * k.frame_slots_per_s);
        assert!((k.frame_slots_per_s_per_thread * k.threads as f64 - k.frame_slots_per_s).abs() <= 1e-6 * k.frame_slots_per_s);
        assert!(k.mean_eff_fraction > 0.0 && k.mean_eff_fraction < 1.0);
    }
    let lines = report.lines();
    assert_eq!(lines.iter().filter(|l| l.trim_start().starts_with("0.1 ") || l.trim_start().starts_with("0.2 ")).count(), 4);
    let _ = std::fs::remove_dir_all(&work);
}
