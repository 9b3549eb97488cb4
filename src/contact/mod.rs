//! Non-bonded contacts: sphere–sphere and sphere–plate (model.md §2).
//!
//! A contact model is a set of slots, each with an "off" choice decided once per run:
//! the normal/tangential spring law ([`HertzMindlin`] or [`LinearSpringDashpot`]),
//! friction (Coulomb-limited tangential spring), rolling resistance and twisting
//! resistance (elastic–plastic spring–dashpots, [`rolling`]). The kernel is generic over
//! the law type and const-generic over the on/off slots, so an effect a scene does not
//! ask for is not in the compiled loop at all.
//!
//! Conventions: in a pair (i, j) the normal n points from i to j; the relative velocity
//! at the contact point is that of j relative to i; the stored force is the force on j
//! (the force on i is its negative). For a sphere–plate pair the plate plays j.
//!
//! Included: the per-pair kernels, per-pair history (tangential, rolling and twisting
//! springs) carried across pair-list rebuilds. Not included: finding the pairs
//! ([`crate::broadphase`]), bonds ([`crate::bond`]).

pub mod hertz_mindlin;
pub mod linear;
pub mod rolling;

pub use hertz_mindlin::HertzMindlin;
pub use linear::LinearSpringDashpot;

use crate::csr::Csr;
use crate::model::{Material, effective_shear_modulus, effective_young_modulus};
use crate::state::Vec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The contact law between particles, as a scene chooses it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ContactLaw {
    /// Hertz–Mindlin with restitution-based damping (the default).
    HertzMindlin(HertzMindlin),
    /// Linear spring–dashpot with LS-DYNA's NormK/ShearK/NDAMP/TDAMP parameters.
    Linear(LinearSpringDashpot),
    /// No contact forces between particles.
    None,
}

impl Default for ContactLaw {
    fn default() -> Self {
        ContactLaw::HertzMindlin(HertzMindlin::default())
    }
}

impl ContactLaw {
    /// Sliding friction coefficient μ_s of the law (0 for `None`).
    pub fn friction(&self) -> f64 {
        match self {
            ContactLaw::HertzMindlin(h) => h.friction,
            ContactLaw::Linear(l) => l.friction,
            ContactLaw::None => 0.0,
        }
    }
    /// Rolling friction coefficient μ_r of the law.
    pub fn rolling_friction(&self) -> f64 {
        match self {
            ContactLaw::HertzMindlin(h) => h.rolling_friction,
            ContactLaw::Linear(l) => l.rolling_friction,
            ContactLaw::None => 0.0,
        }
    }
    /// Twisting friction coefficient μ_tw of the law.
    pub fn twisting_friction(&self) -> f64 {
        match self {
            ContactLaw::HertzMindlin(h) => h.twisting_friction,
            ContactLaw::Linear(l) => l.twisting_friction,
            ContactLaw::None => 0.0,
        }
    }

    /// Checks the parameters; `path` names the field in errors.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        match self {
            ContactLaw::HertzMindlin(h) => h.validate(&format!("{path}.HertzMindlin"), errors),
            ContactLaw::Linear(l) => l.validate(&format!("{path}.Linear"), errors),
            ContactLaw::None => {}
        }
    }
}

/// How particles touch a plate (thesis §5.3: friction FS = 0.3, viscous damping
/// VDC = 20 % of critical).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlateContact {
    /// Sliding friction coefficient between particle and plate.
    pub friction: f64,
    /// Viscous damping as a fraction ζ of critical, c = 2 ζ √(m S) for the normal and
    /// tangential springs.
    pub damping_ratio: f64,
    /// The plate's contact stiffness.
    pub stiffness: PlateStiffness,
}

impl Default for PlateContact {
    fn default() -> Self {
        PlateContact {
            friction: 0.3,
            damping_ratio: 0.2,
            stiffness: PlateStiffness::Law,
        }
    }
}

/// The normal and tangential springs of particle–plate contacts.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum PlateStiffness {
    /// The particle law with the plate's material (Hertz with R₂ → ∞, or the linear
    /// law with K₂R₂ → ∞).
    Law,
    /// A linear penalty spring, as LS-DYNA's node-to-surface contact with a rigid
    /// plate: F_n = k_n δ, tangential k_t, in N/m.
    Linear {
        /// Normal stiffness k_n (N/m).
        normal_n_per_m: f64,
        /// Tangential stiffness k_t (N/m).
        tangential_n_per_m: f64,
    },
}

