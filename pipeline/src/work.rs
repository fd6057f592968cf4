//! The context of a build run and the per-shard working set: typed rows of every table, computed
//! in this run or loaded from the shard's existing file when a downstream stage needs them.

use std::collections::BTreeMap;
use std::sync::Arc;

use cofls_manifests::StageShardEntry;
use cofls_schemas::parquet_io::{decode_parquet, WriteOptions};
use cofls_schemas::{BevRow, EpisodeRow, FieldDtype, FrameRow, GeodesicRow, RasterGeometry, SlotRow, Table, TableContext};
use cofls_stages::bev::BevContext;
use cofls_stages::camera::Camera;
use cofls_stages::expand::ExpandContext;
use cofls_stages::field::StoredDtype;
use cofls_stages::ingest::FrameObs;
use rayon::prelude::*;

use crate::config::ResolvedConfig;
use crate::error::PipelineError;
use crate::inputs::{BundleIndex, SceneCache};
use crate::plan::Shard;
use crate::store::{OutputLayout, StatCache};

/// Everything shared by the shards of one build.
pub struct RunContext {
    pub index: BundleIndex,
    pub config: ResolvedConfig,
    pub out: OutputLayout,
    pub tables: TableContext,
    pub write: WriteOptions,
    pub scenes: SceneCache,
    pub bev: BevContext,
    pub expand: ExpandContext,
    pub camera: Camera,
    pub stat_cache: StatCache,
}

/// The raster geometry of a config and bundle.
pub fn raster_geometry(config: &ResolvedConfig, index: &BundleIndex) -> Result<RasterGeometry, PipelineError> {
    let c = config.get();
    RasterGeometry::new(c.bev.x_max_m, c.bev.res_m, index.meta.sensor.hfov_deg.to_radians(), c.field.v_norm)
        .map_err(|e| PipelineError::Build(e.to_string()))
}

impl RunContext {
    pub fn new(index: BundleIndex, config: ResolvedConfig, out: OutputLayout, stat_cache: StatCache) -> Result<Self, PipelineError> {
        let geometry = raster_geometry(&config, &index)?;
        let c = config.get();
        let tables = TableContext {
            geometry,
            field_dtype: match c.field.dtype {
                StoredDtype::F16 => FieldDtype::F16,
                StoredDtype::F32 => FieldDtype::F32,
            },
            trajectory_points: c.targets.trajectory_points,
        };
        let camera = Camera::depth_camera(&index.meta.sensor);
        let bev = BevContext::new(geometry, camera, c.bev.clone());
        let expand = ExpandContext { camera, cfg: c.expand.clone() };
        let write = WriteOptions { row_group_rows: c.output.row_group_rows, zstd_level: c.output.zstd_level };
        Ok(Self { index, config, out, tables, write, scenes: SceneCache::default(), bev, expand, camera, stat_cache })
    }
}

/// A part of the working set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Episodes,
    Frames,
    Obs,
    Slots,
    Bev,
    Geodesic,
}

/// The typed tables of one shard held in memory.
#[derive(Default)]
pub struct ShardData {
    pub episodes: Option<Arc<Vec<EpisodeRow>>>,
    pub frames: Option<Arc<Vec<FrameRow>>>,
    /// Decoded depth and semantic images, parallel to `frames`.
    pub obs: Option<Arc<Vec<FrameObs>>>,
    pub slots: Option<Arc<Vec<SlotRow>>>,
    pub bev: Option<Arc<Vec<BevRow>>>,
    pub geodesic: Option<Arc<Vec<GeodesicRow>>>,
}

/// One shard's work: its data and where to load what was not computed in this run.
pub struct ShardWork<'a> {
    pub run: &'a RunContext,
    pub shard: &'a Shard,
    /// The current entry of every stage done so far for this shard (reused or recomputed).
    pub entries: BTreeMap<&'static str, Arc<StageShardEntry>>,
    pub data: ShardData,
}

impl<'a> ShardWork<'a> {
    pub fn new(run: &'a RunContext, shard: &'a Shard) -> Self {
        Self { run, shard, entries: BTreeMap::new(), data: ShardData::default() }
    }

