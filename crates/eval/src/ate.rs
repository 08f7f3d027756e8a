//! Absolute trajectory error, translation part (evo's `APE` with `PoseRelation.translation_part`).

use crate::align::{Alignment, Sim3, align_trajectory};
use crate::{ErrorStats, EvalError, Trajectory};

/// Per-pair absolute position errors and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct AteResult {
    /// `|p_estimate,i − p_reference,i|` after alignment, metres, one per associated pair.
    pub errors: Vec<f64>,
    /// Statistics of `errors`.
    pub stats: ErrorStats,
    /// The alignment used, `reference_from_estimate` (identity for [`Alignment::None`]).
    pub alignment: Sim3,
    /// The estimate after alignment.
    pub aligned_estimate: Trajectory,
}

/// ATE of associated trajectories (i-th pose of each belong together, see
/// [`associate()`](crate::associate())): the estimate is aligned to the reference with
/// `alignment` (Umeyama on all positions), then each error is the distance between the
/// positions, `|t_est − t_ref|`, as evo computes the translation part of APE.
pub fn ate(
    reference: &Trajectory,
    estimate: &Trajectory,
    alignment: Alignment,
) -> Result<AteResult, EvalError> {
    if reference.is_empty() {
        return Err(EvalError::NoPoses);
    }
    let (aligned_estimate, alignment) = align_trajectory(reference, estimate, alignment)?;
    let errors: Vec<f64> = aligned_estimate
        .poses()
        .iter()
        .zip(reference.poses())
        .map(|(e, r)| (e.translation - r.translation).norm())
        .collect();
    Ok(AteResult {
        stats: ErrorStats::from_errors(&errors)?,
        errors,
        alignment,
        aligned_estimate,
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::{UnitQuaternion, Vector3};
    use nekton_geom::Pose;

    use super::*;

    /// A non-planar helix with turning orientation.
    fn helix(n: usize) -> Trajectory {
        let poses = (0..n)
            .map(|i| {
                let t = i as f64 * 0.1;
                Pose::new(
                    UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.1 * t, t)),
                    Vector3::new(t.cos(), t.sin(), 0.2 * t),
                )
            })
            .collect();
        Trajectory::new((0..n).map(|i| i as f64 * 0.1).collect(), poses).unwrap()
    }

    #[test]
    fn constant_offset_is_removed_by_se3_and_measured_without() {
        let reference = helix(50);
        let offset = Vector3::new(0.3, -0.4, 1.2);
        let estimate = reference.map_poses(|p| Pose::new(p.rotation, p.translation + offset));

        let raw = ate(&reference, &estimate, Alignment::None).unwrap();
        let expected = offset.norm();
        for e in &raw.errors {
            assert!((e - expected).abs() < 1e-12);
        }
        assert!((raw.stats.rmse - expected).abs() < 1e-12);
        assert!(raw.stats.std < 1e-12);

        let aligned = ate(&reference, &estimate, Alignment::Se3).unwrap();
        assert!(aligned.stats.max < 1e-9, "max {}", aligned.stats.max);
        assert!((aligned.alignment.translation + offset).norm() < 1e-9);
    }

    #[test]
    fn sim3_removes_a_scaled_rigid_motion() {
        let reference = helix(40);
        let truth = Sim3 {
            rotation: nalgebra::Rotation3::from_scaled_axis(Vector3::new(0.2, 0.5, -0.7)),
            translation: Vector3::new(4.0, 1.0, -2.0),
            scale: 0.4,
        };
        // estimate = truth⁻¹ applied to the reference, so aligning must find `truth`.
        let inverse = Sim3 {
            rotation: truth.rotation.inverse(),
            translation: -(truth.rotation.inverse() * truth.translation) / truth.scale,
            scale: 1.0 / truth.scale,
        };
        let estimate = inverse.transform_trajectory(&reference);
        let se3 = ate(&reference, &estimate, Alignment::Se3).unwrap();
        assert!(se3.stats.rmse > 0.1);
        let sim3 = ate(&reference, &estimate, Alignment::Sim3).unwrap();
        assert!(sim3.stats.max < 1e-9);
        assert!((sim3.alignment.scale - truth.scale).abs() < 1e-10);
    }

    #[test]
    fn unassociated_inputs_are_refused() {
        let reference = helix(5);
        let estimate = helix(4);
        assert!(matches!(
            ate(&reference, &estimate, Alignment::None),
            Err(EvalError::LengthMismatch {
                reference: 5,
                estimate: 4
            })
        ));
        assert!(matches!(
            ate(
                &Trajectory::default(),
                &Trajectory::default(),
                Alignment::None
            ),
            Err(EvalError::NoPoses)
        ));
    }
}
