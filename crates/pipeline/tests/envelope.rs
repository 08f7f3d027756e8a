//! `nekton envelope` on a small grid: recall falls with altitude, the outputs are complete and
//! a bad grid is refused naming its key.

use nekton_pipeline::Quiet;
use nekton_pipeline::envelope::{Envelope, Grid, envelope, goal_altitude};
use nekton_scenario::{Jerlov, Scenario};

fn tiny() -> Scenario {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../datasets/tiny.toml");
    Scenario::load(std::path::Path::new(path)).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn recall_falls_monotonically_with_altitude_and_the_outputs_are_complete() {
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("env");
    let grid = Grid {
        altitude_m: vec![1.5, 3.5, 7.0],
        tag_size_m: vec![0.1],
        jerlov: vec![Jerlov::IB],
        frames: 3,
        ..Grid::default()
    };
    let summary =
        envelope(&tiny(), &grid, &out, false, false, &Quiet).unwrap_or_else(|e| panic!("{e}"));
    let text = std::fs::read_to_string(out.join("envelope.json")).unwrap_or_else(|e| panic!("{e}"));
    let read: Envelope = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(read, summary.envelope);
    let recall: Vec<f64> = read
        .cells
        .iter()
        .map(|c| {
            c.score
                .recall
                .unwrap_or_else(|| panic!("no whole tags at {}", c.cell.altitude_m))
        })
        .collect();
    assert!(recall[0] >= 0.95, "{recall:?}");
    assert!(
        recall.windows(2).all(|w| w[1] <= w[0]),
        "not monotone: {recall:?}"
    );
    // A 0.1 m tag 7 m down is about 5 px wide: its 8 cells cannot be decoded.
    assert!(recall[2] < 0.5, "{recall:?}");
    for c in &read.cells {
        assert_eq!(c.score.false_detections, 0, "{c:?}");
        assert_eq!(c.score.frames, 3);
    }
    // Pixels on the tag fall with the square of the altitude.
    let px: Vec<f64> = read
        .cells
        .iter()
        .filter_map(|c| c.score.tag_pixels)
        .collect();
    let ratio = px[0] / px[1];
    assert!(
        (ratio / (3.5f64 / 1.5).powi(2) - 1.0).abs() < 0.15,
        "{px:?}"
    );
    assert_eq!(summary.plots.len(), 1);
    assert!(
        summary.plots.iter().all(|p| p.is_file()),
        "{:?}",
        summary.plots
    );
    // No cell datasets and no staging directory left behind.
    assert!(!out.join("cells").exists());
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap_or_else(|e| panic!("{e}"))
        .filter_map(Result::ok)
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, vec![std::ffi::OsString::from("env")]);
    // An existing output is refused without --force.
    let again = envelope(&tiny(), &grid, &out, false, false, &Quiet).expect_err("exists");
    assert!(again.to_string().contains("exists"), "{again}");
}

#[test]
fn the_goal_altitude_interpolates_the_crossing() {
    let near = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-12);
    assert!(near(goal_altitude(&[(1.0, 1.0), (2.0, 0.9)]), 1.5));
    assert!(near(goal_altitude(&[(2.0, 0.9), (1.0, 1.0)]), 1.5));
    assert_eq!(goal_altitude(&[(1.0, 1.0), (2.0, 0.97)]), Some(2.0));
    assert_eq!(goal_altitude(&[(1.0, 0.5), (2.0, 0.2)]), None);
}

#[test]
fn a_bad_grid_is_refused_naming_its_key_or_file() {
    let empty = Grid {
        altitude_m: vec![],
        ..Grid::default()
    };
    assert!(empty.validate().unwrap_err().contains("altitude_m"));
    let low = Grid {
        altitude_m: vec![0.1],
        ..Grid::default()
    };
    assert!(low.validate().unwrap_err().contains("altitude_m"));
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    let file = dir.path().join("grid.toml");
    std::fs::write(&file, "altitudes = [1.0]\n").unwrap_or_else(|e| panic!("{e}"));
    let err = Grid::load(&file).expect_err("unknown key").to_string();
    assert!(
        err.contains("grid.toml") && err.contains("altitudes"),
        "{err}"
    );
    // A grid whose altitude the scenario's seabed cannot hold: refused before rendering.
    let deep = Grid {
        altitude_m: vec![9.0],
        tag_size_m: vec![0.25],
        jerlov: vec![Jerlov::IB],
        frames: 1,
        ..Grid::default()
    };
    let err = envelope(
        &tiny(),
        &deep,
        &dir.path().join("env"),
        false,
        false,
        &Quiet,
    )
    .expect_err("too high")
    .to_string();
    assert!(err.contains("altitude"), "{err}");
    assert!(!dir.path().join("env").exists());
}
