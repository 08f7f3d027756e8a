//! The crate's error type.

use std::path::PathBuf;

/// Everything that can go wrong in the front-end.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FrontendError {
    /// An image with zero width or height.
    #[error("empty image ({width}x{height})")]
    EmptyImage {
        /// Width as given, pixels.
        width: u32,
        /// Height as given, pixels.
        height: u32,
    },
    /// A pixel buffer whose length or stride does not fit the stated size.
    #[error(
        "pixel buffer of {len} bytes does not hold a {width}x{height} image with stride {stride}"
    )]
    BadBuffer {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes per row.
        stride: usize,
        /// Length of the buffer, bytes.
        len: usize,
    },
    /// An image whose size differs from the camera's.
    #[error("image is {width}x{height}, the camera expects {expected_width}x{expected_height}")]
    WrongImageSize {
        /// Width of the image, pixels.
        width: u32,
        /// Height of the image, pixels.
        height: u32,
        /// Width of the camera, pixels.
        expected_width: u32,
        /// Height of the camera, pixels.
        expected_height: u32,
    },
    /// An image file that could not be read or decoded.
    #[error("reading image {path}: {source}")]
    ImageRead {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        source: image::ImageError,
    },
    /// An image in memory that could not be decoded.
    #[error("decoding image: {0}")]
    ImageDecode(#[from] image::ImageError),
    /// A configuration value out of range.
    #[error("invalid front-end configuration: {0}")]
    InvalidConfig(String),
    /// The apriltag library refused (unknown family, failed allocation).
    #[error("apriltag: {0}")]
    Apriltag(#[from] apriltag::Error),
    /// An OpenCV call returned something other than what it documents.
    #[error("opencv returned an unexpected result: {0}")]
    OpenCvOutput(String),
    /// An OpenCV call failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The crate's result type.
pub type Result<T, E = FrontendError> = std::result::Result<T, E>;
