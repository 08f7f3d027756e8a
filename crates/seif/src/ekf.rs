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

use faer::MatRef;
use nalgebra::{DMatrix, DVector, Matrix6};
use nekton_geom::{MapKey, Pose};

use crate::backend::{
    Backend, JointMarginals, MeasurementNoise, NEW_LANDMARK_INFO, PositionFusion, TagObservation,
};
use crate::dense::sub_lower_product;
use crate::imu::Motion;
use crate::measure::{CameraRig, linearise_depth};
use crate::model::{LandmarkMeasurement, TagCorners};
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
    /// The covariance is `p − U Uᵀ` over `p`'s top-left n × n block (n: the state's
    /// dimension), of which only the lower triangle is kept (the upper one is never read);
    /// `p` keeps room for more landmarks, zero outside the block, so that a new landmark does
    /// not copy it. U, `u`'s first `k` columns (n rows), holds the Kalman updates' factors W
    /// (P ← P − W Wᵀ) not yet subtracted from `p`: the updates since the last frame (a depth
    /// reading, the frame's tags) are subtracted in one pass over the triangle at the end of
    /// the frame ([`Ekf::flush`]), so each frame's time holds its own work.
    p: DMatrix<f64>,
    u: DMatrix<f64>,
    k: usize,
    /// Passes over `p` ([`Ekf::flush`]s that subtracted something) and reallocations of it:
    /// the costs a test pins without a clock.
    passes: u64,
    growths: u64,
    /// Updates not applied because a factorisation failed ([`Backend::solver_failures`]).
    failures: u64,
}

/// Columns [`Ekf`] has room for in its deferred updates before it grows them (a frame's tags
/// take 8 each, a depth reading 1).
const DEFERRED_COLUMNS: usize = 64;

/// Rows of a stacked measurement: H over the few ranges of the state it touches (zero
/// elsewhere), residual, noise variances.
struct Stack {
    /// (state offset, width, first column in `h`) of each range, disjoint.
    ranges: Vec<(usize, usize, usize)>,
    /// H's columns over the ranges, one after the other: rows × Σ widths.
    h: DMatrix<f64>,
    r: DVector<f64>,
    var: DVector<f64>,
}

impl Stack {
    /// `rows` zero rows over the ranges (offset, width) of the state, each noise variance
    /// `var`.
    fn zeros(ranges: &[(usize, usize)], rows: usize, var: f64) -> Self {
        let mut at = 0;
        let ranges: Vec<(usize, usize, usize)> = ranges
            .iter()
            .map(|&(o, w)| {
                at += w;
                (o, w, at - w)
            })
            .collect();
        Self {
            ranges,
            h: DMatrix::zeros(rows, at),
            r: DVector::zeros(rows),
            var: DVector::from_element(rows, var),
        }
    }

