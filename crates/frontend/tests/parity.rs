//! Parity with the apriltag C library on its own regression data (`tests/data/external/
//! apriltag-c-test`, see its README_DATA.md): same detections, same ids, corners within the
//! named tolerances. Runs in CI; fails loudly when the data is missing.

use std::cmp::Ordering;
use std::path::{Path, PathBuf};

use nalgebra::Vector2;
use nekton_frontend::{Detection, Detector, DetectorConfig, GrayImage, TagId};

/// Where the regression data lives, relative to this crate.
const DATA_DIR: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/data/external/apriltag-c-test"
);

/// Median corner distance allowed. All but two strongly foreshortened tags agree to < 1e-4 px
/// (README_DATA.md), so the median is far below this.
const CORNER_MEDIAN_TOL_PX: f64 = 0.01;

/// Largest corner distance allowed: the bundled C library (3.2.0) moves two strongly
/// foreshortened tags by up to 0.140 px against the later commit that wrote the expected files.
const CORNER_MAX_TOL_PX: f64 = 0.15;

/// Largest (and median) corner distance allowed against the *defaults* expected file (`quad_decimate = 2`,
/// `refine_edges = true`). The bundled 3.2.0 mixes pixel conventions in its decimation rescale
/// and in `refine_edges` (upstream issue 345, fixed by commit cb522ae in 3.4.3, after 3.2.0
/// and Debian's 3.3): on the synthetic tag its corners sit up to 0.23 px inside the true ones,
/// where the later library that wrote the file reports them exactly.
const DEFAULTS_3_2_TOL_PX: f64 = 0.25;

/// How far 3.2.0's line fit puts the corners of the hard-edged synthetic square from the true
/// pixel edges at `quad_decimate = 1, refine_edges = false` (measured: 0.018 px).
const SYNTH_FIT_TOL_PX: f64 = 0.03;

/// The upstream test's tolerance when ordering detections by corner coordinate.
const SORT_TOL_PX: f64 = 0.1;

/// The photos (every tag is tag36h11 id 0), decoded by the C library's own JPEG decoder.
const PHOTOS: [&str; 3] = [
    "33369213973_9d9bb4cc96_c",
    "34085369442_304b6bafd9_c",
    "34139872896_defdb2f8d9_c",
];

/// One expected detection: id and corners.
#[derive(Debug, Clone, Copy)]
struct Expected {
    id: TagId,
    corners: [Vector2<f64>; 4],
}

/// Max and median corner distance (pixels) of one image.
#[derive(Debug)]
struct CornerStats {
    max_px: f64,
    median_px: f64,
}

fn data_dir() -> PathBuf {
    let dir = PathBuf::from(DATA_DIR);
    assert!(
        dir.join("README_DATA.md").is_file(),
        "apriltag regression data missing: expected it in {} (tests/data/external/apriltag-c-test)",
        dir.display()
    );
    dir
}

/// The settings that produced the expected files of the photos (and Nekton's defaults).
fn upstream_test_config() -> DetectorConfig {
    let config = DetectorConfig {
        quad_decimate: 1.0,
        refine_edges: false,
        ..DetectorConfig::library_defaults()
    };
    assert_eq!(
        config,
        DetectorConfig::default(),
        "Nekton's defaults are these"
    );
    config
}

/// Parses `ID, (x0 y0), (x1 y1), (x2 y2), (x3 y3)` lines.
fn read_expected(path: &Path) -> Vec<Expected> {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            let (id, rest) = line
                .split_once(',')
                .unwrap_or_else(|| panic!("bad line in {}: {line}", path.display()));
            let numbers: Vec<f64> = rest
                .split(|c: char| c == '(' || c == ')' || c == ',' || c.is_whitespace())
                .filter(|t| !t.is_empty())
                .map(|t| t.parse().unwrap_or_else(|e| panic!("{t} in {line}: {e}")))
                .collect();
            assert_eq!(numbers.len(), 8, "eight coordinates in {line}");
            Expected {
                id: TagId(id.trim().parse().unwrap_or_else(|e| panic!("{line}: {e}"))),
                corners: std::array::from_fn(|i| Vector2::new(numbers[2 * i], numbers[2 * i + 1])),
            }
        })
        .collect()
}

/// The upstream comparator: by id, then corner coordinates in order, equal within 0.1 px.
fn upstream_order(a: &Expected, b: &Expected) -> Ordering {
    a.id.cmp(&b.id).then_with(|| {
        a.corners
            .iter()
            .zip(&b.corners)
            .flat_map(|(p, q)| [p.x - q.x, p.y - q.y])
            .find(|d| d.abs() > SORT_TOL_PX)
            .map_or(Ordering::Equal, |d| d.total_cmp(&0.0))
    })
}

/// Sorts with the upstream comparator. Insertion sort, because a tolerance comparator is not a
/// total order and `slice::sort_by` may panic on one; the lists are a few dozen long.
fn upstream_sort(items: &mut [Expected]) {
    for i in 1..items.len() {
        let mut j = i;
        while j > 0 && upstream_order(&items[j - 1], &items[j]) == Ordering::Greater {
            items.swap(j - 1, j);
            j -= 1;
        }
    }
}

fn as_expected(d: &Detection) -> Expected {
    Expected {
        id: d.id,
        corners: d.corners,
    }
}

