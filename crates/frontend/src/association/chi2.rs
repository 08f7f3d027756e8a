//! The association gates: χ² quantiles of the stacked corner innovations (the quantiles
//! themselves are [`nekton_geom::chi2`]'s).

use nekton_geom::chi2::quantile_even;
pub use nekton_geom::chi2::{CHI2_8DOF_99, CHI2_8DOF_999999};

use std::cell::RefCell;
use std::collections::HashMap;

thread_local! {
    /// [`corner_gate`]'s quantiles by (p's bits, detections): JCBB asks for the same few on
    /// every frame, and each is a bisection of up to 200 tail sums.
    static GATES: RefCell<HashMap<(u64, usize), f64>> = RefCell::new(HashMap::new());
}

/// The most quantiles [`corner_gate`] keeps per thread (a gate probability is a setting, so in
/// practice a handful are kept).
const GATE_CACHE_CAP: usize = 4096;

/// The gate for `detections` stacked corner innovations: `χ²_{8 · detections}(p)` (memoised
/// per thread; the same bits as computing it afresh).
pub fn corner_gate(p: f64, detections: usize) -> f64 {
    let key = (p.to_bits(), detections);
    if let Some(g) = GATES.with(|c| c.borrow().get(&key).copied()) {
        return g;
    }
    let half_dof = u32::try_from(4 * detections).unwrap_or(u32::MAX);
    let g = quantile_even(p, half_dof);
    GATES.with(|c| {
        let mut c = c.borrow_mut();
        if c.len() >= GATE_CACHE_CAP {
            c.clear();
        }
        c.insert(key, g);
    });
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gate_of_n_detections_has_8n_degrees_of_freedom() {
        assert_eq!(corner_gate(0.99, 1), CHI2_8DOF_99);
        assert_eq!(corner_gate(0.99, 2), quantile_even(0.99, 8));
        assert_eq!(corner_gate(0.99, 0), 0.0);
    }

    #[test]
    fn a_memoised_gate_has_the_bits_of_a_fresh_one() {
        for n in [1_u32, 3, 7, 1, 3] {
            for p in [0.99, 0.999_999, 0.5] {
                assert_eq!(
                    corner_gate(p, n as usize).to_bits(),
                    quantile_even(p, 4 * n).to_bits()
                );
            }
        }
    }
}
