//! Exact solves with the block-sparse Ω by a sparse Cholesky factorisation (faer's supernodal
//! LLᵀ: columns that share their rows below the diagonal are factorised as one dense panel),
//! with a fill-reducing order of the blocks (faer's approximate minimum degree on the block
//! graph), and every block's marginal covariance from the factor by the Takahashi recursion
//! one supernode at a time (the selected inverse: the entries of Ω⁻¹ on the pattern of L, never
//! the dense inverse). A factorisation that fails (Ω not positive definite) is an error the
//! caller counts ([`crate::Backend::solver_failures`]); nothing is skipped silently.
//!
//! Cost: the factorisation is O(Σ_j |L_{:,j}|²) and the selected inverse the same order, both
//! linear in the map for the banded Ω a survey leaves; these are the filter's O(map) steps
//! (docs/seif.md, "Cost per frame"), run only where documented.

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::sparse::linalg::SymbolicSupernodalParams;
use faer::sparse::linalg::amd;
use faer::sparse::linalg::cholesky::{simplicial, supernodal};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Conj, MatMut, MatRef, Par};
use nalgebra::{DMatrix, DMatrixView};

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
    /// Scalar offset of each block (by block index) in the permuted order.
    offset: Vec<usize>,
    dims: Vec<usize>,
    n: usize,
    symbolic: supernodal::SymbolicSupernodalCholesky<usize>,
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
        // P Ω Pᵀ's upper triangle (its pattern: the symbolic analysis reads it) and lower
        // triangle (with values: the numeric factorisation reads it), column by column, rows
        // sorted.
        // Sized first (a pass over the block links): each triangle holds every diagonal block's
        // triangle and every link once, d_j d_i scalars.
        let triangles: usize = dims.iter().map(|&d| d * (d + 1) / 2).sum();
        let links: usize = (0..nb)
            .map(|j| {
                info.neighbours(j)
                    .filter(|&i| i < j)
                    .map(|i| dims[i] * dims[j])
                    .sum::<usize>()
            })
            .sum();
        let mut upper_ptr = Vec::with_capacity(n + 1);
        let mut upper_rows = Vec::with_capacity(triangles + links);
        let mut lower_ptr = Vec::with_capacity(n + 1);
        let mut lower_rows = Vec::with_capacity(triangles + links);
        let mut vals = Vec::with_capacity(triangles + links);
        upper_ptr.push(0usize);
        lower_ptr.push(0usize);
        let mut earlier: Vec<usize> = Vec::new();
        let mut later: Vec<(usize, &DMatrix<f64>)> = Vec::new();
        for &bj in &order {
            earlier.clear();
            later.clear();
            for (i, l) in info.links(bj) {
                if pos[i] < pos[bj] {
                    earlier.push(i);
                } else {
                    later.push((i, l));
                }
            }
            earlier.sort_unstable_by_key(|&i| pos[i]);
            later.sort_unstable_by_key(|&(i, _)| pos[i]);
            let d = info.diag(bj);
            let dj = dims[bj];
            for c in 0..dj {
                for &bi in &earlier {
                    upper_rows.extend(offset[bi]..offset[bi] + dims[bi]);
                }
                upper_rows.extend(offset[bj]..=offset[bj] + c);
                upper_ptr.push(upper_rows.len());
                lower_rows.extend(offset[bj] + c..offset[bj] + dj);
                vals.extend_from_slice(&d.as_slice()[c * dj + c..(c + 1) * dj]);
                for &(bi, l) in &later {
                    // Ω_ij = Ω_jiᵀ: row r of block i, column c of block j is Ω_ji[(c, r)],
                    // column-major at r · dim j + c.
                    lower_rows.extend(offset[bi]..offset[bi] + dims[bi]);
                    vals.extend(l.as_slice().iter().skip(c).step_by(dj));
                }
                lower_ptr.push(lower_rows.len());
            }
        }
        let upper = SymbolicSparseColMat::<usize>::new_checked(n, n, upper_ptr, None, upper_rows);
        let nnz = upper.compute_nnz();
        let lower = SparseColMat::<usize, f64>::new(
            SymbolicSparseColMat::<usize>::new_checked(n, n, lower_ptr, None, lower_rows),
            vals,
        );
        let mut mem = MemBuffer::new(StackReq::any_of(&[
            simplicial::prefactorize_symbolic_cholesky_scratch::<usize>(n, nnz),
            supernodal::factorize_supernodal_symbolic_cholesky_scratch::<usize>(n),
        ]));
        let stack = MemStack::new(&mut mem);
        let mut etree = vec![0isize; n];
        let mut col_counts = vec![0usize; n];
        let etree_ref = simplicial::prefactorize_symbolic_cholesky(
            &mut etree,
            &mut col_counts,
            upper.as_ref(),
            stack,
        );
        let symbolic = supernodal::factorize_supernodal_symbolic_cholesky(
            upper.as_ref(),
            etree_ref,
            &col_counts,
            stack,
            SymbolicSupernodalParams::default(),
        )
        .map_err(faer_err)?;
        let mut values = vec![0.0; symbolic.len_val()];
        let mut mem = MemBuffer::new(supernodal::factorize_supernodal_numeric_llt_scratch::<
            usize,
            f64,
        >(&symbolic, Par::Seq, Default::default()));
        supernodal::factorize_supernodal_numeric_llt::<usize, f64>(
            &mut values,
            lower.as_ref(),
            LltRegularization {
                dynamic_regularization_delta: 0.0,
                dynamic_regularization_epsilon: 0.0,
            },
            &symbolic,
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .map_err(|_| SolveError::NotPositiveDefinite)?;
        let factor = Self {
            offset,
            dims,
            n,
            symbolic,
            values,
        };
        // Every pivot positive and finite (the selected inverse divides by them).
        let ok = (0..factor.symbolic.n_supernodes()).all(|s| {
            let (_, w, _) = factor.supernode(s);
            let ls = factor.node_values(s);
            (0..w).all(|c| {
                let v = ls[(c, c)];
                v > 0.0 && v.is_finite()
            })
        });
        if !ok {
            return Err(SolveError::NotPositiveDefinite);
        }
        Ok(factor)
    }

    /// Supernode `s`: its first column, its width and the rows below its diagonal block.
    fn supernode(&self, s: usize) -> (usize, usize, &[usize]) {
        let begin = self.symbolic.supernode_begin()[s];
        let end = self.symbolic.supernode_end()[s];
        let pattern = self.symbolic.supernode(s).pattern();
        (begin, end - begin, pattern)
    }

    /// The supernode of each column.
    fn node_of_columns(&self) -> Vec<usize> {
        let mut node_of = vec![0usize; self.n];
        for s in 0..self.symbolic.n_supernodes() {
            let (begin, w, _) = self.supernode(s);
            node_of[begin..begin + w].fill(s);
        }
        node_of
    }

    /// Supernode `s`'s columns of L, dense: its diagonal block, then its pattern's rows.
    fn node_values(&self, s: usize) -> DMatrixView<'_, f64> {
        let (_, w, pattern) = self.supernode(s);
        let cp = self.symbolic.col_ptr_for_val();
        DMatrixView::from_slice(&self.values[cp[s]..cp[s + 1]], w + pattern.len(), w)
    }

    /// Non-zeros of L (stored: a supernode's diagonal block is held whole).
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
                supernodal::SupernodalLltRef::<'_, usize, f64>::new(&self.symbolic, &self.values);
            let mut mem = MemBuffer::new(self.symbolic.solve_in_place_scratch::<f64>(k, Par::Seq));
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
    /// one supernode at a time, in L's layout. The columns S of a supernode share the rows R
    /// below it, so with Z L = L⁻ᵀ (upper triangular) read on S's columns:
    /// Z_RS = −Z_RR L_RS L_SS⁻¹ and Z_SS = L_SS⁻ᵀ (I + L_RSᵀ Z_RR L_RS) L_SS⁻¹, with Z_RR
    /// gathered from the supernodes after S and the rest dense products (faer's). The pattern is
    /// closed (every pair of R lies on it), so R splits into runs, one per later supernode K:
    /// the rows of R in K's columns, whose Z columns in K hold every row of R at or below them
    /// (K's diagonal block, then K's pattern, which contains the rows of R beyond K). Each run
    /// is gathered through one list of positions in K's columns (a merge of R's rows with K's
    /// pattern), not by a lookup per entry of K's columns. Z_SS is stored whole. In place: Z
    /// overwrites L supernode by supernode (S's own L is read last by S itself), so the factor
    /// holds Z afterwards and can no longer solve. Returns the entries of Z the gathers read:
    /// Σ m (m + 1) / 2 over the supernodes (m = |R|), each entry of Z_RR's lower triangle once.
    fn selected_inverse(&mut self) -> usize {
        let ns = self.symbolic.n_supernodes();
        let node_of = self.node_of_columns();
        let cp = self.symbolic.col_ptr_for_val();
        let mut zrr: Vec<f64> = Vec::new();
        let mut zrs: Vec<f64> = Vec::new();
        let mut y: Vec<f64> = Vec::new();
        let mut middle: Vec<f64> = Vec::new();
        let mut at: Vec<usize> = Vec::new();
        let mut read = 0usize;
        for s in (0..ns).rev() {
            let (_, w, below) = self.supernode(s);
            let m = below.len();
            let rows = w + m;
            // Z_RR, column-major m × m, every entry written.
            zrr.resize(m * m, 0.0);
            let mut a = 0;
            while a < m {
                let kn = node_of[below[a]];
                let (kb, kw, kpat) = self.supernode(kn);
                let krows = kw + kpat.len();
                let a1 = a + below[a..].partition_point(|&r| r < kb + kw);
                at.clear();
                at.extend(below[a..a1].iter().map(|&r| r - kb));
                let mut q = 0;
                for &r in &below[a1..] {
                    while q < kpat.len() && kpat[q] < r {
                        q += 1;
                    }
                    // Closed pattern: r is in K's pattern (usize::MAX would read as zero).
                    at.push(if q < kpat.len() && kpat[q] == r {
                        kw + q
                    } else {
                        usize::MAX
                    });
                }
                let zk = &self.values[cp[kn]..cp[kn + 1]];
                for c in a..a1 {
                    let col = &zk[(below[c] - kb) * krows..(below[c] - kb + 1) * krows];
                    for (t, &p) in (c..m).zip(&at[c - a..]) {
                        read += 1;
                        let v = if p == usize::MAX { 0.0 } else { col[p] };
                        zrr[c * m + t] = v;
                        zrr[t * m + c] = v;
                    }
                }
                a = a1;
            }
            let ls = &self.values[cp[s]..cp[s + 1]];
            let lrs = MatRef::from_column_major_slice_with_stride(&ls[w..], m, w, rows);
            // Y = Z_RR L_RS (m × w).
            y.resize(m * w, 0.0);
            if m > 0 {
                faer::linalg::matmul::matmul(
                    MatMut::from_column_major_slice_mut(&mut y, m, w),
                    faer::Accum::Replace,
                    MatRef::from_column_major_slice(&zrr, m, m),
                    lrs,
                    1.0,
                    Par::Seq,
                );
            }
            let yref = MatRef::from_column_major_slice(&y, m, w);
            // I + Yᵀ L_RS (w × w).
            middle.clear();
            middle.resize(w * w, 0.0);
            for t in 0..w {
                middle[t * w + t] = 1.0;
            }
            if m > 0 {
                faer::linalg::matmul::matmul(
                    MatMut::from_column_major_slice_mut(&mut middle, w, w),
                    faer::Accum::Add,
                    yref.transpose(),
                    lrs,
                    1.0,
                    Par::Seq,
                );
            }
            // Z_SR = −L_SS⁻ᵀ Yᵀ (Z_RS = −Y L_SS⁻¹), and Z_SS = L_SS⁻ᵀ (I + Yᵀ L_RS) L_SS⁻¹, by
            // faer's blocked triangular solves with L_SSᵀ (only its upper triangle is read, so
            // the diagonal block's upper part is never used). They cannot fail: `new` checked
            // every pivot positive and finite.
            let upper = ls_upper(ls, w, m);
            zrs.clear();
            zrs.extend(y.iter().map(|v| -v));
            if m > 0 && w > 0 {
                // Z_SR = (Z_RS)ᵀ = −L_SS⁻ᵀ Yᵀ, solved on Z_RS's transpose.
                let mut x = MatMut::from_column_major_slice_mut(&mut zrs, m, w);
                faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                    upper,
                    x.as_mut().transpose_mut(),
                    Par::Seq,
                );
            }
            if w > 0 {
                let mut mid = MatMut::from_column_major_slice_mut(&mut middle, w, w);
                faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                    upper,
                    mid.as_mut(),
                    Par::Seq,
                );
                faer::linalg::triangular_solve::solve_upper_triangular_in_place(
                    upper,
                    mid.transpose_mut(),
                    Par::Seq,
                );
            }
            let out = &mut self.values[cp[s]..cp[s + 1]];
            for t in 0..w {
                for u in 0..w {
                    // Z_SS = (the buffer)ᵀ: Z_SS[(u, t)] = middle[u * w + t].
                    out[t * rows + u] = 0.5 * (middle[u * w + t] + middle[t * w + u]);
                }
                out[t * rows + w..(t + 1) * rows].copy_from_slice(&zrs[t * m..(t + 1) * m]);
            }
        }
        read
    }

    /// Every block's marginal covariance (the diagonal blocks of Ω⁻¹), from the selected
    /// inverse, which overwrites the factor: solve with it first.
    pub fn block_marginals(mut self) -> Vec<DMatrix<f64>> {
        self.selected_inverse();
        let z = &self.values;
        let cp = self.symbolic.col_ptr_for_val();
        let node_of = self.node_of_columns();
        (0..self.dims.len())
            .map(|b| {
                let (o, d) = (self.offset[b], self.dims[b]);
                let mut m = DMatrix::zeros(d, d);
                for c in 0..d {
                    // Z_rc for r ≥ c: column c's supernode holds it in its diagonal block or
                    // its pattern.
                    let kn = node_of[o + c];
                    let (kb, kw, kpat) = self.supernode(kn);
                    let krows = kw + kpat.len();
                    let col = &z[cp[kn] + (o + c - kb) * krows..cp[kn] + (o + c - kb + 1) * krows];
                    for r in c..d {
                        let row = o + r;
                        let v = if row < kb + kw {
                            col[row - kb]
                        } else {
                            kpat.binary_search(&row).map_or(0.0, |q| col[kw + q])
                        };
                        m[(r, c)] = v;
                        m[(c, r)] = v;
                    }
                }
                m
            })
            .collect()
    }
}

