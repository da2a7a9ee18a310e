//! Perception on presses rendered by `pinch-sim` (the physically modelled gel), against the
//! renderer's ground truth.
//!
//! Scenes: 1–4 catalogue objects lying flat on the gel (resting on the tangent plane at their
//! contact: object z along the gel normal, random yaw, a pan-head screw tilted onto its head's
//! bearing edge and its tip), each pressed 3.5–5.5 mm (geometric overlap) at a random point of
//! the cap θ ≤ 60°; a scene is kept only when the rendered contacts (mask regions) of every two
//! objects are at least 2 mm apart. Ground truth per object: the centroid of the gel points of its
//! contact pixels that are deformed beyond the threshold (what its cluster should hold), and for
//! elongated objects the object's long axis (local x) in the gel's tangent plane at the contact.
//!
//! `PINCH_PRESSES=N` changes the number of scenes (default 100, to keep `cargo test` short; the
//! issue's check is `PINCH_PRESSES=500 cargo test --release -p pinch-tactile --test
//! perception_render -- --nocapture`, which prints the figures; about 3 min on the 2-core
//! machine). `PINCH_PRESS_SEED=S` draws another set of scenes (default 2024), and
//! `PINCH_PRESS_CASES=271,304` perceives only those scenes of it and reports without asserting.
//!
//! Each scene draws from its own seeded stream (seed S, stream = case number), so the scenes
//! are rendered and perceived in parallel and a case is the same scene at any `PINCH_PRESSES`.
//!
//! Measured on 500 scenes: 72.0 % right cluster counts (360), 96.3 % over the 273 scenes where
//! every object's deformed region (δ > 3 mm) is one piece at DBSCAN's eps. The paper's DBSCAN
//! counts the pieces of a contact: a resting screw presses in with its head and its tip, a paper
//! clip or a washer with two stretches of wire, and nothing in the depth image tells them from two
//! objects 2 mm apart. Centroid error median 0.08 mm, 88.2 % of 915 objects within 0.5 mm, 98.1 %
//! of the 797 objects deformed in one piece. Long axis within 1.6° for the screws, the capsule and
//! the dowel pin (the 32 of 57 single elongated objects seen as one cluster). With the pieces of a
//! contact joined (`PerceptionConfig::join_pieces`, `pinch_tactile::saddle`, whose rule was fitted
//! to these scenes and to those of seed 2025, and bounded after reading the misses of seed 2026;
//! DBSCAN's deformed noise joins in pieces too): 499 of 500 right (99.8 %), 99.9 % of the 1246
//! centroids of the scenes counted right within 0.5 mm (max 0.51 mm), long axis within 1.6° for
//! all 57 single elongated objects. On seeds 2027 and 2028, which no choice of the rule saw: 497
//! and 498 of 500 (DBSCAN alone 326 and 337), 100 % of the centroids within 0.5 mm (max 0.49 and
//! 0.38 mm), long axis within 1.4°. Measured besides over each cluster's whole contact region
//! (`PerceptionConfig::measure_full_region`, `pinch_tactile::region`), the joined clusters place
//! every one of the 6215 centroids of seeds 2024–2028 within 0.05 mm of the truth (max 0.020,
//! 0.029, 0.026, 0.047 and 0.032 mm), long axis within 0.45°. The assertions below are floors
//! under these figures; with `PINCH_PRESSES=500` the joined floor is the 99 %, and the
//! whole-region bound is the 0.5 mm on every centroid. The report lists every joined
//! centroid off by more than 0.5 mm with its scene. Before the noise joined, four centroids of
//! the 6212 were off by 0.51–4.10 mm over the whole region: pieces of an object (a screw's tip,
//! 600 pixels of which 34 were sampled) whose every sampled point was noise, farther than eps
//! from their cluster, and seed 2025's case 271, whose screw's head piece was the fifth cluster
//! that the cap dropped; now each joins its object (`pinch_tactile::saddle`).
//!
//! On the earlier single stream of scenes (68.0 %, 94.6 % one-piece), the pieces were measured
//! apart: the bottleneck deformation between two pieces of one object, 1.9–3.0 mm, and between
//! two objects, up to 2.5 mm, overlap; so do their gaps, 0.9–2.6 mm; over all 977 pairs of DBSCAN
//! clusters in 300 scenes, a linear rule on gap, bottleneck and bottleneck / depth fitted to those
//! very pairs still erred on 13; and 101 of the 117 centroids off by more than 0.5 mm belonged to
//! objects deformed in two pieces, of which one became the cluster.

