//! The in-hand orientation controller of the paper, §III-D (DESIGN.md, "In-hand controller").
//!
//! State x = (ᴳy, ᴳθx, ᴳθz) of the right fingertip in the gripper frame `G`. With J the rows
//! (v_y, ω_x, ω_z) of the right finger's 6×4 geometric Jacobian:
//!
//! ```text
//! J† = (JᵀJ + λ²I)⁻¹ Jᵀ                         damped pseudo-inverse
//! q̇  = J† v_des + N f_pen,  f_pen = −C (q − q_mid),  N = I − J⁺J (see below)
//! a  = p_ft,L − p_ft,R,   b = p_obj,R − p_ft,R,   θ_ab = ∠(a, b)
//! v_des = (K_p / Δt) ⊙ (C_y − λ_def,  v̂_x θ_ab,  v̂_z θ_ab),   v̂ = (b × a) / |b × a|
//! q_target = q + q̇ Δt   (clamped to the joint limits), left finger = right finger
//! ```
//!
//! Three deliberate readings of the paper:
//! - The null-space projector is built from the exact (SVD) pseudo-inverse J⁺, not the damped
//!   J†: with J† the penalty leaks into the task rows (see [`null_space_projector`]).
//! - The paper writes v̂_rot = (b × a)/(|a||b|), whose length is sin θ_ab, so the commanded rate
//!   falls as θ_ab·sin θ_ab and the loop converges only like 1/k near the goal. The hat denotes a
//!   unit axis, so by default we normalise it (`unit_rotation_axis = true`), which gives the
//!   exponential convergence θ_{k+1} ≈ (1 − K_p) θ_k.
//! - "The other finger gets the same value": with `assets/gripper.urdf`'s mirrored left finger,
//!   equal joint values are the mirror-image pose, so the left target equals the right one.
//!
//! Beyond the paper (its future work: the second fingertip's sensor for a more stable grasp),
//! [`InHandController::step_sensed_by`] runs the same law on the left fingertip's measurement,
//! reflected through the mirror plane, for when the right one sees no contact.
//!
//! Also beyond the paper, the loop runs at the sensor's 30 Hz by default, with per-step gains
//! scaled to the paper's correction per second (see [`InHandConfig::dt_s`]).
//!
//! And `view_edge_rad` (measured below with the 10 Hz loop) stops the rolling once the contact
//! estimate is that far from the sensing gel's apex. θ_ab does not change when a fingertip turns about its own
//! centre while the object stays put (a, b and p_obj turn together), so the commanded ω only
//! centres the object through the rolling and the tip translation it causes. In the physics
//! world (`pinch sim inhand --trials 60 --seed 2`, screws 3, 6, 8 pinched up to 6 mm off
//! centre) 6 of 60 starts were lost that way: θ_ab stalled at 11–20° while the fingertips
//! turned under a screw that stayed where it was, the contact walked from 20° off the apex to
//! 45–61°, and perception lost it, the screw still pressed into the gel. Stopping at 40° lost
//! none and stopped 9 starts at the edge (51 converged instead of 54: three that would have
//! come back); 35°: 0 lost, 11 stopped; 45°: 2 lost, 7 stopped; 50°: 3 lost, 6 stopped (seed
//! 3: 4 lost without it; at 40° none, with 49 converged instead of 56). The pipeline classifies
//! an object stopped at the edge as held, as it does after `max_steps`. It stays off by default:
//! in `pinch demo --attempts 30` (seeds 0 and 2, `[inhand] view_edge_rad = 0.698`) it cut the
//! objects lost in control from 5 to 1, but a grasp out of the pile often leaves the contact
//! 30–40° off the apex, so 20 of 60 attempts stopped after 1–3 steps, and the classifier named
//! only 2 of the 10 single objects stopped uncentred; success 19 of 60 (both fingertips)
//! against 21 without it, 16 against 13 on the right fingertip alone.

use nalgebra::{Matrix3x4, Matrix4, Point3, SMatrix, Vector3, Vector4};
use pinch_core::{DeviceError, GripperJoints};
use pinch_kinematics::{FINGER_DOF, GripperModel, KinematicsError, Side, split_fingers};
use serde::{Deserialize, Serialize};
use std::path::Path;
use thiserror::Error;

