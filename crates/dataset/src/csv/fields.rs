//! Parsing the fields of one row.

use std::path::Path;
use std::str::FromStr;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector2, Vector3};

use crate::error::{Error, ErrorKind, Result};
use crate::types::{Nanos, TagId, unit_quaternion};

/// The fields of one row being parsed, consumed left to right; every error names the file,
/// the line and the field.
pub struct Fields<'a> {
    path: &'a Path,
    line: usize,
    names: &'a [&'static str],
    values: Vec<&'a str>,
    next: usize,
}

impl<'a> Fields<'a> {
    /// The row at `line` of `path`, split into `values`; `names` are the header's fields.
    pub(super) fn new(
        path: &'a Path,
        line: usize,
        names: &'a [&'static str],
        values: Vec<&'a str>,
    ) -> Self {
        Self {
            path,
            line,
            names,
            values,
            next: 0,
        }
    }

    /// An error at field `column` (1-based) of this row.
    pub fn error_at(&self, column: usize, kind: ErrorKind) -> Error {
        Error::at(self.path, self.line, column, kind)
    }

    /// The 1-based index of the field the next call consumes.
    pub fn next_column(&self) -> usize {
        self.next + 1
    }

    /// The header name of field `column` (1-based).
    pub fn field_name(&self, column: usize) -> String {
        self.names
            .get(column - 1)
            .map_or_else(|| format!("#{column}"), |name| (*name).to_string())
    }

    /// The next field as text, with its 1-based column.
    fn raw(&mut self) -> Result<(usize, &'a str)> {
        let column = self.next + 1;
        let value = self.values.get(self.next).copied().ok_or_else(|| {
            let kind = ErrorKind::Invalid(format!(
                "row parser reads more than the {} fields of the header",
                self.values.len()
            ));
            self.error_at(column, kind)
        })?;
        self.next += 1;
        Ok((column, value))
    }

    fn number<T: FromStr>(&mut self, expected: &'static str) -> Result<T> {
        let (column, text) = self.raw()?;
        text.parse().map_err(|_| {
            let kind = ErrorKind::BadNumber {
                field: self.field_name(column),
                text: text.to_string(),
                expected,
            };
            self.error_at(column, kind)
        })
    }

    /// The next field as a non-empty string (CSV fields cannot contain `,`).
    pub fn str(&mut self) -> Result<&'a str> {
        let (column, text) = self.raw()?;
        if text.is_empty() {
            let kind = ErrorKind::Invalid(format!("field `{}` is empty", self.field_name(column)));
            return Err(self.error_at(column, kind));
        }
        Ok(text)
    }

    /// The next field parsed with `FromStr`, the parser's message becoming the error.
    pub fn parse_with<T>(&mut self) -> Result<T>
    where
        T: FromStr,
        T::Err: std::fmt::Display,
    {
        let column = self.next_column();
        let text = self.str()?;
        text.parse().map_err(|e: T::Err| {
            let kind = ErrorKind::Invalid(format!("field `{}`: {e}", self.field_name(column)));
            self.error_at(column, kind)
        })
    }

    /// The next field as an unsigned 64-bit integer.
    pub fn u64(&mut self) -> Result<u64> {
        self.number("an unsigned integer")
    }

    /// The next field as an unsigned 32-bit integer.
    pub fn u32(&mut self) -> Result<u32> {
        self.number("an unsigned 32-bit integer")
    }

    /// The next field as a nanosecond timestamp.
    pub fn nanos(&mut self) -> Result<Nanos> {
        self.u64().map(Nanos)
    }

    /// The next field as a tag id.
    pub fn tag_id(&mut self) -> Result<TagId> {
        self.u32().map(TagId)
    }

    /// The next field as a flag written `0` or `1`.
    pub fn bool01(&mut self) -> Result<bool> {
        let (column, text) = self.raw()?;
        match text {
            "0" => Ok(false),
            "1" => Ok(true),
            _ => {
                let kind = ErrorKind::Invalid(format!(
                    "field `{}`: expected 0 or 1, found {text:?}",
                    self.field_name(column)
                ));
                Err(self.error_at(column, kind))
            }
        }
    }

    /// The next field as a finite f64 (NaN and infinities are errors).
    pub fn f64(&mut self) -> Result<f64> {
        let column = self.next_column();
        let value: f64 = self.number("a number")?;
        if !value.is_finite() {
            let kind = ErrorKind::NonFinite {
                field: self.field_name(column),
                text: self.values[column - 1].to_string(),
            };
            return Err(self.error_at(column, kind));
        }
        Ok(value)
    }

    /// The next 2 fields as a vector.
    pub fn vector2(&mut self) -> Result<Vector2<f64>> {
        Ok(Vector2::new(self.f64()?, self.f64()?))
    }

    /// The next 3 fields as a vector.
    pub fn vector3(&mut self) -> Result<Vector3<f64>> {
        Ok(Vector3::new(self.f64()?, self.f64()?, self.f64()?))
    }

    /// The next 8 fields as 4 pixel corners `c0x,c0y,...,c3x,c3y`.
    pub fn corners(&mut self) -> Result<[Vector2<f64>; 4]> {
        Ok([
            self.vector2()?,
            self.vector2()?,
            self.vector2()?,
            self.vector2()?,
        ])
    }

    /// The next 4 fields as a quaternion, `w` first (EuRoC); see [`Fields::quaternion_xyzw`].
    pub fn quaternion_wxyz(&mut self) -> Result<UnitQuaternion<f64>> {
        let first = self.next_column();
        let (w, x, y, z) = (self.f64()?, self.f64()?, self.f64()?, self.f64()?);
        self.unit(first, Quaternion::new(w, x, y, z))
    }

    /// The next 4 fields as a quaternion, `w` last (TUM). Normalised if its norm is within
    /// 1e-6 of 1, an error naming the row otherwise.
    pub fn quaternion_xyzw(&mut self) -> Result<UnitQuaternion<f64>> {
        let first = self.next_column();
        let (x, y, z, w) = (self.f64()?, self.f64()?, self.f64()?, self.f64()?);
        self.unit(first, Quaternion::new(w, x, y, z))
    }

    fn unit(&self, first: usize, q: Quaternion<f64>) -> Result<UnitQuaternion<f64>> {
        unit_quaternion(q).map_err(|norm| {
            let fields = (first..first + 4)
                .map(|c| self.field_name(c))
                .collect::<Vec<_>>()
                .join(",");
            self.error_at(first, ErrorKind::NonUnitQuaternion { fields, norm })
        })
    }

    /// The next 3 + 4 fields as a pose: position `x,y,z` then quaternion `qw,qx,qy,qz`.
    pub fn pose_wxyz(&mut self) -> Result<Isometry3<f64>> {
        let t = self.vector3()?;
        let q = self.quaternion_wxyz()?;
        Ok(Isometry3::from_parts(Translation3::from(t), q))
    }

    /// The next field as TUM seconds (`s.fffffffff`), exactly converted to nanoseconds;
    /// other float spellings (`1.4e9`) are accepted and rounded to the nearest nanosecond.
    pub fn seconds(&mut self) -> Result<Nanos> {
        let column = self.next_column();
        let (_, text) = self.raw()?;
        parse_seconds(text).ok_or_else(|| {
            let kind = ErrorKind::BadNumber {
                field: self.field_name(column),
                text: text.to_string(),
                expected: "non-negative seconds",
            };
            self.error_at(column, kind)
        })
    }
}

/// `s[.fffffffff]` exactly, else any finite non-negative f64 rounded to nanoseconds.
pub(super) fn parse_seconds(text: &str) -> Option<Nanos> {
    let (int, frac) = text.split_once('.').unwrap_or((text, ""));
    let digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
    if !int.is_empty() && digits(int) && frac.len() <= 9 && digits(frac) {
        let secs: u64 = int.parse().ok()?;
        let frac_ns: u64 = if frac.is_empty() {
            0
        } else {
            // At most 9 digits, so the exponent is 0..=9.
            frac.parse::<u64>().ok()? * 10u64.pow(u32::try_from(9 - frac.len()).ok()?)
        };
        return secs
            .checked_mul(1_000_000_000)?
            .checked_add(frac_ns)
            .map(Nanos);
    }
    let secs: f64 = text.parse().ok()?;
    let ns = (secs * 1e9).round();
    if !(secs.is_finite() && ns >= 0.0 && ns < u64::MAX as f64) {
        return None;
    }
    // `u64::MAX as f64` rounds up to 2^64, so `<` keeps the cast in range: nothing truncates.
    #[allow(clippy::cast_possible_truncation)]
    let ns = ns as u64;
    Some(Nanos(ns))
}
