//! Drives an estimator through one robot's data in time order: propagation by its motion model
//! ([`MotionModel`]: the IMU, wheel odometry) to each event, depth updates, sensor frames
//! ([`Sensor`]: camera frames with their associated tag observations, range–bearing readings).

use std::time::Instant;

use nalgebra::{DMatrix, Matrix6, UnitQuaternion, Vector3};
use nekton_geom::Pose;

use crate::backend::{Backend, MeasurementNoise, TagObservation};
use crate::imu::{ImuNoise, ImuReading, Motion};
use crate::measure::CameraRig;
use crate::model::{LandmarkMeasurement, MotionModel, RangeBearing, RangeBearingNoise};
use crate::state::{NavState, ROBOT_DIM, idx};

/// Observations of one camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameInput {
    /// Timestamp, ns.
    pub t_ns: u64,
    /// Associated tag detections.
    pub observations: Vec<TagObservation>,
}

/// Pipeline settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    /// Measurement noise.
    pub noise: MeasurementNoise,
    /// IMU noise densities.
    pub imu: ImuNoise,
    /// An IMU interval longer than this many nominal periods is a gap.
    pub gap_factor: f64,
    /// Process-noise multiplier while bridging a gap.
    pub gap_inflation: f64,
    /// Prior standard deviation of the initial velocity, m/s.
    pub velocity_sigma: f64,
    /// Prior standard deviation of the initial gyro bias, rad/s.
    pub gyro_bias_sigma: f64,
    /// Prior standard deviation of the initial accelerometer bias, m/s².
    pub accel_bias_sigma: f64,
    /// Prior standard deviation of the initial roll and pitch (from the accelerometer), rad.
    pub tilt_sigma: f64,
}

impl PipelineConfig {
    /// Defaults for the given sensor noise.
    pub fn new(noise: MeasurementNoise, imu: ImuNoise) -> Self {
        Self {
            noise,
            imu,
            gap_factor: 2.5,
            gap_inflation: 10.0,
            velocity_sigma: 1.0,
            gyro_bias_sigma: 2e-3,
            accel_bias_sigma: 5e-2,
            tilt_sigma: 0.01,
        }
    }
}

/// Gauge of the map frame: the start fixes x, y and yaw (docs/seif.md, "Map frame").
const GAUGE_SIGMA: f64 = 1e-3;

/// The estimate after one camera frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameOutput {
    /// Timestamp, ns.
    pub t_ns: u64,
    /// T_MB.
    pub pose: Pose,
    /// Covariance of `[δp, δθ]` (NaN where the stepper was told not to compute it:
    /// [`Stepper::without_pose_covariance`]).
    pub covariance: Matrix6<f64>,
    /// Wall time of the frame's `observe` callback (association, and detection where the
    /// caller detects inside it), ms. Wall times are not part of any result file that must be
    /// deterministic.
    pub observe_ms: f64,
    /// Wall time of the filter's own work for the frame, ms: the motion and depth updates since
    /// the previous frame, the tag update, and the pose covariance written with the frame.
    pub backend_ms: f64,
    /// Landmarks in the filter's map after the frame.
    pub landmarks: usize,
    /// Of those, the ones linked to the robot ([`Backend::active_count`]).
    pub active: usize,
}

/// What a run produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunReport {
    /// One entry per camera frame processed (every frame, unless the run stopped early).
    pub frames: Vec<FrameOutput>,
    /// IMU gaps bridged with inflated process noise: (start ns, length ns).
    pub imu_gaps: Vec<(u64, u64)>,
    /// The camera frames the data had (`frames.len()` of them were processed).
    pub frames_total: usize,
    /// Whether the stepper stopped with frames left, at its deadline or frame limit
    /// ([`Stepper::set_deadline`], [`Stepper::set_frame_limit`]).
    pub stopped_early: bool,
}