/// Every constant of the controller. Defaults are documented per field.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InHandConfig {
    /// Diagonal of K_p for (y, θx, θz): the fraction of each error corrected per step. Default
    /// (0.33, 0.112, 0.112): per step of [`Self::dt_s`], the correction that (0.7, 0.3, 0.3) made
    /// per 0.1 s step, 1 − (1 − k)^(1/3). (0.7, 0.3, 0.3) was chosen at 10 Hz on the
    /// rolling-contact model (`pinch control simulate`: 500 of 500 starts converge, median 13
    /// steps, deformation within 0.26 mm of C_y); the default converges 500 of 500, median 34
    /// steps (1.1 s against 1.3 s), within 0.39 mm.
    pub kp: [f64; 3],
    /// Control period Δt, seconds. Default 1/30 s, the DenseTact camera's frame rate: pinch's
    /// perception takes under 2 ms a frame, so the loop runs at the sensor's rate instead of the
    /// paper's 10–13 Hz, which its Python perception set. Against the 10 Hz loop (`kp = [0.7,
    /// 0.3, 0.3]`, `dt_s = 0.1`, `max_steps = 200`, `max_joint_step_rad = 0.1`), `pinch demo
    /// --attempts 100 --seed 0` sorted 31 right against 20 and lost 14 of 92 objects in control
    /// against 16 of 84; `--attempts 60 --seed 1` sorted 17 against 14 and lost 9 of 51 against
    /// 13 of 51. Those gains are within the run-to-run spread: with `dt_s = 0.0333` instead of
    /// exactly 1/30 the same seed-0 run sorted 25 right of its first 75 attempts, the default 15.
    pub dt_s: f64,
    /// C_y: the deformation depth the grasp is held at, metres. Default 5 mm, above the 3 mm at
    /// which perception sees a contact and well inside the gel's 20 mm travel. In the simulated
    /// cell (`pinch demo --attempts 30`, both fingertips) a firmer hold cost more in
    /// classification than it saved in dropped objects: 6 mm succeeded in 20.0 % and 16.7 % on
    /// seeds 0 and 1 against 40.0 % and 56.7 % (seed 1: 6 objects lost in control against 5,
    /// 13 misclassified against 3), and 7 mm on seed 1 lost none but misclassified 16 (16.7 %).
    /// Rolling at 7 mm and then easing the y row alone back to 5 mm before classifying gave
    /// 43.3 % on both seeds; seed 1, rolling at 7 mm again, lost 5 objects (8 misclassified), so
    /// the 7 mm run's zero losses came with its own, diverged pile rather than with the hold.
    /// At 5 mm a screw held by its head leaves a dent that shows nothing of its length; at 8 mm
    /// it does, so `pinch demo` holds at 8 mm with a classifier trained on such views
    /// (`DEMO_HOLD_DEFORMATION_M`; models/README.md, "Stages 3 and 4"). This default stays 5 mm:
    /// on the rolling-contact model 8 mm converges 498 of 500 starts with the deformation
    /// within 2.26 mm of C_y, against 500 of 500 within 0.39 mm.
    pub target_deformation_m: f64,
    /// λ of the damped pseudo-inverse. Default 0.01 (rows are m/rad and rad/rad; the y row's
    /// singular value is ≈ 0.08 m in the grasp posture, so 0.01 only acts near singularities).
    pub damping: f64,
    /// C of the null-space penalty f_pen = −C (q − q_mid), 1/s. Default 1.0. (0 on `pinch demo
    /// --attempts 30 --seed 1`: 4 objects lost in control against 5, but 16.7 % success against
    /// 56.7 %, with 10 misclassified; the in-hand frames the shipped classifier was fine-tuned on
    /// were taken with the penalty on.)
    pub null_space_gain: f64,
    /// θ_ab below which the object counts as centred, radians. Default 1°.
    pub tolerance_rad: f64,
    /// The loop helper fails after this many steps. Default 600 (20 s at 30 Hz).
    pub max_steps: usize,
    /// Largest joint change per step, radians; a larger step is scaled down as a whole. Default
    /// 1/30 (1 rad/s, as 0.1 per 0.1 s step did).
    pub max_joint_step_rad: f64,
    /// Normalise v̂_rot to a unit axis (see the module docs). Default true.
    pub unit_rotation_axis: bool,
    /// Beyond the paper: a contact estimate farther than this from the sensing gel's apex ends
    /// the rolling, radians; the step holds the posture and sets [`InHandStep::at_view_edge`].
    /// None: roll on (the paper). See the module docs for why and what it measured.
    pub view_edge_rad: Option<f64>,
}

