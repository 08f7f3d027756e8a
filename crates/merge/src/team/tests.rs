//! The team against linear-Gaussian robots whose fused information can be checked exactly.

#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Matrix4, UnitQuaternion, Vector3};
use nekton_geom::Pose;
use nekton_seif::PositionFusion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::receive::{replaces, retry_alignment};
use super::*;
use crate::align;
use crate::topology::{LinkRow, Topology};

/// A navigation map in information form: key → (tag id, Λ, η).
type NavMap = BTreeMap<MapKey, (u32, Matrix3<f64>, Vector3<f64>)>;

/// A robot whose own map is fixed noisy measurements of true landmarks in its frame, and whose
/// navigation map is own information plus what was fused (information form, exact).
struct Fake {
    own: Vec<MapEntry>,
    /// The true landmark (index into the world's) of each own entry.
    truth: Vec<usize>,
    nav: NavMap,
    next: u32,
    /// Whether the robot still answers (a robot that stops reporting has no map to send).
    alive: bool,
    /// How often its navigation map was read exactly (a solve in a real filter).
    nav_reads: usize,
    /// How often its own map was read for a summary (a solve in a real filter).
    own_reads: usize,
    /// Whether its map "as the filter stands" ([`Member::nav_map_latest`]) is scrambled (so
    /// a screen on it fails while the exact map would align).
    stale: bool,
    /// Where its camera looked: a disc (centre, radius) in its map frame.
    looked: Option<([f64; 2], f64)>,
}

impl Fake {
    fn estimate(&self, key: MapKey) -> (Vector3<f64>, Matrix3<f64>) {
        let (_, l, eta) = self.nav[&key];
        let c = l.try_inverse().unwrap();
        (c * eta, l)
    }
}

impl Fake {
    fn exact_nav(&self) -> Vec<MapEntry> {
        self.nav
            .iter()
            .map(|(&key, &(tag_id, l, eta))| {
                let c = l.try_inverse().unwrap();
                MapEntry {
                    key,
                    tag_id,
                    pose: Pose::new(UnitQuaternion::identity(), c * eta),
                    position_cov: c,
                }
            })
            .collect()
    }
}

impl Member for Fake {
    fn own_map(&mut self) -> Vec<MapEntry> {
        self.own_reads += 1;
        if self.alive {
            self.own.clone()
        } else {
            Vec::new()
        }
    }
    fn nav_map(&mut self) -> Vec<MapEntry> {
        self.nav_reads += 1;
        self.exact_nav()
    }
    fn nav_map_latest(&mut self) -> Vec<MapEntry> {
        let mut map = self.exact_nav();
        if self.stale {
            for (k, e) in map.iter_mut().enumerate() {
                e.pose.translation.x += 7.0 * (k as f64 * 1.7).sin();
                e.pose.translation.y += 7.0 * (k as f64 * 2.3).cos();
            }
        }
        map
    }
    fn nav_size(&self) -> usize {
        self.nav.len()
    }
    fn import(&mut self, tag_id: u32, pose: Pose) -> MapKey {
        let key = MapKey(self.next);
        self.next += 1;
        let l = Matrix3::identity() * 1e-6;
        self.nav.insert(key, (tag_id, l, l * pose.translation));
        key
    }
    fn fuse(&mut self, fusions: &[PositionFusion]) {
        for f in fusions {
            if let Some(e) = self.nav.get_mut(&f.key) {
                e.1 += f.information;
                e.2 += f.information * f.position;
            }
        }
    }
    fn observed(&self, key: MapKey) -> bool {
        self.own.iter().any(|e| e.key == key)
    }
    fn retire(&mut self, key: MapKey) {
        self.nav.remove(&key);
    }
    fn had_in_view(&self, p: &Vector3<f64>, _until_ns: u64) -> bool {
        self.looked
            .is_some_and(|(c, r)| (p.x - c[0]).hypot(p.y - c[1]) < r)
    }
}

/// Robot `i` of a test team.
fn robot(i: usize) -> RobotIndex {
    RobotIndex::new(i).unwrap()
}

const SIGMA: f64 = 0.03;

/// A world of `n` tags (ids repeated 3×) on a 40 m square; robot r sees the tags within
/// `radius` of `centres[r]`, in its own frame `frames[r]`.
fn world(
    seed: u64,
    n: usize,
    centres: &[[f64; 2]],
    radius: f64,
    frames: &[Pose],
) -> (Vec<Fake>, Vec<Vector3<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let truth: Vec<Vector3<f64>> = (0..n)
        .map(|_| {
            Vector3::new(
                rng.random_range(-20.0..20.0),
                rng.random_range(-20.0..20.0),
                -10.0 + rng.random_range(-0.3..0.3),
            )
        })
        .collect();
    let fakes = centres
        .iter()
        .zip(frames)
        .map(|(c, world_from_map)| {
            let mut own = Vec::new();
            let mut seen = Vec::new();
            let mut nav = BTreeMap::new();
            for (t, p) in truth.iter().enumerate() {
                if (p.x - c[0]).hypot(p.y - c[1]) > radius {
                    continue;
                }
                let noise = Vector3::new(
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                    rng.random_range(-1.0..1.0),
                ) * SIGMA;
                let z = world_from_map.inverse().transform_point(p) + noise;
                let key = MapKey(u32::try_from(own.len()).unwrap());
                let cov = Matrix3::identity() * SIGMA * SIGMA;
                own.push(MapEntry {
                    key,
                    tag_id: u32::try_from(t % (n / 3)).unwrap(),
                    pose: Pose::new(UnitQuaternion::identity(), z),
                    position_cov: cov,
                });
                let l = cov.try_inverse().unwrap();
                nav.insert(key, (u32::try_from(t % (n / 3)).unwrap(), l, l * z));
                seen.push(t);
            }
            let next = u32::try_from(own.len()).unwrap();
            Fake {
                own,
                truth: seen,
                nav,
                next,
                alive: true,
                nav_reads: 0,
                own_reads: 0,
                stale: false,
                looked: None,
            }
        })
        .collect();
    (fakes, truth)
}

fn frame(x: f64, y: f64, yaw_deg: f64) -> Pose {
    Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians()),
        Vector3::new(x, y, 0.0),
    )
}

