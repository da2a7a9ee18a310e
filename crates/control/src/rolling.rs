//! A kinematic rolling-contact model: a sphere pinched between the two fingertips.
//!
//! This is a plain kinematic model, not physics. It stands in for the gripper, the object and the
//! right fingertip's perception so that the in-hand controller can be tested and demonstrated
//! without the physics engine. Its assumptions:
//!
//! - Joints track their position targets exactly (the quasi-static regime of paper §III-D).
//! - The object is a rigid sphere of radius ρ; each fingertip is a gel hemisphere of radius R
//!   that it indents by δ = R + ρ − |c − p_ft| along the line of centres.
//! - No slip: the object's contact points move with the gel's material points. The object
//!   centre follows the mean of its two contact points' displacements, so fingertips that move
//!   together carry the object and fingertips that move oppositely roll it; the contact point
//!   on each hemisphere is re-derived from the new geometry every step.
//! - Normal equilibrium: equal gels push equally hard, so the centre settles where δ_R = δ_L.
//! - The right sensor reports the object when δ_R exceeds the perception threshold (3 mm, paper
//!   §III-B), with p_obj on the contact axis at the depth of the patch's least-deformed rim,
//!   plus seeded Gaussian noise.

use crate::inhand::{ContactMeasurement, ControlError, InHandController, InHandPlant};
use nalgebra::{Isometry3, Point3, Vector3};
use pinch_core::{DeviceError, GripperJoints};
use pinch_kinematics::{FingertipPoses, GripperModel, KinematicsError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Parameters of the contact and of the simulated measurement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RollingParams {
    /// Undeformed hemisphere radius R, metres (DenseTact 2.0: 15.5 mm).
    pub gel_radius_m: f64,
    /// Deformation the right sensor needs to see a contact, metres (perception's 3 mm).
    pub detection_threshold_m: f64,
    /// Standard deviation of the measurement noise on p_obj and on δ, metres.
    pub noise_m: f64,
}

impl Default for RollingParams {
    fn default() -> Self {
        Self { gel_radius_m: 0.0155, detection_threshold_m: 0.003, noise_m: 5e-5 }
    }
}

impl RollingParams {
    /// Refuses a radius that is not positive, or a threshold or noise that is negative (each
    /// finite).
    pub fn validate(&self) -> Result<(), ControlError> {
        check(self.gel_radius_m.is_finite() && self.gel_radius_m > 0.0, "gel_radius_m", self.gel_radius_m, "> 0")?;
        let threshold = self.detection_threshold_m;
        check(threshold.is_finite() && threshold >= 0.0, "detection_threshold_m", threshold, "≥ 0")?;
        check(self.noise_m.is_finite() && self.noise_m >= 0.0, "noise_m", self.noise_m, "≥ 0")
    }
}

fn check(ok: bool, field: &str, value: f64, expected: &str) -> Result<(), ControlError> {
    config_problem(ok, format!("`{field}` is {value}, expected a finite value {expected}"))
}

fn check_range(ok: bool, field: &str, (a, b): (f64, f64), expected: &str) -> Result<(), ControlError> {
    config_problem(ok, format!("`{field}` is ({a}, {b}), expected a finite range (a, b) with {expected}"))
}

fn config_problem(ok: bool, detail: String) -> Result<(), ControlError> {
    if ok {
        return Ok(());
    }
    Err(ControlError::Config { origin: "rolling-contact model".into(), detail })
}

/// The gripper, a pinched sphere and the right sensor.
#[derive(Debug, Clone)]
pub struct RollingContactModel {
    gripper: GripperModel,
    q: GripperJoints,
    tips: FingertipPoses,
    centre_g: Point3<f64>,
    object_radius_m: f64,
    params: RollingParams,
    rng: ChaCha8Rng,
}

impl RollingContactModel {
    /// A sphere of `object_radius_m` centred at `centre_g` (in `G`) with the gripper at `q`.
    pub fn new(
        gripper: GripperModel,
        q: GripperJoints,
        centre_g: Point3<f64>,
        object_radius_m: f64,
        params: RollingParams,
        seed: u64,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        check(object_radius_m.is_finite() && object_radius_m > 0.0, "object_radius_m", object_radius_m, "> 0")?;
        if let Some(&c) = centre_g.iter().find(|c| !c.is_finite()) {
            return Err(ControlError::NonFinite { what: "object centre", value: c });
        }
        let tips = gripper.fk(&q)?;
        let mut model =
            Self { gripper, q, tips, centre_g, object_radius_m, params, rng: ChaCha8Rng::seed_from_u64(seed) };
        model.settle();
        Ok(model)
    }

    pub fn joint_positions(&self) -> &GripperJoints {
        &self.q
    }

    pub fn object_centre_g(&self) -> Point3<f64> {
        self.centre_g
    }

    pub fn tips(&self) -> &FingertipPoses {
        &self.tips
    }

    /// Indentation of (right, left) gel, metres; negative when not touching.
    pub fn penetrations_m(&self) -> (f64, f64) {
        (self.penetration(&self.tips.right), self.penetration(&self.tips.left))
    }

    fn penetration(&self, tip: &Isometry3<f64>) -> f64 {
        self.params.gel_radius_m + self.object_radius_m - (self.centre_g.coords - tip.translation.vector).norm()
    }

    /// Moves the joints to `targets`, carrying or rolling the object without slip.
    pub fn advance_to(&mut self, targets: &GripperJoints) -> Result<(), KinematicsError> {
        let after = self.gripper.fk(targets)?;
        let shift_r = self.contact_displacement(&self.tips.right, &after.right);
        let shift_l = self.contact_displacement(&self.tips.left, &after.left);
        self.centre_g += 0.5 * (shift_r + shift_l);
        self.q = *targets;
        self.tips = after;
        self.settle();
        Ok(())
    }

    /// Where the gel material point under the object's contact point moves when the tip moves.
    fn contact_displacement(&self, before: &Isometry3<f64>, after: &Isometry3<f64>) -> Vector3<f64> {
        let normal = (self.centre_g.coords - before.translation.vector).normalize();
        let contact = self.centre_g - normal * self.object_radius_m;
        after * before.inverse_transform_point(&contact) - contact
    }

    /// Normal equilibrium: slide the centre along the line of tip centres until δ_R = δ_L.
    fn settle(&mut self) {
        let axis = (self.tips.left.translation.vector - self.tips.right.translation.vector).normalize();
        for _ in 0..4 {
            let (right, left) = self.penetrations_m();
            self.centre_g += axis * (0.5 * (right - left));
        }
    }

    /// What the right sensor's perception reports; `None` below the detection threshold.
    pub fn measure(&mut self) -> Option<ContactMeasurement> {
        let depth = self.penetration(&self.tips.right);
        if depth < self.params.detection_threshold_m {
            return None;
        }
        let noise = Normal::new(0.0, self.params.noise_m).expect("noise_m is a finite standard deviation");
        let normal_tip = self
            .tips
            .right
            .inverse_transform_vector(&(self.centre_g.coords - self.tips.right.translation.vector))
            .normalize();
        let rim_depth = 0.5 * (self.params.detection_threshold_m + depth);
        let jitter = Vector3::from_fn(|_, _| noise.sample(&mut self.rng));
        Some(ContactMeasurement {
            p_obj_tip_m: Point3::from(normal_tip * (self.params.gel_radius_m - rim_depth) + jitter),
            deformation_m: depth + noise.sample(&mut self.rng),
        })
    }
}

impl InHandPlant for RollingContactModel {
    fn joints(&mut self) -> Result<GripperJoints, DeviceError> {
        Ok(self.q)
    }

    fn measure(&mut self) -> Result<Option<ContactMeasurement>, DeviceError> {
        Ok(RollingContactModel::measure(self))
    }

    fn command(&mut self, targets: &GripperJoints) -> Result<(), DeviceError> {
        self.advance_to(targets)
            .map_err(|e| DeviceError::InvalidCommand { device: "rolling-contact model".into(), detail: e.to_string() })
    }
}

/// How random trials start.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RollingTrialConfig {
    pub trials: usize,
    pub seed: u64,
    /// Largest initial angle between the object and the line of fingertip centres, radians:
    /// the object starts anywhere in that cone of the contact area.
    pub max_offset_rad: f64,
    /// Range of the initial indentation, metres.
    pub initial_deformation_m: (f64, f64),
    /// Range of object radii accepted, metres (5–25 mm objects).
    pub object_radius_m: (f64, f64),
    /// Largest random perturbation of joints (1, 2, 3, 4) from the facing posture, radians.
    pub joint_perturbation_rad: [f64; 4],
    pub params: RollingParams,
}

