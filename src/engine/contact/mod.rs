//! Non-bonded contacts: sphere–sphere and sphere–plate (model.md §2).
//!
//! A contact law is one file: a type implementing [`SpringLaw`] (the per-pair
//! arithmetic: elastic normal force and stiffnesses, how the dashpot and adhesion make
//! the normal force, the strain energy) and [`ContactLaw`] (what a scene gives: its
//! parameters, their validation, the effective properties of a pair of materials),
//! plus one line in the registry [`contact_laws!`] below, which makes it a variant of
//! [`ContactModel`] (the scene's `contact:` field) and gives it every kernel: sphere and
//! plate passes, the critical step, energies, host coupling ([`crate::engine::kernels`]).
//!
//! The remaining slots of a contact are decided once per run: friction
//! (Coulomb-limited tangential spring), rolling and twisting resistance
//! (elastic–plastic spring–dashpots, [`rolling`]). The passes are generic over the law
//! and const-generic over the slots, so an effect a scene does not ask for is not in
//! the compiled loop at all.
//!
//! Conventions: in a pair (i, j) the normal n points from i to j; the relative velocity
//! at the contact point is that of j relative to i; the stored force is the force on j
//! (the force on i is its negative). For a sphere–plate pair the plate plays j.
//!
//! Included: the law traits and registry, the per-pair kernels, per-pair history
//! (tangential, rolling and twisting springs) carried across pair-list rebuilds. Not
//! included: finding the pairs ([`crate::engine::pairs`]), bonds
//! ([`crate::engine::bond`]), choosing kernels ([`crate::engine::kernels`]).

pub mod impact;
pub mod lanes;
pub mod penalty;
pub mod rolling;
pub mod touching;

pub use penalty::{PenaltyPair, PlatePenalty};
pub use touching::{PairSlots, TouchingContacts};

use crate::engine::csr::Csr;
use crate::engine::model::Material;
use crate::engine::simd::{LANES, Lane};
use crate::engine::state::Vec3;
use rayon::prelude::*;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::fmt::Debug;

/// The registry of contact laws: `Variant => module::Type` declares the law's module
/// (`src/engine/contact/module.rs`) and makes `Type` the `ContactModel::Variant` a
/// scene names. Adding a law is its file plus one line here.
macro_rules! contact_laws {
    ($($(#[$doc:meta])* $variant:ident => $module:ident :: $law:ident),* $(,)?) => {
        $(pub mod $module; pub use $module::$law;)*

        /// The contact law between particles, as a scene chooses it (one variant per
        /// registered [`ContactLaw`], or none).
        #[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
        pub enum ContactModel {
            $($(#[$doc])* $variant($law),)*
            /// No contact forces between particles (nor with plates).
            None,
        }

        impl ContactModel {
            /// Calls `v` with the law's type and parameters (`None` for no law).
            pub fn visit<V: LawVisitor>(&self, v: V) -> Option<V::Out> {
                match self {
                    $(ContactModel::$variant(l) => Some(v.visit(l)),)*
                    ContactModel::None => None,
                }
            }

            /// The name of the law (its variant), or `"None"`.
            pub fn name(&self) -> &'static str {
                match self {
                    $(ContactModel::$variant(_) => stringify!($variant),)*
                    ContactModel::None => "None",
                }
            }
        }
    };
}

contact_laws! {
    /// Hertz–Mindlin with restitution-based damping (the default).
    HertzMindlin => hertz_mindlin::HertzMindlin,
    /// Linear spring–dashpot with LS-DYNA's NormK/ShearK/NDAMP/TDAMP parameters.
    Linear => linear::LinearSpringDashpot,
    /// Hertz–Mindlin with DMT adhesion (pull-off force 2π w R*).
    Dmt => dmt::Dmt,
}

/// Something done with a law's concrete type: see [`ContactModel::visit`].
pub trait LawVisitor {
    /// What it returns.
    type Out;
    /// Does it for law `L` with parameters `law`.
    fn visit<L: ContactLaw>(self, law: &L) -> Self::Out;
}

impl Default for ContactModel {
    fn default() -> Self {
        ContactModel::HertzMindlin(HertzMindlin::default())
    }
}

struct Validate<'a>(&'a str, &'a mut Vec<crate::Problem>);
impl LawVisitor for Validate<'_> {
    type Out = ();
    fn visit<L: ContactLaw>(self, law: &L) {
        law.validate(&format!("{}.{}", self.0, L::NAME), self.1)
    }
}

struct Slots;
impl LawVisitor for Slots {
    type Out = [f64; 3];
    fn visit<L: ContactLaw>(self, law: &L) -> [f64; 3] {
        let c = law.coefficients();
        [c.friction, c.rolling_friction, c.twisting_friction]
    }
}

impl ContactModel {
    /// Sliding friction coefficient μ_s of the law (0 for `None`).
    pub fn friction(&self) -> f64 {
        self.visit(Slots).map_or(0.0, |c| c[0])
    }
    /// Rolling friction coefficient μ_r of the law.
    pub fn rolling_friction(&self) -> f64 {
        self.visit(Slots).map_or(0.0, |c| c[1])
    }
    /// Twisting friction coefficient μ_tw of the law.
    pub fn twisting_friction(&self) -> f64 {
        self.visit(Slots).map_or(0.0, |c| c[2])
    }

    /// Checks the parameters; `path` names the field in errors.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        self.visit(Validate(path, errors));
    }
}

/// Dashpot factors and friction coefficients of a pair: the part every law's pair
/// properties share, read by the common kernel (dashpots, Coulomb limit, rolling and
/// twisting resistance).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PairCommon {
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
}

