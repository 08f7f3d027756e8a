//! χ² quantiles, in one place for the gates (front-end, association) and the consistency
//! bounds (evaluation). Even degrees of freedom have a closed form: for `2m` degrees of freedom
//! the upper tail is a Poisson sum, `P(χ²_{2m} > x) = e^{-x/2} Σ_{i<m} (x/2)^i / i!`, and the
//! quantile is its root, found by bisection, so no special-function library is needed. ANEES
//! bounds (χ² of many degrees of freedom, odd or even) use the Wilson–Hilferty approximation.

/// χ² with 2 degrees of freedom at 99%: the four corners (8 numbers) minus the pose (6).
pub const CHI2_2DOF_99: f64 = 9.210_340_371_976_182;

/// χ² with 8 degrees of freedom (four corners) at 99%: the default individual gate.
pub const CHI2_8DOF_99: f64 = 20.090_235_029_663_233;

/// χ² with 8 degrees of freedom at 0.999999: the default new-landmark threshold.
pub const CHI2_8DOF_999999: f64 = 42.700_913_926_544_27;

/// χ² with 3 degrees of freedom (one landmark position) at 99%, to the three decimals the map
/// alignment has always gated with (exact: 11.344 866 730 144 37); the default gate on a match's
/// Mahalanobis d² in `nekton_merge::align`. Odd degrees of freedom have no closed form here.
pub const CHI2_3DOF_99: f64 = 11.345;

/// χ² with 3 degrees of freedom at 99.9% (exact to the digits given; the upper tail of χ²₃ is
/// `erfc(√(x/2)) + √(2x/π) e^(−x/2)`, 0.001 at this x): the stricter gate at which a merge's
/// standing landmark match is refuted by the receiver's own map.
pub const CHI2_3DOF_999: f64 = 16.266_236_196_238_13;

/// χ² with 6 degrees of freedom (a pose) at 99.9%, to the two decimals the SEIF has always gated
/// with (exact: 22.457 744 484 825 32): the gate of a relocalisation source.
pub const CHI2_6DOF_999: f64 = 22.46;

/// Bisection steps: each halves the bracket, so 200 reach the spacing of doubles from any
/// starting bracket below 2^150.
const BISECTION_STEPS: usize = 200;

/// `P(χ²_{2m} > x)` for `half_dof = m ≥ 1`, summed in log space so that neither `e^{-x/2}`
/// nor `(x/2)^i` under- or overflows on their own.
pub fn upper_tail_even(x: f64, half_dof: u32) -> f64 {
    if x <= 0.0 {
        return 1.0;
    }
    let lambda = 0.5 * x;
    let ln_lambda = lambda.ln();
    let mut ln_term = -lambda;
    let mut sum = 0.0;
    for i in 0..half_dof {
        if i > 0 {
            ln_term += ln_lambda - f64::from(i).ln();
        }
        sum += ln_term.exp();
    }
    sum.min(1.0)
}

/// The `p` quantile of χ² with `2 * half_dof` degrees of freedom: 0 for `p <= 0` (or NaN),
/// infinity for `p >= 1`.
pub fn quantile_even(p: f64, half_dof: u32) -> f64 {
    if p.is_nan() || p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 || half_dof == 0 {
        return if half_dof == 0 { 0.0 } else { f64::INFINITY };
    }
    // Comparing tails, not CDFs, keeps precision for p near 1.
    let tail = 1.0 - p;
    let mut lo = 0.0;
    let mut hi = 2.0 * f64::from(half_dof);
    while upper_tail_even(hi, half_dof) > tail {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if upper_tail_even(mid, half_dof) > tail {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Agreement with mpmath's `gammainc` root (40 digits) at the decimal `p`, relative:
    /// bisection ends at the spacing of doubles and the log-space sum loses a few ulps per term,
    /// but `1 - p` of the double nearest 0.999999 is 2.9e-11 off (relative) the decimal's, which
    /// moves that quantile by 1.6e-12.
    const QUANTILE_TOL: f64 = 1e-11;

    #[test]
    fn quantiles_match_the_reference() {
        // (probability, degrees of freedom, mpmath value)
        let reference = [
            (0.99, 8, CHI2_8DOF_99),
            (0.99, 16, 31.999_926_908_815_18),
            (0.99, 24, 42.979_820_139_351_64),
            (0.99, 32, 53.485_771_836_235_363),
            (0.99, 80, 112.328_792_520_297_32),
            (0.99, 400, 468.724_498_374_036_5),
            (0.999, 8, 26.124_481_558_376_14),
            (0.999_999, 8, CHI2_8DOF_999999),
        ];
        for (p, dof, expected) in reference {
            let got = quantile_even(p, dof / 2);
            assert!(
                ((got - expected) / expected).abs() < QUANTILE_TOL,
                "chi2({dof}, {p}) = {got}, expected {expected}"
            );
        }
    }

    /// The rounded gates are the exact quantiles to the digits they keep (half a unit in their
    /// last place); the exact χ²₃ value is mpmath's.
    #[test]
    fn rounded_gates_are_the_quantiles() {
        assert!((quantile_even(0.999, 3) - CHI2_6DOF_999).abs() <= 0.005);
        assert!((11.344_866_730_144_37 - CHI2_3DOF_99).abs() <= 0.0005);
    }

    /// χ²₃'s upper tail at [`CHI2_3DOF_999`] is 0.001: `erfc(√(x/2)) + √(2x/π) e^(−x/2)`, the
    /// erfc by Simpson's rule over [√(x/2), √(x/2) + 8] (the rest is below 1e-40).
    #[test]
    fn three_dof_999_is_the_quantile() {
        let x = CHI2_3DOF_999;
        let a = (x / 2.0).sqrt();
        let n = 20_000;
        let h = 8.0 / f64::from(n);
        let f = |t: f64| (-t * t).exp();
        let mut sum = f(a) + f(a + 8.0);
        for k in 1..n {
            sum += f(a + f64::from(k) * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        let erfc = sum * h / 3.0 * 2.0 / std::f64::consts::PI.sqrt();
        let tail = erfc + (2.0 * x / std::f64::consts::PI).sqrt() * (-x / 2.0).exp();
        assert!((tail - 0.001).abs() < 1e-12, "{tail}");
    }

    #[test]
    fn tail_is_the_poisson_sum() {
        // Two degrees of freedom: exponential, P(χ² > x) = e^{-x/2}.
        for x in [0.0_f64, 0.5, 3.0, 40.0, 1500.0] {
            let expected = (-0.5 * x).exp();
            assert!((upper_tail_even(x, 1) - expected).abs() <= 1e-15 * expected.max(1e-300));
        }
        // Monotone in x, and no under/overflow far out in the tail.
        let mut previous = 1.0;
        for k in 0..100 {
            let q = upper_tail_even(f64::from(k) * 10.0, 40);
            assert!(q <= previous && q >= 0.0 && q.is_finite());
            previous = q;
        }
    }

    #[test]
    fn degenerate_probabilities() {
        assert_eq!(quantile_even(0.0, 4), 0.0);
        assert_eq!(quantile_even(f64::NAN, 4), 0.0);
        assert_eq!(quantile_even(1.0, 4), f64::INFINITY);
    }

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
}
