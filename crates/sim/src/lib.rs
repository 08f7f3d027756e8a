//! The simulated world of a Nekton dataset: everything except the camera images.
//!
//! [`simulate`] turns a validated scenario into the seabed ([`terrain`]), the tags lying on it
//! ([`tags`]), each robot's trajectory from a discrete AUV model with line-of-sight guidance,
//! bounded accelerations, roll/pitch oscillation and a water current ([`vehicle`]), optionally
//! coupled through the acoustic network as in Dong & Luo eq. (2) (`formation.enabled`), the
//! IMU and depth readings ([`imu`]), the acoustic links A(t), D(t) ([`links`]), and the
//! geometric visibility labels of each camera frame ([`labels`]). Everything is a function of
//! the scenario and its seed: each noise source draws from its own named stream, and parallel
//! work (labels) is collected in frame order, so results do not depend on the thread count.

pub mod imu;
pub mod labels;
pub mod links;
pub mod tags;
pub mod terrain;
pub mod vehicle;

use nalgebra::{Vector2, Vector3};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{Pose, body_from_camera_down};
use nekton_scenario::Scenario;
use rayon::prelude::*;

pub use imu::ImuSample;
pub use labels::{Label, Labeller};
pub use links::LinkSample;
pub use tags::Tag;
pub use terrain::Terrain;
pub use vehicle::{State, Trajectory};

/// Why a scenario cannot be simulated (beyond what scenario validation catches).
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The scenario asks for something the world cannot hold; names the field.
    #[error("{0}")]
    Scenario(String),
}

/// `ns` rounded to whole nanoseconds. The scenario's durations and rates are validated to
/// finite ranges far below 2^64 ns (584 years); past them the float-to-int cast saturates.
// In range, above: rounding, not truncation, is what happens.
#[allow(clippy::cast_possible_truncation)]
fn whole_ns(ns: f64) -> u64 {
    ns.round() as u64
}

/// Period of a sensor at `rate_hz`, in whole nanoseconds.
pub fn period_ns(rate_hz: f64) -> u64 {
    whole_ns(1e9 / rate_hz)
}

/// Sample times 0, T, 2T, … ≤ duration of a sensor at `rate_hz`, ns.
pub fn sample_times(rate_hz: f64, duration_s: f64) -> impl Iterator<Item = u64> {
    let period = period_ns(rate_hz).max(1);
    let end = whole_ns(duration_s * 1e9);
    (0..=end / period).map(move |k| k * period)
}

/// One camera frame of one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Timestamp, ns.
    pub t_ns: u64,
    /// T_W_B at `t_ns`.
    pub world_from_body: Pose,
    /// The tags it sees.
    pub labels: Vec<Label>,
}

/// Everything simulated for one robot.
#[derive(Debug, Clone)]
pub struct RobotSim {
    /// The robot's name.
    pub name: String,
    /// Its exact trajectory on the IMU grid.
    pub trajectory: Trajectory,
    /// IMU readings, one per grid point.
    pub imu: Vec<ImuSample>,
    /// Depth readings (t_ns, depth positive down).
    pub depth: Vec<(u64, f64)>,
    /// Camera frames with their true poses and labels.
    pub frames: Vec<Frame>,
}

/// The whole simulated world.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// The seabed.
    pub terrain: Terrain,
    /// The tags.
    pub tags: Vec<Tag>,
    /// The camera model (every robot has the same).
    pub camera: PinholeRadtan,
    /// T_B_C of the downward camera.
    pub body_from_camera: Pose,
    /// Per robot, in scenario order.
    pub robots: Vec<RobotSim>,
    /// Every link slot, in (time, from, to) order.
    pub links: Vec<LinkSample>,
}

/// The camera model of a scenario.
pub fn camera_model(s: &Scenario) -> PinholeRadtan {
    let c = &s.camera;
    PinholeRadtan::from_hfov(c.width, c.height, c.hfov_deg, c.distortion)
}

fn check_above_seabed(s: &Scenario, terrain: &Terrain) -> Result<(), SimError> {
    for (k, r) in s.robots.iter().enumerate() {
        let [x, y, z, _] = r.start;
        let floor = terrain.height(x, y);
        if z <= floor {
            return Err(SimError::Scenario(format!(
                "robot[{k}].start z = {z}: below the seabed (z = {floor:.3} there)"
            )));
        }
        for (i, w) in r.waypoints.iter().flatten().enumerate() {
            let floor = terrain.height(w[0], w[1]);
            if w[2] <= floor {
                return Err(SimError::Scenario(format!(
                    "robot[{k}].waypoints[{i}] z = {}: below the seabed (z = {floor:.3} there)",
                    w[2]
                )));
            }
        }
    }
    Ok(())
}

