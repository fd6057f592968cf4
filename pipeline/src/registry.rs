//! The stage registry: each stage's name, code version, upstream stages, output tables, config
//! and adapter (which gathers its typed inputs from the shard's working set, calls the pure stage
//! function in parallel over frames, and returns typed output batches). The runner iterates this
//! list in order and knows nothing else about the stages.

use std::collections::{BTreeMap, HashMap};
use std::ops::Range;
use std::sync::Arc;

use arrow_array::RecordBatch;
use cofls_bundle::replay::read_replay;
use cofls_bundle::{BundleError, ReasonCode};
use cofls_schemas::{EpisodeRow, FieldRow, FrameRow, GeodesicRow, RejectRow, SchemaError, Table, TableContext, TargetRow};
use cofls_stages::bev::{bev_frame, BevScratch};
use cofls_stages::expand::expand_frame;
use cofls_stages::field::{field_row, FieldScratch};
use cofls_stages::geodesic::{geodesic_frame, GeodesicScratch};
use cofls_stages::ingest::{ingest_episode, EpisodeSources, IngestedEpisode, SourceFiles};
use cofls_stages::targets::target_row;
use cofls_stages::{bev, expand, field, geodesic, ingest, targets};
use rayon::prelude::*;
use serde_json::Value;

use crate::config::Config;
use crate::error::PipelineError;
use crate::inputs::EpisodeUnit;
use crate::work::{rows, Part, ShardWork};

/// Rows of an output table, converted to Arrow a chunk at a time while the file is written (so
/// a shard's table never exists twice in memory, as typed rows and as Arrow arrays).
pub trait EncodeRows: Send + Sync {
    fn num_rows(&self) -> usize;
    fn to_batch(&self, range: Range<usize>, ctx: &TableContext) -> Result<RecordBatch, SchemaError>;
}

impl<T: Table + Send + Sync> EncodeRows for Vec<T> {
    fn num_rows(&self) -> usize {
        self.len()
    }

    fn to_batch(&self, range: Range<usize>, ctx: &TableContext) -> Result<RecordBatch, SchemaError> {
        T::to_batch(&self[range], ctx)
    }
}

/// One output table of a (stage, shard).
pub struct TableRows {
    pub table: String,
    pub rows: Arc<dyn EncodeRows>,
}

#[derive(Default)]
pub struct StageOutput {
    pub tables: Vec<TableRows>,
    pub counts: BTreeMap<String, u64>,
}

pub type RunFn = fn(&mut ShardWork<'_>) -> Result<StageOutput, PipelineError>;

pub struct StageDef {
    pub name: &'static str,
    pub version: u32,
    pub upstream: &'static [&'static str],
    /// The parts of the shard's working set the adapter reads (so the runner can free the rest).
    pub reads: &'static [Part],
    /// Output table ids (a stage's rejects are `rejects/<stage>`).
    pub tables: &'static [&'static str],
    pub config: fn(&Config) -> Value,
    pub run: RunFn,
}

fn json<T: serde::Serialize>(v: &T) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// The stage DAG in topological order.
pub const STAGES: [StageDef; 6] = [
    StageDef {
        name: ingest::NAME,
        version: ingest::VERSION,
        upstream: &[],
        reads: &[],
        tables: &["episodes", "frames", "rejects/ingest"],
        config: |c| json(&c.ingest),
        run: run_ingest,
    },
    StageDef {
        name: expand::NAME,
        version: expand::VERSION,
        upstream: &["ingest"],
        reads: &[Part::Frames, Part::Obs],
        tables: &["slots", "rejects/expand"],
        config: |c| json(&c.expand),
        run: run_expand,
    },
    StageDef {
        name: bev::NAME,
        version: bev::VERSION,
        upstream: &["ingest"],
        reads: &[Part::Frames, Part::Obs],
        tables: &["bev", "rejects/bev"],
        config: |c| json(&c.bev),
        run: run_bev,
    },
    StageDef {
        name: geodesic::NAME,
        version: geodesic::VERSION,
        upstream: &["expand", "bev"],
        reads: &[Part::Frames, Part::Slots, Part::Bev],
        tables: &["geodesic", "rejects/geodesic"],
        config: |c| json(&c.geodesic),
        run: run_geodesic,
    },
    StageDef {
        name: field::NAME,
        version: field::VERSION,
        upstream: &["geodesic", "bev"],
        reads: &[Part::Geodesic],
        tables: &["fields"],
        config: |c| json(&c.field),
        run: run_field,
    },
    StageDef {
        name: targets::NAME,
        version: targets::VERSION,
        upstream: &["geodesic", "expand", "ingest"],
        reads: &[Part::Geodesic, Part::Slots, Part::Frames],
        tables: &["targets"],
        config: |c| json(&c.targets),
        run: run_targets,
    },
];

