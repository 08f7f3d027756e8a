//! The OpenCV boundary: every conversion between Nekton's types and OpenCV's lives here, so the
//! half-pixel shift (OpenCV puts pixel centres at integers, Nekton at +0.5) is applied in one
//! place. Also the two image-space operations: `cornerSubPix` refinement and `undistortPoints`.

use nalgebra::{Vector2, Vector3};
use nekton_geom::{PinholeRadtan, from_opencv_pixel, to_opencv_pixel};
use opencv::core::{
    self as cvcore, Mat, MatTraitConst, Point2d, Point2f, Point3d, Size, TermCriteria,
};
use opencv::{calib3d, imgproc};
use serde::{Deserialize, Serialize};

use crate::error::{FrontendError, Result};
use crate::image::GrayImage;

/// Iterations of OpenCV's iterative undistortion; its default (5) leaves ~0.1 px at the image
/// corners of a k1 = -0.3 lens, 50 reach rounding for any lens the scenario allows.
pub const UNDISTORT_ITERATIONS: i32 = 50;

/// OpenCV's stopping tolerance for the undistortion (pixels of reprojection error).
pub const UNDISTORT_EPS_PX: f64 = 1e-9;

/// Settings of the optional `cornerSubPix` corner refinement (off by default).
///
/// Measured on tag corners it does not help: `cornerSubPix` is built for saddle points, and on
/// the L-shaped outer corners of a tag it lands 0.13 px from the exact corners of the
/// library's synthetic tag (whose corners the detector finds to 0.02 px) and 0.6 px (median)
/// from the detector's corners on its regression photos. It is kept for experiments
/// (e.g. after `quad_decimate > 1`, whose 3.2.0 corners are off by 0.2–0.7 px).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SubPixConfig {
    /// Run it (default false, see above).
    pub enabled: bool,
    /// Half side of the search window, pixels (default 3; OpenCV's `winSize`).
    pub half_window_px: u32,
    /// The window is further capped at this fraction of a tag cell (default 0.6): a larger one
    /// reaches the data bits' edges inside the black border and pulls the corner.
    pub max_cell_fraction: f64,
    /// Iteration cap (default 30).
    pub max_iterations: u32,
    /// Stop when a step is shorter than this, pixels (default 0.001).
    pub epsilon_px: f64,
}

impl Default for SubPixConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            half_window_px: 3,
            max_cell_fraction: 0.6,
            max_iterations: 30,
            epsilon_px: 1e-3,
        }
    }
}

/// Pixels in Nekton's convention to OpenCV points (`p - 0.5`).
pub(crate) fn to_cv_points(pixels: &[Vector2<f64>]) -> cvcore::Vector<Point2d> {
    pixels
        .iter()
        .map(|p| {
            let q = to_opencv_pixel(p);
            Point2d::new(q.x, q.y)
        })
        .collect()
}

/// OpenCV points to pixels in Nekton's convention (`p + 0.5`).
pub(crate) fn from_cv_point(p: Point2d) -> Vector2<f64> {
    from_opencv_pixel(&Vector2::new(p.x, p.y))
}

/// 3-D points for OpenCV (no convention change: metres in the same frame).
pub(crate) fn to_cv_points3(points: &[Vector3<f64>]) -> cvcore::Vector<Point3d> {
    points.iter().map(|p| Point3d::new(p.x, p.y, p.z)).collect()
}

/// The camera matrix for OpenCV-convention pixels (`cx - 0.5`, `cy - 0.5`).
pub(crate) fn camera_matrix(camera: &PinholeRadtan) -> Result<Mat> {
    let k = camera.opencv_camera_matrix();
    let rows: [[f64; 3]; 3] = std::array::from_fn(|r| std::array::from_fn(|c| k[(r, c)]));
    Ok(Mat::from_slice_2d(&rows)?)
}

/// `distCoeffs = [k1, k2, p1, p2]` as a 1x4 matrix.
pub(crate) fn dist_coeffs(camera: &PinholeRadtan) -> Result<Mat> {
    Ok(Mat::from_slice_2d(&[camera.distortion()])?)
}

/// A 3x1 `CV_64F` matrix (rvec, tvec) as a vector.
pub(crate) fn vector3_from_mat(m: &Mat) -> Result<Vector3<f64>> {
    Ok(Vector3::new(
        *m.at::<f64>(0)?,
        *m.at::<f64>(1)?,
        *m.at::<f64>(2)?,
    ))
}

