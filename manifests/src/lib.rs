//! The dataset's identity: canonical hashing, the manifest model, stage keys and staleness.

pub mod canonical;
pub mod keys;
pub mod model;

pub use canonical::{hash_json, CanonicalHasher, Digest};
pub use keys::{config_hash, key_change, stage_key, Cause, KeyParts};
pub use model::{aggregate_counts, FileDigest, Manifest, NameVersion, OutputFile, ShardInfo, StageEntry, StageShardEntry};