/// The linear penalty law of [`PlateStiffness::Linear`], as a [`SpringLaw`]: the
/// stiffnesses are stored in the pair properties (`penalty`).
pub struct PlatePenalty;

impl SpringLaw for PlatePenalty {
    #[inline(always)]
    fn springs(p: &PairProps, delta: f64, _r_star: f64, _r1: f64, _r2: f64) -> (f64, f64, f64) {
        (p.penalty[0] * delta, p.penalty[0], p.penalty[1])
    }
}

/// Effective properties of a pair of materials, computed once per run.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct PairProps {
    /// E* (Pa).
    pub e_star: f64,
    /// G* (Pa).
    pub g_star: f64,
    /// Bulk moduli K₁, K₂ (Pa), for the linear law.
    pub bulk: [f64; 2],
    /// Linear law: NormK and ShearK.
    pub norm_k: f64,
    /// Linear law: k_t / k_n.
    pub shear_k: f64,
    /// Normal dashpot c_n = cn_factor · √(S_n m*).
    pub cn_factor: f64,
    /// Tangential dashpot c_t = ct_factor · √(S_t m*).
    pub ct_factor: f64,
    /// Sliding friction μ_s.
    pub friction: f64,
    /// Rolling friction μ_r.
    pub rolling_friction: f64,
    /// Twisting friction μ_tw.
    pub twisting_friction: f64,
    /// Penalty springs k_n, k_t (N/m) of [`PlateStiffness::Linear`].
    pub penalty: [f64; 2],
}

impl PairProps {
    /// Properties for a pair of materials under a law; `plate` overrides friction and
    /// damping with the plate contact's values.
    pub fn new(law: &ContactLaw, a: &Material, b: &Material, plate: Option<&PlateContact>) -> Self {
        let mut p = PairProps {
            e_star: effective_young_modulus(a, b),
            g_star: effective_shear_modulus(a, b),
            bulk: [a.bulk_modulus_pa(), b.bulk_modulus_pa()],
            ..Default::default()
        };
        match law {
            ContactLaw::HertzMindlin(h) => {
                let f = hertz_mindlin::damping_factor(h.restitution);
                p.cn_factor = f;
                p.ct_factor = f;
                p.friction = h.friction;
                p.rolling_friction = h.rolling_friction;
                p.twisting_friction = h.twisting_friction;
            }
            ContactLaw::Linear(l) => {
                p.norm_k = l.norm_k;
                p.shear_k = l.shear_k;
                p.cn_factor = 2.0 * l.normal_damping;
                p.ct_factor = 2.0 * l.tangential_damping;
                p.friction = l.friction;
                p.rolling_friction = l.rolling_friction;
                p.twisting_friction = l.twisting_friction;
            }
            ContactLaw::None => {}
        }
        if let Some(pc) = plate {
            if let PlateStiffness::Linear {
                normal_n_per_m,
                tangential_n_per_m,
            } = pc.stiffness
            {
                p.penalty = [normal_n_per_m, tangential_n_per_m];
            }
            p.friction = pc.friction;
            p.cn_factor = 2.0 * pc.damping_ratio;
            p.ct_factor = 2.0 * pc.damping_ratio;
        }
        p
    }
}

/// The spring part of a contact law: from overlap to elastic normal force and the
/// normal and tangential stiffnesses. Implemented by zero-sized law types.
pub trait SpringLaw: Sync + Send + 'static {
    /// Returns `(elastic normal force F_ns (N), S_n (N/m), S_t (N/m))` for overlap
    /// `delta` (m), effective radius `r_star` (m) and particle radii `r1`, `r2`
    /// (`r2 = ∞` for a plate).
    fn springs(p: &PairProps, delta: f64, r_star: f64, r1: f64, r2: f64) -> (f64, f64, f64);
}

/// History of one contact, carried across steps and pair-list rebuilds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ContactHistory {
    /// Tangential spring force on j (N), kept in the current tangent plane.
    pub tangential: Vec3,
    /// Rolling-resistance spring moment on i (N·m).
    pub rolling: Vec3,
    /// Twisting-resistance spring moment on i about n (N·m).
    pub twisting: f64,
}

/// One pair's result for the gather: force on j, torques on i and j.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PairForce {
    /// Force on j (N); i receives the opposite.
    pub force_j: Vec3,
    /// Torque on i (N·m).
    pub torque_i: Vec3,
    /// Torque on j (N·m) (unused for plates).
    pub torque_j: Vec3,
}

