//! Tactile dataset generation: the paper's collection protocol (§III-E.1) in simulation.
//!
//! Each press puts the object on the right (lower) sensor and presses the left one onto it,
//! recording both sensors' RGB and depth at `frames_per_press` indentations from the first at
//! which perception sees the object on both sensors to a random final depth. The paper captured
//! its frames "once the object became discernible"; a frame at perception's 3 mm threshold
//! itself holds no point deformed by more than 3 mm, so it shows perception nothing, which is
//! label 22's "nothing detected", not the object's label. Classes:
//!
//! - 1–20: one catalogue object, lying on the sensor at a random yaw, small tilt and offset;
//! - 21: two screws side by side, from the limited set of pairings in [`SCREW_PAIRINGS`]
//!   (the paper, too, recorded only some of the n(n−1)/2 pairs);
//! - 22: a plane (a 0.5 m-radius indenter, flat across the gel) or nothing at all, half each.
//!
//! Every random choice comes from the press's own seed, derived from the dataset seed and the
//! press index, so a resumed run renders exactly what an uninterrupted one would.

use crate::objects::{Geometry, object};
use crate::tactile::{
    Indenter, PlacedObject, RenderError, RenderOptions, TactileRender, press_to_depth, render, render_indenters,
    sphere_pose,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pinch_core::dataset::{DatasetError, DatasetLayout, FORMAT, Manifest, PressEntry, PressMeta};
use pinch_tactile::sensor::{Calibration, SensorError, deepest_deformation_m, write_depth_png_um, write_rgb_png};
use pinch_tactile::{Perceiver, PerceptionConfig, PerceptionError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use thiserror::Error;

/// The two-screw pairings of label 21: same-head and mixed-head pairs of the demo's screws.
pub const SCREW_PAIRINGS: [(u8, u8); 7] = [(1, 3), (1, 5), (3, 6), (5, 7), (6, 8), (1, 1), (3, 3)];

pub use pinch_core::dataset::{PLANE_LABEL, TWO_SCREWS_LABEL};

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSpec {
    pub presses_per_class: usize,
    pub frames_per_press: usize,
    pub seed: u64,
    /// Class labels to include (default 1–22).
    pub labels: Vec<u8>,
    /// Final indentation range, metres.
    pub final_depth_m: (f64, f64),
    /// Largest in-plane offset of the object from the sensor apex, metres.
    pub max_offset_m: f64,
}

impl Default for DatasetSpec {
    fn default() -> Self {
        Self {
            presses_per_class: 10,
            frames_per_press: 50,
            seed: 0,
            labels: (1..=22).collect(),
            final_depth_m: (0.005, 0.008),
            max_offset_m: 0.004,
        }
    }
}

#[derive(Debug, Error)]
pub enum DatasetGenError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Render(#[from] RenderError),
    #[error(transparent)]
    Sensor(#[from] SensorError),
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    /// Perception found no contact on both sensors at any indentation up to the final one.
    #[error("perception sees no contact on both sensors up to the final indentation of {:.2} mm", depth_m * 1e3)]
    NotDiscernible { depth_m: f64 },
    #[error("{path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("invalid dataset spec: {0}")]
    Spec(String),
    #[error("{path} holds a dataset of another spec ({detail}); choose another folder or the same flags")]
    Mismatch { path: String, detail: String },
}

/// One planned press.
#[derive(Debug, Clone, PartialEq)]
pub struct PressPlan {
    pub id: String,
    pub label: u8,
    pub seed: u64,
}

/// The presses of a spec, in order; ids encode label and index.
pub fn plan_presses(spec: &DatasetSpec) -> Vec<PressPlan> {
    let mut plans = Vec::new();
    for &label in &spec.labels {
        for k in 0..spec.presses_per_class {
            let seed = spec.seed ^ (u64::from(label) << 32 | k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            plans.push(PressPlan { id: format!("l{label:02}_{k:04}"), label, seed });
        }
    }
    plans
}

/// What an indentation frame renders: objects, a plane, or nothing.
enum Contents {
    Objects(Vec<PlacedObject>),
    Plane,
    Nothing,
}

fn random_pose(rng: &mut ChaCha8Rng, spec: &DatasetSpec, y_offset_m: f64) -> Isometry3<f64> {
    let r = spec.max_offset_m * rng.random::<f64>().sqrt();
    let phi = rng.random_range(0.0..std::f64::consts::TAU);
    let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(0.0..std::f64::consts::TAU));
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), rng.random_range(-0.15..0.15));
    let offset = yaw * Vector3::new(0.0, y_offset_m, 0.0) + Vector3::new(r * phi.cos(), r * phi.sin(), 0.03);
    Isometry3::from_parts(Translation3::from(offset), yaw * tilt)
}

/// Half the width of a screw lying on its side (head radius), for placing two side by side.
fn lying_half_width(label: u8) -> Result<f64, DatasetGenError> {
    let o = object(label).map_err(|e| DatasetGenError::Spec(e.to_string()))?;
    Ok(match o.geometry {
        Geometry::PanHeadScrew { head_diameter_m, .. } => 0.5 * head_diameter_m,
        _ => o.bounding_radius_m(),
    })
}

fn contents(
    plan: &PressPlan,
    spec: &DatasetSpec,
    rng: &mut ChaCha8Rng,
) -> Result<(Contents, Vec<u8>), DatasetGenError> {
    Ok(match plan.label {
        PLANE_LABEL if rng.random_bool(0.5) => (Contents::Plane, vec![0]),
        PLANE_LABEL => (Contents::Nothing, vec![]),
        TWO_SCREWS_LABEL => {
            let (a, b) = SCREW_PAIRINGS[rng.random_range(0..SCREW_PAIRINGS.len())];
            let gap = rng.random_range(0.0025..0.005);
            let (wa, wb) = (lying_half_width(a)?, lying_half_width(b)?);
            let centre_shift = 0.5 * (wa - wb);
            let mut first = random_pose(rng, spec, centre_shift + 0.5 * gap + wb);
            let mut second = first;
            // The second screw beside the first, along the first's y, parallel or reversed.
            second.translation.vector -= first.rotation * Vector3::new(0.0, wa + wb + gap, 0.0);
            if rng.random_bool(0.5) {
                second.rotation *= UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
            }
            first.translation.z = 0.03;
            (
                Contents::Objects(vec![
                    PlacedObject { label: a, pose_tip: first },
                    PlacedObject { label: b, pose_tip: second },
                ]),
                vec![a, b],
            )
        }
        label => (Contents::Objects(vec![PlacedObject { label, pose_tip: random_pose(rng, spec, 0.0) }]), vec![label]),
    })
}

/// The left fingertip in the right fingertip's frame at centre separation `s`: facing it.
fn left_in_right(separation_m: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, separation_m),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// Both sensors' frames with every object indenting each gel by `depth_m`.
fn render_frame(
    calib: &Calibration,
    what: &Contents,
    depth_m: f64,
    opts: &RenderOptions,
) -> Result<(TactileRender, TactileRender), DatasetGenError> {
    let left_opts = RenderOptions { seed: opts.seed ^ 0x5555_5555, ..*opts };
    match what {
        Contents::Nothing => Ok((render(calib, &[], opts)?, render(calib, &[], &left_opts)?)),
        Contents::Plane => {
            let plane = [(Indenter::Sphere { radius_m: 0.5 }, sphere_pose(calib, 0.5, depth_m))];
            Ok((render_indenters(calib, &plane, opts)?, render_indenters(calib, &plane, &left_opts)?))
        }
        Contents::Objects(objects) => {
            let on_right = press_to_depth(calib, objects, depth_m)?;
            // Lower the left sensor from far above until it indents by the same depth: moving
            // the objects towards it in its own frame by e is the sensor moving down by e.
            // 47 mm between the hemisphere centres: clear of the tallest object (a 12.5 mm screw head)
            // and within the renderer's 50 mm reach along the pixel rays.
            let far = 0.047;
            let in_left = |s: f64| -> Vec<PlacedObject> {
                let inv = left_in_right(s).inverse();
                on_right.iter().map(|o| PlacedObject { label: o.label, pose_tip: inv * o.pose_tip }).collect()
            };
            let start = in_left(far);
            let pressed = press_to_depth(calib, &start, depth_m)?;
            let moved = start[0].pose_tip.translation.z - pressed[0].pose_tip.translation.z;
            let left = in_left(far - moved);
            Ok((render(calib, &on_right, opts)?, render(calib, &left, &left_opts)?))
        }
    }
}

/// A pose is re-drawn at most this often when the renderer cannot press it to every depth (the
/// deepest overlap can jump past the target when a thin feature enters the pixel rays).
const POSE_DRAWS: usize = 20;

/// The first frame's indentation is searched in steps of this past perception's threshold.
const DISCERNIBLE_STEP_M: f64 = 1e-4;

/// Both sensors' frames at the shallowest indentation, in [`DISCERNIBLE_STEP_M`] steps past
/// perception's threshold, at which perception finds a contact on each; with its depth. An
/// empty sensor ([`Contents::Nothing`]) is rendered at the threshold, as before the search.
fn first_discernible_frame(
    calib: &Calibration,
    perceiver: &Perceiver,
    what: &Contents,
    final_depth_m: f64,
    opts: &RenderOptions,
) -> Result<(f64, (TactileRender, TactileRender)), DatasetGenError> {
    // `generate` refuses final depths at or below the threshold.
    let threshold_m = perceiver.config().deformation_threshold_m;
    if matches!(what, Contents::Nothing) {
        return Ok((threshold_m, render_frame(calib, what, threshold_m, opts)?));
    }
    let seen = |frame: &TactileRender| perceiver.perceive_depth(&frame.depth).map(|p| !p.clusters.is_empty());
    let steps = ((final_depth_m - threshold_m) / DISCERNIBLE_STEP_M).ceil() as usize;
    for step in 1..=steps {
        let depth_m = (threshold_m + step as f64 * DISCERNIBLE_STEP_M).min(final_depth_m);
        let frames = render_frame(calib, what, depth_m, opts)?;
        if seen(&frames.0)? && seen(&frames.1)? {
            return Ok((depth_m, frames));
        }
    }
    Err(DatasetGenError::NotDiscernible { depth_m: final_depth_m })
}

/// Renders and writes one press; its `press.json` last.
fn generate_press(
    layout: &DatasetLayout,
    calib: &Calibration,
    perceiver: &Perceiver,
    plan: &PressPlan,
    spec: &DatasetSpec,
) -> Result<PressEntry, DatasetGenError> {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed);
    let dir = layout.press_dir(&plan.id);
    std::fs::create_dir_all(&dir).map_err(|source| DatasetGenError::Io { path: dir.display().to_string(), source })?;
    let mut draw = 0;
    loop {
        match render_press_frames(layout, calib, perceiver, plan, spec, &mut rng) {
            Err(
                DatasetGenError::Render(RenderError::PoseOutsideSensor { .. }) | DatasetGenError::NotDiscernible { .. },
            ) if draw + 1 < POSE_DRAWS => draw += 1,
            Err(e) => return Err(e),
            Ok(meta) => {
                layout.finish_press(&meta)?;
                return Ok(PressEntry { id: plan.id.clone(), label: plan.label, frames: meta.frames });
            }
        }
    }
}

