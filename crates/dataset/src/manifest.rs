//! `manifest.json` of DATASET/ and RESULTS/: format name, version, and what the directory holds.

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::{Error, ErrorKind, Result, one_line_message};
use crate::fsutil::{read_text, write_file};
use crate::types::validate_robot_name;

/// The DATASET/ format version this build writes. Version 2 added `in_image_fraction` to
/// `labels/visible.csv` and rows for tags cut by the image edge; version 3 added the streams of
/// recorded data (`odom0/`, `rb0/`, point landmarks, the manifest's `recording`) and made the
/// camera and IMU streams optional. Versions 1 and 2 are still read.
pub const DATASET_VERSION: u64 = 3;
/// The DATASET/ versions this build reads.
const DATASET_VERSIONS_READ: (&[u64], &str) = (&[1, 2, 3], "1, 2 or 3");
/// The RESULTS/ format version this build reads and writes.
pub const RESULTS_VERSION: u64 = 1;
/// The RESULTS/ versions this build reads.
const RESULTS_VERSIONS_READ: (&[u64], &str) = (&[1], "1");
/// `format` of a DATASET/ manifest.
pub const DATASET_FORMAT: &str = "nekton-dataset";
/// `format` of a RESULTS/ manifest.
pub const RESULTS_FORMAT: &str = "nekton-results";

/// DATASET/`manifest.json` (the format is implied: [`DATASET_FORMAT`]; written as
/// [`DATASET_VERSION`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DatasetManifest {
    /// The scenario's `name`.
    pub scenario: String,
    /// The robots, in scenario order; each has a `<robot>/` directory.
    pub robots: Vec<String>,
    /// What wrote the dataset, e.g. `nekton 0.1.0`.
    pub generator: String,
}

/// Where a recorded (imported) dataset came from: DATASET/`manifest.json`'s `recording`
/// (format version 3; absent from generated datasets).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    /// The recording, in words (e.g. `MR.CLAM dataset 6 (Leung et al., IJRR 2011)`).
    pub source: String,
    /// The importer that converted it (e.g. `mrclam`).
    pub importer: String,
    /// The source clock's time of this dataset's t = 0: Unix time, nanoseconds. Every
    /// `timestamp [ns]` is nanoseconds after it.
    pub epoch_unix_ns: u64,
    /// The link model that `comm/links.csv` was drawn from (the recording has no links).
    pub links: LinkModel,
}

/// The link model behind a recorded dataset's `comm/links.csv`: per slot and ordered robot
/// pair, D = 1 / (1 + exp((r − range_m) / falloff_m)) at the robots' true distance r, and the
/// packet delivered with probability (1 − packet_loss) · D (as the generator's `[comm]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LinkModel {
    /// Range where D = 0.5, metres.
    pub range_m: f64,
    /// Width of the logistic fall-off, metres.
    pub falloff_m: f64,
    /// Loss independent of range, in [0, 1).
    pub packet_loss: f64,
    /// Link bandwidth, bits per second.
    pub bandwidth_bps: f64,
    /// Largest message per slot, bytes.
    pub max_message_bytes: u32,
    /// Slot length, seconds.
    pub slot_s: f64,
    /// Seed of the loss draws (stream `comm.links`).
    pub seed: u64,
}

/// RESULTS/`manifest.json` (format and version are implied: [`RESULTS_FORMAT`],
/// [`RESULTS_VERSION`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ResultsManifest {
    /// The `scenario` of the dataset the results were computed on.
    pub dataset: String,
    /// The run's configuration: a free JSON object.
    pub config: Map<String, Value>,
}

#[derive(Serialize, Deserialize)]
struct DatasetWire {
    format: String,
    version: u64,
    scenario: String,
    robots: Vec<String>,
    generator: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    recording: Option<Recording>,
}

#[derive(Serialize, Deserialize)]
struct ResultsWire {
    format: String,
    version: u64,
    dataset: String,
    config: Map<String, Value>,
}

/// Reads DATASET/`manifest.json`: checks format, version and robot names.
pub fn read_dataset_manifest(path: impl AsRef<Path>) -> Result<DatasetManifest> {
    read_dataset_manifest_version(path).map(|m| m.manifest)
}

/// What [`read_dataset_manifest_version`] found: the manifest, its format version and, in a
/// recorded dataset, its `recording`.
pub(crate) struct ManifestRead {
    /// The manifest.
    pub(crate) manifest: DatasetManifest,
    /// The format version the file declares.
    pub(crate) version: u64,
    /// `recording`, when present (version 3 only).
    pub(crate) recording: Option<Recording>,
}

