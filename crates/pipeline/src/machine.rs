//! The sorting state machine (paper §IV-B) over `pinch-core`'s device traits.
//!
//! It knows no backend: a [`Cell`] is any set of devices, simulated or real. Each state is one
//! function that drives the devices and returns the next state with its reason; every
//! transition is checked against the paper's graph ([`State::may_go_to`]), logged with
//! `tracing`, and timed into the attempt's record. A device error anywhere ends in the safe
//! stop: fingers open, arm held, the reason recorded.

use crate::classifier::{ObjectClassifier, Prediction, TactileView, overrule_plane};
use crate::record::{AttemptRecord, StateVisit};
use crate::singulation::Singulation;
use crate::{Outcome, State};
use nalgebra::Isometry3;
use pinch_control::ClosingOutcome;
pub use pinch_control::TactileClosing;
use pinch_control::grasp::{ApproachStage, ApproachStep, GraspError};
use pinch_control::{
    BowlRegion, ContactMeasurement, ControlError, GraspConfig, InHandController, approach_waypoints, pinch_extent_m,
    plan_grasp,
};
use pinch_core::{DeviceError, GripperJoints, JointState, Pose, TactileFrame};
use pinch_kinematics::Side;
use pinch_tactile::sensor::{write_depth_png_um, write_rgb_png};
use pinch_tactile::{Perceiver, Perception};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use thiserror::Error;

/// The devices of one sorting cell (defined in `pinch-core`, so that a backend can build one
/// without depending on the machine).
pub use pinch_core::Cell;

/// Where each class goes: flange poses above the bins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BinLayout {
    /// (label, `T_W_F` above that label's bin).
    pub bins: Vec<(u8, Pose)>,
    /// The bin for labels without their own.
    pub default_bin: Pose,
}

impl BinLayout {
    pub fn pose_for(&self, label: u8) -> &Pose {
        self.bins.iter().find(|(l, _)| *l == label).map_or(&self.default_bin, |(_, p)| p)
    }
}

/// Everything the state machine needs besides the devices and algorithms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PipelineConfig {
    pub grasp: GraspConfig,
    pub bowl: BowlRegion,
    /// `T_F_G`: the gripper base on the flange.
    pub flange_to_gripper: Isometry3<f64>,
    pub open_posture: GripperJoints,
    /// The closing command; the compliant gel takes up the difference to the object.
    pub closed_posture: GripperJoints,
    /// The approach into the pile stops once the fingertips push on it with this force,
    /// newtons (the arm's contact reflex), so the soft gels stay at the top of the pile.
    pub contact_stop_force_n: f64,
    /// Settling time after the lift before the fingertips are read, seconds.
    pub sense_wait_s: f64,
    /// Close under tactile feedback (None: command `closed_posture` at once).
    pub tactile_closing: Option<TactileClosing>,
    /// How each step of the tactile closing waits for the fingers before the sensors are read.
    pub finger_wait: FingerWait,
    /// Frames without a contact in a row (on the right sensor; with `use_both_sensors`, on
    /// both) after which in-hand control counts the object as lost (1: the first such frame,
    /// the paper's behaviour). The fingers hold still over the frames before it, which rides
    /// out frames a real sensor drops. In simulation 3
    /// gave no gain: on seed 1, 4 of 30 attempts were lost in control against 5, and the later
    /// attempts, on a pile that had diverged, succeeded in 11 against 17.
    pub control_lost_frames: usize,
    /// Inadequate depth frames tolerated in a row before the safe stop.
    pub max_detect_frames: usize,
    /// Labels that send the machine back to `initial` (21: two screws, 22: plane/nothing).
    pub reject_labels: Vec<u8>,
    /// A classification as a plane or nothing (22) is overruled, in both classification
    /// settings, where the pinch extent exceeds this, metres: the machine acts on the most
    /// probable other class ([`overrule_plane`]; None: the paper, every 22 is released).
    pub plane_max_extent_m: Option<f64>,
    /// When a classification in `reject_labels` first loosens the hold and closes it again to
    /// keep one of several held objects ([`crate::singulation`]). [`Singulation::off`]: the
    /// paper's release.
    pub singulation: Singulation,
    /// Use both fingertips' sensors (pinch's extension, the paper's future work): act on the
    /// classification from both (late fusion) instead of the right one only, sense the grasp
    /// from either, and let the left fingertip lead in-hand control while the right one sees no
    /// contact ([`InHandController::step_sensed_by`]). Both classifications are computed and
    /// recorded either way, so one run measures the two classification settings side by side.
    pub use_both_sensors: bool,
    pub bins: BinLayout,
}