pub fn stage_def(name: &str) -> Option<&'static StageDef> {
    STAGES.iter().find(|s| s.name == name)
}

fn output<T: Table + Send + Sync + 'static>(table: &str, rows: Arc<Vec<T>>) -> TableRows {
    TableRows { table: table.to_string(), rows }
}

/// Counts rejects by reason (`rejects.<reason>`) and by what each takes out
/// (`rejects_<level>.<reason>`, see [`reject_level`]).
fn count_rejects(counts: &mut BTreeMap<String, u64>, rejects: &[RejectRow]) {
    count_by(counts, "rejects", rejects.iter().map(|r| r.reason.as_str()));
    for level in RejectLevel::ALL {
        let of_level = rejects.iter().filter(|r| reject_level(r) == level).map(|r| r.reason.as_str());
        count_by(counts, &format!("rejects_{}", level.as_str()), of_level);
    }
}

/// What a reject row takes out of the dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum RejectLevel {
    /// A whole input file whose episodes cannot be listed (an unreadable episode file).
    File,
    /// An episode and all its frames.
    Episode,
    /// One frame of an episode.
    Frame,
    /// One candidate instruction of a frame: a normal part of expansion (candidates whose goal
    /// is not navigable or not reachable are dropped; backups take their slots).
    Candidate,
}

impl RejectLevel {
    pub const ALL: [RejectLevel; 4] = [Self::File, Self::Episode, Self::Frame, Self::Candidate];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::File => "file",
            Self::Episode => "episode",
            Self::Frame => "frame",
            Self::Candidate => "candidate",
        }
    }
}

/// What a reject row takes out: candidate reasons are candidate-level whether or not the
/// candidate got a number in the pool (expand drops some before ranking), the others by the
/// keys the row carries.
pub fn reject_level(r: &RejectRow) -> RejectLevel {
    let candidate_reason =
        matches!(ReasonCode::parse(&r.reason), Some(ReasonCode::CandidateNoNavigableGoal | ReasonCode::CandidateGoalUnreachable));
    if candidate_reason {
        return RejectLevel::Candidate;
    }
    match (&r.episode_id, r.frame_idx, r.candidate) {
        (_, _, Some(_)) => RejectLevel::Candidate,
        (_, Some(_), None) => RejectLevel::Frame,
        (Some(_), None, None) => RejectLevel::Episode,
        (None, None, None) => RejectLevel::File,
    }
}

/// Adds `{prefix}.{value}` counts of `values` (tallied by borrowed value first: one key string
/// per distinct value, not per row).
fn count_by<'a>(counts: &mut BTreeMap<String, u64>, prefix: &str, values: impl Iterator<Item = &'a str>) {
    let mut tally: BTreeMap<&str, u64> = BTreeMap::new();
    for v in values {
        *tally.entry(v).or_default() += 1;
    }
    for (v, n) in tally {
        *counts.entry(format!("{prefix}.{v}")).or_default() += n;
    }
}

// ---------------------------------------------------------------------------------------------
// 1 ingest

fn unit_reject(unit: &EpisodeUnit, reason: ReasonCode, message: String, file: String) -> IngestedEpisode {
    IngestedEpisode {
        rejects: vec![RejectRow {
            stage: ingest::NAME.to_string(),
            split: unit.split.clone(),
            episode_id: Some(unit.episode_id.clone()),
            frame_idx: None,
            candidate: None,
            reason: reason.as_str().to_string(),
            message,
            file: Some(file),
        }],
        ..Default::default()
    }
}

fn bundle_reject(unit: &EpisodeUnit, e: &BundleError, root: &std::path::Path) -> IngestedEpisode {
    let rel = e.path.strip_prefix(root).unwrap_or(&e.path).to_string_lossy().into_owned();
    unit_reject(unit, e.reason, e.message.clone(), rel)
}