/// Draws the press's contents and writes every frame; returns the metadata to finish it with.
fn render_press_frames(
    layout: &DatasetLayout,
    calib: &Calibration,
    perceiver: &Perceiver,
    plan: &PressPlan,
    spec: &DatasetSpec,
    rng: &mut ChaCha8Rng,
) -> Result<PressMeta, DatasetGenError> {
    let (what, object_labels) = contents(plan, spec, rng)?;
    let final_depth = rng.random_range(spec.final_depth_m.0..=spec.final_depth_m.1);
    let opts = |k: usize| RenderOptions { seed: plan.seed.wrapping_add(k as u64), ..RenderOptions::default() };
    let (first_depth, first_frames) = first_discernible_frame(calib, perceiver, &what, final_depth, &opts(0))?;
    let mut first_frames = Some(first_frames);
    let n = spec.frames_per_press;
    let depths: Vec<f64> =
        (0..n).map(|k| first_depth + (final_depth - first_depth) * k as f64 / (n.max(2) - 1) as f64).collect();
    for (k, depth) in depths.iter().enumerate() {
        let (right, left) = match first_frames.take() {
            Some(frames) => frames,
            None => render_frame(calib, &what, *depth, &opts(k))?,
        };
        for (sensor, frame) in [("right", &right), ("left", &left)] {
            write_rgb_png(&layout.rgb(&plan.id, sensor, k), &frame.rgb)?;
            write_depth_png_um(&layout.depth(&plan.id, sensor, k), &frame.depth)?;
        }
    }
    Ok(PressMeta {
        id: plan.id.clone(),
        label: plan.label,
        object_labels,
        frames: n,
        press_depths_m: depths,
        seed: plan.seed,
    })
}

