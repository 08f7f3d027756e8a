//! A dataset's inputs for the pipeline: each robot's camera rig, IMU and depth readings and the
//! filter settings from its sensor files, and its frames through the front-end.

use std::path::PathBuf;

use anyhow::anyhow;
use nekton_dataset::DatasetDir;
use nekton_geom::Pose;
use nekton_geom::camera::PinholeRadtan;
use nekton_scenario::Scenario;
use nekton_seif::backend::MeasurementNoise;
use nekton_seif::imu::{ImuNoise, ImuReading};
use nekton_seif::measure::CameraRig;
use nekton_seif::stepper::PipelineConfig;

use crate::detection::*;
use crate::error::bad_input;
use crate::observer::Observer;
use crate::options::*;

/// The dataset's own scenario.toml (the tag size, the team's settings), `None` when it has
/// none (a recording of a user's own); one that exists but does not read or parse is an error
/// naming it, never quietly ignored.
pub fn dataset_scenario(ds: &DatasetDir) -> crate::Result<Option<Scenario>> {
    let path = ds.root().join(nekton_dataset::layout::SCENARIO);
    if !path.exists() {
        return Ok(None);
    }
    let text = ds.read_scenario_toml().map_err(bad_input)?;
    Scenario::from_toml_str(&text)
        .map(Some)
        .map_err(|e| {
            bad_input(anyhow!(
                "{}: {e} (remove the file to run without it, with --tag-size)",
                path.display()
            ))
        })
        .map_err(Into::into)
}

/// Initial gyroscope bias σ (rad/s) when `imu0/sensor.yaml` gives none: the order of a MEMS
/// gyroscope's turn-on bias (datasets/FORMAT.md).
pub const DEFAULT_GYRO_BIAS_INIT_SIGMA: f64 = 2e-3;
/// Initial accelerometer bias σ (m/s²) when `imu0/sensor.yaml` gives none.
pub const DEFAULT_ACCEL_BIAS_INIT_SIGMA: f64 = 5e-2;
/// Depth σ (m) when the dataset has no `depth0/sensor.yaml`: a pressure sensor's few-cm noise,
/// on the cautious side.
pub const DEFAULT_DEPTH_SIGMA_M: f64 = 0.05;

