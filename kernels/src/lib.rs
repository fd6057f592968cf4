//! Exact raster kernels.
