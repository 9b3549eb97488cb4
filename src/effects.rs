//! Which physics a scene asks for, and the kernels chosen from it.
//!
//! The stepper decides once per run which passes exist and which compiled kernel each
//! uses: the contact kernels are generic over the spring law and const-generic over
//! friction, rolling and twisting; the integrator over rotation, local and viscous
//! damping; the gather over gravity. One `match` here picks function pointers; no
//! pass branches on an effect flag per pair or per particle. [`PassCounters`] count
//! the items each pass and slot processed, so it is testable that an off effect did
//! no work.

use crate::contact::ContactLaw;
use crate::contact::{
    ContactHistory, HertzMindlin, LinearSpringDashpot, PairForce, PairProps, ParticleView,
    PlatePenalty, PlateView, plate_pass, sphere_pass,
};
use crate::csr::Csr;
use crate::integrate::{self, Damping, Motion};
use crate::state::Vec3;
use serde::{Deserialize, Serialize};

/// The effects of a scene. Everything off costs nothing.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Effects {
    /// Gravity acceleration (m/s²), or none.
    pub gravity: Option<[f64; 3]>,
    /// Integrate rotations (off: ω stays as given, no torque is used).
    pub rotation: bool,
    /// Coulomb-limited tangential contact springs.
    pub friction: bool,
    /// Rolling resistance at contacts.
    pub rolling_resistance: bool,
    /// Twisting resistance at contacts.
    pub twisting_resistance: bool,
    /// Parallel bonds (formed at the start if the scene has bond parameters).
    pub bonds: bool,
    /// Local damping α (Potyondy & Cundall), or none.
    pub local_damping: Option<f64>,
    /// Viscous damping c (1/s), or none.
    pub viscous_damping_per_s: Option<f64>,
    /// Sphere–plate contacts.
    pub plates: bool,
}

impl Default for Effects {
    fn default() -> Self {
        Effects {
            gravity: None,
            rotation: true,
            friction: true,
            rolling_resistance: false,
            twisting_resistance: false,
            bonds: true,
            local_damping: None,
            viscous_damping_per_s: None,
            plates: true,
        }
    }
}

impl Effects {
    /// Checks the values.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        if let Some(g) = self.gravity {
            for (k, c) in g.iter().enumerate() {
                if !c.is_finite() {
                    errors.push(crate::Problem::new(
                        format!("{path}.gravity[{k}]"),
                        c,
                        "must be finite",
                    ));
                }
            }
        }
        if let Some(a) = self.local_damping {
            crate::check_range(errors, &format!("{path}.local_damping"), a, 0.0, 1.0);
        }
        if let Some(c) = self.viscous_damping_per_s {
            crate::check_non_negative(errors, &format!("{path}.viscous_damping_per_s"), c);
        }
    }
}

/// Items processed by each pass and slot since the world was built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PassCounters {
    /// Pair-list rebuilds.
    pub pair_rebuilds: u64,
    /// Bond updates.
    pub bonds: u64,
    /// Sphere–sphere pair evaluations.
    pub contacts: u64,
    /// Sphere–plate pair evaluations.
    pub plate_contacts: u64,
    /// Pair evaluations that ran the friction slot.
    pub friction: u64,
    /// Pair evaluations that ran the rolling slot.
    pub rolling: u64,
    /// Pair evaluations that ran the twisting slot.
    pub twisting: u64,
    /// Particles gathered.
    pub gather: u64,
    /// Particles that received gravity.
    pub gravity: u64,
    /// Particles integrated.
    pub integrate: u64,
    /// Particles whose rotation was integrated.
    pub rotation: u64,
    /// Particles locally damped.
    pub local_damping: u64,
    /// Particles viscously damped.
    pub viscous_damping: u64,
}

