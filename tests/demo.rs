//! README numbers that cannot go stale: `nekton demo` on `datasets/demo.toml` prints exactly
//! `tests/data/demo-summary.txt`, and README.md quotes exactly that file. Both are regenerated
//! by `scripts/readme-numbers.sh`; `scripts/readme-numbers.sh --check` reruns everything README
//! quotes from it and fails on any difference.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

#[test]
fn the_demo_prints_the_summary_readme_quotes() {
    let expected = std::fs::read_to_string(repo("tests/data/demo-summary.txt")).unwrap();
    let readme = std::fs::read_to_string(repo("README.md")).unwrap();
    assert!(
        readme.contains(&format!("```\n{expected}")),
        "README.md's demo block is not tests/data/demo-summary.txt: run scripts/readme-numbers.sh"
    );
    let tmp = tempfile::tempdir().unwrap();
    let e = nekton_pipeline::demo(
        &tmp.path().join("demo"),
        &repo("datasets/demo.toml"),
        &nekton_pipeline::Quiet,
    )
    .unwrap();
    assert_eq!(
        // What `nekton demo --out out/demo` prints before its recording line.
        e.printed(Path::new("out/demo/report/report.md")),
        expected,
        "the demo's summary changed: run scripts/readme-numbers.sh and say why in the commit"
    );
}
