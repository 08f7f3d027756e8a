//! AUV motion: path geometry, line-of-sight guidance and a discrete vehicle model.
//!
//! The vehicle is non-holonomic: it moves along its heading at surge speed `u`, plus the water
//! current, with heave `w`. Heading, speed and depth are driven by rate- and
//! acceleration-bounded controllers towards the guidance commands; roll and pitch oscillate
//! slowly (wave and trim motion).
//!
//! **Why the IMU is exact.** The model is integrated on the IMU grid t_k = k·dt with, over each
//! interval [t_k, t_k+1), a constant world acceleration `a_k` and a constant body angular rate
//! `ω_k`: v(t) = v_k + a_k τ, p(t) = p_k + v_k τ + a_k τ²/2, R(t) = R_k exp(ω_k τ). The IMU
//! sample at t_k is (ω_k, R_kᵀ(a_k − g)), so the usual forward integration of IMU samples
//! reproduces the trajectory exactly (to rounding), and every pose in between is known in
//! closed form ([`Trajectory::state_at`]).

use nalgebra::{Rotation3, UnitQuaternion, Vector2, Vector3};
use nekton_geom::{Pose, so3};
use nekton_scenario::{PathKind, Robot, Scenario};

use crate::terrain::Terrain;

/// Gravity in W, m/s² (z up).
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Line-of-sight lookahead distance, metres.
const LOOKAHEAD_M: f64 = 1.5;
/// Heading controller gain, 1/s.
const HEADING_GAIN: f64 = 0.8;
/// Largest yaw rate, rad/s (15°/s).
const MAX_YAW_RATE: f64 = 0.2618;
/// Largest yaw acceleration, rad/s² (10°/s²).
const MAX_YAW_ACCEL: f64 = 0.1745;
/// Surge speed controller gain, 1/s.
const SPEED_GAIN: f64 = 0.5;
/// Largest surge acceleration, m/s².
const MAX_SURGE_ACCEL: f64 = 0.05;
/// Largest commanded speed as a multiple of the cruise speed (formation catch-up).
const MAX_SPEED_FACTOR: f64 = 2.0;
/// Depth controller natural frequency (rad/s) and damping.
const DEPTH_OMEGA: f64 = 0.4;
const DEPTH_ZETA: f64 = 1.0;
/// Largest heave acceleration, m/s².
const MAX_HEAVE_ACCEL: f64 = 0.05;
/// Half-width of the footprint over which the seabed is averaged for altitude keeping, metres
/// (the altimeter sees an area, not a point, and the vehicle does not follow sand ripples).
const ALTIMETER_FOOTPRINT_M: f64 = 1.0;
/// Roll and pitch oscillation periods, seconds.
const ROLL_PERIOD_S: f64 = 6.3;
const PITCH_PERIOD_S: f64 = 8.1;
/// Period of the slow wander of the current's direction, seconds, and its amplitude, rad.
const CURRENT_WANDER_PERIOD_S: f64 = 300.0;
const CURRENT_WANDER_RAD: f64 = 0.5;
/// Segments of the polygon that stands for a circle path.
const CIRCLE_SEGMENTS: usize = 72;

/// A path as a closed cycle of points the vehicle visits in turn, with the depth to fly.
#[derive(Debug, Clone)]
pub struct Path {
    points: Vec<Vector2<f64>>,
    /// World z at each point (waypoint paths), or `None` to keep the altitude.
    z: Option<Vec<f64>>,
    altitude_m: f64,
}

