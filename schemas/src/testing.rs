//! Row builders for tests, of this crate and of the crates that build on it (feature
//! `testing`): one place that spells out every field of a row, so a new field is added once.

use std::sync::Arc;

use crate::{CellSet, CellValues, GeodesicRow, Memo, SchemaError, PRED_NONE};

/// A geodesic row of episode "ep", frame 0, slot 0 (the anchor), agent and goal at cell (0, 0),
/// weights w_g 1, w_obs 5, b_obs 1, with `d_w`, `d_m` and `pred` on `cells` (+inf, +inf and
/// [`PRED_NONE`] elsewhere). Tests set the other fields they need with struct update syntax.
pub fn geodesic_row(cells: &Arc<CellSet>, d_w: Vec<f32>, d_m: Vec<f32>, pred: Vec<u8>) -> Result<GeodesicRow, SchemaError> {
    Ok(GeodesicRow {
        episode_id: "ep".into(),
        frame_idx: 0,
        slot: 0,
        candidate: 0,
        family: "anchor".into(),
        agent_row: 0,
        agent_col: 0,
        goal_row: 0,
        goal_col: 0,
        stop_snapped: false,
        agent_d_w: 0.0,
        agent_d_m: 0.0,
        w_g: 1.0,
        w_obs: 5.0,
        b_obs: 1.0,
        d_w: CellValues::on_cells(f32::INFINITY, cells, d_w)?,
        d_m: CellValues::on_cells(f32::INFINITY, cells, d_m)?,
        pred: CellValues::on_cells(PRED_NONE, cells, pred)?,
        nearest_reachable: Memo::none(),
    })
}
