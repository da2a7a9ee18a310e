//! The sensor model against real files: calibration loading and its errors, depth images through
//! PNG and back into the fingertip frame.

use nalgebra::Vector3;
use pinch_tactile::sensor::{Calibration, depth_to_cloud, read_depth_png_um, write_depth_png_um};
use std::path::Path;

const DEFAULT: &str = include_str!("../../../assets/densetact.toml");

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn shipped_calibration_loads_from_disk() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/densetact.toml");
    assert_eq!(Calibration::from_path(&path).unwrap(), Calibration::densetact_default());
}

#[test]
fn json_calibration_loads() {
    let dir = tempfile::tempdir().unwrap();
    let json = serde_json::to_string_pretty(&Calibration::densetact_default()).unwrap();
    let path = write(dir.path(), "cal.json", &json);
    assert_eq!(Calibration::from_path(&path).unwrap(), Calibration::densetact_default());
}

#[test]
fn bad_calibrations_name_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("missing.toml", DEFAULT.replace("circle_radius_px = 310.0", ""), "circle_radius_px"),
        (
            "negative.toml",
            DEFAULT.replace("circle_radius_px = 310.0", "circle_radius_px = -3.0"),
            "image.circle_radius_px",
        ),
        (
            "huge.toml",
            DEFAULT.replace("circle_radius_px = 310.0", "circle_radius_px = 310000.0"),
            "at most the image's diagonal, 905 px",
        ),
        ("range.toml", DEFAULT.replace("min_mm = 12.23", "min_mm = 15.9"), "depth_encoding.min_mm"),
        ("typo.toml", DEFAULT.replace("radius_mm = 15.5", "radius_mm = 15.5\nradius_m = 0.0155"), "radius_m"),
        ("model.toml", DEFAULT.replace("model = \"equidistant\"", "model = \"fisheye\""), "fisheye"),
        (
            "table.toml",
            DEFAULT
                .replace(
                    "model = \"equidistant\"\n",
                    "model = \"table\"\nrho_px = [0.0, 100.0, 200.0]\npolar_deg = [0.0, 30.0, 60.0]\n",
                )
                .replace("edge_polar_deg = 90.0\n", ""),
            "projection.rho_px",
        ),
    ];
    for (name, text, field) in cases {
        let path = write(dir.path(), name, &text);
        let err = Calibration::from_path(&path).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains(field), "{name}: {err}");
    }
    let err = Calibration::from_path(&dir.path().join("absent.toml")).unwrap_err().to_string();
    assert!(err.contains("absent.toml"), "{err}");
}

#[test]
fn depth_png_points_land_on_the_surface() {
    let calib = Calibration::densetact_default();
    let mut depth = calib.reference_depth();
    // A spherical dimple: r shrinks by up to 2 mm around the direction (0.3, -0.2, 1).
    let axis = Vector3::new(0.3, -0.2, 1.0).normalize();
    for v in 0..calib.height() {
        for u in 0..calib.width() {
            if let Some(d) = calib.pixel_to_direction(u as f64, v as f64) {
                let angle = d.angle(&axis);
                let dent = 0.002 * (1.0 - (angle / 0.3).powi(2)).max(0.0);
                depth.r_m_mut()[(v * calib.width() + u) as usize] = (calib.radius_m() - dent) as f32;
            }
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("depth.png");
    write_depth_png_um(&path, &depth).unwrap();
    let back = read_depth_png_um(&path).unwrap();
    let map = calib.direction_map();
    let (cloud, pixels) = depth_to_cloud(&map, &back).unwrap();
    let (truth, truth_pixels) = depth_to_cloud(&map, &depth).unwrap();
    assert_eq!(pixels, truth_pixels);
    let worst = cloud.points_m.iter().zip(&truth.points_m).map(|(a, b)| (a - b).norm()).fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "worst round-trip error {worst} m");
}

#[test]
fn a_png_larger_than_any_sensor_frame_is_refused_before_it_is_decoded() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wide.png");
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, 5000, 1);
        encoder.set_color(png::ColorType::Grayscale);
        encoder.set_depth(png::BitDepth::Sixteen);
        encoder.write_header().unwrap().write_image_data(&vec![0; 10_000]).unwrap();
    }
    std::fs::write(&path, bytes).unwrap();
    let err = read_depth_png_um(&path).unwrap_err().to_string();
    assert!(err.contains("wide.png") && err.contains("5000×1 px") && err.contains("4096"), "{err}");
}
