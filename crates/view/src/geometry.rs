//! The geometry a recording draws: where a map landmark's corners project in a frame, how far
//! the estimate's uncertainty spreads them (the gates), and the pose NEES.
//!
//! Everything here is pure and tested without rerun.

use nalgebra::{Matrix2, Matrix3, Matrix6, SMatrix, SVector, Vector2, Vector3, Vector6};
use nekton_geom::Pose;
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::chi2::CHI2_2DOF_99;
use nekton_geom::se3::pose_error;
use nekton_geom::so3;
use nekton_geom::tag::tag_corners_in_tag;

/// Points on each gate ellipse's outline.
pub const GATE_POINTS: usize = 32;

/// A map landmark as the recording uses it: its pose and the marginal variances of its
/// position (`map/landmarks.csv`'s `sxx, syy, szz`), both in the frame the robot's pose is in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapTag {
    /// `T_frame_T`.
    pub frame_from_tag: Pose,
    /// Covariance of the tag's position, m².
    pub position_covariance: Matrix3<f64>,
}

/// The estimate at one frame: `T_frame_B` and the 6×6 covariance of `covariance.csv`
/// (position in the frame; rotation as a right perturbation in B).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseEstimate {
    /// `T_frame_B`.
    pub frame_from_body: Pose,
    /// The pose error's covariance.
    pub covariance: Matrix6<f64>,
}

/// One predicted corner: the pixel and its 2×2 covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedCorner {
    /// Distorted pixel, Nekton's convention (pixel centres at +0.5).
    pub pixel: Vector2<f64>,
    /// Covariance of the pixel from the pose's and the landmark's uncertainty, px².
    pub covariance: Matrix2<f64>,
}

/// The body pose moved by the covariance convention's error `[δp; δφ]`: `p + δp`, `R exp(δφ)`.
fn perturbed(pose: &Pose, delta: &Vector6<f64>) -> Pose {
    let dp = Vector3::new(delta[0], delta[1], delta[2]);
    let dphi = Vector3::new(delta[3], delta[4], delta[5]);
    Pose::new(pose.rotation * so3::exp(&dphi), pose.translation + dp)
}

/// Step of the central differences: 1 µm or 1 µrad, where the projection is smooth and the
/// rounding error (~1e-16 · 1e3 px / 1e-6) is far below a pixel's thousandth.
const STEP: f64 = 1e-6;

/// `d f / d δ` at δ = 0 by central differences.
fn central_difference(f: impl Fn(&SVector<f64, 9>) -> Vector2<f64>) -> SMatrix<f64, 2, 9> {
    let mut jac = SMatrix::<f64, 2, 9>::zeros();
    for i in 0..9 {
        let mut d = SVector::<f64, 9>::zeros();
        d[i] = STEP;
        jac.set_column(i, &((f(&d) - f(&-d)) / (2.0 * STEP)));
    }
    jac
}

