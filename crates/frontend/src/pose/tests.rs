use nalgebra::{Matrix6, UnitQuaternion, Vector2, Vector3, Vector6};
use nekton_geom::{PinholeRadtan, Pose, tag::tag_corners_in_tag};

use super::*;
use crate::testutil::{Rng, test_camera};

const TAG_SIZE: f64 = 0.25;

/// Noise-free corners give the true pose to this (metres and radians): LM converges to
/// rounding of the 8 equations.
const EXACT_TOL: f64 = 1e-6;

/// Monte Carlo samples of the covariance test.
const SAMPLES: usize = 1000;

/// Largest entry of `|L⁻¹ C L⁻ᵀ - I|`, the empirical covariance `C` whitened by the predicted
/// one `Σ = L Lᵀ`. With N = 1000 samples the sampling error of a whitened entry has standard
/// deviation sqrt(2/N) = 0.045 (diagonal) and 1/sqrt(N) = 0.032 (off-diagonal); 0.2 is > 4 σ
/// and leaves room for the first-order model's curvature at σ = 0.5 px on a ~70 px tag.
const WHITENED_TOL: f64 = 0.2;

/// Allowed gap between the mean NEES `E[eᵀ Σ⁻¹ e]` and its ideal 6: its sampling standard
/// deviation is sqrt(12/N) = 0.11, so 0.6 is > 5 σ.
const NEES_TOL: f64 = 0.6;

/// A tag 1.2 m in front of the camera, tilted 35° about x and 20° about y, off-centre so that the
/// lens distortion matters: far from the fronto-parallel pose where IPPE's two solutions merge.
fn oblique_camera_from_tag() -> Pose {
    Pose::new(
        UnitQuaternion::from_euler_angles(35f64.to_radians(), 20f64.to_radians(), 0.3),
        Vector3::new(0.25, -0.15, 1.2),
    )
}

fn project_corners(camera: &PinholeRadtan, camera_from_tag: &Pose) -> [Vector2<f64>; 4] {
    tag_corners_in_tag(TAG_SIZE).map(|p| {
        camera
            .project(&camera_from_tag.transform_point(&p))
            .expect("in front")
    })
}

#[test]
fn noise_free_corners_give_the_true_pose_and_both_ippe_solutions() {
    let camera = test_camera();
    let truth = oblique_camera_from_tag();
    let corners = project_corners(&camera, &truth);
    let config = PoseConfig::default();
    let pose = estimate_tag_pose(&camera, &corners, TAG_SIZE, &config)
        .expect("opencv")
        .expect("a solution");
    assert!(
        pose.best.camera_from_tag.approx_eq(&truth, EXACT_TOL),
        "{pose:?}"
    );
    assert!(pose.best.reprojection_rms_px < 1e-6);
    // The mirrored solution is far off in reprojection: not kept as ambiguous.
    assert!(pose.alternative.is_none(), "{:?}", pose.alternative);

    // Without LM, IPPE alone is exact on exact data as well.
    let ippe = PoseConfig {
        refine_lm: false,
        ..config
    };
    let raw = estimate_tag_pose(&camera, &corners, TAG_SIZE, &ippe)
        .expect("opencv")
        .expect("a solution");
    assert!(raw.best.camera_from_tag.approx_eq(&truth, 1e-6));
}

#[test]
fn fronto_parallel_far_tag_keeps_both_solutions() {
    // A small tag seen head-on from afar: the two IPPE solutions reproject almost equally.
    let camera = test_camera();
    let truth = Pose::new(
        UnitQuaternion::from_euler_angles(0.05, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 6.0),
    );
    let corners = project_corners(&camera, &truth);
    let ippe = PoseConfig {
        refine_lm: false,
        ..PoseConfig::default()
    };
    let pose = estimate_tag_pose(&camera, &corners, TAG_SIZE, &ippe)
        .expect("opencv")
        .expect("a solution");
    let alternative = pose.alternative.expect("ambiguous at 6 m, 16 px");
    let angle = alternative
        .camera_from_tag
        .rotation
        .angle_to(&pose.best.camera_from_tag.rotation);
    assert!(angle > 0.02, "a genuinely different tilt: {angle}");
    assert!(pose.best.camera_from_tag.approx_eq(&truth, EXACT_TOL));
    // LM pulls the mirrored solution into the true one here: one solution, not two.
    let refined = estimate_tag_pose(&camera, &corners, TAG_SIZE, &PoseConfig::default())
        .expect("opencv")
        .expect("a solution");
    if let Some(alt) = refined.alternative {
        assert!(
            !alt.camera_from_tag
                .approx_eq(&refined.best.camera_from_tag, SAME_SOLUTION_TOL)
        );
    }
}

