//! The library end to end, in process: the example, the whole pipeline on rendered images,
//! every back-end against typed metrics, determinism at one thread, what the observer hears,
//! the errors' kinds, and the filters' consistency over seeds.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use nekton_pipeline::{
    AssociationKind, BackendKind, Error, FrontendKind, ModeKind, Observer, Quiet, RunOptions,
    detect, evaluate, generate, load_scenario, run,
};

mod common;
use common::repo;

#[allow(dead_code)] // its `main` is for `cargo run --example`
#[path = "../examples/two_robots.rs"]
mod two_robots;

fn labels(backend: BackendKind) -> RunOptions {
    RunOptions {
        frontend: FrontendKind::Labels,
        backend,
        ..RunOptions::default()
    }
}

/// tiny without images into `dir/ds`.
fn tiny(dir: &Path) -> PathBuf {
    let ds = dir.join("ds");
    let s = load_scenario(&repo("datasets/tiny.toml")).unwrap();
    let summary = generate(&s, &ds, false, false, &Quiet).unwrap();
    assert_eq!((summary.robots, summary.frames), (1, 101));
    ds
}

/// The example as `cargo run --example two_robots` runs it: the two robots merge, every pair
/// they match is the same tag, and the team's trajectory and map are what README reports for
/// two-auvs (joint ATE 0.0212 m, DA F1 0.995, map RMSE 0.0198 m) with margin.
#[test]
fn the_example_merges_two_robots() {
    let tmp = tempfile::tempdir().unwrap();
    let report = two_robots::two_robots(tmp.path()).unwrap();
    assert!(report.report_md.is_file());
    assert_eq!(report.runs.len(), 1);
    let (label, m) = &report.runs[0];
    assert_eq!(label, "results");
    assert_eq!(m.joint.robots, ["auv0", "auv1"]);
    assert!(m.merges.merges >= 1, "{:?}", m.merges);
    assert!(m.merges.pairs >= 5, "{:?}", m.merges);
    assert_eq!(m.merges.correct_pairs, m.merges.pairs);
    let ate = m.joint.ate_se3.as_ref().unwrap().stats.rmse;
    assert!(ate < 0.03, "joint ATE {ate}");
    let f1 = m.joint.data_association.f1.unwrap();
    assert!(f1 > 0.98, "DA F1 {f1}");
    let map = m.map.rmse_se3_m.unwrap();
    assert!(map < 0.03, "map RMSE {map}");
    assert!(m.comm.bytes_sent > 0);
}

