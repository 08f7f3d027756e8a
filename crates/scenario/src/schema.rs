//! The scenario schema: one struct per TOML table, every key with its documented default.
//!
//! Unknown keys are an error (`deny_unknown_fields`); missing keys take the defaults below.
//! `crate::validate` checks ranges and cross-field rules after parsing.

use serde::{Deserialize, Serialize};

/// A whole scenario: the world, the sensors and the robots. Everything a dataset is a
/// deterministic function of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Free text naming the scenario; written to every manifest. Default `"unnamed"`.
    pub name: String,
    /// The one seed that drives every random stream (see [`crate::rng`]). Default `0`.
    pub seed: u64,
    /// Length of the simulated run in seconds, in (0, 3600]. Default `60.0`.
    pub duration_s: f64,
    /// The seabed.
    pub seabed: Seabed,
    /// Water optics.
    pub water: Water,
    /// The downward camera (same model on every robot).
    pub camera: Camera,
    /// The IMU (same model on every robot).
    pub imu: Imu,
    /// The pressure (depth) sensor.
    pub depth: Depth,
    /// The fiducial tags laid on the seabed.
    pub tags: Tags,
    /// The acoustic network.
    pub comm: Comm,
    /// Topology-coupled formation motion (Dong & Luo).
    pub formation: Formation,
    /// Disturbances acting on the vehicles.
    pub disturbance: Disturbance,
    /// What makes real imagery harder (marine snow, motion blur, caustics, fouling,
    /// auto-exposure); none unless its table is present. Left out of the written scenario when
    /// empty, so datasets of scenarios without it are unchanged.
    #[serde(skip_serializing_if = "Effects::is_clean")]
    pub effects: Effects,
    /// The robots, `[[robot]]` in TOML. At least one.
    #[serde(rename = "robot")]
    pub robots: Vec<Robot>,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "unnamed".to_owned(),
            seed: 0,
            duration_s: 60.0,
            seabed: Seabed::default(),
            water: Water::default(),
            camera: Camera::default(),
            imu: Imu::default(),
            depth: Depth::default(),
            tags: Tags::default(),
            comm: Comm::default(),
            formation: Formation::default(),
            disturbance: Disturbance::default(),
            effects: Effects::default(),
            robots: Vec::new(),
        }
    }
}

/// Seabed albedo texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Texture {
    /// Sand with ripples and grain.
    Sand,
    /// Rock patches.
    Rock,
    /// Fine mud.
    Mud,
}

/// `[seabed]`: a heightfield centred on the origin of W.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Seabed {
    /// Extent `[x, y]` in metres, each in (0, 10000]; the seabed spans
    /// x ∈ [−size_x/2, size_x/2], y ∈ [−size_y/2, size_y/2]. Default `[40.0, 40.0]`.
    pub size_m: [f64; 2],
    /// Mean depth of the seabed below the surface, metres, in (0, 11000]. Default `10.0`.
    pub depth_m: f64,
    /// Amplitude of the fractal relief, metres, in [0, depth_m). Default `0.4`.
    pub relief_m: f64,
    /// Albedo texture: `sand`, `rock` or `mud`. Default `sand`.
    pub texture: Texture,
}

impl Default for Seabed {
    fn default() -> Self {
        Self {
            size_m: [40.0, 40.0],
            depth_m: 10.0,
            relief_m: 0.4,
            texture: Texture::Sand,
        }
    }
}

/// Jerlov water types: open ocean I–III and coastal 1C–9C.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Jerlov {
    /// Open ocean, clearest.
    I,
    /// Open ocean IA.
    IA,
    /// Open ocean IB.
    IB,
    /// Open ocean II.
    II,
    /// Open ocean III.
    III,
    /// Coastal 1C (clearest coastal).
    #[serde(rename = "1C")]
    C1,
    /// Coastal 3C.
    #[serde(rename = "3C")]
    C3,
    /// Coastal 5C.
    #[serde(rename = "5C")]
    C5,
    /// Coastal 7C.
    #[serde(rename = "7C")]
    C7,
    /// Coastal 9C (most turbid).
    #[serde(rename = "9C")]
    C9,
}

