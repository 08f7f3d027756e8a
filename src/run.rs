//! `nekton run`: DATASET/ → front-end → association → back-end, per robot → RESULTS/.
//!
//! Each robot runs alone here (merging is the multi-robot stage). Robots run in parallel; each
//! robot's result depends only on its own data and the run's seed, so RESULTS/ is the same at
//! any thread count (except `timing.json`, which measures wall time).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};
use nalgebra::{Matrix6, Vector2, Vector3};
use nekton_dataset::{
    AssociationRow, AssociationTarget, DatasetDir, DetectionRow, FrameTimingRow, LandmarkKey,
    Nanos, PerFrameMs, ResultsManifest, ResultsWriter, RobotFrames, RunTiming, StageTiming, TagId,
    Timing, VisibleRow,
};
use nekton_frontend::{
    AssociationConfig, Frontend, FrontendConfig, GrayImage, Method, Observed, PoseConfig,
    PoseSolution, TagPose, Target, associate, estimate_tag_pose,
};
use nekton_geom::Pose;
use nekton_geom::camera::PinholeRadtan;
use nekton_scenario::Scenario;
use nekton_scenario::rng::gaussian;
use nekton_seif::backend::{MeasurementNoise, TagObservation};
use nekton_seif::imu::{ImuNoise, ImuReading};
use nekton_seif::measure::CameraRig;
use nekton_seif::pipeline::{self, PipelineConfig};
use nekton_seif::{Backend, Ekf, Seif, SeifConfig, Sparsification};

use crate::cli::{bad_input, count};
use crate::predict::predict;
use crate::progress;

/// Which front-end produces the tag measurements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum FrontendKind {
    /// AprilTag detection on the images.
    Apriltag,
    /// The exact corner labels plus Gaussian pixel noise (no images needed).
    Labels,
}

/// Which estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum BackendKind {
    /// Sparse extended information filter.
    Seif,
    /// Exactly sparse extended information filter.
    Eseif,
    /// Dense EKF baseline.
    Ekf,
}

/// How detections are associated with landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum AssociationKind {
    /// Trust tag ids (wrong when ids repeat): the naive baseline, not the default.
    Id,
    /// Id plus χ² 99% gating of the predicted corners, nearest compatible.
    Nn,
    /// Joint compatibility branch and bound over each frame's detections (the default: ids are
    /// evidence, not proof, and one frame's detections are matched jointly).
    Jcbb,
}

impl AssociationKind {
    fn method(self) -> Method {
        match self {
            Self::Id => Method::Id,
            Self::Nn => Method::Nn,
            Self::Jcbb => Method::Jcbb,
        }
    }

    fn name(self) -> &'static str {
        self.method().as_str()
    }
}

/// Settings of a run.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RunOptions {
    pub frontend: FrontendKind,
    pub backend: BackendKind,
    pub association: AssociationKind,
    /// Corner noise added by the labels front-end, pixels.
    pub label_noise_px: f64,
    /// Seed of the labels front-end's noise.
    pub seed: u64,
    /// SEIF/ESEIF active-set bound.
    pub max_active: usize,
    /// Tag size override, metres (default: the dataset's scenario.toml `tags.size_m`).
    pub tag_size_m: Option<f64>,
    /// How the robots work together.
    pub mode: ModeKind,
    /// How a receiver matches another robot's landmarks.
    pub merge: MergeKind,
    /// Map frames from the scenario's start poses instead of estimated alignments.
    pub known_initial_poses: bool,
    /// Fault injection: fraction of delivered packets with a corrupted byte.
    pub corrupt_rate: f64,
    /// Prediction-guided AprilTag detection (regions of interest around the filter's predicted
    /// corners; full frame periodically and when the prediction is poor).
    pub roi: bool,
    /// Central mode: apply the formation coupling (where the scenario flies a formation).
    pub coupling: bool,
    /// Central mode: spread of the formation error, metres.
    pub coupling_sigma_m: f64,
    /// Benchmarking: wall-time budget of the run from its start, seconds; once spent, the
    /// filters process no more frames and the results cover the frames processed.
    pub time_budget_s: Option<f64>,
}

