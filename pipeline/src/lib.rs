//! The cofls pipeline: configuration, the bundle index, shard planning, the stage registry and
//! DAG runner, Parquet I/O, manifests, status and verification. The `cofls` binary is a thin
//! command line over this library.

pub mod bench;
pub mod build;
pub mod config;
pub mod default_bundle;
pub mod error;
pub mod inputs;
pub mod losses;
pub mod manifest;
pub mod plan;
pub mod progress;
pub mod registry;
pub mod status;
pub mod store;
pub mod verify;
pub mod work;
