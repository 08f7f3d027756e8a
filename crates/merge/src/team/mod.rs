//! The decentral team: each robot runs its own filter; at every link slot the robots exchange
//! map summaries as packets within the modem's byte budget, and each receiver aligns, matches
//! and fuses what it hears (docs/merge.md).
//!
//! No double counting: every robot summarises only its **own** map (a filter fed with its own
//! sensors, never with received information), a summary is keyed by the robot it came from
//! (its source), and a receiver keeps, per source and landmark, exactly what it has fused. A
//! newer version from the same source replaces the older one (the old term is taken back with
//! negative information), so whatever path a summary took — direct, relayed, repeated — each
//! source's information counts once. This is the channel-filter idea (Grime & Durrant-Whyte
//! 1994) keyed by source rather than by link, which also makes multi-hop relaying safe.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Matrix3, Matrix4, Vector3};
use nekton_geom::{MapKey, Pose};
use nekton_seif::PositionFusion;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::RobotIndex;
use crate::align::{AlignConfig, MapPoint};
pub use crate::frame::TeamFrame;
use crate::topology::Slot;
use crate::wire::LandmarkEntry;

mod receive;
mod records;
mod schedule;

pub use records::{FusedTerm, standing};

/// How a receiver finds which of its landmarks a received one is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MergeMethod {
    /// Tag ids are evidence: RANSAC over id-matched triples, Mahalanobis verification.
    Geometric,
    /// Trust tag ids (the naive baseline): every id match is a correspondence.
    Id,
}

/// Team settings.
#[derive(Debug, Clone, PartialEq)]
pub struct TeamConfig {
    /// Largest packet, bytes (an acoustic-modem packet).
    pub max_message_bytes: usize,
    /// Modem bit rate; a robot earns `bandwidth_bps / 8` bytes of credit per second.
    pub bandwidth_bps: f64,
    /// Correspondence method.
    pub method: MergeMethod,
    /// `T_W_M` of each robot's map frame when the initial poses are known (no alignment).
    pub known_frames: Option<Vec<Pose>>,
    /// Alignment and gating settings.
    pub align: AlignConfig,
    /// How often a robot recomputes its own summary, ns, while its own map holds at most
    /// `summary_landmarks` landmarks; beyond, the period grows with the map
    /// ([`TeamConfig::summary_period_for`]).
    pub summary_period_ns: u64,
    /// The own-map size up to which summaries come every `summary_period_ns`.
    pub summary_landmarks: usize,
    /// The longest summary period, ns.
    pub max_summary_period_ns: u64,
    /// A robot addresses neighbours whose link strength is at least this.
    pub min_strength: f64,
    /// Landmarks whose position standard deviation exceeds this are not sent, metres.
    pub max_sigma_m: f64,
    /// Isotropic standard deviation added to every fused term, metres: the robots' filters
    /// are overconfident (SEIF) and a source's landmarks share its drift, which the per-landmark
    /// marginals do not carry. 0 fuses the summaries as they are.
    pub fusion_sigma_m: f64,
    /// Fuse a source's terms on landmarks the receiver measured itself with information Λ/m,
    /// m the number of such terms (see [`Team`]'s fusion): the summary does not carry the
    /// cross-covariances between a source's landmarks, and this bound holds for any. `false`
    /// fuses the marginals as if independent (exact when they are).
    pub conservative: bool,
    /// Fault injection: the fraction of packets with one corrupted byte (0 = none).
    pub corruption_rate: f64,
    /// Seed of the fault injection.
    pub seed: u64,
}