/// The spread of the formation error central mode assumes by default, metres.
pub(crate) const DEFAULT_COUPLING_SIGMA_M: f64 = 0.3;

/// The `nekton run` defaults.
impl Default for RunOptions {
    fn default() -> Self {
        Self {
            frontend: FrontendKind::Apriltag,
            backend: BackendKind::Seif,
            association: AssociationKind::Jcbb,
            label_noise_px: 0.5,
            seed: 0,
            max_active: 10,
            tag_size_m: None,
            mode: ModeKind::Decentral,
            merge: MergeKind::Geometric,
            known_initial_poses: false,
            corrupt_rate: 0.0,
            roi: false,
            coupling: true,
            coupling_sigma_m: DEFAULT_COUPLING_SIGMA_M,
            time_budget_s: None,
        }
    }
}

/// How the robots work together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum ModeKind {
    /// Each robot its own filter; map summaries exchanged over the acoustic links and merged.
    Decentral,
    /// Each robot alone: no messages, no merges.
    Alone,
    /// The reference: one joint EKF over all robots and one map, every measurement at once
    /// (known initial poses), with the formation coupling where the scenario flies one.
    Central,
}

/// How a receiver matches another robot's landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum MergeKind {
    /// Id matches verified geometrically (RANSAC + Mahalanobis).
    Geometric,
    /// Trust tag ids (the naive baseline).
    Id,
}

/// One detection of one frame, whichever front-end made it.
pub(crate) struct Detected {
    tag_id: u32,
    corners: [Vector2<f64>; 4],
    decision_margin: f64,
    hamming: u32,
    /// PnP pose and covariance; `None` when the front-end rejected the detection.
    pose: Option<(Pose, Matrix6<f64>)>,
}

/// Printed when the run is done.
pub(crate) struct RunSummary {
    pub lines: Vec<String>,
}

fn stage(ms: &[f64]) -> StageTiming {
    let mut v = ms.to_vec();
    v.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        if v.is_empty() {
            0.0
        } else {
            v[((v.len() - 1) as f64 * q).round() as usize]
        }
    };
    StageTiming {
        frames: v.len() as u64,
        total_s: v.iter().sum::<f64>() / 1e3,
        per_frame_ms: PerFrameMs {
            mean: if v.is_empty() {
                0.0
            } else {
                v.iter().sum::<f64>() / v.len() as f64
            },
            p50: pick(0.5),
            p95: pick(0.95),
            max: v.last().copied().unwrap_or(0.0),
        },
    }
}

/// The dataset's own scenario.toml, if it has a readable one (tag size, sensor priors).
pub(crate) fn dataset_scenario(ds: &DatasetDir) -> Option<Scenario> {
    ds.read_scenario_toml()
        .ok()
        .and_then(|t| Scenario::from_toml_str(&t).ok())
}

/// The tag size: the override, else the dataset's scenario, else a bad-input error.
fn tag_size(
    ds: &DatasetDir,
    override_m: Option<f64>,
    scenario: Option<&Scenario>,
) -> anyhow::Result<f64> {
    override_m
        .or(scenario.map(|s| s.tags.size_m))
        .ok_or_else(|| {
            bad_input(anyhow!(
                "{}: no readable scenario.toml to take the tag size from; pass --tag-size",
                ds.root().display()
            ))
        })
}

