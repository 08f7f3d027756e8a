//! GPU resources made once per [`crate::Renderer`]: geometry buffers, render targets, the
//! pipelines (seabed and tags in the scene pass, remap) and their bind groups.
//!
//! The shaders are specialised per scene with pipeline-overridable constants (supersampled or
//! not here, the seabed texture in the albedo bake) rather than branching on uniforms: lavapipe
//! executes both sides of a branch for every fragment, so a uniform switch costs as much as all
//! of its cases.

use bytemuck::{Pod, Zeroable};
use nalgebra::Vector3;
use nekton_geom::tag::tag_point_in_tag;

use crate::albedo::Albedo;
use crate::cast::{gpu_f32, index_u32, words};
use crate::cull::{Tile, tile_triangles};
use crate::gpu::Gpu;
use crate::refine::refine;
use crate::remap::RemapLayout;
use crate::scene::{Scene, SeabedMesh};
use crate::tag36h11::row_major_data_mask;

/// Linear radiance of the scene image (read texel by texel by the sensor pass).
pub(crate) const RADIANCE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;
/// Landmark ids.
pub(crate) const ID_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
/// The 8-bit output image.
pub(crate) const OUTPUT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// Cells a side of a tag quad: the 8 of the tag and the white ring's two.
const TAG_GRID: u32 = 10;

/// One vertex of the seabed or of a tag quad.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct Vertex {
    pos: [f32; 3],
    normal: [f32; 3],
    /// Tag cell coordinates (`nekton_geom::tag`), unused on the seabed.
    uv: [f32; 2],
    /// 0 for the seabed, `landmark + 1` for a tag.
    material: u32,
    /// Row-major data bits of the tag (low, high word).
    bits: [u32; 2],
    /// The tag's fouled cells (`TagQuad::fouled_cells`, four words low first).
    cover: [u32; 4],
}

impl Vertex {
    /// A corner of a marine-snow particle's billboard (`vs_snow`): `uv` in units of the
    /// particle's radius, and where a surface has its normal, `look`: its alpha, albedo and
    /// stretch (the capsule's half-length over the radius; 0 for a disc).
    pub fn snow(pos: [f32; 3], uv: [f32; 2], look: [f32; 3]) -> Self {
        Self {
            pos,
            normal: look,
            uv,
            material: 0,
            bits: [0; 2],
            cover: [0; 4],
        }
    }
}

/// The four 32-bit words of a 128-bit mask, low first.
fn words4(v: u128) -> [u32; 4] {
    // Keeping the low 64 bits is the intent (the high ones are the next two words).
    #[allow(clippy::cast_possible_truncation)]
    let [a, b] = words(v as u64);
    let [c, d] = words((v >> 64) as u64);
    [a, b, c, d]
}

/// Per-frame uniforms of the scene pass (layout of `Frame` in `scene.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct SceneUniforms {
    pub clip_from_rel: [[f32; 4]; 4],
    pub camera_pos: [f32; 4],
    pub axis: [f32; 4],
    pub beta_d: [f32; 4],
    pub beta_b: [f32; 4],
    pub veil: [f32; 4],
    pub albedo: [f32; 4],
    pub extra: [f32; 4],
    /// Rows of the rotation camera from world.
    pub camera_rows: [[f32; 4]; 3],
    pub intrinsics: [f32; 4],
    pub distortion: [f32; 4],
    pub target: [f32; 4],
    /// The caustics' wave components (`kx, ky, amplitude, phase`).
    pub waves: [[f32; 4]; 4],
    pub sun: [f32; 4],
    pub caustic: [f32; 4],
}

/// Per-frame uniforms of the remap pass (layout of `Remap` in `remap.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(crate) struct RemapUniforms {
    pub size: [u32; 4],
    pub noise: [f32; 4],
    pub seed: [u32; 4],
    pub gains: [f32; 4],
}

fn f32x3(v: Vector3<f64>) -> [f32; 3] {
    [v.x, v.y, v.z].map(gpu_f32)
}

