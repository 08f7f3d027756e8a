//! A robot's index in the team.

use std::fmt;

/// A robot's index in the team: its position in the dataset's robot list (and in
/// [`Topology::robots`](crate::topology::Topology::robots)), which the team's per-robot state
/// is indexed by. At most [`RobotIndex::MAX`]: a packet names its sender and its source in one
/// byte each, so a team has at most [`MAX_ROBOTS`](crate::wire::MAX_ROBOTS) robots.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(transparent)]
pub struct RobotIndex(u8);

impl RobotIndex {
    /// The largest index.
    pub const MAX: usize = u8::MAX as usize;

    /// Robot `i`, or `None` beyond [`RobotIndex::MAX`].
    pub fn new(i: usize) -> Option<Self> {
        u8::try_from(i).ok().map(Self)
    }

    /// The robot a packet's byte names (every byte names one).
    pub fn from_byte(b: u8) -> Self {
        Self(b)
    }

    /// The index, for per-robot vectors.
    pub fn get(self) -> usize {
        usize::from(self.0)
    }

    /// The byte packets name the robot by.
    pub fn byte(self) -> u8 {
        self.0
    }

    /// The first `n` robots, in order (all [`MAX_ROBOTS`](crate::wire::MAX_ROBOTS) of them
    /// for a larger `n`).
    pub fn first(n: usize) -> impl Iterator<Item = Self> + Clone {
        (0..=u8::MAX).take(n).map(Self)
    }
}

impl fmt::Display for RobotIndex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_fit_a_byte_and_count_in_order() {
        assert_eq!(RobotIndex::new(0).map(RobotIndex::get), Some(0));
        assert_eq!(RobotIndex::new(255).map(RobotIndex::byte), Some(255));
        assert_eq!(RobotIndex::new(256), None);
        assert_eq!(RobotIndex::from_byte(7).get(), 7);
        let first: Vec<usize> = RobotIndex::first(3).map(RobotIndex::get).collect();
        assert_eq!(first, [0, 1, 2]);
        assert_eq!(RobotIndex::first(1000).count(), crate::wire::MAX_ROBOTS);
        assert!(RobotIndex::from_byte(1) < RobotIndex::from_byte(2));
    }
}