/// Detects on `image_name` with `config` and compares with `expected_name`.
/// Tolerances of one comparison, pixels.
#[derive(Debug, Clone, Copy)]
struct Tolerance {
    max_px: f64,
    median_px: f64,
}

/// The parity tolerances.
const PARITY: Tolerance = Tolerance {
    max_px: CORNER_MAX_TOL_PX,
    median_px: CORNER_MEDIAN_TOL_PX,
};

/// Every corner within `tol.max_px`, the median within `tol.median_px`.
fn compare(
    image_name: &str,
    expected_name: &str,
    config: DetectorConfig,
    tol: Tolerance,
) -> CornerStats {
    let dir = data_dir();
    let image = GrayImage::open(&dir.join(image_name)).unwrap_or_else(|e| panic!("{e}"));
    let mut detector = Detector::new(config).expect("valid config");
    let mut got: Vec<Expected> = detector
        .detect(&image)
        .expect("detect")
        .iter()
        .map(as_expected)
        .collect();
    let mut want = read_expected(&dir.join(expected_name));
    upstream_sort(&mut got);
    upstream_sort(&mut want);

    assert_eq!(got.len(), want.len(), "{image_name}: number of detections");
    let ids = |v: &[Expected]| v.iter().map(|e| e.id).collect::<Vec<_>>();
    assert_eq!(ids(&got), ids(&want), "{image_name}: ids");

    let mut distances: Vec<f64> = got
        .iter()
        .zip(&want)
        .flat_map(|(g, w)| {
            g.corners
                .iter()
                .zip(&w.corners)
                .map(|(p, q)| (p - q).norm())
        })
        .collect();
    distances.sort_by(f64::total_cmp);
    let stats = CornerStats {
        max_px: distances.last().copied().unwrap_or(0.0),
        median_px: median(&distances),
    };
    assert!(
        stats.max_px <= tol.max_px,
        "{image_name}: max corner difference {:.4} px > {} px",
        stats.max_px,
        tol.max_px
    );
    assert!(
        stats.median_px <= tol.median_px,
        "{image_name}: median corner difference {:.5} px > {} px",
        stats.median_px,
        tol.median_px
    );
    report(image_name, expected_name, &stats);
    stats
}

fn median(sorted: &[f64]) -> f64 {
    match sorted.len() {
        0 => 0.0,
        n if n % 2 == 1 => sorted[n / 2],
        n => 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]),
    }
}

/// The numbers go to the test log (`cargo test -- --nocapture`), for the closing note.
#[allow(clippy::print_stdout)]
fn report(image_name: &str, expected_name: &str, stats: &CornerStats) {
    println!(
        "parity {image_name} vs {expected_name}: max {:.4} px, median {:.2e} px",
        stats.max_px, stats.median_px
    );
}

#[test]
fn photos_match_the_c_library() {
    for photo in PHOTOS {
        compare(
            &format!("{photo}_pjpeg_gray.pgm"),
            &format!("{photo}.txt"),
            upstream_test_config(),
            PARITY,
        );
    }
}

#[test]
fn synthetic_tag_matches_with_decimate_1_no_refine() {
    compare(
        "synth_tag0_x20_400x400.pgm",
        "synth_tag0_x20_expected_decim1_norefine.txt",
        upstream_test_config(),
        PARITY,
    );
}

#[test]
fn synthetic_tag_matches_with_library_defaults_up_to_the_3_2_convention_bug() {
    let stats = compare(
        "synth_tag0_x20_400x400.pgm",
        "synth_tag0_x20_expected_defaults.txt",
        DetectorConfig::library_defaults(),
        Tolerance {
            max_px: DEFAULTS_3_2_TOL_PX,
            median_px: DEFAULTS_3_2_TOL_PX,
        },
    );
    // Not a binding bug: guard against this test silently covering a regression.
    assert!(
        stats.max_px > CORNER_MAX_TOL_PX,
        "3.2.0 bias gone? {stats:?}"
    );
}

#[test]
fn detections_are_in_nekton_convention_and_library_order() {
    let image = GrayImage::open(&data_dir().join("synth_tag0_x20_400x400.pgm")).expect("opens");
    let mut detector = Detector::new(upstream_test_config()).expect("valid");
    let detections = detector.detect(&image).expect("detect");
    let [d] = detections.as_slice() else {
        panic!("one tag expected, got {detections:?}")
    };
    // The black square covers pixels 120..279, so its outer corners are the pixel edges 120
    // and 280 in the +0.5 convention (OpenCV's would put them at 119.5 and 279.5). In order
    // bottom-left, bottom-right, top-right, top-left (image y grows downwards).
    let expected = [
        (120.0, 280.0),
        (280.0, 280.0),
        (280.0, 120.0),
        (120.0, 120.0),
    ];
    for (corner, (x, y)) in d.corners.iter().zip(expected) {
        assert!(
            (corner - Vector2::new(x, y)).norm() < SYNTH_FIT_TOL_PX,
            "{corner}"
        );
    }
    assert!((d.centre - Vector2::new(200.0, 200.0)).norm() < SYNTH_FIT_TOL_PX);
    assert_eq!(d.hamming, 0);
    assert!(d.decision_margin > 100.0, "clean synthetic tag: {d:?}");
    assert!((d.min_side_px() - 160.0).abs() < 2.0 * SYNTH_FIT_TOL_PX);
}
