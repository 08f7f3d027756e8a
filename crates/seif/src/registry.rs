//! The landmarks a filter holds, one registry for the SEIF and the EKF: each landmark's key,
//! mean and tag size at a dense index (the order of arrival), and the key → index map. The
//! SEIF's information block of index `i` is `i + 1` (block 0 is the robot); the EKF's state
//! slot is `i`.

use std::collections::BTreeMap;

use nekton_geom::{MapKey, Pose};

/// Key, mean and size of every landmark, by dense index.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Registry {
    keys: Vec<MapKey>,
    means: Vec<Pose>,
    sizes: Vec<f64>,
    index: BTreeMap<MapKey, usize>,
}

impl Registry {
    /// Adds landmark `key` (not yet held) with mean `mean` and tag side `size_m`; returns its
    /// index.
    pub fn add(&mut self, key: MapKey, mean: Pose, size_m: f64) -> usize {
        debug_assert!(!self.index.contains_key(&key), "landmark {key} added twice");
        self.keys.push(key);
        self.means.push(mean);
        self.sizes.push(size_m);
        let i = self.keys.len() - 1;
        self.index.insert(key, i);
        i
    }

    /// The index of `key`.
    pub fn index_of(&self, key: MapKey) -> Option<usize> {
        self.index.get(&key).copied()
    }

    /// Whether `key` is held.
    pub fn contains(&self, key: MapKey) -> bool {
        self.index.contains_key(&key)
    }

    /// Landmarks held.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether none is held.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The key at index `i`.
    pub fn key(&self, i: usize) -> MapKey {
        self.keys[i]
    }

    /// The mean at index `i`.
    pub fn mean(&self, i: usize) -> &Pose {
        &self.means[i]
    }

    /// The mean at index `i`, to update.
    pub fn mean_mut(&mut self, i: usize) -> &mut Pose {
        &mut self.means[i]
    }

    /// The tag side at index `i`, metres.
    pub fn size(&self, i: usize) -> f64 {
        self.sizes[i]
    }

    /// Every key, by index.
    pub fn keys(&self) -> &[MapKey] {
        &self.keys
    }

    /// Every mean, by index.
    pub fn means(&self) -> &[Pose] {
        &self.means
    }

    /// Every mean, by index, to update.
    pub fn means_mut(&mut self) -> &mut [Pose] {
        &mut self.means
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn indices_follow_arrival_and_keys_map_to_them() {
        let at = |x: f64| Pose::new(UnitQuaternion::identity(), Vector3::new(x, 0.0, 0.0));
        let mut r = Registry::default();
        assert!(r.is_empty());
        assert_eq!(r.add(MapKey(40), at(1.0), 0.2), 0);
        assert_eq!(r.add(MapKey(3), at(2.0), 0.3), 1);
        assert_eq!(
            (
                r.len(),
                r.index_of(MapKey(3)),
                r.index_of(MapKey(40)),
                r.index_of(MapKey(5))
            ),
            (2, Some(1), Some(0), None)
        );
        assert_eq!(
            (r.key(1), r.size(1), r.mean(1).translation.x),
            (MapKey(3), 0.3, 2.0)
        );
        r.mean_mut(0).translation.x = 5.0;
        assert_eq!(r.means()[0].translation.x, 5.0);
        assert_eq!(r.keys(), [MapKey(40), MapKey(3)]);
        assert!(r.contains(MapKey(40)) && !r.contains(MapKey(41)));
    }
}
