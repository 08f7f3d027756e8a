//! Exact solves with the block-sparse Ω: dense Cholesky while the state is small, block-Jacobi
//! preconditioned conjugate gradients (warm-started) beyond. A conjugate-gradient solve that
//! reaches [`CG_MAX_ITER`] without the tolerance is an error ([`SolveError::NotConverged`],
//! carrying its last iterate); the marginals count such solves in their [`SolveCache`], and the
//! filter reports the count ([`crate::Backend::unconverged_solves`]).

use nalgebra::{DMatrix, DVector};

use crate::info::BlockInfo;

/// Largest state dimension solved densely.
pub const DENSE_MAX_DIM: usize = 1500;
/// Relative residual at which conjugate gradients stop.
pub const CG_TOL: f64 = 1e-11;
/// Iteration cap of conjugate gradients.
pub const CG_MAX_ITER: usize = 5000;

/// Why [`solve`] gave no exact solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Ω, or one of its diagonal blocks (the preconditioner), is not positive definite.
    #[error("the information matrix is not positive definite")]
    NotPositiveDefinite,
    /// Conjugate gradients stopped at the iteration cap with the relative residual (worst
    /// right-hand-side column) still above [`CG_TOL`].
    #[error(
        "conjugate gradients did not converge: relative residual {relative_residual:.3e} after \
         {iterations} iterations (tolerance {CG_TOL:e})"
    )]
    NotConverged {
        /// Iterations run.
        iterations: usize,
        /// `|b − Ω x| / |b|` of the last iterate, worst column.
        relative_residual: f64,
        /// The last iterate, per block as a solution would be: the caller may go on with it,
        /// after counting the failure.
        best: Vec<DMatrix<f64>>,
    },
}

/// The last solution of a repeated solve, to warm-start the next, and how many of the solves
/// made through it did not converge.
#[derive(Debug, Clone)]
pub struct SolveCache {
    last: Option<Vec<DMatrix<f64>>>,
    /// Solves through [`solve_counted`], [`marginal`] or [`all_marginals`] with this cache
    /// that stopped at the iteration cap above the tolerance (their last iterate was used).
    pub unconverged: u64,
    /// Conjugate-gradient iteration cap of those solves.
    max_iter: usize,
}

impl Default for SolveCache {
    fn default() -> Self {
        Self::with_max_iter(CG_MAX_ITER)
    }
}

impl SolveCache {
    /// A cache whose solves stop conjugate gradients after `max_iter` iterations (the default
    /// is [`CG_MAX_ITER`]; a small cap lets tests reach the unconverged path).
    pub fn with_max_iter(max_iter: usize) -> Self {
        Self {
            last: None,
            unconverged: 0,
            max_iter,
        }
    }
}

fn dense_solve(info: &BlockInfo, rhs: &[DMatrix<f64>]) -> Option<Vec<DMatrix<f64>>> {
    let blocks: Vec<usize> = (0..info.len()).collect();
    let o = info.offsets(&blocks);
    let k = rhs.first()?.ncols();
    let mut b = DMatrix::zeros(o[blocks.len()], k);
    for (i, r) in rhs.iter().enumerate() {
        b.view_mut((o[i], 0), (r.nrows(), k)).copy_from(r);
    }
    let x = info.dense(&blocks).cholesky()?.solve(&b);
    Some(
        blocks
            .iter()
            .map(|&i| x.view((o[i], 0), (info.dim(i), k)).clone_owned())
            .collect(),
    )
}

fn dot_cols(a: &[DMatrix<f64>], b: &[DMatrix<f64>], k: usize) -> DVector<f64> {
    let mut d = DVector::zeros(k);
    for (x, y) in a.iter().zip(b) {
        for c in 0..k {
            d[c] += x.column(c).dot(&y.column(c));
        }
    }
    d
}

