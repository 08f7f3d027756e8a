//! What every estimator offers: the frame-level interface the pipeline drives.

use nalgebra::{Matrix3, Matrix6, Vector2, Vector3};
use nekton_geom::{MapKey, Pose};

use crate::imu::Motion;
use crate::measure::CameraRig;
use crate::model::LandmarkMeasurement;
use crate::state::NavState;

/// One associated tag detection of a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TagObservation {
    /// The landmark it was associated with (a new key adds a landmark).
    pub key: MapKey,
    /// Side of the tag's black square, metres.
    pub size_m: f64,
    /// Measured corner pixels (library order).
    pub corners: [Vector2<f64>; 4],
    /// PnP pose of the tag in the camera, used to initialise new landmarks and to relocalise.
    pub camera_from_tag: Pose,
    /// Covariance of `camera_from_tag` (right perturbation `[ρ; φ]`).
    pub camera_from_tag_cov: Matrix6<f64>,
}

/// Noise of the measurements, as the front-end and the sensors declare it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementNoise {
    /// Corner pixel standard deviation.
    pub corner_px: f64,
    /// Depth standard deviation, metres.
    pub depth_m: f64,
}

/// An estimator of one robot's state and map (SEIF, ESEIF or the dense EKF).
pub trait Backend {
    /// Short name for reports (`seif`, `eseif`, `ekf`).
    fn name(&self) -> &'static str;
    /// The robot's current mean.
    fn nav(&self) -> &NavState;
    /// Motion update: the mean propagated by the caller and the preintegrated Φ, Q.
    fn predict(&mut self, nav_next: NavState, motion: &Motion);
    /// Tag updates of one camera frame (new keys add landmarks), then sparsification and mean
    /// recovery.
    fn update_frame(
        &mut self,
        rig: &CameraRig,
        observations: &[TagObservation],
        noise: &MeasurementNoise,
    );
    /// Readings of landmarks by any [`LandmarkMeasurement`] model, one sensor frame (new keys
    /// add landmarks at the reading's [`LandmarkMeasurement::initial_landmark`]), then
    /// sparsification and mean recovery as after [`Backend::update_frame`]. Without a camera,
    /// the SEIF sparsifies only beyond its active bound (the least recently read first), since
    /// nothing says a landmark left the view; ESEIF has no pose measurement to
    /// relocalise from and cuts the active set back by SEIF sparsification (counted in
    /// [`Backend::sparsification_fallbacks`]).
    fn update_readings(&mut self, readings: &[&dyn LandmarkMeasurement]);
    /// A depth reading (positive down).
    fn update_depth(&mut self, depth_m: f64, noise: &MeasurementNoise);
    /// Marginal covariance of the robot pose error `[δp, δθ]`.
    fn pose_covariance(&mut self) -> Matrix6<f64>;
    /// Landmarks: key, mean T_MT, marginal covariance of `[δt, δφ]`, after an exact solve.
    fn landmarks(&mut self) -> Vec<(MapKey, Pose, Matrix6<f64>)>;
    /// [`Backend::landmarks`] restricted to `keys` (unknown keys skipped), ascending by key: the
    /// same exact mean recovery, but marginals only for these landmarks. The default filters
    /// the whole map; the SEIF solves for the requested blocks' columns instead of the selected
    /// inverse of every block (a merge slot gates a few arrivals against a map of thousands).
    fn landmarks_of(&mut self, keys: &[MapKey]) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        let wanted: std::collections::BTreeSet<MapKey> = keys.iter().copied().collect();
        let mut out: Vec<_> = self
            .landmarks()
            .into_iter()
            .filter(|(k, _, _)| wanted.contains(k))
            .collect();
        out.sort_by_key(|(k, _, _)| *k);
        out
    }
    /// The landmarks without a solve: the means as they stand and each landmark's latest
    /// marginal (the SEIF: the last local computation or exact solve that included it,
    /// `Ω_jj⁻¹` for one never estimated). For screening only, where a stale estimate costs at
    /// most a retry (a merge slot's alignment attempt, confirmed on [`Backend::landmarks`]).
    /// The default is [`Backend::landmarks`] (the EKF's is exact without a solve).
    fn landmarks_latest(&mut self) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        self.landmarks()
    }
    /// [`Backend::landmarks_latest`] restricted to `keys` (unknown keys skipped), ascending by
    /// key: what a merge slot gates a source's new landmarks against. The default is
    /// [`Backend::landmarks_of`].
    fn landmarks_latest_of(&mut self, keys: &[MapKey]) -> Vec<(MapKey, Pose, Matrix6<f64>)> {
        self.landmarks_of(keys)
    }
    /// Number of landmarks in the map.
    fn landmark_count(&self) -> usize;
    /// Landmarks linked to the robot in the information matrix: the active set, at most
    /// `max_active` for the SEIF and ESEIF; every landmark for the dense EKF, whose robot is
    /// correlated with the whole map.
    fn active_count(&self) -> usize;
    /// Factorisations that failed since the filter was made (Ω, or the local block of it a
    /// step needed, not positive definite): each left the estimate as it was (a motion update
    /// not applied, a mean not recovered, a marginal not available) and a run reports the
    /// count (a warning, the run summary and timing.json), never silently.
    fn solver_failures(&self) -> u64;
    /// Whole-map solves run so far (a sparse Cholesky of all of Ω: map requests, fusions, the
    /// final map, refreshes), the steps whose cost grows with the map; 0 for a filter that
    /// never runs one (the dense EKF, exact every step).
    fn exact_solves(&self) -> u64 {
        0
    }
    /// ESEIF marginalise-and-relocalise steps so far (0 for the other filters).
    fn relocalisations(&self) -> u64 {
        0
    }
    /// ESEIF frames past twice the active bound with no consistent tag to relocalise from,
    /// cut back to the bound by SEIF sparsification instead: the one step of ESEIF that
    /// approximates like SEIF (overconfident), counted and warned (0 for the other filters).
    fn sparsification_fallbacks(&self) -> u64 {
        0
    }
    /// ESEIF frames that ended over the active bound, within twice it, waiting for a
    /// consistent tag to relocalise from (exact; they cost a larger active set; 0 for the
    /// other filters).
    fn active_overruns(&self) -> u64 {
        0
    }
    /// The mean of one landmark.
    fn landmark_mean(&self, key: MapKey) -> Option<Pose>;
    /// Keys of (at least) the landmarks whose mean lies in the map-frame x–y box `[lo, hi]`,
    /// ascending: the association's spatial query. The SEIF answers from a grid over its
    /// means ([`crate::grid::LandmarkGrid`], cost of the cells met); the EKF, whose every
    /// step is O(map²) anyway, by a scan.
    fn keys_in_box(&self, lo: Vector2<f64>, hi: Vector2<f64>) -> Vec<MapKey>;
    /// The z range of the landmark means (None without landmarks; it may only widen).
    fn landmark_z_range(&self) -> Option<(f64, f64)>;
    /// Joint marginal covariances for data association: the robot's (15 × 15) and, per key in
    /// `keys` (existing landmarks only), the landmark's (6 × 6) and its cross-covariance with
    /// the robot (15 × 6).
    fn joint_marginals(&mut self, keys: &[MapKey]) -> JointMarginals;
    /// The joint covariance of the robot (15) and the landmarks `keys` (6 each, in that
    /// order), cross-covariances between the landmarks included: what a joint compatibility
    /// test over several landmarks needs ([`Backend::joint_marginals`] has only the
    /// robot–landmark blocks). None when a key is unknown, when the filter cannot form it
    /// (the default), or when its factorisation fails (counted).
    fn joint_covariance(&mut self, keys: &[MapKey]) -> Option<nalgebra::DMatrix<f64>> {
        let _ = keys;
        None
    }
    /// Adds landmark `key` at `pose` with only the weak prior (a landmark known from another
    /// robot's map, before its information is fused); nothing when the key exists.
    fn add_landmark_prior(&mut self, key: MapKey, pose: Pose, size_m: f64);
    /// Linear measurements of landmark positions (map merging): each adds `information` (3 × 3,
    /// symmetric) on the position of `key` at `position`. A negative `information` takes back
    /// what an earlier fusion added (a source's newer summary replaces its older one), so the
    /// sum over a source is always its latest summary. Unknown keys are ignored. The means are
    /// recovered afterwards: exactly by the EKF and `Recovery::Exact`, over a bounded local
    /// system by the SEIF's relaxation (docs/seif.md, "Merge slots").
    fn fuse_positions(&mut self, fusions: &[PositionFusion]);
}

/// One term of [`Backend::fuse_positions`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFusion {
    /// Landmark key.
    pub key: MapKey,
    /// Measured position in the map frame, metres.
    pub position: Vector3<f64>,
    /// Its information (negative to take an earlier term back).
    pub information: Matrix3<f64>,
}

/// See [`Backend::joint_marginals`].
#[derive(Debug, Clone, PartialEq)]
pub struct JointMarginals {
    /// Σ_xx of the robot.
    pub robot: nalgebra::DMatrix<f64>,
    /// Per requested key: (Σ_ll, Σ_xl).
    pub landmarks: Vec<(Matrix6<f64>, nalgebra::DMatrix<f64>)>,
}

/// Weak prior of a new landmark: σ = 100 m on position, 10 rad on rotation (docs/seif.md).
pub const NEW_LANDMARK_INFO: [f64; 6] = [1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-2];
