//! A RESULTS/ directory: [`ResultsDir`] to read one, [`ResultsWriter`] to write one atomically.

use std::fs;
use std::path::{Path, PathBuf};

use crate::csv::{TableRow, read_rows, write_rows};
use crate::dataset::DatasetDir;
use crate::error::{Error, Result};
use crate::json::{
    CommRecord, MergeRecord, Timing, read_comm, read_merges, read_timing, write_comm, write_merges,
    write_timing,
};
use crate::layout::*;
use crate::manifest::{
    ResultsManifest, check_results_match_dataset, read_results_manifest, write_results_manifest,
};
use crate::rows::{
    AssociationRow, CovarianceRow, DetectionRow, FrameTimingRow, MapLandmarkRow, PredictionRow,
    TumRow,
};
use crate::staging::Staging;
use crate::types::validate_robot_name;

/// An opened RESULTS/ directory whose manifest has been checked.
#[derive(Clone, Debug)]
pub struct ResultsDir {
    root: PathBuf,
    manifest: ResultsManifest,
    robots: Vec<String>,
}

impl ResultsDir {
    /// Opens results: reads `manifest.json` (format, version) and lists the robots, which are
    /// the subdirectories with a valid robot name (`map/` is not one), sorted.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let root = path.as_ref().to_path_buf();
        let manifest = read_results_manifest(root.join(MANIFEST))?;
        let mut robots = Vec::new();
        for entry in fs::read_dir(&root).map_err(|e| Error::io(&root, e))? {
            let entry = entry.map_err(|e| Error::io(&root, e))?;
            let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
            if let Some(name) = entry.file_name().to_str()
                && is_dir
                && validate_robot_name(name).is_ok()
            {
                robots.push(name.to_string());
            }
        }
        robots.sort();
        Ok(Self {
            root,
            manifest,
            robots,
        })
    }

    /// The directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The manifest.
    pub fn manifest(&self) -> &ResultsManifest {
        &self.manifest
    }

    /// The robots with a directory, sorted.
    pub fn robots(&self) -> &[String] {
        &self.robots
    }

    /// Checks that these results were computed on `dataset`; the error names both.
    pub fn check_matches(&self, dataset: &DatasetDir) -> Result<()> {
        check_results_match_dataset(&self.manifest, dataset.manifest()).map_err(|mut e| {
            e.path = Some(self.root.join(MANIFEST));
            e
        })
    }

    /// `<root>/<robot>/<file>`, if the robot has a directory.
    pub fn robot_path(&self, robot: &str, file: &str) -> Result<PathBuf> {
        if !self.robots.iter().any(|r| r == robot) {
            return Err(Error::invalid(
                &self.root,
                format!(
                    "no robot {robot:?} in these results (robots: {})",
                    self.robots.join(", ")
                ),
            ));
        }
        Ok(self.root.join(robot).join(file))
    }

    fn robot_rows<R: TableRow>(&self, robot: &str, file: &str) -> Result<Vec<R>> {
        read_rows(self.robot_path(robot, file)?)
    }

    /// `<robot>/trajectory.tum`.
    pub fn read_trajectory(&self, robot: &str) -> Result<Vec<TumRow>> {
        self.robot_rows(robot, TRAJECTORY)
    }

    /// `<robot>/timing.csv` (per-frame wall times and map size).
    pub fn read_frame_timing(&self, robot: &str) -> Result<Vec<FrameTimingRow>> {
        self.robot_rows(robot, FRAME_TIMING)
    }

    /// `<robot>/covariance.csv`.
    pub fn read_covariance(&self, robot: &str) -> Result<Vec<CovarianceRow>> {
        self.robot_rows(robot, COVARIANCE)
    }

    /// `<robot>/detections.csv`.
    pub fn read_detections(&self, robot: &str) -> Result<Vec<DetectionRow>> {
        self.robot_rows(robot, DETECTIONS)
    }

    /// `<robot>/associations.csv`.
    pub fn read_associations(&self, robot: &str) -> Result<Vec<AssociationRow>> {
        self.robot_rows(robot, ASSOCIATIONS)
    }

    /// `<robot>/predictions.csv`, `None` where the run did not write it (it is written on
    /// request only).
    pub fn read_predictions(&self, robot: &str) -> Result<Option<Vec<PredictionRow>>> {
        let path = self.robot_path(robot, PREDICTIONS)?;
        if path.exists() {
            read_rows(path).map(Some)
        } else {
            Ok(None)
        }
    }

    /// `map/landmarks.csv`.
    pub fn read_map_landmarks(&self) -> Result<Vec<MapLandmarkRow>> {
        read_rows(self.root.join(MAP_LANDMARKS))
    }

    /// `merges.jsonl`.
    pub fn read_merges(&self) -> Result<Vec<MergeRecord>> {
        read_merges(self.root.join(MERGES))
    }

    /// `comm.jsonl`.
    pub fn read_comm(&self) -> Result<Vec<CommRecord>> {
        read_comm(self.root.join(COMM))
    }

    /// `timing.json`.
    pub fn read_timing(&self) -> Result<Timing> {
        read_timing(self.root.join(TIMING))
    }
}

