//! The DenseTact 2.0 sensor model: calibration, pixel ↔ direction, radial depth ↔ point cloud,
//! deformation, and the image files the sensor and pinch exchange.
//!
//! DenseTact 2.0 (Do et al., "DenseTact 2.0", ICRA 2023; paper §III-B) is a camera looking out
//! through a hemisphere of silicone gel. Its depth output is *radial*: per pixel, the distance `r`
//! from the hemisphere centre to the gel surface along that pixel's viewing direction. The model
//! here follows DESIGN.md, "DenseTact 2.0 sensor model":
//!
//! - Fingertip frame `T`: origin at the hemisphere centre, +z along the hemisphere axis out of the
//!   gel. Pixel (u, v) has its origin top-left and the integer pixel (u, v) is centred on (u, v).
//! - Pixel → direction: ρ = |(u, v) − (cx, cy)|, azimuth φ = atan2(v − cy, u − cx), polar angle
//!   θ = g(ρ), direction = (sin θ cos φ, sin θ sin φ, cos θ), so x runs along +u and y along +v.
//!   g is equidistant by default (θ = 90° at the image-circle edge) and may be a polynomial or a
//!   table read from the calibration file ([`PolarMap`]).
//! - Reference: the undeformed gel is the sphere r₀ = R; deformation δ = r₀ − r (the paper keeps
//!   points with δ > 3 mm).
//! - Encodings: pinch's own files hold r as 16-bit PNG in micrometres; the published sensor code
//!   writes r as 8 bits over [12.23, 16.88] mm, the range being part of the calibration.
//!
//! A calibration file (TOML or JSON, `assets/densetact.toml` is the default and documents every
//! key) is loaded with [`Calibration::from_path`]; its lengths are in millimetres and angles in
//! degrees as the key names say, while the [`Calibration`] type speaks metres and radians.

// Negated comparisons (`!(x > 0.0)`) are how this file rejects NaN together with bad values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod io;

pub use io::{
    read_depth_densetact_png, read_depth_png_um, read_gray8_png, read_rgb_png, write_atomic, write_depth_densetact_png,
    write_depth_png_um, write_gray8_png, write_rgb_png,
};

use nalgebra::{Point3, Vector3};
use pinch_core::{PointCloud, RadialDepth};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The default calibration shipped with pinch (`assets/densetact.toml`).
pub const DENSETACT_DEFAULT_TOML: &str = include_str!("../../../assets/densetact.toml");

/// Why a sensor-model operation failed.
#[derive(Debug, Error)]
pub enum SensorError {
    /// A file could not be read.
    #[error("{}: cannot read: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    /// A file could not be written.
    #[error("{}: cannot write: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    /// A calibration is not valid TOML/JSON or misses a key.
    #[error("{origin}: not a valid sensor calibration: {detail}")]
    Parse { origin: String, detail: String },
    /// A calibration field has a value that is out of range or contradicts another field.
    #[error("{origin}: {problem}")]
    Field { origin: String, problem: FieldProblem },
    /// A PNG file could not be decoded, or holds the wrong kind of image.
    #[error("{}: {detail}", path.display())]
    Png { path: PathBuf, detail: String },
    /// Two images (or an image and a calibration) disagree in size.
    #[error("{what}: image is {actual_width}×{actual_height}, expected {expected_width}×{expected_height}")]
    Size { what: String, expected_width: u32, expected_height: u32, actual_width: u32, actual_height: u32 },
    /// A value cannot be represented in the requested encoding.
    #[error("{what}: radius {value_m} m at pixel ({u}, {v}) cannot be stored: {expected}")]
    OutOfRange { what: String, value_m: f32, u: u32, v: u32, expected: &'static str },
}

/// One invalid calibration field: which key, and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldProblem {
    /// The key as written in the file, e.g. `image.circle_radius_px`.
    pub field: &'static str,
    /// What is wrong and what was expected.
    pub problem: String,
}

impl fmt::Display for FieldProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "field `{}`: {}", self.field, self.problem)
    }
}

fn problem(field: &'static str, problem: impl Into<String>) -> FieldProblem {
    FieldProblem { field, problem: problem.into() }
}

