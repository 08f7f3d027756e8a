//! Rejection tests of the table reader and writer.

use std::fs;

use super::fields::parse_seconds;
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
    assert!(
        msg.contains("#timestamp [ns],wx"),
        "shows the found header: {msg}"
    );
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
    assert!(
        msg.contains("data.csv:2:4: field `w_RS_S_z [rad s^-1]`"),
        "{msg}"
    );
    assert!(msg.contains("cannot parse \"abc\" as a number"), "{msg}");
    let msg = imu_error(&format!("{IMU_HEADER}\n-1,0,0,0,0,0,9.81\n"));
    assert!(msg.contains("data.csv:2:1:"), "{msg}");
    assert!(msg.contains("an unsigned integer"), "{msg}");
    let msg = imu_error(&format!("{IMU_HEADER}\n1, 0,0,0,0,0,9.81\n"));
    assert!(
        msg.contains("data.csv:2:2:"),
        "spaces are not allowed: {msg}"
    );
}

#[test]
fn rejects_nan() {
    let msg = imu_error(&format!("{IMU_HEADER}\n1,0,0,0,NaN,0,9.81\n"));
    assert!(
        msg.contains("data.csv:2:5: field `a_RS_S_x [m s^-2]`"),
        "{msg}"
    );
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
    assert!(
        msg.contains("data.csv:3:1: timestamp 4 ns is not after"),
        "{msg}"
    );
    // Strictly increasing: an equal timestamp is an error too.
    let msg = imu_error(&format!("{IMU_HEADER}\n5,0,0,0,0,0,0\n5,0,0,0,0,0,0\n"));
    assert!(msg.contains("data.csv:3:1:"), "{msg}");
}

#[test]
fn equal_timestamps_ok_where_non_decreasing() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("labels").join("visible.csv");
    let row = |t: u64, landmark: u32| format!("{t},{landmark},7,1,2,3,4,5,6,7,8,2.5,1,1\n");
    let header = VisibleRow::header();
    fs::create_dir_all(path.parent().unwrap()).unwrap();
    fs::write(
        &path,
        format!("{header}\n{}{}{}", row(5, 0), row(5, 1), row(6, 0)),
    )
    .unwrap();
    assert_eq!(read_rows::<VisibleRow>(&path).unwrap().len(), 3);
    fs::write(&path, format!("{header}\n{}{}", row(5, 0), row(4, 1))).unwrap();
    let msg = read_rows::<VisibleRow>(&path).unwrap_err().to_string();
    assert!(
        msg.contains("visible.csv:3:1: timestamp 4 ns is not at or after"),
        "{msg}"
    );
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
    assert!(
        msg.contains("data.csv:3:2: field `depth [m]`: value \"NaN\""),
        "{msg}"
    );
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
