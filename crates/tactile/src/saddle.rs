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
//! 0–0.59 (95th percentile 0.41, of 1414); these saddles were measured on single pixels, at
//! 0.1 mm steps of δ. Fitted on the scenes 0–249 (joining among the four clusters kept), 0.44
//! counted 94.4 % of them right and 93.2 % of the scenes 250–499; joining before the four are
//! kept, as perception does, counts 95.2 % of all 500 and 94.8 % of 250–499 right, against 72 %
//! for DBSCAN alone.
//!
//! The saddles come from one sweep over the deformed pixels, deepest first (in 10 µm bins), that
//! joins each pixel to its lit 4-neighbours with a union–find; the level at which the regions of
//! two clusters first meet is their saddle, found on blocks of 2 × 2 pixels. The field is on the
//! sensor's pixel grid: an image gives it directly, a point cloud through the pixels its points
//! project to (a sparse cloud leaves holes, which lower saddles and so join less).

/// δ on the sensor's pixel grid, for the pixels deformed by more than the lowest saddle that can
/// join two clusters. A pixel may be listed twice (two cloud points on one ray): the deeper
/// counts.
pub(crate) struct DeformationField {
    pub width: usize,
    pub height: usize,
    /// (pixel index v·width + u, δ in metres).
    pub pixels: Vec<(u32, f32)>,
}

/// For every pair of the `cluster_count` clusters, the saddle δ between them in metres, 0 where
/// they never meet: an n × n matrix, row-major, of which only the entries (a, b) with a < b are
/// set. `seeds` gives each cluster's pixels.
///
/// The sweep runs on blocks of `pool` × `pool` pixels, each as deep as its deepest pixel: it
/// visits the field in the order of depth, not of memory, and 1/pool² of the pixels keeps its
/// working set in cache. On the rendered presses of `pinch bench perception`, the p95 frame took
/// 15.8 ms with single pixels, 4.6–6.4 ms with 2 × 2 blocks and 3.5 ms with 4 × 4; on the 500
/// scenes of `tests/perception_render.rs` they counted 479, 476 and 471 right. A 2 × 2 block of
/// the DenseTact's 640 × 640 pixels, about 0.1 mm across, raises a saddle only by what δ changes
/// within it, and joins no two contacts that lie farther apart than a block.
pub(crate) fn saddles(field: &DeformationField, seeds: &[(u32, usize)], cluster_count: usize, pool: usize) -> Vec<f32> {
    let (field, seeds) = &pooled(field, seeds, pool.max(1));
    let order = deepest_first(&field.pixels);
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
    clusters_at.iter_mut().for_each(|clusters| {
        clusters.sort_unstable();
        clusters.dedup();
    });
    let mut sets = DisjointSets::new(field.pixels.len());
    let mut lit = vec![false; field.pixels.len()];
    let mut saddle = vec![0f32; cluster_count * cluster_count];
    for slot in order {
        lit[slot] = true;
        let (pixel, level) = field.pixels[slot];
        // Clusters seeded in one block (or, from a cloud, one pixel) meet at its own level.
        let seeded = &clusters_at[slot];
        for (k, &i) in seeded.iter().enumerate() {
            for &j in &seeded[k + 1..] {
                meet(&mut saddle, cluster_count, i, j, level);
            }
        }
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
                    meet(&mut saddle, cluster_count, i, j, level);
                }
            }
            let (root, child) = sets.union(a, b);
            let moved = std::mem::take(&mut clusters_at[child]);
            if !moved.is_empty() {
                clusters_at[root].extend(moved);
                clusters_at[root].sort_unstable();
                clusters_at[root].dedup();
            }
        }
    }
    saddle
}

/// Records that clusters `i` and `j` meet at `level`, unless they met before: the sweep goes
/// deepest first, so the first meeting is the saddle.
fn meet(saddle: &mut [f32], cluster_count: usize, i: usize, j: usize, level: f32) {
    let (lo, hi) = (i.min(j), i.max(j));
    let at = &mut saddle[lo * cluster_count + hi];
    if lo != hi && *at == 0.0 {
        *at = level;
    }
}

/// The field and the seeds on blocks of `pool` × `pool` pixels (the blocks at the right and
/// bottom edges may be smaller); a block is as deep as its deepest pixel.
fn pooled(field: &DeformationField, seeds: &[(u32, usize)], pool: usize) -> (DeformationField, Vec<(u32, usize)>) {
    let (width, height) = (field.width.div_ceil(pool), field.height.div_ceil(pool));
    let block = |pixel: u32| {
        let (u, v) = (pixel as usize % field.width, pixel as usize / field.width);
        ((v / pool) * width + u / pool) as u32
    };
    let mut depth = vec![f32::NEG_INFINITY; width * height];
    for &(pixel, delta) in &field.pixels {
        let b = block(pixel) as usize;
        depth[b] = depth[b].max(delta);
    }
    let pixels = depth.iter().enumerate().filter(|(_, d)| d.is_finite()).map(|(b, &d)| (b as u32, d)).collect();
    let seeds = seeds.iter().map(|&(pixel, cluster)| (block(pixel), cluster)).collect();
    (DeformationField { width, height, pixels }, seeds)
}

