//! A URDF robot as plain nalgebra data, validated as a kinematic tree.
//!
//! URDF semantics (ROS wiki, "urdf/XML/joint"): a joint's `origin` is the child frame in the
//! parent frame at q = 0, its `axis` is expressed in the joint (= child) frame, and `rpy` is
//! fixed-axis roll-pitch-yaw, i.e. R = Rz(yaw)·Ry(pitch)·Rx(roll).

use crate::KinematicsError;
use nalgebra::{Isometry3, Matrix3, Point3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::Path;

/// How a joint moves. Limits are in radians (revolute) or metres (prismatic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    Revolute {
        lower: f64,
        upper: f64,
    },
    /// A revolute joint without position limits.
    Continuous,
    Prismatic {
        lower: f64,
        upper: f64,
    },
    Fixed,
}

impl JointKind {
    /// Position limits, if the joint has any.
    pub fn limits(&self) -> Option<(f64, f64)> {
        match *self {
            JointKind::Revolute { lower, upper } | JointKind::Prismatic { lower, upper } => Some((lower, upper)),
            JointKind::Continuous | JointKind::Fixed => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct JointModel {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    /// The child frame in the parent frame at q = 0.
    pub origin: Isometry3<f64>,
    /// The motion axis in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Velocity limit, rad/s or m/s (`f64::INFINITY` when the URDF gives none).
    pub velocity_limit: f64,
    /// Effort limit, N·m or N.
    pub effort_limit: f64,
}

/// A collision primitive of a link, for the physics world.
#[derive(Debug, Clone, PartialEq)]
pub enum CollisionGeometry {
    /// Full side lengths, metres.
    Box {
        size_m: Vector3<f64>,
    },
    /// Along the shape's z axis.
    Cylinder {
        radius_m: f64,
        length_m: f64,
    },
    /// Along the shape's z axis; `length_m` is that of the cylindrical part.
    Capsule {
        radius_m: f64,
        length_m: f64,
    },
    Sphere {
        radius_m: f64,
    },
    /// A mesh file, unresolved (`package://` URIs are kept as written).
    Mesh {
        filename: String,
        scale: Vector3<f64>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct CollisionShape {
    /// The shape's frame in its link's frame.
    pub origin: Isometry3<f64>,
    pub geometry: CollisionGeometry,
}

#[derive(Debug, Clone, PartialEq)]
pub struct LinkModel {
    pub name: String,
    pub mass_kg: f64,
    /// Centre of mass in the link frame.
    pub com_m: Point3<f64>,
    /// Inertia tensor about the centre of mass, in the link frame, kg·m².
    pub inertia_kg_m2: Matrix3<f64>,
    pub collisions: Vec<CollisionShape>,
}

/// A robot as a tree of links joined by joints.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    pub name: String,
    pub links: Vec<LinkModel>,
    pub joints: Vec<JointModel>,
}

impl RobotModel {
    /// Parses and validates URDF text. `origin` names the source in error messages.
    pub fn from_urdf_str(urdf: &str, origin: &str) -> Result<Self, KinematicsError> {
        let robot = urdf_rs::read_from_string(urdf)
            .map_err(|e| KinematicsError::Urdf { origin: origin.to_owned(), detail: e.to_string() })?;
        Self::from_urdf_robot(&robot, origin)
    }

    pub fn from_urdf_file(path: &Path) -> Result<Self, KinematicsError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| KinematicsError::Urdf { origin: origin.clone(), detail: e.to_string() })?;
        Self::from_urdf_str(&text, &origin)
    }

    fn from_urdf_robot(robot: &urdf_rs::Robot, origin: &str) -> Result<Self, KinematicsError> {
        let invalid = |detail: String| KinematicsError::InvalidModel { origin: origin.to_owned(), detail };
        let links = robot.links.iter().map(convert_link).collect::<Vec<_>>();
        let joints = robot.joints.iter().map(|j| convert_joint(j).map_err(&invalid)).collect::<Result<Vec<_>, _>>()?;
        let model = Self { name: robot.name.clone(), links, joints };
        model.validate().map_err(invalid)?;
        Ok(model)
    }

    fn validate(&self) -> Result<(), String> {
        if self.links.is_empty() {
            return Err("it has no links".into());
        }
        let mut names = HashMap::new();
        for link in &self.links {
            if names.insert(link.name.as_str(), ()).is_some() {
                return Err(format!("link `{}` is declared twice", link.name));
            }
        }
        let mut parent_of = HashMap::new();
        for joint in &self.joints {
            for end in [&joint.parent, &joint.child] {
                if !names.contains_key(end.as_str()) {
                    return Err(format!("joint `{}` refers to undeclared link `{end}`", joint.name));
                }
            }
            if parent_of.insert(joint.child.as_str(), joint.parent.as_str()).is_some() {
                return Err(format!("link `{}` has more than one parent joint", joint.child));
            }
        }
        let roots = self.links.iter().filter(|l| !parent_of.contains_key(l.name.as_str())).count();
        if roots != 1 {
            return Err(format!("expected exactly one root link, found {roots} (a cycle or a forest)"));
        }
        Ok(())
    }

    /// The root link (the one that is no joint's child).
    pub fn root_link(&self) -> &str {
        let children: Vec<&str> = self.joints.iter().map(|j| j.child.as_str()).collect();
        self.links.iter().map(|l| l.name.as_str()).find(|n| !children.contains(n)).unwrap_or(&self.links[0].name)
    }

    pub fn link(&self, name: &str) -> Result<&LinkModel, KinematicsError> {
        self.links.iter().find(|l| l.name == name).ok_or_else(|| self.unknown_link(name))
    }

    /// The joint whose child is `link`, if any.
    pub fn parent_joint(&self, link: &str) -> Option<&JointModel> {
        self.joints.iter().find(|j| j.child == link)
    }

    pub(crate) fn unknown_link(&self, name: &str) -> KinematicsError {
        let known = self.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ");
        KinematicsError::UnknownLink { name: name.to_owned(), known }
    }
}

fn vec3(v: &urdf_rs::Vec3) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// URDF `origin` → isometry; rpy is fixed-axis X-Y-Z, which nalgebra's `from_euler_angles` implements.
fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let rotation = UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Isometry3::from_parts(Translation3::from(vec3(&p.xyz)), rotation)
}

fn convert_link(link: &urdf_rs::Link) -> LinkModel {
    let i = &link.inertial.inertia;
    let inertia_origin = pose(&link.inertial.origin);
    let tensor = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
    let r = inertia_origin.rotation.to_rotation_matrix();
    LinkModel {
        name: link.name.clone(),
        mass_kg: link.inertial.mass.value,
        com_m: Point3::from(inertia_origin.translation.vector),
        inertia_kg_m2: r.matrix() * tensor * r.matrix().transpose(),
        collisions: link
            .collision
            .iter()
            .map(|c| CollisionShape { origin: pose(&c.origin), geometry: convert_geometry(&c.geometry) })
            .collect(),
    }
}

fn convert_geometry(g: &urdf_rs::Geometry) -> CollisionGeometry {
    match g {
        urdf_rs::Geometry::Box { size } => CollisionGeometry::Box { size_m: vec3(size) },
        urdf_rs::Geometry::Cylinder { radius, length } => {
            CollisionGeometry::Cylinder { radius_m: *radius, length_m: *length }
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            CollisionGeometry::Capsule { radius_m: *radius, length_m: *length }
        }
        urdf_rs::Geometry::Sphere { radius } => CollisionGeometry::Sphere { radius_m: *radius },
        urdf_rs::Geometry::Mesh { filename, scale } => CollisionGeometry::Mesh {
            filename: filename.clone(),
            scale: scale.as_ref().map(vec3).unwrap_or_else(|| Vector3::repeat(1.0)),
        },
    }
}

fn convert_joint(j: &urdf_rs::Joint) -> Result<JointModel, String> {
    let limits = || {
        let (lower, upper) = (j.limit.lower, j.limit.upper);
        // A finite span is what sampling, clamping and the controllers' bounds need.
        if !((upper - lower).is_finite() && lower <= upper) {
            Err(format!("joint `{}` has limits [{lower}, {upper}], expected finite lower ≤ upper", j.name))
        } else {
            Ok((lower, upper))
        }
    };
    let kind = match j.joint_type {
        urdf_rs::JointType::Revolute => limits().map(|(lower, upper)| JointKind::Revolute { lower, upper })?,
        urdf_rs::JointType::Continuous => JointKind::Continuous,
        urdf_rs::JointType::Prismatic => limits().map(|(lower, upper)| JointKind::Prismatic { lower, upper })?,
        urdf_rs::JointType::Fixed => JointKind::Fixed,
        ref other => {
            return Err(format!(
                "joint `{}` has type {other:?}; supported are revolute, continuous, prismatic and fixed",
                j.name
            ));
        }
    };
    let axis = vec3(&j.axis.xyz);
    let axis = Unit::try_new(axis, 1e-12).ok_or_else(|| format!("joint `{}` has a zero axis", j.name));
    let axis = match kind {
        JointKind::Fixed => axis.unwrap_or(Vector3::x_axis()),
        _ => axis?,
    };
    Ok(JointModel {
        name: j.name.clone(),
        kind,
        parent: j.parent.link.clone(),
        child: j.child.link.clone(),
        origin: pose(&j.origin),
        axis,
        velocity_limit: if j.limit.velocity > 0.0 { j.limit.velocity } else { f64::INFINITY },
        effort_limit: j.limit.effort,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The authors' layout: every joint `continuous`, meshes behind `package://` URIs.
    const AUTHORS_LAYOUT: &str = r#"<?xml version="1.0"?>
<robot name="densetact_gripper">
  <link name="base_link">
    <visual><geometry><mesh filename="package://gripper_description/meshes/base.STL"/></geometry></visual>
    <collision><geometry><mesh filename="package://gripper_description/meshes/base.STL" scale="0.001 0.001 0.001"/></geometry></collision>
  </link>
  <link name="r1"/><link name="r2"/><link name="r3"/><link name="r4"/><link name="rtip"/>
  <joint name="rj1" type="continuous"><parent link="base_link"/><child link="r1"/><origin xyz="0 -0.031 0.029"/><axis xyz="0 0 1"/></joint>
  <joint name="rj2" type="continuous"><parent link="r1"/><child link="r2"/><origin xyz="0 -0.024 0"/><axis xyz="1 0 0"/></joint>
  <joint name="rj3" type="continuous"><parent link="r2"/><child link="r3"/><origin xyz="0 -0.095522 0.000754"/><axis xyz="1 0 0"/></joint>
  <joint name="rj4" type="continuous"><parent link="r3"/><child link="r4"/><origin xyz="0 0 0.024"/><axis xyz="0 1 0"/></joint>
  <joint name="rtipj" type="fixed"><parent link="r4"/><child link="rtip"/><origin xyz="0 0 0.055"/></joint>
</robot>"#;

    #[test]
    fn loads_the_authors_layout_from_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("densetact_gripper.urdf");
        std::fs::write(&path, AUTHORS_LAYOUT).unwrap();
        let model = RobotModel::from_urdf_file(&path).unwrap();
        assert_eq!(model.root_link(), "base_link");
        assert_eq!(model.joints.iter().filter(|j| j.kind == JointKind::Continuous).count(), 4);
        let mesh = &model.link("base_link").unwrap().collisions[0].geometry;
        assert!(
            matches!(mesh, CollisionGeometry::Mesh { filename, scale } if filename.starts_with("package://") && scale.x == 0.001)
        );
        let chain = crate::SerialChain::new(&model, "base_link", "rtip").unwrap();
        assert_eq!(chain.dof(), 4);
        // At q = 0 the finger points straight out along −y, the tip 55 + 24 mm above joint 3.
        let tip = chain.forward(&[0.0; 4]).unwrap().translation.vector;
        assert!((tip - Vector3::new(0.0, -0.150522, 0.029 + 0.000754 + 0.079)).norm() < 1e-12, "{tip}");
    }

    #[test]
    fn malformed_urdf_is_an_error_naming_the_source() {
        let err = RobotModel::from_urdf_str("<robot name='x'><link name='a'>", "broken.urdf").unwrap_err();
        assert!(err.to_string().contains("broken.urdf"), "{err}");
        let missing = RobotModel::from_urdf_file(Path::new("/nonexistent/robot.urdf")).unwrap_err();
        assert!(missing.to_string().contains("/nonexistent/robot.urdf"), "{missing}");
    }

    #[test]
    fn structural_errors_are_reported() {
        let dangling = r#"<robot name="x"><link name="a"/>
            <joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint></robot>"#;
        let err = RobotModel::from_urdf_str(dangling, "d.urdf").unwrap_err();
        assert!(err.to_string().contains("undeclared link `b`"), "{err}");
        let inverted = r#"<robot name="x"><link name="a"/><link name="b"/>
            <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
            <limit lower="1" upper="-1" effort="1" velocity="1"/></joint></robot>"#;
        let err = RobotModel::from_urdf_str(inverted, "i.urdf").unwrap_err();
        assert!(err.to_string().contains("expected finite lower ≤ upper"), "{err}");
        for (lower, upper) in [("-1e308", "1e308"), ("-inf", "0")] {
            let unbounded = inverted.replace(r#"lower="1" upper="-1""#, &format!(r#"lower="{lower}" upper="{upper}""#));
            let err = RobotModel::from_urdf_str(&unbounded, "u.urdf").unwrap_err();
            assert!(err.to_string().contains("expected finite lower ≤ upper"), "{lower}..{upper}: {err}");
        }
        let zero_axis = r#"<robot name="x"><link name="a"/><link name="b"/>
            <joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint></robot>"#;
        assert!(RobotModel::from_urdf_str(zero_axis, "z.urdf").unwrap_err().to_string().contains("zero axis"));
    }

    #[test]
    fn rpy_is_fixed_axis_xyz() {
        let p = urdf_rs::Pose { xyz: urdf_rs::Vec3([0.0; 3]), rpy: urdf_rs::Vec3([0.3, -0.2, 0.9]) };
        let expected = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.9)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -0.2)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
        assert!(pose(&p).rotation.angle_to(&expected) < 1e-12);
    }
}