impl TeamConfig {
    /// The summary period of a robot whose last summary read `landmarks` own landmarks:
    /// `summary_period_ns` up to `summary_landmarks`, then in proportion to the map, at most
    /// `max_summary_period_ns`. A summary is an exact solve of the own map, O(map); with its
    /// period in proportion to the map, the summaries' cost per second of mission stays that
    /// of a `summary_landmarks` map up to `max_summary_period_ns / summary_period_ns` times
    /// that size (for a solve linear in the map; docs/seif.md, "Summaries in proportion to the
    /// map"), while the modem (150 B/s, about 5 entries a second) sends a small part of a
    /// large summary before the next one replaces it anyway.
    pub fn summary_period_for(&self, landmarks: usize) -> u64 {
        let scale = landmarks as f64 / self.summary_landmarks.max(1) as f64;
        if scale <= 1.0 {
            return self.summary_period_ns;
        }
        // Rounded down to whole nanoseconds, and capped: the intent.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let scaled = (self.summary_period_ns as f64 * scale) as u64;
        scaled.clamp(
            self.summary_period_ns,
            self.max_summary_period_ns.max(self.summary_period_ns),
        )
    }
}

impl Default for TeamConfig {
    fn default() -> Self {
        Self {
            max_message_bytes: 192,
            bandwidth_bps: 1200.0,
            method: MergeMethod::Geometric,
            known_frames: None,
            align: AlignConfig::default(),
            summary_period_ns: 5_000_000_000,
            summary_landmarks: 500,
            max_summary_period_ns: 20_000_000_000,
            min_strength: 0.05,
            max_sigma_m: 1.0,
            fusion_sigma_m: 0.05,
            conservative: true,
            corruption_rate: 0.0,
            seed: 0,
        }
    }
}

/// One landmark of a robot's map, in its map frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapEntry {
    /// The robot's key.
    pub key: MapKey,
    /// Tag id.
    pub tag_id: u32,
    /// Mean `T_M_T`.
    pub pose: Pose,
    /// Marginal covariance of the position.
    pub position_cov: Matrix3<f64>,
}

impl MapEntry {
    /// As a point for correspondence.
    fn point(&self) -> MapPoint {
        MapPoint {
            key: self.key,
            tag_id: self.tag_id,
            position: self.pose.translation,
            covariance: self.position_cov,
        }
    }
}

/// What the team needs from each robot's estimator (`Send`: a slot reads the own maps due in
/// parallel).
pub trait Member: Send {
    /// The robot's own map: from its own sensors only, never from received summaries.
    fn own_map(&mut self) -> Vec<MapEntry>;
    /// The map it navigates with (own and fused landmarks), for correspondence.
    fn nav_map(&mut self) -> Vec<MapEntry>;
    /// The entries of [`Member::nav_map`] whose tag id is in `tag_ids` (the gate of arrivals
    /// after an alignment needs only those); a member may answer it more cheaply than the map,
    /// and without a solve (the estimates as they stand: a bounded slot).
    fn nav_map_of_tags(&mut self, tag_ids: &BTreeSet<u32>) -> Vec<MapEntry> {
        self.nav_map()
            .into_iter()
            .filter(|e| tag_ids.contains(&e.tag_id))
            .collect()
    }
    /// [`Member::nav_map`] without a solve, as the filter stands (latest means and marginals):
    /// an alignment attempt screens on it and reads the exact map only when it succeeds. The
    /// default is the exact map.
    fn nav_map_latest(&mut self) -> Vec<MapEntry> {
        self.nav_map()
    }
    /// How many landmarks that map has (cheap: decides whether to try an alignment again).
    fn nav_size(&self) -> usize;
    /// Adds a landmark known only from another robot at `pose`; returns its new key.
    fn import(&mut self, tag_id: u32, pose: Pose) -> MapKey;
    /// Fuses position information into the navigation filter.
    fn fuse(&mut self, fusions: &[PositionFusion]);
    /// Whether the robot has measured landmark `key` (of its navigation map) itself.
    fn observed(&self, key: MapKey) -> bool;
    /// Drops landmark `key` from the navigation map as association, alignment and the written
    /// map see it: a landmark imported from a source whose alignment was revoked, never
    /// measured by this robot, whose source terms have been taken back (what is left of it is
    /// the import's weak prior, coupled to nothing).
    fn retire(&mut self, key: MapKey);
    /// Whether this robot's camera had the point `p` (its map frame) in view, well inside the
    /// image and within the range at which it detects tags, at a frame no later than
    /// `until_ns`: a tag there would be in its own map's summary of that time. The negative
    /// evidence against an alignment that puts another robot's landmark there
    /// ([`crate::align::Verdict::misses`]). The default, for a robot without a camera or
    /// that keeps no record of where it looked: never.
    fn had_in_view(&self, p: &Vector3<f64>, until_ns: u64) -> bool {
        let _ = (p, until_ns);
        false
    }
}

