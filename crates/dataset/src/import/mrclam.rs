//! MR.CLAM (UTIAS Multi-Robot Cooperative Localization and Mapping; Leung, Halpern, Barfoot &
//! Liu, IJRR 2011) → DATASET/ (format version 3).
//!
//! The source directory holds `Barcodes.dat`, `Landmark_Groundtruth.dat` and, per robot N,
//! `RobotN_Groundtruth.dat`, `RobotN_Odometry.dat` and `RobotN_Measurement.dat`
//! (whitespace-separated, `#` comments, Unix seconds). Robot N becomes `robotN`; subject
//! numbers of Barcodes.dat that have robot files are robots, those of Landmark_Groundtruth.dat
//! landmarks (their `landmark` number is the subject number).
//!
//! Its known pitfalls, and what the import does with each (every one counted in the
//! [`Summary`]):
//! - times are Unix seconds with milliseconds: read as exact decimals into ns (never through
//!   an f64), relative to the epoch, the earliest odometry sample of any robot;
//! - the measurement files' "Subject #" column holds barcodes: mapped through Barcodes.dat;
//!   a barcode in no row of it is dropped;
//! - readings of barcodes of robots are kept, with the robot's name as subject;
//! - a robot's *span* is where it has both odometry and ground truth: its odometry outside it
//!   is dropped, as are its readings outside it (before its first odometry sample, outside its
//!   ground truth, after its last odometry sample) and readings of it by others outside it
//!   (Robot1's ground truth ends about 128 s before its odometry);
//! - ground truth before the epoch is dropped (it would have negative times);
//! - repeated timestamps of odometry or ground truth are merged, the later row kept.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

mod summary;

use summary::format_seconds;
pub use summary::{RobotSummary, Summary};

use super::links::{self, Track};
use super::source::{Line, Table};
use crate::dataset::DatasetWriter;
use crate::error::{Error, ErrorKind, Result};
use crate::manifest::{DatasetManifest, LinkModel, Recording};
use crate::rows::{OdometryRow, PointLandmarkRow, RangeBearingRow, Subject, TumRow};
use crate::types::{LandmarkId, Nanos};

const BARCODES: &str = "Barcodes.dat";
const LANDMARKS: &str = "Landmark_Groundtruth.dat";
const BARCODE_COLUMNS: &[&str] = &["subject", "barcode"];
const LANDMARK_COLUMNS: &[&str] = &[
    "subject",
    "x [m]",
    "y [m]",
    "x std-dev [m]",
    "y std-dev [m]",
];
const TRUTH_COLUMNS: &[&str] = &["time [s]", "x [m]", "y [m]", "orientation [rad]"];
const ODOMETRY_COLUMNS: &[&str] = &[
    "time [s]",
    "forward velocity [m/s]",
    "angular velocity [rad/s]",
];
const MEASUREMENT_COLUMNS: &[&str] = &["time [s]", "barcode", "range [m]", "bearing [rad]"];

/// What `import mrclam` is asked to do, besides where from and to.
#[derive(Clone, Debug, PartialEq)]
pub struct Options {
    /// The dataset's name (the manifest's `scenario`); `None`: the source directory's name.
    pub name: Option<String>,
    /// The link model that `comm/links.csv` is drawn from.
    pub links: LinkModel,
    /// Replace an existing dataset at the destination.
    pub force: bool,
}

/// The link model's defaults: a 2.5 m range (D = 0.5) with a 0.5 m fall-off, about the median
/// distance between two robots of dataset 6 (2.3 m; a quarter of the pairs are over 3.5 m apart),
/// so that links come and go as the robots move in the 15 m × 8 m arena; the generator's 10 %
/// loss, 1200 bit/s, 192-byte messages and 1 s slots.
impl Default for Options {
    fn default() -> Self {
        Self {
            name: None,
            links: LinkModel {
                range_m: 2.5,
                falloff_m: 0.5,
                packet_loss: 0.1,
                bandwidth_bps: 1200.0,
                max_message_bytes: 192,
                slot_s: 1.0,
                seed: 0,
            },
            force: false,
        }
    }
}

/// A link-model setting, to name it in an error (the CLI names its flag).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkSetting {
    /// `range_m`.
    Range,
    /// `falloff_m`.
    Falloff,
    /// `packet_loss`.
    Loss,
    /// `bandwidth_bps`.
    Bandwidth,
    /// `max_message_bytes`.
    MaxMessageBytes,
    /// `slot_s`.
    Slot,
}

