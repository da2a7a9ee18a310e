//! Signed distance functions (metres, negative inside) of the primitives the catalogue objects
//! are built from.
//!
//! The primitives are the exact Euclidean distances of Quílez's catalogue ("distance functions",
//! iquilezles.org); unions are `min`, intersections `max`, subtractions `max(a, −b)`, which keep
//! the result a lower bound of the true distance (what sphere tracing needs) and exact on the
//! surface. The helical thread is exact on its 60° flanks and a lower bound elsewhere
//! ([`threaded_shaft_x`]).

use nalgebra::{Point3, Vector2};

/// √(a² + b²) without `f64::hypot`'s overflow guard, which costs more than the rest of a
/// primitive; the lengths here are millimetres in metres, far from overflow.
pub trait FastHypot {
    fn fhypot(self, other: f64) -> f64;
}

impl FastHypot for f64 {
    #[inline]
    fn fhypot(self, other: f64) -> f64 {
        (self * self + other * other).sqrt()
    }
}

/// Distance from a 2-D offset `d` (per-axis distances to a box's faces) to the box.
fn box_2d(d: Vector2<f64>) -> f64 {
    d.x.max(d.y).min(0.0) + Vector2::new(d.x.max(0.0), d.y.max(0.0)).norm()
}

pub fn sphere(p: &Point3<f64>, radius: f64) -> f64 {
    p.coords.norm() - radius
}

/// Cylinder along x, centred at the origin, with edges rounded by `edge` (0 for sharp).
pub fn cylinder_x(p: &Point3<f64>, radius: f64, half_length: f64, edge: f64) -> f64 {
    let rho = p.y.fhypot(p.z);
    box_2d(Vector2::new(rho - (radius - edge), p.x.abs() - (half_length - edge))) - edge
}

/// Cylinder along z, centred at the origin, with edges rounded by `edge` (0 for sharp).
pub fn cylinder_z(p: &Point3<f64>, radius: f64, half_height: f64, edge: f64) -> f64 {
    let rho = p.x.fhypot(p.y);
    box_2d(Vector2::new(rho - (radius - edge), p.z.abs() - (half_height - edge))) - edge
}

/// Capsule along x: the segment x ∈ [−half_length, half_length] swept by a ball of `radius`.
pub fn capsule_x(p: &Point3<f64>, radius: f64, half_length: f64) -> f64 {
    let x = (p.x.abs() - half_length).max(0.0);
    (x * x + p.y * p.y + p.z * p.z).sqrt() - radius
}

/// Axis-aligned box centred at the origin, edges rounded by `edge`.
pub fn cuboid(p: &Point3<f64>, half: [f64; 3], edge: f64) -> f64 {
    let q = [p.x.abs() - half[0] + edge, p.y.abs() - half[1] + edge, p.z.abs() - half[2] + edge];
    let outside = (q[0].max(0.0).powi(2) + q[1].max(0.0).powi(2) + q[2].max(0.0).powi(2)).sqrt();
    outside + q[0].max(q[1]).max(q[2]).min(0.0) - edge
}

/// Torus in the xy plane: centre-line radius `major`, tube radius `minor`.
pub fn torus_z(p: &Point3<f64>, major: f64, minor: f64) -> f64 {
    (p.x.fhypot(p.y) - major).fhypot(p.z) - minor
}

/// Annulus (flat washer) about z: radii [inner, outer], half thickness.
pub fn annulus_z(p: &Point3<f64>, inner: f64, outer: f64, half_height: f64) -> f64 {
    let rho = p.x.fhypot(p.y);
    let mid = 0.5 * (inner + outer);
    box_2d(Vector2::new((rho - mid).abs() - 0.5 * (outer - inner), p.z.abs() - half_height))
}

/// Hexagonal prism about z, `apothem` = half the width across flats, flats parallel to x.
pub fn hex_prism_z(p: &Point3<f64>, apothem: f64, half_height: f64) -> f64 {
    // Quílez's sdHexPrism: fold into one sector, then distance to the flat y = apothem.
    let k = [-0.866_025_403_784_438_6, 0.5, 0.577_350_269_189_625_8];
    let (mut x, mut y) = (p.x.abs(), p.y.abs());
    let fold = 2.0 * (k[0] * x + k[1] * y).min(0.0);
    x -= fold * k[0];
    y -= fold * k[1];
    let clamped = x.clamp(-k[2] * apothem, k[2] * apothem);
    let dist_xy = (x - clamped).fhypot(y - apothem) * (y - apothem).signum();
    box_2d(Vector2::new(dist_xy, p.z.abs() - half_height))
}

