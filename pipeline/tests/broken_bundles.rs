//! A corpus of broken inputs: each broken episode lands in `rejects` with its own reason code and
//! a message naming the file, the rest of the build succeeds, nothing panics, nothing is lost.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeSet;
use std::path::Path;

use cofls_bundle::images::encode_gray16;
use cofls_bundle::replay::{encode_replay, read_replay};
use cofls_bundle::vlnce::write_json_gz;
use cofls_schemas::{EpisodeRow, RejectRow};
use common::*;
use serde_json::Value;

fn read_json_gz(p: &Path) -> Value {
    let bytes = cofls_bundle::vlnce::read_gz(p, cofls_bundle::ReasonCode::EpisodesFileUnreadable).unwrap();
    serde_json::from_slice(&bytes).unwrap()
}

fn edit_replay(bundle: &Path, split: &str, id: &str, f: impl FnOnce(&mut Vec<cofls_schemas::ReplayRow>)) {
    let p = bundle.join(format!("replay/{split}/{id}.parquet"));
    let mut rows = read_replay(&p).unwrap();
    f(&mut rows);
    std::fs::write(&p, encode_replay(&rows).unwrap()).unwrap();
}

/// Copies split `from` to a new split `to` (episodes, GT, sub-instructions, replays).
fn copy_split(bundle: &Path, from: &str, to: &str) {
    for (a, b) in [
        (format!("episodes/{from}.json.gz"), format!("episodes/{to}.json.gz")),
        (format!("episodes/{from}_gt.json.gz"), format!("episodes/{to}_gt.json.gz")),
        (format!("subinstructions/FGR2R_{from}.json"), format!("subinstructions/FGR2R_{to}.json")),
    ] {
        std::fs::copy(bundle.join(a), bundle.join(b)).unwrap();
    }
}

