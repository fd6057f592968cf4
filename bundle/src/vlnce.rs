//! VLN-CE episode files (`<split>.json.gz`) and ground-truth action files (`<split>_gt.json.gz`),
//! read exactly as released: ids may be ints (R2R-CE) or strings (RxR-CE) and are kept as
//! strings. Each episode entry keeps a canonical hash of its raw JSON so that editing one entry
//! invalidates only that episode's shard.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use cofls_manifests::{hash_json, Digest};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{BundleError, ReasonCode};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Goal {
    pub position: [f64; 3],
    #[serde(default)]
    pub radius: Option<f64>,
}

/// One VLN-CE episode, minus the token ids (which no stage uses).
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    pub episode_id: String,
    pub trajectory_id: String,
    pub scene_id: String,
    pub start_position: [f64; 3],
    /// Quaternion (x, y, z, w).
    pub start_rotation: [f64; 4],
    pub geodesic_distance: Option<f64>,
    pub goals: Vec<Goal>,
    pub instruction_text: String,
    /// RxR only: the id that joins to Landmark-RxR.
    pub instruction_id: Option<String>,
    pub language: Option<String>,
    pub reference_path: Vec<[f64; 3]>,
    /// Canonical hash of the raw JSON entry.
    pub entry_hash: Digest,
}

/// An entry that could not be read as an episode; `episode_id` is set when the id itself was.
#[derive(Debug, Clone, PartialEq)]
pub struct BadEntry {
    pub index: usize,
    pub episode_id: Option<String>,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFile {
    pub episodes: Vec<EpisodeRecord>,
    pub bad_entries: Vec<BadEntry>,
}

/// One ground-truth entry: the official actions and the locations logged after each forward step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GtEntry {
    pub actions: Vec<i64>,
    pub locations: Vec<[f64; 3]>,
    #[serde(default)]
    pub forward_steps: Option<i64>,
    #[serde(skip)]
    pub entry_hash: Digest,
}

/// Reads a whole gzip file, mapping truncation and corruption to `reason`.
pub fn read_gz(path: &Path, reason: ReasonCode) -> Result<Vec<u8>, BundleError> {
    let file = std::fs::File::open(path).map_err(|e| BundleError::new(reason, format!("cannot open ({e})"), path))?;
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(std::io::BufReader::new(file))
        .read_to_end(&mut out)
        .map_err(|e| BundleError::new(reason, format!("gzip stream is corrupt or truncated ({e})"), path))?;
    Ok(out)
}

fn parse_json(bytes: &[u8], path: &Path, reason: ReasonCode) -> Result<Value, BundleError> {
    serde_json::from_slice(bytes).map_err(|e| BundleError::new(reason, format!("malformed JSON ({e})"), path))
}

/// An id that is a JSON int or string, as a string.
pub fn id_string(v: &Value) -> Option<String> {
    match v {
        Value::String(s) => Some(s.clone()),
        Value::Number(n) if n.is_i64() || n.is_u64() => Some(n.to_string()),
        _ => None,
    }
}

pub fn read_episode_file(path: &Path) -> Result<EpisodeFile, BundleError> {
    let reason = ReasonCode::EpisodesFileUnreadable;
    let root = parse_json(&read_gz(path, reason)?, path, reason)?;
    parse_episode_file(&root).map_err(|m| BundleError::new(reason, m, path))
}

/// Parses the JSON of an episode file; `Err` only when the file as a whole is unusable.
pub fn parse_episode_file(root: &Value) -> Result<EpisodeFile, String> {
    let entries = root.get("episodes").and_then(Value::as_array).ok_or_else(|| "no \"episodes\" array at the top level".to_string())?;
    let mut episodes = Vec::with_capacity(entries.len());
    let mut bad_entries = Vec::new();
    for (index, entry) in entries.iter().enumerate() {
        match parse_episode(entry) {
            Ok(ep) => episodes.push(ep),
            Err(message) => bad_entries.push(BadEntry { index, episode_id: entry.get("episode_id").and_then(id_string), message }),
        }
    }
    Ok(EpisodeFile { episodes, bad_entries })
}

fn field<'a>(entry: &'a Value, name: &str) -> Result<&'a Value, String> {
    entry.get(name).ok_or_else(|| format!("missing field {name:?}"))
}

fn vec3(v: &Value, what: &str) -> Result<[f64; 3], String> {
    let a: [f64; 3] = serde_json::from_value(v.clone()).map_err(|_| format!("{what} is not 3 numbers"))?;
    Ok(a)
}

