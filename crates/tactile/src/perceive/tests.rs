//! Perception on synthetic presses: indentations of the reference sphere drawn directly in the
//! depth image (the renderer's physically modelled presses are tested in `tests/perception_*.rs`).

use super::*;
use crate::dbscan::DbscanError;
use nalgebra::Unit;

fn calib() -> Calibration {
    Calibration::densetact_default()
}

/// An indentation: every pixel whose direction lies within `half_width_rad` of the great-circle
/// arc from `a` to `b` is pushed in by `depth_m`.
struct Indent {
    a: Vector3<f64>,
    b: Vector3<f64>,
    half_width_rad: f64,
    depth_m: f64,
}

fn dir(theta_deg: f64, phi_deg: f64) -> Vector3<f64> {
    let (t, p) = (theta_deg.to_radians(), phi_deg.to_radians());
    Vector3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos())
}

fn angle_to_arc(d: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let n = a.cross(b);
    if n.norm() < 1e-12 {
        return axis_angle_rad(d, a).min(std::f64::consts::PI);
    }
    let n = Unit::new_normalize(n);
    let projected = d - n.into_inner() * d.dot(&n);
    let within = a.cross(&projected).dot(&n) >= 0.0 && projected.cross(b).dot(&n) >= 0.0;
    if within && projected.norm() > 1e-12 {
        d.dot(&n).abs().asin()
    } else {
        d.dot(a).clamp(-1.0, 1.0).acos().min(d.dot(b).clamp(-1.0, 1.0).acos())
    }
}

fn press(c: &Calibration, indents: &[Indent]) -> RadialDepth {
    let mut depth = c.reference_depth();
    let map = c.direction_map();
    for (i, r) in depth.r_m_mut().iter_mut().enumerate() {
        let Some(d) = map.at_index(i) else { continue };
        let d = d.cast::<f64>();
        for indent in indents {
            if angle_to_arc(&d, &indent.a, &indent.b) < indent.half_width_rad {
                *r = (*r).min((c.radius_m() - indent.depth_m) as f32);
            }
        }
    }
    depth
}

fn disc(centre: Vector3<f64>, half_width_deg: f64) -> Indent {
    Indent { a: centre, b: centre, half_width_rad: half_width_deg.to_radians(), depth_m: 0.004 }
}

#[test]
fn no_deformation_is_an_empty_perception() {
    let c = calib();
    let p = perceive(&c.reference_depth(), &c, &PerceptionConfig::default()).unwrap();
    assert!(p.clusters.is_empty());
    assert_eq!(p.deformed_count, 0);
    // Only the 4 % undeformed sample, and it is noise.
    assert!(p.points_m.len() > 100 && p.points_m.len() <= 5000, "{}", p.points_m.len());
    assert!(p.labels.iter().all(|&l| l == 0));
}

#[test]
fn one_disc_press_is_one_cluster_at_its_centre() {
    let c = calib();
    let centre = dir(20.0, 30.0);
    let depth = press(&c, &[disc(centre, 10.0)]);
    let p = perceive(&depth, &c, &PerceptionConfig::default()).unwrap();
    assert_eq!(p.clusters.len(), 1, "{:?}", p.clusters.iter().map(Cluster::point_count).collect::<Vec<_>>());
    let k = &p.clusters[0];
    assert_eq!(k.label, 1);
    // The pressed cap at r = R − 4 mm, its centroid along the centre direction.
    let on_axis = k.centroid_m.coords.normalize();
    assert!(axis_angle_rad(&on_axis, &centre).to_degrees() < 0.5);
    assert!((k.deformation_depth_m - 0.004).abs() < 1e-5, "{}", k.deformation_depth_m);
    // p_obj lies at the least deformed points: border points of the cap, or the cap itself.
    assert!(k.contact_m.coords.norm() > 0.0115 - 1e-4);
    let (u, v) = c.direction_to_pixel(&centre).unwrap();
    let image = k.image.unwrap();
    assert!((image.centre_px[0] - u).abs() < 3.0 && (image.centre_px[1] - v).abs() < 3.0, "{image:?} vs ({u}, {v})");
    assert_eq!(p.deformed_count, depth.r_m().iter().filter(|r| **r < 0.0125).count());
}

