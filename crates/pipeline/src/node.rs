//! One robot as its own process (`nekton node`): it replays its own sensor streams as if live,
//! runs its front-end and filters, and exchanges the team's map-summary packets over a
//! [`Transport`] (Zenoh in deployment, [`MemoryHub`] in tests) instead of a shared `Team`.
//!
//! Each packet travels in an [`Envelope`]: the slot it was sent in, its sender and addressee
//! (robot indices of the dataset), the sender's wall clock when it published (for the
//! publish-to-fuse latency), the acoustic packet itself (unchanged: CRC-checked, at most
//! `comm.max_message_bytes`), and a CRC of the whole. After its packets of a slot a node
//! publishes an end-of-slot marker, so a receiver knows when a peer's slot is complete: while
//! the peers keep up the nodes run in lock-step and a run gives what the one-process run gives;
//! a peer that stops answering is waited for at most [`NodeOptions::sync_timeout`] once, and
//! then not again until it catches up.
//!
//! What a receiver accepts ([`Inbox`]): packets addressed to it, from robots of the dataset,
//! stamped with a slot it has reached (later ones wait) and no older than
//! [`NodeOptions::horizon_s`] (older ones are dropped and counted), once (duplicates are
//! ignored and counted); with [`ChannelMode::Dataset`] only those the dataset's
//! `comm/links.csv` says that slot's link delivered, so a multi-process run sees the loss
//! pattern of the one-process run.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, anyhow};
use nekton_dataset::{DatasetDir, ResultsManifest, ResultsWriter};
use nekton_merge::RobotIndex;
use nekton_merge::team::{NodePart, Team};
use nekton_merge::topology::Topology;
use nekton_merge::wire;
use serde_json::json;

use crate::error::bad_input;
use crate::input::{dataset_scenario, load_robot, tag_size};
use crate::observer::Observer;
use crate::options::{ModeKind, RunOptions};
use crate::team::{HeldLandmark, RobotRun, TeamInput, robot_outcome};
use crate::text::count;

/// The file a node writes beside its robot's results: its part of the team's records.
pub const NODE_FILE: &str = "node.json";

/// How fast a node replays its data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// `x` mission seconds per wall second (1 = real time).
    Factor(f64),
    /// As fast as it can (still in lock-step with peers that keep up).
    Max,
}

/// Which packets a receiver accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelMode {
    /// Only those the dataset's `comm/links.csv` says the slot's link delivered.
    Dataset,
    /// Whatever the network delivers (deployment).
    Live,
}

/// A node's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeOptions {
    /// The robot it runs (a name of the dataset's manifest).
    pub robot: String,
    /// The team's key: nodes exchange only on `nekton/<team>/…`.
    pub team: String,
    /// Replay speed.
    pub speed: Speed,
    /// Which packets it accepts.
    pub channel: ChannelMode,
    /// The team's start, Unix ns: the first slot's wall time (nodes started apart share it);
    /// `None`: when this node starts.
    pub start_unix_ns: Option<u64>,
    /// Packets stamped more than this many mission seconds before the node's slot are
    /// dropped (and counted).
    pub horizon_s: f64,
    /// Longest wait for a peer's end of slot, wall seconds; a peer that exceeds it is not
    /// waited for again until it catches up.
    pub sync_timeout: Duration,
    /// Longest wait at the start for every peer to be heard, wall seconds.
    pub startup_timeout: Duration,
}

impl NodeOptions {
    /// Defaults for robot `robot` of team `team`: real time, the dataset's channel.
    pub fn new(robot: &str, team: &str) -> Self {
        Self {
            robot: robot.to_owned(),
            team: team.to_owned(),
            speed: Speed::Factor(1.0),
            channel: ChannelMode::Dataset,
            start_unix_ns: None,
            horizon_s: 60.0,
            sync_timeout: Duration::from_secs(2),
            startup_timeout: Duration::from_secs(10),
        }
    }
}

