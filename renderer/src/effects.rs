//! What makes real seabed imagery harder than clean water, each off unless the scene asks for
//! it ([`Effects`]; fouling is per tag, [`crate::TagQuad::fouled_cells`]):
//!
//! - **marine snow** ([`MarineSnow`]): aggregates suspended in the water column between the
//!   camera and the seabed, fixed in the water (world frame) so that they stream past a moving
//!   camera, lit by the lamp and the sun and seen through the water like everything else
//!   (`shade` in `scene.wgsl`). Each is a disc facing the camera; one smaller than
//!   [`SNOW_MIN_RADIUS_TEXELS`] is drawn at that radius with the coverage of its true size
//!   (alpha), so its light is kept. Opaque ones write id 0, so the labels' `visible_fraction`
//!   counts the tag pixels they hide.
//! - **motion blur** ([`MotionBlur`]): the scene pass drawn at `samples` camera poses spread
//!   over the exposure (the caller's sub-frame poses from the trajectory, [`crate::Shot`]) and
//!   averaged before the sensor; the id buffer is the middle pose's, the frame's timestamp.
//! - **caustics** ([`Caustics`]): sunlight focused by surface waves, a moving pattern on the
//!   seabed and the tags from the refraction of a small-slope wave field.
//! - **auto-exposure** ([`AutoExposure`]): a gain that follows the lamp's return from the
//!   metered seabed range, with the read and shot noise that gain amplifies.

use nalgebra::Vector3;
use nekton_geom::Pose;

/// Particles whose disc would project smaller than this radius (scene texels) are drawn at it,
/// with alpha = (true radius / drawn radius)².
pub const SNOW_MIN_RADIUS_TEXELS: f64 = 0.75;
/// Particles projecting to less than this diameter (scene texels) are left out: their light is
/// far below one digital number of noise.
pub const SNOW_MIN_DIAMETER_TEXELS: f64 = 0.25;
/// Nearest particles drawn, metres from the camera (the camera's own port and lamp housing).
pub const SNOW_NEAR_M: f64 = 0.15;
/// Side of the cubic cells the water column is divided into to place the particles, metres.
const SNOW_CELL_M: f64 = 0.25;
/// Logarithmic size classes the spectrum is split into, each with its own reach.
const SNOW_SIZE_CLASSES: usize = 6;
/// Refractive index of sea water.
pub const WATER_REFRACTIVE_INDEX: f64 = 1.34;
/// Wave components of the caustics' surface: (direction offset, rad; wavelength and amplitude
/// relative to the dominant wave's).
const CAUSTIC_WAVES: [(f64, f64, f64); 4] = [
    (0.0, 1.0, 0.5),
    (0.45, 0.71, 0.3),
    (-0.35, 0.53, 0.25),
    (1.2, 1.37, 0.2),
];

/// Marine snow: aggregates of detritus (Alldredge & Silver, "Characteristics, dynamics and
/// significance of marine snow", Prog. Oceanogr. 20, 1988: aggregates of 0.5 mm and larger,
/// from below one to over a hundred per litre) with a power-law number size spectrum
/// `n(D) ∝ D^(−slope)` (Jackson et al., Deep-Sea Res. I 44, 1997, measure slopes of 2–4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarineSnow {
    /// Particles per cubic metre with a diameter in `diameter_m`.
    pub per_m3: f64,
    /// Smallest and largest diameter, metres.
    pub diameter_m: [f64; 2],
    /// Exponent of the number size spectrum (> 1).
    pub slope: f64,
    /// Reflectance of a particle, in (0, 1].
    pub albedo: f64,
    /// Seed of the particle field (independent of the image noise).
    pub seed: u64,
}

/// Motion blur: the exposure integrated over the camera's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionBlur {
    /// Exposure time, seconds (the caller spreads the sub-frame poses over it).
    pub exposure_s: f64,
    /// Poses the exposure is sampled at, odd (the middle one is the frame's), 3..=15.
    pub samples: u32,
}

/// Sunlight caustics: a surface wave field of four sinusoids around a dominant wave; the
/// refracted sunlight focuses where the surface curves, with intensity `1 / |det J|` of the
/// map from the surface to the seabed (`J = I + L (1 − 1/n) H`, `H` the surface height's
/// Hessian, `L` the refracted ray's length in the water), the focus softened by the sun's disc
/// and the diffuse part of the light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Caustics {
    /// Sun elevation above the horizon, degrees (90 = overhead).
    pub sun_elevation_deg: f64,
    /// Amplitude of the dominant surface wave, metres.
    pub wave_amplitude_m: f64,
    /// Wavelength of the dominant surface wave, metres.
    pub wavelength_m: f64,
    /// Seed of the wave directions and phases.
    pub seed: u64,
}

