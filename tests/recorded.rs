//! Real recorded data end to end: the repository's 120 s excerpt of MR.CLAM dataset 6
//! (tests/data/mrclam6-120s: five robots, wheel odometry, range–bearing readings, Vicon truth)
//! through `nekton import mrclam`, `nekton run` in every mode and `nekton eval`.
//!
//! The bounds are the excerpt's measured values with a margin (README, "Real data", gives the
//! whole dataset's): SLAM beats dead reckoning, the decentral team merges into one with no
//! wrong pair, central is the most accurate, and no covariance is more than a stated factor
//! overconfident.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;
use common::{nekton, ok};

const EXCERPT: &str = "tests/data/mrclam6-120s";
const ROBOTS: [&str; 5] = ["robot1", "robot2", "robot3", "robot4", "robot5"];

/// `metrics.json`'s only run.
fn metrics(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("metrics.json")).unwrap();
    let m: serde_json::Value = serde_json::from_str(&text).unwrap();
    let name = m["order"][0].as_str().unwrap().to_owned();
    m["runs"][name].clone()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Runs `mode` (with `extra` flags) on the imported excerpt and evaluates it.
fn run_and_eval(tmp: &Path, dataset: &str, name: &str, args: &[&str]) -> serde_json::Value {
    let results = tmp.join(name);
    let report = tmp.join(format!("{name}-report"));
    let mut run = vec!["run", dataset, "--out", results.to_str().unwrap()];
    run.extend_from_slice(args);
    ok(&run);
    ok(&[
        "eval",
        dataset,
        results.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    metrics(&report)
}

fn mean_ate(m: &serde_json::Value) -> f64 {
    ROBOTS
        .iter()
        .map(|r| f(&m["robots"][r]["ate_known_start"]["rmse"]))
        .sum::<f64>()
        / ROBOTS.len() as f64
}

fn max_anees(m: &serde_json::Value) -> f64 {
    ROBOTS
        .iter()
        .map(|r| {
            let n = &m["robots"][r]["pose_nees"];
            assert_eq!(n["dof"], 3, "planar pose NEES is over x, y, yaw: {r} {n}");
            f(&n["anees"])
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_mrclam_excerpt_runs_in_every_mode_and_slam_beats_dead_reckoning() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("mrclam6");
    let dataset = ds.to_str().unwrap();
    ok(&["import", "mrclam", EXCERPT, "--out", dataset]);

    let dr = run_and_eval(tmp.path(), dataset, "dr", &["--mode", "dead-reckoning"]);
    let alone = run_and_eval(tmp.path(), dataset, "alone", &["--mode", "alone"]);
    let decentral = run_and_eval(tmp.path(), dataset, "decentral", &[]);
    let central = run_and_eval(tmp.path(), dataset, "central", &["--mode", "central"]);
    let r2r = run_and_eval(
        tmp.path(),
        dataset,
        "r2r",
        &["--mode", "central", "--robot-readings"],
    );

    // Dead reckoning: the odometry alone drifts (measured 0.38–0.64 m per robot, mean 0.50)
    // and its stated noise covers it (ANEES 0.12–0.37: pessimistic, never overconfident).
    let dr_ate = mean_ate(&dr);
    assert!((0.3..0.8).contains(&dr_ate), "dead reckoning ATE {dr_ate}");
    assert!(max_anees(&dr) < 3.0, "dead reckoning {}", max_anees(&dr));
    assert_eq!(dr["map"]["landmarks"], 0);

    // Each robot alone with its landmarks: measured mean 0.35 m (0.23–0.54), 0.70 of dead
    // reckoning; its planar pose ANEES 1.0–5.2 (3 for a consistent filter). (0.34 m, 0.67,
    // while ESEIF cut its active set back by SEIF sparsification whenever a frame took it over
    // the bound; it now waits up to twice the bound for a relocalisation.)
    let alone_ate = mean_ate(&alone);
    assert!(
        alone_ate < 0.75 * dr_ate,
        "alone {alone_ate} against {dr_ate}"
    );
    assert!(
        max_anees(&alone) < 10.0,
        "alone ANEES {}",
        max_anees(&alone)
    );
    // No reading was associated with the wrong landmark.
    assert_eq!(f(&alone["joint"]["data_association"]["precision"]), 1.0);

    // The decentral team: summaries over the modelled acoustic links, merges into one team with
    // no wrong landmark pair (measured: 25 merges), one SE(3) fit of the team's paths 0.42 m,
    // map 0.21 m, pose ANEES 0.9–11.4 (robot5; 7.9 with the SEIF cut-backs, which also left
    // the paths 0.47 m and the map 0.24 m off).
    let merges = &decentral["merges"];
    assert!(f(&merges["merges"]) >= 10.0, "{merges}");
    assert_eq!(f(&merges["precision"]), 1.0, "{merges}");
    let frames: std::collections::BTreeSet<&str> = ROBOTS
        .iter()
        .map(|r| decentral["robots"][r]["frame_of"].as_str().unwrap())
        .collect();
    assert_eq!(frames.len(), 1, "one team: {frames:?}");
    let team_ate = f(&decentral["joint"]["ate_se3"]["stats"]["rmse"]);
    assert!(team_ate < 0.7, "decentral joint ATE {team_ate}");
    assert!(f(&decentral["map"]["rmse_se3_m"]) < 0.45);
    assert!(
        max_anees(&decentral) < 15.0,
        "decentral {}",
        max_anees(&decentral)
    );
    assert!(f(&decentral["comm"]["bytes_sent"]) > 0.0);
    // Its report draws the planar NEES against its own bounds (3 DOF, not the 6 of a pose).
    let report = std::fs::read_to_string(tmp.path().join("decentral-report/report.md")).unwrap();
    assert!(
        report.contains("the planar pose (x, y, yaw: 3 DOF)") && report.contains("0.22 to 9.35"),
        "{report}"
    );

    // Central (one joint EKF, known starts): measured 0.29 m jointly, map 0.06 m, pose ANEES
    // 0.6–11.3.
    let central_ate = f(&central["joint"]["ate_known_start"]["rmse"]);
    let dr_joint = f(&dr["joint"]["ate_known_start"]["rmse"]);
    assert!(
        central_ate < 0.65 * dr_joint,
        "central {central_ate} against dead reckoning {dr_joint}"
    );
    assert!(f(&central["map"]["rmse_se3_m"]) < 0.15);
    assert!(
        max_anees(&central) < 20.0,
        "central {}",
        max_anees(&central)
    );
    // Point landmarks are scored in the plane.
    assert_eq!(central["map"]["landmark_nees"]["dof"], 2);

    // The robots' readings of each other as joint factors (554 fused, 7 refused by the gate):
    // measured 0.20 m jointly against 0.29 m without, and a less overconfident filter (pose
    // ANEES at most 7.3 against 11.3).
    let r2r_ate = f(&r2r["joint"]["ate_known_start"]["rmse"]);
    assert!(
        r2r_ate < 0.8 * central_ate,
        "robot readings {r2r_ate} against {central_ate}"
    );
    assert!(max_anees(&r2r) < max_anees(&central));
}

#[test]
fn recorded_runs_are_deterministic_and_refuse_what_does_not_apply() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("mrclam6");
    let dataset = ds.to_str().unwrap();
    ok(&["import", "mrclam", EXCERPT, "--out", dataset]);
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    for out in [&a, &b] {
        ok(&["run", dataset, "--out", out.to_str().unwrap()]);
    }
    for robot in ROBOTS {
        for file in ["trajectory.tum", "covariance.csv", "associations.csv"] {
            let x = std::fs::read(a.join(robot).join(file)).unwrap();
            let y = std::fs::read(b.join(robot).join(file)).unwrap();
            assert!(x == y, "{robot}/{file} differs between two runs");
        }
    }
    for file in ["map/landmarks.csv", "merges.jsonl", "comm.jsonl"] {
        assert_eq!(
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
            "{file}"
        );
    }
    // A robot's own noise values from its optional sensor files, named in the summary.
    std::fs::write(
        ds.join("robot2/rb0/sensor.yaml"),
        "sensor_type: range_bearing\nrange_noise_std_m: 0.3\nbearing_noise_std_rad: 0.1\n",
    )
    .unwrap();
    std::fs::write(
        ds.join("robot2/odom0/sensor.yaml"),
        "sensor_type: odometry\nv_noise_density: 0.1\nw_noise_density: 0.2\n",
    )
    .unwrap();
    let own = tmp.path().join("own");
    let summary = ok(&["run", dataset, "--out", own.to_str().unwrap()]);
    assert!(
        summary.contains(
            "noise (robot2): odometry 0.1 m/s/√Hz and 0.2 rad/s/√Hz (odom0/sensor.yaml), \
             range 0.3 m and bearing 0.1 rad (rb0/sensor.yaml)"
        ) && summary.contains("noise (robot1): odometry 0.05 m/s/√Hz and 0.1 rad/s/√Hz (default)"),
        "{summary}"
    );
    assert_ne!(
        std::fs::read(own.join("robot2/covariance.csv")).unwrap(),
        std::fs::read(a.join("robot2/covariance.csv")).unwrap()
    );
    // A bad value in one: one line naming the file and the field, exit 2.
    std::fs::write(
        ds.join("robot2/rb0/sensor.yaml"),
        "sensor_type: range_bearing\nrange_noise_std_m: -1\nbearing_noise_std_rad: 0.1\n",
    )
    .unwrap();
    let refused = nekton(&[
        "run",
        dataset,
        "--out",
        tmp.path().join("e").to_str().unwrap(),
    ]);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("robot2/rb0/sensor.yaml:2") && stderr.contains("range_noise_std_m"),
        "{stderr}"
    );
    std::fs::remove_file(ds.join("robot2/rb0/sensor.yaml")).unwrap();
    std::fs::remove_file(ds.join("robot2/odom0/sensor.yaml")).unwrap();
    // Robot readings outside central mode: one line, exit 2.
    let refused = nekton(&[
        "run",
        dataset,
        "--out",
        tmp.path().join("d").to_str().unwrap(),
        "--robot-readings",
    ]);
    assert_eq!(refused.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("--mode central"));
    // Image options on a recording: one line, exit 2.
    let out = tmp.path().join("c");
    let refused = nekton(&[
        "run",
        dataset,
        "--out",
        out.to_str().unwrap(),
        "--frontend",
        "labels",
    ]);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("no images") && stderr.lines().count() == 1,
        "{stderr}"
    );
}
