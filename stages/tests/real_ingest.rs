//! Pose reconstruction and sub-instruction alignment on real R2R-CE val_seen episodes, GT actions
//! and FG-R2R annotations (tests/fixtures/real, copied from the public releases).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use cofls_bundle::subinstr::{normalize_text, read_fgr2r};
use cofls_bundle::vlnce::{read_episode_file, read_gt_file};
use cofls_stages::ingest::{align_episode, reconstruct_poses, IngestConfig};
use cofls_stages::pose::{yaw_from_quaternion, Pose};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/real")
}

struct RealEpisode {
    id: String,
    reference_path: Vec<[f64; 3]>,
    actions: Vec<u8>,
    locations: Vec<[f64; 3]>,
    start: Pose,
    subs: Option<Vec<cofls_bundle::subinstr::SubInstruction>>,
}

fn load() -> Vec<RealEpisode> {
    let root = fixtures();
    let eps = read_episode_file(&root.join("r2r_ce/val_seen.json.gz")).unwrap();
    let gt = read_gt_file(&root.join("r2r_ce/val_seen_gt.json.gz")).unwrap();
    let fg = read_fgr2r(&root.join("fgr2r/FGR2R_val_seen.json")).unwrap();
    assert_eq!(eps.episodes.len(), 778);
    assert!(eps.bad_entries.is_empty());
    eps.episodes
        .iter()
        .map(|e| {
            let g = gt[&e.episode_id].as_ref().unwrap();
            let path = fg[&e.trajectory_id].as_ref().unwrap();
            let want = normalize_text(&e.instruction_text);
            let instr = path.instructions.iter().find(|i| normalize_text(&i.text) == want).unwrap();
            RealEpisode {
                id: e.episode_id.clone(),
                reference_path: e.reference_path.clone(),
                actions: g.actions.iter().map(|&a| a as u8).collect(),
                locations: g.locations.clone(),
                start: Pose { position: e.start_position, yaw_rad: yaw_from_quaternion(e.start_rotation) },
                subs: instr.subs.clone().ok(),
            }
        })
        .collect()
}

#[test]
fn reconstruction_reproduces_every_logged_location() {
    let mut blind_steps = 0usize;
    let mut blind_within = 0usize;
    for ep in load() {
        let rec = reconstruct_poses(ep.start, &ep.actions, &ep.locations, 0.25, 15f64.to_radians(), 0.05).unwrap();
        assert_eq!(rec.poses.len(), ep.actions.len());
        // The pose after the k-th forward step is the k-th logged location.
        let mut k = 0;
        for (t, &a) in ep.actions.iter().enumerate() {
            if a == 1 {
                k += 1;
                let after = if t + 1 < rec.poses.len() { rec.poses[t + 1].position } else { continue };
                let l = ep.locations[k];
                let d = ((after[0] - l[0]).powi(2) + (after[1] - l[1]).powi(2) + (after[2] - l[2]).powi(2)).sqrt();
                assert!(d <= 0.05, "episode {} step {t}: {d} m from the logged location", ep.id);
                // Independent check of the heading convention: a blind 0.25 m step along
                // (-sin yaw, -cos yaw) lands within 0.05 m of the logged location except where the
                // agent slid along a wall.
                let p = rec.poses[t];
                let f = p.forward_xz();
                let blind = [p.position[0] + 0.25 * f[0], p.position[2] + 0.25 * f[1]];
                blind_steps += 1;
                if (blind[0] - l[0]).hypot(blind[1] - l[2]) <= 0.05 {
                    blind_within += 1;
                }
            }
        }
    }
    // 24 of the 30,442 val_seen forward steps slide by more than 5 cm.
    assert_eq!(blind_steps, 30_442);
    assert!(blind_steps - blind_within <= 30, "{} slid steps", blind_steps - blind_within);
}

#[test]
fn every_frame_aligns_monotonically_from_first_to_last_sub_instruction() {
    let cfg = IngestConfig::default();
    let mut unannotated = Vec::new();
    let mut frames = 0usize;
    let mut subs_seen_complete = 0usize;
    for ep in load() {
        let Some(subs) = &ep.subs else {
            unannotated.push(ep.id.clone());
            continue;
        };
        let rec = reconstruct_poses(ep.start, &ep.actions, &ep.locations, 0.25, 15f64.to_radians(), 0.05).unwrap();
        let al = align_episode(&ep.reference_path, subs, &rec.poses, true, &cfg);
        assert_eq!(al.len(), ep.actions.len());
        frames += al.len();
        assert_eq!(al[0].sub_idx, 0, "episode {}", ep.id);
        assert_eq!(al[al.len() - 1].sub_idx, subs.len() - 1, "episode {}", ep.id);
        for w in al.windows(2) {
            assert!(w[1].sub_idx >= w[0].sub_idx, "episode {}: sub-instruction index decreased", ep.id);
            assert!(w[1].progress_m >= w[0].progress_m);
        }
        for a in &al {
            assert!(a.sub_idx < subs.len());
            // The remaining sub-path ends at the sub-goal viewpoint.
            let end = ep.reference_path[subs[a.sub_idx].end_vp];
            assert_eq!(*a.subpath.last().unwrap(), end);
        }
        let distinct: std::collections::BTreeSet<usize> = al.iter().map(|a| a.sub_idx).collect();
        if distinct.len() == subs.len() {
            subs_seen_complete += 1;
        }
    }
    // FG-R2R path 757 has a fourth instruction without chunks: its episode cannot be aligned and
    // is rejected by ingest (instruction chunks missing), which is the correct outcome.
    assert_eq!(unannotated.len(), 1, "{unannotated:?}");
    assert!(frames > 40_000);
    // Most episodes pass through every one of their sub-instructions.
    assert!(subs_seen_complete > 600, "{subs_seen_complete}");
}
