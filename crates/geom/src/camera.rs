//! The pinhole camera with radial-tangential ("radtan", OpenCV's k1, k2, p1, p2) distortion, its
//! analytic Jacobians, undistortion, and the downward camera mount of DESIGN.md.
//!
//! Frames and pixels:
//! - The camera frame C is OpenCV's: x right, y down, z along the optical axis.
//! - Pixel (i, j) covers [i, i+1) x [j, j+1); its centre is (i + 0.5, j + 0.5). The intrinsics
//!   use the same continuous convention, so `cx = width / 2` is exactly the image centre and
//!   the image area is `[0, width) x [0, height)`. OpenCV (and Kalibr) put pixel centres at
//!   integers: convert with [`to_opencv_pixel`] / [`from_opencv_pixel`], and hand OpenCV
//!   [`PinholeRadtan::opencv_camera_matrix`], never `cx, cy` directly.
//!
//! Model: `xn = (X/Z, Y/Z)` (normalized, undistorted), `xd = distort(xn)`, pixel
//! `= (fx xd.x + cx, fy xd.y + cy)`.

mod jacobians;

use nalgebra::{
    Matrix2, Matrix2x3, Matrix2x6, Matrix3, Rotation3, SMatrix, UnitQuaternion, Vector2, Vector3,
};
use serde::{Deserialize, Serialize};

use crate::se3::Pose;

/// A 2x8 Jacobian with respect to the intrinsics `[fx, fy, cx, cy, k1, k2, p1, p2]`.
pub type Matrix2x8 = SMatrix<f64, 2, 8>;

/// Points closer to the camera plane than this (metres, along z) do not project.
pub const MIN_DEPTH: f64 = 1e-9;

/// [`PinholeRadtan::undistort_normalized`] stops when its Newton step is below this, and
/// requires `|distort(x) - xd|` below it too (normalized units; 1e-12 is ~4e-10 px at
/// fx = 400, and the final step leaves the point exact to rounding).
pub const UNDISTORT_TOL: f64 = 1e-12;

/// Iteration cap of the undistortion's Newton solve; it converges in ~5 for realistic lenses.
pub const UNDISTORT_MAX_ITERATIONS: usize = 50;

/// A pinhole camera with radtan distortion; see the module doc for the conventions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PinholeRadtan {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels, continuous convention (`width / 2` = image centre).
    pub cx: f64,
    /// Principal point y, pixels, continuous convention (`height / 2` = image centre).
    pub cy: f64,
    /// Radial coefficient of r².
    pub k1: f64,
    /// Radial coefficient of r⁴.
    pub k2: f64,
    /// First tangential coefficient (OpenCV's p1).
    pub p1: f64,
    /// Second tangential coefficient (OpenCV's p2).
    pub p2: f64,
}

/// A pixel in Nekton's convention (centres at +0.5) to OpenCV's (centres at integers): `p - 0.5`.
pub fn to_opencv_pixel(pixel: &Vector2<f64>) -> Vector2<f64> {
    pixel.add_scalar(-0.5)
}

/// A pixel in OpenCV's convention (centres at integers) to Nekton's (centres at +0.5): `p + 0.5`.
pub fn from_opencv_pixel(pixel: &Vector2<f64>) -> Vector2<f64> {
    pixel.add_scalar(0.5)
}

