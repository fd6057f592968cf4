//! The default synthetic bundle, read back with the bundle crate's readers, and the
//! determinism and variant guarantees of `write_synthetic_bundle`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use cofls_bundle::images::decode_gray16;
use cofls_bundle::subinstr::{normalize_text, read_fgr2r, read_landmark_rxr};
use cofls_bundle::BundleLayout;
use cofls_synth::{write_synthetic_bundle, Dataset, SynthOptions, SynthReport, ALLOWED_OBJECT_CATEGORIES};
use common::{read_back, regions_at, temp_dir, ReadBack};

/// The default bundle is generated once and every check below runs on it; the directory is
/// removed afterwards (checks panic on failure, leaving it for inspection).
#[test]
fn default_bundle() {
    let dir = temp_dir("default");
    let report = write_synthetic_bundle(&dir, &SynthOptions::default()).unwrap();
    let back = read_back(&dir, "train");
    reads_back_and_replays_consistently(&dir, &report, &back);
    annotations_match_the_episodes(&dir, &back);
    shows_furniture_and_other_rooms(&back);
    floor_pixels_carry_the_floor_id_at_the_floor_depth(&back);
    std::fs::remove_dir_all(dir).unwrap();
}

/// Counts, metadata, replay consistency, start/goal rooms, navmesh soup, semantics.
fn reads_back_and_replays_consistently(dir: &Path, report: &SynthReport, back: &ReadBack) {
    assert_eq!((report.scenes_written, report.episodes_written), (3, 18));
    assert!(report.unserved.is_empty());
    assert!((700..=1440).contains(&report.frames_written), "{}", report.frames_written);
    assert_eq!(back.meta, cofls_bundle::BundleMeta::r2r_default(cofls_bundle::meta::Source::Synth));
    assert_eq!(back.episodes.len(), 18);
    assert_eq!(back.replayed.len(), 18);
    let frames: usize = back.replayed.iter().map(|r| r.rows.len()).sum();
    assert_eq!(frames, report.frames_written);
    for r in &back.replayed {
        let n = r.rows.len();
        assert!((40..=80).contains(&n), "episode {} has {n} frames", r.episode.episode_id);
        let mesh = &back.navmeshes[&r.scene];
        let worst = common::check_replay(r, &back.meta, mesh);
        assert!(worst < 1e-3);
        // No sliding in synthetic scenes: integrating the actions blindly from the start pose
        // (0.25 m along (-sin yaw, -cos yaw), 15 degree turns) reproduces every location.
        // Heights follow the floors and stairs: on the navmesh (checked above), never more than
        // one riser per step.
        let (mut p, mut yaw, mut k) = (r.episode.start_position, common::yaw_of(r.episode.start_rotation), 1);
        for &a in &r.gt.actions {
            match a {
                1 => {
                    p = [p[0] - 0.25 * yaw.sin(), p[1], p[2] - 0.25 * yaw.cos()];
                    let logged = r.gt.locations[k];
                    assert!((p[0] - logged[0]).abs() < 1e-6 && (p[2] - logged[2]).abs() < 1e-6, "location {k}: {p:?} vs {logged:?}");
                    assert!((logged[1] - r.gt.locations[k - 1][1]).abs() <= 0.2, "location {k} climbs more than a riser");
                    p[1] = logged[1];
                    k += 1;
                }
                2 => yaw += 15f64.to_radians(),
                3 => yaw -= 15f64.to_radians(),
                _ => {}
            }
        }
        let ep = &r.episode;
        assert_eq!(ep.scene_id, format!("synth/{0}/{0}.glb", r.scene));
        assert_eq!(ep.reference_path[0], ep.start_position);
        let goal = ep.goals[0].position;
        assert_eq!(*ep.reference_path.last().unwrap(), goal);
        assert_eq!(ep.goals[0].radius, Some(3.0));
        let end = *r.gt.locations.last().unwrap();
        assert!(((end[0] - goal[0]).powi(2) + (end[2] - goal[2]).powi(2)).sqrt() <= 0.5, "stops near the goal");
        let straight = ((goal[0] - ep.start_position[0]).powi(2) + (goal[2] - ep.start_position[2]).powi(2)).sqrt();
        assert!(ep.geodesic_distance.unwrap() >= straight - 1e-9);
        for w in ep.reference_path.windows(2) {
            let d = ((w[1][0] - w[0][0]).powi(2) + (w[1][2] - w[0][2]).powi(2)).sqrt();
            assert!(d > 1.0 && d < 3.0, "reference points about 2 m apart, got {d}");
        }
        let sem = &back.semantics[&r.scene];
        let s = ep.start_position;
        let (a, b) = (regions_at(sem, s[0], s[1], s[2]), regions_at(sem, goal[0], goal[1], goal[2]));
        assert_eq!((a.len(), b.len()), (1, 1), "start and goal each lie in one room");
        assert_ne!(a, b, "episode {}: start and goal in different rooms", ep.episode_id);
    }
    let layout = BundleLayout::new(dir);
    for scene in back.navmeshes.keys() {
        let obj = std::fs::read_to_string(layout.navmesh(scene)).unwrap();
        let (v, f) = (obj.lines().filter(|l| l.starts_with("v ")).count(), obj.lines().filter(|l| l.starts_with("f ")).count());
        assert_eq!(v, 3 * f, "written as an unshared triangle soup");
        let sem = &back.semantics[scene];
        for r in &sem.regions {
            for cat in ["floor", "wall", "ceiling"] {
                assert!(sem.objects.iter().any(|o| o.category == cat && o.region == Some(r.id)), "region {} has a {cat}", r.id);
            }
        }
        let furniture: BTreeSet<&str> =
            sem.objects.iter().map(|o| o.category.as_str()).filter(|c| !["floor", "wall", "ceiling", "stairs"].contains(c)).collect();
        assert!(furniture.iter().all(|c| ALLOWED_OBJECT_CATEGORIES.contains(c)), "{furniture:?}");
        let floors: BTreeSet<u64> = sem.regions.iter().map(|r| (r.aabb.min()[1] * 100.0).round() as u64).collect();
        assert!((3 * floors.len()..=6 * floors.len()).contains(&sem.regions.len()));
    }
    // The last scene has two floors 2.8 m apart; every other of its episodes climbs the stair
    // from the lower to the upper floor, step by step on the navmesh.
    let two_floor = back.semantics.keys().last().unwrap();
    let heights: BTreeSet<i64> = back.navmeshes[two_floor].vertices.iter().map(|v| (v[1] * 100.0).round() as i64).collect();
    assert!(heights.contains(&0) && heights.contains(&280) && heights.len() > 20, "{heights:?}");
    let climbs = back
        .replayed
        .iter()
        .filter(|r| &r.scene == two_floor && r.gt.locations[0][1].abs() < 1e-6 && (r.gt.locations.last().unwrap()[1] - 2.8).abs() < 1e-4)
        .count();
    assert!(climbs >= 2, "{climbs} episodes climb the stair");
    assert!(back.semantics.values().flat_map(|s| &s.regions).any(|r| r.category.contains('/')) || back.semantics.len() < 3);
    let report_json: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("synth_report.json")).unwrap()).unwrap();
    assert_eq!(report_json["frames_written"], report.frames_written);
}

