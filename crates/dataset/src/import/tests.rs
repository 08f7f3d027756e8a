//! The MR.CLAM importer's pitfalls, each on a small hand-made source directory.

use std::fs;
use std::path::{Path, PathBuf};

use super::mrclam::{LinkSetting, Options, Summary, import};
use crate::dataset::DatasetDir;
use crate::rows::{RangeBearingRow, Subject};
use crate::types::{LandmarkId, Nanos};

const HEADER: &str = "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset\n\
                      # hand-made for nekton's tests\n";

/// A two-robot MR.CLAM directory (Windows line ends, tabs and trailing blanks, as the real
/// files have). Robot 1 starts odometry at Unix 1000 s (the epoch), robot 2 at 1000.5 s; robot
/// 2's ground truth ends at 1008 s, two seconds before its odometry. Barcodes: robots 5 and
/// 14, landmarks 63 (subject 6) and 81 (subject 7); 99 is in no row.
fn files() -> Vec<(&'static str, String)> {
    let series = |from_ms: u64, to_ms: u64, step_ms: u64, row: &dyn Fn(u64) -> String| {
        let mut text = HEADER.to_string();
        let mut t = from_ms;
        while t <= to_ms {
            text.push_str(&format!("{}.{:03} \t {} \r\n", t / 1000, t % 1000, row(t)));
            t += step_ms;
        }
        text
    };
    let truth = |t: u64| format!("{:.8} \t 0.50000000 \t 0.10000000", t as f64 * 1e-4);
    let odometry = |_: u64| "0.086 \t -0.398".to_string();
    let mut odometry1 = series(1_000_000, 1_010_000, 250, &odometry);
    // A repeated timestamp, as the real files have: the later row is kept.
    odometry1.push_str("1010.000 \t 0.000 \t 0.000 \r\n");
    vec![
        (
            "Barcodes.dat",
            format!("{HEADER}  1 \t   5 \r\n  2 \t  14 \r\n  6 \t  63 \r\n  7 \t  81 \r\n"),
        ),
        (
            "Landmark_Groundtruth.dat",
            format!(
                "{HEADER}  6 \t 0.58831396 \t -4.28264845 \t 0.00004570 \t 0.00027395 \r\n  7 \t \
                 0.68214396 \t -4.44595833 \t 0.00005198 \t 0.00026762 \r\n"
            ),
        ),
        (
            "Robot1_Groundtruth.dat",
            series(999_000, 1_010_000, 500, &truth),
        ),
        ("Robot1_Odometry.dat", odometry1),
        (
            "Robot1_Measurement.dat",
            format!(
                "{HEADER}999.500 \t 63 \t 2.0 \t 0.1 \r\n1001.000 \t 14 \t 3.787 \t -0.257 \r\n\
                 1001.000 \t 99 \t 6.758 \t -0.005 \r\n1002.000 \t 81 \t 6.6 \t -0.022 \r\n\
                 1009.500 \t 14 \t 3.0 \t 0.0 \r\n"
            ),
        ),
        (
            "Robot2_Groundtruth.dat",
            series(999_000, 1_008_000, 500, &truth),
        ),
        (
            "Robot2_Odometry.dat",
            series(1_000_500, 1_010_000, 500, &odometry),
        ),
        (
            "Robot2_Measurement.dat",
            format!(
                "{HEADER}1000.100 \t 81 \t 1.0 \t 0.0 \r\n1003.000 \t 5 \t 3.8 \t 0.25 \r\n\
                 1009.000 \t 63 \t 2.5 \t 0.3 \r\n"
            ),
        ),
    ]
}

/// Writes the source directory with `edit` applied to the files and returns its path.
fn source(root: &Path, edit: impl Fn(&str, String) -> String) -> PathBuf {
    let dir = root.join("mrclam-handmade");
    fs::create_dir_all(&dir).unwrap();
    for (name, text) in files() {
        fs::write(dir.join(name), edit(name, text)).unwrap();
    }
    dir
}

fn import_ok(root: &Path) -> (Summary, DatasetDir) {
    let dir = source(root, |_, text| text);
    let summary = import(&dir, &root.join("out"), &Options::default()).unwrap();
    (summary, DatasetDir::open(root.join("out")).unwrap())
}

fn robot<'a>(summary: &'a Summary, name: &str) -> &'a super::mrclam::RobotSummary {
    summary.robots.iter().find(|r| r.name == name).unwrap()
}

#[test]
fn epoch_is_the_first_odometry_sample_and_times_are_exact_ns() {
    let tmp = tempfile::tempdir().unwrap();
    let (summary, ds) = import_ok(tmp.path());
    assert_eq!(summary.epoch_unix_ns, 1_000_000_000_000);
    assert_eq!(summary.epoch_robot, "robot1");
    assert_eq!(ds.recording().unwrap().epoch_unix_ns, 1_000_000_000_000);
    assert_eq!(ds.robots(), ["robot1", "robot2"]);
    let odometry = ds.read_odometry("robot2").unwrap();
    assert_eq!(odometry[0].timestamp, Nanos(500_000_000));
    // Ground truth before the epoch (999 s to 999.5 s) is dropped: two rows per robot.
    assert_eq!(robot(&summary, "robot1").truth_before_epoch, 2);
    let truth = ds.read_groundtruth_tum("robot1").unwrap();
    assert_eq!(truth[0].timestamp, Nanos(0));
    assert_eq!(truth[0].world_from_body.translation.vector.z, 0.0);
}