/// The pixel-radius → polar-angle map g of a calibration, SI (radians, pixels).
#[derive(Debug, Clone, PartialEq)]
pub enum PolarMap {
    /// θ = edge_polar_rad · ρ / ρ_edge, ρ_edge the image-circle radius.
    Equidistant { edge_polar_rad: f64 },
    /// θ = Σₖ cₖ (ρ / ρ_edge)ᵏ, radians; c₀ = 0 and g increasing over the image circle.
    Polynomial { coefficients_rad: Vec<f64> },
    /// Linear interpolation of (ρ, θ) samples, both increasing from (0, 0), the last ρ at or
    /// beyond the image-circle edge.
    Table { rho_px: Vec<f64>, polar_rad: Vec<f64> },
}

impl PolarMap {
    /// θ = g(ρ) for `rho_px` in [0, edge_px].
    fn polar_rad(&self, rho_px: f64, edge_px: f64) -> f64 {
        match self {
            PolarMap::Equidistant { edge_polar_rad } => edge_polar_rad * rho_px / edge_px,
            PolarMap::Polynomial { coefficients_rad } => {
                let t = rho_px / edge_px;
                coefficients_rad.iter().rev().fold(0.0, |acc, c| acc * t + c)
            }
            PolarMap::Table { rho_px: rho, polar_rad } => interpolate(rho, polar_rad, rho_px),
        }
    }

    /// ρ = g⁻¹(θ), or `None` beyond the image-circle edge.
    fn rho_px(&self, polar_rad: f64, edge_px: f64) -> Option<f64> {
        let edge_polar = self.polar_rad(edge_px, edge_px);
        if !(0.0..=edge_polar * (1.0 + 1e-12)).contains(&polar_rad) {
            return None;
        }
        Some(match self {
            PolarMap::Equidistant { edge_polar_rad } => (polar_rad / edge_polar_rad * edge_px).min(edge_px),
            PolarMap::Table { rho_px, polar_rad: theta } => interpolate(theta, rho_px, polar_rad).min(edge_px),
            PolarMap::Polynomial { .. } => {
                let (mut lo, mut hi) = (0.0, edge_px);
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if self.polar_rad(mid, edge_px) < polar_rad {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            }
        })
    }
}

/// Piecewise-linear interpolation of increasing samples `xs` → `ys`, extrapolating the end
/// segments.
fn interpolate(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let i = xs.partition_point(|&xi| xi < x).clamp(1, xs.len() - 1);
    let (x0, x1, y0, y1) = (xs[i - 1], xs[i], ys[i - 1], ys[i]);
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// A DenseTact sensor's calibration: the image geometry, the map g, the gel and the 8-bit depth
/// encoding, in SI units. Loaded from and saved to the file format of `assets/densetact.toml`
/// ([`CalibrationFile`]), validated on every load.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "CalibrationFile", into = "CalibrationFile")]
pub struct Calibration {
    width: u32,
    height: u32,
    center_px: [f64; 2],
    circle_radius_px: f64,
    polar_map: PolarMap,
    radius_m: f64,
    max_indentation_m: f64,
    encoding_min_m: f64,
    encoding_max_m: f64,
}

/// The calibration file as written on disk (TOML or JSON): millimetres and degrees.
/// `assets/densetact.toml` documents every key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    pub image: ImageSection,
    pub projection: ProjectionSection,
    pub gel: GelSection,
    pub depth_encoding: DepthEncodingSection,
}

/// `[image]`: the image geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSection {
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Image centre (cx, cy), where the hemisphere axis meets the image, pixels.
    pub center_px: [f64; 2],
    /// Radius of the image circle, pixels; pixels farther from the centre have no reading.
    pub circle_radius_px: f64,
}