/// What [`build_geometry`] makes.
pub(crate) struct Geometry {
    pub vertices: Vec<Vertex>,
    /// The seabed's triangles, then the tags'.
    pub indices: Vec<u32>,
    /// The seabed's culling tiles.
    pub seabed_tiles: Vec<Tile>,
    /// One culling box per tag, in index order after the seabed's.
    pub tag_tiles: Vec<Tile>,
}

impl Geometry {
    /// World position of vertex `i`.
    #[cfg(test)]
    pub fn vertex_position(&self, i: u32) -> [f64; 3] {
        self.vertices[i as usize].pos.map(f64::from)
    }
}

/// Vertices and triangle indices of the seabed (smooth normals, facing up; refined to short
/// edges, `refine.rs`; triangles in culling tiles, `cull.rs`) followed by the tag quads, the seabed's tiles, and the number of
/// seabed indices (the tags' indices start there).
pub(crate) fn build_geometry(scene: &Scene) -> Geometry {
    let mesh = &scene.seabed;
    let mut normals = vec![Vector3::zeros(); mesh.vertices.len()];
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| Vector3::from(mesh.vertices[i as usize]));
        // Area-weighted, oriented up whatever the winding.
        let mut n = (b - a).cross(&(c - a));
        if n.z < 0.0 {
            n = -n;
        }
        for &i in t {
            normals[i as usize] += n;
        }
    }
    let (positions, normals, triangles) = refine(
        mesh.vertices.iter().map(|p| Vector3::from(*p)).collect(),
        normals,
        mesh.triangles.clone(),
    );
    let mut vertices: Vec<Vertex> = positions
        .iter()
        .zip(&normals)
        .map(|(p, n)| Vertex {
            pos: f32x3(*p),
            normal: f32x3(n.try_normalize(0.0).unwrap_or_else(Vector3::z)),
            uv: [0.0; 2],
            material: 0,
            bits: [0; 2],
            cover: [0; 4],
        })
        .collect();
    let refined = SeabedMesh {
        vertices: positions.iter().map(|p| [p.x, p.y, p.z]).collect(),
        triangles,
    };
    let (triangles, tiles) = tile_triangles(&refined);
    let mut indices: Vec<u32> = triangles.iter().flatten().copied().collect();
    let mut tag_tiles = Vec::with_capacity(scene.tags.len());
    for tag in &scene.tags {
        let mask = row_major_data_mask(tag.tag_id).unwrap_or(0);
        let normal = tag.world_from_tag.transform_vector(&-Vector3::z());
        // One quad per cell (the white ring's too): edges are straight between distorted
        // vertices, so short edges keep the cells where the camera model puts them.
        let first = index_u32(vertices.len());
        let first_index = index_u32(indices.len());
        let (mut min, mut max) = ([f64::MAX; 3], [f64::MIN; 3]);
        for k in 0..=TAG_GRID {
            for i in 0..=TAG_GRID {
                let s = 10.0 / f64::from(TAG_GRID);
                let (u, v) = (s * f64::from(i) - 1.0, s * f64::from(k) - 1.0);
                let p = tag
                    .world_from_tag
                    .transform_point(&tag_point_in_tag(u, v, tag.size_m));
                for a in 0..3 {
                    min[a] = min[a].min(p[a]);
                    max[a] = max[a].max(p[a]);
                }
                vertices.push(Vertex {
                    pos: f32x3(p),
                    normal: f32x3(normal),
                    uv: [gpu_f32(u), gpu_f32(v)],
                    material: tag.landmark + 1,
                    bits: words(mask),
                    cover: words4(tag.fouled_cells),
                });
            }
        }
        let at = |i: u32, k: u32| first + k * (TAG_GRID + 1) + i;
        for k in 0..TAG_GRID {
            for i in 0..TAG_GRID {
                let [a, b, c, d] = [at(i, k), at(i + 1, k), at(i + 1, k + 1), at(i, k + 1)];
                indices.extend([a, b, c, a, c, d]);
            }
        }
        tag_tiles.push(Tile {
            indices: first_index..index_u32(indices.len()),
            min,
            max,
        });
    }
    Geometry {
        vertices,
        indices,
        seabed_tiles: tiles,
        tag_tiles,
    }
}

