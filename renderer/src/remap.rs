//! The camera model's share of the renderer: the scene pass projects vertices through the radtan
//! distortion itself (`scene.wgsl`, the formula of `PinholeRadtan::distort`); this module gives
//! it where the radial term stops being monotonic, and computes on the CPU, per output pixel,
//! the ray that `PinholeRadtan::undistort_pixel` assigns to its centre: its vignetting factor,
//! whether it undistorts at all, and the undistorted ("wide") pinhole image bounding every ray,
//! which the seabed tiles are culled against.

use nalgebra::Vector2;
use nekton_geom::PinholeRadtan;

use crate::RenderError;

/// Border kept around the undistorted footprint of the output image, in output pixels: room for
/// bilinear taps and for the supersampling footprint of edge pixels.
const MARGIN_PX: f64 = 2.0;

/// The undistorted ("wide") render target and the per-output-pixel lookup table into it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct RemapLayout {
    /// Wide image size, texels.
    pub wide_size: [u32; 2],
    /// Intrinsics of the wide pinhole `[fx, fy, cx, cy]`, in wide texels.
    pub wide_intrinsics: [f64; 4],
    /// Largest `r²` (normalised) up to which the radial term `1 + k1 r² + k2 r⁴` stays positive
    /// and increasing in `r` (capped at [`R2_CAP`]); the scene pass holds it there beyond.
    pub radial_r2_max: f64,
    /// Per output pixel (row-major): `[x, y]` in wide texels (for checks; the shaders read
    /// only the last two) (continuous convention: texel
    /// `(i, j)` covers `[i, i+1) x [j, j+1)`), the vignetting factor `cos^k θ`, and `1` where
    /// undistortion succeeded (`0`: the pixel is drawn black with id 0).
    pub lut: Vec<[f32; 4]>,
}

impl RemapLayout {
    /// The layout for `camera` at `supersample` texels per output pixel, with vignetting
    /// `cos^vignetting_exponent` of the ray angle; fails if the wide image would exceed
    /// `max_texture_side` texels or no pixel undistorts.
    pub fn new(
        camera: &PinholeRadtan,
        supersample: u32,
        vignetting_exponent: f64,
        max_texture_side: u32,
    ) -> Result<Self, RenderError> {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut ideal: Vec<Option<Vector2<f64>>> = Vec::with_capacity(w * h);
        let (mut lo, mut hi) = (Vector2::repeat(f64::MAX), Vector2::repeat(f64::MIN));
        for j in 0..h {
            for i in 0..w {
                let centre = Vector2::new(i as f64 + 0.5, j as f64 + 0.5);
                let u = camera.undistort_pixel(&centre);
                if let Some(u) = u {
                    lo = lo.inf(&u);
                    hi = hi.sup(&u);
                }
                ideal.push(u);
            }
        }
        if lo.x > hi.x {
            return Err(RenderError::Scene(
                "camera: no output pixel undistorts (distortion folds over)".to_owned(),
            ));
        }
        let s = f64::from(supersample);
        let origin = (lo - Vector2::repeat(MARGIN_PX)).map(f64::floor);
        let extent = (hi + Vector2::repeat(MARGIN_PX) - origin) * s;
        // Whole texels of a positive extent; one past u32::MAX saturates, far beyond any
        // adapter's max_texture_side, and fails the check below as it should.
        #[allow(clippy::cast_possible_truncation)]
        let wide_size = [extent.x.ceil() as u32, extent.y.ceil() as u32];
        if wide_size.iter().any(|&n| n > max_texture_side) {
            return Err(RenderError::Scene(format!(
                "camera: the undistorted image at supersample {supersample} needs {}x{} texels, more than the adapter's {max_texture_side}",
                wide_size[0], wide_size[1]
            )));
        }
        let wide_intrinsics = [
            camera.fx * s,
            camera.fy * s,
            (camera.cx - origin.x) * s,
            (camera.cy - origin.y) * s,
        ];
        let lut = ideal
            .iter()
            .map(|u| match u {
                Some(u) => {
                    let wide = (u - origin) * s;
                    let xn =
                        Vector2::new((u.x - camera.cx) / camera.fx, (u.y - camera.cy) / camera.fy);
                    let cos_theta = 1.0 / (1.0 + xn.norm_squared()).sqrt();
                    let vignette = cos_theta.powf(vignetting_exponent);
                    [wide.x, wide.y, vignette, 1.0].map(crate::cast::gpu_f32)
                }
                None => [0.0, 0.0, 0.0, 0.0],
            })
            .collect();
        let radial_r2_max = first_positive_root(1.0, camera.k1, camera.k2)
            .min(first_positive_root(1.0, 3.0 * camera.k1, 5.0 * camera.k2))
            .min(R2_CAP);
        Ok(Self {
            wide_size,
            wide_intrinsics,
            radial_r2_max,
            lut,
        })
    }
}