/// `[projection]`: the map g from pixel radius to polar angle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum ProjectionSection {
    /// θ = edge_polar_deg · ρ / circle_radius_px.
    Equidistant {
        /// Polar angle at the image-circle edge, degrees.
        edge_polar_deg: f64,
    },
    /// θ = Σₖ coefficients_rad\[k\] · (ρ / circle_radius_px)ᵏ, radians.
    Polynomial {
        /// Polynomial coefficients, radians, lowest order first; the first must be 0.
        coefficients_rad: Vec<f64>,
    },
    /// Linear interpolation of samples.
    Table {
        /// Pixel radii, increasing from 0; the last reaches circle_radius_px.
        rho_px: Vec<f64>,
        /// Polar angles at those radii, degrees, increasing from 0.
        polar_deg: Vec<f64>,
    },
}

/// `[gel]`: the fingertip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GelSection {
    /// Radius of the undeformed gel hemisphere, mm.
    pub radius_mm: f64,
    /// Largest radial indentation the gel takes along a pixel ray, mm; less than radius_mm.
    pub max_indentation_mm: f64,
}

/// `[depth_encoding]`: the real sensor's 8-bit radial depth range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DepthEncodingSection {
    /// Radius encoded as 0, mm.
    pub min_mm: f64,
    /// Radius encoded as 255, mm.
    pub max_mm: f64,
}

const MM: f64 = 1e-3;
/// The largest image side a calibration may give. A tactile camera's frame is far smaller (the
/// DenseTact's is 640 px); the cap keeps a mistyped size from allocating a per-pixel direction
/// map of gigabytes before any frame is read.
pub const MAX_IMAGE_SIDE_PX: u32 = 4096;

impl TryFrom<CalibrationFile> for Calibration {
    type Error = FieldProblem;

    fn try_from(file: CalibrationFile) -> Result<Self, FieldProblem> {
        let image = &file.image;
        let sides = [("image.width_px", image.width_px), ("image.height_px", image.height_px)];
        if let Some((field, _)) = sides.iter().find(|(_, side)| !(1..=MAX_IMAGE_SIDE_PX).contains(side)) {
            return Err(problem(
                field,
                format!(
                    "image is {}×{} px, expected both sides in 1..={MAX_IMAGE_SIDE_PX} px",
                    image.width_px, image.height_px
                ),
            ));
        }
        let [cx, cy] = image.center_px;
        if !(cx.is_finite()
            && cy.is_finite()
            && (0.0..=image.width_px as f64 - 1.0).contains(&cx)
            && (0.0..=image.height_px as f64 - 1.0).contains(&cy))
        {
            return Err(problem(
                "image.center_px",
                format!("centre ({cx}, {cy}) lies outside the {}×{} image", image.width_px, image.height_px),
            ));
        }
        let edge_px = image.circle_radius_px;
        // The circle may run past the image's sides (a cropped view), but one wider than the
        // image's diagonal leaves the edge nowhere near a pixel: a diameter, or another unit.
        let diagonal_px = (image.width_px as f64).hypot(image.height_px as f64);
        if !(edge_px.is_finite() && edge_px > 1.0 && edge_px <= diagonal_px) {
            return Err(problem(
                "image.circle_radius_px",
                format!("{edge_px}, expected a radius > 1 px and at most the image's diagonal, {diagonal_px:.0} px"),
            ));
        }
        let polar_map = polar_map_from_file(&file.projection, edge_px)?;
        let gel = &file.gel;
        if !(gel.radius_mm.is_finite() && gel.radius_mm > 0.0) {
            return Err(problem("gel.radius_mm", format!("{}, expected a radius > 0 mm", gel.radius_mm)));
        }
        if !(gel.max_indentation_mm > 0.0 && gel.max_indentation_mm < gel.radius_mm) {
            return Err(problem(
                "gel.max_indentation_mm",
                format!("{} mm, expected between 0 and gel.radius_mm = {} mm", gel.max_indentation_mm, gel.radius_mm),
            ));
        }
        let enc = &file.depth_encoding;
        if !(enc.min_mm.is_finite() && enc.max_mm.is_finite() && enc.min_mm >= 0.0 && enc.min_mm < enc.max_mm) {
            return Err(problem(
                "depth_encoding.max_mm",
                format!("range [{}, {}] mm, expected 0 ≤ min_mm < max_mm", enc.min_mm, enc.max_mm),
            ));
        }
        if !(enc.min_mm..=enc.max_mm).contains(&gel.radius_mm) {
            return Err(problem(
                "depth_encoding.min_mm",
                format!(
                    "range [{}, {}] mm does not contain gel.radius_mm = {} mm: the undeformed gel could not be encoded",
                    enc.min_mm, enc.max_mm, gel.radius_mm
                ),
            ));
        }
        Ok(Calibration {
            width: image.width_px,
            height: image.height_px,
            center_px: image.center_px,
            circle_radius_px: edge_px,
            polar_map,
            radius_m: gel.radius_mm * MM,
            max_indentation_m: gel.max_indentation_mm * MM,
            encoding_min_m: enc.min_mm * MM,
            encoding_max_m: enc.max_mm * MM,
        })
    }
}

