//! Small value types shared by the rows: time, ids, landmark keys, robot names, quaternions.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// A timestamp or duration in nanoseconds (every CSV's `timestamp [ns]`).
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
#[serde(transparent)]
pub struct Nanos(pub u64);

impl Nanos {
    /// The time in seconds (rounded to the nearest f64).
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }
}

impl fmt::Display for Nanos {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// An AprilTag id (the `tag_id` column). Ids can repeat between physical tags.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct TagId(pub u32);

impl fmt::Display for TagId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// A physical landmark (tag) of the simulated world: the `landmark` column of
/// `world/landmarks.csv` and `labels/visible.csv`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct LandmarkId(pub u32);

impl fmt::Display for LandmarkId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Robot names that cannot be used because they name a shared directory (`world`, `comm`, `map`)
/// or a special landmark key (`new`, `reject`).
pub const RESERVED_ROBOT_NAMES: [&str; 5] = ["world", "comm", "map", "new", "reject"];

/// Checks a robot name: 1 to 64 ASCII letters, digits, `_` or `-`, and not one of
/// [`RESERVED_ROBOT_NAMES`]. Robot names are directory names and parts of CSV fields and
/// landmark keys, hence the small alphabet. Returns the reason on failure.
pub fn validate_robot_name(name: &str) -> Result<(), String> {
    if name.is_empty() || name.len() > 64 {
        return Err(format!("robot name {name:?} must have 1 to 64 characters"));
    }
    if !name
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
    {
        return Err(format!(
            "robot name {name:?} may only contain ASCII letters, digits, '_' and '-'"
        ));
    }
    if RESERVED_ROBOT_NAMES.contains(&name) {
        return Err(format!("robot name {name:?} is reserved"));
    }
    Ok(())
}

/// Why a landmark key or association target did not parse.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid landmark key {text:?}: {reason}")]
pub struct ParseKeyError {
    /// The text that did not parse.
    pub text: String,
    /// Why.
    pub reason: String,
}

/// A landmark of some robot's map: `<robot>:<index>`, e.g. `auv0:3`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct LandmarkKey {
    /// The robot whose map created the landmark.
    pub robot: String,
    /// The landmark's index in that map.
    pub index: u32,
}

impl fmt::Display for LandmarkKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.robot, self.index)
    }
}

impl FromStr for LandmarkKey {
    type Err = ParseKeyError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = |reason: String| ParseKeyError {
            text: s.to_string(),
            reason,
        };
        let (robot, index) = s
            .split_once(':')
            .ok_or_else(|| err("expected <robot>:<index>".to_string()))?;
        validate_robot_name(robot).map_err(err)?;
        let index = parse_index(index).ok_or_else(|| err("index is not a u32".to_string()))?;
        Ok(Self {
            robot: robot.to_string(),
            index,
        })
    }
}

impl Serialize for LandmarkKey {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for LandmarkKey {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// What a detection was associated with: the `landmark_key` column of `associations.csv`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum AssociationTarget {
    /// An existing landmark, written as its key (`auv0:3`).
    Existing(LandmarkKey),
    /// A new landmark created from this detection, written `new:<k>`.
    New(u32),
    /// The detection was rejected, written `reject`.
    Reject,
}

impl fmt::Display for AssociationTarget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Existing(key) => key.fmt(f),
            Self::New(k) => write!(f, "new:{k}"),
            Self::Reject => f.write_str("reject"),
        }
    }
}

impl FromStr for AssociationTarget {
    type Err = ParseKeyError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "reject" {
            return Ok(Self::Reject);
        }
        if let Some(k) = s.strip_prefix("new:") {
            return parse_index(k).map(Self::New).ok_or_else(|| ParseKeyError {
                text: s.to_string(),
                reason: "expected new:<u32>".to_string(),
            });
        }
        s.parse().map(Self::Existing)
    }
}

/// Parses a plain decimal u32 (no sign, no spaces).
fn parse_index(text: &str) -> Option<u32> {
    if text.is_empty() || !text.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    text.parse().ok()
}

/// How far from 1 a stored quaternion's norm may be.
pub const QUATERNION_NORM_TOL: f64 = 1e-6;

/// Below this distance from unit norm a quaternion is kept bit for bit: renormalising it would
/// only move rounding errors around and break bit-identical round trips of unit quaternions.
const KEEP_AS_IS_TOL: f64 = 8.0 * f64::EPSILON;

/// Turns stored components into a unit quaternion: kept as is if already unit to rounding
/// precision, normalised if within [`QUATERNION_NORM_TOL`], else `Err(norm)`.
pub(crate) fn unit_quaternion(q: Quaternion<f64>) -> Result<UnitQuaternion<f64>, f64> {
    let norm = q.norm();
    if !norm.is_finite() || (norm - 1.0).abs() > QUATERNION_NORM_TOL {
        return Err(norm);
    }
    if (norm - 1.0).abs() <= KEEP_AS_IS_TOL {
        Ok(UnitQuaternion::new_unchecked(q))
    } else {
        Ok(UnitQuaternion::new_unchecked(q / norm))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn landmark_key_round_trip() {
        let key: LandmarkKey = "auv0:3".parse().unwrap();
        assert_eq!(
            key,
            LandmarkKey {
                robot: "auv0".into(),
                index: 3
            }
        );
        assert_eq!(key.to_string(), "auv0:3");
        assert!("auv0".parse::<LandmarkKey>().is_err());
        assert!("auv0:x".parse::<LandmarkKey>().is_err());
        assert!("auv0:-1".parse::<LandmarkKey>().is_err());
        assert!("a b:1".parse::<LandmarkKey>().is_err());
    }

    #[test]
    fn association_target_round_trip() {
        for text in ["auv1:0", "new:12", "reject"] {
            let target: AssociationTarget = text.parse().unwrap();
            assert_eq!(target.to_string(), text);
        }
        assert_eq!("new:4".parse(), Ok(AssociationTarget::New(4)));
        assert!("new:".parse::<AssociationTarget>().is_err());
        assert!("rejected".parse::<AssociationTarget>().is_err());
    }

    #[test]
    fn robot_names() {
        assert!(validate_robot_name("auv_0-a").is_ok());
        for bad in ["", "a,b", "a/b", "..", "map", "new", "a:b", "é"] {
            assert!(validate_robot_name(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn quaternion_normalisation() {
        let q = unit_quaternion(Quaternion::new(1.0 + 5e-7, 0.0, 0.0, 0.0)).unwrap();
        assert!((q.norm() - 1.0).abs() < 1e-15);
        assert_eq!(
            unit_quaternion(Quaternion::new(1.1, 0.0, 0.0, 0.0)),
            Err(1.1)
        );
        let exact = Quaternion::new(0.5, 0.5, 0.5, 0.5);
        assert_eq!(unit_quaternion(exact).unwrap().into_inner(), exact);
    }
}