/// Slots every second; `delivered(slot, from, to)`.
fn topology(
    n: usize,
    slots: usize,
    delivered: &dyn Fn(usize, usize, usize) -> Option<bool>,
) -> Topology {
    let names: Vec<String> = (0..n).map(|i| format!("auv{i}")).collect();
    let mut rows = Vec::new();
    for k in 0..slots {
        for a in 0..n {
            for b in 0..n {
                if a == b {
                    continue;
                }
                if let Some(d) = delivered(k, a, b) {
                    rows.push(LinkRow {
                        t_ns: k as u64 * 1_000_000_000,
                        from: names[a].clone(),
                        to: names[b].clone(),
                        range_m: 10.0,
                        strength: 0.9,
                        delivered: d,
                    });
                }
            }
        }
    }
    Topology::new(names, &rows).unwrap()
}

fn run(team: &mut Team, topo: &Topology, fakes: &mut [Fake], stop: Option<(usize, usize)>) {
    for (k, slot) in topo.slots.iter().enumerate() {
        if let Some((robot, at)) = stop
            && k == at
        {
            fakes[robot].alive = false;
        }
        let mut members: Vec<&mut dyn Member> =
            fakes.iter_mut().map(|f| f as &mut dyn Member).collect();
        team.slot(slot, &mut members);
    }
}

/// [`run`] with each robot on a `Team` of its own (one process per robot): every slot,
/// [`Team::node_send`] for every robot, the delivered packets handed over, then
/// [`Team::node_receive`].
fn run_apart(nodes: &mut [Team], topo: &Topology, fakes: &mut [Fake]) {
    for slot in &topo.slots {
        let mut inbox: Vec<Vec<Vec<u8>>> = vec![Vec::new(); fakes.len()];
        for (i, (node, fake)) in nodes.iter_mut().zip(fakes.iter_mut()).enumerate() {
            for p in node.node_send(robot(i), slot, fake) {
                if p.delivered {
                    inbox[p.to.get()].push(p.bytes);
                }
            }
        }
        for (i, (node, fake)) in nodes.iter_mut().zip(fakes.iter_mut()).enumerate() {
            node.node_receive(robot(i), slot, fake, &inbox[i]);
        }
    }
}

fn cfg() -> TeamConfig {
    TeamConfig {
        summary_period_ns: 5_000_000_000,
        ..TeamConfig::default()
    }
}

/// [`cfg`] with links wide enough that every summary travels whole in one message.
fn wide_cfg() -> TeamConfig {
    TeamConfig {
        bandwidth_bps: 64_000.0,
        max_message_bytes: 1500,
        ..cfg()
    }
}

/// The settings of the information-exact checks: known frames, every summary fits, no fusion
/// noise, and plain fusion (the fakes' landmarks are independent: the marginals are the whole
/// story).
fn exact_cfg(frames: &[Pose]) -> TeamConfig {
    TeamConfig {
        known_frames: Some(frames.to_vec()),
        bandwidth_bps: 64_000.0,
        max_message_bytes: 1500,
        fusion_sigma_m: 0.0,
        conservative: false,
        ..cfg()
    }
}

/// Known frames, every packet delivered, a large budget: each shared landmark's fused estimate
/// is exactly the central (information-weighted) combination of both robots' measurements, and
/// 100 slots of repeated exchanges add nothing beyond it.
#[test]
fn decentral_equals_central_and_nothing_is_counted_twice() {
    let frames = [frame(-5.0, 0.0, 0.0), frame(5.0, 2.0, 30.0)];
    let (mut fakes, _) = world(1, 120, &[[-4.0, 0.0], [4.0, 0.0]], 9.0, &frames);
    let topo = topology(2, 100, &|_, _, _| Some(true));
    let mut team = Team::new(2, exact_cfg(&frames));
    let before: Vec<Fake> = fakes
        .iter()
        .map(|f| Fake {
            own: f.own.clone(),
            truth: f.truth.clone(),
            nav: f.nav.clone(),
            next: f.next,
            alive: true,
            nav_reads: 0,
            own_reads: 0,
            stale: false,
            looked: None,
        })
        .collect();
    run(&mut team, &topo, &mut fakes, None);
    assert!(team.aligned(robot(0), robot(1)) && team.aligned(robot(1), robot(0)));
    let b_from_a = frames[1].inverse() * frames[0];
    let mut shared = 0;
    for FusedTerm {
        source: src_key,
        local,
        ..
    } in team.fused_terms(robot(1), robot(0))
    {
        let a = &before[0].own[src_key.0 as usize];
        let za = b_from_a.transform_point(&a.pose.translation);
        let la = a.position_cov.try_inverse().unwrap();
        let (est, info) = fakes[1].estimate(local);
        let (l0, eta0) = before[1].nav.get(&local).map_or(
            (Matrix3::identity() * 1e-6, Matrix3::identity() * 1e-6 * za),
            |e| (e.1, e.2),
        );
        let central_info = l0 + la;
        let central = central_info.try_inverse().unwrap() * (eta0 + la * za);
        // Within the wire's quantisation (covariance 0.6%, position 1 mm).
        assert!(
            (info - central_info).norm() <= 1e-2 * central_info.norm(),
            "landmark {local}: information {info} vs central {central_info}"
        );
        assert!(
            (est - central).norm() < 1e-3,
            "landmark {local}: {est} vs central {central}"
        );
        if before[1].nav.contains_key(&local) {
            shared += 1;
        }
    }
    assert!(shared >= 5, "{shared} shared landmarks");
    assert!(
        team.stats.fused > team.fused_terms(robot(1), robot(0)).len(),
        "summaries were re-sent and re-fused"
    );
}

