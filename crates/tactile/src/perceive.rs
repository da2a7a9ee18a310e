//! The perception step of the paper (§III-B): from one radial depth image (or a point cloud in the
//! fingertip frame) to at most four contacts.
//!
//! depth image → points deformed by more than 3 mm → plus a random 4 % of the undeformed points →
//! at most 5000 points → DBSCAN → at most 4 clusters, largest first → per cluster centroid, PCA,
//! image-plane centre and angle, contact estimate `p_obj` and deformation depth
//! ([`Cluster`]) → label image (0 = none, 1..4). Every number is a field of
//! [`PerceptionConfig`], whose defaults are the paper's; the paper does not give its DBSCAN
//! parameters, ours are chosen so that a 4 %-sampled undeformed gel is noise while the thinnest
//! catalogue object (a 0.8 mm wire) is a cluster, and so that contacts 2 mm apart stay apart.
//! Beyond the paper, [`PerceptionConfig::join_pieces`] joins the clusters that are pieces
//! of one contact before the four are chosen, and the pieces of DBSCAN's deformed noise that
//! belong to one of them ([`crate::saddle`]), and
//! [`PerceptionConfig::measure_full_region`] measures each kept cluster over its whole contact
//! region at full resolution rather than over its sampled points ([`crate::region`]).
//!
//! Sampling is seeded and exact in distribution: each undeformed point is kept independently with
//! probability `undeformed_fraction`, then a uniform `max_points`-subset of the union is kept.
//! We draw the same thing without touching every pixel with the random generator: the number of
//! undeformed points kept is binomial, the split of the truncated set between deformed and
//! undeformed points hypergeometric, and each part a uniform subset. Points stay in raster (or
//! input) order, so DBSCAN's cluster numbering, and hence tie-breaking between clusters of equal
//! size, is deterministic: equal sizes keep DBSCAN's order (lowest-indexed core point first).
//!
//! Build a [`Perceiver`] once per sensor (it precomputes every pixel's direction) and call it per
//! frame; [`perceive`] and [`perceive_cloud`] are one-shot conveniences.

pub mod overlay;

use crate::cluster::{Cluster, ClusterInput, deformation_depth_m};
use crate::dbscan::{AnchorLabels, DbscanError, DbscanParams, dbscan};
use crate::pca::pca3;
use crate::region::{self, DeformedPoints, PixelGrid};
use crate::saddle::{self, DeformationField, PieceJoin};
use crate::sensor::{Calibration, DirectionMap, SensorError};
use nalgebra::{Point3, Vector3};
use pinch_core::{PointCloud, RadialDepth};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Binomial, Distribution, Hypergeometric};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;
use wide::{f32x8, i8x16, i16x8, u8x16};

/// The saddles of [`PerceptionConfig::join_pieces`] are found on blocks of this many
/// pixels a side ([`crate::saddle::DeformationField`]).
const SADDLE_POOL_PX: usize = 2;

/// How much deeper than the calibration's largest indentation a reading may be before it is
/// refused, metres: room for image noise and the 1 µm steps of pinch's depth PNG. A reading
/// beyond it is no gel surface; most often the file holds δ, or millimetres of another sensor.
pub const DEPTH_TOLERANCE_M: f64 = 1e-3;

/// Every parameter of the perception step; the defaults are the paper's (§III-B).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    /// A point is deformed when δ = r₀ − r exceeds this, metres (paper: 3 mm).
    pub deformation_threshold_m: f64,
    /// Fraction of the undeformed points added at random (paper: 4 %).
    pub undeformed_fraction: f64,
    /// The cloud is truncated at random to at most this many points (paper: 5000).
    pub max_points: usize,
    /// DBSCAN parameters (not given in the paper; eps 1 mm, 30 samples).
    pub dbscan: DbscanParams,
    /// At most this many clusters are kept, largest first (paper: 4; at most 255).
    pub max_clusters: usize,
    /// `p_obj` averages this fraction of a cluster's points with the largest r (paper: 30 %).
    pub contact_fraction: f64,
    /// Seed of the sampling.
    pub seed: u64,
    /// None (the default, the paper): every DBSCAN cluster is a contact. Some(rule): clusters
    /// whose saddle (the deepest level at which the deformation joins them) passes `rule` are
    /// one contact, the pieces of one object (beyond the paper; [`crate::saddle`] module docs).
    /// In TOML an empty `[join_pieces]` table takes the measured rule. A cluster's depth is the
    /// largest δ of its sampled points, the saddle is read off every pixel.
    pub join_pieces: Option<PieceJoin>,
    /// False (the default, the paper): a cluster's centroid, PCA, image pose and depth are
    /// measured on its sampled points. True: on its whole contact region at full resolution,
    /// every deformed input point joined through deformed pixels to its deformed points or to
    /// the deformed noise near them (beyond the paper; [`crate::region`]). Its point indices and
    /// `p_obj` stay the sampled ones.
    pub measure_full_region: bool,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            deformation_threshold_m: 0.003,
            undeformed_fraction: 0.04,
            max_points: 5000,
            dbscan: DbscanParams::default(),
            max_clusters: 4,
            contact_fraction: 0.30,
            seed: 0,
            join_pieces: None,
            measure_full_region: false,
        }
    }
}

