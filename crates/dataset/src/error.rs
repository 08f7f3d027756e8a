//! The crate's error type: where (file, line, column) and what.

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A 1-based position inside a file.
///
/// In CSV and TUM files `column` is the 1-based field index; in JSON and YAML files it is the
/// 1-based character column the parser reported. `column` is `None` when only the line is known
/// (a semantic error in one JSONL record or one YAML key).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Location {
    /// 1-based line.
    pub line: usize,
    /// 1-based field index (CSV, TUM) or character column (JSON, YAML), when known.
    pub column: Option<usize>,
}

/// Why reading or writing a DATASET/ or RESULTS/ file failed.
///
/// Display is one line: `<path>:<line>:<column>: <message>` when the position is known,
/// `<path>:<line>: <message>` when only the line is, `<path>: <message>` otherwise, and just
/// `<message>` for the rare error that concerns no single file (a dataset/results mismatch).
#[derive(Debug)]
pub struct Error {
    /// The file or directory concerned, as the caller named it.
    pub path: Option<PathBuf>,
    /// Where in the file, when known.
    pub location: Option<Location>,
    /// What went wrong.
    pub kind: ErrorKind,
}

/// What went wrong; the `Display` of each case is the message part of [`Error`]'s line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ErrorKind {
    /// A file the format requires is absent.
    #[error("missing file")]
    MissingFile,
    /// A per-robot file is absent because the robot has no such stream at all (a recorded
    /// dataset without a camera or an IMU, say).
    #[error("missing file: {robot} has no {stream} stream (it has {present})")]
    MissingStream {
        /// The robot.
        robot: String,
        /// The stream's directory, e.g. `cam0/`.
        stream: String,
        /// The stream directories it has, e.g. `odom0/, rb0/, groundtruth/`, or `none`.
        present: String,
    },
    /// The first line of a CSV file is not the header the format fixes.
    #[error("wrong header: expected {expected:?}, found {found:?}")]
    WrongHeader {
        /// The header the format fixes.
        expected: String,
        /// The first line of the file.
        found: String,
    },
    /// A row has more or fewer fields than the header.
    #[error("wrong column count: expected {expected} fields, found {found}")]
    ColumnCount {
        /// Number of fields in the header.
        expected: usize,
        /// Number of fields in the row.
        found: usize,
    },
    /// A field that must be a number is not one.
    #[error("field `{field}`: cannot parse {text:?} as {expected}")]
    BadNumber {
        /// The field's name (from the header).
        field: String,
        /// The text found.
        text: String,
        /// What was expected, e.g. "an unsigned integer".
        expected: &'static str,
    },
    /// A float is NaN or infinite (never allowed in a file, neither read nor written).
    #[error("field `{field}`: value {text:?} is not finite")]
    NonFinite {
        /// The field's name.
        field: String,
        /// The value as text.
        text: String,
    },
    /// A timestamp goes back in time (or repeats where that is not allowed).
    #[error(
        "timestamp {found} ns is not {} the previous timestamp {previous} ns",
        if *strict { "after" } else { "at or after" }
    )]
    NonMonotonic {
        /// The previous row's timestamp.
        previous: u64,
        /// This row's timestamp.
        found: u64,
        /// Whether timestamps must be strictly increasing (else non-decreasing).
        strict: bool,
    },
    /// A quaternion's norm is further than 1e-6 from 1.
    #[error("quaternion ({fields}) has norm {norm}, not within 1e-6 of 1")]
    NonUnitQuaternion {
        /// The quaternion's field names, e.g. "qw,qx,qy,qz".
        fields: String,
        /// Its norm.
        norm: f64,
    },
    /// `format` in manifest.json is not the one this reader expects.
    #[error("unknown format {found} (expected {expected:?})")]
    UnknownFormat {
        /// The format name this reader reads.
        expected: &'static str,
        /// The `format` value found, as JSON (or `<missing>`).
        found: String,
    },
    /// `version` in manifest.json is not one this build reads.
    #[error("unsupported format version {found} (this build reads version {supported})")]
    UnknownVersion {
        /// The versions this build reads, e.g. `1 or 2`.
        supported: &'static str,
        /// The `version` value found, as JSON (or `<missing>`).
        found: String,
    },
    /// JSON or YAML syntax error, or a key with the wrong type or missing.
    #[error("{0}")]
    Parse(String),
    /// A value that is well-formed but not allowed (e.g. a bad robot name, `delivered = 2`).
    #[error("{0}")]
    Invalid(String),
    /// The destination of a writer exists and `force` was not given.
    #[error("already exists; pass --force to replace it")]
    AlreadyExists,
    /// A RESULTS/ directory was computed on another dataset.
    #[error("results were computed on dataset {results:?}, but the dataset is {dataset:?}")]
    DatasetMismatch {
        /// `dataset` in the results manifest.
        results: String,
        /// `scenario` in the dataset manifest.
        dataset: String,
    },
    /// Any other I/O error.
    #[error("I/O error: {0}")]
    Io(#[source] io::Error),
}