/// Every back-end through the library on tiny's labels, judged on the typed metrics; the same
/// run on a one-thread pool writes the same RESULTS/ byte for byte.
#[test]
fn every_backend_in_process_and_the_same_results_on_one_thread() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny(tmp.path());
    let mut dirs = Vec::new();
    for backend in [BackendKind::Seif, BackendKind::Eseif, BackendKind::Ekf] {
        let res = tmp.path().join(backend.name());
        let summary = run(&ds, &res, &labels(backend), false, &Quiet).unwrap();
        assert!(
            summary.lines[0].starts_with("auv0: 101 frames,"),
            "{:?}",
            summary.lines
        );
        dirs.push(res);
    }
    // timing.csv: a row per frame; SEIF and ESEIF keep at most max_active landmarks linked to
    // the robot on every frame, the EKF links all of them; the map only grows. At the default
    // 10, tiny peaks at 6 active; at 3 the bound is reached.
    let tight = tmp.path().join("seif-3");
    let three = RunOptions {
        max_active: 3,
        ..labels(BackendKind::Seif)
    };
    run(&ds, &tight, &three, false, &Quiet).unwrap();
    let bounds = [10.0, 10.0, f64::INFINITY, 3.0];
    for (res, max_active) in dirs.iter().chain([&tight]).zip(bounds) {
        let text = std::fs::read_to_string(res.join("auv0/timing.csv")).unwrap();
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some("#timestamp [ns],frontend_ms,association_ms,backend_ms,landmarks,active")
        );
        let rows: Vec<Vec<f64>> = lines
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        let name = res.display();
        assert_eq!(rows.len(), 101, "{name}: one row per frame");
        assert!(
            rows.windows(2).all(|w| w[1][4] >= w[0][4]),
            "{name}: the map shrank"
        );
        let mut peak_active = 0.0f64;
        for row in &rows {
            assert!(row[1..4].iter().all(|&ms| ms >= 0.0), "{name}: {row:?}");
            peak_active = peak_active.max(row[5]);
            if max_active.is_infinite() {
                assert_eq!(
                    row[5], row[4],
                    "the EKF's robot is linked to every landmark"
                );
            } else {
                assert!(row[5] <= max_active, "{name}: {} active", row[5]);
            }
        }
        let map_rows = std::fs::read_to_string(res.join("map/landmarks.csv"))
            .unwrap()
            .lines()
            .count()
            - 1;
        // A whole count, in a float column.
        #[allow(clippy::cast_possible_truncation)]
        let last_map = rows[100][4] as usize;
        assert_eq!(last_map, map_rows, "{name}: the last frame's map");
        assert!(peak_active >= 1.0, "{name}: landmarks are linked");
        if max_active == 3.0 {
            assert_eq!(peak_active, 3.0, "tiny fills an active set of 3");
        }
    }
    let report = evaluate(&ds, &dirs, &tmp.path().join("rep")).unwrap();
    let labels_seen: Vec<&str> = report.runs.iter().map(|(l, _)| l.as_str()).collect();
    assert_eq!(labels_seen, ["seif", "eseif", "ekf"]);
    for (label, m) in &report.runs {
        let ate = m.robots["auv0"].ate_known_start.rmse;
        assert!(ate < 0.05, "{label}: ATE {ate}");
        assert_eq!(m.config["backend"], label.as_str());
        assert_eq!(m.merges.merges, 0, "one robot merges with no one");
    }
    let md = std::fs::read_to_string(&report.report_md).unwrap();
    assert!(
        md.contains("| auv0 | ekf |") && md.contains("| auv0 | eseif |"),
        "one comparison table"
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let again = tmp.path().join("again");
    one.install(|| run(&ds, &again, &labels(BackendKind::Seif), false, &Quiet))
        .unwrap();
    for f in [
        "auv0/trajectory.tum",
        "auv0/covariance.csv",
        "auv0/associations.csv",
        "auv0/detections.csv",
        "map/landmarks.csv",
        "manifest.json",
    ] {
        assert_eq!(
            std::fs::read(dirs[0].join(f)).unwrap(),
            std::fs::read(again.join(f)).unwrap(),
            "{f}"
        );
    }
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
    let s = load_scenario(&repo("datasets/tiny.toml")).unwrap();
    generate(&s, &ds, false, true, &Quiet).unwrap();
    let images = std::fs::read_dir(ds.join("auv0/cam0/data"))
        .unwrap()
        .count();
    assert_eq!(images, 101, "one PNG per frame");
    // The defaults: AprilTag front-end, ESEIF, JCBB.
    let opts = RunOptions::default();
    assert_eq!(
        (opts.frontend, opts.backend, opts.association),
        (
            FrontendKind::Apriltag,
            BackendKind::Eseif,
            AssociationKind::Jcbb
        )
    );
    run(&ds, &res, &opts, false, &Quiet).unwrap();
    // The front-end alone.
    let det = tmp.path().join("det");
    let printed = detect(&ds, &det, &RunOptions::default(), false, &Quiet)
        .unwrap()
        .lines;
    assert!(
        printed.iter().any(|l| l.contains("auv0: 101 frames")),
        "{printed:?}"
    );
    // Scored against the labels: on clean renders every whole tag is found, nothing false.
    assert!(
        printed[0].contains("recall 1.000 of 289 whole tags, 0 false detections"),
        "{printed:?}"
    );
    let score: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(det.join("detection.json")).unwrap())
            .unwrap();
    assert_eq!(score["all"]["found"], score["all"]["whole_tags"]);
    assert_eq!(score["robots"]["auv0"]["false_detections"], 0);
    assert!(score["all"]["corner_rms_px"].as_f64().unwrap() < 0.3);
    let rows = std::fs::read_to_string(det.join("auv0/detections.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert!(rows >= 280, "{rows} detections (labels: 299)");
    let report = evaluate(&ds, std::slice::from_ref(&res), &rep).unwrap();
    assert!(report.report_md.is_file());
    let (label, m) = &report.runs[0];
    assert_eq!(label, "res");
    let robot = &m.robots["auv0"];
    let ate = robot.ate_known_start.rmse;
    // Measured 0.0066 m; 1.5× that.
    const ATE_MAX_M: f64 = 0.01;
    assert!(
        ate < ATE_MAX_M,
        "ATE {ate} m (measured 0.0066, bound {ATE_MAX_M})"
    );
    // Sim(3) has one more degree of freedom than SE(3): never a larger residual.
    if let (Some(se3), Some(sim3)) = (&robot.ate_se3, &robot.ate_sim3) {
        let (se3, sim3) = (se3.stats.rmse, sim3.stats.rmse);
        assert!(sim3 <= se3 + 1e-9, "Sim(3) {sim3} vs SE(3) {se3}");
    }
    let da = &m.joint.data_association;
    let f1 = da.f1.unwrap();
    assert!(f1 > 0.97, "DA F1 {f1}");
    let detections = da.detections;
    assert!(
        detections >= 280,
        "the detector finds the labelled tags: {da:?}"
    );
    let full_frame_run = (ate, f1, detections);
    let anees = robot.pose_nees.as_ref().unwrap().anees;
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
    const ROI_DETECTIONS_DIFF: usize = 3;
    let roi = tmp.path().join("roi");
    let with_roi = RunOptions { roi: true, ..opts };
    let printed = run(&ds, &roi, &with_roi, false, &Quiet)
        .unwrap()
        .lines
        .join("\n");
    let full: usize = printed
        .split("prediction-guided detection, ")
        .nth(1)
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{printed}"));
    assert!(full <= 30, "{full} of 101 frames searched in full");
    let report = evaluate(&ds, std::slice::from_ref(&roi), &tmp.path().join("rep-roi")).unwrap();
    let (label, m) = &report.runs[0];
    assert_eq!(label, "roi");
    let ate = m.robots["auv0"].ate_known_start.rmse;
    let da = &m.joint.data_association;
    let (f1, detections) = (da.f1.unwrap(), da.detections);
    // The same accuracy as the full-frame run above, not only the same absolute bounds.
    let (full_ate, full_f1, full_detections) = full_frame_run;
    assert!(
        ate <= ROI_ATE_FACTOR * full_ate,
        "ROI run ATE {ate} m vs full frame {full_ate} m (factor {ROI_ATE_FACTOR})"
    );
    assert!(
        (f1 - full_f1).abs() <= ROI_F1_DIFF,
        "ROI run DA F1 {f1} vs full frame {full_f1}: {da:?}"
    );
    assert!(
        detections.abs_diff(full_detections) <= ROI_DETECTIONS_DIFF,
        "ROI run {detections} detections vs full frame {full_detections}: {da:?}"
    );
}

/// What an [`Observer`] heard.
#[derive(Default)]
struct Recorder {
    progress: Mutex<Vec<(String, f64)>>,
    done: Mutex<Vec<String>>,
    warnings: Mutex<Vec<String>>,
    notes: Mutex<Vec<String>>,
}

impl Observer for Recorder {
    fn progress(&self, task: &str, fraction: f64) {
        self.progress
            .lock()
            .unwrap()
            .push((task.to_owned(), fraction));
    }
    fn done(&self, task: &str) {
        self.done.lock().unwrap().push(task.to_owned());
    }
    fn warning(&self, message: &str) {
        self.warnings.lock().unwrap().push(message.to_owned());
    }
    fn note(&self, message: &str) {
        self.notes.lock().unwrap().push(message.to_owned());
    }
}

impl Recorder {
    /// Each task's fractions: in [0, 1] and never going back.
    fn assert_progress_of(&self, task: &str) {
        let p = self.progress.lock().unwrap();
        let f: Vec<f64> = p.iter().filter(|(t, _)| t == task).map(|x| x.1).collect();
        assert!(!f.is_empty(), "no progress for {task}");
        assert!(f.iter().all(|x| (0.0..=1.0).contains(x)), "{task}: {f:?}");
        assert!(f.windows(2).all(|w| w[1] >= w[0]), "{task} went back");
        assert!(
            self.done.lock().unwrap().iter().any(|d| d == task),
            "{task}"
        );
    }
}

/// Generation with images and an AprilTag run report progress per task and say when each is
/// done; unreadable frames (truncated, empty, not a PNG, the wrong size) reach the observer as
/// warnings (one per frame, naming it), the run goes on and its summary counts them.
#[test]
fn the_observer_hears_progress_and_a_warning_per_skipped_frame() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo("datasets/tiny.toml"))
        .unwrap()
        .replace("duration_s = 10.0", "duration_s = 2.0");
    assert!(
        text.contains("duration_s = 2.0"),
        "tiny's duration line changed"
    );
    let toml = tmp.path().join("short.toml");
    std::fs::write(&toml, text).unwrap();
    let heard = Recorder::default();
    let ds = tmp.path().join("ds");
    generate(&load_scenario(&toml).unwrap(), &ds, false, true, &heard).unwrap();
    heard.assert_progress_of("simulate");
    heard.assert_progress_of("render");
    let png = |t: u64| ds.join(format!("auv0/cam0/data/{t}.png"));
    let bytes = std::fs::read(png(100_000_000)).unwrap();
    std::fs::write(png(100_000_000), &bytes[..bytes.len() / 3]).unwrap(); // truncated
    std::fs::write(png(200_000_000), b"").unwrap(); // empty
    std::fs::write(png(300_000_000), b"not a png at all").unwrap(); // unreadable
    let small = image::GrayImage::new(10, 10);
    small.save(png(400_000_000)).unwrap(); // wrong size for the camera
    let heard = Recorder::default();
    let summary = run(
        &ds,
        &tmp.path().join("res"),
        &RunOptions::default(),
        false,
        &heard,
    )
    .unwrap();
    assert!(
        summary.lines[0].contains("4 frames skipped"),
        "{:?}",
        summary.lines
    );
    let warnings = heard.warnings.lock().unwrap().clone();
    assert_eq!(warnings.len(), 4, "{warnings:?}");
    for (w, t) in warnings.iter().zip(1..) {
        assert!(
            w.starts_with(&format!("auv0: skipping frame {t}00000000: ")),
            "{w}"
        );
    }
    let traj = std::fs::read_to_string(tmp.path().join("res/auv0/trajectory.tum")).unwrap();
    assert_eq!(
        traj.lines().filter(|l| !l.starts_with('#')).count(),
        21,
        "a pose for every frame, skipped or not"
    );
    heard.assert_progress_of("auv0/detect");
    heard.assert_progress_of("auv0");
    assert!(
        heard.notes.lock().unwrap().is_empty(),
        "a run only returns its lines"
    );
}

