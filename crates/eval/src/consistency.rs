//! Filter consistency: normalised estimation error squared (NEES) and its χ² bounds.
//!
//! For a Gaussian error `e` (dimension `k`) with covariance `P`, `eᵀ P⁻¹ e` is χ²(k); the mean
//! of `N` independent such values (ANEES) is χ²(kN) / N. A filter whose ANEES lies above the
//! upper bound is overconfident (covariance too small), below the lower bound pessimistic.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

pub use nekton_geom::chi2::{
    POSE_FRAME_BOUNDS_95, POSITION_BOUNDS_95, Z_975, anees_bounds_95, chi2_quantile_wilson_hilferty,
};

/// `eᵀ P⁻¹ e` through a Cholesky factorisation; `None` if `P` is not symmetric positive
/// definite (or the result is not finite).
pub fn nees<const N: usize>(
    error: &SVector<f64, N>,
    covariance: &SMatrix<f64, N, N>,
) -> Option<f64> {
    let symmetric = (covariance - covariance.transpose()).abs().max()
        <= 1e-9 * covariance.abs().max().max(f64::MIN_POSITIVE);
    if !symmetric {
        return None;
    }
    let cholesky = covariance.cholesky()?;
    let whitened = cholesky.l().solve_lower_triangular(error)?;
    let value = whitened.norm_squared();
    value.is_finite().then_some(value)
}

pub use nekton_geom::se3::pose_error;

/// Summary of a NEES series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeesSummary {
    /// Degrees of freedom of one NEES value (6 for a pose, 3 for a position; 3 and 2 for a
    /// planar pose and a point in the plane).
    pub dof: usize,
    /// Number of values averaged.
    pub count: usize,
    /// Mean NEES (ANEES); `dof` for a consistent estimator.
    pub anees: f64,
    /// 95 % bounds of the ANEES of `count` values (Wilson–Hilferty, see `bounds_method`).
    pub anees_bounds_95: [f64; 2],
    /// Whether `anees` lies inside `anees_bounds_95`.
    pub anees_in_bounds: bool,
    /// 95 % bounds of a single NEES value (exact χ²(dof) quantiles).
    pub single_bounds_95: [f64; 2],
    /// Fraction of values inside `single_bounds_95` (0.95 for a consistent estimator).
    pub fraction_in_single_bounds: f64,
    /// Median NEES (robust to a few outliers).
    pub median: f64,
    /// How `anees_bounds_95` is computed.
    pub bounds_method: String,
}

