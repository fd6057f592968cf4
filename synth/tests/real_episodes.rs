//! Real-episode mode on the first R2R-CE val_unseen episodes (the subset in
//! tests/fixtures/real/val_unseen_subset): single-floor episodes are replayed through carved
//! scenes reproducing the GT locations, the others are reported with a reason.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use cofls_bundle::BundleLayout;
use cofls_synth::{write_bundle_from_episodes, FromEpisodesOptions, SynthError};
use common::{read_back, temp_dir};
use serde_json::Value;

fn fixture_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/real/val_unseen_subset")
}

fn opts(dir: PathBuf, limit: Option<usize>) -> FromEpisodesOptions {
    FromEpisodesOptions { episodes_dir: dir, split: "val_unseen".into(), limit, seed: 0 }
}

#[test]
fn serves_single_floor_episodes_and_reports_the_multi_floor_ones() {
    let out = temp_dir("real");
    let report = write_bundle_from_episodes(&out, &opts(fixture_dir(), None)).unwrap();
    // Trajectory 21 (episodes 4, 5, 6) climbs stairs in scan TbHJrupSAjP; trajectory 101
    // (episodes 19, 20) dips by 0.2 m, which is still one floor.
    let unserved: Vec<&str> = report.unserved.iter().map(|(id, _)| id.as_str()).collect();
    assert_eq!(unserved, ["4", "5", "6"]);
    assert!(report.unserved.iter().all(|(_, why)| why.contains("height") && why.contains("floor")), "{:?}", report.unserved);
    assert_eq!(report.episodes_written, 17);
    assert_eq!(report.scenes_written, 4, "zsNo4HB9uLZ, x8F5xyUWy9e, 2azQ1b91cZZ, QUCTc6BB5sX");

    let layout = BundleLayout::new(&out);
    let src = fixture_dir();
    for (copied, original) in [
        (layout.episodes("val_unseen"), src.join("r2r_ce/val_unseen.json.gz")),
        (layout.gt("val_unseen"), src.join("r2r_ce/val_unseen_gt.json.gz")),
        (layout.subinstructions(cofls_bundle::meta::Dataset::R2r, "val_unseen"), src.join("fgr2r/FGR2R_val_unseen.json")),
    ] {
        assert_eq!(std::fs::read(copied).unwrap(), std::fs::read(original).unwrap(), "copied byte-for-byte");
    }

    let back = read_back(&out, "val_unseen");
    assert_eq!(back.episodes.len(), 20, "the whole episode file is carried");
    let served: Vec<&str> = back.replayed.iter().map(|r| r.episode.episode_id.as_str()).collect();
    let expected: Vec<String> = (1..=20).filter(|k| ![4, 5, 6].contains(k)).map(|k| k.to_string()).collect();
    assert_eq!(served, expected);
    let mut frames = 0;
    for r in &back.replayed {
        let worst = common::check_replay(r, &back.meta, &back.navmeshes[&r.scene]);
        assert!(worst < 0.05, "episode {}: replay is {worst} m off the GT locations", r.episode.episode_id);
        frames += r.rows.len();
        for row in &r.rows {
            let sem = cofls_bundle::images::decode_gray16(&row.semantic, 224, 224).unwrap();
            let depth = cofls_bundle::images::decode_gray16(&row.depth, 224, 224).unwrap();
            assert!(sem.data.iter().all(|&s| s != 0), "every pixel sees an object");
            assert!(depth.data.iter().all(|&d| d > 0 && d <= 10_000), "every pixel has a depth");
        }
        // The scene floor is at the episode's height, so the agent stands on it.
        let sem = &back.semantics[&r.scene];
        let floor_y = sem.objects.iter().find(|o| o.category == "floor").unwrap().aabb.center[1];
        assert!((floor_y - r.episode.start_position[1]).abs() < 0.3);
        // Furniture exists beside the path and is seen.
        assert!(sem.objects.iter().any(|o| cofls_synth::ALLOWED_OBJECT_CATEGORIES.contains(&o.category.as_str())));
    }
    assert_eq!(frames, report.frames_written);
    let report_json: Value = serde_json::from_slice(&std::fs::read(out.join("synth_report.json")).unwrap()).unwrap();
    assert_eq!(report_json["unserved"][0]["episode_id"], "4");
    std::fs::remove_dir_all(out).unwrap();
}

