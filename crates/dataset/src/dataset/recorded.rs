//! The streams of recorded datasets (format version 3): reading and writing `odom0/`, `rb0/`
//! and point landmarks, which streams a robot has, and errors that say which are missing.

use std::path::PathBuf;

use super::{DatasetDir, DatasetWriter};
use crate::csv::{TableRow, read_rows, write_rows};
use crate::error::{Error, ErrorKind, Result};
use crate::layout::*;
use crate::rows::{LandmarkRow, OdometryRow, PointLandmarkRow, RangeBearingRow, Subject};

/// A per-robot stream: a directory of `<robot>/` (datasets/FORMAT.md, DATASET/).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stream {
    /// `cam0/`: camera calibration, frames and images.
    Cam0,
    /// `imu0/`: IMU noise model and samples.
    Imu0,
    /// `depth0/`: depth samples.
    Depth0,
    /// `odom0/`: planar wheel odometry.
    Odom0,
    /// `rb0/`: range–bearing readings.
    Rb0,
    /// `groundtruth/`: true poses.
    GroundTruth,
    /// `labels/`: exact tag labels.
    Labels,
}

impl Stream {
    /// Every stream, in the order FORMAT.md lists them.
    pub const ALL: [Stream; 7] = [
        Self::Cam0,
        Self::Imu0,
        Self::Depth0,
        Self::Odom0,
        Self::Rb0,
        Self::GroundTruth,
        Self::Labels,
    ];

    /// The stream's directory under `<robot>/`.
    pub fn dir(self) -> &'static str {
        match self {
            Self::Cam0 => "cam0",
            Self::Imu0 => "imu0",
            Self::Depth0 => "depth0",
            Self::Odom0 => "odom0",
            Self::Rb0 => "rb0",
            Self::GroundTruth => "groundtruth",
            Self::Labels => "labels",
        }
    }

    /// The stream a per-robot file (a `layout` constant) belongs to.
    fn of_file(file: &str) -> Option<Self> {
        let dir = file.split('/').next()?;
        Self::ALL.into_iter().find(|s| s.dir() == dir)
    }
}

/// What `world/landmarks.csv` holds, told by its header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LandmarkKind {
    /// Tags with poses ([`LandmarkRow`]).
    Tags,
    /// Points with their truth's σ ([`PointLandmarkRow`]).
    Points,
}

impl DatasetDir {
    /// The streams `robot` has (its stream directories that exist), in [`Stream::ALL`] order.
    pub fn streams(&self, robot: &str) -> Result<Vec<Stream>> {
        let dir = self.robot_path(robot, "")?;
        Ok(Stream::ALL
            .into_iter()
            .filter(|s| dir.join(s.dir()).is_dir())
            .collect())
    }

    /// Whether this is a recorded dataset: every robot has `odom0/` and `rb0/` and no camera
    /// (what `nekton import` writes; `nekton run` and `nekton eval` then take the planar,
    /// point-landmark path).
    pub fn is_recorded(&self) -> bool {
        !self.robots().is_empty()
            && self.robots().iter().all(|r| {
                self.has_stream(r, Stream::Odom0)
                    && self.has_stream(r, Stream::Rb0)
                    && !self.has_stream(r, Stream::Cam0)
            })
    }

    /// Whether `robot` has `stream` (an unknown robot has none).
    pub fn has_stream(&self, robot: &str, stream: Stream) -> bool {
        self.robot_path(robot, stream.dir())
            .is_ok_and(|dir| dir.is_dir())
    }

