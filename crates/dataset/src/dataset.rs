//! A DATASET/ directory: [`DatasetDir`] to read one, [`DatasetWriter`] to write one atomically.
//! The streams of recorded datasets (format version 3) are in [`recorded`].

mod recorded;

pub use recorded::{LandmarkKind, Stream};

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::csv::{TableRow, read_rows, write_rows};
use crate::error::{Error, Result};
use crate::fsutil::{read_text, write_file};
use crate::layout::*;
use crate::manifest::{
    DatasetManifest, Recording, read_dataset_manifest_version, write_dataset_manifest_with,
};
use crate::rows::{
    CameraFrameRow, DepthRow, GroundTruthRow, ImuRow, LandmarkRow, LinkRow, TumRow, VisibleRow,
    VisibleRowV1,
};
use crate::staging::Staging;
use crate::types::validate_robot_name;
use crate::yaml::{
    CameraSensor, DepthSensor, ImuSensor, read_camera_sensor, read_depth_sensor, read_imu_sensor,
    write_camera_sensor, write_depth_sensor, write_imu_sensor,
};

/// An opened DATASET/ directory whose manifest has been checked.
#[derive(Clone, Debug)]
pub struct DatasetDir {
    root: PathBuf,
    manifest: DatasetManifest,
    /// The format version its manifest declares (files are read in that version's layout).
    version: u64,
    /// The manifest's `recording`: set for a recorded (imported) dataset.
    recording: Option<Recording>,
}

