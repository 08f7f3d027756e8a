//! Writing the fields of one row.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Isometry3, UnitQuaternion, Vector2};

use crate::error::{Error, ErrorKind, Result};
use crate::types::Nanos;

/// Magnitudes from this one up to [`PLAIN_BELOW`] are written without an exponent. Display never
/// uses one, so a tiny value became `0.` and dozens of zeros (a pose's -9.7e-22 m came out as 40
/// characters); the bounds are those of Rust's `{:?}` and Python's `repr` for floats, so a file
/// reads like what those print (datasets/FORMAT.md, Floats).
const PLAIN_FROM: f64 = 1e-4;
/// See [`PLAIN_FROM`]; from 1e16 on, Display pads with zeros that carry no digits.
const PLAIN_BELOW: f64 = 1e16;

/// Appends `value` in the shortest form that reads back as the identical f64: zero and
/// magnitudes in [1e-4, 1e16) as Rust's Display writes them (`0.1`, `-0`, `1`, `123456.789`),
/// others as Rust's `{:e}` does (`-9.708447863759129e-22`, `1e16`; mantissa digits as few as
/// round-trip needs, no `+`, no padding of the exponent). Both forms parse with Rust's
/// `str::parse::<f64>`, numpy's `loadtxt`, pandas and evo.
fn push_f64(buf: &mut String, value: f64) {
    let magnitude = value.abs();
    // Writing to a String cannot fail.
    let _ = if magnitude == 0.0 || (PLAIN_FROM..PLAIN_BELOW).contains(&magnitude) {
        write!(buf, "{value}")
    } else {
        write!(buf, "{value:e}")
    };
}

/// Writes the fields of one row, in header order, with the separator between them.
pub struct RowWriter<'a> {
    path: &'a Path,
    line: usize,
    names: &'a [&'static str],
    separator: char,
    column: usize,
    buf: &'a mut String,
}

impl<'a> RowWriter<'a> {
    /// A writer for the row at `line` of `path`, appending to `buf`.
    pub(super) fn new(
        path: &'a Path,
        line: usize,
        names: &'a [&'static str],
        separator: char,
        buf: &'a mut String,
    ) -> Self {
        Self {
            path,
            line,
            names,
            separator,
            column: 0,
            buf,
        }
    }

    /// How many fields have been written so far.
    pub(super) fn fields_written(&self) -> usize {
        self.column
    }

    fn start_field(&mut self) -> usize {
        if self.column > 0 {
            self.buf.push(self.separator);
        }
        self.column += 1;
        self.column
    }

    fn name(&self, column: usize) -> String {
        self.names
            .get(column - 1)
            .map_or_else(|| format!("#{column}"), |name| (*name).to_string())
    }

    /// A string field; empty strings and strings with a separator, whitespace or line break
    /// are errors (they would not read back).
    pub fn str(&mut self, value: &str) -> Result<()> {
        let column = self.start_field();
        let bad = value.is_empty()
            || value
                .chars()
                .any(|c| c == ',' || c.is_whitespace() || c.is_control());
        if bad {
            let kind = ErrorKind::Invalid(format!(
                "field `{}`: {value:?} cannot be written (empty, or contains ',', whitespace or \
                 a control character)",
                self.name(column)
            ));
            return Err(Error::at(self.path, self.line, column, kind));
        }
        self.buf.push_str(value);
        Ok(())
    }

    /// Any `Display` value that never contains a separator (integers, keys).
    pub fn display(&mut self, value: impl std::fmt::Display) -> Result<()> {
        self.str(&value.to_string())
    }

    /// An unsigned integer.
    pub fn u64(&mut self, value: u64) {
        self.start_field();
        // Writing to a String cannot fail.
        let _ = write!(self.buf, "{value}");
    }

    /// A nanosecond timestamp.
    pub fn nanos(&mut self, value: Nanos) {
        self.u64(value.0);
    }

    /// A flag as `0` or `1`.
    pub fn bool01(&mut self, value: bool) {
        self.u64(u64::from(value));
    }

    /// A finite f64 in shortest round-trip form (see [`push_f64`]); NaN and infinities are
    /// errors.
    pub fn f64(&mut self, value: f64) -> Result<()> {
        let column = self.start_field();
        if !value.is_finite() {
            let kind = ErrorKind::NonFinite {
                field: self.name(column),
                text: value.to_string(),
            };
            return Err(Error::at(self.path, self.line, column, kind));
        }
        push_f64(self.buf, value);
        Ok(())
    }

    /// Several f64 fields.
    pub fn f64s(&mut self, values: impl IntoIterator<Item = f64>) -> Result<()> {
        values.into_iter().try_for_each(|v| self.f64(v))
    }

    /// 4 pixel corners as `c0x,c0y,...,c3x,c3y`.
    pub fn corners(&mut self, corners: &[Vector2<f64>; 4]) -> Result<()> {
        self.f64s(corners.iter().flat_map(|c| [c.x, c.y]))
    }

    /// A quaternion `qw,qx,qy,qz`.
    pub fn quaternion_wxyz(&mut self, q: &UnitQuaternion<f64>) -> Result<()> {
        self.f64s([q.w, q.i, q.j, q.k])
    }

    /// A quaternion `qx,qy,qz,qw`.
    pub fn quaternion_xyzw(&mut self, q: &UnitQuaternion<f64>) -> Result<()> {
        self.f64s([q.i, q.j, q.k, q.w])
    }

    /// A pose as `x,y,z,qw,qx,qy,qz`.
    pub fn pose_wxyz(&mut self, pose: &Isometry3<f64>) -> Result<()> {
        self.f64s(pose.translation.vector.iter().copied())?;
        self.quaternion_wxyz(&pose.rotation)
    }

    /// TUM seconds with 9 decimals, exact.
    pub fn seconds(&mut self, value: Nanos) {
        self.start_field();
        let _ = write!(
            self.buf,
            "{}.{:09}",
            value.0 / 1_000_000_000,
            value.0 % 1_000_000_000
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn written(value: f64) -> String {
        let mut buf = String::new();
        push_f64(&mut buf, value);
        buf
    }

    #[test]
    fn tiny_and_huge_floats_get_an_exponent_and_round_trip() {
        let cases = [
            (-9.708447863759129e-22, "-9.708447863759129e-22"),
            (1e-300, "1e-300"),
            (5e-324, "5e-324"),
            (9.999999999999999e-5, "9.999999999999999e-5"),
            (1e16, "1e16"),
            (-1.7976931348623157e308, "-1.7976931348623157e308"),
        ];
        for (value, text) in cases {
            assert_eq!(written(value), text);
            let back: f64 = text.parse().unwrap();
            assert_eq!(back.to_bits(), value.to_bits(), "{text}");
        }
    }

    #[test]
    fn ordinary_floats_are_written_as_display_writes_them() {
        let cases = [
            (0.0, "0"),
            (-0.0, "-0"),
            (1.0, "1"),
            (0.1, "0.1"),
            (1e-4, "0.0001"),
            (-0.3333333333333333, "-0.3333333333333333"),
            (123456.789, "123456.789"),
            (9999999999999998.0, "9999999999999998"),
        ];
        for (value, text) in cases {
            assert_eq!(written(value), text);
            assert_eq!(written(value), value.to_string());
            let back: f64 = text.parse().unwrap();
            assert_eq!(back.to_bits(), value.to_bits(), "{text}");
        }
    }
}
