//! `pinch perceive` and `pinch bench perception`, run as a user runs them: real files in, real
//! files and JSON out.

use crate::common::*;

use nalgebra::Point3;
use pinch_core::RadialDepth;
use pinch_tactile::cloud_io::{LengthUnit, read_ply_cloud, write_npy_cloud};
use pinch_tactile::sensor::{self, Calibration};
use std::process::Output;

fn json_of(out: &Output) -> serde_json::Value {
    assert!(out.status.success(), "pinch failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// The reference sphere pushed in by 4 mm over a 12° cap around the direction (θ, φ) = (20°, 45°).
fn pressed_depth(calib: &Calibration) -> RadialDepth {
    let mut depth = calib.reference_depth();
    let map = calib.direction_map();
    let (t, p) = (20f32.to_radians(), 45f32.to_radians());
    let centre = nalgebra::Vector3::new(t.sin() * p.cos(), t.sin() * p.sin(), t.cos());
    for (i, r) in depth.r_m_mut().iter_mut().enumerate() {
        if map.at_index(i).is_some_and(|d| d.dot(&centre) > 12f32.to_radians().cos()) {
            *r -= 0.004;
        }
    }
    depth
}

/// [`pressed_depth`] of the default sensor, written as `depth.png` (µm) into `dir`.
fn pressed_png(dir: &std::path::Path) -> (Calibration, RadialDepth, std::path::PathBuf) {
    let calib = Calibration::densetact_default();
    let depth = pressed_depth(&calib);
    let png = dir.join("depth.png");
    sensor::write_depth_png_um(&png, &depth).unwrap();
    (calib, depth, png)
}

#[test]
fn depth_png_gives_one_contact_and_writes_the_pictures() {
    let dir = tempfile::tempdir().unwrap();
    let (calib, depth, png) = pressed_png(dir.path());
    let out_dir = dir.path().join("out");
    let report = json_of(&pinch(&["perceive", "--depth", path_str(&png), "--json", "--out", path_str(&out_dir)]));
    let clusters = report["clusters"].as_array().unwrap();
    assert_eq!(clusters.len(), 1, "{report}");
    let c = &clusters[0];
    assert_eq!(c["label"], 1);
    let centroid: Vec<f64> = serde_json::from_value(c["centroid_m"].clone()).unwrap();
    let direction = nalgebra::Vector3::new(centroid[0], centroid[1], centroid[2]).normalize();
    assert!((direction.z - 20f64.to_radians().cos()).abs() < 0.01, "{direction}");
    assert!((c["deformation_depth_m"].as_f64().unwrap() - 0.004).abs() < 1e-5);

    let (w, h, labels) = sensor::read_gray8_png(&out_dir.join("labels.png")).unwrap();
    assert_eq!((w, h), (640, 640));
    let pressed = depth.r_m().iter().filter(|r| **r < 0.0125).count();
    let labelled = labels.iter().filter(|&&l| l == 1).count();
    assert!(labelled as f64 > 0.95 * pressed as f64 && labels.iter().all(|&l| l <= 1), "{labelled} of {pressed}");
    let cloud = read_ply_cloud(&out_dir.join("clusters.ply"), LengthUnit::Metres).unwrap();
    assert_eq!(cloud.len() as u64, report["sampled_points"].as_u64().unwrap());
    let overlay = sensor::read_rgb_png(&out_dir.join("overlay.png")).unwrap();
    assert_eq!((overlay.width(), overlay.height()), (640, 640));
    // A folder where the overlay goes: none of the three pictures is written.
    let blocked = dir.path().join("blocked");
    std::fs::create_dir_all(blocked.join("overlay.png")).unwrap();
    assert_fails_naming(
        &["perceive", "--depth", path_str(&png), "--out", path_str(&blocked)],
        &["overlay.png", "is a folder"],
    );
    let left: Vec<_> = std::fs::read_dir(&blocked).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert_eq!(left, ["overlay.png"], "no labels.png, clusters.ply or staging folder");

    // The same frame in the real sensor's 8-bit encoding, recognised automatically.
    let png8 = dir.path().join("depth8.png");
    sensor::write_depth_densetact_png(&png8, &depth, &calib).unwrap();
    let text = pinch(&["perceive", "--depth", path_str(&png8)]);
    assert!(text.status.success(), "{}", String::from_utf8_lossy(&text.stderr));
    let stdout = String::from_utf8_lossy(&text.stdout);
    assert!(stdout.contains("1 kept") && stdout.contains("  1: "), "{stdout}");
}

#[test]
fn a_config_can_measure_each_contact_over_its_whole_region() {
    let dir = tempfile::tempdir().unwrap();
    let (calib, _, png) = pressed_png(dir.path());
    let config = dir.path().join("whole.toml");
    std::fs::write(
        &config,
        "undeformed_fraction = 0.0\nmax_points = 600\nmeasure_full_region = true\n[dbscan]\neps_m = 0.0015\nmin_samples = 5\n",
    )
    .unwrap();
    let report = json_of(&pinch(&["perceive", "--depth", path_str(&png), "--config", path_str(&config), "--json"]));
    let clusters = report["clusters"].as_array().unwrap();
    assert_eq!(clusters.len(), 1, "{report}");
    // Every pressed pixel, as the PNG's micrometres give it back.
    let read = sensor::read_depth_png_um(&png).unwrap();
    let map = calib.direction_map();
    let pressed: Vec<nalgebra::Vector3<f64>> = (0..read.r_m().len())
        .filter(|&i| read.r_m()[i] < 0.0125)
        .filter_map(|i| map.at_index(i).map(|d| (d * read.r_m()[i]).cast::<f64>()))
        .collect();
    let mean = pressed.iter().sum::<nalgebra::Vector3<f64>>() / pressed.len() as f64;
    let centroid: Vec<f64> = serde_json::from_value(clusters[0]["centroid_m"].clone()).unwrap();
    let error_m = (nalgebra::Vector3::new(centroid[0], centroid[1], centroid[2]) - mean).norm();
    assert!(error_m < 1e-6, "centroid {centroid:?} against the mean of the {} pressed pixels {mean}", pressed.len());
}

#[test]
fn clouds_in_metres_and_millimetres_agree() {
    let dir = tempfile::tempdir().unwrap();
    let calib = Calibration::densetact_default();
    let (cloud, _) = sensor::depth_to_cloud(&calib.direction_map(), &pressed_depth(&calib)).unwrap();
    let metres = dir.path().join("cloud.npy");
    write_npy_cloud(&metres, &cloud.points_m).unwrap();
    let mm: Vec<Point3<f32>> = cloud.points_m.iter().map(|p| p * 1000.0).collect();
    let millimetres = dir.path().join("cloud_mm.npy");
    write_npy_cloud(&millimetres, &mm).unwrap();
    let a = json_of(&pinch(&["perceive", "--cloud", path_str(&metres), "--json", "--seed", "3"]));
    let b = json_of(&pinch(&["perceive", "--cloud", path_str(&millimetres), "--mm", "--json", "--seed", "3"]));
    assert_eq!(a["clusters"].as_array().unwrap().len(), 1);
    let ca: Vec<f64> = serde_json::from_value(a["clusters"][0]["centroid_m"].clone()).unwrap();
    let cb: Vec<f64> = serde_json::from_value(b["clusters"][0]["centroid_m"].clone()).unwrap();
    assert!((0..3).all(|i| (ca[i] - cb[i]).abs() < 1e-6), "{ca:?} vs {cb:?}");
    let out_dir = dir.path().join("out");
    let written = pinch(&["perceive", "--cloud", path_str(&metres), "--out", path_str(&out_dir)]);
    assert!(written.status.success());
    assert!(
        out_dir.join("labels.png").exists()
            && out_dir.join("overlay.png").exists()
            && out_dir.join("clusters.ply").exists()
    );
}

#[test]
fn bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.png");
    assert_fails_naming(&["perceive", "--depth", path_str(&missing)], &["--depth", "missing.png"]);
    let small = dir.path().join("small.png");
    sensor::write_depth_png_um(&small, &RadialDepth::new(320, 320, vec![0.0155; 320 * 320]).unwrap()).unwrap();
    assert_fails_naming(&["perceive", "--depth", path_str(&small)], &["small.png", "320×320", "640×640"]);
    // A deformation image (δ = 2 mm everywhere) written where a radial depth belongs.
    let delta = dir.path().join("delta.png");
    sensor::write_depth_png_um(&delta, &RadialDepth::new(640, 640, vec![0.002; 640 * 640]).unwrap()).unwrap();
    assert_fails_naming(&["perceive", "--depth", path_str(&delta)], &["delta.png", "closer than the gel", "δ"]);
    let empty = dir.path().join("empty.npy");
    std::fs::write(&empty, b"").unwrap();
    assert_fails_naming(&["perceive", "--cloud", path_str(&empty)], &["empty.npy", "no points"]);
    let nan = dir.path().join("nan.npy");
    write_npy_cloud(&nan, &[Point3::new(0.0, 0.0, 0.01), Point3::new(f32::NAN, 0.0, 0.0)]).unwrap();
    assert_fails_naming(&["perceive", "--cloud", path_str(&nan)], &["nan.npy", "point 1 is not finite"]);
    let no_z = dir.path().join("noz.ply");
    std::fs::write(
        &no_z,
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n",
    )
    .unwrap();
    assert_fails_naming(&["perceive", "--cloud", path_str(&no_z)], &["noz.ply", "`z`"]);
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, "max_points = 0\n").unwrap();
    assert_fails_naming(
        &["perceive", "--cloud", path_str(&nan), "--config", path_str(&config)],
        &["bad.toml", "max_points"],
    );
    assert_fails_naming(&["perceive"], &["--depth"]);
}