impl DatasetDir {
    /// Opens a dataset: reads `manifest.json` and checks its format, version and robot names.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let root = path.as_ref().to_path_buf();
        let read = read_dataset_manifest_version(root.join(MANIFEST))?;
        Ok(Self {
            root,
            manifest: read.manifest,
            version: read.version,
            recording: read.recording,
        })
    }

    /// The format version the dataset was written in (1, 2 or 3).
    pub fn format_version(&self) -> u64 {
        self.version
    }

    /// Where a recorded (imported) dataset came from, its time epoch and link model; `None`
    /// for a generated dataset.
    pub fn recording(&self) -> Option<&Recording> {
        self.recording.as_ref()
    }

    /// The directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The manifest.
    pub fn manifest(&self) -> &DatasetManifest {
        &self.manifest
    }

    /// The robots, in manifest order.
    pub fn robots(&self) -> &[String] {
        &self.manifest.robots
    }

    /// `<root>/<robot>/<file>`, if the manifest lists `robot`.
    pub fn robot_path(&self, robot: &str, file: &str) -> Result<PathBuf> {
        if !self.manifest.robots.iter().any(|r| r == robot) {
            return Err(Error::invalid(
                self.root.join(MANIFEST),
                format!(
                    "no robot {robot:?} in this dataset (robots: {})",
                    self.manifest.robots.join(", ")
                ),
            ));
        }
        Ok(self.root.join(robot).join(file))
    }

    fn robot_rows<R: TableRow>(&self, robot: &str, file: &str) -> Result<Vec<R>> {
        self.robot_file(robot, file, read_rows)
    }

    /// Reads `<robot>/<file>` with `read`; a file missing because the robot has no such
    /// stream at all says so and lists the streams it has.
    fn robot_file<T>(
        &self,
        robot: &str,
        file: &str,
        read: impl FnOnce(PathBuf) -> Result<T>,
    ) -> Result<T> {
        let path = self.robot_path(robot, file)?;
        read(path).map_err(|e| self.explain_missing(robot, file, e))
    }

    /// `scenario.toml`, as text (this crate does not interpret it).
    pub fn read_scenario_toml(&self) -> Result<String> {
        read_text(&self.root.join(SCENARIO))
    }

    /// `world/landmarks.csv` of a dataset with tags (a file of point landmarks is an error
    /// saying so: read it with [`read_point_landmarks`](Self::read_point_landmarks)).
    pub fn read_landmarks(&self) -> Result<Vec<LandmarkRow>> {
        read_rows(self.root.join(WORLD_LANDMARKS)).map_err(recorded::explain_landmark_kind)
    }

    /// `comm/links.csv`.
    pub fn read_links(&self) -> Result<Vec<LinkRow>> {
        read_rows(self.root.join(COMM_LINKS))
    }

    /// `<robot>/cam0/sensor.yaml`.
    pub fn read_camera_sensor(&self, robot: &str) -> Result<CameraSensor> {
        self.robot_file(robot, CAM0_SENSOR, read_camera_sensor)
    }

    /// `<robot>/cam0/data.csv`.
    pub fn read_camera_frames(&self, robot: &str) -> Result<Vec<CameraFrameRow>> {
        self.robot_rows(robot, CAM0_DATA)
    }

    /// The path of image `filename` (a [`CameraFrameRow::filename`]): `<robot>/cam0/data/<filename>`.
    pub fn image_path(&self, robot: &str, filename: &str) -> Result<PathBuf> {
        let dir = self.robot_path(robot, CAM0_IMAGES)?;
        check_file_name(&dir, filename)?;
        Ok(dir.join(filename))
    }

    /// `<robot>/imu0/sensor.yaml`.
    pub fn read_imu_sensor(&self, robot: &str) -> Result<ImuSensor> {
        self.robot_file(robot, IMU0_SENSOR, read_imu_sensor)
    }

    /// `<robot>/depth0/sensor.yaml`, `None` when the dataset has none (the file is optional;
    /// one that exists and does not parse is an error).
    pub fn read_depth_sensor(&self, robot: &str) -> Result<Option<DepthSensor>> {
        self.optional_sensor(robot, DEPTH0_SENSOR, read_depth_sensor)
    }

    /// An optional per-robot `sensor.yaml` (`file`, a layout constant) read by `read`: `None`
    /// when absent, an error when it exists and does not parse.
    pub(crate) fn optional_sensor<T>(
        &self,
        robot: &str,
        file: &str,
        read: fn(PathBuf) -> Result<T>,
    ) -> Result<Option<T>> {
        let path = self.robot_path(robot, file)?;
        if path.exists() {
            read(path).map(Some)
        } else {
            Ok(None)
        }
    }

    /// `<robot>/imu0/data.csv`.
    pub fn read_imu(&self, robot: &str) -> Result<Vec<ImuRow>> {
        self.robot_rows(robot, IMU0_DATA)
    }

    /// `<robot>/depth0/data.csv`.
    pub fn read_depth(&self, robot: &str) -> Result<Vec<DepthRow>> {
        self.robot_rows(robot, DEPTH0_DATA)
    }

    /// `<robot>/groundtruth/data.csv`.
    pub fn read_groundtruth(&self, robot: &str) -> Result<Vec<GroundTruthRow>> {
        self.robot_rows(robot, GROUNDTRUTH_DATA)
    }

    /// `<robot>/groundtruth/trajectory.tum`.
    pub fn read_groundtruth_tum(&self, robot: &str) -> Result<Vec<TumRow>> {
        self.robot_rows(robot, GROUNDTRUTH_TUM)
    }

    /// `<robot>/labels/visible.csv` (a version-1 file reads with `in_image_fraction` = 1).
    pub fn read_visible_labels(&self, robot: &str) -> Result<Vec<VisibleRow>> {
        if self.version == 1 {
            let rows: Vec<VisibleRowV1> = self.robot_rows(robot, LABELS_VISIBLE)?;
            return Ok(rows.into_iter().map(|r| r.0).collect());
        }
        self.robot_rows(robot, LABELS_VISIBLE)
    }
}

/// An image file name must stay inside `cam0/data/`.
fn check_file_name(dir: &Path, name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name != "."
        && name != ".."
        && !name
            .chars()
            .any(|c| c == '/' || c == '\\' || c.is_control());
    if ok {
        Ok(())
    } else {
        Err(Error::invalid(
            dir,
            format!("{name:?} is not a plain file name"),
        ))
    }
}

/// Writes a DATASET/ directory atomically: everything goes to a sibling temporary directory,
/// [`DatasetWriter::finish`] writes `manifest.json` last and renames it into place. Dropping an
/// unfinished writer removes the temporary directory.
#[derive(Debug)]
pub struct DatasetWriter {
    staging: Staging,
    robots_written: BTreeSet<String>,
}

