use super::*;
use crate::numdiff::{assert_jacobian_close, numeric_jacobian};
use proptest::prelude::*;

/// Round trips of O(1) poses are exact up to a few ulps times the condition of `Jl⁻¹`.
const ROUNDTRIP_TOL: f64 = 1e-9;

/// Tangent vectors with `|phi| < pi` (components up to 1.8 give at most 3.12) and translations
/// of a few metres.
fn tangent() -> impl Strategy<Value = Vector6<f64>> {
    (
        [-3.0..3.0f64, -3.0..3.0f64, -3.0..3.0f64],
        [-1.8..1.8f64, -1.8..1.8f64, -1.8..1.8f64],
    )
        .prop_map(|([a, b, c], [d, e, f])| Vector6::new(a, b, c, d, e, f))
}

/// Tangent vectors kept away from `|phi| = pi` for numeric Jacobians of `log`.
fn moderate_tangent() -> impl Strategy<Value = Vector6<f64>> {
    (
        [-2.0..2.0f64, -2.0..2.0f64, -2.0..2.0f64],
        [-1.2..1.2f64, -1.2..1.2f64, -1.2..1.2f64],
    )
        .prop_map(|([a, b, c], [d, e, f])| Vector6::new(a, b, c, d, e, f))
}

fn pose() -> impl Strategy<Value = Pose> {
    tangent().prop_map(|xi| Pose::exp(&xi))
}

/// Rotation angles straddling the Taylor threshold of `Q`, and the identity.
fn special_tangents() -> Vec<Vector6<f64>> {
    let axis = Vector3::new(-0.2, 0.9, 0.4).normalize();
    let rho = Vector3::new(0.7, -1.3, 2.1);
    [
        0.0,
        1e-9,
        0.5 * SMALL_ANGLE,
        0.999 * SMALL_ANGLE,
        1.001 * SMALL_ANGLE,
        0.7,
        2.0,
    ]
    .iter()
    .map(|t| join(&rho, &(axis * *t)))
    .collect()
}

fn check_jacobians_numerically(xi: &Vector6<f64>) {
    let t = Pose::exp(xi);
    let t_inv = t.inverse();
    let zero = Vector6::zeros();
    let numeric = numeric_jacobian(|d| (t_inv * Pose::exp(&(xi + d))).log(), &zero);
    assert_jacobian_close("se3 Jr", &Pose::right_jacobian(xi), &numeric);
    let numeric = numeric_jacobian(|d| (Pose::exp(&(xi + d)) * t_inv).log(), &zero);
    assert_jacobian_close("se3 Jl", &Pose::left_jacobian(xi), &numeric);
    let numeric = numeric_jacobian(|d| (t * Pose::exp(d)).log(), &zero);
    assert_jacobian_close("se3 Jr^-1", &Pose::right_jacobian_inv(xi), &numeric);
    let numeric = numeric_jacobian(|d| (Pose::exp(d) * t).log(), &zero);
    assert_jacobian_close("se3 Jl^-1", &Pose::left_jacobian_inv(xi), &numeric);
}

#[test]
fn jacobians_match_central_differences_at_special_angles() {
    for xi in special_tangents() {
        check_jacobians_numerically(&xi);
    }
}

#[test]
fn jacobians_times_inverses_are_identity() {
    for xi in special_tangents() {
        let eye = Matrix6::identity();
        assert!((Pose::left_jacobian(&xi) * Pose::left_jacobian_inv(&xi) - eye).norm() < 1e-12);
        assert!((Pose::right_jacobian(&xi) * Pose::right_jacobian_inv(&xi) - eye).norm() < 1e-12);
    }
}

#[test]
fn exp_of_pure_translation_and_pure_rotation() {
    let t = Pose::exp(&Vector6::new(1.0, 2.0, 3.0, 0.0, 0.0, 0.0));
    assert!(t.approx_eq(&Pose::from_translation(Vector3::new(1.0, 2.0, 3.0)), 1e-15));
    let phi = Vector3::new(0.0, 0.0, 0.5);
    let r = Pose::exp(&join(&Vector3::zeros(), &phi));
    assert!(r.approx_eq(&Pose::from_rotation(so3::exp(&phi)), 1e-15));
}

#[test]
fn composition_reads_right_to_left() {
    // world_from_body: body at (1, 0, 0) yawed +90°; body_from_camera: camera 0.5 m forward.
    let world_from_body = Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2),
        Vector3::new(1.0, 0.0, 0.0),
    );
    let body_from_camera = Pose::from_translation(Vector3::new(0.5, 0.0, 0.0));
    let world_from_camera = world_from_body * body_from_camera;
    // Forward of the body is +y of the world, so the camera sits at (1, 0.5, 0).
    assert!((world_from_camera.translation - Vector3::new(1.0, 0.5, 0.0)).norm() < 1e-15);
    let p = Vector3::new(0.1, 0.2, 0.3);
    let direct = world_from_body.transform_point(&body_from_camera.transform_point(&p));
    assert!((world_from_camera.transform_point(&p) - direct).norm() < 1e-15);
}

