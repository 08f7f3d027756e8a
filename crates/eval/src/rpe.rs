//! Relative pose error, translation part (evo's `RPE` with `PoseRelation.translation_part`).
//!
//! For a pair of indices `(i, j)`, with reference poses `Q` and estimated poses `P`, the error
//! pose is `E = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)` (Sturm et al. 2012, TUM RGB-D benchmark) and the error
//! is `|translation(E)|`. Pairs are chosen from the estimate (or the reference) by a delta in
//! frames or in metres of travelled path, as evo's `id_pairs_from_delta`.

use nalgebra::Vector3;
use nekton_geom::Pose;

use crate::align::{Alignment, Sim3, align_trajectory};
use crate::search::first_nearest_zero;
use crate::{ErrorStats, EvalError, Trajectory};

/// evo's default `--delta_tol`: the tolerance in metres is `delta * rel_delta_tol`.
pub const DEFAULT_REL_DELTA_TOL: f64 = 0.1;

/// The spacing of the pose pairs (evo's `--delta` with `--delta_unit f` or `m`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Delta {
    /// Index distance, at least 1.
    Frames(usize),
    /// Travelled path length, metres, finite and non-negative.
    Metres(f64),
}

impl std::fmt::Display for Delta {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Frames(n) => write!(f, "{n} frames"),
            Self::Metres(m) => write!(f, "{m} m"),
        }
    }
}

/// Options of [`rpe()`], with evo's defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RpeOptions {
    /// Pair spacing (default 1 frame).
    pub delta: Delta,
    /// Relative tolerance for [`Delta::Metres`] with `all_pairs` (default 0.1).
    pub rel_delta_tol: f64,
    /// Use every pair at the delta rather than consecutive, non-overlapping pairs.
    pub all_pairs: bool,
    /// Choose the pairs on the reference instead of the (aligned) estimate.
    pub pairs_from_reference: bool,
    /// Alignment applied to the estimate first (`evo_rpe -a` is [`Alignment::Se3`], which
    /// leaves the RPE unchanged; [`Alignment::Sim3`] does change it through the scale).
    pub alignment: Alignment,
}

impl Default for RpeOptions {
    fn default() -> Self {
        Self {
            delta: Delta::Frames(1),
            rel_delta_tol: DEFAULT_REL_DELTA_TOL,
            all_pairs: false,
            pairs_from_reference: false,
            alignment: Alignment::None,
        }
    }
}

/// Per-pair relative errors and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct RpeResult {
    /// The index pairs `(i, j)` into the associated trajectories.
    pub pairs: Vec<(usize, usize)>,
    /// `|translation((Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j))|`, metres, one per pair.
    pub errors: Vec<f64>,
    /// Statistics of `errors`.
    pub stats: ErrorStats,
    /// The alignment used, `reference_from_estimate`.
    pub alignment: Sim3,
}

/// RPE of associated trajectories (see [`associate()`](crate::associate())).
///
/// Errors: [`EvalError::InvalidDelta`] for 0 frames or a negative or non-finite distance,
/// [`EvalError::LengthMismatch`], and [`EvalError::NoPairs`] when the delta selects nothing.
pub fn rpe(
    reference: &Trajectory,
    estimate: &Trajectory,
    options: &RpeOptions,
) -> Result<RpeResult, EvalError> {
    match options.delta {
        Delta::Frames(0) => return Err(EvalError::InvalidDelta("0 frames".into())),
        Delta::Metres(m) if !(m.is_finite() && m >= 0.0) => {
            return Err(EvalError::InvalidDelta(format!(
                "{m} m (must be finite and non-negative)"
            )));
        }
        _ => {}
    }
    let (estimate, alignment) = align_trajectory(reference, estimate, options.alignment)?;
    let chooser = if options.pairs_from_reference {
        reference
    } else {
        &estimate
    };
    let pairs = match options.delta {
        Delta::Frames(n) => pairs_by_index(chooser.len(), n, options.all_pairs),
        Delta::Metres(m) => pairs_by_path(
            &chooser.positions(),
            m,
            m * options.rel_delta_tol,
            options.all_pairs,
        ),
    };
    if pairs.is_empty() {
        return Err(EvalError::NoPairs {
            delta: options.delta.to_string(),
        });
    }
    let q = reference.poses();
    let p = estimate.poses();
    let errors: Vec<f64> = pairs
        .iter()
        .map(|&(i, j)| {
            relative_error(&q[i], &q[j], &p[i], &p[j])
                .translation
                .norm()
        })
        .collect();
    Ok(RpeResult {
        stats: ErrorStats::from_errors(&errors)?,
        pairs,
        errors,
        alignment,
    })
}