use nalgebra::{Isometry3, Point3, Rotation3, UnitQuaternion, Vector3};
use pinch_sim::objects::Geometry;
use pinch_sim::tactile::{PlacedObject, RenderOptions, TactileRender, press_to_depth, render};
use pinch_tactile::dbscan::{DbscanParams, dbscan};
use pinch_tactile::perceive::axis_angle_rad;
use pinch_tactile::sensor::{Calibration, DirectionMap};
use pinch_tactile::{Perceiver, Perception, PerceptionConfig, PieceJoin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Fraction of scenes whose cluster count must equal the object count (measured: see the report).
const MIN_RIGHT_COUNT: f64 = 0.6;
/// The same over the scenes where every object's deformed region is one piece at DBSCAN's eps.
const MIN_RIGHT_COUNT_ONE_PIECE: f64 = 0.9;
/// Fraction of scenes counted right with the pieces of a contact joined (`PieceJoin::default()`).
const MIN_RIGHT_COUNT_JOINED: f64 = 0.99;
/// Fraction of those scenes' objects whose centroid lies within 0.5 mm of the truth.
const MIN_WITHIN_HALF_MM_JOINED: f64 = 0.98;
/// The bound on every centroid error, met joined (noise pieces included) and measured
/// over each cluster's whole contact region (seen over seeds 2024–2028: at most 0.03 mm).
const MAX_CENTROID_ERROR_MEASURED_MM: f64 = 0.5;
/// Fraction of correctly counted objects whose centroid must lie within 0.5 mm of the truth.
const MIN_WITHIN_HALF_MM: f64 = 0.8;
/// The same over the objects whose deformed region is one piece.
const MIN_WITHIN_HALF_MM_ONE_PIECE: f64 = 0.95;
/// The bound on the long-axis error of elongated objects.
const MAX_AXIS_ERROR_DEG: f64 = 5.0;

/// Screws lying flat, the capsule and the dowel pin.
const ELONGATED: [u8; 9] = [1, 2, 3, 4, 7, 8, 9, 11, 20];

struct Scene {
    objects: Vec<PlacedObject>,
    render: TactileRender,
}

/// The tilt about the object's y axis at which it rests on a plane: 0, except for a pan-head
/// screw, which rests on the bearing edge of its head and the crest at its tip, tip down by
/// atan((head radius − major radius) / (bearing-face-to-tip distance)), 6–22° for the catalogue.
fn resting_tilt_rad(label: u8) -> f64 {
    let Ok(object) = pinch_sim::objects::object(label) else { return 0.0 };
    match object.geometry {
        Geometry::PanHeadScrew { thread, length_m, head_diameter_m, .. } => {
            ((0.5 * head_diameter_m - thread.r_major) / (length_m - thread.depth)).atan()
        }
        _ => 0.0,
    }
}

/// One object lying flat (resting on the tangent plane), pressed `depth_m` into the gel along
/// direction `dir`.
fn place(calib: &Calibration, label: u8, dir: &Vector3<f64>, yaw: f64, depth_m: f64) -> Option<PlacedObject> {
    let half_z = pinch_sim::objects::object(label).ok()?.half_extents_m[2];
    let resting = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -resting_tilt_rad(label));
    let at_apex = Isometry3::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, calib.radius_m() + half_z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * resting,
    );
    let pressed = press_to_depth(calib, &[PlacedObject { label, pose_tip: at_apex }], depth_m).ok()?;
    let tilt = Rotation3::rotation_between(&Vector3::z(), dir).unwrap_or_else(Rotation3::identity);
    Some(PlacedObject { label, pose_tip: Isometry3::from_parts(Default::default(), tilt.into()) * pressed[0].pose_tip })
}

fn direction(theta: f64, phi: f64) -> Vector3<f64> {
    Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
}