/// How a step of the tactile closing waits for the fingers: until every measured joint is
/// within `tolerance_rad` of its target, polling every `poll_s`, for at most `timeout_s`. A
/// finger stalled on an object ends the wait at the timeout, not in an error: the closing then
/// reads the sensors as the fingers stand. A frame read while the fingers still move shows
/// where they were, not where the step put them: the dents the descent left, or nothing while
/// the commands ran ahead of the fingers (in simulation, on seed 0's 90-object pile, `pinch
/// demo` sensed 0 of 8 grasps that way, and 5 of 8 with the wait).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FingerWait {
    pub tolerance_rad: f64,
    pub poll_s: f64,
    pub timeout_s: f64,
}

impl Default for FingerWait {
    /// 5 mrad is about six of the XL430's 0.088° position steps; a 1 mm closing step moves
    /// joint 2 by about 40 mrad, which the servo covers in well under 0.1 s.
    fn default() -> Self {
        Self { tolerance_rad: 0.005, poll_s: 0.01, timeout_s: 1.0 }
    }
}

impl FingerWait {
    /// Polls before the wait gives up (at least one).
    fn polls(&self) -> usize {
        let polls = (self.timeout_s / self.poll_s).ceil();
        if polls.is_finite() && polls >= 1.0 { polls as usize } else { 1 }
    }

    /// Whether `measured` is within the tolerance of `targets`; a state without eight joints
    /// never is.
    fn reached(&self, measured: &JointState, targets: &GripperJoints) -> bool {
        measured
            .gripper_positions()
            .is_some_and(|q| q.iter().zip(targets).all(|(q, t)| (q - t).abs() <= self.tolerance_rad))
    }
}

/// The algorithms the states call.
pub struct Algorithms {
    pub perceiver: Perceiver,
    pub controller: InHandController,
    pub classifier: Box<dyn ObjectClassifier>,
}

#[derive(Debug, Error)]
pub enum PipelineError {
    #[error("in state {state:?}: {source}")]
    Device { state: State, source: DeviceError },
    #[error("in state {state:?}: {detail}")]
    Algorithm { state: State, detail: String },
    #[error("illegal transition {from:?} → {to:?} (a bug: the paper's graph has no such edge)")]
    IllegalTransition { from: State, to: State },
}

/// Where the next attempt starts: `initial`, or `detect` after a failed grasp (paper §IV-B).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Start {
    Initial,
    Detect,
}

impl Start {
    /// Where the attempt after one that ended in `outcome` starts.
    pub fn after(outcome: &Outcome) -> Self {
        if *outcome == Outcome::GraspFailed { Start::Detect } else { Start::Initial }
    }
}

struct Step {
    next: State,
    reason: String,
}

/// Why `classification` goes to `sort`, naming a plane that [`overrule_plane`] overruled.
fn sort_reason(prediction: &Prediction, pinch_extent_m: Option<f64>) -> String {
    let chosen = format!("label {} ({:.0} %)", prediction.label, 100.0 * prediction.confidence);
    match prediction.overruled_plane() {
        Some(plane) => format!(
            "{chosen}, not the plane ({:.0} %): the fingertips are held {:.1} mm apart",
            100.0 * plane,
            pinch_extent_m.unwrap_or(0.0) * 1e3
        ),
        None => chosen,
    }
}

fn go(next: State, reason: impl Into<String>) -> Result<Step, PipelineError> {
    Ok(Step { next, reason: reason.into() })
}

