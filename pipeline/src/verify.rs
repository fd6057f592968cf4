//! `cofls verify`: re-hash every dataset file against the manifest (no stat cache: every byte is
//! read) and report missing, changed and unlisted files.

use std::collections::BTreeSet;

use crate::build::list_files;
use crate::error::PipelineError;
use crate::manifest::read_manifest;
use crate::store::{hash_path, OutputLayout};

#[derive(Debug, Default)]
pub struct VerifyReport {
    pub checked: usize,
    pub missing: Vec<String>,
    /// (file, what differs)
    pub mismatched: Vec<(String, String)>,
    pub extra: Vec<String>,
}

impl VerifyReport {
    pub fn ok(&self) -> bool {
        self.missing.is_empty() && self.mismatched.is_empty() && self.extra.is_empty()
    }

    pub fn lines(&self) -> Vec<String> {
        let mut out: Vec<String> = Vec::new();
        out.extend(self.missing.iter().map(|f| format!("MISSING  {f}")));
        out.extend(self.mismatched.iter().map(|(f, why)| format!("CORRUPT  {f}: {why}")));
        out.extend(self.extra.iter().map(|f| format!("EXTRA    {f}: not listed in the manifest")));
        out.push(if self.ok() {
            format!("ok: {} files match the manifest", self.checked)
        } else {
            format!(
                "FAILED: {} files checked, {} missing, {} corrupt, {} extra",
                self.checked,
                self.missing.len(),
                self.mismatched.len(),
                self.extra.len()
            )
        });
        out
    }
}

pub fn verify(out: &OutputLayout) -> Result<VerifyReport, PipelineError> {
    let manifest = read_manifest(out)?;
    let mut report = VerifyReport::default();
    let mut listed = BTreeSet::new();
    for f in manifest.files() {
        let path = out.abs(&f.file);
        listed.insert(path.clone());
        report.checked += 1;
        match std::fs::metadata(&path) {
            Err(_) => report.missing.push(f.file.clone()),
            Ok(m) if m.len() != f.bytes => {
                report.mismatched.push((f.file.clone(), format!("{} bytes, manifest says {}", m.len(), f.bytes)))
            }
            Ok(_) => match hash_path(&path) {
                Err(e) => report.mismatched.push((f.file.clone(), format!("unreadable ({e})"))),
                Ok(d) if d.to_hex() != f.blake3 => report.mismatched.push((f.file.clone(), "BLAKE3 differs from the manifest".to_string())),
                Ok(_) => {}
            },
        }
    }
    for path in list_files(&out.data_dir()) {
        if !listed.contains(&path) {
            report.extra.push(path.strip_prefix(&out.root).unwrap_or(&path).to_string_lossy().into_owned());
        }
    }
    Ok(report)
}
