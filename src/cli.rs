//! Argument parsing, subcommand dispatch and error reporting.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use nekton_dataset::import::mrclam::{self, LinkSetting, Options as MrclamOptions};
use nekton_pipeline::{self as pipeline, Setting};

use crate::errors::{bad_input, check_budget, load_scenario};
use crate::progress::Terminal;

/// Exit code for bad input (clap uses the same for bad arguments).
const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for every other failure.
const EXIT_FAILURE: u8 = 1;

#[derive(Parser)]
#[command(
    name = "nekton",
    version,
    about = "Multi-robot underwater visual SLAM with fiducials"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check a scenario file and print it with every default filled in.
    Validate {
        /// The scenario TOML (e.g. datasets/tiny.toml).
        scenario: PathBuf,
    },
    /// Simulate a scenario and write its dataset (DATASET/ of datasets/FORMAT.md).
    Generate {
        /// The scenario TOML.
        scenario: PathBuf,
        /// The dataset directory to create.
        #[arg(long)]
        out: PathBuf,
        /// Write everything but the camera images (IMU, depth, links, truth, labels).
        #[arg(long)]
        no_images: bool,
        /// Replace an existing dataset at --out.
        #[arg(long)]
        force: bool,
        /// Override the scenario's seed (Monte Carlo runs of one scenario).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Where the front-end sees the tags: renders short passes over a grid of altitude, tag
    /// size, water type, speed with exposure and marine snow (the scenario gives the rest),
    /// runs AprilTag on them and writes envelope.json with recall, false detections, corner
    /// error, pixels on the tag and the tag-pose σ per cell, and a recall heat map per tag
    /// size with the recall = 0.95 contour.
    Envelope {
        /// The base scenario TOML (seabed, camera, lamp, sensor noise, other effects).
        scenario: PathBuf,
        /// The directory to create.
        #[arg(long)]
        out: PathBuf,
        /// The grid, TOML (keys altitude_m, tag_size_m, jerlov, speed_mps, exposure_ms,
        /// marine_snow_per_litre, frames; README). Default: 4 altitudes x 2 tag sizes x 5
        /// water types, 10 frames each.
        #[arg(long)]
        grid: Option<PathBuf>,
        /// Keep each cell's dataset under OUT/cells/.
        #[arg(long)]
        keep_cells: bool,
        /// Replace an existing directory at --out.
        #[arg(long)]
        force: bool,
    },
    /// Convert a recorded dataset into a DATASET/ (format version 3: odometry, range–bearing,
    /// ground truth, point landmarks, and links drawn from the true distances).
    Import {
        #[command(subcommand)]
        what: ImportWhat,
    },
    /// Evaluate RESULTS against their dataset's truth; several RESULTS give one comparison.
    Eval {
        /// The dataset directory.
        dataset: PathBuf,
        /// One or more results directories.
        #[arg(required = true)]
        results: Vec<PathBuf>,
        /// The report directory (metrics.json, report.md, plots).
        #[arg(long)]
        out: PathBuf,
    },
    /// Generate datasets/demo.toml with images (three AUVs, ids reused, 30% packet loss), run
    /// the pipeline (AprilTag, JCBB, SEIF, geometric merging), evaluate; prints the report
    /// (and, built with rerun, writes DIR/demo.rrd with every 10th image).
    Demo {
        /// Where the dataset, results and report go.
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        /// The scenario to demo.
        #[arg(long, default_value = "datasets/demo.toml")]
        scenario: PathBuf,
    },
    /// Benchmarks: each candidate against its baseline in the same run, as JSON.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
    /// AprilTag detection only: RESULTS/ with each robot's detections.csv.
    Detect {
        /// The dataset directory (with images).
        dataset: PathBuf,
        /// The results directory to create.
        #[arg(long)]
        out: PathBuf,
        /// Tag size in metres (default: the dataset's scenario.toml).
        #[arg(long)]
        tag_size: Option<f64>,
        /// Also detect on the image's grey opening of this radius (marine snow removed); 0 =
        /// off (as for nekton run).
        #[arg(long, value_name = "N", default_value_t = 0)]
        despeckle_px: u32,
        /// Also detect on the image divided by its local white level (caustics divided out);
        /// 0 = off (as for nekton run).
        #[arg(long, value_name = "N", default_value_t = 0)]
        flatten_px: u32,
        /// Replace existing results at --out.
        #[arg(long)]
        force: bool,
    },
    /// Run the pipeline (front-end, association, back-end) on a dataset; writes RESULTS/.
    Run(RunArgs),
    /// Run one robot of a dataset as its own process: it replays its sensor streams as if
    /// live, runs its front-end and filters, and exchanges map summaries with the team's
    /// other nodes over Zenoh (needs a build with the `zenoh` feature).
    Node(crate::node::NodeArgs),
    /// Write a rerun recording (.rrd) of one or more RESULTS/ of a dataset: images,
    /// detections, predicted corners and gates, trajectories, maps, merges, NEES and bytes on
    /// one timeline; open it with `rerun RUN.rrd`.
    View {
        /// The dataset directory.
        dataset: PathBuf,
        /// One or more results directories of that dataset (side by side, by run name).
        #[arg(required = true)]
        results: Vec<PathBuf>,
        /// The recording to write.
        #[arg(long, value_name = "RUN.rrd")]
        out: PathBuf,
        /// Log every Nth frame's image (detections and poses go in at every frame).
        #[arg(long, value_name = "N", default_value_t = 1)]
        image_every: usize,
        /// Log no images.
        #[arg(long)]
        no_images: bool,
        /// Replace an existing recording at --out.
        #[arg(long)]
        force: bool,
    },
}

