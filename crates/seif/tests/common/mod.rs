//! Shared fixtures: simulated robots turned into back-end inputs with oracle association.

#![allow(dead_code, clippy::unwrap_used)]

use nalgebra::{Matrix6, Vector2, Vector3, Vector6};
use nekton_geom::{MapKey, Pose};
use nekton_scenario::Scenario;
use nekton_scenario::rng::{StreamRng, gaussian};
use nekton_seif::backend::{MeasurementNoise, TagObservation};
use nekton_seif::imu::{ImuNoise, ImuReading};
use nekton_seif::measure::CameraRig;
use nekton_seif::stepper::{self, FrameInput, PipelineConfig, RunReport};
use nekton_seif::{Backend, Ekf, NavState, Seif, SeifConfig};
use nekton_sim::{RobotSim, Simulation};

pub const CORNER_SIGMA_PX: f64 = 0.5;
pub const PNP_SIGMA: f64 = 0.01;

pub fn scenario(name: &str, seed: u64) -> Scenario {
    let path = format!("{}/../../datasets/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut s = Scenario::load(std::path::Path::new(&path)).unwrap();
    s.seed = seed;
    s
}

pub struct Inputs {
    pub rig: CameraRig,
    pub imu: Vec<ImuReading>,
    pub depth: Vec<(u64, f64)>,
    pub frames: Vec<FrameInput>,
    pub cfg: PipelineConfig,
    /// T_W_M: the robot's map frame in the world (from its true start).
    pub world_from_map: Pose,
}

fn g6(rng: &mut StreamRng, s: f64) -> Vector6<f64> {
    Vector6::from_fn(|_, _| s * gaussian(rng))
}

pub fn inputs(s: &Scenario, sim: &Simulation, r: &RobotSim) -> Inputs {
    let rig = CameraRig {
        camera: sim.camera,
        body_from_camera: sim.body_from_camera,
    };
    let mut rng = s.rng(&format!("test.corners/{}", r.name));
    let frames = r
        .frames
        .iter()
        .map(|f| FrameInput {
            t_ns: f.t_ns,
            observations: f
                .labels
                .iter()
                .map(|l| {
                    let tag = &sim.tags[l.landmark as usize];
                    let truth =
                        (f.world_from_body * sim.body_from_camera).inverse() * tag.world_from_tag;
                    let corners = l.corners.map(|c| {
                        c + Vector2::new(gaussian(&mut rng), gaussian(&mut rng)) * CORNER_SIGMA_PX
                    });
                    TagObservation {
                        key: MapKey(l.landmark),
                        size_m: tag.size_m,
                        corners,
                        camera_from_tag: truth.retract(&g6(&mut rng, PNP_SIGMA)),
                        camera_from_tag_cov: Matrix6::identity() * PNP_SIGMA * PNP_SIGMA,
                    }
                })
                .collect(),
        })
        .collect();
    let imu = r
        .imu
        .iter()
        .map(|m| ImuReading {
            t_ns: m.t_ns,
            gyro: m.gyro,
            accel: m.accel,
        })
        .collect();
    let noise = MeasurementNoise {
        corner_px: CORNER_SIGMA_PX,
        depth_m: s.depth.noise_m,
    };
    let imu_noise = ImuNoise {
        gyro: s.imu.gyro_noise,
        accel: s.imu.accel_noise,
        gyro_walk: s.imu.gyro_walk,
        accel_walk: s.imu.accel_walk,
    };
    let start = r.trajectory.states[0].world_from_body;
    let fwd = start.rotation * Vector3::x();
    let yaw = fwd.y.atan2(fwd.x);
    let world_from_map = Pose::new(
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        Vector3::new(start.translation.x, start.translation.y, 0.0),
    );
    let mut cfg = PipelineConfig::new(noise, imu_noise);
    // The priors a consistent filter needs: the scenario's own initial-bias spread.
    cfg.gyro_bias_sigma = s.imu.gyro_bias_init;
    cfg.accel_bias_sigma = s.imu.accel_bias_init;
    Inputs {
        rig,
        imu,
        depth: r.depth.clone(),
        frames,
        cfg,
        world_from_map,
    }
}

pub fn initial(i: &Inputs) -> (NavState, nalgebra::DMatrix<f64>) {
    stepper::initial_state(&i.imu[0], i.depth.first().map(|d| d.1), &i.cfg)
}

pub fn run(backend: &mut dyn Backend, i: &Inputs) -> RunReport {
    stepper::run(
        backend,
        &i.rig,
        &i.imu,
        &i.depth,
        &i.frames,
        &i.cfg,
        &|_| {},
    )
}

pub fn ekf(i: &Inputs) -> Ekf {
    let (nav, p0) = initial(i);
    Ekf::new(nav, &p0)
}

pub fn seif(i: &Inputs, cfg: SeifConfig) -> Seif {
    let (nav, p0) = initial(i);
    Seif::new(cfg, nav, &p0)
}

/// Pose error [δp; δθ] of the estimate against the truth, both in the map frame.
pub fn pose_error(i: &Inputs, est: &Pose, truth_world: &Pose) -> Vector6<f64> {
    let truth = i.world_from_map.inverse() * *truth_world;
    nekton_geom::se3::pose_error(&truth, est)
}

/// Mean NEES over frames and position RMSE of a run.
pub fn score(i: &Inputs, r: &RobotSim, rep: &RunReport) -> (f64, f64) {
    let mut nees = 0.0;
    let mut sq = 0.0;
    for (out, f) in rep.frames.iter().zip(&r.frames) {
        let e = pose_error(i, &out.pose, &f.world_from_body);
        nees += (e.transpose() * out.covariance.try_inverse().unwrap() * e)[(0, 0)];
        sq += e.fixed_rows::<3>(0).norm_squared();
    }
    let n = rep.frames.len() as f64;
    (nees / n, (sq / n).sqrt())
}
