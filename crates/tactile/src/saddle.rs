//! Joining the pieces of one contact, an option beyond the paper
//! ([`crate::PerceptionConfig::merge_saddle_ratio`]).
//!
//! The paper's DBSCAN (§III-B) counts the pieces of the region deformed by more than 3 mm. A
//! pan-head screw resting on the gel presses in with its head and its tip, a paper clip with two
//! stretches of wire, and each piece becomes a cluster, so one object reads as two. Between two
//! pieces of one object the gel stays pressed (the shank holds it down); between two objects it
//! rises towards the undeformed surface. The measure of that is the saddle, the col of the
//! deformation field δ: the highest level at which a path of pixels joins the two clusters, with δ
//! above that level all along it (topographic prominence, applied to dents). Two clusters are
//! joined when their saddle is deeper than `ratio` times the deeper cluster's depth.
//!
//! The ratio was read off 500 rendered scenes of 1–4 objects whose contacts lie at least 2 mm
//! apart (`tests/perception_render.rs`): saddles between pieces of one object lie at 0.47–0.84 of
//! the deeper piece's depth (5th percentile and maximum of 168 pairs), between two objects at
//! 0–0.59 (95th percentile 0.41, of 1414). Fitted on the scenes 0–249, 0.44 counted 94.4 % of them
//! right and 93.2 % of the scenes 250–499, against 72 % for DBSCAN alone.
//!
//! The saddles come from one sweep over the deformed pixels, deepest first, that joins each pixel
//! to its lit 4-neighbours with a union–find; the level at which the regions of two clusters first
//! meet is their saddle. The field is on the sensor's pixel grid: an image gives it directly, a
//! point cloud through the pixels its points project to (a sparse cloud leaves holes, which lower
//! saddles and so join less).

/// δ on the sensor's pixel grid, for the pixels deformed by more than the lowest saddle that can
/// join two clusters.
pub(crate) struct DeformationField {
    pub width: usize,
    pub height: usize,
    /// (pixel index v·width + u, δ in metres).
    pub pixels: Vec<(u32, f32)>,
}

/// For every pair of the `cluster_count` clusters (a < b, row-major upper triangle), the saddle
/// δ between them in metres, 0 where they never meet. `seeds` gives each cluster's pixels.
pub(crate) fn saddles(field: &DeformationField, seeds: &[(u32, usize)], cluster_count: usize) -> Vec<f32> {
    let mut order: Vec<usize> = (0..field.pixels.len()).collect();
    order.sort_by(|&a, &b| field.pixels[b].1.total_cmp(&field.pixels[a].1));
    // The dense pixel → slot table is one pass of the frame's size, cheaper than hashing every
    // deformed pixel four times.
    let mut slot_of = vec![u32::MAX; field.width * field.height];
    for (slot, &(pixel, _)) in field.pixels.iter().enumerate() {
        slot_of[pixel as usize] = slot as u32;
    }
    let mut clusters_at: Vec<Vec<usize>> = vec![Vec::new(); field.pixels.len()];
    for &(pixel, cluster) in seeds {
        if let Some(&slot) = slot_of.get(pixel as usize).filter(|&&s| s != u32::MAX) {
            clusters_at[slot as usize].push(cluster);
        }
    }
    let mut sets = DisjointSets::new(field.pixels.len());
    let mut lit = vec![false; field.pixels.len()];
    let mut saddle = vec![0f32; cluster_count * cluster_count];
    for slot in order {
        lit[slot] = true;
        let (pixel, level) = field.pixels[slot];
        for neighbour in grid_neighbours(pixel as usize, field.width, field.height) {
            let other = slot_of[neighbour];
            if other == u32::MAX || !lit[other as usize] {
                continue;
            }
            let (a, b) = (sets.find(slot), sets.find(other as usize));
            if a == b {
                continue;
            }
            for &i in &clusters_at[a] {
                for &j in &clusters_at[b] {
                    let (lo, hi) = (i.min(j), i.max(j));
                    if lo != hi && saddle[lo * cluster_count + hi] == 0.0 {
                        saddle[lo * cluster_count + hi] = level;
                    }
                }
            }
            let (root, child) = sets.union(a, b);
            let moved = std::mem::take(&mut clusters_at[child]);
            clusters_at[root].extend(moved);
            clusters_at[root].sort_unstable();
            clusters_at[root].dedup();
        }
    }
    saddle
}