/// Runs the pipeline on `dataset` and writes RESULTS/ to `out`.
pub(crate) fn run(
    dataset: &Path,
    out: &Path,
    opts: &RunOptions,
    force: bool,
) -> anyhow::Result<RunSummary> {
    let started = Instant::now();
    let deadline = opts
        .time_budget_s
        .map(|s| started + Duration::from_secs_f64(s));
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let mut writer = ResultsWriter::create(out, force).map_err(bad_input)?;
    let scenario = dataset_scenario(&ds);
    let tag_size = tag_size(&ds, opts.tag_size_m, scenario.as_ref())?;
    let robots: Vec<String> = ds.robots().to_vec();
    let data: Vec<RobotData> = {
        use rayon::prelude::*;
        robots
            .par_iter()
            .map(|r| load_robot(&ds, r, opts, tag_size, scenario.as_ref()))
            .collect::<anyhow::Result<_>>()?
    };
    let rss_at_filter_start_bytes = proc_status_bytes("VmRSS");
    let filters_started_s = started.elapsed().as_secs_f64();
    let outcome = if opts.mode == ModeKind::Central {
        let input = crate::central::CentralInput::read(&ds, scenario.as_ref())?;
        crate::central::run_central(&data, opts, tag_size, &input, deadline)?
    } else {
        let team_input = crate::team::TeamInput::read(&ds, opts, scenario.as_ref())?;
        crate::team::run_team(&data, opts, tag_size, team_input, deadline)?
    };
    let mut timing = Timing::default();
    let mut lines = Vec::new();
    let mut robot_frames = BTreeMap::new();
    for (d, r) in data.iter().zip(&outcome.robots) {
        let (frontend_ms, skipped_frames) = match &r.guided {
            Some((ms, skipped, full)) => {
                lines.push(format!(
                    "{}: prediction-guided detection, {} of {} searched in full",
                    d.name,
                    full,
                    count(ms.len(), "frame")
                ));
                (ms.as_slice(), *skipped)
            }
            None => (d.frontend_ms.as_slice(), d.skipped_frames),
        };
        writer.write_trajectory(&d.name, &r.trajectory)?;
        writer.write_covariance(&d.name, &r.covariance)?;
        writer.write_frame_timing(&d.name, &frame_timing(r, frontend_ms, r.guided.is_some()))?;
        writer.write_detections(&d.name, &r.detections)?;
        writer.write_associations(&d.name, &r.associations)?;
        timing
            .stages
            .insert(format!("{}/frontend", d.name), stage(frontend_ms));
        timing
            .stages
            .insert(format!("{}/backend", d.name), stage(&r.backend_ms));
        let frames = if r.stopped_early {
            format!(
                "{} of {} frames (stopped by the time budget)",
                r.trajectory.len(),
                r.frames_total
            )
        } else {
            count(r.trajectory.len(), "frame")
        };
        robot_frames.insert(
            d.name.clone(),
            RobotFrames {
                frames_processed: r.trajectory.len() as u64,
                frames_total: r.frames_total as u64,
                solver_failures: r.solver.failures,
                exact_solves: r.solver.exact_solves,
            },
        );
        lines.push(format!(
            "{}: {}, {}, {}, {} skipped, {} bridged",
            d.name,
            frames,
            count(r.detections.len(), "detection"),
            count(r.landmarks, "landmark"),
            count(skipped_frames, "frame"),
            count(r.imu_gaps, "IMU gap")
        ));
        if r.solver.failures > 0 {
            lines.push(format!(
                "{}: {} failed factorisations (estimate left as it was each time)",
                d.name, r.solver.failures
            ));
        }
    }
    if !outcome.team_ms.is_empty() {
        timing
            .stages
            .insert("merge".into(), stage(&outcome.team_ms));
    }
    lines.extend(outcome.lines.iter().cloned());
    writer.write_map_landmarks(&outcome.map)?;
    writer.write_merges(&outcome.merges)?;
    writer.write_comm(&outcome.comm)?;
    let run = run_timing(
        [started.elapsed().as_secs_f64(), filters_started_s],
        opts.time_budget_s,
        outcome.robots.iter().any(|r| r.stopped_early),
        robot_frames,
        rss_at_filter_start_bytes,
    );
    if run.stopped_by_budget {
        lines.push(format!(
            "stopped by the time budget ({} s) after {:.1} s: {} of {} frames processed; the \
             results cover only those",
            opts.time_budget_s.unwrap_or_default(),
            run.wall_s,
            run.frames_processed,
            run.frames_total
        ));
    }
    timing.run = Some(run);
    writer.write_timing(&timing)?;
    let mut config = serde_json::Map::new();
    let backend = match opts.backend {
        // The central reference is always the joint EKF.
        _ if opts.mode == ModeKind::Central => "ekf",
        BackendKind::Seif => "seif",
        BackendKind::Eseif => "eseif",
        BackendKind::Ekf => "ekf",
    };
    config.insert("backend".into(), backend.into());
    config.insert("association".into(), opts.association.name().into());
    let frontend = match opts.frontend {
        FrontendKind::Apriltag => "apriltag",
        FrontendKind::Labels => "labels",
    };
    config.insert("frontend".into(), frontend.into());
    config.insert("label_noise_px".into(), opts.label_noise_px.into());
    config.insert("seed".into(), opts.seed.into());
    config.insert("max_active".into(), opts.max_active.into());
    config.insert("tag_size_m".into(), tag_size.into());
    let mode = match opts.mode {
        ModeKind::Decentral => "decentral",
        ModeKind::Alone => "alone",
        ModeKind::Central => "central",
    };
    config.insert("mode".into(), mode.into());
    let merge = match opts.merge {
        MergeKind::Geometric => "geometric",
        MergeKind::Id => "id",
    };
    config.insert("merge".into(), merge.into());
    config.insert(
        "known_initial_poses".into(),
        opts.known_initial_poses.into(),
    );
    config.insert("corrupt_rate".into(), opts.corrupt_rate.into());
    config.insert("roi".into(), opts.roi.into());
    config.insert("time_budget_s".into(), opts.time_budget_s.into());
    if opts.mode == ModeKind::Central {
        config.insert("coupling".into(), opts.coupling.into());
        config.insert("coupling_sigma_m".into(), opts.coupling_sigma_m.into());
    }
    let manifest = ResultsManifest {
        dataset: ds.manifest().scenario.clone(),
        config,
    };
    writer
        .finish(&manifest)
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(RunSummary { lines })
}

