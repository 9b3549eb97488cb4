//! The parallel-bond law (Potyondy & Cundall 2004; thesis §2.3, §3.3; model.md §3).
//!
//! A bond is a cement disc of radius R̄ between particles A and B, with
//! A = π R̄², I = π R̄⁴ / 4, J = π R̄⁴ / 2 and normal stiffness per unit area
//! k̄n = G_b / L, L = R_A + R_B (G_b is LS-DYNA's PBN), shear stiffness k̄s = (k̄s/k̄n) k̄n.
//!
//! Each step, from the relative motion at the contact point:
//! - normal force F̄n = k̄n A (d − d₀) with d the centre distance and d₀ its value at
//!   formation (the sum of ΔF̄n = k̄n A ΔU_n without its drift under rotation),
//!   tension positive;
//! - shear force ΔF̄s = −k̄s A ΔU_s, twisting moment ΔM̄n = −k̄s J Δθ_n, bending moment
//!   ΔM̄s = −k̄n I Δθ_s, the stored shear force and bending moment first turned into the
//!   current contact plane.
//!
//! Failure (thesis eqs. 21–22, tension positive):
//! σ_max = F̄n / A + |M̄s| R̄ / I ≥ σ̄c (tensile), τ_max = |F̄s| / A + |M̄n| R̄ / J ≥ τ̄c
//! (shear). (The thesis prints R̄² in I and J: an extraction error; model.md §3.)

use crate::engine::contact::{PairForce, rotate_into_plane};
use crate::engine::state::Vec3;
use serde::{Deserialize, Serialize};

/// How a bond failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FailureMode {
    /// σ_max ≥ σ̄c.
    Tension,
    /// τ_max ≥ τ̄c.
    Shear,
}

/// Constant properties of one bond.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondProps {
    /// Bond radius R̄ (m).
    pub radius: f64,
    /// A = π R̄² (m²).
    pub area: f64,
    /// I = π R̄⁴ / 4 (m⁴).
    pub inertia: f64,
    /// J = π R̄⁴ / 2 (m⁴).
    pub polar: f64,
    /// k̄n A (N/m).
    pub kn_area: f64,
    /// k̄s A (N/m).
    pub ks_area: f64,
    /// k̄n I (N·m/rad).
    pub kn_inertia: f64,
    /// k̄s J (N·m/rad).
    pub ks_polar: f64,
    /// Centre distance at formation d₀ (m).
    pub rest_length: f64,
    /// Tensile strength σ̄c (Pa).
    pub tensile_strength: f64,
    /// Shear strength τ̄c (Pa).
    pub shear_strength: f64,
    /// 1 / (A σ̄c) and R̄ / (I σ̄c), 1 / (A τ̄c), R̄ / (J τ̄c): the failure test as
    /// products (1/Pa·N etc.), precomputed.
    pub failure_scale: [f64; 4],
}

impl BondProps {
    /// Properties from G_b (Pa), k̄s/k̄n, R̄ (m), L = R_A + R_B (m), d₀ (m) and strengths.
    pub fn new(
        modulus_pa: f64,
        stiffness_ratio: f64,
        radius: f64,
        sum_radii: f64,
        rest_length: f64,
        tensile_strength: f64,
        shear_strength: f64,
    ) -> Self {
        let pi = std::f64::consts::PI;
        let area = pi * radius * radius;
        let inertia = pi * radius.powi(4) / 4.0;
        let polar = pi * radius.powi(4) / 2.0;
        let kn = modulus_pa / sum_radii;
        let ks = stiffness_ratio * kn;
        BondProps {
            radius,
            area,
            inertia,
            polar,
            kn_area: kn * area,
            ks_area: ks * area,
            kn_inertia: kn * inertia,
            ks_polar: ks * polar,
            rest_length,
            tensile_strength,
            shear_strength,
            failure_scale: [0.0; 4],
        }
        .with_strengths(tensile_strength, shear_strength)
    }

    /// The same bond with tensile strength σ̄c and shear strength τ̄c (Pa) replaced,
    /// its precomputed failure test with them.
    pub fn with_strengths(&self, tensile_strength: f64, shear_strength: f64) -> Self {
        BondProps {
            tensile_strength,
            shear_strength,
            failure_scale: [
                1.0 / (self.area * tensile_strength),
                self.radius / (self.inertia * tensile_strength),
                1.0 / (self.area * shear_strength),
                self.radius / (self.polar * shear_strength),
            ],
            ..*self
        }
    }
}

/// Evolving force and moment of one bond, acting on the second particle (B); the
/// first receives the opposite.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BondLoad {
    /// Normal force F̄n (N), tension positive.
    pub normal_force: f64,
    /// Shear force F̄s on B (N), in the contact plane.
    pub shear_force: Vec3,
    /// Twisting moment M̄n on B about n (N·m).
    pub twist_moment: f64,
    /// Bending moment M̄s on B (N·m), in the contact plane.
    pub bend_moment: Vec3,
}

