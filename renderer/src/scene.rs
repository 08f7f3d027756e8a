//! What the renderer draws, as plain data (no simulator types): the seabed mesh and its texture,
//! the tags, the water, the lights, the camera and its sensor.

use nekton_geom::{PinholeRadtan, Pose};

use crate::RenderError;
use crate::effects::Effects;
use crate::tag36h11::TAG36H11_CODE_COUNT;
use crate::water::WaterOptics;

/// Radiant intensity of the lamp along its axis per watt of electrical power, in the renderer's
/// linear units (irradiance 1 at 1 m from a 1 W lamp in clear water). With the default
/// [`Sensor::exposure`], a 50 W lamp 2.5 m above sand fills about 80% of the 8-bit range.
pub const LAMP_INTENSITY_PER_W: f64 = 1.0;

/// Share of the lamp's intensity that lights the water column in front of the camera, as a
/// fraction of full sunlight per unit intensity: scales the veiling light `B^∞` for the lamp's
/// own backscatter (a lamp at the camera lights the water it looks through).
pub const LAMP_VEIL_PER_INTENSITY: f64 = 0.004;

/// The seabed as a triangle mesh in W (metres), e.g. `nekton_sim::Terrain::mesh`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SeabedMesh {
    /// Vertex positions `(x, y, z)` in W.
    pub vertices: Vec<[f64; 3]>,
    /// Vertex indices, three per triangle (either winding: nothing is culled).
    pub triangles: Vec<[u32; 3]>,
}

/// The procedural albedo of the seabed (baked once per renderer: [`crate::AlbedoLayout`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeabedTexture {
    /// Pale sand: patches, ripple bands of darker detritus, millimetre grain, shell fragments.
    Sand,
    /// Rock: cobbles and boulders of varied grey-brown with cracks and encrusting growth,
    /// sediment between them.
    Rock,
    /// Olive-brown mud: low-contrast mottling, burrows with raised rims, worm trails.
    Mud,
}

/// One tag lying in the scene (a quad with the tag36h11 pattern and its white ring).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagQuad {
    /// Physical tag index; the id buffer reports it as `landmark + 1`.
    pub landmark: u32,
    /// The tag36h11 code, `0..587`.
    pub tag_id: u32,
    /// Side of the black square, metres (the white ring adds one cell, `size_m / 8`, around it).
    pub size_m: f64,
    /// T_W_T (apriltag frame: z into the tag, so the printed side faces −z_T).
    pub world_from_tag: Pose,
    /// Cells covered by sediment or growth: bit `10 r + c` for the cell in row `r`, column `c`
    /// of the 10 × 10 cells of the tag with its white ring (row 0 and column 0 are the ring's
    /// top and left, in the tag's own `u`, `v`). A covered cell shows sediment and id 0, so
    /// the id buffer's visible pixels leave it out. 0: clean.
    pub fouled_cells: u128,
}

/// Sunlight from the surface (z = 0), attenuated with depth by `β^D`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ambient {
    /// Downwelling irradiance just below the surface, linear units (1 = a bright day; 0 =
    /// night: lamp only). Also scales the veiling light `B^∞`.
    pub surface_irradiance: f64,
}

impl Default for Ambient {
    fn default() -> Self {
        Self {
            surface_irradiance: 1.0,
        }
    }
}

/// The artificial lamp, at the camera centre and pointing along its optical axis: irradiance
/// `I0 · cos^n(θ) · exp(−β^D d) / d²` at range `d` and angle `θ` off the axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lamp {
    /// Electrical power, watts (`I0 = power_w · LAMP_INTENSITY_PER_W`); 0 switches it off.
    pub power_w: f64,
    /// Beam exponent `n` of `cos^n(θ)` (0 = isotropic; 2 is a wide flood light).
    pub beam_exponent: f64,
}

impl Default for Lamp {
    fn default() -> Self {
        Self {
            power_w: 50.0,
            beam_exponent: 2.0,
        }
    }
}

/// The image sensor after the optics: vignetting, exposure, tone curve, noise, 8 bits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    /// Linear radiance to full scale: `value = exposure · I` before the tone curve.
    pub exposure: f64,
    /// Per-channel gains `[r, g, b]` applied to the linear signal (a fixed white balance that
    /// gives back some of the red the water took).
    pub white_balance: [f64; 3],
    /// Display gamma of the tone curve `value^(1/gamma)` (1 = linear output).
    pub gamma: f64,
    /// Natural vignetting `cos^k(θ)` of the ray angle θ off the optical axis; `k` here.
    pub vignetting_exponent: f64,
    /// Noise standard deviation in 8-bit digital numbers at mid grey (128 DN): a read-noise
    /// floor of `noise_std / 2` plus shot noise whose variance grows linearly with the signal.
    pub noise_std: f64,
}

impl Default for Sensor {
    fn default() -> Self {
        Self {
            exposure: 0.5,
            white_balance: [1.6, 1.0, 0.85],
            gamma: 2.2,
            vignetting_exponent: 3.0,
            noise_std: 2.0,
        }
    }
}

impl Sensor {
    /// `(read std, shot gain)` in DN: `σ² = read² + gain · DN`, so that `σ = noise_std` at 128
    /// DN with a read floor of `noise_std / 2`.
    pub fn noise_model(&self) -> (f64, f64) {
        let read = 0.5 * self.noise_std;
        let gain = (self.noise_std.powi(2) - read * read) / 128.0;
        (read, gain)
    }
}

