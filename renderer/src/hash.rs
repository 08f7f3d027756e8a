//! The hashes that seed the noise: the shaders' PCG hash (premixed on the CPU) and the
//! per-frame seed. A leaf module, shared by the renderer and the albedo bake.

/// The PCG hash of the shaders (`pcg` in the `.wgsl` files), to premix the seeds.
pub(crate) fn pcg(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The noise seed of frame `frame_index` under scene seed `seed` (SplitMix64 of both).
pub fn frame_seed(seed: u64, frame_index: u64) -> u64 {
    let mut z = seed ^ frame_index.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
