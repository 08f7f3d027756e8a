//! The [`Renderer`]: one device and its pipelines for a whole scene, frames rendered
//! one at a time ([`Renderer::render`]) or streamed with double-buffered readback
//! ([`FrameStream`], [`Renderer::render_sequence`]).

use std::collections::{BTreeMap, VecDeque};
use std::sync::mpsc;

use nalgebra::{Matrix4, Vector3};
use nekton_geom::Pose;
use wgpu::util::DeviceExt as _;

use crate::RenderError;
use crate::albedo::{Albedo, AlbedoLayout};
use crate::cast::{gpu_f32, words};
use crate::cull::{Frustum, Tile, visible_ranges};
use crate::effects::{SNOW_MIN_RADIUS_TEXELS, Shot, caustic_waves, refracted_sun};
use crate::frame::{IdImage, RenderedFrame, RgbImage, tag_visible_fractions};
use crate::gpu::Gpu;
use crate::hash::{frame_seed, pcg};
use crate::pipeline::{
    self, Pass, RemapUniforms, SCENE_UNIFORM_STRIDE, ScenePass, SceneUniforms, Targets, Vertex,
};
use crate::readback::{padded_bytes_per_row, unpad_rows};
use crate::remap::RemapLayout;
use crate::scene::{LAMP_INTENSITY_PER_W, LAMP_VEIL_PER_INTENSITY, Scene};

/// Near plane of the wide pinhole, metres (the depth mapping has no far plane).
const NEAR_M: f64 = 0.02;
/// Tags are drawn this much nearer the camera in depth only (see `scene.wgsl`), metres.
const TAG_DEPTH_PULL_M: f64 = 0.01;
/// Frames in flight in a [`FrameStream`].
const SLOTS: usize = 2;
/// Largest image motion between successive sub-frames of motion blur, scene texels. Each
/// sub-frame is point-sampled, so a blurred edge is a staircase of sub-frame edges, and steps
/// much wider than half a pixel move the detector's corners (README, "Seabed realism").
const SUB_FRAME_SPACING_TEXELS: f64 = 0.5;
/// Margin around the wide image within which marine snow is still placed, texels (a particle
/// centred just outside may reach in).
const SNOW_MARGIN_TEXELS: f64 = 8.0;
/// The caustics' focus floor: `1 / |det J|` is capped at its inverse.
const CAUSTIC_FOCUS_FLOOR: f64 = 0.08;
/// Growth of the floor per metre of refracted ray: the sun's disc (0.53°, 0.40° in water)
/// smears a focus over 7 mm per metre of path, a fraction of the pattern's cells.
const CAUSTIC_FOCUS_PER_M: f64 = 0.02;

/// Staging buffers of one frame in flight.
struct Slot {
    colour: wgpu::Buffer,
    ids: wgpu::Buffer,
}

/// A frame submitted to the GPU, its staging buffers being mapped.
pub(crate) struct InFlight {
    slot: usize,
    frame_index: u64,
    world_from_camera: Pose,
    submission: wgpu::SubmissionIndex,
    mapped: mpsc::Receiver<Result<(), wgpu::BufferAsyncError>>,
}

/// An off-screen renderer for one [`Scene`]; see the crate doc.
pub struct Renderer {
    gpu: Gpu,
    scene: Scene,
    layout: RemapLayout,
    albedo: Albedo,
    targets: Targets,
    scene_pass: ScenePass,
    remap_pass: Pass,
    scene_uniforms: wgpu::Buffer,
    remap_uniforms: wgpu::Buffer,
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// The seabed's culling tiles.
    tiles: Vec<Tile>,
    /// One culling box per tag.
    tag_tiles: Vec<Tile>,
    slots: Vec<Slot>,
    padded_row: u32,
    /// Motion blur's accumulation pass.
    accumulate_pass: Option<Pass>,
    /// Marine snow's billboards (grown as needed).
    snow_vertices: Option<wgpu::Buffer>,
    /// The seabed's lowest point, m: no particle below it can be seen.
    seabed_floor_z: f64,
    /// The seabed's highest point, m.
    seabed_top_z: f64,
}

