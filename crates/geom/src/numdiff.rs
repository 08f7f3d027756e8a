//! Test helpers: central-difference Jacobians and a tolerance check shared by every module.

use nalgebra::{SMatrix, SVector};

/// Agreement required between an analytic Jacobian and its central difference, relative to
/// `max(1, |entry|)`: the difference's truncation error is ~h² ≈ 1e-12 and its rounding error
/// ~eps·|f|/h ≈ 1e-10·|f|, both far below this.
pub const JAC_TOL: f64 = 1e-6;

/// Relative step of the central differences.
pub const STEP: f64 = 1e-6;

/// The central-difference Jacobian of `f` at `x`, step `STEP * max(1, |x_i|)` per coordinate.
pub fn numeric_jacobian<const N: usize, const M: usize>(
    f: impl Fn(&SVector<f64, N>) -> SVector<f64, M>,
    x: &SVector<f64, N>,
) -> SMatrix<f64, M, N> {
    let mut jac = SMatrix::<f64, M, N>::zeros();
    for i in 0..N {
        let h = STEP * x[i].abs().max(1.0);
        let mut plus = *x;
        let mut minus = *x;
        plus[i] += h;
        minus[i] -= h;
        let column = (f(&plus) - f(&minus)) / (2.0 * h);
        jac.set_column(i, &column);
    }
    jac
}

/// Panics with both matrices printed unless every entry agrees within `JAC_TOL` (relative).
pub fn assert_jacobian_close<const M: usize, const N: usize>(
    what: &str,
    analytic: &SMatrix<f64, M, N>,
    numeric: &SMatrix<f64, M, N>,
) {
    for r in 0..M {
        for c in 0..N {
            let (a, n) = (analytic[(r, c)], numeric[(r, c)]);
            let tol = JAC_TOL * a.abs().max(1.0);
            assert!(
                (a - n).abs() <= tol,
                "{what}: entry ({r}, {c}) analytic {a:.9e} vs numeric {n:.9e} (tol {tol:.1e})\n\
                 analytic = {analytic:.6}\nnumeric = {numeric:.6}"
            );
        }
    }
}
