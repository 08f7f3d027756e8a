//! Water, lamp, noise and determinism, and a sample image to look at.

use nalgebra::Vector2;
use nekton_geom::{PinholeRadtan, tag};

use super::{
    SEABED_Z, camera_down, clear_scene, grey_at, mean_channel, mesh, renderer, tag_on_seabed,
};
use crate::{Ambient, Jerlov, Lamp, RenderedFrame, Scene, SeabedTexture, Sensor, WaterOptics};

fn camera() -> PinholeRadtan {
    PinholeRadtan::from_hfov(320, 240, 80.0, [0.0; 4])
}

/// A default underwater scene (Jerlov II, lamp, sun) over the flat seabed.
fn water_scene(tags: Vec<crate::TagQuad>) -> Scene {
    let mut scene = clear_scene(camera(), tags);
    scene.water = WaterOptics::jerlov(Jerlov::II);
    scene
}

fn render(scene: &Scene, altitude: f64) -> RenderedFrame {
    renderer(scene)
        .render(&camera_down(0.0, 0.0, SEABED_Z + altitude), 0)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn luminance(frame: &RenderedFrame, x: [u32; 2], y: [u32; 2]) -> f64 {
    (0..3).map(|c| mean_channel(frame, c, x, y)).sum::<f64>() / 3.0
}

#[test]
fn lamp_makes_the_centre_brighter_than_the_corners() {
    let frame = render(&water_scene(vec![]), 2.5);
    let centre = luminance(&frame, [140, 180], [100, 140]);
    let corner = luminance(&frame, [0, 30], [0, 30]);
    // cos^2 beam, 1/d^2, longer water path and vignetting all dim the corners: by far more
    // than the texture's own variation (±25%).
    assert!(centre > 1.5 * corner, "centre {centre} vs corner {corner}");
}

#[test]
fn jerlov_ii_takes_the_red_first() {
    let scene = water_scene(vec![]);
    let ratio = |altitude| {
        let f = render(&scene, altitude);
        mean_channel(&f, 0, [140, 180], [100, 140]) / mean_channel(&f, 1, [140, 180], [100, 140])
    };
    let (near, far) = (ratio(1.0), ratio(5.0));
    // Red loses 0.29/m, green 0.064/m: from 2 m to 10 m of path, red/green drops by e^-1.8
    // in linear terms (less after the tone curve), far more than noise-free rendering varies.
    assert!(far < 0.7 * near, "red/green {near} at 1 m, {far} at 5 m");
}

#[test]
fn longer_range_means_more_backscatter_and_less_contrast() {
    let tag = tag_on_seabed(0, 0, 0.6, 0.0, 0.0, 0.0);
    let mut scene = water_scene(vec![tag]);
    scene.lamp.power_w = 0.0;
    scene.water = WaterOptics::jerlov(Jerlov::C5);
    let measure = |altitude: f64| {
        let frame = render(&scene, altitude);
        let camera_from_tag = frame.world_from_camera.inverse() * tag.world_from_tag;
        let at = |u: f64, v: f64| {
            let p = tag::tag_point_in_tag(u, v, tag.size_m);
            let px: Vector2<f64> = scene
                .camera
                .project(&camera_from_tag.transform_point(&p))
                .expect("in front");
            grey_at(&frame, &px)
        };
        // White ring and black border, halfway along the top side.
        let (white, black) = (at(4.0, -0.5), at(4.0, 0.5));
        (black, (white - black) / (white + black))
    };
    let (black_near, contrast_near) = measure(1.5);
    let (black_far, contrast_far) = measure(5.0);
    assert!(
        black_far > black_near + 5.0,
        "backscatter on black: {black_near} → {black_far} DN"
    );
    assert!(
        contrast_far < 0.8 * contrast_near,
        "contrast {contrast_near} → {contrast_far}"
    );
}

#[test]
fn same_scene_seed_and_frame_give_identical_bytes() {
    let mut scene = water_scene(vec![tag_on_seabed(0, 3, 0.25, 0.0, 0.0, 0.0)]);
    scene.sensor.noise_std = 3.0;
    scene.seed = 11;
    let pose = camera_down(0.1, -0.2, SEABED_Z + 2.5);
    let mut a = renderer(&scene);
    let first = a.render(&pose, 7).unwrap_or_else(|e| panic!("{e}"));
    let again = a.render(&pose, 7).unwrap_or_else(|e| panic!("{e}"));
    let other = renderer(&scene)
        .render(&pose, 7)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        first.rgb == again.rgb && first.ids == again.ids,
        "same renderer, same frame"
    );
    assert!(
        first.rgb == other.rgb && first.ids == other.ids,
        "a second renderer"
    );
    let next = a.render(&pose, 8).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        first.rgb != next.rgb,
        "another frame index draws other noise"
    );
    assert_eq!(first.ids, next.ids, "noise never touches the ids");
}