impl Options {
    /// Checks the link model's ranges; the error names the setting as `name` spells it.
    pub fn validate_named(&self, name: impl Fn(LinkSetting) -> &'static str) -> Result<()> {
        let l = &self.links;
        let checks = [
            (
                LinkSetting::Range,
                l.range_m,
                "in (0, 100000]",
                l.range_m > 0.0 && l.range_m <= 1e5,
            ),
            (
                LinkSetting::Falloff,
                l.falloff_m,
                "in (0, range]",
                l.falloff_m > 0.0 && l.falloff_m <= l.range_m,
            ),
            (
                LinkSetting::Loss,
                l.packet_loss,
                "in [0, 1)",
                (0.0..1.0).contains(&l.packet_loss),
            ),
            (
                LinkSetting::Bandwidth,
                l.bandwidth_bps,
                "in (0, 1e9]",
                l.bandwidth_bps > 0.0 && l.bandwidth_bps <= 1e9,
            ),
            (
                LinkSetting::MaxMessageBytes,
                f64::from(l.max_message_bytes),
                "in [16, 65535]",
                (16..=65535).contains(&l.max_message_bytes),
            ),
            (
                LinkSetting::Slot,
                l.slot_s,
                "in [0.001, 3600]",
                (1e-3..=3600.0).contains(&l.slot_s),
            ),
        ];
        for (setting, value, rule, ok) in checks {
            if !ok {
                return Err(Error {
                    path: None,
                    location: None,
                    kind: ErrorKind::Invalid(format!(
                        "{} = {value}: must be {rule}",
                        name(setting)
                    )),
                });
            }
        }
        Ok(())
    }
}

/// One robot's source files, parsed (Unix ns times).
struct SourceRobot {
    number: u32,
    name: String,
    /// `(t, x, y, θ)`, strictly increasing t.
    truth: Vec<(u64, f64, f64, f64)>,
    /// `(t, v, ω)`, strictly increasing t.
    odometry: Vec<(u64, f64, f64)>,
    /// `(t, barcode, range, bearing)`, non-decreasing t.
    readings: Vec<(u64, u32, f64, f64)>,
    summary: RobotSummary,
}

impl SourceRobot {
    /// Where it has both odometry and ground truth, Unix ns (inclusive).
    fn span(&self) -> Option<(u64, u64)> {
        let start = self.odometry.first()?.0.max(self.truth.first()?.0);
        let end = self.odometry.last()?.0.min(self.truth.last()?.0);
        (start <= end).then_some((start, end))
    }
}

/// Converts the MR.CLAM directory `dir` into a DATASET/ at `out` (written under a temporary
/// name and renamed when complete). Bad input is an error at `file:line:field`.
pub fn import(dir: &Path, out: &Path, options: &Options) -> Result<Summary> {
    options.validate_named(|s| match s {
        LinkSetting::Range => "range_m",
        LinkSetting::Falloff => "falloff_m",
        LinkSetting::Loss => "packet_loss",
        LinkSetting::Bandwidth => "bandwidth_bps",
        LinkSetting::MaxMessageBytes => "max_message_bytes",
        LinkSetting::Slot => "slot_s",
    })?;
    let name = match &options.name {
        Some(name) => name.clone(),
        None => default_name(dir)?,
    };
    // Fail on an existing destination before reading anything.
    let mut writer = DatasetWriter::create(out, options.force)?;
    let barcodes = read_barcodes(&dir.join(BARCODES))?;
    let landmarks = read_landmarks(&dir.join(LANDMARKS))?;
    let mut robots = discover_robots(dir)?;
    for robot in &robots {
        if landmarks.contains_key(&robot.number) {
            return Err(Error::invalid(
                dir.join(LANDMARKS),
                format!(
                    "subject {} is a robot ({}) and a landmark",
                    robot.number, robot.name
                ),
            ));
        }
    }
    let by_barcode: BTreeMap<u32, u32> = barcodes.iter().map(|(&s, &b)| (b, s)).collect();
    for robot in &mut robots {
        robot.summary.barcode = barcodes.get(&robot.number).copied();
    }
    let (epoch, epoch_robot, spans) = epoch_and_spans(dir, &robots)?;
    let names: BTreeMap<u32, String> = robots.iter().map(|r| (r.number, r.name.clone())).collect();

    let point_rows: Vec<PointLandmarkRow> = landmarks
        .iter()
        .map(|(&subject, &(x, y, sx, sy))| PointLandmarkRow {
            landmark: LandmarkId(subject),
            // A landmark without a barcode cannot be read, but its truth is still written.
            code: barcodes.get(&subject).copied().unwrap_or(0),
            position: Vector3::new(x, y, 0.0),
            sigma: Vector3::new(sx, sy, 0.0),
        })
        .collect();
    writer.write_point_landmarks(&point_rows)?;

    let context = Context {
        by_barcode: &by_barcode,
        landmarks: &landmarks,
        spans: &spans,
        names: &names,
        epoch,
    };
    let truth_xy: Vec<Vec<(u64, f64, f64)>> = robots
        .iter_mut()
        .map(|robot| write_robot(&mut writer, robot, &context))
        .collect::<Result<_>>()?;

    let tracks: Vec<Track<'_>> = robots
        .iter()
        .zip(&truth_xy)
        .map(|(r, truth)| Track {
            name: &r.name,
            span: r.summary.span,
            truth,
        })
        .collect();
    let link_rows = links::draw(&tracks, &options.links);
    writer.write_links(&link_rows)?;

    let manifest = DatasetManifest {
        scenario: name.clone(),
        robots: robots.iter().map(|r| r.name.clone()).collect(),
        generator: format!("nekton {} (import mrclam)", env!("CARGO_PKG_VERSION")),
    };
    let recording = Recording {
        source: "MR.CLAM (UTIAS Multi-Robot Cooperative Localization and Mapping; Leung, \
                 Halpern, Barfoot & Liu, IJRR 2011)"
            .to_string(),
        importer: "mrclam".to_string(),
        epoch_unix_ns: epoch,
        links: options.links.clone(),
    };
    let done = writer.finish_recorded(&manifest, &recording)?;
    Ok(Summary {
        name,
        out: done.root().to_path_buf(),
        landmarks: point_rows.len(),
        epoch_unix_ns: epoch,
        epoch_robot,
        robots: robots.into_iter().map(|r| r.summary).collect(),
        links: (
            link_rows.len(),
            link_rows.iter().filter(|l| l.delivered).count(),
        ),
        link_model: options.links.clone(),
    })
}