impl DatasetWriter {
    /// Starts a dataset at `final_path`. If `final_path` exists this fails (naming it and
    /// mentioning `--force`), unless `force`: then the existing directory is replaced at
    /// [`finish`](Self::finish) (only if it is empty or has a `manifest.json`).
    pub fn create(final_path: impl AsRef<Path>, force: bool) -> Result<Self> {
        Ok(Self {
            staging: Staging::create(final_path.as_ref(), force)?,
            robots_written: BTreeSet::new(),
        })
    }

    /// The temporary directory everything is written to until `finish`.
    pub fn staging_path(&self) -> &Path {
        self.staging.path()
    }

    /// Where the dataset will be after `finish`.
    pub fn final_path(&self) -> &Path {
        self.staging.final_path()
    }

    fn robot_path(&mut self, robot: &str, file: &str) -> Result<PathBuf> {
        validate_robot_name(robot).map_err(|m| Error::invalid(self.staging.path(), m))?;
        self.robots_written.insert(robot.to_string());
        Ok(self.staging.path().join(robot).join(file))
    }

    /// `scenario.toml`, verbatim.
    pub fn write_scenario_toml(&mut self, text: &str) -> Result<()> {
        write_file(&self.staging.path().join(SCENARIO), text.as_bytes())
    }

    /// `world/landmarks.csv`.
    pub fn write_landmarks(&mut self, rows: &[LandmarkRow]) -> Result<()> {
        write_rows(self.staging.path().join(WORLD_LANDMARKS), rows)
    }

    /// `comm/links.csv`.
    pub fn write_links(&mut self, rows: &[LinkRow]) -> Result<()> {
        write_rows(self.staging.path().join(COMM_LINKS), rows)
    }

    /// `<robot>/cam0/sensor.yaml`.
    pub fn write_camera_sensor(&mut self, robot: &str, sensor: &CameraSensor) -> Result<()> {
        write_camera_sensor(self.robot_path(robot, CAM0_SENSOR)?, sensor)
    }

    /// `<robot>/cam0/data.csv`.
    pub fn write_camera_frames(&mut self, robot: &str, rows: &[CameraFrameRow]) -> Result<()> {
        write_rows(self.robot_path(robot, CAM0_DATA)?, rows)
    }

    /// Creates `<robot>/cam0/data/` in the temporary directory and returns it, for a renderer
    /// that writes its images itself.
    pub fn image_dir(&mut self, robot: &str) -> Result<PathBuf> {
        let dir = self.robot_path(robot, CAM0_IMAGES)?;
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(dir)
    }

    /// Writes one encoded image (PNG bytes) as `<robot>/cam0/data/<filename>`.
    pub fn write_image(&mut self, robot: &str, filename: &str, bytes: &[u8]) -> Result<()> {
        let dir = self.robot_path(robot, CAM0_IMAGES)?;
        check_file_name(&dir, filename)?;
        write_file(&dir.join(filename), bytes)
    }

    /// `<robot>/imu0/sensor.yaml`.
    pub fn write_imu_sensor(&mut self, robot: &str, sensor: &ImuSensor) -> Result<()> {
        write_imu_sensor(self.robot_path(robot, IMU0_SENSOR)?, sensor)
    }

    /// `<robot>/depth0/sensor.yaml`.
    pub fn write_depth_sensor(&mut self, robot: &str, sensor: &DepthSensor) -> Result<()> {
        write_depth_sensor(self.robot_path(robot, DEPTH0_SENSOR)?, sensor)
    }

    /// `<robot>/imu0/data.csv`.
    pub fn write_imu(&mut self, robot: &str, rows: &[ImuRow]) -> Result<()> {
        write_rows(self.robot_path(robot, IMU0_DATA)?, rows)
    }

    /// `<robot>/depth0/data.csv`.
    pub fn write_depth(&mut self, robot: &str, rows: &[DepthRow]) -> Result<()> {
        write_rows(self.robot_path(robot, DEPTH0_DATA)?, rows)
    }

