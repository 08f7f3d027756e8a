//! A run's wall-time budget ([`RunOptions::time_budget_s`]), in process: a run stopped by it
//! says so in its summary and in timing.json, and its results hold exactly the frames it
//! processed. (The CLI's check of a bad `--time-budget-s` is in the top-level tests/cli.rs.)

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};

use nekton_dataset::{ResultsDir, RunTiming};
use nekton_pipeline::{FrontendKind, Quiet, RunOptions, generate, load_scenario, run};

mod common;
use common::repo;

/// `datasets/NAME.toml` with its `from` line replaced by `to`, written into `dir`.
fn variant(dir: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    let text = std::fs::read_to_string(repo(&format!("datasets/{name}.toml")))
        .unwrap()
        .replace(from, to);
    assert!(text.contains(to), "{name}'s `{from}` line changed");
    let path = dir.join(format!("{name}-variant.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// The scenario at `toml`, generated without images into `dir/ds`.
fn generated(dir: &Path, toml: &Path) -> PathBuf {
    let ds = dir.join("ds");
    generate(&load_scenario(toml).unwrap(), &ds, false, false, &Quiet).unwrap();
    ds
}

/// Runs the labels front-end with the budget `time_budget_s`; returns the summary's lines,
/// one per line.
fn run_labels(ds: &Path, out: &Path, time_budget_s: Option<f64>) -> String {
    let opts = RunOptions {
        frontend: FrontendKind::Labels,
        time_budget_s,
        ..RunOptions::default()
    };
    run(ds, out, &opts, false, &Quiet).unwrap().lines.join("\n")
}

fn run_timing(out: &Path) -> RunTiming {
    ResultsDir::open(out)
        .unwrap()
        .read_timing()
        .unwrap()
        .run
        .unwrap()
}

/// Every robot's results have one row per frame processed, as timing.json's `run` counts them,
/// and its failed factorisations are counted there.
fn assert_rows_are_the_frames_processed(out: &Path, run: &RunTiming) {
    let results = ResultsDir::open(out).unwrap();
    let mut sum = 0;
    for (robot, frames) in &run.robots {
        let n = usize::try_from(frames.frames_processed).unwrap();
        // Solver failures are reported per robot (none on this data).
        assert_eq!(frames.solver_failures, 0, "{robot}");
        let rows = [
            (
                "trajectory.tum",
                results.read_trajectory(robot).unwrap().len(),
            ),
            (
                "covariance.csv",
                results.read_covariance(robot).unwrap().len(),
            ),
            (
                "timing.csv",
                results.read_frame_timing(robot).unwrap().len(),
            ),
        ];
        for (file, count) in rows {
            assert_eq!(count, n, "{robot}/{file}");
        }
        sum += frames.frames_processed;
    }
    assert_eq!(run.frames_processed, sum, "{run:?}");
}

#[test]
fn a_zero_budget_stops_before_the_first_frame_and_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = variant(tmp.path(), "tiny", "duration_s = 10.0", "duration_s = 3.0");
    let ds = generated(tmp.path(), &toml);
    let out = tmp.path().join("r0");
    let printed = run_labels(&ds, &out, Some(0.0));
    assert!(
        printed.contains("auv0: 0 of 31 frames (stopped by the time budget)"),
        "{printed}"
    );
    assert!(
        printed.contains("stopped by the time budget (0 s) after "),
        "{printed}"
    );
    let r = run_timing(&out);
    assert!(r.stopped_by_budget, "{r:?}");
    assert_eq!(r.time_budget_s, Some(0.0), "{r:?}");
    assert_eq!((r.frames_processed, r.frames_total), (0, 31), "{r:?}");
    assert_rows_are_the_frames_processed(&out, &r);
    let results = ResultsDir::open(&out).unwrap();
    assert_eq!(results.manifest().config["time_budget_s"], 0.0);
}

#[test]
fn an_ample_budget_changes_nothing_and_the_peak_memory_is_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = variant(tmp.path(), "tiny", "duration_s = 10.0", "duration_s = 3.0");
    let ds = generated(tmp.path(), &toml);
    let (plain, budget) = (tmp.path().join("plain"), tmp.path().join("budget"));
    let a = run_labels(&ds, &plain, None);
    let b = run_labels(&ds, &budget, Some(600.0));
    assert_eq!(
        a,
        b.replace(&*budget.to_string_lossy(), &plain.to_string_lossy())
    );
    assert!(!b.contains("stopped"), "{b}");
    for file in ["auv0/trajectory.tum", "map/landmarks.csv"] {
        assert_eq!(
            std::fs::read(plain.join(file)).unwrap(),
            std::fs::read(budget.join(file)).unwrap(),
            "{file}"
        );
    }
    for (out, budget_s) in [(&plain, None), (&budget, Some(600.0))] {
        let r = run_timing(out);
        assert!(!r.stopped_by_budget, "{r:?}");
        assert_eq!(r.time_budget_s, budget_s, "{r:?}");
        assert_eq!(r.frames_processed, r.frames_total, "{r:?}");
        assert_rows_are_the_frames_processed(out, &r);
        if cfg!(target_os = "linux") {
            let peak = r.peak_rss_bytes.unwrap();
            let start = r.rss_at_filter_start_bytes.unwrap();
            // A process that read a dataset holds megabytes; VmHWM never falls below VmRSS.
            assert!(peak >= start && start > 1 << 20, "{r:?}");
        }
    }
}

/// A team stopped in the middle: each robot's navigation filter stops where the budget caught
/// it, its own-map replica with it, no slot is exchanged after the budget, and the results hold
/// the frames processed. two-auvs stretched to 180 s (3 602 frames) is run whole first; the
/// budget then ends a quarter of the way through its filtering (reading the dataset takes
/// about a third of the run in the dev profile, 2 cores), so the stopped run has frames left
/// unless the machine got four times faster in between.
#[test]
fn a_team_stopped_by_its_budget_keeps_the_frames_it_processed() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = variant(
        tmp.path(),
        "two-auvs",
        "duration_s = 60.0",
        "duration_s = 180.0",
    );
    let ds = generated(tmp.path(), &toml);
    let whole = tmp.path().join("whole");
    run_labels(&ds, &whole, None);
    let w = run_timing(&whole);
    let (read_s, wall_s) = (w.filters_started_s.unwrap(), w.wall_s);
    let budget_s = read_s + (wall_s - read_s) / 4.0;
    let out = tmp.path().join("team");
    let printed = run_labels(&ds, &out, Some(budget_s));
    let r = run_timing(&out);
    assert!(r.stopped_by_budget, "{r:?}\n{printed}\nwhole: {w:?}");
    assert!(r.frames_processed < r.frames_total, "{r:?}");
    assert_eq!(r.frames_total, 3602, "{r:?}");
    assert!(
        printed.contains("(stopped by the time budget)"),
        "{printed}"
    );
    // Frames were processed, unless reading the dataset took the whole budget this time (a
    // machine under far more load than in the first run).
    let started = r.filters_started_s.unwrap();
    assert!(r.frames_processed > 0 || started >= budget_s, "{r:?}");
    assert_rows_are_the_frames_processed(&out, &r);
    // It stops between frames and slots: a frame or a slot's exchange past the budget at most
    // (milliseconds here), plus writing the results.
    assert!(
        (budget_s..budget_s.max(started) + 2.0).contains(&r.wall_s),
        "{r:?}"
    );
    // No merge record or message after the last frame processed.
    let results = ResultsDir::open(&out).unwrap();
    let last_ns = ["auv0", "auv1"]
        .iter()
        .filter_map(|robot| {
            let rows = results.read_frame_timing(robot).unwrap();
            rows.last().map(|row| row.timestamp.0)
        })
        .max()
        .unwrap_or(0);
    let comm = results.read_comm().unwrap();
    let merges = results.read_merges().unwrap();
    let stamps = (comm.iter().map(|c| ("comm.jsonl", c.timestamp.0)))
        .chain(merges.iter().map(|m| ("merges.jsonl", m.timestamp.0)));
    for (file, t) in stamps {
        assert!(t <= last_ns + 1_000_000_000, "{file}: {t} after {last_ns}");
    }
}
