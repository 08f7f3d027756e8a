//! Each effect changes the image where, and only where, it should, and the id buffer still
//! gives every tag's visible pixels.

use nalgebra::Vector2;
use nekton_geom::{PinholeRadtan, Pose};

use super::{SEABED_Z, camera_down, clear_scene, renderer, tag_on_seabed};
use crate::effects::{AutoExposure, Caustics, MarineSnow, MotionBlur, Shot};
use crate::{RenderedFrame, Renderer, Scene};

fn camera() -> PinholeRadtan {
    PinholeRadtan::from_hfov(320, 240, 80.0, [-0.05, 0.01, 0.0, 0.0])
}

fn render(scene: &Scene, shot: &Shot) -> RenderedFrame {
    renderer(scene)
        .render_shot(shot)
        .unwrap_or_else(|e| panic!("{e}"))
}

fn snow() -> MarineSnow {
    MarineSnow {
        per_m3: 3000.0,
        diameter_m: [1e-3, 8e-3],
        slope: 2.5,
        albedo: 0.9,
        seed: 11,
    }
}

/// Pixels whose RGB differs between two frames.
fn changed(a: &RenderedFrame, b: &RenderedFrame) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for y in 0..a.rgb.height {
        for x in 0..a.rgb.width {
            if a.rgb.pixel(x, y) != b.rgb.pixel(x, y) {
                out.push((x, y));
            }
        }
    }
    out
}

#[test]
fn snow_pixels_are_where_the_particles_project_and_hide_tags_in_the_id_buffer() {
    let tag = tag_on_seabed(0, 3, 0.8, 0.0, 0.0, 0.0);
    let clean = clear_scene(camera(), vec![tag]);
    let mut snowy = clean.clone();
    snowy.effects.marine_snow = Some(snow());
    let pose = camera_down(0.0, 0.0, SEABED_Z + 3.0);
    let shot = Shot::still(pose, 0);
    let (a, b) = (render(&clean, &shot), render(&snowy, &shot));
    let particles = renderer(&snowy).snow_in_view(&pose);
    assert!(particles.len() > 100, "{} particles", particles.len());
    // Every particle's projection (distorted, as the labels project) with its drawn radius.
    let camera_from_world = pose.inverse();
    let projected: Vec<(Vector2<f64>, f64)> = particles
        .iter()
        .filter_map(|p| {
            let c = camera_from_world.transform_point(&p.centre);
            let uv = snowy.camera.project(&c)?;
            let radius = snowy.camera.fx * 0.5 * p.diameter_m / c.z;
            Some((uv, radius.max(crate::effects::SNOW_MIN_RADIUS_TEXELS)))
        })
        .collect();
    let diff = changed(&a, &b);
    assert!(diff.len() > 200, "{} pixels changed", diff.len());
    for &(x, y) in &diff {
        let centre = Vector2::new(f64::from(x) + 0.5, f64::from(y) + 0.5);
        assert!(
            projected
                .iter()
                .any(|(uv, r)| (uv - centre).norm() <= r + 1.5),
            "pixel ({x}, {y}) changed with no particle on it"
        );
    }
    // Every particle wider than three pixels changes the pixel at its centre.
    let mut big = 0;
    for (uv, r) in projected
        .iter()
        .filter(|(uv, r)| *r > 1.5 && uv.x > 2.0 && uv.y > 2.0 && uv.x < 318.0 && uv.y < 238.0)
    {
        big += 1;
        // Flooring a pixel position to its pixel is the intent.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let (x, y) = (uv.x as u32, uv.y as u32);
        assert!(
            diff.contains(&(x, y)),
            "a particle of radius {r:.1} px at {uv:?} left its pixel alone"
        );
    }
    assert!(big > 5, "{big} large particles");
    // The id buffer: snow only ever hides the tag (id to 0), never adds to it, and hides it only
    // where the image changed.
    let mut hidden = 0;
    for (k, (&ia, &ib)) in a.ids.data.iter().zip(&b.ids.data).enumerate() {
        if ia != ib {
            assert_eq!((ia, ib), (1, 0), "pixel {k}: id {ia} became {ib}");
            let k = u32::try_from(k).unwrap_or(u32::MAX);
            let (x, y) = (k % a.ids.width, k / a.ids.width);
            assert!(diff.contains(&(x, y)));
            hidden += 1;
        }
    }
    assert!(hidden > 0, "no tag pixel hidden by the snow");
}

