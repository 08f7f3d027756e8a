use super::*;
use crate::numdiff::{assert_jacobian_close, numeric_jacobian};
use nalgebra::{SVector, Vector6};
use proptest::prelude::*;

/// Undistortion round trips must be this close (pixels, and normalized units): Newton stops at
/// 1e-12 normalized, i.e. ~4e-10 px at fx ≈ 381 worst case; typically far better.
const UNDISTORT_ROUNDTRIP_TOL: f64 = 1e-10;

/// Realistic barrel distortion for an 80° lens (the scenario's example).
const DISTORTION: [f64; 4] = [-0.28, 0.07, 1e-3, -5e-4];

fn camera() -> PinholeRadtan {
    PinholeRadtan::from_hfov(640, 480, 80.0, DISTORTION)
}

/// A camera with unequal focal lengths and an off-centre principal point, so that Jacobian
/// tests catch swapped fx/fy or cx/cy.
fn asymmetric_camera() -> PinholeRadtan {
    PinholeRadtan {
        fx: 390.0,
        fy: 370.0,
        cx: 331.0,
        cy: 228.5,
        ..camera()
    }
}

fn intrinsics_vector(c: &PinholeRadtan) -> SVector<f64, 8> {
    SVector::<f64, 8>::from([c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2])
}

fn with_intrinsics(c: &PinholeRadtan, v: &SVector<f64, 8>) -> PinholeRadtan {
    PinholeRadtan {
        fx: v[0],
        fy: v[1],
        cx: v[2],
        cy: v[3],
        k1: v[4],
        k2: v[5],
        p1: v[6],
        p2: v[7],
        ..*c
    }
}

#[test]
fn from_hfov_gives_square_pixels_centred() {
    let c = camera();
    let f = 320.0 / 40f64.to_radians().tan();
    assert!(
        (c.fx - f).abs() < 1e-12 && (c.fy - f).abs() < 1e-12,
        "fx = {}",
        c.fx
    );
    assert_eq!((c.cx, c.cy), (320.0, 240.0));
    assert!((c.hfov_deg() - 80.0).abs() < 1e-12);
    // vfov = 2 atan(240 / f).
    assert!((c.vfov_deg() - 2.0 * (240.0 / f).atan().to_degrees()).abs() < 1e-12);
    assert_eq!(c.distortion(), DISTORTION);
}

#[test]
fn pixel_convention_is_continuous() {
    let c = camera();
    // The optical axis hits the exact image centre, the corner shared by pixels 319 and 320.
    let centre = c.project(&Vector3::new(0.0, 0.0, 2.0)).expect("in front");
    assert_eq!(centre, Vector2::new(320.0, 240.0));
    // +x_C is image right, +y_C is image down.
    let right_down = c.project(&Vector3::new(0.1, 0.1, 2.0)).expect("in front");
    assert!(right_down.x > 320.0 && right_down.y > 240.0);
    // OpenCV's centre of pixel 0 is 0.0, ours is 0.5.
    assert_eq!(to_opencv_pixel(&Vector2::new(0.5, 0.5)), Vector2::zeros());
    assert_eq!(
        from_opencv_pixel(&Vector2::new(319.5, 239.5)),
        Vector2::new(320.0, 240.0)
    );
    let k = c.opencv_camera_matrix();
    assert_eq!((k[(0, 2)], k[(1, 2)], k[(2, 2)]), (319.5, 239.5, 1.0));
    // in_image is half-open on [0, width) x [0, height).
    assert!(c.in_image(&Vector2::new(0.0, 0.0), 0.0));
    assert!(c.in_image(&Vector2::new(639.999, 479.999), 0.0));
    assert!(!c.in_image(&Vector2::new(640.0, 10.0), 0.0));
    assert!(!c.in_image(&Vector2::new(10.0, -0.001), 0.0));
    assert!(!c.in_image(&Vector2::new(5.0, 100.0), 8.0));
    assert!(c.in_image(&Vector2::new(8.0, 100.0), 8.0));
}

#[test]
fn project_rejects_points_behind_or_on_the_camera_plane() {
    let c = camera();
    assert!(c.project(&Vector3::new(0.1, 0.1, 0.0)).is_none());
    assert!(c.project(&Vector3::new(0.1, 0.1, -1.0)).is_none());
    assert!(c.project(&Vector3::new(0.1, 0.1, 1e-10)).is_none());
    assert!(c.project(&Vector3::new(f64::NAN, 0.1, 1.0)).is_none());
    assert!(
        c.project_with_jacobians(&Vector3::new(0.0, 0.0, -1.0))
            .is_none()
    );
    let behind = Pose::from_translation(Vector3::new(0.0, 0.0, -5.0));
    assert!(
        c.project_world(&behind, &Vector3::new(0.0, 0.0, 1.0))
            .is_none()
    );
}