/// The gel points of the pixels where `keep` holds.
fn gel_points(depth: &[f32], map: &DirectionMap, keep: impl Fn(usize) -> bool) -> Vec<Point3<f32>> {
    (0..depth.len())
        .filter(|&i| keep(i) && depth[i].is_finite())
        .filter_map(|i| map.at_index(i).map(|d| Point3::from(d * depth[i])))
        .collect()
}

/// Whether two point sets come within `gap` of each other (single linkage through DBSCAN with
/// min_samples 1 on their union).
fn within(a: &[Point3<f32>], b: &[Point3<f32>], gap: f64) -> bool {
    let union: Vec<Point3<f32>> = a.iter().chain(b).copied().collect();
    let c = dbscan(&union, &DbscanParams { eps_m: gap, min_samples: 1 }).unwrap();
    let labels_a: std::collections::HashSet<_> = c.labels[..a.len()].iter().collect();
    c.labels[a.len()..].iter().any(|l| labels_a.contains(l))
}

/// A random object and a random contact direction on the cap θ ≤ 60° that leaves room to the
/// objects already placed (a lenient pre-check; the rendered contacts decide).
fn choose_spot(rng: &mut ChaCha8Rng, placed: &[(Vector3<f64>, f64)]) -> Option<(u8, Vector3<f64>, f64)> {
    for _ in 0..20 {
        let label = rng.random_range(1..=20u8);
        let h = pinch_sim::objects::object(label).ok()?.half_extents_m;
        // A flat object touches a 15.5 mm gel pressed ~5 mm within ~8 mm of its centre at most.
        let reach = h[0].max(h[1]).min(0.008);
        for _ in 0..30 {
            let dir =
                direction(rng.random_range(0.0..60f64.to_radians()), rng.random_range(0.0..std::f64::consts::TAU));
            if placed.iter().all(|(d, r)| d.angle(&dir) * 0.0115 > 0.7 * (reach + r) + 0.002) {
                return Some((label, dir, reach));
            }
        }
    }
    None
}

fn make_scene(calib: &Calibration, map: &DirectionMap, rng: &mut ChaCha8Rng, count: usize, seed: u64) -> Option<Scene> {
    let mut objects = Vec::new();
    let mut dirs: Vec<(Vector3<f64>, f64)> = Vec::new();
    for _ in 0..count {
        let (label, dir, reach) = choose_spot(rng, &dirs)?;
        let object =
            place(calib, label, &dir, rng.random_range(0.0..std::f64::consts::PI), rng.random_range(0.0035..0.0055))?;
        objects.push(object);
        dirs.push((dir, reach));
    }
    let render = render(calib, &objects, &RenderOptions { seed, ..Default::default() }).ok()?;
    let contacts: Vec<Vec<Point3<f32>>> =
        (0..count).map(|k| gel_points(render.depth.r_m(), map, |i| render.mask[i] as usize == k + 1)).collect();
    for j in 0..count {
        if contacts[j].is_empty() {
            return None;
        }
        for k in j + 1..count {
            if within(&contacts[j], &contacts[k], 0.002) {
                return None;
            }
        }
    }
    Some(Scene { objects, render })
}

/// Ground truth of which object deformed each pixel: the deformed pixels (δ > threshold) connected
/// in the image, through deformed pixels, to an object's contact (its mask region) belong to that
/// object (breadth-first from the contact pixels; 0 for none).
fn deformed_owner(calib: &Calibration, render: &TactileRender, threshold: f32) -> Vec<u8> {
    let (w, h) = (calib.width() as usize, calib.height() as usize);
    let r0 = calib.radius_m() as f32;
    let deformed: Vec<bool> = render.depth.r_m().iter().map(|&r| r0 - r > threshold).collect();
    let mut owner: Vec<u8> = (0..w * h).map(|i| if deformed[i] { render.mask[i] } else { 0 }).collect();
    let mut queue: std::collections::VecDeque<usize> = (0..w * h).filter(|&i| owner[i] > 0).collect();
    while let Some(i) = queue.pop_front() {
        let (u, v) = (i % w, i / w);
        let neighbours =
            [(u > 0).then(|| i - 1), (u + 1 < w).then(|| i + 1), (v > 0).then(|| i - w), (v + 1 < h).then(|| i + w)];
        for j in neighbours.into_iter().flatten() {
            if deformed[j] && owner[j] == 0 {
                owner[j] = owner[i];
                queue.push_back(j);
            }
        }
    }
    owner
}

