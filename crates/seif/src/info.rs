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
        for (a, &i) in blocks.iter().enumerate() {
            m.view_mut((o[a], o[a]), (self.dims[i], self.dims[i]))
                .copy_from(&self.diag[i]);
            for (b, &j) in blocks.iter().enumerate() {
                if let Some(l) = self.off[i].get(&j) {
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
            self.diag[i] = (d + d.transpose()) * 0.5;
            for (b, &j) in blocks.iter().enumerate() {
                if a == b {
                    continue;
                }
                let l = m.view((o[a], o[b]), (di, self.dims[j])).clone_owned();
                if l.iter().all(|v| *v == 0.0) {
                    self.off[i].remove(&j);
                } else {
                    self.off[i].insert(j, l);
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
}
