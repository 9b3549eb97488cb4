//! The critical time step, from every stiffness in the model (model.md §4).
//!
//! Central differences (leapfrog) are stable while dt ≤ 2/ω_max, ω_max² the largest
//! eigenvalue of M⁻¹K over translations and rotations: K the stiffness of every bond
//! and of every candidate contact (linearised at a reference overlap), M the masses and
//! rotational inertias. Two estimates of it, from the same list of linear springs:
//!
//! - [`lanczos`]: the operator itself. λ_max of the mass-normalised stiffness
//!   M^{-1/2} K M^{-1/2} by the Lanczos iteration on its product with a vector (K is
//!   never assembled), stopped when the residual bound of the largest Ritz value falls
//!   below 10⁻³ of it; the estimate is that Ritz value plus its residual bound. This is
//!   the critical step a [`crate::engine::world::TimeStep::Auto`] rule scales: measured
//!   within 0.1 % of the true limit of a bonded chain found by bisection
//!   (tests/stability.rs).
//! - [`gershgorin`]: a rigorous upper bound of ω_max² (block Gershgorin), so a lower
//!   bound of the critical step, 1.3–1.8× below it for a bonded packing. It is the
//!   guaranteed fallback (the Lanczos estimate is never taken below it, and is
//!   replaced by it when the iteration fails), and is reported beside it.
//!
//! Hertz contacts are linearised at a reference overlap (their tangent stiffness
//! there); their usual Rayleigh bound π R √(ρ/G) / (0.1631 ν + 0.8766) is also
//! applied. What the estimate leaves out, and the safety factor must cover: contact
//! damping (a damping ratio ζ lowers the limit to (2/ω)(√(1+ζ²) − ζ)), Hertz contacts
//! stiffer than the reference overlap, contacts that form between two rebuilds.
//!
//! Included: the springs, both estimates, [`CriticalStep`]. Not included: choosing
//! dt from it ([`crate::engine::world::World::set_time_step`]), the contact-duration
//! criterion ([`crate::engine::resolution`]).

pub mod gershgorin;
pub mod lanczos;

use crate::engine::bond::{BondGraph, BondLaw, ParallelBond};
use crate::engine::contact::{PlateView, sphere_plate};
use crate::engine::kernels::ContactKernels;
use crate::engine::model::Model;
use crate::engine::state::Vec3;

/// The critical step and what limits it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CriticalStep {
    /// Critical time step (s): 2/√λ_max of the operator (Lanczos), or the Gershgorin
    /// bound where the iteration failed, or the Rayleigh bound where that is lower.
    pub critical_s: f64,
    /// The guaranteed lower bound of the critical step (block Gershgorin) (s).
    pub gershgorin_s: f64,
    /// Lanczos iterations of the operator estimate (0: not used).
    pub lanczos_iterations: u32,
    /// The particle whose Gershgorin row is the largest (or whose Rayleigh bound
    /// limits): the stiffest place in the model.
    pub particle: usize,
    /// What limits it ("operator (Lanczos) …", "Gershgorin bound …", "Rayleigh").
    pub limit: String,
}

impl CriticalStep {
    /// The same step with its particle numbered `particle` (a split world's part
    /// numbers its particles apart from the whole): the field, and every "particle N"
    /// in [`CriticalStep::limit`] that names the old number.
    pub fn renumbered(&self, particle: usize) -> CriticalStep {
        let old = format!("particle {}", self.particle);
        let mut limit = String::with_capacity(self.limit.len());
        let mut rest = self.limit.as_str();
        while let Some(at) = rest.find(&old) {
            let after = &rest[at + old.len()..];
            limit.push_str(&rest[..at]);
            if after.starts_with(|c: char| c.is_ascii_digit()) {
                // A longer number that starts with the old one.
                limit.push_str(&old);
            } else {
                limit.push_str(&format!("particle {particle}"));
            }
            rest = after;
        }
        limit.push_str(rest);
        CriticalStep {
            particle,
            limit,
            ..self.clone()
        }
    }
}

/// The linear springs of one bond or contact (the stiffness the critical step sees).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Springs {
    /// Normal stiffness (N/m).
    pub normal_n_per_m: f64,
    /// Shear stiffness (N/m), isotropic in the plane normal to the axis.
    pub shear_n_per_m: f64,
    /// Bending stiffness (N·m/rad), isotropic in that plane.
    pub bending_nm_per_rad: f64,
    /// Twisting stiffness about the axis (N·m/rad).
    pub twist_nm_per_rad: f64,
}

/// Index of "a fixed body" (a plate) as the second end of a spring.
pub(crate) const FIXED: u32 = u32::MAX;