/// `[water]`: either a Jerlov preset or all three explicit coefficient triples.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Water {
    /// Jerlov water type preset: `I`, `IA`, `IB`, `II`, `III`, `1C`, `3C`, `5C`, `7C`, `9C`.
    /// Default `II` when no explicit coefficients are given; must be absent when they are.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jerlov: Option<Jerlov>,
    /// Explicit wideband attenuation β^D per channel `[r, g, b]`, 1/m, each in (0, 10].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub attenuation_per_m: Option<[f64; 3]>,
    /// Explicit backscatter coefficient β^B per channel `[r, g, b]`, 1/m, each in (0, 10].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub backscatter_per_m: Option<[f64; 3]>,
    /// Explicit veiling light B^∞ per channel `[r, g, b]`, linear, each in [0, 1].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub veiling_light: Option<[f64; 3]>,
}

/// `[camera]`: a downward pinhole camera with radtan distortion and a lamp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Camera {
    /// Image width in pixels, in [16, 8192]. Default `640`.
    pub width: u32,
    /// Image height in pixels, in [16, 8192]. Default `480`.
    pub height: u32,
    /// Horizontal field of view in degrees, in (10, 170). Default `80.0`.
    pub hfov_deg: f64,
    /// Frame rate in Hz, in (0, 100]. Default `10.0`.
    pub rate_hz: f64,
    /// Radtan coefficients `[k1, k2, p1, p2]` (OpenCV order); |k1|, |k2| < 1, |p1|, |p2| < 0.05.
    /// Default `[0.0, 0.0, 0.0, 0.0]`.
    pub distortion: [f64; 4],
    /// Electrical power of the lamp at the camera, watts, in [0, 10000]. Default `50.0`.
    pub lamp_w: f64,
    /// Standard deviation of the sensor noise in 8-bit digital numbers, in [0, 64). Default `2.0`.
    pub noise_std: f64,
    /// Camera origin in the body frame `[x, y, z]`, metres, each |·| ≤ 5 (the camera looks
    /// along −z_B, image top = forward). Default `[0.1, 0.0, -0.05]`.
    pub offset_m: [f64; 3],
    /// Tags whose visible fraction is below this are left out of the labels, in [0, 1].
    /// Default `0.2`.
    pub min_visible_fraction: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            hfov_deg: 80.0,
            rate_hz: 10.0,
            distortion: [0.0; 4],
            lamp_w: 50.0,
            noise_std: 2.0,
            offset_m: [0.1, 0.0, -0.05],
            min_visible_fraction: 0.2,
        }
    }
}

/// `[imu]`: continuous-time noise densities (Kalibr convention), discretised at `rate_hz`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Imu {
    /// Sample rate in Hz, in [camera.rate_hz, 2000]. Default `200.0`.
    pub rate_hz: f64,
    /// Gyroscope white noise density, rad/s/√Hz, in [0, 1). Default `1.7e-4`.
    pub gyro_noise: f64,
    /// Accelerometer white noise density, m/s²/√Hz, in [0, 1). Default `2.0e-3`.
    pub accel_noise: f64,
    /// Gyroscope bias random walk, rad/s²/√Hz, in [0, 1). Default `1.9e-5`.
    pub gyro_walk: f64,
    /// Accelerometer bias random walk, m/s³/√Hz, in [0, 1). Default `3.0e-3`.
    pub accel_walk: f64,
    /// Standard deviation of each axis of the initial gyroscope bias, rad/s, in [0, 1).
    /// Default `5.0e-4`.
    pub gyro_bias_init: f64,
    /// Standard deviation of each axis of the initial accelerometer bias, m/s², in [0, 1).
    /// Default `1.0e-2`.
    pub accel_bias_init: f64,
}