/// Largest tensile and shear stresses of a bond under a load, eqs. 21–22:
/// (σ_max, τ_max) in Pa.
#[inline(always)]
pub fn bond_stresses(p: &BondProps, l: &BondLoad) -> (f64, f64) {
    let sigma = l.normal_force / p.area + l.bend_moment.norm() * p.radius / p.inertia;
    let tau = l.shear_force.norm() / p.area + l.twist_moment.abs() * p.radius / p.polar;
    (sigma, tau)
}

/// Failure test: the mode, if the bond fails under this load. When both criteria
/// are met the one exceeded by the larger ratio is recorded.
#[inline(always)]
pub fn failure(p: &BondProps, sigma: f64, tau: f64) -> Option<FailureMode> {
    let rs = sigma / p.tensile_strength;
    let rt = tau / p.shear_strength;
    if rs >= 1.0 || rt >= 1.0 {
        Some(if rs >= rt {
            FailureMode::Tension
        } else {
            FailureMode::Shear
        })
    } else {
        None
    }
}

/// Inputs of one bond update: both particles' state.
pub struct BondEnds {
    /// Positions of A and B (m).
    pub x: [Vec3; 2],
    /// Velocities (m/s).
    pub v: [Vec3; 2],
    /// Angular velocities (rad/s).
    pub w: [Vec3; 2],
    /// Radii (m).
    pub r: [f64; 2],
}

/// Result of one bond update.
pub struct BondUpdate {
    /// Force on B and torques on A and B.
    pub out: PairForce,
    /// Whether the bond fails under this load (eqs. 21–22).
    pub failing: bool,
}

/// Advances one bond by `dt`: updates its load and returns the force and torques.
#[inline(always)]
pub fn update(p: &BondProps, load: &mut BondLoad, e: &BondEnds, dt: f64) -> BondUpdate {
    let d = e.x[1] - e.x[0];
    let dist = d.norm();
    let n = d * (1.0 / dist);
    // Contact point in the middle of the gap (or overlap).
    let ra = e.r[0] + 0.5 * (dist - e.r[0] - e.r[1]);
    let rb = dist - ra;
    let (wa, wb) = (e.w[0], e.w[1]);
    // Velocity of B relative to A at the contact point.
    let vc = e.v[1] - e.v[0] - (wa * ra + wb * rb).cross(&n);
    let du = vc * dt;
    let du_s = du - n * du.dot(&n);
    let spin = 0.5 * (wa + wb).dot(&n) * dt;
    let dtheta = (wb - wa) * dt;
    let dtheta_n = dtheta.dot(&n);
    let dtheta_s = dtheta - n * dtheta_n;

    load.normal_force = p.kn_area * (dist - p.rest_length);
    load.shear_force = rotate_into_plane(load.shear_force, &n, spin) - du_s * p.ks_area;
    load.twist_moment -= p.ks_polar * dtheta_n;
    load.bend_moment = rotate_into_plane(load.bend_moment, &n, spin) - dtheta_s * p.kn_inertia;

    // σ_max/σ̄c = a F̄n + b |M̄s| ≥ 1 or τ_max/τ̄c = c |F̄s| + d |M̄n| ≥ 1, with precomputed
    // factors and squared norms: b|M̄s| < 1 − a F̄n ⟺ b²|M̄s|² < (1 − a F̄n)² when the
    // right side is positive, so no square root and no division per bond.
    let fs = &p.failure_scale;
    let rest_t = 1.0 - load.normal_force * fs[0];
    let rest_s = 1.0 - load.twist_moment.abs() * fs[3];
    let bend2 = load.bend_moment.norm_squared() * (fs[1] * fs[1]);
    let shear2 = load.shear_force.norm_squared() * (fs[2] * fs[2]);
    // A load whose stress overflowed is a numerical blow-up, not a fracture: the bond
    // keeps it, so the state turns non-finite and the step reports it (a failure here
    // would zero the force and hide the blow-up behind finite runaway particles).
    let finite =
        rest_t.is_finite() && rest_s.is_finite() && bend2.is_finite() && shear2.is_finite();
    let failing = finite
        && (rest_t <= 0.0
            || bend2 >= rest_t * rest_t
            || rest_s <= 0.0
            || shear2 >= rest_s * rest_s);
    let f_b = load.shear_force - n * load.normal_force;
    let m_b = n * load.twist_moment + load.bend_moment;
    let nxf = n.cross(&f_b);
    BondUpdate {
        out: PairForce {
            force_j: f_b,
            torque_i: -nxf * ra - m_b,
            torque_j: -nxf * rb + m_b,
        },
        failing,
    }
}
