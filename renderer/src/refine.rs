//! Refinement of a coarse seabed mesh: the seabed is lit per vertex (`vs_seabed` in
//! `scene.wgsl`: lamp cone, 1/d², attenuation and backscatter are smooth in position), which is
//! exact to about 0.2% when no edge is longer than [`MAX_EDGE_M`] seen from 2 m; a mesh with
//! longer edges is split, every triangle into four at its edge midpoints, the same number of
//! times everywhere (so neighbours share their midpoints and no crack opens).

use std::collections::BTreeMap;

use nalgebra::Vector3;

/// Longest seabed edge drawn, metres (the simulator's render mesh is 0.1 m, 0.14 m diagonals).
pub(crate) const MAX_EDGE_M: f64 = 0.25;

/// A triangle mesh with a normal per vertex.
pub(crate) type Mesh = (Vec<Vector3<f64>>, Vec<Vector3<f64>>, Vec<[u32; 3]>);

/// Vertex positions and (unnormalised) normals, and triangles, split until every edge is at
/// most [`MAX_EDGE_M`]; midpoints take the mean of their ends' positions and normals.
pub(crate) fn refine(
    mut positions: Vec<Vector3<f64>>,
    mut normals: Vec<Vector3<f64>>,
    mut triangles: Vec<[u32; 3]>,
) -> Mesh {
    let longest = triangles
        .iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .map(|(a, b)| (positions[a as usize] - positions[b as usize]).norm())
        .fold(0.0f64, f64::max);
    let mut levels = 0;
    let mut edge = longest;
    while edge > MAX_EDGE_M && levels < 8 {
        edge /= 2.0;
        levels += 1;
    }
    for _ in 0..levels {
        let mut midpoints: BTreeMap<(u32, u32), u32> = BTreeMap::new();
        let mut mid = |a: u32, b: u32| {
            let key = (a.min(b), a.max(b));
            *midpoints.entry(key).or_insert_with(|| {
                let (p, q) = (key.0 as usize, key.1 as usize);
                positions.push((positions[p] + positions[q]) / 2.0);
                normals.push((normals[p] + normals[q]) / 2.0);
                crate::cast::index_u32(positions.len() - 1)
            })
        };
        triangles = triangles
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
                [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
            })
            .collect();
    }
    (positions, normals, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fine_meshes_pass_through_and_coarse_ones_split_evenly_without_cracks() {
        let p = |x: f64, y: f64| Vector3::new(x, y, -5.0 + 0.1 * x);
        let up = Vector3::z();
        let fine = refine(
            vec![p(0.0, 0.0), p(0.15, 0.0), p(0.0, 0.15)],
            vec![up; 3],
            vec![[0, 1, 2]],
        );
        assert_eq!((fine.0.len(), fine.2.len()), (3, 1));
        // Two 2 m triangles sharing an edge: 2.83 m diagonal → 4 levels (0.18 m).
        let square = vec![p(0.0, 0.0), p(2.0, 0.0), p(2.0, 2.0), p(0.0, 2.0)];
        let (positions, normals, triangles) =
            refine(square, vec![up; 4], vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(triangles.len(), 2 * 4usize.pow(4));
        // A shared, evenly split edge: (16 + 1)² grid points.
        assert_eq!(positions.len(), 17 * 17);
        assert_eq!(normals.len(), positions.len());
        for t in &triangles {
            for k in 0..3 {
                let e = positions[t[k] as usize] - positions[t[(k + 1) % 3] as usize];
                assert!(e.norm() <= MAX_EDGE_M);
            }
        }
        // Every point stays on the original plane.
        assert!(
            positions
                .iter()
                .all(|q| (q.z - (-5.0 + 0.1 * q.x)).abs() < 1e-12)
        );
    }
}
