//! The benchmarks run and write the JSON that DESIGN.md fixes. Timings are not asserted (they
//! are measurements, reported in the issue notes); the deterministic quantities behind them
//! (recall, the ROI search's area and pixels) are.

// Test helpers outside #[test] functions may unwrap: a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod common;
use common::{nekton, rendered_short_tiny};

fn bench(args: &[&str]) -> serde_json::Value {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("b.json");
    let mut all = vec!["bench"];
    all.extend_from_slice(args);
    all.extend(["--out", out.to_str().unwrap()]);
    let o = nekton(&all);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap()
}

fn rows_named<'a>(j: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    j["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name)
        .unwrap_or_else(|| panic!("no row {name}"))
}

fn positive(v: &serde_json::Value) -> bool {
    v.as_f64().is_some_and(|x| x.is_finite() && x > 0.0)
}

#[test]
fn bench_seif_writes_the_fixed_ratio_keys() {
    let j = bench(&["seif", "--steps", "2"]);
    assert_eq!(j["bench"], "seif");
    for key in [
        "seif_10000_over_100",
        "eseif_10000_over_100",
        "ekf_1000_over_seif_1000",
    ] {
        assert!(positive(&j["ratios"][key]), "{key}: {}", j["ratios"]);
    }
    let rows = j["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 8);
    assert!(
        rows.iter()
            .all(|r| positive(&r["median_ms"]) && positive(&r["p95_ms"]))
    );
}

#[test]
fn bench_render_writes_the_fixed_ratio_keys() {
    let j = bench(&["render", "datasets/tiny.toml"]);
    assert_eq!(j["bench"], "render");
    assert!(positive(&j["ratios"]["render_over_frontend"]) && positive(&j["ratios"]["fps"]));
    assert!(
        j["machine"]["adapter"]
            .as_str()
            .is_some_and(|a| !a.is_empty())
    );
}

#[test]
fn bench_frontend_writes_its_ratio_and_accuracy_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = rendered_short_tiny(tmp.path(), 2);
    let j = bench(&["frontend", ds.to_str().unwrap()]);
    assert_eq!(j["bench"], "frontend");
    assert!(positive(&j["ratios"]["frontend_over_raw"]));
    // The prediction-guided comparison (its recall is asserted in tests/roi.rs). Its speed-up
    // is a timing, not asserted beyond being a number; what makes it is, deterministically:
    // how much of the image the ROIs cover and how many pixels the guided search reads.
    for key in ["roi_speedup", "roi_recall_ratio"] {
        assert!(positive(&j["ratios"][key]), "{key}: {}", j["ratios"]);
    }
    let roi = &j["roi"];
    let frames = roi["frames"].as_u64().unwrap();
    assert_eq!(frames, 21, "2 s at 10 Hz: {roi}");
    let frame_px = 640 * 480;
    assert_eq!(
        roi["full_frame_pixels_searched"].as_u64(),
        Some(frames * frame_px),
        "the full-frame search reads every pixel of every frame: {roi}"
    );
    let in_full = frames - roi["frames_by_search"]["rois"].as_u64().unwrap_or(0);
    let guided = roi["roi_pixels_searched"].as_u64().unwrap();
    assert!(
        guided >= in_full * frame_px,
        "{in_full} frames searched in full are in the guided count: {roi}"
    );
    // Measured 0.202 (mean over the 18 of 21 frames searched in ROIs only); the planner's own
    // cap is 0.5 of the (decimation-weighted) area, which ROIs grown too wide would still pass.
    const ROI_AREA_FRACTION_MAX: f64 = 0.26;
    let area = roi["mean_roi_area_fraction"].as_f64().unwrap();
    assert!(
        area > 0.0 && area < ROI_AREA_FRACTION_MAX,
        "mean ROI area fraction {area} (bound {ROI_AREA_FRACTION_MAX}): {roi}"
    );
    // Measured 0.316 of the full-frame search's pixels (3 full frames, 18 in ROIs): the
    // saving the speed-up comes from, bounded at measured × 1.3.
    const ROI_PIXELS_FRACTION_MAX: f64 = 0.41;
    let fraction = roi["roi_pixels_searched_fraction"].as_f64().unwrap();
    assert!(
        fraction < ROI_PIXELS_FRACTION_MAX,
        "guided search read {fraction} of the full-frame pixels (bound \
         {ROI_PIXELS_FRACTION_MAX}): {roi}"
    );
    for name in [
        "full_frame_frontend",
        "roi_guided_frontend",
        "roi_prediction",
    ] {
        let row = rows_named(&j, name);
        assert!(
            positive(&row["mean_ms"]) && positive(&row["median_ms"]),
            "{row}"
        );
    }
    let rows = j["rows"].as_array().unwrap();
    let decimate_1 = rows.iter().find(|r| r["name"] == "decimate_1").unwrap();
    // Every fully visible labelled tag of these frames is found at full resolution.
    assert!(
        decimate_1["recall"].as_f64().unwrap() > 0.95,
        "{decimate_1}"
    );
}

