//! Measuring a contact over its whole region at full resolution, an option beyond the paper
//! ([`crate::PerceptionConfig::measure_full_region`]).
//!
//! The paper's perception (§III-B) describes each cluster by the points DBSCAN ran on: every
//! point deformed beyond the threshold and 4 % of the rest, truncated at random to 5000. With
//! three or four objects pressed 4–5 mm into a 640 × 640 frame, the deformed pixels number 50 000
//! and more, so a cluster keeps one in ten or fewer of them. Where a contact is thin (a wire, the
//! bearing rim of a screw head) that sample is too sparse for DBSCAN's density, up to a third of
//! a piece's sampled points fall out as noise, and the centroid moves towards what is left: by up
//! to 1.03 mm in the rendered scenes of `tests/perception_render.rs`, whose ground truth is the
//! centroid of an object's deformed pixels.
//!
//! With the option, each kept cluster claims every deformed input point whose pixel is joined
//! through deformed pixels (4-neighbours on the sensor's pixel grid) to one of its seeds: its own
//! deformed points, and the deformed DBSCAN noise it reaches in steps of at most eps through other
//! such points (DBSCAN's border rule carried on through the noise, for the fragments of a thin or
//! thinly sampled contact, such as a thread's crests, whose sampled points were too sparse to be
//! core; the undeformed noise, 4 % of the gel, carries nothing). That is its contact region, the
//! connected components of the thresholded image that DBSCAN's cluster stands for. All clusters
//! grow at once, breadth first, so a region that two of them reach is split where their fronts
//! meet; the clusters beyond the cap grow too, so that no kept cluster takes their pixels; and a
//! piece of noise farther than eps from every cluster stays unclaimed. The growth is computed on
//! runs of deformed pixels along the rows, joined across rows by union–find (run-based
//! connected-component labelling, as in Rosenfeld and Pfaltz, *J. ACM* 13, 1966): a region that
//! the seeds of one cluster alone reach is that cluster's whole, and only a region reached from
//! two or more is grown pixel by pixel. On the rendered presses of `pinch bench perception`
//! (perf, one core) this took the growth from about 0.33 ms a frame to 0.18 ms.
//!
//! The cluster's centroid, PCA axes, image pose and deformation depth are then measured over that
//! region; its point indices and the contact estimate `p_obj` stay on the sampled points, as the
//! paper defines them (the least deformed 30 % of the cluster, which take in the undeformed points
//! DBSCAN added at its rim). A point cloud reaches the grid through the pixels its points project
//! to: a sparse cloud leaves holes in the grid and so grows less.

use crate::dbscan::{AnchorLabels, DbscanError};
use crate::disjoint_sets::DisjointSets;
use nalgebra::Point3;

/// Grid value of a deformed pixel that no cluster has claimed.
const UNCLAIMED: u16 = u16::MAX;
/// Owner of a connected region that seeds of several labels reach.
const CONTESTED: u16 = u16::MAX;

/// The sensor's pixel grid with a frame one pixel wide that is never deformed, so that every
/// pixel of the image has four neighbours without a bounds check.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PixelGrid {
    width: usize,
    height: usize,
}

impl PixelGrid {
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height }
    }

    fn stride(&self) -> usize {
        self.width + 2
    }

    /// The cell of pixel (u, v), which must lie in the image.
    pub fn cell(&self, u: usize, v: usize) -> u32 {
        ((v + 1) * self.stride() + u + 1) as u32
    }

    /// The pixel (u, v) nearest to image coordinates `uv`, if inside the image (NaN is not).
    pub fn nearest_pixel(&self, [u, v]: [f32; 2]) -> Option<(usize, usize)> {
        let (u, v) = (u.round(), v.round());
        let inside = u >= 0.0 && v >= 0.0 && u < self.width as f32 && v < self.height as f32;
        inside.then_some((u as usize, v as usize))
    }

    /// The cell of the pixel nearest to image coordinates `uv`, if inside the image.
    pub fn cell_at(&self, uv: [f32; 2]) -> Option<u32> {
        self.nearest_pixel(uv).map(|(u, v)| self.cell(u, v))
    }

    /// (u, v) of each row-major pixel index of this grid's image, dividing only where the row
    /// changes (ascending indices, as a frame's scan gives them, change it once a row).
    pub fn raster_uv(&self, pixels: &[u32]) -> Vec<(usize, usize)> {
        let width = self.width;
        let mut v = 0;
        pixels
            .iter()
            .map(|&i| {
                let i = i as usize;
                if !(v * width..(v + 1) * width).contains(&i) {
                    v = i / width;
                }
                (i - v * width, v)
            })
            .collect()
    }
}

