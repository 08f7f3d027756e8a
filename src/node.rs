//! `nekton node` (one robot as its own process over Zenoh) and `nekton run --transport zenoh`
//! (one such process per robot on this machine, their RESULTS/ put together).
// Without the `zenoh` feature only the argument checks and their errors are built.
#![cfg_attr(not(feature = "zenoh"), allow(unused_imports, dead_code))]

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context as _, anyhow};
use nekton_pipeline::node::Speed;

use crate::cli::PipelineArgs;
use crate::errors::bad_input;

/// `nekton node`'s arguments.
#[derive(clap::Args)]
pub(crate) struct NodeArgs {
    /// The dataset directory (every node of the team reads the same one).
    dataset: PathBuf,
    /// The robot this node runs (a name of the dataset's manifest).
    #[arg(long)]
    robot: String,
    /// Its results directory (a one-robot RESULTS/ in its own map frame, and node.json).
    #[arg(long)]
    out: PathBuf,
    /// The team's key: nodes exchange on nekton/<team>/<robot>/summary; teams with other keys
    /// on the same network never see each other's packets.
    #[arg(long, default_value = "nekton")]
    team: String,
    /// Replay speed: mission seconds per wall second (1: as if live), or max.
    #[arg(long, default_value = "1")]
    speed: String,
    /// Which packets it accepts: dataset (only those the dataset's comm/links.csv says each
    /// slot's link delivered: the loss pattern of the in-process run) or live (whatever the
    /// network delivers).
    #[arg(long, value_enum, default_value = "dataset")]
    channel: ChannelArg,
    /// Zenoh's own JSON5 config file (mode, endpoints, scouting).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<PathBuf>,
    /// A Zenoh endpoint to listen on, e.g. tcp/127.0.0.1:7447 (repeatable; added to the
    /// config file's).
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// A Zenoh endpoint to connect to (repeatable; added to the config file's). Peers that
    /// are not up yet are retried.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// Peer mode with multicast scouting off: only the endpoints given are used.
    #[arg(long)]
    loopback_only: bool,
    /// The team's start (the first slot's wall time), Unix ns: nodes started apart share it,
    /// and a node started late replays at full speed until it has caught up. Default: when
    /// this node has heard its peers.
    #[arg(long, value_name = "NS")]
    start_unix_ns: Option<u64>,
    /// Packets stamped more than this many mission seconds before the node's slot are dropped
    /// and counted.
    #[arg(long, default_value_t = 60.0)]
    horizon_s: f64,
    /// Longest wait for a peer's end of slot, seconds; a peer that exceeds it is not waited
    /// for again until it catches up.
    #[arg(long, default_value_t = 2.0)]
    sync_timeout_s: f64,
    /// Longest wait at the start for every peer to be heard, seconds.
    #[arg(long, default_value_t = 10.0)]
    startup_timeout_s: f64,
    #[command(flatten)]
    pipe: PipelineArgs,
    /// Replace existing results at --out.
    #[arg(long)]
    force: bool,
}

/// `--channel`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ChannelArg {
    /// As the dataset's link log says.
    Dataset,
    /// Whatever the network delivers.
    Live,
}

/// `--speed`: a positive number or `max`.
pub(crate) fn parse_speed(flag: &str, s: &str) -> anyhow::Result<Speed> {
    if s == "max" {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(Speed::Factor(x)),
        _ => Err(bad_input(anyhow!(
            "{flag} {s:?}: expected a positive number (mission seconds per wall second) or max"
        ))),
    }
}

/// A duration flag: finite, ≥ 0 seconds.
fn seconds(flag: &str, s: f64) -> anyhow::Result<Duration> {
    if s.is_finite() && s >= 0.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(bad_input(anyhow!("{flag} {s}: expected seconds ≥ 0")))
    }
}

impl NodeArgs {
    fn node_options(&self) -> anyhow::Result<nekton_pipeline::node::NodeOptions> {
        if !(self.horizon_s.is_finite() && self.horizon_s >= 0.0) {
            return Err(bad_input(anyhow!(
                "--horizon-s {}: expected seconds ≥ 0",
                self.horizon_s
            )));
        }
        Ok(nekton_pipeline::node::NodeOptions {
            speed: parse_speed("--speed", &self.speed)?,
            channel: match self.channel {
                ChannelArg::Dataset => nekton_pipeline::node::ChannelMode::Dataset,
                ChannelArg::Live => nekton_pipeline::node::ChannelMode::Live,
            },
            start_unix_ns: self.start_unix_ns,
            horizon_s: self.horizon_s,
            sync_timeout: seconds("--sync-timeout-s", self.sync_timeout_s)?,
            startup_timeout: seconds("--startup-timeout-s", self.startup_timeout_s)?,
            ..nekton_pipeline::node::NodeOptions::new(&self.robot, &self.team)
        })
    }
}

