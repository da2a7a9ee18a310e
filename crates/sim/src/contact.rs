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
//! The world applies all three as impulses over one step. The normal force is **implicit**
//! (linearised backward Euler): each contact's impulse is the force law evaluated at the end of
//! the step, F_e + k·δ̇·Δt + c·δ̇ with k = dF_e/dδ and c = α·F_e, where δ̇ is the normal velocity
//! the impulses themselves produce ([`LinearisedNormal`]). The impulses of all of an object's
//! gel contacts are solved together, exactly, each kept ≥ 0 ([`solve_normal_impulses`]).
//! Friction and spin friction are then solved at the velocity level, as rigid-body engines solve friction: a few sweeps
//! over the contacts of each object find the impulses that stop the slip predicted at the end
//! of the step (after gravity and the normal impulses), each clamped to its Coulomb limit. A
//! held object therefore stays put instead of creeping, and the solve only removes energy.
//!
//! Why implicit: silicone on a gram-sized screw is a stiff, light contact. A #4-40 screw held by
//! its head (0.9 g) sits on four gel contacts of about 3 kN/m together; its effective mass at
//! the head, with its rotation, is a fraction of a gram, so ω·Δt ≈ 2–4 at the world's 1 ms
//! step, past the explicit (symplectic Euler) limit of 2. An explicit force let such a screw
//! rest, but any motion of the fingertips rang the contact up until the screw was thrown out
//! (`pinch sim inhand --labels 1,5,7 --trials 30 --seed 4 --hold-by-head`: 16 of the 25
//! sensed dropped, within 1–5 control steps); with the implicit law none of 29 is dropped.
//!
//! Material defaults: the DenseTact 2.0 gel is a soft platinum-cure silicone; we take
//! E = 0.10 MPa and ν = 0.49 (nearly incompressible), μ = 1.0 (silicone on steel), α = 2 s/m.

use nalgebra::{DMatrix, DVector, Vector3};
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

/// One contact's normal law linearised about its overlap at the start of a step: the force at
/// the end of the step is F_e + (k·Δt + c)·δ̇, with δ̇ = −v_n the rate at which the overlap grows
/// (module docs). Hunt–Crossley damping gives c = α·F_e.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearisedNormal {
    /// F_e, the quasi-static force at the overlap, newtons.
    pub elastic_n: f64,
    /// k = dF_e/dδ, N/m.
    pub stiffness_n_m: f64,
    /// c, N·s/m.
    pub damping_n_s_m: f64,
}

impl LinearisedNormal {
    /// The law at `depth_m` (see [`GelContactParams::elastic_force_n`] for the arguments).
    pub fn at(params: &GelContactParams, depth_m: f64, gel_radius_m: f64, object_radius_m: f64, travel_m: f64) -> Self {
        let elastic_n = params.elastic_force_n(depth_m, gel_radius_m, object_radius_m, travel_m);
        // Hertz F ∝ δ^{3/2} gives dF/dδ = 3F/2δ inside the travel; beyond it the core adds its
        // own slope, and the Hertz part is the force at the travel.
        let gel_depth = depth_m.min(travel_m);
        let (hertz_n, core_n_m) = if depth_m > travel_m {
            (params.elastic_force_n(travel_m, gel_radius_m, object_radius_m, travel_m), params.core_stiffness_n_m)
        } else {
            (elastic_n, 0.0)
        };
        let stiffness_n_m = if gel_depth > 0.0 { 1.5 * hertz_n / gel_depth + core_n_m } else { 0.0 };
        Self { elastic_n, stiffness_n_m, damping_n_s_m: params.damping_s_m * elastic_n }
    }

    /// How much the step's impulse falls per m/s of outward normal velocity at the end of the
    /// step, N·s²/m: Δt·(k·Δt + c).
    pub fn velocity_gain(&self, dt_s: f64) -> f64 {
        dt_s * (self.stiffness_n_m * dt_s + self.damping_n_s_m)
    }
}

/// One gel contact of a rigid body, as the implicit normal solve sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormalRow {
    pub law: LinearisedNormal,
    /// Unit direction in which the gel pushes the body.
    pub normal: Vector3<f64>,
    /// From the body's centre of mass to the contact point, metres.
    pub arm_m: Vector3<f64>,
    /// The body's velocity at the contact along `normal`, relative to the gel, before the gel's
    /// impulses (gravity over the step included), m/s; negative while it moves into the gel.
    pub normal_velocity_m_s: f64,
}

