//! Wiring of the simulation to the renderer: the scene of a scenario, and the images of every
//! robot written into the dataset with labels filtered by the renderer's id buffer.

use anyhow::Context as _;
use nalgebra::Vector3;
use nekton_dataset::DatasetWriter;
use nekton_geom::Pose;
use nekton_renderer::{
    AutoExposure, Caustics, Effects, Jerlov as J, MarineSnow, MotionBlur, Renderer, Scene,
    SeabedMesh, SeabedTexture, Shot, TagQuad, WaterOptics, default_queue_depth,
    tag_visible_fractions,
};
use nekton_scenario::{Jerlov, Scenario, Texture};
use nekton_sim::{Simulation, Terrain, Trajectory};
use rand::{Rng as _, RngCore as _};

use crate::observer::Observer;

/// Resolution of the seabed mesh the renderer draws, metres (sand ripples need ≤ 0.1 m).
const RENDER_MESH_M: f64 = 0.1;

/// The renderer's scene for a simulated scenario.
pub fn scene(s: &Scenario, sim: &Simulation) -> Scene {
    let m = sim.terrain.mesh(RENDER_MESH_M);
    let mut scene = Scene::new(
        sim.camera,
        SeabedMesh {
            vertices: m.vertices,
            triangles: m.triangles,
        },
    );
    scene.texture = match s.seabed.texture {
        Texture::Sand => SeabedTexture::Sand,
        Texture::Rock => SeabedTexture::Rock,
        Texture::Mud => SeabedTexture::Mud,
    };
    scene.texture_seed = s.rng("renderer.texture").next_u64();
    scene.seed = s.rng("camera.noise").next_u64();
    scene.tags = sim
        .tags
        .iter()
        .map(|t| TagQuad {
            landmark: t.landmark,
            tag_id: t.tag_id,
            size_m: t.size_m,
            world_from_tag: t.world_from_tag,
            fouled_cells: 0,
        })
        .collect();
    if let Some(f) = &s.effects.fouling {
        let mut rng = s.rng("effects.fouling");
        for tag in &mut scene.tags {
            // Every tag draws the same numbers, fouled or not, so one tag's cover does not
            // depend on the others'.
            let (u, fraction, heading): (f64, f64, f64) =
                (rng.random(), rng.random(), rng.random());
            let noise: [f64; 100] = std::array::from_fn(|_| rng.random());
            if u < f.tag_share {
                let covered = f.max_fraction * (1.0 - fraction);
                tag.fouled_cells = fouling_mask(covered, std::f64::consts::TAU * heading, &noise);
            }
        }
    }
    scene.effects = effects(s);
    let w = &s.water;
    scene.water = match (
        w.jerlov,
        w.attenuation_per_m,
        w.backscatter_per_m,
        w.veiling_light,
    ) {
        (None, Some(a), Some(b), Some(v)) => WaterOptics::explicit(a, b, v),
        (j, ..) => WaterOptics::jerlov(match j.unwrap_or(Jerlov::II) {
            Jerlov::I => J::I,
            Jerlov::IA => J::IA,
            Jerlov::IB => J::IB,
            Jerlov::II => J::II,
            Jerlov::III => J::III,
            Jerlov::C1 => J::C1,
            Jerlov::C3 => J::C3,
            Jerlov::C5 => J::C5,
            Jerlov::C7 => J::C7,
            Jerlov::C9 => J::C9,
        }),
    };
    scene.lamp.power_w = s.camera.lamp_w;
    scene.sensor.noise_std = s.camera.noise_std;
    scene
}

/// The renderer's effects of a scenario's `[effects]` (fouling is per tag, in [`scene`]).
fn effects(s: &Scenario) -> Effects {
    let e = &s.effects;
    Effects {
        marine_snow: e.marine_snow.as_ref().map(|m| MarineSnow {
            per_m3: m.per_litre * 1000.0,
            diameter_m: m.diameter_mm.map(|d| d * 1e-3),
            slope: m.slope,
            albedo: m.albedo,
            seed: s.rng("effects.marine_snow").next_u64(),
        }),
        motion_blur: e.motion_blur.as_ref().map(|b| MotionBlur {
            exposure_s: b.exposure_ms * 1e-3,
            samples: b.samples,
        }),
        caustics: e.caustics.as_ref().map(|c| Caustics {
            sun_elevation_deg: c.sun_elevation_deg,
            wave_amplitude_m: c.wave_amplitude_m,
            wavelength_m: c.wavelength_m,
            seed: s.rng("effects.caustics").next_u64(),
        }),
        auto_exposure: e.auto_exposure.as_ref().map(|a| AutoExposure {
            reference_range_m: a.reference_range_m,
            max_gain: a.max_gain,
        }),
    }
}

/// The cells of a tag's 10 × 10 (tag and white ring) that sediment covers: `fraction` of them,
/// at least one, drifted in from the side `heading` points to (the cells furthest along it,
/// with `noise` in `[0, 1)` per cell making the front ragged over about two cells).
pub fn fouling_mask(fraction: f64, heading: f64, noise: &[f64; 100]) -> u128 {
    let (dx, dy) = (heading.cos(), heading.sin());
    let mut cells: Vec<(f64, usize)> = (0..100)
        .map(|k| {
            let (r, c) = ((k / 10) as f64 - 4.5, (k % 10) as f64 - 4.5);
            (c * dx + r * dy + 2.0 * noise[k], k)
        })
        .collect();
    cells.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    // A count of at most 100 cells: rounding is the intent.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = ((fraction * 100.0).round() as usize).clamp(1, 100);
    cells[..n].iter().fold(0u128, |m, &(_, k)| m | (1u128 << k))
}