/// Initial state and covariance from the first IMU reading (tilt) and depth (z).
pub fn initial_state(
    first: &ImuReading,
    depth_m: Option<f64>,
    cfg: &PipelineConfig,
) -> (NavState, DMatrix<f64>) {
    let f = first.accel;
    let roll = f.y.atan2(f.z);
    let pitch = (-f.x).atan2(f.y.hypot(f.z));
    let nav = NavState {
        p: Vector3::new(0.0, 0.0, -depth_m.unwrap_or(0.0)),
        v: Vector3::zeros(),
        q: UnitQuaternion::from_euler_angles(roll, pitch, 0.0),
        bg: Vector3::zeros(),
        ba: Vector3::zeros(),
    };
    let mut p0 = DMatrix::zeros(ROBOT_DIM, ROBOT_DIM);
    let z_sigma = if depth_m.is_some() {
        cfg.noise.depth_m
    } else {
        10.0
    };
    let diag = [
        (idx::P, GAUGE_SIGMA),
        (idx::P + 1, GAUGE_SIGMA),
        (idx::P + 2, z_sigma),
        (idx::V, cfg.velocity_sigma),
        (idx::V + 1, cfg.velocity_sigma),
        (idx::V + 2, cfg.velocity_sigma),
        (idx::TH, cfg.tilt_sigma),
        (idx::TH + 1, cfg.tilt_sigma),
        (idx::TH + 2, GAUGE_SIGMA),
    ];
    for (i, s) in diag {
        p0[(i, i)] = s * s;
    }
    for k in 0..3 {
        p0[(idx::BG + k, idx::BG + k)] = cfg.gyro_bias_sigma.powi(2);
        p0[(idx::BA + k, idx::BA + k)] = cfg.accel_bias_sigma.powi(2);
    }
    (nav, p0)
}

/// A frame's observation callback: `observe(i, backend)` once the filter is at frame `i`.
pub type Observe<'a, O> = dyn FnMut(usize, &mut dyn Backend) -> Vec<O> + 'a;

/// Motion integration state between events.
struct Propagator<'a, M: MotionModel> {
    model: M,
    readings: &'a [M::Reading],
    nominal_ns: u64,
    k: usize,
    t_ns: u64,
}

impl<M: MotionModel> Propagator<'_, M> {
    /// Integrates from the current time to `t_ns`.
    fn to(
        &mut self,
        nav: &mut NavState,
        t_ns: u64,
        cfg: &PipelineConfig,
        gaps: &mut Vec<(u64, u64)>,
    ) -> Motion {
        let mut motion = Motion::identity();
        let time = |r: &M::Reading| M::time_ns(r);
        while self.t_ns < t_ns {
            while self.k + 1 < self.readings.len() && time(&self.readings[self.k + 1]) <= self.t_ns
            {
                self.k += 1;
            }
            let reading = self.readings[self.k];
            let start = time(&reading);
            let next = self.readings.get(self.k + 1).map_or(u64::MAX, time);
            let interval = next.saturating_sub(start);
            let gap = interval as f64 > cfg.gap_factor * self.nominal_ns as f64;
            if gap && (gaps.last().is_none_or(|g| g.0 != start)) {
                gaps.push((start, interval.min(t_ns.saturating_sub(start))));
            }
            let end = next.min(t_ns);
            let dt = (end - self.t_ns) as f64 * 1e-9;
            let scale = if gap { cfg.gap_inflation } else { 1.0 };
            self.model.integrate(nav, &mut motion, &reading, dt, scale);
            self.t_ns = end;
        }
        motion
    }
}

/// A sensor whose frames update an estimator: the camera (tag observations, through
/// [`Backend::update_frame`]) or a range–bearing sensor (through [`Backend::update_readings`]).
pub trait Sensor {
    /// One associated observation of a frame.
    type Observation;
    /// The frame's update of `backend`.
    fn update(
        &self,
        backend: &mut dyn Backend,
        observations: &[Self::Observation],
        noise: &MeasurementNoise,
    );
}

impl Sensor for CameraRig {
    type Observation = TagObservation;

    fn update(
        &self,
        backend: &mut dyn Backend,
        observations: &[TagObservation],
        noise: &MeasurementNoise,
    ) {
        backend.update_frame(self, observations, noise);
    }
}

/// One associated range–bearing reading of a point landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointObservation {
    /// The landmark it was associated with (a new key adds a landmark).
    pub key: nekton_geom::MapKey,
    /// Range, metres.
    pub range_m: f64,
    /// Bearing about z_B from x_B, radians.
    pub bearing_rad: f64,
}

impl Sensor for RangeBearingNoise {
    type Observation = PointObservation;

    fn update(
        &self,
        backend: &mut dyn Backend,
        observations: &[PointObservation],
        _: &MeasurementNoise,
    ) {
        let readings: Vec<RangeBearing> = observations
            .iter()
            .map(|o| RangeBearing {
                key: o.key,
                range_m: o.range_m,
                bearing_rad: o.bearing_rad,
                noise: *self,
            })
            .collect();
        let refs: Vec<&dyn LandmarkMeasurement> = readings
            .iter()
            .map(|r| r as &dyn LandmarkMeasurement)
            .collect();
        backend.update_readings(&refs);
    }
}

