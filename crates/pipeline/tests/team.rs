//! Multi-robot runs end to end, in process against the typed metrics: merging over the
//! acoustic links, frames of the results, faults, the naive id-trusting merge beside the
//! geometric one, central mode and its formation coupling, determinism at any thread count.
//! What only the command line does (exit codes, one-line errors naming flags) stays in the
//! binary's `tests/team.rs`.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use nekton_dataset::{CommRecord, DatasetDir, MergeRecord, ResultsDir};
use nekton_eval::Metrics;
use nekton_pipeline::{BackendKind, MergeKind, ModeKind, Quiet, RunOptions, evaluate, run};

use common::{dataset, labels};

/// Runs `opts` on `ds` into `out` and returns the summary's lines as `nekton run` prints them.
fn run_lines(ds: &Path, out: &Path, opts: &RunOptions) -> String {
    run(ds, out, opts, false, &Quiet).unwrap().lines.join("\n")
}

/// [`run_lines`] on a rayon pool of `threads` threads.
fn run_on_threads(ds: &Path, out: &Path, opts: &RunOptions, threads: usize) -> String {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(|| run_lines(ds, out, opts))
}

/// The metrics of `results` against `ds`, with the report written to `report`.
fn eval(ds: &Path, results: &Path, report: &Path) -> Metrics {
    let out = evaluate(ds, &[results.to_path_buf()], report).unwrap();
    let mut runs = out.runs.into_iter();
    let (label, m) = runs.next().unwrap();
    assert!(runs.next().is_none());
    let name = results.file_name().unwrap().to_str().unwrap();
    assert_eq!(label, name, "the report labels a run by its directory");
    m
}

fn merges(results: &Path) -> Vec<MergeRecord> {
    ResultsDir::open(results).unwrap().read_merges().unwrap()
}

fn comm(results: &Path) -> Vec<CommRecord> {
    ResultsDir::open(results).unwrap().read_comm().unwrap()
}

/// Known-start ATE RMSE of `robot`.
fn known_ate(m: &Metrics, robot: &str) -> f64 {
    m.robots[robot].ate_known_start.rmse
}

/// Joint ATE RMSE under one shared SE(3) fit.
fn joint_ate(m: &Metrics) -> f64 {
    m.joint.ate_se3.as_ref().unwrap().stats.rmse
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
    let out = run_lines(&ds, &dec, &labels());
    assert!(out.contains("teams: auv0+auv1"), "{out}");
    let alone_opts = RunOptions {
        mode: ModeKind::Alone,
        ..labels()
    };
    run_lines(&ds, &alone, &alone_opts);
    let sent = comm(&dec);
    assert!(sent.len() >= 10, "{} messages", sent.len());
    assert!(sent.iter().all(|c| c.bytes <= 192));
    assert!(sent.iter().any(|c| c.delivered));
    assert!(sent.iter().any(|c| !c.delivered), "10% loss");
    let merged = merges(&dec);
    assert!(!merged.is_empty());
    assert_eq!(merged[0].robots[0], "auv0");
    assert!(merges(&alone).is_empty());
    assert!(comm(&alone).is_empty());

    let run = eval(&ds, &dec, &tmp.path().join("report"));
    let mg = &run.merges;
    assert!(mg.pairs >= 4, "{mg:?}");
    assert_eq!(mg.correct_pairs, mg.pairs, "{mg:?}");
    assert!(mg.recall.unwrap() >= 0.9, "{mg:?}");
    assert_eq!(run.robots["auv1"].frame_of, "auv0");
    let joint = joint_ate(&run);
    let known = known_ate(&run, "auv1");
    assert!(joint < 0.06, "joint ATE {joint}");
    assert!(known < 0.1, "auv1 in auv0's frame: {known}");
    // Matched landmarks are written once.
    let map = &run.map.ospa;
    assert_eq!(map.estimated, map.truth, "{map:?}");

    let m = eval(&ds, &alone, &tmp.path().join("report-alone"));
    let joint_alone = joint_ate(&m);
    assert!(joint_alone > 1.0, "alone, joint ATE {joint_alone}");
}

