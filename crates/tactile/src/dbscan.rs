//! DBSCAN, exactly as Ester, Kriegel, Sander and Xu define it (KDD 1996), on 3-D points.
//!
//! A point is a *core point* when at least `min_samples` points, itself included, lie within
//! distance `eps` of it (distance ≤ eps, Euclidean). Clusters are the connected components of the
//! core points under "within eps"; a non-core point within eps of a core point is a *border
//! point* of that core point's cluster; every other point is noise. These are also the semantics
//! of scikit-learn's `DBSCAN(eps, min_samples)`.
//!
//! The definition leaves one thing open: a border point within eps of core points of two
//! clusters belongs to either. We resolve it as scikit-learn does, so that our labels equal its
//! labels point for point: clusters are numbered in the order of their lowest-indexed core point,
//! and a contested border point joins the lowest-numbered of its clusters.
//!
//! Speed comes from a uniform grid (Gunawan's grid DBSCAN, 2013, in 3-D), in two sizes:
//!
//! - **Cells** of side slightly over eps, for the neighbour searches: every point within eps of a
//!   point of a cell lies in the 3×3×3 cells around it, that is in nine rows of three cells, each a
//!   contiguous range of the points sorted by cell. The nine ranges are found once per cell, by two
//!   lookups each in the counting sort's own table, and serve every pass.
//! - **Octants**, the eight half-size sub-cells of a cell, for the clusters: an octant's diagonal is
//!   under eps, so an octant holding `min_samples` points makes all of them core points without a
//!   distance test, and all core points of an octant are in one cluster. Clusters are merged with
//!   a union-find over octants, first within each cell, then between each cell's components and
//!   those of its neighbours; on a dense cloud a cell is one component, and two neighbouring cells
//!   cost one comparison of roots.
//!
//! Distances are compared squared in `f64`, `dx² + dy² + dz² ≤ eps²`, the same arithmetic as
//! scikit-learn's k-d tree, so that ties at exactly eps fall the same way. The core-point test,
//! most of the time, is also compiled for AVX2 and chosen at run time (`multiversion`); it does
//! the same f64 arithmetic on four lanes instead of two.

use crate::disjoint_sets::DisjointSets;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::ops::Range;
use thiserror::Error;

/// The two parameters of DBSCAN; the defaults are perception's (eps 1 mm, 30 samples).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DbscanParams {
    /// Neighbourhood radius, metres.
    pub eps_m: f64,
    /// Points within eps, the point itself included, that make a core point.
    pub min_samples: usize,
}

/// Why DBSCAN refused its input.
#[derive(Debug, Error, PartialEq)]
pub enum DbscanError {
    #[error("DBSCAN eps must be finite and > 0 metres, got {0}")]
    BadEps(f64),
    #[error("DBSCAN min_samples must be at least 1, got 0")]
    ZeroMinSamples,
    #[error("point {index} is not finite: {point:?}")]
    NonFinitePoint { index: usize, point: [f32; 3] },
    #[error(
        "eps {eps_m} m is too small for a cloud {extent_m} m across: the grid would need more than 2^31 cells per axis"
    )]
    GridTooFine { eps_m: f64, extent_m: f64 },
}

/// The result of DBSCAN: one label per input point, in input order.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Clustering {
    /// `Some(k)` for a point of cluster `k` (0-based, in the order of each cluster's
    /// lowest-indexed core point), `None` for noise.
    pub labels: Vec<Option<u32>>,
    /// Whether each point is a core point.
    pub is_core: Vec<bool>,
    /// Number of clusters.
    pub cluster_count: usize,
}

impl Clustering {
    /// The point indices of each cluster, ascending, in cluster order.
    pub fn members(&self) -> Vec<Vec<u32>> {
        let mut members = vec![Vec::new(); self.cluster_count];
        for (i, label) in self.labels.iter().enumerate() {
            if let Some(k) = label {
                members[*k as usize].push(i as u32);
            }
        }
        members
    }

    /// The labels as scikit-learn writes them: cluster number, or −1 for noise.
    pub fn sklearn_labels(&self) -> Vec<i64> {
        self.labels.iter().map(|l| l.map_or(-1, i64::from)).collect()
    }
}

impl Default for DbscanParams {
    fn default() -> Self {
        Self { eps_m: 0.001, min_samples: 30 }
    }
}

impl DbscanParams {
    pub fn validate(&self) -> Result<(), DbscanError> {
        if !(self.eps_m.is_finite() && self.eps_m > 0.0) {
            return Err(DbscanError::BadEps(self.eps_m));
        }
        if self.min_samples == 0 {
            return Err(DbscanError::ZeroMinSamples);
        }
        Ok(())
    }
}