/// Block-Jacobi preconditioned conjugate gradients, every column of `rhs` at once, stopping
/// when every column's relative residual is at most [`CG_TOL`] or after `max_iter` iterations
/// ([`SolveError::NotConverged`]).
fn pcg(
    info: &BlockInfo,
    rhs: &[DMatrix<f64>],
    warm: Option<&[DMatrix<f64>]>,
    max_iter: usize,
) -> Result<Vec<DMatrix<f64>>, SolveError> {
    let k = rhs.first().ok_or(SolveError::NotPositiveDefinite)?.ncols();
    let precond: Vec<DMatrix<f64>> = (0..info.len())
        .map(|i| info.diag(i).clone().cholesky().map(|c| c.inverse()))
        .collect::<Option<_>>()
        .ok_or(SolveError::NotPositiveDefinite)?;
    let mut x: Vec<DMatrix<f64>> = match warm {
        Some(w)
            if w.len() == rhs.len() && w.iter().zip(rhs).all(|(a, b)| a.shape() == b.shape()) =>
        {
            w.to_vec()
        }
        _ => rhs.iter().map(|r| DMatrix::zeros(r.nrows(), k)).collect(),
    };
    let ax = info.mul(&x);
    let mut r: Vec<DMatrix<f64>> = rhs.iter().zip(&ax).map(|(b, a)| b - a).collect();
    let mut z: Vec<DMatrix<f64>> = precond.iter().zip(&r).map(|(m, v)| m * v).collect();
    let mut p = z.clone();
    let mut rz = dot_cols(&r, &z, k);
    let bnorm = dot_cols(rhs, rhs, k).map(|b| b.sqrt().max(1e-300));
    // The worst column's relative residual.
    let relative = |r: &[DMatrix<f64>]| {
        let rn = dot_cols(r, r, k);
        (0..k).map(|c| rn[c].sqrt() / bnorm[c]).fold(0.0, f64::max)
    };
    for _ in 0..max_iter {
        if relative(&r) <= CG_TOL {
            return Ok(x);
        }
        let ap = info.mul(&p);
        let pap = dot_cols(&p, &ap, k);
        let alpha = DVector::from_fn(k, |c, _| if pap[c] > 0.0 { rz[c] / pap[c] } else { 0.0 });
        for i in 0..x.len() {
            for c in 0..k {
                let (pc, apc) = (p[i].column(c).clone_owned(), ap[i].column(c).clone_owned());
                let mut xc = x[i].column_mut(c);
                xc.axpy(alpha[c], &pc, 1.0);
                let mut rc = r[i].column_mut(c);
                rc.axpy(-alpha[c], &apc, 1.0);
            }
        }
        z = precond.iter().zip(&r).map(|(m, v)| m * v).collect();
        let rz_new = dot_cols(&r, &z, k);
        let beta = DVector::from_fn(k, |c, _| if rz[c] > 0.0 { rz_new[c] / rz[c] } else { 0.0 });
        for i in 0..p.len() {
            for c in 0..k {
                let zc = z[i].column(c).clone_owned();
                let mut pc = p[i].column_mut(c);
                pc *= beta[c];
                pc += zc;
            }
        }
        rz = rz_new;
    }
    let relative_residual = relative(&r);
    if relative_residual <= CG_TOL {
        return Ok(x);
    }
    Err(SolveError::NotConverged {
        iterations: max_iter,
        relative_residual,
        best: x,
    })
}

/// Solves Ω X = B (B given per block): densely up to [`DENSE_MAX_DIM`], else by conjugate
/// gradients from `warm`.
///
/// # Errors
/// [`SolveError::NotPositiveDefinite`]; [`SolveError::NotConverged`] (with the last iterate)
/// when conjugate gradients reach [`CG_MAX_ITER`].
pub fn solve(
    info: &BlockInfo,
    rhs: &[DMatrix<f64>],
    warm: Option<&[DMatrix<f64>]>,
) -> Result<Vec<DMatrix<f64>>, SolveError> {
    solve_capped(info, rhs, warm, CG_MAX_ITER)
}

fn solve_capped(
    info: &BlockInfo,
    rhs: &[DMatrix<f64>],
    warm: Option<&[DMatrix<f64>]>,
    max_iter: usize,
) -> Result<Vec<DMatrix<f64>>, SolveError> {
    if info.total_dim() <= DENSE_MAX_DIM {
        dense_solve(info, rhs).ok_or(SolveError::NotPositiveDefinite)
    } else {
        pcg(info, rhs, warm, max_iter)
    }
}