#[test]
fn presses_two_millimetres_apart_stay_apart() {
    let c = calib();
    // Four discs around θ = 30°, 90° apart in azimuth: centres 41.4° apart, 8.3 mm on the
    // 11.5 mm sphere they are pressed to; radii 3.15 mm leave 2 mm gaps.
    let rad_per_mm: f64 = 1.0 / 11.5;
    let half = (3.15 * rad_per_mm).to_degrees();
    let indents: Vec<Indent> = (0..4).map(|k| disc(dir(30.0, 90.0 * k as f64), half)).collect();
    let depth = press(&c, &indents);
    let p = perceive(&depth, &c, &PerceptionConfig::default()).unwrap();
    assert_eq!(p.clusters.len(), 4, "{:?}", p.clusters.iter().map(Cluster::point_count).collect::<Vec<_>>());
    let sizes: Vec<usize> = p.clusters.iter().map(Cluster::point_count).collect();
    assert!(sizes.windows(2).all(|w| w[0] >= w[1]), "largest first: {sizes:?}");
}

#[test]
fn elongated_press_gives_its_axis() {
    let c = calib();
    let (a, b) = (dir(25.0, 200.0), dir(25.0, 250.0));
    let depth = press(&c, &[Indent { a, b, half_width_rad: 4f64.to_radians(), depth_m: 0.0045 }]);
    let p = perceive(&depth, &c, &PerceptionConfig::default()).unwrap();
    assert_eq!(p.clusters.len(), 1);
    let chord = (b - a).normalize();
    let k = &p.clusters[0];
    assert!(
        axis_angle_rad(&k.axes[0], &chord).to_degrees() < 2.0,
        "{}",
        axis_angle_rad(&k.axes[0], &chord).to_degrees()
    );
    assert!(k.variances_m2[0] > 5.0 * k.variances_m2[1]);
}

#[test]
fn every_point_deformed_is_no_error() {
    let c = calib();
    let mut depth = c.reference_depth();
    depth.r_m_mut().iter_mut().filter(|r| r.is_finite()).for_each(|r| *r -= 0.004);
    let p = perceive(&depth, &c, &PerceptionConfig::default()).unwrap();
    assert_eq!(p.points_m.len(), 5000);
    assert_eq!(p.deformed_count, c.direction_map().inside_count());
    assert!(p.clusters.len() <= 4);
    assert_eq!(p, perceive(&depth, &c, &PerceptionConfig::default()).unwrap(), "deterministic");
}

#[test]
fn one_point_and_empty_clouds_are_empty_perceptions() {
    let c = calib();
    let config = PerceptionConfig::default();
    let one = perceive_cloud(&PointCloud::new(vec![Point3::new(0.0, 0.0, 0.011)]), &c, &config).unwrap();
    assert!(one.clusters.is_empty());
    assert_eq!(one.deformed_count, 1);
    let none = perceive_cloud(&PointCloud::default(), &c, &config).unwrap();
    assert!(none.clusters.is_empty() && none.points_m.is_empty());
}

#[test]
fn equal_clusters_are_ranked_deterministically() {
    // Two identical blobs, mirrored: equal sizes; the one first in input order is label 1.
    let c = calib();
    let blob = |x: f32| (0..200).map(move |i| Point3::new(x + (i % 10) as f32 * 1e-4, (i / 10) as f32 * 1e-4, 0.011));
    let points: Vec<Point3<f32>> = blob(-0.004).chain(blob(0.004)).collect();
    let p = perceive_cloud(&PointCloud::new(points), &c, &PerceptionConfig::default()).unwrap();
    assert_eq!(p.clusters.len(), 2);
    assert_eq!(p.clusters[0].point_count(), p.clusters[1].point_count());
    assert!(p.clusters[0].centroid_m.x < 0.0);
    assert_eq!(p.clusters[1].label, 2);
}

#[test]
fn sampling_is_seeded() {
    let c = calib();
    let depth = press(&c, &[disc(dir(10.0, 0.0), 25.0)]);
    let config = PerceptionConfig::default();
    let a = perceive(&depth, &c, &config).unwrap();
    let b = perceive(&depth, &c, &config).unwrap();
    assert_eq!(a, b);
    assert_eq!(a.points_m.len(), 5000, "truncated");
    let other = perceive(&depth, &c, &PerceptionConfig { seed: 7, ..config }).unwrap();
    assert_ne!(a.source_index, other.source_index);
    assert_eq!(other.clusters.len(), 1);
}