/// `nekton run`'s arguments.
#[derive(clap::Args)]
struct RunArgs {
    /// The dataset directory.
    dataset: PathBuf,
    /// The results directory to create.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    pipe: PipelineArgs,
    /// How the robots of a decentral team run: all in this process (inprocess), or one
    /// `nekton node` process per robot exchanging over Zenoh on loopback (zenoh; needs a
    /// build with the `zenoh` feature).
    #[arg(long, value_enum, default_value = "inprocess")]
    transport: TransportArg,
    /// --transport zenoh: Zenoh's own JSON5 config file, handed to every node (join an
    /// existing Zenoh network; an outside peer can listen on nekton/**).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// --transport zenoh: replay speed of the nodes, mission seconds per wall second, or max.
    #[arg(long, default_value = "max")]
    speed: String,
    /// --transport zenoh: the team's key (nodes exchange on nekton/<team>/…).
    #[arg(long, default_value = "nekton")]
    team: String,
    /// Also write a rerun recording of the run (as `nekton view` does) to this file, with the
    /// associator's predictions and gates.
    #[arg(long, value_name = "RUN.rrd")]
    rerun: Option<PathBuf>,
    /// Replace existing results at --out (and an existing --rerun recording).
    #[arg(long)]
    force: bool,
}

/// `--transport`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TransportArg {
    /// Every robot in this process.
    Inprocess,
    /// One `nekton node` process per robot, over Zenoh.
    Zenoh,
}

