//! The metrics of one run (one RESULTS/ against its DATASET/), as written to `metrics.json`.
//!
//! Every map in here is a `BTreeMap`, and [`crate::write_report`] writes through
//! `serde_json::Value` (sorted keys), so the file is byte-for-byte reproducible.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::ErrorStats;
use crate::consistency::NeesSummary;
use crate::data_association::{DaEvent, DaMetrics, MergeMetrics};
use crate::frames::Transform;

/// An ATE after a Sim(3) fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignedSim3Ate {
    /// Always `"sim3"`.
    pub alignment: String,
    /// The fitted scale (estimate → truth).
    pub scale: f64,
    /// Position errors after the fit, metres.
    pub stats: ErrorStats,
}

/// Value of [`Metrics::format`].
pub const METRICS_FORMAT: &str = "nekton-metrics";
/// Value of [`Metrics::version`].
pub const METRICS_VERSION: u32 = 1;

/// Everything measured about one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// `"nekton-metrics"`.
    pub format: String,
    /// Layout version, 1.
    pub version: u32,
    /// The dataset's scenario name.
    pub dataset: String,
    /// The RESULTS/ directory, as given.
    pub results: String,
    /// The results manifest's `config` (how the run was configured).
    pub config: serde_json::Map<String, serde_json::Value>,
    /// Per robot.
    pub robots: BTreeMap<String, RobotMetrics>,
    /// All robots together.
    pub joint: JointMetrics,
    /// The fused map (map/landmarks.csv).
    pub map: MapMetrics,
    /// Cross-robot correspondences at merges (merges.jsonl).
    pub merges: MergeMetrics,
    /// Communication (comm.jsonl).
    pub comm: CommMetrics,
    /// Per-frame values for plots, per robot.
    pub series: BTreeMap<String, RobotSeries>,
    /// Metrics that could not be computed and why (e.g. a degenerate alignment).
    pub warnings: Vec<String>,
}

/// ATE after a fitted alignment, with the transform.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlignedAte {
    /// `"se3"`: Umeyama rotation + translation on all associated positions (evo `-a`).
    pub alignment: String,
    /// Position error statistics after alignment, metres.
    pub stats: ErrorStats,
    /// `world_from_estimate`: the fitted transform from the estimate's frame to W.
    pub world_from_estimate: Transform,
}

/// One robot's metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotMetrics {
    /// The robot whose map frame this robot's results are in (itself unless it merged).
    pub frame_of: String,
    /// `T_W_M` of that frame (its known start).
    pub world_from_map: Transform,
    /// Poses in trajectory.tum.
    pub estimated_poses: usize,
    /// Poses matched to ground truth by timestamp (evo's association, 10 ms).
    pub matched_poses: usize,
    /// True path length over the matched poses, metres.
    pub path_length_m: f64,
    /// ATE with SE(3) Umeyama alignment; `null` when the path is degenerate (a line).
    pub ate_se3: Option<AlignedAte>,
    /// ATE with Sim(3) Umeyama alignment (scale fitted too); `null` when degenerate.
    pub ate_sim3: Option<AlignedSim3Ate>,
    /// ATE without alignment in the known-start frame M, metres.
    pub ate_known_start: ErrorStats,
    /// RPE (translation) over 1 m of path, metres; `null` when the path is shorter.
    pub rpe_1m: Option<ErrorStats>,
    /// RPE (translation) over 5 m of path, metres; `null` when the path is shorter.
    pub rpe_5m: Option<ErrorStats>,
    /// Pose NEES from covariance.csv (6 DOF); `null` without usable covariances.
    pub pose_nees: Option<NeesSummary>,
    /// Covariance rows skipped: no matching pose, or a matrix that is not positive definite.
    pub nees_skipped_frames: usize,
    /// Data association per method (the `method` column).
    pub data_association: BTreeMap<String, DaMetrics>,
}

