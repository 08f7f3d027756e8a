//! `jcbb` against exhaustive enumeration on random frames with reused ids.

use nalgebra::{SMatrix, Vector2};
use proptest::prelude::*;

use super::*;
use crate::testutil::Rng;

/// A random frame with shared-pose correlations: candidate j's prediction error is `J_j e +
/// n_j` with `e` a common 6-D error, so `P_j = J_j J_jᵀ + d_j I` and `Cov(ẑ_a, ẑ_b) = J_a
/// J_bᵀ`; ids from {0, 1} so that they repeat, predictions within a few pixels of each other.
fn random_frame(seed: u64) -> (Vec<Observed>, Map, Map) {
    let mut rng = Rng::new(seed);
    // Uniform in [0, 1) times 4, floored: a count in 0..4 is the intent.
    #[allow(clippy::cast_possible_truncation)]
    let (n_candidates, n_detections) = (
        2 + (rng.uniform() * 4.0) as usize,
        1 + (rng.uniform() * 4.0) as usize,
    );
    let mut jacobians = Vec::new();
    let mut candidates = Vec::new();
    for key in 0..n_candidates {
        let j = SMatrix::<f64, 8, 6>::from_fn(|_, _| rng.normal() * 1.5);
        let own = 0.5 + rng.uniform() * 2.0;
        let centre = Vector2::new(300.0 + rng.normal() * 4.0, 200.0 + rng.normal() * 4.0);
        candidates.push(candidate(
            u32::try_from(key).unwrap(),
            u32::from(rng.uniform() < 0.5),
            square(centre),
            j * j.transpose() + CornerCovariance::identity() * own,
        ));
        jacobians.push(j);
    }
    let mut cross = Vec::new();
    for a in 0..n_candidates {
        for b in a + 1..n_candidates {
            cross.push((
                (
                    MapKey(u32::try_from(a).unwrap()),
                    MapKey(u32::try_from(b).unwrap()),
                ),
                jacobians[a] * jacobians[b].transpose(),
            ));
        }
    }
    let observed = (0..n_detections)
        .map(|_| {
            // Uniform in [0, 1) times the count, floored: an index is the intent.
            #[allow(clippy::cast_possible_truncation)]
            let of = &candidates[(rng.uniform() * n_candidates as f64) as usize];
            let noise = CornerVector::from_fn(|_, _| rng.normal() * 3.0);
            Observed {
                tag_id: of.tag_id,
                corners: shifted(&of.predicted, &noise),
            }
        })
        .collect();
    let independent = Map {
        candidates: candidates.clone(),
        ..Map::default()
    };
    (observed, Map { candidates, cross }, independent)
}

/// Every assignment of individually compatible pairings to detections (distinct candidates).
fn all_assignments(problem: &Problem) -> Vec<Vec<Option<Pairing>>> {
    let mut out = vec![Vec::new()];
    for options in &problem.compatible {
        let mut next = Vec::new();
        for partial in &out {
            next.push([partial.clone(), vec![None]].concat());
            for p in options {
                let taken = partial
                    .iter()
                    .flatten()
                    .any(|q: &Pairing| q.candidate == p.candidate);
                if !taken {
                    next.push([partial.clone(), vec![Some(*p)]].concat());
                }
            }
        }
        out = next;
    }
    out
}

proptest! {
    /// Branch and bound finds what exhaustive enumeration finds: the most pairings that pass
    /// the joint gate, then the smallest joint d² (computed from scratch), with and without
    /// cross-covariances.
    #[test]
    fn jcbb_matches_exhaustive_search(seed in any::<u64>()) {
        let (observed, correlated, independent) = random_frame(seed);
        let config = AssociationConfig::default();
        for map in [&correlated, &independent] {
            let problem = Problem::new(&observed, sorted_candidates(map.candidates()), 1.0, &config);
            let mut best: Option<(usize, f64)> = None;
            for assignment in all_assignments(&problem) {
                let pairings: Vec<Pairing> = assignment.iter().flatten().copied().collect();
                let d2 = if pairings.is_empty() {
                    0.0
                } else {
                    joint_d2_dense(&problem, map, &pairings).expect("positive definite")
                };
                if d2 > corner_gate(config.gate_probability, pairings.len()) {
                    continue;
                }
                let k = pairings.len();
                if best.is_none_or(|(bk, bd)| k > bk || (k == bk && d2 < bd)) {
                    best = Some((k, d2));
                }
            }
            let (k, d2) = best.expect("the empty assignment always passes");
            let found = associate_detailed(Method::Jcbb, &observed, map, 1.0, &config);
            let paired = found
                .decisions
                .iter()
                .filter(|d| matches!(d.target, Target::Existing(_)))
                .count();
            prop_assert!(!found.fell_back_to_nn);
            prop_assert_eq!(paired, k);
            prop_assert!((found.joint_d2 - d2).abs() < D2_TOL * d2.max(1.0),
                "jcbb d² {} vs exhaustive {}", found.joint_d2, d2);
        }
    }
}