/// Bad input is [`Error::BadInput`] naming what is wrong, before anything is written; a
/// failure that is not the input's is not.
#[test]
fn errors_say_whether_the_input_was_bad() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nowhere");
    let out = tmp.path().join("out");
    let e = run(&missing, &out, &RunOptions::default(), false, &Quiet).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    assert!(e.message().contains("nowhere/manifest.json"), "{e}");
    assert!(!out.exists());

    let ds = tiny(tmp.path());
    let bad = RunOptions {
        max_active: 0,
        ..labels(BackendKind::Seif)
    };
    let e = run(&ds, &out, &bad, false, &Quiet).unwrap_err();
    assert_eq!(
        e,
        Error::BadInput("max_active = 0: must be at least 1".into())
    );
    assert!(
        !out.exists(),
        "options are checked before anything is written"
    );
    let central_roi = RunOptions {
        roi: true,
        mode: ModeKind::Central,
        ..RunOptions::default()
    };
    assert!(
        run(&ds, &out, &central_roi, false, &Quiet)
            .unwrap_err()
            .is_bad_input()
    );

    run(&ds, &out, &labels(BackendKind::Seif), false, &Quiet).unwrap();
    let e = run(&ds, &out, &labels(BackendKind::Seif), false, &Quiet).unwrap_err();
    assert!(
        e.is_bad_input() && e.message().contains("already exists"),
        "{e}"
    );
    run(&ds, &out, &labels(BackendKind::Seif), true, &Quiet).unwrap();

    let e = evaluate(&ds, &[missing], &tmp.path().join("rep")).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    let toml = tmp.path().join("broken.toml");
    std::fs::write(&toml, "name = \"x\"\nseed = \n").unwrap();
    let e = load_scenario(&toml).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    assert!(
        e.message().starts_with(&format!("{}:2:", toml.display())),
        "file:line:column: {e}"
    );
    // Writing where a file stands in the way of a directory is not the input's fault.
    let blocked = tmp.path().join("file");
    std::fs::write(&blocked, b"x").unwrap();
    let e = evaluate(&ds, &[out], &blocked.join("rep")).unwrap_err();
    assert!(!e.is_bad_input(), "{e}");
}

