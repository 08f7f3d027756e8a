//! The JSON files of RESULTS/: `merges.jsonl`, `comm.jsonl` (one compact object per line) and
//! `timing.json`.
//!
//! JSON cannot hold NaN or infinities (serde_json would silently write `null`), so writers
//! check every float first. Unknown keys are ignored when reading.

use std::collections::BTreeMap;
use std::path::Path;

use nalgebra::{Isometry3, Quaternion, Translation3};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{Error, ErrorKind, Result, one_line_message};
use crate::fsutil::{lines, read_text, write_file};
use crate::manifest::{parse_json, write_json};
use crate::types::{LandmarkKey, Nanos, unit_quaternion, validate_robot_name};

/// One line of `merges.jsonl`: a map merge between two robots.
#[derive(Clone, Debug, PartialEq)]
pub struct MergeRecord {
    /// When the merge happened (`timestamp_ns`).
    pub timestamp: Nanos,
    /// The two robots `[a, b]`.
    pub robots: [String; 2],
    /// Matched landmark pairs `[key in a's map, key in b's map]`.
    pub matched: Vec<[LandmarkKey; 2]>,
    /// `T_a_b`: the estimated transform from b's map frame to a's, written
    /// `{"translation": [x, y, z], "rotation_wxyz": [w, x, y, z]}`.
    pub a_from_b: Isometry3<f64>,
    /// Bytes exchanged for the merge.
    pub bytes: u64,
    /// The other robot's own landmarks whose summaries the receiver (the robot that made this
    /// record) had received by then, named by that robot (`received`; empty in files written
    /// before the field existed).
    pub received: Vec<LandmarkKey>,
    /// A revocation (`"revoked": true`; absent, and false, on every other record): the robot
    /// that aligned the pair withdrew that alignment at `timestamp`, and the pair's earlier
    /// records no longer join the two teams (FORMAT.md). `matched` and `received` are empty and
    /// `a_from_b` is the alignment withdrawn.
    pub revoked: bool,
}

/// One line of `comm.jsonl`: a message between two robots.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommRecord {
    /// Send time.
    #[serde(rename = "timestamp_ns")]
    pub timestamp: Nanos,
    /// Sender.
    pub from: String,
    /// Receiver.
    pub to: String,
    /// Message size, bytes.
    pub bytes: u64,
    /// What the message carried (free word, e.g. `summary`, `landmarks`).
    pub kind: String,
    /// Whether it arrived.
    pub delivered: bool,
}

/// `timing.json`: one entry per pipeline stage, keyed (and sorted) by stage name, and the
/// whole run's entry `run` (absent in files written before it existed, and from `nekton
/// detect`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Stage name (e.g. `frontend`, `seif`, `merge`) to its timing.
    #[serde(flatten)]
    pub stages: BTreeMap<String, StageTiming>,
    /// The run as a whole: its wall time, its time budget and whether it stopped there, the
    /// frames processed, and the process's memory.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run: Option<RunTiming>,
}

/// `timing.json`'s `run` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunTiming {
    /// Wall time from the start of the run (reading the dataset) to writing `timing.json`,
    /// seconds.
    pub wall_s: f64,
    /// When the filters started, seconds from the start of the run (after reading the dataset
    /// and the up-front front-end); absent in files written before the field existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filters_started_s: Option<f64>,
    /// The run's wall-time budget, seconds (`nekton run --time-budget-s`), `null` without one.
    pub time_budget_s: Option<f64>,
    /// Whether the budget ran out with frames left: the results then cover only the frames
    /// processed (`frames_processed` < `frames_total`).
    pub stopped_by_budget: bool,
    /// Camera frames processed by the filters, summed over the robots.
    pub frames_processed: u64,
    /// Camera frames in the dataset, summed over the robots.
    pub frames_total: u64,
    /// The same per robot, keyed by robot name.
    pub robots: BTreeMap<String, RobotFrames>,
    /// Peak resident memory of the process (Linux `VmHWM`), bytes; absent where the system does
    /// not report it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_rss_bytes: Option<u64>,
    /// Resident memory when the filters started (Linux `VmRSS`, after reading the dataset and
    /// the up-front front-end), bytes; absent where the system does not report it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rss_at_filter_start_bytes: Option<u64>,
}

