//! The kernel table: the one place where a scene's law and effects become compiled
//! passes.
//!
//! Once per run (at build, at a checkpoint's load, at an explicit rebuild) [`Kernels::choose`]
//! picks a function pointer for each pass: the contact passes monomorphised for the
//! contact law (any [`ContactLaw`] of the registry, through [`ContactModel::visit`]) and
//! const-generic over friction, rolling and twisting; the plate pass also for the
//! plates' stiffness (the law, a penalty spring, or both kinds side by side); the
//! integrator over rotation, local and viscous damping; the gather over gravity; the
//! bond pass over the bond law. No pass branches on an effect flag per pair or per
//! particle.
//!
//! The contact law's pair properties (one per pair of materials, and per material and
//! plate) live inside the chosen [`ContactKernels`], typed by the law, so a law's
//! properties are its own struct rather than a union of every law's fields.
//!
//! Not here: the passes themselves ([`crate::engine::contact`], [`crate::engine::bond`],
//! [`crate::engine::integrate`]), when they run ([`crate::engine::world`]).

use crate::engine::bond::{BondGraph, ParallelBond};
use crate::engine::contact::lanes::{ContactIsa, SpherePassFn, instance as sphere_instance};
use crate::engine::contact::{
    ContactHistory, ContactLaw, ContactModel, LawVisitor, PairSlots, ParticleView, PassCount,
    PenaltyPair, PlatePenalty, PlateStiffness, PlateView, SpringLaw, Touch, pair_law, plate_pass,
};
use crate::engine::effects::Effects;
use crate::engine::integrate::{self, Damping, GatherList, IntegrateCount, Motion};
use crate::engine::model::Material;
use crate::engine::plates::Plate;
use crate::engine::state::Vec3;

/// Picks the instance of a generic function for the three contact slots:
/// `slots!(f, [A, B,] fr, ro, tw)` is `f::<A, B, fr, ro, tw>` for runtime booleans.
macro_rules! slots {
    ($f:ident, [$($g:tt)*], $fr:expr, $ro:expr, $tw:expr) => {
        match ($fr, $ro, $tw) {
            (false, false, false) => $f::<$($g)* false, false, false>,
            (false, false, true) => $f::<$($g)* false, false, true>,
            (false, true, false) => $f::<$($g)* false, true, false>,
            (false, true, true) => $f::<$($g)* false, true, true>,
            (true, false, false) => $f::<$($g)* true, false, false>,
            (true, false, true) => $f::<$($g)* true, false, true>,
            (true, true, false) => $f::<$($g)* true, true, false>,
            (true, true, true) => $f::<$($g)* true, true, true>,
        }
    };
}

/// The contact passes and per-pair queries of one law, with its pair properties.
pub trait ContactKernels: Send + Sync {
    /// The sphere–sphere pass over `pairs`.
    fn sphere_pass(
        &self,
        pv: &ParticleView,
        pairs: &[[u32; 2]],
        slots: PairSlots,
        dt: f64,
    ) -> PassCount;

    /// The sphere–plate pass over `pairs` (`[particle, plate]`).
    fn plate_pass(
        &self,
        pv: &ParticleView,
        plates: &[PlateView],
        pairs: &[[u32; 2]],
        slots: PairSlots,
        dt: f64,
    ) -> PassCount;

    /// Normal and tangential stiffness S_n, S_t (N/m) of a sphere pair of materials
    /// `a`, `b` at overlap `delta`, and its rolling friction μ_r (critical step).
    fn sphere_springs(&self, a: u16, b: u16, delta: f64, r1: f64, r2: f64) -> (f64, f64, f64);

    /// S_n, S_t (N/m) of a particle of material `a` and radius `r` against plate
    /// `plate` at overlap `delta` (critical step).
    fn plate_springs(&self, a: u16, plate: usize, delta: f64, r: f64) -> (f64, f64);

    /// Strain energy (J) of a sphere pair at overlap `delta`.
    fn sphere_energy(&self, a: u16, b: u16, delta: f64, r1: f64, r2: f64) -> f64;

    /// Strain energy (J) of a particle–plate contact at overlap `delta`.
    fn plate_energy(&self, a: u16, plate: usize, delta: f64, r: f64) -> f64;

    /// Whether the law's contacts are Hertzian (the critical step then also takes the
    /// Rayleigh bound).
    fn rayleigh(&self) -> bool;

