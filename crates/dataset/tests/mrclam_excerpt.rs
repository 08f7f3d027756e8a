//! The MR.CLAM importer on the repository's 120 s excerpt of dataset 6
//! (`tests/data/mrclam6-120s`, see its README_DATA.md): what it writes, named and timed as
//! FORMAT.md says, and the same bytes every time.

// Helpers too: a failure is a test failure.
#![allow(clippy::unwrap_used)]

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use nekton_dataset::import::mrclam::{Options, import};
use nekton_dataset::{DatasetDir, LandmarkId, Nanos, Stream, Subject};

fn excerpt() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/mrclam6-120s")
}

const ROBOTS: [&str; 5] = ["robot1", "robot2", "robot3", "robot4", "robot5"];

/// Counted independently of the importer (a short script over the excerpt's files, with the
/// rules of FORMAT.md's recorded datasets): per robot, in ROBOTS order.
const ODOMETRY: [usize; 5] = [7599, 8974, 9353, 6776, 6702];
const LANDMARK_READINGS: [usize; 5] = [54, 288, 708, 192, 729];
const ROBOT_READINGS: [usize; 5] = [0, 144, 175, 108, 134];
const TRUTH: [usize; 5] = [8156, 8334, 8052, 7128, 6910];
/// The excerpt starts at Unix 1248444230.000 s, the first odometry sample of robots 3 and 5.
const EPOCH_UNIX_NS: u64 = 1_248_444_230_000_000_000;

fn import_excerpt(out: &Path) -> nekton_dataset::import::mrclam::Summary {
    import(&excerpt(), out, &Options::default()).expect("the excerpt imports")
}