/// The pipeline's settings, shared by `nekton run` and `nekton node`.
#[derive(clap::Args, Clone)]
pub(crate) struct PipelineArgs {
    /// Estimator.
    #[arg(long, value_enum, default_value = "eseif")]
    backend: BackendArg,
    /// Data association: jcbb (ids as evidence, one frame's detections matched jointly),
    /// nn (gated nearest neighbour) or id (trust ids: the naive baseline, wrong when ids repeat).
    #[arg(long, value_enum, default_value = "jcbb")]
    association: AssociationArg,
    /// Front-end: AprilTag on the images, or the dataset's labels plus pixel noise.
    #[arg(long, value_enum, default_value = "apriltag")]
    frontend: FrontendArg,
    /// Corner noise the labels front-end adds (and the filter assumes), pixels.
    #[arg(long, default_value_t = 0.5)]
    label_noise_px: f64,
    /// Seed of the labels front-end's noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Most landmarks linked to the robot (SEIF, ESEIF).
    #[arg(long, default_value_t = 10)]
    max_active: usize,
    /// Tag size in metres (default: the dataset's scenario.toml).
    #[arg(long)]
    tag_size: Option<f64>,
    /// Multi-robot mode: decentral (own filter per robot, map summaries over the acoustic
    /// links, merging), alone (no communication) or central (the reference: one joint EKF
    /// over all robots from their known starts, formation-coupled where the scenario is).
    #[arg(long, value_enum, default_value = "decentral")]
    mode: ModeArg,
    /// How a robot matches another's landmarks: geometric (ids verified by RANSAC and
    /// Mahalanobis gating) or id (trust ids, the naive baseline).
    #[arg(long, value_enum, default_value = "geometric")]
    merge: MergeArg,
    /// Take the map frames from the scenario's start poses instead of estimating the
    /// alignment between robots' maps.
    #[arg(long)]
    known_initial_poses: bool,
    /// Fault injection: fraction of delivered packets with one corrupted byte (they fail
    /// their checksum and are dropped and counted).
    #[arg(long, default_value_t = 0.0)]
    corrupt_rate: f64,
    /// Merge: accept alignments the ambiguity ratio and the chance test would refuse
    /// (pairwise consistency, the conflict test and the revocation of links the grown maps
    /// contradict stay). For studying false merges on aliased tag layouts, not for surveys.
    #[arg(long)]
    permissive_alignment: bool,
    /// Prediction-guided detection (apriltag front-end): search regions of interest around
    /// the filter's predicted corners, the full frame every 10 frames and when the
    /// prediction is poor.
    #[arg(long)]
    roi: bool,
    /// AprilTag front-end: also detect on the image's grey opening of this radius (bright
    /// specks and streaks narrower than 2 N + 1 pixels removed: marine snow), keeping the tags
    /// found only there; 0 = off. Doubles the detector's time.
    #[arg(long, value_name = "N", default_value_t = 0)]
    despeckle_px: u32,
    /// AprilTag front-end: also detect on the image divided by its local white level over a
    /// (2 N + 1)² square (sunlight caustics divided out; N near the tags' cell width in
    /// pixels), keeping the tags found only there; 0 = off. Another detector run.
    #[arg(long, value_name = "N", default_value_t = 0)]
    flatten_px: u32,
    /// Central mode: ignore the formation coupling (the uncoupled baseline).
    #[arg(long)]
    no_coupling: bool,
    /// Central mode: spread of the formation error the coupling factor assumes, metres.
    #[arg(long, default_value_t = pipeline::DEFAULT_COUPLING_SIGMA_M)]
    coupling_sigma: f64,
    /// Benchmarking: a wall-time budget for the run, seconds from its start; once spent, the
    /// filters process no more frames, and the summary and timing.json say how many were
    /// processed (where it stops depends on the machine: such results are not reproducible).
    #[arg(long, value_name = "S")]
    time_budget_s: Option<f64>,
    /// Also write each robot's predictions.csv: every landmark the associator predicted for a
    /// frame, with the innovation covariance of its gate (--rerun turns it on).
    #[arg(long)]
    predictions: bool,
    /// Central mode on a recorded dataset (odom0/, rb0/): fuse the robots' range-bearing
    /// readings of each other as joint factors (without it they are counted, not used).
    #[arg(long)]
    robot_readings: bool,
}

impl RunArgs {
    /// The checked run settings (a bad value is the user's input's fault).
    fn options(&self) -> anyhow::Result<pipeline::RunOptions> {
        self.pipe.options(self.rerun.is_some())
    }
}

