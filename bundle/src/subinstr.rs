//! Sub-instruction annotations: Fine-Grained R2R (`FGR2R_<split>.json`) and Landmark-RxR
//! (`LandmarkRxR_<split>.json`), both reduced to one form: per instruction, an ordered list of
//! sub-instructions, each with its text and a 0-based inclusive viewpoint range into the path.

use std::collections::BTreeMap;
use std::path::Path;

use cofls_manifests::{hash_json, Digest};
use serde_json::Value;

use crate::error::{BundleError, ReasonCode};
use crate::pylit;
use crate::vlnce::id_string;

/// A sub-instruction: its text (tokens joined by spaces) and its range of path viewpoints,
/// 0-based and inclusive (`start_vp <= end_vp`).
#[derive(Debug, Clone, PartialEq)]
pub struct SubInstruction {
    pub text: String,
    pub start_vp: usize,
    pub end_vp: usize,
}

/// The annotation of one full instruction of a path.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotatedInstruction {
    pub text: String,
    /// `Err` when this instruction's chunks are unusable (the reason, for `rejects`).
    pub subs: Result<Vec<SubInstruction>, String>,
}

/// One annotated path: FG-R2R keys by `path_id`, Landmark-RxR by `instruction_id`.
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotatedPath {
    /// Canonical hash of the raw JSON entry (an input fingerprint).
    pub entry_hash: Digest,
    pub path_len: usize,
    pub instructions: Vec<AnnotatedInstruction>,
}

pub type SubinstructionFile = BTreeMap<String, Result<AnnotatedPath, String>>;

/// Whitespace- and case-normalised text for matching an episode's instruction to its annotation.
pub fn normalize_text(s: &str) -> String {
    s.split_whitespace().map(str::to_lowercase).collect::<Vec<_>>().join(" ")
}

fn read_json(path: &Path) -> Result<Value, BundleError> {
    let reason = ReasonCode::SubinstructionsFileUnreadable;
    let bytes = std::fs::read(path).map_err(|e| BundleError::new(reason, format!("cannot read ({e})"), path))?;
    serde_json::from_slice(&bytes).map_err(|e| BundleError::new(reason, format!("malformed JSON ({e})"), path))
}

/// Reads an FG-R2R file: a list of paths keyed here by `path_id`.
pub fn read_fgr2r(path: &Path) -> Result<SubinstructionFile, BundleError> {
    let root = read_json(path)?;
    let list = root
        .as_array()
        .ok_or_else(|| BundleError::new(ReasonCode::SubinstructionsFileUnreadable, "top level is not a list of paths", path))?;
    let mut out = BTreeMap::new();
    for entry in list {
        let Some(path_id) = entry.get("path_id").and_then(id_string) else { continue };
        out.insert(path_id, parse_fgr2r_path(entry));
    }
    Ok(out)
}

fn parse_fgr2r_path(entry: &Value) -> Result<AnnotatedPath, String> {
    let path_len = entry.get("path").and_then(Value::as_array).ok_or("no \"path\" list")?.len();
    let texts: Vec<String> = serde_json::from_value(entry.get("instructions").cloned().unwrap_or(Value::Null))
        .map_err(|_| "\"instructions\" is not a list of strings")?;
    let new_instr = entry.get("new_instructions").and_then(Value::as_str).ok_or("no \"new_instructions\" string")?;
    let tokens = pylit::parse_nested_strings(new_instr).map_err(|e| format!("new_instructions: {e}"))?;
    let chunks: Vec<Vec<[i64; 2]>> = serde_json::from_value(entry.get("chunk_view").cloned().unwrap_or(Value::Null))
        .map_err(|_| "\"chunk_view\" is not a list of lists of [start, end]")?;
    let instructions = texts
        .into_iter()
        .enumerate()
        .map(|(i, text)| AnnotatedInstruction { text, subs: fgr2r_subs(tokens.get(i), chunks.get(i), path_len) })
        .collect();
    Ok(AnnotatedPath { entry_hash: hash_json("fgr2r-path", entry), path_len, instructions })
}

fn fgr2r_subs(tokens: Option<&Vec<Vec<String>>>, chunks: Option<&Vec<[i64; 2]>>, path_len: usize) -> Result<Vec<SubInstruction>, String> {
    let (Some(tokens), Some(chunks)) = (tokens, chunks) else {
        return Err("this instruction has no chunk_view / new_instructions entry".into());
    };
    if tokens.len() != chunks.len() {
        return Err(format!("{} sub-instructions but {} chunk ranges", tokens.len(), chunks.len()));
    }
    let subs: Vec<SubInstruction> = tokens
        .iter()
        .zip(chunks)
        .map(|(toks, &[s, e])| {
            if s < 1 || e < s || e as usize > path_len {
                return Err(format!("chunk range [{s}, {e}] is not inside 1..={path_len}"));
            }
            Ok(SubInstruction { text: toks.join(" "), start_vp: s as usize - 1, end_vp: e as usize - 1 })
        })
        .collect::<Result<_, _>>()?;
    check_ordered(&subs)?;
    Ok(subs)
}

fn check_ordered(subs: &[SubInstruction]) -> Result<(), String> {
    if subs.is_empty() {
        return Err("no sub-instructions".into());
    }
    for w in subs.windows(2) {
        if w[1].start_vp < w[0].start_vp || w[1].end_vp < w[0].end_vp {
            return Err("sub-instruction ranges go backwards along the path".into());
        }
    }
    Ok(())
}

