//! Errors of the pipeline. Input problems of single episodes are not errors (they become
//! `rejects` rows); these are the problems that stop a build.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("invalid configuration: {message}: {}", path.display())]
    Config { message: String, path: PathBuf },
    #[error("invalid bundle: {0}")]
    Bundle(#[from] cofls_bundle::BundleError),
    #[error("{message}: {}", path.display())]
    Io { message: String, path: PathBuf },
    #[error("dataset table {table} of shard {shard}: {message}")]
    Table { table: String, shard: u32, message: String },
    #[error("{} (see the warnings above); fix the bundle, or pass --keep-going to build the rest", lost_files(*files))]
    InputsLost { files: usize },
    #[error("{0}")]
    Build(String),
}

fn lost_files(n: usize) -> String {
    if n == 1 {
        "an input file takes out a whole split or scene".to_string()
    } else {
        format!("{n} input files take out whole splits or scenes")
    }
}

impl PipelineError {
    pub fn config(message: impl Into<String>, path: &Path) -> Self {
        Self::Config { message: message.into(), path: path.to_path_buf() }
    }

    pub fn io(message: impl Into<String>, path: &Path) -> Self {
        Self::Io { message: message.into(), path: path.to_path_buf() }
    }

    pub fn io_err(e: std::io::Error, what: &str, path: &Path) -> Self {
        Self::Io { message: format!("{what} ({e})"), path: path.to_path_buf() }
    }
}
