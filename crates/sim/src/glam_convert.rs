//! Conversions between pinch's nalgebra `f64` types in SI units and rapier3d/parry3d's glam
//! `f32` types in the physics world's units.
//!
//! rapier3d 0.36 and parry3d 0.31 speak glam (`Vec3`, `Quat`, `Pose3`) in single precision;
//! every other pinch crate speaks nalgebra in double precision (DESIGN.md, "Dependencies"). The
//! physics world converts here, at its boundary, and nowhere else.
//!
//! **The physics world is simulated in millimetres** ([`RAPIER_UNITS_PER_M`]), with kilograms
//! and seconds. parry 0.31's GJK and EPA use absolute tolerances sized for metre-scale shapes:
//! with the catalogue's millimetre shapes in metres, two 3 mm capsules crossing at 90° with a
//! 0.1 mm gap were reported touching (distance 0) and their contact 1.3 mm off, and two such
//! cylinders resting on each other were reported 0.9 mm deep at one's end cap. The pile then
//! sat 1–2.6 mm deep in itself (a tenth of its contact pairs) and never came to rest. In
//! millimetres the same queries are exact to 1 µm (the tests below). Every linear
//! quantity (position, displacement, velocity, force, impulse: one power of length each, mass
//! in kg) is scaled by [`RAPIER_UNITS_PER_M`]; directions and angular velocities are not;
//! torques and angular impulses (two powers of length) are scaled by its square. Single
//! precision is ample: 1 ulp of a coordinate 600 mm from the origin is 60 nm.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// Length units of the physics world per metre: it is simulated in millimetres.
pub const RAPIER_UNITS_PER_M: f64 = 1000.0;

/// A length in metres in the physics world's units.
pub fn length_to_rapier(metres: f64) -> f32 {
    (metres * RAPIER_UNITS_PER_M) as f32
}

/// A length in the physics world's units in metres.
pub fn length_from_rapier(length: f32) -> f64 {
    f64::from(length) / RAPIER_UNITS_PER_M
}

fn unscaled_to_rapier(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn unscaled_from_rapier(v: Vector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// A linear quantity in SI (a position, velocity, force or impulse) in the world's units.
pub fn vector_to_rapier(v: &Vector3<f64>) -> Vector {
    unscaled_to_rapier(&(v * RAPIER_UNITS_PER_M))
}

/// A linear quantity of the world (position, velocity, force, impulse) in SI.
pub fn vector_from_rapier(v: Vector) -> Vector3<f64> {
    unscaled_from_rapier(v) / RAPIER_UNITS_PER_M
}

/// A unit direction, which carries no length.
pub fn direction_to_rapier(v: &Vector3<f64>) -> Vector {
    unscaled_to_rapier(v)
}

/// A unit direction of the world.
pub fn direction_from_rapier(v: Vector) -> Vector3<f64> {
    unscaled_from_rapier(v)
}

/// An angular velocity of the world, rad/s (no length either).
pub fn angular_velocity_from_rapier(v: Vector) -> Vector3<f64> {
    unscaled_from_rapier(v)
}

/// A torque (N·m) or angular impulse (N·m·s) in the world's units: two powers of length.
pub fn moment_to_rapier(v: &Vector3<f64>) -> Vector {
    unscaled_to_rapier(&(v * (RAPIER_UNITS_PER_M * RAPIER_UNITS_PER_M)))
}

/// A point in SI as a world position (rapier has no separate point type).
pub fn point_to_rapier(p: &Point3<f64>) -> Vector {
    vector_to_rapier(&p.coords)
}

/// A world position as a point in SI.
pub fn point_from_rapier(v: Vector) -> Point3<f64> {
    Point3::from(vector_from_rapier(v))
}

/// A nalgebra rotation as a rapier rotation.
pub fn rotation_to_rapier(q: &UnitQuaternion<f64>) -> Rotation {
    Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize()
}

/// A rapier rotation as a nalgebra rotation.
pub fn rotation_from_rapier(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(f64::from(q.w), f64::from(q.x), f64::from(q.y), f64::from(q.z)))
}

/// A pose in SI as a world pose (its translation scaled).
pub fn pose_to_rapier(pose: &Isometry3<f64>) -> Pose {
    Pose::from_parts(vector_to_rapier(&pose.translation.vector), rotation_to_rapier(&pose.rotation))
}

/// A world pose as a pose in SI.
pub fn pose_from_rapier(pose: &Pose) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::from(vector_from_rapier(pose.translation)), rotation_from_rapier(pose.rotation))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_round_trip_and_act_alike() {
        let pose = Isometry3::new(Vector3::new(0.1, -0.2, 0.6), Vector3::new(0.3, -1.1, 2.0));
        let back = pose_from_rapier(&pose_to_rapier(&pose));
        assert!((back.translation.vector - pose.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&pose.rotation) < 1e-6);
        let p = Point3::new(0.01, 0.02, -0.03);
        let expected = pose * p;
        let got = point_from_rapier(pose_to_rapier(&pose).transform_point(point_to_rapier(&p)));
        assert!((got - expected).norm() < 1e-6, "{got} vs {expected}");
        assert_eq!(pose_to_rapier(&pose).translation.z, 600.0, "the world is in millimetres");
    }

    #[test]
    fn each_quantity_scales_by_its_powers_of_length() {
        let v = Vector3::new(0.001, -0.002, 0.5);
        assert!((vector_from_rapier(vector_to_rapier(&v)) - v).norm() < 1e-9);
        assert_eq!(vector_to_rapier(&v).x, 1.0);
        assert_eq!(direction_to_rapier(&v).z, 0.5);
        assert_eq!(moment_to_rapier(&v).x, 1000.0);
        assert_eq!(length_to_rapier(0.0015), 1.5);
        assert!((length_from_rapier(1.5) - 0.0015).abs() < 1e-12);
    }

    /// Why the world is in millimetres: two 3 mm shanks crossing at 90° with a 0.1 mm gap, at
    /// the world's scale, are 0.1 mm apart for parry's GJK (in metres it said 0).
    #[test]
    fn crossing_shanks_are_measured_exactly_at_the_worlds_scale() {
        use rapier3d::parry::{query, shape::Capsule};
        let shank = Capsule::new_y(length_to_rapier(0.006), length_to_rapier(0.0015));
        let below = pose_to_rapier(&Isometry3::identity());
        let across = Isometry3::new(Vector3::new(0.0, 0.0, 0.0031), Vector3::z() * std::f64::consts::FRAC_PI_2);
        let gap = query::distance(&below, &shank, &pose_to_rapier(&across), &shank).unwrap().distance;
        assert!((length_from_rapier(gap) - 1.0e-4).abs() < 1.0e-6, "{} mm", length_from_rapier(gap) * 1e3);
    }
}