/// What an attempt has gathered so far.
#[derive(Default)]
struct Scratch {
    attempt: usize,
    frames: Vec<std::path::PathBuf>,
    detect_frames: usize,
    plan: Option<pinch_control::GraspPlan>,
    grasp_sensed: Option<bool>,
    ground_truth: Option<Vec<u8>>,
    prediction: Option<Prediction>,
    prediction_right_only: Option<Prediction>,
    prediction_both: Option<Prediction>,
    control_steps: Option<usize>,
    left_led_control_steps: usize,
    pinch_extent_m: Option<f64>,
    singulations: usize,
    outcome: Option<Outcome>,
}

/// Where the classification frames of the first attempts are saved (for reports).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSink {
    pub dir: std::path::PathBuf,
    /// Frames are saved for attempts `0..attempts`.
    pub attempts: usize,
}

/// The state machine.
pub struct Pipeline {
    pub cell: Cell,
    pub algorithms: Algorithms,
    pub config: PipelineConfig,
    /// Saves the frames each classification saw (RGB PNG, 16-bit depth PNG in µm).
    pub frames: Option<FrameSink>,
}

impl Pipeline {
    /// Runs one attempt from `start` to its end and returns its record with the state to start
    /// the next one from. Device errors end in the safe stop and are returned in the record.
    pub fn run_attempt(&mut self, attempt: usize, start: Start) -> (AttemptRecord, Start) {
        let mut scratch = Scratch { attempt, ..Scratch::default() };
        let mut visits = Vec::new();
        let mut state = match start {
            Start::Initial => State::Initial,
            Start::Detect => State::Detect,
        };
        loop {
            let entered = Instant::now();
            let step = self.run_state(state, &mut scratch).and_then(|step| {
                if state.may_go_to(step.next) {
                    Ok(step)
                } else {
                    Err(PipelineError::IllegalTransition { from: state, to: step.next })
                }
            });
            let step = step.unwrap_or_else(|err| Step { next: State::SafeStop, reason: err.to_string() });
            tracing::info!(attempt, from = ?state, to = ?step.next, reason = %step.reason, "transition");
            visits.push(StateVisit {
                state,
                duration_s: entered.elapsed().as_secs_f64(),
                exit_reason: step.reason.clone(),
            });
            if step.next == State::SafeStop {
                self.safe_stop();
                visits.push(StateVisit { state: State::SafeStop, duration_s: 0.0, exit_reason: step.reason.clone() });
                scratch.outcome = Some(Outcome::SafeStop { reason: step.reason });
            }
            if let Some(outcome) = scratch.outcome.take() {
                let next_start = Start::after(&outcome);
                let record = AttemptRecord {
                    attempt,
                    states: visits,
                    grasp_sensed: scratch.grasp_sensed,
                    ground_truth_labels: scratch.ground_truth,
                    prediction: scratch.prediction,
                    prediction_right_only: scratch.prediction_right_only,
                    prediction_both: scratch.prediction_both,
                    control_steps: scratch.control_steps,
                    left_led_control_steps: scratch.left_led_control_steps,
                    pinch_extent_m: scratch.pinch_extent_m,
                    singulations: scratch.singulations,
                    outcome,
                    frames: scratch.frames,
                    backend: Default::default(),
                };
                return (record, next_start);
            }
            state = step.next;
        }
    }

    fn run_state(&mut self, state: State, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        match state {
            State::Initial => self.initial(),
            State::Detect => self.detect(scratch),
            State::ReadyForGrasp => self.ready_for_grasp(scratch),
            State::Grasp => self.grasp(scratch),
            State::Control => self.control(scratch),
            State::Classification => self.classification(scratch),
            State::Singulate => self.singulate(scratch),
            State::Sort => self.sort(scratch),
            State::SafeStop => go(State::SafeStop, "safe stop requested"),
        }
    }

    /// Best effort: open the fingers and hold the arm; errors here are only logged.
    fn safe_stop(&mut self) {
        if let Err(e) = self.cell.gripper.safe_stop() {
            tracing::error!(error = %e, "gripper safe stop failed");
        }
        if let Err(e) = self.cell.arm.hold() {
            tracing::error!(error = %e, "arm hold failed");
        }
    }

