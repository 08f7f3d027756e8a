//! The seabed albedo, baked once per [`crate::Renderer`] into a mipmapped texture.
//!
//! The procedural sand / rock / mud (`shaders/albedo.wgsl`, seeded by [`Scene::texture_seed`])
//! costs 80-120 hash evaluations per fragment; on lavapipe that was most of a frame. It is
//! evaluated once instead, at the centre of every texel of a grid over the seabed mesh's
//! extent, with the texel as its footprint (octaves finer than a texel fade out before they
//! alias); each mip level is the 2x2 box average of the level below, and the scene pass samples
//! the result trilinearly, so a pixel that covers many texels sees their average.
//!
//! The texel is the footprint of one wide-image texel at [`ALBEDO_ALTITUDE_M`] (about 5 mm for a
//! 640-pixel, 80° camera), or [`Scene::albedo_texel_m`]. Memory is 4 bytes per texel plus a
//! third for the mips; a side is capped at [`ALBEDO_MAX_SIDE`] texels (about 360 MB at most), so
//! a seabed wider than `ALBEDO_MAX_SIDE` texels (41 m at 5 mm) gets coarser texels instead and
//! loses its finest detail when seen from low altitude.

use wgpu::util::DeviceExt as _;

use crate::cast::{gpu_f32, words};
use crate::gpu::Gpu;
use crate::scene::{Scene, SeabedTexture};

/// Lowest camera altitude the default texel is fine enough for, metres: one texel per wide-image
/// texel straight down from here (higher up, pixels cover several texels and the mips average
/// them; lower down, the texture is magnified and looks soft).
pub const ALBEDO_ALTITUDE_M: f64 = 2.0;
/// Largest side of the albedo texture, texels (also capped by the adapter).
pub const ALBEDO_MAX_SIDE: u32 = 8192;
/// Mip levels. Sides are multiples of `2^(ALBEDO_MIP_LEVELS - 1)`, so every level halves
/// exactly and is the plain 2x2 box average of the one below.
pub(crate) const ALBEDO_MIP_LEVELS: u32 = 9;
const MIP_ALIGN: u32 = 1 << (ALBEDO_MIP_LEVELS - 1);
/// Texel format: linear 8-bit RGB (A = 1).
pub(crate) const ALBEDO_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// Where the albedo texture lies on the seabed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlbedoLayout {
    /// World `(x, y)` of the texture's corner: texel `(i, j)` covers
    /// `origin + [i, i + 1) x [j, j + 1)` texels (`j` grows with y).
    pub origin: [f64; 2],
    /// Side of a texel, metres.
    pub texel_m: f64,
    /// Size of level 0, texels.
    pub size: [u32; 2],
    /// Mip levels, level 0 included.
    pub mip_levels: u32,
}

impl AlbedoLayout {
    /// The layout over `scene`'s seabed mesh (a 1 m square at the origin if it has no vertex)
    /// for a device whose textures are at most `max_side` texels wide.
    pub fn new(scene: &Scene, max_side: u32) -> Self {
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for v in &scene.seabed.vertices {
            for a in 0..2 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
        if lo[0] > hi[0] {
            (lo, hi) = ([-0.5; 2], [0.5; 2]);
        }
        let c = &scene.camera;
        let target = scene.albedo_texel_m.unwrap_or_else(|| {
            ALBEDO_ALTITUDE_M / (c.fx.max(c.fy) * f64::from(scene.supersample.max(1)))
        });
        let cap = (max_side.min(ALBEDO_MAX_SIDE) / MIP_ALIGN).max(1) * MIP_ALIGN;
        let extent = [hi[0] - lo[0], hi[1] - lo[1]];
        let texel_m = extent
            .iter()
            .fold(target, |t, &e| t.max(e / f64::from(cap)));
        let size = extent.map(|e| {
            let blocks = (e / texel_m / f64::from(MIP_ALIGN)).ceil().max(1.0);
            // A whole number of blocks; texel_m ≥ extent / cap keeps it at most cap / MIP_ALIGN
            // (up to rounding), and `min` clamps what rounding adds: nothing truncates.
            #[allow(clippy::cast_possible_truncation)]
            let blocks = blocks as u32;
            (blocks * MIP_ALIGN).min(cap)
        });
        let origin =
            std::array::from_fn(|a| 0.5 * (lo[a] + hi[a]) - 0.5 * f64::from(size[a]) * texel_m);
        Self {
            origin,
            texel_m,
            size,
            mip_levels: ALBEDO_MIP_LEVELS,
        }
    }

    /// World `(x, y)` of the centre of level-0 texel `(i, j)`.
    pub fn texel_centre(&self, i: u32, j: u32) -> [f64; 2] {
        [
            self.origin[0] + (f64::from(i) + 0.5) * self.texel_m,
            self.origin[1] + (f64::from(j) + 0.5) * self.texel_m,
        ]
    }

    /// Bytes of GPU memory the texture takes, all levels.
    pub fn bytes(&self) -> u64 {
        (0..self.mip_levels)
            .map(|k| 4 * u64::from(self.size[0] >> k) * u64::from(self.size[1] >> k))
            .sum()
    }
}

/// The baked texture, a view of all its levels and the trilinear sampler the scene pass uses.
pub(crate) struct Albedo {
    pub layout: AlbedoLayout,
    /// Only tests read it back; the view alone would keep it alive too.
    #[cfg_attr(not(test), expect(dead_code))]
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
    pub sampler: wgpu::Sampler,
}

/// Uniforms of `albedo.wgsl` (layout of `Bake`).
#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct BakeUniforms {
    origin: [f32; 2],
    texel: f32,
    unused: f32,
    seed: [u32; 4],
}

