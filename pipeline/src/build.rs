//! The DAG runner: decides per (stage, shard) whether the recorded output can be reused (same
//! key, file intact) or must be recomputed, runs the shards in parallel, writes every file
//! atomically with a journal entry after it, and writes the manifest last.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use cofls_manifests::{config_hash, key_change, stage_key, Cause, Digest, KeyParts, Manifest, OutputFile, StageShardEntry};
use cofls_schemas::parquet_io::write_parquet_chunks;
use cofls_schemas::SchemaError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::ResolvedConfig;
use crate::error::PipelineError;
use crate::inputs::{BundleIndex, InputLoss};
use crate::losses::{account_losses, LossSummary};
use crate::manifest::{assemble_manifest, load_previous_entries, write_manifest, PartManifest};
use crate::plan::{in_part, plan_shards, Shard};
use crate::progress::Progress;
use crate::registry::{EncodeRows, StageDef, StageOutput, STAGES};
use crate::store::{remove_stale_tmp, write_atomic, write_atomic_with, OutputLayout, StatCache};
use crate::work::{Part, RunContext, ShardWork};

pub struct BuildOptions {
    pub bundle: PathBuf,
    pub out: PathBuf,
    pub config: ResolvedConfig,
    pub threads: usize,
    /// `Some((i, n))` builds only part i of n (round-robin over shards) and writes a part manifest.
    pub part: Option<(u32, u32)>,
    pub progress: bool,
    /// Build and write the dataset whatever it loses: input files that take out a whole split or
    /// scene (without it, such a bundle fails before anything is written), and more rejected
    /// episodes or frames than `pipeline.max_reject_fraction`. The losses are still reported.
    pub keep_going: bool,
}

/// What happened to one (stage, shard).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    pub stage: String,
    pub shard: u32,
    /// `None` when reused.
    pub cause: Option<String>,
    pub compute_s: f64,
    pub write_s: f64,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTally {
    pub recomputed: u32,
    pub reused: u32,
    pub causes: BTreeMap<String, u32>,
    /// Worker time spent computing and writing (encode + file) this stage's shards.
    pub compute_s: f64,
    pub write_s: f64,
}

/// The record of a build (not part of the dataset): per stage, what was recomputed and why.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct BuildReport {
    pub stages: BTreeMap<String, StageTally>,
    pub decisions: Vec<Decision>,
    pub shards: u32,
    pub counts: serde_json::Value,
    pub manifest_written: bool,
    pub part: Option<(u32, u32)>,
    /// Peak resident memory of the build process.
    pub peak_rss_bytes: Option<u64>,
    /// What the build lost, and what it did not serve.
    pub losses: LossSummary,
}

impl BuildReport {
    /// One line per stage, in DAG order.
    pub fn summary_lines(&self) -> Vec<String> {
        STAGES
            .iter()
            .filter_map(|s| self.stages.get(s.name).map(|t| (s.name, t)))
            .map(|(name, t)| {
                let causes: Vec<String> = t.causes.iter().map(|(c, n)| format!("{c} {n}")).collect();
                let why = if causes.is_empty() { String::new() } else { format!(" ({})", causes.join(", ")) };
                format!(
                    "{name:<9} recomputed {:>4}  reused {:>4}  compute {:>7.2} s  write {:>6.2} s{why}",
                    t.recomputed, t.reused, t.compute_s, t.write_s
                )
            })
            .collect()
    }
}

/// The entry and decision of every stage of one shard, in DAG order.
type ShardDone = Vec<(Arc<StageShardEntry>, Decision)>;

/// The per-stage config hashes of a config.
/// Each stage's config hash covers its own section, the write options and the writer's version,
/// which change the bytes of every file it writes (so a changed `[output]` or encoding rewrites
/// them, as a clean build would).
pub fn config_hashes(config: &ResolvedConfig) -> BTreeMap<&'static str, Digest> {
    config_hashes_with_writer(config, cofls_schemas::WRITER_VERSION)
}

fn config_hashes_with_writer(config: &ResolvedConfig, writer: u32) -> BTreeMap<&'static str, Digest> {
    let c = config.get();
    let output = serde_json::to_value(&c.output).unwrap_or(serde_json::Value::Null);
    STAGES
        .iter()
        .map(|s| (s.name, config_hash(s.name, &serde_json::json!({"stage": (s.config)(c), "output": output, "writer": writer}))))
        .collect()
}

/// A run ready to start: its context, the shard plan, and the input files that take out a
/// whole split or scene.
pub struct Prepared {
    pub run: RunContext,
    pub shards: Vec<Shard>,
    pub losses: Vec<InputLoss>,
}

