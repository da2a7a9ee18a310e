//! Checks of the tactile renderer (issue 3): thread pitch resolved, contact mask exact, depth
//! files round-trip, bad input rejected with the culprit named.

// Negated comparisons (`!(x > 0.0)`) are how this file rejects NaN together with bad values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pinch_sim::objects::{self, Geometry};
use pinch_sim::tactile::{self, MASK_TOLERANCE_M, PlacedObject, RenderError, RenderOptions, press_to_depth, render};
use pinch_tactile::sensor::{Calibration, read_depth_png_um, write_depth_png_um};

/// A screw lying on the apex along the fingertip's x axis with its shaft centred, pressed so
/// that its deepest point is `depth_m` into the gel.
fn screw_on_side(calib: &Calibration, label: u8, depth_m: f64) -> Vec<PlacedObject> {
    let Geometry::PanHeadScrew { head_height_m, .. } = objects::object(label).unwrap().geometry else { panic!() };
    let pose = Isometry3::translation(0.5 * head_height_m, 0.0, 0.03);
    press_to_depth(calib, &[PlacedObject { label, pose_tip: pose }], depth_m).unwrap()
}

/// The dominant spatial period of `values` sampled at positions `xs` (metres), after removing a
/// quadratic trend: the peak of the least-squares periodogram over periods 0.3–2 mm.
fn dominant_period_m(xs: &[f64], values: &[f64]) -> f64 {
    let n = xs.len() as f64;
    let x0 = xs.iter().sum::<f64>() / n;
    // Quadratic detrend by normal equations on centred x.
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for (x, y) in xs.iter().zip(values) {
        let row = nalgebra::Vector3::new(1.0, x - x0, (x - x0).powi(2));
        ata += row * row.transpose();
        atb += row * *y;
    }
    let c = ata.lu().solve(&atb).unwrap();
    let residual: Vec<f64> =
        xs.iter().zip(values).map(|(x, y)| y - (c[0] + c[1] * (x - x0) + c[2] * (x - x0).powi(2))).collect();
    let mut best = (0.0, 0.0);
    let mut period = 0.3e-3;
    while period < 2e-3 {
        let f = std::f64::consts::TAU / period;
        let (mut re, mut im) = (0.0, 0.0);
        for (x, r) in xs.iter().zip(&residual) {
            re += r * (f * x).cos();
            im += r * (f * x).sin();
        }
        let power = re * re + im * im;
        if power > best.0 {
            best = (power, period);
        }
        period *= 1.0005;
    }
    best.1
}

#[test]
fn thread_pitch_is_resolved_for_every_thread() {
    let calib = Calibration::densetact_default();
    let w = calib.width() as usize;
    let v = 320usize;
    for (label, tpi) in [(1u8, 40.0), (2, 48.0), (3, 24.0), (4, 32.0), (9, 28.0)] {
        let placed = screw_on_side(&calib, label, 3.0e-3);
        let out = render(&calib, &placed, &RenderOptions::default()).unwrap();
        let Geometry::PanHeadScrew { length_m, head_height_m, .. } = objects::object(label).unwrap().geometry else {
            panic!()
        };
        // The shaft's bearing-face end in the fingertip frame: object x = half − head height.
        let bearing_x = placed[0].pose_tip.translation.x + 0.5 * (length_m + head_height_m) - head_height_m;
        let (mut xs, mut rs) = (Vec::new(), Vec::new());
        for u in 0..w {
            let i = v * w + u;
            let Some(d) = calib.pixel_to_direction(u as f64, v as f64) else { continue };
            let p = d * out.depth.r_m()[i] as f64;
            if out.mask[i] == 1 && p.x < bearing_x - 0.5e-3 {
                xs.push(p.x);
                rs.push(out.depth.r_m()[i] as f64);
            }
        }
        let span = xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
        let pitch = 25.4e-3 / tpi;
        assert!(span > 5.0 * pitch, "label {label}: only {:.2} mm of shaft in contact", span * 1e3);
        let found = dominant_period_m(&xs, &rs);
        let error = (found / pitch - 1.0).abs();
        eprintln!(
            "label {label}: TPI {tpi}, pitch {:.4} mm, found {:.4} mm over {:.1} mm ({:.1}%)",
            pitch * 1e3,
            found * 1e3,
            span * 1e3,
            error * 100.0
        );
        assert!(error < 0.05, "label {label}: pitch {:.4} mm found {:.4} mm", pitch * 1e3, found * 1e3);
    }
}