impl PipelineArgs {
    /// The checked run settings (a bad value is the user's input's fault); `rerun`: a
    /// recording is wanted (it needs the predictions).
    pub(crate) fn options(&self, rerun: bool) -> anyhow::Result<pipeline::RunOptions> {
        let opts = pipeline::RunOptions {
            frontend: self.frontend.into(),
            backend: self.backend.into(),
            association: self.association.into(),
            label_noise_px: self.label_noise_px,
            seed: self.seed,
            max_active: self.max_active,
            tag_size_m: self.tag_size,
            mode: self.mode.into(),
            merge: self.merge.into(),
            known_initial_poses: self.known_initial_poses,
            corrupt_rate: self.corrupt_rate,
            permissive_alignment: self.permissive_alignment,
            roi: self.roi,
            despeckle_px: self.despeckle_px,
            flatten_px: self.flatten_px,
            coupling: !self.no_coupling,
            coupling_sigma_m: self.coupling_sigma,
            time_budget_s: self.time_budget_s,
            predictions: self.predictions || rerun,
            robot_readings: self.robot_readings,
        };
        // The library's checks, naming the flags.
        opts.validate_named(|setting| match setting {
            Setting::CouplingSigma => "--coupling-sigma",
            Setting::CorruptRate => "--corrupt-rate",
            Setting::LabelNoise => "--label-noise-px",
            Setting::MaxActive => "--max-active",
            Setting::TagSize => "--tag-size",
            Setting::TimeBudget => "--time-budget-s",
            Setting::Roi => "--roi",
            Setting::Mode => "--mode",
            Setting::Despeckle => "--despeckle-px",
            Setting::Flatten => "--flatten-px",
        })?;
        Ok(opts)
    }

    /// The flags that give these settings (a node's command line).
    #[cfg_attr(not(feature = "zenoh"), allow(dead_code))]
    pub(crate) fn to_args(&self) -> Vec<String> {
        fn value(v: &impl clap::ValueEnum) -> String {
            v.to_possible_value()
                .map(|p| p.get_name().to_owned())
                .unwrap_or_default()
        }
        let mut a: Vec<String> = vec![
            "--backend".into(),
            value(&self.backend),
            "--association".into(),
            value(&self.association),
            "--frontend".into(),
            value(&self.frontend),
            "--label-noise-px".into(),
            self.label_noise_px.to_string(),
            "--seed".into(),
            self.seed.to_string(),
            "--max-active".into(),
            self.max_active.to_string(),
            "--mode".into(),
            value(&self.mode),
            "--merge".into(),
            value(&self.merge),
            "--corrupt-rate".into(),
            self.corrupt_rate.to_string(),
            "--coupling-sigma".into(),
            self.coupling_sigma.to_string(),
        ];
        if let Some(t) = self.tag_size {
            a.extend(["--tag-size".into(), t.to_string()]);
        }
        if let Some(t) = self.time_budget_s {
            a.extend(["--time-budget-s".into(), t.to_string()]);
        }
        for (on, flag) in [
            (self.known_initial_poses, "--known-initial-poses"),
            (self.permissive_alignment, "--permissive-alignment"),
            (self.roi, "--roi"),
            (self.no_coupling, "--no-coupling"),
            (self.predictions, "--predictions"),
            (self.robot_readings, "--robot-readings"),
        ] {
            if on {
                a.push(flag.into());
            }
        }
        a
    }
}

/// `--frontend`: where the tag measurements come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FrontendArg {
    /// AprilTag detection on the images.
    Apriltag,
    /// The exact corner labels plus Gaussian pixel noise (no images needed).
    Labels,
}

impl From<FrontendArg> for pipeline::FrontendKind {
    fn from(a: FrontendArg) -> Self {
        match a {
            FrontendArg::Apriltag => Self::Apriltag,
            FrontendArg::Labels => Self::Labels,
        }
    }
}

/// `--backend`: the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum BackendArg {
    /// Sparse extended information filter.
    Seif,
    /// Exactly sparse extended information filter.
    Eseif,
    /// Dense EKF baseline.
    Ekf,
}

impl From<BackendArg> for pipeline::BackendKind {
    fn from(a: BackendArg) -> Self {
        match a {
            BackendArg::Seif => Self::Seif,
            BackendArg::Eseif => Self::Eseif,
            BackendArg::Ekf => Self::Ekf,
        }
    }
}

/// `--association`: how detections are matched with landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum AssociationArg {
    /// Trust tag ids (wrong when ids repeat): the naive baseline, not the default.
    Id,
    /// Id plus χ² 99% gating of the predicted corners, nearest compatible.
    Nn,
    /// Joint compatibility branch and bound over each frame's detections.
    Jcbb,
}

