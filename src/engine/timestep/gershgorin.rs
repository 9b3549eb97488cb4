//! The block-Gershgorin bound of the critical step: a rigorous upper bound of ω_max².
//!
//! We bound the largest eigenvalue of the mass-normalised stiffness M^{-1/2} K M^{-1/2}
//! from above with the block Gershgorin theorem: for each particle and each of its two
//! 3×3 blocks (translation, rotation), the sum over its springs of the norms of the
//! blocks they couple, each divided by √(μ_a μ_b) (μ the mass or the rotational
//! inertia). A spring between i and j (lever arms r_i, r_j from the centres to the
//! contact point, translational stiffnesses k_n, k_s, rotational stiffnesses k_b
//! (bending), k_t (twist)) couples:
//! - x_i–x_i, x_i–x_j by ‖K‖ ≤ max(k_n, k_s);
//! - x–θ through the shear spring only, by k_s r;
//! - θ_i–θ_j by k_s r_i r_j + max(k_b, k_t).
//!
//! So 2/√(largest row) is a lower bound of the true critical step (about 1.3–1.8×
//! below it for a bonded packing). Not here: the springs ([`super::LinearSprings`]),
//! the operator estimate ([`super::lanczos`]).

use super::{CriticalStep, FIXED, SpringList};
use crate::engine::model::Model;

/// Row sums a particle sees, accumulated.
#[derive(Clone, Copy, Default)]
struct Rows {
    trans: f64,
    rot: f64,
}

/// The bound and where it comes from.
#[derive(Clone, Copy)]
pub(crate) struct Bound {
    /// 2/√(largest row) (s); ∞ with no spring.
    pub critical_s: f64,
    /// The particle of the largest row.
    pub particle: usize,
    /// "translation" or "rotation" (or "no spring").
    pub row: &'static str,
}

impl Bound {
    /// The bound as the critical step (the fallback of the operator estimate).
    pub fn into_step(self, lanczos_iterations: u32) -> CriticalStep {
        let limit = if self.critical_s.is_finite() {
            format!(
                "Gershgorin bound (bonds and contacts, {}), particle {}",
                self.row, self.particle
            )
        } else {
            "no spring".to_string()
        };
        CriticalStep {
            critical_s: self.critical_s,
            gershgorin_s: self.critical_s,
            lanczos_iterations,
            particle: self.particle,
            limit,
        }
    }
}

/// The Gershgorin bound over `springs`.
pub(crate) fn bound<S: SpringList + ?Sized>(model: &Model, springs: &S) -> Bound {
    let mut rows = vec![Rows::default(); model.len()];
    for k in 0..springs.len() {
        let s = &springs.spring(k);
        let i = s.i as usize;
        let (ri, rj) = (s.lever_i, s.lever_j);
        let k_f = s.k.normal_n_per_m.max(s.k.shear_n_per_m);
        let k_s = s.k.shear_n_per_m;
        let k_m = s.k.bending_nm_per_rad.max(s.k.twist_nm_per_rad);
        let im_i = model.inv_mass[i];
        let ii_i = model.inv_inertia[i];
        let j = (s.j != FIXED).then_some(s.j as usize);
        let (im_j, ii_j) = j.map_or((0.0, 0.0), |j| (model.inv_mass[j], model.inv_inertia[j]));
        // x_i row
        rows[i].trans += k_f * (im_i + (im_i * im_j).sqrt())
            + k_s * (ri * (im_i * ii_i).sqrt() + rj * (im_i * ii_j).sqrt());
        // θ_i row
        rows[i].rot += k_s * ri * ((ii_i * im_i).sqrt() + (ii_i * im_j).sqrt())
            + (k_s * ri * ri + k_m) * ii_i
            + (k_s * ri * rj + k_m) * (ii_i * ii_j).sqrt();
        if let Some(j) = j {
            rows[j].trans += k_f * (im_j + (im_i * im_j).sqrt())
                + k_s * (rj * (im_j * ii_j).sqrt() + ri * (im_j * ii_i).sqrt());
            rows[j].rot += k_s * rj * ((ii_j * im_j).sqrt() + (ii_j * im_i).sqrt())
                + (k_s * rj * rj + k_m) * ii_j
                + (k_s * ri * rj + k_m) * (ii_i * ii_j).sqrt();
        }
    }
    let mut best = Bound {
        critical_s: f64::INFINITY,
        particle: 0,
        row: "no spring",
    };
    for (k, r) in rows.iter().enumerate() {
        for (lam, what) in [(r.trans, "translation"), (r.rot, "rotation")] {
            if lam > 0.0 {
                let dt = 2.0 / lam.sqrt();
                if dt < best.critical_s {
                    best = Bound {
                        critical_s: dt,
                        particle: k,
                        row: what,
                    };
                }
            }
        }
    }
    best
}
