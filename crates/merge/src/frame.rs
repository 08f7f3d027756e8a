//! A robot's team frame with its uncertainty: `T_root_me`, composed from the alignments of the
//! merges that joined its team, and the covariance that composition carries.
//!
//! Every alignment is a 4-DOF transform with parameters `[tx, ty, tz, yaw]` perturbed
//! additively (as [`crate::align::Alignment`] states its covariance): `p_a = Rz(ψ + δψ) p_b +
//! t + δt`. A frame is a product of alignments and their inverses; it keeps its first-order
//! sensitivity to each alignment's error ([`Chain`]), so that an alignment reached by two paths
//! (a team merged through `b` and then re-expressed with `b`'s inverse) is counted once, with
//! its correlations, not twice.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3};
use nekton_geom::Pose;

use crate::RobotIndex;

/// A robot's team at the end of a run: the team's root (its first-named member, whose map frame
/// is the team's) and `T_root_me` with the covariance of its `[tx, ty, tz, yaw]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TeamFrame {
    /// The robot whose map frame the team's results are in.
    pub root: RobotIndex,
    /// `T_root_me`: the robot's map frame in the team's.
    pub root_from_me: Pose,
    /// Covariance of `root_from_me`'s `[tx, ty, tz, yaw]` (m², rad²; yaw about +z of the root's
    /// frame, the translation perturbed in the root's frame): zero for the root itself.
    pub covariance: Matrix4<f64>,
}

impl TeamFrame {
    /// A robot alone in its team: its own frame, known exactly.
    pub fn own(me: RobotIndex) -> Self {
        Self {
            root: me,
            root_from_me: Pose::identity(),
            covariance: Matrix4::zeros(),
        }
    }

    /// A pose of the robot's map frame, `me_from_body`, in the team's frame.
    pub fn pose(&self, me_from_body: &Pose) -> Pose {
        self.root_from_me * *me_from_body
    }

    /// The covariance of [`TeamFrame::pose`] of `me_from_body` (covariance.csv's convention:
    /// position in the map frame, rotation as a right perturbation in the body frame) from its
    /// covariance `cov` in the robot's own frame: rotated into the team's frame, plus the
    /// frame's own uncertainty, `J Σ_T Jᵀ` with `δp = δt + ẑ × (R p) δψ` and `δθ_B = R_rootBᵀ ẑ δψ`
    /// (the robot's estimate and the alignment taken as independent).
    pub fn pose_covariance(&self, me_from_body: &Pose, cov: &Matrix6<f64>) -> Matrix6<f64> {
        let r = *self.root_from_me.rotation.to_rotation_matrix().matrix();
        let mut spin = Matrix6::identity();
        spin.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        let rotated = spin * cov * spin.transpose();
        let rp = r * me_from_body.translation;
        let root_from_body = self.root_from_me.rotation * me_from_body.rotation;
        let z_body = root_from_body.inverse() * Vector3::z();
        let mut j = nalgebra::Matrix6x4::zeros();
        j.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        j[(0, 3)] = -rp.y;
        j[(1, 3)] = rp.x;
        j.fixed_view_mut::<3, 1>(3, 3).copy_from(&z_body);
        symmetric6(&(rotated + j * self.covariance * j.transpose()))
    }

    /// The covariance of a position `p_me` of the robot's map frame in the team's frame, from
    /// its covariance `cov` in the robot's frame (as [`TeamFrame::pose_covariance`]).
    pub fn position_covariance(&self, p_me: &Vector3<f64>, cov: &Matrix3<f64>) -> Matrix3<f64> {
        let r = *self.root_from_me.rotation.to_rotation_matrix().matrix();
        let j = crate::align::transform_jacobian(&self.root_from_me, p_me);
        let c = r * cov * r.transpose() + j * self.covariance * j.transpose();
        (c + c.transpose()) * 0.5
    }
}

fn symmetric6(m: &Matrix6<f64>) -> Matrix6<f64> {
    (m + m.transpose()) * 0.5
}

