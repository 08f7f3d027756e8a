//! Dense Cholesky factorisations of the filter's bounded local systems (the relaxation's
//! Ω_SS, the local marginals' Ω_BB): faer's blocked LLᵀ on one thread. These are the SEIF's
//! per-frame solves (100–250 dimensions), where nalgebra's unblocked factorisation was the
//! largest single cost of a team run (docs/seif.md, "Cost per frame"). One thread because
//! the callers already run one robot per thread, and so that the result does not depend on
//! the thread count.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};
use nalgebra::DMatrix;

/// The lower Cholesky factor L of a symmetric positive-definite matrix (L Lᵀ = A).
pub(crate) struct Llt {
    /// Column-major n × n; only the lower triangle is meaningful.
    l: DMatrix<f64>,
}

impl Llt {
    /// Factorises `a` (its lower triangle is read). None when it is not positive definite.
    pub(crate) fn new(mut a: DMatrix<f64>) -> Option<Self> {
        let n = a.nrows();
        if n != a.ncols() {
            return None;
        }
        if n == 0 {
            return Some(Self { l: a });
        }
        let mut mem = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ));
        let view = MatMut::from_column_major_slice_mut(a.as_mut_slice(), n, n);
        llt::factor::cholesky_in_place(
            view,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut mem),
            Default::default(),
        )
        .ok()?;
        if !a.as_slice().iter().all(|x| x.is_finite()) {
            return None;
        }
        Some(Self { l: a })
    }

    fn factor(&self) -> MatRef<'_, f64> {
        let n = self.l.nrows();
        MatRef::from_column_major_slice(self.l.as_slice(), n, n)
    }

    /// A⁻¹ B for a matrix (or a column) B with A's rows.
    pub(crate) fn solve<R: nalgebra::Dim, C: nalgebra::Dim, S>(
        &self,
        b: &nalgebra::Matrix<f64, R, C, S>,
    ) -> nalgebra::OMatrix<f64, R, C>
    where
        S: nalgebra::Storage<f64, R, C>,
        nalgebra::DefaultAllocator: nalgebra::allocator::Allocator<R, C>,
    {
        let mut x = b.clone_owned();
        let (n, k) = x.shape();
        if n == 0 || k == 0 {
            return x;
        }
        let rhs = MatMut::from_column_major_slice_mut(x.as_mut_slice(), n, k);
        let mut mem = MemBuffer::new(llt::solve::solve_in_place_scratch::<f64>(n, k, Par::Seq));
        llt::solve::solve_in_place(self.factor(), rhs, Par::Seq, MemStack::new(&mut mem));
        x
    }

    /// A⁻¹, symmetric.
    pub(crate) fn inverse(&self) -> DMatrix<f64> {
        let n = self.l.nrows();
        let mut out = DMatrix::zeros(n, n);
        if n == 0 {
            return out;
        }
        let mut mem = MemBuffer::new(llt::inverse::inverse_scratch::<f64>(n, Par::Seq));
        llt::inverse::inverse(
            MatMut::from_column_major_slice_mut(out.as_mut_slice(), n, n),
            self.factor(),
            Par::Seq,
            MemStack::new(&mut mem),
        );
        // Only the lower triangle is written.
        mirror_lower(&mut out);
        out
    }
}

/// Copies a square matrix's lower triangle onto its upper one (exactly symmetric after).
fn mirror_lower(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    mirror_lower_strided(m.as_mut_slice(), n, n);
}

/// [`mirror_lower`] on the n × n matrix held column-major in `s` with leading dimension `ld`,
/// in square tiles: each tile of the lower triangle is read column by column and written to
/// the upper one column by column, so both stay contiguous (the dense EKF mirrors its whole
/// covariance, where reading a row at a time missed the cache on every entry).
fn mirror_lower_strided(s: &mut [f64], n: usize, ld: usize) {
    const TILE: usize = 32;
    let mut tile = [[0.0f64; TILE]; TILE];
    for j0 in (0..n).step_by(TILE) {
        let jn = TILE.min(n - j0);
        for i0 in (0..=j0).step_by(TILE) {
            let im = TILE.min(n - i0);
            // tile[r][c] = entry (j0 + r, i0 + c) of the lower triangle's tile.
            for c in 0..im {
                let at = (i0 + c) * ld + j0;
                for (row, &v) in tile.iter_mut().zip(&s[at..at + jn]) {
                    row[c] = v;
                }
            }
            for (r, row) in tile.iter().enumerate().take(jn) {
                let j = j0 + r;
                let at = j * ld + i0;
                // Column j's entries strictly above the diagonal: rows i0 ≤ i < j.
                let len = im.min(j.saturating_sub(i0));
                s[at..at + len].copy_from_slice(&row[..len]);
            }
        }
    }
}

