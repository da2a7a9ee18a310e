//! In-hand control trials: one object pinched in the air, off-centre, then centred by the
//! in-hand controller on the simulated right sensor (§III-D), without the pile.
//!
//! A grasp out of the pile ([`super::attempt`]) leaves the object wherever the closing caught
//! it, after 20–40 s of simulated approach through a 450-object pile; these trials start the
//! controller from seeded, known offsets in an otherwise empty world, so a change to the
//! controller or to the gel is measured over hundreds of starts in minutes (`pinch sim inhand
//! --trials 60`: 30 s on the 2-core machine), and a lost object is told apart into *dropped* (no
//! longer pressed into either gel, by the simulator's ground truth) and *lost from view* (still
//! pressed in, but perception finds no contact).
//!
//! The start: the gripper open and pointing down 0.3 m above the table; the object placed
//! between the fingertips, its local x axis (the long axis of the catalogue's screws and pins)
//! turned by a random angle about the grasp axis G-y, its centre offset from the fingertips'
//! midpoint within the finger plane (G's x–z) by up to `max_offset_m` (with `hold_by_head`, a
//! screw's head centre instead, as grasps out of the pile mostly hold it); the fingers close on it
//! while it is weightless (a free object would fall through the 14 mm gap while they close), to
//! the attempt's fixed 26 mm separation by default: closing by touch stops at the first 3 mm
//! dent, which a screw hanging in the air slips out of, where one lifted out of the pile has
//! been pressed on by the pile below. Then gravity is switched on and, after the same settling
//! wait as after a lift, the controller runs. Small convex objects (the round tablet, the bead,
//! the dowel pin) squirt out of such a pinch before gravity returns and are reported as not
//! sensed; the screws, the pile's objects and the default, are held.

use super::attempt::{
    AttemptConfig, AttemptTools, InHandEnd, InHandOutcome, close_by_touch, run_inhand, set_fingers, wait,
};
use super::{SimWorld, WorldError};
use crate::objects::Geometry;
use crate::tactile::TactileRender;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Parameters of a series of trials.
#[derive(Debug, Clone, PartialEq)]
pub struct InHandTrialConfig {
    /// Largest distance of the object's centre from the fingertips' midpoint at the start,
    /// within the finger plane, metres. Default 6 mm: a contact that far off the fingertips' axis
    /// on the 15.5 mm gel starts the controller near θ_ab ≈ 25°, the middle of what grasps out of
    /// the pile leave (`pinch demo --log pinch_pipeline=debug`: 20–36° at the first step).
    pub max_offset_m: f64,
    /// Closing, perception, rendering and the controller: the same as a grasp attempt's.
    pub attempt: AttemptConfig,
    /// Render both fingertips once more where a trial ends with its object held (converged, at
    /// the view edge or at the step limit) and keep the frames in [`InHandTrial::end_frames`]:
    /// the frames the pipeline would classify, labelled by the one object placed, which is
    /// in-hand training data for the classifier (`pinch sim inhand --dataset DIR`).
    pub keep_end_frames: bool,
    /// Pinch a screw by its head instead of its middle: the head's centre, not the object's,
    /// is placed at the offset, and the shank sticks out sideways, as a screw grasped out of the
    /// pile is mostly held. Objects without a head are pinched by their middle either way.
    pub hold_by_head: bool,
}

impl Default for InHandTrialConfig {
    fn default() -> Self {
        Self {
            max_offset_m: 0.006,
            attempt: AttemptConfig { closing: None, ..AttemptConfig::default() },
            keep_end_frames: false,
            hold_by_head: false,
        }
    }
}

/// How one trial went.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InHandTrial {
    pub label: u8,
    /// The start: the object's offset from the fingertips' midpoint along G's x and z, metres,
    /// and its turn about the grasp axis, degrees.
    pub offset_m: [f64; 2],
    pub turn_deg: f64,
    /// Perception found a contact on either fingertip once the object hung under gravity.
    pub sensed: bool,
    pub inhand: Option<InHandOutcome>,
    /// Ground truth at the end: the object is still pressed into a gel.
    pub held_at_end: bool,
    /// The right and left fingertips' frames at the end, with
    /// [`InHandTrialConfig::keep_end_frames`], when the object ended held and seen.
    #[serde(skip)]
    pub end_frames: Option<Box<[TactileRender; 2]>>,
}