#[test]
fn sample_sizes_follow_the_fractions() {
    // 10 000 undeformed and 1000 deformed points, no truncation: about 400 undeformed kept.
    let r0 = vec![0.0155f32; 11_000];
    let r: Vec<f32> = (0..11_000).map(|i| if i % 11 == 0 { 0.011 } else { 0.0155 }).collect();
    let candidates = Candidates::scan(&r, &r0, DeformationLimits { threshold: 0.003, deepest: 0.013 }).unwrap();
    assert_eq!(candidates.deformed.len(), 1000);
    let chosen = candidates.sample(&PerceptionConfig { max_points: 100_000, ..Default::default() });
    assert!(chosen.windows(2).all(|w| w[0] < w[1]), "ascending, distinct");
    let undeformed = chosen.iter().filter(|&&i| i % 11 != 0).count();
    assert!((330..470).contains(&undeformed), "{undeformed}");
    assert_eq!(chosen.len() - undeformed, 1000);
    // Truncated: exactly max_points, split in proportion (1000 : ~400).
    let truncated = candidates.sample(&PerceptionConfig { max_points: 700, ..Default::default() });
    assert_eq!(truncated.len(), 700);
    let deformed = truncated.iter().filter(|&&i| i % 11 == 0).count();
    assert!((430..570).contains(&deformed), "{deformed}");
}

#[test]
fn bad_input_is_a_clear_error() {
    let c = calib();
    let config = PerceptionConfig::default();
    let small = RadialDepth::empty(320, 320);
    let err = perceive(&small, &c, &config).unwrap_err();
    assert!(err.to_string().contains("320×320") && err.to_string().contains("640×640"), "{err}");
    let mut depth = c.reference_depth();
    depth.r_m_mut()[640 * 300 + 310] = f32::INFINITY;
    let err = perceive(&depth, &c, &config).unwrap_err();
    assert!(err.to_string().contains("pixel (310, 300)"), "{err}");
    // A deformation image (δ, a few millimetres) read as radial depth: deeper than the gel goes.
    let mut delta = c.reference_depth();
    delta.r_m_mut().iter_mut().filter(|r| r.is_finite()).for_each(|r| *r = 0.002);
    let err = perceive(&delta, &c, &config).unwrap_err();
    assert!(matches!(err, PerceptionError::DeeperThanGel { .. }), "{err}");
    assert!(err.to_string().contains("closer than the gel can be pressed") && err.to_string().contains("δ"), "{err}");
    // 12 mm in, the calibration's largest indentation, is a reading; 13.5 mm is not.
    let mut deep = c.reference_depth();
    deep.r_m_mut()[640 * 320 + 320] = 0.0155 - 0.012;
    assert!(perceive(&deep, &c, &config).is_ok());
    deep.r_m_mut()[640 * 320 + 320] = 0.0155 - 0.0135;
    assert!(perceive(&deep, &c, &config).unwrap_err().to_string().contains("pixel (320, 320)"));
    let too_deep = PointCloud::new(vec![Point3::new(0.0, 0.0, 0.011), Point3::new(0.0, 0.0, 0.001)]);
    let err = perceive_cloud(&too_deep, &c, &config).unwrap_err().to_string();
    assert!(err.contains("point 1") && err.contains("closer than the gel"), "{err}");
    let nan_cloud = PointCloud::new(vec![Point3::new(0.0, 0.0, 0.01), Point3::new(f32::NAN, 0.0, 0.0)]);
    let err = perceive_cloud(&nan_cloud, &c, &config).unwrap_err();
    assert!(err.to_string().contains("point 1"), "{err}");
    let bad = PerceptionConfig { dbscan: DbscanParams { eps_m: -1.0, min_samples: 3 }, ..config };
    assert!(matches!(perceive_cloud(&nan_cloud, &c, &bad), Err(PerceptionError::Dbscan(DbscanError::BadEps(_)))));
}

#[test]
fn config_loads_from_toml() {
    let config =
        PerceptionConfig::from_toml_str("max_points = 3000\n[dbscan]\neps_m = 0.0015\nmin_samples = 12\n", "t.toml")
            .unwrap();
    assert_eq!(config.max_points, 3000);
    assert_eq!(config.dbscan.min_samples, 12);
    assert_eq!(config.deformation_threshold_m, 0.003, "missing keys keep the paper's defaults");
    let text = toml::to_string(&PerceptionConfig::default()).unwrap();
    assert_eq!(PerceptionConfig::from_toml_str(&text, "round trip").unwrap(), PerceptionConfig::default());
    let err = PerceptionConfig::from_toml_str("max_point = 3000\n", "typo.toml").unwrap_err();
    assert!(err.to_string().contains("typo.toml") && err.to_string().contains("max_point"), "{err}");
    let err = PerceptionConfig::from_toml_str("undeformed_fraction = 1.5\n", "f.toml").unwrap_err();
    assert!(err.to_string().contains("undeformed_fraction"), "{err}");
}