fn read_json_gz(p: &Path) -> Value {
    serde_json::from_slice(&cofls_bundle::vlnce::read_gz(p, cofls_bundle::ReasonCode::EpisodesFileUnreadable).unwrap()).unwrap()
}

fn write_json_gz(p: &Path, v: &Value) {
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    cofls_bundle::vlnce::write_json_gz(p, v).unwrap();
}

/// A copy of the fixture where episode 13 (scan zsNo4HB9uLZ, like episode 1) is moved 3 m up
/// and episode 2 has lost its ground truth; only episodes 1, 2, 13 are kept.
fn altered_inputs(dir: &Path) {
    let src = fixture_dir();
    let mut eps = read_json_gz(&src.join("r2r_ce/val_unseen.json.gz"));
    let mut gt = read_json_gz(&src.join("r2r_ce/val_unseen_gt.json.gz"));
    let keep = ["1", "2", "13"];
    let list: Vec<Value> =
        eps["episodes"].as_array().unwrap().iter().filter(|e| keep.contains(&e["episode_id"].to_string().as_str())).cloned().collect();
    eps["episodes"] = Value::Array(list);
    let lift = |v: &mut Value| v[1] = Value::from(v[1].as_f64().unwrap() + 3.0);
    for e in eps["episodes"].as_array_mut().unwrap() {
        if e["episode_id"] == 13 {
            lift(&mut e["start_position"]);
            e["reference_path"].as_array_mut().unwrap().iter_mut().for_each(lift);
        }
    }
    gt["13"]["locations"].as_array_mut().unwrap().iter_mut().for_each(lift);
    gt.as_object_mut().unwrap().remove("2");
    write_json_gz(&dir.join("a/val_unseen.json.gz"), &eps);
    write_json_gz(&dir.join("b/c/val_unseen_gt.json.gz"), &gt);
    std::fs::copy(src.join("fgr2r/FGR2R_val_unseen.json"), dir.join("FGR2R_val_unseen.json")).unwrap();
}

#[test]
fn another_floor_of_a_carved_scan_and_missing_ground_truth_are_reported() {
    let inputs = temp_dir("real-altered-in");
    altered_inputs(&inputs);
    let out = temp_dir("real-altered-out");
    let report = write_bundle_from_episodes(&out, &opts(inputs.clone(), None)).unwrap();
    assert_eq!(report.episodes_written, 1);
    assert_eq!(report.unserved.len(), 2);
    assert_eq!(report.unserved[0].0, "2");
    assert!(report.unserved[0].1.contains("ground-truth"), "{}", report.unserved[0].1);
    assert_eq!(report.unserved[1].0, "13");
    assert!(report.unserved[1].1.contains("another floor"), "{}", report.unserved[1].1);
    // A limit counts served episodes only.
    let out2 = temp_dir("real-altered-out2");
    let limited = write_bundle_from_episodes(&out2, &opts(inputs.clone(), Some(1))).unwrap();
    assert_eq!((limited.episodes_written, limited.unserved.len()), (1, 0));
    for d in [inputs, out, out2] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn missing_and_duplicate_inputs_are_clear_errors() {
    let dir = temp_dir("real-missing");
    std::fs::create_dir_all(dir.join("x")).unwrap();
    let err = write_bundle_from_episodes(&temp_dir("real-missing-out"), &opts(dir.clone(), None)).unwrap_err();
    assert!(matches!(&err, SynthError::InputMissing { name, .. } if name == "val_unseen.json.gz"), "{err}");
    assert!(err.to_string().ends_with(&dir.display().to_string()));
    let src = fixture_dir();
    for sub in ["x", "y"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        std::fs::copy(src.join("r2r_ce/val_unseen.json.gz"), dir.join(sub).join("val_unseen.json.gz")).unwrap();
    }
    let err = write_bundle_from_episodes(&temp_dir("real-missing-out"), &opts(dir.clone(), None)).unwrap_err();
    assert!(matches!(&err, SynthError::InputAmbiguous { count: 2, .. }), "{err}");
    std::fs::remove_dir_all(dir).unwrap();
}
