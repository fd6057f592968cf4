//! `cofls status`: per stage and shard, whether the recorded output is fresh or why a build would
//! recompute it (CODE, CONFIG, UPSTREAM, INPUT, MISSING, CORRUPT), with the cause named: which
//! config keys changed (old and new values), which input files changed, which upstream stage.
//! Strictly read-only: it writes nothing (no cache, no bundle), whatever it finds.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::Arc;

use cofls_manifests::{Cause, Manifest, StageShardEntry};
use serde_json::Value;

use crate::build::{config_hashes, decide, prepare, Prepared, ShardKey};
use crate::config::ResolvedConfig;
use crate::error::PipelineError;
use crate::inputs::InputLoss;
use crate::manifest::{load_previous_entries, read_manifest};
use crate::plan::Shard;
use crate::registry::{StageDef, STAGES};
use crate::store::{OutputLayout, StatCache};
use crate::work::RunContext;

/// Why one (stage, shard) is stale: its cause and what exactly changed.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub struct Staleness {
    pub cause: Cause,
    pub detail: String,
}

pub struct StatusReport {
    /// (stage, shard, staleness) with `None` = fresh, in DAG then shard order.
    pub rows: Vec<(&'static str, u32, Option<Staleness>)>,
    /// Input files that take out whole splits or scenes (a build fails on them by default).
    pub losses: Vec<InputLoss>,
}

impl StatusReport {
    pub fn all_fresh(&self) -> bool {
        self.rows.iter().all(|r| r.2.is_none())
    }

    pub fn lines(&self) -> Vec<String> {
        let mut out: Vec<String> = self.losses.iter().map(|l| format!("UNREADABLE {l}")).collect();
        for def in &STAGES {
            let rows: Vec<_> = self.rows.iter().filter(|r| r.0 == def.name).collect();
            let fresh = rows.iter().filter(|r| r.2.is_none()).count();
            let mut by_cause: BTreeMap<Cause, usize> = BTreeMap::new();
            let mut by_detail: BTreeMap<&Staleness, Vec<u32>> = BTreeMap::new();
            for (_, shard, st) in &rows {
                if let Some(st) = st {
                    *by_cause.entry(st.cause).or_default() += 1;
                    by_detail.entry(st).or_default().push(*shard);
                }
            }
            let stale: Vec<String> = by_cause.iter().map(|(c, n)| format!("{c} {n}")).collect();
            out.push(format!(
                "{:<9} fresh {:>4}  stale {:>4}{}",
                def.name,
                fresh,
                rows.len() - fresh,
                if stale.is_empty() { String::new() } else { format!(" ({})", stale.join(", ")) }
            ));
            for (st, shards) in by_detail {
                out.push(format!("  {} {}: {}", st.cause, st.detail, shard_list(&shards)));
            }
        }
        out
    }
}

/// "shard 00003" or "shards 00000-00004 00007".
fn shard_list(shards: &[u32]) -> String {
    let mut runs: Vec<String> = Vec::new();
    let mut i = 0;
    while i < shards.len() {
        let mut j = i;
        while j + 1 < shards.len() && shards[j + 1] == shards[j] + 1 {
            j += 1;
        }
        runs.push(if j == i { format!("{:05}", shards[i]) } else { format!("{:05}-{:05}", shards[i], shards[j]) });
        i = j + 1;
    }
    format!("{} {}", if shards.len() == 1 { "shard" } else { "shards" }, runs.join(" "))
}

/// The status of `out` against `bundle` and `config`, computing every key as a build would.
pub fn status(bundle: &Path, out: &OutputLayout, config: ResolvedConfig) -> Result<StatusReport, PipelineError> {
    let cache = StatCache::read_only(out.private_dir().join("stat-cache.json"));
    let Prepared { run, shards, losses } = prepare(bundle, out, config, cache)?;
    let previous = load_previous_entries(out);
    let manifest = read_manifest(out).ok();
    let hashes = config_hashes(&run.config);
    let explain = Explainer { run: &run, manifest: manifest.as_ref(), losses: &losses };
    let mut rows = Vec::new();
    for shard in &shards {
        // Keys as a build would compute them: reused entries keep theirs, stale ones get new keys.
        let mut done: BTreeMap<&'static str, Arc<StageShardEntry>> = BTreeMap::new();
        for def in &STAGES {
            let key = ShardKey::of(def, shard, &done, &hashes);
            let prev = previous.get(&(def.name.to_string(), shard.index));
            let staleness = decide(&run, def, prev, &key.parts(), &key.key)
                .err()
                .map(|cause| Staleness { cause, detail: explain.detail(cause, def, shard, prev, &key, &done) });
            let mut entry = prev.cloned().unwrap_or_else(|| StageShardEntry {
                shard: shard.index,
                key: String::new(),
                version: def.version,
                config_hash: String::new(),
                input_fingerprint: String::new(),
                upstream_keys: Vec::new(),
                files: BTreeMap::new(),
                counts: BTreeMap::new(),
            });
            entry.key = key.key.to_hex();
            done.insert(def.name, Arc::new(entry));
            rows.push((def.name, shard.index, staleness));
        }
    }
    Ok(StatusReport { rows, losses })
}

/// Names what changed behind a cause, from the previous manifest and the current run.
struct Explainer<'a> {
    run: &'a RunContext,
    manifest: Option<&'a Manifest>,
    losses: &'a [InputLoss],
}

