//! One grasp attempt in the simulated cell, the paper's way (§III-C, §III-D): look at the pile
//! with the wrist camera, choose the grasp ([`pinch_control::grasp`]), approach, close (by touch,
//! as the pipeline does: [`TactileClosing`]; or to a fixed separation), wait, lift; decide from
//! the fingertip sensors whether something is held (perception finds a cluster); then centre it
//! with the in-hand controller on the simulated right sensor.
//!
//! The simulator's ground truth — which objects are pressed into either gel after the lift — is
//! recorded beside the sensed outcome for scoring only; nothing in the attempt reads it except
//! the removal of the grasped object, which stands in for the sorting step.
//!
//! The 2 s wait after closing (the paper's) is stepped until the world is quiescent (every object
//! asleep or slower than `quiescent_speed_m_s` for `quiescent_hold_s`); the rest of the wait
//! only advances the clock, since a world at rest stays at rest.

use super::{SimWorld, WorldError, record};
use crate::tactile::{RenderOptions, TactileRender};
use pinch_control::closing::{ClosingOutcome, TactileClosing};
use pinch_control::grasp::{ApproachStage, ApproachStep, GraspConfig, GraspPlan, approach_waypoints, plan_grasp};
use pinch_control::inhand::{ContactMeasurement, InHandConfig, InHandController, off_apex_rad};
use pinch_kinematics::Side;
use pinch_tactile::{Perceiver, Perception, PerceptionConfig};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// Parameters of an attempt.
#[derive(Debug, Clone, PartialEq)]
pub struct AttemptConfig {
    pub grasp: GraspConfig,
    /// Fingertip centre separation of the open gripper, metres.
    pub open_separation_m: f64,
    /// Closing by touch, as the pipeline's `grasp` state closes ([`TactileClosing`]); `None`:
    /// close straight to `close_separation_m`.
    pub closing: Option<TactileClosing>,
    /// Fingertip centre separation the gripper closes to without `closing`, metres: 26 mm
    /// squeezes a 3 mm object 4 mm into each gel, while two empty gels meet with 2.5 mm each,
    /// below perception's 3 mm.
    pub close_separation_m: f64,
    /// The advance towards the pile stops early once the gels push on the pile with this total
    /// force, newtons: the arm's contact reflex (Franka's default contact thresholds are a few
    /// newtons), which keeps the soft fingertips at the top of the pile instead of ploughing it.
    pub contact_stop_force_n: f64,
    /// Settling time after the lift before the sensors are read, seconds.
    pub sense_wait_s: f64,
    pub perception: PerceptionConfig,
    pub render: RenderOptions,
    pub inhand: InHandConfig,
    /// Run the in-hand controller once something is held.
    pub run_inhand: bool,
    pub quiescent_speed_m_s: f64,
    pub quiescent_hold_s: f64,
    /// A flange or gripper motion that takes longer than this fails the attempt, seconds.
    pub motion_timeout_s: f64,
}

impl Default for AttemptConfig {
    fn default() -> Self {
        Self {
            grasp: GraspConfig::default(),
            open_separation_m: 0.045,
            closing: Some(TactileClosing::default()),
            close_separation_m: 0.026,
            contact_stop_force_n: 8.0,
            sense_wait_s: 0.3,
            perception: PerceptionConfig::default(),
            render: RenderOptions::default(),
            inhand: InHandConfig::default(),
            run_inhand: true,
            quiescent_speed_m_s: 5e-3,
            quiescent_hold_s: 0.1,
            motion_timeout_s: 30.0,
        }
    }
}

/// Why the in-hand control ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum InHandEnd {
    Converged,
    /// The contact estimate passed `InHandConfig::view_edge_rad`.
    AtViewEdge,
    StepLimit,
    /// Perception saw no contact, or the controller refused its input.
    Lost,
}

/// How the in-hand control ended.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InHandOutcome {
    pub end: InHandEnd,
    pub steps: usize,
    /// θ_ab at the first step, where the grasp left the object.
    pub first_theta_ab_deg: f64,
    pub final_theta_ab_deg: f64,
    /// Why it stopped without converging (lost the object, step limit, …).
    pub failure: Option<String>,
}

impl InHandOutcome {
    /// The end after `steps` steps, with θ_ab at the first and the last step, degrees.
    fn ended(end: InHandEnd, steps: usize, [first, last]: [f64; 2], failure: Option<String>) -> Self {
        Self { end, steps, first_theta_ab_deg: first, final_theta_ab_deg: last, failure }
    }

    pub fn converged(&self) -> bool {
        self.end == InHandEnd::Converged
    }
}

