//! The pinch gripper: two 4-DOF fingers on one base, each ending in a DenseTact fingertip frame.
//!
//! Joint order everywhere in pinch: right finger joints 1–4, then left finger joints 1–4
//! ([`pinch_core::GripperJoints`]). The shipped URDF mirrors the left finger in the plane y = 0 so
//! that equal joint values give mirror-image poses (see the comment at the top of
//! `assets/gripper.urdf`).

use crate::{KinematicsError, RobotModel, SerialChain};
use nalgebra::{Isometry3, Matrix6x4};
use pinch_core::{GRIPPER_JOINT_COUNT, GripperJoints};
use std::path::Path;

/// Joints per finger.
pub const FINGER_DOF: usize = 4;

/// The shipped gripper description, `assets/gripper.urdf`.
pub const GRIPPER_URDF: &str = include_str!("../../../assets/gripper.urdf");

/// Which finger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    Right,
    Left,
}

impl Side {
    /// Offset of this finger's joints in [`GripperJoints`].
    pub fn joint_offset(self) -> usize {
        match self {
            Side::Right => 0,
            Side::Left => FINGER_DOF,
        }
    }
}

/// Names of the links that define the gripper in a URDF.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GripperLinks {
    /// Frame `G`.
    pub base: String,
    /// Frame `T_R`: the right fingertip's hemisphere centre.
    pub right_tip: String,
    /// Frame `T_L`.
    pub left_tip: String,
}

impl Default for GripperLinks {
    fn default() -> Self {
        Self { base: "gripper_base".into(), right_tip: "right_fingertip".into(), left_tip: "left_fingertip".into() }
    }
}

/// Both fingertip frames in `G`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingertipPoses {
    /// `T_G_TR`.
    pub right: Isometry3<f64>,
    /// `T_G_TL`.
    pub left: Isometry3<f64>,
}

impl FingertipPoses {
    /// The distance between the two fingertip (hemisphere) centres, metres.
    pub fn separation_m(&self) -> f64 {
        (self.right.translation.vector - self.left.translation.vector).norm()
    }
}

/// The 8-DOF gripper model.
#[derive(Debug, Clone)]
pub struct GripperModel {
    robot: RobotModel,
    right: SerialChain,
    left: SerialChain,
    limits: [(f64, f64); GRIPPER_JOINT_COUNT],
}

impl GripperModel {
    /// The shipped gripper (`assets/gripper.urdf`, embedded in the library).
    pub fn pinch() -> Result<Self, KinematicsError> {
        Self::from_urdf_str(GRIPPER_URDF, "assets/gripper.urdf", &GripperLinks::default())
    }

    pub fn from_urdf_file(path: &Path, links: &GripperLinks) -> Result<Self, KinematicsError> {
        Self::from_robot(RobotModel::from_urdf_file(path)?, links, &path.display().to_string())
    }

    pub fn from_urdf_str(urdf: &str, origin: &str, links: &GripperLinks) -> Result<Self, KinematicsError> {
        Self::from_robot(RobotModel::from_urdf_str(urdf, origin)?, links, origin)
    }

    fn from_robot(robot: RobotModel, links: &GripperLinks, origin: &str) -> Result<Self, KinematicsError> {
        let right = SerialChain::new(&robot, &links.base, &links.right_tip)?;
        let left = SerialChain::new(&robot, &links.base, &links.left_tip)?;
        let mut limits = [(0.0, 0.0); GRIPPER_JOINT_COUNT];
        for (side, chain) in [(Side::Right, &right), (Side::Left, &left)] {
            if chain.dof() != FINGER_DOF {
                return Err(KinematicsError::InvalidModel {
                    origin: origin.into(),
                    detail: format!(
                        "the chain {} → {} has {} movable joints, a pinch finger has {FINGER_DOF}",
                        links.base,
                        chain.tip_link(),
                        chain.dof()
                    ),
                });
            }
            for (i, joint) in chain.movable_joints().enumerate() {
                // Continuous joints (the authors' URDF) get one turn each way, so that mid-range
                // and penalty terms stay finite.
                limits[side.joint_offset() + i] = joint.limits.unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
            }
        }
        Ok(Self { robot, right, left, limits })
    }

    pub fn robot(&self) -> &RobotModel {
        &self.robot
    }

    pub fn chain(&self, side: Side) -> &SerialChain {
        match side {
            Side::Right => &self.right,
            Side::Left => &self.left,
        }
    }

    /// Joint limits (lower, upper), radians, in [`GripperJoints`] order.
    pub fn limits(&self) -> &[(f64, f64); GRIPPER_JOINT_COUNT] {
        &self.limits
    }