impl Explainer<'_> {
    fn detail(
        &self,
        cause: Cause,
        def: &StageDef,
        shard: &Shard,
        prev: Option<&StageShardEntry>,
        key: &ShardKey,
        done: &BTreeMap<&'static str, Arc<StageShardEntry>>,
    ) -> String {
        let Some(prev) = prev else { return "no output recorded yet".to_string() };
        match cause {
            Cause::Missing | Cause::Corrupt => self.damaged_files(def, prev),
            Cause::Code => format!("stage version {} -> {}", prev.version, key.version),
            Cause::Config => self.config_change(def),
            Cause::Input => self.input_change(shard),
            Cause::Upstream => upstream_change(def, prev, done),
        }
    }

    /// The recorded files that are gone or whose content differs from the record.
    fn damaged_files(&self, def: &StageDef, prev: &StageShardEntry) -> String {
        let mut damaged = Vec::new();
        for table in def.tables {
            let Some(f) = prev.files.get(*table) else {
                damaged.push(format!("no {table} file recorded"));
                continue;
            };
            match self.run.stat_cache.hash_file(&self.run.out.abs(&f.file)) {
                Err(_) => damaged.push(format!("{} is gone", f.file)),
                Ok((bytes, d)) if bytes != f.bytes || d.to_hex() != f.blake3 => damaged.push(format!("{} differs from its record", f.file)),
                Ok(_) => {}
            }
        }
        damaged.join(", ")
    }

    /// The keys of the stage's config section and of `[output]` whose values differ from the
    /// previous manifest's.
    fn config_change(&self, def: &StageDef) -> String {
        let Some(old) = self.manifest.map(|m| &m.config) else {
            return "configuration changed (the previous one is not recorded)".to_string();
        };
        let new = self.run.config.to_json();
        let mut changes = Vec::new();
        for section in [def.name, "output"] {
            diff_values(section, old.get(section), new.get(section), &mut changes);
        }
        if changes.is_empty() {
            "the writer's encoding changed".to_string()
        } else {
            changes.join("; ")
        }
    }

    /// The input files of the shard's episodes whose content differs from the previous
    /// manifest's record, or which cannot be read.
    fn input_change(&self, shard: &Shard) -> String {
        let index = &self.run.index;
        let mut files: BTreeSet<String> = BTreeSet::from(["bundle.json".to_string()]);
        for &u in &shard.units {
            let unit = &index.units[u];
            files.insert(format!("episodes/{}.json.gz", unit.split));
            if let Some(sources) = index.splits.get(&unit.split) {
                files.insert(sources.gt_rel.clone());
                files.insert(sources.subinstructions_rel.clone());
            }
            files.insert(format!("scenes/{}/navmesh.obj", unit.scene));
            files.insert(format!("scenes/{}/semantic.json", unit.scene));
            files.insert(unit.replay_rel());
        }
        let old = self.manifest.map(|m| &m.inputs);
        let mut changes = Vec::new();
        for f in &files {
            let (before, now) = (old.and_then(|o| o.get(f)), index.files.get(f));
            match (before, now) {
                (Some(a), Some(b)) if a != b => changes.push(format!("{f} changed")),
                (Some(_), None) => changes.push(format!("{f} was removed")),
                (None, Some(_)) if old.is_some() => changes.push(format!("{f} is new")),
                _ => {}
            }
        }
        for loss in self.losses {
            if files.contains(&loss.file) {
                changes.push(format!("{} is unreadable", loss.file));
            }
        }
        let old_members = self.manifest.and_then(|m| m.shards.iter().find(|s| s.index == shard.index)).map(|s| &s.episodes);
        let members: Vec<String> = shard.units.iter().map(|&u| format!("{}/{}", index.units[u].split, index.units[u].episode_id)).collect();
        if old_members.is_some_and(|m| m != &members) {
            changes.push("the shard holds other episodes".to_string());
        }
        if changes.is_empty() {
            "the shard's episode entries changed".to_string()
        } else {
            changes.join(", ")
        }
    }
}

/// The upstream stages whose current key differs from the one the entry was built on.
fn upstream_change(def: &StageDef, prev: &StageShardEntry, done: &BTreeMap<&'static str, Arc<StageShardEntry>>) -> String {
    let changed: Vec<&str> = def
        .upstream
        .iter()
        .enumerate()
        .filter(|(i, u)| prev.upstream_keys.get(*i).map(String::as_str) != done.get(*u).map(|e| e.key.as_str()))
        .map(|(_, u)| *u)
        .collect();
    format!("{} will be recomputed", changed.join(" and "))
}

/// Appends `section.key: old -> new` for every leaf that differs.
fn diff_values(path: &str, old: Option<&Value>, new: Option<&Value>, out: &mut Vec<String>) {
    match (old, new) {
        (Some(Value::Object(a)), Some(Value::Object(b))) => {
            let keys: BTreeSet<&String> = a.keys().chain(b.keys()).collect();
            for k in keys {
                diff_values(&format!("{path}.{k}"), a.get(k), b.get(k), out);
            }
        }
        (a, b) if a != b => {
            let show = |v: Option<&Value>| v.map_or("(absent)".to_string(), Value::to_string);
            out.push(format!("{path} {} -> {}", show(a), show(b)));
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shard_lists_compact_runs() {
        assert_eq!(shard_list(&[3]), "shard 00003");
        assert_eq!(shard_list(&[0, 1, 2, 4, 6, 7]), "shards 00000-00002 00004 00006-00007");
    }

    #[test]
    fn config_diffs_name_every_changed_leaf() {
        let old = serde_json::json!({"res_m": 0.1, "x_max_m": 5.0, "nested": {"a": 1}});
        let new = serde_json::json!({"res_m": 0.05, "x_max_m": 5.0, "nested": {"a": 2, "b": true}});
        let mut out = Vec::new();
        diff_values("bev", Some(&old), Some(&new), &mut out);
        assert_eq!(out, vec!["bev.nested.a 1 -> 2", "bev.nested.b (absent) -> true", "bev.res_m 0.1 -> 0.05"]);
    }
}