    /// H's column in `h` of the state's offset `o` (which a range holds).
    fn column(&self, o: usize) -> usize {
        self.ranges
            .iter()
            .find(|&&(ro, w, _)| o >= ro && o < ro + w)
            .map(|&(ro, _, c)| c + o - ro)
            .expect("the offset lies in one of the stack's ranges")
    }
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
            u: DMatrix::zeros(n, DEFERRED_COLUMNS),
            k: 0,
            passes: 0,
            growths: 0,
            p,
            failures: 0,
        }
    }

    /// Passes over the n × n covariance so far (one per frame: a frame's updates are
    /// subtracted together).
    pub fn passes(&self) -> u64 {
        self.passes
    }

    /// Times the covariance's storage was reallocated so far (O(log n) as the map grows).
    pub fn growths(&self) -> u64 {
        self.growths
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
        let mut ends = [ROBOT_DIM * a + idx::P, ROBOT_DIM * b + idx::P];
        ends.sort_unstable();
        let mut st = Stack::zeros(&[(ends[0], 2), (ends[1], 2)], 2, 1.0);
        st.r.copy_from_slice(r.as_slice());
        for (robot, sign) in [(a, -1.0), (b, 1.0)] {
            let c = st.column(ROBOT_DIM * robot + idx::P);
            for i in 0..2 {
                for j in 0..2 {
                    st.h[(i, c + j)] = sign * l[(i, j)];
                }
            }
        }
        self.apply(&st);
        self.flush();
    }

    /// Robot `a`'s reading `m` of robot `b` (a relative measurement, Dong & Luo's coupling
    /// between robots): `m` is linearised with robot `a` as the reader and robot `b`'s position
    /// as the landmark, and its landmark position columns act on `b`'s δp (a landmark's δt and
    /// a robot's δp are both additive positions in M). One EKF update of both robots and
    /// everything correlated with them. Returns whether it was applied (not for an unknown
    /// robot, `a == b`, or a reading that cannot be linearised). With a `gate`, a reading
    /// whose innovation's squared Mahalanobis distance exceeds it is not applied.
    pub fn robot_reading(
        &mut self,
        a: usize,
        b: usize,
        m: &dyn LandmarkMeasurement,
        gate: Option<f64>,
    ) -> RobotReading {
        if a == b || a >= self.navs.len() || b >= self.navs.len() {
            return RobotReading::NotApplicable;
        }
        let other = Pose::new(self.navs[b].q, self.navs[b].p);
        let Some(lin) = m.linearise(&self.navs[a], &other) else {
            return RobotReading::NotApplicable;
        };
        let rows = lin.residual.len();
        let (oa, ob) = (ROBOT_DIM * a, ROBOT_DIM * b + idx::P);
        let mut ranges = [(oa, ROBOT_DIM), (ob, 3)];
        ranges.sort_unstable();
        let mut st = Stack::zeros(&ranges, rows, lin.sigma.powi(2));
        let ca = st.column(oa);
        st.h.view_mut((0, ca), (rows, ROBOT_DIM))
            .copy_from(&lin.h_robot);
        let cb = st.column(ob);
        st.h.view_mut((0, cb), (rows, 3))
            .copy_from(&lin.h_landmark.columns(0, 3));
        st.r.copy_from(&lin.residual);
        let d2 = self.apply_gated(&st, gate);
        self.flush();
        match (gate, d2) {
            (None, _) => RobotReading::Applied(0.0),
            (Some(g), Some(d2)) if d2 <= g => RobotReading::Applied(d2),
            (Some(_), Some(d2)) => RobotReading::Gated(d2),
            (Some(_), None) => RobotReading::NotApplicable,
        }
    }

    /// Subtracts the deferred updates from `p`'s lower triangle (P ← P − U Uᵀ).
    fn flush(&mut self) {
        if self.k > 0 {
            let n = self.u.nrows();
            let u = MatRef::from_column_major_slice(&self.u.as_slice()[..n * self.k], n, self.k);
            sub_lower_product(&mut self.p, u, u);
            self.k = 0;
            self.passes += 1;
        }
    }

    /// Entry (i, j) of `p` from its lower triangle.
    fn sym(&self, i: usize, j: usize) -> f64 {
        self.p[(i.max(j), i.min(j))]
    }

    /// Room for `extra` more state dimensions, zero: `p` grows by a quarter at least when it
    /// must (a growing map copies it O(log n) times, not once per landmark), `u` gains zero
    /// rows (the new dimensions are uncorrelated).
    fn reserve(&mut self, extra: usize) {
        let n = self.dim();
        let need = n + extra;
        let cap = self.p.nrows();
        if need > cap {
            let cap = need.max(cap + cap / 4);
            let mut p = DMatrix::zeros(cap, cap);
            p.view_mut((0, 0), (n, n))
                .copy_from(&self.p.view((0, 0), (n, n)));
            self.p = p;
            self.growths += 1;
        }
        let mut u = DMatrix::zeros(need, self.u.ncols());
        u.view_mut((0, 0), (n, self.k))
            .copy_from(&self.u.columns(0, self.k));
        self.u = u;
    }

    /// The covariance's block at (`r`, `c`), `h` × `w`: `p`'s (from its lower triangle) less
    /// the deferred updates'.
    fn block(&self, r: usize, c: usize, h: usize, w: usize) -> DMatrix<f64> {
        let mut b = DMatrix::from_fn(h, w, |i, j| self.sym(r + i, c + j));
        let u = self.u.columns(0, self.k);
        b.gemm(-1.0, &u.rows(r, h), &u.rows(c, w).transpose(), 1.0);
        b
    }

    /// A 6 × 6 diagonal block of the covariance at `o`.
    fn block6(&self, o: usize) -> Matrix6<f64> {
        let b = self.block(o, o, LANDMARK_DIM, LANDMARK_DIM);
        Matrix6::from_column_slice(b.as_slice())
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
        let n = self.dim();
        self.reserve(LANDMARK_DIM);
        for (i, info) in info.iter().enumerate() {
            self.p[(n + i, n + i)] = 1.0 / info;
        }
        self.landmarks.add(key, pose, size_m)
    }

    /// `p`'s columns `o..o + w` (n × w, the deferred updates not subtracted) from its lower
    /// triangle: the rows above the range are `p`'s rows `o..o + w` transposed, the diagonal
    /// block is mirrored.
    fn columns(&self, o: usize, w: usize) -> DMatrix<f64> {
        let n = self.dim();
        let mut out = DMatrix::zeros(n, w);
        out.rows_mut(0, o)
            .copy_from(&self.p.view((o, 0), (w, o)).transpose());
        for j in 0..w {
            for i in 0..w {
                out[(o + i, j)] = self.sym(o + i, o + j);
            }
        }
        let below = n - o - w;
        out.rows_mut(o + w, below)
            .copy_from(&self.p.view((o + w, o), (below, w)));
        out
    }

    /// The Kalman update by the stack: with P Hᵀ over H's ranges only (`p`'s columns less the
    /// deferred updates' U (Uᵀ Hᵀ)), S = H P Hᵀ + R = C Cᵀ and W = P Hᵀ C⁻ᵀ, δ = W C⁻¹ r and
    /// P ← P − W Wᵀ, deferred: W joins U, subtracted at the end of the frame. O(n² m / 2) for
    /// m rows in all (the flush), and O(n (k + m) m) here for k deferred columns; forming
    /// P Hᵀ with a dense H was another O(n² m), and a pass over the whole of `p` per update
    /// (the depth reading's, with one row) was bound by memory.
    fn apply(&mut self, st: &Stack) {
        let _ = self.apply_gated(st, None);
    }

    /// [`Ekf::apply`], refused when `gate` is given and the innovation's squared Mahalanobis
    /// distance `rᵀ S⁻¹ r` exceeds it; returns that distance when a gate was given (None when
    /// not, or when S was not positive definite: counted as a failure).
    fn apply_gated(&mut self, st: &Stack, gate: Option<f64>) -> Option<f64> {
        if st.r.is_empty() {
            return None;
        }
        let n = self.dim();
        let m = st.r.len();
        let mut pht = DMatrix::zeros(n, m);
        for &(o, w, c) in &st.ranges {
            pht.gemm(
                1.0,
                &self.columns(o, w),
                &st.h.columns(c, w).transpose(),
                1.0,
            );
        }
        let k = self.k;
        if k > 0 {
            let u = self.u.columns(0, k);
            let mut uth = DMatrix::zeros(k, m);
            for &(o, w, c) in &st.ranges {
                uth.gemm(
                    1.0,
                    &u.rows(o, w).transpose(),
                    &st.h.columns(c, w).transpose(),
                    1.0,
                );
            }
            pht.gemm(-1.0, &u, &uth, 1.0);
        }
        let mut s = DMatrix::zeros(m, m);
        for &(o, w, c) in &st.ranges {
            s.gemm(1.0, &st.h.columns(c, w), &pht.rows(o, w), 1.0);
        }
        for i in 0..m {
            s[(i, i)] += st.var[i];
        }
        let Some(chol) = s.cholesky() else {
            self.failures += 1;
            return None;
        };
        let d2 = gate.map(|_| st.r.dot(&chol.solve(&st.r)));
        if let (Some(d2), Some(gate)) = (d2, gate)
            && (d2.is_nan() || d2 > gate)
        {
            return d2.is_finite().then_some(d2);
        }
        let Some(c_inv) = chol.l().solve_lower_triangular(&DMatrix::identity(m, m)) else {
            self.failures += 1;
            return None;
        };
        if self.k + m > self.u.ncols() {
            let cols = (self.k + m).max(2 * self.u.ncols());
            self.u.resize_horizontally_mut(cols, 0.0);
        }
        // W = P Hᵀ C⁻ᵀ into U's next m columns; δ = W C⁻¹ r.
        let mut w = self.u.columns_mut(self.k, m);
        w.gemm(1.0, &pht, &c_inv.transpose(), 0.0);
        let delta = &w * (c_inv * &st.r);
        self.k += m;
        self.retract(&delta);
        d2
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

/// What [`Ekf::robot_reading`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobotReading {
    /// Applied; the innovation's squared Mahalanobis distance (0 without a gate).
    Applied(f64),
    /// Refused by the gate, with that distance.
    Gated(f64),
    /// Not applied: an unknown robot, a robot reading itself, a reading that cannot be
    /// linearised, or an innovation covariance that is not positive definite (counted).
    NotApplicable,
}