/// Auto-exposure that follows the lamp's return: at metered range `d` the gain over the
/// sensor's exposure is `(d/d0)² · exp(2 β_g (d − d0))` (the lamp's fall-off out and back in
/// the green channel), clamped to `[1 / max_gain, max_gain]`. The gain amplifies the signal,
/// the read noise (above a gain of 1) and the shot noise with it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoExposure {
    /// Range at which the gain is 1, metres.
    pub reference_range_m: f64,
    /// Largest gain (and inverse of the smallest), ≥ 1.
    pub max_gain: f64,
}

impl AutoExposure {
    /// The gain at metered range `range_m` in water of green attenuation `beta_green`.
    pub fn gain(&self, range_m: f64, beta_green: f64) -> f64 {
        let d0 = self.reference_range_m;
        let g = (range_m / d0).powi(2) * (2.0 * beta_green * (range_m - d0)).exp();
        g.clamp(1.0 / self.max_gain, self.max_gain)
    }
}

/// The scene's effects; [`Effects::default`] is clean water.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Effects {
    /// Marine snow.
    pub marine_snow: Option<MarineSnow>,
    /// Motion blur.
    pub motion_blur: Option<MotionBlur>,
    /// Caustics.
    pub caustics: Option<Caustics>,
    /// Auto-exposure.
    pub auto_exposure: Option<AutoExposure>,
}

impl Effects {
    /// Checks the parameters; the error names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {v}: must be finite and > 0"))
            }
        };
        if let Some(s) = &self.marine_snow {
            if !(s.per_m3.is_finite() && s.per_m3 >= 0.0 && s.per_m3 <= 1e6) {
                return Err(format!(
                    "marine_snow.per_m3 = {}: must be in [0, 1e6]",
                    s.per_m3
                ));
            }
            let [lo, hi] = s.diameter_m;
            if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 0.05) {
                return Err(format!(
                    "marine_snow.diameter = {:?}: must be 0 < min <= max <= 50 mm",
                    s.diameter_m
                ));
            }
            if !(s.slope.is_finite() && s.slope > 1.0 && s.slope <= 6.0) {
                return Err(format!(
                    "marine_snow.slope = {}: must be in (1, 6]",
                    s.slope
                ));
            }
            if !(s.albedo.is_finite() && s.albedo > 0.0 && s.albedo <= 1.0) {
                return Err(format!(
                    "marine_snow.albedo = {}: must be in (0, 1]",
                    s.albedo
                ));
            }
        }
        if let Some(b) = &self.motion_blur {
            positive("motion_blur.exposure_s", b.exposure_s)?;
            if !(3..=15).contains(&b.samples) || b.samples % 2 == 0 {
                return Err(format!(
                    "motion_blur.samples = {}: must be odd, in 3..=15",
                    b.samples
                ));
            }
        }
        if let Some(c) = &self.caustics {
            if !(c.sun_elevation_deg.is_finite()
                && c.sun_elevation_deg >= 10.0
                && c.sun_elevation_deg <= 90.0)
            {
                return Err(format!(
                    "caustics.sun_elevation_deg = {}: must be in [10, 90]",
                    c.sun_elevation_deg
                ));
            }
            positive("caustics.wavelength_m", c.wavelength_m)?;
            if !(c.wave_amplitude_m.is_finite()
                && c.wave_amplitude_m >= 0.0
                && c.wave_amplitude_m <= 0.1 * c.wavelength_m)
            {
                return Err(format!(
                    "caustics.wave_amplitude_m = {}: must be in [0, wavelength / 10]",
                    c.wave_amplitude_m
                ));
            }
        }
        if let Some(a) = &self.auto_exposure {
            positive("auto_exposure.reference_range_m", a.reference_range_m)?;
            if !(a.max_gain.is_finite() && (1.0..=64.0).contains(&a.max_gain)) {
                return Err(format!(
                    "auto_exposure.max_gain = {}: must be in [1, 64]",
                    a.max_gain
                ));
            }
        }
        Ok(())
    }
}