/// `timing.json`'s `run` entry: the frames processed per robot and in all, whether the budget
/// stopped the run (a robot's filter stopped with frames left), and the process's memory.
fn run_timing(
    [wall_s, filters_started_s]: [f64; 2],
    time_budget_s: Option<f64>,
    stopped_by_budget: bool,
    robots: BTreeMap<String, RobotFrames>,
    rss_at_filter_start_bytes: Option<u64>,
) -> RunTiming {
    let frames_processed = robots.values().map(|r| r.frames_processed).sum();
    let frames_total = robots.values().map(|r| r.frames_total).sum();
    RunTiming {
        wall_s,
        filters_started_s: Some(filters_started_s),
        time_budget_s,
        stopped_by_budget,
        frames_processed,
        frames_total,
        robots,
        peak_rss_bytes: proc_status_bytes("VmHWM"),
        rss_at_filter_start_bytes,
    }
}

/// A memory figure of this process from `/proc/self/status` (`VmHWM`: peak resident set,
/// `VmRSS`: resident now), bytes; `None` where the system has no such file (not Linux).
pub(crate) fn proc_status_bytes(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status.lines().find_map(|line| {
        let rest = line.strip_prefix(field)?.strip_prefix(':')?;
        let kb = rest.trim().strip_suffix("kB")?.trim().parse::<u64>().ok()?;
        Some(kb * 1024)
    })
}

