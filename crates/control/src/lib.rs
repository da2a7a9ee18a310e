//! # pinch-control
//!
//! Maps measurements to commands, and talks to no device:
//!
//! - [`inhand`]: the paper's in-hand orientation controller (§III-D): a damped pseudo-inverse of
//!   the 3×4 task Jacobian, a null-space joint-limit penalty and the θ_ab alignment law.
//! - [`grasp`]: the grasp-pose choice from the wrist depth image (§III-C) and the approach.
//! - [`closing`]: closing the fingers until the right fingertip (or both) senses a pinch.
//! - [`rolling`]: a kinematic rolling-contact model of an object pinched between the two
//!   fingertips, to exercise the controller without the physics engine.

pub mod closing;
pub mod grasp;
pub mod inhand;
pub mod rolling;

pub use closing::{ClosingOutcome, TactileClosing};
pub use grasp::{
    ApproachStage, ApproachStep, BowlRegion, GraspConfig, GraspError, GraspPlan, approach_waypoints, plan_grasp,
};
pub use inhand::{
    ContactMeasurement, ControlError, InHandConfig, InHandController, InHandPlant, InHandRun, InHandStep,
    pinch_extent_m,
};
pub use rolling::{RollingContactModel, RollingParams, RollingTrialConfig, SimulationReport, simulate_trials};