#[test]
fn bench_perception_reports_timings() {
    let dir = tempfile::tempdir().unwrap();
    let export = dir.path().join("bench");
    let report = json_of(&pinch(&[
        "bench",
        "perception",
        "--frames",
        "2",
        "--iterations",
        "5",
        "--json",
        "--export",
        path_str(&export),
    ]));
    assert_eq!(report["frames"], 2);
    assert_eq!(report["objects_per_frame"], serde_json::json!([1, 2]));
    for key in ["full_frame", "dbscan_alone"] {
        let t = &report[key];
        assert!(
            t["median_us"].as_f64().unwrap() > 0.0 && t["p95_us"].as_f64().unwrap() >= t["median_us"].as_f64().unwrap(),
            "{t}"
        );
    }
    for file in ["cloud0.npy", "pixels1.npy", "sampled1.npy", "rust.json"] {
        assert!(export.join(file).exists(), "{file}");
    }
}

#[test]
fn bench_perception_names_the_options_beyond_the_paper() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("full.toml");
    std::fs::write(&config, "measure_full_region = true\n[join_pieces]\nnoise_pieces = false\n").unwrap();
    let options = |extra: &[&str]| {
        let mut args = vec!["bench", "perception", "--frames", "1", "--iterations", "2"];
        args.extend_from_slice(extra);
        let out = pinch(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        let stdout = text(&out.stdout);
        stdout.lines().find_map(|l| l.trim().strip_prefix("options beyond the paper: ")).map(str::to_owned)
    };
    assert_eq!(options(&[]).as_deref(), Some("none (the paper's pipeline)"));
    assert_eq!(
        options(&["--config", path_str(&config)]).as_deref(),
        Some("join_pieces (without noise pieces), measure_full_region")
    );
}