impl Path {
    /// The path `robot` flies, built from its start pose.
    pub fn of(robot: &Robot) -> Self {
        let [x, y, z, yaw_deg] = robot.start;
        let (c, s) = (yaw_deg.to_radians().cos(), yaw_deg.to_radians().sin());
        let at = |fwd: f64, left: f64| Vector2::new(x + fwd * c - left * s, y + fwd * s + left * c);
        let (points, zs) = match robot.path {
            PathKind::Lawnmower => {
                let mut fwd: Vec<Vector2<f64>> = Vec::new();
                for lane in 0..robot.lanes {
                    let left = robot.lane_spacing_m * f64::from(lane);
                    let (a, b) = if lane % 2 == 0 {
                        (0.0, robot.lane_length_m)
                    } else {
                        (robot.lane_length_m, 0.0)
                    };
                    fwd.push(at(a, left));
                    fwd.push(at(b, left));
                }
                // Fly the lanes, then back along them: a ping-pong cycle.
                let back: Vec<Vector2<f64>> = fwd
                    .iter()
                    .rev()
                    .skip(1)
                    .take(fwd.len().saturating_sub(2))
                    .copied()
                    .collect();
                fwd.extend(back);
                (fwd, None)
            }
            PathKind::Circle => {
                let centre = at(0.0, robot.radius_m);
                let start_angle = (y - centre.y).atan2(x - centre.x);
                let pts = (0..CIRCLE_SEGMENTS)
                    .map(|i| {
                        let a =
                            start_angle + std::f64::consts::TAU * i as f64 / CIRCLE_SEGMENTS as f64;
                        centre + robot.radius_m * Vector2::new(a.cos(), a.sin())
                    })
                    .collect();
                (pts, None)
            }
            PathKind::Waypoints => {
                let wps = robot.waypoints.clone().unwrap_or_default();
                let mut pts = vec![Vector2::new(x, y)];
                let mut zs = vec![z];
                for w in wps {
                    pts.push(Vector2::new(w[0], w[1]));
                    zs.push(w[2]);
                }
                (pts, Some(zs))
            }
        };
        Self {
            points,
            z: zs,
            altitude_m: robot.altitude_m,
        }
    }

    fn len(&self) -> usize {
        self.points.len()
    }

    fn segment(&self, i: usize) -> (Vector2<f64>, Vector2<f64>) {
        (
            self.points[i % self.len()],
            self.points[(i + 1) % self.len()],
        )
    }
}

/// Where a vehicle is on its path, and the guidance it gets there.
#[derive(Debug, Clone)]
struct Guidance {
    segment: usize,
}

impl Guidance {
    /// Commanded horizontal velocity direction (unit) and desired z.
    fn command(&mut self, path: &Path, p: Vector2<f64>, terrain: &Terrain) -> (Vector2<f64>, f64) {
        if path.len() < 2 {
            // A single point: hold station over it.
            let to = path.points[0] - p;
            let dir = if to.norm() > 1e-9 {
                to.normalize()
            } else {
                Vector2::x()
            };
            return (dir, self.depth(path, 0, 0.0, p, terrain));
        }
        // Advance past segments whose end we have passed; bounded by one lap.
        for _ in 0..path.len() {
            let (a, b) = path.segment(self.segment);
            let d = b - a;
            let len = d.norm();
            // Switch when past the segment's end or within the lookahead of it: the vehicle
            // then turns onto the next leg early instead of overshooting and circling back.
            if len < 1e-9 || (p - a).dot(&d) / len >= len || (b - p).norm() < LOOKAHEAD_M {
                self.segment = (self.segment + 1) % path.len();
            } else {
                break;
            }
        }
        let (a, b) = path.segment(self.segment);
        let d = b - a;
        let len = d.norm().max(1e-9);
        let along = ((p - a).dot(&d) / len).clamp(0.0, len);
        let ahead = along + LOOKAHEAD_M;
        let target = if ahead <= len {
            a + d * (ahead / len)
        } else {
            let (na, nb) = path.segment(self.segment + 1);
            let nd = nb - na;
            let nlen = nd.norm().max(1e-9);
            na + nd * ((ahead - len).min(nlen) / nlen)
        };
        let to = target - p;
        let dir = if to.norm() > 1e-9 {
            to.normalize()
        } else {
            d / len
        };
        (dir, self.depth(path, self.segment, along / len, p, terrain))
    }

    fn depth(&self, path: &Path, seg: usize, frac: f64, p: Vector2<f64>, terrain: &Terrain) -> f64 {
        match &path.z {
            Some(z) => {
                let n = z.len();
                z[seg % n] + (z[(seg + 1) % n] - z[seg % n]) * frac
            }
            None => {
                let f = ALTIMETER_FOOTPRINT_M;
                let offsets = [(0.0, 0.0), (f, 0.0), (-f, 0.0), (0.0, f), (0.0, -f)];
                let mean = offsets
                    .iter()
                    .map(|(dx, dy)| terrain.height(p.x + dx, p.y + dy))
                    .sum::<f64>()
                    / offsets.len() as f64;
                mean + path.altitude_m
            }
        }
    }
}

/// The water current, the same for every vehicle: a seeded direction that wanders slowly.
#[derive(Debug, Clone)]
pub struct Current {
    speed: f64,
    angle0: f64,
    phase: f64,
}