/// Everything one [`crate::Renderer`] draws; poses come per frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The seabed geometry.
    pub seabed: SeabedMesh,
    /// Its albedo texture.
    pub texture: SeabedTexture,
    /// Seed of the procedural texture (independent of the noise seed).
    pub texture_seed: u64,
    /// Texel of the baked albedo texture, metres; `None`: one wide-image texel seen straight
    /// down from [`crate::ALBEDO_ALTITUDE_M`] (see [`crate::AlbedoLayout`]). Coarser texels save
    /// memory and baking time where no camera comes close.
    pub albedo_texel_m: Option<f64>,
    /// The tags.
    pub tags: Vec<TagQuad>,
    /// Water optics.
    pub water: WaterOptics,
    /// Sunlight.
    pub ambient: Ambient,
    /// The lamp at the camera.
    pub lamp: Lamp,
    /// The camera model: output resolution, intrinsics and radtan distortion.
    pub camera: PinholeRadtan,
    /// The sensor.
    pub sensor: Sensor,
    /// Supersampling factor per axis (1..=4): the undistorted image is drawn this much finer
    /// and each output pixel averages `supersample²` samples over its footprint. Default 1
    /// (on lavapipe, 2 costs about 2.8 times as much per frame).
    pub supersample: u32,
    /// Seed of the image noise; frame `k` draws from a stream derived from `(seed, k)`.
    pub seed: u64,
    /// Marine snow, motion blur, caustics, auto-exposure; none by default.
    pub effects: Effects,
}

impl Scene {
    /// A scene with default water (Jerlov II), lights and sensor, no tags, for `camera` and
    /// `seabed`.
    pub fn new(camera: PinholeRadtan, seabed: SeabedMesh) -> Self {
        Self {
            seabed,
            texture: SeabedTexture::Sand,
            texture_seed: 0,
            albedo_texel_m: None,
            tags: Vec::new(),
            water: WaterOptics::jerlov(crate::water::Jerlov::II),
            ambient: Ambient::default(),
            lamp: Lamp::default(),
            camera,
            sensor: Sensor::default(),
            supersample: 1,
            seed: 0,
            effects: Effects::default(),
        }
    }

    /// Checks what the GPU code relies on; the error names the field.
    pub fn validate(&self) -> Result<(), RenderError> {
        let bad = |what: String| Err(RenderError::Scene(what));
        let c = &self.camera;
        let intrinsics = [c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2];
        if c.width == 0 || c.height == 0 || intrinsics.iter().any(|v| !v.is_finite()) {
            return bad(format!(
                "camera: {}x{} with {intrinsics:?}",
                c.width, c.height
            ));
        }
        if !(1..=4).contains(&self.supersample) {
            return bad(format!(
                "supersample = {}: must be in 1..=4",
                self.supersample
            ));
        }
        if let Some(t) = self.albedo_texel_m
            && !(t.is_finite() && t > 0.0)
        {
            return bad(format!("albedo_texel_m = {t}: must be finite and > 0"));
        }
        let n = self.seabed.vertices.len();
        if n > u32::MAX as usize / 2 {
            return bad(format!("seabed: {n} vertices"));
        }
        if let Some(t) = self
            .seabed
            .triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= n))
        {
            return bad(format!("seabed triangle {t:?}: index out of {n} vertices"));
        }
        if self
            .seabed
            .vertices
            .iter()
            .flatten()
            .any(|v| !v.is_finite())
        {
            return bad("seabed: non-finite vertex".to_owned());
        }
        for t in &self.tags {
            if t.tag_id >= TAG36H11_CODE_COUNT || t.landmark == u32::MAX {
                return bad(format!(
                    "tag of landmark {}: id {} not in tag36h11",
                    t.landmark, t.tag_id
                ));
            }
            if !(t.size_m.is_finite() && t.size_m > 0.0) {
                return bad(format!("tag of landmark {}: size {}", t.landmark, t.size_m));
            }
        }
        let w = &self.water;
        let optics = [w.attenuation_per_m, w.backscatter_per_m, w.veiling_light];
        if optics
            .iter()
            .flatten()
            .any(|v| !(v.is_finite() && *v >= 0.0))
        {
            return bad(format!("water: {w:?}"));
        }
        let s = &self.sensor;
        let scalars = [
            (
                "ambient.surface_irradiance",
                self.ambient.surface_irradiance,
            ),
            ("lamp.power_w", self.lamp.power_w),
            ("lamp.beam_exponent", self.lamp.beam_exponent),
            ("sensor.exposure", s.exposure),
            ("sensor.vignetting_exponent", s.vignetting_exponent),
            ("sensor.noise_std", s.noise_std),
        ];
        if let Some((name, v)) = scalars.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return bad(format!("{name} = {v}: must be finite and >= 0"));
        }
        if s.white_balance
            .iter()
            .any(|g| !(g.is_finite() && *g >= 0.0))
        {
            return bad(format!("sensor.white_balance = {:?}", s.white_balance));
        }
        if !(s.gamma.is_finite() && s.gamma > 0.0) {
            return bad(format!("sensor.gamma = {}: must be > 0", s.gamma));
        }
        if let Some(t) = self.tags.iter().find(|t| t.fouled_cells >> 100 != 0) {
            return bad(format!(
                "tag of landmark {}: fouled_cells has bits past the 100 cells",
                t.landmark
            ));
        }
        self.effects
            .validate()
            .or_else(|e| bad(format!("effects.{e}")))
    }
}