impl From<AssociationArg> for pipeline::AssociationKind {
    fn from(a: AssociationArg) -> Self {
        match a {
            AssociationArg::Id => Self::Id,
            AssociationArg::Nn => Self::Nn,
            AssociationArg::Jcbb => Self::Jcbb,
        }
    }
}

/// `--mode`: how the robots work together.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ModeArg {
    /// Each robot its own filter; map summaries exchanged over the acoustic links and merged.
    Decentral,
    /// Each robot alone: no messages, no merges.
    Alone,
    /// Each robot on its motion model alone, no measurement updates (recorded datasets:
    /// the baseline).
    DeadReckoning,
    /// The reference: one joint EKF over all robots and one map (known initial poses).
    Central,
}

impl From<ModeArg> for pipeline::ModeKind {
    fn from(a: ModeArg) -> Self {
        match a {
            ModeArg::Decentral => Self::Decentral,
            ModeArg::Alone => Self::Alone,
            ModeArg::DeadReckoning => Self::DeadReckoning,
            ModeArg::Central => Self::Central,
        }
    }
}

/// `--merge`: how a receiver matches another robot's landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MergeArg {
    /// Id matches verified geometrically (RANSAC + Mahalanobis).
    Geometric,
    /// Trust tag ids (the naive baseline).
    Id,
}

impl From<MergeArg> for pipeline::MergeKind {
    fn from(a: MergeArg) -> Self {
        match a {
            MergeArg::Geometric => Self::Geometric,
            MergeArg::Id => Self::Id,
        }
    }
}

#[derive(Subcommand)]
enum ImportWhat {
    /// MR.CLAM (UTIAS Multi-Robot Cooperative Localization and Mapping, Leung et al. 2011):
    /// a directory of Barcodes.dat, Landmark_Groundtruth.dat and RobotN_*.dat files. Prints
    /// what it wrote and every pitfall it dropped or merged, one count a line.
    Mrclam(MrclamArgs),
}

/// `nekton import mrclam`'s arguments (the link model's defaults: `Options::default()`).
#[derive(clap::Args)]
struct MrclamArgs {
    /// The MR.CLAM directory (e.g. MRCLAM_Dataset6/).
    dir: PathBuf,
    /// The dataset directory to create.
    #[arg(long)]
    out: PathBuf,
    /// Link range, metres: where the drawn link's strength D is 0.5.
    #[arg(long, default_value_t = MrclamOptions::default().links.range_m)]
    range_m: f64,
    /// Width of the link strength's logistic fall-off around --range-m, metres.
    #[arg(long, default_value_t = MrclamOptions::default().links.falloff_m)]
    falloff_m: f64,
    /// Packet loss independent of range: delivered with probability (1 − loss) · D.
    #[arg(long, default_value_t = MrclamOptions::default().links.packet_loss)]
    loss: f64,
    /// Seed of the loss draws.
    #[arg(long, default_value_t = MrclamOptions::default().links.seed)]
    seed: u64,
    /// Link bandwidth, bits per second (recorded in the manifest for the run).
    #[arg(long, default_value_t = MrclamOptions::default().links.bandwidth_bps)]
    bandwidth_bps: f64,
    /// Largest message per slot, bytes (recorded in the manifest for the run).
    #[arg(long, default_value_t = MrclamOptions::default().links.max_message_bytes)]
    max_message_bytes: u32,
    /// Link slot length, seconds.
    #[arg(long, default_value_t = MrclamOptions::default().links.slot_s)]
    slot_s: f64,
    /// The dataset's name (default: the source directory's name).
    #[arg(long)]
    name: Option<String>,
    /// Replace an existing dataset at --out.
    #[arg(long)]
    force: bool,
}