    fn initial(&mut self) -> Result<Step, PipelineError> {
        let open = self.config.open_posture;
        self.cell.gripper.set_joint_targets(&open).map_err(device(State::Initial))?;
        go(State::Detect, "gripper open")
    }

    fn detect(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let at = device(State::Detect);
        let start = self.start_pose();
        self.cell.arm.move_flange_to(&start).map_err(at)?;
        let frame = self.cell.camera.capture().map_err(at)?;
        scratch.detect_frames += 1;
        match plan_grasp(&frame, &self.config.bowl, &self.config.grasp) {
            Ok(plan) => {
                let reason = format!(
                    "highest point at ({:.3}, {:.3}, {:.3}) m, θ = {:.1}°",
                    plan.target_w.x,
                    plan.target_w.y,
                    plan.target_w.z,
                    plan.theta_rad.to_degrees()
                );
                scratch.plan = Some(plan);
                go(State::ReadyForGrasp, reason)
            }
            Err(GraspError::InadequateFrame(why)) if scratch.detect_frames < self.config.max_detect_frames => {
                go(State::Detect, format!("inadequate depth frame: {why}"))
            }
            Err(e) => go(State::SafeStop, format!("no usable depth frame after {} tries: {e}", scratch.detect_frames)),
        }
    }

    fn start_pose(&self) -> Pose {
        let mut pose = pinch_control::grasp::flange_pose_for_tool(
            &self.config.bowl.rim_centre_w,
            0.0,
            &self.config.grasp,
            &self.config.flange_to_gripper,
        );
        pose.translation.z = self.config.grasp.start_height_m;
        pose
    }

    fn approach(&self, scratch: &Scratch) -> Result<Vec<ApproachStep>, PipelineError> {
        let plan = scratch
            .plan
            .as_ref()
            .ok_or(PipelineError::Algorithm { state: State::ReadyForGrasp, detail: "no grasp plan".into() })?;
        Ok(approach_waypoints(plan, &self.config.bowl, &self.config.grasp, &self.config.flange_to_gripper))
    }

    fn waypoint(steps: &[ApproachStep], stage: ApproachStage, state: State) -> Result<Pose, PipelineError> {
        steps
            .iter()
            .find_map(|step| match step {
                ApproachStep::MoveFlange { target_w_flange, stage: s } if *s == stage => Some(*target_w_flange),
                _ => None,
            })
            .ok_or(PipelineError::Algorithm { state, detail: format!("the approach has no {stage:?} waypoint") })
    }

    fn move_to_stage(
        &mut self,
        steps: &[ApproachStep],
        stage: ApproachStage,
        state: State,
    ) -> Result<(), PipelineError> {
        let target = Self::waypoint(steps, stage, state)?;
        self.cell.arm.move_flange_to(&target).map_err(device(state))
    }

    fn ready_for_grasp(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let steps = self.approach(scratch)?;
        self.move_to_stage(&steps, ApproachStage::RimCentre, State::ReadyForGrasp)?;
        go(State::Grasp, "at the rim centre, turned by θ")
    }

    fn grasp(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let at = device(State::Grasp);
        let steps = self.approach(scratch)?;
        let grasp_pose = Self::waypoint(&steps, ApproachStage::Grasp, State::Grasp)?;
        self.cell.arm.move_flange_until_contact(&grasp_pose, self.config.contact_stop_force_n).map_err(at)?;
        let closing = self.config.tactile_closing;
        let closed = match closing {
            Some(closing) => Some(self.close_until_sensed(&closing)?),
            None => {
                let closed = self.config.closed_posture;
                self.cell.gripper.set_joint_targets(&closed).map_err(at)?;
                None
            }
        };
        self.cell.clock.wait(self.config.grasp.hold_s).map_err(at)?;
        self.move_to_stage(&steps, ApproachStage::Lift, State::Grasp)?;
        self.cell.clock.wait(self.config.sense_wait_s).map_err(at)?;
        let mut sensed = self.sense_any(State::Grasp)?;
        let mut closed_at = closed.as_ref().map_or(String::new(), ClosingOutcome::describe);
        if let Some(regrip) = closing.zip(closed).and_then(|(c, stopped)| c.regrip(&stopped)).filter(|_| !sensed) {
            let again = self.close_until_sensed(&regrip)?;
            self.cell.clock.wait(self.config.sense_wait_s).map_err(at)?;
            sensed = self.sense_any(State::Grasp)?;
            closed_at += &format!(", nothing sensed after the lift, closed again{}", again.describe());
        }
        scratch.grasp_sensed = Some(sensed);
        self.record_ground_truth(scratch);
        if sensed {
            go(State::Control, format!("the fingertips sense an object{closed_at}"))
        } else {
            self.open_and_end(scratch, Outcome::GraspFailed, State::Grasp)?;
            go(State::Detect, format!("the fingertips sense nothing after the lift{closed_at}"))
        }
    }

