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
use nekton_geom::Pose;
use nekton_seif::PositionFusion;
use rayon::prelude::*;

use crate::align::{self, AlignConfig, MapPoint};
use crate::topology::Slot;
use crate::wire::{self, LandmarkEntry, Packet};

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
    /// How often a robot recomputes its own summary, ns.
    pub summary_period_ns: u64,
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

impl Default for TeamConfig {
    fn default() -> Self {
        Self {
            max_message_bytes: 192,
            bandwidth_bps: 1200.0,
            method: MergeMethod::Geometric,
            known_frames: None,
            align: AlignConfig::default(),
            summary_period_ns: 5_000_000_000,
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
    pub key: u32,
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
    fn import(&mut self, tag_id: u32, pose: Pose) -> u32;
    /// Fuses position information into the navigation filter.
    fn fuse(&mut self, fusions: &[PositionFusion]);
    /// Whether the robot has measured landmark `key` (of its navigation map) itself.
    fn observed(&self, key: u32) -> bool;
}

/// A landmark named across the team: (robot index, that robot's key).
pub type LandmarkRef = (usize, u32);

/// One packet on a link (a line of comm.jsonl).
#[derive(Debug, Clone, PartialEq)]
pub struct CommEvent {
    /// Slot time, ns.
    pub t_ns: u64,
    /// Sender index.
    pub from: usize,
    /// Receiver index.
    pub to: usize,
    /// Bytes on the wire.
    pub bytes: usize,
    /// `map` (the sender's own summary) or `relay` (another robot's).
    pub kind: &'static str,
    /// Whether the link delivered it.
    pub delivered: bool,
}

/// A receiver aligned a source's map (a line of merges.jsonl, before naming robots).
#[derive(Debug, Clone, PartialEq)]
pub struct MergeEvent {
    /// Slot time, ns.
    pub t_ns: u64,
    /// The robot that aligned and fused.
    pub receiver: usize,
    /// The robot whose map it received.
    pub source: usize,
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
    pub held: Vec<u32>,
}

/// A merge as merges.jsonl states it (see [`Team::merge_records`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MergeRecordOut {
    /// Slot time, ns.
    pub t_ns: u64,
    /// The robot whose team's frame survives.
    pub a: usize,
    /// The other robot.
    pub b: usize,
    /// `T_a_b`.
    pub a_from_b: Pose,
    /// Matched landmarks `(a side, b side)`.
    pub matched: Vec<(LandmarkRef, LandmarkRef)>,
    /// Bytes decoded for the merge.
    pub bytes: usize,
    /// The source's landmarks the receiver had received by then (named by the source).
    pub received: Vec<LandmarkRef>,
}

/// Counters for the run summary and tests.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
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
}