#[test]
fn covariance_matches_the_spread_of_noisy_pnp_poses() {
    let camera = test_camera();
    let truth = oblique_camera_from_tag();
    let clean = project_corners(&camera, &truth);
    let config = PoseConfig::default();
    let sigma = config.corner_sigma_px;
    let predicted = pose_covariance(&camera, &truth, TAG_SIZE, sigma).expect("invertible");
    let predicted_inv = predicted.try_inverse().expect("invertible");

    let mut rng = Rng::new(0x5EED_0005);
    let mut errors = Vec::with_capacity(SAMPLES);
    for _ in 0..SAMPLES {
        let noisy = clean.map(|c| c + Vector2::new(rng.normal(), rng.normal()) * sigma);
        let pose = estimate_tag_pose(&camera, &noisy, TAG_SIZE, &config)
            .expect("opencv")
            .expect("a solution");
        // truth = est * exp(d)  <=>  est = truth * exp(-d): the spread of either sign is Cov(d).
        errors.push(truth.local(&pose.best.camera_from_tag));
    }
    let n = SAMPLES as f64;
    let mean: Vector6<f64> = errors.iter().sum::<Vector6<f64>>() / n;
    let empirical: Matrix6<f64> = errors
        .iter()
        .map(|e| (e - mean) * (e - mean).transpose())
        .sum::<Matrix6<f64>>()
        / (n - 1.0);
    let l = predicted.cholesky().expect("positive definite").l();
    let l_inv = l.try_inverse().expect("invertible");
    let whitened = l_inv * empirical * l_inv.transpose();
    let worst = (whitened - Matrix6::identity()).abs().max();
    let nees = errors
        .iter()
        .map(|e| (e.transpose() * predicted_inv * e)[0])
        .sum::<f64>()
        / n;
    let bias = (l_inv * mean).abs().max();
    report(&predicted, &empirical, worst, nees, bias);
    assert!(
        worst < WHITENED_TOL,
        "whitened covariance off by {worst}:\n{whitened:.3}"
    );
    assert!((nees - 6.0).abs() < NEES_TOL, "mean NEES {nees}");
    // The mean error in units of its predicted spread (sampling σ of the mean ~ 1/sqrt(N)).
    assert!(bias < 0.15, "bias {bias} σ");
}

/// The numbers for the closing note (`cargo test -- --nocapture`).
#[allow(clippy::print_stdout)]
fn report(predicted: &Matrix6<f64>, empirical: &Matrix6<f64>, worst: f64, nees: f64, bias: f64) {
    let std = |m: &Matrix6<f64>| m.diagonal().map(f64::sqrt);
    println!(
        "pose covariance over {SAMPLES} samples: predicted std {:.3e}, empirical std {:.3e}, \
         max |whitened - I| {worst:.3}, mean NEES {nees:.3} (ideal 6), max |bias| {bias:.3} σ",
        std(predicted).transpose(),
        std(empirical).transpose()
    );
}

#[test]
fn reprojection_rms_is_the_corner_rms() {
    let camera = test_camera();
    let truth = oblique_camera_from_tag();
    let mut corners = project_corners(&camera, &truth);
    corners[0].x += 2.0;
    let rms = reprojection_rms(&camera, &truth, &corners, TAG_SIZE).expect("in front");
    assert!((rms - 1.0).abs() < 1e-12, "sqrt(2² / 4) = 1: {rms}");
    let behind = Pose::from_translation(Vector3::new(0.0, 0.0, -1.0));
    assert!(reprojection_rms(&camera, &behind, &corners, TAG_SIZE).is_none());
}