/// Why perception refused its input.
#[derive(Debug, Error)]
pub enum PerceptionError {
    #[error("{origin}: not a valid perception config: {detail}")]
    Config { origin: String, detail: String },
    #[error("perception config: `{field}` {problem}")]
    Field { field: &'static str, problem: String },
    #[error(transparent)]
    Sensor(#[from] SensorError),
    #[error("radial depth at pixel ({u}, {v}) is {value} m; expected a finite radius ≥ 0 or NaN for no reading")]
    BadDepth { u: u32, v: u32, value: f32 },
    /// A reading closer to the hemisphere centre than the gel can be pressed: the reference less
    /// the calibration's largest indentation, less [`DEPTH_TOLERANCE_M`].
    #[error(
        "{at} lies {radius_m} m from the fingertip centre, closer than the gel can be pressed ({min_radius_m} m: the undeformed radius less the calibration's largest indentation); is it a radial depth r, not a deformation δ?"
    )]
    DeeperThanGel { at: String, radius_m: f32, min_radius_m: f32 },
    #[error("point {index} of the cloud is not finite: {point:?}")]
    NonFinitePoint { index: usize, point: [f32; 3] },
    #[error(
        "point {index} of the cloud, {point:?} m, lies {radius_m} m from the fingertip centre: more than 1 m outside the gel, so not a tactile point (is the cloud in millimetres? pass --mm)"
    )]
    FarPoint { index: usize, point: [f32; 3], radius_m: f32 },
    #[error(transparent)]
    Dbscan(#[from] DbscanError),
}

impl PerceptionConfig {
    /// Parses a TOML config; missing keys take their defaults. `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, PerceptionError> {
        let config: Self = toml::from_str(text)
            .map_err(|e| PerceptionError::Config { origin: origin.to_string(), detail: e.to_string() })?;
        config.validate()?;
        Ok(config)
    }

    /// Reads a TOML config file.
    pub fn from_path(path: &Path) -> Result<Self, PerceptionError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| PerceptionError::Config { origin: path.display().to_string(), detail: e.to_string() })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    pub fn validate(&self) -> Result<(), PerceptionError> {
        let field =
            |field: &'static str, problem: &str| Err(PerceptionError::Field { field, problem: problem.to_string() });
        if !(self.deformation_threshold_m.is_finite() && self.deformation_threshold_m >= 0.0) {
            return field("deformation_threshold_m", "must be a finite length ≥ 0 m");
        }
        if !(0.0..=1.0).contains(&self.undeformed_fraction) {
            return field("undeformed_fraction", "must be in [0, 1]");
        }
        if self.max_points == 0 {
            return field("max_points", "must be at least 1");
        }
        if !(1..=255).contains(&self.max_clusters) {
            return field("max_clusters", "must be in 1..=255 (labels are 8-bit)");
        }
        if !(0.0..=1.0).contains(&self.contact_fraction) {
            return field("contact_fraction", "must be in [0, 1]");
        }
        if let Some((name, problem)) = self.join_pieces.as_ref().and_then(PieceJoin::invalid_field) {
            return Err(PerceptionError::Field { field: "join_pieces", problem: format!("`{name}` {problem}") });
        }
        self.dbscan.validate()?;
        Ok(())
    }
}

/// The result of one perception step.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Perception {
    /// The sampled cloud DBSCAN ran on, fingertip frame, metres.
    pub points_m: Vec<Point3<f32>>,
    /// Where each point came from: its row-major pixel index (depth input) or its index in the
    /// input cloud.
    pub source_index: Vec<u32>,
    /// Pixel (u, v) of each point; NaN for a cloud point that projects outside the image circle.
    pub pixels: Vec<[f32; 2]>,
    /// Deformation δ = r₀ − r of each point, metres.
    pub deformation_m: Vec<f32>,
    /// Whether each point is a DBSCAN core point.
    pub is_core: Vec<bool>,
    /// Label of each point: 0 for noise or a cluster beyond `max_clusters`, else its cluster's label.
    pub labels: Vec<u8>,
    /// The kept clusters, largest first; `clusters[k].label == k + 1`.
    pub clusters: Vec<Cluster>,
    /// Clusters DBSCAN found, before the pieces of a contact are joined (`join_pieces`) and
    /// the largest `max_clusters` kept.
    pub dbscan_cluster_count: usize,
    /// Deformed points (δ above the threshold) in the input, before sampling.
    pub deformed_count: usize,
}

impl Perception {
    /// The largest cluster, the one the controller follows (paper §III-B).
    pub fn largest(&self) -> Option<&Cluster> {
        self.clusters.first()
    }
}

/// A per-pixel label image: 0 = none, k = cluster k (1 the largest).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelImage {
    pub width: u32,
    pub height: u32,
    /// Row-major labels.
    pub labels: Vec<u8>,
}

/// The perception step for one sensor: its calibration, every pixel's direction, its undeformed
/// reference and the config.
#[derive(Debug, Clone)]
pub struct Perceiver {
    calibration: Calibration,
    config: PerceptionConfig,
    directions: DirectionMap,
    reference: RadialDepth,
    /// When the reference is one radius wherever it has a reading (the calibration's sphere):
    /// that radius and the pixels with a reading, 64 to a word, so that a frame's scan reads
    /// only the frame.
    uniform_reference: Option<(f32, Vec<u64>)>,
}

/// One-shot perception of a radial depth image; build a [`Perceiver`] to process many frames.
pub fn perceive(
    depth: &RadialDepth,
    calibration: &Calibration,
    config: &PerceptionConfig,
) -> Result<Perception, PerceptionError> {
    Perceiver::new(calibration, *config)?.perceive_depth(depth)
}

