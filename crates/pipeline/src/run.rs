//! `nekton run`: DATASET/ → front-end → association → back-end, per robot → RESULTS/; and
//! `nekton detect`, the front-end alone.
//!
//! Each robot runs alone here (merging is the multi-robot stage). Robots run in parallel; each
//! robot's result depends only on its own data and the run's seed, so RESULTS/ is the same at
//! any thread count (except `timing.json`, which measures wall time).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use nekton_dataset::{DatasetDir, DetectionRow, ResultsManifest, ResultsWriter, Timing};

use crate::detection::{detection_rows, run_frontend};
use crate::error::bad_input;
use crate::input::*;
use crate::observer::Observer;
use crate::options::*;
use crate::output::*;
use crate::text::count;

/// What a run says when it is done: one line per robot (frames, detections, landmarks, what
/// was skipped), the team's exchange, the budget if it stopped the run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunSummary {
    /// The lines, as `nekton run` prints them.
    pub lines: Vec<String>,
}

/// Runs the pipeline on the DATASET/ at `dataset` and writes RESULTS/ to `out` (which must not
/// exist unless `force`; it is written under a temporary name and renamed when complete).
/// Progress and warnings go to `observer`.
pub fn run(
    dataset: &Path,
    out: &Path,
    opts: &RunOptions,
    force: bool,
    observer: &dyn Observer,
) -> crate::Result<RunSummary> {
    opts.validate()?;
    Ok(run_checked(dataset, out, opts, force, observer)?)
}

fn run_checked(
    dataset: &Path,
    out: &Path,
    opts: &RunOptions,
    force: bool,
    observer: &dyn Observer,
) -> anyhow::Result<RunSummary> {
    let started = Instant::now();
    let deadline = opts
        .time_budget_s
        .map(|s| started + Duration::from_secs_f64(s));
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let mut writer = ResultsWriter::create(out, force).map_err(bad_input)?;
    if ds.is_recorded() {
        return run_recorded(&ds, writer, opts, started, observer);
    }
    if opts.robot_readings {
        return Err(bad_input(anyhow::anyhow!(
            "{}: --robot-readings is for recorded datasets (odom0/, rb0/)",
            ds.root().display()
        )));
    }
    if opts.mode == ModeKind::DeadReckoning {
        return Err(bad_input(anyhow::anyhow!(
            "{}: --mode dead-reckoning is for recorded datasets (odom0/, rb0/)",
            ds.root().display()
        )));
    }
    let scenario = dataset_scenario(&ds)?;
    let tag_size = tag_size(&ds, opts.tag_size_m, scenario.as_ref())?;
    let robots: Vec<String> = ds.robots().to_vec();
    if robots.len() > nekton_merge::wire::MAX_ROBOTS && opts.mode != ModeKind::Central {
        return Err(bad_input(anyhow::anyhow!(
            "{}: {} robots; a team has at most {} (packets name robots in one byte)",
            ds.root().display(),
            robots.len(),
            nekton_merge::wire::MAX_ROBOTS
        )));
    }
    let data: Vec<RobotData> = {
        use rayon::prelude::*;
        robots
            .par_iter()
            .map(|r| load_robot(&ds, r, opts, tag_size, observer))
            .collect::<crate::Result<_>>()?
    };
    let rss_at_filter_start_bytes = proc_status_bytes("VmRSS");
    let filters_started_s = started.elapsed().as_secs_f64();
    let outcome = if opts.mode == ModeKind::Central {
        let input = crate::central::CentralInput::read(&ds, scenario.as_ref())?;
        crate::central::run_central(&data, opts, tag_size, &input, deadline, observer)?
    } else {
        let team_input = crate::team::TeamInput::read(&ds, opts, scenario.as_ref())?;
        crate::team::run_team(&data, opts, tag_size, team_input, deadline, observer)?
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
        if let Some(rows) = &r.predictions {
            writer.write_predictions(&d.name, rows)?;
        }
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
            r.solver.robot_frames(r.trajectory.len(), r.frames_total),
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
        if r.solver.relocalisations > 0
            || r.solver.overruns > 0
            || r.solver.sparsification_fallbacks > 0
        {
            lines.push(format!(
                "{}: ESEIF relocalised {}, over its active bound waiting for a consistent tag {}, sparsified as SEIF (none within twice the bound) {}",
                d.name,
                count(r.solver.relocalisations, "time"),
                count(r.solver.overruns, "frame"),
                count(r.solver.sparsification_fallbacks, "frame")
            ));
        }
    }
    lines.extend(noise_lines(&data));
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
    let config = run_config(opts, tag_size);
    let manifest = ResultsManifest {
        dataset: ds.manifest().scenario.clone(),
        config,
    };
    writer
        .finish(&manifest)
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(RunSummary { lines })
}

