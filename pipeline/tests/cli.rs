//! The command line's contract: exit codes (0 success, 1 build error, 2 usage error), errors that
//! name the file, `config` printing a config that `build` accepts, `status` and `verify`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::process::{Command, Output};

use common::*;

fn cofls(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cofls")).args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn exit_codes_and_messages() {
    let dir = scratch("cli");
    assert_eq!(cofls(&["frobnicate"]).status.code(), Some(2));
    assert_eq!(cofls(&["build", "--threads", "many"]).status.code(), Some(2));

    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[field]\nescape_sped = 1.0\n").unwrap();
    let o = cofls(&["build", "--config", bad.to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("escape_sped") && text(&o).contains("bad.toml"), "{}", text(&o));

    let o = cofls(&["build", "--bundle", dir.join("nowhere").to_str().unwrap(), "--out", dir.join("o").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "a bundle that does not exist is a usage error");
    assert!(text(&o).contains("nowhere does not exist"), "{}", text(&o));
    assert!(!dir.join("o").exists(), "a build that fails before it starts leaves nothing behind");

    // `config` prints a complete config that builds.
    let printed = cofls(&["config"]);
    assert!(printed.status.success());
    let cfg = dir.join("printed.toml");
    std::fs::write(&cfg, &printed.stdout).unwrap();
    let bundle = dir.join("bundle");
    let o = cofls(&["-q", "synth", "--out", bundle.to_str().unwrap(), "--scenes", "1", "--episodes", "2", "--seed", "9"]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.join("out");
    let (b, c, d) = (bundle.to_str().unwrap(), cfg.to_str().unwrap(), out.to_str().unwrap());
    let o = cofls(&["-q", "build", "--bundle", b, "--config", c, "--out", d]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("recomputed"), "the summary lists recomputed and reused shards per stage");

    let o = cofls(&["status", "--bundle", b, "--config", c, "--out", d]);
    assert!(o.status.success() && text(&o).contains("everything is fresh"), "{}", text(&o));
    assert!(cofls(&["verify", "--out", d]).status.success());
    let f = out.join("data/targets/part-00000.parquet");
    let mut bytes = std::fs::read(&f).unwrap();
    bytes[10] ^= 1;
    std::fs::write(&f, bytes).unwrap();
    let o = cofls(&["verify", "--out", d]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("CORRUPT  data/targets/part-00000.parquet"), "{}", text(&o));
    let o = cofls(&["status", "--bundle", b, "--config", c, "--out", d]);
    assert!(text(&o).contains("CORRUPT"), "{}", text(&o));
    let _ = std::fs::remove_dir_all(&dir);
}
