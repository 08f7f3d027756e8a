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
use nekton_seif::pipeline::PipelineConfig;

use crate::detection::*;
use crate::error::bad_input;
use crate::observer::Observer;
use crate::options::*;

/// The dataset's own scenario.toml, if it has a readable one (tag size, sensor priors).
pub fn dataset_scenario(ds: &DatasetDir) -> Option<Scenario> {
    ds.read_scenario_toml()
        .ok()
        .and_then(|t| Scenario::from_toml_str(&t).ok())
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
    /// The filter settings from its sensor files and the scenario's priors.
    pub cfg: PipelineConfig,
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
/// files and the scenario's priors.
pub struct RobotSensors {
    /// The camera.
    pub rig: CameraRig,
    /// IMU readings, in time order.
    pub imu: Vec<ImuReading>,
    /// Depth readings: (timestamp ns, depth m).
    pub depth: Vec<(u64, f64)>,
    /// The filter settings.
    pub cfg: PipelineConfig,
    /// The first IMU reading.
    pub first_imu: ImuReading,
}

/// Reads [`RobotSensors`]; `corner_noise_px` is the corner noise the filter assumes.
pub fn robot_sensors(
    ds: &DatasetDir,
    robot: &str,
    corner_noise_px: f64,
    scenario: Option<&Scenario>,
) -> crate::Result<RobotSensors> {
    Ok(read_robot_sensors(ds, robot, corner_noise_px, scenario)?)
}

fn read_robot_sensors(
    ds: &DatasetDir,
    robot: &str,
    corner_noise_px: f64,
    scenario: Option<&Scenario>,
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
    let depth_noise = scenario.map_or(0.05, |s| s.depth.noise_m.max(1e-3));
    let noise = MeasurementNoise {
        corner_px: corner_noise_px.max(0.1),
        depth_m: depth_noise,
    };
    let imu_noise = ImuNoise {
        gyro: imu_sensor.gyroscope_noise_density,
        accel: imu_sensor.accelerometer_noise_density,
        gyro_walk: imu_sensor.gyroscope_random_walk,
        accel_walk: imu_sensor.accelerometer_random_walk,
    };
    let mut cfg = PipelineConfig::new(noise, imu_noise);
    if let Some(s) = scenario {
        cfg.gyro_bias_sigma = s.imu.gyro_bias_init.max(1e-5);
        cfg.accel_bias_sigma = s.imu.accel_bias_init.max(1e-4);
    }
    Ok(RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
    })
}

/// Reads one robot's sensors and runs its front-end over every frame.
pub fn load_robot(
    ds: &DatasetDir,
    robot: &str,
    opts: &RunOptions,
    tag_size: f64,
    scenario: Option<&Scenario>,
    observer: &dyn Observer,
) -> crate::Result<RobotData> {
    let RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
    } = read_robot_sensors(ds, robot, opts.label_noise_px, scenario)?;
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
        per_frame,
        times,
        frontend_ms,
        skipped_frames,
        first_imu,
        images,
    })
}