/// A landmark named across the team: (robot index, that robot's key).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct LandmarkRef {
    /// The robot that mapped it.
    pub robot: RobotIndex,
    /// That robot's key for it.
    pub key: MapKey,
}

impl LandmarkRef {
    /// Robot `robot`'s landmark `key`.
    pub fn new(robot: RobotIndex, key: MapKey) -> Self {
        Self { robot, key }
    }
}

/// Whose map summary a packet carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PacketKind {
    /// The sender's own map.
    Map,
    /// Another robot's map, passed on.
    Relay,
}

impl PacketKind {
    /// Its name in comm.jsonl: `map` or `relay`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Map => "map",
            Self::Relay => "relay",
        }
    }
}

/// One packet on a link (a line of comm.jsonl).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommEvent {
    /// Slot time, ns.
    pub t_ns: u64,
    /// Sender.
    pub from: RobotIndex,
    /// Receiver.
    pub to: RobotIndex,
    /// Bytes on the wire.
    pub bytes: usize,
    /// Whose summary it carries.
    pub kind: PacketKind,
    /// Whether the link delivered it.
    pub delivered: bool,
}

/// A packet a robot puts on a link in a slot ([`Team::node_slot`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Outgoing {
    /// The robot it is addressed to.
    pub to: RobotIndex,
    /// The packet as on the wire ([`crate::wire::encode`]: CRC-checked, at most the modem's
    /// packet size).
    pub bytes: Vec<u8>,
    /// Whether the slot's link delivers it (`comm/links.csv`).
    pub delivered: bool,
}

/// What one robot's team state adds to the team's records, when each robot runs apart
/// ([`Team::node_part`], put together by [`Team::from_parts`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodePart {
    /// The robot.
    pub me: RobotIndex,
    /// Its alignments (it is the receiver of each), in order.
    pub merges: Vec<MergeEvent>,
    /// Its latest alignment to each source it aligned: `(source, T_me_source, covariance of
    /// [tx, ty, tz, yaw])`.
    pub links: Vec<(RobotIndex, Pose, Matrix4<f64>)>,
    /// The landmark equivalences its matching and imports found ([`Team::equivalences`]).
    pub equivalences: Vec<(LandmarkRef, LandmarkRef)>,
    /// The packets it sent.
    pub comm: Vec<CommEvent>,
    /// Its counters.
    pub stats: TeamStats,
}

/// The team's records put together from its robots' parts ([`Team::from_parts`]).
#[derive(Debug, Clone)]
pub struct Assembled {
    /// [`Team::frames`].
    pub frames: Vec<TeamFrame>,
    /// [`Team::merge_records`].
    pub merges: Vec<MergeRecordOut>,
    /// [`Team::equivalences`].
    pub equivalences: Vec<(LandmarkRef, LandmarkRef)>,
    /// Every packet, in slot and sender order.
    pub comm: Vec<CommEvent>,
    /// The counters, summed.
    pub stats: TeamStats,
}