/// Three robots in a line, A–B–C: B hears A and C in every slot, A and C are never in contact
/// (no link between them), so each end gets the other's information only relayed by B. Known
/// frames, every packet delivered, a large budget, independent landmarks: at every robot, each
/// landmark's fused estimate is exactly the central (information-weighted) combination of all
/// three robots' measurements of that physical landmark, each counted once — A's reaching C
/// over B, B's own directly — and 100 slots of repeated and relayed exchanges add nothing
/// beyond it. Every physical landmark is one local landmark (none split, none merged wrongly).
#[test]
fn relayed_information_is_counted_once_with_three_robots_in_a_line() {
    let frames = [
        frame(-6.0, 0.0, 0.0),
        frame(0.0, 1.0, 25.0),
        frame(6.0, -1.0, -35.0),
    ];
    let (mut fakes, _) = world(6, 210, &[[-4.0, 0.0], [0.0, 0.0], [4.0, 0.0]], 8.0, &frames);
    let topo = topology(3, 100, &|_, a, b| (a.abs_diff(b) == 1).then_some(true));
    let mut team = Team::new(3, exact_cfg(&frames));
    let before: Vec<NavMap> = fakes.iter().map(|f| f.nav.clone()).collect();
    run(&mut team, &topo, &mut fakes, None);
    assert!(
        team.comm
            .iter()
            .all(|c| c.from.get().abs_diff(c.to.get()) == 1),
        "A and C never exchange a packet"
    );
    assert!(
        team.comm
            .iter()
            .any(|c| c.kind == PacketKind::Relay && c.from == robot(1) && c.to == robot(2))
            && team
                .comm
                .iter()
                .any(|c| c.kind == PacketKind::Relay && c.from == robot(1) && c.to == robot(0)),
        "B relays both ways"
    );
    // Within the wire's quantisation (covariance 0.6%, position 1 mm), as in the two-robot test.
    const INFO_REL: f64 = 1e-2;
    const POS_M: f64 = 1e-3;
    let mut by_three = 0;
    for j in 0..3 {
        // Per local landmark: the sources' terms fused on it (source, its key).
        let mut terms: BTreeMap<MapKey, Vec<(usize, MapKey)>> = BTreeMap::new();
        for s in (0..3).filter(|&s| s != j) {
            for FusedTerm {
                source: src_key,
                local,
                information: info,
            } in team.fused_terms(robot(j), robot(s))
            {
                assert!(
                    info.is_some(),
                    "robot {j}: source {s} key {src_key} not fused"
                );
                terms.entry(local).or_default().push((s, src_key));
            }
        }
        let far = 2 - j;
        if j != 1 {
            assert!(
                team.fused_terms(robot(j), robot(far)).len() >= fakes[far].own.len() * 9 / 10,
                "robot {j} fused {} of the far end's {} landmarks (relayed)",
                team.fused_terms(robot(j), robot(far)).len(),
                fakes[far].own.len()
            );
        }
        let mut local_of_truth: BTreeMap<usize, MapKey> = BTreeMap::new();
        for (&local, sources) in &terms {
            // Which physical landmark each term and the local landmark are.
            let truths: Vec<usize> = sources
                .iter()
                .map(|&(s, k)| fakes[s].truth[k.0 as usize])
                .chain(
                    ((local.0 as usize) < fakes[j].own.len())
                        .then(|| fakes[j].truth[local.0 as usize]),
                )
                .collect();
            assert!(
                truths.iter().all(|t| *t == truths[0]),
                "robot {j}, landmark {local}: terms of different landmarks {truths:?}"
            );
            assert!(
                local_of_truth.insert(truths[0], local).is_none(),
                "robot {j}: landmark {} split into two local landmarks",
                truths[0]
            );
            for own_local in 0..u32::try_from(fakes[j].own.len()).unwrap() {
                if fakes[j].truth[own_local as usize] == truths[0] {
                    assert_eq!(
                        MapKey(own_local),
                        local,
                        "robot {j}: its own landmark duplicated"
                    );
                }
            }
            // The central combination: the receiver's own information (or the import's weak
            // prior) plus each source's measurement, once.
            let measured: Vec<(Vector3<f64>, Matrix3<f64>)> = sources
                .iter()
                .map(|&(s, k)| {
                    let e = &fakes[s].own[k.0 as usize];
                    let z = (frames[j].inverse() * frames[s]).transform_point(&e.pose.translation);
                    (z, e.position_cov.try_inverse().unwrap())
                })
                .collect();
            // An import's weak prior sits at the importing source's position; 1e-6 against
            // ~1e3 of each measurement, it moves the mean by nanometres whichever it was.
            let (mut central_info, mut eta) = before[j].get(&local).map_or_else(
                || {
                    let l0 = Matrix3::identity() * 1e-6;
                    (l0, l0 * measured[0].0)
                },
                |e| (e.1, e.2),
            );
            for (z, l) in &measured {
                central_info += l;
                eta += l * z;
            }
            let central = central_info.try_inverse().unwrap() * eta;
            let (est, info) = fakes[j].estimate(local);
            assert!(
                (info - central_info).norm() <= INFO_REL * central_info.norm(),
                "robot {j}, landmark {local} ({} sources): information {info} vs central \
                 {central_info}",
                sources.len()
            );
            assert!(
                (est - central).norm() < POS_M,
                "robot {j}, landmark {local}: {est} vs central {central}"
            );
            if sources.len() == 2 && before[j].contains_key(&local) {
                by_three += 1;
            }
        }
    }
    // Landmarks all three measured, checked at each robot: the relayed case is exercised.
    assert!(by_three >= 15, "{by_three} landmarks measured by all three");
    let terms: usize = (0..3)
        .flat_map(|j| (0..3).filter(move |&s| s != j).map(move |s| (j, s)))
        .map(|(j, s)| team.fused_terms(robot(j), robot(s)).len())
        .sum();
    assert!(
        team.stats.fused > terms,
        "summaries were re-sent (and relayed) and re-fused: {} fusions for {terms} terms",
        team.stats.fused
    );
}

/// Unknown frames, repeated ids: the geometric merge finds the alignment and correct matches;
/// trusting ids gives wrong ones.
#[test]
fn geometric_merge_beats_trusting_ids() {
    let frames = [frame(-3.0, -1.0, 0.0), frame(4.0, 3.0, 70.0)];
    let mut precision = [0.0; 2];
    for (m, method) in [MergeMethod::Geometric, MergeMethod::Id]
        .into_iter()
        .enumerate()
    {
        let (mut fakes, _) = world(2, 180, &[[-4.0, 0.0], [4.0, 0.0]], 10.0, &frames);
        let truth_a: Vec<Vector3<f64>> = fakes[0]
            .own
            .iter()
            .map(|e| frames[0].transform_point(&e.pose.translation))
            .collect();
        let truth_b: Vec<Vector3<f64>> = fakes[1]
            .own
            .iter()
            .map(|e| frames[1].transform_point(&e.pose.translation))
            .collect();
        let topo = topology(2, 200, &|_, _, _| Some(true));
        let mut team = Team::new(2, TeamConfig { method, ..cfg() });
        run(&mut team, &topo, &mut fakes, None);
        let (mut pairs, mut good) = (0, 0);
        for rec in team.merge_records() {
            for (LandmarkRef { robot: ra, key: ka }, LandmarkRef { robot: rb, key: kb }) in
                rec.matched
            {
                let pa = if ra == robot(0) {
                    truth_a[ka.0 as usize]
                } else {
                    truth_b[ka.0 as usize]
                };
                let pb = if rb == robot(0) {
                    truth_a[kb.0 as usize]
                } else {
                    truth_b[kb.0 as usize]
                };
                pairs += 1;
                if (pa - pb).norm() < 0.3 {
                    good += 1;
                }
            }
        }
        assert!(pairs > 0, "{method:?}: no matches");
        if method == MergeMethod::Geometric {
            let st = team.stats;
            assert!(st.links_checked >= 2, "{st:?}");
            assert_eq!((st.links_revoked, st.matches_refuted), (0, 0), "{st:?}");
        }
        precision[m] = f64::from(good) / f64::from(pairs);
    }
    assert!(precision[0] >= 0.95, "geometric precision {}", precision[0]);
    assert!(
        precision[1] < precision[0] - 0.1,
        "id precision {} vs geometric {}",
        precision[1],
        precision[0]
    );
}

