//! Joining the pieces of one contact, an option beyond the paper
//! ([`crate::PerceptionConfig::join_pieces`]).
//!
//! The paper's DBSCAN (§III-B) counts the pieces of the region deformed by more than 3 mm. A
//! pan-head screw resting on the gel presses in with its head and its tip, a paper clip with two
//! stretches of wire, and each piece becomes a cluster, so one object reads as two. Between two
//! pieces of one object the gel stays pressed (the shank holds it down); between two objects it
//! rises towards the undeformed surface. The measure of that is the saddle, the col of the
//! deformation field δ: the highest level at which a path of pixels joins the two clusters, with δ
//! above that level all along it (topographic prominence, applied to dents).
//!
//! How deep a saddle must be depends on how far apart the clusters lie, measured in contact
//! radii. Outside a contact of radius a the gel falls off as Hertz's exterior displacement, a
//! function of r/a that decays about as a/r (Johnson, *Contact Mechanics*, §3.4; pinch's
//! renderer models it so): two objects pressed a hair apart leave a deep col between them from
//! their skirts alone, and the wider the contacts, the farther their skirts reach. A col as deep
//! across a gap of several radii can only be an object's own body holding the gel down.
//! [`PieceJoin`] asks the saddle to exceed a ratio of the deeper cluster's depth that falls with
//! the gap over the larger cluster's equivalent contact radius (from its PCA): 0.52 for clusters
//! that touch, 0.12 less per radius of gap, never under 0.40, and no join across 6 mm or more.
//! Two groups that each hold a contact wider than 4 mm in equivalent radius are never joined:
//! the pieces of one object are partial contacts, a head's bearing rim, a tip, a stretch of wire,
//! while a flat object pressed deep (a washer, a nut, a button) makes one whole contact that wide,
//! and two of them side by side leave a col as deep as any piece's.
//!
//! Those numbers were fitted to the rendered scenes of `tests/perception_render.rs` (1–4 objects
//! whose contacts lie at least 2 mm apart), 500 of seed 2024 and 500 of seed 2025: 4605 cluster
//! pairs, 634 of them pieces of one object. Where the two kinds of pair overlap, pieces of one
//! object at 0.41–0.52 of the deeper piece's depth and two objects at 0.38–0.49, 1.5–5 mm apart,
//! the contacts tell them apart: pieces of one object are the head, tip or wire of a screw or a
//! clip, at most 3.74 mm in equivalent radius over 2000 scenes (the paper clip's wire), and the
//! two objects whose col is that deep are mostly flat, 3.4–8.9 mm. The ratio alone (no join
//! across 5 mm, no radius bound) counted 498 and 497 of those 500 scenes right and 492 of seed
//! 2026; its misses there were label 9, the 1/4"-28 screw whose 12.5 mm head holds its shank
//! off the gel, with head and tip 5.2–5.8 mm apart, and pairs of flat objects pressed deep. The
//! 6 mm gap and the 4 mm radius bound came from reading those misses, so seed 2026 is no longer
//! unseen; seeds 2027 and 2028 are. The rule now counts 499, 499 and 496 of seeds 2024–2026 right,
//! and 497 and 497 of 2027 and 2028 (99.4 %; DBSCAN alone 326 and 337). One ratio at every gap,
//! 0.44 ([`PieceJoin::constant`]), counted 476 and 477 of the fitted sets right; a ratio falling
//! with the gap in millimetres rather than radii, 495, 491 and 488 (seeds 2024–2026). Tried and
//! left out: asking 0.02–0.03 less of an elongated piece whose long axis points at the other
//! (a shank at its head), one or two more scenes per 500.
//!
//! DBSCAN's deformed noise joins too ([`PieceJoin::noise_pieces`]). With three or four objects
//! pressed deep, the 5000-point truncation keeps one deformed pixel in ten or fewer, and a small
//! piece of a contact (a screw's tip, 600 pixels of which 34 were sampled) can hold no core
//! point: DBSCAN leaves it as noise, and the cluster of its object stands for the head alone.
//! The deformed noise is therefore split into pieces of points chained within eps of each other,
//! and each piece takes part in the join like a cluster, under the same rule; a piece that joins
//! no cluster stays noise, so the join never adds a cluster. On the rendered scenes this placed
//! the last four centroids of seeds 2024–2028 that were off by more than 0.5 mm (0.51–4.10 mm)
//! within 0.002 mm, measured over the whole region ([`crate::region`]), and changed one count
//! of the 2500 scenes (seed 2028: 498 right, not 497).
//!
//! The pairs are joined deepest saddle first, as a rising water level would merge the dents,
//! and a joined group is measured as one: its depth is its deepest piece's, its gap to another
//! group that of their nearest pieces. Otherwise a third cluster could join a piece far from it
//! through the saddle of that piece's near neighbour.
//!
//! The saddles come from one sweep over the deformed pixels, deepest first (in 10 µm bins), that
//! joins each pixel to its lit 4-neighbours with a union–find; the level at which the regions of
//! two clusters first meet is their saddle, found on blocks of 2 × 2 pixels. The field is on the
//! sensor's pixel grid: an image gives it directly, a point cloud through the pixels its points
//! project to (a sparse cloud leaves holes, which lower saddles and so join less). Gaps are the
//! nearest distance between the clusters' sampled points in the fingertip frame.

