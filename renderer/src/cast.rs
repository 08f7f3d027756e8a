//! The renderer's narrowing conversions, each with the reason it is intended or exact: scene
//! data (f64) to the f32 the GPU computes in, u64 seeds and masks to the shaders' u32 words,
//! and vertex and index positions to the u32 of wgpu's index buffers and draw ranges.

/// `v` rounded to the nearest f32, as uniforms and vertex attributes hold it.
// Rounding (to ±∞ beyond f32::MAX) is the intent: the shaders compute in f32.
#[allow(clippy::cast_possible_truncation)]
pub(crate) fn gpu_f32(v: f64) -> f32 {
    v as f32
}

/// The low and the high 32 bits of `v`, for the shaders' `vec2<u32>` seeds and masks.
pub(crate) fn words(v: u64) -> [u32; 2] {
    // Keeping the low 32 bits is the intent (the high ones are the second word).
    #[allow(clippy::cast_possible_truncation)]
    let low = v as u32;
    [low, (v >> 32) as u32]
}

/// A vertex or index position or count as wgpu's `u32`. Cannot overflow in a scene that
/// renders: past `u32::MAX` the index buffer alone would exceed 16 GiB, far beyond the
/// `max_buffer_size` the device is opened with (256 MiB, wgpu's downlevel defaults, `gpu.rs`);
/// debug builds check.
// In range, above: the cast never truncates.
#[allow(clippy::cast_possible_truncation)]
pub(crate) fn index_u32(n: usize) -> u32 {
    debug_assert!(u32::try_from(n).is_ok(), "{n} does not fit u32");
    n as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_split_low_then_high() {
        assert_eq!(words(0x0123_4567_89ab_cdef), [0x89ab_cdef, 0x0123_4567]);
        assert_eq!(words(u64::MAX), [u32::MAX, u32::MAX]);
    }

    #[test]
    fn gpu_f32_rounds_to_nearest() {
        assert_eq!(gpu_f32(0.1), 0.1f32);
        assert_eq!(gpu_f32(1e300), f32::INFINITY);
    }
}
