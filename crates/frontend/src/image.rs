//! The front-end's 8-bit grey image: explicit width, height and stride, never a bare `Vec<u8>`.
//!
//! Colour images are converted to grey once, when a frame enters the front-end
//! ([`GrayImage::from_dynamic`]); every later stage (apriltag, OpenCV) reads the same buffer.

use std::path::Path;

use crate::error::{FrontendError, Result};

/// An 8-bit single-channel image, row-major; row `y` starts at byte `y * stride`.
///
/// Invariants (checked by every constructor): `width, height >= 1`, `stride >= width` and the
/// buffer holds exactly `stride * height` bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: u32,
    height: u32,
    stride: usize,
    data: Vec<u8>,
}

impl GrayImage {
    /// An image over `data` with `stride` bytes per row.
    ///
    /// # Errors
    /// [`FrontendError::EmptyImage`] for a zero dimension, [`FrontendError::BadBuffer`] when
    /// `stride < width` or `data.len() != stride * height`.
    pub fn new(width: u32, height: u32, stride: usize, data: Vec<u8>) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(FrontendError::EmptyImage { width, height });
        }
        let fits =
            stride >= width as usize && (height as usize).checked_mul(stride) == Some(data.len());
        if !fits {
            return Err(FrontendError::BadBuffer {
                width,
                height,
                stride,
                len: data.len(),
            });
        }
        Ok(Self {
            width,
            height,
            stride,
            data,
        })
    }

    /// An image whose pixel `(x, y)` is `f(x, y)`, stride = width (tests and synthetic frames).
    ///
    /// # Errors
    /// [`FrontendError::EmptyImage`] for a zero dimension.
    pub fn from_fn(width: u32, height: u32, mut f: impl FnMut(u32, u32) -> u8) -> Result<Self> {
        let data = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Self::new(width, height, width as usize, data)
    }

    /// A copy of an `image` crate grey image.
    ///
    /// # Errors
    /// [`FrontendError::EmptyImage`] for a zero dimension.
    pub fn from_luma8(image: &image::GrayImage) -> Result<Self> {
        let (width, height) = image.dimensions();
        Self::new(width, height, width as usize, image.as_raw().clone())
    }

    /// Any decoded image, converted to 8-bit grey once (the `image` crate's luma weights,
    /// Rec. 709; 16-bit samples are scaled to 8 bits). Grey 8-bit input is copied as is.
    ///
    /// # Errors
    /// [`FrontendError::EmptyImage`] for a zero dimension.
    pub fn from_dynamic(image: &image::DynamicImage) -> Result<Self> {
        match image {
            image::DynamicImage::ImageLuma8(grey) => Self::from_luma8(grey),
            other => Self::from_luma8(&other.to_luma8()),
        }
    }

    /// Decodes a PNG or PNM (PGM/PPM) file held in memory.
    ///
    /// # Errors
    /// [`FrontendError::ImageDecode`] for an unknown format or a truncated or corrupt file,
    /// [`FrontendError::EmptyImage`] for a zero dimension.
    pub fn decode(bytes: &[u8]) -> Result<Self> {
        let decoded = image::load_from_memory(bytes)?;
        Self::from_dynamic(&decoded)
    }

    /// Reads and decodes a PNG or PNM file.
    ///
    /// # Errors
    /// [`FrontendError::ImageRead`] naming the file when it cannot be opened or decoded,
    /// [`FrontendError::EmptyImage`] for a zero dimension.
    pub fn open(path: &Path) -> Result<Self> {
        let decoded = image::open(path).map_err(|source| FrontendError::ImageRead {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_dynamic(&decoded)
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Bytes from the start of one row to the start of the next.
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Row `y` (its `width` pixels, without the stride padding); `None` outside the image.
    pub fn row(&self, y: u32) -> Option<&[u8]> {
        if y >= self.height {
            return None;
        }
        let start = y as usize * self.stride;
        self.data.get(start..start + self.width as usize)
    }

    /// Iterates over the rows, top to bottom, each `width` pixels long.
    pub fn rows(&self) -> impl Iterator<Item = &[u8]> {
        self.data
            .chunks_exact(self.stride)
            .map(|row| &row[..self.width as usize])
    }

    /// The pixel at column `x`, row `y`; `None` outside the image.
    pub fn get(&self, x: u32, y: u32) -> Option<u8> {
        if x >= self.width {
            return None;
        }
        self.row(y).and_then(|row| row.get(x as usize).copied())
    }

    /// The pixels without stride padding, row after row (`width * height` bytes). Borrows when
    /// the stride equals the width, copies otherwise.
    pub fn contiguous(&self) -> std::borrow::Cow<'_, [u8]> {
        if self.stride == self.width as usize {
            std::borrow::Cow::Borrowed(&self.data)
        } else {
            std::borrow::Cow::Owned(self.rows().flatten().copied().collect())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constructor_checks_size_and_stride() {
        assert!(matches!(
            GrayImage::new(0, 3, 0, vec![]),
            Err(FrontendError::EmptyImage { .. })
        ));
        assert!(matches!(
            GrayImage::new(4, 2, 3, vec![0; 6]),
            Err(FrontendError::BadBuffer { .. })
        ));
        assert!(matches!(
            GrayImage::new(4, 2, 5, vec![0; 9]),
            Err(FrontendError::BadBuffer { .. })
        ));
        assert!(GrayImage::new(4, 2, 5, vec![0; 10]).is_ok());
    }

    #[test]
    fn stride_padding_is_skipped() {
        // Row 0 = [1, 2, 3], row 1 = [4, 5, 6], one padding byte (99) per row.
        let image = GrayImage::new(3, 2, 4, vec![1, 2, 3, 99, 4, 5, 6, 99]).expect("valid");
        assert_eq!(image.row(1), Some(&[4, 5, 6][..]));
        assert_eq!(image.row(2), None);
        assert_eq!(image.get(2, 0), Some(3));
        assert_eq!(image.get(3, 0), None);
        assert_eq!(&*image.contiguous(), &[1, 2, 3, 4, 5, 6]);
    }

    #[test]
    fn colour_converts_to_grey_once() {
        let rgb = image::RgbImage::from_fn(2, 1, |x, _| {
            if x == 0 {
                image::Rgb([255, 255, 255])
            } else {
                image::Rgb([0, 0, 0])
            }
        });
        let grey = GrayImage::from_dynamic(&image::DynamicImage::ImageRgb8(rgb)).expect("2x1");
        assert_eq!(grey.row(0), Some(&[255, 0][..]));
    }

    #[test]
    fn truncated_and_garbage_files_are_errors() {
        let png = {
            let mut bytes = Vec::new();
            image::DynamicImage::ImageLuma8(image::GrayImage::new(8, 8))
                .write_to(
                    &mut std::io::Cursor::new(&mut bytes),
                    image::ImageFormat::Png,
                )
                .expect("encode");
            bytes
        };
        assert!(GrayImage::decode(&png).is_ok());
        assert!(GrayImage::decode(&png[..png.len() / 2]).is_err());
        assert!(GrayImage::decode(b"not an image").is_err());
        let missing = GrayImage::open(Path::new("/nonexistent/frame.png"));
        assert!(matches!(missing, Err(FrontendError::ImageRead { .. })));
    }
}
