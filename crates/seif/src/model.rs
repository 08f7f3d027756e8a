//! The sensor models the estimators are built from, behind two traits (docs/seif.md, "Models").
//!
//! - A [`MotionModel`] integrates its readings, each held over the interval that starts at its
//!   timestamp, into the mean and into the error-state transition Φ and noise Q ([`Motion`]).
//!   The IMU ([`ImuNoise`]: preintegration of gyro and accelerometer) and planar wheel odometry
//!   ([`OdometryNoise`]: a unicycle driven by forward and turn rates) are the two here.
//! - A [`LandmarkMeasurement`] linearises one reading of one landmark at the current means: its
//!   residual and Jacobians with respect to the robot and the landmark error states, and their
//!   σ. Tag corners in the camera ([`TagCorners`]) and range–bearing to a point landmark
//!   ([`RangeBearing`]) are the two here.
//!
//! SEIF, ESEIF and the EKF see only what the traits return: motion updates, measurement
//! updates, sparsification, relocalisation, mean recovery and merging do not know which
//! sensor made them. The error-state blocks are the IMU robot's 15 and the tag's 6 for every
//! model: a planar model leaves the states it does not move (height, roll, pitch, velocity,
//! biases) where their prior holds them, and a point landmark's rotation keeps its weak prior.

use nalgebra::{DMatrix, DVector, Vector2, Vector3};
use nekton_geom::{MapKey, Pose, so3};

use crate::backend::{MeasurementNoise, NEW_LANDMARK_INFO, TagObservation};
use crate::imu::{ImuNoise, ImuReading, Matrix15, Motion, integrate};
use crate::measure::{CameraRig, tag_pose_from_observation};
use crate::state::{LANDMARK_DIM, NavState, ROBOT_DIM, idx};

/// A motion model: its readings, each held from its timestamp to the next, move the mean and
/// compose the error-state transition and noise.
pub trait MotionModel: Copy {
    /// One reading.
    type Reading: Copy;
    /// The reading's timestamp, ns.
    fn time_ns(reading: &Self::Reading) -> u64;
    /// Integrates `reading` over `dt` seconds: updates `nav` and composes `motion`'s Φ and Q.
    /// `noise_scale` multiplies the interval's Q (> 1 bridges a gap in the readings).
    fn integrate(
        &self,
        nav: &mut NavState,
        motion: &mut Motion,
        reading: &Self::Reading,
        dt: f64,
        noise_scale: f64,
    );
}

impl MotionModel for ImuNoise {
    type Reading = ImuReading;

    fn time_ns(reading: &ImuReading) -> u64 {
        reading.t_ns
    }

    fn integrate(
        &self,
        nav: &mut NavState,
        motion: &mut Motion,
        reading: &ImuReading,
        dt: f64,
        noise_scale: f64,
    ) {
        integrate(nav, motion, reading, dt, self, noise_scale);
    }
}

/// One planar wheel-odometry reading, held over the interval that starts at its timestamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryReading {
    /// Timestamp, ns.
    pub t_ns: u64,
    /// Forward velocity along x_B, m/s.
    pub v: f64,
    /// Turn rate about z_B, rad/s.
    pub w: f64,
}

/// Planar wheel odometry: a unicycle in the x–y plane of M, driven by the forward velocity and
/// the turn rate, each with white noise of the given density (the noise of a rate held over
/// `dt` integrates to a displacement variance `density² dt`).
///
/// The mean moves along the chord at the interval's mid heading: `p += R_M(ψ + ω dt / 2)
/// [v dt, 0, 0]`, `R ← R exp(ω dt z)`. Height, roll, pitch, velocity and biases are not moved
/// and get no noise: they keep what their prior says (a planar robot's are exact).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryNoise {
    /// Forward-velocity noise density, m/s/√Hz.
    pub v_density: f64,
    /// Turn-rate noise density, rad/s/√Hz.
    pub w_density: f64,
}

