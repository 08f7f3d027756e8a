//! The sparse extended information filter (docs/seif.md): SEIF sparsification (Thrun et al.
//! 2004) or ESEIF marginalise-and-relocalise (Walter, Eustice & Leonard 2007), mean recovery by
//! block relaxation over the active set, exact solves on demand.

use std::cell::Cell;
use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{DMatrix, DVector, Matrix6, Vector2, Vector6};
use nekton_geom::chi2::{CHI2_6DOF_999, quantile_even};
use nekton_geom::se3::pose_error;
use nekton_geom::{MapKey, Pose};

use crate::backend::{
    Backend, JointMarginals, MeasurementNoise, NEW_LANDMARK_INFO, PositionFusion, TagObservation,
};
use crate::dense::{Llt, plus_sandwich};
use crate::ekf::POSE_IDX;
use crate::grid::LandmarkGrid;
use crate::imu::Motion;
use crate::info::BlockInfo;
use crate::measure::{CameraRig, linearise_depth};
use crate::model::{LandmarkMeasurement, TagCorners};
use crate::registry::Registry;
use crate::solve::{SparseFactor, solve};
use crate::state::{LANDMARK_DIM, NavState, ROBOT_DIM, idx, retract_landmark};

/// One blanket block's links into B in [`Seif::blanket_information`]: (blanket block, position
/// in B, Ω_bj) for each of B's blocks b linked to it.
type Group<'a> = &'a [(usize, usize, &'a DMatrix<f64>)];

/// A relocalisation candidate: (the landmark's block, the reading's index in its frame).
type Candidate = (usize, usize);

/// Which sparsification keeps Ω sparse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sparsification {
    /// None: the information matrix fills in (equals the EKF; for tests and baselines).
    Off,
    /// SEIF: deactivate landmarks that left the view or exceed `max_active` (overconfident).
    Seif,
    /// ESEIF: marginalise the robot and relocalise it from one tag when the active set is full.
    Eseif,
}

/// How the mean is recovered after each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Recovery {
    /// Block relaxation in bounded sweeps (constant time, docs/seif.md "Mean recovery"): odd
    /// sweeps solve over the robot, the active landmarks and those just made passive; even
    /// sweeps over the `extra` other landmarks with the largest pending correction (the ξ the
    /// previous sweeps pushed onto their neighbours), so each sweep carries the update one
    /// link further into the map.
    Relaxation {
        /// Sweeps per frame.
        sweeps: usize,
        /// Landmarks solved in each propagating sweep.
        landmarks_per_sweep: usize,
    },
    /// An exact solve after every frame (equals the EKF; O(n) or worse).
    Exact,
}

/// SEIF settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeifConfig {
    /// Sparsification scheme.
    pub sparsification: Sparsification,
    /// Most landmarks linked to the robot.
    pub max_active: usize,
    /// Mean recovery.
    pub recovery: Recovery,
    /// ESEIF: inflation of the carried-over velocity and bias covariance.
    pub eseif_inflation: f64,
    /// SEIF: a landmark out of view stays active for this many frames after it was last
    /// observed (0 = deactivate as soon as it leaves the field of view, Kroetsch & Clark).
    /// Default 10 (1 s at 10 Hz): a tag that just left the image is often seen again a few
    /// frames later, and cutting its link at once throws away the correlation that
    /// re-observation uses (the measurements behind the default: docs/seif.md,
    /// "Sparsification"). Only with a camera ([`Backend::update_frame`]): without one
    /// ([`Backend::update_readings`]) nothing says a landmark left the view, and the SEIF
    /// sparsifies only beyond `max_active`.
    pub out_of_view_frames: u64,
    /// Every this many frames (0: never) an exact refresh: a sparse Cholesky of the whole Ω
    /// recovers the mean exactly and every landmark's marginal covariance (the selected
    /// inverse), which the local marginals then start from. The one per-frame step that is
    /// O(map) (docs/seif.md, "Cost per frame").
    pub refresh_frames: u64,
}

/// The exact-refresh period ([`SeifConfig::refresh_frames`]) the pipeline runs ESEIF with: one
/// frame in 200 (20 s at 10 Hz) pays a sparse solve of the whole state. Without it ESEIF's
/// bounded relaxation does not keep up with the landmark–landmark links its marginalisations
/// leave: on long-survey its velocity ran away at t ≈ 621 s and every detection became a new
/// landmark from then on (docs/seif.md, "ESEIF").
pub const ESEIF_REFRESH_FRAMES: u64 = 200;

impl Default for SeifConfig {
    fn default() -> Self {
        Self {
            sparsification: Sparsification::Seif,
            max_active: 10,
            recovery: Recovery::Relaxation {
                sweeps: 2,
                landmarks_per_sweep: 10,
            },
            eseif_inflation: 2.0,
            out_of_view_frames: 10,
            refresh_frames: 0,
        }
    }
}

/// The filter. Block 0 of Ω is the robot.
#[derive(Debug, Clone)]
pub struct Seif {
    config: SeifConfig,
    nav: NavState,
    /// Landmark index `i` is information block `i + 1`.
    landmarks: Registry,
    info: BlockInfo,
    last_seen: Vec<u64>,
    frame: u64,
    /// Blocks most recently unlinked from the robot, newest first (at most `extra` kept): they
    /// carry most of the pending ξ after sparsification.
    recently_passive: std::collections::VecDeque<usize>,
    /// Landmark blocks whose ξ a relaxation sweep changed from outside (candidates of the next
    /// propagating sweep), at most [`PENDING_CAP`] × `extra` kept.
    pending: BTreeSet<usize>,
    /// Latest estimate of each landmark's marginal covariance (block b at b − 1): from the last
    /// local computation that included it, or an exact refresh.
    marginal: Vec<Option<DMatrix<f64>>>,
    /// The last local joint covariance (its blocks, robot first, and the matrix).
    last_joint: Option<(Vec<usize>, DMatrix<f64>)>,
    grid: LandmarkGrid,
    /// Factorisations that failed (see [`Backend::solver_failures`]); a cell, so that a
    /// computation that only reads the filter counts its failures too.
    failures: Cell<u64>,
    /// The diagonal of the initial robot covariance: the most uncertain ESEIF's carried-over
    /// velocity and biases are allowed to become ([`Seif::relocalise`]).
    initial_variance: Vec<f64>,
    /// The frame of the last ESEIF relocalisation.
    last_relocalisation: Option<u64>,
    /// Counters for reports.
    pub stats: SeifStats,
}

/// What the filter did, for reports and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeifStats {
    /// Landmarks deactivated by SEIF sparsification.
    pub deactivated: u64,
    /// ESEIF marginalise-and-relocalise steps.
    pub relocalisations: u64,
    /// Exact refreshes ([`SeifConfig::refresh_frames`]) and other whole-state solves (merges,
    /// map requests).
    pub exact_solves: u64,
    /// Landmark blocks solved by the propagating sweeps of mean recovery.
    pub propagated: u64,
    /// ESEIF frames past [`ESEIF_HARD_BOUND_FACTOR`] times the active bound with no consistent
    /// relocalisation source, cut back to the bound by SEIF sparsification instead (so the
    /// active set, and the per-frame cost, stay bounded).
    pub eseif_fallbacks: u64,
    /// ESEIF frames that ended over the active bound (at most [`ESEIF_HARD_BOUND_FACTOR`]
    /// times it) with no consistent relocalisation source: the robot stays linked to them,
    /// exactly, until a later frame relocalises.
    pub eseif_overruns: u64,
    /// Fused landmarks whose marginal could not take a term (a retraction larger than the
    /// approximate marginal held), computed afresh by the local marginals instead.
    pub marginals_recomputed: u64,
}

/// The pending set of the propagating sweeps keeps at most this many times `extra` blocks (the
/// largest corrections): a bound on the per-frame scan.
const PENDING_CAP: usize = 4;
/// A pending correction below this (metres or radians) is dropped.
const PENDING_MIN_STEP: f64 = 1e-9;

const ROBOT: usize = 0;

/// With relaxation recovery a fusion ([`Backend::fuse_positions`]) solves the means over the
/// robot, the active set and at most this many of the fused landmarks (the largest
/// corrections); the others are left pending for the propagating sweeps.
pub const FUSION_BLOCKS: usize = 40;

impl Seif {
    /// A filter at `nav` with robot covariance `p0`.
    pub fn new(config: SeifConfig, nav: NavState, p0: &DMatrix<f64>) -> Self {
        let mut info = BlockInfo::default();
        // A singular initial covariance is counted as a failed factorisation (and the robot
        // starts with unit information): the run summary then warns.
        let (omega0, failed) = match Llt::new(p0.clone()) {
            Some(c) => (c.inverse(), 0),
            None => (DMatrix::identity(ROBOT_DIM, ROBOT_DIM), 1),
        };
        info.push(omega0);
        Self {
            initial_variance: p0.diagonal().iter().copied().collect(),
            last_relocalisation: None,
            config,
            nav,
            landmarks: Registry::default(),
            info,
            last_seen: Vec::new(),
            frame: 0,
            recently_passive: std::collections::VecDeque::new(),
            pending: BTreeSet::new(),
            marginal: Vec::new(),
            last_joint: None,
            grid: LandmarkGrid::default(),
            failures: Cell::new(failed),
            stats: SeifStats::default(),
        }
    }

    /// Adds landmarks with only their weak prior (benchmarks: a big map in one go).
    pub fn insert_prior_landmarks(&mut self, landmarks: &[(MapKey, Pose, f64)]) {
        for (key, pose, size) in landmarks {
            self.add_landmark(*key, *pose, *size);
        }
    }

    /// The information matrix (tests, benchmarks).
    pub fn info(&self) -> &BlockInfo {
        &self.info
    }

    /// Landmark blocks linked to the robot.
    pub fn active(&self) -> Vec<usize> {
        self.info.neighbours(ROBOT).collect()
    }

    /// The information block of landmark `key`.
    fn block_of(&self, key: MapKey) -> Option<usize> {
        self.landmarks.index_of(key).map(|i| i + 1)
    }