/// One-shot perception of a point cloud in the fingertip frame.
pub fn perceive_cloud(
    cloud: &PointCloud,
    calibration: &Calibration,
    config: &PerceptionConfig,
) -> Result<Perception, PerceptionError> {
    Perceiver::new(calibration, *config)?.perceive_cloud(cloud)
}

impl Perceiver {
    /// A perceiver whose reference is the calibration's undeformed gel (r₀ = R).
    pub fn new(calibration: &Calibration, config: PerceptionConfig) -> Result<Self, PerceptionError> {
        config.validate()?;
        Ok(Self {
            calibration: calibration.clone(),
            config,
            directions: calibration.direction_map(),
            uniform_reference: uniform(&calibration.reference_depth()),
            reference: calibration.reference_depth(),
        })
    }

    /// Replaces the reference with a measured undeformed frame (NaN where it has no reading).
    pub fn with_reference(mut self, reference: RadialDepth) -> Result<Self, PerceptionError> {
        self.calibration.check_size(reference.width(), reference.height(), "reference depth")?;
        self.uniform_reference = uniform(&reference);
        self.reference = reference;
        Ok(self)
    }

    pub fn config(&self) -> &PerceptionConfig {
        &self.config
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// Perception of one radial depth image of this sensor.
    pub fn perceive_depth(&self, depth: &RadialDepth) -> Result<Perception, PerceptionError> {
        self.calibration.check_size(depth.width(), depth.height(), "radial depth")?;
        let candidates = match &self.uniform_reference {
            Some((r0, known)) => Candidates::scan_uniform(depth.r_m(), *r0, known, self.limits()),
            None => Candidates::scan(depth.r_m(), self.reference.r_m(), self.limits()),
        }
        .map_err(|i| self.bad_depth(depth, i))?;
        let chosen = candidates.sample(&self.config);
        let width = depth.width() as usize;
        let (r, dirs) = (depth.r_m(), self.directions.as_slice());
        // The sampled pixels are scattered over a frame and a direction table of megabytes: a
        // loop that does nothing but these loads lets the processor overlap their cache misses.
        let points = chosen
            .iter()
            .map(|&i| {
                let (d, r) = (dirs[i as usize], r[i as usize]);
                Point3::new(r * d[0], r * d[1], r * d[2])
            })
            .collect();
        let deformation = match &self.uniform_reference {
            Some((r0, _)) => chosen.iter().map(|&i| r0 - r[i as usize]).collect(),
            None => chosen.iter().map(|&i| self.reference.r_m()[i as usize] - r[i as usize]).collect(),
        };
        let pixels = chosen.iter().map(|&i| [(i as usize % width) as f32, (i as usize / width) as f32]).collect();
        let input = SampledPoints { points, source: chosen, pixels, deformation };
        // The full reference, not the uniform radius: it is NaN outside the image circle, where
        // the scan checked nothing, so whatever a foreign image holds there stays out.
        let field = |floor: f32| {
            let mut field = self.deformation_field(floor);
            for (v, (r, r0)) in r.chunks(width).zip(self.reference.r_m().chunks(width)).enumerate() {
                field.add_row(v, r, r0);
            }
            field
        };
        let deformed = || {
            let (pixels, r0, grid) = (&candidates.deformed, self.reference.r_m(), self.pixel_grid());
            let uv = grid.raster_uv(pixels);
            DeformedPoints {
                points_m: pixels.iter().map(|&i| Point3::from(dirs[i as usize].map(|d| d * r[i as usize]))).collect(),
                pixels: uv.iter().map(|&(u, v)| [u as f32, v as f32]).collect(),
                cells: uv.iter().map(|&(u, v)| Some(grid.cell(u, v))).collect(),
                deformation_m: pixels.iter().map(|&i| r0[i as usize] - r[i as usize]).collect(),
            }
        };
        self.finish(input, candidates.deformed.len(), field, deformed)
    }

    /// The grid the contact regions of `measure_full_region` grow on.
    fn pixel_grid(&self) -> PixelGrid {
        PixelGrid::new(self.calibration.width() as usize, self.calibration.height() as usize)
    }

    /// An empty field of this sensor's image, on blocks of [`SADDLE_POOL_PX`].
    fn deformation_field(&self, floor_m: f32) -> DeformationField {
        let (width, height) = (self.calibration.width() as usize, self.calibration.height() as usize);
        DeformationField::new(width, height, SADDLE_POOL_PX, floor_m)
    }

    /// Perception of a point cloud in this sensor's fingertip frame. r = |p|; r₀ is the
    /// reference at the pixel the point projects to (R where it projects outside the image).
    pub fn perceive_cloud(&self, cloud: &PointCloud) -> Result<Perception, PerceptionError> {
        if let Some(index) = cloud.first_non_finite() {
            let p = cloud.points_m[index];
            return Err(PerceptionError::NonFinitePoint { index, point: [p.x, p.y, p.z] });
        }
        let projected: Vec<([f32; 2], f32)> = cloud.points_m.iter().map(|p| self.project(p)).collect();
        let r: Vec<f32> = cloud.points_m.iter().map(|p| p.coords.norm()).collect();
        let r0: Vec<f32> = projected.iter().map(|&(_, r0)| r0).collect();
        // The scan refuses δ < −1 m, which a finite point farther than 1 m beyond the gel has,
        // and a point deeper than the gel's travel.
        let candidates = Candidates::scan(&r, &r0, self.limits()).map_err(|index| {
            let p = cloud.points_m[index];
            let at = || format!("point {index} of the cloud, {:?} m,", [p.x, p.y, p.z]);
            self.deeper_than_gel(at, r[index], r0[index]).unwrap_or(PerceptionError::FarPoint {
                index,
                point: [p.x, p.y, p.z],
                radius_m: r[index],
            })
        })?;
        let chosen = candidates.sample(&self.config);
        let input = SampledPoints {
            points: chosen.iter().map(|&i| cloud.points_m[i as usize]).collect(),
            pixels: chosen.iter().map(|&i| projected[i as usize].0).collect(),
            deformation: chosen.iter().map(|&i| r0[i as usize] - r[i as usize]).collect(),
            source: chosen,
        };
        let field = |floor: f32| {
            let mut field = self.deformation_field(floor);
            for (&(uv, r0), &r) in projected.iter().zip(&r) {
                if r0 - r > floor
                    && let Some(pixel) = self.pixel_index(uv)
                {
                    field.add(pixel, r0 - r);
                }
            }
            field
        };
        let deformed = || {
            let (indices, grid) = (&candidates.deformed, self.pixel_grid());
            DeformedPoints {
                points_m: indices.iter().map(|&i| cloud.points_m[i as usize]).collect(),
                pixels: indices.iter().map(|&i| projected[i as usize].0).collect(),
                cells: indices.iter().map(|&i| grid.cell_at(projected[i as usize].0)).collect(),
                deformation_m: indices.iter().map(|&i| r0[i as usize] - r[i as usize]).collect(),
            }
        };
        self.finish(input, candidates.deformed.len(), field, deformed)
    }

    /// The pixel (v·width + u) nearest to image coordinates `uv`, if inside the image.
    fn pixel_index(&self, uv: [f32; 2]) -> Option<u32> {
        let (u, v) = self.pixel_grid().nearest_pixel(uv)?;
        Some((v * self.calibration.width() as usize + u) as u32)
    }

    /// The label image of a perception of `depth` (the same frame): every deformed pixel within
    /// eps of a core point of a kept cluster takes that cluster's label (the lowest, if several),
    /// and every sampled point its own label.
    pub fn label_image(&self, depth: &RadialDepth, perception: &Perception) -> Result<LabelImage, PerceptionError> {
        self.calibration.check_size(depth.width(), depth.height(), "radial depth")?;
        let thr = self.threshold();
        let (r, r0, dirs) = (depth.r_m(), self.reference.r_m(), self.directions.as_slice());
        let deformed = (0..r.len()).filter(|&k| r0[k] - r[k] > thr).map(|k| {
            let d = dirs[k];
            (k, Point3::new(r[k] * d[0], r[k] * d[1], r[k] * d[2]))
        });
        self.paint(perception, deformed)
    }

    /// The label image of a perception of `cloud`: as [`Self::label_image`], each deformed point
    /// painted at the pixel it projects to.
    pub fn label_image_cloud(
        &self,
        cloud: &PointCloud,
        perception: &Perception,
    ) -> Result<LabelImage, PerceptionError> {
        let thr = self.threshold();
        let width = self.calibration.width() as usize;
        let deformed = cloud.points_m.iter().filter_map(|p| {
            let ([u, v], r0) = self.project(p);
            let inside = u.is_finite() && v.is_finite() && r0 - p.coords.norm() > thr;
            inside.then(|| (v.round() as usize * width + u.round() as usize, *p))
        });
        self.paint(perception, deformed)
    }

    fn paint(
        &self,
        perception: &Perception,
        deformed: impl Iterator<Item = (usize, Point3<f32>)>,
    ) -> Result<LabelImage, PerceptionError> {
        let (width, height) = (self.calibration.width(), self.calibration.height());
        let mut labels = vec![0u8; self.calibration.pixel_count()];
        let anchors: Vec<usize> =
            (0..perception.points_m.len()).filter(|&i| perception.is_core[i] && perception.labels[i] > 0).collect();
        let anchor_points: Vec<Point3<f32>> = anchors.iter().map(|&i| perception.points_m[i]).collect();
        let anchor_labels: Vec<u8> = anchors.iter().map(|&i| perception.labels[i]).collect();
        if let Some(lookup) = AnchorLabels::new(&anchor_points, &anchor_labels, self.config.dbscan.eps_m)? {
            let mut rows = Vec::new();
            for (pixel, p) in deformed {
                if pixel < labels.len() {
                    labels[pixel] = lookup.label_near(&p, &mut rows);
                }
            }
        }
        for (i, px) in perception.pixels.iter().enumerate() {
            if perception.labels[i] > 0 && px[0].is_finite() && px[1].is_finite() {
                let (u, v) = (px[0].round() as i64, px[1].round() as i64);
                if (0..i64::from(width)).contains(&u) && (0..i64::from(height)).contains(&v) {
                    labels[v as usize * width as usize + u as usize] = perception.labels[i];
                }
            }
        }
        Ok(LabelImage { width, height, labels })
    }

    fn limits(&self) -> DeformationLimits {
        DeformationLimits { threshold: self.threshold(), deepest: self.deepest() }
    }

    fn threshold(&self) -> f32 {
        self.config.deformation_threshold_m as f32
    }

    /// The largest deformation δ a reading may show.
    fn deepest(&self) -> f32 {
        (self.calibration.max_indentation_m() + DEPTH_TOLERANCE_M) as f32
    }

    fn bad_depth(&self, depth: &RadialDepth, index: usize) -> PerceptionError {
        let (u, v) = ((index % depth.width() as usize) as u32, (index / depth.width() as usize) as u32);
        let value = depth.r_m()[index];
        let at = || format!("the reading at pixel ({u}, {v})");
        self.deeper_than_gel(at, value, self.reference.r_m()[index]).unwrap_or(PerceptionError::BadDepth {
            u,
            v,
            value,
        })
    }

    /// The error for a radius `r` that lies deeper than the gel goes below the reference `r0`,
    /// if it does; `at` names the reading.
    fn deeper_than_gel(&self, at: impl FnOnce() -> String, r: f32, r0: f32) -> Option<PerceptionError> {
        // The scan's own test, δ = r₀ − r > deepest, so that the error matches what it flagged.
        (r >= 0.0 && r.is_finite() && r0 - r > self.deepest()).then(|| PerceptionError::DeeperThanGel {
            at: at(),
            radius_m: r,
            min_radius_m: r0 - self.deepest(),
        })
    }

    /// The pixel a fingertip-frame point projects to (NaN outside the image circle) and r₀ there.
    fn project(&self, p: &Point3<f32>) -> ([f32; 2], f32) {
        let fallback = ([f32::NAN; 2], self.calibration.radius_m() as f32);
        let Some((u, v)) = self.calibration.direction_to_pixel(&p.coords.cast::<f64>()) else {
            return fallback;
        };
        let (w, h) = (self.calibration.width() as f64, self.calibration.height() as f64);
        let (ur, vr) = (u.round(), v.round());
        if !(ur >= 0.0 && vr >= 0.0 && ur < w && vr < h) {
            return ([u as f32, v as f32], fallback.1);
        }
        let r0 = self.reference.get(ur as u32, vr as u32);
        ([u as f32, v as f32], if r0.is_finite() { r0 } else { fallback.1 })
    }

    /// DBSCAN, cluster ranking and description.
    fn finish(
        &self,
        input: SampledPoints,
        deformed_count: usize,
        field: impl FnOnce(f32) -> DeformationField,
        deformed: impl FnOnce() -> DeformedPoints,
    ) -> Result<Perception, PerceptionError> {
        let clustering = dbscan(&input.points, &self.config.dbscan)?;
        let mut members = clustering.members();
        // Both options beyond the paper read the deformed noise; the paper's pipeline skips it.
        let noise_joins = self.config.join_pieces.is_some_and(|rule| rule.noise_pieces);
        let deformed_noise: Vec<u32> = if noise_joins || self.config.measure_full_region {
            let threshold = self.threshold();
            (0..input.points.len() as u32)
                .filter(|&i| clustering.labels[i as usize].is_none() && input.deformation[i as usize] > threshold)
                .collect()
        } else {
            Vec::new()
        };
        if let Some(rule) = &self.config.join_pieces {
            let cluster_count = members.len();
            if rule.noise_pieces && cluster_count >= 1 {
                members.extend(self.noise_pieces(&deformed_noise, &input)?);
            }
            if members.len() >= 2 {
                members = self.join_pieces(members, cluster_count, &input, field, rule);
            }
        }
        // Largest first; a stable sort keeps DBSCAN's order among equal sizes.
        let mut ranked: Vec<usize> = (0..members.len()).collect();
        ranked.sort_by_key(|&k| std::cmp::Reverse(members[k].len()));
        ranked.truncate(self.config.max_clusters);
        let cluster_input =
            ClusterInput { points_m: &input.points, pixels: &input.pixels, deformation_m: &input.deformation };
        let mut labels = vec![0u8; input.points.len()];
        let mut clusters: Vec<Cluster> = ranked
            .iter()
            .enumerate()
            .map(|(rank, &k)| {
                let label = (rank + 1) as u8;
                for &i in &members[k] {
                    labels[i as usize] = label;
                }
                Cluster::describe(label, std::mem::take(&mut members[k]), &cluster_input, self.config.contact_fraction)
            })
            .collect();
        if self.config.measure_full_region && !clusters.is_empty() {
            // What the cap left out holds its own pixels, so that no kept cluster grows into them.
            let beyond_cap: Vec<u32> = members.concat();
            let known = KnownPoints { labels: &labels, deformed_noise: &deformed_noise, beyond_cap: &beyond_cap };
            self.measure_regions(&mut clusters, &input, known, deformed())?;
        }
        Ok(Perception {
            points_m: input.points,
            source_index: input.source,
            pixels: input.pixels,
            deformation_m: input.deformation,
            is_core: clustering.is_core,
            labels,
            clusters,
            dbscan_cluster_count: clustering.cluster_count,
            deformed_count,
        })
    }

    /// Measures each cluster anew over its whole contact region ([`crate::region`]), grown from
    /// its sampled points that are deformed and the deformed DBSCAN noise they reach, against the
    /// growth of the clusters beyond the cap.
    fn measure_regions(
        &self,
        clusters: &mut [Cluster],
        input: &SampledPoints,
        known: KnownPoints<'_>,
        deformed: DeformedPoints,
    ) -> Result<(), PerceptionError> {
        let threshold = self.threshold();
        let mut adoptable = vec![false; input.points.len()];
        known.deformed_noise.iter().for_each(|&i| adoptable[i as usize] = true);
        let adopted = region::adopt_noise(&input.points, known.labels, &adoptable, self.config.dbscan.eps_m)?;
        let grid = self.pixel_grid();
        let beyond_cap = clusters.len() as u16 + 1;
        let labelled = (0..adopted.len()).filter(|&i| adopted[i] > 0).map(|i| (i, u16::from(adopted[i])));
        let seeds: Vec<(u32, u16)> = labelled
            .chain(known.beyond_cap.iter().map(|&i| (i as usize, beyond_cap)))
            .filter(|&(i, _)| input.deformation[i] > threshold)
            .filter_map(|(i, label)| Some((grid.cell_at(input.pixels[i])?, label)))
            .collect();
        let regions = region::grow(grid, &deformed.cells, seeds, clusters.len());
        let whole = ClusterInput {
            points_m: &deformed.points_m,
            pixels: &deformed.pixels,
            deformation_m: &deformed.deformation_m,
        };
        for (cluster, indices) in clusters.iter_mut().zip(&regions) {
            cluster.measure_region(indices, &whole);
        }
        Ok(())
    }

    /// The deformed points DBSCAN left as noise (`deformed_noise`), in pieces of points chained
    /// within eps ([`PieceJoin::noise_pieces`]): DBSCAN with one sample, which links exactly those.
    fn noise_pieces(&self, deformed_noise: &[u32], input: &SampledPoints) -> Result<Vec<Vec<u32>>, DbscanError> {
        let points: Vec<Point3<f32>> = deformed_noise.iter().map(|&i| input.points[i as usize]).collect();
        let chained = dbscan(&points, &DbscanParams { min_samples: 1, ..self.config.dbscan })?;
        let pieces = chained.members();
        Ok(pieces.into_iter().map(|piece| piece.iter().map(|&j| deformed_noise[j as usize]).collect()).collect())
    }

    /// Joins the clusters that are pieces of one contact ([`crate::saddle`]); a joined cluster
    /// keeps the place of its lowest-numbered piece and lists its points in ascending order.
    /// `members` holds the `cluster_count` clusters first and then any noise pieces, which join
    /// like clusters but are dropped unless they join one. `field(floor)` builds the
    /// deformation field above `floor`; it is not built when no two pieces lie near enough to
    /// join.
    fn join_pieces(
        &self,
        mut members: Vec<Vec<u32>>,
        cluster_count: usize,
        input: &SampledPoints,
        field: impl FnOnce(f32) -> DeformationField,
        rule: &PieceJoin,
    ) -> Vec<Vec<u32>> {
        let depths: Vec<f32> = members.iter().map(|points| deformation_depth_m(points, &input.deformation)).collect();
        let points: Vec<Vec<Point3<f32>>> =
            members.iter().map(|m| m.iter().map(|&i| input.points[i as usize]).collect()).collect();
        let radii: Vec<f32> = points
            .iter()
            .map(|p| pca3(p.iter().map(|q| q.cast::<f64>())).map_or(0.0, |pca| pca.equivalent_radius_m() as f32))
            .collect();
        let n = members.len();
        let mut gaps = vec![f32::NAN; n * n];
        let mut gap = |a: usize, b: usize| {
            let at = &mut gaps[a.min(b) * n + a.max(b)];
            if at.is_nan() {
                *at = saddle::nearest_distance_m(&points[a], &points[b]);
            }
            *at
        };
        let Some(floor) = saddle::join_floor(&depths, &radii, rule, &mut gap) else {
            members.truncate(cluster_count);
            return members;
        };
        let field = field(floor);
        let seeds: Vec<(u32, usize)> = members
            .iter()
            .enumerate()
            .flat_map(|(k, points)| points.iter().map(move |&i| (i, k)))
            .filter_map(|(i, k)| self.pixel_index(input.pixels[i as usize]).map(|pixel| (pixel, k)))
            .collect();
        let saddles = saddle::saddles(&field, &seeds, n);
        if saddles.iter().all(|&s| s == 0.0) {
            // No two clusters meet above the floor: nothing to join.
            members.truncate(cluster_count);
            return members;
        }
        let group = saddle::groups(&saddles, &depths, &radii, rule, gap);
        let mut joined: Vec<Vec<u32>> = vec![Vec::new(); members.len()];
        for (k, points) in members.into_iter().enumerate() {
            joined[group[k]].extend(points);
        }
        // A group is numbered by its lowest piece, so one past the clusters holds noise alone.
        joined.truncate(cluster_count);
        joined.retain(|points| !points.is_empty());
        joined.iter_mut().for_each(|points| points.sort_unstable());
        joined
    }
}

/// What clustering made of each sampled point, for [`Perceiver::measure_regions`].
struct KnownPoints<'a> {
    /// The kept cluster's label, 0 for none.
    labels: &'a [u8],
    /// The points DBSCAN left as noise that are deformed beyond the threshold, ascending.
    deformed_noise: &'a [u32],
    /// The points of the clusters beyond `max_clusters`.
    beyond_cap: &'a [u32],
}