/// The filters' noise comes from the sensor files, and the summary says from where: a dataset
/// as generated names `depth0/sensor.yaml` and `imu0/sensor.yaml`; without its scenario.toml
/// it runs (with the tag size given) on the same values; without the optional depth file and
/// bias fields it runs on the documented defaults and says so; a scenario.toml that does not
/// parse is an error naming it, not a silent default.
#[test]
fn noise_values_come_from_the_sensor_files_and_the_summary_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny(tmp.path());
    let noise_line = |out: &str, opts: &RunOptions| -> String {
        let summary = run(&ds, &tmp.path().join(out), opts, false, &Quiet).unwrap();
        let lines: Vec<String> = summary
            .lines
            .into_iter()
            .filter(|l| l.starts_with("noise"))
            .collect();
        assert_eq!(lines.len(), 1, "{lines:?}");
        lines[0].clone()
    };
    let opts = labels(BackendKind::Seif);
    let generated = noise_line("a", &opts);
    assert!(
        generated.contains("depth σ 0.02 m (depth0/sensor.yaml)"),
        "{generated}"
    );
    assert!(
        generated.contains("initial bias σ 0.0005 rad/s, 0.01 m/s² (imu0/sensor.yaml)"),
        "{generated}"
    );

    let scenario = ds.join("scenario.toml");
    let text = std::fs::read_to_string(&scenario).unwrap();
    std::fs::write(&scenario, "name = \"tiny\"\nseed = \n").unwrap();
    let e = run(&ds, &tmp.path().join("b"), &opts, false, &Quiet).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    assert!(e.message().contains("scenario.toml"), "{e}");

    std::fs::remove_file(&scenario).unwrap();
    let e = run(&ds, &tmp.path().join("c"), &opts, false, &Quiet).unwrap_err();
    assert!(e.message().contains("--tag-size"), "{e}");
    let sized = RunOptions {
        tag_size_m: Some(0.25),
        ..labels(BackendKind::Seif)
    };
    assert_eq!(noise_line("d", &sized), generated);

    std::fs::remove_file(ds.join("auv0/depth0/sensor.yaml")).unwrap();
    let imu = ds.join("auv0/imu0/sensor.yaml");
    let yaml = std::fs::read_to_string(&imu).unwrap();
    let euroc: String = yaml
        .lines()
        .filter(|l| !l.contains("bias_init"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&imu, euroc).unwrap();
    let defaults = noise_line("e", &sized);
    assert!(
        defaults.contains("depth σ 0.05 m (default: no depth0/sensor.yaml)"),
        "{defaults}"
    );
    assert!(
        defaults
            .contains("initial bias σ 0.002 rad/s, 0.05 m/s² (default: not in imu0/sensor.yaml)"),
        "{defaults}"
    );
    std::fs::write(&scenario, text).unwrap();
}