/// `bench merge` on two-auvs shortened to 35 s (the robots align at about 25 s), its own loss
/// set to 30% so the three loss levels need three datasets.
#[test]
fn bench_merge_writes_loss_ratios_and_both_methods() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/datasets/two-auvs.toml"
    ))
    .unwrap();
    let edited = text
        .replace("duration_s = 60.0", "duration_s = 35.0")
        .replace("packet_loss = 0.1", "packet_loss = 0.3");
    assert!(edited.contains("duration_s = 35.0") && edited.contains("packet_loss = 0.3"));
    let toml = tmp.path().join("two-short.toml");
    std::fs::write(&toml, edited).unwrap();
    let j = bench(&["merge", toml.to_str().unwrap()]);
    assert_eq!(j["bench"], "merge");
    for key in [
        "map_rmse_30_over_0",
        "map_rmse_60_over_0",
        "id_over_geometric_map_rmse",
    ] {
        assert!(positive(&j["ratios"][key]), "{key}: {}", j["ratios"]);
    }
    for name in [
        "geometric_loss_0",
        "geometric_loss_30",
        "geometric_loss_60",
        "id_loss_30",
    ] {
        let row = rows_named(&j, name);
        assert!(positive(&row["bytes_per_robot_per_s"]), "{row}");
        assert!(positive(&row["map_rmse_m"]), "{row}");
        assert!(row["merges"].as_u64().unwrap() >= 1, "{row}");
    }
    // Both robots meet in range and merge; the latency is from the first delivered packet.
    let row = rows_named(&j, "geometric_loss_0");
    assert!(
        row["latency_median_s"].as_f64().is_some_and(|l| l >= 0.0),
        "{row}"
    );
    assert_eq!(j["rows"].as_array().unwrap().len(), 4);
    for m in ["geometric", "id"] {
        let p = j["merge"][m]["precision"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p), "{m}: {p}");
    }
    // Ids are unique in two-auvs (id_pool = count), so trusting them is no better than checking.
    assert!(
        j["merge"]["geometric"]["precision"].as_f64().unwrap()
            >= j["merge"]["id"]["precision"].as_f64().unwrap() - 1e-12
    );
}

