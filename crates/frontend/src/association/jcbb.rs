//! Joint compatibility branch and bound (Neira & Tardós, "Data association in stochastic
//! mapping using the joint compatibility test", IEEE T-RA 2001).
//!
//! A hypothesis pairs some detections with distinct same-id candidates. Its stacked innovation
//! `ν_H` (8 per pairing) has covariance `S_H`: the diagonal blocks are each candidate's `P + σ²
//! I`, the off-diagonal blocks the predictor's [`MapPredictor::cross_covariance`] (measurement
//! noise is independent between detections, so it adds nothing there). With the default
//! predictor, which gives no cross terms, `S_H` is block-diagonal and the joint `d²_H =
//! ν_Hᵀ S_H⁻¹ ν_H` is the sum of the individual ones; the joint test is then still stricter
//! than the individual ones, because `χ²_{8k}(p)` grows slower than `k χ²₈(p)`, and the search
//! still picks the globally best assignment where greedy `nn` does not.
//!
//! Search: depth-first over the detections that have an individually compatible candidate,
//! most constrained first (fewest compatible candidates, then index); at each detection its
//! compatible candidates by `(d², key)`, then "unpaired". A complete hypothesis with k
//! pairings is jointly compatible when `d²_H ≤ χ²_{8k}(p)`; the best has the most pairings,
//! then the smaller `d²_H`. `d²_H` never decreases as pairings are added (the new term is a
//! Schur complement, positive definite), so a branch is cut when its `d²_H` exceeds the gate of
//! the largest hypothesis it can still grow into, `χ²_{8(k + left)}`, or when even pairing every
//! detection left could not beat the best. This finds the largest jointly compatible set
//! exactly, in any search order. (Neira & Tardós cut every node at its own `χ²_{8k}`: faster,
//! but since the gate grows with k, a set can pass whose prefix failed, and that cut misses it.) `d²_H` is updated incrementally with the Cholesky factor of `S_H`: adding a
//! pairing with cross block `C` to the factor `L` gives `B = L⁻¹ C`, `L₂₂ = chol(S_j - BᵀB)`,
//! `w = L₂₂⁻¹ (ν_j - Bᵀ y)` with `y = L⁻¹ ν_H`, and `d²` grows by `|w|²`; without cross terms
//! that is the individual `d²`, O(1).
//!
//! Cost: with `c_i` compatible candidates for detection i, the tree has at most `Π (c_i + 1)`
//! leaves, `(n + 1) Π (c_i + 1)` nodes for n detections; a node costs O(1) without cross terms
//! and O((8n)² · 8) with them. Ids reused three times and a handful of tags per frame keep it
//! small, but it is exponential: past [`crate::AssociationConfig::max_nodes`] nodes the search
//! stops and the frame falls back to `nn` (reported in [`crate::Association`]).

use nalgebra::{DMatrix, DVector};

use super::{CornerCovariance, CornerVector, MapPredictor, Pairing, Problem};

/// What the search returns.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Outcome {
    /// The best hypothesis, per detection.
    Found {
        /// Per detection, its pairing or `None`.
        assignment: Vec<Option<Pairing>>,
        /// Its joint `d²` (0 with no pairing).
        joint_d2: f64,
        /// Nodes visited.
        nodes: u64,
    },
    /// The node cap was reached first.
    NodeCap {
        /// Nodes visited.
        nodes: u64,
    },
}

/// Runs the search over `problem` (see the module doc).
pub(crate) fn search(problem: &Problem, predictor: &dyn MapPredictor, max_nodes: u64) -> Outcome {
    let mut order: Vec<usize> = (0..problem.compatible.len())
        .filter(|&i| !problem.compatible[i].is_empty())
        .collect();
    order.sort_by_key(|&i| (problem.compatible[i].len(), i));
    let gates: Vec<f64> = (0..=order.len())
        .map(|k| super::corner_gate(problem.gate_probability, k))
        .collect();
    let mut search = Search {
        problem,
        joint: JointCovariance::new(problem, predictor, &order),
        order,
        gates,
        used: vec![false; problem.gated.len()],
        current: Vec::new(),
        best: Vec::new(),
        best_d2: f64::INFINITY,
        nodes: 0,
        max_nodes,
    };
    if !search.visit(0) {
        return Outcome::NodeCap {
            nodes: search.nodes,
        };
    }
    let mut assignment = vec![None; problem.compatible.len()];
    for &(detection, pairing) in &search.best {
        assignment[detection] = Some(pairing);
    }
    Outcome::Found {
        assignment,
        joint_d2: if search.best.is_empty() {
            0.0
        } else {
            search.best_d2
        },
        nodes: search.nodes,
    }
}

