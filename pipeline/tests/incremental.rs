//! Incremental rebuilds: exactly the (stage, shard) pairs whose key changed or whose file is
//! missing or corrupt are recomputed, and the result equals a clean build byte for byte.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use cofls_manifests::{stage_key, Digest, Manifest};
use cofls_pipeline::build::BuildReport;
use cofls_pipeline::registry::STAGES;
use cofls_pipeline::status::status;
use cofls_pipeline::store::OutputLayout;
use cofls_pipeline::verify::verify;
use common::*;

fn recomputed(report: &BuildReport) -> BTreeMap<String, u32> {
    report.stages.iter().map(|(k, t)| (k.clone(), t.recomputed)).collect()
}

fn expect(pairs: &[(&str, u32)]) -> BTreeMap<String, u32> {
    STAGES.iter().map(|s| (s.name.to_string(), pairs.iter().find(|p| p.0 == s.name).map_or(0, |p| p.1))).collect()
}

struct Fixture {
    dir: std::path::PathBuf,
    bundle: std::path::PathBuf,
    shards: u32,
}

fn fixture(name: &str) -> Fixture {
    let dir = scratch(name);
    let bundle = dir.join("bundle");
    synth(&bundle, &cofls_synth::SynthOptions { scenes: 2, episodes: 4, seed: 31, ..Default::default() });
    Fixture { dir, bundle, shards: 4 }
}

const BASE: &str = "[pipeline]\nepisodes_per_shard = 1\n";

#[test]
fn a_field_only_change_recomputes_only_fields_and_equals_a_clean_build() {
    let f = fixture("inc-field");
    let out = f.dir.join("out");
    run_build(&f.bundle, &out, &config(BASE), 2);
    let noop = run_build(&f.bundle, &out, &config(BASE), 2);
    assert_eq!(recomputed(&noop), expect(&[]), "a no-op rebuild reuses everything");
    let changed = format!("{BASE}[field]\nescape_speed = 2.0\n");
    let report = run_build(&f.bundle, &out, &config(&changed), 2);
    assert_eq!(recomputed(&report), expect(&[("field", f.shards)]));
    assert!(report.decisions.iter().filter(|d| d.cause.is_some()).all(|d| d.cause.as_deref() == Some("CONFIG")));
    let clean = f.dir.join("clean");
    run_build(&f.bundle, &clean, &config(&changed), 1);
    assert_same_dataset(&out, &clean);
    let _ = std::fs::remove_dir_all(&f.dir);
}

/// Regression: the `[output]` settings were in no key, so changing the zstd level reused every
/// file written at the old level, and the dataset differed from a clean build with the new one.
#[test]
fn an_output_change_rewrites_every_file_and_equals_a_clean_build() {
    let f = fixture("inc-output");
    let out = f.dir.join("out");
    run_build(&f.bundle, &out, &config(BASE), 2);
    let changed = format!("{BASE}[output]\nzstd_level = 3\n");
    let report = run_build(&f.bundle, &out, &config(&changed), 2);
    let all: Vec<(&str, u32)> = STAGES.iter().map(|s| (s.name, f.shards)).collect();
    assert_eq!(recomputed(&report), expect(&all));
    let clean = f.dir.join("clean");
    run_build(&f.bundle, &clean, &config(&changed), 1);
    assert_same_dataset(&out, &clean);
    let _ = std::fs::remove_dir_all(&f.dir);
}

