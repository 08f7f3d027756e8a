//! The baked seabed albedo: texels are the procedural albedo at their centres, mips are box
//! averages, and rendered frames keep the procedural texture's detail and brightness.

use nalgebra::Vector2;
use nekton_geom::PinholeRadtan;

use super::{SEABED_Z, camera_down, flat_seabed, renderer, sun_only_linear};
use crate::albedo::probe::{albedo_at, read_texture};
use crate::{RenderedFrame, Scene, SeabedTexture, Sensor, WaterOptics};

const TEXTURES: [SeabedTexture; 3] = [SeabedTexture::Sand, SeabedTexture::Rock, SeabedTexture::Mud];

/// A texel and the procedural albedo at its centre may differ by 8-bit rounding of two f32
/// evaluations of the same function at positions a few µm apart.
const TEXEL_TOL_DN: i32 = 1;
/// Share of texels allowed beyond `TEXEL_TOL_DN`: those within µm of a discontinuity of the
/// procedural texture (a Worley cell boundary of rock's gravel, a speck's on/off threshold).
const TEXEL_OUTLIERS: f64 = 0.01;

/// Gradient energy and mean brightness of the procedural per-fragment albedo (the renderer
/// before the bake, same scene, frame and seed: `frame_at_3m`), measured once:
/// `(fine, coarse, mean)` per texture, DN² and DN.
const PROCEDURAL: [(f64, f64, f64); 3] = [
    (8.06, 16.41, 90.30),
    (18.28, 27.60, 75.43),
    (6.29, 13.64, 73.19),
];
/// The baked texture's frames keep at least this share of the procedural gradient energy (its
/// fine detail is what a feature tracker locks onto); measured: 1.49 / 0.85 / 1.11 fine.
const DETAIL_KEPT: f64 = 0.75;
/// Mean brightness agrees with the procedural frames within this (relative).
const MEAN_TOL: f64 = 0.03;

fn small_scene(texture: SeabedTexture) -> Scene {
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
    let mut scene = Scene::new(camera, flat_seabed(1.5));
    scene.texture = texture;
    scene.texture_seed = 0x0123_4567_89ab_cdef;
    scene
}

fn channel_diff(a: [u8; 4], b: [u8; 4]) -> i32 {
    (0..3)
        .map(|c| (i32::from(a[c]) - i32::from(b[c])).abs())
        .max()
        .unwrap_or(0)
}

#[test]
fn baked_texels_are_the_procedural_albedo_at_their_centres() {
    for texture in TEXTURES {
        let scene = small_scene(texture);
        let r = renderer(&scene);
        let (gpu, albedo) = r.albedo_parts();
        let l = albedo.layout;
        let level0 = read_texture(gpu, &albedo.texture, 0, l.size);
        // A deterministic spread of texels, corners included.
        let mut texels = vec![(0, 0), (l.size[0] - 1, l.size[1] - 1)];
        let mut state = 7u64;
        while texels.len() < 500 {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            let v = (state >> 33) as u32;
            texels.push((v % l.size[0], (v / l.size[0]) % l.size[1]));
        }
        let at = |shift: f64| {
            let points: Vec<[f64; 2]> = texels
                .iter()
                .map(|&(i, j)| {
                    let [x, y] = l.texel_centre(i, j);
                    [x + shift * l.texel_m, y]
                })
                .collect();
            albedo_at(gpu, &scene, l.texel_m, &points)
        };
        let share_off = |probed: &[[u8; 4]]| {
            let off = texels
                .iter()
                .zip(probed)
                .filter(|&(&(i, j), p)| {
                    let baked = level0[(j * l.size[0] + i) as usize];
                    channel_diff(baked, *p) > TEXEL_TOL_DN
                })
                .count();
            off as f64 / texels.len() as f64
        };
        let centred = share_off(&at(0.0));
        assert!(
            centred <= TEXEL_OUTLIERS,
            "{texture:?}: {:.1}% of texels differ from the albedo at their centres",
            100.0 * centred
        );
        // The check can fail: half a texel off (the corner convention instead of the centre)
        // shows in many more texels than the outliers allowed (measured: 16% for the smooth mud).
        let shifted = share_off(&at(0.5));
        assert!(
            shifted > 10.0 * TEXEL_OUTLIERS,
            "{texture:?}: only {:.1}% of texels change half a texel away",
            100.0 * shifted
        );
    }
}

