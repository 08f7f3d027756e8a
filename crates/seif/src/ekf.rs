//! The dense EKF baseline: the same state, models and linearisation points as the SEIF, with a
//! full covariance. All measurements of a frame are stacked and applied at one linearisation
//! point, as the information filter does, so the two agree exactly without sparsification.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix6};
use nekton_geom::Pose;

use crate::backend::{
    Backend, JointMarginals, MeasurementNoise, NEW_LANDMARK_INFO, PositionFusion, TagObservation,
};
use crate::imu::Motion;
use crate::measure::{CameraRig, linearise_depth, tag_pose_from_observation};
use crate::state::{LANDMARK_DIM, NavState, ROBOT_DIM, idx, retract_landmark};

/// Dense extended Kalman filter.
#[derive(Debug, Clone)]
pub struct Ekf {
    nav: NavState,
    landmarks: Vec<Pose>,
    slot: BTreeMap<u32, usize>,
    keys: Vec<u32>,
    p: DMatrix<f64>,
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
        Self {
            nav,
            landmarks: Vec::new(),
            slot: BTreeMap::new(),
            keys: Vec::new(),
            p: p0.clone(),
        }
    }

    fn dim(&self) -> usize {
        ROBOT_DIM + LANDMARK_DIM * self.landmarks.len()
    }

    fn add_landmark(&mut self, key: u32, pose: Pose) -> usize {
        let n = self.dim();
        let mut p = DMatrix::zeros(n + LANDMARK_DIM, n + LANDMARK_DIM);
        p.view_mut((0, 0), (n, n)).copy_from(&self.p);
        for (i, info) in NEW_LANDMARK_INFO.iter().enumerate() {
            p[(n + i, n + i)] = 1.0 / info;
        }
        self.p = p;
        self.landmarks.push(pose);
        self.keys.push(key);
        let s = self.landmarks.len() - 1;
        self.slot.insert(key, s);
        s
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
        let Some(chol) = s.cholesky() else { return };
        let k = chol.solve(&pht.transpose()).transpose();
        let delta = &k * &st.r;
        self.p -= &k * pht.transpose();
        self.p = (&self.p + self.p.transpose()) * 0.5;
        self.retract(&delta);
    }

    fn retract(&mut self, delta: &DVector<f64>) {
        self.nav.retract(delta.rows(0, ROBOT_DIM));
        for (i, l) in self.landmarks.iter_mut().enumerate() {
            retract_landmark(l, delta.rows(ROBOT_DIM + LANDMARK_DIM * i, LANDMARK_DIM));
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
        &self.nav
    }

    fn predict(&mut self, nav_next: NavState, motion: &Motion) {
        let n = self.dim();
        let phi = DMatrix::from_column_slice(ROBOT_DIM, ROBOT_DIM, motion.phi.as_slice());
        let q = DMatrix::from_column_slice(ROBOT_DIM, ROBOT_DIM, motion.q.as_slice());
        let pxx = self.p.view((0, 0), (ROBOT_DIM, ROBOT_DIM)).clone_owned();
        let new_xx = &phi * pxx * phi.transpose() + q;
        self.p
            .view_mut((0, 0), (ROBOT_DIM, ROBOT_DIM))
            .copy_from(&new_xx);
        if n > ROBOT_DIM {
            let pxl = self
                .p
                .view((0, ROBOT_DIM), (ROBOT_DIM, n - ROBOT_DIM))
                .clone_owned();
            let new_xl = &phi * pxl;
            self.p
                .view_mut((ROBOT_DIM, 0), (n - ROBOT_DIM, ROBOT_DIM))
                .copy_from(&new_xl.transpose());
            self.p
                .view_mut((0, ROBOT_DIM), (ROBOT_DIM, n - ROBOT_DIM))
                .copy_from(&new_xl);
        }
        self.nav = nav_next;
    }

    fn update_frame(
        &mut self,
        rig: &CameraRig,
        observations: &[TagObservation],
        noise: &MeasurementNoise,
    ) {
        let mut rows = Vec::new();
        for o in observations {
            let s = match self.slot.get(&o.key) {
                Some(&s) => s,
                None => {
                    let pose = tag_pose_from_observation(rig, &self.nav, &o.camera_from_tag);
                    self.add_landmark(o.key, pose)
                }
            };
            if let Some(lin) =
                rig.linearise_tag(&self.nav, &self.landmarks[s], o.size_m, &o.corners)
            {
                rows.push((s, lin));
            }
        }
        let n = self.dim();
        let m = 8 * rows.len();
        let mut st = Stack {
            h: DMatrix::zeros(m, n),
            r: DVector::zeros(m),
            var: DVector::from_element(m, noise.corner_px.powi(2)),
        };
        for (k, (s, lin)) in rows.iter().enumerate() {
            st.h.view_mut((8 * k, 0), (8, ROBOT_DIM))
                .copy_from(&lin.h_robot);
            st.h.view_mut((8 * k, ROBOT_DIM + LANDMARK_DIM * s), (8, LANDMARK_DIM))
                .copy_from(&lin.h_landmark);
            st.r.rows_mut(8 * k, 8).copy_from(&lin.residual);
        }
        self.apply(&st);
    }

    fn update_depth(&mut self, depth_m: f64, noise: &MeasurementNoise) {
        let (r, h) = linearise_depth(&self.nav, depth_m);
        let mut st = Stack {
            h: DMatrix::zeros(1, self.dim()),
            r: DVector::from_element(1, r),
            var: DVector::from_element(1, noise.depth_m.powi(2)),
        };
        st.h.view_mut((0, 0), (1, ROBOT_DIM)).copy_from(&h);
        self.apply(&st);
    }

    fn pose_covariance(&mut self) -> Matrix6<f64> {
        Matrix6::from_fn(|i, j| self.p[(POSE_IDX[i], POSE_IDX[j])])
    }

    fn landmarks(&mut self) -> Vec<(u32, Pose, Matrix6<f64>)> {
        (0..self.landmarks.len())
            .map(|s| {
                let o = ROBOT_DIM + LANDMARK_DIM * s;
                (
                    self.keys[s],
                    self.landmarks[s],
                    Matrix6::from_fn(|i, j| self.p[(o + i, o + j)]),
                )
            })
            .collect()
    }

    fn landmark_count(&self) -> usize {
        self.landmarks.len()
    }

    fn landmark_mean(&self, key: u32) -> Option<Pose> {
        self.slot.get(&key).map(|&s| self.landmarks[s])
    }

    fn joint_marginals(&mut self, keys: &[u32]) -> JointMarginals {
        let robot = self.p.view((0, 0), (ROBOT_DIM, ROBOT_DIM)).clone_owned();
        let landmarks = keys
            .iter()
            .filter_map(|k| self.slot.get(k))
            .map(|&s| {
                let o = ROBOT_DIM + LANDMARK_DIM * s;
                (
                    Matrix6::from_fn(|i, j| self.p[(o + i, o + j)]),
                    self.p.view((0, o), (ROBOT_DIM, LANDMARK_DIM)).clone_owned(),
                )
            })
            .collect();
        JointMarginals { robot, landmarks }
    }

    fn add_landmark_prior(&mut self, key: u32, pose: Pose, _size_m: f64) {
        if !self.slot.contains_key(&key) {
            self.add_landmark(key, pose);
        }
    }

    fn fuse_positions(&mut self, fusions: &[PositionFusion]) {
        // Information form Ω' = Ω + Hᵀ Λ H with H selecting the landmark position, in
        // covariance form without inverting Λ (it may be indefinite):
        // P' = P − P Hᵀ Λ (I + H P Hᵀ Λ)⁻¹ H P, μ' = μ + P' Hᵀ Λ (z − H μ).
        for f in fusions {
            let Some(&s) = self.slot.get(&f.key) else {
                continue;
            };
            let o = ROBOT_DIM + LANDMARK_DIM * s;
            let lambda = DMatrix::from_column_slice(3, 3, f.information.as_slice());
            let pht = self.p.columns(o, 3).clone_owned();
            let hpht = pht.rows(o, 3).clone_owned();
            let m = DMatrix::identity(3, 3) + &hpht * &lambda;
            let Some(m_inv) = m.try_inverse() else {
                continue;
            };
            let gain = &pht * &lambda * m_inv;
            let r = f.position - self.landmarks[s].translation;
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
    pub fn insert_prior_landmarks(&mut self, landmarks: &[(u32, Pose, f64)]) {
        let n = self.dim();
        let m = n + LANDMARK_DIM * landmarks.len();
        let mut p = DMatrix::zeros(m, m);
        p.view_mut((0, 0), (n, n)).copy_from(&self.p);
        for i in n..m {
            p[(i, i)] = 1.0 / NEW_LANDMARK_INFO[(i - n) % LANDMARK_DIM];
        }
        self.p = p;
        for (key, pose, _) in landmarks {
            self.landmarks.push(*pose);
            self.keys.push(*key);
            self.slot.insert(*key, self.landmarks.len() - 1);
        }
    }

    /// The full covariance (tests compare it with the SEIF's).
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }
}