/// Each robot's span by subject number: Unix ns, inclusive.
type Spans = BTreeMap<u32, (u64, u64)>;

/// The epoch (the earliest odometry sample), the robot it is from, and every robot's span.
fn epoch_and_spans(dir: &Path, robots: &[SourceRobot]) -> Result<(u64, String, Spans)> {
    let first = robots
        .iter()
        .min_by_key(|r| r.odometry.first().map(|o| o.0))
        .ok_or_else(|| Error::invalid(dir, "no RobotN_Odometry.dat files"))?;
    let epoch = first.odometry.first().map_or(0, |o| o.0);
    let spans = robots
        .iter()
        .map(|r| {
            r.span().map(|s| (r.number, s)).ok_or_else(|| {
                Error::invalid(
                    dir,
                    format!(
                        "{}: its odometry and ground truth do not overlap in time",
                        r.name
                    ),
                )
            })
        })
        .collect::<Result<_>>()?;
    Ok((epoch, first.name.clone(), spans))
}

/// Writes one robot's ground truth, odometry and readings; returns its true `(t, x, y)`.
fn write_robot(
    writer: &mut DatasetWriter,
    robot: &mut SourceRobot,
    cx: &Context<'_>,
) -> Result<Vec<(u64, f64, f64)>> {
    let span = cx.spans[&robot.number];
    robot.summary.span = (span.0 - cx.epoch, span.1 - cx.epoch);
    let tum = convert_truth(robot, cx.epoch);
    writer.write_groundtruth_tum(&robot.name, &tum)?;
    let odometry = convert_odometry(robot, span, cx.epoch);
    writer.write_odometry(&robot.name, &odometry)?;
    let readings = convert_readings(robot, span, cx);
    writer.write_range_bearing(&robot.name, &readings)?;
    Ok(tum
        .iter()
        .map(|r| {
            let p = r.world_from_body.translation.vector;
            (r.timestamp.0, p.x, p.y)
        })
        .collect())
}

/// The source directory's name, as a dataset name.
fn default_name(dir: &Path) -> Result<String> {
    let canonical = dir.canonicalize().map_err(|e| Error::io(dir, e))?;
    canonical
        .file_name()
        .and_then(|n| n.to_str())
        .map(str::to_string)
        .ok_or_else(|| Error::invalid(dir, "has no name to call the dataset by; pass a name"))
}

/// Barcodes.dat: subject → barcode, both unique.
fn read_barcodes(path: &Path) -> Result<BTreeMap<u32, u32>> {
    let table = Table::read(path, BARCODE_COLUMNS)?;
    let mut by_subject = BTreeMap::new();
    let mut seen = BTreeSet::new();
    for line in table.lines() {
        let line = line?;
        let subject = line.u32(1)?;
        let barcode = line.u32(2)?;
        if by_subject.insert(subject, barcode).is_some() {
            return Err(line.invalid(1, "subject listed twice"));
        }
        if !seen.insert(barcode) {
            return Err(line.invalid(2, "barcode listed twice"));
        }
    }
    Ok(by_subject)
}