impl PairCommon {
    /// The same with a plate's friction and damping: μ_s from the plate; both
    /// dashpot factors `restitution_factor(e)` when the plate gives a restitution e
    /// (the law's exact dashpot for it), else 2ζ (ζ the plate's damping ratio).
    pub fn with_plate(self, plate: &PlateContact, restitution_factor: fn(f64) -> f64) -> Self {
        let f = match plate.restitution {
            Some(e) => restitution_factor(e),
            None => 2.0 * plate.damping_ratio,
        };
        PairCommon {
            friction: plate.friction,
            cn_factor: f,
            ct_factor: f,
            ..self
        }
    }
}

/// The spring part of a contact law: the per-pair arithmetic the passes inline.
pub trait SpringLaw: Send + Sync + 'static {
    /// Effective properties of one pair of materials (or a particle material and a
    /// plate), computed once per run.
    type Pair: Copy + Debug + Default + Send + Sync + 'static;

    /// Dashpots and friction of a pair.
    fn common(p: &Self::Pair) -> &PairCommon;

    /// The same, to change (a plate's friction and damping).
    fn common_mut(p: &mut Self::Pair) -> &mut PairCommon;

    /// Returns `(elastic normal force F_ns (N), S_n (N/m), S_t (N/m))` for overlap
    /// `delta` (m), effective radius `r_star` (m) and particle radii `r1`, `r2`
    /// (`r2 = ∞` for a plate).
    fn springs(p: &Self::Pair, delta: f64, r_star: f64, r1: f64, r2: f64) -> (f64, f64, f64);

    /// [`Self::springs`] of [`LANES`] pairs at once, for the vector pass ([`lanes`]).
    /// Default: the scalar form lane by lane. A law overrides it with [`Lane`]
    /// arithmetic in the scalar form's order, which gives the same bits (`lanes`'s
    /// tests check it for every registered law).
    #[inline(always)]
    fn springs_lanes<F: Lane>(
        p: [&Self::Pair; LANES],
        delta: F,
        r_star: F,
        r1: F,
        r2: F,
    ) -> (F, F, F) {
        let (d, rs, a, b) = (
            delta.to_array(),
            r_star.to_array(),
            r1.to_array(),
            r2.to_array(),
        );
        let mut out = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let (f, sn, st) = Self::springs(p[l], d[l], rs[l], a[l], b[l]);
            (out[0][l], out[1][l], out[2][l]) = (f, sn, st);
        }
        (F::load(&out[0]), F::load(&out[1]), F::load(&out[2]))
    }

    /// The normal force on j (N, repulsion positive) from the elastic force and the
    /// dashpot force `dashpot` = c_n v_n. Default: their difference clamped at zero (no
    /// attraction at the end of an impact).
    #[inline(always)]
    fn normal_force(_p: &Self::Pair, elastic: f64, dashpot: f64, _r_star: f64) -> f64 {
        (elastic - dashpot).max(0.0)
    }

    /// The normal load that limits friction, rolling and twisting (N), from the normal
    /// force. Default: the normal force itself.
    #[inline(always)]
    fn friction_load(_p: &Self::Pair, normal_force: f64, _r_star: f64) -> f64 {
        normal_force
    }

    /// Elastic energy stored in the normal spring at overlap `delta` (J): the integral
    /// of the elastic normal force from 0 to δ.
    fn strain_energy(p: &Self::Pair, delta: f64, r_star: f64, r1: f64, r2: f64) -> f64;

    /// The dashpot factor (c = factor · √(S_n m*)) that gives a normal impact the
    /// restitution `e` exactly with this law's spring and the force clamped at zero.
    fn restitution_factor(e: f64) -> f64;
}

/// The three friction coefficients of a law.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrictionCoefficients {
    /// μ_s.
    pub friction: f64,
    /// μ_r.
    pub rolling_friction: f64,
    /// μ_tw.
    pub twisting_friction: f64,
}

/// A contact law as a scene gives it: parameters, their checks, and the pair
/// properties they make.
pub trait ContactLaw:
    SpringLaw + Copy + Debug + PartialEq + Serialize + DeserializeOwned + Send + Sync
{
    /// The name errors use (the [`ContactModel`] variant).
    const NAME: &'static str;
    /// Whether the critical step also takes the Rayleigh bound of Hertzian contacts,
    /// π R √(ρ/G) / (0.1631 ν + 0.8766).
    const RAYLEIGH: bool = false;

    /// Checks the parameters; `path` names the field in errors.
    fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>);

    /// Friction coefficients.
    fn coefficients(&self) -> FrictionCoefficients;

    /// Properties of a pair of particle materials.
    fn pair(&self, a: &Material, b: &Material) -> Self::Pair;

    /// Properties of a particle of material `a` against a plate of material `b` whose
    /// contact gives friction and damping ([`PairCommon::with_plate`]). Default: the
    /// pair of the two materials with the plate's friction and damping.
    fn plate_pair(&self, a: &Material, b: &Material, plate: &PlateContact) -> Self::Pair {
        let mut p = self.pair(a, b);
        let c = Self::common_mut(&mut p);
        *c = c.with_plate(plate, Self::restitution_factor);
        p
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
    /// tangential springs; not used when `restitution` is given.
    pub damping_ratio: f64,
    /// Coefficient of restitution e of a normal impact on the plate, in (0, 1]: the
    /// dashpot is then the law's exact one for e (for Hertz the same as between
    /// particles, [`crate::engine::contact::hertz_mindlin::damping_factor`]; for
    /// linear springs [`crate::engine::contact::linear::damping_factor`]), for both the
    /// normal and the tangential spring. `None`: `damping_ratio` is the dashpot.
    pub restitution: Option<f64>,
    /// A rigid plate: its contact stiffness is the particle's alone, the limit of a
    /// plate modulus E₂ → ∞ in 1/E* = (1 − ν₁²)/E₁ + (1 − ν₂²)/E₂ and
    /// 1/G* = 2(2 − ν₁)(1 + ν₁)/E₁ + 2(2 − ν₂)(1 + ν₂)/E₂, so E* = E₁/(1 − ν₁²) and
    /// G* = E₁/(2(2 − ν₁)(1 + ν₁)). (The linear law already takes K₂R₂ → ∞ for every
    /// plate; a penalty plate has its own springs.) Not rigid: the plate's material
    /// enters E* and G* as a second body's.
    pub rigid: bool,
    /// The plate's contact stiffness.
    pub stiffness: PlateStiffness,
}