fn polar_map_from_file(projection: &ProjectionSection, edge_px: f64) -> Result<PolarMap, FieldProblem> {
    let max_polar = std::f64::consts::PI;
    let map = match projection {
        ProjectionSection::Equidistant { edge_polar_deg } => {
            if !(*edge_polar_deg > 0.0 && *edge_polar_deg <= 180.0) {
                return Err(problem("projection.edge_polar_deg", format!("{edge_polar_deg}°, expected in (0°, 180°]")));
            }
            PolarMap::Equidistant { edge_polar_rad: edge_polar_deg.to_radians() }
        }
        ProjectionSection::Polynomial { coefficients_rad } => {
            if coefficients_rad.len() < 2 || coefficients_rad.iter().any(|c| !c.is_finite()) {
                return Err(problem("projection.coefficients_rad", "expected at least two finite coefficients"));
            }
            if coefficients_rad[0].abs() > 1e-9 {
                return Err(problem(
                    "projection.coefficients_rad",
                    format!(
                        "first coefficient is {}, expected 0: the image centre looks along the axis",
                        coefficients_rad[0]
                    ),
                ));
            }
            PolarMap::Polynomial { coefficients_rad: coefficients_rad.clone() }
        }
        ProjectionSection::Table { rho_px, polar_deg } => {
            if rho_px.len() != polar_deg.len() || rho_px.len() < 2 {
                return Err(problem(
                    "projection.polar_deg",
                    format!(
                        "{} polar angles for {} radii, expected the same number, at least 2",
                        polar_deg.len(),
                        rho_px.len()
                    ),
                ));
            }
            if rho_px[0] != 0.0 || polar_deg[0] != 0.0 {
                return Err(problem("projection.rho_px", "the table must start at rho_px = 0, polar_deg = 0"));
            }
            if rho_px.windows(2).any(|w| !(w[1] > w[0])) {
                return Err(problem("projection.rho_px", "radii must increase strictly"));
            }
            if *rho_px.last().unwrap() < edge_px {
                return Err(problem(
                    "projection.rho_px",
                    format!("table ends at {} px, before image.circle_radius_px = {edge_px}", rho_px.last().unwrap()),
                ));
            }
            PolarMap::Table { rho_px: rho_px.clone(), polar_rad: polar_deg.iter().map(|d| d.to_radians()).collect() }
        }
    };
    let field = match projection {
        ProjectionSection::Equidistant { .. } => "projection.edge_polar_deg",
        ProjectionSection::Polynomial { .. } => "projection.coefficients_rad",
        ProjectionSection::Table { .. } => "projection.polar_deg",
    };
    let samples = 1024;
    let mut previous = 0.0;
    for i in 1..=samples {
        let theta = map.polar_rad(edge_px * i as f64 / samples as f64, edge_px);
        if !(theta > previous) || theta > max_polar + 1e-9 {
            return Err(problem(
                field,
                format!(
                    "g must increase from 0 to at most 180° over the image circle; it gives {:.3}° at ρ = {:.1} px",
                    theta.to_degrees(),
                    edge_px * i as f64 / samples as f64
                ),
            ));
        }
        previous = theta;
    }
    Ok(map)
}

