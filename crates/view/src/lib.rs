//! Nekton runs as [rerun](https://rerun.io) recordings: one `.rrd` file with the dataset's
//! images, each run's detections, predictions and gates, the estimated and true trajectories,
//! the maps and the merges on one timeline, to scrub through in the rerun viewer
//! (`rerun RUN.rrd`). The crate writes with rerun's SDK alone (no viewer is built) and reads
//! its recordings back with rerun's own decoder ([`inspect`]).
//!
//! ## What is in a recording
//! One timeline, `time`: the dataset's clock as a duration (nanoseconds). Under each run's
//! name (its RESULTS/ directory's name, made unique as `nekton eval` does), for every robot:
//!
//! | entity | what |
//! | --- | --- |
//! | `<run>/world` | the display frame D (z up): the frame the first robot's results end in |
//! | `<run>/world/tags` | the true tags (static) |
//! | `<run>/world/map` | the final map (`map/landmarks.csv`), coloured by the robot that mapped each landmark (static) |
//! | `<run>/world/map/ellipsoids` | their 3σ position ellipsoids (static) |
//! | `<run>/world/map/fused` | the landmarks matched in the merges so far, at each merge |
//! | `<run>/world/merge` | an arrow from a to b at each merge |
//! | `<run>/merges` | a text line per merge |
//! | `<run>/world/<robot>/estimate`, `…/truth` | the estimated and the true path (static) |
//! | `<run>/world/<robot>/truth/position` | the true position at each frame |
//! | `<run>/world/<robot>/body` | the estimated pose at each frame |
//! | `<run>/world/<robot>/body/camera` | the camera (mounting and pinhole, static) |
//! | `…/camera/image` | the frame's image (every Nth, as asked; none for `--no-images` data) |
//! | `…/camera/image/detections` | accepted detections: matched (green) or new (blue), labelled with tag id and landmark key |
//! | `…/camera/image/rejects` | rejected detections (red) |
//! | `…/camera/image/predicted` | the landmarks the associator predicted, labelled with key and tag id |
//! | `…/camera/image/gates` | each predicted corner's 99% ellipse |
//! | `<run>/<robot>/pose_nees` | the pose NEES at each frame |
//! | `<run>/<robot>/bytes_sent`, `…/bytes_received` | cumulative bytes at each message |
//!
//! The predictions are the associator's own, read from `predictions.csv` (which `nekton run
//! --predictions`, `--rerun` and the demo write): every landmark it predicted for the frame
//! before associating it, and each corner's gate, the 99% ellipse (χ²₂) of that corner's 2×2
//! block of the innovation covariance the association gated with. For RESULTS/ without
//! `predictions.csv` the view falls back to **re-projections of the final map** through each
//! frame's estimated pose (`trajectory.tum`, `map/landmarks.csv`) for the detections' landmarks,
//! with the first-order spread of that pose's covariance (`covariance.csv`) and the landmark's
//! position variances as gates, and [`ViewSummary::reprojected`] names those runs. Every robot
//! is shown in
//! D: a robot in the same team exactly through the results' common frame; one in another team
//! (never merged) through the known starts, as the evaluator's known-start ATE places it.

mod geometry;
mod inspect;
mod load;
mod record;

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow};
use nekton_dataset::DatasetDir;
use nekton_pipeline::{Observer, Result};

pub use geometry::{
    GATE_POINTS, MapTag, PoseEstimate, PredictedCorner, gate_outline, pose_nees, predict_corners,
};
pub use inspect::{EntityContents, RecordingContents, inspect};
pub use record::TIMELINE;

use load::bad_input;

/// How to record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ViewOptions {
    /// Log every Nth frame's image (1: every image; 0: none). Detections and poses are logged
    /// at every frame.
    pub image_every: usize,
    /// Replace an existing recording at the output path.
    pub force: bool,
}

impl Default for ViewOptions {
    fn default() -> Self {
        Self {
            image_every: 1,
            force: false,
        }
    }
}

/// What [`view`] wrote, counted from the recording as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewSummary {
    /// The recording.
    pub out: PathBuf,
    /// The runs in it, by name.
    pub runs: Vec<String>,
    /// Frames logged (robots × frames with results, summed over the runs).
    pub frames: usize,
    /// Images logged.
    pub images: usize,
    /// Detections drawn.
    pub detections: usize,
    /// Predictions drawn: the associator's (`predictions.csv`), or for runs without it the
    /// detections whose landmark is in the final map.
    pub predictions: usize,
    /// The runs whose predictions are re-projections of the final map (no `predictions.csv`).
    pub reprojected: Vec<String>,
    /// Merges logged.
    pub merges: usize,
    /// Median and 95th percentile of the predicted corners' distance from the detected ones,
    /// px (`None` without predictions): of each match against the prediction the associator
    /// matched it to, or how well the final map and the estimated poses explain the
    /// detections (re-projected runs).
    pub corner_error_px: Option<[f64; 2]>,
    /// Entities in the recording.
    pub entities: usize,
    /// Its size, bytes.
    pub bytes: u64,
}