#[test]
fn motion_blur_spreads_an_edge_over_speed_times_exposure_and_keeps_the_middle_ids() {
    // A 1 m tag 1.2 m below: cells of 20 px, the blur 8 px.
    let tag = tag_on_seabed(0, 3, 1.0, 0.0, 0.0, 0.0);
    let mut still_scene = clear_scene(camera(), vec![tag]);
    still_scene.lamp.power_w = 6.0;
    let (speed, exposure, altitude) = (1.0, 0.05, 1.2);
    let mut scene = still_scene.clone();
    scene.effects.motion_blur = Some(MotionBlur {
        exposure_s: exposure,
        samples: 9,
    });
    let at = |x: f64| camera_down(x, 0.0, SEABED_Z + altitude);
    // The camera moves along +x_W: the image's vertical axis (image top = +x_W).
    let path: Vec<Pose> = (0..9)
        .map(|k| at(speed * exposure * (f64::from(k) / 8.0 - 0.5)))
        .collect();
    let shot = Shot {
        world_from_camera: at(0.0),
        frame_index: 0,
        time_s: 0.0,
        exposure_path: path,
        metered_range_m: None,
    };
    let blurred = render(&scene, &shot);
    let still = render(&still_scene, &Shot::still(at(0.0), 0));
    assert_eq!(blurred.ids, still.ids, "ids are the middle pose's");
    // The sub-frames drawn: as many as keep successive ones within half a texel (8 px: all
    // 9), and 3 when the camera does not move.
    let r = renderer(&scene);
    assert_eq!(r.sub_frame_count(&shot), 9);
    let short = Shot {
        exposure_path: (0..9)
            .map(|k| at(0.3 * speed * exposure * (f64::from(k) / 8.0 - 0.5)))
            .collect(),
        ..shot
    };
    // 0.3 x 8 = 2.4 px: 5 half-texel steps need 6 sub-frames, rounded up to odd.
    assert_eq!(r.sub_frame_count(&short), 7);
    let resting = Shot {
        exposure_path: vec![at(0.0); 9],
        ..shot
    };
    assert_eq!(r.sub_frame_count(&resting), 3);
    // Down the image column through the tag's centre: the edge from the white ring (rows
    // 21-41) to the black border (rows 41-61), and the width over which the profile falls
    // from 5 % to 95 % of the way.
    let fall = |f: &RenderedFrame| -> f64 {
        let profile: Vec<f64> = (0..f.rgb.height)
            .map(|y| f64::from(f.rgb.pixel(160, y)[1]))
            .collect();
        let mean =
            |r: std::ops::Range<usize>| profile[r.clone()].iter().sum::<f64>() / r.len() as f64;
        let (white, black) = (mean(27..33), mean(49..55));
        assert!(white > black + 100.0, "ring {white}, border {black}");
        let crossing = |q: f64| {
            let v = white - q * (white - black);
            (27..55)
                .find(|&y| profile[y] <= v)
                .map_or(f64::NAN, |y| y as f64)
        };
        crossing(0.95) - crossing(0.05)
    };
    let blur_px = speed * exposure * camera().fy / (altitude - super::CLEARANCE_M);
    let (wide, sharp) = (fall(&blurred), fall(&still));
    assert!(sharp <= 2.0, "a still edge falls over {sharp} px");
    // A box blur of length L takes 0.9 L from 5 % to 95 %.
    assert!(
        (wide - 0.9 * blur_px).abs() <= 1.5,
        "the blurred edge falls over {wide} px, speed x exposure is {blur_px:.1} px"
    );
}

fn shallow_daylight(caustics: bool) -> Scene {
    let mut scene = clear_scene(camera(), vec![tag_on_seabed(0, 3, 0.3, 0.0, 0.0, 0.0)]);
    scene.water = crate::WaterOptics::jerlov(crate::Jerlov::IB);
    scene.lamp.power_w = 0.0;
    scene.sensor.exposure = 3.0;
    if caustics {
        scene.effects.caustics = Some(Caustics {
            sun_elevation_deg: 70.0,
            wave_amplitude_m: 0.02,
            wavelength_m: 1.0,
            seed: 3,
        });
    }
    scene
}

fn mean_abs_difference(a: &RenderedFrame, b: &RenderedFrame) -> f64 {
    let sum: f64 = a
        .rgb
        .data
        .iter()
        .zip(&b.rgb.data)
        .map(|(&x, &y)| (f64::from(x) - f64::from(y)).abs())
        .sum();
    sum / a.rgb.data.len() as f64
}

#[test]
fn caustics_move_with_time_come_from_the_sun_and_leave_the_ids_alone() {
    let pose = camera_down(0.0, 0.0, SEABED_Z + 2.0);
    let shot = |t: f64| Shot {
        time_s: t,
        ..Shot::still(pose, 0)
    };
    let plain = shallow_daylight(false);
    let lit = shallow_daylight(true);
    let (p0, p1) = (render(&plain, &shot(0.0)), render(&plain, &shot(0.5)));
    assert_eq!(p0, p1, "without caustics time changes nothing");
    let (c0, c1) = (render(&lit, &shot(0.0)), render(&lit, &shot(0.5)));
    let moved = mean_abs_difference(&c0, &c1);
    assert!(
        moved > 3.0,
        "caustics moved the image by {moved} DN in 0.5 s"
    );
    let contrast = mean_abs_difference(&c0, &p0);
    assert!(
        contrast > 3.0,
        "caustics changed the image by {contrast} DN"
    );
    assert_eq!(c0.ids, p0.ids);
    // At night (no sun) there is nothing to focus.
    let dark = |mut s: Scene| {
        s.ambient.surface_irradiance = 0.0;
        s.lamp.power_w = 50.0;
        s.sensor.exposure = 0.5;
        render(&s, &shot(0.0))
    };
    assert_eq!(dark(plain), dark(lit));
}