impl From<Calibration> for CalibrationFile {
    fn from(c: Calibration) -> Self {
        let projection = match c.polar_map {
            PolarMap::Equidistant { edge_polar_rad } => {
                ProjectionSection::Equidistant { edge_polar_deg: edge_polar_rad.to_degrees() }
            }
            PolarMap::Polynomial { coefficients_rad } => ProjectionSection::Polynomial { coefficients_rad },
            PolarMap::Table { rho_px, polar_rad } => {
                ProjectionSection::Table { rho_px, polar_deg: polar_rad.iter().map(|r| r.to_degrees()).collect() }
            }
        };
        CalibrationFile {
            image: ImageSection {
                width_px: c.width,
                height_px: c.height,
                center_px: c.center_px,
                circle_radius_px: c.circle_radius_px,
            },
            projection,
            gel: GelSection { radius_mm: c.radius_m / MM, max_indentation_mm: c.max_indentation_m / MM },
            depth_encoding: DepthEncodingSection { min_mm: c.encoding_min_m / MM, max_mm: c.encoding_max_m / MM },
        }
    }
}

impl Calibration {
    /// The default DenseTact 2.0 calibration (`assets/densetact.toml`, embedded at build time).
    pub fn densetact_default() -> Self {
        Self::from_toml_str(DENSETACT_DEFAULT_TOML, "assets/densetact.toml")
            .expect("assets/densetact.toml is valid: the unit tests check it")
    }