/// [`read_dataset_manifest`], with the format version the file declares and its `recording`.
pub(crate) fn read_dataset_manifest_version(path: impl AsRef<Path>) -> Result<ManifestRead> {
    let path = path.as_ref();
    let wire: DatasetWire = read_manifest(path, DATASET_FORMAT, DATASET_VERSIONS_READ)?;
    if wire.recording.is_some() && wire.version < 3 {
        return Err(Error::invalid(
            path,
            format!(
                "`recording` needs format version 3, the file says {}",
                wire.version
            ),
        ));
    }
    let manifest = DatasetManifest {
        scenario: wire.scenario,
        robots: wire.robots,
        generator: wire.generator,
    };
    check_robots(&manifest.robots).map_err(|m| Error::invalid(path, m))?;
    Ok(ManifestRead {
        manifest,
        version: wire.version,
        recording: wire.recording,
    })
}

/// Writes DATASET/`manifest.json` (pretty-printed, keys in a fixed order).
pub fn write_dataset_manifest(path: impl AsRef<Path>, manifest: &DatasetManifest) -> Result<()> {
    write_dataset_manifest_with(path.as_ref(), manifest, None)
}

/// [`write_dataset_manifest`] with a recorded dataset's `recording`.
pub(crate) fn write_dataset_manifest_with(
    path: &Path,
    manifest: &DatasetManifest,
    recording: Option<&Recording>,
) -> Result<()> {
    check_robots(&manifest.robots).map_err(|m| Error::invalid(path, m))?;
    let wire = DatasetWire {
        format: DATASET_FORMAT.to_string(),
        version: DATASET_VERSION,
        scenario: manifest.scenario.clone(),
        robots: manifest.robots.clone(),
        generator: manifest.generator.clone(),
        recording: recording.cloned(),
    };
    write_json(path, &wire)
}

/// Reads RESULTS/`manifest.json`: checks format and version.
pub fn read_results_manifest(path: impl AsRef<Path>) -> Result<ResultsManifest> {
    let wire: ResultsWire = read_manifest(path.as_ref(), RESULTS_FORMAT, RESULTS_VERSIONS_READ)?;
    Ok(ResultsManifest {
        dataset: wire.dataset,
        config: wire.config,
    })
}

/// Writes RESULTS/`manifest.json`.
pub fn write_results_manifest(path: impl AsRef<Path>, manifest: &ResultsManifest) -> Result<()> {
    let wire = ResultsWire {
        format: RESULTS_FORMAT.to_string(),
        version: RESULTS_VERSION,
        dataset: manifest.dataset.clone(),
        config: manifest.config.clone(),
    };
    write_json(path.as_ref(), &wire)
}

/// Checks that results were computed on this dataset (same scenario name); the error names both.
pub fn check_results_match_dataset(
    results: &ResultsManifest,
    dataset: &DatasetManifest,
) -> Result<()> {
    if results.dataset == dataset.scenario {
        return Ok(());
    }
    Err(Error {
        path: None,
        location: None,
        kind: ErrorKind::DatasetMismatch {
            results: results.dataset.clone(),
            dataset: dataset.scenario.clone(),
        },
    })
}

/// Checks robot names: valid and unique.
fn check_robots(robots: &[String]) -> std::result::Result<(), String> {
    for (i, robot) in robots.iter().enumerate() {
        validate_robot_name(robot)?;
        if robots[..i].contains(robot) {
            return Err(format!("robot {robot:?} is listed twice"));
        }
    }
    Ok(())
}