    /// Limits of one finger's four joints.
    pub fn finger_limits(&self, side: Side) -> [(f64, f64); FINGER_DOF] {
        let o = side.joint_offset();
        std::array::from_fn(|i| self.limits[o + i])
    }

    /// The middle of every joint's range (the `q_mid` of the paper's penalty term).
    pub fn mid_range(&self) -> GripperJoints {
        self.limits.map(|(lo, hi)| 0.5 * (lo + hi))
    }

    /// Whether every joint is within its limits (inclusive, with `tolerance_rad` slack).
    pub fn within_limits(&self, q: &GripperJoints, tolerance_rad: f64) -> bool {
        q.iter().zip(&self.limits).all(|(v, (lo, hi))| *v >= lo - tolerance_rad && *v <= hi + tolerance_rad)
    }

    /// Both fingertip frames in `G` for the eight joint values.
    pub fn fk(&self, q: &[f64]) -> Result<FingertipPoses, KinematicsError> {
        if q.len() != GRIPPER_JOINT_COUNT {
            return Err(KinematicsError::WrongJointCount { expected: GRIPPER_JOINT_COUNT, actual: q.len() });
        }
        Ok(FingertipPoses { right: self.right.forward(&q[..FINGER_DOF])?, left: self.left.forward(&q[FINGER_DOF..])? })
    }

    /// The mirror-symmetric posture in which both sensor axes point straight at each other
    /// (joints 1 and 4 at zero, joints 2 + 3 = −90°) with the hemisphere centres `separation_m`
    /// apart: the posture the fingers close into. Found by bisection on joint 2 through the FK,
    /// so it follows whatever link lengths the URDF gives.
    pub fn facing_posture(&self, separation_m: f64) -> Result<GripperJoints, KinematicsError> {
        let quarter = std::f64::consts::FRAC_PI_2;
        let (lo, hi) = self.limits[1];
        let gap = |q2: f64| -> Result<f64, KinematicsError> {
            let tip = self.right.forward(&[0.0, q2, -quarter - q2, 0.0])?;
            Ok(-2.0 * tip.translation.y - separation_m)
        };
        // Closing joint 2 (towards its lower limit) narrows the gap monotonically over the range.
        let (mut open, mut closed) = (hi, lo);
        if gap(open)? < 0.0 || gap(closed)? > 0.0 || !separation_m.is_finite() {
            return Err(KinematicsError::InvalidModel {
                origin: "facing posture".into(),
                detail: format!(
                    "no facing posture within joint 2's limits gives a fingertip separation of {separation_m} m"
                ),
            });
        }
        for _ in 0..60 {
            let mid = 0.5 * (open + closed);
            if gap(mid)? > 0.0 { open = mid } else { closed = mid }
        }
        let q2 = 0.5 * (open + closed);
        let finger = [0.0, q2, -quarter - q2, 0.0];
        Ok(std::array::from_fn(|i| finger[i % FINGER_DOF]))
    }

    /// The posture `q` with both fingertip centres `by_m` further apart and every fingertip
    /// orientation unchanged: joint 2 of each finger turned open by δ and joint 3 back by δ
    /// (their axes are parallel, so a fingertip's orientation depends on their sum only), δ
    /// found by bisection through the FK. Loosens a pinch without rolling the fingertips.
    pub fn widened(&self, q: &GripperJoints, by_m: f64) -> Result<GripperJoints, KinematicsError> {
        let turned = |delta: f64| -> GripperJoints {
            let mut out = *q;
            for offset in [Side::Right.joint_offset(), Side::Left.joint_offset()] {
                out[offset + 1] += delta;
                out[offset + 2] -= delta;
            }
            out
        };
        let separation = |q: &GripperJoints| self.fk(q).map(|tips| tips.separation_m());
        let target = separation(q)? + by_m;
        // The widest turn that keeps joints 2 and 3 of both fingers within their limits.
        let room = |side: Side| {
            let o = side.joint_offset();
            (self.limits[o + 1].1 - q[o + 1]).min(q[o + 2] - self.limits[o + 2].0)
        };
        let widest = room(Side::Right).min(room(Side::Left));
        if !(by_m.is_finite() && by_m >= 0.0) || widest < 0.0 || separation(&turned(widest))? < target {
            return Err(KinematicsError::InvalidModel {
                origin: "widened posture".into(),
                detail: format!("joints 2 and 3 cannot part the fingertips {by_m} m further within their limits"),
            });
        }
        let (mut lo, mut hi) = (0.0, widest);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if separation(&turned(mid))? < target { lo = mid } else { hi = mid }
        }
        Ok(turned(0.5 * (lo + hi)))
    }

    /// One fingertip frame and its 6×4 geometric Jacobian (rows v_x v_y v_z ω_x ω_y ω_z), in `G`.
    pub fn finger_kinematics(
        &self,
        side: Side,
        q: &[f64; FINGER_DOF],
    ) -> Result<(Isometry3<f64>, Matrix6x4<f64>), KinematicsError> {
        let (pose, jacobian) = self.chain(side).forward_and_jacobian(q)?;
        Ok((pose, Matrix6x4::from_iterator(jacobian.iter().copied())))
    }
}

