//! The BEV stage on a two-floor synthetic scene (written by cofls-synth): M_free of frames on
//! the lower floor, on the stair and on the upper floor checked cell by cell against a brute
//! force over the navmesh triangles (point in triangle, height there within the tolerance of
//! the agent's floor).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use cofls_bundle::images::decode_gray16;
use cofls_bundle::navmesh::{read_navmesh, NavMesh};
use cofls_bundle::replay::read_replay;
use cofls_bundle::BundleLayout;
use cofls_schemas::{mask_bits, FrameRow, RasterGeometry};
use cofls_stages::bev::{bev_frame, BevConfig, BevContext, BevScratch};
use cofls_stages::camera::Camera;
use cofls_stages::navindex::NavIndex;
use cofls_stages::pose::{yaw_from_quaternion, Pose};

fn frame_row(position: [f32; 3], rotation: [f32; 4]) -> FrameRow {
    FrameRow {
        episode_id: "e".into(),
        frame_idx: 0,
        split: "s".into(),
        scene: "x".into(),
        position,
        rotation,
        yaw_rad: yaw_from_quaternion(rotation.map(f64::from)) as f32,
        action: 1,
        sub_idx: 0,
        sub_count: 1,
        sub_text: String::new(),
        sub_is_last: true,
        subgoal: [0.0; 3],
        subpath: vec![],
        progress_m: 0.0,
        path_offset_m: 0.0,
        rgb_png: vec![],
        depth_png: vec![],
        semantic_png: vec![],
    }
}

/// How (x, z) relates to the navmesh at height `y` within `tol`: (inside some triangle within
/// the tolerance, inside some triangle outside it, within 1e-4 m of a triangle's edge).
fn brute_force(mesh: &NavMesh, x: f64, y: f64, z: f64, tol: f64) -> (bool, bool, bool) {
    let (mut within, mut beyond, mut edge) = (false, false, false);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|k| mesh.vertices[k as usize].map(f64::from));
        let d = (b[2] - c[2]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[2] - c[2]);
        if d.abs() < 1e-12 {
            continue;
        }
        let l1 = ((b[2] - c[2]) * (x - c[0]) + (c[0] - b[0]) * (z - c[2])) / d;
        let l2 = ((c[2] - a[2]) * (x - c[0]) + (a[0] - c[0]) * (z - c[2])) / d;
        let l3 = 1.0 - l1 - l2;
        let near = 1e-4 / d.abs().sqrt();
        if [l1, l2, l3].iter().all(|&l| l >= -near) && [l1, l2, l3].iter().any(|&l| l.abs() <= near) {
            edge = true;
        }
        if l1 >= 0.0 && l2 >= 0.0 && l3 >= 0.0 {
            let h = l1 * a[1] + l2 * b[1] + l3 * c[1];
            if (h - y).abs() <= tol {
                within = true;
            } else {
                beyond = true;
            }
        }
    }
    (within, beyond, edge)
}