#[test]
fn an_expansion_change_recomputes_expand_and_its_descendants_only() {
    let f = fixture("inc-expand");
    let out = f.dir.join("out");
    run_build(&f.bundle, &out, &config(BASE), 2);
    let changed = format!("{BASE}[expand]\nseed = 99\n");
    let st = status(&f.bundle, &OutputLayout::new(&out), config(&changed)).unwrap();
    let causes: BTreeMap<&str, Vec<Option<&str>>> = STAGES
        .iter()
        .map(|s| (s.name, st.rows.iter().filter(|r| r.0 == s.name).map(|r| r.2.as_ref().map(|c| c.cause.as_str())).collect()))
        .collect();
    assert!(causes["ingest"].iter().chain(&causes["bev"]).all(Option::is_none));
    assert!(causes["expand"].iter().all(|c| *c == Some("CONFIG")));
    for s in ["geodesic", "field", "targets"] {
        assert!(causes[s].iter().all(|c| *c == Some("UPSTREAM")), "{s}: {:?}", causes[s]);
    }
    let report = run_build(&f.bundle, &out, &config(&changed), 2);
    let n = f.shards;
    assert_eq!(recomputed(&report), expect(&[("expand", n), ("geodesic", n), ("field", n), ("targets", n)]));
    let clean = f.dir.join("clean");
    run_build(&f.bundle, &clean, &config(&changed), 2);
    assert_same_dataset(&out, &clean);
    let _ = std::fs::remove_dir_all(&f.dir);
}

/// Rewrites a manifest as the build of a code base where `stage` had another VERSION would have
/// written it: that stage's version and every key that depends on it.
fn pretend_older_version(out: &Path, stage: &str) {
    let path = out.join("manifest.json");
    let mut m = Manifest::from_json(&std::fs::read_to_string(&path).unwrap()).unwrap();
    for shard in 0..m.shards.len() as u32 {
        let mut keys: BTreeMap<&str, Digest> = BTreeMap::new();
        for def in &STAGES {
            let fp = Digest::from_hex(&m.shards[shard as usize].input_fingerprint).unwrap();
            let entry = m.stages.get_mut(def.name).unwrap().shards.iter_mut().find(|e| e.shard == shard).unwrap();
            if def.name == stage {
                entry.version = def.version + 100;
            }
            let ups: Vec<Digest> = def.upstream.iter().map(|u| keys[u]).collect();
            let key = stage_key(def.name, entry.version, &Digest::from_hex(&entry.config_hash).unwrap(), &ups, &fp);
            entry.upstream_keys = ups.iter().map(Digest::to_hex).collect();
            entry.key = key.to_hex();
            keys.insert(def.name, key);
        }
    }
    std::fs::write(&path, m.to_canonical_json().unwrap()).unwrap();
}

#[test]
fn a_version_bump_recomputes_that_stage_and_its_descendants() {
    let f = fixture("inc-version");
    let out = f.dir.join("out");
    let cfg = config(BASE);
    run_build(&f.bundle, &out, &cfg, 2);
    let before = dataset_bytes(&out);
    pretend_older_version(&out, "bev");
    let report = run_build(&f.bundle, &out, &cfg, 2);
    let n = f.shards;
    assert_eq!(recomputed(&report), expect(&[("bev", n), ("geodesic", n), ("field", n), ("targets", n)]));
    let bev_causes: Vec<_> = report.decisions.iter().filter(|d| d.stage == "bev").map(|d| d.cause.clone()).collect();
    assert!(bev_causes.iter().all(|c| c.as_deref() == Some("CODE")), "{bev_causes:?}");
    assert_eq!(dataset_bytes(&out), before, "same code and inputs give the same bytes again");
    let _ = std::fs::remove_dir_all(&f.dir);
}