/// The depth-first search's state.
struct Search<'a> {
    problem: &'a Problem,
    joint: JointCovariance,
    /// Detections in search order.
    order: Vec<usize>,
    /// `gates[k] = χ²_{8k}(p)`.
    gates: Vec<f64>,
    /// Candidates paired in the current hypothesis.
    used: Vec<bool>,
    /// The current hypothesis: (detection, pairing).
    current: Vec<(usize, Pairing)>,
    /// The best complete hypothesis so far.
    best: Vec<(usize, Pairing)>,
    /// Its joint `d²`; infinity before the first leaf.
    best_d2: f64,
    nodes: u64,
    max_nodes: u64,
}

impl Search<'_> {
    /// Could a hypothesis with `pairings` pairings and joint `d2` (a lower bound) beat the best?
    fn can_beat(&self, pairings: usize, d2: f64) -> bool {
        pairings > self.best.len() || (pairings == self.best.len() && d2 < self.best_d2)
    }

    /// Explores the subtree below `depth`; false when the node cap stopped it.
    fn visit(&mut self, depth: usize) -> bool {
        self.nodes += 1;
        if self.nodes > self.max_nodes {
            return false;
        }
        let pairings = self.current.len();
        let d2 = self.joint.d2();
        if depth == self.order.len() {
            if d2 <= self.gates[pairings] && self.can_beat(pairings, d2) {
                self.best.clone_from(&self.current);
                self.best_d2 = d2;
            }
            return true;
        }
        let left = self.order.len() - depth;
        let detection = self.order[depth];
        for option in 0..self.problem.compatible[detection].len() {
            let pairing = self.problem.compatible[detection][option];
            if self.used[pairing.candidate] || !self.can_beat(pairings + left, d2) {
                continue;
            }
            let Some(new_d2) = self.joint.push(self.problem, &pairing) else {
                continue;
            };
            // The largest hypothesis this branch can grow into has `pairings + left` pairings,
            // and its gate is the loosest any completion faces.
            if new_d2 <= self.gates[pairings + left] && self.can_beat(pairings + left, new_d2) {
                self.used[pairing.candidate] = true;
                self.current.push((detection, pairing));
                let finished = self.visit(depth + 1);
                self.current.pop();
                self.used[pairing.candidate] = false;
                if !finished {
                    return false;
                }
            }
            self.joint.pop();
        }
        if d2 <= self.gates[pairings + left - 1] && self.can_beat(pairings + left - 1, d2) {
            return self.visit(depth + 1);
        }
        true
    }
}

/// The Cholesky factor of the current hypothesis' joint covariance, grown and shrunk as a stack.
struct JointCovariance {
    /// `d²` after each pairing; `d2s[0] = 0`.
    d2s: Vec<f64>,
    /// With cross terms: the factor and the whitened innovation, and the cross blocks.
    dense: Option<Dense>,
}

/// The incremental factor when the predictor gives cross-covariances.
struct Dense {
    /// Lower-triangular `L` of `S_H`, preallocated for every pairing; the first `8k` rows and
    /// columns are live.
    l: DMatrix<f64>,
    /// `y = L⁻¹ ν_H`, first `8k` entries live.
    y: DVector<f64>,
    /// Candidates (indices into `gated`) of the live pairings.
    candidates: Vec<usize>,
    /// `cross[a][b] = Cov(ẑ_a, ẑ_b)` for candidates that some detection may pair with.
    cross: Vec<Vec<Option<CornerCovariance>>>,
}