#[test]
fn label_image_marks_the_pressed_pixels() {
    let c = calib();
    let centre = dir(0.0, 0.0);
    let depth = press(&c, &[disc(centre, 12.0)]);
    let perceiver = Perceiver::new(&c, PerceptionConfig::default()).unwrap();
    let p = perceiver.perceive_depth(&depth).unwrap();
    let labels = perceiver.label_image(&depth, &p).unwrap();
    let pressed: Vec<usize> = (0..depth.r_m().len()).filter(|&i| depth.r_m()[i] < 0.0125).collect();
    let labelled = pressed.iter().filter(|&&i| labels.labels[i] == 1).count();
    assert!(labelled as f64 > 0.99 * pressed.len() as f64, "{labelled} of {}", pressed.len());
    assert_eq!(labels.labels[0], 0);
    // The cloud path paints the same pixels.
    let (cloud, _) = crate::sensor::depth_to_cloud(&c.direction_map(), &depth).unwrap();
    let pc = perceiver.perceive_cloud(&cloud).unwrap();
    assert_eq!(pc.clusters.len(), 1);
    let cloud_labels = perceiver.label_image_cloud(&cloud, &pc).unwrap();
    let agree = pressed.iter().filter(|&&i| cloud_labels.labels[i] == 1).count();
    assert!(agree as f64 > 0.95 * pressed.len() as f64, "{agree} of {}", pressed.len());
    let k = (&p.clusters[0], &pc.clusters[0]);
    assert!((k.0.centroid_m - k.1.centroid_m).norm() < 2e-4);
}

#[test]
fn overlay_and_colours() {
    let c = calib();
    let depth = press(&c, &[disc(dir(30.0, 0.0), 8.0)]);
    let perceiver = Perceiver::new(&c, PerceptionConfig::default()).unwrap();
    let p = perceiver.perceive_depth(&depth).unwrap();
    let labels = perceiver.label_image(&depth, &p).unwrap();
    let base = overlay::depth_preview(&depth, &c);
    assert_eq!(base.pixel(0, 0), [0, 0, 0]);
    let picture = overlay::overlay(&base, &labels, &p);
    let [u, v] = p.clusters[0].image.unwrap().centre_px;
    assert_eq!(picture.pixel(u.round() as u32 + 4, v.round() as u32), overlay::label_colour(1));
    assert_eq!(overlay::point_colours(&p).len(), p.points_m.len());
}

#[test]
fn bit_packing_matches_the_naive_loop() {
    let r0 = vec![0.0155f32; 150];
    let r: Vec<f32> = (0..150)
        .map(|i| {
            if (i * 7) % 5 == 0 {
                0.011
            } else if i % 13 == 0 {
                f32::NAN
            } else {
                0.015
            }
        })
        .collect();
    let limits = DeformationLimits { threshold: 0.003, deepest: 0.013 };
    let c = Candidates::scan(&r, &r0, limits).unwrap();
    let expected: Vec<u32> = (0..150).filter(|&i| r[i as usize] < 0.012).collect();
    assert_eq!(c.deformed, expected);
    assert_eq!(c.undeformed_count, (0..150).filter(|&i| (r[i] - 0.015).abs() < 1e-9).count());
    let mut bad = r.clone();
    bad[77] = -0.001;
    assert_eq!(Candidates::scan(&bad, &r0, limits).err(), Some(77));
}

