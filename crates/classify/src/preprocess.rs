//! Per-cluster network input (paper §III-E.2): "the images were cropped to a size of 300 × 300,
//! and rotated according to the identified angle. By integrating RGB, depth, and labeled images,
//! the resulting input dimension became 300 × 300 × 5."
//!
//! The crop is sampled (bilinearly) from a `crop_px`-wide square around the cluster's image
//! centre, turned so that the cluster's major axis lies along the crop's x axis, onto an
//! `output_px` grid: `output_px = crop_px = 300` is the paper's input; a smaller `output_px`
//! covers the same region at lower resolution, for training on a CPU, one sample per output
//! pixel or the mean over its footprint ([`CropSampling`]). Channels, in order:
//! R, G, B (0–1), deformation δ = r₀ − r in millimetres (the depth channel, sensor-independent),
//! and the label mask (1 on this cluster's pixels, 0 elsewhere). Pixels outside the image are 0.

use pinch_core::RgbImage;
use pinch_tactile::{Cluster, LabelImage};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Channels of one network input.
pub const CHANNELS: usize = 5;

/// The largest network input side, pixels: over three times the paper's 300, and a bound on
/// the memory of one crop batch.
pub const MAX_OUTPUT_PX: usize = 1024;
/// The largest crop side, sensor pixels: a sensor frame's side at most
/// (`pinch_tactile::sensor::MAX_IMAGE_SIDE_PX`).
pub const MAX_CROP_PX: f64 = pinch_tactile::sensor::MAX_IMAGE_SIDE_PX as f64;

/// The crop's geometry.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CropConfig {
    /// Side of the sensor-image square the crop covers, pixels. Paper: 300.
    pub crop_px: f64,
    /// Side of the output grid, pixels. Paper: 300.
    pub output_px: usize,
    /// How each output pixel reads the sensor image (models stored before it have `point`).
    #[serde(default)]
    pub sampling: CropSampling,
}

impl Default for CropConfig {
    fn default() -> Self {
        Self { crop_px: 300.0, output_px: 300, sampling: CropSampling::Point }
    }
}

/// How an output pixel is sampled from the sensor image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CropSampling {
    /// One bilinear sample at the output pixel's centre. Below `crop_px / output_px` = 1 it is
    /// the paper's resampling; above it (the `cpu` config's 300 px onto 96), detail finer than
    /// an output pixel, such as the sensor's noise and thread crests, aliases.
    #[default]
    Point,
    /// The mean of ⌈crop_px / output_px⌉² bilinear samples spread evenly over the output
    /// pixel's footprint (a box filter), so that such detail averages out instead.
    Area,
}

impl CropSampling {
    /// Where an output pixel's samples lie along each axis, in output pixels from its centre.
    fn offsets(self, sensor_px_per_output_px: f64) -> Vec<f64> {
        let per_side = match self {
            CropSampling::Point => 1,
            CropSampling::Area => sensor_px_per_output_px.ceil().max(1.0) as usize,
        };
        (0..per_side).map(|k| (k as f64 + 0.5) / per_side as f64 - 0.5).collect()
    }
}

/// Per-channel normalisation, stored with a model: x' = (x − mean) / std.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ChannelStats {
    pub mean: [f32; CHANNELS],
    pub std: [f32; CHANNELS],
}

impl ChannelStats {
    /// No normalisation.
    pub fn identity() -> Self {
        Self { mean: [0.0; CHANNELS], std: [1.0; CHANNELS] }
    }

    /// Mean and standard deviation of each channel over `inputs` (CHW tensors of one size).
    pub fn measure(inputs: &[Vec<f32>]) -> Self {
        let mut stats = Self::identity();
        let per_channel = inputs.first().map_or(0, |t| t.len() / CHANNELS);
        if per_channel == 0 {
            return stats;
        }
        for c in 0..CHANNELS {
            let values = inputs.iter().flat_map(|t| &t[c * per_channel..(c + 1) * per_channel]);
            let (n, sum, sum_sq) =
                values.fold((0f64, 0f64, 0f64), |(n, s, q), &v| (n + 1.0, s + f64::from(v), q + f64::from(v).powi(2)));
            let mean = sum / n;
            stats.mean[c] = mean as f32;
            stats.std[c] = ((sum_sq / n - mean * mean).max(0.0).sqrt() as f32).max(1e-6);
        }
        stats
    }

