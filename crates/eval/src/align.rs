//! Umeyama alignment (Umeyama 1991, "Least-squares estimation of transformation parameters
//! between two point patterns") of an estimated trajectory to a reference, as evo's
//! `umeyama_alignment` and `PosePath3D.align` do it.
//!
//! Given estimated positions `x_i` and reference positions `y_i`, find `c`, `R`, `t` minimising
//! `Σ |y_i − (c R x_i + t)|²`: with means `μx`, `μy`, variance `σx² = 1/n Σ |x_i − μx|²` and
//! cross-covariance `Σxy = 1/n Σ (y_i − μy)(x_i − μx)ᵀ = U D Vᵀ`, the rotation is `R = U S Vᵀ`
//! with `S = diag(1, 1, −1)` when `det U · det V < 0` (a reflection would fit better; the sign
//! goes on the smallest singular value) else `I`; the scale is `c = tr(D S) / σx²` (1 for SE(3));
//! and `t = μy − c R μx`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use nekton_geom::Pose;
use serde::{Deserialize, Serialize};

use crate::{EvalError, Trajectory};

/// Which transform to fit before computing errors (evo: none, `-a`, `-as`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Alignment {
    /// Compare in the frames as given (initial poses known).
    #[default]
    None,
    /// Rotation and translation (`evo_ape -a`).
    Se3,
    /// Rotation, translation and scale (`evo_ape -as`), for monocular estimates.
    Sim3,
}

/// A similarity transform `p ↦ scale · rotation · p + translation`; for the alignment, it is
/// `reference_from_estimate`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sim3 {
    /// Rotation.
    pub rotation: Rotation3<f64>,
    /// Translation, metres.
    pub translation: Vector3<f64>,
    /// Scale (1 for a rigid transform).
    pub scale: f64,
}

impl Default for Sim3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Sim3 {
    /// The identity.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
            scale: 1.0,
        }
    }

    /// `scale · R p + t`.
    pub fn transform_point(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * (self.scale * point) + self.translation
    }

    /// `self * pose` with the scale acting on the translation only (evo: `scale` then
    /// `transform`), so the result is again a rigid pose.
    pub fn transform_pose(&self, pose: &Pose) -> Pose {
        let rotation = UnitQuaternion::from_rotation_matrix(&self.rotation);
        Pose::new(
            rotation * pose.rotation,
            self.transform_point(&pose.translation),
        )
    }

    /// Every pose of `trajectory` transformed by [`Sim3::transform_pose`]; timestamps kept.
    pub fn transform_trajectory(&self, trajectory: &Trajectory) -> Trajectory {
        trajectory.map_poses(|p| self.transform_pose(p))
    }
}

/// The transform `target_from_source` minimising `Σ |target_i − T(source_i)|²` (see the module
/// doc); with `with_scale` false the scale is fixed to 1 (SE(3)).
///
/// Errors: [`EvalError::LengthMismatch`] for lists of different lengths, [`EvalError::NoPoses`]
/// for empty ones, [`EvalError::DegenerateAlignment`] when fewer than two singular values of the
/// cross-covariance exceed machine epsilon (points on a line or a single point), as in evo.
pub fn umeyama(
    source: &[Vector3<f64>],
    target: &[Vector3<f64>],
    with_scale: bool,
) -> Result<Sim3, EvalError> {
    if source.len() != target.len() {
        return Err(EvalError::LengthMismatch {
            reference: target.len(),
            estimate: source.len(),
        });
    }
    if source.is_empty() {
        return Err(EvalError::NoPoses);
    }
    let n = source.len() as f64;
    let mean_x = source.iter().sum::<Vector3<f64>>() / n;
    let mean_y = target.iter().sum::<Vector3<f64>>() / n;
    let sigma_x = source
        .iter()
        .map(|x| (x - mean_x).norm_squared())
        .sum::<f64>()
        / n;
    let mut outer_sum = Matrix3::zeros();
    for (x, y) in source.iter().zip(target) {
        outer_sum += (y - mean_y) * (x - mean_x).transpose();
    }
    let cov_xy = outer_sum / n;

    let svd = cov_xy.svd(true, true);
    let rank = svd
        .singular_values
        .iter()
        .filter(|&&d| d > f64::EPSILON)
        .count();
    if rank < 2 {
        return Err(EvalError::DegenerateAlignment { rank });
    }
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        unreachable!("SVD was asked for U and Vᵀ")
    };
    let mut s = Vector3::repeat(1.0);
    if u.determinant() * v_t.determinant() < 0.0 {
        // nalgebra sorts singular values, but flip the smallest explicitly so the result does
        // not depend on that.
        s[svd.singular_values.imin()] = -1.0;
    }
    let rotation = u * Matrix3::from_diagonal(&s) * v_t;
    let scale = if with_scale {
        svd.singular_values.component_mul(&s).sum() / sigma_x
    } else {
        1.0
    };
    Ok(Sim3 {
        rotation: Rotation3::from_matrix_unchecked(rotation),
        translation: mean_y - scale * (rotation * mean_x),
        scale,
    })
}

