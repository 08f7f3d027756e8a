//! Geometric tag visibility labels (no renderer): which tags each camera frame sees and where
//! their corners fall in the distorted image.
//!
//! A tag is labelled when all four corners are in front of the camera, inside the region where
//! the radtan model is valid (normalised radius ≤ 1.2 × the image corner's, the same margin the
//! scenario validation checks monotonicity over), project inside the image, the camera is on
//! the tag's printed side, and at least `camera.min_visible_fraction` of a 5 × 5 grid of points
//! on the tag is not hidden by the seabed (rays marched through the heightfield).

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
    /// Fraction of the tag not hidden by the seabed (and inside the image: all of it, here).
    pub visible_fraction: f64,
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
        let mut corners = [Vector2::zeros(); 4];
        let mut ok = true;
        for (c, p) in corners.iter_mut().zip(tag::tag_corners_in_tag(t.size_m)) {
            let pc = camera_from_tag.transform_point(&p);
            if pc.z <= 1e-3 || (pc.xy() / pc.z).norm() > r_valid {
                ok = false;
                break;
            }
            match camera.project(&pc) {
                Some(px) if camera.in_image(&px, 0.0) => *c = px,
                _ => {
                    ok = false;
                    break;
                }
            }
        }
        if !ok {
            continue;
        }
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
        let visible_fraction = visible as f64 / (n * n) as f64;
        if visible_fraction < min_visible_fraction || visible == 0 {
            continue;
        }
        out.push(Label {
            landmark: t.landmark,
            tag_id: t.tag_id,
            corners,
            distance_m: camera_from_tag.translation.norm(),
            visible_fraction,
        });
    }
    out
}
