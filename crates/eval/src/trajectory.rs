//! A timestamped sequence of poses, like evo's `PoseTrajectory3D`.

use nalgebra::Vector3;
use nekton_geom::Pose;

use crate::EvalError;

/// Poses `world_from_body` with one timestamp (seconds) each.
///
/// Timestamps need not be sorted or unique (evo accepts either); association is fastest when they
/// are non-decreasing.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    stamps: Vec<f64>,
    poses: Vec<Pose>,
}

impl Trajectory {
    /// A trajectory from matching lists of timestamps and poses.
    pub fn new(stamps: Vec<f64>, poses: Vec<Pose>) -> Result<Self, EvalError> {
        if stamps.len() != poses.len() {
            return Err(EvalError::StampPoseMismatch {
                stamps: stamps.len(),
                poses: poses.len(),
            });
        }
        Ok(Self { stamps, poses })
    }

    /// Number of poses.
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether there are no poses.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Timestamps, seconds.
    pub fn stamps(&self) -> &[f64] {
        &self.stamps
    }

    /// Poses `world_from_body`.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// Positions (the translation of every pose), metres.
    pub fn positions(&self) -> Vec<Vector3<f64>> {
        self.poses.iter().map(|p| p.translation).collect()
    }

    /// The poses at `ids`, in that order (repeats allowed), like evo's `reduce_to_ids`.
    ///
    /// # Panics
    /// If an index is out of range (a caller bug: ids come from this trajectory).
    pub fn select(&self, ids: &[usize]) -> Self {
        Self {
            stamps: ids.iter().map(|&i| self.stamps[i]).collect(),
            poses: ids.iter().map(|&i| self.poses[i]).collect(),
        }
    }

    /// The same timestamps with every pose replaced by `f(pose)`.
    pub fn map_poses(&self, f: impl Fn(&Pose) -> Pose) -> Self {
        Self {
            stamps: self.stamps.clone(),
            poses: self.poses.iter().map(f).collect(),
        }
    }

    /// Distance travelled from the first pose to each pose (evo's `distances`): 0 first, then
    /// the running sum of the straight-line steps between consecutive positions.
    pub fn accumulated_distances(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.len());
        let mut total = 0.0;
        for (i, pose) in self.poses.iter().enumerate() {
            if i > 0 {
                total += (pose.translation - self.poses[i - 1].translation).norm();
            }
            out.push(total);
        }
        out
    }

    /// Length of the polyline through all positions, metres (evo's `path_length`).
    pub fn path_length(&self) -> f64 {
        self.poses
            .windows(2)
            .map(|w| (w[1].translation - w[0].translation).norm())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn along_x(xs: &[f64]) -> Trajectory {
        let poses = xs
            .iter()
            .map(|&x| Pose::from_translation(Vector3::new(x, 0.0, 0.0)))
            .collect();
        Trajectory::new((0..xs.len()).map(|i| i as f64).collect(), poses).unwrap()
    }

    #[test]
    fn path_length_and_distances() {
        let t = along_x(&[0.0, 1.0, 3.0, 2.0]);
        assert_eq!(t.path_length(), 4.0);
        assert_eq!(t.accumulated_distances(), vec![0.0, 1.0, 3.0, 4.0]);
        assert_eq!(Trajectory::default().path_length(), 0.0);
    }

    #[test]
    fn select_and_mismatch() {
        let t = along_x(&[0.0, 1.0, 2.0]);
        let s = t.select(&[2, 0, 2]);
        assert_eq!(s.stamps(), &[2.0, 0.0, 2.0]);
        assert_eq!(s.positions()[0].x, 2.0);
        assert!(matches!(
            Trajectory::new(vec![0.0], vec![]),
            Err(EvalError::StampPoseMismatch {
                stamps: 1,
                poses: 0
            })
        ));
    }
}
