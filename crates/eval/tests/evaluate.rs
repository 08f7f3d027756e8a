//! `evaluate` and `write_report` on fixture runs: a hand-made dataset and one from
//! `nekton generate`, each with a FAKE RESULTS/ made from the truth plus noise
//! (tests/common/mod.rs).

#![allow(clippy::unwrap_used)]

mod common;

use std::fs;
use std::path::Path;

use common::{FakeRun, fake_results, fake_results_injected, generate, handmade_dataset};
use nekton_dataset::{DatasetDir, ResultsDir};
use nekton_eval::{EvalError, Metrics, default_labels, evaluate, write_report};

fn report(
    runs: &[(String, Metrics)],
    dataset: &DatasetDir,
    results: &[ResultsDir],
    out: &Path,
) -> nekton_eval::ReportFiles {
    let files = write_report(runs, dataset, results, out).unwrap();
    if let Ok(sample) = std::env::var("NEKTON_EVAL_SAMPLE_DIR") {
        // For looking at the plots by hand: NEKTON_EVAL_SAMPLE_DIR=/tmp/nekton-eval-sample.
        let dest = Path::new(&sample).join(out.file_name().unwrap());
        fs::create_dir_all(Path::new(&sample)).unwrap();
        write_report(runs, dataset, results, &dest).unwrap();
    }
    files
}

#[test]
fn handmade_run_metrics_are_as_constructed() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let run = FakeRun {
        p_wrong: 0.0,
        p_reject: 0.0,
        p_false_new: 0.0,
        p_false_detection: 0.0,
        ..FakeRun::default()
    };
    let (results, injected) = fake_results_injected(&dataset, &tmp.path().join("RESULTS"), &run);
    let inj = &injected["auv0"];
    let m = evaluate(&dataset, &results).unwrap();
    let r = &m.robots["auv0"];
    assert_eq!(r.matched_poses, 101);
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    // Perfect association: every score is 1 and nothing is counted as an error.
    let da = &r.data_association["id"];
    assert_eq!(da.precision, Some(1.0), "{da:?}");
    assert_eq!(da.recall, Some(1.0));
    assert_eq!(
        da.wrong_associations + da.false_new_landmarks + da.rejects,
        0
    );
    // The known-start ATE is exactly the RMS of the injected position errors (the estimate is
    // written in the frame of the true start), and the fit can only lower it.
    let known = r.ate_known_start.rmse;
    let injected_rms = rms(&inj.position_errors);
    assert!(
        (known - injected_rms).abs() < 1e-9,
        "{known} vs {injected_rms}"
    );
    assert!(r.ate_se3.as_ref().unwrap().stats.rmse <= known + 1e-12);
    // The NEES is exactly the mean of the injected errors' NEES under the covariance written.
    let nees = r.pose_nees.as_ref().unwrap();
    let expected = mean(&inj.nees);
    assert!(
        (nees.anees - expected).abs() < 1e-9 * expected,
        "{nees:?} vs {expected}"
    );
    // Map: every key stands for its tag, and the RMSE is the injected landmark errors' RMS.
    assert_eq!(m.map.matched, m.map.landmarks);
    assert_eq!(m.map.landmarks, inj.landmark_errors.len());
    assert_eq!(m.map.duplicated_tags, 0);
    let rmse = m.map.rmse_known_start_m.unwrap();
    let injected_map = rms(&inj.landmark_errors);
    assert!(
        (rmse - injected_map).abs() < 1e-9,
        "{rmse} vs {injected_map}"
    );
    assert!(m.map.ospa.distance_m < 0.1, "{:?}", m.map.ospa);
    assert_eq!(m.map.ospa.cardinality_m, 0.0, "all seen tags are mapped");
    // One robot, no links: no merges, no messages.
    assert_eq!((m.merges.merges, m.comm.messages), (0, 0));
    assert_eq!(m.merges.precision, None);
}

#[test]
fn injected_association_errors_lower_the_scores() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let run = FakeRun {
        p_wrong: 0.1,
        p_reject: 0.05,
        p_false_detection: 0.2,
        ..FakeRun::default()
    };
    let (results, injected) = fake_results_injected(&dataset, &tmp.path().join("RESULTS"), &run);
    let m = evaluate(&dataset, &results).unwrap();
    let da = &m.robots["auv0"].data_association["id"];
    let inj = &injected["auv0"];
    // Exactly what was injected: a rejected re-observation is a missed one, a false detection
    // given a key is a wrong association, a re-observation given a new key a false landmark.
    assert_eq!(da.true_detections, inj.true_detections, "{da:?} {inj:?}");
    assert_eq!(da.false_detections, inj.false_detections, "{da:?} {inj:?}");
    assert_eq!(da.missed_reobservations, inj.rejected, "{da:?} {inj:?}");
    assert_eq!(
        da.rejects,
        inj.rejected + inj.false_rejected,
        "{da:?} {inj:?}"
    );
    assert_eq!(da.false_new_landmarks, inj.false_new, "{da:?} {inj:?}");
    assert_eq!(
        da.wrong_associations,
        inj.wrong + inj.false_detections - inj.false_rejected,
        "{da:?} {inj:?}"
    );
    assert!(da.false_detections > 5, "{da:?}");
    assert!(da.wrong_associations > 5, "{da:?}");
    assert!(da.missed_reobservations > 0, "{da:?}");
    // Precision from the injected counts: of the detections not rejected, those neither
    // wrongly associated nor false.
    let associated = inj.true_detections + inj.false_detections - inj.rejected - inj.false_rejected;
    let wrong = inj.wrong + inj.false_detections - inj.false_rejected;
    let expected = (associated - wrong) as f64 / associated as f64;
    assert_eq!(da.precision, Some(expected), "{da:?} {inj:?}");
    assert_eq!(
        m.series["auv0"].da_errors.len(),
        da.wrong_associations + da.false_new_landmarks + da.missed_reobservations
    );
}