/// Runs `backend` (already initialised at the first IMU time) over the data, with each frame's
/// observations given up front.
pub fn run(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    imu: &[ImuReading],
    depth: &[(u64, f64)],
    frames: &[FrameInput],
    cfg: &PipelineConfig,
    progress: &dyn Fn(f64),
) -> RunReport {
    let times: Vec<u64> = frames.iter().map(|f| f.t_ns).collect();
    let mut observe = |i: usize, _: &mut dyn Backend| frames[i].observations.clone();
    run_with(
        backend,
        rig,
        imu,
        depth,
        &times,
        cfg,
        progress,
        &mut observe,
    )
}

/// Runs `backend` over the data; `observe(i, backend)` is called once the filter has been
/// propagated to frame `i` (`frame_times[i]`) and returns its associated observations, so data
/// association can use the prediction.
#[allow(clippy::too_many_arguments)]
pub fn run_with(
    backend: &mut dyn Backend,
    rig: &CameraRig,
    imu: &[ImuReading],
    depth: &[(u64, f64)],
    frame_times: &[u64],
    cfg: &PipelineConfig,
    progress: &dyn Fn(f64),
    observe: &mut dyn FnMut(usize, &mut dyn Backend) -> Vec<TagObservation>,
) -> RunReport {
    let mut stepper = Stepper::new(cfg.imu, imu, depth, frame_times);
    stepper.step_until(backend, rig, cfg, u64::MAX, progress, observe);
    stepper.finish()
}

/// [`run_with`] in steps: the data is processed up to a time, then the caller may act on the
/// filter (e.g. fuse another robot's map) before going on. Stepping to `u64::MAX` at once is
/// exactly [`run_with`].
///
/// A stepper may be told to stop early: at a wall-clock deadline (a benchmark's time budget:
/// where it stops then depends on the machine, so such a run is not reproducible) or after a
/// number of frames (to stop a replica where another stepper stopped). It stops only between
/// frames, so every frame it reports was processed whole, and once stopped it processes
/// nothing more.
#[derive(Debug)]
pub struct Stepper<'a, M: MotionModel = ImuNoise> {
    model: M,
    readings: &'a [M::Reading],
    depth: &'a [(u64, f64)],
    frame_times: &'a [u64],
    nominal_ns: u64,
    k: usize,
    t_ns: u64,
    first_ns: Option<u64>,
    di: usize,
    fi: usize,
    report: RunReport,
    deadline: Option<Instant>,
    frame_limit: Option<usize>,
    pose_covariance: bool,
    stopped: bool,
}

impl<'a, M: MotionModel> Stepper<'a, M> {
    /// A stepper at the first motion reading's time (IMU readings: `model` is the IMU's noise;
    /// wheel odometry: the odometry's).
    pub fn new(
        model: M,
        readings: &'a [M::Reading],
        depth: &'a [(u64, f64)],
        frame_times: &'a [u64],
    ) -> Self {
        let nominal_ns = if readings.len() > 1 {
            let mut d: Vec<u64> = readings
                .windows(2)
                .take(100)
                .map(|w| M::time_ns(&w[1]) - M::time_ns(&w[0]))
                .collect();
            d.sort_unstable();
            d[d.len() / 2].max(1)
        } else {
            1
        };
        Self {
            model,
            readings,
            depth,
            frame_times,
            nominal_ns,
            k: 0,
            t_ns: readings.first().map_or(0, M::time_ns),
            first_ns: readings.first().map(M::time_ns),
            di: 0,
            fi: 0,
            report: RunReport {
                frames_total: frame_times.len(),
                ..RunReport::default()
            },
            deadline: None,
            frame_limit: None,
            pose_covariance: true,
            stopped: false,
        }
    }

    /// Processes no frame once `deadline` has passed (checked before each frame).
    pub fn set_deadline(&mut self, deadline: Instant) {
        self.deadline = Some(deadline);
    }

    /// Does not compute the pose covariance of each frame (a local solve in the SEIF), and
    /// reports it as NaN: for a filter whose trajectory nobody reads (a team robot's own-map
    /// filter, which only answers map requests). The estimate is unchanged: in the SEIF and EKF
    /// the covariance is a read-out.
    pub fn without_pose_covariance(&mut self) {
        self.pose_covariance = false;
    }

