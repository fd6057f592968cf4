//! The cofls pipeline: configuration, the bundle index, shard planning, the stage registry and
//! DAG runner, Parquet I/O, manifests, status and verification. The `cofls` binary is a thin
//! command line over this library.

pub mod build;
pub mod config;
pub mod error;
pub mod inputs;
pub mod manifest;
pub mod plan;
pub mod progress;
pub mod registry;
pub mod store;
pub mod work;
pub mod default_bundle;
pub mod status;
pub mod verify;