    /// Parse a TOML calibration; `origin` names it in errors (a path, or `<stdin>`).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SensorError> {
        let file: CalibrationFile = toml::from_str(text)
            .map_err(|e| SensorError::Parse { origin: origin.to_string(), detail: e.to_string() })?;
        Self::from_file(file, origin)
    }

    /// Parse a JSON calibration; `origin` names it in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Self, SensorError> {
        let file: CalibrationFile = serde_json::from_str(text)
            .map_err(|e| SensorError::Parse { origin: origin.to_string(), detail: e.to_string() })?;
        Self::from_file(file, origin)
    }

    /// Validate a parsed calibration file.
    pub fn from_file(file: CalibrationFile, origin: &str) -> Result<Self, SensorError> {
        Self::try_from(file).map_err(|problem| SensorError::Field { origin: origin.to_string(), problem })
    }

    /// Load a calibration file: JSON if its name ends in `.json`, TOML otherwise. Errors name the
    /// file and, for a bad value, the field.
    pub fn from_path(path: &Path) -> Result<Self, SensorError> {
        let text =
            std::fs::read_to_string(path).map_err(|source| SensorError::Read { path: path.to_path_buf(), source })?;
        let origin = path.display().to_string();
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) {
            Self::from_json_str(&text, &origin)
        } else {
            Self::from_toml_str(&text, &origin)
        }
    }

    /// The calibration in the file format (mm, degrees).
    pub fn to_file(&self) -> CalibrationFile {
        self.clone().into()
    }

    /// The calibration as TOML text, loadable by [`Calibration::from_toml_str`].
    pub fn to_toml_string(&self) -> String {
        toml::to_string(&self.to_file()).expect("a calibration always serialises")
    }

    /// Image width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Image centre (cx, cy), pixels.
    pub fn center_px(&self) -> [f64; 2] {
        self.center_px
    }

    /// Image-circle radius, pixels.
    pub fn circle_radius_px(&self) -> f64 {
        self.circle_radius_px
    }

    /// The map g.
    pub fn polar_map(&self) -> &PolarMap {
        &self.polar_map
    }

    /// Polar angle seen at the image-circle edge, radians.
    pub fn edge_polar_rad(&self) -> f64 {
        self.polar_map.polar_rad(self.circle_radius_px, self.circle_radius_px)
    }

    /// Radius of the undeformed gel hemisphere, metres (15.5 mm by default).
    pub fn radius_m(&self) -> f64 {
        self.radius_m
    }

    /// Largest radial indentation of the gel along a pixel ray, metres (12 mm by default).
    pub fn max_indentation_m(&self) -> f64 {
        self.max_indentation_m
    }

    /// The 8-bit depth encoding's range [r at 0, r at 255], metres.
    pub fn encoding_range_m(&self) -> (f64, f64) {
        (self.encoding_min_m, self.encoding_max_m)
    }

    /// Number of pixels, `width · height`.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// Polar angle θ = g(ρ) of pixel (u, v), or `None` outside the image circle.
    pub fn pixel_polar_rad(&self, u: f64, v: f64) -> Option<f64> {
        let rho = (u - self.center_px[0]).hypot(v - self.center_px[1]);
        (rho <= self.circle_radius_px).then(|| self.polar_map.polar_rad(rho, self.circle_radius_px))
    }

    /// The unit viewing direction of pixel (u, v) in the fingertip frame, or `None` outside the
    /// image circle.
    pub fn pixel_to_direction(&self, u: f64, v: f64) -> Option<Vector3<f64>> {
        let (du, dv) = (u - self.center_px[0], v - self.center_px[1]);
        let theta = self.pixel_polar_rad(u, v)?;
        let phi = dv.atan2(du);
        let (st, ct) = theta.sin_cos();
        Some(Vector3::new(st * phi.cos(), st * phi.sin(), ct))
    }

    /// The pixel (u, v) that looks along `direction` (any length > 0), or `None` if the direction
    /// lies beyond the image circle's polar angle.
    pub fn direction_to_pixel(&self, direction: &Vector3<f64>) -> Option<(f64, f64)> {
        let n = direction.norm();
        if !(n > 0.0 && n.is_finite()) {
            return None;
        }
        let d = direction / n;
        let theta = d.z.clamp(-1.0, 1.0).acos();
        let rho = self.polar_map.rho_px(theta, self.circle_radius_px)?;
        let phi = d.y.atan2(d.x);
        Some((self.center_px[0] + rho * phi.cos(), self.center_px[1] + rho * phi.sin()))
    }

    /// The unit direction of every pixel, computed once (f32; NaN outside the image circle).
    pub fn direction_map(&self) -> DirectionMap {
        let mut dirs = Vec::with_capacity(self.pixel_count());
        for v in 0..self.height {
            for u in 0..self.width {
                dirs.push(match self.pixel_to_direction(u as f64, v as f64) {
                    Some(d) => [d.x as f32, d.y as f32, d.z as f32],
                    None => [f32::NAN; 3],
                });
            }
        }
        DirectionMap { width: self.width, height: self.height, dirs }
    }

    /// The undeformed reference: r₀ = R inside the image circle, NaN outside.
    pub fn reference_depth(&self) -> RadialDepth {
        let r0 = self.radius_m as f32;
        let cx = self.center_px[0];
        let cy = self.center_px[1];
        let edge2 = self.circle_radius_px * self.circle_radius_px;
        let mut r = Vec::with_capacity(self.pixel_count());
        for v in 0..self.height {
            for u in 0..self.width {
                let rho2 = (u as f64 - cx).powi(2) + (v as f64 - cy).powi(2);
                r.push(if rho2 <= edge2 { r0 } else { f32::NAN });
            }
        }
        RadialDepth::new(self.width, self.height, r).expect("buffer built to size")
    }

    /// Check that `depth` has this calibration's size; `what` names the image in the error.
    pub fn check_size(&self, width: u32, height: u32, what: &str) -> Result<(), SensorError> {
        check_size(what, (self.width, self.height), (width, height))
    }
}

fn check_size(what: &str, expected: (u32, u32), actual: (u32, u32)) -> Result<(), SensorError> {
    if expected == actual {
        Ok(())
    } else {
        Err(SensorError::Size {
            what: what.to_string(),
            expected_width: expected.0,
            expected_height: expected.1,
            actual_width: actual.0,
            actual_height: actual.1,
        })
    }
}

/// Every pixel's unit viewing direction in the fingertip frame, row-major, NaN outside the image
/// circle: the precomputed form of [`Calibration::pixel_to_direction`].
#[derive(Debug, Clone, PartialEq)]
pub struct DirectionMap {
    width: u32,
    height: u32,
    dirs: Vec<[f32; 3]>,
}

impl DirectionMap {
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Directions row-major; pixel (u, v) at `v * width + u`.
    pub fn as_slice(&self) -> &[[f32; 3]] {
        &self.dirs
    }