/// Writes a RESULTS/ directory atomically, like [`DatasetWriter`](crate::DatasetWriter):
/// a sibling temporary directory, `manifest.json` last, one rename; dropped unfinished, it
/// leaves nothing behind.
#[derive(Debug)]
pub struct ResultsWriter {
    staging: Staging,
}

impl ResultsWriter {
    /// Starts results at `final_path`. If `final_path` exists this fails (naming it and
    /// mentioning `--force`), unless `force`: then the existing directory is replaced at
    /// [`finish`](Self::finish) (only if it is empty or has a `manifest.json`).
    pub fn create(final_path: impl AsRef<Path>, force: bool) -> Result<Self> {
        Ok(Self {
            staging: Staging::create(final_path.as_ref(), force)?,
        })
    }

    /// The temporary directory everything is written to until `finish`.
    pub fn staging_path(&self) -> &Path {
        self.staging.path()
    }

    /// Where the results will be after `finish`.
    pub fn final_path(&self) -> &Path {
        self.staging.final_path()
    }

    fn robot_path(&self, robot: &str, file: &str) -> Result<PathBuf> {
        validate_robot_name(robot).map_err(|m| Error::invalid(self.staging.path(), m))?;
        Ok(self.staging.path().join(robot).join(file))
    }

    /// `<robot>/trajectory.tum`.
    pub fn write_trajectory(&mut self, robot: &str, rows: &[TumRow]) -> Result<()> {
        write_rows(self.robot_path(robot, TRAJECTORY)?, rows)
    }

    /// `<robot>/covariance.csv`.
    pub fn write_covariance(&mut self, robot: &str, rows: &[CovarianceRow]) -> Result<()> {
        write_rows(self.robot_path(robot, COVARIANCE)?, rows)
    }

    /// `<robot>/timing.csv`.
    pub fn write_frame_timing(&mut self, robot: &str, rows: &[FrameTimingRow]) -> Result<()> {
        write_rows(self.robot_path(robot, FRAME_TIMING)?, rows)
    }

    /// `<robot>/detections.csv`.
    pub fn write_detections(&mut self, robot: &str, rows: &[DetectionRow]) -> Result<()> {
        write_rows(self.robot_path(robot, DETECTIONS)?, rows)
    }

    /// `<robot>/associations.csv`.
    pub fn write_associations(&mut self, robot: &str, rows: &[AssociationRow]) -> Result<()> {
        write_rows(self.robot_path(robot, ASSOCIATIONS)?, rows)
    }

    /// `<robot>/predictions.csv`.
    pub fn write_predictions(&mut self, robot: &str, rows: &[PredictionRow]) -> Result<()> {
        write_rows(self.robot_path(robot, PREDICTIONS)?, rows)
    }

    /// `map/landmarks.csv`.
    pub fn write_map_landmarks(&mut self, rows: &[MapLandmarkRow]) -> Result<()> {
        write_rows(self.staging.path().join(MAP_LANDMARKS), rows)
    }

    /// `merges.jsonl`.
    pub fn write_merges(&mut self, records: &[MergeRecord]) -> Result<()> {
        write_merges(self.staging.path().join(MERGES), records)
    }

    /// `comm.jsonl`.
    pub fn write_comm(&mut self, records: &[CommRecord]) -> Result<()> {
        write_comm(self.staging.path().join(COMM), records)
    }

    /// `timing.json`.
    pub fn write_timing(&mut self, timing: &Timing) -> Result<()> {
        write_timing(self.staging.path().join(TIMING), timing)
    }

    /// Writes `manifest.json` last and renames the temporary directory to the final path
    /// (replacing an existing one if the writer was created with `force`).
    pub fn finish(self, manifest: &ResultsManifest) -> Result<ResultsDir> {
        write_results_manifest(self.staging.path().join(MANIFEST), manifest)?;
        let root = self.staging.commit()?;
        ResultsDir::open(root)
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix6, Vector2, Vector3};
    use serde_json::Map;

    use super::*;
    use crate::DatasetWriter;
    use crate::json::{PerFrameMs, StageTiming};
    use crate::manifest::DatasetManifest;
    use crate::rows::test_util::{assert_bit_identical, pose};
    use crate::types::{AssociationTarget, LandmarkKey, Nanos, TagId};

    fn manifest(dataset: &str) -> ResultsManifest {
        let mut config = Map::new();
        config.insert("max_active".into(), 20.into());
        ResultsManifest {
            dataset: dataset.into(),
            config,
        }
    }

    fn key(robot: &str, index: u32) -> LandmarkKey {
        LandmarkKey {
            robot: robot.into(),
            index,
        }
    }

    fn timing() -> Timing {
        let mut timing = Timing::default();
        timing.stages.insert(
            "seif".into(),
            StageTiming {
                frames: 10,
                total_s: 0.5,
                per_frame_ms: PerFrameMs {
                    mean: 50.0,
                    p50: 49.0,
                    p95: 61.5,
                    max: 70.25,
                },
            },
        );
        timing
    }

