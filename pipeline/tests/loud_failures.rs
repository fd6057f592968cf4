//! Damage that loses data is loud: each damaged bundle below fails the build (exit 1) with a
//! warning naming the file and what it takes out, or, with `--keep-going`, builds the rest and
//! counts the loss in the summary. Also: every standard Parquet codec of replay files, `status`
//! that writes nothing and names what changed, and usage errors that exit 2.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;

fn cofls(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cofls")).args(args).output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

/// A bundle of two splits (`train`, and `val` a copy of it with its replays) over two scenes,
/// 8 episodes in all, small images.
fn two_split_bundle(dir: &Path) -> PathBuf {
    let bundle = dir.join("base");
    let o = cofls(&["-q", "synth", "--out", s(&bundle), "--scenes", "2", "--episodes", "4", "--seed", "3", "--image-size", "48"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (a, b) in [("episodes/train.json.gz", "episodes/val.json.gz"), ("episodes/train_gt.json.gz", "episodes/val_gt.json.gz")] {
        std::fs::copy(bundle.join(a), bundle.join(b)).unwrap();
    }
    std::fs::copy(bundle.join("subinstructions/FGR2R_train.json"), bundle.join("subinstructions/FGR2R_val.json")).unwrap();
    copy_dir(&bundle.join("replay/train"), &bundle.join("replay/val"));
    bundle
}

fn gzip(content: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(content).unwrap();
    enc.finish().unwrap()
}

struct Case {
    name: &'static str,
    damage: fn(&Path),
    /// The first warning line holds all of these.
    warning: &'static [&'static str],
    /// Episodes built with --keep-going, and the summary's words for the loss.
    kept_episodes: u64,
    summary: &'static str,
}

fn first_replay(bundle: &Path) -> PathBuf {
    let mut files: Vec<PathBuf> = std::fs::read_dir(bundle.join("replay/train")).unwrap().flatten().map(|e| e.path()).collect();
    files.sort();
    files.remove(0)
}

#[test]
fn damaged_bundles_fail_loudly_or_build_the_rest_with_keep_going() {
    let dir = scratch("loud");
    let base = two_split_bundle(&dir);
    let cases = [
        Case {
            name: "garbage episodes file",
            damage: |b| std::fs::write(b.join("episodes/train.json.gz"), b"\x00not gzip at all, just bytes".repeat(20)).unwrap(),
            warning: &["split train lost (all its episodes): episodes_file_unreadable", "episodes/train.json.gz"],
            kept_episodes: 4,
            summary: "LOST: split train lost (all its episodes)",
        },
        Case {
            name: "broken JSON inside valid gzip",
            damage: |b| std::fs::write(b.join("episodes/train.json.gz"), gzip(b"{\"episodes\": [ {oops")).unwrap(),
            warning: &["split train lost (all its episodes): episodes_file_unreadable: malformed JSON", "episodes/train.json.gz"],
            kept_episodes: 4,
            summary: "LOST: split train lost (all its episodes)",
        },
        Case {
            name: "missing GT file",
            damage: |b| std::fs::remove_file(b.join("episodes/train_gt.json.gz")).unwrap(),
            warning: &["split train lost (4 episodes): gt_file_unreadable", "episodes/train_gt.json.gz"],
            kept_episodes: 4,
            summary: "rejects: 4 of 8 episodes",
        },
        Case {
            name: "deleted navmesh",
            damage: |b| std::fs::remove_file(b.join("scenes/synth_000/navmesh.obj")).unwrap(),
            warning: &["scene synth_000 lost (4 episodes): navmesh_unreadable", "scenes/synth_000/navmesh.obj"],
            kept_episodes: 4,
            summary: "rejects: 4 of 8 episodes",
        },
        Case {
            name: "truncated replay",
            damage: |b| {
                let f = first_replay(b);
                let bytes = std::fs::read(&f).unwrap();
                std::fs::write(&f, &bytes[..bytes.len() / 2]).unwrap();
            },
            warning: &["of split train lost: replay_unreadable", "replay/train/"],
            kept_episodes: 7,
            summary: "rejects: 1 of 8 episodes",
        },
    ];
    let mut notes = Vec::new();
    for (k, case) in cases.iter().enumerate() {
        let bundle = dir.join(format!("case-{k}"));
        copy_dir(&base, &bundle);
        (case.damage)(&bundle);
        let out = dir.join(format!("out-{k}"));
        let o = cofls(&["-q", "build", "--bundle", s(&bundle), "--out", s(&out)]);
        assert_eq!(o.status.code(), Some(1), "{}: {}", case.name, stderr(&o));
        let err = stderr(&o);
        let first = err.lines().next().unwrap_or("");
        assert!(first.starts_with("warning: "), "{}: the first line is a warning: {err}", case.name);
        for w in case.warning {
            assert!(first.contains(w), "{}: {w:?} not in {first:?}", case.name);
        }
        assert_eq!(err.lines().filter(|l| l.starts_with("error:")).count(), 1, "{}: one error message: {err}", case.name);
        notes.push(format!("{}: exit 1, {first}", case.name));

        let o = cofls(&["-q", "build", "--bundle", s(&bundle), "--out", s(&out), "--keep-going"]);
        assert_eq!(o.status.code(), Some(0), "{}: {}", case.name, stderr(&o));
        assert!(stderr(&o).lines().next().unwrap_or("").contains(case.warning[0]), "{}: warned again: {}", case.name, stderr(&o));
        assert!(stdout(&o).contains(case.summary), "{}: {:?} not in the summary:\n{}", case.name, case.summary, stdout(&o));
        let m = cofls_pipeline::manifest::read_manifest(&cofls_pipeline::store::OutputLayout::new(&out)).unwrap();
        assert_eq!(m.counts["episodes"].as_u64(), Some(case.kept_episodes), "{}", case.name);
    }
    // The figures of the closing note.
    for n in notes {
        println!("{n}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_reject_fraction_fails_a_build_above_it_and_passes_one_below() {
    let dir = scratch("fraction");
    let bundle = two_split_bundle(&dir);
    let f = first_replay(&bundle);
    std::fs::remove_file(&f).unwrap();
    // 1 of 8 episodes (12.5 %) is lost.
    let out = dir.join("out");
    let strict = config("[pipeline]\nmax_reject_fraction = 0.1\n");
    let err = try_build(&bundle, &out, &strict, 2, false).unwrap_err().to_string();
    assert!(err.contains("1 of 8 episodes (12.5 %)") && err.contains("max_reject_fraction = 0.1"), "{err}");
    assert!(!out.join("manifest.json").exists());
    let lenient = config("[pipeline]\nmax_reject_fraction = 0.2\n");
    let report = try_build(&bundle, &out, &lenient, 2, false).unwrap();
    assert!(report.manifest_written);
    assert_eq!((report.losses.episodes_rejected, report.losses.input_episodes), (1, 8));
    // The default is above what a healthy build loses: the intact bundle builds with it.
    assert_eq!(config("").get().pipeline.max_reject_fraction, 0.05);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_replay_written_by_pyarrow_with_its_defaults_builds() {
    let dir = scratch("pyarrow");
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/pyarrow-bundle");
    let replay = fixture.join("replay/train/1.parquet");
    let meta = parquet::file::reader::SerializedFileReader::new(std::fs::File::open(&replay).unwrap()).unwrap();
    use parquet::file::reader::FileReader;
    let codec = meta.metadata().row_group(0).column(0).compression();
    assert_eq!(codec, parquet::basic::Compression::SNAPPY, "the fixture is what pyarrow writes by default");
    let out = dir.join("out");
    let report = run_build(&fixture, &out, &config(""), 1);
    assert_eq!((report.losses.input_episodes, report.losses.episodes_rejected, report.losses.frames_rejected), (1, 0, 0));
    assert_eq!(report.counts["frames"].as_u64(), Some(47));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn status_writes_nothing_and_names_what_changed() {
    let dir = scratch("status");
    let out = dir.join("never-built");
    let o = cofls(&["status", "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(0));
    assert!(stdout(&o).contains("no dataset at") && stdout(&o).contains("cofls build --out"), "{}", stdout(&o));
    assert!(!out.exists(), "status created {}", out.display());

    let bundle = two_split_bundle(&dir);
    let out = dir.join("out");
    run_build(&bundle, &out, &config(""), 2);
    let before = snapshot(&out);
    let cfg = dir.join("fine.toml");
    std::fs::write(&cfg, "[bev]\nres_m = 0.05\n").unwrap();
    let o = cofls(&["status", "--bundle", s(&bundle), "--out", s(&out), "--config", s(&cfg)]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("CONFIG bev.res_m 0.1 -> 0.05: shards 00000-00001"), "{text}");
    assert!(text.contains("UPSTREAM bev will be recomputed"), "{text}");
    // An input file changes: the shard holding it names it.
    let replay = first_replay(&bundle);
    let mut bytes = std::fs::read(&replay).unwrap();
    bytes.push(0);
    std::fs::write(&replay, bytes).unwrap();
    let o = cofls(&["status", "--bundle", s(&bundle), "--out", s(&out)]);
    let name = replay.file_name().unwrap().to_string_lossy().into_owned();
    assert!(stdout(&o).contains(&format!("INPUT replay/train/{name} changed")), "{}", stdout(&o));
    assert_eq!(snapshot(&out), before, "status wrote into the output directory");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every file under `dir` with its size and modification time.
fn snapshot(dir: &Path) -> Vec<(String, u64, std::time::SystemTime)> {
    let mut out = Vec::new();
    for f in cofls_pipeline::build::list_files(dir) {
        let m = std::fs::metadata(&f).unwrap();
        out.push((f.to_string_lossy().into_owned(), m.len(), m.modified().unwrap()));
    }
    out
}

#[test]
fn usage_errors_exit_2_with_one_message_each() {
    let dir = scratch("usage");
    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    let b = dir.join("b");
    let cases: [(&[&str], &str); 7] = [
        (&["build", "--shard", "3/2"], "need 0 <= I < N"),
        (&["build", "--shard", "abc"], "expected I/N"),
        (&["build", "--threads", "0"], "0 is not in 1..=1024"),
        (&["build", "--bundle", s(&file)], "is not a directory"),
        (&["status", "--bundle", s(&file)], "is not a directory"),
        (&["synth", "--out", s(&b), "--episodes", "0"], "must be at least 1"),
        (&["frobnicate"], "unrecognized subcommand"),
    ];
    for (args, message) in cases {
        let o = cofls(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(message), "{args:?}: {}", stderr(&o));
        assert_eq!(stderr(&o).lines().filter(|l| l.starts_with("error:")).count(), 1, "{args:?}: {}", stderr(&o));
    }
    assert!(!b.exists());
    // A build that fails before it starts leaves no .cofls/ behind.
    let empty = dir.join("not-a-bundle");
    std::fs::create_dir_all(&empty).unwrap();
    let out = dir.join("out");
    let o = cofls(&["build", "--bundle", s(&empty), "--out", s(&out)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("bundle.json"), "{}", stderr(&o));
    assert!(!out.exists(), "{} was created", out.display());
    // Plurals.
    let o = cofls(&["-q", "synth", "--out", s(&dir.join("one")), "--scenes", "1", "--episodes", "1", "--image-size", "32"]);
    assert!(stdout(&o).starts_with("wrote 1 episode, ") && stdout(&o).contains(" frames, 1 scene to "), "{}", stdout(&o));
    // A debug build's bench says its figures mean little.
    if cfg!(debug_assertions) {
        let o = cofls(&["bench", "--work", s(&file.join("sub")), "--frames", "1"]);
        assert!(stderr(&o).contains("debug build"), "{}", stderr(&o));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every option of every command says what it is and shows its default (or is required).
#[test]
fn every_option_in_help_has_a_description_and_a_default() {
    let commands = ["synth", "build", "config", "status", "verify", "merge", "bench"];
    for c in commands {
        let o = cofls(&[c, "-h"]);
        assert!(o.status.success());
        let help = stdout(&o);
        let options = help.split("Options:").nth(1).unwrap_or("");
        // Each option: its flag line, and its description on that line or the lines below
        // (clap moves it there when a flag is long).
        let mut entries: Vec<(String, String)> = Vec::new();
        for line in options.lines() {
            let trimmed = line.trim_start();
            if trimmed.starts_with('-') {
                let (flag, rest) = trimmed.split_once("  ").unwrap_or((trimmed, ""));
                entries.push((flag.trim().to_string(), rest.trim().to_string()));
            } else if let Some(last) = entries.last_mut() {
                last.1 = format!("{} {}", last.1, trimmed).trim().to_string();
            }
        }
        for (flag, rest) in &entries {
            assert!(!rest.trim().is_empty(), "{c}: {flag} has no description");
            let takes_value = flag.contains('<');
            let required = c == "synth" && flag.starts_with("--out");
            if takes_value && !required {
                assert!(rest.contains("[default"), "{c}: {flag} shows no default: {rest}");
            }
        }
    }
}

/// Part builds of a cluster run do not see the whole dataset; their merge applies the reject
/// fraction and refuses to write the manifest of a damaged build.
#[test]
fn a_merge_of_parts_applies_the_reject_fraction() {
    let dir = scratch("merge-fraction");
    let bundle = two_split_bundle(&dir);
    std::fs::remove_file(first_replay(&bundle)).unwrap();
    let out = dir.join("out");
    for i in 0..2 {
        let report = cofls_pipeline::build::build(cofls_pipeline::build::BuildOptions {
            bundle: bundle.clone(),
            out: out.clone(),
            config: config(""),
            threads: 1,
            part: Some((i, 2)),
            progress: false,
            keep_going: false,
        })
        .unwrap();
        assert!(!report.manifest_written);
    }
    let err = cofls_pipeline::manifest::merge(&cofls_pipeline::store::OutputLayout::new(&out)).unwrap_err().to_string();
    assert!(err.contains("1 of 8 episodes (12.5 %)"), "{err}");
    assert!(!out.join("manifest.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
