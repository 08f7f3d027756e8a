//! Fuzzing on stable Rust: every reader of outside input in this crate, fed the repository's own
//! files with random edits (bytes replaced, inserted, deleted, lines cut or repeated), must
//! return a clean error or a value, never panic, and its error must be one line naming the file
//! (what `nekton` prints).
//!
//! Seeds: the MR.CLAM excerpt (tests/data/mrclam6-120s) imported into a dataset (odometry,
//! range–bearing, TUM truth, point landmarks, links, manifest), the excerpt's own `.dat` files
//! (the importer), and the sensor YAMLs, merges.jsonl, comm.jsonl and timing.json this crate
//! writes, and the repository's scenario files (whose errors the CLI prefixes with the path).
//! Each target runs `NEKTON_FUZZ_CASES` cases (default 64: the test suite's slice), or
//! for `NEKTON_FUZZ_SECONDS` when that is set (`make fuzz`); it prints its executions.

// Helpers too: a failure is a test failure.
#![allow(clippy::unwrap_used, clippy::print_stderr)]

use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Matrix4};
use nekton_dataset::import::mrclam::{Options, import};
use nekton_dataset::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};

/// One edit of a seed file.
#[derive(Debug, Clone)]
enum Edit {
    Replace(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
    /// The line containing this position, twice.
    RepeatLine(usize),
}

/// Bytes that matter to the parsers, and any byte.
fn byte() -> impl Strategy<Value = u8> {
    prop_oneof![
        3 => prop::sample::select(b"0123456789,.-+eE#\n\r \t:[]{}\"nNaIif".to_vec()),
        1 => any::<u8>(),
    ]
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        4 => (any::<usize>(), byte()).prop_map(|(i, b)| Edit::Replace(i, b)),
        2 => (any::<usize>(), byte()).prop_map(|(i, b)| Edit::Insert(i, b)),
        2 => any::<usize>().prop_map(Edit::Delete),
        1 => any::<usize>().prop_map(Edit::Truncate),
        1 => any::<usize>().prop_map(Edit::RepeatLine),
    ]
}

fn apply(seed: &[u8], edits: &[Edit]) -> Vec<u8> {
    let mut b = seed.to_vec();
    for e in edits {
        let n = b.len().max(1);
        match *e {
            Edit::Replace(i, x) if !b.is_empty() => b[i % n] = x,
            Edit::Insert(i, x) => b.insert(i % (b.len() + 1), x),
            Edit::Delete(i) if !b.is_empty() => {
                b.remove(i % n);
            }
            Edit::Truncate(i) => b.truncate(i % (b.len() + 1)),
            Edit::RepeatLine(i) if !b.is_empty() => {
                let at = i % n;
                let start = b[..at]
                    .iter()
                    .rposition(|&c| c == b'\n')
                    .map_or(0, |p| p + 1);
                let end = b[at..]
                    .iter()
                    .position(|&c| c == b'\n')
                    .map_or(b.len(), |p| at + p + 1);
                let line = b[start..end].to_vec();
                b.splice(end..end, line);
            }
            _ => {}
        }
    }
    b
}

/// Runs `check` on mutations of `seed` written to `path`, for the configured cases or time;
/// returns the executions.
fn fuzz(name: &str, seed: &[u8], path: &Path, check: &dyn Fn(&Path) -> Result<()>) -> u64 {
    fuzz_with(name, seed, path, true, &|p| {
        check(p).map_err(|e| e.to_string())
    })
}