/// No delivered packet: no merge, nothing fused, each robot alone.
#[test]
fn zero_delivery_means_no_merge() {
    let frames = [frame(0.0, 0.0, 0.0), frame(2.0, 0.0, 10.0)];
    let (mut fakes, _) = world(3, 120, &[[-2.0, 0.0], [2.0, 0.0]], 9.0, &frames);
    let nav0 = fakes[0].nav.clone();
    let topo = topology(2, 60, &|_, _, _| Some(false));
    let mut team = Team::new(2, cfg());
    run(&mut team, &topo, &mut fakes, None);
    assert!(team.stats.sent > 0);
    assert_eq!(team.stats.delivered, 0);
    assert!(team.merges.is_empty());
    assert_eq!(team.stats.fused, 0);
    assert_eq!(fakes[0].nav, nav0);
    assert!(team.comm.iter().all(|c| !c.delivered));
}

/// Half the packets lost: merges still happen, later than without loss; corrupted packets are
/// dropped and counted, and change nothing.
#[test]
fn loss_delays_and_corruption_is_dropped() {
    let frames = [frame(0.0, 0.0, 0.0), frame(3.0, 1.0, -40.0)];
    // The slot at which robot 1 first holds 90% of robot 0's map, and the counters.
    let exchange = |loss: bool, corruption: f64| {
        let (mut fakes, _) = world(4, 150, &[[-3.0, 0.0], [3.0, 0.0]], 10.0, &frames);
        let want = fakes[0].own.len() * 9 / 10;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let pattern: Vec<bool> = (0..400).map(|_| !loss || rng.random_bool(0.5)).collect();
        let topo = topology(2, 200, &|k, a, _| Some(pattern[2 * k + a]));
        let mut team = Team::new(
            2,
            TeamConfig {
                corruption_rate: corruption,
                seed: 5,
                ..cfg()
            },
        );
        let mut done = None;
        for (k, slot) in topo.slots.iter().enumerate() {
            let mut members: Vec<&mut dyn Member> =
                fakes.iter_mut().map(|f| f as &mut dyn Member).collect();
            team.slot(slot, &mut members);
            if done.is_none() && team.held(robot(1), robot(0)) >= want {
                done = Some(k);
            }
        }
        (done, team.merges.len(), team.stats)
    };
    let (lossless, m0, s0) = exchange(false, 0.0);
    let (lossy, m1, s1) = exchange(true, 0.0);
    let (_, m2, s2) = exchange(false, 0.3);
    let (lossless, lossy) = (lossless.unwrap(), lossy.unwrap());
    assert!(m0 > 0 && m1 > 0 && m2 > 0, "merges {m0} {m1} {m2}");
    assert!(
        lossy > lossless,
        "90% of the map after {lossy} slots with loss vs {lossless}"
    );
    assert_eq!(s0.corrupt, 0);
    assert_eq!(s1.corrupt, 0);
    assert!(s1.delivered < s1.sent);
    assert!(
        s2.corrupt > s2.delivered / 5 && s2.corrupt < s2.delivered / 2,
        "{s2:?}"
    );
}

/// A meets B early, B meets C late, A and C never: C gets A's map through B (relayed, still
/// named by A) and aligns it; and when B stops reporting, A and C go on.
#[test]
fn information_travels_over_several_hops() {
    let frames = [
        frame(-6.0, 0.0, 0.0),
        frame(0.0, 0.0, 20.0),
        frame(6.0, 0.0, -30.0),
    ];
    let (mut fakes, _) = world(5, 210, &[[-5.0, 0.0], [0.0, 0.0], [5.0, 0.0]], 8.0, &frames);
    let topo = topology(3, 240, &|k, a, b| {
        let ab = (a.min(b), a.max(b));
        match ab {
            (0, 1) if k < 120 => Some(true),
            (1, 2) if k >= 120 => Some(true),
            _ => None,
        }
    });
    let mut team = Team::new(
        3,
        TeamConfig {
            known_frames: Some(frames.to_vec()),
            ..cfg()
        },
    );
    run(&mut team, &topo, &mut fakes, None);
    assert!(
        team.comm
            .iter()
            .all(|c| (c.from.get(), c.to.get()) != (0, 2) && (c.from.get(), c.to.get()) != (2, 0))
    );
    assert!(
        team.held(robot(2), robot(0)) >= fakes[0].own.len() / 2,
        "C holds {} of A's {}",
        team.held(robot(2), robot(0)),
        fakes[0].own.len()
    );
    assert!(team.aligned(robot(2), robot(0)));
    assert!(
        team.comm
            .iter()
            .any(|c| c.kind == PacketKind::Relay && c.from == robot(1) && c.to == robot(2))
    );
    // One team, in A's frame.
    let f = team.frames();
    assert!(f.iter().all(|t| t.root == robot(0)), "{f:?}");
    // The root's frame is known exactly; the others carry their alignments' uncertainty.
    assert_eq!(f[0].covariance, Matrix4::zeros());
    assert!(f[2].covariance[(0, 0)] > 0.0 && f[2].covariance[(3, 3)] > 0.0);
    let c_in_a = f[2].root_from_me;
    let expect = frames[0].inverse() * frames[2];
    assert!((c_in_a.translation - expect.translation).norm() < 1e-6);

    // B stops reporting after slot 30 (no new summaries): A and C go on and merge.
    let (mut fakes, _) = world(5, 210, &[[-5.0, 0.0], [0.0, 0.0], [5.0, 0.0]], 8.0, &frames);
    let all = topology(3, 120, &|_, _, _| Some(true));
    let mut team = Team::new(
        3,
        TeamConfig {
            known_frames: Some(frames.to_vec()),
            ..cfg()
        },
    );
    run(&mut team, &all, &mut fakes, Some((1, 30)));
    assert!(team.aligned(robot(0), robot(2)) && team.aligned(robot(2), robot(0)));
    assert!(
        team.fused_terms(robot(0), robot(2))
            .iter()
            .all(|t| t.information.is_some())
    );
}