/// One linear spring between particles `i` and `j` ([`FIXED`]: a plate), along the
/// unit `normal` from i towards j, acting at the point `lever_i` from i's centre along
/// the normal and `lever_j` from j's centre against it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct LinearSpring {
    pub i: u32,
    pub j: u32,
    pub normal: Vec3,
    pub lever_i: f64,
    pub lever_j: f64,
    pub k: Springs,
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
    /// The plates (for the normals of sphere–plate springs).
    pub plates: &'a [PlateView],
    /// Overlap at which Hertz contacts are linearised, as a fraction of the smaller
    /// radius.
    pub reference_overlap: f64,
    /// Relative residual bound at which the Lanczos iteration stops
    /// ([`lanczos::TOLERANCE`] where the step is set, [`lanczos::REBUILD_TOLERANCE`]
    /// for the checks at rebuilds).
    pub tolerance: f64,
    /// The time step in use, where only a critical step below it matters (the
    /// checks at rebuilds): if it is at or under the Gershgorin bound, which the
    /// critical step cannot be below, the Lanczos iteration is not run and the
    /// operator's part of the estimate is left out (`critical_s` infinite unless the
    /// Rayleigh or prospective-contact limit is lower). `None`: always run it.
    pub skip_operator_at_or_below_s: Option<f64>,
}

/// A list of linear springs, stored or computed each time one is asked for. The
/// estimates read each spring several times (twice per Lanczos product, once for
/// each end); a computed spring has the same bits every time.
pub(crate) trait SpringList: Sync {
    /// Number of springs.
    fn len(&self) -> usize;
    /// The `k`-th spring.
    fn spring(&self, k: usize) -> LinearSpring;
    /// Its two ends (`j` is [`FIXED`] for a plate).
    fn ends(&self, k: usize) -> (u32, u32);
    /// Whether there is none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl SpringList for [LinearSpring] {
    fn len(&self) -> usize {
        <[LinearSpring]>::len(self)
    }
    fn spring(&self, k: usize) -> LinearSpring {
        self[k]
    }
    fn ends(&self, k: usize) -> (u32, u32) {
        (self[k].i, self[k].j)
    }
}

/// Every bond and candidate contact of the inputs as a linear spring, each computed
/// when asked and never stored (80 bytes a spring less at the build's peak): bonds
/// first, then sphere pairs, then sphere–plate pairs (the order the Gershgorin sums
/// run in).
pub(crate) struct LinearSprings<'a, 'b> {
    inp: &'a StepInputs<'b>,
    bonds: usize,
    spheres: usize,
    plates: usize,
}

impl<'a, 'b> LinearSprings<'a, 'b> {
    pub(crate) fn new(inp: &'a StepInputs<'b>) -> Self {
        let with_contacts = inp.contacts.is_some();
        LinearSprings {
            inp,
            bonds: inp.bonds.pairs.len(),
            spheres: if with_contacts {
                inp.sphere_pairs.len()
            } else {
                0
            },
            plates: if with_contacts {
                inp.plate_pairs.len()
            } else {
                0
            },
        }
    }

    fn bond(&self, b: usize) -> LinearSpring {
        let (inp, model) = (self.inp, self.inp.model);
        let [i, j] = inp.bonds.pairs[b];
        let (iu, ju) = (i as usize, j as usize);
        let axis = inp.position[ju] - inp.position[iu];
        let d = axis.norm();
        let ri = model.radius[iu] + 0.5 * (d - model.radius[iu] - model.radius[ju]);
        LinearSpring {
            i,
            j,
            normal: axis / d,
            lever_i: ri,
            lever_j: d - ri,
            k: ParallelBond::springs(&inp.bonds.props()[b]),
        }
    }

    fn sphere(&self, ck: &dyn ContactKernels, c: usize) -> LinearSpring {
        let (inp, model) = (self.inp, self.inp.model);
        let [i, j] = inp.sphere_pairs[c];
        let (iu, ju) = (i as usize, j as usize);
        let (r1, r2) = (model.radius[iu], model.radius[ju]);
        let delta = inp.reference_overlap * r1.min(r2);
        let (sn, st, mu_r) =
            ck.sphere_springs(model.material[iu], model.material[ju], delta, r1, r2);
        // The rolling spring of the rolling-resistance model, k_r = 2.25 S_n (μ_r R*)²,
        // taken for bending and twist alike.
        let kr = 2.25 * sn * (mu_r * r1 * r2 / (r1 + r2)).powi(2);
        let axis = inp.position[ju] - inp.position[iu];
        LinearSpring {
            i,
            j,
            normal: axis / axis.norm(),
            lever_i: r1,
            lever_j: r2,
            k: Springs {
                normal_n_per_m: sn,
                shear_n_per_m: st,
                bending_nm_per_rad: kr,
                twist_nm_per_rad: kr,
            },
        }
    }

