//! Optimal assignment (the Hungarian algorithm) and the OSPA distance between point sets.

use nalgebra::{DMatrix, Vector3};
use nekton_geom::UnionFind;

/// The assignment of rows to distinct columns of `cost` (rows ≤ columns) with the smallest total
/// cost: `result[i]` is the column of row `i`. Kuhn–Munkres with row potentials (Jonker–Volgenant
/// style shortest augmenting paths), O(rows² · columns). A matrix with more rows than columns
/// is solved on its transpose, so every column gets a row and some rows get `None`.
///
/// Costs must be finite (callers clamp, e.g. OSPA's cut-off `c`).
pub fn hungarian(cost: &DMatrix<f64>) -> Vec<Option<usize>> {
    let (rows, cols) = cost.shape();
    if rows == 0 {
        return Vec::new();
    }
    if rows > cols {
        let by_column = hungarian(&cost.transpose());
        let mut out = vec![None; rows];
        for (col, row) in by_column.into_iter().enumerate() {
            if let Some(row) = row {
                out[row] = Some(col);
            }
        }
        return out;
    }
    // 1-based indices with a virtual column 0, as in the classic formulation.
    let (n, m) = (rows, cols);
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut row_of_col = vec![0usize; m + 1];
    let mut way = vec![0usize; m + 1];
    for i in 1..=n {
        row_of_col[0] = i;
        let mut j0 = 0;
        let mut min_to = vec![f64::INFINITY; m + 1];
        let mut used = vec![false; m + 1];
        loop {
            used[j0] = true;
            let i0 = row_of_col[j0];
            let mut delta = f64::INFINITY;
            let mut j1 = 0;
            for j in 1..=m {
                if used[j] {
                    continue;
                }
                let reduced = cost[(i0 - 1, j - 1)] - u[i0] - v[j];
                if reduced < min_to[j] {
                    min_to[j] = reduced;
                    way[j] = j0;
                }
                if min_to[j] < delta {
                    delta = min_to[j];
                    j1 = j;
                }
            }
            for j in 0..=m {
                if used[j] {
                    u[row_of_col[j]] += delta;
                    v[j] -= delta;
                } else {
                    min_to[j] -= delta;
                }
            }
            j0 = j1;
            if row_of_col[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            row_of_col[j0] = row_of_col[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![None; n];
    for j in 1..=m {
        if row_of_col[j] != 0 {
            out[row_of_col[j] - 1] = Some(j - 1);
        }
    }
    out
}

/// Total cost of an assignment from [`hungarian`].
pub fn assignment_cost(cost: &DMatrix<f64>, assignment: &[Option<usize>]) -> f64 {
    assignment
        .iter()
        .enumerate()
        .filter_map(|(i, j)| j.map(|j| cost[(i, j)]))
        .sum()
}

/// OSPA distance (Schuhmacher, Vo & Vo 2008) between two finite point sets with cut-off `c`
/// (metres) and order `p`: with `m = min(|X|, |Y|)`, `n = max(|X|, |Y|)` and
/// `d_c(x, y) = min(c, |x − y|)`,
/// `OSPA = ( (min over assignments of Σ d_c^p + c^p (n − m)) / n )^(1/p)`,
/// 0 for two empty sets. The first term is the localisation part, the second the cardinality
/// part (each unmatched point costs `c`).
pub fn ospa(estimated: &[Vector3<f64>], truth: &[Vector3<f64>], c: f64, p: f64) -> Ospa {
    let n = estimated.len().max(truth.len());
    let m = estimated.len().min(truth.len());
    if n == 0 {
        return Ospa {
            distance: 0.0,
            localisation: 0.0,
            cardinality: 0.0,
        };
    }
    let matched = matched_cost(estimated, truth, c, p);
    let unmatched = c.powf(p) * (n - m) as f64;
    let nf = n as f64;
    Ospa {
        distance: ((matched + unmatched) / nf).powf(1.0 / p),
        localisation: (matched / nf).powf(1.0 / p),
        cardinality: (unmatched / nf).powf(1.0 / p),
    }
}

/// The optimal assignment cost of OSPA's first term, `min Σ d_c^p` over the `m` pairs, solved
/// per connected component of the pairs closer than `c` (found through a grid of `c`-sized
/// cells). That is exact: a pair across components costs `c^p`, the most any pair costs, so
/// each component makes as many pairs as it can (min of its two sides) at its own optimum, and
/// the rest of the `m` pairs cost `c^p` each. The Hungarian algorithm on the whole matrix is
/// O(n³): on a team map of 7 565 landmarks it ran for over 15 minutes; the components of a
/// map are a few points each.
fn matched_cost(estimated: &[Vector3<f64>], truth: &[Vector3<f64>], c: f64, p: f64) -> f64 {
    use std::collections::BTreeMap;
    let (ne, nt) = (estimated.len(), truth.len());
    let m = ne.min(nt);
    // Components over estimated (0..ne) and true (ne..ne + nt) points.
    let mut classes = UnionFind::<usize>::default();
    let cell = |q: &Vector3<f64>| -> (i64, i64, i64) {
        // A grid cell, not a value: a coordinate beyond ±2^63 cells saturates into the edge
        // cell, where the distance test still decides.
        #[allow(clippy::cast_possible_truncation)]
        let f = |x: f64| (x / c).floor() as i64;
        (f(q.x), f(q.y), f(q.z))
    };
    let mut grid: BTreeMap<(i64, i64, i64), Vec<usize>> = BTreeMap::new();
    for (j, q) in truth.iter().enumerate() {
        grid.entry(cell(q)).or_default().push(j);
    }
    for (i, q) in estimated.iter().enumerate() {
        let (x, y, z) = cell(q);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    for &j in grid.get(&(x + dx, y + dy, z + dz)).into_iter().flatten() {
                        if (q - truth[j]).norm() < c {
                            classes.union(i, ne + j);
                        }
                    }
                }
            }
        }
    }
    let mut components: BTreeMap<usize, (Vec<usize>, Vec<usize>)> = BTreeMap::new();
    for i in 0..ne + nt {
        let root = classes.find(i);
        let entry = components.entry(root).or_default();
        if i < ne {
            entry.0.push(i);
        } else {
            entry.1.push(i - ne);
        }
    }
    let (mut total, mut pairs) = (0.0, 0);
    for (rows, cols) in components.values() {
        if rows.is_empty() || cols.is_empty() {
            continue;
        }
        let cost = DMatrix::from_fn(rows.len(), cols.len(), |a, b| {
            (estimated[rows[a]] - truth[cols[b]]).norm().min(c).powf(p)
        });
        total += assignment_cost(&cost, &hungarian(&cost));
        pairs += rows.len().min(cols.len());
    }
    total + c.powf(p) * (m - pairs) as f64
}

/// The OSPA distance and its two parts, each `(part / n)^(1/p)` (so they do not add up; their
/// p-th powers do).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ospa {
    /// The OSPA distance, metres.
    pub distance: f64,
    /// Localisation part, metres.
    pub localisation: f64,
    /// Cardinality part, metres.
    pub cardinality: f64,
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// The cheapest assignment by trying every injective map of rows to columns.
    fn brute_force(cost: &DMatrix<f64>) -> f64 {
        fn go(cost: &DMatrix<f64>, row: usize, used: &mut Vec<bool>) -> f64 {
            if row == cost.nrows() {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..cost.ncols() {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[(row, j)] + go(cost, row + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        if cost.nrows() > cost.ncols() {
            return brute_force(&cost.transpose());
        }
        go(cost, 0, &mut vec![false; cost.ncols()])
    }

    #[test]
    fn hungarian_equals_brute_force_on_random_small_matrices() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for trial in 0..300 {
            let rows = rng.random_range(1..=6);
            let cols = rng.random_range(1..=6);
            // Integer costs on some trials make ties (several optima) likely.
            let integer = trial % 2 == 0;
            let cost = DMatrix::from_fn(rows, cols, |_, _| {
                if integer {
                    f64::from(rng.random_range(0..4))
                } else {
                    rng.random_range(0.0..10.0)
                }
            });
            let assignment = hungarian(&cost);
            assert_eq!(assignment.len(), rows);
            let mut cols_used: Vec<usize> = assignment.iter().flatten().copied().collect();
            assert_eq!(
                cols_used.len(),
                rows.min(cols),
                "every row or column matched"
            );
            cols_used.sort_unstable();
            cols_used.dedup();
            assert_eq!(cols_used.len(), rows.min(cols), "columns distinct");
            let got = assignment_cost(&cost, &assignment);
            let best = brute_force(&cost);
            assert!((got - best).abs() < 1e-9, "{cost}: {got} vs {best}");
        }
    }

    /// The per-component assignment equals the Hungarian algorithm on the whole matrix, on
    /// random sets from sparse (small components) to dense (one big component), with unequal
    /// sizes either way.
    #[test]
    fn component_assignment_equals_the_whole_matrix() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x05BA);
        for trial in 0..120 {
            let side = [2.0, 6.0, 20.0][trial % 3];
            let (ne, nt) = (rng.random_range(0..40), rng.random_range(0..40));
            let mut point = || {
                Vector3::new(
                    rng.random_range(0.0..side),
                    rng.random_range(0.0..side),
                    rng.random_range(0.0..0.5),
                )
            };
            let est: Vec<Vector3<f64>> = (0..ne).map(|_| point()).collect();
            let tru: Vec<Vector3<f64>> = (0..nt).map(|_| point()).collect();
            let (c, p) = (1.0, 2.0);
            let cost = DMatrix::from_fn(ne, nt, |i, j| (est[i] - tru[j]).norm().min(c).powf(p));
            let whole = assignment_cost(&cost, &hungarian(&cost));
            let split = matched_cost(&est, &tru, c, p);
            assert!(
                (whole - split).abs() < 1e-9,
                "trial {trial}: {whole} vs {split}"
            );
        }
    }

    #[test]
    fn hungarian_known_case() {
        let cost = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 3.0, 2.0, 0.0, 5.0, 3.0, 2.0, 2.0]);
        assert_eq!(hungarian(&cost), vec![Some(1), Some(0), Some(2)]);
        assert!(hungarian(&DMatrix::zeros(0, 3)).is_empty());
    }

    fn v(x: f64, y: f64) -> Vector3<f64> {
        Vector3::new(x, y, 0.0)
    }

    #[test]
    fn ospa_of_known_sets() {
        // Identical sets (in another order): 0.
        let a = [v(0.0, 0.0), v(5.0, 0.0), v(0.0, 5.0)];
        let b = [a[2], a[0], a[1]];
        assert!(ospa(&a, &b, 1.0, 2.0).distance < 1e-12);
        // Each point moved by 0.3 m: OSPA is 0.3 (all within the cut-off).
        let moved: Vec<_> = a.iter().map(|p| p + v(0.3, 0.0)).collect();
        assert!((ospa(&moved, &a, 1.0, 2.0).distance - 0.3).abs() < 1e-12);
        // A point 2 m off is cut off at c = 1: sqrt((0 + 0 + 1) / 3).
        let far = [a[0], a[1], a[2] + v(2.0, 0.0)];
        assert!((ospa(&far, &a, 1.0, 2.0).distance - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn ospa_cardinality_mismatch_costs_c_per_missing_point() {
        let truth = [v(0.0, 0.0), v(5.0, 0.0), v(0.0, 5.0), v(5.0, 5.0)];
        // Two found exactly, two missed: sqrt((0 + 0 + 2 c²) / 4) = c / sqrt(2).
        let found = [truth[1], truth[3]];
        let o = ospa(&found, &truth, 1.0, 2.0);
        assert!((o.distance - 0.5f64.sqrt()).abs() < 1e-12, "{o:?}");
        assert!(o.localisation < 1e-12);
        assert!((o.cardinality - o.distance).abs() < 1e-12);
        // Symmetric in its arguments.
        assert!((ospa(&truth, &found, 1.0, 2.0).distance - o.distance).abs() < 1e-12);
        // One empty set: c; both empty: 0.
        assert_eq!(ospa(&[], &truth, 1.0, 2.0).distance, 1.0);
        assert_eq!(ospa(&[], &[], 1.0, 2.0).distance, 0.0);
        // One found 0.5 m off, three missed, c = 2: sqrt((0.25 + 3·4) / 4).
        let o = ospa(&[truth[0] + v(0.0, 0.5)], &truth, 2.0, 2.0);
        assert!((o.distance - (12.25f64 / 4.0).sqrt()).abs() < 1e-12);
    }
}
