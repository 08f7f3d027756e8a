//! Renderer tests on the real adapter (lavapipe here and in CI). A missing adapter fails them:
//! the renderer is a required part of dataset generation, not an optional one.

mod effects;
mod geometry;
mod optics;
mod pipelined;
mod texture;

use nalgebra::{UnitQuaternion, Vector2, Vector3};
use nekton_geom::{PinholeRadtan, Pose, body_from_camera_down};

use crate::{Renderer, Scene, SeabedMesh, Sensor, TagQuad, WaterOptics};

/// Depth of the flat test seabed, metres.
pub(super) const SEABED_Z: f64 = -10.0;
/// Tags rest this far above the seabed (as `nekton_sim::tags::TAG_CLEARANCE_M`).
pub(super) const CLEARANCE_M: f64 = 0.005;

/// A regular mesh over `[-half, half]²` with height `z(x, y)`.
pub(super) fn mesh(half: f64, step: f64, z: impl Fn(f64, f64) -> f64) -> SeabedMesh {
    // A small whole number of steps.
    #[allow(clippy::cast_possible_truncation)]
    let n = (2.0 * half / step).ceil() as u32;
    let coord = |k: u32| -half + 2.0 * half * f64::from(k) / f64::from(n);
    let mut vertices = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, y) = (coord(i), coord(j));
            vertices.push([x, y, z(x, y)]);
        }
    }
    let at = |i: u32, j: u32| j * (n + 1) + i;
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
            triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    SeabedMesh {
        vertices,
        triangles,
    }
}

/// The flat test seabed.
pub(super) fn flat_seabed(half: f64) -> SeabedMesh {
    mesh(half, half / 4.0, |_, _| SEABED_Z)
}

/// The downward camera (DESIGN: image top = +x_W here, body yaw 0) at `(x, y, z)` in W.
pub(super) fn camera_down(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_translation(Vector3::new(x, y, z)) * body_from_camera_down(Vector3::zeros())
}

/// A tag lying face up on the flat seabed at `(x, y)`, yawed by `yaw` about the vertical;
/// with `yaw = 0` the downward camera sees it upright (`camera_from_tag.rotation = I`).
pub(super) fn tag_on_seabed(
    landmark: u32,
    tag_id: u32,
    size_m: f64,
    x: f64,
    y: f64,
    yaw: f64,
) -> TagQuad {
    let down = camera_down(0.0, 0.0, 0.0).rotation;
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * down;
    TagQuad {
        landmark,
        tag_id,
        size_m,
        world_from_tag: Pose::new(rotation, Vector3::new(x, y, SEABED_Z + CLEARANCE_M)),
        fouled_cells: 0,
    }
}

/// Half the side of the flat seabed of [`clear_scene`], metres: room for the parity test's
/// 25 x 24 tag grid at 1 m pitch, and for every test camera's view.
pub(super) const CLEAR_SCENE_HALF_M: f64 = 13.0;

/// A noiseless scene in clear water with the given camera and tags over a flat seabed.
pub(super) fn clear_scene(camera: PinholeRadtan, tags: Vec<TagQuad>) -> Scene {
    let mut scene = Scene::new(camera, flat_seabed(CLEAR_SCENE_HALF_M));
    scene.tags = tags;
    scene.water = WaterOptics::clear();
    scene.sensor = Sensor {
        noise_std: 0.0,
        ..Sensor::default()
    };
    scene
}

/// Lights `scene` by the sun alone (`surface_irradiance`, lamp off) and makes its sensor linear
/// and noiseless with white balance `white_balance`: pixel values are then exposure · radiance.
pub(super) fn sun_only_linear(scene: &mut Scene, surface_irradiance: f64, white_balance: [f64; 3]) {
    scene.lamp = crate::Lamp {
        power_w: 0.0,
        ..crate::Lamp::default()
    };
    scene.ambient = crate::Ambient { surface_irradiance };
    scene.sensor = Sensor {
        gamma: 1.0,
        noise_std: 0.0,
        white_balance,
        ..Sensor::default()
    };
}

/// The renderer, or a failed test that says what to install.
pub(super) fn renderer(scene: &Scene) -> Renderer {
    Renderer::new(scene).unwrap_or_else(|e| panic!("{e}"))
}

/// RGB of the pixel containing `p` (a point on the image).
// Flooring a pixel position to the pixel that holds it is the intent.
#[allow(clippy::cast_possible_truncation)]
pub(super) fn rgb_at(frame: &crate::RenderedFrame, p: &Vector2<f64>) -> [u8; 3] {
    frame.rgb.pixel(p.x as u32, p.y as u32)
}

/// Grey value (mean of R, G, B) of the pixel containing `p`.
pub(super) fn grey_at(frame: &crate::RenderedFrame, p: &Vector2<f64>) -> f64 {
    let [r, g, b] = rgb_at(frame, p);
    (f64::from(r) + f64::from(g) + f64::from(b)) / 3.0
}

/// Mean of channel `c` over the pixel rectangle `[x0, x1) x [y0, y1)`.
pub(super) fn mean_channel(
    frame: &crate::RenderedFrame,
    c: usize,
    x: [u32; 2],
    y: [u32; 2],
) -> f64 {
    let mut sum = 0.0;
    for j in y[0]..y[1] {
        for i in x[0]..x[1] {
            sum += f64::from(frame.rgb.pixel(i, j)[c]);
        }
    }
    sum / f64::from((x[1] - x[0]) * (y[1] - y[0]))
}
