//! `nekton bench`: each candidate against its baseline in the same run, as JSON (DESIGN.md's
//! benchmark table fixes the ratio keys).

use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;
use nalgebra::{DMatrix, Matrix6, UnitQuaternion, Vector3};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{MapKey, Pose, body_from_camera_down};
use nekton_seif::backend::{MeasurementNoise, TagObservation};
use nekton_seif::imu::{ImuNoise, ImuReading, Motion, integrate};
use nekton_seif::measure::CameraRig;
use nekton_seif::{Backend, Ekf, NavState, Seif, SeifConfig, Sparsification};
use serde_json::{Value, json};

mod frontend;
mod merge;
mod pipeline;
mod recorded;
mod render;

pub(crate) use frontend::bench_frontend;
pub(crate) use merge::bench_merge;
pub(crate) use pipeline::{DEFAULT_EKF_BUDGET_S, PipelineBench, bench_pipeline, summary_table};
pub(crate) use recorded::bench_recorded;
pub(crate) use render::bench_render;

/// Landmarks in view of the benchmark camera (a 5 × 4 grid under it).
const IN_VIEW: u32 = 20;
/// Untimed steps before the timed ones, as a fraction of the timed ones.
const WARMUP_FRACTION: usize = 5;
/// IMU samples per step (a 10 Hz camera with a 200 Hz IMU).
const IMU_PER_STEP: usize = 20;

pub(crate) fn machine() -> Value {
    json!({
        "cores": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
    })
}

/// `nekton run` of `dataset` into `results` with `opts`, then `nekton eval`'s metrics of it
/// (as JSON) with the dataset and results directories: one measured row of a bench.
pub(crate) fn run_and_evaluate(
    name: &str,
    opts: &nekton_pipeline::RunOptions,
    dataset: &Path,
    results: &Path,
) -> anyhow::Result<(
    Value,
    nekton_dataset::DatasetDir,
    nekton_dataset::ResultsDir,
)> {
    nekton_pipeline::run(
        dataset,
        results,
        opts,
        true,
        &crate::progress::Terminal::default(),
    )?;
    let ds = nekton_dataset::DatasetDir::open(dataset)?;
    let res = nekton_dataset::ResultsDir::open(results)?;
    let metrics = serde_json::to_value(
        nekton_eval::evaluate(&ds, &res).with_context(|| format!("evaluating {name}"))?,
    )?;
    Ok((metrics, ds, res))
}

// q is in [0, 1], so the rounded rank is in 0..sorted.len(): nothing truncates.
#[allow(clippy::cast_possible_truncation)]
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// The map: `IN_VIEW` landmarks under the camera, the rest on a wide grid far away.
fn map(n: u32) -> Vec<(MapKey, Pose, f64)> {
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    (0..n)
        .map(|k| {
            let p = if k < IN_VIEW {
                Vector3::new(
                    f64::from(k % 5) * 0.6 - 1.2,
                    f64::from(k / 5) * 0.6 - 0.9,
                    -8.0,
                )
            } else {
                let j = k - IN_VIEW;
                Vector3::new(
                    50.0 + f64::from(j % 100) * 2.0,
                    f64::from(j / 100) * 2.0,
                    -8.0,
                )
            };
            (MapKey(k), Pose::new(down, p), 0.25)
        })
        .collect()
}

