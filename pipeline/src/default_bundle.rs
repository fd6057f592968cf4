//! The embedded default bundle: a small synthetic bundle generated deterministically on first use
//! inside the output directory, so `cofls build` with no arguments shows the whole pipeline.

use std::path::PathBuf;

use cofls_synth::{write_synthetic_bundle, SynthOptions};

use crate::error::PipelineError;
use crate::store::{write_atomic, OutputLayout};

/// Where the default bundle lives, generating it if it is missing or was made by another
/// version of the generator.
pub fn ensure_default_bundle(out: &OutputLayout) -> Result<PathBuf, PipelineError> {
    let dir = out.private_dir().join("default-bundle");
    let opts = SynthOptions::default();
    let stamp = format!("cofls-synth {} {opts:?}\n", env!("CARGO_PKG_VERSION"));
    let stamp_path = out.private_dir().join("default-bundle.stamp");
    if dir.join("bundle.json").is_file() && std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(stamp.as_str()) {
        return Ok(dir);
    }
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| PipelineError::io_err(e, "cannot replace the default bundle", &dir))?;
    }
    tracing::info!("generating the embedded default bundle in {}", dir.display());
    write_synthetic_bundle(&dir, &opts).map_err(|e| PipelineError::Build(format!("cannot generate the default bundle: {e}")))?;
    write_atomic(&stamp_path, stamp.as_bytes())?;
    Ok(dir)
}