/// Parses a manifest: `format` first, then `version`, then the rest (so that a file of another
/// format or version is reported as such, not as a missing key).
fn read_manifest<T: serde::de::DeserializeOwned>(
    path: &Path,
    format: &'static str,
    (versions, versions_text): (&[u64], &'static str),
) -> Result<T> {
    let text = read_text(path)?;
    let value: Value = parse_json(path, &text)?;
    let found = |key: &str| {
        value
            .get(key)
            .map_or("<missing>".to_string(), Value::to_string)
    };
    if value.get("format").and_then(Value::as_str) != Some(format) {
        let kind = ErrorKind::UnknownFormat {
            expected: format,
            found: found("format"),
        };
        return Err(Error::file(path, kind));
    }
    if !value
        .get("version")
        .and_then(Value::as_u64)
        .is_some_and(|v| versions.contains(&v))
    {
        let kind = ErrorKind::UnknownVersion {
            supported: versions_text,
            found: found("version"),
        };
        return Err(Error::file(path, kind));
    }
    parse_json(path, &text)
}

/// Parses JSON text, errors at the parser's line and column.
pub(crate) fn parse_json<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T> {
    serde_json::from_str(text).map_err(|e| json_error(path, 0, &e))
}

/// A serde_json error as this crate's error; `line_offset` is added to its line (for JSONL).
pub(crate) fn json_error(path: &Path, line_offset: usize, e: &serde_json::Error) -> Error {
    let kind = ErrorKind::Parse(one_line_message(&e.to_string()));
    if e.line() == 0 {
        Error::file(path, kind)
    } else {
        Error::at(path, line_offset + e.line(), e.column(), kind)
    }
}

/// Writes pretty JSON with a final newline.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::file(path, ErrorKind::Parse(one_line_message(&e.to_string()))))?;
    text.push('\n');
    write_file(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use std::fs;

    use super::*;

    fn dataset() -> DatasetManifest {
        DatasetManifest {
            scenario: "two-auvs".into(),
            robots: vec!["auv0".into(), "auv1".into()],
            generator: "nekton 0.1.0".into(),
        }
    }

    #[test]
    fn dataset_manifest_round_trip_and_layout() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("manifest.json");
        write_dataset_manifest(&path, &dataset()).unwrap();
        assert_eq!(read_dataset_manifest(&path).unwrap(), dataset());
        let value: Value = serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(value["format"], "nekton-dataset");
        assert_eq!(value["version"], 3);
        assert!(
            value.get("recording").is_none(),
            "generated datasets have none"
        );
        assert_eq!(value["robots"][1], "auv1");
    }

    #[test]
    fn results_manifest_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("manifest.json");
        let mut config = Map::new();
        config.insert("max_active".into(), Value::from(20));
        config.insert("gain".into(), Value::from(0.1 + 0.2));
        let manifest = ResultsManifest {
            dataset: "two-auvs".into(),
            config,
        };
        write_results_manifest(&path, &manifest).unwrap();
        assert_eq!(read_results_manifest(&path).unwrap(), manifest);
    }

    fn manifest_error(json: &str) -> String {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("manifest.json");
        fs::write(&path, json).unwrap();
        read_dataset_manifest(&path).unwrap_err().to_string()
    }

    #[test]
    fn rejects_unknown_version() {
        let msg = manifest_error(
            r#"{"format": "nekton-dataset", "version": 4, "scenario": "s", "robots": [], "generator": "g"}"#,
        );
        assert!(
            msg.contains("manifest.json: unsupported format version 4"),
            "{msg}"
        );
        assert!(msg.contains("reads version 1, 2 or 3"), "{msg}");
        let msg = manifest_error(r#"{"format": "nekton-dataset"}"#);
        assert!(
            msg.contains("unsupported format version <missing>"),
            "{msg}"
        );
    }

    #[test]
    fn rejects_unknown_format() {
        let msg = manifest_error(
            r#"{"format": "nekton-results", "version": 1, "dataset": "s", "config": {}}"#,
        );
        assert!(
            msg.contains(
                "manifest.json: unknown format \"nekton-results\" (expected \"nekton-dataset\")"
            ),
            "{msg}"
        );
        let msg = manifest_error("{}");
        assert!(msg.contains("unknown format <missing>"), "{msg}");
    }

    #[test]
    fn rejects_syntax_errors_and_bad_robots_with_location() {
        let msg = manifest_error("{\n  \"format\": \"nekton-dataset\",\n  oops\n}");
        assert!(msg.contains("manifest.json:3:"), "{msg}");
        assert_eq!(msg.lines().count(), 1);
        let msg = manifest_error(
            r#"{"format": "nekton-dataset", "version": 1, "scenario": "s", "robots": ["a", "a"], "generator": "g"}"#,
        );
        assert!(
            msg.contains("manifest.json: robot \"a\" is listed twice"),
            "{msg}"
        );
        let msg = manifest_error(r#"{"format": "nekton-dataset", "version": 1}"#);
        assert!(msg.contains("missing field `scenario`"), "{msg}");
    }

    #[test]
    fn missing_manifest() {
        let dir = tempfile::tempdir().unwrap();
        let msg = read_dataset_manifest(dir.path().join("manifest.json"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("manifest.json: missing file"), "{msg}");
    }

    #[test]
    fn results_must_match_dataset() {
        let results = ResultsManifest {
            dataset: "other".into(),
            config: Map::new(),
        };
        let msg = check_results_match_dataset(&results, &dataset())
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("\"other\"") && msg.contains("\"two-auvs\""),
            "{msg}"
        );
        let results = ResultsManifest {
            dataset: "two-auvs".into(),
            config: Map::new(),
        };
        assert!(check_results_match_dataset(&results, &dataset()).is_ok());
    }
}
