//! Exact solves with the block-sparse Ω by a sparse Cholesky factorisation (faer's simplicial
//! LLᵀ), with a fill-reducing order of the blocks (faer's approximate minimum degree on the
//! block graph), and every block's marginal covariance from the factor by the Takahashi
//! recursion (the selected inverse: the entries of Ω⁻¹ on the pattern of L, never the dense
//! inverse). A factorisation that fails (Ω not positive definite) is an error the caller counts
//! ([`crate::Backend::solver_failures`]); nothing is skipped silently.
//!
//! Cost: the factorisation is O(Σ_j |L_{:,j}|²) and the selected inverse the same order, both
//! linear in the map for the banded Ω a survey leaves; these are the filter's O(map) steps
//! (docs/seif.md, "Cost per frame"), run only where documented.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::simplicial;
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};
use nalgebra::DMatrix;

use crate::info::BlockInfo;

/// Why a solve gave no solution.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SolveError {
    /// Ω is not positive definite (a non-positive pivot in the factorisation).
    #[error("the information matrix is not positive definite")]
    NotPositiveDefinite,
    /// The sparse factorisation could not be set up (its message; out of memory, say).
    #[error("sparse factorisation failed: {0}")]
    Factorisation(String),
}

/// The sparse Cholesky factor L Lᵀ = P Ω Pᵀ of a [`BlockInfo`], P a block permutation.
#[derive(Debug)]
pub struct SparseFactor {
    /// The blocks in factor order (position → block).
    order: Vec<usize>,
    /// Scalar offset of each block (by block index) in the permuted order.
    offset: Vec<usize>,
    dims: Vec<usize>,
    n: usize,
    symbolic: simplicial::SymbolicSimplicialCholesky<usize>,
    values: Vec<f64>,
}

fn faer_err(e: impl std::fmt::Display) -> SolveError {
    SolveError::Factorisation(e.to_string())
}

/// A fill-reducing order of the blocks: position → block (approximate minimum degree on the
/// block graph, deterministic).
fn block_order(info: &BlockInfo) -> Result<Vec<usize>, SolveError> {
    let nb = info.len();
    // The block graph's upper triangle (rows ≤ column, diagonal included), rows sorted.
    let mut col_ptr = Vec::with_capacity(nb + 1);
    let mut rows = Vec::new();
    col_ptr.push(0usize);
    for j in 0..nb {
        rows.extend(info.neighbours(j).filter(|&i| i < j));
        rows.push(j);
        col_ptr.push(rows.len());
    }
    let nnz = rows.len();
    let graph = SymbolicSparseColMat::<usize>::new_checked(nb, nb, col_ptr, None, rows);
    let mut perm = vec![0usize; nb];
    let mut perm_inv = vec![0usize; nb];
    let mut mem = MemBuffer::new(amd::order_scratch::<usize>(nb, nnz));
    amd::order(
        &mut perm,
        &mut perm_inv,
        graph.as_ref(),
        amd::Control::default(),
        MemStack::new(&mut mem),
    )
    .map_err(faer_err)?;
    Ok(perm)
}

