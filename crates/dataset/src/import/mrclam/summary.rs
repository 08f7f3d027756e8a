//! The import's summary: what was written, and every pitfall dropped or merged, counted per
//! robot and printed one count a line.

use std::collections::BTreeMap;
use std::fmt;
use std::path::PathBuf;

use crate::manifest::LinkModel;
use crate::types::Nanos;

/// What the import wrote and dropped, per robot.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotSummary {
    /// The robot's name (`robotN`).
    pub name: String,
    /// Its barcode, when Barcodes.dat has one.
    pub barcode: Option<u32>,
    /// Its span, dataset ns: where it has both odometry and ground truth.
    pub span: (u64, u64),
    /// Source odometry from first to last sample, seconds.
    pub odometry_s: f64,
    /// Source ground truth from first to last row, seconds.
    pub truth_s: f64,
    /// `odom0/data.csv` rows.
    pub odometry: usize,
    /// `rb0/data.csv` rows of landmarks.
    pub landmark_readings: usize,
    /// `rb0/data.csv` rows of other robots.
    pub robot_readings: usize,
    /// `groundtruth/trajectory.tum` rows.
    pub truth: usize,
    /// Odometry samples with the timestamp of the previous one, merged into it (later kept).
    pub odometry_repeats: usize,
    /// Odometry samples outside the span (outside the ground truth), dropped.
    pub odometry_outside_truth: usize,
    /// Ground-truth rows with the timestamp of the previous one (later kept).
    pub truth_repeats: usize,
    /// Ground-truth rows before the epoch, dropped.
    pub truth_before_epoch: usize,
    /// Readings with a barcode in no row of Barcodes.dat, dropped, by barcode.
    pub unknown_barcodes: BTreeMap<u32, usize>,
    /// Readings before the robot's first odometry sample, dropped.
    pub before_odometry: usize,
    /// Readings outside the robot's ground truth (and after its first odometry), dropped.
    pub outside_truth: usize,
    /// Readings after the robot's last odometry sample (inside its ground truth), dropped.
    pub after_odometry: usize,
    /// Readings of another robot outside that robot's span, dropped.
    pub subject_outside_span: usize,
    /// Readings of a subject that is neither a robot nor a landmark with ground truth, or of
    /// the robot itself, dropped.
    pub subject_without_truth: usize,
}

/// What the import did: the counts of every pitfall, written as one line each by
/// [`Summary::lines`].
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// The dataset's name.
    pub name: String,
    /// Where it was written.
    pub out: PathBuf,
    /// Landmarks written.
    pub landmarks: usize,
    /// The epoch: Unix ns of t = 0.
    pub epoch_unix_ns: u64,
    /// The robot whose first odometry sample is the epoch.
    pub epoch_robot: String,
    /// Per robot, in dataset order.
    pub robots: Vec<RobotSummary>,
    /// `comm/links.csv` rows, and of those delivered.
    pub links: (usize, usize),
    /// The link model used.
    pub link_model: LinkModel,
}

impl Summary {
    fn total(&self, f: impl Fn(&RobotSummary) -> usize) -> String {
        let total: usize = self.robots.iter().map(&f).sum();
        let per: Vec<String> = self
            .robots
            .iter()
            .map(|r| format!("{} {}", r.name, f(r)))
            .collect();
        format!("{total} ({})", per.join(", "))
    }

    /// The summary, one line per count (what `nekton import mrclam` prints).
    pub fn lines(&self) -> Vec<String> {
        let mut unknown: BTreeMap<u32, usize> = BTreeMap::new();
        for r in &self.robots {
            for (&barcode, &n) in &r.unknown_barcodes {
                *unknown.entry(barcode).or_default() += n;
            }
        }
        let unknown_list: Vec<String> = unknown.iter().map(|(b, n)| format!("{b} ×{n}")).collect();
        let barcodes: Vec<String> = self
            .robots
            .iter()
            .filter_map(|r| r.barcode.map(|b| format!("{b} = {}", r.name)))
            .collect();
        let epoch = Nanos(self.epoch_unix_ns);
        let mut lines = vec![
            format!(
                "{}: {} robots ({}), {} landmarks",
                self.out.display(),
                self.robots.len(),
                self.robots
                    .iter()
                    .map(|r| r.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
                self.landmarks
            ),
            format!(
                "epoch (t = 0): Unix {} s, {}'s first odometry sample; times read as exact \
                 decimals to ns, no float rounding",
                format_seconds(epoch),
                self.epoch_robot
            ),
            format!("odometry samples written: {}", self.total(|r| r.odometry)),
            format!(
                "landmark readings written: {}",
                self.total(|r| r.landmark_readings)
            ),
            format!(
                "readings of robots kept as robot subjects (barcodes {}): {}",
                barcodes.join(", "),
                self.total(|r| r.robot_readings)
            ),
            format!(
                "ground-truth poses written (z = 0): {}",
                self.total(|r| r.truth)
            ),
            format!(
                "unknown barcodes dropped: {} ({})",
                self.total(|r| r.unknown_barcodes.values().sum()),
                if unknown_list.is_empty() {
                    "none".to_string()
                } else {
                    format!("barcodes {}", unknown_list.join(", "))
                }
            ),
            format!(
                "readings before the robot's first odometry sample dropped: {}",
                self.total(|r| r.before_odometry)
            ),
            format!(
                "readings outside the robot's ground truth dropped: {}",
                self.total(|r| r.outside_truth)
            ),
            format!(
                "readings after the robot's last odometry sample dropped: {}",
                self.total(|r| r.after_odometry)
            ),
            format!(
                "readings of a robot outside its span (odometry and ground truth) dropped: {}",
                self.total(|r| r.subject_outside_span)
            ),
            format!(
                "readings of subjects without ground truth dropped: {}",
                self.total(|r| r.subject_without_truth)
            ),
            format!(
                "odometry samples outside the ground truth dropped: {}",
                self.total(|r| r.odometry_outside_truth)
            ),
            format!(
                "odometry samples with a repeated timestamp merged (later kept): {}",
                self.total(|r| r.odometry_repeats)
            ),
            format!(
                "ground-truth rows before the epoch dropped: {}",
                self.total(|r| r.truth_before_epoch)
            ),
            format!(
                "ground-truth rows with a repeated timestamp merged (later kept): {}",
                self.total(|r| r.truth_repeats)
            ),
        ];
        for r in &self.robots {
            let span_s = (r.span.1 - r.span.0) as f64 * 1e-9;
            // Odometry and ground truth start and end within a second of each other normally.
            if span_s < r.odometry_s - 1.0 {
                lines.push(format!(
                    "short ground truth: {} has ground truth for {span_s:.1} s of its {:.1} s of \
                     odometry ({:.1} s of ground truth in all); the rest is dropped",
                    r.name, r.odometry_s, r.truth_s
                ));
            }
        }
        let m = &self.link_model;
        lines.push(format!(
            "links drawn from true distances: {} of {} slot rows delivered (range {} m, fall-off \
             {} m, loss {}, {} bit/s, {}-byte messages, {} s slots, seed {})",
            self.links.1,
            self.links.0,
            m.range_m,
            m.falloff_m,
            m.packet_loss,
            m.bandwidth_bps,
            m.max_message_bytes,
            m.slot_s,
            m.seed
        ));
        lines
    }
}

impl fmt::Display for Summary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.lines().join("\n"))
    }
}

/// Unix or dataset ns as seconds with 9 decimals.
pub(super) fn format_seconds(t: Nanos) -> String {
    format!("{}.{:09}", t.0 / 1_000_000_000, t.0 % 1_000_000_000)
}