/// A 4-DOF transform and its first-order sensitivity to the errors of the alignments it is made
/// of: `δparams = Σ_l J_l δ_l` over alignments `l`, independent with covariances `Σ_l`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Chain {
    pub(crate) pose: Pose,
    /// `J_l` by alignment index.
    jac: BTreeMap<usize, Matrix4<f64>>,
}

/// `ẑ × v`.
fn z_cross(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(-v.y, v.x, 0.0)
}

impl Chain {
    /// The identity, known exactly.
    pub(crate) fn identity() -> Self {
        Self {
            pose: Pose::identity(),
            jac: BTreeMap::new(),
        }
    }

    /// Alignment `index` itself.
    pub(crate) fn alignment(index: usize, pose: Pose) -> Self {
        Self {
            pose,
            jac: BTreeMap::from([(index, Matrix4::identity())]),
        }
    }

    /// `self · other`: `t = t_A + R_A t_B`, `ψ = ψ_A + ψ_B`.
    pub(crate) fn then(&self, other: &Chain) -> Chain {
        let r = *self.pose.rotation.to_rotation_matrix().matrix();
        let mut d_a = Matrix4::identity();
        d_a.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&z_cross(&(r * other.pose.translation)));
        let mut d_b = Matrix4::identity();
        d_b.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        let mut jac = BTreeMap::new();
        for (l, j) in &self.jac {
            *jac.entry(*l).or_insert_with(Matrix4::zeros) += d_a * j;
        }
        for (l, j) in &other.jac {
            *jac.entry(*l).or_insert_with(Matrix4::zeros) += d_b * j;
        }
        Chain {
            pose: self.pose * other.pose,
            jac,
        }
    }

    /// `self⁻¹`: `t' = −R_Aᵀ t_A`, `ψ' = −ψ_A`.
    pub(crate) fn inverse(&self) -> Chain {
        let pose = self.pose.inverse();
        let r = *self.pose.rotation.to_rotation_matrix().matrix();
        let mut d = Matrix4::zeros();
        d.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-r.transpose()));
        d.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&(-z_cross(&pose.translation)));
        d[(3, 3)] = -1.0;
        Chain {
            pose,
            jac: self.jac.iter().map(|(l, j)| (*l, d * j)).collect(),
        }
    }

    /// The covariance of its parameters, given each alignment's.
    pub(crate) fn covariance(&self, alignments: &[Matrix4<f64>]) -> Matrix4<f64> {
        let mut c = Matrix4::zeros();
        for (l, j) in &self.jac {
            if let Some(s) = alignments.get(*l) {
                c += j * s * j.transpose();
            }
        }
        (c + c.transpose()) * 0.5
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use nalgebra::{UnitQuaternion, Vector4};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;

    fn pose4(p: &Vector4<f64>) -> Pose {
        Pose::new(
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), p.w),
            Vector3::new(p.x, p.y, p.z),
        )
    }

    fn params(t: &Pose) -> Vector4<f64> {
        let (_, _, yaw) = t.rotation.euler_angles();
        Vector4::new(t.translation.x, t.translation.y, t.translation.z, yaw)
    }

    fn perturbed(t: &Pose, d: &Vector4<f64>) -> Pose {
        pose4(&(params(t) + d))
    }

    /// `T_a2 = A · B⁻¹ · (B · C)`, which holds B twice: the chain's covariance is that of
    /// `A · C`, checked against Monte Carlo over the alignments' errors.
    #[test]
    fn chains_count_a_shared_alignment_once_and_match_monte_carlo() {
        let a = pose4(&Vector4::new(3.0, -2.0, 0.5, 0.7));
        let b = pose4(&Vector4::new(-10.0, 4.0, -0.2, -1.9));
        let c = pose4(&Vector4::new(20.0, 15.0, 1.0, 2.5));
        let sd = [0.05, 0.03, 0.02, 0.01];
        let cov = Matrix4::from_diagonal(&Vector4::from_iterator(sd.iter().map(|s| s * s)));
        let covs = vec![cov, cov * 4.0, cov * 0.5];
        let ca = Chain::alignment(0, a);
        let cb = Chain::alignment(1, b);
        let cc = Chain::alignment(2, c);
        let chain = ca.then(&cb.inverse()).then(&cb.then(&cc));
        assert!((params(&chain.pose) - params(&(a * c))).norm() < 1e-9);
        let analytic = chain.covariance(&covs);
        let direct = ca.then(&cc).covariance(&covs);
        assert!(
            (analytic - direct).abs().max() < 1e-12,
            "{analytic} vs {direct}"
        );
        assert!(analytic[(0, 0)] > covs[0][(0, 0)]);

        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let mut draw = |s: &Matrix4<f64>| -> Vector4<f64> {
            let l = s.cholesky().unwrap().l();
            l * Vector4::from_fn(|_, _| StandardNormal.sample(&mut rng))
        };
        let n = 20_000;
        let mut sum = Matrix4::zeros();
        for _ in 0..n {
            let (da, db, dc) = (draw(&covs[0]), draw(&covs[1]), draw(&covs[2]));
            let bp = perturbed(&b, &db);
            let t = perturbed(&a, &da) * bp.inverse() * (bp * perturbed(&c, &dc));
            let mut e = params(&t) - params(&chain.pose);
            e.w = (e.w + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            sum += e * e.transpose();
        }
        let sampled = sum / n as f64;
        for i in 0..4 {
            let ratio = sampled[(i, i)] / analytic[(i, i)];
            assert!((0.95..1.05).contains(&ratio), "{i}: {ratio}");
        }
    }

    /// A pose in the team frame: its covariance from the robot's own plus the frame's, checked
    /// against Monte Carlo of the pose error in covariance.csv's convention.
    #[test]
    fn pose_covariance_adds_the_frames_uncertainty() {
        let frame = TeamFrame {
            root: RobotIndex::new(0).unwrap(),
            root_from_me: pose4(&Vector4::new(12.0, -3.0, 0.4, 1.1)),
            covariance: Matrix4::from_diagonal(&Vector4::new(4e-3, 1e-3, 2e-4, 3e-4)),
        };
        let me_from_body = Pose::new(
            UnitQuaternion::from_euler_angles(0.1, -0.05, 2.0),
            Vector3::new(25.0, 8.0, -6.0),
        );
        let own =
            Matrix6::from_diagonal(&nalgebra::Vector6::new(1e-3, 2e-3, 5e-4, 1e-5, 2e-5, 4e-4));
        let analytic = frame.pose_covariance(&me_from_body, &own);
        let truth = frame.pose(&me_from_body);
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let lt = frame.covariance.cholesky().unwrap().l();
        let lo = own.cholesky().unwrap().l();
        let n = 20_000;
        let mut sum = Matrix6::zeros();
        for _ in 0..n {
            let dt = lt * Vector4::from_fn(|_, _| StandardNormal.sample(&mut rng));
            let d = lo * nalgebra::Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
            let body = Pose::new(
                me_from_body.rotation * UnitQuaternion::from_scaled_axis(d.fixed_rows::<3>(3)),
                me_from_body.translation + d.fixed_rows::<3>(0),
            );
            let est = perturbed(&frame.root_from_me, &dt) * body;
            let e = nekton_geom::se3::pose_error(&est, &truth);
            sum += e * e.transpose();
        }
        let sampled = sum / n as f64;
        for i in 0..6 {
            let ratio = sampled[(i, i)] / analytic[(i, i)];
            assert!((0.95..1.05).contains(&ratio), "{i}: {ratio}");
        }
        let p = frame.position_covariance(
            &me_from_body.translation,
            &own.fixed_view::<3, 3>(0, 0).into(),
        );
        assert!((p - analytic.fixed_view::<3, 3>(0, 0)).abs().max() < 1e-12);
    }
}