use crate::disjoint_sets::DisjointSets;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// When two clusters are pieces of one contact (module docs): their saddle exceeds
/// [`PieceJoin::required_ratio`]`(gap, radius)` × the deeper one's depth. The defaults are the
/// values measured in the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PieceJoin {
    /// The ratio asked of clusters that touch (gap 0); in (0, 1].
    pub ratio_at_touch: f64,
    /// How much the ratio falls per contact radius of gap (the gap over the larger cluster's
    /// equivalent contact radius, [`crate::pca::Pca3::equivalent_radius_m`]); ≥ 0.
    pub ratio_drop_per_radius: f64,
    /// The ratio never falls below this; in (0, `ratio_at_touch`].
    pub min_ratio: f64,
    /// Clusters this far apart or farther are never joined, metres; > 0 (may be infinite).
    pub max_gap_m: f64,
    /// Two groups that each hold a contact wider than this (equivalent contact radius) are two
    /// objects, metres; > 0 (may be infinite). The pieces of one object are partial contacts,
    /// a head's rim, a tip, a stretch of wire; a whole flat contact this wide is one piece.
    pub max_piece_radius_m: f64,
    /// Whether DBSCAN's deformed noise takes part in the join beside the clusters, in pieces of
    /// points chained within eps of each other. A piece of a contact that the 5000-point sample
    /// left too sparse to hold a core point (a screw's tip, a stretch of wire) is then joined to
    /// its object like any cluster; a noise piece that joins no cluster stays noise, so the
    /// count of clusters never grows.
    pub noise_pieces: bool,
}

impl Default for PieceJoin {
    fn default() -> Self {
        Self {
            ratio_at_touch: 0.52,
            ratio_drop_per_radius: 0.12,
            min_ratio: 0.40,
            max_gap_m: 0.006,
            max_piece_radius_m: 0.004,
            noise_pieces: true,
        }
    }
}

impl PieceJoin {
    /// One ratio at every gap: the rule of a single saddle ratio.
    pub fn constant(ratio: f64) -> Self {
        Self {
            ratio_at_touch: ratio,
            ratio_drop_per_radius: 0.0,
            min_ratio: ratio,
            max_gap_m: f64::INFINITY,
            max_piece_radius_m: f64::INFINITY,
            noise_pieces: false,
        }
    }

    /// The fraction of the deeper cluster's depth that the saddle must exceed for clusters
    /// `gap_m` apart, the larger of them `radius_m` in equivalent contact radius; None where
    /// they are too far apart to join.
    pub fn required_ratio(&self, gap_m: f64, radius_m: f64) -> Option<f64> {
        if gap_m.is_nan() || gap_m >= self.max_gap_m {
            return None;
        }
        let radii = gap_m / radius_m.max(f64::MIN_POSITIVE);
        Some((self.ratio_at_touch - self.ratio_drop_per_radius * radii).max(self.min_ratio))
    }

    /// Whether two contacts of these equivalent radii are both wider than `max_piece_radius_m`,
    /// and so two objects that never join, metres.
    pub fn both_whole_contacts(&self, radius_a_m: f32, radius_b_m: f32) -> bool {
        f64::from(radius_a_m.min(radius_b_m)) > self.max_piece_radius_m
    }

    /// The first field out of its range, and what the range is.
    pub fn invalid_field(&self) -> Option<(&'static str, &'static str)> {
        if !(self.ratio_at_touch > 0.0 && self.ratio_at_touch <= 1.0) {
            return Some(("ratio_at_touch", "must be in (0, 1] (a fraction of the deeper cluster's depth)"));
        }
        if !(self.ratio_drop_per_radius.is_finite() && self.ratio_drop_per_radius >= 0.0) {
            return Some(("ratio_drop_per_radius", "must be finite and ≥ 0 (per contact radius of gap)"));
        }
        if !(self.min_ratio > 0.0 && self.min_ratio <= self.ratio_at_touch) {
            return Some(("min_ratio", "must be in (0, ratio_at_touch]"));
        }
        if self.max_gap_m.is_nan() || self.max_gap_m <= 0.0 {
            return Some(("max_gap_m", "must be > 0 m (it may be inf)"));
        }
        if self.max_piece_radius_m.is_nan() || self.max_piece_radius_m <= 0.0 {
            return Some(("max_piece_radius_m", "must be > 0 m (it may be inf)"));
        }
        None
    }
}

