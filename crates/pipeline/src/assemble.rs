//! The team's RESULTS/ from its nodes' (`nekton run --transport zenoh`): each node wrote a
//! one-robot RESULTS/ in its own map frame and [`NODE_FILE`] (its part of the team's records
//! and its landmarks); here they are put together in the layout a one-process run writes, so
//! `nekton eval` reads them unchanged: trajectories, covariances and the team map in each
//! robot's team frame ([`Team::from_parts`]), merges.jsonl and comm.jsonl from every part.
//!
//! A node that did not finish (killed, failed, never started) leaves its robot out: the
//! manifest's config lists it under `incomplete`, with why, and the team map keeps what the
//! other robots imported of its map. Each finished node's [`NODE_FILE`] is kept as
//! `node-<robot>.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, anyhow};
use nekton_dataset::layout::{
    ASSOCIATIONS, COVARIANCE, DETECTIONS, FRAME_TIMING, PREDICTIONS, TRAJECTORY,
};
use nekton_dataset::{
    CovarianceRow, DatasetDir, ResultsDir, ResultsManifest, ResultsWriter, RobotFrames, Timing,
    TumRow,
};
use nekton_geom::Pose;
use nekton_merge::RobotIndex;
use nekton_merge::team::{NodePart, Team};
use serde::Deserialize;

use crate::error::bad_input;
use crate::input::{dataset_scenario, tag_size};
use crate::node::{InboxStats, NODE_FILE};
use crate::options::RunOptions;
use crate::output::{run_timing, stage};
use crate::run::{RunSummary, run_config};
use crate::team::{HeldLandmark, HeldMap, TeamInput, team_line, team_map, team_records};
use crate::text::count;

/// What `nekton node` wrote to [`NODE_FILE`] that the team's RESULTS/ need (FORMAT.md).
#[derive(Debug, Deserialize)]
pub struct NodeFile {
    /// `nekton-node`.
    pub format: String,
    /// The robot.
    pub robot: String,
    /// The dataset's robots, in order.
    pub robots: Vec<String>,
    /// Wall and CPU seconds of the node's process.
    pub wall_s: f64,
    /// CPU seconds (user + system), where the system says.
    pub cpu_s: Option<f64>,
    /// Frames its filter processed, and its data's frames.
    pub frames_processed: u64,
    /// Frames in its data.
    pub frames_total: u64,
    /// Failed factorisations of its filters.
    pub solver_failures: u64,
    /// Whole-map solves of its filters.
    pub exact_solves: u64,
    /// ESEIF relocalisations of its filters (0 when absent).
    #[serde(default)]
    pub relocalisations: u64,
    /// ESEIF frames sparsified as SEIF would (0 when absent).
    #[serde(default)]
    pub sparsification_fallbacks: u64,
    /// What it published.
    pub published: Published,
    /// What it received.
    pub received: InboxStats,
    /// Peers it stopped waiting for.
    pub sync_timeouts: u64,
    /// Publish-to-fuse latency of the packets it accepted, ms.
    pub latency_ms: Latency,
    /// Its part of the team's records.
    pub part: NodePart,
    /// Its navigation map at the end, in its own map frame.
    pub(crate) landmarks: Vec<HeldLandmark>,
}

/// A node's published packets.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Published {
    /// Acoustic packets.
    pub packets: u64,
    /// Their bytes (acoustic packets alone).
    pub bytes: u64,
}

/// Publish-to-fuse latency, ms (none when nothing was accepted).
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Latency {
    /// Median.
    pub median: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// Largest.
    pub max: Option<f64>,
}

impl NodeFile {
    /// Reads the [`NODE_FILE`] of a node's finished RESULTS/ at `dir`.
    ///
    /// # Errors
    /// A node that did not finish (no manifest: it never renamed its RESULTS/ into place), or a
    /// file that is not a node file; the message names the file.
    pub fn read(dir: &Path) -> anyhow::Result<Self> {
        ResultsDir::open(dir).map_err(|e| anyhow!("did not finish ({e})"))?;
        let path = dir.join(NODE_FILE);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let f: Self = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a node file", path.display()))?;
        if f.format != "nekton-node" {
            return Err(anyhow!(
                "{}: format {:?}, expected \"nekton-node\"",
                path.display(),
                f.format
            ));
        }
        Ok(f)
    }
}

/// One robot's node, as the team's RESULTS/ are put together from it.
#[derive(Debug, Clone)]
pub struct NodeRun {
    /// The robot.
    pub robot: String,
    /// Where its node wrote its RESULTS/.
    pub dir: PathBuf,
    /// Why it did not finish, when its process said so (exit status, signal); its node file
    /// is not read then.
    pub failed: Option<String>,
}