/// FG-R2R paths, chunks and texts agree with the episodes; the vocabulary covers every token.
fn annotations_match_the_episodes(dir: &Path, back: &ReadBack) {
    let layout = BundleLayout::new(dir);
    let fg = read_fgr2r(&layout.subinstructions(Dataset::R2r, "train")).unwrap();
    let raw: serde_json::Value = serde_json::from_slice(&std::fs::read(layout.subinstructions(Dataset::R2r, "train")).unwrap()).unwrap();
    let raw_eps: serde_json::Value = {
        let bytes = cofls_bundle::vlnce::read_gz(&layout.episodes("train"), cofls_bundle::ReasonCode::EpisodesFileUnreadable).unwrap();
        serde_json::from_slice(&bytes).unwrap()
    };
    let vocab = &raw_eps["instruction_vocab"];
    let num_vocab = vocab["num_vocab"].as_u64().unwrap();
    assert_eq!(vocab["word_list"].as_array().unwrap().len() as u64, num_vocab);
    assert_eq!((vocab["PAD_INDEX"].as_u64(), vocab["UNK_INDEX"].as_u64()), (Some(0), Some(1)));
    let mut own_positions = BTreeSet::new();
    for (ep, raw_ep) in back.episodes.iter().zip(raw_eps["episodes"].as_array().unwrap()) {
        assert!(raw_ep["episode_id"].is_u64(), "R2R ids are ints");
        let tokens = raw_ep["instruction"]["instruction_tokens"].as_array().unwrap();
        assert_eq!(tokens.len(), 200);
        assert!(tokens.iter().all(|t| t.as_u64().unwrap() < num_vocab && t.as_u64().unwrap() != 1), "no unknown words");
        let path = fg[&ep.trajectory_id].as_ref().unwrap();
        assert_eq!(path.path_len, ep.reference_path.len());
        assert_eq!(path.instructions.len(), 3);
        assert!(ep.instruction_text.ends_with(". "));
        let matching: Vec<usize> =
            (0..3).filter(|&k| normalize_text(&path.instructions[k].text) == normalize_text(&ep.instruction_text)).collect();
        assert_eq!(matching.len(), 1, "exactly one instruction is the episode's");
        own_positions.insert(matching[0]);
        for instr in &path.instructions {
            let subs = instr.subs.as_ref().unwrap();
            assert!((2..=4).contains(&subs.len()), "{} sub-instructions", subs.len());
            assert_eq!(subs[0].start_vp, 0);
            assert_eq!(subs.last().unwrap().end_vp, path.path_len - 1);
            for w in subs.windows(2) {
                assert_eq!(w[0].end_vp, w[1].start_vp, "consecutive chunks share their boundary");
            }
            let joined: Vec<String> = subs.iter().map(|s| s.text.clone()).collect();
            assert_eq!(normalize_text(&instr.text).replace('.', ""), normalize_text(&joined.join(" ")));
        }
        let entry = raw
            .as_array()
            .unwrap()
            .iter()
            .find(|e| cofls_bundle::vlnce::id_string(&e["path_id"]).as_deref() == Some(ep.trajectory_id.as_str()))
            .unwrap();
        let new_instr = entry["new_instructions"].as_str().unwrap();
        assert!(new_instr.starts_with("[[['"), "Python str() style: {new_instr}");
        assert_eq!(entry["scan"].as_str().unwrap(), cofls_bundle::layout::scene_name(&ep.scene_id));
    }
    assert!(own_positions.len() > 1, "the episode's instruction is not always the first");
}

