//! Data association: which landmark of the map each accepted detection of a frame measures, or
//! that it is a new landmark, or that it is too doubtful to use.
//!
//! A tag id says which pattern was seen, not which physical tag: scenarios reuse ids on purpose.
//! The back-end describes the landmarks that may be in view through [`MapPredictor`]: for each a
//! [`Candidate`] with its predicted corners `ẑ` (distorted pixels, the apriltag library's corner
//! order) and their covariance `P = H Σ Hᵀ`, without measurement noise. Corners are stacked as
//! `[c0x, c0y, c1x, c1y, c2x, c2y, c3x, c3y]` in every 8-vector and 8x8 matrix here. A detection
//! `z` and a candidate differ by the innovation `ν = z - ẑ` with covariance `S = P + σ² I`
//! (σ = the corner noise, pixels), and its squared Mahalanobis distance is `d² = νᵀ S⁻¹ ν`, χ²
//! with 8 degrees of freedom when the pairing is right.
//!
//! Methods ([`Method`]):
//! - `id` trusts ids: the candidate with the detection's id (the first by key if several), else
//!   new. It ignores geometry (several detections may take one landmark): the naive baseline,
//!   whose failure on reused ids is the point of the comparison.
//! - `nn` pairs only same-id candidates whose `d²` passes the individual gate `χ²₈(p)`
//!   ([`AssociationConfig::gate_probability`], [`CHI2_8DOF_99`] by default), greedily by
//!   smallest `d²` (ties: detection index, then key), one detection per landmark.
//! - `jcbb` is joint compatibility branch and bound (Neira & Tardós 2001, see [`jcbb`]): over
//!   all detections of the frame, the largest set of individually compatible same-id
//!   pairings (one detection per landmark) whose stacked innovation passes the joint gate
//!   `χ²_{8k}(p)` for k pairings, ties broken by the smaller joint `d²`. The joint covariance
//!   is block-diagonal unless the predictor gives [`MapPredictor::cross_covariance`].
//!
//! **New or reject** (`nn` and `jcbb`): a detection left unpaired is [`Target::New`] when no
//! candidate has its id, or when every same-id candidate is far beyond the gate, `d² >
//! χ²₈(p_new)` ([`AssociationConfig::new_landmark_probability`], 0.999999 ⇒ 42.70 by default). A
//! detection whose nearest same-id candidate lies between the two thresholds, or passed the gate
//! but lost it to another detection (or, in `jcbb`, was jointly incompatible), is
//! [`Target::Reject`]ed: with reused ids an ambiguous detection is dropped rather than risk a
//! duplicate landmark, which would corrupt the map for good; one lost measurement costs little.
//! A candidate that cannot be evaluated (non-finite numbers, `S` not positive definite) can be
//! neither matched nor ruled out, so a same-id detection that pairs with nothing else is
//! rejected; a detection with non-finite corners is rejected.
//!
//! Scores ([`Decision::score`]): the pairing's individual `d²` for a match, the nearest same-id
//! `d²` for a rejection (0 when there is none to quote), 0 for new and for every `id` decision.
//! Never NaN.
//!
//! Everything is deterministic: candidates are ordered by key first (duplicated keys keep the
//! first occurrence), and every tie has a stated rule, so the candidates' order does not matter.

pub mod chi2;
pub mod jcbb;

use std::fmt;
use std::str::FromStr;

use nalgebra::{Cholesky, SMatrix, SVector, U8, Vector2};
use nekton_geom::MapKey;
use serde::{Deserialize, Serialize};

use crate::error::{FrontendError, Result};
use crate::frontend::TagMeasurement;
pub use crate::prediction::{Candidate, MapPredictor};

pub use chi2::{CHI2_8DOF_99, CHI2_8DOF_999999, corner_gate};

/// An 8-vector of stacked corners `[c0x, c0y, …, c3x, c3y]`, pixels.
pub type CornerVector = SVector<f64, 8>;

/// An 8x8 covariance of stacked corners, pixels².
pub type CornerCovariance = SMatrix<f64, 8, 8>;

/// The innovation covariance the gates use for `candidate`: its prediction covariance
/// symmetrised, plus the corner noise σ² (`corner_sigma_px` = σ, pixels) on the diagonal.
pub fn innovation_covariance(candidate: &Candidate, corner_sigma_px: f64) -> CornerCovariance {
    (candidate.covariance + candidate.covariance.transpose()) * 0.5
        + CornerCovariance::identity() * (corner_sigma_px * corner_sigma_px)
}

