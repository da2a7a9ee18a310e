//! Rolling and spinning resistance at rapier's contacts.
//!
//! rapier models sliding friction only, so an exactly round body (a screw's shank, a capsule,
//! the rim of a pan head) keeps rolling and spinning on its contacts. Worse, rapier 0.36's
//! contact solver pumps such motion: a capsule laid at rest on a flat box starts rolling by
//! itself and settles at about 9 rad/s against an angular damping of 3/s; with friction off
//! it spins in place instead. The drive is that of a lever of about 12 µm spinning and 22 µm
//! rolling (measured from the spin it sustains, and from how much less a resistance of 50 µm
//! decelerates it than the law says). A ball, whose one contact lies below its centre, is not
//! driven. Screws, shanks and tablets lying in the bowl therefore never came to rest.
//!
//! This pass adds what real contacts have: a resisting torque of at most `lever × N` about the
//! relative angular velocity of the two bodies, where N is the contact's normal force (the
//! classical rolling-resistance couple of a contact with a rolling-resistance length, the
//! lever; c_rr = lever / radius). It is applied after each rapier step as
//! an angular impulse of at most `lever × J_n` (J_n: the step's total normal impulse of the
//! pair), split between the two bodies through their world inverse inertias and capped so that
//! it never reverses their relative rotation. Like Coulomb friction it only removes energy.
//! The same lever resists spinning about the normal (pivoting friction), which rapier's
//! simplified friction model treats only through its twist constraint.

use rapier3d::prelude::*;

/// Applies the resistance to every contact pair with a normal impulse in the last step;
/// `lever` is in the world's length units.
pub(crate) fn resist_rolling(physics: &mut PhysicsWorld, lever: f32) {
    if lever <= 0.0 {
        return;
    }
    let loaded: Vec<(Option<RigidBodyHandle>, Option<RigidBodyHandle>, f32)> = physics
        .narrow_phase
        .contact_pairs()
        .filter_map(|pair| {
            let impulse = pair.total_impulse_magnitude();
            let parent = |c: ColliderHandle| physics.colliders.get(c).and_then(|c| c.parent());
            (impulse > 0.0).then(|| (parent(pair.collider1), parent(pair.collider2), impulse))
        })
        .collect();
    for (body1, body2, normal_impulse) in loaded {
        resist_pair(&mut physics.bodies, [body1, body2], lever * normal_impulse);
    }
}

/// The angular velocity and world inverse inertia of a dynamic body; `None` for fixed and
/// kinematic bodies, which take the reaction without moving.
fn spin_state(bodies: &RigidBodySet, handle: Option<RigidBodyHandle>) -> Option<(Vector, AngularInertia)> {
    let body = bodies.get(handle?)?;
    body.is_dynamic().then(|| (body.angvel(), body.mass_properties().effective_world_inv_inertia))
}

