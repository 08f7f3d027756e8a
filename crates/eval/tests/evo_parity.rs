//! Parity with evo 1.38.1 on evo's own test data (`tests/data/external/evo-reference`, see its
//! README_DATA.md for the commands and the expected values copied below).

use std::path::PathBuf;

use nekton_eval::{
    Alignment, AssociateOptions, Association, Delta, ErrorStats, RpeOptions, associate, ate, io,
    rpe,
};

/// The reference table rounds to 6 decimals, so a faithful port is within 5e-7 m of every
/// entry (numpy and nalgebra differ by ~1e-15 here); 1e-6 m allows that rounding and nothing
/// more. The looser 1e-4 m first proposed let a real difference through: evo 1.36's RPE pair
/// selection in metres (first pair not at pose 0) gives rmse 0.022612 / mean 0.021930 against
/// 0.022563 / 0.021965, off by under 5e-5 m.
const EVO_TOL_M: f64 = 1e-6;

fn data_dir() -> PathBuf {
    let dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/external/evo-reference"
    ));
    assert!(
        dir.join("README_DATA.md").is_file(),
        "evo reference data missing at {} (vendored in tests/data/external)",
        dir.display()
    );
    dir
}

fn fr1_xyz() -> Association {
    let dir = data_dir();
    let reference =
        io::read_tum(dir.join("freiburg1_xyz-groundtruth.txt")).unwrap_or_else(|e| panic!("{e}"));
    let estimate =
        io::read_tum(dir.join("freiburg1_xyz-rgbdslam.txt")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((reference.len(), estimate.len()), (3000, 788));
    associate(&reference, &estimate, &AssociateOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

fn v102() -> Association {
    let dir = data_dir();
    let reference =
        io::read_euroc_csv(dir.join("V102_groundtruth.csv")).unwrap_or_else(|e| panic!("{e}"));
    let estimate = io::read_tum(dir.join("V102.txt")).unwrap_or_else(|e| panic!("{e}"));
    associate(&reference, &estimate, &AssociateOptions::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// Asserts `(name, got, expected)` triples, reporting all of them on failure.
fn check(what: &str, rows: &[(&str, f64, f64)]) {
    let report: Vec<String> = rows
        .iter()
        .map(|(name, got, want)| format!("{what} {name}: got {got:.6}, evo {want:.6}"))
        .collect();
    for ((_, got, want), line) in rows.iter().zip(&report) {
        assert!(
            (got - want).abs() <= EVO_TOL_M,
            "{line}\n{}",
            report.join("\n")
        );
    }
}

fn full(stats: &ErrorStats, expected: [f64; 6]) -> Vec<(&'static str, f64, f64)> {
    let [rmse, mean, median, max, min, std] = expected;
    vec![
        ("rmse", stats.rmse, rmse),
        ("mean", stats.mean, mean),
        ("median", stats.median, median),
        ("max", stats.max, max),
        ("min", stats.min, min),
        ("std", stats.std, std),
    ]
}

#[test]
fn fr1_xyz_association_matches_evo() {
    let pairs = fr1_xyz();
    assert_eq!(
        pairs.len(),
        785,
        "evo: found 785 of 788 possible matching timestamps"
    );
    assert_eq!(pairs.max_pairs, 788);
}

#[test]
fn fr1_xyz_ape_unaligned() {
    let pairs = fr1_xyz();
    let r = ate(&pairs.reference, &pairs.estimate, Alignment::None).unwrap();
    assert_eq!(r.stats.count, 785);
    check(
        "APE none",
        &[
            ("rmse", r.stats.rmse, 0.020079),
            ("mean", r.stats.mean, 0.018063),
        ],
    );
}

#[test]
fn fr1_xyz_ape_se3() {
    let pairs = fr1_xyz();
    let r = ate(&pairs.reference, &pairs.estimate, Alignment::Se3).unwrap();
    assert_eq!(r.stats.count, 785);
    check(
        "APE -a",
        &full(
            &r.stats,
            [0.013470, 0.012024, 0.011183, 0.034760, 0.000955, 0.006071],
        ),
    );
}

#[test]
fn fr1_xyz_ape_sim3() {
    let pairs = fr1_xyz();
    let r = ate(&pairs.reference, &pairs.estimate, Alignment::Sim3).unwrap();
    assert_eq!(r.stats.count, 785);
    check("APE -as", &[("rmse", r.stats.rmse, 0.013389)]);
}

#[test]
fn fr1_xyz_rpe_one_frame() {
    let pairs = fr1_xyz();
    let options = RpeOptions {
        delta: Delta::Frames(1),
        alignment: Alignment::Se3,
        ..RpeOptions::default()
    };
    let r = rpe(&pairs.reference, &pairs.estimate, &options).unwrap();
    assert_eq!(r.pairs.len(), 784, "evo: compared 784 relative pose pairs");
    check(
        "RPE 1 f",
        &[
            ("rmse", r.stats.rmse, 0.005764),
            ("mean", r.stats.mean, 0.004816),
        ],
    );
}

#[test]
fn fr1_xyz_rpe_one_metre() {
    let pairs = fr1_xyz();
    let options = RpeOptions {
        delta: Delta::Metres(1.0),
        alignment: Alignment::Se3,
        ..RpeOptions::default()
    };
    let r = rpe(&pairs.reference, &pairs.estimate, &options).unwrap();
    // evo 1.38 starts the consecutive pairs at pose 0 (evo 1.36 found 7, starting at pose 78).
    assert_eq!(r.pairs.len(), 8, "evo: compared 8 relative pose pairs");
    assert_eq!(r.pairs[0], (0, 78));
    check(
        "RPE 1 m",
        &[
            ("rmse", r.stats.rmse, 0.022563),
            ("mean", r.stats.mean, 0.021965),
        ],
    );
}

/// fr1/xyz's matched reference path is 8.0 m long, so 5 m gives one pair (a second would need
/// 10 m): a check of the pair selection and of one relative error, not an error statistic.
#[test]
fn fr1_xyz_rpe_five_metres() {
    let pairs = fr1_xyz();
    let options = RpeOptions {
        delta: Delta::Metres(5.0),
        alignment: Alignment::Se3,
        ..RpeOptions::default()
    };
    let r = rpe(&pairs.reference, &pairs.estimate, &options).unwrap();
    assert_eq!(r.pairs, [(0, 387)], "evo: compared 1 relative pose pair");
    check(
        "RPE 5 m",
        &full(
            &r.stats,
            [0.015896, 0.015896, 0.015896, 0.015896, 0.015896, 0.0],
        ),
    );
}

#[test]
fn v102_association_matches_evo() {
    let pairs = v102();
    assert_eq!(
        pairs.len(),
        798,
        "evo: found 798 of 807 possible matching timestamps"
    );
    assert_eq!(pairs.max_pairs, 807);
}

#[test]
fn v102_ape_unaligned() {
    let pairs = v102();
    let r = ate(&pairs.reference, &pairs.estimate, Alignment::None).unwrap();
    assert_eq!(r.stats.count, 798);
    check("V102 APE none", &[("rmse", r.stats.rmse, 2.554174)]);
}

#[test]
fn v102_ape_se3() {
    let pairs = v102();
    let r = ate(&pairs.reference, &pairs.estimate, Alignment::Se3).unwrap();
    assert_eq!(r.stats.count, 798);
    check(
        "V102 APE -a",
        &full(
            &r.stats,
            [0.091727, 0.081522, 0.077912, 0.255817, 0.002620, 0.042049],
        ),
    );
}

#[test]
fn v102_rpe_one_metre() {
    let pairs = v102();
    let options = RpeOptions {
        delta: Delta::Metres(1.0),
        alignment: Alignment::Se3,
        ..RpeOptions::default()
    };
    let r = rpe(&pairs.reference, &pairs.estimate, &options).unwrap();
    assert_eq!(r.pairs.len(), 72, "evo: compared 72 relative pose pairs");
    assert_eq!(r.pairs[0], (0, 17));
    check(
        "V102 RPE 1 m",
        &full(
            &r.stats,
            [0.060284, 0.047426, 0.035773, 0.245870, 0.009379, 0.037215],
        ),
    );
}

#[test]
fn v102_rpe_five_metres() {
    let pairs = v102();
    let options = RpeOptions {
        delta: Delta::Metres(5.0),
        alignment: Alignment::Se3,
        ..RpeOptions::default()
    };
    let r = rpe(&pairs.reference, &pairs.estimate, &options).unwrap();
    assert_eq!(r.pairs.len(), 15, "evo: compared 15 relative pose pairs");
    assert_eq!(r.pairs[0], (0, 62));
    check(
        "V102 RPE 5 m",
        &full(
            &r.stats,
            [0.099949, 0.090095, 0.091907, 0.163951, 0.021001, 0.043275],
        ),
    );
}