/// The estimate aligned to the reference (pose by pose, associated already) and the transform
/// `reference_from_estimate` that did it (identity for [`Alignment::None`]); fitted on all
/// positions, like evo's `align` with the default `n = -1`.
pub fn align_trajectory(
    reference: &Trajectory,
    estimate: &Trajectory,
    alignment: Alignment,
) -> Result<(Trajectory, Sim3), EvalError> {
    if reference.len() != estimate.len() {
        return Err(EvalError::LengthMismatch {
            reference: reference.len(),
            estimate: estimate.len(),
        });
    }
    let with_scale = match alignment {
        Alignment::None => return Ok((estimate.clone(), Sim3::identity())),
        Alignment::Se3 => false,
        Alignment::Sim3 => true,
    };
    let transform = umeyama(&estimate.positions(), &reference.positions(), with_scale)?;
    Ok((transform.transform_trajectory(estimate), transform))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Non-coplanar points, so every rotation is identifiable.
    fn points() -> Vec<Vector3<f64>> {
        (0..20)
            .map(|i| {
                let t = f64::from(i);
                Vector3::new(
                    (0.7 * t).sin() * 2.0,
                    (0.3 * t).cos() + 0.1 * t,
                    0.05 * t * t,
                )
            })
            .collect()
    }

    fn known() -> Sim3 {
        Sim3 {
            rotation: Rotation3::from_scaled_axis(Vector3::new(0.3, -1.1, 2.0)),
            translation: Vector3::new(1.5, -2.0, 0.25),
            scale: 1.0,
        }
    }

    #[test]
    fn recovers_rotation_and_translation() {
        let truth = known();
        let x = points();
        let y: Vec<_> = x.iter().map(|p| truth.transform_point(p)).collect();
        let fit = umeyama(&x, &y, false).unwrap();
        assert!(fit.rotation.angle_to(&truth.rotation) < 1e-10);
        assert!((fit.translation - truth.translation).norm() < 1e-10);
        assert_eq!(fit.scale, 1.0);
    }

    #[test]
    fn sim3_recovers_scale() {
        let truth = Sim3 {
            scale: 2.5,
            ..known()
        };
        let x = points();
        let y: Vec<_> = x.iter().map(|p| truth.transform_point(p)).collect();
        let fit = umeyama(&x, &y, true).unwrap();
        assert!((fit.scale - 2.5).abs() < 1e-10, "scale {}", fit.scale);
        assert!(fit.rotation.angle_to(&truth.rotation) < 1e-10);
        assert!((fit.translation - truth.translation).norm() < 1e-9);
        // Without scale the fit keeps scale 1 and cannot reach zero residual.
        assert_eq!(umeyama(&x, &y, false).unwrap().scale, 1.0);
    }

    #[test]
    fn mirrored_points_still_give_a_rotation() {
        // Targets are a reflection of the sources: the best proper rotation has det +1.
        let x = points();
        let y: Vec<_> = x.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
        let fit = umeyama(&x, &y, false).unwrap();
        assert!((fit.rotation.matrix().determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn degenerate_and_bad_inputs() {
        let line: Vec<_> = (0..5)
            .map(|i| Vector3::new(f64::from(i), 0.0, 0.0))
            .collect();
        assert!(matches!(
            umeyama(&line, &line, false),
            Err(EvalError::DegenerateAlignment { rank: 1 })
        ));
        assert!(matches!(umeyama(&[], &[], false), Err(EvalError::NoPoses)));
        assert!(matches!(
            umeyama(&line, &line[1..], false),
            Err(EvalError::LengthMismatch { .. })
        ));
    }
}
