//! Principal component analysis of a cluster, in 3-D (the fingertip frame) and in the image plane
//! (paper §III-E: "PCA analysis to ascertain the orientation and center of the deformed point",
//! which the classifier uses to crop and rotate its input).
//!
//! Variances are sample variances (divided by n − 1, as scikit-learn's `PCA.explained_variance_`),
//! zero for a single point. Axis signs are fixed so that results are reproducible: each 3-D axis
//! has its largest-magnitude component positive, except the third, which is `axis₁ × axis₂`.

use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use serde::{Deserialize, Serialize};

/// Principal axes of a 3-D point set, by decreasing variance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pca3 {
    pub mean: Point3<f64>,
    /// Unit axes; `axes[0]` is the direction of largest spread.
    pub axes: [Vector3<f64>; 3],
    /// Variance along each axis, m².
    pub variances_m2: [f64; 3],
}

/// Principal axes of a 2-D point set (pixels).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pca2 {
    pub mean: [f64; 2],
    /// Angle of the major axis from +u towards +v, radians, in (−π/2, π/2].
    pub angle_rad: f64,
    /// Variance along the major and the minor axis, px².
    pub variances_px2: [f64; 2],
}

impl Pca3 {
    /// The radius of the disc as large as the ellipse of the two largest axes, metres. A uniform
    /// disc of radius R has the variance R²/4 along every axis in its plane, so an elliptic patch
    /// with semi-axes a and b gives 2·(σ₀σ₁)^½ = √(ab), σᵢ the square roots of the two largest
    /// variances: its equivalent contact radius (Johnson,
    /// *Contact Mechanics*, §4.2).
    pub fn equivalent_radius_m(&self) -> f64 {
        2.0 * (self.variances_m2[0] * self.variances_m2[1]).sqrt().sqrt()
    }
}

/// PCA of `points`; `None` when there are none.
pub fn pca3(points: impl IntoIterator<Item = Point3<f64>> + Clone) -> Option<Pca3> {
    let (n, sum) = points.clone().into_iter().fold((0usize, Vector3::zeros()), |(n, s), p| (n + 1, s + p.coords));
    if n == 0 {
        return None;
    }
    let mean = Point3::from(sum / n as f64);
    let scatter = points.into_iter().fold(Matrix3::zeros(), |acc, p| {
        let d = p - mean;
        acc + d * d.transpose()
    });
    let covariance = if n > 1 { scatter / (n - 1) as f64 } else { Matrix3::zeros() };
    let eigen = SymmetricEigen::new(covariance);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let a0 = canonical_sign(eigen.eigenvectors.column(order[0]).normalize());
    let a1 = canonical_sign(eigen.eigenvectors.column(order[1]).normalize());
    let a2 = a0.cross(&a1).normalize();
    let variances_m2 = order.map(|i| eigen.eigenvalues[i].max(0.0));
    Some(Pca3 { mean, axes: [a0, a1, a2], variances_m2 })
}

fn canonical_sign(v: Vector3<f64>) -> Vector3<f64> {
    let largest = v.iter().copied().fold(0.0f64, |m, c| if c.abs() > m.abs() { c } else { m });
    if largest < 0.0 { -v } else { v }
}