/// The sampled points and their per-point data, before DBSCAN.
struct SampledPoints {
    points: Vec<Point3<f32>>,
    source: Vec<u32>,
    pixels: Vec<[f32; 2]>,
    deformation: Vec<f32>,
}

/// The deformed points (a list) and the undeformed ones (a bitmask per 64 points, with counts),
/// from one pass over r and r₀.
struct Candidates {
    deformed: Vec<u32>,
    undeformed_masks: Vec<u64>,
    /// Undeformed points before each mask word.
    undeformed_before: Vec<u32>,
    undeformed_count: usize,
    /// Number of points classified.
    len: usize,
}

impl Candidates {
    /// Classifies every point: deformed when r₀ − r > threshold, undeformed when ≤, neither when
    /// either is NaN. `Err(index)` for a negative r, an infinite one where r₀ is known (the check
    /// rides on δ: δ < −1 m is no gel), or one deeper than `limits.deepest`.
    fn scan(r: &[f32], r0: &[f32], limits: DeformationLimits) -> Result<Self, usize> {
        Self::scan_words(r, |w, rs| classify_word(rs, &r0[w * 64..(w * 64 + 64).min(r0.len())], limits))
    }

    /// [`Self::scan`] against a reference that is `r0` at the pixels whose bit is set in `known`
    /// and has no reading elsewhere: the same classification from a pass over `r` alone.
    fn scan_uniform(r: &[f32], r0: f32, known: &[u64], limits: DeformationLimits) -> Result<Self, usize> {
        Self::scan_words(r, |w, rs| {
            let [deformed, undeformed, bad] = classify_word_uniform(rs, r0, limits);
            [deformed & known[w], undeformed & known[w], bad & known[w]]
        })
    }