impl JointCovariance {
    /// Asks the predictor for the cross blocks between every two candidates that may pair; the
    /// dense update is used only if one of them is given.
    fn new(problem: &Problem, predictor: &dyn MapPredictor, order: &[usize]) -> Self {
        let n = problem.gated.len();
        let mut relevant = vec![false; n];
        for &i in order {
            for p in &problem.compatible[i] {
                relevant[p.candidate] = true;
            }
        }
        let mut cross = vec![vec![None; n]; n];
        let mut any = false;
        for a in (0..n).filter(|&a| relevant[a]) {
            for b in (a + 1..n).filter(|&b| relevant[b]) {
                let (ka, kb) = (
                    problem.gated[a].candidate.key,
                    problem.gated[b].candidate.key,
                );
                if let Some(c) = predictor.cross_covariance(ka, kb) {
                    any = true;
                    cross[b][a] = Some(c.transpose());
                    cross[a][b] = Some(c);
                }
            }
        }
        let size = 8 * order.len();
        let dense = any.then(|| Dense {
            l: DMatrix::zeros(size, size),
            y: DVector::zeros(size),
            candidates: Vec::with_capacity(order.len()),
            cross,
        });
        Self {
            d2s: vec![0.0],
            dense,
        }
    }

    fn d2(&self) -> f64 {
        self.d2s[self.d2s.len() - 1]
    }

    /// Adds a pairing; its joint `d²`, or `None` when the joint covariance is not positive
    /// definite (inconsistent cross terms): such a hypothesis is not pursued. On `Some`, the
    /// caller must [`JointCovariance::pop`] it again.
    fn push(&mut self, problem: &Problem, pairing: &Pairing) -> Option<f64> {
        let increment = match &mut self.dense {
            None => pairing.d2,
            Some(dense) => dense.push(problem, pairing)?,
        };
        let d2 = self.d2() + increment;
        self.d2s.push(d2);
        Some(d2)
    }

    fn pop(&mut self) {
        self.d2s.pop();
        if let Some(dense) = &mut self.dense {
            dense.candidates.pop();
        }
    }
}

impl Dense {
    /// Writes the new block row of `L` and `y` (module doc); the increment of `d²`.
    fn push(&mut self, problem: &Problem, pairing: &Pairing) -> Option<f64> {
        let k = self.candidates.len();
        let m = 8 * k;
        let j = pairing.candidate;
        // C: Cov(ẑ_H, ẑ_j), 8k x 8.
        let mut c = DMatrix::<f64>::zeros(m, 8);
        let mut any = false;
        for (r, &prior) in self.candidates.iter().enumerate() {
            if let Some(block) = &self.cross[prior][j] {
                c.view_mut((8 * r, 0), (8, 8)).copy_from(block);
                any = true;
            }
        }
        let b = if any {
            self.l.view((0, 0), (m, m)).solve_lower_triangular(&c)?
        } else {
            c
        };
        let schur: CornerCovariance = problem.gated[j].s - b.transpose() * &b;
        let l22 = schur.cholesky()?.l();
        let rhs: CornerVector = pairing.innovation - b.transpose() * self.y.rows(0, m);
        let w = l22.solve_lower_triangular(&rhs)?;
        self.l.view_mut((m, 0), (8, m)).copy_from(&b.transpose());
        self.l.view_mut((m, m), (8, 8)).copy_from(&l22);
        self.y.rows_mut(m, 8).copy_from(&w);
        self.candidates.push(j);
        Some(w.norm_squared())
    }
}

/// The joint `d²` of `pairings` (candidate indices into `problem.gated` with their
/// innovations) from the full joint covariance, factored from scratch: the reference the
/// incremental update is tested against.
#[cfg(test)]
pub(crate) fn joint_d2_dense(
    problem: &Problem,
    predictor: &dyn MapPredictor,
    pairings: &[Pairing],
) -> Option<f64> {
    let k = pairings.len();
    let mut s = DMatrix::<f64>::zeros(8 * k, 8 * k);
    let mut nu = DVector::<f64>::zeros(8 * k);
    for (r, a) in pairings.iter().enumerate() {
        nu.rows_mut(8 * r, 8).copy_from(&a.innovation);
        for (c, b) in pairings.iter().enumerate() {
            let block: CornerCovariance = if r == c {
                problem.gated[a.candidate].s
            } else {
                predictor
                    .cross_covariance(
                        problem.gated[a.candidate].candidate.key,
                        problem.gated[b.candidate].candidate.key,
                    )
                    .unwrap_or_else(CornerCovariance::zeros)
            };
            s.view_mut((8 * r, 8 * c), (8, 8)).copy_from(&block);
        }
    }
    let solved = s.cholesky()?.solve(&nu);
    Some(nu.dot(&solved))
}
