//! The fingertip gels' forces on the objects over one physics step; the force law and why it is
//! solved this way are in the module docs of [`crate::contact`]. The step finds where each
//! object's collision shapes overlap either gel hemisphere, solves the implicit normal impulses
//! of each object's contacts together, then Coulomb and spin friction by projected Gauss–Seidel
//! on the velocities those leave, and applies the impulses to rapier's bodies.

use super::{FingertipContact, SimWorld};
use crate::contact::{
    LinearisedNormal, NormalRow, contact_radius_m, friction_limit_n, solve_normal_impulses, spin_limit_n_m,
};
use crate::glam_convert::{
    angular_velocity_from_rapier, direction_from_rapier, length_from_rapier, length_to_rapier, moment_to_rapier,
    point_from_rapier, point_to_rapier, pose_to_rapier, vector_from_rapier, vector_to_rapier,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d::parry::query;
use rapier3d::parry::shape::Ball;
use rapier3d::prelude::RigidBody;
use std::collections::{BTreeMap, HashMap};

/// Gauss–Seidel sweeps of the fingertip friction solve per step.
const FRICTION_SWEEPS: usize = 20;

/// One collision shape of an object overlapping one fingertip's gel hemisphere.
pub(super) struct GelHit {
    /// 0: right fingertip, 1: left.
    pub tip: usize,
    pub object: usize,
    /// Overlap with the undeformed hemisphere, metres.
    pub depth: f64,
    /// The direction in which the gel pushes the object.
    pub normal: Vector3<f64>,
    /// Midway between the gel's and the shape's deepest points.
    pub point: Point3<f64>,
    /// The shape's curvature radius for the Hertz law, metres.
    pub radius: f64,
}

/// The velocity change the gel impulses found so far give each object: linear, angular.
type VelocityChanges = HashMap<usize, (Vector3<f64>, Vector3<f64>)>;

/// What the friction solve found for one hit: the tangential impulse (N·s) and the spin impulse
/// about the normal (N·m·s).
struct FrictionImpulse {
    tangential: Vector3<f64>,
    spin: f64,
}

impl SimWorld {
    /// The gel contact of both fingertips over one step, from their poses `before` and `after`
    /// it (right, left).
    pub(super) fn apply_gel_contacts(
        &mut self,
        before: &(Isometry3<f64>, Isometry3<f64>),
        after: &(Isometry3<f64>, Isometry3<f64>),
        dt: f64,
    ) {
        let mut hits = self.gel_overlaps(0, &before.0);
        hits.extend(self.gel_overlaps(1, &before.1));
        let tip_velocities: Vec<Vector3<f64>> = hits
            .iter()
            .map(|h| {
                let (from, to) = if h.tip == 0 { (before.0, after.0) } else { (before.1, after.1) };
                point_velocity(&from, &to, &h.point, dt)
            })
            .collect();
        let (impulses, mut delta) = self.normal_impulses(&hits, &tip_velocities, dt);
        let forces: Vec<f64> = impulses.iter().map(|i| i / dt).collect();
        let spin =
            |from: &Isometry3<f64>, to: &Isometry3<f64>| (to.rotation * from.rotation.inverse()).scaled_axis() / dt;
        let tip_spins = [spin(&before.0, &after.0), spin(&before.1, &after.1)];
        let friction = self.friction_impulses(&hits, &forces, &tip_velocities, &tip_spins, &mut delta, dt);
        self.apply_impulses(&hits, &forces, &friction, dt);
    }

    /// The collision shapes of the remaining objects that overlap the gel hemisphere of
    /// fingertip `tip` at `tip_w`, object by object. Overlaps behind the hemisphere's base (the
    /// sensor's body, not gel) are left out.
    pub(super) fn gel_overlaps(&self, tip: usize, tip_w: &Isometry3<f64>) -> Vec<GelHit> {
        let radius = self.calibration.radius_m();
        let ball = Ball::new(length_to_rapier(radius));
        let ball_pose = pose_to_rapier(tip_w);
        let centre = tip_w.translation.vector;
        let axis = tip_w.rotation * Vector3::z();
        let mut hits = Vec::new();
        for (index, object) in self.remaining() {
            let p = vector_from_rapier(self.physics.bodies[object.body].translation());
            if (p - centre).norm() > radius + object.bounding_radius_m {
                continue;
            }
            for (handle, curvature) in &object.colliders {
                let collider = &self.physics.colliders[*handle];
                let Ok(Some(c)) = query::contact(&ball_pose, &ball, collider.position(), collider.shape(), 0.0) else {
                    continue;
                };
                let on_gel = point_from_rapier(c.point1);
                if c.dist >= 0.0 || (on_gel.coords - centre).dot(&axis) < -0.1 * radius {
                    continue;
                }
                hits.push(GelHit {
                    tip,
                    object: index,
                    depth: -length_from_rapier(c.dist),
                    normal: direction_from_rapier(c.normal1),
                    point: Point3::from(0.5 * (on_gel.coords + point_from_rapier(c.point2).coords)),
                    radius: *curvature,
                });
            }
        }
        hits
    }

    /// The implicit normal impulses of every hit, N·s, solved object by object
    /// ([`solve_normal_impulses`]), and the velocity change they give each object.
    fn normal_impulses(
        &self,
        hits: &[GelHit],
        tip_velocities: &[Vector3<f64>],
        dt: f64,
    ) -> (Vec<f64>, VelocityChanges) {
        let radius = self.calibration.radius_m();
        let travel = self.calibration.max_indentation_m();
        let gravity = vector_from_rapier(self.physics.gravity) * dt;
        let mut by_object = BTreeMap::<usize, Vec<usize>>::new();
        for (k, h) in hits.iter().enumerate() {
            by_object.entry(h.object).or_default().push(k);
        }
        let mut impulses = vec![0.0; hits.len()];
        let mut delta = VelocityChanges::new();
        for (object, members) in &by_object {
            let body = &self.physics.bodies[self.objects[*object].body];
            let rows: Vec<NormalRow> = members
                .iter()
                .map(|&k| {
                    let h = &hits[k];
                    let velocity = vector_from_rapier(body.velocity_at_point(point_to_rapier(&h.point))) + gravity;
                    NormalRow {
                        law: LinearisedNormal::at(&self.config.gel, h.depth, radius, h.radius, travel),
                        normal: h.normal,
                        arm_m: h.point.coords - vector_from_rapier(body.center_of_mass()),
                        normal_velocity_m_s: (velocity - tip_velocities[k]).dot(&h.normal),
                    }
                })
                .collect();
            let inertia = BodyInertia::of(body, &hits[members[0]].point);
            let solved = solve_normal_impulses(&rows, inertia.inv_mass, |t| inertia.inv_inertia(t), dt);
            let (mut dv, mut dw) = (Vector3::zeros(), Vector3::zeros());
            for ((&k, row), impulse) in members.iter().zip(&rows).zip(solved) {
                impulses[k] = impulse;
                dv += row.normal * (impulse * inertia.inv_mass);
                dw += inertia.inv_inertia(&row.arm_m.cross(&(row.normal * impulse)));
            }
            delta.insert(*object, (dv, dw));
        }
        (impulses, delta)
    }

    /// Friction and spin friction by projected Gauss–Seidel on the velocities predicted after
    /// gravity and the normal impulses (`delta`, updated as the sweeps go): each hit's impulses
    /// stop its slip and spin relative to the gel, within their Coulomb limits.
    fn friction_impulses(
        &self,
        hits: &[GelHit],
        forces_n: &[f64],
        tip_velocities: &[Vector3<f64>],
        tip_spins: &[Vector3<f64>],
        delta: &mut VelocityChanges,
        dt: f64,
    ) -> Vec<FrictionImpulse> {
        let radius = self.calibration.radius_m();
        let travel = self.calibration.max_indentation_m();
        let gravity = vector_from_rapier(self.physics.gravity) * dt;
        let gel = &self.config.gel;
        let bodies: Vec<&RigidBody> = hits.iter().map(|h| &self.physics.bodies[self.objects[h.object].body]).collect();
        let inertias: Vec<BodyInertia> = hits.iter().zip(&bodies).map(|(h, b)| BodyInertia::of(b, &h.point)).collect();
        let limits: Vec<(f64, f64)> = hits
            .iter()
            .zip(forces_n)
            .map(|(h, &force)| {
                let patch = contact_radius_m(h.depth.min(travel), radius, h.radius);
                (friction_limit_n(gel, force) * dt, spin_limit_n_m(gel, force, patch) * dt)
            })
            .collect();
        let mut out: Vec<FrictionImpulse> =
            hits.iter().map(|_| FrictionImpulse { tangential: Vector3::zeros(), spin: 0.0 }).collect();
        for _ in 0..FRICTION_SWEEPS {
            for (k, h) in hits.iter().enumerate() {
                let (s, inertia, (friction_limit, spin_limit)) = (&mut out[k], &inertias[k], limits[k]);
                let (dv, dw) = delta[&h.object];
                let v = vector_from_rapier(bodies[k].linvel()) + gravity + dv;
                let w = angular_velocity_from_rapier(bodies[k].angvel()) + dw;
                let relative = v + w.cross(&inertia.arm) - tip_velocities[k];
                let slip = relative - h.normal * relative.dot(&h.normal);
                let mut applied = Vector3::zeros();
                if let Some(direction) = slip.try_normalize(1e-12) {
                    let wanted = s.tangential - slip * inertia.effective_mass(&direction);
                    let total =
                        if wanted.norm() > friction_limit { wanted * (friction_limit / wanted.norm()) } else { wanted };
                    applied = total - s.tangential;
                    s.tangential = total;
                }
                let spin_rate =
                    (w + inertia.inv_inertia(&inertia.arm.cross(&applied)) - tip_spins[h.tip]).dot(&h.normal);
                let spin_inertia = 1.0 / h.normal.dot(&inertia.inv_inertia(&h.normal)).max(1e-12);
                let total_spin = (s.spin - spin_rate * spin_inertia).clamp(-spin_limit, spin_limit);
                let applied_spin = total_spin - s.spin;
                s.spin = total_spin;
                let torque = inertia.arm.cross(&applied) + h.normal * applied_spin;
                let entry = delta.get_mut(&h.object).expect("every hit has a delta");
                entry.0 += applied * inertia.inv_mass;
                entry.1 += inertia.inv_inertia(&torque);
            }
        }
        out
    }

    /// Applies the solved impulses to the bodies and records what each gel touches.
    fn apply_impulses(&mut self, hits: &[GelHit], forces_n: &[f64], friction: &[FrictionImpulse], dt: f64) {
        let mut contacts: [FingertipContact; 2] = Default::default();
        for ((h, &force), f) in hits.iter().zip(forces_n).zip(friction) {
            let impulse = h.normal * (force * dt) + f.tangential;
            let body = &mut self.physics.bodies[self.objects[h.object].body];
            body.apply_impulse_at_point(vector_to_rapier(&impulse), point_to_rapier(&h.point), true);
            body.apply_torque_impulse(moment_to_rapier(&(h.normal * f.spin)), true);
            let record = &mut contacts[h.tip];
            match record.touching.iter().position(|(o, _)| *o == h.object) {
                Some(k) => {
                    record.touching[k].1 = record.touching[k].1.max(h.depth);
                    record.force_n[k] += force;
                }
                None => {
                    record.touching.push((h.object, h.depth));
                    record.force_n.push(force);
                }
            }
        }
        self.contacts = contacts;
    }
}

/// A body's inverse mass and inertia seen from a contact point.
struct BodyInertia {
    inv_mass: f64,
    inv_inertia_world: rapier3d::parry::utils::SdpMatrix3<f32>,
    /// From the centre of mass to the contact point.
    arm: Vector3<f64>,
}

impl BodyInertia {
    fn of(body: &RigidBody, point: &Point3<f64>) -> Self {
        Self {
            inv_mass: 1.0 / f64::from(body.mass()).max(1e-9),
            inv_inertia_world: body.mass_properties().effective_world_inv_inertia,
            arm: point.coords - vector_from_rapier(body.center_of_mass()),
        }
    }

    fn inv_inertia(&self, torque_impulse: &Vector3<f64>) -> Vector3<f64> {
        angular_velocity_from_rapier(self.inv_inertia_world * moment_to_rapier(torque_impulse))
    }

    /// Mass of the body at the point along the unit direction `d`.
    fn effective_mass(&self, d: &Vector3<f64>) -> f64 {
        let rd = self.arm.cross(d);
        1.0 / (self.inv_mass + rd.dot(&self.inv_inertia(&rd)))
    }
}

/// The velocity of the point `p` of a body moving from `from` to `to` in `dt`.
fn point_velocity(from: &Isometry3<f64>, to: &Isometry3<f64>, p: &Point3<f64>, dt: f64) -> Vector3<f64> {
    let v = (to.translation.vector - from.translation.vector) / dt;
    let omega = (to.rotation * from.rotation.inverse()).scaled_axis() / dt;
    v + omega.cross(&(p.coords - to.translation.vector))
}