impl Default for InHandConfig {
    fn default() -> Self {
        Self {
            kp: [0.33, 0.112, 0.112],
            dt_s: 1.0 / 30.0,
            target_deformation_m: 0.005,
            damping: 0.01,
            null_space_gain: 1.0,
            tolerance_rad: 1f64.to_radians(),
            max_steps: 600,
            max_joint_step_rad: 1.0 / 30.0,
            unit_rotation_axis: true,
            view_edge_rad: None,
        }
    }
}

impl InHandConfig {
    /// Reads a TOML file; absent fields keep their defaults.
    pub fn from_toml_file(path: &Path) -> Result<Self, ControlError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ControlError::Config { origin: origin.clone(), detail: e.to_string() })?;
        Self::from_toml_str(&text, &origin)
    }

    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ControlError> {
        let config: Self =
            toml::from_str(text).map_err(|e| ControlError::Config { origin: origin.into(), detail: e.to_string() })?;
        config.validate().map_err(|detail| ControlError::Config { origin: origin.into(), detail })?;
        Ok(config)
    }

    /// Checks signs and ranges; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("`{name}` must be a positive number, got {v}")) }
        };
        let non_negative = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(format!("`{name}` must be ≥ 0, got {v}")) }
        };
        for (i, k) in self.kp.iter().enumerate() {
            if !(k.is_finite() && *k > 0.0 && *k <= 1.0) {
                return Err(format!("`kp[{i}]` must be in (0, 1] (fraction of the error corrected per step), got {k}"));
            }
        }
        positive("dt_s", self.dt_s)?;
        positive("target_deformation_m", self.target_deformation_m)?;
        non_negative("damping", self.damping)?;
        non_negative("null_space_gain", self.null_space_gain)?;
        positive("tolerance_rad", self.tolerance_rad)?;
        positive("max_joint_step_rad", self.max_joint_step_rad)?;
        if let Some(edge) = self.view_edge_rad
            && !(edge.is_finite() && edge > 0.0 && edge < std::f64::consts::FRAC_PI_2)
        {
            return Err(format!("`view_edge_rad` must be in (0, π/2), got {edge}"));
        }
        if self.max_steps == 0 {
            return Err("`max_steps` must be at least 1".into());
        }
        Ok(())
    }
}

/// What the right fingertip's perception reports about the held object.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ContactMeasurement {
    /// Contact estimate p_obj in the right fingertip frame `T_R`, metres (perception's mean of the
    /// least-deformed 30 % of the cluster).
    pub p_obj_tip_m: Point3<f64>,
    /// λ_def: the deformation depth of the detected object, metres.
    pub deformation_m: f64,
}

#[derive(Debug, Error)]
pub enum ControlError {
    #[error("controller config {origin}: {detail}")]
    Config { origin: String, detail: String },
    #[error("{what} is not finite ({value})")]
    NonFinite { what: &'static str, value: f64 },
    #[error("the object was lost: the fingertip sensor no longer sees a contact")]
    ObjectLost,
    #[error("no convergence after {steps} steps (θ_ab = {theta_deg:.2}°)")]
    StepLimit { steps: usize, theta_deg: f64 },
    #[error("the contact reached the edge of the sensor's view after {steps} steps (θ_ab = {theta_deg:.2}°)")]
    AtViewEdge { steps: usize, theta_deg: f64 },
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    #[error(transparent)]
    Device(#[from] DeviceError),
}

/// One controller step's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InHandStep {
    /// Position targets for all eight joints (left = right).
    pub targets: GripperJoints,
    /// θ_ab before this step, radians.
    pub theta_ab_rad: f64,
    /// C_y − λ_def before this step, metres.
    pub deformation_error_m: f64,
    /// θ_ab is within tolerance: the targets hold the current posture.
    pub converged: bool,
    /// A target was clamped to a joint limit.
    pub limit_touched: bool,
    /// The contact estimate lies beyond `view_edge_rad` from the gel's apex: the targets hold
    /// the current posture, and the caller should stop rolling.
    pub at_view_edge: bool,
}

/// The controller: a config and the gripper model it runs on.
#[derive(Debug, Clone)]
pub struct InHandController {
    config: InHandConfig,
    gripper: GripperModel,
}

impl InHandController {
    pub fn new(config: InHandConfig, gripper: GripperModel) -> Result<Self, ControlError> {
        config.validate().map_err(|detail| ControlError::Config { origin: "InHandConfig".into(), detail })?;
        Ok(Self { config, gripper })
    }

    pub fn config(&self) -> &InHandConfig {
        &self.config
    }

    pub fn gripper(&self) -> &GripperModel {
        &self.gripper
    }