/// Prepares a run: the bundle index, the shard plan, the context and every scene loaded (so a
/// broken scene is known before anything runs). Reads only.
pub fn prepare(bundle: &Path, out: &OutputLayout, config: ResolvedConfig, cache: StatCache) -> Result<Prepared, PipelineError> {
    let index = BundleIndex::open(bundle, &cache)?;
    let shards = plan_shards(&index, config.get().pipeline.episodes_per_shard);
    let run = RunContext::new(index, config, out.clone(), cache)?;
    let mut losses = run.index.split_losses.clone();
    losses.extend(run.index.scene_losses(&run.scenes));
    losses.sort_by(|a, b| (&a.scope, &a.file).cmp(&(&b.scope, &b.file)));
    Ok(Prepared { run, shards, losses })
}

fn lock_name(part: Option<(u32, u32)>) -> String {
    match part {
        None => "build.lock".to_string(),
        Some((i, n)) => format!("build-part-{i}-of-{n}.lock"),
    }
}

/// Holds an exclusive lock on the output directory (or on one part of it) for the build.
fn acquire_lock(out: &OutputLayout, part: Option<(u32, u32)>) -> Result<std::fs::File, PipelineError> {
    let dir = out.private_dir();
    std::fs::create_dir_all(&dir).map_err(|e| PipelineError::io_err(e, "cannot create", &dir))?;
    let path = dir.join(lock_name(part));
    let f = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .map_err(|e| PipelineError::io_err(e, "cannot open lock", &path))?;
    f.try_lock().map_err(|_| PipelineError::io("another cofls build is running on this output directory", &path))?;
    Ok(f)
}

pub fn build(opts: BuildOptions) -> Result<BuildReport, PipelineError> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(opts.threads.max(1)).build().map_err(|e| PipelineError::Build(e.to_string()))?;
    pool.install(|| build_in_pool(&opts))
}

fn build_in_pool(opts: &BuildOptions) -> Result<BuildReport, PipelineError> {
    let out = OutputLayout::new(&opts.out);
    let cache_name = match opts.part {
        None => "stat-cache.json".to_string(),
        Some((i, n)) => format!("stat-cache-part-{i}-of-{n}.json"),
    };
    let Prepared { run, shards, losses } =
        prepare(&opts.bundle, &out, opts.config.clone(), StatCache::load(out.private_dir().join(cache_name)))?;
    for loss in &losses {
        tracing::warn!("{loss}");
    }
    if !losses.is_empty() && !opts.keep_going {
        return Err(PipelineError::InputsLost { files: losses.len() });
    }
    let _lock = acquire_lock(&out, opts.part)?;
    let previous = load_previous_entries(&out);
    let selected: Vec<&Shard> = shards.iter().filter(|s| in_part(s.index, opts.part)).collect();
    let own = |p: &Path| opts.part.is_none() || owned_by_part(p, opts.part);
    remove_stale_tmp(&out.root, &own);
    let hashes = config_hashes(&run.config);
    let progress = Progress::new(opts.progress, (selected.len() * STAGES.len()) as u64);
    let results: Vec<Result<ShardDone, PipelineError>> =
        selected.par_iter().map(|shard| process_shard(&run, shard, &previous, &hashes, &progress)).collect();
    progress.finish();
    let mut done: Vec<(Arc<StageShardEntry>, Decision)> = Vec::new();
    for r in results {
        done.extend(r?);
    }
    run.stat_cache.save();
    let mut report = tally(&done, selected.len() as u32, opts.part);
    let entries: BTreeMap<(String, u32), Arc<StageShardEntry>> =
        done.iter().map(|(e, d)| ((d.stage.clone(), e.shard), e.clone())).collect();
    let manifest = assemble_manifest(&run, &shards, &entries, &hashes)?;
    report.counts = manifest.counts.clone();
    report.losses = account_losses(&run, &entries, &losses)?;
    match opts.part {
        Some((i, n)) => {
            let part = PartManifest { part: i, parts: n, manifest };
            part.write(&out)?;
        }
        None => {
            report.losses.check_reject_fraction(run.config.get().pipeline.max_reject_fraction, opts.keep_going)?;
            write_manifest(&out, &manifest)?;
            report.manifest_written = true;
            finish_full_build(&out, &manifest);
        }
    }
    report.peak_rss_bytes = crate::bench::peak_rss_bytes();
    write_report(&out, &report);
    Ok(report)
}

