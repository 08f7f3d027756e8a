//! Multi-robot runs end to end: merging over the acoustic links, frames of the results,
//! faults, the naive id-trusting merge beside the geometric one, determinism.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use common::*;

fn metrics(report: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(report.join("metrics.json")).unwrap()).unwrap()
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// `datasets/NAME.toml` with `edits` (old, new) applied, generated without images.
fn dataset(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(format!(
        "{}/datasets/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    for (old, new) in edits {
        assert!(text.contains(old), "{name}.toml has no `{old}`");
        text = text.replace(old, new);
    }
    let toml = dir.join(format!("{name}.toml"));
    std::fs::write(&toml, text).unwrap();
    let out = dir.join(name);
    ok(&[
        "generate",
        toml.to_str().unwrap(),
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

fn run(ds: &Path, out: &Path, extra: &[&str]) -> String {
    let args = run_args(ds, out, extra);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn eval(ds: &Path, results: &Path, report: &Path) -> serde_json::Value {
    ok(&[
        "eval",
        ds.to_str().unwrap(),
        results.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
    ]);
    metrics(report)
}

/// two-auvs: the surveys cross in acoustic range. The robots exchange summaries within the
/// 192-byte budget, merge (every matched pair correct, every shared tag matched), and end in
/// one frame: auv1's trajectory is in auv0's frame, so the joint ATE under one shared fit is
/// centimetres — alone, the two frames disagree by metres.
#[test]
fn two_auvs_merge_into_one_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs", &[]);
    let dec = tmp.path().join("dec");
    let alone = tmp.path().join("alone");
    let out = run(&ds, &dec, &[]);
    assert!(out.contains("teams: auv0+auv1"), "{out}");
    run(&ds, &alone, &["--mode", "alone"]);
    let comm = lines(&dec.join("comm.jsonl"));
    assert!(comm.len() >= 10, "{} messages", comm.len());
    assert!(comm.iter().all(|c| c["bytes"].as_u64().unwrap() <= 192));
    assert!(comm.iter().any(|c| c["delivered"] == true));
    assert!(comm.iter().any(|c| c["delivered"] == false), "10% loss");
    let merges = lines(&dec.join("merges.jsonl"));
    assert!(!merges.is_empty());
    assert_eq!(merges[0]["robots"][0], "auv0");
    assert!(lines(&alone.join("merges.jsonl")).is_empty());
    assert!(lines(&alone.join("comm.jsonl")).is_empty());

    let m = eval(&ds, &dec, &tmp.path().join("report"));
    let run = &m["runs"]["dec"];
    let mg = &run["merges"];
    assert!(mg["pairs"].as_u64().unwrap() >= 4, "{mg}");
    assert!(mg["precision"].as_f64().unwrap() >= 0.95, "{mg}");
    assert!(mg["recall"].as_f64().unwrap() >= 0.9, "{mg}");
    assert_eq!(run["robots"]["auv1"]["frame_of"], "auv0");
    let joint = run["joint"]["ate_se3"]["stats"]["rmse"].as_f64().unwrap();
    let known = run["robots"]["auv1"]["ate_known_start"]["rmse"]
        .as_f64()
        .unwrap();
    assert!(joint < 0.06, "joint ATE {joint}");
    assert!(known < 0.1, "auv1 in auv0's frame: {known}");
    // Matched landmarks are written once.
    let map = &run["map"]["ospa"];
    assert_eq!(map["estimated"], map["truth"], "{map}");

    let m = eval(&ds, &alone, &tmp.path().join("report-alone"));
    let joint_alone = m["runs"]["alone"]["joint"]["ate_se3"]["stats"]["rmse"]
        .as_f64()
        .unwrap();
    assert!(joint_alone > 1.0, "alone, joint ATE {joint_alone}");
}

/// Known initial poses: the merge uses the scenario's start poses, T_a_b is exact.
#[test]
fn known_initial_poses_skip_the_alignment() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs", &[]);
    let out = tmp.path().join("known");
    run(&ds, &out, &["--known-initial-poses"]);
    let merges = lines(&out.join("merges.jsonl"));
    assert!(!merges.is_empty());
    // auv1 starts at (0, -12) facing north; auv0 at (-10, -6) facing east.
    let t = &merges[0]["T_a_b"]["translation"];
    assert!((t[0].as_f64().unwrap() - 10.0).abs() < 1e-9, "{t}");
    assert!((t[1].as_f64().unwrap() + 6.0).abs() < 1e-9, "{t}");
    let m = eval(&ds, &out, &tmp.path().join("report"));
    let known = m["runs"]["known"]["robots"]["auv1"]["ate_known_start"]["rmse"]
        .as_f64()
        .unwrap();
    assert!(known < 0.1, "{known}");
}

/// Faults: out of acoustic range nothing arrives and nothing merges (each robot alone, no
/// error); corrupted packets fail their checksum, are dropped and counted, and merging goes on.
#[test]
fn no_delivery_and_corruption() {
    let tmp = tempfile::tempdir().unwrap();
    let far = dataset(
        tmp.path(),
        "two-auvs",
        &[("range_m = 25.0", "range_m = 0.05\nfalloff_m = 0.01")],
    );
    let out = tmp.path().join("far");
    let text = run(&far, &out, &[]);
    assert!(text.contains("teams: auv0, auv1"), "{text}");
    assert!(lines(&out.join("merges.jsonl")).is_empty());
    assert!(
        lines(&out.join("comm.jsonl"))
            .iter()
            .all(|c| c["delivered"] == false)
    );
    let m = eval(&far, &out, &tmp.path().join("report"));
    assert_eq!(m["runs"]["far"]["robots"]["auv1"]["frame_of"], "auv1");

    let near = tmp.path().join("near");
    std::fs::create_dir(&near).unwrap();
    let ds = dataset(&near, "two-auvs", &[]);
    let bad = tmp.path().join("corrupt");
    let text = run(&ds, &bad, &["--corrupt-rate", "0.3"]);
    let dropped: usize = text
        .split("delivered, ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(dropped > 0, "{text}");
    assert!(!lines(&bad.join("merges.jsonl")).is_empty(), "{text}");
}

/// The same run at 1 and 2 threads writes the same files.
#[test]
fn team_runs_are_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs", &[]);
    let mut outs = Vec::new();
    for threads in ["1", "2"] {
        let out = tmp.path().join(format!("t{threads}"));
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_nekton"))
            .args(run_args(&ds, &out, &[]))
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(o.status.success());
        outs.push(out);
    }
    for f in [
        "comm.jsonl",
        "merges.jsonl",
        "map/landmarks.csv",
        "auv0/trajectory.tum",
        "auv1/trajectory.tum",
        "auv1/covariance.csv",
    ] {
        assert_eq!(
            std::fs::read(outs[0].join(f)).unwrap(),
            std::fs::read(outs[1].join(f)).unwrap(),
            "{f}"
        );
    }
}

/// A broken link log is bad input: one line naming the file and row, exit 2.
#[test]
fn a_bad_link_log_is_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs", &[]);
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

/// Known-start ATE RMSE of `robot` in `run` of a metrics.json.
fn known_ate(m: &serde_json::Value, run: &str, robot: &str) -> f64 {
    m["runs"][run]["robots"][robot]["ate_known_start"]["rmse"]
        .as_f64()
        .unwrap()
}

/// Central mode on `formation` (three AUVs line abreast, coupled through the network, sparse
/// tags): the joint filter with the coupled motion model tracks every robot far better than the
/// same filter that ignores the coupling, and stays consistent; the coupling is not applied
/// where the scenario flies no formation.
#[test]
fn central_formation_coupling_beats_the_uncoupled_filter() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "formation", &[]);
    let coupled = tmp.path().join("coupled");
    let free = tmp.path().join("free");
    let text = run(&ds, &coupled, &["--mode", "central"]);
    assert!(text.contains("formation factors"), "{text}");
    let text = run(&ds, &free, &["--mode", "central", "--no-coupling"]);
    assert!(text.contains("coupling ignored"), "{text}");
    assert!(lines(&coupled.join("merges.jsonl")).is_empty());
    let config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(coupled.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(config["config"]["mode"], "central", "{config}");
    assert_eq!(config["config"]["backend"], "ekf", "{config}");
    let mc = eval(&ds, &coupled, &tmp.path().join("rc"));
    let mf = eval(&ds, &free, &tmp.path().join("rf"));
    for robot in ["lead", "port", "starboard"] {
        let (c, f) = (
            known_ate(&mc, "coupled", robot),
            known_ate(&mf, "free", robot),
        );
        assert!(c < 0.5 * f, "{robot}: coupled ATE {c} m, uncoupled {f} m");
        assert!(c < 1.5, "{robot}: coupled ATE {c} m");
        let anees = mc["runs"]["coupled"]["robots"][robot]["pose_nees"]["anees"]
            .as_f64()
            .unwrap();
        assert!(anees < 15.0, "{robot}: pose ANEES {anees}");
    }
    let (mc_map, mf_map) = (
        mc["runs"]["coupled"]["map"]["rmse_se3_m"].as_f64().unwrap(),
        mf["runs"]["free"]["map"]["rmse_se3_m"].as_f64().unwrap(),
    );
    assert!(mc_map < 0.5 * mf_map, "map {mc_map} m vs {mf_map} m");

    // No formation flown: nothing to couple.
    let loose = tmp.path().join("loose");
    std::fs::create_dir(&loose).unwrap();
    let ds = dataset(
        &loose,
        "formation",
        &[("enabled = true", "enabled = false")],
    );
    let text = run(&ds, &loose.join("r"), &["--mode", "central"]);
    assert!(text.contains("no formation in the scenario"), "{text}");
}