/// What a transport carries between nodes: opaque messages, each tagged with the robot name
/// its key expression named (`nekton/<team>/<robot>/summary`).
pub trait Transport {
    /// Publishes `bytes` as this node's message.
    fn publish(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
    /// Messages that arrived since the last call, `(sender robot name, bytes)`, in arrival
    /// order; never this node's own.
    fn poll(&mut self) -> anyhow::Result<Vec<(String, Vec<u8>)>>;
}

/// Envelope magic and version.
const ENVELOPE_MAGIC: [u8; 4] = *b"NKN1";
/// Magic, slot (8), sent (8), sequence number (4), from, to, kind, packet length (2); a CRC32
/// after the packet.
const ENVELOPE_HEADER: usize = 4 + 8 + 8 + 4 + 3 + 2;
/// Envelope bytes besides the packet.
pub const ENVELOPE_OVERHEAD: usize = ENVELOPE_HEADER + 4;

/// What an envelope carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvelopeKind {
    /// A map-summary packet (`packet` is the acoustic packet).
    Packet,
    /// The sender's end of slot (no packet).
    SlotDone,
    /// The sender is up and waiting for its peers (no packet).
    Hello,
}

impl EnvelopeKind {
    fn byte(self) -> u8 {
        match self {
            Self::Packet => 0,
            Self::SlotDone => 1,
            Self::Hello => 2,
        }
    }

    fn from_byte(b: u8) -> Option<Self> {
        match b {
            0 => Some(Self::Packet),
            1 => Some(Self::SlotDone),
            2 => Some(Self::Hello),
            _ => None,
        }
    }
}

/// One message between nodes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Envelope {
    /// What it carries.
    pub kind: EnvelopeKind,
    /// The sender's slot, ns (mission time).
    pub slot_ns: u64,
    /// The sender's wall clock at publication, Unix ns.
    pub sent_unix_ns: u64,
    /// The sender's count of envelopes before this one: a message the network delivers twice
    /// has the same slot and number (two packets of one slot may have the same bytes).
    pub seq: u32,
    /// Sender (robot index of the dataset).
    pub from: u8,
    /// Addressee (robot index of the dataset; the sender's own for markers).
    pub to: u8,
    /// The acoustic packet (empty for markers).
    pub packet: Vec<u8>,
}

impl Envelope {
    /// The bytes on the transport.
    ///
    /// # Errors
    /// A packet over 65 535 bytes (never an acoustic packet).
    pub fn encode(&self) -> anyhow::Result<Vec<u8>> {
        let len = u16::try_from(self.packet.len()).map_err(|_| {
            anyhow!(
                "a {}-byte packet does not fit an envelope",
                self.packet.len()
            )
        })?;
        let mut b = Vec::with_capacity(ENVELOPE_OVERHEAD + self.packet.len());
        b.extend_from_slice(&ENVELOPE_MAGIC);
        b.extend_from_slice(&self.slot_ns.to_le_bytes());
        b.extend_from_slice(&self.sent_unix_ns.to_le_bytes());
        b.extend_from_slice(&self.seq.to_le_bytes());
        b.extend_from_slice(&[self.from, self.to, self.kind.byte()]);
        b.extend_from_slice(&len.to_le_bytes());
        b.extend_from_slice(&self.packet);
        let crc = wire::crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        Ok(b)
    }

    /// An envelope from its bytes; `None` when they are not one (wrong magic, length or CRC).
    pub fn decode(b: &[u8]) -> Option<Self> {
        if b.len() < ENVELOPE_OVERHEAD || b[..4] != ENVELOPE_MAGIC {
            return None;
        }
        let (body, crc) = b.split_at(b.len() - 4);
        if wire::crc32(body).to_le_bytes() != crc {
            return None;
        }
        let u64_at = |i: usize| {
            let mut x = [0u8; 8];
            x.copy_from_slice(&body[i..i + 8]);
            u64::from_le_bytes(x)
        };
        let len = usize::from(u16::from_le_bytes([body[27], body[28]]));
        if body.len() != ENVELOPE_HEADER + len {
            return None;
        }
        Some(Self {
            kind: EnvelopeKind::from_byte(body[26])?,
            slot_ns: u64_at(4),
            sent_unix_ns: u64_at(12),
            seq: u32::from_le_bytes([body[20], body[21], body[22], body[23]]),
            from: body[24],
            to: body[25],
            packet: body[ENVELOPE_HEADER..].to_vec(),
        })
    }
}