/// What downstream instruction expansion needs to see: allow-list furniture with >= 150
/// pixels, and other rooms than the agent's with >= 1000 pixels in many frames.
fn shows_furniture_and_other_rooms(back: &ReadBack) {
    let mut best_per_category: BTreeMap<String, u32> = BTreeMap::new();
    let (mut frames, mut frames_with_other_region) = (0usize, 0usize);
    for r in &back.replayed {
        let sem = &back.semantics[&r.scene];
        let by_id: BTreeMap<u32, &cofls_bundle::semantic::SemanticObject> = sem.objects.iter().map(|o| (o.id, o)).collect();
        for row in &r.rows {
            let img = decode_gray16(&row.semantic, 224, 224).unwrap();
            let mut counts: BTreeMap<u16, u32> = BTreeMap::new();
            for &s in &img.data {
                *counts.entry(s).or_default() += 1;
            }
            assert!(!counts.contains_key(&0), "every pixel sees an object");
            let here = regions_at(sem, f64::from(row.position[0]), f64::from(row.position[1]), f64::from(row.position[2]));
            let mut other = 0;
            for (&id, &n) in &counts {
                let o = by_id[&u32::from(id)];
                if ALLOWED_OBJECT_CATEGORIES.contains(&o.category.as_str()) {
                    let best = best_per_category.entry(o.category.clone()).or_default();
                    *best = (*best).max(n);
                }
                if o.region.is_some_and(|reg| !here.contains(&reg)) {
                    other += n;
                }
            }
            frames += 1;
            frames_with_other_region += usize::from(other >= 1000);
        }
    }
    let visible: Vec<&String> = best_per_category.iter().filter(|(_, &n)| n >= 150).map(|(c, _)| c).collect();
    assert!(visible.len() >= 10, "categories seen with >= 150 pixels: {visible:?}");
    let share = frames_with_other_region as f64 / frames as f64;
    assert!(share >= 0.4, "only {frames_with_other_region} of {frames} frames show another room with >= 1000 pixels");
}

/// Where the bottom-centre pixel's depth is the floor's, its id is the floor of the room
/// under the hit point.
fn floor_pixels_carry_the_floor_id_at_the_floor_depth(back: &ReadBack) {
    let (w, h) = (224.0f64, 224.0f64);
    let f = (w / 2.0) / (45f64.to_radians()).tan();
    // Bottom-centre pixel (u = 112, v = 223).
    let (a, b) = ((112.0 + 0.5 - w / 2.0) / f, -(223.0 + 0.5 - h / 2.0) / f);
    let (mut checked, mut frames) = (0, 0);
    for r in &back.replayed {
        let sem = &back.semantics[&r.scene];
        for row in &r.rows {
            frames += 1;
            let p = row.position.map(f64::from);
            let yaw = common::yaw_of(row.rotation.map(f64::from));
            let t = 1.25 / -b;
            let hit = [p[0] + t * (-yaw.sin() + a * yaw.cos()), p[2] + t * (-yaw.cos() - a * yaw.sin())];
            let depth = decode_gray16(&row.depth, 224, 224).unwrap().get(112, 223);
            if depth != (t * 1000.0).round() as u16 {
                continue;
            }
            let id = u32::from(decode_gray16(&row.semantic, 224, 224).unwrap().get(112, 223));
            let floors: Vec<u32> = regions_at(sem, hit[0], p[1], hit[1])
                .iter()
                .flat_map(|&reg| sem.objects.iter().filter(move |o| o.category == "floor" && o.region == Some(reg)).map(|o| o.id))
                .collect();
            assert!(floors.contains(&id), "pixel sees object {id}, floors there are {floors:?}");
            checked += 1;
        }
    }
    assert!(checked * 2 >= frames, "the floor is visible below the camera in most frames ({checked} of {frames})");
}

