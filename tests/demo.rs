//! `nekton demo`, the flagship: three AUVs with rendered images, ids reused, packet loss,
//! the real front-end, robust association, geometric merging, a report that opens on the team
//! map. Run on `datasets/demo.toml` shortened to 28 s (the robots meet at 20 s; by 28 s the
//! merges have matched what each robot mapped of the others' tags), about a minute in a debug
//! build on 2 cores.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;
use common::ok;

/// The number after `key` in the printed summary.
fn after(printed: &str, key: &str) -> f64 {
    printed
        .split(key)
        .nth(1)
        .and_then(|s| s.split([' ', ',', ')', ';']).next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no number after {key:?} in:\n{printed}"))
}

#[test]
fn demo_merges_a_team_with_the_real_front_end_and_opens_on_the_team_map() {
    let tmp = tempfile::tempdir().unwrap();
    let toml = tmp.path().join("demo.toml");
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/demo.toml"))
        .unwrap();
    let short = text.replace("duration_s = 40.0", "duration_s = 28.0");
    assert_ne!(short, text, "demo.toml's duration line changed");
    std::fs::write(&toml, short).unwrap();
    let out = tmp.path().join("demo");
    let printed = ok(&[
        "demo",
        "--scenario",
        toml.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    // Measured at 28 s (release build, commit 974c826): 9 merge records, all 49 pairs right;
    // 0 false detections, DA precision 1.0, recall 0.999; map RMSE 3.4 mm, no tag mapped
    // twice (at 24 s one tag still is: auv0 mapped a tag it had imported from auv1 before a
    // merge could match the two).
    assert!(
        after(&printed, "merges: ") >= 2.0,
        "the robots merge:\n{printed}"
    );
    assert!(
        after(&printed, "matched landmark pairs, precision ") >= 0.99,
        "{printed}"
    );
    assert!(
        after(&printed, "data association: F1 ") >= 0.95,
        "{printed}"
    );
    assert!(after(&printed, "(precision ") >= 0.99, "{printed}");
    assert_eq!(after(&printed, "detections, "), 0.0, "no false detections");
    let joint = after(&printed, "joint ATE (all robots, one SE(3) fit): ");
    assert!(joint < 0.05, "joint ATE {joint} m");

    let report = out.join("report");
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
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
    assert!(report.join(first_plot).is_file());
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("metrics.json")).unwrap())
            .unwrap();
    let run = &metrics["runs"]["results"];
    assert_eq!(run["map"]["duplicated_tags"], 0, "{}", run["map"]);
    assert_eq!(
        run["config"]["association"], "jcbb",
        "the demo runs the robust default"
    );

    // Built with rerun (as `make demo` builds it), the demo also leaves a recording: every
    // robot's frames (28 s at 10 Hz) and every 10th image.
    #[cfg(feature = "rerun")]
    {
        let rrd = out.join("demo.rrd");
        assert!(printed.contains(&format!("open it with: rerun {}", rrd.display())));
        let c = nekton_view::inspect(&rrd).unwrap();
        for robot in ["auv0", "auv1", "auv2"] {
            let body = c.entity(&format!("/results/world/{robot}/body")).unwrap();
            assert_eq!(body.rows, 281, "{robot}");
            let images = c
                .entity(&format!("/results/world/{robot}/body/camera/image"))
                .unwrap();
            assert_eq!(images.rows, 29, "{robot}");
        }
        assert!(c.entity("/results/merges").unwrap().rows >= 2);
    }
}
