//! What a build lost, told loudly: every episode an input file took out is a warning on stderr
//! naming the file, the build summary breaks rejects down by stage, reason and what they take out
//! (an episode, a frame, or a candidate instruction, which is a normal part of expansion), and
//! `pipeline.max_reject_fraction` turns too many lost episodes or frames into a failed build.
//!
//! The figures come from the (stage, shard) entries and the ingest rejects tables of the whole
//! dataset, reused shards included, so a rebuild reports the same losses as the build that made
//! them.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::Arc;

use cofls_manifests::StageShardEntry;
use cofls_schemas::parquet_io::decode_parquet;
use cofls_schemas::{RejectRow, Table};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;
use crate::inputs::{plural, InputLoss};
use crate::registry::{RejectLevel, STAGES};
use crate::work::RunContext;

/// Per-reason warnings printed before the rest of that reason is summed up in one line.
const WARNINGS_PER_REASON: usize = 20;

/// The losses of a build, for its summary and its record.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LossSummary {
    /// Served episodes that entered the build.
    pub input_episodes: u64,
    /// Of those, rejected as a whole (all their frames).
    pub episodes_rejected: u64,
    /// Frames of the ingested episodes (kept and rejected).
    pub frames: u64,
    pub frames_rejected: u64,
    /// Candidate instructions dropped during expansion and grounding.
    pub candidates_rejected: u64,
    /// Rejects by stage, then level (`file`, `episode`, `frame`, `candidate`), then reason.
    pub by_stage: BTreeMap<String, BTreeMap<String, BTreeMap<String, u64>>>,
    /// Episodes of the episode files that the bundle does not serve (its `served.json`).
    pub episodes_not_served: u64,
    /// The input files that took out whole splits or scenes.
    pub input_losses: Vec<String>,
}

/// Every ingest reject of the dataset, shard by shard.
fn ingest_rejects(run: &RunContext, entries: &BTreeMap<(String, u32), Arc<StageShardEntry>>) -> Result<Vec<RejectRow>, PipelineError> {
    let mut rows = Vec::new();
    for ((stage, shard), entry) in entries {
        if stage != cofls_stages::ingest::NAME {
            continue;
        }
        let Some(file) = entry.files.get("rejects/ingest") else { continue };
        if file.rows == 0 {
            continue;
        }
        let path = run.out.abs(&file.file);
        let table_error = |message: String| PipelineError::Table { table: "rejects/ingest".into(), shard: *shard, message };
        let bytes = std::fs::read(&path).map_err(|e| PipelineError::io_err(e, "cannot read dataset file", &path))?;
        let batch = decode_parquet(bytes).map_err(|e| table_error(e.to_string()))?;
        rows.extend(RejectRow::from_batch(&batch, &run.tables).map_err(|e| table_error(e.to_string()))?);
    }
    Ok(rows)
}

/// Episode-level ingest rejects, without those a whole-input loss already reported.
fn lost_episodes<'a>(rejects: &'a [RejectRow], losses: &[InputLoss]) -> Vec<&'a RejectRow> {
    let loss_files: BTreeSet<&str> = losses.iter().map(|l| l.file.as_str()).collect();
    rejects
        .iter()
        .filter(|r| crate::registry::reject_level(r) == RejectLevel::Episode)
        .filter(|r| !r.file.as_deref().is_some_and(|f| loss_files.contains(f)))
        .collect()
}

/// Accounts for what a build lost: warns about every episode an input file took out (other
/// than through a whole-input loss, reported before the build), in dataset order, the first few
/// of each reason one by one and the rest in one line; and sums everything up.
pub fn account_losses(
    run: &RunContext,
    entries: &BTreeMap<(String, u32), Arc<StageShardEntry>>,
    losses: &[InputLoss],
) -> Result<LossSummary, PipelineError> {
    let rejects = ingest_rejects(run, entries)?;
    warn_lost_episodes(&lost_episodes(&rejects, losses));
    Ok(LossSummary::from_entries(entries, losses))
}

fn warn_lost_episodes(rows: &[&RejectRow]) {
    let mut by_reason: BTreeMap<&str, Vec<&RejectRow>> = BTreeMap::new();
    for &r in rows {
        by_reason.entry(r.reason.as_str()).or_default().push(r);
    }
    for (reason, rows) in by_reason {
        for r in rows.iter().take(WARNINGS_PER_REASON) {
            let id = r.episode_id.as_deref().unwrap_or("?");
            tracing::warn!("episode {id} of split {} lost: {reason}: {}: {}", r.split, r.message, r.file.as_deref().unwrap_or("-"));
        }
        if rows.len() > WARNINGS_PER_REASON {
            tracing::warn!(
                "... and {} more lost to {reason} (all are listed in data/rejects/ingest)",
                plural(rows.len() - WARNINGS_PER_REASON, "episode")
            );
        }
    }
}