#[test]
fn contact_mask_marks_exactly_the_touching_pixels() {
    let calib = Calibration::densetact_default();
    let scene = [
        PlacedObject {
            label: 4,
            pose_tip: Isometry3::from_parts(
                Translation3::new(-1e-3, 3e-3, 0.03),
                UnitQuaternion::from_euler_angles(0.1, 0.0, 0.5),
            ),
        },
        PlacedObject { label: 17, pose_tip: Isometry3::translation(4e-3, -5e-3, 0.0272) },
        PlacedObject {
            label: 10,
            pose_tip: Isometry3::from_parts(
                Translation3::new(-6e-3, -6e-3, 0.0285),
                UnitQuaternion::from_euler_angles(0.3, 0.2, 0.0),
            ),
        },
    ];
    let placed = press_to_depth(&calib, &scene, 2.5e-3).unwrap();
    let out = render(&calib, &placed, &RenderOptions::default()).unwrap();
    let w = calib.width() as usize;
    let inverses: Vec<(_, _)> =
        placed.iter().map(|o| (objects::object(o.label).unwrap(), o.pose_tip.inverse())).collect();
    let (mut marked, mut ambiguous) = ([0usize; 4], 0usize);
    for (i, &m) in out.mask.iter().enumerate() {
        let Some(d) = calib.pixel_to_direction((i % w) as f64, (i / w) as f64) else {
            assert_eq!(m, 0);
            continue;
        };
        let p = Point3::from(d * out.depth.r_m()[i] as f64);
        let distances: Vec<f64> = inverses.iter().map(|(o, inv)| o.sdf(&(inv * p))).collect();
        let (nearest, dist) =
            distances.iter().enumerate().fold((0, f64::INFINITY), |b, (k, &s)| if s < b.1 { (k, s) } else { b });
        if (dist - MASK_TOLERANCE_M).abs() < 1e-8 {
            ambiguous += 1;
            continue;
        }
        let expected = if dist <= MASK_TOLERANCE_M { nearest as u8 + 1 } else { 0 };
        assert_eq!(m, expected, "pixel {i}: distances {distances:?}");
        marked[m as usize] += 1;
    }
    eprintln!("mask pixels per object {:?}, ambiguous {ambiguous}", &marked[1..]);
    assert!(marked[1..].iter().all(|&n| n > 100), "every object touches the gel: {marked:?}");
    assert!(ambiguous < 10);
}

#[test]
fn depth_png_round_trips_within_0_05_mm() {
    let calib = Calibration::densetact_default();
    let placed = screw_on_side(&calib, 3, 2.0e-3);
    let out = render(&calib, &placed, &RenderOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("depth.png");
    write_depth_png_um(&path, &out.depth).unwrap();
    let back = read_depth_png_um(&path).unwrap();
    let reference = calib.reference_depth();
    let w = calib.width() as usize;
    let (mut deformed, mut worst) = (0usize, 0.0f64);
    for i in 0..out.mask.len() {
        let r = out.depth.r_m()[i];
        if !(reference.r_m()[i] - r > 1e-6) {
            continue;
        }
        deformed += 1;
        let d = calib.pixel_to_direction((i % w) as f64, (i / w) as f64).unwrap();
        let read = d * back.r_m()[i] as f64;
        let rendered = d * r as f64;
        worst = worst.max((read - rendered).norm());
    }
    assert!(deformed > 1000, "{deformed}");
    assert!(worst <= 0.05e-3, "worst {worst} m");
}

#[test]
fn two_sensor_press_deforms_both_gels() {
    let calib = Calibration::densetact_default();
    // A 3.5 mm tablet between tips whose gels would meet at separation 2R: squeeze by 1 mm each.
    let sep = 2.0 * calib.radius_m() + 3.5e-3 - 2.0e-3;
    let press = tactile::render_press(
        &calib,
        &[PlacedObject { label: 10, pose_tip: Isometry3::identity() }],
        sep,
        &RenderOptions::default(),
    )
    .unwrap();
    for frame in [&press.right, &press.left] {
        let deepest = calib
            .reference_depth()
            .r_m()
            .iter()
            .zip(frame.depth.r_m())
            .map(|(a, b)| a - b)
            .filter(|d| d.is_finite())
            .fold(0.0f32, f32::max);
        assert!((deepest - 1.0e-3).abs() < 2e-5, "deepest {deepest}");
        assert!(frame.mask.iter().filter(|&&m| m == 1).count() > 1000);
    }
    // The left tip sees the tablet mirrored in y: its frame turns by π about x.
    assert!((press.pose_left_tip.rotation * Vector3::y() + Vector3::y()).norm() < 1e-12);
}

#[test]
fn bad_input_is_named() {
    let calib = Calibration::densetact_default();
    let err = render(
        &calib,
        &[PlacedObject { label: 42, pose_tip: Isometry3::translation(0.0, 0.0, 0.02) }],
        &RenderOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, RenderError::UnknownObject { index: 0, .. }) && err.to_string().contains("42"), "{err}");
    // A washer pressed at the rim of the hemisphere, 80° off axis.
    let rim = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 80f64.to_radians());
    let pose = Isometry3::from_parts(Translation3::from(rim * Vector3::new(0.0, 0.0, 0.015)), rim);
    let err = render(&calib, &[PlacedObject { label: 17, pose_tip: pose }], &RenderOptions::default()).unwrap_err();
    assert!(matches!(err, RenderError::PoseOutsideSensor { .. }), "{err}");
    let err =
        press_to_depth(&calib, &[PlacedObject { label: 17, pose_tip: Isometry3::translation(0.05, 0.0, 0.0) }], 2e-3)
            .unwrap_err();
    assert!(matches!(err, RenderError::PoseOutsideSensor { .. }), "{err}");
    let err = tactile::render_sphere(&calib, 5e-3, 14e-3, &RenderOptions::default()).unwrap_err();
    assert!(matches!(err, RenderError::TooDeep { .. }), "{err}");
}