impl BakeUniforms {
    fn new(origin: [f64; 2], texel_m: f64, texture_seed: u64) -> Self {
        let [low, high] = words(texture_seed);
        Self {
            origin: origin.map(gpu_f32),
            texel: gpu_f32(texel_m),
            unused: 0.0,
            seed: [low, crate::hash::pcg(high), 0, 0],
        }
    }
}

fn texture_constant(texture: SeabedTexture) -> f64 {
    match texture {
        SeabedTexture::Sand => 0.0,
        SeabedTexture::Rock => 1.0,
        SeabedTexture::Mud => 2.0,
    }
}

/// One full-screen pipeline of `albedo.wgsl` writing [`ALBEDO_FORMAT`].
fn pipeline(
    gpu: &Gpu,
    entry: &str,
    texture: SeabedTexture,
    entries: &[wgpu::BindGroupLayoutEntry],
) -> (wgpu::RenderPipeline, wgpu::BindGroupLayout) {
    let device = &gpu.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("albedo"),
        source: wgpu::ShaderSource::Wgsl(
            concat!(
                include_str!("shaders/fullscreen.wgsl"),
                include_str!("shaders/albedo.wgsl")
            )
            .into(),
        ),
    });
    let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(entry),
        entries,
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(entry),
        bind_group_layouts: &[Some(&bind_layout)],
        immediate_size: 0,
    });
    let constants = [("TEXTURE", texture_constant(texture))];
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(entry),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("vs_main"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: None,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                // The downsampling entry point does not use the constant.
                constants: if entry == "fs_downsample" {
                    &[]
                } else {
                    &constants
                },
                ..Default::default()
            },
            targets: &[Some(ALBEDO_FORMAT.into())],
        }),
        multiview_mask: None,
        cache: None,
    });
    (pipeline, bind_layout)
}

fn uniform_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn texture_entry(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: false },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn level_view(texture: &wgpu::Texture, level: u32) -> wgpu::TextureView {
    texture.create_view(&wgpu::TextureViewDescriptor {
        base_mip_level: level,
        mip_level_count: Some(1),
        ..Default::default()
    })
}

/// One full-screen draw into `target`.
fn draw(
    encoder: &mut wgpu::CommandEncoder,
    target: &wgpu::TextureView,
    pipeline: &wgpu::RenderPipeline,
    bind_group: &wgpu::BindGroup,
) {
    let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("albedo"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: target,
            depth_slice: None,
            resolve_target: None,
            ops: wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                store: wgpu::StoreOp::Store,
            },
        })],
        depth_stencil_attachment: None,
        timestamp_writes: None,
        occlusion_query_set: None,
        multiview_mask: None,
    });
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, bind_group, &[]);
    pass.draw(0..3, 0..1);
}