impl Renderer {
    /// Opens the GPU (see [`crate::gpu`]), uploads the scene and builds the pipelines.
    pub fn new(scene: &Scene) -> Result<Self, RenderError> {
        scene.validate()?;
        let gpu = Gpu::new()?;
        let camera = &scene.camera;
        let layout = RemapLayout::new(
            camera,
            scene.supersample,
            scene.sensor.vignetting_exponent,
            gpu.max_texture_side(),
        )?;
        let out_size = [camera.width, camera.height];
        let scene_size = out_size.map(|n| n * scene.supersample);
        let max_side = gpu.max_texture_side();
        if scene_size.iter().any(|&n| n > max_side) {
            return Err(RenderError::Scene(format!(
                "camera: supersample {} needs {}x{} texels, more than the adapter's {max_side}",
                scene.supersample, scene_size[0], scene_size[1]
            )));
        }
        let blur = scene.effects.motion_blur;
        let targets = Targets::new(&gpu, &layout, out_size, scene.supersample, blur.is_some());
        let uniform = |label, size: usize| {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let sub_frames = blur.map_or(1, |b| b.samples);
        let scene_uniforms = uniform(
            "scene uniforms",
            usize::try_from(SCENE_UNIFORM_STRIDE * u64::from(sub_frames)).unwrap_or(usize::MAX),
        );
        let remap_uniforms = uniform("remap uniforms", size_of::<RemapUniforms>());
        let pipeline::Geometry {
            vertices: vertex_data,
            indices: index_data,
            seabed_tiles: tiles,
            tag_tiles,
        } = pipeline::build_geometry(scene);
        let init = |label, contents: &[u8], usage| {
            gpu.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                })
        };
        // wgpu rejects empty buffers: keep at least one (degenerate) element.
        let vertex_bytes: &[u8] = bytemuck::cast_slice(&vertex_data);
        let index_bytes: &[u8] = bytemuck::cast_slice(&index_data);
        let vertices = init(
            "vertices",
            if vertex_bytes.is_empty() {
                &[0; 64]
            } else {
                vertex_bytes
            },
            wgpu::BufferUsages::VERTEX,
        );
        let indices = init(
            "indices",
            if index_bytes.is_empty() {
                &[0; 12]
            } else {
                index_bytes
            },
            wgpu::BufferUsages::INDEX,
        );
        let padded_row = padded_bytes_per_row(camera.width, 4);
        let staging = |label| {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: u64::from(padded_row) * u64::from(camera.height),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let slots = (0..SLOTS)
            .map(|_| Slot {
                colour: staging("colour readback"),
                ids: staging("id readback"),
            })
            .collect();
        let albedo = Albedo::bake(&gpu, scene);
        let scene_pass = pipeline::scene_pass(
            &gpu,
            &scene_uniforms,
            &albedo,
            scene.effects.caustics.is_some(),
        );
        let accumulate_pass = blur.map(|_| pipeline::accumulate_pass(&gpu, &targets));
        let (seabed_floor_z, seabed_top_z) = scene
            .seabed
            .vertices
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v[2]), hi.max(v[2]))
            });
        let remap_pass = pipeline::remap_pass(&gpu, &remap_uniforms, &targets, scene.supersample);
        gpu.check()?;
        Ok(Self {
            tiles,
            tag_tiles,
            gpu,
            scene: scene.clone(),
            layout,
            albedo,
            targets,
            scene_pass,
            remap_pass,
            scene_uniforms,
            remap_uniforms,
            vertices,
            indices,
            slots,
            padded_row,
            accumulate_pass,
            snow_vertices: None,
            seabed_floor_z,
            seabed_top_z,
        })
    }

    /// The adapter in use, e.g. `llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)`.
    pub fn adapter_name(&self) -> &str {
        &self.gpu.adapter_name
    }

    /// The scene being rendered.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Size of the scene pass's image (the output size times the supersampling), texels (for
    /// benchmarks and diagnostics).
    pub fn scene_size(&self) -> [u32; 2] {
        let c = &self.scene.camera;
        [c.width, c.height].map(|n| n * self.scene.supersample)
    }

    /// Where the baked seabed albedo lies and how fine it is ([`AlbedoLayout::bytes`]: its
    /// memory).
    pub fn albedo_layout(&self) -> &AlbedoLayout {
        &self.albedo.layout
    }

    /// The device and the baked albedo, for tests that read the texture back.
    #[cfg(test)]
    pub(crate) fn albedo_parts(&self) -> (&Gpu, &Albedo) {
        (&self.gpu, &self.albedo)
    }

    /// Renders one instantaneous frame from `world_from_camera` (T_W_C, OpenCV camera frame)
    /// at time 0 and reads it back. `frame_index` selects the noise stream.
    pub fn render(
        &mut self,
        world_from_camera: &Pose,
        frame_index: u64,
    ) -> Result<RenderedFrame, RenderError> {
        self.render_shot(&Shot::still(*world_from_camera, frame_index))
    }

    /// Renders one [`Shot`] and reads it back.
    pub fn render_shot(&mut self, shot: &Shot) -> Result<RenderedFrame, RenderError> {
        let mut stream = self.stream();
        let first = stream.submit_shot(shot)?;
        let rest = stream.finish()?;
        first
            .into_iter()
            .chain(rest)
            .next()
            .ok_or_else(|| RenderError::Readback("no frame came back".to_owned()))
    }

    /// A stream of frames with double-buffered readback.
    pub fn stream(&mut self) -> FrameStream<'_> {
        FrameStream {
            renderer: self,
            in_flight: VecDeque::with_capacity(SLOTS),
        }
    }

    /// Renders `frames` (shots, or (pose, frame index) pairs for instantaneous frames at time
    /// 0) in order, handing each finished frame to `sink` while the next one renders; at most
    /// two frames are held at any time.
    pub fn render_sequence<I, E>(
        &mut self,
        frames: I,
        mut sink: impl FnMut(RenderedFrame) -> Result<(), E>,
    ) -> Result<(), E>
    where
        I: IntoIterator,
        I::Item: Into<Shot>,
        E: From<RenderError>,
    {
        let mut stream = self.stream();
        for shot in frames {
            if let Some(done) = stream.submit_shot(&shot.into())? {
                sink(done)?;
            }
        }
        for done in stream.finish()? {
            sink(done)?;
        }
        Ok(())
    }

    /// `visible pixels / projected area` of every tag that shows at least one pixel in
    /// `frame`, by landmark (see [`crate::frame::visible_fraction`]).
    pub fn visible_fractions(&self, frame: &RenderedFrame) -> BTreeMap<u32, f64> {
        tag_visible_fractions(&self.scene.camera, &self.scene.tags, frame)
    }

    /// The scene pass's uniforms for a camera at `world_from_camera` at time `time_s`, the
    /// exposure times `gain`.
    fn scene_uniforms(&self, world_from_camera: &Pose, time_s: f64, gain: f64) -> SceneUniforms {
        let s = &self.scene;
        let [fx, fy, cx, cy] = self.layout.wide_intrinsics;
        let [w, h] = self.layout.wide_size.map(f64::from);
        // Clip from camera (OpenCV axes, pixel centres at +0.5, depth 1 - near/z).
        #[rustfmt::skip]
        let clip_from_camera = Matrix4::new(
            2.0 * fx / w, 0.0, 2.0 * cx / w - 1.0, 0.0,
            0.0, -2.0 * fy / h, 1.0 - 2.0 * cy / h, 0.0,
            0.0, 0.0, 1.0, -NEAR_M,
            0.0, 0.0, 1.0, 0.0,
        );
        let camera_from_world_rotation = world_from_camera.inverse().rotation_matrix();
        let mut rotation = Matrix4::identity();
        rotation
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&camera_from_world_rotation);
        let clip_from_rel = clip_from_camera * rotation;
        let mut columns = [[0.0f32; 4]; 4];
        for (c, col) in columns.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate() {
                *v = gpu_f32(clip_from_rel[(r, c)]);
            }
        }
        let eye = world_from_camera.translation;
        let axis = world_from_camera.transform_vector(&Vector3::z());
        let intensity = s.lamp.power_w * LAMP_INTENSITY_PER_W;
        let w = &s.water;
        let exposure = s.sensor.exposure * gain;
        let sun = s.ambient.surface_irradiance;
        let camera_depth = (-eye.z).max(0.0);
        let veil: [f64; 3] = std::array::from_fn(|c| {
            let light = sun * (-w.attenuation_per_m[c] * camera_depth).exp()
                + LAMP_VEIL_PER_INTENSITY * intensity;
            exposure * w.veiling_light[c] * light
        });
        let v4 = |v: [f64; 3], w: f64| [v[0], v[1], v[2], w].map(gpu_f32);
        SceneUniforms {
            clip_from_rel: columns,
            camera_pos: v4(eye.into(), 0.0),
            axis: v4(axis.into(), intensity),
            beta_d: v4(w.attenuation_per_m, s.lamp.beam_exponent),
            beta_b: v4(w.backscatter_per_m, exposure),
            veil: v4(veil, sun),
            albedo: self.albedo.mapping(),
            extra: [gpu_f32(TAG_DEPTH_PULL_M), 0.0, 0.0, 0.0],
            camera_rows: std::array::from_fn(|r| {
                let row = camera_from_world_rotation.row(r);
                [gpu_f32(row[0]), gpu_f32(row[1]), gpu_f32(row[2]), 0.0]
            }),
            intrinsics: {
                let c = &s.camera;
                [c.fx, c.fy, c.cx, c.cy].map(|v| gpu_f32(v * f64::from(s.supersample)))
            },
            distortion: {
                let c = &s.camera;
                [c.k1, c.k2, c.p1, c.p2].map(gpu_f32)
            },
            target: {
                let [tw, th] = self.scene_size().map(|n| n as f32);
                [tw, th, gpu_f32(self.layout.radial_r2_max), gpu_f32(NEAR_M)]
            },
            waves: s.effects.caustics.map_or([[0.0; 4]; 4], |c| {
                caustic_waves(&c, time_s).map(|w| w.map(gpu_f32))
            }),
            sun: s.effects.caustics.map_or([0.0; 4], |c| {
                let ([dx, dy], path) = refracted_sun(&c);
                let bend = 1.0 - 1.0 / crate::effects::WATER_REFRACTIVE_INDEX;
                [dx, dy, path, bend].map(gpu_f32)
            }),
            caustic: [
                CAUSTIC_FOCUS_FLOOR,
                CAUSTIC_FOCUS_PER_M,
                // The diffuse share of the downwelling light grows with depth as the direct
                // sunlight is scattered out of the beam (green channel's attenuation).
                w.attenuation_per_m[1],
                0.0,
            ]
            .map(gpu_f32),
        }
    }

    /// The marine snow drawn from `world_from_camera`: the particles in the wide image (and
    /// its margin) above the seabed; none without marine snow.
    pub(crate) fn snow_in_view(&self, world_from_camera: &Pose) -> Vec<crate::Particle> {
        self.scene.effects.marine_snow.map_or_else(Vec::new, |s| {
            s.particles_in_view(
                world_from_camera,
                self.layout.wide_intrinsics,
                self.layout.wide_size.map(f64::from),
                SNOW_MARGIN_TEXELS,
                self.seabed_floor_z,
            )
        })
    }

    /// The auto-exposure's gain for `shot` (1 without auto-exposure or metering).
    fn gain(&self, shot: &Shot) -> f64 {
        let s = &self.scene;
        match (s.effects.auto_exposure, shot.metered_range_m) {
            (Some(a), Some(d)) => a.gain(d, s.water.attenuation_per_m[1]),
            _ => 1.0,
        }
    }

    /// The marine snow in view from `world_from_camera` as billboards facing the camera: the
    /// opaque ones first, then the faint ones (smaller than [`SNOW_MIN_RADIUS_TEXELS`], drawn
    /// at it with their coverage as alpha), and how many vertices are opaque. With motion blur
    /// each sub-frame stands for `1 / samples` of the exposure, so each particle is drawn as the
    /// capsule it sweeps in that time (the camera moving by `sweep`, rotation left out), its
    /// light spread over the capsule: the sub-frames add up to a continuous streak.
    fn snow_billboards(&self, world_from_camera: &Pose, sweep: Vector3<f64>) -> (Vec<Vertex>, u32) {
        let Some(snow) = self.scene.effects.marine_snow else {
            return (Vec::new(), 0);
        };
        let [fx, fy, ..] = self.layout.wide_intrinsics;
        let particles = self.snow_in_view(world_from_camera);
        let camera_from_world = world_from_camera.inverse();
        let eye = world_from_camera.translation;
        let right = world_from_camera.transform_vector(&Vector3::x());
        let (mut opaque, mut faint) = (Vec::new(), Vec::new());
        let f = fx.min(fy);
        for p in particles {
            let z = camera_from_world.transform_point(&p.centre).z;
            let radius = f * 0.5 * p.diameter_m / z;
            let drawn = radius.max(SNOW_MIN_RADIUS_TEXELS);
            let half = drawn * z / f;
            // The sweep across the line of sight, and the capsule's axes.
            let ray = (p.centre - eye).normalize();
            let across = sweep - ray * ray.dot(&sweep);
            let (along, stretch) = match across.try_normalize(1e-12) {
                Some(a) => (a, 0.5 * across.norm() / half),
                None => (right, 0.0),
            };
            let side = ray.cross(&along);
            let alpha = (radius / drawn).powi(2) / (1.0 + 4.0 * stretch / std::f64::consts::PI);
            let corner = |a: f64, b: f64| {
                let q = p.centre + (along * a + side * b) * half;
                Vertex::snow(
                    [q.x, q.y, q.z].map(gpu_f32),
                    [a, b].map(gpu_f32),
                    [alpha, snow.albedo, stretch].map(gpu_f32),
                )
            };
            let l = 1.0 + stretch;
            let quad = [
                corner(-l, -1.0),
                corner(l, -1.0),
                corner(l, 1.0),
                corner(-l, -1.0),
                corner(l, 1.0),
                corner(-l, 1.0),
            ];
            if alpha >= 1.0 {
                opaque.extend(quad);
            } else {
                faint.extend(quad);
            }
        }
        let split = crate::cast::index_u32(opaque.len());
        opaque.extend(faint);
        (opaque, split)
    }

    /// Uploads `billboards` into the snow vertex buffer (grown when too small).
    fn upload_snow(&mut self, billboards: &[Vertex]) {
        let bytes: &[u8] = bytemuck::cast_slice(billboards);
        let size = bytes.len() as u64;
        if self.snow_vertices.as_ref().is_none_or(|b| b.size() < size) {
            self.snow_vertices = Some(self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("marine snow"),
                size: size.next_power_of_two().max(4096),
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }));
        }
        if let Some(buffer) = &self.snow_vertices {
            self.gpu.queue.write_buffer(buffer, 0, bytes);
        }
    }

    /// The sensor pass's uniforms for frame `frame_index` at auto-exposure gain `exposure_gain`.
    fn remap_uniforms(&self, frame_index: u64, exposure_gain: f64) -> RemapUniforms {
        let s = &self.scene;
        let (read, gain) = s.sensor.noise_model();
        // Gain above 1 amplifies the read noise and the shot noise's DN per electron.
        let amplified = exposure_gain.max(1.0);
        let (read, gain) = (read * amplified, gain * amplified);
        let seed = frame_seed(s.seed, frame_index);
        let [low, high] = words(seed);
        RemapUniforms {
            size: [s.camera.width, s.camera.height, s.supersample, 0],
            noise: [read, gain, 1.0 / s.sensor.gamma, 0.0].map(gpu_f32),
            seed: [low, high, pcg(low ^ pcg(high)), 0],
            gains: {
                let [r, g, b] = s.sensor.white_balance.map(gpu_f32);
                [r, g, b, 1.0]
            },
        }
    }

    /// A shot has the exposure poses the scene's motion blur needs (none without it).
    fn check_shot(&self, shot: &Shot) -> Result<(), RenderError> {
        let samples = self
            .scene
            .effects
            .motion_blur
            .map_or(0, |b| b.samples as usize);
        if shot.exposure_path.len() == samples {
            return Ok(());
        }
        Err(RenderError::Scene(format!(
            "frame {}: {} exposure poses, the scene's motion blur needs {samples}",
            shot.frame_index,
            shot.exposure_path.len()
        )))
    }

    /// The sub-frames of `shot` in drawing order, each a camera pose and a time: as many (odd,
    /// at least 3, at most the path's) as keep successive sub-frames within
    /// [`SUB_FRAME_SPACING_TEXELS`] of each other ([`Renderer::blur_texels`]), evenly over the
    /// exposure (interpolated between the path's poses) and with the middle one (the frame's
    /// own) drawn last so that its ids are the ones kept; one sub-frame without motion blur.
    fn sub_frames(&self, shot: &Shot) -> Vec<(Pose, f64)> {
        let Some(blur) = self.scene.effects.motion_blur else {
            return vec![(shot.world_from_camera, shot.time_s)];
        };
        let path = &shot.exposure_path;
        let all = path.len();
        // Sub-frame counts are small: the casts are exact.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let wanted = (self.blur_texels(path) / SUB_FRAME_SPACING_TEXELS).ceil() as usize + 1;
        let n = (wanted | 1).clamp(3, all);
        let mid = (n - 1) / 2;
        // Sub-frame j at the fraction j / (n − 1) of the exposure: between two of the path's
        // evenly spaced poses, interpolated (the motion is smooth over a few milliseconds).
        let at = |j: usize| -> (Pose, f64) {
            let f = j as f64 * (all - 1) as f64 / (n - 1) as f64;
            // A position along a short path: flooring is the intent.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let k = (f.floor() as usize).min(all - 2);
            let t = f - k as f64;
            let (a, b) = (path[k], path[k + 1]);
            let pose = Pose::new(
                a.rotation.slerp(&b.rotation, t),
                a.translation + (b.translation - a.translation) * t,
            );
            let pose = if 2 * j == n - 1 {
                shot.world_from_camera
            } else {
                pose
            };
            (
                pose,
                shot.time_s + blur.exposure_s * (f / (all - 1) as f64 - 0.5),
            )
        };
        (0..n).filter(|&j| j != mid).chain([mid]).map(at).collect()
    }

    /// How many sub-frames [`Renderer::render_shot`] draws for `shot` (for tests: the cost of
    /// motion blur, pinned without a clock).
    #[cfg(test)]
    pub(crate) fn sub_frame_count(&self, shot: &Shot) -> usize {
        self.sub_frames(shot).len()
    }

    /// How far the seabed moves in the image over an exposure path, scene texels: the largest
    /// displacement, first pose to last, of the image corners' and centre's rays cut by the
    /// plane of the seabed's highest point (the nearest, which moves the most), in the wide
    /// pinhole.
    fn blur_texels(&self, path: &[Pose]) -> f64 {
        let (Some(first), Some(last)) = (path.first(), path.last()) else {
            return 0.0;
        };
        let [fx, fy, cx, cy] = self.layout.wide_intrinsics;
        let [w, h] = self.layout.wide_size.map(f64::from);
        let mid = path[path.len() / 2];
        let mut most: f64 = 0.0;
        for (u, v) in [(0.0, 0.0), (w, 0.0), (0.0, h), (w, h), (cx, cy)] {
            let ray = mid.transform_vector(&Vector3::new((u - cx) / fx, (v - cy) / fy, 1.0));
            if ray.z >= -1e-6 {
                return f64::INFINITY;
            }
            let d = (self.seabed_top_z - mid.translation.z) / ray.z;
            let point = mid.translation + ray * d.max(0.0);
            let pixel = |pose: &Pose| {
                let p = pose.inverse().transform_point(&point);
                (p.z > 1e-6).then(|| (fx * p.x / p.z, fy * p.y / p.z))
            };
            match (pixel(first), pixel(last)) {
                (Some(a), Some(b)) => most = most.max((a.0 - b.0).hypot(a.1 - b.1)),
                _ => return f64::INFINITY,
            }
        }
        most
    }

    /// Encodes and submits one frame into `slot`'s staging buffers and starts mapping them.
    /// `shot` has been checked ([`FrameStream::submit_shot`]).
    fn submit(&mut self, slot: usize, shot: &Shot) -> InFlight {
        let gain = self.gain(shot);
        let sub_frames = self.sub_frames(shot);
        let remap_u = self.remap_uniforms(shot.frame_index, gain);
        // The camera's motion in one sub-frame's share of the exposure.
        let sweep = match shot.exposure_path.as_slice() {
            [first, .., last] => (last.translation - first.translation) / (sub_frames.len() as f64),
            _ => Vector3::zeros(),
        };
        let (snow, opaque_snow) = self.snow_billboards(&shot.world_from_camera, sweep);
        if !snow.is_empty() {
            self.upload_snow(&snow);
        }
        let uniforms: Vec<SceneUniforms> = sub_frames
            .iter()
            .map(|(pose, t)| self.scene_uniforms(pose, *t, gain))
            .collect();
        let queue = &self.gpu.queue;
        for (k, u) in uniforms.iter().enumerate() {
            queue.write_buffer(
                &self.scene_uniforms,
                SCENE_UNIFORM_STRIDE * k as u64,
                bytemuck::bytes_of(u),
            );
        }
        queue.write_buffer(&self.remap_uniforms, 0, bytemuck::bytes_of(&remap_u));
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        let t = &self.targets;
        let snow_count = crate::cast::index_u32(snow.len());
        for (k, ((pose, _), scene_u)) in sub_frames.iter().zip(&uniforms).enumerate() {
            let offset = u32::try_from(SCENE_UNIFORM_STRIDE * k as u64).unwrap_or(u32::MAX);
            let clear = scene_u.veil;
            let veil = wgpu::Color {
                r: f64::from(clear[0]),
                g: f64::from(clear[1]),
                b: f64::from(clear[2]),
                a: 1.0,
            };
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("scene"),
                    color_attachments: &[
                        attachment(&t.scene_radiance.view, veil),
                        attachment(&t.scene_ids.view, wgpu::Color::TRANSPARENT),
                    ],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &t.depth.view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(1.0),
                            store: wgpu::StoreOp::Discard,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_vertex_buffer(0, self.vertices.slice(..));
                pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
                // Seabed first (the tiles in view), then the tags in view: the same order as one
                // draw of everything, so depth ties resolve the same way.
                let [fx, fy, cx, cy] = self.layout.wide_intrinsics;
                let frustum = Frustum::new(
                    pose,
                    [fx, fy, cx, cy],
                    self.layout.wide_size.map(f64::from),
                    NEAR_M,
                );
                let seabed = visible_ranges(&self.tiles, &frustum);
                let tags = visible_ranges(&self.tag_tiles, &frustum);
                let draws = [
                    (&self.scene_pass.seabed, seabed),
                    (&self.scene_pass.tags, tags),
                ];
                for (p, ranges) in draws {
                    if ranges.iter().any(|r| !r.is_empty()) {
                        pass.set_pipeline(&p.pipeline);
                        pass.set_bind_group(0, &p.bind_group, &[offset]);
                        for range in ranges.into_iter().filter(|r| !r.is_empty()) {
                            pass.draw_indexed(range, 0, 0..1);
                        }
                    }
                }
                // The snow last, in front of what it hides (depth tested, not written).
                if let (Some(buffer), true) = (&self.snow_vertices, snow_count > 0) {
                    pass.set_vertex_buffer(0, buffer.slice(..));
                    let parts = [
                        (&self.scene_pass.snow_opaque, 0..opaque_snow),
                        (&self.scene_pass.snow_faint, opaque_snow..snow_count),
                    ];
                    for (p, range) in parts.into_iter().filter(|(_, r)| !r.is_empty()) {
                        pass.set_pipeline(&p.pipeline);
                        pass.set_bind_group(0, &p.bind_group, &[offset]);
                        pass.draw(range, 0..1);
                    }
                }
            }
            if let (Some(accumulate), Some(accum)) = (&self.accumulate_pass, &t.accum) {
                let load = if k == 0 {
                    wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT)
                } else {
                    wgpu::LoadOp::Load
                };
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("accumulate"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &accum.view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load,
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&accumulate.pipeline);
                pass.set_bind_group(0, &accumulate.bind_group, &[]);
                let weight = 1.0 / sub_frames.len() as f64;
                pass.set_blend_constant(wgpu::Color {
                    r: weight,
                    g: weight,
                    b: weight,
                    a: weight,
                });
                pass.draw(0..3, 0..1);
            }
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("remap"),
                color_attachments: &[
                    attachment(&t.output.view, wgpu::Color::BLACK),
                    attachment(&t.output_ids.view, wgpu::Color::TRANSPARENT),
                ],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.remap_pass.pipeline);
            pass.set_bind_group(0, &self.remap_pass.bind_group, &[]);
            pass.draw(0..3, 0..1);
        }
        let s = &self.slots[slot];
        for (texture, buffer) in [
            (&t.output.texture, &s.colour),
            (&t.output_ids.texture, &s.ids),
        ] {
            encoder.copy_texture_to_buffer(
                texture.as_image_copy(),
                wgpu::TexelCopyBufferInfo {
                    buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(self.padded_row),
                        rows_per_image: None,
                    },
                },
                texture.size(),
            );
        }
        let submission = self.gpu.queue.submit([encoder.finish()]);
        let (sender, mapped) = mpsc::channel();
        for buffer in [&s.colour, &s.ids] {
            let sender = sender.clone();
            buffer.map_async(wgpu::MapMode::Read, .., move |r| {
                // The receiver outlives the frame unless the stream was dropped mid-flight.
                let _ = sender.send(r);
            });
        }
        InFlight {
            slot,
            frame_index: shot.frame_index,
            world_from_camera: shot.world_from_camera,
            submission,
            mapped,
        }
    }

    /// Submits one frame outside any stream and waits until the GPU has finished it.
    pub(crate) fn submit_and_wait(&mut self, shot: &Shot) -> Result<InFlight, RenderError> {
        self.check_shot(shot)?;
        let f = self.submit(0, shot);
        self.wait(&f)?;
        Ok(f)
    }

    /// Waits for a submitted frame and copies it out of its staging buffers.
    fn collect(&self, f: &InFlight) -> Result<RenderedFrame, RenderError> {
        self.wait(f)?;
        self.read_back(f)
    }

    /// Blocks until frame `f` is rendered and its staging buffers are mapped.
    fn wait(&self, f: &InFlight) -> Result<(), RenderError> {
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(f.submission.clone()),
                timeout: None,
            })
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        for _ in 0..2 {
            f.mapped
                .recv()
                .map_err(|e| RenderError::Readback(e.to_string()))?
                .map_err(|e| RenderError::Readback(e.to_string()))?;
        }
        self.gpu.check()
    }

    /// Copies a finished, mapped frame out of its staging buffers and unmaps them.
    pub(crate) fn read_back(&self, f: &InFlight) -> Result<RenderedFrame, RenderError> {
        let (w, h) = (self.scene.camera.width, self.scene.camera.height);
        let slot = &self.slots[f.slot];
        let read = |buffer: &wgpu::Buffer| -> Result<Vec<u8>, RenderError> {
            let view = buffer
                .get_mapped_range(..)
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            let pixels = unpad_rows(&view, 4 * w as usize, self.padded_row as usize, h as usize);
            drop(view);
            buffer.unmap();
            Ok(pixels)
        };
        let rgba = read(&slot.colour)?;
        let id_bytes = read(&slot.ids)?;
        let data = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        let ids = id_bytes
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        Ok(RenderedFrame {
            frame_index: f.frame_index,
            world_from_camera: f.world_from_camera,
            rgb: RgbImage {
                width: w,
                height: h,
                data,
            },
            ids: IdImage {
                width: w,
                height: h,
                data: ids,
            },
        })
    }
}

