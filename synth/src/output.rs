//! Writing the bundle: the output directory policy, `bundle.json`, scene files, replays
//! (rendered in parallel, collected in frame order) and `synth_report.json`.
//!
//! Output directory policy: a missing directory is created; an empty one is used; a non-empty
//! one is accepted only if it is an earlier synthetic bundle (it has `bundle.json` and
//! `synth_report.json` and nothing but bundle entries), whose entries are then removed before
//! writing, so no stale replay survives. Anything else is refused untouched.

use std::path::Path;

use cofls_bundle::images::{encode_gray16, encode_rgb8};
use cofls_bundle::replay::encode_replay;
use cofls_bundle::served::{ServedList, SplitServed, Unserved};
use cofls_bundle::{BundleLayout, BundleMeta};
use cofls_schemas::ReplayRow;
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::error::SynthError;
use crate::pose::Pose;
use crate::prepared::PreparedScene;
use crate::render::{self, Camera, RenderScene};
use crate::SynthReport;

/// Top-level entries of a bundle written by this crate.
const BUNDLE_ENTRIES: [&str; 7] = ["bundle.json", "synth_report.json", "served.json", "episodes", "subinstructions", "scenes", "replay"];

pub(crate) fn prepare_out_dir(dir: &Path) -> Result<(), SynthError> {
    if !dir.exists() {
        return std::fs::create_dir_all(dir).map_err(|e| SynthError::io("create the output directory", dir, e));
    }
    let entries = std::fs::read_dir(dir).map_err(|e| SynthError::io("list the output directory", dir, e))?;
    let mut names = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| SynthError::io("list the output directory", dir, e))?;
        names.push(entry.file_name().to_string_lossy().into_owned());
    }
    if names.is_empty() {
        return Ok(());
    }
    let refuse = |reason: String| Err(SynthError::OutputNotEmpty { reason, path: dir.to_path_buf() });
    if !(names.iter().any(|n| n == "bundle.json") && names.iter().any(|n| n == "synth_report.json")) {
        return refuse("no bundle.json and synth_report.json".into());
    }
    if let Some(other) = names.iter().find(|n| !BUNDLE_ENTRIES.contains(&n.as_str())) {
        return refuse(format!("it also holds {other:?}"));
    }
    for name in &names {
        let p = dir.join(name);
        let result = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        result.map_err(|e| SynthError::io("remove an earlier bundle entry", &p, e))?;
    }
    Ok(())
}

pub(crate) fn create_dir(path: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(path).map_err(|e| SynthError::io("create a directory", path, e))
}

pub(crate) fn write_bytes(path: &Path, bytes: &[u8]) -> Result<(), SynthError> {
    if let Some(parent) = path.parent() {
        create_dir(parent)?;
    }
    std::fs::write(path, bytes).map_err(|e| SynthError::io("write", path, e))
}

/// Pretty JSON with a final newline.
pub(crate) fn write_json(path: &Path, value: &impl serde::Serialize) -> Result<(), SynthError> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| SynthError::Encode {
        what: "JSON",
        message: e.to_string(),
        path: path.to_path_buf(),
    })?;
    bytes.push(b'\n');
    write_bytes(path, &bytes)
}

pub(crate) fn write_json_gz(path: &Path, value: &Value) -> Result<(), SynthError> {
    if let Some(parent) = path.parent() {
        create_dir(parent)?;
    }
    cofls_bundle::vlnce::write_json_gz(path, value).map_err(|e| SynthError::io("write gzip JSON", path, e))
}

pub(crate) fn write_meta(layout: &BundleLayout, meta: &BundleMeta) -> Result<(), SynthError> {
    write_json(&layout.meta(), meta)
}