/// Distance in 3-D from `p` to the segment from `a` to `b` in the plane z = 0.
pub fn segment_xy(p: &Point3<f64>, a: [f64; 2], b: [f64; 2]) -> f64 {
    let ab = Vector2::new(b[0] - a[0], b[1] - a[1]);
    let ap = Vector2::new(p.x - a[0], p.y - a[1]);
    let t = (ap.dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    (ap - ab * t).norm().fhypot(p.z)
}

/// Distance in 3-D from `p` to a half circle in the plane z = 0: centre `c`, `radius`, on the
/// side x ≥ c.x when `right`, else x ≤ c.x.
pub fn half_circle_xy(p: &Point3<f64>, c: [f64; 2], radius: f64, right: bool) -> f64 {
    let (dx, dy) = (p.x - c[0], p.y - c[1]);
    let on_side = if right { dx >= 0.0 } else { dx <= 0.0 };
    if on_side {
        (dx.fhypot(dy) - radius).fhypot(p.z)
    } else {
        let end = if dy >= 0.0 { radius } else { -radius };
        dx.fhypot(dy - end).fhypot(p.z)
    }
}

/// UN external thread profile: radius of the thread surface at axial phase `zeta` (metres along
/// the axis from a crest centre), for a 60° thread of `pitch` with major radius `r_major` and
/// depth `depth` (ASME B1.1: crest flat P/8, flanks at 30° to the radial direction, the rest root).
pub fn thread_radius(zeta: f64, pitch: f64, r_major: f64, depth: f64) -> f64 {
    let c = distance_to_integer(zeta / pitch) * pitch;
    let flank = (c - pitch / 16.0).max(0.0) * FLANK_SLOPE;
    r_major - flank.min(depth)
}

/// |x − round(x)|, without `f64::round`, which is a libm call on the baseline x86-64 target and
/// was 2 % of a render (the truncating cast is one instruction).
fn distance_to_integer(x: f64) -> f64 {
    let a = x.abs();
    if a >= 4.5e15 {
        return 0.0;
    }
    let frac = a - (a as i64) as f64;
    frac.min(1.0 - frac)
}

/// dr/dζ on a 60° flank: tan(60°).
const FLANK_SLOPE: f64 = 1.732_050_807_568_877_2;

/// A right-handed single-start helical thread along x over x ∈ [x_tip, x_end], with a 45° chamfer
/// at the tip from the major radius down to the minor one.
///
/// The surface is r = thread_radius(x − P·φ/2π) with φ the azimuth about x. The distance to a
/// 30° flank is half the radial distance (sin 30°), which this function returns near the
/// flanks; it is a lower bound (never larger than the true distance) everywhere, as sphere
/// tracing requires.
pub fn threaded_shaft_x(p: &Point3<f64>, thread: &Thread, x_tip: f64, x_end: f64) -> f64 {
    let rho = p.y.fhypot(p.z);
    let outer = rho - thread.r_major;
    let d_thread = if outer > thread.depth {
        outer
    } else {
        let phi = fast_atan2(p.z, p.y);
        let zeta = p.x - thread.pitch * phi / std::f64::consts::TAU;
        outer.max(0.5 * (rho - thread_radius(zeta, thread.pitch, thread.r_major, thread.depth)))
    };
    let chamfer = (rho - (thread.r_major - thread.depth) - (p.x - x_tip)) * std::f64::consts::FRAC_1_SQRT_2;
    d_thread.max(chamfer).max(x_tip - p.x).max(p.x - x_end)
}

/// atan2(y, x) to within 1e-8 rad (a polynomial for atan on [0, 1] after octant folding),
/// several times cheaper than libm's; at the thread this is a phase error far below 1 nm.
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    let (num, den) = if ax >= ay { (ay, ax) } else { (ax, ay) };
    if den == 0.0 {
        return 0.0;
    }
    let a = num / den;
    let s = a * a;
    // atan(a)/a as a polynomial in a², least-squares fit on [0, 1] (max error 8e-9 rad).
    const C: [f64; 10] = [
        0.999_999_998_141_899_9,
        -0.333_332_927_875_608_14,
        0.199_985_322_606_808_15,
        -0.142_648_885_610_395,
        0.109_583_411_276_949_47,
        -0.084_275_604_624_458_3,
        0.058_456_501_373_987_745,
        -0.031_749_078_287_695_305,
        0.011_256_770_442_636_475,
        -0.001_877_351_642_785_967_9,
    ];
    // Estrin's scheme: the same polynomial as Horner's rule with a quarter of its chain of
    // dependent multiply-adds, which is what this function's time is.
    let (s2, s4) = (s * s, s * s * s * s);
    let pair = |k: usize| C[k] + C[k + 1] * s;
    let low = pair(0) + pair(2) * s2 + (pair(4) + pair(6) * s2) * s4;
    let mut r = (low + pair(8) * s4 * s4) * a;
    if ay > ax {
        r = std::f64::consts::FRAC_PI_2 - r;
    }
    if x < 0.0 {
        r = std::f64::consts::PI - r;
    }
    if y < 0.0 { -r } else { r }
}