/// The record of one attempt.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AttemptOutcome {
    pub index: usize,
    pub plan: Option<GraspPlan>,
    /// Why no grasp was planned (an inadequate depth frame).
    pub plan_error: Option<String>,
    /// Clusters perception found on the right and left sensor after the lift.
    pub clusters_right: usize,
    pub clusters_left: usize,
    /// The sensed outcome: something is held.
    pub sensed_held: bool,
    /// Where the closing by touch stopped (None: closed to a fixed separation).
    pub closing: Option<ClosingOutcome>,
    /// Where the regrip stopped, when nothing was sensed after the lift
    /// ([`TactileClosing::regrip_after_lift`]).
    pub regrip: Option<ClosingOutcome>,
    /// Ground truth: labels of the objects pressed into either gel after the lift.
    pub truth_labels: Vec<u8>,
    pub inhand: Option<InHandOutcome>,
    /// Simulated time of the attempt, seconds.
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub physics_steps: u64,
    pub skipped_steps: u64,
}

impl AttemptOutcome {
    pub fn truth_held(&self) -> bool {
        !self.truth_labels.is_empty()
    }

    /// Sensors and ground truth disagree about whether something is held.
    pub fn disagrees(&self) -> bool {
        self.sensed_held != self.truth_held()
    }
}

/// The controller and perception an attempt uses, built once per run.
pub struct AttemptTools {
    pub perceiver: Perceiver,
    pub controller: InHandController,
}

impl AttemptTools {
    pub fn new(world: &SimWorld, config: &AttemptConfig) -> Result<Self, WorldError> {
        let perceiver = Perceiver::new(world.calibration(), config.perception)
            .map_err(|e| WorldError::Config(format!("perception: {e}")))?;
        let controller = InHandController::new(config.inhand.clone(), world.gripper().model().clone())
            .map_err(|e| WorldError::Config(format!("in-hand controller: {e}")))?;
        Ok(Self { perceiver, controller })
    }

    /// Perception on one simulated fingertip frame.
    pub(super) fn perceive(&self, render: &TactileRender) -> Result<Perception, WorldError> {
        self.perceiver.perceive_depth(&render.depth).map_err(|e| WorldError::Config(format!("perception: {e}")))
    }
}

fn move_flange(world: &mut SimWorld, target: &pinch_core::Pose, config: &AttemptConfig) -> Result<(), String> {
    if world.move_flange_to(target, config.motion_timeout_s) {
        Ok(())
    } else {
        Err(format!("the flange did not reach its target within {} s", config.motion_timeout_s))
    }
}

/// The advance into the pile: stops at the target or on contact (see `contact_stop_force_n`).
fn guarded_move(world: &mut SimWorld, target: &pinch_core::Pose, config: &AttemptConfig) -> Result<(), String> {
    match world.move_flange_until_contact(target, config.contact_stop_force_n, config.motion_timeout_s) {
        Some(_) => Ok(()),
        None => Err(format!("the flange did not reach the pile within {} s", config.motion_timeout_s)),
    }
}

pub(super) fn set_fingers(world: &mut SimWorld, separation_m: f64, config: &AttemptConfig) -> Result<(), String> {
    let q = world.gripper().model().facing_posture(separation_m).map_err(|e| e.to_string())?;
    world.set_joint_targets(&q);
    if world.run_until_gripper_settled(config.motion_timeout_s) {
        Ok(())
    } else {
        Err("the fingers did not reach their targets".into())
    }
}

/// Closes the fingers until the simulated right fingertip (and the left one, with
/// [`TactileClosing::pinch_on_both_fingertips`] or after a touch at the start,
/// [`TactileClosing::touched_at_start_needs_both`]) senses a pinch.
pub(super) fn close_by_touch(
    world: &mut SimWorld,
    tools: &AttemptTools,
    closing: &TactileClosing,
    config: &AttemptConfig,
    index: usize,
) -> Result<ClosingOutcome, WorldError> {
    closing.close(
        world,
        |world, separation| {
            set_fingers(world, separation, config).map_err(|e| WorldError::Config(format!("attempt {index}: {e}")))
        },
        |world, side| {
            let side = usize::from(side == Side::Left);
            let perception = tools.perceive(&world.render_fingertip(side, &config.render)?)?;
            log_closing_clusters(world, side, &perception);
            Ok(closing.senses_pinch(perception.clusters.iter().map(|c| &c.contact_m)))
        },
    )
}

