//! Tag pose from its four corners: OpenCV's `solvePnPGeneric` with `SOLVEPNP_IPPE_SQUARE`
//! (both solutions of the planar ambiguity), optionally polished by a Levenberg–Marquardt
//! minimisation of the reprojection error ([`refine_pose`]), and the pose covariance from the
//! corner noise.
//!
//! The polish minimises the same cost as OpenCV's `solvePnPRefineLM` (squared pixel error of the
//! four distorted corners) and reaches the same minimum (test: to 1e-7, never at a higher cost), but on the 8 × 6 problem in
//! nalgebra with nekton-geom's analytic Jacobians: OpenCV's LM allocates `Mat`s and solves by
//! SVD every iteration, which made the labels front-end's pose 1.8 ms a frame (team-8 spent
//! 200 s of a run on it before any filter step).
//!
//! Covariance (Gauss–Newton, first order): with the reprojection Jacobian `J` (8x6, the four
//! corners' `d pixel / d d` from nekton-geom's `project_world`, for the right perturbation
//! `camera_from_tag * exp(d)`, `d = [rho; phi]` in the tag frame) and independent corner noise
//! of `sigma` pixels per coordinate, the least-squares pose has `Cov(d) = sigma² (JᵀJ)⁻¹`. It is
//! exact for the maximum-likelihood pose to first order, so it is computed for the LM-refined
//! pose; IPPE alone is close but not the minimiser of the reprojection error.

use nalgebra::{Matrix6, Vector2, Vector6};
use nekton_geom::{PinholeRadtan, Pose, so3, tag::tag_corners_in_tag};
use opencv::calib3d;
use opencv::core::{self as cvcore, Mat};
use serde::{Deserialize, Serialize};

use crate::cv;
use crate::error::Result;

pub use nekton_geom::chi2::CHI2_2DOF_99;

/// Two solutions closer than this (radians and metres) are one: LM can pull IPPE's second
/// solution into the first one's minimum.
pub const SAME_SOLUTION_TOL: f64 = 1e-6;

/// Iteration cap of the LM refinement (it converges in 2–5 from IPPE's solution).
pub const LM_MAX_ITERATIONS: usize = 20;

/// LM stops when a step it takes is shorter than this (metres and radians): far below any pose
/// error the corners can resolve, and above the rounding of the 8 equations.
pub const LM_STEP_TOL: f64 = 1e-12;

/// LM stops when a step shorter than this does not lower the cost: the minimum is reached to
/// rounding (the depth direction moves the corners least: there a step of a few 1e-9 m changes
/// the cost by its rounding), and raising the damping further would only cost linearisations,
/// two dozen up to the damping's cap. Still far below what the test asks (1e-7 of OpenCV's
/// minimum).
pub const LM_REJECTED_STEP_TOL: f64 = 1e-8;

/// Settings of the tag pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PoseConfig {
    /// Standard deviation of each corner coordinate, pixels (default 0.5: the detector's
    /// corner error on the rendered frames' noise, to be calibrated by the front-end benchmark).
    pub corner_sigma_px: f64,
    /// Polish each IPPE solution by Levenberg–Marquardt on the reprojection error ([`refine_pose`],
    /// default true): the covariance is the maximum-likelihood pose's.
    pub refine_lm: bool,
    /// Keep the second IPPE solution when its reprojection `Σ|r|² / sigma²` is at most this
    /// (default [`CHI2_2DOF_99`]): the data cannot tell the two apart.
    pub ambiguity_chi2: f64,
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            corner_sigma_px: 0.5,
            refine_lm: true,
            ambiguity_chi2: CHI2_2DOF_99,
        }
    }
}

/// One pose hypothesis of a tag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSolution {
    /// The tag frame (see nekton-geom's `tag` module) in the camera frame.
    pub camera_from_tag: Pose,
    /// RMS over the four corners of the reprojection error's length, pixels.
    pub reprojection_rms_px: f64,
    /// `Cov(d)` of `camera_from_tag * exp(d)`, `d = [rho; phi]` (metres, radians).
    pub covariance: Matrix6<f64>,
}

