//! A symmetric block-sparse information matrix Ω with its information vector ξ, keyed by
//! block index (block 0: the robot; then one block per landmark). Only non-zero links are
//! stored, in ordered maps, so every traversal is deterministic.

use std::cell::Cell;
use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

/// Ω and ξ in blocks.
#[derive(Debug, Clone, Default)]
pub struct BlockInfo {
    dims: Vec<usize>,
    diag: Vec<DMatrix<f64>>,
    off: Vec<BTreeMap<usize, DMatrix<f64>>>,
    /// ξ, one vector per block.
    pub xi: Vec<DVector<f64>>,
    /// Blocks read or written by the sub-matrix operations since the matrix was made: the
    /// cost counter the scale tests pin without a clock ([`BlockInfo::blocks_touched`]).
    touched: Cell<u64>,
}

impl BlockInfo {
    /// Adds a block of dimension `dim` with diagonal information `diag`; returns its index.
    pub fn push(&mut self, diag: DMatrix<f64>) -> usize {
        self.dims.push(diag.nrows());
        self.xi.push(DVector::zeros(diag.nrows()));
        self.diag.push(diag);
        self.off.push(BTreeMap::new());
        self.dims.len() - 1
    }

    /// Blocks read or written so far by [`BlockInfo::dense`], [`BlockInfo::set_dense`],
    /// [`BlockInfo::dense_xi`], [`BlockInfo::set_dense_xi`], [`BlockInfo::mul`] (every block)
    /// and the exact solves (every block, [`crate::solve::SparseFactor`]).
    pub fn blocks_touched(&self) -> u64 {
        self.touched.get()
    }

    /// Counts `n` blocks read or written.
    pub fn touch(&self, n: usize) {
        self.touched.set(self.touched.get() + n as u64);
    }

    /// Number of blocks.
    pub fn len(&self) -> usize {
        self.dims.len()
    }

    /// Whether there are no blocks.
    pub fn is_empty(&self) -> bool {
        self.dims.is_empty()
    }

    /// Dimension of block `i`.
    pub fn dim(&self, i: usize) -> usize {
        self.dims[i]
    }

    /// Total dimension.
    pub fn total_dim(&self) -> usize {
        self.dims.iter().sum()
    }

    /// Ω_ii.
    pub fn diag(&self, i: usize) -> &DMatrix<f64> {
        &self.diag[i]
    }

    /// The blocks linked to `i` (excluding `i`).
    pub fn neighbours(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        self.off[i].keys().copied()
    }

