//! Deterministic Parquet encoding of record batches: zstd, a fixed row-group size, statistics on,
//! `created_by` pinned to the format (never the library version), no timestamps. The same batch
//! and options give the same bytes on every run and machine.

use std::collections::HashMap;

use arrow_array::RecordBatch;
use arrow_schema::DataType;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterVersion};
use parquet::schema::types::ColumnPath;

use crate::SchemaError;

/// Physical write options. These never change the data a reader sees, only the file bytes, and
/// are kept out of stage keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WriteOptions {
    pub row_group_rows: usize,
    pub zstd_level: i32,
}

/// Encodes one batch as a complete Parquet file in memory. The batch's schema metadata is also
/// written as Parquet key-value metadata (with the zstd level, which readers cannot recover).
pub fn encode_parquet(batch: &RecordBatch, created_by: &str, opts: WriteOptions) -> Result<Vec<u8>, SchemaError> {
    write_parquet_chunks(batch, std::iter::empty(), created_by, opts, Vec::new())
}

/// A table given as consecutive chunks of rows, `first` then `rest` (all with `first`'s
/// schema), written as one Parquet file into any sink (a file: the encoded bytes are not held in
/// memory either). Only the chunk being encoded is held as Arrow arrays;
/// row groups still hold `row_group_rows` rows. The bytes depend on the chunking, which callers
/// keep fixed.
pub fn write_parquet_chunks<W: std::io::Write + Send>(
    first: &RecordBatch,
    rest: impl Iterator<Item = Result<RecordBatch, SchemaError>>,
    created_by: &str,
    opts: WriteOptions,
    sink: W,
) -> Result<W, SchemaError> {
    let props = writer_properties(first, created_by, opts)?;
    let mut writer = ArrowWriter::try_new(sink, first.schema(), Some(props)).map_err(|e| SchemaError::Parquet(e.to_string()))?;
    writer.write(first).map_err(|e| SchemaError::Parquet(e.to_string()))?;
    for chunk in rest {
        writer.write(&chunk?).map_err(|e| SchemaError::Parquet(e.to_string()))?;
    }
    writer.into_inner().map_err(|e| SchemaError::Parquet(e.to_string()))
}

fn writer_properties(batch: &RecordBatch, created_by: &str, opts: WriteOptions) -> Result<WriterProperties, SchemaError> {
    let level = ZstdLevel::try_new(opts.zstd_level).map_err(|e| SchemaError::Parquet(e.to_string()))?;
    let mut kv: Vec<(String, String)> = batch.schema().metadata().iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    kv.push(("cofls.zstd_level".to_string(), opts.zstd_level.to_string()));
    kv.sort();
    let mut props = WriterProperties::builder()
        .set_writer_version(WriterVersion::PARQUET_1_0)
        .set_compression(Compression::ZSTD(level))
        // Dictionaries only pay off for repeated strings, which zstd compresses anyway; on the
        // float rasters they are built and then abandoned.
        .set_dictionary_enabled(false)
        .set_max_row_group_row_count(Some(opts.row_group_rows.max(1)))
        .set_statistics_enabled(EnabledStatistics::Page)
        .set_created_by(created_by.to_string())
        .set_key_value_metadata(Some(kv.into_iter().map(|(k, v)| KeyValue::new(k, v)).collect()));
    for field in batch.schema().fields() {
        let name = field.name().as_str();
        // PNG bytes are already compressed, and min/max of them means nothing.
        if name.ends_with("_png") {
            props = props
                .set_column_compression(ColumnPath::from(name), Compression::UNCOMPRESSED)
                .set_column_statistics_enabled(ColumnPath::from(name), EnabledStatistics::None);
        }
        // Statistics serve predicates on keys and scalars; on the values of rasters and point
        // lists they cost more than the encoding itself and answer no query.
        if matches!(field.data_type(), DataType::FixedSizeList(..) | DataType::List(..)) {
            let leaf = ColumnPath::new(vec![name.to_string(), "list".to_string(), "item".to_string()]);
            props = props.set_column_statistics_enabled(leaf, EnabledStatistics::None);
        }
    }
    Ok(props.build())
}

/// Decodes a whole Parquet file into one batch (files are shard-sized by design).
pub fn decode_parquet(bytes: Vec<u8>) -> Result<RecordBatch, SchemaError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes)).map_err(|e| SchemaError::Parquet(e.to_string()))?;
    let schema = builder.schema().clone();
    let reader = builder.with_batch_size(1 << 16).build().map_err(|e| SchemaError::Parquet(e.to_string()))?;
    let batches: Vec<RecordBatch> = reader.collect::<Result<_, _>>().map_err(|e| SchemaError::Parquet(e.to_string()))?;
    arrow_select_concat(&schema, &batches)
}

fn arrow_select_concat(schema: &arrow_schema::SchemaRef, batches: &[RecordBatch]) -> Result<RecordBatch, SchemaError> {
    match batches {
        [] => Ok(RecordBatch::new_empty(schema.clone())),
        [one] => one.clone().with_schema(schema.clone()).map_err(|e| SchemaError::Arrow(e.to_string())),
        many => {
            let cols = (0..schema.fields().len())
                .map(|i| {
                    let parts: Vec<&dyn arrow_array::Array> = many.iter().map(|b| b.column(i).as_ref()).collect();
                    arrow_select::concat::concat(&parts).map_err(|e| SchemaError::Arrow(e.to_string()))
                })
                .collect::<Result<Vec<_>, _>>()?;
            RecordBatch::try_new(schema.clone(), cols).map_err(|e| SchemaError::Arrow(e.to_string()))
        }
    }
}

/// Key-value metadata of a Parquet file's footer, sorted by key.
pub fn read_kv_metadata(bytes: Vec<u8>) -> Result<HashMap<String, String>, SchemaError> {
    let builder = ParquetRecordBatchReaderBuilder::try_new(bytes::Bytes::from(bytes)).map_err(|e| SchemaError::Parquet(e.to_string()))?;
    let kv = builder.metadata().file_metadata().key_value_metadata().cloned().unwrap_or_default();
    Ok(kv.into_iter().filter_map(|k| k.value.map(|v| (k.key, v))).collect())
}