    /// `<robot>/groundtruth/data.csv`.
    pub fn write_groundtruth(&mut self, robot: &str, rows: &[GroundTruthRow]) -> Result<()> {
        write_rows(self.robot_path(robot, GROUNDTRUTH_DATA)?, rows)
    }

    /// `<robot>/groundtruth/trajectory.tum`.
    pub fn write_groundtruth_tum(&mut self, robot: &str, rows: &[TumRow]) -> Result<()> {
        write_rows(self.robot_path(robot, GROUNDTRUTH_TUM)?, rows)
    }

    /// `<robot>/labels/visible.csv`.
    pub fn write_visible_labels(&mut self, robot: &str, rows: &[VisibleRow]) -> Result<()> {
        write_rows(self.robot_path(robot, LABELS_VISIBLE)?, rows)
    }

    /// Writes `manifest.json` last and renames the temporary directory to the final path
    /// (replacing an existing one if the writer was created with `force`). Every robot written
    /// to must be listed in `manifest.robots`.
    pub fn finish(self, manifest: &DatasetManifest) -> Result<DatasetDir> {
        self.finish_with(manifest, None)
    }

    /// [`finish`](Self::finish) for a recorded (imported) dataset: the manifest also gets its
    /// `recording`.
    pub fn finish_recorded(
        self,
        manifest: &DatasetManifest,
        recording: &Recording,
    ) -> Result<DatasetDir> {
        self.finish_with(manifest, Some(recording))
    }

