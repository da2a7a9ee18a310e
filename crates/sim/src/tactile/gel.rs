//! The elastic gel model: from the geometric overlap of objects with the undeformed hemisphere to
//! the deformed gel surface.
//!
//! Per object k, the geometric overlap o_k(p) = R − r_hit along each pixel ray p is what a model
//! that clamps the gel to the object would push in; its contact is √2 too wide for a sphere
//! (Hertz). The model here:
//!
//! 1. **Contact.** The gel touches object k where o_k ≥ ½·ô_k, ô_k the largest overlap of the
//!    same object within a window of `peak_window_m` (a local peak). Overlaps here are measured
//!    along the object's press axis (the ray of its deepest point), as Hertz's gap is. For any paraboloid indenter
//!    on a curved elastic body this is Hertz's result: the contact edge lies at half the
//!    approach, a = √(R_eff·δ) with R_eff = (1/R_object + 1/R_gel)⁻¹ (Johnson, *Contact
//!    Mechanics*, §4.2: inside the contact u = δ − r²/2R_eff and u(a) = δ/2). It is also exact for
//!    a flat punch (the whole face) and gives 0.5 instead of Sneddon's 0.64 of the overlap
//!    radius for a 90° cone. Inside the contact the gel lies on the object: w = o.
//! 2. **Skirt.** Outside the contact the surface follows Hertz's exterior displacement, scaled
//!    from the nearest contact-boundary point q: w = w̄(q)·h(1 + s/a), with w̄(q) the depth of
//!    the boundary averaged over ±`edge_smoothing_m` along it, s the distance to q on the
//!    gel, a = √(A/π) the object's equivalent contact radius, and
//!    h(ρ) = (2/π)[(2 − ρ²)·asin(1/ρ) + √(ρ² − 1)] (h(1) = 1, the same slope as the indenter at
//!    the edge, decaying as 1/ρ). A finite gel shell limits its reach: h is windowed to zero at
//!    `skirt_range_m` by (1 − (s/s_max)²)².
//!    The skirt is then smoothed over ±`skirt_blur_m` (two box passes) so that neighbouring
//!    boundary points of different depth, or two objects' skirts, meet without a step.
//! 3. **Bulge.** The incompressible gel bulges out slightly around a press: −β·w(q)·(s/L)e^{1−s/L},
//!    peaking at β of the edge depth a distance L out.
//! 4. **No penetration.** The surface never enters an object: w ≥ o wherever a ray meets one.

use nalgebra::Vector3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Parameters of the gel model (module docs), SI.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GelModel {
    /// Side half-width of the square window in which the local peak overlap is taken, metres.
    /// Must exceed the largest contact radius of interest (5.5 mm for a 10 mm sphere 5 mm deep).
    pub peak_window_m: f64,
    /// Distance from the contact at which the skirt reaches zero, metres.
    pub skirt_range_m: f64,
    /// Height of the bulge as a fraction of the contact-edge depth.
    pub bulge_fraction: f64,
    /// Distance from the contact edge at which the bulge peaks, metres.
    pub bulge_distance_m: f64,
    /// Half-width of the window over which the contact-edge depth is averaged along the contact
    /// boundary before the skirt spreads it, metres.
    pub edge_smoothing_m: f64,
    /// Half-width of the smoothing applied to the skirt, metres.
    pub skirt_blur_m: f64,
}

impl Default for GelModel {
    fn default() -> Self {
        Self {
            peak_window_m: 7.0e-3,
            skirt_range_m: 5.0e-3,
            bulge_fraction: 0.03,
            bulge_distance_m: 2.5e-3,
            edge_smoothing_m: 1.0e-3,
            skirt_blur_m: 0.3e-3,
        }
    }
}

