//! Rigid transforms SE(3): the [`Pose`] type and its Lie-group machinery.
//!
//! Conventions:
//! - A `Pose` named `a_from_b` maps points in frame b to frame a: `p_a = a_from_b.transform_point(p_b)`;
//!   `a_from_b * b_from_c == a_from_c`.
//! - Tangent vectors are `xi = [rho; phi]`: `rho` (3, translation part) first, `phi` (3, rotation
//!   vector) second, as in Barfoot's "State Estimation for Robotics". Note that `rho` is not the
//!   translation of `exp(xi)`; that is `Jl(phi) * rho`.
//! - Perturbations are on the right: `T ⊕ d = T * exp(d)` ([`Pose::retract`]), `T2 ⊖ T1 =
//!   log(T1⁻¹ * T2)` ([`Pose::local`]). A Jacobian "with respect to the pose" is with respect to
//!   `d` at `d = 0`; `d` is expressed in the pose's source frame (b for `a_from_b`).
//! - Jacobians: `exp(xi + d) ≈ exp(xi) * exp(Jr(xi) d) ≈ exp(Jl(xi) d) * exp(xi)`, with
//!   `Jr(xi) = Jl(-xi)`; the left Jacobian is Barfoot's `[[Jl(phi), Q(rho, phi)], [0, Jl(phi)]]`.
//! - The adjoint satisfies `T * exp(xi) * T⁻¹ == exp(Ad(T) * xi)`.

use std::ops::Mul;

use nalgebra::{
    Isometry3, Matrix3, Matrix3x6, Matrix4, Matrix6, Rotation3, Translation3, UnitQuaternion,
    Vector3, Vector6,
};
use serde::{Deserialize, Serialize};

use crate::GeomError;
use crate::so3::{self, SMALL_ANGLE, hat};

/// Largest entry of `|RᵀR - I|` that [`Pose::from_matrix4`] accepts. Matrices written with ~9
/// significant digits (YAML, CSV) pass; anything looser is a bug upstream, not rounding.
pub const ORTHONORMAL_TOL: f64 = 1e-6;

