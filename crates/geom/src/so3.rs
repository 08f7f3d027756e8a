//! The rotation group SO(3): `hat`/`vee`, the exponential and logarithm maps between rotation
//! vectors `phi` (axis times angle, radians) and unit quaternions, and the left and right
//! Jacobians with their inverses.
//!
//! Jacobian conventions (Barfoot, "State Estimation for Robotics", and Forster et al. 2017):
//! - right: `exp(phi + dphi) ≈ exp(phi) * exp(Jr(phi) * dphi)`,
//! - left: `exp(phi + dphi) ≈ exp(Jl(phi) * dphi) * exp(phi)`,
//! - `Jl(phi) = Jr(-phi) = R(phi) * Jr(phi)`, and `log(exp(phi) * exp(d)) ≈ phi + Jr⁻¹(phi) d`.
//!
//! Every function is exact in closed form away from zero and switches to a Taylor series below
//! [`SMALL_ANGLE`], where the closed forms lose digits to cancellation.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// Below this rotation angle (radians) the Jacobians use Taylor series instead of closed forms.
///
/// The series are kept to fourth order in the angle, so their truncation error here is below
/// 1e-17; the closed forms above it lose at most ~1e-11 relative to cancellation.
pub const SMALL_ANGLE: f64 = 1e-2;

/// The skew-symmetric matrix of `v`: `hat(v) * w == v.cross(&w)`.
pub fn hat(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The vector of the skew-symmetric part of `m`, the inverse of [`hat`].
///
/// For a matrix that is not exactly skew-symmetric this returns the vee of `(m - mᵀ) / 2`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// The rotation `exp(hat(phi))` as a unit quaternion (rotation by `|phi|` about `phi / |phi|`).
pub fn exp(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta2 = phi.norm_squared();
    let theta = theta2.sqrt();
    // sin(theta/2)/theta; its series avoids 0/0 at the identity.
    let (w, s) = if theta < SMALL_ANGLE {
        (
            1.0 - theta2 / 8.0 + theta2 * theta2 / 384.0,
            0.5 - theta2 / 48.0 + theta2 * theta2 / 3840.0,
        )
    } else {
        let half = 0.5 * theta;
        (half.cos(), half.sin() / theta)
    };
    // Normalising costs little and removes the series' last-bit error.
    UnitQuaternion::from_quaternion(Quaternion::new(w, s * phi.x, s * phi.y, s * phi.z))
}

/// The rotation `exp(hat(phi))` as a rotation matrix.
pub fn exp_matrix(phi: &Vector3<f64>) -> Rotation3<f64> {
    exp(phi).to_rotation_matrix()
}

/// The rotation vector of `q`, with angle in `[0, pi]`: `exp(log(q)) == q` up to sign of `q`.
///
/// Robust at both ends: near the identity it uses the series of `atan`, and near `pi` it uses
/// `atan2`, which stays well conditioned where `acos(w)` would not. At exactly `pi` the axis
/// sign is that of the quaternion's vector part (both signs are the same rotation).
pub fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    // q and -q are the same rotation; w >= 0 picks the angle in [0, pi].
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.vector())
    } else {
        (q.w, q.vector().into_owned())
    };
    let n2 = v.norm_squared();
    let n = n2.sqrt();
    // angle / |v| = 2 atan2(n, w) / n; for small n (then w ≈ 1) use 2/w (1 - n²/(3w²) + n⁴/(5w⁴)).
    let scale = if n < 1e-6 {
        let r2 = n2 / (w * w);
        2.0 / w * (1.0 - r2 / 3.0 + r2 * r2 / 5.0)
    } else {
        2.0 * n.atan2(w) / n
    };
    v * scale
}

/// The rotation vector of a rotation matrix (see [`log`]).
pub fn log_matrix(r: &Rotation3<f64>) -> Vector3<f64> {
    log(&UnitQuaternion::from_rotation_matrix(r))
}

/// Coefficients `a = (1 - cos θ)/θ²` and `b = (θ - sin θ)/θ³` shared by `Jl` and `Jr`.
fn jacobian_coefficients(theta: f64) -> (f64, f64) {
    let t2 = theta * theta;
    if theta < SMALL_ANGLE {
        (
            0.5 - t2 / 24.0 + t2 * t2 / 720.0,
            1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0,
        )
    } else {
        (
            (1.0 - theta.cos()) / t2,
            (theta - theta.sin()) / (t2 * theta),
        )
    }
}

/// Coefficient `c = 1/θ² - (1 + cos θ)/(2 θ sin θ)` of the inverse Jacobians.
///
/// Written as `1/θ² - 1/(2 θ tan(θ/2))`, which stays finite (→ 1/π²) at θ = π.
fn inverse_coefficient(theta: f64) -> f64 {
    let t2 = theta * theta;
    if theta < SMALL_ANGLE {
        1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    } else {
        1.0 / t2 - 1.0 / (2.0 * theta * (0.5 * theta).tan())
    }
}

/// The right Jacobian `Jr(phi)`: `exp(phi + dphi) ≈ exp(phi) * exp(Jr(phi) * dphi)`.
///
/// `Jr = I - (1 - cos θ)/θ² Φ + (θ - sin θ)/θ³ Φ²` with `Φ = hat(phi)`, `θ = |phi|`.
pub fn right_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jacobian_coefficients(phi.norm());
    let p = hat(phi);
    Matrix3::identity() - p * a + p * p * b
}

/// The left Jacobian `Jl(phi) = Jr(-phi)`: `exp(phi + dphi) ≈ exp(Jl(phi) * dphi) * exp(phi)`.
///
/// It is also the `V` matrix of the SE(3) exponential: `exp([rho; phi])` has translation
/// `Jl(phi) * rho`.
pub fn left_jacobian(phi: &Vector3<f64>) -> Matrix3<f64> {
    let (a, b) = jacobian_coefficients(phi.norm());
    let p = hat(phi);
    Matrix3::identity() + p * a + p * p * b
}

/// The inverse of [`right_jacobian`], in closed form: `log(exp(phi) exp(d)) ≈ phi + Jr⁻¹(phi) d`.
///
/// `Jr⁻¹ = I + Φ/2 + (1/θ² - (1 + cos θ)/(2 θ sin θ)) Φ²`. Singular only at θ = 2π, outside the
/// range `[0, pi]` that [`log`] returns.
pub fn right_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let c = inverse_coefficient(phi.norm());
    let p = hat(phi);
    Matrix3::identity() + p * 0.5 + p * p * c
}

/// The inverse of [`left_jacobian`]: `log(exp(d) exp(phi)) ≈ phi + Jl⁻¹(phi) d`.
pub fn left_jacobian_inv(phi: &Vector3<f64>) -> Matrix3<f64> {
    let c = inverse_coefficient(phi.norm());
    let p = hat(phi);
    Matrix3::identity() - p * 0.5 + p * p * c
}

#[cfg(test)]
mod tests;
