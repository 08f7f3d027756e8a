//! Exact solves with the block-sparse Ω: dense Cholesky while the state is small, block-Jacobi
//! preconditioned conjugate gradients (warm-started) beyond.

use nalgebra::{DMatrix, DVector};

use crate::info::BlockInfo;

/// Largest state dimension solved densely.
pub const DENSE_MAX_DIM: usize = 1500;
/// Relative residual at which conjugate gradients stop.
pub const CG_TOL: f64 = 1e-11;
/// Iteration cap of conjugate gradients.
pub const CG_MAX_ITER: usize = 5000;

/// The last solution of a repeated solve, to warm-start the next.
#[derive(Debug, Clone, Default)]
pub struct SolveCache {
    last: Option<Vec<DMatrix<f64>>>,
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

fn pcg(
    info: &BlockInfo,
    rhs: &[DMatrix<f64>],
    warm: Option<&[DMatrix<f64>]>,
) -> Option<Vec<DMatrix<f64>>> {
    let k = rhs.first()?.ncols();
    let precond: Vec<DMatrix<f64>> = (0..info.len())
        .map(|i| info.diag(i).clone().cholesky().map(|c| c.inverse()))
        .collect::<Option<_>>()?;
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
    let bnorm = dot_cols(rhs, rhs, k).map(f64::sqrt);
    for _ in 0..CG_MAX_ITER {
        let rn = dot_cols(&r, &r, k).map(f64::sqrt);
        if (0..k).all(|c| rn[c] <= CG_TOL * bnorm[c].max(1e-300)) {
            return Some(x);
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
    Some(x)
}

/// Solves Ω X = B (B given per block).
pub fn solve(
    info: &BlockInfo,
    rhs: &[DMatrix<f64>],
    warm: Option<&[DMatrix<f64>]>,
) -> Option<Vec<DMatrix<f64>>> {
    if info.total_dim() <= DENSE_MAX_DIM {
        dense_solve(info, rhs)
    } else {
        pcg(info, rhs, warm)
    }
}

/// Marginal covariance of block `b`: the `b` block of Ω⁻¹.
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
    match solve(info, &rhs, cache.last.as_deref()) {
        Some(x) => {
            let m = x[b].clone();
            cache.last = Some(x);
            (&m + m.transpose()) * 0.5
        }
        None => DMatrix::identity(d, d) * f64::INFINITY,
    }
}

/// The diagonal blocks of Ω⁻¹ (every block's marginal covariance).
pub fn all_marginals(info: &BlockInfo) -> Vec<DMatrix<f64>> {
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
    let mut cache = SolveCache::default();
    blocks
        .iter()
        .map(|&i| marginal(info, i, &mut cache))
        .collect()
}

#[cfg(test)]
mod tests {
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
            pcg(&info, &rhs, None).unwrap(),
        ] {
            let got = &m + DVector::from_iterator(4, x.iter().flat_map(|b| b.iter().copied()));
            assert!((got - &mean).norm() < 1e-10, "posterior mean");
        }
        let marg = all_marginals(&info);
        assert!(
            (&marg[0] - cov.view((0, 0), (2, 2))).norm() < 1e-10,
            "posterior covariance"
        );
        assert!((&marg[1] - cov.view((2, 2), (2, 2))).norm() < 1e-10);
    }
}
