//! The central reference (`nekton run --mode central`): one joint EKF over every robot and one
//! shared map, fed every robot's measurements as if all data reached one computer at once. The
//! robots start in a common frame (known initial poses; robot 0's map frame), so the map needs
//! no alignment and each landmark exists once, whichever robot saw it first. Results are
//! written in that common frame, with one merges.jsonl record per other robot at its first
//! frame (the known T, no matched pairs) so that readers put every robot in robot 0's frame.
//!
//! With a `formation.enabled` scenario the robots' motions are coupled through the network as in
//! Dong & Luo (eqs. 2, 7, 8): robot k's velocity command carries γ Σ_j A_kj D_kj (p_j − p_k −
//! o_kj). The IMU already measures the motion that results, so the coupling adds what the
//! controller implies about the robots' relative positions: the formation error e_kj = p_j − p_k
//! − o_kj is driven back to zero at rate γ D_kj, so after each slot with a delivered link j → k,
//! p_j − p_k = o_kj holds up to a spread σ (`--coupling-sigma`). It enters the joint filter as a
//! relative-position factor with information D / (σ² · max(1, 1/(γ Δt))) on the horizontal
//! positions, once per pair and slot whichever directions were delivered, D the strongest
//! delivered link's strength (`pair_strengths`; Δt the slot period; the second factor stops
//! slots shorter than the controller's time constant 1/γ from counting one formation error many
//! times). Neighbours' means and covariances thereby enter each robot's estimate through A·D,
//! as in eqs. 7–8.
//! `--no-coupling` runs the same filter without the factor (the uncoupled baseline).
//!
//! Robots are stepped one after another between slots: a robot's motion and measurements touch
//! only its own block and the map, so the order does not change the posterior (tested in
//! `crates/seif/tests/joint.rs`). Data association runs per robot against the joint map.

use std::time::Instant;

use nalgebra::{Matrix2, Matrix3, Vector2};
use nekton_dataset::{DatasetDir, LandmarkKey, MapLandmarkRow, MergeRecord, Nanos, TagId};
use nekton_geom::Pose;
use nekton_merge::RobotIndex;
use nekton_merge::topology::{Slot, Topology};
use nekton_scenario::Scenario;
use nekton_seif::stepper::{self, Stepper};
use nekton_seif::{Backend, Ekf};

use crate::association::{Associator, KeyBook};
use crate::input::RobotData;
use crate::observer::Observer;
use crate::options::RunOptions;
use crate::team::{TeamOutcome, known_frames, read_topology, robot_outcome};
use crate::text::count;

/// The formation coupling the scenario flies.
#[derive(Debug, Clone, PartialEq)]
struct Coupling {
    /// Each robot's formation offset, horizontal, in the common frame.
    offsets: Vec<Vector2<f64>>,
    /// Controller gain γ, 1/s.
    gain: f64,
}

/// What central mode needs from the dataset besides each robot's data.
pub struct CentralInput {
    /// T_C_M of each robot's map frame in the common frame C (robot 0's map frame).
    common_from_map: Vec<Pose>,
    topology: Option<Topology>,
    coupling: Option<Coupling>,
}

impl CentralInput {
    /// Reads the robots' starts, `comm/links.csv` (with two or more robots) and the formation.
    pub fn read(ds: &DatasetDir, scenario: Option<&Scenario>) -> crate::Result<Self> {
        let world_from_map = known_frames(ds, scenario)?;
        let common_from_world = world_from_map[0].inverse();
        let common_from_map: Vec<Pose> = world_from_map
            .iter()
            .map(|w| common_from_world * *w)
            .collect();
        let topology = if ds.robots().len() > 1 {
            Some(read_topology(ds)?)
        } else {
            None
        };
        let coupling = scenario.filter(|s| s.formation.enabled).map(|s| {
            let rot = common_from_world.rotation.to_rotation_matrix();
            let offsets = ds
                .robots()
                .iter()
                .map(|name| {
                    let o = s
                        .robots
                        .iter()
                        .find(|r| &r.name == name)
                        .and_then(|r| r.formation_offset_m)
                        .unwrap_or([0.0; 3]);
                    (rot * nalgebra::Vector3::new(o[0], o[1], 0.0)).xy()
                })
                .collect();
            Coupling {
                offsets,
                gain: s.formation.gain,
            }
        });
        Ok(Self {
            common_from_map,
            topology,
            coupling,
        })
    }
}