/// δ on blocks of `pool` × `pool` sensor pixels (the blocks at the right and bottom edges may be
/// smaller), each as deep as its deepest pixel, for the blocks deeper than a floor: the lowest
/// saddle that could join two clusters.
///
/// Why blocks: the sweep of [`saddles`] visits the field in the order of depth, not of memory,
/// and 1/pool² of the pixels keeps its working set in cache. On the rendered presses of
/// `pinch bench perception` the p95 frame took 15.8 ms with single pixels, 4.6–6.4 ms with
/// 2 × 2 blocks and 3.5 ms with 4 × 4 (before the field was built dense); on the 500 scenes of
/// `tests/perception_render.rs` they counted 479, 476 and 471 right (with one saddle ratio,
/// 0.44, for every pair, as the join was then). A 2 × 2 block of the DenseTact's 640 × 640
/// pixels, about 0.1 mm across, raises a saddle only by what δ changes within it, and joins no
/// two contacts that lie farther apart than a block.
pub(crate) struct DeformationField {
    /// Blocks per row, the border included: the blocks lie in a frame one block wide that is
    /// never in the field, so that every block of the image has four neighbours.
    stride: usize,
    pool: usize,
    image_width: usize,
    floor_m: f32,
    /// Each block's deepest δ above the floor, metres; −∞ where none is.
    depth_m: Vec<f32>,
}

impl DeformationField {
    /// An empty field over an image of `image_width` × `image_height` pixels.
    pub fn new(image_width: usize, image_height: usize, pool: usize, floor_m: f32) -> Self {
        let pool = pool.max(1);
        let (width, height) = (image_width.div_ceil(pool), image_height.div_ceil(pool));
        let stride = width + 2;
        Self { stride, pool, image_width, floor_m, depth_m: vec![f32::NEG_INFINITY; stride * (height + 2)] }
    }

    /// The block of pixel index v·image_width + u.
    fn block_of(&self, pixel: u32) -> usize {
        let (u, v) = (pixel as usize % self.image_width, pixel as usize / self.image_width);
        (v / self.pool + 1) * self.stride + u / self.pool + 1
    }

    /// Adds δ at a pixel (v·image_width + u); the deepest reading of a block counts, and none at
    /// or below the floor (NaN neither).
    pub fn add(&mut self, pixel: u32, delta_m: f32) {
        if delta_m > self.floor_m {
            let block = self.block_of(pixel);
            self.depth_m[block] = self.depth_m[block].max(delta_m);
        }
    }

    /// Adds image row `v` of δ = r₀ − r, one pixel per element of `r` and `r0`.
    pub fn add_row(&mut self, v: usize, r: &[f32], r0: &[f32]) {
        let row = &mut self.depth_m[(v / self.pool + 1) * self.stride + 1..][..self.stride - 2];
        for (u, (r, r0)) in r.iter().zip(r0).enumerate() {
            // Most pixels of a frame are dented less than the floor: for them this test is all.
            let delta = r0 - r;
            if delta > self.floor_m {
                let block = &mut row[u / self.pool];
                *block = block.max(delta);
            }
        }
    }
}

/// The level below which no two of the clusters can join under `rule`, metres, or None when no
/// two can join at all: `min_ratio` × the deeper depth of the shallowest pair that lies nearer
/// than `max_gap_m` (`gap_m(a, b)`) and is not two contacts wider than `max_piece_radius_m`.
/// Every join of two groups passes through such a pair, their nearest clusters, of which one
/// lies in a group no wider than the bound, and asks its saddle to exceed `min_ratio` × the
/// joined depth, no less than that pair's deeper depth. So the saddles need only the field above
/// this level, and none when it is None. `gap_m` is asked only for pairs that could lower it.
pub(crate) fn join_floor(
    depths_m: &[f32],
    radii_m: &[f32],
    rule: &PieceJoin,
    mut gap_m: impl FnMut(usize, usize) -> f32,
) -> Option<f32> {
    let n = depths_m.len();
    let mut shallowest: Option<f32> = None;
    for a in 0..n {
        for b in a + 1..n {
            let deeper = depths_m[a].max(depths_m[b]);
            if rule.both_whole_contacts(radii_m[a], radii_m[b]) || shallowest.is_some_and(|s| deeper >= s) {
                continue;
            }
            if f64::from(gap_m(a, b)) < rule.max_gap_m {
                shallowest = Some(deeper);
            }
        }
    }
    shallowest.map(|depth| (rule.min_ratio as f32 * depth).max(0.0))
}