impl NeesSummary {
    /// Summary of `values` of `dof` degrees of freedom (2 and 3 for a position, 3 and 6 for a
    /// pose); `None` when empty.
    pub fn from_values(values: &[f64], dof: usize) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len();
        let anees = values.iter().sum::<f64>() / n as f64;
        let single = match dof {
            3 => POSITION_BOUNDS_95,
            6 => POSE_FRAME_BOUNDS_95,
            // Even degrees of freedom have an exact closed form.
            d if d % 2 == 0 => {
                let half = u32::try_from(d / 2).unwrap_or(u32::MAX);
                [
                    nekton_geom::chi2::quantile_even(0.025, half),
                    nekton_geom::chi2::quantile_even(0.975, half),
                ]
            }
            d => [
                chi2_quantile_wilson_hilferty(d as f64, -Z_975),
                chi2_quantile_wilson_hilferty(d as f64, Z_975),
            ],
        };
        let inside = values
            .iter()
            .filter(|&&v| v >= single[0] && v <= single[1])
            .count();
        let bounds = anees_bounds_95(dof, n);
        let mut sorted = values.to_vec();
        sorted.sort_by(f64::total_cmp);
        let median = if n % 2 == 1 {
            sorted[n / 2]
        } else {
            0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
        };
        Some(Self {
            dof,
            count: n,
            anees,
            anees_bounds_95: bounds,
            anees_in_bounds: anees >= bounds[0] && anees <= bounds[1],
            single_bounds_95: single,
            fraction_in_single_bounds: inside as f64 / n as f64,
            median,
            bounds_method: format!(
                "chi2({dof}*N, 0.025 and 0.975) / N, Wilson-Hilferty approximation"
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
    use nekton_geom::{Pose, so3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;

    #[test]
    fn nees_refuses_non_positive_definite_covariances() {
        let e = Vector6::repeat(0.1);
        assert!(nees(&e, &Matrix6::zeros()).is_none());
        let mut asym = Matrix6::identity();
        asym[(0, 1)] = 0.5;
        assert!(nees(&e, &asym).is_none());
        assert!((nees(&e, &(Matrix6::identity() * 0.01)).unwrap() - 6.0).abs() < 1e-12);
    }

    #[test]
    fn single_value_bounds_are_the_chi2_quantiles_of_their_dof() {
        // χ²₂: −2 ln(1 − p) exactly; χ²₃ and χ²₆ from the tables.
        let two = NeesSummary::from_values(&[1.0], 2)
            .unwrap()
            .single_bounds_95;
        assert!((two[0] - -2.0 * (0.975f64).ln()).abs() < 1e-9, "{two:?}");
        assert!((two[1] - -2.0 * (0.025f64).ln()).abs() < 1e-9, "{two:?}");
        let three = NeesSummary::from_values(&[1.0], 3)
            .unwrap()
            .single_bounds_95;
        assert_eq!(three, POSITION_BOUNDS_95);
        let six = NeesSummary::from_values(&[1.0], 6)
            .unwrap()
            .single_bounds_95;
        assert_eq!(six, POSE_FRAME_BOUNDS_95);
        // χ²₅ (odd, not tabled): Wilson–Hilferty, within 5 % of 0.8312 and 1 % of 12.833.
        let five = NeesSummary::from_values(&[1.0], 5)
            .unwrap()
            .single_bounds_95;
        assert!((five[0] / 0.8312 - 1.0).abs() < 0.05, "{five:?}");
        assert!((five[1] / 12.833 - 1.0).abs() < 0.01, "{five:?}");
    }

    #[test]
    fn a_perfectly_calibrated_synthetic_run_averages_six() {
        // Errors drawn from the very covariance the run reports, by a right perturbation of the
        // truth: ANEES ≈ 6, inside its bounds, and ~95 % of frames inside the per-frame bounds.
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        let frames = 2000;
        let mut values = Vec::new();
        for i in 0..frames {
            let t = i as f64 * 0.1;
            let a = Matrix6::from_fn(|r, c| ((r * 7 + c * 3 + i) % 5) as f64 * 0.01);
            let covariance = a * a.transpose() + Matrix6::identity() * (1e-4 + 1e-5 * t);
            let l = covariance.cholesky().unwrap().l();
            let white = Vector6::from_fn(|_, _| StandardNormal.sample(&mut rng));
            let e = l * white;
            let truth = Pose::new(
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(0.1, -0.2, t)),
                Vector3::new(t.cos(), t.sin(), -5.0),
            );
            let dp = e.fixed_rows::<3>(0).into_owned();
            let dtheta = e.fixed_rows::<3>(3).into_owned();
            let estimate = Pose::new(
                truth.rotation * so3::exp(&(-dtheta)),
                truth.translation - dp,
            );
            let err = pose_error(&truth, &estimate);
            assert!((err - e).norm() < 1e-9);
            values.push(nees(&err, &covariance).unwrap());
        }
        let s = NeesSummary::from_values(&values, 6).unwrap();
        // std of the mean of 2000 χ²₆ values = sqrt(12 / 2000) ≈ 0.077; 0.3 is ~4σ.
        assert!((s.anees - 6.0).abs() < 0.3, "ANEES {}", s.anees);
        assert!(s.anees_in_bounds, "{s:?}");
        assert!((s.fraction_in_single_bounds - 0.95).abs() < 0.02, "{s:?}");
    }
}