/// [`solve`] with `cache`'s iteration cap, going on with the last iterate of an unconverged
/// solve and counting it in `cache`; `None` only when Ω is not positive definite. (`warm` is
/// the caller's: `cache`'s own warm start is [`marginal`]'s.)
pub fn solve_counted(
    info: &BlockInfo,
    rhs: &[DMatrix<f64>],
    warm: Option<&[DMatrix<f64>]>,
    cache: &mut SolveCache,
) -> Option<Vec<DMatrix<f64>>> {
    go_on(
        solve_capped(info, rhs, warm, cache.max_iter),
        &mut cache.unconverged,
    )
}

/// A solve's answer, or an unconverged solve's last iterate (counted in `unconverged`).
fn go_on(
    solved: Result<Vec<DMatrix<f64>>, SolveError>,
    unconverged: &mut u64,
) -> Option<Vec<DMatrix<f64>>> {
    match solved {
        Ok(x) => Some(x),
        Err(SolveError::NotConverged { best, .. }) => {
            *unconverged += 1;
            Some(best)
        }
        Err(SolveError::NotPositiveDefinite) => None,
    }
}

/// Marginal covariance of block `b`: the `b` block of Ω⁻¹ (infinite when Ω is not positive
/// definite; an unconverged solve is counted in `cache`).
pub fn marginal(info: &BlockInfo, b: usize, cache: &mut SolveCache) -> DMatrix<f64> {
    let d = info.dim(b);
    let rhs: Vec<DMatrix<f64>> = (0..info.len())
        .map(|i| {
            if i == b {
                DMatrix::identity(d, d)
            } else {
                DMatrix::zeros(info.dim(i), d)
            }
        })
        .collect();
    let warm = cache.last.take();
    match solve_counted(info, &rhs, warm.as_deref(), cache) {
        Some(x) => {
            let m = x[b].clone();
            cache.last = Some(x);
            (&m + m.transpose()) * 0.5
        }
        None => {
            cache.last = warm;
            DMatrix::identity(d, d) * f64::INFINITY
        }
    }
}