/// Runs DBSCAN on `points`.
pub fn dbscan(points: &[Point3<f32>], params: &DbscanParams) -> Result<Clustering, DbscanError> {
    params.validate()?;
    if let Some(index) = points.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        let p = points[index];
        return Err(DbscanError::NonFinitePoint { index, point: [p.x, p.y, p.z] });
    }
    if points.is_empty() {
        return Ok(Clustering::default());
    }
    let grid = Grid::build(points, params.eps_m)?;
    let near = Neighbourhoods::of(&grid);
    let sorted_core = core_flags(&grid, &near, params.min_samples);
    let core_cells: Vec<bool> =
        (0..grid.cell_count()).map(|c| sorted_core[grid.points_of_cell(c)].contains(&true)).collect();
    let mut sets = DisjointSets::new(grid.octant_count());
    grid.merge_core_octants(&near, &sorted_core, &core_cells, &mut sets);
    Ok(grid.label(&near, &sorted_core, &core_cells, &mut sets))
}

/// [`Grid::core_points`], compiled also for AVX2 and chosen at run time: its neighbour counts are
/// most of DBSCAN's time, and four f64 lanes count twice as many points a step as SSE2's two.
/// Every version does the same IEEE f64 arithmetic (Rust never fuses a multiply and an add on
/// its own), so all find the same core points.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn core_flags(grid: &Grid, near: &Neighbourhoods, min_samples: usize) -> Vec<bool> {
    grid.core_points(near, min_samples)
}

/// Margin that keeps a cell's side above eps, and an octant's diagonal under eps, despite the
/// rounding of cell coordinates (about 1e-16 of them, so up to 1e-7 cells on the largest grid).
const CELL_GROW: f64 = 1.0 + 1e-6;
/// The grid is indexed by a table over all its cells while it has at most this many cells, or 16
/// per point; beyond, by binary search over its non-empty cells.
const DENSE_TABLE_LIMIT: u64 = 1 << 20;
/// Half-cell coordinates must fit in u32.
const MAX_CELLS_PER_AXIS: f64 = (1u64 << 31) as f64;

/// The nine (dy, dz) row offsets around a cell, nearest first, so that neighbour counts reach
/// `min_samples` early.
const ROWS_NEAREST_FIRST: [(i64, i64); 9] =
    [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)];

/// A non-empty grid cell: its integer coordinates and where its points and octants start.
#[derive(Debug, Clone, Copy)]
struct Cell {
    key: [i64; 3],
    /// First sorted point.
    start: u32,
    /// First octant ordinal.
    first_octant: u32,
}

enum CellIndex {
    /// `point_start[l]`: the first sorted point whose cell has linear index `(z · ny + y) · nx + x`
    /// at least `l`, one entry per grid cell plus one, so that a run of cells along x is a range
    /// of points found by two lookups. It is the counting sort's own bucket table.
    Dense { dims: [i64; 3], point_start: Vec<u32> },
    /// Cells sorted by `(z, y, x)`; rows found by binary search.
    Sparse,
}

/// Points sorted by cell, then octant within the cell; cells sorted by `(z, y, x)`, so that a run
/// of cells along x is a contiguous range of points.
struct Grid {
    eps2: f64,
    inv_side: f64,
    origin: [f64; 3],
    /// Point coordinates in sorted order, one array per axis so that distance loops vectorise.
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    /// Original index of each sorted point.
    order: Vec<u32>,
    /// Cell ordinal of each sorted point.
    cell_of: Vec<u32>,
    /// Non-empty cells plus a sentinel (its `start` is the point count, `first_octant` the
    /// octant count).
    cells: Vec<Cell>,
    /// First sorted point of each non-empty octant, plus the point count.
    octant_start: Vec<u32>,
    /// Each octant's place in its cell: bit a set for the upper half along axis a.
    octant_code: Vec<u8>,
    index: CellIndex,
}

