//! One detected contact: a DBSCAN cluster of the tactile cloud and what the controller and the
//! classifier read from it (paper §III-B, §III-D, §III-E).
//!
//! - centroid and 3-D PCA axes in the fingertip frame;
//! - image-plane centre and angle (2-D PCA of the points' pixels), for the classifier's crop;
//! - the contact estimate `p_obj`: the mean of the `contact_fraction` (paper: 30 %) of the
//!   cluster's points with the largest radius r, i.e. the least deformed ones (§III-D);
//! - the deformation depth λ: the largest deformation δ = r₀ − r among the cluster's points.

use crate::pca::{Pca2, Pca3, pca2, pca3};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// A cluster's pose in the image plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImagePose {
    /// Mean pixel (u, v) of the cluster's points.
    pub centre_px: [f64; 2],
    /// Major-axis angle from +u towards +v, radians, in (−π/2, π/2].
    pub angle_rad: f64,
    /// Variance along the major and minor image axes, px².
    pub variances_px2: [f64; 2],
}

impl From<Pca2> for ImagePose {
    fn from(p: Pca2) -> Self {
        Self { centre_px: p.mean, angle_rad: p.angle_rad, variances_px2: p.variances_px2 }
    }
}

/// One contact, in the fingertip frame, metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cluster {
    /// 1 for the largest cluster, 2 for the next, …; the value in the label image.
    pub label: u8,
    /// Indices into [`Perception::points_m`](crate::perceive::Perception::points_m).
    pub point_indices: Vec<u32>,
    pub centroid_m: Point3<f64>,
    /// Principal axes, by decreasing variance (`axes[0]` is the long axis of an elongated object).
    pub axes: [Vector3<f64>; 3],
    /// Variance along each axis, m².
    pub variances_m2: [f64; 3],
    /// Centre and angle in the image; `None` when no point of the cluster has a pixel.
    pub image: Option<ImagePose>,
    /// The contact estimate `p_obj`.
    pub contact_m: Point3<f64>,
    /// The deformation depth λ: largest δ = r₀ − r in the cluster, metres.
    pub deformation_depth_m: f64,
}

/// The per-point data a cluster is computed from, all indexed alike.
pub(crate) struct ClusterInput<'a> {
    pub points_m: &'a [Point3<f32>],
    /// Pixel (u, v) per point, NaN when the point has none.
    pub pixels: &'a [[f32; 2]],
    pub deformation_m: &'a [f32],
}

/// The deformation depth λ of the points `indices`: their largest δ (−∞ for none), metres.
pub(crate) fn deformation_depth_m(indices: &[u32], deformation_m: &[f32]) -> f32 {
    indices.iter().map(|&i| deformation_m[i as usize]).fold(f32::NEG_INFINITY, f32::max)
}

impl Cluster {
    /// Describes the cluster made of `indices` (non-empty).
    pub(crate) fn describe(label: u8, indices: Vec<u32>, input: &ClusterInput<'_>, contact_fraction: f64) -> Self {
        let shape = Shape::measure(&indices, input);
        let contact_m = contact_estimate(&indices, input.points_m, contact_fraction);
        Self {
            label,
            point_indices: indices,
            centroid_m: shape.centroid_m,
            axes: shape.axes,
            variances_m2: shape.variances_m2,
            image: shape.image,
            contact_m,
            deformation_depth_m: shape.deformation_depth_m,
        }
    }

    /// Measures the centroid, axes, image pose and deformation depth anew over the points
    /// `indices` of `region` (its whole contact region, [`crate::region`]); the point indices and
    /// `p_obj` stay. Nothing changes when `indices` is empty.
    pub(crate) fn measure_region(&mut self, indices: &[u32], region: &ClusterInput<'_>) {
        if indices.is_empty() {
            return;
        }
        let shape = Shape::measure(indices, region);
        self.centroid_m = shape.centroid_m;
        self.axes = shape.axes;
        self.variances_m2 = shape.variances_m2;
        self.image = shape.image;
        self.deformation_depth_m = shape.deformation_depth_m;
    }

    pub fn point_count(&self) -> usize {
        self.point_indices.len()
    }
}