impl Default for PlateContact {
    fn default() -> Self {
        PlateContact {
            friction: 0.3,
            damping_ratio: 0.2,
            restitution: None,
            rigid: false,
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
    /// plate: F_n = k_n δ, tangential k_t, in N/m ([`PlatePenalty`]).
    Linear {
        /// Normal stiffness k_n (N/m).
        normal_n_per_m: f64,
        /// Tangential stiffness k_t (N/m).
        tangential_n_per_m: f64,
    },
}

/// Contacts that ended, by how many steps they lasted: `by_steps[k]` counts those that
/// lasted k + 1 steps, the last entry those of [`ContactDurations::MAX_EXACT`] steps or
/// more. How well a run resolves its contacts (docs/accuracy-cost.md §3, two concrete
/// spheres at 0.5–20 m/s: at 5 steps per contact the peak force is off by up to 2.8 %
/// and a restitution of 0.5 by up to 8 %; from [`ContactDurations::WARN_BELOW`] = 10
/// steps the peak force is within 0.8 %, the restitution within 4.3 %, from 20 within
/// 0.3 % and 1.2 %).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ContactDurations {
    /// Counts by steps in contact.
    pub by_steps: [u64; 32],
}

impl ContactDurations {
    /// Durations counted exactly up to this many steps (longer ones share the last
    /// entry).
    pub const MAX_EXACT: u32 = 32;
    /// Runs whose median contact lasts fewer steps than this get a warning.
    pub const WARN_BELOW: u32 = 10;

    /// Counts one contact that lasted `steps` steps (none for 0).
    #[inline]
    pub fn add(&mut self, steps: u32) {
        if steps > 0 {
            self.by_steps[(steps.min(Self::MAX_EXACT) - 1) as usize] += 1;
        }
    }

    /// The two counts together.
    pub fn merged(mut self, other: &Self) -> Self {
        for (a, b) in self.by_steps.iter_mut().zip(&other.by_steps) {
            *a += b;
        }
        self
    }

    /// Contacts counted.
    pub fn count(&self) -> u64 {
        self.by_steps.iter().sum()
    }

    /// The fewest steps a contact lasted.
    pub fn fewest(&self) -> Option<u32> {
        self.by_steps
            .iter()
            .position(|&c| c > 0)
            .map(|k| k as u32 + 1)
    }

    /// The summary's report: contacts ended, fewest and median steps.
    pub fn report(&self) -> ContactStepsReport {
        ContactStepsReport {
            ended: self.count(),
            fewest: self.fewest(),
            median: self.median(),
            at_least_marker: Self::MAX_EXACT,
        }
    }

    /// A warning when the median contact lasted fewer than [`Self::WARN_BELOW`] steps.
    pub fn warning(&self) -> Option<String> {
        let m = self.median()?;
        (m < Self::WARN_BELOW).then(|| {
            format!(
                "contacts are under-resolved: the median of {} contacts lasted {m} steps (fewest {}), below {}; peak forces are then off by up to 3 % and restitution by up to 8 % (docs/accuracy-cost.md §3): use a smaller time step (Auto's steps_per_contact, or a lower safety)",
                self.count(),
                self.fewest().unwrap_or(0),
                Self::WARN_BELOW
            )
        })
    }

    /// The median steps a contact lasted (the lower median; `MAX_EXACT` means at least
    /// that many).
    pub fn median(&self) -> Option<u32> {
        let n = self.count();
        if n == 0 {
            return None;
        }
        let mut seen = 0;
        for (k, &c) in self.by_steps.iter().enumerate() {
            seen += c;
            if 2 * seen >= n {
                return Some(k as u32 + 1);
            }
        }
        Some(Self::MAX_EXACT)
    }
}

/// How many steps the contacts of a run lasted, as summaries report it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ContactStepsReport {
    /// Contacts that ended during the run.
    pub ended: u64,
    /// The fewest steps one lasted.
    pub fewest: Option<u32>,
    /// The median steps they lasted.
    pub median: Option<u32>,
    /// A value of `fewest` or `median` equal to this means at least this many.
    pub at_least_marker: u32,
}

/// What one contact pass did: the pairs it evaluated, those it found touching, and
/// the touching pairs each compiled slot processed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PassCount {
    /// Candidate pairs evaluated.
    pub pairs: u64,
    /// Pairs found touching (forces computed).
    pub touching: u64,
    /// Touching pairs that ran the friction slot.
    pub friction: u64,
    /// Touching pairs that ran the rolling slot.
    pub rolling: u64,
    /// Touching pairs that ran the twisting slot.
    pub twisting: u64,
    /// Contacts that ended in this pass, by how many steps they lasted.
    pub ended: ContactDurations,
}

impl PassCount {
    /// The count of a kernel compiled with these slots.
    pub fn of<const FRICTION: bool, const ROLLING: bool, const TWISTING: bool>(
        pairs: usize,
        (touching, ended): (u64, ContactDurations),
    ) -> Self {
        PassCount {
            pairs: pairs as u64,
            touching,
            ended,
            friction: if FRICTION { touching } else { 0 },
            rolling: if ROLLING { touching } else { 0 },
            twisting: if TWISTING { touching } else { 0 },
        }
    }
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
    /// Steps the contact has lasted so far (0: not touching).
    pub steps: u32,
}