#[test]
fn each_mip_level_is_the_box_average_of_the_level_below() {
    let r = renderer(&small_scene(SeabedTexture::Rock));
    let (gpu, albedo) = r.albedo_parts();
    let l = albedo.layout;
    assert_eq!(l.mip_levels, crate::albedo::ALBEDO_MIP_LEVELS);
    let mut finer = read_texture(gpu, &albedo.texture, 0, l.size);
    for level in 1..l.mip_levels {
        let size = l.size.map(|n| n >> level);
        let fine_width = 2 * size[0] as usize;
        assert_eq!(
            finer.len(),
            fine_width * 2 * size[1] as usize,
            "level {level}"
        );
        let coarse = read_texture(gpu, &albedo.texture, level, size);
        for j in 0..size[1] as usize {
            for i in 0..size[0] as usize {
                let got = coarse[j * size[0] as usize + i];
                for c in 0..4 {
                    let sum: u32 = [(0, 0), (1, 0), (0, 1), (1, 1)]
                        .iter()
                        .map(|(di, dj)| u32::from(finer[(2 * j + dj) * fine_width + 2 * i + di][c]))
                        .sum();
                    let mean = f64::from(sum) / 4.0;
                    // Rounding to 8 bits: half a DN, plus float slack.
                    assert!(
                        (f64::from(got[c]) - mean).abs() <= 0.51,
                        "level {level} texel ({i}, {j}) channel {c}: {} vs mean {mean}",
                        got[c]
                    );
                }
            }
        }
        finer = coarse;
    }
    // The coarsest level is still the seabed (brown-grey rock), not a cleared target.
    let mean = finer.iter().map(|p| f64::from(p[1])).sum::<f64>() / finer.len() as f64;
    assert!(mean > 60.0, "green of the coarsest level {mean}");
}

/// Mean squared difference of horizontally and vertically adjacent grey values (mean of R, G,
/// B) over the central half of the image, DN²: at full resolution and over 2x2-averaged pixels.
fn gradient_energy(frame: &RenderedFrame) -> (f64, f64) {
    let (w, h) = (frame.rgb.width, frame.rgb.height);
    let grey = |x: u32, y: u32| {
        let [r, g, b] = frame.rgb.pixel(x, y);
        (f64::from(r) + f64::from(g) + f64::from(b)) / 3.0
    };
    let coarse = |x: u32, y: u32| {
        let (x, y) = (2 * x, 2 * y);
        (grey(x, y) + grey(x + 1, y) + grey(x, y + 1) + grey(x + 1, y + 1)) / 4.0
    };
    let energy = |f: &dyn Fn(u32, u32) -> f64, scale: u32| {
        let (x0, x1, y0, y1) = (
            w / 4 / scale,
            3 * w / 4 / scale,
            h / 4 / scale,
            3 * h / 4 / scale,
        );
        let mut sum = 0.0;
        for y in y0..y1 {
            for x in x0..x1 {
                sum += (f(x + 1, y) - f(x, y)).powi(2) + (f(x, y + 1) - f(x, y)).powi(2);
            }
        }
        sum / f64::from((x1 - x0) * (y1 - y0))
    };
    (energy(&grey, 1), energy(&coarse, 2))
}