#[test]
fn excerpt_imports_with_the_expected_rows_names_and_times() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("mrclam6");
    let summary = import_excerpt(&out);
    let ds = DatasetDir::open(&out).unwrap();
    assert_eq!(ds.format_version(), 3);
    assert_eq!(ds.robots(), ROBOTS);
    assert_eq!(ds.manifest().scenario, "mrclam6-120s");
    assert_eq!(ds.recording().unwrap().epoch_unix_ns, EPOCH_UNIX_NS);
    assert_eq!(summary.epoch_unix_ns, EPOCH_UNIX_NS);

    let landmarks = ds.read_point_landmarks().unwrap();
    let ids: Vec<u32> = landmarks.iter().map(|l| l.landmark.0).collect();
    assert_eq!(ids, (6..=20).collect::<Vec<u32>>(), "subjects 6-20");
    // Barcodes.dat: subject 6 has barcode 63, subject 20 barcode 25.
    assert_eq!((landmarks[0].code, landmarks[14].code), (63, 25));
    assert!(
        landmarks
            .iter()
            .all(|l| l.position.z == 0.0 && l.sigma.z == 0.0)
    );
    assert_eq!(landmarks[0].sigma.x, 0.0000457);

    for (i, robot) in ROBOTS.iter().enumerate() {
        assert_eq!(
            ds.streams(robot).unwrap(),
            [Stream::Odom0, Stream::Rb0, Stream::GroundTruth],
            "{robot}"
        );
        let s = &summary.robots[i];
        assert_eq!(s.name, *robot);
        let odometry = ds.read_odometry(robot).unwrap();
        let readings = ds.read_range_bearing(robot).unwrap();
        let truth = ds.read_groundtruth_tum(robot).unwrap();
        assert_eq!(odometry.len(), ODOMETRY[i], "{robot} odometry");
        assert_eq!(truth.len(), TRUTH[i], "{robot} ground truth");
        let robot_readings = readings
            .iter()
            .filter(|r| matches!(r.subject, Subject::Robot(_)))
            .count();
        assert_eq!(robot_readings, ROBOT_READINGS[i], "{robot} robot readings");
        assert_eq!(
            readings.len() - robot_readings,
            LANDMARK_READINGS[i],
            "{robot} landmark readings"
        );
        assert_eq!(
            (s.odometry, s.robot_readings, s.landmark_readings, s.truth),
            (
                ODOMETRY[i],
                ROBOT_READINGS[i],
                LANDMARK_READINGS[i],
                TRUTH[i]
            ),
            "{robot}: the summary counts what was written"
        );

        // Times: strictly increasing series, non-decreasing readings, all inside the span.
        assert!(odometry.windows(2).all(|w| w[0].timestamp < w[1].timestamp));
        assert!(truth.windows(2).all(|w| w[0].timestamp < w[1].timestamp));
        assert!(
            readings
                .windows(2)
                .all(|w| w[0].timestamp <= w[1].timestamp)
        );
        let (start, end) = (Nanos(s.span.0), Nanos(s.span.1));
        assert!(odometry.first().unwrap().timestamp >= start, "{robot}");
        assert!(odometry.last().unwrap().timestamp <= end);
        assert!(
            readings
                .iter()
                .all(|r| start <= r.timestamp && r.timestamp <= end)
        );
        // Source times have milliseconds: nothing finer appears after the conversion.
        assert!(odometry.iter().all(|o| o.timestamp.0 % 1_000_000 == 0));

        // Ground truth: planar, z = 0, rotation about z only.
        for pose in &truth {
            let p = pose.world_from_body.translation.vector;
            let axis = pose.world_from_body.rotation.axis();
            assert_eq!(p.z, 0.0);
            assert!(axis.is_none_or(|a| a.x == 0.0 && a.y == 0.0), "{robot}");
        }

        // Subjects: landmarks by their number, other robots by name, never the robot itself.
        for r in &readings {
            match &r.subject {
                Subject::Landmark(LandmarkId(id)) => assert!((6..=20).contains(id)),
                Subject::Robot(name) => {
                    assert!(ROBOTS.contains(&name.as_str()) && name != robot, "{name}");
                }
            }
        }
    }

    // robot4 read barcode 50 three times; Barcodes.dat has no such row.
    assert_eq!(
        summary.robots[3].unknown_barcodes,
        BTreeMap::from([(50, 3)])
    );
    // Two repeated odometry timestamps of robot3 in this window.
    assert_eq!(summary.robots[2].odometry_repeats, 2);

    // Links: at slot 0 only robots 3 and 5 are inside their spans, then all five for 119 s.
    let links = ds.read_links().unwrap();
    assert_eq!(links.len(), 2 + 119 * 20);
    assert_eq!(summary.links.0, links.len());
    assert!(links.iter().all(|l| (0.0..=1.0).contains(&l.strength)));
    let delivered = links.iter().filter(|l| l.delivered).count();
    assert!(
        delivered > 0 && delivered < links.len(),
        "links come and go"
    );

    // The camera and IMU readers say what is missing instead of failing obscurely.
    let msg = ds.read_camera_sensor("robot1").unwrap_err().to_string();
    assert!(msg.contains("robot1 has no cam0/ stream"), "{msg}");
    let msg = ds.read_imu("robot2").unwrap_err().to_string();
    assert!(msg.contains("robot2 has no imu0/ stream"), "{msg}");
}

/// Every file of `dir`, relative path → bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(dir).unwrap().to_path_buf();
                files.insert(rel, fs::read(&path).unwrap());
            }
        }
    }
    files
}

#[test]
fn two_imports_are_byte_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let summary_a = import_excerpt(&a);
    let summary_b = import_excerpt(&b);
    let (ta, tb) = (tree(&a), tree(&b));
    assert_eq!(
        ta.len(),
        1 + 1 + 1 + 5 * 3,
        "manifest, landmarks, links, 3 per robot"
    );
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    for (path, bytes) in &ta {
        assert!(bytes == &tb[path], "{} differs", path.display());
    }
    assert_eq!(summary_a.lines()[1..], summary_b.lines()[1..]);
}