impl SparseFactor {
    /// Factorises Ω.
    ///
    /// # Errors
    /// [`SolveError::NotPositiveDefinite`], or [`SolveError::Factorisation`].
    pub fn new(info: &BlockInfo) -> Result<Self, SolveError> {
        info.touch(info.len());
        let order = block_order(info)?;
        let nb = info.len();
        let mut pos = vec![0usize; nb];
        for (p, &b) in order.iter().enumerate() {
            pos[b] = p;
        }
        let dims: Vec<usize> = (0..nb).map(|b| info.dim(b)).collect();
        let mut offset = vec![0usize; nb];
        let mut acc = 0;
        for &b in &order {
            offset[b] = acc;
            acc += dims[b];
        }
        let n = acc;
        // P Ω Pᵀ's upper triangle, column by column, rows sorted.
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut rows = Vec::new();
        let mut vals = Vec::new();
        col_ptr.push(0usize);
        for &bj in &order {
            let mut earlier: Vec<usize> =
                info.neighbours(bj).filter(|&i| pos[i] < pos[bj]).collect();
            earlier.sort_unstable_by_key(|&i| pos[i]);
            for c in 0..dims[bj] {
                for &bi in &earlier {
                    let l = info.link(bi, bj).ok_or(SolveError::NotPositiveDefinite)?;
                    for r in 0..dims[bi] {
                        rows.push(offset[bi] + r);
                        vals.push(l[(r, c)]);
                    }
                }
                let d = info.diag(bj);
                for r in 0..=c {
                    rows.push(offset[bj] + r);
                    vals.push(d[(r, c)]);
                }
                col_ptr.push(rows.len());
            }
        }
        let nnz = rows.len();
        let upper = SparseColMat::<usize, f64>::new(
            SymbolicSparseColMat::<usize>::new_checked(n, n, col_ptr, None, rows),
            vals,
        );
        let mut mem = MemBuffer::new(StackReq::any_of(&[
            simplicial::prefactorize_symbolic_cholesky_scratch::<usize>(n, nnz),
            simplicial::factorize_simplicial_symbolic_cholesky_scratch::<usize>(n),
            simplicial::factorize_simplicial_numeric_llt_scratch::<usize, f64>(n),
        ]));
        let stack = MemStack::new(&mut mem);
        let mut etree = vec![0isize; n];
        let mut col_counts = vec![0usize; n];
        let etree_ref = simplicial::prefactorize_symbolic_cholesky(
            &mut etree,
            &mut col_counts,
            upper.symbolic(),
            stack,
        );
        let symbolic = simplicial::factorize_simplicial_symbolic_cholesky(
            upper.symbolic(),
            etree_ref,
            &col_counts,
            stack,
        )
        .map_err(faer_err)?;
        let mut values = vec![0.0; symbolic.len_val()];
        simplicial::factorize_simplicial_numeric_llt::<usize, f64>(
            &mut values,
            upper.as_ref(),
            LltRegularization {
                dynamic_regularization_delta: 0.0,
                dynamic_regularization_epsilon: 0.0,
            },
            &symbolic,
            stack,
        )
        .map_err(|_| SolveError::NotPositiveDefinite)?;
        // The Takahashi recursion reads each column's diagonal first.
        let (cp, ri) = (symbolic.col_ptr(), symbolic.row_idx());
        let ok = (0..n).all(|j| {
            cp[j] < cp[j + 1]
                && ri[cp[j]] == j
                && values[cp[j]] > 0.0
                && values[cp[j]].is_finite()
                && ri[cp[j]..cp[j + 1]].windows(2).all(|w| w[0] < w[1])
        });
        if !ok {
            return Err(SolveError::NotPositiveDefinite);
        }
        Ok(Self {
            order,
            offset,
            dims,
            n,
            symbolic,
            values,
        })
    }

    /// Non-zeros of L.
    pub fn factor_nnz(&self) -> usize {
        self.values.len()
    }

