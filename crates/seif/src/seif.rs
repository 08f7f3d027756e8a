//! The sparse extended information filter (docs/seif.md): SEIF sparsification (Thrun et al.
//! 2004) or ESEIF marginalise-and-relocalise (Walter, Eustice & Leonard 2007), mean recovery by
//! block relaxation over the active set, exact solves on demand.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{DMatrix, DVector, Matrix6};
use nekton_geom::{Pose, so3};

use crate::backend::{
    Backend, JointMarginals, MeasurementNoise, NEW_LANDMARK_INFO, PositionFusion, TagObservation,
};
use crate::ekf::POSE_IDX;
use crate::imu::Motion;
use crate::info::BlockInfo;
use crate::measure::{CameraRig, linearise_depth, tag_pose_from_observation};
use crate::solve::{self, SolveCache};
use crate::state::{LANDMARK_DIM, NavState, ROBOT_DIM, retract_landmark};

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
    /// Block Gauss–Seidel sweeps over the robot, the active landmarks and a rotating window of
    /// others (constant time).
    Relaxation {
        /// Sweeps per frame.
        sweeps: usize,
        /// Extra (passive) landmarks refreshed per frame, round robin.
        extra: usize,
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
    /// frames later; cutting its link at once throws away the correlation that re-observation
    /// uses. Measured on two-auvs (mean ATE over 3 seeds, auv0): SEIF/EKF 1.52 at 0, 1.21 at
    /// 10, 0.90 at 20; SEIF's ANEES on tiny (20 seeds): 17.4 at 0, 8.8 at 10, 7.0 at 20 (bound
    /// 7.6). Re-measured at db4234f.
    pub out_of_view_frames: u64,
}

impl Default for SeifConfig {
    fn default() -> Self {
        Self {
            sparsification: Sparsification::Seif,
            max_active: 10,
            recovery: Recovery::Relaxation {
                sweeps: 2,
                extra: 10,
            },
            eseif_inflation: 2.0,
            out_of_view_frames: 10,
        }
    }
}

/// The filter. Block 0 of Ω is the robot.
#[derive(Debug, Clone)]
pub struct Seif {
    config: SeifConfig,
    nav: NavState,
    landmarks: Vec<Pose>,
    keys: Vec<u32>,
    sizes: Vec<f64>,
    block: BTreeMap<u32, usize>,
    info: BlockInfo,
    last_seen: Vec<u64>,
    frame: u64,
    round_robin: usize,
    /// Blocks most recently unlinked from the robot, newest first (at most `extra` kept): they
    /// carry most of the pending ξ after sparsification.
    recently_passive: std::collections::VecDeque<usize>,
    cache: SolveCache,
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
}

const ROBOT: usize = 0;

