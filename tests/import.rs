//! `nekton import mrclam` end to end: the repository's 120 s excerpt of MR.CLAM dataset 6
//! (tests/data/mrclam6-120s), its printed summary, and bad input as one line with exit code 2.

use std::path::Path;

mod common;
use common::{nekton, ok};

const EXCERPT: &str = "tests/data/mrclam6-120s";

#[test]
fn import_mrclam_writes_a_dataset_and_prints_one_count_a_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("mrclam6");
    let o = out.to_str().unwrap();
    let stdout = ok(&["import", "mrclam", EXCERPT, "--out", o, "--seed", "3"]);
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(lines[0].contains("5 robots (robot1, robot2, robot3, robot4, robot5), 15 landmarks"));
    for want in [
        "epoch (t = 0): Unix 1248444230.000000000 s, robot3's first odometry sample",
        "unknown barcodes dropped: 3 (robot1 0, robot2 0, robot3 0, robot4 3, robot5 0) \
         (barcodes 50 ×3)",
        "readings of robots kept as robot subjects (barcodes 5 = robot1, 14 = robot2, 41 = \
         robot3, 32 = robot4, 23 = robot5): 561",
        "readings before the robot's first odometry sample dropped: 0",
        "odometry samples with a repeated timestamp merged (later kept): 2",
        "seed 3)",
    ] {
        assert!(
            lines.iter().any(|l| l.contains(want)),
            "missing {want:?} in\n{stdout}"
        );
    }
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(manifest.contains("\"version\": 3"), "{manifest}");
    assert!(manifest.contains("\"epoch_unix_ns\": 1248444230000000000"));
    assert!(Path::new(&out).join("robot4/rb0/data.csv").is_file());

    // Again without --force: refused in one line, exit 2.
    let again = nekton(&["import", "mrclam", EXCERPT, "--out", o]);
    assert_eq!(again.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        stderr.contains("--force") && stderr.lines().count() == 1,
        "{stderr}"
    );
}

#[test]
fn import_mrclam_of_bad_input_is_one_line_naming_file_line_field_and_exit_2() {
    let tmp = tempfile::tempdir().unwrap();
    let src = tmp.path().join("src");
    std::fs::create_dir(&src).unwrap();
    for entry in std::fs::read_dir(EXCERPT).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, src.join(path.file_name().unwrap())).unwrap();
    }
    let file = src.join("Robot2_Odometry.dat");
    let text = std::fs::read_to_string(&file).unwrap();
    // The fifth data line (line 9: four comment lines first) gets a bad velocity.
    let mut lines: Vec<String> = text.split('\n').map(str::to_owned).collect();
    let fields: Vec<String> = lines[8].split_whitespace().map(str::to_owned).collect();
    lines[8] = format!("{} \t x{} \t {} \r", fields[0], fields[1], fields[2]);
    std::fs::write(&file, lines.join("\n")).unwrap();
    let out = tmp.path().join("out");
    let o = nekton(&[
        "import",
        "mrclam",
        src.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("Robot2_Odometry.dat:9:2: field `forward velocity [m/s]`"),
        "{stderr}"
    );
    assert!(!out.exists());

    let bad = nekton(&["import", "mrclam", EXCERPT, "--out", "x", "--loss", "1.5"]);
    assert_eq!(bad.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(
        stderr.starts_with("error: --loss = 1.5: must be in [0, 1)"),
        "{stderr}"
    );
}