impl Default for RollingTrialConfig {
    fn default() -> Self {
        Self {
            trials: 500,
            seed: 0,
            max_offset_rad: 30f64.to_radians(),
            initial_deformation_m: (0.0035, 0.0070),
            object_radius_m: (0.0025, 0.0125),
            joint_perturbation_rad: [0.15, 0.08, 0.08, 0.15],
            params: RollingParams::default(),
        }
    }
}

impl RollingTrialConfig {
    /// Refuses ranges that are empty or not finite, and an offset cone outside (0°, 90°).
    pub fn validate(&self) -> Result<(), ControlError> {
        self.params.validate()?;
        let (d0, d1) = self.initial_deformation_m;
        check_range(
            d0.is_finite() && d1.is_finite() && 0.0 <= d0 && d0 < d1,
            "initial_deformation_m",
            (d0, d1),
            "0 ≤ a < b",
        )?;
        let (r0, r1) = self.object_radius_m;
        check_range(
            r0.is_finite() && r1.is_finite() && 0.0 < r0 && r0 <= r1,
            "object_radius_m",
            (r0, r1),
            "0 < a ≤ b",
        )?;
        let offset = self.max_offset_rad;
        check(offset > 0.0 && offset < std::f64::consts::FRAC_PI_2, "max_offset_rad", offset, "in (0, π/2)")?;
        for &a in &self.joint_perturbation_rad {
            check(a.is_finite() && a >= 0.0, "joint_perturbation_rad", a, "≥ 0")?;
        }
        Ok(())
    }
}