    /// Normalises a CHW tensor in place.
    pub fn apply(&self, tensor: &mut [f32]) {
        let per_channel = tensor.len() / CHANNELS;
        for (c, chunk) in tensor.chunks_mut(per_channel.max(1)).enumerate().take(CHANNELS) {
            chunk.iter_mut().for_each(|v| *v = (*v - self.mean[c]) / self.std[c]);
        }
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum PreprocessError {
    #[error(
        "the RGB image is {rgb:?} px, the deformation map {depth} values and the label image {labels:?}; they must match"
    )]
    SizeMismatch { rgb: (u32, u32), depth: usize, labels: (u32, u32) },
    #[error("cluster {label} has no image-plane pose to crop around")]
    NoImagePose { label: u8 },
    #[error("crop config: {0}")]
    Config(String),
}

/// One frame's images, as perception and the sensor give them.
#[derive(Debug, Clone, Copy)]
pub struct ClusterInput<'a> {
    pub rgb: &'a RgbImage,
    /// δ = r₀ − r per pixel, metres (NaN where there is no reading).
    pub deformation_m: &'a [f32],
    pub labels: &'a LabelImage,
}

fn check(input: &ClusterInput<'_>, config: &CropConfig) -> Result<(), PreprocessError> {
    let (w, h) = (input.rgb.width(), input.rgb.height());
    if input.deformation_m.len() as u64 != u64::from(w) * u64::from(h)
        || (input.labels.width, input.labels.height) != (w, h)
    {
        return Err(PreprocessError::SizeMismatch {
            rgb: (w, h),
            depth: input.deformation_m.len(),
            labels: (input.labels.width, input.labels.height),
        });
    }
    if config.output_px == 0 || !(config.crop_px.is_finite() && config.crop_px > 0.0) {
        return Err(PreprocessError::Config(format!(
            "crop_px {} and output_px {} must be positive",
            config.crop_px, config.output_px
        )));
    }
    Ok(())
}

/// The pixels a bilinear sample at (u, v) reads and their weights, found once and read for
/// every channel: only taps inside the image with a positive weight, at most four.
struct BilinearTaps {
    taps: [(usize, f32); 4],
    len: usize,
}

impl BilinearTaps {
    fn at(width: usize, height: usize, u: f64, v: f64) -> Self {
        let (u0, v0) = (u.floor(), v.floor());
        let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
        let mut taps = Self { taps: [(0, 0.0); 4], len: 0 };
        for (du, dv, weight) in
            [(0, 0, (1.0 - fu) * (1.0 - fv)), (1, 0, fu * (1.0 - fv)), (0, 1, (1.0 - fu) * fv), (1, 1, fu * fv)]
        {
            let (x, y) = (u0 as i64 + du, v0 as i64 + dv);
            if weight > 0.0 && x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height {
                taps.taps[taps.len] = (y as usize * width + x as usize, weight);
                taps.len += 1;
            }
        }
        taps
    }

    /// One channel's bilinear sample; 0 outside the image or where the value is not finite.
    fn read(&self, value: impl Fn(usize) -> f32) -> f32 {
        let mut total = 0.0;
        for &(k, weight) in &self.taps[..self.len] {
            let sampled = value(k);
            if sampled.is_finite() {
                total += weight * sampled;
            }
        }
        total
    }
}

/// The 5-channel CHW input of one cluster.
pub fn crop_cluster(
    input: &ClusterInput<'_>,
    cluster: &Cluster,
    config: &CropConfig,
) -> Result<Vec<f32>, PreprocessError> {
    check(input, config)?;
    let pose = cluster.image.ok_or(PreprocessError::NoImagePose { label: cluster.label })?;
    Ok(crop_at(input, pose.centre_px, pose.angle_rad, Some(cluster.label), config))
}

/// The 5-channel CHW input of a frame in which perception found no cluster (label 22's
/// "nothing detected"): centred on `centre_px` (the image centre), unturned, an empty mask.
pub fn crop_centre(
    input: &ClusterInput<'_>,
    centre_px: [f64; 2],
    config: &CropConfig,
) -> Result<Vec<f32>, PreprocessError> {
    check(input, config)?;
    Ok(crop_at(input, centre_px, 0.0, None, config))
}

