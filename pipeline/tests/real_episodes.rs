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
    // Every real episode of the file is accounted for: built, or rejected with a reason (the
    // unserved ones have no replay).
    for rec in &real.episodes {
        let built = served.contains(&rec.episode_id.as_str());
        let rejected = rejects.iter().any(|r| r.episode_id.as_deref() == Some(rec.episode_id.as_str()) && r.frame_idx.is_none());
        assert!(built ^ rejected, "episode {}", rec.episode_id);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