impl Albedo {
    /// Bakes `scene`'s albedo: level 0 from the procedural texture, then each level from the one
    /// below, all on the GPU in one submission.
    pub fn bake(gpu: &Gpu, scene: &Scene) -> Self {
        let layout = AlbedoLayout::new(scene, gpu.max_texture_side());
        let device = &gpu.device;
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("albedo"),
            size: wgpu::Extent3d {
                width: layout.size[0],
                height: layout.size[1],
                depth_or_array_layers: 1,
            },
            mip_level_count: layout.mip_levels,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: ALBEDO_FORMAT,
            usage: wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("bake uniforms"),
            contents: bytemuck::bytes_of(&BakeUniforms::new(
                layout.origin,
                layout.texel_m,
                scene.texture_seed,
            )),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        let (bake, bake_layout) = pipeline(gpu, "fs_bake", scene.texture, &[uniform_entry(0)]);
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("bake"),
            layout: &bake_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniforms.as_entire_binding(),
            }],
        });
        draw(&mut encoder, &level_view(&texture, 0), &bake, &bind_group);
        let (down, down_layout) =
            pipeline(gpu, "fs_downsample", scene.texture, &[texture_entry(2)]);
        for level in 1..layout.mip_levels {
            let finer = level_view(&texture, level - 1);
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("downsample"),
                layout: &down_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::TextureView(&finer),
                }],
            });
            draw(
                &mut encoder,
                &level_view(&texture, level),
                &down,
                &bind_group,
            );
        }
        gpu.queue.submit([encoder.finish()]);
        // Baking takes a while (seconds for the largest textures): wait here rather than in the
        // first frame, so that frame times mean the same for every frame.
        let _ = gpu.device.poll(wgpu::PollType::wait_indefinitely());
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("albedo trilinear"),
            address_mode_u: wgpu::AddressMode::ClampToEdge,
            address_mode_v: wgpu::AddressMode::ClampToEdge,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            ..Default::default()
        });
        Self {
            layout,
            texture,
            view,
            sampler,
        }
    }

    /// `[origin x, origin y, 1 / extent x, 1 / extent y]`: what the scene pass maps world xy to
    /// texture coordinates with.
    pub fn mapping(&self) -> [f32; 4] {
        let l = &self.layout;
        let extent = l.size.map(|n| f64::from(n) * l.texel_m);
        [l.origin[0], l.origin[1], 1.0 / extent[0], 1.0 / extent[1]].map(gpu_f32)
    }
}

/// Test access: GPU readback of the texture and the procedural albedo at arbitrary points.
#[cfg(test)]
pub(crate) mod probe {
    use super::*;
    use crate::readback::{padded_bytes_per_row, unpad_rows};

    /// Copies `texture`'s level `level` (or a `size` texel region of it) back, RGBA per texel,
    /// rows in order.
    pub fn read_texture(
        gpu: &Gpu,
        texture: &wgpu::Texture,
        level: u32,
        size: [u32; 2],
    ) -> Vec<[u8; 4]> {
        let padded = padded_bytes_per_row(size[0], 4);
        let buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("albedo readback"),
            size: u64::from(padded) * u64::from(size[1]),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture,
                mip_level: level,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &buffer,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(padded),
                    rows_per_image: None,
                },
            },
            wgpu::Extent3d {
                width: size[0],
                height: size[1],
                depth_or_array_layers: 1,
            },
        );
        gpu.queue.submit([encoder.finish()]);
        buffer.map_async(wgpu::MapMode::Read, .., |r| {
            r.unwrap_or_else(|e| panic!("{e}"));
        });
        gpu.device
            .poll(wgpu::PollType::wait_indefinitely())
            .unwrap_or_else(|e| panic!("{e}"));
        let view = buffer
            .get_mapped_range(..)
            .unwrap_or_else(|e| panic!("{e}"));
        let bytes = unpad_rows(
            &view,
            4 * size[0] as usize,
            padded as usize,
            size[1] as usize,
        );
        bytes
            .chunks_exact(4)
            .map(|p| [p[0], p[1], p[2], p[3]])
            .collect()
    }

    /// The procedural albedo of `scene` at each world point `(x, y)`, band-limited to
    /// `texel_m` and quantised like the bake (through `fs_probe`, a separate render).
    pub fn albedo_at(gpu: &Gpu, scene: &Scene, texel_m: f64, points: &[[f64; 2]]) -> Vec<[u8; 4]> {
        let n = u32::try_from(points.len()).unwrap();
        let device = &gpu.device;
        let size = wgpu::Extent3d {
            width: n,
            height: 1,
            depth_or_array_layers: 1,
        };
        let texels: Vec<[f32; 4]> = points
            .iter()
            .map(|p| [gpu_f32(p[0]), gpu_f32(p[1]), 0.0, 0.0])
            .collect();
        let point_texture = device.create_texture_with_data(
            &gpu.queue,
            &wgpu::TextureDescriptor {
                label: Some("probe points"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba32Float,
                usage: wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            },
            wgpu::util::TextureDataOrder::LayerMajor,
            bytemuck::cast_slice(&texels),
        );
        let target = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("probe"),
            size,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: ALBEDO_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("probe uniforms"),
            contents: bytemuck::bytes_of(&BakeUniforms::new([0.0; 2], texel_m, scene.texture_seed)),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let (probe, layout) = pipeline(
            gpu,
            "fs_probe",
            scene.texture,
            &[uniform_entry(0), texture_entry(1)],
        );
        let points_view = point_texture.create_view(&Default::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("probe"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&points_view),
                },
            ],
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        draw(
            &mut encoder,
            &target.create_view(&Default::default()),
            &probe,
            &bind_group,
        );
        gpu.queue.submit([encoder.finish()]);
        read_texture(gpu, &target, 0, [n, 1])
    }
}