impl MotionModel for OdometryNoise {
    type Reading = OdometryReading;

    fn time_ns(reading: &OdometryReading) -> u64 {
        reading.t_ns
    }

    fn integrate(
        &self,
        nav: &mut NavState,
        motion: &mut Motion,
        reading: &OdometryReading,
        dt: f64,
        noise_scale: f64,
    ) {
        if dt <= 0.0 {
            return;
        }
        let z = Vector3::z();
        let r = nav.q.to_rotation_matrix().into_inner();
        let half = so3::exp_matrix(&(z * (0.5 * reading.w * dt))).into_inner();
        let turn = so3::exp_matrix(&(z * (reading.w * dt))).into_inner();
        let d = Vector3::new(reading.v * dt, 0.0, 0.0);
        let hd = half * d;
        let mut f = Matrix15::identity();
        // p' = p + R exp(δθ) E d: ∂/∂δθ = −R [E d]×.
        f.fixed_view_mut::<3, 3>(idx::P, idx::TH)
            .copy_from(&(-r * so3::hat(&hd)));
        // R' = R exp(δθ) G = R G exp(Gᵀ δθ).
        f.fixed_view_mut::<3, 3>(idx::TH, idx::TH)
            .copy_from(&turn.transpose());
        // Noise inputs (δv, δω), rates held over dt.
        let mut g = nalgebra::SMatrix::<f64, ROBOT_DIM, 2>::zeros();
        g.fixed_view_mut::<3, 1>(idx::P, 0)
            .copy_from(&(r * half * Vector3::x() * dt));
        // E(ω + δω) d = E exp(δω dt / 2 z) d ≈ E d − E [d]× z δω dt / 2.
        g.fixed_view_mut::<3, 1>(idx::P, 1)
            .copy_from(&(-r * half * so3::hat(&d) * z * (0.5 * dt)));
        g.fixed_view_mut::<3, 1>(idx::TH, 1).copy_from(&(z * dt));
        let rates = nalgebra::Matrix2::from_diagonal(&Vector2::new(
            self.v_density.powi(2) / dt,
            self.w_density.powi(2) / dt,
        ));
        let q = g * rates * g.transpose();
        motion.phi = f * motion.phi;
        motion.q = f * motion.q * f.transpose() + q * noise_scale;
        nav.p += r * hd;
        nav.q *= so3::exp(&(z * (reading.w * dt)));
        nav.v = nav.q * Vector3::new(reading.v, 0.0, 0.0);
    }
}

/// One measurement linearised at the current means, its information `Hᵀ H / σ²` and
/// `Hᵀ r / σ²`. A model with unequal noise per row whitens its rows (divides each by its σ)
/// and returns σ = 1; one with a single σ returns the raw rows and that σ.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearised {
    /// z − h(μ) (whitened or raw, see above).
    pub residual: DVector<f64>,
    /// ∂h/∂δ_robot (m × 15).
    pub h_robot: DMatrix<f64>,
    /// ∂h/∂δ_landmark (m × 6).
    pub h_landmark: DMatrix<f64>,
    /// Standard deviation of every row (1 when whitened).
    pub sigma: f64,
}

/// One reading of one landmark: what an estimator's measurement update needs.
pub trait LandmarkMeasurement {
    /// The landmark read (a new key adds a landmark).
    fn key(&self) -> MapKey;
    /// The reading linearised at the robot's mean `nav` and the landmark's `landmark`; None
    /// when it cannot be (a corner behind the camera).
    fn linearise(&self, nav: &NavState, landmark: &Pose) -> Option<Linearised>;
    /// The landmark the reading implies at the robot's mean: a new landmark's mean.
    fn initial_landmark(&self, nav: &NavState) -> Pose;
    /// A new landmark's prior information on `[δt, δφ]` (diagonal): the weak prior of
    /// [`NEW_LANDMARK_INFO`] unless the model knows more.
    fn new_landmark_information(&self) -> [f64; LANDMARK_DIM] {
        NEW_LANDMARK_INFO
    }
    /// Side of the tag's square, metres (0 for a point).
    fn size_m(&self) -> f64 {
        0.0
    }
    /// The robot error-state indices a set of these readings determines: what an ESEIF
    /// relocalisation from them restarts with no information (the rest is carried over). The
    /// whole pose `[δp, δθ]` unless the model reads less of it.
    fn pose_dims(&self) -> &'static [usize] {
        &POSE_DIMS
    }
}

