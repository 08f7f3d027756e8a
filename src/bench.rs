//! `nekton bench`: each candidate against its baseline in the same run, as JSON (DESIGN.md's
//! benchmark table fixes the ratio keys).

use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;
use nalgebra::{DMatrix, Matrix6, UnitQuaternion, Vector3};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{Pose, body_from_camera_down};
use nekton_seif::backend::{MeasurementNoise, TagObservation};
use nekton_seif::imu::{ImuNoise, ImuReading, Motion, integrate};
use nekton_seif::measure::CameraRig;
use nekton_seif::{Backend, Ekf, NavState, Seif, SeifConfig, Sparsification};
use serde_json::{Value, json};

/// Landmarks in view of the benchmark camera (a 5 × 4 grid under it).
const IN_VIEW: u32 = 20;
/// Untimed steps before the timed ones, as a fraction of the timed ones.
const WARMUP_FRACTION: usize = 5;
/// IMU samples per step (a 10 Hz camera with a 200 Hz IMU).
const IMU_PER_STEP: usize = 20;

fn machine() -> Value {
    json!({
        "cores": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
    })
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// The map: `IN_VIEW` landmarks under the camera, the rest on a wide grid far away.
fn map(n: u32) -> Vec<(u32, Pose, f64)> {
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
            (k, Pose::new(down, p), 0.25)
        })
        .collect()
}

