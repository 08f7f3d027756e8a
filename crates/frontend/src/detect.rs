//! AprilTag detection with the apriltag C library (through the `apriltag` crate, which builds
//! the bundled C sources of AprilTag 3.2.0).
//!
//! Pixel convention: at `quad_decimate = 1, refine_edges = false` the library puts pixel
//! centres at `(i + 0.5, j + 0.5)`, as Nekton does (on a synthetic black square over pixels
//! 120..279 it reports corners within 0.02 px of 120 and 280), so corners pass through
//! unchanged. With `quad_decimate > 1` or `refine_edges = true`, 3.2.0 mixes conventions
//! (upstream issue 345, fixed in 3.4.3): its corners are biased by up to ~0.25 px (0.5 px at
//! decimate 2 without edge refinement), which is why Nekton's default is full resolution.

use std::fmt;
use std::str::FromStr;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::error::{FrontendError, Result};
use crate::image::GrayImage;

/// Largest `max_hamming` the detector accepts: the library's quick-decode table grows
/// combinatorially with it, and above 3 it takes gigabytes for tag36h11.
pub const MAX_BITS_CORRECTED: u32 = 3;

/// Images with a side shorter than this hold no decodable tag (tag36h11 needs about a pixel
/// per cell of its 10-cell width), and [`Detector::detect`] returns no detections for them.
pub const MIN_IMAGE_SIDE_PX: u32 = 10;

/// The smallest side (pixels) of the decimated image handed to the quad search; the library
/// reads out of bounds below it (a 4x4 image at `quad_decimate = 2` crashes it).
pub const MIN_DECIMATED_SIDE_PX: f32 = 4.0;

/// The tag id the library decoded: which pattern was seen, not which physical tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct TagId(pub u32);

impl fmt::Display for TagId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Detector settings. Every default is the C library's own (`apriltag_detector_create`,
/// `apriltag_detector_add_family`) except two, which are the settings of the library's
/// regression test: `quad_decimate = 1` (library: 2) and `refine_edges = false` (library: true);
/// [`DetectorConfig::library_defaults`] gives the library's.
///
/// Why full resolution: with the bundled 3.2.0, decimation and `refine_edges` bias the corners
/// (module doc). Measured on the library's regression data against the full-resolution corners:
/// at `quad_decimate = 2, refine_edges = true` the synthetic tag's corners move by 0.25 px, and on
/// photo 34139872896 only 7 of its 10 tags are found, with corners off by 0.22 px (median) and
/// 0.41 px (max); at full resolution every tag is found and matches the later upstream library
/// to 1e-4 px (median). It costs speed (17–23 ms instead of 5–7 ms per 640x480 frame on this
/// machine), which prediction-guided regions of interest are meant to win back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DetectorConfig {
    /// Tag family, as the library names it (default `"tag36h11"`).
    pub family: String,
    /// Bit errors the decoder corrects (default 2, the library's; at most
    /// [`MAX_BITS_CORRECTED`]).
    pub max_hamming: u32,
    /// Decimation of the image for quad search (default 1.0 = full resolution).
    pub quad_decimate: f32,
    /// Gaussian blur sigma (pixels) before quad search (default 0.0: none; ~0.8 helps on
    /// very noisy frames).
    pub quad_sigma: f32,
    /// Snap quad edges to strong gradients at full resolution (default false).
    pub refine_edges: bool,
    /// Sharpening of the decoded bit image (default 0.25).
    pub decode_sharpening: f64,
    /// Worker threads of the library (default 1: robots are processed in parallel instead).
    pub threads: u32,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            family: "tag36h11".to_owned(),
            max_hamming: 2,
            quad_decimate: 1.0,
            quad_sigma: 0.0,
            refine_edges: false,
            decode_sharpening: 0.25,
            threads: 1,
        }
    }
}