impl GelModel {
    /// The radial displacement (positive inward) at distance `s` from a contact whose edge is
    /// pushed in by `edge_depth`, for an equivalent contact radius `contact_radius`.
    pub fn outside_contact(&self, edge_depth: f64, s: f64, contact_radius: f64) -> f64 {
        if s >= self.skirt_range_m {
            return 0.0;
        }
        let window = (1.0 - (s / self.skirt_range_m).powi(2)).powi(2);
        let skirt = hertz_exterior_table(contact_radius.max(1e-6) / (contact_radius.max(1e-6) + s));
        let x = s / self.bulge_distance_m;
        let bulge = self.bulge_fraction * x * (1.0 - x).exp();
        edge_depth * window * (skirt - bulge)
    }
}

/// Hertz's exterior surface displacement of a circular contact, relative to the edge: ρ = r/a ≥ 1.
pub fn hertz_exterior(rho: f64) -> f64 {
    let rho2 = rho * rho;
    std::f64::consts::FRAC_2_PI * ((2.0 - rho2) * (1.0 / rho).asin() + (rho2 - 1.0).max(0.0).sqrt())
}

/// [`hertz_exterior`] as a function of x = 1/ρ ∈ (0, 1], from a table of 1025 samples with
/// linear interpolation (error below 1e-4 for ρ ≥ 1.01, the function being smooth there).
fn hertz_exterior_table(x: f64) -> f64 {
    const N: usize = 1024;
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let table =
        TABLE.get_or_init(|| (0..=N).map(|i| if i == 0 { 0.0 } else { hertz_exterior(N as f64 / i as f64) }).collect());
    let f = x.clamp(0.0, 1.0) * N as f64;
    let i = (f as usize).min(N - 1);
    table[i] + (table[i + 1] - table[i]) * (f - i as f64)
}

/// Sliding maximum over ±`half` samples, in place (a monotone deque of candidate indices).
fn sliding_max(values: &mut [f64], half: usize, scratch: &mut SlidingMaxScratch) {
    let SlidingMaxScratch { copy, deque } = scratch;
    copy.clear();
    copy.extend_from_slice(values);
    deque.clear();
    let n = values.len();
    let mut next = 0;
    for (i, out) in values.iter_mut().enumerate() {
        let hi = (i + half).min(n - 1);
        while next <= hi {
            while deque.back().is_some_and(|&j| copy[j] <= copy[next]) {
                deque.pop_back();
            }
            deque.push_back(next);
            next += 1;
        }
        while deque.front().is_some_and(|&j| j + half < i) {
            deque.pop_front();
        }
        *out = copy[*deque.front().expect("window is never empty")];
    }
}

#[derive(Default)]
struct SlidingMaxScratch {
    copy: Vec<f64>,
    deque: VecDeque<usize>,
}

/// Applies `line` to every column of a row-major `width`-wide image, in parallel over columns:
/// each column is gathered into a contiguous buffer, transformed and scattered back.
fn for_each_column<T: Copy + Send + Sync>(values: &mut [T], width: usize, line: impl Fn(&mut [T]) + Sync) {
    let height = values.len() / width;
    let columns: Vec<Vec<T>> = (0..width)
        .into_par_iter()
        .map(|u| {
            let mut column: Vec<T> = (0..height).map(|v| values[v * width + u]).collect();
            line(&mut column);
            column
        })
        .collect();
    values.par_chunks_mut(width).enumerate().for_each(|(v, row)| {
        for (u, x) in row.iter_mut().enumerate() {
            *x = columns[u][v];
        }
    });
}

/// The maximum of `values` (row-major, `width` wide) over a square window of ±`half` pixels.
pub fn square_max_filter(values: &[f64], width: usize, half: usize) -> Vec<f64> {
    let mut out = values.to_vec();
    out.par_chunks_mut(width).for_each_init(SlidingMaxScratch::default, |scratch, row| sliding_max(row, half, scratch));
    for_each_column(&mut out, width, |column| sliding_max(column, half, &mut SlidingMaxScratch::default()));
    out
}