/// Which optional slots of the contact model are on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContactSlots {
    /// Coulomb-limited tangential spring.
    pub friction: bool,
    /// Rolling resistance.
    pub rolling: bool,
    /// Twisting resistance.
    pub twisting: bool,
}

/// Per-particle inputs a contact pass reads.
#[derive(Clone, Copy)]
pub struct ParticleView<'a> {
    /// Radius (m).
    pub radius: &'a [f64],
    /// Mass (kg).
    pub mass: &'a [f64],
    /// Rotational inertia (kg·m²).
    pub inertia: &'a [f64],
    /// Material index.
    pub material: &'a [u16],
    /// Position (m).
    pub position: &'a [Vec3],
    /// Velocity (m/s).
    pub velocity: &'a [Vec3],
    /// Angular velocity (rad/s).
    pub angular_velocity: &'a [Vec3],
}

/// Sphere–sphere contacts: the candidate pairs, their history and results.
#[derive(Clone, Debug, Default)]
pub struct ContactStore {
    /// Candidate pairs (i < j), sorted.
    pub pairs: Vec<[u32; 2]>,
    /// History per pair.
    pub history: Vec<ContactHistory>,
    /// Result per pair, written by the pass.
    pub out: Vec<PairForce>,
    /// Gather lists.
    pub csr: Csr,
}

impl ContactStore {
    /// Replaces the candidate pairs (sorted, unique), keeping the history of pairs
    /// present before and after.
    pub fn sync(&mut self, n_particles: usize, new_pairs: Vec<[u32; 2]>) {
        let history = carry_history(&self.pairs, &self.history, &new_pairs);
        self.out = vec![PairForce::default(); new_pairs.len()];
        self.csr = Csr::build(n_particles, new_pairs.iter().map(|p| (p[0], Some(p[1]))));
        self.pairs = new_pairs;
        self.history = history;
    }
}

/// Sphere–plate contacts: candidate (particle, plate) pairs, history and results.
#[derive(Clone, Debug, Default)]
pub struct PlateContactStore {
    /// Candidate pairs `[particle, plate]`, sorted.
    pub pairs: Vec<[u32; 2]>,
    /// History per pair.
    pub history: Vec<ContactHistory>,
    /// Result per pair: `force_j` is the force on the plate, `torque_i` the torque on
    /// the particle.
    pub out: Vec<PairForce>,
    /// Gather lists (particle side only).
    pub csr: Csr,
}

impl PlateContactStore {
    /// Replaces the candidate pairs, keeping history as [`ContactStore::sync`].
    pub fn sync(&mut self, n_particles: usize, new_pairs: Vec<[u32; 2]>) {
        let history = carry_history(&self.pairs, &self.history, &new_pairs);
        self.out = vec![PairForce::default(); new_pairs.len()];
        self.csr = Csr::build(n_particles, new_pairs.iter().map(|p| (p[0], None)));
        self.pairs = new_pairs;
        self.history = history;
    }
}

/// Merges two sorted pair lists: history of surviving pairs is kept, new pairs start
/// from zero.
fn carry_history(
    old: &[[u32; 2]],
    old_hist: &[ContactHistory],
    new: &[[u32; 2]],
) -> Vec<ContactHistory> {
    let mut out = vec![ContactHistory::default(); new.len()];
    let mut k = 0;
    for (slot, p) in out.iter_mut().zip(new) {
        while k < old.len() && old[k] < *p {
            k += 1;
        }
        if k < old.len() && old[k] == *p {
            *slot = old_hist[k];
        }
    }
    out
}

/// Relative kinematics of a touching pair.
pub(crate) struct Touch {
    pub(crate) n: Vec3,
    pub(crate) delta: f64,
    /// Lever arms from the centres to the contact point.
    pub(crate) ri: f64,
    pub(crate) rj: f64,
    /// Velocity of j relative to i at the contact point.
    pub(crate) vc: Vec3,
}

/// The law applied to one touching pair; returns the force on j and the moment on i
/// from rolling/twisting resistance (the moment on j is its negative).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub(crate) fn pair_law<
    L: SpringLaw,
    const FRICTION: bool,
    const ROLLING: bool,
    const TWISTING: bool,
