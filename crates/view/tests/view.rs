//! Recordings of real runs, read back with rerun's decoder: the entities, frame and scalar
//! counts, the re-projection of the map onto the detections, side-by-side runs, a run with no
//! detections, and bad input (one-line error, nothing left behind).

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::fs;
use std::path::{Path, PathBuf};

use nekton_pipeline::{FrontendKind, ModeKind, Quiet, RunOptions, generate, load_scenario, run};
use nekton_view::{RecordingContents, ViewOptions, inspect, view};

/// tiny's camera frames (10 s at 10 Hz, both ends).
const TINY_FRAMES: usize = 101;

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel)
}

fn generate_into(scenario: &str, dir: &Path, images: bool) -> PathBuf {
    let ds = dir.join("ds");
    let s = load_scenario(&repo(scenario)).unwrap();
    generate(&s, &ds, false, images, &Quiet).unwrap();
    ds
}

fn labels_run(ds: &Path, out: &Path, mode: ModeKind) {
    let options = RunOptions {
        frontend: FrontendKind::Labels,
        mode,
        ..RunOptions::default()
    };
    run(ds, out, &options, false, &Quiet).unwrap();
}

fn rows(c: &RecordingContents, path: &str) -> usize {
    c.entity(path)
        .unwrap_or_else(|| panic!("no entity {path} in {:?}", c.entities.keys()))
        .rows
}

fn static_rows(c: &RecordingContents, path: &str) -> usize {
    c.entity(path)
        .unwrap_or_else(|| panic!("no entity {path} in {:?}", c.entities.keys()))
        .static_rows
}

/// Copies the directory `from` (files and subdirectories) to `to`.
fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            fs::copy(e.path(), target).unwrap();
        }
    }
}

fn csv_rows(path: &Path) -> usize {
    fs::read_to_string(path)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#'))
        .count()
}