/// For every pair of the `cluster_count` clusters, the saddle δ between them in metres, 0 where
/// they never meet above the field's floor: an n × n matrix, row-major, of which only the entries
/// (a, b) with a < b are set. `seeds` gives each cluster's pixels (v·image_width + u).
pub(crate) fn saddles(field: &DeformationField, seeds: &[(u32, usize)], cluster_count: usize) -> Vec<f32> {
    let blocks: Vec<(u32, f32)> =
        field.depth_m.iter().enumerate().filter(|(_, d)| d.is_finite()).map(|(b, &d)| (b as u32, d)).collect();
    // A block's slot is its place in the sweep, so the blocks swept before it are the lower slots.
    let swept: Vec<(u32, f32)> = deepest_first(&blocks).into_iter().map(|i| blocks[i]).collect();
    // The dense block → slot table is one pass of the field's size, cheaper than hashing every
    // deformed block four times.
    let mut slot_of = vec![u32::MAX; field.depth_m.len()];
    for (slot, &(block, _)) in swept.iter().enumerate() {
        slot_of[block as usize] = slot as u32;
    }
    // The clusters seeded in each region, a bit set per slot, kept up to date at the regions' roots.
    let mut seeded = ClusterSets::new(swept.len(), cluster_count);
    for &(pixel, cluster) in seeds {
        if let Some(&slot) = slot_of.get(field.block_of(pixel)).filter(|&&s| s != u32::MAX) {
            seeded.insert(slot as usize, cluster);
        }
    }
    let mut sets = DisjointSets::new(swept.len());
    let mut saddle = vec![0f32; cluster_count * cluster_count];
    let stride = field.stride;
    for (slot, &(block, level)) in swept.iter().enumerate() {
        // Clusters seeded in one block (or, from a cloud, one pixel) meet at its own level.
        seeded.for_each_pair(slot, slot, |i, j| meet(&mut saddle, cluster_count, i, j, level));
        let block = block as usize;
        for neighbour in [block - 1, block + 1, block - stride, block + stride] {
            // Not in the field (u32::MAX), or not swept yet.
            let other = slot_of[neighbour] as usize;
            if other >= slot {
                continue;
            }
            let (a, b) = (sets.find(slot), sets.find(other));
            if a == b {
                continue;
            }
            seeded.for_each_pair(a, b, |i, j| meet(&mut saddle, cluster_count, i, j, level));
            if let Some((root, child)) = sets.union(a, b) {
                seeded.absorb(root, child);
            }
        }
    }
    saddle
}

/// A set of cluster numbers per slot, as bits: `words` u64 per slot.
struct ClusterSets {
    words: usize,
    bits: Vec<u64>,
}

impl ClusterSets {
    fn new(slots: usize, cluster_count: usize) -> Self {
        let words = cluster_count.div_ceil(64).max(1);
        Self { words, bits: vec![0; slots * words] }
    }

    fn of(&self, slot: usize) -> &[u64] {
        &self.bits[slot * self.words..][..self.words]
    }

    fn insert(&mut self, slot: usize, cluster: usize) {
        self.bits[slot * self.words + cluster / 64] |= 1 << (cluster % 64);
    }

    /// Adds the clusters of `child` to `root`.
    fn absorb(&mut self, root: usize, child: usize) {
        for w in 0..self.words {
            self.bits[root * self.words + w] |= self.bits[child * self.words + w];
        }
    }

    /// Calls `f(i, j)` for every cluster i of slot `a` and j of slot `b`, i ≠ j (each unordered
    /// pair of one slot twice, which [`meet`] takes as once).
    fn for_each_pair(&self, a: usize, b: usize, mut f: impl FnMut(usize, usize)) {
        let (xs, ys) = (self.of(a), self.of(b));
        if xs.iter().all(|&w| w == 0) || ys.iter().all(|&w| w == 0) {
            return;
        }
        for i in members(xs) {
            for j in members(ys) {
                if i != j {
                    f(i, j);
                }
            }
        }
    }
}

/// The set bits of a bit set, ascending.
fn members(words: &[u64]) -> impl Iterator<Item = usize> + '_ {
    words.iter().enumerate().flat_map(|(w, &word)| {
        std::iter::successors((word != 0).then_some(word), |&rest| Some(rest & (rest - 1)).filter(|&r| r != 0))
            .map(move |rest| w * 64 + rest.trailing_zeros() as usize)
    })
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