/// Counters of what a node received.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InboxStats {
    /// Messages received (all kinds, all addressees).
    pub messages: u64,
    /// Packets addressed to this node (each once: duplicates are not counted here).
    pub packets: u64,
    /// Packets accepted (handed to the team).
    pub accepted: u64,
    /// Dropped: the dataset's link did not deliver them in their slot.
    pub undelivered: u64,
    /// Dropped: older than the horizon.
    pub stale: u64,
    /// Ignored: already accepted once.
    pub duplicates: u64,
    /// Dropped: not an envelope (bad magic, length or CRC).
    pub corrupt: u64,
    /// Rejected: from a robot that is not in the dataset, or whose envelope names another
    /// robot than its key.
    pub foreign: u64,
}

/// A node's receiving side: envelopes from the transport sorted into packets for its slots,
/// the peers' progress, and the counters.
#[derive(Debug)]
pub struct Inbox {
    me: RobotIndex,
    robots: Vec<String>,
    channel: ChannelMode,
    horizon_ns: u64,
    pending: VecDeque<Envelope>,
    /// `(sender, slot, sequence number)` of the packets received within the horizon (a node
    /// that restarts numbers from 0 again, in slots it then replays).
    seen: BTreeSet<(u8, u64, u32)>,
    /// Per peer: the latest slot it finished (end-of-slot markers), and whether it has been
    /// heard at all.
    done: Vec<Option<u64>>,
    heard: Vec<bool>,
    /// Counters.
    pub stats: InboxStats,
}

impl Inbox {
    /// The inbox of robot `me` of `robots`.
    pub fn new(me: RobotIndex, robots: &[String], channel: ChannelMode, horizon_s: f64) -> Self {
        // The horizon is a setting in seconds: whole nanoseconds are its precision.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let horizon_ns = (horizon_s.max(0.0) * 1e9) as u64;
        Self {
            me,
            robots: robots.to_vec(),
            channel,
            horizon_ns,
            pending: VecDeque::new(),
            seen: BTreeSet::new(),
            done: vec![None; robots.len()],
            heard: vec![false; robots.len()],
            stats: InboxStats::default(),
        }
    }

    /// Sorts messages from the transport: markers update the peers' progress, packets for this
    /// node wait for their slot; what is not an envelope, or comes from a robot not in the
    /// dataset, is counted and dropped.
    pub fn push(&mut self, from_key: &str, bytes: &[u8]) {
        self.stats.messages += 1;
        let Some(index) = self.robots.iter().position(|r| r == from_key) else {
            self.stats.foreign += 1;
            return;
        };
        let Some(env) = Envelope::decode(bytes) else {
            self.stats.corrupt += 1;
            return;
        };
        if usize::from(env.from) != index || index == self.me.get() {
            self.stats.foreign += 1;
            return;
        }
        self.heard[index] = true;
        match env.kind {
            EnvelopeKind::Hello => {}
            EnvelopeKind::SlotDone => {
                let d = &mut self.done[index];
                *d = Some(d.map_or(env.slot_ns, |x| x.max(env.slot_ns)));
            }
            EnvelopeKind::Packet => {
                if usize::from(env.to) != self.me.get() {
                    return;
                }
                if !self.seen.insert((env.from, env.slot_ns, env.seq)) {
                    self.stats.duplicates += 1;
                    return;
                }
                self.stats.packets += 1;
                self.pending.push_back(env);
            }
        }
    }

    /// Whether every peer has been heard.
    pub fn heard_all(&self) -> bool {
        (0..self.robots.len()).all(|i| i == self.me.get() || self.heard[i])
    }

    /// Whether peer `i` has finished slot `slot_ns` (or a later one).
    pub fn done(&self, i: usize, slot_ns: u64) -> bool {
        self.done[i].is_some_and(|d| d >= slot_ns)
    }