/// One frame to render.
#[derive(Debug, Clone, PartialEq)]
pub struct Shot {
    /// T_W_C at the frame's timestamp (the id buffer's and the labels' pose).
    pub world_from_camera: Pose,
    /// Selects the noise stream.
    pub frame_index: u64,
    /// Mission time, seconds (the caustics move with it).
    pub time_s: f64,
    /// With motion blur: `samples` camera poses evenly over the exposure, the middle one
    /// `world_from_camera`. Empty: the exposure is instantaneous.
    pub exposure_path: Vec<Pose>,
    /// Range from the camera to the seabed along its axis that the auto-exposure meters,
    /// metres (`None`: gain 1).
    pub metered_range_m: Option<f64>,
}

impl Shot {
    /// An instantaneous frame at time 0 with no metering.
    pub fn still(world_from_camera: Pose, frame_index: u64) -> Self {
        Self {
            world_from_camera,
            frame_index,
            time_s: 0.0,
            exposure_path: Vec::new(),
            metered_range_m: None,
        }
    }
}

impl From<(Pose, u64)> for Shot {
    fn from((pose, index): (Pose, u64)) -> Self {
        Self::still(pose, index)
    }
}

/// One marine-snow particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    /// Centre in W, metres.
    pub centre: Vector3<f64>,
    /// Diameter, metres.
    pub diameter_m: f64,
}

/// SplitMix64: the particle field's hash stream.
struct Mix(u64);