#[test]
fn fouled_cells_show_sediment_and_leave_the_id_buffer() {
    let pose = camera_down(0.0, 0.0, SEABED_Z + 1.5);
    let clean_tag = tag_on_seabed(0, 3, 0.4, 0.0, 0.0, 0.0);
    // The left two columns of the 10 x 10: one of the ring, one of the black border.
    let mut left = 0u128;
    for r in 0..10 {
        left |= 1 << (10 * r) | 1 << (10 * r + 1);
    }
    let fouled_tag = crate::TagQuad {
        fouled_cells: left,
        ..clean_tag
    };
    let a = render(
        &clear_scene(camera(), vec![clean_tag]),
        &Shot::still(pose, 0),
    );
    let b = render(
        &clear_scene(camera(), vec![fouled_tag]),
        &Shot::still(pose, 0),
    );
    let (na, nb) = (
        a.ids.landmark_pixel_counts()[&0],
        b.ids.landmark_pixel_counts()[&0],
    );
    // The black square is 8 x 8 cells; one of its columns is covered (the ring's is id 0 anyway).
    let expected = na as f64 * 7.0 / 8.0;
    assert!(
        (nb as f64 - expected).abs() < 0.02 * na as f64,
        "{nb} tag pixels with a column covered, {na} clean (expected {expected:.0})"
    );
    // Only the covered cells change.
    for (k, (&ia, &ib)) in a.ids.data.iter().zip(&b.ids.data).enumerate() {
        assert!(ia == ib || (ia == 1 && ib == 0), "pixel {k}: {ia} -> {ib}");
    }
    let diff = changed(&a, &b).len() as f64;
    let ring_and_border = na as f64 * (10.0 * 2.0) / 64.0;
    assert!(
        (diff - ring_and_border).abs() < 0.1 * ring_and_border,
        "{diff} pixels changed, two of ten columns are {ring_and_border:.0}"
    );
}

#[test]
fn auto_exposure_follows_the_lamps_return_and_amplifies_the_noise() {
    let mut scene = clear_scene(camera(), vec![]);
    scene.water = crate::WaterOptics::jerlov(crate::Jerlov::II);
    scene.ambient.surface_irradiance = 0.0;
    scene.sensor.noise_std = 2.0;
    scene.sensor.gamma = 1.0;
    let range = 4.0;
    let pose = camera_down(0.0, 0.0, SEABED_Z + range);
    let plain = render(&scene, &Shot::still(pose, 0));
    let mut auto = scene.clone();
    let ae = AutoExposure {
        reference_range_m: 2.0,
        max_gain: 8.0,
    };
    auto.effects.auto_exposure = Some(ae);
    let metered = |d: Option<f64>| Shot {
        metered_range_m: d,
        ..Shot::still(pose, 0)
    };
    // At the reference range the gain is 1: the same bytes.
    let at_reference = render(&auto, &metered(Some(2.0)));
    assert_eq!(at_reference, plain);
    let gained = render(&auto, &metered(Some(range)));
    let gain = ae.gain(range, scene.water.attenuation_per_m[1]);
    let centre = |f: &RenderedFrame| super::mean_channel(f, 1, [150, 170], [110, 130]);
    let ratio = centre(&gained) / centre(&plain);
    assert!(
        (ratio - gain).abs() < 0.05 * gain,
        "centre brightened {ratio:.2}x, the gain is {gain:.2}"
    );
    // The noise: pixel-to-pixel differences in a flat patch grow with the gain (read noise
    // times the gain, shot noise times its square root against the brighter signal).
    let roughness = |f: &RenderedFrame| {
        let mut s = 0.0;
        for y in 110..130 {
            for x in 150..170 {
                let d = f64::from(f.rgb.pixel(x, y)[1]) - f64::from(f.rgb.pixel(x + 1, y)[1]);
                s += d * d;
            }
        }
        (s / 400.0).sqrt()
    };
    assert!(roughness(&gained) > 1.5 * roughness(&plain));
}

#[test]
fn a_shot_needs_the_exposure_poses_its_scene_asks_for() {
    let mut scene = clear_scene(camera(), vec![]);
    scene.effects.motion_blur = Some(MotionBlur {
        exposure_s: 0.02,
        samples: 3,
    });
    let pose = camera_down(0.0, 0.0, SEABED_Z + 2.0);
    let err = renderer(&scene)
        .render_shot(&Shot::still(pose, 0))
        .expect_err("no exposure poses");
    assert!(err.to_string().contains("exposure poses"), "{err}");
    let bad = Scene {
        effects: crate::Effects {
            motion_blur: Some(MotionBlur {
                exposure_s: 0.02,
                samples: 4,
            }),
            ..crate::Effects::default()
        },
        ..scene
    };
    let err = Renderer::new(&bad).err().map(|e| e.to_string());
    assert!(
        err.as_deref()
            .is_some_and(|e| e.contains("motion_blur.samples")),
        "{err:?}"
    );
}
