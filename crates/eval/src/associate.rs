//! Matching an estimate to a reference by timestamp, as evo's `associate_trajectories`.

use crate::search::first_nearest_zero_linear;
use crate::{EvalError, Trajectory};

/// evo's default `--t_max_diff`, seconds.
pub const DEFAULT_T_MAX_DIFF: f64 = 0.01;

/// Options of [`associate()`] (evo's `--t_max_diff` and `--t_offset`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AssociateOptions {
    /// Largest accepted `|t_reference − t_estimate|`, seconds (inclusive).
    pub t_max_diff: f64,
    /// Added to every estimated timestamp before matching, seconds.
    pub t_offset: f64,
}

impl Default for AssociateOptions {
    fn default() -> Self {
        Self {
            t_max_diff: DEFAULT_T_MAX_DIFF,
            t_offset: 0.0,
        }
    }
}

/// Two trajectories of equal length whose i-th poses belong together.
#[derive(Debug, Clone, PartialEq)]
pub struct Association {
    /// The matched reference poses.
    pub reference: Trajectory,
    /// The matched estimated poses (timestamps as read, without the offset).
    pub estimate: Trajectory,
    /// Index in the input reference of each matched pose.
    pub reference_ids: Vec<usize>,
    /// Index in the input estimate of each matched pose.
    pub estimate_ids: Vec<usize>,
    /// Pairs that were possible at most: the length of the shorter input.
    pub max_pairs: usize,
}

impl Association {
    /// Number of matched pairs.
    pub fn len(&self) -> usize {
        self.reference_ids.len()
    }

    /// Whether nothing was matched (never true for a value returned by [`associate()`]).
    pub fn is_empty(&self) -> bool {
        self.reference_ids.is_empty()
    }
}

/// Matches `estimate` to `reference` by timestamp, exactly as evo 1.38 does (`--sync_method
/// nearest_time`): the shorter trajectory (the estimate when both are equally long) is walked in
/// order, and each of its poses is paired with the pose of the longer one whose (offset)
/// timestamp is nearest, if that difference is at most `t_max_diff`. On a tie the earlier stamp
/// wins; when the longer trajectory's stamps are sorted, a run of equal stamps is represented
/// by its last, otherwise (linear search) by its first. As in evo, a pose of the longer
/// trajectory may be paired twice when two poses of the shorter one are both nearest to it.
///
/// Errors: [`EvalError::NoMatches`] when no pair is found.
pub fn associate(
    reference: &Trajectory,
    estimate: &Trajectory,
    options: &AssociateOptions,
) -> Result<Association, EvalError> {
    let estimate_longer = estimate.len() > reference.len();
    let (short, long, long_offset) = if estimate_longer {
        (reference, estimate, options.t_offset)
    } else {
        (estimate, reference, -options.t_offset)
    };
    let (short_ids, long_ids) = matching_time_indices(
        short.stamps(),
        long.stamps(),
        options.t_max_diff,
        long_offset,
    );
    if short_ids.is_empty() {
        return Err(EvalError::NoMatches {
            t_max_diff: options.t_max_diff,
            t_offset: options.t_offset,
        });
    }
    let (reference_ids, estimate_ids) = if estimate_longer {
        (short_ids, long_ids)
    } else {
        (long_ids, short_ids)
    };
    Ok(Association {
        reference: reference.select(&reference_ids),
        estimate: estimate.select(&estimate_ids),
        reference_ids,
        estimate_ids,
        max_pairs: short.len(),
    })
}

/// For each stamp of `short` (in order), the index of the nearest stamp of `long` after adding
/// `long_offset` to every `long` stamp, kept when the difference is at most `max_diff`
/// (evo 1.38's `matching_time_indices`). Returns `(short_ids, long_ids)`.
fn matching_time_indices(
    short: &[f64],
    long: &[f64],
    max_diff: f64,
    long_offset: f64,
) -> (Vec<usize>, Vec<usize>) {
    let shifted: Vec<f64> = long.iter().map(|t| t + long_offset).collect();
    let sorted = shifted.windows(2).all(|w| w[1] - w[0] >= 0.0);
    let mut short_ids = Vec::new();
    let mut long_ids = Vec::new();
    for (i, &t) in short.iter().enumerate() {
        let nearest = if sorted {
            nearest_sorted(&shifted, t, max_diff)
        } else {
            first_nearest_zero_linear(shifted.len(), |j| shifted[j] - t)
                .and_then(|(j, diff)| (diff <= max_diff).then_some(j))
        };
        if let Some(j) = nearest {
            short_ids.push(i);
            long_ids.push(j);
        }
    }
    (short_ids, long_ids)
}