    /// The packets to hand to the team at slot `slot_ns`, with their envelopes' publication
    /// times: those stamped with this slot or an earlier one within the horizon, that the
    /// channel accepts, once each. Later ones stay.
    pub fn take(&mut self, slot_ns: u64, topology: &Topology) -> Vec<(Vec<u8>, u64)> {
        let mut out = Vec::new();
        let mut keep = VecDeque::new();
        while let Some(env) = self.pending.pop_front() {
            if env.slot_ns > slot_ns {
                keep.push_back(env);
                continue;
            }
            if slot_ns - env.slot_ns > self.horizon_ns {
                self.stats.stale += 1;
                continue;
            }
            if self.channel == ChannelMode::Dataset {
                let from = RobotIndex::from_byte(env.from);
                let delivered = topology
                    .slots
                    .binary_search_by_key(&env.slot_ns, |s| s.t_ns)
                    .ok()
                    .is_some_and(|k| topology.slots[k].delivered(from, self.me));
                if !delivered {
                    self.stats.undelivered += 1;
                    continue;
                }
            }
            self.stats.accepted += 1;
            out.push((env.packet, env.sent_unix_ns));
        }
        self.pending = keep;
        let horizon = self.horizon_ns;
        self.seen
            .retain(|&(_, s, _)| slot_ns.saturating_sub(s) <= horizon);
        out
    }
}

/// Each node's queue of `(sender, bytes)`, by node name.
type Queues = Arc<Mutex<BTreeMap<String, VecDeque<(String, Vec<u8>)>>>>;

/// An in-process transport: every node's messages reach every other node of the hub (tests,
/// and a team of nodes on threads).
#[derive(Debug, Clone, Default)]
pub struct MemoryHub {
    queues: Queues,
}

impl MemoryHub {
    /// A hub with no nodes.
    pub fn new() -> Self {
        Self::default()
    }

    /// Robot `name`'s end of the hub.
    pub fn join(&self, name: &str) -> MemoryTransport {
        if let Ok(mut q) = self.queues.lock() {
            q.entry(name.to_owned()).or_default();
        }
        MemoryTransport {
            hub: self.clone(),
            name: name.to_owned(),
        }
    }

    /// Puts `bytes` in every queue but `from`'s, as if `from` had published them (tests: a
    /// stranger on the network).
    pub fn inject(&self, from: &str, bytes: &[u8]) {
        if let Ok(mut q) = self.queues.lock() {
            for (name, queue) in q.iter_mut() {
                if name != from {
                    queue.push_back((from.to_owned(), bytes.to_vec()));
                }
            }
        }
    }
}

/// One node's end of a [`MemoryHub`].
#[derive(Debug)]
pub struct MemoryTransport {
    hub: MemoryHub,
    name: String,
}

impl Transport for MemoryTransport {
    fn publish(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.hub.inject(&self.name, bytes);
        Ok(())
    }

    fn poll(&mut self) -> anyhow::Result<Vec<(String, Vec<u8>)>> {
        let mut q = self
            .hub
            .queues
            .lock()
            .map_err(|_| anyhow!("memory hub poisoned"))?;
        Ok(q.get_mut(&self.name)
            .map(|q| q.drain(..).collect())
            .unwrap_or_default())
    }
}

/// What a node reports when it is done.
#[derive(Debug, Clone)]
pub struct NodeSummary {
    /// The lines `nekton node` prints.
    pub lines: Vec<String>,
    /// What it received.
    pub inbox: InboxStats,
    /// Packets it published, and their bytes (acoustic packets alone).
    pub published: (u64, u64),
    /// Its part of the team's records.
    pub part: NodePart,
    /// Publish-to-fuse latencies of the packets it accepted, ms.
    pub latency_ms: Vec<f64>,
    /// Peers it stopped waiting for (timeouts).
    pub sync_timeouts: u64,
}

fn now_unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// A node's sending side: its envelopes numbered in order.
struct Outbox {
    me: u8,
    seq: u32,
}

impl Outbox {
    /// Publishes one envelope of `kind` for slot `slot_ns`, addressed to `to` (markers: to
    /// no one, the sender's own index).
    fn send(
        &mut self,
        transport: &mut dyn Transport,
        kind: EnvelopeKind,
        slot_ns: u64,
        to: Option<RobotIndex>,
        packet: Vec<u8>,
    ) -> anyhow::Result<()> {
        let env = Envelope {
            kind,
            slot_ns,
            sent_unix_ns: now_unix_ns(),
            seq: self.seq,
            from: self.me,
            to: to.map_or(self.me, RobotIndex::byte),
            packet,
        };
        self.seq = self.seq.wrapping_add(1);
        transport
            .publish(&env.encode()?)
            .context("publishing on the transport")
    }
}

