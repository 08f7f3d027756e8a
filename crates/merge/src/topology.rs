//! `comm/links.csv` as the network topology of Dong & Luo: adjacency A(t) (1 where a packet was
//! delivered) and link strength D(t) ∈ [0, 1], one [`Slot`] per comm slot.
//!
//! Matrices are indexed `[(from, to)]` with robot indices in the order of [`Topology::robots`].
//! [`Topology::reachable`] answers the question a decentralised merge needs: whose information
//! can a robot hold by a given slot, counting relays over several hops but respecting time order.

use nalgebra::DMatrix;
use thiserror::Error;

use crate::RobotIndex;

/// One row of `comm/links.csv`: the link from one robot to another in one comm slot.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkRow {
    /// Slot time, nanoseconds.
    pub t_ns: u64,
    /// Transmitting robot's name.
    pub from: String,
    /// Receiving robot's name.
    pub to: String,
    /// Distance between the two robots, metres.
    pub range_m: f64,
    /// Link strength in [0, 1] (from range and loss).
    pub strength: f64,
    /// Whether the packet of this slot arrived.
    pub delivered: bool,
}

/// The state of one directed link in one slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkState {
    /// Distance between the two robots, metres.
    pub range_m: f64,
    /// Link strength in [0, 1].
    pub strength: f64,
    /// Whether the packet of this slot arrived.
    pub delivered: bool,
}

/// All links of one comm slot.
#[derive(Debug, Clone, PartialEq)]
pub struct Slot {
    /// Slot time, nanoseconds.
    pub t_ns: u64,
    /// `links[from][to]`; `None` where the file has no row for the pair.
    pub links: Vec<Vec<Option<LinkState>>>,
}

impl Slot {
    /// The link `from → to`, if the file has a row for it.
    pub fn link(&self, from: RobotIndex, to: RobotIndex) -> Option<&LinkState> {
        self.at(from.get(), to.get())
    }

    /// Whether a packet `from → to` arrived in this slot.
    pub fn delivered(&self, from: RobotIndex, to: RobotIndex) -> bool {
        self.link(from, to).is_some_and(|l| l.delivered)
    }

    /// Adjacency A: `A[(from, to)] = 1` where the link delivered, else 0.
    pub fn adjacency(&self) -> DMatrix<f64> {
        let n = self.links.len();
        DMatrix::from_fn(n, n, |i, j| {
            if self.at(i, j).is_some_and(|l| l.delivered) {
                1.0
            } else {
                0.0
            }
        })
    }

    /// Strength D: `D[(from, to)]` = the link's strength, 0 where there is no row.
    pub fn strength(&self) -> DMatrix<f64> {
        let n = self.links.len();
        DMatrix::from_fn(n, n, |i, j| self.at(i, j).map_or(0.0, |l| l.strength))
    }

    /// The link at matrix position `(i, j)`.
    fn at(&self, i: usize, j: usize) -> Option<&LinkState> {
        self.links.get(i)?.get(j)?.as_ref()
    }
}

/// What is wrong with a row of `comm/links.csv`.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TopologyError {
    /// More robots than a packet can name ([`crate::wire::MAX_ROBOTS`]: one byte each).
    #[error("{0} robots: a team has at most {max} (packets name robots in one byte)", max = crate::wire::MAX_ROBOTS)]
    TooManyRobots(usize),
    /// The robot list names a robot twice.
    #[error("robot `{0}` is listed twice")]
    DuplicateRobot(String),
    /// A row names a robot that is not in the robot list.
    #[error("links row {row}: unknown robot `{name}`")]
    UnknownRobot {
        /// 1-based data row number.
        row: usize,
        /// The unknown name.
        name: String,
    },
    /// A row links a robot to itself.
    #[error("links row {row}: self link `{name}` → `{name}`")]
    SelfLink {
        /// 1-based data row number.
        row: usize,
        /// The robot.
        name: String,
    },
    /// Strength is not a number in [0, 1].
    #[error("links row {row}: strength {strength} outside [0, 1]")]
    Strength {
        /// 1-based data row number.
        row: usize,
        /// The value found.
        strength: f64,
    },
    /// Range is NaN, infinite or negative.
    #[error("links row {row}: range {range_m} m is not a finite non-negative number")]
    Range {
        /// 1-based data row number.
        row: usize,
        /// The value found.
        range_m: f64,
    },
    /// The same directed pair appears twice in one slot.
    #[error("links row {row}: pair `{from}` → `{to}` appears twice at t = {t_ns} ns")]
    DuplicatePair {
        /// 1-based data row number.
        row: usize,
        /// Transmitter.
        from: String,
        /// Receiver.
        to: String,
        /// Slot time.
        t_ns: u64,
    },
    /// Time went backwards.
    #[error("links row {row}: time {t_ns} ns is before the previous row's {previous_ns} ns")]
    DecreasingTime {
        /// 1-based data row number.
        row: usize,
        /// This row's time.
        t_ns: u64,
        /// The previous row's time.
        previous_ns: u64,
    },
}