impl MrclamArgs {
    /// The importer's options, checked, naming the flags.
    fn options(&self) -> anyhow::Result<MrclamOptions> {
        let options = MrclamOptions {
            name: self.name.clone(),
            links: nekton_dataset::LinkModel {
                range_m: self.range_m,
                falloff_m: self.falloff_m,
                packet_loss: self.loss,
                bandwidth_bps: self.bandwidth_bps,
                max_message_bytes: self.max_message_bytes,
                slot_s: self.slot_s,
                seed: self.seed,
            },
            force: self.force,
        };
        options
            .validate_named(|setting| match setting {
                LinkSetting::Range => "--range-m",
                LinkSetting::Falloff => "--falloff-m",
                LinkSetting::Loss => "--loss",
                LinkSetting::Bandwidth => "--bandwidth-bps",
                LinkSetting::MaxMessageBytes => "--max-message-bytes",
                LinkSetting::Slot => "--slot-s",
            })
            .map_err(bad_input)?;
        Ok(options)
    }
}

#[derive(Subcommand)]
enum BenchWhat {
    /// SEIF and ESEIF step time at 100, 1 000, 10 000 landmarks; dense EKF at 100 and 1 000.
    Seif {
        /// Where to write the JSON.
        #[arg(long)]
        out: PathBuf,
        /// Timed steps per configuration (plus a fifth as many untimed warm-up steps).
        #[arg(long, default_value_t = 100)]
        steps: usize,
    },
    /// Raw apriltag detection vs the whole front-end per frame; recall and corner error vs labels.
    Frontend {
        /// A dataset with images.
        dataset: PathBuf,
        /// Where to write the JSON.
        #[arg(long)]
        out: PathBuf,
    },
    /// Map merging: bytes, merge latency, map error at 0/30/60% packet loss, geometric vs id.
    Merge {
        /// The multi-robot scenario (generated without images at each loss level).
        scenario: PathBuf,
        /// Where to write the JSON.
        #[arg(long)]
        out: PathBuf,
    },
    /// A recorded dataset (nekton import mrclam) in every mode against dead reckoning and
    /// central in the same run: wall time, real-time factor, filter time per frame, accuracy.
    Recorded {
        /// The recorded dataset.
        dataset: PathBuf,
        /// Where to write the JSON.
        #[arg(long)]
        out: PathBuf,
    },
    /// The whole pipeline (labels, JCBB) per back-end as the map grows: frame time by map
    /// size, real-time factor, peak memory; the dense EKF under a time budget.
    Pipeline {
        /// The scenario (generated without images into a work directory).
        scenario: PathBuf,
        /// Where to write the JSON.
        #[arg(long)]
        out: PathBuf,
        /// Time budget of each back-end's run, seconds (default: none, SEIF and ESEIF run to
        /// the end); the EKF's is the smaller of this and --ekf-budget-s.
        #[arg(long, value_name = "S")]
        budget_s: Option<f64>,
        /// The dense EKF's time budget, seconds.
        #[arg(long, value_name = "S", default_value_t = crate::bench::DEFAULT_EKF_BUDGET_S)]
        ekf_budget_s: f64,
        /// Keep the generated dataset and each back-end's results in this new directory.
        #[arg(long, value_name = "DIR")]
        keep: Option<PathBuf>,
    },
    /// Render + readback + PNG encode per frame vs the front-end on the same frames.
    Render {
        /// The scenario whose first robot's frames are rendered.
        scenario: PathBuf,
        /// Where to write the JSON.
        #[arg(long)]
        out: PathBuf,
    },
}