/// Drains the transport into the inbox.
/// Pumps the transport into the inbox until the wall clock reaches `due_unix_ns` (the pace of
/// `--speed`).
fn wait_until(
    transport: &mut dyn Transport,
    inbox: &mut Inbox,
    due_unix_ns: u64,
) -> anyhow::Result<()> {
    loop {
        pump(transport, inbox)?;
        let now = now_unix_ns();
        if now >= due_unix_ns {
            return Ok(());
        }
        std::thread::sleep(Duration::from_nanos((due_unix_ns - now).min(2_000_000)));
    }
}

/// Waits, at most `node.sync_timeout`, for the peers that keep up (not `lagging`) to finish
/// the slot at `slot_ns`; a lagging peer that has finished it keeps up again. Each peer the
/// wait gives up on is marked lagging, warned about and counted; returns that count.
fn wait_for_peers(
    transport: &mut dyn Transport,
    inbox: &mut Inbox,
    (me, robots): (RobotIndex, &[String]),
    lagging: &mut [bool],
    slot_ns: u64,
    node: &NodeOptions,
    observer: &dyn Observer,
) -> anyhow::Result<usize> {
    let wait_until = Instant::now() + node.sync_timeout;
    loop {
        pump(transport, inbox)?;
        for (i, l) in lagging.iter_mut().enumerate() {
            if *l && inbox.done(i, slot_ns) {
                *l = false;
            }
        }
        let waiting: Vec<usize> = (0..robots.len())
            .filter(|&i| i != me.get() && !lagging[i] && !inbox.done(i, slot_ns))
            .collect();
        if waiting.is_empty() {
            return Ok(0);
        }
        if Instant::now() >= wait_until {
            for &i in &waiting {
                lagging[i] = true;
                observer.warning(&format!(
                    "{}: {} has not finished the slot at t = {:.1} s after {:.1} s; not \
                     waiting for it until it catches up",
                    node.robot,
                    robots[i],
                    slot_ns as f64 * 1e-9,
                    node.sync_timeout.as_secs_f64()
                ));
            }
            return Ok(waiting.len());
        }
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// The `q` quantile (in [0, 1]) of `sorted` by nearest rank; None when empty.
fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    // q is in [0, 1]: the rank is in range.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let i = ((sorted.len().saturating_sub(1)) as f64 * q).round() as usize;
    sorted.get(i).copied()
}

fn pump(transport: &mut dyn Transport, inbox: &mut Inbox) -> anyhow::Result<()> {
    for (from, bytes) in transport.poll()? {
        inbox.push(&from, &bytes);
    }
    Ok(())
}

/// Runs robot `node.robot` of the DATASET/ at `dataset` as its own node, exchanging over
/// `transport`, and writes its results to `out` (a RESULTS/ with its robot's files, in its
/// own map frame, and [`NODE_FILE`]; written under a temporary name and renamed when complete).
pub fn run_node(
    dataset: &Path,
    out: &Path,
    opts: &RunOptions,
    node: &NodeOptions,
    transport: &mut dyn Transport,
    force: bool,
    observer: &dyn Observer,
) -> crate::Result<NodeSummary> {
    opts.validate()?;
    if opts.mode != ModeKind::Decentral {
        return Err(bad_input(anyhow!(
            "a node runs in decentral mode (--mode {} given)",
            opts.mode.name()
        ))
        .into());
    }
    if node.horizon_s.is_nan() || node.horizon_s < 0.0 {
        return Err(bad_input(anyhow!(
            "horizon_s = {}: must be ≥ 0 seconds",
            node.horizon_s
        ))
        .into());
    }
    if let Speed::Factor(x) = node.speed
        && !(x.is_finite() && x > 0.0)
    {
        return Err(bad_input(anyhow!("speed = {x}: must be a positive number or max")).into());
    }
    Ok(run_node_checked(
        dataset, out, opts, node, transport, force, observer,
    )?)
}

#[allow(clippy::too_many_lines)]
fn run_node_checked(
    dataset: &Path,
    out: &Path,
    opts: &RunOptions,
    node: &NodeOptions,
    transport: &mut dyn Transport,
    force: bool,
    observer: &dyn Observer,
) -> anyhow::Result<NodeSummary> {
    let started = Instant::now();
    let ds = DatasetDir::open(dataset).map_err(bad_input)?;
    let robots: Vec<String> = ds.robots().to_vec();
    let Some(me) = robots
        .iter()
        .position(|r| r == &node.robot)
        .and_then(RobotIndex::new)
    else {
        return Err(bad_input(anyhow!(
            "{}: no robot named {} (the dataset has {})",
            ds.root().display(),
            node.robot,
            robots.join(", ")
        )));
    };
    let scenario = dataset_scenario(&ds)?;
    let input = TeamInput::read(&ds, opts, scenario.as_ref())?;
    let Some(topology) = input.topology.clone() else {
        return Err(bad_input(anyhow!(
            "{}: a node needs a team (two robots or more and comm/links.csv)",
            ds.root().display()
        )));
    };
    let mut writer = ResultsWriter::create(out, force).map_err(bad_input)?;
    let tag_size = tag_size(&ds, opts.tag_size_m, scenario.as_ref())?;
    let data = load_robot(&ds, &node.robot, opts, tag_size, observer)?;
    let noise_line = format!("{}: noise: {}", node.robot, data.noise.describe());
    let mut run = RobotRun::new(&data, opts, tag_size, true, None, observer);
    let mut team = Team::new(robots.len(), input.config);
    let mut inbox = Inbox::new(me, &robots, node.channel, node.horizon_s);
    let mut outbox = Outbox {
        me: me.byte(),
        seq: 0,
    };

    // Startup: say hello until every peer is heard (or the wait is over).
    let hello_until = Instant::now() + node.startup_timeout;
    loop {
        outbox.send(transport, EnvelopeKind::Hello, 0, None, Vec::new())?;
        pump(transport, &mut inbox)?;
        if inbox.heard_all() || Instant::now() >= hello_until {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let start_unix_ns = node.start_unix_ns.unwrap_or_else(now_unix_ns);
    let t0 = topology.slots.first().map_or(0, |s| s.t_ns);
    // Peers not waited for until they catch up.
    let mut lagging = vec![false; robots.len()];
    let (mut published, mut published_bytes, mut sync_timeouts) = (0usize, 0usize, 0usize);
    let mut latency_ms = Vec::new();
    for slot in &topology.slots {
        run.advance(slot.t_ns, None);
        if let Speed::Factor(x) = node.speed {
            // Mission time to wall time: whole nanoseconds are the precision wanted.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let due = start_unix_ns + ((slot.t_ns - t0) as f64 / x) as u64;
            wait_until(transport, &mut inbox, due)?;
        }
        for p in team.node_send(me, slot, &mut run.filters) {
            published += 1;
            published_bytes += p.bytes.len();
            outbox.send(
                transport,
                EnvelopeKind::Packet,
                slot.t_ns,
                Some(p.to),
                p.bytes,
            )?;
        }
        outbox.send(
            transport,
            EnvelopeKind::SlotDone,
            slot.t_ns,
            None,
            Vec::new(),
        )?;
        sync_timeouts += wait_for_peers(
            transport,
            &mut inbox,
            (me, &robots),
            &mut lagging,
            slot.t_ns,
            node,
            observer,
        )?;
        let arrived = inbox.take(slot.t_ns, &topology);
        let packets: Vec<Vec<u8>> = arrived.iter().map(|(b, _)| b.clone()).collect();
        team.node_receive(me, slot, &mut run.filters, &packets);
        let fused = now_unix_ns();
        latency_ms.extend(
            arrived
                .iter()
                .map(|(_, sent)| fused.saturating_sub(*sent) as f64 * 1e-6),
        );
    }
    run.advance(u64::MAX, None);
    observer.done(&node.robot);

    // The robot's results in its own map frame (the team's frames are known only when every
    // node's part is put together), and its landmarks for the team map.
    let landmarks: Vec<HeldLandmark> = run.filters.held_landmarks()?;
    let report = run.nav_step.finish();
    let own_report = run.own_step.as_ref().map(|s| s.report());
    let failures = run.filters.solver_counts();
    let written = landmarks
        .iter()
        .filter(|l| l.observed || !l.imported)
        .count();
    let outcome = robot_outcome(
        &node.robot,
        &report,
        own_report,
        &nekton_merge::team::TeamFrame::own(me),
        &mut run.assoc,
        None,
        written,
        failures,
        observer,
    );
    let name = node.robot.as_str();
    writer.write_trajectory(name, &outcome.trajectory)?;
    writer.write_covariance(name, &outcome.covariance)?;
    writer.write_detections(name, &outcome.detections)?;
    writer.write_associations(name, &outcome.associations)?;
    if let Some(rows) = &outcome.predictions {
        writer.write_predictions(name, rows)?;
    }
    writer.write_frame_timing(
        name,
        &crate::output::frame_timing(&outcome, &data.frontend_ms, false),
    )?;
    let part = team.node_part(me);
    let wall_s = started.elapsed().as_secs_f64();
    let mut sorted = latency_ms.clone();
    sorted.sort_by(f64::total_cmp);
    let pick = |q: f64| quantile(&sorted, q);
    let st = inbox.stats;
    let mission_s = topology
        .slots
        .last()
        .map_or(0.0, |s| (s.t_ns - t0) as f64 * 1e-9);
    let record = json!({
        "format": "nekton-node",
        "version": 1,
        "robot": name,
        "index": me.get(),
        "team": node.team,
        "robots": robots,
        "speed": match node.speed { Speed::Factor(x) => json!(x), Speed::Max => json!("max") },
        "channel": match node.channel { ChannelMode::Dataset => "dataset", ChannelMode::Live => "live" },
        "wall_s": wall_s,
        "cpu_s": crate::output::process_cpu_s(),
        "mission_s": mission_s,
        "slots": topology.slots.len(),
        "frames_processed": outcome.trajectory.len(),
        "frames_total": outcome.frames_total,
        "imu_gaps": outcome.imu_gaps,
        "solver_failures": failures.failures,
        "exact_solves": failures.exact_solves,
        "relocalisations": failures.relocalisations,
        "sparsification_fallbacks": failures.sparsification_fallbacks,
        "published": { "packets": published, "bytes": published_bytes,
                       "envelope_overhead_bytes": published * ENVELOPE_OVERHEAD },
        "received": serde_json::to_value(st)?,
        "sync_timeouts": sync_timeouts,
        "latency_ms": { "median": pick(0.5), "p95": pick(0.95), "max": sorted.last() },
        "part": serde_json::to_value(&part)?,
        "landmarks": serde_json::to_value(&landmarks)?,
    });
    let path = writer.staging_path().join(NODE_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&record)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    let mut config = crate::run::run_config(opts, tag_size);
    config.insert("node".into(), name.into());
    config.insert("team".into(), node.team.clone().into());
    writer
        .finish(&ResultsManifest {
            dataset: ds.manifest().scenario.clone(),
            config,
        })
        .with_context(|| format!("finishing {}", out.display()))?;
    let lines = vec![
        format!(
            "{name}: {} of {} frames, {}, {} published ({}), {} accepted of {} addressed to it \
             ({} not delivered by the dataset's links, {} stale, {} duplicates, {} corrupt, {} \
             foreign), {}",
            outcome.trajectory.len(),
            outcome.frames_total,
            count(part.merges.len(), "alignment"),
            count(published, "packet"),
            count(published_bytes, "byte"),
            st.accepted,
            st.packets,
            st.undelivered,
            st.stale,
            st.duplicates,
            st.corrupt,
            st.foreign,
            count(sync_timeouts, "sync timeout"),
        ),
        format!(
            "{name}: {:.1} s wall for {mission_s:.1} s of mission",
            wall_s
        ),
        noise_line,
    ];
    Ok(NodeSummary {
        lines,
        inbox: st,
        published: (published as u64, published_bytes as u64),
        part,
        latency_ms,
        sync_timeouts: sync_timeouts as u64,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_envelope_round_trips_and_a_flipped_byte_is_refused() {
        let env = Envelope {
            kind: EnvelopeKind::Packet,
            slot_ns: 123_456_789_000,
            sent_unix_ns: 42,
            seq: 7,
            from: 1,
            to: 2,
            packet: vec![7; 40],
        };
        let b = env.encode().unwrap_or_default();
        assert_eq!(b.len(), 40 + ENVELOPE_OVERHEAD);
        assert_eq!(Envelope::decode(&b), Some(env));
        for i in 0..b.len() {
            let mut c = b.clone();
            c[i] ^= 0x10;
            assert_eq!(Envelope::decode(&c), None, "byte {i} flipped");
        }
        assert_eq!(Envelope::decode(&b[..b.len() - 1]), None);
    }
}