/// One pair's result for the gather: force on j, torques on i and j. Laid out as
/// nine f64 in that order ([`PairForce::rows_mut`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct PairForce {
    /// Force on j (N); i receives the opposite.
    pub force_j: Vec3,
    /// Torque on i (N·m).
    pub torque_i: Vec3,
    /// Torque on j (N·m) (unused for plates).
    pub torque_j: Vec3,
}

impl PairForce {
    /// [`LANES`](crate::engine::simd::LANES) results as rows of nine f64 (force on j,
    /// torque on i, torque on j, each x, y, z), for a vector pass to store at once.
    #[inline(always)]
    pub fn rows_mut(
        out: &mut [PairForce; crate::engine::simd::LANES],
    ) -> &mut [[f64; 9]; crate::engine::simd::LANES] {
        const _: () = assert!(std::mem::size_of::<PairForce>() == 9 * 8);
        const _: () = assert!(std::mem::align_of::<PairForce>() == 8);
        // SAFETY: `PairForce` is `repr(C)` of three `Vec3`, each nalgebra's array
        // storage of three f64: nine contiguous f64, no padding (asserted above).
        unsafe {
            &mut *(out as *mut [PairForce; crate::engine::simd::LANES]
                as *mut [[f64; 9]; crate::engine::simd::LANES])
        }
    }

    /// The torques on i and on j, in that order (the gather picks one by its side).
    #[inline(always)]
    pub fn torques(&self) -> &[Vec3; 2] {
        // SAFETY: `PairForce` is `repr(C)` of three `Vec3` without padding (asserted
        // in `rows_mut`): its second and third are `torque_i` and `torque_j`, the
        // layout of `[Vec3; 2]`, of the same alignment. The pointer is the whole
        // struct's, so it may read both.
        unsafe { &*((self as *const PairForce as *const Vec3).add(1) as *const [Vec3; 2]) }
    }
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
    /// The particles whose contacts' durations the pass counts when they end (a
    /// split world's part counts those whose first particle it owns, so the ranks'
    /// counts add up to one world's); every particle's where `None`.
    pub counted: Option<&'a [bool]>,
}

impl<'a> ParticleView<'a> {
    /// The view of `model`'s and `state`'s particles; `counted` as the field says.
    pub fn new(
        model: &'a crate::engine::model::Model,
        state: &'a crate::engine::state::State,
        counted: Option<&'a [bool]>,
    ) -> Self {
        ParticleView {
            radius: &model.radius,
            mass: &model.mass,
            inertia: &model.inertia,
            material: &model.material,
            position: &state.position,
            velocity: &state.velocity,
            angular_velocity: &state.angular_velocity,
            counted,
        }
    }
}

impl ParticleView<'_> {
    /// Whether an ended contact whose first particle is `i` is counted.
    #[inline(always)]
    pub fn counts(&self, i: usize) -> bool {
        self.counted.is_none_or(|c| c[i])
    }
}

/// Sphere–sphere contacts: the candidate pairs, and the history and result of those
/// that touch ([`TouchingContacts`]).
#[derive(Clone, Debug, Default)]
pub struct ContactStore {
    /// Candidate pairs (i < j), sorted.
    pub pairs: Vec<[u32; 2]>,
    /// Which pairs touch, with their histories and results (written by the pass, read
    /// by the gather).
    pub touching: TouchingContacts,
    /// Gather lists (derived from the pairs: not saved).
    pub csr: Csr,
    /// The lengths of the history and result lists a checkpoint gave, where they did
    /// not match its pairs (reported by the checkpoint's checks; the store itself is
    /// then left without contacts).
    loaded_mismatch: Option<[usize; 2]>,
}

impl ContactStore {
    /// Rebuilds the gather lists from the pairs.
    pub(crate) fn rebuild_lists(&mut self, n_particles: usize) {
        // The old lists go before the new ones are built, not after.
        self.csr = Csr::default();
        self.csr = sphere_lists(n_particles, &self.pairs);
    }

    /// Replaces the candidate pairs (sorted, unique), keeping the history of pairs
    /// present before and after; every result is zero until the next pass.
    pub fn sync(&mut self, n_particles: usize, new_pairs: Vec<[u32; 2]>) {
        // The history's merge beside the new gather lists (on two threads where the
        // pool has them; each is the same whatever runs where). The old lists go
        // before the new ones are built, not after.
        self.csr = Csr::default();
        let (old_pairs, old) = (&self.pairs, &self.touching);
        let (touching, csr) = rayon::join(
            || TouchingContacts::carried(old_pairs, old, &new_pairs),
            || sphere_lists(n_particles, &new_pairs),
        );
        self.pairs = new_pairs;
        self.touching = touching;
        self.csr = csr;
    }
}

/// The gather lists of sphere pairs `pairs` over `n_particles` (both ends).
fn sphere_lists(n_particles: usize, pairs: &[[u32; 2]]) -> Csr {
    Csr::build(n_particles, pairs.iter().map(|p| (p[0], Some(p[1]))))
}

/// Sphere–plate contacts: candidate (particle, plate) pairs, and the history and
/// result of those that touch. A result's `force_j` is the force on the plate, its
/// `torque_i` the torque on the particle.
#[derive(Clone, Debug, Default)]
pub struct PlateContactStore {
    /// Candidate pairs `[particle, plate]`, sorted.
    pub pairs: Vec<[u32; 2]>,
    /// Which pairs touch, with their histories and results.
    pub touching: TouchingContacts,
    /// Gather lists (particle side only; derived from the pairs: not saved).
    pub csr: Csr,
    /// As [`ContactStore`]'s.
    loaded_mismatch: Option<[usize; 2]>,
}