/// Conservative fusion: a source's terms on landmarks the receiver measured itself share the
/// weight 1/m (m of them), whatever order they arrived in; landmarks known only from the source
/// keep their full marginal.
#[test]
fn coupled_terms_share_one_weight_and_imports_keep_theirs() {
    let frames = [frame(-5.0, 0.0, 0.0), frame(5.0, 2.0, 30.0)];
    let (mut fakes, _) = world(1, 120, &[[-4.0, 0.0], [4.0, 0.0]], 9.0, &frames);
    let topo = topology(2, 60, &|_, _, _| Some(true));
    let mut team = Team::new(
        2,
        TeamConfig {
            known_frames: Some(frames.to_vec()),
            fusion_sigma_m: 0.0,
            ..cfg()
        },
    );
    let own_b = u32::try_from(fakes[1].own.len()).unwrap();
    let sent = fakes[0].own.clone();
    run(&mut team, &topo, &mut fakes, None);
    let terms = team.fused_terms(robot(1), robot(0));
    let m = terms.iter().filter(|t| t.local.0 < own_b).count();
    assert!(m >= 5, "{m} shared landmarks");
    assert!(terms.len() > m, "some landmarks imported");
    for FusedTerm {
        source: src_key,
        local,
        information: info,
    } in terms
    {
        let la = sent[src_key.0 as usize].position_cov.try_inverse().unwrap();
        let want = if local.0 < own_b { la / m as f64 } else { la };
        let info = info.unwrap();
        assert!(
            (info.trace() - want.trace()).abs() <= 1e-2 * want.trace(),
            "landmark {local}: trace {} vs {}",
            info.trace(),
            want.trace()
        );
    }
}

/// An unaligned pair whose maps grow by one landmark a slot tries the alignment (an exact read
/// of the receiver's map) a logarithmic number of times, not every slot, and always tries
/// first and after a tenth's growth.
#[test]
fn an_unaligned_pair_retries_only_when_a_map_grew_by_a_tenth() {
    assert!(retry_alignment((0, 0), None));
    assert!(!retry_alignment((5, 50), Some((5, 50))));
    assert!(retry_alignment((6, 50), Some((5, 50))));
    assert!(!retry_alignment((10, 54), Some((10, 50))));
    assert!(retry_alignment((10, 55), Some((10, 50))));
    let mut last = None;
    let mut tries = 0;
    for n in 1..=2000 {
        let now = (n, 2 * n);
        if retry_alignment(now, last) {
            tries += 1;
            last = Some(now);
        }
    }
    // 1..10 one by one, then ×1.1 steps up to 2000: about 10 + ln(200)/ln(1.1) = 66.
    assert!((40..=80).contains(&tries), "{tries} tries over 2000 slots");
}

/// An alignment attempt screens on the map as the filter stands and reads the exact map only
/// when the screen aligns: robots whose maps do not overlap try many times and never read it;
/// overlapping robots align after one exact read per alignment found; a screen that fails
/// (here: a scrambled latest map) makes no alignment even though the exact map would align.
#[test]
fn an_alignment_attempt_reads_the_exact_map_only_when_its_screen_aligns() {
    let frames = [frame(-5.0, 0.0, 0.0), frame(5.0, 2.0, 30.0)];
    let all = |_: usize, _: usize, _: usize| Some(true);
    // Apart: no shared tag, no alignment, no exact read.
    let (mut fakes, _) = world(5, 300, &[[-14.0, -14.0], [14.0, 14.0]], 6.0, &frames);
    let topo = topology(2, 60, &all);
    let mut team = Team::new(2, cfg());
    run(&mut team, &topo, &mut fakes, None);
    assert!(team.stats.alignment_tries >= 2, "{:?}", team.stats);
    assert_eq!(team.stats.alignments_found, 0);
    assert_eq!(fakes[0].nav_reads + fakes[1].nav_reads, 0);
    // Overlapping: the latest map is the exact one here, so every attempt the screen passes
    // is an alignment found; the attempts before the maps overlapped enough fail on it.
    let (mut fakes, _) = world(1, 120, &[[-4.0, 0.0], [4.0, 0.0]], 9.0, &frames);
    let mut team = Team::new(2, cfg());
    run(&mut team, &topo, &mut fakes, None);
    assert!(team.aligned(robot(0), robot(1)) && team.aligned(robot(1), robot(0)));
    let st = team.stats;
    assert!(st.alignments_found >= 2, "{st:?}");
    assert_eq!(st.alignments_found, st.alignments_screened, "{st:?}");
    assert!(st.alignment_tries > st.alignments_screened, "{st:?}");
    // A screen that cannot align stops the attempt before the exact read.
    let (mut fakes, _) = world(1, 120, &[[-4.0, 0.0], [4.0, 0.0]], 9.0, &frames);
    for f in &mut fakes {
        f.stale = true;
    }
    let mut team = Team::new(2, cfg());
    run(&mut team, &topo, &mut fakes, None);
    assert!(!team.aligned(robot(0), robot(1)) && !team.aligned(robot(1), robot(0)));
    assert!(team.stats.alignment_tries >= 2);
    assert_eq!(team.stats.alignments_screened, 0);
    assert_eq!(fakes[0].nav_reads + fakes[1].nav_reads, 0);
}

