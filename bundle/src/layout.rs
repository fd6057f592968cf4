//! Where each file of a bundle lives, and the listing of splits, scenes and replays.

use std::path::{Path, PathBuf};

use crate::error::{BundleError, ReasonCode};
use crate::meta::{BundleMeta, Dataset};

/// Paths of a bundle rooted at `root`. Pure path arithmetic plus directory listings.
#[derive(Debug, Clone)]
pub struct BundleLayout {
    pub root: PathBuf,
}

impl BundleLayout {
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    pub fn meta(&self) -> PathBuf {
        self.root.join("bundle.json")
    }
    pub fn episodes(&self, split: &str) -> PathBuf {
        self.root.join("episodes").join(format!("{split}.json.gz"))
    }
    pub fn gt(&self, split: &str) -> PathBuf {
        self.root.join("episodes").join(format!("{split}_gt.json.gz"))
    }
    pub fn subinstructions(&self, dataset: Dataset, split: &str) -> PathBuf {
        let name = match dataset {
            Dataset::R2r => format!("FGR2R_{split}.json"),
            Dataset::Rxr => format!("LandmarkRxR_{split}.json"),
        };
        self.root.join("subinstructions").join(name)
    }
    pub fn scene_dir(&self, scene: &str) -> PathBuf {
        self.root.join("scenes").join(scene)
    }
    pub fn navmesh(&self, scene: &str) -> PathBuf {
        self.scene_dir(scene).join("navmesh.obj")
    }
    pub fn semantic(&self, scene: &str) -> PathBuf {
        self.scene_dir(scene).join("semantic.json")
    }
    pub fn served(&self) -> PathBuf {
        self.root.join("served.json")
    }
    pub fn replay(&self, split: &str, episode_id: &str) -> PathBuf {
        self.root.join("replay").join(split).join(format!("{episode_id}.parquet"))
    }

    /// Reads and validates `bundle.json`.
    pub fn read_meta(&self) -> Result<BundleMeta, BundleError> {
        let path = self.meta();
        let bytes = std::fs::read(&path)
            .map_err(|e| BundleError::new(ReasonCode::BundleInvalid, format!("cannot read bundle.json ({e})"), &path))?;
        let meta: BundleMeta = serde_json::from_slice(&bytes)
            .map_err(|e| BundleError::new(ReasonCode::BundleInvalid, format!("malformed bundle.json ({e})"), &path))?;
        meta.validate().map_err(|m| BundleError::new(ReasonCode::BundleInvalid, m, &path))?;
        Ok(meta)
    }

    /// Splits present, sorted: every `episodes/<split>.json.gz` that is not a `_gt` file.
    pub fn splits(&self) -> std::io::Result<Vec<String>> {
        let mut splits: Vec<String> = list_names(&self.root.join("episodes"))?
            .into_iter()
            .filter_map(|n| n.strip_suffix(".json.gz").map(str::to_string))
            .filter(|n| !n.ends_with("_gt"))
            .collect();
        splits.sort();
        Ok(splits)
    }

    /// Every regular file under the bundle root, as sorted paths relative to the root with `/`
    /// separators (the input fingerprint's domain).
    pub fn all_files(&self) -> std::io::Result<Vec<String>> {
        let mut out = Vec::new();
        walk(&self.root, &self.root, &mut out)?;
        out.sort();
        Ok(out)
    }
}

/// The scene name of a VLN-CE `scene_id` such as `mp3d/s8pcmisQ38h/s8pcmisQ38h.glb`: the file
/// stem of its last component.
pub fn scene_name(scene_id: &str) -> String {
    let last = scene_id.rsplit('/').next().unwrap_or(scene_id);
    match last.split_once('.') {
        Some((stem, _)) if !stem.is_empty() => stem.to_string(),
        _ => last.to_string(),
    }
}

fn list_names(dir: &Path) -> std::io::Result<Vec<String>> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            names.push(entry.file_name().to_string_lossy().into_owned());
        }
    }
    names.sort();
    Ok(names)
}

fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> std::io::Result<()> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let path = entry.path();
        let ty = entry.file_type()?;
        if ty.is_dir() {
            walk(root, &path, out)?;
        } else if ty.is_file() {
            let rel = path.strip_prefix(root).unwrap_or(&path);
            let parts: Vec<String> = rel.components().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
            out.push(parts.join("/"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_names_from_scene_ids() {
        assert_eq!(scene_name("mp3d/s8pcmisQ38h/s8pcmisQ38h.glb"), "s8pcmisQ38h");
        assert_eq!(scene_name("synth_003"), "synth_003");
        assert_eq!(scene_name("data/scene_datasets/mp3d/zsNo4HB9uLZ/zsNo4HB9uLZ.glb"), "zsNo4HB9uLZ");
    }
}