/// The public stages drive a robot as [`run`] does: load it, run it alone, and the outcome
/// holds what RESULTS/ then says (a pose per frame, the map's rows, the same poses).
#[test]
fn the_public_stages_drive_a_robot_as_run_does() {
    use nekton_pipeline::{input, team};
    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny(tmp.path());
    let opts = labels(BackendKind::Seif);
    let dir = nekton_dataset::DatasetDir::open(&ds).unwrap();
    let scenario = input::dataset_scenario(&dir).unwrap().unwrap();
    let size = scenario.tags.size_m;
    let data = vec![input::load_robot(&dir, "auv0", &opts, size, &Quiet).unwrap()];
    assert_eq!(data[0].per_frame.len(), 101);
    let team_input = team::TeamInput::read(&dir, &opts, Some(&scenario)).unwrap();
    let out = team::run_team(&data, &opts, size, team_input, None, &Quiet).unwrap();
    assert_eq!(out.robots.len(), 1);
    assert!(
        out.merges.is_empty() && out.comm.is_empty(),
        "one robot sends nothing"
    );
    let res = tmp.path().join("res");
    run(&ds, &res, &opts, false, &Quiet).unwrap();
    let tum = std::fs::read_to_string(res.join("auv0/trajectory.tum")).unwrap();
    let rows: Vec<Vec<f64>> = tum
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), out.robots[0].trajectory.len());
    let last = out.robots[0].trajectory.last().unwrap();
    let written = rows.last().unwrap();
    assert!((written[1] - last.world_from_body.translation.x).abs() < 1e-6);
    assert!((written[2] - last.world_from_body.translation.y).abs() < 1e-6);
    let map = std::fs::read_to_string(res.join("map/landmarks.csv")).unwrap();
    assert_eq!(map.lines().count() - 1, out.map.len());
}

