//! `nekton bench recorded DATASET`: a recorded dataset (`nekton import mrclam`) run the ways the
//! README's "Real data" table runs it, against dead reckoning and central measured in the same
//! run: wall time and real-time factor, per-frame filter time, and the accuracy the ratios
//! compare.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nekton_dataset::DatasetDir;
use nekton_pipeline::{BackendKind, ModeKind, RunOptions};
use serde_json::{Value, json};

use super::{machine, write_json};

/// The runs: name, mode, back-end, robot readings.
const RUNS: [(&str, ModeKind, BackendKind, bool); 7] = [
    (
        "dead_reckoning",
        ModeKind::DeadReckoning,
        BackendKind::Seif,
        false,
    ),
    ("alone_seif", ModeKind::Alone, BackendKind::Seif, false),
    (
        "decentral_seif",
        ModeKind::Decentral,
        BackendKind::Seif,
        false,
    ),
    (
        "decentral_eseif",
        ModeKind::Decentral,
        BackendKind::Eseif,
        false,
    ),
    (
        "decentral_ekf",
        ModeKind::Decentral,
        BackendKind::Ekf,
        false,
    ),
    ("central", ModeKind::Central, BackendKind::Ekf, false),
    (
        "central_robot_readings",
        ModeKind::Central,
        BackendKind::Ekf,
        true,
    ),
];

/// The recording's length: the longest robot's odometry span, seconds.
fn duration_s(ds: &DatasetDir) -> anyhow::Result<f64> {
    let mut longest: f64 = 0.0;
    for robot in ds.robots() {
        let odometry = ds.read_odometry(robot)?;
        if let (Some(a), Some(b)) = (odometry.first(), odometry.last()) {
            longest = longest.max((b.timestamp.0 - a.timestamp.0) as f64 * 1e-9);
        }
    }
    Ok(longest)
}

fn measure(
    name: &str,
    opts: &RunOptions,
    dataset: &Path,
    results: &Path,
    duration_s: f64,
) -> anyhow::Result<Value> {
    let (metrics, _, res) = super::run_and_evaluate(name, opts, dataset, results)?;
    let timing = res.read_timing()?;
    let wall_s = timing.run.as_ref().map_or(f64::NAN, |r| r.wall_s);
    // The slowest robot's per-frame filter time.
    let backend = |f: fn(&nekton_dataset::StageTiming) -> f64| {
        timing
            .stages
            .iter()
            .filter(|(k, _)| k.ends_with("/backend"))
            .map(|(_, s)| f(s))
            .fold(0.0, f64::max)
    };
    let robots = metrics["robots"].as_object().cloned().unwrap_or_default();
    let ate: Vec<f64> = robots
        .values()
        .filter_map(|r| r["ate_known_start"]["rmse"].as_f64())
        .collect();
    let anees: Vec<f64> = robots
        .values()
        .filter_map(|r| r["pose_nees"]["anees"].as_f64())
        .collect();
    Ok(json!({
        "name": name,
        "mode": opts.mode.name(),
        "backend": opts.backend.name(),
        "robot_readings": opts.robot_readings,
        "median_ms": backend(|s| s.per_frame_ms.p50),
        "p95_ms": backend(|s| s.per_frame_ms.p95),
        "wall_s": wall_s,
        "realtime_factor": duration_s / wall_s,
        "robot_ate_mean_m": ate.iter().sum::<f64>() / ate.len().max(1) as f64,
        "joint_ate_se3_m": metrics["joint"]["ate_se3"]["stats"]["rmse"],
        "joint_ate_known_start_m": metrics["joint"]["ate_known_start"]["rmse"],
        "pose_anees_max": anees.iter().copied().fold(f64::NAN, f64::max),
        "merges": metrics["merges"]["merges"],
        "merge_precision": metrics["merges"]["precision"],
        "map_rmse_m": metrics["map"]["rmse_se3_m"],
        "da_recall": metrics["joint"]["data_association"]["recall"],
    }))
}

/// Runs every configuration on `dataset` (results in a work directory next to `out`, removed
/// afterwards) and writes the JSON to `out`.
pub(crate) fn bench_recorded(dataset: &Path, out: &Path) -> anyhow::Result<Value> {
    let ds = DatasetDir::open(dataset)?;
    if !ds.is_recorded() {
        anyhow::bail!(
            "{}: bench recorded needs a recorded dataset (odom0/, rb0/: nekton import mrclam)",
            dataset.display()
        );
    }
    let duration_s = duration_s(&ds)?;
    let work: PathBuf = out.with_extension(format!("work-{}", std::process::id()));
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let result: anyhow::Result<Vec<Value>> = RUNS
        .iter()
        .map(|&(name, mode, backend, robot_readings)| {
            let opts = RunOptions {
                mode,
                backend,
                robot_readings,
                ..RunOptions::default()
            };
            measure(name, &opts, dataset, &work.join(name), duration_s)
        })
        .collect();
    let cleanup = std::fs::remove_dir_all(&work);
    let rows = result?;
    cleanup.with_context(|| format!("removing {}", work.display()))?;
    let get = |name: &str, key: &str| {
        rows.iter()
            .find(|r| r["name"] == name)
            .and_then(|r| r[key].as_f64())
    };
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(x), Some(y)) if y > 0.0 => Value::from(x / y),
        _ => Value::Null,
    };
    let slowest = rows
        .iter()
        .filter_map(|r| r["realtime_factor"].as_f64())
        .fold(f64::INFINITY, f64::min);
    let report = json!({
        "bench": "recorded",
        "machine": machine(),
        "dataset": ds.manifest().scenario,
        "duration_s": duration_s,
        "robots": ds.robots().len(),
        "run": "nekton run's defaults (jcbb) per mode and back-end; central is the joint EKF",
        "rows": rows,
        "ratios": {
            // The team that aligns its own frames (its one SE(3) fit) against central (its
            // known starts: one frame, SE(3) fit too).
            "decentral_over_central_joint_ate": ratio(
                get("decentral_seif", "joint_ate_se3_m"),
                get("central", "joint_ate_se3_m"),
            ),
            "central_over_dead_reckoning_joint_ate": ratio(
                get("central", "joint_ate_known_start_m"),
                get("dead_reckoning", "joint_ate_known_start_m"),
            ),
            "robot_readings_over_central_joint_ate": ratio(
                get("central_robot_readings", "joint_ate_known_start_m"),
                get("central", "joint_ate_known_start_m"),
            ),
            "slowest_realtime_factor": slowest,
        },
    });
    write_json(out, &report)?;
    Ok(report)
}