impl Seif {
    /// A filter at `nav` with robot covariance `p0`.
    pub fn new(config: SeifConfig, nav: NavState, p0: &DMatrix<f64>) -> Self {
        let mut info = BlockInfo::default();
        let omega0 = p0
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::identity(ROBOT_DIM, ROBOT_DIM));
        info.push(omega0);
        Self {
            config,
            nav,
            landmarks: Vec::new(),
            keys: Vec::new(),
            sizes: Vec::new(),
            block: BTreeMap::new(),
            info,
            last_seen: Vec::new(),
            frame: 0,
            round_robin: 0,
            recently_passive: std::collections::VecDeque::new(),
            cache: SolveCache::default(),
            stats: SeifStats::default(),
        }
    }

    /// Adds landmarks with only their weak prior (benchmarks: a big map in one go).
    pub fn insert_prior_landmarks(&mut self, landmarks: &[(u32, Pose, f64)]) {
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

    fn add_landmark(&mut self, key: u32, pose: Pose, size_m: f64) -> usize {
        let b = self
            .info
            .push(DMatrix::from_diagonal(&DVector::from_row_slice(
                &NEW_LANDMARK_INFO,
            )));
        self.landmarks.push(pose);
        self.keys.push(key);
        self.sizes.push(size_m);
        self.last_seen.push(self.frame);
        self.block.insert(key, b);
        b
    }

    /// Retracts block `b` by δ.
    fn retract_block(&mut self, b: usize, d: &DVector<f64>) {
        if b == ROBOT {
            self.nav.retract(d.rows(0, ROBOT_DIM));
        } else {
            retract_landmark(&mut self.landmarks[b - 1], d.rows(0, LANDMARK_DIM));
        }
    }

    /// Applies δ to the means and keeps ξ relative to them: ξ ← ξ − Ω δ.
    fn apply_delta(&mut self, deltas: &[(usize, DVector<f64>)]) {
        for (b, d) in deltas {
            self.retract_block(*b, d);
        }
        for (b, d) in deltas {
            let own = self.info.diag(*b) * d;
            self.info.xi[*b] -= own;
            let nbrs: Vec<usize> = self.info.neighbours(*b).collect();
            for j in nbrs {
                if let Some(l) = self.info.link(j, *b) {
                    let c = l * d;
                    self.info.xi[j] -= c;
                }
            }
        }
    }

    /// Solves Ω_SS δ_S = ξ_S over the blocks S with the rest held at its mean, `sweeps` times
    /// (each solve is exact for S; repeating propagates through links to the rest).
    fn relax(&mut self, blocks: &[usize], sweeps: usize) {
        for _ in 0..sweeps {
            let dense = self.info.dense(blocks);
            let xi = self.info.dense_xi(blocks);
            let Some(chol) = dense.cholesky() else { return };
            let d = chol.solve(&xi);
            let o = self.info.offsets(blocks);
            let deltas: Vec<(usize, DVector<f64>)> = blocks
                .iter()
                .enumerate()
                .map(|(a, &b)| (b, d.rows(o[a], self.info.dim(b)).clone_owned()))
                .collect();
            self.apply_delta(&deltas);
        }
    }

    /// Exact mean recovery over the whole state.
    pub fn recover_exact(&mut self) {
        let blocks: Vec<usize> = (0..self.info.len()).collect();
        let xi: Vec<DMatrix<f64>> = self
            .info
            .xi
            .iter()
            .map(|v| DMatrix::from_column_slice(v.len(), 1, v.as_slice()))
            .collect();
        let Some(x) = solve::solve_counted(&self.info, &xi, None, &mut self.cache) else {
            return;
        };
        let deltas: Vec<(usize, DVector<f64>)> = blocks
            .iter()
            .map(|&b| (b, DVector::from_column_slice(x[b].as_slice())))
            .collect();
        for (b, d) in &deltas {
            self.retract_block(*b, d);
        }
        for v in &mut self.info.xi {
            v.fill(0.0);
        }
    }

    fn recover(&mut self) {
        match self.config.recovery {
            Recovery::Exact => self.recover_exact(),
            Recovery::Relaxation { sweeps, extra } => {
                let mut blocks = vec![ROBOT];
                blocks.extend(self.active());
                let n = self.landmarks.len();
                for &b in &self.recently_passive {
                    if !blocks.contains(&b) {
                        blocks.push(b);
                    }
                }
                for _ in 0..extra.min(n) {
                    self.round_robin = (self.round_robin + 1) % n;
                    let b = self.round_robin + 1;
                    if !blocks.contains(&b) {
                        blocks.push(b);
                    }
                }
                self.relax(&blocks, sweeps);
            }
        }
    }

    /// Remembers blocks that just became passive for the next mean recoveries.
    fn note_passive(&mut self, blocks: &[usize]) {
        let cap = match self.config.recovery {
            Recovery::Relaxation { extra, .. } => extra,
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
        let omega1 = marginalise(&omega0, &m0_idx);
        let omega2 = marginalise(&omega0, &x_m0_idx);
        let omega3 = marginalise(&omega0, &x_idx);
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

    /// ESEIF: the observation to relocalise from — the best-known landmark seen in this frame
    /// whose PnP-implied robot pose agrees with the current estimate (Mahalanobis distance
    /// under the PnP's and the robot's local pose covariance within χ²₆ 99.9%). A tag whose PnP
    /// is off (its tilt is poorly determined) would otherwise teleport the robot: relocalising
    /// replaces the robot's pose by that one observation. None: no relocalisation this frame
    /// (the active set stays over its bound until a consistent observation comes).
    fn relocalisation_source<'o>(
        &self,
        rig: &CameraRig,
        observations: &'o [TagObservation],
    ) -> Option<(usize, &'o TagObservation)> {
        let mut candidates: Vec<(usize, &TagObservation)> = observations
            .iter()
            .filter_map(|o| self.block.get(&o.key).map(|&b| (b, o)))
            .collect();
        // Best-known first (stable: ties keep the frame's order).
        candidates.sort_by(|a, b| {
            self.info
                .diag(b.0)
                .trace()
                .total_cmp(&self.info.diag(a.0).trace())
        });
        let mut blocks = vec![ROBOT];
        blocks.extend(self.active());
        let local = self.info.dense(&blocks).cholesky()?.inverse();
        let sigma = Matrix6::from_fn(|i, j| local[(POSE_IDX[i], POSE_IDX[j])]);
        let current = self.nav.pose();
        candidates.into_iter().find(|&(lb, o)| {
            let f = relocalisation_factor(rig, &self.landmarks[lb - 1], o);
            let e = pose_error(&f.pose, &current);
            let r = f.jz * o.camera_from_tag_cov * f.jz.transpose() + sigma;
            r.try_inverse()
                .is_some_and(|w| (e.transpose() * w * e)[(0, 0)] <= RELOCALISATION_GATE)
        })
    }

    /// ESEIF: marginalises the robot, then relocalises it from observation `beta` of landmark
    /// block `lb` (its information was not applied).
    fn relocalise(&mut self, rig: &CameraRig, lb: usize, beta: &TagObservation) {
        let active = self.active();
        let mut b = vec![ROBOT];
        b.extend(&active);
        let dense = self.info.dense(&b);
        // Covariance of the robot from its neighbourhood (robot + active landmarks, the rest
        // held fixed): constant time, unlike the global marginal.
        let Some(local) = dense.clone().cholesky() else {
            return;
        };
        let cov = local
            .inverse()
            .view((0, 0), (ROBOT_DIM, ROBOT_DIM))
            .clone_owned();
        // Marginalise the robot over (x, active).
        let xi = self.info.dense_xi(&b);
        let x_idx: Vec<usize> = (0..ROBOT_DIM).collect();
        let (m, v) = marginalise_with_xi(&dense, &xi, &x_idx);
        self.info.set_dense(&b, &m);
        self.info.set_dense_xi(&b, &v);
        for &l in &active {
            self.info.unlink(ROBOT, l);
        }
        self.note_passive(&active);
        // New pose from the landmark and the PnP pose.
        let RelocalisationFactor { pose, jl, jz } =
            relocalisation_factor(rig, &self.landmarks[lb - 1], beta);
        let r = jz * beta.camera_from_tag_cov * jz.transpose();
        let w = r.try_inverse().unwrap_or_else(Matrix6::identity);
        // Robot info: pose rows from the factor, [v, bg, ba] from the inflated marginal.
        let mut omega_x = DMatrix::zeros(ROBOT_DIM, ROBOT_DIM);
        for i in 0..6 {
            for j in 0..6 {
                omega_x[(POSE_IDX[i], POSE_IDX[j])] = w[(i, j)];
            }
        }
        // The old state's local marginal, inflated, is kept as a prior on the whole new state
        // (pose included): one tag's PnP constrains the pose poorly along the tilt–translation
        // ambiguity, and without the prior the pose would jump to it.
        let old = self.nav.pose();
        let mut prior_xi = DVector::zeros(ROBOT_DIM);
        let sub = &cov * self.config.eseif_inflation;
        if let Some(inv) = sub.try_inverse() {
            omega_x += &inv;
            let e = pose_error(&old, &pose);
            let mut d = DVector::zeros(ROBOT_DIM);
            for (k, &i) in POSE_IDX.iter().enumerate() {
                d[i] = e[k];
            }
            prior_xi = inv * d;
        }
        let mut link = DMatrix::zeros(ROBOT_DIM, LANDMARK_DIM);
        let wjl = -(w * jl);
        for i in 0..6 {
            for j in 0..6 {
                link[(POSE_IDX[i], j)] = wjl[(i, j)];
            }
        }
        let ll = jl.transpose() * w * jl;
        self.info.set_dense(&[ROBOT], &omega_x);
        self.info.xi[ROBOT].copy_from(&prior_xi);
        self.info.add(ROBOT, lb, &link);
        self.info
            .add(lb, lb, &DMatrix::from_column_slice(6, 6, ll.as_slice()));
        self.nav.p = pose.translation;
        self.nav.q = pose.rotation;
        self.stats.relocalisations += 1;
    }

    fn apply_tag(&mut self, rig: &CameraRig, o: &TagObservation, noise: &MeasurementNoise) {
        let lb = match self.block.get(&o.key) {
            Some(&b) => b,
            None => {
                let pose = tag_pose_from_observation(rig, &self.nav, &o.camera_from_tag);
                self.add_landmark(o.key, pose, o.size_m)
            }
        };
        self.last_seen[lb - 1] = self.frame;
        let Some(lin) = rig.linearise_tag(&self.nav, &self.landmarks[lb - 1], o.size_m, &o.corners)
        else {
            return;
        };
        let w = 1.0 / noise.corner_px.powi(2);
        let hx = DMatrix::from_column_slice(8, ROBOT_DIM, lin.h_robot.as_slice());
        let hl = DMatrix::from_column_slice(8, LANDMARK_DIM, lin.h_landmark.as_slice());
        let r = DVector::from_column_slice(lin.residual.as_slice());
        self.info.add(ROBOT, ROBOT, &(hx.transpose() * &hx * w));
        self.info.add(lb, lb, &(hl.transpose() * &hl * w));
        self.info.add(ROBOT, lb, &(hx.transpose() * &hl * w));
        self.info.xi[ROBOT] += hx.transpose() * &r * w;
        self.info.xi[lb] += hl.transpose() * &r * w;
    }
}

/// χ²₆ at 99.9%: the gate of a relocalisation source.
const RELOCALISATION_GATE: f64 = 22.46;

/// The robot pose one tag observation implies, with its Jacobians with respect to the
/// landmark `[δt, δφ]` and the PnP pose (right perturbations), in the `[δp, δθ]` of
/// [`pose_error`].
struct RelocalisationFactor {
    pose: Pose,
    jl: Matrix6<f64>,
    jz: Matrix6<f64>,
}

/// `[p − p₀; log(R₀ᵀ R)]` of `p` against `p0`.
fn pose_error(p: &Pose, p0: &Pose) -> nalgebra::Vector6<f64> {
    let mut e = nalgebra::Vector6::zeros();
    e.fixed_rows_mut::<3>(0)
        .copy_from(&(p.translation - p0.translation));
    e.fixed_rows_mut::<3>(3)
        .copy_from(&so3::log(&(p0.rotation.inverse() * p.rotation)));
    e
}

fn relocalisation_factor(
    rig: &CameraRig,
    lm: &Pose,
    beta: &TagObservation,
) -> RelocalisationFactor {
    let reloc = |l: &Pose, z: &Pose| *l * z.inverse() * rig.body_from_camera.inverse();
    let pose = reloc(lm, &beta.camera_from_tag);
    let err = |p: &Pose| pose_error(p, &pose);
    let h = 1e-6;
    let mut jl = Matrix6::zeros();
    let mut jz = Matrix6::zeros();
    for k in 0..6 {
        let mut d = DVector::zeros(6);
        d[k] = h;
        let (mut lp, mut lmn) = (*lm, *lm);
        retract_landmark(&mut lp, d.as_view());
        d[k] = -h;
        retract_landmark(&mut lmn, d.as_view());
        jl.set_column(
            k,
            &((err(&reloc(&lp, &beta.camera_from_tag)) - err(&reloc(&lmn, &beta.camera_from_tag)))
                / (2.0 * h)),
        );
        let mut e = nalgebra::Vector6::zeros();
        e[k] = h;
        let zp = beta.camera_from_tag.retract(&e);
        let zm = beta.camera_from_tag.retract(&(-e));
        jz.set_column(
            k,
            &((err(&reloc(lm, &zp)) - err(&reloc(lm, &zm))) / (2.0 * h)),
        );
    }
    RelocalisationFactor { pose, jl, jz }
}

/// Marginalises the indices `out` of a dense information matrix (Schur complement), leaving
/// zeros in their rows and columns.
fn marginalise(m: &DMatrix<f64>, out: &[usize]) -> DMatrix<f64> {
    marginalise_with_xi(m, &DVector::zeros(m.nrows()), out).0
}

fn marginalise_with_xi(
    m: &DMatrix<f64>,
    xi: &DVector<f64>,
    out: &[usize],
) -> (DMatrix<f64>, DVector<f64>) {
    let n = m.nrows();
    let keep: Vec<usize> = (0..n).filter(|i| !out.contains(i)).collect();
    let moo = DMatrix::from_fn(out.len(), out.len(), |i, j| m[(out[i], out[j])]);
    let mko = DMatrix::from_fn(keep.len(), out.len(), |i, j| m[(keep[i], out[j])]);
    let xo = DVector::from_fn(out.len(), |i, _| xi[out[i]]);
    let Some(chol) = moo.cholesky() else {
        return (m.clone(), xi.clone());
    };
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
    (res, rxi)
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
        let Some(chol) = oxx.cholesky() else { return };
        let sigma_c = chol.inverse();
        let phi = DMatrix::from_column_slice(nx, nx, motion.phi.as_slice());
        let q = DMatrix::from_column_slice(nx, nx, motion.q.as_slice());
        let xi_x = xi.rows(0, nx).clone_owned();
        let xi_a = xi.rows(nx, na).clone_owned();
        let b_vec = &phi * &sigma_c * &xi_x;
        let l = -(&phi * &sigma_c * &oxa);
        let p_new = &phi * &sigma_c * phi.transpose() + q;
        let Some(w) = p_new.cholesky().map(|c| c.inverse()) else {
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
        let mut reserved: Option<(usize, &TagObservation)> = None;
        if self.config.sparsification == Sparsification::Eseif {
            let active: BTreeSet<usize> = self.active().into_iter().collect();
            let mut touched = active;
            for o in observations {
                touched.insert(
                    self.block
                        .get(&o.key)
                        .copied()
                        .unwrap_or(usize::MAX - o.key as usize),
                );
            }
            if touched.len() > self.config.max_active {
                reserved = self.relocalisation_source(rig, observations);
            }
        }
        for o in observations {
            if reserved.is_some_and(|(_, r)| std::ptr::eq(r, o)) {
                continue;
            }
            self.apply_tag(rig, o, noise);
        }
        if let Some((lb, beta)) = reserved {
            self.recover();
            self.relocalise(rig, lb, beta);
            self.last_seen[lb - 1] = self.frame;
        }
        if self.config.sparsification == Sparsification::Seif {
            self.recover();
            let mut active = self.active();
            // Most recently seen first; ties by block index (deterministic).
            active.sort_by_key(|&b| (std::cmp::Reverse(self.last_seen[b - 1]), b));
            let (mut keep, mut drop) = (Vec::new(), Vec::new());
            for b in active {
                // A landmark has left the field of view when its predicted corners are no
                // longer all inside the image (a missed detection of a tag in view keeps it).
                let size = self.sizes[b - 1];
                let in_view = rig
                    .predict(&self.nav, &self.landmarks[b - 1], size)
                    .is_some_and(|c| c.iter().all(|p| rig.camera.in_image(p, 0.0)));
                let recent = self.frame - self.last_seen[b - 1] <= self.config.out_of_view_frames;
                if (in_view || recent) && keep.len() < self.config.max_active {
                    keep.push(b);
                } else {
                    drop.push(b);
                }
            }
            self.sparsify(&drop, &keep);
        }
        self.recover();
    }

    fn update_depth(&mut self, depth_m: f64, noise: &MeasurementNoise) {
        let (r, h) = linearise_depth(&self.nav, depth_m);
        let w = 1.0 / noise.depth_m.powi(2);
        let h = DMatrix::from_column_slice(1, ROBOT_DIM, h.as_slice());
        self.info.add(ROBOT, ROBOT, &(h.transpose() * &h * w));
        self.info.xi[ROBOT] += h.transpose() * r * w;
        match self.config.recovery {
            Recovery::Exact => self.recover_exact(),
            Recovery::Relaxation { sweeps, .. } => self.relax(&[ROBOT], sweeps),
        }
    }

    fn pose_covariance(&mut self) -> Matrix6<f64> {
        let cov = solve::marginal(&self.info, ROBOT, &mut self.cache);
        Matrix6::from_fn(|i, j| cov[(POSE_IDX[i], POSE_IDX[j])])
    }

    fn landmarks(&mut self) -> Vec<(u32, Pose, Matrix6<f64>)> {
        self.recover_exact();
        let covs = solve::all_marginals(&self.info, &mut self.cache);
        (0..self.landmarks.len())
            .map(|i| {
                let c = &covs[i + 1];
                (
                    self.keys[i],
                    self.landmarks[i],
                    Matrix6::from_fn(|a, b| c[(a, b)]),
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

    fn unconverged_solves(&self) -> u64 {
        self.cache.unconverged
    }

    fn landmark_mean(&self, key: u32) -> Option<Pose> {
        self.block.get(&key).map(|&b| self.landmarks[b - 1])
    }

    fn joint_marginals(&mut self, keys: &[u32]) -> JointMarginals {
        let blocks: Vec<usize> = keys
            .iter()
            .filter_map(|k| self.block.get(k).copied())
            .collect();
        // One solve with the robot's and each landmark's unit columns: Ω X = E.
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
        let Some(x) = solve::solve_counted(&self.info, &rhs, None, &mut self.cache) else {
            return JointMarginals {
                robot: DMatrix::identity(ROBOT_DIM, ROBOT_DIM) * 1e6,
                landmarks: Vec::new(),
            };
        };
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
        JointMarginals { robot, landmarks }
    }

    fn add_landmark_prior(&mut self, key: u32, pose: Pose, size_m: f64) {
        if !self.block.contains_key(&key) {
            self.add_landmark(key, pose, size_m);
        }
    }

    fn fuse_positions(&mut self, fusions: &[PositionFusion]) {
        // Additive in information form: Ω_ll += Hᵀ Λ H, ξ_l += Hᵀ Λ (z − μ_t) (ξ is kept
        // relative to the means), H = [I₃ 0].
        let mut any = false;
        for f in fusions {
            let Some(&b) = self.block.get(&f.key) else {
                continue;
            };
            let mut omega = DMatrix::zeros(LANDMARK_DIM, LANDMARK_DIM);
            omega
                .view_mut((0, 0), (3, 3))
                .copy_from(&DMatrix::from_column_slice(3, 3, f.information.as_slice()));
            self.info.add(b, b, &omega);
            let r = f.information * (f.position - self.landmarks[b - 1].translation);
            for k in 0..3 {
                self.info.xi[b][k] += r[k];
            }
            any = true;
        }
        if any {
            self.recover_exact();
        }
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

    /// Exact solves that stop short are counted by the filter and reported through
    /// [`Backend::unconverged_solves`], never silent: a SEIF over a 1 815-dimension Ω (conjugate
    /// gradients, not the dense solve) with the iteration cap at 3; mean recovery, the robot's
    /// marginal and the association's joint marginals each count once. At the real cap the same
    /// system converges and nothing is counted.
    #[test]
    fn unconverged_exact_solves_are_counted_by_the_filter() {
        let nav = at_rest();
        let make = |cache: SolveCache| {
            let mut f = Seif::new(
                SeifConfig::default(),
                nav,
                &DMatrix::identity(ROBOT_DIM, ROBOT_DIM),
            );
            f.info = solve::tests::seif_shaped(300, 10, 5);
            f.info.xi = solve::tests::random_rhs(&f.info, 1, 6)
                .into_iter()
                .map(|x| x.column(0).clone_owned())
                .collect();
            f.landmarks = vec![Pose::identity(); 300];
            f.cache = cache;
            f
        };
        let mut f = make(SolveCache::with_max_iter(3));
        assert!(f.info.total_dim() > solve::DENSE_MAX_DIM);
        assert_eq!(f.unconverged_solves(), 0);
        f.recover_exact();
        assert_eq!(f.unconverged_solves(), 1, "mean recovery");
        let _ = f.pose_covariance();
        assert_eq!(f.unconverged_solves(), 2, "robot marginal");
        let _ = f.joint_marginals(&[]);
        assert_eq!(f.unconverged_solves(), 3, "joint marginals");
        let mut f = make(SolveCache::default());
        f.recover_exact();
        let _ = f.pose_covariance();
        assert_eq!(
            f.unconverged_solves(),
            0,
            "at CG_MAX_ITER the system converges"
        );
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
