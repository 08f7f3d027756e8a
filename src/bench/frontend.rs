//! `nekton bench frontend`.

use std::path::Path;
use std::time::Instant;

use anyhow::Context as _;
use serde_json::{Value, json};

use super::{machine, quantile, write_json};

/// Frames timed by `bench frontend`.
const FRONTEND_FRAMES: usize = 30;

/// `nekton bench frontend DATASET`: the raw apriltag detect call against the whole front-end
/// (grey conversion, detection, pose, rejection) per frame on the same images, at 1 and 2
/// detector threads; and recall and corner error against the labels at decimation 1, 1.5, 2.
pub(crate) fn bench_frontend(dataset: &Path, out: &Path) -> anyhow::Result<Value> {
    use nekton_frontend::{Detector, DetectorConfig, Frontend, FrontendConfig, GrayImage};
    let ds = nekton_dataset::DatasetDir::open(dataset).map_err(crate::cli::bad_input)?;
    let robot = ds
        .robots()
        .first()
        .cloned()
        .ok_or_else(|| anyhow::anyhow!("no robot"))?;
    let camera = crate::run::camera_rig(&ds, &robot)?.camera;
    let tag_size = crate::run::dataset_scenario(&ds).map_or(0.25, |s| s.tags.size_m);
    let labels = ds
        .read_visible_labels(&robot)
        .map_err(crate::cli::bad_input)?;
    let mut frames = Vec::new();
    for f in ds
        .read_camera_frames(&robot)
        .map_err(crate::cli::bad_input)?
        .into_iter()
        .take(FRONTEND_FRAMES)
    {
        let path = ds
            .image_path(&robot, &f.filename)
            .map_err(crate::cli::bad_input)?;
        let img = image::open(&path).with_context(|| format!("reading {}", path.display()))?;
        frames.push((f.timestamp.0, img));
    }
    let sorted = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v
    };
    let mut rows = Vec::new();
    let mut medians = std::collections::BTreeMap::new();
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
                let best = dets
                    .iter()
                    .filter(|d| d.id.0 == l.tag_id.0)
                    .map(|d| {
                        (0..4)
                            .map(|i| (d.corners[i] - l.corners[i]).norm_squared())
                            .sum::<f64>()
                            / 4.0
                    })
                    .fold(f64::MAX, f64::min);
                if best < 9.0 {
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
    let report = json!({
        "bench": "frontend",
        "machine": machine(),
        "dataset": ds.manifest().scenario,
        "robot": robot,
        "rows": rows,
        "ratios": {
            "frontend_over_raw": medians["frontend_1t"] / medians["raw_detect_1t"],
            "frontend_over_raw_2t": medians["frontend_2t"] / medians["raw_detect_2t"],
        },
        "not_measured": "roi_speedup and roi_recall_ratio: prediction-guided detection is not implemented",
    });
    write_json(out, &report)?;
    Ok(report)
}