#[test]
fn unproject_inverts_project() {
    let c = camera();
    let p = Vector3::new(0.7, -0.4, 1.3);
    let ray = c
        .unproject(&c.project(&p).expect("in front"))
        .expect("undistortable");
    assert!((ray - p / p.z).norm() < 1e-12);
    assert_eq!(ray.z, 1.0);
}

/// Points whose normalized coordinates span the undistorted image and a bit beyond.
fn sample_normalized_points() -> Vec<Vector2<f64>> {
    let mut points = Vec::new();
    for i in -10..=10 {
        for j in -10..=10 {
            points.push(Vector2::new(0.09 * f64::from(i), 0.07 * f64::from(j)));
        }
    }
    points
}

#[test]
fn distort_jacobian_matches_central_differences() {
    for c in [camera(), asymmetric_camera()] {
        for xn in sample_normalized_points().into_iter().step_by(7) {
            let numeric = numeric_jacobian(|x| c.distort(x), &xn);
            assert_jacobian_close("distort", &c.distort_jacobian(&xn), &numeric);
        }
    }
}

#[test]
fn distort_matches_opencv_formula_at_a_known_point() {
    // Hand evaluation of OpenCV's projectPoints model at xn = (0.3, -0.2): r² = 0.13.
    let c = camera();
    let (x, y, r2) = (0.3, -0.2, 0.13);
    let radial = 1.0 - 0.28 * r2 + 0.07 * r2 * r2;
    let expected = Vector2::new(
        x * radial + 2.0 * 1e-3 * x * y - 5e-4 * (r2 + 2.0 * x * x),
        y * radial + 1e-3 * (r2 + 2.0 * y * y) - 2.0 * 5e-4 * x * y,
    );
    assert!((c.distort(&Vector2::new(x, y)) - expected).norm() < 1e-15);
}

#[test]
fn undistort_round_trips_over_the_whole_image() {
    let c = camera();
    // Every 4th pixel boundary of the distorted image, edges and corners included.
    let mut worst = 0.0f64;
    for i in (0..=c.width).step_by(4) {
        for j in (0..=c.height).step_by(4) {
            let pixel = Vector2::new(f64::from(i), f64::from(j));
            let ideal = c.undistort_pixel(&pixel).expect("undistortable");
            worst = worst.max((c.distort_pixel(&ideal) - pixel).norm());
        }
    }
    assert!(
        worst < UNDISTORT_ROUNDTRIP_TOL,
        "worst pixel round trip {worst:e}"
    );
}

#[test]
fn distort_then_undistort_returns_the_point() {
    for c in [camera(), asymmetric_camera()] {
        for xn in sample_normalized_points() {
            let back = c
                .undistort_normalized(&c.distort(&xn))
                .expect("undistortable");
            assert!(
                (back - xn).norm() < UNDISTORT_ROUNDTRIP_TOL,
                "{xn} -> {back}"
            );
        }
    }
}

#[test]
fn undistort_rejects_folded_or_invalid_input() {
    let c = camera();
    assert!(
        c.undistort_normalized(&Vector2::new(f64::NAN, 0.0))
            .is_none()
    );
    // A strongly folding lens: r_d = r (1 - 0.5 r²) peaks at r_d ≈ 0.544; beyond it no root.
    let folding = PinholeRadtan {
        k1: -0.5,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        ..c
    };
    assert!(
        folding
            .undistort_normalized(&Vector2::new(0.7, 0.0))
            .is_none()
    );
    assert!(
        folding
            .undistort_normalized(&Vector2::new(0.3, 0.0))
            .is_some()
    );
}

#[test]
fn project_jacobians_match_central_differences() {
    for c in [camera(), asymmetric_camera()] {
        for p in [
            Vector3::new(0.3, -0.2, 1.5),
            Vector3::new(-1.1, 0.8, 2.0),
            Vector3::new(0.0, 0.0, 0.7),
        ] {
            let (pixel, d_point, d_intr) = c.project_with_jacobians(&p).expect("in front");
            assert_eq!(Some(pixel), c.project(&p));
            let f = |q: &Vector3<f64>| c.project(q).expect("in front");
            assert_jacobian_close("d pixel / d point", &d_point, &numeric_jacobian(f, &p));
            let f = |v: &SVector<f64, 8>| with_intrinsics(&c, v).project(&p).expect("in front");
            let numeric = numeric_jacobian(f, &intrinsics_vector(&c));
            assert_jacobian_close("d pixel / d intrinsics", &d_intr, &numeric);
        }
    }
}