fn crop_at(
    input: &ClusterInput<'_>,
    centre_px: [f64; 2],
    angle_rad: f64,
    mask_label: Option<u8>,
    config: &CropConfig,
) -> Vec<f32> {
    let (w, h) = (input.rgb.width() as usize, input.rgb.height() as usize);
    let n = config.output_px;
    let scale = config.crop_px / n as f64;
    let (sin, cos) = angle_rad.sin_cos();
    let half = 0.5 * (n as f64 - 1.0);
    let offsets = config.sampling.offsets(scale);
    let weight = 1.0 / (offsets.len() * offsets.len()) as f32;
    let rgb = input.rgb.data();
    let mut out = vec![0f32; CHANNELS * n * n];
    for i in 0..n {
        for j in 0..n {
            let at = i * n + j;
            for (dy, dx) in offsets.iter().flat_map(|&dy| offsets.iter().map(move |&dx| (dy, dx))) {
                // Crop x runs along the cluster's major axis.
                let (x, y) = ((j as f64 - half + dx) * scale, (i as f64 - half + dy) * scale);
                let u = centre_px[0] + cos * x - sin * y;
                let v = centre_px[1] + sin * x + cos * y;
                let taps = BilinearTaps::at(w, h, u, v);
                for c in 0..3 {
                    out[c * n * n + at] += weight * taps.read(|k| f32::from(rgb[3 * k + c]) / 255.0);
                }
                out[3 * n * n + at] += weight * taps.read(|k| input.deformation_m[k] * 1e3);
                if let Some(label) = mask_label {
                    out[4 * n * n + at] +=
                        weight * taps.read(|k| if input.labels.labels[k] == label { 1.0 } else { 0.0 });
                }
            }
        }
    }
    out
}

/// A CHW crop turned by 180° about its centre (both image axes of every channel reversed): the
/// same cluster cropped at its PCA angle + π, the other reading of an axis that has no sign.
pub fn half_turn(chw: &[f32]) -> Vec<f32> {
    let per_channel = chw.len() / CHANNELS;
    chw.chunks(per_channel).flat_map(|c| c.iter().rev().copied()).collect()
}