/// All robots with one shared alignment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointMetrics {
    /// The robots included.
    pub robots: Vec<String>,
    /// ATE of all matched poses of all robots after one SE(3) Umeyama fit (a robot whose map
    /// was never merged into the others shows up as a large error here).
    pub ate_se3: Option<AlignedAte>,
    /// ATE of all matched poses, each robot in its known-start frame, metres.
    pub ate_known_start: ErrorStats,
    /// Data association of all robots and methods together.
    pub data_association: DaMetrics,
}

/// Errors of the fused map against the true tags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMetrics {
    /// Landmarks in map/landmarks.csv.
    pub landmarks: usize,
    /// Of those, keys that the association maps to a physical tag.
    pub matched: usize,
    /// Physical tags that two or more map landmarks stand for (duplicates).
    pub duplicated_tags: usize,
    /// Physical tags that some robot saw (in its truth labels).
    pub observed_tags: usize,
    /// Position RMSE of matched landmarks after an SE(3) Umeyama fit on them, metres.
    pub rmse_se3_m: Option<f64>,
    /// The fit, `world_from_map`.
    pub world_from_map_se3: Option<Transform>,
    /// Position RMSE of matched landmarks in their known-start frame, metres.
    pub rmse_known_start_m: Option<f64>,
    /// OSPA between all map landmarks and the observed tags.
    pub ospa: OspaMetrics,
    /// Landmark position NEES (3 DOF, diagonal sxx, syy, szz) in the known-start frame.
    pub landmark_nees: Option<NeesSummary>,
}

/// OSPA distance and parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OspaMetrics {
    /// Cut-off, metres.
    pub c_m: f64,
    /// Order.
    pub p: f64,
    /// Estimated positions compared: `"se3"` (after the map fit) or `"known_start"`.
    pub frame: String,
    /// Estimated landmarks.
    pub estimated: usize,
    /// True tags (those observed).
    pub truth: usize,
    /// OSPA, metres.
    pub distance_m: f64,
    /// Localisation part, metres.
    pub localisation_m: f64,
    /// Cardinality part, metres.
    pub cardinality_m: f64,
}

/// Messages and bytes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommMetrics {
    /// Messages sent.
    pub messages: usize,
    /// Messages delivered.
    pub delivered: usize,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Bytes delivered.
    pub bytes_delivered: u64,
    /// The run's duration (ground-truth time span), seconds.
    pub duration_s: f64,
    /// `bytes_sent / duration_s`.
    pub bytes_per_second: f64,
    /// Bytes sent per message kind.
    pub bytes_per_kind: BTreeMap<String, u64>,
    /// Per sending robot.
    pub per_robot: BTreeMap<String, RobotComm>,
}

/// What one robot sent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotComm {
    /// Messages sent.
    pub messages: usize,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// Bytes of its messages that arrived.
    pub bytes_delivered: u64,
    /// `bytes_sent / duration_s`.
    pub bytes_per_second: f64,
    /// Bytes sent per message kind.
    pub bytes_per_kind: BTreeMap<String, u64>,
}

/// Per-frame values of one robot, for plots.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RobotSeries {
    /// Matched frame times, seconds.
    pub t_s: Vec<f64>,
    /// Position error per matched frame in the known-start frame, metres.
    pub ate_known_start_m: Vec<f64>,
    /// Position error per matched frame after the SE(3) fit (empty without a fit), metres.
    pub ate_se3_m: Vec<f64>,
    /// Times of the NEES values, seconds.
    pub nees_t_s: Vec<f64>,
    /// Pose NEES per frame.
    pub nees: Vec<f64>,
    /// Association errors, in time order.
    pub da_errors: Vec<DaEvent>,
    /// Send times of the robot's messages, seconds.
    pub comm_t_s: Vec<f64>,
    /// Bytes sent so far at each of those times.
    pub comm_cumulative_bytes: Vec<u64>,
}