    /// The law between particles of `materials` and a host application's bodies of
    /// `host_materials` ([`crate::embed`]).
    fn host(&self, materials: &[Material], host_materials: &[Material]) -> Box<dyn HostKernel>;
}

/// One particle–host contact, evaluated with the world's law and slots.
pub trait HostKernel: Send + Sync {
    /// Force on the host body and moment on the particle from rolling/twisting
    /// resistance, for a particle of material `a` and a host body of material `b`.
    #[allow(clippy::too_many_arguments)]
    fn eval(
        &self,
        a: u16,
        b: u16,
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
    ) -> (Vec3, Vec3);
}

type SphereFn<L> = SpherePassFn<<L as SpringLaw>::Pair>;

type PlateFn<A, B> = fn(
    &ParticleView,
    &[PlateView],
    &[[u32; 2]],
    PairSlots,
    &[<A as SpringLaw>::Pair],
    &[<B as SpringLaw>::Pair],
    &[bool],
    f64,
) -> PassCount;

/// The plate pass of a law: every plate on the law, every plate a penalty spring, or
/// both kinds (then the pass picks per pair by its plate).
enum PlateKernel<L: SpringLaw> {
    Law(PlateFn<L, PlatePenalty>),
    Penalty(PlateFn<PlatePenalty, L>),
}

type PairFn<L> = fn(
    &<L as SpringLaw>::Pair,
    &Touch,
    f64,
    f64,
    f64,
    f64,
    f64,
    Vec3,
    f64,
    &mut ContactHistory,
    f64,
) -> (Vec3, Vec3);

/// A law's kernels and pair properties.
struct LawKernels<L: ContactLaw> {
    law: L,
    slots: (bool, bool, bool),
    n_materials: usize,
    n_plates: usize,
    /// `material × n_materials + material`.
    sphere_props: Vec<L::Pair>,
    /// `material × n_plates + plate`, plates on the law.
    plate_props: Vec<L::Pair>,
    /// `material × n_plates + plate`, penalty plates.
    penalty_props: Vec<PenaltyPair>,
    /// Per plate: a penalty spring.
    penalty: Vec<bool>,
    sphere: SphereFn<L>,
    plate: PlateKernel<L>,
}

impl<L: ContactLaw> LawKernels<L> {
    fn new(law: &L, e: &Effects, materials: &[Material], plates: &[Plate]) -> Self {
        let (fr, ro, tw) = slot_flags(e);
        let nm = materials.len();
        let np = plates.len();
        let mut sphere_props = Vec::with_capacity(nm * nm);
        for a in materials {
            for b in materials {
                sphere_props.push(law.pair(a, b));
            }
        }
        let mut plate_props = Vec::with_capacity(nm * np);
        let mut penalty_props = Vec::with_capacity(nm * np);
        // A rigid plate's material enters the pair as E₂ = ∞ (E* and G* of the
        // particle alone); the plate's own material otherwise.
        let plate_materials: Vec<Material> = plates
            .iter()
            .map(|p| {
                let m = materials[p.material as usize];
                if p.contact.rigid {
                    Material {
                        young_modulus_pa: f64::INFINITY,
                        ..m
                    }
                } else {
                    m
                }
            })
            .collect();
        for a in materials {
            for (p, pm) in plates.iter().zip(&plate_materials) {
                let lp = law.plate_pair(a, pm, &p.contact);
                plate_props.push(lp);
                penalty_props.push(match p.contact.stiffness {
                    PlateStiffness::Linear {
                        normal_n_per_m,
                        tangential_n_per_m,
                    } => PenaltyPair {
                        normal_n_per_m,
                        tangential_n_per_m,
                        // A restitution asked of a penalty plate is the linear
                        // spring's exact dashpot, not the particle law's.
                        common: L::common(&lp)
                            .with_plate(&p.contact, PlatePenalty::restitution_factor),
                    },
                    PlateStiffness::Law => PenaltyPair::default(),
                });
            }
        }
        let penalty: Vec<bool> = plates
            .iter()
            .map(|p| matches!(p.contact.stiffness, PlateStiffness::Linear { .. }))
            .collect();
        let plate = if penalty.iter().all(|&b| b) && !penalty.is_empty() {
            PlateKernel::Penalty(slots!(plate_pass, [PlatePenalty, L, false,], fr, ro, tw))
        } else if penalty.iter().any(|&b| b) {
            PlateKernel::Law(slots!(plate_pass, [L, PlatePenalty, true,], fr, ro, tw))
        } else {
            PlateKernel::Law(slots!(plate_pass, [L, PlatePenalty, false,], fr, ro, tw))
        };
        LawKernels {
            law: *law,
            slots: (fr, ro, tw),
            n_materials: nm,
            n_plates: np,
            sphere_props,
            plate_props,
            penalty_props,
            penalty,
            sphere: slots!(sphere_instance, [L,], fr, ro, tw)(ContactIsa::chosen()),
            plate,
        }
    }

