//! Helpers shared by the pipeline's integration tests.

// Each test file uses a subset; failures here are test failures.
#![allow(dead_code, clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// `rel` under the repository root.
pub fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

/// Every file under `dir` with its bytes, by relative path.
pub fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

/// Asserts that two snapshots ([`snapshot`]) hold the same files, byte for byte; `what` says
/// what differs between them in the message.
pub fn assert_same_files(
    a: &BTreeMap<PathBuf, Vec<u8>>,
    b: &BTreeMap<PathBuf, Vec<u8>>,
    what: &str,
) {
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (path, bytes) in a {
        assert!(bytes == &b[path], "{} differs {what}", path.display());
    }
}

/// `datasets/NAME.toml` with `edits` (old, new) applied, generated without images into `dir`.
pub fn dataset(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(repo(&format!("datasets/{name}.toml"))).unwrap();
    for (old, new) in edits {
        assert!(text.contains(old), "{name}.toml has no `{old}`");
        text = text.replace(old, new);
    }
    let toml = dir.join(format!("{name}.toml"));
    std::fs::write(&toml, text).unwrap();
    let out = dir.join(name);
    let scenario = nekton_pipeline::load_scenario(&toml).unwrap();
    nekton_pipeline::generate(&scenario, &out, false, false, &nekton_pipeline::Quiet).unwrap();
    out
}

/// What `nekton run --frontend labels --association jcbb` runs.
pub fn labels() -> nekton_pipeline::RunOptions {
    nekton_pipeline::RunOptions {
        frontend: nekton_pipeline::FrontendKind::Labels,
        association: nekton_pipeline::AssociationKind::Jcbb,
        ..nekton_pipeline::RunOptions::default()
    }
}