    /// One step: joint state and the right sensor's measurement in, joint targets out. A missing
    /// measurement means the sensor lost the object.
    pub fn step(
        &self,
        q: &GripperJoints,
        measurement: Option<&ContactMeasurement>,
    ) -> Result<InHandStep, ControlError> {
        self.step_sensed_by(Side::Right, q, measurement)
    }

    /// One step led by the measurement of the `sensing` fingertip. The left fingertip's view is
    /// reflected through the gripper's mirror plane (G's y = 0, between the fingers), where it is
    /// the right fingertip's view of the mirrored grasp: the right chain at the left finger's
    /// joint values is that reflection (the URDF's fingers are mirror images), so the right
    /// finger's law runs on it unchanged and its targets, equal on both fingers, are the mirror
    /// image of the motion it asks for. The grasp is mirror-symmetric, so the step centres the
    /// object on the sensing fingertip, and through the symmetry on the other.
    pub fn step_sensed_by(
        &self,
        sensing: Side,
        q: &GripperJoints,
        measurement: Option<&ContactMeasurement>,
    ) -> Result<InHandStep, ControlError> {
        check_finite(q, measurement)?;
        let m = measurement.ok_or(ControlError::ObjectLost)?;
        let (q_right, q_left) = split_fingers(q);
        let q_sensing = if sensing == Side::Right { q_right } else { q_left };
        let (right_chain_at_sensing, jacobian) = self.gripper.finger_kinematics(Side::Right, &q_sensing)?;
        let left_tip = self.gripper.chain(Side::Left).forward(&q_left)?;
        let (tip_s, tip_o) = match sensing {
            Side::Right => (right_chain_at_sensing, left_tip),
            Side::Left => (left_tip, self.gripper.chain(Side::Right).forward(&q_right)?),
        };

        let p_s = tip_s.translation.vector;
        let reflect = |v: Vector3<f64>| if sensing == Side::Left { Vector3::new(v.x, -v.y, v.z) } else { v };
        let a = reflect(tip_o.translation.vector - p_s);
        let b = reflect((tip_s * m.p_obj_tip_m).coords - p_s);
        let theta = a.cross(&b).norm().atan2(a.dot(&b));
        let deformation_error = self.config.target_deformation_m - m.deformation_m;
        let converged = theta < self.config.tolerance_rad;
        let at_view_edge =
            !converged && self.config.view_edge_rad.is_some_and(|edge| off_apex_rad(&m.p_obj_tip_m) > edge);
        if converged || at_view_edge {
            return Ok(InHandStep {
                targets: mirrored(&q_sensing),
                theta_ab_rad: theta,
                deformation_error_m: deformation_error,
                converged,
                limit_touched: false,
                at_view_edge,
            });
        }
        let axis = self.rotation_axis(&a, &b);
        let k = self.config.kp;
        let v_des =
            Vector3::new(k[0] * deformation_error, k[1] * axis.x * theta, k[2] * axis.z * theta) / self.config.dt_s;

        let task = task_jacobian(&jacobian);
        let pinv = damped_pseudo_inverse(&task, self.config.damping);
        let q_vec = Vector4::from(q_sensing);
        let q_mid = Vector4::from(std::array::from_fn::<f64, 4, _>(|i| self.gripper.mid_range()[i]));
        let f_pen = -self.config.null_space_gain * (q_vec - q_mid);
        let q_dot = pinv * v_des + null_space_projector(&task) * f_pen;

        let (targets, limit_touched) = self.integrate(&q_sensing, &q_dot);
        Ok(InHandStep {
            targets: mirrored(&targets),
            theta_ab_rad: theta,
            deformation_error_m: deformation_error,
            converged: false,
            limit_touched,
            at_view_edge: false,
        })
    }

    fn rotation_axis(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
        let cross = b.cross(a);
        let scale = if self.config.unit_rotation_axis { cross.norm() } else { a.norm() * b.norm() };
        if scale > 0.0 { cross / scale } else { Vector3::zeros() }
    }