#[test]
fn the_vector_scan_equals_the_scalar_rule() {
    // Both scans, per-pixel and uniform reference, against δ = r₀ − r > t in scalar f32, on
    // exact ties (powers of two, so that r₀ − r = t exactly), values one ulp either side, NaN
    // and an infinite radius.
    use rand::{Rng, SeedableRng};
    let (r0, threshold) = (2f32.powi(-6), 2f32.powi(-8));
    let tie = r0 - threshold;
    assert_eq!(r0 - tie, threshold);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let mut r: Vec<f32> = (0..1000)
        .map(|i| match i % 7 {
            0 => f32::NAN,
            1 => tie,
            2 => f32::from_bits(tie.to_bits() + 1),
            3 => f32::from_bits(tie.to_bits() - 1),
            _ => rng.random_range(0.010..0.016),
        })
        .collect();
    let deformed: Vec<u32> = (0..1000).filter(|&i| r0 - r[i as usize] > threshold).collect();
    let undeformed = r.iter().filter(|&&ri| r0 - ri <= threshold).count();
    let known = vec![u64::MAX; r.len().div_ceil(64)];
    let limits = DeformationLimits { threshold, deepest: 1.0 };
    let scans = |r: &[f32], limits| {
        [Candidates::scan(r, &vec![r0; r.len()], limits), Candidates::scan_uniform(r, r0, &known, limits)]
    };
    for c in scans(&r, limits) {
        let c = c.unwrap();
        assert_eq!(c.deformed, deformed);
        assert_eq!(c.undeformed_count, undeformed);
    }
    // The deepest δ allowed, at a tie and one ulp either side: only beyond it is an error.
    let deepest = r0 - tie;
    let beyond = (0..1000).find(|&i| r0 - r[i] > deepest);
    assert!(beyond.is_some());
    assert_eq!(scans(&r, DeformationLimits { threshold, deepest }).map(|c| c.err()), [beyond, beyond]);
    r[500] = f32::INFINITY;
    assert_eq!(scans(&r, limits).map(|c| c.err()), [Some(500), Some(500)]);
}

#[test]
fn a_config_file_keeps_the_defaults_of_the_keys_it_leaves_out() {
    let config = PerceptionConfig::from_toml_str("[dbscan]\nmin_samples = 12\n", "p.toml").unwrap();
    assert_eq!(config.dbscan, DbscanParams { min_samples: 12, ..DbscanParams::default() });
    assert_eq!(config.max_points, PerceptionConfig::default().max_points);
    let err = PerceptionConfig::from_toml_str("[dbscan]\neps = 1\n", "p.toml").unwrap_err().to_string();
    assert!(err.contains("p.toml") && err.contains("eps"), "{err}");
}

#[test]
fn a_cloud_point_far_outside_the_gel_is_an_error() {
    let far = PointCloud::new(vec![Point3::new(0.0, 0.0, 0.011), Point3::new(2.0, 0.0, 0.0)]);
    let err = perceive_cloud(&far, &calib(), &PerceptionConfig::default()).unwrap_err().to_string();
    assert!(err.contains("point 1") && err.contains("--mm"), "{err}");
}

/// Two discs 1.5 mm in radius, pressed 4 mm deep, 2.8 mm apart (centres 29° apart on the pressed sphere), and, if `bridge_mm`,
/// a 1 mm wide strip between them pressed that deep: the head and tip of a resting screw with
/// its shank between them.
fn two_pieces(c: &Calibration, bridge_mm: Option<f64>) -> RadialDepth {
    let (a, b) = (dir(30.0, 0.0), dir(30.0, 60.0));
    let half = (1.5f64 / 11.5).to_degrees();
    let mut indents = vec![disc(a, half), disc(b, half)];
    if let Some(mm) = bridge_mm {
        indents.push(Indent { a, b, half_width_rad: 0.5 / 11.5, depth_m: mm * 1e-3 });
    }
    press(c, &indents)
}