    /// Collects the per-word masks `[deformed, undeformed, bad]` of `classify(word, values)`.
    fn scan_words(r: &[f32], mut classify: impl FnMut(usize, &[f32]) -> [u64; 3]) -> Result<Self, usize> {
        let words = r.len().div_ceil(64);
        let mut deformed = Vec::new();
        let mut undeformed_masks = Vec::with_capacity(words);
        let mut undeformed_before = Vec::with_capacity(words);
        let mut undeformed_count = 0usize;
        for (w, rs) in r.chunks(64).enumerate() {
            let [mut def, und, bad] = classify(w, rs);
            if bad != 0 {
                return Err(w * 64 + bad.trailing_zeros() as usize);
            }
            while def != 0 {
                let j = def.trailing_zeros();
                if rs[j as usize] < 0.0 {
                    return Err(w * 64 + j as usize);
                }
                deformed.push((w * 64) as u32 + j);
                def &= def - 1;
            }
            undeformed_masks.push(und);
            undeformed_before.push(undeformed_count as u32);
            undeformed_count += und.count_ones() as usize;
        }
        Ok(Self { deformed, undeformed_masks, undeformed_before, undeformed_count, len: r.len() })
    }

    /// The sampled point indices, ascending (see the module docs for the distribution).
    fn sample(&self, config: &PerceptionConfig) -> Vec<u32> {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let (d, u) = (self.deformed.len() as u64, self.undeformed_count as u64);
        let kept_undeformed = match config.undeformed_fraction {
            p if p <= 0.0 || u == 0 => 0,
            p if p >= 1.0 => u,
            p => Binomial::new(u, p).expect("p in (0, 1)").sample(&mut rng),
        };
        let total = d + kept_undeformed;
        let max = config.max_points as u64;
        let (take_d, take_u) = if total <= max {
            (d, kept_undeformed)
        } else {
            let from_d = Hypergeometric::new(total, d, max).expect("max < total").sample(&mut rng);
            (from_d, max - from_d)
        };
        let deformed: Vec<u32> = if take_d == d {
            self.deformed.clone()
        } else {
            distinct_sorted(&mut rng, d as usize, take_d as usize)
                .into_iter()
                .map(|i| self.deformed[i as usize])
                .collect()
        };
        merge_sorted(&deformed, &self.sample_undeformed(&mut rng, take_u as usize))
    }

