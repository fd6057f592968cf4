//! Row types and Arrow conversions of every table. Column names here are the documented,
//! stable names of the dataset (see ARCHITECTURE.md and the README).

use std::collections::HashMap;
use std::sync::Arc;

use arrow_array::{Array, RecordBatch};
use half::f16;

use crate::cells::{CellSet, CellValues};
use crate::columns::{opt, opt_str, row_array, ColReader, Cols, TensorShape};
use crate::geometry::{RasterGeometry, RASTER_METADATA_KEY};
use crate::memo::Memo;
use crate::{SchemaError, SCHEMA_VERSION};

/// What a conversion needs beyond the rows: raster geometry for per-cell tables, the stored
/// field precision, the trajectory length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableContext {
    pub geometry: RasterGeometry,
    pub field_dtype: FieldDtype,
    pub trajectory_points: usize,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldDtype {
    F16,
    F32,
}

impl FieldDtype {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::F16 => "f16",
            Self::F32 => "f32",
        }
    }
}

/// How per-cell columns are stored (also in every raster table's metadata).
pub const RASTER_ENCODING: &str = "per-cell columns are arrow.fixed_shape_tensor extension arrays (fixed-size lists, \
one per row, row-major, shape in the field's ARROW:extension:metadata): (rows, cols) for mask and pred (u8) and \
d_free d_obs d_w d_m (f32), (rows, cols, 2) for field (f16 or f32 as cofls.field_dtype says)";

impl TableContext {
    /// One value per raster cell: (rows, cols).
    pub fn cell_shape(&self) -> TensorShape {
        TensorShape::new(&[self.geometry.rows, self.geometry.cols], &["x_fwd", "y_lft"])
    }

    /// Two components (v_fwd, v_lft) per raster cell: (rows, cols, 2).
    pub fn vector_shape(&self) -> TensorShape {
        TensorShape::new(&[self.geometry.rows, self.geometry.cols, 2], &["x_fwd", "y_lft", "component"])
    }

    /// A trajectory: (points, 2) of (x_fwd, y_lft).
    pub fn trajectory_shape(&self) -> TensorShape {
        TensorShape::new(&[self.trajectory_points, 2], &["point", "component"])
    }
}

/// A table: its name, and conversion of its rows to and from one Arrow batch.
pub trait Table: Sized {
    const NAME: &'static str;
    /// Whether the batch metadata carries the raster geometry.
    const RASTER: bool = false;
    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError>;
    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError>;
}

fn metadata<T: Table>(ctx: &TableContext, extra: &[(&str, String)]) -> HashMap<String, String> {
    let mut m = HashMap::new();
    m.insert("cofls.schema_version".to_string(), SCHEMA_VERSION.to_string());
    m.insert("cofls.table".to_string(), T::NAME.to_string());
    if T::RASTER {
        m.insert(RASTER_METADATA_KEY.to_string(), ctx.geometry.to_metadata_json());
        m.insert("cofls.raster_encoding".to_string(), RASTER_ENCODING.to_string());
    }
    for (k, v) in extra {
        m.insert((*k).to_string(), v.clone());
    }
    m
}