    fn add_landmark(&mut self, key: MapKey, pose: Pose, size_m: f64) -> usize {
        self.add_landmark_with(key, pose, size_m, &NEW_LANDMARK_INFO)
    }

    /// Adds a landmark with the diagonal prior information `info`.
    fn add_landmark_with(
        &mut self,
        key: MapKey,
        pose: Pose,
        size_m: f64,
        info: &[f64; LANDMARK_DIM],
    ) -> usize {
        let b = self
            .info
            .push(DMatrix::from_diagonal(&DVector::from_row_slice(info)));
        let i = self.landmarks.add(key, pose, size_m);
        debug_assert_eq!(i + 1, b, "landmark index i is block i + 1");
        self.last_seen.push(self.frame);
        self.marginal.push(None);
        self.grid.set(key, &pose.translation);
        b
    }

    /// Counts one failed factorisation ([`Backend::solver_failures`]).
    fn fail(&self) {
        self.failures.set(self.failures.get() + 1);
    }

    /// Blocks read or written by the filter's sub-matrix operations and solves since it was
    /// made ([`BlockInfo::blocks_touched`]): the per-frame cost, counted without a clock.
    pub fn blocks_touched(&self) -> u64 {
        self.info.blocks_touched()
    }

    /// Retracts block `b` by δ.
    fn retract_block(&mut self, b: usize, d: &DVector<f64>) {
        if b == ROBOT {
            self.nav.retract(d.rows(0, ROBOT_DIM));
        } else {
            retract_landmark(self.landmarks.mean_mut(b - 1), d.rows(0, LANDMARK_DIM));
            self.grid.set(
                self.landmarks.key(b - 1),
                &self.landmarks.mean(b - 1).translation,
            );
        }
    }

    /// Landmark `i` (block i + 1) as the filter stands: its mean and latest marginal (Ω_ii⁻¹
    /// for one never estimated; infinite when Ω_ii is singular).
    fn latest(&self, i: usize) -> (MapKey, Pose, Matrix6<f64>) {
        let c = match &self.marginal[i] {
            Some(m) => Matrix6::from_fn(|a, b| m[(a, b)]),
            None => self.info.diag(i + 1).clone().cholesky().map_or_else(
                || Matrix6::identity() * f64::INFINITY,
                |c| {
                    let m = c.inverse();
                    Matrix6::from_fn(|a, b| m[(a, b)])
                },
            ),
        };
        (self.landmarks.key(i), *self.landmarks.mean(i), c)
    }

    /// Solves Ω_SS δ_S = ξ_S over the blocks S with the rest held at its mean and applies δ_S
    /// (ξ_S = 0 after it, [`BlockInfo::apply_solution`]); the ξ this pushes onto S's neighbours
    /// marks them pending. False (counted) when Ω_SS is
    /// not positive definite. A zero ξ_S is not solved (its solution is zero): nothing is
    /// read, factorised or moved.
    fn solve_over(&mut self, blocks: &[usize]) -> bool {
        // A zero right-hand side has the solution zero: nothing to factorise, apply or push.
        if blocks
            .iter()
            .all(|&b| self.info.xi[b].iter().all(|&v| v == 0.0))
        {
            for b in blocks {
                self.pending.remove(b);
            }
            return true;
        }
        let dense = self.info.dense(blocks);
        let xi = self.info.dense_xi(blocks);
        let Some(chol) = Llt::new(dense) else {
            self.fail();
            return false;
        };
        let d = chol.solve(&xi);
        let o = self.info.offsets(blocks);
        let deltas: Vec<(usize, DVector<f64>)> = blocks
            .iter()
            .enumerate()
            .map(|(a, &b)| (b, d.rows(o[a], self.info.dim(b)).clone_owned()))
            .collect();
        for (b, d) in &deltas {
            self.retract_block(*b, d);
        }
        let mut inside = blocks.to_vec();
        inside.sort_unstable();
        self.info.apply_solution(&deltas, &inside);
        for &b in blocks {
            self.pending.remove(&b);
            for j in self.info.neighbours(b) {
                if j != ROBOT && inside.binary_search(&j).is_err() {
                    self.pending.insert(j);
                }
            }
        }
        true
    }

    /// Block `j`'s own correction ‖Ω_jj⁻¹ ξ_j‖ (the step a solve of it alone would take); None
    /// when Ω_jj is not positive definite.
    fn own_correction(&self, j: usize) -> Option<f64> {
        // Fixed-size: the same factorisation and solve as on the DMatrix (nalgebra's code is
        // generic over the dimension), without allocating.
        let omega = Matrix6::from_column_slice(self.info.diag(j).as_slice());
        let xi = Vector6::from_column_slice(self.info.xi[j].as_slice());
        Some(omega.cholesky()?.solve(&xi).norm())
    }

    /// The pending blocks with the largest own correction ‖Ω_jj⁻¹ ξ_j‖, at most `extra`,
    /// largest first (ties by block); prunes the pending set to [`PENDING_CAP`] × `extra`.
    fn frontier(&mut self, extra: usize) -> Vec<usize> {
        self.info.touch(self.pending.len());
        let mut scored: Vec<(f64, usize)> = self
            .pending
            .iter()
            .filter_map(|&j| Some((self.own_correction(j)?, j)))
            .filter(|(n, _)| *n > PENDING_MIN_STEP)
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        scored.truncate(PENDING_CAP * extra.max(1));
        self.pending = scored.iter().map(|&(_, j)| j).collect();
        scored.into_iter().take(extra).map(|(_, j)| j).collect()
    }

    /// Exact mean recovery over the whole state by a sparse Cholesky; the factor is returned
    /// for marginals (Ω does not change with the mean). None (counted) when Ω cannot be
    /// factorised: the means stay where relaxation left them.
    pub fn recover_exact(&mut self) -> Option<SparseFactor> {
        self.stats.exact_solves += 1;
        let Ok(factor) = SparseFactor::new(&self.info) else {
            self.fail();
            return None;
        };
        let xi: Vec<DMatrix<f64>> = self
            .info
            .xi
            .iter()
            .map(|v| DMatrix::from_column_slice(v.len(), 1, v.as_slice()))
            .collect();
        let x = factor.solve(&xi);
        for (b, d) in x.iter().enumerate() {
            self.retract_block(b, &DVector::from_column_slice(d.as_slice()));
        }
        for v in &mut self.info.xi {
            v.fill(0.0);
        }
        self.pending.clear();
        Some(factor)
    }

    /// An exact solve of the mean and every landmark's marginal (kept for the local
    /// marginals); the marginals, by block.
    fn refresh(&mut self) -> Option<Vec<DMatrix<f64>>> {
        let factor = self.recover_exact()?;
        let covs = factor.block_marginals();
        for (b, c) in covs.iter().enumerate().skip(1) {
            self.marginal[b - 1] = Some(c.clone());
        }
        // The last local joint is older than these marginals: start from them.
        self.last_joint = None;
        Some(covs)
    }

    fn recover(&mut self) {
        match self.config.recovery {
            Recovery::Exact => {
                let _ = self.recover_exact();
            }
            Recovery::Relaxation {
                sweeps,
                landmarks_per_sweep: extra,
            } => {
                let mut blocks = vec![ROBOT];
                blocks.extend(self.active());
                for &b in &self.recently_passive {
                    if !blocks.contains(&b) {
                        blocks.push(b);
                    }
                }
                for sweep in 0..sweeps {
                    if sweep % 2 == 0 {
                        if !self.solve_over(&blocks) {
                            return;
                        }
                    } else {
                        let front = self.frontier(extra);
                        self.stats.propagated += front.len() as u64;
                        if !front.is_empty() && !self.solve_over(&front) {
                            return;
                        }
                    }
                }
            }
        }
    }

    /// The joint covariance over `blocks` (robot first) from a bounded local computation
    /// (docs/seif.md, "Local marginals"): with ∂ the blocks linked to B outside it (B's Markov
    /// blanket), Σ_BB = Ω_BB⁻¹ + G Σ_∂∂ Gᵀ, G = Ω_BB⁻¹ Ω_B∂, exactly. The approximation is in
    /// Σ_∂∂: the last local joint where both blocks were in it, block-diagonal from each
    /// block's latest marginal otherwise (Ω_jj⁻¹ for one never estimated). The second term is
    /// formed as Ω_BB⁻¹ (Ω_B∂ Σ_∂∂ Ω_∂B) Ω_BB⁻¹, the middle over Ω_B∂'s non-zero blocks only
    /// ([`Seif::blanket_information`]). Cost: 2 |B|³ + |B|² l + |B| l² (l: the blanket
    /// dimensions held in the last joint) plus the blanket's links, whatever the map.
    /// Exact when the blanket is empty (nothing sparsified). None (counted) when Ω_BB is not
    /// positive definite.
    pub fn local_joint(&mut self, blocks: &[usize]) -> Option<DMatrix<f64>> {
        let Some(chol) = Llt::new(self.info.dense(blocks)) else {
            self.fail();
            return None;
        };
        // Both the inverse and the sandwich are exactly symmetric (each mirrors its lower
        // triangle), so no averaging with the transpose is needed.
        let mut sigma = chol.inverse();
        let o = self.info.offsets(blocks);
        if let Some(middle) = self.blanket_information(blocks, &o) {
            sigma = plus_sandwich(&sigma, &middle);
        }
        for (a, &b) in blocks.iter().enumerate() {
            if b != ROBOT {
                self.marginal[b - 1] = Some(
                    sigma
                        .view((o[a], o[a]), (LANDMARK_DIM, LANDMARK_DIM))
                        .clone_owned(),
                );
            }
        }
        self.last_joint = Some((blocks.to_vec(), sigma.clone()));
        Some(sigma)
    }

