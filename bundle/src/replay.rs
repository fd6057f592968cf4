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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::images::{encode_gray16, encode_rgb8};
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{BrotliLevel, Compression, GzipLevel, ZstdLevel};
    use parquet::file::properties::WriterProperties;

    fn rows() -> Vec<ReplayRow> {
        (0..3u32)
            .map(|i| ReplayRow {
                frame_idx: i,
                position: [i as f32, 0.0, -0.5 * i as f32],
                rotation: [0.0, (0.1 * i as f32).sin(), 0.0, (0.1 * i as f32).cos()],
                action: if i == 2 { 0 } else { 1 },
                rgb: encode_rgb8(4, 2, &[i as u8; 24]),
                depth: encode_gray16(4, 2, &[1000 + i as u16; 8]),
                semantic: encode_gray16(4, 2, &[7; 8]),
            })
            .collect()
    }

    /// Replay files written by other tools use other codecs (pyarrow and pandas default to
    /// snappy): every standard Parquet codec reads back to the same rows.
    #[test]
    fn every_standard_codec_reads() {
        let dir = std::env::temp_dir().join(format!("cofls-replay-codecs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let codecs = [
            ("uncompressed", Compression::UNCOMPRESSED),
            ("snappy", Compression::SNAPPY),
            ("gzip", Compression::GZIP(GzipLevel::default())),
            ("brotli", Compression::BROTLI(BrotliLevel::default())),
            ("lz4", Compression::LZ4),
            ("lz4_raw", Compression::LZ4_RAW),
            ("zstd", Compression::ZSTD(ZstdLevel::default())),
        ];
        let want = rows();
        let batch = replay_to_batch(&want).unwrap();
        for (name, codec) in codecs {
            let path = dir.join(format!("{name}.parquet"));
            let props = WriterProperties::builder().set_compression(codec).build();
            let mut writer = ArrowWriter::try_new(std::fs::File::create(&path).unwrap(), batch.schema(), Some(props)).unwrap();
            writer.write(&batch).unwrap();
            writer.close().unwrap();
            assert_eq!(read_replay(&path).unwrap_or_else(|e| panic!("{name}: {e}")), want, "{name}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn missing_and_truncated_files_are_named_errors() {
        let dir = std::env::temp_dir().join(format!("cofls-replay-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = read_replay(&dir.join("7.parquet")).unwrap_err();
        assert_eq!(missing.reason, ReasonCode::ReplayMissing);
        let bytes = encode_replay(&rows()).unwrap();
        let truncated = dir.join("8.parquet");
        std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
        let e = read_replay(&truncated).unwrap_err();
        assert_eq!(e.reason, ReasonCode::ReplayUnreadable);
        assert!(e.to_string().ends_with("8.parquet"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
