//! Every table of a cofls dataset (and the replay file of a bundle) as a typed row plus its
//! Arrow schema: one source of truth. Each table's batch carries `cofls.schema_version` and
//! `cofls.table` in its Arrow metadata; raster tables also carry their [`RasterGeometry`].

pub mod cells;
pub mod columns;
pub mod family;
pub mod geometry;
pub mod memo;
pub mod parquet_io;
pub mod tables;
#[cfg(any(test, feature = "testing"))]
pub mod testing;

pub use cells::{Background, CellSet, CellValues};
pub use family::{Family, Side, OBJECT_ALLOW_LIST};
pub use geometry::RasterGeometry;
pub use memo::Memo;
pub use tables::*;

/// Version of the dataset layout. Bump when any table's columns or meaning change.
pub const SCHEMA_VERSION: u32 = 2;
/// Version of the tables' byte encoding: the conversion of rows to Arrow and the Parquet writer's
/// settings fixed in code. Bump it when the same rows and `[output]` settings would be written
/// as different bytes: it is part of every stage's key, so the next build rewrites every file
/// (as a clean build would write it) instead of keeping files in the old encoding.
pub const WRITER_VERSION: u32 = 2;
/// Name of the dataset format.
pub const FORMAT_NAME: &str = "cofls-dataset";

/// The pinned `created_by` of every Parquet file: the compiler and format, not the library.
pub fn created_by() -> String {
    format!("cofls {FORMAT_NAME}/{SCHEMA_VERSION}")
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SchemaError {
    #[error("table {table} has no column {column:?}")]
    MissingColumn { table: String, column: String },
    #[error("column {column:?} of table {table} has type {found}, not the documented one")]
    WrongType { table: String, column: String, found: String },
    #[error("column {column:?} has rows of {got} values, expected {expected}")]
    Shape { column: String, expected: usize, got: usize },
    #[error("invalid value: {0}")]
    Invalid(String),
    #[error("arrow: {0}")]
    Arrow(String),
    /// The Parquet library's message (which names itself: "Parquet error: ...").
    #[error("{0}")]
    Parquet(String),
}