fn attachment(
    view: &wgpu::TextureView,
    clear: wgpu::Color,
) -> Option<wgpu::RenderPassColorAttachment<'_>> {
    Some(wgpu::RenderPassColorAttachment {
        view,
        depth_slice: None,
        resolve_target: None,
        ops: wgpu::Operations {
            load: wgpu::LoadOp::Clear(clear),
            store: wgpu::StoreOp::Store,
        },
    })
}

/// Frames submitted to the GPU and not yet read back: [`FrameStream::submit`] starts frame
/// n + 1 before it waits for frame n, so the caller's work on frame n (PNG encoding, labels)
/// overlaps the rendering of frame n + 1. At most two frames are in flight.
pub struct FrameStream<'r> {
    renderer: &'r mut Renderer,
    in_flight: VecDeque<InFlight>,
}

impl FrameStream<'_> {
    /// Submits an instantaneous frame at time 0; returns the previous one once it is read back
    /// (`None` for the first).
    pub fn submit(
        &mut self,
        world_from_camera: &Pose,
        frame_index: u64,
    ) -> Result<Option<RenderedFrame>, RenderError> {
        self.submit_shot(&Shot::still(*world_from_camera, frame_index))
    }

    /// Submits a [`Shot`]; returns the previous frame once it is read back (`None` for the
    /// first). A shot needs `motion_blur.samples` exposure poses when the scene has motion
    /// blur and none when it has not.
    pub fn submit_shot(&mut self, shot: &Shot) -> Result<Option<RenderedFrame>, RenderError> {
        let samples = self
            .renderer
            .scene
            .effects
            .motion_blur
            .map_or(0, |b| b.samples as usize);
        if shot.exposure_path.len() != samples {
            return Err(RenderError::Scene(format!(
                "frame {}: {} exposure poses, the scene's motion blur needs {samples}",
                shot.frame_index,
                shot.exposure_path.len()
            )));
        }
        // Invariant: fewer than SLOTS frames in flight between calls, so a slot is free.
        let busy: Vec<usize> = self.in_flight.iter().map(|f| f.slot).collect();
        let slot = (0..SLOTS).find(|s| !busy.contains(s)).unwrap_or(0);
        let f = self.renderer.submit(slot, shot);
        self.in_flight.push_back(f);
        if self.in_flight.len() == SLOTS {
            return self.collect_oldest();
        }
        Ok(None)
    }

    /// Reads back every frame still in flight, in submission order.
    pub fn finish(mut self) -> Result<Vec<RenderedFrame>, RenderError> {
        self.drain()
    }

    fn drain(&mut self) -> Result<Vec<RenderedFrame>, RenderError> {
        let mut out = Vec::new();
        while let Some(frame) = self.collect_oldest()? {
            out.push(frame);
        }
        Ok(out)
    }

    fn collect_oldest(&mut self) -> Result<Option<RenderedFrame>, RenderError> {
        match self.in_flight.pop_front() {
            Some(f) => self.renderer.collect(&f).map(Some),
            None => Ok(None),
        }
    }
}

impl Drop for FrameStream<'_> {
    /// Waits for frames still in flight so that their staging buffers are unmapped for the
    /// next stream (their images are dropped).
    fn drop(&mut self) {
        while let Some(f) = self.in_flight.pop_front() {
            let _ = self.renderer.collect(&f);
        }
    }
}