/// The diagonal blocks of Ω⁻¹ (every block's marginal covariance); unconverged solves are
/// counted in `counts` (whose warm start is left alone: these solves warm-start each other).
pub fn all_marginals(info: &BlockInfo, counts: &mut SolveCache) -> Vec<DMatrix<f64>> {
    let blocks: Vec<usize> = (0..info.len()).collect();
    if info.total_dim() <= DENSE_MAX_DIM {
        let o = info.offsets(&blocks);
        if let Some(inv) = info.dense(&blocks).cholesky().map(|c| c.inverse()) {
            return blocks
                .iter()
                .map(|&i| {
                    inv.view((o[i], o[i]), (info.dim(i), info.dim(i)))
                        .clone_owned()
                })
                .collect();
        }
    }
    let mut cache = SolveCache::with_max_iter(counts.max_iter);
    let out = blocks
        .iter()
        .map(|&i| marginal(info, i, &mut cache))
        .collect();
    counts.unconverged += cache.unconverged;
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Linear-Gaussian toy: prior N(m, P) on two blocks, z = H x + v, v ~ N(0, R). The
    /// information-form update (Ω += HᵀR⁻¹H, ξ += HᵀR⁻¹(z − Hm)) and a solve give the
    /// closed-form Kalman posterior, whether solved densely or by conjugate gradients.
    #[test]
    fn information_update_equals_the_closed_form_posterior() {
        let p = DMatrix::from_row_slice(
            4,
            4,
            &[
                2.0, 0.3, 0.1, 0.0, //
                0.3, 1.0, 0.0, 0.2, //
                0.1, 0.0, 1.5, 0.4, //
                0.0, 0.2, 0.4, 0.8,
            ],
        );
        let m = DVector::from_row_slice(&[1.0, -2.0, 0.5, 3.0]);
        let h = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, -1.0, 0.0, 0.0, 2.0, 0.0, 1.0]);
        let r = DMatrix::from_row_slice(2, 2, &[0.1, 0.02, 0.02, 0.2]);
        let z = DVector::from_row_slice(&[0.7, -0.4]);
        // Closed form.
        let s = &h * &p * h.transpose() + &r;
        let k = &p * h.transpose() * s.try_inverse().unwrap();
        let mean = &m + &k * (&z - &h * &m);
        let cov = &p - &k * &h * &p;
        // Information form in two 2-D blocks (error around m).
        let omega = p.try_inverse().unwrap();
        let ri = r.try_inverse().unwrap();
        let omega_post = omega + h.transpose() * &ri * &h;
        let xi = h.transpose() * &ri * (&z - &h * &m);
        let mut info = BlockInfo::default();
        info.push(DMatrix::zeros(2, 2));
        info.push(DMatrix::zeros(2, 2));
        info.add(0, 1, &DMatrix::from_element(2, 2, 1.0));
        info.set_dense(&[0, 1], &omega_post);
        info.set_dense_xi(&[0, 1], &xi);
        let rhs = vec![
            DMatrix::from_column_slice(2, 1, info.xi[0].as_slice()),
            DMatrix::from_column_slice(2, 1, info.xi[1].as_slice()),
        ];
        for x in [
            dense_solve(&info, &rhs).unwrap(),
            pcg(&info, &rhs, None, CG_MAX_ITER).unwrap(),
        ] {
            let got = &m + DVector::from_iterator(4, x.iter().flat_map(|b| b.iter().copied()));
            assert!((got - &mean).norm() < 1e-10, "posterior mean");
        }
        let marg = all_marginals(&info, &mut SolveCache::default());
        assert!(
            (&marg[0] - cov.view((0, 0), (2, 2))).norm() < 1e-10,
            "posterior covariance"
        );
        assert!((&marg[1] - cov.view((2, 2), (2, 2))).norm() < 1e-10);
    }

    /// Block dimensions of [`seif_shaped`]: the robot's 15, then 6 per landmark.
    const ROBOT: usize = 15;
    const LANDMARK: usize = 6;

    /// Ω += Jᵀ J for a whitened factor with Jacobian blocks `jac` on `blocks`.
    fn add_factor(info: &mut BlockInfo, blocks: &[usize], jac: &[DMatrix<f64>]) {
        for (a, &i) in blocks.iter().enumerate() {
            for (b, &j) in blocks.iter().enumerate() {
                if b >= a {
                    info.add(i, j, &(jac[a].transpose() * &jac[b]));
                }
            }
        }
    }

    /// An Ω of the shape and size the SEIF solves by conjugate gradients: the robot and `n`
    /// landmarks, built as the filter builds it, from whitened Gaussian factors (so SPD):
    /// every landmark's weak prior (σ 100 m), a relative factor (σ 1–10 cm) to each of the
    /// three landmarks before it (what sparsification and mean recovery leave along a survey
    /// line), and a tag observation (σ 1–10 cm) to the robot for the last `active` landmarks
    /// (the active set); a robot prior (σ 0.1). Entries of each Jacobian block are uniform in
    /// [−1, 1] so that no two blocks share a scale or an eigenvalue.
    pub(crate) fn seif_shaped(n: usize, active: usize, seed: u64) -> BlockInfo {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut info = BlockInfo::default();
        info.push(DMatrix::identity(ROBOT, ROBOT) * 1e2);
        for _ in 0..n {
            info.push(DMatrix::identity(LANDMARK, LANDMARK) * 1e-4);
        }
        let jac = |rows: usize, cols: usize, rng: &mut rand_chacha::ChaCha8Rng| {
            let w = 1.0 / rng.random_range(0.01..0.1);
            DMatrix::from_fn(rows, cols, |_, _| w * rng.random_range(-1.0..1.0))
        };
        for l in 1..=n {
            for back in 1..=3usize {
                if l > back {
                    let a = jac(LANDMARK, LANDMARK, &mut rng);
                    let b = -&a + jac(LANDMARK, LANDMARK, &mut rng) * 0.1;
                    add_factor(&mut info, &[l - back, l], &[b, a]);
                }
            }
            if l + active > n {
                let (r, m) = (
                    jac(LANDMARK, ROBOT, &mut rng),
                    jac(LANDMARK, LANDMARK, &mut rng),
                );
                add_factor(&mut info, &[0, l], &[r, m]);
            }
        }
        info
    }

    /// Right-hand sides of `k` columns, one block per block of `info`, uniform in [−1, 1].
    pub(crate) fn random_rhs(info: &BlockInfo, k: usize, seed: u64) -> Vec<DMatrix<f64>> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..info.len())
            .map(|i| DMatrix::from_fn(info.dim(i), k, |_, _| rng.random_range(-1.0..1.0)))
            .collect()
    }

    fn stacked(x: &[DMatrix<f64>]) -> DMatrix<f64> {
        let k = x[0].ncols();
        let rows: usize = x.iter().map(DMatrix::nrows).sum();
        let mut m = DMatrix::zeros(rows, k);
        let mut o = 0;
        for b in x {
            m.view_mut((o, 0), (b.nrows(), k)).copy_from(b);
            o += b.nrows();
        }
        m
    }

    /// 300 landmarks (1 815 dimensions, above [`DENSE_MAX_DIM`], so [`solve`] takes conjugate
    /// gradients): the solution agrees with a dense Cholesky solve of the same system, for a
    /// mean recovery (one column) and a robot marginal (15 columns, warm-started as
    /// [`marginal`] does).
    #[test]
    fn conjugate_gradients_match_the_dense_solve_at_a_realistic_size() {
        let info = seif_shaped(300, 10, 11);
        assert!(info.total_dim() > DENSE_MAX_DIM, "{}", info.total_dim());
        // Measured 1.3e-11 (one column) and 8.4e-12 (15 columns): a relative residual of
        // CG_TOL = 1e-11 bounds the relative error by CG_TOL · cond(Ω). 1e-8 leaves a
        // thousandfold margin and still fails an iterate stopped early (3 iterations leave a
        // relative residual of order 0.1, see the next test).
        const REL_ERR: f64 = 1e-8;
        let dense = info.dense(&(0..info.len()).collect::<Vec<_>>());
        let chol = dense.cholesky().expect("SPD by construction");
        let mut cache = SolveCache::default();
        for (k, seed) in [(1, 21), (ROBOT, 22)] {
            let rhs = random_rhs(&info, k, seed);
            let want = chol.solve(&stacked(&rhs));
            let got = solve(&info, &rhs, cache.last.as_deref()).expect("converges");
            let err = (stacked(&got) - &want).norm() / want.norm();
            println!("{k} columns: relative error {err:e}");
            assert!(err < REL_ERR, "{k} columns: relative error {err:e}");
            cache.last = Some(got);
        }
        // And through marginal(), which counts nothing here.
        let m = marginal(&info, 0, &mut cache);
        let inv_rows = chol.solve(&DMatrix::identity(info.total_dim(), ROBOT));
        let want = inv_rows.view((0, 0), (ROBOT, ROBOT)).clone_owned();
        let err = (&m - &want).norm() / want.norm();
        assert!(err < REL_ERR, "robot marginal: relative error {err:e}");
        assert_eq!(cache.unconverged, 0);
    }

    /// Stopped short of the tolerance, conjugate gradients say so (with the residual of the
    /// iterate they return), and the solves that go on with that iterate count it.
    #[test]
    fn an_unconverged_solve_is_an_error_and_is_counted() {
        let info = seif_shaped(300, 10, 12);
        let rhs = random_rhs(&info, 2, 23);
        let cap = 3;
        let Err(SolveError::NotConverged {
            iterations,
            relative_residual,
            best,
        }) = pcg(&info, &rhs, None, cap)
        else {
            panic!(
                "3 iterations cannot reach a relative residual of {CG_TOL:e} on 1 815 dimensions"
            );
        };
        assert_eq!(iterations, cap);
        assert!(relative_residual > CG_TOL, "{relative_residual:e}");
        // The stated residual is the returned iterate's (worst column).
        let r = stacked(&rhs) - stacked(&info.mul(&best));
        let b = stacked(&rhs);
        let worst = (0..2)
            .map(|c| r.column(c).norm() / b.column(c).norm())
            .fold(0.0, f64::max);
        assert!(
            (worst - relative_residual).abs() <= 1e-9 * worst,
            "{worst:e} vs {relative_residual:e}"
        );
        let mut unconverged = 0;
        let x = go_on(pcg(&info, &rhs, None, cap), &mut unconverged);
        assert_eq!(unconverged, 1);
        assert_eq!(x.map(|x| stacked(&x)), Some(stacked(&best)));
        // A converged solve counts nothing; a singular one is no solution.
        assert!(go_on(pcg(&info, &rhs, None, CG_MAX_ITER), &mut unconverged).is_some());
        assert_eq!(unconverged, 1);
        assert!(go_on(Err(SolveError::NotPositiveDefinite), &mut unconverged).is_none());
        assert_eq!(unconverged, 1);
    }
}