/// Draws of a trial's start before the object radius range is declared out of reach.
const MAX_START_DRAWS: usize = 100_000;

/// The outcome of a batch of trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationReport {
    pub trials: usize,
    pub converged: usize,
    pub fraction_converged: f64,
    pub lost_object: usize,
    pub step_limit: usize,
    pub steps_median: f64,
    pub steps_p95: f64,
    /// Final θ_ab of the converged trials, degrees.
    pub final_theta_deg_median: f64,
    pub final_theta_deg_max: f64,
    /// Largest |λ_def − C_y| after the deformation first came within 0.2 mm of C_y, mm, from the
    /// model's true indentation.
    pub max_deformation_error_mm: f64,
    /// Trials in which a joint target was clamped at a limit.
    pub limit_touched_trials: usize,
    /// Whether any joint ever left its limits (it must not).
    pub limits_violated: bool,
}

/// One trial's start: joints, object centre and radius.
fn random_start(
    gripper: &GripperModel,
    cfg: &RollingTrialConfig,
    rng: &mut ChaCha8Rng,
) -> Result<(GripperJoints, Point3<f64>, f64), ControlError> {
    let r = cfg.params.gel_radius_m;
    for _ in 0..MAX_START_DRAWS {
        let separation = rng.random_range(1.55 * r..1.8 * r);
        let mut q = gripper.facing_posture(separation)?;
        for (i, limit) in gripper.finger_limits(pinch_kinematics::Side::Right).iter().enumerate() {
            let amplitude = cfg.joint_perturbation_rad[i];
            q[i] = (q[i] + rng.random_range(-amplitude..=amplitude)).clamp(limit.0, limit.1);
            q[i + 4] = q[i];
        }
        let tips = gripper.fk(&q)?;
        let (p_r, p_l) = (tips.right.translation.vector, tips.left.translation.vector);
        let a = p_l - p_r;
        let e1 = a.cross(&Vector3::z()).normalize();
        let e2 = a.cross(&e1).normalize();
        let (alpha, phi) = (rng.random_range(0.0..cfg.max_offset_rad), rng.random_range(0.0..std::f64::consts::TAU));
        let offset = 0.5 * a.norm() * alpha.tan() * (phi.cos() * e1 + phi.sin() * e2);
        let centre = Point3::from(0.5 * (p_r + p_l) + offset);
        let depth = rng.random_range(cfg.initial_deformation_m.0..cfg.initial_deformation_m.1);
        let radius = depth + (centre.coords - p_r).norm() - r;
        if (cfg.object_radius_m.0..=cfg.object_radius_m.1).contains(&radius) {
            return Ok((q, centre, radius));
        }
    }
    let (lo, hi) = cfg.object_radius_m;
    Err(ControlError::Config {
        origin: "rolling trials".into(),
        detail: format!(
            "no start with an object radius in [{lo}, {hi}] m in {MAX_START_DRAWS} draws; widen object_radius_m or initial_deformation_m"
        ),
    })
}