/// `navmesh.obj` (as an unshared soup, like Habitat's export) and `semantic.json`.
pub(crate) fn write_scene(layout: &BundleLayout, ctx: &PreparedScene) -> Result<(), SynthError> {
    let scene = &ctx.scene;
    let mesh = ctx.walk.navmesh();
    let path = layout.navmesh(&scene.name);
    let mut obj = Vec::new();
    mesh.write_obj(&mut obj, true).map_err(|e| SynthError::io("format the navmesh", &path, e))?;
    write_bytes(&path, &obj)?;
    write_json(&layout.semantic(&scene.name), &scene.semantics())
}

/// Renders and writes one episode's replay; returns the frame count.
pub(crate) fn write_replay(
    layout: &BundleLayout,
    split: &str,
    episode_id: &str,
    scene: &RenderScene,
    poses: &[Pose],
    actions: &[u8],
    cam: &Camera,
) -> Result<usize, SynthError> {
    let path = layout.replay(split, episode_id);
    let rows: Vec<ReplayRow> = poses
        .par_iter()
        .zip(actions.par_iter())
        .enumerate()
        .map(|(t, (pose, &action))| {
            let frame = render::render(scene, pose, cam);
            let q = pose.rotation();
            ReplayRow {
                frame_idx: t as u32,
                position: pose.position.map(|c| c as f32),
                rotation: q.map(|c| c as f32),
                action,
                rgb: encode_rgb8(cam.width, cam.height, &frame.rgb),
                depth: encode_gray16(cam.width, cam.height, &frame.depth_mm),
                semantic: encode_gray16(cam.width, cam.height, &frame.semantic),
            }
        })
        .collect();
    let bytes = encode_replay(&rows).map_err(|e| SynthError::Encode {
        what: "the replay Parquet file",
        message: e.to_string(),
        path: path.clone(),
    })?;
    write_bytes(&path, &bytes)?;
    Ok(rows.len())
}

/// `served.json`: the episodes of `split` replayed in the bundle, and why the examined others
/// are not.
pub(crate) fn write_served(
    layout: &BundleLayout,
    split: &str,
    served: Vec<String>,
    unserved: &[(String, String)],
) -> Result<(), SynthError> {
    let unserved = unserved.iter().map(|(id, reason)| Unserved { episode_id: id.clone(), reason: reason.clone() }).collect();
    let list = ServedList::new(std::collections::BTreeMap::from([(split.to_string(), SplitServed { served, unserved })]));
    write_json(&layout.served(), &list)
}

pub(crate) fn write_report(out_dir: &Path, report: &SynthReport, extra: Value) -> Result<(), SynthError> {
    let unserved: Vec<Value> = report.unserved.iter().map(|(id, reason)| json!({"episode_id": id, "reason": reason})).collect();
    let value = json!({
        "episodes_written": report.episodes_written,
        "frames_written": report.frames_written,
        "scenes_written": report.scenes_written,
        "unserved": unserved,
        "generator": extra,
    });
    write_json(&out_dir.join("synth_report.json"), &value)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn output_dir_policy() {
        let root = std::env::temp_dir().join(format!("cofls-synth-outdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let fresh = root.join("fresh");
        prepare_out_dir(&fresh).unwrap();
        assert!(fresh.is_dir());
        std::fs::write(fresh.join("notes.txt"), "mine").unwrap();
        let err = prepare_out_dir(&fresh).unwrap_err();
        assert!(err.to_string().ends_with("fresh"), "{err}");
        assert!(fresh.join("notes.txt").exists(), "refused dirs are left alone");
        let old = root.join("old");
        std::fs::create_dir_all(old.join("replay/train")).unwrap();
        std::fs::write(old.join("bundle.json"), "{}").unwrap();
        std::fs::write(old.join("synth_report.json"), "{}").unwrap();
        std::fs::write(old.join("replay/train/9.parquet"), "x").unwrap();
        prepare_out_dir(&old).unwrap();
        assert_eq!(std::fs::read_dir(&old).unwrap().count(), 0);
        std::fs::remove_dir_all(&root).unwrap();
    }
}
