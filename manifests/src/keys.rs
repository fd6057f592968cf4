//! Stage keys and the explanation of staleness.
//!
//! key(stage, shard) = H(stage name, stage code version, canonical stage config, keys of the
//! upstream (stage, shard) outputs, fingerprint of the shard's inputs). Physical knobs (threads,
//! row-group size, compression level, progress) are never part of a key.

use std::fmt;

use serde_json::Value;

use crate::canonical::{CanonicalHasher, Digest};
use crate::model::StageShardEntry;

/// Canonical hash of a stage's resolved config.
pub fn config_hash(stage: &str, config: &Value) -> Digest {
    let mut h = CanonicalHasher::new("cofls/stage-config/v1");
    h.str(stage).json(config);
    h.finish()
}

pub fn stage_key(stage: &str, version: u32, config_hash: &Digest, upstream_keys: &[Digest], input_fingerprint: &Digest) -> Digest {
    let mut h = CanonicalHasher::new("cofls/stage-key/v1");
    h.str(stage).u64(u64::from(version)).digest(config_hash).list(upstream_keys.len());
    for k in upstream_keys {
        h.digest(k);
    }
    h.digest(input_fingerprint);
    h.finish()
}

/// Why a (stage, shard) output must be recomputed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Cause {
    /// No previous output (or its file is gone).
    Missing,
    /// The file exists but its size or hash differs from the record.
    Corrupt,
    /// The stage's code version changed.
    Code,
    /// The stage's resolved config changed.
    Config,
    /// The shard's input files changed.
    Input,
    /// An upstream stage's output for this shard changed.
    Upstream,
}

impl Cause {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Missing => "MISSING",
            Self::Corrupt => "CORRUPT",
            Self::Code => "CODE",
            Self::Config => "CONFIG",
            Self::Input => "INPUT",
            Self::Upstream => "UPSTREAM",
        }
    }
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What the key of a (stage, shard) is made of now.
pub struct KeyParts<'a> {
    pub version: u32,
    pub config_hash: &'a Digest,
    pub upstream_keys: &'a [Digest],
    pub input_fingerprint: &'a Digest,
}

/// The first reason, in the order CODE, CONFIG, INPUT, UPSTREAM, why a recorded entry's key
/// differs from the current one; `None` if the key matches.
pub fn key_change(prev: &StageShardEntry, now: &KeyParts<'_>, now_key: &Digest) -> Option<Cause> {
    if prev.key == now_key.to_hex() {
        return None;
    }
    if prev.version != now.version {
        return Some(Cause::Code);
    }
    if prev.config_hash != now.config_hash.to_hex() {
        return Some(Cause::Config);
    }
    if prev.input_fingerprint != now.input_fingerprint.to_hex() {
        return Some(Cause::Input);
    }
    Some(Cause::Upstream)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn every_part_of_a_key_matters() {
        let c = config_hash("field", &json!({"escape_speed": 1.0}));
        let f = Digest::of_bytes(b"inputs");
        let u = [Digest::of_bytes(b"up")];
        let base = stage_key("field", 1, &c, &u, &f);
        assert_ne!(base, stage_key("fields", 1, &c, &u, &f));
        assert_ne!(base, stage_key("field", 2, &c, &u, &f));
        assert_ne!(base, stage_key("field", 1, &config_hash("field", &json!({"escape_speed": 2.0})), &u, &f));
        assert_ne!(base, stage_key("field", 1, &c, &[], &f));
        assert_ne!(base, stage_key("field", 1, &c, &u, &Digest::of_bytes(b"other")));
        assert_eq!(base, stage_key("field", 1, &c, &u, &f));
    }

    #[test]
    fn causes_are_explained_in_order() {
        let c = config_hash("s", &json!({}));
        let f = Digest::of_bytes(b"f");
        let key = stage_key("s", 1, &c, &[], &f);
        let prev = StageShardEntry {
            shard: 0,
            key: key.to_hex(),
            version: 1,
            config_hash: c.to_hex(),
            input_fingerprint: f.to_hex(),
            upstream_keys: vec![],
            files: Default::default(),
            counts: Default::default(),
        };
        let parts = KeyParts { version: 1, config_hash: &c, upstream_keys: &[], input_fingerprint: &f };
        assert_eq!(key_change(&prev, &parts, &key), None);
        let c2 = config_hash("s", &json!({"x": 1}));
        let k2 = stage_key("s", 2, &c2, &[], &f);
        assert_eq!(key_change(&prev, &KeyParts { version: 2, config_hash: &c2, ..parts }, &k2), Some(Cause::Code));
        let k3 = stage_key("s", 1, &c2, &[], &f);
        assert_eq!(key_change(&prev, &KeyParts { config_hash: &c2, ..parts }, &k3), Some(Cause::Config));
        let up = [Digest::of_bytes(b"u")];
        let k4 = stage_key("s", 1, &c, &up, &f);
        assert_eq!(key_change(&prev, &KeyParts { upstream_keys: &up, ..parts }, &k4), Some(Cause::Upstream));
    }
}