/// A receiver aligned a source's map (a line of merges.jsonl, before naming robots).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MergeEvent {
    /// Slot time, ns.
    pub t_ns: u64,
    /// The robot that aligned and fused.
    pub receiver: RobotIndex,
    /// The robot whose map it received.
    pub source: RobotIndex,
    /// `T_receiver_source`.
    pub receiver_from_source: Pose,
    /// Its covariance `[tx, ty, tz, yaw]`.
    pub covariance: Matrix4<f64>,
    /// Matched landmarks (receiver side, source side), receiver side named by the robot that
    /// mapped it.
    pub matched: Vec<(LandmarkRef, LandmarkRef)>,
    /// Landmarks of the source new to the receiver (imported).
    pub imported: usize,
    /// Bytes of this source's summaries the receiver had decoded since the previous event.
    pub bytes: usize,
    /// The source's landmarks the receiver held (had received) at the event, by key.
    pub held: Vec<MapKey>,
    /// Whether the receiver withdrew its alignment of the source here (the maps, grown,
    /// contradict it: [`align::Verdict::contradicts`]): every term of the source was taken
    /// back and the imports it never observed itself retired. `matched` is then empty and the
    /// pose is the alignment withdrawn.
    ///
    /// [`align::Verdict::contradicts`]: crate::align::Verdict::contradicts
    #[serde(default)]
    pub revoked: bool,
}

/// A merge as merges.jsonl states it (see [`Team::merge_records`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MergeRecordOut {
    /// Slot time, ns.
    pub t_ns: u64,
    /// The robot whose team's frame survives.
    pub a: RobotIndex,
    /// The other robot.
    pub b: RobotIndex,
    /// `T_a_b`.
    pub a_from_b: Pose,
    /// Matched landmarks `(a side, b side)`.
    pub matched: Vec<(LandmarkRef, LandmarkRef)>,
    /// Bytes decoded for the merge.
    pub bytes: usize,
    /// The source's landmarks the receiver had received by then (named by the source).
    pub received: Vec<LandmarkRef>,
    /// A revocation: the pair's earlier records no longer join the two teams
    /// ([`MergeEvent::revoked`]).
    pub revoked: bool,
}

/// Counters for the run summary and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TeamStats {
    /// Packets sent.
    pub sent: usize,
    /// Packets the links delivered.
    pub delivered: usize,
    /// Delivered packets dropped for a bad checksum or malformed content.
    pub corrupt: usize,
    /// Bytes sent.
    pub bytes: usize,
    /// Landmark terms fused (each addition counts one).
    pub fused: usize,
    /// Landmarks imported.
    pub imported: usize,
    /// Own maps read for a summary (an exact solve each).
    pub summaries: usize,
    /// Alignment attempts (each screened on the receiver's map as the filter stands).
    pub alignment_tries: usize,
    /// Alignment attempts that succeeded on the map as the filter stands
    /// ([`Member::nav_map_latest`]) and so read the exact map.
    pub alignments_screened: usize,
    /// Alignments found (first ones and better re-alignments).
    pub alignments_found: usize,
    /// Standing alignments checked against the maps as they had grown.
    #[serde(default)]
    pub links_checked: usize,
    /// Alignments revoked: the grown maps contradicted them.
    #[serde(default)]
    pub links_revoked: usize,
    /// Landmarks matched under a standing alignment that the receiver's own map later refuted
    /// (their terms taken back, the source's landmark gated again).
    #[serde(default)]
    pub matches_refuted: usize,
    /// Imports retired at a revocation ([`Member::retire`]).
    #[serde(default)]
    pub imports_retired: usize,
}

/// What a receiver has fused of one source landmark.
#[derive(Debug, Clone, Copy)]
struct Fused {
    local: MapKey,
    /// The term added, `None` until fused.
    term: Option<(Vector3<f64>, Matrix3<f64>)>,
    /// Whether `local` was imported for it (else a match).
    imported: bool,
}

/// A source landmark's term as the receiver fuses it.
struct Term {
    /// Position in the receiver's frame.
    z: Vector3<f64>,
    /// Position covariance in the source's frame.
    cov_s: Matrix3<f64>,
    /// Position covariance in the receiver's frame, with the alignment's uncertainty.
    cov: Matrix3<f64>,
    /// Its inverse.
    info: Matrix3<f64>,
}