/// Writes the dataset's `calibration.toml`, which its manifest names.
fn write_calibration(dir: &Path, calib: &Calibration) -> Result<(), DatasetGenError> {
    let path = dir.join("calibration.toml");
    pinch_core::fs::write_atomic(&path, calib.to_toml_string().as_bytes())
        .map_err(|source| DatasetGenError::Io { path: path.display().to_string(), source })
}

/// What a generation run did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GenerateSummary {
    pub presses: usize,
    /// Presses found complete and not rendered again.
    pub reused: usize,
}

fn provenance(spec: &DatasetSpec) -> Vec<(String, String)> {
    vec![
        ("generator".into(), "pinch-sim dataset".into()),
        ("seed".into(), spec.seed.to_string()),
        ("presses_per_class".into(), spec.presses_per_class.to_string()),
        ("frames_per_press".into(), spec.frames_per_press.to_string()),
        ("labels".into(), format!("{:?}", spec.labels)),
        ("final_depth_m".into(), format!("{:?}", spec.final_depth_m)),
        ("max_offset_m".into(), spec.max_offset_m.to_string()),
        ("first_frame".into(), "discernible on both sensors".into()),
    ]
}

/// The most frames one press may record (the paper records 50), and presses one class may have:
/// bounds on what a mistyped count makes the generator plan and allocate.
pub const MAX_FRAMES_PER_PRESS: usize = 10_000;
pub const MAX_PRESSES_PER_CLASS: usize = 100_000;

