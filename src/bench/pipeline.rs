//! `nekton bench pipeline`: the whole pipeline as a user runs it, per back-end, as the map grows.
//!
//! The scenario is generated without images into a work directory, then `nekton run DATASET
//! --frontend labels --association jcbb --backend B` runs for B = seif, eseif and ekf, each as a
//! child process of this executable so that its peak memory is its own; the dense EKF (and,
//! with `--budget-s`, every back-end) under a wall-time budget (`run --time-budget-s`), so that
//! it stops where it would take hours. Each run's `RESULTS/<robot>/timing.csv` and
//! `timing.json` are read back.
//!
//! Definitions (the JSON's and the README's):
//! - **frame time**: `association_ms + backend_ms` of a `timing.csv` row (the front-end is left
//!   out: the labels front-end stands in for detection);
//! - **map-size bins**: a frame falls in a bin by its row's `landmarks` (the robot's filter's
//!   landmarks after the frame, imported ones included), inclusive bounds [`BINS`]: `le_100`
//!   [0, 100], `1000` [900, 1100], `5000` [4500, 5500], `10000` [9000, 11000]; frames of every
//!   robot are pooled; a bin with no frame was not reached (`frames` 0, times `null`); the
//!   same figures in bands of a hundred landmarks (`by_hundred_landmarks`) show the growth
//!   between the bins;
//! - **real-time factor**: mission seconds processed over the wall seconds of the whole `nekton
//!   run` process (reading the dataset and writing the results included); the mission seconds
//!   processed are the scenario's duration times the fraction of its frames processed, for a
//!   team the fewest of any robot (the mission time every robot was processed through);
//!   `realtime_factor_filters` divides them by the filters' wall time alone (the run's less
//!   its reading of the dataset and the up-front labels front-end, `filters_started_s`);
//! - **link slots** (a team's): how many (`slots`), their wall seconds (`slots_s`), median and
//!   p95 (`slot_median_ms`, `slot_p95_ms`), from timing.json's `merge` stage; `null` for one
//!   robot;
//! - **bytes per landmark**: the memory the filters added (peak resident memory less the
//!   resident memory when the filters started, `timing.json`) over the landmarks held at the
//!   end (the last `timing.csv` row's `landmarks`, summed over the robots).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context as _, anyhow};
use nekton_dataset::{FrameTimingRow, ResultsDir, RunTiming};
use nekton_scenario::Scenario;
use serde_json::{Value, json};

use super::{machine, quantile, write_json};
use crate::errors::bad_input;
use nekton_pipeline::text::count;

/// The map-size bins: name, fewest and most landmarks (inclusive).
pub(crate) const BINS: [(&str, u64, u64); 4] = [
    ("le_100", 0, 100),
    ("1000", 900, 1100),
    ("5000", 4500, 5500),
    ("10000", 9000, 11000),
];

/// The back-ends, the default (what a user gets) first.
const BACKENDS: [&str; 3] = ["seif", "eseif", "ekf"];

/// The dense EKF's time budget unless `--ekf-budget-s` says otherwise, seconds.
pub(crate) const DEFAULT_EKF_BUDGET_S: f64 = 300.0;

/// What `bench pipeline` is asked.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PipelineBench {
    /// Time budget of every back-end's run, seconds (none: SEIF and ESEIF run to the end).
    pub budget_s: Option<f64>,
    /// The dense EKF's time budget, seconds (the smaller of this and `budget_s`).
    pub ekf_budget_s: f64,
    /// Keep the dataset and the results here instead of a removed work directory.
    pub keep: Option<PathBuf>,
}

/// `nekton bench pipeline SCENARIO`.
pub(crate) fn bench_pipeline(
    scenario: &Scenario,
    out: &Path,
    bench: &PipelineBench,
) -> anyhow::Result<Value> {
    let Some(keep) = &bench.keep else {
        let work = out.with_extension(format!("work-{}", std::process::id()));
        let result = run_all(scenario, out, bench, &work);
        let cleanup = std::fs::remove_dir_all(&work);
        let report = result?;
        cleanup.with_context(|| format!("removing {}", work.display()))?;
        return Ok(report);
    };
    if keep.exists() {
        return Err(bad_input(anyhow!(
            "--keep {}: already exists (name a new directory)",
            keep.display()
        )));
    }
    run_all(scenario, out, bench, keep)
}

