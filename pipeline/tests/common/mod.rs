//! Helpers shared by the pipeline's integration tests.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use cofls_pipeline::build::{build, BuildOptions, BuildReport};
use cofls_pipeline::config::{Config, ResolvedConfig};
use cofls_pipeline::manifest::read_manifest;
use cofls_pipeline::store::OutputLayout;
use cofls_schemas::parquet_io::decode_parquet;
use cofls_schemas::{Table, TableContext};

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cofls-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn small_synth_options(seed: u64) -> cofls_synth::SynthOptions {
    cofls_synth::SynthOptions { scenes: 2, episodes: 4, seed, ..Default::default() }
}

pub fn synth(dir: &Path, opts: &cofls_synth::SynthOptions) -> cofls_synth::SynthReport {
    cofls_synth::write_synthetic_bundle(dir, opts).unwrap()
}

pub fn config(toml: &str) -> ResolvedConfig {
    Config::parse_toml(toml).unwrap().resolve().unwrap()
}

pub fn run_build(bundle: &Path, out: &Path, config: &ResolvedConfig, threads: usize) -> BuildReport {
    try_build(bundle, out, config, threads, false).unwrap()
}

/// A build that may fail, optionally going past inputs that take out whole splits or scenes.
pub fn try_build(
    bundle: &Path,
    out: &Path,
    config: &ResolvedConfig,
    threads: usize,
    keep_going: bool,
) -> Result<BuildReport, cofls_pipeline::error::PipelineError> {
    build(BuildOptions {
        bundle: bundle.to_path_buf(),
        out: out.to_path_buf(),
        config: config.clone(),
        threads,
        part: None,
        progress: false,
        keep_going,
    })
}

/// Every file of a dataset directory except the private `.cofls/` and `parts/`, by relative path.
pub fn dataset_bytes(out: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut map = BTreeMap::new();
    collect(out, out, &mut map);
    map
}

fn collect(root: &Path, dir: &Path, map: &mut BTreeMap<String, Vec<u8>>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().flatten().collect();
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let p = e.path();
        let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
        if rel.starts_with(".cofls") || rel.starts_with("parts") {
            continue;
        }
        if p.is_dir() {
            collect(root, &p, map);
        } else {
            map.insert(rel, std::fs::read(&p).unwrap());
        }
    }
}

/// Asserts two dataset directories hold the same files with the same bytes.
pub fn assert_same_dataset(a: &Path, b: &Path) {
    let (x, y) = (dataset_bytes(a), dataset_bytes(b));
    let (kx, ky): (Vec<&String>, Vec<&String>) = (x.keys().collect(), y.keys().collect());
    assert_eq!(kx, ky, "different file sets");
    for (k, v) in &x {
        assert!(v == &y[k], "{k} differs between {} and {}", a.display(), b.display());
    }
}

/// All rows of a table, shard by shard, as listed in the manifest.
pub fn read_table<T: Table>(out: &Path, table: &str, ctx: &TableContext) -> Vec<T> {
    let layout = OutputLayout::new(out);
    let m = read_manifest(&layout).unwrap();
    let mut files: Vec<String> =
        m.files().iter().filter(|f| f.file.starts_with(&format!("data/{table}/"))).map(|f| f.file.clone()).collect();
    files.sort();
    files
        .iter()
        .flat_map(|f| {
            let batch = decode_parquet(std::fs::read(layout.abs(f)).unwrap()).unwrap();
            T::from_batch(&batch, ctx).unwrap()
        })
        .collect()
}

/// The table context of a built dataset (default config, default sensor).
pub fn default_context(config: &ResolvedConfig) -> TableContext {
    let c = config.get();
    TableContext {
        geometry: cofls_schemas::RasterGeometry::new(c.bev.x_max_m, c.bev.res_m, 90f64.to_radians(), c.field.v_norm).unwrap(),
        field_dtype: match c.field.dtype {
            cofls_stages::field::StoredDtype::F16 => cofls_schemas::FieldDtype::F16,
            cofls_stages::field::StoredDtype::F32 => cofls_schemas::FieldDtype::F32,
        },
        trajectory_points: c.targets.trajectory_points,
    }
}
