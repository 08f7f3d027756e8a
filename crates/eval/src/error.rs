//! The crate's error type.

use std::io;
use std::path::PathBuf;

/// Why an evaluation step failed. Display is one line; file errors start with
/// `<path>:<line>: ` (1-based line) or `<path>: `.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvalError {
    /// The file could not be opened or read. The I/O error is part of the message (not a
    /// `source`), so the one-line Display is complete on its own.
    #[error("{}: cannot read: {error}", path.display())]
    Io {
        /// The file, as the caller named it.
        path: PathBuf,
        /// What the operating system said.
        error: io::Error,
    },
    /// A line of a trajectory file is malformed.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file, as the caller named it.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// A trajectory file holds no poses (only comments or nothing).
    #[error("{}: no poses in file", path.display())]
    EmptyFile {
        /// The file, as the caller named it.
        path: PathBuf,
    },
    /// A trajectory was built from different numbers of timestamps and poses.
    #[error("trajectory has {stamps} timestamps but {poses} poses")]
    StampPoseMismatch {
        /// Number of timestamps.
        stamps: usize,
        /// Number of poses.
        poses: usize,
    },
    /// A metric got two trajectories of different lengths (associate them first).
    #[error(
        "reference has {reference} poses but estimate has {estimate}; associate them by timestamp first"
    )]
    LengthMismatch {
        /// Number of reference poses.
        reference: usize,
        /// Number of estimated poses.
        estimate: usize,
    },
    /// A metric or an alignment got no poses.
    #[error("no poses to evaluate")]
    NoPoses,
    /// No timestamp of one trajectory is within `t_max_diff` of the other's.
    #[error(
        "found no matching timestamps between reference and estimate with t_max_diff {t_max_diff} s and t_offset {t_offset} s"
    )]
    NoMatches {
        /// The largest accepted time difference, seconds.
        t_max_diff: f64,
        /// The offset added to the estimate's timestamps, seconds.
        t_offset: f64,
    },
    /// The positions span less than a plane, so Umeyama's rotation is not unique.
    #[error(
        "degenerate covariance rank {rank} (need at least 2), Umeyama alignment is not possible"
    )]
    DegenerateAlignment {
        /// Number of singular values of the cross-covariance above machine epsilon.
        rank: usize,
    },
    /// The RPE delta is not usable (zero frames, negative or non-finite metres).
    #[error("invalid RPE delta: {0}")]
    InvalidDelta(String),
    /// Reading a DATASET/ or RESULTS/ file failed; the reader's one-line message
    /// (`<file>:<line>:<column>: …`) is shown as is.
    #[error(transparent)]
    Dataset(#[from] nekton_dataset::Error),
    /// The dataset has a robot that the results lack.
    #[error(
        "{}: no results for robot {robot:?} of the dataset (results have: {})",
        results.display(),
        if have.is_empty() { "none".to_string() } else { have.join(", ") }
    )]
    MissingRobot {
        /// The RESULTS/ directory.
        results: PathBuf,
        /// The dataset's robot without results.
        robot: String,
        /// The robots the results have.
        have: Vec<String>,
    },
    /// A robot's estimate shares no timestamp with its ground truth.
    #[error("{robot}: {message}")]
    Robot {
        /// The robot.
        robot: String,
        /// What is wrong.
        message: String,
    },
    /// Writing the report failed.
    #[error("{}: {message}", path.display())]
    Report {
        /// The file or directory being written.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The RPE delta selected no pose pairs.
    #[error("RPE delta {delta} produced no pose pairs; try a lower delta or a looser tolerance")]
    NoPairs {
        /// The delta with its unit, e.g. `1 m` or `10 frames`.
        delta: String,
    },
}