/// The consistency check, in process: 20 seeds of tiny, the labels front-end, each
/// run's time-averaged pose NEES, averaged over the runs, against the 95% bounds of a mean of 20
/// χ²(6) values (conservative for time averages, which vary less).
#[test]
fn ekf_is_consistent_over_20_seeds_of_tiny() {
    let tmp = tempfile::tempdir().unwrap();
    let seeds: u32 = 20;
    let tiny = load_scenario(&repo("datasets/tiny.toml")).unwrap();
    let mut anees = std::collections::BTreeMap::<&str, f64>::new();
    for seed in 0..seeds {
        let ds = tmp.path().join(format!("ds{seed}"));
        let mut scenario = tiny.clone();
        scenario.seed = u64::from(seed);
        generate(&scenario, &ds, false, false, &Quiet).unwrap();
        let mut dirs = Vec::new();
        for backend in [BackendKind::Ekf, BackendKind::Seif, BackendKind::Eseif] {
            let res = tmp.path().join(format!("{}{seed}", backend.name()));
            let opts = RunOptions {
                seed: u64::from(seed),
                ..labels(backend)
            };
            run(&ds, &res, &opts, false, &Quiet).unwrap();
            dirs.push((backend.name(), res));
        }
        for (backend, res) in &dirs {
            let rep = tmp.path().join(format!("rep-{backend}{seed}"));
            let report = evaluate(&ds, std::slice::from_ref(res), &rep).unwrap();
            let (label, m) = &report.runs[0];
            assert_eq!(label, res.file_name().unwrap().to_str().unwrap());
            let v = m.robots["auv0"].pose_nees.as_ref().unwrap().anees;
            *anees.entry(backend).or_default() += v / f64::from(seeds);
        }
    }
    // χ²(120) quantiles / 20 (Wilson–Hilferty): [4.58, 7.61].
    let (lo, hi) = (4.58, 7.61);
    println!("ANEES over {seeds} seeds (bounds [{lo}, {hi}]): {anees:?}");
    let ekf = anees["ekf"];
    assert!(ekf > lo && ekf < hi, "EKF ANEES {ekf} outside [{lo}, {hi}]");
    let eseif = anees["eseif"];
    assert!(
        eseif > lo && eseif < hi,
        "ESEIF ANEES {eseif} outside [{lo}, {hi}]"
    );
    // SEIF's sparsification is overconfident: more so than the EKF. Measured 7.08 with the
    // local marginals (issue 13; 8.4 before, with the exact marginal of the sparsified Ω);
    // bounded at 8.0 so that a filter growing more overconfident breaks this.
    let seif = anees["seif"];
    assert!(seif > ekf, "SEIF {seif} vs EKF {ekf}");
    assert!(seif < 8.0, "SEIF ANEES {seif} (measured 7.08, bound 8.0)");
}