    /// What `world/landmarks.csv` holds, from its first line.
    pub fn landmark_kind(&self) -> Result<LandmarkKind> {
        let path = self.root.join(WORLD_LANDMARKS);
        let text = crate::fsutil::read_text(&path)?;
        let header = text.lines().next().unwrap_or("").trim_end_matches('\r');
        if header == LandmarkRow::header() {
            Ok(LandmarkKind::Tags)
        } else if header == PointLandmarkRow::header() {
            Ok(LandmarkKind::Points)
        } else {
            Err(Error::at(
                &path,
                1,
                1,
                ErrorKind::Invalid(format!(
                    "header {header:?} is neither the tags' {:?} nor the points' {:?}",
                    LandmarkRow::header(),
                    PointLandmarkRow::header()
                )),
            ))
        }
    }

    /// `world/landmarks.csv` of a dataset with point landmarks (a file of tags is an error
    /// saying so).
    pub fn read_point_landmarks(&self) -> Result<Vec<PointLandmarkRow>> {
        read_rows(self.root.join(WORLD_LANDMARKS)).map_err(explain_landmark_kind)
    }

    /// `<robot>/odom0/sensor.yaml`, None when the file is absent (it is optional).
    pub fn read_odometry_sensor(&self, robot: &str) -> Result<Option<crate::OdometrySensor>> {
        self.optional_sensor(robot, ODOM0_SENSOR, crate::read_odometry_sensor)
    }

    /// `<robot>/rb0/sensor.yaml`, None when the file is absent (it is optional).
    pub fn read_range_bearing_sensor(
        &self,
        robot: &str,
    ) -> Result<Option<crate::RangeBearingSensor>> {
        self.optional_sensor(robot, RB0_SENSOR, crate::read_range_bearing_sensor)
    }

    /// `<robot>/odom0/data.csv`.
    pub fn read_odometry(&self, robot: &str) -> Result<Vec<OdometryRow>> {
        self.robot_rows(robot, ODOM0_DATA)
    }

    /// `<robot>/rb0/data.csv`; a robot subject that is not one of the manifest's robots, or
    /// is the observing robot itself, is an error at its line.
    pub fn read_range_bearing(&self, robot: &str) -> Result<Vec<RangeBearingRow>> {
        let rows: Vec<RangeBearingRow> = self.robot_rows(robot, RB0_DATA)?;
        // Line numbers: the header is line 1 and every row is one line.
        for (i, row) in rows.iter().enumerate() {
            let Subject::Robot(name) = &row.subject else {
                continue;
            };
            let problem = if name == robot {
                Some(format!("robot {robot:?} cannot observe itself"))
            } else if !self.robots().contains(name) {
                Some(format!(
                    "no robot {name:?} in this dataset (robots: {})",
                    self.robots().join(", ")
                ))
            } else {
                None
            };
            if let Some(message) = problem {
                let kind = ErrorKind::Invalid(format!("field `subject`: {message}"));
                return Err(Error::at(self.robot_path(robot, RB0_DATA)?, i + 2, 2, kind));
            }
        }
        Ok(rows)
    }

    /// Replaces a "missing file" of a robot without that stream by one that says so and
    /// lists the streams the robot has.
    pub(super) fn explain_missing(&self, robot: &str, file: &str, err: Error) -> Error {
        let (ErrorKind::MissingFile, Some(stream)) = (&err.kind, Stream::of_file(file)) else {
            return err;
        };
        if self.has_stream(robot, stream) {
            return err;
        }
        let present = match self.streams(robot) {
            Ok(streams) if !streams.is_empty() => streams
                .iter()
                .map(|s| format!("{}/", s.dir()))
                .collect::<Vec<_>>()
                .join(", "),
            _ => "none".to_string(),
        };
        Error {
            kind: ErrorKind::MissingStream {
                robot: robot.to_string(),
                stream: format!("{}/", stream.dir()),
                present,
            },
            ..err
        }
    }
}

/// A landmarks file read as the other kind: says which kind it holds.
pub(super) fn explain_landmark_kind(err: Error) -> Error {
    let ErrorKind::WrongHeader { found, .. } = &err.kind else {
        return err;
    };
    let message = if found == PointLandmarkRow::header() {
        "this dataset's landmarks are points (a recorded dataset), not tags"
    } else if found == LandmarkRow::header() {
        "this dataset's landmarks are tags, not points"
    } else {
        return err;
    };
    Error {
        kind: ErrorKind::Invalid(message.to_string()),
        ..err
    }
}