    /// Processes no frame with an index of `frames` or more.
    pub fn set_frame_limit(&mut self, frames: usize) {
        self.frame_limit = Some(frames);
    }

    /// Whether it stopped with frames left, at its deadline or frame limit: it will process no
    /// more.
    pub fn stopped_early(&self) -> bool {
        self.stopped
    }

    /// The camera frames of the data.
    pub fn frames_total(&self) -> usize {
        self.frame_times.len()
    }

    /// Frames processed so far.
    pub fn frames_done(&self) -> usize {
        self.fi
    }

    /// Whether every frame has been processed, or it stopped early.
    pub fn done(&self) -> bool {
        self.fi >= self.frame_times.len() || self.first_ns.is_none() || self.stopped
    }

    /// Whether the next frame must not be processed (its deadline passed or its frame limit
    /// reached); marks the stepper stopped if so.
    fn must_stop(&mut self) -> bool {
        if !self.stopped {
            let limited = self.frame_limit.is_some_and(|n| self.fi >= n);
            let late = self.deadline.is_some_and(|d| Instant::now() >= d);
            self.stopped = limited || late;
            self.report.stopped_early = self.stopped;
        }
        self.stopped
    }

    /// Processes every depth reading and frame with a time ≤ `until_ns`: each frame's
    /// observations, from `observe` once the filter has been propagated to it, update the
    /// filter through `sensor`.
    pub fn step_until<S: Sensor>(
        &mut self,
        backend: &mut dyn Backend,
        sensor: &S,
        cfg: &PipelineConfig,
        until_ns: u64,
        progress: &dyn Fn(f64),
        observe: &mut Observe<'_, S::Observation>,
    ) {
        let Some(first_ns) = self.first_ns else {
            return;
        };
        if self.fi < self.frame_times.len() && self.must_stop() {
            return;
        }
        let (depth, frame_times) = (self.depth, self.frame_times);
        let mut prop = Propagator {
            model: self.model,
            readings: self.readings,
            nominal_ns: self.nominal_ns,
            k: self.k,
            t_ns: self.t_ns,
        };
        // The filter's time since the last frame (depth updates come in steps of their own).
        let mut backend_ms = 0.0;
        while self.fi < frame_times.len() && frame_times[self.fi] <= until_ns {
            let fi = self.fi;
            // Depth readings up to (and at) the next frame's time come first.
            let take_depth = self.di < depth.len() && depth[self.di].0 <= frame_times[fi];
            let t = if take_depth {
                depth[self.di].0
            } else {
                frame_times[fi]
            };
            let start = Instant::now();
            if t > prop.t_ns {
                let mut nav = *backend.nav();
                let motion = prop.to(&mut nav, t, cfg, &mut self.report.imu_gaps);
                backend.predict(nav, &motion);
            }
            if take_depth {
                if depth[self.di].0 >= first_ns {
                    backend.update_depth(depth[self.di].1, &cfg.noise);
                }
                self.di += 1;
                backend_ms += start.elapsed().as_secs_f64() * 1e3;
                continue;
            }
            backend_ms += start.elapsed().as_secs_f64() * 1e3;
            let start = Instant::now();
            let observations = observe(fi, backend);
            let observe_ms = start.elapsed().as_secs_f64() * 1e3;
            let start = Instant::now();
            sensor.update(backend, &observations, &cfg.noise);
            let pose = backend.nav().pose();
            let covariance = if self.pose_covariance {
                backend.pose_covariance()
            } else {
                Matrix6::from_element(f64::NAN)
            };
            backend_ms += start.elapsed().as_secs_f64() * 1e3;
            self.report.frames.push(FrameOutput {
                t_ns: frame_times[fi],
                pose,
                covariance,
                observe_ms,
                backend_ms,
                landmarks: backend.landmark_count(),
                active: backend.active_count(),
            });
            backend_ms = 0.0;
            self.fi += 1;
            progress(self.fi as f64 / frame_times.len() as f64);
            if self.fi < frame_times.len() && self.must_stop() {
                break;
            }
        }
        self.k = prop.k;
        self.t_ns = prop.t_ns;
    }

    /// The frames' estimates so far.
    pub fn report(&self) -> &RunReport {
        &self.report
    }

    /// What the run produced.
    pub fn finish(self) -> RunReport {
        self.report
    }
}
