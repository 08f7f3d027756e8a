//! Geometric tag visibility labels (no renderer): which tags each camera frame sees and where
//! their corners fall in the distorted image.
//!
//! A tag is labelled when all four corners are in front of the camera, inside the region where
//! the radtan model is valid (normalised radius ≤ 1.2 × the image corner's, the same margin the
//! scenario validation checks monotonicity over), some of its black square projects into the
//! image (corners may fall outside it: a detector still finds many tags cut by the image edge),
//! the camera is on the tag's printed side, and at least `camera.min_visible_fraction` of a
//! 5 × 5 grid of points on the tag is not hidden by the seabed (rays marched through the
//! heightfield).
//!
//! `in_image_fraction` is 1 exactly when all four corners project inside the image (the tag is
//! whole in the image); otherwise it is the share of the projected outline's area (the border
//! sampled through the distortion, [`OUTLINE_SAMPLES_PER_EDGE`] points a side) that the image
//! rectangle clips out of it, kept below 1.

use nalgebra::{Vector2, Vector3};
use nekton_geom::camera::PinholeRadtan;
use nekton_geom::{Pose, tag};

use crate::tags::Tag;
use crate::terrain::Terrain;

/// Ray-marching step, metres.
const MARCH_STEP_M: f64 = 0.05;
/// The last stretch of a ray before the tag is not tested (the tag rests on the seabed).
const MARCH_END_CLEARANCE_M: f64 = 0.03;
/// Occlusion samples per tag side.
const OCCLUSION_GRID: usize = 5;
/// Points per side of the projected outline whose clipped area gives `in_image_fraction`: the
/// distortion bends the sides by at most a few pixels, and 16 points a side follow that to well
/// under a pixel.
pub const OUTLINE_SAMPLES_PER_EDGE: usize = 16;
/// The largest `in_image_fraction` of a tag with a corner outside the image (1 is kept for
/// tags whose four corners are all inside).
const CUT_FRACTION_MAX: f64 = 1.0 - 1e-9;

/// One visible tag in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    /// Physical tag index.
    pub landmark: u32,
    /// The code it carries.
    pub tag_id: u32,
    /// Distorted pixel coordinates of the four corners, library order.
    pub corners: [Vector2<f64>; 4],
    /// Distance from the camera centre to the tag centre, metres.
    pub distance_m: f64,
    /// Fraction of the tag not hidden by the seabed and inside the image: the unoccluded share
    /// of the occlusion grid times `in_image_fraction`.
    pub visible_fraction: f64,
    /// Fraction of the tag's projected area inside the image (see the module doc).
    pub in_image_fraction: f64,
}

/// Normalised radius beyond which projections are not trusted.
pub fn valid_radius(camera: &PinholeRadtan) -> f64 {
    let w = f64::from(camera.width);
    let h = f64::from(camera.height);
    1.2 * (w.hypot(h) / 2.0) / camera.fx.min(camera.fy)
}

fn occluded(terrain: &Terrain, from: Vector3<f64>, to: Vector3<f64>) -> bool {
    let d = to - from;
    let len = d.norm();
    let dir = d / len;
    let mut s = MARCH_STEP_M;
    while s < len - MARCH_END_CLEARANCE_M {
        let p = from + dir * s;
        if p.z < terrain.height(p.x, p.y) {
            return true;
        }
        s += MARCH_STEP_M;
    }
    false
}