/// A tag's pose: the better IPPE solution, and the other one where the corners cannot rule it
/// out ([`PoseConfig::ambiguity_chi2`]) and it is a distinct pose ([`SAME_SOLUTION_TOL`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagPose {
    /// The solution with the smaller reprojection error.
    pub best: PoseSolution,
    /// The second solution of the planar ambiguity, when it is statistically compatible.
    pub alternative: Option<PoseSolution>,
}

/// The pose of a square tag of side `tag_size_m` from its (distorted) corners in the library's
/// order, Nekton pixel convention. `None` when OpenCV finds no solution, or a solution puts a
/// corner behind the camera or has a singular Jacobian.
///
/// # Errors
/// [`crate::FrontendError::OpenCv`] if OpenCV fails.
pub fn estimate_tag_pose(
    camera: &PinholeRadtan,
    corners: &[Vector2<f64>; 4],
    tag_size_m: f64,
    config: &PoseConfig,
) -> Result<Option<TagPose>> {
    let object = cv::to_cv_points3(&tag_corners_in_tag(tag_size_m));
    let image = cv::to_cv_points(corners);
    let k = cv::camera_matrix(camera)?;
    let dist = cv::dist_coeffs(camera)?;
    let mut rvecs = cvcore::Vector::<Mat>::new();
    let mut tvecs = cvcore::Vector::<Mat>::new();
    calib3d::solve_pnp_generic(
        &object,
        &image,
        &k,
        &dist,
        &mut rvecs,
        &mut tvecs,
        false,
        calib3d::SolvePnPMethod::SOLVEPNP_IPPE_SQUARE,
        &cvcore::no_array(),
        &cvcore::no_array(),
        // No reprojection errors out: OpenCV then skips projecting the corners again per
        // solution; `solution` computes them itself.
        &mut cvcore::no_array(),
    )?;
    let mut solutions = Vec::with_capacity(2);
    for (rvec, tvec) in rvecs.iter().zip(tvecs.iter()) {
        let mut camera_from_tag = Pose::new(
            so3::exp(&cv::vector3_from_mat(&rvec)?),
            cv::vector3_from_mat(&tvec)?,
        );
        if config.refine_lm {
            camera_from_tag = refine_pose(camera, &camera_from_tag, corners, tag_size_m);
        }
        if let Some(solution) = solution(camera, camera_from_tag, corners, tag_size_m, config) {
            solutions.push(solution);
        }
    }
    solutions.sort_by(|a, b| a.reprojection_rms_px.total_cmp(&b.reprojection_rms_px));
    let mut solutions = solutions.into_iter();
    let Some(best) = solutions.next() else {
        return Ok(None);
    };
    let sigma2 = config.corner_sigma_px * config.corner_sigma_px;
    let alternative = solutions.next().filter(|alt| {
        4.0 * alt.reprojection_rms_px.powi(2) / sigma2 <= config.ambiguity_chi2
            && !alt
                .camera_from_tag
                .approx_eq(&best.camera_from_tag, SAME_SOLUTION_TOL)
    });
    Ok(Some(TagPose { best, alternative }))
}

/// Levenberg–Marquardt from `start` on `Σ |project(corner) - observed|²` over the four corners
/// (right perturbation `camera_from_tag * exp(d)`, Marquardt's diagonal scaling): the
/// maximum-likelihood pose under independent Gaussian corner noise. A step is taken only when it
/// lowers the cost; it stops after [`LM_MAX_ITERATIONS`], on a step taken below
/// [`LM_STEP_TOL`], on a step below [`LM_REJECTED_STEP_TOL`] that does not lower the cost, or
/// when no damping lowers the cost (a minimum to rounding). `start` is returned unchanged if a corner is behind the camera there.
pub fn refine_pose(
    camera: &PinholeRadtan,
    start: &Pose,
    corners: &[Vector2<f64>; 4],
    tag_size_m: f64,
) -> Pose {
    refine_pose_counted(camera, start, corners, tag_size_m).0
}

