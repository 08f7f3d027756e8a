//! The front-end stage: tag detections of each frame, from AprilTag on the images or from the
//! dataset's labels plus noise, and `nekton detect` (the front-end alone).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Matrix6, Vector2, Vector3};
use nekton_dataset::{DatasetDir, DetectionRow, Nanos, TagId, VisibleRow};
use nekton_frontend::{
    Frontend, FrontendConfig, GrayImage, PoseConfig, PoseSolution, TagPose, estimate_tag_pose,
};
use nekton_geom::Pose;
use nekton_scenario::rng::gaussian;
use nekton_seif::measure::CameraRig;

use crate::error::bad_input;
use crate::observer::Observer;
use crate::options::*;

/// One detection of one frame, whichever front-end made it.
#[derive(Debug, Clone, PartialEq)]
pub struct Detected {
    /// The decoded tag id.
    pub tag_id: u32,
    /// Corners in the image, pixels, in the tag's corner order (datasets/FORMAT.md).
    pub corners: [Vector2<f64>; 4],
    /// AprilTag's decision margin (0 for labels).
    pub decision_margin: f64,
    /// Bits corrected in decoding (0 for labels).
    pub hamming: u32,
    /// PnP pose (camera from tag) and its covariance; `None` when the front-end rejected the
    /// detection (it is recorded, never associated).
    pub pose: Option<(Pose, Matrix6<f64>)>,
}

/// The IPPE solution to initialise a landmark from. Where the planar ambiguity leaves two
/// (the corners cannot tell them apart), take the one whose tag plane is closer to parallel to
/// the image plane: a downward camera sees seabed tags nearly fronto-parallel, and the mirror
/// solution is tilted by about twice the viewing angle. Measured on tiny's labels with 0.5 px
/// noise: mean initial rotation error 5.8° → 4.0°, worst 68° → 44°, and the rotation NEES of the
/// PnP covariance 22 → 4.7 (3 expected).
pub fn downward_solution(pose: &TagPose) -> PoseSolution {
    let facing = |s: &PoseSolution| (s.camera_from_tag.rotation * Vector3::z()).z;
    match pose.alternative {
        Some(alt) if facing(&alt) > facing(&pose.best) => alt,
        _ => pose.best,
    }
}

/// The labels front-end: the dataset's exact corners of the tags whole in the image, plus
/// seeded Gaussian noise.
fn label_frames(
    ds: &DatasetDir,
    robot: &str,
    opts: &RunOptions,
    rig: &CameraRig,
    tag_size: f64,
) -> anyhow::Result<BTreeMap<u64, Vec<Detected>>> {
    let labels = ds.read_visible_labels(robot).map_err(bad_input)?;
    let mut rng = nekton_scenario::rng::stream(opts.seed, &format!("run.labels/{robot}"));
    let pose_cfg = PoseConfig {
        corner_sigma_px: opts.label_noise_px.max(1e-3),
        ..PoseConfig::default()
    };
    let mut out: BTreeMap<u64, Vec<Detected>> = BTreeMap::new();
    // Only tags whole in the image: a label cut by the edge has corners outside it, which no
    // detector reports (and skipping them before drawing keeps the noise of the others).
    for l in labels.into_iter().filter(VisibleRow::is_whole_in_image) {
        let corners = l.corners.map(|c| {
            c + Vector2::new(gaussian(&mut rng), gaussian(&mut rng)) * opts.label_noise_px
        });
        let pose = estimate_tag_pose(&rig.camera, &corners, tag_size, &pose_cfg)?.map(|p| {
            let s = downward_solution(&p);
            (s.camera_from_tag, s.covariance)
        });
        out.entry(l.timestamp.0).or_default().push(Detected {
            tag_id: l.tag_id.0,
            corners,
            decision_margin: 0.0,
            hamming: 0,
            pose,
        });
    }
    Ok(out)
}

