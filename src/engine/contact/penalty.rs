//! The linear penalty spring of a plate with [`super::PlateStiffness::Linear`], as
//! LS-DYNA's node-to-surface contact with a rigid plate: F_n = k_n δ, tangential
//! spring k_t (N/m, given by the scene), dashpots and friction from the plate contact.
//!
//! A plate-only [`SpringLaw`]: it has no scene parameters of its own, so it is not a
//! [`super::ContactLaw`] and not in the registry.

use super::{PairCommon, SpringLaw};
use serde::{Deserialize, Serialize};

/// The penalty law (zero-sized).
pub struct PlatePenalty;

/// A particle material against a penalty plate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PenaltyPair {
    /// Normal stiffness k_n (N/m).
    pub normal_n_per_m: f64,
    /// Tangential stiffness k_t (N/m).
    pub tangential_n_per_m: f64,
    /// Dashpots (2ζ of the plate) and friction (the plate's μ_s, the particle law's
    /// rolling and twisting coefficients).
    pub common: PairCommon,
}

impl SpringLaw for PlatePenalty {
    type Pair = PenaltyPair;
    #[inline(always)]
    fn common(p: &PenaltyPair) -> &PairCommon {
        &p.common
    }
    #[inline(always)]
    fn common_mut(p: &mut PenaltyPair) -> &mut PairCommon {
        &mut p.common
    }
    #[inline(always)]
    fn springs(p: &PenaltyPair, delta: f64, _r_star: f64, _r1: f64, _r2: f64) -> (f64, f64, f64) {
        (
            p.normal_n_per_m * delta,
            p.normal_n_per_m,
            p.tangential_n_per_m,
        )
    }
    /// ½ k_n δ².
    fn strain_energy(p: &PenaltyPair, delta: f64, _r_star: f64, _r1: f64, _r2: f64) -> f64 {
        0.5 * p.normal_n_per_m * delta * delta
    }
    fn restitution_factor(e: f64) -> f64 {
        super::linear::damping_factor(e)
    }
}
