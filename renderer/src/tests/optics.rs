//! Water, lamp, noise and determinism, and a sample image to look at.

use nalgebra::Vector2;
use nekton_geom::{PinholeRadtan, tag};

use super::{
    SEABED_Z, camera_down, clear_scene, grey_at, mean_channel, mesh, renderer, rgb_at,
    sun_only_linear, tag_on_seabed,
};
use crate::{Jerlov, RenderedFrame, Scene, SeabedTexture, WaterOptics};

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
    mesh(4.0, 0.05, |x, y| {
        SEABED_Z
            + 0.15 * (0.4 * x).sin() * (0.3 * y).cos()
            + 0.02 * (std::f64::consts::TAU * (0.8 * x + 0.6 * y) / 0.7).sin()
    })
}

fn sample(texture: SeabedTexture) -> RenderedFrame {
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
    renderer(&scene)
        .render(&camera_down(0.0, 0.0, SEABED_Z + 2.5), 0)
        .unwrap_or_else(|e| panic!("{e}"))
}

/// Grey levels (mean of the channels) of the pixels whose id-buffer value `pick` accepts.
fn grey_where(frame: &RenderedFrame, pick: impl Fn(u32) -> bool) -> Vec<f64> {
    let mut out = Vec::new();
    for y in 0..frame.rgb.height {
        for x in 0..frame.rgb.width {
            if pick(frame.ids.id(x, y)) {
                let p = frame.rgb.pixel(x, y);
                out.push(p.iter().map(|&c| f64::from(c)).sum::<f64>() / 3.0);
            }
        }
    }
    out.sort_by(f64::total_cmp);
    out
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    // An index into a non-empty slice, rounded down.
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let i = ((sorted.len() - 1) as f64 * q) as usize;
    sorted[i]
}