/// The network topology over a run: one [`Slot`] per distinct time in `comm/links.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Topology {
    /// Robot names; their positions are the indices used everywhere else.
    pub robots: Vec<String>,
    /// Slots in time order.
    pub slots: Vec<Slot>,
}

impl Topology {
    /// Groups `rows` (time non-decreasing) into slots.
    ///
    /// # Errors
    /// A [`TopologyError`] naming the first bad row (1-based data row number): unknown robot, self
    /// link, strength outside [0, 1], non-finite or negative range, a pair twice in one slot,
    /// decreasing time; or [`TopologyError::DuplicateRobot`] for a robot listed twice.
    pub fn new(robots: Vec<String>, rows: &[LinkRow]) -> Result<Self, TopologyError> {
        if robots.len() > crate::wire::MAX_ROBOTS {
            return Err(TopologyError::TooManyRobots(robots.len()));
        }
        for (i, name) in robots.iter().enumerate() {
            if robots[..i].contains(name) {
                return Err(TopologyError::DuplicateRobot(name.clone()));
            }
        }
        let n = robots.len();
        let index = |row: usize, name: &str| {
            robots
                .iter()
                .position(|r| r == name)
                .ok_or_else(|| TopologyError::UnknownRobot {
                    row,
                    name: name.to_owned(),
                })
        };
        let mut slots: Vec<Slot> = Vec::new();
        for (i, r) in rows.iter().enumerate() {
            let row = i + 1;
            let from = index(row, &r.from)?;
            let to = index(row, &r.to)?;
            if from == to {
                return Err(TopologyError::SelfLink {
                    row,
                    name: r.from.clone(),
                });
            }
            if !(0.0..=1.0).contains(&r.strength) {
                return Err(TopologyError::Strength {
                    row,
                    strength: r.strength,
                });
            }
            if !r.range_m.is_finite() || r.range_m < 0.0 {
                return Err(TopologyError::Range {
                    row,
                    range_m: r.range_m,
                });
            }
            match slots.last() {
                Some(last) if r.t_ns < last.t_ns => {
                    return Err(TopologyError::DecreasingTime {
                        row,
                        t_ns: r.t_ns,
                        previous_ns: last.t_ns,
                    });
                }
                Some(last) if r.t_ns == last.t_ns => {}
                _ => slots.push(Slot {
                    t_ns: r.t_ns,
                    links: vec![vec![None; n]; n],
                }),
            }
            let last = slots.len() - 1;
            let cell = &mut slots[last].links[from][to];
            if cell.is_some() {
                return Err(TopologyError::DuplicatePair {
                    row,
                    from: r.from.clone(),
                    to: r.to.clone(),
                    t_ns: r.t_ns,
                });
            }
            *cell = Some(LinkState {
                range_m: r.range_m,
                strength: r.strength,
                delivered: r.delivered,
            });
        }
        Ok(Self { robots, slots })
    }

