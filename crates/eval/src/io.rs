//! Readers for the trajectory files evo reads: TUM text and EuRoC ground-truth CSV.
//!
//! These are lenient readers for files from outside Nekton (benchmarks, other estimators), not
//! the strict DATASET/ and RESULTS/ readers of `nekton-dataset`: like evo, they accept any comment
//! lines starting with `#`, unsorted timestamps and quaternions that are only roughly unit (they
//! are normalised). Unlike evo, they also accept runs of spaces or tabs and blank lines in TUM
//! files, and they refuse NaN, infinities and zero quaternions (evo would turn a zero quaternion
//! into the identity rotation).

use std::fs;
use std::path::Path;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use nekton_geom::Pose;

use crate::{EvalError, Trajectory};

const TUM_FIELDS: [&str; 8] = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"];
const EUROC_FIELDS: [&str; 8] = [
    "#timestamp",
    "p_RS_R_x [m]",
    "p_RS_R_y [m]",
    "p_RS_R_z [m]",
    "q_RS_w []",
    "q_RS_x []",
    "q_RS_y []",
    "q_RS_z []",
];

/// Reads a TUM trajectory: one pose per line, `t x y z qx qy qz qw` separated by whitespace,
/// `t` in seconds; lines starting with `#` and blank lines are skipped.
pub fn read_tum(path: impl AsRef<Path>) -> Result<Trajectory, EvalError> {
    let path = path.as_ref();
    parse_tum(&read_text(path)?, path)
}

/// [`read_tum`] on text already in memory; `path` names it in error messages.
pub fn parse_tum(text: &str, path: &Path) -> Result<Trajectory, EvalError> {
    parse_rows(text, path, |line| {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != TUM_FIELDS.len() {
            return Err(format!(
                "expected 8 fields `t x y z qx qy qz qw`, found {}",
                fields.len()
            ));
        }
        let v = numbers(&fields, &TUM_FIELDS)?;
        let pose = pose(
            Vector3::new(v[1], v[2], v[3]),
            Quaternion::new(v[7], v[4], v[5], v[6]),
        )?;
        Ok((v[0], pose))
    })
}

/// Reads an EuRoC MAV ground-truth CSV (`state_groundtruth_estimate0/data.csv`): comma-separated
/// `timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z` followed by any further columns (velocity,
/// biases), the `#timestamp, p_RS_R_x [m], …` header and other `#` lines skipped. Timestamps
/// become seconds as evo computes them: the nanosecond integer read as an `f64`, divided by 1e9.
pub fn read_euroc_csv(path: impl AsRef<Path>) -> Result<Trajectory, EvalError> {
    let path = path.as_ref();
    parse_euroc_csv(&read_text(path)?, path)
}

/// [`read_euroc_csv`] on text already in memory; `path` names it in error messages.
pub fn parse_euroc_csv(text: &str, path: &Path) -> Result<Trajectory, EvalError> {
    parse_rows(text, path, |line| {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() < EUROC_FIELDS.len() {
            return Err(format!(
                "expected at least 8 comma-separated fields (timestamp, position, quaternion w x y z), found {}",
                fields.len()
            ));
        }
        let v = numbers(&fields[..EUROC_FIELDS.len()], &EUROC_FIELDS)?;
        let pose = pose(
            Vector3::new(v[1], v[2], v[3]),
            Quaternion::new(v[4], v[5], v[6], v[7]),
        )?;
        Ok((v[0] / 1e9, pose))
    })
}

fn read_text(path: &Path) -> Result<String, EvalError> {
    fs::read_to_string(path).map_err(|error| EvalError::Io {
        path: path.to_path_buf(),
        error,
    })
}

/// Parses every non-comment, non-blank line with `row`, adding file and line to its errors.
fn parse_rows(
    text: &str,
    path: &Path,
    row: impl Fn(&str) -> Result<(f64, Pose), String>,
) -> Result<Trajectory, EvalError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut stamps = Vec::new();
    let mut poses = Vec::new();
    for (index, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let (stamp, pose) = row(line).map_err(|message| EvalError::Parse {
            path: path.to_path_buf(),
            line: index + 1,
            message,
        })?;
        stamps.push(stamp);
        poses.push(pose);
    }
    if poses.is_empty() {
        return Err(EvalError::EmptyFile {
            path: path.to_path_buf(),
        });
    }
    Trajectory::new(stamps, poses)
}

