//! Exact raster kernels of cofls.
//!
//! Inputs are row-major `rows x cols` grids (cell index `i = r * cols + c`) given as plain slices;
//! outputs are written into caller-provided slices of the same length so that hot callers can
//! reuse their buffers. Every kernel is deterministic (same inputs, same outputs, bit for bit) and
//! exact with respect to a documented reference computation:
//!
//! - [`edt`]: Euclidean distance transform with a nearest-site map, exact integer squared
//!   distances, deterministic tie-breaking.
//! - [`dijkstra`]: 8-connected single-source shortest paths with a bucket queue whose distances
//!   are bit-identical to a textbook binary-heap Dijkstra using the same [`dijkstra::edge_weight`]
//!   (a grid is prepared once for runs from several goals).
//! - [`grid`]: 8-connected flood fill (scanline) and 3x3 binary dilation.
//! - [`raster`]: scanline triangle rasterisation onto cell centres with barycentric weights.

pub mod dijkstra;
pub mod edt;
pub mod grid;
pub mod raster;

#[cfg(test)]
pub(crate) mod test_rng;