/// The receiver's alignment to a source.
#[derive(Debug, Clone, Copy)]
struct Link {
    me_from_source: Pose,
    covariance: Matrix4<f64>,
    inliers: usize,
    /// Source landmarks known when aligned (re-aligned when it doubles).
    source_size: usize,
}

/// What a sender last put on a link for one (source, key).
#[derive(Debug, Clone, Copy)]
struct Sent {
    version: u32,
    trace: f64,
    position: Vector3<f64>,
    slot: usize,
}

/// One value per robot of the team, indexed by [`RobotIndex`].
#[derive(Debug, Clone, Default)]
struct PerRobot<T>(Vec<T>);

impl<T: Clone> PerRobot<T> {
    /// `value` for each of `n` robots.
    fn new(n: usize, value: T) -> Self {
        Self(vec![value; n])
    }
}

impl<T> PerRobot<T> {
    /// Each robot's value, in robot order.
    fn iter(&self) -> impl Iterator<Item = (RobotIndex, &T)> {
        RobotIndex::first(self.0.len()).zip(&self.0)
    }
}

impl<T> std::ops::Index<RobotIndex> for PerRobot<T> {
    type Output = T;
    fn index(&self, i: RobotIndex) -> &T {
        &self.0[i.get()]
    }
}

impl<T> std::ops::IndexMut<RobotIndex> for PerRobot<T> {
    fn index_mut(&mut self, i: RobotIndex) -> &mut T {
        &mut self.0[i.get()]
    }
}

#[derive(Debug, Default)]
/// One robot's side of the team: what it holds of every robot's map (its own included), its
/// alignments and fused terms, and its sender's bookkeeping. Indexed by source or destination
/// robot where a field is per robot.
struct RobotState {
    /// Per source: the latest entry (with its summary's version) per key, in the source's
    /// frame. Its own index holds its own map as it last summarised it.
    store: PerRobot<BTreeMap<MapKey, (u32, LandmarkEntry)>>,
    /// Per source: keys whose entry arrived (or changed) since they were last processed.
    dirty: PerRobot<BTreeSet<MapKey>>,
    /// Per source: its alignment into this robot's frame, once found (`None` again after a
    /// revocation).
    link: PerRobot<Option<Link>>,
    /// Per source: what this robot has made of each of its landmarks (the local landmark,
    /// matched or imported, and the term fused on it).
    fused: PerRobot<BTreeMap<MapKey, Fused>>,
    /// Per source: how many of its terms are on landmarks this robot has measured itself (the
    /// terms that share the conservative weight, see [`Team::process`]).
    coupled: PerRobot<usize>,
    /// Local keys imported: local → origin.
    origin: BTreeMap<MapKey, LandmarkRef>,
    /// Per destination: what was sent, by source landmark.
    sent: PerRobot<BTreeMap<LandmarkRef, Sent>>,
    /// Per source: bytes of its summaries decoded since the pair's last merge record.
    bytes_from: PerRobot<usize>,
    /// Per source: matches listed in the last merge record.
    recorded: PerRobot<Option<usize>>,
    /// Per source: (its landmarks held, own map size) at the last alignment attempt.
    tried: PerRobot<Option<(usize, usize)>>,
    /// Per source: (its landmarks held, own summary's landmarks) when its standing link was
    /// last checked ([`Team::check_link`]).
    verified: PerRobot<Option<(usize, usize)>>,
    /// Per source: `(source key, local key)` matches the own map refuted, never made again
    /// under the same link.
    refuted: PerRobot<BTreeSet<(MapKey, MapKey)>>,
    /// Sequence number of the next packet it sends (wrapping; it seeds the fault injection).
    seq: u32,
    /// Version of its latest own summary: a receiver keeps only the newest per landmark.
    version: u32,
    /// Bytes it may still send: earned at the modem's byte rate, spent per packet, capped.
    credit: f64,
    /// When it last read its own map for a summary, ns.
    last_summary_ns: Option<u64>,
    /// Landmarks the last summary read (its own map's size then).
    last_summary_landmarks: usize,
    /// The neighbour its next slot serves first (round-robin).
    next_neighbour: usize,
}