/// Every deformed point of a perception's input (all of them, before sampling).
pub(crate) struct DeformedPoints {
    pub points_m: Vec<Point3<f32>>,
    /// Image coordinates (u, v) per point; NaN where it has none.
    pub pixels: Vec<[f32; 2]>,
    /// The grid cell ([`PixelGrid::cell`]) of each point, if it lies in the image.
    pub cells: Vec<Option<u32>>,
    pub deformation_m: Vec<f32>,
}

/// The cluster label of each sampled point (`labels`, 0 for none), with the `adoptable` points
/// adopted by the clusters they reach: an adoptable point within `eps_m` of a cluster's point, or
/// of an adoptable point adopted before it, takes that point's label (the lowest, where several
/// are within reach at once).
pub(crate) fn adopt_noise(
    points_m: &[Point3<f32>],
    labels: &[u8],
    adoptable: &[bool],
    eps_m: f64,
) -> Result<Vec<u8>, DbscanError> {
    let mut adopted = labels.to_vec();
    let mut unclaimed: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == 0 && adoptable[i]).collect();
    // Only the points labelled in the last round can reach a point that earlier ones did not.
    let mut frontier: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] > 0).collect();
    let mut rows = Vec::new();
    while !unclaimed.is_empty() {
        let anchors: Vec<Point3<f32>> = frontier.iter().map(|&i| points_m[i]).collect();
        let anchor_labels: Vec<u8> = frontier.iter().map(|&i| adopted[i]).collect();
        let Some(near) = AnchorLabels::new(&anchors, &anchor_labels, eps_m)? else { break };
        let reached: Vec<(usize, u8)> = unclaimed
            .iter()
            .map(|&i| (i, near.label_near(&points_m[i], &mut rows)))
            .filter(|&(_, label)| label > 0)
            .collect();
        for &(i, label) in &reached {
            adopted[i] = label;
        }
        unclaimed.retain(|&i| adopted[i] == 0);
        frontier = reached.into_iter().map(|(i, _)| i).collect();
    }
    Ok(adopted)
}

/// Grows the contact regions of clusters `1..=cluster_count` over the deformed cells of `grid`,
/// from `seeds` (cell, label); returns, per cluster, the indices into `cells` (one per deformed
/// point) of the points its region claims, ascending. Seeds on cells that no deformed point
/// covers are ignored; seeds labelled above `cluster_count` grow regions that are not returned.
///
/// The result is that of one breadth-first growth from all seeds at once ([`grow_fronts`]), but
/// found on runs of deformed cells along the rows: a connected region that the seeds of one
/// label alone reach is that label's whole, and only a region that seeds of several labels reach
/// is grown pixel by pixel. A breadth-first growth inside one region is the same as the growth
/// over all of them, since no front crosses from one region into another.
pub(crate) fn grow(
    grid: PixelGrid,
    cells: &[Option<u32>],
    seeds: impl IntoIterator<Item = (u32, u16)>,
    cluster_count: usize,
) -> Vec<Vec<u32>> {
    let seeds: Vec<(u32, u16)> = seeds.into_iter().collect();
    let runs = Runs::of(cells);
    let mut sets = DisjointSets::new(runs.spans.len());
    runs.join_rows(grid.stride(), &mut sets);
    // The label of each region, kept at its root run: 0 for none, CONTESTED for several.
    let mut root_owner = vec![0u16; runs.spans.len()];
    for (run, label) in runs.locate(&seeds) {
        let root = &mut root_owner[sets.find(run)];
        *root = if *root == 0 || *root == label { label } else { CONTESTED };
    }
    let owner: Vec<u16> = (0..runs.spans.len()).map(|run| root_owner[sets.find(run)]).collect();
    let points_of = |span: &Span| &runs.points[span.first as usize..span.end as usize];
    let mut regions = vec![Vec::new(); cluster_count];
    for (span, &label) in runs.spans.iter().zip(&owner) {
        if (1..=cluster_count).contains(&usize::from(label)) {
            regions[usize::from(label) - 1].extend(points_of(span).iter().map(|p| p.1));
        }
    }
    let mixed = owner.contains(&CONTESTED);
    if mixed {
        let mut only_contested = vec![None; cells.len()];
        for (span, _) in runs.spans.iter().zip(&owner).filter(|(_, label)| **label == CONTESTED) {
            for &(cell, point) in points_of(span) {
                only_contested[point as usize] = Some(cell);
            }
        }
        let fronts = grow_fronts(grid, &only_contested, seeds, cluster_count);
        for (region, grown) in regions.iter_mut().zip(fronts) {
            region.extend(grown);
        }
    }
    if mixed || !runs.in_order {
        regions.iter_mut().for_each(|region| region.sort_unstable());
    }
    regions
}