impl PlateContactStore {
    /// Rebuilds the gather lists from the pairs.
    pub(crate) fn rebuild_lists(&mut self, n_particles: usize) {
        self.csr = Csr::build(n_particles, self.pairs.iter().map(|p| (p[0], None)));
    }

    /// Replaces the candidate pairs, keeping history as [`ContactStore::sync`].
    pub fn sync(&mut self, n_particles: usize, new_pairs: Vec<[u32; 2]>) {
        self.touching = TouchingContacts::carried(&self.pairs, &self.touching, &new_pairs);
        self.pairs = new_pairs;
        self.rebuild_lists(n_particles);
    }
}

/// The saved form of a contact store, the same bytes as when the stores held one
/// history and one result per candidate: the pairs, then per pair its history, then
/// per pair its result (the default and zero for pairs that do not touch).
struct SavedRef<'a>(&'a [[u32; 2]], &'a TouchingContacts);

impl Serialize for SavedRef<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeStruct;
        struct Each<'a, T>(&'a TouchingContacts, fn(&TouchingContacts, usize) -> T);
        impl<T: Serialize> Serialize for Each<'_, T> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_seq((0..self.0.len()).map(|k| (self.1)(self.0, k)))
            }
        }
        let mut st = s.serialize_struct("ContactStore", 3)?;
        st.serialize_field("pairs", self.0)?;
        st.serialize_field("history", &Each(self.1, TouchingContacts::history))?;
        st.serialize_field("out", &Each(self.1, TouchingContacts::result_or_zero))?;
        st.end()
    }
}

/// [`SavedRef`] read back.
#[derive(Deserialize)]
struct Saved {
    pairs: Vec<[u32; 2]>,
    history: Vec<ContactHistory>,
    out: Vec<PairForce>,
}

impl Saved {
    /// The pairs and their contacts, or no contacts and the lengths where the lists
    /// do not match the pairs.
    fn into_parts(self) -> (Vec<[u32; 2]>, TouchingContacts, Option<[usize; 2]>) {
        let n = self.pairs.len();
        if self.history.len() == n && self.out.len() == n {
            let t = TouchingContacts::from_each(self.history.into_iter().zip(self.out));
            (self.pairs, t, None)
        } else {
            let lens = [self.history.len(), self.out.len()];
            (self.pairs, TouchingContacts::with_len(n), Some(lens))
        }
    }
}

/// What both stores share: access to a pair's contact, the saved form ([`SavedRef`],
/// [`Saved`]).
macro_rules! touching_store {
    ($store:ident) => {
        impl $store {
            /// The store of `pairs` with one history and one result per pair, in pair
            /// order (those that do not touch have the default history and a zero
            /// result).
            pub fn from_each(
                pairs: Vec<[u32; 2]>,
                each: impl ExactSizeIterator<Item = (ContactHistory, PairForce)>,
            ) -> Self {
                assert_eq!(each.len(), pairs.len(), "one history and one result a pair");
                $store {
                    touching: TouchingContacts::from_each(each),
                    pairs,
                    ..$store::default()
                }
            }

            /// The pairs and what a pass writes for them.
            pub fn slots(&mut self) -> (&[[u32; 2]], PairSlots<'_>) {
                (&self.pairs, self.touching.slots())
            }

            /// Pair `k`'s history (the default where it does not touch).
            pub fn history(&self, k: usize) -> ContactHistory {
                self.touching.history(k)
            }

            /// Pair `k`'s result (zero where it does not touch).
            pub fn result(&self, k: usize) -> PairForce {
                self.touching.result_or_zero(k)
            }

            /// Pairs that touched at the last pass.
            pub fn touching_count(&self) -> usize {
                self.touching.count()
            }

            /// Where a checkpoint's history or result list did not match its pairs:
            /// the lengths it gave ([history, results]).
            pub(crate) fn loaded_mismatch(&self) -> Option<[usize; 2]> {
                self.loaded_mismatch
            }
        }

        impl Serialize for $store {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                SavedRef(&self.pairs, &self.touching).serialize(s)
            }
        }

        impl<'de> Deserialize<'de> for $store {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let (pairs, touching, loaded_mismatch) = Saved::deserialize(d)?.into_parts();
                Ok($store {
                    pairs,
                    touching,
                    loaded_mismatch,
                    ..$store::default()
                })
            }
        }
    };
}

touching_store!(ContactStore);
touching_store!(PlateContactStore);

/// Relative kinematics of a touching pair.
pub struct Touch {
    /// Unit normal from i to j.
    pub n: Vec3,
    /// Overlap (m).
    pub delta: f64,
    /// Lever arms from the centres to the contact point.
    pub ri: f64,
    /// Lever arm of j.
    pub rj: f64,
    /// Velocity of j relative to i at the contact point.
    pub vc: Vec3,
}

/// The law applied to one touching pair; returns the force on j and the moment on i
/// from rolling/twisting resistance (the moment on j is its negative).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn pair_law<L: SpringLaw, const FRICTION: bool, const ROLLING: bool, const TWISTING: bool>(
    p: &L::Pair,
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
    let c = L::common(p);
    let vn = t.vc.dot(&t.n);
    let f_n = L::normal_force(p, fn_el, c.cn_factor * (sn * m_star).sqrt() * vn, r_star);
    let load = L::friction_load(p, f_n, r_star);
    let mut force = t.n * f_n;
    if FRICTION {
        let vt = t.vc - t.n * vn;
        let mut s = rotate_into_plane(h.tangential, &t.n, mean_spin_n * dt);
        s -= vt * (st * dt);
        let mut f = s - vt * (c.ct_factor * (st * m_star).sqrt());
        let limit = c.friction * load;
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
            c.rolling_friction,
            sn,
            r_star,
            load,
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
                c.twisting_friction,
                st,
                (r_star * t.delta).sqrt(),
                load,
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
    slots: PairSlots,
    props: &[L::Pair],
    n_materials: usize,
    dt: f64,
) -> PassCount {
    let body = |o: &mut PairForce, h: &mut ContactHistory, was: bool, pair: &[u32; 2]| {
        let (i, j) = (pair[0] as usize, pair[1] as usize);
        let d = pv.position[j] - pv.position[i];
        let (ri0, rj0) = (pv.radius[i], pv.radius[j]);
        let sum = ri0 + rj0;
        let dist2 = d.norm_squared();
        if dist2 >= sum * sum {
            return end_contact(o, h, was && pv.counts(i), was);
        }
        let steps = h.steps;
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
        h.steps = steps.saturating_add(1);
        (1, 0)
    };
    let counts = chunked(slots, pairs, 512, body);
    PassCount::of::<FRICTION, ROLLING, TWISTING>(pairs.len(), counts)
}