/// The grasp counts as established once the indentation is this close to C_y; deformation
/// errors are tracked from then on.
const ESTABLISHED_WITHIN_M: f64 = 2e-4;

struct TrialOutcome {
    result: Result<usize, ControlError>,
    final_theta_rad: f64,
    max_deformation_error_m: f64,
    limit_touched: bool,
    limits_violated: bool,
}

fn run_trial(controller: &InHandController, model: &mut RollingContactModel) -> TrialOutcome {
    let cfg = controller.config();
    let target = cfg.target_deformation_m;
    let (mut established, mut max_error, mut touched, mut violated) = (false, 0.0f64, false, false);
    let mut steps = 0;
    let result = loop {
        let measurement = model.measure();
        let step = match controller.step(model.joint_positions(), measurement.as_ref()) {
            Ok(step) => step,
            Err(e) => break Err(e),
        };
        if step.converged {
            break Ok((steps, step.theta_ab_rad));
        }
        if steps == cfg.max_steps {
            break Err(ControlError::StepLimit { steps, theta_deg: step.theta_ab_rad.to_degrees() });
        }
        touched |= step.limit_touched;
        violated |= !controller.gripper().within_limits(&step.targets, 1e-12);
        if let Err(e) = model.advance_to(&step.targets) {
            break Err(e.into());
        }
        steps += 1;
        let error = (model.penetrations_m().0 - target).abs();
        established |= error <= ESTABLISHED_WITHIN_M;
        if established {
            max_error = max_error.max(error);
        }
    };
    let final_theta_rad = result.as_ref().map_or(f64::NAN, |(_, theta)| *theta);
    TrialOutcome {
        result: result.map(|(s, _)| s),
        final_theta_rad,
        max_deformation_error_m: max_error,
        limit_touched: touched,
        limits_violated: violated,
    }
}