/// The fields as finite numbers; `names` label them in messages.
fn numbers(fields: &[&str], names: &[&str]) -> Result<Vec<f64>, String> {
    fields
        .iter()
        .zip(names)
        .enumerate()
        .map(|(i, (text, name))| {
            let value: f64 = text.parse().map_err(|_| {
                format!(
                    "field {} `{name}`: cannot parse {text:?} as a number",
                    i + 1
                )
            })?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(format!(
                    "field {} `{name}`: value {text:?} is not finite",
                    i + 1
                ))
            }
        })
        .collect()
}

fn pose(translation: Vector3<f64>, q: Quaternion<f64>) -> Result<Pose, String> {
    // Files round quaternions to a few digits; normalise like evo (which normalises when it
    // builds the rotation matrix), but a zero quaternion is no rotation at all.
    if q.norm() < 1e-9 {
        return Err(format!(
            "quaternion {:?} has zero norm",
            q.coords.as_slice()
        ));
    }
    Ok(Pose::new(UnitQuaternion::from_quaternion(q), translation))
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    fn p() -> &'static Path {
        Path::new("traj.txt")
    }

    #[test]
    fn tum_skips_comments_and_blank_lines() {
        let text = "# comment\n\n1.5 1 2 3 0 0 0 2\n#x\r\n2.5  4 5 6\t0 0 1 0\r\n";
        let t = parse_tum(text, p()).unwrap();
        assert_eq!(t.stamps(), &[1.5, 2.5]);
        assert_eq!(t.poses()[0].translation, Vector3::new(1.0, 2.0, 3.0));
        // qw = 2 is normalised to the identity.
        assert_eq!(t.poses()[0].rotation, UnitQuaternion::identity());
        // qz = 1: half a turn about z, with x, y, z, w order.
        let q = t.poses()[1].rotation;
        assert!((q.k - 1.0).abs() < 1e-15 && q.w.abs() < 1e-15);
    }

    #[test]
    fn tum_errors_name_file_and_line() {
        let err = parse_tum("# c\n1 2 3 4 0 0 0 1\n1 2 3\n", p()).unwrap_err();
        assert_eq!(
            err.to_string(),
            "traj.txt:3: expected 8 fields `t x y z qx qy qz qw`, found 3"
        );
        let err = parse_tum("1 2 3 x 0 0 0 1\n", p()).unwrap_err();
        assert_eq!(
            err.to_string(),
            "traj.txt:1: field 4 `z`: cannot parse \"x\" as a number"
        );
        let err = parse_tum("1 2 3 4 0 0 0 NaN\n", p()).unwrap_err();
        assert!(
            err.to_string().starts_with("traj.txt:1: field 8 `qw`"),
            "{err}"
        );
        let err = parse_tum("1 2 3 4 0 0 0 0\n", p()).unwrap_err();
        assert!(err.to_string().contains("zero norm"), "{err}");
        let err = parse_tum("# only a comment\n", p()).unwrap_err();
        assert_eq!(err.to_string(), "traj.txt: no poses in file");
    }

    #[test]
    fn euroc_reads_header_ns_and_wxyz() {
        let text = "\u{feff}#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_RS_R_x [m s^-1]\n\
                    1403715524907143168,0.5,1.9,0.9,0.0,0.0,0.0,1.0,0.1\n";
        let t = parse_euroc_csv(text, p()).unwrap();
        assert_eq!(t.stamps(), &[1403715524907143168.0 / 1e9]);
        assert_eq!(t.poses()[0].translation, Vector3::new(0.5, 1.9, 0.9));
        assert!((t.poses()[0].rotation.k - 1.0).abs() < 1e-15);
        let err = parse_euroc_csv("#h\n1,2,3\n", p()).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("traj.txt:2: expected at least 8"),
            "{err}"
        );
    }

    #[test]
    fn reads_from_disk_and_reports_missing_files() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("est.tum");
        let mut f = fs::File::create(&path).unwrap();
        writeln!(f, "0.1 0 0 0 0 0 0 1").unwrap();
        drop(f);
        assert_eq!(read_tum(&path).unwrap().len(), 1);
        let missing = dir.path().join("missing.csv");
        let err = read_euroc_csv(&missing).unwrap_err();
        let shown = err.to_string();
        assert!(
            shown.starts_with(&format!("{}: cannot read: ", missing.display())),
            "{shown}"
        );
        assert!(!shown.contains('\n'));
    }
}