/// A 2-D texture with a default view.
pub(crate) struct Target {
    pub texture: wgpu::Texture,
    pub view: wgpu::TextureView,
}

pub(crate) fn target(
    gpu: &Gpu,
    label: &str,
    size: [u32; 2],
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> Target {
    let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width: size[0],
            height: size[1],
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    });
    let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
    Target { texture, view }
}

/// The scene (output size times the supersampling) and output render targets.
pub(crate) struct Targets {
    pub scene_radiance: Target,
    pub scene_ids: Target,
    pub depth: Target,
    pub lut: Target,
    pub output: Target,
    pub output_ids: Target,
    /// With motion blur: the exposure's sum of the sub-frames' radiance (scene size).
    pub accum: Option<Target>,
}

impl Targets {
    pub fn new(
        gpu: &Gpu,
        layout: &RemapLayout,
        out_size: [u32; 2],
        supersample: u32,
        motion_blur: bool,
    ) -> Self {
        let scene_size = out_size.map(|n| n * supersample);
        use wgpu::TextureUsages as U;
        let sampled = U::RENDER_ATTACHMENT | U::TEXTURE_BINDING;
        // One channel is all the shader reads (the vignetting factor, -1 where the pixel centre
        // does not undistort): a quarter of the texture fetches of the whole entry.
        let lut = target(
            gpu,
            "vignetting",
            out_size,
            wgpu::TextureFormat::R32Float,
            U::TEXTURE_BINDING | U::COPY_DST,
        );
        gpu.queue.write_texture(
            lut.texture.as_image_copy(),
            bytemuck::cast_slice(&layout.vignetting()),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * out_size[0]),
                rows_per_image: Some(out_size[1]),
            },
            lut.texture.size(),
        );
        Self {
            scene_radiance: target(gpu, "scene radiance", scene_size, RADIANCE_FORMAT, sampled),
            scene_ids: target(gpu, "scene ids", scene_size, ID_FORMAT, sampled),
            depth: target(gpu, "depth", scene_size, DEPTH_FORMAT, U::RENDER_ATTACHMENT),
            lut,
            output: target(
                gpu,
                "output",
                out_size,
                OUTPUT_FORMAT,
                U::RENDER_ATTACHMENT | U::COPY_SRC,
            ),
            output_ids: target(
                gpu,
                "output ids",
                out_size,
                ID_FORMAT,
                U::RENDER_ATTACHMENT | U::COPY_SRC,
            ),
            accum: motion_blur
                .then(|| target(gpu, "exposure sum", scene_size, RADIANCE_FORMAT, sampled)),
        }
    }
}

fn uniform_entry(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// Bytes between the scene uniforms of successive sub-frames of one frame (motion blur) in the
/// uniform buffer: the struct rounded up to the offset alignment every adapter accepts.
pub(crate) const SCENE_UNIFORM_STRIDE: u64 =
    (size_of::<SceneUniforms>() as u64).div_ceil(256) * 256;

fn texture_entry(binding: u32, sample_type: wgpu::TextureSampleType) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn colour_targets(first: wgpu::TextureFormat) -> [Option<wgpu::ColorTargetState>; 2] {
    [Some(first.into()), Some(ID_FORMAT.into())]
}

/// A pipeline with its single bind group.
pub(crate) struct Pass {
    pub pipeline: wgpu::RenderPipeline,
    pub bind_group: wgpu::BindGroup,
}

/// What differs between the pipelines.
struct PassDesc<'a> {
    label: &'a str,
    source: &'a str,
    vertex_entry: &'a str,
    fragment_entry: &'a str,
    constants: &'a [(&'a str, f64)],
    entries: &'a [wgpu::BindGroupLayoutEntry],
    resources: &'a [wgpu::BindingResource<'a>],
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    targets: &'a [Option<wgpu::ColorTargetState>],
    depth: Option<wgpu::DepthStencilState>,
}