impl Mix {
    fn new(seed: u64, key: [i64; 4]) -> Self {
        let mut m = Self(seed);
        for k in key {
            m.0 ^= k.cast_unsigned().wrapping_mul(0x9e37_79b9_7f4a_7c15);
            m.next();
        }
        m
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A Poisson count of mean `mean` (Knuth's product below 30, a rounded normal above).
    fn poisson(&mut self, mean: f64) -> u64 {
        if mean < 30.0 {
            let limit = (-mean).exp();
            let mut p = self.unit();
            let mut k = 0;
            while p > limit {
                p *= self.unit();
                k += 1;
            }
            return k;
        }
        let (u, v) = (1.0 - self.unit(), self.unit());
        let gauss = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
        // A count: the rounded, non-negative value is the intent.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let k = (mean + mean.sqrt() * gauss).round().max(0.0) as u64;
        k
    }
}

/// The inverse CDF of the truncated power law `D^(−slope)` on `[lo, hi]` at `u ∈ [0, 1)`.
fn power_law(lo: f64, hi: f64, slope: f64, u: f64) -> f64 {
    let e = 1.0 - slope;
    (lo.powf(e) + u * (hi.powf(e) - lo.powf(e))).powf(1.0 / e)
}

impl MarineSnow {
    /// Share of the particles with a diameter in `[a, b] ⊂ diameter_m`.
    fn share(&self, a: f64, b: f64) -> f64 {
        let [lo, hi] = self.diameter_m;
        let e = 1.0 - self.slope;
        (b.powf(e) - a.powf(e)) / (hi.powf(e) - lo.powf(e))
    }

    /// The particles in view of a camera at `world_from_camera` whose undistorted (wide)
    /// pinhole image has intrinsics `[fx, fy, cx, cy]` and size `size` (texels), with `margin`
    /// texels around it, that project at least [`SNOW_MIN_DIAMETER_TEXELS`] wide and lie beyond
    /// [`SNOW_NEAR_M`], above `floor_z` (the seabed's lowest point: nothing below it is seen).
    /// Each size class is placed in its own cells up to the range at which its largest
    /// particles still project that wide, so the field is the same whatever the pose (fixed in
    /// the water) and the work grows with the volume in view, not with the scene.
    pub fn particles_in_view(
        &self,
        world_from_camera: &Pose,
        intrinsics: [f64; 4],
        size: [f64; 2],
        margin: f64,
        floor_z: f64,
    ) -> Vec<Particle> {
        let [fx, fy, cx, cy] = intrinsics;
        let camera_from_world = world_from_camera.inverse();
        let [lo, hi] = self.diameter_m;
        let mut out = Vec::new();
        if self.per_m3 <= 0.0 {
            return out;
        }
        let cell_volume = SNOW_CELL_M.powi(3);
        let classes = if hi > lo { SNOW_SIZE_CLASSES } else { 1 };
        for class in 0..classes {
            let at = |k: usize| lo * (hi / lo).powf(k as f64 / classes as f64);
            let (a, b) = (at(class), at(class + 1));
            let mean = self.per_m3 * self.share(a, b) * cell_volume;
            let reach = fx.min(fy) * b / SNOW_MIN_DIAMETER_TEXELS;
            // The box around the camera frustum out to `reach`.
            let corners = [
                (-margin, -margin),
                (size[0] + margin, -margin),
                (-margin, size[1] + margin),
                (size[0] + margin, size[1] + margin),
            ];
            let mut min = world_from_camera.translation;
            let mut max = min;
            for (u, v) in corners {
                let ray = Vector3::new((u - cx) / fx, (v - cy) / fy, 1.0) * reach;
                let p = world_from_camera.transform_point(&ray);
                min = min.inf(&p);
                max = max.sup(&p);
            }
            min.z = min.z.max(floor_z);
            if min.z > max.z {
                continue;
            }
            // Cell indices of a bounded box: flooring is the intent.
            #[allow(clippy::cast_possible_truncation)]
            let cell = |v: f64| (v / SNOW_CELL_M).floor() as i64;
            // A cell is searched only if it may reach into the frustum: its centre within its
            // half-diagonal of each side plane and of the near and far depths.
            let slopes = [
                (-margin - cx) / fx,
                (size[0] + margin - cx) / fx,
                (-margin - cy) / fy,
                (size[1] + margin - cy) / fy,
            ];
            let norms = slopes.map(|a| (1.0 + a * a).sqrt());
            let half_diagonal = 0.5 * 3f64.sqrt() * SNOW_CELL_M;
            let may_reach = |c: &Vector3<f64>| {
                let p = camera_from_world.transform_point(c);
                let r = half_diagonal;
                p.z + r >= SNOW_NEAR_M
                    && p.z - r <= reach
                    && (slopes[0] * p.z - p.x) / norms[0] <= r
                    && (p.x - slopes[1] * p.z) / norms[1] <= r
                    && (slopes[2] * p.z - p.y) / norms[2] <= r
                    && (p.y - slopes[3] * p.z) / norms[3] <= r
            };
            for iz in cell(min.z)..=cell(max.z) {
                for iy in cell(min.y)..=cell(max.y) {
                    for ix in cell(min.x)..=cell(max.x) {
                        let centre =
                            Vector3::new(ix as f64 + 0.5, iy as f64 + 0.5, iz as f64 + 0.5)
                                * SNOW_CELL_M;
                        if !may_reach(&centre) {
                            continue;
                        }
                        let mut rng = Mix::new(self.seed, [class as i64, ix, iy, iz]);
                        for _ in 0..rng.poisson(mean) {
                            let centre = Vector3::new(
                                (ix as f64 + rng.unit()) * SNOW_CELL_M,
                                (iy as f64 + rng.unit()) * SNOW_CELL_M,
                                (iz as f64 + rng.unit()) * SNOW_CELL_M,
                            );
                            let diameter_m = power_law(a, b, self.slope, rng.unit());
                            let p = camera_from_world.transform_point(&centre);
                            if centre.z < floor_z
                                || p.z < SNOW_NEAR_M
                                || fx.min(fy) * diameter_m / p.z < SNOW_MIN_DIAMETER_TEXELS
                            {
                                continue;
                            }
                            let (u, v) = (fx * p.x / p.z + cx, fy * p.y / p.z + cy);
                            if u < -margin
                                || v < -margin
                                || u > size[0] + margin
                                || v > size[1] + margin
                            {
                                continue;
                            }
                            out.push(Particle { centre, diameter_m });
                        }
                    }
                }
            }
        }
        out
    }
}

/// The caustics' wave components at time `t_s`: `[kx, ky, amplitude, phase]` each (phase
/// reduced modulo 2π on the CPU so that the shader's f32 keeps it exact in a long mission).
pub(crate) fn caustic_waves(c: &Caustics, t_s: f64) -> [[f64; 4]; 4] {
    let mut rng = Mix::new(c.seed, [0; 4]);
    let heading = std::f64::consts::TAU * rng.unit();
    std::array::from_fn(|i| {
        let (turn, length, amplitude) = CAUSTIC_WAVES[i];
        let k = std::f64::consts::TAU / (c.wavelength_m * length);
        // Deep-water dispersion: ω = √(g k).
        let omega = (9.81 * k).sqrt();
        let phase0 = std::f64::consts::TAU * rng.unit();
        let dir = heading + turn;
        let phase = (phase0 - omega * t_s).rem_euclid(std::f64::consts::TAU);
        [
            k * dir.cos(),
            k * dir.sin(),
            c.wave_amplitude_m * amplitude,
            phase,
        ]
    })
}

/// The horizontal shift per metre of depth from a seabed point back up the refracted sun ray
/// to the surface (`tan θ_w` along the sun's azimuth, taken as the dominant wave's heading), and
/// `1 / cos θ_w`: the ray's length per metre of depth.
pub(crate) fn refracted_sun(c: &Caustics) -> ([f64; 2], f64) {
    let zenith = (90.0 - c.sun_elevation_deg).to_radians();
    let in_water = (zenith.sin() / WATER_REFRACTIVE_INDEX).asin();
    let waves = caustic_waves(c, 0.0);
    let k = (waves[0][0].powi(2) + waves[0][1].powi(2))
        .sqrt()
        .max(1e-12);
    let t = in_water.tan();
    (
        [t * waves[0][0] / k, t * waves[0][1] / k],
        1.0 / in_water.cos(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn snow(per_m3: f64) -> MarineSnow {
        MarineSnow {
            per_m3,
            diameter_m: [0.5e-3, 5e-3],
            slope: 3.0,
            albedo: 0.5,
            seed: 7,
        }
    }

    fn down(x: f64) -> Pose {
        Pose::new(
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
            Vector3::new(x, 0.0, -5.0),
        )
    }

    const K: [f64; 4] = [400.0, 400.0, 320.0, 240.0];
    const SIZE: [f64; 2] = [640.0, 480.0];

    #[test]
    fn size_classes_share_every_particle() {
        let s = snow(1.0);
        let [lo, hi] = s.diameter_m;
        let total: f64 = (0..SNOW_SIZE_CLASSES)
            .map(|k| {
                let at = |k: usize| lo * (hi / lo).powf(k as f64 / SNOW_SIZE_CLASSES as f64);
                s.share(at(k), at(k + 1))
            })
            .sum();
        assert!((total - 1.0).abs() < 1e-12, "{total}");
        // Slope 3: a quarter of the particles of 0.5-5 mm are larger than 1 mm.
        assert!((s.share(1e-3, hi) - 0.2424).abs() < 1e-3);
    }

    #[test]
    fn the_field_is_fixed_in_the_water_and_its_density_is_the_scenes() {
        let s = snow(2000.0);
        let a = s.particles_in_view(&down(0.0), K, SIZE, 0.0, f64::NEG_INFINITY);
        let b = s.particles_in_view(&down(0.3), K, SIZE, 0.0, f64::NEG_INFINITY);
        assert!(!a.is_empty());
        // Particles seen from both poses are the same particles.
        let shared = a.iter().filter(|p| b.contains(p)).count();
        assert!(shared > a.len() / 2, "{shared} of {}", a.len());
        // Density: the smallest class within 0.6 m of the camera, counted in the frustum's
        // volume there.
        let (z0, z1) = (SNOW_NEAR_M, 0.6f64);
        let near: Vec<_> = a
            .iter()
            .filter(|p| (z0..z1).contains(&(-5.0 - p.centre.z)))
            .collect();
        let volume = SIZE[0] * SIZE[1] / (K[0] * K[1]) * (z1.powi(3) - z0.powi(3)) / 3.0;
        // Every particle of 0.5 mm and up is visible within 0.6 m at this focal length.
        let expected = s.per_m3 * volume;
        let got = near.len() as f64;
        assert!(
            (got - expected).abs() < 4.0 * expected.sqrt() + 0.05 * expected,
            "{got} particles, expected {expected:.0}"
        );
    }

    #[test]
    fn gain_follows_the_lamps_return() {
        let a = AutoExposure {
            reference_range_m: 2.0,
            max_gain: 8.0,
        };
        assert!((a.gain(2.0, 0.1) - 1.0).abs() < 1e-12);
        assert!((a.gain(3.0, 0.0) - 2.25).abs() < 1e-12);
        assert!((a.gain(3.0, 0.1) - 2.25 * 0.2f64.exp()).abs() < 1e-12);
        assert_eq!(a.gain(100.0, 0.1), 8.0);
        assert_eq!(a.gain(0.01, 0.1), 0.125);
    }

    #[test]
    fn poisson_counts_have_their_mean() {
        for mean in [0.5, 12.0, 80.0] {
            let mut m = Mix::new(1, [0; 4]);
            let n = 20_000;
            let sum: u64 = (0..n).map(|_| m.poisson(mean)).sum();
            let got = sum as f64 / f64::from(n);
            assert!((got - mean).abs() < 0.05 * mean + 0.02, "{mean}: {got}");
        }
    }
}
