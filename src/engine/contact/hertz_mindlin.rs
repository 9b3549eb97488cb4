//! Hertz–Mindlin contact (thesis eqs. 1–10, corrected in model.md §2a).
//!
//! - normal spring F_ns = 4/3 E* √R* δ^{3/2}, stiffness S_n = 2 E* √(R* δ)
//! - tangential stiffness S_t = 8 G* √(R* δ), incremental: ΔF_ts = −S_t Δδ_t
//! - damping F_nd = −c √(S_n m*) v_n, F_td = −c √(S_t m*) v_t; model.md gives
//!   c = 2 √(5/6) β with β = −ln e / √(ln²e + π²), which is exact only for a linear
//!   spring; we solve for the c that gives the requested restitution e exactly
//!   ([`damping_factor`]).
//! - Coulomb limit |F_t| ≤ μ_s F_n.
//!
//! - strain energy U = ∫F_ns dδ = 8/15 E* √R* δ^{5/2}.
//!
//! The normal force is clamped at zero (no attraction at the end of an impact).

use super::{ContactLaw, FrictionCoefficients, PairCommon, SpringLaw};
use crate::engine::model::{Material, effective_shear_modulus, effective_young_modulus};
use crate::engine::simd::{LANES, Lane};
use serde::{Deserialize, Serialize};

/// Hertz–Mindlin parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HertzMindlin {
    /// Coefficient of restitution e in (0, 1].
    pub restitution: f64,
    /// Sliding friction μ_s (thesis Table 12: Fric 0.41).
    pub friction: f64,
    /// Rolling friction μ_r (thesis Table 12: FricR 0.001).
    pub rolling_friction: f64,
    /// Twisting friction μ_tw: the twisting moment is at most μ_tw a F_n with a the
    /// contact radius (Lubkin's full-slip value for a Hertz contact is 3π/16 μ_s).
    pub twisting_friction: f64,
}

impl Default for HertzMindlin {
    fn default() -> Self {
        HertzMindlin {
            restitution: 0.5,
            friction: 0.41,
            rolling_friction: 0.001,
            twisting_friction: 0.0,
        }
    }
}

impl HertzMindlin {
    /// Checks the parameters.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        let e = self.restitution;
        if !(e.is_finite() && e > 0.0 && e <= 1.0) {
            errors.push(crate::Problem::new(
                format!("{path}.restitution"),
                e,
                "must be in (0, 1]",
            ));
        }
        crate::check_non_negative(errors, &format!("{path}.friction"), self.friction);
        crate::check_non_negative(
            errors,
            &format!("{path}.rolling_friction"),
            self.rolling_friction,
        );
        crate::check_non_negative(
            errors,
            &format!("{path}.twisting_friction"),
            self.twisting_friction,
        );
    }
}

/// β = −ln e / √(ln²e + π²) (0 for e = 1).
pub fn beta(restitution: f64) -> f64 {
    let l = restitution.ln();
    -l / (l * l + std::f64::consts::PI.powi(2)).sqrt()
}

/// The dashpot factor of the model.md / EDEM form, 2 √(5/6) β, so that
/// c = factor · √(S_n m*). This mapping comes from the linear spring–dashpot and is
/// only approximate for a Hertz spring: measured here, e = 0.3 asked gives 0.397.
pub fn damping_factor_tsuji(restitution: f64) -> f64 {
    2.0 * (5.0f64 / 6.0).sqrt() * beta(restitution)
}

/// Restitution of a Hertz impact with dashpot c = `factor` · √(S_n m*) and the normal
/// force clamped at zero. It depends on the factor alone (scale m, k, v out):
/// x'' = −x^{3/2} − factor √(3/2) x^{1/4} x', x(0) = 0, x'(0) = 1, integrated by RK4
/// until the force vanishes on unloading.
pub fn restitution_of_factor(factor: f64) -> f64 {
    let c = factor * 1.5f64.sqrt();
    let acc = |x: f64, v: f64| {
        let xp = x.max(0.0);
        let f = xp.powf(1.5) + c * xp.powf(0.25) * v;
        -f.max(0.0)
    };
    super::impact::rebound_speed(acc, 2e-4, 200_000)
}

/// The dashpot factor, c = factor · √(S_n m*), that gives restitution `e` exactly for
/// a Hertz impact (bisection on [`restitution_of_factor`], remembered per `e`).
/// Departure from model.md's 2 √(5/6) β form ([`damping_factor_tsuji`]), which misses
/// e by up to a third.
pub fn damping_factor(restitution: f64) -> f64 {
    static MEMO: super::impact::FactorMemo = std::sync::Mutex::new(Vec::new());
    super::impact::memoized(&MEMO, restitution, |e| {
        super::impact::solve_factor(e, restitution_of_factor)
    })
}