/// `predictions.csv` (on request) holds what the associator gated with: every match's landmark
/// is predicted at its frame, and the squared Mahalanobis distance of the detected corners
/// under the written innovation covariance is the score associations.csv gives the match.
/// Asking for it changes nothing else.
#[test]
fn predictions_are_what_the_associator_gated_with() {
    use nalgebra::{SVector, Vector2};
    use nekton_dataset::{AssociationTarget, ResultsDir};

    let tmp = tempfile::tempdir().unwrap();
    let ds = tiny(tmp.path());
    let plain = tmp.path().join("plain");
    let kept = tmp.path().join("kept");
    run(&ds, &plain, &labels(BackendKind::Seif), false, &Quiet).unwrap();
    let with = RunOptions {
        predictions: true,
        ..labels(BackendKind::Seif)
    };
    run(&ds, &kept, &with, false, &Quiet).unwrap();
    assert!(
        !plain.join("auv0/predictions.csv").exists(),
        "off by default"
    );
    for f in [
        "auv0/trajectory.tum",
        "auv0/covariance.csv",
        "auv0/associations.csv",
        "map/landmarks.csv",
        "manifest.json",
    ] {
        assert_eq!(
            std::fs::read(plain.join(f)).unwrap(),
            std::fs::read(kept.join(f)).unwrap(),
            "{f}"
        );
    }
    let r = ResultsDir::open(&kept).unwrap();
    let predictions = r.read_predictions("auv0").unwrap().unwrap();
    assert!(predictions.len() > 100, "{} predictions", predictions.len());
    let detections = r.read_detections("auv0").unwrap();
    let stack =
        |c: &[Vector2<f64>; 4]| SVector::<f64, 8>::from_iterator(c.iter().flat_map(|p| [p.x, p.y]));
    let mut checked = 0;
    for a in r.read_associations("auv0").unwrap() {
        let AssociationTarget::Existing(key) = &a.landmark_key else {
            continue;
        };
        let p = predictions
            .iter()
            .find(|p| p.timestamp == a.timestamp && &p.landmark_key == key)
            .unwrap_or_else(|| panic!("{key} matched at {} but not predicted", a.timestamp.0));
        let d = detections
            .iter()
            .find(|d| d.timestamp == a.timestamp && d.detection == a.detection)
            .unwrap();
        assert_eq!(p.tag_id, d.tag_id);
        let nu = stack(&d.corners) - stack(&p.corners);
        let s = p.innovation_covariance;
        assert_eq!(s, s.transpose(), "symmetric");
        let d2 = nu.dot(&s.cholesky().unwrap().solve(&nu));
        assert!(
            (d2 - a.score).abs() <= 1e-6 * a.score.max(1.0),
            "{key} at {}: d² {d2} vs score {}",
            a.timestamp.0,
            a.score
        );
        checked += 1;
    }
    assert!(checked > 100, "{checked} matches checked");
}