/// Per object: the kept cluster holding most of its contact pixels.
fn match_clusters(p: &Perception, mask: &[u8], count: usize) -> Vec<Option<usize>> {
    (0..count)
        .map(|k| {
            let votes = |c: &pinch_tactile::Cluster| {
                c.point_indices.iter().filter(|&&i| mask[p.source_index[i as usize] as usize] as usize == k + 1).count()
            };
            let best = (0..p.clusters.len()).max_by_key(|&c| votes(&p.clusters[c]))?;
            (votes(&p.clusters[best]) > 0).then_some(best)
        })
        .collect()
}

/// How one perception of a scene compares with its ground truth.
#[derive(Default)]
struct Judged {
    /// What perception counted instead, when the cluster count was wrong.
    failure: Option<String>,
    /// Centroid errors of the matched objects, and whether each object deformed in one piece
    /// (only when the count was right).
    centroid_errors_mm: Vec<(f64, bool)>,
    /// (label, degrees) for a single elongated object counted right.
    axis_errors_deg: Vec<(u8, f64)>,
    /// The objects whose centroid lies more than 0.5 mm off, described for the report.
    far_centroids: Vec<String>,
}

impl Judged {
    fn right_count(&self) -> bool {
        self.failure.is_none()
    }
}

/// What perception made of one scene: with the paper's DBSCAN, and with the pieces of a contact
/// joined (`join_pieces`).
#[derive(Default)]
struct CaseOutcome {
    rejected_scenes: usize,
    one_piece: bool,
    single_elongated: bool,
    paper: Judged,
    joined: Judged,
    /// Joined, and each cluster measured over its whole contact region (`measure_full_region`).
    measured: Judged,
}

/// Scene `case` (its own seeded random stream, so that cases run in parallel and still give the
/// same scenes), perceived and compared with the renderer's ground truth.
fn run_case(
    calib: &Calibration,
    map: &DirectionMap,
    perceivers: [&Perceiver; 3],
    seed: u64,
    case: usize,
) -> CaseOutcome {
    let [perceiver, joining, measuring] = perceivers;
    let config = perceiver.config();
    let count = 1 + case % 4;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(case as u64);
    let mut outcome = CaseOutcome::default();
    let scene = loop {
        if let Some(scene) = make_scene(calib, map, &mut rng, count, case as u64) {
            break scene;
        }
        outcome.rejected_scenes += 1;
        assert!(outcome.rejected_scenes < 200, "case {case}: scene generation keeps failing");
    };
    let p = perceiver.perceive_depth(&scene.render.depth).unwrap();
    let owner = deformed_owner(calib, &scene.render, config.deformation_threshold_m as f32);
    let pieces: Vec<usize> = (0..count)
        .map(|k| {
            let region = gel_points(scene.render.depth.r_m(), map, |i| owner[i] as usize == k + 1);
            dbscan(&region, &DbscanParams { eps_m: config.dbscan.eps_m, min_samples: 1 }).unwrap().cluster_count
        })
        .collect();
    outcome.one_piece = pieces.iter().all(|&n| n == 1);
    outcome.single_elongated = count == 1 && ELONGATED.contains(&scene.objects[0].label);
    let truth =
        Truth { scene: &scene, map, owner: &owner, pieces: &pieces, single_elongated: outcome.single_elongated };
    outcome.paper = truth.judge(&p, case);
    outcome.joined = truth.judge(&joining.perceive_depth(&scene.render.depth).unwrap(), case);
    outcome.measured = truth.judge(&measuring.perceive_depth(&scene.render.depth).unwrap(), case);
    outcome
}

/// A scene's ground truth, to judge perceptions of it by.
struct Truth<'a> {
    scene: &'a Scene,
    map: &'a DirectionMap,
    /// Which object deformed each pixel ([`deformed_owner`]).
    owner: &'a [u8],
    /// In how many pieces each object's deformed region lies.
    pieces: &'a [usize],
    single_elongated: bool,
}