    /// The links of `i`: each block linked to it (excluding `i`, ascending) with Ω_ij.
    pub fn links(&self, i: usize) -> impl Iterator<Item = (usize, &DMatrix<f64>)> + '_ {
        self.off[i].iter().map(|(&j, m)| (j, m))
    }

    /// Ω_ij for i ≠ j, if linked.
    pub fn link(&self, i: usize, j: usize) -> Option<&DMatrix<f64>> {
        self.off[i].get(&j)
    }

    /// Ω_ij += m (and Ω_ji += mᵀ).
    pub fn add(&mut self, i: usize, j: usize, m: &DMatrix<f64>) {
        if i == j {
            self.diag[i] += m;
            return;
        }
        let (di, dj) = (self.dims[i], self.dims[j]);
        *self.off[i]
            .entry(j)
            .or_insert_with(|| DMatrix::zeros(di, dj)) += m;
        *self.off[j]
            .entry(i)
            .or_insert_with(|| DMatrix::zeros(dj, di)) += m.transpose();
    }

    /// What an exact solve of Ω_SS δ_S = ξ_S over the blocks S (`inside`, sorted) leaves when δ
    /// is applied: ξ_S = 0, and ξ_j −= Ω_jb δ_b for each b in S and each block j outside S
    /// linked to it. (Subtracting Ω_SS δ_S from ξ_S block by block would only leave the
    /// solve's rounding there, at the cost of a product for every link inside S.) `deltas`
    /// are (block, δ) for the blocks of S.
    pub fn apply_solution(&mut self, deltas: &[(usize, DVector<f64>)], inside: &[usize]) {
        for (b, d) in deltas {
            self.xi[*b].fill(0.0);
            for &j in self.off[*b].keys() {
                if inside.binary_search(&j).is_ok() {
                    continue;
                }
                if let Some(l) = self.off[j].get(b) {
                    subtract_product(&mut self.xi[j], l, d);
                }
            }
        }
    }

    /// Removes the link between i and j.
    pub fn unlink(&mut self, i: usize, j: usize) {
        self.off[i].remove(&j);
        self.off[j].remove(&i);
    }

    /// Offsets of `blocks` in a dense matrix over them.
    pub fn offsets(&self, blocks: &[usize]) -> Vec<usize> {
        let mut o = Vec::with_capacity(blocks.len() + 1);
        let mut acc = 0;
        for &b in blocks {
            o.push(acc);
            acc += self.dims[b];
        }
        o.push(acc);
        o
    }

    /// The dense sub-matrix Ω over `blocks`.
    pub fn dense(&self, blocks: &[usize]) -> DMatrix<f64> {
        self.touch(blocks.len());
        let o = self.offsets(blocks);
        let n = o[blocks.len()];
        let mut m = DMatrix::zeros(n, n);
        // The blocks by index with their positions: each block's links among them are found
        // by one merge of two sorted lists (its links are kept by index), not by a lookup per
        // pair of blocks.
        let mut sorted: Vec<(usize, usize)> = blocks.iter().copied().zip(0..).collect();
        sorted.sort_unstable();
        for (a, &i) in blocks.iter().enumerate() {
            m.view_mut((o[a], o[a]), (self.dims[i], self.dims[i]))
                .copy_from(&self.diag[i]);
            let mut links = self.off[i].iter().peekable();
            for &(j, b) in &sorted {
                while links.next_if(|&(&k, _)| k < j).is_some() {}
                if let Some(&(&k, l)) = links.peek()
                    && k == j
                {
                    m.view_mut((o[a], o[b]), (self.dims[i], self.dims[j]))
                        .copy_from(l);
                }
            }
        }
        m
    }

    /// Writes a dense matrix over `blocks` back, replacing those blocks and the links among
    /// them (links that are exactly zero are dropped).
    pub fn set_dense(&mut self, blocks: &[usize], m: &DMatrix<f64>) {
        self.touch(blocks.len());
        let o = self.offsets(blocks);
        for (a, &i) in blocks.iter().enumerate() {
            let di = self.dims[i];
            let d = m.view((o[a], o[a]), (di, di));
            // (d + dᵀ) / 2 into the block's own storage, as nalgebra forms it elementwise.
            let diag = &mut self.diag[i];
            for c in 0..di {
                for r in 0..di {
                    diag[(r, c)] = (d[(r, c)] + d[(c, r)]) * 0.5;
                }
            }
            for (b, &j) in blocks.iter().enumerate() {
                if a == b {
                    continue;
                }
                let l = m.view((o[a], o[b]), (di, self.dims[j]));
                if l.iter().all(|v| *v == 0.0) {
                    self.off[i].remove(&j);
                } else if let Some(kept) = self.off[i].get_mut(&j) {
                    // An existing link is overwritten in place (no allocation).
                    kept.copy_from(&l);
                } else {
                    self.off[i].insert(j, l.clone_owned());
                }
            }
        }
    }

    /// The stacked ξ over `blocks`.
    pub fn dense_xi(&self, blocks: &[usize]) -> DVector<f64> {
        self.touch(blocks.len());
        let o = self.offsets(blocks);
        let mut v = DVector::zeros(o[blocks.len()]);
        for (a, &i) in blocks.iter().enumerate() {
            v.rows_mut(o[a], self.dims[i]).copy_from(&self.xi[i]);
        }
        v
    }

    /// Writes a stacked ξ over `blocks` back.
    pub fn set_dense_xi(&mut self, blocks: &[usize], v: &DVector<f64>) {
        self.touch(blocks.len());
        let o = self.offsets(blocks);
        for (a, &i) in blocks.iter().enumerate() {
            self.xi[i] = v.rows(o[a], self.dims[i]).clone_owned();
        }
    }

    /// Y = Ω X for X given per block (each block a matrix with the same column count).
    pub fn mul(&self, x: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
        self.touch(self.len());
        (0..self.len())
            .map(|i| {
                let mut y = &self.diag[i] * &x[i];
                for (j, l) in &self.off[i] {
                    y += l * &x[*j];
                }
                y
            })
            .collect()
    }

    /// Number of stored links (each counted once).
    pub fn link_count(&self) -> usize {
        self.off.iter().map(BTreeMap::len).sum::<usize>() / 2
    }
}

/// The largest block dimension (the robot's 15).
const MAX_BLOCK_DIM: usize = 15;

