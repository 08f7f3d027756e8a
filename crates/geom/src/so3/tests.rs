use super::*;
use crate::numdiff::{assert_jacobian_close, numeric_jacobian};
use proptest::prelude::*;
use std::f64::consts::PI;

/// Round trips are exact up to a few ulps of the O(1) quantities involved.
const ROUNDTRIP_TOL: f64 = 1e-12;

/// Rotation vectors with norm up to sqrt(3)·1.8 ≈ 3.12 < π, so `log` returns them unchanged.
fn rotation_vector() -> impl Strategy<Value = Vector3<f64>> {
    [-1.8..1.8f64, -1.8..1.8f64, -1.8..1.8f64].prop_map(|[x, y, z]| Vector3::new(x, y, z))
}

/// Rotation vectors kept away from π (norm ≤ 2.1) so numeric `log` of perturbed products does
/// not wrap around.
fn moderate_rotation_vector() -> impl Strategy<Value = Vector3<f64>> {
    [-1.2..1.2f64, -1.2..1.2f64, -1.2..1.2f64].prop_map(|[x, y, z]| Vector3::new(x, y, z))
}

fn quaternion_close(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, tol: f64) -> bool {
    a.angle_to(b) <= tol
}

/// Angles straddling the Taylor threshold and the identity, plus a generic one.
fn special_vectors() -> Vec<Vector3<f64>> {
    let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
    [
        0.0,
        1e-12,
        1e-7,
        0.5 * SMALL_ANGLE,
        0.999 * SMALL_ANGLE,
        1.001 * SMALL_ANGLE,
        0.3,
        2.0,
        3.0,
    ]
    .iter()
    .map(|t| axis * *t)
    .collect()
}

#[test]
fn hat_is_cross_product_and_vee_inverts_it() {
    let v = Vector3::new(0.1, -2.0, 3.5);
    let w = Vector3::new(-1.0, 0.4, 0.7);
    assert!((hat(&v) * w - v.cross(&w)).norm() < ROUNDTRIP_TOL);
    assert_eq!(vee(&hat(&v)), v);
}

#[test]
fn exp_matches_nalgebra_axis_angle() {
    for phi in special_vectors() {
        let ours = exp(&phi);
        let theirs = UnitQuaternion::from_scaled_axis(phi);
        assert!(
            quaternion_close(&ours, &theirs, ROUNDTRIP_TOL),
            "phi = {phi}"
        );
    }
}

#[test]
fn log_is_robust_near_zero_and_pi() {
    for phi in special_vectors() {
        assert!(
            (log(&exp(&phi)) - phi).norm() < ROUNDTRIP_TOL,
            "phi = {phi}"
        );
    }
    let axis = Vector3::new(1.0, 2.0, -2.0).normalize();
    for eps in [0.0, 1e-12, 1e-8, 1e-4] {
        let phi = axis * (PI - eps);
        let back = log(&exp(&phi));
        assert!((back - phi).norm() < 1e-9, "pi - {eps}: {back} vs {phi}");
    }
    // Past π the angle wraps to the short way round, same rotation.
    let phi = axis * (PI + 0.1);
    let back = log(&exp(&phi));
    assert!((back.norm() - (PI - 0.1)).abs() < ROUNDTRIP_TOL);
    assert!(quaternion_close(&exp(&back), &exp(&phi), ROUNDTRIP_TOL));
    // The sign of the quaternion does not matter.
    let q = exp(&Vector3::new(0.2, 0.1, -0.3));
    let minus_q = UnitQuaternion::new_unchecked(-q.into_inner());
    assert!((log(&q) - log(&minus_q)).norm() < ROUNDTRIP_TOL);
}

#[test]
fn jacobian_relations_hold() {
    for phi in special_vectors() {
        let jr = right_jacobian(&phi);
        let jl = left_jacobian(&phi);
        let r = exp_matrix(&phi).into_inner();
        assert!((jl - right_jacobian(&-phi)).norm() < ROUNDTRIP_TOL);
        assert!((jl - r * jr).norm() < 1e-12, "Jl = R Jr at {phi}");
        assert!((jr * right_jacobian_inv(&phi) - Matrix3::identity()).norm() < 1e-12);
        assert!((jl * left_jacobian_inv(&phi) - Matrix3::identity()).norm() < 1e-12);
    }
}

