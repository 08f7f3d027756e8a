//! Generic machinery for the line-oriented tables (EuRoC-style CSV and TUM): header check,
//! field parsing with locations, time-order checks, and deterministic writing.
//!
//! Each file's row type implements [`TableRow`]; [`read_rows`] and [`write_rows`] do the rest.

use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector2, Vector3};

use crate::error::{Error, ErrorKind, Result};
use crate::fsutil::{lines, read_text, write_file};
use crate::types::{Nanos, TagId, unit_quaternion};

/// The text dialect of a table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dialect {
    /// EuRoC CSV: the first line is exactly [`TableRow::header`], fields are separated by `,`
    /// with no spaces.
    Csv,
    /// TUM trajectory: fields separated by whitespace (written as one space), lines starting with
    /// `#` are comments; the writer starts the file with `# ` + [`TableRow::header`].
    Tum,
}

/// How the timestamps of consecutive rows must relate (checked when reading and writing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimeOrder {
    /// No constraint (the table has no timestamp).
    Unordered,
    /// Strictly increasing: a per-sensor time series.
    StrictlyIncreasing,
    /// Non-decreasing: several rows may share a timestamp.
    NonDecreasing,
}

/// One row of a table file. Implemented by every CSV/TUM row type of this crate.
pub trait TableRow: Sized {
    /// The file's dialect.
    const DIALECT: Dialect = Dialect::Csv;
    /// The constraint on consecutive timestamps.
    const ORDER: TimeOrder = TimeOrder::Unordered;

    /// The header line: field names separated by `,` (CSV) or a space (TUM). It fixes the
    /// column count and names the fields in error messages.
    fn header() -> &'static str;

    /// The row's timestamp, which is the first field, when the table has one.
    fn timestamp(&self) -> Option<Nanos> {
        None
    }

