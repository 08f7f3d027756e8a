//! Prediction-guided (ROI) detection end to end: `nekton bench frontend` runs the SEIF over a
//! short tiny and detects each frame both ways; the guided search must keep the full-frame
//! search's recall (issue #5: at least 0.99 of it) while searching most frames in ROIs only.
//! Speed is measured, not asserted (it depends on the machine).

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;
use common::{ok, rendered_short_tiny};

#[test]
fn guided_detection_keeps_the_full_frame_recall_on_tiny() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = rendered_short_tiny(tmp.path(), 4);
    let out = tmp.path().join("b.json");
    ok(&[
        "bench",
        "frontend",
        ds.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    let roi = &j["roi"];
    assert_eq!(roi["frames"], 41, "{roi}");
    // Full frame every 10 frames: at most 5 of 41 by period, and few for poor predictions,
    // so that the recall below is the ROI search's.
    let in_rois = roi["frames_by_search"]["rois"].as_u64().unwrap_or(0);
    assert!(
        in_rois >= 30,
        "only {in_rois} of 41 frames searched in ROIs: {roi}"
    );
    // tiny's fully visible tags are all found at full resolution (tests/bench.rs).
    assert!(roi["full_frame_recall"].as_f64().unwrap() > 0.95, "{roi}");
    let ratio = j["ratios"]["roi_recall_ratio"].as_f64().unwrap();
    assert!(ratio >= 0.99, "roi_recall_ratio = {ratio}: {roi}");
}