/// P ← P − A Bᵀ on P's top-left n × n block (n: A's and B's rows) for a product known to be
/// symmetric (A Bᵀ = B Aᵀ in exact arithmetic, as W Wᵀ): its lower triangle by one triangular
/// product (half the multiplications of the whole), mirrored, so the block is exactly
/// symmetric after. P may be larger than n × n (the EKF keeps room to grow); the rest is not
/// touched.
pub(crate) fn sub_symmetric_product(p: &mut DMatrix<f64>, a: MatRef<'_, f64>, b: MatRef<'_, f64>) {
    use faer::linalg::matmul::triangular::{self, BlockStructure};
    let (n, k) = (a.nrows(), a.ncols());
    let ld = p.nrows();
    assert!(
        (b.nrows(), b.ncols()) == (n, k) && ld >= n && p.ncols() >= n,
        "sub_symmetric_product: P {}x{}, A {n}x{k}, B {}x{}",
        p.nrows(),
        p.ncols(),
        b.nrows(),
        b.ncols()
    );
    if n == 0 || k == 0 {
        return;
    }
    triangular::matmul(
        MatMut::from_column_major_slice_with_stride_mut(p.as_mut_slice(), n, n, ld),
        BlockStructure::TriangularLower,
        faer::Accum::Add,
        a,
        BlockStructure::Rectangular,
        b.transpose(),
        BlockStructure::Rectangular,
        -1.0,
        Par::Seq,
    );
    mirror_lower_strided(p.as_mut_slice(), n, ld);
}

