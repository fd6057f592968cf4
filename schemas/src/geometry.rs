//! Raster geometry of every per-cell table (SPEC section 4): K = round(x_max / res), H = K + 1
//! rows, W = 2K + 1 columns; row r has its centre at x_fwd = r*res, column c at
//! y_lft = (c - K)*res (columns grow to the left); the agent's foot is the centre of (0, K).

use crate::SchemaError;

/// Metadata key under which the geometry is stored in every raster table.
pub const RASTER_METADATA_KEY: &str = "cofls.raster";

pub const LAYOUT: &str = "row-major; row r is x_fwd = r*res_m, column c is y_lft = (c-k)*res_m; \
vector rasters are (rows, cols, 2) flattened with components (v_fwd, v_lft)";

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RasterGeometry {
    pub x_max_m: f64,
    pub res_m: f64,
    pub k: usize,
    pub rows: usize,
    pub cols: usize,
    pub hfov_rad: f64,
    pub v_norm: f64,
}

impl RasterGeometry {
    pub fn new(x_max_m: f64, res_m: f64, hfov_rad: f64, v_norm: f64) -> Result<Self, SchemaError> {
        if !(res_m > 0.0 && x_max_m >= res_m && x_max_m.is_finite()) {
            return Err(SchemaError::Invalid(format!("raster needs 0 < res_m <= x_max_m, got res {res_m}, x_max {x_max_m}")));
        }
        let k = (x_max_m / res_m).round() as usize;
        if k > 2000 {
            return Err(SchemaError::Invalid(format!("raster of K = {k} cells is too large")));
        }
        Ok(Self { x_max_m, res_m, k, rows: k + 1, cols: 2 * k + 1, hfov_rad, v_norm })
    }

    pub fn cells(&self) -> usize {
        self.rows * self.cols
    }

    pub fn idx(&self, r: usize, c: usize) -> usize {
        r * self.cols + c
    }

    /// The agent's cell (0, K).
    pub fn origin_cell(&self) -> (usize, usize) {
        (0, self.k)
    }

    /// Centre of cell (r, c) in ego metres (x_fwd, y_lft).
    pub fn center(&self, r: usize, c: usize) -> (f64, f64) {
        (r as f64 * self.res_m, (c as f64 - self.k as f64) * self.res_m)
    }

    /// The cell whose centre is nearest to (x_fwd, y_lft), if inside the raster.
    pub fn cell_of(&self, x_fwd: f64, y_lft: f64) -> Option<(usize, usize)> {
        let r = (x_fwd / self.res_m).round();
        let c = (y_lft / self.res_m).round() + self.k as f64;
        if r >= 0.0 && c >= 0.0 && (r as usize) < self.rows && (c as usize) < self.cols {
            Some((r as usize, c as usize))
        } else {
            None
        }
    }

    /// The JSON stored under [`RASTER_METADATA_KEY`]; keys sorted, floats in shortest form.
    pub fn to_metadata_json(&self) -> String {
        format!(
            "{{\"cols\":{},\"hfov_rad\":{},\"k\":{},\"layout\":{:?},\"res_m\":{},\"rows\":{},\"v_norm\":{},\"x_max_m\":{}}}",
            self.cols, self.hfov_rad, self.k, LAYOUT, self.res_m, self.rows, self.v_norm, self.x_max_m
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_and_fine_shapes() {
        let g = RasterGeometry::new(5.0, 0.1, 1.5, 5.0).unwrap();
        assert_eq!((g.rows, g.cols, g.k), (51, 101, 50));
        assert_eq!(g.center(0, 50), (0.0, 0.0));
        assert_eq!(g.cell_of(0.0, 0.0), Some((0, 50)));
        assert_eq!(g.cell_of(1.04, 0.26), Some((10, 53)));
        assert_eq!(g.cell_of(-0.2, 0.0), None);
        let f = RasterGeometry::new(5.0, 0.05, 1.5, 5.0).unwrap();
        assert_eq!((f.rows, f.cols), (101, 201));
        let ff = RasterGeometry::new(5.0, 0.025, 1.5, 5.0).unwrap();
        assert_eq!((ff.rows, ff.cols), (201, 401));
        assert!(RasterGeometry::new(5.0, 0.0, 1.5, 5.0).is_err());
    }

    #[test]
    fn metadata_is_valid_sorted_json_like_text() {
        let g = RasterGeometry::new(5.0, 0.1, std::f64::consts::FRAC_PI_2, 5.0).unwrap();
        let m = g.to_metadata_json();
        assert!(m.starts_with("{\"cols\":101,"));
        assert!(m.contains("\"res_m\":0.1,"));
    }
}