/// `bench pipeline` on tiny with the EKF's budget at 0: SEIF and ESEIF run whole (10
/// landmarks: only the ≤ 100 bin), the EKF stops before its first frame and says so, every
/// ratio is `null` with its reason, and each row's bins are those of its run's timing.csv.
#[test]
fn bench_pipeline_bins_the_timing_rows_and_reports_the_budget_stop() {
    let tmp = tempfile::tempdir().unwrap();
    let keep = tmp.path().join("keep");
    let j = bench(&[
        "pipeline",
        "datasets/tiny.toml",
        "--ekf-budget-s",
        "0",
        "--keep",
        keep.to_str().unwrap(),
    ]);
    assert_eq!(j["bench"], "pipeline");
    assert_eq!(j["rows"].as_array().unwrap().len(), 3);
    for key in [
        "seif_frame_largest_over_100",
        "eseif_frame_largest_over_100",
        "ekf_over_seif_at_1000",
        "realtime_factor_team8",
    ] {
        assert!(j["ratios"][key].is_null(), "{key}: {}", j["ratios"]);
        assert!(
            j["ratio_notes"][key].is_string(),
            "{key}: {}",
            j["ratio_notes"]
        );
    }
    let bins: Vec<(String, u64, u64)> = j["bins"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| {
            let n = |k: &str| b[k].as_u64().unwrap();
            (
                b["bin"].as_str().unwrap().to_owned(),
                n("landmarks_min"),
                n("landmarks_max"),
            )
        })
        .collect();
    assert_eq!(bins.len(), 4);
    for name in ["seif", "eseif", "ekf"] {
        let row = rows_named(&j, name);
        let res = nekton_dataset::ResultsDir::open(keep.join(format!("results-{name}"))).unwrap();
        let timing = res.read_frame_timing("auv0").unwrap();
        assert_eq!(
            row["frames_processed"].as_u64(),
            Some(timing.len() as u64),
            "{row}"
        );
        assert_eq!(row["frames_total"], 101, "{row}");
        for (b, (bin, lo, hi)) in row["bins"].as_array().unwrap().iter().zip(&bins) {
            assert_eq!(b["bin"], bin.as_str());
            let mut ms: Vec<f64> = timing
                .iter()
                .filter(|r| (*lo..=*hi).contains(&r.landmarks))
                .map(|r| r.association_ms + r.backend_ms)
                .collect();
            assert_eq!(
                b["frames"].as_u64(),
                Some(ms.len() as u64),
                "{name} {bin}: {b}"
            );
            ms.sort_by(f64::total_cmp);
            let median = (!ms.is_empty()).then(|| ms[(ms.len() - 1) / 2 + (ms.len() - 1) % 2]);
            assert_eq!(b["median_ms"].as_f64(), median, "{name} {bin}: {b}");
        }
        if cfg!(target_os = "linux") {
            assert!(positive(&row["peak_rss_bytes"]), "{row}");
        }
        // The bands of a hundred landmarks hold every frame once.
        let banded: u64 = row["by_hundred_landmarks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b["frames"].as_u64().unwrap())
            .sum();
        assert_eq!(banded, timing.len() as u64, "{row}");
    }
    for name in ["seif", "eseif"] {
        let row = rows_named(&j, name);
        assert_eq!(row["stopped_by_budget"], false, "{row}");
        assert_eq!(row["frames_processed"], 101, "{row}");
        assert_eq!(row["bins"][0]["frames"], 101, "all ≤ 100 landmarks: {row}");
        assert!(
            positive(&row["median_ms"]) && positive(&row["realtime_factor"]),
            "{row}"
        );
        assert!(
            (row["mission_s_processed"].as_f64().unwrap() - 10.0).abs() < 1e-9,
            "{row}"
        );
        assert!(row["landmarks_end"].as_u64().unwrap() >= 5, "{row}");
        for key in ["slots", "slots_s", "slot_median_ms", "slot_p95_ms"] {
            assert!(row[key].is_null(), "one robot has no link slots: {row}");
        }
    }
    let ekf = rows_named(&j, "ekf");
    assert_eq!(ekf["stopped_by_budget"], true, "{ekf}");
    assert_eq!(ekf["time_budget_s"], 0.0, "{ekf}");
    assert_eq!(ekf["frames_processed"], 0, "{ekf}");
    assert!(ekf["median_ms"].is_null(), "no frame, no time: {ekf}");
}

/// `bench pipeline` on a team (two-auvs, the EKF's budget at 0): each filter row reports its
/// run's link slots as timing.json's `merge` stage has them (how many, their total and their
/// median and p95 time).
#[test]
fn bench_pipeline_reports_a_teams_link_slots() {
    let tmp = tempfile::tempdir().unwrap();
    let keep = tmp.path().join("keep");
    let j = bench(&[
        "pipeline",
        "datasets/two-auvs.toml",
        "--ekf-budget-s",
        "0",
        "--keep",
        keep.to_str().unwrap(),
    ]);
    for name in ["seif", "eseif"] {
        let row = rows_named(&j, name);
        let res = nekton_dataset::ResultsDir::open(keep.join(format!("results-{name}"))).unwrap();
        let merge = res.read_timing().unwrap().stages["merge"].clone();
        assert!(merge.frames > 0, "{name}: {merge:?}");
        assert_eq!(row["slots"].as_u64(), Some(merge.frames), "{row}");
        assert_eq!(row["slots_s"].as_f64(), Some(merge.total_s), "{row}");
        assert_eq!(row["slot_median_ms"].as_f64(), Some(merge.per_frame_ms.p50));
        assert_eq!(row["slot_p95_ms"].as_f64(), Some(merge.per_frame_ms.p95));
        assert!(positive(&row["slots_s"]), "{row}");
    }
}

#[test]
fn bench_pipeline_bad_input_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("b.json");
    let out = out.to_str().unwrap();
    let existing = tmp.path().to_str().unwrap();
    for args in [
        vec!["--ekf-budget-s", "nan"],
        vec!["--budget-s=-3"],
        vec!["--keep", existing],
    ] {
        let mut all = vec!["bench", "pipeline", "datasets/tiny.toml", "--out", out];
        all.extend(args.iter().copied());
        let o = nekton(&all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.lines().count() == 1 && err.starts_with("error: "),
            "{err}"
        );
    }
}