/// Whether [`view`] may write its recording to `out`: not a directory, and not an existing
/// file unless `force` (bad input otherwise). A caller about to do long work before the view
/// (a run) checks first.
pub fn check_output(out: &Path, force: bool) -> Result<()> {
    if out.is_dir() {
        return Err(nekton_pipeline::Error::BadInput(format!(
            "{}: is a directory",
            out.display()
        )));
    }
    if out.exists() && !force {
        return Err(nekton_pipeline::Error::BadInput(format!(
            "{}: exists (pass --force to replace it)",
            out.display()
        )));
    }
    Ok(())
}

/// Every Nth image the demo's recording keeps: all of them would be some 600 MB.
pub const DEMO_IMAGE_EVERY: usize = 10;

/// The recording of what [`nekton_pipeline::demo`] wrote to `out`: `out/demo.rrd` of
/// `out/dataset` and `out/results`, every [`DEMO_IMAGE_EVERY`]th image, replacing an earlier
/// recording there (as the demo replaces its dataset and results).
pub fn demo_recording(out: &Path, observer: &dyn Observer) -> Result<ViewSummary> {
    let options = ViewOptions {
        image_every: DEMO_IMAGE_EVERY,
        force: true,
    };
    view(
        &out.join("dataset"),
        &[out.join("results")],
        &out.join("demo.rrd"),
        &options,
        observer,
    )
}

/// Writes the recording of `results` (one or more RESULTS/ of `dataset`) to `out`.
///
/// Everything is read and checked before the recording exists; the recording is written
/// under a temporary sibling name (`<out>.tmp-<pid>`), read back, and renamed to `out` only
/// when complete, so `out` is never a half-written file. An existing `out` is an error unless
/// `options.force`.
pub fn view(
    dataset: &Path,
    results: &[PathBuf],
    out: &Path,
    options: &ViewOptions,
    observer: &dyn Observer,
) -> Result<ViewSummary> {
    Ok(write_view(dataset, results, out, options, observer)?)
}

fn write_view(
    dataset: &Path,
    results: &[PathBuf],
    out: &Path,
    options: &ViewOptions,
    observer: &dyn Observer,
) -> anyhow::Result<ViewSummary> {
    if results.is_empty() {
        return Err(bad_input(anyhow!("no RESULTS directory to view")));
    }
    check_output(out, options.force)?;
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let scene = load::read_scene(&ds)?;
    let runs = load::read_runs(&ds, results)?;

    let name = out
        .file_name()
        .ok_or_else(|| bad_input(anyhow!("{}: not a file name", out.display())))?;
    let tmp = out.with_file_name(format!(
        "{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let written = record_to(&tmp, &ds, &scene, &runs, options, observer).and_then(|logged| {
        let contents = inspect(&tmp)
            .map_err(|e| anyhow!("reading back {}: {}", tmp.display(), e.message()))?;
        Ok((logged, contents))
    });
    let (logged, contents) = match written {
        Ok(v) => v,
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            return Err(e);
        }
    };
    fs::rename(&tmp, out)
        .with_context(|| format!("renaming {} to {}", tmp.display(), out.display()))?;
    let bytes = fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    Ok(ViewSummary {
        out: out.to_path_buf(),
        runs: runs.iter().map(|r| r.name.clone()).collect(),
        frames: logged.frames,
        images: logged.images,
        detections: logged.detections,
        predictions: logged.predictions,
        reprojected: logged.reprojected_runs.into_iter().collect(),
        merges: logged.merges,
        corner_error_px: median_p95(logged.corner_errors_px),
        entities: contents.entities.len(),
        bytes,
    })
}

/// The median and the 95th percentile (nearest rank) of `values`.
fn median_p95(mut values: Vec<f64>) -> Option<[f64; 2]> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let rank = |q: f64| {
        #[allow(
            clippy::cast_possible_truncation,
            clippy::cast_sign_loss,
            clippy::cast_precision_loss
        )] // a rank within 0..len
        let i = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len()) - 1;
        values[i]
    };
    Some([rank(0.5), rank(0.95)])
}

fn record_to(
    tmp: &Path,
    ds: &DatasetDir,
    scene: &load::Scene,
    runs: &[load::Run],
    options: &ViewOptions,
    observer: &dyn Observer,
) -> anyhow::Result<record::Logged> {
    let rec = re_sdk::RecordingStreamBuilder::new("nekton")
        .recording_name(ds.manifest().scenario.clone())
        .save(tmp)
        .with_context(|| format!("creating {}", tmp.display()))?;
    let logged = record::log_all(&rec, scene, runs, options, observer)?;
    rec.flush_blocking()
        .with_context(|| format!("writing {}", tmp.display()))?;
    // Writes the file's footer and closes it.
    rec.finalize_deferred_sinks();
    drop(rec);
    Ok(logged)
}
