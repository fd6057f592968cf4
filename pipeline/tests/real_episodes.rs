//! Real R2R-CE val_unseen episodes (a 20-episode subset in tests/fixtures/real) replayed through
//! carved synthetic scenes by `cofls synth --episodes-from`, then built: the frames table holds
//! exactly len(actions) frames per served episode and the real instruction texts.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use cofls_bundle::subinstr::read_fgr2r;
use cofls_bundle::vlnce::{read_episode_file, read_gt_file};
use cofls_schemas::{EpisodeRow, FrameRow, RejectRow};
use common::*;

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/real/val_unseen_subset")
}

#[test]
fn served_real_episodes_build_with_every_frame_and_their_real_texts() {
    let dir = scratch("real-episodes");
    let bundle = dir.join("bundle");
    let opts = cofls_synth::FromEpisodesOptions { episodes_dir: fixtures(), split: "val_unseen".into(), limit: Some(12), seed: 0 };
    let report = cofls_synth::write_bundle_from_episodes(&bundle, &opts).unwrap();
    assert!(report.episodes_written >= 10, "{report:?}");
    // The bundle carries the real files unchanged.
    for (rel, src) in [
        ("episodes/val_unseen.json.gz", "r2r_ce/val_unseen.json.gz"),
        ("episodes/val_unseen_gt.json.gz", "r2r_ce/val_unseen_gt.json.gz"),
        ("subinstructions/FGR2R_val_unseen.json", "fgr2r/FGR2R_val_unseen.json"),
    ] {
        assert_eq!(std::fs::read(bundle.join(rel)).unwrap(), std::fs::read(fixtures().join(src)).unwrap(), "{rel}");
    }

    let out = dir.join("out");
    let cfg = config("");
    run_build(&bundle, &out, &cfg, 2);
    let ctx = default_context(&cfg);
    let episodes: Vec<EpisodeRow> = read_table(&out, "episodes", &ctx);
    let frames: Vec<FrameRow> = read_table(&out, "frames", &ctx);
    let rejects: Vec<RejectRow> = read_table(&out, "rejects/ingest", &ctx);

    let real = read_episode_file(&fixtures().join("r2r_ce/val_unseen.json.gz")).unwrap();
    let gt = read_gt_file(&fixtures().join("r2r_ce/val_unseen_gt.json.gz")).unwrap();
    let fg = read_fgr2r(&fixtures().join("fgr2r/FGR2R_val_unseen.json")).unwrap();
    let served: Vec<&str> = episodes.iter().map(|e| e.episode_id.as_str()).collect();
    assert_eq!(served.len(), report.episodes_written, "every served episode is built");
    let mut per_episode: BTreeMap<&str, Vec<&FrameRow>> = BTreeMap::new();
    for f in &frames {
        per_episode.entry(f.episode_id.as_str()).or_default().push(f);
    }
    for e in &episodes {
        let rec = real.episodes.iter().find(|r| r.episode_id == e.episode_id).unwrap();
        let actions = &gt[&e.episode_id].as_ref().unwrap().actions;
        let fr = &per_episode[e.episode_id.as_str()];
        assert_eq!(fr.len(), actions.len(), "episode {}: one frame per GT action", e.episode_id);
        assert_eq!(e.num_frames_rejected, 0);
        assert_eq!(e.instruction_text, rec.instruction_text, "the real instruction text");
        for (t, f) in fr.iter().enumerate() {
            assert_eq!(f.frame_idx as usize, t);
            assert_eq!(i64::from(f.action), actions[t]);
        }
        // Frame sub-instruction texts are the real FG-R2R sub-instructions of that instruction.
        let path = fg[&rec.trajectory_id].as_ref().unwrap();
        let instr = path.instructions.iter().find(|i| i.text == rec.instruction_text).unwrap();
        let subs: Vec<String> = instr.subs.as_ref().unwrap().iter().map(|s| s.text.clone()).collect();
        assert_eq!(e.sub_texts, subs);
        assert!(fr.iter().all(|f| subs.contains(&f.sub_text)));
        assert_eq!(fr[0].sub_idx, 0);
        assert_eq!(usize::from(fr[fr.len() - 1].sub_idx), subs.len() - 1);
    }
    // Every real episode of the file is accounted for: built, or not served by the bundle (its
    // served.json lists the served ones); none is a reject.
    let list = cofls_bundle::served::read_served(&bundle.join("served.json")).unwrap().unwrap();
    for rec in &real.episodes {
        let built = served.contains(&rec.episode_id.as_str());
        assert_eq!(built, list.serves("val_unseen", &rec.episode_id), "episode {}", rec.episode_id);
    }
    assert!(rejects.iter().all(|r| r.episode_id.is_none() || served.contains(&r.episode_id.as_deref().unwrap_or(""))));
    let m = cofls_pipeline::manifest::read_manifest(&cofls_pipeline::store::OutputLayout::new(&out)).unwrap();
    assert_eq!(m.counts["episodes_not_served"].as_u64(), Some((real.episodes.len() - served.len()) as u64));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A `--limit 5` bundle of real episodes builds exactly its 5 served episodes, in as few shards
/// as they need (not one shard per episode of the real file).
#[test]
fn a_limited_real_bundle_builds_only_its_served_episodes() {
    let dir = scratch("real-limit");
    let bundle = dir.join("bundle");
    let opts = cofls_synth::FromEpisodesOptions { episodes_dir: fixtures(), split: "val_unseen".into(), limit: Some(5), seed: 0 };
    let report = cofls_synth::write_bundle_from_episodes(&bundle, &opts).unwrap();
    assert_eq!(report.episodes_written, 5, "{report:?}");
    let out = dir.join("out");
    let cfg = config("");
    let build = run_build(&bundle, &out, &cfg, 2);
    let per_shard = cfg.get().pipeline.episodes_per_shard;
    assert!(build.shards as usize <= 5usize.div_ceil(per_shard), "{} shards", build.shards);
    let episodes: Vec<EpisodeRow> = read_table(&out, "episodes", &default_context(&cfg));
    assert_eq!(episodes.len(), 5);
    let real = read_episode_file(&fixtures().join("r2r_ce/val_unseen.json.gz")).unwrap();
    assert_eq!(build.losses.episodes_not_served as usize, real.episodes.len() - 5);
    assert_eq!(build.losses.episodes_rejected, 0, "unserved episodes are not rejects");
    let data_files = cofls_pipeline::build::list_files(&out.join("data")).len();
    let tables: usize = cofls_pipeline::registry::STAGES.iter().map(|s| s.tables.len()).sum();
    assert_eq!(data_files, tables * build.shards as usize, "one file per table and shard");
    let _ = std::fs::remove_dir_all(&dir);
}