/// The error of a build without Zenoh.
#[cfg(not(feature = "zenoh"))]
fn no_zenoh(what: &str) -> anyhow::Error {
    bad_input(anyhow!(
        "{what} needs Zenoh, and this nekton was built without it (cargo build --release \
         --features zenoh, or make build-full)"
    ))
}

/// `nekton node`.
pub(crate) fn node(args: &NodeArgs) -> anyhow::Result<()> {
    let opts = args.pipe.options(false)?;
    let node = args.node_options()?;
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = (opts, node);
        Err(no_zenoh("nekton node"))
    }
    #[cfg(feature = "zenoh")]
    {
        use nekton_pipeline::zenoh_transport::{ZenohSettings, ZenohTransport};
        // The dataset and robot first: a session is not opened for a node that cannot run.
        let ds = nekton_dataset::DatasetDir::open(&args.dataset).map_err(bad_input)?;
        if !ds.robots().contains(&args.robot) {
            return Err(bad_input(anyhow!(
                "{}: no robot named {} (the dataset has {})",
                args.dataset.display(),
                args.robot,
                ds.robots().join(", ")
            )));
        }
        if args.out.exists() && !args.force {
            return Err(bad_input(anyhow!(
                "{} exists (--force replaces it)",
                args.out.display()
            )));
        }
        let mut transport = ZenohTransport::open(
            &args.robot,
            &args.team,
            &ZenohSettings {
                config_file: args.zenoh_config.clone(),
                listen: args.listen.clone(),
                connect: args.connect.clone(),
                loopback_only: args.loopback_only,
            },
        )?;
        let summary = nekton_pipeline::node::run_node(
            &args.dataset,
            &args.out,
            &opts,
            &node,
            &mut transport,
            args.force,
            &crate::progress::Terminal::default(),
        )?;
        let mut stdout = std::io::stdout();
        for line in &summary.lines {
            writeln!(stdout, "{line}").context("writing to stdout")?;
        }
        writeln!(stdout, "results: {}", args.out.display()).context("writing to stdout")?;
        Ok(())
    }
}

/// What `nekton run --transport zenoh` needs besides the pipeline's settings.
pub(crate) struct ZenohRun<'a> {
    pub dataset: &'a Path,
    pub out: &'a Path,
    pub pipe: &'a PipelineArgs,
    pub zenoh_config: Option<&'a Path>,
    pub speed: &'a str,
    pub team: &'a str,
    pub force: bool,
}

/// `nekton run --transport zenoh`: one `nekton node` per robot of the dataset on loopback
/// (peer mode, multicast scouting off, each listening on a free port of 127.0.0.1 and
/// connecting to the others), waited for; their RESULTS/ put together at `out`. Each node's
/// pid is printed as it starts, its output goes to `<out>.nodes/<robot>.log` (kept when a
/// node failed).
pub(crate) fn run_zenoh(r: &ZenohRun<'_>) -> anyhow::Result<()> {
    let opts = r.pipe.options(false)?;
    parse_speed("--speed", r.speed)?;
    if opts.mode != nekton_pipeline::ModeKind::Decentral {
        return Err(bad_input(anyhow!(
            "--transport zenoh runs a decentral team (--mode decentral), not --mode {}",
            opts.mode.name()
        )));
    }
    #[cfg(not(feature = "zenoh"))]
    {
        let _ = r.force;
        Err(no_zenoh("--transport zenoh"))
    }
    #[cfg(feature = "zenoh")]
    {
        run_zenoh_team(r, &opts)
    }
}

