//! The physics world of the sorting cell (rapier3d): a table, a transparent bowl, a settled pile
//! of catalogue objects, the gripper on the arm's flange with compliant fingertips, and the wrist
//! depth camera and the two DenseTact fingertips rendered from the simulated state.
//!
//! - **Table**: a fixed slab whose top is z = 0 of `W`.
//! - **Bowl** ([`BowlConfig`]): a truncated cone, 150 mm across the rim and 60 mm deep by
//!   default, standing on the table at the origin. Its base is one convex cylinder and its wall
//!   `wall_segments` convex hulls (trapezoidal prisms of the wall's thickness plus an outer
//!   collision skin), never a thin triangle mesh, so 3 mm screws cannot tunnel through it.
//! - **Pile** ([`PileSpec`]): the objects are dropped into the bowl in batches from just above
//!   the current pile, at random positions and orientations (seeded), and stepped until every
//!   one is asleep; objects that bounced out of the bowl are removed and counted. The default is
//!   the paper's demonstration pile, 50 objects each of labels 3, 6 and 8 and 100 each of 1, 5
//!   and 7.
//! - **Gripper** ([`crate::gripper_body`]): kinematic links following FK; the flange follows
//!   Cartesian targets. Fingertip contact is compliant ([`crate::contact`]).
//! - **Units**: rapier simulates the world in millimetres, kilograms and seconds
//!   ([`crate::glam_convert`], which converts to and from SI at the boundary): parry's GJK
//!   mismeasures millimetre shapes in metres, and the pile sat up to 2.6 mm deep in itself.
//! - **Rolling resistance** ([`rolling`]): every rapier contact resists rolling and pivoting
//!   with at most `rolling_resistance_m` × its normal force. rapier has none, and its solver
//!   pumps rolling into round bodies: without it a lone screw on the floor rolls in circles
//!   for ever.
//! - **Stepping**: rapier at `dt_s` (1 ms: the gel contact of a gram-sized object is stiff), with
//!   one solver substep of four PGS iterations. While the gripper is more than `near_margin_m`
//!   above the pile and no gel has touched anything for `linger_s`, nothing touches the pile:
//!   the world only moves the kinematic bodies and advances the clock, without a rapier step. A
//!   settled pile is at rest (the default pile of seed 1, woken and stepped for 2 s with no
//!   gripper near, falls asleep and no object moves 0.1 mm: `tests/sim/world_pile.rs`), so
//!   this is what rapier would do, at no cost. rapier is built with its
//!   `parallel` feature, which spreads a step's contact updates and the solver's constraint
//!   colours over rayon's current thread pool; its results do not depend on the pool's size
//!   (tested: one thread against three), so a seed gives the same attempts on any machine.
//! - **Active region**: while rapier steps, the objects whose bounding sphere comes within
//!   `active_margin_m` of either gel hemisphere, and objects faster than 5 cm/s, are dynamic;
//!   the rest of the pile is fixed in place. Objects are activated as soon as they enter that
//!   reach, and fixed again at a refresh every 50 ms. The gel can only touch an active object,
//!   and the margin (10 mm) lets the first ring of neighbours give way to what the gel pushes;
//!   what lies farther is moved within an attempt only through chains of contacts, which a
//!   settled pile barely transmits. After the lift only the held objects stay active. This
//!   bounds a step's cost by the fingertips' neighbourhood, not by the pile. (At the first grasp
//!   of the default pile, seed 0, the fingertips' reach holds about 210 of the 450 objects; the
//!   earlier region, a sphere of 60 mm around the point between the fingertips, held about 350,
//!   and the grasp took about 30 % longer.)
//!
//! Frames and units are DESIGN.md's: `W` z up with the table top at z = 0, SI throughout.

pub mod attempt;
pub mod devices;
mod gel_contact;
pub mod inhand_trial;
mod record;
mod rolling;

use crate::camera::{DepthScene, WristCameraConfig, render_depth};
use crate::contact::GelContactParams;
use crate::glam_convert::{
    length_to_rapier as mm, pose_from_rapier, pose_to_rapier, vector_from_rapier, vector_to_rapier,
};
use crate::gripper_body::{FlangeLimits, GRIPPER_TAG, GripperBody};
use crate::objects::{self, CollisionGeometry, ObjectError};
use crate::tactile::{Indenter, RenderError, RenderOptions, TactileRender, render_indenters_visible};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use pinch_core::{DepthFrame, GripperJoints, Pose};
use pinch_kinematics::{GripperModel, KinematicsError};
use pinch_tactile::sensor::Calibration;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;
use std::fmt;
use std::str::FromStr;
use thiserror::Error;

pub use attempt::{AttemptConfig, AttemptOutcome, AttemptTools, InHandEnd, InHandOutcome, run_attempt};
pub use devices::{SimArm, SimCell, SimClock, SimDepthCamera, SimGripper, SimGroundTruth, SimTactileSensor};
pub use inhand_trial::{InHandTally, InHandTrial, InHandTrialConfig, run_inhand_trials};

/// Collider user-data tags (low byte); objects carry their index in the bits above.
pub const TABLE_TAG: u128 = 1;
pub const BOWL_TAG: u128 = 2;
pub const OBJECT_TAG: u128 = 4;

/// Why the world could not be built or driven.
#[derive(Debug, Error)]
pub enum WorldError {
    #[error("object spec {spec:?}: {detail}")]
    ObjectSpec { spec: String, detail: String },
    #[error(transparent)]
    Object(#[from] ObjectError),
    #[error("world config: {0}")]
    Config(String),
    #[error(transparent)]
    Kinematics(#[from] KinematicsError),
    #[error("tactile render: {0}")]
    Render(#[from] RenderError),
}

/// The bowl's dimensions and place, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BowlConfig {
    /// Inner diameter of the rim.
    pub rim_diameter_m: f64,
    /// Inner diameter of the flat bottom.
    pub bottom_diameter_m: f64,
    /// From the inner bottom to the rim.
    pub depth_m: f64,
    /// Thickness of the base and the wall.
    pub wall_thickness_m: f64,
    /// Extra collision thickness outside the wall, so that nothing tunnels.
    pub collision_skin_m: f64,
    pub wall_segments: usize,
    /// Centre of the bowl's footprint on the table, `W`.
    pub centre_xy_m: [f64; 2],
}

impl Default for BowlConfig {
    fn default() -> Self {
        Self {
            rim_diameter_m: 0.150,
            bottom_diameter_m: 0.090,
            depth_m: 0.060,
            wall_thickness_m: 0.003,
            collision_skin_m: 0.010,
            wall_segments: 32,
            centre_xy_m: [0.0, 0.0],
        }
    }
}

impl BowlConfig {
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("rim_diameter_m", self.rim_diameter_m),
            ("bottom_diameter_m", self.bottom_diameter_m),
            ("depth_m", self.depth_m),
            ("wall_thickness_m", self.wall_thickness_m),
        ];
        if let Some((name, v)) = pinch_core::params::first_not_positive(&positive) {
            return Err(format!("bowl `{name}` must be positive, got {v} m"));
        }
        if self.bottom_diameter_m > self.rim_diameter_m {
            return Err(format!(
                "bowl bottom Ø{} m is wider than its rim Ø{} m",
                self.bottom_diameter_m, self.rim_diameter_m
            ));
        }
        if self.wall_segments < 8 || self.collision_skin_m.is_nan() || self.collision_skin_m < 0.0 {
            return Err("bowl needs at least 8 wall segments and a collision skin ≥ 0".into());
        }
        Ok(())
    }