impl Truth<'_> {
    /// The centroid of the gel points object `k` deformed.
    fn centre(&self, k: usize) -> Option<Vector3<f64>> {
        let truth = gel_points(self.scene.render.depth.r_m(), self.map, |i| self.owner[i] as usize == k + 1);
        let sum = truth.iter().fold(Vector3::zeros(), |s, q| s + q.coords.cast::<f64>());
        (!truth.is_empty()).then(|| sum / truth.len() as f64)
    }

    fn judge(&self, p: &Perception, case: usize) -> Judged {
        let count = self.scene.objects.len();
        let labels: Vec<u8> = self.scene.objects.iter().map(|o| o.label).collect();
        let mut judged = Judged::default();
        if p.clusters.len() != count {
            let sizes: Vec<usize> = p.clusters.iter().map(|c| c.point_count()).collect();
            let in_pieces = self.pieces.iter().any(|&n| n > 1);
            judged.failure = Some(format!(
                "case {case}: objects {labels:?}, {} clusters {sizes:?} of {} DBSCAN{}",
                p.clusters.len(),
                p.dbscan_cluster_count,
                if in_pieces { " (an object deformed in pieces)" } else { "" }
            ));
            return judged;
        }
        for (k, matched) in match_clusters(p, &self.scene.render.mask, count).iter().enumerate() {
            let (Some(c), Some(centre)) = (matched, self.centre(k)) else { continue };
            let cluster = &p.clusters[*c];
            let error_mm = (cluster.centroid_m.coords - centre).norm() * 1e3;
            judged.centroid_errors_mm.push((error_mm, self.pieces[k] == 1));
            if error_mm > 0.5 {
                judged.far_centroids.push(format!(
                    "case {case}: object {k} (label {}, deformed in {} piece(s)) of {labels:?}, off by {error_mm:.2} mm, its cluster {} points; clusters {:?} of {} DBSCAN",
                    labels[k],
                    self.pieces[k],
                    cluster.point_count(),
                    p.clusters.iter().map(|c| c.point_count()).collect::<Vec<_>>(),
                    p.dbscan_cluster_count
                ));
            }
            if self.single_elongated {
                let object = &self.scene.objects[k];
                judged.axis_errors_deg.push((object.label, axis_error_deg(cluster, object)));
            }
        }
        judged
    }
}

/// The angle between a cluster's long axis and the object's, both in the gel's tangent plane at
/// the contact: the sensor sees no more, and a resting screw's tilt out of that plane is not in
/// its contact.
fn axis_error_deg(cluster: &pinch_tactile::Cluster, object: &PlacedObject) -> f64 {
    let normal = cluster.centroid_m.coords.normalize();
    let in_plane = |a: Vector3<f64>| a - normal * a.dot(&normal);
    let axis = in_plane(object.pose_tip.rotation * Vector3::x());
    axis_angle_rad(&in_plane(cluster.axes[0]), &axis).to_degrees()
}

/// `PINCH_PRESS_CASES=271,304`: only these scenes, to read one case's report (no assertions).
fn chosen_cases() -> Option<Vec<usize>> {
    let list = std::env::var("PINCH_PRESS_CASES").ok()?;
    let parsed: Result<Vec<usize>, _> = list.split(',').map(|s| s.trim().parse()).collect();
    Some(
        parsed
            .unwrap_or_else(|e| panic!("PINCH_PRESS_CASES={list:?}: expected case numbers separated by commas ({e})")),
    )
}