/// Landmark_Groundtruth.dat: subject → (x, y, σx, σy).
fn read_landmarks(path: &Path) -> Result<BTreeMap<u32, (f64, f64, f64, f64)>> {
    let table = Table::read(path, LANDMARK_COLUMNS)?;
    let mut landmarks = BTreeMap::new();
    for line in table.lines() {
        let line = line?;
        let subject = line.u32(1)?;
        let row = (
            line.f64(2)?,
            line.f64(3)?,
            line.f64_where(4, "≥ 0", |v| v >= 0.0)?,
            line.f64_where(5, "≥ 0", |v| v >= 0.0)?,
        );
        if landmarks.insert(subject, row).is_some() {
            return Err(line.invalid(1, "subject listed twice"));
        }
    }
    Ok(landmarks)
}

/// The robots of the directory: every N with a `RobotN_*.dat` file, each needing all three.
fn discover_robots(dir: &Path) -> Result<Vec<SourceRobot>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut numbers = BTreeSet::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let number = name
            .strip_prefix("Robot")
            .and_then(|rest| rest.split_once('_'))
            .filter(|(_, kind)| {
                ["Groundtruth.dat", "Odometry.dat", "Measurement.dat"].contains(kind)
            })
            .and_then(|(n, _)| n.parse::<u32>().ok());
        numbers.extend(number);
    }
    if numbers.is_empty() {
        return Err(Error::invalid(
            dir,
            "no RobotN_Odometry.dat, RobotN_Groundtruth.dat, RobotN_Measurement.dat files: not \
             an MR.CLAM directory",
        ));
    }
    numbers.into_iter().map(|n| read_robot(dir, n)).collect()
}

fn read_robot(dir: &Path, number: u32) -> Result<SourceRobot> {
    let file = |kind: &str| dir.join(format!("Robot{number}_{kind}.dat"));
    let mut summary = RobotSummary {
        name: format!("robot{number}"),
        ..RobotSummary::default()
    };
    let table = Table::read(&file("Groundtruth"), TRUTH_COLUMNS)?;
    let truth = read_series(&table, &mut summary.truth_repeats, |l| {
        Ok((l.f64(2)?, l.f64(3)?, l.f64(4)?))
    })?;
    let table = Table::read(&file("Odometry"), ODOMETRY_COLUMNS)?;
    let odometry = read_series(&table, &mut summary.odometry_repeats, |l| {
        Ok((l.f64(2)?, l.f64(3)?))
    })?;
    let table = Table::read(&file("Measurement"), MEASUREMENT_COLUMNS)?;
    let mut readings = Vec::new();
    let mut previous = 0u64;
    for line in table.lines() {
        let line = line?;
        let t = line.unix_ns(1)?;
        check_not_before(&table, &line, previous, t)?;
        previous = t;
        let barcode = line.u32(2)?;
        let range = line.f64_where(3, "≥ 0", |v| v >= 0.0)?;
        let bearing = line.f64_where(4, "in [-π, π]", |v| v.abs() <= std::f64::consts::PI)?;
        readings.push((t, barcode, range, bearing));
    }
    let seconds = |a: Option<u64>, b: Option<u64>| match (a, b) {
        (Some(a), Some(b)) => (b - a) as f64 * 1e-9,
        _ => 0.0,
    };
    summary.truth_s = seconds(truth.first().map(|r| r.0), truth.last().map(|r| r.0));
    summary.odometry_s = seconds(odometry.first().map(|r| r.0), odometry.last().map(|r| r.0));
    for (rows, table) in [
        (truth.is_empty(), "Groundtruth"),
        (odometry.is_empty(), "Odometry"),
    ] {
        if rows {
            return Err(Error::invalid(file(table), "has no data lines"));
        }
    }
    Ok(SourceRobot {
        number,
        name: summary.name.clone(),
        truth: truth
            .into_iter()
            .map(|(t, (x, y, th))| (t, x, y, th))
            .collect(),
        odometry: odometry.into_iter().map(|(t, (v, w))| (t, v, w)).collect(),
        readings,
        summary,
    })
}