    /// Each plate with its own springs: the law's, or a penalty plate's k_n, k_t.
    fn plate(&self, ck: &dyn ContactKernels, c: usize) -> LinearSpring {
        let (inp, model) = (self.inp, self.inp.model);
        let [i, k] = inp.plate_pairs[c];
        let iu = i as usize;
        let r = model.radius[iu];
        let (sn, st) =
            ck.plate_springs(model.material[iu], k as usize, inp.reference_overlap * r, r);
        let normal = inp
            .plates
            .get(k as usize)
            .map_or(Vec3::z(), |p| sphere_plate(&inp.position[iu], p).0);
        LinearSpring {
            i,
            j: FIXED,
            normal,
            lever_i: r,
            lever_j: 0.0,
            k: Springs {
                normal_n_per_m: sn,
                shear_n_per_m: st,
                bending_nm_per_rad: 0.0,
                twist_nm_per_rad: 0.0,
            },
        }
    }
}

impl SpringList for LinearSprings<'_, '_> {
    fn len(&self) -> usize {
        self.bonds + self.spheres + self.plates
    }
    fn spring(&self, k: usize) -> LinearSpring {
        if k < self.bonds {
            return self.bond(k);
        }
        let ck = self
            .inp
            .contacts
            .expect("contact springs only with a contact law");
        if k < self.bonds + self.spheres {
            self.sphere(ck, k - self.bonds)
        } else {
            self.plate(ck, k - self.bonds - self.spheres)
        }
    }
    fn ends(&self, k: usize) -> (u32, u32) {
        if k < self.bonds {
            let [i, j] = self.inp.bonds.pairs[k];
            (i, j)
        } else if k < self.bonds + self.spheres {
            let [i, j] = self.inp.sphere_pairs[k - self.bonds];
            (i, j)
        } else {
            (
                self.inp.plate_pairs[k - self.bonds - self.spheres][0],
                FIXED,
            )
        }
    }
}

/// The critical time step (s) with the particle and the kind of bound that limit it.
pub fn critical_time_step(inp: &StepInputs) -> CriticalStep {
    let model = inp.model;
    let springs = LinearSprings::new(inp);
    let bound = gershgorin::bound(model, &springs);
    let proven = inp
        .skip_operator_at_or_below_s
        .is_some_and(|dt| dt <= bound.critical_s);
    let mut best = if proven {
        // The step in use is under a lower bound of the critical step: the operator
        // cannot show it unstable.
        CriticalStep {
            critical_s: f64::INFINITY,
            gershgorin_s: bound.critical_s,
            lanczos_iterations: 0,
            particle: bound.particle,
            limit: format!(
                "not estimated: the step in use is under the Gershgorin bound {:e} s",
                bound.critical_s
            ),
        }
    } else {
        operator_step(model, &springs, bound, inp.tolerance)
    };
    if let Some(ck) = inp.contacts
        && let Some((dt, k, what)) = prospective_contact(inp, ck)
        && dt < best.critical_s
    {
        best.critical_s = dt;
        best.particle = k;
        best.limit = format!("a contact it may form ({what}), particle {k}");
    }
    if inp.contacts.is_some_and(|c| c.rayleigh()) {
        for k in 0..model.len() {
            let mat = &model.materials[model.material[k] as usize];
            let g = mat.shear_modulus_pa();
            let dt = std::f64::consts::PI * model.radius[k] * (mat.density_kg_m3 / g).sqrt()
                / (0.1631 * mat.poisson_ratio + 0.8766);
            if dt < best.critical_s {
                best.critical_s = dt;
                best.particle = k;
                best.limit = "Rayleigh (Hertz contacts)".into();
            }
        }
    }
    best
}

