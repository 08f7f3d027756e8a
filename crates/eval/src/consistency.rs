//! Filter consistency: normalised estimation error squared (NEES) and its χ² bounds.
//!
//! For a Gaussian error `e` (dimension `k`) with covariance `P`, `eᵀ P⁻¹ e` is χ²(k); the mean
//! of `N` independent such values (ANEES) is χ²(kN) / N. A filter whose ANEES lies above the
//! upper bound is overconfident (covariance too small), below the lower bound pessimistic.

use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3, Vector6};
use nekton_geom::{Pose, so3};
use serde::{Deserialize, Serialize};

/// Standard normal quantile at 0.975 (two-sided 95 %).
pub const Z_975: f64 = 1.959_963_984_540_054;

/// χ²₆ quantiles at 0.025 and 0.975 (exact, to the digits shown): the per-frame 95 % bounds of a
/// 6-DOF pose NEES.
pub const POSE_FRAME_BOUNDS_95: [f64; 2] = [1.237_344_245_7, 14.449_375_365_9];

/// χ²₃ quantiles at 0.025 and 0.975: the 95 % bounds of one 3-DOF landmark position NEES.
pub const POSITION_BOUNDS_95: [f64; 2] = [0.215_795_282_8, 9.348_403_604_7];

/// The χ²(k) quantile at the standard-normal quantile `z` by the Wilson–Hilferty approximation
/// (`(χ²/k)^(1/3)` is nearly normal with mean `1 − 2/(9k)` and variance `2/(9k)`):
/// `k (1 − 2/(9k) + z √(2/(9k)))³`. Relative error at the 95 % quantiles: 2.5 % (lower) and
/// 0.1 % (upper) for k = 6, below 1e-4 for k ≥ 600, which is where ANEES bounds use it (k = 6N).
pub fn chi2_quantile_wilson_hilferty(k: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + z * a.sqrt()).powi(3)
}

/// The two-sided 95 % bounds of the mean of `n` independent χ²(`dof`) values:
/// `[χ²(dof·n, 0.025) / n, χ²(dof·n, 0.975) / n]`, Wilson–Hilferty.
pub fn anees_bounds_95(dof: usize, n: usize) -> [f64; 2] {
    let k = (dof * n) as f64;
    let n = n as f64;
    [
        chi2_quantile_wilson_hilferty(k, -Z_975) / n,
        chi2_quantile_wilson_hilferty(k, Z_975) / n,
    ]
}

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

/// The pose error of the covariance convention of `covariance.csv`:
/// `[p_true − p_est; log(R_estᵀ R_true)]` (position in the map frame, rotation as a right
/// perturbation in B), both poses `map_from_body`.
pub fn pose_error(truth: &Pose, estimate: &Pose) -> Vector6<f64> {
    let dp: Vector3<f64> = truth.translation - estimate.translation;
    let dr: UnitQuaternion<f64> = estimate.rotation.inverse() * truth.rotation;
    let dtheta = so3::log(&dr);
    Vector6::new(dp.x, dp.y, dp.z, dtheta.x, dtheta.y, dtheta.z)
}

/// Summary of a NEES series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NeesSummary {
    /// Degrees of freedom of one NEES value (6 for a pose, 3 for a position).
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
    /// Summary of `values` of `dof` degrees of freedom (3 or 6); `None` when empty.
    pub fn from_values(values: &[f64], dof: usize) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let n = values.len();
        let anees = values.iter().sum::<f64>() / n as f64;
        let single = if dof == 3 {
            POSITION_BOUNDS_95
        } else {
            POSE_FRAME_BOUNDS_95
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
    use nalgebra::{Matrix6, Rotation3};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;

    #[test]
    fn wilson_hilferty_is_close_to_the_exact_quantiles() {
        // χ²₆ exact (scipy.stats.chi2.ppf): 1.2373, 14.4494; Wilson–Hilferty within 3 % (its
        // worst case is the lower tail of few dof).
        let lo = chi2_quantile_wilson_hilferty(6.0, -Z_975);
        let hi = chi2_quantile_wilson_hilferty(6.0, Z_975);
        assert!((lo / POSE_FRAME_BOUNDS_95[0] - 1.0).abs() < 0.03, "{lo}");
        assert!((hi / POSE_FRAME_BOUNDS_95[1] - 1.0).abs() < 0.01, "{hi}");
        // χ²₆₀₀(0.025, 0.975) / 100 = 5.34019, 6.69769 (scipy): ANEES bounds of 100 pose
        // frames, to 1e-3.
        let b = anees_bounds_95(6, 100);
        assert!((b[0] - 5.34019).abs() < 1e-3, "{b:?}");
        assert!((b[1] - 6.69769).abs() < 1e-3, "{b:?}");
    }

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