impl DetectorConfig {
    /// The C library's own defaults: as [`DetectorConfig::default`] but `quad_decimate = 2`
    /// and `refine_edges = true`.
    pub fn library_defaults() -> Self {
        Self {
            quad_decimate: 2.0,
            refine_edges: true,
            ..Self::default()
        }
    }

    /// Checks every value's range.
    ///
    /// # Errors
    /// [`FrontendError::InvalidConfig`] naming the first bad value.
    pub fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(FrontendError::InvalidConfig(what));
        if !(self.quad_decimate.is_finite() && self.quad_decimate >= 1.0) {
            return bad(format!("quad_decimate = {} (>= 1)", self.quad_decimate));
        }
        if !(self.quad_sigma.is_finite() && self.quad_sigma >= 0.0) {
            return bad(format!("quad_sigma = {} (>= 0)", self.quad_sigma));
        }
        if !(self.decode_sharpening.is_finite() && self.decode_sharpening >= 0.0) {
            return bad(format!(
                "decode_sharpening = {} (>= 0)",
                self.decode_sharpening
            ));
        }
        if !(1..=u32::from(u8::MAX)).contains(&self.threads) {
            return bad(format!("threads = {} (1..=255)", self.threads));
        }
        if self.max_hamming > MAX_BITS_CORRECTED {
            return bad(format!(
                "max_hamming = {} (<= {MAX_BITS_CORRECTED})",
                self.max_hamming
            ));
        }
        Ok(())
    }
}

/// One decoded tag, corners in Nekton's pixel convention (centres at +0.5), distorted (as seen).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// The decoded id.
    pub id: TagId,
    /// The outer corners of the black border, in the library's order (bottom-left,
    /// bottom-right, top-right, top-left of the upright tag), pixels.
    pub corners: [Vector2<f64>; 4],
    /// The tag centre (the homography's image of the tag origin), pixels.
    pub centre: Vector2<f64>,
    /// The library's decision margin: mean distance of the bits from the decoding threshold,
    /// grey levels; low values mean a doubtful decode.
    pub decision_margin: f64,
    /// Bits corrected while decoding.
    pub hamming: u32,
}

impl Detection {
    /// The shortest side of the corner quadrilateral, pixels.
    pub fn min_side_px(&self) -> f64 {
        (0..4)
            .map(|i| (self.corners[(i + 1) % 4] - self.corners[i]).norm())
            .fold(f64::INFINITY, f64::min)
    }
}

/// The AprilTag detector: one per thread (the library's detector is not `Send`).
///
/// Keeps the library's image buffer between frames of the same size, so a frame costs one copy
/// of its pixels into the library's (aligned) layout and no allocation.
pub struct Detector {
    config: DetectorConfig,
    inner: apriltag::Detector,
    buffer: Option<apriltag::Image>,
}