/// The labels of one frame taken from `world_from_camera`.
pub fn frame_labels(
    camera: &PinholeRadtan,
    world_from_camera: &Pose,
    tags: &[Tag],
    terrain: &Terrain,
    min_visible_fraction: f64,
) -> Vec<Label> {
    let camera_from_world = world_from_camera.inverse();
    let r_valid = valid_radius(camera);
    let eye = world_from_camera.translation;
    let mut out = Vec::new();
    for t in tags {
        let camera_from_tag = camera_from_world * t.world_from_tag;
        // The printed side faces −z_T: the camera must be there.
        if t.world_from_tag.inverse().transform_point(&eye).z >= 0.0 {
            continue;
        }
        let Some(corners) = project_corners(camera, &camera_from_tag, t.size_m, r_valid) else {
            continue;
        };
        let in_image_fraction = if corners.iter().all(|c| camera.in_image(c, 0.0)) {
            1.0
        } else {
            match cut_fraction(camera, &camera_from_tag, t.size_m, r_valid) {
                Some(f) if f > 0.0 => f.min(CUT_FRACTION_MAX),
                _ => continue,
            }
        };
        let n = OCCLUSION_GRID;
        let half = t.size_m / 2.0;
        let visible = (0..n * n)
            .filter(|i| {
                let u = ((i % n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                let v = ((i / n) as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                let p = t
                    .world_from_tag
                    .transform_point(&Vector3::new(u * half, v * half, 0.0));
                !occluded(terrain, eye, p)
            })
            .count();
        let unoccluded = visible as f64 / (n * n) as f64;
        if unoccluded < min_visible_fraction || visible == 0 {
            continue;
        }
        out.push(Label {
            landmark: t.landmark,
            tag_id: t.tag_id,
            corners,
            distance_m: camera_from_tag.translation.norm(),
            visible_fraction: unoccluded * in_image_fraction,
            in_image_fraction,
        });
    }
    out
}

/// A point of the tag plane in pixels, if it is in front of the camera and where the
/// distortion model is valid.
fn project_valid(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    point_in_tag: &Vector3<f64>,
    r_valid: f64,
) -> Option<Vector2<f64>> {
    let pc = camera_from_tag.transform_point(point_in_tag);
    if pc.z <= 1e-3 || (pc.xy() / pc.z).norm() > r_valid {
        return None;
    }
    camera.project(&pc)
}

/// The four corners in pixels (library order), inside the image or not.
fn project_corners(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    size_m: f64,
    r_valid: f64,
) -> Option<[Vector2<f64>; 4]> {
    let mut corners = [Vector2::zeros(); 4];
    for (c, p) in corners.iter_mut().zip(tag::tag_corners_in_tag(size_m)) {
        *c = project_valid(camera, camera_from_tag, &p, r_valid)?;
    }
    Some(corners)
}

/// Share of the projected outline's area inside the image rectangle; `None` when a point of
/// the outline does not project.
fn cut_fraction(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    size_m: f64,
    r_valid: f64,
) -> Option<f64> {
    let corners = tag::tag_corners_in_tag(size_m);
    let mut outline = Vec::with_capacity(4 * OUTLINE_SAMPLES_PER_EDGE);
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        for s in 0..OUTLINE_SAMPLES_PER_EDGE {
            let u = s as f64 / OUTLINE_SAMPLES_PER_EDGE as f64;
            outline.push(project_valid(
                camera,
                camera_from_tag,
                &(a + (b - a) * u),
                r_valid,
            )?);
        }
    }
    let whole = polygon_area(&outline);
    if whole <= 0.0 {
        return None;
    }
    let (w, h) = (f64::from(camera.width), f64::from(camera.height));
    Some(polygon_area(&clip_to_rect(&outline, w, h)) / whole)
}

/// Unsigned area of a simple polygon (shoelace).
fn polygon_area(points: &[Vector2<f64>]) -> f64 {
    let twice: f64 = (0..points.len())
        .map(|i| {
            let (p, q) = (points[i], points[(i + 1) % points.len()]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    twice.abs() / 2.0
}

/// The part of `polygon` inside [0, w] × [0, h] (Sutherland–Hodgman, one image side at a time;
/// exact for any polygon against a convex window).
fn clip_to_rect(polygon: &[Vector2<f64>], w: f64, h: f64) -> Vec<Vector2<f64>> {
    // Each side as (axis, bound, keep-below): x ≥ 0, x ≤ w, y ≥ 0, y ≤ h.
    let sides = [(0, 0.0, false), (0, w, true), (1, 0.0, false), (1, h, true)];
    let mut poly = polygon.to_vec();
    for (axis, bound, below) in sides {
        let inside = |p: &Vector2<f64>| {
            if below {
                p[axis] <= bound
            } else {
                p[axis] >= bound
            }
        };
        let mut out = Vec::with_capacity(poly.len() + 4);
        for i in 0..poly.len() {
            let (p, q) = (poly[i], poly[(i + 1) % poly.len()]);
            let crossing = || p + (q - p) * ((bound - p[axis]) / (q[axis] - p[axis]));
            match (inside(&p), inside(&q)) {
                (true, true) => out.push(q),
                (true, false) => out.push(crossing()),
                (false, true) => {
                    out.push(crossing());
                    out.push(q);
                }
                (false, false) => {}
            }
        }
        poly = out;
        if poly.is_empty() {
            break;
        }
    }
    poly
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, side: f64) -> Vec<Vector2<f64>> {
        vec![
            Vector2::new(x0, y0),
            Vector2::new(x0 + side, y0),
            Vector2::new(x0 + side, y0 + side),
            Vector2::new(x0, y0 + side),
        ]
    }

    #[test]
    fn clipping_keeps_what_is_inside_the_image() {
        let (w, h) = (640.0, 480.0);
        let inside = square(100.0, 100.0, 50.0);
        assert_eq!(polygon_area(&clip_to_rect(&inside, w, h)), 2500.0);
        // A quarter over the left edge, half over the top-right corner, none inside.
        let left = square(-12.5, 100.0, 50.0);
        assert!((polygon_area(&clip_to_rect(&left, w, h)) - 1875.0).abs() < 1e-9);
        let corner = square(620.0, -30.0, 40.0);
        assert!((polygon_area(&clip_to_rect(&corner, w, h)) - 20.0 * 10.0).abs() < 1e-9);
        assert!(clip_to_rect(&square(700.0, 10.0, 20.0), w, h).is_empty());
        // Orientation does not matter.
        let mut reversed = left;
        reversed.reverse();
        assert!((polygon_area(&clip_to_rect(&reversed, w, h)) - 1875.0).abs() < 1e-9);
    }
}
