//! `pinch render` and `pinch objects` as a user runs them: real files in a temporary folder.

use crate::common::*;

use pinch_tactile::sensor::{Calibration, read_depth_densetact_png, read_depth_png_um, read_gray8_png, read_rgb_png};
use std::path::Path;

#[test]
fn render_writes_all_files_and_they_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("press");
    let out = pinch(&[
        "render",
        "--object",
        "3,17",
        "--pose",
        "0,-2,20,0,0,30;4,5,15.9,0,0,0",
        "--depth-mm",
        "2",
        "--out",
        out_dir.to_str().unwrap(),
        "--seed",
        "5",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let calib = Calibration::densetact_default();
    let depth = read_depth_png_um(&out_dir.join("depth.png")).unwrap();
    let coarse = read_depth_densetact_png(&out_dir.join("depth_densetact.png"), &calib).unwrap();
    let rgb = read_rgb_png(&out_dir.join("rgb.png")).unwrap();
    let (w, h, mask) = read_gray8_png(&out_dir.join("mask.png")).unwrap();
    assert_eq!((w, h, rgb.width(), rgb.height()), (640, 640, 640, 640));
    let touching = |k: u8| mask.iter().filter(|&&m| m == k).count();
    assert!(touching(1) > 500 && touching(2) > 500, "{} {}", touching(1), touching(2));
    // The deepest point is 2 mm in (the gel model keeps contact points on the object).
    let deepest = depth.r_m().iter().filter(|r| r.is_finite()).fold(f32::MAX, |a, &b| a.min(b));
    assert!((deepest - 0.0135).abs() < 2e-6, "{deepest}");
    // The 8-bit file agrees with the 16-bit one to one quantisation step.
    let step = (0.01688 - 0.01223) / 255.0;
    for (a, b) in depth.r_m().iter().zip(coarse.r_m()) {
        if a.is_finite() && (0.01223..=0.01688).contains(&(*a as f64)) {
            assert!(((a - b).abs() as f64) <= 0.5 * step + 1e-6);
        }
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("meta.json")).unwrap()).unwrap();
    assert_eq!(meta["objects"][0]["label"], 3);
    assert_eq!(meta["calibration"]["gel"]["radius_mm"], 15.5);
    assert_eq!(meta["seed"], 5);
}

#[test]
fn render_matches_the_library_through_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = pinch(&["render", "--sphere-mm", "5", "--depth-mm", "1.5", "--out", dir.path().to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let calib = Calibration::densetact_default();
    let frame = pinch_sim::tactile::render_sphere(&calib, 5e-3, 1.5e-3, &Default::default()).unwrap();
    let depth = read_depth_png_um(&dir.path().join("depth.png")).unwrap();
    let w = calib.width() as usize;
    let mut deformed = 0;
    for (i, (a, b)) in frame.depth.r_m().iter().zip(depth.r_m()).enumerate() {
        if a.is_finite() && calib.radius_m() as f32 - a > 1e-6 {
            deformed += 1;
            let d = calib.pixel_to_direction((i % w) as f64, (i / w) as f64).unwrap();
            assert!((d * (*a as f64) - d * (*b as f64)).norm() <= 0.05e-3);
        }
    }
    assert!(deformed > 1000);
    let (_, _, mask) = read_gray8_png(&dir.path().join("mask.png")).unwrap();
    assert_eq!(mask, frame.mask);
}

#[test]
fn bad_input_names_the_flag_or_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    assert_fails_naming(&["render", "--object", "42", "--out", out], &["--object", "42", "1–20"]);
    assert_fails_naming(&["render", "--object", "1", "--pose", "1,2", "--out", out], &["--pose", "six"]);
    assert_fails_naming(
        &["render", "--object", "1,2", "--pose", "0,0,20,0,0,0", "--out", out],
        &["--pose", "2 objects"],
    );
    assert_fails_naming(
        &["render", "--object", "17", "--pose", "14.77,0,2.6,0,80,0", "--out", out],
        &["--pose", "outside the sensor"],
    );
    assert_fails_naming(
        &["render", "--object", "1", "--pose", "60,0,0,0,0,0", "--depth-mm", "2", "--out", out],
        &["--pose", "outside the sensor"],
    );
    assert_fails_naming(&["render", "--sphere-mm", "5", "--out", out], &["--depth-mm"]);
    assert_fails_naming(&["render", "--sphere-mm", "5", "--depth-mm", "-1", "--out", out], &["--depth-mm", "≥ 0"]);
    assert_fails_naming(&["perceive", "--depth", "x.png", "--rgb", "y.png"], &["--out"]);
    let calib = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/densetact.toml");
    let text = std::fs::read_to_string(calib).unwrap();
    let bad = dir.path().join("bad_calib.toml");
    std::fs::write(&bad, text.replace("max_mm = 16.88", "max_mm = 11.0")).unwrap();
    assert_fails_naming(
        &["render", "--sphere-mm", "5", "--depth-mm", "1", "--calib", bad.to_str().unwrap(), "--out", out],
        &["--calib", "bad_calib.toml", "depth_encoding"],
    );
    let missing = dir.path().join("nothing.toml");
    assert_fails_naming(
        &["render", "--sphere-mm", "5", "--depth-mm", "1", "--calib", missing.to_str().unwrap(), "--out", out],
        &["nothing.toml"],
    );
}

#[test]
fn objects_lists_the_catalogue() {
    let out = pinch(&["objects", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let list: Vec<serde_json::Value> = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(list.len(), 20);
    assert_eq!(list[8]["label"], 9);
    assert!(list[8]["dimensions_mm"].as_str().unwrap().contains("28 TPI"));
    assert!(list.iter().all(|o| o["mass_kg"].as_f64().unwrap() > 0.0));
    let table = pinch(&["objects"]);
    assert!(String::from_utf8_lossy(&table.stdout).contains("hex nut"));
}
