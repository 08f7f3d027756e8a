//! `nekton run --time-budget-s`: a run stopped by its wall-time budget says so in its summary
//! and in timing.json, and its results hold exactly the frames it processed.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use common::*;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Data rows of a CSV or TUM file (its `#` header and comments left out).
fn rows(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .count()
}

fn generate(dir: &Path, toml: &Path) -> PathBuf {
    let ds = dir.join("ds");
    ok(&[
        "generate",
        toml.to_str().unwrap(),
        "--out",
        ds.to_str().unwrap(),
        "--no-images",
    ]);
    ds
}

fn run(ds: &Path, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "run",
        ds.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--frontend",
        "labels",
    ];
    args.extend_from_slice(extra);
    ok(&args)
}

/// Every robot's results have one row per frame processed, as timing.json's `run` counts them,
/// and its failed factorisations are counted there.
fn assert_rows_are_the_frames_processed(out: &Path, run: &serde_json::Value) {
    let robots = run["robots"].as_object().unwrap();
    let mut sum = 0;
    for (robot, frames) in robots {
        let n = usize::try_from(frames["frames_processed"].as_u64().unwrap()).unwrap();
        // Solver failures are reported per robot (none on this data).
        assert_eq!(frames["solver_failures"].as_u64(), Some(0), "{robot}");
        for file in ["trajectory.tum", "covariance.csv", "timing.csv"] {
            assert_eq!(rows(&out.join(robot).join(file)), n, "{robot}/{file}");
        }
        sum += n as u64;
    }
    assert_eq!(run["frames_processed"].as_u64(), Some(sum), "{run}");
}

#[test]
fn a_zero_budget_stops_before_the_first_frame_and_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), &short_tiny(tmp.path(), 3));
    let out = tmp.path().join("r0");
    let stdout = run(&ds, &out, &["--time-budget-s", "0"]);
    assert!(
        stdout.contains("auv0: 0 of 31 frames (stopped by the time budget)"),
        "{stdout}"
    );
    assert!(
        stdout.contains("stopped by the time budget (0 s) after "),
        "{stdout}"
    );
    let timing = json(&out.join("timing.json"));
    let r = &timing["run"];
    assert_eq!(r["stopped_by_budget"], true, "{r}");
    assert_eq!(r["time_budget_s"], 0.0, "{r}");
    assert_eq!(
        (r["frames_processed"].as_u64(), r["frames_total"].as_u64()),
        (Some(0), Some(31)),
        "{r}"
    );
    assert_rows_are_the_frames_processed(&out, r);
    assert_eq!(
        json(&out.join("manifest.json"))["config"]["time_budget_s"],
        0.0
    );
}

#[test]
fn an_ample_budget_changes_nothing_and_the_peak_memory_is_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate(tmp.path(), &short_tiny(tmp.path(), 3));
    let (plain, budget) = (tmp.path().join("plain"), tmp.path().join("budget"));
    let a = run(&ds, &plain, &[]);
    let b = run(&ds, &budget, &["--time-budget-s", "600"]);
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
    for (out, budget_s) in [(&plain, serde_json::Value::Null), (&budget, 600.0.into())] {
        let r = json(&out.join("timing.json"))["run"].clone();
        assert_eq!(r["stopped_by_budget"], false, "{r}");
        assert_eq!(r["time_budget_s"], budget_s, "{r}");
        assert_eq!(r["frames_processed"], r["frames_total"], "{r}");
        assert_rows_are_the_frames_processed(out, &r);
        if cfg!(target_os = "linux") {
            let peak = r["peak_rss_bytes"].as_u64().unwrap();
            let start = r["rss_at_filter_start_bytes"].as_u64().unwrap();
            // A process that read a dataset holds megabytes; VmHWM never falls below VmRSS.
            assert!(peak >= start && start > 1 << 20, "{r}");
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
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/two-auvs.toml"),
    )
    .unwrap()
    .replace("duration_s = 60.0", "duration_s = 180.0");
    assert!(
        text.contains("duration_s = 180.0"),
        "two-auvs' duration line changed"
    );
    let toml = tmp.path().join("two-long.toml");
    std::fs::write(&toml, text).unwrap();
    let ds = generate(tmp.path(), &toml);
    let whole = tmp.path().join("whole");
    run(&ds, &whole, &[]);
    let w = json(&whole.join("timing.json"))["run"].clone();
    let (read_s, wall_s) = (
        w["filters_started_s"].as_f64().unwrap(),
        w["wall_s"].as_f64().unwrap(),
    );
    let budget_s = read_s + (wall_s - read_s) / 4.0;
    let out = tmp.path().join("team");
    let stdout = run(&ds, &out, &["--time-budget-s", &budget_s.to_string()]);
    let r = json(&out.join("timing.json"))["run"].clone();
    assert_eq!(r["stopped_by_budget"], true, "{r}\n{stdout}\nwhole: {w}");
    assert!(
        r["frames_processed"].as_u64() < r["frames_total"].as_u64(),
        "{r}"
    );
    assert_eq!(r["frames_total"].as_u64(), Some(3602), "{r}");
    assert!(stdout.contains("(stopped by the time budget)"), "{stdout}");
    // Frames were processed, unless reading the dataset took the whole budget this time (a
    // machine under far more load than in the first run).
    let started = r["filters_started_s"].as_f64().unwrap();
    assert!(
        r["frames_processed"].as_u64() > Some(0) || started >= budget_s,
        "{r}"
    );
    assert_rows_are_the_frames_processed(&out, &r);
    // It stops between frames and slots: a frame or a slot's exchange past the budget at most
    // (milliseconds here), plus writing the results.
    let wall = r["wall_s"].as_f64().unwrap();
    assert!(
        (budget_s..budget_s.max(started) + 2.0).contains(&wall),
        "{r}"
    );
    // No merge record or message after the last frame processed.
    let last_ns = ["auv0", "auv1"]
        .iter()
        .filter_map(|robot| {
            std::fs::read_to_string(out.join(robot).join("timing.csv"))
                .unwrap()
                .lines()
                .last()
                .and_then(|l| l.split(',').next()?.parse::<u64>().ok())
        })
        .max()
        .unwrap_or(0);
    for file in ["comm.jsonl", "merges.jsonl"] {
        for line in std::fs::read_to_string(out.join(file)).unwrap().lines() {
            let t = serde_json::from_str::<serde_json::Value>(line).unwrap()["timestamp_ns"]
                .as_u64()
                .unwrap();
            assert!(
                t <= last_ns + 1_000_000_000,
                "{file}: {line} after {last_ns}"
            );
        }
    }
}

#[test]
fn a_bad_budget_is_one_line_and_exit_2() {
    for bad in ["nan", "inf", "1e9", "-1"] {
        let flag = format!("--time-budget-s={bad}");
        let o = nekton(&["run", "no-such-dataset", "--out", "x", &flag]);
        assert_eq!(o.status.code(), Some(2), "{bad}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.starts_with("error: --time-budget-s = ") && err.lines().count() == 1,
            "{bad}: {err}"
        );
    }
}