/// [`grow`] pixel by pixel: a breadth-first growth from every seed at once.
fn grow_fronts(grid: PixelGrid, cells: &[Option<u32>], seeds: Vec<(u32, u16)>, cluster_count: usize) -> Vec<Vec<u32>> {
    let stride = grid.stride();
    let mut state = vec![0u16; stride * (grid.height + 2)];
    for &cell in cells.iter().flatten() {
        state[cell as usize] = UNCLAIMED;
    }
    // Every seed enters before any cell is expanded, so the growth goes in rings of equal
    // distance from all clusters at once.
    let mut queue: Vec<u32> = Vec::new();
    for (cell, label) in seeds {
        let at = &mut state[cell as usize];
        if *at == UNCLAIMED {
            *at = label;
            queue.push(cell);
        }
    }
    let mut head = 0;
    while let Some(&cell) = queue.get(head) {
        head += 1;
        let c = cell as usize;
        // The frame is never deformed, so these four stay inside the grid.
        for n in [c - 1, c + 1, c - stride, c + stride] {
            if state[n] == UNCLAIMED {
                state[n] = state[c];
                queue.push(n as u32);
            }
        }
    }
    let mut regions = vec![Vec::new(); cluster_count];
    for (index, cell) in cells.iter().enumerate() {
        let label = usize::from(cell.map_or(0, |c| state[c as usize]));
        if (1..=cluster_count).contains(&label) {
            regions[label - 1].push(index as u32);
        }
    }
    regions
}

/// The deformed cells in runs of consecutive cells along a row.
struct Runs {
    /// (cell, point index) of every point with a cell, by ascending cell (then point).
    points: Vec<(u32, u32)>,
    /// Whether the points came in ascending cells (as a frame's scan gives them).
    in_order: bool,
    spans: Vec<Span>,
}

/// One run: the cells `first_cell..=last_cell`, whose points are `points[first..end]`.
struct Span {
    first_cell: u32,
    last_cell: u32,
    first: u32,
    end: u32,
}

impl Runs {
    fn of(cells: &[Option<u32>]) -> Self {
        let mut points: Vec<(u32, u32)> =
            cells.iter().enumerate().filter_map(|(i, cell)| Some(((*cell)?, i as u32))).collect();
        let in_order = points.is_sorted_by_key(|p| p.0);
        if !in_order {
            // Stable, so the points of one cell stay ascending.
            radsort::sort_by_key(&mut points, |p| p.0);
        }
        let mut spans: Vec<Span> = Vec::new();
        for (at, &(cell, _)) in points.iter().enumerate() {
            match spans.last_mut() {
                // The frame is never deformed, so consecutive cells lie on one row.
                Some(span) if cell <= span.last_cell + 1 => {
                    span.last_cell = cell;
                    span.end = at as u32 + 1;
                }
                _ => spans.push(Span { first_cell: cell, last_cell: cell, first: at as u32, end: at as u32 + 1 }),
            }
        }
        Self { points, in_order, spans }
    }

    /// Joins every two runs that touch across rows (4-neighbours). Both lists are by ascending
    /// cell, so one pass with a pointer into the row above finds them.
    fn join_rows(&self, stride: usize, sets: &mut DisjointSets) {
        let stride = stride as u32;
        let mut above = 0;
        for (run, span) in self.spans.iter().enumerate() {
            // Cells start one row in, so these do not underflow.
            let (from, to) = (span.first_cell - stride, span.last_cell - stride);
            while self.spans[above].last_cell < from {
                above += 1;
            }
            let mut other = above;
            while other < run && self.spans[other].first_cell <= to {
                sets.union(run, other);
                other += 1;
            }
        }
    }