>(
    p: &PairProps,
    t: &Touch,
    r_star: f64,
    r1: f64,
    r2: f64,
    m_star: f64,
    rot_inertia: f64,
    rel_spin: Vec3,
    mean_spin_n: f64,
    h: &mut ContactHistory,
    dt: f64,
) -> (Vec3, Vec3) {
    let (fn_el, sn, st) = L::springs(p, t.delta, r_star, r1, r2);
    let vn = t.vc.dot(&t.n);
    let f_n = (fn_el - p.cn_factor * (sn * m_star).sqrt() * vn).max(0.0);
    let mut force = t.n * f_n;
    if FRICTION {
        let vt = t.vc - t.n * vn;
        let mut s = rotate_into_plane(h.tangential, &t.n, mean_spin_n * dt);
        s -= vt * (st * dt);
        let mut f = s - vt * (p.ct_factor * (st * m_star).sqrt());
        let limit = p.friction * f_n;
        let norm = f.norm();
        if norm > limit {
            f *= if norm > 0.0 { limit / norm } else { 0.0 };
            s = f;
        }
        h.tangential = s;
        force += f;
    }
    let mut moment_i = Vec3::zeros();
    if ROLLING {
        moment_i += rolling::rolling_moment(
            p.rolling_friction,
            sn,
            r_star,
            f_n,
            rot_inertia,
            rel_spin,
            &t.n,
            mean_spin_n * dt,
            &mut h.rolling,
            dt,
        );
    }
    if TWISTING {
        moment_i += t.n
            * rolling::twisting_moment(
                p.twisting_friction,
                st,
                (r_star * t.delta).sqrt(),
                f_n,
                rot_inertia,
                rel_spin.dot(&t.n),
                &mut h.twisting,
                dt,
            );
    }
    (force, moment_i)
}

/// Projects a stored tangential vector onto the plane normal to `n`, keeping its
/// length, then turns it by `spin_angle` about `n` (the pair's mean spin × dt), so it
/// follows the contact plane (model.md §2a).
#[inline(always)]
pub fn rotate_into_plane(v: Vec3, n: &Vec3, spin_angle: f64) -> Vec3 {
    let len2 = v.norm_squared();
    if len2 == 0.0 {
        return v;
    }
    let mut p = v - n * v.dot(n);
    p += n.cross(&p) * spin_angle;
    let plen2 = p.norm_squared();
    if plen2 > 0.0 {
        // √(len²/plen²) by one Newton step from 1: the projection shortens the vector
        // by O(θ²) per step, so the error is O(θ⁴), far below round-off for the
        // rotations of one time step; large turns fall back to the exact root.
        let q = len2 / plen2;
        let scale = if (q - 1.0).abs() < 1e-4 {
            0.5 * (1.0 + q)
        } else {
            q.sqrt()
        };
        p *= scale;
    }
    p
}

/// The sphere–sphere pass: computes every candidate pair's result into `out`.
/// Returns the number of pairs processed.
pub fn sphere_pass<
    L: SpringLaw,
    const FRICTION: bool,
    const ROLLING: bool,
    const TWISTING: bool,
>(
    pv: &ParticleView,
    pairs: &[[u32; 2]],
    history: &mut [ContactHistory],
    out: &mut [PairForce],
    props: &[PairProps],
    n_materials: usize,
    dt: f64,
) -> u64 {
    out.par_iter_mut()
        .zip(history.par_iter_mut())
        .zip(pairs.par_iter())
        .with_min_len(512)
        .for_each(|((o, h), pair)| {
            let (i, j) = (pair[0] as usize, pair[1] as usize);
            let d = pv.position[j] - pv.position[i];
            let (ri0, rj0) = (pv.radius[i], pv.radius[j]);
            let sum = ri0 + rj0;
            let dist2 = d.norm_squared();
            if dist2 >= sum * sum {
                *h = ContactHistory::default();
                *o = PairForce::default();
                return;
            }
            let dist = dist2.sqrt();
            let n = d / dist;
            let delta = sum - dist;
            let ri = ri0 - 0.5 * delta;
            let rj = rj0 - 0.5 * delta;
            let (wi, wj) = (pv.angular_velocity[i], pv.angular_velocity[j]);
            let vc = pv.velocity[j] - pv.velocity[i] - (wi * ri + wj * rj).cross(&n);
            let t = Touch {
                n,
                delta,
                ri,
                rj,
                vc,
            };
            let (mi, mj) = (pv.mass[i], pv.mass[j]);
            let m_star = mi * mj / (mi + mj);
            let r_star = ri0 * rj0 / sum;
            let p = &props[pv.material[i] as usize * n_materials + pv.material[j] as usize];
            let rot_inertia = if ROLLING || TWISTING {
                let a = pv.inertia[i] + mi * ri * ri;
                let b = pv.inertia[j] + mj * rj * rj;
                a * b / (a + b)
            } else {
                0.0
            };
            let (f, m_i) = pair_law::<L, FRICTION, ROLLING, TWISTING>(
                p,
                &t,
                r_star,
                ri0,
                rj0,
                m_star,
                rot_inertia,
                wi - wj,
                0.5 * (wi + wj).dot(&n),
                h,
                dt,
            );
            let nxf = n.cross(&f);
            *o = PairForce {
                force_j: f,
                torque_i: -nxf * t.ri + m_i,
                torque_j: -nxf * t.rj - m_i,
            };
        });
    pairs.len() as u64
}