    fn table_error(&self, table: &str, message: String) -> PipelineError {
        PipelineError::Table { table: table.to_string(), shard: self.shard.index, message }
    }

    /// Loads a table of this shard from the file its stage's current entry names.
    pub fn load<T: Table>(&self, stage: &str, table: &str) -> Result<Arc<Vec<T>>, PipelineError> {
        let entry = self.entries.get(stage).ok_or_else(|| self.table_error(table, format!("stage {stage} has no output yet")))?;
        let file = entry.files.get(table).ok_or_else(|| self.table_error(table, "not recorded in the manifest".into()))?;
        let path = self.run.out.abs(&file.file);
        let bytes = std::fs::read(&path).map_err(|e| PipelineError::io_err(e, "cannot read dataset file", &path))?;
        let batch = decode_parquet(bytes).map_err(|e| self.table_error(table, e.to_string()))?;
        T::from_batch(&batch, &self.run.tables).map(Arc::new).map_err(|e| self.table_error(table, e.to_string()))
    }

    pub fn need_frames(&mut self) -> Result<(), PipelineError> {
        if self.data.frames.is_none() {
            self.data.frames = Some(self.load::<FrameRow>("ingest", "frames")?);
        }
        Ok(())
    }

    /// Frames with their decoded observations (decoding the stored PNGs if ingest was reused).
    pub fn need_obs(&mut self) -> Result<(), PipelineError> {
        self.need_frames()?;
        if self.data.obs.is_none() {
            let sensor = &self.run.index.meta.sensor;
            let frames = rows(&self.data.frames);
            let obs: Result<Vec<FrameObs>, String> = frames
                .par_iter()
                .map(|f| {
                    let [w, h] = sensor.depth;
                    let depth = cofls_bundle::images::decode_gray16(&f.depth_png, w, h).map_err(|e| e.to_string())?;
                    let semantic = cofls_bundle::images::decode_gray16(&f.semantic_png, w, h).map_err(|e| e.to_string())?;
                    Ok(FrameObs { depth_mm: depth.data, semantic: semantic.data })
                })
                .collect();
            self.data.obs = Some(Arc::new(obs.map_err(|m| self.table_error("frames", m))?));
        }
        Ok(())
    }

    pub fn need_slots(&mut self) -> Result<(), PipelineError> {
        if self.data.slots.is_none() {
            self.data.slots = Some(self.load::<SlotRow>("expand", "slots")?);
        }
        Ok(())
    }

    pub fn need_bev(&mut self) -> Result<(), PipelineError> {
        if self.data.bev.is_none() {
            self.data.bev = Some(self.load::<BevRow>("bev", "bev")?);
        }
        Ok(())
    }

    pub fn need_geodesic(&mut self) -> Result<(), PipelineError> {
        if self.data.geodesic.is_none() {
            self.data.geodesic = Some(self.load::<GeodesicRow>("geodesic", "geodesic")?);
        }
        Ok(())
    }
}

impl ShardData {
    /// Frees every part no later stage reads (memory is bounded by what is still needed).
    pub fn keep_only(&mut self, needed: &[Part]) {
        let keep = |p: Part| needed.contains(&p);
        clear_unless(&mut self.episodes, keep(Part::Episodes));
        clear_unless(&mut self.frames, keep(Part::Frames));
        clear_unless(&mut self.obs, keep(Part::Obs));
        clear_unless(&mut self.slots, keep(Part::Slots));
        clear_unless(&mut self.bev, keep(Part::Bev));
        clear_unless(&mut self.geodesic, keep(Part::Geodesic));
    }
}

fn clear_unless<T>(part: &mut Option<T>, keep: bool) {
    if !keep {
        *part = None;
    }
}

/// A table of the working set, empty when absent (callers `need_*` it first).
pub fn rows<T>(v: &Option<Arc<Vec<T>>>) -> &[T] {
    v.as_deref().map_or(&[], Vec::as_slice)
}