/// The sphere–sphere kernel signature.
pub type SphereKernel = fn(
    &ParticleView,
    &[[u32; 2]],
    &mut [ContactHistory],
    &mut [PairForce],
    &[PairProps],
    usize,
    f64,
) -> u64;
/// The sphere–plate kernel signature.
pub type PlateKernel = fn(
    &ParticleView,
    &[PlateView],
    &[[u32; 2]],
    &mut [ContactHistory],
    &mut [PairForce],
    &[PairProps],
    f64,
) -> u64;
/// The integrator signature.
pub type IntegrateKernel =
    fn(Motion, &[Vec3], &[Vec3], &[f64], &[f64], &[Vec3], Damping, f64) -> f64;
/// The gather signature.
pub type GatherKernel = fn(
    &mut [Vec3],
    &mut [Vec3],
    &[f64],
    Vec3,
    &[(&Csr, &[PairForce])],
    Option<(&Csr, &[PairForce])>,
) -> u64;

/// The kernels chosen for a run.
#[derive(Clone, Copy)]
pub struct Kernels {
    /// Sphere–sphere contacts (None: no contact law).
    pub sphere: Option<SphereKernel>,
    /// Sphere–plate contacts (None: no plates or no contact law).
    pub plate: Option<PlateKernel>,
    /// Integration.
    pub integrate: IntegrateKernel,
    /// Gather.
    pub gather: GatherKernel,
}

macro_rules! pick_slots {
    ($f:ident, $law:ty, $fr:expr, $ro:expr, $tw:expr) => {
        match ($fr, $ro, $tw) {
            (false, false, false) => $f::<$law, false, false, false>,
            (false, false, true) => $f::<$law, false, false, true>,
            (false, true, false) => $f::<$law, false, true, false>,
            (false, true, true) => $f::<$law, false, true, true>,
            (true, false, false) => $f::<$law, true, false, false>,
            (true, false, true) => $f::<$law, true, false, true>,
            (true, true, false) => $f::<$law, true, true, false>,
            (true, true, true) => $f::<$law, true, true, true>,
        }
    };
}

impl Kernels {
    /// Chooses the kernels for a law and a set of effects (rolling and twisting need
    /// rotation; without rotation they are off); `plate_penalty`: plates use linear
    /// penalty springs instead of the particle law.
    pub fn choose(law: &ContactLaw, e: &Effects, plate_penalty: bool) -> Kernels {
        let (fr, ro, tw) = (
            e.friction,
            e.rolling_resistance && e.rotation,
            e.twisting_resistance && e.rotation,
        );
        let (sphere, plate): (Option<SphereKernel>, Option<PlateKernel>) = match law {
            ContactLaw::HertzMindlin(_) => (
                Some(pick_slots!(sphere_pass, HertzMindlin, fr, ro, tw)),
                Some(pick_slots!(plate_pass, HertzMindlin, fr, ro, tw)),
            ),
            ContactLaw::Linear(_) => (
                Some(pick_slots!(sphere_pass, LinearSpringDashpot, fr, ro, tw)),
                Some(pick_slots!(plate_pass, LinearSpringDashpot, fr, ro, tw)),
            ),
            ContactLaw::None => (None, None),
        };
        let plate = if plate_penalty && plate.is_some() {
            Some(pick_slots!(plate_pass, PlatePenalty, fr, ro, tw))
        } else {
            plate
        };
        let integrate: IntegrateKernel = match (
            e.rotation,
            e.local_damping.is_some(),
            e.viscous_damping_per_s.is_some(),
        ) {
            (false, false, false) => integrate::step::<false, false, false>,
            (false, false, true) => integrate::step::<false, false, true>,
            (false, true, false) => integrate::step::<false, true, false>,
            (false, true, true) => integrate::step::<false, true, true>,
            (true, false, false) => integrate::step::<true, false, false>,
            (true, false, true) => integrate::step::<true, false, true>,
            (true, true, false) => integrate::step::<true, true, false>,
            (true, true, true) => integrate::step::<true, true, true>,
        };
        let gather: GatherKernel = if e.gravity.is_some() {
            integrate::gather::<true>
        } else {
            integrate::gather::<false>
        };
        Kernels {
            sphere,
            plate: if e.plates { plate } else { None },
            integrate,
            gather,
        }
    }
}
