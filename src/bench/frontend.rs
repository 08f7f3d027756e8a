//! `nekton bench frontend`.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;
use serde_json::{Value, json};

use super::{machine, quantile, write_json};

/// Frames timed by `bench frontend` (the ROI comparison runs over all of the robot's frames:
/// the filter needs the whole sequence).
const FRONTEND_FRAMES: usize = 30;

/// A labelled tag counts as found when a detection of its id has corners within this RMS
/// distance of the label's, pixels (3 px: a detection, not a precision test).
const MATCH_RMS_PX: f64 = 3.0;

/// The mean squared corner distance of the best detection of `label`'s id, when within
/// [`MATCH_RMS_PX`].
fn label_match<'a>(
    detections: impl Iterator<Item = &'a nekton_frontend::Detection>,
    label: &nekton_dataset::VisibleRow,
) -> Option<f64> {
    let best = detections
        .filter(|d| d.id.0 == label.tag_id.0)
        .map(|d| {
            (0..4)
                .map(|i| (d.corners[i] - label.corners[i]).norm_squared())
                .sum::<f64>()
                / 4.0
        })
        .fold(f64::MAX, f64::min);
    (best < MATCH_RMS_PX * MATCH_RMS_PX).then_some(best)
}

/// `nekton bench frontend DATASET`: the raw apriltag detect call against the whole front-end
/// (grey conversion, detection, pose, rejection) per frame on the same images, at 1 and 2
/// detector threads; recall and corner error against the labels at decimation 1, 1.5, 2; and
/// prediction-guided (ROI) against full-frame front-end on every frame of the first robot,
/// with the predictions of the SEIF running over the same frames ([`bench_roi`]).
pub(crate) fn bench_frontend(dataset: &Path, out: &Path) -> anyhow::Result<Value> {
    use nekton_frontend::{Detector, DetectorConfig, Frontend, FrontendConfig, GrayImage};
    let ds = nekton_dataset::DatasetDir::open(dataset).map_err(crate::errors::bad_input)?;
    let robot = ds
        .robots()
        .first()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("no robot"))?;
    let camera = nekton_pipeline::input::camera_rig(&ds, &robot)?.camera;
    let tag_size = nekton_pipeline::input::dataset_scenario(&ds)?.map_or(0.25, |s| s.tags.size_m);
    let labels = ds
        .read_visible_labels(&robot)
        .map_err(crate::errors::bad_input)?;
    let mut frames = Vec::new();
    for f in ds
        .read_camera_frames(&robot)
        .map_err(crate::errors::bad_input)?
        .into_iter()
        .take(FRONTEND_FRAMES)
    {
        let path = ds
            .image_path(&robot, &f.filename)
            .map_err(crate::errors::bad_input)?;
        let img = image::open(&path).with_context(|| format!("reading {}", path.display()))?;
        frames.push((f.timestamp.0, img));
    }
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let mut rows = Vec::new();
    let mut medians = BTreeMap::new();
    for threads in [1u32, 2] {
        let detector_cfg = DetectorConfig {
            threads,
            ..DetectorConfig::default()
        };
        let mut raw = Detector::new(detector_cfg.clone())?;
        let mut fe = Frontend::new(
            camera,
            FrontendConfig {
                detector: detector_cfg,
                tag_size_m: tag_size,
                ..Default::default()
            },
        )?;
        let (mut raw_ms, mut fe_ms) = (Vec::new(), Vec::new());
        for (_, img) in &frames {
            let grey = GrayImage::from_dynamic(img)?;
            let start = Instant::now();
            raw.detect(&grey)?;
            raw_ms.push(start.elapsed().as_secs_f64() * 1e3);
            let start = Instant::now();
            let grey = GrayImage::from_dynamic(img)?;
            fe.process(&grey)?;
            fe_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
        for (name, v) in [
            (format!("raw_detect_{threads}t"), sorted(raw_ms)),
            (format!("frontend_{threads}t"), sorted(fe_ms)),
        ] {
            medians.insert(name.clone(), quantile(&v, 0.5));
            rows.push(json!({"name": name, "frames": v.len(), "median_ms": quantile(&v, 0.5), "p95_ms": quantile(&v, 0.95)}));
        }
    }
    let mut accuracy = Vec::new();
    for decimate in [1.0f32, 1.5, 2.0] {
        let mut det = Detector::new(DetectorConfig {
            quad_decimate: decimate,
            ..DetectorConfig::default()
        })?;
        let (mut found, mut total, mut sq) = (0usize, 0usize, 0.0);
        let mut ms = Vec::new();
        for (t, img) in &frames {
            let grey = GrayImage::from_dynamic(img)?;
            let start = Instant::now();
            let dets = det.detect(&grey)?;
            ms.push(start.elapsed().as_secs_f64() * 1e3);
            for l in labels
                .iter()
                .filter(|l| l.timestamp.0 == *t && l.visible_fraction > 0.999)
            {
                total += 1;
                if let Some(best) = label_match(dets.iter(), l) {
                    found += 1;
                    sq += best;
                }
            }
        }
        let ms = sorted(ms);
        accuracy.push(json!({
            "name": format!("decimate_{decimate}"),
            "quad_decimate": decimate,
            "median_ms": quantile(&ms, 0.5),
            "p95_ms": quantile(&ms, 0.95),
            "labels": total,
            "recall": if total == 0 { 0.0 } else { found as f64 / total as f64 },
            "corner_rms_px": if found == 0 { 0.0 } else { (sq / found as f64).sqrt() },
        }));
    }
    rows.extend(accuracy);
    let roi = bench_roi(&ds, &robot, tag_size)?;
    rows.extend(roi.rows);
    let report = json!({
        "bench": "frontend",
        "machine": machine(),
        "dataset": ds.manifest().scenario,
        "robot": robot,
        "rows": rows,
        "ratios": {
            "frontend_over_raw": medians["frontend_1t"] / medians["raw_detect_1t"],
            "frontend_over_raw_2t": medians["frontend_2t"] / medians["raw_detect_2t"],
            "roi_speedup": roi.full_mean_ms / roi.guided_mean_ms,
            "roi_speedup_with_prediction": roi.full_mean_ms / (roi.guided_mean_ms + roi.predict_mean_ms),
            "roi_recall_ratio": roi.recall_ratio,
        },
        "roi": roi.detail,
    });
    write_json(out, &report)?;
    Ok(report)
}