/// The front-end's accepted (with the downward IPPE solution) and rejected detections.
pub fn detected(out: &nekton_frontend::FrameOutput) -> Vec<Detected> {
    out.accepted
        .iter()
        .map(|m| Detected {
            tag_id: m.detection.id.0,
            corners: m.corners,
            decision_margin: m.detection.decision_margin,
            hamming: m.detection.hamming,
            pose: {
                let s = downward_solution(&m.pose);
                Some((s.camera_from_tag, s.covariance))
            },
        })
        .chain(out.rejected.iter().map(|(d, _)| Detected {
            tag_id: d.id.0,
            corners: d.corners,
            decision_margin: d.decision_margin,
            hamming: d.hamming,
            pose: None,
        }))
        .collect()
}

/// What a front-end made of one robot's frames.
pub(crate) struct FrontendOutput {
    pub(crate) per_frame: Vec<(u64, Vec<Detected>)>,
    pub(crate) frontend_ms: Vec<f64>,
    pub(crate) skipped_frames: usize,
}

/// Runs the front-end over every camera frame of `robot`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_frontend(
    ds: &DatasetDir,
    robot: &str,
    kind: FrontendKind,
    opts: &RunOptions,
    rig: &CameraRig,
    tag_size: f64,
    cam_frames: &[nekton_dataset::CameraFrameRow],
    observer: &dyn Observer,
) -> anyhow::Result<FrontendOutput> {
    let mut frontend_ms = Vec::new();
    let mut skipped_frames = 0;
    let mut per_frame: Vec<(u64, Vec<Detected>)> = Vec::new();
    match kind {
        FrontendKind::Labels => {
            let start = Instant::now();
            let mut labels = label_frames(ds, robot, opts, rig, tag_size)?;
            let ms = start.elapsed().as_secs_f64() * 1e3 / cam_frames.len().max(1) as f64;
            for f in cam_frames {
                per_frame.push((
                    f.timestamp.0,
                    labels.remove(&f.timestamp.0).unwrap_or_default(),
                ));
                frontend_ms.push(ms);
            }
        }
        FrontendKind::Apriltag => {
            let config = FrontendConfig {
                tag_size_m: tag_size,
                despeckle_radius_px: opts.despeckle_px,
                flatten_radius_px: opts.flatten_px,
                ..FrontendConfig::default()
            };
            let mut fe = Frontend::new(rig.camera, config)?;
            let task = format!("{robot}/detect");
            for (i, f) in cam_frames.iter().enumerate() {
                observer.progress(&task, i as f64 / cam_frames.len() as f64);
                let start = Instant::now();
                let path: PathBuf = ds.image_path(robot, &f.filename).map_err(bad_input)?;
                let dets = match GrayImage::open(&path).and_then(|img| fe.process(&img)) {
                    Ok(out) => detected(&out),
                    Err(e) => {
                        observer
                            .warning(&format!("{robot}: skipping frame {}: {e}", f.timestamp.0));
                        fe.skip_frame();
                        skipped_frames += 1;
                        Vec::new()
                    }
                };
                frontend_ms.push(start.elapsed().as_secs_f64() * 1e3);
                per_frame.push((f.timestamp.0, dets));
            }
        }
    }

    Ok(FrontendOutput {
        per_frame,
        frontend_ms,
        skipped_frames,
    })
}

/// `k` as the `u32` that detection indices and landmark keys are stored as. Cannot overflow:
/// `k` counts items one run holds in memory (a frame's detections, a map's landmark keys, each
/// also a row of a results CSV), far fewer than 2^32; debug builds check.
// In range, above: the cast never truncates.
#[allow(clippy::cast_possible_truncation)]
pub(crate) fn index_u32(k: usize) -> u32 {
    debug_assert!(u32::try_from(k).is_ok(), "{k} does not fit u32");
    k as u32
}

/// Detection rows of one frame's detections.
pub(crate) fn detection_rows(t: u64, dets: &[Detected]) -> impl Iterator<Item = DetectionRow> + '_ {
    dets.iter().enumerate().map(move |(k, det)| DetectionRow {
        timestamp: Nanos(t),
        detection: index_u32(k),
        tag_id: TagId(det.tag_id),
        corners: det.corners,
        decision_margin: det.decision_margin,
        hamming: det.hamming,
    })
}