impl Default for Imu {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            gyro_noise: 1.7e-4,
            accel_noise: 2.0e-3,
            gyro_walk: 1.9e-5,
            accel_walk: 3.0e-3,
            gyro_bias_init: 5.0e-4,
            accel_bias_init: 1.0e-2,
        }
    }
}

/// `[depth]`: pressure sensor, depth positive down from the surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Depth {
    /// Sample rate in Hz, in (0, 1000]. Default `10.0`.
    pub rate_hz: f64,
    /// Standard deviation of the Gaussian noise, metres, in [0, 10). Default `0.02`.
    pub noise_m: f64,
}

impl Default for Depth {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            noise_m: 0.02,
        }
    }
}

/// Tag family. Only tag36h11 for now (the renderer draws its code table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TagFamily {
    /// The AprilTag 36h11 family, 587 codes.
    #[serde(rename = "tag36h11")]
    Tag36h11,
}

impl TagFamily {
    /// Number of distinct codes (ids) in the family.
    pub fn code_count(self) -> u32 {
        match self {
            Self::Tag36h11 => 587,
        }
    }
}

/// How tags are laid on the seabed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// Poisson-disc sampling with `min_spacing_m`.
    Random,
    /// A regular grid with pitch `min_spacing_m`, centred on the seabed.
    Grid,
}

/// `[tags]`: fiducials lying on the seabed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tags {
    /// Tag family. Default `"tag36h11"`.
    pub family: TagFamily,
    /// Side of the tag's black square (the apriltag library's tag size), metres, in [0.02, 5].
    /// Default `0.25`.
    pub size_m: f64,
    /// Number of physical tags, in [0, 10000]. Default `30`.
    pub count: u32,
    /// `random` (Poisson disc) or `grid`. Default `random`.
    pub layout: Layout,
    /// Ids are drawn from `0..id_pool`, in [1, family codes]; `id_pool < count` ⇒ repeated ids.
    /// Default `30`.
    pub id_pool: u32,
    /// Minimum distance between tag centres (grid pitch for `grid`), metres, at least
    /// √2 · 1.25 · size_m so that tags with their white border never overlap. Default `1.5`.
    pub min_spacing_m: f64,
    /// Standard deviation of the random yaw of each tag about its normal, degrees, in [0, 180].
    /// Default `10.0`.
    pub yaw_jitter_deg: f64,
}

impl Default for Tags {
    fn default() -> Self {
        Self {
            family: TagFamily::Tag36h11,
            size_m: 0.25,
            count: 30,
            layout: Layout::Random,
            id_pool: 30,
            min_spacing_m: 1.5,
            yaw_jitter_deg: 10.0,
        }
    }
}

/// `[comm]`: the acoustic link model and message budget.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Comm {
    /// Range at which link strength D falls to 0.5 (logistic), metres, in (0, 100000].
    /// Default `25.0`.
    pub range_m: f64,
    /// Width of the logistic fall-off of D with range, metres, in (0, range_m]. Default `3.0`.
    pub falloff_m: f64,
    /// Probability that a packet is lost regardless of range, in [0, 1). Default `0.1`.
    pub packet_loss: f64,
    /// Link bandwidth in bits per second, in (0, 1e9]. Default `1200`.
    pub bandwidth_bps: f64,
    /// Largest message a slot carries, bytes, in [16, 65535]. Default `192`.
    pub max_message_bytes: u32,
    /// Length of one communication slot, seconds, in (0, duration_s]. Default `1.0`.
    pub slot_s: f64,
}

impl Default for Comm {
    fn default() -> Self {
        Self {
            range_m: 25.0,
            falloff_m: 3.0,
            packet_loss: 0.1,
            bandwidth_bps: 1200.0,
            max_message_bytes: 192,
            slot_s: 1.0,
        }
    }
}

/// `[formation]`: Dong & Luo's topology-coupled motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Formation {
    /// Whether each robot's velocity command gets the coupling term
    /// Σ_j A_kj D_kj (x_j − x_k − offset_kj). Default `false`.
    pub enabled: bool,
    /// Gain of the coupling term, 1/s, in [0, 10]. Default `0.3`.
    pub gain: f64,
}