/// A re-alignment replaces a link only if it has more inliers than the link had when found and
/// matches at least as many landmarks as the link on today's maps (counted only when the first
/// test passes). On an overlapping pair the true link matches far more landmarks than a
/// hypothesis rotated half a turn, so such a hypothesis cannot move the map however small the
/// link's first count; the true transform found again does replace it.
#[test]
fn a_realignment_must_match_as_much_as_the_link_on_todays_maps() {
    let link = |inliers| Link {
        me_from_source: Pose::identity(),
        covariance: Matrix4::identity() * 1e-6,
        inliers,
        source_size: 10,
    };
    let by_inliers = |l: &Link| l.inliers;
    assert!(replaces(None, &link(3), |_| unreachable!()));
    assert!(!replaces(Some(&link(4)), &link(4), |_| unreachable!()));
    assert!(replaces(Some(&link(3)), &link(4), by_inliers));
    assert!(!replaces(Some(&link(3)), &link(4), |l| 10 - l.inliers));

    let frames = [frame(-3.0, -1.0, 0.0), frame(4.0, 3.0, 70.0)];
    let (mut fakes, _) = world(2, 180, &[[-4.0, 0.0], [4.0, 0.0]], 10.0, &frames);
    let mine: Vec<MapPoint> = fakes[0].own_map().iter().map(MapEntry::point).collect();
    let source: Vec<MapPoint> = fakes[1].own_map().iter().map(MapEntry::point).collect();
    let matches = |l: &Link| {
        align::match_known(
            &mine,
            &source,
            &l.me_from_source,
            &l.covariance,
            &cfg().align,
        )
        .len()
    };
    let truth = Link {
        me_from_source: frames[0].inverse() * frames[1],
        ..link(3)
    };
    let half_turn = Link {
        me_from_source: frame(0.0, 0.0, 174.0) * truth.me_from_source,
        ..link(4)
    };
    let (good, bad) = (matches(&truth), matches(&half_turn));
    assert!(
        good >= 10 && bad < good,
        "{good} matches under the truth, {bad} rotated"
    );
    assert!(!replaces(Some(&truth), &half_turn, matches));
    assert!(replaces(
        Some(&truth),
        &Link {
            inliers: 5,
            ..truth
        },
        matches
    ));
}

/// A team of more robots than a packet can name is a caller's bug, caught before any packet.
#[test]
#[should_panic(expected = "257 robots")]
fn a_team_of_257_robots_is_refused() {
    let _ = Team::new(257, TeamConfig::default());
}

/// Each robot on a `Team` of its own (one process per robot: [`Team::node_send`] for every
/// robot, the delivered packets handed over, then [`Team::node_receive`]) gives exactly what
/// one team gives: the same fused navigation maps, merge records, frames, equivalences and
/// packets, with three robots, lossy links, corruption and geometric alignment.
#[test]
fn robots_run_apart_give_what_one_team_gives() {
    let frames = [
        frame(-3.0, -1.0, 0.0),
        frame(4.0, 3.0, 70.0),
        frame(0.0, 6.0, -40.0),
    ];
    let centres = [[-4.0, 0.0], [4.0, 0.0], [0.0, 5.0]];
    let topo = topology(3, 150, &|k, a, b| Some((k + 2 * a + b) % 3 != 0));
    let config = TeamConfig {
        corruption_rate: 0.1,
        seed: 7,
        ..cfg()
    };
    let (mut together, _) = world(4, 180, &centres, 10.0, &frames);
    let mut team = Team::new(3, config.clone());
    run(&mut team, &topo, &mut together, None);

    let (mut apart, _) = world(4, 180, &centres, 10.0, &frames);
    let mut nodes: Vec<Team> = (0..3).map(|_| Team::new(3, config.clone())).collect();
    run_apart(&mut nodes, &topo, &mut apart);
    assert!(team.merges.len() >= 2, "{} merges", team.merges.len());
    for (a, b) in together.iter().zip(&apart) {
        assert_eq!(a.nav, b.nav);
    }
    let parts: Vec<NodePart> = (0..3).map(|i| nodes[i].node_part(robot(i))).collect();
    let assembled = Team::from_parts(3, config, &parts);
    assert_eq!(assembled.merges, team.merge_records());
    assert_eq!(assembled.frames, team.frames());
    assert_eq!(assembled.equivalences, team.equivalences());
    assert_eq!(assembled.comm, team.comm);
    assert_eq!(assembled.stats, team.stats);
    // A robot whose process died contributes nothing, and the others' records stand.
    let without = Team::from_parts(3, cfg(), &parts[..2]);
    assert!(without.comm.iter().all(|c| c.from != robot(2)));
    let kept: usize = parts[..2].iter().map(|p| p.merges.len()).sum();
    assert_eq!(without.merges.len(), kept);
    assert!(kept < team.merges.len(), "robot 2 aligned nothing");
}

/// The summary period grows with the own map beyond `summary_landmarks`, in proportion, up to
/// its cap; below, it is `summary_period_ns`.
#[test]
fn the_summary_period_grows_in_proportion_to_the_own_map_up_to_its_cap() {
    let cfg = TeamConfig {
        summary_period_ns: 5_000_000_000,
        summary_landmarks: 500,
        max_summary_period_ns: 20_000_000_000,
        ..TeamConfig::default()
    };
    assert_eq!(cfg.summary_period_for(0), 5_000_000_000);
    assert_eq!(cfg.summary_period_for(500), 5_000_000_000);
    assert_eq!(cfg.summary_period_for(1000), 10_000_000_000);
    assert_eq!(cfg.summary_period_for(1500), 15_000_000_000);
    assert_eq!(cfg.summary_period_for(4000), 20_000_000_000);
    assert_eq!(cfg.summary_period_for(usize::MAX), 20_000_000_000);
    let mut last = 0;
    for n in (0..5000).step_by(37) {
        let p = cfg.summary_period_for(n);
        assert!(p >= last, "{n} landmarks: {p} ns after {last} ns");
        last = p;
    }
    // A cap below the base period leaves the base period.
    let capped = TeamConfig {
        max_summary_period_ns: 1,
        ..cfg
    };
    assert_eq!(capped.summary_period_for(4000), 5_000_000_000);
}

