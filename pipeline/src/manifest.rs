//! Assembling, writing and reading manifests, part manifests of shard runs, and merging parts.

use std::collections::BTreeMap;
use std::sync::Arc;

use cofls_manifests::{aggregate_counts, Digest, Manifest, NameVersion, ShardInfo, StageEntry, StageShardEntry};
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;
use crate::plan::Shard;
use crate::registry::STAGES;
use crate::store::{write_atomic, OutputLayout};
use crate::work::RunContext;

pub const COMPILER_NAME: &str = "cofls";

fn raster_json(run: &RunContext) -> serde_json::Value {
    serde_json::from_str(&run.tables.geometry.to_metadata_json()).unwrap_or(serde_json::Value::Null)
}

/// The manifest of a dataset from its (stage, shard) entries. A single build and a merge of
/// part builds both go through here, so they give the same bytes.
pub fn assemble_manifest(
    run: &RunContext,
    shards: &[Shard],
    entries: &BTreeMap<(String, u32), Arc<StageShardEntry>>,
    hashes: &BTreeMap<&'static str, Digest>,
) -> Result<Manifest, PipelineError> {
    let shard_infos = shards
        .iter()
        .map(|s| ShardInfo {
            index: s.index,
            episodes: s.units.iter().map(|&u| format!("{}/{}", run.index.units[u].split, run.index.units[u].episode_id)).collect(),
            input_fingerprint: s.fingerprint.to_hex(),
        })
        .collect();
    let stages = STAGES
        .iter()
        .map(|def| {
            let mut list: Vec<StageShardEntry> =
                entries.iter().filter(|((st, _), _)| st == def.name).map(|(_, e)| e.as_ref().clone()).collect();
            list.sort_by_key(|e| e.shard);
            let entry = StageEntry {
                version: def.version,
                config_hash: hashes.get(def.name).map(Digest::to_hex).unwrap_or_default(),
                upstream: def.upstream.iter().map(|u| u.to_string()).collect(),
                shards: list,
            };
            (def.name.to_string(), entry)
        })
        .collect::<BTreeMap<_, _>>();
    let counts = aggregate_counts(stages.values().flat_map(|s| s.shards.iter()));
    Ok(Manifest {
        format: NameVersion { name: cofls_schemas::FORMAT_NAME.to_string(), version: cofls_schemas::SCHEMA_VERSION.to_string() },
        compiler: NameVersion { name: COMPILER_NAME.to_string(), version: env!("CARGO_PKG_VERSION").to_string() },
        config: run.config.to_json(),
        raster: raster_json(run),
        inputs: run.index.files.clone(),
        shards: shard_infos,
        stages,
        counts,
    })
}

pub fn write_manifest(out: &OutputLayout, manifest: &Manifest) -> Result<(), PipelineError> {
    let text = manifest.to_canonical_json().map_err(|e| PipelineError::Build(e.to_string()))?;
    write_atomic(&out.manifest(), text.as_bytes())
}

pub fn read_manifest(out: &OutputLayout) -> Result<Manifest, PipelineError> {
    let path = out.manifest();
    let text = std::fs::read_to_string(&path)
        .map_err(|e| PipelineError::io_err(e, "cannot read the manifest (has this directory been built?)", &path))?;
    Manifest::from_json(&text).map_err(|e| PipelineError::io(format!("malformed manifest ({e})"), &path))
}

/// Entries a build may reuse: those of the manifest, overridden by the journal (entries written
/// by an interrupted build after the manifest) and by part manifests of shard runs.
pub fn load_previous_entries(out: &OutputLayout) -> BTreeMap<(String, u32), StageShardEntry> {
    let mut map = BTreeMap::new();
    if let Ok(m) = read_manifest(out) {
        insert_entries(&mut map, &m);
    }
    for p in PartManifest::read_all(out) {
        insert_entries(&mut map, &p.manifest);
    }
    let journal = out.private_dir().join("journal");
    for f in crate::build::list_files(&journal) {
        if let Some(e) = std::fs::read(&f).ok().and_then(|b| serde_json::from_slice::<StageShardEntry>(&b).ok()) {
            if let Some(stage) = f.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()) {
                map.insert((stage, e.shard), e);
            }
        }
    }
    map
}