/// A sand seabed with ripples and relief, like `nekton_sim::Terrain` makes.
fn rippled_seabed() -> crate::SeabedMesh {
    mesh(12.0, 0.05, |x, y| {
        SEABED_Z
            + 0.15 * (0.4 * x).sin() * (0.3 * y).cos()
            + 0.02 * (std::f64::consts::TAU * (0.8 * x + 0.6 * y) / 0.7).sin()
    })
}

fn sample(texture: SeabedTexture, path: &str) {
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [-0.12, 0.02, 0.0, 0.0]);
    let mut scene = Scene::new(camera, rippled_seabed());
    scene.texture = texture;
    scene.texture_seed = 5;
    scene.seed = 5;
    let top = |x: f64, y: f64| SEABED_Z + 0.15 * (0.4 * x).sin() * (0.3 * y).cos() + 0.035;
    scene.tags = vec![
        crate::TagQuad {
            world_from_tag: nekton_geom::Pose::new(
                tag_on_seabed(0, 0, 0.25, 0.0, 0.0, 0.3)
                    .world_from_tag
                    .rotation,
                nalgebra::Vector3::new(0.3, 0.5, top(0.3, 0.5)),
            ),
            ..tag_on_seabed(0, 12, 0.25, 0.0, 0.0, 0.3)
        },
        crate::TagQuad {
            world_from_tag: nekton_geom::Pose::new(
                tag_on_seabed(0, 0, 0.25, 0.0, 0.0, -0.8)
                    .world_from_tag
                    .rotation,
                nalgebra::Vector3::new(-1.0, -1.3, top(-1.0, -1.3)),
            ),
            ..tag_on_seabed(1, 3, 0.25, 0.0, 0.0, 0.0)
        },
    ];
    let frame = renderer(&scene)
        .render(&camera_down(0.0, 0.0, SEABED_Z + 2.5), 0)
        .unwrap_or_else(|e| panic!("{e}"));
    let png = frame.rgb.encode_png().unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(path, png).unwrap_or_else(|e| panic!("{path}: {e}"));
}

#[test]
fn sample_images_for_a_person_to_look_at() {
    sample(SeabedTexture::Sand, "/tmp/nekton-render-sample.png");
    sample(SeabedTexture::Rock, "/tmp/nekton-render-sample-rock.png");
    sample(SeabedTexture::Mud, "/tmp/nekton-render-sample-mud.png");
}

#[test]
fn no_lamp_no_water_gives_albedo_times_sun() {
    // A white tag ring seen straight down in clear water by sunlight alone, linear tone curve:
    // value = exposure · albedo/π · sun · vignetting (≈ 1 at the centre).
    let tag = tag_on_seabed(0, 0, 0.5, 0.0, 0.0, 0.0);
    let mut scene = clear_scene(camera(), vec![tag]);
    scene.lamp = Lamp {
        power_w: 0.0,
        ..Lamp::default()
    };
    scene.ambient = Ambient {
        surface_irradiance: 3.0,
    };
    scene.sensor = Sensor {
        gamma: 1.0,
        noise_std: 0.0,
        white_balance: [1.0; 3],
        ..Sensor::default()
    };
    let frame = render(&scene, 1.0);
    let camera_from_tag = frame.world_from_camera.inverse() * tag.world_from_tag;
    let p = tag::tag_point_in_tag(4.0, -0.5, tag.size_m);
    let px = scene
        .camera
        .project(&camera_from_tag.transform_point(&p))
        .expect("in front");
    let xn = (px - Vector2::new(scene.camera.cx, scene.camera.cy)) / scene.camera.fx;
    let vignette = (1.0 + xn.norm_squared()).powf(-1.5);
    let expected = 255.0 * 0.5 * 0.85 / std::f64::consts::PI * 3.0 * vignette;
    let got = grey_at(&frame, &px);
    // Quantisation (±0.5 DN) and the f16 intermediate (±0.1%).
    assert!((got - expected).abs() <= 1.0, "{got} vs {expected}");
}
