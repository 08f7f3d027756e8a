//! GPU → CPU copies: texture rows are padded to `COPY_BYTES_PER_ROW_ALIGNMENT` in the staging
//! buffer and unpadded here, in one place.

/// Bytes per row of a texture copy of `width` texels of `bytes_per_texel`, padded up to
/// `wgpu::COPY_BYTES_PER_ROW_ALIGNMENT` (256).
pub fn padded_bytes_per_row(width: u32, bytes_per_texel: u32) -> u32 {
    let unpadded = width * bytes_per_texel;
    unpadded.div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT
}

/// Drops the row padding: `padded` holds `height` rows of `padded_row` bytes, of which the
/// first `row` bytes are pixels; returns the `height * row` pixel bytes.
///
/// # Panics
/// If `padded` is shorter than `height * padded_row` or `row > padded_row` (a caller bug: the
/// renderer sizes both from the same texture).
pub fn unpad_rows(padded: &[u8], row: usize, padded_row: usize, height: usize) -> Vec<u8> {
    assert!(row <= padded_row && padded.len() >= padded_row * height);
    let mut out = Vec::with_capacity(row * height);
    for r in padded.chunks_exact(padded_row).take(height) {
        out.extend_from_slice(&r[..row]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_padded_to_256_bytes() {
        assert_eq!(padded_bytes_per_row(64, 4), 256);
        assert_eq!(padded_bytes_per_row(65, 4), 512);
        assert_eq!(padded_bytes_per_row(1, 4), 256);
        assert_eq!(padded_bytes_per_row(640, 4), 2560);
        assert_eq!(padded_bytes_per_row(100, 4), 512);
    }

    #[test]
    fn unpadding_keeps_exactly_the_pixels_for_widths_not_a_multiple_of_64() {
        for width in [1u32, 37, 63, 65, 100, 641] {
            let height = 3usize;
            let row = width as usize * 4;
            let padded_row = padded_bytes_per_row(width, 4) as usize;
            let mut padded = vec![0xAAu8; padded_row * height];
            let mut expected = Vec::new();
            for y in 0..height {
                for x in 0..row {
                    // A test pattern: keeping the low byte is the intent.
                    #[allow(clippy::cast_possible_truncation)]
                    let v = (y * 31 + x) as u8;
                    padded[y * padded_row + x] = v;
                    expected.push(v);
                }
            }
            assert_eq!(
                unpad_rows(&padded, row, padded_row, height),
                expected,
                "width {width}"
            );
        }
    }
}