    /// Height of the inner bottom above the table.
    pub fn floor_z(&self) -> f64 {
        self.wall_thickness_m
    }

    /// Height of the rim above the table.
    pub fn rim_z(&self) -> f64 {
        self.floor_z() + self.depth_m
    }

    /// Inner radius of the wall at height `z`.
    pub fn inner_radius_at(&self, z: f64) -> f64 {
        let t = ((z - self.floor_z()) / self.depth_m).clamp(0.0, 1.0);
        0.5 * (self.bottom_diameter_m + t * (self.rim_diameter_m - self.bottom_diameter_m))
    }

    /// Centre of the rim, `W` (the grasp planner's p_cen).
    pub fn rim_centre_w(&self) -> Point3<f64> {
        Point3::new(self.centre_xy_m[0], self.centre_xy_m[1], self.rim_z())
    }

    /// The bowl as the grasp planner sees it: the rim's centre and radius.
    pub fn region(&self) -> pinch_control::grasp::BowlRegion {
        pinch_control::grasp::BowlRegion { rim_centre_w: self.rim_centre_w(), rim_radius_m: 0.5 * self.rim_diameter_m }
    }
}

/// The most objects a pile may hold: ten times the paper's 450, far more than a 150 mm bowl
/// takes (the rest would be dropped onto the table), and a bound on the world's memory.
pub const MAX_PILE_OBJECTS: usize = 4500;

/// How many objects of which labels make the pile, e.g. `3:50,6:50,8:50,1:100,5:100,7:100`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PileSpec(pub Vec<(u8, usize)>);

impl PileSpec {
    /// The paper's demonstration pile: 50 each of labels 3, 6, 8 and 100 each of 1, 5, 7.
    pub fn paper() -> Self {
        Self(vec![(3, 50), (6, 50), (8, 50), (1, 100), (5, 100), (7, 100)])
    }

    pub fn total(&self) -> usize {
        self.0.iter().fold(0usize, |total, (_, n)| total.saturating_add(*n))
    }

    /// Whether the pile can be built: known labels and at most [`MAX_PILE_OBJECTS`] objects. An
    /// empty pile is a valid world (the in-hand trials' empty cell), though not a valid `--objects`.
    pub fn check(&self) -> Result<(), String> {
        if let Some((label, _)) = self.0.iter().find(|(label, _)| objects::object(*label).is_err()) {
            return Err(format!("label {label} is not in the catalogue (1–20)"));
        }
        match self.total() {
            n if n > MAX_PILE_OBJECTS => {
                Err(format!("the pile would hold {n} objects; a pile holds at most {MAX_PILE_OBJECTS}"))
            }
            _ => Ok(()),
        }
    }

    /// Each label's share of the pile, in spec order.
    pub fn shares(&self) -> Vec<(u8, f64)> {
        let total = self.total().max(1) as f64;
        self.0.iter().map(|(l, n)| (*l, *n as f64 / total)).collect()
    }
}

impl Default for PileSpec {
    fn default() -> Self {
        Self::paper()
    }
}

impl fmt::Display for PileSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self.0.iter().map(|(l, n)| format!("{l}:{n}")).collect();
        f.write_str(&parts.join(","))
    }
}

impl FromStr for PileSpec {
    type Err = WorldError;

    fn from_str(spec: &str) -> Result<Self, WorldError> {
        let bad = |detail: String| WorldError::ObjectSpec { spec: spec.to_string(), detail };
        let mut entries: Vec<(u8, usize)> = Vec::new();
        for part in spec.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (label, count) =
                part.split_once(':').ok_or_else(|| bad(format!("entry {part:?} is not LABEL:COUNT (e.g. 3:50)")))?;
            let label: u8 = label.trim().parse().map_err(|_| bad(format!("label {label:?} is not a number 1–20")))?;
            objects::object(label).map_err(|e| bad(e.to_string()))?;
            let count: i64 = count
                .trim()
                .parse()
                .map_err(|_| bad(format!("count {count:?} of label {label} is not a whole number")))?;
            if count < 0 {
                return Err(bad(format!("count {count} of label {label} is negative")));
            }
            match entries.iter_mut().find(|(l, _)| *l == label) {
                Some(entry) => entry.1 = entry.1.saturating_add(count as usize),
                None => entries.push((label, count as usize)),
            }
        }
        let pile = Self(entries);
        if pile.total() == 0 {
            return Err(bad("the pile would be empty; give at least one LABEL:COUNT with COUNT > 0".into()));
        }
        pile.check().map_err(bad)?;
        Ok(pile)
    }
}

/// Every parameter of the world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WorldConfig {
    pub bowl: BowlConfig,
    pub pile: PileSpec,
    /// Seed of the pile's drop and of the sensors' noise.
    pub seed: u64,
    /// Physics step while the gripper can touch something, seconds.
    pub dt_s: f64,
    /// Physics step while the pile is dropped and settles (no gel contact), seconds.
    pub settle_dt_s: f64,
    /// The pile is given at most this much simulated time to fall asleep, seconds.
    pub settle_max_s: f64,
    /// Objects dropped per batch.
    pub drop_batch: usize,
    pub gel: GelContactParams,
    /// Friction between objects, and between objects and the bowl and table.
    pub object_friction: f64,
    /// Linear and angular velocity damping of the objects, 1/s: air drag and, chiefly, a
    /// stand-in for the rolling resistance rapier does not model (round shanks roll forever).
    pub object_damping: [f64; 2],
    pub flange_limits: FlangeLimits,
    pub camera: WristCameraConfig,
    /// `T_F_G`: the gripper base on the flange.
    pub gripper_mount: Pose,
    /// Rapier is stepped when the gripper comes closer than this above the pile, metres.
    pub near_margin_m: f64,
    /// ... and for this long after the gripper was last near or an object last touched a gel,
    /// seconds, so that released objects come to rest.
    pub linger_s: f64,
    /// The fastest rapier pushes overlapping objects apart, m/s (its `max_corrective_velocity`;
    /// the default is rapier's, 3 length units per second). At 2 mm/s objects pressed by the
    /// gel sank into the pile instead of deforming the gel (measured before the world was in
    /// millimetres: over the first 12 attempts of seed 1 the tactile closing sensed no pinch
    /// in 7, against 1–2 at the default).
    pub max_corrective_speed_m_s: f64,
    /// While rapier is stepped, an object whose bounding sphere is farther than this from both
    /// gel hemispheres is held fixed (module docs), metres.
    pub active_margin_m: f64,
    /// Rolling-resistance length of every rapier contact (objects, bowl, table, finger links):
    /// a contact with normal force N resists rolling and pivoting with a torque of at most
    /// this × N ([`rolling`]), metres. 50 µm is c_rr = 0.025 for a 2 mm screw shank on the
    /// bowl (threads and a plastic bowl: hardened steel on steel is about 0.001); it also has
    /// to exceed the 12–22 µm of rolling that rapier's contact solver pumps into round bodies.
    pub rolling_resistance_m: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            bowl: BowlConfig::default(),
            pile: PileSpec::paper(),
            seed: 0,
            dt_s: 1.0e-3,
            settle_dt_s: 2.0e-3,
            settle_max_s: 6.0,
            drop_batch: 60,
            gel: GelContactParams::default(),
            object_friction: 0.4,
            object_damping: [0.5, 3.0],
            flange_limits: FlangeLimits::default(),
            camera: WristCameraConfig::default(),
            gripper_mount: Pose::identity(),
            near_margin_m: 0.02,
            linger_s: 0.5,
            active_margin_m: 0.01,
            max_corrective_speed_m_s: 0.03,
            rolling_resistance_m: 5.0e-5,
        }
    }
}