fn pipeline(gpu: &Gpu, desc: PassDesc<'_>) -> Pass {
    let PassDesc {
        label,
        source,
        vertex_entry,
        fragment_entry,
        constants,
        entries,
        resources,
        buffers,
        targets,
        depth,
    } = desc;
    let device = &gpu.device;
    let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    });
    let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries,
    });
    let entries: Vec<wgpu::BindGroupEntry<'_>> = resources
        .iter()
        .zip(0..)
        .map(|(r, binding)| wgpu::BindGroupEntry {
            binding,
            resource: r.clone(),
        })
        .collect();
    let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some(label),
        layout: &bind_layout,
        entries: &entries,
    });
    let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &[Some(&bind_layout)],
        immediate_size: 0,
    });
    let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(&layout),
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some(vertex_entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                ..Default::default()
            },
            buffers,
        },
        primitive: wgpu::PrimitiveState::default(),
        depth_stencil: depth,
        multisample: wgpu::MultisampleState::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some(fragment_entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants,
                ..Default::default()
            },
            targets,
        }),
        multiview_mask: None,
        cache: None,
    });
    Pass {
        pipeline,
        bind_group,
    }
}

/// The scene pass's pipelines (same shader module source, one fragment entry point each).
pub(crate) struct ScenePass {
    pub seabed: Pass,
    pub tags: Pass,
    /// Marine-snow particles that hide what is behind them (id 0 written).
    pub snow_opaque: Pass,
    /// Particles smaller than a texel, blended by their coverage (ids left alone).
    pub snow_faint: Pass,
}

/// The scene pass: the seabed (its albedo sampled from the baked texture), then the tags, then
/// the marine snow, into the wide radiance + id targets. The uniforms are bound with a dynamic
/// offset, one [`SCENE_UNIFORM_STRIDE`] per sub-frame.
pub(crate) fn scene_pass(
    gpu: &Gpu,
    uniforms: &wgpu::Buffer,
    albedo: &Albedo,
    caustics: bool,
) -> ScenePass {
    let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Uint32, 4 => Uint32x2, 5 => Uint32x4];
    let buffers = [Some(wgpu::VertexBufferLayout {
        array_stride: size_of::<Vertex>() as u64,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &attributes,
    })];
    let depth = |write: bool| wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(wgpu::CompareFunction::Less),
        stencil: wgpu::StencilState::default(),
        bias: wgpu::DepthBiasState::default(),
    };
    let stages = wgpu::ShaderStages::VERTEX_FRAGMENT;
    let targets = colour_targets(RADIANCE_FORMAT);
    let entries = [
        wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility: stages,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: true,
                min_binding_size: wgpu::BufferSize::new(size_of::<SceneUniforms>() as u64),
            },
            count: None,
        },
        texture_entry(1, wgpu::TextureSampleType::Float { filterable: true }),
        wgpu::BindGroupLayoutEntry {
            binding: 2,
            visibility: wgpu::ShaderStages::FRAGMENT,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            count: None,
        },
    ];
    let resources = [
        wgpu::BindingResource::Buffer(wgpu::BufferBinding {
            buffer: uniforms,
            offset: 0,
            size: wgpu::BufferSize::new(size_of::<SceneUniforms>() as u64),
        }),
        wgpu::BindingResource::TextureView(&albedo.view),
        wgpu::BindingResource::Sampler(&albedo.sampler),
    ];
    let keep_ids = Some(wgpu::ColorTargetState {
        format: ID_FORMAT,
        blend: None,
        write_mask: wgpu::ColorWrites::empty(),
    });
    // The seabed leaves the ids alone: they are cleared to 0 and it is drawn first.
    let seabed_targets = [targets[0].clone(), keep_ids.clone()];
    let blended = Some(wgpu::ColorTargetState {
        format: RADIANCE_FORMAT,
        blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        write_mask: wgpu::ColorWrites::ALL,
    });
    let constants = [("CAUSTICS", f64::from(u8::from(caustics)))];
    let make = |vertex_entry,
                fragment_entry,
                targets: &[Option<wgpu::ColorTargetState>],
                depth_write: bool| {
        pipeline(
            gpu,
            PassDesc {
                label: "scene",
                source: include_str!("shaders/scene.wgsl"),
                vertex_entry,
                fragment_entry,
                constants: &constants,
                entries: &entries,
                resources: &resources,
                buffers: &buffers,
                targets,
                depth: Some(depth(depth_write)),
            },
        )
    };
    ScenePass {
        seabed: make("vs_seabed", "fs_seabed", &seabed_targets, true),
        tags: make("vs_main", "fs_tag", &targets, true),
        snow_opaque: make(
            "vs_snow",
            "fs_snow",
            &[blended.clone(), Some(ID_FORMAT.into())],
            false,
        ),
        snow_faint: make("vs_snow", "fs_snow", &[blended, keep_ids], false),
    }
}