/// The tag's four corners projected into the camera at `estimate`, each with the covariance
/// that the pose's and the tag position's uncertainty give it (first order, by central
/// differences, the two independent: the files hold no cross-covariance). `None` if a corner is
/// not in front of the camera.
pub fn predict_corners(
    camera: &PinholeRadtan,
    body_from_camera: &Pose,
    estimate: &PoseEstimate,
    tag: &MapTag,
    tag_size_m: f64,
) -> Option<[PredictedCorner; 4]> {
    let camera_from_body = body_from_camera.inverse();
    let mut out = [PredictedCorner {
        pixel: Vector2::zeros(),
        covariance: Matrix2::zeros(),
    }; 4];
    let mut joint = SMatrix::<f64, 9, 9>::zeros();
    joint
        .fixed_view_mut::<6, 6>(0, 0)
        .copy_from(&estimate.covariance);
    joint
        .fixed_view_mut::<3, 3>(6, 6)
        .copy_from(&tag.position_covariance);
    for (slot, corner_in_tag) in out.iter_mut().zip(tag_corners_in_tag(tag_size_m)) {
        let corner = tag.frame_from_tag.transform_point(&corner_in_tag);
        let project = |d: &SVector<f64, 9>| -> Option<Vector2<f64>> {
            let pose = perturbed(
                &estimate.frame_from_body,
                &Vector6::new(d[0], d[1], d[2], d[3], d[4], d[5]),
            );
            let point = corner + Vector3::new(d[6], d[7], d[8]);
            let in_camera =
                camera_from_body.transform_point(&pose.inverse().transform_point(&point));
            camera.project(&in_camera)
        };
        let pixel = project(&SVector::zeros())?;
        // Every perturbation is at most ~1e-6 of a metre or radian: a corner in front of the
        // camera stays in front, so the fallback to the unperturbed pixel is never taken for
        // a corner that projected.
        let jac = central_difference(|d| project(d).unwrap_or(pixel));
        *slot = PredictedCorner {
            pixel,
            covariance: jac * joint * jac.transpose(),
        };
    }
    Some(out)
}

/// The outline of the 99% ellipse of a 2-D Gaussian (`(x−μ)ᵀ Σ⁻¹ (x−μ) = χ²₂(0.99)`), as
/// [`GATE_POINTS`] points with the first repeated at the end (a closed strip). A degenerate Σ
/// gives the centre repeated.
pub fn gate_outline(centre: &Vector2<f64>, covariance: &Matrix2<f64>) -> Vec<Vector2<f64>> {
    let sym = (covariance + covariance.transpose()) * 0.5;
    let eig = sym.symmetric_eigen();
    let scale = CHI2_2DOF_99.sqrt();
    let axes: Vec<Vector2<f64>> = (0..2)
        .map(|i| eig.eigenvectors.column(i) * (eig.eigenvalues[i].max(0.0).sqrt() * scale))
        .collect();
    (0..=GATE_POINTS)
        .map(|k| {
            #[allow(clippy::cast_precision_loss)] // k ≤ 32
            let a = std::f64::consts::TAU * (k % GATE_POINTS) as f64 / GATE_POINTS as f64;
            centre + axes[0] * a.cos() + axes[1] * a.sin()
        })
        .collect()
}