/// The pose part `[δp, δθ]` of the robot error state: what tag corners determine.
pub const POSE_DIMS: [usize; 6] = [
    idx::P,
    idx::P + 1,
    idx::P + 2,
    idx::TH,
    idx::TH + 1,
    idx::TH + 2,
];

/// The planar pose (x, y, yaw) of the robot error state: what range–bearing readings to points
/// on the robots' plane determine.
pub const PLANAR_POSE_DIMS: [usize; 3] = [idx::P, idx::P + 1, idx::TH + 2];

/// A tag's four corners in the camera ([`CameraRig::linearise_tag`]), σ = `noise.corner_px`.
#[derive(Debug, Clone, Copy)]
pub struct TagCorners<'a> {
    /// The camera.
    pub rig: &'a CameraRig,
    /// The detection.
    pub observation: &'a TagObservation,
    /// The corner noise.
    pub noise: &'a MeasurementNoise,
}

impl LandmarkMeasurement for TagCorners<'_> {
    fn key(&self) -> MapKey {
        self.observation.key
    }

    fn linearise(&self, nav: &NavState, landmark: &Pose) -> Option<Linearised> {
        let o = self.observation;
        let lin = self
            .rig
            .linearise_tag(nav, landmark, o.size_m, &o.corners)?;
        Some(Linearised {
            residual: DVector::from_column_slice(lin.residual.as_slice()),
            h_robot: DMatrix::from_column_slice(8, ROBOT_DIM, lin.h_robot.as_slice()),
            h_landmark: DMatrix::from_column_slice(8, LANDMARK_DIM, lin.h_landmark.as_slice()),
            sigma: self.noise.corner_px,
        })
    }

    fn initial_landmark(&self, nav: &NavState) -> Pose {
        tag_pose_from_observation(self.rig, nav, &self.observation.camera_from_tag)
    }

    fn size_m(&self) -> f64 {
        self.observation.size_m
    }
}

/// Noise of a range–bearing sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBearingNoise {
    /// Range standard deviation, metres.
    pub range_m: f64,
    /// Bearing standard deviation, radians.
    pub bearing_rad: f64,
}

/// A range–bearing reading of a point landmark in the robot's x–y plane: `q = R_MBᵀ (t − p)`,
/// range `|q_xy|`, bearing `atan2(q_y, q_x)` about z_B from x_B.
///
/// Point landmarks lie in the robots' plane: a new one gets σ = 1 mm on its height (the plane
/// is what a planar sensor measures in) and the weak prior elsewhere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RangeBearing {
    /// The landmark.
    pub key: MapKey,
    /// Range, metres.
    pub range_m: f64,
    /// Bearing, radians.
    pub bearing_rad: f64,
    /// The sensor's noise.
    pub noise: RangeBearingNoise,
}

/// Prior σ of a point landmark's height off the robots' plane, metres.
pub const POINT_PLANE_SIGMA_M: f64 = 1e-3;

impl RangeBearing {
    /// Predicted (range, bearing) of a landmark at `t` from the robot at `nav`; None when the
    /// landmark is on the robot's z axis (no bearing).
    pub fn predict(nav: &NavState, t: &Vector3<f64>) -> Option<(f64, f64)> {
        let q = nav.q.inverse_transform_vector(&(t - nav.p));
        let range = q.x.hypot(q.y);
        (range > 1e-9).then(|| (range, q.y.atan2(q.x)))
    }
}

