//! Tag pattern parity, label/pixel corner agreement and visible fractions.

use nalgebra::{Vector2, Vector3};
use nekton_geom::{PinholeRadtan, Pose, tag};

use super::{CLEARANCE_M, SEABED_Z, camera_down, clear_scene, grey_at, renderer, tag_on_seabed};
use crate::testdata::reference_bitmap;
use crate::{RenderedFrame, projected_tag_area};

/// Tag side for the parity test, metres.
const PARITY_SIZE_M: f64 = 0.25;
/// Camera height above the tag plane for the parity test: 381 px focal length × 3.1 cm cells /
/// 0.5 m ≈ 24 px per cell (the issue asks for ≥ 20).
const PARITY_ALTITUDE_M: f64 = 0.5;
/// Spacing of the tags laid out for the parity test, metres (one per camera view).
const PARITY_PITCH_M: f64 = 1.0;
/// The boundary of the id buffer's tag region lies within this of the projected tag outline.
const BOUNDARY_TOL_PX: f64 = 1.0;
/// The id region's centroid agrees with the projected outline's to this.
const CENTROID_TOL_PX: f64 = 0.3;

/// Renders each id fronto-parallel, thresholds the image at each cell centre and compares with
/// the reference bitmap.
fn check_pattern_parity(ids: &[u32]) {
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
    let columns = 25;
    let place = |k: usize| {
        let (i, j) = ((k % columns) as f64, (k / columns) as f64);
        (PARITY_PITCH_M * (i - 12.0), PARITY_PITCH_M * (j - 12.0))
    };
    let tags = ids
        .iter()
        .enumerate()
        .map(|(k, &id)| {
            let (x, y) = place(k);
            tag_on_seabed(u32::try_from(k).unwrap(), id, PARITY_SIZE_M, x, y, 0.0)
        })
        .collect();
    let mut scene = clear_scene(camera, tags);
    // The seabed only frames the tags here: coarse albedo texels bake 16 times faster.
    scene.albedo_texel_m = Some(0.02);
    // Half a metre from a dim lamp: white cells well below saturation.
    scene.lamp.power_w = 1.0;
    let mut r = renderer(&scene);
    let z = SEABED_Z + CLEARANCE_M + PARITY_ALTITUDE_M;
    let poses = (0..ids.len()).map(|k| {
        let (x, y) = place(k);
        (camera_down(x, y, z), k as u64)
    });
    let mut failures = Vec::new();
    r.render_sequence(
        poses,
        |frame: RenderedFrame| -> Result<(), crate::RenderError> {
            let k = usize::try_from(frame.frame_index).unwrap();
            let t = &scene.tags[k];
            let camera_from_tag = frame.world_from_camera.inverse() * t.world_from_tag;
            let centre = |u: i32, v: i32| {
                let p = tag::tag_point_in_tag(f64::from(u) + 0.5, f64::from(v) + 0.5, t.size_m);
                camera
                    .project(&camera_from_tag.transform_point(&p))
                    .expect("in front")
            };
            // At least 20 px per cell, as the parity test promises.
            assert!((centre(1, 0) - centre(0, 0)).norm() >= 20.0);
            let greys: Vec<f64> = (-1..9)
                .flat_map(|v| (-1..9).map(move |u| (u, v)))
                .map(|(u, v)| grey_at(&frame, &centre(u, v)))
                .collect();
            let (lo, hi) = greys
                .iter()
                .fold((f64::MAX, f64::MIN), |(a, b), &g| (a.min(g), b.max(g)));
            let threshold = (lo + hi) / 2.0;
            let bitmap = reference_bitmap(t.tag_id);
            for (cell, g) in greys.iter().enumerate() {
                let (row, col) = (cell / 10, cell % 10);
                if (*g > threshold) != bitmap[row][col] {
                    failures.push(format!(
                        "tag {}: cell (col {col}, row {row}) grey {g}",
                        t.tag_id
                    ));
                }
            }
            Ok(())
        },
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert!(failures.is_empty(), "{failures:?}");
}

#[test]
fn rendered_tags_match_the_reference_bitmaps_for_a_sample_of_ids() {
    check_pattern_parity(&[0, 1, 7, 42, 128, 293, 400, 586]);
}

#[test]
#[ignore = "renders all 587 codes (about a minute on lavapipe)"]
fn rendered_tags_match_the_reference_bitmaps_for_every_id() {
    let ids: Vec<u32> = (0..crate::tag36h11::TAG36H11_CODE_COUNT).collect();
    check_pattern_parity(&ids);
}

/// The projected outline of a tag's black square, densely sampled (distortion bends edges).
fn outline(camera: &PinholeRadtan, camera_from_tag: &Pose, size_m: f64) -> Vec<Vector2<f64>> {
    let c = tag::tag_corners_in_tag(size_m);
    let n = 200;
    (0..4)
        .flat_map(|i| {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            (0..n).map(move |s| a + (b - a) * (s as f64 / n as f64))
        })
        .map(|p| {
            camera
                .project(&camera_from_tag.transform_point(&p))
                .expect("in front")
        })
        .collect()
}

fn inside(poly: &[Vector2<f64>], p: &Vector2<f64>) -> bool {
    let mut odd = false;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        if (a.y > p.y) != (b.y > p.y) && p.x < a.x + (p.y - a.y) / (b.y - a.y) * (b.x - a.x) {
            odd = !odd;
        }
    }
    odd
}

