//! The typed rows of every CSV and TUM file, each implementing [`TableRow`](crate::TableRow).

mod dataset;
mod recorded;
mod results;
mod tum;

pub(crate) use dataset::VisibleRowV1;
pub use dataset::{
    CameraFrameRow, DepthRow, GroundTruthRow, ImuRow, LandmarkRow, LinkRow, VisibleRow,
};
pub use recorded::{OdometryRow, PointLandmarkRow, RangeBearingRow, Subject};
pub use results::{
    AssociationRow, CovarianceRow, DetectionRow, FrameTimingRow, MapLandmarkRow, PredictionRow,
};
pub use tum::TumRow;

use crate::csv::Fields;
use crate::error::{ErrorKind, Result};
use crate::types::validate_robot_name;

/// The next field as a valid robot name.
fn robot(fields: &mut Fields<'_>) -> Result<String> {
    let column = fields.next_column();
    let name = fields.str()?;
    validate_robot_name(name)
        .map_err(|reason| fields.error_at(column, ErrorKind::Invalid(reason)))?;
    Ok(name.to_string())
}

/// The next field as a finite f64 that must satisfy `ok`, described by `rule`.
fn f64_where(fields: &mut Fields<'_>, rule: &str, ok: impl Fn(f64) -> bool) -> Result<f64> {
    let column = fields.next_column();
    let value = fields.f64()?;
    if !ok(value) {
        let kind = ErrorKind::Invalid(format!(
            "field `{}` = {value}: must be {rule}",
            fields.field_name(column)
        ));
        return Err(fields.error_at(column, kind));
    }
    Ok(value)
}

#[cfg(test)]
pub(crate) mod test_util {
    use std::fmt::Debug;
    use std::path::Path;

    use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
    use proptest::prelude::*;

    use crate::csv::{TableRow, read_rows, write_rows};

    /// Debug prints f64 in shortest round-trip form, so equal Debug strings mean bit-identical
    /// floats (including the sign of zero), which `==` would not check.
    pub(crate) fn assert_bit_identical<T: Debug>(a: &T, b: &T) {
        assert_eq!(format!("{a:?}"), format!("{b:?}"));
    }

    /// Writes `rows` to `dir/name`, reads them back and checks they are bit-identical.
    pub(crate) fn round_trip<R: TableRow + Debug>(dir: &Path, name: &str, rows: &[R]) {
        let path = dir.join(name);
        write_rows(&path, rows).unwrap();
        let back: Vec<R> = read_rows(&path).unwrap();
        assert_bit_identical(&back.as_slice(), &rows);
    }

    /// A pose with awkward floats: tiny, negative zero, many digits, a non-trivial rotation.
    pub(crate) fn pose(seed: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.1 + seed, -0.0, 1.0 / 3.0 * seed + 1e-300),
            UnitQuaternion::from_euler_angles(0.3 * seed, -1.2, 2.9 + seed),
        )
    }

    /// Any finite f64, both signs, subnormals and zeros included.
    pub(crate) fn finite() -> impl Strategy<Value = f64> {
        prop::num::f64::POSITIVE
            | prop::num::f64::NEGATIVE
            | prop::num::f64::NORMAL
            | prop::num::f64::SUBNORMAL
            | prop::num::f64::ZERO
    }

    /// A vector with awkward floats.
    pub(crate) fn vector(seed: f64) -> Vector3<f64> {
        Vector3::new(seed.sqrt(), -7.3e-12 * seed, 123456.789)
    }
}
