//! Off-screen wgpu renderer of Nekton's camera images: a downward camera over a textured
//! seabed with AprilTag fiducials, seen through water, with the landmark-id buffer that the
//! labels' `visible_fraction` comes from.
//!
//! Input is plain data ([`Scene`]: the seabed mesh, texture kind and seed, tags, water, lamp,
//! camera model, sensor, seed), so the renderer depends only on `nekton-geom` and wgpu. A
//! [`Renderer`] holds one device and its pipelines (seabed, tags, remap) for the whole scene:
//! 0. once per renderer, the **albedo bake** evaluates the procedural seeded seabed albedo
//!    ([`SeabedTexture`]) at every texel of a mipmapped texture over the seabed
//!    ([`AlbedoLayout`]: about 5 mm texels, at most [`ALBEDO_MAX_SIDE`] a side);
//! 1. the **scene pass** draws the seabed (the tiles of it in view, `cull.rs`, against the
//!    undistorted pinhole image that bounds every output pixel's ray; that texture, sampled
//!    trilinearly) and the tags (exact tag36h11 cells, [`tag36h11`], one quad per cell) straight
//!    into the distorted image, `supersample` times finer than the output: each vertex is
//!    projected through the camera's radtan distortion (the formula of nekton-geom's
//!    `PinholeRadtan::project`, which the labels use too), and the meshes are fine enough that
//!    straight edges between distorted vertices stay within a small fraction of a pixel; it
//!    shades with sunlight falling off with depth and the lamp at the camera, and applies the
//!    water model of Akkaynak & Treibitz ([`water`]) along each ray (per vertex on the seabed,
//!    whose edges are kept short by `refine.rs`; per fragment on the tags); it also writes the
//!    landmark id;
//! 2. the **remap pass** (the sensor) gives each output pixel the mean of its `supersample²` texels and the
//!    id at its centre; then vignetting (per pixel from the ray nekton-geom's
//!    `PinholeRadtan::undistort_pixel` assigns to its centre, a table made on the CPU; pixels
//!    whose centre does not undistort are black), the tone curve, seeded shot + read noise and
//!    8-bit quantisation.
//!
//! The seabed texture and the supersampling are pipeline constants, not uniforms: lavapipe
//! runs every side of a branch, so the shaders are specialised per scene (`pipeline.rs`,
//! `albedo.rs`).
//!
//! Output ([`RenderedFrame`]): an RGB8 image and a `u32` id per pixel (0 = seabed, water or a
//! tag's white ring; `landmark + 1` on a tag's black square), both at the camera resolution.
//! Readback goes through staging buffers with rows padded to `COPY_BYTES_PER_ROW_ALIGNMENT`
//! ([`readback`]); [`FrameStream`] keeps two frames in flight so the GPU renders frame n + 1
//! while frame n is read back, and [`Renderer::render_pipelined`] encodes finished frames on
//! the rayon pool through a bounded queue, handing them back in order.
//!
//! Adapter: Vulkan or GL; on a machine without a GPU, Mesa's lavapipe (Debian package
//! `mesa-vulkan-drivers`). `NEKTON_BACKEND=vulkan|gl` forces one ([`gpu`]). Everything is
//! deterministic for a given adapter: the same scene, seed and frame index give the same bytes.

mod albedo;
pub mod bench;
mod cast;
mod cull;
pub mod effects;
mod frame;
pub mod gpu;
mod hash;
mod pipeline;
mod pipelined;
pub mod readback;
mod refine;
mod remap;
mod renderer;
mod scene;
pub mod tag36h11;
pub mod water;

#[cfg(test)]
mod testdata;
#[cfg(test)]
mod tests;

pub use albedo::{ALBEDO_ALTITUDE_M, ALBEDO_MAX_SIDE, AlbedoLayout};
pub use effects::{AutoExposure, Caustics, Effects, MarineSnow, MotionBlur, Particle, Shot};
pub use frame::{
    IdImage, RenderedFrame, RgbImage, projected_tag_area, tag_visible_fractions, visible_fraction,
};
pub use hash::frame_seed;
pub use pipelined::default_queue_depth;
pub use renderer::{FrameStream, Renderer};
pub use scene::{
    Ambient, LAMP_INTENSITY_PER_W, LAMP_VEIL_PER_INTENSITY, Lamp, Scene, SeabedMesh, SeabedTexture,
    Sensor, TagQuad,
};
pub use water::{Jerlov, WaterOptics};

/// Why rendering failed. Display is one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No adapter on the allowed backends.
    #[error(
        "no GPU adapter found (backends {backends}): install Mesa's Vulkan driver (apt-get install mesa-vulkan-drivers), or set NEKTON_BACKEND=gl"
    )]
    NoAdapter {
        /// The backends that were tried.
        backends: String,
    },
    /// `NEKTON_BACKEND` has an unknown value.
    #[error("NEKTON_BACKEND={0:?}: expected vulkan or gl")]
    BadBackend(String),
    /// The adapter refused the device.
    #[error("cannot open a device on {adapter}: {message}")]
    Device {
        /// The adapter's name and backend.
        adapter: String,
        /// What wgpu said.
        message: String,
    },
    /// The scene cannot be rendered; names the field.
    #[error("scene: {0}")]
    Scene(String),
    /// The GPU reported an error (validation, out of memory, lost device).
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Reading a frame back failed.
    #[error("GPU readback: {0}")]
    Readback(String),
    /// PNG encoding failed.
    #[error("PNG encoding: {0}")]
    Encode(String),
}