#[test]
fn overconfident_covariance_shows_in_the_nees() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let run = FakeRun {
        covariance_scale: 0.1,
        ..FakeRun::default()
    };
    let (results, injected) = fake_results_injected(&dataset, &tmp.path().join("RESULTS"), &run);
    let m = evaluate(&dataset, &results).unwrap();
    let nees = m.robots["auv0"].pose_nees.as_ref().unwrap();
    // Exactly the mean NEES of the injected errors under the covariance written.
    let inj = &injected["auv0"].nees;
    assert_eq!(nees.count, inj.len());
    let expected = inj.iter().sum::<f64>() / inj.len() as f64;
    assert!(
        (nees.anees - expected).abs() < 1e-9 * expected,
        "{} vs {expected}",
        nees.anees
    );
    // Covariance 10× too small ⇒ NEES ≈ 60.
    assert!(nees.anees > 30.0, "{nees:?}");
    assert!(!nees.anees_in_bounds);
}

#[test]
fn results_of_another_dataset_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let other = handmade_dataset(&tmp.path().join("OTHER"), "other");
    let results = fake_results(&other, &tmp.path().join("RESULTS"), &FakeRun::default());
    let msg = evaluate(&dataset, &results).unwrap_err().to_string();
    assert!(!msg.contains('\n'), "{msg}");
    assert!(msg.contains("RESULTS/manifest.json"), "{msg}");
    assert!(
        msg.contains("\"other\"") && msg.contains("\"handmade\""),
        "{msg}"
    );
}

#[test]
fn a_missing_robot_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let dest = tmp.path().join("RESULTS");
    fake_results(&dataset, &dest, &FakeRun::default());
    fs::remove_dir_all(dest.join("auv0")).unwrap();
    let results = ResultsDir::open(&dest).unwrap();
    let err = evaluate(&dataset, &results).unwrap_err();
    assert!(matches!(err, EvalError::MissingRobot { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains("no results for robot \"auv0\""), "{msg}");
}

#[test]
fn a_truncated_csv_gives_the_readers_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let dest = tmp.path().join("RESULTS");
    fake_results(&dataset, &dest, &FakeRun::default());
    // Cut covariance.csv in the middle of its 11th line, as a crashed writer would.
    let path = dest.join("auv0/covariance.csv");
    let text = fs::read_to_string(&path).unwrap();
    let cut: usize = text.lines().take(10).map(|l| l.len() + 1).sum::<usize>() + 40;
    fs::write(&path, &text[..cut]).unwrap();
    let results = ResultsDir::open(&dest).unwrap();
    let msg = evaluate(&dataset, &results).unwrap_err().to_string();
    assert!(!msg.contains('\n'), "{msg}");
    assert!(msg.contains("auv0/covariance.csv:11:"), "{msg}");
    assert!(msg.contains("column count"), "{msg}");
}

