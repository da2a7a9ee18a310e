//! The gripper and the arm's flange as kinematic bodies of the physics world.
//!
//! The arm is not simulated joint by joint (no arm IK is needed): its flange follows Cartesian
//! targets along a straight line with a slerped orientation, on a trapezoidal velocity profile
//! whose speed and acceleration respect Franka-like Cartesian limits ([`FlangeLimits`]; Franka
//! Emika's datasheet gives 1.7 m/s, 13 m/s², 2.5 rad/s and 25 rad/s² at the flange, scaled by a
//! speed factor as libfranka's examples do). The gripper's eight joints move towards position
//! targets at each joint's URDF velocity limit (5.97 rad/s: the XL430's no-load speed), like the
//! Dynamixel's position mode with a profile velocity. Every link of `assets/gripper.urdf` is a
//! kinematic rapier body carrying its URDF collision primitives, posed by forward kinematics.
//!
//! The fingertip's collision sphere is *not* a rigid collider: the front half is the compliant
//! gel ([`crate::contact`]), and only the back half, the sensor housing, is rigid (a cylinder of
//! the gel's radius behind the hemisphere's equator).

use crate::glam_convert::{length_to_rapier as mm, pose_to_rapier};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pinch_core::GripperJoints;
use pinch_kinematics::{CollisionGeometry, GripperModel, Side};
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_2;

/// Collider user-data tag of gripper links (see [`crate::world`]).
pub const GRIPPER_TAG: u128 = 3;

/// Cartesian limits of the flange motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FlangeLimits {
    pub linear_velocity_m_s: f64,
    pub linear_acceleration_m_s2: f64,
    pub angular_velocity_rad_s: f64,
    pub angular_acceleration_rad_s2: f64,
}

impl FlangeLimits {
    /// Franka Emika Panda's Cartesian limits at the flange, scaled by `speed_factor` (0, 1].
    pub fn franka(speed_factor: f64) -> Self {
        Self {
            linear_velocity_m_s: 1.7 * speed_factor,
            linear_acceleration_m_s2: 13.0 * speed_factor,
            angular_velocity_rad_s: 2.5 * speed_factor,
            angular_acceleration_rad_s2: 25.0 * speed_factor,
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let all = [
            self.linear_velocity_m_s,
            self.linear_acceleration_m_s2,
            self.angular_velocity_rad_s,
            self.angular_acceleration_rad_s2,
        ];
        if all.iter().all(|v| v.is_finite() && *v > 0.0) {
            Ok(())
        } else {
            Err(format!("flange limits must be positive, got {self:?}"))
        }
    }
}

impl Default for FlangeLimits {
    /// 20 % of Franka's limits: 0.34 m/s, a typical pick-and-place speed.
    fn default() -> Self {
        Self::franka(0.2)
    }
}

/// A straight-line flange motion on a trapezoidal profile of the path parameter s ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
struct FlangeMotion {
    start: Isometry3<f64>,
    target: Isometry3<f64>,
    /// Peak ṡ and s̈.
    velocity: f64,
    acceleration: f64,
    duration_s: f64,
    elapsed_s: f64,
}

impl FlangeMotion {
    fn new(start: Isometry3<f64>, target: Isometry3<f64>, limits: &FlangeLimits) -> Self {
        let length = (target.translation.vector - start.translation.vector).norm();
        let angle = start.rotation.angle_to(&target.rotation);
        let per = |limit_lin: f64, limit_rot: f64| -> f64 {
            let lin = if length > 0.0 { limit_lin / length } else { f64::INFINITY };
            let rot = if angle > 0.0 { limit_rot / angle } else { f64::INFINITY };
            lin.min(rot)
        };
        let velocity = per(limits.linear_velocity_m_s, limits.angular_velocity_rad_s);
        let acceleration = per(limits.linear_acceleration_m_s2, limits.angular_acceleration_rad_s2);
        let duration_s = if velocity.is_infinite() {
            0.0
        } else if velocity * velocity / acceleration >= 1.0 {
            2.0 * (1.0 / acceleration).sqrt()
        } else {
            1.0 / velocity + velocity / acceleration
        };
        Self { start, target, velocity, acceleration, duration_s, elapsed_s: 0.0 }
    }

    fn s_at(&self, t: f64) -> f64 {
        if t >= self.duration_s || self.duration_s == 0.0 {
            return 1.0;
        }
        let (v, a) = (self.velocity, self.acceleration);
        let t_acc = (v / a).min(0.5 * self.duration_s);
        let v_peak = a * t_acc;
        let s_acc = 0.5 * a * t_acc * t_acc;
        let s = if t < t_acc {
            0.5 * a * t * t
        } else if t < self.duration_s - t_acc {
            s_acc + v_peak * (t - t_acc)
        } else {
            let r = self.duration_s - t;
            1.0 - 0.5 * a * r * r
        };
        s.clamp(0.0, 1.0)
    }

