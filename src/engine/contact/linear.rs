//! Linear spring–dashpot contact, with the fields LS-DYNA's DEM cards use
//! (model.md §2b; the thesis's Table 12).
//!
//! - k_n = NormK · K₁R₁ K₂R₂ / (K₁R₁ + K₂R₂), K = E / (3 (1 − 2ν)); for a plate
//!   (R₂ → ∞) k_n = NormK · K₁R₁
//! - k_t = ShearK · k_n
//! - dashpots c_n = NDAMP · 2 √(m* k_n), c_t = TDAMP · 2 √(m* k_t)
//!
//! This reading of the LS-DYNA fields is the usual one; it is not confirmed from
//! LS-DYNA's manual here.

use super::{ContactLaw, FrictionCoefficients, PairCommon, SpringLaw};
use crate::engine::model::Material;
use serde::{Deserialize, Serialize};

/// Linear spring–dashpot parameters (thesis Table 12 as defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinearSpringDashpot {
    /// NormK: normal spring scale on the bulk modulus × radius.
    pub norm_k: f64,
    /// ShearK: k_t / k_n.
    pub shear_k: f64,
    /// NDAMP: normal damping as a fraction of critical.
    pub normal_damping: f64,
    /// TDAMP: tangential damping as a fraction of critical.
    pub tangential_damping: f64,
    /// Fric: sliding friction.
    pub friction: f64,
    /// FricR: rolling friction.
    pub rolling_friction: f64,
    /// Twisting friction (see [`super::HertzMindlin::twisting_friction`]).
    pub twisting_friction: f64,
}

impl Default for LinearSpringDashpot {
    fn default() -> Self {
        LinearSpringDashpot {
            norm_k: 0.01,
            shear_k: 0.286,
            normal_damping: 0.7,
            tangential_damping: 0.4,
            friction: 0.41,
            rolling_friction: 0.001,
            twisting_friction: 0.0,
        }
    }
}

impl LinearSpringDashpot {
    /// Checks the parameters.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        crate::check_positive(errors, &format!("{path}.norm_k"), self.norm_k);
        crate::check_non_negative(errors, &format!("{path}.shear_k"), self.shear_k);
        crate::check_range(
            errors,
            &format!("{path}.normal_damping"),
            self.normal_damping,
            0.0,
            1.0,
        );
        crate::check_range(
            errors,
            &format!("{path}.tangential_damping"),
            self.tangential_damping,
            0.0,
            1.0,
        );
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

/// Effective properties of a linear spring–dashpot pair.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LinearPair {
    /// Bulk moduli K₁, K₂ (Pa).
    pub bulk: [f64; 2],
    /// NormK.
    pub norm_k: f64,
    /// ShearK: k_t / k_n.
    pub shear_k: f64,
    /// Dashpots (2 NDAMP, 2 TDAMP) and friction.
    pub common: PairCommon,
}

impl LinearPair {
    /// The pair of materials `a`, `b` under the law.
    pub fn new(law: &LinearSpringDashpot, a: &Material, b: &Material) -> Self {
        LinearPair {
            bulk: [a.bulk_modulus_pa(), b.bulk_modulus_pa()],
            norm_k: law.norm_k,
            shear_k: law.shear_k,
            common: PairCommon {
                cn_factor: 2.0 * law.normal_damping,
                ct_factor: 2.0 * law.tangential_damping,
                friction: law.friction,
                rolling_friction: law.rolling_friction,
                twisting_friction: law.twisting_friction,
            },
        }
    }
}

/// k_n of the linear law for radii `r1`, `r2` (`r2 = ∞` for a plate).
#[inline(always)]
pub fn normal_stiffness(p: &LinearPair, r1: f64, r2: f64) -> f64 {
    let a = p.bulk[0] * r1;
    if r2.is_infinite() {
        p.norm_k * a
    } else {
        let b = p.bulk[1] * r2;
        p.norm_k * a * b / (a + b)
    }
}

impl SpringLaw for LinearSpringDashpot {
    type Pair = LinearPair;
    #[inline(always)]
    fn common(p: &LinearPair) -> &PairCommon {
        &p.common
    }
    #[inline(always)]
    fn common_mut(p: &mut LinearPair) -> &mut PairCommon {
        &mut p.common
    }
    #[inline(always)]
    fn springs(p: &LinearPair, delta: f64, _r_star: f64, r1: f64, r2: f64) -> (f64, f64, f64) {
        let kn = normal_stiffness(p, r1, r2);
        (kn * delta, kn, p.shear_k * kn)
    }
    /// ½ k_n δ².
    fn strain_energy(p: &LinearPair, delta: f64, _r_star: f64, r1: f64, r2: f64) -> f64 {
        0.5 * normal_stiffness(p, r1, r2) * delta * delta
    }
    fn restitution_factor(e: f64) -> f64 {
        damping_factor(e)
    }
}

/// Restitution of a linear spring–dashpot impact with c = `factor` · √(k m*) and the
/// normal force clamped at zero. In units where k = m* = 1 and the approach speed is
/// 1: x'' = −max(x + factor · x', 0), x(0) = 0, x'(0) = 1, integrated by RK4 until the
/// force vanishes on unloading. With the clamp that is before x returns to 0, so the
/// textbook e = exp(−πζ/√(1 − ζ²)) (ζ = factor / 2) holds only for small ζ; Schwager &
/// Pöschel, "Coefficient of restitution and linear–dashpot model revisited", Granular
/// Matter 9, 2007, give the clamped closed form.
pub fn restitution_of_factor(factor: f64) -> f64 {
    super::impact::rebound_speed(|x, v| -(x + factor * v).max(0.0), 1e-4, 2_000_000)
}

/// The dashpot factor, c = factor · √(k m*), that gives a linear spring–dashpot impact
/// restitution `e` exactly with the force clamped at zero (bisection on
/// [`restitution_of_factor`]; remembered per `e`).
pub fn damping_factor(restitution: f64) -> f64 {
    static MEMO: super::impact::FactorMemo = std::sync::Mutex::new(Vec::new());
    super::impact::memoized(&MEMO, restitution, |e| {
        super::impact::solve_factor(e, restitution_of_factor)
    })
}
impl ContactLaw for LinearSpringDashpot {
    const NAME: &'static str = "Linear";
    fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        LinearSpringDashpot::validate(self, path, errors)
    }
    fn coefficients(&self) -> FrictionCoefficients {
        FrictionCoefficients {
            friction: self.friction,
            rolling_friction: self.rolling_friction,
            twisting_friction: self.twisting_friction,
        }
    }
    fn pair(&self, a: &Material, b: &Material) -> LinearPair {
        LinearPair::new(self, a, b)
    }
}
