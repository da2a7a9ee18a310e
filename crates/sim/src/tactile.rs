//! The DenseTact tactile renderer: objects posed in a fingertip frame → radial depth image, RGB
//! image and ground-truth contact mask.
//!
//! Every tactile image pinch sees without hardware comes from here. For each pixel ray of the
//! calibration ([`pinch_tactile::sensor`]) the renderer sphere-traces the objects' signed
//! distance functions to find where the ray meets an object inside the undeformed hemisphere
//! (the geometric overlap), turns the overlaps into the deformed gel surface with the elastic
//! model of [`GelModel`] (Hertz-consistent contact, exterior skirt, bulge), shades the surface
//! normals under the sensor's LEDs ([`Lighting`]) and adds seeded noise. The contact mask gives
//! per pixel the object (index + 1) whose surface lies within [`MASK_TOLERANCE_M`] of the
//! deformed gel point, 0 for none.
//!
//! Only pixels in an object's footprint (the cone of rays through its bounding sphere) are
//! traced, in parallel over image rows with rayon; the rest of the frame is the precomputed
//! undeformed image plus noise.
//!
//! Two-sensor presses ([`render_press`]) put the objects between two facing fingertips: the press
//! frame P has its origin midway between the hemisphere centres and +z from the right fingertip
//! towards the left one; `T_R` sits at z = −s/2 and `T_L` at z = +s/2 turned by π about x, so
//! that both +z axes point out of their gel towards the other finger (DESIGN.md frames).

// Negated comparisons (`!(x > 0.0)`) are how this file rejects NaN together with bad values.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

mod gel;
mod shading;

pub use gel::{GelModel, hertz_exterior};
pub use shading::Lighting;

use crate::objects::sdf::FastHypot;
use crate::objects::{self, CatalogueObject, ObjectError};
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};
use pinch_core::{RadialDepth, RgbImage};
use pinch_tactile::sensor::Calibration;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;
use std::ops::Range;
use std::sync::{Arc, Mutex};
use thiserror::Error;

/// A pixel is in the contact mask when its deformed gel point lies within this distance of an
/// object (0.02 mm).
pub const MASK_TOLERANCE_M: f64 = 2e-5;

/// How far above the undeformed surface rays are traced, metres: the bulge can lift the gel
/// onto an object that hovers this close.
const TRACE_ABOVE_M: f64 = 5e-4;
/// Sphere tracing stops this close to a surface, metres (well inside the mask's 20 µm).
const HIT_EPS_M: f64 = 1e-6;
const MAX_STEPS: usize = 400;

/// A catalogue object posed in a fingertip frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlacedObject {
    /// Catalogue label, 1–20.
    pub label: u8,
    /// The object frame in the fingertip frame, `T_T_O`, metres.
    pub pose_tip: Isometry3<f64>,
}

/// Anything the renderer can press into the gel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Indenter {
    /// A catalogue object by label.
    Object(u8),
    /// A rigid sphere centred on its frame's origin (the Hertz check).
    Sphere { radius_m: f64 },
}

/// Options of one render.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderOptions {
    /// Seed of the image noise.
    pub seed: u64,
    /// Standard deviation of the RGB noise, grey levels (DenseTact frames show about 2).
    pub rgb_noise_dn: f64,
    /// Standard deviation of noise added to the depth image, metres (0: the exact surface).
    pub depth_noise_m: f64,
    pub lighting: Lighting,
    pub gel: GelModel,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self { seed: 0, rgb_noise_dn: 2.0, depth_noise_m: 0.0, lighting: Lighting::default(), gel: GelModel::default() }
    }
}

/// One rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TactileRender {
    /// Radial depth of the deformed gel, metres (NaN outside the image circle).
    pub depth: RadialDepth,
    pub rgb: RgbImage,
    /// Row-major: 0 where the gel touches nothing, k where it touches object index k − 1.
    pub mask: Vec<u8>,
}

/// The two frames of a two-sensor press.
#[derive(Debug, Clone, PartialEq)]
pub struct PressRender {
    pub right: TactileRender,
    pub left: TactileRender,
    /// `T_P_TR`: the right fingertip frame in the press frame.
    pub pose_right_tip: Isometry3<f64>,
    /// `T_P_TL`: the left fingertip frame in the press frame.
    pub pose_left_tip: Isometry3<f64>,
}

/// Why a render failed.
#[derive(Debug, Error)]
pub enum RenderError {
    #[error("object {index}: {source}")]
    UnknownObject { index: usize, source: ObjectError },
    #[error("object {index} ({name}): pose outside the sensor: {detail}")]
    PoseOutsideSensor { index: usize, name: String, detail: String },
    #[error("object {index} ({name}) indents the gel by {depth_mm:.2} mm, more than the sensor's {max_mm:.2} mm")]
    TooDeep { index: usize, name: String, depth_mm: f64, max_mm: f64 },
    #[error("{count} objects given; the contact mask holds at most 255")]
    TooManyObjects { count: usize },
    #[error("invalid {what}: {detail}")]
    InvalidArgument { what: &'static str, detail: String },
}

#[derive(Debug, Clone, Copy)]
enum Shape {
    Object(&'static CatalogueObject),
    Sphere(f64),
}

impl Shape {
    fn sdf(&self, p: &Point3<f64>) -> f64 {
        match self {
            Shape::Object(o) => o.sdf(p),
            Shape::Sphere(r) => p.coords.norm() - r,
        }
    }

    fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Object(o) => o.bounding_radius_m(),
            Shape::Sphere(r) => *r,
        }
    }

    /// Half extents of the box about the shape's origin that contains it.
    fn half_extents(&self) -> Vector3<f64> {
        match self {
            Shape::Object(o) => Vector3::from(o.half_extents_m),
            Shape::Sphere(r) => Vector3::repeat(*r),
        }
    }

    /// Boxes (centre, half extents) whose union contains the shape.
    fn part_boxes(&self) -> Vec<(Vector3<f64>, Vector3<f64>)> {
        match self {
            Shape::Object(o) => o.part_boxes().into_iter().map(|(c, h)| (Vector3::from(c), Vector3::from(h))).collect(),
            Shape::Sphere(r) => vec![(Vector3::zeros(), Vector3::repeat(*r))],
        }
    }

    fn name(&self) -> String {
        match self {
            Shape::Object(o) => format!("label {}, {}", o.label, o.name),
            Shape::Sphere(r) => format!("sphere of radius {:.3} mm", r * 1e3),
        }
    }
}

/// An indenter posed in the fingertip frame, with what tracing needs.
struct Body {
    shape: Shape,
    pose: Isometry3<f64>,
    /// The inverse pose as a rotation matrix and translation: applying it is the inner loop of
    /// tracing, and a matrix product costs half a quaternion rotation.
    inverse_rotation: Matrix3<f64>,
    inverse_translation: Vector3<f64>,
    centre: Vector3<f64>,
    bound: f64,
    half: Vector3<f64>,
    parts: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// False once [`TactileRenderer::render_visible`] has left the body out.
    shown: bool,
}