impl Grid {
    fn build(points: &[Point3<f32>], eps: f64) -> Result<Self, DbscanError> {
        let side = eps * CELL_GROW;
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in points {
            for a in 0..3 {
                lo[a] = lo[a].min(f64::from(p[a]));
                hi[a] = hi[a].max(f64::from(p[a]));
            }
        }
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        if extent / side > MAX_CELLS_PER_AXIS {
            return Err(DbscanError::GridTooFine { eps_m: eps, extent_m: extent });
        }
        let dims: [i64; 3] = std::array::from_fn(|a| ((hi[a] - lo[a]) / side) as i64 + 1);
        // Half-cell coordinates: the cell is `h >> 1`, the octant bit `h & 1` (doubling is exact,
        // so both agree with the cell's own floor; p ≥ lo, so truncation is the floor).
        let half_keys: Vec<[u32; 3]> = points
            .iter()
            .map(|p| {
                std::array::from_fn(|a| {
                    (((f64::from(p[a]) - lo[a]) * (2.0 / side)) as i64).clamp(0, 2 * dims[a] - 1) as u32
                })
            })
            .collect();
        let octants: Vec<u8> = half_keys.iter().map(|h| octant_code(*h)).collect();
        let table_cells = dims
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
            .filter(|&t| t <= DENSE_TABLE_LIMIT.max(16 * points.len() as u64));
        let (order, index) = match table_cells {
            Some(cells) => {
                let (nx, ny) = (dims[0] as usize, dims[1] as usize);
                let linear: Vec<u32> = half_keys
                    .iter()
                    .map(|h| (((h[2] >> 1) as usize * ny + (h[1] >> 1) as usize) * nx + (h[0] >> 1) as usize) as u32)
                    .collect();
                let (by_octant, _) = counting_sort(0..points.len() as u32, 8, |i| octants[i as usize] as usize);
                let (order, point_start) =
                    counting_sort(by_octant.into_iter(), cells as usize, |i| linear[i as usize] as usize);
                (order, CellIndex::Dense { dims, point_start })
            }
            None => {
                let mut order: Vec<u32> = (0..points.len() as u32).collect();
                order.sort_unstable_by_key(|&i| {
                    let h = half_keys[i as usize];
                    ([h[2] >> 1, h[1] >> 1, h[0] >> 1], octants[i as usize], i)
                });
                (order, CellIndex::Sparse)
            }
        };
        let (mut xs, mut ys, mut zs) =
            (Vec::with_capacity(order.len()), Vec::with_capacity(order.len()), Vec::with_capacity(order.len()));
        for &i in &order {
            let p = points[i as usize];
            xs.push(f64::from(p.x));
            ys.push(f64::from(p.y));
            zs.push(f64::from(p.z));
        }
        let mut grid = Grid {
            eps2: eps * eps,
            inv_side: 1.0 / side,
            origin: lo,
            xs,
            ys,
            zs,
            cell_of: Vec::with_capacity(points.len()),
            cells: Vec::new(),
            octant_start: Vec::new(),
            octant_code: Vec::new(),
            order,
            index,
        };
        grid.collect_cells(&half_keys, &octants);
        Ok(grid)
    }

    fn collect_cells(&mut self, half_keys: &[[u32; 3]], octants: &[u8]) {
        let mut last_half = None;
        for (s, &i) in self.order.iter().enumerate() {
            let half = half_keys[i as usize];
            if last_half != Some(half) {
                let key = half.map(|h| i64::from(h >> 1));
                if self.cells.last().is_none_or(|c| c.key != key) {
                    self.cells.push(Cell { key, start: s as u32, first_octant: self.octant_start.len() as u32 });
                }
                self.octant_start.push(s as u32);
                self.octant_code.push(octants[i as usize]);
                last_half = Some(half);
            }
            self.cell_of.push(self.cells.len() as u32 - 1);
        }
        let (points, octants) = (self.order.len() as u32, self.octant_start.len() as u32);
        self.cells.push(Cell { key: [i64::MAX; 3], start: points, first_octant: octants });
        self.octant_start.push(points);
    }

    #[inline(always)]
    fn len(&self) -> usize {
        self.order.len()
    }

    #[inline(always)]
    fn cell_count(&self) -> usize {
        self.cells.len() - 1
    }

    fn octant_count(&self) -> usize {
        self.octant_start.len() - 1
    }

    #[inline(always)]
    fn point(&self, s: usize) -> [f64; 3] {
        [self.xs[s], self.ys[s], self.zs[s]]
    }

    #[inline(always)]
    fn points_of_cell(&self, c: usize) -> Range<usize> {
        self.cells[c].start as usize..self.cells[c + 1].start as usize
    }

    #[inline(always)]
    fn octants_of_cell(&self, c: usize) -> Range<usize> {
        self.cells[c].first_octant as usize..self.cells[c + 1].first_octant as usize
    }

    #[inline(always)]
    fn points_of_octant(&self, o: usize) -> Range<usize> {
        self.octant_start[o] as usize..self.octant_start[o + 1] as usize
    }

    /// The sorted points of the cells x0..=x1 of row (y, z), clamped to the grid.
    fn row(&self, x0: i64, x1: i64, y: i64, z: i64) -> Range<usize> {
        match &self.index {
            CellIndex::Dense { dims, point_start } => {
                let (x0, x1) = (x0.max(0), x1.min(dims[0] - 1));
                if y < 0 || z < 0 || y >= dims[1] || z >= dims[2] || x0 > x1 {
                    return 0..0;
                }
                let first = ((z * dims[1] + y) * dims[0]) as usize;
                point_start[first + x0 as usize] as usize..point_start[first + x1 as usize + 1] as usize
            }
            CellIndex::Sparse => {
                let cells = &self.cells[..self.cell_count()];
                let lo = cells.partition_point(|c| zyx(c.key) < (z, y, x0));
                let hi = cells.partition_point(|c| zyx(c.key) <= (z, y, x1)).max(lo);
                self.cells[lo].start as usize..self.cells[hi].start as usize
            }
        }
    }

    /// The cells whose points are `points` (a range of whole cells).
    fn cells_of(&self, points: &Range<usize>) -> Range<usize> {
        if points.is_empty() {
            return 0..0;
        }
        self.cell_of[points.start] as usize..self.cell_of[points.end - 1] as usize + 1
    }