/// In a team, each robot reads its own map as often as its own map's size asks: a robot with
/// 3 000 landmarks every 15 s (at 1 000 landmarks a period of 5 s), one with a few dozen every
/// 5 s, on the same slots; and a robot run apart (`nekton node`) reads as often.
#[test]
fn a_large_own_map_is_summarised_less_often_than_a_small_one() {
    let frames = [frame(0.0, 0.0, 0.0), frame(1.0, 0.0, 5.0)];
    // Robot 1 keeps only its first 40 landmarks.
    let robots = || {
        let (mut fakes, _) = world(11, 3000, &[[0.0, 0.0], [0.0, 0.0]], 40.0, &frames);
        fakes[1].own.truncate(40);
        fakes[1].truth.truncate(40);
        fakes
    };
    let mut fakes = robots();
    let cfg = TeamConfig {
        summary_period_ns: 5_000_000_000,
        summary_landmarks: 1000,
        max_summary_period_ns: 20_000_000_000,
        ..TeamConfig::default()
    };
    let topo = topology(2, 61, &|_, _, _| Some(true));
    let mut team = Team::new(2, cfg.clone());
    run(&mut team, &topo, &mut fakes, None);
    assert!(
        fakes[0].own.len() > 2500,
        "{} landmarks",
        fakes[0].own.len()
    );
    // Slots at 0..=60 s: the large map at 0, 15, 30, 45 and 60 s (its first read is at
    // 3 000 landmarks already), the small one every 5 s.
    assert_eq!(fakes[0].own_reads, 5);
    assert_eq!(fakes[1].own_reads, 13);
    assert_eq!(team.stats.summaries, 18);

    // The same robots, each on a team of its own (one process per robot).
    let mut apart = robots();
    let mut nodes: Vec<Team> = (0..2).map(|_| Team::new(2, cfg.clone())).collect();
    run_apart(&mut nodes, &topo, &mut apart);
    assert_eq!(apart[0].own_reads, 5);
    assert_eq!(apart[1].own_reads, 13);
}

/// A strip of tags four rows deep at 1.5 m spacing, map frame = world, column `c` at x = 1.5 c:
/// ids repeat every four columns over columns 0..8 and 14..18 and are unique elsewhere. Robot
/// 0 sees columns 0..=10, robot 1 at first 14..18: disjoint, but a shift of twelve columns puts
/// robot 1's four periodic columns exactly on robot 0's 2..6.
fn strip_robot(columns: std::ops::Range<i32>) -> Fake {
    let mut fake = Fake {
        own: Vec::new(),
        truth: Vec::new(),
        nav: BTreeMap::new(),
        next: 0,
        alive: true,
        nav_reads: 0,
        own_reads: 0,
        stale: false,
        looked: None,
    };
    strip_extend(&mut fake, columns);
    fake
}

/// Adds the strip's columns `columns` to a robot's own map (and its navigation map).
fn strip_extend(fake: &mut Fake, columns: std::ops::Range<i32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(u64::try_from(columns.start).unwrap());
    for c in columns {
        for row in 0..4 {
            let periodic = (0..8).contains(&c) || (14..18).contains(&c);
            let tag_id = u32::try_from(if periodic {
                c.rem_euclid(4) * 4 + row
            } else {
                100 + 4 * c + row
            })
            .unwrap();
            let noise = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * 0.01;
            let z = Vector3::new(1.5 * f64::from(c), 1.5 * f64::from(row), -10.0) + noise;
            // After any imports' keys, as a filter hands them out.
            let key = MapKey(fake.next);
            fake.next += 1;
            let cov = Matrix3::identity() * 1e-4;
            fake.own.push(MapEntry {
                key,
                tag_id,
                pose: Pose::new(UnitQuaternion::identity(), z),
                position_cov: cov,
            });
            let l = cov.try_inverse().unwrap();
            fake.nav.insert(key, (tag_id, l, l * z));
            fake.truth.push(usize::try_from(c * 4 + row).unwrap());
        }
    }
}

/// A false alignment that got through (the ambiguity and chance tests off, so four periodic
/// columns of ids matched twelve columns away are taken for an overlap) is revoked when the
/// source's map grows into columns whose ids the shift puts on the receiver's other tags:
/// every term of the source taken back exactly (each robot's navigation map is its own
/// information again, to 1e-9), every import retired, revocation records written, and the
/// team split again, both ways round; and not aligned again on the same evidence.
#[test]
fn a_link_the_grown_maps_contradict_is_revoked_and_its_imports_retracted() {
    let permissive = TeamConfig {
        align: AlignConfig {
            ambiguity_ratio: f64::INFINITY,
            max_chance: f64::INFINITY,
            ..AlignConfig::default()
        },
        ..wide_cfg()
    };
    let mut fakes = [strip_robot(0..11), strip_robot(14..18)];
    let topo = topology(2, 60, &|_, _, _| Some(true));
    let mut team = Team::new(2, permissive);
    for (k, slot) in topo.slots.iter().enumerate() {
        if k == 20 {
            // The false link stands: robot 1's map moved twelve columns (18 m) onto robot 0's.
            assert!(team.aligned(robot(0), robot(1)), "{:?}", team.stats);
            let first = &team.merges[0];
            let x = if first.receiver == robot(0) {
                -18.0
            } else {
                18.0
            };
            let t = first.receiver_from_source.translation;
            assert!((t - Vector3::new(x, 0.0, 0.0)).norm() < 0.05, "{t}");
            assert!(fakes[1].nav.len() > fakes[1].own.len(), "imports");
            assert_eq!(team.stats.links_revoked, 0);
            strip_extend(&mut fakes[1], 18..24);
        }
        let mut members: Vec<&mut dyn Member> =
            fakes.iter_mut().map(|f| f as &mut dyn Member).collect();
        team.slot(slot, &mut members);
    }
    let st = team.stats;
    assert_eq!(st.links_revoked, 2, "{st:?}");
    assert!(st.imports_retired > 0, "{st:?}");
    assert!(!team.aligned(robot(0), robot(1)) && !team.aligned(robot(1), robot(0)));
    for (i, fake) in fakes.iter().enumerate() {
        assert_eq!(fake.nav.len(), fake.own.len(), "robot {i}: imports retired");
        for e in &fake.own {
            let (_, l, eta) = fake.nav[&e.key];
            let l0 = e.position_cov.try_inverse().unwrap();
            assert!((l - l0).norm() <= 1e-9 * l0.norm(), "robot {i} {}", e.key);
            assert!(
                (eta - l0 * e.pose.translation).norm() <= 1e-9 * (l0 * e.pose.translation).norm()
            );
        }
    }
    let records = team.merge_records();
    assert_eq!(records.iter().filter(|r| r.revoked).count(), 2);
    assert!(standing(&team.merges).iter().all(|s| !s));
    for (i, f) in team.frames().iter().enumerate() {
        assert_eq!(f.root, robot(i), "robot {i} is in its own frame again");
    }
    assert!(team.equivalences().is_empty());
}