/// Checks that a batch read back is of this table and of this schema version.
fn check_batch<T: Table>(batch: &RecordBatch, ctx: &TableContext) -> Result<(), SchemaError> {
    let md = batch.schema_ref().metadata();
    let version = md.get("cofls.schema_version").map(String::as_str);
    if version != Some(&SCHEMA_VERSION.to_string()) {
        return Err(SchemaError::Invalid(format!("table {} has schema version {version:?}, this build reads {SCHEMA_VERSION}", T::NAME)));
    }
    if T::RASTER && md.get(RASTER_METADATA_KEY) != Some(&ctx.geometry.to_metadata_json()) {
        return Err(SchemaError::Invalid(format!("table {} was written with another raster geometry", T::NAME)));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// episodes

#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    pub episode_id: String,
    pub split: String,
    pub scene: String,
    pub trajectory_id: String,
    pub instruction_text: String,
    pub instruction_id: Option<String>,
    pub language: Option<String>,
    pub num_frames: u32,
    pub num_frames_rejected: u32,
    pub sub_texts: Vec<String>,
    pub sub_goals: Vec<[f32; 3]>,
    pub start_position: [f32; 3],
    pub start_yaw_rad: f32,
    pub goal_position: [f32; 3],
    pub geodesic_distance_m: Option<f32>,
    pub reference_path: Vec<[f32; 3]>,
    pub reference_path_length_m: f32,
    /// Largest gap between a blind 0.25 m step and the logged location (sliding), metres.
    pub max_slide_m: f32,
}

impl Table for EpisodeRow {
    const NAME: &'static str = "episodes";

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.str("split", rows.iter().map(|r| r.split.as_str()));
        c.str("scene", rows.iter().map(|r| r.scene.as_str()));
        c.str("trajectory_id", rows.iter().map(|r| r.trajectory_id.as_str()));
        c.str("instruction_text", rows.iter().map(|r| r.instruction_text.as_str()));
        c.opt_str("instruction_id", rows.iter().map(|r| r.instruction_id.as_deref()));
        c.opt_str("language", rows.iter().map(|r| r.language.as_deref()));
        c.u32("num_frames", rows.iter().map(|r| r.num_frames));
        c.u32("num_frames_rejected", rows.iter().map(|r| r.num_frames_rejected));
        c.list_str("sub_texts", rows.iter().map(|r| r.sub_texts.as_slice()));
        c.list_points("sub_goals", rows.iter().map(|r| r.sub_goals.as_slice()));
        c.fixed_f32("start_position", 3, rows.iter().map(|r| r.start_position.as_slice()))?;
        c.f32("start_yaw_rad", rows.iter().map(|r| r.start_yaw_rad));
        c.fixed_f32("goal_position", 3, rows.iter().map(|r| r.goal_position.as_slice()))?;
        c.opt_f32("geodesic_distance_m", rows.iter().map(|r| r.geodesic_distance_m));
        c.list_points("reference_path", rows.iter().map(|r| r.reference_path.as_slice()));
        c.f32("reference_path_length_m", rows.iter().map(|r| r.reference_path_length_m));
        c.f32("max_slide_m", rows.iter().map(|r| r.max_slide_m));
        c.finish(metadata::<Self>(ctx, &[]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let r = ColReader::new(batch, Self::NAME);
        let (id, split, scene, traj, text) =
            (r.str("episode_id")?, r.str("split")?, r.str("scene")?, r.str("trajectory_id")?, r.str("instruction_text")?);
        let (iid, lang) = (r.str("instruction_id")?, r.str("language")?);
        let (nf, nfr) = (r.u32("num_frames")?, r.u32("num_frames_rejected")?);
        let sub_texts = r.list_str("sub_texts")?;
        let sub_goals = r.list_points::<3>("sub_goals")?;
        let start = r.fixed_f32("start_position", 3)?;
        let yaw = r.f32("start_yaw_rad")?;
        let goal = r.fixed_f32("goal_position", 3)?;
        let geo = r.f32("geodesic_distance_m")?;
        let refp = r.list_points::<3>("reference_path")?;
        let (plen, slide) = (r.f32("reference_path_length_m")?, r.f32("max_slide_m")?);
        Ok((0..batch.num_rows())
            .zip(sub_texts.into_iter().zip(sub_goals).zip(refp))
            .map(|(i, ((sub_texts, sub_goals), reference_path))| EpisodeRow {
                episode_id: id.value(i).to_string(),
                split: split.value(i).to_string(),
                scene: scene.value(i).to_string(),
                trajectory_id: traj.value(i).to_string(),
                instruction_text: text.value(i).to_string(),
                instruction_id: opt_str(iid, i),
                language: opt_str(lang, i),
                num_frames: nf.value(i),
                num_frames_rejected: nfr.value(i),
                sub_texts,
                sub_goals,
                start_position: row_array(start, i),
                start_yaw_rad: yaw.value(i),
                goal_position: row_array(goal, i),
                geodesic_distance_m: opt(geo, i),
                reference_path,
                reference_path_length_m: plen.value(i),
                max_slide_m: slide.value(i),
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// frames

#[derive(Debug, Clone, PartialEq)]
pub struct FrameRow {
    pub episode_id: String,
    pub frame_idx: u32,
    pub split: String,
    pub scene: String,
    /// Agent foot position in the Habitat world frame.
    pub position: [f32; 3],
    /// Agent rotation quaternion (x, y, z, w).
    pub rotation: [f32; 4],
    pub yaw_rad: f32,
    /// The official action taken after this frame (0 STOP, 1 FORWARD, 2 LEFT, 3 RIGHT).
    pub action: u8,
    pub sub_idx: u16,
    pub sub_count: u16,
    pub sub_text: String,
    pub sub_is_last: bool,
    /// The reference-path point at the end of the active sub-instruction's chunk (world).
    pub subgoal: [f32; 3],
    /// The remaining sub-path in the world frame: the agent's projection on the reference path,
    /// then the reference points up to the chunk's end.
    pub subpath: Vec<[f32; 3]>,
    /// Arc length of the agent's (monotone) projection along the reference path.
    pub progress_m: f32,
    /// Distance from the agent to that projection.
    pub path_offset_m: f32,
    pub rgb_png: Vec<u8>,
    pub depth_png: Vec<u8>,
    pub semantic_png: Vec<u8>,
}

impl Table for FrameRow {
    const NAME: &'static str = "frames";

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.str("split", rows.iter().map(|r| r.split.as_str()));
        c.str("scene", rows.iter().map(|r| r.scene.as_str()));
        c.fixed_f32("position", 3, rows.iter().map(|r| r.position.as_slice()))?;
        c.fixed_f32("rotation", 4, rows.iter().map(|r| r.rotation.as_slice()))?;
        c.f32("yaw_rad", rows.iter().map(|r| r.yaw_rad));
        c.u8("action", rows.iter().map(|r| r.action));
        c.u16("sub_idx", rows.iter().map(|r| r.sub_idx));
        c.u16("sub_count", rows.iter().map(|r| r.sub_count));
        c.str("sub_text", rows.iter().map(|r| r.sub_text.as_str()));
        c.bool("sub_is_last", rows.iter().map(|r| r.sub_is_last));
        c.fixed_f32("subgoal", 3, rows.iter().map(|r| r.subgoal.as_slice()))?;
        c.list_points("subpath", rows.iter().map(|r| r.subpath.as_slice()));
        c.f32("progress_m", rows.iter().map(|r| r.progress_m));
        c.f32("path_offset_m", rows.iter().map(|r| r.path_offset_m));
        c.binary("rgb_png", rows.iter().map(|r| r.rgb_png.as_slice()));
        c.binary("depth_png", rows.iter().map(|r| r.depth_png.as_slice()));
        c.binary("semantic_png", rows.iter().map(|r| r.semantic_png.as_slice()));
        c.finish(metadata::<Self>(ctx, &[("cofls.depth_units", "millimetres, 0 = invalid".to_string())]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let r = ColReader::new(batch, Self::NAME);
        let (id, fi, split, scene) = (r.str("episode_id")?, r.u32("frame_idx")?, r.str("split")?, r.str("scene")?);
        let (pos, rot, yaw, act) = (r.fixed_f32("position", 3)?, r.fixed_f32("rotation", 4)?, r.f32("yaw_rad")?, r.u8("action")?);
        let (si, sc, st, sl) = (r.u16("sub_idx")?, r.u16("sub_count")?, r.str("sub_text")?, r.bool("sub_is_last")?);
        let sg = r.fixed_f32("subgoal", 3)?;
        let sp = r.list_points::<3>("subpath")?;
        let (prog, off) = (r.f32("progress_m")?, r.f32("path_offset_m")?);
        let (rgb, depth, sem) = (r.binary("rgb_png")?, r.binary("depth_png")?, r.binary("semantic_png")?);
        Ok(sp
            .into_iter()
            .enumerate()
            .map(|(i, subpath)| FrameRow {
                episode_id: id.value(i).to_string(),
                frame_idx: fi.value(i),
                split: split.value(i).to_string(),
                scene: scene.value(i).to_string(),
                position: row_array(pos, i),
                rotation: row_array(rot, i),
                yaw_rad: yaw.value(i),
                action: act.value(i),
                sub_idx: si.value(i),
                sub_count: sc.value(i),
                sub_text: st.value(i).to_string(),
                sub_is_last: sl.value(i),
                subgoal: row_array(sg, i),
                subpath,
                progress_m: prog.value(i),
                path_offset_m: off.value(i),
                rgb_png: rgb.value(i).to_vec(),
                depth_png: depth.value(i).to_vec(),
                semantic_png: sem.value(i).to_vec(),
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// rejects

#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct RejectRow {
    pub stage: String,
    pub split: String,
    pub episode_id: Option<String>,
    pub frame_idx: Option<u32>,
    pub candidate: Option<u16>,
    pub reason: String,
    pub message: String,
    pub file: Option<String>,
}

impl Table for RejectRow {
    const NAME: &'static str = "rejects";

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let mut c = Cols::default();
        c.str("stage", rows.iter().map(|r| r.stage.as_str()));
        c.str("split", rows.iter().map(|r| r.split.as_str()));
        c.opt_str("episode_id", rows.iter().map(|r| r.episode_id.as_deref()));
        c.opt_u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.opt_u16("candidate", rows.iter().map(|r| r.candidate));
        c.str("reason", rows.iter().map(|r| r.reason.as_str()));
        c.str("message", rows.iter().map(|r| r.message.as_str()));
        c.opt_str("file", rows.iter().map(|r| r.file.as_deref()));
        c.finish(metadata::<Self>(ctx, &[]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let r = ColReader::new(batch, Self::NAME);
        let (stage, split, id, fi, cand) =
            (r.str("stage")?, r.str("split")?, r.str("episode_id")?, r.u32("frame_idx")?, r.u16("candidate")?);
        let (reason, msg, file) = (r.str("reason")?, r.str("message")?, r.str("file")?);
        Ok((0..batch.num_rows())
            .map(|i| RejectRow {
                stage: stage.value(i).to_string(),
                split: split.value(i).to_string(),
                episode_id: opt_str(id, i),
                frame_idx: opt(fi, i),
                candidate: opt(cand, i),
                reason: reason.value(i).to_string(),
                message: msg.value(i).to_string(),
                file: opt_str(file, i),
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// slots (the candidate pool of each frame; candidate 0 is the anchor)

#[derive(Debug, Clone, PartialEq)]
pub struct SlotRow {
    pub episode_id: String,
    pub frame_idx: u32,
    /// Rank in the frame's pool: 0 is the anchor, then primaries, then backups.
    pub candidate: u16,
    pub family: String,
    pub instruction: String,
    pub side: Option<String>,
    pub object_id: Option<u32>,
    pub object_category: Option<String>,
    pub region_id: Option<u32>,
    pub region_category: Option<String>,
    /// The display name the instruction uses for its object or region.
    pub target_name: Option<String>,
    pub goal_world: [f32; 3],
    /// Goal in the ego frame (x_fwd, y_lft), metres.
    pub goal_ego: [f32; 2],
    /// Whether a goal within the stop-snap radius collapses to the agent cell.
    pub stop_snap: bool,
    pub is_backup: bool,
    /// Anchor only: the remaining sub-path in the ego frame; empty for alternatives.
    pub subpath_ego: Vec<[f32; 2]>,
}

impl Table for SlotRow {
    const NAME: &'static str = "slots";

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.u16("candidate", rows.iter().map(|r| r.candidate));
        c.str("family", rows.iter().map(|r| r.family.as_str()));
        c.str("instruction", rows.iter().map(|r| r.instruction.as_str()));
        c.opt_str("side", rows.iter().map(|r| r.side.as_deref()));
        c.opt_u32("object_id", rows.iter().map(|r| r.object_id));
        c.opt_str("object_category", rows.iter().map(|r| r.object_category.as_deref()));
        c.opt_u32("region_id", rows.iter().map(|r| r.region_id));
        c.opt_str("region_category", rows.iter().map(|r| r.region_category.as_deref()));
        c.opt_str("target_name", rows.iter().map(|r| r.target_name.as_deref()));
        c.fixed_f32("goal_world", 3, rows.iter().map(|r| r.goal_world.as_slice()))?;
        c.fixed_f32("goal_ego", 2, rows.iter().map(|r| r.goal_ego.as_slice()))?;
        c.bool("stop_snap", rows.iter().map(|r| r.stop_snap));
        c.bool("is_backup", rows.iter().map(|r| r.is_backup));
        c.list_points("subpath_ego", rows.iter().map(|r| r.subpath_ego.as_slice()));
        c.finish(metadata::<Self>(ctx, &[]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let r = ColReader::new(batch, Self::NAME);
        let (id, fi, cand, fam, text) =
            (r.str("episode_id")?, r.u32("frame_idx")?, r.u16("candidate")?, r.str("family")?, r.str("instruction")?);
        let (side, oid, ocat, rid, rcat, name) = (
            r.str("side")?,
            r.u32("object_id")?,
            r.str("object_category")?,
            r.u32("region_id")?,
            r.str("region_category")?,
            r.str("target_name")?,
        );
        let (gw, ge, ss, bk) = (r.fixed_f32("goal_world", 3)?, r.fixed_f32("goal_ego", 2)?, r.bool("stop_snap")?, r.bool("is_backup")?);
        let sp = r.list_points::<2>("subpath_ego")?;
        Ok(sp
            .into_iter()
            .enumerate()
            .map(|(i, subpath_ego)| SlotRow {
                episode_id: id.value(i).to_string(),
                frame_idx: fi.value(i),
                candidate: cand.value(i),
                family: fam.value(i).to_string(),
                instruction: text.value(i).to_string(),
                side: opt_str(side, i),
                object_id: opt(oid, i),
                object_category: opt_str(ocat, i),
                region_id: opt(rid, i),
                region_category: opt_str(rcat, i),
                target_name: opt_str(name, i),
                goal_world: row_array(gw, i),
                goal_ego: row_array(ge, i),
                stop_snap: ss.value(i),
                is_backup: bk.value(i),
                subpath_ego,
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// bev

/// Bits of the `mask` column of `bev`.
pub mod mask_bits {
    pub const FREE: u8 = 1;
    pub const VIS: u8 = 2;
    pub const EFF: u8 = 4;
}

#[derive(Debug, Clone, PartialEq)]
pub struct BevRow {
    pub episode_id: String,
    pub frame_idx: u32,
    pub agent_row: u16,
    pub agent_col: u16,
    pub n_free: u32,
    pub n_vis: u32,
    pub n_eff: u32,
    /// Per cell: bit 0 M_free, bit 1 M_vis, bit 2 M_eff.
    pub mask: Vec<u8>,
    /// Metres from each cell to the nearest cell outside M_eff (0 outside M_eff).
    pub d_free: Vec<f32>,
    /// Metres from each cell to the nearest M_eff cell (0 inside M_eff).
    pub d_obs: Vec<f32>,
    /// In memory only: the offset (rows, columns) from every cell to its nearest M_eff cell
    /// (D_obs's sites, by the EDT's tie rule), for the field stage's escape vectors when all of
    /// M_eff is reachable.
    pub nearest_eff: Memo<Vec<[i16; 2]>>,
}

impl Table for BevRow {
    const NAME: &'static str = "bev";
    const RASTER: bool = true;

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let shape = ctx.cell_shape();
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.u16("agent_row", rows.iter().map(|r| r.agent_row));
        c.u16("agent_col", rows.iter().map(|r| r.agent_col));
        c.u32("n_free", rows.iter().map(|r| r.n_free));
        c.u32("n_vis", rows.iter().map(|r| r.n_vis));
        c.u32("n_eff", rows.iter().map(|r| r.n_eff));
        c.raster("mask", &shape, rows.iter().map(|r| r.mask.as_slice()))?;
        c.raster("d_free", &shape, rows.iter().map(|r| r.d_free.as_slice()))?;
        c.raster("d_obs", &shape, rows.iter().map(|r| r.d_obs.as_slice()))?;
        c.finish(metadata::<Self>(ctx, &[("cofls.mask_bits", "1 = M_free, 2 = M_vis, 4 = M_eff".to_string())]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let n = ctx.geometry.cells();
        let r = ColReader::new(batch, Self::NAME);
        let (id, fi, ar, ac) = (r.str("episode_id")?, r.u32("frame_idx")?, r.u16("agent_row")?, r.u16("agent_col")?);
        let (nf, nv, ne) = (r.u32("n_free")?, r.u32("n_vis")?, r.u32("n_eff")?);
        let (mask, df, dob) = (r.raster::<u8>("mask", n)?, r.raster::<f32>("d_free", n)?, r.raster::<f32>("d_obs", n)?);
        Ok(mask
            .into_iter()
            .zip(df)
            .zip(dob)
            .enumerate()
            .map(|(i, ((mask, d_free), d_obs))| BevRow {
                episode_id: id.value(i).to_string(),
                frame_idx: fi.value(i),
                agent_row: ar.value(i),
                agent_col: ac.value(i),
                n_free: nf.value(i),
                n_vis: nv.value(i),
                n_eff: ne.value(i),
                mask,
                d_free,
                d_obs,
                nearest_eff: Memo::none(),
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// geodesic

/// Predecessor codes of the `pred` column: the step (d_row, d_col) from a cell to its
/// predecessor (the next cell toward the goal). 255 = none (the goal, or unreachable).
pub const PRED_STEPS: [(i8, i8); 8] = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)];
pub const PRED_NONE: u8 = 255;

#[derive(Debug, Clone, PartialEq)]
pub struct GeodesicRow {
    pub episode_id: String,
    pub frame_idx: u32,
    pub slot: u8,
    pub candidate: u16,
    pub family: String,
    pub agent_row: u16,
    pub agent_col: u16,
    pub goal_row: u16,
    pub goal_col: u16,
    pub stop_snapped: bool,
    /// Cost-weighted distance-to-go and metric distance-to-go at the agent cell.
    pub agent_d_w: f32,
    pub agent_d_m: f32,
    pub w_g: f32,
    pub w_obs: f32,
    pub b_obs: f32,
    /// Cost-weighted distance-to-go D_w on the reachable cells; +inf elsewhere (where the goal
    /// is unreachable). Its cell set is the reachable set, shared by `d_m` and `pred`.
    pub d_w: CellValues<f32>,
    /// Metric predecessor-path length D_m on the reachable cells; +inf elsewhere.
    pub d_m: CellValues<f32>,
    /// Predecessor code per cell (see [`PRED_STEPS`]); [`PRED_NONE`] off the reachable cells.
    pub pred: CellValues<u8>,
    /// In memory only: the offset (rows, columns) from every cell to its nearest reachable cell
    /// (the field's escape sites), held when the reachable set is all of M_eff (then it is
    /// bev's `nearest_eff`).
    pub nearest_reachable: Memo<Vec<[i16; 2]>>,
}

impl GeodesicRow {
    /// The cells from which the goal is reachable (finite D_w).
    pub fn reachable(&self) -> &Arc<CellSet> {
        self.d_w.cells()
    }
}

impl Table for GeodesicRow {
    const NAME: &'static str = "geodesic";
    const RASTER: bool = true;

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let shape = ctx.cell_shape();
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.u8("slot", rows.iter().map(|r| r.slot));
        c.u16("candidate", rows.iter().map(|r| r.candidate));
        c.str("family", rows.iter().map(|r| r.family.as_str()));
        c.u16("agent_row", rows.iter().map(|r| r.agent_row));
        c.u16("agent_col", rows.iter().map(|r| r.agent_col));
        c.u16("goal_row", rows.iter().map(|r| r.goal_row));
        c.u16("goal_col", rows.iter().map(|r| r.goal_col));
        c.bool("stop_snapped", rows.iter().map(|r| r.stop_snapped));
        c.u32("reachable_cells", rows.iter().map(|r| r.reachable().len() as u32));
        c.f32("agent_d_w", rows.iter().map(|r| r.agent_d_w));
        c.f32("agent_d_m", rows.iter().map(|r| r.agent_d_m));
        c.f32("w_g", rows.iter().map(|r| r.w_g));
        c.f32("w_obs", rows.iter().map(|r| r.w_obs));
        c.f32("b_obs", rows.iter().map(|r| r.b_obs));
        c.raster("d_w", &shape, rows.iter().map(|r| &r.d_w))?;
        c.raster("d_m", &shape, rows.iter().map(|r| &r.d_m))?;
        c.raster("pred", &shape, rows.iter().map(|r| &r.pred))?;
        let steps = "codes 0..7 = (d_row, d_col) (1,0) (1,1) (0,1) (-1,1) (-1,0) (-1,-1) (0,-1) (1,-1); 255 = none";
        c.finish(metadata::<Self>(ctx, &[("cofls.pred_codes", steps.to_string())]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let n = ctx.geometry.cells();
        let r = ColReader::new(batch, Self::NAME);
        let (id, fi, slot, cand, fam) = (r.str("episode_id")?, r.u32("frame_idx")?, r.u8("slot")?, r.u16("candidate")?, r.str("family")?);
        let (ar, ac, gr, gc) = (r.u16("agent_row")?, r.u16("agent_col")?, r.u16("goal_row")?, r.u16("goal_col")?);
        let (ss, rc, adw, adm) = (r.bool("stop_snapped")?, r.u32("reachable_cells")?, r.f32("agent_d_w")?, r.f32("agent_d_m")?);
        let (wg, wo, bo) = (r.f32("w_g")?, r.f32("w_obs")?, r.f32("b_obs")?);
        let (dw, dm, pred) = (r.raster::<f32>("d_w", n)?, r.raster::<f32>("d_m", n)?, r.raster::<u8>("pred", n)?);
        let mut previous: Option<Arc<CellSet>> = None;
        let mut out = Vec::with_capacity(dw.len());
        for (i, ((d_w, d_m), pred)) in dw.into_iter().zip(dm).zip(pred).enumerate() {
            // The slots of a frame come one after the other and share their reachable set.
            let finite: Vec<bool> = d_w.iter().map(|d| d.is_finite()).collect();
            let reachable = match previous.take() {
                Some(set) if set.raster_cells() == finite.len() && finite.iter().enumerate().all(|(i, &f)| set.contains(i) == f) => set,
                _ => Arc::new(CellSet::from_mask(&finite)),
            };
            if reachable.len() != rc.value(i) as usize {
                return Err(SchemaError::Invalid(format!(
                    "geodesic row {i}: reachable_cells is {} but d_w has {} finite cells",
                    rc.value(i),
                    reachable.len()
                )));
            }
            check_predecessors(&pred, &finite, ctx.geometry.rows, ctx.geometry.cols)
                .map_err(|e| SchemaError::Invalid(format!("geodesic row {i}: {e}")))?;
            let row = GeodesicRow {
                episode_id: id.value(i).to_string(),
                frame_idx: fi.value(i),
                slot: slot.value(i),
                candidate: cand.value(i),
                family: fam.value(i).to_string(),
                agent_row: ar.value(i),
                agent_col: ac.value(i),
                goal_row: gr.value(i),
                goal_col: gc.value(i),
                stop_snapped: ss.value(i),
                agent_d_w: adw.value(i),
                agent_d_m: adm.value(i),
                w_g: wg.value(i),
                w_obs: wo.value(i),
                b_obs: bo.value(i),
                d_w: CellValues::compact(&d_w, reachable.clone(), f32::INFINITY, "d_w")?,
                d_m: CellValues::compact(&d_m, reachable.clone(), f32::INFINITY, "d_m")?,
                pred: CellValues::compact(&pred, reachable.clone(), PRED_NONE, "pred")?,
                nearest_reachable: Memo::none(),
            };
            previous = Some(reachable);
            out.push(row);
        }
        Ok(out)
    }
}

/// Every predecessor code is a step (0..7) or [`PRED_NONE`], and a step from a reachable cell
/// leads to a reachable cell inside the raster (so that walking the chain cannot leave it).
fn check_predecessors(pred: &[u8], reachable: &[bool], rows: usize, cols: usize) -> Result<(), String> {
    for (cell, (&code, &inside)) in pred.iter().zip(reachable).enumerate() {
        if code == PRED_NONE {
            continue;
        }
        let Some(&(dr, dc)) = PRED_STEPS.get(usize::from(code)) else {
            return Err(format!("pred holds code {code} at cell {cell}, not 0..7 or {PRED_NONE}"));
        };
        let (r, c) = (cell / cols, cell % cols);
        let target = r.checked_add_signed(isize::from(dr)).zip(c.checked_add_signed(isize::from(dc)));
        let leads_in = target.is_some_and(|(tr, tc)| tr < rows && tc < cols && reachable[tr * cols + tc]);
        if inside && !leads_in {
            return Err(format!("pred code {code} at cell {cell} leads off the reachable cells"));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// fields

/// A slot's field, two values (v_fwd, v_lft) per cell, in its stored dtype.
#[derive(Debug, Clone, PartialEq)]
pub enum FieldValues {
    F16(CellValues<f16>),
    F32(CellValues<f32>),
}

impl FieldValues {
    /// Value `i` of the dense (rows, cols, 2) raster, as f32.
    pub fn get(&self, i: usize) -> f32 {
        match self {
            Self::F16(v) => v.get(i).to_f32(),
            Self::F32(v) => v.get(i),
        }
    }
    pub fn len(&self) -> usize {
        match self {
            Self::F16(v) => v.len(),
            Self::F32(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct FieldRow {
    pub episode_id: String,
    pub frame_idx: u32,
    pub slot: u8,
    pub candidate: u16,
    /// V, shape (rows, cols, 2) flattened, components (v_fwd, v_lft), in units of v_norm.
    pub field: FieldValues,
}

impl Table for FieldRow {
    const NAME: &'static str = "fields";
    const RASTER: bool = true;

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let shape = ctx.vector_shape();
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.u8("slot", rows.iter().map(|r| r.slot));
        c.u16("candidate", rows.iter().map(|r| r.candidate));
        let wrong = || SchemaError::Invalid(format!("a field row is not {}", ctx.field_dtype.as_str()));
        match ctx.field_dtype {
            FieldDtype::F16 => {
                let vals: Vec<&CellValues<f16>> = rows
                    .iter()
                    .map(|r| match &r.field {
                        FieldValues::F16(v) => Ok(v),
                        FieldValues::F32(_) => Err(wrong()),
                    })
                    .collect::<Result<_, _>>()?;
                c.raster("field", &shape, vals.into_iter())?;
            }
            FieldDtype::F32 => {
                let vals: Vec<&CellValues<f32>> = rows
                    .iter()
                    .map(|r| match &r.field {
                        FieldValues::F32(v) => Ok(v),
                        FieldValues::F16(_) => Err(wrong()),
                    })
                    .collect::<Result<_, _>>()?;
                c.raster("field", &shape, vals.into_iter())?;
            }
        }
        c.finish(metadata::<Self>(ctx, &[("cofls.field_dtype", ctx.field_dtype.as_str().to_string())]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let n = 2 * ctx.geometry.cells();
        let r = ColReader::new(batch, Self::NAME);
        let (id, fi, slot, cand) = (r.str("episode_id")?, r.u32("frame_idx")?, r.u8("slot")?, r.u16("candidate")?);
        let fields: Vec<FieldValues> = match ctx.field_dtype {
            FieldDtype::F16 => {
                r.raster::<f16>("field", n)?.into_iter().map(|v| CellValues::dense(v, 2).map(FieldValues::F16)).collect::<Result<_, _>>()?
            }
            FieldDtype::F32 => {
                r.raster::<f32>("field", n)?.into_iter().map(|v| CellValues::dense(v, 2).map(FieldValues::F32)).collect::<Result<_, _>>()?
            }
        };
        Ok(fields
            .into_iter()
            .enumerate()
            .map(|(i, field)| FieldRow {
                episode_id: id.value(i).to_string(),
                frame_idx: fi.value(i),
                slot: slot.value(i),
                candidate: cand.value(i),
                field,
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// targets

#[derive(Debug, Clone, PartialEq)]
pub struct TargetRow {
    pub episode_id: String,
    pub frame_idx: u32,
    pub slot: u8,
    pub candidate: u16,
    pub family: String,
    pub instruction: String,
    /// (x_fwd, y_lft) pairs, `trajectory_points` of them, flattened; starts at (0, 0).
    pub trajectory: Vec<f32>,
    /// Length of the raw backtracked path before resampling, metres.
    pub path_length_m: f32,
    /// Discrete action (0 STOP, 1 FORWARD, 2 LEFT, 3 RIGHT); null for a degenerate trajectory.
    pub action: Option<u8>,
    pub training_eligible: bool,
    /// Bearing of the lookahead point used for bucketing (alternatives only).
    pub lookahead_theta_rad: Option<f32>,
}

impl Table for TargetRow {
    const NAME: &'static str = "targets";

    fn to_batch(rows: &[Self], ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        let mut c = Cols::default();
        c.str("episode_id", rows.iter().map(|r| r.episode_id.as_str()));
        c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
        c.u8("slot", rows.iter().map(|r| r.slot));
        c.u16("candidate", rows.iter().map(|r| r.candidate));
        c.str("family", rows.iter().map(|r| r.family.as_str()));
        c.str("instruction", rows.iter().map(|r| r.instruction.as_str()));
        c.raster("trajectory", &ctx.trajectory_shape(), rows.iter().map(|r| r.trajectory.as_slice()))?;
        c.f32("path_length_m", rows.iter().map(|r| r.path_length_m));
        c.opt_u8("action", rows.iter().map(|r| r.action));
        c.bool("training_eligible", rows.iter().map(|r| r.training_eligible));
        c.opt_f32("lookahead_theta_rad", rows.iter().map(|r| r.lookahead_theta_rad));
        let layout = format!("({}, 2) flattened (x_fwd, y_lft) metres", ctx.trajectory_points);
        c.finish(metadata::<Self>(ctx, &[("cofls.trajectory_layout", layout)]))
    }

    fn from_batch(batch: &RecordBatch, ctx: &TableContext) -> Result<Vec<Self>, SchemaError> {
        check_batch::<Self>(batch, ctx)?;
        let n = 2 * ctx.trajectory_points;
        let r = ColReader::new(batch, Self::NAME);
        let (id, fi, slot, cand, fam, text) =
            (r.str("episode_id")?, r.u32("frame_idx")?, r.u8("slot")?, r.u16("candidate")?, r.str("family")?, r.str("instruction")?);
        let (traj, len, act, el, th) = (
            r.fixed_f32("trajectory", n)?,
            r.f32("path_length_m")?,
            r.u8("action")?,
            r.bool("training_eligible")?,
            r.f32("lookahead_theta_rad")?,
        );
        Ok((0..batch.num_rows())
            .map(|i| TargetRow {
                episode_id: id.value(i).to_string(),
                frame_idx: fi.value(i),
                slot: slot.value(i),
                candidate: cand.value(i),
                family: fam.value(i).to_string(),
                instruction: text.value(i).to_string(),
                trajectory: traj[i * n..(i + 1) * n].to_vec(),
                path_length_m: len.value(i),
                action: opt(act, i),
                training_eligible: el.value(i),
                lookahead_theta_rad: opt(th, i),
            })
            .collect())
    }
}

// ---------------------------------------------------------------------------------------------
// replay files of a bundle (input, not a dataset table)

/// One row of `replay/<split>/<episode_id>.parquet`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayRow {
    pub frame_idx: u32,
    pub position: [f32; 3],
    pub rotation: [f32; 4],
    pub action: u8,
    pub rgb: Vec<u8>,
    pub depth: Vec<u8>,
    pub semantic: Vec<u8>,
}

pub const REPLAY_COLUMNS: [&str; 7] = ["frame_idx", "position", "rotation", "action", "rgb", "depth", "semantic"];

pub fn replay_to_batch(rows: &[ReplayRow]) -> Result<RecordBatch, SchemaError> {
    let mut c = Cols::default();
    c.u32("frame_idx", rows.iter().map(|r| r.frame_idx));
    c.fixed_f32("position", 3, rows.iter().map(|r| r.position.as_slice()))?;
    c.fixed_f32("rotation", 4, rows.iter().map(|r| r.rotation.as_slice()))?;
    c.u8("action", rows.iter().map(|r| r.action));
    c.binary("rgb", rows.iter().map(|r| r.rgb.as_slice()));
    c.binary("depth", rows.iter().map(|r| r.depth.as_slice()));
    c.binary("semantic", rows.iter().map(|r| r.semantic.as_slice()));
    c.finish(HashMap::from([("cofls.replay_version".to_string(), "1".to_string())]))
}

pub fn replay_from_batch(batch: &RecordBatch) -> Result<Vec<ReplayRow>, SchemaError> {
    let r = ColReader::new(batch, "replay");
    let (fi, pos, rot, act) = (r.u32("frame_idx")?, r.fixed_f32("position", 3)?, r.fixed_f32("rotation", 4)?, r.u8("action")?);
    let (rgb, depth, sem) = (r.binary("rgb")?, r.binary("depth")?, r.binary("semantic")?);
    if [fi.null_count(), act.null_count(), rgb.null_count(), depth.null_count(), sem.null_count()].iter().any(|&n| n > 0) {
        return Err(SchemaError::Invalid("replay file has null values".into()));
    }
    Ok((0..batch.num_rows())
        .map(|i| ReplayRow {
            frame_idx: fi.value(i),
            position: row_array(pos, i),
            rotation: row_array(rot, i),
            action: act.value(i),
            rgb: rgb.value(i).to_vec(),
            depth: depth.value(i).to_vec(),
            semantic: sem.value(i).to_vec(),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> TableContext {
        let geometry = RasterGeometry::new(1.0, 0.25, std::f64::consts::FRAC_PI_2, 1.0).unwrap();
        TableContext { geometry, field_dtype: FieldDtype::F16, trajectory_points: 101 }
    }

    fn geodesic_row(reach: &Arc<CellSet>, slot: u8, d_w: Vec<f32>, d_m_fill: f32, pred: Vec<u8>) -> GeodesicRow {
        let d_m: Vec<f32> = d_w.iter().map(|d| d * 0.5).collect();
        let row = crate::testing::geodesic_row(reach, d_w, d_m.clone(), pred).unwrap();
        GeodesicRow {
            frame_idx: 3,
            slot,
            candidate: u16::from(slot),
            agent_col: 4,
            goal_row: 1,
            goal_col: 4,
            agent_d_w: 1.0,
            agent_d_m: 0.5,
            b_obs: 2.0,
            d_m: CellValues::on_cells(d_m_fill, reach, d_m).unwrap(),
            ..row
        }
    }

    fn reach(ctx: &TableContext, cells: &[usize]) -> Arc<CellSet> {
        let mut mask = vec![false; ctx.geometry.cells()];
        cells.iter().for_each(|&c| mask[c] = true);
        Arc::new(CellSet::from_mask(&mask))
    }

    /// Geodesic rows written dense read back held by their reachable sets, shared between the
    /// consecutive rows of a frame.
    #[test]
    fn geodesic_rows_round_trip_on_shared_reachable_sets() {
        let ctx = ctx();
        // Cells 4 and 5 are (row 0, columns 4 and 5), cell 13 is (1, 4): 9 columns.
        let (a, b) = (reach(&ctx, &[4, 5, 13]), reach(&ctx, &[3, 4]));
        assert_eq!((ctx.geometry.rows, ctx.geometry.cols), (5, 9));
        let rows = vec![
            geodesic_row(&a, 0, vec![1.0, 2.0, 0.0], f32::INFINITY, vec![0, 6, PRED_NONE]),
            geodesic_row(&a, 1, vec![3.0, 0.0, 1.0], f32::INFINITY, vec![2, PRED_NONE, 4]),
            geodesic_row(&b, 0, vec![0.0, 1.5], f32::INFINITY, vec![PRED_NONE, 6]),
        ];
        let back = GeodesicRow::from_batch(&GeodesicRow::to_batch(&rows, &ctx).unwrap(), &ctx).unwrap();
        assert_eq!(back, rows);
        assert!(Arc::ptr_eq(back[0].reachable(), back[1].reachable()));
        assert_eq!(back[2].reachable().cells(), &[3, 4]);
        assert_eq!((back[0].d_w.get(13), back[0].d_w.get(12), back[0].pred.get(12)), (0.0, f32::INFINITY, PRED_NONE));
    }

    /// Every raster column is a fixed-size list of its numeric type marked as the canonical
    /// `arrow.fixed_shape_tensor` with its row-major shape, so that other readers need no
    /// decoder; and it survives a Parquet round trip with that marking.
    #[test]
    fn raster_columns_are_fixed_shape_tensors_of_their_documented_shape() {
        use crate::columns::{EXTENSION_METADATA_KEY, EXTENSION_NAME_KEY, FIXED_SHAPE_TENSOR};
        use crate::parquet_io::{decode_parquet, encode_parquet, WriteOptions};
        let ctx = ctx();
        let a = reach(&ctx, &[4, 5]);
        let rows = vec![geodesic_row(&a, 0, vec![1.0, 0.0], f32::INFINITY, vec![2, PRED_NONE])];
        let opts = WriteOptions { row_group_rows: 8, zstd_level: 1 };
        let bytes = encode_parquet(&GeodesicRow::to_batch(&rows, &ctx).unwrap(), "test", opts).unwrap();
        let batch = decode_parquet(bytes).unwrap();
        for (name, dt) in
            [("d_w", arrow_schema::DataType::Float32), ("d_m", arrow_schema::DataType::Float32), ("pred", arrow_schema::DataType::UInt8)]
        {
            let field = batch.schema().field_with_name(name).unwrap().clone();
            assert_eq!(field.metadata().get(EXTENSION_NAME_KEY).map(String::as_str), Some(FIXED_SHAPE_TENSOR));
            let shape = field.metadata().get(EXTENSION_METADATA_KEY).unwrap();
            assert_eq!(shape, r#"{"shape":[5,9],"dim_names":["x_fwd","y_lft"]}"#);
            match field.data_type() {
                arrow_schema::DataType::FixedSizeList(item, 45) => assert_eq!(item.data_type(), &dt, "{name}"),
                other => panic!("{name} is {other}"),
            }
        }
        assert_eq!(GeodesicRow::from_batch(&batch, &ctx).unwrap(), rows);
        let field = FieldRow {
            episode_id: "e".into(),
            frame_idx: 0,
            slot: 0,
            candidate: 0,
            field: FieldValues::F16(CellValues::dense(vec![f16::from_f32(0.5); 90], 2).unwrap()),
        };
        let batch = FieldRow::to_batch(std::slice::from_ref(&field), &ctx).unwrap();
        let meta = batch.schema().field_with_name("field").unwrap().metadata().clone();
        assert_eq!(meta[EXTENSION_METADATA_KEY], r#"{"shape":[5,9,2],"dim_names":["x_fwd","y_lft","component"]}"#);
        assert_eq!(FieldRow::from_batch(&batch, &ctx).unwrap(), vec![field]);
    }

    #[test]
    fn inconsistent_geodesic_rasters_are_errors_naming_what_is_wrong() {
        let ctx = ctx();
        let a = reach(&ctx, &[4, 5]);
        let read = |row: GeodesicRow| GeodesicRow::from_batch(&GeodesicRow::to_batch(&[row], &ctx).unwrap(), &ctx).unwrap_err().to_string();
        let unreachable_cell = read(geodesic_row(&a, 0, vec![1.0, f32::INFINITY], f32::INFINITY, vec![0, 0]));
        assert!(unreachable_cell.contains("reachable_cells is 2 but d_w has 1 finite cells"), "{unreachable_cell}");
        let d_m_off_the_set = read(geodesic_row(&a, 0, vec![1.0, 0.0], 7.0, vec![2, PRED_NONE]));
        assert!(d_m_off_the_set.contains("d_m: cell 0 holds 7.0 where inf is expected"), "{d_m_off_the_set}");
        let bad_code = read(geodesic_row(&a, 0, vec![1.0, 0.0], f32::INFINITY, vec![9, PRED_NONE]));
        assert!(bad_code.contains("pred holds code 9 at cell 4"), "{bad_code}");
        // Cell 4 is in row 0: code 4 steps to row -1; cell 5's code 0 steps to cell 14, not reachable.
        let off_the_raster = read(geodesic_row(&a, 0, vec![1.0, 0.0], f32::INFINITY, vec![4, PRED_NONE]));
        assert!(off_the_raster.contains("pred code 4 at cell 4 leads off the reachable cells"), "{off_the_raster}");
        let off_the_set = read(geodesic_row(&a, 0, vec![0.0, 1.0], f32::INFINITY, vec![PRED_NONE, 0]));
        assert!(off_the_set.contains("pred code 0 at cell 5 leads off"), "{off_the_set}");
    }
}