    /// The non-empty point ranges of the nine rows, three cells long, around cell `key`, nearest
    /// first: every point within eps of a point of the cell lies in them.
    fn rows_near(&self, [x, y, z]: [i64; 3], out: &mut Vec<Range<usize>>) {
        // Whether a row is empty is data, not a pattern: keep it out of the branches.
        let mut rows: [Range<usize>; ROWS_NEAREST_FIRST.len()] = Default::default();
        let mut kept = 0;
        for &(dy, dz) in &ROWS_NEAREST_FIRST {
            let points = self.row(x - 1, x + 1, y + dy, z + dz);
            let found = !points.is_empty();
            rows[kept] = points;
            kept += usize::from(found);
        }
        out.extend_from_slice(&rows[..kept]);
    }

    /// The cell coordinates of a point, which may lie outside the grid; clamped far outside it
    /// (the grid has at most 2^31 cells per axis) so that neighbouring coordinates never overflow.
    fn key_of(&self, p: &[f64; 3]) -> [i64; 3] {
        const FAR: i64 = 1 << 40;
        std::array::from_fn(|a| floor_to_i64((p[a] - self.origin[a]) * self.inv_side).clamp(-FAR, FAR))
    }

    fn within_eps(&self, a: &[f64; 3], b: &[f64; 3]) -> bool {
        let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        dx * dx + dy * dy + dz * dz <= self.eps2
    }

    /// How many points of `points` lie within eps of `p`.
    #[inline(always)]
    fn count_within(&self, p: &[f64; 3], points: Range<usize>) -> usize {
        let (xs, ys, zs) = (&self.xs[points.clone()], &self.ys[points.clone()], &self.zs[points]);
        xs.iter()
            .zip(ys)
            .zip(zs)
            .map(|((x, y), z)| {
                let (dx, dy, dz) = (x - p[0], y - p[1], z - p[2]);
                usize::from(dx * dx + dy * dy + dz * dz <= self.eps2)
            })
            .sum()
    }

    /// Core flags in sorted order. An octant holding `min_samples` points is all core points (its
    /// diagonal is under eps); when the rows around a cell hold fewer, none of its points is one.
    #[inline(always)]
    fn core_points(&self, near: &Neighbourhoods, min_samples: usize) -> Vec<bool> {
        let mut core = vec![false; self.len()];
        for c in 0..self.cell_count() {
            for o in self.octants_of_cell(c) {
                let members = self.points_of_octant(o);
                if members.len() >= min_samples {
                    core[members].fill(true);
                }
            }
            let rows = near.of_cell(c);
            let candidates = rows.iter().map(ExactSizeIterator::len).sum::<usize>();
            if candidates < min_samples {
                continue;
            }
            for s in self.points_of_cell(c) {
                core[s] = core[s] || self.has_min_neighbours(&self.point(s), rows, candidates, min_samples);
            }
        }
        core
    }

    /// Whether `min_samples` points of `rows` (`candidates` in all) lie within eps of `p`; it
    /// stops as soon as the count reaches it, or can no longer reach it.
    #[inline(always)]
    fn has_min_neighbours(&self, p: &[f64; 3], rows: &[Range<usize>], candidates: usize, min_samples: usize) -> bool {
        let (mut count, mut unseen) = (0, candidates);
        for points in rows {
            unseen -= points.len();
            count += self.count_within(p, points.clone());
            if count >= min_samples {
                return true;
            }
            if count + unseen < min_samples {
                return false;
            }
        }
        false
    }

    /// Whether a core point of octant group `a` lies within eps of a core point of group `b`.
    fn groups_touch(&self, a: &[u32], b: &[u32], core: &[bool]) -> bool {
        self.core_points_of(a, core).any(|s| {
            let p = self.point(s);
            self.core_points_of(b, core).any(|t| self.within_eps(&p, &self.point(t)))
        })
    }