fn run_all(
    scenario: &Scenario,
    out: &Path,
    bench: &PipelineBench,
    work: &Path,
) -> anyhow::Result<Value> {
    let load_before = load_average();
    let dataset = work.join("dataset");
    let start = Instant::now();
    let generated = nekton_pipeline::generate(
        scenario,
        &dataset,
        false,
        false,
        &crate::progress::Terminal::default(),
    )?;
    let generate_s = start.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    for backend in BACKENDS {
        let budget = match backend {
            "ekf" => Some(
                bench
                    .budget_s
                    .map_or(bench.ekf_budget_s, |b| b.min(bench.ekf_budget_s)),
            ),
            _ => bench.budget_s,
        };
        crate::progress::note(&format!(
            "bench pipeline: running {backend}{}",
            budget.map_or(String::new(), |b| format!(" (budget {b} s)"))
        ));
        let results = work.join(format!("results-{backend}"));
        let (wall_s, summary) = run_child(&dataset, &results, backend, budget)?;
        rows.push(measure(backend, &results, wall_s, &summary, scenario)?);
    }
    let (ratios, notes) = ratios(&rows, scenario);
    let report = json!({
        "bench": "pipeline",
        "machine": machine(),
        "load_average_1m_before": load_before,
        "scenario": scenario.name,
        "robots": scenario.robots.len(),
        "duration_s": scenario.duration_s,
        "frames": generated.frames,
        "tags": generated.tags,
        "generate_s": generate_s,
        "run": "nekton run DATASET --frontend labels --association jcbb --backend B \
                [--time-budget-s S], one child process per back-end",
        "budget_s": bench.budget_s,
        "ekf_budget_s": bench.ekf_budget_s,
        "frame_ms": "association_ms + backend_ms of each timing.csv row",
        "bins": BINS.iter().map(|(name, lo, hi)| json!({"bin": name, "landmarks_min": lo,
            "landmarks_max": hi})).collect::<Vec<_>>(),
        "rows": rows,
        "ratios": ratios,
        "ratio_notes": notes,
    });
    write_json(out, &report)?;
    Ok(report)
}

/// Runs `nekton run` on `dataset` with `backend` as a child process; its wall time and the
/// summary it printed.
fn run_child(
    dataset: &Path,
    results: &Path,
    backend: &str,
    budget_s: Option<f64>,
) -> anyhow::Result<(f64, Vec<String>)> {
    let exe = std::env::current_exe().context("finding this executable")?;
    let mut cmd = Command::new(&exe);
    cmd.arg("run")
        .arg(dataset)
        .arg("--out")
        .arg(results)
        .args(["--frontend", "labels", "--association", "jcbb"])
        .args(["--backend", backend])
        .stdin(Stdio::null());
    if let Some(b) = budget_s {
        cmd.args(["--time-budget-s", &b.to_string()]);
    }
    let start = Instant::now();
    let output = cmd
        .output()
        .with_context(|| format!("starting {}", exe.display()))?;
    let wall_s = start.elapsed().as_secs_f64();
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let last = stderr.lines().last().unwrap_or("no message").to_owned();
        return Err(anyhow!(
            "nekton run --backend {backend} failed ({}): {last}",
            output.status
        ));
    }
    let summary = String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(str::to_owned)
        .collect();
    Ok((wall_s, summary))
}

/// Median and p95 of `ms` (`null` when empty).
fn stats(ms: &mut [f64]) -> (Value, Value) {
    if ms.is_empty() {
        return (Value::Null, Value::Null);
    }
    ms.sort_by(f64::total_cmp);
    (quantile(ms, 0.5).into(), quantile(ms, 0.95).into())
}

/// Frame time (association + filter) of a timing.csv row, ms.
fn frame_ms(r: &FrameTimingRow) -> f64 {
    r.association_ms + r.backend_ms
}

/// Frame count, median and p95 frame time, and the median association and filter times of
/// the frames `rows` with `lo..=hi` landmarks.
fn band(rows: &[FrameTimingRow], lo: u64, hi: u64) -> Value {
    let inside: Vec<&FrameTimingRow> = rows
        .iter()
        .filter(|r| (lo..=hi).contains(&r.landmarks))
        .collect();
    let mut ms: Vec<f64> = inside.iter().map(|r| frame_ms(r)).collect();
    let mut association: Vec<f64> = inside.iter().map(|r| r.association_ms).collect();
    let mut backend: Vec<f64> = inside.iter().map(|r| r.backend_ms).collect();
    let (median, p95) = stats(&mut ms);
    json!({
        "frames": inside.len(),
        "median_ms": median,
        "p95_ms": p95,
        "association_median_ms": stats(&mut association).0,
        "backend_median_ms": stats(&mut backend).0,
    })
}

/// The bins' rows for frames `rows` (every robot's, pooled).
pub(crate) fn bin_rows(rows: &[FrameTimingRow]) -> Vec<Value> {
    BINS.iter()
        .map(|&(name, lo, hi)| {
            let mut b = band(rows, lo, hi);
            b["bin"] = name.into();
            b
        })
        .collect()
}