impl WorldConfig {
    pub fn validate(&self) -> Result<(), WorldError> {
        let err = WorldError::Config;
        self.bowl.validate().map_err(err)?;
        self.pile.check().map_err(|e| WorldError::Config(format!("pile: {e}")))?;
        self.gel.validate().map_err(|e| WorldError::Config(format!("gel: {e}")))?;
        self.flange_limits.validate().map_err(WorldError::Config)?;
        self.camera.validate().map_err(WorldError::Config)?;
        if !(self.dt_s > 0.0 && self.dt_s <= 0.005 && self.settle_dt_s > 0.0 && self.settle_dt_s <= 0.01) {
            return Err(WorldError::Config(format!(
                "time steps must be in (0, 5] ms and (0, 10] ms, got {} s and {} s",
                self.dt_s, self.settle_dt_s
            )));
        }
        let at_least_zero = [
            ("near_margin_m", self.near_margin_m),
            ("linger_s", self.linger_s),
            ("active_margin_m", self.active_margin_m),
            ("rolling_resistance_m", self.rolling_resistance_m),
        ];
        if let Some((name, value)) = pinch_core::params::first_negative(&at_least_zero) {
            return Err(WorldError::Config(format!("`{name}` must be finite and ≥ 0, got {value}")));
        }
        let positive =
            [("settle_max_s", self.settle_max_s), ("max_corrective_speed_m_s", self.max_corrective_speed_m_s)];
        if let Some((name, value)) = pinch_core::params::first_not_positive(&positive) {
            return Err(WorldError::Config(format!("`{name}` must be finite and positive, got {value}")));
        }
        if self.drop_batch == 0 {
            return Err(WorldError::Config("`drop_batch` must be at least 1, got 0".into()));
        }
        Ok(())
    }
}

/// One object of the pile.
#[derive(Debug, Clone)]
pub struct ObjectBody {
    pub label: u8,
    pub body: RigidBodyHandle,
    /// Per collider: its curvature radius for the gel's Hertz law, metres.
    colliders: Vec<(ColliderHandle, f64)>,
    pub bounding_radius_m: f64,
    /// Removed from the world (grasped and sorted, or fell out of the bowl).
    pub removed: bool,
}

/// What one fingertip presses on, for the renderer and the ground truth.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FingertipContact {
    /// Indices of objects overlapping the gel, with their deepest overlap, metres.
    pub touching: Vec<(usize, f64)>,
    /// Normal force of the gel on each touching object, newtons (last step).
    pub force_n: Vec<f64>,
}

/// Statistics of the pile after it settled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SettleReport {
    pub dropped: usize,
    /// Objects that left the bowl while falling and were removed.
    pub escaped: usize,
    pub simulated_s: f64,
    pub all_asleep: bool,
    pub max_speed_m_s: f64,
    /// Highest point of any object's bounding sphere, metres above the table.
    pub pile_top_z_m: f64,
}

/// The simulated cell.
pub struct SimWorld {
    config: WorldConfig,
    calibration: Calibration,
    physics: PhysicsWorld,
    objects: Vec<ObjectBody>,
    gripper: GripperBody,
    time_s: f64,
    /// Rapier steps taken and steps skipped (nothing could touch).
    pub steps_taken: u64,
    pub steps_skipped: u64,
    contacts: [FingertipContact; 2],
    previous_tips: (Isometry3<f64>, Isometry3<f64>),
    captures: u64,
    settle: Option<SettleReport>,
    pile_top_z: f64,
    /// When the gripper was last near the pile or a gel last touched an object, seconds.
    last_interaction_s: f64,
    /// Whether the last step ran rapier.
    stepping: bool,
    /// Objects released outside the bowl's footprint (module docs: the bins).
    left_bowl: Vec<LeftBowl>,
}

/// An object that was let go outside the bowl's footprint: it falls into whatever lies below
/// (a bin), and the world takes it out rather than simulate the fall.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LeftBowl {
    pub index: usize,
    pub label: u8,
    /// Where it was let go, `W`, metres.
    pub position_w: [f64; 3],
    pub time_s: f64,
}

impl SimWorld {
    /// Builds the table, bowl and gripper, then drops and settles the pile.
    pub fn new(config: WorldConfig, calibration: Calibration) -> Result<Self, WorldError> {
        let mut world = Self::empty(config, calibration)?;
        world.drop_pile()?;
        Ok(world)
    }

    /// The world without a pile (for tests that place objects themselves).
    pub fn empty(config: WorldConfig, calibration: Calibration) -> Result<Self, WorldError> {
        config.validate()?;
        let gravity = vector_to_rapier(&Vector3::new(0.0, 0.0, -9.81));
        let mut physics = PhysicsWorld { gravity, ..PhysicsWorld::default() };
        physics.integration_parameters.dt = config.dt_s as f32;
        physics.integration_parameters.length_unit = mm(LENGTH_UNIT_M);
        // One solver substep per step: the gel impulses are applied once per step, and with
        // rapier's substeps gravity would act between them and a held object would creep by
        // (n − 1)/2n·g·dt² per step. The 1 ms step is already finer than rapier's default
        // substep (60 Hz / 4).
        physics.integration_parameters.num_solver_iterations = 1;
        physics.integration_parameters.num_internal_pgs_iterations = 4;
        physics.integration_parameters.normalized_max_corrective_velocity =
            (config.max_corrective_speed_m_s / LENGTH_UNIT_M) as f32;
        add_table(&mut physics);
        add_bowl(&mut physics, &config.bowl, config.object_friction);
        let model = GripperModel::pinch()?;
        let open = model.facing_posture(0.045)?;
        let flange = home_flange(&config);
        config.camera.check_sees(&flange, &config.bowl.rim_centre_w(), "bowl").map_err(WorldError::Config)?;
        let gripper = GripperBody::new(
            model,
            config.gripper_mount,
            config.flange_limits,
            flange,
            open,
            calibration.radius_m(),
            &mut physics.bodies,
            &mut physics.colliders,
        );
        let tips = gripper.fingertips_w();
        let empty = FingertipContact { touching: Vec::new(), force_n: Vec::new() };
        Ok(Self {
            config,
            calibration,
            physics,
            objects: Vec::new(),
            gripper,
            time_s: 0.0,
            steps_taken: 0,
            steps_skipped: 0,
            contacts: [empty.clone(), empty],
            previous_tips: tips,
            captures: 0,
            settle: None,
            pile_top_z: 0.0,
            last_interaction_s: 0.0,
            stepping: false,
            left_bowl: Vec::new(),
        })
    }

    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    pub fn calibration(&self) -> &Calibration {
        &self.calibration
    }