/// The formation factors of one slot: one per unordered pair `(k, j)`, `k < j`, with a packet
/// delivered in either direction, weighted by the strongest delivered link, max(A_kj D_kj,
/// A_jk D_jk).
///
/// Once per pair: a delivery j → k (k's controller hears j) and k → j (j's hears k) both say the
/// same thing, that after the slot p_j − p_k = o_kj up to the formation's spread σ. That spread
/// is how tightly the controllers hold the pair, not a noise that two packets average down, so
/// the second delivery is not a second measurement of the relative position (adding the factor
/// per direction counted it twice: twice the information on ~80% of pairs at 10% loss).
///
/// Weighted by the max: with one direction delivered, the factor is that link's, as before;
/// with both, the pair is held at least as tightly as by its stronger link alone, and no more
/// than one link's worth of information enters. D is a function of range and so usually the
/// same both ways, where max, mean and either one agree; the mean over both directions
/// (counting an undelivered one as 0) would instead halve a one-way pair's weight.
///
/// `n` is the slot's robot count, at most [`nekton_merge::wire::MAX_ROBOTS`] (a [`Topology`]
/// holds no more).
fn pair_strengths(slot: &Slot, n: usize) -> Vec<(RobotIndex, RobotIndex, f64)> {
    let mut out = Vec::new();
    for k in RobotIndex::first(n) {
        for j in RobotIndex::first(n).skip(k.get() + 1) {
            let strength = [(j, k), (k, j)]
                .iter()
                .filter_map(|&(from, to)| slot.link(from, to))
                .filter(|l| l.delivered)
                .map(|l| l.strength)
                .fold(0.0, f64::max);
            if strength > 0.0 {
                out.push((k, j, strength));
            }
        }
    }
    out
}

