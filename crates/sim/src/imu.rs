//! IMU and depth sensor noise.
//!
//! Kalibr's discretisation of the continuous-time densities at the sample period Δt: white
//! noise σ_d = σ / √Δt, bias random walk b_{k+1} = b_k + σ_b √Δt · n. One random stream per axis
//! group and robot (`imu.gyro/<robot>`, `imu.accel/<robot>`, `imu.gyro_bias/<robot>`,
//! `imu.accel_bias/<robot>`, `imu.bias_init/<robot>`), so changing one density leaves the
//! other groups' samples unchanged.

use nalgebra::Vector3;
use nekton_scenario::Scenario;
use nekton_scenario::rng::{StreamRng, gaussian};

use crate::vehicle::{GRAVITY, Trajectory};

/// One IMU sample: the reading for the interval starting at `t_ns`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Timestamp, ns.
    pub t_ns: u64,
    /// Angular rate in B, rad/s (bias and noise included).
    pub gyro: Vector3<f64>,
    /// Specific force in B, m/s² (bias and noise included).
    pub accel: Vector3<f64>,
    /// True gyroscope bias at `t_ns`, rad/s.
    pub gyro_bias: Vector3<f64>,
    /// True accelerometer bias at `t_ns`, m/s².
    pub accel_bias: Vector3<f64>,
}

fn gaussian3(rng: &mut StreamRng) -> Vector3<f64> {
    Vector3::new(gaussian(rng), gaussian(rng), gaussian(rng))
}

/// The IMU samples of a trajectory for robot `name`, one per grid point.
pub fn imu_samples(scenario: &Scenario, name: &str, traj: &Trajectory) -> Vec<ImuSample> {
    let imu = &scenario.imu;
    let dt = traj.dt_ns as f64 * 1e-9;
    let mut init = scenario.rng(&format!("imu.bias_init/{name}"));
    let mut gyro_rng = scenario.rng(&format!("imu.gyro/{name}"));
    let mut accel_rng = scenario.rng(&format!("imu.accel/{name}"));
    let mut gyro_walk_rng = scenario.rng(&format!("imu.gyro_bias/{name}"));
    let mut accel_walk_rng = scenario.rng(&format!("imu.accel_bias/{name}"));
    let mut bg = gaussian3(&mut init) * imu.gyro_bias_init;
    let mut ba = gaussian3(&mut init) * imu.accel_bias_init;
    let (sg, sa) = (imu.gyro_noise / dt.sqrt(), imu.accel_noise / dt.sqrt());
    let (wg, wa) = (imu.gyro_walk * dt.sqrt(), imu.accel_walk * dt.sqrt());
    traj.states
        .iter()
        .zip(&traj.accel_world)
        .zip(&traj.omega_body)
        .enumerate()
        .map(|(k, ((state, a), w))| {
            let specific_force = state.world_from_body.rotation.inverse() * (a - GRAVITY);
            let sample = ImuSample {
                t_ns: k as u64 * traj.dt_ns,
                gyro: w + bg + gaussian3(&mut gyro_rng) * sg,
                accel: specific_force + ba + gaussian3(&mut accel_rng) * sa,
                gyro_bias: bg,
                accel_bias: ba,
            };
            bg += gaussian3(&mut gyro_walk_rng) * wg;
            ba += gaussian3(&mut accel_walk_rng) * wa;
            sample
        })
        .collect()
}

/// Depth readings (positive down, metres) at `depth.rate_hz` for robot `name`.
pub fn depth_samples(scenario: &Scenario, name: &str, traj: &Trajectory) -> Vec<(u64, f64)> {
    let mut rng = scenario.rng(&format!("depth/{name}"));
    crate::sample_times(scenario.depth.rate_hz, scenario.duration_s)
        .map(|t| {
            let z = traj.state_at(t).world_from_body.translation.z;
            (t, -z + scenario.depth.noise_m * gaussian(&mut rng))
        })
        .collect()
}