/// Range from the camera at `world_from_camera` to the seabed along its optical axis, metres,
/// as an auto-exposure meters it; `None` when the axis does not point down.
fn metered_range(terrain: &Terrain, world_from_camera: &Pose) -> Option<f64> {
    let eye = world_from_camera.translation;
    let axis = world_from_camera.transform_vector(&Vector3::z());
    if axis.z > -0.2 {
        return None;
    }
    // Fixed-point iteration on the axis's intersection with the heightfield.
    let mut d = (eye.z - terrain.height(eye.x, eye.y)) / -axis.z;
    for _ in 0..4 {
        let p = eye + axis * d;
        d = (eye.z - terrain.height(p.x, p.y)) / -axis.z;
    }
    (d.is_finite() && d > 0.0).then_some(d)
}

/// The shot of one frame at `t_ns`, whose camera the labels put at `world_from_camera`: its
/// sub-frame camera poses over the exposure (from the exact trajectory, the middle one the
/// frame's) when the scenario has motion blur, its metered range when it has auto-exposure.
fn shot(
    scene: &Scene,
    terrain: &Terrain,
    trajectory: &Trajectory,
    body_from_camera: &Pose,
    (t_ns, world_from_camera): (u64, Pose),
    frame_index: u64,
) -> Shot {
    let camera_at = |t: u64| trajectory.state_at(t).world_from_body * *body_from_camera;
    let exposure_path = scene.effects.motion_blur.map_or_else(Vec::new, |b| {
        let n = b.samples;
        (0..n)
            .map(|k| {
                let offset = b.exposure_s * (f64::from(k) / f64::from(n - 1) - 0.5);
                // Nanoseconds of a sub-frame within the mission: rounding is the intent, and
                // the first frame's earlier half clamps to its start.
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let t = (t_ns as f64 + offset * 1e9).round().max(0.0) as u64;
                if k == n / 2 {
                    world_from_camera
                } else {
                    camera_at(t)
                }
            })
            .collect()
    });
    Shot {
        world_from_camera,
        frame_index,
        time_s: t_ns as f64 * 1e-9,
        exposure_path,
        metered_range_m: scene
            .effects
            .auto_exposure
            .and_then(|_| metered_range(terrain, &world_from_camera)),
    }
}

/// The shots of robot `k`'s frames (its index is the noise stream's high word): the recorded
/// camera poses in clean water, [`shot`] with effects.
pub fn robot_shots(
    scene: &Scene,
    terrain: &Terrain,
    robot: &nekton_sim::RobotSim,
    body_from_camera: &Pose,
    k: usize,
) -> Vec<Shot> {
    robot
        .frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let index = ((k as u64) << 32) | i as u64;
            if scene.effects == Effects::default() {
                // Clean water: the frame's recorded pose, as before the effects existed.
                return Shot::still(f.world_from_body * *body_from_camera, index);
            }
            let world_from_camera = f.world_from_body * *body_from_camera;
            shot(
                scene,
                terrain,
                &robot.trajectory,
                body_from_camera,
                (f.t_ns, world_from_camera),
                index,
            )
        })
        .collect()
}

/// File name of a frame's image.
pub fn image_name(t_ns: u64) -> String {
    format!("{t_ns}.png")
}

/// Renders every robot's frames into the dataset and replaces each label's visible fraction
/// with the id buffer's, dropping tags of which the seabed hides more of the in-image part than
/// `camera.min_visible_fraction` allows.
pub(crate) fn render_images(
    w: &mut DatasetWriter,
    s: &Scenario,
    sim: &mut Simulation,
    observer: &dyn Observer,
) -> anyhow::Result<()> {
    let scene = scene(s, sim);
    let mut renderer = Renderer::new(&scene).context("starting the renderer")?;
    let total: usize = sim.robots.iter().map(|r| r.frames.len()).sum();
    let mut done = 0usize;
    let body_from_camera = sim.body_from_camera;
    for (k, robot) in sim.robots.iter_mut().enumerate() {
        let name = robot.name.clone();
        let shots = robot_shots(&scene, &sim.terrain, robot, &body_from_camera, k);
        let frames = &mut robot.frames;
        // PNG encoding and the visible fractions run on the rayon pool while the next frames
        // render; files and labels are written here, in frame order.
        renderer.render_pipelined(
            shots,
            default_queue_depth(),
            |frame| -> anyhow::Result<_> {
                let png = frame.rgb.encode_png()?;
                let fractions = tag_visible_fractions(&scene.camera, &scene.tags, &frame);
                Ok((frame.frame_index, png, fractions))
            },
            |(frame_index, png, fractions)| -> anyhow::Result<()> {
                let f = &mut frames[(frame_index & 0xffff_ffff) as usize];
                w.write_image(&name, &image_name(f.t_ns), &png)?;
                f.labels.retain_mut(|l| match fractions.get(&l.landmark) {
                    // The seabed hides at most what the scenario allows of the in-image part.
                    Some(&v) if v >= s.camera.min_visible_fraction * l.in_image_fraction => {
                        // Pixel rounding can push the ratio a hair above what is in the image.
                        l.visible_fraction = v.min(l.in_image_fraction);
                        true
                    }
                    _ => false,
                });
                done += 1;
                observer.progress("render", done as f64 / total.max(1) as f64);
                Ok(())
            },
        )?;
    }
    observer.done("render");
    Ok(())
}
