//! The association gates: χ² quantiles of the stacked corner innovations (the quantiles
//! themselves are [`nekton_geom::chi2`]'s).

use nekton_geom::chi2::quantile_even;
pub use nekton_geom::chi2::{CHI2_8DOF_99, CHI2_8DOF_999999};

/// The gate for `detections` stacked corner innovations: `χ²_{8 · detections}(p)`.
pub fn corner_gate(p: f64, detections: usize) -> f64 {
    let half_dof = u32::try_from(4 * detections).unwrap_or(u32::MAX);
    quantile_even(p, half_dof)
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
}
