//! The estimated quantities and their error-state retractions (docs/seif.md, "State").

use nalgebra::{DVectorView, UnitQuaternion, Vector3};
use nekton_geom::{Pose, so3};

/// Dimension of the robot error state `[δp, δv, δθ, δb_g, δb_a]`.
pub const ROBOT_DIM: usize = 15;
/// Dimension of a landmark error state `[δt, δφ]`.
pub const LANDMARK_DIM: usize = 6;

/// Offsets of the robot error blocks.
pub mod idx {
    /// Position.
    pub const P: usize = 0;
    /// Velocity.
    pub const V: usize = 3;
    /// Attitude (right perturbation).
    pub const TH: usize = 6;
    /// Gyro bias.
    pub const BG: usize = 9;
    /// Accelerometer bias.
    pub const BA: usize = 12;
}

/// Robot navigation state in its map frame M.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    /// Position of B in M, metres.
    pub p: Vector3<f64>,
    /// Velocity of B in M, m/s.
    pub v: Vector3<f64>,
    /// R_MB.
    pub q: UnitQuaternion<f64>,
    /// Gyroscope bias, rad/s.
    pub bg: Vector3<f64>,
    /// Accelerometer bias, m/s².
    pub ba: Vector3<f64>,
}

impl NavState {
    /// T_MB.
    pub fn pose(&self) -> Pose {
        Pose::new(self.q, self.p)
    }

    /// μ ⊕ δ for a 15-vector δ.
    pub fn retract(&mut self, d: DVectorView<'_, f64>) {
        let v3 = |i: usize| Vector3::new(d[i], d[i + 1], d[i + 2]);
        self.p += v3(idx::P);
        self.v += v3(idx::V);
        self.q *= so3::exp(&v3(idx::TH));
        self.bg += v3(idx::BG);
        self.ba += v3(idx::BA);
    }
}

/// Landmark retraction `[δt, δφ]`: t += δt, R_T ← R_T exp(δφ).
pub fn retract_landmark(pose: &mut Pose, d: DVectorView<'_, f64>) {
    pose.translation += Vector3::new(d[0], d[1], d[2]);
    pose.rotation *= so3::exp(&Vector3::new(d[3], d[4], d[5]));
}
