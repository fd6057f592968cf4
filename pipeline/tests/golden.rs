//! The golden dataset of the current format version: `cofls build` of the embedded default bundle
//! with the default config must reproduce, byte for byte, the manifest committed under
//! `tests/golden/format-<SCHEMA_VERSION>/` (it holds the BLAKE3 of every input and output file,
//! so equal manifests mean equal datasets). This is what "same bytes on a fresh clone" means; see
//! that directory's README for when and how to regenerate it.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::PathBuf;

use cofls_pipeline::default_bundle::ensure_default_bundle;
use cofls_pipeline::store::OutputLayout;
use common::*;
use serde_json::Value;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../tests/golden/format-{}", cofls_schemas::SCHEMA_VERSION))
}

/// Leaf values of a JSON document by path (`a.b[3].c`).
fn leaves(v: &Value, path: String, out: &mut BTreeMap<String, String>) {
    match v {
        Value::Object(m) => m.iter().for_each(|(k, x)| leaves(x, format!("{path}.{k}"), out)),
        Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| leaves(x, format!("{path}[{i}]"), out)),
        other => {
            out.insert(path, other.to_string());
        }
    }
}

fn differences(golden: &[u8], built: &[u8]) -> Vec<String> {
    let parse = |b: &[u8]| {
        let mut m = BTreeMap::new();
        leaves(&serde_json::from_slice(b).unwrap(), String::new(), &mut m);
        m
    };
    let (g, b) = (parse(golden), parse(built));
    let keys: std::collections::BTreeSet<&String> = g.keys().chain(b.keys()).collect();
    keys.into_iter().filter(|k| g.get(*k) != b.get(*k)).map(|k| format!("{k}: golden {:?}, built {:?}", g.get(k), b.get(k))).collect()
}

#[test]
fn default_build_reproduces_the_golden_manifest() {
    let out = scratch("golden");
    let bundle = ensure_default_bundle(&OutputLayout::new(&out)).unwrap();
    run_build(&bundle, &out, &config(""), 2);
    let built = std::fs::read(out.join("manifest.json")).unwrap();
    let golden_path = golden_dir().join("manifest.json");
    let golden = std::fs::read(&golden_path)
        .unwrap_or_else(|e| panic!("no golden manifest for this format version: {e}: {}", golden_path.display()));
    if built != golden {
        let diff = differences(&golden, &built);
        panic!(
            "the default build differs from {} in {} values (first 25 below). If the change is intended (new output \
             semantics: bump the VERSION of the stages concerned or SCHEMA_VERSION; a new compiler version; a \
             physical writer change), regenerate it as its README says.\n{}",
            golden_path.display(),
            diff.len(),
            diff.iter().take(25).cloned().collect::<Vec<_>>().join("\n")
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