/// Reads everything one episode needs and runs the pure ingest on it; every failure to read is
/// a reject of the episode naming the file.
fn ingest_unit(work: &ShardWork<'_>, unit: &EpisodeUnit) -> IngestedEpisode {
    let run = work.run;
    let root = &run.index.layout.root;
    let ep_rel = format!("episodes/{}.json.gz", unit.split);
    let ep = match &unit.record {
        Ok(ep) => ep,
        Err(m) => return unit_reject(unit, ReasonCode::EpisodesFileUnreadable, m.clone(), ep_rel),
    };
    let Some(sources) = run.index.splits.get(&unit.split) else {
        return unit_reject(unit, ReasonCode::EpisodesFileUnreadable, "split sources missing".into(), ep_rel);
    };
    let gt = match (&sources.gt, sources.gt_entry(&unit.episode_id)) {
        (Err(e), _) => return bundle_reject(unit, e, root),
        (Ok(_), None) => {
            return unit_reject(
                unit,
                ReasonCode::GtEntryMissing,
                "the ground-truth file has no entry for this episode".into(),
                sources.gt_rel.clone(),
            )
        }
        (Ok(_), Some(Err(m))) => return unit_reject(unit, ReasonCode::GtFileUnreadable, m.clone(), sources.gt_rel.clone()),
        (Ok(_), Some(Ok(g))) => g,
    };
    let annotation = match (&sources.subinstructions, sources.annotation(run.index.meta.dataset, ep)) {
        (Err(e), _) => return bundle_reject(unit, e, root),
        (Ok(_), None) => {
            let m = "the sub-instruction file has no annotation for this episode's path".to_string();
            return unit_reject(unit, ReasonCode::SubinstructionsMissing, m, sources.subinstructions_rel.clone());
        }
        (Ok(_), Some(Err(m))) => return unit_reject(unit, ReasonCode::ChunksInvalid, m.clone(), sources.subinstructions_rel.clone()),
        (Ok(_), Some(Ok(a))) => a,
    };
    if let Err(e) = run.scenes.get(&run.index.layout, &unit.scene) {
        return bundle_reject(unit, &e, root);
    }
    let replay_rel = unit.replay_rel();
    let replay = match read_replay(&root.join(&replay_rel)) {
        Ok(r) => r,
        Err(e) => return bundle_reject(unit, &e, root),
    };
    let src = EpisodeSources {
        split: &unit.split,
        scene: &unit.scene,
        meta: &run.index.meta,
        episode: ep,
        gt,
        annotation,
        replay: &replay,
        files: SourceFiles { gt: &sources.gt_rel, subinstructions: &sources.subinstructions_rel, replay: &replay_rel },
    };
    ingest_episode(&src, &run.config.get().ingest)
}

fn run_ingest(work: &mut ShardWork<'_>) -> Result<StageOutput, PipelineError> {
    let w: &ShardWork<'_> = work;
    let units: Vec<&EpisodeUnit> = w.shard.units.iter().map(|&u| &w.run.index.units[u]).collect();
    let results: Vec<IngestedEpisode> = units.par_iter().map(|u| ingest_unit(w, u)).collect();
    let mut episodes: Vec<EpisodeRow> = Vec::new();
    let mut frames: Vec<FrameRow> = Vec::new();
    let mut obs = Vec::new();
    let mut rejects: Vec<RejectRow> = if w.shard.carries_file_rejects { w.run.index.file_rejects.clone() } else { Vec::new() };
    let mut counts = BTreeMap::new();
    counts.insert("input_episodes".to_string(), units.len() as u64);
    if w.shard.carries_file_rejects && !w.run.index.unserved.is_empty() {
        counts.insert("episodes_not_served".to_string(), w.run.index.unserved.len() as u64);
    }
    for r in results {
        if r.episode.is_none() {
            *counts.entry("episodes_rejected".to_string()).or_default() += 1;
        }
        episodes.extend(r.episode);
        frames.extend(r.frames);
        obs.extend(r.obs);
        rejects.extend(r.rejects);
    }
    counts.insert("episodes".to_string(), episodes.len() as u64);
    counts.insert("frames".to_string(), frames.len() as u64);
    count_by(&mut counts, "official_actions", frames.iter().map(|f| action_name(f.action)));
    count_rejects(&mut counts, &rejects);
    let (episodes, frames) = (Arc::new(episodes), Arc::new(frames));
    let tables = vec![output("episodes", episodes.clone()), output("frames", frames.clone()), output("rejects/ingest", Arc::new(rejects))];
    work.data.episodes = Some(episodes);
    work.data.frames = Some(frames);
    work.data.obs = Some(Arc::new(obs));
    Ok(StageOutput { tables, counts })
}

pub fn action_name(a: u8) -> &'static str {
    match a {
        0 => "stop",
        1 => "forward",
        2 => "turn_left",
        3 => "turn_right",
        _ => "invalid",
    }
}

// ---------------------------------------------------------------------------------------------
// 2 expand