/// Simulates `scenario` (already validated). `progress` is called with the fraction done.
pub fn simulate(
    scenario: &Scenario,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<Simulation, SimError> {
    let terrain = Terrain::new(scenario);
    check_above_seabed(scenario, &terrain)?;
    let tags = tags::layout(scenario, &terrain)?;
    let (trajectories, links) = fly(scenario, &terrain, progress);
    let camera = camera_model(scenario);
    let c = &scenario.camera;
    let body_from_camera = body_from_camera_down(Vector3::from(c.offset_m));
    let labeller = Labeller::new(&camera, &tags, &terrain);
    let robots = scenario
        .robots
        .iter()
        .zip(trajectories)
        .map(|(r, trajectory)| {
            let frames: Vec<Frame> = sample_times(c.rate_hz, scenario.duration_s)
                .collect::<Vec<_>>()
                .into_par_iter()
                .map(|t_ns| {
                    let world_from_body = trajectory.state_at(t_ns).world_from_body;
                    let world_from_camera = world_from_body * body_from_camera;
                    let labels = labeller.frame(&world_from_camera, c.min_visible_fraction);
                    Frame {
                        t_ns,
                        world_from_body,
                        labels,
                    }
                })
                .collect();
            RobotSim {
                name: r.name.clone(),
                imu: imu::imu_samples(scenario, &r.name, &trajectory),
                depth: imu::depth_samples(scenario, &r.name, &trajectory),
                trajectory,
                frames,
            }
        })
        .collect();
    progress(1.0);
    Ok(Simulation {
        terrain,
        tags,
        camera,
        body_from_camera,
        robots,
        links,
    })
}

/// Flies every robot in lockstep on the IMU grid, drawing the acoustic links at each comm slot
/// from the vehicles' exact positions at the slot time; with `formation.enabled`, the latest
/// slot's A·D couples the velocity commands.
fn fly(
    s: &Scenario,
    terrain: &Terrain,
    progress: &(dyn Fn(f64) + Sync),
) -> (Vec<Trajectory>, Vec<LinkSample>) {
    let dt_ns = period_ns(s.imu.rate_hz);
    let dt = dt_ns as f64 * 1e-9;
    let n = whole_ns(s.duration_s * 1e9) / dt_ns;
    let slot_ns = whole_ns(s.comm.slot_s * 1e9).max(1);
    let end_ns = whole_ns(s.duration_s * 1e9);
    let current = vehicle::Current::new(s);
    let m = s.robots.len();
    let mut vehicles: Vec<vehicle::Vehicle> = s
        .robots
        .iter()
        .map(|r| vehicle::Vehicle::new(s, r))
        .collect();
    let mut trajs: Vec<Trajectory> = s
        .robots
        .iter()
        .zip(&vehicles)
        .map(|(r, v)| Trajectory {
            dt_ns,
            states: vec![State {
                world_from_body: Pose::new(
                    v.initial_attitude(),
                    Vector3::new(r.start[0], r.start[1], r.start[2]),
                ),
                velocity: v.initial_velocity(&current),
            }],
            accel_world: Vec::new(),
            omega_body: Vec::new(),
        })
        .collect();
    let offsets: Vec<Vector2<f64>> = s
        .robots
        .iter()
        .map(|r| {
            let o = r.formation_offset_m.unwrap_or([0.0; 3]);
            Vector2::new(o[0], o[1])
        })
        .collect();
    let mut link_rng = s.rng("comm.links");
    let mut links = Vec::new();
    let mut next_slot = 0u64;
    // coupling[k][j] = A_kj D_kj: what robot k heard from robot j in the latest slot.
    let mut coupling = vec![vec![0.0; m]; m];
    for k in 0..=n {
        let t_ns = k * dt_ns;
        while m > 1 && next_slot * slot_ns <= t_ns && next_slot * slot_ns <= end_ns {
            let ts = next_slot * slot_ns;
            let positions: Vec<Vector3<f64>> = trajs
                .iter()
                .map(|tr| tr.state_at(ts).world_from_body.translation)
                .collect();
            let slot = links::slot(s, &mut link_rng, ts, &positions);
            for row in &mut coupling {
                row.fill(0.0);
            }
            for l in &slot {
                if l.delivered {
                    coupling[l.to][l.from] = l.strength;
                }
            }
            links.extend(slot);
            next_slot += 1;
        }
        let positions: Vec<Vector2<f64>> = trajs
            .iter()
            .map(|tr| {
                tr.states[tr.states.len() - 1]
                    .world_from_body
                    .translation
                    .xy()
            })
            .collect();
        for (r, (veh, tr)) in vehicles.iter_mut().zip(trajs.iter_mut()).enumerate() {
            let mut pull = Vector2::zeros();
            if s.formation.enabled {
                for j in 0..m {
                    if j != r && coupling[r][j] > 0.0 {
                        let want = offsets[j] - offsets[r];
                        pull += coupling[r][j] * (positions[j] - positions[r] - want);
                    }
                }
                pull *= s.formation.gain;
            }
            let state = tr.states[tr.states.len() - 1];
            let step = veh.step(&state, t_ns as f64 * 1e-9, dt, pull, terrain, &current);
            tr.accel_world.push(step.accel_world);
            tr.omega_body.push(step.omega_body);
            if k < n {
                tr.states.push(step.next);
            }
        }
        if k % 1000 == 0 {
            progress(0.8 * k as f64 / n.max(1) as f64);
        }
    }
    (trajs, links)
}

#[cfg(test)]
mod tests;