    fn write_full(dest: &Path) -> ResultsDir {
        let mut w = ResultsWriter::create(dest, false).unwrap();
        for robot in ["auv0", "auv1"] {
            w.write_trajectory(
                robot,
                &[TumRow {
                    timestamp: Nanos(100),
                    world_from_body: pose(1.0),
                }],
            )
            .unwrap();
            w.write_covariance(
                robot,
                &[CovarianceRow {
                    timestamp: Nanos(100),
                    covariance: Matrix6::identity() * 1e-4,
                }],
            )
            .unwrap();
            w.write_detections(
                robot,
                &[DetectionRow {
                    timestamp: Nanos(100),
                    detection: 0,
                    tag_id: TagId(3),
                    corners: [Vector2::new(5.0, 6.0); 4],
                    decision_margin: 80.0,
                    hamming: 0,
                }],
            )
            .unwrap();
            w.write_associations(
                robot,
                &[AssociationRow {
                    timestamp: Nanos(100),
                    detection: 0,
                    landmark_key: AssociationTarget::New(0),
                    method: "id".into(),
                    score: 1.0,
                }],
            )
            .unwrap();
        }
        w.write_map_landmarks(&[MapLandmarkRow {
            landmark_key: key("auv0", 0),
            tag_id: TagId(3),
            world_from_tag: pose(2.0),
            position_variance: Vector3::new(0.01, 0.02, 0.03),
        }])
        .unwrap();
        w.write_merges(&[MergeRecord {
            timestamp: Nanos(100),
            robots: ["auv0".into(), "auv1".into()],
            matched: vec![[key("auv0", 0), key("auv1", 0)]],
            a_from_b: pose(0.5),
            bytes: 150,
            received: vec![key("auv1", 0)],
            revoked: false,
        }])
        .unwrap();
        w.write_comm(&[CommRecord {
            timestamp: Nanos(100),
            from: "auv0".into(),
            to: "auv1".into(),
            bytes: 150,
            kind: "summary".into(),
            delivered: true,
        }])
        .unwrap();
        w.write_timing(&timing()).unwrap();
        w.finish(&manifest("two-auvs")).unwrap()
    }

    #[test]
    fn writes_and_reads_every_file() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("RESULTS");
        write_full(&dest);
        let r = ResultsDir::open(&dest).unwrap();
        assert_eq!(r.robots(), ["auv0", "auv1"], "map/ is not a robot");
        assert_eq!(r.manifest(), &manifest("two-auvs"));
        assert_bit_identical(
            &r.read_trajectory("auv1").unwrap()[0].world_from_body,
            &pose(1.0),
        );
        assert_eq!(
            r.read_covariance("auv0").unwrap()[0].covariance,
            Matrix6::identity() * 1e-4
        );
        assert_eq!(r.read_detections("auv0").unwrap()[0].tag_id, TagId(3));
        assert_eq!(
            r.read_associations("auv1").unwrap()[0].landmark_key,
            AssociationTarget::New(0)
        );
        assert_eq!(
            r.read_map_landmarks().unwrap()[0].landmark_key,
            key("auv0", 0)
        );
        assert_bit_identical(&r.read_merges().unwrap()[0].a_from_b, &pose(0.5));
        assert_eq!(r.read_comm().unwrap()[0].bytes, 150);
        assert_eq!(r.read_timing().unwrap(), timing());
        let msg = r.read_detections("auv5").unwrap_err().to_string();
        assert!(msg.contains("no robot \"auv5\" in these results"), "{msg}");
    }

    #[test]
    fn results_match_their_dataset() {
        let dir = tempfile::tempdir().unwrap();
        let results = write_full(&dir.path().join("RESULTS"));
        let dataset = |name: &str| {
            DatasetWriter::create(dir.path().join(name), false)
                .unwrap()
                .finish(&DatasetManifest {
                    scenario: name.into(),
                    robots: vec!["auv0".into()],
                    generator: "nekton 0.1.0".into(),
                })
                .unwrap()
        };
        assert!(results.check_matches(&dataset("two-auvs")).is_ok());
        let msg = results
            .check_matches(&dataset("three-auvs"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("RESULTS/manifest.json: results were computed on dataset"),
            "{msg}"
        );
        assert!(
            msg.contains("\"two-auvs\"") && msg.contains("\"three-auvs\""),
            "{msg}"
        );
    }

    #[test]
    fn atomic_writer() {
        let dir = tempfile::tempdir().unwrap();
        let dest = dir.path().join("RESULTS");
        {
            let mut w = ResultsWriter::create(&dest, false).unwrap();
            w.write_timing(&timing()).unwrap();
        }
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            0,
            "no final, no temp dir"
        );
        write_full(&dest);
        let msg = ResultsWriter::create(&dest, false).unwrap_err().to_string();
        assert!(
            msg.contains("RESULTS: already exists; pass --force"),
            "{msg}"
        );
        let w = ResultsWriter::create(&dest, true).unwrap();
        let r = w.finish(&manifest("other")).unwrap();
        assert_eq!(r.manifest().dataset, "other");
        assert!(r.robots().is_empty(), "replaced, not merged");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