/// Splits gripper joints into the two fingers' values.
pub fn split_fingers(q: &GripperJoints) -> ([f64; FINGER_DOF], [f64; FINGER_DOF]) {
    (std::array::from_fn(|i| q[i]), std::array::from_fn(|i| q[FINGER_DOF + i]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};

    /// Reflection in the plane y = 0.
    fn mirror() -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, 1.0))
    }

    #[test]
    fn shipped_model_has_two_four_dof_fingers_with_real_limits() {
        let g = GripperModel::pinch().unwrap();
        assert_eq!(g.chain(Side::Right).dof(), 4);
        assert_eq!(g.chain(Side::Left).dof(), 4);
        assert!(g.limits().iter().all(|(lo, hi)| lo < hi && hi - lo < 2.0 * std::f64::consts::PI));
        let masses: f64 = g.robot().links.iter().map(|l| l.mass_kg).sum();
        assert!((0.6..1.0).contains(&masses), "gripper mass {masses} kg");
    }

    #[test]
    fn equal_joint_values_give_mirror_images() {
        let g = GripperModel::pinch().unwrap();
        let f = [0.2, -1.1, -0.5, 0.4];
        let mut q = [0.0; 8];
        q[..4].copy_from_slice(&f);
        q[4..].copy_from_slice(&f);
        let tips = g.fk(&q).unwrap();
        let m = mirror();
        assert!((m * tips.right.translation.vector - tips.left.translation.vector).norm() < 1e-12);
        let mirrored = m * tips.right.rotation.to_rotation_matrix().matrix() * m;
        assert!((mirrored - tips.left.rotation.to_rotation_matrix().matrix()).abs().max() < 1e-12);
    }

    #[test]
    fn facing_posture_faces_the_fingertips() {
        let g = GripperModel::pinch().unwrap();
        let q = g.facing_posture(0.026).unwrap();
        assert!(g.within_limits(&q, 0.0), "{q:?}");
        let tips = g.fk(&q).unwrap();
        let axis_r = tips.right.rotation * Vector3::z();
        // The right sensor's axis points at the left finger (+y), within 10°.
        assert!(axis_r.y > (10f64).to_radians().cos(), "{axis_r}");
        let gap = tips.left.translation.vector - tips.right.translation.vector;
        assert!((gap.norm() - 0.026).abs() < 1e-9, "tip centres {gap} apart");
        assert!(g.facing_posture(0.5).is_err());
    }

    #[test]
    fn a_widened_posture_parts_the_fingertips_without_turning_them() {
        let g = GripperModel::pinch().unwrap();
        let mut q = g.facing_posture(0.030).unwrap();
        // A rolled grasp, as in-hand control leaves it: joints 1 and 4 turned, mirror-symmetric.
        for o in [0, FINGER_DOF] {
            q[o] += 0.2;
            q[o + 3] -= 0.15;
        }
        let wide = g.widened(&q, 0.005).unwrap();
        let (before, after) = (g.fk(&q).unwrap(), g.fk(&wide).unwrap());
        let (gap_before, gap_after) = (before.separation_m(), after.separation_m());
        assert!((gap_after - gap_before - 0.005).abs() < 1e-9, "{gap_before} → {gap_after}");
        for (a, b) in [(before.right, after.right), (before.left, after.left)] {
            assert!(a.rotation.angle_to(&b.rotation) < 1e-9, "the fingertips keep their orientation");
        }
        assert!(g.within_limits(&wide, 0.0));
        assert!(g.widened(&q, 0.5).is_err(), "half a metre is beyond the fingers' reach");
        assert!(g.widened(&q, f64::NAN).is_err());
    }

    #[test]
    fn wrong_length_and_wrong_links_are_errors() {
        let g = GripperModel::pinch().unwrap();
        assert!(matches!(g.fk(&[0.0; 7]), Err(KinematicsError::WrongJointCount { expected: 8, actual: 7 })));
        let links = GripperLinks { right_tip: "right_link2".into(), ..GripperLinks::default() };
        let err = GripperModel::from_urdf_str(GRIPPER_URDF, "g.urdf", &links).unwrap_err();
        assert!(err.to_string().contains("has 2 movable joints"), "{err}");
    }
}
