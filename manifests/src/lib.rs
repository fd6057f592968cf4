//! The dataset's identity: canonical hashing, the manifest model, stage keys and staleness.

pub mod canonical;

pub use canonical::{hash_json, CanonicalHasher, Digest};