/// [`run`] on a recorded dataset ([`crate::recorded`]).
fn run_recorded(
    ds: &DatasetDir,
    mut writer: ResultsWriter,
    opts: &RunOptions,
    started: Instant,
    observer: &dyn Observer,
) -> anyhow::Result<RunSummary> {
    let rss_at_filter_start_bytes = proc_status_bytes("VmRSS");
    let filters_started_s = started.elapsed().as_secs_f64();
    let run = crate::recorded::run_recorded(ds, opts, observer)?;
    let mut timing = Timing::default();
    let mut robot_frames = BTreeMap::new();
    let mut lines = Vec::new();
    for r in &run.robots {
        writer.write_trajectory(&r.name, &r.trajectory)?;
        writer.write_covariance(&r.name, &r.covariance)?;
        writer.write_detections(&r.name, &[])?;
        writer.write_associations(&r.name, &r.associations)?;
        let rows: Vec<nekton_dataset::FrameTimingRow> = r
            .trajectory
            .iter()
            .zip(&r.observe_ms)
            .zip(&r.backend_ms)
            .zip(&r.map_size)
            .map(|(((row, &observe), &backend), &(landmarks, active))| {
                nekton_dataset::FrameTimingRow {
                    timestamp: row.timestamp,
                    frontend_ms: 0.0,
                    association_ms: observe,
                    backend_ms: backend,
                    landmarks: landmarks as u64,
                    active: active as u64,
                }
            })
            .collect();
        writer.write_frame_timing(&r.name, &rows)?;
        timing
            .stages
            .insert(format!("{}/backend", r.name), stage(&r.backend_ms));
        robot_frames.insert(
            r.name.clone(),
            r.solver.robot_frames(r.trajectory.len(), r.frames_total),
        );
        if r.solver.failures > 0 {
            lines.push(format!(
                "{}: {} failed factorisations (estimate left as it was each time)",
                r.name, r.solver.failures
            ));
        }
        if r.solver.sparsification_fallbacks > 0 {
            lines.push(format!(
                "{}: ESEIF sparsified as SEIF (no pose measurement to relocalise from) {}",
                r.name,
                count(r.solver.sparsification_fallbacks, "frame")
            ));
        }
    }
    lines.extend(run.lines);
    if !run.team_ms.is_empty() {
        timing.stages.insert("merge".into(), stage(&run.team_ms));
    }
    writer.write_map_landmarks(&run.map)?;
    writer.write_merges(&run.merges)?;
    writer.write_comm(&run.comm)?;
    timing.run = Some(run_timing(
        [started.elapsed().as_secs_f64(), filters_started_s],
        opts.time_budget_s,
        false,
        robot_frames,
        rss_at_filter_start_bytes,
    ));
    writer.write_timing(&timing)?;
    let mut config = run_config(opts, 0.0);
    for image_only in [
        "tag_size_m",
        "label_noise_px",
        "frontend",
        "roi",
        "coupling",
        "coupling_sigma_m",
    ] {
        config.remove(image_only);
    }
    config.insert("input".into(), "recorded".into());
    config.insert("robot_readings".into(), opts.robot_readings.into());
    writer
        .finish(&ResultsManifest {
            dataset: ds.manifest().scenario.clone(),
            config,
        })
        .with_context(|| format!("finishing {}", ds.root().display()))?;
    Ok(RunSummary { lines })
}

/// The manifest's `config` for a run with `opts` (tag size `tag_size`, resolved).
pub(crate) fn run_config(
    opts: &RunOptions,
    tag_size: f64,
) -> serde_json::Map<String, serde_json::Value> {
    let mut config = serde_json::Map::new();
    // The central reference is always the joint EKF.
    let backend = if opts.mode == ModeKind::Central {
        BackendKind::Ekf
    } else {
        opts.backend
    };
    config.insert("backend".into(), backend.name().into());
    config.insert("association".into(), opts.association.name().into());
    config.insert("frontend".into(), opts.frontend.name().into());
    config.insert("label_noise_px".into(), opts.label_noise_px.into());
    config.insert("seed".into(), opts.seed.into());
    config.insert("max_active".into(), opts.max_active.into());
    config.insert("tag_size_m".into(), tag_size.into());
    config.insert("mode".into(), opts.mode.name().into());
    config.insert("merge".into(), opts.merge.name().into());
    config.insert(
        "known_initial_poses".into(),
        opts.known_initial_poses.into(),
    );
    config.insert("corrupt_rate".into(), opts.corrupt_rate.into());
    config.insert("roi".into(), opts.roi.into());
    // Only when on: results of runs without it keep their manifest byte for byte.
    if opts.despeckle_px > 0 {
        config.insert("despeckle_px".into(), opts.despeckle_px.into());
    }
    if opts.flatten_px > 0 {
        config.insert("flatten_px".into(), opts.flatten_px.into());
    }
    if opts.permissive_alignment {
        config.insert("permissive_alignment".into(), true.into());
    }
    config.insert("time_budget_s".into(), opts.time_budget_s.into());
    if opts.mode == ModeKind::Central {
        config.insert("coupling".into(), opts.coupling.into());
        config.insert("coupling_sigma_m".into(), opts.coupling_sigma_m.into());
    }
    config
}

