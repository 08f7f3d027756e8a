//! Per-frame culling of the seabed mesh: its triangles are grouped into square tiles (by
//! centroid, in row-major tile order), and each frame draws only the tiles whose bounding box
//! meets the wide pinhole's view frustum.
//!
//! A camera 2.5 m above the seabed sees a few square metres of a mesh that covers the whole
//! survey area at 0.1 m; lavapipe transforms and clips every triangle it is given on one
//! thread, so drawing all of them cost about as much as shading the frame. The test is
//! conservative (a tile is skipped only when its box lies wholly outside one frustum plane), so
//! skipped tiles would have produced no fragment and the image is the same.

use std::ops::Range;

use nalgebra::Vector3;
use nekton_geom::Pose;

use crate::cast::index_u32;
use crate::scene::SeabedMesh;

/// Side of a culling tile, metres.
pub(crate) const TILE_M: f64 = 1.0;
/// Slack added to every tile box, metres: covers f32 rounding on the GPU.
const BOX_SLACK_M: f64 = 1e-3;

/// Triangles `first_index / 3 ..` of the reordered seabed, and their bounding box in W.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Tile {
    pub indices: Range<u32>,
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// The seabed's triangles reordered tile by tile, and the tiles (in index order).
pub(crate) fn tile_triangles(mesh: &SeabedMesh) -> (Vec<[u32; 3]>, Vec<Tile>) {
    let v = |i: u32| mesh.vertices[i as usize];
    let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
    for p in &mesh.vertices {
        for a in 0..2 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    // Tile counts and cells of the (validated, finite) mesh's extent in whole tiles: flooring
    // is the intent, and the values are far below u64::MAX.
    #[allow(clippy::cast_possible_truncation)]
    let columns = if lo[0] > hi[0] {
        1
    } else {
        ((hi[0] - lo[0]) / TILE_M).floor() as u64 + 1
    };
    let key = |t: &[u32; 3]| {
        let c = t.map(v);
        let centroid = |a: usize| (c[0][a] + c[1][a] + c[2][a]) / 3.0;
        // As `columns`; a negative offset is clamped to cell 0.
        #[allow(clippy::cast_possible_truncation)]
        let cell = |a: usize| ((centroid(a) - lo[a]) / TILE_M).floor().max(0.0) as u64;
        cell(1) * columns + cell(0).min(columns - 1)
    };
    let mut keyed: Vec<(u64, [u32; 3])> = mesh.triangles.iter().map(|t| (key(t), *t)).collect();
    // Stable: within a tile the mesh's own order is kept.
    keyed.sort_by_key(|(k, _)| *k);
    let mut tiles: Vec<Tile> = Vec::new();
    let mut last_key = None;
    for (n, (k, t)) in keyed.iter().enumerate() {
        let first = 3 * index_u32(n);
        if last_key != Some(*k) {
            tiles.push(Tile {
                indices: first..first,
                min: [f64::MAX; 3],
                max: [f64::MIN; 3],
            });
            last_key = Some(*k);
        }
        if let Some(tile) = tiles.last_mut() {
            tile.indices.end = first + 3;
            for p in t.map(v) {
                for (a, &x) in p.iter().enumerate() {
                    tile.min[a] = tile.min[a].min(x - BOX_SLACK_M);
                    tile.max[a] = tile.max[a].max(x + BOX_SLACK_M);
                }
            }
        }
    }
    (keyed.into_iter().map(|(_, t)| t).collect(), tiles)
}

/// The view frustum of the wide pinhole: `plane · (p_C, 1) >= 0` for every plane.
pub(crate) struct Frustum {
    camera_from_world: Pose,
    planes: [[f64; 4]; 5],
}

impl Frustum {
    /// The frustum of a pinhole `[fx, fy, cx, cy]` over `size` pixels with near plane `near`,
    /// placed at `world_from_camera`.
    pub fn new(world_from_camera: &Pose, intrinsics: [f64; 4], size: [f64; 2], near: f64) -> Self {
        let [fx, fy, cx, cy] = intrinsics;
        let [w, h] = size;
        Self {
            camera_from_world: world_from_camera.inverse(),
            planes: [
                [0.0, 0.0, 1.0, -near],
                [fx, 0.0, cx, 0.0],
                [-fx, 0.0, w - cx, 0.0],
                [0.0, fy, cy, 0.0],
                [0.0, -fy, h - cy, 0.0],
            ],
        }
    }

    /// Whether any part of the box may be in view (false only if all eight corners are outside
    /// one plane).
    pub fn may_see(&self, min: &[f64; 3], max: &[f64; 3]) -> bool {
        let corners: [Vector3<f64>; 8] = std::array::from_fn(|k| {
            let pick = |a: usize| if k & (1 << a) == 0 { min[a] } else { max[a] };
            self.camera_from_world
                .transform_point(&Vector3::new(pick(0), pick(1), pick(2)))
        });
        self.planes.iter().all(|p| {
            corners
                .iter()
                .any(|c| p[0] * c.x + p[1] * c.y + p[2] * c.z + p[3] >= 0.0)
        })
    }
}

/// Index ranges of the tiles that `frustum` may see, adjacent ones merged.
pub(crate) fn visible_ranges(tiles: &[Tile], frustum: &Frustum) -> Vec<Range<u32>> {
    let mut out: Vec<Range<u32>> = Vec::new();
    for t in tiles.iter().filter(|t| frustum.may_see(&t.min, &t.max)) {
        match out.last_mut() {
            Some(r) if r.end == t.indices.start => r.end = t.indices.end,
            _ => out.push(t.indices.clone()),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use nekton_geom::body_from_camera_down;

    use super::*;

    fn grid(half: f64, step: f64) -> SeabedMesh {
        // A small whole number of steps.
        #[allow(clippy::cast_possible_truncation)]
        let n = (2.0 * half / step).round() as u32;
        let c = |k: u32| -half + step * f64::from(k);
        let mut m = SeabedMesh::default();
        for j in 0..=n {
            for i in 0..=n {
                m.vertices.push([c(i), c(j), -10.0 + 0.1 * c(i).sin()]);
            }
        }
        let at = |i: u32, j: u32| j * (n + 1) + i;
        for j in 0..n {
            for i in 0..n {
                m.triangles.push([at(i, j), at(i + 1, j), at(i + 1, j + 1)]);
                m.triangles.push([at(i, j), at(i + 1, j + 1), at(i, j + 1)]);
            }
        }
        m
    }

    #[test]
    fn tiles_partition_the_triangles_and_bound_them() {
        let mesh = grid(3.0, 0.25);
        let (triangles, tiles) = tile_triangles(&mesh);
        let mut sorted = triangles.clone();
        sorted.sort();
        let mut original = mesh.triangles.clone();
        original.sort();
        assert_eq!(sorted, original, "same triangles, reordered");
        assert_eq!(tiles.len(), 36, "6 m / 1 m tiles a side");
        assert_eq!(tiles[0].indices.start, 0);
        for pair in tiles.windows(2) {
            assert_eq!(pair[0].indices.end, pair[1].indices.start);
        }
        assert_eq!(
            tiles.last().map(|t| t.indices.end),
            Some(3 * u32::try_from(triangles.len()).unwrap())
        );
        for t in &tiles {
            for tri in &triangles[(t.indices.start / 3) as usize..(t.indices.end / 3) as usize] {
                for p in tri.map(|i| mesh.vertices[i as usize]) {
                    assert!((0..3).all(|a| t.min[a] <= p[a] && p[a] <= t.max[a]));
                }
            }
        }
    }

    /// Every triangle with a vertex projecting inside the image lies in a visible tile, and
    /// most of a large mesh is culled from 2.5 m.
    #[test]
    fn culling_keeps_every_triangle_in_view_and_drops_most_of_the_rest() {
        let mesh = grid(10.0, 0.25);
        let (triangles, tiles) = tile_triangles(&mesh);
        let (fx, cx, cy, size) = (381.0, 320.0, 240.0, [640.0, 480.0]);
        let world_from_camera = Pose::from_translation(Vector3::new(2.3, -1.1, -7.5))
            * body_from_camera_down(Vector3::zeros());
        let frustum = Frustum::new(&world_from_camera, [fx, fx, cx, cy], size, 0.02);
        let ranges = visible_ranges(&tiles, &frustum);
        let drawn = |k: usize| {
            ranges
                .iter()
                .any(|r| r.contains(&(3 * u32::try_from(k).unwrap())))
        };
        let camera_from_world = world_from_camera.inverse();
        let mut in_view = 0;
        for (k, t) in triangles.iter().enumerate() {
            let seen = t.iter().any(|&i| {
                let p =
                    camera_from_world.transform_point(&Vector3::from(mesh.vertices[i as usize]));
                let (u, v) = (fx * p.x / p.z + cx, fx * p.y / p.z + cy);
                p.z > 0.0 && (0.0..size[0]).contains(&u) && (0.0..size[1]).contains(&v)
            });
            if seen {
                in_view += 1;
                assert!(drawn(k), "triangle {k} is in view but culled");
            }
        }
        let total: u32 = ranges
            .iter()
            .map(|r| u32::try_from(r.len()).unwrap() / 3)
            .sum();
        assert!(in_view > 100, "{in_view} triangles in view");
        assert!(
            total < u32::try_from(triangles.len()).unwrap() / 4,
            "{total} of {} triangles drawn",
            triangles.len()
        );
        // Looking away from the seabed (up), nothing is drawn.
        let up = Pose::from_translation(Vector3::new(0.0, 0.0, -7.5))
            * Pose::new(
                nalgebra::UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
                Vector3::zeros(),
            )
            * body_from_camera_down(Vector3::zeros());
        let away = Frustum::new(&up, [fx, fx, cx, cy], size, 0.02);
        assert!(visible_ranges(&tiles, &away).is_empty());
    }
}