#[test]
fn unknown_barcode_is_dropped_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let (summary, ds) = import_ok(tmp.path());
    let r1 = robot(&summary, "robot1");
    assert_eq!(r1.unknown_barcodes.get(&99), Some(&1));
    let rb = ds.read_range_bearing("robot1").unwrap();
    assert!(
        rb.iter().all(|r| r.range_m != 6.758),
        "the unknown reading is not written"
    );
    let line = summary
        .lines()
        .into_iter()
        .find(|l| l.starts_with("unknown barcodes dropped"))
        .unwrap();
    assert_eq!(
        line,
        "unknown barcodes dropped: 1 (robot1 1, robot2 0) (barcodes 99 ×1)"
    );
}

#[test]
fn reading_before_the_first_odometry_sample_is_dropped_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let (summary, ds) = import_ok(tmp.path());
    // robot1's at 999.5 s (before the epoch, too) and robot2's at 1000.1 s, before its first
    // odometry sample at 1000.5 s (but after the epoch).
    assert_eq!(robot(&summary, "robot1").before_odometry, 1);
    assert_eq!(robot(&summary, "robot2").before_odometry, 1);
    let rb = ds.read_range_bearing("robot2").unwrap();
    assert!(rb.iter().all(|r| r.timestamp >= Nanos(500_000_000)));
}

#[test]
fn robots_are_subjects_and_readings_outside_a_span_are_dropped() {
    let tmp = tempfile::tempdir().unwrap();
    let (summary, ds) = import_ok(tmp.path());
    let rb1 = ds.read_range_bearing("robot1").unwrap();
    let expected = [
        RangeBearingRow {
            timestamp: Nanos(1_000_000_000),
            subject: Subject::Robot("robot2".into()),
            range_m: 3.787,
            bearing_rad: -0.257,
        },
        RangeBearingRow {
            timestamp: Nanos(2_000_000_000),
            subject: Subject::Landmark(LandmarkId(7)),
            range_m: 6.6,
            bearing_rad: -0.022,
        },
    ];
    assert_eq!(rb1, expected);
    let rb2 = ds.read_range_bearing("robot2").unwrap();
    assert_eq!(rb2.len(), 1);
    assert_eq!(rb2[0].subject, Subject::Robot("robot1".into()));
    let (r1, r2) = (robot(&summary, "robot1"), robot(&summary, "robot2"));
    // robot1 saw robot2 at 1009.5 s, after robot2's ground truth ended (1008 s).
    assert_eq!(r1.subject_outside_span, 1);
    assert_eq!((r1.robot_readings, r1.landmark_readings), (1, 1));
    // robot2's reading at 1009 s is outside its own ground truth.
    assert_eq!(r2.outside_truth, 1);
    // Its odometry after 1008 s is dropped too: 1008.5 … 1010 s, four samples.
    assert_eq!(r2.odometry_outside_truth, 4);
    assert_eq!(r2.span, (500_000_000, 8_000_000_000));
    assert!(
        summary
            .lines()
            .iter()
            .any(|l| l
                .starts_with("short ground truth: robot2 has ground truth for 7.5 s of its 9.5 s")),
        "{summary}"
    );
}

#[test]
fn repeated_odometry_time_keeps_the_later_sample() {
    let tmp = tempfile::tempdir().unwrap();
    let (summary, ds) = import_ok(tmp.path());
    assert_eq!(robot(&summary, "robot1").odometry_repeats, 1);
    let last = ds.read_odometry("robot1").unwrap().pop().unwrap();
    assert_eq!((last.timestamp, last.v_mps), (Nanos(10_000_000_000), 0.0));
}

#[test]
fn landmarks_are_points_with_their_vicon_sigma() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, ds) = import_ok(tmp.path());
    let landmarks = ds.read_point_landmarks().unwrap();
    assert_eq!(landmarks.len(), 2);
    assert_eq!(
        (landmarks[0].landmark, landmarks[0].code),
        (LandmarkId(6), 63)
    );
    assert_eq!(landmarks[0].position.z, 0.0);
    assert_eq!(landmarks[0].sigma.y, 0.00027395);
}