    fn finish_with(
        self,
        manifest: &DatasetManifest,
        recording: Option<&Recording>,
    ) -> Result<DatasetDir> {
        let manifest_path = self.staging.path().join(MANIFEST);
        if let Some(robot) = self
            .robots_written
            .iter()
            .find(|r| !manifest.robots.contains(r))
        {
            return Err(Error::invalid(
                &manifest_path,
                format!("robot {robot:?} has files but is not listed in the manifest's robots"),
            ));
        }
        write_dataset_manifest_with(&manifest_path, manifest, recording)?;
        let root = self.staging.commit()?;
        DatasetDir::open(root)
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use nalgebra::{Matrix4, Vector2, Vector3};

    use super::*;
    use crate::rows::test_util::{assert_bit_identical, pose};
    use crate::types::{LandmarkId, Nanos, TagId};

    fn manifest() -> DatasetManifest {
        DatasetManifest {
            scenario: "two-auvs".into(),
            robots: vec!["auv0".into(), "auv1".into()],
            generator: "nekton 0.1.0".into(),
        }
    }

    fn imu_rows() -> Vec<ImuRow> {
        (1..4)
            .map(|i| ImuRow {
                timestamp: Nanos(i * 5_000_000),
                gyro: Vector3::new(0.01, -0.02, 1e-3 * i as f64),
                accel: Vector3::new(0.0, 0.0, 9.81),
            })
            .collect()
    }

    fn camera() -> CameraSensor {
        CameraSensor {
            comment: "cam0".into(),
            body_from_sensor: pose(2.0).to_homogeneous(),
            rate_hz: 10.0,
            resolution: [640, 480],
            intrinsics: [381.4, 381.4, 320.0, 240.0],
            distortion_coefficients: [-0.1, 0.01, 0.0, 0.0],
        }
    }

    fn imu_sensor() -> ImuSensor {
        ImuSensor {
            comment: "imu0".into(),
            body_from_sensor: Matrix4::identity(),
            rate_hz: 200.0,
            gyroscope_noise_density: 1.7e-4,
            gyroscope_random_walk: 1.9e-5,
            accelerometer_noise_density: 2.0e-3,
            accelerometer_random_walk: 3.0e-3,
            gyroscope_bias_init_sigma: Some(5e-4),
            accelerometer_bias_init_sigma: Some(1e-2),
        }
    }

    /// Writes one of every file and returns the finished dataset.
    fn write_full(dest: &Path) -> DatasetDir {
        let mut w = DatasetWriter::create(dest, false).unwrap();
        w.write_scenario_toml("name = \"two-auvs\"\n").unwrap();
        w.write_landmarks(&[LandmarkRow {
            landmark: LandmarkId(0),
            tag_id: TagId(4),
            size_m: 0.25,
            world_from_tag: pose(1.0),
        }])
        .unwrap();
        w.write_links(&[LinkRow {
            timestamp: Nanos(0),
            from: "auv0".into(),
            to: "auv1".into(),
            range_m: 10.0,
            strength: 0.6,
            delivered: true,
        }])
        .unwrap();
        for robot in ["auv0", "auv1"] {
            w.write_camera_sensor(robot, &camera()).unwrap();
            w.write_camera_frames(
                robot,
                &[CameraFrameRow {
                    timestamp: Nanos(100_000_000),
                    filename: "100000000.png".into(),
                }],
            )
            .unwrap();
            w.write_image(robot, "100000000.png", b"\x89PNG").unwrap();
            w.write_imu_sensor(robot, &imu_sensor()).unwrap();
            w.write_imu(robot, &imu_rows()).unwrap();
            w.write_depth(
                robot,
                &[DepthRow {
                    timestamp: Nanos(7),
                    depth_m: 7.5,
                }],
            )
            .unwrap();
            w.write_groundtruth(
                robot,
                &[GroundTruthRow {
                    timestamp: Nanos(7),
                    world_from_body: pose(3.0),
                    velocity: Vector3::new(0.4, 0.0, 0.0),
                    gyro_bias: Vector3::zeros(),
                    accel_bias: Vector3::zeros(),
                }],
            )
            .unwrap();
            w.write_groundtruth_tum(
                robot,
                &[TumRow {
                    timestamp: Nanos(100_000_000),
                    world_from_body: pose(3.0),
                }],
            )
            .unwrap();
            w.write_visible_labels(
                robot,
                &[VisibleRow {
                    timestamp: Nanos(100_000_000),
                    landmark: LandmarkId(0),
                    tag_id: TagId(4),
                    corners: [Vector2::new(1.0, 2.0); 4],
                    distance_m: 2.5,
                    visible_fraction: 0.4,
                    in_image_fraction: 0.5,
                }],
            )
            .unwrap();
        }
        w.finish(&manifest()).unwrap()
    }

    #[test]
    fn writes_and_reads_every_file() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let ds = write_full(&dest);
        assert_eq!(ds.robots(), ["auv0", "auv1"]);
        let ds = DatasetDir::open(&dest).unwrap();
        assert_eq!(ds.manifest(), &manifest());
        assert_eq!(ds.read_scenario_toml().unwrap(), "name = \"two-auvs\"\n");
        assert_eq!(ds.read_landmarks().unwrap()[0].tag_id, TagId(4));
        assert!(ds.read_links().unwrap()[0].delivered);
        assert_bit_identical(&ds.read_camera_sensor("auv1").unwrap(), &camera());
        assert_bit_identical(&ds.read_imu_sensor("auv1").unwrap(), &imu_sensor());
        assert_bit_identical(&ds.read_imu("auv0").unwrap(), &imu_rows());
        let frames = ds.read_camera_frames("auv0").unwrap();
        let image = ds.image_path("auv0", &frames[0].filename).unwrap();
        assert_eq!(fs::read(image).unwrap(), b"\x89PNG");
        assert_eq!(ds.read_depth("auv0").unwrap()[0].depth_m, 7.5);
        assert_bit_identical(
            &ds.read_groundtruth("auv0").unwrap()[0].world_from_body,
            &pose(3.0),
        );
        assert_bit_identical(
            &ds.read_groundtruth_tum("auv1").unwrap()[0].world_from_body,
            &pose(3.0),
        );
        let labels = ds.read_visible_labels("auv1").unwrap();
        assert_eq!(labels.len(), 1);
        assert_eq!(labels[0].in_image_fraction, 0.5);
        assert_eq!(ds.format_version(), 3);
    }