/// Groups the clusters (each cluster's group, numbered by its lowest-indexed cluster): the
/// pairs are taken deepest saddle first, as the regions of a rising water level would meet, and
/// two groups join when their saddle passes `rule` for the deepest and widest of their clusters
/// (`depths_m`, `radii_m`: equivalent contact radii) and the gap between their nearest clusters.
/// `gap_m(a, b)` measures clusters a and b; it is asked only for pairs whose saddle could pass
/// at some gap, and may be asked again for the same pair (the caller keeps what it measured).
/// Two groups that each hold a cluster wider than `max_piece_radius_m` never join.
/// A pair refused is not asked again: a join only deepens, widens and brings
/// groups closer, which asks more of a saddle, except that a pair refused for lying
/// `max_gap_m` apart is not retried when a join brings its groups nearer (later, shallower
/// pairs of the same groups are).
pub(crate) fn groups(
    saddle: &[f32],
    depths_m: &[f32],
    radii_m: &[f32],
    rule: &PieceJoin,
    mut gap_m: impl FnMut(usize, usize) -> f32,
) -> Vec<usize> {
    let n = depths_m.len();
    let mut pairs: Vec<(usize, usize)> =
        (0..n).flat_map(|a| (a + 1..n).map(move |b| (a, b))).filter(|&(a, b)| saddle[a * n + b] > 0.0).collect();
    // Stable: pairs of equal saddle keep their index order.
    pairs.sort_by(|p, q| saddle[q.0 * n + q.1].total_cmp(&saddle[p.0 * n + p.1]));
    let mut group: Vec<usize> = (0..n).collect();
    for (a, b) in pairs {
        let (ga, gb) = (group[a], group[b]);
        if ga == gb {
            continue;
        }
        let members = |g: usize| -> Vec<usize> { (0..n).filter(|&k| group[k] == g).collect() };
        let (xs, ys) = (members(ga), members(gb));
        let depth = xs.iter().chain(&ys).map(|&k| depths_m[k]).fold(f32::NEG_INFINITY, f32::max);
        let level = saddle[a * n + b];
        let widest = |group: &[usize]| group.iter().map(|&k| radii_m[k]).fold(0.0, f32::max);
        let (widest_x, widest_y) = (widest(&xs), widest(&ys));
        if f64::from(level) <= rule.min_ratio * f64::from(depth) || rule.both_whole_contacts(widest_x, widest_y) {
            continue;
        }
        let gap = xs
            .iter()
            .flat_map(|&i| ys.iter().map(move |&j| (i, j)))
            .fold(f32::INFINITY, |g, (i, j)| g.min(gap_m(i, j)));
        let ratio = rule.required_ratio(f64::from(gap), f64::from(widest_x.max(widest_y)));
        if ratio.is_some_and(|ratio| f64::from(level) > ratio * f64::from(depth)) {
            let (keep, gone) = (ga.min(gb), ga.max(gb));
            group.iter_mut().filter(|g| **g == gone).for_each(|g| *g = keep);
        }
    }
    group
}

