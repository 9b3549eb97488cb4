//! Hertz–Mindlin with DMT adhesion (Derjaguin, Muller & Toporov, J. Colloid Interface
//! Sci. 53, 1975; Johnson, Contact Mechanics, §5.5 and Maugis's review for the limits).
//!
//! The DMT model keeps the Hertz profile and adds the attraction of the surfaces just
//! outside the contact as a constant force, F_ad = 2π w R*, with w the work of adhesion
//! (J/m², twice the surface energy of identical surfaces, γ₁ + γ₂ − γ₁₂ in general):
//! - normal force on j: F_n = max(F_ns − c √(S_n m*) v_n, 0) − F_ad while the spheres
//!   overlap (δ > 0), with F_ns, S_n, S_t and the dashpot of [`super::HertzMindlin`];
//! - pull-off: the largest tension the contact carries is F_ad = 2π w R*, reached as
//!   δ → 0⁺; the contact separates at δ = 0 (DMT has no neck, unlike JKR, which
//!   holds down to δ_c < 0 with a pull-off of 3/2 π w R*: DMT is the limit of stiff,
//!   small, weakly adhesive spheres, Tabor parameter ≲ 0.1);
//! - friction, rolling and twisting limits use the compressive Hertz part
//!   max(F_ns − F_d, 0) = F_n + F_ad as their load (the load the contact area
//!   carries), so a contact pulled to the edge of pull-off still sticks;
//! - strain energy U = 8/15 E* √R* δ^{5/2} − F_ad δ (the adhesion's work included).
//!
//! With plates (R₂ → ∞) R* = R of the particle and the same w.

use super::hertz_mindlin::{HertzPair, hertz_springs, hertz_springs_lanes, hertz_strain_energy};
use super::{ContactLaw, FrictionCoefficients, HertzMindlin, SpringLaw};
use crate::engine::model::Material;
use crate::engine::simd::{LANES, Lane};
use serde::{Deserialize, Serialize};

/// DMT parameters: Hertz–Mindlin's and the work of adhesion.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Dmt {
    /// The Hertz–Mindlin part (restitution, friction, rolling, twisting).
    pub hertz: HertzMindlin,
    /// Work of adhesion w (J/m²), ≥ 0 (0 gives Hertz–Mindlin exactly).
    pub work_of_adhesion_j_m2: f64,
}

impl Default for Dmt {
    fn default() -> Self {
        Dmt {
            hertz: HertzMindlin::default(),
            work_of_adhesion_j_m2: 0.0,
        }
    }
}

impl Dmt {
    /// The pull-off force 2π w R* (N) of a pair with effective radius `r_star` (m).
    pub fn pull_off_force(&self, r_star: f64) -> f64 {
        2.0 * std::f64::consts::PI * self.work_of_adhesion_j_m2 * r_star
    }
}

/// Effective properties of a DMT pair.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DmtPair {
    /// The Hertz–Mindlin pair.
    pub hertz: HertzPair,
    /// 2π w (N/m): F_ad = this × R*.
    pub adhesion_per_radius: f64,
}

impl SpringLaw for Dmt {
    type Pair = DmtPair;
    #[inline(always)]
    fn common(p: &DmtPair) -> &super::PairCommon {
        &p.hertz.common
    }
    #[inline(always)]
    fn common_mut(p: &mut DmtPair) -> &mut super::PairCommon {
        &mut p.hertz.common
    }
    #[inline(always)]
    fn springs(p: &DmtPair, delta: f64, r_star: f64, _r1: f64, _r2: f64) -> (f64, f64, f64) {
        hertz_springs(&p.hertz, delta, r_star)
    }
    #[inline(always)]
    fn springs_lanes<F: Lane>(p: [&DmtPair; LANES], delta: F, r_star: F, _: F, _: F) -> (F, F, F) {
        hertz_springs_lanes(p.map(|p| &p.hertz), delta, r_star)
    }
    #[inline(always)]
    fn normal_force(p: &DmtPair, elastic: f64, dashpot: f64, r_star: f64) -> f64 {
        (elastic - dashpot).max(0.0) - p.adhesion_per_radius * r_star
    }
    #[inline(always)]
    fn friction_load(p: &DmtPair, normal_force: f64, r_star: f64) -> f64 {
        normal_force + p.adhesion_per_radius * r_star
    }
    fn strain_energy(p: &DmtPair, delta: f64, r_star: f64, _r1: f64, _r2: f64) -> f64 {
        hertz_strain_energy(&p.hertz, delta, r_star) - p.adhesion_per_radius * r_star * delta
    }
    /// Hertz–Mindlin's (exact without adhesion; adhesion takes more energy).
    fn restitution_factor(e: f64) -> f64 {
        super::hertz_mindlin::damping_factor(e)
    }
}

impl ContactLaw for Dmt {
    const NAME: &'static str = "Dmt";
    const RAYLEIGH: bool = true;
    fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        self.hertz.validate(&format!("{path}.hertz"), errors);
        crate::check_non_negative(
            errors,
            &format!("{path}.work_of_adhesion_j_m2"),
            self.work_of_adhesion_j_m2,
        );
    }
    fn coefficients(&self) -> FrictionCoefficients {
        self.hertz.coefficients()
    }
    fn pair(&self, a: &Material, b: &Material) -> DmtPair {
        DmtPair {
            hertz: self.hertz.pair(a, b),
            adhesion_per_radius: 2.0 * std::f64::consts::PI * self.work_of_adhesion_j_m2,
        }
    }
}