/// tiny with images through the AprilTag front-end (the product's path), every 10th image:
/// every frame's pose, truth, detections and NEES are in, 11 images, the map and its
/// ellipsoids, the associator's predictions land on the detections they were matched to, and
/// the same RESULTS without `predictions.csv` fall back to the final map re-projected.
#[test]
fn tiny_with_images_records_every_frame_and_the_predictions_explain_the_detections() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate_into("datasets/tiny.toml", tmp.path(), true);
    let res = tmp.path().join("seif");
    let with_predictions = RunOptions {
        predictions: true,
        ..RunOptions::default()
    };
    run(&ds, &res, &with_predictions, false, &Quiet).unwrap();
    let rrd = tmp.path().join("tiny.rrd");
    let options = ViewOptions {
        image_every: 10,
        force: false,
    };
    let summary = view(&ds, std::slice::from_ref(&res), &rrd, &options, &Quiet).unwrap();
    assert!(rrd.is_file());
    assert_eq!(summary.runs, ["seif"]);
    assert!(summary.reprojected.is_empty(), "{summary:?}");
    assert_eq!(summary.frames, TINY_FRAMES);
    assert_eq!(summary.images, TINY_FRAMES.div_ceil(10));
    assert_eq!(
        summary.detections,
        csv_rows(&res.join("auv0/detections.csv"))
    );
    assert!(summary.detections > 100, "{summary:?}");
    assert_eq!(
        summary.predictions,
        csv_rows(&res.join("auv0/predictions.csv")),
        "every prediction drawn"
    );
    assert!(
        summary.predictions * 10 > summary.detections * 8,
        "{summary:?}"
    );
    // A match's detected corners against the associator's prediction (before the frame's
    // update): the corner noise is about a pixel, the prior pose's spread a few more; a wrong
    // frame, key or corner order is tens of pixels off.
    let [median, p95] = summary.corner_error_px.unwrap();
    assert!(
        median < 2.0 && p95 < 6.0,
        "corner error {median} / {p95} px"
    );

    // The same results without predictions.csv: the final map re-projected, named as such.
    let old = tmp.path().join("reprojected");
    copy_dir(&res, &old);
    fs::remove_file(old.join("auv0/predictions.csv")).unwrap();
    let old_rrd = tmp.path().join("old.rrd");
    let s = view(&ds, std::slice::from_ref(&old), &old_rrd, &options, &Quiet).unwrap();
    assert_eq!(s.reprojected, ["reprojected"]);
    assert!(s.predictions * 10 > s.detections * 9, "{s:?}");
    let [median, p95] = s.corner_error_px.unwrap();
    assert!(
        median < 2.0 && p95 < 6.0,
        "re-projected corner error {median} / {p95} px"
    );
    let old_c = inspect(&old_rrd).unwrap();
    assert_eq!(
        rows(&old_c, "/reprojected/world/auv0/body/camera/image/gates"),
        TINY_FRAMES
    );

    let c = inspect(&rrd).unwrap();
    assert_eq!(summary.entities, c.entities.len());
    assert!(
        c.timelines.contains(nekton_view::TIMELINE),
        "{:?}",
        c.timelines
    );
    let cam = "/seif/world/auv0/body/camera";
    assert_eq!(rows(&c, "/seif/world/auv0/body"), TINY_FRAMES);
    assert_eq!(rows(&c, "/seif/world/auv0/truth/position"), TINY_FRAMES);
    assert_eq!(rows(&c, &format!("{cam}/image")), TINY_FRAMES.div_ceil(10));
    for layer in ["detections", "rejects", "predicted", "gates"] {
        assert_eq!(
            rows(&c, &format!("{cam}/image/{layer}")),
            TINY_FRAMES,
            "{layer}"
        );
    }
    assert_eq!(rows(&c, "/seif/auv0/pose_nees"), TINY_FRAMES);
    assert!(
        c.entity("/seif/auv0/pose_nees")
            .unwrap()
            .archetypes
            .contains("Scalars")
    );
    assert!(
        c.entity(&format!("{cam}/image"))
            .unwrap()
            .archetypes
            .contains("EncodedImage")
    );
    assert!(c.entity(cam).unwrap().archetypes.contains("Pinhole"));
    for entity in [
        "/seif/world",
        "/seif/world/tags",
        "/seif/world/map",
        "/seif/world/map/ellipsoids",
        "/seif/world/auv0/estimate",
        "/seif/world/auv0/truth",
    ] {
        assert!(static_rows(&c, entity) >= 1, "{entity}");
    }
    assert!(
        c.entity("/seif/world/map/ellipsoids")
            .unwrap()
            .archetypes
            .contains("Ellipsoids3D")
    );
    // One robot: nothing to merge or send.
    assert!(c.entity("/seif/merges").is_none());
    assert!(c.entity("/seif/auv0/bytes_sent").is_none());
}

/// two-auvs' labels, decentral and alone side by side: each run under its own name, the
/// merges as text and arrows, the bytes as series, one NEES value per frame per robot.
#[test]
fn two_runs_side_by_side_with_merges_and_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate_into("datasets/two-auvs.toml", tmp.path(), false);
    let team = tmp.path().join("team");
    let alone = tmp.path().join("alone");
    labels_run(&ds, &team, ModeKind::Decentral);
    labels_run(&ds, &alone, ModeKind::Alone);
    let rrd = tmp.path().join("two.rrd");
    let summary = view(
        &ds,
        &[team.clone(), alone],
        &rrd,
        &ViewOptions::default(),
        &Quiet,
    )
    .unwrap();
    assert_eq!(summary.runs, ["team", "alone"]);
    assert_eq!(summary.images, 0, "a dataset without images");
    let merges = csv_rows(&team.join("merges.jsonl"));
    assert!(merges >= 1);
    assert_eq!(summary.merges, merges);
    let c = inspect(&rrd).unwrap();
    assert_eq!(rows(&c, "/team/merges"), merges);
    assert_eq!(rows(&c, "/team/world/merge"), merges);
    assert_eq!(rows(&c, "/team/world/map/fused"), merges);
    assert!(c.entity("/alone/merges").is_none());
    let comm = fs::read_to_string(team.join("comm.jsonl")).unwrap();
    for robot in ["auv0", "auv1"] {
        let frames = csv_rows(&team.join(robot).join("trajectory.tum"));
        assert_eq!(rows(&c, &format!("/team/{robot}/pose_nees")), frames);
        assert_eq!(rows(&c, &format!("/alone/world/{robot}/body")), frames);
        let sent = comm
            .lines()
            .filter(|l| l.contains(&format!("\"from\":\"{robot}\"")))
            .count();
        assert!(sent > 0);
        assert_eq!(rows(&c, &format!("/team/{robot}/bytes_sent")), sent);
        assert!(
            c.entity(&format!("/team/world/{robot}/body/camera/image"))
                .is_none()
        );
    }
}

