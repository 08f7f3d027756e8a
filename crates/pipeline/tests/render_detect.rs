//! Renderer ↔ labels ↔ detector agreement: on clear water without noise, the AprilTag library
//! finds every labelled tag of at least 40 px side where the labels say, and nothing else. And
//! the overlapped render → encode loop of `generate` writes the same bytes at any thread count.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used, clippy::print_stdout)]

use std::path::Path;

use nalgebra::Vector2;
use nekton_dataset::DatasetDir;
use nekton_frontend::{Detector, DetectorConfig, GrayImage};
use nekton_pipeline::{Quiet, generate};
use nekton_scenario::Scenario;

mod common;
use common::{assert_same_files, repo, snapshot};

/// The text of `datasets/tiny.toml`.
fn tiny_toml() -> String {
    std::fs::read_to_string(repo("datasets/tiny.toml")).unwrap()
}

/// Generates the scenario `text` with images into `out`, on a rayon pool of `threads`.
fn render(text: &str, out: &Path, threads: usize) {
    let s = Scenario::from_toml_str(text).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| generate(&s, out, false, true, &Quiet))
        .unwrap();
}

/// Corner agreement, RMS over every corner of every checked detection, pixels (issue 4).
const CORNER_RMS_PX: f64 = 0.3;
const CORNER_RMS_DISTORTED_PX: f64 = 0.5;
/// No single detection may be further than this from its label (RMS over its corners).
const MAX_CORNER_RMS_PX: f64 = 1.0;
/// Detections with a corner this close to the image edge are not checked against labels.
const EDGE_PX: f64 = 3.0;
/// Labels at least this large must be detected.
const MIN_SIDE_PX: f64 = 40.0;

fn scenario(distortion: &str) -> String {
    tiny_toml().replace("duration_s = 10.0", "duration_s = 3.0")
        .replace("[water]\njerlov = \"IB\"", "[water]\nattenuation_per_m = [0.001, 0.001, 0.001]\nbackscatter_per_m = [0.001, 0.001, 0.001]\nveiling_light = [0.0, 0.0, 0.0]")
        .replace("noise_std = 2.0", "noise_std = 0.0")
        // 2 m altitude: tags of about 48 px side.
        .replace("altitude_m = 2.5", "altitude_m = 2.0")
        .replace("start = [-3.0, -1.0, -5.5, 0.0]", "start = [-3.0, -1.0, -6.0, 0.0]")
        .replace("distortion = [-0.05, 0.01, 0.0005, -0.0003]", &format!("distortion = {distortion}"))
}

fn side(c: &[Vector2<f64>; 4]) -> f64 {
    (0..4)
        .map(|i| (c[i] - c[(i + 1) % 4]).norm())
        .fold(f64::MAX, f64::min)
}

fn check(distortion: &str, tol: f64) {
    let tmp = tempfile::tempdir().unwrap();
    let text = scenario(distortion);
    assert!(
        text.contains("noise_std = 0.0")
            && text.contains("veiling_light")
            && text.contains("altitude_m = 2.0"),
        "scenario edited"
    );
    let ds_path = tmp.path().join("ds");
    render(&text, &ds_path, rayon::current_num_threads());
    let ds = DatasetDir::open(&ds_path).unwrap();
    let labels = ds.read_visible_labels("auv0").unwrap();
    let mut detector = Detector::new(DetectorConfig::default()).unwrap();
    let (mut checked, mut sq, mut n) = (0, 0.0, 0.0);
    for f in ds.read_camera_frames("auv0").unwrap() {
        let img = GrayImage::open(&ds.image_path("auv0", &f.filename).unwrap()).unwrap();
        let dets = detector.detect(&img).unwrap();
        let here: Vec<_> = labels
            .iter()
            .filter(|l| l.timestamp == f.timestamp)
            .collect();
        let rms = |a: &[Vector2<f64>; 4], b: &[Vector2<f64>; 4]| {
            ((0..4).map(|i| (a[i] - b[i]).norm_squared()).sum::<f64>() / 4.0).sqrt()
        };
        for d in &dets {
            // Labels need all four corners inside the image; the detector still finds a tag
            // whose corner lies a pixel beyond the edge (and places it inside). Not a mismatch.
            let (w, h) = (f64::from(img.width()), f64::from(img.height()));
            if d.corners
                .iter()
                .any(|c| c.x < EDGE_PX || c.y < EDGE_PX || c.x > w - EDGE_PX || c.y > h - EDGE_PX)
            {
                continue;
            }
            let best = here
                .iter()
                .filter(|l| l.tag_id.0 == d.id.0)
                .map(|l| rms(&l.corners, &d.corners))
                .fold(f64::MAX, f64::min);
            assert!(
                best < 2.0,
                "t={}: detection of id {} at {:?} where no label is ({best} px); labels here: {:?}",
                f.timestamp.0,
                d.id.0,
                d.corners,
                here.iter()
                    .map(|l| (l.tag_id.0, l.corners[0]))
                    .collect::<Vec<_>>()
            );
        }
        for l in here
            .iter()
            .filter(|l| side(&l.corners) >= MIN_SIDE_PX && l.visible_fraction > 0.999)
        {
            let d = dets
                .iter()
                .filter(|d| d.id.0 == l.tag_id.0)
                .map(|d| rms(&l.corners, &d.corners))
                .fold(f64::MAX, f64::min);
            assert!(
                d <= MAX_CORNER_RMS_PX,
                "t={} landmark {}: corners {d} px from the label",
                f.timestamp.0,
                l.landmark.0
            );
            sq += d * d;
            n += 1.0;
            checked += 1;
        }
    }
    let rms = (sq / n).sqrt();
    println!("distortion {distortion}: {checked} labelled tags detected, corner RMS {rms:.3} px");
    assert!(
        rms <= tol,
        "corner RMS over all detections {rms} px (tolerance {tol})"
    );
    assert!(checked >= 30, "enough tags checked: {checked}");
}

#[test]
fn detector_agrees_with_labels_without_distortion() {
    check("[0.0, 0.0, 0.0, 0.0]", CORNER_RMS_PX);
}

#[test]
fn detector_agrees_with_labels_with_distortion() {
    check("[-0.05, 0.01, 0.0005, -0.0003]", CORNER_RMS_DISTORTED_PX);
}

#[test]
fn rendered_datasets_are_byte_identical_at_one_and_two_threads() {
    let tmp = tempfile::tempdir().unwrap();
    let text = tiny_toml().replace("duration_s = 10.0", "duration_s = 2.0");
    assert!(
        text.contains("duration_s = 2.0"),
        "tiny's duration line changed"
    );
    let generate = |threads: usize| {
        let out = tmp.path().join(format!("ds-{threads}"));
        render(&text, &out, threads);
        snapshot(&out)
    };
    let (one, two) = (generate(1), generate(2));
    let pngs = one
        .keys()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .count();
    // 2 s at 10 Hz.
    assert!(pngs >= 20, "{pngs} images");
    assert_same_files(&one, &two, "between 1 and 2 threads");
}