    /// What the simulator says is between the fingertips now (nothing on a real cell).
    fn record_ground_truth(&mut self, scratch: &mut Scratch) {
        scratch.ground_truth = self.cell.ground_truth.as_mut().map(|g| g.held_labels()).or(scratch.ground_truth.take());
    }

    /// Commands the fingertips to face each other at `separation_m`.
    fn close_to(&mut self, separation_m: f64) -> Result<(), PipelineError> {
        let q = self.algorithms.controller.gripper().facing_posture(separation_m).map_err(|e| {
            PipelineError::Algorithm {
                state: State::Grasp,
                detail: format!("closing posture at {separation_m} m: {e}"),
            }
        })?;
        self.cell.gripper.set_joint_targets(&q).map_err(device(State::Grasp))?;
        self.wait_for_fingers(&q, State::Grasp)
    }

    /// See [`FingerWait`].
    fn wait_for_fingers(&mut self, targets: &GripperJoints, state: State) -> Result<(), PipelineError> {
        let wait = self.config.finger_wait;
        let at = device(state);
        for _ in 0..wait.polls() {
            if wait.reached(&self.cell.gripper.joint_state().map_err(at)?, targets) {
                return Ok(());
            }
            self.cell.clock.wait(wait.poll_s).map_err(at)?;
        }
        tracing::debug!(timeout_s = wait.timeout_s, "the fingers did not reach the closing step's posture");
        Ok(())
    }

    /// See [`TactileClosing`]. Each step waits for the fingers ([`FingerWait`]) before the right
    /// fingertip is read; the left one, read after the right one has sensed a pinch, is a frame
    /// later. Contact is a cluster inside the pinch cone on the right fingertip, and on the left
    /// one too with [`TactileClosing::pinch_on_both_fingertips`] (or after a touch at the start,
    /// [`TactileClosing::touched_at_start_needs_both`]) and `use_both_sensors`. Returns
    /// where the closing stopped.
    fn close_until_sensed(&mut self, closing: &TactileClosing) -> Result<ClosingOutcome, PipelineError> {
        let closing = closing.for_sensors(self.config.use_both_sensors);
        let outcome = closing.close(
            self,
            |pipeline, separation| pipeline.close_to(separation),
            |pipeline, side| {
                let (_, perception) = pipeline.sense(side, State::Grasp)?;
                Ok(closing.senses_pinch(perception.clusters.iter().map(|c| &c.contact_m)))
            },
        )?;
        tracing::debug!(contact_at_m = outcome.sensed_at_m, squeezed_to_m = outcome.closed_to_m, "tactile closing");
        Ok(outcome)
    }

    /// Grasp outcome by sensing (paper §IV-B): does perception find a cluster on either
    /// fingertip (the right one only in single-sensor mode)?
    fn sense_any(&mut self, state: State) -> Result<bool, PipelineError> {
        let right = !self.sense(Side::Right, state)?.1.clusters.is_empty();
        let left = self.config.use_both_sensors && !self.sense(Side::Left, state)?.1.clusters.is_empty();
        Ok(right || left)
    }

