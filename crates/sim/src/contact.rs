//! Compliant fingertip contact: the force a DenseTact gel hemisphere exerts on an object pressed
//! into it.
//!
//! The gel does not take part in rapier's rigid contact. Per fingertip and object, the physics
//! world measures the geometric overlap δ of the object's collision shapes with the undeformed
//! hemisphere (parry's contact query: the same overlap R − r_hit that the tactile renderer turns
//! into the deformed surface, with the same radius R from the sensor calibration), and applies:
//!
//! - **Normal: Hertz with Hunt–Crossley damping.** F_n = 4/3·E*·√R_eff·δ^{3/2}·(1 + α·δ̇),
//!   clamped at 0 (the gel only pushes), with R_eff = (1/R_gel + 1/R_obj)⁻¹ and
//!   E* = E/(1 − ν²) for a rigid object on an elastic half-space (Johnson, *Contact Mechanics*,
//!   §4.2; Hunt & Crossley 1975). Beyond the gel's travel (20 mm, from the calibration) the
//!   object meets the sensor's rigid core: a stiff linear term `core_stiffness_n_m` is added.
//! - **Tangential: Coulomb.** |F_t| ≤ μ·F_n, opposing the slip of the object over the gel
//!   surface; static while it can hold.
//!
//! - **Spin: torsional friction of the contact patch.** A point contact lets a pinched object
//!   pivot about the line between the fingertips; the gel's patch of radius a = √(R_eff·δ)
//!   (Hertz) resists it with up to M = (3π/16)·μ·F_n·a, the torsional friction of a Hertzian
//!   pressure distribution (Johnson, §7.2). Rolling is not resisted: rolling between the
//!   fingertips is how the in-hand controller turns an object.
//!
//! The world applies all three as impulses over one step. The normal force is explicit; the
//! damping is limited so that one step at most stops the normal motion. Friction and spin
//! friction are solved at the velocity level, as rigid-body engines solve friction: a few
//! projected Gauss–Seidel sweeps over the contacts of each object find the impulses that stop
//! the slip predicted at the end of the step (after gravity and the normal impulses), each
//! clamped to its Coulomb limit. A held object therefore stays put instead of creeping, and the
//! solve only removes energy. Silicone on a gram-sized screw is a stiff, light contact: the
//! explicit normal force needs the world's 1 ms step.
//!
//! Material defaults: the DenseTact 2.0 gel is a soft platinum-cure silicone; we take
//! E = 0.10 MPa and ν = 0.49 (nearly incompressible), μ = 1.0 (silicone on steel), α = 2 s/m.

use serde::{Deserialize, Serialize};

/// Parameters of the gel's force law (module docs). Geometry (radius, travel) comes from the
/// sensor calibration, as for the renderer.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GelContactParams {
    /// Young's modulus of the gel, pascals.
    pub youngs_modulus_pa: f64,
    pub poisson_ratio: f64,
    /// Hunt–Crossley damping α, seconds per metre.
    pub damping_s_m: f64,
    /// Coulomb friction coefficient μ.
    pub friction: f64,
    /// Stiffness of the rigid core beyond the gel's travel, N/m.
    pub core_stiffness_n_m: f64,
}

impl Default for GelContactParams {
    fn default() -> Self {
        Self {
            youngs_modulus_pa: 1.0e5,
            poisson_ratio: 0.49,
            damping_s_m: 2.0,
            friction: 1.0,
            core_stiffness_n_m: 2.0e4,
        }
    }
}

impl GelContactParams {
    /// E* of a rigid object on the gel, pascals.
    pub fn effective_modulus_pa(&self) -> f64 {
        self.youngs_modulus_pa / (1.0 - self.poisson_ratio * self.poisson_ratio)
    }

    pub fn validate(&self) -> Result<(), String> {
        let positive = [("youngs_modulus_pa", self.youngs_modulus_pa), ("core_stiffness_n_m", self.core_stiffness_n_m)];
        if let Some((name, v)) = pinch_core::params::first_not_positive(&positive) {
            return Err(format!("`{name}` must be positive, got {v}"));
        }
        if !(0.0..0.5).contains(&self.poisson_ratio) {
            return Err(format!("`poisson_ratio` must be in [0, 0.5), got {}", self.poisson_ratio));
        }
        if !(self.damping_s_m >= 0.0 && self.friction >= 0.0) {
            return Err("`damping_s_m` and `friction` must be ≥ 0".into());
        }
        Ok(())
    }