impl DatasetWriter {
    fn robot_table<R: TableRow>(&mut self, robot: &str, file: &str, rows: &[R]) -> Result<()> {
        let path: PathBuf = self.robot_path(robot, file)?;
        write_rows(path, rows)
    }

    /// `world/landmarks.csv` with point landmarks.
    pub fn write_point_landmarks(&mut self, rows: &[PointLandmarkRow]) -> Result<()> {
        write_rows(self.staging.path().join(WORLD_LANDMARKS), rows)
    }

    /// `<robot>/odom0/data.csv`.
    pub fn write_odometry(&mut self, robot: &str, rows: &[OdometryRow]) -> Result<()> {
        self.robot_table(robot, ODOM0_DATA, rows)
    }

    /// `<robot>/rb0/data.csv`.
    pub fn write_range_bearing(&mut self, robot: &str, rows: &[RangeBearingRow]) -> Result<()> {
        self.robot_table(robot, RB0_DATA, rows)
    }
}

#[cfg(test)]
mod tests {
    use std::fs;
    use std::path::Path;

    use nalgebra::{Isometry3, Vector3};

    use super::*;
    use crate::manifest::{DatasetManifest, LinkModel, Recording};
    use crate::rows::{LinkRow, TumRow};
    use crate::types::{LandmarkId, Nanos};

    fn recording() -> Recording {
        Recording {
            source: "hand-made".into(),
            importer: "test".into(),
            epoch_unix_ns: 1_248_444_187_156_000_000,
            links: LinkModel {
                range_m: 5.0,
                ..crate::import::mrclam::Options::default().links
            },
        }
    }

    /// A recorded dataset of two robots: odometry, range–bearing, ground truth, point
    /// landmarks and links, and neither cam0 nor imu0.
    fn write_recorded(dest: &Path) -> DatasetDir {
        let mut w = DatasetWriter::create(dest, false).unwrap();
        w.write_point_landmarks(&[PointLandmarkRow {
            landmark: LandmarkId(6),
            code: 63,
            position: Vector3::new(0.5, -4.25, 0.0),
            sigma: Vector3::new(4.57e-5, 2.7395e-4, 0.0),
        }])
        .unwrap();
        w.write_links(&[LinkRow {
            timestamp: Nanos(0),
            from: "robot1".into(),
            to: "robot2".into(),
            range_m: 3.0,
            strength: 0.98,
            delivered: true,
        }])
        .unwrap();
        for (robot, other) in [("robot1", "robot2"), ("robot2", "robot1")] {
            w.write_odometry(
                robot,
                &[OdometryRow {
                    timestamp: Nanos(0),
                    v_mps: 0.086,
                    w_radps: -0.398,
                }],
            )
            .unwrap();
            w.write_range_bearing(
                robot,
                &[
                    RangeBearingRow {
                        timestamp: Nanos(10),
                        subject: Subject::Landmark(LandmarkId(6)),
                        range_m: 2.0,
                        bearing_rad: 0.1,
                    },
                    RangeBearingRow {
                        timestamp: Nanos(10),
                        subject: Subject::Robot(other.into()),
                        range_m: 3.0,
                        bearing_rad: -0.2,
                    },
                ],
            )
            .unwrap();
            w.write_groundtruth_tum(
                robot,
                &[TumRow {
                    timestamp: Nanos(0),
                    world_from_body: Isometry3::identity(),
                }],
            )
            .unwrap();
        }
        let manifest = DatasetManifest {
            scenario: "recorded".into(),
            robots: vec!["robot1".into(), "robot2".into()],
            generator: "test".into(),
        };
        w.finish_recorded(&manifest, &recording()).unwrap()
    }