/// A debug event per closing frame: each cluster's contact estimate as its angle off the gel's
/// apex and its elevation in `W` (negative: below the hemisphere's centre, towards the pile),
/// degrees, with its deformation depth, millimetres.
fn log_closing_clusters(world: &SimWorld, side: usize, perception: &Perception) {
    if !tracing::enabled!(tracing::Level::DEBUG) {
        return;
    }
    let (right, left) = world.gripper().fingertips_w();
    let tip = if side == 0 { right } else { left };
    let clusters: Vec<[f64; 3]> = perception
        .clusters
        .iter()
        .map(|c| {
            let off_apex = off_apex_rad(&c.contact_m).to_degrees();
            let elevation = (tip.rotation * c.contact_m.coords).normalize().z.asin().to_degrees();
            [off_apex.round(), elevation.round(), (c.deformation_depth_m * 1e4).round() / 10.0]
        })
        .collect();
    let separation_mm = (right.translation.vector - left.translation.vector).norm() * 1e3;
    let centre_height_mm = tip.translation.vector.z * 1e3;
    tracing::debug!(side, separation_mm, centre_height_mm, ?clusters, "closing frame");
}

/// Lets the lifted grasp settle, then reads both fingertips: the sensed outcome (a cluster on
/// either) goes into `outcome`, the frames are returned for the record.
fn sense_after_lift(
    world: &mut SimWorld,
    tools: &AttemptTools,
    config: &AttemptConfig,
    outcome: &mut AttemptOutcome,
) -> Result<(TactileRender, TactileRender), WorldError> {
    wait(world, config.sense_wait_s, config);
    let right = world.render_fingertip(0, &config.render)?;
    let left = world.render_fingertip(1, &config.render)?;
    outcome.clusters_right = cluster_count(tools, &right)?;
    outcome.clusters_left = cluster_count(tools, &left)?;
    outcome.sensed_held = outcome.clusters_right + outcome.clusters_left > 0;
    Ok((right, left))
}

/// Waits `seconds`, stepping until the world is quiescent (module docs).
pub(super) fn wait(world: &mut SimWorld, seconds: f64, config: &AttemptConfig) {
    world.wait_quiescent(seconds, config.quiescent_speed_m_s, config.quiescent_hold_s);
}

fn measurement(tools: &AttemptTools, render: &TactileRender) -> Result<Option<ContactMeasurement>, WorldError> {
    Ok(tools
        .perceive(render)?
        .largest()
        .map(|c| ContactMeasurement { p_obj_tip_m: c.contact_m, deformation_m: c.deformation_depth_m }))
}

fn cluster_count(tools: &AttemptTools, render: &TactileRender) -> Result<usize, WorldError> {
    Ok(tools.perceive(render)?.clusters.len())
}

/// Ground truth for the debug log: the first held object's centre relative to the fingertips'
/// midpoint, in the gripper frame G, millimetres.
fn held_offset_in_g_mm(world: &SimWorld) -> Option<nalgebra::Vector3<f64>> {
    let held = *world.objects_between_fingertips().first()?;
    let g = world.gripper().base_w();
    let offset =
        g.rotation.inverse() * (world.object_pose(held).translation.vector - world.gripper().fingertip_midpoint_w());
    Some((offset * 1e3).map(|v| (v * 10.0).round() / 10.0))
}

/// The in-hand loop on the simulated right sensor: perceive, step the controller, let the
/// fingers move for one control period, until θ_ab converges or the controller gives up.
pub(super) fn run_inhand(
    world: &mut SimWorld,
    tools: &AttemptTools,
    config: &AttemptConfig,
) -> Result<InHandOutcome, WorldError> {
    let mut steps = 0;
    let (mut first, mut theta) = (f64::NAN, f64::NAN);
    loop {
        let render = world.render_fingertip(0, &config.render)?;
        let m = measurement(tools, &render)?;
        let step = match tools.controller.step(&world.gripper().joints(), m.as_ref()) {
            Ok(step) => step,
            Err(e) => return Ok(InHandOutcome::ended(InHandEnd::Lost, steps, [first, theta], Some(e.to_string()))),
        };
        theta = step.theta_ab_rad.to_degrees();
        if steps == 0 {
            first = theta;
        }
        tracing::debug!(
            step = steps,
            theta_ab_deg = theta,
            deformation_error_mm = step.deformation_error_m * 1e3,
            contact_off_apex_deg = m.map_or(f64::NAN, |m| off_apex_rad(&m.p_obj_tip_m).to_degrees()),
            gel_force_n = world.gel_force_n(),
            contact_tip_mm = ?m.map(|m| (m.p_obj_tip_m.coords * 1e3).map(|v| v.round())),
            held_in_g_mm = ?held_offset_in_g_mm(world),
            limit_touched = step.limit_touched,
            "in-hand control step"
        );
        let end = |end, failure| Ok(InHandOutcome::ended(end, steps, [first, theta], failure));
        if step.converged {
            return end(InHandEnd::Converged, None);
        }
        if step.at_view_edge {
            return end(InHandEnd::AtViewEdge, Some("the contact reached the edge of the sensor's view".into()));
        }
        if steps >= config.inhand.max_steps {
            return end(InHandEnd::StepLimit, Some(format!("no convergence after {steps} steps")));
        }
        world.set_joint_targets(&step.targets);
        world.run_for(config.inhand.dt_s);
        steps += 1;
    }
}

