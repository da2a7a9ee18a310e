//! The gel model against Hertz: a rigid sphere pressed at the apex has the contact radius
//! a = √(R_eff·δ), R_eff = (1/R_sphere + 1/R_gel)⁻¹, within 15%, measured on the rendered mask.

use pinch_sim::tactile::{RenderOptions, render_sphere};
use pinch_tactile::sensor::Calibration;

/// Contact radius from the mask: the radius of the circle with the mask's area, the area being
/// the sum over mask pixels of their patch of the deformed surface projected onto the tangent
/// plane at the apex (Jacobian of the pixel → surface-point map by central differences).
fn contact_radius_m(calib: &Calibration, depth: &[f32], mask: &[u8]) -> f64 {
    let w = calib.width() as usize;
    let point = |u: usize, v: usize| calib.pixel_to_direction(u as f64, v as f64).unwrap() * depth[v * w + u] as f64;
    let mut area = 0.0;
    for (i, &m) in mask.iter().enumerate() {
        if m == 0 {
            continue;
        }
        let (u, v) = (i % w, i / w);
        let dx = (point(u + 1, v) - point(u - 1, v)) * 0.5;
        let dy = (point(u, v + 1) - point(u, v - 1)) * 0.5;
        area += (dx.x * dy.y - dx.y * dy.x).abs();
    }
    (area / std::f64::consts::PI).sqrt()
}

#[test]
fn sphere_contact_radius_follows_hertz() {
    let calib = Calibration::densetact_default();
    let gel_r = calib.radius_m();
    let cases = [(2e-3, [0.5e-3, 1.0e-3, 1.5e-3]), (5e-3, [0.5e-3, 2.0e-3, 3.5e-3]), (10e-3, [0.5e-3, 2.5e-3, 5.0e-3])];
    let opts = RenderOptions::default();
    let mut worst: f64 = 0.0;
    for (sphere_r, depths) in cases {
        let r_eff = 1.0 / (1.0 / sphere_r + 1.0 / gel_r);
        for depth in depths {
            let out = render_sphere(&calib, sphere_r, depth, &opts).unwrap();
            let measured = contact_radius_m(&calib, out.depth.r_m(), &out.mask);
            let hertz = (r_eff * depth).sqrt();
            let ratio = measured / hertz;
            eprintln!(
                "R = {:.0} mm, δ = {:.1} mm: a = {:.3} mm, Hertz {:.3} mm, ratio {ratio:.3}",
                sphere_r * 1e3,
                depth * 1e3,
                measured * 1e3,
                hertz * 1e3
            );
            worst = worst.max((ratio - 1.0).abs());
            // A gel clamped to the object would touch the whole geometric overlap, √2 wider.
            let overlap = (2.0 * r_eff * depth).sqrt();
            assert!(measured < 0.8 * overlap, "contact {measured} m is not narrower than the overlap {overlap} m");
        }
    }
    assert!(worst <= 0.15, "worst deviation from Hertz {:.1}%", worst * 100.0);
}