/// S + S M S for symmetric S and M (n × n), exactly symmetric: L = S M by one product, then only the
/// lower triangle of S + L S (the sum is symmetric), mirrored: the second product takes half
/// the multiplications of forming it whole.
pub(crate) fn plus_sandwich(s: &DMatrix<f64>, m: &DMatrix<f64>) -> DMatrix<f64> {
    use faer::linalg::matmul::triangular::{self, BlockStructure};
    let n = s.nrows();
    assert!(
        s.ncols() == n && m.nrows() == n && m.ncols() == n,
        "plus_sandwich: S {}x{}, M {}x{}",
        s.nrows(),
        s.ncols(),
        m.nrows(),
        m.ncols()
    );
    let mut out = s.clone();
    if n == 0 {
        return out;
    }
    let sref = MatRef::from_column_major_slice(s.as_slice(), n, n);
    let mut left = DMatrix::zeros(n, n);
    faer::linalg::matmul::matmul(
        MatMut::from_column_major_slice_mut(left.as_mut_slice(), n, n),
        faer::Accum::Replace,
        sref,
        MatRef::from_column_major_slice(m.as_slice(), n, n),
        1.0,
        Par::Seq,
    );
    triangular::matmul(
        MatMut::from_column_major_slice_mut(out.as_mut_slice(), n, n),
        BlockStructure::TriangularLower,
        faer::Accum::Add,
        MatRef::from_column_major_slice(left.as_slice(), n, n),
        BlockStructure::Rectangular,
        sref,
        BlockStructure::Rectangular,
        1.0,
        Par::Seq,
    );
    mirror_lower(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> DMatrix<f64> {
        let a = DMatrix::from_fn(n, n, |i, j| ((i * 7 + j * 13) % 17) as f64 * 0.1 - 0.8);
        &a * a.transpose() + DMatrix::identity(n, n)
    }

    #[test]
    fn it_equals_nalgebras_cholesky_on_solves_and_inverses() {
        for n in [1, 6, 15, 75, 201] {
            let a = spd(n);
            let b = DMatrix::from_fn(n, 3, |i, j| (i + 2 * j) as f64 - 4.0);
            let ours = Llt::new(a.clone()).expect("spd");
            let theirs = a.clone().cholesky().expect("spd");
            let (x, y) = (ours.solve(&b), theirs.solve(&b));
            assert!((&x - &y).norm() <= 1e-9 * y.norm(), "n = {n}");
            let (p, q) = (ours.inverse(), theirs.inverse());
            assert!((&p - &q).norm() <= 1e-9 * q.norm(), "n = {n}");
            assert_eq!(p, p.transpose());
            let v = nalgebra::DVector::from_fn(n, |i, _| i as f64);
            assert!((ours.solve(&v) - theirs.solve(&v)).norm() <= 1e-9 * v.norm());
        }
    }

    #[test]
    fn the_sandwich_equals_its_dense_products() {
        for n in [1, 7, 40, 131] {
            let s = spd(n);
            let m = DMatrix::from_fn(n, n, |i, j| ((i * 3 + j * 3 + i * j) % 7) as f64 * 0.02);
            let want = &s + &s * &m * &s;
            let got = plus_sandwich(&s, &m);
            assert!((&got - &want).norm() <= 1e-12 * want.norm(), "n = {n}");
            assert_eq!(got, got.transpose());
        }
        assert_eq!(
            plus_sandwich(&DMatrix::zeros(0, 0), &DMatrix::zeros(0, 0)).len(),
            0
        );
    }

    fn r(m: &DMatrix<f64>) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(m.as_slice(), m.nrows(), m.ncols())
    }

    #[test]
    fn the_symmetric_downdate_equals_its_dense_product() {
        let w_of = |n: usize, k: usize, s: usize| {
            DMatrix::from_fn(n, k, |i, j| ((i * 5 + j * 11 + s) % 13) as f64 * 0.05 - 0.3)
        };
        for (n, k) in [(1, 1), (5, 8), (40, 1), (97, 24), (130, 33)] {
            let p = spd(n);
            let w = w_of(n, k, 0);
            let want = &p - &w * w.transpose();
            let mut got = p.clone();
            sub_symmetric_product(&mut got, r(&w), r(&w));
            assert!(
                (&got - &want).norm() <= 1e-12 * want.norm(),
                "n = {n}, k = {k}"
            );
            assert_eq!(got, got.transpose());
            // A symmetric A Bᵀ that is not a Gram product: A = W G, B = W for symmetric G.
            let g = spd(k);
            let a = &w * &g;
            let want = &p - &a * w.transpose();
            let mut got = p.clone();
            sub_symmetric_product(&mut got, r(&a), r(&w));
            assert!(
                (&got - &want).norm() <= 1e-12 * want.norm(),
                "n = {n}, k = {k}"
            );
            assert_eq!(got, got.transpose());
            // On the top-left block of a larger matrix, which keeps the rest.
            let mut big = DMatrix::from_element(n + 7, n + 7, 3.5);
            big.view_mut((0, 0), (n, n)).copy_from(&p);
            sub_symmetric_product(&mut big, r(&w), r(&w));
            let want = &p - &w * w.transpose();
            assert!((big.view((0, 0), (n, n)) - &want).norm() <= 1e-12 * want.norm());
            let rest = (0..n + 7)
                .flat_map(|j| (0..n + 7).map(move |i| (i, j)))
                .filter(|&(i, j)| i >= n || j >= n);
            for (i, j) in rest {
                assert_eq!(big[(i, j)], 3.5, "({i}, {j}) of n = {n}");
            }
        }
        let mut p = spd(4);
        let none = DMatrix::zeros(4, 0);
        sub_symmetric_product(&mut p, r(&none), r(&none));
        assert_eq!(p, spd(4));
    }

    #[test]
    fn the_tiled_mirror_copies_every_lower_entry() {
        for n in [0, 1, 31, 32, 33, 70] {
            let mut m = DMatrix::from_fn(n, n, |i, j| (i * 1000 + j) as f64);
            mirror_lower(&mut m);
            for j in 0..n {
                for i in 0..n {
                    let want = (i.max(j) * 1000 + i.min(j)) as f64;
                    assert_eq!(m[(i, j)], want, "n = {n} ({i}, {j})");
                }
            }
        }
    }

    #[test]
    fn it_refuses_what_is_not_positive_definite() {
        let mut a = spd(10);
        a[(4, 4)] = -50.0;
        assert!(Llt::new(a).is_none());
        let nan = DMatrix::from_element(3, 3, f64::NAN);
        assert!(Llt::new(nan).is_none());
        assert!(Llt::new(DMatrix::zeros(2, 3)).is_none());
    }
}