/// Known initial poses: the merge uses the scenario's start poses, T_a_b is exact.
#[test]
fn known_initial_poses_skip_the_alignment() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(tmp.path(), "two-auvs", &[]);
    let out = tmp.path().join("known");
    let known_opts = RunOptions {
        known_initial_poses: true,
        ..labels()
    };
    run_lines(&ds, &out, &known_opts);
    let merged = merges(&out);
    assert!(!merged.is_empty());
    // auv1 starts at (0, -12) facing north; auv0 at (-10, -6) facing east.
    let t = merged[0].a_from_b.translation.vector;
    assert!((t[0] - 10.0).abs() < 1e-9, "{t}");
    assert!((t[1] + 6.0).abs() < 1e-9, "{t}");
    let m = eval(&ds, &out, &tmp.path().join("report"));
    let known = known_ate(&m, "auv1");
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
    let text = run_lines(&far, &out, &labels());
    assert!(text.contains("teams: auv0, auv1"), "{text}");
    assert!(merges(&out).is_empty());
    assert!(comm(&out).iter().all(|c| !c.delivered));
    let m = eval(&far, &out, &tmp.path().join("report"));
    assert_eq!(m.robots["auv1"].frame_of, "auv1");

    let near = tmp.path().join("near");
    std::fs::create_dir(&near).unwrap();
    let ds = dataset(&near, "two-auvs", &[]);
    let bad = tmp.path().join("corrupt");
    let corrupt = RunOptions {
        corrupt_rate: 0.3,
        ..labels()
    };
    let text = run_lines(&ds, &bad, &corrupt);
    let dropped: usize = text
        .split("delivered, ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap();
    assert!(dropped > 0, "{text}");
    assert!(!merges(&bad).is_empty(), "{text}");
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
    run_on_threads(&ds, &one, &labels(), 1);
    run_on_threads(&ds, &two, &labels(), 2);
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
    let central = RunOptions {
        mode: ModeKind::Central,
        ..labels()
    };
    let text = run_lines(&ds, &coupled, &central);
    // One factor per robot pair and slot with a packet delivered either way (both directions
    // delivered state one relative position, not two): counted from comm/links.csv.
    let factors: usize = text
        .split(" formation factors")
        .next()
        .and_then(|s| s.rsplit(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{text}"));
    let mut pairs = BTreeSet::new();
    let mut directed = 0;
    for l in DatasetDir::open(&ds).unwrap().read_links().unwrap() {
        if l.delivered && l.strength > 0.0 {
            let (a, b) = (
                l.from.as_str().min(l.to.as_str()),
                l.from.as_str().max(l.to.as_str()),
            );
            pairs.insert((l.timestamp, a.to_owned(), b.to_owned()));
            directed += 1;
        }
    }
    assert_eq!(factors, pairs.len(), "{text}");
    assert!(
        directed > pairs.len(),
        "some slots deliver both ways: {directed} links"
    );
    let uncoupled = RunOptions {
        coupling: false,
        ..central
    };
    let text = run_lines(&ds, &free, &uncoupled);
    assert!(text.contains("coupling ignored"), "{text}");
    // One frame-join record per other robot at its first frame: nothing matched, nothing sent.
    let joins = merges(&coupled);
    assert_eq!(joins.len(), 2);
    assert!(
        joins
            .iter()
            .all(|j| j.robots[0] == "lead" && j.matched.is_empty() && j.bytes == 0)
    );
    assert!(comm(&coupled).is_empty());
    let results = ResultsDir::open(&coupled).unwrap();
    let config = &results.manifest().config;
    assert_eq!(config["mode"], "central", "{config:?}");
    assert_eq!(config["backend"], "ekf", "{config:?}");
    let mc = eval(&ds, &coupled, &tmp.path().join("rc"));
    let mf = eval(&ds, &free, &tmp.path().join("rf"));
    for robot in ["lead", "port", "starboard"] {
        let (c, f) = (known_ate(&mc, robot), known_ate(&mf, robot));
        assert!(c < 0.5 * f, "{robot}: coupled ATE {c} m, uncoupled {f} m");
        assert!(c < 1.5, "{robot}: coupled ATE {c} m");
        let anees = mc.robots[robot].pose_nees.as_ref().unwrap().anees;
        assert!(anees < 15.0, "{robot}: pose ANEES {anees}");
    }
    let (mc_map, mf_map) = (mc.map.rmse_se3_m.unwrap(), mf.map.rmse_se3_m.unwrap());
    assert!(mc_map < 0.5 * mf_map, "map {mc_map} m vs {mf_map} m");

    // The same central run on one thread writes the same files.
    let again = tmp.path().join("again");
    run_on_threads(&ds, &again, &central, 1);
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
    // Bad settings are bad input, with nothing written (the command line's one line naming
    // the flag and its exit code are the binary's tests/team.rs).
    for bad_opts in [
        RunOptions {
            coupling_sigma_m: 0.0,
            ..central
        },
        RunOptions {
            roi: true,
            ..central
        },
    ] {
        let bad = tmp.path().join("bad");
        let e = run(&ds, &bad, &bad_opts, false, &Quiet).unwrap_err();
        assert!(e.is_bad_input(), "{e}");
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
    let text = run_lines(&ds, &loose.join("r"), &central);
    assert!(text.contains("no formation in the scenario"), "{text}");
}

/// `world/landmarks.csv` of a dataset whose tag ids are unique: tag id → physical landmark.
fn landmark_of_tag(ds: &Path) -> BTreeMap<u32, u32> {
    let mut out = BTreeMap::new();
    for row in DatasetDir::open(ds).unwrap().read_landmarks().unwrap() {
        let (landmark, tag) = (row.landmark.0, row.tag_id.0);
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
    landmark_of_tag: &BTreeMap<u32, u32>,
) -> BTreeMap<u32, Vec<MapRow>> {
    let mut out: BTreeMap<u32, Vec<MapRow>> = BTreeMap::new();
    for row in ResultsDir::open(results)
        .unwrap()
        .read_map_landmarks()
        .unwrap()
    {
        let tag = row.tag_id.0;
        let landmark = *landmark_of_tag
            .get(&tag)
            .unwrap_or_else(|| panic!("{}: tag id {tag} is on no landmark", results.display()));
        let v = row.position_variance;
        out.entry(landmark).or_default().push((
            row.landmark_key.to_string(),
            row.world_from_tag.translation.vector.into(),
            v.x + v.y + v.z,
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
    let central_opts = RunOptions {
        mode: ModeKind::Central,
        ..labels()
    };
    run_lines(&ds, &central, &central_opts);
    let dec_opts = RunOptions {
        known_initial_poses: true,
        backend: BackendKind::Ekf,
        max_active: 10,
        ..labels()
    };
    run_lines(&ds, &dec, &dec_opts);
    let sent = comm(&dec);
    assert!(sent.len() >= 50 && sent.iter().all(|c| c.delivered));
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
    let rows = |m: &BTreeMap<u32, Vec<MapRow>>| m.values().map(Vec::len).sum::<usize>();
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
    let nees = |m: &Metrics| {
        let n = m.map.landmark_nees.as_ref().unwrap();
        (n.anees, n.anees_bounds_95[1])
    };
    let (m_central, m_dec) = (
        eval(&ds, &central, &tmp.path().join("rc")),
        eval(&ds, &dec, &tmp.path().join("rd")),
    );
    // The same by eval's truth association (each key's physical tag by its detections' labels):
    // no physical tag stands for two rows, every row stands for a tag, and both maps hold as many.
    for (m, run) in [(&m_central, "central"), (&m_dec, "dec")] {
        let map = &m.map;
        assert_eq!(map.duplicated_tags, 0, "{run}: {map:?}");
        assert_eq!(map.matched, map.landmarks, "{run}: {map:?}");
        assert_eq!(map.landmarks, mc.len(), "{run}: {map:?}");
    }
    let (c_nees, upper) = nees(&m_central);
    let (d_nees, _) = nees(&m_dec);
    assert!(
        d_nees <= 1.2 * c_nees.max(upper),
        "decentral landmark ANEES {d_nees}, central {c_nees}, bound {upper}"
    );
}

/// Ambiguous ids (`four-auvs-reuse`, every id on three tags), 60 s: the geometric merge's
/// correspondences are all right (precision 1) and complete for what was received (recall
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
    run_lines(&ds, &geo, &labels());
    let trust_ids = RunOptions {
        merge: MergeKind::Id,
        ..labels()
    };
    run_lines(&ds, &id, &trust_ids);
    let g = eval(&ds, &geo, &tmp.path().join("rg"));
    let n = eval(&ds, &id, &tmp.path().join("ri"));
    let (gm, nm) = (&g.merges, &n.merges);
    assert!(gm.pairs >= 40, "{gm:?}");
    assert_eq!(gm.correct_pairs, gm.pairs, "{gm:?}");
    assert!(gm.recall_received.unwrap() >= 0.9, "{gm:?}");
    assert!(
        nm.precision.unwrap() < gm.precision.unwrap() - 0.1,
        "{nm:?}"
    );
    assert!(
        nm.recall_received.unwrap() < gm.recall_received.unwrap(),
        "{nm:?}"
    );
    let map = |r: &Metrics| r.map.rmse_se3_m.unwrap();
    assert!(map(&g) < 0.05, "geometric map {}", map(&g));
    assert!(
        map(&n) > 10.0 * map(&g),
        "id map {} vs {}",
        map(&n),
        map(&g)
    );
}

/// ESEIF relocalises from several gated tags' corners at the current estimate: on
/// `four-auvs-reuse` (40 s, alone) one tag's PnP, without a prior, once moved auv2 by 0.54 m
/// sideways, after which every detection became a new landmark (235 for 14 tags, ATE 5.8 m,
/// 100 s of dense solves). timing.json and the summary count the relocalisations and the frames
/// cut back by SEIF sparsification instead.
#[test]
fn eseif_relocalisation_does_not_teleport_the_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = dataset(
        tmp.path(),
        "four-auvs-reuse",
        &[("duration_s = 100.0", "duration_s = 40.0")],
    );
    let out = tmp.path().join("eseif");
    let eseif_alone = RunOptions {
        mode: ModeKind::Alone,
        backend: BackendKind::Eseif,
        ..labels()
    };
    let text = run_lines(&ds, &out, &eseif_alone);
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
        let ate = known_ate(&m, robot);
        assert!(ate < 0.5, "{robot}: ATE {ate} m");
    }
    // ESEIF refreshes the whole state exactly every ESEIF_REFRESH_FRAMES frames (its bounded
    // relaxation alone let long-survey's velocity run away): 401 frames, 2 refreshes, plus at
    // most the final map's solve.
    let timing = ResultsDir::open(&out).unwrap().read_timing().unwrap();
    let every = nekton_seif::seif::ESEIF_REFRESH_FRAMES;
    for (robot, r) in &timing.run.unwrap().robots {
        let refreshes = r.frames_processed / every;
        assert_eq!(refreshes, 2, "{robot}: {} frames", r.frames_processed);
        assert!(
            (refreshes..=refreshes + 1).contains(&r.exact_solves),
            "{robot}: {} exact solves",
            r.exact_solves
        );
        assert_eq!(r.solver_failures, 0, "{robot}");
        assert!(r.relocalisations > 0, "{robot}: no relocalisation");
        assert!(
            text.contains(&format!(
                "{robot}: ESEIF relocalised {} time",
                r.relocalisations
            )),
            "{robot}\n{text}"
        );
    }
}

/// The team frame's covariance holds the alignments' uncertainty (`merge::frame`): with the
/// dense EKF on `demo` (labels, no images) over four seeds, every robot's pose ANEES in the team
/// frame averages inside [3, 12] (χ²₆: 6; measured auv0 8.9, auv1 8.7, auv2 7.0; the labels
/// front-end's EKF is itself about 1.5× overconfident, root robot included), and the merged
/// robots' average is within 1.5× of the root's. At commit 9e1744d, the alignment's uncertainty
/// left out, the merged robots' were 95 and 77 against the root's 9.6 on seed 5; with the
/// alignment stated with the 5 cm robustness floor they fall under 3 (0.75–1.8). The landmarks'
/// ANEES (χ²₃: 3) averages inside [1.5, 9] (measured 5.9).
#[test]
fn team_frame_covariances_hold_the_alignment_uncertainty() {
    let tmp = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        backend: BackendKind::Ekf,
        ..labels()
    };
    let mut pose: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut landmark = Vec::new();
    for seed in [1, 2, 3, 4] {
        let dir = tmp.path().join(format!("seed{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        let ds = dataset(&dir, "demo", &[("seed = 5", &format!("seed = {seed}"))]);
        let out = dir.join("ekf");
        let lines = run_lines(&ds, &out, &opts);
        assert!(
            lines.contains("teams: auv0+auv1+auv2"),
            "seed {seed}: {lines}"
        );
        let m = eval(&ds, &out, &dir.join("report"));
        for (robot, r) in &m.robots {
            pose.entry(robot.clone())
                .or_default()
                .push(r.pose_nees.as_ref().unwrap().anees);
        }
        landmark.push(m.map.landmark_nees.as_ref().unwrap().anees);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let root = mean(&pose["auv0"]);
    for (robot, v) in &pose {
        let m = mean(v);
        assert!((3.0..12.0).contains(&m), "{robot}: pose ANEES {v:?}");
        assert!(m <= 1.5 * root, "{robot}: pose ANEES {v:?}, auv0 {root}");
    }
    assert!(
        (1.5..9.0).contains(&mean(&landmark)),
        "landmark ANEES {landmark:?}"
    );
}

/// Revocation: on `aliased` with the ambiguity and chance tests off (`permissive_alignment`),
/// the robots merge on wrong pairs (seed 4: one merge record, seed 6: three; every pair wrong,
/// measured). Each false link is
/// revoked once the grown maps contradict it (more of the source's landmarks on the receiver's
/// tags of other ids than on its own): the pair's records are undone and the robots end in
/// their own frames. How much of each filter recovers depends on how long the link stood
/// (docs/merge.md, "Revocation"), so this test pins the revocation, not the NEES.
#[test]
fn false_merges_let_through_are_revoked_and_the_team_split_again() {
    let tmp = tempfile::tempdir().unwrap();
    let opts = RunOptions {
        permissive_alignment: true,
        ..labels()
    };
    for seed in [4, 6] {
        let dir = tmp.path().join(format!("aliased-{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        let seeded = format!("seed = {seed}\n");
        let ds = dataset(&dir, "aliased", &[("seed = 17\n", &seeded)]);
        let out = dir.join("run");
        let lines = run_lines(&ds, &out, &opts);
        assert!(lines.contains("teams: auv0, auv1"), "seed {seed}: {lines}");
        assert!(lines.contains("withdrawn when the grown maps"), "{lines}");
        let records = merges(&out);
        let revoked = records.iter().filter(|m| m.revoked).count();
        assert!(revoked >= 1, "seed {seed}: {records:?}");
        // The last record of the pair is a revocation: nothing stands.
        assert!(records.last().unwrap().revoked, "seed {seed}");
        let m = eval(&ds, &out, &dir.join("report"));
        assert_eq!(m.merges.revocations, revoked);
        assert_eq!(m.merges.correct_pairs, 0, "aliased: every pair is wrong");
        for (robot, r) in &m.robots {
            assert_eq!(&r.frame_of, robot, "seed {seed}");
        }
    }
}

/// Perceptual aliasing (`aliased`: 240 tags on a 1.5 m grid with 6 ids, two robots surveying
/// disjoint halves in acoustic range): nothing is shared, so no merge may happen. On seeds 1,
/// 4 and 6 pairwise consistency and the ambiguity ratio alone let 4–35 wrong pairs through
/// (measured); the chance test refuses them. Where the surveys share a strip
/// (`aliased-strip`), the robots still merge there, on correct pairs only.
#[test]
fn aliased_grid_refuses_strangers_and_merges_a_shared_strip() {
    let tmp = tempfile::tempdir().unwrap();
    for seed in [1, 4, 6] {
        let dir = tmp.path().join(format!("aliased-{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        let seeded = format!("seed = {seed}\n");
        let ds = dataset(&dir, "aliased", &[("seed = 17\n", &seeded)]);
        let out = dir.join("run");
        let lines = run_lines(&ds, &out, &labels());
        assert!(lines.contains("teams: auv0, auv1"), "seed {seed}: {lines}");
        assert!(merges(&out).is_empty(), "seed {seed}: {:?}", merges(&out));
        assert!(
            comm(&out).iter().any(|c| c.delivered),
            "seed {seed}: in range"
        );
    }
    for seed in [1, 2] {
        let dir = tmp.path().join(format!("strip-{seed}"));
        std::fs::create_dir_all(&dir).unwrap();
        let seeded = format!("seed = {seed}\n");
        let ds = dataset(&dir, "aliased-strip", &[("seed = 17\n", &seeded)]);
        let out = dir.join("run");
        run_lines(&ds, &out, &labels());
        let m = eval(&ds, &out, &dir.join("report"));
        let mg = &m.merges;
        assert!(mg.pairs >= 30, "seed {seed}: {mg:?}");
        assert_eq!(mg.correct_pairs, mg.pairs, "seed {seed}: {mg:?}");
        assert!(mg.recall.unwrap() >= 0.95, "seed {seed}: {mg:?}");
        assert_eq!(m.robots["auv1"].frame_of, "auv0");
        let joint = joint_ate(&m);
        assert!(joint < 0.05, "seed {seed}: joint ATE {joint}");
    }
}
