//! Unit tests of the ROI construction, crop detection and planner.

use nalgebra::SMatrix;

use super::*;
use crate::detect::{DetectorConfig, TagId};

/// Corner agreement between a crop and the full frame: both see the same threshold tiles,
/// so only floating-point noise is left (measured 0 on these images).
const CORNER_TOL_PX: f64 = 0.05;

fn square(x0: f64, y0: f64, side: f64) -> [Vector2<f64>; 4] {
    [
        Vector2::new(x0, y0 + side),
        Vector2::new(x0 + side, y0 + side),
        Vector2::new(x0 + side, y0),
        Vector2::new(x0, y0),
    ]
}

fn candidate(tag_id: u32, corners: [Vector2<f64>; 4], sigma: f64) -> Candidate {
    Candidate {
        key: MapKey(tag_id),
        tag_id,
        predicted: corners,
        covariance: SMatrix::<f64, 8, 8>::identity() * sigma * sigma,
    }
}

fn config() -> RoiConfig {
    RoiConfig {
        align_px: 1,
        min_side_px: 1,
        margin_min_px: 0.0,
        margin_side_fraction: 0.0,
        ..RoiConfig::default()
    }
}

#[test]
fn box_grows_by_k_sigma_and_the_side_margin() {
    let p = candidate(1, square(100.0, 100.0, 40.0), 2.0);
    // 3 σ = 6 px each way: [94, 146).
    let [r] = rois_from_predictions(std::slice::from_ref(&p), 640, 480, &config())
        .try_into()
        .expect("one roi");
    assert_eq!((r.x, r.y, r.width, r.height), (94, 94, 52, 52));
    assert_eq!(r.expected, vec![1]);
    // Twice the σ, twice the growth; a margin of a quarter side adds 10 px each way.
    let wider = candidate(1, square(100.0, 100.0, 40.0), 4.0);
    let cfg = RoiConfig {
        margin_side_fraction: 0.25,
        ..config()
    };
    let [r] = rois_from_predictions(&[wider], 640, 480, &cfg)
        .try_into()
        .expect("one roi");
    assert_eq!((r.x, r.y, r.width, r.height), (78, 78, 84, 84));
    // Alignment snaps outwards to the grid.
    let aligned = RoiConfig {
        align_px: 8,
        ..config()
    };
    let [r] = rois_from_predictions(&[p], 640, 480, &aligned)
        .try_into()
        .expect("one roi");
    assert_eq!((r.x, r.y, r.width, r.height), (88, 88, 64, 64));
}

#[test]
fn boxes_are_clipped_and_tags_cut_by_the_border_not_expected() {
    let cut = candidate(2, square(-10.0, 460.0, 40.0), 1.0);
    let [r] = rois_from_predictions(&[cut], 640, 480, &config())
        .try_into()
        .expect("one roi");
    assert_eq!((r.x, r.y), (0, 457));
    assert_eq!((r.x + r.width, r.y + r.height), (33, 480));
    assert!(r.expected.is_empty(), "{r:?}");
    let outside = candidate(3, square(700.0, 100.0, 40.0), 1.0);
    assert!(rois_from_predictions(&[outside], 640, 480, &config()).is_empty());
    // A tiny box is grown to the minimum side around its centre.
    let small = RoiConfig {
        min_side_px: 32,
        ..config()
    };
    let [r] = rois_from_predictions(
        &[candidate(4, square(300.0, 200.0, 10.0), 0.0)],
        640,
        480,
        &small,
    )
    .try_into()
    .expect("one roi");
    assert_eq!((r.x, r.y, r.width, r.height), (289, 189, 32, 32));
}

#[test]
fn overlapping_boxes_merge_and_separate_ones_do_not() {
    let a = candidate(1, square(100.0, 100.0, 40.0), 1.0);
    let b = candidate(2, square(130.0, 120.0, 40.0), 1.0);
    let far = candidate(3, square(400.0, 300.0, 40.0), 1.0);
    let rois = rois_from_predictions(&[far, b, a], 640, 480, &config());
    assert_eq!(rois.len(), 2, "{rois:?}");
    assert_eq!((rois[0].x, rois[0].y), (97, 97));
    assert_eq!(
        (rois[0].x + rois[0].width, rois[0].y + rois[0].height),
        (173, 163)
    );
    assert_eq!(rois[0].expected, vec![1, 2]);
    assert_eq!(rois[1].expected, vec![3]);
    // A chain: c overlaps the union of a and b only through b.
    let r = |x, y, w, h| Roi {
        x,
        y,
        width: w,
        height: h,
        expected: Vec::new(),
        decimate: 1,
    };
    let merged = merge_rois(vec![r(0, 0, 10, 10), r(20, 0, 10, 10), r(5, 5, 20, 2)]);
    assert_eq!(merged, vec![r(0, 0, 30, 10)]);
}