/// Runs one attempt on the world's current pile; a grasped object is removed afterwards (the
/// sorting step). With `record`, the attempt's frames and ground truth are written there.
pub fn run_attempt(
    world: &mut SimWorld,
    tools: &AttemptTools,
    config: &AttemptConfig,
    index: usize,
    record: Option<&Path>,
) -> Result<AttemptOutcome, WorldError> {
    let wall = Instant::now();
    let (t0, taken0, skipped0) = (world.time_s(), world.steps_taken, world.steps_skipped);
    let mut outcome = AttemptOutcome {
        index,
        plan: None,
        plan_error: None,
        clusters_right: 0,
        clusters_left: 0,
        sensed_held: false,
        closing: None,
        regrip: None,
        truth_labels: Vec::new(),
        inhand: None,
        sim_time_s: 0.0,
        wall_time_s: 0.0,
        physics_steps: 0,
        skipped_steps: 0,
    };
    let failed = |e: String| WorldError::Config(format!("attempt {index}: {e}"));
    set_fingers(world, config.open_separation_m, config).map_err(failed)?;
    move_flange(world, &world.home_flange(), config).map_err(failed)?;
    let frame = world.capture_depth();
    let bowl = world.config().bowl.region();
    let mut tactile: Option<(TactileRender, TactileRender)> = None;
    match plan_grasp(&frame, &bowl, &config.grasp) {
        Err(e) => outcome.plan_error = Some(e.to_string()),
        Ok(plan) => {
            outcome.plan = Some(plan);
            let mount = world.gripper().mount();
            for step in approach_waypoints(&plan, &bowl, &config.grasp, &mount) {
                match step {
                    ApproachStep::OpenGripper => {
                        set_fingers(world, config.open_separation_m, config).map_err(failed)?
                    }
                    ApproachStep::MoveFlange { target_w_flange, stage: ApproachStage::Grasp } => {
                        guarded_move(world, &target_w_flange, config).map_err(failed)?
                    }
                    ApproachStep::MoveFlange { target_w_flange, .. } => {
                        move_flange(world, &target_w_flange, config).map_err(failed)?
                    }
                    ApproachStep::CloseGripper => match &config.closing {
                        Some(closing) => outcome.closing = Some(close_by_touch(world, tools, closing, config, index)?),
                        None => set_fingers(world, config.close_separation_m, config).map_err(failed)?,
                    },
                    ApproachStep::Wait { seconds } => wait(world, seconds, config),
                }
            }
            let (mut right, mut left) = sense_after_lift(world, tools, config, &mut outcome)?;
            let regrip = config.closing.zip(outcome.closing).and_then(|(c, stopped)| c.regrip(&stopped));
            if let Some(regrip) = regrip.filter(|_| !outcome.sensed_held) {
                outcome.regrip = Some(close_by_touch(world, tools, &regrip, config, index)?);
                (right, left) = sense_after_lift(world, tools, config, &mut outcome)?;
            }
            let held = world.objects_between_fingertips();
            outcome.truth_labels = held.iter().map(|&i| world.objects()[i].label).collect();
            tactile = Some((right, left));
            if outcome.sensed_held && config.run_inhand {
                outcome.inhand = Some(run_inhand(world, tools, config)?);
            }
            if outcome.sensed_held {
                for i in world.objects_between_fingertips().into_iter().chain(held) {
                    world.remove_object(i);
                }
            }
            set_fingers(world, config.open_separation_m, config).map_err(failed)?;
            wait(world, 0.5, config);
        }
    }
    outcome.sim_time_s = world.time_s() - t0;
    outcome.physics_steps = world.steps_taken - taken0;
    outcome.skipped_steps = world.steps_skipped - skipped0;
    outcome.wall_time_s = wall.elapsed().as_secs_f64();
    if let Some(dir) = record {
        record::write_attempt(dir, &outcome, &frame, tactile.as_ref())
            .map_err(|e| WorldError::Config(format!("recording attempt {index} to {}: {e}", dir.display())))?;
    }
    Ok(outcome)
}
