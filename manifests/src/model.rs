//! The manifest: the dataset's identity, written last and atomically as canonical JSON (keys
//! sorted, no timestamps, no absolute paths).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Name and version of the dataset format or the compiler.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NameVersion {
    pub name: String,
    pub version: String,
}

/// A file's size and BLAKE3.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileDigest {
    pub bytes: u64,
    pub blake3: String,
}

/// An output file of one (stage, shard).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputFile {
    /// Path relative to the output directory, `/`-separated.
    pub file: String,
    pub rows: u64,
    pub bytes: u64,
    pub blake3: String,
}

/// What one stage produced for one shard, and everything its key was made of, so staleness can
/// be explained without recomputing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageShardEntry {
    pub shard: u32,
    pub key: String,
    pub version: u32,
    pub config_hash: String,
    pub input_fingerprint: String,
    /// Keys of the upstream (stage, shard) outputs, in the stage's upstream order.
    pub upstream_keys: Vec<String>,
    /// Output files by table id (e.g. "frames", "rejects/ingest").
    pub files: BTreeMap<String, OutputFile>,
    /// Counters (rows by family, rejects by reason, ...) summed into the manifest's counts.
    pub counts: BTreeMap<String, u64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageEntry {
    pub version: u32,
    pub config_hash: String,
    pub upstream: Vec<String>,
    pub shards: Vec<StageShardEntry>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardInfo {
    pub index: u32,
    /// `<split>/<episode_id>` of the shard's episodes, in shard order.
    pub episodes: Vec<String>,
    pub input_fingerprint: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: NameVersion,
    pub compiler: NameVersion,
    /// The complete resolved configuration.
    pub config: Value,
    /// Raster geometry of every per-cell table.
    pub raster: Value,
    /// Per-file BLAKE3 of the bundle, by path relative to the bundle root.
    pub inputs: BTreeMap<String, FileDigest>,
    pub shards: Vec<ShardInfo>,
    pub stages: BTreeMap<String, StageEntry>,
    pub counts: Value,
}

impl Manifest {
    /// Canonical JSON text: sorted keys (via `Value`), two-space indent, trailing newline.
    pub fn to_canonical_json(&self) -> Result<String, serde_json::Error> {
        let value = serde_json::to_value(self)?;
        let mut s = serde_json::to_string_pretty(&value)?;
        s.push('\n');
        Ok(s)
    }

    pub fn from_json(text: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(text)
    }

    /// Every output file the manifest lists, sorted.
    pub fn files(&self) -> Vec<&OutputFile> {
        let mut files: Vec<&OutputFile> = self.stages.values().flat_map(|s| s.shards.iter().flat_map(|e| e.files.values())).collect();
        files.sort_by(|a, b| a.file.cmp(&b.file));
        files
    }

    pub fn entry(&self, stage: &str, shard: u32) -> Option<&StageShardEntry> {
        self.stages.get(stage)?.shards.iter().find(|e| e.shard == shard)
    }
}

/// Sums per-shard counters into a nested object: a key `a.b` lands at `counts[a][b]`.
pub fn aggregate_counts<'a>(entries: impl Iterator<Item = &'a StageShardEntry>) -> Value {
    let mut flat: BTreeMap<String, u64> = BTreeMap::new();
    for e in entries {
        for (k, v) in &e.counts {
            *flat.entry(k.clone()).or_default() += v;
        }
    }
    let mut root = serde_json::Map::new();
    for (k, v) in flat {
        match k.split_once('.') {
            Some((group, name)) => {
                let g = root.entry(group.to_string()).or_insert_with(|| Value::Object(serde_json::Map::new()));
                if let Value::Object(m) = g {
                    m.insert(name.to_string(), Value::from(v));
                }
            }
            None => {
                root.insert(k, Value::from(v));
            }
        }
    }
    Value::Object(root)
}