    fn plate_slot(&self, a: u16, plate: usize) -> usize {
        a as usize * self.n_plates + plate
    }
}

impl<L: ContactLaw> ContactKernels for LawKernels<L> {
    fn sphere_pass(
        &self,
        pv: &ParticleView,
        pairs: &[[u32; 2]],
        slots: PairSlots,
        dt: f64,
    ) -> PassCount {
        (self.sphere)(pv, pairs, slots, &self.sphere_props, self.n_materials, dt)
    }

    fn plate_pass(
        &self,
        pv: &ParticleView,
        plates: &[PlateView],
        pairs: &[[u32; 2]],
        slots: PairSlots,
        dt: f64,
    ) -> PassCount {
        match self.plate {
            PlateKernel::Law(f) => f(
                pv,
                plates,
                pairs,
                slots,
                &self.plate_props,
                &self.penalty_props,
                &self.penalty,
                dt,
            ),
            PlateKernel::Penalty(f) => f(
                pv,
                plates,
                pairs,
                slots,
                &self.penalty_props,
                &self.plate_props,
                &self.penalty,
                dt,
            ),
        }
    }

    fn sphere_springs(&self, a: u16, b: u16, delta: f64, r1: f64, r2: f64) -> (f64, f64, f64) {
        let p = &self.sphere_props[a as usize * self.n_materials + b as usize];
        let (_, sn, st) = L::springs(p, delta, r1 * r2 / (r1 + r2), r1, r2);
        (sn, st, L::common(p).rolling_friction)
    }

    fn plate_springs(&self, a: u16, plate: usize, delta: f64, r: f64) -> (f64, f64) {
        let k = self.plate_slot(a, plate);
        let (_, sn, st) = if self.penalty[plate] {
            PlatePenalty::springs(&self.penalty_props[k], delta, r, r, f64::INFINITY)
        } else {
            L::springs(&self.plate_props[k], delta, r, r, f64::INFINITY)
        };
        (sn, st)
    }

    fn sphere_energy(&self, a: u16, b: u16, delta: f64, r1: f64, r2: f64) -> f64 {
        let p = &self.sphere_props[a as usize * self.n_materials + b as usize];
        L::strain_energy(p, delta, r1 * r2 / (r1 + r2), r1, r2)
    }

    fn plate_energy(&self, a: u16, plate: usize, delta: f64, r: f64) -> f64 {
        let k = self.plate_slot(a, plate);
        if self.penalty[plate] {
            PlatePenalty::strain_energy(&self.penalty_props[k], delta, r, r, f64::INFINITY)
        } else {
            L::strain_energy(&self.plate_props[k], delta, r, r, f64::INFINITY)
        }
    }

    fn rayleigh(&self) -> bool {
        L::RAYLEIGH
    }

    fn host(&self, materials: &[Material], host_materials: &[Material]) -> Box<dyn HostKernel> {
        let mut props = Vec::with_capacity(materials.len() * host_materials.len());
        for a in materials {
            for b in host_materials {
                props.push(self.law.pair(a, b));
            }
        }
        let (fr, ro, tw) = self.slots;
        let f: PairFn<L> = slots!(pair_law, [L,], fr, ro, tw);
        Box::new(HostTable::<L> {
            props,
            n_host: host_materials.len(),
            f,
        })
    }
}

struct HostTable<L: SpringLaw> {
    props: Vec<L::Pair>,
    n_host: usize,
    f: PairFn<L>,
}