impl InHandTrial {
    pub fn converged(&self) -> bool {
        self.ended(InHandEnd::Converged)
    }

    /// The controller lost the contact and the object had fallen from the fingertips.
    pub fn dropped(&self) -> bool {
        self.ended(InHandEnd::Lost) && !self.held_at_end
    }

    /// The controller lost the contact while the object was still pressed into a gel.
    pub fn unseen(&self) -> bool {
        self.ended(InHandEnd::Lost) && self.held_at_end
    }

    /// The controller stopped rolling with the contact at the edge of the sensor's view
    /// ([`pinch_control::InHandConfig::view_edge_rad`]).
    pub fn at_view_edge(&self) -> bool {
        self.ended(InHandEnd::AtViewEdge)
    }

    pub fn step_limit(&self) -> bool {
        self.ended(InHandEnd::StepLimit)
    }

    fn ended(&self, end: InHandEnd) -> bool {
        self.inhand.as_ref().is_some_and(|o| o.end == end)
    }
}

/// Runs `trials` trials, cycling through `labels`, on a world without a pile. The same seed
/// gives the same starts and, the physics being deterministic, the same outcomes. `each` sees
/// every trial as it ends, and may take its `end_frames` (to write them instead of keeping a
/// few megabytes per trial in the returned list); it can stop the series with an error.
pub fn run_inhand_trials<E: From<WorldError>>(
    world: &mut SimWorld,
    config: &InHandTrialConfig,
    labels: &[u8],
    trials: usize,
    seed: u64,
    mut each: impl FnMut(&mut InHandTrial) -> Result<(), E>,
) -> Result<Vec<InHandTrial>, E> {
    if labels.is_empty() {
        return Err(WorldError::Config("in-hand trials need at least one object label".into()).into());
    }
    // Farther off than a gel's radius, the object starts outside both fingertips, and every
    // trial would end "not sensed" without saying why.
    let gel_radius_m = world.calibration().radius_m();
    if !(config.max_offset_m.is_finite() && (0.0..=gel_radius_m).contains(&config.max_offset_m)) {
        return Err(WorldError::Config(format!(
            "max_offset_m must be in [0, {gel_radius_m}] m (the gel radius), got {}",
            config.max_offset_m
        ))
        .into());
    }
    let tools = AttemptTools::new(world, &config.attempt)?;
    let mut flange = world.home_flange();
    flange.translation.z = TRIAL_HEIGHT_M;
    world.gripper_mut().move_flange_to(flange);
    if !world.run_until_gripper_settled(config.attempt.motion_timeout_s) {
        return Err(WorldError::Config("the flange did not reach the trial pose".into()).into());
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::new();
    for i in 0..trials {
        let mut trial = run_trial(world, &tools, config, labels[i % labels.len()], &mut rng)?;
        each(&mut trial)?;
        out.push(trial);
    }
    Ok(out)
}

/// Height of the flange above the table during the trials, metres.
const TRIAL_HEIGHT_M: f64 = 0.30;

fn run_trial(
    world: &mut SimWorld,
    tools: &AttemptTools,
    config: &InHandTrialConfig,
    label: u8,
    rng: &mut ChaCha8Rng,
) -> Result<InHandTrial, WorldError> {
    let attempt = &config.attempt;
    let failed = |e: String| WorldError::Config(format!("in-hand trial: {e}"));
    set_fingers(world, attempt.open_separation_m, attempt).map_err(failed)?;
    let radius = config.max_offset_m * rng.random::<f64>().sqrt();
    let direction = rng.random_range(0.0..std::f64::consts::TAU);
    let offset_m = [radius * direction.cos(), radius * direction.sin()];
    let turn = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
    let g = world.gripper().base_w();
    let rotation = g.rotation * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), turn);
    let head_shift_m = if config.hold_by_head { head_centre_x_m(label)? } else { 0.0 };
    let at = world.gripper().fingertip_midpoint_w() + g.rotation * Vector3::new(offset_m[0], 0.0, offset_m[1])
        - rotation * Vector3::x() * head_shift_m;
    let object = world.add_object(label, &Isometry3::from_parts(Translation3::from(at), rotation))?;
    world.set_object_weightless(object, true);
    if let Some(closing) = &attempt.closing {
        close_by_touch(world, tools, closing, attempt, 0)?;
    } else {
        set_fingers(world, attempt.close_separation_m, attempt).map_err(failed)?;
    }
    world.set_object_weightless(object, false);
    wait(world, attempt.sense_wait_s, attempt);
    let sensed = [0, 1].into_iter().try_fold(false, |seen, side| {
        let render = world.render_fingertip(side, &attempt.render)?;
        Ok::<_, WorldError>(seen || !tools.perceive(&render)?.clusters.is_empty())
    })?;
    let inhand = if sensed { Some(run_inhand(world, tools, attempt)?) } else { None };
    let held_at_end = world.objects_between_fingertips().contains(&object);
    let seen_at_end = inhand.as_ref().is_some_and(|o| o.end != InHandEnd::Lost);
    let end_frames = if config.keep_end_frames && held_at_end && seen_at_end {
        let [right, left] = [0, 1].map(|side| world.render_fingertip(side, &attempt.render));
        Some(Box::new([right?, left?]))
    } else {
        None
    };
    world.remove_object(object);
    Ok(InHandTrial { label, offset_m, turn_deg: turn.to_degrees(), sensed, inhand, held_at_end, end_frames })
}