/// y −= m x, with m x summed column by column as nalgebra's `m * x` sums it (a DMatrix times a
/// vector is a gemv: y = m₀ x₀, then y = mⱼ xⱼ + y for each later column j), so the result is
/// the same to the bit.
fn subtract_product(y: &mut DVector<f64>, m: &DMatrix<f64>, x: &DVector<f64>) {
    let (rows, cols) = m.shape();
    assert!(
        rows <= MAX_BLOCK_DIM && rows == y.len() && cols == x.len(),
        "block product {rows}x{cols} with vectors of {} and {}",
        y.len(),
        x.len()
    );
    if cols == 0 {
        return;
    }
    let s = m.as_slice();
    let mut acc = [0.0; MAX_BLOCK_DIM];
    for (a, v) in acc.iter_mut().zip(&s[..rows]) {
        *a = v * x[0];
    }
    for (j, col) in s.chunks_exact(rows).enumerate().skip(1) {
        let xj = x[j];
        for (a, v) in acc.iter_mut().zip(col) {
            *a += v * xj;
        }
    }
    for (yi, a) in y.iter_mut().zip(&acc[..rows]) {
        *yi -= a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_round_trip_and_symmetry() {
        let mut b = BlockInfo::default();
        let r = b.push(DMatrix::identity(3, 3) * 2.0);
        let l = b.push(DMatrix::identity(2, 2));
        b.add(
            r,
            l,
            &DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        );
        let d = b.dense(&[r, l]);
        assert_eq!(d, d.transpose());
        assert_eq!(d[(0, 4)], 2.0);
        let mut c = b.clone();
        c.set_dense(&[r, l], &d);
        assert_eq!(c.dense(&[r, l]), d);
        assert_eq!(c.dense(&[l, r]), b.dense(&[l, r]));
        let y = b.mul(&[
            DMatrix::from_element(3, 1, 1.0),
            DMatrix::from_element(2, 1, 1.0),
        ]);
        let dense_y = &d * DMatrix::from_element(5, 1, 1.0);
        assert_eq!(y[0], dense_y.rows(0, 3).clone_owned());
        b.unlink(r, l);
        assert_eq!(b.link_count(), 0);
    }

    #[test]
    fn a_dense_read_in_any_block_order_holds_every_link_among_the_blocks() {
        let mut b = BlockInfo::default();
        let v = |i: usize, j: usize| ((i * 7 + j * 13) % 17) as f64 / 3.0 - 2.1;
        let blocks: Vec<usize> = (0..8)
            .map(|k| {
                let d = if k == 0 { 15 } else { 6 };
                b.push(DMatrix::from_fn(d, d, |i, j| v(i + k, j) + v(j + k, i)))
            })
            .collect();
        for (i, j) in [
            (0, 3),
            (0, 5),
            (1, 2),
            (2, 7),
            (3, 4),
            (5, 6),
            (6, 7),
            (1, 7),
        ] {
            let (di, dj) = (b.dim(blocks[i]), b.dim(blocks[j]));
            b.add(
                blocks[i],
                blocks[j],
                &DMatrix::from_fn(di, dj, |r, c| v(r + i, c + j)),
            );
        }
        // Unsorted, with blocks left out and links to them.
        let ask = [7, 0, 3, 2, 6];
        let m = b.dense(&ask);
        let o = b.offsets(&ask);
        for (a, &i) in ask.iter().enumerate() {
            for (c, &j) in ask.iter().enumerate() {
                let want = if a == c {
                    b.diag(i).clone()
                } else {
                    b.link(i, j)
                        .cloned()
                        .unwrap_or_else(|| DMatrix::zeros(b.dim(i), b.dim(j)))
                };
                assert_eq!(m.view((o[a], o[c]), (b.dim(i), b.dim(j))), want, "{i}, {j}");
            }
        }
    }

    #[test]
    fn applying_a_solution_zeroes_its_blocks_and_pushes_nalgebras_products_outside() {
        let mut b = BlockInfo::default();
        let v = |i: usize, j: usize| ((i * 7 + j * 13) % 17) as f64 / 3.0 - 2.1;
        let r = b.push(DMatrix::from_fn(15, 15, |i, j| v(i, j) + v(j, i)));
        let l1 = b.push(DMatrix::from_fn(6, 6, |i, j| v(i + 1, j) + v(j + 1, i)));
        let l2 = b.push(DMatrix::from_fn(6, 6, |i, j| v(i + 2, j) + v(j + 2, i)));
        let l3 = b.push(DMatrix::from_fn(6, 6, |i, j| v(i + 3, j) + v(j + 3, i)));
        b.add(r, l1, &DMatrix::from_fn(15, 6, |i, j| v(i + 3, j) * 0.37));
        b.add(l1, l2, &DMatrix::from_fn(6, 6, |i, j| v(i, j + 5) * 1.9));
        b.add(r, l3, &DMatrix::from_fn(15, 6, |i, j| v(i + 4, j) * 0.21));
        for (k, x) in b.xi.iter_mut().enumerate() {
            x.iter_mut()
                .enumerate()
                .for_each(|(i, e)| *e = v(i, k) * 0.11);
        }
        // S = {robot, l1}: l2 (linked to l1) and l3 (linked to the robot) lie outside.
        let (dr, d1) = (
            DVector::from_fn(15, |i, _| v(i, 2) * 1e-2),
            DVector::from_fn(6, |i, _| v(i, 4) * 1e-3 + 0.1),
        );
        let mut expect = b.xi.clone();
        expect[r].fill(0.0);
        expect[l1].fill(0.0);
        expect[l2] -= b.link(l2, l1).unwrap() * &d1;
        expect[l3] -= b.link(l3, r).unwrap() * &dr;
        b.apply_solution(&[(r, dr), (l1, d1)], &[r, l1]);
        // To the bit: the products are formed as nalgebra forms them.
        assert_eq!(b.xi, expect);
    }
}