fn parse_episode(entry: &Value) -> Result<EpisodeRecord, String> {
    let episode_id = id_string(field(entry, "episode_id")?).ok_or("episode_id is neither an int nor a string")?;
    let trajectory_id = id_string(field(entry, "trajectory_id")?).ok_or("trajectory_id is neither an int nor a string")?;
    let scene_id = field(entry, "scene_id")?.as_str().ok_or("scene_id is not a string")?.to_string();
    let start_position = vec3(field(entry, "start_position")?, "start_position")?;
    let start_rotation: [f64; 4] =
        serde_json::from_value(field(entry, "start_rotation")?.clone()).map_err(|_| "start_rotation is not 4 numbers")?;
    let geodesic_distance = entry.get("info").and_then(|i| i.get("geodesic_distance")).and_then(Value::as_f64);
    let goals: Vec<Goal> = match entry.get("goals") {
        Some(g) => serde_json::from_value(g.clone()).map_err(|e| format!("goals: {e}"))?,
        None => Vec::new(),
    };
    let instruction = field(entry, "instruction")?;
    let instruction_text = field(instruction, "instruction_text")?.as_str().ok_or("instruction_text is not a string")?.to_string();
    let instruction_id = instruction.get("instruction_id").and_then(id_string);
    let language = instruction.get("language").and_then(Value::as_str).map(str::to_string);
    let reference_path = field(entry, "reference_path")?
        .as_array()
        .ok_or("reference_path is not a list")?
        .iter()
        .map(|p| vec3(p, "a reference_path point"))
        .collect::<Result<Vec<_>, _>>()?;
    if reference_path.is_empty() {
        return Err("reference_path is empty".into());
    }
    Ok(EpisodeRecord {
        episode_id,
        trajectory_id,
        scene_id,
        start_position,
        start_rotation,
        geodesic_distance,
        goals,
        instruction_text,
        instruction_id,
        language,
        reference_path,
        entry_hash: hash_json("vlnce-episode", entry),
    })
}

/// Ground truth by episode id: `Ok(entry)` or the reason the entry is unusable.
pub type GtFile = BTreeMap<String, Result<GtEntry, String>>;

pub fn read_gt_file(path: &Path) -> Result<GtFile, BundleError> {
    let reason = ReasonCode::GtFileUnreadable;
    let root = parse_json(&read_gz(path, reason)?, path, reason)?;
    let map = root.as_object().ok_or_else(|| BundleError::new(reason, "top level is not an object keyed by episode id", path))?;
    Ok(map
        .iter()
        .map(|(id, v)| {
            let entry = serde_json::from_value::<GtEntry>(v.clone())
                .map(|mut e| {
                    e.entry_hash = hash_json("vlnce-gt", v);
                    e
                })
                .map_err(|e| format!("malformed ground-truth entry ({e})"));
            (id.clone(), entry)
        })
        .collect())
}

/// Writes JSON as gzip (used by `cofls synth`); deterministic: no file name or mtime in the header.
pub fn write_json_gz(path: &Path, value: &Value) -> std::io::Result<()> {
    use std::io::Write;
    let json = serde_json::to_vec(value).map_err(std::io::Error::other)?;
    let mut enc = flate2::GzBuilder::new().mtime(0).write(Vec::new(), flate2::Compression::new(6));
    enc.write_all(&json)?;
    std::fs::write(path, enc.finish()?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn episode(id: Value) -> Value {
        json!({
            "episode_id": id, "trajectory_id": 4, "scene_id": "mp3d/abc/abc.glb",
            "start_position": [1.0, 0.0, 2.0], "start_rotation": [0, 0.6, 0, 0.8],
            "info": {"geodesic_distance": 3.5}, "goals": [{"position": [3.0, 0.0, 2.0], "radius": 3.0}],
            "instruction": {"instruction_text": "Go. ", "instruction_tokens": [1, 2]},
            "reference_path": [[1.0, 0.0, 2.0], [3.0, 0.0, 2.0]]
        })
    }

    #[test]
    fn int_and_string_ids_become_strings() {
        let root = json!({"episodes": [episode(json!(12)), episode(json!("rxr-7"))], "instruction_vocab": {}});
        let f = parse_episode_file(&root).unwrap();
        assert_eq!(f.episodes[0].episode_id, "12");
        assert_eq!(f.episodes[1].episode_id, "rxr-7");
        assert_eq!(f.episodes[0].trajectory_id, "4");
        assert!(f.bad_entries.is_empty());
        assert_ne!(f.episodes[0].entry_hash, f.episodes[1].entry_hash);
    }

    #[test]
    fn a_bad_entry_is_reported_with_its_id_and_the_rest_kept() {
        let mut bad = episode(json!(3));
        bad["reference_path"] = json!("nope");
        let root = json!({"episodes": [episode(json!(1)), bad]});
        let f = parse_episode_file(&root).unwrap();
        assert_eq!(f.episodes.len(), 1);
        assert_eq!(f.bad_entries[0].episode_id.as_deref(), Some("3"));
        assert!(f.bad_entries[0].message.contains("reference_path"));
        assert!(parse_episode_file(&json!({"nothing": 1})).is_err());
    }

    #[test]
    fn truncated_gzip_is_a_clear_error() {
        let dir = std::env::temp_dir().join(format!("cofls-vlnce-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.json.gz");
        write_json_gz(&path, &json!({"episodes": [episode(json!(1))]})).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(read_episode_file(&path).unwrap().episodes.len(), 1);
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_episode_file(&path).unwrap_err();
        assert_eq!(err.reason, ReasonCode::EpisodesFileUnreadable);
        assert!(err.to_string().ends_with("s.json.gz"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