    /// The direction of pixel index `i = v * width + u`, or `None` outside the image circle.
    pub fn at_index(&self, i: usize) -> Option<Vector3<f32>> {
        let d = self.dirs[i];
        d[0].is_finite().then(|| Vector3::new(d[0], d[1], d[2]))
    }

    /// The direction of pixel (u, v), or `None` outside the image circle.
    pub fn get(&self, u: u32, v: u32) -> Option<Vector3<f32>> {
        self.at_index(v as usize * self.width as usize + u as usize)
    }

    /// Number of pixels inside the image circle.
    pub fn inside_count(&self) -> usize {
        self.dirs.iter().filter(|d| d[0].is_finite()).count()
    }
}

/// The gel surface as a point cloud in the fingertip frame (metres), one point r·d per pixel with
/// a reading, and the row-major pixel index of each point.
pub fn depth_to_cloud(map: &DirectionMap, depth: &RadialDepth) -> Result<(PointCloud, Vec<u32>), SensorError> {
    check_size("radial depth", (map.width, map.height), (depth.width(), depth.height()))?;
    let mut points = Vec::new();
    let mut pixels = Vec::new();
    for (i, (d, &r)) in map.dirs.iter().zip(depth.r_m()).enumerate() {
        if r.is_finite() && d[0].is_finite() {
            points.push(Point3::new(r * d[0], r * d[1], r * d[2]));
            pixels.push(i as u32);
        }
    }
    Ok((PointCloud::new(points), pixels))
}

/// The deformation map δ = r₀ − r per pixel, metres (positive where the gel is pushed in; NaN
/// where either image has no reading).
pub fn deformation(depth: &RadialDepth, reference: &RadialDepth) -> Result<Vec<f32>, SensorError> {
    check_size("radial depth vs reference", (reference.width(), reference.height()), (depth.width(), depth.height()))?;
    Ok(reference.r_m().iter().zip(depth.r_m()).map(|(r0, r)| r0 - r).collect())
}