/// What [`bench_roi`] measured.
struct RoiBench {
    rows: Vec<Value>,
    full_mean_ms: f64,
    guided_mean_ms: f64,
    predict_mean_ms: f64,
    recall_ratio: f64,
    detail: Value,
}

/// Per-frame times and label counts of one way of detecting.
#[derive(Default)]
struct Tally {
    ms: Vec<f64>,
    labels: usize,
    found: usize,
    /// Sum of the found tags' mean squared corner errors, px².
    sq: f64,
}

impl Tally {
    fn count(
        &mut self,
        dets: &[nekton_frontend::Detection],
        labels: &[&nekton_dataset::VisibleRow],
    ) {
        for l in labels {
            self.labels += 1;
            if let Some(sq) = label_match(dets.iter(), l) {
                self.found += 1;
                self.sq += sq;
            }
        }
    }

    fn recall(&self) -> f64 {
        if self.labels == 0 {
            0.0
        } else {
            self.found as f64 / self.labels as f64
        }
    }

    fn mean_ms(&self) -> f64 {
        self.ms.iter().sum::<f64>() / self.ms.len().max(1) as f64
    }

    fn row(&self, name: &str) -> Value {
        let mut v = self.ms.clone();
        v.sort_by(f64::total_cmp);
        json!({
            "name": name,
            "frames": v.len(),
            "mean_ms": self.mean_ms(),
            "median_ms": quantile(&v, 0.5),
            "p95_ms": quantile(&v, 0.95),
            "labels": self.labels,
            "recall": self.recall(),
            "corner_rms_px": if self.found == 0 { 0.0 } else { (self.sq / self.found as f64).sqrt() },
        })
    }
}