    /// Median spacing between consecutive slots; `None` with fewer than two slots.
    pub fn slot_period_ns(&self) -> Option<u64> {
        let mut gaps: Vec<u64> = self
            .slots
            .windows(2)
            .map(|w| w[1].t_ns - w[0].t_ns)
            .collect();
        if gaps.is_empty() {
            return None;
        }
        gaps.sort_unstable();
        let m = gaps.len() / 2;
        Some(if gaps.len() % 2 == 1 {
            gaps[m]
        } else {
            // Midpoint without overflow.
            gaps[m - 1] + (gaps[m] - gaps[m - 1]) / 2
        })
    }

    /// Index of a robot by name.
    pub fn index_of(&self, robot: &str) -> Option<RobotIndex> {
        self.robots
            .iter()
            .position(|r| r == robot)
            .and_then(RobotIndex::new)
    }

    /// Time-respecting reachability through delivered links, over slots `0..=upto_slot` (clamped
    /// to the last slot): `reach[source][receiver]` is true when information `source` held before
    /// slot 0 can have arrived at `receiver` by the end of slot `upto_slot`.
    ///
    /// Every robot reaches itself. Information moves at most one hop per slot: what a robot learns
    /// in slot k it can forward from slot k + 1 on (a packet is composed before the slot's
    /// receptions), so A→B at slot 3 and B→C at slot 7 make A reach C from slot 7, while A→B and
    /// B→C both at slot 3 do not make A reach C at slot 3.
    pub fn reachable(&self, upto_slot: usize) -> Vec<Vec<bool>> {
        let n = self.robots.len();
        let mut reach: Vec<Vec<bool>> = (0..n).map(|s| (0..n).map(|r| r == s).collect()).collect();
        for slot in self.slots.iter().take(upto_slot.saturating_add(1)) {
            let before = reach.clone();
            for (src, row) in reach.iter_mut().enumerate() {
                for (relay, &known) in before[src].iter().enumerate() {
                    if !known {
                        continue;
                    }
                    for (to, cell) in row.iter_mut().enumerate() {
                        if slot.at(relay, to).is_some_and(|l| l.delivered) {
                            *cell = true;
                        }
                    }
                }
            }
        }
        reach
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("auv{i}")).collect()
    }

    fn row(t_ns: u64, from: usize, to: usize, delivered: bool) -> LinkRow {
        LinkRow {
            t_ns,
            from: format!("auv{from}"),
            to: format!("auv{to}"),
            range_m: 10.0,
            strength: 0.5,
            delivered,
        }
    }

    #[test]
    fn groups_rows_into_slots_with_a_and_d() {
        let mut rows = vec![
            row(100, 0, 1, true),
            row(100, 1, 0, false),
            row(200, 1, 2, true),
        ];
        rows[1].strength = 0.25;
        let topo = Topology::new(names(3), &rows).unwrap();
        assert_eq!(topo.slots.len(), 2);
        assert_eq!(topo.slots[0].t_ns, 100);
        let a = topo.slots[0].adjacency();
        let d = topo.slots[0].strength();
        assert_eq!(a[(0, 1)], 1.0);
        assert_eq!(a[(1, 0)], 0.0, "not delivered");
        assert_eq!(d[(1, 0)], 0.25, "strength is there even when not delivered");
        assert_eq!(d[(0, 2)], 0.0, "no row");
        let robot = |i| RobotIndex::new(i).unwrap();
        assert!(topo.slots[0].link(robot(0), robot(2)).is_none());
        assert!(topo.slots[1].link(robot(1), robot(2)).unwrap().delivered);
        assert_eq!(topo.index_of("auv2"), Some(robot(2)));
        assert_eq!(topo.index_of("auv9"), None);
    }

    #[test]
    fn empty_rows_give_no_slots() {
        let topo = Topology::new(names(2), &[]).unwrap();
        assert!(topo.slots.is_empty());
        assert_eq!(topo.slot_period_ns(), None);
        assert_eq!(
            topo.reachable(5),
            vec![vec![true, false], vec![false, true]]
        );
    }

    #[test]
    fn errors_name_the_row_and_problem() {
        let ok = row(100, 0, 1, true);
        let check = |bad: LinkRow, expected: &str| {
            let rows = vec![ok.clone(), bad];
            let err = Topology::new(names(2), &rows).unwrap_err();
            let msg = err.to_string();
            assert!(msg.contains("row 2") && msg.contains(expected), "{msg}");
        };
        let mut r = row(100, 0, 1, true);
        r.to = "ghost".into();
        check(r, "unknown robot `ghost`");
        check(row(100, 1, 1, true), "self link");
        let mut r = row(100, 1, 0, true);
        r.strength = 1.5;
        check(r, "strength 1.5");
        let mut r = row(100, 1, 0, true);
        r.strength = f64::NAN;
        check(r, "strength NaN");
        let mut r = row(100, 1, 0, true);
        r.range_m = f64::INFINITY;
        check(r, "range inf");
        check(row(100, 0, 1, false), "appears twice");
        check(row(50, 1, 0, true), "before the previous");
        // The same pair in the next slot is fine.
        Topology::new(names(2), &[ok.clone(), row(200, 0, 1, true)]).unwrap();
        assert_eq!(
            Topology::new(vec!["a".into(), "a".into()], &[]).unwrap_err(),
            TopologyError::DuplicateRobot("a".into())
        );
        // Packets name robots in one byte: 256 robots is a team, 257 is not.
        let many = |n: usize| (0..n).map(|i| format!("r{i}")).collect::<Vec<_>>();
        assert!(Topology::new(many(256), &[]).is_ok());
        let e = Topology::new(many(257), &[]).unwrap_err();
        assert_eq!(e, TopologyError::TooManyRobots(257));
        assert!(e.to_string().contains("at most 256"), "{e}");
    }

    #[test]
    fn slot_period_is_the_median_gap() {
        let ts = [0u64, 10, 20, 30, 100];
        let rows: Vec<_> = ts.iter().map(|&t| row(t, 0, 1, true)).collect();
        let topo = Topology::new(names(2), &rows).unwrap();
        assert_eq!(topo.slot_period_ns(), Some(10), "gaps 10,10,10,70");
        let rows: Vec<_> = [0u64, 10, 40].iter().map(|&t| row(t, 0, 1, true)).collect();
        let topo = Topology::new(names(2), &rows).unwrap();
        assert_eq!(topo.slot_period_ns(), Some(20), "gaps 10,30: midpoint");
    }

    #[test]
    fn reachability_respects_time_order() {
        // Slots 0..=7; A(0)→B(1) at slot 3, B→C(2) at slot 7; C→B at slot 1 (before B knew A).
        let mut rows = Vec::new();
        for k in 0..8u64 {
            rows.push(row(k * 10, 0, 1, k == 3));
            rows.push(row(k * 10, 1, 2, k == 7));
            rows.push(row(k * 10, 2, 1, k == 1));
        }
        let topo = Topology::new(names(3), &rows).unwrap();
        let r2 = topo.reachable(2);
        assert!(r2[2][1], "C reaches B at slot 1");
        assert!(!r2[0][1]);
        let r6 = topo.reachable(6);
        assert!(r6[0][1], "A reaches B from slot 3");
        assert!(!r6[0][2], "B has not yet sent to C");
        let r7 = topo.reachable(7);
        assert!(r7[0][2], "A reaches C from slot 7 via B");
        assert!(!r7[1][0] && !r7[2][0], "nothing flows back to A");
        assert!((0..3).all(|i| r7[i][i]));
        assert_eq!(topo.reachable(100), r7, "clamped to the last slot");
    }

    #[test]
    fn one_hop_per_slot() {
        let rows = vec![row(0, 0, 1, true), row(0, 1, 2, true), row(10, 1, 2, true)];
        let topo = Topology::new(names(3), &rows).unwrap();
        assert!(!topo.reachable(0)[0][2], "no relay within the same slot");
        assert!(topo.reachable(1)[0][2]);
        assert!(topo.reachable(0)[1][2]);
    }

    #[test]
    fn undelivered_links_carry_nothing() {
        let rows = vec![row(0, 0, 1, false), row(10, 0, 1, false)];
        let topo = Topology::new(names(2), &rows).unwrap();
        assert!(!topo.reachable(1)[0][1]);
    }
}