#[cfg(feature = "zenoh")]
fn run_zenoh_team(r: &ZenohRun<'_>, opts: &nekton_pipeline::RunOptions) -> anyhow::Result<()> {
    use std::process::{Command, Stdio};
    use std::time::Instant;

    use nekton_pipeline::assemble::{NodeRun, assemble};

    let started = Instant::now();
    if let Some(f) = r.zenoh_config {
        nekton_pipeline::zenoh_transport::check_config(f)?;
    }
    let ds = nekton_dataset::DatasetDir::open(r.dataset).map_err(bad_input)?;
    let robots: Vec<String> = ds.robots().to_vec();
    if robots.len() < 2 {
        return Err(bad_input(anyhow!(
            "{}: --transport zenoh needs a team (two robots or more)",
            r.dataset.display()
        )));
    }
    if r.out.exists() && !r.force {
        return Err(bad_input(anyhow!(
            "{} exists (--force replaces it)",
            r.out.display()
        )));
    }
    // The nodes' own results and logs, beside --out, removed once put together.
    let work = PathBuf::from(format!("{}.nodes", r.out.display()));
    if work.exists() {
        std::fs::remove_dir_all(&work).with_context(|| format!("removing {}", work.display()))?;
    }
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    // A free port of 127.0.0.1 per node (asked of the system, released for the node to take).
    let ports: Vec<u16> = {
        let listeners: Vec<std::net::TcpListener> = robots
            .iter()
            .map(|_| std::net::TcpListener::bind("127.0.0.1:0"))
            .collect::<Result<_, _>>()
            .context("finding free ports on 127.0.0.1")?;
        listeners
            .iter()
            .map(|l| l.local_addr().map(|a| a.port()))
            .collect::<Result<_, _>>()
            .context("finding free ports on 127.0.0.1")?
    };
    let endpoint = |p: u16| format!("tcp/127.0.0.1:{p}");
    let exe = std::env::current_exe().context("finding the nekton executable")?;
    let start_unix_ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        // The nodes load their data first; the team starts once they all can have.
        + 3_000_000_000;
    let mut children = Vec::new();
    let mut stdout = std::io::stdout();
    for (i, robot) in robots.iter().enumerate() {
        let log = work.join(format!("{robot}.log"));
        let log_file =
            std::fs::File::create(&log).with_context(|| format!("creating {}", log.display()))?;
        let mut cmd = Command::new(&exe);
        cmd.arg("node")
            .arg(r.dataset)
            .args(["--robot", robot])
            .arg("--out")
            .arg(work.join(robot))
            .args(["--team", r.team, "--speed", r.speed, "--loopback-only"])
            .args(["--listen", &endpoint(ports[i])])
            .args(["--start-unix-ns", &start_unix_ns.to_string()])
            .args(r.pipe.to_args());
        // Every node was started here: each waits for all to be up (loading their data), however
        // long a busy machine takes.
        cmd.args(["--startup-timeout-s", "60"]);
        if matches!(parse_speed("--speed", r.speed)?, Speed::Max) {
            // Peers that keep up are waited for; at full speed a long wait is a dead peer.
            cmd.args(["--sync-timeout-s", "10"]);
        }
        for (j, p) in ports.iter().enumerate() {
            if j != i {
                cmd.args(["--connect", &endpoint(*p)]);
            }
        }
        if let Some(f) = r.zenoh_config {
            cmd.arg("--zenoh-config").arg(f);
        }
        let child = cmd
            .stdin(Stdio::null())
            .stdout(log_file.try_clone().context("opening a node's log")?)
            .stderr(log_file)
            .spawn()
            .with_context(|| format!("starting the node of {robot}"))?;
        writeln!(stdout, "{robot}: node started, pid {}", child.id())
            .context("writing to stdout")?;
        stdout.flush().context("writing to stdout")?;
        children.push((robot.clone(), child, log));
    }
    let mut nodes = Vec::new();
    for (robot, mut child, log) in children {
        let status = child
            .wait()
            .with_context(|| format!("waiting for the node of {robot}"))?;
        let failed = (!status.success()).then(|| {
            use std::os::unix::process::ExitStatusExt as _;
            let last = std::fs::read_to_string(&log).ok().and_then(|t| {
                t.lines()
                    .rfind(|l| l.starts_with("error:"))
                    .map(str::to_owned)
            });
            match (status.signal(), last) {
                (Some(sig), _) => format!("was killed by signal {sig}"),
                (None, Some(line)) => format!("failed ({status}): {line}"),
                (None, None) => format!("failed ({status})"),
            }
        });
        nodes.push(NodeRun {
            robot: robot.clone(),
            dir: work.join(&robot),
            failed,
        });
    }
    let mut extra = serde_json::Map::new();
    extra.insert("transport".into(), "zenoh".into());
    extra.insert("team".into(), r.team.into());
    extra.insert("speed".into(), r.speed.into());
    let summary = assemble(r.dataset, &nodes, r.out, opts, extra, r.force, started)?;
    for line in &summary.lines {
        writeln!(stdout, "{line}").context("writing to stdout")?;
    }
    if nodes.iter().any(|n| n.failed.is_some()) {
        writeln!(stdout, "nodes' logs: {}", work.display()).context("writing to stdout")?;
    } else {
        std::fs::remove_dir_all(&work).with_context(|| format!("removing {}", work.display()))?;
    }
    writeln!(stdout, "results: {}", r.out.display()).context("writing to stdout")?;
    Ok(())
}