/// One robot's frames in `timing.json`'s `run` entry.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RobotFrames {
    /// Camera frames its filter processed.
    pub frames_processed: u64,
    /// Camera frames it has in the dataset.
    pub frames_total: u64,
    /// Factorisations of its filters that failed (the information matrix, or the local block
    /// of it a step needed, not positive definite); each left the estimate as it was. Absent in
    /// files written before it existed (read as 0).
    #[serde(default)]
    pub solver_failures: u64,
    /// Whole-map solves of its filters (exact recovery: merge slots, the final map, refreshes),
    /// the steps whose cost grows with the map. Absent in files written before it existed
    /// (read as 0).
    #[serde(default)]
    pub exact_solves: u64,
    /// ESEIF marginalise-and-relocalise steps of its filters. Absent in files written before
    /// it existed (read as 0).
    #[serde(default)]
    pub relocalisations: u64,
    /// ESEIF frames past twice the active bound with no consistent tag to relocalise from, cut
    /// back by SEIF sparsification instead (overconfident; warned). Absent in files written
    /// before it existed (read as 0).
    #[serde(default)]
    pub sparsification_fallbacks: u64,
}

/// The timing of one stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StageTiming {
    /// Frames processed.
    pub frames: u64,
    /// Total wall time, seconds.
    pub total_s: f64,
    /// Per-frame wall time statistics, milliseconds.
    pub per_frame_ms: PerFrameMs,
}

/// Per-frame time statistics, milliseconds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PerFrameMs {
    /// Mean.
    pub mean: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Maximum.
    pub max: f64,
}

#[derive(Serialize, Deserialize)]
struct MergeWire {
    timestamp_ns: u64,
    robots: [String; 2],
    matched: Vec<[LandmarkKey; 2]>,
    #[serde(rename = "T_a_b")]
    t_a_b: TransformWire,
    bytes: u64,
    #[serde(default)]
    received: Vec<LandmarkKey>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    revoked: bool,
}

#[derive(Serialize, Deserialize)]
struct TransformWire {
    translation: [f64; 3],
    rotation_wxyz: [f64; 4],
}

/// Reads `merges.jsonl`.
pub fn read_merges(path: impl AsRef<Path>) -> Result<Vec<MergeRecord>> {
    read_jsonl(path.as_ref(), |wire: MergeWire| {
        check_robots(&wire.robots)?;
        let [w, x, y, z] = wire.t_a_b.rotation_wxyz;
        let rotation = unit_quaternion(Quaternion::new(w, x, y, z)).map_err(|norm| {
            ErrorKind::NonUnitQuaternion {
                fields: "T_a_b.rotation_wxyz".into(),
                norm,
            }
        })?;
        let translation = Translation3::from(wire.t_a_b.translation);
        Ok(MergeRecord {
            timestamp: Nanos(wire.timestamp_ns),
            robots: wire.robots,
            matched: wire.matched,
            a_from_b: Isometry3::from_parts(translation, rotation),
            bytes: wire.bytes,
            received: wire.received,
            revoked: wire.revoked,
        })
    })
}