/// The association method, selected with `--association`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Trust ids.
    Id,
    /// Id plus individual Mahalanobis gate, nearest compatible.
    Nn,
    /// Joint compatibility branch and bound.
    Jcbb,
}

impl Method {
    /// Every method, in the order of the comparison tables.
    pub const ALL: [Method; 3] = [Method::Id, Method::Nn, Method::Jcbb];

    /// The name used in files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Id => "id",
            Method::Nn => "nn",
            Method::Jcbb => "jcbb",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Method {
    type Err = FrontendError;

    fn from_str(s: &str) -> Result<Self> {
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                FrontendError::InvalidConfig(format!(
                    "association method {s:?} (one of id, nn, jcbb)"
                ))
            })
    }
}

/// Where a detection goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Target {
    /// The landmark with this key.
    Existing(MapKey),
    /// A landmark not in the map yet.
    New,
    /// Not used.
    Reject,
}

/// The decision about one detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// Index of the detection in the `observed` slice.
    pub detection: usize,
    /// Where it goes.
    pub target: Target,
    /// Squared Mahalanobis distance (module doc); never NaN.
    pub score: f64,
}

/// One accepted detection, as association sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    /// The decoded id.
    pub tag_id: u32,
    /// Corners as measured (distorted pixels, library order).
    pub corners: [Vector2<f64>; 4],
}

impl From<&TagMeasurement> for Observed {
    fn from(m: &TagMeasurement) -> Self {
        Self {
            tag_id: m.detection.id.0,
            corners: m.corners,
        }
    }
}

/// Settings of data association.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AssociationConfig {
    /// Probability of the individual and joint gates (default 0.99: χ²₈ = 20.09 for one
    /// detection, χ²_{8k} for k in `jcbb`'s joint test).
    pub gate_probability: f64,
    /// A detection whose every same-id candidate is beyond `χ²₈(new_landmark_probability)` is
    /// a new landmark; between the gate and this it is rejected (default 0.999999 ⇒ 42.70: a
    /// right pairing lands beyond it once in a million).
    pub new_landmark_probability: f64,
    /// Most search nodes `jcbb` visits in one frame before it falls back to `nn` (default
    /// 20000). The tree of n detections with c compatible candidates each has `(c + 1)^n`
    /// leaves (4⁷ = 16384 for 7 tags each compatible with three twins), bounding usually cuts
    /// most; a node costs O(1), or O((8n)² · 8) with cross-covariances. Measured (release,
    /// 9 detections each tied between 3 identical twins, 9842 nodes): 0.07 µs a node
    /// block-diagonal, 19 µs with cross-covariances, so the cap bounds a frame at ~0.4 s.
    pub max_nodes: u64,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            gate_probability: 0.99,
            new_landmark_probability: 0.999_999,
            max_nodes: 20_000,
        }
    }
}

impl AssociationConfig {
    /// Checks every value's range.
    ///
    /// # Errors
    /// [`FrontendError::InvalidConfig`] naming the first bad value.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(FrontendError::InvalidConfig(what));
        let p = self.gate_probability;
        if !(p > 0.0 && p < 1.0) {
            return bad(format!("association.gate_probability = {p} (in (0, 1))"));
        }
        let q = self.new_landmark_probability;
        if !(q >= p && q < 1.0) {
            return bad(format!(
                "association.new_landmark_probability = {q} (in [gate_probability = {p}, 1))"
            ));
        }
        if self.max_nodes == 0 {
            return bad("association.max_nodes = 0 (>= 1)".to_owned());
        }
        Ok(())
    }

    /// The individual gate `χ²₈(gate_probability)`.
    pub fn gate(&self) -> f64 {
        corner_gate(self.gate_probability, 1)
    }

    /// The new-landmark threshold `χ²₈(new_landmark_probability)`.
    pub fn new_landmark_threshold(&self) -> f64 {
        corner_gate(self.new_landmark_probability, 1)
    }
}

/// Decisions with what the search did to reach them.
#[derive(Debug, Clone, PartialEq)]
pub struct Association {
    /// One decision per detection, in detection order.
    pub decisions: Vec<Decision>,
    /// Nodes `jcbb` visited (0 for the other methods).
    pub jcbb_nodes: u64,
    /// `jcbb` hit [`AssociationConfig::max_nodes`] and the decisions are `nn`'s.
    pub fell_back_to_nn: bool,
    /// Joint `d²` of the chosen pairings under `jcbb`'s joint covariance (with the predictor's
    /// cross-covariances); for the other methods the sum of the matches' scores.
    pub joint_d2: f64,
}