/// Groups the clusters: a and b share a group when their saddle exceeds `ratio` times the
/// larger of their depths (transitively). Returns each cluster's group, numbered by its
/// lowest-indexed cluster.
pub(crate) fn groups(saddle: &[f32], depths_m: &[f32], ratio: f32) -> Vec<usize> {
    let n = depths_m.len();
    let mut sets = DisjointSets::new(n);
    for a in 0..n {
        for b in a + 1..n {
            if saddle[a * n + b] > ratio * depths_m[a].max(depths_m[b]) {
                let (ra, rb) = (sets.find(a), sets.find(b));
                sets.union(ra, rb);
            }
        }
    }
    let roots: Vec<usize> = (0..n).map(|k| sets.find(k)).collect();
    (0..n).map(|k| roots.iter().position(|&r| r == roots[k]).expect("k's own root is in the list")).collect()
}

fn grid_neighbours(pixel: usize, width: usize, height: usize) -> impl Iterator<Item = usize> {
    let (u, v) = (pixel % width, pixel / width);
    [
        (u > 0).then(|| pixel - 1),
        (u + 1 < width).then(|| pixel + 1),
        (v > 0).then(|| pixel - width),
        (v + 1 < height).then(|| pixel + width),
    ]
    .into_iter()
    .flatten()
}

/// Union–find with path halving and union by size.
struct DisjointSets {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        Self { parent: (0..n).collect(), size: vec![1; n] }
    }

    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] != x {
            self.parent[x] = self.parent[self.parent[x]];
            x = self.parent[x];
        }
        x
    }

    /// Joins two roots; returns (new root, the root that was joined to it).
    fn union(&mut self, a: usize, b: usize) -> (usize, usize) {
        let (root, child) = if self.size[a] >= self.size[b] { (a, b) } else { (b, a) };
        if root != child {
            self.parent[child] = root;
            self.size[root] += self.size[child];
        }
        (root, child)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 1-D row of pixels (height 1) with the given δ in mm; every pixel above 0 is in the field.
    fn row(mm: &[f32]) -> DeformationField {
        let pixels = mm.iter().enumerate().filter(|(_, d)| **d > 0.0).map(|(i, d)| (i as u32, d * 1e-3)).collect();
        DeformationField { width: mm.len(), height: 1, pixels }
    }

    #[test]
    fn the_saddle_is_the_highest_level_that_joins_two_dents() {
        // Dents of 4 and 5 mm joined through a 2.5 mm col, a third dent cut off by a gap.
        let field = row(&[4.0, 3.5, 2.5, 3.2, 5.0, 3.0, 0.0, 3.6]);
        let seeds = [(0, 0), (4, 1), (7, 2)];
        let s = saddles(&field, &seeds, 3);
        assert!((s[1] - 2.5e-3).abs() < 1e-9, "clusters 0 and 1 meet at the col: {s:?}");
        assert_eq!(s[2], 0.0, "cluster 2 never meets cluster 0");
        assert_eq!(s[3 + 2], 0.0, "nor cluster 1");
    }

    #[test]
    fn dents_join_when_the_saddle_is_deep_against_the_deeper_dent() {
        let field = row(&[4.0, 3.5, 2.5, 3.2, 5.0, 3.0, 0.0, 3.6]);
        let seeds = [(0, 0), (4, 1), (7, 2)];
        let s = saddles(&field, &seeds, 3);
        let depths = [4.0e-3, 5.0e-3, 3.6e-3];
        assert_eq!(groups(&s, &depths, 0.44), [0, 0, 2], "2.5 mm > 0.44 · 5 mm");
        assert_eq!(groups(&s, &depths, 0.55), [0, 1, 2], "2.5 mm < 0.55 · 5 mm");
    }

    #[test]
    fn saddles_follow_paths_around_corners_on_the_grid() {
        // 3×3: the two dents in the top corners join only through the bottom row.
        let mm = [4.0, 0.0, 4.0, 3.0, 0.0, 3.0, 2.0, 2.0, 2.0];
        let pixels = mm.iter().enumerate().filter(|(_, d)| **d > 0.0).map(|(i, d)| (i as u32, d * 1e-3)).collect();
        let field = DeformationField { width: 3, height: 3, pixels };
        let s = saddles(&field, &[(0, 0), (2, 1)], 2);
        assert!((s[1] - 2.0e-3).abs() < 1e-9, "{s:?}");
    }
}