/// [`fuzz`] for any reader whose error displays: one line, naming the file when `names_file`.
fn fuzz_with(
    name: &str,
    seed: &[u8],
    path: &Path,
    names_file: bool,
    check: &dyn Fn(&Path) -> std::result::Result<(), String>,
) -> u64 {
    let seconds: Option<f64> = std::env::var("NEKTON_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok());
    let cases: u32 = std::env::var("NEKTON_FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(64);
    let deadline = seconds.map(|s| Instant::now() + Duration::from_secs_f64(s));
    let file = path.file_name().unwrap().to_string_lossy().into_owned();
    let executions = std::cell::Cell::new(0u64);
    for round in 0u64.. {
        let config = Config {
            cases: if deadline.is_some() { 256 } else { cases },
            failure_persistence: None,
            ..Config::default()
        };
        // Deterministic: round r's cases come from seed r, so the test suite's slice is the
        // same every time and `make fuzz`'s later rounds explore new cases.
        let mut rng_seed = [0u8; 32];
        rng_seed[..8].copy_from_slice(&round.to_le_bytes());
        let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &rng_seed);
        let mut runner = TestRunner::new_with_rng(config, rng);
        let result = runner.run(&prop::collection::vec(edit(), 1..8), |edits| {
            executions.set(executions.get() + 1);
            fs::write(path, apply(seed, &edits)).unwrap();
            if let Err(msg) = check(path)
                && (msg.contains('\n') || (names_file && !msg.contains(&file)))
            {
                return Err(TestCaseError::fail(format!(
                    "{name}: the error is not one line naming {file}: {msg:?}"
                )));
            }
            Ok(())
        });
        if let Err(e) = result {
            panic!("{name}: {e}");
        }
        if deadline.is_none_or(|d| Instant::now() >= d) {
            break;
        }
    }
    eprintln!("fuzz {name}: {} executions", executions.get());
    executions.get()
}

/// The first `lines` lines of `path` (a seed small enough to mutate meaningfully).
fn head(path: &Path, lines: usize) -> Vec<u8> {
    let text = fs::read_to_string(path).unwrap();
    text.lines()
        .take(lines)
        .map(|l| format!("{l}\n"))
        .collect::<String>()
        .into_bytes()
}

fn excerpt() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/mrclam6-120s")
}

/// The excerpt, imported.
fn imported(dir: &Path) -> PathBuf {
    let out = dir.join("mrclam6");
    import(&excerpt(), &out, &Options::default()).unwrap();
    out
}

#[test]
fn csv_readers_survive_mutated_recorded_files() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = imported(tmp.path());
    let work = tmp.path().join("work");
    fs::create_dir(&work).unwrap();
    type Reader = fn(&Path) -> Result<()>;
    let targets: [(&str, &str, Reader); 5] = [
        ("odometry", "robot2/odom0/data.csv", |p| {
            read_rows::<OdometryRow>(p).map(drop)
        }),
        ("range-bearing", "robot2/rb0/data.csv", |p| {
            read_rows::<RangeBearingRow>(p).map(drop)
        }),
        ("tum", "robot2/groundtruth/trajectory.tum", |p| {
            read_rows::<TumRow>(p).map(drop)
        }),
        ("point landmarks", "world/landmarks.csv", |p| {
            read_rows::<PointLandmarkRow>(p).map(drop)
        }),
        ("links", "comm/links.csv", |p| {
            read_rows::<LinkRow>(p).map(drop)
        }),
    ];
    for (name, file, read) in targets {
        let seed = head(&ds.join(file), 40);
        let path = work.join(Path::new(file).file_name().unwrap());
        assert!(fuzz(name, &seed, &path, &read) > 0);
    }
}

#[test]
fn the_dataset_manifest_and_results_json_survive_mutation() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = imported(tmp.path());
    let work = tmp.path().join("work");
    fs::create_dir(&work).unwrap();
    let seed = fs::read(ds.join("manifest.json")).unwrap();
    fuzz(
        "dataset manifest",
        &seed,
        &work.join("manifest.json"),
        &|p| read_dataset_manifest(p).map(drop),
    );

    let key = |robot: &str, index| LandmarkKey {
        robot: robot.into(),
        index,
    };
    let merges = work.join("seed-merges.jsonl");
    write_merges(
        &merges,
        &[MergeRecord {
            timestamp: Nanos(5_000_000_000),
            robots: ["robot1".into(), "robot2".into()],
            matched: vec![[key("robot1", 0), key("robot2", 3)]],
            a_from_b: Isometry3::translation(1.0, -2.0, 0.0),
            bytes: 192,
            received: vec![key("robot2", 3)],
            revoked: false,
        }],
    )
    .unwrap();
    fuzz(
        "merges.jsonl",
        &fs::read(&merges).unwrap(),
        &work.join("merges.jsonl"),
        &|p| read_merges(p).map(drop),
    );
    let comm = work.join("seed-comm.jsonl");
    write_comm(
        &comm,
        &[CommRecord {
            timestamp: Nanos(1_000_000_000),
            from: "robot1".into(),
            to: "robot2".into(),
            bytes: 150,
            kind: "map".into(),
            delivered: true,
        }],
    )
    .unwrap();
    fuzz(
        "comm.jsonl",
        &fs::read(&comm).unwrap(),
        &work.join("comm.jsonl"),
        &|p| read_comm(p).map(drop),
    );
    let timing = work.join("seed-timing.json");
    write_timing(&timing, &Timing::default()).unwrap();
    fuzz(
        "timing.json",
        &fs::read(&timing).unwrap(),
        &work.join("timing.json"),
        &|p| read_timing(p).map(drop),
    );
}