/// Where a screw's head centre lies on its object-frame x axis (the head is at +x), metres; 0
/// for an object without a head.
fn head_centre_x_m(label: u8) -> Result<f64, WorldError> {
    Ok(match crate::objects::object(label)?.geometry {
        Geometry::PanHeadScrew { length_m, .. } => 0.5 * length_m,
        _ => 0.0,
    })
}

/// Counts over a series of trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct InHandTally {
    pub trials: usize,
    pub sensed: usize,
    pub converged: usize,
    pub dropped: usize,
    pub unseen: usize,
    pub at_view_edge: usize,
    pub step_limit: usize,
    /// Steps summed over the converged trials.
    pub converged_steps: usize,
}

impl InHandTally {
    pub fn of<'a>(trials: impl IntoIterator<Item = &'a InHandTrial>) -> Self {
        trials.into_iter().fold(Self::default(), |mut t, trial| {
            t.trials += 1;
            t.sensed += usize::from(trial.sensed);
            t.converged += usize::from(trial.converged());
            t.dropped += usize::from(trial.dropped());
            t.unseen += usize::from(trial.unseen());
            t.at_view_edge += usize::from(trial.at_view_edge());
            t.step_limit += usize::from(trial.step_limit());
            t.converged_steps += trial.inhand.as_ref().filter(|o| o.converged()).map_or(0, |o| o.steps);
            t
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn the_head_centre_is_inside_the_screw_head_and_a_pin_has_none() {
        for label in [1, 3, 5, 6, 7, 8] {
            let screw = crate::objects::object(label).unwrap();
            let Geometry::PanHeadScrew { head_diameter_m, .. } = screw.geometry else { panic!("label {label}") };
            let x = head_centre_x_m(label).unwrap();
            assert!(x > 0.0, "label {label}");
            // Inside the head, and just outside its rim a little farther off the axis.
            assert!(screw.sdf(&Point3::new(x, 0.0, 0.0)) < 0.0, "label {label}");
            assert!(screw.sdf(&Point3::new(x, 0.6 * head_diameter_m, 0.0)) > 0.0, "label {label}");
        }
        assert_eq!(head_centre_x_m(20).unwrap(), 0.0);
        assert!(head_centre_x_m(42).is_err());
    }
}