fn run_expand(work: &mut ShardWork<'_>) -> Result<StageOutput, PipelineError> {
    work.need_obs()?;
    let w: &ShardWork<'_> = work;
    let (frames, obs) = (rows(&w.data.frames), rows(&w.data.obs));
    let run = w.run;
    let results: Vec<Result<expand::FrameExpansion, BundleError>> = frames
        .par_iter()
        .zip(obs)
        .map(|(f, o)| {
            let scene = run.scenes.get(&run.index.layout, &f.scene)?;
            Ok(expand_frame(f, &o.semantic, &o.depth_mm, &scene, &run.expand))
        })
        .collect();
    let mut slots = Vec::new();
    let mut rejects = Vec::new();
    for r in results {
        let r = r?;
        slots.extend(r.slots);
        rejects.extend(r.rejects);
    }
    let mut counts = BTreeMap::new();
    counts.insert("candidates".to_string(), slots.len() as u64);
    count_by(&mut counts, "candidates_by_family", slots.iter().map(|s| s.family.as_str()));
    count_rejects(&mut counts, &rejects);
    let slots = Arc::new(slots);
    let tables = vec![output("slots", slots.clone()), output("rejects/expand", Arc::new(rejects))];
    work.data.slots = Some(slots);
    Ok(StageOutput { tables, counts })
}

// ---------------------------------------------------------------------------------------------
// 3 bev

fn run_bev(work: &mut ShardWork<'_>) -> Result<StageOutput, PipelineError> {
    work.need_obs()?;
    let w: &ShardWork<'_> = work;
    let (frames, obs) = (rows(&w.data.frames), rows(&w.data.obs));
    let run = w.run;
    let results: Vec<Result<Result<cofls_schemas::BevRow, RejectRow>, BundleError>> = frames
        .par_iter()
        .zip(obs)
        .map_init(BevScratch::default, |s, (f, o)| {
            let scene = run.scenes.get(&run.index.layout, &f.scene)?;
            Ok(bev_frame(f, &o.depth_mm, &scene.nav, &run.bev, s))
        })
        .collect();
    let mut bevs = Vec::new();
    let mut rejects = Vec::new();
    for r in results {
        match r? {
            Ok(b) => bevs.push(b),
            Err(rj) => rejects.push(rj),
        }
    }
    let mut counts = BTreeMap::new();
    counts.insert("bev_frames".to_string(), bevs.len() as u64);
    count_rejects(&mut counts, &rejects);
    let bevs = Arc::new(bevs);
    let tables = vec![output("bev", bevs.clone()), output("rejects/bev", Arc::new(rejects))];
    work.data.bev = Some(bevs);
    Ok(StageOutput { tables, counts })
}

// ---------------------------------------------------------------------------------------------
// 4 geodesic

/// Index ranges of consecutive rows with the same (episode, frame); each frame's rows are
/// contiguous (stages write them frame by frame).
fn frame_groups<'a, T>(rows: &'a [T], key: impl Fn(&'a T) -> (&'a str, u32)) -> HashMap<(&'a str, u32), std::ops::Range<usize>> {
    let mut out = HashMap::new();
    let mut start = 0;
    for i in 1..=rows.len() {
        if i == rows.len() || key(&rows[i]) != key(&rows[start]) {
            let (e, f) = key(&rows[start]);
            let earlier = out.insert((e, f), start..i);
            debug_assert!(earlier.is_none(), "rows of frame {e} {f} are not contiguous");
            start = i;
        }
    }
    out
}

fn run_geodesic(work: &mut ShardWork<'_>) -> Result<StageOutput, PipelineError> {
    work.need_bev()?;
    work.need_slots()?;
    work.need_frames()?;
    let w: &ShardWork<'_> = work;
    let (bevs, slots, frames) = (rows(&w.data.bev), rows(&w.data.slots), rows(&w.data.frames));
    let splits: HashMap<&str, &str> = frames.iter().map(|f| (f.episode_id.as_str(), f.split.as_str())).collect();
    let groups = frame_groups(slots, |s| (s.episode_id.as_str(), s.frame_idx));
    let run = w.run;
    let cfg = run.config.get();
    let results: Vec<geodesic::FrameGeodesics> = bevs
        .par_iter()
        .map_init(GeodesicScratch::default, |s, b| {
            let cands = groups.get(&(b.episode_id.as_str(), b.frame_idx)).map_or(&[][..], |r| &slots[r.clone()]);
            let split = splits.get(b.episode_id.as_str()).copied().unwrap_or("");
            geodesic_frame(b, cands, split, cfg.expand.k_slots, &run.tables.geometry, &cfg.geodesic, s)
        })
        .collect();
    let mut geo: Vec<GeodesicRow> = Vec::new();
    let mut rejects = Vec::new();
    let mut unfilled = 0u64;
    for r in results {
        unfilled += u64::from(r.rows.len() < cfg.expand.k_slots);
        geo.extend(r.rows);
        rejects.extend(r.rejects);
    }
    let mut counts = BTreeMap::from([("frames_with_unfilled_slots".to_string(), unfilled)]);
    counts.insert("slots".to_string(), geo.len() as u64);
    count_by(&mut counts, "slots_by_family", geo.iter().map(|g| g.family.as_str()));
    let stop_snapped = geo.iter().filter(|g| g.stop_snapped).count() as u64;
    if stop_snapped > 0 {
        counts.insert("stop_snapped".to_string(), stop_snapped);
    }
    count_rejects(&mut counts, &rejects);
    let geo = Arc::new(geo);
    let tables = vec![output("geodesic", geo.clone()), output("rejects/geodesic", Arc::new(rejects))];
    work.data.geodesic = Some(geo);
    Ok(StageOutput { tables, counts })
}

