//! End to end: generate (with images, on lavapipe) → run → eval, and the CLI's bad-input paths.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::Path;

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

fn metrics(report: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(report.join("metrics.json")).unwrap()).unwrap()
}

/// The whole pipeline on tiny with rendered images and the AprilTag front-end. Bounds are the
/// measured values (at db4234f: ATE 0.0066 m, DA F1 0.998, precision 0.997, 301 detections,
/// SEIF pose ANEES 9.58; 9.53 with issue 13's local marginals, ATE 0.0070 m) with margin: a
/// regression in the renderer, detector, association or filter breaks them.
#[test]
fn generate_run_eval_on_tiny_with_images() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("ds");
    let res = tmp.path().join("res");
    let rep = tmp.path().join("rep");
    let (ds_s, res_s, rep_s) = (
        ds.to_str().unwrap(),
        res.to_str().unwrap(),
        rep.to_str().unwrap(),
    );
    ok(&["generate", "datasets/tiny.toml", "--out", ds_s]);
    let images = std::fs::read_dir(ds.join("auv0/cam0/data"))
        .unwrap()
        .count();
    assert_eq!(images, 101, "one PNG per frame");
    ok(&[
        "run",
        ds_s,
        "--out",
        res_s,
        "--frontend",
        "apriltag",
        "--backend",
        "seif",
        "--association",
        "jcbb",
    ]);
    // The front-end alone.
    let det = tmp.path().join("det");
    let printed = ok(&["detect", ds_s, "--out", det.to_str().unwrap()]);
    assert!(printed.contains("auv0: 101 frames"), "{printed}");
    let rows = std::fs::read_to_string(det.join("auv0/detections.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(rows >= 280, "{rows} detections (labels: 299)");
    let printed = ok(&["eval", ds_s, res_s, "--out", rep_s]);
    assert!(printed.contains("report.md"), "{printed}");
    let m = metrics(&rep);
    let run = &m["runs"]["res"];
    let robot = &run["robots"]["auv0"];
    let ate = robot["ate_known_start"]["rmse"].as_f64().unwrap();
    // Measured 0.0066 m; 1.5× that.
    const ATE_MAX_M: f64 = 0.01;
    assert!(
        ate < ATE_MAX_M,
        "ATE {ate} m (measured 0.0066, bound {ATE_MAX_M})"
    );
    // Sim(3) has one more degree of freedom than SE(3): never a larger residual.
    if let (Some(se3), Some(sim3)) = (
        robot["ate_se3"]["stats"]["rmse"].as_f64(),
        robot["ate_sim3"]["stats"]["rmse"].as_f64(),
    ) {
        assert!(sim3 <= se3 + 1e-9, "Sim(3) {sim3} vs SE(3) {se3}");
    }
    let da = &run["joint"]["data_association"];
    let f1 = da["f1"].as_f64().unwrap();
    assert!(f1 > 0.97, "DA F1 {f1}");
    let detections = da["detections"].as_u64().unwrap();
    assert!(
        detections >= 280,
        "the detector finds the labelled tags: {da}"
    );
    let full_frame_run = (ate, f1, detections);
    let anees = robot["pose_nees"]["anees"].as_f64().unwrap();
    println!("SEIF pose ANEES {anees}, ATE {ate}, F1 {f1}");
    // SEIF's sparsification is overconfident: measured 9.53 (issue 13, local marginals; 9.58
    // at db4234f) against the 95% bounds [5.34, 6.69] of one run (once 58, when this bound was
    // 200). Bounded at measured × 1.1, so that a filter growing more overconfident breaks
    // this, not only one that diverges.
    const SEIF_ANEES_MAX: f64 = 10.5;
    assert!(
        anees.is_finite() && anees < SEIF_ANEES_MAX,
        "ANEES {anees} (measured 9.53, bound {SEIF_ANEES_MAX})"
    );
    for png in ["trajectory_res_auv0.png", "ate_auv0.png", "nees_auv0.png"] {
        assert!(rep.join(png).is_file(), "{png} written");
    }

    // Prediction-guided detection inside the run: most frames searched in ROIs only, the same
    // accuracy and association quality as the full-frame run above (measured at db4234f: 11 of
    // 101 frames in full, 300 detections against 301, ATE 0.0066 m both ways (ratio 0.994), F1
    // 0.9983 both ways). The tolerances allow a tag or two found one way and not the other.
    const ROI_ATE_FACTOR: f64 = 1.2;
    const ROI_F1_DIFF: f64 = 0.005;
    const ROI_DETECTIONS_DIFF: u64 = 3;
    let roi = tmp.path().join("roi");
    let printed = ok(&[
        "run",
        ds_s,
        "--out",
        roi.to_str().unwrap(),
        "--association",
        "jcbb",
        "--roi",
    ]);
    let full: usize = printed
        .split("prediction-guided detection, ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{printed}"));
    assert!(full <= 30, "{full} of 101 frames searched in full");
    let rep_roi = tmp.path().join("rep-roi");
    ok(&[
        "eval",
        ds_s,
        roi.to_str().unwrap(),
        "--out",
        rep_roi.to_str().unwrap(),
    ]);
    let m = metrics(&rep_roi);
    let run = &m["runs"]["roi"];
    let ate = run["robots"]["auv0"]["ate_known_start"]["rmse"]
        .as_f64()
        .unwrap();
    let da = &run["joint"]["data_association"];
    let (f1, detections) = (
        da["f1"].as_f64().unwrap(),
        da["detections"].as_u64().unwrap(),
    );
    // The same accuracy as the full-frame run above, not only the same absolute bounds.
    let (full_ate, full_f1, full_detections) = full_frame_run;
    assert!(
        ate <= ROI_ATE_FACTOR * full_ate,
        "ROI run ATE {ate} m vs full frame {full_ate} m (factor {ROI_ATE_FACTOR})"
    );
    assert!(
        (f1 - full_f1).abs() <= ROI_F1_DIFF,
        "ROI run DA F1 {f1} vs full frame {full_f1}: {da}"
    );
    assert!(
        detections.abs_diff(full_detections) <= ROI_DETECTIONS_DIFF,
        "ROI run {detections} detections vs full frame {full_detections}: {da}"
    );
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