/// Writes `merges.jsonl` (creating parent directories).
pub fn write_merges(path: impl AsRef<Path>, records: &[MergeRecord]) -> Result<()> {
    write_jsonl(path.as_ref(), records, |r| {
        check_robots(&r.robots)?;
        let q = r.a_from_b.rotation;
        let wire = MergeWire {
            timestamp_ns: r.timestamp.0,
            robots: r.robots.clone(),
            matched: r.matched.clone(),
            t_a_b: TransformWire {
                translation: r.a_from_b.translation.vector.into(),
                rotation_wxyz: [q.w, q.i, q.j, q.k],
            },
            bytes: r.bytes,
            received: r.received.clone(),
            revoked: r.revoked,
        };
        check_finite("T_a_b.translation", &wire.t_a_b.translation)?;
        check_finite("T_a_b.rotation_wxyz", &wire.t_a_b.rotation_wxyz)?;
        Ok(wire)
    })
}

/// Reads `comm.jsonl`.
pub fn read_comm(path: impl AsRef<Path>) -> Result<Vec<CommRecord>> {
    read_jsonl(path.as_ref(), |r: CommRecord| {
        check_robots(&[&r.from, &r.to])?;
        Ok(r)
    })
}

/// Writes `comm.jsonl` (creating parent directories).
pub fn write_comm(path: impl AsRef<Path>, records: &[CommRecord]) -> Result<()> {
    write_jsonl(path.as_ref(), records, |r| {
        check_robots(&[&r.from, &r.to])?;
        Ok(r)
    })
}

/// Reads `timing.json`.
pub fn read_timing(path: impl AsRef<Path>) -> Result<Timing> {
    let path = path.as_ref();
    parse_json(path, &read_text(path)?)
}

/// Writes `timing.json` (creating parent directories); non-finite times are errors.
pub fn write_timing(path: impl AsRef<Path>, timing: &Timing) -> Result<()> {
    let path = path.as_ref();
    for (name, stage) in &timing.stages {
        let ms = &stage.per_frame_ms;
        check_finite(&format!("{name}.total_s"), &[stage.total_s])
            .and_then(|()| {
                check_finite(
                    &format!("{name}.per_frame_ms"),
                    &[ms.mean, ms.p50, ms.p95, ms.max],
                )
            })
            .map_err(|kind| Error::file(path, kind))?;
    }
    if let Some(run) = &timing.run {
        let budget = run.time_budget_s.unwrap_or(0.0);
        let started = run.filters_started_s.unwrap_or(0.0);
        check_finite("run", &[run.wall_s, budget, started])
            .map_err(|kind| Error::file(path, kind))?;
        check_robots(&run.robots.keys().collect::<Vec<_>>())
            .map_err(|kind| Error::file(path, kind))?;
    }
    write_json(path, timing)
}

fn check_robots<S: AsRef<str>>(robots: &[S]) -> std::result::Result<(), ErrorKind> {
    robots
        .iter()
        .try_for_each(|r| validate_robot_name(r.as_ref()))
        .map_err(ErrorKind::Invalid)
}

fn check_finite(field: &str, values: &[f64]) -> std::result::Result<(), ErrorKind> {
    match values.iter().find(|v| !v.is_finite()) {
        None => Ok(()),
        Some(v) => Err(ErrorKind::NonFinite {
            field: field.to_string(),
            text: v.to_string(),
        }),
    }
}

/// Reads one JSON object per line; `convert` turns each into a record, its errors are reported
/// at that line.
fn read_jsonl<W: DeserializeOwned, T>(
    path: &Path,
    convert: impl Fn(W) -> std::result::Result<T, ErrorKind>,
) -> Result<Vec<T>> {
    let text = read_text(path)?;
    lines(&text)
        .into_iter()
        .map(|(line_no, line)| {
            if line.trim().is_empty() {
                let kind = ErrorKind::Parse("empty line".to_string());
                return Err(Error::at_line(path, line_no, kind));
            }
            let wire: W = serde_json::from_str(line).map_err(|e| {
                let kind = ErrorKind::Parse(one_line_message(&e.to_string()));
                Error::at(path, line_no, e.column(), kind)
            })?;
            convert(wire).map_err(|kind| Error::at_line(path, line_no, kind))
        })
        .collect()
}