fn check_project_world(c: &PinholeRadtan, camera_from_world: &Pose, point: &Vector3<f64>) {
    let (pixel, d_pose, d_point) = c.project_world(camera_from_world, point).expect("in front");
    let direct = c.project(&camera_from_world.transform_point(point));
    assert_eq!(Some(pixel), direct);
    let f = |d: &Vector6<f64>| {
        c.project(&camera_from_world.retract(d).transform_point(point))
            .expect("in front")
    };
    assert_jacobian_close(
        "d pixel / d pose",
        &d_pose,
        &numeric_jacobian(f, &Vector6::zeros()),
    );
    let f = |q: &Vector3<f64>| {
        c.project(&camera_from_world.transform_point(q))
            .expect("in front")
    };
    assert_jacobian_close(
        "d pixel / d world point",
        &d_point,
        &numeric_jacobian(f, point),
    );
}

#[test]
fn project_world_jacobians_match_central_differences() {
    // A downward camera 2.5 m above the seabed, robot yawed and slightly rolled.
    let world_from_body = Pose::exp(&Vector6::new(3.0, -2.0, -7.5, 0.05, -0.03, 0.8));
    let body_from_camera = body_from_camera_down(Vector3::new(0.2, 0.0, -0.1));
    let camera_from_world = (world_from_body * body_from_camera).inverse();
    let below = world_from_body.transform_point(&Vector3::new(0.4, -0.3, -2.5));
    check_project_world(&asymmetric_camera(), &camera_from_world, &below);
}

#[test]
fn body_from_camera_down_is_the_documented_mount() {
    let offset = Vector3::new(0.3, -0.1, -0.2);
    let body_from_camera = body_from_camera_down(offset);
    let r = body_from_camera.rotation_matrix();
    assert!((r.determinant() - 1.0).abs() < 1e-15, "proper rotation");
    assert!(
        (r.column(0) - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-15,
        "x_C = -y_B"
    );
    assert!(
        (r.column(1) - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15,
        "y_C = -x_B"
    );
    assert!(
        (r.column(2) - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-15,
        "z_C = -z_B"
    );
    assert_eq!(body_from_camera.translation, offset);
    // A point ahead of and below the robot appears in the upper half of the image (image-up is
    // forward).
    let c = camera();
    let ahead_below = Vector3::new(1.0, offset.y, -3.0);
    let pixel = c
        .project(&body_from_camera.inverse().transform_point(&ahead_below))
        .expect("in front");
    assert!(pixel.y < c.cy && (pixel.x - c.cx).abs() < 1.0, "{pixel}");
    // A point to the robot's left appears on the image's left.
    let left_below = Vector3::new(offset.x, 1.0, -3.0);
    let pixel = c
        .project(&body_from_camera.inverse().transform_point(&left_below))
        .expect("in front");
    assert!(pixel.x < c.cx, "{pixel}");
}

#[test]
fn serde_round_trip_and_unknown_fields_rejected() {
    let c = asymmetric_camera();
    let json = serde_json::to_string(&c).expect("serialise");
    let back: PinholeRadtan = serde_json::from_str(&json).expect("deserialise");
    assert_eq!(back, c);
    let with_extra = json.replacen('{', r#"{"k3":0.0,"#, 1);
    assert!(serde_json::from_str::<PinholeRadtan>(&with_extra).is_err());
}

proptest! {
    #[test]
    fn project_world_jacobians_random(
        xi in [-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -0.5..0.5f64, -0.5..0.5f64, -0.5..0.5f64],
        xy in [-0.8..0.8f64, -0.6..0.6f64],
        depth in 0.5..6.0f64,
    ) {
        let camera_from_world = Pose::exp(&Vector6::from(xi));
        // A point in front of the camera at normalized (x, y), mapped to the world.
        let point_in_camera = Vector3::new(xy[0] * depth, xy[1] * depth, depth);
        let point = camera_from_world.inverse().transform_point(&point_in_camera);
        check_project_world(&camera(), &camera_from_world, &point);
    }
}
