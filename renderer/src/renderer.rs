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
use crate::frame::{IdImage, RenderedFrame, RgbImage, tag_visible_fractions};
use crate::gpu::Gpu;
use crate::hash::{frame_seed, pcg};
use crate::pipeline::{self, Pass, RemapUniforms, ScenePass, SceneUniforms, Targets};
use crate::readback::{padded_bytes_per_row, unpad_rows};
use crate::remap::RemapLayout;
use crate::scene::{LAMP_INTENSITY_PER_W, LAMP_VEIL_PER_INTENSITY, Scene};

/// Near plane of the wide pinhole, metres (the depth mapping has no far plane).
const NEAR_M: f64 = 0.02;
/// Tags are drawn this much nearer the camera in depth only (see `scene.wgsl`), metres.
const TAG_DEPTH_PULL_M: f64 = 0.01;
/// Frames in flight in a [`FrameStream`].
const SLOTS: usize = 2;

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
        let targets = Targets::new(&gpu, &layout, out_size, scene.supersample);
        let uniform = |label, size: usize| {
            gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size as u64,
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let scene_uniforms = uniform("scene uniforms", size_of::<SceneUniforms>());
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
        let scene_pass = pipeline::scene_pass(&gpu, &scene_uniforms, &albedo);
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

    /// Renders one frame from `world_from_camera` (T_W_C, OpenCV camera frame) and reads it
    /// back. `frame_index` selects the noise stream.
    pub fn render(
        &mut self,
        world_from_camera: &Pose,
        frame_index: u64,
    ) -> Result<RenderedFrame, RenderError> {
        let mut stream = self.stream();
        let first = stream.submit(world_from_camera, frame_index)?;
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

    /// Renders `frames` (pose, frame index) in order, handing each finished frame to `sink`
    /// while the next one renders; at most two frames are held at any time.
    pub fn render_sequence<I, E>(
        &mut self,
        frames: I,
        mut sink: impl FnMut(RenderedFrame) -> Result<(), E>,
    ) -> Result<(), E>
    where
        I: IntoIterator<Item = (Pose, u64)>,
        E: From<RenderError>,
    {
        let mut stream = self.stream();
        for (pose, index) in frames {
            if let Some(done) = stream.submit(&pose, index)? {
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

    fn scene_uniforms(&self, world_from_camera: &Pose) -> SceneUniforms {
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
        let exposure = s.sensor.exposure;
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
        }
    }

    fn remap_uniforms(&self, frame_index: u64) -> RemapUniforms {
        let s = &self.scene;
        let (read, gain) = s.sensor.noise_model();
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

    /// Encodes and submits one frame into `slot`'s staging buffers and starts mapping them.
    fn submit(&mut self, slot: usize, world_from_camera: &Pose, frame_index: u64) -> InFlight {
        let scene_u = self.scene_uniforms(world_from_camera);
        let remap_u = self.remap_uniforms(frame_index);
        let queue = &self.gpu.queue;
        queue.write_buffer(&self.scene_uniforms, 0, bytemuck::bytes_of(&scene_u));
        queue.write_buffer(&self.remap_uniforms, 0, bytemuck::bytes_of(&remap_u));
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        let clear = scene_u.veil;
        let veil = wgpu::Color {
            r: f64::from(clear[0]),
            g: f64::from(clear[1]),
            b: f64::from(clear[2]),
            a: 1.0,
        };
        let t = &self.targets;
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
            // Seabed first (the tiles in view), then the tags in view: the same order as one draw of
            // everything, so depth ties resolve the same way.
            let [fx, fy, cx, cy] = self.layout.wide_intrinsics;
            let frustum = Frustum::new(
                world_from_camera,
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
                    pass.set_bind_group(0, &p.bind_group, &[]);
                    for range in ranges.into_iter().filter(|r| !r.is_empty()) {
                        pass.draw_indexed(range, 0, 0..1);
                    }
                }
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
        let submission = queue.submit([encoder.finish()]);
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
            frame_index,
            world_from_camera: *world_from_camera,
            submission,
            mapped,
        }
    }

    /// Submits one frame outside any stream and waits until the GPU has finished it.
    pub(crate) fn submit_and_wait(
        &mut self,
        world_from_camera: &Pose,
        frame_index: u64,
    ) -> Result<InFlight, RenderError> {
        let f = self.submit(0, world_from_camera, frame_index);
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
    /// Submits a frame; returns the previous one once it is read back (`None` for the first).
    pub fn submit(
        &mut self,
        world_from_camera: &Pose,
        frame_index: u64,
    ) -> Result<Option<RenderedFrame>, RenderError> {
        // Invariant: fewer than SLOTS frames in flight between calls, so a slot is free.
        let busy: Vec<usize> = self.in_flight.iter().map(|f| f.slot).collect();
        let slot = (0..SLOTS).find(|s| !busy.contains(s)).unwrap_or(0);
        let f = self.renderer.submit(slot, world_from_camera, frame_index);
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