/// Times motion + one tag update + sparsification/recovery per step.
fn time_steps(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    truth: &[(u32, Pose, f64)],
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

/// Frames timed by `bench render`.
const RENDER_FRAMES: usize = 20;

/// `nekton bench render SCENARIO`: render + readback + PNG encode per frame against the whole
/// front-end (grey conversion, detection, pose, rejection) on the same frames.
pub(crate) fn bench_render(
    scenario: &nekton_scenario::Scenario,
    out: &Path,
) -> anyhow::Result<Value> {
    let sim =
        nekton_sim::simulate(scenario, &|_| {}).map_err(|e| anyhow::anyhow!("scenario: {e}"))?;
    let scene = crate::render::scene(scenario, &sim);
    let mut renderer = nekton_renderer::Renderer::new(&scene)?;
    let robot = sim
        .robots
        .first()
        .ok_or_else(|| anyhow::anyhow!("the scenario has no robot"))?;
    let poses: Vec<Pose> = robot
        .frames
        .iter()
        .take(RENDER_FRAMES)
        .map(|f| f.world_from_body * sim.body_from_camera)
        .collect();
    let timings = nekton_renderer::bench::time_frames(&mut renderer, &poses)?;
    let mut frontend = nekton_frontend::Frontend::new(
        sim.camera,
        nekton_frontend::FrontendConfig {
            tag_size_m: scenario.tags.size_m,
            ..Default::default()
        },
    )?;
    let mut fe_ms = Vec::new();
    for (k, pose) in poses.iter().enumerate() {
        let frame = renderer.render(pose, k as u64)?;
        let rgb =
            image::RgbImage::from_raw(frame.rgb.width, frame.rgb.height, frame.rgb.data.clone())
                .ok_or_else(|| anyhow::anyhow!("rendered frame has the wrong size"))?;
        let start = Instant::now();
        let grey = nekton_frontend::GrayImage::from_dynamic(&image::DynamicImage::ImageRgb8(rgb))?;
        frontend.process(&grey)?;
        fe_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let total = sorted(
        timings
            .iter()
            .map(|t| t.render_ms + t.readback_ms + t.encode_ms)
            .collect(),
    );
    let render = sorted(timings.iter().map(|t| t.render_ms).collect());
    let readback = sorted(timings.iter().map(|t| t.readback_ms).collect());
    let encode = sorted(timings.iter().map(|t| t.encode_ms).collect());
    let fe = sorted(fe_ms);
    let row = |name: &str, v: &[f64]| json!({"name": name, "frames": v.len(), "median_ms": quantile(v, 0.5), "p95_ms": quantile(v, 0.95)});
    let mut m = machine();
    m["adapter"] = renderer.adapter_name().into();
    let report = json!({
        "bench": "render",
        "machine": m,
        "scenario": scenario.name,
        "resolution": [sim.camera.width, sim.camera.height],
        "rows": [
            row("render+readback+encode", &total),
            row("render", &render),
            row("readback", &readback),
            row("encode", &encode),
            row("frontend", &fe),
        ],
        "ratios": {
            "render_over_frontend": quantile(&total, 0.5) / quantile(&fe, 0.5),
            "fps": 1e3 / quantile(&total, 0.5),
        },
    });
    write_json(out, &report)?;
    Ok(report)
}

/// Frames timed by `bench frontend`.
const FRONTEND_FRAMES: usize = 30;

/// `nekton bench frontend DATASET`: the raw apriltag detect call against the whole front-end
/// (grey conversion, detection, pose, rejection) per frame on the same images, at 1 and 2
/// detector threads; and recall and corner error against the labels at decimation 1, 1.5, 2.
pub(crate) fn bench_frontend(dataset: &Path, out: &Path) -> anyhow::Result<Value> {
    use nekton_frontend::{Detector, DetectorConfig, Frontend, FrontendConfig, GrayImage};
    let ds = nekton_dataset::DatasetDir::open(dataset).map_err(crate::cli::bad_input)?;
    let robot = ds
        .robots()
        .first()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("no robot"))?;
    let camera = crate::run::camera_rig(&ds, &robot)?.camera;
    let tag_size = crate::run::dataset_scenario(&ds).map_or(0.25, |s| s.tags.size_m);
    let labels = ds
        .read_visible_labels(&robot)
        .map_err(crate::cli::bad_input)?;
    let mut frames = Vec::new();
    for f in ds
        .read_camera_frames(&robot)
        .map_err(crate::cli::bad_input)?
        .into_iter()
        .take(FRONTEND_FRAMES)
    {
        let path = ds
            .image_path(&robot, &f.filename)
            .map_err(crate::cli::bad_input)?;
        let img = image::open(&path).with_context(|| format!("reading {}", path.display()))?;
        frames.push((f.timestamp.0, img));
    }
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let mut rows = Vec::new();
    let mut medians = std::collections::BTreeMap::new();
    for threads in [1u32, 2] {
        let detector_cfg = DetectorConfig {
            threads,
            ..DetectorConfig::default()
        };
        let mut raw = Detector::new(detector_cfg.clone())?;
        let mut fe = Frontend::new(
            camera,
            FrontendConfig {
                detector: detector_cfg,
                tag_size_m: tag_size,
                ..Default::default()
            },
        )?;
        let (mut raw_ms, mut fe_ms) = (Vec::new(), Vec::new());
        for (_, img) in &frames {
            let grey = GrayImage::from_dynamic(img)?;
            let start = Instant::now();
            raw.detect(&grey)?;
            raw_ms.push(start.elapsed().as_secs_f64() * 1e3);
            let start = Instant::now();
            let grey = GrayImage::from_dynamic(img)?;
            fe.process(&grey)?;
            fe_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
        for (name, v) in [
            (format!("raw_detect_{threads}t"), sorted(raw_ms)),
            (format!("frontend_{threads}t"), sorted(fe_ms)),
        ] {
            medians.insert(name.clone(), quantile(&v, 0.5));
            rows.push(json!({"name": name, "frames": v.len(), "median_ms": quantile(&v, 0.5), "p95_ms": quantile(&v, 0.95)}));
        }
    }
    let mut accuracy = Vec::new();
    for decimate in [1.0f32, 1.5, 2.0] {
        let mut det = Detector::new(DetectorConfig {
            quad_decimate: decimate,
            ..DetectorConfig::default()
        })?;
        let (mut found, mut total, mut sq) = (0usize, 0usize, 0.0);
        let mut ms = Vec::new();
        for (t, img) in &frames {
            let grey = GrayImage::from_dynamic(img)?;
            let start = Instant::now();
            let dets = det.detect(&grey)?;
            ms.push(start.elapsed().as_secs_f64() * 1e3);
            for l in labels
                .iter()
                .filter(|l| l.timestamp.0 == *t && l.visible_fraction > 0.999)
            {
                total += 1;
                let best = dets
                    .iter()
                    .filter(|d| d.id.0 == l.tag_id.0)
                    .map(|d| {
                        (0..4)
                            .map(|i| (d.corners[i] - l.corners[i]).norm_squared())
                            .sum::<f64>()
                            / 4.0
                    })
                    .fold(f64::MAX, f64::min);
                if best < 9.0 {
                    found += 1;
                    sq += best;
                }
            }
        }
        let ms = sorted(ms);
        accuracy.push(json!({
            "name": format!("decimate_{decimate}"),
            "quad_decimate": decimate,
            "median_ms": quantile(&ms, 0.5),
            "p95_ms": quantile(&ms, 0.95),
            "labels": total,
            "recall": if total == 0 { 0.0 } else { found as f64 / total as f64 },
            "corner_rms_px": if found == 0 { 0.0 } else { (sq / found as f64).sqrt() },
        }));
    }
    rows.extend(accuracy);
    let report = json!({
        "bench": "frontend",
        "machine": machine(),
        "dataset": ds.manifest().scenario,
        "robot": robot,
        "rows": rows,
        "ratios": {
            "frontend_over_raw": medians["frontend_1t"] / medians["raw_detect_1t"],
            "frontend_over_raw_2t": medians["frontend_2t"] / medians["raw_detect_2t"],
        },
        "not_measured": "roi_speedup and roi_recall_ratio: prediction-guided detection is not implemented",
    });
    write_json(out, &report)?;
    Ok(report)
}
