//! The [`Transport`] of `nekton node` in deployment: Zenoh, peer to peer. A node publishes its
//! envelopes on `nekton/<team>/<robot>/summary` and subscribes to `nekton/<team>/*/summary`;
//! the robot a message came from is the key's third chunk. Publications block rather than
//! drop when the network is congested (a map summary lost to congestion would not be the
//! acoustic channel's loss), and are reliable (Zenoh's default).

use std::path::Path;

use anyhow::{Context as _, anyhow};
use zenoh::Wait as _;
use zenoh::handlers::FifoChannelHandler;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;

use crate::error::bad_input;
use crate::node::Transport;

/// Where a node's Zenoh session listens and connects, on top of its config file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ZenohSettings {
    /// Zenoh's own JSON5 config file (`--zenoh-config`), else Zenoh's defaults.
    pub config_file: Option<std::path::PathBuf>,
    /// Endpoints to listen on (`tcp/127.0.0.1:7447`), added to the file's.
    pub listen: Vec<String>,
    /// Endpoints to connect to, added to the file's.
    pub connect: Vec<String>,
    /// Forces peer mode with multicast scouting off (`nekton run --transport zenoh` on one
    /// machine: no traffic leaves the endpoints given).
    pub loopback_only: bool,
}

/// A node's Zenoh session, publisher and subscriber.
pub struct ZenohTransport {
    robot: String,
    // Declared on the session below; kept for as long as the node runs.
    publisher: Publisher<'static>,
    subscriber: Subscriber<FifoChannelHandler<Sample>>,
    session: zenoh::Session,
}

impl std::fmt::Debug for ZenohTransport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohTransport")
            .field("robot", &self.robot)
            .field("zid", &self.session.zid().to_string())
            .finish()
    }
}

/// `nekton/<team>/<robot>/summary`.
pub fn summary_key(team: &str, robot: &str) -> String {
    format!("nekton/{team}/{robot}/summary")
}

/// A JSON array of `extra` endpoints after those at `key` of `config`.
fn endpoints(config: &zenoh::Config, key: &str, extra: &[String]) -> anyhow::Result<String> {
    let mut all: Vec<String> = config
        .get_json(key)
        .ok()
        .and_then(|j| serde_json::from_str::<Vec<String>>(&j).ok())
        .unwrap_or_default();
    all.extend(extra.iter().cloned());
    Ok(serde_json::to_string(&all)?)
}

impl ZenohTransport {
    /// Opens robot `robot`'s session for team `team`.
    ///
    /// # Errors
    /// A config file that does not read or a key that is not a Zenoh key expression chunk
    /// (bad input, naming it); a session that does not open (an endpoint in use).
    pub fn open(robot: &str, team: &str, settings: &ZenohSettings) -> anyhow::Result<Self> {
        for (what, v) in [("--team", team), ("robot name", robot)] {
            if v.is_empty() || v.contains(['/', '*', '$', '?', '#']) {
                return Err(bad_input(anyhow!(
                    "{what} {v:?}: not a Zenoh key chunk (non-empty, no '/', '*', '$', '?', '#')"
                )));
            }
        }
        let mut config = match &settings.config_file {
            Some(f) => zenoh::Config::from_file(f)
                .map_err(|e| bad_input(anyhow!("{}: {e}", f.display())))?,
            None => zenoh::Config::default(),
        };
        let set = |config: &mut zenoh::Config, key: &str, value: &str| {
            config
                .insert_json5(key, value)
                .map_err(|e| anyhow!("zenoh config {key} = {value}: {e}"))
        };
        if settings.loopback_only {
            set(&mut config, "mode", "\"peer\"")?;
            set(&mut config, "scouting/multicast/enabled", "false")?;
        }
        if !settings.listen.is_empty() {
            let v = endpoints(&config, "listen/endpoints", &settings.listen)?;
            set(&mut config, "listen/endpoints", &v)?;
        }
        if !settings.connect.is_empty() {
            let v = endpoints(&config, "connect/endpoints", &settings.connect)?;
            set(&mut config, "connect/endpoints", &v)?;
            // Peers that are not up yet are retried in the background, every second at most,
            // not waited for (a timeout of 0 would mean one try and no retry).
            set(&mut config, "connect/timeout_ms", "-1")?;
            set(&mut config, "connect/exit_on_failure", "false")?;
            set(
                &mut config,
                "connect/retry",
                "{ period_init_ms: 250, period_max_ms: 1000, period_increase_factor: 2 }",
            )?;
        }
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| anyhow!("opening a Zenoh session for {robot}: {e}"))?;
        let publisher = session
            .declare_publisher(summary_key(team, robot))
            .congestion_control(CongestionControl::Block)
            .wait()
            .map_err(|e| anyhow!("declaring {}: {e}", summary_key(team, robot)))?;
        let subscriber = session
            .declare_subscriber(format!("nekton/{team}/*/summary"))
            .wait()
            .map_err(|e| anyhow!("subscribing to nekton/{team}/*/summary: {e}"))?;
        Ok(Self {
            robot: robot.to_owned(),
            publisher,
            subscriber,
            session,
        })
    }
}

impl Transport for ZenohTransport {
    fn publish(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.publisher
            .put(bytes.to_vec())
            .wait()
            .map_err(|e| anyhow!("publishing on Zenoh: {e}"))
    }

    fn poll(&mut self) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
        let mut out = Vec::new();
        loop {
            match self.subscriber.try_recv() {
                Ok(Some(sample)) => {
                    let key = sample.key_expr().as_str();
                    let robot = key.split('/').nth(2).unwrap_or_default();
                    if robot != self.robot {
                        out.push((robot.to_owned(), sample.payload().to_bytes().into_owned()));
                    }
                }
                Ok(None) => break,
                Err(e) => return Err(anyhow!("receiving from Zenoh: {e}")).context("poll"),
            }
        }
        Ok(out)
    }
}

/// Whether `path` is a Zenoh config file that reads (for the command line's checks).
///
/// # Errors
/// One that does not, naming it.
pub fn check_config(path: &Path) -> anyhow::Result<()> {
    zenoh::Config::from_file(path)
        .map(|_| ())
        .map_err(|e| bad_input(anyhow!("{}: {e}", path.display())))
}