/// PCA of pixel coordinates; `None` when there are none.
pub fn pca2(points: impl IntoIterator<Item = [f64; 2]> + Clone) -> Option<Pca2> {
    let (n, su, sv) =
        points.clone().into_iter().fold((0usize, 0.0, 0.0), |(n, su, sv), p| (n + 1, su + p[0], sv + p[1]));
    if n == 0 {
        return None;
    }
    let mean = [su / n as f64, sv / n as f64];
    let (suu, suv, svv) = points.into_iter().fold((0.0, 0.0, 0.0), |(a, b, c), p| {
        let (du, dv) = (p[0] - mean[0], p[1] - mean[1]);
        (a + du * du, b + du * dv, c + dv * dv)
    });
    let denom = if n > 1 { (n - 1) as f64 } else { 1.0 };
    let (a, b, c) = (suu / denom, suv / denom, svv / denom);
    let mut angle_rad = 0.5 * (2.0 * b).atan2(a - c);
    if angle_rad <= -std::f64::consts::FRAC_PI_2 {
        angle_rad += std::f64::consts::PI;
    }
    let half_sum = 0.5 * (a + c);
    let radius = (0.5 * (a - c)).hypot(b);
    Some(Pca2 { mean, angle_rad, variances_px2: [half_sum + radius, (half_sum - radius).max(0.0)] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disc_and_an_ellipse_have_their_equivalent_radius() {
        // A fine grid over a disc of radius 2 mm, and over an ellipse of semi-axes 4 and 1 mm
        // (√(4 · 1) = 2 mm too), tilted out of the xy plane.
        let tilt = nalgebra::Rotation3::from_euler_angles(0.3, -0.2, 0.5);
        let patch = |a: f64, b: f64| -> Vec<Point3<f64>> {
            let steps = (-400..=400).map(|i| i as f64 * 1e-5);
            steps
                .clone()
                .flat_map(|x| steps.clone().map(move |y| (x, y)))
                .filter(|(x, y)| (x / a).powi(2) + (y / b).powi(2) <= 1.0)
                .map(|(x, y)| tilt * Point3::new(x, y, 0.0))
                .collect()
        };
        for (a, b) in [(2e-3, 2e-3), (4e-3, 1e-3)] {
            let radius = pca3(patch(a, b)).unwrap().equivalent_radius_m();
            assert!((radius - 2e-3).abs() < 2e-5, "{a} × {b}: {radius}");
        }
    }

    #[test]
    fn line_along_a_tilted_axis() {
        let dir = Vector3::new(1.0, 2.0, -0.5).normalize();
        let points: Vec<Point3<f64>> = (0..11)
            .map(|i| {
                Point3::new(0.01, 0.0, 0.02)
                    + dir * (i as f64 - 5.0) * 1e-3
                    + Vector3::new(0.0, 0.0, 1e-5 * (i % 2) as f64)
            })
            .collect();
        let pca = pca3(points.iter().copied()).unwrap();
        assert!((pca.mean - Point3::new(0.01, 0.0, 0.02)).norm() < 1e-5);
        assert!(pca.axes[0].dot(&dir).abs() > 1.0 - 1e-6);
        assert!(pca.axes[0].y > 0.0, "largest component positive");
        assert!((pca.axes[2] - pca.axes[0].cross(&pca.axes[1])).norm() < 1e-12);
        // Variance of −5..5 mm in 1 mm steps, sample variance: 11 mm² · 1e-6.
        assert!((pca.variances_m2[0] - 11e-6).abs() < 1e-9, "{:?}", pca.variances_m2);
        assert!(pca.variances_m2[1] < 1e-9);
    }

    #[test]
    fn single_point_has_zero_variance() {
        let pca = pca3([Point3::new(1.0, 2.0, 3.0)]).unwrap();
        assert_eq!(pca.variances_m2, [0.0; 3]);
        assert!(pca3(std::iter::empty::<Point3<f64>>()).is_none());
    }

    #[test]
    fn image_angle_follows_u_towards_v() {
        for deg in [-80.0f64, -30.0, 0.0, 45.0, 89.0, 90.0] {
            let a = deg.to_radians();
            let pts: Vec<[f64; 2]> = (-20..=20)
                .flat_map(|t| [-1.0, 1.0].map(move |w| (t, w)))
                .map(|(t, w)| {
                    let (t, w) = (t as f64, w * 0.5);
                    [100.0 + t * a.cos() - w * a.sin(), 50.0 + t * a.sin() + w * a.cos()]
                })
                .collect();
            let pca = pca2(pts.iter().copied()).unwrap();
            assert!((pca.mean[0] - 100.0).abs() < 1e-9 && (pca.mean[1] - 50.0).abs() < 1e-9);
            assert!((pca.angle_rad - a).abs() < 1e-9, "{deg}: {}", pca.angle_rad.to_degrees());
            assert!(pca.variances_px2[0] > pca.variances_px2[1]);
        }
    }
}