#[test]
fn edge_strips_follow_the_image_motion() {
    // Content moving down (+y) enters through the top edge only.
    let strips = edge_strips(640, 480, Some(Vector2::new(0.0, 8.0)), 50.0, 1);
    assert_eq!(strips.len(), 1);
    assert_eq!(
        (strips[0].x, strips[0].y, strips[0].width, strips[0].height),
        (0, 0, 640, 58)
    );
    // Diagonal motion (-x, -y): right and bottom.
    let strips = edge_strips(640, 480, Some(Vector2::new(-6.0, -6.0)), 50.0, 1);
    let places: Vec<(u32, u32)> = strips.iter().map(|s| (s.x, s.y)).collect();
    assert_eq!(places, vec![(584, 0), (0, 424)]);
    // Unknown or no motion: all four.
    assert_eq!(edge_strips(640, 480, None, 50.0, 1).len(), 4);
    assert_eq!(
        edge_strips(640, 480, Some(Vector2::new(0.1, 0.0)), 50.0, 1).len(),
        4
    );
}

/// A tag36h11 tag 0 rendered with its black border's outer corners at `corners` (any
/// quadrilateral), white around: cells by inverse bilinear lookup, 4×4 supersampled.
fn render_tag(width: u32, height: u32, tags: &[(u32, [Vector2<f64>; 4])]) -> GrayImage {
    let family = tag36h11_codes();
    GrayImage::from_fn(width, height, |x, y| {
        let mut sum = 0u32;
        for sy in 0..4 {
            for sx in 0..4 {
                let p = Vector2::new(
                    f64::from(x) + (f64::from(sx) + 0.5) / 4.0,
                    f64::from(y) + (f64::from(sy) + 0.5) / 4.0,
                );
                sum += u32::from(
                    tags.iter()
                        .find_map(|(id, c)| cell_value(family[*id as usize], c, p))
                        .unwrap_or(255),
                );
            }
        }
        u8::try_from(sum / 16).unwrap()
    })
    .expect("non-empty")
}

/// Cell of each code bit inside the black square (tag36h11.c of the bundled library).
const BIT_X: [u32; 36] = [
    1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2, 5, 4, 3, 4, 1, 1, 1, 1, 1,
    2, 2, 2, 3,
];
const BIT_Y: [u32; 36] = [
    1, 1, 1, 1, 1, 2, 2, 2, 3, 1, 2, 3, 4, 5, 2, 3, 4, 3, 6, 6, 6, 6, 6, 5, 5, 5, 4, 6, 5, 4, 3, 2,
    5, 4, 3, 4,
];

/// The first codes of tag36h11 (the library's table), enough for the tests.
fn tag36h11_codes() -> [u64; 4] {
    [
        0x0000_000d_7e00_984b,
        0x0000_000d_da66_4ca7,
        0x0000_000d_c4a1_c821,
        0x0000_000e_17b4_70e9,
    ]
}

/// The grey value of tag `code` at `p`, when `p` is inside the black square with axis-
/// aligned corners `c` (bottom-left, bottom-right, top-right, top-left; y down).
fn cell_value(code: u64, c: &[Vector2<f64>; 4], p: Vector2<f64>) -> Option<u8> {
    let (x0, y0) = (c[3].x, c[3].y);
    let side = c[1].x - c[3].x;
    let u = (p.x - x0) / side * 8.0;
    let v = (p.y - y0) / side * 8.0;
    if !(0.0..8.0).contains(&u) || !(0.0..8.0).contains(&v) {
        return None;
    }
    // The cell of a point in [0, 8)²: flooring is the intent.
    #[allow(clippy::cast_possible_truncation)]
    let (i, j) = (u as u32, v as u32);
    if i == 0 || j == 0 || i == 7 || j == 7 {
        return Some(0);
    }
    // The library's bit layout (tag36h11.c: bit_x, bit_y), most significant bit first.
    let k = BIT_X
        .iter()
        .zip(&BIT_Y)
        .position(|(&bx, &by)| (bx, by) == (i, j))?;
    Some(if (code >> (35 - k)) & 1 == 1 { 255 } else { 0 })
}