fn distance_to_outline(poly: &[Vector2<f64>], p: &Vector2<f64>) -> f64 {
    (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let t = ((p - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
            (a + (b - a) * t - p).norm()
        })
        .fold(f64::MAX, f64::min)
}

fn polygon_centroid(poly: &[Vector2<f64>]) -> Vector2<f64> {
    let (mut area, mut c) = (0.0, Vector2::zeros());
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
        let cross = a.x * b.y - b.x * a.y;
        area += cross;
        c += (a + b) * cross;
    }
    c / (3.0 * area)
}

#[test]
fn id_buffer_agrees_with_the_projected_corners_under_distortion() {
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [-0.22, 0.05, 0.0015, -0.001]);
    // Off-centre and yawed, where the distortion bends the edges most.
    let tag = tag_on_seabed(3, 17, 0.3, 0.9, 0.8, 0.5);
    for supersample in [1, 2] {
        let mut scene = clear_scene(camera, vec![tag]);
        scene.supersample = supersample;
        check_corners(&scene, &tag);
    }
}

fn check_corners(scene: &crate::Scene, tag: &crate::TagQuad) {
    let camera = scene.camera;
    let pose = camera_down(0.0, 0.0, SEABED_Z + 2.0);
    let frame = renderer(scene)
        .render(&pose, 0)
        .unwrap_or_else(|e| panic!("{e}"));
    let camera_from_tag = pose.inverse() * tag.world_from_tag;
    let poly = outline(&camera, &camera_from_tag, tag.size_m);
    let (mut count, mut sum, mut worst) = (0u64, Vector2::zeros(), 0.0f64);
    for j in 0..camera.height {
        for i in 0..camera.width {
            let p = Vector2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            let marked = frame.ids.id(i, j) == tag.landmark + 1;
            if marked {
                count += 1;
                sum += p;
            }
            if marked != inside(&poly, &p) {
                worst = worst.max(distance_to_outline(&poly, &p));
            }
        }
    }
    assert!(count > 1000, "the tag covers {count} pixels");
    assert!(
        worst <= BOUNDARY_TOL_PX,
        "id boundary {worst} px from the projected outline"
    );
    let centroid = sum / count as f64;
    let expected = polygon_centroid(&poly);
    let err = (centroid - expected).norm();
    assert!(
        err <= CENTROID_TOL_PX,
        "centroid {centroid} vs {expected}: {err} px"
    );
    // The curved outline's area is what visible_fraction divides by.
    let area = projected_tag_area(&camera, &camera_from_tag, tag.size_m).expect("area");
    assert!(
        (count as f64 / area - 1.0).abs() < 0.02,
        "{count} px vs area {area}"
    );
}

#[test]
fn visible_fraction_is_one_inside_and_a_half_at_the_image_edge() {
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
    let altitude = 2.0;
    // The image edge x = 0 looks along x_C = -fx... : find the world x of the left edge.
    let half_width_m = altitude * camera.cx / camera.fx;
    let full = tag_on_seabed(0, 5, 0.3, 0.0, 0.0, 0.0);
    // Image x grows along -y_W (x_C = -y_B): the left image edge is at y = +half_width_m.
    let half = tag_on_seabed(1, 6, 0.3, -1.0, half_width_m, 0.0);
    let scene = clear_scene(camera, vec![full, half]);
    let pose = camera_down(0.0, 0.0, SEABED_Z + CLEARANCE_M + altitude);
    let mut r = renderer(&scene);
    let frame = r.render(&pose, 0).unwrap_or_else(|e| panic!("{e}"));
    let fractions = r.visible_fractions(&frame);
    let f0 = fractions.get(&0).copied().unwrap_or(0.0);
    let f1 = fractions.get(&1).copied().unwrap_or(0.0);
    // Pixel quantisation of a ~57 px square's outline: well under 3%.
    assert!((f0 - 1.0).abs() < 0.03, "fully visible tag: {f0}");
    assert!((f1 - 0.5).abs() < 0.03, "tag cut by the image edge: {f1}");
}

#[test]
fn each_tag_has_a_culling_box_over_its_own_cells() {
    let tags = vec![
        tag_on_seabed(0, 1, 0.25, 0.0, 0.0, 0.3),
        tag_on_seabed(1, 2, 0.4, 2.0, -1.0, 1.0),
        tag_on_seabed(2, 3, 0.25, -3.0, 4.0, -0.5),
    ];
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
    let scene = clear_scene(camera, tags.clone());
    let g = crate::pipeline::build_geometry(&scene);
    let seabed_end = g.seabed_tiles.last().map_or(0, |t| t.indices.end);
    assert_eq!(g.tag_tiles.len(), tags.len());
    let mut next = seabed_end;
    for (tile, tag) in g.tag_tiles.iter().zip(&tags) {
        assert_eq!(tile.indices.start, next, "tags follow each other");
        // 10 x 10 cells (the tag's 8 and the white ring), two triangles each.
        assert_eq!(tile.indices.len(), 600);
        next = tile.indices.end;
        let centre = tag.world_from_tag.translation;
        for &i in &g.indices[tile.indices.start as usize..tile.indices.end as usize] {
            let p = g.vertex_position(i);
            for ((lo, hi), v) in tile.min.iter().zip(&tile.max).zip(&p) {
                assert!(lo - 1e-6 <= *v && *v <= hi + 1e-6);
            }
            // Within the quad's half-diagonal (10 / 8 of the tag's half-side, times sqrt 2).
            let d = (Vector3::new(p[0], p[1], p[2]) - centre).norm();
            assert!(d <= 1.25 * tag.size_m / 2.0 * 2f64.sqrt() + 1e-5);
        }
    }
    assert_eq!(next as usize, g.indices.len());
}
