//! The dense EKF baseline: the same state, models and linearisation points as the SEIF, with a
//! full covariance. All measurements of a frame are stacked and applied at one linearisation
//! point, as the information filter does, so the two agree exactly without sparsification.
//!
//! The same filter holds several robots for the central reference (`nekton run --mode
//! central`): the state is `[x_0, …, x_{M−1}, l_0, l_1, …]`, every robot's 15-dimensional block
//! first, then the shared map. [`Backend`] acts on the robot chosen with [`Ekf::select`]; a
//! robot's motion and measurements touch only its block and the landmarks, so the order in
//! which robots are processed does not change the posterior. [`Ekf::relative_position`] couples
//! two robots (the formation factor, docs/merge.md).

use nalgebra::{DMatrix, DVector, Matrix6};
use nekton_geom::{MapKey, Pose};

use crate::backend::{
    Backend, JointMarginals, MeasurementNoise, NEW_LANDMARK_INFO, PositionFusion, TagObservation,
};
use crate::imu::Motion;
use crate::measure::{CameraRig, linearise_depth, tag_pose_from_observation};
use crate::registry::Registry;
use crate::state::{LANDMARK_DIM, NavState, ROBOT_DIM, idx, retract_landmark};

/// Dense extended Kalman filter.
#[derive(Debug, Clone)]
pub struct Ekf {
    /// Every robot's mean; `active` is the one [`Backend`] acts on.
    navs: Vec<NavState>,
    active: usize,
    /// Landmark index `i` is state slot `i`.
    landmarks: Registry,
    p: DMatrix<f64>,
    /// Updates not applied because a factorisation failed ([`Backend::solver_failures`]).
    failures: u64,
}

/// Rows of a stacked measurement: dense H over the whole state, residual, noise variances.
struct Stack {
    h: DMatrix<f64>,
    r: DVector<f64>,
    var: DVector<f64>,
}

impl Ekf {
    /// A filter at `nav` with robot covariance `p0` (15 × 15) and an empty map.
    pub fn new(nav: NavState, p0: &DMatrix<f64>) -> Self {
        Self::joint(&[(nav, p0.clone())])
    }

    /// One filter over several robots, each at its mean with its covariance (15 × 15, no
    /// cross-covariance between robots), and an empty map. Robot 0 is selected.
    ///
    /// # Panics
    /// When `robots` is empty or a covariance is not 15 × 15 (a caller's bug).
    pub fn joint(robots: &[(NavState, DMatrix<f64>)]) -> Self {
        assert!(!robots.is_empty(), "a filter needs a robot");
        let n = ROBOT_DIM * robots.len();
        let mut p = DMatrix::zeros(n, n);
        for (k, (_, p0)) in robots.iter().enumerate() {
            assert_eq!(p0.shape(), (ROBOT_DIM, ROBOT_DIM), "robot covariance");
            p.view_mut((ROBOT_DIM * k, ROBOT_DIM * k), (ROBOT_DIM, ROBOT_DIM))
                .copy_from(p0);
        }
        Self {
            navs: robots.iter().map(|r| r.0).collect(),
            active: 0,
            landmarks: Registry::default(),
            p,
            failures: 0,
        }
    }

    /// Number of robots in the state.
    pub fn robot_count(&self) -> usize {
        self.navs.len()
    }

    /// Makes robot `k` the one [`Backend`] acts on.
    ///
    /// # Panics
    /// When `k` is not a robot of the filter (a caller's bug).
    pub fn select(&mut self, k: usize) {
        assert!(k < self.navs.len(), "robot {k} of {}", self.navs.len());
        self.active = k;
    }

    /// Robot `k`'s mean.
    pub fn nav_of(&self, k: usize) -> Option<&NavState> {
        self.navs.get(k)
    }

    /// Offset of the active robot's block.
    fn robot_offset(&self) -> usize {
        ROBOT_DIM * self.active
    }

