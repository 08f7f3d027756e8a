//! File names of DATASET/ and RESULTS/, relative to the directory root or, for per-robot files,
//! to `<robot>/`.

/// `manifest.json` (both directories; written last).
pub const MANIFEST: &str = "manifest.json";

/// DATASET: the scenario as used, defaults filled in.
pub const SCENARIO: &str = "scenario.toml";
/// DATASET: true tag poses.
pub const WORLD_LANDMARKS: &str = "world/landmarks.csv";
/// DATASET: the link model's output.
pub const COMM_LINKS: &str = "comm/links.csv";
/// DATASET, per robot: camera calibration.
pub const CAM0_SENSOR: &str = "cam0/sensor.yaml";
/// DATASET, per robot: camera frame list.
pub const CAM0_DATA: &str = "cam0/data.csv";
/// DATASET, per robot: directory of the `<ns>.png` images.
pub const CAM0_IMAGES: &str = "cam0/data";
/// DATASET, per robot: IMU noise model.
pub const IMU0_SENSOR: &str = "imu0/sensor.yaml";
/// DATASET, per robot: IMU samples.
pub const IMU0_DATA: &str = "imu0/data.csv";
/// DATASET, per robot: the depth sensor's noise (optional).
pub const DEPTH0_SENSOR: &str = "depth0/sensor.yaml";
/// DATASET, per robot: depth samples.
pub const DEPTH0_DATA: &str = "depth0/data.csv";
/// DATASET, per robot: planar wheel odometry (format version 3, recorded datasets).
pub const ODOM0_DATA: &str = "odom0/data.csv";
/// DATASET, per robot: range–bearing readings (format version 3, recorded datasets).
pub const RB0_DATA: &str = "rb0/data.csv";
/// DATASET, per robot: the odometry's noise (optional).
pub const ODOM0_SENSOR: &str = "odom0/sensor.yaml";
/// DATASET, per robot: the range–bearing sensor's noise (optional).
pub const RB0_SENSOR: &str = "rb0/sensor.yaml";
/// DATASET, per robot: true state (EuRoC ground truth).
pub const GROUNDTRUTH_DATA: &str = "groundtruth/data.csv";
/// DATASET, per robot: true `T_W_B` at every camera frame.
pub const GROUNDTRUTH_TUM: &str = "groundtruth/trajectory.tum";
/// DATASET, per robot: exact visible-tag labels.
pub const LABELS_VISIBLE: &str = "labels/visible.csv";

/// RESULTS, per robot: estimated `T_W_B` at every camera frame.
pub const TRAJECTORY: &str = "trajectory.tum";
/// RESULTS, per robot: pose covariance at every camera frame.
pub const COVARIANCE: &str = "covariance.csv";
/// RESULTS, per robot: front-end detections.
pub const DETECTIONS: &str = "detections.csv";
/// RESULTS, per robot: data association decisions.
pub const ASSOCIATIONS: &str = "associations.csv";
/// RESULTS, per robot, on request: the associator's predictions.
pub const PREDICTIONS: &str = "predictions.csv";
/// RESULTS: the fused map.
pub const MAP_LANDMARKS: &str = "map/landmarks.csv";
/// RESULTS: one JSON per merge.
pub const MERGES: &str = "merges.jsonl";
/// RESULTS: one JSON per message.
pub const COMM: &str = "comm.jsonl";
/// RESULTS: per-stage timing.
pub const TIMING: &str = "timing.json";
/// RESULTS, per robot: per-frame wall times and map size.
pub const FRAME_TIMING: &str = "timing.csv";