/// The noise values a robot's filter uses, each with where it came from (the run summary).
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseValues {
    /// Corner σ, pixels, and its source.
    pub corner_px: (f64, &'static str),
    /// Depth σ, metres, and its source.
    pub depth_m: (f64, &'static str),
    /// Initial gyroscope and accelerometer bias σ and their source.
    pub bias_init: ((f64, f64), &'static str),
}

impl NoiseValues {
    /// One line for the run summary: every value and its source (IMU densities always come
    /// from `imu0/sensor.yaml`, a required file).
    pub fn describe(&self) -> String {
        format!(
            "corner σ {} px ({}), depth σ {} m ({}), initial bias σ {} rad/s, {} m/s² ({}), IMU \
             noise densities and random walks (imu0/sensor.yaml)",
            self.corner_px.0,
            self.corner_px.1,
            self.depth_m.0,
            self.depth_m.1,
            self.bias_init.0.0,
            self.bias_init.0.1,
            self.bias_init.1
        )
    }
}

/// The tag size: the override, else the dataset's scenario, else a bad-input error.
pub(crate) fn tag_size(
    ds: &DatasetDir,
    override_m: Option<f64>,
    scenario: Option<&Scenario>,
) -> anyhow::Result<f64> {
    override_m
        .or(scenario.map(|s| s.tags.size_m))
        .ok_or_else(|| {
            bad_input(anyhow!(
                "{}: no readable scenario.toml to take the tag size from; pass --tag-size",
                ds.root().display()
            ))
        })
}

/// `robot`'s camera: intrinsics, distortion and mounting from `cam0/sensor.yaml`.
pub fn camera_rig(ds: &DatasetDir, robot: &str) -> crate::Result<CameraRig> {
    Ok(read_camera_rig(ds, robot)?)
}

fn read_camera_rig(ds: &DatasetDir, robot: &str) -> anyhow::Result<CameraRig> {
    let s = ds.read_camera_sensor(robot).map_err(bad_input)?;
    let [fx, fy, cx, cy] = s.intrinsics;
    let [k1, k2, p1, p2] = s.distortion_coefficients;
    let camera = PinholeRadtan {
        width: s.resolution[0],
        height: s.resolution[1],
        fx,
        fy,
        cx,
        cy,
        k1,
        k2,
        p1,
        p2,
    };
    let body_from_camera = Pose::from_matrix4(&s.body_from_sensor)
        .map_err(|e| bad_input(anyhow!("{robot}/cam0/sensor.yaml: T_BS: {e}")))?;
    Ok(CameraRig {
        camera,
        body_from_camera,
    })
}

/// One robot's inputs, read and passed through the front-end.
pub struct RobotData {
    /// The robot's name (its directory in the dataset).
    pub name: String,
    /// Its camera.
    pub rig: CameraRig,
    /// Its IMU readings, in time order.
    pub imu: Vec<ImuReading>,
    /// Its depth readings: (timestamp ns, depth m).
    pub depth: Vec<(u64, f64)>,
    /// The filter settings from its sensor files.
    pub cfg: PipelineConfig,
    /// The noise values in `cfg` and where each came from.
    pub noise: NoiseValues,
    /// Each camera frame's timestamp (ns) and detections.
    pub per_frame: Vec<(u64, Vec<Detected>)>,
    /// Each camera frame's timestamp, ns.
    pub times: Vec<u64>,
    /// The front-end's time per frame, ms.
    pub frontend_ms: Vec<f64>,
    /// Frames the front-end could not read or decode.
    pub skipped_frames: usize,
    /// The first IMU reading (the filter's initial attitude).
    pub first_imu: ImuReading,
    /// Image of each frame, for prediction-guided detection during the run (else empty: the
    /// front-end ran before).
    pub images: Vec<PathBuf>,
}

/// One robot's camera rig, IMU and depth readings, and the pipeline settings from its sensor
/// files.
pub struct RobotSensors {
    /// The camera.
    pub rig: CameraRig,
    /// IMU readings, in time order.
    pub imu: Vec<ImuReading>,
    /// Depth readings: (timestamp ns, depth m).
    pub depth: Vec<(u64, f64)>,
    /// The filter settings.
    pub cfg: PipelineConfig,
    /// The noise values in `cfg` and where each came from.
    pub noise: NoiseValues,
    /// The first IMU reading.
    pub first_imu: ImuReading,
}

/// Reads [`RobotSensors`]; `corner_noise_px` is the corner noise the filter assumes. Every
/// noise value comes from the robot's sensor files, or a documented default where an optional
/// one is missing ([`NoiseValues`]), never from the generator's scenario.
pub fn robot_sensors(
    ds: &DatasetDir,
    robot: &str,
    corner_noise_px: f64,
) -> crate::Result<RobotSensors> {
    Ok(read_robot_sensors(ds, robot, corner_noise_px)?)
}

fn read_robot_sensors(
    ds: &DatasetDir,
    robot: &str,
    corner_noise_px: f64,
) -> anyhow::Result<RobotSensors> {
    let rig = read_camera_rig(ds, robot)?;
    let imu_sensor = ds.read_imu_sensor(robot).map_err(bad_input)?;
    let imu: Vec<ImuReading> = ds
        .read_imu(robot)
        .map_err(bad_input)?
        .iter()
        .map(|r| ImuReading {
            t_ns: r.timestamp.0,
            gyro: r.gyro,
            accel: r.accel,
        })
        .collect();
    let Some(first_imu) = imu.first().copied() else {
        return Err(bad_input(anyhow!("{robot}/imu0/data.csv: no IMU samples")));
    };
    let depth: Vec<(u64, f64)> = ds
        .read_depth(robot)
        .map_err(bad_input)?
        .iter()
        .map(|d| (d.timestamp.0, d.depth_m))
        .collect();
    let depth_noise = match ds.read_depth_sensor(robot).map_err(bad_input)? {
        Some(d) => (d.noise_std_m.max(1e-3), "depth0/sensor.yaml"),
        None => (DEFAULT_DEPTH_SIGMA_M, "default: no depth0/sensor.yaml"),
    };
    let corner = (corner_noise_px.max(0.1), "--label-noise-px");
    let noise = MeasurementNoise {
        corner_px: corner.0,
        depth_m: depth_noise.0,
    };
    let imu_noise = ImuNoise {
        gyro: imu_sensor.gyroscope_noise_density,
        accel: imu_sensor.accelerometer_noise_density,
        gyro_walk: imu_sensor.gyroscope_random_walk,
        accel_walk: imu_sensor.accelerometer_random_walk,
    };
    let mut cfg = PipelineConfig::new(noise, imu_noise);
    let bias_init = match (
        imu_sensor.gyroscope_bias_init_sigma,
        imu_sensor.accelerometer_bias_init_sigma,
    ) {
        (Some(g), Some(a)) => ((g.max(1e-5), a.max(1e-4)), "imu0/sensor.yaml"),
        (None, None) => (
            (DEFAULT_GYRO_BIAS_INIT_SIGMA, DEFAULT_ACCEL_BIAS_INIT_SIGMA),
            "default: not in imu0/sensor.yaml",
        ),
        _ => {
            return Err(bad_input(anyhow!(
                "{robot}/imu0/sensor.yaml: gyroscope_bias_init_sigma and \
                 accelerometer_bias_init_sigma go together (give both or neither)"
            )));
        }
    };
    (cfg.gyro_bias_sigma, cfg.accel_bias_sigma) = bias_init.0;
    Ok(RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
        noise: NoiseValues {
            corner_px: corner,
            depth_m: depth_noise,
            bias_init,
        },
    })
}

/// Reads one robot's sensors and runs its front-end over every frame.
pub fn load_robot(
    ds: &DatasetDir,
    robot: &str,
    opts: &RunOptions,
    tag_size: f64,
    observer: &dyn Observer,
) -> crate::Result<RobotData> {
    let RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
        noise,
    } = read_robot_sensors(ds, robot, opts.label_noise_px)?;
    let cam_frames = ds.read_camera_frames(robot).map_err(bad_input)?;
    let guided = opts.roi && opts.frontend == FrontendKind::Apriltag;
    let (
        FrontendOutput {
            per_frame,
            frontend_ms,
            skipped_frames,
        },
        images,
    ) = if guided {
        let images = cam_frames
            .iter()
            .map(|f| ds.image_path(robot, &f.filename).map_err(bad_input))
            .collect::<anyhow::Result<Vec<PathBuf>>>()?;
        let per_frame = cam_frames
            .iter()
            .map(|f| (f.timestamp.0, Vec::new()))
            .collect();
        (
            FrontendOutput {
                per_frame,
                frontend_ms: Vec::new(),
                skipped_frames: 0,
            },
            images,
        )
    } else {
        let f = run_frontend(
            ds,
            robot,
            opts.frontend,
            opts,
            &rig,
            tag_size,
            &cam_frames,
            observer,
        )?;
        observer.done(&format!("{robot}/detect"));
        (f, Vec::new())
    };
    let times = per_frame.iter().map(|(t, _)| *t).collect();
    Ok(RobotData {
        name: robot.to_owned(),
        rig,
        imu,
        depth,
        cfg,
        noise,
        per_frame,
        times,
        frontend_ms,
        skipped_frames,
        first_imu,
        images,
    })
}