/// Times motion + one tag update + sparsification/recovery per step.
fn time_steps(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    truth: &[(MapKey, Pose, f64)],
    steps: usize,
) -> Vec<f64> {
    let warmup = steps / WARMUP_FRACTION;
    let noise = MeasurementNoise {
        corner_px: 0.5,
        depth_m: 0.02,
    };
    let imu = ImuNoise {
        gyro: 1.7e-4,
        accel: 2e-3,
        gyro_walk: 1.9e-5,
        accel_walk: 3e-3,
    };
    let hover = ImuReading {
        t_ns: 0,
        gyro: Vector3::zeros(),
        accel: Vector3::new(0.0, 0.0, 9.81),
    };
    let robot = NavState {
        p: Vector3::new(0.0, 0.0, -5.5),
        v: Vector3::zeros(),
        q: UnitQuaternion::identity(),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    };
    let mut times = Vec::with_capacity(steps);
    for step in 0..warmup + steps {
        let start = Instant::now();
        let mut nav = *backend.nav();
        let mut motion = Motion::identity();
        for _ in 0..IMU_PER_STEP {
            integrate(&mut nav, &mut motion, &hover, 0.005, &imu, 1.0);
        }
        backend.predict(nav, &motion);
        let (key, world_from_tag, size) = truth[step % IN_VIEW as usize];
        let camera_from_tag = (robot.pose() * rig.body_from_camera).inverse() * world_from_tag;
        let observations = rig
            .predict(&robot, &world_from_tag, size)
            .map(|corners| TagObservation {
                key,
                size_m: size,
                corners,
                camera_from_tag,
                camera_from_tag_cov: Matrix6::identity() * 1e-4,
            })
            .into_iter()
            .collect::<Vec<_>>();
        backend.update_frame(rig, &observations, &noise);
        if step >= warmup {
            times.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    times
}

/// `nekton bench seif`: SEIF and ESEIF at 100, 1 000 and 10 000 landmarks, dense EKF at 100 and
/// 1 000, same steps.
pub(crate) fn bench_seif(out: &Path, steps: usize) -> anyhow::Result<Value> {
    let rig = CameraRig {
        camera: PinholeRadtan::from_hfov(640, 480, 80.0, [-0.05, 0.01, 0.0, 0.0]),
        body_from_camera: body_from_camera_down(Vector3::new(0.1, 0.0, -0.05)),
    };
    let nav = NavState {
        p: Vector3::new(0.0, 0.0, -5.5),
        v: Vector3::zeros(),
        q: UnitQuaternion::identity(),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    };
    let p0 = DMatrix::from_diagonal_element(15, 15, 1e-4);
    let mut rows = Vec::new();
    let mut median = std::collections::BTreeMap::new();
    let configs: [(&str, u32); 8] = [
        ("seif", 100),
        ("seif", 1000),
        ("seif", 10000),
        ("eseif", 100),
        ("eseif", 1000),
        ("eseif", 10000),
        ("ekf", 100),
        ("ekf", 1000),
    ];
    for (kind, n) in configs {
        let truth = map(n);
        let mut backend: Box<dyn Backend> = match kind {
            "ekf" => {
                let mut e = Ekf::new(nav, &p0);
                e.insert_prior_landmarks(&truth);
                Box::new(e)
            }
            _ => {
                let sparsification = if kind == "eseif" {
                    Sparsification::Eseif
                } else {
                    Sparsification::Seif
                };
                let mut s = Seif::new(
                    SeifConfig {
                        sparsification,
                        ..SeifConfig::default()
                    },
                    nav,
                    &p0,
                );
                s.insert_prior_landmarks(&truth);
                Box::new(s)
            }
        };
        let t = time_steps(backend.as_mut(), &rig, &truth, steps.max(1));
        let name = format!("{kind}_{n}");
        median.insert(name.clone(), quantile(&t, 0.5));
        rows.push(json!({
            "name": name,
            "backend": kind,
            "landmarks": n,
            "steps": t.len(),
            "median_ms": quantile(&t, 0.5),
            "p95_ms": quantile(&t, 0.95),
            "max_ms": t[t.len() - 1],
        }));
    }
    let ratio = |a: &str, b: &str| median[a] / median[b];
    let report = json!({
        "bench": "seif",
        "machine": machine(),
        "step": "motion update (20 IMU samples) + one tag update + sparsification + mean recovery",
        "rows": rows,
        "ratios": {
            "seif_10000_over_100": ratio("seif_10000", "seif_100"),
            "eseif_10000_over_100": ratio("eseif_10000", "eseif_100"),
            "ekf_1000_over_seif_1000": ratio("ekf_1000", "seif_1000"),
        },
    });
    write_json(out, &report)?;
    Ok(report)
}

/// Writes JSON to a temporary name and renames it into place.
pub(crate) fn write_json(out: &Path, value: &Value) -> anyhow::Result<()> {
    let tmp = out.with_extension(format!("tmp-{}", std::process::id()));
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(&tmp, text + "\n").with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, out).with_context(|| format!("renaming to {}", out.display()))?;
    Ok(())
}
