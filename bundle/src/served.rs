//! `served.json`: which episodes of the episode files a bundle actually replays, and why the
//! others are not replayed. Optional: a bundle without it serves every episode of its episode
//! files (a Habitat export replays them all). `cofls synth --episodes-from` writes it, since it
//! copies the real episode files unchanged but replays only the episodes it can carve scenes
//! for (and, with `--limit`, only the first few).
//!
//! ```json
//! {"format": "cofls-served/1",
//!  "splits": {"val_seen": {"served": ["6", "10"],
//!                          "unserved": [{"episode_id": "7", "reason": "..."}]}}}
//! ```
//! An episode of a split listed here that is in neither list was not examined (e.g. beyond
//! `--limit`). Ingest builds the served episodes only; the others are counted, not rejected.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BundleError, ReasonCode};

/// The format string of `served.json`.
pub const SERVED_FORMAT: &str = "cofls-served/1";

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unserved {
    pub episode_id: String,
    pub reason: String,
}

/// The episodes of one split.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitServed {
    /// Episode ids replayed in this bundle.
    pub served: Vec<String>,
    /// Episodes examined but not replayed, with the reason.
    pub unserved: Vec<Unserved>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServedList {
    pub format: String,
    pub splits: BTreeMap<String, SplitServed>,
}

impl ServedList {
    pub fn new(splits: BTreeMap<String, SplitServed>) -> Self {
        Self { format: SERVED_FORMAT.to_string(), splits }
    }

    /// Whether an episode of a split is replayed. A split the list does not mention is served
    /// whole.
    pub fn serves(&self, split: &str, episode_id: &str) -> bool {
        self.splits.get(split).is_none_or(|s| s.served.iter().any(|id| id == episode_id))
    }

    /// The served ids of each listed split, for lookups.
    pub fn served_sets(&self) -> BTreeMap<&str, BTreeSet<&str>> {
        self.splits.iter().map(|(k, s)| (k.as_str(), s.served.iter().map(String::as_str).collect())).collect()
    }

    /// The reason an episode is not served, if the list gives one.
    pub fn reason(&self, split: &str, episode_id: &str) -> Option<&str> {
        self.splits.get(split)?.unserved.iter().find(|u| u.episode_id == episode_id).map(|u| u.reason.as_str())
    }
}

/// Reads `served.json`; `Ok(None)` when the bundle has none (every episode is served).
pub fn read_served(path: &Path) -> Result<Option<ServedList>, BundleError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(BundleError::new(ReasonCode::BundleInvalid, format!("cannot read ({e})"), path)),
    };
    let list: ServedList = serde_json::from_slice(&bytes)
        .map_err(|e| BundleError::new(ReasonCode::BundleInvalid, format!("malformed served-episodes list ({e})"), path))?;
    if list.format != SERVED_FORMAT {
        return Err(BundleError::new(ReasonCode::BundleInvalid, format!("format is {:?}, expected {SERVED_FORMAT:?}", list.format), path));
    }
    Ok(Some(list))
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn served_lists_round_trip_and_answer_lookups() {
        let dir = std::env::temp_dir().join(format!("cofls-served-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("served.json");
        assert_eq!(read_served(&path).unwrap(), None);
        let split = SplitServed {
            served: vec!["6".into(), "10".into()],
            unserved: vec![Unserved { episode_id: "7".into(), reason: "two floors".into() }],
        };
        let list = ServedList::new(BTreeMap::from([("val_seen".to_string(), split)]));
        std::fs::write(&path, serde_json::to_vec(&list).unwrap()).unwrap();
        let back = read_served(&path).unwrap().unwrap();
        assert_eq!(back, list);
        assert!(back.serves("val_seen", "10") && !back.serves("val_seen", "7") && !back.serves("val_seen", "8"));
        assert!(back.serves("train", "7"), "an unlisted split is served whole");
        assert_eq!(back.reason("val_seen", "7"), Some("two floors"));
        assert_eq!(back.reason("val_seen", "8"), None);
        std::fs::write(&path, br#"{"format": "other/9", "splits": {}}"#).unwrap();
        let e = read_served(&path).unwrap_err();
        assert!(e.to_string().contains("expected \"cofls-served/1\"") && e.to_string().ends_with("served.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
