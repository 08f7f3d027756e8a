//! Multi-robot runs through the command line, for what only it does: bad input as one line
//! and exit code 2, and the run's flags named in its errors. The runs themselves (merging,
//! frames, faults, the id-trusting merge, central mode, determinism) are tested in process
//! against the typed metrics in `crates/pipeline/tests/team.rs`.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use common::*;

/// `datasets/NAME.toml` generated without images into `dir/NAME`.
fn dataset(dir: &Path, name: &str) -> PathBuf {
    let toml = format!("{}/datasets/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let out = dir.join(name);
    ok(&[
        "generate",
        &toml,
        "--out",
        out.to_str().unwrap(),
        "--no-images",
    ]);
    out
}

/// `nekton run DS --out OUT --frontend labels --association jcbb EXTRA...`.
fn run_args(ds: &Path, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "run",
        ds.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--frontend",
        "labels",
        "--association",
        "jcbb",
    ]
    .map(str::to_owned)
    .to_vec();
    args.extend(extra.iter().map(|a| (*a).to_owned()));
    args
}

/// A broken link log is bad input: one line naming the file and row, exit 2.
#[test]
fn a_bad_link_log_is_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs");
    let links = ds.join("comm/links.csv");
    let text = std::fs::read_to_string(&links)
        .unwrap()
        .replacen(",auv1,auv0,", ",auv1,auv7,", 1);
    std::fs::write(&links, text).unwrap();
    let out = nekton(&[
        "run",
        ds.to_str().unwrap(),
        "--out",
        tmp.path().join("r").to_str().unwrap(),
        "--frontend",
        "labels",
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("links") && err.contains("auv7"), "{err}");
    assert!(!tmp.path().join("r").exists());
}

/// Central mode's bad settings on `formation` name their flag: one line, exit 2, nothing
/// written.
#[test]
fn central_bad_settings_are_one_line_naming_the_flag() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "formation");
    for (extra, want) in [
        (
            &["--mode", "central", "--coupling-sigma", "0"][..],
            "--coupling-sigma",
        ),
        (&["--mode", "central", "--roi"][..], "--roi"),
    ] {
        let bad = tmp.path().join("bad");
        let args = run_args(&ds, &bad, extra);
        let out = nekton(&args.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(out.status.code(), Some(2), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(want), "{err}");
        assert!(!bad.exists());
    }
}