/// What a receiver has fused of one source landmark.
#[derive(Debug, Clone, Copy)]
struct Fused {
    local: u32,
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

/// Whether an alignment `found` replaces the receiver's `current` link to a source: it must
/// have more inliers than the link had when it was found, and match at least as many
/// landmarks as the link on the maps as they are now (`matches`, the same count for both,
/// taken only when the first test passes). Without the second test a false hypothesis on a
/// few reused ids outscores a count from when the maps were small and moves a whole map (seen
/// on team-8's first 500 s: 4 wrong inliers, 174° off, replaced a link that matched 7).
fn replaces(current: Option<&Link>, found: &Link, matches: impl Fn(&Link) -> usize) -> bool {
    current.is_none_or(|x| found.inliers > x.inliers && matches(found) >= matches(x))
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

#[derive(Debug, Default)]
struct RobotState {
    /// Latest entry per source and key, in the source's frame.
    store: Vec<BTreeMap<u32, (u32, LandmarkEntry)>>,
    dirty: Vec<BTreeSet<u32>>,
    link: Vec<Option<Link>>,
    fused: Vec<BTreeMap<u32, Fused>>,
    /// Per source: how many of its terms are on landmarks this robot has measured itself (the
    /// terms that share the conservative weight, see [`Team::process`]).
    coupled: Vec<usize>,
    /// Local keys imported: local → origin.
    origin: BTreeMap<u32, LandmarkRef>,
    /// Per destination: what was sent.
    sent: Vec<BTreeMap<(usize, u32), Sent>>,
    bytes_from: Vec<usize>,
    /// Per source: matches listed in the last merge record.
    recorded: Vec<Option<usize>>,
    /// Per source: (its landmarks held, own map size) at the last alignment attempt.
    tried: Vec<Option<(usize, usize)>>,
    seq: u32,
    version: u32,
    credit: f64,
    last_summary_ns: Option<u64>,
    next_neighbour: usize,
}

/// The team driver.
#[derive(Debug)]
pub struct Team {
    cfg: TeamConfig,
    n: usize,
    robots: Vec<RobotState>,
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
    merges: Vec<MergeEvent>,
}

/// Robot `j`'s name of its landmark `local`: the origin of an import, else its own.
fn name_in(r: &RobotState, j: usize, local: u32) -> LandmarkRef {
    r.origin.get(&local).copied().unwrap_or((j, local))
}

/// The 4-DOF parameters `[tx, ty, tz, yaw]` → Jacobian of `T·p` (3 × 4) at `p` (source frame).
fn transform_jacobian(t: &Pose, p: &Vector3<f64>) -> nalgebra::Matrix3x4<f64> {
    let rp = t.rotation * p;
    let mut j = nalgebra::Matrix3x4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&Matrix3::identity());
    // d(Rz(ψ) p)/dψ = ẑ × (R p)
    j[(0, 3)] = -rp.y;
    j[(1, 3)] = rp.x;
    j
}

/// Covariance of an unweighted least-squares 4-DOF fit `dst ≈ T src` from its residuals:
/// `σ² (Σ Jᵢᵀ Jᵢ)⁻¹` with `σ² = Σ |rᵢ|² / (3n − 4)`, plus a floor of 1 cm and 0.06°. The naive
/// id-trusting merge states this (what its own fit says about itself) rather than a fixed
/// small covariance: with wrong id pairs the residuals are metres, so its fused terms are
/// weak instead of dragging the receiver's filter (and its data association) metres away.
fn fit_covariance(t: &Pose, src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> Option<Matrix4<f64>> {
    let n = src.len();
    if n < 2 || dst.len() != n {
        return None;
    }
    let mut h = Matrix4::zeros();
    let mut rss = 0.0;
    for (s, d) in src.iter().zip(dst) {
        let j = transform_jacobian(t, s);
        h += j.transpose() * j;
        rss += (d - t.transform_point(s)).norm_squared();
    }
    let dof = (3 * n).saturating_sub(4).max(1) as f64;
    let floor = Matrix4::from_diagonal(&nalgebra::Vector4::new(1e-4, 1e-4, 1e-4, 1e-6));
    let cov = h.try_inverse()? * (rss / dof) + floor;
    cov.iter()
        .all(|x| x.is_finite())
        .then_some((cov + cov.transpose()) * 0.5)
}

fn symmetric(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

/// Slots after which an unchanged landmark is sent again on a link (no acknowledgements:
/// a lost packet is repaired by the next refresh).
const REFRESH_SLOTS: usize = 15;

/// A small deterministic hash for fault injection.
fn mix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

impl Team {
    /// A team of `n` robots (indices as in the topology).
    pub fn new(n: usize, cfg: TeamConfig) -> Self {
        let robots = (0..n)
            .map(|_| RobotState {
                store: vec![BTreeMap::new(); n],
                dirty: vec![BTreeSet::new(); n],
                link: vec![None; n],
                fused: vec![BTreeMap::new(); n],
                coupled: vec![0; n],
                sent: vec![BTreeMap::new(); n],
                bytes_from: vec![0; n],
                recorded: vec![None; n],
                tried: vec![None; n],
                ..RobotState::default()
            })
            .collect();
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

    /// One link slot: summaries refreshed, packets sent and delivered as the slot says,
    /// received summaries aligned and fused. `members[i]` is robot `i`, already advanced to
    /// the slot's time.
    pub fn slot(&mut self, slot: &Slot, members: &mut [&mut dyn Member]) {
        let dt_s = self
            .last_slot_ns
            .map_or(1.0, |t| slot.t_ns.saturating_sub(t) as f64 * 1e-9);
        self.last_slot_ns = Some(slot.t_ns);
        // The own maps due (an exact solve each) are read in parallel, stored in robot order.
        let due: Vec<bool> = (0..self.n)
            .map(|i| {
                self.robots[i]
                    .last_summary_ns
                    .is_none_or(|t| slot.t_ns >= t + self.cfg.summary_period_ns)
            })
            .collect();
        self.stats.summaries += due.iter().filter(|&&d| d).count();
        let maps: Vec<Option<Vec<MapEntry>>> = members
            .par_iter_mut()
            .zip(&due)
            .map(|(m, &due)| due.then(|| m.own_map()))
            .collect();
        for (i, map) in maps.into_iter().enumerate() {
            if let Some(map) = map {
                self.refresh_summary(i, slot.t_ns, map);
            }
        }
        let mut inbox: Vec<Vec<Vec<u8>>> = vec![Vec::new(); self.n];
        for i in 0..self.n {
            self.transmit(i, slot, dt_s, &mut inbox);
        }
        for (j, packets) in inbox.into_iter().enumerate() {
            for bytes in packets {
                self.receive(j, &bytes);
            }
        }
        // Each receiver's sources in order; the receivers in parallel (each touches only its own
        // state and filter), their counters and records then taken in robot order.
        let (cfg, n) = (&self.cfg, self.n);
        let processed: Vec<Processed> = self
            .robots
            .par_iter_mut()
            .zip(members.par_iter_mut())
            .enumerate()
            .map(|(j, (r, m))| {
                let mut out = Processed::default();
                for s in 0..n {
                    if s != j && !r.dirty[s].is_empty() {
                        Self::process(cfg, r, (j, s), slot.t_ns, &mut **m, &mut out);
                    }
                }
                out
            })
            .collect();
        for p in processed {
            self.stats.imported += p.imported;
            self.stats.fused += p.fused;
            self.stats.alignment_tries += p.tries;
            self.stats.alignments_found += p.found;
            self.stats.alignments_screened += p.screened;
            self.merges.extend(p.merges);
        }
        self.slot_index += 1;
    }

    /// Stores robot `i`'s new summary (its own map, read when due) as a new version.
    fn refresh_summary(&mut self, i: usize, t_ns: u64, own_map: Vec<MapEntry>) {
        let r = &mut self.robots[i];
        r.last_summary_ns = Some(t_ns);
        r.version += 1;
        let version = r.version;
        for e in own_map {
            let sigma = e.position_cov.trace().max(0.0).sqrt();
            if e.key > u32::from(u16::MAX)
                || e.tag_id > u32::from(u16::MAX)
                || sigma > self.cfg.max_sigma_m
            {
                continue;
            }
            let Some(information) = symmetric(&e.position_cov).try_inverse() else {
                continue;
            };
            let information = symmetric(&information);
            if information.cholesky().is_none() {
                continue;
            }
            let entry = LandmarkEntry {
                key: e.key,
                tag_id: e.tag_id,
                position: e.pose.translation,
                rotation: e.pose.rotation,
                information,
            };
            r.store[i].insert(e.key, (version, entry));
        }
    }

    /// The entries robot `i` would put on the link to `j` next, most urgent first, all of one
    /// source and version (a packet carries one version).
    fn choose(
        &self,
        i: usize,
        j: usize,
        max_entries: usize,
    ) -> Option<(usize, u32, Vec<LandmarkEntry>)> {
        let r = &self.robots[i];
        // Own summary first at equal priority, then oldest sent, then key.
        let mut ranked: Vec<(u8, usize, usize, usize, u32, u32)> = Vec::new();
        for s in 0..self.n {
            if s == j {
                continue;
            }
            for (&key, (version, e)) in &r.store[s] {
                let sent = r.sent[j].get(&(s, key));
                let pr = match sent {
                    None => 0,
                    Some(x)
                        if x.version < *version
                            && (e.information.trace() > 1.2 * x.trace
                                || (e.position - x.position).norm() > 0.01) =>
                    {
                        1
                    }
                    Some(x) if self.slot_index >= x.slot + REFRESH_SLOTS => 2,
                    Some(_) => continue,
                };
                ranked.push((
                    pr,
                    usize::from(s != i),
                    sent.map_or(0, |x| x.slot),
                    s,
                    key,
                    *version,
                ));
            }
        }
        ranked.sort_unstable();
        let &(pr0, _, _, s0, _, v0) = ranked.first()?;
        let entries: Vec<LandmarkEntry> = ranked
            .iter()
            .filter(|x| x.3 == s0 && x.5 == v0 && x.0 <= pr0.max(1))
            .take(max_entries)
            .map(|x| r.store[s0][&x.4].1)
            .collect();
        if entries.is_empty() {
            return None;
        }
        Some((s0, v0, entries))
    }

    fn transmit(&mut self, i: usize, slot: &Slot, dt_s: f64, inbox: &mut [Vec<Vec<u8>>]) {
        let max_bytes = self.cfg.max_message_bytes;
        let per_packet = wire::entries_per_packet(max_bytes);
        if per_packet == 0 {
            return;
        }
        let cap = 2.0 * max_bytes as f64;
        {
            let r = &mut self.robots[i];
            r.credit = (r.credit + self.cfg.bandwidth_bps / 8.0 * dt_s).min(cap);
        }
        let neighbours: Vec<usize> = (0..self.n)
            .filter(|&j| j != i)
            .filter(|&j| {
                slot.link(i, j)
                    .is_some_and(|l| l.strength >= self.cfg.min_strength)
            })
            .collect();
        if neighbours.is_empty() {
            return;
        }
        let start = self.robots[i].next_neighbour;
        let mut idle = 0;
        let mut k = 0;
        while idle < neighbours.len() {
            let j = neighbours[(start + k) % neighbours.len()];
            k += 1;
            let min_len = (wire::HEADER_BYTES + wire::ENTRY_BYTES) as f64;
            if self.robots[i].credit < min_len {
                break;
            }
            let affordable = ((self.robots[i].credit as usize).saturating_sub(wire::HEADER_BYTES)
                / wire::ENTRY_BYTES)
                .min(per_packet);
            let Some((source, version, entries)) = self.choose(i, j, affordable) else {
                idle += 1;
                continue;
            };
            idle = 0;
            let r = &mut self.robots[i];
            let packet = Packet {
                sender: i as u8,
                source: source as u8,
                version,
                seq: r.seq,
                part: 0,
                parts: 1,
                landmarks: entries.clone(),
            };
            r.seq = r.seq.wrapping_add(1);
            let Ok(mut bytes) = wire::encode(&packet) else {
                // Cannot happen for entries the summary admitted; skip them on this link.
                for e in &entries {
                    r.sent[j].insert(
                        (source, e.key),
                        Sent {
                            version,
                            trace: f64::INFINITY,
                            position: e.position,
                            slot: self.slot_index,
                        },
                    );
                }
                continue;
            };
            r.credit -= bytes.len() as f64;
            for e in &entries {
                r.sent[j].insert(
                    (source, e.key),
                    Sent {
                        version,
                        trace: e.information.trace(),
                        position: e.position,
                        slot: self.slot_index + 1,
                    },
                );
            }
            let delivered = slot.link(i, j).is_some_and(|l| l.delivered);
            self.comm.push(CommEvent {
                t_ns: slot.t_ns,
                from: i,
                to: j,
                bytes: bytes.len(),
                kind: if source == i { "map" } else { "relay" },
                delivered,
            });
            self.stats.sent += 1;
            self.stats.bytes += bytes.len();
            if delivered {
                self.stats.delivered += 1;
                let h = mix(self.cfg.seed
                    ^ mix((slot.t_ns << 8)
                        ^ ((i as u64) << 4)
                        ^ j as u64
                        ^ u64::from(packet.seq) << 32));
                if self.cfg.corruption_rate > 0.0
                    && (h >> 11) as f64 / (1u64 << 53) as f64 >= 1.0 - self.cfg.corruption_rate
                {
                    let at = (h as usize) % bytes.len();
                    bytes[at] ^= 0x5A;
                }
                inbox[j].push(bytes);
            }
            if neighbours.len() == 1 && self.robots[i].credit < min_len {
                break;
            }
        }
        self.robots[i].next_neighbour = (start + k) % neighbours.len();
    }

    fn receive(&mut self, j: usize, bytes: &[u8]) {
        let Ok(p) = wire::decode(bytes) else {
            self.stats.corrupt += 1;
            return;
        };
        let s = usize::from(p.source);
        if s >= self.n || usize::from(p.sender) >= self.n {
            self.stats.corrupt += 1;
            return;
        }
        let r = &mut self.robots[j];
        if s == j {
            return;
        }
        r.bytes_from[s] += bytes.len();
        for e in p.landmarks {
            let newer = r.store[s].get(&e.key).is_none_or(|(v, _)| *v < p.version);
            if newer {
                r.store[s].insert(e.key, (p.version, e));
                r.dirty[s].insert(e.key);
            }
        }
    }

    fn name(&self, j: usize, local: u32) -> LandmarkRef {
        name_in(&self.robots[j], j, local)
    }

    /// Aligns (if needed) and fuses what robot `j` holds of source `s`.
    fn process(
        cfg: &TeamConfig,
        r: &mut RobotState,
        (j, s): (usize, usize),
        t_ns: u64,
        member: &mut dyn Member,
        out: &mut Processed,
    ) {
        let source_points: Vec<MapPoint> = r.store[s]
            .values()
            .filter_map(|(_, e)| {
                e.information.try_inverse().map(|c| MapPoint {
                    key: e.key,
                    tag_id: e.tag_id,
                    position: e.position,
                    covariance: symmetric(&c),
                })
            })
            .collect();
        // Without an alignment, try again only when a map has grown enough
        // ([`retry_alignment`]).
        let sizes = (source_points.len(), member.nav_size());
        let need_align = match r.link[s] {
            None => retry_alignment(sizes, r.tried[s]),
            Some(l) => {
                cfg.method == MergeMethod::Geometric
                    && cfg.known_frames.is_none()
                    && source_points.len() >= 2 * l.source_size
            }
        };
        let mut realigned = false;
        // The receiver's map, read once (an exact solve) for the alignment and the gating below;
        // nothing changes the filter until the fusion at the end.
        let mut nav_points: Option<Vec<MapPoint>> = None;
        // Landmarks imported from this source are not evidence about it.
        let evidence = |r: &RobotState, nav: &[MapPoint]| -> Vec<MapPoint> {
            nav.iter()
                .filter(|e| r.origin.get(&e.key).is_none_or(|o| o.0 != s))
                .copied()
                .collect()
        };
        // A re-alignment must also match as much as the current link on today's maps
        // ([`replaces`]).
        let better = |r: &RobotState, mine: &[MapPoint], l: &Link| {
            replaces(r.link[s].as_ref(), l, |x| match cfg.method {
                MergeMethod::Geometric => align::match_known(
                    mine,
                    &source_points,
                    &x.me_from_source,
                    &x.covariance,
                    &cfg.align,
                )
                .len(),
                MergeMethod::Id => 0,
            })
        };
        if need_align {
            r.tried[s] = Some(sizes);
            out.tries += 1;
            // Screened on the map as the filter stands (no solve): most attempts fail (pairs
            // that do not overlap yet), and only one that succeeds pays the exact read, on
            // which the alignment is then decided as before. A screen that aligns no better
            // than the current link counts as that outcome (the source's size is noted).
            let latest: Vec<MapPoint> = member
                .nav_map_latest()
                .iter()
                .map(MapEntry::point)
                .collect();
            let screen = evidence(r, &latest);
            match Self::align_to(cfg, (j, s), &screen, &source_points) {
                Some(l) if better(r, &screen, &l) => {
                    out.screened += 1;
                    nav_points = Some(member.nav_map().iter().map(MapEntry::point).collect());
                }
                Some(_) => {
                    if let Some(l) = r.link[s].as_mut() {
                        l.source_size = source_points.len();
                    }
                }
                None => {}
            }
        }
        // Set only by a screen that aligned.
        if let Some(nav) = nav_points.as_ref() {
            let mine = evidence(r, nav);
            if let Some(link) = Self::align_to(cfg, (j, s), &mine, &source_points) {
                if better(r, &mine, &link) {
                    out.found += 1;
                    let first = r.link[s].is_none();
                    r.link[s] = Some(link);
                    realigned = !first;
                    if first {
                        // Matches found by the alignment.
                        let matches = match cfg.method {
                            MergeMethod::Id => align::match_by_id(&mine, &source_points),
                            MergeMethod::Geometric => align::match_known(
                                &mine,
                                &source_points,
                                &link.me_from_source,
                                &link.covariance,
                                &cfg.align,
                            ),
                        };
                        let taken: BTreeSet<u32> = r.fused[s].values().map(|f| f.local).collect();
                        for (mine_key, src_key) in matches {
                            if taken.contains(&mine_key) {
                                continue;
                            }
                            r.fused[s].entry(src_key).or_insert(Fused {
                                local: mine_key,
                                term: None,
                                imported: false,
                            });
                        }
                    }
                } else if let Some(l) = r.link[s].as_mut() {
                    l.source_size = source_points.len();
                }
            }
        }
        let Some(link) = r.link[s] else {
            return;
        };
        let keys: Vec<u32> = if realigned {
            r.store[s].keys().copied().collect()
        } else {
            std::mem::take(&mut r.dirty[s]).into_iter().collect()
        };
        r.dirty[s].clear();
        let mut imported = 0;
        // The information a term adds, as the receiver sees it (aligned into its frame, with
        // the alignment's uncertainty).
        // (position z, covariance in the source's frame, covariance and information here).
        let term_of = |e: &LandmarkEntry| -> Option<Term> {
            let t = link.me_from_source;
            let z = t.transform_point(&e.position);
            let cov_s = e.information.try_inverse()?;
            let jt = transform_jacobian(&t, &e.position);
            let rot = t.rotation.to_rotation_matrix();
            let cov = symmetric(
                &(rot.matrix() * cov_s * rot.matrix().transpose()
                    + jt * link.covariance * jt.transpose()),
            );
            let info = cov.try_inverse().map(|m| symmetric(&m))?;
            Some(Term {
                z,
                cov_s,
                cov,
                info,
            })
        };
        // First pass: every new source landmark gets its local landmark (a match or an import),
        // gated against the receiver's landmarks of the same tag ids (read once).
        if nav_points.is_none() {
            let tags: BTreeSet<u32> = keys
                .iter()
                .filter(|k| !r.fused[s].contains_key(k))
                .filter_map(|k| r.store[s].get(k).map(|(_, e)| e.tag_id))
                .collect();
            if !tags.is_empty() {
                nav_points = Some(
                    member
                        .nav_map_of_tags(&tags)
                        .iter()
                        .map(MapEntry::point)
                        .collect(),
                );
            }
        }
        for &key in &keys {
            if r.fused[s].contains_key(&key) {
                continue;
            }
            let Some(&(_, e)) = r.store[s].get(&key) else {
                continue;
            };
            let t = link.me_from_source;
            let Some(Term { z, cov_s, cov, .. }) = term_of(&e) else {
                continue;
            };
            // A landmark arriving after the alignment: gate it against the map.
            let pts = nav_points.get_or_insert_with(Vec::new);
            let taken: BTreeSet<u32> = r.fused[s].values().map(|f| f.local).collect();
            let candidates: Vec<MapPoint> = pts
                .iter()
                .filter(|p| p.tag_id == e.tag_id && !taken.contains(&p.key))
                .filter(|p| r.origin.get(&p.key).is_none_or(|o| o.0 != s))
                .copied()
                .collect();
            let single = [MapPoint {
                key,
                tag_id: e.tag_id,
                position: e.position,
                covariance: cov_s,
            }];
            let m = match cfg.method {
                MergeMethod::Id => align::match_by_id(&candidates, &single),
                MergeMethod::Geometric => {
                    align::match_known(&candidates, &single, &t, &link.covariance, &cfg.align)
                }
            };
            if let Some(&(mine_key, _)) = m.first() {
                r.fused[s].insert(
                    key,
                    Fused {
                        local: mine_key,
                        term: None,
                        imported: false,
                    },
                );
            } else {
                let pose = t * Pose::new(e.rotation, e.position);
                let local = member.import(e.tag_id, pose);
                r.origin.insert(local, (s, key));
                r.fused[s].insert(
                    key,
                    Fused {
                        local,
                        term: None,
                        imported: true,
                    },
                );
                if let Some(p) = nav_points.as_mut() {
                    p.push(MapPoint {
                        key: local,
                        tag_id: e.tag_id,
                        position: z,
                        covariance: cov,
                    });
                }
                imported += 1;
            }
        }
        // Second pass: the terms. A summary carries per-landmark marginals, not the
        // cross-covariances between a source's landmarks (they share its drift and the
        // alignment). For m such estimates with any correlation, P ⪯ m·blockdiag(P_i)
        // (Cauchy–Schwarz), so each term on a landmark this robot has measured itself — those
        // couple to its pose and to each other — is fused with information Λ_i / m: never more
        // than the source knows. A landmark known only from the source couples to nothing else
        // here and keeps its full marginal. When m changes, every coupled term is re-weighted.
        let coupled: BTreeSet<u32> = r.fused[s]
            .iter()
            .filter(|(_, f)| member.observed(f.local))
            .map(|(k, _)| *k)
            .collect();
        let m = if cfg.conservative {
            coupled.len().max(1)
        } else {
            1
        };
        let mut keys: BTreeSet<u32> = keys.into_iter().collect();
        if coupled.len() != r.coupled[s] {
            r.coupled[s] = coupled.len();
            keys.extend(coupled.iter().copied());
        }
        let mut fusions = Vec::new();
        for key in keys {
            let Some(&(_, e)) = r.store[s].get(&key) else {
                continue;
            };
            let Some(Term { z, info, .. }) = term_of(&e) else {
                continue;
            };
            let info = if coupled.contains(&key) {
                info / m as f64
            } else {
                info
            };
            if let Some(f) = r.fused[s].get_mut(&key) {
                if let Some((z0, l0)) = f.term {
                    fusions.push(PositionFusion {
                        key: f.local,
                        position: z0,
                        information: -l0,
                    });
                }
                fusions.push(PositionFusion {
                    key: f.local,
                    position: z,
                    information: info,
                });
                f.term = Some((z, info));
            }
        }
        out.imported += imported;
        out.fused += fusions
            .iter()
            .filter(|f| f.information.trace() > 0.0)
            .count();
        if !fusions.is_empty() {
            member.fuse(&fusions);
        }
        // A merge record at the first alignment, at each re-alignment, and when the matched
        // landmarks have grown by half since the last record (each lists all matches so far).
        let matched = Self::recorded_pairs(r, j, s);
        let matched_now = matched.len();
        let last = r.recorded[s];
        // The first record of this pair (a record is the only place `recorded` is set).
        let first = last.is_none();
        let grew = last.is_some_and(|n| matched_now >= n + 2 && 2 * matched_now >= 3 * n);
        if (need_align && (realigned || first)) || grew {
            r.recorded[s] = Some(matched_now);
            let bytes = std::mem::take(&mut r.bytes_from[s]);
            out.merges.push(MergeEvent {
                t_ns,
                receiver: j,
                source: s,
                receiver_from_source: link.me_from_source,
                covariance: link.covariance,
                matched,
                imported: r.fused[s].values().filter(|f| f.imported).count(),
                bytes,
                held: r.store[s].keys().copied().collect(),
            });
        }
    }

    /// The correspondences robot `j` has established with source `s`, for a merge record: its
    /// matches (receiver side named by the robot that mapped the landmark), and the imports it
    /// has since observed itself (its detections associated to the imported landmark, so the
    /// landmark is in its own map under that key: the receiver side is `(j, local)`).
    fn recorded_pairs(r: &RobotState, j: usize, s: usize) -> Vec<(LandmarkRef, LandmarkRef)> {
        r.fused[s]
            .iter()
            .filter_map(|(&k, f)| {
                if !f.imported {
                    Some((name_in(r, j, f.local), (s, k)))
                } else if r.store[j].contains_key(&f.local) {
                    Some(((j, f.local), (s, k)))
                } else {
                    None
                }
            })
            .collect()
    }

    fn align_to(
        cfg: &TeamConfig,
        (j, s): (usize, usize),
        mine: &[MapPoint],
        source: &[MapPoint],
    ) -> Option<Link> {
        if let Some(frames) = &cfg.known_frames {
            let (wj, ws) = (frames.get(j)?, frames.get(s)?);
            return Some(Link {
                me_from_source: wj.inverse() * *ws,
                covariance: Matrix4::identity() * 1e-10,
                inliers: usize::MAX,
                source_size: source.len(),
            });
        }
        match cfg.method {
            MergeMethod::Geometric => {
                let a = align::align(mine, source, &cfg.align)?;
                Some(Link {
                    me_from_source: a.a_from_b,
                    covariance: a.covariance,
                    inliers: a.inliers,
                    source_size: source.len(),
                })
            }
            MergeMethod::Id => {
                let pairs = align::match_by_id(mine, source);
                if pairs.len() < cfg.align.min_inliers {
                    return None;
                }
                let by_key_a: BTreeMap<u32, &MapPoint> = mine.iter().map(|p| (p.key, p)).collect();
                let by_key_b: BTreeMap<u32, &MapPoint> =
                    source.iter().map(|p| (p.key, p)).collect();
                let (src, dst): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = pairs
                    .iter()
                    .filter_map(|(a, b)| {
                        Some((by_key_b.get(b)?.position, by_key_a.get(a)?.position))
                    })
                    .unzip();
                let t = align::umeyama_4dof(&src, &dst, &vec![1.0; src.len()])?;
                Some(Link {
                    me_from_source: t,
                    covariance: fit_covariance(&t, &src, &dst)?,
                    inliers: pairs.len(),
                    source_size: source.len(),
                })
            }
        }
    }

    /// Each robot's team at the end and `T_root_robot`: merges taken in order, the team with
    /// the lower-indexed root absorbing the other (so a team's frame is its first-named
    /// member's), with each pair's latest alignment estimate.
    pub fn frames(&self) -> Vec<(usize, Pose)> {
        let mut frame: Vec<(usize, Pose)> = (0..self.n).map(|i| (i, Pose::identity())).collect();
        for m in &self.merges {
            let (a, b) = (m.receiver, m.source);
            let Some(link) = self.robots[a].link[b] else {
                continue;
            };
            let (ra, ta) = frame[a];
            let (rb, tb) = frame[b];
            if ra == rb {
                continue;
            }
            // T_ra_rb = T_ra_a · T_a_b · T_rb_b⁻¹.
            let ra_rb = ta * link.me_from_source * tb.inverse();
            let (keep, moving, keep_from_moving) = if ra < rb {
                (ra, rb, ra_rb)
            } else {
                (rb, ra, ra_rb.inverse())
            };
            for f in &mut frame {
                if f.0 == moving {
                    *f = (keep, keep_from_moving * f.1);
                }
            }
        }
        frame
    }

    /// The merge events as written to merges.jsonl: robots `[a, b]` ordered so that the first
    /// is in the team whose frame survives (as [`Team::frames`] merges them), with `T_a_b` and
    /// pairs `[a side, b side]`.
    pub fn merge_records(&self) -> Vec<MergeRecordOut> {
        let mut root: Vec<usize> = (0..self.n).collect();
        let mut out = Vec::new();
        for m in &self.merges {
            let (j, s) = (m.receiver, m.source);
            let (rj, rs) = (root[j], root[s]);
            let forward = rj <= rs;
            if rj != rs {
                let (keep, moving) = if rj < rs { (rj, rs) } else { (rs, rj) };
                for r in &mut root {
                    if *r == moving {
                        *r = keep;
                    }
                }
            }
            out.push(if forward {
                MergeRecordOut {
                    t_ns: m.t_ns,
                    a: j,
                    b: s,
                    a_from_b: m.receiver_from_source,
                    matched: m.matched.clone(),
                    bytes: m.bytes,
                    received: m.held.iter().map(|&k| (s, k)).collect(),
                }
            } else {
                MergeRecordOut {
                    t_ns: m.t_ns,
                    a: s,
                    b: j,
                    a_from_b: m.receiver_from_source.inverse(),
                    matched: m.matched.iter().map(|(x, y)| (*y, *x)).collect(),
                    bytes: m.bytes,
                    received: m.held.iter().map(|&k| (s, k)).collect(),
                }
            });
        }
        out
    }

    /// Landmark equivalences known anywhere in the team: (a, b) pairs of named landmarks that
    /// are the same physical tag by some receiver's matching or import.
    pub fn equivalences(&self) -> Vec<(LandmarkRef, LandmarkRef)> {
        let mut out = Vec::new();
        for (j, r) in self.robots.iter().enumerate() {
            for (s, fused) in r.fused.iter().enumerate() {
                for (&k, f) in fused {
                    out.push((self.name(j, f.local), (s, k)));
                    out.push(((j, f.local), (s, k)));
                }
            }
        }
        out
    }

    /// Whether robot `j` has aligned `s`'s map.
    pub fn aligned(&self, j: usize, s: usize) -> bool {
        self.robots[j].link[s].is_some()
    }

    /// Source landmarks robot `j` holds of robot `s` (received, or its own when `j == s`).
    pub fn held(&self, j: usize, s: usize) -> usize {
        self.robots[j].store[s].len()
    }

    /// What robot `j` has fused of `s`: (source key, local key, information added).
    pub fn fused_terms(&self, j: usize, s: usize) -> Vec<(u32, u32, Option<Matrix3<f64>>)> {
        self.robots[j].fused[s]
            .iter()
            .map(|(&k, f)| (k, f.local, f.term.map(|t| t.1)))
            .collect()
    }
}

/// Whether an unaligned pair tries again: `(source landmarks held, receiver's map size)` now
/// against the last try. Only when either has grown by a tenth (at least one landmark): each
/// try reads the receiver's map exactly (O(map)) and runs RANSAC, and two robots that never
/// overlap would otherwise pay it every slot (team-8: most of a slot's time). The tries per
/// pair grow with the log of the maps, not with the slots.
pub(crate) fn retry_alignment(now: (usize, usize), last: Option<(usize, usize)>) -> bool {
    let grown = |now: usize, then: usize| now > then && 10 * now >= 11 * then;
    last.is_none_or(|(src, nav)| grown(now.0, src) || grown(now.1, nav))
}

#[cfg(test)]
#[path = "team_tests.rs"]
mod tests;