#[test]
fn every_broken_episode_is_rejected_with_its_reason_and_file() {
    let dir = scratch("broken");
    let bundle = dir.join("bundle");
    let opts = cofls_synth::SynthOptions { scenes: 2, episodes: 12, seed: 21, ..Default::default() };
    synth(&bundle, &opts);
    let split = opts.split.clone();
    let ep_path = bundle.join(format!("episodes/{split}.json.gz"));
    let mut episodes = read_json_gz(&ep_path);
    let ids: Vec<String> =
        episodes["episodes"].as_array().unwrap().iter().map(|e| e["episode_id"].to_string().trim_matches('"').to_string()).collect();
    assert!(ids.len() >= 10);

    // Per-episode breakages, one reason each.
    let mut expect: Vec<(String, &str, &str)> = Vec::new();
    std::fs::remove_file(bundle.join(format!("replay/{split}/{}.parquet", ids[0]))).unwrap();
    expect.push((ids[0].clone(), "replay_missing", "replay/"));
    edit_replay(&bundle, &split, &ids[1], |r| {
        r.pop();
    });
    expect.push((ids[1].clone(), "frame_count_mismatch", "replay/"));
    edit_replay(&bundle, &split, &ids[2], |r| r[2].position[0] = f32::NAN);
    expect.push((ids[2].clone(), "pose_non_finite", "replay/"));
    edit_replay(&bundle, &split, &ids[3], |r| r[3].rotation = r[3].rotation.map(|q| q * 1.5));
    expect.push((ids[3].clone(), "quaternion_not_unit", "replay/"));
    edit_replay(&bundle, &split, &ids[4], |r| r[1].rgb = b"\x89PNG garbage".to_vec());
    expect.push((ids[4].clone(), "image_undecodable", "replay/"));
    edit_replay(&bundle, &split, &ids[5], |r| r[1].depth = encode_gray16(100, 100, &vec![1000; 100 * 100]));
    expect.push((ids[5].clone(), "image_size", "replay/"));
    // An empty navmesh in a scene of its own, and an unknown scene.
    let scene = episodes["episodes"][6]["scene_id"].as_str().unwrap().to_string();
    let scene_name = cofls_bundle::layout::scene_name(&scene);
    let empty = bundle.join("scenes/emptymesh");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::copy(bundle.join(format!("scenes/{scene_name}/semantic.json")), empty.join("semantic.json")).unwrap();
    std::fs::write(empty.join("navmesh.obj"), "# no faces\nv 0 0 0\n").unwrap();
    episodes["episodes"][6]["scene_id"] = Value::from("synth/emptymesh/emptymesh.glb");
    expect.push((ids[6].clone(), "navmesh_empty", "scenes/emptymesh/navmesh.obj"));
    episodes["episodes"][7]["scene_id"] = Value::from("synth/nowhere/nowhere.glb");
    expect.push((ids[7].clone(), "scene_unknown", "scenes/nowhere"));
    write_json_gz(&ep_path, &episodes).unwrap();

    // Whole-file breakages in splits of their own: malformed JSON and truncated gzip of the
    // episode file (their episodes cannot be listed: one file-level reject each), and a malformed
    // GT file (every episode of that split is rejected, naming it).
    copy_split(&bundle, &split, "badjson");
    write_gz_raw(&bundle.join("episodes/badjson.json.gz"), b"{\"episodes\": [ {oops");
    copy_split(&bundle, &split, "truncgz");
    let bytes = std::fs::read(&ep_path).unwrap();
    std::fs::write(bundle.join("episodes/truncgz.json.gz"), &bytes[..bytes.len() / 3]).unwrap();
    copy_split(&bundle, &split, "badgt");
    write_gz_raw(&bundle.join("episodes/badgt_gt.json.gz"), b"[1, 2,");

    let out = dir.join("out");
    // Broken on purpose far beyond what a build accepts by default: whole splits and scenes
    // are lost, and more episodes than the default reject fraction.
    let cfg = config("[pipeline]\nmax_reject_fraction = 1.0\n");
    let refused = try_build(&bundle, &out, &cfg, 2, false).unwrap_err().to_string();
    assert!(refused.contains("5 input files take out whole splits or scenes"), "{refused}");
    assert!(!out.exists(), "a build refused before it starts writes nothing");
    let report = try_build(&bundle, &out, &cfg, 2, true).unwrap();
    assert!(report.manifest_written);
    assert_eq!(report.losses.input_losses.len(), 5, "{:#?}", report.losses);
    let ctx = default_context(&cfg);
    let rejects: Vec<RejectRow> = read_table(&out, "rejects/ingest", &ctx);
    let built: Vec<EpisodeRow> = read_table(&out, "episodes", &ctx);
    for (id, reason, file) in &expect {
        let r = rejects
            .iter()
            .find(|r| r.split == split && r.episode_id.as_deref() == Some(id) && r.reason == *reason)
            .unwrap_or_else(|| panic!("episode {id}: no {reason} reject in {rejects:#?}"));
        assert!(r.file.as_deref().unwrap_or("").starts_with(file), "{reason}: file {:?}", r.file);
        assert!(!r.message.is_empty());
    }
    for (split_name, reason, file) in [
        ("badjson", "episodes_file_unreadable", "episodes/badjson.json.gz"),
        ("truncgz", "episodes_file_unreadable", "episodes/truncgz.json.gz"),
    ] {
        let r = rejects.iter().find(|r| r.split == split_name).unwrap_or_else(|| panic!("no reject for split {split_name}"));
        assert_eq!((r.reason.as_str(), r.file.as_deref(), r.episode_id.as_deref()), (reason, Some(file), None));
    }
    let bad_gt: Vec<&RejectRow> = rejects.iter().filter(|r| r.split == "badgt").collect();
    assert_eq!(bad_gt.len(), ids.len());
    assert!(bad_gt.iter().all(|r| r.reason == "gt_file_unreadable" && r.file.as_deref() == Some("episodes/badgt_gt.json.gz")));

    // Nothing is lost: every episode of the main split is built or rejected as a whole; frame-level
    // rejects keep their episode.
    let episode_level: BTreeSet<&str> =
        rejects.iter().filter(|r| r.split == split && r.frame_idx.is_none()).filter_map(|r| r.episode_id.as_deref()).collect();
    let built_ids: BTreeSet<&str> = built.iter().filter(|e| e.split == split).map(|e| e.episode_id.as_str()).collect();
    for id in &ids {
        assert!(built_ids.contains(id.as_str()) ^ episode_level.contains(id.as_str()), "episode {id} is lost or double-counted");
    }
    // Frame-level rejects: the episode is built without that frame.
    for (k, _) in [(2usize, ()), (3, ()), (4, ()), (5, ())] {
        let e = built.iter().find(|e| e.split == split && e.episode_id == ids[k]).unwrap();
        assert_eq!(e.num_frames_rejected, 1, "episode {}", ids[k]);
    }
    assert!(built_ids.len() >= ids.len() - 4);
    let _ = std::fs::remove_dir_all(&dir);
}

fn write_gz_raw(p: &Path, content: &[u8]) {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(content).unwrap();
    std::fs::write(p, enc.finish().unwrap()).unwrap();
}

#[test]
fn too_many_rejects_fail_the_build_and_keep_the_previous_manifest() {
    let dir = scratch("reject-limit");
    let bundle = dir.join("bundle");
    let opts = cofls_synth::SynthOptions { scenes: 1, episodes: 3, seed: 4, ..Default::default() };
    synth(&bundle, &opts);
    let out = dir.join("out");
    run_build(&bundle, &out, &config(""), 1);
    let before = std::fs::read(out.join("manifest.json")).unwrap();
    for e in std::fs::read_dir(bundle.join(format!("replay/{}", opts.split))).unwrap().flatten().take(2) {
        std::fs::remove_file(e.path()).unwrap();
    }
    let cfg = config("[pipeline]\nmax_reject_fraction = 0.5\n");
    let err = try_build(&bundle, &out, &cfg, 1, false).unwrap_err().to_string();
    assert!(err.contains("2 of 3 episodes (66.7 %)") && err.contains("max_reject_fraction = 0.5"), "{err}");
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), before);
    let _ = std::fs::remove_dir_all(&dir);
}