/// Reads a Landmark-RxR file: a list of instructions keyed here by `instruction_id`, each with
/// `path`, `sub_paths` (viewpoint lists) and `sub_instructions`.
pub fn read_landmark_rxr(path: &Path) -> Result<SubinstructionFile, BundleError> {
    let root = read_json(path)?;
    let list = root
        .as_array()
        .ok_or_else(|| BundleError::new(ReasonCode::SubinstructionsFileUnreadable, "top level is not a list of instructions", path))?;
    let mut out = BTreeMap::new();
    for entry in list {
        let Some(id) = entry.get("instruction_id").and_then(id_string) else { continue };
        out.insert(id, parse_landmark_entry(entry));
    }
    Ok(out)
}

fn parse_landmark_entry(entry: &Value) -> Result<AnnotatedPath, String> {
    let vps: Vec<String> =
        serde_json::from_value(entry.get("path").cloned().unwrap_or(Value::Null)).map_err(|_| "\"path\" is not a list of viewpoint ids")?;
    let sub_paths: Vec<Vec<String>> = serde_json::from_value(entry.get("sub_paths").cloned().unwrap_or(Value::Null))
        .map_err(|_| "\"sub_paths\" is not a list of viewpoint lists")?;
    let sub_texts: Vec<String> = serde_json::from_value(entry.get("sub_instructions").cloned().unwrap_or(Value::Null))
        .map_err(|_| "\"sub_instructions\" is not a list of strings")?;
    let text = entry.get("instruction").and_then(Value::as_str).unwrap_or_default().to_string();
    let subs = landmark_subs(&vps, &sub_paths, &sub_texts);
    Ok(AnnotatedPath {
        entry_hash: hash_json("landmark-rxr", entry),
        path_len: vps.len(),
        instructions: vec![AnnotatedInstruction { text, subs }],
    })
}

/// Locates each sub-path as a contiguous run of the path, searching forward from the previous
/// sub-path's start (consecutive sub-paths share their boundary viewpoint).
fn landmark_subs(vps: &[String], sub_paths: &[Vec<String>], texts: &[String]) -> Result<Vec<SubInstruction>, String> {
    if sub_paths.len() != texts.len() {
        return Err(format!("{} sub_paths but {} sub_instructions", sub_paths.len(), texts.len()));
    }
    let mut from = 0;
    let mut subs = Vec::with_capacity(texts.len());
    for (sp, text) in sub_paths.iter().zip(texts) {
        let first = sp.first().ok_or("an empty sub_path")?;
        let start = (from..vps.len())
            .find(|&i| &vps[i] == first && vps[i..].starts_with(sp))
            .ok_or_else(|| format!("sub_path starting at {first} is not a run of the path"))?;
        subs.push(SubInstruction {
            text: text.split_whitespace().collect::<Vec<_>>().join(" "),
            start_vp: start,
            end_vp: start + sp.len() - 1,
        });
        from = start;
    }
    check_ordered(&subs)?;
    Ok(subs)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn fgr2r_entry_to_zero_based_ranges() {
        let entry = json!({
            "path_id": 5593, "path": ["a", "b", "c", "d", "e"],
            "instructions": ["Exit the bedroom. ", "Second. ", "Third. "],
            "new_instructions": "[[['exit', 'the', 'bedroom'], ['go']], [['x']], [['y'], [\"o'clock\"]]]",
            "chunk_view": [[[1, 3], [3, 5]], [[1, 5]], [[1, 4], [5, 5]]]
        });
        let p = parse_fgr2r_path(&entry).unwrap();
        assert_eq!(p.path_len, 5);
        let subs = p.instructions[0].subs.as_ref().unwrap();
        assert_eq!(subs[0], SubInstruction { text: "exit the bedroom".into(), start_vp: 0, end_vp: 2 });
        assert_eq!(subs[1].start_vp, 2);
        assert_eq!(p.instructions[2].subs.as_ref().unwrap()[1], SubInstruction { text: "o'clock".into(), start_vp: 4, end_vp: 4 });
    }

    #[test]
    fn fgr2r_missing_or_bad_chunks_fail_only_that_instruction() {
        let entry = json!({
            "path_id": 1, "path": ["a", "b"], "instructions": ["A", "B", "C", "D"],
            "new_instructions": "[[['a']], [['b']], [['c']]]",
            "chunk_view": [[[1, 2]], [[0, 2]], [[1, 2]]]
        });
        let p = parse_fgr2r_path(&entry).unwrap();
        assert!(p.instructions[0].subs.is_ok());
        assert!(p.instructions[1].subs.as_ref().unwrap_err().contains("[0, 2]"));
        assert!(p.instructions[3].subs.is_err());
    }

    #[test]
    fn landmark_sub_paths_become_ranges() {
        let vps: Vec<String> = ["a", "b", "c", "d"].iter().map(|s| s.to_string()).collect();
        let sp = vec![vec!["a".to_string(), "b".to_string()], vec!["b".to_string(), "c".to_string(), "d".to_string()]];
        let subs = landmark_subs(&vps, &sp, &["walk  ahead".into(), "stop".into()]).unwrap();
        assert_eq!((subs[0].start_vp, subs[0].end_vp, subs[0].text.as_str()), (0, 1, "walk ahead"));
        assert_eq!((subs[1].start_vp, subs[1].end_vp), (1, 3));
        assert!(landmark_subs(&vps, &[vec!["c".into(), "a".into()]], &["x".into()]).is_err());
    }

    #[test]
    fn normalisation_ignores_case_and_spacing() {
        assert_eq!(normalize_text("Walk  down the Stairs. "), normalize_text("walk down the stairs."));
    }
}
