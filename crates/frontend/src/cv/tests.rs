use nalgebra::{Rotation2, Vector2, Vector3};
use nekton_geom::PinholeRadtan;

use super::*;
use crate::testutil::{render_polygon, test_camera};

/// The undistortion tolerance: distorted corners map back to the pinhole corners
/// within this.
const UNDISTORT_TOL_PX: f64 = 0.05;

/// cornerSubPix's error on the corners of an anti-aliased square: it is built for saddle points
/// (chessboard X-corners) and pulls an L-corner towards the dark side; measured 0.004–0.37 px
/// over rotations 0–0.7 rad and windows 2–6 px. The test pins that known bias, and that the
/// refinement converges from 0.5 px away to the same place.
const SUBPIX_L_CORNER_TOL_PX: f64 = 0.4;

/// The same camera without distortion: the ideal pinhole the undistortion targets.
fn pinhole(camera: &PinholeRadtan) -> PinholeRadtan {
    PinholeRadtan {
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        ..*camera
    }
}

#[test]
fn distorted_corners_map_back_to_pinhole_corners() {
    let camera = test_camera();
    let ideal = pinhole(&camera);
    let mut worst: f64 = 0.0;
    let mut count = 0;
    // A grid of 3-D points covering the whole image (and its corners) at several depths.
    for depth in [0.5, 2.0, 7.0] {
        for i in 0..=16 {
            for j in 0..=12 {
                let x = (f64::from(i) / 16.0 - 0.5) * 1.7 * depth;
                let y = (f64::from(j) / 12.0 - 0.5) * 1.25 * depth;
                let point = Vector3::new(x, y, depth);
                let (Some(seen), Some(want)) = (camera.project(&point), ideal.project(&point))
                else {
                    continue;
                };
                if !camera.in_image(&seen, 0.0) {
                    continue;
                }
                let got = undistort_pixels(&camera, &[seen]).expect("opencv")[0];
                let geom = camera.undistort_pixel(&seen).expect("geom undistorts");
                worst = worst.max((got - want).norm());
                assert!(
                    (got - want).norm() < UNDISTORT_TOL_PX,
                    "{seen} -> {got}, want {want}"
                );
                assert!((geom - want).norm() < 1e-6, "geom and projection agree");
                count += 1;
            }
        }
    }
    assert!(count > 300, "grid covers the image: {count}");
    assert!(
        worst < 1e-3,
        "converged OpenCV undistortion is exact: {worst}"
    );
}

#[test]
fn undistorting_tag_corners_keeps_the_library_order() {
    let camera = test_camera();
    let ideal = pinhole(&camera);
    // A tag seen obliquely near the image corner, where the distortion is strongest.
    let camera_from_tag = nekton_geom::Pose::new(
        nalgebra::UnitQuaternion::from_euler_angles(0.4, -0.3, 0.2),
        Vector3::new(-0.9, 0.6, 1.4),
    );
    let corners_in_tag = nekton_geom::tag::tag_corners_in_tag(0.25);
    let project = |cam: &PinholeRadtan| -> [Vector2<f64>; 4] {
        corners_in_tag.map(|p| {
            cam.project(&camera_from_tag.transform_point(&p))
                .expect("in front")
        })
    };
    let seen = project(&camera);
    let want = project(&ideal);
    let got = undistort_corners(&camera, &seen).expect("opencv");
    for (g, w) in got.iter().zip(&want) {
        assert!((g - w).norm() < UNDISTORT_TOL_PX, "{g} vs {w}");
    }
    assert!(
        (seen[0] - want[0]).norm() > 1.0,
        "the test exercises real distortion"
    );
}

#[test]
fn subpix_finds_anti_aliased_corners_of_a_rotated_square() {
    let centre = Vector2::new(80.3, 61.7);
    let rotation = Rotation2::new(0.3);
    let half = 28.0;
    let truth: [Vector2<f64>; 4] = [(-1.0, 1.0), (1.0, 1.0), (1.0, -1.0), (-1.0, -1.0)]
        .map(|(x, y)| centre + rotation * Vector2::new(x * half, y * half));
    let image = render_polygon(160, 128, &truth);
    let offsets = [(0.4, -0.3), (-0.35, 0.25), (0.3, 0.4), (-0.4, -0.4)];
    let start: [Vector2<f64>; 4] =
        std::array::from_fn(|i| truth[i] + Vector2::new(offsets[i].0, offsets[i].1));
    let on = SubPixConfig {
        enabled: true,
        ..SubPixConfig::default()
    };
    let refined = refine_corners(&image, &start, &on).expect("opencv");
    let from_truth = refine_corners(&image, &truth, &on).expect("opencv");
    for ((r, t), f) in refined.iter().zip(&truth).zip(&from_truth) {
        assert!(
            (r - t).norm() < SUBPIX_L_CORNER_TOL_PX,
            "refined {r} vs true {t}"
        );
        assert!((r - f).norm() < 0.01, "converges to one point: {r} vs {f}");
    }
}

#[test]
fn subpix_disabled_or_tiny_tags_leave_corners_alone() {
    let image = GrayImage::from_fn(40, 40, |_, _| 200).expect("non-empty");
    let corners =
        [(10.0, 15.0), (15.0, 15.0), (15.0, 10.0), (10.0, 10.0)].map(|(x, y)| Vector2::new(x, y));
    // 5 px tag: 0.6 of a 0.6 px cell rounds to no window.
    let on = SubPixConfig {
        enabled: true,
        ..SubPixConfig::default()
    };
    let refined = refine_corners(&image, &corners, &on).expect("ok");
    assert_eq!(refined, corners);
    let off = SubPixConfig {
        enabled: false,
        ..SubPixConfig::default()
    };
    let big = corners.map(|c| c * 2.0);
    assert_eq!(refine_corners(&image, &big, &off).expect("ok"), big);
}