    /// Offset of landmark slot `s`.
    fn landmark_offset(&self, s: usize) -> usize {
        ROBOT_DIM * self.navs.len() + LANDMARK_DIM * s
    }

    fn dim(&self) -> usize {
        self.landmark_offset(self.landmarks.len())
    }

    /// The formation factor between robots `a` and `b`: the horizontal offset p_b − p_a is
    /// `offset` with information `information` (2 × 2, positive definite), applied as one EKF
    /// update. Nothing happens for an unknown robot or for `a == b`.
    pub fn relative_position(
        &mut self,
        a: usize,
        b: usize,
        offset: nalgebra::Vector2<f64>,
        information: &nalgebra::Matrix2<f64>,
    ) {
        if a == b || a >= self.navs.len() || b >= self.navs.len() {
            return;
        }
        // Whiten: with Λ = Lᵀ L (L upper), the rows L h have unit variance.
        let Some(chol) = information.cholesky() else {
            self.failures += 1;
            return;
        };
        let l = chol.l().transpose();
        let d = (self.navs[b].p - self.navs[a].p).xy();
        let r = l * (offset - d);
        let mut st = Stack {
            h: DMatrix::zeros(2, self.dim()),
            r: DVector::from_column_slice(r.as_slice()),
            var: DVector::from_element(2, 1.0),
        };
        for (robot, sign) in [(a, -1.0), (b, 1.0)] {
            let o = ROBOT_DIM * robot + idx::P;
            for i in 0..2 {
                for j in 0..2 {
                    st.h[(i, o + j)] = sign * l[(i, j)];
                }
            }
        }
        self.apply(&st);
    }

    fn add_landmark(&mut self, key: MapKey, pose: Pose, size_m: f64) -> usize {
        let n = self.dim();
        let mut p = DMatrix::zeros(n + LANDMARK_DIM, n + LANDMARK_DIM);
        p.view_mut((0, 0), (n, n)).copy_from(&self.p);
        for (i, info) in NEW_LANDMARK_INFO.iter().enumerate() {
            p[(n + i, n + i)] = 1.0 / info;
        }
        self.p = p;
        self.landmarks.add(key, pose, size_m)
    }

    fn apply(&mut self, st: &Stack) {
        if st.r.is_empty() {
            return;
        }
        let pht = &self.p * st.h.transpose();
        let mut s = &st.h * &pht;
        for i in 0..st.var.len() {
            s[(i, i)] += st.var[i];
        }
        let Some(chol) = s.cholesky() else {
            self.failures += 1;
            return;
        };
        let k = chol.solve(&pht.transpose()).transpose();
        let delta = &k * &st.r;
        self.p -= &k * pht.transpose();
        self.p = (&self.p + self.p.transpose()) * 0.5;
        self.retract(&delta);
    }

    fn retract(&mut self, delta: &DVector<f64>) {
        for (k, nav) in self.navs.iter_mut().enumerate() {
            nav.retract(delta.rows(ROBOT_DIM * k, ROBOT_DIM));
        }
        let base = ROBOT_DIM * self.navs.len();
        for (i, l) in self.landmarks.means_mut().iter_mut().enumerate() {
            retract_landmark(l, delta.rows(base + LANDMARK_DIM * i, LANDMARK_DIM));
        }
    }
}

/// Indices of the pose part `[δp, δθ]` in the robot error state.
pub(crate) const POSE_IDX: [usize; 6] = [
    idx::P,
    idx::P + 1,
    idx::P + 2,
    idx::TH,
    idx::TH + 1,
    idx::TH + 2,
];