impl fmt::Debug for Detector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Detector")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl Detector {
    /// A detector with `config`.
    ///
    /// # Errors
    /// [`FrontendError::InvalidConfig`] for an out-of-range value, [`FrontendError::Apriltag`]
    /// for an unknown family or when the library cannot allocate the detector.
    pub fn new(config: DetectorConfig) -> Result<Self> {
        config.validate()?;
        let family = apriltag::Family::from_str(&config.family)?;
        let mut inner = apriltag::DetectorBuilder::new()
            .add_family_bits(family, config.max_hamming as usize)
            .build()?;
        inner.set_decimation(config.quad_decimate);
        inner.set_sigma(config.quad_sigma);
        inner.set_refine_edges(config.refine_edges);
        inner.set_shapening(config.decode_sharpening);
        // validate() bounds threads to u8's range.
        inner.set_thread_number(u8::try_from(config.threads).unwrap_or(1));
        Ok(Self {
            config,
            inner,
            buffer: None,
        })
    }

    /// The settings this detector was built with.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// Detects every tag in `image`, sorted by id, then by centre (x, then y), so the output
    /// does not depend on the library's thread scheduling. Images too small to hold a tag
    /// ([`MIN_IMAGE_SIDE_PX`], [`MIN_DECIMATED_SIDE_PX`]) give no detections.
    ///
    /// # Errors
    /// [`FrontendError::Apriltag`] when the library cannot allocate its image buffer.
    pub fn detect(&mut self, image: &GrayImage) -> Result<Vec<Detection>> {
        let short_side = image.width().min(image.height());
        // The library's decimated side is 1 + (side - 1) / factor.
        let decimated = 1.0 + (short_side - 1) as f32 / self.config.quad_decimate;
        if short_side < MIN_IMAGE_SIDE_PX || decimated < MIN_DECIMATED_SIDE_PX {
            return Ok(Vec::new());
        }
        let buffer = fill_library_image(&mut self.buffer, image)?;
        let mut detections: Vec<Detection> =
            self.inner.detect(buffer).iter().map(from_library).collect();
        detections.sort_by(|a, b| {
            a.id.cmp(&b.id)
                .then(a.centre.x.total_cmp(&b.centre.x))
                .then(a.centre.y.total_cmp(&b.centre.y))
        });
        Ok(detections)
    }
}

/// `image` copied into the library's buffer, reallocated only when the size changes.
fn fill_library_image<'a>(
    slot: &'a mut Option<apriltag::Image>,
    image: &GrayImage,
) -> Result<&'a apriltag::Image> {
    let (width, height) = (image.width() as usize, image.height() as usize);
    let reusable = slot
        .as_ref()
        .is_some_and(|b| b.width() == width && b.height() == height);
    if !reusable {
        *slot = None;
    }
    let buffer = match slot {
        Some(buffer) => buffer,
        empty => empty.insert(apriltag::Image::zeros_with_alignment(
            width,
            height,
            apriltag::image_buf::DEFAULT_ALIGNMENT_U8,
        )?),
    };
    let stride = buffer.stride();
    for (dst, src) in buffer
        .as_slice_mut()
        .chunks_exact_mut(stride)
        .zip(image.rows())
    {
        dst[..width].copy_from_slice(src);
    }
    Ok(buffer)
}

/// The library's detection as a Nekton [`Detection`] (same pixel convention, no shift).
fn from_library(det: &apriltag::Detection) -> Detection {
    let to_vector = |p: [f64; 2]| Vector2::new(p[0], p[1]);
    Detection {
        id: TagId(u32::try_from(det.id()).unwrap_or(u32::MAX)),
        corners: det.corners().map(to_vector),
        centre: to_vector(det.center()),
        decision_margin: f64::from(det.decision_margin()),
        hamming: u32::try_from(det.hamming()).unwrap_or(u32::MAX),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert!(DetectorConfig::default().validate().is_ok());
        let bad = DetectorConfig {
            quad_decimate: 0.5,
            ..DetectorConfig::default()
        };
        let err = Detector::new(bad).expect_err("decimate < 1");
        assert!(err.to_string().contains("quad_decimate"), "{err}");
        let unknown = DetectorConfig {
            family: "tag99h1".to_owned(),
            ..DetectorConfig::default()
        };
        assert!(matches!(
            Detector::new(unknown),
            Err(FrontendError::Apriltag(_))
        ));
    }

    #[test]
    fn blank_and_tiny_images_give_no_detections() {
        // quad_decimate = 3: a 10-pixel side decimates to 4, the smallest we hand the library.
        let config = DetectorConfig {
            quad_decimate: 3.0,
            ..DetectorConfig::default()
        };
        let mut detector = Detector::new(config).expect("valid");
        for (w, h) in [(1, 1), (4, 4), (9, 9), (10, 10), (16, 9), (64, 48)] {
            let image = GrayImage::from_fn(w, h, |_, _| 128).expect("non-empty");
            assert!(detector.detect(&image).expect("detect").is_empty());
        }
    }
}
