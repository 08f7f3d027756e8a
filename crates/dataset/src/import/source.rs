//! Whitespace-separated source tables (`.dat` files of recorded datasets): `#` comment lines
//! and blank lines skipped, every other line exactly the expected number of fields, and every
//! bad field an error at `file:line:field`.

use std::path::{Path, PathBuf};

use crate::error::{Error, ErrorKind, Result};
use crate::fsutil::read_text;

/// A source file read into memory, with the names of its columns (for error messages).
pub(crate) struct Table {
    path: PathBuf,
    text: String,
    names: &'static [&'static str],
}

/// One data line of a [`Table`].
pub(crate) struct Line<'a> {
    path: &'a Path,
    /// 1-based line number in the file.
    pub(crate) number: usize,
    names: &'static [&'static str],
    values: Vec<&'a str>,
}

impl Table {
    /// Reads `path`; `names` are its columns, in order.
    pub(crate) fn read(path: &Path, names: &'static [&'static str]) -> Result<Self> {
        Ok(Self {
            path: path.to_path_buf(),
            text: read_text(path)?,
            names,
        })
    }

    /// The file's path.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// The data lines, in file order; a line with the wrong number of fields is an error.
    pub(crate) fn lines(&self) -> impl Iterator<Item = Result<Line<'_>>> {
        self.text.split('\n').enumerate().filter_map(|(i, raw)| {
            let trimmed = raw.trim();
            if trimmed.is_empty() || trimmed.starts_with('#') {
                return None;
            }
            let values: Vec<&str> = trimmed.split_whitespace().collect();
            let number = i + 1;
            if values.len() != self.names.len() {
                let kind = ErrorKind::ColumnCount {
                    expected: self.names.len(),
                    found: values.len(),
                };
                let column = values.len().min(self.names.len()) + 1;
                return Some(Err(Error::at(&self.path, number, column, kind)));
            }
            Some(Ok(Line {
                path: &self.path,
                number,
                names: self.names,
                values,
            }))
        })
    }
}

impl Line<'_> {
    fn error(&self, column: usize, expected: &'static str) -> Error {
        let kind = ErrorKind::BadNumber {
            field: self.names[column - 1].to_string(),
            text: self.values[column - 1].to_string(),
            expected,
        };
        Error::at(self.path, self.number, column, kind)
    }

    /// An error about field `column` (1-based) of this line.
    pub(crate) fn invalid(&self, column: usize, message: &str) -> Error {
        let kind = ErrorKind::Invalid(format!(
            "field `{}` = {}: {message}",
            self.names[column - 1],
            self.values[column - 1]
        ));
        Error::at(self.path, self.number, column, kind)
    }

    /// Field `column` (1-based) as Unix seconds, converted exactly to nanoseconds.
    pub(crate) fn unix_ns(&self, column: usize) -> Result<u64> {
        exact_seconds_ns(self.values[column - 1])
            .ok_or_else(|| self.error(column, "Unix seconds (digits, at most 9 decimals)"))
    }

    /// Field `column` (1-based) as a finite f64.
    pub(crate) fn f64(&self, column: usize) -> Result<f64> {
        self.values[column - 1]
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.error(column, "a finite number"))
    }

    /// Field `column` (1-based) as a finite f64 that satisfies `ok`, described by `rule`.
    pub(crate) fn f64_where(
        &self,
        column: usize,
        rule: &str,
        ok: impl Fn(f64) -> bool,
    ) -> Result<f64> {
        let value = self.f64(column)?;
        if ok(value) {
            Ok(value)
        } else {
            Err(self.invalid(column, &format!("must be {rule}")))
        }
    }

    /// Field `column` (1-based) as an unsigned 32-bit integer.
    pub(crate) fn u32(&self, column: usize) -> Result<u32> {
        self.values[column - 1]
            .parse()
            .map_err(|_| self.error(column, "an unsigned 32-bit integer"))
    }
}

/// `s[.f…]` with at most 9 decimals, exactly in nanoseconds: never through an f64, whose 53
/// bits hold a Unix time of 2009 only to about 0.24 µs, so that ns times would depend on
/// rounding (and an f32 loses whole minutes).
pub(crate) fn exact_seconds_ns(text: &str) -> Option<u64> {
    let (int, frac) = text.split_once('.').unwrap_or((text, ""));
    let digits = |s: &str| s.bytes().all(|b| b.is_ascii_digit());
    if int.is_empty() || !digits(int) || frac.len() > 9 || !digits(frac) {
        return None;
    }
    let secs: u64 = int.parse().ok()?;
    let frac_ns: u64 = if frac.is_empty() {
        0
    } else {
        // At most 9 digits, so the exponent is 0..=9.
        frac.parse::<u64>().ok()? * 10u64.pow(u32::try_from(9 - frac.len()).ok()?)
    };
    secs.checked_mul(1_000_000_000)?.checked_add(frac_ns)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_seconds_keep_every_digit() {
        assert_eq!(
            exact_seconds_ns("1248444187.156"),
            Some(1_248_444_187_156_000_000)
        );
        assert_eq!(exact_seconds_ns("1.000000001"), Some(1_000_000_001));
        assert_eq!(exact_seconds_ns("7"), Some(7_000_000_000));
        assert_eq!(exact_seconds_ns("7."), Some(7_000_000_000));
        for bad in [
            "",
            ".5",
            "-1.0",
            "1e9",
            "1.0000000001",
            "1.2.3",
            "nan",
            "18446744074",
        ] {
            assert_eq!(exact_seconds_ns(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn lines_skip_comments_and_blank_lines_and_check_the_field_count() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("R.dat");
        std::fs::write(&path, "# c\r\n1.5 \t 2 \r\n\r\n  # c2\n3 4 5\n").unwrap();
        let table = Table::read(&path, &["t", "v"]).unwrap();
        let lines: Vec<Result<Line<'_>>> = table.lines().collect();
        assert_eq!(lines.len(), 2);
        let first = lines[0].as_ref().unwrap();
        assert_eq!(first.number, 2);
        assert_eq!(first.unix_ns(1).unwrap(), 1_500_000_000);
        assert_eq!(first.f64(2).unwrap(), 2.0);
        let msg = lines[1].as_ref().err().unwrap().to_string();
        assert!(
            msg.ends_with("R.dat:5:3: wrong column count: expected 2 fields, found 3"),
            "{msg}"
        );
    }

    #[test]
    fn bad_fields_name_file_line_and_field() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("R.dat");
        std::fs::write(&path, "1.5 abc\nx 1\n1 inf\n").unwrap();
        let table = Table::read(&path, &["time [s]", "range [m]"]).unwrap();
        let lines: Vec<Line<'_>> = table.lines().map(|l| l.unwrap()).collect();
        let msg = lines[0].f64(2).unwrap_err().to_string();
        assert!(
            msg.ends_with("R.dat:1:2: field `range [m]`: cannot parse \"abc\" as a finite number"),
            "{msg}"
        );
        let msg = lines[1].unix_ns(1).unwrap_err().to_string();
        assert!(msg.contains("R.dat:2:1: field `time [s]`"), "{msg}");
        assert!(lines[2].f64(2).is_err(), "infinity is not a reading");
        let msg = lines[0]
            .f64_where(1, "≥ 2", |v| v >= 2.0)
            .unwrap_err()
            .to_string();
        assert!(
            msg.ends_with("R.dat:1:1: field `time [s]` = 1.5: must be ≥ 2"),
            "{msg}"
        );
    }
}