    #[test]
    fn recorded_dataset_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        write_recorded(&dest);
        let ds = DatasetDir::open(&dest).unwrap();
        assert_eq!(ds.format_version(), 3);
        assert_eq!(ds.recording(), Some(&recording()));
        assert_eq!(ds.landmark_kind().unwrap(), LandmarkKind::Points);
        assert_eq!(ds.read_point_landmarks().unwrap()[0].code, 63);
        assert_eq!(ds.read_odometry("robot2").unwrap()[0].v_mps, 0.086);
        let rb = ds.read_range_bearing("robot1").unwrap();
        assert_eq!(rb[1].subject, Subject::Robot("robot2".into()));
        assert_eq!(
            ds.streams("robot1").unwrap(),
            [Stream::Odom0, Stream::Rb0, Stream::GroundTruth]
        );
        assert!(!ds.has_stream("robot1", Stream::Cam0));
        assert!(!ds.has_stream("robot9", Stream::Odom0));
    }

    /// A reader of a stream the dataset does not have gets one line naming the robot, the
    /// stream and what it has instead (no panic, nothing assumed).
    #[test]
    fn missing_camera_and_imu_are_named_with_what_is_there() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let ds = write_recorded(&dest);
        let cases = [
            ds.read_camera_sensor("robot1").unwrap_err().to_string(),
            ds.read_camera_frames("robot1").unwrap_err().to_string(),
            ds.read_imu_sensor("robot1").unwrap_err().to_string(),
            ds.read_imu("robot2").unwrap_err().to_string(),
            ds.read_groundtruth("robot2").unwrap_err().to_string(),
            ds.read_visible_labels("robot2").unwrap_err().to_string(),
        ];
        for msg in &cases {
            assert_eq!(msg.lines().count(), 1, "{msg}");
            assert!(msg.contains(": missing file"), "{msg}");
        }
        assert!(
            cases[0].contains(
                "robot1/cam0/sensor.yaml: missing file: robot1 has no cam0/ stream (it has \
                 odom0/, rb0/, groundtruth/)"
            ),
            "{}",
            cases[0]
        );
        // groundtruth/ is there, only its EuRoC data.csv is not: a plain missing file.
        assert!(
            cases[4].ends_with("robot2/groundtruth/data.csv: missing file"),
            "{}",
            cases[4]
        );
        let msg = ds.read_landmarks().unwrap_err().to_string();
        assert!(
            msg.contains("world/landmarks.csv:1:2: this dataset's landmarks are points"),
            "{msg}"
        );
    }

    #[test]
    fn range_bearing_of_an_unknown_robot_or_itself_is_an_error_at_its_line() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let ds = write_recorded(&dest);
        let path = dest.join("robot1").join(RB0_DATA);
        let header = RangeBearingRow::header();
        fs::write(&path, format!("{header}\n1,6,1,0\n2,robot7,1,0\n")).unwrap();
        let msg = ds.read_range_bearing("robot1").unwrap_err().to_string();
        assert!(
            msg.contains("rb0/data.csv:3:2: field `subject`: no robot \"robot7\""),
            "{msg}"
        );
        fs::write(&path, format!("{header}\n1,robot1,1,0\n")).unwrap();
        let msg = ds.read_range_bearing("robot1").unwrap_err().to_string();
        assert!(msg.contains(":2:2: field `subject`: robot \"robot1\" cannot observe itself"));
    }

    #[test]
    fn a_recording_in_an_old_version_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        write_recorded(&dest);
        let path = dest.join(MANIFEST);
        let text = fs::read_to_string(&path).unwrap();
        fs::write(&path, text.replace("\"version\": 3", "\"version\": 2")).unwrap();
        let msg = DatasetDir::open(&dest).unwrap_err().to_string();
        assert!(msg.contains("`recording` needs format version 3"), "{msg}");
    }
}