#[test]
fn the_saddle_option_joins_pieces_pressed_together_and_keeps_objects_apart() {
    let c = calib();
    let joining = PerceptionConfig { join_pieces: Some(PieceJoin::default()), ..PerceptionConfig::default() };
    let count = |depth: &RadialDepth, config: &PerceptionConfig| perceive(depth, &c, config).unwrap().clusters.len();
    let bridged = two_pieces(&c, Some(2.5));
    assert_eq!(count(&bridged, &PerceptionConfig::default()), 2, "the paper's DBSCAN sees two pieces");
    let joined = perceive(&bridged, &c, &joining).unwrap();
    assert_eq!(joined.clusters.len(), 1, "a 2.5 mm saddle is deeper than the 0.52 · 4 mm asked at any gap");
    assert_eq!(joined.dbscan_cluster_count, 2);
    let midway = dir(30.0, 30.0).cast::<f32>();
    let centre = joined.clusters[0].centroid_m.coords.cast::<f32>().normalize();
    assert!(centre.dot(&midway) > 0.995, "the joined contact lies between the pieces: {centre}");
    assert_eq!(count(&two_pieces(&c, None), &joining), 2, "undeformed gel between them: two objects");
    assert_eq!(
        count(&two_pieces(&c, Some(1.5)), &joining),
        2,
        "a 1.5 mm saddle is shallower than the 0.40 · 4 mm asked at any gap"
    );

    // The same through a point cloud: the field is rebuilt on the pixels the points project to.
    let map = c.direction_map();
    let cloud: Vec<Point3<f32>> =
        (0..bridged.r_m().len()).filter_map(|i| map.at_index(i).map(|d| Point3::from(d * bridged.r_m()[i]))).collect();
    let from_cloud = perceive_cloud(&PointCloud::new(cloud), &c, &joining).unwrap();
    assert_eq!((from_cloud.clusters.len(), from_cloud.dbscan_cluster_count), (1, 2));
    for ratio in [1.5, 0.0, -0.2, f64::NAN] {
        let rule = PieceJoin { ratio_at_touch: ratio, ..PieceJoin::default() };
        let config = PerceptionConfig { join_pieces: Some(rule), ..PerceptionConfig::default() };
        let err = config.validate().unwrap_err().to_string();
        assert!(err.contains("join_pieces") && err.contains("ratio_at_touch"), "{ratio}: {err}");
    }
    let toml = PerceptionConfig::from_toml_str("[join_pieces]\nmax_gap_m = 0.004\n", "test").unwrap();
    assert_eq!(toml.join_pieces, Some(PieceJoin { max_gap_m: 0.004, ..PieceJoin::default() }));
    let empty = PerceptionConfig::from_toml_str("[join_pieces]\n", "test").unwrap();
    assert_eq!(empty.join_pieces, Some(PieceJoin::default()), "an empty table takes the measured rule");
    let err = PerceptionConfig::from_toml_str("[join_pieces]\nratio = 0.4\n", "test").unwrap_err();
    assert!(err.to_string().contains("unknown field `ratio`"), "{err}");
}

/// The deformed pixels of `depth` as points, with the largest δ among them.
fn deformed_pixels(c: &Calibration, depth: &RadialDepth) -> (Vec<Vector3<f64>>, f64) {
    let map = c.direction_map();
    let reference = c.reference_depth();
    let mut deepest = 0.0f64;
    let points = (0..depth.r_m().len())
        .filter_map(|i| {
            let (r, r0) = (depth.r_m()[i], reference.r_m()[i]);
            let d = map.at_index(i)?;
            (r0 - r > 0.003).then(|| {
                deepest = deepest.max(f64::from(r0 - r));
                (d * r).cast::<f64>()
            })
        })
        .collect();
    (points, deepest)
}

#[test]
fn measuring_the_full_region_averages_every_deformed_pixel_of_a_sparse_cluster() {
    let c = calib();
    // A dent along an arc that deepens from 4 to 6 mm towards one end, so that where the cluster's few sampled
    // points fall matters; 400 points of a frame with thousands of deformed pixels.
    let mut depth = press(&c, &[Indent { a: dir(10.0, 0.0), b: dir(40.0, 0.0), half_width_rad: 0.06, depth_m: 0.004 }]);
    let map = c.direction_map();
    for (i, r) in depth.r_m_mut().iter_mut().enumerate() {
        if let Some(d) = map.at_index(i)
            && *r < 0.0125
        {
            *r -= 0.002 * ((d.x - 0.17) / 0.47).clamp(0.0, 1.0);
        }
    }
    let sparse = PerceptionConfig {
        undeformed_fraction: 0.0,
        max_points: 800,
        dbscan: DbscanParams { eps_m: 0.0015, min_samples: 5 },
        ..Default::default()
    };
    let sampled = perceive(&depth, &c, &sparse).unwrap();
    let whole = perceive(&depth, &c, &PerceptionConfig { measure_full_region: true, ..sparse }).unwrap();
    assert_eq!((sampled.clusters.len(), whole.clusters.len()), (1, 1));
    let (points, deepest) = deformed_pixels(&c, &depth);
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let (k, s) = (&whole.clusters[0], &sampled.clusters[0]);
    assert!((k.centroid_m.coords - mean).norm() < 1e-7, "{} vs {mean}", k.centroid_m);
    assert!((s.centroid_m.coords - mean).norm() > 1e-5, "the sample alone should miss the exact mean");
    assert!((k.deformation_depth_m - deepest).abs() < 1e-7 && k.deformation_depth_m >= s.deformation_depth_m);
    // What stays on the sampled points: the members and p_obj.
    assert_eq!(k.point_indices, s.point_indices);
    assert_eq!(k.contact_m, s.contact_m);
    // A cloud of every pixel projects back onto the same grid and grows the same region.
    let (cloud, _) = crate::sensor::depth_to_cloud(&c.direction_map(), &depth).unwrap();
    let from_cloud = perceive_cloud(&cloud, &c, &PerceptionConfig { measure_full_region: true, ..sparse }).unwrap();
    assert_eq!(from_cloud.clusters.len(), 1);
    assert!((from_cloud.clusters[0].centroid_m.coords - mean).norm() < 1e-6, "{}", from_cloud.clusters[0].centroid_m);
}