    fn core_points_of<'a>(&'a self, octants: &'a [u32], core: &'a [bool]) -> impl Iterator<Item = usize> + 'a {
        octants.iter().flat_map(|&o| self.points_of_octant(o as usize)).filter(|&s| core[s])
    }

    /// Unites every two octants that hold core points within eps of each other, in two steps: the
    /// octants of each cell into its components, then the components of neighbouring cells. On
    /// a dense cloud a cell is one component, so neighbouring cells cost one comparison of roots.
    /// `core_cells[c]`: whether cell c holds a core point.
    fn merge_core_octants(&self, near: &Neighbourhoods, core: &[bool], core_cells: &[bool], sets: &mut DisjointSets) {
        let has_core: Vec<bool> =
            (0..self.octant_count()).map(|o| core[self.points_of_octant(o)].contains(&true)).collect();
        let unite = |sets: &mut DisjointSets, a: &[u32], b: &[u32]| {
            if !sets.same(a[0] as usize, b[0] as usize) && self.groups_touch(a, b, core) {
                sets.union(a[0] as usize, b[0] as usize);
            }
        };
        // Face neighbours first: they touch most often, and once they are united most of the
        // other pairs are found united without a distance test.
        let mut components = Components::default();
        let mut octants = Vec::new();
        for c in 0..self.cell_count() {
            octants.clear();
            octants.extend(self.octants_of_cell(c).filter(|&o| has_core[o]).map(|o| o as u32));
            for faces in [true, false] {
                for (i, &a) in octants.iter().enumerate() {
                    for &b in &octants[i + 1..] {
                        if ((self.octant_code[a as usize] ^ self.octant_code[b as usize]).count_ones() == 1) == faces {
                            unite(sets, &[a], &[b]);
                        }
                    }
                }
            }
            components.push_cell(&octants, sets);
        }
        let (mut faces, mut others) = (Vec::new(), Vec::new());
        for c in (0..self.cell_count()).filter(|&c| core_cells[c]) {
            let key = self.cells[c].key;
            for points in near.of_cell(c) {
                for d in self.cells_of(points).filter(|&d| d > c && core_cells[d]) {
                    let steps: i64 = (0..3).map(|a| (self.cells[d].key[a] - key[a]).abs()).sum();
                    if steps == 1 { &mut faces } else { &mut others }.push((c, d));
                }
            }
        }
        for &(c, d) in faces.iter().chain(&others) {
            for a in components.of_cell(c) {
                for b in components.of_cell(d) {
                    unite(sets, a, b);
                }
            }
        }
    }

    /// Numbers the clusters by their lowest original core index and labels every point.
    fn label(&self, near: &Neighbourhoods, core: &[bool], core_cells: &[bool], sets: &mut DisjointSets) -> Clustering {
        let n = self.len();
        let root: Vec<u32> = (0..self.octant_count()).map(|o| sets.find(o) as u32).collect();
        let mut root_of = vec![0u32; n];
        for o in 0..self.octant_count() {
            root_of[self.points_of_octant(o)].fill(root[o]);
        }
        let mut lowest_core = vec![u32::MAX; self.octant_count()];
        for s in (0..n).filter(|&s| core[s]) {
            let r = root_of[s] as usize;
            lowest_core[r] = lowest_core[r].min(self.order[s]);
        }
        let mut roots: Vec<usize> = (0..self.octant_count()).filter(|&o| lowest_core[o] != u32::MAX).collect();
        roots.sort_unstable_by_key(|&r| lowest_core[r]);
        let mut cluster_of_root = vec![u32::MAX; self.octant_count()];
        for (k, &r) in roots.iter().enumerate() {
            cluster_of_root[r] = k as u32;
        }
        let cluster_of_core = |s: usize| cluster_of_root[root_of[s] as usize];
        let near_core = self.cells_near_core(near, core_cells);
        let mut labels = vec![None; n];
        let mut is_core = vec![false; n];
        for s in 0..n {
            let original = self.order[s] as usize;
            let cell = self.cell_of[s] as usize;
            is_core[original] = core[s];
            labels[original] = if core[s] {
                Some(cluster_of_core(s))
            } else if near_core[cell] {
                self.border_cluster(s, near.of_cell(cell), core, cluster_of_core)
            } else {
                None
            };
        }
        Clustering { labels, is_core, cluster_count: roots.len() }
    }

    /// Per cell: whether a cell of its neighbourhood holds a core point (only then can its points
    /// be border points).
    fn cells_near_core(&self, near: &Neighbourhoods, core_cells: &[bool]) -> Vec<bool> {
        (0..self.cell_count())
            .map(|c| near.of_cell(c).iter().any(|points| core_cells[self.cells_of(points)].contains(&true)))
            .collect()
    }

    /// The lowest-numbered cluster with a core point within eps of non-core point `s`, searched
    /// in `rows`, the neighbourhood of its cell.
    fn border_cluster(
        &self,
        s: usize,
        rows: &[Range<usize>],
        core: &[bool],
        cluster_of: impl Fn(usize) -> u32,
    ) -> Option<u32> {
        let p = self.point(s);
        let mut best: Option<u32> = None;
        for t in rows.iter().flat_map(Clone::clone) {
            if core[t] && self.within_eps(&p, &self.point(t)) {
                let k = cluster_of(t);
                best = Some(best.map_or(k, |b| b.min(k)));
                if k == 0 {
                    break;
                }
            }
        }
        best
    }
}

/// Per cell, the non-empty point ranges of the nine rows around it ([`Grid::rows_near`]), found
/// once and shared by the passes over the cells.
struct Neighbourhoods {
    /// `rows[first[c]..first[c + 1]]` belong to cell c.
    first: Vec<u32>,
    rows: Vec<Range<usize>>,
}

impl Neighbourhoods {
    fn of(grid: &Grid) -> Self {
        let mut first = Vec::with_capacity(grid.cell_count() + 1);
        let mut rows = Vec::with_capacity(8 * grid.cell_count());
        for cell in &grid.cells[..grid.cell_count()] {
            first.push(rows.len() as u32);
            grid.rows_near(cell.key, &mut rows);
        }
        first.push(rows.len() as u32);
        Self { first, rows }
    }

    fn of_cell(&self, c: usize) -> &[Range<usize>] {
        &self.rows[self.first[c] as usize..self.first[c + 1] as usize]
    }
}

