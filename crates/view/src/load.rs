//! Everything a recording shows, read from the dataset and the RESULTS before anything is
//! written: a bad file stops the view before the recording exists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow};
use nalgebra::Matrix6;
use nekton_dataset::{
    AssociationRow, CommRecord, DatasetDir, DetectionRow, LandmarkRow, MapLandmarkRow, MergeRecord,
    Nanos, PredictionRow, ResultsDir,
};
use nekton_eval::default_labels;
use nekton_eval::frames::{team_frames, world_from_map};
use nekton_geom::Pose;
use nekton_pipeline::input::camera_rig;

/// Marks an error as the caller's input's fault (exit code 2 in the CLI).
pub(crate) use nekton_pipeline::bad_input;

/// A camera frame of the dataset: its time and its image, if the dataset has images.
pub(crate) struct Frame {
    pub(crate) timestamp: Nanos,
    pub(crate) image: Option<PathBuf>,
}

/// One robot's side of the dataset.
pub(crate) struct RobotTruth {
    pub(crate) name: String,
    pub(crate) rig: nekton_seif::measure::CameraRig,
    pub(crate) frames: Vec<Frame>,
    /// `T_W_B` at every camera frame (`groundtruth/trajectory.tum`).
    pub(crate) world_from_body: BTreeMap<Nanos, Pose>,
    /// `T_W_M` of the robot's own map frame (from its first true pose, as the evaluator).
    pub(crate) world_from_map: Pose,
}

/// The dataset: its robots and the true tags.
pub(crate) struct Scene {
    pub(crate) robots: Vec<RobotTruth>,
    pub(crate) tags: Vec<LandmarkRow>,
    pub(crate) tag_size_m: f64,
}

/// One robot's side of a RESULTS/.
pub(crate) struct RobotRun {
    pub(crate) name: String,
    /// `T_F_B`, F the frame the robot's results end in.
    pub(crate) trajectory: BTreeMap<Nanos, Pose>,
    pub(crate) covariance: BTreeMap<Nanos, Matrix6<f64>>,
    /// The detections of each frame, in `detections.csv`'s order.
    pub(crate) detections: BTreeMap<Nanos, Vec<DetectionRow>>,
    /// `associations.csv` by (frame, detection).
    pub(crate) associations: BTreeMap<(Nanos, u32), AssociationRow>,
    /// `predictions.csv` by frame, where the run wrote it (`nekton run --predictions`).
    pub(crate) predictions: Option<BTreeMap<Nanos, Vec<PredictionRow>>>,
    /// The robot whose map frame F is (the team's first-named member).
    pub(crate) frame_robot: String,
}

/// A RESULTS/ of the scene's dataset.
pub(crate) struct Run {
    pub(crate) name: String,
    pub(crate) robots: Vec<RobotRun>,
    pub(crate) map: Vec<MapLandmarkRow>,
    pub(crate) merges: Vec<MergeRecord>,
    pub(crate) comm: Vec<CommRecord>,
}

/// Reads the dataset (bad input names the file).
pub(crate) fn read_scene(dataset: &DatasetDir) -> anyhow::Result<Scene> {
    let tags = dataset.read_landmarks().map_err(bad_input)?;
    let tag_size_m = match tags.first() {
        Some(t) => t.size_m,
        None => 0.0,
    };
    let mut robots = Vec::new();
    for name in dataset.robots() {
        let rig = camera_rig(dataset, name).map_err(anyhow::Error::new)?;
        let frames = dataset
            .read_camera_frames(name)
            .map_err(bad_input)?
            .into_iter()
            .map(|row| -> anyhow::Result<Frame> {
                let path = dataset.image_path(name, &row.filename).map_err(bad_input)?;
                Ok(Frame {
                    timestamp: row.timestamp,
                    image: path.is_file().then_some(path),
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let truth = dataset.read_groundtruth_tum(name).map_err(bad_input)?;
        let first = dataset
            .read_groundtruth(name)
            .map_err(bad_input)?
            .first()
            .map(|row| Pose::from_isometry(&row.world_from_body))
            .ok_or_else(|| bad_input(anyhow!("{name}/groundtruth/data.csv has no rows")))?;
        robots.push(RobotTruth {
            name: name.clone(),
            rig,
            frames,
            world_from_body: truth
                .iter()
                .map(|r| (r.timestamp, Pose::from_isometry(&r.world_from_body)))
                .collect(),
            world_from_map: world_from_map(&first),
        });
    }
    Ok(Scene {
        robots,
        tags,
        tag_size_m,
    })
}

/// Reads each RESULTS/ (all of the dataset's robots must be there), named as `nekton eval`
/// names runs: by directory name, made unique.
pub(crate) fn read_runs(dataset: &DatasetDir, paths: &[PathBuf]) -> anyhow::Result<Vec<Run>> {
    let dirs = paths
        .iter()
        .map(|p| open_results(p, dataset))
        .collect::<anyhow::Result<Vec<_>>>()?;
    default_labels(&dirs)
        .into_iter()
        .zip(&dirs)
        .map(|(name, dir)| {
            read_run(dataset, dir, name)
                .with_context(|| format!("reading {}", dir.root().display()))
        })
        .collect()
}

fn open_results(path: &Path, dataset: &DatasetDir) -> anyhow::Result<ResultsDir> {
    let dir = ResultsDir::open(path).map_err(bad_input)?;
    dir.check_matches(dataset).map_err(bad_input)?;
    for robot in dataset.robots() {
        if !dir.robots().contains(robot) {
            return Err(bad_input(anyhow!(
                "{}: no results for robot {robot:?} of the dataset (it has {:?})",
                path.display(),
                dir.robots()
            )));
        }
    }
    Ok(dir)
}

fn read_run(dataset: &DatasetDir, dir: &ResultsDir, name: String) -> anyhow::Result<Run> {
    let merges = dir.read_merges().map_err(bad_input)?;
    let frame_of = team_frames(dataset.robots(), &merges);
    let mut robots = Vec::new();
    for robot in dataset.robots() {
        let trajectory = dir
            .read_trajectory(robot)
            .map_err(bad_input)?
            .iter()
            .map(|r| (r.timestamp, Pose::from_isometry(&r.world_from_body)))
            .collect();
        let covariance = dir
            .read_covariance(robot)
            .map_err(bad_input)?
            .into_iter()
            .map(|r| (r.timestamp, r.covariance))
            .collect();
        let mut detections: BTreeMap<Nanos, Vec<DetectionRow>> = BTreeMap::new();
        for row in dir.read_detections(robot).map_err(bad_input)? {
            detections.entry(row.timestamp).or_default().push(row);
        }
        let associations = dir
            .read_associations(robot)
            .map_err(bad_input)?
            .into_iter()
            .map(|r| ((r.timestamp, r.detection), r))
            .collect();
        let predictions = dir.read_predictions(robot).map_err(bad_input)?.map(|rows| {
            let mut by_frame: BTreeMap<Nanos, Vec<PredictionRow>> = BTreeMap::new();
            for row in rows {
                by_frame.entry(row.timestamp).or_default().push(row);
            }
            by_frame
        });
        robots.push(RobotRun {
            name: robot.clone(),
            trajectory,
            covariance,
            detections,
            associations,
            predictions,
            frame_robot: frame_of
                .get(robot)
                .cloned()
                .unwrap_or_else(|| robot.clone()),
        });
    }
    Ok(Run {
        name,
        robots,
        map: dir.read_map_landmarks().map_err(bad_input)?,
        merges,
        comm: dir.read_comm().map_err(bad_input)?,
    })
}