#[test]
fn free_space_of_a_two_floor_scene_follows_the_height_rule_cell_by_cell() {
    let dir = std::env::temp_dir().join(format!("cofls-stages-two-floors-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = cofls_synth::SynthOptions { scenes: 1, episodes: 1, multi_floor_scenes: 1, seed: 3, ..Default::default() };
    cofls_synth::write_synthetic_bundle(&dir, &opts).unwrap();
    let layout = BundleLayout::new(&dir);
    let meta = layout.read_meta().unwrap();
    let mesh = read_navmesh(&layout.navmesh("synth_000")).unwrap();
    let nav = NavIndex::new(&mesh, 1.0);
    // Episode 1 of a two-floor scene climbs from the lower floor to the upper one.
    let rows = read_replay(&layout.replay("train", "1")).unwrap();
    let (y0, y1) = (f64::from(rows[0].position[1]), f64::from(rows[rows.len() - 1].position[1]));
    assert!(y0.abs() < 1e-6 && (y1 - 2.8).abs() < 1e-4, "climbs from {y0} to {y1}");
    let g = RasterGeometry::new(5.0, 0.1, meta.sensor.hfov_deg.to_radians(), 5.0).unwrap();
    let cfg = BevConfig::default();
    let tol = cfg.height_tolerance_m;
    let ctx = BevContext::new(g, Camera::depth_camera(&meta.sensor), cfg);
    let (mut on_stair, mut excluded_above, mut kept_sloped, mut checked) = (0, 0, 0, 0);
    // Every other frame (the brute force tests every triangle for every cell).
    for row in rows.iter().step_by(2) {
        let fr = frame_row(row.position, row.rotation);
        let depth = decode_gray16(&row.depth, meta.sensor.depth[0], meta.sensor.depth[1]).unwrap();
        let Ok(bev) = bev_frame(&fr, &depth.data, &nav, &ctx, &mut BevScratch::default()) else { continue };
        // As bev takes the pose from the frame.
        let pose = Pose { position: fr.position.map(f64::from), yaw_rad: f64::from(fr.yaw_rad) };
        let y = pose.position[1];
        let stair_frame = y > 0.3 && y < 2.5;
        on_stair += usize::from(stair_frame);
        for r in 0..g.rows {
            for c in 0..g.cols {
                let (xf, yl) = g.center(r, c);
                let w = pose.world_xz_from_ego([xf, yl]);
                let (within, beyond, edge) = brute_force(&mesh, w[0], y, w[1], tol);
                if edge {
                    continue;
                }
                let free = bev.mask[g.idx(r, c)] & mask_bits::FREE != 0;
                assert_eq!(free, within, "frame {} cell ({r},{c}) at world ({:.3}, {:.3}), agent y {y:.3}", row.frame_idx, w[0], w[1]);
                checked += 1;
                // A cell covered only by navmesh out of tolerance (the other floor, or the far
                // part of the stair) is excluded.
                excluded_above += usize::from(beyond && !within);
                // Cells kept at heights other than the agent's own (the stair seen from a
                // floor, or the floor seen from the stair).
                if within && !stair_frame {
                    let kept_off_floor = mesh.triangles.iter().any(|t| {
                        let v = t.map(|k| mesh.vertices[k as usize].map(f64::from));
                        v.iter().any(|p| (p[1] - y).abs() > 0.05 && (p[1] - y).abs() <= tol)
                            && brute_force(
                                &NavMesh { vertices: v.map(|p| p.map(|q| q as f32)).to_vec(), triangles: vec![[0, 1, 2]] },
                                w[0],
                                y,
                                w[1],
                                tol,
                            )
                            .0
                    });
                    kept_sloped += usize::from(kept_off_floor);
                }
            }
        }
    }
    assert!(on_stair >= 3, "{on_stair} frames on the stair");
    assert!(excluded_above > 1000, "{excluded_above} cells excluded by height");
    assert!(kept_sloped > 20, "{kept_sloped} stair cells kept within the tolerance");
    assert!(checked > 25_000);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_episode_climbing_the_stair_passes_ingests_pose_checks() {
    let dir = std::env::temp_dir().join(format!("cofls-stages-climb-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = cofls_synth::SynthOptions { scenes: 1, episodes: 1, multi_floor_scenes: 1, seed: 3, ..Default::default() };
    cofls_synth::write_synthetic_bundle(&dir, &opts).unwrap();
    let layout = BundleLayout::new(&dir);
    let meta = layout.read_meta().unwrap();
    let file = cofls_bundle::vlnce::read_episode_file(&layout.episodes("train")).unwrap();
    let gt = cofls_bundle::vlnce::read_gt_file(&layout.gt("train")).unwrap();
    let fg = cofls_bundle::subinstr::read_fgr2r(&layout.subinstructions(cofls_bundle::meta::Dataset::R2r, "train")).unwrap();
    let ep = &file.episodes[0];
    let entry = gt[&ep.episode_id].as_ref().unwrap();
    let heights: Vec<f64> = entry.locations.iter().map(|p| p[1]).collect();
    assert!(heights[0].abs() < 1e-6 && (heights[heights.len() - 1] - 2.8).abs() < 1e-4, "climbs the stair");
    let replay = read_replay(&layout.replay("train", &ep.episode_id)).unwrap();
    let src = cofls_stages::ingest::EpisodeSources {
        split: "train",
        scene: "synth_000",
        meta: &meta,
        episode: ep,
        gt: entry,
        annotation: fg[&ep.trajectory_id].as_ref().unwrap(),
        replay: &replay,
        files: cofls_stages::ingest::SourceFiles { gt: "gt", subinstructions: "fg", replay: "replay" },
    };
    let out = cofls_stages::ingest::ingest_episode(&src, &cofls_stages::ingest::IngestConfig::default());
    assert!(out.rejects.is_empty(), "{:?}", out.rejects);
    assert_eq!(out.frames.len(), replay.len());
    // The frames' heights are the replay's: they follow the stair.
    assert!(out.frames.iter().zip(&replay).all(|(f, r)| f.position == r.position));
    std::fs::remove_dir_all(&dir).unwrap();
}