/// Writes one compact JSON object per line, `\n`-terminated.
fn write_jsonl<'a, T, W: Serialize>(
    path: &Path,
    records: &'a [T],
    convert: impl Fn(&'a T) -> std::result::Result<W, ErrorKind>,
) -> Result<()> {
    let mut text = String::new();
    for (i, record) in records.iter().enumerate() {
        let line_no = i + 1;
        let wire = convert(record).map_err(|kind| Error::at_line(path, line_no, kind))?;
        let line = serde_json::to_string(&wire).map_err(|e| {
            Error::at_line(
                path,
                line_no,
                ErrorKind::Parse(one_line_message(&e.to_string())),
            )
        })?;
        text.push_str(&line);
        text.push('\n');
    }
    write_file(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use std::fs;

    use nalgebra::UnitQuaternion;

    use super::*;
    use crate::rows::test_util::{assert_bit_identical, pose};

    fn key(robot: &str, index: u32) -> LandmarkKey {
        LandmarkKey {
            robot: robot.into(),
            index,
        }
    }

    fn merges() -> Vec<MergeRecord> {
        vec![
            MergeRecord {
                timestamp: Nanos(30_000_000_000),
                robots: ["auv0".into(), "auv1".into()],
                matched: vec![
                    [key("auv0", 3), key("auv1", 0)],
                    [key("auv0", 5), key("auv1", 2)],
                ],
                a_from_b: pose(0.7),
                bytes: 188,
                received: vec![key("auv1", 0), key("auv1", 2), key("auv1", 4)],
                revoked: false,
            },
            MergeRecord {
                timestamp: Nanos(31_000_000_000),
                robots: ["auv0".into(), "auv2".into()],
                matched: vec![],
                a_from_b: Isometry3::identity(),
                bytes: 0,
                received: vec![],
                revoked: true,
            },
        ]
    }

    #[test]
    fn merges_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("merges.jsonl");
        write_merges(&path, &merges()).unwrap();
        assert_bit_identical(&read_merges(&path).unwrap(), &merges());
        let text = fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 2);
        let first: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
        assert_eq!(first["matched"][0][0], "auv0:3");
        assert_eq!(first["T_a_b"]["rotation_wxyz"].as_array().unwrap().len(), 4);
        assert_eq!(first["timestamp_ns"], 30_000_000_000u64);
    }

    #[test]
    fn merges_reject_non_unit_rotation_and_non_finite() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("merges.jsonl");
        write_merges(&path, &merges()).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        let bad = text.replace(
            "\"rotation_wxyz\":[1.0,0.0,0.0,0.0]",
            "\"rotation_wxyz\":[2.0,0.0,0.0,0.0]",
        );
        assert_ne!(bad, text);
        fs::write(&path, bad).unwrap();
        let msg = read_merges(&path).unwrap_err().to_string();
        assert!(
            msg.contains("merges.jsonl:2: quaternion (T_a_b.rotation_wxyz) has norm 2"),
            "{msg}"
        );

        let mut records = merges();
        records[0].a_from_b.translation.x = f64::INFINITY;
        let msg = write_merges(&path, &records).unwrap_err().to_string();
        assert!(
            msg.contains("merges.jsonl:1: field `T_a_b.translation`"),
            "{msg}"
        );
    }

    #[test]
    fn merges_syntax_error_has_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("merges.jsonl");
        write_merges(&path, &merges()).unwrap();
        let text = fs::read_to_string(&path).unwrap() + "{\"timestamp_ns\": x}\n";
        fs::write(&path, text).unwrap();
        let msg = read_merges(&path).unwrap_err().to_string();
        assert!(msg.contains("merges.jsonl:3:"), "{msg}");
        assert_eq!(msg.lines().count(), 1);
    }

    #[test]
    fn comm_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("comm.jsonl");
        let records = vec![
            CommRecord {
                timestamp: Nanos(1),
                from: "auv0".into(),
                to: "auv1".into(),
                bytes: 192,
                kind: "summary".into(),
                delivered: true,
            },
            CommRecord {
                timestamp: Nanos(1),
                from: "auv1".into(),
                to: "auv0".into(),
                bytes: 64,
                kind: "landmarks".into(),
                delivered: false,
            },
        ];
        write_comm(&path, &records).unwrap();
        assert_eq!(read_comm(&path).unwrap(), records);
        let text = fs::read_to_string(&path).unwrap();
        assert!(
            text.starts_with("{\"timestamp_ns\":1,\"from\":\"auv0\","),
            "{text}"
        );
    }

    #[test]
    fn timing_round_trip_sorted_and_finite() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("timing.json");
        let stage = |frames: u64, mean: f64| StageTiming {
            frames,
            total_s: frames as f64 * mean * 1e-3,
            per_frame_ms: PerFrameMs {
                mean,
                p50: mean * 0.9,
                p95: mean * 1.7,
                max: mean * 3.1,
            },
        };
        let mut timing = Timing::default();
        timing.stages.insert("seif".into(), stage(600, 1.234));
        timing.stages.insert("frontend".into(), stage(600, 8.5));
        write_timing(&path, &timing).unwrap();
        assert_bit_identical(&read_timing(&path).unwrap(), &timing);
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.find("frontend").unwrap() < text.find("seif").unwrap());

        timing.stages.insert("merge".into(), stage(1, f64::NAN));
        let msg = write_timing(&path, &timing).unwrap_err().to_string();
        assert!(msg.contains("timing.json: field `merge.total_s`"), "{msg}");
    }

    /// The `run` entry sits beside the stages, round-trips, and is absent when there is none
    /// (files written before it existed read back the same).
    #[test]
    fn timing_run_entry_round_trips_beside_the_stages() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("timing.json");
        let stage = StageTiming {
            frames: 3,
            total_s: 0.003,
            per_frame_ms: PerFrameMs {
                mean: 1.0,
                p50: 1.0,
                p95: 1.0,
                max: 1.0,
            },
        };
        let mut timing = Timing::default();
        timing.stages.insert("auv0/backend".into(), stage);
        write_timing(&path, &timing).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(!text.contains("\"run\""), "{text}");
        assert_eq!(read_timing(&path).unwrap(), timing);

        let robots = BTreeMap::from([(
            "auv0".to_owned(),
            RobotFrames {
                frames_processed: 3,
                frames_total: 101,
                solver_failures: 2,
                exact_solves: 7,
                relocalisations: 5,
                sparsification_fallbacks: 1,
            },
        )]);
        timing.run = Some(RunTiming {
            wall_s: 0.25,
            filters_started_s: Some(0.125),
            time_budget_s: Some(0.2),
            stopped_by_budget: true,
            frames_processed: 3,
            frames_total: 101,
            robots,
            peak_rss_bytes: Some(123 << 20),
            rss_at_filter_start_bytes: None,
        });
        write_timing(&path, &timing).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        assert!(
            !text.contains("rss_at_filter_start_bytes"),
            "absent, not null: {text}"
        );
        assert_bit_identical(&read_timing(&path).unwrap(), &timing);
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(json["run"]["stopped_by_budget"], true, "{text}");
        assert_eq!(json["auv0/backend"]["frames"], 3, "{text}");

        if let Some(run) = &mut timing.run {
            run.wall_s = f64::INFINITY;
        }
        let msg = write_timing(&path, &timing).unwrap_err().to_string();
        assert!(msg.contains("field `run`"), "{msg}");
    }

    #[test]
    fn rotation_survives_json() {
        let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("merges.jsonl");
        let mut records = merges();
        records[0].a_from_b.rotation = q;
        write_merges(&path, &records).unwrap();
        assert_bit_identical(&read_merges(&path).unwrap()[0].a_from_b.rotation, &q);
    }
}