/// A noiseless frame of a flat seabed from 3 m (Jerlov II, lamp and sun).
fn frame_at_3m(texture: SeabedTexture) -> RenderedFrame {
    let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
    let mut scene = Scene::new(camera, flat_seabed(8.0));
    scene.texture = texture;
    scene.texture_seed = 5;
    scene.sensor = Sensor {
        noise_std: 0.0,
        ..Sensor::default()
    };
    renderer(&scene)
        .render(&camera_down(0.3, -0.2, SEABED_Z + 3.0), 0)
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn seabed_detail_and_brightness_at_3m_match_the_procedural_texture() {
    for (texture, (fine0, coarse0, mean0)) in TEXTURES.into_iter().zip(PROCEDURAL) {
        let frame = frame_at_3m(texture);
        let (fine, coarse) = gradient_energy(&frame);
        let data = &frame.rgb.data;
        let mean = data.iter().map(|&v| f64::from(v)).sum::<f64>() / data.len() as f64;
        assert!(
            fine >= DETAIL_KEPT * fine0 && coarse >= DETAIL_KEPT * coarse0,
            "{texture:?}: gradient energy {fine:.2} / {coarse:.2} DN² vs procedural {fine0} / {coarse0}"
        );
        assert!(
            (mean / mean0 - 1.0).abs() <= MEAN_TOL,
            "{texture:?}: mean {mean:.2} DN vs procedural {mean0}"
        );
    }
}

/// Bilinear interpolation of a level-0 texture (`size` texels, RGBA rows) at continuous texel
/// coordinates `(u, v)` (texel `(i, j)` covers `[i, i + 1) x [j, j + 1)`), channel `c`, in [0, 1].
fn bilinear(texels: &[[u8; 4]], size: [u32; 2], u: f64, v: f64, c: usize) -> f64 {
    let (x, y) = (u - 0.5, v - 0.5);
    let (i, j) = (x.floor(), y.floor());
    let (fx, fy) = (x - i, y - j);
    // Texel indices, clamped to the texture: flooring is the intent.
    #[allow(clippy::cast_possible_truncation)]
    let at = |di: f64, dj: f64| {
        let ii = (i + di).clamp(0.0, f64::from(size[0] - 1)) as usize;
        let jj = (j + dj).clamp(0.0, f64::from(size[1] - 1)) as usize;
        f64::from(texels[jj * size[0] as usize + ii][c]) / 255.0
    };
    (1.0 - fy) * ((1.0 - fx) * at(0.0, 0.0) + fx * at(1.0, 0.0))
        + fy * ((1.0 - fx) * at(0.0, 1.0) + fx * at(1.0, 1.0))
}

/// Clear water, no lamp, linear tone curve, no noise: each pixel of a flat seabed seen from
/// 1 m (where the texture is magnified: level 0 only) is exposure · albedo/π · sun ·
/// vignetting, with the albedo interpolated from the baked texels at the point the pixel sees.
#[test]
fn flat_seabed_without_lamp_or_water_is_the_baked_albedo_times_sun() {
    let camera = PinholeRadtan::from_hfov(320, 240, 80.0, [0.0; 4]);
    let mut scene = Scene::new(camera, flat_seabed(3.0));
    scene.texture = SeabedTexture::Rock;
    scene.texture_seed = 9;
    scene.water = WaterOptics::clear();
    sun_only_linear(&mut scene, 4.0, [1.0; 3]);
    let mut r = renderer(&scene);
    let pose = camera_down(0.2, 0.1, SEABED_Z + 1.0);
    let frame = r.render(&pose, 0).unwrap_or_else(|e| panic!("{e}"));
    let (gpu, albedo) = r.albedo_parts();
    let l = albedo.layout;
    let level0 = read_texture(gpu, &albedo.texture, 0, l.size);
    let (mut worst, mut spread) = (0.0f64, Vec::new());
    for j in 100..140 {
        for i in 140..180 {
            let px = Vector2::new(f64::from(i) + 0.5, f64::from(j) + 0.5);
            let ray = pose.transform_vector(&camera.unproject(&px).expect("undistorts"));
            let t = (SEABED_Z - pose.translation.z) / ray.z;
            let point = pose.translation + ray * t;
            let u = (point.x - l.origin[0]) / l.texel_m;
            let v = (point.y - l.origin[1]) / l.texel_m;
            let xn = (px - Vector2::new(camera.cx, camera.cy)) / camera.fx;
            let vignette = (1.0 + xn.norm_squared()).powf(-1.5);
            let rgb = frame.rgb.pixel(i, j);
            for (c, &got) in rgb.iter().enumerate() {
                let a = bilinear(&level0, l.size, u, v, c);
                let expected = 255.0 * 0.5 * a / std::f64::consts::PI * 4.0 * vignette;
                worst = worst.max((f64::from(got) - expected).abs());
                spread.push(expected);
            }
        }
    }
    // Quantisation of the output (±0.5 DN) and of the bilinear weights (lavapipe: 8 bits), the
    // f16 intermediate (±0.1%).
    assert!(worst <= 1.5, "a pixel is {worst} DN off albedo × sun");
    // Not vacuous: the patch has texture to get wrong.
    let (lo, hi) = spread
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi - lo > 30.0, "expected values span only {lo}..{hi} DN");
}