    /// Ω_B∂ Σ_∂∂ Ω_∂B of [`Seif::local_joint`] over B = `blocks` (offsets `o`), None when B
    /// has no blanket. Σ_∂∂ is positive semi-definite by construction: a principal block of the
    /// last joint over the blanket blocks that were in it, and each other block's latest
    /// marginal on the diagonal. Ω_B∂ is sparse (a blanket block is linked to a few of B's),
    /// so the product is taken over its non-zero blocks: the part from the last joint as one
    /// dense product over those blocks' columns, then each other blanket block j adds
    /// Ω_aj Σ_jj Ω_a'jᵀ for each pair of B's blocks a, a' linked to it. (Forming G = Ω_BB⁻¹ Ω_B∂
    /// densely first cost |B|² |∂| three times over, and a long mission's blanket holds
    /// hundreds of landmarks.)
    fn blanket_information(&self, blocks: &[usize], o: &[usize]) -> Option<DMatrix<f64>> {
        let mut inside = blocks.to_vec();
        inside.sort_unstable();
        // Each blanket block's links into B: (blanket block, position in B, Ω_bj), by block.
        // Only landmarks lie outside B (the robot is B's first block); their links to B's
        // landmarks are 6 × 6 products on the stack, a robot link (15 × 6: a B that leaves out
        // an active landmark, which the filter's own callers never do) is taken whole.
        let mut links: Vec<(usize, usize, &DMatrix<f64>)> = Vec::new();
        for (a, &b) in blocks.iter().enumerate() {
            for j in self.info.neighbours(b) {
                if inside.binary_search(&j).is_err()
                    && let Some(l) = self.info.link(b, j)
                {
                    links.push((j, a, l));
                }
            }
        }
        if links.is_empty() {
            return None;
        }
        links.sort_by_key(|&(j, a, _)| (j, a));
        let groups: Vec<Group<'_>> = links.chunk_by(|x, y| x.0 == y.0).collect();
        self.info.touch(groups.len());
        let n = o[blocks.len()];
        let mut out = DMatrix::zeros(n, n);
        let mut rest: Vec<Group<'_>> = Vec::new();
        match &self.last_joint {
            Some((lb, lj)) => {
                let lo = self.info.offsets(lb);
                let pos: BTreeMap<usize, usize> =
                    lb.iter().enumerate().map(|(a, &b)| (b, lo[a])).collect();
                let mut last: Vec<(usize, Group<'_>)> = Vec::new();
                for &g in &groups {
                    match pos.get(&g[0].0) {
                        Some(&p) => last.push((p, g)),
                        None => rest.push(g),
                    }
                }
                if !last.is_empty() {
                    let l = LANDMARK_DIM * last.len();
                    let mut w = DMatrix::zeros(n, l);
                    let mut s_ll = DMatrix::zeros(l, l);
                    for (c1, &(p1, g)) in last.iter().enumerate() {
                        for &(_, a, m) in g {
                            w.view_mut((o[a], LANDMARK_DIM * c1), (m.nrows(), LANDMARK_DIM))
                                .copy_from(m);
                        }
                        for (c2, &(p2, _)) in last.iter().enumerate() {
                            s_ll.view_mut(
                                (LANDMARK_DIM * c1, LANDMARK_DIM * c2),
                                (LANDMARK_DIM, LANDMARK_DIM),
                            )
                            .copy_from(&lj.view((p1, p2), (LANDMARK_DIM, LANDMARK_DIM)));
                        }
                    }
                    out += &w * s_ll * w.transpose();
                }
            }
            None => rest = groups,
        }
        for g in rest {
            let j = g[0].0;
            let d: Matrix6<f64> = match &self.marginal[j - 1] {
                Some(m) => Matrix6::from_column_slice(m.as_slice()),
                // A block whose Ω_jj is not positive definite has no covariance to give: it
                // adds nothing (counted).
                None => Matrix6::from_column_slice(self.info.diag(j).as_slice())
                    .cholesky()
                    .map_or_else(
                        || {
                            self.fail();
                            Matrix6::zeros()
                        },
                        |c| c.inverse(),
                    ),
            };
            let square = |m: &DMatrix<f64>| m.shape() == (LANDMARK_DIM, LANDMARK_DIM);
            for &(_, a1, m1) in g {
                let md = square(m1).then(|| Matrix6::from_column_slice(m1.as_slice()) * d);
                // Ω_a1j Σ_jj as a heap matrix, formed once per a1 when a robot link needs it.
                let mut md_dense: Option<DMatrix<f64>> = None;
                for &(_, a2, m2) in g {
                    match md {
                        Some(md) if square(m2) => {
                            let m2 = m2.fixed_view::<LANDMARK_DIM, LANDMARK_DIM>(0, 0);
                            let mut v =
                                out.fixed_view_mut::<LANDMARK_DIM, LANDMARK_DIM>(o[a1], o[a2]);
                            v += md * m2.transpose();
                        }
                        // A link of the robot's (a B without the whole active set).
                        _ => {
                            let md_dense = md_dense.get_or_insert_with(|| {
                                m1 * DMatrix::from_column_slice(6, 6, d.as_slice())
                            });
                            out.view_mut((o[a1], o[a2]), (m1.nrows(), m2.nrows())).gemm(
                                1.0,
                                md_dense,
                                &m2.transpose(),
                                1.0,
                            );
                        }
                    }
                }
            }
        }
        Some(out)
    }

    /// The exact joint marginals of the robot and `keys` by a sparse solve of the whole state
    /// (tests and the approximation's measurement in docs/seif.md; the filter uses
    /// [`Backend::joint_marginals`], which is local).
    pub fn exact_joint_marginals(&mut self, keys: &[MapKey]) -> Option<JointMarginals> {
        let blocks: Vec<usize> = keys.iter().filter_map(|k| self.block_of(*k)).collect();
        let cols = ROBOT_DIM + LANDMARK_DIM * blocks.len();
        let mut rhs: Vec<DMatrix<f64>> = (0..self.info.len())
            .map(|i| DMatrix::zeros(self.info.dim(i), cols))
            .collect();
        for k in 0..ROBOT_DIM {
            rhs[ROBOT][(k, k)] = 1.0;
        }
        for (a, &b) in blocks.iter().enumerate() {
            for k in 0..LANDMARK_DIM {
                rhs[b][(k, ROBOT_DIM + LANDMARK_DIM * a + k)] = 1.0;
            }
        }
        let x = solve(&self.info, &rhs).ok()?;
        let robot = x[ROBOT].view((0, 0), (ROBOT_DIM, ROBOT_DIM)).clone_owned();
        let landmarks = blocks
            .iter()
            .enumerate()
            .map(|(a, &b)| {
                let c = ROBOT_DIM + LANDMARK_DIM * a;
                let ll = x[b].view((0, c), (LANDMARK_DIM, LANDMARK_DIM));
                (
                    Matrix6::from_fn(|i, j| ll[(i, j)]),
                    x[ROBOT]
                        .view((0, c), (ROBOT_DIM, LANDMARK_DIM))
                        .clone_owned(),
                )
            })
            .collect();
        Some(JointMarginals { robot, landmarks })
    }

    /// Remembers blocks that just became passive for the next mean recoveries.
    fn note_passive(&mut self, blocks: &[usize]) {
        let cap = match self.config.recovery {
            Recovery::Relaxation {
                landmarks_per_sweep,
                ..
            } => landmarks_per_sweep,
            Recovery::Exact => 0,
        };
        for &b in blocks {
            self.recently_passive.retain(|&x| x != b);
            self.recently_passive.push_front(b);
        }
        self.recently_passive.truncate(cap);
    }

    /// SEIF sparsification: deactivates `m0`, keeps `m_plus` linked (docs/seif.md).
    fn sparsify(&mut self, m0: &[usize], m_plus: &[usize]) {
        if m0.is_empty() {
            return;
        }
        let mut b = vec![ROBOT];
        b.extend_from_slice(m_plus);
        b.extend_from_slice(m0);
        let o = self.info.offsets(&b);
        let n = o[b.len()];
        let nx = ROBOT_DIM;
        let n_plus = o[1 + m_plus.len()] - nx;
        let omega0 = self.info.dense(&b);
        // Index sets in the dense B ordering [x | m+ | m0].
        let x_idx: Vec<usize> = (0..nx).collect();
        let m0_idx: Vec<usize> = (nx + n_plus..n).collect();
        let x_m0_idx: Vec<usize> = x_idx.iter().chain(&m0_idx).copied().collect();
        // A block that is not positive definite cannot be marginalised: counted, and the
        // links are kept this frame (the active set over its bound until the next).
        let (Some(omega1), Some(omega2), Some(omega3)) = (
            marginalise(&omega0, &m0_idx),
            marginalise(&omega0, &x_m0_idx),
            marginalise(&omega0, &x_idx),
        ) else {
            self.fail();
            return;
        };
        let mut tilde = omega3 + omega1 - omega2;
        // The marginalised rows are exactly zero in theory; make them so.
        for &i in &x_idx {
            for &j in &m0_idx {
                tilde[(i, j)] = 0.0;
                tilde[(j, i)] = 0.0;
            }
        }
        self.info.set_dense(&b, &tilde);
        for &l in m0 {
            self.info.unlink(ROBOT, l);
        }
        self.note_passive(m0);
        self.stats.deactivated += m0.len() as u64;
    }

    /// ESEIF: the observations to relocalise from (indices into `observations`) — the known
    /// landmarks seen in this frame whose PnP-implied robot pose agrees with the current
    /// estimate (Mahalanobis distance under the PnP's and the robot's local pose covariance
    /// within χ²₆ 99.9 %), best-known first, at most half of `max_active` (room for the
    /// landmarks the next frames bring, before the next relocalisation), and at least
    /// [`MIN_RELOCALISATION_SOURCES`] of them, or none. A tag whose PnP is off (its
    /// tilt is poorly determined) or that was associated wrongly would otherwise pull the
    /// relocalised pose: after relocalising, these observations are all the new pose knows.
    /// Empty: no relocalisation this frame (the active set is then cut back to its bound by
    /// SEIF sparsification: `eseif_fallbacks`).
    fn relocalisation_sources(
        &self,
        rig: &CameraRig,
        observations: &[TagObservation],
    ) -> Vec<usize> {
        let Some((candidates, local)) =
            self.source_candidates(observations.iter().map(|o| o.key), 1)
        else {
            return Vec::new();
        };
        let sigma = Matrix6::from_fn(|i, j| local[(POSE_IDX[i], POSE_IDX[j])]);
        let current = self.nav.pose();
        let passed = candidates.into_iter().filter(|&(lb, i)| {
            let o = &observations[i];
            let (pose, jz) = relocalisation_pose(rig, self.landmarks.mean(lb - 1), o);
            let e = pose_error(&pose, &current);
            let r = jz * o.camera_from_tag_cov * jz.transpose() + sigma;
            r.try_inverse()
                .is_some_and(|w| (e.transpose() * w * e)[(0, 0)] <= RELOCALISATION_GATE)
        });
        self.choose_sources(passed.map(|(_, i)| i))
    }

    /// ESEIF on readings of any [`LandmarkMeasurement`] (range–bearing to points): the
    /// relocalisation sources as [`Seif::relocalisation_sources`] chooses them among tags, with
    /// each reading's own innovation gate in place of the PnP pose's: its whitened residual
    /// against `H_x Σ_x H_xᵀ + H_l Σ_l H_lᵀ + σ² I` within χ² at 99.9 % for its rows, `Σ_x`
    /// the robot's local covariance and `Σ_l` the landmark's latest marginal (their
    /// correlation left out, which widens the gate where they drifted together). One reading
    /// of a point does not determine a pose; [`MIN_RELOCALISATION_SOURCES`] of distinct points
    /// do (x, y and yaw from two ranges and bearings).
    fn reading_relocalisation_sources(&self, readings: &[&dyn LandmarkMeasurement]) -> Vec<usize> {
        let Some((candidates, local)) =
            self.source_candidates(readings.iter().map(|m| m.key()), MIN_RELOCALISATION_SOURCES)
        else {
            return Vec::new();
        };
        let sigma_x = local.view((0, 0), (ROBOT_DIM, ROBOT_DIM)).into_owned();
        let passed = candidates.into_iter().filter(|&(lb, i)| {
            let Some(lin) = readings[i].linearise(&self.nav, self.landmarks.mean(lb - 1)) else {
                return false;
            };
            let (_, _, sigma_l) = self.latest(lb - 1);
            let sigma_l = DMatrix::from_fn(LANDMARK_DIM, LANDMARK_DIM, |a, b| sigma_l[(a, b)]);
            let rows = lin.residual.len();
            let s = &lin.h_robot * &sigma_x * lin.h_robot.transpose()
                + &lin.h_landmark * sigma_l * lin.h_landmark.transpose()
                + DMatrix::identity(rows, rows) * lin.sigma.powi(2);
            s.cholesky().is_some_and(|c| {
                lin.residual.dot(&c.solve(&lin.residual)) <= reading_relocalisation_gate(rows)
            })
        });
        self.choose_sources(passed.map(|(_, i)| i))
    }

    /// The frame's readings of known landmarks, as (block, index among `keys`), best-known
    /// first (stable: ties keep the frame's order), with the covariance of the robot's
    /// neighbourhood (robot and active landmarks, the rest held fixed); None when fewer than
    /// `min` are known or the neighbourhood's factorisation fails (counted).
    fn source_candidates(
        &self,
        keys: impl Iterator<Item = MapKey>,
        min: usize,
    ) -> Option<(Vec<Candidate>, DMatrix<f64>)> {
        let mut candidates: Vec<Candidate> = keys
            .enumerate()
            .filter_map(|(i, key)| self.block_of(key).map(|b| (b, i)))
            .collect();
        if candidates.len() < min.max(1) {
            return None;
        }
        candidates.sort_by(|a, b| {
            self.info
                .diag(b.0)
                .trace()
                .total_cmp(&self.info.diag(a.0).trace())
        });
        let mut blocks = vec![ROBOT];
        blocks.extend(self.active());
        let Some(local) = Llt::new(self.info.dense(&blocks)) else {
            self.fail();
            return None;
        };
        Some((candidates, local.inverse()))
    }

    /// The sources among the gated candidates (best-known first): all of them, but for the
    /// second best-known when the robot was relocalised in the previous frame too, at most
    /// half of `max_active`, and none when fewer than [`MIN_RELOCALISATION_SOURCES`] remain.
    fn choose_sources(&self, passed: impl Iterator<Item = usize>) -> Vec<usize> {
        let consecutive = self.last_relocalisation == Some(self.frame - 1);
        let reserved: Vec<usize> = passed
            .enumerate()
            // The second best-known then updates the old state first, which is what carries
            // the velocity (the pose difference across the frame). With all of them reserved
            // in consecutive frames, a robot knows its velocity only from the carried prior
            // and never learns it again.
            .filter(|&(k, _)| k != 1 || !consecutive)
            .map(|(_, i)| i)
            .take((self.config.max_active / 2).max(MIN_RELOCALISATION_SOURCES))
            .collect();
        // One small tag's corners constrain the pose poorly along the tilt–translation
        // ambiguity, and after relocalising they are all the pose knows: on long-survey (seed
        // 1, t = 377 s) one tag moved the robot 0.66 m, and its velocity then ran away.
        if reserved.len() < MIN_RELOCALISATION_SOURCES {
            return Vec::new();
        }
        reserved
    }

    /// Whether this frame's readings of `keys` would take the active set over its bound (a
    /// new landmark counts once per reading).
    fn over_bound_with(&self, keys: impl Iterator<Item = MapKey>) -> bool {
        let mut touched: BTreeSet<usize> = self.active().into_iter().collect();
        for key in keys {
            touched.insert(self.block_of(key).unwrap_or(usize::MAX - key.0 as usize));
        }
        touched.len() > self.config.max_active
    }

    /// ESEIF's marginalise-and-relocalise (Walter, Eustice & Leonard 2007): the robot is
    /// marginalised out (exactly: its links to the active landmarks become links among them),
    /// and a new robot state starts with no information on its pose and, on its velocity (in
    /// the body frame: [`Seif::carried_jacobian`]) and biases, their marginal from the old
    /// state's local covariance, inflated by `eseif_inflation` and uncorrelated with the map.
    /// The caller then applies the reserved observations to it, which relocalise the pose and
    /// become the new active set.
    ///
    /// The pose's own marginal is not carried over: it is the information the marginalisation
    /// has just put into the map, and keeping it as a prior counted it twice at every
    /// relocalisation (on long-survey the landmarks' variances came out a thousand times too
    /// small; docs/seif.md, "ESEIF"). Velocity and biases are carried because the frame's
    /// observations say nothing about them; their errors are nearly independent of the map
    /// (a velocity in the body frame comes from pose differences, in which a landmark's error
    /// cancels), which the inflation covers.
    ///
    /// False (counted, the filter as it was) when a factorisation fails.
    fn relocalise(&mut self, pose_dims: &[usize]) -> bool {
        let active = self.active();
        let mut b = vec![ROBOT];
        b.extend(&active);
        let dense = self.info.dense(&b);
        // Covariance of the robot from its neighbourhood (robot + active landmarks, the rest
        // held fixed): constant time, unlike the global marginal.
        let Some(local) = Llt::new(dense.clone()) else {
            self.fail();
            return false;
        };
        let cov = local.inverse();
        let vb: Vec<usize> = (0..ROBOT_DIM).filter(|i| !pose_dims.contains(i)).collect();
        let jac = self.carried_jacobian(&vb, pose_dims);
        // The correlation dropped here was built since the last relocalisation: the full
        // inflation after INFLATION_RAMP_FRAMES or more, proportionally less before (a robot
        // relocalised in every frame would otherwise inflate geometrically, by the whole
        // factor each frame).
        let since = self
            .last_relocalisation
            .map_or(INFLATION_RAMP_FRAMES, |f| self.frame - f)
            .min(INFLATION_RAMP_FRAMES);
        let inflation =
            1.0 + (self.config.eseif_inflation - 1.0) * since as f64 / INFLATION_RAMP_FRAMES as f64;
        let robot_cov = cov.view((0, 0), (ROBOT_DIM, ROBOT_DIM));
        let mut carried = &jac * robot_cov * jac.transpose() * inflation;
        // Never less known than at the start: a robot relocalised in every frame would
        // otherwise inflate its biases' variance geometrically (they are barely observed
        // within a frame), and lose them. Rows and columns scaled alike (D C D), so the
        // matrix stays positive definite.
        let scale: Vec<f64> = vb
            .iter()
            .enumerate()
            .map(|(a, &i)| (self.initial_variance[i] / carried[(a, a)]).sqrt().min(1.0))
            .collect();
        for a in 0..vb.len() {
            for c in 0..vb.len() {
                carried[(a, c)] *= scale[a] * scale[c];
            }
        }
        let Some(carried_info) = Llt::new(carried).map(|c| c.inverse()) else {
            self.fail();
            return false;
        };
        let xi = self.info.dense_xi(&b);
        let x_idx: Vec<usize> = (0..ROBOT_DIM).collect();
        let Some((m, v)) = marginalise_with_xi(&dense, &xi, &x_idx) else {
            self.fail();
            return false;
        };
        self.info.set_dense(&b, &m);
        self.info.set_dense_xi(&b, &v);
        for &l in &active {
            self.info.unlink(ROBOT, l);
        }
        self.note_passive(&active);
        let omega_x = jac.transpose() * carried_info * &jac;
        self.info.set_dense(&[ROBOT], &omega_x);
        self.info.xi[ROBOT].fill(0.0);
        self.stats.relocalisations += 1;
        self.last_relocalisation = Some(self.frame);
        true
    }

    /// The Jacobian, over the robot's error state, of what a relocalisation carries over: the
    /// dimensions `vb` the sources do not determine, except that the velocity is carried in
    /// the body frame, `Rᵀ v`, when the attitude restarts (`δ(Rᵀv) = Rᵀ δv + [Rᵀv]× δθ`).
    ///
    /// A velocity in the map frame holds the direction of travel, and so the heading, that the
    /// map had when it was carried; as a prior on the new robot, uncorrelated with the map, it
    /// tied every relocalised pose to the old heading and the filter came to know its heading,
    /// and the cross-track position that heading drives, better than it did. In the body frame
    /// it says how fast the vehicle moves, which tags and IMU determine locally, and nothing of
    /// where it points.
    fn carried_jacobian(&self, vb: &[usize], pose_dims: &[usize]) -> DMatrix<f64> {
        let mut jac = DMatrix::zeros(vb.len(), ROBOT_DIM);
        for (a, &i) in vb.iter().enumerate() {
            jac[(a, i)] = 1.0;
        }
        let turns = (0..3).any(|k| pose_dims.contains(&(idx::TH + k)));
        let v0 = vb.iter().position(|&i| i == idx::V);
        if let (true, Some(a)) = (turns, v0) {
            let r_t = self.nav.q.to_rotation_matrix().matrix().transpose();
            let v_b = r_t * self.nav.v;
            let h = nekton_geom::so3::hat(&v_b);
            for r in 0..3 {
                for c in 0..3 {
                    jac[(a + r, idx::V + c)] = r_t[(r, c)];
                    jac[(a + r, idx::TH + c)] = h[(r, c)];
                }
            }
        }
        jac
    }

    fn apply_tag(&mut self, rig: &CameraRig, o: &TagObservation, noise: &MeasurementNoise) {
        self.apply_measurement(&TagCorners {
            rig,
            observation: o,
            noise,
        });
    }

    /// One reading's update (a new key adds its landmark first).
    fn apply_measurement(&mut self, m: &dyn LandmarkMeasurement) {
        let lb = match self.block_of(m.key()) {
            Some(b) => b,
            None => {
                let pose = m.initial_landmark(&self.nav);
                self.add_landmark_with(m.key(), pose, m.size_m(), &m.new_landmark_information())
            }
        };
        self.last_seen[lb - 1] = self.frame;
        let Some(lin) = m.linearise(&self.nav, self.landmarks.mean(lb - 1)) else {
            return;
        };
        let w = 1.0 / lin.sigma.powi(2);
        let (hx, hl, r) = (&lin.h_robot, &lin.h_landmark, &lin.residual);
        self.info.add(ROBOT, ROBOT, &(hx.transpose() * hx * w));
        self.info.add(lb, lb, &(hl.transpose() * hl * w));
        self.info.add(ROBOT, lb, &(hx.transpose() * hl * w));
        self.info.xi[ROBOT] += hx.transpose() * r * w;
        self.info.xi[lb] += hl.transpose() * r * w;
    }

    /// Cuts the active set back after a frame's updates: by SEIF sparsification for the SEIF
    /// (with a camera, `rig`: landmarks out of its view and not seen for `out_of_view_frames`,
    /// and any beyond `max_active`, the least recently seen first; without one, where nothing
    /// says a landmark left the view, only those beyond `max_active`), and for ESEIF when it did
    /// not relocalise and is over [`ESEIF_HARD_BOUND_FACTOR`] times its bound (counted; between
    /// the bound and that, counted as an overrun and left linked); then the frame's refresh or
    /// mean recovery.
    fn end_frame(&mut self, rig: Option<&CameraRig>, relocalised: bool) {
        let linked = self.info.neighbours(ROBOT).count();
        let over = linked > self.config.max_active;
        let waits = self.config.sparsification == Sparsification::Eseif && !relocalised && over;
        // ESEIF over its bound with no consistent source waits for one (exact, at the cost of
        // a larger active set) up to twice the bound; past that, SEIF sparsification.
        let eseif_fallback = waits && linked > ESEIF_HARD_BOUND_FACTOR * self.config.max_active;
        if waits && !eseif_fallback {
            self.stats.eseif_overruns += 1;
        }
        if self.config.sparsification == Sparsification::Seif || eseif_fallback {
            self.recover();
            let mut active = self.active();
            // Most recently seen first; ties by block index (deterministic).
            active.sort_by_key(|&b| (std::cmp::Reverse(self.last_seen[b - 1]), b));
            let (mut keep, mut drop) = (Vec::new(), Vec::new());
            for b in active {
                // A landmark has left the field of view when its predicted corners are no
                // longer all inside the image (a missed detection of a tag in view keeps it).
                // The ESEIF fallback, and a sensor without a field of view (no camera), only
                // cut the active set back to its bound: a landmark not read lately may still
                // be in view, and each sparsification costs consistency.
                let size = self.landmarks.size(b - 1);
                let in_view = eseif_fallback
                    || rig.is_none_or(|rig| {
                        rig.predict(&self.nav, self.landmarks.mean(b - 1), size)
                            .is_some_and(|c| c.iter().all(|p| rig.camera.in_image(p, 0.0)))
                    });
                let recent = self.frame - self.last_seen[b - 1] <= self.config.out_of_view_frames;
                if (in_view || recent) && keep.len() < self.config.max_active {
                    keep.push(b);
                } else {
                    drop.push(b);
                }
            }
            if eseif_fallback {
                self.stats.eseif_fallbacks += 1;
            }
            self.sparsify(&drop, &keep);
        }
        let refresh = self.config.refresh_frames;
        if refresh > 0 && self.frame.is_multiple_of(refresh) {
            let _ = self.refresh();
        } else {
            self.recover();
        }
    }
}

/// How far past `max_active` ESEIF's active set may grow while no frame offers a consistent
/// relocalisation source, before SEIF sparsification cuts it back (`eseif_fallbacks`): a
/// single SEIF sparsification of a map that ESEIF's marginalisations have densely linked is
/// overconfident far beyond its share of the frames (docs/seif.md, "Consistency in the team
/// frame").
pub const ESEIF_HARD_BOUND_FACTOR: usize = 2;

/// Fewest tags or readings ESEIF relocalises from ([`Seif::relocalisation_sources`],
/// [`Seif::reading_relocalisation_sources`]).
const MIN_RELOCALISATION_SOURCES: usize = 2;

/// Frames since the last relocalisation after which ESEIF's carried-over velocity and biases
/// get the whole of `eseif_inflation` ([`Seif::relocalise`]).
const INFLATION_RAMP_FRAMES: u64 = 10;

/// χ²₆ at 99.9%: the gate of a relocalisation source.
const RELOCALISATION_GATE: f64 = CHI2_6DOF_999;

/// χ² at 99.9 % for a reading of `rows` rows: the gate of a reading as a relocalisation source.
/// An odd count takes the next even count's quantile (a slightly wider gate).
fn reading_relocalisation_gate(rows: usize) -> f64 {
    u32::try_from(rows.div_ceil(2)).map_or(f64::INFINITY, |half| quantile_even(0.999, half))
}

/// The robot pose one tag observation implies, with its Jacobian with respect to the PnP pose
/// (right perturbation), in the `[δp, δθ]` of [`pose_error`] (`[p − p₀; log(R₀ᵀ R)]` of `p`
/// against `p₀`): the relocalisation gate's test.
fn relocalisation_pose(rig: &CameraRig, lm: &Pose, beta: &TagObservation) -> (Pose, Matrix6<f64>) {
    let reloc = |z: &Pose| *lm * z.inverse() * rig.body_from_camera.inverse();
    let pose = reloc(&beta.camera_from_tag);
    let h = 1e-6;
    let mut jz = Matrix6::zeros();
    for k in 0..6 {
        let mut e = Vector6::zeros();
        e[k] = h;
        let zp = beta.camera_from_tag.retract(&e);
        let zm = beta.camera_from_tag.retract(&(-e));
        jz.set_column(
            k,
            &((pose_error(&reloc(&zp), &pose) - pose_error(&reloc(&zm), &pose)) / (2.0 * h)),
        );
    }
    (pose, jz)
}

/// Marginalises the indices `out` of a dense information matrix (Schur complement), leaving
/// zeros in their rows and columns; None when their block is not positive definite.
fn marginalise(m: &DMatrix<f64>, out: &[usize]) -> Option<DMatrix<f64>> {
    marginalise_with_xi(m, &DVector::zeros(m.nrows()), out).map(|(m, _)| m)
}

fn marginalise_with_xi(
    m: &DMatrix<f64>,
    xi: &DVector<f64>,
    out: &[usize],
) -> Option<(DMatrix<f64>, DVector<f64>)> {
    let n = m.nrows();
    let keep: Vec<usize> = (0..n).filter(|i| !out.contains(i)).collect();
    let moo = DMatrix::from_fn(out.len(), out.len(), |i, j| m[(out[i], out[j])]);
    let mko = DMatrix::from_fn(keep.len(), out.len(), |i, j| m[(keep[i], out[j])]);
    let xo = DVector::from_fn(out.len(), |i, _| xi[out[i]]);
    let chol = moo.cholesky()?;
    let sol = chol.solve(&mko.transpose());
    let corr = &mko * &sol;
    let xcorr = sol.transpose() * xo;
    let mut res = DMatrix::zeros(n, n);
    let mut rxi = DVector::zeros(n);
    for (a, &i) in keep.iter().enumerate() {
        rxi[i] = xi[i] - xcorr[a];
        for (b, &j) in keep.iter().enumerate() {
            res[(i, j)] = m[(i, j)] - corr[(a, b)];
        }
    }
    Some((res, rxi))
}

impl Backend for Seif {
    fn name(&self) -> &'static str {
        match self.config.sparsification {
            Sparsification::Eseif => "eseif",
            _ => "seif",
        }
    }