/// The operator's estimate (Lanczos), never below the Gershgorin `bound`, which
/// replaces it where the iteration fails.
fn operator_step(
    model: &Model,
    springs: &LinearSprings,
    bound: gershgorin::Bound,
    tolerance: f64,
) -> CriticalStep {
    match lanczos::largest_eigenvalue_to(model, springs, tolerance, lanczos::MAX_ITERATIONS) {
        Some(e) if e.lambda_max > 0.0 && e.lambda_max.is_finite() => {
            let dt = 2.0 / e.lambda_max.sqrt();
            if dt >= bound.critical_s {
                CriticalStep {
                    critical_s: dt,
                    gershgorin_s: bound.critical_s,
                    lanczos_iterations: e.iterations,
                    particle: bound.particle,
                    limit: format!(
                        "operator (Lanczos, {} iterations{}; Gershgorin bound {:e} s, stiffest row: particle {}, {})",
                        e.iterations,
                        if e.converged { "" } else { ", not converged" },
                        bound.critical_s,
                        bound.particle,
                        bound.row
                    ),
                }
            } else {
                // Never below the rigorous bound: round-off in a nearly exact estimate.
                bound.into_step(e.iterations)
            }
        }
        _ => bound.into_step(0),
    }
}

/// The critical step of the stiffest single contact a particle may form but has not
/// yet (it is not a candidate): with a sphere like itself, or with each plate, at the
/// reference overlap. Without it a world whose particles start apart (a drop onto a
/// plate) would take its step from the Rayleigh bound alone, which does not cover the
/// tangential–rotational mode of a Hertz contact, nor a concrete sphere on a steel
/// plate. For each material it is the smallest free particle that limits
/// ([`Model::smallest_free_per_material`]: Hertz S ∝ R at a given overlap fraction,
/// linear S constant, while m ∝ R³, so λ = S/m falls with R). Each case is one
/// spring between one or two particles, whose λ_max the Lanczos iteration finds
/// exactly (12 degrees of freedom). Returns the step, the particle and what it is.
fn prospective_contact(inp: &StepInputs, ck: &dyn ContactKernels) -> Option<(f64, usize, String)> {
    let model = inp.model;
    let mut best: Option<(f64, usize, String)> = None;
    for k in model.smallest_free_per_material() {
        let r = model.radius[k];
        let mat = model.material[k];
        // The particle and a copy of it, one radius either side of the contact.
        let pair = Model {
            radius: vec![r; 2],
            mass: vec![model.mass[k]; 2],
            inv_mass: vec![model.inv_mass[k]; 2],
            inertia: vec![model.inertia[k]; 2],
            inv_inertia: vec![model.inv_inertia[k]; 2],
            material: vec![mat; 2],
            materials: model.materials.clone(),
        };
        let delta = inp.reference_overlap * r;
        let (sn, st, mu_r) = ck.sphere_springs(mat, mat, delta, r, r);
        let kr = 2.25 * sn * (mu_r * r * 0.5).powi(2);
        let mut cases = vec![(
            Springs {
                normal_n_per_m: sn,
                shear_n_per_m: st,
                bending_nm_per_rad: kr,
                twist_nm_per_rad: kr,
            },
            false,
            "with a sphere like itself".to_string(),
        )];
        for p in 0..inp.plates.len() {
            let (sn, st) = ck.plate_springs(mat, p, delta, r);
            cases.push((
                Springs {
                    normal_n_per_m: sn,
                    shear_n_per_m: st,
                    bending_nm_per_rad: 0.0,
                    twist_nm_per_rad: 0.0,
                },
                true,
                format!("with plate {p}"),
            ));
        }
        for (k_springs, on_plate, what) in cases {
            let spring = LinearSpring {
                i: 0,
                j: if on_plate { FIXED } else { 1 },
                normal: Vec3::x(),
                lever_i: r,
                lever_j: if on_plate { 0.0 } else { r },
                k: k_springs,
            };
            let Some(e) = lanczos::largest_eigenvalue_to(&pair, &[spring][..], 1e-9, 24) else {
                continue;
            };
            if e.lambda_max > 0.0 && e.lambda_max.is_finite() {
                let dt = 2.0 / e.lambda_max.sqrt();
                if best.as_ref().is_none_or(|b| dt < b.0) {
                    best = Some((dt, k, what));
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::CriticalStep;

    /// Every "particle 12" of the text becomes the new number; "particle 123" stays.
    #[test]
    fn renumbering_changes_the_particle_and_its_mentions_only() {
        let c = CriticalStep {
            critical_s: 1e-7,
            gershgorin_s: 5e-8,
            lanczos_iterations: 9,
            particle: 12,
            limit: "operator (Lanczos, 9 iterations; stiffest row: particle 12, bonds); near particle 123; particle 12".into(),
        };
        let r = c.renumbered(4071);
        assert_eq!(r.particle, 4071);
        assert_eq!(
            r.limit,
            "operator (Lanczos, 9 iterations; stiffest row: particle 4071, bonds); near particle 123; particle 4071"
        );
        assert_eq!(
            (r.critical_s, r.gershgorin_s, r.lanczos_iterations),
            (1e-7, 5e-8, 9)
        );
    }
}