/// Parses arguments, runs the subcommand, and turns any error into one line and an exit code.
pub(crate) fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            let line = format!("{err:#}").replace('\n', " ");
            // Nothing sensible is left to do if stderr itself is gone.
            let _ = writeln!(std::io::stderr(), "error: {line}");
            let bad = err.chain().any(|c| {
                c.downcast_ref::<pipeline::Error>()
                    .is_some_and(pipeline::Error::is_bad_input)
            });
            if bad {
                ExitCode::from(EXIT_BAD_INPUT)
            } else {
                ExitCode::from(EXIT_FAILURE)
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Validate { scenario } => {
            let s = load_scenario(&scenario)?;
            let text = s.to_toml_string()?;
            std::io::stdout()
                .write_all(text.as_bytes())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Generate {
            scenario,
            out,
            no_images,
            force,
            seed,
        } => {
            let mut s = load_scenario(&scenario)?;
            if let Some(seed) = seed {
                s.seed = seed;
            }
            let summary = pipeline::generate(&s, &out, force, !no_images, &Terminal::default())?;
            writeln!(std::io::stdout(), "{}: {summary}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Envelope {
            scenario,
            out,
            grid,
            keep_cells,
            force,
        } => {
            let s = load_scenario(&scenario)?;
            let grid = match grid {
                Some(path) => pipeline::envelope::Grid::load(&path)?,
                None => pipeline::envelope::Grid::default(),
            };
            let summary = pipeline::envelope::envelope(
                &s,
                &grid,
                &out,
                force,
                keep_cells,
                &Terminal::default(),
            )?;
            let mut stdout = std::io::stdout();
            for line in &summary.lines {
                writeln!(stdout, "{line}").context("writing to stdout")?;
            }
            writeln!(
                stdout,
                "{} cells: {}",
                summary.envelope.cells.len(),
                out.join("envelope.json").display()
            )
            .context("writing to stdout")?;
            Ok(())
        }
        Command::Detect {
            dataset,
            out,
            tag_size,
            despeckle_px,
            flatten_px,
            force,
        } => {
            pipeline::check_tag_size("--tag-size", tag_size)?;
            let options = pipeline::RunOptions {
                tag_size_m: tag_size,
                despeckle_px,
                flatten_px,
                ..pipeline::RunOptions::default()
            };
            options.validate_named(|s| match s {
                Setting::TagSize => "--tag-size",
                Setting::Despeckle => "--despeckle-px",
                Setting::Flatten => "--flatten-px",
                _ => s.field(),
            })?;
            let summary = pipeline::detect(&dataset, &out, &options, force, &Terminal::default())?;
            let mut stdout = std::io::stdout();
            for line in &summary.lines {
                writeln!(stdout, "{line}").context("writing to stdout")?;
            }
            writeln!(stdout, "results: {}", out.display()).context("writing to stdout")?;
            Ok(())
        }
        Command::Import {
            what: ImportWhat::Mrclam(args),
        } => {
            let options = args.options()?;
            let summary = mrclam::import(&args.dir, &args.out, &options).map_err(bad_input)?;
            let mut stdout = std::io::stdout();
            for line in summary.lines() {
                writeln!(stdout, "{line}").context("writing to stdout")?;
            }
            Ok(())
        }
        Command::Eval {
            dataset,
            results,
            out,
        } => {
            let e = pipeline::evaluate(&dataset, &results, &out)?;
            print_eval(&e)
        }
        Command::Demo { out, scenario } => {
            let e = pipeline::demo(&out, &scenario, &Terminal::default())?;
            print_eval(&e)?;
            crate::view::demo_recording(&out)
        }
        Command::Bench {
            what: BenchWhat::Frontend { dataset, out },
        } => {
            let report = crate::bench::bench_frontend(&dataset, &out)?;
            let text = serde_json::to_string_pretty(&report["ratios"])?;
            writeln!(std::io::stdout(), "{}\n{text}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Bench {
            what: BenchWhat::Render { scenario, out },
        } => {
            let s = load_scenario(&scenario)?;
            let report = crate::bench::bench_render(&s, &out)?;
            let text = serde_json::to_string_pretty(&report["ratios"])?;
            writeln!(std::io::stdout(), "{}\n{text}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Bench {
            what: BenchWhat::Merge { scenario, out },
        } => {
            let s = load_scenario(&scenario)?;
            let report = crate::bench::bench_merge(&s, &out)?;
            let text = serde_json::to_string_pretty(&report["ratios"])?;
            writeln!(std::io::stdout(), "{}\n{text}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Bench {
            what: BenchWhat::Recorded { dataset, out },
        } => {
            let report = crate::bench::bench_recorded(&dataset, &out)?;
            let text = serde_json::to_string_pretty(&report["ratios"])?;
            writeln!(std::io::stdout(), "{}\n{text}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Bench {
            what:
                BenchWhat::Pipeline {
                    scenario,
                    out,
                    budget_s,
                    ekf_budget_s,
                    keep,
                },
        } => {
            if let Some(b) = budget_s {
                check_budget("--budget-s", b)?;
            }
            check_budget("--ekf-budget-s", ekf_budget_s)?;
            let s = load_scenario(&scenario)?;
            let bench = crate::bench::PipelineBench {
                budget_s,
                ekf_budget_s,
                keep,
            };
            let report = crate::bench::bench_pipeline(&s, &out, &bench)?;
            let table = crate::bench::summary_table(&report);
            writeln!(std::io::stdout(), "{}\n{table}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::Bench {
            what: BenchWhat::Seif { out, steps },
        } => {
            let report = crate::bench::bench_seif(&out, steps)?;
            let text = serde_json::to_string_pretty(&report["ratios"])?;
            writeln!(std::io::stdout(), "{}\n{text}", out.display())
                .context("writing to stdout")?;
            Ok(())
        }
        Command::View {
            dataset,
            results,
            out,
            image_every,
            no_images,
            force,
        } => {
            if image_every == 0 {
                return Err(bad_input(anyhow::anyhow!(
                    "--image-every must be at least 1 (--no-images logs none)"
                )));
            }
            let image_every = if no_images { 0 } else { image_every };
            crate::view::record(&dataset, &results, &out, image_every, force)
        }
        Command::Node(args) => crate::node::node(&args),
        Command::Run(args) => {
            let opts = args.options()?;
            if let Some(rrd) = &args.rerun {
                // Before the run, not after it: a long run is not wasted on a refused path.
                crate::view::check_out(rrd, args.force)?;
            }
            if args.transport == TransportArg::Zenoh {
                crate::node::run_zenoh(&crate::node::ZenohRun {
                    dataset: &args.dataset,
                    out: &args.out,
                    pipe: &args.pipe,
                    zenoh_config: args.zenoh_config.as_deref(),
                    speed: &args.speed,
                    team: &args.team,
                    force: args.force,
                })?;
            } else {
                for (flag, set) in [
                    ("--zenoh-config", args.zenoh_config.is_some()),
                    ("--speed", args.speed != "max"),
                    ("--team", args.team != "nekton"),
                ] {
                    if set {
                        return Err(bad_input(anyhow::anyhow!(
                            "{flag} is for --transport zenoh"
                        )));
                    }
                }
                let summary = pipeline::run(
                    &args.dataset,
                    &args.out,
                    &opts,
                    args.force,
                    &Terminal::default(),
                )?;
                let mut stdout = std::io::stdout();
                for line in &summary.lines {
                    writeln!(stdout, "{line}").context("writing to stdout")?;
                }
                writeln!(stdout, "results: {}", args.out.display()).context("writing to stdout")?;
            }
            if let Some(rrd) = &args.rerun {
                crate::view::record(
                    &args.dataset,
                    std::slice::from_ref(&args.out),
                    rrd,
                    1,
                    args.force,
                )?;
            }
            Ok(())
        }
    }
}

fn print_eval(e: &pipeline::EvalOutput) -> anyhow::Result<()> {
    write!(std::io::stdout(), "{}", e.printed(&e.report_md)).context("writing to stdout")
}

/// A panic is a bug, but the user still gets one line and a non-zero exit, not a backtrace.
pub(crate) fn install_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let location = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()));
        let payload = info
            .payload()
            .downcast_ref::<&str>()
            .map(ToString::to_string)
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let _ = writeln!(
            std::io::stderr(),
            "error: internal error (a bug in nekton, please report it): {}{}",
            payload.replace('\n', " "),
            location.unwrap_or_default()
        );
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `nekton run`'s flag defaults are `RunOptions::default()`, the settings the demo and the
    /// benches start from: a default changed in one place and not the other fails here.
    #[test]
    fn run_flag_defaults_are_the_run_options_defaults() {
        let cli = Cli::try_parse_from(["nekton", "run", "ds", "--out", "res"]).expect("parses");
        let Command::Run(args) = cli.command else {
            panic!("not the run command");
        };
        let opts = args.options().expect("defaults are valid");
        assert_eq!(opts, pipeline::RunOptions::default());
        assert_eq!(opts.association, pipeline::AssociationKind::Jcbb);
    }
}