/// The deepest indentation of the gel in a frame, metres (0 where nothing presses it): how far
/// a press went in, as a dataset's `press_depths_m` records it.
pub fn deepest_deformation_m(depth: &RadialDepth, reference: &RadialDepth) -> Result<f64, SensorError> {
    let deepest = deformation(depth, reference)?.into_iter().filter(|d| d.is_finite()).fold(0.0f32, f32::max);
    Ok(f64::from(deepest))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_calibration_matches_design() {
        let c = Calibration::densetact_default();
        assert_eq!((c.width(), c.height()), (640, 640));
        assert_eq!(c.center_px(), [319.5, 319.5]);
        assert!((c.radius_m() - 0.0155).abs() < 1e-12);
        assert!((c.edge_polar_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let (lo, hi) = c.encoding_range_m();
        assert!((lo - 0.01223).abs() < 1e-12 && (hi - 0.01688).abs() < 1e-12);
    }

    #[test]
    fn frame_convention_x_along_u_y_along_v() {
        let c = Calibration::densetact_default();
        let centre = c.pixel_to_direction(319.5, 319.5).unwrap();
        assert!((centre - Vector3::z()).norm() < 1e-12);
        let right = c.pixel_to_direction(319.5 + 310.0, 319.5).unwrap();
        assert!((right - Vector3::x()).norm() < 1e-12, "{right}");
        let down = c.pixel_to_direction(319.5, 319.5 + 155.0).unwrap();
        let s = std::f64::consts::FRAC_PI_4.sin();
        assert!((down - Vector3::new(0.0, s, s)).norm() < 1e-12, "{down}");
        assert!(c.pixel_to_direction(0.0, 0.0).is_none());
    }

    #[test]
    fn pixel_direction_round_trip_all_models() {
        let edge = 310.0;
        let table: Vec<f64> = (0..=32).map(|i| edge * i as f64 / 32.0).collect();
        let polar: Vec<f64> = table.iter().map(|r| 95.0 * (r / edge) - 8.0 * (r / edge) * (1.0 - r / edge)).collect();
        let projections = [
            ProjectionSection::Equidistant { edge_polar_deg: 90.0 },
            ProjectionSection::Polynomial { coefficients_rad: vec![0.0, 1.3, 0.4, -0.1] },
            ProjectionSection::Table { rho_px: table, polar_deg: polar },
        ];
        for projection in projections {
            let mut file = Calibration::densetact_default().to_file();
            file.projection = projection.clone();
            let c = Calibration::from_file(file, "test").unwrap();
            for &(u, v) in &[(319.5, 319.5), (100.0, 400.0), (600.0, 80.0), (319.5, 10.0), (500.5, 319.5)] {
                let Some(d) = c.pixel_to_direction(u, v) else { continue };
                assert!((d.norm() - 1.0).abs() < 1e-12);
                let (u2, v2) = c.direction_to_pixel(&d).unwrap();
                assert!((u2 - u).abs() < 1e-6 && (v2 - v).abs() < 1e-6, "{projection:?}: ({u},{v}) → ({u2},{v2})");
            }
        }
    }

    #[test]
    fn direction_beyond_edge_has_no_pixel() {
        let c = Calibration::densetact_default();
        assert!(c.direction_to_pixel(&Vector3::new(1.0, 0.0, -0.1)).is_none());
        assert!(c.direction_to_pixel(&Vector3::zeros()).is_none());
    }

    type Edit = fn(&mut CalibrationFile);

    #[test]
    fn contradictory_fields_are_named() {
        let cases: [(Edit, &str); 7] = [
            (|f| f.image.width_px = 0, "image.width_px"),
            (|f| f.image.height_px = 4_000_000_000, "image.height_px"),
            (|f| f.depth_encoding.min_mm = 16.0, "depth_encoding.min_mm"),
            (|f| f.depth_encoding.max_mm = 10.0, "depth_encoding.max_mm"),
            (|f| f.image.center_px = [700.0, 10.0], "image.center_px"),
            (
                |f| f.projection = ProjectionSection::Polynomial { coefficients_rad: vec![0.0, 1.0, -2.0] },
                "projection.coefficients_rad",
            ),
            (|f| f.gel.max_indentation_mm = 16.0, "gel.max_indentation_mm"),
        ];
        for (edit, field) in cases {
            let mut file = Calibration::densetact_default().to_file();
            edit(&mut file);
            let err = Calibration::from_file(file, "my.toml").unwrap_err().to_string();
            assert!(err.contains("my.toml") && err.contains(field), "{err}");
        }
    }

    #[test]
    fn toml_and_json_round_trip() {
        let c = Calibration::densetact_default();
        assert_eq!(Calibration::from_toml_str(&c.to_toml_string(), "x").unwrap(), c);
        let json = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<Calibration>(&json).unwrap(), c);
        assert_eq!(Calibration::from_json_str(&json, "x.json").unwrap(), c);
    }

    #[test]
    fn missing_key_names_origin_and_key() {
        let text = DENSETACT_DEFAULT_TOML.replace("radius_mm = 15.5", "");
        let err = Calibration::from_toml_str(&text, "cal.toml").unwrap_err().to_string();
        assert!(err.contains("cal.toml") && err.contains("radius_mm"), "{err}");
    }

    #[test]
    fn reference_cloud_lies_on_sphere_and_deformation_is_zero() {
        let c = Calibration::densetact_default();
        let map = c.direction_map();
        let reference = c.reference_depth();
        let (cloud, pixels) = depth_to_cloud(&map, &reference).unwrap();
        assert_eq!(cloud.len(), map.inside_count());
        assert_eq!(pixels.len(), cloud.len());
        for p in cloud.points_m.iter().step_by(97) {
            assert!((p.coords.norm() - 0.0155).abs() < 1e-6);
            assert!(p.z >= -1e-6);
        }
        let delta = deformation(&reference, &reference).unwrap();
        assert!(delta.iter().filter(|d| d.is_finite()).all(|&d| d == 0.0));
        let small = RadialDepth::empty(4, 4);
        assert!(deformation(&small, &reference).is_err());
        assert!(depth_to_cloud(&map, &small).unwrap_err().to_string().contains("640×640"));
    }
}
