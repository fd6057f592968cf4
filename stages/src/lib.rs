//! The six stages of cofls, each a pure function from typed upstream rows and its resolved config
//! to typed output rows. No file I/O happens here: the pipeline crate owns files, threads,
//! hashing and progress.
//!
//! | stage | module | reads | writes |
//! |---|---|---|---|
//! | 1 | [`ingest`] | episode, GT, sub-instructions, replay rows | `episodes`, `frames`, `rejects` |

pub mod ingest;
pub mod pose;
pub mod rng;