    fn nav(&self) -> &NavState {
        &self.nav
    }

    fn predict(&mut self, nav_next: NavState, motion: &Motion) {
        let active = self.active();
        let mut b = vec![ROBOT];
        b.extend(&active);
        let dense = self.info.dense(&b);
        let xi = self.info.dense_xi(&b);
        let nx = ROBOT_DIM;
        let na = dense.nrows() - nx;
        let oxx = dense.view((0, 0), (nx, nx)).clone_owned();
        let oxa = dense.view((0, nx), (nx, na)).clone_owned();
        let oaa = dense.view((nx, nx), (na, na)).clone_owned();
        // A failed factorisation leaves the filter where it was (the interval's motion is not
        // applied); it is counted and reported, never silent.
        let Some(chol) = oxx.cholesky() else {
            self.fail();
            return;
        };
        let sigma_c = chol.inverse();
        let phi = DMatrix::from_column_slice(nx, nx, motion.phi.as_slice());
        let q = DMatrix::from_column_slice(nx, nx, motion.q.as_slice());
        let xi_x = xi.rows(0, nx).clone_owned();
        let xi_a = xi.rows(nx, na).clone_owned();
        let b_vec = &phi * &sigma_c * &xi_x;
        let l = -(&phi * &sigma_c * &oxa);
        let p_new = &phi * &sigma_c * phi.transpose() + q;
        let Some(w) = p_new.cholesky().map(|c| c.inverse()) else {
            self.fail();
            return;
        };
        let mut out = DMatrix::zeros(nx + na, nx + na);
        out.view_mut((0, 0), (nx, nx)).copy_from(&w);
        let wl = -(&w * &l);
        out.view_mut((0, nx), (nx, na)).copy_from(&wl);
        out.view_mut((nx, 0), (na, nx)).copy_from(&wl.transpose());
        let aa = oaa - oxa.transpose() * &sigma_c * &oxa + l.transpose() * &w * &l;
        out.view_mut((nx, nx), (na, na)).copy_from(&aa);
        let mut v = DVector::zeros(nx + na);
        v.rows_mut(0, nx).copy_from(&(&w * &b_vec));
        let va = xi_a - oxa.transpose() * &sigma_c * &xi_x - l.transpose() * &w * &b_vec;
        v.rows_mut(nx, na).copy_from(&va);
        self.info.set_dense(&b, &out);
        self.info.set_dense_xi(&b, &v);
        self.nav = nav_next;
    }