#[test]
fn bench_recorded_compares_every_mode_on_the_mrclam_excerpt() {
    let tmp = tempfile::tempdir().unwrap();
    let ds = tmp.path().join("mrclam6");
    common::ok(&[
        "import",
        "mrclam",
        "tests/data/mrclam6-120s",
        "--out",
        ds.to_str().unwrap(),
    ]);
    let j = bench(&["recorded", ds.to_str().unwrap()]);
    assert_eq!(j["bench"], "recorded");
    assert_eq!(j["robots"], 5);
    assert_eq!(j["rows"].as_array().unwrap().len(), 7);
    for name in [
        "dead_reckoning",
        "alone_seif",
        "decentral_seif",
        "decentral_eseif",
        "decentral_ekf",
        "central",
        "central_robot_readings",
    ] {
        let row = rows_named(&j, name);
        assert!(
            positive(&row["wall_s"]) && positive(&row["realtime_factor"]),
            "{row}"
        );
        assert!(positive(&row["robot_ate_mean_m"]), "{row}");
    }
    assert_eq!(rows_named(&j, "decentral_seif")["merge_precision"], 1.0);
    // The accuracy ratios are deterministic (the excerpt, measured: 1.52, 0.57, 0.68); the
    // real-time factor is a measurement, only required to be there.
    let r = &j["ratios"];
    assert!(
        r["decentral_over_central_joint_ate"].as_f64().unwrap() < 2.0,
        "{r}"
    );
    assert!(
        r["central_over_dead_reckoning_joint_ate"].as_f64().unwrap() < 0.7,
        "{r}"
    );
    assert!(
        r["robot_readings_over_central_joint_ate"].as_f64().unwrap() < 0.8,
        "{r}"
    );
    assert!(positive(&r["slowest_realtime_factor"]), "{r}");
    // An image dataset is refused.
    let o = nekton(&["bench", "recorded", "datasets", "--out", "x.json"]);
    assert!(!o.status.success());
}