/// Central differences of the defining relations, at angles on both sides of `SMALL_ANGLE`.
fn check_jacobians_numerically(phi: &Vector3<f64>) {
    let q = exp(phi);
    // Jr: exp(phi)⁻¹ exp(phi + d) = exp(Jr d).
    let numeric = numeric_jacobian(|d| log(&(q.inverse() * exp(&(phi + d)))), &Vector3::zeros());
    assert_jacobian_close("so3 Jr", &right_jacobian(phi), &numeric);
    // Jl: exp(phi + d) exp(phi)⁻¹ = exp(Jl d).
    let numeric = numeric_jacobian(|d| log(&(exp(&(phi + d)) * q.inverse())), &Vector3::zeros());
    assert_jacobian_close("so3 Jl", &left_jacobian(phi), &numeric);
    // Jr⁻¹: log(exp(phi) exp(d)) = phi + Jr⁻¹ d.
    let numeric = numeric_jacobian(|d| log(&(q * exp(d))), &Vector3::zeros());
    assert_jacobian_close("so3 Jr^-1", &right_jacobian_inv(phi), &numeric);
    // Jl⁻¹: log(exp(d) exp(phi)) = phi + Jl⁻¹ d.
    let numeric = numeric_jacobian(|d| log(&(exp(d) * q)), &Vector3::zeros());
    assert_jacobian_close("so3 Jl^-1", &left_jacobian_inv(phi), &numeric);
}

#[test]
fn jacobians_match_central_differences_at_special_angles() {
    for phi in special_vectors().into_iter().filter(|p| p.norm() < 2.5) {
        check_jacobians_numerically(&phi);
    }
}

proptest! {
    #[test]
    fn exp_log_round_trip(phi in rotation_vector()) {
        prop_assert!((log(&exp(&phi)) - phi).norm() < 1e-10);
    }

    #[test]
    fn log_exp_round_trip(axis in rotation_vector(), angle in 0.0..PI) {
        prop_assume!(axis.norm() > 1e-3);
        let q = UnitQuaternion::from_scaled_axis(axis.normalize() * angle);
        prop_assert!(quaternion_close(&exp(&log(&q)), &q, ROUNDTRIP_TOL));
    }

    #[test]
    fn inverse_composes_to_identity(phi in rotation_vector()) {
        let q = exp(&phi);
        prop_assert!(log(&(q * q.inverse())).norm() < ROUNDTRIP_TOL);
        prop_assert!((log(&q.inverse()) + phi).norm() < 1e-10);
    }

    /// The SO(3) adjoint is the rotation itself: R exp(w) Rᵀ = exp(R w).
    #[test]
    fn adjoint_identity(phi in rotation_vector(), w in moderate_rotation_vector()) {
        let q = exp(&phi);
        let lhs = q * exp(&w) * q.inverse();
        let rhs = exp(&(q * w));
        prop_assert!(quaternion_close(&lhs, &rhs, 1e-12));
    }

    #[test]
    fn jacobians_match_central_differences(phi in moderate_rotation_vector()) {
        check_jacobians_numerically(&phi);
    }
}

/// The series just below `SMALL_ANGLE` agree with the closed forms evaluated there (whose
/// cancellation error at θ ≈ 0.01 is ~1e-11 relative), which pins every series coefficient.
#[test]
fn series_match_closed_forms_below_the_threshold() {
    let theta = 0.9 * SMALL_ANGLE;
    let t2 = theta * theta;
    let (a, b) = jacobian_coefficients(theta);
    assert!((a - (1.0 - theta.cos()) / t2).abs() < 1e-10);
    assert!((b - (theta - theta.sin()) / (t2 * theta)).abs() < 1e-10);
    let c = inverse_coefficient(theta);
    let closed = 1.0 / t2 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin());
    assert!((c - closed).abs() < 1e-8, "{c} vs {closed}");
    // The tan form used above the threshold equals the textbook form, and is finite at π.
    let theta = 2.0;
    assert!(
        (inverse_coefficient(theta)
            - (1.0 / 4.0 - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())))
        .abs()
            < 1e-15
    );
    assert!((inverse_coefficient(PI) - 1.0 / (PI * PI)).abs() < 1e-15);
}
