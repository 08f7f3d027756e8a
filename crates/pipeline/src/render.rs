//! Wiring of the simulation to the renderer: the scene of a scenario, and the images of every
//! robot written into the dataset with labels filtered by the renderer's id buffer.

use anyhow::Context as _;
use nekton_dataset::DatasetWriter;
use nekton_renderer::{
    Jerlov as J, Renderer, Scene, SeabedMesh, SeabedTexture, TagQuad, WaterOptics,
    default_queue_depth, tag_visible_fractions,
};
use nekton_scenario::{Jerlov, Scenario, Texture};
use nekton_sim::Simulation;
use rand::RngCore as _;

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
        })
        .collect();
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
        let poses: Vec<_> = robot
            .frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                (
                    f.world_from_body * body_from_camera,
                    ((k as u64) << 32) | i as u64,
                )
            })
            .collect();
        let frames = &mut robot.frames;
        // PNG encoding and the visible fractions run on the rayon pool while the next frames
        // render; files and labels are written here, in frame order.
        renderer.render_pipelined(
            poses,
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