/// The team driver.
#[derive(Debug)]
pub struct Team {
    cfg: TeamConfig,
    n: usize,
    robots: PerRobot<RobotState>,
    last_slot_ns: Option<u64>,
    slot_index: usize,
    /// Every packet.
    pub comm: Vec<CommEvent>,
    /// Every alignment.
    pub merges: Vec<MergeEvent>,
    /// Counters.
    pub stats: TeamStats,
}

/// What one receiver's processing in a slot adds to the team's counters and records.
#[derive(Debug, Default)]
struct Processed {
    imported: usize,
    fused: usize,
    tries: usize,
    screened: usize,
    found: usize,
    checked: usize,
    revoked: usize,
    refuted: usize,
    retired: usize,
    merges: Vec<MergeEvent>,
}

/// `(m + mᵀ) / 2`.
fn symmetric(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

/// Robot `j`'s name of its landmark `local`: the origin of an import, else its own.
fn name_in(r: &RobotState, j: RobotIndex, local: MapKey) -> LandmarkRef {
    r.origin
        .get(&local)
        .copied()
        .unwrap_or(LandmarkRef::new(j, local))
}

impl Team {
    /// A team of `n` robots (indices as in the topology).
    ///
    /// # Panics
    /// With more than [`wire::MAX_ROBOTS`] robots (a caller's bug: [`Topology::new`] refuses
    /// such a team).
    ///
    /// [`wire::MAX_ROBOTS`]: crate::wire::MAX_ROBOTS
    /// [`Topology::new`]: crate::topology::Topology::new
    pub fn new(n: usize, cfg: TeamConfig) -> Self {
        assert!(
            n <= crate::wire::MAX_ROBOTS,
            "{n} robots: packets name robots in one byte"
        );
        let robots = PerRobot(
            (0..n)
                .map(|_| RobotState {
                    store: PerRobot::new(n, BTreeMap::new()),
                    dirty: PerRobot::new(n, BTreeSet::new()),
                    link: PerRobot::new(n, None),
                    fused: PerRobot::new(n, BTreeMap::new()),
                    coupled: PerRobot::new(n, 0),
                    sent: PerRobot::new(n, BTreeMap::new()),
                    bytes_from: PerRobot::new(n, 0),
                    recorded: PerRobot::new(n, None),
                    tried: PerRobot::new(n, None),
                    verified: PerRobot::new(n, None),
                    refuted: PerRobot::new(n, BTreeSet::new()),
                    ..RobotState::default()
                })
                .collect(),
        );
        Self {
            cfg,
            n,
            robots,
            last_slot_ns: None,
            slot_index: 0,
            comm: Vec::new(),
            merges: Vec::new(),
            stats: TeamStats::default(),
        }
    }

    /// The team's robots, in order.
    pub fn robots(&self) -> impl Iterator<Item = RobotIndex> + Clone + use<> {
        RobotIndex::first(self.n)
    }

    /// One link slot: summaries refreshed, packets sent and delivered as the slot says,
    /// received summaries aligned and fused. `members[i]` is robot `i`, already advanced to
    /// the slot's time.
    pub fn slot(&mut self, slot: &Slot, members: &mut [&mut dyn Member]) {
        let dt_s = self
            .last_slot_ns
            .map_or(1.0, |t| slot.t_ns.saturating_sub(t) as f64 * 1e-9);
        self.last_slot_ns = Some(slot.t_ns);
        // The own maps due (an exact solve each) are read in parallel, stored in robot order.
        let due: Vec<bool> = self.robots().map(|i| self.summary_due(i, slot)).collect();
        self.stats.summaries += due.iter().filter(|&&d| d).count();
        let maps: Vec<Option<Vec<MapEntry>>> = members
            .par_iter_mut()
            .zip(&due)
            .map(|(m, &due)| due.then(|| m.own_map()))
            .collect();
        for (i, map) in self.robots().zip(maps) {
            if let Some(map) = map {
                self.refresh_summary(i, slot.t_ns, map);
            }
        }
        let mut inbox: PerRobot<Vec<Vec<u8>>> = PerRobot::new(self.n, Vec::new());
        for i in self.robots() {
            for p in self.transmit(i, slot, dt_s) {
                if p.delivered {
                    inbox[p.to].push(p.bytes);
                }
            }
        }
        for (j, packets) in self.robots().zip(inbox.0) {
            for bytes in packets {
                self.receive(j, &bytes);
            }
        }
        // Each receiver's sources in order; the receivers in parallel (each touches only its own
        // state and filter), their counters and records then taken in robot order.
        let (cfg, robots) = (&self.cfg, self.robots());
        let ids: Vec<RobotIndex> = robots.clone().collect();
        let processed: Vec<Processed> = self
            .robots
            .0
            .par_iter_mut()
            .zip(members.par_iter_mut())
            .zip(ids)
            .map(|((r, m), j)| {
                let mut out = Processed::default();
                for s in robots.clone() {
                    if s != j && !r.dirty[s].is_empty() {
                        Self::process(cfg, r, (j, s), slot.t_ns, &mut **m, &mut out);
                    }
                }
                out
            })
            .collect();
        for p in processed {
            self.absorb(p);
        }
        self.slot_index += 1;
    }

    /// Whether robot `i` reads its own map for a summary at `slot`: at its first slot, then
    /// once the period its last summary's size asks for has passed
    /// ([`TeamConfig::summary_period_for`]).
    fn summary_due(&self, i: RobotIndex, slot: &Slot) -> bool {
        let r = &self.robots[i];
        r.last_summary_ns
            .is_none_or(|t| slot.t_ns >= t + self.cfg.summary_period_for(r.last_summary_landmarks))
    }

    /// Robot `me`'s first half of a slot when each robot runs apart (one process per robot,
    /// `nekton node`): its summary refreshed when due and the packets it sends, returned for
    /// the transport to carry. [`Team::node_receive`] is the second half. Calling
    /// `node_send` for every robot and then `node_receive` for every robot, each robot on a
    /// `Team` of its own, gives what one [`Team::slot`] gives.
    pub fn node_send(
        &mut self,
        me: RobotIndex,
        slot: &Slot,
        member: &mut dyn Member,
    ) -> Vec<Outgoing> {
        let dt_s = self
            .last_slot_ns
            .map_or(1.0, |t| slot.t_ns.saturating_sub(t) as f64 * 1e-9);
        self.last_slot_ns = Some(slot.t_ns);
        let due = self.summary_due(me, slot);
        if due {
            self.stats.summaries += 1;
            let map = member.own_map();
            self.refresh_summary(me, slot.t_ns, map);
        }
        self.transmit(me, slot, dt_s)
    }

    /// Robot `me`'s second half of a slot ([`Team::node_send`]): `arrived` (other robots'
    /// packets that reached it, as on the wire) decoded, and what it holds aligned and fused
    /// into `member`.
    pub fn node_receive(
        &mut self,
        me: RobotIndex,
        slot: &Slot,
        member: &mut dyn Member,
        arrived: &[Vec<u8>],
    ) {
        for bytes in arrived {
            self.receive(me, bytes);
        }
        let mut p = Processed::default();
        for s in self.robots() {
            if s != me && !self.robots[me].dirty[s].is_empty() {
                Self::process(
                    &self.cfg,
                    &mut self.robots[me],
                    (me, s),
                    slot.t_ns,
                    member,
                    &mut p,
                );
            }
        }
        self.absorb(p);
        self.slot_index += 1;
    }

    /// Adds one receiver's slot to the team's counters and records.
    fn absorb(&mut self, p: Processed) {
        self.stats.imported += p.imported;
        self.stats.fused += p.fused;
        self.stats.alignment_tries += p.tries;
        self.stats.alignments_found += p.found;
        self.stats.alignments_screened += p.screened;
        self.stats.links_checked += p.checked;
        self.stats.links_revoked += p.revoked;
        self.stats.matches_refuted += p.refuted;
        self.stats.imports_retired += p.retired;
        self.merges.extend(p.merges);
    }

    /// Robot `me`'s part of the team's records (a team run with [`Team::node_slot`]).
    pub fn node_part(&self, me: RobotIndex) -> NodePart {
        let r = &self.robots[me];
        NodePart {
            me,
            merges: self
                .merges
                .iter()
                .filter(|m| m.receiver == me)
                .cloned()
                .collect(),
            links: r
                .link
                .iter()
                .filter_map(|(s, l)| l.as_ref().map(|l| (s, l.me_from_source, l.covariance)))
                .collect(),
            equivalences: self.equivalences_of(me),
            comm: self.comm.iter().filter(|c| c.from == me).cloned().collect(),
            stats: self.stats,
        }
    }

    /// The team's records from its robots' parts ([`Team::node_part`]): the frames, merge
    /// records and equivalences as [`Team::frames`], [`Team::merge_records`] and
    /// [`Team::equivalences`] give them for a team run in one process. Merges are taken in
    /// slot order, receivers in robot order within a slot (as [`Team::slot`] records them); a
    /// robot without a part (its process died) contributes nothing.
    pub fn from_parts(n: usize, cfg: TeamConfig, parts: &[NodePart]) -> Assembled {
        let mut team = Self::new(n, cfg);
        let mut parts: Vec<&NodePart> = parts.iter().filter(|p| p.me.get() < n).collect();
        parts.sort_by_key(|p| p.me);
        let mut stats = TeamStats::default();
        for p in &parts {
            for &(s, pose, covariance) in &p.links {
                if s.get() < n {
                    team.robots[p.me].link[s] = Some(Link {
                        me_from_source: pose,
                        covariance,
                        inliers: 0,
                        source_size: 0,
                    });
                }
            }
            team.merges.extend(p.merges.iter().cloned());
            team.comm.extend(p.comm.iter().cloned());
            stats = stats + p.stats;
        }
        // Stable: within a slot, receivers (senders) in robot order, each one's own order kept.
        team.merges.sort_by_key(|m| (m.t_ns, m.receiver));
        team.comm.sort_by_key(|c| (c.t_ns, c.from));
        Assembled {
            frames: team.frames(),
            merges: team.merge_records(),
            equivalences: parts
                .iter()
                .flat_map(|p| p.equivalences.iter().copied())
                .collect(),
            comm: team.comm,
            stats,
        }
    }
}

impl std::ops::Add for TeamStats {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            sent: self.sent + o.sent,
            delivered: self.delivered + o.delivered,
            corrupt: self.corrupt + o.corrupt,
            bytes: self.bytes + o.bytes,
            fused: self.fused + o.fused,
            imported: self.imported + o.imported,
            summaries: self.summaries + o.summaries,
            alignment_tries: self.alignment_tries + o.alignment_tries,
            alignments_screened: self.alignments_screened + o.alignments_screened,
            alignments_found: self.alignments_found + o.alignments_found,
            links_checked: self.links_checked + o.links_checked,
            links_revoked: self.links_revoked + o.links_revoked,
            matches_refuted: self.matches_refuted + o.matches_refuted,
            imports_retired: self.imports_retired + o.imports_retired,
        }
    }
}

#[cfg(test)]
mod tests;