/// For every cell of a `width`×`height` grid, the seed cell nearest to it in pixel distance
/// (`None` where there is no seed), exactly: the separable Euclidean distance transform of
/// Felzenszwalb and Huttenlocher ("Distance Transforms of Sampled Functions", Theory of
/// Computing 8, 2012), which keeps the arg-min. Columns first (nearest seed row per column),
/// then each row takes the lower envelope of the parabolas (u − u')² + g(u')²; both passes run in
/// parallel over lines. Ties are broken deterministically (the same input gives the same seeds).
pub fn nearest_seed(seeds: &[bool], width: usize, height: usize) -> Vec<Option<(u32, u32)>> {
    let seed_row = nearest_seed_rows(seeds, width, height);
    let mut out = vec![None; width * height];
    out.par_chunks_mut(width).zip(seed_row.par_chunks(width)).enumerate().for_each_init(
        LowerEnvelope::default,
        |envelope, (v, (row, seed_row))| {
            let column_gap = |u: usize| (seed_row[u] != NO_SEED).then(|| (i64::from(seed_row[u]) - v as i64).pow(2));
            envelope.build(width, column_gap);
            for (u, cell) in row.iter_mut().enumerate() {
                *cell = envelope.arg_min(u).map(|su| (su as u32, seed_row[su]));
            }
        },
    );
    out
}

const NO_SEED: u32 = u32::MAX;

/// Per cell, the row of the nearest seed in its column (ties to the upper), or [`NO_SEED`]:
/// a pass down and a pass up the image, a whole row at a time (row-major, so it vectorises).
fn nearest_seed_rows(seeds: &[bool], width: usize, height: usize) -> Vec<u32> {
    let mut nearest = vec![NO_SEED; width * height];
    let mut last = vec![NO_SEED; width];
    for v in 0..height {
        let (flags, out) = (&seeds[v * width..(v + 1) * width], &mut nearest[v * width..(v + 1) * width]);
        for ((l, &f), o) in last.iter_mut().zip(flags).zip(out) {
            if f {
                *l = v as u32;
            }
            *o = *l;
        }
    }
    last.fill(NO_SEED);
    for v in (0..height).rev() {
        let (flags, out) = (&seeds[v * width..(v + 1) * width], &mut nearest[v * width..(v + 1) * width]);
        let here = v as u32;
        for ((l, &f), o) in last.iter_mut().zip(flags).zip(out) {
            if f {
                *l = here;
            }
            // The seed below wins only when strictly closer than the one above.
            let below_closer = *l != NO_SEED && (*o == NO_SEED || *l - here < here - *o);
            if below_closer {
                *o = *l;
            }
        }
    }
    nearest
}

/// The lower envelope of the parabolas (x − q)² + f(q) over the q where f is defined
/// (Felzenszwalb and Huttenlocher's 1-D pass), reusable across lines.
#[derive(Default)]
struct LowerEnvelope {
    /// Apex positions of the parabolas on the envelope, left to right.
    apex: Vec<usize>,
    /// Their heights f(q).
    height: Vec<i64>,
    /// Where each one starts to be the lowest (the first from −∞).
    from: Vec<f64>,
    /// Index into the envelope for the next `arg_min` query (queries come in increasing x).
    cursor: usize,
}

impl LowerEnvelope {
    fn build(&mut self, len: usize, f: impl Fn(usize) -> Option<i64>) {
        self.apex.clear();
        self.height.clear();
        self.from.clear();
        self.cursor = 0;
        for q in 0..len {
            let Some(fq) = f(q) else { continue };
            while let Some(&p) = self.apex.last() {
                let fp = *self.height.last().expect("same length");
                // Where the parabola at q gets lower than the one at p.
                let cross = ((fq + (q * q) as i64) - (fp + (p * p) as i64)) as f64 / (2 * (q - p)) as f64;
                if cross <= *self.from.last().expect("same length") {
                    self.apex.pop();
                    self.height.pop();
                    self.from.pop();
                } else {
                    self.apex.push(q);
                    self.height.push(fq);
                    self.from.push(cross);
                    break;
                }
            }
            if self.apex.is_empty() {
                self.apex.push(q);
                self.height.push(fq);
                self.from.push(f64::NEG_INFINITY);
            }
        }
    }

