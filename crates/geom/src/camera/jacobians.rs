//! Analytic Jacobians of the projection, split out of `camera.rs` to keep it readable.

use nalgebra::{Matrix2, Matrix2x3, Matrix2x6, Vector2, Vector3};

use super::{Matrix2x8, PinholeRadtan, normalize};
use crate::se3::Pose;

/// `(pixel, d pixel / d point (2x3), d pixel / d intrinsics (2x8))`.
pub(super) fn project_with_jacobians(
    camera: &PinholeRadtan,
    point_in_camera: &Vector3<f64>,
) -> Option<(Vector2<f64>, Matrix2x3<f64>, Matrix2x8)> {
    let xn = normalize(point_in_camera)?;
    let xd = camera.distort(&xn);
    let pixel = camera.pixel_from_distorted(&xd);

    // d xn / d point = [[1/Z, 0, -X/Z²], [0, 1/Z, -Y/Z²]].
    let inv_z = 1.0 / point_in_camera.z;
    let d_xn_d_point = Matrix2x3::new(inv_z, 0.0, -xn.x * inv_z, 0.0, inv_z, -xn.y * inv_z);
    let focal = Matrix2::new(camera.fx, 0.0, 0.0, camera.fy);
    let d_pixel_d_point = focal * camera.distort_jacobian(&xn) * d_xn_d_point;

    // xd depends linearly on [k1, k2, p1, p2].
    let (x, y) = (xn.x, xn.y);
    let r2 = x * x + y * y;
    let r4 = r2 * r2;
    let d_xd_d_dist = [
        [x * r2, x * r4, 2.0 * x * y, r2 + 2.0 * x * x],
        [y * r2, y * r4, r2 + 2.0 * y * y, 2.0 * x * y],
    ];
    let mut d_pixel_d_intrinsics = Matrix2x8::zeros();
    d_pixel_d_intrinsics[(0, 0)] = xd.x;
    d_pixel_d_intrinsics[(1, 1)] = xd.y;
    d_pixel_d_intrinsics[(0, 2)] = 1.0;
    d_pixel_d_intrinsics[(1, 3)] = 1.0;
    for k in 0..4 {
        d_pixel_d_intrinsics[(0, 4 + k)] = camera.fx * d_xd_d_dist[0][k];
        d_pixel_d_intrinsics[(1, 4 + k)] = camera.fy * d_xd_d_dist[1][k];
    }
    Some((pixel, d_pixel_d_point, d_pixel_d_intrinsics))
}

/// `(pixel, d pixel / d right perturbation of camera_from_world (2x6), d pixel / d point (2x3))`.
pub(super) fn project_world(
    camera: &PinholeRadtan,
    camera_from_world: &Pose,
    point_in_world: &Vector3<f64>,
) -> Option<(Vector2<f64>, Matrix2x6<f64>, Matrix2x3<f64>)> {
    let (point_in_camera, d_point_d_pose, d_point_d_world) =
        camera_from_world.transform_point_with_jacobians(point_in_world);
    let (pixel, d_pixel_d_point, _) = project_with_jacobians(camera, &point_in_camera)?;
    Some((
        pixel,
        d_pixel_d_point * d_point_d_pose,
        d_pixel_d_point * d_point_d_world,
    ))
}
