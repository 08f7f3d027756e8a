//! The key that names a landmark in one filter's map, shared by the back-end (its registry,
//! observations, fusions) and the front-end's data association, which pairs detections with it.

use std::fmt;

/// A landmark's key in one filter's map (a robot's, or central mode's joint map): handed out
/// densely from 0 as landmarks are created, and kept for the landmark's life. It is neither a
/// tag id (ids repeat between tags) nor a team-wide name: the dataset's `LandmarkKey`
/// (`<robot>:<index>`) adds the robot whose map created the landmark, with this key's value as
/// its index.
#[derive(
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(transparent)]
pub struct MapKey(pub u32);

impl fmt::Display for MapKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl From<MapKey> for u32 {
    fn from(key: MapKey) -> Self {
        key.0
    }
}
