//! The CLI's bad-input paths through generate, run and eval: one error line, exit code 2. (The
//! pipeline itself, end to end, is tested in process: crates/pipeline/tests/library.rs.)

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;
use common::{nekton, ok};

fn bad(args: &[&str]) -> String {
    let out = nekton(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{args:?} must be bad input: {stderr}"
    );
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("error: "))
        .collect();
    assert_eq!(errors.len(), 1, "one error line: {stderr}");
    errors[0].to_owned()
}

#[test]
fn bad_input_is_one_line_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let tiny = tmp.path().join("tiny");
    let two = tmp.path().join("two");
    ok(&[
        "generate",
        "datasets/tiny.toml",
        "--no-images",
        "--out",
        tiny.to_str().unwrap(),
    ]);
    ok(&[
        "generate",
        "datasets/two-auvs.toml",
        "--no-images",
        "--out",
        two.to_str().unwrap(),
    ]);
    let res = tmp.path().join("res");
    ok(&[
        "run",
        tiny.to_str().unwrap(),
        "--out",
        res.to_str().unwrap(),
        "--frontend",
        "labels",
    ]);
    let rep = tmp.path().join("rep");
    // RESULTS from another dataset.
    let e = bad(&[
        "eval",
        two.to_str().unwrap(),
        res.to_str().unwrap(),
        "--out",
        rep.to_str().unwrap(),
    ]);
    assert!(e.contains("tiny") && e.contains("two-auvs"), "{e}");
    // Dead reckoning is a recorded dataset's baseline; an image dataset says so.
    let e = bad(&[
        "run",
        two.to_str().unwrap(),
        "--out",
        tmp.path().join("dr").to_str().unwrap(),
        "--mode",
        "dead-reckoning",
    ]);
    assert!(e.contains("dead-reckoning is for recorded datasets"), "{e}");
    // A truncated CSV in RESULTS.
    let traj = res.join("auv0/covariance.csv");
    let text = std::fs::read_to_string(&traj).unwrap();
    std::fs::write(&traj, &text[..text.len() / 2]).unwrap();
    let e = bad(&[
        "eval",
        tiny.to_str().unwrap(),
        res.to_str().unwrap(),
        "--out",
        rep.to_str().unwrap(),
    ]);
    assert!(e.contains("covariance.csv:"), "{e}");
    // NaN in the IMU CSV: the run names the file and line.
    let imu = tiny.join("auv0/imu0/data.csv");
    let mut lines: Vec<String> = std::fs::read_to_string(&imu)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    let mut fields: Vec<String> = lines[5].split(',').map(str::to_owned).collect();
    fields[4] = "NaN".to_owned();
    lines[5] = fields.join(",");
    std::fs::write(&imu, lines.join("\n") + "\n").unwrap();
    let res2 = tmp.path().join("res2");
    let e = bad(&[
        "run",
        tiny.to_str().unwrap(),
        "--out",
        res2.to_str().unwrap(),
        "--frontend",
        "labels",
    ]);
    assert!(e.contains("imu0/data.csv:6:5"), "{e}");
    assert!(!res2.exists(), "nothing written on failure");
    // No camera directory.
    std::fs::remove_dir_all(tiny.join("auv0/cam0")).unwrap();
    let e = bad(&[
        "run",
        tiny.to_str().unwrap(),
        "--out",
        res2.to_str().unwrap(),
        "--frontend",
        "labels",
    ]);
    assert!(e.contains("cam0"), "{e}");
}