fn stddev(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// The three seabed textures with two tags on rippled relief, 2.5 m up: both tags are imaged
/// whole (over 1 000 px of each tag's square; measured 1 476 and 1 171) with their black and
/// white cells apart (the bright decile at least 60 grey levels above the dark one; measured 147
/// and, in the lamp's fall-off, 82), the seabed has texture (grey-level σ at least 15; measured
/// 29–36), and the textures differ (mean absolute difference at least 3 grey levels; measured
/// 6.4 for rock against mud, 17–20 against sand). `NEKTON_SAMPLE_DIR=DIR` also writes the PNGs
/// there for a person to look at.
#[test]
fn sample_images_show_tags_and_textures() {
    let textures = [
        ("sand", SeabedTexture::Sand),
        ("rock", SeabedTexture::Rock),
        ("mud", SeabedTexture::Mud),
    ];
    let mut seabeds = Vec::new();
    for (name, texture) in textures {
        let frame = sample(texture);
        for landmark in [0, 1] {
            let tag = grey_where(&frame, |id| id == landmark + 1);
            assert!(
                tag.len() > 1000,
                "{name}: tag {landmark} has {} px",
                tag.len()
            );
            let (dark, bright) = (quantile(&tag, 0.1), quantile(&tag, 0.9));
            assert!(
                bright - dark >= 60.0,
                "{name}: tag {landmark} dark {dark}, bright {bright}"
            );
        }
        let seabed = grey_where(&frame, |id| id == 0);
        let spread = stddev(&seabed);
        assert!(spread >= 15.0, "{name}: seabed grey spread {spread}");
        if let Some(dir) = std::env::var_os("NEKTON_SAMPLE_DIR") {
            let path = std::path::Path::new(&dir).join(format!("nekton-render-sample-{name}.png"));
            let png = frame.rgb.encode_png().unwrap_or_else(|e| panic!("{e}"));
            std::fs::write(&path, png).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
        seabeds.push((name, frame.rgb));
    }
    for (i, (a, ra)) in seabeds.iter().enumerate() {
        for (b, rb) in &seabeds[i + 1..] {
            let diff = ra
                .data
                .iter()
                .zip(&rb.data)
                .map(|(&x, &y)| f64::from(x.abs_diff(y)))
                .sum::<f64>()
                / ra.data.len() as f64;
            assert!(
                diff >= 3.0,
                "{a} and {b} differ by {diff} grey levels on average"
            );
        }
    }
}

#[test]
fn no_lamp_no_water_gives_albedo_times_sun() {
    // A white tag ring seen straight down in clear water by sunlight alone, linear tone curve:
    // value = exposure · albedo/π · sun · vignetting (≈ 1 at the centre).
    let tag = tag_on_seabed(0, 0, 0.5, 0.0, 0.0, 0.0);
    let mut scene = clear_scene(camera(), vec![tag]);
    sun_only_linear(&mut scene, 3.0, [1.0; 3]);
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

/// Sunlight only, linear tone curve, no noise, a fixed white balance: what the attenuation and
/// backscatter tests measure through.
fn linear_sun_scene(seabed_z: f64, water: WaterOptics, tags: Vec<crate::TagQuad>) -> Scene {
    let mut scene = Scene::new(camera(), mesh(40.0, 10.0, |_, _| seabed_z));
    // Seen from up to 60 m, or only a white tag ring measured: coarse albedo texels suffice.
    scene.albedo_texel_m = Some(0.05);
    scene.tags = tags;
    scene.water = water;
    sun_only_linear(&mut scene, 16.0, [1.0, 0.7, 0.5]);
    scene
}

/// Pixel of tag point (u, v) (cell coordinates) and its camera distance, in `frame`.
fn tag_point(
    scene: &Scene,
    frame: &RenderedFrame,
    tag: &crate::TagQuad,
    u: f64,
    v: f64,
) -> (Vector2<f64>, f64) {
    let camera_from_tag = frame.world_from_camera.inverse() * tag.world_from_tag;
    let p = camera_from_tag.transform_point(&tag::tag_point_in_tag(u, v, tag.size_m));
    (scene.camera.project(&p).expect("in front"), p.norm())
}

fn vignette(scene: &Scene, px: &Vector2<f64>) -> f64 {
    let xn = (px - Vector2::new(scene.camera.cx, scene.camera.cy)) / scene.camera.fx;
    (1.0 + xn.norm_squared()).powf(-1.5)
}

/// Along a range ramp (the camera rising over a white tag ring), the measured radiance decays
/// as e^(−β·d) per channel: the fitted β agrees with the configured one within 2% (issue 4).
#[test]
fn attenuation_along_a_range_ramp_fits_the_model() {
    let beta = [0.3, 0.2, 0.12];
    let seabed_z = -3.0;
    let mut tag = tag_on_seabed(0, 0, 0.5, 0.0, 0.0, 0.0);
    tag.world_from_tag.translation.z = seabed_z + super::CLEARANCE_M;
    let scene = linear_sun_scene(
        seabed_z,
        WaterOptics::explicit(beta, [0.1; 3], [0.0; 3]),
        vec![tag],
    );
    let mut r = renderer(&scene);
    let mut samples: Vec<(f64, [f64; 3])> = Vec::new();
    for k in 0..8 {
        let altitude = 0.8 + 0.25 * f64::from(k);
        let frame = r
            .render(&camera_down(0.0, 0.0, seabed_z + altitude), 0)
            .unwrap_or_else(|e| panic!("{e}"));
        // Middle of the white ring along the top side.
        let (px, d) = tag_point(&scene, &frame, &tag, 4.0, -0.5);
        let rgb = rgb_at(&frame, &px);
        let v = vignette(&scene, &px);
        samples.push((d, std::array::from_fn(|c| (f64::from(rgb[c]) / v).ln())));
    }
    for (c, b) in beta.iter().enumerate() {
        let n = samples.len() as f64;
        let (mx, my) = (
            samples.iter().map(|s| s.0).sum::<f64>() / n,
            samples.iter().map(|s| s.1[c]).sum::<f64>() / n,
        );
        let sxy: f64 = samples.iter().map(|s| (s.0 - mx) * (s.1[c] - my)).sum();
        let sxx: f64 = samples.iter().map(|s| (s.0 - mx).powi(2)).sum();
        let fitted = -sxy / sxx;
        assert!(
            (fitted / b - 1.0).abs() < 0.02,
            "channel {c}: fitted β {fitted} vs {b}"
        );
    }
}

/// At ranges where e^(−β^B·d) vanishes, a black target shows the veiling light B^∞ (times the
/// sunlight at the camera's depth) and nothing changes with more range: backscatter saturates.
#[test]
fn backscatter_saturates_at_the_veiling_light() {
    // Attenuation strong enough that the seabed's own light is gone after 40 m (e^(−0.1·80)).
    let beta_d = [0.15, 0.12, 0.1];
    let beta_b = [0.4, 0.4, 0.4];
    let b_inf = [0.05, 0.1, 0.15];
    let camera_z = -1.0;
    let measure = |seabed_z: f64| {
        let scene = linear_sun_scene(
            seabed_z,
            WaterOptics::explicit(beta_d, beta_b, b_inf),
            vec![],
        );
        let frame = render_from(&scene, camera_z);
        let centre = Vector2::new(scene.camera.cx, scene.camera.cy);
        let rgb = rgb_at(&frame, &centre);
        (scene, rgb.map(f64::from))
    };
    // 40 m and 60 m of water below the camera: e^(−0.4·40) ≈ 1e-7.
    let (scene, near) = measure(camera_z - 40.0);
    let (_, far) = measure(camera_z - 60.0);
    for c in 0..3 {
        // The seabed's own light after 40 m: sun·albedo/π·e^(−β·(41 + 40)), below 0.1 DN.
        let sun_at_camera = scene.ambient.surface_irradiance * (-beta_d[c] * -camera_z).exp();
        let expected = 255.0
            * scene.sensor.exposure
            * scene.sensor.white_balance[c]
            * b_inf[c]
            * sun_at_camera;
        assert!(
            (near[c] - expected).abs() <= 1.0,
            "channel {c}: {} vs B∞ level {expected}",
            near[c]
        );
        assert!(
            (near[c] - far[c]).abs() <= 1.0,
            "channel {c}: {} at 40 m vs {} at 60 m",
            near[c],
            far[c]
        );
    }
}

fn render_from(scene: &Scene, camera_z: f64) -> RenderedFrame {
    renderer(scene)
        .render(&camera_down(0.0, 0.0, camera_z), 0)
        .unwrap_or_else(|e| panic!("{e}"))
}