/// The same in bands of a hundred landmarks ([0, 100], [101, 200], …) up to the largest map
/// reached: how the frame time grows between the bins.
fn hundreds(rows: &[FrameTimingRow]) -> Vec<Value> {
    let most = rows.iter().map(|r| r.landmarks).max().unwrap_or(0);
    (0..=most.saturating_sub(1) / 100)
        .map(|k| {
            let (lo, hi) = (if k == 0 { 0 } else { 100 * k + 1 }, 100 * (k + 1));
            let mut b = band(rows, lo, hi);
            b["landmarks_min"] = lo.into();
            b["landmarks_max"] = hi.into();
            b
        })
        .collect()
}

/// One back-end's row from its results.
fn measure(
    backend: &str,
    results: &Path,
    wall_s: f64,
    summary: &[String],
    scenario: &Scenario,
) -> anyhow::Result<Value> {
    let res = ResultsDir::open(results)?;
    let timing = res.read_timing()?;
    let run: RunTiming = timing
        .run
        .ok_or_else(|| anyhow!("{}: timing.json has no run entry", results.display()))?;
    let mut all = Vec::new();
    let mut landmarks_end = 0;
    for robot in res.robots() {
        let rows = res.read_frame_timing(robot)?;
        landmarks_end += rows.last().map_or(0, |r| r.landmarks);
        all.extend(rows);
    }
    let mission_s = run
        .robots
        .values()
        .map(|r| r.frames_processed as f64 / r.frames_total.max(1) as f64 * scenario.duration_s)
        .fold(f64::INFINITY, f64::min);
    let mission_s = if mission_s.is_finite() {
        mission_s
    } else {
        0.0
    };
    let added = match (run.peak_rss_bytes, run.rss_at_filter_start_bytes) {
        (Some(peak), Some(start)) => Some(peak.saturating_sub(start)),
        _ => None,
    };
    let bytes_per_landmark =
        added.and_then(|a| (landmarks_end > 0).then(|| a as f64 / landmarks_end as f64));
    let mut ms: Vec<f64> = all.iter().map(frame_ms).collect();
    let (median, p95) = stats(&mut ms);
    let filters_s = run.filters_started_s.map(|s| run.wall_s - s);
    let bins = bin_rows(&all);
    let slots = timing.stages.get("merge");
    let largest_bin = bins
        .iter()
        .rev()
        .find(|b| b["frames"].as_u64().is_some_and(|n| n > 0))
        .map(|b| b["bin"].clone());
    Ok(json!({
        "name": backend,
        "backend": backend,
        "median_ms": median,
        "p95_ms": p95,
        "bins": bins,
        "largest_bin_reached": largest_bin,
        "by_hundred_landmarks": hundreds(&all),
        "frames_processed": run.frames_processed,
        "frames_total": run.frames_total,
        "stopped_by_budget": run.stopped_by_budget,
        "time_budget_s": run.time_budget_s,
        "mission_s_processed": mission_s,
        "wall_s": wall_s,
        "filters_started_s": run.filters_started_s,
        "filters_s": filters_s,
        // A team's link slots (timing.json's `merge` stage): their share of the filters'
        // time, and the slowest ones (the own maps' summaries, an alignment's read).
        "slots": slots.map(|m| m.frames),
        "slots_s": slots.map(|m| m.total_s),
        "slot_median_ms": slots.map(|m| m.per_frame_ms.p50),
        "slot_p95_ms": slots.map(|m| m.per_frame_ms.p95),
        "realtime_factor_filters": filters_s
            .filter(|&f| f > 0.0)
            .map(|f| mission_s / f),
        "realtime_factor": if wall_s > 0.0 { Value::from(mission_s / wall_s) } else { Value::Null },
        "landmarks_end": landmarks_end,
        "landmarks_max": all.iter().map(|r| r.landmarks).max().unwrap_or(0),
        "map_landmarks": res.read_map_landmarks()?.len(),
        "peak_rss_bytes": run.peak_rss_bytes,
        "rss_at_filter_start_bytes": run.rss_at_filter_start_bytes,
        "bytes_per_landmark": bytes_per_landmark,
        "run_summary": summary,
    }))
}

/// The median frame time of `row`'s bin `name`, if it was reached.
fn bin_median(row: &Value, name: &str) -> Option<f64> {
    row["bins"].as_array()?.iter().find(|b| b["bin"] == name)?["median_ms"].as_f64()
}

fn row<'a>(rows: &'a [Value], name: &str) -> Option<&'a Value> {
    rows.iter().find(|r| r["name"] == name)
}