/// Puts the RESULTS/ of `nodes` (one per robot of the DATASET/ at `dataset`, each run with
/// `opts`) together into `out`, in the layout of a one-process decentral run; `extra` is added
/// to the manifest's config (the transport's settings). `started`: when the team's run began
/// (timing.json's wall time).
///
/// # Errors
/// Bad input (the dataset, `out` existing without `force`, a node for a robot not in the
/// dataset or of another dataset); a node that did not finish is not an error (see the module).
pub fn assemble(
    dataset: &Path,
    nodes: &[NodeRun],
    out: &Path,
    opts: &RunOptions,
    extra: serde_json::Map<String, serde_json::Value>,
    force: bool,
    started: Instant,
) -> crate::Result<RunSummary> {
    Ok(assemble_checked(
        dataset, nodes, out, opts, extra, force, started,
    )?)
}

fn assemble_checked(
    dataset: &Path,
    nodes: &[NodeRun],
    out: &Path,
    opts: &RunOptions,
    mut extra: serde_json::Map<String, serde_json::Value>,
    force: bool,
    started: Instant,
) -> anyhow::Result<RunSummary> {
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let names: Vec<String> = ds.robots().to_vec();
    let scenario = dataset_scenario(&ds)?;
    let tag_size = tag_size(&ds, opts.tag_size_m, scenario.as_ref())?;
    let input = TeamInput::read(&ds, opts, scenario.as_ref())?;
    let mut lines = Vec::new();
    let mut incomplete = serde_json::Map::new();
    // Per robot of the dataset: its node's results and file, where it finished.
    let mut done: Vec<Option<(ResultsDir, NodeFile)>> = Vec::new();
    for name in &names {
        let Some(node) = nodes.iter().find(|n| &n.robot == name) else {
            incomplete.insert(name.clone(), "no node was run for it".into());
            done.push(None);
            continue;
        };
        let read = match &node.failed {
            Some(why) => Err(anyhow!("{why}")),
            None => NodeFile::read(&node.dir).and_then(|f| {
                if f.robot != *name || f.robots != names {
                    return Err(bad_input(anyhow!(
                        "{}: a node of robot {} of [{}], not of this dataset's {name}",
                        node.dir.join(NODE_FILE).display(),
                        f.robot,
                        f.robots.join(", ")
                    )));
                }
                Ok((ResultsDir::open(&node.dir)?, f))
            }),
        };
        match read {
            Ok(x) => done.push(Some(x)),
            Err(e) if e.is::<crate::Error>() => return Err(e),
            Err(e) => {
                lines.push(format!(
                    "{name}: incomplete, its node {e}; its results are left out"
                ));
                incomplete.insert(name.clone(), format!("{e}").into());
                done.push(None);
            }
        }
    }
    for n in nodes {
        if !names.contains(&n.robot) {
            return Err(bad_input(anyhow!(
                "{}: no robot named {} (the dataset has {})",
                ds.root().display(),
                n.robot,
                names.join(", ")
            )));
        }
    }
    let parts: Vec<NodePart> = done.iter().flatten().map(|(_, f)| f.part.clone()).collect();
    let assembled = Team::from_parts(names.len(), input.config, &parts);
    let frames = &assembled.frames;
    let held: Vec<HeldMap> = done
        .iter()
        .enumerate()
        .filter_map(|(i, d)| {
            let (_, f) = d.as_ref()?;
            Some(HeldMap {
                me: RobotIndex::new(i)?,
                landmarks: f.landmarks.clone(),
            })
        })
        .collect();
    let (map, written) = team_map(&names, frames, &assembled.equivalences, &held);

    let mut writer = ResultsWriter::create(out, force).map_err(bad_input)?;
    let mut timing = Timing::default();
    let mut robot_frames = BTreeMap::new();
    for (i, d) in done.iter().enumerate() {
        let Some((res, f)) = d else { continue };
        let name = names[i].as_str();
        let frame = &frames[i];
        let frame_timing = res.read_frame_timing(name)?;
        let detections = res.read_detections(name)?.len();
        if frame.root_from_me == Pose::identity() {
            // The node's files are already in its team's frame: as they are (reading a pose
            // back may renormalise its quaternion in the last digit).
            copy_robot_files(res, writer.staging_path(), name)?;
        } else {
            let trajectory: Vec<TumRow> = res
                .read_trajectory(name)?
                .into_iter()
                .map(|r| TumRow {
                    timestamp: r.timestamp,
                    world_from_body: frame
                        .pose(&Pose::from_isometry(&r.world_from_body))
                        .to_isometry(),
                })
                .collect();
            // Each covariance row with the pose it belongs to (the node's own frame).
            let own_poses: BTreeMap<_, Pose> = res
                .read_trajectory(name)?
                .into_iter()
                .map(|r| (r.timestamp, Pose::from_isometry(&r.world_from_body)))
                .collect();
            let covariance: Vec<CovarianceRow> = res
                .read_covariance(name)?
                .into_iter()
                .map(|r| {
                    let pose = own_poses.get(&r.timestamp).ok_or_else(|| {
                        bad_input(anyhow!(
                            "{}: covariance.csv of {name} has a row at {} ns that \
                             trajectory.tum has no pose for",
                            res.root().display(),
                            r.timestamp.0
                        ))
                    })?;
                    Ok(CovarianceRow {
                        timestamp: r.timestamp,
                        covariance: frame.pose_covariance(pose, &r.covariance),
                    })
                })
                .collect::<anyhow::Result<_>>()?;
            writer.write_trajectory(name, &trajectory)?;
            writer.write_covariance(name, &covariance)?;
            copy_robot_files(res, writer.staging_path(), name)?;
        }
        let ms = |g: fn(&nekton_dataset::FrameTimingRow) -> f64| -> Vec<f64> {
            frame_timing.iter().map(g).collect()
        };
        timing
            .stages
            .insert(format!("{name}/frontend"), stage(&ms(|r| r.frontend_ms)));
        timing
            .stages
            .insert(format!("{name}/backend"), stage(&ms(|r| r.backend_ms)));
        robot_frames.insert(
            name.to_owned(),
            RobotFrames {
                frames_processed: f.frames_processed,
                frames_total: f.frames_total,
                solver_failures: f.solver_failures,
                exact_solves: f.exact_solves,
                relocalisations: f.relocalisations,
                sparsification_fallbacks: f.sparsification_fallbacks,
            },
        );
        let r = &f.received;
        lines.push(format!(
            "{name}: {}, {}, {}; node: {:.1} s wall, {} CPU, {} published ({}), {} accepted of \
             {} addressed to it ({} not delivered by the links, {} stale, {} duplicates, {} \
             corrupt, {} foreign), publish-to-fuse median {}",
            count(
                usize::try_from(f.frames_processed).unwrap_or(usize::MAX),
                "frame"
            ),
            count(detections, "detection"),
            count(written[i], "landmark"),
            f.wall_s,
            f.cpu_s
                .map_or_else(|| "unknown".to_owned(), |c| format!("{c:.1} s")),
            count(
                usize::try_from(f.published.packets).unwrap_or(usize::MAX),
                "packet"
            ),
            count(
                usize::try_from(f.published.bytes).unwrap_or(usize::MAX),
                "byte"
            ),
            r.accepted,
            r.packets,
            r.undelivered,
            r.stale,
            r.duplicates,
            r.corrupt,
            r.foreign,
            f.latency_ms
                .median
                .map_or_else(|| "none".to_owned(), |m| format!("{m:.1} ms")),
        ));
    }
    // Each node's record beside the team's results (wall, CPU, packets, latency).
    for (name, d) in names.iter().zip(&done) {
        if let (Some(_), Some(node)) = (d, nodes.iter().find(|n| &n.robot == name)) {
            let from = node.dir.join(NODE_FILE);
            let to = writer.staging_path().join(format!("node-{name}.json"));
            std::fs::copy(&from, &to)
                .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
        }
    }
    let (merges, comm) = team_records(&names, &assembled.merges, &assembled.comm);
    lines.push(team_line(
        &names,
        frames,
        &assembled.stats,
        merges.iter().filter(|m| !m.revoked).count(),
    ));
    writer.write_map_landmarks(&map)?;
    writer.write_merges(&merges)?;
    writer.write_comm(&comm)?;
    let wall_s = started.elapsed().as_secs_f64();
    timing.run = Some(run_timing([wall_s, 0.0], None, false, robot_frames, None));
    writer.write_timing(&timing)?;
    let mut config = run_config(opts, tag_size);
    config.append(&mut extra);
    if !incomplete.is_empty() {
        config.insert("incomplete".into(), incomplete.into());
    }
    writer
        .finish(&ResultsManifest {
            dataset: ds.manifest().scenario.clone(),
            config,
        })
        .with_context(|| format!("finishing {}", out.display()))?;
    Ok(RunSummary { lines })
}

/// Copies robot `name`'s files of `res` that do not depend on its frame (timing, detections,
/// associations, predictions; the trajectory and covariance too when `staging` has none yet)
/// into the RESULTS/ being written at `staging`, byte for byte.
fn copy_robot_files(res: &ResultsDir, staging: &Path, name: &str) -> anyhow::Result<()> {
    let to = staging.join(name);
    std::fs::create_dir_all(&to).with_context(|| format!("creating {}", to.display()))?;
    for file in [
        TRAJECTORY,
        COVARIANCE,
        FRAME_TIMING,
        DETECTIONS,
        ASSOCIATIONS,
        PREDICTIONS,
    ] {
        let from = res.root().join(name).join(file);
        let dest = to.join(file);
        if !from.exists() || dest.exists() {
            continue;
        }
        std::fs::copy(&from, &dest)
            .with_context(|| format!("copying {} to {}", from.display(), dest.display()))?;
    }
    Ok(())
}