/// Whether a (temporary) file under data/ belongs to a shard of this part.
fn owned_by_part(p: &Path, part: Option<(u32, u32)>) -> bool {
    let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let shard = name.strip_prefix("part-").and_then(|r| r.get(..5)).and_then(|d| d.parse::<u32>().ok());
    shard.is_some_and(|s| in_part(s, part))
}

fn tally(done: &[(Arc<StageShardEntry>, Decision)], shards: u32, part: Option<(u32, u32)>) -> BuildReport {
    let mut report = BuildReport { shards, part, ..Default::default() };
    for (_, d) in done {
        let t = report.stages.entry(d.stage.clone()).or_default();
        t.compute_s += d.compute_s;
        t.write_s += d.write_s;
        match &d.cause {
            None => t.reused += 1,
            Some(c) => {
                t.recomputed += 1;
                *t.causes.entry(c.clone()).or_default() += 1;
            }
        }
    }
    report.decisions = done.iter().map(|(_, d)| d.clone()).collect();
    report.decisions.sort_by(|a, b| (a.shard, &a.stage).cmp(&(b.shard, &b.stage)));
    report
}

fn write_report(out: &OutputLayout, report: &BuildReport) {
    if let Ok(bytes) = serde_json::to_vec_pretty(report) {
        let _ = write_atomic(&out.build_record(), &bytes);
    }
}

/// After the manifest is in place: the journal is no longer needed, and files no manifest names
/// (e.g. shards of a larger earlier build) are removed.
fn finish_full_build(out: &OutputLayout, manifest: &Manifest) {
    let _ = std::fs::remove_dir_all(out.private_dir().join("journal"));
    let listed: std::collections::BTreeSet<PathBuf> = manifest.files().iter().map(|f| out.abs(&f.file)).collect();
    for f in list_files(&out.data_dir()) {
        if !listed.contains(&f) {
            let _ = std::fs::remove_file(&f);
        }
    }
}

/// Every regular file under `dir`, sorted.
pub fn list_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return out };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(list_files(&p));
        } else {
            out.push(p);
        }
    }
    out.sort();
    out
}

/// Whether a recorded entry's files are all present and intact (by size and BLAKE3, via the
/// stat cache); the cause if not.
pub fn check_files(run: &RunContext, def: &StageDef, prev: &StageShardEntry) -> Option<Cause> {
    for table in def.tables {
        let Some(f) = prev.files.get(*table) else { return Some(Cause::Missing) };
        let path = run.out.abs(&f.file);
        match run.stat_cache.hash_file(&path) {
            Err(_) => return Some(Cause::Missing),
            Ok((bytes, d)) if bytes != f.bytes || d.to_hex() != f.blake3 => return Some(Cause::Corrupt),
            Ok(_) => {}
        }
    }
    None
}

/// Reuse the previous entry, or the cause that forces a recompute.
pub fn decide<'p>(
    run: &RunContext,
    def: &StageDef,
    prev: Option<&'p StageShardEntry>,
    parts: &KeyParts<'_>,
    key: &Digest,
) -> Result<&'p StageShardEntry, Cause> {
    let Some(prev) = prev else { return Err(Cause::Missing) };
    if let Some(c) = key_change(prev, parts, key) {
        return Err(c);
    }
    match check_files(run, def, prev) {
        Some(c) => Err(c),
        None => Ok(prev),
    }
}

/// What the key of one (stage, shard) is made of, and the key.
pub struct ShardKey {
    pub key: Digest,
    pub version: u32,
    pub config_hash: Digest,
    pub upstream_keys: Vec<Digest>,
    pub input_fingerprint: Digest,
}

impl ShardKey {
    /// The key of `def` on `shard` as a build computes it, given the current entries of the
    /// shard's upstream stages (reused or recomputed) and the stages' config hashes.
    pub fn of(
        def: &StageDef,
        shard: &Shard,
        done: &BTreeMap<&'static str, Arc<StageShardEntry>>,
        hashes: &BTreeMap<&'static str, Digest>,
    ) -> Self {
        let upstream_keys: Vec<Digest> =
            def.upstream.iter().map(|u| done.get(u).and_then(|e| Digest::from_hex(&e.key)).unwrap_or_default()).collect();
        let config_hash = hashes.get(def.name).copied().unwrap_or_default();
        let key = stage_key(def.name, def.version, &config_hash, &upstream_keys, &shard.fingerprint);
        Self { key, version: def.version, config_hash, upstream_keys, input_fingerprint: shard.fingerprint }
    }