impl RemapLayout {
    /// Per output pixel, what the remap shader reads: the vignetting factor, or -1 where the
    /// pixel centre does not undistort.
    pub fn vignetting(&self) -> Vec<f32> {
        self.lut
            .iter()
            .map(|e| if e[3] > 0.5 { e[2] } else { -1.0 })
            .collect()
    }
}

/// Cap of [`RemapLayout::radial_r2_max`]: `r = 10`, 84° off axis.
pub(crate) const R2_CAP: f64 = 100.0;

/// Smallest root `q > 0` of `c0 + c1 q + c2 q²` (`c0 > 0`), or infinity.
fn first_positive_root(c0: f64, c1: f64, c2: f64) -> f64 {
    let roots = if c2 == 0.0 {
        vec![-c0 / c1]
    } else {
        let disc = c1 * c1 - 4.0 * c2 * c0;
        if disc < 0.0 {
            vec![]
        } else {
            let s = disc.sqrt();
            vec![(-c1 - s) / (2.0 * c2), (-c1 + s) / (2.0 * c2)]
        }
    };
    roots
        .into_iter()
        .filter(|q| q.is_finite() && *q > 0.0)
        .fold(f64::INFINITY, f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lut_points_at_the_ideal_pixel_of_each_ray() {
        let camera = PinholeRadtan::from_hfov(64, 48, 80.0, [-0.2, 0.05, 0.001, -0.002]);
        let layout = RemapLayout::new(&camera, 2, 3.0, 8192).expect("layout");
        let [fx, fy, cx, cy] = layout.wide_intrinsics;
        for (k, e) in layout.lut.iter().enumerate() {
            let (i, j) = ((k % 64) as f64 + 0.5, (k / 64) as f64 + 0.5);
            assert_eq!(e[3], 1.0);
            // The wide pinhole sees the ray of output pixel (i, j) at the LUT's texel.
            let ray = camera.unproject(&Vector2::new(i, j)).expect("undistorts");
            let wide = Vector2::new(fx * ray.x + cx, fy * ray.y + cy);
            assert!((wide.x - f64::from(e[0])).abs() < 1e-3, "pixel {k}");
            assert!((wide.y - f64::from(e[1])).abs() < 1e-3, "pixel {k}");
            assert!(e[0] > 0.0 && e[1] > 0.0);
            assert!(f64::from(e[0]) < f64::from(layout.wide_size[0]));
            assert!(f64::from(e[1]) < f64::from(layout.wide_size[1]));
            assert!(e[2] > 0.0 && e[2] <= 1.0);
        }
        assert_eq!(
            layout.vignetting(),
            layout.lut.iter().map(|e| e[2]).collect::<Vec<_>>()
        );
    }

    #[test]
    fn pixels_that_do_not_undistort_read_minus_one() {
        // Strong barrel: past r² = 1 / 0.6 the radial term folds, and the corners do not
        // undistort.
        let camera = PinholeRadtan::from_hfov(64, 48, 110.0, [-0.2, 0.0, 0.0, 0.0]);
        let layout = RemapLayout::new(&camera, 1, 3.0, 8192).expect("layout");
        let v = layout.vignetting();
        assert_eq!(v[0], -1.0, "corner");
        assert!(v[24 * 64 + 32] > 0.99, "centre");
        for (e, v) in layout.lut.iter().zip(&v) {
            assert_eq!(e[3] > 0.5, *v >= 0.0);
        }
    }

    #[test]
    fn radial_limit_is_where_the_distortion_stops_unfolding() {
        // Barrel with no k2: 1 + 3 k1 r² reaches 0 first, at r² = -1 / (3 k1).
        let camera = PinholeRadtan::from_hfov(64, 48, 80.0, [-0.2, 0.0, 0.0, 0.0]);
        let layout = RemapLayout::new(&camera, 1, 3.0, 8192).expect("layout");
        assert!((layout.radial_r2_max - 1.0 / 0.6).abs() < 1e-12);
        // k1 < 0 < k2 with 9 k1² < 20 k2: never folds, so the cap.
        let camera = PinholeRadtan::from_hfov(64, 48, 80.0, [-0.05, 0.01, 0.0, 0.0]);
        let layout = RemapLayout::new(&camera, 1, 3.0, 8192).expect("layout");
        assert_eq!(layout.radial_r2_max, R2_CAP);
        // At the limit found, the derivative term is 0 (a root, not a stray value).
        let (k1, k2) = (-0.3, 0.02);
        let camera = PinholeRadtan::from_hfov(64, 48, 60.0, [k1, k2, 0.0, 0.0]);
        let q = RemapLayout::new(&camera, 1, 3.0, 8192)
            .expect("layout")
            .radial_r2_max;
        assert!((1.0 + 3.0 * k1 * q + 5.0 * k2 * q * q).abs() < 1e-9);
        assert!(1.0 + k1 * q + k2 * q * q > 0.0);
    }

    #[test]
    fn oversized_targets_are_an_error() {
        let camera = PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]);
        assert!(RemapLayout::new(&camera, 4, 3.0, 2048).is_err());
    }
}