/// The pose NEES `eᵀ Σ⁻¹ e` of the estimate against the truth (both `T_frame_B`), with the
/// error of `nekton_geom::se3::pose_error`; `None` when Σ is not positive definite.
pub fn pose_nees(truth: &Pose, estimate: &PoseEstimate) -> Option<f64> {
    let e = pose_error(truth, &estimate.frame_from_body);
    let chol = estimate.covariance.cholesky()?;
    Some(e.dot(&chol.solve(&e)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use nekton_geom::camera::body_from_camera_down;

    fn camera() -> PinholeRadtan {
        PinholeRadtan::from_hfov(640, 480, 90.0, [0.0; 4])
    }

    /// A robot 2 m above a tag lying face-up at the origin, looking down.
    fn scene() -> (Pose, PoseEstimate, MapTag) {
        let body_from_camera = body_from_camera_down(Vector3::zeros());
        let estimate = PoseEstimate {
            frame_from_body: Pose::from_translation(Vector3::new(0.0, 0.0, 2.0)),
            covariance: Matrix6::identity() * 1e-4,
        };
        // Face-up: z_T points down.
        let tag = MapTag {
            frame_from_tag: Pose::from_rotation(UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                std::f64::consts::PI,
            )),
            position_covariance: Matrix3::identity() * 1e-4,
        };
        (body_from_camera, estimate, tag)
    }

    #[test]
    fn corners_of_a_tag_below_the_camera_surround_the_image_centre() {
        let (body_from_camera, estimate, tag) = scene();
        let corners =
            predict_corners(&camera(), &body_from_camera, &estimate, &tag, 0.2).expect("in front");
        let centre: Vector2<f64> = corners.iter().map(|c| c.pixel).sum::<Vector2<f64>>() / 4.0;
        // The tag's centre is on the optical axis: the mean of the corners is the image centre
        // up to rounding (1e-9 px).
        assert!(
            (centre - Vector2::new(320.0, 240.0)).norm() < 1e-9,
            "{centre}"
        );
        // 0.2 m at 2 m with fx = 320 px is 32 px a side.
        let side = (corners[0].pixel - corners[1].pixel).norm();
        assert!((side - 32.0).abs() < 1e-6, "{side}");
    }

    #[test]
    fn corner_covariance_is_the_pixel_spread_of_the_position_error() {
        // Only the tag's position uncertain, 1 cm along x at 2 m: 320/2 · 0.01 = 1.6 px along
        // the image axis that x maps to, nothing along the other.
        let (body_from_camera, mut estimate, mut tag) = scene();
        estimate.covariance = Matrix6::zeros();
        tag.position_covariance = Matrix3::from_diagonal(&Vector3::new(1e-4, 0.0, 0.0));
        let corners =
            predict_corners(&camera(), &body_from_camera, &estimate, &tag, 0.2).expect("in front");
        for c in corners {
            let sd = c.covariance.diagonal().map(f64::sqrt);
            // x_B forward is image −y: x_W = x_B here, so the spread is along image y.
            assert!(sd.x < 1e-6 && (sd.y - 1.6).abs() < 1e-4, "{sd}");
        }
        // Moving the whole robot by the same amount moves the pixels the same (opposite) way:
        // the pose's position block alone gives the same spread.
        estimate.covariance = Matrix6::zeros();
        estimate.covariance[(0, 0)] = 1e-4;
        tag.position_covariance = Matrix3::zeros();
        let corners =
            predict_corners(&camera(), &body_from_camera, &estimate, &tag, 0.2).expect("in front");
        let sd = corners[0].covariance.diagonal().map(f64::sqrt);
        assert!(sd.x < 1e-6 && (sd.y - 1.6).abs() < 1e-4, "{sd}");
    }

    #[test]
    fn a_tag_behind_the_camera_has_no_prediction() {
        let (body_from_camera, mut estimate, tag) = scene();
        estimate.frame_from_body = Pose::from_translation(Vector3::new(0.0, 0.0, -2.0));
        assert!(predict_corners(&camera(), &body_from_camera, &estimate, &tag, 0.2).is_none());
    }

    #[test]
    fn gate_outline_lies_on_the_99_percent_ellipse() {
        let centre = Vector2::new(10.0, 20.0);
        let cov = Matrix2::new(4.0, 1.5, 1.5, 2.0);
        let outline = gate_outline(&centre, &cov);
        assert_eq!(outline.len(), GATE_POINTS + 1);
        assert_eq!(outline.first(), outline.last());
        let inv = cov.try_inverse().expect("invertible");
        for p in &outline {
            let d = p - centre;
            let m = d.dot(&(inv * d));
            assert!((m - CHI2_2DOF_99).abs() < 1e-9, "{m}");
        }
        // Degenerate: the centre, repeated.
        let flat = gate_outline(&centre, &Matrix2::zeros());
        assert!(flat.iter().all(|p| *p == centre));
    }

    #[test]
    fn nees_is_the_mahalanobis_norm_of_the_pose_error() {
        let (_, estimate, _) = scene();
        let truth = Pose::from_translation(Vector3::new(0.01, 0.0, 2.0));
        // e = [0.01, 0, 0, 0, 0, 0], Σ = 1e-4 I: NEES = 1.
        let nees = pose_nees(&truth, &estimate).expect("positive definite");
        assert!((nees - 1.0).abs() < 1e-9, "{nees}");
        let singular = PoseEstimate {
            covariance: Matrix6::zeros(),
            ..estimate
        };
        assert!(pose_nees(&truth, &singular).is_none());
    }
}