/// Refuses a spec that would plan nothing, too much, an unknown or repeated label, or a final
/// indentation that perception's `threshold` m would never see past, before anything is written.
fn check_spec(spec: &DatasetSpec, threshold: f64) -> Result<(), DatasetGenError> {
    if spec.frames_per_press == 0 || spec.presses_per_class == 0 || spec.labels.is_empty() {
        return Err(DatasetGenError::Spec(
            "presses per class, frames per press and the label list must be non-empty".into(),
        ));
    }
    if spec.frames_per_press > MAX_FRAMES_PER_PRESS || spec.presses_per_class > MAX_PRESSES_PER_CLASS {
        return Err(DatasetGenError::Spec(format!(
            "{} frames per press and {} presses per class; at most {MAX_FRAMES_PER_PRESS} and {MAX_PRESSES_PER_CLASS}",
            spec.frames_per_press, spec.presses_per_class
        )));
    }
    if let Some(bad) = spec.labels.iter().find(|l| !(1..=22).contains(*l)) {
        return Err(DatasetGenError::Spec(format!("label {bad} is not a class (1–22)")));
    }
    if let Some((i, twice)) = spec.labels.iter().enumerate().find(|(i, l)| spec.labels[..*i].contains(l)) {
        return Err(DatasetGenError::Spec(format!("label {twice} is listed twice (again at position {})", i + 1)));
    }
    let (shallowest, deepest) = spec.final_depth_m;
    if !(shallowest.is_finite() && deepest.is_finite() && threshold < shallowest && shallowest <= deepest) {
        return Err(DatasetGenError::Spec(format!(
            "final indentations {shallowest}..{deepest} m must be ordered and deeper than perception's {threshold} m threshold"
        )));
    }
    Ok(())
}