/// [`refine_pose`] and the number of times it linearised the four corners (its cost).
pub fn refine_pose_counted(
    camera: &PinholeRadtan,
    start: &Pose,
    corners: &[Vector2<f64>; 4],
    tag_size_m: f64,
) -> (Pose, usize) {
    let object = tag_corners_in_tag(tag_size_m);
    let linearisations = std::cell::Cell::new(0);
    // (JᵀJ, Jᵀr, cost) at a pose, r = observed − projected.
    let linearise = |pose: &Pose| -> Option<(Matrix6<f64>, Vector6<f64>, f64)> {
        linearisations.set(linearisations.get() + 1);
        let (mut jtj, mut jtr, mut cost) = (Matrix6::zeros(), Vector6::zeros(), 0.0);
        for (p, observed) in object.iter().zip(corners) {
            let (pixel, d_pose, _) = camera.project_world(pose, p)?;
            let r = observed - pixel;
            jtj += d_pose.transpose() * d_pose;
            jtr += d_pose.transpose() * r;
            cost += r.norm_squared();
        }
        Some((jtj, jtr, cost))
    };
    let Some((mut jtj, mut jtr, mut cost)) = linearise(start) else {
        return (*start, linearisations.get());
    };
    let mut pose = *start;
    let mut lambda = 1e-3;
    for _ in 0..LM_MAX_ITERATIONS {
        let mut stepped = None;
        while lambda < 1e12 {
            let mut a = jtj;
            for i in 0..6 {
                a[(i, i)] += lambda * jtj[(i, i)].max(f64::EPSILON);
            }
            let Some(d) = a.cholesky().map(|c| c.solve(&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = pose.retract(&d);
            match linearise(&candidate) {
                Some(next) if next.2 < cost => {
                    stepped = Some((candidate, next, d.norm()));
                    break;
                }
                _ if d.norm() < LM_REJECTED_STEP_TOL => break,
                _ => lambda *= 10.0,
            }
        }
        let Some((candidate, next, step)) = stepped else {
            break;
        };
        pose = candidate;
        (jtj, jtr, cost) = next;
        lambda = (lambda * 0.1).max(1e-12);
        if step < LM_STEP_TOL {
            break;
        }
    }
    (pose, linearisations.get())
}

/// A candidate pose with its reprojection error and covariance; `None` if it does not project.
fn solution(
    camera: &PinholeRadtan,
    camera_from_tag: Pose,
    corners: &[Vector2<f64>; 4],
    tag_size_m: f64,
    config: &PoseConfig,
) -> Option<PoseSolution> {
    Some(PoseSolution {
        camera_from_tag,
        reprojection_rms_px: reprojection_rms(camera, &camera_from_tag, corners, tag_size_m)?,
        covariance: pose_covariance(camera, &camera_from_tag, tag_size_m, config.corner_sigma_px)?,
    })
}

/// RMS over the four corners of `|project(corner) - observed|`, pixels; `None` if a corner is
/// behind the camera.
pub fn reprojection_rms(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    corners: &[Vector2<f64>; 4],
    tag_size_m: f64,
) -> Option<f64> {
    let mut sum = 0.0;
    for (p, observed) in tag_corners_in_tag(tag_size_m).iter().zip(corners) {
        let projected = camera.project(&camera_from_tag.transform_point(p))?;
        sum += (projected - observed).norm_squared();
    }
    Some((sum / 4.0).sqrt())
}

/// `sigma² (JᵀJ)⁻¹`: the covariance of the right perturbation `d` of `camera_from_tag`
/// (module doc); `None` if a corner is behind the camera or `JᵀJ` is singular.
pub fn pose_covariance(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    tag_size_m: f64,
    corner_sigma_px: f64,
) -> Option<Matrix6<f64>> {
    let information = pose_information(camera, camera_from_tag, tag_size_m)?;
    Some(information.try_inverse()? * corner_sigma_px.powi(2))
}

/// `JᵀJ` over the four corners (pixels⁻² per unit σ).
fn pose_information(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    tag_size_m: f64,
) -> Option<Matrix6<f64>> {
    let mut jtj = Matrix6::zeros();
    for p in tag_corners_in_tag(tag_size_m) {
        let (_, d_pose, _) = camera.project_world(camera_from_tag, &p)?;
        jtj += d_pose.transpose() * d_pose;
    }
    Some(jtj)
}

#[cfg(test)]
mod tests;