#[test]
fn rendered_presses_are_counted_located_and_oriented() {
    let calib = Calibration::densetact_default();
    let map = calib.direction_map();
    let perceiver = Perceiver::new(&calib, PerceptionConfig::default()).unwrap();
    let joining_config = PerceptionConfig { join_pieces: Some(PieceJoin::default()), ..PerceptionConfig::default() };
    let joining = Perceiver::new(&calib, joining_config).unwrap();
    let measuring = Perceiver::new(&calib, PerceptionConfig { measure_full_region: true, ..joining_config }).unwrap();
    let cases: usize = std::env::var("PINCH_PRESSES").ok().and_then(|s| s.parse().ok()).unwrap_or(100);
    let seed: u64 = std::env::var("PINCH_PRESS_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(2024);
    let chosen = chosen_cases();
    let report_only = chosen.is_some();
    let case_numbers: Vec<usize> = chosen.unwrap_or_else(|| (0..cases).collect());
    let cases = case_numbers.len();
    let outcomes: Vec<CaseOutcome> = case_numbers
        .into_par_iter()
        .map(|case| run_case(&calib, &map, [&perceiver, &joining, &measuring], seed, case))
        .collect();
    let tally = |f: fn(&CaseOutcome) -> bool| outcomes.iter().filter(|o| f(o)).count();
    let right_count = tally(|o| o.paper.right_count());
    let one_piece_scenes = tally(|o| o.one_piece);
    let right_one_piece = tally(|o| o.paper.right_count() && o.one_piece);
    let single_elongated = tally(|o| o.single_elongated);
    let rejected: usize = outcomes.iter().map(|o| o.rejected_scenes).sum();
    let mut errors_mm: Vec<f64> = outcomes.iter().flat_map(|o| &o.paper.centroid_errors_mm).map(|e| e.0).collect();
    let one_piece_errors_mm: Vec<f64> =
        outcomes.iter().flat_map(|o| &o.paper.centroid_errors_mm).filter(|e| e.1).map(|e| e.0).collect();
    let axis_errors_deg: Vec<(u8, f64)> =
        outcomes.iter().flat_map(|o| o.paper.axis_errors_deg.iter().copied()).collect();
    errors_mm.sort_by(f64::total_cmp);
    // NaN when no scene was counted right (a `PINCH_PRESS_CASES` choice of misses).
    let quantile = |q: f64| {
        let last = errors_mm.len().saturating_sub(1);
        errors_mm.get(((q * last as f64).round() as usize).min(last)).copied().unwrap_or(f64::NAN)
    };
    let within_half = |errors: &[f64]| errors.iter().filter(|&&e| e <= 0.5).count() as f64 / errors.len().max(1) as f64;
    let (within_half_mm, one_piece_within_half_mm) = (within_half(&errors_mm), within_half(&one_piece_errors_mm));
    let smooth_axis =
        |labels: &[u8]| axis_errors_deg.iter().filter(|a| labels.contains(&a.0)).map(|a| a.1).fold(0.0, f64::max);
    let (capsule_pin_deg, screw_deg) = (smooth_axis(&[11, 20]), smooth_axis(&[1, 2, 3, 4, 7, 8, 9]));
    eprintln!(
        "{right_count}/{cases} right cluster counts ({rejected} scenes rejected for contacts closer than 2 mm), \
         {right_one_piece}/{one_piece_scenes} where every object's deformed region is one piece; \
         centroid error over {} objects: median {:.3} mm, p90 {:.3} mm, p99 {:.3} mm, max {:.3} mm, {:.1} % within 0.5 mm ({:.1} % of the {} objects deformed in one piece); \
         long-axis error: capsule and dowel pin max {capsule_pin_deg:.2}°, screws max {screw_deg:.2}° (the {} of {single_elongated} single elongated objects seen as one cluster)",
        errors_mm.len(),
        quantile(0.5),
        quantile(0.9),
        quantile(0.99),
        quantile(1.0),
        100.0 * within_half_mm,
        100.0 * one_piece_within_half_mm,
        one_piece_errors_mm.len(),
        axis_errors_deg.len()
    );
    let joined_right = tally(|o| o.joined.right_count());
    let joined_errors_mm: Vec<f64> = outcomes.iter().flat_map(|o| &o.joined.centroid_errors_mm).map(|e| e.0).collect();
    let joined_within_half_mm = within_half(&joined_errors_mm);
    let joined_max_mm = joined_errors_mm.iter().copied().fold(0.0, f64::max);
    let joined_axis_deg: Vec<(u8, f64)> =
        outcomes.iter().flat_map(|o| o.joined.axis_errors_deg.iter().copied()).collect();
    let joined_axis_max_deg = joined_axis_deg.iter().map(|a| a.1).fold(0.0, f64::max);
    eprintln!(
        "with the pieces of a contact joined (join_pieces, the measured rule): {joined_right}/{cases} right cluster counts, \
         {:.1} % of {} centroids within 0.5 mm (max {joined_max_mm:.3} mm), \
         long-axis error max {joined_axis_max_deg:.2}° over the {} of {single_elongated} single elongated objects counted right",
        100.0 * joined_within_half_mm,
        joined_errors_mm.len(),
        joined_axis_deg.len()
    );
    let measured_errors_mm: Vec<f64> =
        outcomes.iter().flat_map(|o| &o.measured.centroid_errors_mm).map(|e| e.0).collect();
    let measured_within_half_mm = within_half(&measured_errors_mm);
    let measured_max_mm = measured_errors_mm.iter().copied().fold(0.0, f64::max);
    let measured_axis_max_deg =
        outcomes.iter().flat_map(|o| o.measured.axis_errors_deg.iter().map(|a| a.1)).fold(0.0, f64::max);
    eprintln!(
        "joined and measured over the whole contact region (measure_full_region): {:.2} % of {} centroids within 0.5 mm \
         (max {measured_max_mm:.3} mm), long-axis error max {measured_axis_max_deg:.2}°",
        100.0 * measured_within_half_mm,
        measured_errors_mm.len()
    );
    for f in outcomes.iter().filter_map(|o| o.joined.failure.as_ref()) {
        eprintln!("  wrong count, joined: {f}");
    }
    for f in outcomes.iter().flat_map(|o| &o.joined.far_centroids) {
        eprintln!("  centroid off, joined: {f}");
    }
    for f in outcomes.iter().flat_map(|o| &o.measured.far_centroids) {
        eprintln!("  centroid off, joined and measured over the whole region: {f}");
    }
    for f in outcomes.iter().filter_map(|o| o.paper.failure.as_ref()) {
        eprintln!("  wrong count: {f}");
    }
    eprintln!("  axis errors (label, degrees): {axis_errors_deg:?}");
    if report_only {
        eprintln!("  PINCH_PRESS_CASES chose the scenes: the report only, no assertions");
        return;
    }
    // Measured floors (see the module docs): the paper's DBSCAN counts the pieces of a contact,
    // and a pan-head screw or a paper clip lying flat often touches in two pieces.
    assert!(
        right_count as f64 >= MIN_RIGHT_COUNT * cases as f64,
        "{right_count}/{cases} presses gave the right cluster count"
    );
    assert!(quantile(0.5) <= 0.2, "median centroid error {:.3} mm", quantile(0.5));
    assert!(within_half_mm >= MIN_WITHIN_HALF_MM, "{:.1} % of centroids within 0.5 mm", 100.0 * within_half_mm);
    assert!(
        one_piece_within_half_mm >= MIN_WITHIN_HALF_MM_ONE_PIECE,
        "{:.1} % of one-piece centroids within 0.5 mm",
        100.0 * one_piece_within_half_mm
    );
    assert!(
        joined_right as f64 >= MIN_RIGHT_COUNT_JOINED * cases as f64,
        "{joined_right}/{cases} presses gave the right cluster count with the pieces joined"
    );
    assert!(
        joined_within_half_mm >= MIN_WITHIN_HALF_MM_JOINED,
        "{:.1} % of centroids within 0.5 mm with the pieces joined",
        100.0 * joined_within_half_mm
    );
    assert!(
        measured_max_mm <= MAX_CENTROID_ERROR_MEASURED_MM,
        "a centroid measured over the whole contact region is {measured_max_mm:.3} mm off"
    );
    assert!(
        measured_axis_max_deg <= MAX_AXIS_ERROR_DEG,
        "measured: long axis off by up to {measured_axis_max_deg:.2}°"
    );
    let one_piece_rate = right_one_piece as f64 / one_piece_scenes.max(1) as f64;
    assert!(one_piece_rate >= MIN_RIGHT_COUNT_ONE_PIECE, "{right_one_piece}/{one_piece_scenes} one-piece scenes");
    assert!(cases < 40 || !axis_errors_deg.is_empty());
    assert!(capsule_pin_deg <= MAX_AXIS_ERROR_DEG, "capsule / dowel pin axis off by up to {capsule_pin_deg:.2}°");
    assert!(screw_deg <= MAX_AXIS_ERROR_DEG, "screw axis off by up to {screw_deg:.2}°");
    assert!(joined_axis_max_deg <= MAX_AXIS_ERROR_DEG, "joined: long axis off by up to {joined_axis_max_deg:.2}°");
}