/// The inputs of up to `max_clusters` clusters (paper: four), largest first.
pub fn crop_clusters(
    input: &ClusterInput<'_>,
    clusters: &[Cluster],
    config: &CropConfig,
    max_clusters: usize,
) -> Result<Vec<Vec<f32>>, PreprocessError> {
    clusters.iter().take(max_clusters).map(|c| crop_cluster(input, c, config)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};
    use pinch_tactile::cluster::ImagePose;

    #[test]
    fn a_half_turn_reverses_each_channel() {
        let chw: Vec<f32> = (0..CHANNELS * 4).map(|v| v as f32).collect();
        let turned = half_turn(&chw);
        assert_eq!(&turned[..4], &[3.0, 2.0, 1.0, 0.0]);
        assert_eq!(half_turn(&turned), chw);
    }

    /// A 64×64 frame with a bright bar along +u through (40, 20), labelled 1, deformed 4 mm.
    fn frame() -> (RgbImage, Vec<f32>, LabelImage) {
        let (w, h) = (64u32, 64u32);
        let mut rgb = RgbImage::zeros(w, h);
        let mut depth = vec![0f32; 64 * 64];
        let mut labels = vec![0u8; 64 * 64];
        for u in 30..50usize {
            for v in 19..22usize {
                let k = v * 64 + u;
                rgb.data_mut()[3 * k] = 255;
                depth[k] = 0.004;
                labels[k] = 1;
            }
        }
        (rgb, depth, LabelImage { width: w, height: h, labels })
    }

    fn cluster(angle_rad: f64) -> Cluster {
        Cluster {
            label: 1,
            point_indices: vec![],
            centroid_m: Point3::origin(),
            axes: [Vector3::x(), Vector3::y(), Vector3::z()],
            variances_m2: [0.0; 3],
            image: Some(ImagePose { centre_px: [40.0, 20.0], angle_rad, variances_px2: [1.0, 1.0] }),
            contact_m: Point3::origin(),
            deformation_depth_m: 0.004,
        }
    }

    #[test]
    fn the_crop_is_centred_and_turned_onto_the_major_axis() {
        let (rgb, depth, labels) = frame();
        let input = ClusterInput { rgb: &rgb, deformation_m: &depth, labels: &labels };
        let config = CropConfig { crop_px: 32.0, output_px: 32, ..CropConfig::default() };
        let n = 32;
        // Angle 0: the bar stays along the crop's rows, through its centre.
        let crop = crop_cluster(&input, &cluster(0.0), &config).unwrap();
        let red = |i: usize, j: usize| crop[i * n + j];
        assert!(red(16, 16) > 0.9 && red(16, 8) > 0.9 && red(4, 16) < 0.1);
        assert!((crop[3 * n * n + 16 * n + 16] - 4.0).abs() < 1e-4, "deformation in mm");
        assert!((crop[4 * n * n + 16 * n + 16] - 1.0).abs() < 1e-6, "label mask");
        // Angle 90°: the crop's x axis runs along +v, so the horizontal bar turns vertical.
        let turned = crop_cluster(&input, &cluster(std::f64::consts::FRAC_PI_2), &config).unwrap();
        assert!(turned[8 * n + 16] > 0.9 && turned[16 * n + 4] < 0.1);
    }

    #[test]
    fn area_sampling_averages_what_point_sampling_aliases() {
        // Red stripes one sensor pixel wide, every other column: finer than the output grid.
        let (mut rgb, _, labels) = frame();
        for k in 0..64 * 64 {
            rgb.data_mut()[3 * k] = if k % 2 == 0 { 255 } else { 0 };
        }
        let depth = vec![0.004f32; 64 * 64];
        let input = ClusterInput { rgb: &rgb, deformation_m: &depth, labels: &labels };
        let n = 8;
        let point = CropConfig { crop_px: 24.0, output_px: n, sampling: CropSampling::Point };
        let area = CropConfig { sampling: CropSampling::Area, ..point };
        let crop = |config: &CropConfig| crop_centre(&input, [32.5, 32.5], config).unwrap();
        let (aliased, averaged) = (crop(&point), crop(&area));
        // Output pixel centres 3 sensor pixels apart land on stripes of alternating colour.
        let red = |chw: &[f32]| chw[..n * n].to_vec();
        assert!(red(&aliased).iter().any(|&v| v > 0.9) && red(&aliased).iter().any(|&v| v < 0.1), "{aliased:?}");
        assert!(red(&averaged).iter().all(|&v| (v - 0.5).abs() < 0.2), "{averaged:?}");
        // A uniform deformation reads the same either way.
        let deformation = |chw: &[f32]| chw[3 * n * n..4 * n * n].to_vec();
        assert!(deformation(&aliased).iter().chain(&deformation(&averaged)).all(|&v| (v - 4.0).abs() < 1e-4));
    }

    #[test]
    fn stats_normalise_and_errors_are_clear() {
        let inputs = vec![vec![1.0f32; CHANNELS * 4], vec![3.0f32; CHANNELS * 4]];
        let stats = ChannelStats::measure(&inputs);
        assert_eq!(stats.mean, [2.0; CHANNELS]);
        assert!((stats.std[0] - 1.0).abs() < 1e-6);
        let mut t = inputs[1].clone();
        stats.apply(&mut t);
        assert!(t.iter().all(|v| (v - 1.0).abs() < 1e-6));

        let (rgb, depth, labels) = frame();
        let short = &depth[..10];
        let bad = ClusterInput { rgb: &rgb, deformation_m: short, labels: &labels };
        assert!(matches!(
            crop_cluster(&bad, &cluster(0.0), &CropConfig::default()),
            Err(PreprocessError::SizeMismatch { .. })
        ));
        let input = ClusterInput { rgb: &rgb, deformation_m: &depth, labels: &labels };
        let mut no_pose = cluster(0.0);
        no_pose.image = None;
        assert_eq!(
            crop_cluster(&input, &no_pose, &CropConfig::default()),
            Err(PreprocessError::NoImagePose { label: 1 })
        );
        let centred =
            crop_centre(&input, [40.0, 20.0], &CropConfig { crop_px: 32.0, output_px: 32, ..CropConfig::default() })
                .unwrap();
        assert!(
            centred[16 * 32 + 16] > 0.9 && centred[4 * 32 * 32..].iter().all(|&m| m == 0.0),
            "no mask without a cluster"
        );
        let zero = CropConfig { crop_px: 300.0, output_px: 0, ..CropConfig::default() };
        assert!(matches!(crop_cluster(&input, &cluster(0.0), &zero), Err(PreprocessError::Config(_))));
    }
}