/// The impulses of all gel contacts of one rigid body over a step of `dt_s`, N·s, one per row:
/// each is its law at the end of the step, λ_k = Δt·F_e,k − g_k·v_k with g_k the
/// [`LinearisedNormal::velocity_gain`] and v_k the normal velocity that all the impulses leave,
/// v = v₀ + J·M⁻¹·Jᵀ·λ. That is the linear system (diag(1/g) + J·M⁻¹·Jᵀ)·λ = Δt·F_e/g − v₀,
/// solved exactly (Cholesky; a body has a handful of gel contacts) with λ ≥ 0 kept by
/// dropping the contacts whose impulse comes out negative (they would pull) and solving again.
/// Gauss–Seidel sweeps are no substitute here: a light object's damping couples two opposite
/// contacts so tightly that 30 sweeps still leave a standing error of a fifth of a millimetre.
pub fn solve_normal_impulses(
    rows: &[NormalRow],
    inv_mass_per_kg: f64,
    inv_inertia: impl Fn(&Vector3<f64>) -> Vector3<f64>,
    dt_s: f64,
) -> Vec<f64> {
    let mut impulses = vec![0.0; rows.len()];
    let mut active: Vec<usize> = (0..rows.len()).filter(|&k| rows[k].law.elastic_n > 0.0).collect();
    let angular: Vec<Vector3<f64>> = rows.iter().map(|r| r.arm_m.cross(&r.normal)).collect();
    let coupling = |k: usize, l: usize| {
        inv_mass_per_kg * rows[k].normal.dot(&rows[l].normal) + angular[k].dot(&inv_inertia(&angular[l]))
    };
    while !active.is_empty() {
        let n = active.len();
        let matrix = DMatrix::from_fn(n, n, |i, j| {
            let (k, l) = (active[i], active[j]);
            coupling(k, l) + if i == j { 1.0 / rows[k].law.velocity_gain(dt_s) } else { 0.0 }
        });
        let rhs = DVector::from_fn(n, |i, _| {
            let row = &rows[active[i]];
            row.law.elastic_n * dt_s / row.law.velocity_gain(dt_s) - row.normal_velocity_m_s
        });
        // diag(1/g) > 0 plus the positive semi-definite J·M⁻¹·Jᵀ: Cholesky fails only on NaN.
        let Some(solution) = matrix.cholesky().map(|c| c.solve(&rhs)) else { break };
        if solution.iter().all(|&l| l >= 0.0) {
            for (i, &k) in active.iter().enumerate() {
                impulses[k] = solution[i];
            }
            break;
        }
        active = active.iter().zip(solution.iter()).filter(|(_, l)| **l > 0.0).map(|(k, _)| *k).collect();
    }
    impulses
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
    fn the_linearised_law_has_the_hertz_slope() {
        let p = GelContactParams::default();
        let law = LinearisedNormal::at(&p, 0.004, R, 0.002, TRAVEL);
        let h = 1e-7;
        let slope = (p.elastic_force_n(0.004 + h, R, 0.002, TRAVEL) - p.elastic_force_n(0.004 - h, R, 0.002, TRAVEL))
            / (2.0 * h);
        assert!((law.stiffness_n_m / slope - 1.0).abs() < 1e-6, "{} vs {slope}", law.stiffness_n_m);
        assert_eq!(law.damping_n_s_m, p.damping_s_m * law.elastic_n);
        let beyond = LinearisedNormal::at(&p, TRAVEL + 0.001, R, 0.002, TRAVEL);
        assert!(beyond.stiffness_n_m > p.core_stiffness_n_m);
        assert_eq!(LinearisedNormal::at(&p, -0.001, R, 0.002, TRAVEL).elastic_n, 0.0);
    }

    fn point_row(law: LinearisedNormal, x: f64, velocity: f64) -> NormalRow {
        NormalRow { law, normal: Vector3::new(x, 0.0, 0.0), arm_m: Vector3::zeros(), normal_velocity_m_s: x * velocity }
    }

    #[test]
    fn each_impulse_is_its_law_at_the_end_of_the_step() {
        let p = GelContactParams::default();
        let (mass, dt, v) = (2e-4, 1e-3, -0.03);
        let laws = [0.0042, 0.0038].map(|d| LinearisedNormal::at(&p, d, R, 0.002, TRAVEL));
        let rows = [point_row(laws[0], 1.0, v), point_row(laws[1], -1.0, v)];
        let impulses = solve_normal_impulses(&rows, 1.0 / mass, |_| Vector3::zeros(), dt);
        let v_end = v + (impulses[0] - impulses[1]) / mass;
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let law = laws[k].elastic_n * dt - laws[k].velocity_gain(dt) * sign * v_end;
            assert!((impulses[k] / law - 1.0).abs() < 1e-9, "{k}: {} vs {law}", impulses[k]);
        }
        // An object leaving one gel fast is let go rather than pulled back.
        let leaving = [point_row(laws[0], 1.0, 50.0)];
        assert_eq!(solve_normal_impulses(&leaving, 1.0 / mass, |_| Vector3::zeros(), dt), vec![0.0]);
    }

    /// A 0.2 g object between two gel contacts 4 mm deep, stepped at 1 ms from a 0.1 mm offset:
    /// the former explicit force rings up (ω·Δt ≈ 2.6), the implicit one settles at the centre.
    #[test]
    fn a_light_pinched_object_is_stable_with_the_implicit_law() {
        let p = GelContactParams::default();
        let (mass, dt, squeeze) = (2e-4, 1e-3, 0.004);
        let run = |implicit: bool| {
            let (mut x, mut v) = (1e-4, 0.0f64);
            for _ in 0..2000 {
                let laws = [squeeze - x, squeeze + x].map(|d| LinearisedNormal::at(&p, d, R, 0.002, TRAVEL));
                let impulse = if implicit {
                    let rows = [point_row(laws[0], 1.0, v), point_row(laws[1], -1.0, v)];
                    let i = solve_normal_impulses(&rows, 1.0 / mass, |_| Vector3::zeros(), dt);
                    [i[0], i[1]]
                } else {
                    // The former explicit law: damping capped to stop the normal motion within
                    // one step, the object's mass shared by its two contacts.
                    [(0, v), (1, -v)].map(|(k, normal_v): (usize, f64)| {
                        let (elastic, cap) = (laws[k].elastic_n, 0.5 * mass * normal_v.abs() / dt);
                        (elastic + (-elastic * p.damping_s_m * normal_v).clamp(-cap, cap)).max(0.0) * dt
                    })
                };
                v += (impulse[0] - impulse[1]) / mass;
                x += v * dt;
                if x.abs() > squeeze {
                    break; // out of the pinch
                }
            }
            x.abs()
        };
        assert!(run(true) < 1e-6, "implicit: {}", run(true));
        assert!(run(false) > 1e-3, "explicit: {}", run(false));
    }
}