    /// `amount` distinct undeformed points, uniformly, ascending. While undeformed points are
    /// common and `amount` is small, uniform draws over all point indices, rejecting the deformed,
    /// invalid and repeated ones, give that directly; otherwise uniform ranks are mapped to points.
    fn sample_undeformed(&self, rng: &mut ChaCha8Rng, amount: usize) -> Vec<u32> {
        let u = self.undeformed_count;
        if amount * 4 > u || u * 8 < self.len {
            let ranks = distinct_sorted(rng, u, amount);
            return self.undeformed_at_ranks(&ranks);
        }
        distinct_by_rejection(rng, self.len, amount, |word| self.undeformed_masks[word])
    }

    /// The point indices of the undeformed points with the given ascending ranks.
    fn undeformed_at_ranks(&self, ranks: &[u32]) -> Vec<u32> {
        let mut out = Vec::with_capacity(ranks.len());
        let mut w = 0usize;
        for &rank in ranks {
            while w + 1 < self.undeformed_before.len() && self.undeformed_before[w + 1] <= rank {
                w += 1;
            }
            let mut mask = self.undeformed_masks[w];
            for _ in 0..rank - self.undeformed_before[w] {
                mask &= mask - 1;
            }
            out.push((w * 64) as u32 + mask.trailing_zeros());
        }
        out
    }
}