/// Per cell, its octants holding core points grouped by component (connected within the cell);
/// the first octant of a group stands for it in the union-find.
#[derive(Default)]
struct Components {
    /// `groups[first_group[c]..first_group[c + 1]]` belong to cell c.
    first_group: Vec<u32>,
    /// `octants[group_start[g]..group_start[g + 1]]` form group g.
    group_start: Vec<u32>,
    octants: Vec<u32>,
    /// Scratch: (root, octant) of the cell being added.
    by_root: Vec<(usize, u32)>,
}

impl Components {
    fn push_cell(&mut self, core_octants: &[u32], sets: &mut DisjointSets) {
        if self.group_start.is_empty() {
            self.group_start.push(0);
        }
        self.first_group.push(self.group_start.len() as u32 - 1);
        let mut by_root = std::mem::take(&mut self.by_root);
        by_root.clear();
        by_root.extend(core_octants.iter().map(|&o| (sets.find(o as usize), o)));
        by_root.sort_unstable();
        for (i, &(root, octant)) in by_root.iter().enumerate() {
            if i > 0 && by_root[i - 1].0 != root {
                self.group_start.push(self.octants.len() as u32);
            }
            self.octants.push(octant);
        }
        if !by_root.is_empty() {
            self.group_start.push(self.octants.len() as u32);
        }
        self.by_root = by_root;
    }

    /// The octant groups of cell c.
    fn of_cell(&self, c: usize) -> impl Iterator<Item = &[u32]> {
        let end = self.first_group.get(c + 1).map_or(self.group_start.len() - 1, |&g| g as usize);
        (self.first_group[c] as usize..end)
            .map(|g| &self.octants[self.group_start[g] as usize..self.group_start[g + 1] as usize])
    }
}

/// Labelled anchor points (the core points of the kept clusters) and the question "which is the
/// lowest label with an anchor within eps of this point?", the border-point rule of DBSCAN applied
/// to points that did not take part in it (the label image's unsampled pixels).
pub(crate) struct AnchorLabels {
    grid: Grid,
    /// Label of each anchor in the grid's sorted order.
    labels: Vec<u8>,
}

impl AnchorLabels {
    pub(crate) fn new(anchors: &[Point3<f32>], labels: &[u8], eps_m: f64) -> Result<Option<Self>, DbscanError> {
        if anchors.is_empty() {
            return Ok(None);
        }
        let grid = Grid::build(anchors, eps_m)?;
        let labels = grid.order.iter().map(|&i| labels[i as usize]).collect();
        Ok(Some(Self { grid, labels }))
    }

    /// The lowest label of an anchor within eps of `p`, or 0. `rows` is scratch space, kept by
    /// the caller so that a frame's pixels share one allocation.
    pub(crate) fn label_near(&self, p: &Point3<f32>, rows: &mut Vec<Range<usize>>) -> u8 {
        let q = [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
        rows.clear();
        self.grid.rows_near(self.grid.key_of(&q), rows);
        let mut best = u8::MAX;
        for t in rows.iter().flat_map(Clone::clone) {
            if self.labels[t] < best && self.grid.within_eps(&q, &self.grid.point(t)) {
                best = self.labels[t];
                if best == 1 {
                    break;
                }
            }
        }
        if best == u8::MAX { 0 } else { best }
    }
}

/// An octant's place in its cell: bit a set for the upper half along axis a.
fn octant_code(half_key: [u32; 3]) -> u8 {
    ((half_key[0] & 1) | (half_key[1] & 1) << 1 | (half_key[2] & 1) << 2) as u8
}

/// `floor` without a libm call (the default x86-64 target has no rounding instruction).
fn floor_to_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t.saturating_sub(1) } else { t }
}

fn zyx(key: [i64; 3]) -> (i64, i64, i64) {
    (key[2], key[1], key[0])
}

/// Stable counting sort of `items` into `buckets` buckets by `bucket_of`. Also returns `start`,
/// where `start[b]` is the sorted position of bucket b's first item (`start[buckets]` = the item
/// count).
fn counting_sort(
    items: impl Iterator<Item = u32> + Clone,
    buckets: usize,
    bucket_of: impl Fn(u32) -> usize,
) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; buckets + 1];
    for i in items.clone() {
        start[bucket_of(i) + 1] += 1;
    }
    for b in 0..buckets {
        start[b + 1] += start[b];
    }
    let mut sorted = vec![0u32; start[buckets] as usize];
    for i in items {
        let slot = &mut start[bucket_of(i)];
        sorted[*slot as usize] = i;
        *slot += 1;
    }
    // Placing advanced every bucket's start to the next one's.
    start.rotate_right(1);
    start[0] = 0;
    (sorted, start)
}

