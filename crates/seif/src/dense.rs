//! Dense Cholesky factorisations of the filter's bounded local systems (the relaxation's
//! Ω_SS, the local marginals' Ω_BB): faer's blocked LLᵀ on one thread. These are the SEIF's
//! per-frame solves (100–250 dimensions), where nalgebra's unblocked factorisation was the
//! largest single cost of a team run (docs/seif.md, "Cost per frame"). One thread because
//! the callers already run one robot per thread, and so that the result does not depend on
//! the thread count. Also the dense EKF's downdate of its covariance on one triangle
//! ([`sub_lower_product`]).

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
    for j in 0..m.ncols() {
        for i in 0..j {
            m[(i, j)] = m[(j, i)];
        }
    }
}

/// The lower triangle of P's top-left n × n block (n: A's and B's rows) ← it − A Bᵀ's, for a
/// product known to be symmetric (A Bᵀ = B Aᵀ in exact arithmetic, as W Wᵀ): one triangular
/// product, half the multiplications of the whole. Nothing else of P is touched (the dense
/// EKF keeps only the lower triangle, and room to grow beyond the block).
pub(crate) fn sub_lower_product(p: &mut DMatrix<f64>, a: MatRef<'_, f64>, b: MatRef<'_, f64>) {
    use faer::linalg::matmul::triangular::{self, BlockStructure};
    let (n, k) = (a.nrows(), a.ncols());
    let ld = p.nrows();
    assert!(
        (b.nrows(), b.ncols()) == (n, k) && ld >= n && p.ncols() >= n,
        "sub_lower_product: P {}x{}, A {n}x{k}, B {}x{}",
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
    fn the_lower_downdate_equals_its_dense_product_and_touches_nothing_else() {
        let w_of = |n: usize, k: usize| {
            DMatrix::from_fn(n, k, |i, j| ((i * 5 + j * 11) % 13) as f64 * 0.05 - 0.3)
        };
        let lower_equal = |got: &DMatrix<f64>, want: &DMatrix<f64>, n: usize| {
            let mut e = 0.0f64;
            for j in 0..n {
                for i in j..n {
                    e = e.max((got[(i, j)] - want[(i, j)]).abs());
                }
            }
            e <= 1e-12 * want.norm()
        };
        for (n, k) in [(1, 1), (5, 8), (40, 1), (97, 24), (130, 33)] {
            let p = spd(n);
            let w = w_of(n, k);
            // A Gram product, and a symmetric A Bᵀ that is not one: A = W G, B = W, G symmetric.
            let a = &w * spd(k);
            for (a, want) in [(&w, &p - &w * w.transpose()), (&a, &p - &a * w.transpose())] {
                // On the top-left block of a larger matrix with its upper triangle marked.
                let mut big = DMatrix::from_element(n + 7, n + 7, 3.5);
                for j in 0..n {
                    for i in j..n {
                        big[(i, j)] = p[(i, j)];
                    }
                }
                sub_lower_product(&mut big, r(a), r(&w));
                assert!(lower_equal(&big, &want, n), "n = {n}, k = {k}");
                for j in 0..n + 7 {
                    for i in 0..n + 7 {
                        if i < j || i >= n || j >= n {
                            assert_eq!(big[(i, j)], 3.5, "({i}, {j}) of n = {n}");
                        }
                    }
                }
            }
        }
        let mut p = spd(4);
        let none = DMatrix::zeros(4, 0);
        sub_lower_product(&mut p, r(&none), r(&none));
        assert_eq!(p, spd(4));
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