/// Tags drawn in a test image: id and black-border corners.
type DrawnTags = Vec<(u32, [Vector2<f64>; 4])>;

fn frame_with_tags() -> (GrayImage, DrawnTags) {
    let tags = vec![
        (0, square(101.0, 83.0, 48.0)),
        (1, square(403.0, 301.0, 40.0)),
        (2, square(250.0, 200.0, 56.0)),
    ];
    (render_tag(640, 480, &tags), tags)
}

#[test]
fn rendered_tags_decode_at_full_frame() {
    let (image, tags) = frame_with_tags();
    let mut det = Detector::new(DetectorConfig::default()).expect("valid");
    let found = det.detect(&image).expect("detect");
    let ids: Vec<u32> = found.iter().map(|d| d.id.0).collect();
    assert_eq!(ids, vec![0, 1, 2], "{found:?}");
    for (d, (_, corners)) in found.iter().zip(&tags) {
        for (a, b) in d.corners.iter().zip(corners) {
            // The library's corners are within a pixel of the drawn ones (its own bias at
            // full resolution is far smaller; this only checks the renderer's geometry).
            assert!((a - b).norm() < 1.0, "{a} vs {b}");
        }
    }
}

#[test]
fn roi_corners_equal_full_frame_corners() {
    let (image, tags) = frame_with_tags();
    let mut det = Detector::new(DetectorConfig::default()).expect("valid");
    let full = det.detect(&image).expect("detect");
    // Predictions off by a few pixels, as a filter's would be.
    let preds: Vec<Candidate> = tags
        .iter()
        .map(|(id, c)| candidate(*id, c.map(|p| p + Vector2::new(2.5, -1.5)), 1.5))
        .collect();
    let rois = rois_from_predictions(&preds, 640, 480, &RoiConfig::default());
    assert_eq!(rois.len(), 3);
    let area: u64 = rois.iter().map(Roi::area).sum();
    assert!(area < 640 * 480 / 5, "rois cover {area} px");
    let in_rois = detect_in_rois(&mut det, None, &image, &rois).expect("detect");
    assert_eq!(in_rois.len(), full.len());
    for (a, b) in in_rois.iter().zip(&full) {
        assert_eq!(a.id, b.id);
        for (ca, cb) in a.corners.iter().zip(&b.corners) {
            assert!((ca - cb).norm() < CORNER_TOL_PX, "{ca} vs {cb}");
        }
    }
}

#[test]
fn a_tag_in_two_rois_is_reported_once() {
    let (image, tags) = frame_with_tags();
    let mut det = Detector::new(DetectorConfig::default()).expect("valid");
    let (_, c) = tags[0];
    let r = |x, y, w, h| Roi {
        x,
        y,
        width: w,
        height: h,
        expected: vec![0],
        decimate: 1,
    };
    // Two overlapping (unmerged) regions both holding tag 0 whole.
    let rois = [r(80, 64, 96, 96), r(88, 72, 88, 88)];
    let found = detect_in_rois(&mut det, None, &image, &rois).expect("detect");
    assert_eq!(found.len(), 1, "{found:?}");
    assert_eq!(found[0].id, TagId(0));
    assert!((found[0].corners[0] - c[0]).norm() < 1.0);
    // dedup keeps distinct tags with the same id when they are apart.
    let mut twin = found[0];
    twin.corners = twin.corners.map(|p| p + Vector2::new(200.0, 0.0));
    twin.centre += Vector2::new(200.0, 0.0);
    assert_eq!(dedup(vec![found[0], twin, found[0]]).len(), 2);
}