/// A UN thread: major radius, pitch and depth, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thread {
    pub r_major: f64,
    pub pitch: f64,
    pub depth: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(x: f64, y: f64, z: f64) -> Point3<f64> {
        Point3::new(x, y, z)
    }

    #[test]
    fn distance_to_integer_matches_round() {
        for &x in &[0.0, 0.25, 0.5, 0.75, 1.0, -0.3, -2.5, 7.49, -7.51, 1e6 + 0.2, 3.0e15, -9e15] {
            let expected = (x - f64::round(x)).abs();
            assert!((distance_to_integer(x) - expected).abs() < 1e-9, "{x}");
        }
    }

    #[test]
    fn primitives_are_exact_at_known_points() {
        assert!((sphere(&p(3.0, 4.0, 0.0), 1.0) - 4.0).abs() < 1e-12);
        assert!((cylinder_x(&p(0.0, 0.0, 3.0), 1.0, 2.0, 0.0) - 2.0).abs() < 1e-12);
        assert!((cylinder_x(&p(5.0, 0.0, 0.0), 1.0, 2.0, 0.0) - 3.0).abs() < 1e-12);
        assert!((cylinder_z(&p(0.0, 0.0, 0.0), 1.0, 2.0, 0.0) + 1.0).abs() < 1e-12);
        assert!((capsule_x(&p(4.0, 0.0, 0.0), 1.0, 2.0) - 1.0).abs() < 1e-12);
        assert!((cuboid(&p(2.0, 0.0, 0.0), [1.0, 1.0, 1.0], 0.0) - 1.0).abs() < 1e-12);
        assert!((torus_z(&p(3.0, 0.0, 0.0), 2.0, 0.5) - 0.5).abs() < 1e-12);
        assert!((annulus_z(&p(0.0, 0.0, 0.0), 1.0, 2.0, 0.5) - 1.0).abs() < 1e-12);
        assert!((hex_prism_z(&p(0.0, 3.0, 0.0), 1.0, 1.0) - 2.0).abs() < 1e-9);
        let corner = 1.0 / (std::f64::consts::PI / 6.0).cos();
        assert!(hex_prism_z(&p(corner, 0.0, 0.0), 1.0, 1.0).abs() < 1e-9);
        assert!((hex_prism_z(&p(0.0, 0.0, 0.0), 1.0, 1.0) + 1.0).abs() < 1e-9);
        assert!((segment_xy(&p(0.5, 1.0, 0.0), [0.0, 0.0], [1.0, 0.0]) - 1.0).abs() < 1e-12);
        assert!((half_circle_xy(&p(-3.0, 0.0, 0.0), [0.0, 0.0], 2.0, false) - 1.0).abs() < 1e-12);
        assert!((half_circle_xy(&p(3.0, 0.0, 0.0), [0.0, 0.0], 2.0, false) - 13f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn thread_profile_has_the_standard_flats() {
        let pitch = 1.0;
        let depth = 0.6134;
        assert_eq!(thread_radius(0.0, pitch, 3.0, depth), 3.0);
        assert_eq!(thread_radius(0.06, pitch, 3.0, depth), 3.0);
        assert!((thread_radius(0.5, pitch, 3.0, depth) - (3.0 - depth)).abs() < 1e-12);
        assert!((thread_radius(1.0, pitch, 3.0, depth) - 3.0).abs() < 1e-12);
        // Crest flat P/8 + root flat + two flanks = one pitch.
        let root_start = 1.0 / 16.0 + depth / FLANK_SLOPE;
        assert!(root_start < 0.5 && root_start > 0.4);
    }

    #[test]
    fn fast_atan2_is_accurate() {
        let mut worst = 0.0f64;
        for i in 0..2000 {
            let a = std::f64::consts::TAU * i as f64 / 2000.0 - std::f64::consts::PI + 1e-4;
            let (y, x) = (a.sin() * 3.0, a.cos() * 3.0);
            worst = worst.max((fast_atan2(y, x) - y.atan2(x)).abs());
        }
        assert!(worst < 1e-7, "{worst}");
        assert_eq!(fast_atan2(0.0, 0.0), 0.0);
    }

    #[test]
    fn thread_is_helical() {
        let t = Thread { r_major: 2.0, pitch: 1.0, depth: 0.6 };
        // On the crest at φ = 0, x = 0; a quarter turn later the crest sits P/4 further along x.
        let on_crest = threaded_shaft_x(&p(0.0, 2.0, 0.0), &t, -5.0, 5.0);
        let quarter = threaded_shaft_x(&p(0.25, 0.0, 2.0), &t, -5.0, 5.0);
        let off = threaded_shaft_x(&p(0.0, 0.0, 2.0), &t, -5.0, 5.0);
        assert!(on_crest.abs() < 1e-12 && quarter.abs() < 1e-12, "{on_crest} {quarter}");
        assert!(off > 0.1, "{off}");
    }
}