fn insert_entries(map: &mut BTreeMap<(String, u32), StageShardEntry>, m: &Manifest) {
    for (stage, s) in &m.stages {
        for e in &s.shards {
            map.insert((stage.clone(), e.shard), e.clone());
        }
    }
}

/// The manifest of one part of a shard run: the full manifest shape, holding only the part's
/// shards' entries.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PartManifest {
    pub part: u32,
    pub parts: u32,
    pub manifest: Manifest,
}

impl PartManifest {
    pub fn file_name(part: u32, parts: u32) -> String {
        format!("part-{part}-of-{parts}.json")
    }

    pub fn write(&self, out: &OutputLayout) -> Result<(), PipelineError> {
        let value = serde_json::to_value(self).map_err(|e| PipelineError::Build(e.to_string()))?;
        let text = serde_json::to_string_pretty(&value).map_err(|e| PipelineError::Build(e.to_string()))?;
        write_atomic(&out.parts_dir().join(Self::file_name(self.part, self.parts)), text.as_bytes())
    }

    pub fn read_all(out: &OutputLayout) -> Vec<PartManifest> {
        crate::build::list_files(&out.parts_dir())
            .iter()
            .filter_map(|f| std::fs::read(f).ok().and_then(|b| serde_json::from_slice(&b).ok()))
            .collect()
    }
}

/// Combines the complete set of part manifests in `out/parts/` into `out/manifest.json`.
/// Refuses a missing part and parts built with different configs, inputs or versions.
pub fn merge(out: &OutputLayout) -> Result<Manifest, PipelineError> {
    let parts = PartManifest::read_all(out);
    let first = parts.first().ok_or_else(|| PipelineError::io("no part manifests to merge", &out.parts_dir()))?;
    let n = first.parts;
    let mut by_part: BTreeMap<u32, &PartManifest> = BTreeMap::new();
    for p in &parts {
        if p.parts != n {
            return Err(PipelineError::Build(format!("parts disagree on the number of parts ({} and {})", n, p.parts)));
        }
        by_part.insert(p.part, p);
    }
    if let Some(missing) = (0..n).find(|i| !by_part.contains_key(i)) {
        let name = PartManifest::file_name(missing, n);
        return Err(PipelineError::io(
            format!("part {missing} of {n} is missing; run `cofls build --shard {missing}/{n}` first"),
            &out.parts_dir().join(name),
        ));
    }
    let base = &first.manifest;
    for p in by_part.values() {
        let m = &p.manifest;
        let what = if m.config != base.config {
            Some("configs")
        } else if m.inputs != base.inputs || m.shards != base.shards {
            Some("inputs")
        } else if m.compiler != base.compiler || m.format != base.format || stage_versions(m) != stage_versions(base) {
            Some("compiler or stage versions")
        } else {
            None
        };
        if let Some(what) = what {
            return Err(PipelineError::Build(format!(
                "part {} of {n} was built with different {what} than part {}; rebuild it",
                p.part, first.part
            )));
        }
    }
    let mut merged = base.clone();
    for (name, stage) in merged.stages.iter_mut() {
        let mut all: Vec<StageShardEntry> =
            by_part.values().flat_map(|p| p.manifest.stages.get(name).map(|s| s.shards.clone()).unwrap_or_default()).collect();
        all.sort_by_key(|e| e.shard);
        if all.len() != base.shards.len() || all.iter().enumerate().any(|(i, e)| e.shard as usize != i) {
            return Err(PipelineError::Build(format!("stage {name}: the parts do not cover every shard exactly once")));
        }
        stage.shards = all;
    }
    merged.counts = aggregate_counts(merged.stages.values().flat_map(|s| s.shards.iter()));
    let max = merged.config.pointer("/pipeline/max_reject_fraction").and_then(serde_json::Value::as_f64).unwrap_or(1.0);
    crate::losses::LossSummary::of_manifest(&merged).check_reject_fraction(max, false)?;
    write_manifest(out, &merged)?;
    let _ = std::fs::remove_dir_all(out.private_dir().join("journal"));
    Ok(merged)
}

fn stage_versions(m: &Manifest) -> Vec<(String, u32, String)> {
    m.stages.iter().map(|(k, s)| (k.clone(), s.version, s.config_hash.clone())).collect()
}
