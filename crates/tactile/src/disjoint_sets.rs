//! Union–find with path halving and union by size (Tarjan, *Data Structures and Network
//! Algorithms*, 1983, ch. 2), the one DBSCAN's octant merge and the saddle sweep share. Written
//! here because both need only these few calls over dense indices, and the crate that has one
//! (petgraph's `UnionFind`) would bring a graph library in for them; `u32` parents take half
//! the cache of `usize` ones.

/// Disjoint sets over `0..n`.
pub(crate) struct DisjointSets {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl DisjointSets {
    pub(crate) fn new(n: usize) -> Self {
        Self { parent: (0..n as u32).collect(), size: vec![1; n] }
    }

    /// The root of `x`'s set.
    pub(crate) fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] as usize != x {
            let grandparent = self.parent[self.parent[x] as usize];
            self.parent[x] = grandparent;
            x = grandparent as usize;
        }
        x
    }

    pub(crate) fn same(&mut self, a: usize, b: usize) -> bool {
        self.find(a) == self.find(b)
    }

    /// Joins the sets of `a` and `b`; returns (the new root, the root joined to it), or None
    /// when they were one set. The larger set's root stays root (`a`'s on a tie).
    pub(crate) fn union(&mut self, a: usize, b: usize) -> Option<(usize, usize)> {
        let (mut root, mut child) = (self.find(a), self.find(b));
        if root == child {
            return None;
        }
        if self.size[root] < self.size[child] {
            std::mem::swap(&mut root, &mut child);
        }
        self.parent[child] = root as u32;
        self.size[root] += self.size[child];
        Some((root, child))
    }
}

#[cfg(test)]
mod tests {
    use super::DisjointSets;

    #[test]
    fn unions_join_sets_and_the_larger_root_stays() {
        let mut sets = DisjointSets::new(5);
        assert_eq!(sets.union(0, 1), Some((0, 1)), "a tie keeps a's root");
        assert_eq!(sets.union(2, 0), Some((0, 2)), "the larger set's root stays");
        assert_eq!(sets.union(1, 2), None, "already one set");
        assert!(sets.same(1, 2) && !sets.same(0, 3));
        assert_eq!((0..5).map(|x| sets.find(x)).collect::<Vec<_>>(), [0, 0, 0, 3, 4]);
    }
}