/// RESULTS whose robot detected nothing (its detections, associations and map emptied) still
/// give a complete recording: poses and truth at every frame, empty detection layers.
#[test]
fn a_run_with_no_detections_still_writes_a_valid_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate_into("datasets/tiny.toml", tmp.path(), false);
    let res = tmp.path().join("blind");
    labels_run(&ds, &res, ModeKind::Decentral);
    for (file, header) in [
        ("auv0/detections.csv", 0),
        ("auv0/associations.csv", 0),
        ("map/landmarks.csv", 0),
    ] {
        let path = res.join(file);
        let text = fs::read_to_string(&path).unwrap();
        let first = text.lines().nth(header).unwrap();
        fs::write(&path, format!("{first}\n")).unwrap();
    }
    let rrd = tmp.path().join("blind.rrd");
    let summary = view(&ds, &[res], &rrd, &ViewOptions::default(), &Quiet).unwrap();
    assert_eq!((summary.detections, summary.predictions), (0, 0));
    assert_eq!(summary.corner_error_px, None);
    let c = inspect(&rrd).unwrap();
    assert_eq!(rows(&c, "/blind/world/auv0/body"), TINY_FRAMES);
    assert_eq!(
        rows(&c, "/blind/world/auv0/body/camera/image/detections"),
        TINY_FRAMES
    );
    assert_eq!(rows(&c, "/blind/auv0/pose_nees"), TINY_FRAMES);
}

/// A broken RESULTS/ (a malformed trajectory row, then no manifest) is bad input with one
/// line naming the file, and neither the recording nor its temporary file is left; an
/// existing recording is refused without `force`; a file that is not a recording does not
/// inspect.
#[test]
fn bad_results_are_one_line_errors_and_leave_nothing_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = generate_into("datasets/tiny.toml", tmp.path(), false);
    let res = tmp.path().join("res");
    labels_run(&ds, &res, ModeKind::Decentral);
    let out_dir = tmp.path().join("out");
    fs::create_dir(&out_dir).unwrap();
    let rrd = out_dir.join("run.rrd");

    let tum = res.join("auv0/trajectory.tum");
    let good = fs::read_to_string(&tum).unwrap();
    // The first row after the header comment, its x made unparseable.
    let broken: Vec<String> = good
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 1 {
                l.replacen(' ', " x", 1)
            } else {
                l.to_owned()
            }
        })
        .collect();
    fs::write(&tum, broken.join("\n") + "\n").unwrap();
    let e = view(
        &ds,
        std::slice::from_ref(&res),
        &rrd,
        &ViewOptions::default(),
        &Quiet,
    )
    .unwrap_err();
    assert!(e.is_bad_input(), "{e:?}");
    assert!(e.message().contains("trajectory.tum"), "{e}");
    assert!(!e.message().contains('\n'), "{e}");
    assert_eq!(
        fs::read_dir(&out_dir).unwrap().count(),
        0,
        "something left behind"
    );
    fs::write(&tum, &good).unwrap();

    fs::remove_file(res.join("manifest.json")).unwrap();
    let e = view(
        &ds,
        std::slice::from_ref(&res),
        &rrd,
        &ViewOptions::default(),
        &Quiet,
    )
    .unwrap_err();
    assert!(
        e.is_bad_input() && e.message().contains("manifest.json"),
        "{e}"
    );
    assert_eq!(
        fs::read_dir(&out_dir).unwrap().count(),
        0,
        "something left behind"
    );

    fs::write(&rrd, b"not a recording").unwrap();
    let e = inspect(&rrd).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    let e = view(&ds, &[res], &rrd, &ViewOptions::default(), &Quiet).unwrap_err();
    assert!(e.is_bad_input() && e.message().contains("--force"), "{e}");
    assert_eq!(fs::read(&rrd).unwrap(), b"not a recording");
}