impl LossSummary {
    /// The totals of the (stage, shard) entries' counts.
    fn from_entries(entries: &BTreeMap<(String, u32), Arc<StageShardEntry>>, losses: &[InputLoss]) -> Self {
        let mut s = Self::from_stage_entries(entries.iter().map(|((stage, _), e)| (stage.as_str(), e.as_ref())));
        s.input_losses = losses.iter().map(ToString::to_string).collect();
        s
    }

    /// The totals of a manifest's entries (a merge of part builds checks them).
    pub fn of_manifest(m: &cofls_manifests::Manifest) -> Self {
        Self::from_stage_entries(m.stages.iter().flat_map(|(stage, st)| st.shards.iter().map(move |e| (stage.as_str(), e))))
    }

    fn from_stage_entries<'a>(entries: impl Iterator<Item = (&'a str, &'a StageShardEntry)>) -> Self {
        let mut s = LossSummary::default();
        for (stage, entry) in entries {
            for (key, &n) in &entry.counts {
                match key.as_str() {
                    "input_episodes" => s.input_episodes += n,
                    "episodes_rejected" => s.episodes_rejected += n,
                    "frames" => s.frames += n,
                    "episodes_not_served" => s.episodes_not_served += n,
                    _ => {}
                }
                let Some((group, reason)) = key.split_once('.') else { continue };
                let Some(level) = group.strip_prefix("rejects_") else { continue };
                *s.by_stage
                    .entry(stage.to_string())
                    .or_default()
                    .entry(level.to_string())
                    .or_default()
                    .entry(reason.to_string())
                    .or_default() += n;
                match level {
                    "frame" => s.frames_rejected += n,
                    "candidate" => s.candidates_rejected += n,
                    _ => {}
                }
                // Frames ingest rejected were frames of ingested episodes too.
                if stage == cofls_stages::ingest::NAME && level == "frame" {
                    s.frames += n;
                }
            }
        }
        s
    }

    /// Fails when more than `max` of the episodes or of the frames were rejected; with
    /// `keep_going`, warns instead.
    pub fn check_reject_fraction(&self, max: f64, keep_going: bool) -> Result<(), PipelineError> {
        let fraction = |n: u64, of: u64| n as f64 / of.max(1) as f64;
        let (fe, ff) = (fraction(self.episodes_rejected, self.input_episodes), fraction(self.frames_rejected, self.frames));
        if max >= 1.0 || (fe <= max && ff <= max) {
            return Ok(());
        }
        let what = format!(
            "{} of {} episodes ({:.1} %) and {} of {} frames ({:.1} %) were rejected, more than pipeline.max_reject_fraction = {max} allows",
            self.episodes_rejected,
            self.input_episodes,
            100.0 * fe,
            self.frames_rejected,
            self.frames,
            100.0 * ff
        );
        if keep_going {
            tracing::warn!("{what}; the dataset is written anyway, as --keep-going asks");
            return Ok(());
        }
        Err(PipelineError::Build(format!(
            "{what}; no manifest was written (the rejects are in data/rejects): fix the bundle, raise the fraction in the \
             config, or pass --keep-going to write the dataset anyway"
        )))
    }

    /// The summary's lines about losses: totals, then rejects by stage, level and reason.
    pub fn lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        if self.episodes_not_served > 0 {
            out.push(format!(
                "not served: {} of the episode files are not replayed in this bundle (its served.json says why)",
                plural(self.episodes_not_served as usize, "episode")
            ));
        }
        for loss in &self.input_losses {
            out.push(format!("LOST: {loss}"));
        }
        let candidate_note = if self.candidates_rejected > 0 { " (a normal part of expansion)" } else { "" };
        out.push(format!(
            "rejects: {} of {} and {} of {} lost; {} not grounded{candidate_note}",
            self.episodes_rejected,
            plural(self.input_episodes as usize, "episode"),
            self.frames_rejected,
            plural(self.frames as usize, "frame"),
            plural(self.candidates_rejected as usize, "candidate"),
        ));
        for def in &STAGES {
            let Some(levels) = self.by_stage.get(def.name) else { continue };
            for (level, reasons) in levels {
                for (reason, n) in reasons {
                    out.push(format!("  {:<9} {:<9} {reason:<34} {n:>7}", def.name, level));
                }
            }
        }
        out
    }
}