/// `amount` distinct uniform integers below `length`, ascending: rejection of repeats in a bit
/// set, exact and cheap while `amount` is well below `length`; a partial shuffle otherwise.
fn distinct_sorted(rng: &mut ChaCha8Rng, length: usize, amount: usize) -> Vec<u32> {
    if amount * 4 > length {
        let mut picked: Vec<u32> =
            rand::seq::index::sample(rng, length, amount).into_iter().map(|i| i as u32).collect();
        picked.sort_unstable();
        return picked;
    }
    distinct_by_rejection(rng, length, amount, |_| !0)
}

/// `amount` distinct uniform draws below `length` whose bit is set in `eligible(word)` (64
/// indices a word), ascending: draws are rejected when ineligible or repeated. The acceptance is
/// branch-free, since whether a draw is fresh is a coin toss the predictor cannot learn.
fn distinct_by_rejection(
    rng: &mut ChaCha8Rng,
    length: usize,
    amount: usize,
    eligible: impl Fn(usize) -> u64,
) -> Vec<u32> {
    use rand::Rng;
    let mut taken = vec![0u64; length.div_ceil(64)];
    let mut picked = vec![0u32; amount + 1];
    let mut count = 0;
    while count < amount {
        let i = rng.random_range(0..length);
        let (word, bit) = (i / 64, 1u64 << (i % 64));
        let fresh = eligible(word) & !taken[word] & bit != 0;
        // An ineligible draw is marked taken too: harmless, it is rejected either way.
        taken[word] |= bit;
        picked[count] = i as u32;
        count += usize::from(fresh);
    }
    picked.truncate(amount);
    // Radix sort: a comparison sort of scattered picks mispredicts at almost every step.
    radsort::sort(&mut picked);
    picked
}