#[test]
fn matrix4_round_trip_and_rejections() {
    let t = Pose::exp(&Vector6::new(0.3, -0.2, 1.0, 0.4, -0.1, 2.0));
    let m = t.to_matrix4();
    let back = Pose::from_matrix4(&m).expect("a rigid transform");
    assert!(back.approx_eq(&t, 1e-14));
    assert!(Pose::from_isometry(&t.to_isometry()).approx_eq(&t, 1e-15));

    let mut scaled = m;
    scaled[(0, 0)] *= 1.01;
    assert!(matches!(
        Pose::from_matrix4(&scaled),
        Err(GeomError::NotOrthonormal { .. })
    ));
    let mut reflected = m;
    for r in 0..3 {
        reflected[(r, 2)] = -reflected[(r, 2)];
    }
    assert!(matches!(
        Pose::from_matrix4(&reflected),
        Err(GeomError::Reflection { .. })
    ));
    let mut projective = m;
    projective[(3, 0)] = 0.1;
    assert!(matches!(
        Pose::from_matrix4(&projective),
        Err(GeomError::NotHomogeneous { .. })
    ));
    let mut nan = m;
    nan[(1, 3)] = f64::NAN;
    assert_eq!(Pose::from_matrix4(&nan), Err(GeomError::NonFinite));
    // Rounding to 9 digits, as in a YAML file, is accepted and re-orthonormalised.
    let rounded = m.map(|x| (x * 1e9).round() / 1e9);
    let back = Pose::from_matrix4(&rounded).expect("rounded rigid transform");
    assert!((back.rotation.norm() - 1.0).abs() < 1e-15);
    assert!(back.approx_eq(&t, 1e-8));
}

#[test]
fn serde_round_trip() {
    let t = Pose::exp(&Vector6::new(0.3, -0.2, 1.0, 0.4, -0.1, 2.0));
    let json = serde_json::to_string(&t).expect("serialise");
    let back: Pose = serde_json::from_str(&json).expect("deserialise");
    // serde_json's default float parsing may differ from the printed value in the last bit.
    assert!(back.approx_eq(&t, 1e-15), "{json}");
    // nalgebra's layout: quaternion as [x, y, z, w].
    let identity = serde_json::to_string(&Pose::identity()).expect("serialise");
    assert_eq!(
        identity,
        r#"{"rotation":[0.0,0.0,0.0,1.0],"translation":[0.0,0.0,0.0]}"#
    );
}

#[test]
fn transform_point_jacobians_match_central_differences() {
    let t = Pose::exp(&Vector6::new(0.3, -0.2, 1.0, 0.4, -0.1, 2.0));
    let p = Vector3::new(0.5, -1.5, 4.0);
    let (y, d_pose, d_point) = t.transform_point_with_jacobians(&p);
    assert_eq!(y, t.transform_point(&p));
    let numeric = numeric_jacobian(|d| t.retract(d).transform_point(&p), &Vector6::zeros());
    assert_jacobian_close("d(Tp)/dT", &d_pose, &numeric);
    let numeric = numeric_jacobian(|q| t.transform_point(q), &p);
    assert_jacobian_close("d(Tp)/dp", &d_point, &numeric);
}

proptest! {
    #[test]
    fn exp_log_round_trip(t in pose()) {
        prop_assert!(Pose::exp(&t.log()).approx_eq(&t, ROUNDTRIP_TOL));
    }

    #[test]
    fn log_exp_round_trip(xi in tangent()) {
        prop_assert!((Pose::exp(&xi).log() - xi).norm() < ROUNDTRIP_TOL);
    }

    #[test]
    fn inverse_composes_to_identity(t in pose()) {
        prop_assert!((t * t.inverse()).approx_eq(&Pose::identity(), ROUNDTRIP_TOL));
        prop_assert!((t.inverse() * t).approx_eq(&Pose::identity(), ROUNDTRIP_TOL));
        prop_assert!((t.to_matrix4() * t.inverse().to_matrix4() - Matrix4::identity()).norm() < 1e-12);
    }

    #[test]
    fn composition_matches_matrices(a in pose(), b in pose()) {
        let product = (a * b).to_matrix4();
        prop_assert!((product - a.to_matrix4() * b.to_matrix4()).norm() < 1e-12);
    }

    #[test]
    fn adjoint_identity(t in pose(), xi in moderate_tangent()) {
        let lhs = t * Pose::exp(&xi) * t.inverse();
        let rhs = Pose::exp(&(t.adjoint() * xi));
        prop_assert!(lhs.approx_eq(&rhs, ROUNDTRIP_TOL));
        // Ad(T⁻¹) = Ad(T)⁻¹.
        prop_assert!((t.adjoint() * t.inverse().adjoint() - Matrix6::identity()).norm() < 1e-12);
    }

    #[test]
    fn retract_and_local_are_inverse(t in pose(), d in moderate_tangent()) {
        let moved = t.retract(&d);
        prop_assert!((t.local(&moved) - d).norm() < ROUNDTRIP_TOL);
    }

    #[test]
    fn jacobians_match_central_differences(xi in moderate_tangent()) {
        check_jacobians_numerically(&xi);
    }
}

/// Barfoot's closed-form `Q` just below `SMALL_ANGLE`, where `q_matrix` uses its series.
#[test]
fn q_series_matches_closed_form_below_the_threshold() {
    let phi = Vector3::new(0.3, -0.5, 0.8).normalize() * (0.9 * SMALL_ANGLE);
    let rho = Vector3::new(0.7, -1.3, 2.1);
    let theta = phi.norm();
    let (s, c) = theta.sin_cos();
    let (p, r) = (hat(&phi), hat(&rho));
    let closed = r * 0.5
        + (p * r + r * p + p * r * p) * ((theta - s) / theta.powi(3))
        + (p * p * r + r * p * p - p * r * p * 3.0)
            * ((theta.powi(2) + 2.0 * c - 2.0) / (2.0 * theta.powi(4)))
        + (p * r * p * p + p * p * r * p)
            * ((2.0 * theta - 3.0 * s + theta * c) / (2.0 * theta.powi(5)));
    assert!((q_matrix(&rho, &phi) - closed).norm() < 1e-9);
}