    /// Parses one row; `fields` holds exactly as many fields as the header.
    fn parse(fields: &mut Fields<'_>) -> Result<Self>;

    /// Writes the row's fields in header order.
    fn write(&self, out: &mut RowWriter<'_>) -> Result<()>;
}

fn header_names<R: TableRow>() -> Vec<&'static str> {
    match R::DIALECT {
        Dialect::Csv => R::header().split(',').collect(),
        Dialect::Tum => R::header().split_whitespace().collect(),
    }
}

/// Reads a whole table file and checks its header, column counts, values and time order.
pub fn read_rows<R: TableRow>(path: impl AsRef<Path>) -> Result<Vec<R>> {
    let path = path.as_ref();
    let text = read_text(path)?;
    let names = header_names::<R>();
    let mut lines = lines(&text).into_iter();
    if R::DIALECT == Dialect::Csv {
        check_header(path, lines.next().map_or("", |(_, line)| line), R::header())?;
    }
    let mut rows: Vec<R> = Vec::new();
    let mut previous: Option<Nanos> = None;
    for (line_no, line) in lines {
        let values: Vec<&str> = match R::DIALECT {
            Dialect::Csv => line.split(',').collect(),
            Dialect::Tum if line.trim_start().starts_with('#') => continue,
            Dialect::Tum => line.split_whitespace().collect(),
        };
        let found = if line.trim().is_empty() { 0 } else { values.len() };
        if found != names.len() {
            let column = found.min(names.len()) + 1;
            let kind = ErrorKind::ColumnCount {
                expected: names.len(),
                found,
            };
            return Err(Error::at(path, line_no, column, kind));
        }
        let mut fields = Fields {
            path,
            line: line_no,
            names: &names,
            values,
            next: 0,
        };
        let row = R::parse(&mut fields)?;
        check_order::<R>(path, line_no, &mut previous, row.timestamp())?;
        rows.push(row);
    }
    Ok(rows)
}

/// Writes a whole table file (creating parent directories): header, then one line per row,
/// `\n`-terminated. Non-finite floats and out-of-order timestamps are errors, reported at the
/// line and field they would have had; nothing is written then.
pub fn write_rows<R: TableRow>(path: impl AsRef<Path>, rows: &[R]) -> Result<()> {
    let path = path.as_ref();
    let names = header_names::<R>();
    let mut buf = String::new();
    let separator = match R::DIALECT {
        Dialect::Csv => ',',
        Dialect::Tum => {
            buf.push_str("# ");
            ' '
        }
    };
    buf.push_str(R::header());
    buf.push('\n');
    let mut previous: Option<Nanos> = None;
    for (i, row) in rows.iter().enumerate() {
        let line = i + 2;
        check_order::<R>(path, line, &mut previous, row.timestamp())?;
        let mut out = RowWriter {
            path,
            line,
            names: &names,
            separator,
            column: 0,
            buf: &mut buf,
        };
        row.write(&mut out)?;
        debug_assert_eq!(out.column, names.len(), "{} writes a wrong field count", R::header());
        buf.push('\n');
    }
    write_file(path, buf.as_bytes())
}

fn check_header(path: &Path, found: &str, expected: &str) -> Result<()> {
    if found == expected {
        return Ok(());
    }
    let mut found_fields = found.split(',');
    let column = expected
        .split(',')
        .position(|name| found_fields.next() != Some(name))
        .unwrap_or(expected.split(',').count())
        + 1;
    let kind = ErrorKind::WrongHeader {
        expected: expected.to_string(),
        found: found.to_string(),
    };
    Err(Error::at(path, 1, column, kind))
}

fn check_order<R: TableRow>(
    path: &Path,
    line: usize,
    previous: &mut Option<Nanos>,
    current: Option<Nanos>,
) -> Result<()> {
    let Some(current) = current else {
        return Ok(());
    };
    if let Some(prev) = *previous {
        let ok = match R::ORDER {
            TimeOrder::Unordered => true,
            TimeOrder::StrictlyIncreasing => current > prev,
            TimeOrder::NonDecreasing => current >= prev,
        };
        if !ok {
            let kind = ErrorKind::NonMonotonic {
                previous: prev.0,
                found: current.0,
                strict: R::ORDER == TimeOrder::StrictlyIncreasing,
            };
            return Err(Error::at(path, line, 1, kind));
        }
    }
    *previous = Some(current);
    Ok(())
}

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
fn parse_seconds(text: &str) -> Option<Nanos> {
    let (int, frac) = text.split_once('.').unwrap_or((text, ""));
    let digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
    if !int.is_empty() && digits(int) && frac.len() <= 9 && digits(frac) {
        let secs: u64 = int.parse().ok()?;
        let frac_ns: u64 = if frac.is_empty() {
            0
        } else {
            frac.parse::<u64>().ok()? * 10u64.pow(9 - frac.len() as u32)
        };
        return secs.checked_mul(1_000_000_000)?.checked_add(frac_ns).map(Nanos);
    }
    let secs: f64 = text.parse().ok()?;
    let ns = (secs * 1e9).round();
    // `u64::MAX as f64` rounds up to 2^64, so `<` keeps the cast in range.
    (secs.is_finite() && ns >= 0.0 && ns < u64::MAX as f64).then_some(Nanos(ns as u64))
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

impl RowWriter<'_> {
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

    /// A finite f64 in Rust's shortest round-trip form; NaN and infinities are errors.
    pub fn f64(&mut self, value: f64) -> Result<()> {
        let column = self.start_field();
        if !value.is_finite() {
            let kind = ErrorKind::NonFinite {
                field: self.name(column),
                text: value.to_string(),
            };
            return Err(Error::at(self.path, self.line, column, kind));
        }
        let _ = write!(self.buf, "{value}");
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
    use std::fs;

    use super::*;
    use crate::rows::{DepthRow, ImuRow, VisibleRow};

    const IMU_HEADER: &str = "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],\
        w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]";

    /// Writes `text` to `imu0/data.csv` in a temp dir and reads it as IMU rows.
    fn read_imu_text(text: &str) -> Result<Vec<ImuRow>> {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("imu0").join("data.csv");
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(&path, text).unwrap();
        read_rows::<ImuRow>(&path)
    }

    fn imu_error(text: &str) -> String {
        read_imu_text(text).unwrap_err().to_string()
    }

    #[test]
    fn accepts_crlf_and_trailing_empty_line() {
        let text = format!("{IMU_HEADER}\r\n1,0,0,0,0,0,9.81\r\n2,0,0,0,0,0,9.81\r\n\r\n");
        let rows = read_imu_text(&text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].timestamp, Nanos(2));
        let no_final_newline = format!("{IMU_HEADER}\n1,0,0,0,0,0,9.81");
        assert_eq!(read_imu_text(&no_final_newline).unwrap().len(), 1);
    }

    #[test]
    fn rejects_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("depth0").join("data.csv");
        let msg = read_rows::<DepthRow>(&path).unwrap_err().to_string();
        assert!(msg.contains("depth0/data.csv: missing file"), "{msg}");
    }

    #[test]
    fn rejects_wrong_header() {
        let msg = imu_error("#timestamp [ns],wx,wy,wz,ax,ay,az\n");
        assert!(msg.contains("data.csv:1:2: wrong header"), "{msg}");
        assert!(msg.contains(IMU_HEADER), "shows the expected header: {msg}");
        assert!(msg.contains("#timestamp [ns],wx"), "shows the found header: {msg}");
        let msg = imu_error("");
        assert!(msg.contains("data.csv:1:1: wrong header"), "{msg}");
    }