    fn update_frame(
        &mut self,
        rig: &CameraRig,
        observations: &[TagObservation],
        noise: &MeasurementNoise,
    ) {
        self.frame += 1;
        let mut reserved: Vec<usize> = Vec::new();
        if self.config.sparsification == Sparsification::Eseif
            && self.over_bound_with(observations.iter().map(|o| o.key))
        {
            reserved = self.relocalisation_sources(rig, observations);
        }
        for (i, o) in observations.iter().enumerate() {
            if !reserved.contains(&i) {
                self.apply_tag(rig, o, noise);
            }
        }
        let mut relocalised = false;
        if !reserved.is_empty() {
            self.recover();
            // Relocalised or not (a failed factorisation, counted), the reserved observations
            // are applied: to the new robot they are its pose, to the old one an update.
            relocalised = self.relocalise(&POSE_IDX);
            for &i in &reserved {
                self.apply_tag(rig, &observations[i], noise);
            }
        }
        self.end_frame(Some(rig), relocalised);
    }

    fn update_readings(&mut self, readings: &[&dyn LandmarkMeasurement]) {
        self.frame += 1;
        let mut reserved: Vec<usize> = Vec::new();
        if self.config.sparsification == Sparsification::Eseif
            && self.over_bound_with(readings.iter().map(|m| m.key()))
        {
            reserved = self.reading_relocalisation_sources(readings);
        }
        for (i, m) in readings.iter().enumerate() {
            if !reserved.contains(&i) {
                self.apply_measurement(*m);
            }
        }
        let mut relocalised = false;
        if let Some(&first) = reserved.first() {
            self.recover();
            // As for tags: the reserved readings are applied either way, and a relocalisation
            // restarts only the pose dimensions they determine.
            let dims = readings[first].pose_dims();
            // A frame's readings come from one sensor: every source determines the same dims.
            debug_assert!(reserved.iter().all(|&i| readings[i].pose_dims() == dims));
            relocalised = self.relocalise(dims);
            for &i in &reserved {
                self.apply_measurement(readings[i]);
            }
        }
        self.end_frame(None, relocalised);
    }

