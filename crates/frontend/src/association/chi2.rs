//! χ² quantiles for the gates. Every gate here has an even number of degrees of freedom (8 per
//! detection), where the distribution has a closed form: for `2m` degrees of freedom the upper
//! tail is a Poisson sum, `P(χ²_{2m} > x) = e^{-x/2} Σ_{i<m} (x/2)^i / i!`. The quantile is its
//! root, found by bisection, so no special-function library is needed.

/// χ² with 8 degrees of freedom (four corners) at 99%: the default individual gate.
pub const CHI2_8DOF_99: f64 = 20.090_235_029_663_233;

/// χ² with 8 degrees of freedom at 0.999999: the default new-landmark threshold.
pub const CHI2_8DOF_999999: f64 = 42.700_913_926_544_27;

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

/// The gate for `detections` stacked corner innovations: `χ²_{8 · detections}(p)`.
pub fn corner_gate(p: f64, detections: usize) -> f64 {
    let half_dof = u32::try_from(4 * detections).unwrap_or(u32::MAX);
    quantile_even(p, half_dof)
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
        assert_eq!(corner_gate(0.99, 1), quantile_even(0.99, 4));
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
        assert_eq!(corner_gate(0.99, 0), 0.0);
    }
}