    /// Solves Ω X = B, B given per block (every block the same column count).
    pub fn solve(&self, rhs: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
        let k = rhs.first().map_or(0, DMatrix::ncols);
        let mut buf = vec![0.0; self.n * k];
        for (b, r) in rhs.iter().enumerate() {
            for c in 0..k {
                for i in 0..self.dims[b] {
                    buf[c * self.n + self.offset[b] + i] = r[(i, c)];
                }
            }
        }
        if k > 0 && self.n > 0 {
            let llt =
                simplicial::SimplicialLltRef::<'_, usize, f64>::new(&self.symbolic, &self.values);
            let mut mem = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(k));
            llt.solve_in_place_with_conj(
                Conj::No,
                MatMut::from_column_major_slice_mut(&mut buf, self.n, k),
                Par::Seq,
                MemStack::new(&mut mem),
            );
        }
        (0..self.dims.len())
            .map(|b| DMatrix::from_fn(self.dims[b], k, |i, c| buf[c * self.n + self.offset[b] + i]))
            .collect()
    }

    /// The selected inverse Z = (P Ω Pᵀ)⁻¹ on the pattern of L (Takahashi, Fagan & Chen 1973),
    /// block by block ([`Self::selected_inverse_blocks`]) where the factor has the block
    /// structure Ω's blocks give it, else column by column
    /// ([`Self::selected_inverse_columns`]).
    fn selected_inverse(&self) -> Vec<f64> {
        self.selected_inverse_blocks()
            .unwrap_or_else(|| self.selected_inverse_columns())
    }

    /// The selected inverse one block column at a time. A dense diagonal block J of Ω makes
    /// J's columns of L share the rows R below J (each a union of whole blocks), so with
    /// Z L = L⁻ᵀ (upper triangular) read on J's columns:
    /// Z_RJ = −Z_RR L_RJ L_JJ⁻¹ and Z_JJ = L_JJ⁻ᵀ (I + L_RJᵀ Z_RR L_RJ) L_JJ⁻¹,
    /// Z_RR gathered once per block from the columns already done (the pattern is closed)
    /// and the rest dense products: the column recursion's arithmetic without its per-column
    /// scatter. None where a block's columns do not share their rows (then the column
    /// recursion).
    fn selected_inverse_blocks(&self) -> Option<Vec<f64>> {
        let (cp, ri) = (self.symbolic.col_ptr(), self.symbolic.row_idx());
        let l = &self.values;
        let mut z = vec![0.0; l.len()];
        let mut local = vec![usize::MAX; self.n];
        let mut zrr: Vec<f64> = Vec::new();
        for &b in self.order.iter().rev() {
            let (c0, d) = (self.offset[b], self.dims[b]);
            if d == 0 {
                continue;
            }
            let first = cp[c0];
            if cp[c0 + 1] < first + d || (0..d).any(|t| ri[first + t] != c0 + t) {
                return None;
            }
            let below = &ri[first + d..cp[c0 + 1]];
            let m = below.len();
            for t in 1..d {
                let s = cp[c0 + t];
                if cp[c0 + t + 1] - s != d - t + m
                    || (0..d - t).any(|u| ri[s + u] != c0 + t + u)
                    || ri[s + d - t..cp[c0 + t + 1]] != *below
                {
                    return None;
                }
            }
            let ljj = DMatrix::from_fn(
                d,
                d,
                |u, t| {
                    if u >= t { l[cp[c0 + t] + u - t] } else { 0.0 }
                },
            );
            // Z_RR, column-major m × m, from the columns of R (each column k ∈ R holds
            // Z_ik for its rows i ≥ k, those in R among them).
            for (a, &i) in below.iter().enumerate() {
                local[i] = a;
            }
            zrr.clear();
            zrr.resize(m * m, 0.0);
            for (a, &k) in below.iter().enumerate() {
                for p in cp[k]..cp[k + 1] {
                    let c = local[ri[p]];
                    if c != usize::MAX {
                        zrr[a * m + c] = z[p];
                        zrr[c * m + a] = z[p];
                    }
                }
            }
            for &i in below {
                local[i] = usize::MAX;
            }
            let lrj = DMatrix::from_fn(m, d, |a, t| l[cp[c0 + t] + d - t + a]);
            let y = nalgebra::DMatrixView::from_slice(&zrr, m, m) * &lrj;
            let upper = ljj.transpose();
            // Z_RJᵀ = −L_JJ⁻ᵀ Yᵀ.
            let zjr = upper.solve_upper_triangular(&(-y.transpose()))?;
            // Z_JJ = L_JJ⁻ᵀ (I + Yᵀ L_RJ) L_JJ⁻¹ (a symmetric middle).
            let middle = DMatrix::identity(d, d) + y.transpose() * &lrj;
            let right = upper.solve_upper_triangular(&middle)?.transpose();
            let zjj = upper.solve_upper_triangular(&right)?;
            for t in 0..d {
                let s = cp[c0 + t];
                for u in t..d {
                    z[s + u - t] = 0.5 * (zjj[(u, t)] + zjj[(t, u)]);
                }
                for a in 0..m {
                    z[s + d - t + a] = zjr[(t, a)];
                }
            }
        }
        Some(z)
    }

    /// The selected inverse Z = (P Ω Pᵀ)⁻¹ on the pattern of L (Takahashi, Fagan & Chen 1973),
    /// column by column:
    /// for j from the last column down, with S_j the rows of column j below the diagonal,
    /// Z_ij = −(1/L_jj) Σ_{k∈S_j} L_kj Z_ik (i ∈ S_j) and
    /// Z_jj = 1/L_jj² − (1/L_jj) Σ_{k∈S_j} L_kj Z_kj; every Z_ik it reads lies on the pattern.
    fn selected_inverse_columns(&self) -> Vec<f64> {
        let (cp, ri) = (self.symbolic.col_ptr(), self.symbolic.row_idx());
        let l = &self.values;
        let mut z = vec![0.0; l.len()];
        // Per column j: `local[i]` is row i's place in S_j (usize::MAX off S_j), and `acc`
        // gathers Σ_{k∈S_j} L_kj Z_ik per i ∈ S_j. Every Z_ik with i, k ∈ S_j lies in column
        // min(i, k) (the pattern is closed), so one pass over the columns k ∈ S_j, reading
        // their entries in S_j, visits each pair once: no search (a binary search per pair made
        // it 2/3 of a team run's time).
        let mut local = vec![usize::MAX; self.n];
        let mut acc: Vec<f64> = Vec::new();
        for j in (0..self.n).rev() {
            let (start, end) = (cp[j], cp[j + 1]);
            let ljj = l[start];
            let rows = &ri[start + 1..end];
            let lj = &l[start + 1..end];
            for (a, &i) in rows.iter().enumerate() {
                local[i] = a;
            }
            acc.clear();
            acc.resize(rows.len(), 0.0);
            for (a, &k) in rows.iter().enumerate() {
                // Column k: its diagonal Z_kk, then Z_ik for rows i > k, those in S_j.
                let ck = cp[k];
                acc[a] += lj[a] * z[ck];
                for p in ck + 1..cp[k + 1] {
                    let b = local[ri[p]];
                    if b != usize::MAX {
                        // Z_ik = Z_ki: target i (b) with summand k (a), and target k with i.
                        acc[b] += lj[a] * z[p];
                        acc[a] += lj[b] * z[p];
                    }
                }
            }
            for (a, &i) in rows.iter().enumerate() {
                local[i] = usize::MAX;
                z[start + 1 + a] = -acc[a] / ljj;
            }
            let s: f64 = lj.iter().zip(&z[start + 1..end]).map(|(x, y)| x * y).sum();
            z[start] = 1.0 / (ljj * ljj) - s / ljj;
        }
        z
    }

    /// Every block's marginal covariance (the diagonal blocks of Ω⁻¹), from the selected
    /// inverse.
    pub fn block_marginals(&self) -> Vec<DMatrix<f64>> {
        let z = self.selected_inverse();
        let (cp, ri) = (self.symbolic.col_ptr(), self.symbolic.row_idx());
        let at = |row: usize, col: usize| -> f64 {
            let s = &ri[cp[col]..cp[col + 1]];
            s.binary_search(&row).map_or(0.0, |p| z[cp[col] + p])
        };
        (0..self.dims.len())
            .map(|b| {
                let o = self.offset[b];
                DMatrix::from_fn(self.dims[b], self.dims[b], |r, c| {
                    let (hi, lo) = if r >= c { (r, c) } else { (c, r) };
                    at(o + hi, o + lo)
                })
            })
            .collect()
    }
}

