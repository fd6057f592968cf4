//! The embedded default bundle: a small synthetic bundle generated deterministically on first use
//! inside the output directory, so `cofls build` with no arguments shows the whole pipeline.

use std::path::{Path, PathBuf};

use cofls_synth::{write_synthetic_bundle, SynthOptions};

use crate::error::PipelineError;
use crate::store::{write_atomic, OutputLayout};

/// Where the default bundle of an output directory lives, and the stamp that says which
/// generator made it.
fn paths(out: &OutputLayout) -> (PathBuf, PathBuf, String) {
    let dir = out.private_dir().join("default-bundle");
    let stamp = format!("cofls-synth {} {:?}\n", env!("CARGO_PKG_VERSION"), SynthOptions::default());
    (dir, out.private_dir().join("default-bundle.stamp"), stamp)
}

/// The state of an output directory's default bundle, read without writing anything.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DefaultBundle {
    /// Present and made by this version of the generator.
    Current(PathBuf),
    /// Present but made by another version: the next build regenerates it.
    Outdated(PathBuf),
    /// Not generated yet.
    Missing,
}

pub fn default_bundle_state(out: &OutputLayout) -> DefaultBundle {
    let (dir, stamp_path, stamp) = paths(out);
    if !dir.join("bundle.json").is_file() {
        return DefaultBundle::Missing;
    }
    if std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str()) {
        DefaultBundle::Current(dir)
    } else {
        DefaultBundle::Outdated(dir)
    }
}

/// Where the default bundle lives, generating it if it is missing or was made by another
/// version of the generator.
pub fn ensure_default_bundle(out: &OutputLayout) -> Result<PathBuf, PipelineError> {
    let (dir, stamp_path, stamp) = paths(out);
    if let DefaultBundle::Current(dir) = default_bundle_state(out) {
        return Ok(dir);
    }
    if dir.exists() {
        remove(&dir)?;
    }
    tracing::info!("generating the embedded default bundle in {}", dir.display());
    write_synthetic_bundle(&dir, &SynthOptions::default())
        .map_err(|e| PipelineError::Build(format!("cannot generate the default bundle: {e}")))?;
    write_atomic(&stamp_path, stamp.as_bytes())?;
    Ok(dir)
}

fn remove(dir: &Path) -> Result<(), PipelineError> {
    std::fs::remove_dir_all(dir).map_err(|e| PipelineError::io_err(e, "cannot replace the default bundle", dir))
}
