//! Dataset generation without images, in process: byte-identical datasets at any thread
//! count, a dataset that reads back as the scenario says, and bad scenarios as bad input with
//! nothing written. (`--force` and the exit codes are the CLI's: tests/cli.rs.)

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use nekton_dataset::DatasetDir;
use nekton_pipeline::{Error, GenerateSummary, Quiet, generate, load_scenario};
use nekton_scenario::Scenario;

mod common;
use common::{assert_same_files, repo, snapshot};

/// `generate` on a rayon pool of `threads` threads.
fn generate_on(threads: usize, s: &Scenario, out: &Path) -> GenerateSummary {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| generate(s, out, false, false, &Quiet))
        .unwrap()
}

#[test]
fn same_scenario_gives_byte_identical_datasets_at_any_thread_count() {
    let tmp = tempfile::tempdir().unwrap();
    let s = load_scenario(&repo("datasets/two-auvs.toml")).unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let summary = generate_on(1, &s, &a);
    assert_eq!(generate_on(2, &s, &b), summary);
    let (sa, sb) = (snapshot(&a), snapshot(&b));
    assert_same_files(&sa, &sb, "between 1 and 2 threads");
    assert!(sa.len() >= 20, "all files written: {:?}", sa.keys());
    assert_eq!((summary.robots, summary.tags), (2, 200));
    let text = summary.to_string();
    assert!(
        text.starts_with("2 robots, ") && text.contains("200 tags"),
        "{text}"
    );
}

#[test]
fn generated_dataset_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("tiny");
    let original = load_scenario(&repo("datasets/tiny.toml")).unwrap();
    let summary = generate(&original, &out, false, false, &Quiet).unwrap();
    assert_eq!((summary.robots, summary.frames), (1, 101));
    assert_eq!(summary.links_total, 0, "one robot: no links");
    // tiny has one robot: the summary says "1 robot", not "1 robots".
    assert!(
        summary.to_string().starts_with("1 robot, 101 frames, "),
        "{summary}"
    );
    let ds = DatasetDir::open(&out).unwrap();
    assert_eq!(ds.robots(), ["auv0"]);
    let imu = ds.read_imu("auv0").unwrap();
    assert_eq!(imu.len(), 2001, "10 s at 200 Hz, both ends");
    let frames = ds.read_camera_frames("auv0").unwrap();
    assert_eq!(frames.len(), 101);
    assert_eq!(ds.read_groundtruth_tum("auv0").unwrap().len(), 101);
    assert_eq!(ds.read_groundtruth("auv0").unwrap().len(), 2001);
    assert_eq!(ds.read_depth("auv0").unwrap().len(), 101);
    let labels = ds.read_visible_labels("auv0").unwrap();
    assert!(
        labels.len() > 100,
        "tiny sees tags: {} labels",
        labels.len()
    );
    let per_frame = summary.mean_tags_per_frame;
    #[allow(clippy::cast_precision_loss)] // counts of a few hundred
    let mean = labels.len() as f64 / 101.0;
    assert!((per_frame - mean).abs() < 1e-9, "{per_frame} vs {mean}");
    assert_eq!(ds.read_landmarks().unwrap().len(), 60);
    assert_eq!(summary.tags, 60);
    assert!(ds.read_links().unwrap().is_empty(), "one robot: no links");
    let cam = ds.read_camera_sensor("auv0").unwrap();
    assert_eq!(cam.resolution, [640, 480]);
    assert_eq!(
        cam.intrinsics[2], 320.0,
        "cx is the image centre (pixel centres at +0.5)"
    );
    // The written scenario is the resolved one and parses back to the same scenario.
    let written = Scenario::from_toml_str(&ds.read_scenario_toml().unwrap()).unwrap();
    assert_eq!(written, original);
}

#[test]
fn bad_scenarios_are_bad_input_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("x");
    let wide = load_scenario(&repo("tests/data/bad-scenarios/hfov-range.toml"));
    // The scenario's own checks run when it loads, naming the field.
    let e = wide.unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    assert!(e.message().contains("camera.hfov_deg = 190"), "{e}");

    // A robot inside the seabed's relief: the scenario's check against the relief's top
    // (the simulator's own heightfield check is a unit test of crates/sim).
    let tiny = std::fs::read_to_string(repo("datasets/tiny.toml")).unwrap();
    let sunk = tiny.replace(
        "start = [-3.0, -1.0, -5.5, 0.0]",
        "start = [-3.0, -1.0, -7.85, 0.0]",
    );
    assert_ne!(sunk, tiny, "tiny's start line changed");
    let toml = tmp.path().join("sunk.toml");
    std::fs::write(&toml, sunk).unwrap();
    let e = load_scenario(&toml).unwrap_err();
    assert!(
        matches!(&e, Error::BadInput(m) if m.contains("robot[0].start z = -7.85: at or below the seabed")),
        "{e}"
    );
    std::fs::remove_file(&toml).unwrap();
    assert!(!out.exists(), "nothing written on failure");
    let left: Vec<_> = std::fs::read_dir(tmp.path()).unwrap().collect();
    assert!(left.is_empty(), "no staging directory left: {left:?}");

    // An existing output is refused before anything is simulated; `force` replaces it.
    let s = load_scenario(&repo("datasets/tiny.toml")).unwrap();
    generate(&s, &out, false, false, &Quiet).unwrap();
    let e = generate(&s, &out, false, false, &Quiet).unwrap_err();
    assert!(e.is_bad_input() && e.message().contains("--force"), "{e}");
    generate(&s, &out, true, false, &Quiet).unwrap();
    let left: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(left, ["x"], "no staging directory left next to it");
}