pub(crate) fn camera_rig(ds: &DatasetDir, robot: &str) -> anyhow::Result<CameraRig> {
    let s = ds.read_camera_sensor(robot).map_err(bad_input)?;
    let [fx, fy, cx, cy] = s.intrinsics;
    let [k1, k2, p1, p2] = s.distortion_coefficients;
    let camera = PinholeRadtan {
        width: s.resolution[0],
        height: s.resolution[1],
        fx,
        fy,
        cx,
        cy,
        k1,
        k2,
        p1,
        p2,
    };
    let body_from_camera = Pose::from_matrix4(&s.body_from_sensor)
        .map_err(|e| bad_input(anyhow!("{robot}/cam0/sensor.yaml: T_BS: {e}")))?;
    Ok(CameraRig {
        camera,
        body_from_camera,
    })
}

/// The IPPE solution to initialise a landmark from. Where the planar ambiguity leaves two
/// (the corners cannot tell them apart), take the one whose tag plane is closer to parallel to
/// the image plane: a downward camera sees seabed tags nearly fronto-parallel, and the mirror
/// solution is tilted by about twice the viewing angle. Measured on tiny's labels with 0.5 px
/// noise: mean initial rotation error 5.8° → 4.0°, worst 68° → 44°, and the rotation NEES of the
/// PnP covariance 22 → 4.7 (3 expected).
pub(crate) fn downward_solution(pose: &TagPose) -> PoseSolution {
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
pub(crate) fn detected(out: &nekton_frontend::FrameOutput) -> Vec<Detected> {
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
struct FrontendOutput {
    per_frame: Vec<(u64, Vec<Detected>)>,
    frontend_ms: Vec<f64>,
    skipped_frames: usize,
}

/// `<robot>/timing.csv` rows: per frame, the front-end's time (`frontend_ms`, one per frame),
/// the association's (the observe callback's time, less the detection when it ran inside it:
/// `guided`), the filter's, and the map's size.
fn frame_timing(
    r: &crate::team::RobotOutcome,
    frontend_ms: &[f64],
    guided: bool,
) -> Vec<FrameTimingRow> {
    // One entry per camera frame in each (the same report, and the front-end's per frame).
    r.trajectory
        .iter()
        .zip(frontend_ms)
        .zip(&r.observe_ms)
        .zip(&r.backend_ms)
        .zip(&r.map_size)
        .map(
            |((((row, &frontend), &observe), &backend), &(landmarks, active))| FrameTimingRow {
                timestamp: row.timestamp,
                frontend_ms: frontend,
                association_ms: if guided {
                    (observe - frontend).max(0.0)
                } else {
                    observe
                },
                backend_ms: backend,
                landmarks: landmarks as u64,
                active: active as u64,
            },
        )
        .collect()
}

/// Runs the front-end over every camera frame of `robot`.
fn run_frontend(
    ds: &DatasetDir,
    robot: &str,
    kind: FrontendKind,
    opts: &RunOptions,
    rig: &CameraRig,
    tag_size: f64,
    cam_frames: &[nekton_dataset::CameraFrameRow],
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
                ..FrontendConfig::default()
            };
            let mut fe = Frontend::new(rig.camera, config)?;
            for f in cam_frames {
                let start = Instant::now();
                let path: PathBuf = ds.image_path(robot, &f.filename).map_err(bad_input)?;
                let dets = match GrayImage::open(&path).and_then(|img| fe.process(&img)) {
                    Ok(out) => detected(&out),
                    Err(e) => {
                        crate::cli::warn(&format!(
                            "{robot}: skipping frame {}: {e}",
                            f.timestamp.0
                        ));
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

/// Detection rows of one frame's detections.
fn detection_rows(t: u64, dets: &[Detected]) -> impl Iterator<Item = DetectionRow> + '_ {
    dets.iter().enumerate().map(move |(k, det)| DetectionRow {
        timestamp: Nanos(t),
        detection: k as u32,
        tag_id: TagId(det.tag_id),
        corners: det.corners,
        decision_margin: det.decision_margin,
        hamming: det.hamming,
    })
}

/// `nekton detect`: the AprilTag front-end alone; RESULTS/ with `detections.csv` per robot.
pub(crate) fn detect(
    dataset: &Path,
    out: &Path,
    tag_size_m: Option<f64>,
    force: bool,
) -> anyhow::Result<RunSummary> {
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let mut writer = ResultsWriter::create(out, force).map_err(bad_input)?;
    let tag_size = tag_size(&ds, tag_size_m, dataset_scenario(&ds).as_ref())?;
    let opts = RunOptions {
        label_noise_px: 0.0,
        max_active: 1,
        tag_size_m: Some(tag_size),
        mode: ModeKind::Alone,
        ..RunOptions::default()
    };
    let mut lines = Vec::new();
    let mut timing = Timing::default();
    for robot in ds.robots() {
        let rig = camera_rig(&ds, robot)?;
        let frames = ds.read_camera_frames(robot).map_err(bad_input)?;
        let bar = progress::fraction_bar(robot);
        let f = run_frontend(
            &ds,
            robot,
            FrontendKind::Apriltag,
            &opts,
            &rig,
            tag_size,
            &frames,
        )?;
        bar.finish_and_clear();
        let rows: Vec<DetectionRow> = f
            .per_frame
            .iter()
            .flat_map(|(t, d)| detection_rows(*t, d))
            .collect();
        let accepted: usize = f
            .per_frame
            .iter()
            .map(|(_, d)| d.iter().filter(|x| x.pose.is_some()).count())
            .sum();
        lines.push(format!(
            "{robot}: {}, {} ({accepted} accepted), {} skipped",
            count(frames.len(), "frame"),
            count(rows.len(), "detection"),
            count(f.skipped_frames, "frame")
        ));
        writer.write_detections(robot, &rows)?;
        timing
            .stages
            .insert(format!("{robot}/frontend"), stage(&f.frontend_ms));
    }
    writer.write_timing(&timing)?;
    let mut config = serde_json::Map::new();
    config.insert("command".into(), "detect".into());
    config.insert("frontend".into(), "apriltag".into());
    config.insert("tag_size_m".into(), tag_size.into());
    writer
        .finish(&ResultsManifest {
            dataset: ds.manifest().scenario.clone(),
            config,
        })
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(RunSummary { lines })
}

/// One robot's inputs, read and passed through the front-end.
pub(crate) struct RobotData {
    pub name: String,
    pub rig: CameraRig,
    pub imu: Vec<ImuReading>,
    pub depth: Vec<(u64, f64)>,
    pub cfg: PipelineConfig,
    pub per_frame: Vec<(u64, Vec<Detected>)>,
    pub times: Vec<u64>,
    pub frontend_ms: Vec<f64>,
    pub skipped_frames: usize,
    pub first_imu: ImuReading,
    /// Image of each frame, for prediction-guided detection during the run (else empty: the
    /// front-end ran before).
    pub images: Vec<PathBuf>,
}

/// One robot's camera rig, IMU and depth readings, and the pipeline settings from its sensor
/// files and the scenario's priors.
pub(crate) struct RobotSensors {
    pub rig: CameraRig,
    pub imu: Vec<ImuReading>,
    pub depth: Vec<(u64, f64)>,
    pub cfg: PipelineConfig,
    pub first_imu: ImuReading,
}

/// Reads [`RobotSensors`]; `corner_noise_px` is the corner noise the filter assumes.
pub(crate) fn robot_sensors(
    ds: &DatasetDir,
    robot: &str,
    corner_noise_px: f64,
    scenario: Option<&Scenario>,
) -> anyhow::Result<RobotSensors> {
    let rig = camera_rig(ds, robot)?;
    let imu_sensor = ds.read_imu_sensor(robot).map_err(bad_input)?;
    let imu: Vec<ImuReading> = ds
        .read_imu(robot)
        .map_err(bad_input)?
        .iter()
        .map(|r| ImuReading {
            t_ns: r.timestamp.0,
            gyro: r.gyro,
            accel: r.accel,
        })
        .collect();
    let Some(first_imu) = imu.first().copied() else {
        return Err(bad_input(anyhow!("{robot}/imu0/data.csv: no IMU samples")));
    };
    let depth: Vec<(u64, f64)> = ds
        .read_depth(robot)
        .map_err(bad_input)?
        .iter()
        .map(|d| (d.timestamp.0, d.depth_m))
        .collect();
    let depth_noise = scenario.map_or(0.05, |s| s.depth.noise_m.max(1e-3));
    let noise = MeasurementNoise {
        corner_px: corner_noise_px.max(0.1),
        depth_m: depth_noise,
    };
    let imu_noise = ImuNoise {
        gyro: imu_sensor.gyroscope_noise_density,
        accel: imu_sensor.accelerometer_noise_density,
        gyro_walk: imu_sensor.gyroscope_random_walk,
        accel_walk: imu_sensor.accelerometer_random_walk,
    };
    let mut cfg = PipelineConfig::new(noise, imu_noise);
    if let Some(s) = scenario {
        cfg.gyro_bias_sigma = s.imu.gyro_bias_init.max(1e-5);
        cfg.accel_bias_sigma = s.imu.accel_bias_init.max(1e-4);
    }
    Ok(RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
    })
}

/// Reads one robot's sensors and runs its front-end over every frame.
fn load_robot(
    ds: &DatasetDir,
    robot: &str,
    opts: &RunOptions,
    tag_size: f64,
    scenario: Option<&Scenario>,
) -> anyhow::Result<RobotData> {
    let RobotSensors {
        rig,
        imu,
        depth,
        cfg,
        first_imu,
    } = robot_sensors(ds, robot, opts.label_noise_px, scenario)?;
    let cam_frames = ds.read_camera_frames(robot).map_err(bad_input)?;
    let guided = opts.roi && opts.frontend == FrontendKind::Apriltag;
    let (
        FrontendOutput {
            per_frame,
            frontend_ms,
            skipped_frames,
        },
        images,
    ) = if guided {
        let images = cam_frames
            .iter()
            .map(|f| ds.image_path(robot, &f.filename).map_err(bad_input))
            .collect::<anyhow::Result<Vec<PathBuf>>>()?;
        let per_frame = cam_frames
            .iter()
            .map(|f| (f.timestamp.0, Vec::new()))
            .collect();
        (
            FrontendOutput {
                per_frame,
                frontend_ms: Vec::new(),
                skipped_frames: 0,
            },
            images,
        )
    } else {
        (
            run_frontend(ds, robot, opts.frontend, opts, &rig, tag_size, &cam_frames)?,
            Vec::new(),
        )
    };
    let times = per_frame.iter().map(|(t, _)| *t).collect();
    Ok(RobotData {
        name: robot.to_owned(),
        rig,
        imu,
        depth,
        cfg,
        per_frame,
        times,
        frontend_ms,
        skipped_frames,
        first_imu,
        images,
    })
}

/// Data association of one robot's frames against its filter, and what it decided.
pub(crate) struct Associator {
    robot: String,
    method: Method,
    cfg: AssociationConfig,
    corner_px: f64,
    tag_size: f64,
    /// Tag id of every landmark key the filter has (own and imported).
    pub tag_of_key: BTreeMap<u32, u32>,
    /// The robot that created a key, where it is not this one (a joint map shared by several
    /// robots' associators in central mode); names the key in associations.csv.
    pub owner_of_key: BTreeMap<u32, String>,
    pub detections: Vec<DetectionRow>,
    pub associations: Vec<AssociationRow>,
}

impl Associator {
    pub(crate) fn new(robot: &str, opts: &RunOptions, corner_px: f64, tag_size: f64) -> Self {
        Self {
            robot: robot.to_owned(),
            method: opts.association.method(),
            cfg: AssociationConfig::default(),
            corner_px,
            tag_size,
            tag_of_key: BTreeMap::new(),
            owner_of_key: BTreeMap::new(),
            detections: Vec::new(),
            associations: Vec::new(),
        }
    }

    /// Side of the tags, metres.
    pub(crate) fn tag_size(&self) -> f64 {
        self.tag_size
    }

    /// The next free landmark key.
    pub(crate) fn next_key(&self) -> u32 {
        self.tag_of_key.len() as u32
    }

    /// Associates frame `(t, dets)` against `backend`'s prediction; returns the observations
    /// for the filter and records every decision.
    pub(crate) fn observe(
        &mut self,
        rig: &CameraRig,
        t: u64,
        dets: &[Detected],
        backend: &mut dyn Backend,
    ) -> Vec<TagObservation> {
        let accepted: Vec<usize> = (0..dets.len())
            .filter(|&k| dets[k].pose.is_some())
            .collect();
        let observed: Vec<Observed> = accepted
            .iter()
            .map(|&k| Observed {
                tag_id: dets[k].tag_id,
                corners: dets[k].corners,
            })
            .collect();
        let predictor = predict(backend, rig, &self.tag_of_key, &observed, self.tag_size);
        let decisions = associate(
            self.method,
            &observed,
            &predictor,
            self.corner_px,
            &self.cfg,
        );
        let mut target: Vec<(AssociationTarget, f64)> =
            vec![(AssociationTarget::Reject, 0.0); dets.len()];
        let mut observations = Vec::new();
        for d in decisions {
            let k = accepted[d.detection];
            let det = &dets[k];
            let key = match d.target {
                Target::Existing(key) => {
                    let robot = self.owner_of_key.get(&key).unwrap_or(&self.robot);
                    target[k] = (
                        AssociationTarget::Existing(LandmarkKey {
                            robot: robot.clone(),
                            index: key,
                        }),
                        d.score,
                    );
                    key
                }
                Target::New => {
                    let key = self.next_key();
                    self.tag_of_key.insert(key, det.tag_id);
                    self.owner_of_key.insert(key, self.robot.clone());
                    target[k] = (AssociationTarget::New(key), d.score);
                    key
                }
                Target::Reject => {
                    target[k] = (AssociationTarget::Reject, d.score);
                    continue;
                }
            };
            if let Some((pose, cov)) = det.pose {
                observations.push(TagObservation {
                    key,
                    size_m: self.tag_size,
                    corners: det.corners,
                    camera_from_tag: pose,
                    camera_from_tag_cov: cov,
                });
            }
        }
        self.detections.extend(detection_rows(t, dets));
        for (k, (landmark_key, score)) in target.into_iter().enumerate() {
            self.associations.push(AssociationRow {
                timestamp: Nanos(t),
                detection: k as u32,
                landmark_key,
                method: self.method.as_str().to_owned(),
                score,
            });
        }
        observations
    }
}

/// A filter for one robot, as the options say.
pub(crate) fn make_backend(opts: &RunOptions, data: &RobotData) -> Box<dyn Backend + Send> {
    let (nav, p0) =
        pipeline::initial_state(&data.first_imu, data.depth.first().map(|d| d.1), &data.cfg);
    let seif_cfg = |sparsification| SeifConfig {
        sparsification,
        max_active: opts.max_active,
        ..SeifConfig::default()
    };
    match opts.backend {
        BackendKind::Seif => Box::new(Seif::new(seif_cfg(Sparsification::Seif), nav, &p0)),
        BackendKind::Eseif => Box::new(Seif::new(seif_cfg(Sparsification::Eseif), nav, &p0)),
        BackendKind::Ekf => Box::new(Ekf::new(nav, &p0)),
    }
}