    /// One frame of a fingertip sensor and its perception.
    fn sense(&mut self, tip: Side, state: State) -> Result<(TactileFrame, Perception), PipelineError> {
        let sensor = match tip {
            Side::Right => &mut self.cell.right_sensor,
            Side::Left => &mut self.cell.left_sensor,
        };
        let frame = sensor.capture().map_err(device(state))?;
        let perception = self.perceive(&frame, state)?;
        Ok((frame, perception))
    }

    fn perceive(&self, frame: &TactileFrame, state: State) -> Result<Perception, PipelineError> {
        self.algorithms
            .perceiver
            .perceive_depth(&frame.depth)
            .map_err(|e| PipelineError::Algorithm { state, detail: format!("perception: {e}") })
    }

    fn control(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let at = device(State::Control);
        let (mut steps, mut missed) = (0, 0);
        loop {
            let q = self.gripper_joints(State::Control)?;
            let (sensing, measurement) = self.contact_measurement()?;
            missed = if measurement.is_some() { 0 } else { missed + 1 };
            if measurement.is_none() && missed < self.config.control_lost_frames {
                self.cell.clock.wait(self.algorithms.controller.config().dt_s).map_err(at)?;
                continue;
            }
            match self.algorithms.controller.step_sensed_by(sensing, &q, measurement.as_ref()) {
                Ok(step) if step.converged => {
                    scratch.control_steps = Some(steps);
                    return go(
                        State::Classification,
                        format!("centred: θ_ab = {:.2}° after {steps} steps", step.theta_ab_rad.to_degrees()),
                    );
                }
                Ok(step) if step.at_view_edge || steps == self.algorithms.controller.config().max_steps => {
                    scratch.control_steps = Some(steps);
                    let why = if step.at_view_edge {
                        ControlError::AtViewEdge { steps, theta_deg: step.theta_ab_rad.to_degrees() }.to_string()
                    } else {
                        format!("not centred within {steps} steps")
                    };
                    return go(State::Classification, format!("{why}; classifying as held"));
                }
                Ok(step) => {
                    tracing::debug!(
                        step = steps,
                        theta_ab_deg = step.theta_ab_rad.to_degrees(),
                        deformation_error_mm = step.deformation_error_m * 1e3,
                        limit_touched = step.limit_touched,
                        ?sensing,
                        "in-hand control step"
                    );
                    self.cell.gripper.set_joint_targets(&step.targets).map_err(at)?;
                    self.cell.clock.wait(self.algorithms.controller.config().dt_s).map_err(at)?;
                    steps += 1;
                    scratch.left_led_control_steps += usize::from(sensing == Side::Left);
                }
                Err(ControlError::ObjectLost) => {
                    scratch.control_steps = Some(steps);
                    self.record_ground_truth(scratch);
                    self.open_and_end(scratch, Outcome::LostInControl, State::Control)?;
                    return go(State::Initial, "the object was lost during in-hand control");
                }
                Err(e) => return Err(PipelineError::Algorithm { state: State::Control, detail: e.to_string() }),
            }
        }
    }

    /// The in-hand controller's input: the right fingertip's contact, or, with both sensors in
    /// use, the left one's when the right sees none (the object has rolled off the right gel's
    /// 3 mm threshold but is still pressed into the left one).
    fn contact_measurement(&mut self) -> Result<(Side, Option<ContactMeasurement>), PipelineError> {
        let measure = |perception: &Perception| {
            perception
                .largest()
                .map(|c| ContactMeasurement { p_obj_tip_m: c.contact_m, deformation_m: c.deformation_depth_m })
        };
        let right = measure(&self.sense(Side::Right, State::Control)?.1);
        if right.is_some() || !self.config.use_both_sensors {
            return Ok((Side::Right, right));
        }
        Ok((Side::Left, measure(&self.sense(Side::Left, State::Control)?.1)))
    }