/// An axis-aligned rigid plate as the contact pass sees it.
#[derive(Clone, Copy, Debug)]
pub struct PlateView {
    /// Centre (m).
    pub center: Vec3,
    /// Half extents (m).
    pub half_extents: Vec3,
    /// Velocity (m/s).
    pub velocity: Vec3,
    /// Material index.
    pub material: u16,
}

/// Gap geometry between a sphere centre and a box: the closest point of the box, the
/// unit normal from the centre towards the box, and the distance from the centre to
/// the box surface (negative inside).
#[inline(always)]
pub fn sphere_box(x: &Vec3, plate: &PlateView) -> (Vec3, f64) {
    let rel = x - plate.center;
    let h = plate.half_extents;
    let q = Vec3::new(
        rel.x.clamp(-h.x, h.x),
        rel.y.clamp(-h.y, h.y),
        rel.z.clamp(-h.z, h.z),
    );
    let d = q - rel;
    let dist2 = d.norm_squared();
    if dist2 > 0.0 {
        let dist = dist2.sqrt();
        return (d / dist, dist);
    }
    // Centre inside the box: leave through the nearest face.
    let depth = h - rel.abs();
    let axis = if depth.x <= depth.y && depth.x <= depth.z {
        0
    } else if depth.y <= depth.z {
        1
    } else {
        2
    };
    let mut n = Vec3::zeros();
    n[axis] = -rel[axis].signum();
    (n, -depth[axis])
}

/// The sphere–plate pass. `props` is indexed `material × n_plates + plate`.
#[allow(clippy::too_many_arguments)]
pub fn plate_pass<L: SpringLaw, const FRICTION: bool, const ROLLING: bool, const TWISTING: bool>(
    pv: &ParticleView,
    plates: &[PlateView],
    pairs: &[[u32; 2]],
    history: &mut [ContactHistory],
    out: &mut [PairForce],
    props: &[PairProps],
    dt: f64,
) -> u64 {
    let n_plates = plates.len();
    out.par_iter_mut()
        .zip(history.par_iter_mut())
        .zip(pairs.par_iter())
        .with_min_len(256)
        .for_each(|((o, h), pair)| {
            let (i, k) = (pair[0] as usize, pair[1] as usize);
            let plate = &plates[k];
            let r = pv.radius[i];
            let (n, dist) = sphere_box(&pv.position[i], plate);
            if dist >= r {
                *h = ContactHistory::default();
                *o = PairForce::default();
                return;
            }
            let delta = r - dist;
            let ri = dist.max(0.0);
            let wi = pv.angular_velocity[i];
            let vc = plate.velocity - pv.velocity[i] - (wi * ri).cross(&n);
            let t = Touch {
                n,
                delta,
                ri,
                rj: 0.0,
                vc,
            };
            let m = pv.mass[i];
            let p = &props[pv.material[i] as usize * n_plates + k];
            let rot_inertia = pv.inertia[i] + m * ri * ri;
            let (f, m_i) = pair_law::<L, FRICTION, ROLLING, TWISTING>(
                p,
                &t,
                r,
                r,
                f64::INFINITY,
                m,
                rot_inertia,
                wi,
                0.0,
                h,
                dt,
            );
            *o = PairForce {
                force_j: f,
                torque_i: -n.cross(&f) * ri + m_i,
                torque_j: Vec3::zeros(),
            };
        });
    pairs.len() as u64
}
