//! A uniform grid over the landmark means in the map's x–y plane, updated as the means move:
//! the association asks it for the landmarks under the camera's footprint instead of
//! projecting the whole map every frame.

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::{Vector2, Vector3};
use nekton_geom::MapKey;

/// Side of a grid cell, metres: about a tag spacing, so a footprint a few metres across covers
/// tens of cells.
pub const CELL_M: f64 = 2.0;

type Cell = (i64, i64);

// A cell index, not a value: a coordinate beyond ±2^63 cells saturating into the edge cell is
// intended (`set` stores finite means only).
#[allow(clippy::cast_possible_truncation)]
fn cell_of(x: f64, y: f64) -> Cell {
    ((x / CELL_M).floor() as i64, (y / CELL_M).floor() as i64)
}

/// Landmark keys by grid cell.
#[derive(Debug, Clone, Default)]
pub struct LandmarkGrid {
    cells: BTreeMap<Cell, BTreeSet<MapKey>>,
    at: BTreeMap<MapKey, Cell>,
    z: Option<(f64, f64)>,
}

impl LandmarkGrid {
    /// Puts `key` at `p` (moving it if it was elsewhere).
    pub fn set(&mut self, key: MapKey, p: &Vector3<f64>) {
        if !(p.x.is_finite() && p.y.is_finite() && p.z.is_finite()) {
            return;
        }
        let c = cell_of(p.x, p.y);
        self.z = Some(
            self.z
                .map_or((p.z, p.z), |(lo, hi)| (lo.min(p.z), hi.max(p.z))),
        );
        match self.at.insert(key, c) {
            Some(old) if old == c => return,
            Some(old) => {
                if let Some(s) = self.cells.get_mut(&old) {
                    s.remove(&key);
                    if s.is_empty() {
                        self.cells.remove(&old);
                    }
                }
            }
            None => {}
        }
        self.cells.entry(c).or_default().insert(key);
    }

    /// The keys in cells that meet the box `[lo, hi]`, ascending; a superset of the keys whose
    /// mean lies in the box (whole cells are returned).
    pub fn keys_in_box(&self, lo: Vector2<f64>, hi: Vector2<f64>) -> Vec<MapKey> {
        let (a, b) = (cell_of(lo.x, lo.y), cell_of(hi.x, hi.y));
        let span = (b.0 - a.0 + 1).max(0) as u128 * (b.1 - a.1 + 1).max(0) as u128;
        let mut out = Vec::new();
        if span > self.cells.len() as u128 {
            for (c, keys) in &self.cells {
                if (a.0..=b.0).contains(&c.0) && (a.1..=b.1).contains(&c.1) {
                    out.extend(keys.iter().copied());
                }
            }
        } else {
            for cx in a.0..=b.0 {
                for (_, keys) in self.cells.range((cx, a.1)..=(cx, b.1)) {
                    out.extend(keys.iter().copied());
                }
            }
        }
        out.sort_unstable();
        out
    }

    /// The z range of every position set so far (it only widens).
    pub fn z_range(&self) -> Option<(f64, f64)> {
        self.z
    }

    /// Occupied cells (tests).
    pub fn occupied(&self) -> usize {
        self.cells.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn keys(ks: &[u32]) -> Vec<MapKey> {
        ks.iter().copied().map(MapKey).collect()
    }

    #[test]
    fn moves_and_box_queries_find_exactly_the_cells_met() {
        let mut g = LandmarkGrid::default();
        for k in 0..100u32 {
            let p = Vector3::new(f64::from(k % 10) * 3.0, f64::from(k / 10) * 3.0, -10.0);
            g.set(MapKey(k), &p);
        }
        // Box over x, y in [0, 5]: cells 0..=2 in each axis hold x, y in {0, 3} → keys 0,1,10,11.
        assert_eq!(
            g.keys_in_box(Vector2::new(0.0, 0.0), Vector2::new(5.0, 5.0)),
            keys(&[0, 1, 10, 11])
        );
        // Moving key 0 far away removes it from there.
        g.set(MapKey(0), &Vector3::new(100.0, 100.0, -11.0));
        assert_eq!(
            g.keys_in_box(Vector2::new(0.0, 0.0), Vector2::new(5.0, 5.0)),
            keys(&[1, 10, 11])
        );
        assert_eq!(
            g.keys_in_box(Vector2::new(99.0, 99.0), Vector2::new(101.0, 101.0)),
            keys(&[0])
        );
        assert_eq!(g.z_range(), Some((-11.0, -10.0)));
        // A box wider than the occupied cells answers the same from a scan.
        let all = g.keys_in_box(Vector2::new(-1e9, -1e9), Vector2::new(1e9, 1e9));
        assert_eq!(all, (0..100).map(MapKey).collect::<Vec<_>>());
    }
}