/// The ideal-pinhole pixels (same `fx, fy, cx, cy`, no distortion) of distorted pixels, by
/// OpenCV's `undistortPoints` with `P = K`, both in Nekton's convention.
///
/// # Errors
/// [`FrontendError::OpenCv`] if OpenCV fails.
pub fn undistort_pixels(
    camera: &PinholeRadtan,
    pixels: &[Vector2<f64>],
) -> Result<Vec<Vector2<f64>>> {
    if pixels.is_empty() {
        return Ok(Vec::new());
    }
    let k = camera_matrix(camera)?;
    let mut out = cvcore::Vector::<Point2d>::new();
    let criteria = TermCriteria::new(
        cvcore::TermCriteria_COUNT + cvcore::TermCriteria_EPS,
        UNDISTORT_ITERATIONS,
        UNDISTORT_EPS_PX,
    )?;
    calib3d::undistort_points_iter(
        &to_cv_points(pixels),
        &mut out,
        &k,
        &dist_coeffs(camera)?,
        &cvcore::no_array(),
        &k,
        criteria,
    )?;
    Ok(out.iter().map(from_cv_point).collect())
}

/// [`undistort_pixels`] for the four corners of a tag.
///
/// # Errors
/// [`FrontendError::OpenCv`] if OpenCV fails.
pub fn undistort_corners(
    camera: &PinholeRadtan,
    corners: &[Vector2<f64>; 4],
) -> Result<[Vector2<f64>; 4]> {
    let out = undistort_pixels(camera, corners)?;
    out.try_into()
        .map_err(|v: Vec<_>| FrontendError::OpenCvOutput(format!("{} points for 4", v.len())))
}

/// Refines tag corners with OpenCV's `cornerSubPix` (corners in Nekton's convention, distorted).
///
/// The window is `min(half_window_px, max_cell_fraction * cell)` with `cell = shortest side / 8`;
/// below one pixel the corners are returned unchanged. A corner that moves by more than the
/// window half-size has run off to another edge and keeps its input value.
///
/// # Errors
/// [`FrontendError::OpenCv`] if OpenCV fails.
pub fn refine_corners(
    image: &GrayImage,
    corners: &[Vector2<f64>; 4],
    config: &SubPixConfig,
) -> Result<[Vector2<f64>; 4]> {
    let shortest = (0..4)
        .map(|i| (corners[(i + 1) % 4] - corners[i]).norm())
        .fold(f64::INFINITY, f64::min);
    let cell = shortest / f64::from(nekton_geom::tag::TAG36H11_WIDTH_AT_BORDER);
    let half = f64::from(config.half_window_px)
        .min((config.max_cell_fraction * cell).floor())
        .max(0.0);
    if !config.enabled || half < 1.0 {
        return Ok(*corners);
    }
    let pixels = image.contiguous();
    let (rows, cols) = (to_i32(image.height())?, to_i32(image.width())?);
    let mat = Mat::new_rows_cols_with_data(rows, cols, &pixels)?;
    let mut points: cvcore::Vector<Point2f> = corners
        .iter()
        .map(|p| {
            let q = to_opencv_pixel(p);
            // OpenCV's refinement takes f32 points: rounding to the nearest f32 is intended.
            #[allow(clippy::cast_possible_truncation)]
            let (x, y) = (q.x as f32, q.y as f32);
            Point2f::new(x, y)
        })
        .collect();
    // `half` is a small positive integer here (at most half_window_px); a window beyond
    // i32::MAX saturates, as OpenCV could not take it anyway.
    #[allow(clippy::cast_possible_truncation)]
    let half_i = half as i32;
    let criteria = TermCriteria::new(
        cvcore::TermCriteria_COUNT + cvcore::TermCriteria_EPS,
        i32::try_from(config.max_iterations).unwrap_or(i32::MAX),
        config.epsilon_px,
    )?;
    imgproc::corner_sub_pix(
        &mat,
        &mut points,
        Size::new(half_i, half_i),
        Size::new(-1, -1),
        criteria,
    )?;
    let mut refined = *corners;
    for (corner, p) in refined.iter_mut().zip(points.iter()) {
        let moved = from_cv_point(Point2d::new(f64::from(p.x), f64::from(p.y)));
        if moved.iter().all(|c| c.is_finite()) && (moved - *corner).norm() <= half {
            *corner = moved;
        }
    }
    Ok(refined)
}

fn to_i32(n: u32) -> Result<i32> {
    i32::try_from(n).map_err(|_| FrontendError::InvalidConfig(format!("image side {n} too large")))
}

#[cfg(test)]
mod tests;
