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

/// `run` with `RAYON_NUM_THREADS=threads`.
fn run_on_threads(ds: &Path, out: &Path, extra: &[&str], threads: &str) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_nekton"))
        .args(run_args(ds, out, extra))
        .env("RAYON_NUM_THREADS", threads)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Each of `files` is byte-identical under `a` and `b`.
fn assert_same_files(a: &Path, b: &Path, files: &[&str]) {
    for f in files {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
}

/// The same run at 1 and 2 threads writes the same files.
#[test]
fn team_runs_are_deterministic() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs", &[]);
    let (one, two) = (tmp.path().join("t1"), tmp.path().join("t2"));
    run_on_threads(&ds, &one, &[], "1");
    run_on_threads(&ds, &two, &[], "2");
    assert_same_files(
        &one,
        &two,
        &[
            "comm.jsonl",
            "merges.jsonl",
            "map/landmarks.csv",
            "auv0/trajectory.tum",
            "auv1/trajectory.tum",
            "auv1/covariance.csv",
        ],
    );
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
    // One factor per robot pair and slot with a packet delivered either way (both directions
    // delivered state one relative position, not two): counted from comm/links.csv.
    let factors: usize = text
        .split(" formation factors")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    let mut pairs = std::collections::BTreeSet::new();
    let mut directed = 0;
    for l in std::fs::read_to_string(ds.join("comm/links.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
    {
        let f: Vec<&str> = l.split(',').collect();
        if f[5] == "1" && f[4].parse::<f64>().unwrap() > 0.0 {
            let (a, b) = (f[1].min(f[2]), f[1].max(f[2]));
            pairs.insert((f[0].to_owned(), a.to_owned(), b.to_owned()));
            directed += 1;
        }
    }
    assert_eq!(factors, pairs.len(), "{text}");
    assert!(
        directed > pairs.len(),
        "some slots deliver both ways: {directed} links"
    );
    let text = run(&ds, &free, &["--mode", "central", "--no-coupling"]);
    assert!(text.contains("coupling ignored"), "{text}");
    // One frame-join record per other robot at its first frame: nothing matched, nothing sent.
    let joins = lines(&coupled.join("merges.jsonl"));
    assert_eq!(joins.len(), 2);
    assert!(joins.iter().all(|j| j["robots"][0] == "lead"
        && j["matched"].as_array().unwrap().is_empty()
        && j["bytes"] == 0));
    assert!(lines(&coupled.join("comm.jsonl")).is_empty());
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

    // The same central run on one thread writes the same files.
    let again = tmp.path().join("again");
    run_on_threads(&ds, &again, &["--mode", "central"], "1");
    assert_same_files(
        &coupled,
        &again,
        &[
            "map/landmarks.csv",
            "port/trajectory.tum",
            "starboard/covariance.csv",
            "lead/associations.csv",
        ],
    );
    // Bad settings are one line and exit 2, with nothing written.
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

/// `world/landmarks.csv` of a dataset whose tag ids are unique: tag id → physical landmark.
fn landmark_of_tag(ds: &Path) -> std::collections::BTreeMap<u32, u32> {
    let mut out = std::collections::BTreeMap::new();
    for l in std::fs::read_to_string(ds.join("world/landmarks.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
    {
        let f: Vec<&str> = l.split(',').collect();
        let (landmark, tag): (u32, u32) = (f[0].parse().unwrap(), f[1].parse().unwrap());
        assert!(
            out.insert(tag, landmark).is_none(),
            "tag id {tag} on two landmarks: the map cannot be keyed by tag id"
        );
    }
    out
}

/// One row of `map/landmarks.csv`: key, position, variance trace.
type MapRow = (String, [f64; 3], f64);

/// `map/landmarks.csv` by the physical landmark each row stands for (`landmark_of_tag`): every
/// row is kept, so a landmark mapped twice shows as two rows under one key.
fn map_by_landmark(
    results: &Path,
    landmark_of_tag: &std::collections::BTreeMap<u32, u32>,
) -> std::collections::BTreeMap<u32, Vec<MapRow>> {
    let mut out: std::collections::BTreeMap<u32, Vec<MapRow>> = Default::default();
    for l in std::fs::read_to_string(results.join("map/landmarks.csv"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
    {
        let f: Vec<&str> = l.split(',').collect();
        let num = |i: usize| f[i].parse::<f64>().unwrap();
        let tag: u32 = f[1].parse().unwrap();
        let landmark = *landmark_of_tag
            .get(&tag)
            .unwrap_or_else(|| panic!("{}: tag id {tag} is on no landmark", results.display()));
        out.entry(landmark).or_default().push((
            f[0].to_owned(),
            [num(2), num(3), num(4)],
            num(9) + num(10) + num(11),
        ));
    }
    out
}

/// Two robots, known starts, every packet delivered, a large budget, 100 s (100 slots of
/// repeated exchanges): the decentral merged map — each robot its own EKF, the estimator the
/// central reference uses — equals the central joint filter's within millimetres; no landmark's
/// covariance shrinks below the central one, and the map NEES stays where the central filter's
/// is (nothing is counted twice, and the summaries' missing cross-covariances are not taken for
/// independence).
#[test]
fn decentral_matches_central_and_counts_nothing_twice() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(
        tmp.path(),
        "two-auvs",
        &[
            ("duration_s = 60.0", "duration_s = 100.0"),
            ("range_m = 25.0", "range_m = 10000.0"),
            ("packet_loss = 0.1", "packet_loss = 0.0"),
            ("bandwidth_bps = 1200.0", "bandwidth_bps = 100000.0"),
        ],
    );
    let (central, dec) = (tmp.path().join("central"), tmp.path().join("dec"));
    run(&ds, &central, &["--mode", "central"]);
    run(
        &ds,
        &dec,
        &[
            "--known-initial-poses",
            "--backend",
            "ekf",
            "--max-active",
            "10",
        ],
    );
    let comm = lines(&dec.join("comm.jsonl"));
    assert!(comm.len() >= 50 && comm.iter().all(|c| c["delivered"] == true));
    // Keyed by the physical landmark, every row kept: a landmark mapped twice (or missing in
    // one map) fails here, which keying rows by tag id into a map would hide.
    let truth = landmark_of_tag(&ds);
    let (mc, md) = (
        map_by_landmark(&central, &truth),
        map_by_landmark(&dec, &truth),
    );
    for (name, m) in [("central", &mc), ("decentral", &md)] {
        let twice: Vec<_> = m.iter().filter(|(_, rows)| rows.len() > 1).collect();
        assert!(
            twice.is_empty(),
            "{name}: landmarks mapped twice: {twice:?}"
        );
    }
    assert_eq!(
        mc.keys().collect::<Vec<_>>(),
        md.keys().collect::<Vec<_>>(),
        "the same physical landmarks"
    );
    let rows =
        |m: &std::collections::BTreeMap<u32, Vec<MapRow>>| m.values().map(Vec::len).sum::<usize>();
    assert_eq!(
        rows(&mc),
        rows(&md),
        "as many map rows (landmarks) centrally as decentrally"
    );
    // Both maps are in auv0's frame.
    let mut sq = 0.0;
    for (landmark, rows) in &mc {
        let (_, c, var) = &rows[0];
        let (_, d, var_d) = &md[landmark][0];
        let e = ((c[0] - d[0]).powi(2) + (c[1] - d[1]).powi(2) + (c[2] - d[2]).powi(2)).sqrt();
        assert!(
            e < 0.02,
            "landmark {landmark}: decentral {d:?} vs central {c:?}"
        );
        sq += e * e;
        assert!(
            *var_d >= 0.95 * var,
            "landmark {landmark}: decentral variance {var_d} below the central {var}"
        );
    }
    let rms = (sq / mc.len() as f64).sqrt();
    assert!(rms < 0.01, "map difference RMS {rms} m");
    let nees = |m: &serde_json::Value, run: &str| {
        let n = &m["runs"][run]["map"]["landmark_nees"];
        (
            n["anees"].as_f64().unwrap(),
            n["anees_bounds_95"][1].as_f64().unwrap(),
        )
    };
    let (m_central, m_dec) = (
        eval(&ds, &central, &tmp.path().join("rc")),
        eval(&ds, &dec, &tmp.path().join("rd")),
    );
    // The same by eval's truth association (each key's physical tag by its detections' labels):
    // no physical tag stands for two rows, every row stands for a tag, and both maps hold as many.
    for (m, run) in [(&m_central, "central"), (&m_dec, "dec")] {
        let map = &m["runs"][run]["map"];
        assert_eq!(map["duplicated_tags"], 0, "{run}: {map}");
        assert_eq!(map["matched"], map["landmarks"], "{run}: {map}");
        assert_eq!(
            map["landmarks"].as_u64(),
            Some(mc.len() as u64),
            "{run}: {map}"
        );
    }
    let (c_nees, upper) = nees(&m_central, "central");
    let (d_nees, _) = nees(&m_dec, "dec");
    assert!(
        d_nees <= 1.2 * c_nees.max(upper),
        "decentral landmark ANEES {d_nees}, central {c_nees}, bound {upper}"
    );
}

/// Ambiguous ids (`four-auvs-reuse`, every id on three tags), 60 s: the geometric merge's
/// correspondences are right (precision ≥ 0.95) and complete for what was received (recall
/// over received summaries ≥ 0.9); trusting ids, measured beside it, is worse on both and wrecks
/// the map.
#[test]
fn ambiguous_ids_geometric_merge_against_trusting_ids() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(
        tmp.path(),
        "four-auvs-reuse",
        &[("duration_s = 100.0", "duration_s = 60.0")],
    );
    let (geo, id) = (tmp.path().join("geo"), tmp.path().join("id"));
    run(&ds, &geo, &[]);
    run(&ds, &id, &["--merge", "id"]);
    let m = eval(&ds, &geo, &tmp.path().join("rg"));
    let g = &m["runs"]["geo"];
    let m = eval(&ds, &id, &tmp.path().join("ri"));
    let n = &m["runs"]["id"];
    let f = |r: &serde_json::Value, k: &str| r["merges"][k].as_f64().unwrap();
    assert!(
        g["merges"]["pairs"].as_u64().unwrap() >= 40,
        "{}",
        g["merges"]
    );
    assert!(f(g, "precision") >= 0.95, "{}", g["merges"]);
    assert!(f(g, "recall_received") >= 0.9, "{}", g["merges"]);
    assert!(
        f(n, "precision") < f(g, "precision") - 0.1,
        "{}",
        n["merges"]
    );
    assert!(
        f(n, "recall_received") < f(g, "recall_received"),
        "{}",
        n["merges"]
    );
    let map = |r: &serde_json::Value| r["map"]["rmse_se3_m"].as_f64().unwrap();
    assert!(map(g) < 0.05, "geometric map {}", map(g));
    assert!(map(n) > 10.0 * map(g), "id map {} vs {}", map(n), map(g));
}

/// ESEIF relocalisation keeps the old state's (inflated) marginal as a prior: on
/// `four-auvs-reuse` (40 s, alone) one tag's PnP once moved auv2 by 0.54 m sideways, after which
/// every detection became a new landmark (235 for 14 tags, ATE 5.8 m, 100 s of dense solves).
#[test]
fn eseif_relocalisation_does_not_teleport_the_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(
        tmp.path(),
        "four-auvs-reuse",
        &[("duration_s = 100.0", "duration_s = 40.0")],
    );
    let out = tmp.path().join("eseif");
    let text = run(&ds, &out, &["--mode", "alone", "--backend", "eseif"]);
    let m = eval(&ds, &out, &tmp.path().join("r"));
    for robot in ["auv0", "auv1", "auv2", "auv3"] {
        let landmarks: usize = text
            .lines()
            .find(|l| l.starts_with(&format!("{robot}:")))
            .and_then(|l| l.split(", ").nth(2))
            .and_then(|s| s.split(' ').next())
            .and_then(|s| s.parse().ok())
            .unwrap();
        assert!(landmarks <= 25, "{robot}: {landmarks} landmarks\n{text}");
        let ate = known_ate(&m, "eseif", robot);
        assert!(ate < 0.5, "{robot}: ATE {ate} m");
    }
}