/// All detections of a front-end frame, accepted or not (recall is the detector's).
fn all_detections(out: &nekton_frontend::FrameOutput) -> Vec<nekton_frontend::Detection> {
    out.accepted
        .iter()
        .map(|m| m.detection)
        .chain(out.rejected.iter().map(|(d, _)| *d))
        .collect()
}

/// Prediction-guided against full-frame detection on every frame of `robot`: the SEIF runs
/// over the robot's IMU, depth and frames (JCBB association, as `nekton run`'s default),
/// and at each frame, once the filter is propagated to it, the same image goes through
/// `Frontend::process` (full frame) and `Frontend::process_guided` (ROIs around the filter's
/// prediction of every mapped tag in view, full frame every `full_frame_period` frames or when
/// the prediction is poor), each timed. The filter is fed the guided detections (closed loop,
/// as a run with ROI detection would be); the full-frame search only reads the same image.
/// Recall of each against the fully visible labels of the same frames.
fn bench_roi(
    ds: &nekton_dataset::DatasetDir,
    robot: &str,
    tag_size: f64,
) -> anyhow::Result<RoiBench> {
    use nekton_frontend::{
        AssociationConfig, Frontend, FrontendConfig, GrayImage, Method, Observed, RoiConfig,
        RoiPlanner, Target, associate,
    };
    use nekton_seif::backend::TagObservation;

    use nekton_seif::stepper;
    use nekton_seif::{Backend, Seif, SeifConfig};

    // `nekton run`'s defaults: 0.5 px corner noise, the sensor files' depth noise and bias priors.
    let nekton_pipeline::input::RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
        ..
    } = nekton_pipeline::input::robot_sensors(ds, robot, 0.5)?;
    let labels = ds
        .read_visible_labels(robot)
        .map_err(crate::errors::bad_input)?;
    let mut frames = Vec::new();
    for f in ds
        .read_camera_frames(robot)
        .map_err(crate::errors::bad_input)?
    {
        let path = ds
            .image_path(robot, &f.filename)
            .map_err(crate::errors::bad_input)?;
        let grey = GrayImage::open(&path).with_context(|| format!("reading {}", path.display()))?;
        frames.push((f.timestamp.0, grey));
    }
    let times: Vec<u64> = frames.iter().map(|(t, _)| *t).collect();
    let fe_config = FrontendConfig {
        tag_size_m: tag_size,
        ..FrontendConfig::default()
    };
    let mut full_fe = Frontend::new(rig.camera, fe_config.clone())?;
    let mut guided_fe = Frontend::new(rig.camera, fe_config)?;
    let roi_config = RoiConfig::default();
    let mut planner = RoiPlanner::new(roi_config.clone())?;

    let (nav, p0) = stepper::initial_state(&first_imu, depth.first().map(|d| d.1), &cfg);
    let mut backend = Seif::new(SeifConfig::default(), nav, &p0);
    let assoc_cfg = AssociationConfig::default();
    // Landmark keys handed out as `nekton run` does.
    let mut book = nekton_pipeline::association::KeyBook::default();
    let (mut full, mut guided, mut predict_ms) = (Tally::default(), Tally::default(), Vec::new());
    let mut reasons: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut roi_area = Vec::new();
    // Pixels each way searched, over all frames: the full-frame search reads every pixel of
    // every frame; the guided one its ROIs, plus the whole frame where it searched in full
    // (planned, or again after a missed tag).
    let (mut full_pixels, mut guided_pixels) = (0u64, 0u64);
    let mut failure: Option<anyhow::Error> = None;
    let frame_pixels = u64::from(rig.camera.width) * u64::from(rig.camera.height);
    let image_area = frame_pixels as f64;
    let mut observe = |i: usize, backend: &mut dyn Backend| -> Vec<TagObservation> {
        let (t, grey) = &frames[i];
        let visible: Vec<&nekton_dataset::VisibleRow> = labels
            .iter()
            .filter(|l| l.timestamp.0 == *t && l.visible_fraction > 0.999)
            .collect();
        let start = Instant::now();
        let full_out = full_fe.process(grey);
        full.ms.push(start.elapsed().as_secs_f64() * 1e3);
        let start = Instant::now();
        let prediction =
            nekton_pipeline::predict::predict_in_view(backend, &rig, book.tags(), tag_size);
        predict_ms.push(start.elapsed().as_secs_f64() * 1e3);
        let start = Instant::now();
        let guided_out = guided_fe.process_guided(grey, &mut planner, &prediction.candidates);
        guided.ms.push(start.elapsed().as_secs_f64() * 1e3);
        let (full_out, guided_out) = match (full_out, guided_out) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(e), _) | (_, Err(e)) => {
                failure.get_or_insert(e.into());
                return Vec::new();
            }
        };
        full.count(&all_detections(&full_out), &visible);
        guided.count(&all_detections(&guided_out.output), &visible);
        let name = guided_out.full_frame.map_or("rois", |r| r.as_str());
        *reasons.entry(name).or_default() += 1;
        full_pixels += frame_pixels;
        guided_pixels += guided_out.roi_area_px
            + if guided_out.full_frame.is_some() {
                frame_pixels
            } else {
                0
            };
        if guided_out.full_frame.is_none() {
            roi_area.push(guided_out.roi_area_px as f64 / image_area);
        }
        // JCBB association of the guided detections, as `nekton run`'s default.
        let accepted = &guided_out.output.accepted;
        let observed: Vec<Observed> = accepted.iter().map(Observed::from).collect();
        let predictor =
            nekton_pipeline::predict::predict(backend, &rig, book.tags(), &observed, tag_size);
        let decisions = associate(
            Method::Jcbb,
            &observed,
            &predictor,
            cfg.noise.corner_px,
            &assoc_cfg,
        );
        let mut observations = Vec::new();
        for d in decisions {
            let m = &accepted[d.detection];
            let key = match d.target {
                Target::Existing(key) => key,
                Target::New => book.add(m.detection.id.0, None),
                Target::Reject => continue,
            };
            let s = nekton_pipeline::detection::downward_solution(&m.pose);
            observations.push(TagObservation {
                key,
                size_m: tag_size,
                corners: m.corners,
                camera_from_tag: s.camera_from_tag,
                camera_from_tag_cov: s.covariance,
            });
        }
        observations
    };
    stepper::run_with(
        &mut backend,
        &rig,
        &imu,
        &depth,
        &times,
        &cfg,
        &|_| {},
        &mut observe,
    );
    if let Some(e) = failure {
        return Err(e.context(format!("{robot}: front-end in the ROI benchmark")));
    }
    let predict_mean_ms = predict_ms.iter().sum::<f64>() / predict_ms.len().max(1) as f64;
    let recall_ratio = if full.recall() > 0.0 {
        guided.recall() / full.recall()
    } else {
        0.0
    };
    let mut predict_sorted = predict_ms.clone();
    predict_sorted.sort_by(f64::total_cmp);
    let rows = vec![
        full.row("full_frame_frontend"),
        guided.row("roi_guided_frontend"),
        json!({
            "name": "roi_prediction",
            "frames": predict_sorted.len(),
            "mean_ms": predict_mean_ms,
            "median_ms": quantile(&predict_sorted, 0.5),
            "p95_ms": quantile(&predict_sorted, 0.95),
        }),
    ];
    let mean_area = roi_area.iter().sum::<f64>() / roi_area.len().max(1) as f64;
    let detail = json!({
        "frames": times.len(),
        "filter": "seif, jcbb association, fed the guided detections",
        "timed": "whole front-end per frame (detection, pose, rejection); roi_speedup is the ratio of mean times, the filter's prediction (roi_prediction row) not included; roi_speedup_with_prediction includes it",
        "config": serde_json::to_value(&roi_config)?,
        "frames_by_search": reasons,
        "mean_roi_area_fraction": mean_area,
        "full_frame_pixels_searched": full_pixels,
        "roi_pixels_searched": guided_pixels,
        "roi_pixels_searched_fraction": guided_pixels as f64 / full_pixels.max(1) as f64,
        "full_frame_recall": full.recall(),
        "roi_recall": guided.recall(),
    });
    Ok(RoiBench {
        rows,
        full_mean_ms: full.mean_ms(),
        guided_mean_ms: guided.mean_ms(),
        predict_mean_ms,
        recall_ratio,
        detail,
    })
}
