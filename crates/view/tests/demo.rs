//! The flagship demo as `make demo` runs it, in process: three AUVs with rendered images, ids
//! reused, packet loss, the real front-end, robust association, geometric merging, a report
//! that opens on the team map, and the recording of it all. Run on `datasets/demo.toml`
//! shortened to 28 s (the robots meet at 20 s; by 28 s the merges have matched what each
//! robot mapped of the others' tags), about a minute in a debug build on 2 cores.

// Test helpers may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

use std::path::Path;

use nekton_pipeline::{Quiet, demo};
use nekton_view::{DEMO_IMAGE_EVERY, demo_recording, inspect};

#[test]
fn demo_merges_a_team_with_the_real_front_end_and_records_it() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = tmp.path().join("demo.toml");
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/demo.toml"),
    )
    .unwrap();
    let short = text.replace("duration_s = 40.0", "duration_s = 28.0");
    assert_ne!(short, text, "demo.toml's duration line changed");
    std::fs::write(&toml, short).unwrap();
    let out = tmp.path().join("demo");
    let e = demo(&out, &toml, &Quiet).unwrap();

    // Measured at 28 s (release build, commit 974c826): 9 merge records, all 49 pairs right;
    // 0 false detections, DA precision 1.0, recall 0.999; map RMSE 3.4 mm, no tag mapped
    // twice (at 24 s one tag still is: auv0 mapped a tag it had imported from auv1 before a
    // merge could match the two).
    assert_eq!(e.runs.len(), 1);
    let (label, m) = &e.runs[0];
    assert_eq!(label, "results");
    assert!(m.merges.merges >= 2, "the robots merge: {:?}", m.merges);
    assert!(
        m.merges.precision.unwrap() >= 0.99,
        "matched landmark pairs: {:?}",
        m.merges
    );
    let da = &m.joint.data_association;
    assert!(da.f1.unwrap() >= 0.95, "{da:?}");
    assert!(da.precision.unwrap() >= 0.99, "{da:?}");
    assert_eq!(da.false_detections, 0, "no false detections");
    let joint = m.joint.ate_known_start.rmse;
    assert!(joint < 0.05, "joint ATE {joint} m");
    assert_eq!(m.map.duplicated_tags, 0, "{:?}", m.map);
    assert_eq!(
        m.config["association"], "jcbb",
        "the demo runs the robust default"
    );
    assert!(
        e.summary.iter().any(|l| l.contains("merges: ")),
        "{:?}",
        e.summary
    );

    let md = std::fs::read_to_string(&e.report_md).unwrap();
    let first_plot = md
        .split("![")
        .nth(1)
        .and_then(|s| s.split("](").nth(1))
        .and_then(|s| s.split(')').next())
        .unwrap_or_else(|| panic!("no plot in report.md"));
    assert!(
        first_plot.starts_with("team_map_"),
        "first plot {first_plot}"
    );
    assert!(e.report_md.with_file_name(first_plot).is_file());

    // The recording `nekton demo` leaves next to it: every robot's frames (28 s at 10 Hz) and
    // every 10th image, the merges; a second demo replaces it.
    let s = demo_recording(&out, &Quiet).unwrap();
    assert_eq!(s.out, out.join("demo.rrd"));
    assert_eq!(DEMO_IMAGE_EVERY, 10);
    let c = inspect(&s.out).unwrap();
    for robot in ["auv0", "auv1", "auv2"] {
        let body = c.entity(&format!("/results/world/{robot}/body")).unwrap();
        assert_eq!(body.rows, 281, "{robot}");
        let images = c
            .entity(&format!("/results/world/{robot}/body/camera/image"))
            .unwrap();
        assert_eq!(images.rows, 29, "{robot}");
    }
    assert!(c.entity("/results/merges").unwrap().rows >= 2);
    assert_eq!(s.merges, m.merges.merges);
    demo_recording(&out, &Quiet).unwrap();
}