impl LandmarkMeasurement for RangeBearing {
    fn key(&self) -> MapKey {
        self.key
    }

    fn linearise(&self, nav: &NavState, landmark: &Pose) -> Option<Linearised> {
        let t = landmark.translation;
        let r_mb = nav.q.to_rotation_matrix().into_inner();
        let q = r_mb.transpose() * (t - nav.p);
        let (range, bearing) = Self::predict(nav, &t)?;
        // ∂(range, bearing)/∂q.
        let r2 = range * range;
        let mut dq = nalgebra::SMatrix::<f64, 2, 3>::zeros();
        dq[(0, 0)] = q.x / range;
        dq[(0, 1)] = q.y / range;
        dq[(1, 0)] = -q.y / r2;
        dq[(1, 1)] = q.x / r2;
        // q = R_MBᵀ (t − p) with R_MB ← R_MB exp(δθ): ∂q/∂δp = −R_MBᵀ, ∂q/∂δθ = [q]×,
        // ∂q/∂δt = R_MBᵀ.
        let d_p = dq * (-r_mb.transpose());
        let d_th = dq * so3::hat(&q);
        let d_t = dq * r_mb.transpose();
        let sigma = [self.noise.range_m, self.noise.bearing_rad];
        let mut h_robot = DMatrix::zeros(2, ROBOT_DIM);
        let mut h_landmark = DMatrix::zeros(2, LANDMARK_DIM);
        let innovation = [self.range_m - range, wrap_angle(self.bearing_rad - bearing)];
        let mut residual = DVector::zeros(2);
        for row in 0..2 {
            let s = sigma[row];
            residual[row] = innovation[row] / s;
            for c in 0..3 {
                h_robot[(row, idx::P + c)] = d_p[(row, c)] / s;
                h_robot[(row, idx::TH + c)] = d_th[(row, c)] / s;
                h_landmark[(row, c)] = d_t[(row, c)] / s;
            }
        }
        Some(Linearised {
            residual,
            h_robot,
            h_landmark,
            sigma: 1.0,
        })
    }

    fn initial_landmark(&self, nav: &NavState) -> Pose {
        let (s, c) = self.bearing_rad.sin_cos();
        let q = Vector3::new(self.range_m * c, self.range_m * s, 0.0);
        let mut t = nav.p + nav.q * q;
        // On the robots' plane (its prior, below).
        t.z = nav.p.z;
        Pose::new(nalgebra::UnitQuaternion::identity(), t)
    }

    fn new_landmark_information(&self) -> [f64; LANDMARK_DIM] {
        let mut info = NEW_LANDMARK_INFO;
        info[2] = POINT_PLANE_SIGMA_M.powi(-2);
        info
    }

    fn pose_dims(&self) -> &'static [usize] {
        &PLANAR_POSE_DIMS
    }
}

/// An angle wrapped to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = a - two_pi * (a / two_pi).round();
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

/// Prior on a planar robot's states the odometry does not move: height, roll and pitch exact to
/// these σ (its plane), the velocity and the biases it never uses.
pub fn planar_initial_covariance(gauge_sigma: f64) -> DMatrix<f64> {
    let mut p0 = DMatrix::zeros(ROBOT_DIM, ROBOT_DIM);
    let diag = [
        (idx::P, gauge_sigma),
        (idx::P + 1, gauge_sigma),
        (idx::P + 2, PLANAR_SIGMA),
        (idx::TH, PLANAR_SIGMA),
        (idx::TH + 1, PLANAR_SIGMA),
        (idx::TH + 2, gauge_sigma),
    ];
    for (i, s) in diag {
        p0[(i, i)] = s * s;
    }
    for i in idx::V..idx::V + 3 {
        p0[(i, i)] = 1.0;
    }
    for i in idx::BG..idx::BG + 6 {
        p0[(i, i)] = 1e-2;
    }
    p0
}

