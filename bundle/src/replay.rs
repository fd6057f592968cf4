//! Per-episode replay files `replay/<split>/<episode_id>.parquet`: one row per replayed frame, in
//! order, with pose, the official action taken after the frame and PNG-encoded observations.

use std::path::Path;

use cofls_schemas::parquet_io::{decode_parquet, encode_parquet, WriteOptions};
use cofls_schemas::{replay_from_batch, replay_to_batch, ReplayRow};

use crate::error::{BundleError, ReasonCode};

pub fn read_replay(path: &Path) -> Result<Vec<ReplayRow>, BundleError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(BundleError::new(ReasonCode::ReplayMissing, "no replay file for this episode", path))
        }
        Err(e) => return Err(BundleError::new(ReasonCode::ReplayUnreadable, format!("cannot read ({e})"), path)),
    };
    let batch = decode_parquet(bytes)
        .map_err(|e| BundleError::new(ReasonCode::ReplayUnreadable, format!("not a readable Parquet file ({e})"), path))?;
    replay_from_batch(&batch).map_err(|e| BundleError::new(ReasonCode::ReplayUnreadable, format!("replay columns are wrong ({e})"), path))
}

/// Encodes a replay file (for `cofls synth` and test corpora).
pub fn encode_replay(rows: &[ReplayRow]) -> Result<Vec<u8>, cofls_schemas::SchemaError> {
    let batch = replay_to_batch(rows)?;
    encode_parquet(&batch, &cofls_schemas::created_by(), WriteOptions { row_group_rows: 64, zstd_level: 1 })
}