    /// A version-1 dataset (no `in_image_fraction` column) still opens, and its labels read as
    /// wholly inside the image, which is what version 1 listed.
    #[test]
    fn reads_version_1_labels() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let ds = write_full(&dest);
        let mut row = ds.read_visible_labels("auv0").unwrap()[0].clone();
        let manifest = fs::read_to_string(dest.join(MANIFEST)).unwrap();
        fs::write(
            dest.join(MANIFEST),
            manifest.replace("\"version\": 3", "\"version\": 1"),
        )
        .unwrap();
        let labels = dest.join("auv0").join(LABELS_VISIBLE);
        write_rows(&labels, &[VisibleRowV1(row.clone())]).unwrap();
        let text = fs::read_to_string(&labels).unwrap();
        assert!(
            text.starts_with(&format!("{}\n", VisibleRowV1::header())),
            "{text}"
        );
        let ds = DatasetDir::open(&dest).unwrap();
        assert_eq!(ds.format_version(), 1);
        row.in_image_fraction = 1.0;
        assert_eq!(ds.read_visible_labels("auv0").unwrap(), [row]);
        // A version-2 (or 3) reader would refuse the 13-column file: the version decides the layout.
        fs::write(dest.join(MANIFEST), manifest).unwrap();
        let msg = DatasetDir::open(&dest)
            .unwrap()
            .read_visible_labels("auv0")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("visible.csv:1"), "{msg}");
    }

    #[test]
    fn unknown_robot_and_missing_file_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let ds = write_full(&dest);
        let msg = ds.read_imu("auv9").unwrap_err().to_string();
        assert!(msg.contains("manifest.json: no robot \"auv9\""), "{msg}");
        fs::remove_file(dest.join("auv1/depth0/data.csv")).unwrap();
        let msg = ds.read_depth("auv1").unwrap_err().to_string();
        assert!(msg.contains("auv1/depth0/data.csv: missing file"), "{msg}");
        assert!(ds.image_path("auv0", "../x.png").is_err());
    }

    #[test]
    fn unfinished_writer_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        {
            let mut w = DatasetWriter::create(&dest, false).unwrap();
            w.write_imu("auv0", &imu_rows()).unwrap();
            assert!(w.staging_path().exists());
        }
        assert!(!dest.exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            0,
            "temp dir removed"
        );
    }

    #[test]
    fn finish_creates_the_directory_with_manifest_last() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let mut w = DatasetWriter::create(&dest, false).unwrap();
        w.write_imu("auv0", &imu_rows()).unwrap();
        assert!(!w.staging_path().join(MANIFEST).exists());
        assert!(!dest.exists());
        w.finish(&manifest()).unwrap();
        assert!(dest.join(MANIFEST).is_file());
        assert!(dest.join("auv0/imu0/data.csv").is_file());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "only DATASET left"
        );
    }

    #[test]
    fn existing_destination_needs_force() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        write_full(&dest);
        let msg = DatasetWriter::create(&dest, false).unwrap_err().to_string();
        assert!(msg.contains("DATASET: already exists"), "{msg}");
        assert!(msg.contains("--force"), "{msg}");

        let mut w = DatasetWriter::create(&dest, true).unwrap();
        w.write_scenario_toml("name = \"replaced\"\n").unwrap();
        let mut m = manifest();
        m.scenario = "replaced".into();
        let ds = w.finish(&m).unwrap();
        assert_eq!(ds.manifest().scenario, "replaced");
        assert!(!dest.join("auv0").exists(), "old contents are gone");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1, "no leftovers");
    }

    #[test]
    fn finish_rejects_unlisted_robot() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("DATASET");
        let mut w = DatasetWriter::create(&dest, false).unwrap();
        w.write_imu("auv7", &imu_rows()).unwrap();
        let msg = w.finish(&manifest()).unwrap_err().to_string();
        assert!(
            msg.contains("robot \"auv7\" has files but is not listed"),
            "{msg}"
        );
        assert!(!dest.exists());
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn writer_rejects_bad_robot_name() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = DatasetWriter::create(dir.path().join("D"), false).unwrap();
        let msg = w.write_imu("../x", &imu_rows()).unwrap_err().to_string();
        assert!(msg.contains("robot name \"../x\""), "{msg}");
    }
}