/// The nalgebra LM reaches the minimum OpenCV's `solvePnPRefineLM` reaches from the same IPPE
/// start (to 1e-7: OpenCV stops a little earlier, and ours never ends at a higher cost), on noisy corners of oblique and near-frontal tags (where the polish matters), and its
/// gradient `Jᵀr` vanishes there.
#[test]
fn refine_pose_reaches_opencvs_lm_minimum() {
    use opencv::calib3d;
    use opencv::core::{self as cvcore, Mat, TermCriteria};
    use opencv::prelude::MatTrait;
    let camera = test_camera();
    let k = cv::camera_matrix(&camera).expect("K");
    let dist = cv::dist_coeffs(&camera).expect("dist");
    let object = cv::to_cv_points3(&tag_corners_in_tag(TAG_SIZE));
    let criteria = TermCriteria::new(
        cvcore::TermCriteria_COUNT + cvcore::TermCriteria_EPS,
        100,
        f64::EPSILON,
    )
    .expect("criteria");
    let column = |v: &Vector3<f64>| {
        let mut m = Mat::new_rows_cols_with_default(3, 1, cvcore::CV_64F, 0.0.into()).expect("mat");
        for i in 0..3 {
            *m.at_mut::<f64>(i32::try_from(i).unwrap()).expect("at") = v[i];
        }
        m
    };
    let mut rng = Rng::new(0x5EED_0011);
    let truths = [
        oblique_camera_from_tag(),
        Pose::new(
            UnitQuaternion::from_euler_angles(0.1, -0.05, 1.0),
            Vector3::new(-0.3, 0.2, 2.5),
        ),
    ];
    let mut compared = 0;
    let (mut most, mut total) = (0, 0);
    for truth in truths {
        for _ in 0..20 {
            let corners = project_corners(&camera, &truth)
                .map(|c| c + Vector2::new(rng.normal(), rng.normal()));
            let ippe = PoseConfig {
                refine_lm: false,
                ..PoseConfig::default()
            };
            let start = estimate_tag_pose(&camera, &corners, TAG_SIZE, &ippe)
                .expect("opencv")
                .expect("a solution")
                .best
                .camera_from_tag;
            let (ours, linearisations) = refine_pose_counted(&camera, &start, &corners, TAG_SIZE);
            most = most.max(linearisations);
            total += linearisations;
            assert_eq!(ours, refine_pose(&camera, &start, &corners, TAG_SIZE));
            let mut rvec = column(&so3::log(&start.rotation));
            let mut tvec = column(&start.translation);
            calib3d::solve_pnp_refine_lm(
                &object,
                &cv::to_cv_points(&corners),
                &k,
                &dist,
                &mut rvec,
                &mut tvec,
                criteria,
            )
            .expect("opencv lm");
            let theirs = Pose::new(
                so3::exp(&cv::vector3_from_mat(&rvec).expect("r")),
                cv::vector3_from_mat(&tvec).expect("t"),
            );
            let rms = |p: &Pose| reprojection_rms(&camera, p, &corners, TAG_SIZE).expect("rms");
            assert!(
                ours.approx_eq(&theirs, 1e-7) && rms(&ours) <= rms(&theirs) + 1e-12,
                "{ours:?} vs {theirs:?}: rms {} vs {} from {}",
                rms(&ours),
                rms(&theirs),
                rms(&start)
            );
            // Stationary: Jᵀr ≈ 0 at our minimum (it is ~1e3 px² per unit at the IPPE start).
            let mut jtr = Vector6::zeros();
            for (p, observed) in tag_corners_in_tag(TAG_SIZE).iter().zip(&corners) {
                let (pixel, d_pose, _) = camera.project_world(&ours, p).expect("in front");
                jtr += d_pose.transpose() * (observed - pixel);
            }
            assert!(jtr.norm() < 1e-5, "gradient {jtr}");
            assert!(rms(&ours) <= rms(&start) + 1e-12);
            compared += 1;
        }
    }
    assert_eq!(compared, 40);
    // It stops at the minimum instead of raising the damping there until nothing is left:
    // measured 9 linearisations a tag on average, 24 at most (without the rule: 28 and 47).
    assert!(
        total <= 12 * 40 && most <= 30,
        "{total} linearisations, {most} at most"
    );
}
