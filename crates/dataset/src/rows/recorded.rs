//! Rows of the streams that recorded (imported) datasets have and generated ones do not
//! (format version 3): wheel odometry, range–bearing readings, point landmarks.

use std::fmt;

use nalgebra::Vector3;

use super::f64_where;
use crate::csv::{Fields, RowWriter, TableRow, TimeOrder};
use crate::error::{ErrorKind, Result};
use crate::types::{LandmarkId, Nanos, validate_robot_name};

/// `<robot>/odom0/data.csv`: one planar odometry sample (the velocities in effect from this
/// time until the next sample).
#[derive(Clone, Debug, PartialEq)]
pub struct OdometryRow {
    /// Sample time.
    pub timestamp: Nanos,
    /// Forward velocity along x_B, m/s.
    pub v_mps: f64,
    /// Angular velocity about z_B, rad/s (counter-clockwise positive).
    pub w_radps: f64,
}

impl TableRow for OdometryRow {
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "#timestamp [ns],v [m s^-1],w [rad s^-1]"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            timestamp: f.nanos()?,
            v_mps: f.f64()?,
            w_radps: f.f64()?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.f64s([self.v_mps, self.w_radps])
    }
}

/// What a range–bearing reading measured: the `subject` column of `rb0/data.csv`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Subject {
    /// A point landmark of `world/landmarks.csv`, written as its `landmark` number (digits
    /// only).
    Landmark(LandmarkId),
    /// Another robot of the dataset, written as its name (never digits only).
    Robot(String),
}

impl fmt::Display for Subject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Landmark(id) => id.fmt(f),
            Self::Robot(name) => f.write_str(name),
        }
    }
}

impl Subject {
    /// Parses a `subject` field: digits are a landmark number, anything else a robot name.
    fn parse_field(text: &str) -> std::result::Result<Self, String> {
        if !text.is_empty() && text.bytes().all(|b| b.is_ascii_digit()) {
            return text
                .parse()
                .map(|id| Self::Landmark(LandmarkId(id)))
                .map_err(|_| format!("landmark number {text:?} does not fit in 32 bits"));
        }
        validate_robot_name(text)?;
        Ok(Self::Robot(text.to_string()))
    }
}

/// `<robot>/rb0/data.csv`: one range–bearing reading of a landmark or another robot, in the
/// observing robot's body frame B (planar: bearing about z_B from x_B).
#[derive(Clone, Debug, PartialEq)]
pub struct RangeBearingRow {
    /// Reading time (several readings of one image share it).
    pub timestamp: Nanos,
    /// What was measured (the truth label: the source's code already resolved).
    pub subject: Subject,
    /// Distance, metres (≥ 0).
    pub range_m: f64,
    /// Bearing, radians, counter-clockwise from x_B, in [−π, π].
    pub bearing_rad: f64,
}

impl TableRow for RangeBearingRow {
    const ORDER: TimeOrder = TimeOrder::NonDecreasing;