impl Default for Formation {
    fn default() -> Self {
        Self {
            enabled: false,
            gain: 0.3,
        }
    }
}

/// `[disturbance]`: what pushes the vehicles off their commanded motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Disturbance {
    /// Speed of the water current, m/s, in [0, 2]; its direction is seeded and wanders slowly.
    /// Default `0.03`.
    pub current_mps: f64,
    /// Amplitude of the roll and pitch oscillation (wave and trim motion), degrees, in [0, 20].
    /// Default `1.0`.
    pub roll_pitch_deg: f64,
}

impl Default for Disturbance {
    fn default() -> Self {
        Self {
            current_mps: 0.03,
            roll_pitch_deg: 1.0,
        }
    }
}

/// `[effects]`: image effects of real seabed surveys, each off unless its sub-table is
/// present (`[effects.marine_snow]` with no keys turns marine snow on at its defaults). They act
/// on the rendered images: a dataset generated with `--no-images` has none of them.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Effects {
    /// Marine snow in the water column.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub marine_snow: Option<MarineSnow>,
    /// Motion blur over the exposure.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion_blur: Option<MotionBlur>,
    /// Sunlight caustics on the seabed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub caustics: Option<Caustics>,
    /// Sediment and growth over the tags.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fouling: Option<Fouling>,
    /// Auto-exposure following the lamp's return.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub auto_exposure: Option<AutoExposure>,
}

impl Effects {
    /// No effect is on.
    pub fn is_clean(&self) -> bool {
        *self == Self::default()
    }
}

/// `[effects.marine_snow]`: aggregates fixed in the water, lit by the lamp and the sun.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MarineSnow {
    /// Particles per litre with a diameter in `diameter_mm`, in [0, 1000]. Alldredge & Silver
    /// (1988) report aggregates of 0.5 mm and larger from below 1 to over 100 per litre.
    /// Default `1.0`.
    pub per_litre: f64,
    /// Smallest and largest diameter, millimetres, 0 < min ≤ max ≤ 50. Default `[0.5, 5.0]`.
    pub diameter_mm: [f64; 2],
    /// Exponent of the number size spectrum `n(D) ∝ D^(−slope)`, in (1, 6]; measured slopes
    /// are 2–4 (Jackson et al. 1997). Default `3.0`.
    pub slope: f64,
    /// Reflectance of a particle, in (0, 1]. Default `0.5`.
    pub albedo: f64,
}

impl Default for MarineSnow {
    fn default() -> Self {
        Self {
            per_litre: 1.0,
            diameter_mm: [0.5, 5.0],
            slope: 3.0,
            albedo: 0.5,
        }
    }
}

/// `[effects.motion_blur]`: the exposure integrated over the vehicle's motion (sub-frame poses
/// from the trajectory).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionBlur {
    /// Exposure time, milliseconds, in (0, 500] and at most the frame period. Default `20.0`.
    pub exposure_ms: f64,
    /// Poses the exposure is sampled at, odd, in [3, 15]. Default `7`.
    pub samples: u32,
}

impl Default for MotionBlur {
    fn default() -> Self {
        Self {
            exposure_ms: 20.0,
            samples: 7,
        }
    }
}

/// `[effects.caustics]`: sunlight focused by surface waves, moving over the seabed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Caustics {
    /// Sun elevation above the horizon, degrees, in [10, 90]. Default `60.0`.
    pub sun_elevation_deg: f64,
    /// Amplitude of the dominant surface wave, metres, in [0, wavelength_m / 10]. Default
    /// `0.02` (a light chop).
    pub wave_amplitude_m: f64,
    /// Wavelength of the dominant surface wave, metres, in (0, 200]. Default `1.0`.
    pub wavelength_m: f64,
}