fn small(seed: u64, dataset: Dataset) -> SynthOptions {
    SynthOptions { scenes: 2, episodes: 3, seed, split: "val".into(), dataset, image_size: 64, room_scale: 1.0, multi_floor_scenes: 0 }
}

fn files_of(dir: &std::path::Path) -> BTreeMap<String, Vec<u8>> {
    BundleLayout::new(dir).all_files().unwrap().into_iter().map(|f| (f.clone(), std::fs::read(dir.join(&f)).unwrap())).collect()
}

#[test]
fn same_seed_gives_identical_bytes_on_any_thread_count_and_other_seeds_differ() {
    let (a, b, c) = (temp_dir("det-a"), temp_dir("det-b"), temp_dir("det-c"));
    write_synthetic_bundle(&a, &small(5, Dataset::R2r)).unwrap();
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    one_thread.install(|| write_synthetic_bundle(&b, &small(5, Dataset::R2r))).unwrap();
    write_synthetic_bundle(&c, &small(6, Dataset::R2r)).unwrap();
    let (fa, fb, fc) = (files_of(&a), files_of(&b), files_of(&c));
    assert!(fa.len() >= 10);
    assert_eq!(fa.keys().collect::<Vec<_>>(), fb.keys().collect::<Vec<_>>());
    for (name, bytes) in &fa {
        assert!(bytes == &fb[name], "{name} differs between runs");
    }
    for name in ["episodes/val.json.gz", "scenes/synth_000/navmesh.obj", "scenes/synth_000/semantic.json", "replay/val/1.parquet"] {
        assert_ne!(fa[name], fc[name], "{name} is the same for another seed");
    }
    // Rewriting into an earlier synthetic bundle replaces it.
    write_synthetic_bundle(&a, &small(5, Dataset::R2r)).unwrap();
    assert_eq!(files_of(&a), fa);
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}

#[test]
fn rxr_variant_has_string_ids_30_degree_turns_and_landmark_annotations() {
    let dir = temp_dir("rxr");
    let report = write_synthetic_bundle(&dir, &small(2, Dataset::Rxr)).unwrap();
    assert_eq!(report.episodes_written, 3);
    let back = read_back(&dir, "val");
    assert_eq!(back.meta.dataset, Dataset::Rxr);
    assert_eq!(back.meta.actions.turn_deg, 30.0);
    assert_eq!(back.meta.sensor.rgb, [64, 64]);
    let layout = BundleLayout::new(&dir);
    let landmark = read_landmark_rxr(&layout.subinstructions(Dataset::Rxr, "val")).unwrap();
    let raw_eps: serde_json::Value = serde_json::from_slice(
        &cofls_bundle::vlnce::read_gz(&layout.episodes("val"), cofls_bundle::ReasonCode::EpisodesFileUnreadable).unwrap(),
    )
    .unwrap();
    for (r, raw) in back.replayed.iter().zip(raw_eps["episodes"].as_array().unwrap()) {
        assert!(raw["episode_id"].is_string());
        common::check_replay(r, &back.meta, &back.navmeshes[&r.scene]);
        let ep = &r.episode;
        assert_eq!(ep.language.as_deref(), Some("en-US"));
        let ann = landmark[ep.instruction_id.as_ref().unwrap()].as_ref().unwrap();
        assert_eq!(ann.path_len, ep.reference_path.len());
        assert_eq!(normalize_text(&ann.instructions[0].text), normalize_text(&ep.instruction_text));
        let subs = ann.instructions[0].subs.as_ref().unwrap();
        assert_eq!((subs[0].start_vp, subs.last().unwrap().end_vp), (0, ann.path_len - 1));
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_foreign_non_empty_directory_is_refused_and_left_alone() {
    let dir = temp_dir("foreign");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("thesis.tex"), "keep me").unwrap();
    let err = write_synthetic_bundle(&dir, &small(1, Dataset::R2r)).unwrap_err();
    assert!(matches!(err, cofls_synth::SynthError::OutputNotEmpty { .. }), "{err}");
    assert!(err.to_string().ends_with(&dir.display().to_string()), "the path comes last: {err}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    let bad = SynthOptions { scenes: 0, ..small(1, Dataset::R2r) };
    assert!(matches!(write_synthetic_bundle(&temp_dir("none"), &bad), Err(cofls_synth::SynthError::Options(_))));
    std::fs::remove_dir_all(dir).unwrap();
}
