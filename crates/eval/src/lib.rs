//! Evaluation for Nekton: what a run (RESULTS/) did against its dataset's truth (DATASET/),
//! as metrics, a report and plots. The estimators never see truth; this crate and the tests do.
//!
//! # Entry points
//! - [`evaluate`]`(&DatasetDir, &ResultsDir) -> Result<`[`Metrics`]`, `[`EvalError`]`>`: every
//!   metric below for one RESULTS/. Errors: RESULTS/ of another dataset (manifest), a dataset
//!   robot without results ([`EvalError::MissingRobot`]; one the manifest's `config.incomplete`
//!   names is left out with a warning instead), any file that does not read (the reader's
//!   `<file>:<line>:<column>: …` passes through as [`EvalError::Dataset`]).
//! - [`write_report`]`(&[(label, Metrics)], &DatasetDir, &[ResultsDir], out_dir)`: writes
//!   `metrics.json`, `report.md` and PNG plots into `out_dir`, atomically (sibling
//!   `<out_dir>.tmp-<pid>`, renamed at the end). [`default_labels`] names runs after their
//!   directories.
//! - The trajectory tools underneath, with evo parity (`evo_ape` / `evo_rpe`): read
//!   ([`io::read_tum`], [`io::read_euroc_csv`]), match by timestamp ([`associate()`], 10 ms),
//!   align ([`align::umeyama`], SE(3) or Sim(3)), measure ([`ate()`], [`rpe()`], [`ErrorStats`]:
//!   rmse, mean, median, population std, min, max, sse).
//!
//! # Definitions
//! - **Known-start frame M** of a robot: the estimator's map frame as the truth defines it,
//!   `T_W_M = Trans(x0, y0, 0) · Rz(yaw0)` from the first pose of `groundtruth/data.csv` (yaw0 =
//!   heading of its x axis; z = 0 is the surface, so depths stay absolute). Truth in M is
//!   `T_M_W · T_W_B`. A robot that merged is compared in its team's frame: merges.jsonl's
//!   `[a, b]` puts b's team into a's team's frame, in file order ([`frames::team_frames`]);
//!   map landmarks `r:k` are in the frame of robot r's team.
//! - **Trajectory** per robot: ATE with SE(3) Umeyama alignment (`ate_se3`, with the fitted
//!   `world_from_estimate`) and without alignment in M (`ate_known_start`); RPE over 1 m and 5 m
//!   of path (translation, consecutive pairs, `evo_rpe --delta 1 --delta_unit m`); the per-frame
//!   errors in `series`. Joint: all robots' matched poses with one shared SE(3) fit, and all
//!   known-start errors together.
//! - **Consistency** ([`consistency`]): pose NEES per row of `covariance.csv` (6×6 of
//!   [δp in M; δθ right perturbation in B]) with `e = [p_true − p_est; log(R_estᵀ R_true)]`;
//!   ANEES with the 95 % bounds of the mean of N frames, `χ²(6N, 0.025 / 0.975) / N` by
//!   Wilson–Hilferty, and the fraction of frames inside the per-frame bounds
//!   `[χ²₆(0.025), χ²₆(0.975)] = [1.237, 14.449]`. Landmark NEES (3 DOF) from map/landmarks.csv's
//!   diagonal `sxx, syy, szz` for keys that stand for a physical tag.
//! - **Data association** ([`data_association`]): detections matched to truth labels (same
//!   frame and tag id, nearest corners within [`data_association::LABEL_MATCH_TOL_PX`]); `new:<k>`
//!   in robot r's file is key `r:k`; each key stands for the physical tag most of its detections
//!   saw (labels list tags cut by the image edge too, so a detection of one is a true
//!   detection); precision = correct / associated, recall = correct / true detections over the
//!   wholly visible tags only ([`data_association::wholly_visible`]: white ring inside the
//!   image, unoccluded), F1; counts of
//!   false new landmarks, missed re-observations, wrong associations, rejects; per robot and
//!   per `method`. Merges: a matched pair is correct when both keys stand for the same tag;
//!   `recall` over the tags both robots had keys for at the merge (end to end: a tag not yet
//!   sent counts as missed), and `recall_received` over those of them whose summary the receiver
//!   had received by then (merges.jsonl's `received`: what the matcher could have found).
//! - **Map**: landmark RMSE after an SE(3) fit of the matched landmarks, and in the known-start
//!   frames; OSPA (c = 1 m, p = 2; [`assignment::ospa`] with the Hungarian algorithm
//!   [`assignment::hungarian`] on each connected component of the pairs closer than c, which is
//!   exact and keeps a map of thousands of landmarks in seconds) between all map landmarks
//!   (after the fit) and all tags some robot saw.
//! - **Communication**: messages and bytes sent/delivered, per robot, per kind, per second
//!   (over the ground-truth time span).
//! - **Recorded datasets** (every robot has `odom0/` and `rb0/`, no camera: `nekton import
//!   mrclam`): the known-start frame is the truth at the robot's first odometry sample (its
//!   estimator's start); the truth is interpolated at every estimated time (linear and slerp
//!   across gaps up to 0.1 s: the recording's Vicon rate is uneven); pose NEES is planar, over
//!   `[δx, δy, δψ]` (3 DOF), landmark NEES over x, y (2 DOF), each with exact χ² single-value
//!   bounds; each landmark reading of `rb0/data.csv` is a detection labelled by its subject, and
//!   every landmark some robot read is one it could map.
//!
//! # metrics.json
//! Objects have sorted keys (`BTreeMap`s, written through `serde_json::Value`); a metric that
//! cannot be computed is `null` and `warnings` says why. Floats read back bit-exact.
//! ```text
//! { "format": "nekton-eval-report", "version": 1, "dataset": "<scenario>",
//!   "order": ["<label>", ...],                       // runs as given on the command line
//!   "runs": { "<label>": Metrics, ... } }
//! Metrics = { "format": "nekton-metrics", "version": 1, "dataset", "results" (path), "config",
//!   "robots": { "<robot>": {
//!       "frame_of", "world_from_map" {translation [3], rotation_wxyz [4]},
//!       "estimated_poses", "matched_poses", "path_length_m",
//!       "ate_se3": {"alignment": "se3", "stats": Stats, "world_from_estimate"} | null,
//!       "ate_sim3": {"alignment": "sim3", "scale", "stats": Stats} | null,
//!       "ate_known_start": Stats, "rpe_1m": Stats | null, "rpe_5m": Stats | null,
//!       "pose_nees": Nees | null, "nees_skipped_frames",
//!       "data_association": { "<method>": Da } } },
//!   "joint": { "robots", "ate_se3", "ate_known_start": Stats, "data_association": Da },
//!   "map": { "landmarks", "matched", "duplicated_tags", "observed_tags", "rmse_se3_m",
//!       "world_from_map_se3", "rmse_known_start_m", "landmark_nees": Nees | null,
//!       "ospa": {"c_m", "p", "frame", "estimated", "truth", "distance_m", "localisation_m",
//!                "cardinality_m"} },
//!   "merges": { "merges", "revocations", "pairs", "correct_pairs", "precision", "shared_landmarks",
//!       "matched_shared_landmarks", "recall", "received_shared_landmarks",
//!       "matched_received_shared_landmarks", "recall_received", "bytes", "per_merge": [...] },
//!   "comm": { "messages", "delivered", "bytes_sent", "bytes_delivered", "duration_s",
//!       "bytes_per_second", "bytes_per_kind": {...},
//!       "per_robot": { "<robot>": {"messages", "bytes_sent", "bytes_delivered",
//!                                  "bytes_per_second", "bytes_per_kind"} } },
//!   "series": { "<robot>": { "t_s", "ate_known_start_m", "ate_se3_m", "nees_t_s", "nees",
//!       "da_errors": [{"t_s", "method", "kind": "wrong" | "false_new" | "missed_reobservation"}],
//!       "comm_t_s", "comm_cumulative_bytes" } },
//!   "warnings": ["..."] }
//! Stats = { "count", "rmse", "mean", "median", "std", "min", "max", "sse" }   (metres)
//! Nees  = { "dof", "count", "anees", "anees_bounds_95", "anees_in_bounds", "single_bounds_95",
//!           "fraction_in_single_bounds", "median", "bounds_method" }
//! Da    = { "detections", "true_detections", "whole_detections", "whole_correct",
//!           "false_detections", "associated", "rejects", "correct", "wrong_associations",
//!           "new_landmarks", "false_new_landmarks", "missed_reobservations", "precision",
//!           "recall", "f1" }
//! ```
//!
//! # Plots (in the report directory, each captioned in report.md)
//! `trajectory_<label>_<robot>.png` (top-down true and estimated paths and tags, estimate placed
//! by the known start), `ate_<robot>.png` (position error over time, all runs), `nees_<robot>.png`
//! (pose NEES over time with its 95 % band, log scale), `da_errors_<robot>.png` (cumulative
//! association errors), `bytes.png` (cumulative bytes sent per robot; only when there are
//! messages). Text is DejaVu Sans compiled in from `assets/` (licence beside it), so the plots
//! render the same everywhere without system fonts.
//!
//! ```no_run
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use nekton_dataset::{DatasetDir, ResultsDir};
//! let dataset = DatasetDir::open("DATASET")?;
//! let results = vec![ResultsDir::open("RESULTS")?];
//! let labels = nekton_eval::default_labels(&results);
//! let mut runs = Vec::new();
//! for (label, r) in labels.into_iter().zip(&results) {
//!     runs.push((label, nekton_eval::evaluate(&dataset, r)?));
//! }
//! nekton_eval::write_report(&runs, &dataset, &results, "report".as_ref())?;
//! # Ok(())
//! # }
//! ```
//!
//! Conventions of the trajectory tools: poses are `world_from_body` ([`nekton_geom::Pose`]),
//! timestamps are seconds as `f64` (as in evo), positions are metres; the alignment is
//! `reference_from_estimate` ([`Sim3`]), applied on the left of every estimated pose. Parity
//! target: evo 1.38 (the version that computed `tests/data/external/evo-reference`). It differs from
//! evo 1.36 in two places this crate follows: association searches sorted stamps by bisection
//! (equal stamps resolve to the last, not the first), and RPE pairs in metres start at pose 0.
//! Where evo has a quirk (a pose of the longer trajectory may be matched twice), this crate
//! reproduces it and says so in the function's doc.

pub mod align;
pub mod assignment;
mod associate;
mod ate;
pub mod consistency;
pub mod data_association;
mod error;
mod evaluate;
pub mod frames;
pub mod io;
mod metrics;
mod plots;
mod report;
mod rpe;
mod search;
mod stats;
mod trajectory;

pub use align::{Alignment, Sim3};
pub use associate::{AssociateOptions, Association, DEFAULT_T_MAX_DIFF, associate};
pub use ate::{AteResult, ate};
pub use error::EvalError;
pub use evaluate::{OSPA_C_M, OSPA_P, evaluate};
pub use metrics::{
    AlignedAte, CommMetrics, JointMetrics, METRICS_FORMAT, METRICS_VERSION, MapMetrics, Metrics,
    OspaMetrics, RobotComm, RobotMetrics, RobotSeries,
};
pub use plots::{HeatMap, heat_map};
pub use report::{REPORT_FORMAT, ReportFiles, default_labels, write_report};
pub use rpe::{
    DEFAULT_REL_DELTA_TOL, Delta, RpeOptions, RpeResult, pairs_by_index, pairs_by_path, rpe,
};
pub use stats::ErrorStats;
pub use trajectory::Trajectory;