#[test]
fn touching_one_episode_file_recomputes_only_its_shard() {
    let f = fixture("inc-touch");
    let out = f.dir.join("out");
    let cfg = config(BASE);
    run_build(&f.bundle, &out, &cfg, 2);
    let before = dataset_bytes(&out);
    let replay = std::fs::read_dir(f.bundle.join("replay/train")).unwrap().flatten().map(|e| e.path()).min().unwrap();
    // A new mtime with the same content changes nothing.
    let bytes = std::fs::read(&replay).unwrap();
    std::thread::sleep(std::time::Duration::from_millis(10));
    std::fs::write(&replay, &bytes).unwrap();
    assert_eq!(recomputed(&run_build(&f.bundle, &out, &cfg, 2)), expect(&[]));
    // New bytes (the same frames re-encoded with another row-group size) recompute that shard.
    let rows = cofls_bundle::replay::read_replay(&replay).unwrap();
    let batch = cofls_schemas::replay_to_batch(&rows).unwrap();
    let opts = cofls_schemas::parquet_io::WriteOptions { row_group_rows: 7, zstd_level: 5 };
    std::fs::write(&replay, cofls_schemas::parquet_io::encode_parquet(&batch, "test", opts).unwrap()).unwrap();
    let report = run_build(&f.bundle, &out, &cfg, 2);
    assert_eq!(recomputed(&report), expect(&[("ingest", 1), ("expand", 1), ("bev", 1), ("geodesic", 1), ("field", 1), ("targets", 1)]));
    let shard_of: Vec<u32> = report.decisions.iter().filter(|d| d.cause.is_some()).map(|d| d.shard).collect();
    assert!(shard_of.windows(2).all(|w| w[0] == w[1]));
    assert!(report.decisions.iter().any(|d| d.stage == "ingest" && d.cause.as_deref() == Some("INPUT")));
    // The data files are the same (the frames did not change); the manifest records the new input.
    let after = dataset_bytes(&out);
    for (k, v) in &before {
        if k != "manifest.json" {
            assert!(after[k] == *v, "{k} changed");
        }
    }
    let _ = std::fs::remove_dir_all(&f.dir);
}

#[test]
fn corrupt_and_truncated_shards_are_found_by_verify_and_rebuilt() {
    let f = fixture("inc-corrupt");
    let out = f.dir.join("out");
    let cfg = config(BASE);
    run_build(&f.bundle, &out, &cfg, 2);
    let before = dataset_bytes(&out);
    let layout = OutputLayout::new(&out);
    assert!(verify(&layout).unwrap().ok());
    let flipped = out.join("data/fields/part-00001.parquet");
    let mut b = std::fs::read(&flipped).unwrap();
    let mid = b.len() / 2;
    b[mid] ^= 0x40;
    std::fs::write(&flipped, &b).unwrap();
    let truncated = out.join("data/frames/part-00002.parquet");
    let t = std::fs::read(&truncated).unwrap();
    std::fs::write(&truncated, &t[..t.len() - 100]).unwrap();
    std::fs::write(out.join("data/bev/part-09999.parquet"), b"stray").unwrap();
    let v = verify(&layout).unwrap();
    assert!(!v.ok());
    assert_eq!(
        v.mismatched.iter().map(|m| m.0.as_str()).collect::<Vec<_>>(),
        vec!["data/fields/part-00001.parquet", "data/frames/part-00002.parquet"]
    );
    assert_eq!(v.extra, vec!["data/bev/part-09999.parquet".to_string()]);
    let lines = v.lines().join("\n");
    assert!(lines.contains("CORRUPT  data/fields/part-00001.parquet") && lines.contains("EXTRA    data/bev/part-09999.parquet"), "{lines}");

    let st = status(&f.bundle, &layout, cfg.clone()).unwrap();
    let corrupt: Vec<_> = st.rows.iter().filter(|r| r.2.is_some()).map(|r| (r.0, r.1, r.2.as_ref().map(|c| c.cause.as_str()))).collect();
    assert_eq!(corrupt, vec![("field", 1, Some("CORRUPT")), ("ingest", 2, Some("CORRUPT"))]);
    let report = run_build(&f.bundle, &out, &cfg, 2);
    assert_eq!(recomputed(&report), expect(&[("ingest", 1), ("field", 1)]));
    assert!(verify(&layout).unwrap().ok(), "the stray file is removed and the corrupt ones rebuilt");
    assert_eq!(dataset_bytes(&out), before);
    let _ = std::fs::remove_dir_all(&f.dir);
}