/// Runs every robot in one joint filter over the data.
pub fn run_central(
    data: &[RobotData],
    opts: &RunOptions,
    tag_size: f64,
    input: &CentralInput,
    deadline: Option<Instant>,
    observer: &dyn Observer,
) -> crate::Result<TeamOutcome> {
    // RunOptions::validate refuses it, with the field's name.
    if opts.roi {
        return Err(crate::Error::BadInput(
            "roi is not available with mode central (use decentral or alone)".into(),
        ));
    }
    let robots: Vec<_> = data
        .iter()
        .zip(&input.common_from_map)
        .map(|(d, c)| {
            let (mut nav, p0) =
                stepper::initial_state(&d.first_imu, d.depth.first().map(|x| x.1), &d.cfg);
            nav.p = c.rotation * nav.p + c.translation;
            nav.v = c.rotation * nav.v;
            nav.q = c.rotation * nav.q;
            (nav, p0)
        })
        .collect();
    let mut joint = Ekf::joint(&robots);
    let mut steppers: Vec<Stepper<'_>> = data
        .iter()
        .map(|d| {
            let mut s = Stepper::new(d.cfg.imu, &d.imu, &d.depth, &d.times);
            if let Some(deadline) = deadline {
                s.set_deadline(deadline);
            }
            s
        })
        .collect();
    let mut assocs: Vec<Associator> = data
        .iter()
        .map(|d| Associator::new(&d.name, opts, d.cfg.noise.corner_px, tag_size))
        .collect();
    let mut book = KeyBook::default();
    let mut advance = |joint: &mut Ekf, book: &mut KeyBook, until: u64| {
        for (k, d) in data.iter().enumerate() {
            joint.select(k);
            let assoc = &mut assocs[k];
            // The joint map's keys, lent to this robot's associator.
            let mut observe = |i: usize, b: &mut dyn Backend| {
                let (t, dets) = &d.per_frame[i];
                assoc.observe(book, &d.rig, *t, dets, b)
            };
            steppers[k].step_until(
                joint,
                &d.rig,
                &d.cfg,
                until,
                &|f| observer.progress(&d.name, f),
                &mut observe,
            );
        }
    };
    let mut team_ms = Vec::new();
    let mut factors = 0usize;
    let coupling = input.coupling.as_ref().filter(|_| opts.coupling);
    if let Some(topology) = &input.topology {
        let slot_s = topology.slot_period_ns().map_or(1.0, |p| p as f64 * 1e-9);
        for slot in &topology.slots {
            advance(&mut joint, &mut book, slot.t_ns);
            if deadline.is_some_and(|d| Instant::now() >= d) {
                break;
            }
            let Some(c) = coupling else { continue };
            let start = Instant::now();
            let inflation = (1.0 / (c.gain * slot_s)).max(1.0);
            let var = opts.coupling_sigma_m.powi(2) * inflation;
            for (k, j, strength) in pair_strengths(slot, data.len()) {
                let info = Matrix2::identity() * (strength / var);
                let (k, j) = (k.get(), j.get());
                joint.relative_position(k, j, c.offsets[j] - c.offsets[k], &info);
                factors += 1;
            }
            team_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    advance(&mut joint, &mut book, u64::MAX);
    for d in data {
        observer.done(&d.name);
    }

    let names: Vec<&str> = data.iter().map(|d| d.name.as_str()).collect();
    let mut map = Vec::new();
    let mut owned = vec![0usize; data.len()];
    for (key, pose, cov) in joint.landmarks() {
        // Every key came from one robot's associator ([`KeyBook::add`] with its name).
        let owner = book
            .owner_of(key)
            .ok_or_else(|| crate::team::unbooked(key))?
            .to_owned();
        let i = names
            .iter()
            .position(|n| *n == owner)
            .ok_or_else(|| crate::team::unbooked(key))?;
        owned[i] += 1;
        let c: Matrix3<f64> = cov.fixed_view::<3, 3>(0, 0).into_owned();
        map.push(MapLandmarkRow {
            landmark_key: LandmarkKey {
                robot: owner,
                index: key.0,
            },
            tag_id: TagId(book.tag_of(key).ok_or_else(|| crate::team::unbooked(key))?),
            world_from_tag: pose.to_isometry(),
            position_variance: nalgebra::Vector3::new(c[(0, 0)], c[(1, 1)], c[(2, 2)]),
        });
    }
    let mut outcomes = Vec::new();
    // One filter for every robot: its solver counts are reported once, with robot 0.
    let failures = crate::team::SolverCounts::of(&joint);
    // One filter in the world frame: every robot's frame is its own, known exactly.
    for ((i, (step, mut assoc)), me) in steppers
        .into_iter()
        .zip(assocs)
        .enumerate()
        .zip(RobotIndex::first(names.len()))
    {
        let report = step.finish();
        outcomes.push(robot_outcome(
            names[i],
            &report,
            None,
            &nekton_merge::team::TeamFrame::own(me),
            &mut assoc,
            None,
            owned[i],
            if i == 0 {
                failures
            } else {
                crate::team::SolverCounts::default()
            },
            observer,
        ));
    }
    let coupling_line = match (&input.coupling, opts.coupling) {
        (None, _) => "no formation in the scenario".to_owned(),
        (Some(_), false) => "formation coupling ignored (--no-coupling)".to_owned(),
        (Some(c), true) => format!(
            "{} (σ {} m, γ {} 1/s)",
            count(factors, "formation factor"),
            opts.coupling_sigma_m,
            c.gain
        ),
    };
    let lines = vec![format!(
        "central: one joint EKF over {}, {}; {coupling_line}",
        count(data.len(), "robot"),
        count(map.len(), "landmark")
    )];
    // Every robot is in robot 0's frame from the start: one frame-join record per other robot
    // at its first frame, with the known T and no matched pairs (nothing was matched or sent).
    let merges = data
        .iter()
        .enumerate()
        .skip(1)
        .map(|(k, d)| MergeRecord {
            timestamp: Nanos(d.times.first().copied().unwrap_or(0)),
            robots: [names[0].to_owned(), names[k].to_owned()],
            matched: Vec::new(),
            a_from_b: input.common_from_map[k].to_isometry(),
            bytes: 0,
            received: Vec::new(),
            revoked: false,
        })
        .collect();
    Ok(TeamOutcome {
        robots: outcomes,
        map,
        merges,
        comm: Vec::new(),
        team_ms,
        lines,
    })
}

#[cfg(test)]
mod tests {
    use nekton_merge::topology::LinkState;

    use super::*;

    /// A slot of `n` robots with `links` (from, to, strength, delivered).
    fn slot(n: usize, links: &[(usize, usize, f64, bool)]) -> Slot {
        let mut m = vec![vec![None; n]; n];
        for &(from, to, strength, delivered) in links {
            m[from][to] = Some(LinkState {
                range_m: 10.0,
                strength,
                delivered,
            });
        }
        Slot { t_ns: 0, links: m }
    }

    /// [`pair_strengths`] with plain indices.
    fn pairs(slot: &Slot, n: usize) -> Vec<(usize, usize, f64)> {
        pair_strengths(slot, n)
            .into_iter()
            .map(|(k, j, s)| (k.get(), j.get(), s))
            .collect()
    }

    /// Both directions delivered: one factor for the pair, at the stronger link's weight; one
    /// direction: that link's; none delivered, or no strength: none.
    #[test]
    fn one_formation_factor_per_pair_and_slot() {
        let s = slot(
            4,
            &[
                (0, 1, 0.6, true),
                (1, 0, 0.8, true),
                (2, 1, 0.5, true),
                (1, 2, 0.9, false),
                (0, 2, 0.7, false),
                (2, 0, 0.7, false),
                (3, 0, 0.0, true),
                (2, 3, 0.4, true),
            ],
        );
        assert_eq!(pairs(&s, 4), vec![(0, 1, 0.8), (1, 2, 0.5), (2, 3, 0.4)]);
        // Symmetric strength, both delivered: the weight of one link, not two.
        let s = slot(2, &[(0, 1, 0.9, true), (1, 0, 0.9, true)]);
        assert_eq!(pairs(&s, 2), vec![(0, 1, 0.9)]);
    }
}