/// `nekton detect`: the AprilTag front-end alone on every robot's images; writes RESULTS/ with
/// each robot's `detections.csv`, `timing.json` and `detection.json` (the front-end against the
/// labels, [`crate::score`]) to `out`. Of `options` it uses the tag size (else the dataset's
/// scenario.toml's), `despeckle_px` and `flatten_px`.
pub fn detect(
    dataset: &Path,
    out: &Path,
    options: &RunOptions,
    force: bool,
    observer: &dyn Observer,
) -> crate::Result<RunSummary> {
    options.validate()?;
    Ok(detect_checked(dataset, out, options, force, observer)?)
}

fn detect_checked(
    dataset: &Path,
    out: &Path,
    options: &RunOptions,
    force: bool,
    observer: &dyn Observer,
) -> anyhow::Result<RunSummary> {
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let mut writer = ResultsWriter::create(out, force).map_err(bad_input)?;
    let tag_size = tag_size(&ds, options.tag_size_m, dataset_scenario(&ds)?.as_ref())?;
    let opts = RunOptions {
        label_noise_px: 0.0,
        max_active: 1,
        tag_size_m: Some(tag_size),
        mode: ModeKind::Alone,
        despeckle_px: options.despeckle_px,
        flatten_px: options.flatten_px,
        ..RunOptions::default()
    };
    let mut lines = Vec::new();
    let mut timing = Timing::default();
    let mut scores = serde_json::Map::new();
    let mut team = crate::score::DetectionTally::default();
    for robot in ds.robots() {
        let rig = camera_rig(&ds, robot)?;
        let frames = ds.read_camera_frames(robot).map_err(bad_input)?;
        let f = run_frontend(
            &ds,
            robot,
            FrontendKind::Apriltag,
            &opts,
            &rig,
            tag_size,
            &frames,
            observer,
        )?;
        observer.done(&format!("{robot}/detect"));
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
        // Scored against the dataset's exact labels (every generated dataset has them).
        let labels = ds.read_visible_labels(robot).map_err(bad_input)?;
        let image = (rig.camera.width, rig.camera.height);
        let mut tally = crate::score::DetectionTally::default();
        tally.add_robot(&labels, &f.per_frame, image);
        team.add_robot(&labels, &f.per_frame, image);
        let score = tally.finish();
        lines.push(format!(
            "{robot}: {}, {} ({accepted} accepted), {} skipped; {}",
            count(frames.len(), "frame"),
            count(rows.len(), "detection"),
            count(f.skipped_frames, "frame"),
            score.line()
        ));
        scores.insert(robot.clone(), serde_json::to_value(&score)?);
        writer.write_detections(robot, &rows)?;
        timing
            .stages
            .insert(format!("{robot}/frontend"), stage(&f.frontend_ms));
    }
    writer.write_timing(&timing)?;
    let team = team.finish();
    if ds.robots().len() > 1 {
        lines.push(format!("all robots: {}", team.line()));
    }
    let report = serde_json::json!({"robots": scores, "all": team});
    std::fs::write(
        writer.staging_path().join("detection.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )
    .context("writing detection.json")?;
    let mut config = serde_json::Map::new();
    config.insert("command".into(), "detect".into());
    config.insert("frontend".into(), "apriltag".into());
    config.insert("tag_size_m".into(), tag_size.into());
    if opts.despeckle_px > 0 {
        config.insert("despeckle_px".into(), opts.despeckle_px.into());
    }
    if opts.flatten_px > 0 {
        config.insert("flatten_px".into(), opts.flatten_px.into());
    }
    writer
        .finish(&ResultsManifest {
            dataset: ds.manifest().scenario.clone(),
            config,
        })
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(RunSummary { lines })
}

/// The run summary's lines on the noise values the filters used and where each came from: one
/// line when every robot's are the same, else one per robot.
pub(crate) fn noise_lines(data: &[RobotData]) -> Vec<String> {
    match data.first() {
        Some(first) if data.iter().all(|d| d.noise == first.noise) => {
            vec![format!("noise (every robot): {}", first.noise.describe())]
        }
        _ => data
            .iter()
            .map(|d| format!("noise ({}): {}", d.name, d.noise.describe()))
            .collect(),
    }
}