    /// (run, label) for each seed on a deformed cell.
    fn locate(&self, seeds: &[(u32, u16)]) -> Vec<(usize, u16)> {
        let mut sorted = seeds.to_vec();
        radsort::sort_by_key(&mut sorted, |s| s.0);
        let mut run = 0;
        let mut located = Vec::with_capacity(sorted.len());
        for (cell, label) in sorted {
            while run < self.spans.len() && self.spans[run].last_cell < cell {
                run += 1;
            }
            if run < self.spans.len() && self.spans[run].first_cell <= cell {
                located.push((run, label));
            }
        }
        located
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_is_adopted_along_a_chain_of_adoptable_points_only() {
        // Along x, 0.8 mm apart: a cluster point, three adoptable noise points, one that is not
        // (undeformed), and an adoptable one beyond it, reachable only through that one.
        let points: Vec<Point3<f32>> = (0..6).map(|k| Point3::new(0.0008 * k as f32, 0.0, 0.0)).collect();
        let adoptable = [false, true, true, true, false, true];
        let adopted = adopt_noise(&points, &[2, 0, 0, 0, 0, 0], &adoptable, 0.001).unwrap();
        assert_eq!(adopted, vec![2, 2, 2, 2, 0, 0]);
        let none = adopt_noise(&points, &[0; 6], &adoptable, 0.001).unwrap();
        assert_eq!(none, vec![0; 6]);
    }

    const GRID: PixelGrid = PixelGrid { width: 6, height: 3 };

    /// The cells of a 6 × 3 image deformed where `#`.
    fn cells(rows: [&str; 3]) -> Vec<Option<u32>> {
        let pixels = rows.iter().flat_map(|r| r.chars()).enumerate();
        pixels.filter(|(_, c)| *c == '#').map(|(i, _)| Some(GRID.cell(i % 6, i / 6))).collect()
    }

    #[test]
    fn raster_coordinates_come_right_in_any_order() {
        assert_eq!(GRID.raster_uv(&[0, 5, 6, 17, 3]), vec![(0, 0), (5, 0), (0, 1), (5, 2), (3, 0)]);
        assert_eq!(GRID.cell_at([5.2, 2.4]), Some(GRID.cell(5, 2)));
        assert_eq!(GRID.cell_at([5.6, 0.0]), None);
        assert_eq!(GRID.cell_at([f32::NAN, 0.0]), None);
    }

    #[test]
    fn a_seed_claims_its_connected_deformed_pixels_only() {
        let deformed = cells(["##..#.", "#...#.", "......"]);
        // One seed at pixel (0, 0): it reaches (1, 0) and (0, 1), not the column at u = 4.
        let regions = grow(GRID, &deformed, [(GRID.cell(0, 0), 1)], 1);
        assert_eq!(regions, vec![vec![0, 1, 3]]);
    }

    #[test]
    fn two_clusters_split_a_shared_region_where_their_fronts_meet() {
        let deformed = cells(["######", "......", "......"]);
        let regions = grow(GRID, &deformed, [(GRID.cell(0, 0), 1), (GRID.cell(5, 0), 2)], 2);
        assert_eq!(regions, vec![vec![0, 1, 2], vec![3, 4, 5]]);
        // A region beyond the count still holds its share.
        let regions = grow(GRID, &deformed, [(GRID.cell(0, 0), 1), (GRID.cell(5, 0), 3)], 2);
        assert_eq!(regions, vec![vec![0, 1, 2], vec![]]);
    }

    proptest::proptest! {
        /// Any mask, any seeds, the cells in any order and some twice (as a cloud gives them).
        #[test]
        fn the_runs_grow_what_the_fronts_grow(
            mask in proptest::collection::vec(proptest::bool::weighted(0.6), 12 * 9),
            seeds in proptest::collection::vec((0..12 * 9usize, 1u16..5), 0..10),
            shuffle in proptest::prelude::any::<u64>(),
        ) {
            let grid = PixelGrid::new(12, 9);
            let mut cells: Vec<Option<u32>> =
                (0..12 * 9).filter(|&i| mask[i]).map(|i| Some(grid.cell(i % 12, i / 12))).collect();
            if shuffle % 2 == 1 {
                let extra: Vec<Option<u32>> = cells.iter().step_by(3).copied().collect();
                cells.extend(extra);
                cells.push(None);
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(shuffle);
                rand::seq::SliceRandom::shuffle(cells.as_mut_slice(), &mut rng);
            }
            let seeds: Vec<(u32, u16)> = seeds.iter().map(|&(i, label)| (grid.cell(i % 12, i / 12), label)).collect();
            let by_runs = grow(grid, &cells, seeds.clone(), 3);
            proptest::prop_assert_eq!(by_runs, grow_fronts(grid, &cells, seeds, 3));
        }
    }

    #[test]
    fn seeds_off_the_deformed_pixels_and_points_off_the_grid_are_ignored() {
        let mut deformed = cells(["#.....", "......", ".....#"]);
        deformed.push(None);
        let regions = grow(GRID, &deformed, [(GRID.cell(1, 1), 1), (GRID.cell(5, 2), 2)], 2);
        assert_eq!(regions, vec![vec![], vec![1]]);
    }
}