/// Effective properties of a Hertz–Mindlin pair.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HertzPair {
    /// E* (Pa).
    pub e_star: f64,
    /// G* (Pa).
    pub g_star: f64,
    /// Dashpots and friction.
    pub common: PairCommon,
}

impl HertzPair {
    /// E*, G* of a pair of materials and the law's damping and friction.
    pub fn new(law: &HertzMindlin, a: &Material, b: &Material) -> Self {
        let f = damping_factor(law.restitution);
        HertzPair {
            e_star: effective_young_modulus(a, b),
            g_star: effective_shear_modulus(a, b),
            common: PairCommon {
                cn_factor: f,
                ct_factor: f,
                friction: law.friction,
                rolling_friction: law.rolling_friction,
                twisting_friction: law.twisting_friction,
            },
        }
    }
}

/// The Hertz springs: F_ns = 2/3 S_n δ, S_n = 2 E* √(R* δ), S_t = 8 G* √(R* δ).
#[inline(always)]
pub fn hertz_springs(p: &HertzPair, delta: f64, r_star: f64) -> (f64, f64, f64) {
    let a = (r_star * delta).sqrt();
    let sn = 2.0 * p.e_star * a;
    let st = 8.0 * p.g_star * a;
    (sn * delta * (2.0 / 3.0), sn, st)
}

/// [`hertz_springs`] of [`LANES`] pairs, in its order (the same bits).
#[inline(always)]
pub fn hertz_springs_lanes<F: Lane>(p: [&HertzPair; LANES], delta: F, r_star: F) -> (F, F, F) {
    let e_star = F::load(&p.map(|p| p.e_star));
    let g_star = F::load(&p.map(|p| p.g_star));
    let a = r_star.mul(delta).sqrt();
    let sn = F::splat(2.0).mul(e_star).mul(a);
    let st = F::splat(8.0).mul(g_star).mul(a);
    (sn.mul(delta).mul(F::splat(2.0 / 3.0)), sn, st)
}

/// The Hertz strain energy 8/15 E* √(R* δ) δ² (J).
#[inline]
pub fn hertz_strain_energy(p: &HertzPair, delta: f64, r_star: f64) -> f64 {
    (8.0 / 15.0) * p.e_star * (r_star * delta).sqrt() * delta * delta
}

impl SpringLaw for HertzMindlin {
    type Pair = HertzPair;
    #[inline(always)]
    fn common(p: &HertzPair) -> &PairCommon {
        &p.common
    }
    #[inline(always)]
    fn common_mut(p: &mut HertzPair) -> &mut PairCommon {
        &mut p.common
    }
    #[inline(always)]
    fn springs(p: &HertzPair, delta: f64, r_star: f64, _r1: f64, _r2: f64) -> (f64, f64, f64) {
        hertz_springs(p, delta, r_star)
    }
    #[inline(always)]
    fn springs_lanes<F: Lane>(p: [&HertzPair; LANES], delta: F, r_star: F, _: F, _: F) -> (F, F, F) {
        hertz_springs_lanes(p, delta, r_star)
    }
    fn strain_energy(p: &HertzPair, delta: f64, r_star: f64, _r1: f64, _r2: f64) -> f64 {
        hertz_strain_energy(p, delta, r_star)
    }
    fn restitution_factor(e: f64) -> f64 {
        damping_factor(e)
    }
}

impl ContactLaw for HertzMindlin {
    const NAME: &'static str = "HertzMindlin";
    const RAYLEIGH: bool = true;
    fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        HertzMindlin::validate(self, path, errors)
    }
    fn coefficients(&self) -> FrictionCoefficients {
        FrictionCoefficients {
            friction: self.friction,
            rolling_friction: self.rolling_friction,
            twisting_friction: self.twisting_friction,
        }
    }
    fn pair(&self, a: &Material, b: &Material) -> HertzPair {
        HertzPair::new(self, a, b)
    }
}

/// Closed-form elastic Hertz impact (e = 1) of a pair with effective radius `r_star`,
/// effective mass `m_star`, effective modulus `e_star` and approach speed `v` (SI):
/// returns (largest overlap δ_max, peak force F_max, contact duration t_c).
///
/// δ_max = (15 m* v² / (16 E* √R*))^{2/5}, F_max = 4/3 E* √R* δ_max^{3/2},
/// t_c = 2.943 δ_max / v (Johnson, Contact Mechanics, §11.4; the constant is
/// 2 ∫₀¹ dx/√(1 − x^{5/2}) = 2.9432).
pub fn elastic_impact(r_star: f64, m_star: f64, e_star: f64, v: f64) -> (f64, f64, f64) {
    let k = 4.0 / 3.0 * e_star * r_star.sqrt();
    let dmax = (1.25 * m_star * v * v / k).powf(0.4);
    let fmax = k * dmax.powf(1.5);
    let tc = 2.943_2 * dmax / v;
    (dmax, fmax, tc)
}
