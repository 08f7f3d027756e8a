//! A union–find whose classes are named by their smallest member: the merge records' teams,
//! the team-wide landmark classes and the evaluator's assignment components all group with it.

use std::collections::BTreeMap;

/// A union–find over any ordered names (robots, team-wide landmark names, point indices): each
/// class is named by its smallest member, so the result does not depend on the order of the
/// unions.
#[derive(Debug, Clone)]
pub struct UnionFind<T: Ord + Copy> {
    parent: BTreeMap<T, T>,
}

impl<T: Ord + Copy> Default for UnionFind<T> {
    fn default() -> Self {
        Self {
            parent: BTreeMap::new(),
        }
    }
}

impl<T: Ord + Copy> UnionFind<T> {
    /// The class of `x` (its smallest member; `x` itself if it was never joined).
    pub fn find(&mut self, x: T) -> T {
        let mut root = x;
        while let Some(&p) = self.parent.get(&root) {
            root = p;
        }
        // Path compression.
        let mut y = x;
        while let Some(&p) = self.parent.get(&y) {
            if p == root {
                break;
            }
            self.parent.insert(y, root);
            y = p;
        }
        root
    }

    /// Joins the classes of `a` and `b`; returns the joined class.
    pub fn union(&mut self, a: T, b: T) -> T {
        let (ra, rb) = (self.find(a), self.find(b));
        let (keep, moving) = if ra <= rb { (ra, rb) } else { (rb, ra) };
        if keep != moving {
            self.parent.insert(moving, keep);
        }
        keep
    }
}

/// Which of a history of joinings and withdrawals still stand, the rule of merges.jsonl's
/// revocations: each record names its (unordered) pair and whether it is a withdrawal; a record
/// stands when it is not a withdrawal and no later withdrawal of the same pair follows it.
pub fn standing<P: Ord>(records: &[(P, bool)]) -> Vec<bool> {
    let mut last_withdrawn: BTreeMap<&P, usize> = BTreeMap::new();
    for (i, (pair, withdrawn)) in records.iter().enumerate() {
        if *withdrawn {
            last_withdrawn.insert(pair, i);
        }
    }
    records
        .iter()
        .enumerate()
        .map(|(i, (pair, withdrawn))| !withdrawn && last_withdrawn.get(pair).is_none_or(|&w| w < i))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A withdrawal undoes its pair's earlier records only; a later record of the pair stands.
    #[test]
    fn a_withdrawal_undoes_its_pairs_earlier_records_only() {
        let history = [
            ((0, 1), false),
            ((1, 2), false),
            ((0, 1), true),
            ((0, 1), false),
        ];
        assert_eq!(standing(&history), [false, true, false, true]);
        assert_eq!(standing(&history[..3]), [false, true, false]);
    }

    /// The union–find names each class by its smallest member whatever the order of the unions,
    /// and keeps apart what was never joined.
    #[test]
    fn union_find_names_classes_by_their_smallest_member() {
        let pairs = [(5, 3), (3, 9), (1, 7), (9, 7), (4, 4)];
        let mut forward = UnionFind::<u32>::default();
        let mut backward = UnionFind::<u32>::default();
        for &(a, b) in &pairs {
            forward.union(a, b);
        }
        for &(a, b) in pairs.iter().rev() {
            backward.union(b, a);
        }
        for x in [1, 3, 5, 7, 9] {
            assert_eq!(forward.find(x), 1, "{x}");
            assert_eq!(backward.find(x), 1, "{x}");
        }
        assert_eq!(forward.find(4), 4);
        assert_eq!(forward.find(2), 2, "never joined: its own class");
        assert_eq!(forward.union(2, 4), 2);
        assert_eq!(forward.find(4), 2);
    }
}