// ---------------------------------------------------------------------------------------------
// 5 field

fn run_field(work: &mut ShardWork<'_>) -> Result<StageOutput, PipelineError> {
    work.need_geodesic()?;
    let w: &ShardWork<'_> = work;
    let geo = rows(&w.data.geodesic);
    let run = w.run;
    let cfg = &run.config.get().field;
    let fields: Vec<FieldRow> = geo
        .par_iter()
        .map_init(FieldScratch::default, |s, g| field_row(g, &run.tables.geometry, cfg, s))
        .collect::<Result<_, _>>()
        .map_err(|e| PipelineError::Table { table: "fields".to_string(), shard: w.shard.index, message: e.to_string() })?;
    let counts = BTreeMap::from([("fields".to_string(), fields.len() as u64)]);
    Ok(StageOutput { tables: vec![output("fields", Arc::new(fields))], counts })
}

// ---------------------------------------------------------------------------------------------
// 6 targets

fn run_targets(work: &mut ShardWork<'_>) -> Result<StageOutput, PipelineError> {
    work.need_geodesic()?;
    work.need_slots()?;
    work.need_frames()?;
    let w: &ShardWork<'_> = work;
    let (geo, slots, frames) = (rows(&w.data.geodesic), rows(&w.data.slots), rows(&w.data.frames));
    let actions: HashMap<(&str, u32), u8> = frames.iter().map(|f| ((f.episode_id.as_str(), f.frame_idx), f.action)).collect();
    let groups = frame_groups(slots, |s| (s.episode_id.as_str(), s.frame_idx));
    let run = w.run;
    let cfg = &run.config.get().targets;
    let targets: Vec<TargetRow> = geo
        .par_iter()
        .map(|g| {
            let action = actions.get(&(g.episode_id.as_str(), g.frame_idx)).copied().unwrap_or(0);
            let frame_slots = groups.get(&(g.episode_id.as_str(), g.frame_idx)).map_or(&[][..], |r| &slots[r.clone()]);
            let text = frame_slots.iter().find(|s| s.candidate == g.candidate).map_or("", |s| s.instruction.as_str());
            target_row(g, text, action, &run.tables.geometry, cfg)
        })
        .collect();
    let mut counts = BTreeMap::from([("targets".to_string(), targets.len() as u64)]);
    count_by(&mut counts, "actions", targets.iter().map(|t| t.action.map_or("none", action_name)));
    let not_eligible = targets.iter().filter(|t| !t.training_eligible).count() as u64;
    if not_eligible > 0 {
        counts.insert("targets_not_eligible".to_string(), not_eligible);
    }
    Ok(StageOutput { tables: vec![output("targets", Arc::new(targets))], counts })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_by_value_add_up_under_their_prefix() {
        let mut counts = BTreeMap::from([("rejects.a".to_string(), 2u64), ("other".to_string(), 7)]);
        count_by(&mut counts, "rejects", ["b", "a", "b", "b"].into_iter());
        count_by(&mut counts, "empty", std::iter::empty());
        let want = BTreeMap::from([("other".to_string(), 7u64), ("rejects.a".to_string(), 3), ("rejects.b".to_string(), 3)]);
        assert_eq!(counts, want);
    }

    #[test]
    fn frame_groups_are_the_runs_of_equal_keys() {
        let rows = [("e1", 0u32), ("e1", 0), ("e1", 1), ("e2", 0), ("e2", 0), ("e2", 0)];
        let groups = frame_groups(&rows, |r| (r.0, r.1));
        let want = HashMap::from([(("e1", 0u32), 0..2), (("e1", 1), 2..3), (("e2", 0), 3..6)]);
        assert_eq!(groups, want);
        assert!(frame_groups(&[] as &[(&str, u32)], |r| (r.0, r.1)).is_empty());
    }
}