/// Associates the accepted detections of one frame with the predictor's candidates.
///
/// `corner_sigma_px` is the corner noise σ (pixels, per coordinate); `config` should have
/// passed [`AssociationConfig::validate`]. Returns one decision per detection, in order.
pub fn associate(
    method: Method,
    observed: &[Observed],
    predictor: &dyn MapPredictor,
    corner_sigma_px: f64,
    config: &AssociationConfig,
) -> Vec<Decision> {
    associate_detailed(method, observed, predictor, corner_sigma_px, config).decisions
}

/// [`associate`] with the search statistics.
pub fn associate_detailed(
    method: Method,
    observed: &[Observed],
    predictor: &dyn MapPredictor,
    corner_sigma_px: f64,
    config: &AssociationConfig,
) -> Association {
    let candidates = sorted_candidates(predictor.candidates());
    if method == Method::Id {
        return by_id(observed, &candidates);
    }
    let problem = Problem::new(observed, candidates, corner_sigma_px, config);
    if method == Method::Nn {
        return problem.nearest_neighbour();
    }
    match jcbb::search(&problem, predictor, config.max_nodes) {
        jcbb::Outcome::Found {
            assignment,
            joint_d2,
            nodes,
        } => Association {
            decisions: problem.decisions(&assignment),
            jcbb_nodes: nodes,
            fell_back_to_nn: false,
            joint_d2,
        },
        jcbb::Outcome::NodeCap { nodes } => Association {
            jcbb_nodes: nodes,
            fell_back_to_nn: true,
            ..problem.nearest_neighbour()
        },
    }
}

/// By key, the first occurrence of a duplicated key kept.
fn sorted_candidates(mut candidates: Vec<Candidate>) -> Vec<Candidate> {
    candidates.sort_by_key(|c| c.key);
    candidates.dedup_by_key(|c| c.key);
    candidates
}

/// The `id` method: the first candidate by key with the detection's id, else new.
fn by_id(observed: &[Observed], candidates: &[Candidate]) -> Association {
    let decisions = observed
        .iter()
        .enumerate()
        .map(|(detection, o)| {
            let target = candidates
                .iter()
                .find(|c| c.tag_id == o.tag_id)
                .map_or(Target::New, |c| Target::Existing(c.key));
            Decision {
                detection,
                target,
                score: 0.0,
            }
        })
        .collect();
    Association {
        decisions,
        jcbb_nodes: 0,
        fell_back_to_nn: false,
        joint_d2: 0.0,
    }
}

/// Stacks four corners into an 8-vector.
pub fn stack_corners(corners: &[Vector2<f64>; 4]) -> CornerVector {
    CornerVector::from_fn(|r, _| corners[r / 2][r % 2])
}

/// A candidate that can be evaluated, with `S = P + σ² I` and its Cholesky factor.
#[derive(Debug, Clone)]
pub(crate) struct Gated {
    pub(crate) candidate: Candidate,
    /// `S`, symmetrised.
    pub(crate) s: CornerCovariance,
    /// Lower Cholesky factor of `S`.
    pub(crate) s_chol: Cholesky<f64, U8>,
}

/// One same-id pairing that passed the individual gate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pairing {
    /// Index into [`Problem::gated`].
    pub(crate) candidate: usize,
    /// Individual `d²`.
    pub(crate) d2: f64,
    /// `z - ẑ`.
    pub(crate) innovation: CornerVector,
}

/// What `nn` and `jcbb` share: the gated candidates and, per detection, its compatible
/// pairings and what decides new against reject.
#[derive(Debug)]
pub(crate) struct Problem {
    pub(crate) gated: Vec<Gated>,
    /// Per detection, the pairings that pass the individual gate, by `(d², key)`.
    pub(crate) compatible: Vec<Vec<Pairing>>,
    /// Per detection, the smallest `d²` over same-id candidates (`None`: none evaluable).
    nearest_d2: Vec<Option<f64>>,
    /// Per detection, whether a same-id candidate could not be evaluated (or its own corners
    /// are not finite).
    unverifiable: Vec<bool>,
    /// `χ²₈(new_landmark_probability)`.
    new_threshold: f64,
    /// The joint gate's probability.
    pub(crate) gate_probability: f64,
}

