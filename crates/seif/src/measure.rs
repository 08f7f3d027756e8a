//! Measurement models with their Jacobians (docs/seif.md, "Measurement updates").

use nalgebra::{SMatrix, SVector, Vector2};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{Pose, so3, tag};

use crate::state::{LANDMARK_DIM, NavState, ROBOT_DIM, idx};

/// Residual and Jacobians of one 8-D tag-corner measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct TagLinearisation {
    /// z − h(μ), pixels, corners 0..3 as (u, v) pairs.
    pub residual: SVector<f64, 8>,
    /// ∂h/∂δ_robot.
    pub h_robot: SMatrix<f64, 8, ROBOT_DIM>,
    /// ∂h/∂δ_landmark.
    pub h_landmark: SMatrix<f64, 8, LANDMARK_DIM>,
}

/// The camera and its mount: what the tag model needs besides the states.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraRig {
    /// Intrinsics and distortion.
    pub camera: PinholeRadtan,
    /// T_BC.
    pub body_from_camera: Pose,
}

impl CameraRig {
    /// Predicted pixels of the tag's corners, `None` if a corner is behind the camera.
    pub fn predict(
        &self,
        nav: &NavState,
        world_from_tag: &Pose,
        size_m: f64,
    ) -> Option<[Vector2<f64>; 4]> {
        let camera_from_world = (nav.pose() * self.body_from_camera).inverse();
        let mut out = [Vector2::zeros(); 4];
        for (o, c) in out.iter_mut().zip(tag::tag_corners_in_tag(size_m)) {
            let pc = camera_from_world.transform_point(&world_from_tag.transform_point(&c));
            *o = self.camera.project(&pc)?;
        }
        Some(out)
    }

    /// Linearises the corner measurement `z` of a tag of side `size_m` at the current means.
    pub fn linearise_tag(
        &self,
        nav: &NavState,
        world_from_tag: &Pose,
        size_m: f64,
        z: &[Vector2<f64>; 4],
    ) -> Option<TagLinearisation> {
        let r_mb = nav.q.to_rotation_matrix().into_inner();
        let r_bc = self
            .body_from_camera
            .rotation
            .to_rotation_matrix()
            .into_inner();
        let r_mc = r_mb * r_bc;
        let p_mc = nav.p + r_mb * self.body_from_camera.translation;
        let r_t = world_from_tag.rotation.to_rotation_matrix().into_inner();
        let mut lin = TagLinearisation {
            residual: SVector::zeros(),
            h_robot: SMatrix::zeros(),
            h_landmark: SMatrix::zeros(),
        };
        for (i, c) in tag::tag_corners_in_tag(size_m).iter().enumerate() {
            let p_w = world_from_tag.translation + r_t * c;
            let p_c = r_mc.transpose() * (p_w - p_mc);
            let (px, d_pix, _) = self.camera.project_with_jacobians(&p_c)?;
            let q = r_mb.transpose() * (p_w - nav.p);
            let d_p = -r_mc.transpose();
            let d_th = r_bc.transpose() * so3::hat(&q);
            let d_t = r_mc.transpose();
            let d_phi = -r_mc.transpose() * r_t * so3::hat(c);
            let rows = 2 * i;
            lin.residual
                .fixed_rows_mut::<2>(rows)
                .copy_from(&(z[i] - px));
            lin.h_robot
                .fixed_view_mut::<2, 3>(rows, idx::P)
                .copy_from(&(d_pix * d_p));
            lin.h_robot
                .fixed_view_mut::<2, 3>(rows, idx::TH)
                .copy_from(&(d_pix * d_th));
            lin.h_landmark
                .fixed_view_mut::<2, 3>(rows, 0)
                .copy_from(&(d_pix * d_t));
            lin.h_landmark
                .fixed_view_mut::<2, 3>(rows, 3)
                .copy_from(&(d_pix * d_phi));
        }
        Some(lin)
    }
}

