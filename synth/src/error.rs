//! Errors of bundle synthesis. Every message that concerns a file or directory ends with its
//! path.

use std::path::PathBuf;

use cofls_bundle::BundleError;

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("invalid options: {0}")]
    Options(String),
    #[error("output directory is neither empty nor an earlier synthetic bundle ({reason}); remove it or choose another: {}", path.display())]
    OutputNotEmpty { reason: String, path: PathBuf },
    #[error("cannot {action} ({source}): {}", path.display())]
    Io {
        action: &'static str,
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Bundle(#[from] BundleError),
    #[error("no file named {name} anywhere under the episodes directory: {}", dir.display())]
    InputMissing { name: String, dir: PathBuf },
    #[error("{name} found {count} times under the episodes directory (keep one): {}", dir.display())]
    InputAmbiguous { name: String, count: usize, dir: PathBuf },
    #[error("scene {scene} needs more than 65535 semantic ids")]
    TooManyObjects { scene: String },
    #[error("could not plan episode {index} of scene {scene} ({reason})")]
    Planning { scene: String, index: usize, reason: String },
    #[error("cannot encode {what} ({message}): {}", path.display())]
    Encode { what: &'static str, message: String, path: PathBuf },
}

impl SynthError {
    pub(crate) fn io(action: &'static str, path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io { action, path: path.into(), source }
    }
}