#[test]
fn sensor_yamls_survive_mutation() {
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path();
    let imu = work.join("seed-imu.yaml");
    write_imu_sensor(
        &imu,
        &ImuSensor {
            comment: "fuzz seed".into(),
            body_from_sensor: Matrix4::identity(),
            rate_hz: 200.0,
            gyroscope_noise_density: 1.7e-4,
            gyroscope_random_walk: 1.9e-5,
            accelerometer_noise_density: 2.0e-3,
            accelerometer_random_walk: 3.0e-3,
            gyroscope_bias_init_sigma: Some(1e-3),
            accelerometer_bias_init_sigma: Some(2e-2),
        },
    )
    .unwrap();
    fuzz(
        "imu sensor.yaml",
        &fs::read(&imu).unwrap(),
        &work.join("imu.yaml"),
        &|p| read_imu_sensor(p).map(drop),
    );
    let depth = work.join("seed-depth.yaml");
    write_depth_sensor(
        &depth,
        &DepthSensor {
            comment: String::new(),
            rate_hz: 10.0,
            noise_std_m: 0.02,
        },
    )
    .unwrap();
    fuzz(
        "depth sensor.yaml",
        &fs::read(&depth).unwrap(),
        &work.join("depth.yaml"),
        &|p| read_depth_sensor(p).map(drop),
    );
    fuzz(
        "odometry sensor.yaml",
        b"sensor_type: odometry\ncomment: fuzz\nv_noise_density: 0.05\nw_noise_density: 0.1\n",
        &work.join("odom.yaml"),
        &|p| read_odometry_sensor(p).map(drop),
    );
    fuzz(
        "range-bearing sensor.yaml",
        b"sensor_type: range_bearing\nrange_noise_std_m: 0.15\nbearing_noise_std_rad: 0.05\n",
        &work.join("rb.yaml"),
        &|p| read_range_bearing_sensor(p).map(drop),
    );
}

#[test]
fn the_mrclam_importer_survives_mutated_dat_files() {
    let tmp = tempfile::tempdir().unwrap();
    // A small copy of the excerpt: each file's first 300 lines.
    let src = tmp.path().join("src");
    fs::create_dir(&src).unwrap();
    for entry in fs::read_dir(excerpt()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "dat") {
            fs::write(src.join(path.file_name().unwrap()), head(&path, 300)).unwrap();
        }
    }
    let out = tmp.path().join("out");
    for file in [
        "Robot2_Measurement.dat",
        "Robot3_Odometry.dat",
        "Barcodes.dat",
    ] {
        let seed = fs::read(src.join(file)).unwrap();
        let dir = src.clone();
        let out = out.clone();
        fuzz(
            &format!("mrclam {file}"),
            &seed,
            &src.join(file),
            &move |_| {
                let _ = fs::remove_dir_all(&out);
                import(&dir, &out, &Options::default()).map(drop)
            },
        );
        fs::write(src.join(file), &seed).unwrap();
    }
}

#[test]
fn scenario_toml_survives_mutation() {
    let tmp = tempfile::tempdir().unwrap();
    let scenarios = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets");
    for name in ["demo.toml", "four-auvs-reuse.toml"] {
        let seed = fs::read(scenarios.join(name)).unwrap();
        fuzz_with(
            &format!("scenario {name}"),
            &seed,
            &tmp.path().join(name),
            false,
            &|p| {
                nekton_scenario::Scenario::load(p)
                    .map(drop)
                    .map_err(|e| e.to_string())
            },
        );
    }
}