impl<L: SpringLaw> HostKernel for HostTable<L> {
    fn eval(
        &self,
        a: u16,
        b: u16,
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
        let p = &self.props[a as usize * self.n_host + b as usize];
        (self.f)(
            p,
            t,
            r_star,
            r1,
            r2,
            m_star,
            rot_inertia,
            rel_spin,
            mean_spin_n,
            h,
            dt,
        )
    }
}

/// Friction, rolling, twisting as compiled: rolling and twisting need rotation.
fn slot_flags(e: &Effects) -> (bool, bool, bool) {
    (
        e.friction,
        e.rolling_resistance && e.rotation,
        e.twisting_resistance && e.rotation,
    )
}

struct Choose<'a> {
    effects: &'a Effects,
    materials: &'a [Material],
    plates: &'a [Plate],
}

impl LawVisitor for Choose<'_> {
    type Out = Box<dyn ContactKernels>;
    fn visit<L: ContactLaw>(self, law: &L) -> Box<dyn ContactKernels> {
        Box::new(LawKernels::new(
            law,
            self.effects,
            self.materials,
            self.plates,
        ))
    }
}

/// The integrator signature.
pub type IntegrateKernel =
    fn(Motion, &[Vec3], &[Vec3], &[f64], &[f64], &[Vec3], Damping, f64) -> (f64, IntegrateCount);
/// The gather signature: the particles from `first` on, as many as the force and
/// torque slices hold; returns (particles gathered, particles given gravity).
pub type GatherKernel = fn(
    usize,
    &mut [Vec3],
    &mut [Vec3],
    &[f64],
    Vec3,
    &[GatherList],
    Option<GatherList>,
) -> (u64, u64);
/// The bond pass signature: updates the bonds of a range of the graph's blocks
/// ([`BondGraph::pass_blocks`]), returns how many; the failures are collected after.
pub type BondKernel =
    fn(&mut BondGraph, std::ops::Range<usize>, &[Vec3], &[Vec3], &[Vec3], &[f64], f64) -> u64;

/// The kernels chosen for a run.
pub struct Kernels {
    /// Contact passes and queries of the law (None: no contact law).
    pub contacts: Option<Box<dyn ContactKernels>>,
    /// Whether the sphere–plate pass runs (plates on and a contact law).
    pub plates: bool,
    /// The bond pass (None: bonds off).
    pub bonds: Option<BondKernel>,
    /// Integration.
    pub integrate: IntegrateKernel,
    /// Gather.
    pub gather: GatherKernel,
}

impl Kernels {
    /// Chooses the kernels for a contact law, a set of effects, the materials and the
    /// plates (rolling and twisting need rotation; without rotation they are off).
    pub fn choose(
        law: &ContactModel,
        e: &Effects,
        materials: &[Material],
        plates: &[Plate],
    ) -> Kernels {
        let contacts = law.visit(Choose {
            effects: e,
            materials,
            plates,
        });
        // Orientation needs rotation (the builder refuses it without).
        let integrate: IntegrateKernel = match (
            e.rotation,
            e.rotation && e.orientation,
            e.local_damping.is_some(),
            e.viscous_damping_per_s.is_some(),
        ) {
            (false, _, false, false) => integrate::step::<false, false, false, false>,
            (false, _, false, true) => integrate::step::<false, false, false, true>,
            (false, _, true, false) => integrate::step::<false, false, true, false>,
            (false, _, true, true) => integrate::step::<false, false, true, true>,
            (true, false, false, false) => integrate::step::<true, false, false, false>,
            (true, false, false, true) => integrate::step::<true, false, false, true>,
            (true, false, true, false) => integrate::step::<true, false, true, false>,
            (true, false, true, true) => integrate::step::<true, false, true, true>,
            (true, true, false, false) => integrate::step::<true, true, false, false>,
            (true, true, false, true) => integrate::step::<true, true, false, true>,
            (true, true, true, false) => integrate::step::<true, true, true, false>,
            (true, true, true, true) => integrate::step::<true, true, true, true>,
        };
        let gather: GatherKernel = if e.gravity.is_some() {
            integrate::gather::<true>
        } else {
            integrate::gather::<false>
        };
        let bonds: Option<BondKernel> = e.bonds.then_some(BondGraph::pass_blocks::<ParallelBond>);
        Kernels {
            plates: e.plates && contacts.is_some(),
            contacts,
            bonds,
            integrate,
            gather,
        }
    }
}