    /// q + q̇Δt, the step scaled down as a whole (keeping its direction, so the task rows stay in
    /// proportion) when a joint would move more than `max_joint_step_rad`, and each target
    /// clamped into the joint limits.
    fn integrate(&self, q: &[f64; FINGER_DOF], q_dot: &Vector4<f64>) -> ([f64; FINGER_DOF], bool) {
        let limits = self.gripper.finger_limits(Side::Right);
        let step = q_dot * self.config.dt_s;
        let largest = step.amax();
        let step = if largest > self.config.max_joint_step_rad {
            step * (self.config.max_joint_step_rad / largest)
        } else {
            step
        };
        let mut touched = false;
        let targets = std::array::from_fn(|i| {
            let delta = step[i];
            let (lo, hi) = limits[i];
            let target = q[i] + delta;
            touched |= target <= lo || target >= hi;
            target.clamp(lo, hi)
        });
        (targets, touched)
    }
}

/// The held object's extent along the line through both fingertip centres, metres (beyond the
/// paper: the object's size from proprioception and the two dents). It is the centres' distance
/// at the joint values `q` (forward kinematics), less two undeformed gel radii, plus each
/// fingertip's dent, `dents_m` = [right, left] (a fingertip whose perception finds no cluster
/// counts 0, so the figure is then short by less than perception's 3 mm threshold). Once the
/// in-hand controller has centred the contact on the apexes, it is the object's width on that
/// line: in simulation a #10-24 screw pinched across its head measures the head's 9.47 mm.
pub fn pinch_extent_m(
    gripper: &GripperModel,
    q: &GripperJoints,
    gel_radius_m: f64,
    dents_m: [f64; 2],
) -> Result<f64, ControlError> {
    check_finite(q, None)?;
    if let Some(v) = [gel_radius_m, dents_m[0], dents_m[1]].into_iter().find(|v| !v.is_finite()) {
        return Err(ControlError::NonFinite { what: "the gel radius or a dent", value: v });
    }
    let separation_m = gripper.fk(q)?.separation_m();
    Ok(separation_m - 2.0 * gel_radius_m + dents_m[0] + dents_m[1])
}

/// Angle of a point in a fingertip frame from the gel's apex (+z), radians.
pub fn off_apex_rad(p_tip: &Point3<f64>) -> f64 {
    p_tip.coords.xy().norm().atan2(p_tip.z)
}

/// Rows (v_y, ω_x, ω_z) of the 6×4 geometric Jacobian.
pub fn task_jacobian(jacobian: &SMatrix<f64, 6, 4>) -> Matrix3x4<f64> {
    Matrix3x4::from_rows(&[jacobian.row(1), jacobian.row(3), jacobian.row(5)])
}

/// J† = (JᵀJ + λ²I)⁻¹ Jᵀ. With λ > 0 the inverse always exists; with λ = 0 a rank-deficient J
/// falls back to nalgebra's SVD pseudo-inverse.
pub fn damped_pseudo_inverse(j: &Matrix3x4<f64>, damping: f64) -> SMatrix<f64, 4, 3> {
    let jt = j.transpose();
    let normal = jt * j + Matrix4::identity() * (damping * damping);
    match normal.cholesky() {
        Some(chol) => chol.solve(&jt),
        None => j.pseudo_inverse(1e-12).unwrap_or_else(|_| SMatrix::zeros()),
    }
}

/// I − J⁺J from the SVD of J (rank-aware, undamped): the exact projector onto J's null space.
///
/// The paper writes the projector with the damped J†; but I − J†J is then no projector and
/// leaks the penalty into the task by λ²(JJᵀ + λ²I)⁻¹J f_pen, which we measured as a steady
/// 0.3 mm deformation offset in the grasp posture. Damping the task term and projecting the
/// penalty exactly keeps both properties: finite near singularities, no leakage.
pub fn null_space_projector(j: &Matrix3x4<f64>) -> Matrix4<f64> {
    let svd = j.svd(false, true);
    let Some(v_t) = svd.v_t else { return Matrix4::identity() };
    let largest = svd.singular_values.max();
    let mut projector = Matrix4::identity();
    for (k, sigma) in svd.singular_values.iter().enumerate() {
        if *sigma > 1e-9 * largest.max(1e-300) {
            let v = v_t.row(k).transpose();
            projector -= v * v.transpose();
        }
    }
    projector
}

fn mirrored(finger: &[f64; FINGER_DOF]) -> GripperJoints {
    std::array::from_fn(|i| finger[i % FINGER_DOF])
}

fn check_finite(q: &GripperJoints, m: Option<&ContactMeasurement>) -> Result<(), ControlError> {
    if let Some(v) = q.iter().find(|v| !v.is_finite()) {
        return Err(ControlError::NonFinite { what: "a joint position", value: *v });
    }
    if let Some(m) = m {
        if let Some(v) = m.p_obj_tip_m.iter().find(|v| !v.is_finite()) {
            return Err(ControlError::NonFinite { what: "the contact estimate p_obj", value: *v });
        }
        if !m.deformation_m.is_finite() {
            return Err(ControlError::NonFinite { what: "the deformation depth", value: m.deformation_m });
        }
    }
    Ok(())
}

/// What the loop helper drives: joint readings, the right sensor, joint commands.
pub trait InHandPlant {
    fn joints(&mut self) -> Result<GripperJoints, DeviceError>;
    /// The right fingertip's contact measurement, `None` when it sees no contact.
    fn measure(&mut self) -> Result<Option<ContactMeasurement>, DeviceError>;
    fn command(&mut self, targets: &GripperJoints) -> Result<(), DeviceError>;
}

/// The record of a loop run.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct InHandRun {
    /// Steps taken until convergence (commands sent).
    pub steps: usize,
    /// θ_ab per step, radians.
    pub theta_ab_rad: Vec<f64>,
    /// Measured deformation per step, metres.
    pub deformation_m: Vec<f64>,
    /// A joint target was clamped at a limit during the run.
    pub limit_touched: bool,
}