    fn classify(&mut self, views: &[TactileView<'_>]) -> Result<Prediction, PipelineError> {
        self.algorithms
            .classifier
            .classify(views)
            .map_err(|e| PipelineError::Algorithm { state: State::Classification, detail: format!("classifier: {e}") })
    }

    /// Classifies from the right fingertip alone (the paper) and from both (late fusion), and
    /// acts on the one the config names.
    fn classification(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let (right, right_perception) = self.sense(Side::Right, State::Classification)?;
        let (left, left_perception) = self.sense(Side::Left, State::Classification)?;
        self.record_ground_truth(scratch);
        scratch.pinch_extent_m = self.pinch_extent(&right_perception, &left_perception)?;
        self.save_frames(scratch, &[("right", &right), ("left", &left)])?;
        let right_view = TactileView { frame: &right, perception: &right_perception };
        let left_view = TactileView { frame: &left, perception: &left_perception };
        let (extent_m, max_extent_m) = (scratch.pinch_extent_m, self.config.plane_max_extent_m);
        let overrule = |p| overrule_plane(p, extent_m, max_extent_m);
        let right_only = overrule(self.classify(std::slice::from_ref(&right_view))?);
        let both = overrule(self.classify(&[right_view, left_view])?);
        let acted_on = if self.config.use_both_sensors { &both } else { &right_only };
        let (label, sorting) = (acted_on.label, sort_reason(acted_on, extent_m));
        scratch.prediction = Some(acted_on.clone());
        scratch.prediction_right_only = Some(right_only);
        scratch.prediction_both = Some(both);
        if self.config.reject_labels.contains(&label) {
            if self.config.singulation.applies(label, scratch.singulations) {
                return go(State::Singulate, format!("label {label}: loosening to let all but one fall"));
            }
            self.open_and_end(scratch, Outcome::Rejected { label }, State::Classification)?;
            return go(State::Initial, format!("label {label} (two objects or a plane): released"));
        }
        go(State::Sort, sorting)
    }

    /// See [`crate::singulation`]: widens the hold by `open_by_m` without rolling the
    /// fingertips ([`GripperModel::widened`]), waits for the loose objects to fall, returns to
    /// the hold, and goes back to in-hand control when the fingertips still sense something;
    /// else the grasp is released as classified.
    ///
    /// [`GripperModel::widened`]: pinch_kinematics::GripperModel::widened
    fn singulate(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let at = device(State::Singulate);
        scratch.singulations += 1;
        let hold = self.gripper_joints(State::Singulate)?;
        let open_by_m = self.config.singulation.open_by_m;
        let wide = self.algorithms.controller.gripper().widened(&hold, open_by_m).map_err(|e| {
            PipelineError::Algorithm { state: State::Singulate, detail: format!("widening the hold: {e}") }
        })?;
        for (posture, wait_s) in [(&wide, self.config.singulation.settle_s), (&hold, self.config.sense_wait_s)] {
            self.cell.gripper.set_joint_targets(posture).map_err(at)?;
            self.wait_for_fingers(posture, State::Singulate)?;
            self.cell.clock.wait(wait_s).map_err(at)?;
        }
        let sensed = self.sense_any(State::Singulate)?;
        self.record_ground_truth(scratch);
        let widened = format!("widened the hold by {:.1} mm and closed it again", open_by_m * 1e3);
        if sensed {
            return go(State::Control, widened);
        }
        let label = scratch.prediction.as_ref().map_or(0, |p| p.label);
        self.open_and_end(scratch, Outcome::Rejected { label }, State::Singulate)?;
        go(State::Initial, format!("{widened}: nothing is held, released as label {label}"))
    }

    /// Opens the fingers over where they stand (what they hold falls back into the bowl) and
    /// ends the attempt with `outcome`.
    fn open_and_end(&mut self, scratch: &mut Scratch, outcome: Outcome, state: State) -> Result<(), PipelineError> {
        let open = self.config.open_posture;
        self.cell.gripper.set_joint_targets(&open).map_err(device(state))?;
        scratch.outcome = Some(outcome);
        Ok(())
    }

    /// The gripper's eight measured joint angles.
    fn gripper_joints(&mut self, state: State) -> Result<GripperJoints, PipelineError> {
        let joints = self.cell.gripper.joint_state().map_err(device(state))?;
        joints.gripper_positions().ok_or_else(|| PipelineError::Algorithm {
            state,
            detail: format!("the gripper reports {} joints, not 8", joints.positions_rad.len()),
        })
    }

    /// The held object's extent between the fingertips ([`pinch_extent_m`]) as the gripper
    /// stands; None where neither fingertip sees a contact.
    fn pinch_extent(&mut self, right: &Perception, left: &Perception) -> Result<Option<f64>, PipelineError> {
        let dent = |p: &Perception| p.largest().map(|c| c.deformation_depth_m);
        let dents = [dent(right), dent(left)];
        if dents.iter().all(Option::is_none) {
            return Ok(None);
        }
        let q = self.gripper_joints(State::Classification)?;
        let gel_radius_m = self.algorithms.perceiver.calibration().radius_m();
        let dents_m = dents.map(|d| d.unwrap_or(0.0));
        pinch_extent_m(self.algorithms.controller.gripper(), &q, gel_radius_m, dents_m).map(Some).map_err(|e| {
            PipelineError::Algorithm { state: State::Classification, detail: format!("pinch extent: {e}") }
        })
    }

    fn save_frames(&self, scratch: &mut Scratch, frames: &[(&str, &TactileFrame)]) -> Result<(), PipelineError> {
        let Some(sink) = self.frames.as_ref().filter(|s| scratch.attempt < s.attempts) else { return Ok(()) };
        let failed = |e: String| PipelineError::Algorithm { state: State::Classification, detail: e };
        std::fs::create_dir_all(&sink.dir).map_err(|e| failed(format!("{}: {e}", sink.dir.display())))?;
        // A classification after a singulation rewrites the same files: list them once.
        scratch.frames.clear();
        for (side, frame) in frames {
            let stem = format!("attempt{:04}_{side}", scratch.attempt);
            let rgb = sink.dir.join(format!("{stem}_rgb.png"));
            let depth = sink.dir.join(format!("{stem}_depth_um.png"));
            write_rgb_png(&rgb, &frame.rgb).map_err(|e| failed(e.to_string()))?;
            write_depth_png_um(&depth, &frame.depth).map_err(|e| failed(e.to_string()))?;
            scratch.frames.extend([rgb, depth]);
        }
        Ok(())
    }

    fn sort(&mut self, scratch: &mut Scratch) -> Result<Step, PipelineError> {
        let at = device(State::Sort);
        let label = scratch
            .prediction
            .as_ref()
            .map(|p| p.label)
            .ok_or(PipelineError::Algorithm { state: State::Sort, detail: "nothing classified".into() })?;
        let bin = *self.config.bins.pose_for(label);
        self.cell.arm.move_flange_to(&bin).map_err(at)?;
        let open = self.config.open_posture;
        self.cell.gripper.set_joint_targets(&open).map_err(at)?;
        self.cell.clock.wait(0.5).map_err(at)?;
        scratch.outcome = Some(Outcome::Sorted { label });
        go(State::Initial, format!("dropped in the bin of label {label}"))
    }
}

fn device(state: State) -> impl Fn(DeviceError) -> PipelineError + Copy {
    move |source| PipelineError::Device { state, source }
}

/// How a run of attempts ended.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub attempts: usize,
    /// The safe stop's reason, if the run ended in one.
    pub stopped: Option<String>,
}

impl Pipeline {
    /// Runs attempts `first..first + count`, appending each record as it ends; stops early at a
    /// safe stop (whose record is written too).
    pub fn run_attempts(
        &mut self,
        first: usize,
        count: usize,
        writer: &mut crate::RecordWriter,
        mut on_record: impl FnMut(&AttemptRecord),
    ) -> Result<RunSummary, crate::RecordError> {
        let mut start = Start::Initial;
        for attempt in first..first + count {
            let (record, next) = self.run_attempt(attempt, start);
            writer.append(&record)?;
            on_record(&record);
            if let Outcome::SafeStop { reason } = &record.outcome {
                return Ok(RunSummary { attempts: attempt + 1 - first, stopped: Some(reason.clone()) });
            }
            start = next;
        }
        Ok(RunSummary { attempts: count, stopped: None })
    }
}
