//! What only the CLI does for rerun recordings: `nekton run --rerun` and `nekton view`'s exit
//! codes, one-line errors and `--force` (the recordings' contents are tested in
//! crates/view/tests).
#![cfg(feature = "rerun")]
// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::fs;

mod common;
use common::{nekton, ok, short_tiny};

fn one_error_line(out: &std::process::Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "one line, got {stderr:?}");
    assert!(lines[0].starts_with("error: "), "{stderr}");
    lines[0].to_owned()
}

#[test]
fn run_with_rerun_writes_a_recording_and_view_refuses_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = short_tiny(tmp.path(), 3);
    let ds = tmp.path().join("ds");
    let res = tmp.path().join("res");
    let rrd = tmp.path().join("run.rrd");
    let p = |p: &std::path::Path| p.to_str().unwrap().to_owned();
    ok(&["generate", &p(&toml), "--out", &p(&ds), "--no-images"]);
    let stdout = ok(&[
        "run",
        &p(&ds),
        "--out",
        &p(&res),
        "--frontend",
        "labels",
        "--rerun",
        &p(&rrd),
    ]);
    assert!(
        stdout.contains(&format!("open it with: rerun {}", rrd.display())),
        "{stdout}"
    );
    // --rerun keeps the associator's predictions, and the recording draws them.
    assert!(
        stdout.contains("the associator's predictions: "),
        "{stdout}"
    );
    assert!(res.join("auv0/predictions.csv").is_file());
    let c = nekton_view::inspect(&rrd).unwrap();
    // 3 s at 10 Hz, both ends.
    assert_eq!(c.entity("/res/world/auv0/body").unwrap().rows, 31);
    // --predictions alone writes them too; without either flag there are none.
    let (kept, plain) = (tmp.path().join("kept"), tmp.path().join("plain"));
    let labels = ["--frontend", "labels"];
    ok(&[
        &["run", &p(&ds), "--out", &p(&kept), "--predictions"][..],
        &labels,
    ]
    .concat());
    ok(&[&["run", &p(&ds), "--out", &p(&plain)][..], &labels].concat());
    assert!(kept.join("auv0/predictions.csv").is_file());
    assert!(!plain.join("auv0/predictions.csv").exists());

    // An existing recording is refused before the run starts: no RESULTS appear.
    let again = tmp.path().join("again");
    let out = nekton(&[
        "run",
        &p(&ds),
        "--out",
        &p(&again),
        "--frontend",
        "labels",
        "--rerun",
        &p(&rrd),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(one_error_line(&out).contains("--force"));
    assert!(!again.exists());

    // `view` of a directory that is not RESULTS/: exit 2, one line, nothing written.
    let other = tmp.path().join("other.rrd");
    let out = nekton(&["view", &p(&ds), &p(&ds), "--out", &p(&other)]);
    assert_eq!(out.status.code(), Some(2));
    assert!(one_error_line(&out).contains("manifest.json"));
    let left: Vec<_> = fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("other.rrd"))
        .collect();
    assert!(left.is_empty(), "{left:?}");

    let out = nekton(&[
        "view",
        &p(&ds),
        &p(&res),
        "--out",
        &p(&other),
        "--image-every",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(one_error_line(&out).contains("--image-every"));

    // --force replaces.
    let stdout = ok(&["view", &p(&ds), &p(&res), "--out", &p(&rrd), "--force"]);
    assert!(stdout.contains("1 runs, 31 frames, 0 images"), "{stdout}");
}