    pub fn parts(&self) -> KeyParts<'_> {
        KeyParts {
            version: self.version,
            config_hash: &self.config_hash,
            upstream_keys: &self.upstream_keys,
            input_fingerprint: &self.input_fingerprint,
        }
    }
}

fn process_shard(
    run: &RunContext,
    shard: &Shard,
    previous: &BTreeMap<(String, u32), StageShardEntry>,
    hashes: &BTreeMap<&'static str, Digest>,
    progress: &Progress,
) -> Result<ShardDone, PipelineError> {
    let mut work = ShardWork::new(run, shard);
    let mut out = Vec::new();
    for (k, def) in STAGES.iter().enumerate() {
        let key = ShardKey::of(def, shard, &work.entries, hashes);
        let prev = previous.get(&(def.name.to_string(), shard.index));
        let (mut compute_s, mut write_s) = (0.0, 0.0);
        let (entry, cause) = match decide(run, def, prev, &key.parts(), &key.key) {
            Ok(prev) => (Arc::new(prev.clone()), None),
            Err(cause) => {
                let started = Instant::now();
                let output = (def.run)(&mut work)?;
                compute_s = started.elapsed().as_secs_f64();
                let entry = write_outputs(run, def, shard, &key, output)?;
                write_s = started.elapsed().as_secs_f64() - compute_s;
                (Arc::new(entry), Some(cause.as_str().to_string()))
            }
        };
        work.entries.insert(def.name, entry.clone());
        let later: Vec<Part> = STAGES[k + 1..].iter().flat_map(|s| s.reads.iter().copied()).collect();
        work.data.keep_only(&later);
        out.push((entry, Decision { stage: def.name.to_string(), shard: shard.index, cause, compute_s, write_s }));
        progress.step(def.name, shard.index);
    }
    Ok(out)
}

/// Rows converted to Arrow at a time while a table is encoded.
const WRITE_CHUNK_ROWS: usize = 64;

fn write_table(run: &RunContext, rows: &dyn EncodeRows, created_by: &str, sink: &mut (dyn Write + Send)) -> Result<(), SchemaError> {
    let n = rows.num_rows();
    let chunk = |start: usize| rows.to_batch(start..(start + WRITE_CHUNK_ROWS).min(n), &run.tables);
    let first = chunk(0)?;
    let rest = (WRITE_CHUNK_ROWS..n).step_by(WRITE_CHUNK_ROWS).map(chunk);
    write_parquet_chunks(&first, rest, created_by, run.write, sink).map(|_| ())
}

fn write_outputs(
    run: &RunContext,
    def: &StageDef,
    shard: &Shard,
    key: &ShardKey,
    output: StageOutput,
) -> Result<StageShardEntry, PipelineError> {
    let mut files = BTreeMap::new();
    let created_by = cofls_schemas::created_by();
    for t in output.tables {
        let rel = OutputLayout::data_rel(&t.table, shard.index);
        let path = run.out.abs(&rel);
        let table_error = |e: SchemaError| PipelineError::Table { table: t.table.clone(), shard: shard.index, message: e.to_string() };
        let written = write_atomic_with(&path, |sink| write_table(run, &*t.rows, &created_by, sink).map_err(table_error))?;
        run.stat_cache.record_written(&path, written.digest);
        files.insert(
            t.table.clone(),
            OutputFile { file: rel, rows: t.rows.num_rows() as u64, bytes: written.bytes, blake3: written.digest.to_hex() },
        );
    }
    let entry = StageShardEntry {
        shard: shard.index,
        key: key.key.to_hex(),
        version: def.version,
        config_hash: key.config_hash.to_hex(),
        input_fingerprint: key.input_fingerprint.to_hex(),
        upstream_keys: key.upstream_keys.iter().map(Digest::to_hex).collect(),
        files,
        counts: output.counts,
    };
    let journal = run.out.journal_file(def.name, shard.index);
    let bytes = serde_json::to_vec(&entry).map_err(|e| PipelineError::Build(e.to_string()))?;
    write_atomic(&journal, &bytes)?;
    Ok(entry)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    /// A new writer version changes every stage's key, so that files in the old encoding are
    /// rewritten rather than reused.
    #[test]
    fn the_writer_version_is_in_every_stage_key() {
        let config = Config::default().resolve().unwrap();
        let (now, next) = (config_hashes(&config), config_hashes_with_writer(&config, cofls_schemas::WRITER_VERSION + 1));
        assert_eq!(now.len(), STAGES.len());
        for (stage, hash) in &now {
            assert_ne!(Some(hash), next.get(stage), "{stage}");
        }
    }
}