/// The smallest distance between a point of `a` and one of `b`, metres (∞ when either is empty).
/// Both are ordered along the line between their centroids, `a` is visited from its end facing
/// `b`, and a pair is measured only while that line's projections alone cannot rule it out (a
/// window of `b` found by binary search). Exact (up to f32 rounding in the projections), and for
/// two clusters side by side it measures little more than their facing rims. (A k-d tree crate
/// would do as well; the clusters are at most a few thousand points.)
pub(crate) fn nearest_distance_m(a: &[Point3<f32>], b: &[Point3<f32>]) -> f32 {
    let centroid =
        |points: &[Point3<f32>]| points.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / points.len() as f32;
    if a.is_empty() || b.is_empty() {
        return f32::INFINITY;
    }
    let axis = (centroid(b) - centroid(a)).try_normalize(f32::EPSILON).unwrap_or_else(Vector3::x);
    let along = |points: &[Point3<f32>]| {
        let mut projected: Vec<(f32, usize)> = points.iter().map(|p| p.coords.dot(&axis)).zip(0..).collect();
        radsort::sort_by_key(&mut projected, |p| p.0);
        projected
    };
    let (from_a, from_b) = (along(a), along(b));
    let mut best = f32::INFINITY;
    // a from its end nearest b; |p − q| ≥ |q·axis − p·axis|, so only the points of b within
    // `best` of p along the axis can be nearer.
    for &(pa, i) in from_a.iter().rev() {
        if from_b[0].0 - pa >= best {
            break;
        }
        let first = from_b.partition_point(|&(qb, _)| qb <= pa - best);
        for &(qb, j) in &from_b[first..] {
            if qb - pa >= best {
                break;
            }
            best = best.min((a[i] - b[j]).norm());
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A field of `width` × `height` pixels with the given δ in mm, on blocks of `pool` pixels;
    /// every pixel above 0 is in it.
    fn field(mm: &[f32], width: usize, height: usize, pool: usize) -> DeformationField {
        let mut field = DeformationField::new(width, height, pool, 0.0);
        mm.iter().enumerate().for_each(|(i, d)| field.add(i as u32, d * 1e-3));
        field
    }

    /// A 1-D row of pixels (height 1).
    fn row(mm: &[f32], pool: usize) -> DeformationField {
        field(mm, mm.len(), 1, pool)
    }

    /// Dents of 4 and 5 mm (clusters 0 and 1) joined through a 2.5 mm col, and a third dent
    /// (cluster 2) cut off by a gap.
    const TWO_DENTS_AND_A_THIRD_MM: [f32; 8] = [4.0, 3.5, 2.5, 3.2, 5.0, 3.0, 0.0, 3.6];
    const THEIR_SEEDS: [(u32, usize); 3] = [(0, 0), (4, 1), (7, 2)];

    #[test]
    fn the_saddle_is_the_highest_level_that_joins_two_dents() {
        let s = saddles(&row(&TWO_DENTS_AND_A_THIRD_MM, 1), &THEIR_SEEDS, 3);
        assert!((s[1] - 2.5e-3).abs() < 1e-9, "clusters 0 and 1 meet at the col: {s:?}");
        assert_eq!(s[2], 0.0, "cluster 2 never meets cluster 0");
        assert_eq!(s[3 + 2], 0.0, "nor cluster 1");
    }

    #[test]
    fn dents_join_when_the_saddle_is_deep_against_the_deeper_dent() {
        let s = saddles(&row(&TWO_DENTS_AND_A_THIRD_MM, 1), &THEIR_SEEDS, 3);
        let depths = [4.0e-3, 5.0e-3, 3.6e-3];
        let apart = |_: usize, _: usize| 1e-3;
        assert_eq!(
            groups(&s, &depths, &[2e-3; 3], &PieceJoin::constant(0.44), apart),
            [0, 0, 2],
            "2.5 mm > 0.44 · 5 mm"
        );
        assert_eq!(
            groups(&s, &depths, &[2e-3; 3], &PieceJoin::constant(0.55), apart),
            [0, 1, 2],
            "2.5 mm < 0.55 · 5 mm"
        );
    }

    #[test]
    fn pooled_blocks_are_as_deep_as_their_deepest_pixel() {
        // 2 × 2 blocks of the row: 4.0, 3.2, 5.0, 3.6 mm; the col between the first and the third
        // block is now the second block's 3.2 mm.
        let s = saddles(&row(&TWO_DENTS_AND_A_THIRD_MM, 2), &THEIR_SEEDS, 3);
        assert!((s[1] - 3.2e-3).abs() < 1e-9, "{s:?}");
        assert!((s[3 + 2] - 3.6e-3).abs() < 1e-9, "blocks 2 and 3 (from 0) touch now: {s:?}");
    }

    #[test]
    fn clusters_seeded_in_one_block_meet_at_its_depth_and_groups_are_transitive() {
        // Pixels 2 and 3 fall in one 2 × 2 block, 3.2 mm deep, seeding clusters 0 and 1; cluster 2
        // joins cluster 1 through the 3.0 mm block at pixels 4 and 5.
        let field = row(&[0.0, 0.0, 3.0, 3.2, 2.9, 3.0, 4.0, 4.0], 2);
        let s = saddles(&field, &[(2, 0), (3, 1), (7, 2)], 3);
        assert!((s[1] - 3.2e-3).abs() < 1e-9, "{s:?}");
        assert!((s[3 + 2] - 3.0e-3).abs() < 1e-9, "{s:?}");
        let (rule, apart) = (PieceJoin::constant(0.7), |_: usize, _: usize| 1e-3);
        assert_eq!(groups(&s, &[3.2e-3, 3.2e-3, 4.0e-3], &[2e-3; 3], &rule, apart), [0, 0, 0]);
        // 0 and 2 never meet, but each joins 1.
        let chain = [0.0, 3e-3, 0.0, 0.0, 0.0, 3e-3, 0.0, 0.0, 0.0];
        let half = PieceJoin::constant(0.5);
        assert_eq!(groups(&chain, &[4e-3; 3], &[2e-3; 3], &half, apart), [0, 0, 0], "0–1 and 1–2 join, so 0–2 too");
        assert_eq!(groups(&[0.0; 9], &[-1e-3; 3], &[2e-3; 3], &half, apart), [0, 1, 2], "no saddle joins nothing");
    }

    #[test]
    fn the_ratio_asked_falls_with_the_gap_and_ends_at_the_widest_gap() {
        let rule = PieceJoin::default();
        let at = |mm: f64| rule.required_ratio(mm * 1e-3, 4e-3);
        assert!((at(0.0).unwrap() - 0.52).abs() < 1e-12);
        assert!((at(2.0).unwrap() - 0.46).abs() < 1e-12, "half a contact radius apart");
        assert_eq!(at(4.5), Some(0.40), "never below min_ratio");
        assert_eq!(at(5.5), Some(0.40), "the 1/4\"-28's head and tip lie up to 5.8 mm apart");
        assert_eq!(at(6.0), None, "6 mm apart: never one contact");
        // A 2.15 mm saddle under 4.5 mm dents of 3.9 mm radius: 0.478 of the depth, enough 3 mm
        // apart (0.43 asked), not 1 mm apart (0.49 asked).
        let s = [0.0, 2.15e-3, 0.0, 0.0];
        let wide = [3.9e-3; 2];
        assert_eq!(groups(&s, &[4.5e-3; 2], &wide, &rule, |_, _| 3e-3), [0, 0]);
        assert_eq!(groups(&s, &[4.5e-3; 2], &wide, &rule, |_, _| 1e-3), [0, 1]);
        // 2 mm under them, 3 mm apart: pieces of 1 mm radius join (0.40 asked); a piece beside a
        // contact of 6 mm radius, whose skirt reaches farther, does not (0.46 asked).
        let s = [0.0, 2.0e-3, 0.0, 0.0];
        assert_eq!(groups(&s, &[4.5e-3; 2], &[1e-3; 2], &rule, |_, _| 3e-3), [0, 0]);
        assert_eq!(groups(&s, &[4.5e-3; 2], &[6e-3, 1e-3], &rule, |_, _| 3e-3), [0, 1]);
        let unbounded = PieceJoin { max_piece_radius_m: f64::INFINITY, ..rule };
        assert_eq!(groups(&s, &[4.5e-3; 2], &[6e-3; 2], &unbounded, |_, _| 3e-3), [0, 1], "by the ratio alone");
    }

    #[test]
    fn two_wide_contacts_never_join_but_a_wide_one_takes_a_narrow_piece() {
        // A 2.8 mm saddle under 5 mm dents 1 mm apart: 0.56 of the depth, more than any gap asks.
        let (s, depths, apart) = ([0.0, 2.8e-3, 0.0, 0.0], [5e-3; 2], |_: usize, _: usize| 1e-3);
        let rule = PieceJoin::default();
        assert_eq!(groups(&s, &depths, &[4.5e-3, 4.2e-3], &rule, apart), [0, 1], "two flat contacts side by side");
        assert_eq!(groups(&s, &depths, &[4.5e-3, 2e-3], &rule, apart), [0, 0], "a head and the tip beside it");
        let unbounded = PieceJoin { max_piece_radius_m: f64::INFINITY, ..rule };
        assert_eq!(groups(&s, &depths, &[4.5e-3, 4.2e-3], &unbounded, apart), [0, 0]);
    }

    #[test]
    fn the_floor_is_that_of_the_shallowest_pair_that_could_join() {
        let rule = PieceJoin::default();
        let depths = [5e-3, 4e-3, 3.5e-3];
        // 0–1 and 1–2 lie 2 mm apart, 0–2 8 mm: the shallowest pair that can join is 1–2.
        let gaps = |a: usize, b: usize| if (a, b) == (0, 2) { 8e-3 } else { 2e-3 };
        assert_eq!(join_floor(&depths, &[2e-3; 3], &rule, gaps), Some(0.40 * 4e-3));
        // With 1 and 2 both wide contacts, only 0–1 is left.
        assert_eq!(join_floor(&depths, &[2e-3, 5e-3, 5e-3], &rule, gaps), Some(0.40 * 5e-3));
        assert_eq!(join_floor(&depths, &[2e-3; 3], &rule, |_, _| 7e-3), None, "all too far apart");
        assert_eq!(join_floor(&depths, &[5e-3; 3], &rule, gaps), None, "all wide");
    }

    #[test]
    fn a_joined_group_meets_others_at_its_nearest_piece_and_deepest_depth() {
        // Clusters 0 and 1 are pieces (2.5 mm saddle, 1 mm apart); 2 meets both at 2.4 mm
        // through them. 2 lies 4 mm from 0, where 2.4 mm would pass (0.40 · 5.4 mm = 2.16 mm),
        // but 1 mm from 1, where the rule asks 0.46 · 5.4 mm = 2.48 mm (contacts of 2 mm
        // radius): 2 stays apart.
        let n = 3;
        let mut s = vec![0.0; n * n];
        (s[1], s[2], s[n + 2]) = (2.5e-3, 2.4e-3, 2.4e-3);
        let gaps = |a: usize, b: usize| match (a, b) {
            (0, 1) => 1e-3,
            (0, 2) => 4e-3,
            _ => 1e-3,
        };
        let depths = [3.9e-3, 3.8e-3, 5.4e-3];
        assert_eq!(groups(&s, &depths, &[2e-3; 3], &PieceJoin::default(), gaps), [0, 0, 2]);
        let far = |a: usize, b: usize| if (a, b) == (0, 1) { 1e-3 } else { 4e-3 };
        assert_eq!(groups(&s, &depths, &[2e-3; 3], &PieceJoin::default(), far), [0, 0, 0], "4 mm from both: joins");
    }

    #[test]
    fn the_nearest_distance_between_point_sets_is_exact() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut blob = |n: usize, at: [f32; 3], spread: f32| -> Vec<Point3<f32>> {
            (0..n).map(|_| Point3::from(at).map(|c| c + rng.random_range(-spread..spread))).collect()
        };
        for (a, b) in [
            (blob(300, [0.0, 0.0, 0.0], 2e-3), blob(200, [5e-3, 1e-3, 0.0], 2e-3)),
            (blob(100, [0.0, 0.0, 0.0], 3e-3), blob(150, [1e-3, 0.0, 0.0], 3e-3)),
            (blob(50, [0.0, 0.0, 0.0], 1e-3), blob(60, [0.0, 0.0, 0.0], 1e-3)),
            // A small cluster at the rim of a large one, whose projections overlap it.
            (blob(2000, [0.0, 0.0, 0.0], 4e-3), blob(80, [4.2e-3, 0.0, 0.0], 3e-4)),
        ] {
            let brute = a.iter().flat_map(|p| b.iter().map(move |q| (p - q).norm())).fold(f32::INFINITY, f32::min);
            assert_eq!(nearest_distance_m(&a, &b), brute);
        }
        assert_eq!(nearest_distance_m(&[], &[Point3::origin()]), f32::INFINITY);
    }

    #[test]
    fn bad_rules_name_their_field() {
        let bad = [
            PieceJoin { ratio_at_touch: 1.5, ..PieceJoin::default() },
            PieceJoin { ratio_drop_per_radius: -1.0, ..PieceJoin::default() },
            PieceJoin { min_ratio: 0.6, ..PieceJoin::default() },
            PieceJoin { max_gap_m: f64::NAN, ..PieceJoin::default() },
            PieceJoin { max_piece_radius_m: 0.0, ..PieceJoin::default() },
        ];
        let names: Vec<_> = bad.iter().map(|r| r.invalid_field().unwrap().0).collect();
        assert_eq!(names, ["ratio_at_touch", "ratio_drop_per_radius", "min_ratio", "max_gap_m", "max_piece_radius_m"]);
        assert_eq!(PieceJoin::default().invalid_field(), None);
        assert_eq!(PieceJoin::constant(0.44).invalid_field(), None);
    }

    #[test]
    fn a_field_built_by_rows_equals_one_built_by_pixels() {
        // 5 × 4 pixels on 2 × 2 blocks (the last column and row of blocks are cut), with NaN
        // where the reference has no reading.
        let (width, height) = (5, 4);
        let r0: Vec<f32> = (0..width * height).map(|i| if i == 7 { f32::NAN } else { 0.016 }).collect();
        let r: Vec<f32> = (0..width * height).map(|i| 0.016 - (i % 7) as f32 * 1e-3).collect();
        let mut by_rows = DeformationField::new(width, height, 2, 2.5e-3);
        let mut by_pixels = DeformationField::new(width, height, 2, 2.5e-3);
        for v in 0..height {
            by_rows.add_row(v, &r[v * width..][..width], &r0[v * width..][..width]);
        }
        for i in 0..width * height {
            by_pixels.add(i as u32, r0[i] - r[i]);
        }
        assert_eq!(by_rows.depth_m, by_pixels.depth_m);
        let kept = by_rows.depth_m.iter().filter(|d| d.is_finite()).count();
        assert!(kept > 0 && by_rows.depth_m.iter().all(|&d| !d.is_finite() || d > 2.5e-3), "{:?}", by_rows.depth_m);
    }

    #[test]
    fn saddles_follow_paths_around_corners_on_the_grid() {
        // 3×3: the two dents in the top corners join only through the bottom row.
        let mm = [4.0, 0.0, 4.0, 3.0, 0.0, 3.0, 2.0, 2.0, 2.0];
        let s = saddles(&field(&mm, 3, 3, 1), &[(0, 0), (2, 1)], 2);
        assert!((s[1] - 2.0e-3).abs() < 1e-9, "{s:?}");
    }
}