    /// The apex whose parabola is lowest at `x`; calls must come with increasing `x`.
    fn arg_min(&mut self, x: usize) -> Option<usize> {
        if self.apex.is_empty() {
            return None;
        }
        while self.cursor + 1 < self.apex.len() && self.from[self.cursor + 1] <= x as f64 {
            self.cursor += 1;
        }
        Some(self.apex[self.cursor])
    }
}

/// The contact depth seen by the skirt: per contact-boundary pixel, the mean depth of the
/// boundary pixels within ±`half` pixels (a square window), so that the skirt varies smoothly
/// along a boundary whose depth alternates (thread crests and roots) instead of carrying each
/// boundary pixel's depth out along its own ray. NaN away from the boundary.
pub fn smoothed_boundary_depth(contact_depth: &[f64], width: usize, height: usize, half: usize) -> Vec<f64> {
    let in_contact = |u: usize, v: usize| contact_depth[v * width + u].is_finite();
    let is_boundary = |u: usize, v: usize| {
        in_contact(u, v)
            && (u == 0
                || v == 0
                || u + 1 == width
                || v + 1 == height
                || !in_contact(u - 1, v)
                || !in_contact(u + 1, v)
                || !in_contact(u, v - 1)
                || !in_contact(u, v + 1))
    };
    let mut boundary = vec![false; width * height];
    boundary.par_chunks_mut(width).enumerate().for_each(|(v, row)| {
        for (u, b) in row.iter_mut().enumerate() {
            *b = is_boundary(u, v);
        }
    });
    let mut sum: Vec<f64> = (0..width * height).map(|i| if boundary[i] { contact_depth[i] } else { 0.0 }).collect();
    let mut count: Vec<f64> = boundary.iter().map(|&b| f64::from(u8::from(b))).collect();
    rayon::join(|| box_sum(&mut sum, width, half), || box_sum(&mut count, width, half));
    (0..width * height).map(|i| if boundary[i] { sum[i] / count[i] } else { f64::NAN }).collect()
}

/// Mean over a square window of ±`half` pixels (clipped at the grid's edges), applied twice: a
/// smoothing close to a Gaussian of σ ≈ 0.8·half pixels.
pub fn box_blur_twice(values: &mut [f64], width: usize, height: usize, half: usize) {
    // Samples in the clipped window along one axis.
    let span = |i: usize, len: usize| ((i + half + 1).min(len) - i.saturating_sub(half)) as f64;
    let row_span: Vec<f64> = (0..width).map(|u| span(u, width)).collect();
    for _ in 0..2 {
        box_sum(values, width, half);
        values.par_chunks_mut(width).enumerate().for_each(|(v, row)| {
            let column_span = span(v, height);
            for (x, s) in row.iter_mut().zip(&row_span) {
                *x /= s * column_span;
            }
        });
    }
}

/// Sum over a square window of ±`half` pixels, in place: running sums along the rows (in
/// parallel), then a running sum down the columns, a whole row at a time so that it vectorises.
/// The column pass keeps only the last `half + 1` original rows: an image-sized buffer would come
/// fresh from the system, page faults and all, for every frame.
fn box_sum(values: &mut [f64], width: usize, half: usize) {
    values.par_chunks_mut(width).for_each_init(Vec::new, |prefix, row| line_box_sum(row, half, prefix));
    let height = values.len() / width;
    let mut window = vec![0.0; width];
    for row in values.chunks(width).take(half.min(height)) {
        add_row(&mut window, row, 1.0);
    }
    // Original rows v − half ..= v, row r at slot r mod (half + 1).
    let ring = half.min(height) + 1;
    let mut kept = vec![0.0; ring * width];
    for v in 0..height {
        if v + half < height {
            add_row(&mut window, &values[(v + half) * width..(v + half + 1) * width], 1.0);
        }
        let slot = (v % ring) * width;
        if v > half {
            // Row v − half − 1 leaves the window; its slot is the one row v now takes.
            add_row(&mut window, &kept[slot..slot + width], -1.0);
        }
        let row = &mut values[v * width..(v + 1) * width];
        kept[slot..slot + width].copy_from_slice(row);
        row.copy_from_slice(&window);
    }
}