impl Default for Caustics {
    fn default() -> Self {
        Self {
            sun_elevation_deg: 60.0,
            wave_amplitude_m: 0.02,
            wavelength_m: 1.0,
        }
    }
}

/// `[effects.fouling]`: sediment or growth covering part of some tags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fouling {
    /// Share of the tags that are fouled, in [0, 1]. Default `0.5`.
    pub tag_share: f64,
    /// A fouled tag has a fraction of its 100 cells (tag and white ring) covered drawn
    /// uniformly from (0, max_fraction], in (0, 1]. Default `0.3`.
    pub max_fraction: f64,
}

impl Default for Fouling {
    fn default() -> Self {
        Self {
            tag_share: 0.5,
            max_fraction: 0.3,
        }
    }
}

/// `[effects.auto_exposure]`: a gain that follows the lamp's return from the seabed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoExposure {
    /// Range to the seabed at which the gain is 1, metres, in (0, 100]. Default `2.5`.
    pub reference_range_m: f64,
    /// Largest gain (and inverse of the smallest), in [1, 64]. Default `8.0`.
    pub max_gain: f64,
}

impl Default for AutoExposure {
    fn default() -> Self {
        Self {
            reference_range_m: 2.5,
            max_gain: 8.0,
        }
    }
}

/// A robot's path type.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PathKind {
    /// Parallel lanes of `lane_length_m`, `lane_spacing_m` apart, stepping to the robot's left.
    Lawnmower,
    /// A circle of `radius_m` whose centre is `radius_m` to the robot's left (counter-clockwise).
    Circle,
    /// Straight legs through `waypoints` (world x, y, z).
    Waypoints,
}

/// `[[robot]]`: one AUV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    /// Unique name, also the robot's directory name: `[A-Za-z0-9_-]`, 1–32 characters,
    /// not `world`, `comm` or `map`. Required.
    pub name: String,
    /// Start `[x, y, z, yaw_deg]` in W (yaw about +z, 0 = facing east), over the seabed and
    /// above it. Required.
    pub start: [f64; 4],
    /// `lawnmower`, `circle` or `waypoints`. Default `lawnmower`.
    #[serde(default = "default_path")]
    pub path: PathKind,
    /// Cruise speed, m/s, in (0, 5]. Default `0.4`.
    #[serde(default = "default_speed")]
    pub speed_mps: f64,
    /// Altitude kept above the local seabed on `lawnmower` and `circle` paths, metres, in
    /// [0.3, depth_m − relief_m). Default `2.5`.
    #[serde(default = "default_altitude")]
    pub altitude_m: f64,
    /// Lawnmower: length of each lane, metres, in (0, 10000]. Default `16.0`.
    #[serde(default = "default_lane_length")]
    pub lane_length_m: f64,
    /// Lawnmower: distance between lanes, metres, in (0, 1000]. Default `3.0`.
    #[serde(default = "default_lane_spacing")]
    pub lane_spacing_m: f64,
    /// Lawnmower: number of lanes, in [1, 1000]. Default `4`.
    #[serde(default = "default_lanes")]
    pub lanes: u32,
    /// Circle: radius, metres, in (0, 10000]. Default `6.0`.
    #[serde(default = "default_radius")]
    pub radius_m: f64,
    /// Waypoints `[[x, y, z], ...]` in W, required (≥ 1) for `path = "waypoints"` and not
    /// allowed otherwise; their z is flown as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<[f64; 3]>>,
    /// Formation: desired position relative to the formation reference `[x, y, z]`, metres;
    /// offset_kj = offset_j − offset_k. Default: this robot's start minus the first robot's start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formation_offset_m: Option<[f64; 3]>,
}

fn default_path() -> PathKind {
    PathKind::Lawnmower
}
fn default_speed() -> f64 {
    0.4
}
fn default_altitude() -> f64 {
    2.5
}
fn default_lane_length() -> f64 {
    16.0
}
fn default_lane_spacing() -> f64 {
    3.0
}
fn default_lanes() -> u32 {
    4
}
fn default_radius() -> f64 {
    6.0
}