/// Every kind of bad input is one line naming the file, the line and the field.
#[test]
fn malformed_input_is_an_error_at_file_line_field() {
    let cases: [(&str, &str, &str, &str); 8] = [
        (
            "Robot1_Odometry.dat",
            "1000.250 \t 0.086 \t -0.398",
            "1000.250 \t 0.08x6 \t -0.398",
            "Robot1_Odometry.dat:4:2: field `forward velocity [m/s]`: cannot parse \"0.08x6\" \
             as a finite number",
        ),
        (
            "Robot2_Measurement.dat",
            "1003.000 \t 5 \t 3.8 \t 0.25",
            "1003.000 \t 5 \t 3.8",
            "Robot2_Measurement.dat:4:4: wrong column count: expected 4 fields, found 3",
        ),
        (
            "Robot2_Measurement.dat",
            "1003.000 \t 5 \t 3.8 \t 0.25",
            "1000.000 \t 5 \t 3.8 \t 0.25",
            "Robot2_Measurement.dat:4:1: field `time [s]`: 1000.000000000 s is before the \
             previous line's 1000.100000000 s",
        ),
        (
            "Robot2_Measurement.dat",
            "1003.000 \t 5 \t 3.8 \t 0.25",
            "1003.000 \t 5 \t -3.8 \t 0.25",
            "Robot2_Measurement.dat:4:3: field `range [m]` = -3.8: must be ≥ 0",
        ),
        (
            "Robot1_Groundtruth.dat",
            "999.500 \t",
            "999.5e0 \t",
            "Robot1_Groundtruth.dat:4:1: field `time [s]`: cannot parse \"999.5e0\" as Unix \
             seconds",
        ),
        (
            "Barcodes.dat",
            "  7 \t  81",
            "  7 \t  63",
            "Barcodes.dat:6:2: field `barcode` = 63: barcode listed twice",
        ),
        (
            "Landmark_Groundtruth.dat",
            "0.00004570",
            "NaN",
            "Landmark_Groundtruth.dat:3:4: field `x std-dev [m]`: cannot parse \"NaN\" as a \
             finite number",
        ),
        (
            "Robot1_Measurement.dat",
            "1002.000 \t 81",
            "1002.000 \t -81",
            "Robot1_Measurement.dat:6:2: field `barcode`: cannot parse \"-81\" as an unsigned \
             32-bit integer",
        ),
    ];
    for (file, from, to, want) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let dir = source(tmp.path(), |name, text| {
            if name == file {
                assert!(text.contains(from), "{file}: {from:?}");
                text.replacen(from, to, 1)
            } else {
                text
            }
        });
        let out = tmp.path().join("out");
        let msg = import(&dir, &out, &Options::default())
            .unwrap_err()
            .to_string();
        assert_eq!(msg.lines().count(), 1, "{msg}");
        assert!(msg.contains(want), "{file}: got {msg:?}, want {want:?}");
        assert!(!out.exists(), "nothing is left behind");
        let left: Vec<_> = fs::read_dir(tmp.path()).unwrap().collect();
        assert_eq!(left.len(), 1, "no staging directory is left behind");
    }
}

#[test]
fn missing_file_and_missing_directory_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = source(tmp.path(), |_, text| text);
    fs::remove_file(dir.join("Robot2_Odometry.dat")).unwrap();
    let msg = import(&dir, &tmp.path().join("out"), &Options::default())
        .unwrap_err()
        .to_string();
    assert!(msg.ends_with("Robot2_Odometry.dat: missing file"), "{msg}");
    let msg = import(
        &tmp.path().join("nope"),
        &tmp.path().join("out"),
        &Options::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(msg.contains("nope: missing file"), "{msg}");
    let empty = tmp.path().join("empty");
    fs::create_dir(&empty).unwrap();
    let msg = import(&empty, &tmp.path().join("out"), &Options::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("Barcodes.dat: missing file"), "{msg}");
}

#[test]
fn existing_output_needs_force() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = source(tmp.path(), |_, text| text);
    let out = tmp.path().join("out");
    import(&dir, &out, &Options::default()).unwrap();
    let msg = import(&dir, &out, &Options::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("already exists; pass --force"), "{msg}");
    let force = Options {
        force: true,
        ..Options::default()
    };
    import(&dir, &out, &force).unwrap();
}

#[test]
fn link_settings_are_checked_and_named() {
    let mut options = Options::default();
    options.links.packet_loss = 1.0;
    let msg = options
        .validate_named(|s| match s {
            LinkSetting::Loss => "--loss",
            _ => "other",
        })
        .unwrap_err()
        .to_string();
    assert_eq!(msg, "--loss = 1: must be in [0, 1)");
    assert!(Options::default().validate_named(|_| "x").is_ok());
}

#[test]
fn links_follow_the_true_distance_in_both_directions() {
    let tmp = tempfile::tempdir().unwrap();
    let (summary, ds) = import_ok(tmp.path());
    let links = ds.read_links().unwrap();
    // Slots at 1 s from the epoch: robot2's span is 0.5 s … 8 s, so slots 1 … 8 have both.
    assert_eq!(links.len(), 16);
    assert_eq!(summary.links.0, 16);
    assert_eq!(links[0].timestamp, Nanos(1_000_000_000));
    assert_eq!(
        (links[0].from.as_str(), links[1].from.as_str()),
        ("robot1", "robot2")
    );
    // Both robots are at the same true position in the hand-made ground truth.
    assert_eq!(links[0].range_m, 0.0);
    assert_eq!(links[0].range_m, links[1].range_m);
}