#[test]
fn measuring_the_full_region_keeps_the_clusters_and_an_undeformed_frame_empty() {
    let c = calib();
    let whole = PerceptionConfig { measure_full_region: true, ..Default::default() };
    assert!(perceive(&c.reference_depth(), &c, &whole).unwrap().clusters.is_empty());
    let indents: Vec<Indent> = (0..3).map(|k| disc(dir(30.0, 120.0 * k as f64), 8.0)).collect();
    let depth = press(&c, &indents);
    let p = perceive(&depth, &c, &whole).unwrap();
    let q = perceive(&depth, &c, &PerceptionConfig::default()).unwrap();
    assert_eq!(p.clusters.len(), 3);
    for (a, b) in p.clusters.iter().zip(&q.clusters) {
        assert_eq!(a.point_indices, b.point_indices);
        assert!((a.centroid_m - b.centroid_m).norm() < 2e-4);
        assert!(axis_angle_rad(&a.centroid_m.coords, &b.centroid_m.coords) < 0.02);
    }
}

#[test]
fn noise_pieces_join_the_cluster_they_belong_to_and_stay_noise_alone() {
    let c = calib();
    // A head 1.5 mm in radius and a tip 0.35 mm in radius, 4 mm deep, with the shank's 2.5 mm
    // between them: too few pixels at the tip for a core point of 60 samples within 1 mm.
    let (head, tip, far) = (dir(30.0, 0.0), dir(30.0, 40.0), dir(30.0, 200.0));
    let (big, small) = ((1.5f64 / 11.5).to_degrees(), (0.35f64 / 11.5).to_degrees());
    let shank = Indent { a: head, b: tip, half_width_rad: 0.3 / 11.5, depth_m: 0.0025 };
    let depth = press(&c, &[disc(head, big), disc(tip, small), shank, disc(far, small)]);
    let dbscan = DbscanParams { eps_m: 0.001, min_samples: 60 };
    let without = PieceJoin { noise_pieces: false, ..PieceJoin::default() };
    let config = |rule: PieceJoin| PerceptionConfig { join_pieces: Some(rule), dbscan, ..Default::default() };
    let alone = perceive(&depth, &c, &config(without)).unwrap();
    let joined = perceive(&depth, &c, &config(PieceJoin::default())).unwrap();
    assert_eq!((alone.dbscan_cluster_count, alone.clusters.len(), joined.clusters.len()), (1, 1, 1));
    let near = |p: &Perception, at: &Vector3<f64>| {
        let pressed = |&i: &u32| axis_angle_rad(&p.points_m[i as usize].coords.cast(), at) < 0.05;
        let sampled =
            (0..p.points_m.len() as u32).filter(|i| pressed(i) && p.deformation_m[*i as usize] > 0.003).count();
        (p.clusters[0].point_indices.iter().filter(|i| pressed(i)).count(), sampled)
    };
    let (tip_alone, tip_sampled) = near(&alone, &tip);
    assert!(tip_sampled > 10 && tip_alone == 0, "the tip is DBSCAN noise: {tip_alone} of {tip_sampled} clustered");
    assert_eq!(near(&joined, &tip), (tip_sampled, tip_sampled), "the shank's saddle joins the whole tip");
    assert_eq!(near(&joined, &far).0, 0, "a noise piece across undeformed gel stays noise");
    let towards_tip = |p: &Perception| axis_angle_rad(&p.clusters[0].centroid_m.coords.cast(), &tip);
    assert!(towards_tip(&joined) < towards_tip(&alone));
}