/// A rigid transform `a_from_b`: `p_a = rotation * p_b + translation`.
///
/// `translation` is the origin of frame b expressed in frame a. Serialised with nalgebra's serde
/// layout: `rotation` as `[x, y, z, w]` (not normalised on load; build from files with
/// [`Pose::from_matrix4`] or normalise), `translation` as `[x, y, z]`. The derived `PartialEq` is
/// exact and treats `q` and `-q` as different; use [`Pose::approx_eq`] to compare transforms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Rotation from frame b to frame a (Hamilton unit quaternion).
    pub rotation: UnitQuaternion<f64>,
    /// Origin of frame b expressed in frame a, metres.
    pub translation: Vector3<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// The identity transform.
    pub fn identity() -> Self {
        Self {
            rotation: UnitQuaternion::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// The transform `p_a = rotation * p_b + translation`.
    pub fn new(rotation: UnitQuaternion<f64>, translation: Vector3<f64>) -> Self {
        Self {
            rotation,
            translation,
        }
    }

    /// A pure translation.
    pub fn from_translation(translation: Vector3<f64>) -> Self {
        Self {
            rotation: UnitQuaternion::identity(),
            translation,
        }
    }

    /// A pure rotation.
    pub fn from_rotation(rotation: UnitQuaternion<f64>) -> Self {
        Self {
            rotation,
            translation: Vector3::zeros(),
        }
    }

    /// From a nalgebra isometry (same meaning: `iso * p_b = p_a`).
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        Self {
            rotation: iso.rotation,
            translation: iso.translation.vector,
        }
    }

    /// As a nalgebra isometry.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.translation), self.rotation)
    }

    /// The rotation as a 3x3 matrix.
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        self.rotation.to_rotation_matrix().into_inner()
    }

    /// The homogeneous 4x4 matrix `[[R, t], [0, 1]]`.
    pub fn to_matrix4(&self) -> Matrix4<f64> {
        self.to_isometry().to_homogeneous()
    }

    /// From a homogeneous 4x4 matrix `[[R, t], [0, 1]]`, e.g. a `T_BS` read from a file.
    ///
    /// The accepted rotation is re-orthonormalised (nearest unit quaternion).
    ///
    /// # Errors
    /// [`GeomError::NonFinite`] for NaN or infinite entries, [`GeomError::NotHomogeneous`] for a
    /// bottom row other than `[0, 0, 0, 1]` (within [`ORTHONORMAL_TOL`]),
    /// [`GeomError::NotOrthonormal`] when `max |RᵀR - I| > ORTHONORMAL_TOL`, and
    /// [`GeomError::Reflection`] when `det R < 0`.
    pub fn from_matrix4(m: &Matrix4<f64>) -> Result<Self, GeomError> {
        if m.iter().any(|x| !x.is_finite()) {
            return Err(GeomError::NonFinite);
        }
        let last_row = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
        let expected = [0.0, 0.0, 0.0, 1.0];
        if last_row
            .iter()
            .zip(expected)
            .any(|(a, b)| (a - b).abs() > ORTHONORMAL_TOL)
        {
            return Err(GeomError::NotHomogeneous { last_row });
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let max_error = (r.transpose() * r - Matrix3::identity()).abs().max();
        if max_error > ORTHONORMAL_TOL {
            return Err(GeomError::NotOrthonormal {
                max_error,
                tolerance: ORTHONORMAL_TOL,
            });
        }
        let det = r.determinant();
        if det < 0.0 {
            return Err(GeomError::Reflection { det });
        }
        // Renormalise: from_rotation_matrix does not for a slightly non-orthonormal block.
        let rotation = UnitQuaternion::new_normalize(
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)).into_inner(),
        );
        let translation = m.fixed_view::<3, 1>(0, 3).into_owned();
        Ok(Self {
            rotation,
            translation,
        })
    }

    /// The inverse transform: `a_from_b.inverse() == b_from_a`.
    pub fn inverse(&self) -> Self {
        let rotation = self.rotation.inverse();
        Self {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    /// `p_a = R p_b + t` for a point `p_b` in the source frame.
    pub fn transform_point(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * point + self.translation
    }

    /// `R v`: a direction (free vector) rotated into the target frame, no translation.
    pub fn transform_vector(&self, vector: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * vector
    }

    /// `p_a = T p_b` with its Jacobians: with respect to the right perturbation of `T`
    /// (`[R, -R hat(p_b)]`, 3x6 in `[rho; phi]` order) and with respect to `p_b` (`R`).
    pub fn transform_point_with_jacobians(
        &self,
        point: &Vector3<f64>,
    ) -> (Vector3<f64>, Matrix3x6<f64>, Matrix3<f64>) {
        let r = self.rotation_matrix();
        let mut d_pose = Matrix3x6::zeros();
        d_pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        d_pose
            .fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(-r * hat(point)));
        (self.transform_point(point), d_pose, r)
    }

    /// The group exponential of `xi = [rho; phi]`: rotation `exp(phi)`, translation `Jl(phi) rho`.
    pub fn exp(xi: &Vector6<f64>) -> Self {
        let (rho, phi) = split(xi);
        Self {
            rotation: so3::exp(&phi),
            translation: so3::left_jacobian(&phi) * rho,
        }
    }

    /// The group logarithm `[rho; phi]` with `|phi| <= pi`; `Pose::exp(&t.log()) == t`.
    pub fn log(&self) -> Vector6<f64> {
        let phi = so3::log(&self.rotation);
        let rho = so3::left_jacobian_inv(&phi) * self.translation;
        join(&rho, &phi)
    }

    /// `T ⊕ d = T * exp(d)`: the right perturbation used by every pose Jacobian in Nekton.
    pub fn retract(&self, delta: &Vector6<f64>) -> Self {
        *self * Self::exp(delta)
    }

    /// `other ⊖ self = log(self⁻¹ * other)`, so that `self.retract(&self.local(&other)) == other`.
    pub fn local(&self, other: &Pose) -> Vector6<f64> {
        (self.inverse() * *other).log()
    }

    /// The 6x6 adjoint `[[R, hat(t) R], [0, R]]` (for `[rho; phi]` order):
    /// `T * exp(xi) * T⁻¹ == exp(Ad(T) xi)`.
    pub fn adjoint(&self) -> Matrix6<f64> {
        let r = self.rotation_matrix();
        let mut ad = Matrix6::zeros();
        ad.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        ad.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(hat(&self.translation) * r));
        ad.fixed_view_mut::<3, 3>(3, 3).copy_from(&r);
        ad
    }

    /// The SE(3) left Jacobian: `exp(xi + d) ≈ exp(Jl(xi) d) * exp(xi)`.
    pub fn left_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (rho, phi) = split(xi);
        let jl = so3::left_jacobian(&phi);
        block_upper_triangular(&jl, &q_matrix(&rho, &phi))
    }

    /// The SE(3) right Jacobian `Jr(xi) = Jl(-xi)`: `exp(xi + d) ≈ exp(xi) * exp(Jr(xi) d)`.
    pub fn right_jacobian(xi: &Vector6<f64>) -> Matrix6<f64> {
        Self::left_jacobian(&-xi)
    }

    /// The inverse of [`Pose::left_jacobian`]: `log(exp(d) exp(xi)) ≈ xi + Jl⁻¹(xi) d`.
    ///
    /// `[[Jl⁻¹, -Jl⁻¹ Q Jl⁻¹], [0, Jl⁻¹]]`, in closed form (no 6x6 inversion).
    pub fn left_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
        let (rho, phi) = split(xi);
        let jl_inv = so3::left_jacobian_inv(&phi);
        let q = q_matrix(&rho, &phi);
        block_upper_triangular(&jl_inv, &(-jl_inv * q * jl_inv))
    }

    /// The inverse of [`Pose::right_jacobian`]: `log(exp(xi) exp(d)) ≈ xi + Jr⁻¹(xi) d`.
    pub fn right_jacobian_inv(xi: &Vector6<f64>) -> Matrix6<f64> {
        Self::left_jacobian_inv(&-xi)
    }

    /// True when both transforms agree within `tol`: rotation angle between them (radians) and
    /// translation distance (metres) both at most `tol`.
    pub fn approx_eq(&self, other: &Pose, tol: f64) -> bool {
        self.rotation.angle_to(&other.rotation) <= tol
            && (self.translation - other.translation).norm() <= tol
    }
}

