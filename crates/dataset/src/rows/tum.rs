//! TUM trajectories: `groundtruth/trajectory.tum` in DATASET/, `<robot>/trajectory.tum` in
//! RESULTS/.

use nalgebra::{Isometry3, Translation3};

use crate::csv::{Dialect, Fields, RowWriter, TableRow, TimeOrder};
use crate::error::Result;
use crate::types::Nanos;

/// A line of a TUM trajectory (`groundtruth/trajectory.tum`, RESULTS `<robot>/trajectory.tum`):
/// `t x y z qx qy qz qw`, t in seconds with 9 decimals.
#[derive(Clone, Debug, PartialEq)]
pub struct TumRow {
    /// Pose time (written as seconds, exactly).
    pub timestamp: Nanos,
    /// `T_W_B`.
    pub world_from_body: Isometry3<f64>,
}

impl TableRow for TumRow {
    const DIALECT: Dialect = Dialect::Tum;
    const ORDER: TimeOrder = TimeOrder::StrictlyIncreasing;

    fn header() -> &'static str {
        "t x y z qx qy qz qw"
    }

    fn timestamp(&self) -> Option<Nanos> {
        Some(self.timestamp)
    }

    fn parse(f: &mut Fields<'_>) -> Result<Self> {
        let timestamp = f.seconds()?;
        let translation = Translation3::from(f.vector3()?);
        let rotation = f.quaternion_xyzw()?;
        Ok(Self {
            timestamp,
            world_from_body: Isometry3::from_parts(translation, rotation),
        })
    }

    fn write(&self, out: &mut RowWriter<'_>) -> Result<()> {
        out.seconds(self.timestamp);
        out.f64s(self.world_from_body.translation.vector.iter().copied())?;
        out.quaternion_xyzw(&self.world_from_body.rotation)
    }
}

#[cfg(test)]
mod tests {
    use std::fs;

    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    use proptest::prelude::*;

    use super::*;
    use crate::csv::read_rows;
    use crate::rows::test_util::{finite, pose, round_trip};

    #[test]
    fn tum_round_trip_and_format() {
        let dir = tempfile::tempdir().unwrap();
        let rows: Vec<TumRow> = (0..3)
            .map(|i| TumRow {
                timestamp: Nanos(1_000_000_001 * (i + 1)),
                world_from_body: pose(i as f64),
            })
            .collect();
        round_trip(dir.path(), "trajectory.tum", &rows);
        let text = fs::read_to_string(dir.path().join("trajectory.tum")).unwrap();
        // z is 1e-300: with an exponent, not as 300 zeros (FORMAT.md, CSV).
        assert!(
            text.starts_with("# t x y z qx qy qz qw\n1.000000001 0.1 -0 1e-300 "),
            "{text}"
        );
    }

    #[test]
    fn tum_reads_comments_and_foreign_spacing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trajectory.tum");
        fs::write(
            &path,
            "# evo\n1.5  1 2 3\t0 0 0 1\r\n# more\n2.5 1 2 3 0 0 0 1\n",
        )
        .unwrap();
        let rows = read_rows::<TumRow>(&path).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].timestamp, Nanos(1_500_000_000));
        assert_eq!(
            rows[1].world_from_body.translation.vector,
            Vector3::new(1.0, 2.0, 3.0)
        );
    }

    #[test]
    fn tum_rejects_non_monotonic_and_bad_quaternion() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trajectory.tum");
        fs::write(&path, "2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n").unwrap();
        let msg = read_rows::<TumRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("trajectory.tum:2:1: timestamp 1000000000 ns"),
            "{msg}"
        );
        fs::write(&path, "# c\n1.0 0 0 0 0 0 0.5 1\n").unwrap();
        let msg = read_rows::<TumRow>(&path).unwrap_err().to_string();
        assert!(
            msg.contains("trajectory.tum:2:5: quaternion (qx,qy,qz,qw)"),
            "{msg}"
        );
    }

    proptest! {
        #[test]
        fn tum_rows_keep_unit_quaternions_bit_identical(
            q in prop::array::uniform4(-1.0f64..1.0),
            p in prop::array::uniform3(finite()),
            t in 0u64..u64::MAX,
        ) {
            prop_assume!(q.iter().map(|x| x * x).sum::<f64>() > 1e-6);
            let rotation = UnitQuaternion::from_quaternion(
                Quaternion::new(q[0], q[1], q[2], q[3]),
            );
            let rows = [TumRow {
                timestamp: Nanos(t),
                world_from_body: Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), rotation),
            }];
            let dir = tempfile::tempdir().unwrap();
            round_trip(dir.path(), "trajectory.tum", &rows);
        }
    }
}