impl Body {
    fn new(index: usize, indenter: &Indenter, pose: &Isometry3<f64>) -> Result<Self, RenderError> {
        let shape = match indenter {
            Indenter::Object(label) => {
                Shape::Object(objects::object(*label).map_err(|source| RenderError::UnknownObject { index, source })?)
            }
            Indenter::Sphere { radius_m } if radius_m.is_finite() && *radius_m > 0.0 => Shape::Sphere(*radius_m),
            Indenter::Sphere { radius_m } => {
                return Err(RenderError::InvalidArgument {
                    what: "sphere radius",
                    detail: format!("{radius_m} m, expected > 0"),
                });
            }
        };
        if !pose.translation.vector.iter().chain(pose.rotation.coords.iter()).all(|c| c.is_finite()) {
            return Err(RenderError::InvalidArgument {
                what: "pose",
                detail: format!("object {index} has a non-finite pose"),
            });
        }
        Ok(Self {
            shape,
            pose: *pose,
            inverse_rotation: pose.rotation.inverse().to_rotation_matrix().into_inner(),
            inverse_translation: pose.inverse().translation.vector,
            centre: pose.translation.vector,
            bound: shape.bounding_radius() * (1.0 + 1e-9) + 1e-9,
            half: shape.half_extents().add_scalar(1e-7),
            parts: shape.part_boxes().into_iter().map(|(c, h)| (c, h.add_scalar(1e-7))).collect(),
            shown: true,
        })
    }

    fn to_local(&self, p: &Vector3<f64>) -> Point3<f64> {
        Point3::from(self.inverse_rotation * p + self.inverse_translation)
    }

    fn sdf_tip(&self, p: &Vector3<f64>) -> f64 {
        self.shape.sdf(&self.to_local(p))
    }