/// Residual and Jacobian of a depth reading (positive down): h = −p_z.
pub fn linearise_depth(nav: &NavState, depth_m: f64) -> (f64, SMatrix<f64, 1, ROBOT_DIM>) {
    let mut h = SMatrix::<f64, 1, ROBOT_DIM>::zeros();
    h[(0, idx::P + 2)] = -1.0;
    (depth_m - (-nav.p.z), h)
}

/// The tag pose implied by a camera-from-tag measurement at the robot's mean: T_MB T_BC T_CT.
pub fn tag_pose_from_observation(rig: &CameraRig, nav: &NavState, camera_from_tag: &Pose) -> Pose {
    nav.pose() * rig.body_from_camera * *camera_from_tag
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{DVector, UnitQuaternion, Vector3};
    use nekton_geom::body_from_camera_down;

    fn rig() -> CameraRig {
        CameraRig {
            camera: PinholeRadtan::from_hfov(640, 480, 80.0, [-0.08, 0.02, 1e-3, -5e-4]),
            body_from_camera: body_from_camera_down(Vector3::new(0.1, 0.0, -0.05)),
        }
    }

    fn scene() -> (NavState, Pose) {
        let nav = NavState {
            p: Vector3::new(0.3, -0.2, -5.0),
            v: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.02, -0.03, 0.6),
            bg: Vector3::zeros(),
            ba: Vector3::zeros(),
        };
        // Face-up tag 2.5 m below: z_T points down.
        let tag = Pose::new(
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.3),
            Vector3::new(0.5, 0.1, -7.5),
        );
        (nav, tag)
    }

    #[test]
    fn jacobians_match_central_differences() {
        let (nav, tag) = scene();
        let r = rig();
        let z = r.predict(&nav, &tag, 0.25).unwrap();
        let lin = r.linearise_tag(&nav, &tag, 0.25, &z).unwrap();
        assert!(lin.residual.norm() < 1e-9);
        let h = 1e-6;
        let flat = |p: [Vector2<f64>; 4]| {
            SVector::<f64, 8>::from_iterator(p.iter().flat_map(|v| [v.x, v.y]))
        };
        for j in 0..ROBOT_DIM {
            let mut d = DVector::zeros(ROBOT_DIM);
            let (mut a, mut b) = (nav, nav);
            d[j] = h;
            a.retract(d.as_view());
            d[j] = -h;
            b.retract(d.as_view());
            let col = (flat(r.predict(&a, &tag, 0.25).unwrap())
                - flat(r.predict(&b, &tag, 0.25).unwrap()))
                / (2.0 * h);
            for i in 0..8 {
                assert!(
                    (lin.h_robot[(i, j)] - col[i]).abs() < 1e-4 * (1.0 + col[i].abs()),
                    "robot [{i},{j}]"
                );
            }
        }
        for j in 0..LANDMARK_DIM {
            let mut d = DVector::zeros(LANDMARK_DIM);
            let (mut a, mut b) = (tag, tag);
            d[j] = h;
            crate::state::retract_landmark(&mut a, d.as_view());
            d[j] = -h;
            crate::state::retract_landmark(&mut b, d.as_view());
            let col = (flat(r.predict(&nav, &a, 0.25).unwrap())
                - flat(r.predict(&nav, &b, 0.25).unwrap()))
                / (2.0 * h);
            for i in 0..8 {
                assert!(
                    (lin.h_landmark[(i, j)] - col[i]).abs() < 1e-4 * (1.0 + col[i].abs()),
                    "landmark [{i},{j}]"
                );
            }
        }
    }

    #[test]
    fn depth_is_minus_z() {
        let (nav, _) = scene();
        let (r, h) = linearise_depth(&nav, 5.1);
        assert!((r - 0.1).abs() < 1e-12);
        assert_eq!(h[(0, 2)], -1.0);
    }
}
