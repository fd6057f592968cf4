//! Checks shared by the integration tests: read a bundle back with the `cofls-bundle` readers
//! and verify what downstream stages rely on.
#![allow(clippy::unwrap_used, clippy::expect_used, dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cofls_bundle::images::{decode_gray16, decode_rgb8};
use cofls_bundle::navmesh::{read_navmesh, NavMesh};
use cofls_bundle::replay::read_replay;
use cofls_bundle::semantic::{read_semantics, SceneSemantics};
use cofls_bundle::vlnce::{read_episode_file, read_gt_file, EpisodeRecord, GtEntry};
use cofls_bundle::{BundleLayout, BundleMeta};
use cofls_schemas::ReplayRow;

/// A fresh temporary directory for one test (removed first if a previous run left it).
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cofls-synth-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

pub fn yaw_of(q: [f64; 4]) -> f64 {
    2.0 * q[1].atan2(q[3])
}

pub fn wrap(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * (a / t).round()
}

fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Whether (x, z) lies in a triangle of the mesh whose height there is within 0.5 m of `y`.
pub fn on_navmesh(mesh: &NavMesh, x: f64, y: f64, z: f64) -> bool {
    mesh.triangles.iter().any(|t| {
        let [a, b, c] = t.map(|k| mesh.vertices[k as usize].map(f64::from));
        let d = (b[2] - c[2]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[2] - c[2]);
        if d.abs() < 1e-12 {
            return false;
        }
        let l1 = ((b[2] - c[2]) * (x - c[0]) + (c[0] - b[0]) * (z - c[2])) / d;
        let l2 = ((c[2] - a[2]) * (x - c[0]) + (a[0] - c[0]) * (z - c[2])) / d;
        let l3 = 1.0 - l1 - l2;
        let eps = -1e-6;
        l1 >= eps && l2 >= eps && l3 >= eps && (l1 * a[1] + l2 * b[1] + l3 * c[1] - y).abs() <= 0.5
    })
}

/// One replayed episode, read back and checked.
pub struct Replayed {
    pub episode: EpisodeRecord,
    pub gt: GtEntry,
    pub rows: Vec<ReplayRow>,
    pub scene: String,
}

/// Everything a bundle holds, read with the bundle crate's readers.
pub struct ReadBack {
    pub meta: BundleMeta,
    pub episodes: Vec<EpisodeRecord>,
    pub gt: BTreeMap<String, GtEntry>,
    pub navmeshes: BTreeMap<String, NavMesh>,
    pub semantics: BTreeMap<String, SceneSemantics>,
    pub replayed: Vec<Replayed>,
}

pub fn read_back(dir: &Path, split: &str) -> ReadBack {
    let layout = BundleLayout::new(dir);
    let meta = layout.read_meta().unwrap();
    assert_eq!(layout.splits().unwrap(), vec![split.to_string()]);
    let file = read_episode_file(&layout.episodes(split)).unwrap();
    assert!(file.bad_entries.is_empty(), "{:?}", file.bad_entries);
    let gt: BTreeMap<String, GtEntry> = read_gt_file(&layout.gt(split)).unwrap().into_iter().map(|(k, v)| (k, v.unwrap())).collect();
    let mut navmeshes = BTreeMap::new();
    let mut semantics = BTreeMap::new();
    let mut replayed = Vec::new();
    for ep in &file.episodes {
        let scene = cofls_bundle::layout::scene_name(&ep.scene_id);
        if !layout.replay(split, &ep.episode_id).exists() {
            continue;
        }
        if !navmeshes.contains_key(&scene) {
            navmeshes.insert(scene.clone(), read_navmesh(&layout.navmesh(&scene)).unwrap());
            semantics.insert(scene.clone(), read_semantics(&layout.semantic(&scene)).unwrap());
        }
        let rows = read_replay(&layout.replay(split, &ep.episode_id)).unwrap();
        replayed.push(Replayed { episode: ep.clone(), gt: gt[&ep.episode_id].clone(), rows, scene });
    }
    ReadBack { meta, episodes: file.episodes, gt, navmeshes, semantics, replayed }
}

/// The checks every replay must pass: frame count, actions, poses replayed from the start pose
/// (turns by the bundle's turn angle, forward steps onto the logged locations), unit
/// quaternions, poses on the navmesh, images decodable at the bundle's sizes.
/// Returns the largest distance between a forward step's pose and its GT location.
pub fn check_replay(r: &Replayed, meta: &BundleMeta, mesh: &NavMesh) -> f64 {
    let actions = &r.gt.actions;
    assert_eq!(r.rows.len(), actions.len(), "episode {}: one frame per action", r.episode.episode_id);
    assert_eq!(*actions.last().unwrap(), 0);
    assert_eq!(actions.iter().filter(|&&a| a == 0).count(), 1, "exactly one STOP");
    assert_eq!(r.gt.locations.len(), actions.iter().filter(|&&a| a == 1).count() + 1);
    assert_eq!(r.gt.forward_steps, Some(r.gt.locations.len() as i64 - 1));
    assert!(dist3(r.gt.locations[0], r.episode.start_position) < 1e-9);
    let turn = meta.actions.turn_deg.to_radians();
    let mut pos = r.episode.start_position;
    let mut yaw = yaw_of(r.episode.start_rotation);
    let mut next = 1;
    let mut worst: f64 = 0.0;
    let (w, h) = (meta.sensor.rgb[0], meta.sensor.rgb[1]);
    for (t, row) in r.rows.iter().enumerate() {
        assert_eq!(row.frame_idx as usize, t);
        assert_eq!(i64::from(row.action), actions[t]);
        let p = row.position.map(f64::from);
        let q = row.rotation.map(f64::from);
        assert!(dist3(p, pos) < 1e-3, "episode {} frame {t}: pose {p:?} vs replayed {pos:?}", r.episode.episode_id);
        assert!((q.iter().map(|c| c * c).sum::<f64>() - 1.0).abs() < 1e-5);
        assert!(q[0].abs() < 1e-6 && q[2].abs() < 1e-6);
        assert!(wrap(yaw_of(q) - yaw).abs() < 1e-4, "episode {} frame {t}: yaw", r.episode.episode_id);
        assert!(on_navmesh(mesh, p[0], p[1], p[2]), "episode {} frame {t}: pose {p:?} is off the navmesh", r.episode.episode_id);
        assert!(decode_rgb8(&row.rgb, w, h).is_ok());
        assert!(decode_gray16(&row.depth, meta.sensor.depth[0], meta.sensor.depth[1]).is_ok());
        assert!(decode_gray16(&row.semantic, meta.sensor.depth[0], meta.sensor.depth[1]).is_ok());
        match actions[t] {
            1 => {
                pos = r.gt.locations[next];
                next += 1;
            }
            2 => yaw += turn,
            3 => yaw -= turn,
            _ => {}
        }
        if t + 1 < r.rows.len() && actions[t] == 1 {
            let after = r.rows[t + 1].position.map(f64::from);
            worst = worst.max(dist3(after, r.gt.locations[next - 1]));
        }
    }
    worst
}

/// Region ids whose AABB footprint contains (x, z).
/// The regions whose AABB holds (x, z) with `y` at most 0.1 m outside its height range.
pub fn regions_at(sem: &SceneSemantics, x: f64, y: f64, z: f64) -> Vec<u32> {
    sem.regions
        .iter()
        .filter(|r| r.aabb.contains_xz(x, z) && y >= r.aabb.min()[1] - 0.1 && y <= r.aabb.max()[1] + 0.1)
        .map(|r| r.id)
        .collect()
}