/// A back-end's median frame time in the largest bin it reached over its `le_100` median.
fn largest_over_100(row: Option<&Value>) -> Result<f64, String> {
    let row = row.ok_or("no run")?;
    let base = bin_median(row, BINS[0].0).ok_or("the le_100 bin was not reached")?;
    let largest = BINS[1..]
        .iter()
        .rev()
        .find_map(|(name, _, _)| bin_median(row, name))
        .ok_or("no bin beyond le_100 was reached")?;
    Ok(largest / base)
}

/// The fixed ratio keys (DESIGN.md), `null` with a reason in the notes where not measurable.
fn ratios(rows: &[Value], scenario: &Scenario) -> (Value, Value) {
    let mut ratios = serde_json::Map::new();
    let mut notes = BTreeMap::new();
    let mut put = |key: &str, r: Result<f64, String>| match r {
        Ok(x) => {
            ratios.insert(key.into(), x.into());
        }
        Err(why) => {
            ratios.insert(key.into(), Value::Null);
            notes.insert(key.to_owned(), why);
        }
    };
    put(
        "seif_frame_largest_over_100",
        largest_over_100(row(rows, "seif")),
    );
    put(
        "eseif_frame_largest_over_100",
        largest_over_100(row(rows, "eseif")),
    );
    let at_1000 = |name: &str| {
        row(rows, name)
            .and_then(|r| bin_median(r, "1000"))
            .ok_or_else(|| format!("{name} never reached the ~1000-landmark bin [900, 1100]"))
    };
    put(
        "ekf_over_seif_at_1000",
        at_1000("ekf").and_then(|e| Ok(e / at_1000("seif")?)),
    );
    let team8 = if scenario.robots.len() == 8 {
        row(rows, "seif")
            .and_then(|r| r["realtime_factor"].as_f64())
            .ok_or_else(|| "no seif run".to_owned())
    } else {
        Err(format!(
            "the scenario has {}, not 8",
            count(scenario.robots.len(), "robot")
        ))
    };
    put("realtime_factor_team8", team8);
    let notes: serde_json::Map<String, Value> =
        notes.into_iter().map(|(k, v)| (k, v.into())).collect();
    (Value::Object(ratios), Value::Object(notes))
}

/// The 1-minute load average (Linux `/proc/loadavg`), to read timings on a shared machine by.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// A short table of the report for a person.
pub(crate) fn summary_table(report: &Value) -> String {
    let num = |v: &Value, digits: usize| {
        v.as_f64()
            .map_or("-".to_owned(), |x| format!("{x:.digits$}"))
    };
    let mut out = format!(
        "{}: {}, {} s, {}; generated in {:.1} s\n",
        report["scenario"].as_str().unwrap_or("?"),
        count(report["robots"].as_u64().unwrap_or(0), "robot"),
        report["duration_s"],
        count(report["frames"].as_u64().unwrap_or(0), "frame"),
        report["generate_s"].as_f64().unwrap_or(0.0),
    );
    let mut table = vec![
        [
            "backend",
            "frames processed",
            "stopped",
            "real-time factor (filters)",
            "peak RSS",
            "B/landmark",
            "landmarks",
            "ms/frame median (p95) at <=100 | ~1000 | ~5000 | ~10000 landmarks",
        ]
        .map(str::to_owned),
    ];
    for row in report["rows"].as_array().into_iter().flatten() {
        let bins: Vec<String> = row["bins"]
            .as_array()
            .into_iter()
            .flatten()
            .map(|b| match (b["median_ms"].as_f64(), b["p95_ms"].as_f64()) {
                (Some(m), Some(p)) => format!("{m:.2} ({p:.2})"),
                _ => "-".to_owned(),
            })
            .collect();
        table.push([
            row["name"].as_str().unwrap_or("?").to_owned(),
            format!("{} / {}", row["frames_processed"], row["frames_total"]),
            if row["stopped_by_budget"] == true {
                format!("budget {} s", row["time_budget_s"])
            } else {
                "no".to_owned()
            },
            format!(
                "{} ({})",
                num(&row["realtime_factor"], 2),
                num(&row["realtime_factor_filters"], 2)
            ),
            row["peak_rss_bytes"]
                .as_f64()
                .map_or("-".to_owned(), |b| format!("{:.0} MB", b / 1e6)),
            num(&row["bytes_per_landmark"], 0),
            row["landmarks_end"].to_string(),
            bins.join(" | "),
        ]);
    }
    let widths: Vec<usize> = (0..table[0].len())
        .map(|c| {
            table
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    for r in &table {
        let cells: Vec<String> = r
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:<w$}"))
            .collect();
        out += cells.join("  ").trim_end();
        out += "\n";
    }
    for (key, value) in report["ratios"].as_object().into_iter().flatten() {
        let note = report["ratio_notes"][key]
            .as_str()
            .map_or(String::new(), |n| format!(" ({n})"));
        out += &format!("{key}: {value}{note}\n");
    }
    out
}