impl InHandController {
    /// Runs steps until θ_ab is within tolerance; fails on `max_steps`, a lost object or a device
    /// error (the partial record is not returned then: the error says why).
    pub fn run<P: InHandPlant>(&self, plant: &mut P) -> Result<InHandRun, ControlError> {
        let mut run = InHandRun::default();
        loop {
            let q = plant.joints()?;
            let measurement = plant.measure()?;
            let step = self.step(&q, measurement.as_ref())?;
            run.theta_ab_rad.push(step.theta_ab_rad);
            run.deformation_m.push(measurement.map_or(f64::NAN, |m| m.deformation_m));
            if step.converged {
                return Ok(run);
            }
            if step.at_view_edge {
                return Err(ControlError::AtViewEdge { steps: run.steps, theta_deg: step.theta_ab_rad.to_degrees() });
            }
            if run.steps == self.config.max_steps {
                return Err(ControlError::StepLimit { steps: run.steps, theta_deg: step.theta_ab_rad.to_degrees() });
            }
            run.limit_touched |= step.limit_touched;
            plant.command(&step.targets)?;
            run.steps += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn controller() -> InHandController {
        InHandController::new(InHandConfig::default(), GripperModel::pinch().unwrap()).unwrap()
    }

    fn measurement(p: [f64; 3], depth: f64) -> ContactMeasurement {
        ContactMeasurement { p_obj_tip_m: Point3::from(p), deformation_m: depth }
    }

    #[test]
    fn pinch_extent_is_the_gap_between_the_undeformed_gels_plus_both_dents() {
        let g = GripperModel::pinch().unwrap();
        // Facing at 24 mm, two 15.5 mm gels dented 8 mm and 8.5 mm: 24 − 31 + 16.5 = 9.5 mm.
        let q = g.facing_posture(0.024).unwrap();
        let extent = pinch_extent_m(&g, &q, 0.0155, [0.008, 0.0085]).unwrap();
        assert!((extent - 0.0095).abs() < 1e-9, "{extent}");
        // Both fingers opened at joint 2: the centres move apart, and the extent with them.
        let mut opened = q;
        opened[1] += 0.05;
        opened[5] += 0.05;
        assert!(pinch_extent_m(&g, &opened, 0.0155, [0.008, 0.0085]).unwrap() > extent + 1e-3);
        let mut broken = q;
        broken[3] = f64::NAN;
        assert!(matches!(pinch_extent_m(&g, &broken, 0.0155, [0.0; 2]), Err(ControlError::NonFinite { .. })));
        assert!(matches!(pinch_extent_m(&g, &q, 0.0155, [f64::INFINITY, 0.0]), Err(ControlError::NonFinite { .. })));
    }

    #[test]
    fn centred_object_converges_and_holds_the_posture() {
        let c = controller();
        let q = c.gripper().facing_posture(0.026).unwrap();
        let step = c.step(&q, Some(&measurement([0.0, 0.0, 0.012], 0.005))).unwrap();
        assert!(step.converged && step.theta_ab_rad < 1e-9);
        assert_eq!(step.targets, q);
    }

    #[test]
    fn shallow_contact_squeezes_and_the_left_finger_mirrors() {
        let c = controller();
        let q = c.gripper().facing_posture(0.026).unwrap();
        let step = c.step(&q, Some(&measurement([0.0006, 0.0, 0.012], 0.0035))).unwrap();
        assert!(!step.converged);
        assert_eq!(step.targets[..4], step.targets[4..]);
        let before = c.gripper().fk(&q).unwrap();
        let after = c.gripper().fk(&step.targets).unwrap();
        let closing = after.right.translation.y - before.right.translation.y;
        // K_p,y of the 1.5 mm deformation error, towards the other finger.
        let expected = c.config().kp[0] * 0.0015;
        assert!((closing - expected).abs() < 1e-4, "right fingertip moved {closing} m in y, expected {expected}");
        assert!(after.left.translation.y < before.left.translation.y);
    }

    #[test]
    fn rotation_turns_the_object_direction_towards_the_other_finger() {
        let c = controller();
        let q = c.gripper().facing_posture(0.026).unwrap();
        // An object offset along the fingertip's x: the fingertip turns so that b swings towards a.
        let p = [0.004, 0.0, 0.0115];
        let step = c.step(&q, Some(&measurement(p, 0.005))).unwrap();
        let (before, after) = (c.gripper().fk(&q).unwrap(), c.gripper().fk(&step.targets).unwrap());
        let angle = |t: &pinch_kinematics::FingertipPoses| {
            let a = t.left.translation.vector - t.right.translation.vector;
            let b = t.right.rotation * Vector3::from(p);
            a.angle(&b)
        };
        let (theta0, theta1) = (angle(&before), angle(&after));
        assert!((theta0 - step.theta_ab_rad).abs() < 1e-12);
        // At least 80 % of the commanded correction, the fraction K_p,θ of θ_ab.
        let bound = theta0 * (1.0 - 0.8 * c.config().kp[1]);
        assert!(theta1 < bound, "θ_ab {theta0} → {theta1}, expected below {bound}");
    }

    #[test]
    fn the_left_fingertips_view_is_the_right_ones_view_of_the_mirrored_grasp() {
        let c = controller();
        let mut q = c.gripper().facing_posture(0.026).unwrap();
        q[FINGER_DOF] += 0.05;
        q[FINGER_DOF + 2] -= 0.04;
        // The mirror image of the grasp: the fingers swap joint values, points swap y's sign.
        let swapped: GripperJoints = std::array::from_fn(|i| q[(i + FINGER_DOF) % (2 * FINGER_DOF)]);
        let left_tip = c.gripper().chain(Side::Left).forward(&split_fingers(&q).1).unwrap();
        let right_tip_mirrored = c.gripper().chain(Side::Right).forward(&split_fingers(&swapped).0).unwrap();
        let contact = left_tip * Point3::new(0.003, -0.002, 0.0125);
        let contact_mirrored = Point3::new(contact.x, -contact.y, contact.z);
        let p_left = left_tip.inverse() * contact;
        let p_right = right_tip_mirrored.inverse() * contact_mirrored;

        let from_left = c.step_sensed_by(Side::Left, &q, Some(&measurement(p_left.coords.into(), 0.004))).unwrap();
        let from_right = c.step(&swapped, Some(&measurement(p_right.coords.into(), 0.004))).unwrap();
        assert!(from_left.theta_ab_rad > 5f64.to_radians(), "the test contact must be off centre");
        assert!((from_right.theta_ab_rad - from_left.theta_ab_rad).abs() < 1e-9);
        for (r, l) in from_right.targets.iter().zip(&from_left.targets) {
            assert!((r - l).abs() < 1e-9, "{:?} against {:?}", from_right.targets, from_left.targets);
        }
    }

    #[test]
    fn lost_object_and_non_finite_inputs_are_errors() {
        let c = controller();
        let q = c.gripper().facing_posture(0.026).unwrap();
        assert!(matches!(c.step(&q, None), Err(ControlError::ObjectLost)));
        let err = c.step(&q, Some(&measurement([f64::NAN, 0.0, 0.01], 0.004))).unwrap_err();
        assert!(err.to_string().contains("p_obj"), "{err}");
        let mut bad_q = q;
        bad_q[2] = f64::INFINITY;
        assert!(matches!(
            c.step(&bad_q, Some(&measurement([0.0, 0.0, 0.01], 0.004))),
            Err(ControlError::NonFinite { .. })
        ));
        assert!(c.step(&q, Some(&measurement([0.0, 0.0, 0.01], f64::NAN))).is_err());
    }

    #[test]
    fn a_contact_beyond_the_view_edge_stops_the_rolling_and_holds_the_posture() {
        let edge = 40f64.to_radians();
        let guarded = InHandController::new(
            InHandConfig { view_edge_rad: Some(edge), ..InHandConfig::default() },
            GripperModel::pinch().unwrap(),
        )
        .unwrap();
        let q = guarded.gripper().facing_posture(0.026).unwrap();
        let at = |deg: f64| {
            let r = 0.012;
            measurement([0.0, r * deg.to_radians().sin(), r * deg.to_radians().cos()], 0.005)
        };
        assert!((off_apex_rad(&at(45.0).p_obj_tip_m) - 45f64.to_radians()).abs() < 1e-12);
        let beyond = guarded.step(&q, Some(&at(45.0))).unwrap();
        assert!(beyond.at_view_edge && !beyond.converged, "{beyond:?}");
        assert_eq!(beyond.targets, q);
        let inside = guarded.step(&q, Some(&at(35.0))).unwrap();
        assert!(!inside.at_view_edge && inside.targets != q);
        // The paper's controller (no guard) rolls on at any angle.
        let paper = controller().step(&q, Some(&at(45.0))).unwrap();
        assert!(!paper.at_view_edge && paper.targets != q);
        assert!(
            InHandConfig::from_toml_str("view_edge_rad = 2.0", "edge.toml")
                .unwrap_err()
                .to_string()
                .contains("view_edge_rad")
        );
    }

    #[test]
    fn config_loads_from_toml_and_rejects_negative_gains() {
        let config =
            InHandConfig::from_toml_str("kp = [0.5, 0.2, 0.2]\ntarget_deformation_m = 0.006\n", "test.toml").unwrap();
        assert_eq!(config.kp, [0.5, 0.2, 0.2]);
        assert_eq!(config.dt_s, InHandConfig::default().dt_s);
        let err = InHandConfig::from_toml_str("null_space_gain = -1.0", "neg.toml").unwrap_err();
        assert!(err.to_string().contains("neg.toml") && err.to_string().contains("null_space_gain"), "{err}");
        let err = InHandConfig::from_toml_str("kp = [-0.5, 0.2, 0.2]", "kp.toml").unwrap_err();
        assert!(err.to_string().contains("kp[0]"), "{err}");
        assert!(InHandConfig::from_toml_str("gain = 3", "typo.toml").unwrap_err().to_string().contains("gain"));
        let missing = InHandConfig::from_toml_file(Path::new("/nonexistent/inhand.toml")).unwrap_err();
        assert!(missing.to_string().contains("/nonexistent/inhand.toml"));
        let bad = InHandConfig { dt_s: 0.0, ..InHandConfig::default() };
        assert!(InHandController::new(bad, GripperModel::pinch().unwrap()).is_err());
    }

    #[test]
    fn damping_keeps_near_singular_steps_finite() {
        // Joint 4 at +90° aligns its axis with joint 1's projection and the finger straight out
        // (q2 = q3 = 0) puts the tip on joint 2/3's plane: the task Jacobian loses rank.
        let c = controller();
        let gripper = c.gripper();
        let finger = [0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2 * 0.76];
        let (_, jacobian) = gripper.finger_kinematics(Side::Right, &finger).unwrap();
        let task = task_jacobian(&jacobian);
        let sigma = task.singular_values();
        let condition = sigma.max() / sigma.min();
        let pinv = damped_pseudo_inverse(&task, c.config().damping);
        assert!(pinv.iter().all(|v| v.is_finite()));
        // The damped inverse is bounded by 1/(2λ) whatever the conditioning.
        assert!(pinv.norm() <= 2.0 / (2.0 * c.config().damping), "‖J†‖ = {} (cond {condition:e})", pinv.norm());
        let q: GripperJoints = std::array::from_fn(|i| finger[i % 4]);
        let step = c.step(&q, Some(&measurement([0.005, 0.004, 0.010], 0.004))).unwrap();
        assert!(step.targets.iter().all(|v| v.is_finite()));
        assert!(gripper.within_limits(&step.targets, 0.0));
        let projector = null_space_projector(&task);
        assert!((projector * projector - projector).norm() < 1e-9, "N must be idempotent");
        assert!((task * projector).norm() < 1e-9, "N must project onto J's null space");
    }

    #[test]
    fn damped_inverse_with_zero_damping_is_the_pseudo_inverse() {
        let j = Matrix3x4::new(1.0, 0.0, 0.0, 2.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0);
        let ours = damped_pseudo_inverse(&j, 0.0);
        let reference = j.pseudo_inverse(1e-12).unwrap();
        assert!((ours - reference).norm() < 1e-9);
    }
}