    /// The quasi-static normal force for an overlap `depth_m` against an object surface of
    /// curvature radius `object_radius_m`, newtons (Hertz, plus the core beyond `travel_m`).
    pub fn elastic_force_n(&self, depth_m: f64, gel_radius_m: f64, object_radius_m: f64, travel_m: f64) -> f64 {
        if depth_m <= 0.0 {
            return 0.0;
        }
        let r_eff = 1.0 / (1.0 / gel_radius_m + 1.0 / object_radius_m.max(1e-4));
        let gel_depth = depth_m.min(travel_m);
        let hertz = 4.0 / 3.0 * self.effective_modulus_pa() * r_eff.sqrt() * gel_depth.powf(1.5);
        hertz + self.core_stiffness_n_m * (depth_m - travel_m).max(0.0)
    }
}

/// The normal force of one contact over a step, newtons: Hertz with Hunt–Crossley damping, the
/// damping limited so that it can at most stop the normal motion within the step (module docs).
///
/// `normal_velocity_m_s` is the object's velocity relative to the gel along the outward normal
/// (negative while it moves into the gel); `effective_mass_kg` the object's mass at the contact
/// point along the normal.
#[allow(clippy::too_many_arguments)] // the physical quantities of one contact, all needed
pub fn normal_force_n(
    params: &GelContactParams,
    depth_m: f64,
    normal_velocity_m_s: f64,
    object_radius_m: f64,
    gel_radius_m: f64,
    travel_m: f64,
    effective_mass_kg: f64,
    dt_s: f64,
) -> f64 {
    let elastic = params.elastic_force_n(depth_m, gel_radius_m, object_radius_m, travel_m);
    if elastic <= 0.0 {
        return 0.0;
    }
    // δ̇ = −v_n: the object moving into the gel deepens the overlap.
    let damped = elastic * params.damping_s_m * (-normal_velocity_m_s);
    let cap = effective_mass_kg * normal_velocity_m_s.abs() / dt_s;
    (elastic + damped.clamp(-cap, cap)).max(0.0)
}

/// Radius of the Hertz contact patch, metres.
pub fn contact_radius_m(depth_m: f64, gel_radius_m: f64, object_radius_m: f64) -> f64 {
    let r_eff = 1.0 / (1.0 / gel_radius_m + 1.0 / object_radius_m.max(1e-4));
    (r_eff * depth_m.max(0.0)).sqrt()
}

/// The Coulomb limit of the tangential force, newtons.
pub fn friction_limit_n(params: &GelContactParams, force_n: f64) -> f64 {
    params.friction * force_n.max(0.0)
}

/// The torsional friction limit of a Hertz patch of radius `patch_radius_m`, N·m.
pub fn spin_limit_n_m(params: &GelContactParams, force_n: f64, patch_radius_m: f64) -> f64 {
    3.0 * std::f64::consts::PI / 16.0 * params.friction * force_n.max(0.0) * patch_radius_m
}

#[cfg(test)]
mod tests {
    use super::*;

    const R: f64 = 0.0155;
    const TRAVEL: f64 = 0.020;

    #[test]
    fn hertz_force_grows_with_the_three_halves_power() {
        let p = GelContactParams::default();
        let f1 = p.elastic_force_n(0.001, R, 0.002, TRAVEL);
        let f4 = p.elastic_force_n(0.004, R, 0.002, TRAVEL);
        assert!((f4 / f1 - 8.0).abs() < 1e-9, "{f4} / {f1}");
        assert_eq!(p.elastic_force_n(-0.001, R, 0.002, TRAVEL), 0.0);
        // Beyond the travel the rigid core takes over: much stiffer.
        let before = p.elastic_force_n(TRAVEL, R, 0.002, TRAVEL);
        let after = p.elastic_force_n(TRAVEL + 0.001, R, 0.002, TRAVEL);
        assert!(after - before > 10.0, "{before} → {after}");
    }

    #[test]
    fn friction_and_spin_limits() {
        let p = GelContactParams::default();
        assert_eq!(friction_limit_n(&p, 2.0), 2.0 * p.friction);
        assert_eq!(friction_limit_n(&p, -1.0), 0.0);
        let a = contact_radius_m(0.004, R, 0.002);
        assert!((a - (0.004f64 / (1.0 / R + 1.0 / 0.002)).sqrt()).abs() < 1e-15);
        assert!((spin_limit_n_m(&p, 1.0, a) - 3.0 * std::f64::consts::PI / 16.0 * a).abs() < 1e-15);
    }

    #[test]
    fn damping_never_pulls_a_separating_object_back() {
        let p = GelContactParams::default();
        assert!(normal_force_n(&p, 0.0005, 5.0, 0.002, R, TRAVEL, 0.001, 1e-3) >= 0.0);
        let elastic = p.elastic_force_n(0.002, R, 0.002, TRAVEL);
        let pressing = normal_force_n(&p, 0.002, -0.05, 0.002, R, TRAVEL, 0.001, 1e-3);
        assert!(pressing > elastic);
    }
}