/// A time series: time in column 1, the rest parsed by `values`; a time before the previous
/// is an error, a repeated time replaces the previous row (counted in `repeats`).
fn read_series<T>(
    table: &Table,
    repeats: &mut usize,
    values: impl Fn(&Line<'_>) -> Result<T>,
) -> Result<Vec<(u64, T)>> {
    let mut rows: Vec<(u64, T)> = Vec::new();
    for line in table.lines() {
        let line = line?;
        let t = line.unix_ns(1)?;
        let value = values(&line)?;
        match rows.last_mut() {
            Some(last) if last.0 == t => {
                *repeats += 1;
                last.1 = value;
            }
            Some(last) => {
                check_not_before(table, &line, last.0, t)?;
                rows.push((t, value));
            }
            None => rows.push((t, value)),
        }
    }
    Ok(rows)
}

fn check_not_before(table: &Table, line: &Line<'_>, previous: u64, t: u64) -> Result<()> {
    if t >= previous {
        return Ok(());
    }
    let kind = ErrorKind::Invalid(format!(
        "field `time [s]`: {} s is before the previous line's {} s (times must not go back)",
        format_seconds(Nanos(t)),
        format_seconds(Nanos(previous))
    ));
    Err(Error::at(table.path(), line.number, 1, kind))
}

/// Ground truth from the epoch on, as T_W_B with z = 0 and the yaw about +z.
fn convert_truth(robot: &mut SourceRobot, epoch: u64) -> Vec<TumRow> {
    let before = robot.truth.iter().filter(|r| r.0 < epoch).count();
    robot.summary.truth_before_epoch = before;
    let rows: Vec<TumRow> = robot.truth[before..]
        .iter()
        .map(|&(t, x, y, theta)| TumRow {
            timestamp: Nanos(t - epoch),
            world_from_body: Isometry3::from_parts(
                Translation3::new(x, y, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
            ),
        })
        .collect();
    robot.summary.truth = rows.len();
    rows
}

/// Odometry inside the robot's span.
fn convert_odometry(robot: &mut SourceRobot, span: (u64, u64), epoch: u64) -> Vec<OdometryRow> {
    let rows: Vec<OdometryRow> = robot
        .odometry
        .iter()
        .filter(|o| span.0 <= o.0 && o.0 <= span.1)
        .map(|&(t, v, w)| OdometryRow {
            timestamp: Nanos(t - epoch),
            v_mps: v,
            w_radps: w,
        })
        .collect();
    robot.summary.odometry_outside_truth = robot.odometry.len() - rows.len();
    robot.summary.odometry = rows.len();
    rows
}

/// What turning readings into `rb0/` rows needs to know about the other files.
struct Context<'a> {
    by_barcode: &'a BTreeMap<u32, u32>,
    landmarks: &'a BTreeMap<u32, (f64, f64, f64, f64)>,
    spans: &'a Spans,
    names: &'a BTreeMap<u32, String>,
    epoch: u64,
}

/// The robot's readings that pass every check, with their subjects named; the others counted.
fn convert_readings(
    robot: &mut SourceRobot,
    span: (u64, u64),
    cx: &Context<'_>,
) -> Vec<RangeBearingRow> {
    let first_odometry = robot.odometry.first().map_or(u64::MAX, |o| o.0);
    let last_odometry = robot.odometry.last().map_or(0, |o| o.0);
    let truth = (
        robot.truth.first().map_or(u64::MAX, |r| r.0),
        robot.truth.last().map_or(0, |r| r.0),
    );
    let s = &mut robot.summary;
    let mut rows = Vec::new();
    for &(t, barcode, range_m, bearing_rad) in &robot.readings {
        let Some(&subject) = cx.by_barcode.get(&barcode) else {
            *s.unknown_barcodes.entry(barcode).or_default() += 1;
            continue;
        };
        if t < first_odometry {
            s.before_odometry += 1;
            continue;
        }
        if t < truth.0 || t > truth.1 {
            s.outside_truth += 1;
            continue;
        }
        if t > last_odometry {
            s.after_odometry += 1;
            continue;
        }
        debug_assert!(span.0 <= t && t <= span.1);
        let subject = if let Some(other) = cx.spans.get(&subject) {
            if subject == robot.number {
                s.subject_without_truth += 1;
                continue;
            }
            if t < other.0 || t > other.1 {
                s.subject_outside_span += 1;
                continue;
            }
            s.robot_readings += 1;
            Subject::Robot(cx.names[&subject].clone())
        } else if cx.landmarks.contains_key(&subject) {
            s.landmark_readings += 1;
            Subject::Landmark(LandmarkId(subject))
        } else {
            s.subject_without_truth += 1;
            continue;
        };
        rows.push(RangeBearingRow {
            timestamp: Nanos(t - cx.epoch),
            subject,
            range_m,
            bearing_rad,
        });
    }
    rows
}