    fn header() -> &'static str {
        "#timestamp [ns],subject,range [m],bearing [rad]"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let timestamp = f.nanos()?;
        let column = f.next_column();
        let subject = Subject::parse_field(f.str()?).map_err(|reason| {
            let kind = ErrorKind::Invalid(format!("field `subject`: {reason}"));
            f.error_at(column, kind)
        })?;
        Ok(Self {
            timestamp,
            subject,
            range_m: f64_where(f, "≥ 0", |v| v >= 0.0)?,
            bearing_rad: f64_where(f, "in [-π, π]", |v| v.abs() <= std::f64::consts::PI)?,
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.nanos(self.timestamp);
        out.display(&self.subject)?;
        out.f64s([self.range_m, self.bearing_rad])
    }
}

/// `world/landmarks.csv` of a dataset whose landmarks are points (format version 3): the true
/// position of each, with the standard deviation of that truth.
#[derive(Clone, Debug, PartialEq)]
pub struct PointLandmarkRow {
    /// The physical landmark (the `subject` of `rb0/data.csv` readings of it).
    pub landmark: LandmarkId,
    /// The code a sensor reads off it (MR.CLAM: its barcode); unique per landmark.
    pub code: u32,
    /// Position in W, metres.
    pub position: Vector3<f64>,
    /// Standard deviation of each coordinate of `position`, metres (≥ 0; 0 for a coordinate
    /// fixed by convention, such as z of a planar dataset).
    pub sigma: Vector3<f64>,
}

impl TableRow for PointLandmarkRow {
    fn header() -> &'static str {
        "#landmark,code,x,y,z,sigma_x,sigma_y,sigma_z"
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        Ok(Self {
            landmark: LandmarkId(f.u32()?),
            code: f.u32()?,
            position: f.vector3()?,
            sigma: Vector3::new(
                f64_where(f, "≥ 0", |v| v >= 0.0)?,
                f64_where(f, "≥ 0", |v| v >= 0.0)?,
                f64_where(f, "≥ 0", |v| v >= 0.0)?,
            ),
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.u64(self.landmark.0.into());
        out.u64(self.code.into());
        out.f64s(self.position.iter().copied())?;
        out.f64s(self.sigma.iter().copied())
    }
}

impl RangeBearingRow {
    /// The subject's robot name, if it is a robot.
    pub fn robot_subject(&self) -> Option<&str> {
        match &self.subject {
            Subject::Robot(name) => Some(name),
            Subject::Landmark(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use super::*;
    use crate::csv::read_rows;
    use crate::rows::test_util::round_trip;

    #[test]
    fn odometry_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<OdometryRow> = (0..3)
            .map(|i| OdometryRow {
                timestamp: Nanos(15_000_000 * (i + 1)),
                v_mps: 0.086,
                w_radps: -0.398 + 1e-7 * i as f64,
            })
            .collect();
        round_trip(dir.path(), "odom0/data.csv", &rows);
        let text = fs::read_to_string(dir.path().join("odom0/data.csv")).unwrap();
        assert!(
            text.starts_with("#timestamp [ns],v [m s^-1],w [rad s^-1]\n15000000,0.086,-0.398\n"),
            "{text}"
        );
    }

    #[test]
    fn range_bearing_round_trip_with_both_subjects() {
        let dir = tempfile::tempdir().unwrap();
        let rows = [
            RangeBearingRow {
                timestamp: Nanos(7),
                subject: Subject::Landmark(LandmarkId(15)),
                range_m: 6.758,
                bearing_rad: -0.005,
            },
            RangeBearingRow {
                timestamp: Nanos(7),
                subject: Subject::Robot("robot2".into()),
                range_m: 3.787,
                bearing_rad: -0.257,
            },
        ];
        round_trip(dir.path(), "rb0/data.csv", &rows);
        let text = fs::read_to_string(dir.path().join("rb0/data.csv")).unwrap();
        assert!(
            text.ends_with("\n7,15,6.758,-0.005\n7,robot2,3.787,-0.257\n"),
            "{text}"
        );
        assert_eq!(rows[1].robot_subject(), Some("robot2"));
        assert_eq!(rows[0].robot_subject(), None);
    }

    #[test]
    fn range_bearing_rejects_bad_subject_range_and_bearing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("data.csv");
        let header = RangeBearingRow::header();
        for (line, want) in [
            ("7,a b,1,0", "data.csv:2:2: field `subject`: robot name"),
            (
                "7,world,1,0",
                "data.csv:2:2: field `subject`: robot name \"world\" is reserved",
            ),
            (
                "7,99999999999,1,0",
                "data.csv:2:2: field `subject`: landmark number",
            ),
            (
                "7,6,-1,0",
                "data.csv:2:3: field `range [m]` = -1: must be ≥ 0",
            ),
            (
                "7,6,1,4",
                "data.csv:2:4: field `bearing [rad]` = 4: must be in [-π, π]",
            ),
        ] {
            fs::write(&path, format!("{header}\n{line}\n")).unwrap();
            let msg = read_rows::<RangeBearingRow>(&path).unwrap_err().to_string();
            assert!(msg.contains(want), "{line}: {msg}");
        }
    }

    #[test]
    fn point_landmarks_round_trip_and_reject_negative_sigma() {
        let dir = tempfile::tempdir().unwrap();
        let rows = [PointLandmarkRow {
            landmark: LandmarkId(6),
            code: 63,
            position: Vector3::new(0.58831396, -4.28264845, 0.0),
            sigma: Vector3::new(0.0000457, 0.00027395, 0.0),
        }];
        round_trip(dir.path(), "world/landmarks.csv", &rows);
        let path = dir.path().join("bad.csv");
        let header = PointLandmarkRow::header();
        fs::write(&path, format!("{header}\n6,63,1,2,0,0.1,-0.1,0\n")).unwrap();
        let msg = read_rows::<PointLandmarkRow>(&path)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("bad.csv:2:7: field `sigma_y` = -0.1"), "{msg}");
    }
}
