//! The critical time step, from every stiffness in the model (model.md §4).
//!
//! Central differences are stable while dt ≤ 2/ω_max, ω_max² the largest eigenvalue
//! of M⁻¹K over translations and rotations. We bound ω_max² from above with the block
//! Gershgorin theorem on the mass-normalised stiffness M^{-1/2} K M^{-1/2}: for each
//! particle and each of its two 3×3 blocks (translation, rotation), the sum over its
//! springs of the norms of the blocks they couple, each divided by √(μ_a μ_b)
//! (μ the mass or the rotational inertia). A spring between i and j (normal n, lever
//! arms r_i, r_j from the centres to the contact point, translational stiffnesses
//! k_n, k_s, rotational stiffnesses k_b (bending), k_t (twist)) couples:
//! - x_i–x_i, x_i–x_j by ‖K‖ ≤ max(k_n, k_s);
//! - x–θ through the shear spring only, by k_s r;
//! - θ_i–θ_j by k_s r_i r_j + max(k_b, k_t).
//!
//! The bound is rigorous for the linear(ised) springs, so `critical_time_step` is a
//! lower bound of the true critical step (about 1.3–1.8× below it for a bonded
//! packing). Hertz contacts are linearised at a reference overlap; their usual
//! Rayleigh bound π R √(ρ/G) / (0.1631 ν + 0.8766) is also applied.

use crate::engine::bond::{BondGraph, BondLaw, ParallelBond};
use crate::engine::kernels::ContactKernels;
use crate::engine::model::Model;
use crate::engine::state::Vec3;

/// The critical step and what limits it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CriticalStep {
    /// Critical time step (s).
    pub critical_s: f64,
    /// The particle whose row gives the bound.
    pub particle: usize,
    /// What limits it ("bonds and contacts, translation", "… rotation", "Rayleigh").
    pub limit: String,
}

/// Springs a particle row sees, accumulated.
#[derive(Clone, Copy, Default)]
struct Rows {
    trans: f64,
    rot: f64,
}

/// One linear spring between i and j (j = None: a fixed body such as a plate).
#[allow(clippy::too_many_arguments)]
fn add_spring(
    rows: &mut [Rows],
    model: &Model,
    i: usize,
    j: Option<usize>,
    ri: f64,
    rj: f64,
    k_f: f64,
    k_s: f64,
    k_m: f64,
) {
    let im_i = model.inv_mass[i];
    let ii_i = model.inv_inertia[i];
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

/// Inputs of the critical-step estimate.
pub struct StepInputs<'a> {
    /// The model.
    pub model: &'a Model,
    /// Positions (m).
    pub position: &'a [Vec3],
    /// Bonds (may be empty).
    pub bonds: &'a BondGraph,
    /// The contact law's kernels, with its pair properties (None: no contact law).
    pub contacts: Option<&'a dyn ContactKernels>,
    /// Candidate sphere pairs (contacts that may form).
    pub sphere_pairs: &'a [[u32; 2]],
    /// Candidate sphere–plate pairs `[particle, plate]`.
    pub plate_pairs: &'a [[u32; 2]],
    /// Overlap at which Hertz contacts are linearised, as a fraction of the smaller
    /// radius.
    pub reference_overlap: f64,
}

/// The critical time step (s) with the particle and the kind of bound that limit it.
pub fn critical_time_step(inp: &StepInputs) -> CriticalStep {
    let model = inp.model;
    let n = model.len();
    let mut rows = vec![Rows::default(); n];
    for (b, &[i, j]) in inp.bonds.pairs.iter().enumerate() {
        let p = &inp.bonds.props[b];
        let (i, j) = (i as usize, j as usize);
        let d = (inp.position[j] - inp.position[i]).norm();
        let ri = model.radius[i] + 0.5 * (d - model.radius[i] - model.radius[j]);
        let rj = d - ri;
        let (k_f, k_s, k_m) = ParallelBond::springs(p);
        add_spring(&mut rows, model, i, Some(j), ri, rj, k_f, k_s, k_m);
    }
    if let Some(ck) = inp.contacts {
        for &[i, j] in inp.sphere_pairs {
            let (i, j) = (i as usize, j as usize);
            let (r1, r2) = (model.radius[i], model.radius[j]);
            let delta = inp.reference_overlap * r1.min(r2);
            let (sn, st, mu_r) =
                ck.sphere_springs(model.material[i], model.material[j], delta, r1, r2);
            let kr = 2.25 * sn * (mu_r * r1 * r2 / (r1 + r2)).powi(2);
            add_spring(&mut rows, model, i, Some(j), r1, r2, sn.max(st), st, kr);
        }
        // Each plate with its own springs: the law's, or a penalty plate's k_n, k_t.
        for &[i, k] in inp.plate_pairs {
            let i = i as usize;
            let r = model.radius[i];
            let (sn, st) =
                ck.plate_springs(model.material[i], k as usize, inp.reference_overlap * r, r);
            add_spring(&mut rows, model, i, None, r, 0.0, sn.max(st), st, 0.0);
        }
    }
    let mut best = CriticalStep {
        critical_s: f64::INFINITY,
        particle: 0,
        limit: "no spring".into(),
    };
    for (k, r) in rows.iter().enumerate() {
        for (lam, what) in [(r.trans, "translation"), (r.rot, "rotation")] {
            if lam > 0.0 {
                let dt = 2.0 / lam.sqrt();
                if dt < best.critical_s {
                    best = CriticalStep {
                        critical_s: dt,
                        particle: k,
                        limit: format!("bonds and contacts, {what}"),
                    };
                }
            }
        }
    }
    if inp.contacts.is_some_and(|c| c.rayleigh()) {
        for k in 0..n {
            let mat = &model.materials[model.material[k] as usize];
            let g = mat.shear_modulus_pa();
            let dt = std::f64::consts::PI * model.radius[k] * (mat.density_kg_m3 / g).sqrt()
                / (0.1631 * mat.poisson_ratio + 0.8766);
            if dt < best.critical_s {
                best = CriticalStep {
                    critical_s: dt,
                    particle: k,
                    limit: "Rayleigh (Hertz contacts)".into(),
                };
            }
        }
    }
    best
}
