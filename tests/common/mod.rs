//! Shared helpers of the end-to-end tests: run the binary, and scenario variants of tiny.

// Each test file uses a subset; failures here are test failures.
#![allow(dead_code, clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `nekton` from the repository root.
pub fn nekton(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_nekton"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the nekton binary runs")
}

/// Runs `nekton`, asserts success, returns stdout.
pub fn ok(args: &[&str]) -> String {
    let out = nekton(args);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The text of `datasets/tiny.toml`.
pub fn tiny_toml() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/tiny.toml")).unwrap()
}

/// Writes tiny shortened to `seconds` into `dir` and returns its path.
pub fn short_tiny(dir: &Path, seconds: u32) -> PathBuf {
    let path = dir.join("short.toml");
    let text = tiny_toml().replace("duration_s = 10.0", &format!("duration_s = {seconds}.0"));
    assert!(
        text.contains(&format!("duration_s = {seconds}.0")),
        "tiny's duration line changed"
    );
    std::fs::write(&path, text).unwrap();
    path
}

/// Generates tiny shortened to `seconds`, with images, into `dir/ds` and returns its path.
pub fn rendered_short_tiny(dir: &Path, seconds: u32) -> PathBuf {
    let toml = short_tiny(dir, seconds);
    let ds = dir.join("ds");
    ok(&[
        "generate",
        toml.to_str().unwrap(),
        "--out",
        ds.to_str().unwrap(),
    ]);
    ds
}