#[test]
fn planner_searches_in_full_by_period_and_when_the_prediction_is_poor() {
    let cfg = RoiConfig {
        full_frame_period: 3,
        edge_strips: false,
        retry_missing: false,
        ..RoiConfig::default()
    };
    let mut planner = RoiPlanner::new(cfg).expect("valid");
    let (w, h) = (640, 480);
    let preds = vec![candidate(0, square(101.0, 83.0, 48.0), 1.0)];
    let det = |id: u32, corners: [Vector2<f64>; 4]| Detection {
        id: TagId(id),
        corners,
        centre: centre(&corners),
        decision_margin: 50.0,
        hamming: 0,
    };
    let found = vec![det(0, preds[0].predicted)];
    let mut plans = Vec::new();
    for _ in 0..7 {
        let plan = planner.plan(&preds, w, h);
        assert!(!planner.record(&plan, &preds, &found, w, h));
        plans.push(matches!(plan, Plan::FullFrame(FullFrameReason::Period)));
    }
    assert_eq!(plans, [true, false, false, true, false, false, true]);
    // No predictions.
    assert_eq!(
        planner.plan(&[], w, h),
        Plan::FullFrame(FullFrameReason::NoPredictions)
    );
    // A huge σ: the ROI covers most of the image.
    let vague = vec![candidate(0, square(300.0, 200.0, 48.0), 80.0)];
    assert_eq!(
        planner.plan(&vague, w, h),
        Plan::FullFrame(FullFrameReason::LargeArea)
    );
    // The expected tag not found in its ROI: the next frame is searched in full.
    let plan = planner.plan(&preds, w, h);
    assert!(matches!(plan, Plan::Rois(_)), "{plan:?}");
    assert!(planner.record(&plan, &preds, &[], w, h));
    assert_eq!(
        planner.plan(&preds, w, h),
        Plan::FullFrame(FullFrameReason::MissedTag)
    );
}

#[test]
fn a_tag_a_full_search_missed_is_not_expected_in_rois() {
    let cfg = RoiConfig {
        edge_strips: false,
        ..RoiConfig::default()
    };
    let mut planner = RoiPlanner::new(cfg).expect("valid");
    let preds = vec![candidate(5, square(300.0, 200.0, 48.0), 1.0)];
    let plan = planner.plan(&preds, 640, 480);
    assert_eq!(plan, Plan::FullFrame(FullFrameReason::Period));
    planner.record(&plan, &preds, &[], 640, 480);
    let Plan::Rois(rois) = planner.plan(&preds, 640, 480) else {
        panic!("rois expected")
    };
    assert_eq!(rois.len(), 1);
    assert!(rois[0].expected.is_empty());
    assert!(!planner.record(&Plan::Rois(rois), &preds, &[], 640, 480));
}

#[test]
fn a_tag_found_in_a_coarse_strip_is_located_at_full_resolution() {
    let (image, _) = frame_with_tags();
    let mut fine = Detector::new(DetectorConfig::default()).expect("valid");
    let mut coarse = Detector::new(DetectorConfig {
        quad_decimate: 2.0,
        ..DetectorConfig::default()
    })
    .expect("valid");
    let full = fine.detect(&image).expect("detect");
    // A strip over the left part of the image holds tag 0 whole.
    let strip = Roi {
        x: 0,
        y: 0,
        width: 200,
        height: 480,
        expected: Vec::new(),
        decimate: 2,
    };
    let found = detect_in_rois(
        &mut fine,
        Some(&mut coarse),
        &image,
        std::slice::from_ref(&strip),
    )
    .expect("detect");
    assert_eq!(found.len(), 1, "{found:?}");
    for (a, b) in found[0].corners.iter().zip(&full[0].corners) {
        assert!((a - b).norm() < CORNER_TOL_PX, "{a} vs {b}");
    }
    // Without a detector of the strip's decimation it is an error, not a silent skip.
    assert!(matches!(
        detect_in_rois(&mut fine, None, &image, &[strip]),
        Err(FrontendError::InvalidConfig(_))
    ));
}