    pub fn gripper(&self) -> &GripperBody {
        &self.gripper
    }

    pub fn gripper_mut(&mut self) -> &mut GripperBody {
        &mut self.gripper
    }

    /// Simulated time, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn settle_report(&self) -> Option<SettleReport> {
        self.settle
    }

    /// All objects ever added (removed ones flagged).
    pub fn objects(&self) -> &[ObjectBody] {
        &self.objects
    }

    /// Objects still in the world.
    pub fn remaining(&self) -> impl Iterator<Item = (usize, &ObjectBody)> {
        self.objects.iter().enumerate().filter(|(_, o)| !o.removed)
    }

    /// The object frame in `W`.
    pub fn object_pose(&self, index: usize) -> Isometry3<f64> {
        pose_from_rapier(self.physics.bodies[self.objects[index].body].position())
    }

    /// Linear speed of the object's centre of mass, m/s.
    pub fn object_speed(&self, index: usize) -> f64 {
        vector_from_rapier(self.physics.bodies[self.objects[index].body].linvel()).norm()
    }

    pub fn object_asleep(&self, index: usize) -> bool {
        self.physics.bodies[self.objects[index].body].is_sleeping()
    }

    /// The total normal force of both gels on objects in the last step, newtons.
    pub fn gel_force_n(&self) -> f64 {
        self.contacts.iter().flat_map(|c| c.force_n.iter()).sum()
    }

    /// The per-fingertip contact state of the last step (right, left).
    pub fn fingertip_contacts(&self) -> &[FingertipContact; 2] {
        &self.contacts
    }

    /// Adds one object at `pose_w` (dynamic, with the catalogue's mass) and returns its index.
    pub fn add_object(&mut self, label: u8, pose_w: &Isometry3<f64>) -> Result<usize, WorldError> {
        let object = objects::object(label)?;
        let index = self.objects.len();
        let shapes: Vec<(ColliderBuilder, f64)> =
            object.collision_shapes().iter().filter_map(object_collider).collect();
        let volume: f64 = shapes.iter().map(|(b, _)| f64::from(b.shape.mass_properties(1.0).mass())).sum();
        let density = object.mass_kg() / volume.max(1e-15);
        let body = RigidBodyBuilder::dynamic()
            .pose(pose_to_rapier(pose_w))
            .linear_damping(self.config.object_damping[0] as f32)
            .angular_damping(self.config.object_damping[1] as f32)
            .user_data(index as u128);
        let body = self.physics.bodies.insert(body);
        let mut colliders = Vec::new();
        for (builder, radius) in shapes {
            let collider = builder
                .density(density as f32)
                .friction(self.config.object_friction as f32)
                .user_data(OBJECT_TAG | ((index as u128) << 8));
            colliders
                .push((self.physics.colliders.insert_with_parent(collider, body, &mut self.physics.bodies), radius));
        }
        self.objects.push(ObjectBody {
            label,
            body,
            colliders,
            bounding_radius_m: object.bounding_radius_m(),
            removed: false,
        });
        self.last_interaction_s = self.time_s;
        self.stepping = true;
        Ok(index)
    }

    /// Holds object `index` fixed where it is. Its colliders move to a new fixed body rather
    /// than the body being switched with `set_body_type`: rapier 0.36 leaves a body switched
    /// to fixed in its awake island, where every step recomputes its AABBs and revisits its
    /// contact pairs (with the whole default pile switched, a step with nothing moving took
    /// 0.61 ms instead of 0.075 ms). Moving the colliders keeps their handles, offsets and
    /// contact pairs.
    fn fix_object(&mut self, index: usize) {
        let old = self.objects[index].body;
        let body = &self.physics.bodies[old];
        let fixed = RigidBodyBuilder::fixed()
            .pose(*body.position())
            .linear_damping(body.linear_damping())
            .angular_damping(body.angular_damping())
            .user_data(body.user_data);
        let new = self.physics.bodies.insert(fixed);
        for (collider, _) in &self.objects[index].colliders {
            self.physics.colliders.set_parent(*collider, Some(new), &mut self.physics.bodies);
        }
        self.physics.remove_body_with_colliders(old, false);
        self.objects[index].body = new;
    }

    /// Switches gravity off (or back on) for object `index`, as if it were held in place; the
    /// in-hand trials close the fingers on an object placed in the air.
    pub fn set_object_weightless(&mut self, index: usize, weightless: bool) {
        let Some(object) = self.objects.get(index).filter(|o| !o.removed) else { return };
        let scale = if weightless { 0.0 } else { 1.0 };
        self.physics.bodies[object.body].set_gravity_scale(scale, true);
        self.stepping = true;
    }

    /// Removes an object (grasped and sorted): its body leaves the simulation.
    pub fn remove_object(&mut self, index: usize) {
        let Some(object) = self.objects.get_mut(index) else { return };
        if object.removed {
            return;
        }
        object.removed = true;
        self.physics.remove_body(object.body);
        self.physics.wake_up_all(false);
        self.update_pile_top();
    }

    fn drop_pile(&mut self) -> Result<(), WorldError> {
        let mut labels: Vec<u8> = self.config.pile.0.iter().flat_map(|(l, n)| std::iter::repeat_n(*l, *n)).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed);
        labels.shuffle(&mut rng);
        let bowl = self.config.bowl;
        let centre = Vector3::new(bowl.centre_xy_m[0], bowl.centre_xy_m[1], 0.0);
        self.physics.integration_parameters.dt = self.config.settle_dt_s as f32;
        self.physics.integration_parameters.num_solver_iterations = 2;
        let mut simulated = 0.0;
        let batch_time = 0.25;
        for batch in labels.chunks(self.config.drop_batch) {
            self.update_pile_top();
            let base_z = self.pile_top_z.max(bowl.floor_z()) + 0.012;
            let spacing = 0.016;
            let mut slots: Vec<Vector3<f64>> = Vec::new();
            let mut layer = 0;
            while slots.len() < batch.len() {
                let z = base_z + layer as f64 * spacing;
                let radius = bowl.inner_radius_at(z.min(bowl.rim_z())) - 0.010;
                let n = (radius / spacing).floor() as i64;
                for i in -n..=n {
                    for j in -n..=n {
                        let (x, y) = (i as f64 * spacing, j as f64 * spacing);
                        if x.hypot(y) <= radius {
                            slots.push(Vector3::new(x, y, z));
                        }
                    }
                }
                layer += 1;
            }
            slots.truncate(batch.len());
            for (label, slot) in batch.iter().zip(&slots) {
                let jitter = Vector3::new(rng.random_range(-0.003..0.003), rng.random_range(-0.003..0.003), 0.0);
                let axis =
                    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
                let rotation = UnitQuaternion::from_scaled_axis(axis.normalize() * rng.random_range(0.0..TAU));
                let pose = Isometry3::from_parts(Translation3::from(centre + slot + jitter), rotation);
                self.add_object(*label, &pose)?;
            }
            simulated += self.run_free(batch_time);
        }
        // Settle with heavy damping (a numerical device: it only removes energy), then restore
        // the objects' own damping for what follows.
        self.physics.integration_parameters.num_solver_iterations = 4;
        self.set_object_damping([20.0, 40.0]);
        let mut all_asleep = false;
        while simulated < self.config.settle_max_s {
            simulated += self.run_free(0.1);
            if self.remaining().all(|(i, _)| self.object_asleep(i)) {
                all_asleep = true;
                break;
            }
        }
        self.set_object_damping(self.config.object_damping);
        self.physics.integration_parameters.dt = self.config.dt_s as f32;
        self.physics.integration_parameters.num_solver_iterations = 1;
        let escaped: Vec<usize> = self
            .remaining()
            .filter(|(i, _)| !self.inside_bowl(&self.object_pose(*i).translation.vector))
            .map(|(i, _)| i)
            .collect();
        for &i in &escaped {
            self.remove_object(i);
        }
        self.update_pile_top();
        let max_speed = self.remaining().map(|(i, _)| self.object_speed(i)).fold(0.0, f64::max);
        self.settle = Some(SettleReport {
            dropped: labels.len(),
            escaped: escaped.len(),
            simulated_s: simulated,
            all_asleep,
            max_speed_m_s: max_speed,
            pile_top_z_m: self.pile_top_z,
        });
        Ok(())
    }

    fn set_object_damping(&mut self, damping: [f64; 2]) {
        for object in self.objects.iter().filter(|o| !o.removed) {
            let body = &mut self.physics.bodies[object.body];
            body.set_linear_damping(damping[0] as f32);
            body.set_angular_damping(damping[1] as f32);
        }
    }

    /// Whether a point lies inside the bowl's cavity (with 2 mm slack).
    pub fn inside_bowl(&self, p: &Vector3<f64>) -> bool {
        let bowl = &self.config.bowl;
        let r = (p.x - bowl.centre_xy_m[0]).hypot(p.y - bowl.centre_xy_m[1]);
        p.z >= bowl.floor_z() - 0.002 && p.z <= bowl.rim_z() + 0.05 && r <= bowl.inner_radius_at(p.z) + 0.002
    }

    /// Steps only rapier (no gripper motion, no gel) for `seconds`; returns the simulated time.
    fn run_free(&mut self, seconds: f64) -> f64 {
        let dt = f64::from(self.physics.integration_parameters.dt);
        let steps = (seconds / dt).round().max(1.0) as usize;
        for _ in 0..steps {
            self.step_rapier();
            self.steps_taken += 1;
        }
        self.time_s += steps as f64 * dt;
        steps as f64 * dt
    }

    fn update_pile_top(&mut self) {
        let floor = self.config.bowl.floor_z();
        self.pile_top_z = self
            .remaining()
            .map(|(_, o)| vector_from_rapier(self.physics.bodies[o.body].translation()).z + o.bounding_radius_m)
            .filter(|z| z.is_finite())
            .fold(floor, f64::max);
    }

    /// Highest point of the pile (bounding spheres), metres above the table.
    pub fn pile_top_z(&self) -> f64 {
        self.pile_top_z
    }

    /// Whether a rapier step can change anything: the gripper is near the pile, a gel touches
    /// an object, or either happened less than `linger_s` ago.
    fn needs_physics(&mut self) -> bool {
        let touching = self.contacts.iter().any(|c| !c.touching.is_empty());
        if touching || self.gripper.lowest_z() < self.pile_top_z + self.config.near_margin_m {
            self.last_interaction_s = self.time_s;
        }
        self.time_s - self.last_interaction_s < self.config.linger_s
    }

    /// Makes the objects near the fingertips dynamic and, with `fix_far`, fixes the others
    /// (module docs). Activating is cheap and done every step, so that a fast gripper never
    /// meets a fixed object; fixing rebuilds the body and waits for the refresh.
    fn activate_near_gripper(&mut self, fix_far: bool) {
        let (r, l) = self.gripper.fingertips_w();
        let tips = [r.translation.vector, l.translation.vector];
        let reach = self.calibration.radius_m() + self.config.active_margin_m;
        // Read through `&`: rapier's `IndexMut` marks a body modified, and a modified body has
        // its colliders' AABBs and contact pairs recomputed in the next step.
        let changes: Vec<(usize, bool)> = self
            .remaining()
            .filter_map(|(index, object)| {
                let body = &self.physics.bodies[object.body];
                let p = vector_from_rapier(body.translation());
                let moving = body.is_dynamic() && vector_from_rapier(body.linvel()).norm() > 0.05;
                let near = tips.iter().any(|t| (p - t).norm() <= reach + object.bounding_radius_m) || moving;
                (near != body.is_dynamic() && (near || fix_far)).then_some((index, near))
            })
            .collect();
        for (index, near) in changes {
            if near {
                self.physics.bodies[self.objects[index].body].set_body_type(RigidBodyType::Dynamic, true);
            } else {
                self.fix_object(index);
            }
        }
    }

    /// Advances the world by one step of `dt_s`: gel contact, gripper motion, rapier.
    pub fn step(&mut self) {
        let dt = self.config.dt_s;
        let physics = self.needs_physics();
        if physics {
            let refresh = !self.stepping || self.steps_taken.is_multiple_of(ACTIVE_REFRESH_STEPS);
            self.activate_near_gripper(refresh);
        }
        self.stepping = physics;
        if !physics {
            self.gripper.advance(dt, &mut self.physics.bodies, false);
            self.previous_tips = self.gripper.fingertips_w();
            self.contacts = Default::default();
            self.time_s += dt;
            self.steps_skipped += 1;
            return;
        }
        let tips_before = self.gripper.fingertips_w();
        self.gripper.advance(dt, &mut self.physics.bodies, true);
        let tips_after = self.gripper.fingertips_w();
        self.apply_gel_contacts(&tips_before, &tips_after, dt);
        self.step_rapier();
        self.previous_tips = tips_after;
        self.time_s += dt;
        self.steps_taken += 1;
        self.take_out_released_outside_bowl();
        if self.steps_taken.is_multiple_of(50) {
            self.update_pile_top();
        }
    }

    /// Objects let go outside the bowl's footprint so far, in the order they left.
    pub fn left_bowl(&self) -> &[LeftBowl] {
        &self.left_bowl
    }

    /// Removes moving objects that no gel touches and that lie outside the bowl's rim circle:
    /// released over a bin (or knocked out of the bowl).
    fn take_out_released_outside_bowl(&mut self) {
        let bowl = &self.config.bowl;
        let rim_radius = 0.5 * bowl.rim_diameter_m + bowl.wall_thickness_m + bowl.collision_skin_m;
        let touched: Vec<usize> = self.contacts.iter().flat_map(|c| c.touching.iter().map(|(i, _)| *i)).collect();
        let outside: Vec<usize> = self
            .remaining()
            .filter(|(i, o)| self.physics.bodies[o.body].is_dynamic() && !touched.contains(i))
            .filter(|(i, _)| {
                let p = self.object_pose(*i).translation.vector;
                (p.x - bowl.centre_xy_m[0]).hypot(p.y - bowl.centre_xy_m[1]) > rim_radius
            })
            .map(|(i, _)| i)
            .collect();
        for index in outside {
            let p = self.object_pose(index).translation.vector;
            let label = self.objects[index].label;
            self.left_bowl.push(LeftBowl { index, label, position_w: [p.x, p.y, p.z], time_s: self.time_s });
            self.remove_object(index);
        }
    }

    /// Steps for up to `seconds`; once the world is quiescent (every object asleep or slower
    /// than `speed_m_s`, the gripper at its targets) for `hold_s`, only the clock advances for
    /// the rest, since a world at rest stays at rest.
    pub fn wait_quiescent(&mut self, seconds: f64, speed_m_s: f64, hold_s: f64) {
        let start = self.phase_start();
        let end = self.time_s + seconds;
        let mut quiet_since: Option<f64> = None;
        while self.time_s < end {
            self.step();
            if self.quiescent(speed_m_s) {
                let since = *quiet_since.get_or_insert(self.time_s);
                if self.time_s - since >= hold_s {
                    self.advance_clock(end - self.time_s);
                    break;
                }
            } else {
                quiet_since = None;
            }
        }
        self.log_phase("wait", start);
    }

    fn phase_start(&self) -> PhaseStart {
        PhaseStart { wall: std::time::Instant::now(), time_s: self.time_s, steps: self.steps_taken }
    }

    /// A debug event with what a phase (a wait or a move) cost: simulated time, rapier steps,
    /// the objects dynamic at its end and wall time, with what decides whether a step runs
    /// rapier at all (the pile's top, the gripper's lowest point, the object–gel contacts).
    /// `--log pinch_sim=debug` shows where an attempt's time goes.
    fn log_phase(&self, phase: &'static str, start: PhaseStart) {
        if tracing::enabled!(tracing::Level::DEBUG) {
            let dynamic = self.remaining().filter(|(_, o)| self.physics.bodies[o.body].is_dynamic()).count();
            tracing::debug!(
                phase,
                simulated_s = self.time_s - start.time_s,
                rapier_steps = self.steps_taken - start.steps,
                dynamic,
                wall_s = start.wall.elapsed().as_secs_f64(),
                pile_top_mm = self.pile_top_z * 1e3,
                gripper_lowest_mm = self.gripper.lowest_z() * 1e3,
                gel_contacts = self.contacts.iter().map(|c| c.touching.len()).sum::<usize>(),
                "world phase"
            );
        }
    }

    /// Makes every remaining object dynamic (undoing the active region), e.g. to measure a
    /// step of the whole pile.
    pub fn set_all_dynamic(&mut self) {
        for object in self.objects.iter().filter(|o| !o.removed) {
            self.physics.bodies[object.body].set_body_type(RigidBodyType::Dynamic, true);
        }
    }

    /// One rapier step, then the contacts' rolling resistance ([`rolling`]).
    fn step_rapier(&mut self) {
        self.physics.step();
        rolling::resist_rolling(&mut self.physics, mm(self.config.rolling_resistance_m));
    }

    /// One rapier step of `dt_s` with the gel contacts, whatever the gripper's height.
    pub fn step_physics_only(&mut self) {
        let tips = self.gripper.fingertips_w();
        self.apply_gel_contacts(&tips, &tips, self.config.dt_s);
        self.step_rapier();
        self.time_s += self.config.dt_s;
        self.steps_taken += 1;
    }

    /// Advances only the clock (the world is at rest: see [`attempt`]).
    pub fn advance_clock(&mut self, seconds: f64) {
        self.time_s += seconds.max(0.0);
    }

    /// Steps for `seconds` of simulated time.
    pub fn run_for(&mut self, seconds: f64) {
        let steps = (seconds / self.config.dt_s).round() as usize;
        for _ in 0..steps {
            self.step();
        }
    }

    /// Wakes every remaining object and steps rapier for `seconds` under the attempt's settings,
    /// wherever the gripper is: what the pile does once something stirs it. ([`Self::run_for`]
    /// does not step rapier while nothing is near the pile; this does, to test the pile's rest.)
    pub fn run_pile_awake_for(&mut self, seconds: f64) {
        self.set_all_dynamic();
        self.run_free(seconds);
    }

    /// Moves the flange to `target`, stepping until it is there; false if not within `timeout_s`.
    pub fn move_flange_to(&mut self, target: &Pose, timeout_s: f64) -> bool {
        let start = self.phase_start();
        self.gripper.move_flange_to(*target);
        let reached = self.run_until_gripper_settled(timeout_s);
        self.log_phase("move", start);
        reached
    }

    /// Moves the flange towards `target` and stops once the gels push on something with
    /// `stop_force_n` in total; `None` if neither happened within `timeout_s`.
    pub fn move_flange_until_contact(
        &mut self,
        target: &Pose,
        stop_force_n: f64,
        timeout_s: f64,
    ) -> Option<pinch_core::MoveEnd> {
        let start = self.phase_start();
        self.gripper.move_flange_to(*target);
        let end = self.time_s + timeout_s;
        let mut outcome = None;
        while self.time_s < end {
            if !self.gripper.flange_moving() {
                outcome = Some(pinch_core::MoveEnd::Reached);
                break;
            }
            if self.gel_force_n() >= stop_force_n {
                self.gripper.hold();
                outcome = Some(pinch_core::MoveEnd::Contact);
                break;
            }
            self.step();
        }
        self.log_phase("move until contact", start);
        outcome
    }

    /// Steps until the gripper has reached its targets, at most `timeout_s`; true if reached.
    pub fn run_until_gripper_settled(&mut self, timeout_s: f64) -> bool {
        let end = self.time_s + timeout_s;
        while self.time_s < end {
            if self.gripper.settled() {
                return true;
            }
            self.step();
        }
        self.gripper.settled()
    }

    /// Whether every remaining object is asleep or slower than `speed_m_s`.
    pub fn quiescent(&self, speed_m_s: f64) -> bool {
        self.remaining().all(|(i, o)| {
            let body = &self.physics.bodies[o.body];
            !body.is_dynamic() || body.is_sleeping() || self.object_speed(i) < speed_m_s
        }) && self.gripper.settled()
    }

    /// Objects pressed into the gel of either fingertip now (the ground truth of a grasp),
    /// recomputed from the current poses.
    pub fn objects_between_fingertips(&self) -> Vec<usize> {
        let (r, l) = self.gripper.fingertips_w();
        let mut held: Vec<usize> = [r, l].iter().flat_map(|tip| self.pressed_into(tip)).map(|(i, _)| i).collect();
        held.sort_unstable();
        held.dedup();
        held
    }

    /// Objects overlapping the gel hemisphere of the fingertip at `tip_w`, with their depth.
    fn pressed_into(&self, tip_w: &Isometry3<f64>) -> Vec<(usize, f64)> {
        let mut out: Vec<(usize, f64)> = Vec::new();
        for hit in self.gel_overlaps(0, tip_w) {
            match out.last_mut() {
                Some((object, depth)) if *object == hit.object => *depth = depth.max(hit.depth),
                _ => out.push((hit.object, hit.depth)),
            }
        }
        out
    }

    /// Renders one fingertip (0 right, 1 left): the objects near it posed in its frame, and the
    /// other fingertip's gel where the two gels press on each other (each gel takes half the
    /// overlap). A part pressed outside the sensor's view is left out of its image.
    pub fn render_fingertip(&self, side: usize, options: &RenderOptions) -> Result<TactileRender, WorldError> {
        let (r, l) = self.gripper.fingertips_w();
        let (tip, other) = if side == 0 { (r, l) } else { (l, r) };
        let radius = self.calibration.radius_m();
        let inverse = tip.inverse();
        let mut indenters: Vec<(Indenter, Isometry3<f64>)> = Vec::new();
        for (index, object) in self.remaining() {
            let pose = self.object_pose(index);
            if (pose.translation.vector - tip.translation.vector).norm() <= radius + object.bounding_radius_m + 1e-3 {
                indenters.push((Indenter::Object(object.label), inverse * pose));
            }
        }
        let gap = (other.translation.vector - tip.translation.vector).norm();
        if gap < 2.0 * radius {
            let direction = (inverse * Point3::from(other.translation.vector)).coords.normalize();
            let half_overlap = 0.5 * (2.0 * radius - gap);
            let centre = direction * (2.0 * radius - half_overlap);
            indenters
                .push((Indenter::Sphere { radius_m: radius }, Isometry3::translation(centre.x, centre.y, centre.z)));
        }
        let mut options = *options;
        options.seed ^= self.captures.wrapping_mul(0x9e37_79b9) ^ side as u64;
        // Objects beside the gel or past its travel are normal in a pile: they are left out.
        let (render, _left_out) = render_indenters_visible(&self.calibration, &indenters, &options)?;
        Ok(render)
    }

    /// Renders the wrist depth camera at the current flange pose.
    pub fn capture_depth(&mut self) -> DepthFrame {
        self.captures += 1;
        let pose_w_camera = self.gripper.flange() * self.config.camera.mount;
        let scene = DepthScene {
            broad_phase: &self.physics.broad_phase,
            narrow_phase: &self.physics.narrow_phase,
            bodies: &self.physics.bodies,
            colliders: &self.physics.colliders,
            invisible_tags: &[BOWL_TAG, GRIPPER_TAG],
        };
        render_depth(
            &scene,
            &self.config.camera,
            &pose_w_camera,
            self.config.seed.wrapping_add(self.captures.wrapping_mul(0x2545_f491)),
            self.time_s,
        )
    }

    /// Counts a sensor capture (each capture gets its own noise seed).
    /// Restarts the capture counter that seeds the sensors' noise (e.g. at `attempt << 20`), so
    /// that attempt `n` draws the same noise whether or not the run was resumed before it.
    pub fn set_capture_counter(&mut self, captures: u64) {
        self.captures = captures;
    }

    pub fn next_capture(&mut self) -> u64 {
        self.captures += 1;
        self.captures
    }

    /// The flange pose at which the attempt starts: `start_height_m` above the bowl centre,
    /// gripper pointing down.
    pub fn home_flange(&self) -> Isometry3<f64> {
        home_flange(&self.config)
    }

    /// Sets joint targets (clamped to the limits).
    pub fn set_joint_targets(&mut self, q: &GripperJoints) {
        self.gripper.set_joint_targets(q);
    }
}