/// Runs `body` over every pair in parallel chunks of `chunk` pairs, each summing its
/// touching pairs and ended contacts into a local count (a pair's results do not
/// depend on the chunking), then adds the chunks' counts. `body` is told whether the
/// pair touched at the last pass, with its history and result (the default and zero
/// where it did not); a pair that begins to touch takes a place for them, one that
/// ends frees its place.
fn chunked<P: Sync>(
    slots: PairSlots,
    pairs: &[P],
    chunk: usize,
    body: impl Fn(&mut PairForce, &mut ContactHistory, bool, &P) -> (u64, u32) + Sync,
) -> (u64, ContactDurations) {
    by_chunk(slots, pairs, chunk, |pairs, mut c| {
        let mut acc = count_ended();
        for (k, pair) in pairs.iter().enumerate() {
            let (touches, ended) = match c.get_mut(k) {
                Some((o, h)) => {
                    let r = body(o, h, true, pair);
                    if r.0 == 0 {
                        c.end(k);
                    }
                    r
                }
                None => {
                    let (mut o, mut h) = (PairForce::default(), ContactHistory::default());
                    let r = body(&mut o, &mut h, false, pair);
                    if r.0 != 0 {
                        c.begin(k, h, o);
                    }
                    r
                }
            };
            acc.0 += touches;
            if ended > 0 {
                acc.1.add(ended);
            }
        }
        acc
    })
}

/// Runs `body` on parallel chunks of `chunk` pairs (a whole number of
/// [`touching::BLOCK`]s) with their slots, and adds their counts (touching pairs,
/// ended contacts): the chunking every contact pass shares.
pub(crate) fn by_chunk<P: Sync>(
    slots: PairSlots,
    pairs: &[P],
    chunk: usize,
    body: impl Fn(&[P], PairSlots) -> (u64, ContactDurations) + Sync,
) -> (u64, ContactDurations) {
    assert_eq!(slots.len(), pairs.len(), "one slot a pair");
    slots
        .par_chunks(chunk)
        .zip(pairs.par_chunks(chunk))
        .map(|(slots, pairs)| body(pairs, slots))
        .reduce(count_ended, merge_ended)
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
    /// A curved loading jaw cut into one of the z faces (`None`: a flat cuboid).
    pub jaw: Option<CurvedJaw>,
}

/// A curved loading jaw (ISRM 1978, the Brazilian test's suggested method): the plate's
/// z face towards the specimen is a concave circular cylinder of radius `radius_m`
/// whose axis runs along y through x = the plate's centre; the arc spans the plate's
/// width (|x| ≤ half extent x), its edges on the box's face and its apex the sagitta
/// s = R_j − √(R_j² − h_x²) inside the box. ISRM's jaw radius is 1.5 × the disc's, so
/// the contact arc widens as the load grows instead of staying at one point as on a
/// flat platen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurvedJaw {
    /// Radius of the jaw's arc R_j (m); more than the plate's half extent along x.
    pub radius_m: f64,
    /// Which face is curved: −1 the lower (−z) face, as on a top jaw; +1 the upper
    /// face, as on a bottom jaw.
    pub face: i8,
}

impl CurvedJaw {
    /// How far the arc's axis lies beyond the plate's face (m): √(R_j² − h_x²) for a
    /// plate of half width `half_width_m` along x.
    #[inline(always)]
    pub fn axis_depth_m(&self, half_width_m: f64) -> f64 {
        (self.radius_m * self.radius_m - half_width_m * half_width_m).sqrt()
    }

    /// The arc's depth into the plate at its apex, the sagitta R_j − √(R_j² − h_x²) (m).
    pub fn sagitta_m(&self, half_width_m: f64) -> f64 {
        self.radius_m - self.axis_depth_m(half_width_m)
    }
}

/// Gap geometry between a sphere centre and a plate, flat ([`sphere_box`]) or with a
/// curved jaw ([`sphere_jaw`]).
#[inline(always)]
pub fn sphere_plate(x: &Vec3, plate: &PlateView) -> (Vec3, f64) {
    match &plate.jaw {
        None => sphere_box(x, plate),
        Some(j) => sphere_jaw(x, plate, j),
    }
}