/// One pair: an angular impulse of at most `max_impulse` against the relative rotation.
fn resist_pair(bodies: &mut RigidBodySet, handles: [Option<RigidBodyHandle>; 2], max_impulse: f32) {
    let states = handles.map(|h| spin_state(bodies, h));
    if states.iter().all(Option::is_none) {
        return;
    }
    let omega = states.map(|s| s.map_or(Vector::ZERO, |(w, _)| w));
    let relative = omega[0] - omega[1];
    let speed = relative.length();
    if speed <= f32::EPSILON {
        return;
    }
    let axis = relative / speed;
    let response = states.map(|s| s.map_or(Vector::ZERO, |(_, inv_inertia)| inv_inertia * axis));
    let inverse_effective_inertia = axis.dot(response[0] + response[1]);
    if inverse_effective_inertia <= 0.0 {
        return;
    }
    let impulse = (speed / inverse_effective_inertia).min(max_impulse);
    let sign = [-1.0, 1.0];
    for k in 0..2 {
        if let (Some(handle), Some(_)) = (handles[k], states[k]) {
            bodies[handle].set_angvel(omega[k] + response[k] * (sign[k] * impulse), false);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RADIUS_MM: f32 = 3.8;

    /// A 7.6 mm capsule (label 11's shape), or a ball of its radius, on a fixed box, in the
    /// world's millimetres, rolling along −y at `omega` about x, undamped.
    fn rolling_body(omega: f32, shape: ColliderBuilder) -> (PhysicsWorld, RigidBodyHandle) {
        let mut physics = PhysicsWorld { gravity: Vector::new(0.0, 0.0, -9810.0), ..PhysicsWorld::default() };
        physics.integration_parameters.dt = 1.0e-3;
        physics.integration_parameters.length_unit = 10.0;
        physics.integration_parameters.num_solver_iterations = 1;
        physics.integration_parameters.num_internal_pgs_iterations = 4;
        let table = ColliderBuilder::cuboid(500.0, 500.0, 10.0).translation(Vector::new(0.0, 0.0, -10.0));
        physics.insert_collider(table, None);
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::new(0.0, 0.0, RADIUS_MM))
            .angvel(Vector::new(omega, 0.0, 0.0))
            .linvel(Vector::new(0.0, -omega * RADIUS_MM, 0.0))
            .can_sleep(false);
        let handle = physics.bodies.insert(body);
        physics.colliders.insert_with_parent(shape.density(1.1e-6).friction(0.4), handle, &mut physics.bodies);
        (physics, handle)
    }

    fn capsule() -> ColliderBuilder {
        ColliderBuilder::capsule_x(7.05, RADIUS_MM)
    }

    fn ball() -> ColliderBuilder {
        ColliderBuilder::ball(RADIUS_MM)
    }

    /// Steps the rolling ball until it turns slower than 1 % of `omega` or `max_s` passes;
    /// returns that time, seconds.
    fn time_to_stop(omega: f32, lever_mm: f32, max_s: f32) -> f32 {
        let (mut physics, handle) = rolling_body(omega, ball());
        for step in 0..(max_s * 1000.0) as usize {
            physics.step();
            resist_rolling(&mut physics, lever_mm);
            if physics.bodies[handle].angvel().length() < 0.01 * omega {
                return step as f32 * 1.0e-3;
            }
        }
        max_s
    }

    /// A ball, whose one contact lies below its centre, gets none of the capsule's pumped
    /// rolling, so its stopping time is the law's alone.
    #[test]
    fn a_rolling_ball_stops_as_its_rolling_resistance_says() {
        let (physics, handle) = rolling_body(0.0, ball());
        let body = &physics.bodies[handle];
        let mass = body.mass();
        let inertia_axis = 1.0 / (body.mass_properties().effective_world_inv_inertia * Vector::X).x;
        // Rolling about the contact point: (I + m r²) dω/dt = −lever · m g.
        let (omega, lever) = (10.0, 0.05);
        let expected = omega * (inertia_axis + mass * RADIUS_MM * RADIUS_MM) / (lever * mass * 9810.0);
        let measured = time_to_stop(omega, lever, 5.0);
        assert!((measured / expected - 1.0).abs() < 0.15, "stopped after {measured} s, the law says {expected} s");
    }

    #[test]
    fn a_capsule_at_rest_stays_at_rest() {
        let (mut physics, handle) = rolling_body(0.0, capsule());
        for _ in 0..3000 {
            physics.step();
            resist_rolling(&mut physics, 0.05);
        }
        let body = &physics.bodies[handle];
        assert!(body.angvel().length() < 1e-3 && body.linvel().length() < 1e-2, "{:?}", body.angvel());
    }

    #[test]
    fn the_resistance_never_reverses_a_rotation() {
        let (mut physics, handle) = rolling_body(0.0, capsule());
        for _ in 0..50 {
            physics.step();
        }
        physics.bodies[handle].set_angvel(Vector::new(1.0e-4, 0.0, 0.0), true);
        resist_rolling(&mut physics, 10.0);
        let omega = physics.bodies[handle].angvel();
        assert!(omega.x >= 0.0 && omega.length() < 1e-4, "{omega:?}");
    }
}
