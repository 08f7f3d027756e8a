//! Test helpers shared by the unit tests: a seeded Gaussian RNG, a test camera, and an
//! anti-aliased polygon rasteriser (no `rand` in this crate's dependencies).

use nalgebra::Vector2;
use nekton_geom::PinholeRadtan;

use crate::image::GrayImage;

/// SplitMix64 with Box–Muller: deterministic, seeded, good enough for Monte Carlo tests.
pub struct Rng(u64);

impl Rng {
    /// A generator with `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(f64::MIN_POSITIVE);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// The scenario's default camera (640x480, 80° hfov) with a realistic barrel lens.
pub fn test_camera() -> PinholeRadtan {
    PinholeRadtan::from_hfov(640, 480, 80.0, [-0.28, 0.08, 1e-3, -5e-4])
}

/// Supersampling factor per axis of [`render_polygon`].
const SUPERSAMPLE: u32 = 8;

/// A `width x height` image, white (255) outside the convex polygon `vertices` (Nekton
/// pixel coordinates, either winding) and black (0) inside, each pixel the area-weighted mean of
/// `SUPERSAMPLE²` samples.
pub fn render_polygon(width: u32, height: u32, vertices: &[Vector2<f64>]) -> GrayImage {
    let n = vertices.len();
    let inside = |p: Vector2<f64>| {
        let signs: Vec<f64> = (0..n)
            .map(|i| {
                let (a, b) = (vertices[i], vertices[(i + 1) % n]);
                (b - a).perp(&(p - a))
            })
            .collect();
        signs.iter().all(|s| *s >= 0.0) || signs.iter().all(|s| *s <= 0.0)
    };
    GrayImage::from_fn(width, height, |x, y| {
        let mut dark = 0u32;
        for sy in 0..SUPERSAMPLE {
            for sx in 0..SUPERSAMPLE {
                let s = f64::from(SUPERSAMPLE);
                let p = Vector2::new(
                    f64::from(x) + (f64::from(sx) + 0.5) / s,
                    f64::from(y) + (f64::from(sy) + 0.5) / s,
                );
                dark += u32::from(inside(p));
            }
        }
        let total = SUPERSAMPLE * SUPERSAMPLE;
        u8::try_from(255 * (total - dark) / total).unwrap()
    })
    .expect("non-empty test image")
}