impl Problem {
    fn new(
        observed: &[Observed],
        candidates: Vec<Candidate>,
        corner_sigma_px: f64,
        config: &AssociationConfig,
    ) -> Self {
        let mut gated = Vec::with_capacity(candidates.len());
        let mut unevaluable_ids = Vec::new();
        for candidate in candidates {
            let s = innovation_covariance(&candidate, corner_sigma_px);
            let finite = s.iter().all(|x| x.is_finite())
                && candidate
                    .predicted
                    .iter()
                    .all(|p| p.x.is_finite() && p.y.is_finite());
            match (finite, s.cholesky()) {
                (true, Some(s_chol)) => gated.push(Gated {
                    candidate,
                    s,
                    s_chol,
                }),
                _ => unevaluable_ids.push(candidate.tag_id),
            }
        }
        let gate = config.gate();
        let mut compatible = Vec::with_capacity(observed.len());
        let mut nearest_d2 = Vec::with_capacity(observed.len());
        let mut unverifiable = Vec::with_capacity(observed.len());
        for o in observed {
            let z = stack_corners(&o.corners);
            let finite = z.iter().all(|x| x.is_finite());
            let mut pairings = Vec::new();
            let mut nearest: Option<f64> = None;
            for (index, g) in gated.iter().enumerate() {
                if g.candidate.tag_id != o.tag_id || !finite {
                    continue;
                }
                let innovation = z - stack_corners(&g.candidate.predicted);
                let d2 = mahalanobis2(&g.s_chol, &innovation);
                nearest = Some(nearest.map_or(d2, |n| n.min(d2)));
                if d2 <= gate {
                    pairings.push(Pairing {
                        candidate: index,
                        d2,
                        innovation,
                    });
                }
            }
            // `gated` is by key, and the sort is stable: ties in d² keep key order.
            pairings.sort_by(|a, b| a.d2.total_cmp(&b.d2));
            compatible.push(pairings);
            nearest_d2.push(nearest);
            unverifiable.push(!finite || unevaluable_ids.contains(&o.tag_id));
        }
        Self {
            gated,
            compatible,
            nearest_d2,
            unverifiable,
            new_threshold: config.new_landmark_threshold(),
            gate_probability: config.gate_probability,
        }
    }

    /// Greedy nearest neighbour: compatible pairings by `(d², detection, key)`, each detection
    /// and each landmark taken once.
    fn nearest_neighbour(&self) -> Association {
        let mut all: Vec<(usize, Pairing)> = self
            .compatible
            .iter()
            .enumerate()
            .flat_map(|(i, ps)| ps.iter().map(move |p| (i, *p)))
            .collect();
        all.sort_by(|(ia, a), (ib, b)| {
            a.d2.total_cmp(&b.d2)
                .then(ia.cmp(ib))
                .then(a.candidate.cmp(&b.candidate))
        });
        let mut assignment: Vec<Option<Pairing>> = vec![None; self.compatible.len()];
        let mut taken = vec![false; self.gated.len()];
        for (i, p) in all {
            if assignment[i].is_none() && !taken[p.candidate] {
                assignment[i] = Some(p);
                taken[p.candidate] = true;
            }
        }
        let joint_d2 = assignment.iter().flatten().map(|p| p.d2).sum();
        Association {
            decisions: self.decisions(&assignment),
            jcbb_nodes: 0,
            fell_back_to_nn: false,
            joint_d2,
        }
    }

    /// Decisions from a per-detection assignment; unpaired ones are new or rejected.
    pub(crate) fn decisions(&self, assignment: &[Option<Pairing>]) -> Vec<Decision> {
        assignment
            .iter()
            .enumerate()
            .map(|(detection, paired)| match paired {
                Some(p) => Decision {
                    detection,
                    target: Target::Existing(self.gated[p.candidate].candidate.key),
                    score: p.d2,
                },
                None => self.unpaired(detection),
            })
            .collect()
    }

    /// New when nothing with the id could be this tag, else reject (module doc).
    fn unpaired(&self, detection: usize) -> Decision {
        let nearest = self.nearest_d2[detection];
        let far = nearest.is_none_or(|d2| d2 > self.new_threshold);
        let (target, score) = if far && !self.unverifiable[detection] {
            (Target::New, 0.0)
        } else {
            (Target::Reject, nearest.unwrap_or(0.0))
        };
        Decision {
            detection,
            target,
            score,
        }
    }
}

/// `νᵀ S⁻¹ ν` from the Cholesky factor `L` of `S`: `|L⁻¹ ν|²`.
pub(crate) fn mahalanobis2(s_chol: &Cholesky<f64, U8>, innovation: &CornerVector) -> f64 {
    let whitened = s_chol
        .l_dirty()
        .solve_lower_triangular(innovation)
        .unwrap_or_else(|| CornerVector::repeat(f64::INFINITY));
    whitened.norm_squared()
}

#[cfg(test)]
mod tests;