/// Where a phase of [`SimWorld::log_phase`] began.
struct PhaseStart {
    wall: std::time::Instant,
    time_s: f64,
    steps: u64,
}

/// Objects out of the fingertips' reach are fixed again every this many rapier steps.
const ACTIVE_REFRESH_STEPS: u64 = 50;

/// Rapier's length unit: its tolerances scale with it, and the objects are millimetres to
/// centimetres across.
const LENGTH_UNIT_M: f64 = 0.01;

fn home_flange(config: &WorldConfig) -> Isometry3<f64> {
    let down = pinch_control::grasp::gripper_orientation(0.0);
    let g =
        Isometry3::from_parts(Translation3::new(config.bowl.centre_xy_m[0], config.bowl.centre_xy_m[1], 0.60), down);
    g * config.gripper_mount.inverse()
}

fn add_table(physics: &mut PhysicsWorld) {
    let slab = ColliderBuilder::cuboid(mm(0.5), mm(0.5), mm(0.02))
        .translation(vector_to_rapier(&Vector3::new(0.0, 0.0, -0.02)))
        .user_data(TABLE_TAG)
        .friction(0.5);
    physics.insert_collider(slab, None);
}

fn add_bowl(physics: &mut PhysicsWorld, bowl: &BowlConfig, friction: f64) {
    let c = Vector3::new(bowl.centre_xy_m[0], bowl.centre_xy_m[1], 0.0);
    let t = bowl.wall_thickness_m;
    let outer_base = 0.5 * bowl.bottom_diameter_m + t + bowl.collision_skin_m;
    let base = ColliderBuilder::cylinder(mm(0.5 * t), mm(outer_base))
        .position(pose_to_rapier(&Isometry3::from_parts(
            Translation3::from(c + Vector3::new(0.0, 0.0, 0.5 * t)),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
        )))
        .user_data(BOWL_TAG)
        .friction(friction as f32);
    physics.insert_collider(base, None);
    let n = bowl.wall_segments;
    let (z0, z1) = (0.0, bowl.rim_z());
    let thick = t + bowl.collision_skin_m;
    for k in 0..n {
        // Half a segment of overlap on each side closes the corners of the polygon.
        let (a0, a1) = ((k as f64 - 0.05) * TAU / n as f64, (k as f64 + 1.05) * TAU / n as f64);
        let mut points = Vec::with_capacity(8);
        for (z, r_in) in [(z0, bowl.inner_radius_at(bowl.floor_z())), (z1, bowl.inner_radius_at(z1))] {
            for a in [a0, a1] {
                for r in [r_in, r_in + thick] {
                    let p = c + Vector3::new(r * a.cos(), r * a.sin(), z);
                    points.push(vector_to_rapier(&p));
                }
            }
        }
        if let Some(wall) = ColliderBuilder::convex_hull(&points) {
            physics.insert_collider(wall.user_data(BOWL_TAG).friction(friction as f32), None);
        }
    }
}