impl Backend for Ekf {
    fn name(&self) -> &'static str {
        "ekf"
    }

    fn nav(&self) -> &NavState {
        &self.navs[self.active]
    }

    fn predict(&mut self, nav_next: NavState, motion: &Motion) {
        let n = self.dim();
        let o = self.robot_offset();
        let phi = DMatrix::from_column_slice(ROBOT_DIM, ROBOT_DIM, motion.phi.as_slice());
        let q = DMatrix::from_column_slice(ROBOT_DIM, ROBOT_DIM, motion.q.as_slice());
        let pxx = self.p.view((o, o), (ROBOT_DIM, ROBOT_DIM)).clone_owned();
        let new_xx = &phi * pxx * phi.transpose() + q;
        self.p
            .view_mut((o, o), (ROBOT_DIM, ROBOT_DIM))
            .copy_from(&new_xx);
        // Cross-covariances with everything else (other robots before, landmarks and later
        // robots after the block): P_xy ← Φ P_xy.
        for (start, len) in [(0, o), (o + ROBOT_DIM, n - o - ROBOT_DIM)] {
            if len == 0 {
                continue;
            }
            let pxy = self.p.view((o, start), (ROBOT_DIM, len)).clone_owned();
            let new_xy = &phi * pxy;
            self.p
                .view_mut((start, o), (len, ROBOT_DIM))
                .copy_from(&new_xy.transpose());
            self.p
                .view_mut((o, start), (ROBOT_DIM, len))
                .copy_from(&new_xy);
        }
        self.navs[self.active] = nav_next;
    }

    fn update_frame(
        &mut self,
        rig: &CameraRig,
        observations: &[TagObservation],
        noise: &MeasurementNoise,
    ) {
        let mut rows = Vec::new();
        for o in observations {
            let nav = self.navs[self.active];
            let s = match self.landmarks.index_of(o.key) {
                Some(s) => s,
                None => {
                    let pose = tag_pose_from_observation(rig, &nav, &o.camera_from_tag);
                    self.add_landmark(o.key, pose, o.size_m)
                }
            };
            if let Some(lin) = rig.linearise_tag(&nav, self.landmarks.mean(s), o.size_m, &o.corners)
            {
                rows.push((s, lin));
            }
        }
        let n = self.dim();
        let ro = self.robot_offset();
        let m = 8 * rows.len();
        let mut st = Stack {
            h: DMatrix::zeros(m, n),
            r: DVector::zeros(m),
            var: DVector::from_element(m, noise.corner_px.powi(2)),
        };
        for (k, (s, lin)) in rows.iter().enumerate() {
            st.h.view_mut((8 * k, ro), (8, ROBOT_DIM))
                .copy_from(&lin.h_robot);
            st.h.view_mut((8 * k, self.landmark_offset(*s)), (8, LANDMARK_DIM))
                .copy_from(&lin.h_landmark);
            st.r.rows_mut(8 * k, 8).copy_from(&lin.residual);
        }
        self.apply(&st);
    }

    fn update_depth(&mut self, depth_m: f64, noise: &MeasurementNoise) {
        let (r, h) = linearise_depth(&self.navs[self.active], depth_m);
        let mut st = Stack {
            h: DMatrix::zeros(1, self.dim()),
            r: DVector::from_element(1, r),
            var: DVector::from_element(1, noise.depth_m.powi(2)),
        };
        st.h.view_mut((0, self.robot_offset()), (1, ROBOT_DIM))
            .copy_from(&h);
        self.apply(&st);
    }

    fn pose_covariance(&mut self) -> Matrix6<f64> {
        let o = self.robot_offset();
        Matrix6::from_fn(|i, j| self.p[(o + POSE_IDX[i], o + POSE_IDX[j])])
    }

    fn landmarks(&mut self) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        (0..self.landmarks.len())
            .map(|s| {
                let o = self.landmark_offset(s);
                (
                    self.landmarks.key(s),
                    *self.landmarks.mean(s),
                    Matrix6::from_fn(|i, j| self.p[(o + i, o + j)]),
                )
            })
            .collect()
    }

    fn landmark_count(&self) -> usize {
        self.landmarks.len()
    }

    fn active_count(&self) -> usize {
        self.landmarks.len()
    }

    fn solver_failures(&self) -> u64 {
        self.failures
    }

    fn landmark_mean(&self, key: MapKey) -> Option<Pose> {
        self.landmarks
            .index_of(key)
            .map(|s| *self.landmarks.mean(s))
    }

    /// A scan of the map (the EKF's steps are O(map²) anyway).
    fn keys_in_box(&self, lo: nalgebra::Vector2<f64>, hi: nalgebra::Vector2<f64>) -> Vec<MapKey> {
        let mut keys: Vec<MapKey> = self
            .landmarks
            .keys()
            .iter()
            .zip(self.landmarks.means())
            .filter(|(_, l)| {
                let t = l.translation;
                t.x >= lo.x && t.x <= hi.x && t.y >= lo.y && t.y <= hi.y
            })
            .map(|(k, _)| *k)
            .collect();
        keys.sort_unstable();
        keys
    }

    fn landmark_z_range(&self) -> Option<(f64, f64)> {
        self.landmarks.means().iter().fold(None, |acc, l| {
            let z = l.translation.z;
            Some(acc.map_or((z, z), |(lo, hi): (f64, f64)| (lo.min(z), hi.max(z))))
        })
    }

    fn joint_marginals(&mut self, keys: &[MapKey]) -> JointMarginals {
        let ro = self.robot_offset();
        let robot = self.p.view((ro, ro), (ROBOT_DIM, ROBOT_DIM)).clone_owned();
        let landmarks = keys
            .iter()
            .filter_map(|&k| self.landmarks.index_of(k))
            .map(|s| {
                let o = self.landmark_offset(s);
                (
                    Matrix6::from_fn(|i, j| self.p[(o + i, o + j)]),
                    self.p
                        .view((ro, o), (ROBOT_DIM, LANDMARK_DIM))
                        .clone_owned(),
                )
            })
            .collect();
        JointMarginals { robot, landmarks }
    }

    fn add_landmark_prior(&mut self, key: MapKey, pose: Pose, size_m: f64) {
        if !self.landmarks.contains(key) {
            self.add_landmark(key, pose, size_m);
        }
    }

    fn fuse_positions(&mut self, fusions: &[PositionFusion]) {
        // Information form Ω' = Ω + Hᵀ Λ H with H selecting the landmark position, in
        // covariance form without inverting Λ (it may be indefinite):
        // P' = P − P Hᵀ Λ (I + H P Hᵀ Λ)⁻¹ H P, μ' = μ + P' Hᵀ Λ (z − H μ).
        for f in fusions {
            let Some(s) = self.landmarks.index_of(f.key) else {
                continue;
            };
            let o = self.landmark_offset(s);
            let lambda = DMatrix::from_column_slice(3, 3, f.information.as_slice());
            let pht = self.p.columns(o, 3).clone_owned();
            let hpht = pht.rows(o, 3).clone_owned();
            let m = DMatrix::identity(3, 3) + &hpht * &lambda;
            let Some(m_inv) = m.try_inverse() else {
                self.failures += 1;
                continue;
            };
            let gain = &pht * &lambda * m_inv;
            let r = f.position - self.landmarks.mean(s).translation;
            let r = DVector::from_column_slice(r.as_slice());
            let delta = &gain * &r;
            self.p -= &gain * pht.transpose();
            self.p = (&self.p + self.p.transpose()) * 0.5;
            self.retract(&delta);
        }
    }
}

impl Ekf {
    /// Adds landmarks with only their weak prior (benchmarks: a big map in one go).
    pub fn insert_prior_landmarks(&mut self, landmarks: &[(MapKey, Pose, f64)]) {
        let n = self.dim();
        let m = n + LANDMARK_DIM * landmarks.len();
        let mut p = DMatrix::zeros(m, m);
        p.view_mut((0, 0), (n, n)).copy_from(&self.p);
        for i in n..m {
            p[(i, i)] = 1.0 / NEW_LANDMARK_INFO[(i - n) % LANDMARK_DIM];
        }
        self.p = p;
        for &(key, pose, size_m) in landmarks {
            self.landmarks.add(key, pose, size_m);
        }
    }

    /// The full covariance (tests compare it with the SEIF's).
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }
}