impl Mul for Pose {
    type Output = Pose;

    /// `a_from_b * b_from_c = a_from_c`.
    fn mul(self, rhs: Pose) -> Pose {
        Pose {
            rotation: self.rotation * rhs.rotation,
            translation: self.rotation * rhs.translation + self.translation,
        }
    }
}

impl From<Isometry3<f64>> for Pose {
    fn from(iso: Isometry3<f64>) -> Self {
        Self::from_isometry(&iso)
    }
}

impl From<Pose> for Isometry3<f64> {
    fn from(pose: Pose) -> Self {
        pose.to_isometry()
    }
}

/// `(rho, phi)` of a tangent vector `[rho; phi]`.
fn split(xi: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (
        xi.fixed_rows::<3>(0).into_owned(),
        xi.fixed_rows::<3>(3).into_owned(),
    )
}

/// The tangent vector `[rho; phi]`.
fn join(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(rho.x, rho.y, rho.z, phi.x, phi.y, phi.z)
}

/// `[[d, u], [0, d]]`.
fn block_upper_triangular(diagonal: &Matrix3<f64>, upper: &Matrix3<f64>) -> Matrix6<f64> {
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(diagonal);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(upper);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(diagonal);
    m
}

/// Barfoot's `Q(rho, phi)`, the upper-right block of the SE(3) left Jacobian (his eq. 7.86).
fn q_matrix(rho: &Vector3<f64>, phi: &Vector3<f64>) -> Matrix3<f64> {
    let theta = phi.norm();
    let t2 = theta * theta;
    // a = (θ - sin θ)/θ³, b = (θ² + 2 cos θ - 2)/(2θ⁴), c = (2θ - 3 sin θ + θ cos θ)/(2θ⁵).
    let (a, b, c) = if theta < SMALL_ANGLE {
        (
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
            1.0 / 24.0 - t2 / 720.0 + t2 * t2 / 40320.0,
            1.0 / 120.0 - t2 / 2520.0 + t2 * t2 / 120960.0,
        )
    } else {
        let (s, co) = theta.sin_cos();
        let t4 = t2 * t2;
        (
            (theta - s) / (t2 * theta),
            (t2 + 2.0 * co - 2.0) / (2.0 * t4),
            (2.0 * theta - 3.0 * s + theta * co) / (2.0 * t4 * theta),
        )
    };
    let p = hat(phi);
    let r = hat(rho);
    let pr = p * r;
    let rp = r * p;
    let prp = pr * p;
    let pp = p * p;
    r * 0.5 + (pr + rp + prp) * a + (pp * r + rp * p - prp * 3.0) * b + (prp * p + pp * rp) * c
}

/// The pose error of the covariance convention of `covariance.csv`:
/// `[p_true − p_est; log(R_estᵀ R_true)]` (position in the map frame, rotation as a right
/// perturbation in B), both poses `map_from_body`. The one definition of the NEES error: the
/// filters (`nekton-seif`) state their covariances in it and the evaluator measures with it.
pub fn pose_error(truth: &Pose, estimate: &Pose) -> Vector6<f64> {
    let dp: Vector3<f64> = truth.translation - estimate.translation;
    let dr: UnitQuaternion<f64> = estimate.rotation.inverse() * truth.rotation;
    let dtheta = so3::log(&dr);
    Vector6::new(dp.x, dp.y, dp.z, dtheta.x, dtheta.y, dtheta.z)
}

#[cfg(test)]
mod tests;