/// The textbook algorithm (all eps-neighbourhoods by brute force, then scikit-learn's expansion
/// order); the reference the grid version is tested against.
#[cfg(test)]
pub(crate) fn dbscan_brute_force(points: &[Point3<f32>], params: &DbscanParams) -> Clustering {
    let p: Vec<[f64; 3]> = points.iter().map(|q| q.coords.map(f64::from).into()).collect();
    let eps2 = params.eps_m * params.eps_m;
    let near = |a: &[f64; 3], b: &[f64; 3]| {
        let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
        dx * dx + dy * dy + dz * dz <= eps2
    };
    let neighbours: Vec<Vec<usize>> = p.iter().map(|a| (0..p.len()).filter(|&j| near(a, &p[j])).collect()).collect();
    let is_core: Vec<bool> = neighbours.iter().map(|n| n.len() >= params.min_samples).collect();
    let mut labels = vec![None; p.len()];
    let mut next = 0u32;
    for i in 0..p.len() {
        if labels[i].is_some() || !is_core[i] {
            continue;
        }
        let mut stack = vec![i];
        while let Some(j) = stack.pop() {
            if labels[j].is_some() {
                continue;
            }
            labels[j] = Some(next);
            if is_core[j] {
                stack.extend(neighbours[j].iter().filter(|&&k| labels[k].is_none()));
            }
        }
        next += 1;
    }
    Clustering { labels, is_core, cluster_count: next as usize }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn params(eps_m: f64, min_samples: usize) -> DbscanParams {
        DbscanParams { eps_m, min_samples }
    }

    fn blobs(seed: u64, n: usize, centres: &[[f32; 3]], spread: f32) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let c = centres[i % centres.len()];
                Point3::new(
                    c[0] + rng.random_range(-spread..spread),
                    c[1] + rng.random_range(-spread..spread),
                    c[2] + rng.random_range(-spread..spread),
                )
            })
            .collect()
    }

    #[test]
    fn two_separate_blobs_are_two_clusters() {
        let points = blobs(1, 400, &[[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]], 0.002);
        let c = dbscan(&points, &params(0.001, 5)).unwrap();
        assert_eq!(c.cluster_count, 2);
        assert_eq!(c.labels[0], Some(0));
        assert_eq!(c.labels[1], Some(1));
    }

    #[test]
    fn chain_of_points_follows_the_definition() {
        // Points 1 mm apart on a line: with eps 1 mm each interior point has 3 neighbours.
        let points: Vec<Point3<f32>> = (0..6).map(|i| Point3::new(i as f32 * 0.001, 0.0, 0.0)).collect();
        let c = dbscan(&points, &params(0.0010001, 3)).unwrap();
        assert_eq!(c.is_core, vec![false, true, true, true, true, false]);
        assert_eq!(c.labels, vec![Some(0); 6]);
        let c = dbscan(&points, &params(0.0010001, 4)).unwrap();
        assert_eq!(c.cluster_count, 0);
        assert!(c.labels.iter().all(Option::is_none));
    }

    #[test]
    fn contested_border_point_joins_the_lower_cluster() {
        // Two groups 2 mm apart on a line and one point half-way, within eps of one core point
        // of each: a border point of both. The group listed first is cluster 0.
        let mm = |x: f32| Point3::new(x * 1e-3, 0.0, 0.0);
        let mut points = vec![mm(1.0)];
        points.extend([2.0, 2.3, 2.6, 2.9].map(mm));
        points.extend([0.0, -0.3, -0.6, -0.9].map(mm));
        let p = params(1.05e-3, 4);
        let c = dbscan(&points, &p).unwrap();
        assert_eq!(c, dbscan_brute_force(&points, &p));
        assert_eq!(c.cluster_count, 2);
        assert!(!c.is_core[0]);
        assert_eq!(c.labels[1], Some(0));
        assert_eq!(c.labels[0], Some(0));
        assert_eq!(c.labels[5], Some(1));
    }

    #[test]
    fn empty_and_single_point() {
        assert_eq!(dbscan(&[], &params(0.001, 3)).unwrap().cluster_count, 0);
        let one = dbscan(&[Point3::new(0.0, 0.0, 0.0)], &params(0.001, 3)).unwrap();
        assert_eq!(one.labels, vec![None]);
        let alone = dbscan(&[Point3::new(0.0, 0.0, 0.0)], &params(0.001, 1)).unwrap();
        assert_eq!(alone.labels, vec![Some(0)]);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert_eq!(dbscan(&[], &params(0.0, 3)), Err(DbscanError::BadEps(0.0)));
        assert_eq!(
            dbscan(&[], &params(f64::NAN, 3)).unwrap_err().to_string(),
            "DBSCAN eps must be finite and > 0 metres, got NaN"
        );
        assert_eq!(dbscan(&[], &params(1.0, 0)), Err(DbscanError::ZeroMinSamples));
        let points = [Point3::new(0.0, 0.0, 0.0), Point3::new(f32::INFINITY, 0.0, 0.0)];
        assert!(matches!(dbscan(&points, &params(1.0, 1)), Err(DbscanError::NonFinitePoint { index: 1, .. })));
    }

    #[test]
    fn sparse_index_gives_the_same_answer() {
        // Two far-apart blobs make the bounding box too large for the dense table.
        let points = blobs(7, 600, &[[0.0, 0.0, 0.0], [40.0, 40.0, 40.0], [0.0, 40.0, 0.0]], 0.003);
        let p = params(0.0008, 4);
        let grid = Grid::build(&points, p.eps_m).unwrap();
        assert!(matches!(grid.index, CellIndex::Sparse));
        assert_eq!(dbscan(&points, &p).unwrap(), dbscan_brute_force(&points, &p));
    }

    /// Points on a sphere of the gel's radius, uniform over a cap of half-angle `cap_rad`, those
    /// within `dent_rad` of the apex pushed in by `dent_m`: the shape of a tactile press.
    fn pressed_cap(seed: u64, n: usize, cap_rad: f64, dent_rad: f64, dent_m: f64) -> Vec<Point3<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let theta = (1.0 - rng.random_range(0.0..1.0) * (1.0 - cap_rad.cos())).acos();
                let phi = rng.random_range(0.0..std::f64::consts::TAU);
                let r = 0.0155 - if theta < dent_rad { dent_m } else { 0.0 };
                let d = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()];
                Point3::new((r * d[0]) as f32, (r * d[1]) as f32, (r * d[2]) as f32)
            })
            .collect()
    }

    #[test]
    fn a_pressed_gel_cap_equals_the_textbook_algorithm() {
        // A wide sparse cap around a dense dent: the perception's cloud in miniature, with
        // border points at the dent's rim.
        let points = pressed_cap(3, 3000, 0.9, 0.3, 0.003);
        let p = params(0.001, 30);
        let c = dbscan(&points, &p).unwrap();
        assert_eq!(c, dbscan_brute_force(&points, &p));
        assert!(c.cluster_count >= 1);
    }

    #[test]
    fn octants_full_of_points_are_core_without_a_test_and_agree() {
        // 4000 points on a 5 mm patch: octants hold more than min_samples points.
        let points = pressed_cap(5, 4000, 0.17, 0.0, 0.0);
        let p = params(0.001, 30);
        let grid = Grid::build(&points, p.eps_m).unwrap();
        let fullest = (0..grid.octant_count()).map(|o| grid.points_of_octant(o).len()).max().unwrap();
        assert!(fullest >= p.min_samples, "the fullest octant holds {fullest} points");
        assert_eq!(dbscan(&points, &p).unwrap(), dbscan_brute_force(&points, &p));
    }

    #[test]
    fn the_dispatched_core_test_equals_the_portable_one() {
        // `core_flags` runs the AVX2 version where the processor has it; `core_points` called
        // here is compiled for the crate's base target. Exact ties at eps on the lattice.
        let lattice: Vec<Point3<f32>> =
            (0..512).map(|i| Point3::new((i % 8) as f32, ((i / 8) % 8) as f32, (i / 64) as f32)).collect();
        for (points, p) in [(pressed_cap(7, 3000, 0.9, 0.3, 0.003), params(0.001, 30)), (lattice, params(1.0, 7))] {
            let grid = Grid::build(&points, p.eps_m).unwrap();
            let near = Neighbourhoods::of(&grid);
            let portable = grid.core_points(&near, p.min_samples);
            assert!(portable.contains(&true) && portable.contains(&false));
            assert_eq!(core_flags(&grid, &near, p.min_samples), portable);
        }
    }

    #[test]
    fn a_query_far_outside_the_anchor_grid_finds_no_label() {
        // 1 m from the only anchor at eps 1e-20 m: 1e20 cells away, beyond i64.
        let anchors = AnchorLabels::new(&[Point3::new(0.0, 0.0, 0.0)], &[1], 1e-20).unwrap().unwrap();
        let mut rows = Vec::new();
        assert_eq!(anchors.label_near(&Point3::new(1.0, -1.0, 0.0), &mut rows), 0);
        assert_eq!(anchors.label_near(&Point3::new(0.0, 0.0, 0.0), &mut rows), 1);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn equals_the_textbook_algorithm(seed in 0u64..10_000, n in 1usize..400, eps_um in 200u32..3000, min_samples in 1usize..12) {
            let points = blobs(seed, n, &[[0.0, 0.0, 0.0], [0.004, 0.001, 0.0], [0.0, 0.006, 0.002]], 0.003);
            let p = params(f64::from(eps_um) * 1e-6, min_samples);
            prop_assert_eq!(dbscan(&points, &p).unwrap(), dbscan_brute_force(&points, &p));
        }

        #[test]
        fn lattice_ties_at_exactly_eps_are_neighbours(n in 2usize..8, min_samples in 1usize..8) {
            // Integer lattice, eps = 1: exact ties everywhere.
            let points: Vec<Point3<f32>> = (0..n * n * n)
                .map(|i| Point3::new((i % n) as f32, ((i / n) % n) as f32, (i / (n * n)) as f32))
                .collect();
            let p = params(1.0, min_samples);
            prop_assert_eq!(dbscan(&points, &p).unwrap(), dbscan_brute_force(&points, &p));
        }
    }
}