impl Error {
    /// An error about a whole file.
    pub fn file(path: impl AsRef<Path>, kind: ErrorKind) -> Self {
        Self {
            path: Some(path.as_ref().to_path_buf()),
            location: None,
            kind,
        }
    }

    /// An error at a 1-based line and column of a file.
    pub fn at(path: impl AsRef<Path>, line: usize, column: usize, kind: ErrorKind) -> Self {
        Self {
            path: Some(path.as_ref().to_path_buf()),
            location: Some(Location {
                line,
                column: Some(column),
            }),
            kind,
        }
    }

    /// An error at a 1-based line of a file, column unknown.
    pub fn at_line(path: impl AsRef<Path>, line: usize, kind: ErrorKind) -> Self {
        Self {
            path: Some(path.as_ref().to_path_buf()),
            location: Some(Location { line, column: None }),
            kind,
        }
    }

    /// An I/O error on `path`; "not found" becomes [`ErrorKind::MissingFile`].
    pub fn io(path: impl AsRef<Path>, err: io::Error) -> Self {
        let kind = if err.kind() == io::ErrorKind::NotFound {
            ErrorKind::MissingFile
        } else {
            ErrorKind::Io(err)
        };
        Self::file(path, kind)
    }

    /// A [`ErrorKind::Invalid`] error about a whole file.
    pub(crate) fn invalid(path: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self::file(path, ErrorKind::Invalid(message.into()))
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(path) = &self.path {
            write!(f, "{}", path.display())?;
            if let Some(loc) = &self.location {
                write!(f, ":{}", loc.line)?;
                if let Some(column) = loc.column {
                    write!(f, ":{column}")?;
                }
            }
            f.write_str(": ")?;
        }
        // Messages quote outside text with `{:?}`, so they cannot contain a line break; parser
        // messages (serde) are flattened where they are built.
        write!(f, "{}", self.kind)
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        std::error::Error::source(&self.kind)
    }
}

/// Flattens a parser's message to one line and drops its trailing ` at line L column C`, which
/// the [`Location`] already carries.
pub(crate) fn one_line_message(message: &str) -> String {
    let flat: String = message
        .chars()
        .map(|c| if c.is_control() { ' ' } else { c })
        .collect();
    if let Some(idx) = flat.rfind(" at line ") {
        let tail = &flat[idx + " at line ".len()..];
        let mut parts = tail.split(" column ");
        let is_position = matches!(
            (parts.next(), parts.next(), parts.next()),
            (Some(l), Some(c), None)
                if !l.is_empty() && !c.is_empty()
                    && l.bytes().all(|b| b.is_ascii_digit())
                    && c.bytes().all(|b| b.is_ascii_digit())
        );
        if is_position {
            return flat[..idx].to_string();
        }
    }
    flat
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn display_with_line_and_column() {
        let e = Error::at(
            "d/imu0/data.csv",
            3,
            2,
            ErrorKind::ColumnCount {
                expected: 7,
                found: 6,
            },
        );
        assert_eq!(
            e.to_string(),
            "d/imu0/data.csv:3:2: wrong column count: expected 7 fields, found 6"
        );
    }

    #[test]
    fn display_without_location_or_path() {
        let e = Error::file("d/manifest.json", ErrorKind::MissingFile);
        assert_eq!(e.to_string(), "d/manifest.json: missing file");
        let e = Error {
            path: None,
            location: None,
            kind: ErrorKind::DatasetMismatch {
                results: "a".into(),
                dataset: "b".into(),
            },
        };
        assert_eq!(
            e.to_string(),
            "results were computed on dataset \"a\", but the dataset is \"b\""
        );
    }

    #[test]
    fn parser_messages_become_one_line() {
        assert_eq!(
            one_line_message("missing field `x` at line 3 column 7"),
            "missing field `x`"
        );
        assert_eq!(one_line_message("a\nb at line x"), "a b at line x");
    }

    #[test]
    fn not_found_is_missing_file() {
        let e = Error::io("x.csv", io::Error::from(io::ErrorKind::NotFound));
        assert!(matches!(e.kind, ErrorKind::MissingFile));
    }
}