impl Current {
    /// The current of `scenario`, from its `disturbance.current` stream.
    pub fn new(scenario: &Scenario) -> Self {
        let mut rng = scenario.rng("disturbance.current");
        let u = |r: &mut nekton_scenario::rng::StreamRng| {
            use rand::Rng;
            r.random::<f64>() * std::f64::consts::TAU
        };
        Self {
            speed: scenario.disturbance.current_mps,
            angle0: u(&mut rng),
            phase: u(&mut rng),
        }
    }

    /// Current velocity in W at time `t` seconds.
    pub fn at(&self, t: f64) -> Vector3<f64> {
        let a = self.angle0
            + CURRENT_WANDER_RAD
                * (std::f64::consts::TAU * t / CURRENT_WANDER_PERIOD_S + self.phase).sin();
        Vector3::new(self.speed * a.cos(), self.speed * a.sin(), 0.0)
    }
}

/// One vehicle's controller and actuator state.
#[derive(Debug, Clone)]
pub struct Vehicle {
    path: Path,
    guidance: Guidance,
    cruise: f64,
    yaw: f64,
    yaw_rate: f64,
    surge: f64,
    heave: f64,
    roll_amp: f64,
    roll_phase: f64,
    pitch_phase: f64,
}

/// Wraps an angle to (−π, π].
fn wrap(a: f64) -> f64 {
    let t = a.rem_euclid(std::f64::consts::TAU);
    if t > std::f64::consts::PI {
        t - std::f64::consts::TAU
    } else {
        t
    }
}

impl Vehicle {
    /// A vehicle at `robot`'s start, already at cruise speed along its start heading.
    pub fn new(scenario: &Scenario, robot: &Robot) -> Self {
        use rand::Rng;
        let mut rng = scenario.rng(&format!("vehicle.attitude/{}", robot.name));
        Self {
            path: Path::of(robot),
            guidance: Guidance { segment: 0 },
            cruise: robot.speed_mps,
            yaw: robot.start[3].to_radians(),
            yaw_rate: 0.0,
            surge: robot.speed_mps,
            heave: 0.0,
            roll_amp: scenario.disturbance.roll_pitch_deg.to_radians(),
            roll_phase: rng.random::<f64>() * std::f64::consts::TAU,
            pitch_phase: rng.random::<f64>() * std::f64::consts::TAU,
        }
    }

    /// Attitude at time `t` seconds for the current yaw.
    fn attitude(&self, t: f64) -> UnitQuaternion<f64> {
        let tau = std::f64::consts::TAU;
        let roll = self.roll_amp * (tau * t / ROLL_PERIOD_S + self.roll_phase).sin();
        let pitch = 0.7 * self.roll_amp * (tau * t / PITCH_PERIOD_S + self.pitch_phase).sin();
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(roll, pitch, self.yaw))
    }

    /// The initial attitude (t = 0).
    pub fn initial_attitude(&self) -> UnitQuaternion<f64> {
        self.attitude(0.0)
    }

    /// Velocity in W for the current actuator state, current included.
    fn velocity(&self, current: Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            self.surge * self.yaw.cos(),
            self.surge * self.yaw.sin(),
            self.heave,
        ) + current
    }

    /// The initial velocity in W.
    pub fn initial_velocity(&self, current: &Current) -> Vector3<f64> {
        self.velocity(current.at(0.0))
    }

    /// Advances the controllers by `dt` from `state` at time `t`; `coupling` is the formation
    /// velocity term (horizontal, m/s). Returns the state at t + dt and the constant world
    /// acceleration and body rate over the step.
    pub fn step(
        &mut self,
        state: &State,
        t: f64,
        dt: f64,
        coupling: Vector2<f64>,
        terrain: &Terrain,
        current: &Current,
    ) -> Step {
        let p = state.world_from_body.translation;
        let (dir, z_des) = self.guidance.command(&self.path, p.xy(), terrain);
        let command = dir * self.cruise + coupling;
        let speed_des = command.norm().min(MAX_SPEED_FACTOR * self.cruise);
        let yaw_des = if command.norm() > 1e-9 {
            command.y.atan2(command.x)
        } else {
            self.yaw
        };

        let rate_des = (HEADING_GAIN * wrap(yaw_des - self.yaw)).clamp(-MAX_YAW_RATE, MAX_YAW_RATE);
        self.yaw_rate += (rate_des - self.yaw_rate).clamp(-MAX_YAW_ACCEL * dt, MAX_YAW_ACCEL * dt);
        self.yaw = wrap(self.yaw + self.yaw_rate * dt);
        self.surge +=
            (SPEED_GAIN * (speed_des - self.surge)).clamp(-MAX_SURGE_ACCEL, MAX_SURGE_ACCEL) * dt;
        let heave_accel = (DEPTH_OMEGA * DEPTH_OMEGA * (z_des - p.z)
            - 2.0 * DEPTH_ZETA * DEPTH_OMEGA * self.heave)
            .clamp(-MAX_HEAVE_ACCEL, MAX_HEAVE_ACCEL);
        self.heave += heave_accel * dt;

        let v_next = self.velocity(current.at(t + dt));
        let accel = (v_next - state.velocity) / dt;
        let r_next_des = self.attitude(t + dt);
        let omega = so3::log(&(state.world_from_body.rotation.inverse() * r_next_des)) / dt;
        let rotation = state.world_from_body.rotation * so3::exp(&(omega * dt));
        let translation = p + state.velocity * dt + accel * (0.5 * dt * dt);
        Step {
            next: State {
                world_from_body: Pose::new(rotation, translation),
                velocity: v_next,
            },
            accel_world: accel,
            omega_body: omega,
        }
    }
}