/// Tags drifting down a 320 × 240 image by 6 px a frame, a new one entering at the top:
/// each frame through [`Frontend::process_guided`] with the true corners (shifted 1.5 px,
/// σ = 1.5 px) predicted for the tags found before, as a filter would; recall against
/// [`Frontend::process`] on the same frames.
#[test]
fn guided_recall_on_a_sequence_matches_full_frame() {
    use crate::frontend::{Frontend, FrontendConfig};
    let camera = nekton_geom::PinholeRadtan::from_hfov(320, 240, 80.0, [0.0; 4]);
    let config = FrontendConfig {
        tag_size_m: 0.25,
        ..FrontendConfig::default()
    };
    let mut full_fe = Frontend::new(camera, config.clone()).expect("valid");
    let mut guided_fe = Frontend::new(camera, config).expect("valid");
    let mut planner = RoiPlanner::new(RoiConfig::default()).expect("valid");
    let start = [(0u32, 40.0, 40.0), (1, 200.0, 90.0), (2, 120.0, -60.0)];
    let mut seen: BTreeSet<u32> = BTreeSet::new();
    let (mut full_found, mut guided_found, mut labels, mut roi_frames) = (0, 0, 0, 0);
    for frame in 0..24u32 {
        let dy = 6.0 * f64::from(frame);
        let tags: DrawnTags = start
            .iter()
            .map(|&(id, x, y)| (id, square(x, y + dy, 40.0)))
            .filter(|(_, c)| c[0].y > -40.0 && c[3].y < 280.0)
            .collect();
        let image = render_tag(320, 240, &tags);
        let inside: Vec<u32> = tags
            .iter()
            // A quiet zone of a cell (5 px) inside the image, as the detector needs.
            .filter(|(_, c)| c[3].y >= 5.0 && c[0].y <= 235.0)
            .map(|(id, _)| *id)
            .collect();
        let preds: Vec<Candidate> = tags
            .iter()
            .filter(|(id, _)| seen.contains(id))
            .map(|(id, c)| candidate(*id, c.map(|p| p + Vector2::new(1.5, 1.5)), 1.5))
            .collect();
        let count = |out: &crate::frontend::FrameOutput| {
            let ids: BTreeSet<u32> = out
                .accepted
                .iter()
                .map(|m| m.detection.id.0)
                .chain(out.rejected.iter().map(|(d, _)| d.id.0))
                .collect();
            inside.iter().filter(|id| ids.contains(id)).count()
        };
        let full = full_fe.process(&image).expect("full");
        let guided = guided_fe
            .process_guided(&image, &mut planner, &preds)
            .expect("guided");
        roi_frames += usize::from(guided.full_frame.is_none());
        labels += inside.len();
        full_found += count(&full);
        guided_found += count(&guided.output);
        seen.extend(guided.output.accepted.iter().map(|m| m.detection.id.0));
        seen.extend(guided.output.rejected.iter().map(|(d, _)| d.id.0));
    }
    assert_eq!(full_found, labels, "full-frame finds every tag inside");
    // ROIs must be used on most frames for the comparison to mean anything.
    assert!(
        roi_frames >= 15,
        "only {roi_frames} frames searched in ROIs"
    );
    assert!(
        guided_found as f64 >= 0.99 * full_found as f64,
        "guided {guided_found} of full {full_found}"
    );
    assert_eq!(guided_fe.stats().frames, 24);
}

#[test]
fn bad_config_is_refused() {
    let bad = RoiConfig {
        full_frame_period: 0,
        ..RoiConfig::default()
    };
    assert!(matches!(
        RoiPlanner::new(bad),
        Err(FrontendError::InvalidConfig(_))
    ));
}

/// Bright one-pixel specks over the tags (marine snow): the raw detector loses tags, and with
/// `despeckle_radius_px` both the full-frame and the ROI search find every one again (each
/// path also searches the cleaned image).
#[test]
fn despeckling_finds_specked_tags_in_the_full_frame_and_in_rois() {
    use crate::frontend::{Frontend, FrontendConfig};
    let (clean, tags) = frame_with_tags();
    let specked = GrayImage::from_fn(640, 480, |x, y| {
        if x % 3 == 1 && y % 3 == 1 {
            255
        } else {
            clean.get(x, y).unwrap_or(0)
        }
    })
    .expect("image");
    let camera = nekton_geom::PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
    let ids = |out: &crate::frontend::FrameOutput| -> BTreeSet<u32> {
        out.accepted
            .iter()
            .map(|m| m.detection.id.0)
            .chain(out.rejected.iter().map(|(d, _)| d.id.0))
            .collect()
    };
    let all: BTreeSet<u32> = tags.iter().map(|(id, _)| *id).collect();
    let preds: Vec<Candidate> = tags.iter().map(|(id, c)| candidate(*id, *c, 1.5)).collect();
    let rois = rois_from_predictions(&preds, 640, 480, &RoiConfig::default());
    let fe = |despeckle_radius_px| {
        Frontend::new(
            camera,
            FrontendConfig {
                despeckle_radius_px,
                ..FrontendConfig::default()
            },
        )
        .expect("valid")
    };
    let raw = ids(&fe(0).process(&specked).expect("full"));
    assert!(
        raw.len() < all.len(),
        "the specks should cost tags: {raw:?}"
    );
    assert_eq!(ids(&fe(1).process(&specked).expect("full")), all);
    assert_eq!(
        ids(&fe(1).process_rois(&specked, &rois).expect("rois")),
        all
    );
}
