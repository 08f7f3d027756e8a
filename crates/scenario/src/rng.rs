//! Seeded random streams, one per noise source.
//!
//! A stream is named (`"imu.gyro/auv0"`, `"tags.layout"`) and derived from the scenario seed and
//! that name alone, so adding, removing or changing one noise source leaves every other stream's
//! samples unchanged. The derivation (FNV-1a of the name, mixed with the seed through SplitMix64
//! into a 256-bit ChaCha8 key) is part of the determinism contract: changing it changes every
//! dataset, so a test pins its first outputs.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// The generator behind every stream.
pub type StreamRng = ChaCha8Rng;

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;

fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(FNV_OFFSET, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(FNV_PRIME)
    })
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The random stream named `name` under `seed`.
pub fn stream(seed: u64, name: &str) -> StreamRng {
    let mut state = seed ^ fnv1a64(name.as_bytes()).rotate_left(17);
    let mut key = [0u8; 32];
    for chunk in key.chunks_exact_mut(8) {
        chunk.copy_from_slice(&splitmix64(&mut state).to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

/// One standard normal sample.
pub fn gaussian(rng: &mut StreamRng) -> f64 {
    StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngCore;

    #[test]
    fn same_seed_and_name_give_the_same_samples() {
        let a: Vec<u64> = (0..8)
            .map({
                let mut r = stream(7, "imu.gyro/auv0");
                move |_| r.next_u64()
            })
            .collect();
        let mut r = stream(7, "imu.gyro/auv0");
        let b: Vec<u64> = (0..8).map(|_| r.next_u64()).collect();
        assert_eq!(a, b);
    }

    #[test]
    fn streams_differ_by_name_and_by_seed() {
        let first = |seed, name| stream(seed, name).next_u64();
        assert_ne!(first(7, "imu.gyro/auv0"), first(7, "imu.accel/auv0"));
        assert_ne!(first(7, "imu.gyro/auv0"), first(7, "imu.gyro/auv1"));
        assert_ne!(first(7, "imu.gyro/auv0"), first(8, "imu.gyro/auv0"));
    }

    /// Pins the derivation: if this fails, every generated dataset changes.
    #[test]
    fn derivation_is_pinned() {
        let mut r = stream(7, "imu.gyro/auv0");
        let got = [r.next_u64(), r.next_u64()];
        assert_eq!(
            got, PINNED,
            "stream derivation changed: every dataset would change"
        );
    }
    const PINNED: [u64; 2] = [4_259_022_455_594_636_306, 288_927_064_078_698_062];

    #[test]
    fn gaussian_has_unit_variance() {
        let mut r = stream(1, "test.gaussian");
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| gaussian(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / f64::from(n);
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / f64::from(n - 1);
        // Standard errors: mean 1/√n ≈ 0.007, variance √(2/n) ≈ 0.01; 4σ bounds.
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.04, "variance {var}");
    }
}
