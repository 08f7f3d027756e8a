//! The estimator's map frames, as the truth defines them, and small conversions.

use std::collections::BTreeMap;

use nalgebra::{UnitQuaternion, Vector3};
use nekton_dataset::{MergeRecord, Nanos, TumRow};
use nekton_geom::Pose;
use serde::{Deserialize, Serialize};

use crate::{EvalError, Trajectory};

/// `T_W_M` of a robot's map frame M from its first true pose `T_W_B0`: origin at the start's x,
/// y on the surface (z = 0, so depths stay absolute), x axis along the start heading (the
/// horizontal direction of B0's x axis), z up: `Trans(x0, y0, 0) · Rz(yaw0)`.
pub fn world_from_map(world_from_start: &Pose) -> Pose {
    let forward = world_from_start.rotation * Vector3::x();
    let yaw = forward.y.atan2(forward.x);
    let p = world_from_start.translation;
    Pose::new(
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        Vector3::new(p.x, p.y, 0.0),
    )
}

/// The robot whose map frame each robot's results end in: results are expressed in the frame
/// of the team a robot merged into, the frame of its first-named member (first in `robots`).
/// The records that still stand are applied in file order: every record but a revocation and
/// the records of a pair that a later revocation of that pair undoes. Merging `[a, b]` joins
/// the two robots' teams in the frame of whichever team's first member comes first in
/// `robots` (the writer puts that team's robot first, so it is a's). Robots that never merged
/// keep their own frame.
pub fn team_frames(robots: &[String], merges: &[MergeRecord]) -> BTreeMap<String, String> {
    let mut frame: BTreeMap<String, String> =
        robots.iter().map(|r| (r.clone(), r.clone())).collect();
    let order = |r: &str| robots.iter().position(|x| x == r).unwrap_or(usize::MAX);
    let records: Vec<((&String, &String), bool)> = merges
        .iter()
        .map(|m| {
            let [a, b] = &m.robots;
            ((a.min(b), a.max(b)), m.revoked)
        })
        .collect();
    let stands = nekton_geom::standing(&records);
    for (merge, _) in merges.iter().zip(stands).filter(|x| x.1) {
        let [a, b] = &merge.robots;
        let fa = frame.get(a).cloned().unwrap_or_else(|| a.clone());
        let fb = frame.get(b).cloned().unwrap_or_else(|| b.clone());
        if fa == fb {
            continue;
        }
        let (target, moving) = if order(&fb) < order(&fa) {
            (fb, fa)
        } else {
            (fa, fb)
        };
        for f in frame.values_mut() {
            if *f == moving {
                *f = target.clone();
            }
        }
    }
    frame
}

/// A TUM file's rows as a [`Trajectory`] (seconds, `world_from_body`).
pub fn trajectory_from_rows(rows: &[TumRow]) -> Result<Trajectory, EvalError> {
    Trajectory::new(
        rows.iter().map(|r| r.timestamp.as_secs_f64()).collect(),
        rows.iter()
            .map(|r| Pose::from_isometry(&r.world_from_body))
            .collect(),
    )
}

/// The pose of `rows` at `t` (exact nanoseconds, else the nearest within `tol`).
pub fn pose_at(rows: &BTreeMap<Nanos, Pose>, t: Nanos, tol: Nanos) -> Option<Pose> {
    if let Some(p) = rows.get(&t) {
        return Some(*p);
    }
    let before = rows.range(..t).next_back();
    let after = rows.range(t..).next();
    let mut best: Option<(u64, Pose)> = None;
    for (s, p) in before.into_iter().chain(after) {
        let d = s.0.abs_diff(t.0);
        if d <= tol.0 && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, *p));
        }
    }
    best.map(|(_, p)| p)
}

/// `rows` (a true trajectory, in time order) resampled at `times`: each pose interpolated
/// between the rows on either side (linear in position, slerp in rotation) where they lie at
/// most `max_gap` apart, exact where a row has the time; times outside, or in a longer gap,
/// are left out. For recorded ground truth, whose rate is uneven (MR.CLAM's Vicon: 30–100 Hz),
/// so that every estimated pose is compared at its own time.
pub fn resample(rows: &[TumRow], times: &[Nanos], max_gap: Nanos) -> Vec<TumRow> {
    let mut out = Vec::new();
    let mut k = 0;
    for &t in times {
        while k + 1 < rows.len() && rows[k + 1].timestamp <= t {
            k += 1;
        }
        let Some(a) = rows.get(k) else { break };
        if a.timestamp == t {
            out.push(a.clone());
            continue;
        }
        let Some(b) = rows.get(k + 1) else { continue };
        if a.timestamp > t || b.timestamp.0 - a.timestamp.0 > max_gap.0 {
            continue;
        }
        let f = (t.0 - a.timestamp.0) as f64 / (b.timestamp.0 - a.timestamp.0) as f64;
        let (pa, pb) = (&a.world_from_body, &b.world_from_body);
        let translation = pa.translation.vector.lerp(&pb.translation.vector, f);
        let rotation = pa.rotation.slerp(&pb.rotation, f);
        out.push(TumRow {
            timestamp: t,
            world_from_body: nalgebra::Isometry3::from_parts(translation.into(), rotation),
        });
    }
    out
}

