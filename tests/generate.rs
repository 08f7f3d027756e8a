//! End-to-end tests of `nekton generate --no-images`.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

fn nekton(args: &[&str], threads: Option<&str>) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_nekton"));
    cmd.args(args).current_dir(env!("CARGO_MANIFEST_DIR"));
    if let Some(t) = threads {
        cmd.env("RAYON_NUM_THREADS", t);
    }
    cmd.output().expect("the nekton binary runs")
}

fn ok(out: &Output) -> String {
    assert_eq!(
        out.status.code(),
        Some(0),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Every file under `dir` with its bytes, by relative path.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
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

#[test]
fn same_scenario_gives_byte_identical_datasets_at_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    let args = |out: &Path| {
        vec![
            "generate".to_owned(),
            "datasets/two-auvs.toml".to_owned(),
            "--no-images".to_owned(),
            "--out".to_owned(),
            out.to_str().unwrap().to_owned(),
        ]
    };
    let run = |out: &Path, threads| {
        let v = args(out);
        let v: Vec<&str> = v.iter().map(String::as_str).collect();
        ok(&nekton(&v, Some(threads)))
    };
    let summary = run(&a, "1");
    run(&b, "2");
    let (sa, sb) = (snapshot(&a), snapshot(&b));
    assert_eq!(sa.keys().collect::<Vec<_>>(), sb.keys().collect::<Vec<_>>());
    for (k, v) in &sa {
        assert!(
            v == &sb[k],
            "{} differs between 1 and 2 threads",
            k.display()
        );
    }
    assert!(sa.len() >= 20, "all files written: {:?}", sa.keys());
    assert!(
        summary.contains("2 robots") && summary.contains("200 tags"),
        "{summary}"
    );
}

#[test]
fn generated_dataset_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("tiny");
    let summary = ok(&nekton(
        &[
            "generate",
            "datasets/tiny.toml",
            "--no-images",
            "--out",
            out.to_str().unwrap(),
        ],
        None,
    ));
    // tiny has one robot: the summary says "1 robot", not "1 robots".
    assert!(summary.contains(": 1 robot, 101 frames, "), "{summary}");
    let ds = nekton_dataset::DatasetDir::open(&out).unwrap();
    assert_eq!(ds.robots(), ["auv0"]);
    let imu = ds.read_imu("auv0").unwrap();
    assert_eq!(imu.len(), 2001, "10 s at 200 Hz, both ends");
    let frames = ds.read_camera_frames("auv0").unwrap();
    assert_eq!(frames.len(), 101);
    assert_eq!(ds.read_groundtruth_tum("auv0").unwrap().len(), 101);
    assert_eq!(ds.read_groundtruth("auv0").unwrap().len(), 2001);
    assert_eq!(ds.read_depth("auv0").unwrap().len(), 101);
    let labels = ds.read_visible_labels("auv0").unwrap();
    assert!(
        labels.len() > 100,
        "tiny sees tags: {} labels",
        labels.len()
    );
    assert_eq!(ds.read_landmarks().unwrap().len(), 60);
    assert!(ds.read_links().unwrap().is_empty(), "one robot: no links");
    let cam = ds.read_camera_sensor("auv0").unwrap();
    assert_eq!(cam.resolution, [640, 480]);
    assert_eq!(
        cam.intrinsics[2], 320.0,
        "cx is the image centre (pixel centres at +0.5)"
    );
    // The written scenario is the resolved one and parses back to the same scenario.
    let written =
        nekton_scenario::Scenario::from_toml_str(&ds.read_scenario_toml().unwrap()).unwrap();
    let original = nekton_scenario::Scenario::load(Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/datasets/tiny.toml"
    )))
    .unwrap();
    assert_eq!(written, original);
}

#[test]
fn existing_output_needs_force() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("d");
    let o = out.to_str().unwrap();
    ok(&nekton(
        &["generate", "datasets/tiny.toml", "--no-images", "--out", o],
        None,
    ));
    let again = nekton(
        &["generate", "datasets/tiny.toml", "--no-images", "--out", o],
        None,
    );
    assert_eq!(again.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("--force") && stderr.lines().count() == 1,
        "{stderr}"
    );
    ok(&nekton(
        &[
            "generate",
            "datasets/tiny.toml",
            "--no-images",
            "--force",
            "--out",
            o,
        ],
        None,
    ));
    // No temporary directories are left next to it.
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers, ["d"]);
}

#[test]
fn bad_scenarios_and_missing_flags_are_bad_input() {
    let tmp = tempfile::tempdir().unwrap();
    let o = tmp.path().join("x");
    let o = o.to_str().unwrap();
    let out = nekton(
        &[
            "generate",
            "tests/data/bad-scenarios/hfov-range.toml",
            "--no-images",
            "--out",
            o,
        ],
        None,
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("camera.hfov_deg = 190"));
    assert!(!Path::new(o).exists(), "nothing written on failure");
    // A robot inside the seabed's relief: bad input (the simulator's own heightfield check is a
    // unit test of crates/sim).
    let toml = tmp.path().join("sunk.toml");
    let tiny = common::tiny_toml();
    std::fs::write(
        &toml,
        tiny.replace(
            "start = [-3.0, -1.0, -5.5, 0.0]",
            "start = [-3.0, -1.0, -7.85, 0.0]",
        ),
    )
    .unwrap();
    let out = nekton(
        &[
            "generate",
            toml.to_str().unwrap(),
            "--no-images",
            "--out",
            o,
        ],
        None,
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("robot[0].start z = -7.85: at or below the seabed"),
        "{stderr}"
    );
    assert!(!Path::new(o).exists(), "nothing written on failure");
}