    fn pose_at(&self, t: f64) -> Isometry3<f64> {
        let s = self.s_at(t);
        let p = self.start.translation.vector.lerp(&self.target.translation.vector, s);
        let q = self.start.rotation.try_slerp(&self.target.rotation, s, 1e-9).unwrap_or(self.target.rotation);
        Isometry3::from_parts(Translation3::from(p), q)
    }
}

/// One rigid link of the gripper.
#[derive(Debug, Clone)]
struct LinkBody {
    /// Which chain and how many joints precede the link (0 = the base).
    side: Option<Side>,
    name: String,
    body: RigidBodyHandle,
}

/// The gripper on the flange, as kinematic bodies.
#[derive(Debug, Clone)]
pub struct GripperBody {
    model: GripperModel,
    /// `T_F_G`: the gripper base on the flange.
    mount: Isometry3<f64>,
    limits: FlangeLimits,
    joint_speed_rad_s: [f64; 8],
    q: GripperJoints,
    q_target: GripperJoints,
    flange: Isometry3<f64>,
    motion: Option<FlangeMotion>,
    links: Vec<LinkBody>,
    gel_radius_m: f64,
}

impl GripperBody {
    /// Adds the gripper's links to `bodies`/`colliders`, with the flange at `flange_w` and the
    /// joints at `q`.
    #[allow(clippy::too_many_arguments)] // one constructor that wires all the parts once
    pub fn new(
        model: GripperModel,
        mount: Isometry3<f64>,
        limits: FlangeLimits,
        flange_w: Isometry3<f64>,
        q: GripperJoints,
        gel_radius_m: f64,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
    ) -> Self {
        let mut joint_speed_rad_s = [5.97; 8];
        for side in [Side::Right, Side::Left] {
            for (i, joint) in model.chain(side).movable_joints().enumerate() {
                let limit = model
                    .robot()
                    .joints
                    .iter()
                    .find(|j| j.name == joint.name)
                    .map_or(f64::INFINITY, |j| j.velocity_limit);
                if limit.is_finite() && limit > 0.0 {
                    joint_speed_rad_s[side.joint_offset() + i] = limit;
                }
            }
        }
        let mut links = Vec::new();
        let base = model.robot().root_link().to_string();
        let mut add = |side: Option<Side>, name: &str| {
            let body = bodies.insert(RigidBodyBuilder::kinematic_position_based());
            if let Ok(link) = model.robot().link(name) {
                for shape in &link.collisions {
                    if let Some(collider) =
                        link_collider(&shape.geometry, &shape.origin, name.ends_with("fingertip"), gel_radius_m)
                    {
                        colliders.insert_with_parent(collider.user_data(GRIPPER_TAG).friction(0.5), body, bodies);
                    }
                }
            }
            links.push(LinkBody { side, name: name.to_string(), body });
        };
        add(None, &base);
        for side in [Side::Right, Side::Left] {
            let names: Vec<String> = model
                .chain(side)
                .link_poses(&[0.0; 4])
                .map(|v| v.into_iter().map(|(n, _)| n).collect())
                .unwrap_or_default();
            for name in names.iter().filter(|n| **n != base) {
                add(Some(side), name);
            }
        }
        let gripper = Self {
            model,
            mount,
            limits,
            joint_speed_rad_s,
            q,
            q_target: q,
            flange: flange_w,
            motion: None,
            links,
            gel_radius_m,
        };
        gripper.place(bodies, true);
        gripper
    }

    pub fn model(&self) -> &GripperModel {
        &self.model
    }

    pub fn joints(&self) -> GripperJoints {
        self.q
    }

    pub fn joint_targets(&self) -> GripperJoints {
        self.q_target
    }

    /// Sets joint targets, clamped to the joint limits.
    pub fn set_joint_targets(&mut self, targets: &GripperJoints) {
        for (i, t) in targets.iter().enumerate() {
            let (lo, hi) = self.model.limits()[i];
            self.q_target[i] = t.clamp(lo, hi);
        }
    }

    /// `T_W_F` now.
    pub fn flange(&self) -> Isometry3<f64> {
        self.flange
    }

    /// `T_F_G`.
    pub fn mount(&self) -> Isometry3<f64> {
        self.mount
    }

    /// `T_W_G` now.
    pub fn base_w(&self) -> Isometry3<f64> {
        self.flange * self.mount
    }

    /// Starts a flange motion to `target` (replacing any motion in progress).
    pub fn move_flange_to(&mut self, target: Isometry3<f64>) {
        self.motion = Some(FlangeMotion::new(self.flange, target, &self.limits));
    }

    /// Stops the flange where it is.
    pub fn hold(&mut self) {
        self.motion = None;
    }

    /// Whether the flange and the joints have reached their targets.
    pub fn settled(&self) -> bool {
        self.motion.is_none() && self.q.iter().zip(&self.q_target).all(|(q, t)| (q - t).abs() < 1e-9)
    }

    pub fn flange_moving(&self) -> bool {
        self.motion.is_some()
    }

    /// Both fingertip frames in `W`.
    pub fn fingertips_w(&self) -> (Isometry3<f64>, Isometry3<f64>) {
        let tips = self.model.fk(&self.q).expect("eight joints");
        let g = self.base_w();
        (g * tips.right, g * tips.left)
    }