/// Where a set of points lies and how it spreads: what a cluster reads off its points besides
/// `p_obj`.
struct Shape {
    centroid_m: Point3<f64>,
    axes: [Vector3<f64>; 3],
    variances_m2: [f64; 3],
    image: Option<ImagePose>,
    deformation_depth_m: f64,
}

impl Shape {
    /// The shape of the points `indices` (non-empty) of `input`.
    fn measure(indices: &[u32], input: &ClusterInput<'_>) -> Self {
        let point = |i: &u32| input.points_m[*i as usize].cast::<f64>();
        let Pca3 { mean, axes, variances_m2 } = pca3(indices.iter().map(point)).expect("a cluster has points");
        let pixel_of = |i: &u32| input.pixels[*i as usize];
        let with_pixel = indices.iter().map(pixel_of).filter(|p| p[0].is_finite() && p[1].is_finite());
        let image = pca2(with_pixel.map(|p| [f64::from(p[0]), f64::from(p[1])])).map(ImagePose::from);
        let deformation_depth_m = f64::from(deformation_depth_m(indices, input.deformation_m));
        Self { centroid_m: mean, axes, variances_m2, image, deformation_depth_m }
    }
}

/// Mean of the `fraction` (at least one) of the points with the largest radius |p|; ties are
/// broken by point index, so the result does not depend on the sort's internals.
fn contact_estimate(indices: &[u32], points: &[Point3<f32>], fraction: f64) -> Point3<f64> {
    let mut by_radius: Vec<(f32, u32)> = indices.iter().map(|&i| (points[i as usize].coords.norm(), i)).collect();
    let keep = ((fraction * by_radius.len() as f64).ceil() as usize).clamp(1, by_radius.len());
    let larger_first = |a: &(f32, u32), b: &(f32, u32)| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1));
    if keep < by_radius.len() {
        by_radius.select_nth_unstable_by(keep - 1, larger_first);
    }
    let sum = by_radius[..keep].iter().fold(Vector3::zeros(), |s, &(_, i)| s + points[i as usize].coords.cast::<f64>());
    Point3::from(sum / keep as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_estimate_averages_the_least_deformed_points() {
        // Ten points along z at radii 10..19 mm: the top 30 % are 17, 18, 19 mm.
        let points: Vec<Point3<f32>> = (0..10).map(|i| Point3::new(0.0, 0.0, (10 + i) as f32 * 1e-3)).collect();
        let indices: Vec<u32> = (0..10).rev().collect();
        let p = contact_estimate(&indices, &points, 0.3);
        assert!((p.z - 0.018).abs() < 1e-7, "{p}");
        let one = contact_estimate(&indices, &points, 0.0);
        assert!((one.z - 0.019).abs() < 1e-7);
        let all = contact_estimate(&indices, &points, 1.0);
        assert!((all.z - 0.0145).abs() < 1e-7);
    }

    #[test]
    fn describe_fills_every_field() {
        let points: Vec<Point3<f32>> =
            (0..20).map(|i| Point3::new(i as f32 * 1e-4, 0.0, 0.012 + (i % 3) as f32 * 1e-4)).collect();
        let pixels: Vec<[f32; 2]> =
            (0..20).map(|i| if i == 0 { [f32::NAN; 2] } else { [i as f32, 2.0 * i as f32] }).collect();
        let deformation: Vec<f32> = (0..20).map(|i| 0.003 + i as f32 * 1e-5).collect();
        let input = ClusterInput { points_m: &points, pixels: &pixels, deformation_m: &deformation };
        let c = Cluster::describe(1, (0..20).collect(), &input, 0.3);
        assert_eq!(c.point_count(), 20);
        assert!((c.centroid_m.x - 9.5e-4).abs() < 1e-9);
        assert!(c.axes[0].x.abs() > 0.99);
        let image = c.image.unwrap();
        assert!((image.centre_px[0] - 10.0).abs() < 1e-9, "pixel-less point skipped");
        assert!((image.angle_rad - 2f64.atan()).abs() < 1e-6);
        assert!((c.deformation_depth_m - 0.00319).abs() < 1e-7);
        assert!(c.contact_m.z > 0.0121);
    }
}
