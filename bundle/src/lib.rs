//! The replay bundle: the on-disk contract between a Habitat (or synthetic) replay and cofls.
//!
//! Layout (SPEC section 3):
//! ```text
//! <bundle>/bundle.json
//!          episodes/<split>.json.gz, episodes/<split>_gt.json.gz        (VLN-CE, unchanged)
//!          subinstructions/FGR2R_<split>.json | LandmarkRxR_<split>.json
//!          scenes/<scene>/navmesh.obj, scenes/<scene>/semantic.json
//!          replay/<split>/<episode_id>.parquet
//!          served.json                        (optional: which episodes are replayed)
//! ```
//! This crate reads (and, for `cofls synth`, writes) every one of those formats. It does file I/O
//! and parsing only; validation of content against the rest of the episode is the ingest stage's
//! job. Every error carries a [`ReasonCode`] and the path of the file it concerns.

pub mod error;
pub mod images;
pub mod layout;
pub mod meta;
pub mod navmesh;
pub mod pylit;
pub mod replay;
pub mod semantic;
pub mod served;
pub mod subinstr;
pub mod vlnce;

pub use error::{BundleError, ReasonCode};
pub use layout::BundleLayout;
pub use meta::BundleMeta;