/// `(Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j)`: the estimated motion seen from the reference motion's end.
fn relative_error(q_i: &Pose, q_j: &Pose, p_i: &Pose, p_j: &Pose) -> Pose {
    let reference_motion = q_i.inverse() * *q_j;
    let estimated_motion = p_i.inverse() * *p_j;
    reference_motion.inverse() * estimated_motion
}

/// Pairs at an index distance of `delta` among `len` poses (evo's `filter_pairs_by_index`):
/// consecutive `(0, d), (d, 2d), …`, or with `all_pairs` every `(i, i + d)`.
///
/// # Panics
/// If `delta` is 0.
pub fn pairs_by_index(len: usize, delta: usize, all_pairs: bool) -> Vec<(usize, usize)> {
    assert!(delta > 0, "an index delta of 0 selects no pairs");
    if all_pairs {
        (0..len.saturating_sub(delta))
            .map(|i| (i, i + delta))
            .collect()
    } else {
        let ids: Vec<usize> = (0..len).step_by(delta).collect();
        ids.windows(2).map(|w| (w[0], w[1])).collect()
    }
}

/// Pairs a travelled path of `delta` metres apart (evo's `filter_pairs_by_path`).
///
/// Consecutive (default): pose 0 is marked; walking on, the path since the last mark is summed,
/// and a pose is marked when that sum reaches `delta` (then the sum restarts); the pairs join
/// successive marks, and `tol` is not used. (evo 1.38 marks pose 0; evo up to 1.36 started at
/// the first pose where the path reached `delta`, which drops the first stretch.) With
/// `all_pairs`, each pose `i` is paired with the later pose whose accumulated distance from `i`
/// is nearest to `delta` (the first such on a tie), if within `tol`.
pub fn pairs_by_path(
    positions: &[Vector3<f64>],
    delta: f64,
    tol: f64,
    all_pairs: bool,
) -> Vec<(usize, usize)> {
    if all_pairs {
        let mut distances = Vec::with_capacity(positions.len());
        let mut total = 0.0;
        for (k, p) in positions.iter().enumerate() {
            if k > 0 {
                total += (p - positions[k - 1]).norm();
            }
            distances.push(total);
        }
        let mut pairs = Vec::new();
        for i in 0..distances.len().saturating_sub(1) {
            let later = &distances[i + 1..];
            // `later[k] − d_i − delta` is non-decreasing in k, so bisection finds numpy's argmin.
            let nearest = first_nearest_zero(later.len(), |k| (later[k] - distances[i]) - delta);
            if let Some((k, diff)) = nearest
                && diff <= tol
            {
                pairs.push((i, i + 1 + k));
            }
        }
        pairs
    } else {
        if positions.is_empty() {
            return Vec::new();
        }
        let mut ids = vec![0];
        let mut current_path = 0.0;
        for i in 1..positions.len() {
            current_path += (positions[i] - positions[i - 1]).norm();
            if current_path >= delta {
                ids.push(i);
                current_path = 0.0;
            }
        }
        ids.windows(2).map(|w| (w[0], w[1])).collect()
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;
    use proptest::prelude::*;

    use super::*;
    use crate::search::first_nearest_zero_linear;

    fn wavy(n: usize) -> Trajectory {
        let poses = (0..n)
            .map(|i| {
                let t = i as f64 * 0.1;
                Pose::new(
                    UnitQuaternion::from_scaled_axis(Vector3::new(0.1 * t, -0.2, t)),
                    Vector3::new(t, (2.0 * t).sin(), 0.1 * t * t),
                )
            })
            .collect();
        Trajectory::new((0..n).map(|i| i as f64).collect(), poses).unwrap()
    }

    fn along_x(xs: &[f64]) -> Vec<Vector3<f64>> {
        xs.iter().map(|&x| Vector3::new(x, 0.0, 0.0)).collect()
    }

    #[test]
    fn perfect_trajectory_has_zero_rpe() {
        let reference = wavy(30);
        for delta in [Delta::Frames(1), Delta::Frames(4), Delta::Metres(0.5)] {
            for all_pairs in [false, true] {
                let options = RpeOptions {
                    delta,
                    all_pairs,
                    alignment: Alignment::Se3,
                    ..RpeOptions::default()
                };
                let r = rpe(&reference, &reference, &options).unwrap();
                assert!(
                    r.stats.max < 1e-12,
                    "{delta}, all_pairs {all_pairs}: {:?}",
                    r.stats
                );
            }
        }
    }

    #[test]
    fn rigidly_moved_estimate_has_zero_rpe_even_unaligned() {
        let reference = wavy(20);
        let moved = Pose::new(
            UnitQuaternion::from_scaled_axis(Vector3::new(0.4, 0.1, -1.0)),
            Vector3::new(3.0, -1.0, 2.0),
        );
        let estimate = reference.map_poses(|p| moved * *p);
        let r = rpe(&reference, &estimate, &RpeOptions::default()).unwrap();
        assert_eq!(r.pairs.len(), 19);
        assert!(r.stats.max < 1e-12);
    }

    #[test]
    fn a_step_error_shows_in_one_pair() {
        let reference = wavy(10);
        let jump = Vector3::new(0.0, 0.0, 0.25);
        let estimate = Trajectory::new(
            reference.stamps().to_vec(),
            reference
                .poses()
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    if i >= 5 {
                        Pose::new(p.rotation, p.translation + jump)
                    } else {
                        *p
                    }
                })
                .collect(),
        )
        .unwrap();
        let r = rpe(&reference, &estimate, &RpeOptions::default()).unwrap();
        let big: Vec<_> = r.errors.iter().filter(|&&e| e > 1e-9).collect();
        assert_eq!(big.len(), 1);
        assert!((big[0] - 0.25).abs() < 1e-12);
    }

    #[test]
    fn index_pairs() {
        assert_eq!(pairs_by_index(7, 3, false), vec![(0, 3), (3, 6)]);
        assert_eq!(pairs_by_index(5, 3, true), vec![(0, 3), (1, 4)]);
        assert!(pairs_by_index(2, 3, true).is_empty());
    }

    #[test]
    fn path_pairs_consecutive_start_at_pose_0() {
        let p = along_x(&[0.0, 0.6, 1.2, 1.8, 2.4, 3.0, 3.6]);
        // Marks: 0, then where the path since the last mark reaches 1 m: 2, 4, 6 (1.2 m each).
        assert_eq!(
            pairs_by_path(&p, 1.0, 0.1, false),
            vec![(0, 2), (2, 4), (4, 6)]
        );
        assert!(pairs_by_path(&p[..2], 1.0, 0.1, false).is_empty());
        assert!(pairs_by_path(&[], 1.0, 0.1, false).is_empty());
    }

    #[test]
    fn path_pairs_all_respect_the_tolerance() {
        let p = along_x(&[0.0, 0.5, 1.0, 1.05, 2.0, 2.2]);
        // From 0: nearest 1.0 (idx 2); from 1: 1.5 vs 0.55 → idx 4 (1.5 − 1 = 0.5 > tol) no;
        // from 2: 1.0 (idx 4); from 3: 0.95 (idx 4); from 4: 0.2 no.
        assert_eq!(
            pairs_by_path(&p, 1.0, 0.1, true),
            vec![(0, 2), (2, 4), (3, 4)]
        );
    }

    #[test]
    fn bad_deltas() {
        let t = wavy(5);
        let with = |delta| RpeOptions {
            delta,
            ..RpeOptions::default()
        };
        assert!(matches!(
            rpe(&t, &t, &with(Delta::Frames(0))),
            Err(EvalError::InvalidDelta(_))
        ));
        assert!(matches!(
            rpe(&t, &t, &with(Delta::Metres(-1.0))),
            Err(EvalError::InvalidDelta(_))
        ));
        assert!(matches!(
            rpe(&t, &t, &with(Delta::Frames(10))),
            Err(EvalError::NoPairs { delta }) if delta == "10 frames"
        ));
    }

    proptest! {
        #[test]
        fn all_pairs_path_bisection_equals_scan(
            steps in prop::collection::vec(0u8..5, 1..40),
            delta in prop::sample::select(vec![0.3, 1.0, 1.7]),
        ) {
            let mut x = 0.0;
            let xs: Vec<f64> = steps.iter().map(|&s| { x += f64::from(s) * 0.1; x }).collect();
            // Accumulated like evo (a running sum of step lengths), so a tolerance boundary
            // falls the same way for both searches.
            let mut total = 0.0;
            let d: Vec<f64> = xs
                .iter()
                .enumerate()
                .map(|(k, v)| {
                    if k > 0 {
                        total += (v - xs[k - 1]).abs();
                    }
                    total
                })
                .collect();
            let tol = 0.1 * delta;
            let mut expected = Vec::new();
            for i in 0..d.len().saturating_sub(1) {
                let later = &d[i + 1..];
                if let Some((k, diff)) = first_nearest_zero_linear(later.len(), |k| (later[k] - d[i]) - delta)
                    && diff <= tol
                {
                    expected.push((i, i + 1 + k));
                }
            }
            prop_assert_eq!(pairs_by_path(&along_x(&xs), delta, tol, true), expected);
        }
    }
}