/// L_SSᵀ of a supernode whose values (column-major, `w` columns of `w + m` rows) are
/// `values`: an upper-triangular view (the stored diagonal block's lower triangle, transposed).
fn ls_upper(values: &[f64], w: usize, m: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice_with_stride(values, w, w, w + m).transpose()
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

    /// The selected inverse holds Ω⁻¹'s entries on the whole pattern of L (not only the
    /// diagonal blocks the marginals read), on a SEIF-shaped Ω and on one whose blocks are
    /// fully linked (one wide supernode).
    #[test]
    fn the_selected_inverse_is_the_inverse_on_the_pattern() {
        let mut dense_linked = BlockInfo::default();
        for d in [15, 6, 6, 6, 6] {
            dense_linked.push(DMatrix::identity(d, d) * 4.0);
        }
        for i in 0..5 {
            for j in i + 1..5 {
                let l = DMatrix::from_fn(dense_linked.dim(i), dense_linked.dim(j), |r, c| {
                    0.01 * ((r * 3 + c * 5 + i + j) % 7) as f64
                });
                dense_linked.add(i, j, &l);
            }
        }
        for info in [seif_shaped(60, 10, 4), seif_shaped(30, 0, 8), dense_linked] {
            let all: Vec<usize> = (0..info.len()).collect();
            let inverse = info.dense(&all).cholesky().expect("SPD").inverse();
            let factor = SparseFactor::new(&info).expect("SPD");
            // Permuted scalar index → original scalar index.
            let o = info.offsets(&all);
            let mut original = vec![0usize; factor.n];
            for b in 0..info.len() {
                for i in 0..info.dim(b) {
                    original[factor.offset[b] + i] = o[b] + i;
                }
            }
            let mut factor = factor;
            // The gathers read each entry of every Z_RR's lower triangle once, no more (a
            // scan of R's columns in their supernodes would read every row below them).
            let needed: usize = (0..factor.symbolic.n_supernodes())
                .map(|s| {
                    let m = factor.supernode(s).2.len();
                    m * (m + 1) / 2
                })
                .sum();
            assert_eq!(factor.selected_inverse(), needed);
            let z = &factor.values;
            let cp = factor.symbolic.col_ptr_for_val();
            let (mut worst, mut count) = (0.0f64, 0usize);
            for s in 0..factor.symbolic.n_supernodes() {
                let (begin, w, pattern) = factor.supernode(s);
                let rows: Vec<usize> = (begin..begin + w).chain(pattern.iter().copied()).collect();
                for t in 0..w {
                    for (u, &r) in rows.iter().enumerate() {
                        let want = inverse[(original[r], original[begin + t])];
                        let got = z[cp[s] + t * rows.len() + u];
                        worst = worst.max((got - want).abs());
                        count += 1;
                    }
                }
            }
            let scale = inverse.amax();
            assert!(
                count > 0 && worst <= 1e-10 * scale,
                "{worst:e} of {scale:e}"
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