/// Indices of the pose part `[δp, δθ]` in the robot error state.
pub(crate) use crate::model::POSE_DIMS as POSE_IDX;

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
        // P = p − U Uᵀ moves to T P Tᵀ + Q (T: Φ on the robot's block): p to T p Tᵀ + Q and U
        // to T U, Φ on U's robot rows.
        if self.k > 0 {
            let ux = &phi * self.u.view((o, 0), (ROBOT_DIM, self.k));
            self.u.view_mut((o, 0), (ROBOT_DIM, self.k)).copy_from(&ux);
        }
        let pxx = DMatrix::from_fn(ROBOT_DIM, ROBOT_DIM, |i, j| self.sym(o + i, o + j));
        let new_xx = &phi * pxx * phi.transpose() + q;
        self.p
            .view_mut((o, o), (ROBOT_DIM, ROBOT_DIM))
            .copy_from(&new_xx);
        // Cross-covariances with everything else, as the lower triangle holds them: P_xy ←
        // Φ P_xy for the robots before the block (rows of x), P_yx ← P_yx Φᵀ for the
        // landmarks and later robots after it (columns of x).
        if o > 0 {
            let pxy = &phi * self.p.view((o, 0), (ROBOT_DIM, o));
            self.p.view_mut((o, 0), (ROBOT_DIM, o)).copy_from(&pxy);
        }
        let below = n - o - ROBOT_DIM;
        if below > 0 {
            let pyx = self.p.view((o + ROBOT_DIM, o), (below, ROBOT_DIM)) * phi.transpose();
            self.p
                .view_mut((o + ROBOT_DIM, o), (below, ROBOT_DIM))
                .copy_from(&pyx);
        }
        self.navs[self.active] = nav_next;
    }

    fn update_frame(
        &mut self,
        rig: &CameraRig,
        observations: &[TagObservation],
        noise: &MeasurementNoise,
    ) {
        let corners: Vec<TagCorners<'_>> = observations
            .iter()
            .map(|observation| TagCorners {
                rig,
                observation,
                noise,
            })
            .collect();
        let readings: Vec<&dyn LandmarkMeasurement> = corners
            .iter()
            .map(|c| c as &dyn LandmarkMeasurement)
            .collect();
        self.update_readings(&readings);
    }

    fn update_readings(&mut self, readings: &[&dyn LandmarkMeasurement]) {
        let mut rows = Vec::new();
        for m in readings {
            let nav = self.navs[self.active];
            let s = match self.landmarks.index_of(m.key()) {
                Some(s) => s,
                None => {
                    let pose = m.initial_landmark(&nav);
                    self.add_landmark_with(m.key(), pose, m.size_m(), &m.new_landmark_information())
                }
            };
            if let Some(lin) = m.linearise(&nav, self.landmarks.mean(s)) {
                rows.push((s, lin));
            }
        }
        let ro = self.robot_offset();
        let mut ranges = vec![(ro, ROBOT_DIM)];
        ranges.extend(
            rows.iter()
                .map(|(s, _)| (self.landmark_offset(*s), LANDMARK_DIM)),
        );
        ranges.sort_unstable();
        ranges.dedup();
        let m: usize = rows.iter().map(|(_, lin)| lin.residual.len()).sum();
        let mut st = Stack::zeros(&ranges, m, 0.0);
        let cr = st.column(ro);
        let mut at = 0;
        for (s, lin) in &rows {
            let k = lin.residual.len();
            st.h.view_mut((at, cr), (k, ROBOT_DIM))
                .copy_from(&lin.h_robot);
            let cl = st.column(self.landmark_offset(*s));
            st.h.view_mut((at, cl), (k, LANDMARK_DIM))
                .copy_from(&lin.h_landmark);
            st.r.rows_mut(at, k).copy_from(&lin.residual);
            st.var.rows_mut(at, k).fill(lin.sigma.powi(2));
            at += k;
        }
        self.apply(&st);
        self.flush();
    }

    fn update_depth(&mut self, depth_m: f64, noise: &MeasurementNoise) {
        // Deferred to the next frame's flush (or the next read that needs `p` whole).
        let (r, h) = linearise_depth(&self.navs[self.active], depth_m);
        let mut st = Stack::zeros(
            &[(self.robot_offset(), ROBOT_DIM)],
            1,
            noise.depth_m.powi(2),
        );
        st.h.copy_from(&h);
        st.r[0] = r;
        self.apply(&st);
    }

    fn pose_covariance(&mut self) -> Matrix6<f64> {
        let o = self.robot_offset();
        let b = self.block(o, o, ROBOT_DIM, ROBOT_DIM);
        Matrix6::from_fn(|i, j| b[(POSE_IDX[i], POSE_IDX[j])])
    }

    fn landmarks(&mut self) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        self.flush();
        (0..self.landmarks.len())
            .map(|s| {
                let o = self.landmark_offset(s);
                (
                    self.landmarks.key(s),
                    *self.landmarks.mean(s),
                    self.block6(o),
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
        let robot = self.block(ro, ro, ROBOT_DIM, ROBOT_DIM);
        let landmarks = keys
            .iter()
            .filter_map(|&k| self.landmarks.index_of(k))
            .map(|s| {
                let o = self.landmark_offset(s);
                (self.block6(o), self.block(ro, o, ROBOT_DIM, LANDMARK_DIM))
            })
            .collect();
        JointMarginals { robot, landmarks }
    }

    fn joint_covariance(&mut self, keys: &[MapKey]) -> Option<DMatrix<f64>> {
        let mut offsets = vec![(self.robot_offset(), ROBOT_DIM)];
        for k in keys {
            let s = self.landmarks.index_of(*k)?;
            offsets.push((self.landmark_offset(s), LANDMARK_DIM));
        }
        let n: usize = offsets.iter().map(|(_, w)| w).sum();
        let mut out = DMatrix::zeros(n, n);
        let mut r = 0;
        for &(oi, wi) in &offsets {
            let mut c = 0;
            for &(oj, wj) in &offsets {
                out.view_mut((r, c), (wi, wj))
                    .copy_from(&self.block(oi, oj, wi, wj));
                c += wj;
            }
            r += wi;
        }
        Some(out)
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
        self.flush();
        for f in fusions {
            let Some(s) = self.landmarks.index_of(f.key) else {
                continue;
            };
            let o = self.landmark_offset(s);
            let lambda = DMatrix::from_column_slice(3, 3, f.information.as_slice());
            let n = self.dim();
            let pht = self.columns(o, 3);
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
            // The downdate P Hᵀ Λ M⁻¹ H P is symmetric: its lower triangle.
            sub_lower_product(
                &mut self.p,
                MatRef::from_column_major_slice(gain.as_slice(), n, 3),
                MatRef::from_column_major_slice(pht.as_slice(), n, 3),
            );
            self.retract(&delta);
        }
    }
}

impl Ekf {
    /// Adds landmarks with only their weak prior (benchmarks: a big map in one go).
    pub fn insert_prior_landmarks(&mut self, landmarks: &[(MapKey, Pose, f64)]) {
        let n = self.dim();
        let m = n + LANDMARK_DIM * landmarks.len();
        self.reserve(m - n);
        for i in n..m {
            self.p[(i, i)] = 1.0 / NEW_LANDMARK_INFO[(i - n) % LANDMARK_DIM];
        }
        for &(key, pose, size_m) in landmarks {
            self.landmarks.add(key, pose, size_m);
        }
    }

    /// The full covariance, deferred updates included (tests compare it with the SEIF's).
    pub fn covariance(&self) -> DMatrix<f64> {
        let n = self.dim();
        self.block(0, 0, n, n)
    }
}