    /// The point halfway between the two fingertip centres, in `W`: where a pinched object sits.
    pub fn fingertip_midpoint_w(&self) -> Vector3<f64> {
        let (right, left) = self.fingertips_w();
        0.5 * (right.translation.vector + left.translation.vector)
    }

    /// The lowest z any part of the gripper's fingers reaches (a bound: fingertip spheres and
    /// the fingertips hang lowest in every posture the attempt uses), metres.
    pub fn lowest_z(&self) -> f64 {
        let (r, l) = self.fingertips_w();
        r.translation.z.min(l.translation.z) - self.gel_radius_m - 0.005
    }

    /// Advances the joints and the flange by `dt_s`. With `physics` the links' next kinematic
    /// poses are set (rapier derives their velocities); without, they are teleported.
    pub fn advance(&mut self, dt_s: f64, bodies: &mut RigidBodySet, physics: bool) {
        for i in 0..8 {
            let step = self.joint_speed_rad_s[i] * dt_s;
            self.q[i] += (self.q_target[i] - self.q[i]).clamp(-step, step);
        }
        if let Some(motion) = &mut self.motion {
            motion.elapsed_s += dt_s;
            self.flange = motion.pose_at(motion.elapsed_s);
            if motion.elapsed_s >= motion.duration_s {
                self.flange = motion.target;
                self.motion = None;
            }
        }
        self.place(bodies, !physics);
    }

    fn place(&self, bodies: &mut RigidBodySet, teleport: bool) {
        let g = self.base_w();
        let right = self.model.chain(Side::Right).link_poses(&self.q[..4]).unwrap_or_default();
        let left = self.model.chain(Side::Left).link_poses(&self.q[4..]).unwrap_or_default();
        for link in &self.links {
            let pose_g = match link.side {
                None => Isometry3::identity(),
                Some(side) => {
                    let list = if side == Side::Right { &right } else { &left };
                    list.iter().find(|(n, _)| *n == link.name).map(|(_, p)| *p).unwrap_or_else(Isometry3::identity)
                }
            };
            let pose = pose_to_rapier(&(g * pose_g));
            if let Some(body) = bodies.get_mut(link.body) {
                if teleport {
                    body.set_position(pose, false);
                } else {
                    body.set_next_kinematic_position(pose);
                }
            }
        }
    }
}

/// The rapier collider of one URDF collision primitive (URDF cylinders lie along z, rapier's
/// along y). The fingertip sphere becomes the rigid housing behind the gel.
fn link_collider(
    geometry: &CollisionGeometry,
    origin: &Isometry3<f64>,
    fingertip: bool,
    gel_radius_m: f64,
) -> Option<ColliderBuilder> {
    let z_to_y = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
    let (builder, pose) = match geometry {
        CollisionGeometry::Sphere { .. } if fingertip => {
            let half = 0.5 * gel_radius_m;
            let pose = origin * Isometry3::from_parts(Translation3::new(0.0, 0.0, -half), z_to_y);
            (ColliderBuilder::cylinder(mm(half), mm(gel_radius_m)), pose)
        }
        CollisionGeometry::Box { size_m } => {
            (ColliderBuilder::cuboid(mm(0.5 * size_m.x), mm(0.5 * size_m.y), mm(0.5 * size_m.z)), *origin)
        }
        CollisionGeometry::Cylinder { radius_m, length_m } => (
            ColliderBuilder::cylinder(mm(0.5 * length_m), mm(*radius_m)),
            origin * Isometry3::from_parts(Translation3::identity(), z_to_y),
        ),
        CollisionGeometry::Capsule { radius_m, length_m } => (
            ColliderBuilder::capsule_y(mm(0.5 * length_m), mm(*radius_m)),
            origin * Isometry3::from_parts(Translation3::identity(), z_to_y),
        ),
        CollisionGeometry::Sphere { radius_m } => (ColliderBuilder::ball(mm(*radius_m)), *origin),
        CollisionGeometry::Mesh { .. } => return None,
    };
    Some(builder.position(pose_to_rapier(&pose)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trapezoid_respects_the_limits_and_arrives() {
        let limits = FlangeLimits::default();
        let start = Isometry3::translation(0.0, 0.0, 0.6);
        let target = Isometry3::translation(0.0, 0.1, 0.2);
        let m = FlangeMotion::new(start, target, &limits);
        let length = (0.1f64.powi(2) + 0.4f64.powi(2)).sqrt();
        let dt = 1e-3;
        let mut prev = m.s_at(0.0);
        let mut peak: f64 = 0.0;
        let mut t = 0.0;
        while t < m.duration_s {
            t += dt;
            let s = m.s_at(t);
            peak = peak.max((s - prev) / dt * length);
            prev = s;
        }
        assert!(peak <= limits.linear_velocity_m_s * 1.01, "{peak}");
        assert!((m.pose_at(m.duration_s).translation.vector - target.translation.vector).norm() < 1e-12);
    }
}