/// Solves Ω X = B (B given per block).
///
/// # Errors
/// [`SolveError`] when Ω cannot be factorised.
pub fn solve(info: &BlockInfo, rhs: &[DMatrix<f64>]) -> Result<Vec<DMatrix<f64>>, SolveError> {
    Ok(SparseFactor::new(info)?.solve(rhs))
}

/// Marginal covariance of block `b`: the `b` block of Ω⁻¹.
///
/// # Errors
/// [`SolveError`] when Ω cannot be factorised.
pub fn marginal(info: &BlockInfo, b: usize) -> Result<DMatrix<f64>, SolveError> {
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
    let x = solve(info, &rhs)?;
    Ok((&x[b] + x[b].transpose()) * 0.5)
}

/// The diagonal blocks of Ω⁻¹ (every block's marginal covariance), by the selected inverse.
///
/// # Errors
/// [`SolveError`] when Ω cannot be factorised.
pub fn all_marginals(info: &BlockInfo) -> Result<Vec<DMatrix<f64>>, SolveError> {
    Ok(SparseFactor::new(info)?.block_marginals())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use nalgebra::DVector;

    /// Linear-Gaussian toy: prior N(m, P) on two blocks, z = H x + v, v ~ N(0, R). The
    /// information-form update (Ω += HᵀR⁻¹H, ξ += HᵀR⁻¹(z − Hm)) and a sparse solve give the
    /// closed-form Kalman posterior, mean and covariance.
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
        let x = solve(&info, &rhs).unwrap();
        let got = &m + DVector::from_iterator(4, x.iter().flat_map(|b| b.iter().copied()));
        assert!((got - &mean).norm() < 1e-10, "posterior mean");
        let marg = all_marginals(&info).unwrap();
        assert!(
            (&marg[0] - cov.view((0, 0), (2, 2))).norm() < 1e-10,
            "posterior covariance"
        );
        assert!((&marg[1] - cov.view((2, 2), (2, 2))).norm() < 1e-10);
        assert!((marginal(&info, 1).unwrap() - cov.view((2, 2), (2, 2))).norm() < 1e-10);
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

    /// The sparse solver equals a dense Cholesky on a 3 015-dimension Ω of the SEIF's shape
    /// (500 landmarks): a mean recovery (one column), a robot marginal (15 columns) and the
    /// selected inverse's marginal blocks of the robot and of landmarks along the chain, to a
    /// relative 1e-9; and the factor is sparse (L holds a few percent of a dense triangle).
    #[test]
    fn sparse_solver_matches_the_dense_one_at_3000_dimensions() {
        let info = seif_shaped(500, 10, 11);
        let n = info.total_dim();
        assert!(n >= 3000, "{n}");
        let dense = info.dense(&(0..info.len()).collect::<Vec<_>>());
        let chol = dense.cholesky().expect("SPD by construction");
        let factor = SparseFactor::new(&info).expect("SPD");
        let fill = factor.factor_nnz() as f64 / (n * (n + 1) / 2) as f64;
        assert!(fill < 0.05, "L fill {fill}");
        for (k, seed) in [(1, 21), (ROBOT, 22)] {
            let rhs = random_rhs(&info, k, seed);
            let want = chol.solve(&stacked(&rhs));
            let got = stacked(&factor.solve(&rhs));
            let err = (&got - &want).norm() / want.norm();
            assert!(err < 1e-9, "{k} columns: relative error {err:e}");
        }
        let marg = factor.block_marginals();
        let o = info.offsets(&(0..info.len()).collect::<Vec<_>>());
        for b in [0usize, 1, 250, 495, 500] {
            let d = info.dim(b);
            let mut e = DMatrix::zeros(n, d);
            for i in 0..d {
                e[(o[b] + i, i)] = 1.0;
            }
            let want = chol.solve(&e).view((o[b], 0), (d, d)).clone_owned();
            let err = (&marg[b] - &want).norm() / want.norm();
            assert!(err < 1e-9, "block {b}: relative error {err:e}");
        }
    }

    /// Every block's marginal from the selected inverse equals the dense inverse's block, on a
    /// smaller Ω of the same shape (the whole inverse is cheap there).
    #[test]
    fn every_block_marginal_matches_the_dense_inverse() {
        let info = seif_shaped(80, 10, 5);
        let all: Vec<usize> = (0..info.len()).collect();
        let inverse = info
            .dense(&all)
            .cholesky()
            .expect("SPD by construction")
            .inverse();
        let o = info.offsets(&all);
        let marg = SparseFactor::new(&info).expect("SPD").block_marginals();
        assert_eq!(marg.len(), info.len());
        for (b, m) in marg.iter().enumerate() {
            let d = info.dim(b);
            let want = inverse.view((o[b], o[b]), (d, d));
            let err = (m - want).norm() / want.norm();
            assert!(err < 1e-10, "block {b}: relative error {err:e}");
        }
    }

    /// The block recursion takes the SEIF's Ω (the block path, not the fallback) and equals
    /// the column recursion on every entry of the pattern.
    #[test]
    fn the_block_selected_inverse_equals_the_column_one() {
        for (n, active, seed) in [(80, 10, 5), (400, 10, 9), (30, 0, 2)] {
            let factor = SparseFactor::new(&seif_shaped(n, active, seed)).expect("SPD");
            let blocks = factor
                .selected_inverse_blocks()
                .expect("a block-sparse Ω gives the block structure");
            let columns = factor.selected_inverse_columns();
            let scale = columns.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let worst = blocks
                .iter()
                .zip(&columns)
                .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
            assert!(
                worst <= 1e-12 * scale,
                "{n} landmarks: {worst:e} of {scale:e}"
            );
        }
    }

    /// A matrix that is not positive definite is an error, not a wrong answer.
    #[test]
    fn an_indefinite_matrix_is_an_error() {
        let mut info = seif_shaped(20, 5, 3);
        info.add(7, 7, &(DMatrix::identity(6, 6) * -1e9));
        assert_eq!(
            SparseFactor::new(&info).err(),
            Some(SolveError::NotPositiveDefinite)
        );
        assert!(all_marginals(&info).is_err());
        assert!(marginal(&info, 0).is_err());
    }
}