/// Generates (or resumes) a dataset in `out`. `progress(done, total)` is called after each
/// press. The manifest is rewritten after every press, so it always lists what is complete.
pub fn generate(
    out: &Path,
    calib: &Calibration,
    spec: &DatasetSpec,
    mut progress: impl FnMut(usize, usize),
) -> Result<GenerateSummary, DatasetGenError> {
    let perception = PerceptionConfig::default();
    check_spec(spec, perception.deformation_threshold_m)?;
    let perceiver = Perceiver::new(calib, perception)?;
    let layout = DatasetLayout::new(out);
    std::fs::create_dir_all(out).map_err(|source| DatasetGenError::Io { path: out.display().to_string(), source })?;
    if layout.manifest().exists() {
        let existing = layout.read_manifest()?;
        if existing.provenance != provenance(spec) {
            return Err(DatasetGenError::Mismatch {
                path: out.display().to_string(),
                detail: format!("{:?}", existing.provenance),
            });
        }
    }
    write_calibration(out, calib)?;
    let plans = plan_presses(spec);
    let mut manifest = Manifest {
        format: FORMAT.into(),
        calibration: "calibration.toml".into(),
        sensors: vec!["right".into(), "left".into()],
        presses: vec![],
        provenance: provenance(spec),
    };
    let mut reused = 0;
    for (i, plan) in plans.iter().enumerate() {
        let entry = match layout.read_press(&plan.id) {
            Ok(meta) if meta.frames == spec.frames_per_press && meta.seed == plan.seed => {
                reused += 1;
                PressEntry { id: meta.id, label: meta.label, frames: meta.frames }
            }
            _ => generate_press(&layout, calib, &perceiver, plan, spec)?,
        };
        manifest.presses.push(entry);
        layout.write_manifest(&manifest)?;
        progress(i + 1, plans.len());
    }
    Ok(GenerateSummary { presses: plans.len(), reused })
}

/// Writes frames captured one press at a time, such as the end frames of in-hand trials
/// ([`crate::world::run_inhand_trials`]), as a new dataset in DESIGN.md's layout: one frame per
/// sensor and press, labelled by the one object held. The manifest is written by
/// [`Self::finish`] only, so a folder whose writing stopped midway never loads as a dataset;
/// inside [`pinch_core::fs::build_folder`] the result is a whole dataset or no folder at all.
pub struct CapturedPressWriter {
    layout: DatasetLayout,
    reference: pinch_core::RadialDepth,
    presses: Vec<PressEntry>,
}

impl CapturedPressWriter {
    /// Starts a dataset in `dir` (an empty folder) of frames taken with `calib`.
    pub fn create(dir: &Path, calib: &Calibration) -> Result<Self, DatasetGenError> {
        write_calibration(dir, calib)?;
        Ok(Self { layout: DatasetLayout::new(dir), reference: calib.reference_depth(), presses: Vec::new() })
    }

    /// Adds one press: the right and left frames of `object_label` held alone.
    pub fn add(
        &mut self,
        id: &str,
        object_label: u8,
        seed: u64,
        frames: &[TactileRender; 2],
    ) -> Result<(), DatasetGenError> {
        if self.presses.iter().any(|p| p.id == id) {
            return Err(DatasetGenError::Spec(format!("press id `{id}` is used twice")));
        }
        let dir = self.layout.press_dir(id);
        std::fs::create_dir_all(&dir)
            .map_err(|source| DatasetGenError::Io { path: dir.display().to_string(), source })?;
        let mut indentation_m = 0.0f64;
        for (sensor, frame) in ["right", "left"].into_iter().zip(frames) {
            write_rgb_png(&self.layout.rgb(id, sensor, 0), &frame.rgb)?;
            write_depth_png_um(&self.layout.depth(id, sensor, 0), &frame.depth)?;
            indentation_m = indentation_m.max(deepest_deformation_m(&frame.depth, &self.reference)?);
        }
        let meta = PressMeta {
            id: id.to_owned(),
            label: object_label,
            object_labels: vec![object_label],
            frames: 1,
            press_depths_m: vec![indentation_m],
            seed,
        };
        self.layout.finish_press(&meta)?;
        self.presses.push(PressEntry { id: meta.id, label: meta.label, frames: 1 });
        Ok(())
    }

    pub fn presses(&self) -> usize {
        self.presses.len()
    }

    /// Writes the manifest, with `provenance` (what made the frames), and returns the press count.
    pub fn finish(self, provenance: Vec<(String, String)>) -> Result<usize, DatasetGenError> {
        let count = self.presses.len();
        self.layout.write_manifest(&Manifest {
            format: FORMAT.into(),
            calibration: "calibration.toml".into(),
            sensors: vec!["right".into(), "left".into()],
            presses: self.presses,
            provenance,
        })?;
        Ok(count)
    }
}