fn merge_sorted(a: &[u32], b: &[u32]) -> Vec<u32> {
    let mut out = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i] < b[j] {
            out.push(a[i]);
            i += 1;
        } else {
            out.push(b[j]);
            j += 1;
        }
    }
    out.extend_from_slice(&a[i..]);
    out.extend_from_slice(&b[j..]);
    out
}

/// The deformations δ a scan tells apart: deformed beyond `threshold`, impossible beyond
/// `deepest`, metres.
#[derive(Debug, Clone, Copy)]
struct DeformationLimits {
    threshold: f32,
    deepest: f32,
}

/// Bit masks of the deformed (δ > threshold), undeformed (δ ≤ threshold) and impossible
/// (δ < −1 m: an infinite r; δ > deepest) points among up to 64; a NaN in r or r₀ is in none of
/// them.
fn classify_word(r: &[f32], r0: &[f32], limits: DeformationLimits) -> [u64; 3] {
    if let (Ok(r), Ok(r0)) = (<&[f32; 64]>::try_from(r), <&[f32; 64]>::try_from(r0)) {
        return classify_full_word(r, &wide::bytemuck::cast(*r0), limits);
    }
    let mut padded = ([f32::NAN; 64], [f32::NAN; 64]);
    padded.0[..r.len()].copy_from_slice(r);
    padded.1[..r0.len()].copy_from_slice(r0);
    classify_full_word(&padded.0, &wide::bytemuck::cast(padded.1), limits)
}

/// [`classify_word`] against the same reference radius `r0` for every point.
fn classify_word_uniform(r: &[f32], r0: f32, limits: DeformationLimits) -> [u64; 3] {
    let r0 = [f32x8::splat(r0); 8];
    if let Ok(r) = <&[f32; 64]>::try_from(r) {
        return classify_full_word(r, &r0, limits);
    }
    let mut padded = [f32::NAN; 64];
    padded[..r.len()].copy_from_slice(r);
    classify_full_word(&padded, &r0, limits)
}

/// Eight lanes at a time: δ = r₀ − r in f32 and ordered comparisons (false for NaN), exactly
/// the scalar `δ > t`, `δ ≤ t` and `δ < −1 || δ > deepest`. Each comparison's lane masks (all
/// ones or zero) are narrowed, 16 lanes to 16 bytes, to one 16-bit movemask.
#[inline(always)]
fn classify_full_word(r: &[f32; 64], r0: &[f32x8; 8], limits: DeformationLimits) -> [u64; 3] {
    let r: [f32x8; 8] = wide::bytemuck::cast(*r);
    let (threshold, minus_one_m) = (f32x8::splat(limits.threshold), f32x8::splat(-1.0));
    let deepest = f32x8::splat(limits.deepest);
    let impossible = |d: f32x8| d.simd_lt(minus_one_m) | d.simd_gt(deepest);
    let mut masks = [0u64; 3];
    for k in 0..4 {
        let (a, b) = (r0[2 * k] - r[2 * k], r0[2 * k + 1] - r[2 * k + 1]);
        let shift = 16 * k;
        masks[0] |= u64::from(bits_of(a.simd_gt(threshold), b.simd_gt(threshold))) << shift;
        masks[1] |= u64::from(bits_of(a.simd_le(threshold), b.simd_le(threshold))) << shift;
        masks[2] |= u64::from(bits_of(impossible(a), impossible(b))) << shift;
    }
    masks
}

/// The sign bits of two eight-lane masks, as 16 bits.
#[inline(always)]
fn bits_of(low: f32x8, high: f32x8) -> u32 {
    use wide::bytemuck::cast;
    let halves = [i16x8::from_i32x8_saturate(cast(low)), i16x8::from_i32x8_saturate(cast(high))];
    cast::<i8x16, u8x16>(i8x16::from_i16x16_saturate(cast(halves))).to_bitmask()
}

/// The radius of a reference that has one value wherever it has a reading (is not NaN), and the
/// mask of the pixels with a reading (bit j of word w for pixel 64·w + j); `None` for any other
/// reference.
fn uniform(reference: &RadialDepth) -> Option<(f32, Vec<u64>)> {
    let r0 = reference.r_m();
    let value = *r0.iter().find(|r| !r.is_nan())?;
    if r0.iter().any(|r| !r.is_nan() && r.to_bits() != value.to_bits()) {
        return None;
    }
    let known = r0
        .chunks(64)
        .map(|word| word.iter().enumerate().fold(0u64, |m, (j, r)| m | (u64::from(!r.is_nan()) << j)))
        .collect();
    Some((value, known))
}

/// A unit vector's angle to another, ignoring sign (for axes), radians.
pub fn axis_angle_rad(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b).abs() / (a.norm() * b.norm())).clamp(0.0, 1.0).acos()
}

#[cfg(test)]
mod tests;
