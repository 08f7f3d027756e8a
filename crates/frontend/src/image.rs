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

    /// The grey-level opening of the image by a `(2 radius + 1)²` square (its minimum filter,
    /// then its maximum filter; separable, the border replicated): bright features narrower
    /// than the square in some direction (marine-snow specks, the streaks motion blur draws
    /// of them) are removed, and dark or wider bright regions (tag cells at least the square's
    /// side) are kept exactly where they are axis-aligned. `radius = 0` is the image itself.
    pub fn opened(&self, radius: u32) -> Self {
        if radius == 0 {
            return self.clone();
        }
        let w = self.width as usize;
        let mut data = self.contiguous().into_owned();
        let mut scratch = vec![0u8; data.len()];
        // A (2r + 1)² square is r 3 × 3 squares in succession.
        for _ in 0..radius {
            filter3(&data, &mut scratch, w, u8::min);
            std::mem::swap(&mut data, &mut scratch);
        }
        for _ in 0..radius {
            filter3(&data, &mut scratch, w, u8::max);
            std::mem::swap(&mut data, &mut scratch);
        }
        Self {
            width: self.width,
            height: self.height,
            stride: w,
            data,
        }
    }

    /// Each pixel over the local white level (the maximum over a `(2 radius + 1)²` square, at
    /// least 16), scaled to 255: illumination that varies over more than the square (caustics,
    /// the lamp's fall-off) is divided out, and a dark cell stays dark beside a white one.
    /// `radius = 0` is the image itself.
    pub fn normalised(&self, radius: u32) -> Self {
        if radius == 0 {
            return self.clone();
        }
        let w = self.width as usize;
        let data = self.contiguous().into_owned();
        let mut white = data.clone();
        let mut scratch = vec![0u8; data.len()];
        for _ in 0..radius {
            filter3(&white, &mut scratch, w, u8::max);
            std::mem::swap(&mut white, &mut scratch);
        }
        let out = data
            .iter()
            .zip(&white)
            .map(|(&v, &m)| {
                let m = u32::from(m).max(16);
                u8::try_from((u32::from(v) * 255 + m / 2) / m).unwrap_or(255)
            })
            .collect();
        Self {
            width: self.width,
            height: self.height,
            stride: w,
            data: out,
        }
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

/// `out` = the 3 × 3 minimum (or maximum: `take`) of `src` (rows of `w` bytes), the border
/// replicated: the rows first, then the columns, each over contiguous slices.
fn filter3(src: &[u8], out: &mut [u8], w: usize, take: impl Fn(u8, u8) -> u8 + Copy) {
    let mut rows = vec![0u8; src.len()];
    for (row, dst) in src.chunks_exact(w).zip(rows.chunks_exact_mut(w)) {
        dst[0] = take(row[0], row[1.min(w - 1)]);
        if w > 2 {
            for (d, win) in dst[1..w - 1].iter_mut().zip(row.windows(3)) {
                *d = take(take(win[0], win[1]), win[2]);
            }
        }
        if w > 1 {
            dst[w - 1] = take(row[w - 2], row[w - 1]);
        }
    }
    let h = src.len() / w;
    for y in 0..h {
        let (up, down) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let dst = &mut out[y * w..(y + 1) * w];
        let (a, b, c) = (
            &rows[up * w..(up + 1) * w],
            &rows[y * w..(y + 1) * w],
            &rows[down * w..(down + 1) * w],
        );
        for (((d, &p), &q), &r) in dst.iter_mut().zip(a).zip(b).zip(c) {
            *d = take(take(p, q), r);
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

    /// The opening by brute force: the max over the square of the min over the square.
    fn opened_reference(img: &GrayImage, r: i64) -> Vec<u8> {
        let (w, h) = (i64::from(img.width()), i64::from(img.height()));
        let px = |data: &dyn Fn(i64, i64) -> u8, x: i64, y: i64| {
            data(x.clamp(0, w - 1), y.clamp(0, h - 1))
        };
        let src = |x: i64, y: i64| {
            let (x, y) = (u32::try_from(x).unwrap_or(0), u32::try_from(y).unwrap_or(0));
            img.get(x, y).unwrap_or(0)
        };
        let eroded: Vec<u8> = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                (-r..=r)
                    .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
                    .map(|(dx, dy)| px(&src, x + dx, y + dy))
                    .min()
                    .unwrap_or(0)
            })
            .collect();
        let er = |x: i64, y: i64| eroded[usize::try_from(y * w + x).unwrap_or(0)];
        (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .map(|(x, y)| {
                (-r..=r)
                    .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
                    .map(|(dx, dy)| px(&er, x + dx, y + dy))
                    .max()
                    .unwrap_or(0)
            })
            .collect()
    }

    #[test]
    fn opening_removes_specks_narrower_than_its_square_and_keeps_the_rest() {
        // Dark ground, a 2 x 2 bright speck, a 1-px bright streak, a 5 x 5 bright cell, and a
        // 1-px dark line (dark features survive an opening).
        let img = GrayImage::from_fn(40, 30, |x, y| {
            let speck = (5..7).contains(&x) && (5..7).contains(&y);
            let streak = x == 20 && (2..28).contains(&y);
            let cell = (30..35).contains(&x) && (10..15).contains(&y);
            if speck || streak || cell {
                220
            } else if y == 25 {
                0
            } else {
                40
            }
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let open = img.opened(1);
        assert_eq!(open.get(5, 5), Some(40), "speck removed");
        assert_eq!(open.get(20, 15), Some(40), "streak removed");
        for y in 10..15 {
            for x in 30..35 {
                assert_eq!(open.get(x, y), Some(220), "cell kept at ({x}, {y})");
            }
        }
        assert_eq!(open.get(29, 12), Some(40), "cell not grown");
        assert_eq!(open.get(10, 25), Some(0), "dark line kept");
        assert_eq!(img.opened(0), img);
        // Against the definition, on a noisy image, at radius 1 and 2.
        let mut state = 7u32;
        let noisy = GrayImage::from_fn(23, 17, |_, _| {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 24) as u8
        })
        .unwrap_or_else(|e| panic!("{e}"));
        for r in [1, 2] {
            let got = noisy.opened(r);
            assert_eq!(
                got.contiguous().into_owned(),
                opened_reference(&noisy, i64::from(r))
            );
        }
    }

    #[test]
    fn normalising_divides_out_illumination_wider_than_its_square() {
        // A checkerboard of 4-px cells (white 200, black 20) lit 3x brighter on the right half
        // would saturate: light it 0.4x on the left half instead.
        let lit = |x: u32| if x < 40 { 0.4f64 } else { 1.0 };
        let img = GrayImage::from_fn(80, 40, |x, y| {
            let white = ((x / 4) + (y / 4)) % 2 == 0;
            let albedo: f64 = if white { 200.0 } else { 20.0 };
            // Grey levels in [8, 200]: the cast is exact.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let v = (albedo * lit(x)).round() as u8;
            v
        })
        .unwrap_or_else(|e| panic!("{e}"));
        let flat = img.normalised(4);
        // Away from the light's edge, cells read the same on both halves.
        for (l, r) in [((8, 8), (56, 8)), ((12, 8), (60, 8)), ((9, 13), (57, 13))] {
            let (a, b) = (flat.get(l.0, l.1), flat.get(r.0, r.1));
            let (a, b) = (a.unwrap_or(0), b.unwrap_or(0));
            assert!(a.abs_diff(b) <= 2, "{l:?}: {a}, {r:?}: {b}");
        }
        assert_eq!(flat.get(8, 8), Some(255), "white cells at full scale");
        assert!(
            flat.get(12, 8).is_some_and(|v| v < 40),
            "black cells stay dark"
        );
        assert_eq!(img.normalised(0), img);
    }
}