#[test]
fn report_is_written_atomically_and_keeps_other_directories() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = handmade_dataset(&tmp.path().join("DATASET"), "handmade");
    let a = fake_results(&dataset, &tmp.path().join("RESULTS-a"), &FakeRun::default());
    let b = fake_results(
        &dataset,
        &tmp.path().join("RESULTS-b"),
        &FakeRun {
            seed: 2,
            covariance_scale: 0.3,
            ..FakeRun::default()
        },
    );
    let results = [a, b];
    let labels = default_labels(&results);
    assert_eq!(labels, ["RESULTS-a", "RESULTS-b"]);
    let runs: Vec<(String, Metrics)> = labels
        .into_iter()
        .zip(&results)
        .map(|(l, r)| (l, evaluate(&dataset, r).unwrap()))
        .collect();
    let out = tmp.path().join("report-handmade");
    let files = report(&runs, &dataset, &results, &out);
    assert!(files.metrics_json.is_file() && files.report_md.is_file());
    assert!(!files.plots.is_empty());
    for p in &files.plots {
        let bytes = fs::read(p).unwrap();
        assert!(bytes.starts_with(b"\x89PNG"), "{}", p.display());
    }
    // No temporary directory left beside it.
    let leftovers: Vec<_> = fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-") || n.contains(".old-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    // metrics.json: both runs, keys sorted, and it reads back into the same metrics.
    let text = fs::read_to_string(&files.metrics_json).unwrap();
    let value: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(value["format"], "nekton-eval-report");
    assert_eq!(value["order"][1], "RESULTS-b");
    let back: Metrics = serde_json::from_value(value["runs"]["RESULTS-a"].clone()).unwrap();
    // Bit-exact (serde_json's float_roundtrip feature).
    assert_eq!(back, runs[0].1);
    let keys: Vec<&String> = value["runs"]["RESULTS-a"]
        .as_object()
        .unwrap()
        .keys()
        .collect();
    let mut sorted = keys.clone();
    sorted.sort();
    assert_eq!(keys, sorted);
    // report.md has one comparison table with both runs.
    let md = fs::read_to_string(&files.report_md).unwrap();
    assert!(md.contains("| auv0 | RESULTS-a |") && md.contains("| auv0 | RESULTS-b |"));
    // Rewriting replaces the report; a directory that is not a report is refused.
    report(&runs, &dataset, &results, &out);
    let other = tmp.path().join("not-a-report");
    fs::create_dir(&other).unwrap();
    fs::write(other.join("notes.txt"), "mine").unwrap();
    let msg = write_report(&runs, &dataset, &results, &other)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("is not a report"), "{msg}");
    assert_eq!(fs::read_to_string(other.join("notes.txt")).unwrap(), "mine");
}

#[test]
fn generated_tiny_dataset_with_fake_results() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = generate("datasets/tiny.toml", &tmp.path().join("tiny"));
    let results = fake_results(&dataset, &tmp.path().join("RESULTS"), &FakeRun::default());
    let m = evaluate(&dataset, &results).unwrap();
    let r = &m.robots["auv0"];
    assert_eq!(r.matched_poses, r.estimated_poses);
    assert!(r.ate_known_start.rmse < 0.1, "{:?}", r.ate_known_start);
    assert!(r.rpe_1m.is_some());
    let da = &r.data_association["id"];
    assert!(da.true_detections > 50, "{da:?}");
    assert!(da.f1.unwrap() > 0.9, "{da:?}");
    report(
        &[("fake".into(), m)],
        &dataset,
        std::slice::from_ref(&results),
        &tmp.path().join("report-tiny"),
    );
}

/// Robots that never merged write their maps in their own frames; the map's SE(3) fit starts
/// from the known-start world positions, so it measures the landmarks' error and not the
/// distance between the frames.
#[test]
fn maps_in_separate_frames_are_fitted_from_their_known_starts() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = generate("datasets/two-auvs.toml", &tmp.path().join("two-auvs"));
    let run = FakeRun {
        merge: false,
        ..FakeRun::default()
    };
    let results = fake_results(&dataset, &tmp.path().join("RESULTS"), &run);
    let m = evaluate(&dataset, &results).unwrap();
    let second = &dataset.robots()[1];
    assert_eq!(&m.robots[second].frame_of, second);
    assert_eq!(m.merges.merges, 0);
    // The two starts are 11.7 m and 90° apart; the landmarks' own error is centimetres.
    let fit = m.map.rmse_se3_m.unwrap();
    let known = m.map.rmse_known_start_m.unwrap();
    assert!(fit < 0.2, "map fit {fit} m");
    assert!(fit <= known + 0.05, "fit {fit} m, known start {known} m");
    // Unmerged, a tag both robots saw is written twice: only the localisation part is small.
    assert!(m.map.ospa.localisation_m < 0.1, "{:?}", m.map.ospa);
}

#[test]
fn generated_two_robot_dataset_with_merges_and_messages() {
    let tmp = tempfile::tempdir().unwrap();
    let dataset = generate("datasets/two-auvs.toml", &tmp.path().join("two-auvs"));
    let results = fake_results(&dataset, &tmp.path().join("RESULTS"), &FakeRun::default());
    let m = evaluate(&dataset, &results).unwrap();
    assert_eq!(m.robots.len(), 2);
    // The second robot merged into the first: it is compared in the first one's frame.
    let second = &dataset.robots()[1];
    assert_eq!(m.robots[second].frame_of, dataset.robots()[0]);
    assert!(m.robots[second].ate_known_start.rmse < 0.5);
    assert!(m.merges.merges >= 1);
    // The fixture swaps the first two pairs of each merge.
    if m.merges.pairs >= 2 {
        assert!(m.merges.precision.unwrap() < 1.0);
    }
    assert!(m.comm.messages > 0 && m.comm.bytes_per_second > 0.0);
    report(
        &[("fake".into(), m)],
        &dataset,
        std::slice::from_ref(&results),
        &tmp.path().join("report-two-auvs"),
    );
}