/// Runs `cfg.trials` seeded trials of the controller on the rolling-contact model.
pub fn simulate_trials(
    controller: &InHandController,
    cfg: &RollingTrialConfig,
) -> Result<SimulationReport, ControlError> {
    cfg.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut steps = Vec::new();
    let mut thetas = Vec::new();
    let mut report = SimulationReport {
        trials: cfg.trials,
        converged: 0,
        fraction_converged: 0.0,
        lost_object: 0,
        step_limit: 0,
        steps_median: f64::NAN,
        steps_p95: f64::NAN,
        final_theta_deg_median: f64::NAN,
        final_theta_deg_max: f64::NAN,
        max_deformation_error_mm: 0.0,
        limit_touched_trials: 0,
        limits_violated: false,
    };
    for trial in 0..cfg.trials {
        let (q, centre, radius) = random_start(controller.gripper(), cfg, &mut rng)?;
        let mut model = RollingContactModel::new(
            controller.gripper().clone(),
            q,
            centre,
            radius,
            cfg.params,
            cfg.seed ^ (trial as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
        )?;
        let outcome = run_trial(controller, &mut model);
        match outcome.result {
            Ok(n) => {
                report.converged += 1;
                steps.push(n as f64);
                thetas.push(outcome.final_theta_rad.to_degrees());
            }
            Err(ControlError::ObjectLost) => report.lost_object += 1,
            Err(ControlError::StepLimit { .. }) => report.step_limit += 1,
            Err(other) => return Err(other),
        }
        report.max_deformation_error_mm = report.max_deformation_error_mm.max(outcome.max_deformation_error_m * 1e3);
        report.limit_touched_trials += usize::from(outcome.limit_touched);
        report.limits_violated |= outcome.limits_violated;
    }
    report.fraction_converged = report.converged as f64 / cfg.trials.max(1) as f64;
    report.steps_median = percentile(&mut steps, 0.5);
    report.steps_p95 = percentile(&mut steps, 0.95);
    report.final_theta_deg_median = percentile(&mut thetas, 0.5);
    report.final_theta_deg_max = thetas.iter().copied().fold(f64::NAN, f64::max);
    Ok(report)
}

/// Nearest-rank percentile; NaN for an empty set.
fn percentile(values: &mut [f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let rank = ((p * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::InHandConfig;

    fn pinched(offset: Vector3<f64>, radius: f64) -> (InHandController, RollingContactModel) {
        let gripper = GripperModel::pinch().unwrap();
        let q = gripper.facing_posture(0.026).unwrap();
        let tips = gripper.fk(&q).unwrap();
        let centre = Point3::from((tips.right.translation.vector + tips.left.translation.vector) / 2.0 + offset);
        let model = RollingContactModel::new(gripper.clone(), q, centre, radius, RollingParams::default(), 5).unwrap();
        (InHandController::new(InHandConfig::default(), gripper).unwrap(), model)
    }

    #[test]
    fn fingertips_moving_together_carry_the_object_and_opposite_ones_roll_it() {
        let (_, mut model) = pinched(Vector3::new(0.0, 0.0, 0.004), 0.005);
        let before = model.object_centre_g();
        let (depth_r, depth_l) = model.penetrations_m();
        assert!((depth_r - depth_l).abs() < 1e-9, "equilibrium gives equal indentation");
        // Joint 3 of both fingers by the same angle: mirror-image motion, the object is carried.
        let mut q = *model.joint_positions();
        q[2] += 0.05;
        q[6] += 0.05;
        model.advance_to(&q).unwrap();
        let moved = model.object_centre_g() - before;
        assert!(moved.norm() > 1e-3 && moved.y.abs() < 1e-9, "carried by {moved}");
        // Only the right finger's joint 1 turns: the fingertips move oppositely, the object rolls.
        let centre = model.object_centre_g();
        q[0] += 0.02;
        model.advance_to(&q).unwrap();
        let shift = model.tips().right.translation.vector.x;
        assert!((model.object_centre_g() - centre).norm() < shift.abs() + 1e-3);
    }

    #[test]
    fn the_loop_converges_and_reports_its_steps() {
        let (controller, mut model) = pinched(Vector3::new(0.002, 0.0, 0.005), 0.005);
        let run = controller.run(&mut model).unwrap();
        assert!(run.steps > 2 && run.steps < 40, "{} steps", run.steps);
        assert!(run.theta_ab_rad.last().unwrap() < &controller.config().tolerance_rad);
        assert_eq!(run.theta_ab_rad.len(), run.steps + 1);
    }

    #[test]
    fn the_loop_fails_on_its_step_bound_and_on_a_lost_object() {
        let (_, mut model) = pinched(Vector3::new(0.0, 0.0, 0.006), 0.005);
        let config = InHandConfig { max_steps: 2, ..InHandConfig::default() };
        let strict = InHandController::new(config, GripperModel::pinch().unwrap()).unwrap();
        assert!(matches!(strict.run(&mut model), Err(ControlError::StepLimit { steps: 2, .. })));
        // A 0.1 mm object pinched 26 mm apart indents each gel 2.6 mm: below perception's 3 mm.
        let (controller, mut barely) = pinched(Vector3::zeros(), 0.0001);
        assert!(matches!(controller.run(&mut barely), Err(ControlError::ObjectLost)));
    }

    #[test]
    fn bad_model_parameters_and_trial_ranges_are_errors_not_panics() {
        let gripper = GripperModel::pinch().unwrap();
        let q = gripper.facing_posture(0.026).unwrap();
        let noisy = RollingParams { noise_m: -1.0, ..RollingParams::default() };
        let err = RollingContactModel::new(gripper.clone(), q, Point3::origin(), 0.005, noisy, 0).unwrap_err();
        assert!(err.to_string().contains("noise_m"), "{err}");
        let err = RollingContactModel::new(gripper.clone(), q, Point3::origin(), f64::NAN, RollingParams::default(), 0)
            .unwrap_err();
        assert!(err.to_string().contains("object_radius_m"), "{err}");
        let controller = InHandController::new(InHandConfig::default(), gripper).unwrap();
        let trials = |cfg: RollingTrialConfig| simulate_trials(&controller, &cfg).unwrap_err().to_string();
        let empty = RollingTrialConfig { trials: 1, initial_deformation_m: (0.005, 0.005), ..Default::default() };
        assert!(trials(empty).contains("initial_deformation_m"));
        // A radius range no start reaches used to loop for ever.
        let unreachable = RollingTrialConfig { trials: 1, object_radius_m: (1.0, 2.0), ..Default::default() };
        assert!(trials(unreachable).contains("no start with an object radius in [1, 2] m"));
    }
}
