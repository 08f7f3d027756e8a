//! Records: each robot's team frame at the end, the merge records of merges.jsonl and the
//! landmark equivalences across the team.

use nalgebra::{Matrix3, Matrix4};
use nekton_geom::{MapKey, UnionFind};

use super::*;
use crate::frame::{Chain, TeamFrame};

impl Team {
    /// Each robot's team at the end, `T_root_robot` and that frame's covariance: the merges
    /// that still stand ([`standing`]: a revocation undoes its pair's earlier ones) taken in
    /// order, the team with the lower-indexed root absorbing the other (so a team's frame is
    /// its first-named member's), with each pair's latest alignment estimate and its
    /// covariance (alignments taken as independent; one reached by two paths counted once).
    pub fn frames(&self) -> Vec<TeamFrame> {
        let mut frame: Vec<(RobotIndex, Chain)> =
            self.robots().map(|i| (i, Chain::identity())).collect();
        let mut covariances: Vec<Matrix4<f64>> = Vec::new();
        let stands = standing(&self.merges);
        for m in self.merges.iter().zip(stands).filter(|x| x.1).map(|x| x.0) {
            let (a, b) = (m.receiver, m.source);
            let Some(link) = self.robots[a].link[b] else {
                continue;
            };
            let (ra, rb) = (frame[a.get()].0, frame[b.get()].0);
            if ra == rb {
                continue;
            }
            let alignment = Chain::alignment(covariances.len(), link.me_from_source);
            covariances.push(link.covariance);
            // T_ra_rb = T_ra_a · T_a_b · T_rb_b⁻¹.
            let ra_rb = frame[a.get()]
                .1
                .then(&alignment)
                .then(&frame[b.get()].1.inverse());
            let (keep, moving, keep_from_moving) = if ra < rb {
                (ra, rb, ra_rb)
            } else {
                (rb, ra, ra_rb.inverse())
            };
            for f in &mut frame {
                if f.0 == moving {
                    *f = (keep, keep_from_moving.then(&f.1));
                }
            }
        }
        frame
            .into_iter()
            .map(|(root, chain)| TeamFrame {
                root,
                root_from_me: chain.pose,
                covariance: chain.covariance(&covariances),
            })
            .collect()
    }

    /// The merge events as written to merges.jsonl: robots `[a, b]` ordered so that the first
    /// is in the team whose frame survives (as [`Team::frames`] merges them, the teams being
    /// those of the records before it that still stand then), with `T_a_b` and pairs
    /// `[a side, b side]`.
    pub fn merge_records(&self) -> Vec<MergeRecordOut> {
        // Teams so far, each named by its lowest-indexed robot: joined record by record, or,
        // once anything was revoked, rebuilt from the records that stand.
        let revocations = self.merges.iter().any(|m| m.revoked);
        let mut teams = UnionFind::<RobotIndex>::default();
        let mut out = Vec::new();
        for (i, m) in self.merges.iter().enumerate() {
            let (j, s) = (m.receiver, m.source);
            if revocations {
                teams = UnionFind::default();
                let before = &self.merges[..i];
                for (e, _) in before.iter().zip(standing(before)).filter(|x| x.1) {
                    teams.union(e.receiver, e.source);
                }
            }
            let forward = teams.find(j) <= teams.find(s);
            if !revocations {
                teams.union(j, s);
            }
            out.push(if forward {
                MergeRecordOut {
                    t_ns: m.t_ns,
                    a: j,
                    b: s,
                    a_from_b: m.receiver_from_source,
                    matched: m.matched.clone(),
                    bytes: m.bytes,
                    received: m.held.iter().map(|&k| LandmarkRef::new(s, k)).collect(),
                    revoked: m.revoked,
                }
            } else {
                MergeRecordOut {
                    t_ns: m.t_ns,
                    a: s,
                    b: j,
                    a_from_b: m.receiver_from_source.inverse(),
                    matched: m.matched.iter().map(|(x, y)| (*y, *x)).collect(),
                    bytes: m.bytes,
                    received: m.held.iter().map(|&k| LandmarkRef::new(s, k)).collect(),
                    revoked: m.revoked,
                }
            });
        }
        out
    }

    /// Landmark equivalences known anywhere in the team: (a, b) pairs of named landmarks that
    /// are the same physical tag by some receiver's matching or import.
    pub fn equivalences(&self) -> Vec<(LandmarkRef, LandmarkRef)> {
        self.robots()
            .flat_map(|j| self.equivalences_of(j))
            .collect()
    }

    /// The equivalences robot `j`'s matching and imports found (its part of
    /// [`Team::equivalences`]).
    pub fn equivalences_of(&self, j: RobotIndex) -> Vec<(LandmarkRef, LandmarkRef)> {
        let mut out = Vec::new();
        for (s, fused) in self.robots[j].fused.iter() {
            for (&k, f) in fused {
                out.push((self.name(j, f.local), LandmarkRef::new(s, k)));
                out.push((LandmarkRef::new(j, f.local), LandmarkRef::new(s, k)));
            }
        }
        out
    }

    /// Whether robot `j` has aligned `s`'s map.
    pub fn aligned(&self, j: RobotIndex, s: RobotIndex) -> bool {
        self.robots[j].link[s].is_some()
    }

    /// Source landmarks robot `j` holds of robot `s` (received, or its own when `j == s`).
    pub fn held(&self, j: RobotIndex, s: RobotIndex) -> usize {
        self.robots[j].store[s].len()
    }

    /// What robot `j` has fused of `s`, one entry per source landmark it matched or imported,
    /// in the order of the source's keys.
    pub fn fused_terms(&self, j: RobotIndex, s: RobotIndex) -> Vec<FusedTerm> {
        self.robots[j].fused[s]
            .iter()
            .map(|(&k, f)| FusedTerm {
                source: k,
                local: f.local,
                information: f.term.map(|t| t.1),
            })
            .collect()
    }
}

/// Which merge events still join their two robots' teams: each that is not itself a
/// revocation and that no later revocation of the same pair (either robot the receiver)
/// follows. merges.jsonl's readers apply the same rule (FORMAT.md).
pub fn standing(events: &[MergeEvent]) -> Vec<bool> {
    let records: Vec<((RobotIndex, RobotIndex), bool)> = events
        .iter()
        .map(|m| {
            let pair = (m.receiver.min(m.source), m.receiver.max(m.source));
            (pair, m.revoked)
        })
        .collect();
    nekton_geom::standing(&records)
}

/// A source landmark as a receiver fused it ([`Team::fused_terms`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedTerm {
    /// The source robot's key for the landmark.
    pub source: MapKey,
    /// The receiver's key for it: its own landmark the source's matched, or one imported for it.
    pub local: MapKey,
    /// The position information the receiver added on `local` for it (the conservative
    /// fusion's share where several sources' terms share a landmark); `None` until fused.
    pub information: Option<Matrix3<f64>>,
}
