//! The six stages of cofls, each a pure function from typed upstream rows and its resolved config
//! to typed output rows. No file I/O happens here: the pipeline crate owns files, threads,
//! hashing and progress.
//!
//! | stage | module | reads | writes |
//! |---|---|---|---|
//! | 1 | [`ingest`] | episode, GT, sub-instructions, replay rows | `episodes`, `frames`, `rejects` |
//! | 2 | [`expand`] | frames, semantic + depth images, scene semantics, navmesh | `slots` |
//! | 3 | [`bev`] | frames, depth images, navmesh | `bev` |
//! | 4 | [`geodesic`] | slots, bev | `geodesic` |
//! | 5 | [`field`] | geodesic | `fields` |
//! | 6 | [`targets`] | geodesic, slots, frames | `targets` |

pub mod bev;
pub mod camera;
pub mod expand;
pub mod field;
pub mod geodesic;
pub mod ingest;
pub mod navindex;
pub mod pose;
pub mod rng;
pub mod targets;
pub mod templates;