    #[test]
    fn rejects_wrong_column_count() {
        let msg = imu_error(&format!("{IMU_HEADER}\n1,0,0,0,0,0,9.81\n2,0,0,0,0,0\n"));
        assert!(msg.contains("data.csv:3:7: wrong column count"), "{msg}");
        assert!(msg.contains("expected 7 fields, found 6"), "{msg}");
        let msg = imu_error(&format!("{IMU_HEADER}\n1,0,0,0,0,0,9.81,5\n"));
        assert!(msg.contains("data.csv:2:8: wrong column count"), "{msg}");
        let msg = imu_error(&format!("{IMU_HEADER}\n\n1,0,0,0,0,0,9.81\n"));
        assert!(msg.contains("data.csv:2:1: wrong column count"), "{msg}");
    }

    #[test]
    fn rejects_non_numeric_field() {
        let msg = imu_error(&format!("{IMU_HEADER}\n1,0,0,abc,0,0,9.81\n"));
        assert!(msg.contains("data.csv:2:4: field `w_RS_S_z [rad s^-1]`"), "{msg}");
        assert!(msg.contains("cannot parse \"abc\" as a number"), "{msg}");
        let msg = imu_error(&format!("{IMU_HEADER}\n-1,0,0,0,0,0,9.81\n"));
        assert!(msg.contains("data.csv:2:1:"), "{msg}");
        assert!(msg.contains("an unsigned integer"), "{msg}");
        let msg = imu_error(&format!("{IMU_HEADER}\n1, 0,0,0,0,0,9.81\n"));
        assert!(msg.contains("data.csv:2:2:"), "spaces are not allowed: {msg}");
    }

    #[test]
    fn rejects_nan() {
        let msg = imu_error(&format!("{IMU_HEADER}\n1,0,0,0,NaN,0,9.81\n"));
        assert!(msg.contains("data.csv:2:5: field `a_RS_S_x [m s^-2]`"), "{msg}");
        assert!(msg.contains("not finite"), "{msg}");
    }

    #[test]
    fn rejects_inf() {
        for inf in ["inf", "-inf", "1e400"] {
            let msg = imu_error(&format!("{IMU_HEADER}\n1,0,0,0,0,0,{inf}\n"));
            assert!(msg.contains("data.csv:2:7:"), "{msg}");
            assert!(msg.contains("not finite"), "{msg}");
        }
    }

    #[test]
    fn rejects_non_monotonic_timestamps() {
        let msg = imu_error(&format!("{IMU_HEADER}\n5,0,0,0,0,0,0\n4,0,0,0,0,0,0\n"));
        assert!(msg.contains("data.csv:3:1: timestamp 4 ns is not after"), "{msg}");
        // Strictly increasing: an equal timestamp is an error too.
        let msg = imu_error(&format!("{IMU_HEADER}\n5,0,0,0,0,0,0\n5,0,0,0,0,0,0\n"));
        assert!(msg.contains("data.csv:3:1:"), "{msg}");
    }

    #[test]
    fn equal_timestamps_ok_where_non_decreasing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("labels").join("visible.csv");
        let row = |t: u64, landmark: u32| {
            format!("{t},{landmark},7,1,2,3,4,5,6,7,8,2.5,1\n")
        };
        let header = VisibleRow::header();
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(&path, format!("{header}\n{}{}{}", row(5, 0), row(5, 1), row(6, 0))).unwrap();
        assert_eq!(read_rows::<VisibleRow>(&path).unwrap().len(), 3);
        fs::write(&path, format!("{header}\n{}{}", row(5, 0), row(4, 1))).unwrap();
        let msg = read_rows::<VisibleRow>(&path).unwrap_err().to_string();
        assert!(msg.contains("visible.csv:3:1: timestamp 4 ns is not at or after"), "{msg}");
    }

    #[test]
    fn writer_rejects_non_finite_and_disorder() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("depth0").join("data.csv");
        let row = |t: u64, depth_m: f64| DepthRow {
            timestamp: Nanos(t),
            depth_m,
        };
        let msg = write_rows(&path, &[row(1, 1.0), row(2, f64::NAN)])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("data.csv:3:2: field `depth [m]`: value \"NaN\""), "{msg}");
        assert!(!path.exists(), "nothing is written on error");
        let msg = write_rows(&path, &[row(2, 1.0), row(1, f64::INFINITY)])
            .unwrap_err()
            .to_string();
        assert!(msg.contains("data.csv:3:1: timestamp 1 ns"), "{msg}");
    }

    #[test]
    fn seconds_parse_exactly() {
        assert_eq!(parse_seconds("1.000000001"), Some(Nanos(1_000_000_001)));
        assert_eq!(parse_seconds("12.5"), Some(Nanos(12_500_000_000)));
        assert_eq!(parse_seconds("3"), Some(Nanos(3_000_000_000)));
        assert_eq!(parse_seconds("1.5e0"), Some(Nanos(1_500_000_000)));
        assert_eq!(
            parse_seconds("1403636579.763555527"),
            Some(Nanos(1_403_636_579_763_555_527))
        );
        for bad in ["-1", "x", "", "inf", "1e30"] {
            assert_eq!(parse_seconds(bad), None, "{bad}");
        }
    }
}