#[cfg(test)]
mod tests {
    use nekton_geom::PinholeRadtan;

    use super::*;
    use crate::SeabedMesh;

    fn scene(side_m: f64) -> Scene {
        let h = side_m / 2.0;
        let mesh = SeabedMesh {
            vertices: vec![
                [-h, -h, -8.0],
                [h, -h, -8.0],
                [h, 0.5 * h, -8.0],
                [0.3, h, -8.0],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        Scene::new(PinholeRadtan::from_hfov(640, 480, 80.0, [0.0; 4]), mesh)
    }

    fn covers(l: &AlbedoLayout, s: &Scene) -> bool {
        s.seabed.vertices.iter().all(|v| {
            (0..2).all(|a| {
                v[a] >= l.origin[a] && v[a] <= l.origin[a] + f64::from(l.size[a]) * l.texel_m
            })
        })
    }

    #[test]
    fn default_texel_is_one_pixel_from_the_lowest_altitude_and_sides_halve_to_the_last_mip() {
        let s = scene(14.0);
        let l = AlbedoLayout::new(&s, 16384);
        let fx = s.camera.fx;
        // 640 px over 80°: fx = 381 px, 5.2 mm per pixel at 2 m; sides round up, not down.
        assert!(
            (l.texel_m - ALBEDO_ALTITUDE_M / fx).abs() < 1e-12,
            "{}",
            l.texel_m
        );
        assert_eq!(l.size, [2816, 2816]);
        assert!(l.size.iter().all(|n| n % (1 << (l.mip_levels - 1)) == 0));
        assert!(covers(&l, &s));
        // Level 0 plus a third for the mips (a little less: the chain stops at 9 levels).
        let level0 = 4 * 2816 * 2816;
        assert!(
            l.bytes() > level0 && l.bytes() < level0 * 4 / 3 + 1,
            "{}",
            l.bytes()
        );
        // Supersampling halves the texel.
        let mut s2 = s;
        s2.supersample = 2;
        assert!((AlbedoLayout::new(&s2, 16384).texel_m - l.texel_m / 2.0).abs() < 1e-12);
    }

    #[test]
    fn large_seabeds_get_coarser_texels_within_the_side_cap() {
        let s = scene(100.0);
        let l = AlbedoLayout::new(&s, 16384);
        assert_eq!(l.size, [ALBEDO_MAX_SIDE; 2]);
        assert!((l.texel_m - 100.0 / f64::from(ALBEDO_MAX_SIDE)).abs() < 1e-12);
        assert!(covers(&l, &s));
        // The adapter's own limit applies too.
        let small = AlbedoLayout::new(&s, 4096);
        assert_eq!(small.size, [4096; 2]);
        assert!(covers(&small, &s));
        // An explicit texel wins where it fits.
        let mut coarse = s;
        coarse.albedo_texel_m = Some(0.05);
        let c = AlbedoLayout::new(&coarse, 16384);
        assert_eq!((c.texel_m, c.size), (0.05, [2048; 2]));
        // Texel centres step by one texel from half a texel inside the corner.
        let [x, y] = c.texel_centre(3, 4);
        assert!((x - (c.origin[0] + 3.5 * 0.05)).abs() < 1e-12);
        assert!((y - (c.origin[1] + 4.5 * 0.05)).abs() < 1e-12);
    }
}