/// `body_from_camera` of the standard downward camera: it looks along -z_B with image-up =
/// forward (x_B), i.e. x_C = -y_B, y_C = -x_B, z_C = -z_B (a proper rotation, det +1), and its
/// origin is at `offset` (the camera centre in B, metres).
pub fn body_from_camera_down(offset: Vector3<f64>) -> Pose {
    // Columns are the camera axes expressed in B.
    let r = Matrix3::new(0.0, -1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Pose::new(rotation, offset)
}

impl PinholeRadtan {
    /// A camera with square pixels and the principal point at the image centre:
    /// `fx = fy = (width/2) / tan(hfov/2)`, `cx = width/2`, `cy = height/2`.
    ///
    /// `hfov_deg` is the horizontal field of view of the undistorted pinhole, in (0, 180)
    /// (the scenario validates it); `distortion` is `[k1, k2, p1, p2]`.
    pub fn from_hfov(width: u32, height: u32, hfov_deg: f64, distortion: [f64; 4]) -> Self {
        let half_width = f64::from(width) / 2.0;
        let f = half_width / (hfov_deg.to_radians() / 2.0).tan();
        let [k1, k2, p1, p2] = distortion;
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: half_width,
            cy: f64::from(height) / 2.0,
            k1,
            k2,
            p1,
            p2,
        }
    }

    /// The distortion coefficients `[k1, k2, p1, p2]` (also OpenCV's order for `distCoeffs`).
    pub fn distortion(&self) -> [f64; 4] {
        [self.k1, self.k2, self.p1, self.p2]
    }

    /// The horizontal field of view of the undistorted pinhole, degrees:
    /// `atan(cx / fx) + atan((width - cx) / fx)`.
    pub fn hfov_deg(&self) -> f64 {
        let w = f64::from(self.width);
        ((self.cx / self.fx).atan() + ((w - self.cx) / self.fx).atan()).to_degrees()
    }

    /// The vertical field of view of the undistorted pinhole, degrees.
    pub fn vfov_deg(&self) -> f64 {
        let h = f64::from(self.height);
        ((self.cy / self.fy).atan() + ((h - self.cy) / self.fy).atan()).to_degrees()
    }

    /// OpenCV's camera matrix `[[fx, 0, cx - 0.5], [0, fy, cy - 0.5], [0, 0, 1]]`, for pixels in
    /// OpenCV's convention (see [`to_opencv_pixel`]).
    pub fn opencv_camera_matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx,
            0.0,
            self.cx - 0.5,
            0.0,
            self.fy,
            self.cy - 0.5,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Normalized undistorted `xn` to normalized distorted coordinates (OpenCV's radtan):
    /// `xd = xn (1 + k1 r² + k2 r⁴) + [2 p1 x y + p2 (r² + 2x²), p1 (r² + 2y²) + 2 p2 x y]`.
    pub fn distort(&self, xn: &Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + self.k2 * r2);
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The 2x2 Jacobian `d distort(xn) / d xn`.
    pub fn distort_jacobian(&self, xn: &Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (xn.x, xn.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + self.k2 * r2);
        // d radial / d r² = k1 + 2 k2 r², and d r² / dx = 2x.
        let dradial = 2.0 * (self.k1 + 2.0 * self.k2 * r2);
        let cross = x * y * dradial + 2.0 * self.p1 * x + 2.0 * self.p2 * y;
        Matrix2::new(
            radial + x * x * dradial + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            cross,
            cross,
            radial + y * y * dradial + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }

    /// Inverts [`PinholeRadtan::distort`] by Newton's method from `xn = xd`.
    ///
    /// Converged when a Newton step is shorter than [`UNDISTORT_TOL`] (Newton converges
    /// quadratically, so the point is then exact to rounding) and the residual
    /// `|distort(xn) - xd|` is below `UNDISTORT_TOL`. `None` if it does not converge within
    /// [`UNDISTORT_MAX_ITERATIONS`], if the Jacobian becomes singular, or if the root lies
    /// where the radial distortion has folded over (`1 + k1 r² + k2 r⁴ <= 0`,
    /// `d r_d / d r <= 0` or `det(d distort / d xn) <= 0`): such a root is not the ray the lens
    /// imaged.
    pub fn undistort_normalized(&self, xd: &Vector2<f64>) -> Option<Vector2<f64>> {
        if !(xd.x.is_finite() && xd.y.is_finite()) {
            return None;
        }
        let mut xn = *xd;
        for _ in 0..UNDISTORT_MAX_ITERATIONS {
            let jac = self.distort_jacobian(&xn);
            let step = jac.try_inverse()? * (self.distort(&xn) - xd);
            xn -= step;
            if !(xn.x.is_finite() && xn.y.is_finite()) {
                return None;
            }
            if step.norm() < UNDISTORT_TOL {
                let converged = (self.distort(&xn) - xd).norm() < UNDISTORT_TOL;
                let physical = self.is_unfolded(&xn) && jac.determinant() > 0.0;
                return (converged && physical).then_some(xn);
            }
        }
        None
    }

    /// True where the radial distortion is monotonic and keeps its sign at `xn`:
    /// `1 + k1 r² + k2 r⁴ > 0` and `d r_d / d r = 1 + 3 k1 r² + 5 k2 r⁴ > 0`.
    fn is_unfolded(&self, xn: &Vector2<f64>) -> bool {
        let r2 = xn.norm_squared();
        1.0 + r2 * (self.k1 + self.k2 * r2) > 0.0
            && 1.0 + r2 * (3.0 * self.k1 + 5.0 * self.k2 * r2) > 0.0
    }

    /// Projects a point in the camera frame to a (distorted) pixel; `None` if `z <= MIN_DEPTH`.
    ///
    /// Points outside the image still project (check with [`PinholeRadtan::in_image`]).
    pub fn project(&self, point_in_camera: &Vector3<f64>) -> Option<Vector2<f64>> {
        let xn = normalize(point_in_camera)?;
        Some(self.pixel_from_distorted(&self.distort(&xn)))
    }

    /// [`PinholeRadtan::project`] with its Jacobians: `(pixel, d pixel / d point_in_camera (2x3),
    /// d pixel / d [fx, fy, cx, cy, k1, k2, p1, p2] (2x8))`.
    pub fn project_with_jacobians(
        &self,
        point_in_camera: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>, Matrix2x8)> {
        jacobians::project_with_jacobians(self, point_in_camera)
    }

    /// Projects a world point seen from `camera_from_world`: `(pixel, d pixel / d pose (2x6, right
    /// perturbation `camera_from_world * exp(d)`, `d = [rho; phi]`), d pixel / d point_in_world
    /// (2x3))`; `None` if the point is not in front of the camera.
    pub fn project_world(
        &self,
        camera_from_world: &Pose,
        point_in_world: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x6<f64>, Matrix2x3<f64>)> {
        jacobians::project_world(self, camera_from_world, point_in_world)
    }

    /// The ray through a (distorted) pixel, as the point on it with `z = 1` in the camera frame;
    /// `None` where undistortion fails.
    pub fn unproject(&self, pixel: &Vector2<f64>) -> Option<Vector3<f64>> {
        let xn = self.undistort_normalized(&self.distorted_from_pixel(pixel))?;
        Some(Vector3::new(xn.x, xn.y, 1.0))
    }

    /// The pixel of the same ray in the ideal pinhole with the same `fx, fy, cx, cy` and no
    /// distortion; `None` where undistortion fails.
    pub fn undistort_pixel(&self, pixel: &Vector2<f64>) -> Option<Vector2<f64>> {
        let xn = self.undistort_normalized(&self.distorted_from_pixel(pixel))?;
        Some(self.pixel_from_distorted(&xn))
    }

    /// The distorted pixel of an ideal-pinhole pixel (the inverse of
    /// [`PinholeRadtan::undistort_pixel`]).
    pub fn distort_pixel(&self, undistorted_pixel: &Vector2<f64>) -> Vector2<f64> {
        let xn = self.distorted_from_pixel(undistorted_pixel);
        self.pixel_from_distorted(&self.distort(&xn))
    }

    /// True when `pixel` lies at least `margin` pixels inside the image area
    /// `[0, width) x [0, height)`: `margin <= u < width - margin`, same for v.
    pub fn in_image(&self, pixel: &Vector2<f64>, margin: f64) -> bool {
        let (w, h) = (f64::from(self.width), f64::from(self.height));
        pixel.x >= margin && pixel.x < w - margin && pixel.y >= margin && pixel.y < h - margin
    }

    /// Normalized (distorted) coordinates to pixels: `(fx x + cx, fy y + cy)`.
    fn pixel_from_distorted(&self, xd: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.fx * xd.x + self.cx, self.fy * xd.y + self.cy)
    }

    /// Pixels to normalized (distorted) coordinates.
    fn distorted_from_pixel(&self, pixel: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new((pixel.x - self.cx) / self.fx, (pixel.y - self.cy) / self.fy)
    }
}

/// `(X/Z, Y/Z)`, or `None` behind or on the camera plane (or for non-finite input).
fn normalize(p: &Vector3<f64>) -> Option<Vector2<f64>> {
    if p.iter().any(|c| !c.is_finite()) || p.z <= MIN_DEPTH {
        return None;
    }
    Some(Vector2::new(p.x / p.z, p.y / p.z))
}

#[cfg(test)]
mod tests;