/// Under a true link, a match whose landmark the receiver's own map later moves away (1.2 m,
/// about 80 σ, beyond the 1 m miss radius) is undone at the next check: its term taken back,
/// and the source's landmark gated again without that candidate (here imported, the only
/// other option). The link stands.
#[test]
fn a_match_the_own_map_later_refutes_is_undone() {
    let mut fakes = [strip_robot(0..11), strip_robot(6..14)];
    let topo = topology(2, 60, &|_, _, _| Some(true));
    let mut team = Team::new(2, wide_cfg());
    // Robot 0's landmark at column 9, row 0 (key 36), and robot 1's (key 12).
    let (moved, theirs) = (MapKey(36), MapKey(12));
    assert_eq!(fakes[0].own[36].tag_id, fakes[1].own[12].tag_id);
    for (k, slot) in topo.slots.iter().enumerate() {
        if k == 20 {
            assert!(team.aligned(robot(0), robot(1)), "{:?}", team.stats);
            let terms = team.fused_terms(robot(0), robot(1));
            let term = terms.iter().find(|t| t.source == theirs).unwrap();
            assert_eq!(term.local, moved);
            let f = &mut fakes[0];
            let delta = Vector3::new(0.0, -1.2, 0.0);
            f.own[36].pose.translation += delta;
            let l0 = f.own[36].position_cov.try_inverse().unwrap();
            f.nav.get_mut(&moved).unwrap().2 += l0 * delta;
            strip_extend(f, 11..13);
        }
        let mut members: Vec<&mut dyn Member> =
            fakes.iter_mut().map(|f| f as &mut dyn Member).collect();
        team.slot(slot, &mut members);
    }
    let st = team.stats;
    assert_eq!(st.links_revoked, 0, "{st:?}");
    assert!(st.matches_refuted >= 1, "{st:?}");
    assert!(team.aligned(robot(0), robot(1)));
    let terms = team.fused_terms(robot(0), robot(1));
    let term = terms.iter().find(|t| t.source == theirs).unwrap();
    assert_ne!(
        term.local, moved,
        "gated again, not onto the refuted landmark"
    );
    let (_, l, _) = fakes[0].nav[&moved];
    let l0 = fakes[0].own[36].position_cov.try_inverse().unwrap();
    assert!(
        (l - l0).norm() <= 1e-9 * l0.norm(),
        "only robot 0's own information is left on it"
    );
}

/// Negative evidence from where the camera looked: a false link that puts the source's map
/// onto the receiver's surveyed disc, where it mapped no tag at those places (random tags: no
/// conflict), is revoked on the misses alone; the receiver that keeps no record of where it
/// looked keeps the link.
#[test]
fn a_link_that_puts_landmarks_where_the_receiver_looked_and_saw_none_is_revoked() {
    let frames = [frame(0.0, 0.0, 0.0), frame(0.0, 0.0, 0.0)];
    let mut revoked = Vec::new();
    for looked in [Some(([-4.0, 0.0], 9.0)), None] {
        let (mut fakes, _) = world(5, 150, &[[-4.0, 0.0], [4.0, 0.0]], 9.0, &frames);
        fakes[0].looked = looked;
        let topo = topology(2, 40, &|_, _, _| Some(true));
        let mut team = Team::new(2, wide_cfg());
        for (k, slot) in topo.slots.iter().enumerate() {
            if k == 10 {
                // A false link for robot 0: robot 1's map turned a quarter and moved 8 m, onto
                // robot 0's own disc; checked at the next slot that brings robot 1's landmarks.
                let r = &mut team.robots[robot(0)];
                r.link[robot(1)] = Some(Link {
                    me_from_source: frame(-8.0, 1.0, 90.0),
                    covariance: Matrix4::identity() * 1e-6,
                    inliers: 4,
                    source_size: r.store[robot(1)].len(),
                });
                r.verified[robot(1)] = None;
                r.dirty[robot(1)].extend(r.store[robot(1)].keys().copied());
            }
            let mut members: Vec<&mut dyn Member> =
                fakes.iter_mut().map(|f| f as &mut dyn Member).collect();
            team.slot(slot, &mut members);
        }
        revoked.push(team.stats.links_revoked);
    }
    assert_eq!(
        revoked,
        [1, 0],
        "with and without the record of where it looked"
    );
}

/// A landmark the receiver does not know the place of (σ 100 m: an import whose source's terms
/// were taken back keeps only the new-landmark prior) is no candidate for a source's landmark
/// of its id: a χ² gate over its covariance passes a tag of that id anywhere. Robot 1's map
/// grows by a column after the (true) alignment; robot 0 holds such a landmark with the id of
/// one of its tags 57 m away, and imports that tag instead of matching it.
#[test]
fn a_landmark_with_no_information_is_never_matched() {
    let mut fakes = [strip_robot(0..11), strip_robot(6..14)];
    let topo = topology(2, 120, &|_, _, _| Some(true));
    let mut team = Team::new(2, wide_cfg());
    // Robot 1's column 18, row 0 (its own entries 0–31 are columns 6–13): id 100 + 4 · 18.
    let tag_id = 172;
    let lost = MapKey(1000);
    let mut theirs = None;
    for (k, slot) in topo.slots.iter().enumerate() {
        if k == 20 {
            assert!(team.aligned(robot(0), robot(1)), "{:?}", team.stats);
            let l = Matrix3::identity() * 1e-4;
            fakes[0]
                .nav
                .insert(lost, (tag_id, l, l * Vector3::new(-30.0, 0.0, -10.0)));
            strip_extend(&mut fakes[1], 18..19);
            assert_eq!(fakes[1].own[32].tag_id, tag_id);
            theirs = Some(fakes[1].own[32].key);
        }
        let mut members: Vec<&mut dyn Member> =
            fakes.iter_mut().map(|f| f as &mut dyn Member).collect();
        team.slot(slot, &mut members);
    }
    let terms = team.fused_terms(robot(0), robot(1));
    let term = terms.iter().find(|t| Some(t.source) == theirs).unwrap();
    assert_ne!(
        term.local, lost,
        "imported, not matched onto the lost landmark"
    );
    assert!(
        !fakes[0].own.iter().any(|e| e.key == term.local),
        "an import"
    );
    assert_eq!(team.stats.links_revoked, 0);
}