/// A catalogue collision shape as a rapier collider (placed in the object frame), with the
/// curvature radius the gel's Hertz law uses for it.
fn object_collider(shape: &objects::CollisionShape) -> Option<(ColliderBuilder, f64)> {
    let (builder, radius) = match &shape.geometry {
        CollisionGeometry::Ball { radius_m } => (ColliderBuilder::ball(mm(*radius_m)), *radius_m),
        CollisionGeometry::Cylinder { radius_m, half_height_m } => {
            (ColliderBuilder::cylinder(mm(*half_height_m), mm(*radius_m)), *radius_m)
        }
        CollisionGeometry::Capsule { radius_m, half_height_m } => {
            (ColliderBuilder::capsule_y(mm(*half_height_m), mm(*radius_m)), *radius_m)
        }
        CollisionGeometry::Cuboid { half_extents_m } => {
            let [x, y, z] = half_extents_m.map(mm);
            (ColliderBuilder::cuboid(x, y, z), 0.01)
        }
        CollisionGeometry::ConvexHull { points_m } => {
            let points: Vec<Vector> = points_m.iter().map(|p| vector_to_rapier(&Vector3::from(*p))).collect();
            (ColliderBuilder::convex_hull(&points)?, 0.005)
        }
    };
    Some((builder.position(pose_to_rapier(&shape.pose)), radius))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pile_spec_parses_and_refuses_bad_input() {
        let spec: PileSpec = "3:50, 6:50,8:50,1:100,5:100,7:100".parse().unwrap();
        assert_eq!(spec, PileSpec::paper());
        assert_eq!(spec.total(), 450);
        assert_eq!(spec.to_string(), "3:50,6:50,8:50,1:100,5:100,7:100");
        let unknown = "3:10,42:5".parse::<PileSpec>().unwrap_err().to_string();
        assert!(unknown.contains("42") && unknown.contains("1–20"), "{unknown}");
        let negative = "3:-4".parse::<PileSpec>().unwrap_err().to_string();
        assert!(negative.contains("negative"), "{negative}");
        assert!("3".parse::<PileSpec>().unwrap_err().to_string().contains("LABEL:COUNT"));
        assert!("3:0".parse::<PileSpec>().is_err());
        let huge = "3:99999999999".parse::<PileSpec>().unwrap_err().to_string();
        assert!(huge.contains("at most 4500"), "{huge}");
        assert!("3:4000,6:501".parse::<PileSpec>().is_err());
        let config = WorldConfig { pile: PileSpec(vec![(3, usize::MAX), (6, 2)]), ..Default::default() };
        assert!(config.validate().unwrap_err().to_string().contains("pile"));
    }

    #[test]
    fn a_fixed_object_keeps_its_place_and_leaves_the_awake_set() {
        let mut world = SimWorld::empty(WorldConfig::default(), Calibration::densetact_default()).unwrap();
        let pose = Isometry3::new(Vector3::new(0.01, 0.0, 0.03), Vector3::new(0.3, 0.2, 0.1));
        let index = world.add_object(3, &pose).unwrap();
        world.step_physics_only();
        let handle = world.objects[index].body;
        assert!(world.physics.islands.active_bodies().any(|h| h == handle), "awake before");
        let collider_poses = |w: &SimWorld| -> Vec<Isometry3<f64>> {
            w.objects[index]
                .colliders
                .iter()
                .map(|(h, _)| pose_from_rapier(w.physics.colliders[*h].position()))
                .collect()
        };
        let (pose_before, colliders_before) = (world.object_pose(index), collider_poses(&world));
        let mass_before = world.physics.bodies[handle].mass();
        world.fix_object(index);
        let body = &world.physics.bodies[world.objects[index].body];
        assert!(body.is_fixed() && body.user_data == index as u128);
        let pose_after = world.object_pose(index);
        assert!((pose_after.translation.vector - pose_before.translation.vector).norm() < 1e-9);
        assert!(pose_after.rotation.angle_to(&pose_before.rotation) < 1e-6);
        let colliders_after = collider_poses(&world);
        assert_eq!(colliders_after.len(), colliders_before.len());
        for (a, b) in colliders_after.iter().zip(&colliders_before) {
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-6, "a collider moved");
        }
        world.step_physics_only();
        let physics = &world.physics;
        assert!(physics.islands.active_bodies().all(|h| !physics.bodies[h].is_fixed()), "a fixed body stayed awake");
        let body = &mut world.physics.bodies[world.objects[index].body];
        body.set_body_type(RigidBodyType::Dynamic, true);
        assert!((body.mass() - mass_before).abs() < 1e-6 * mass_before, "the catalogue mass once dynamic again");
        world.run_free(0.05);
        assert!(world.object_pose(index).translation.z < pose_before.translation.z - 1e-3, "dynamic again, it falls");
    }

    #[test]
    fn a_bad_world_parameter_is_named_with_its_value() {
        let refused = |config: WorldConfig| config.validate().unwrap_err().to_string();
        let message = refused(WorldConfig { active_margin_m: -0.001, ..WorldConfig::default() });
        assert!(message.contains("`active_margin_m` must be finite and ≥ 0, got -0.001"), "{message}");
        let message = refused(WorldConfig { max_corrective_speed_m_s: 0.0, ..WorldConfig::default() });
        assert!(message.contains("`max_corrective_speed_m_s` must be finite and positive, got 0"), "{message}");
        let message = refused(WorldConfig { linger_s: f64::NAN, ..WorldConfig::default() });
        assert!(message.contains("`linger_s`"), "{message}");
        assert!(refused(WorldConfig { drop_batch: 0, ..WorldConfig::default() }).contains("`drop_batch`"));
        assert!(WorldConfig::default().validate().is_ok());
    }

    #[test]
    fn the_active_region_is_the_reach_of_either_gel() {
        let mut world = SimWorld::empty(WorldConfig::default(), Calibration::densetact_default()).unwrap();
        let (right, left) = world.gripper.fingertips_w();
        let outward = (right.translation.vector - left.translation.vector).normalize();
        let reach = world.calibration.radius_m() + world.config.active_margin_m;
        let bound = objects::object(3).unwrap().bounding_radius_m();
        let place = |world: &mut SimWorld, beyond_m: f64| {
            let at = right.translation.vector + outward * (reach + bound + beyond_m);
            world.add_object(3, &Isometry3::translation(at.x, at.y, at.z)).unwrap()
        };
        let (near, far) = (place(&mut world, -0.001), place(&mut world, 0.001));
        let dynamic = |w: &SimWorld, i: usize| w.physics.bodies[w.objects[i].body].is_dynamic();
        world.activate_near_gripper(true);
        assert!(dynamic(&world, near), "within the gel's reach");
        assert!(!dynamic(&world, far), "beyond the gel's reach");
        world.config.active_margin_m += 0.002;
        world.activate_near_gripper(false);
        assert!(dynamic(&world, far), "activated as soon as it is within reach");
        world.config.active_margin_m -= 0.004;
        world.activate_near_gripper(false);
        assert!(dynamic(&world, near) && dynamic(&world, far), "fixed only at a refresh");
        world.activate_near_gripper(true);
        assert!(!dynamic(&world, near) && !dynamic(&world, far));
    }

    #[test]
    fn bowl_geometry() {
        let bowl = BowlConfig::default();
        assert!((bowl.rim_z() - 0.063).abs() < 1e-12);
        assert!((bowl.inner_radius_at(bowl.rim_z()) - 0.075).abs() < 1e-12);
        assert!((bowl.inner_radius_at(0.0) - 0.045).abs() < 1e-12);
        let mut bad = bowl;
        bad.bottom_diameter_m = 0.2;
        assert!(bad.validate().unwrap_err().contains("wider"));
    }
}
