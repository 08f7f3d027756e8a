//! Generic machinery for the line-oriented tables (EuRoC-style CSV and TUM): header check,
//! field parsing with locations, time-order checks, and deterministic writing.
//!
//! Each file's row type implements [`TableRow`]; [`read_rows`] and [`write_rows`] do the rest.

mod fields;
mod writer;

use std::path::Path;

pub use fields::Fields;
pub use writer::RowWriter;

use crate::error::{Error, ErrorKind, Result};
use crate::fsutil::{lines, read_text, write_file};
use crate::types::Nanos;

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
        let found = if line.trim().is_empty() {
            0
        } else {
            values.len()
        };
        if found != names.len() {
            let column = found.min(names.len()) + 1;
            let kind = ErrorKind::ColumnCount {
                expected: names.len(),
                found,
            };
            return Err(Error::at(path, line_no, column, kind));
        }
        let mut fields = Fields::new(path, line_no, &names, values);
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
        let mut out = RowWriter::new(path, line, &names, separator, &mut buf);
        row.write(&mut out)?;
        let written = out.fields_written();
        debug_assert_eq!(written, names.len(), "{}: wrong field count", R::header());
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

#[cfg(test)]
mod tests;