/// σ of a planar robot's height (m), roll and pitch (rad) off its plane.
pub const PLANAR_SIGMA: f64 = 1e-3;

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn nav() -> NavState {
        NavState {
            p: Vector3::new(1.2, -0.7, 0.0),
            v: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.0, 0.0, 0.9),
            bg: Vector3::zeros(),
            ba: Vector3::zeros(),
        }
    }

    fn retracted(n: &NavState, j: usize, h: f64) -> NavState {
        let mut d = DVector::zeros(ROBOT_DIM);
        d[j] = h;
        let mut out = *n;
        out.retract(d.as_view());
        out
    }

    /// The error between two states in the retraction's coordinates (position, attitude).
    fn error(a: &NavState, b: &NavState) -> DVector<f64> {
        let mut e = DVector::zeros(ROBOT_DIM);
        e.rows_mut(idx::P, 3).copy_from(&(a.p - b.p));
        e.rows_mut(idx::TH, 3)
            .copy_from(&so3::log(&(b.q.inverse() * a.q)));
        e
    }

    #[test]
    fn odometry_transition_matches_central_differences() {
        let model = OdometryNoise {
            v_density: 0.05,
            w_density: 0.1,
        };
        let reading = OdometryReading {
            t_ns: 0,
            v: 0.4,
            w: -0.7,
        };
        let dt = 0.3;
        let step = |n: &NavState| {
            let mut n = *n;
            let mut m = Motion::identity();
            model.integrate(&mut n, &mut m, &reading, dt, 1.0);
            (n, m)
        };
        let base = nav();
        let (next, motion) = step(&base);
        let h = 1e-6;
        for j in (idx::P..idx::P + 3).chain(idx::TH..idx::TH + 3) {
            let (a, _) = step(&retracted(&base, j, h));
            let (b, _) = step(&retracted(&base, j, -h));
            let col = (error(&a, &next) - error(&b, &next)) / (2.0 * h);
            for i in (idx::P..idx::P + 3).chain(idx::TH..idx::TH + 3) {
                assert!(
                    (motion.phi[(i, j)] - col[i]).abs() < 1e-6,
                    "Φ[{i},{j}] {} against {}",
                    motion.phi[(i, j)],
                    col[i]
                );
            }
        }
        // The noise: Q = G diag(σ²/dt) Gᵀ with G from differences in the rates.
        let rates = |dv: f64, dw: f64| {
            let mut n = base;
            let mut m = Motion::identity();
            let r = OdometryReading {
                t_ns: 0,
                v: reading.v + dv,
                w: reading.w + dw,
            };
            model.integrate(&mut n, &mut m, &r, dt, 1.0);
            n
        };
        let gv = (error(&rates(h, 0.0), &next) - error(&rates(-h, 0.0), &next)) / (2.0 * h);
        let gw = (error(&rates(0.0, h), &next) - error(&rates(0.0, -h), &next)) / (2.0 * h);
        let (sv, sw) = (0.05f64.powi(2) / dt, 0.1f64.powi(2) / dt);
        for i in 0..ROBOT_DIM {
            for j in 0..ROBOT_DIM {
                let want = gv[i] * gv[j] * sv + gw[i] * gw[j] * sw;
                assert!(
                    (motion.q[(i, j)] - want).abs() < 1e-9,
                    "Q[{i},{j}] {} against {want}",
                    motion.q[(i, j)]
                );
            }
        }
        // Everything the odometry does not move stays.
        for i in [idx::P + 2, idx::V, idx::BG, idx::BA + 2] {
            assert_eq!(motion.phi[(i, i)], 1.0);
            assert_eq!(motion.q[(i, i)], 0.0);
        }
        // A straight drive of 0.4 m/s for 0.3 s at heading 0.9 − 0.105 moves 0.12 m.
        assert!(((next.p - base.p).norm() - 0.12).abs() < 1e-12);
    }

    #[test]
    fn range_bearing_jacobians_match_central_differences() {
        let base = nav();
        let lm = Pose::new(UnitQuaternion::identity(), Vector3::new(3.0, 1.5, 0.0));
        let (range, bearing) = RangeBearing::predict(&base, &lm.translation).unwrap();
        let noise = RangeBearingNoise {
            range_m: 0.1,
            bearing_rad: 0.03,
        };
        let reading = RangeBearing {
            key: MapKey(0),
            range_m: range,
            bearing_rad: bearing,
            noise,
        };
        let lin = reading.linearise(&base, &lm).unwrap();
        assert!(lin.residual.norm() < 1e-12);
        // Whitened: the residual of a reading off by (σ_r, σ_b) is (−1, −1) per row.
        let off = RangeBearing {
            range_m: range - 0.1,
            bearing_rad: bearing - 0.03,
            ..reading
        };
        let r = off.linearise(&base, &lm).unwrap().residual;
        assert!(
            (r[0] + 1.0).abs() < 1e-9 && (r[1] + 1.0).abs() < 1e-9,
            "{r}"
        );
        let h = 1e-6;
        let measure = |n: &NavState, l: &Vector3<f64>| {
            let (r, b) = RangeBearing::predict(n, l).unwrap();
            Vector2::new(r / noise.range_m, b / noise.bearing_rad)
        };
        for j in 0..ROBOT_DIM {
            let col = (measure(&retracted(&base, j, h), &lm.translation)
                - measure(&retracted(&base, j, -h), &lm.translation))
                / (2.0 * h);
            for i in 0..2 {
                // h_robot is ∂h/∂δ; the residual z − h moves the other way.
                assert!(
                    (lin.h_robot[(i, j)] - col[i]).abs() < 1e-5 * (1.0 + col[i].abs()),
                    "robot [{i},{j}] {} against {}",
                    lin.h_robot[(i, j)],
                    col[i]
                );
            }
        }
        for j in 0..LANDMARK_DIM {
            let mut d = DVector::zeros(LANDMARK_DIM);
            let (mut a, mut b) = (lm, lm);
            d[j] = h;
            crate::state::retract_landmark(&mut a, d.as_view());
            d[j] = -h;
            crate::state::retract_landmark(&mut b, d.as_view());
            let col = (measure(&base, &a.translation) - measure(&base, &b.translation)) / (2.0 * h);
            for i in 0..2 {
                assert!(
                    (lin.h_landmark[(i, j)] - col[i]).abs() < 1e-5 * (1.0 + col[i].abs()),
                    "landmark [{i},{j}]"
                );
            }
        }
        // The landmark the reading implies is the landmark.
        let back = reading.initial_landmark(&base);
        assert!((back.translation - lm.translation).norm() < 1e-9);
    }

    #[test]
    fn bearings_wrap_across_pi() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-3.2) - (2.0 * std::f64::consts::PI - 3.2)).abs() < 1e-12);
        assert_eq!(wrap_angle(0.25), 0.25);
        // A reading just across ±π from the prediction is a small residual, not 2π.
        let base = NavState {
            q: UnitQuaternion::identity(),
            ..nav()
        };
        let lm = Pose::new(
            UnitQuaternion::identity(),
            base.p + Vector3::new(-2.0, 1e-3, 0.0),
        );
        let reading = RangeBearing {
            key: MapKey(0),
            range_m: 2.0,
            bearing_rad: -std::f64::consts::PI + 1e-3,
            noise: RangeBearingNoise {
                range_m: 0.1,
                bearing_rad: 0.03,
            },
        };
        let r = reading.linearise(&base, &lm).unwrap().residual;
        assert!(r[1].abs() < 0.1, "{r}");
    }
}
