//! `cofls status`: per stage and shard, whether the recorded output is fresh or why a build would
//! recompute it (CODE, CONFIG, UPSTREAM, INPUT, MISSING, CORRUPT), without building anything.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use cofls_manifests::{stage_key, Cause, KeyParts, StageShardEntry};

use crate::build::{config_hashes, decide, prepare, upstream_keys};
use crate::config::ResolvedConfig;
use crate::error::PipelineError;
use crate::manifest::load_previous_entries;
use crate::registry::STAGES;
use crate::store::OutputLayout;

pub struct StatusReport {
    /// (stage, shard, cause) with `None` = fresh, in DAG then shard order.
    pub rows: Vec<(&'static str, u32, Option<Cause>)>,
}

impl StatusReport {
    pub fn all_fresh(&self) -> bool {
        self.rows.iter().all(|r| r.2.is_none())
    }

    pub fn lines(&self) -> Vec<String> {
        let mut out = Vec::new();
        for def in &STAGES {
            let rows: Vec<_> = self.rows.iter().filter(|r| r.0 == def.name).collect();
            let fresh = rows.iter().filter(|r| r.2.is_none()).count();
            let mut causes: BTreeMap<Cause, Vec<u32>> = BTreeMap::new();
            for r in &rows {
                if let Some(c) = r.2 {
                    causes.entry(c).or_default().push(r.1);
                }
            }
            let stale: Vec<String> = causes.iter().map(|(c, shards)| format!("{c} {}", shards.len())).collect();
            out.push(format!(
                "{:<9} fresh {:>4}  stale {:>4}{}",
                def.name,
                fresh,
                rows.len() - fresh,
                if stale.is_empty() { String::new() } else { format!(" ({})", stale.join(", ")) }
            ));
            for (c, shards) in causes {
                let list: Vec<String> = shards.iter().map(|s| format!("{s:05}")).collect();
                out.push(format!("  {c}: shards {}", list.join(" ")));
            }
        }
        out
    }
}

pub fn status(bundle: &Path, out: &OutputLayout, config: ResolvedConfig) -> Result<StatusReport, PipelineError> {
    let (run, shards) = prepare(bundle, out, config, "stat-cache.json")?;
    let previous = load_previous_entries(out);
    let hashes = config_hashes(&run.config);
    let mut rows = Vec::new();
    for shard in &shards {
        // Keys as a build would compute them: reused entries keep theirs, stale ones get new keys.
        let mut done: BTreeMap<&'static str, Arc<StageShardEntry>> = BTreeMap::new();
        for def in &STAGES {
            let ups = upstream_keys(def, &done);
            let cfg_hash = hashes.get(def.name).copied().unwrap_or_default();
            let key = stage_key(def.name, def.version, &cfg_hash, &ups, &shard.fingerprint);
            let parts =
                KeyParts { version: def.version, config_hash: &cfg_hash, upstream_keys: &ups, input_fingerprint: &shard.fingerprint };
            let prev = previous.get(&(def.name.to_string(), shard.index));
            let cause = decide(&run, def, prev, &parts, &key).err();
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
            entry.key = key.to_hex();
            done.insert(def.name, Arc::new(entry));
            rows.push((def.name, shard.index, cause));
        }
    }
    run.stat_cache.save();
    Ok(StatusReport { rows })
}