    fn update_depth(&mut self, depth_m: f64, noise: &MeasurementNoise) {
        let (r, h) = linearise_depth(&self.nav, depth_m);
        let w = 1.0 / noise.depth_m.powi(2);
        let h = DMatrix::from_column_slice(1, ROBOT_DIM, h.as_slice());
        self.info.add(ROBOT, ROBOT, &(h.transpose() * &h * w));
        self.info.xi[ROBOT] += h.transpose() * r * w;
        match self.config.recovery {
            Recovery::Exact => {
                let _ = self.recover_exact();
            }
            Recovery::Relaxation { .. } => {
                let _ = self.solve_over(&[ROBOT]);
            }
        }
    }

    /// The robot's marginal from its Markov blanket (the active landmarks) and theirs
    /// ([`Seif::local_joint`]): bounded by the active set.
    fn pose_covariance(&mut self) -> Matrix6<f64> {
        let mut blocks = vec![ROBOT];
        blocks.extend(self.active());
        match self.local_joint(&blocks) {
            Some(cov) => Matrix6::from_fn(|i, j| cov[(POSE_IDX[i], POSE_IDX[j])]),
            None => Matrix6::identity() * f64::INFINITY,
        }
    }

    /// An exact solve of the whole state (O(map): the final map and map requests).
    fn landmarks(&mut self) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        let covs = self.refresh().unwrap_or_else(|| {
            (0..self.info.len())
                .map(|b| DMatrix::identity(self.info.dim(b), self.info.dim(b)) * f64::INFINITY)
                .collect()
        });
        (0..self.landmarks.len())
            .map(|i| {
                let c = &covs[i + 1];
                (
                    self.landmarks.key(i),
                    *self.landmarks.mean(i),
                    Matrix6::from_fn(|a, b| c[(a, b)]),
                )
            })
            .collect()
    }

    fn landmarks_latest(&mut self) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        (0..self.landmarks.len()).map(|i| self.latest(i)).collect()
    }

    /// With `Recovery::Exact` the exact entries ([`Backend::landmarks_of`]: gating in a merge
    /// slot then equals the EKF's); otherwise [`Backend::landmarks_latest`]'s, no solve.
    fn landmarks_latest_of(&mut self, keys: &[MapKey]) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        if self.config.recovery == Recovery::Exact {
            return self.landmarks_of(keys);
        }
        let mut wanted: Vec<(MapKey, usize)> = keys
            .iter()
            .filter_map(|k| self.landmarks.index_of(*k).map(|i| (*k, i)))
            .collect();
        wanted.sort_unstable();
        wanted.dedup();
        wanted.into_iter().map(|(_, i)| self.latest(i)).collect()
    }

    /// The exact mean recovery of [`Backend::landmarks`], then each requested block's marginal
    /// from one solve with its unit columns (O(|L|) per column, not the selected inverse of the
    /// whole map); the marginals are kept for the local computations.
    fn landmarks_of(&mut self, keys: &[MapKey]) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        let mut wanted: Vec<(MapKey, usize)> = keys
            .iter()
            .filter_map(|k| self.block_of(*k).map(|b| (*k, b)))
            .collect();
        wanted.sort_unstable();
        wanted.dedup();
        if wanted.is_empty() {
            return Vec::new();
        }
        let Some(factor) = self.recover_exact() else {
            return wanted
                .iter()
                .map(|&(k, b)| {
                    (
                        k,
                        *self.landmarks.mean(b - 1),
                        Matrix6::identity() * f64::INFINITY,
                    )
                })
                .collect();
        };
        let cols = wanted.len() * LANDMARK_DIM;
        let mut rhs: Vec<DMatrix<f64>> = (0..self.info.len())
            .map(|b| DMatrix::zeros(self.info.dim(b), cols))
            .collect();
        for (c, &(_, b)) in wanted.iter().enumerate() {
            for i in 0..LANDMARK_DIM {
                rhs[b][(i, c * LANDMARK_DIM + i)] = 1.0;
            }
        }
        let x = factor.solve(&rhs);
        wanted
            .iter()
            .enumerate()
            .map(|(c, &(k, b))| {
                let m = x[b].columns(c * LANDMARK_DIM, LANDMARK_DIM);
                let cov = (m + m.transpose()) * 0.5;
                self.marginal[b - 1] = Some(cov.clone());
                (
                    k,
                    *self.landmarks.mean(b - 1),
                    Matrix6::from_fn(|i, j| cov[(i, j)]),
                )
            })
            .collect()
    }

    fn landmark_count(&self) -> usize {
        self.landmarks.len()
    }

    fn active_count(&self) -> usize {
        self.info.neighbours(ROBOT).count()
    }

    fn solver_failures(&self) -> u64 {
        self.failures.get()
    }

    fn exact_solves(&self) -> u64 {
        self.stats.exact_solves
    }

    fn relocalisations(&self) -> u64 {
        self.stats.relocalisations
    }

    fn sparsification_fallbacks(&self) -> u64 {
        self.stats.eseif_fallbacks
    }

    fn active_overruns(&self) -> u64 {
        self.stats.eseif_overruns
    }

    fn landmark_mean(&self, key: MapKey) -> Option<Pose> {
        self.landmarks
            .index_of(key)
            .map(|i| *self.landmarks.mean(i))
    }

    fn keys_in_box(&self, lo: Vector2<f64>, hi: Vector2<f64>) -> Vec<MapKey> {
        self.grid.keys_in_box(lo, hi)
    }

    fn landmark_z_range(&self) -> Option<(f64, f64)> {
        self.grid.z_range()
    }

    /// From the local joint over the robot, the active set and the requested landmarks
    /// ([`Seif::local_joint`]): bounded by the active set and the request, not the map.
    fn joint_marginals(&mut self, keys: &[MapKey]) -> JointMarginals {
        let mut blocks = vec![ROBOT];
        blocks.extend(self.active());
        let requested: Vec<usize> = keys.iter().filter_map(|k| self.block_of(*k)).collect();
        for &b in &requested {
            if !blocks.contains(&b) {
                blocks.push(b);
            }
        }
        let Some(sigma) = self.local_joint(&blocks) else {
            return JointMarginals {
                robot: DMatrix::identity(ROBOT_DIM, ROBOT_DIM) * 1e6,
                landmarks: Vec::new(),
            };
        };
        let o = self.info.offsets(&blocks);
        let robot = sigma.view((0, 0), (ROBOT_DIM, ROBOT_DIM)).clone_owned();
        let landmarks = requested
            .iter()
            .map(|b| {
                let a = blocks.iter().position(|x| x == b).unwrap_or(0);
                let c = o[a];
                (
                    Matrix6::from_fn(|i, j| sigma[(c + i, c + j)]),
                    sigma.view((0, c), (ROBOT_DIM, LANDMARK_DIM)).clone_owned(),
                )
            })
            .collect();
        JointMarginals { robot, landmarks }
    }

    /// From the same bounded local computation as [`Backend::joint_marginals`].
    fn joint_covariance(&mut self, keys: &[MapKey]) -> Option<DMatrix<f64>> {
        let requested: Vec<usize> = keys
            .iter()
            .map(|k| self.block_of(*k))
            .collect::<Option<_>>()?;
        let mut blocks = vec![ROBOT];
        blocks.extend(self.active());
        for &b in &requested {
            if !blocks.contains(&b) {
                blocks.push(b);
            }
        }
        let sigma = self.local_joint(&blocks)?;
        let o = self.info.offsets(&blocks);
        let mut index: Vec<usize> = (0..ROBOT_DIM).collect();
        for b in &requested {
            let a = blocks.iter().position(|x| x == b)?;
            index.extend(o[a]..o[a] + LANDMARK_DIM);
        }
        Some(DMatrix::from_fn(index.len(), index.len(), |i, j| {
            sigma[(index[i], index[j])]
        }))
    }

    fn add_landmark_prior(&mut self, key: MapKey, pose: Pose, size_m: f64) {
        if !self.landmarks.contains(key) {
            self.add_landmark(key, pose, size_m);
        }
    }

    fn fuse_positions(&mut self, fusions: &[PositionFusion]) {
        // Additive in information form: Ω_ll += Hᵀ Λ H, ξ_l += Hᵀ Λ (z − μ_t) (ξ is kept
        // relative to the means), H = [I₃ 0].
        let mut added: BTreeMap<usize, DMatrix<f64>> = BTreeMap::new();
        for f in fusions {
            let Some(b) = self.block_of(f.key) else {
                continue;
            };
            let mut omega = DMatrix::zeros(LANDMARK_DIM, LANDMARK_DIM);
            omega
                .view_mut((0, 0), (3, 3))
                .copy_from(&DMatrix::from_column_slice(3, 3, f.information.as_slice()));
            self.info.add(b, b, &omega);
            let r = f.information * (f.position - self.landmarks.mean(b - 1).translation);
            for k in 0..3 {
                self.info.xi[b][k] += r[k];
            }
            *added
                .entry(b)
                .or_insert_with(|| DMatrix::zeros(LANDMARK_DIM, LANDMARK_DIM)) += omega;
        }
        if added.is_empty() {
            return;
        }
        if self.config.recovery == Recovery::Exact {
            let _ = self.recover_exact();
            return;
        }
        // Bounded (docs/seif.md, "Merge slots"): each fused landmark's latest marginal takes
        // its own term, (Σ⁻¹ + HᵀΛH)⁻¹ (exact for one term on one landmark), and the means
        // are solved over the robot, the active set and the fused landmarks with the largest
        // corrections (at most FUSION_BLOCKS); the rest, and the neighbours, are left to the
        // relaxation's propagating sweeps.
        let mut recompute = Vec::new();
        for (&b, omega) in &added {
            if let Some(m) = &self.marginal[b - 1] {
                let updated = Llt::new(m.clone())
                    .map(|c| c.inverse() + omega)
                    .and_then(Llt::new)
                    .map(|c| c.inverse());
                // A term that takes back more than the marginal holds (a retraction of
                // information that an approximate marginal never had: Σ⁻¹ + Λ indefinite) is
                // not applied to it; the marginal is computed afresh from Ω as it now stands,
                // by the local marginals (never left to the conditional Ω_jj⁻¹).
                match updated {
                    Some(u) => self.marginal[b - 1] = Some(u),
                    None => recompute.push(b),
                }
            }
        }
        for b in recompute {
            self.stats.marginals_recomputed += 1;
            // The last local joint is the robot's (the next frame's Σ_∂∂ comes from it): kept.
            // Over the robot and the active set too (the local marginals' blocks always hold
            // the robot; a landmark linked to it has it in its blanket otherwise).
            let last = self.last_joint.take();
            let mut blocks = vec![ROBOT];
            blocks.extend(self.active());
            if !blocks.contains(&b) {
                blocks.push(b);
            }
            if self.local_joint(&blocks).is_none() {
                // Counted by local_joint; nothing to take its place.
                self.marginal[b - 1] = None;
            }
            self.last_joint = last;
        }
        let mut scored: Vec<(f64, usize)> = added
            .keys()
            .filter_map(|&b| Some((self.own_correction(b)?, b)))
            .collect();
        scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let mut blocks = vec![ROBOT];
        blocks.extend(self.active());
        for (i, &(_, b)) in scored.iter().enumerate() {
            if blocks.contains(&b) {
                continue;
            }
            if i < FUSION_BLOCKS {
                blocks.push(b);
            } else {
                self.pending.insert(b);
            }
        }
        // The scoring read each fused block once.
        self.info.touch(added.len());
        let _ = self.solve_over(&blocks);
        // The last local joint predates these terms.
        self.last_joint = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A robot at the origin, at rest, without biases.
    fn at_rest() -> NavState {
        NavState {
            p: nalgebra::Vector3::zeros(),
            v: nalgebra::Vector3::zeros(),
            q: nalgebra::UnitQuaternion::identity(),
            bg: nalgebra::Vector3::zeros(),
            ba: nalgebra::Vector3::zeros(),
        }
    }

    /// What a relocalisation carries is blind to a rotation of the whole map about the
    /// vertical (which nothing the robot reads can see) and still reads the vehicle's speed:
    /// `carried_jacobian` maps the error of that rotation to zero and a change of the
    /// body-frame velocity to itself. Carried in the map frame, the velocity pinned the
    /// heading at every relocalisation.
    #[test]
    fn the_carried_velocity_is_blind_to_the_maps_heading() {
        let mut f = Seif::new(
            SeifConfig {
                sparsification: Sparsification::Eseif,
                ..SeifConfig::default()
            },
            at_rest(),
            &DMatrix::identity(ROBOT_DIM, ROBOT_DIM),
        );
        f.nav.q = nalgebra::UnitQuaternion::from_euler_angles(0.05, -0.03, 1.2);
        f.nav.v = nalgebra::Vector3::new(0.4, -0.2, 0.05);
        f.nav.p = nalgebra::Vector3::new(12.0, -7.0, -8.0);
        let pose_dims = crate::model::POSE_DIMS;
        let vb: Vec<usize> = (0..ROBOT_DIM).filter(|i| !pose_dims.contains(i)).collect();
        let jac = f.carried_jacobian(&vb, &pose_dims);
        let r = *f.nav.q.to_rotation_matrix().matrix();
        let z = nalgebra::Vector3::z();
        // Rotating everything by ε about the vertical: p and v turn with it, and R ← Rz(ε) R
        // is R exp(Rᵀ z ε) in the right perturbation.
        let mut turn = DVector::zeros(ROBOT_DIM);
        turn.fixed_rows_mut::<3>(idx::P)
            .copy_from(&z.cross(&f.nav.p));
        turn.fixed_rows_mut::<3>(idx::V)
            .copy_from(&z.cross(&f.nav.v));
        turn.fixed_rows_mut::<3>(idx::TH)
            .copy_from(&(r.transpose() * z));
        assert!((&jac * &turn).norm() < 1e-12, "{}", &jac * &turn);
        // A change of the body-frame velocity alone.
        let dvb = nalgebra::Vector3::new(0.01, 0.02, -0.03);
        let mut speed = DVector::zeros(ROBOT_DIM);
        speed.fixed_rows_mut::<3>(idx::V).copy_from(&(r * dvb));
        let out = &jac * &speed;
        let a = vb.iter().position(|&i| i == idx::V).unwrap();
        assert!((out.fixed_rows::<3>(a) - dvb).norm() < 1e-12);
        // The biases pass through.
        for (row, &i) in vb.iter().enumerate() {
            if i >= idx::BG {
                assert_eq!(jac[(row, i)], 1.0);
            }
        }
    }

    /// A filter on the SEIF-shaped Ω of 300 landmarks (`solve::tests::seif_shaped`: the robot
    /// linked to the last 10, each landmark to the three before it), no marginals yet.
    fn shaped_filter() -> Seif {
        let mut f = Seif::new(
            SeifConfig::default(),
            at_rest(),
            &DMatrix::identity(ROBOT_DIM, ROBOT_DIM),
        );
        f.info = crate::solve::tests::seif_shaped(300, 10, 5);
        f.landmarks = Registry::default();
        for k in 0..300 {
            f.landmarks.add(MapKey(k), Pose::identity(), 0.2);
        }
        f.last_seen = vec![0; 300];
        f.marginal = vec![None; 300];
        f
    }

    /// A random SPD matrix over `dims` blocks, fully linked.
    fn random_info(dims: &[usize], seed: u64) -> BlockInfo {
        let n: usize = dims.iter().sum();
        let mut state = seed;
        let mut next = || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let a = DMatrix::from_fn(n, n, |_, _| next());
        let mut m = &a * a.transpose() + DMatrix::identity(n, n) * n as f64;
        // SEIF's precondition: the robot (block 0) is not linked to the last block (passive).
        let last = n - dims[dims.len() - 1];
        for i in 0..dims[0] {
            for j in last..n {
                m[(i, j)] = 0.0;
                m[(j, i)] = 0.0;
            }
        }
        let mut info = BlockInfo::default();
        for &d in dims {
            info.push(DMatrix::zeros(d, d));
        }
        let blocks: Vec<usize> = (0..dims.len()).collect();
        // Fill all links, then write the dense matrix.
        for i in 0..dims.len() {
            for j in i + 1..dims.len() {
                if i == 0 && j == dims.len() - 1 {
                    continue;
                }
                info.add(i, j, &DMatrix::from_element(dims[i], dims[j], 1.0));
            }
        }
        info.set_dense(&blocks, &m);
        info
    }

    /// The local joint equals its formula written densely, Ω_BB⁻¹ + G Σ_∂∂ Gᵀ with
    /// G = Ω_BB⁻¹ Ω_B∂ and Σ_∂∂ assembled as documented (the last joint's block for the blanket
    /// blocks it held, each other block's latest marginal or Ω_jj⁻¹ on the diagonal), on a
    /// blanket with both kinds of block, with and without robot-linked blanket blocks, and
    /// with no last joint.
    #[test]
    fn the_local_joint_equals_its_dense_formula() {
        let mut f = shaped_filter();
        // Latest marginals for a few blocks (SPD, not Ω_jj⁻¹), none for the rest.
        for (i, j) in [97usize, 99, 102].into_iter().enumerate() {
            let a = DMatrix::from_fn(6, 6, |r, c| ((r * 7 + c * 3 + i) % 5) as f64 * 0.01);
            f.marginal[j - 1] = Some(&a * a.transpose() + DMatrix::identity(6, 6) * 1e-3);
        }
        // A last joint holding blanket blocks 288–290 of the requests below. The second
        // request leaves out two landmarks linked to the robot: the robot's 15 × 6 links then
        // reach into the blanket.
        let first: Vec<usize> = std::iter::once(ROBOT).chain(286..=296).collect();
        // The third has no last joint: every blanket block takes a latest marginal, the
        // robot-linked ones too.
        let request = |from: usize| -> Vec<usize> {
            std::iter::once(ROBOT)
                .chain(from..=300)
                .chain([100])
                .collect()
        };
        for (blocks, with_last) in [
            (request(291), true),
            (request(293), true),
            (request(293), false),
        ] {
            f.local_joint(&first).expect("SPD");
            if !with_last {
                f.last_joint = None;
            }
            let inside: BTreeSet<usize> = blocks.iter().copied().collect();
            let blanket: Vec<usize> = blocks
                .iter()
                .flat_map(|&b| f.info.neighbours(b))
                .filter(|j| !inside.contains(j))
                .collect::<BTreeSet<usize>>()
                .into_iter()
                .collect();
            assert!(blanket.contains(&290) && blanket.contains(&97) && blanket.contains(&98));
            let all: Vec<usize> = blocks.iter().chain(&blanket).copied().collect();
            let full = f.info.dense(&all);
            let (n, o) = (
                f.info.offsets(&blocks)[blocks.len()],
                f.info.offsets(&blanket),
            );
            let m = o[blanket.len()];
            let (last_blocks, last) = f
                .last_joint
                .clone()
                .unwrap_or_else(|| (Vec::new(), DMatrix::zeros(0, 0)));
            let lo = f.info.offsets(&last_blocks);
            let mut s_dd = DMatrix::zeros(m, m);
            for (c1, j1) in blanket.iter().enumerate() {
                let p1 = last_blocks.iter().position(|b| b == j1);
                for (c2, j2) in blanket.iter().enumerate() {
                    let p2 = last_blocks.iter().position(|b| b == j2);
                    let block = match (p1, p2) {
                        (Some(p1), Some(p2)) => last.view((lo[p1], lo[p2]), (6, 6)).clone_owned(),
                        _ if c1 == c2 => f.marginal[j1 - 1].clone().unwrap_or_else(|| {
                            f.info.diag(*j1).clone().try_inverse().expect("SPD")
                        }),
                        _ => DMatrix::zeros(6, 6),
                    };
                    s_dd.view_mut((o[c1], o[c2]), (6, 6)).copy_from(&block);
                }
            }
            let sigma0 = full
                .view((0, 0), (n, n))
                .clone_owned()
                .try_inverse()
                .expect("SPD");
            let g = &sigma0 * full.view((0, n), (n, m));
            let want = &sigma0 + &g * s_dd * g.transpose();
            let got = f.local_joint(&blocks).expect("SPD");
            let err = (&got - &want).norm() / want.norm();
            assert!(err < 1e-9, "relative error {err:e}");
        }
    }

    /// Factorisations that fail are counted by the filter and reported through
    /// [`Backend::solver_failures`], never silent: an Ω made indefinite in one landmark block
    /// fails the exact mean recovery and the map request (whole state), and the local marginals
    /// of a request that includes that landmark; the robot's own local marginal, which does not
    /// include it, still succeeds.
    #[test]
    fn failed_factorisations_are_counted_by_the_filter() {
        let mut f = shaped_filter();
        assert!(f.recover_exact().is_some());
        let _ = f.pose_covariance();
        assert_eq!(f.solver_failures(), 0);
        // Landmark 100 (block 101) is passive (not linked to the robot).
        assert!(f.info.link(ROBOT, 101).is_none());
        f.info.add(101, 101, &(DMatrix::identity(6, 6) * -1e12));
        assert!(f.recover_exact().is_none());
        assert_eq!(f.solver_failures(), 1, "mean recovery");
        let _ = f.landmarks();
        assert_eq!(f.solver_failures(), 2, "map request");
        let _ = f.joint_marginals(&[MapKey(100)]);
        assert_eq!(
            f.solver_failures(),
            3,
            "local joint marginals with the bad block"
        );
        let cov = f.pose_covariance();
        assert!(cov.iter().all(|v| v.is_finite()));
        assert_eq!(f.solver_failures(), 3, "the robot's blanket is fine");
    }

    /// The former silent fallbacks: a blanket landmark whose Ω_jj is not positive definite (it
    /// had given Σ_jj = 0 unseen) is counted; a fused landmark whose marginal cannot take its
    /// term (it had become `None`, read later as the conditional Ω_jj⁻¹) has its marginal
    /// computed afresh, and counted in the stats.
    #[test]
    fn blanket_and_fusion_fallbacks_are_counted() {
        let mut f = shaped_filter();
        let _ = f.pose_covariance();
        assert_eq!(f.solver_failures(), 0);
        let mut inside = vec![ROBOT];
        inside.extend(f.active());
        let blanket = inside
            .iter()
            .flat_map(|&b| f.info.neighbours(b).collect::<Vec<_>>())
            .find(|j| !inside.contains(j))
            .expect("a blanket block");
        f.marginal[blanket - 1] = None;
        f.info
            .add(blanket, blanket, &(DMatrix::identity(6, 6) * -1e12));
        let _ = f.pose_covariance();
        assert_eq!(f.solver_failures(), 1, "blanket block without a covariance");

        let mut f = shaped_filter();
        let key = MapKey(7);
        let b = f.block_of(key).expect("landmark 7");
        let before = DMatrix::identity(6, 6) * 0.01;
        f.marginal[b - 1] = Some(before.clone());
        f.fuse_positions(&[PositionFusion {
            key,
            position: nalgebra::Vector3::zeros(),
            // Takes back more than the marginal holds (Σ⁻¹ + Λ is indefinite), less than Ω has.
            information: nalgebra::Matrix3::identity() * -150.0,
        }]);
        assert_eq!(f.stats.marginals_recomputed, 1, "fusion marginal");
        // Computed afresh from Ω (which still holds its prior's information), not kept.
        let after = f.marginal[b - 1].as_ref();
        assert!(after.is_some_and(|m| m != &before && m.clone().cholesky().is_some()));
    }

    /// A relaxation solve with ξ = 0 over its blocks reads no block and moves no mean (the
    /// solution is zero); with ξ ≠ 0 on one of them it factorises and moves.
    #[test]
    fn a_zero_right_hand_side_is_not_solved() {
        let mut f = shaped_filter();
        assert!(f.recover_exact().is_some());
        let blocks: Vec<usize> = (0..12).collect();
        let (touched, mean) = (f.info.blocks_touched(), *f.landmarks.mean(3));
        assert!(f.solve_over(&blocks));
        assert_eq!(f.info.blocks_touched(), touched);
        assert_eq!(*f.landmarks.mean(3), mean);
        f.info.xi[4][0] = 1e-3;
        assert!(f.solve_over(&blocks));
        assert!(f.info.blocks_touched() > touched);
        assert_ne!(*f.landmarks.mean(3), mean);
        assert!(f.info.xi[4].iter().all(|&v| v == 0.0));
    }

    #[test]
    fn sparsification_cuts_the_link_and_keeps_the_map_marginal() {
        let dims = [ROBOT_DIM, 6, 6, 6, 6];
        let info = random_info(&dims, 3);
        let nav = at_rest();
        let mut f = Seif::new(
            SeifConfig::default(),
            nav,
            &DMatrix::identity(ROBOT_DIM, ROBOT_DIM),
        );
        f.info = info.clone();
        // m+ = {1, 2}, m0 = {3}, m− = {4}.
        f.sparsify(&[3], &[1, 2]);
        assert!(f.info.link(0, 3).is_none(), "robot no longer linked to m0");
        assert!(f.info.link(0, 1).is_some());
        let all: Vec<usize> = (0..5).collect();
        let map: Vec<usize> = (ROBOT_DIM..ROBOT_DIM + 24).collect();
        let cov = |i: &BlockInfo| i.dense(&all).try_inverse().unwrap();
        let (before, after) = (cov(&info), cov(&f.info));
        let sub = |m: &DMatrix<f64>| DMatrix::from_fn(24, 24, |a, b| m[(map[a], map[b])]);
        let d = (sub(&before) - sub(&after)).norm() / sub(&before).norm();
        assert!(d < 1e-9, "map marginal changed by {d}");
    }
}