fn add_row(sum: &mut [f64], row: &[f64], sign: f64) {
    for (s, x) in sum.iter_mut().zip(row) {
        *s += sign * x;
    }
}

/// Sum over ±`half` samples along one line, in place.
fn line_box_sum(line: &mut [f64], half: usize, prefix: &mut Vec<f64>) {
    prefix.clear();
    prefix.push(0.0);
    // The running sum stays in a register: reading it back from `prefix` chains every addition
    // through a store and a load.
    prefix.extend(line.iter().scan(0.0, |sum, x| {
        *sum += x;
        Some(*sum)
    }));
    let n = line.len();
    for (i, x) in line.iter_mut().enumerate() {
        *x = prefix[(i + half + 1).min(n)] - prefix[i.saturating_sub(half)];
    }
}

/// Chord distance between the undeformed gel points along two unit directions.
pub fn surface_distance(radius: f64, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    radius * (a - b).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hertz_exterior_is_continuous_and_decays() {
        assert!((hertz_exterior(1.0) - 1.0).abs() < 1e-12);
        assert!(hertz_exterior(2.0) < 0.5 && hertz_exterior(2.0) > 0.4);
        // Far field ~ (8/3π)/ρ.
        let far = hertz_exterior(50.0) * 50.0;
        assert!((far - 8.0 / (3.0 * std::f64::consts::PI)).abs() < 1e-3, "{far}");
    }

    #[test]
    fn hertz_table_matches_the_formula() {
        for &rho in &[1.0, 1.05, 1.3, 2.0, 7.0, 40.0] {
            let err = (hertz_exterior_table(1.0 / rho) - hertz_exterior(rho)).abs();
            assert!(err < 2e-3, "ρ = {rho}: {err}");
        }
    }

    #[test]
    fn max_filter_matches_brute_force() {
        let (w, h, half) = (13, 9, 3);
        let values: Vec<f64> = (0..w * h).map(|i| ((i * 7919) % 101) as f64).collect();
        let fast = square_max_filter(&values, w, half);
        for v in 0..h {
            for u in 0..w {
                let mut best = f64::MIN;
                for vv in v.saturating_sub(half)..=(v + half).min(h - 1) {
                    for uu in u.saturating_sub(half)..=(u + half).min(w - 1) {
                        best = best.max(values[vv * w + uu]);
                    }
                }
                assert_eq!(fast[v * w + u], best);
            }
        }
    }

    #[test]
    fn nearest_seed_is_exact() {
        let (w, h) = (40, 30);
        let mut seeds = vec![false; w * h];
        for &(u, v) in &[(3, 4), (30, 20), (15, 29), (39, 0)] {
            seeds[v * w + u] = true;
        }
        let near = nearest_seed(&seeds, w, h);
        for v in 0..h {
            for u in 0..w {
                let (su, sv) = near[v * w + u].unwrap();
                let got = ((u as f64 - su as f64).powi(2) + (v as f64 - sv as f64).powi(2)).sqrt();
                let exact = [(3, 4), (30, 20), (15, 29), (39, 0)]
                    .iter()
                    .map(|&(a, b): &(i32, i32)| ((u as f64 - a as f64).powi(2) + (v as f64 - b as f64).powi(2)).sqrt())
                    .fold(f64::MAX, f64::min);
                assert!((got - exact).abs() < 1e-12, "({u},{v}) {got} vs {exact}");
            }
        }
    }

    #[test]
    fn nearest_seed_is_exact_on_scattered_seeds() {
        let (w, h) = (37, 23);
        let seeds: Vec<bool> = (0..w * h).map(|i| (i * 2654435761usize) % 97 < 5).collect();
        let seed_at: Vec<(usize, usize)> = (0..w * h).filter(|&i| seeds[i]).map(|i| (i % w, i / w)).collect();
        let near = nearest_seed(&seeds, w, h);
        let d2 = |u: usize, v: usize, (a, b): (usize, usize)| (u.abs_diff(a).pow(2) + v.abs_diff(b).pow(2)) as u64;
        for v in 0..h {
            for u in 0..w {
                let (su, sv) = near[v * w + u].unwrap();
                assert!(seeds[sv as usize * w + su as usize], "({u},{v}) points at a non-seed");
                let exact = seed_at.iter().map(|&s| d2(u, v, s)).min().unwrap();
                assert_eq!(d2(u, v, (su as usize, sv as usize)), exact, "({u},{v})");
            }
        }
        assert!(nearest_seed(&vec![false; w * h], w, h).iter().all(Option::is_none));
    }

    #[test]
    fn boundary_depth_is_averaged_along_the_boundary() {
        let (w, h) = (9, 9);
        let mut depth = vec![f64::NAN; w * h];
        for v in 2..7 {
            for u in 2..7 {
                depth[v * w + u] = if u % 2 == 0 { 1.0 } else { 3.0 };
            }
        }
        let edge = smoothed_boundary_depth(&depth, w, h, 1);
        assert!(edge[4 * w + 4].is_nan(), "interior is not boundary");
        assert!(edge[2 * w + 2].is_finite() && edge[0].is_nan());
        // Along the top edge the mean of neighbours 1, 3, 1 or 3, 1, 3 (and the row below's ends).
        assert!(edge[2 * w + 4] > 1.0 && edge[2 * w + 4] < 3.0);
    }

    #[test]
    fn box_sum_matches_brute_force() {
        for (w, h, half) in [(13, 9, 3), (5, 11, 4), (7, 3, 5), (1, 6, 2)] {
            let values: Vec<f64> = (0..w * h).map(|i| ((i * 7919) % 101) as f64 - 50.0).collect();
            let mut fast = values.clone();
            box_sum(&mut fast, w, half);
            for v in 0..h {
                for u in 0..w {
                    let mut sum = 0.0;
                    for vv in v.saturating_sub(half)..=(v + half).min(h - 1) {
                        for uu in u.saturating_sub(half)..=(u + half).min(w - 1) {
                            sum += values[vv * w + uu];
                        }
                    }
                    assert!((fast[v * w + u] - sum).abs() < 1e-9, "{w}x{h}±{half} at ({u},{v})");
                }
            }
        }
    }

    #[test]
    fn blur_keeps_constants_and_spreads_steps() {
        let (w, h) = (10, 6);
        let mut flat = vec![2.0; w * h];
        box_blur_twice(&mut flat, w, h, 2);
        assert!(flat.iter().all(|&x| (x - 2.0).abs() < 1e-12));
        let mut step: Vec<f64> = (0..w * h).map(|i| if i % w < 5 { 0.0 } else { 1.0 }).collect();
        box_blur_twice(&mut step, w, h, 2);
        assert!(step[4] > 0.0 && step[4] < 0.5 && step[5] > 0.5 && step[5] < 1.0, "{step:?}");
    }

    #[test]
    fn outside_contact_starts_at_the_edge_and_vanishes() {
        let gel = GelModel::default();
        assert!((gel.outside_contact(1e-3, 0.0, 2e-3) - 1e-3).abs() < 1e-12);
        assert_eq!(gel.outside_contact(1e-3, 7e-3, 2e-3), 0.0);
        assert!(gel.outside_contact(1e-3, 1e-3, 2e-3) < 1e-3);
    }
}