/// evo 1.38's binary search on non-decreasing `stamps`: the stamps either side of `t` (the first
/// stamp after `t`, and the one before it) are compared; the earlier wins a tie, and among equal
/// stamps the last one is used (where evo's older linear search took the first).
fn nearest_sorted(stamps: &[f64], t: f64, max_diff: f64) -> Option<usize> {
    let (first, last) = (stamps.first()?, stamps.last()?);
    if t < first - max_diff || t > last + max_diff {
        return None;
    }
    // Clamped to the last stamp when `t` is at or after it (then `diff_upper` is ≤ 0).
    let upper = stamps.partition_point(|&s| s <= t).min(stamps.len() - 1);
    let diff_upper = stamps[upper] - t;
    let diff_lower = if upper > 0 {
        t - stamps[upper - 1]
    } else {
        f64::INFINITY
    };
    if diff_upper <= max_diff && diff_upper < diff_lower {
        Some(upper)
    } else if diff_lower <= max_diff && diff_lower <= diff_upper {
        Some(upper - 1)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;
    use nekton_geom::Pose;
    use proptest::prelude::*;

    use super::*;

    fn traj(stamps: &[f64]) -> Trajectory {
        let poses = stamps
            .iter()
            .map(|&t| Pose::from_translation(Vector3::new(t, 0.0, 0.0)))
            .collect();
        Trajectory::new(stamps.to_vec(), poses).unwrap()
    }

    #[test]
    fn drops_pairs_beyond_t_max_diff() {
        let reference = traj(&[0.0, 1.0, 2.0, 3.0, 4.0]);
        let estimate = traj(&[0.005, 1.02, 2.0099, 3.5]);
        let a = associate(&reference, &estimate, &AssociateOptions::default()).unwrap();
        assert_eq!(a.estimate_ids, vec![0, 2]);
        assert_eq!(a.reference_ids, vec![0, 2]);
        assert_eq!(a.max_pairs, 4);
        assert_eq!(a.reference.stamps(), &[0.0, 2.0]);
        assert_eq!(a.estimate.stamps(), &[0.005, 2.0099]);

        let loose = AssociateOptions {
            t_max_diff: 0.05,
            ..AssociateOptions::default()
        };
        let a = associate(&reference, &estimate, &loose).unwrap();
        assert_eq!(a.estimate_ids, vec![0, 1, 2]);
    }

    #[test]
    fn shorter_reference_is_walked_and_repeats_are_kept() {
        // The estimate is longer, so each reference pose looks for its nearest estimated pose.
        let reference = traj(&[1.0, 1.004]);
        let estimate = traj(&[0.0, 1.002, 2.0]);
        let a = associate(&reference, &estimate, &AssociateOptions::default()).unwrap();
        assert_eq!(a.reference_ids, vec![0, 1]);
        // Both reference poses are nearest to estimated pose 1, so it is used twice.
        assert_eq!(a.estimate_ids, vec![1, 1]);
    }

    #[test]
    fn offset_applies_to_the_estimate() {
        let reference = traj(&[10.0, 11.0, 12.0]);
        let estimate = traj(&[0.0, 1.0, 2.0]);
        assert!(matches!(
            associate(&reference, &estimate, &AssociateOptions::default()),
            Err(EvalError::NoMatches { .. })
        ));
        let shifted = AssociateOptions {
            t_offset: 10.0,
            ..AssociateOptions::default()
        };
        let a = associate(&reference, &estimate, &shifted).unwrap();
        assert_eq!(a.len(), 3);
        // The other way round (estimate longer), the offset still moves the estimate.
        let a = associate(&traj(&[10.0, 11.0]), &estimate, &shifted).unwrap();
        assert_eq!(a.estimate_ids, vec![0, 1]);
    }

    #[test]
    fn unsorted_stamps_use_the_linear_search() {
        // Equal stamps: the linear search (numpy argmin) takes the first of them.
        let long = [3.0, 1.0, 2.0, 1.0];
        let (s, l) = matching_time_indices(&[1.0, 2.004], &long, 0.01, 0.0);
        assert_eq!((s, l), (vec![0, 1], vec![1, 2]));
    }

    #[test]
    fn sorted_stamps_use_the_binary_search() {
        // Equal stamps: evo's binary search takes the last of them.
        let long = [0.0, 1.0, 1.0, 2.0];
        let (s, l) = matching_time_indices(&[1.0, 1.001], &long, 0.01, 0.0);
        assert_eq!((s, l), (vec![0, 1], vec![2, 2]));
        // A tie between neighbours goes to the earlier one; past the ends within max_diff
        // the end stamps match.
        assert_eq!(nearest_sorted(&[0.0, 1.0], 0.5, 1.0), Some(0));
        assert_eq!(nearest_sorted(&[0.0, 1.0], 1.5, 1.0), Some(1));
        assert_eq!(nearest_sorted(&[0.0, 1.0], -0.5, 1.0), Some(0));
        assert_eq!(nearest_sorted(&[0.0, 1.0], 2.5, 1.0), None);
        assert_eq!(nearest_sorted(&[4.0], 4.25, 0.5), Some(0));
        assert_eq!(nearest_sorted(&[], 4.25, 0.5), None);
    }

    proptest! {
        /// Where stamps are distinct and the arithmetic is exact, both searches agree.
        #[test]
        fn binary_search_equals_linear_on_distinct_stamps(
            mut long in prop::collection::vec(-40i32..40, 1..30),
            half_steps in prop::collection::vec(-90i32..90, 1..20),
            max_diff in prop::sample::select(vec![0.0, 0.5, 1.0, 3.0]),
        ) {
            long.sort_unstable();
            long.dedup();
            let stamps: Vec<f64> = long.iter().map(|&v| f64::from(v)).collect();
            for h in half_steps {
                let t = f64::from(h) * 0.5;
                let linear = first_nearest_zero_linear(stamps.len(), |j| stamps[j] - t)
                    .and_then(|(j, d)| (d <= max_diff).then_some(j));
                prop_assert_eq!(nearest_sorted(&stamps, t, max_diff), linear);
            }
        }
    }
}