/// Motion blur's accumulation: one sub-frame's scene radiance times the blend constant (the
/// sub-frame's weight, `1 / sub-frames`), added to the exposure's sum.
pub(crate) fn accumulate_pass(gpu: &Gpu, targets: &Targets) -> Pass {
    let additive = wgpu::BlendComponent {
        src_factor: wgpu::BlendFactor::Constant,
        dst_factor: wgpu::BlendFactor::One,
        operation: wgpu::BlendOperation::Add,
    };
    pipeline(
        gpu,
        PassDesc {
            label: "accumulate",
            source: concat!(
                include_str!("shaders/fullscreen.wgsl"),
                include_str!("shaders/accumulate.wgsl")
            ),
            vertex_entry: "vs_main",
            fragment_entry: "fs_accumulate",
            constants: &[],
            entries: &[texture_entry(
                0,
                wgpu::TextureSampleType::Float { filterable: false },
            )],
            resources: &[wgpu::BindingResource::TextureView(
                &targets.scene_radiance.view,
            )],
            buffers: &[],
            targets: &[Some(wgpu::ColorTargetState {
                format: RADIANCE_FORMAT,
                blend: Some(wgpu::BlendState {
                    color: additive,
                    alpha: additive,
                }),
                write_mask: wgpu::ColorWrites::ALL,
            })],
            depth: None,
        },
    )
}

/// The remap pass (the sensor): scene targets (box-averaged when supersampled, vignetting from the LUT)
/// into the output targets, specialised on whether the scene is supersampled.
pub(crate) fn remap_pass(
    gpu: &Gpu,
    uniforms: &wgpu::Buffer,
    targets: &Targets,
    supersample: u32,
) -> Pass {
    use wgpu::TextureSampleType as T;
    let entries = [
        uniform_entry(0, wgpu::ShaderStages::FRAGMENT),
        texture_entry(1, T::Float { filterable: false }),
        texture_entry(2, T::Float { filterable: false }),
        texture_entry(3, T::Uint),
    ];
    let resources = [
        uniforms.as_entire_binding(),
        wgpu::BindingResource::TextureView(&targets.lut.view),
        // The exposure's sum with motion blur, the one scene image without.
        wgpu::BindingResource::TextureView(
            &targets
                .accum
                .as_ref()
                .unwrap_or(&targets.scene_radiance)
                .view,
        ),
        wgpu::BindingResource::TextureView(&targets.scene_ids.view),
    ];
    pipeline(
        gpu,
        PassDesc {
            label: "remap",
            source: concat!(
                include_str!("shaders/fullscreen.wgsl"),
                include_str!("shaders/remap.wgsl")
            ),
            vertex_entry: "vs_main",
            fragment_entry: "fs_main",
            constants: &[("SUPERSAMPLED", f64::from(u8::from(supersample > 1)))],
            entries: &entries,
            resources: &resources,
            buffers: &[],
            targets: &colour_targets(OUTPUT_FORMAT),
            depth: None,
        },
    )
}