/// Gap geometry between a sphere centre and a curved jaw ([`CurvedJaw`]): the unit
/// normal from the centre towards the jaw and the distance to its surface (negative
/// inside). A centre whose radial line from the arc's axis meets the arc within the
/// jaw's width is at R_j − ρ from it (ρ its distance from the axis); any other centre
/// is nearest to the arc's edge line at that side. Beyond the plate's length along y
/// the distance along y is added in quadrature. Not for centres beside the plate at its
/// own height or behind it (a specimen is never there).
#[inline(always)]
pub fn sphere_jaw(x: &Vec3, plate: &PlateView, jaw: &CurvedJaw) -> (Vec3, f64) {
    let rel = x - plate.center;
    let h = plate.half_extents;
    let rj = jaw.radius_m;
    // In the frame where the curved face is the lower one (z mirrored for face +1).
    let flip = -f64::from(jaw.face.signum());
    let (px, pz) = (rel.x, rel.z * flip);
    let axis_z = -h.z - jaw.axis_depth_m(h.x);
    let (qx, qz) = (px, pz - axis_z);
    let rho = (qx * qx + qz * qz).sqrt();
    let (mut nx, mut nz, mut d_xz) = if rho > 0.0 && (qx * rj / rho).abs() <= h.x {
        (qx / rho, qz / rho, rj - rho)
    } else {
        let (ex, ez) = (h.x.copysign(px) - px, -h.z - pz);
        let d = (ex * ex + ez * ez).sqrt();
        (ex / d, ez / d, d)
    };
    let dy = rel.y.abs() - h.y;
    let mut ny = 0.0;
    if dy > 0.0 {
        let (vx, vz, vy) = (nx * d_xz.max(0.0), nz * d_xz.max(0.0), dy.copysign(-rel.y));
        let d = (vx * vx + vz * vz + vy * vy).sqrt();
        (nx, nz, ny, d_xz) = (vx / d, vz / d, vy / d, d);
    }
    (Vec3::new(nx, ny, nz * flip), d_xz)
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

/// The sphere–plate pass. Plates whose `use_b` entry is true use law `B` with
/// `props_b`, the others law `A` with `props_a` (both indexed
/// `material × n_plates + plate`); with `MIXED` false every plate uses `A` and the
/// per-pair choice is not compiled in.
#[allow(clippy::too_many_arguments)]
pub fn plate_pass<
    A: SpringLaw,
    B: SpringLaw,
    const MIXED: bool,
    const FRICTION: bool,
    const ROLLING: bool,
    const TWISTING: bool,
>(
    pv: &ParticleView,
    plates: &[PlateView],
    pairs: &[[u32; 2]],
    slots: PairSlots,
    props_a: &[A::Pair],
    props_b: &[B::Pair],
    use_b: &[bool],
    dt: f64,
) -> PassCount {
    let n_plates = plates.len();
    let body = |o: &mut PairForce, h: &mut ContactHistory, was: bool, pair: &[u32; 2]| {
        let (i, k) = (pair[0] as usize, pair[1] as usize);
        let plate = &plates[k];
        let r = pv.radius[i];
        let (n, dist) = sphere_plate(&pv.position[i], plate);
        if dist >= r {
            return end_contact(o, h, was && pv.counts(i), was);
        }
        let steps = h.steps;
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
        let slot = pv.material[i] as usize * n_plates + k;
        let rot_inertia = pv.inertia[i] + m * ri * ri;
        let (f, m_i) = if MIXED && use_b[k] {
            pair_law::<B, FRICTION, ROLLING, TWISTING>(
                &props_b[slot],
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
            )
        } else {
            pair_law::<A, FRICTION, ROLLING, TWISTING>(
                &props_a[slot],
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
            )
        };
        *o = PairForce {
            force_j: f,
            torque_i: -n.cross(&f) * ri + m_i,
            torque_j: Vec3::zeros(),
        };
        h.steps = steps.saturating_add(1);
        (1, 0)
    };
    let counts = chunked(slots, pairs, 256, body);
    PassCount::of::<FRICTION, ROLLING, TWISTING>(pairs.len(), counts)
}

/// A pair that does not touch now. A contact that touched at the last pass (`was`)
/// ends: its history and result are cleared, its duration counted. A pair that was
/// not touching already holds the cleared values and is neither read nor written (most
/// candidates of a wide skin never touch). Returns (touching, steps the ended contact
/// lasted, or 0 where `counted` is false: a split world's part counts only the
/// contacts whose first particle it owns).
#[inline(always)]
fn end_contact(o: &mut PairForce, h: &mut ContactHistory, counted: bool, was: bool) -> (u64, u32) {
    if !was {
        return (0, 0);
    }
    let ended = if counted { h.steps } else { 0 };
    *h = ContactHistory::default();
    *o = PairForce::default();
    (0, ended)
}

fn count_ended() -> (u64, ContactDurations) {
    (0, ContactDurations::default())
}

fn merge_ended(a: (u64, ContactDurations), b: (u64, ContactDurations)) -> (u64, ContactDurations) {
    (a.0 + b.0, a.1.merged(&b.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A store with contacts only for its touching pairs saves what the stores saved
    /// when they held one history and one result per candidate, byte for byte (so old
    /// checkpoints load and new ones are the same files), and reads it back; lists
    /// whose lengths do not match the pairs leave their lengths for the checkpoint's
    /// checks to name.
    #[test]
    fn a_store_saves_one_history_and_one_result_per_pair_as_before() {
        #[derive(Serialize)]
        struct Each {
            pairs: Vec<[u32; 2]>,
            history: Vec<ContactHistory>,
            out: Vec<PairForce>,
        }
        let n = 3 * touching::BLOCK + 5;
        let pairs: Vec<[u32; 2]> = (0..n as u32).map(|k| [k, k + 1]).collect();
        let history: Vec<ContactHistory> = (0..n as u32)
            .map(|k| match k % 3 {
                0 => ContactHistory {
                    tangential: Vec3::new(k as f64, -1.0, 0.5),
                    twisting: 1e-6 * k as f64,
                    steps: k + 1,
                    ..ContactHistory::default()
                },
                _ => ContactHistory::default(),
            })
            .collect();
        let out: Vec<PairForce> = (0..n)
            .map(|k| match history[k].steps {
                0 => PairForce::default(),
                _ => PairForce {
                    force_j: Vec3::new(1.0, k as f64, -0.0),
                    torque_i: Vec3::new(0.0, 2.0, k as f64),
                    torque_j: Vec3::new(-3.0, 0.0, 1.0),
                },
            })
            .collect();
        let store = ContactStore::from_each(
            pairs.clone(),
            history.iter().copied().zip(out.iter().copied()),
        );
        assert_eq!(store.touching_count(), n.div_ceil(3));
        let bytes = postcard::to_allocvec(&store).unwrap();
        let each = Each {
            pairs: pairs.clone(),
            history: history.clone(),
            out: out.clone(),
        };
        assert_eq!(bytes, postcard::to_allocvec(&each).unwrap());
        let back: ContactStore = postcard::from_bytes(&bytes).unwrap();
        assert_eq!(postcard::to_allocvec(&back).unwrap(), bytes);
        assert_eq!(back.loaded_mismatch(), None);
        for k in 0..n {
            assert_eq!(back.history(k), history[k]);
            assert_eq!(back.result(k), out[k]);
        }
        let short = Each {
            history: history[1..].to_vec(),
            ..each
        };
        let back: PlateContactStore =
            postcard::from_bytes(&postcard::to_allocvec(&short).unwrap()).unwrap();
        assert_eq!(back.loaded_mismatch(), Some([n - 1, n]));
        assert_eq!(back.touching_count(), 0);
    }

    /// The distance from `x` to a jaw's surface by brute force: the nearest of 20,001
    /// points along its arc (and the plate's length along y), the arc's edges
    /// included, outside the arc when the point is below it.
    fn brute_force(x: &Vec3, p: &PlateView, j: &CurvedJaw) -> f64 {
        let h = p.half_extents;
        let rj = j.radius_m;
        let flip = -f64::from(j.face);
        let axis_z = -h.z - (rj * rj - h.x * h.x).sqrt();
        let rel = x - p.center;
        let (px, py, pz) = (rel.x, rel.y, rel.z * flip);
        let dy = (py.abs() - h.y).max(0.0);
        let mut best = f64::INFINITY;
        let n = 20_000;
        for k in 0..=n {
            let sx = -h.x + 2.0 * h.x * k as f64 / n as f64;
            let sz = axis_z + (rj * rj - sx * sx).sqrt();
            let d = ((sx - px).powi(2) + (sz - pz).powi(2) + dy * dy).sqrt();
            best = best.min(d);
        }
        // In the jaw's material in x–z: inside it, or beyond its end along y.
        let material = ((px * px) + (pz - axis_z).powi(2)).sqrt() > rj && px.abs() <= h.x;
        match (material, dy > 0.0) {
            (true, true) => dy,
            (true, false) => -best,
            (false, _) => best,
        }
    }

    /// [`sphere_jaw`] against brute force for both faces, below the arc, beyond its
    /// edges, beyond the plate's length and inside the jaw: distance within 1e-6 of the
    /// arc's radius (the sampling's resolution), and the normal pointing at the nearest
    /// surface point (the point the gap's normal reaches is on the surface).
    #[test]
    fn curved_jaw_gap_is_the_distance_to_its_arc() {
        let r_disc = 25e-3;
        for face in [-1i8, 1] {
            let jaw = CurvedJaw {
                radius_m: 1.5 * r_disc,
                face,
            };
            let plate = PlateView {
                center: Vec3::new(1e-3, -2e-3, 0.1 * f64::from(face)),
                half_extents: Vec3::new(0.6 * r_disc, 20e-3, 4e-3),
                velocity: Vec3::zeros(),
                material: 0,
                jaw: Some(jaw),
            };
            let mut seed = 11u64;
            let mut u = || {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64
            };
            let mut cases = [0usize; 3];
            for _ in 0..2000 {
                // Points in front of the curved face, up to 20 mm away, a few inside.
                let x = plate.center
                    + Vec3::new(
                        (u() - 0.5) * 50e-3,
                        (u() - 0.5) * 50e-3,
                        f64::from(face) * (plate.half_extents.z - 5e-3 + 25e-3 * u()),
                    );
                // Beside the plate at its own height is no place for a specimen
                // (and not what the function is for).
                let rel = x - plate.center;
                let level = rel.z * -f64::from(face);
                if level > -plate.half_extents.z && rel.x.abs() > plate.half_extents.x {
                    continue;
                }
                let (n, d) = sphere_jaw(&x, &plate, &jaw);
                let expected = brute_force(&x, &plate, &jaw);
                assert!(
                    (d - expected).abs() < 1e-6 * (1.0 + d.abs() / 1e-3),
                    "face {face}, x {x:?}: {d} vs {expected}"
                );
                assert!((n.norm() - 1.0).abs() < 1e-12);
                // (Beyond the plate's length the nearest point may be on its end
                // face, which the brute force does not sample.)
                let reached = x + n * d;
                if rel.y.abs() <= plate.half_extents.y {
                    assert!(
                        brute_force(&reached, &plate, &jaw).abs() < 2e-6,
                        "{reached:?}"
                    );
                }
                cases[if rel.y.abs() > plate.half_extents.y {
                    2
                } else if rel.x.abs() > plate.half_extents.x {
                    1
                } else {
                    0
                }] += 1;
            }
            assert!(cases.iter().all(|&c| c > 100), "{cases:?}");
        }
    }

    /// A flat plate is the box: [`sphere_plate`] without a jaw is [`sphere_box`].
    #[test]
    fn flat_plate_is_the_box() {
        let plate = PlateView {
            center: Vec3::new(0.0, 0.0, -1e-3),
            half_extents: Vec3::new(1e-2, 1e-2, 1e-3),
            velocity: Vec3::zeros(),
            material: 0,
            jaw: None,
        };
        let x = Vec3::new(3e-3, -2e-3, 0.7e-3);
        assert_eq!(sphere_plate(&x, &plate), sphere_box(&x, &plate));
        assert!((sphere_plate(&x, &plate).1 - 0.7e-3).abs() < 1e-15);
    }
}
