//! Readers and writers for Nekton's DATASET/ (format version 3; versions 1 and 2 are read too)
//! and RESULTS/ (version 1) directories, and the importers of recorded datasets ([`import`]).
//!
//! This crate owns the on-disk formats of `shared/DESIGN.md` — a contract with outside tools
//! (EuRoC CSV headers, TUM trajectories, Kalibr/EuRoC `sensor.yaml`) — and nothing else: it
//! does not interpret `scenario.toml` or images, and has no geometry beyond nalgebra types.
//!
//! ```text
//! DATASET/                              RESULTS/
//!   manifest.json   (written last)        manifest.json   (written last)
//!   scenario.toml                         <robot>/trajectory.tum
//!   world/landmarks.csv                   <robot>/covariance.csv
//!   comm/links.csv                        <robot>/detections.csv
//!   <robot>/cam0/sensor.yaml              <robot>/associations.csv
//!   <robot>/cam0/data.csv                 <robot>/predictions.csv (optional)
//!   <robot>/cam0/data/<ns>.png            <robot>/timing.csv
//!   <robot>/imu0/sensor.yaml              map/landmarks.csv
//!   <robot>/imu0/data.csv                 merges.jsonl
//!   <robot>/depth0/data.csv               comm.jsonl
//!   <robot>/groundtruth/data.csv          timing.json
//!   <robot>/groundtruth/trajectory.tum
//!   <robot>/labels/visible.csv
//!   <robot>/odom0/data.csv     (version 3, recorded datasets)
//!   <robot>/rb0/data.csv       (version 3, recorded datasets)
//! ```
//! In version 3 the camera, IMU and depth streams are optional (a recorded dataset has
//! odometry and range–bearing instead) and `world/landmarks.csv` may hold points
//! ([`PointLandmarkRow`]); [`DatasetDir::streams`] says what a robot has, and a reader of a
//! stream it lacks says so ([`ErrorKind::MissingStream`]).
//! File names are in [`layout`]. Each CSV/TUM file has a row type implementing [`TableRow`],
//! read and written by the generic [`read_rows`] / [`write_rows`]; the YAML and JSON files have
//! a reader and a writer function each. [`DatasetDir`] / [`ResultsDir`] open a directory (checking
//! `manifest.json`'s format and version) and read its files by robot; [`DatasetWriter`] /
//! [`ResultsWriter`] write one atomically (sibling temporary directory, `manifest.json` last,
//! one rename; an existing destination needs `force`).
//!
//! Writing is deterministic: CSV headers exactly as specified, `,` without spaces, floats in
//! Rust's shortest round-trip form (`{}`), so reading back gives bit-identical values; NaN and
//! infinities are refused. Reading accepts `\n` and `\r\n` and a trailing empty line, and rejects
//! wrong headers, wrong column counts, unparsable or non-finite numbers, out-of-order timestamps
//! (strictly increasing for per-sensor series, non-decreasing where several rows share a
//! timestamp), unknown manifest formats or versions, and quaternions further than 1e-6 from unit
//! norm (closer ones are normalised).
//!
//! Errors ([`Error`]) display as one line, `<path>:<line>:<column>: <message>` when the position
//! is known (1-based; in CSV/TUM files the column is the 1-based field index), else
//! `<path>: <message>`, e.g.
//! ```text
//! DATASET/auv0/imu0/data.csv:12:5: field `a_RS_S_x [m s^-2]`: value "NaN" is not finite
//! DATASET/manifest.json: unsupported format version 4 (this build reads version 1, 2 or 3)
//! ```

pub mod csv;
mod dataset;
mod error;
mod fsutil;
pub mod import;
mod json;
pub mod layout;
mod manifest;
mod results;
mod rows;
mod staging;
mod types;
mod yaml;

pub use csv::{Dialect, Fields, RowWriter, TableRow, TimeOrder, read_rows, write_rows};
pub use dataset::{DatasetDir, DatasetWriter, LandmarkKind, Stream};
pub use error::{Error, ErrorKind, Location, Result};
pub use json::{
    CommRecord, MergeRecord, PerFrameMs, RobotFrames, RunTiming, StageTiming, Timing, read_comm,
    read_merges, read_timing, write_comm, write_merges, write_timing,
};
pub use manifest::{
    DATASET_FORMAT, DATASET_VERSION, DatasetManifest, LinkModel, RESULTS_FORMAT, RESULTS_VERSION,
    Recording, ResultsManifest, check_results_match_dataset, read_dataset_manifest,
    read_results_manifest, write_dataset_manifest, write_results_manifest,
};
pub use results::{ResultsDir, ResultsWriter};
pub use rows::{
    AssociationRow, CameraFrameRow, CovarianceRow, DepthRow, DetectionRow, FrameTimingRow,
    GroundTruthRow, ImuRow, LandmarkRow, LinkRow, MapLandmarkRow, OdometryRow, PointLandmarkRow,
    PredictionRow, RangeBearingRow, Subject, TumRow, VisibleRow,
};
pub use types::{
    AssociationTarget, LandmarkId, LandmarkKey, Nanos, ParseKeyError, QUATERNION_NORM_TOL,
    RESERVED_ROBOT_NAMES, TagId, validate_robot_name,
};
pub use yaml::{
    CameraSensor, DepthSensor, ImuSensor, OdometrySensor, RangeBearingSensor, TRANSFORM_TOL,
    isometry_from_matrix, read_camera_sensor, read_depth_sensor, read_imu_sensor,
    read_odometry_sensor, read_range_bearing_sensor, write_camera_sensor, write_depth_sensor,
    write_imu_sensor,
};