/// A rigid transform as written in metrics.json.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, metres.
    pub translation: [f64; 3],
    /// Rotation quaternion, `w` first.
    pub rotation_wxyz: [f64; 4],
}

impl Transform {
    /// From a pose.
    pub fn from_pose(pose: &Pose) -> Self {
        let q = pose.rotation;
        Self {
            translation: pose.translation.into(),
            rotation_wxyz: [q.w, q.i, q.j, q.k],
        }
    }

    /// Back to a pose.
    pub fn to_pose(&self) -> Pose {
        let [w, x, y, z] = self.rotation_wxyz;
        Pose::new(
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
            Vector3::from(self.translation),
        )
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Isometry3;

    use super::*;

    #[test]
    fn map_frame_is_the_start_heading_on_the_surface() {
        // A start at (3, -1, -5.5), heading 90° (north), a little pitched.
        let start = Pose::new(
            UnitQuaternion::from_euler_angles(0.0, 0.05, std::f64::consts::FRAC_PI_2),
            Vector3::new(3.0, -1.0, -5.5),
        );
        let w_m = world_from_map(&start);
        assert!((w_m.translation - Vector3::new(3.0, -1.0, 0.0)).norm() < 1e-12);
        // The start in M: at the origin's x, y, at its true depth, facing M's x axis.
        let m_b = w_m.inverse() * start;
        assert!(m_b.translation.xy().norm() < 1e-12);
        assert!((m_b.translation.z + 5.5).abs() < 1e-12);
        let forward = m_b.rotation * Vector3::x();
        assert!(forward.y.abs() < 1e-12 && forward.x > 0.99);
    }

    /// A merge (or revocation) record of robots `a` and `b`, nothing matched.
    fn record(a: &str, b: &str, revoked: bool) -> MergeRecord {
        MergeRecord {
            timestamp: Nanos(0),
            robots: [a.into(), b.into()],
            matched: vec![],
            a_from_b: Isometry3::identity(),
            bytes: 0,
            received: vec![],
            revoked,
        }
    }

    #[test]
    fn teams_follow_the_first_named_robot() {
        let robots: Vec<String> = ["a", "b", "c", "d"].iter().map(|s| s.to_string()).collect();
        let merge = |a: &str, b: &str| record(a, b, false);
        let f = team_frames(&robots, &[merge("b", "c"), merge("a", "b")]);
        assert_eq!(f["a"], "a");
        assert_eq!(f["b"], "a");
        assert_eq!(f["c"], "a");
        assert_eq!(f["d"], "d");
    }

    /// A revocation undoes its pair's earlier records (either way round) and nothing else; a
    /// later record of the pair joins them again; the surviving frame is the first-named
    /// member's whichever way a record names the pair.
    #[test]
    fn a_revocation_undoes_its_pair_only() {
        let robots: Vec<String> = ["a", "b", "c", "d"].iter().map(|s| s.to_string()).collect();
        let merge = record;
        let history = [
            merge("a", "c", false),
            merge("c", "b", false),
            merge("c", "a", true),
        ];
        let f = team_frames(&robots, &history);
        assert_eq!((f["a"].as_str(), f["b"].as_str()), ("a", "b"));
        assert_eq!(f["c"], "b");
        let mut again = history.to_vec();
        again.push(merge("a", "c", false));
        let f = team_frames(&robots, &again);
        assert!(["a", "b", "c"].iter().all(|r| f[*r] == "a"), "{f:?}");
        assert_eq!(f["d"], "d");
    }

    #[test]
    fn resampling_interpolates_inside_short_gaps_only() {
        let row = |t: u64, x: f64, yaw: f64| TumRow {
            timestamp: Nanos(t),
            world_from_body: Isometry3::new(Vector3::new(x, 0.0, 0.0), Vector3::z() * yaw),
        };
        let rows = [row(0, 0.0, 0.0), row(100, 1.0, 0.2), row(1000, 5.0, 0.2)];
        let times = [Nanos(0), Nanos(25), Nanos(100), Nanos(500), Nanos(2000)];
        let out = resample(&rows, &times, Nanos(200));
        let stamps: Vec<u64> = out.iter().map(|r| r.timestamp.0).collect();
        // 500 lies in a 900 ns gap (over 200), 2000 after the end.
        assert_eq!(stamps, [0, 25, 100]);
        assert!((out[1].world_from_body.translation.vector.x - 0.25).abs() < 1e-12);
        assert!((out[1].world_from_body.rotation.angle() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn nearest_pose_within_tolerance() {
        let rows: BTreeMap<Nanos, Pose> = [
            (Nanos(100), Pose::identity()),
            (Nanos(200), Pose::identity()),
        ]
        .into_iter()
        .collect();
        assert!(pose_at(&rows, Nanos(100), Nanos(0)).is_some());
        assert!(pose_at(&rows, Nanos(190), Nanos(10)).is_some());
        assert!(pose_at(&rows, Nanos(150), Nanos(10)).is_none());
    }
}