    /// The smallest interval containing every crossing of the ray with the body's part boxes.
    fn parts_interval(&self, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let origin = self.inverse_translation;
        let dir = self.inverse_rotation * d;
        let inv_dir = dir.map(|c| 1.0 / c);
        self.parts
            .iter()
            .filter_map(|(c, h)| slab(&origin, &dir, &inv_dir, c, h))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    /// Whether some part box comes within `reach` of the hemisphere centre: a body that does
    /// not can meet no ray before t = `reach`, however large its bounding sphere.
    fn reaches(&self, reach: f64) -> bool {
        let origin = self.inverse_translation;
        self.parts.iter().any(|(c, h)| ((origin - c).abs() - h).map(|v| v.max(0.0)).norm() <= reach)
    }

    /// Whether `p` (fingertip frame) lies within `margin` of the body's box.
    fn near_box(&self, p: &Vector3<f64>, margin: f64) -> bool {
        let q = self.to_local(p);
        (0..3).all(|a| q[a].abs() <= self.half[a] + margin)
    }

    /// Where the ray t·d, t ∈ [0, t_max], first meets the body: `Ok(Some(t))`, `Ok(None)` for a
    /// miss, `Err(())` when the ray starts inside it (the body contains the hemisphere centre).
    fn trace(&self, d: &Vector3<f64>, t_max: f64) -> Result<Option<f64>, ()> {
        let Some((t_start, t_exit)) = self.parts_interval(d) else { return Ok(None) };
        let t_end = t_exit.min(t_max);
        if t_start >= t_end {
            return Ok(None);
        }
        // Over-relaxed sphere tracing (Keinert et al., "Enhanced Sphere Tracing", 2014): step
        // 1.6 times the distance bound while consecutive unbounding spheres overlap, which keeps
        // it from skipping a surface; fall back to plain steps (from the last safe point) when
        // they do not, when a step lands inside, or when it overshoots the end of the interval
        // (the stretch it jumped is not yet known to be empty).
        const RELAX: f64 = 1.6;
        let (mut t, mut prev_s, mut prev_step) = (t_start, 0.0f64, 0.0f64);
        let mut relax = RELAX;
        for step in 0..MAX_STEPS {
            let relaxed = relax > 1.0 && prev_step > 0.0;
            // The end of the last plain step: the farthest point known to be outside the body.
            let safe = t - prev_step * (1.0 - 1.0 / relax);
            if t > t_end {
                if relaxed && safe <= t_end {
                    (t, relax, prev_step) = (safe, 1.0, 0.0);
                    continue;
                }
                return Ok(None);
            }
            let s = self.sdf_tip(&(d * t));
            if relaxed && (s < 0.0 || s + prev_s < prev_step) {
                (t, relax, prev_step) = (safe, 1.0, 0.0);
                continue;
            }
            if s < HIT_EPS_M {
                return if s < -HIT_EPS_M && step == 0 && t == 0.0 { Err(()) } else { Ok(Some(t)) };
            }
            prev_s = s;
            prev_step = s * relax;
            t += prev_step;
        }
        Ok(None)
    }
}

/// The interval of t ≥ 0 in which origin + t·dir lies inside the box (centre, half extents);
/// `inv_dir` is 1/dir per axis (±∞ for a zero component), shared by every box of a ray.
fn slab(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    inv_dir: &Vector3<f64>,
    centre: &Vector3<f64>,
    half: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for a in 0..3 {
        let o = origin[a] - centre[a];
        if dir[a].abs() < 1e-15 {
            if o.abs() > half[a] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((-half[a] - o) * inv_dir[a], (half[a] - o) * inv_dir[a]);
        t0 = t0.max(ta.min(tb));
        t1 = t1.min(ta.max(tb));
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

/// Per-phase render times on stderr when `PINCH_RENDER_TIMING` is set (for profiling).
struct PhaseTimer(Option<std::cell::Cell<std::time::Instant>>);

impl PhaseTimer {
    fn new() -> Self {
        Self(std::env::var_os("PINCH_RENDER_TIMING").map(|_| std::cell::Cell::new(std::time::Instant::now())))
    }

    fn lap(&self, phase: &str) {
        if let Some(start) = &self.0 {
            let now = std::time::Instant::now();
            eprintln!("{phase}: {:.2} ms", (now - start.get()).as_secs_f64() * 1e3);
            start.set(now);
        }
    }
}

/// A rectangle of pixels, `u0..u1` × `v0..v1`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Rect {
    u0: usize,
    v0: usize,
    u1: usize,
    v1: usize,
}

impl Rect {
    fn width(&self) -> usize {
        self.u1 - self.u0
    }
    fn height(&self) -> usize {
        self.v1 - self.v0
    }
    fn union(&self, o: &Rect) -> Rect {
        Rect { u0: self.u0.min(o.u0), v0: self.v0.min(o.v0), u1: self.u1.max(o.u1), v1: self.v1.max(o.v1) }
    }
    fn grown(&self, by: usize, width: usize, height: usize) -> Rect {
        Rect {
            u0: self.u0.saturating_sub(by),
            v0: self.v0.saturating_sub(by),
            u1: (self.u1 + by).min(width),
            v1: (self.v1 + by).min(height),
        }
    }
}

/// The bounding box [u0, v0, u1, v1] of image-plane points, in pixels (`None` before the first).
#[derive(Debug, Clone, Copy, Default)]
struct PixelBounds(Option<[f64; 4]>);

impl PixelBounds {
    fn add(&mut self, (u, v): (f64, f64)) {
        self.0 = Some(match self.0 {
            None => [u, v, u, v],
            Some([u0, v0, u1, v1]) => [u0.min(u), v0.min(v), u1.max(u), v1.max(v)],
        });
    }
}

/// A renderer for one calibration: per-pixel directions and the undeformed image, computed once.
pub struct TactileRenderer {
    calib: Calibration,
    width: usize,
    height: usize,
    dirs: Vec<Vector3<f64>>,
    rho_rel: Vec<f32>,
    /// Per row, the pixels inside the image circle, or `None` where they are not one run (they
    /// always are for a radial lens model; the fallback checks each pixel).
    inside_runs: Vec<Option<Range<usize>>>,
    reference: Vec<f32>,
    lighting: Lighting,
    base: Vec<[f32; 3]>,
    pixel_pitch_m: f64,
}

/// Per body: the overlap R − t_hit over its footprint (NaN where the ray misses).
struct Overlap {
    rect: Rect,
    overlap: Vec<f64>,
}

impl TactileRenderer {
    pub fn new(calib: &Calibration) -> Self {
        let (width, height) = (calib.width() as usize, calib.height() as usize);
        let [cx, cy] = calib.center_px();
        let edge = calib.circle_radius_px();
        let mut dirs = Vec::with_capacity(width * height);
        let mut rho_rel = Vec::with_capacity(width * height);
        for v in 0..height {
            for u in 0..width {
                let d = calib.pixel_to_direction(u as f64, v as f64);
                dirs.push(d.unwrap_or_else(Vector3::zeros));
                rho_rel.push(if d.is_some() {
                    ((u as f64 - cx).fhypot(v as f64 - cy) / edge) as f32
                } else {
                    f32::NAN
                });
            }
        }
        let inside_runs = rho_rel.chunks(width).map(inside_run).collect();
        let reference = calib.reference_depth().r_m().to_vec();
        let lighting = Lighting::default();
        let base = undeformed_image(&lighting, &rho_rel);
        let theta_one = calib.pixel_polar_rad(cx + 1.0, cy).unwrap_or(edge.recip());
        Self {
            calib: calib.clone(),
            width,
            height,
            dirs,
            rho_rel,
            inside_runs,
            reference,
            lighting,
            base,
            pixel_pitch_m: calib.radius_m() * theta_one,
        }
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calib
    }

    /// Gel surface length per pixel at the image centre, metres.
    pub fn pixel_pitch_m(&self) -> f64 {
        self.pixel_pitch_m
    }

    fn inside(&self, i: usize) -> bool {
        self.rho_rel[i].is_finite()
    }

    /// The pixels whose rays pass through the body's box grown by `margin`, from the box's
    /// silhouette (its edges, sampled); `None` if the box leaves the field of view.
    fn footprint(&self, body: &Body, margin: f64) -> Option<Rect> {
        let h = body.half.add_scalar(margin);
        if body.near_box(&Vector3::zeros(), margin) {
            return Some(self.full_rect());
        }
        let mut bounds = PixelBounds::default();
        const SAMPLES: usize = 16;
        for axis in 0..3 {
            for corner in 0..4 {
                let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
                for k in 0..=SAMPLES {
                    let mut local = Vector3::zeros();
                    local[axis] = h[axis] * (2.0 * k as f64 / SAMPLES as f64 - 1.0);
                    local[b] = if corner & 1 == 0 { -h[b] } else { h[b] };
                    local[c] = if corner & 2 == 0 { -h[c] } else { h[c] };
                    let p = body.pose * Point3::from(local);
                    bounds.add(self.calib.direction_to_pixel(&p.coords)?);
                }
            }
        }
        // Three pixels of slack for the silhouette between the sampled points.
        self.pixel_rect(&bounds, 3)
    }

    /// The pixels a body that comes within `reach` of the hemisphere centre (grown by `margin`)
    /// can cover: the box silhouette's, or where the box leaves the field of view, those of its
    /// bounding cone; `None` when no part box comes within `reach + margin`, or none of it is in
    /// view.
    fn footprint_within(&self, body: &Body, margin: f64, reach: f64) -> Option<Rect> {
        if !body.reaches(reach + margin) {
            return None;
        }
        self.footprint(body, margin).or_else(|| self.cone_footprint(body, margin))
    }

    /// The pixels inside the cone of directions that meet the body's bounding sphere (grown by
    /// `margin`, and by the tracer's tolerance, since a hit may lie that far outside the
    /// surface), clipped to the image circle: the bounding box of an annular sector. `None`
    /// when the cone misses the field of view.
    fn cone_footprint(&self, body: &Body, margin: f64) -> Option<Rect> {
        let (dist, bound) = (body.centre.norm(), body.bound + margin + HIT_EPS_M);
        if dist <= bound {
            return Some(self.full_rect());
        }
        let half_angle = (bound / dist).asin();
        let axis_polar = (body.centre.z / dist).clamp(-1.0, 1.0).acos();
        let edge = self.calib.edge_polar_rad();
        if axis_polar - half_angle > edge {
            return None;
        }
        let rho = |polar: f64| {
            let polar = polar.clamp(0.0, edge);
            let on_x = Vector3::new(polar.sin(), 0.0, polar.cos());
            self.calib.direction_to_pixel(&on_x).map(|(u, _)| u - self.calib.center_px()[0])
        };
        // Unmapped radii fall back to the safe side: the centre inside, the image edge outside.
        let rho_in = rho(axis_polar - half_angle).unwrap_or(0.0);
        let rho_out = rho(axis_polar + half_angle).unwrap_or(self.calib.circle_radius_px());
        // sin of half the azimuth range the cone spans (Napier's rule for the tangent great
        // circle): all of it when the cone holds the axis or its opposite.
        let sin_spread = half_angle.sin() / axis_polar.sin();
        let azimuths = (axis_polar > half_angle && sin_spread < 1.0).then(|| {
            let (azimuth, spread) = (body.centre.y.atan2(body.centre.x), sin_spread.asin());
            (azimuth - spread, azimuth + spread)
        });
        self.pixel_rect(&self.sector_bounds(rho_in, rho_out, azimuths), 2)
    }

    /// The bounding box of the image-plane sector rho_in..rho_out over the azimuths a0..a1
    /// (the whole disc of rho_out without them): its corners, and the outer arc's points at
    /// multiples of 90°, where it reaches farthest along u or v.
    fn sector_bounds(&self, rho_in: f64, rho_out: f64, azimuths: Option<(f64, f64)>) -> PixelBounds {
        let [cx, cy] = self.calib.center_px();
        let at = |rho: f64, a: f64| (cx + rho * a.cos(), cy + rho * a.sin());
        let mut bounds = PixelBounds::default();
        let Some((a0, a1)) = azimuths else {
            bounds.add((cx - rho_out, cy - rho_out));
            bounds.add((cx + rho_out, cy + rho_out));
            return bounds;
        };
        for a in [a0, a1] {
            bounds.add(at(rho_in, a));
            bounds.add(at(rho_out, a));
        }
        for quarter in (a0 / FRAC_PI_2).ceil() as i64..=(a1 / FRAC_PI_2).floor() as i64 {
            bounds.add(at(rho_out, quarter as f64 * FRAC_PI_2));
        }
        bounds
    }

    fn full_rect(&self) -> Rect {
        Rect { u0: 0, v0: 0, u1: self.width, v1: self.height }
    }

    /// The pixels covering `bounds`, grown by `slack`, clipped to the image; `None` if nothing
    /// of it lies in the image.
    fn pixel_rect(&self, bounds: &PixelBounds, slack: usize) -> Option<Rect> {
        let [u0, v0, u1, v1] = bounds.0?;
        let (w, h) = (self.width as f64, self.height as f64);
        if u1 < 0.0 || v1 < 0.0 || u0 >= w || v0 >= h {
            return None;
        }
        let rect = Rect {
            u0: u0.floor().max(0.0) as usize,
            v0: v0.floor().max(0.0) as usize,
            u1: (u1.ceil() as usize + 1).min(self.width),
            v1: (v1.ceil() as usize + 1).min(self.height),
        };
        Some(rect.grown(slack, self.width, self.height))
    }

    /// Trace one body over its footprint.
    fn overlap(&self, index: usize, body: &Body, t_max: f64) -> Result<Option<Overlap>, RenderError> {
        let Some(rect) = self.footprint_within(body, 0.0, t_max) else { return Ok(None) };
        let radius = self.calib.radius_m();
        let rows: Vec<Result<Vec<f64>, ()>> = (rect.v0..rect.v1)
            .into_par_iter()
            .map(|v| {
                (rect.u0..rect.u1)
                    .map(|u| {
                        let i = v * self.width + u;
                        if !self.inside(i) {
                            return Ok(f64::NAN);
                        }
                        Ok(body.trace(&self.dirs[i], t_max)?.map_or(f64::NAN, |t| radius - t))
                    })
                    .collect()
            })
            .collect();
        let mut overlap = Vec::with_capacity(rect.width() * rect.height());
        for row in rows {
            overlap.extend(row.map_err(|()| RenderError::TooDeep {
                index,
                name: body.shape.name(),
                depth_mm: radius * 1e3,
                max_mm: self.calib.max_indentation_m() * 1e3,
            })?);
        }
        Ok(Some(Overlap { rect, overlap }))
    }

    fn check_overlap(&self, index: usize, body: &Body, hits: &Overlap) -> Result<(), RenderError> {
        let max = self.calib.max_indentation_m();
        let rim = 1.0 - 1.5 / self.calib.circle_radius_px();
        for v in hits.rect.v0..hits.rect.v1 {
            for u in hits.rect.u0..hits.rect.u1 {
                let o = hits.overlap[(v - hits.rect.v0) * hits.rect.width() + (u - hits.rect.u0)];
                if !(o > 0.0) {
                    continue;
                }
                if o > max {
                    return Err(RenderError::TooDeep {
                        index,
                        name: body.shape.name(),
                        depth_mm: o * 1e3,
                        max_mm: max * 1e3,
                    });
                }
                if self.rho_rel[v * self.width + u] as f64 > rim {
                    return Err(RenderError::PoseOutsideSensor {
                        index,
                        name: body.shape.name(),
                        detail: format!(
                            "it presses the gel at pixel ({u}, {v}) on the rim of the image circle (polar angle {:.1}°), where the sensor cannot see it",
                            self.calib.edge_polar_rad().to_degrees()
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    fn bodies(indenters: &[(Indenter, Isometry3<f64>)]) -> Result<Vec<Body>, RenderError> {
        if indenters.len() > 255 {
            return Err(RenderError::TooManyObjects { count: indenters.len() });
        }
        indenters.iter().enumerate().map(|(i, (ind, pose))| Body::new(i, ind, pose)).collect()
    }

    /// The largest geometric overlap R − r_hit over all pixels and bodies, metres; negative when
    /// the nearest body hovers above the gel (within `reach_m`), `None` when no ray meets one.
    pub fn max_overlap_m(
        &self,
        indenters: &[(Indenter, Isometry3<f64>)],
        reach_m: f64,
    ) -> Result<Option<f64>, RenderError> {
        let bodies = Self::bodies(indenters)?;
        let t_max = self.calib.radius_m() + reach_m;
        let mut best: Option<f64> = None;
        for (k, body) in bodies.iter().enumerate() {
            if let Some(hits) = self.overlap(k, body, t_max)? {
                for &o in hits.overlap.iter().filter(|o| o.is_finite()) {
                    best = Some(best.map_or(o, |b| b.max(o)));
                }
            }
        }
        Ok(best)
    }

    /// Render the indenters, posed in the fingertip frame.
    pub fn render(
        &self,
        indenters: &[(Indenter, Isometry3<f64>)],
        opts: &RenderOptions,
    ) -> Result<TactileRender, RenderError> {
        self.render_with(indenters, opts, false).map(|(render, _)| render)
    }

    /// Render the indenters the sensor can show, leaving out each one pressed where the camera
    /// cannot see it or deeper than the gel's travel ([`RenderError::PoseOutsideSensor`],
    /// [`RenderError::TooDeep`]) instead of failing; returns the render and the reasons of the
    /// ones left out. Mask values still index `indenters`. This is a fingertip in a pile, where
    /// an object beside the gel is normal, not an error.
    pub fn render_visible(
        &self,
        indenters: &[(Indenter, Isometry3<f64>)],
        opts: &RenderOptions,
    ) -> Result<(TactileRender, Vec<RenderError>), RenderError> {
        self.render_with(indenters, opts, true)
    }

    fn render_with(
        &self,
        indenters: &[(Indenter, Isometry3<f64>)],
        opts: &RenderOptions,
        leave_out_unseen: bool,
    ) -> Result<(TactileRender, Vec<RenderError>), RenderError> {
        let mut bodies = Self::bodies(indenters)?;
        let radius = self.calib.radius_m();
        let t_max = radius + TRACE_ABOVE_M;
        let timer = PhaseTimer::new();
        let mut overlaps = Vec::with_capacity(bodies.len());
        let mut left_out = Vec::new();
        for (k, body) in bodies.iter_mut().enumerate() {
            let hits = self.overlap(k, body, t_max).and_then(|hits| {
                if let Some(hits) = &hits {
                    self.check_overlap(k, body, hits)?;
                }
                Ok(hits)
            });
            match hits {
                Ok(hits) => overlaps.push(hits),
                Err(e @ (RenderError::TooDeep { .. } | RenderError::PoseOutsideSensor { .. })) if leave_out_unseen => {
                    body.shown = false;
                    left_out.push(e);
                    overlaps.push(None);
                }
                Err(e) => return Err(e),
            }
        }
        timer.lap("trace");
        let mut depth = self.reference.clone();
        let region = self.deform(&overlaps, &opts.gel, &mut depth);
        timer.lap("gel");
        let mut mask = vec![0u8; self.width * self.height];
        let reach = region.map_or(t_max, |r| self.farthest_surface_m(&depth, r).max(t_max));
        self.contact_mask(&bodies, &depth, reach, &mut mask);
        timer.lap("mask");
        let rgb = self.shade(&depth, region, opts);
        timer.lap("rgb");
        if opts.depth_noise_m > 0.0 {
            self.add_depth_noise(&mut depth, opts);
        }
        let render = TactileRender {
            depth: RadialDepth::new(self.width as u32, self.height as u32, depth).expect("sized"),
            rgb: RgbImage::new(self.width as u32, self.height as u32, rgb).expect("sized"),
            mask,
        };
        Ok((render, left_out))
    }

    /// The gel's displacement over `area` before smoothing: the contact depth inside the
    /// contacts, the skirt of the nearest contact-boundary point outside (module docs of
    /// [`GelModel`], steps 1–3).
    /// A gel length in (rounded) pixels, at most the image's side: a window wider than the image
    /// covers it all, and a calibration with a tiny pixel pitch must not ask for one of
    /// usize::MAX pixels.
    fn image_span_px(&self, pixels: f64) -> usize {
        (pixels as usize).min(self.width.max(self.height))
    }

    fn skirt(&self, area: Rect, contact_depth: &[f64], contact_radius: &[f64], gel: &GelModel) -> Vec<f64> {
        let (aw, ah) = (area.width(), area.height());
        let seeds: Vec<bool> = contact_depth.iter().map(|d| d.is_finite()).collect();
        let nearest = gel::nearest_seed(&seeds, aw, ah);
        let smoothing = self.image_span_px((gel.edge_smoothing_m / self.pixel_pitch_m).round());
        let edge_depth = gel::smoothed_boundary_depth(contact_depth, aw, ah, smoothing);
        let (radius, width) = (self.calib.radius_m(), self.width);
        let mut displacement = vec![0.0f64; aw * ah];
        displacement.par_chunks_mut(aw).enumerate().for_each(|(row, out)| {
            let v = area.v0 + row;
            for (col, w) in out.iter_mut().enumerate() {
                let a = row * aw + col;
                let i = v * width + area.u0 + col;
                *w = if contact_depth[a].is_finite() {
                    contact_depth[a]
                } else if let (true, Some((su, sv))) = (self.inside(i), nearest[a]) {
                    let q = sv as usize * aw + su as usize;
                    let seed_dir = &self.dirs[(area.v0 + sv as usize) * width + area.u0 + su as usize];
                    let s = gel::surface_distance(radius, &self.dirs[i], seed_dir);
                    gel.outside_contact(edge_depth[q], s, contact_radius[q])
                } else {
                    0.0
                };
            }
        });
        displacement
    }

    /// Where the body touches the gel (module docs of [`GelModel`], step 1); `None` when it only
    /// grazes it (every overlap within the tracing tolerance).
    fn body_contact(&self, hits: &Overlap, window: usize) -> Option<BodyContact> {
        let deepest = hits
            .overlap
            .par_iter()
            .enumerate()
            .filter(|(_, o)| **o > 0.0)
            // Ties go to the last pixel, as a sequential `max_by` does.
            .max_by(|a, b| a.1.total_cmp(b.1).then(a.0.cmp(&b.0)))?
            .0;
        let positive = self.press_axis_overlap(hits, deepest);
        let peak = gel::square_max_filter(&positive, hits.rect.width(), window);
        let touches: Vec<bool> = positive.par_iter().zip(&peak).map(|(&o, &p)| o > HIT_EPS_M && o >= 0.5 * p).collect();
        let rw = hits.rect.width();
        let (count, touched) = touches
            .par_chunks(rw)
            .enumerate()
            .filter_map(|(row, line)| {
                let first = line.iter().position(|&t| t)?;
                let last = line.iter().rposition(|&t| t).expect("a first one");
                let (u0, v0) = (hits.rect.u0 + first, hits.rect.v0 + row);
                let count = line.iter().filter(|&&t| t).count();
                Some((count, Rect { u0, v0, u1: hits.rect.u0 + last + 1, v1: v0 + 1 }))
            })
            .reduce_with(|a, b| (a.0 + b.0, a.1.union(&b.1)))?;
        let area = count as f64 * self.pixel_pitch_m * self.pixel_pitch_m;
        Some(BodyContact { touches, touched, equivalent_radius_m: (area / std::f64::consts::PI).sqrt() })
    }

    /// The overlap of each pixel's hit point measured along the body's press axis (the ray of
    /// its deepest pixel): how far the gel surface lies above the object there. This is the
    /// overlap Hertz's gap function describes; the radial overlap R − t underestimates it away
    /// from the press axis. Zero where the ray misses or the object lies above the gel.
    fn press_axis_overlap(&self, hits: &Overlap, deepest: usize) -> Vec<f64> {
        let rect = hits.rect;
        let radius = self.calib.radius_m();
        let axis = self.dirs[(rect.v0 + deepest / rect.width()) * self.width + rect.u0 + deepest % rect.width()];
        let mut along_axis = vec![0.0; hits.overlap.len()];
        along_axis.par_chunks_mut(rect.width()).zip(hits.overlap.par_chunks(rect.width())).enumerate().for_each(
            |(row, (out, overlap))| {
                let dirs = &self.dirs[(rect.v0 + row) * self.width + rect.u0..][..rect.width()];
                for ((out, &o), d) in out.iter_mut().zip(overlap).zip(dirs) {
                    if o > 0.0 {
                        let q = d * (radius - o);
                        let qn = q.dot(&axis);
                        let disc = qn * qn - q.norm_squared() + radius * radius;
                        *out = if disc > 0.0 { disc.sqrt() - qn } else { o };
                    }
                }
            },
        );
        along_axis
    }

    /// Apply the gel model to the overlaps, writing r = R − w into `depth`; returns the region
    /// that may differ from the reference.
    // Pixel loops index several images of the same layout at once.
    #[allow(clippy::needless_range_loop)]
    fn deform(&self, overlaps: &[Option<Overlap>], gel: &GelModel, depth: &mut [f32]) -> Option<Rect> {
        let pitch = self.pixel_pitch_m;
        let window = self.image_span_px((gel.peak_window_m / pitch).ceil());
        let contacts: Vec<Option<BodyContact>> =
            overlaps.iter().map(|hits| hits.as_ref().and_then(|hits| self.body_contact(hits, window))).collect();
        let region = contacts.iter().flatten().map(|c| c.touched).reduce(|a, b| a.union(&b))?;
        let grow = self.image_span_px((gel.skirt_range_m / pitch).ceil()) + 1;
        let area = region.grown(grow, self.width, self.height);
        let (aw, ah) = (area.width(), area.height());
        let Gathered { contact_depth, contact_radius, floor } = gather(overlaps, &contacts, area);
        let mut displacement = self.skirt(area, &contact_depth, &contact_radius, gel);
        let blur = (gel.skirt_blur_m / pitch).round() as usize;
        if blur > 0 {
            gel::box_blur_twice(&mut displacement, aw, ah, blur);
        }
        let (radius, width) = (self.calib.radius_m(), self.width);
        depth[area.v0 * width..area.v1 * width].par_chunks_mut(width).enumerate().for_each(|(row, out)| {
            let v = area.v0 + row;
            for u in area.u0..area.u1 {
                if !self.inside(v * width + u) {
                    continue;
                }
                let a = row * aw + (u - area.u0);
                let mut w = if contact_depth[a].is_finite() { contact_depth[a] } else { displacement[a] };
                if floor[a].is_finite() {
                    w = w.max(floor[a]);
                }
                out[u] = (radius - w) as f32;
            }
        });
        Some(area)
    }

    /// The largest radial depth over `area`: where the gel bulges, it lies beyond R.
    fn farthest_surface_m(&self, depth: &[f32], area: Rect) -> f64 {
        (area.v0..area.v1)
            .flat_map(|v| depth[v * self.width + area.u0..v * self.width + area.u1].iter())
            .filter(|d| d.is_finite())
            .fold(0.0f32, |a, &d| a.max(d)) as f64
    }

    /// `reach`: the farthest the deformed surface lies from the hemisphere centre.
    fn contact_mask(&self, bodies: &[Body], depth: &[f32], reach: f64, mask: &mut [u8]) {
        let width = self.width;
        let rects: Vec<Option<Rect>> = bodies
            .iter()
            .map(|body| body.shown.then(|| self.footprint_within(body, 2.0 * MASK_TOLERANCE_M, reach)).flatten())
            .collect();
        let Some(all) = rects.iter().flatten().copied().reduce(|a, b| a.union(&b)) else { return };
        // The nearest body's distance so far, over the union of the footprints only.
        let mut best = vec![f64::INFINITY; all.width() * all.height()];
        for (k, (body, rect)) in bodies.iter().zip(&rects).enumerate() {
            let Some(rect) = rect else { continue };
            let best_rows = (rect.v0 - all.v0) * all.width()..(rect.v1 - all.v0) * all.width();
            mask[rect.v0 * width..rect.v1 * width]
                .par_chunks_mut(width)
                .zip(best[best_rows].par_chunks_mut(all.width()))
                .enumerate()
                .for_each(|(row, (mask_row, best_row))| {
                    let v = rect.v0 + row;
                    for u in rect.u0..rect.u1 {
                        let i = v * width + u;
                        if !self.inside(i) {
                            continue;
                        }
                        let p = self.dirs[i] * depth[i] as f64;
                        if !body.near_box(&p, MASK_TOLERANCE_M) {
                            continue;
                        }
                        let s = body.sdf_tip(&p);
                        let best = &mut best_row[u - all.u0];
                        if s <= MASK_TOLERANCE_M && s < *best {
                            *best = s;
                            mask_row[u] = (k + 1) as u8;
                        }
                    }
                });
        }
    }

    #[allow(clippy::needless_range_loop)]
    fn shade(&self, depth: &[f32], region: Option<Rect>, opts: &RenderOptions) -> Vec<u8> {
        let (width, height) = (self.width, self.height);
        let own_base;
        let base = if opts.lighting == self.lighting {
            &self.base
        } else {
            own_base = undeformed_image(&opts.lighting, &self.rho_rel);
            &own_base
        };
        let leds = opts.lighting.led_directions();
        let reference = &self.reference;
        let sigma = opts.rgb_noise_dn as f32;
        let mut rgb = vec![0u8; width * height * 3];
        rgb.par_chunks_mut(width * 3).enumerate().for_each_init(
            || (Vec::new(), Vec::new(), Vec::new()),
            |(colours, noise, bytes): &mut (Vec<[f32; 3]>, Vec<f32>, Vec<u8>), (v, row)| {
                colours.clear();
                colours.extend_from_slice(&base[v * width..(v + 1) * width]);
                if let Some(r) = region.filter(|r| (r.v0..r.v1).contains(&v)) {
                    for u in r.u0..r.u1 {
                        let i = v * width + u;
                        if let Some(n) = self.deformed_normal(depth, reference, u, v) {
                            colours[u] = opts.lighting.shade_with(&leds, self.rho_rel[i] as f64, &n, &self.dirs[i]);
                        }
                    }
                }
                noise.resize(3 * width, 0.0);
                if sigma > 0.0 {
                    shading::row_noise(opts.seed, 0, v as u32, noise, bytes);
                } else {
                    noise.fill(0.0);
                }
                let grey = |colour: f32, noise: f32| (colour + sigma * noise + 0.5).clamp(0.0, 255.0) as u8;
                match &self.inside_runs[v] {
                    // One branch-free (vectorisable) run per row.
                    Some(run) => {
                        let flat = colours[run.clone()].as_flattened();
                        let span = 3 * run.start..3 * run.end;
                        for ((out, &colour), &n) in row[span.clone()].iter_mut().zip(flat).zip(&noise[span]) {
                            *out = grey(colour, n);
                        }
                    }
                    None => {
                        for (u, colour) in colours.iter().enumerate().filter(|(u, _)| self.inside(v * width + u)) {
                            for c in 0..3 {
                                row[3 * u + c] = grey(colour[c], noise[3 * u + c]);
                            }
                        }
                    }
                }
            },
        );
        rgb
    }

    /// The outward unit normal of the deformed surface at pixel (u, v) by central differences,
    /// or `None` where neither the pixel nor its 4-neighbours moved (the undeformed normal).
    #[inline]
    fn deformed_normal(&self, depth: &[f32], reference: &[f32], u: usize, v: usize) -> Option<Vector3<f64>> {
        let (width, height) = (self.width, self.height);
        let i = v * width + u;
        if !self.inside(i) {
            return None;
        }
        let left = if u > 0 { i - 1 } else { i };
        let right = if u + 1 < width { i + 1 } else { i };
        let up = if v > 0 { i - width } else { i };
        let down = if v + 1 < height { i + width } else { i };
        let moved = |j: usize| depth[j].to_bits() != reference[j].to_bits();
        if !(moved(i) || moved(left) || moved(right) || moved(up) || moved(down)) {
            return None;
        }
        let here = self.dirs[i] * depth[i] as f64;
        let point = |j: usize| if self.inside(j) { self.dirs[j] * depth[j] as f64 } else { here };
        let n = (point(right) - point(left)).cross(&(point(down) - point(up)));
        let norm = n.norm();
        (norm > 0.0).then(|| n / norm)
    }

    fn add_depth_noise(&self, depth: &mut [f32], opts: &RenderOptions) {
        let sigma = opts.depth_noise_m as f32;
        depth.par_chunks_mut(self.width).enumerate().for_each_init(
            || (Vec::new(), Vec::new()),
            |(noise, bytes): &mut (Vec<f32>, Vec<u8>), (v, row)| {
                noise.resize(row.len(), 0.0);
                shading::row_noise(opts.seed, 1, v as u32, noise, bytes);
                for (r, n) in row.iter_mut().zip(noise.iter()) {
                    if r.is_finite() {
                        *r += sigma * n;
                    }
                }
            },
        );
    }
}

/// One body's contact with the gel.
struct BodyContact {
    /// Per pixel of the body's footprint: whether the gel touches the body there.
    touches: Vec<bool>,
    /// The bounding rectangle of the touching pixels.
    touched: Rect,
    /// √(A/π) of the contact area A.
    equivalent_radius_m: f64,
}

/// Per pixel of the deformed area: the contact depth and the equivalent contact radius of the
/// deepest touching body (NaN and 0 outside every contact), and the deepest overlap of any body
/// (NaN where no ray meets one), which the gel may not cross.
struct Gathered {
    contact_depth: Vec<f64>,
    contact_radius: Vec<f64>,
    floor: Vec<f64>,
}

fn gather(overlaps: &[Option<Overlap>], contacts: &[Option<BodyContact>], area: Rect) -> Gathered {
    let aw = area.width();
    let mut out = Gathered {
        contact_depth: vec![f64::NAN; aw * area.height()],
        contact_radius: vec![0.0; aw * area.height()],
        floor: vec![f64::NAN; aw * area.height()],
    };
    let rows = out
        .contact_depth
        .par_chunks_mut(aw)
        .zip(out.contact_radius.par_chunks_mut(aw))
        .zip(out.floor.par_chunks_mut(aw));
    rows.enumerate().for_each(|(row, ((depth, radius), floor))| {
        let v = area.v0 + row;
        for (hits, contact) in overlaps.iter().zip(contacts).filter_map(|(h, c)| Some((h.as_ref()?, c))) {
            if !(hits.rect.v0..hits.rect.v1).contains(&v) {
                continue;
            }
            for u in hits.rect.u0.max(area.u0)..hits.rect.u1.min(area.u1) {
                let j = (v - hits.rect.v0) * hits.rect.width() + (u - hits.rect.u0);
                let o = hits.overlap[j];
                if o.is_nan() {
                    continue;
                }
                let a = u - area.u0;
                floor[a] = if floor[a].is_nan() { o } else { floor[a].max(o) };
                if let Some(c) = contact
                    && c.touches[j]
                    && !(depth[a] >= o)
                {
                    depth[a] = o;
                    radius[a] = c.equivalent_radius_m;
                }
            }
        }
    });
    out
}

/// The pixels of a row that lie inside the image circle (finite `rho_rel`), if they form one run.
fn inside_run(rho_rel_row: &[f32]) -> Option<Range<usize>> {
    let first = rho_rel_row.iter().position(|r| r.is_finite()).unwrap_or(0);
    let end = rho_rel_row.iter().rposition(|r| r.is_finite()).map_or(first, |last| last + 1);
    rho_rel_row[first..end].iter().all(|r| r.is_finite()).then_some(first..end)
}

fn undeformed_image(lighting: &Lighting, rho_rel: &[f32]) -> Vec<[f32; 3]> {
    rho_rel.iter().map(|&r| if r.is_finite() { lighting.undeformed(r as f64) } else { [0.0; 3] }).collect()
}

/// The renderer of the most recently used calibration, kept so that repeated calls of the free
/// functions skip the per-pixel set-up.
fn cached_renderer(calib: &Calibration) -> Arc<TactileRenderer> {
    static CACHE: Mutex<Option<Arc<TactileRenderer>>> = Mutex::new(None);
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    match cache.as_ref() {
        Some(r) if r.calib == *calib => r.clone(),
        _ => {
            let r = Arc::new(TactileRenderer::new(calib));
            *cache = Some(r.clone());
            r
        }
    }
}

fn as_indenters(objects: &[PlacedObject]) -> Vec<(Indenter, Isometry3<f64>)> {
    objects.iter().map(|o| (Indenter::Object(o.label), o.pose_tip)).collect()
}

/// Render catalogue objects posed in the fingertip frame.
pub fn render(
    calib: &Calibration,
    objects: &[PlacedObject],
    opts: &RenderOptions,
) -> Result<TactileRender, RenderError> {
    cached_renderer(calib).render(&as_indenters(objects), opts)
}

/// Render any indenters (catalogue objects and spheres) posed in the fingertip frame.
pub fn render_indenters(
    calib: &Calibration,
    indenters: &[(Indenter, Isometry3<f64>)],
    opts: &RenderOptions,
) -> Result<TactileRender, RenderError> {
    cached_renderer(calib).render(indenters, opts)
}

/// [`TactileRenderer::render_visible`] with the cached renderer of `calib`.
pub fn render_indenters_visible(
    calib: &Calibration,
    indenters: &[(Indenter, Isometry3<f64>)],
    opts: &RenderOptions,
) -> Result<(TactileRender, Vec<RenderError>), RenderError> {
    cached_renderer(calib).render_visible(indenters, opts)
}

/// The pose of a sphere of `radius_m` pressed `depth_m` into the gel at the apex.
pub fn sphere_pose(calib: &Calibration, radius_m: f64, depth_m: f64) -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, calib.radius_m() + radius_m - depth_m)
}

/// Render a rigid sphere of `radius_m` pressed `depth_m` into the gel at its apex (the Hertz
/// check).
pub fn render_sphere(
    calib: &Calibration,
    radius_m: f64,
    depth_m: f64,
    opts: &RenderOptions,
) -> Result<TactileRender, RenderError> {
    if !(depth_m.is_finite() && depth_m >= 0.0) {
        return Err(RenderError::InvalidArgument {
            what: "press depth", detail: format!("{depth_m} m, expected ≥ 0")
        });
    }
    render_indenters(calib, &[(Indenter::Sphere { radius_m }, sphere_pose(calib, radius_m, depth_m))], opts)
}

/// Move all objects together along the fingertip's −z axis so that their deepest geometric
/// overlap with the undeformed gel is `depth_m` (the press depth before the gel's response).
pub fn press_to_depth(
    calib: &Calibration,
    objects: &[PlacedObject],
    depth_m: f64,
) -> Result<Vec<PlacedObject>, RenderError> {
    if !(depth_m.is_finite() && depth_m > 0.0 && depth_m <= calib.max_indentation_m()) {
        return Err(RenderError::InvalidArgument {
            what: "press depth",
            detail: format!("{:.3} mm, expected in (0, {:.1}] mm", depth_m * 1e3, calib.max_indentation_m() * 1e3),
        });
    }
    let renderer = cached_renderer(calib);
    const REACH_M: f64 = 0.05;
    const TOLERANCE_M: f64 = 1e-7;
    let lowered = |offset: f64| -> Vec<PlacedObject> {
        objects
            .iter()
            .map(|o| PlacedObject { label: o.label, pose_tip: Translation3::new(0.0, 0.0, -offset) * o.pose_tip })
            .collect()
    };
    let not_over_gel = || RenderError::PoseOutsideSensor {
        index: 0,
        name: format!("with the other {} object(s)", objects.len().saturating_sub(1)),
        detail: "no part of the objects lies over the gel within 50 mm along the pixel rays".into(),
    };
    // f(offset) = deepest overlap − depth grows with the offset (objects lowered along −z).
    let excess = |offset: f64| -> Result<f64, RenderError> {
        let deepest = renderer.max_overlap_m(&as_indenters(&lowered(offset)), REACH_M)?.ok_or_else(not_over_gel)?;
        Ok(deepest - depth_m)
    };
    // Newton steps with unit slope (exact for a contact on the press axis), then, once the root
    // is bracketed, bisection: robust where the deepest point jumps between features.
    let (mut offset, mut f) = (0.0, excess(0.0)?);
    let mut bracket: (Option<f64>, Option<f64>) = (None, None);
    for _ in 0..80 {
        if f.abs() < TOLERANCE_M {
            return Ok(lowered(offset));
        }
        if f < 0.0 {
            bracket.0 = Some(bracket.0.map_or(offset, |b: f64| b.max(offset)));
        } else {
            bracket.1 = Some(bracket.1.map_or(offset, |b: f64| b.min(offset)));
        }
        offset = match bracket {
            (Some(lo), Some(hi)) => {
                if hi - lo < 1e-10 {
                    // Collapsed on a jump of the deepest overlap (a feature leaving the rays):
                    // the depth is not reachable.
                    break;
                }
                let newton = offset - f;
                if newton > lo && newton < hi { newton } else { 0.5 * (lo + hi) }
            }
            _ => offset - f,
        };
        f = match excess(offset) {
            Ok(f) => f,
            // Lowered past the field of view: treat as too deep and keep bisecting.
            Err(RenderError::PoseOutsideSensor { .. }) if bracket.0.is_some() => f64::INFINITY,
            Err(e) => return Err(e),
        };
    }
    Err(RenderError::PoseOutsideSensor {
        index: 0,
        name: format!("with the other {} object(s)", objects.len().saturating_sub(1)),
        detail: format!(
            "moving the objects along the fingertip's z axis does not press them {:.3} mm into the gel",
            depth_m * 1e3
        ),
    })
}

/// The fingertip frames of a two-sensor press at centre `separation_m`, in the press frame.
pub fn press_tip_poses(separation_m: f64) -> (Isometry3<f64>, Isometry3<f64>) {
    let right = Isometry3::translation(0.0, 0.0, -0.5 * separation_m);
    let left = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 0.5 * separation_m),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    );
    (right, left)
}

/// Render a two-sensor press: `objects` posed in the press frame (module docs) between two facing
/// fingertips whose hemisphere centres are `separation_m` apart. The left frame's noise uses a
/// seed derived from `opts.seed`.
pub fn render_press(
    calib: &Calibration,
    objects: &[PlacedObject],
    separation_m: f64,
    opts: &RenderOptions,
) -> Result<PressRender, RenderError> {
    if !(separation_m.is_finite() && separation_m > 0.0) {
        return Err(RenderError::InvalidArgument {
            what: "separation",
            detail: format!("{separation_m} m, expected > 0"),
        });
    }
    let (pose_right_tip, pose_left_tip) = press_tip_poses(separation_m);
    let in_tip = |tip: &Isometry3<f64>| -> Vec<PlacedObject> {
        let inv = tip.inverse();
        objects.iter().map(|o| PlacedObject { label: o.label, pose_tip: inv * o.pose_tip }).collect()
    };
    let right = render(calib, &in_tip(&pose_right_tip), opts)?;
    let left_opts = RenderOptions { seed: opts.seed ^ 0x9e37_79b9_7f4a_7c15, ..*opts };
    let left = render(calib, &in_tip(&pose_left_tip), &left_opts)?;
    Ok(PressRender { right, left, pose_right_tip, pose_left_tip })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same_depth(a: &RadialDepth, b: &RadialDepth) -> bool {
        a.r_m().iter().zip(b.r_m()).all(|(x, y)| x.to_bits() == y.to_bits())
    }

    #[test]
    fn empty_scene_is_the_reference() {
        let calib = Calibration::densetact_default();
        let out = render(&calib, &[], &RenderOptions::default()).unwrap();
        assert!(same_depth(&out.depth, &calib.reference_depth()));
        assert!(out.mask.iter().all(|&m| m == 0));
        let centre = out.rgb.pixel(320, 320);
        assert!(centre.iter().all(|&c| c > 180), "{centre:?}");
        assert_eq!(out.rgb.pixel(0, 0), [0, 0, 0]);
    }

    #[test]
    fn a_relaxed_step_past_the_end_of_the_interval_does_not_skip_a_surface() {
        // A 4 mm sphere 20 mm up the z axis, seen along a ray 0.15 rad off it: the trace starts
        // at the box face (t = 16.18 mm, 0.67 mm from the sphere), whose relaxed step ends at
        // 17.26 mm, past both the surface (17.117 mm) and the end of the interval (17.2 mm).
        let (c, rho, a) = (0.020, 0.004, 0.15f64);
        let pose = Isometry3::translation(0.0, 0.0, c);
        let body = Body::new(0, &Indenter::Sphere { radius_m: rho }, &pose).unwrap();
        let d = Vector3::new(a.sin(), 0.0, a.cos());
        let expected = c * a.cos() - (rho * rho - (c * a.sin()).powi(2)).sqrt();
        let hit = body.trace(&d, 0.0172).unwrap().expect("the surface lies before the end");
        assert!((hit - expected).abs() < 2e-6, "{hit} vs {expected}");
        assert_eq!(body.trace(&d, 0.0170).unwrap(), None, "the surface lies past the end");
    }

    #[test]
    fn a_body_grazing_the_gel_leaves_it_undeformed() {
        // Overlaps below the tracing tolerance give no contact pixel; this once panicked.
        let calib = Calibration::densetact_default();
        let opts = RenderOptions { depth_noise_m: 0.0, ..Default::default() };
        for depth_m in [0.0, 2e-7, 8e-7] {
            let out = render_sphere(&calib, 0.004, depth_m, &opts).unwrap();
            assert!(same_depth(&out.depth, &calib.reference_depth()), "depth {depth_m}");
        }
        let pressed = render_sphere(&calib, 0.004, 5e-6, &opts).unwrap();
        assert!(!same_depth(&pressed.depth, &calib.reference_depth()));
    }

    #[test]
    fn noise_is_seeded() {
        let calib = Calibration::densetact_default();
        let a = render_sphere(&calib, 0.004, 0.001, &RenderOptions { seed: 3, ..Default::default() }).unwrap();
        let b = render_sphere(&calib, 0.004, 0.001, &RenderOptions { seed: 3, ..Default::default() }).unwrap();
        let c = render_sphere(&calib, 0.004, 0.001, &RenderOptions { seed: 4, ..Default::default() }).unwrap();
        assert!(same_depth(&a.depth, &b.depth) && a.rgb == b.rgb && a.mask == b.mask);
        assert_ne!(a.rgb, c.rgb);
        assert!(same_depth(&a.depth, &c.depth));
    }

    /// Random catalogue objects around the gel, many of them straddling the edge of the
    /// field of view or lying behind it, where the box silhouette cannot be projected.
    fn scattered_bodies(count: usize, seed: u64) -> Vec<Body> {
        use rand::{Rng, SeedableRng};
        use std::f64::consts::TAU;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let calib = Calibration::densetact_default();
        (0..count)
            .map(|i| {
                let label = rng.random_range(1..=20u8);
                let bound = objects::object(label).unwrap().bounding_radius_m();
                let polar = rng.random_range(0.6..1.0) * calib.edge_polar_rad() * 1.4;
                let azimuth = rng.random_range(0.0..TAU);
                let dist = calib.radius_m() + rng.random_range(-0.4..0.9) * bound;
                let centre = Vector3::new(polar.sin() * azimuth.cos(), polar.sin() * azimuth.sin(), polar.cos()) * dist;
                let axis = Vector3::new(rng.random(), rng.random(), rng.random()) * TAU;
                let pose = Isometry3::new(centre, axis);
                Body::new(i, &Indenter::Object(label), &pose).unwrap()
            })
            .collect()
    }

    #[test]
    fn footprints_hold_every_pixel_a_body_meets() {
        let calib = Calibration::densetact_default();
        let renderer = TactileRenderer::new(&calib);
        let t_max = calib.radius_m() + TRACE_ABOVE_M;
        let (mut seen, mut by_cone, mut culled) = (0, 0, 0);
        for body in scattered_bodies(40, 7) {
            let rect = renderer.footprint_within(&body, 0.0, t_max);
            if rect.is_none() {
                culled += 1;
            }
            let from_cone = renderer.footprint(&body, 0.0).is_none();
            let mut hits = 0;
            for v in (0..renderer.height).step_by(2) {
                for u in (0..renderer.width).step_by(2) {
                    let i = v * renderer.width + u;
                    if !renderer.inside(i) || !matches!(body.trace(&renderer.dirs[i], t_max), Ok(Some(_)) | Err(())) {
                        continue;
                    }
                    hits += 1;
                    let r = rect.unwrap_or_else(|| panic!("culled body {} meets pixel ({u}, {v})", body.shape.name()));
                    assert!((r.u0..r.u1).contains(&u) && (r.v0..r.v1).contains(&v), "pixel ({u}, {v}) outside {r:?}");
                }
            }
            seen += usize::from(hits > 0);
            by_cone += usize::from(hits > 0 && from_cone);
        }
        // The scene must exercise each path: bodies seen, seen through the cone, and culled.
        assert!(seen >= 8 && by_cone >= 3 && culled >= 3, "seen {seen}, through the cone {by_cone}, culled {culled}");
    }

    #[test]
    fn render_visible_leaves_out_a_press_the_camera_cannot_see() {
        let calib = Calibration::densetact_default();
        let renderer = TactileRenderer::new(&calib);
        let opts = RenderOptions { seed: 5, ..Default::default() };
        let apex = (Indenter::Sphere { radius_m: 0.004 }, sphere_pose(&calib, 0.004, 0.001));
        let edge = calib.edge_polar_rad();
        let rim_dir = Vector3::new(edge.sin(), 0.0, edge.cos());
        let rim = (
            Indenter::Sphere { radius_m: 0.004 },
            Isometry3::from_parts((rim_dir * 0.0185).into(), Default::default()),
        );
        assert!(matches!(renderer.render(&[apex, rim], &opts), Err(RenderError::PoseOutsideSensor { index: 1, .. })));
        let (both, left_out) = renderer.render_visible(&[rim, apex], &opts).unwrap();
        assert!(matches!(left_out[..], [RenderError::PoseOutsideSensor { index: 0, .. }]), "{left_out:?}");
        let alone = renderer.render(&[apex], &opts).unwrap();
        assert!(same_depth(&both.depth, &alone.depth) && both.rgb == alone.rgb);
        assert!(both.mask.iter().all(|&m| m == 0 || m == 2) && both.mask.contains(&2), "mask indexes the input");
    }

    #[test]
    fn press_frames_face_each_other() {
        let (r, l) = press_tip_poses(0.04);
        let zr = r.rotation * Vector3::z();
        let zl = l.rotation * Vector3::z();
        assert!((zr + zl).norm() < 1e-12);
        assert!(((l.translation.vector - r.translation.vector).normalize() - zr).norm() < 1e-12);
    }
}
