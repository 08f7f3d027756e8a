//! Rendered images: the 8-bit RGB image, the landmark-id buffer, and the tag visibility they
//! give (visible pixels over projected area).

use std::collections::BTreeMap;

use nalgebra::Vector2;
use nekton_geom::{PinholeRadtan, Pose, tag};

use crate::{RenderError, TagQuad};

/// Samples per tag edge when measuring the projected (distorted, so curved) tag outline.
const OUTLINE_SAMPLES_PER_EDGE: usize = 64;

/// An 8-bit RGB image, rows top to bottom, `stride = 3 * width` bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `height` rows of `width` RGB triples.
    pub data: Vec<u8>,
}

impl RgbImage {
    /// Bytes per row.
    pub fn stride(&self) -> usize {
        3 * self.width as usize
    }

    /// The RGB triple of pixel `(x, y)`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = y as usize * self.stride() + 3 * x as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// The image as PNG bytes (8-bit RGB).
    pub fn encode_png(&self) -> Result<Vec<u8>, RenderError> {
        let mut out = Vec::new();
        image::ImageEncoder::write_image(
            image::codecs::png::PngEncoder::new(&mut out),
            &self.data,
            self.width,
            self.height,
            image::ExtendedColorType::Rgb8,
        )
        .map_err(|e| RenderError::Encode(e.to_string()))?;
        Ok(out)
    }
}

/// The landmark-id buffer: per pixel `0` (seabed, water, a tag's white ring) or `landmark + 1`
/// where the black-bordered square of that tag is seen.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IdImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// `height` rows of `width` ids.
    pub data: Vec<u32>,
}

impl IdImage {
    /// The id of pixel `(x, y)`.
    pub fn id(&self, x: u32, y: u32) -> u32 {
        self.data[y as usize * self.width as usize + x as usize]
    }

    /// Number of pixels showing each landmark, by landmark index (sorted).
    pub fn landmark_pixel_counts(&self) -> BTreeMap<u32, u64> {
        let mut counts = BTreeMap::new();
        for &id in self.data.iter().filter(|&&id| id != 0) {
            *counts.entry(id - 1).or_insert(0) += 1;
        }
        counts
    }
}

/// One rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderedFrame {
    /// The index it was rendered with (drives the noise stream).
    pub frame_index: u64,
    /// The camera pose it was rendered from, T_W_C.
    pub world_from_camera: Pose,
    /// The image.
    pub rgb: RgbImage,
    /// The landmark-id buffer, same resolution.
    pub ids: IdImage,
}

/// Area in square pixels of a tag's black square as the camera images it (distorted, so each
/// edge is sampled densely), whether or not it lies inside the image; `None` when part of it
/// is behind the camera.
pub fn projected_tag_area(
    camera: &PinholeRadtan,
    camera_from_tag: &Pose,
    size_m: f64,
) -> Option<f64> {
    let corners = tag::tag_corners_in_tag(size_m);
    let mut outline: Vec<Vector2<f64>> = Vec::with_capacity(4 * OUTLINE_SAMPLES_PER_EDGE);
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        for s in 0..OUTLINE_SAMPLES_PER_EDGE {
            let t = s as f64 / OUTLINE_SAMPLES_PER_EDGE as f64;
            let p = camera_from_tag.transform_point(&(a + (b - a) * t));
            outline.push(camera.project(&p)?);
        }
    }
    let twice: f64 = (0..outline.len())
        .map(|i| {
            let (p, q) = (outline[i], outline[(i + 1) % outline.len()]);
            p.x * q.y - q.x * p.y
        })
        .sum();
    Some(twice.abs() / 2.0)
}

/// `visible pixels / projected area` of one tag (see [`projected_tag_area`]); `None` when the
/// area is undefined or zero.
pub fn visible_fraction(
    camera: &PinholeRadtan,
    world_from_camera: &Pose,
    world_from_tag: &Pose,
    size_m: f64,
    visible_pixels: u64,
) -> Option<f64> {
    let camera_from_tag = world_from_camera.inverse() * *world_from_tag;
    let area = projected_tag_area(camera, &camera_from_tag, size_m)?;
    (area > 0.0).then(|| visible_pixels as f64 / area)
}

/// [`visible_fraction`] of every tag in `tags` that shows at least one pixel in `frame`, by
/// landmark. The same as [`crate::Renderer::visible_fractions`], usable while the renderer is
/// borrowed by a stream.
pub fn tag_visible_fractions(
    camera: &PinholeRadtan,
    tags: &[TagQuad],
    frame: &RenderedFrame,
) -> BTreeMap<u32, f64> {
    let counts = frame.ids.landmark_pixel_counts();
    tags.iter()
        .filter_map(|t| {
            let n = *counts.get(&t.landmark)?;
            let f = visible_fraction(
                camera,
                &frame.world_from_camera,
                &t.world_from_tag,
                t.size_m,
                n,
            )?;
            Some((t.landmark, f))
        })
        .collect()
}