/// The pixels' order for the sweep: by δ in bins of [`LEVEL_STEP_M`], deepest first (a counting
/// sort: a frame of four deep contacts puts some 10⁵ pixels in the field, and a comparison sort
/// of them cost more than all the rest of the perception).
fn deepest_first(pixels: &[(u32, f32)]) -> Vec<usize> {
    let Some(deepest) = pixels.iter().map(|p| p.1).reduce(f32::max) else { return Vec::new() };
    let shallowest = pixels.iter().map(|p| p.1).fold(deepest, f32::min);
    let bins = ((deepest - shallowest) / LEVEL_STEP_M) as usize + 1;
    let bin = |delta: f32| (((deepest - delta) / LEVEL_STEP_M) as usize).min(bins - 1);
    let mut start = vec![0usize; bins + 1];
    for p in pixels {
        start[bin(p.1) + 1] += 1;
    }
    for b in 0..bins {
        start[b + 1] += start[b];
    }
    let mut order = vec![0usize; pixels.len()];
    for (i, p) in pixels.iter().enumerate() {
        let slot = &mut start[bin(p.1)];
        order[*slot] = i;
        *slot += 1;
    }
    order
}

/// The resolution of the saddles: pixels whose δ differ by less are swept in either order, so a
/// saddle may read up to this much off, metres (pinch's depth PNG has 1 µm
/// steps; the join ratio's margin is tenths of a millimetre).
const LEVEL_STEP_M: f32 = 1e-5;

/// Groups the clusters: a and b share a group when their saddle exceeds `ratio` times the
/// larger of their depths (transitively). Returns each cluster's group, numbered by its
/// lowest-indexed cluster.
pub(crate) fn groups(saddle: &[f32], depths_m: &[f32], ratio: f32) -> Vec<usize> {
    let n = depths_m.len();
    let mut sets = DisjointSets::new(n);
    for a in 0..n {
        for b in a + 1..n {
            let s = saddle[a * n + b];
            if s > 0.0 && s > ratio * depths_m[a].max(depths_m[b]) {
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

    /// Dents of 4 and 5 mm (clusters 0 and 1) joined through a 2.5 mm col, and a third dent
    /// (cluster 2) cut off by a gap.
    const TWO_DENTS_AND_A_THIRD_MM: [f32; 8] = [4.0, 3.5, 2.5, 3.2, 5.0, 3.0, 0.0, 3.6];
    const THEIR_SEEDS: [(u32, usize); 3] = [(0, 0), (4, 1), (7, 2)];

    #[test]
    fn the_saddle_is_the_highest_level_that_joins_two_dents() {
        let s = saddles(&row(&TWO_DENTS_AND_A_THIRD_MM), &THEIR_SEEDS, 3, 1);
        assert!((s[1] - 2.5e-3).abs() < 1e-9, "clusters 0 and 1 meet at the col: {s:?}");
        assert_eq!(s[2], 0.0, "cluster 2 never meets cluster 0");
        assert_eq!(s[3 + 2], 0.0, "nor cluster 1");
    }

    #[test]
    fn dents_join_when_the_saddle_is_deep_against_the_deeper_dent() {
        let s = saddles(&row(&TWO_DENTS_AND_A_THIRD_MM), &THEIR_SEEDS, 3, 1);
        let depths = [4.0e-3, 5.0e-3, 3.6e-3];
        assert_eq!(groups(&s, &depths, 0.44), [0, 0, 2], "2.5 mm > 0.44 · 5 mm");
        assert_eq!(groups(&s, &depths, 0.55), [0, 1, 2], "2.5 mm < 0.55 · 5 mm");
    }

    #[test]
    fn pooled_blocks_are_as_deep_as_their_deepest_pixel() {
        // 2 × 2 blocks of the row: 4.0, 3.2, 5.0, 3.6 mm; the col between the first and the third
        // block is now the second block's 3.2 mm.
        let s = saddles(&row(&TWO_DENTS_AND_A_THIRD_MM), &THEIR_SEEDS, 3, 2);
        assert!((s[1] - 3.2e-3).abs() < 1e-9, "{s:?}");
        assert!((s[3 + 2] - 3.6e-3).abs() < 1e-9, "blocks 2 and 3 (from 0) touch now: {s:?}");
    }

    #[test]
    fn clusters_seeded_in_one_block_meet_at_its_depth_and_groups_are_transitive() {
        // Pixels 2 and 3 fall in one 2 × 2 block, 3.2 mm deep, seeding clusters 0 and 1; cluster 2
        // joins cluster 1 through the 3.0 mm block at pixels 4 and 5.
        let field = row(&[0.0, 0.0, 3.0, 3.2, 2.9, 3.0, 4.0, 4.0]);
        let s = saddles(&field, &[(2, 0), (3, 1), (7, 2)], 3, 2);
        assert!((s[1] - 3.2e-3).abs() < 1e-9, "{s:?}");
        assert!((s[3 + 2] - 3.0e-3).abs() < 1e-9, "{s:?}");
        assert_eq!(groups(&s, &[3.2e-3, 3.2e-3, 4.0e-3], 0.7), [0, 0, 0]);
        // 0 and 2 never meet, but each joins 1.
        let chain = [0.0, 3e-3, 0.0, 0.0, 0.0, 3e-3, 0.0, 0.0, 0.0];
        assert_eq!(groups(&chain, &[4e-3; 3], 0.5), [0, 0, 0], "0–1 and 1–2 join, so 0–2 too");
        assert_eq!(groups(&[0.0; 9], &[-1e-3; 3], 0.5), [0, 1, 2], "no saddle joins nothing");
    }

    #[test]
    fn saddles_follow_paths_around_corners_on_the_grid() {
        // 3×3: the two dents in the top corners join only through the bottom row.
        let mm = [4.0, 0.0, 4.0, 3.0, 0.0, 3.0, 2.0, 2.0, 2.0];
        let pixels = mm.iter().enumerate().filter(|(_, d)| **d > 0.0).map(|(i, d)| (i as u32, d * 1e-3)).collect();
        let field = DeformationField { width: 3, height: 3, pixels };
        let s = saddles(&field, &[(0, 0), (2, 1)], 2, 1);
        assert!((s[1] - 2.0e-3).abs() < 1e-9, "{s:?}");
    }
}