/// Pose and velocity at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// T_W_B.
    pub world_from_body: Pose,
    /// Velocity of B in W, m/s.
    pub velocity: Vector3<f64>,
}

/// One integration step: the state it ends in and the constant inputs over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The state at the end of the step.
    pub next: State,
    /// World acceleration over the step, m/s².
    pub accel_world: Vector3<f64>,
    /// Body angular rate over the step, rad/s.
    pub omega_body: Vector3<f64>,
}

/// A trajectory on the IMU grid with its piecewise-constant inputs.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Grid period, nanoseconds.
    pub dt_ns: u64,
    /// State at t_k = k·dt_ns, k = 0..=n.
    pub states: Vec<State>,
    /// World acceleration over [t_k, t_k+1), k = 0..=n (the last one extends past the end).
    pub accel_world: Vec<Vector3<f64>>,
    /// Body angular rate over [t_k, t_k+1).
    pub omega_body: Vec<Vector3<f64>>,
}

impl Trajectory {
    /// The exact state at `t_ns` (clamped to the simulated span).
    pub fn state_at(&self, t_ns: u64) -> State {
        let last = self.states.len().saturating_sub(1);
        let k = usize::try_from(t_ns / self.dt_ns.max(1))
            .unwrap_or(usize::MAX)
            .min(last);
        let tau = (t_ns.saturating_sub(k as u64 * self.dt_ns)) as f64 * 1e-9;
        let s = &self.states[k];
        if tau == 0.0 || k >= self.accel_world.len() {
            return *s;
        }
        let (a, w) = (self.accel_world[k], self.omega_body[k]);
        let p = s.world_from_body.translation + s.velocity * tau + a * (0.5 * tau * tau);
        let r = s.world_from_body.rotation * so3::exp(&(w * tau));
        State {
            world_from_body: Pose::new(r, p),
            velocity: s.velocity + a * tau,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_angles_in_range() {
        for a in [-10.0, -3.2, 0.0, 3.2, 10.0] {
            let w = wrap(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
    }

    #[test]
    fn lawnmower_is_a_ping_pong_cycle() {
        let robot: Robot = toml_robot(
            "path = \"lawnmower\"\nlanes = 3\nlane_length_m = 10.0\nlane_spacing_m = 2.0",
        );
        let p = Path::of(&robot);
        let pts: Vec<(f64, f64)> = p
            .points
            .iter()
            .map(|v| (v.x.round(), v.y.round()))
            .collect();
        assert_eq!(
            pts,
            [
                (0., 0.),
                (10., 0.),
                (10., 2.),
                (0., 2.),
                (0., 4.),
                (10., 4.),
                (0., 4.),
                (0., 2.),
                (10., 2.),
                (10., 0.)
            ]
        );
    }

    fn toml_robot(extra: &str) -> Robot {
        let s = Scenario::from_toml_str(&format!(
            "[[robot]]\nname = \"a\"\nstart = [0.0, 0.0, -5.0, 0.0]\n{extra}\n"
        ))
        .unwrap();
        s.robots[0].clone()
    }
}
