//! Bonds: the bond graph and its pass (model.md §3).
//!
//! Storage is dense (one entry per intact bond, arrays of particle indices, constant
//! properties and evolving loads; the loads, and a copy of the constants the pass
//! reads, in structure-of-arrays blocks of four, [`blocks`]); the public lookups are keyed by rapier
//! [`RigidBodyHandle`] pairs so a host application can ask which bonds a body has,
//! whether a pair is bonded and which bonds broke.
//!
//! A bond law implements [`BondLaw`] (its update from the relative motion, its
//! stresses and failure test, its strain energy and stiffness for the critical step);
//! the pass is generic over it and [`crate::engine::kernels`] picks the instance. A
//! law may bring a pass over whole blocks ([`BondLaw::block_pass`]; the parallel
//! bond's is [`lanes`]); without one the pass runs its scalar update bond by bond.
//!
//! Included: the graph, formation by the MAXGAP rule ([`form`]), the per-step pass
//! with failure detection, removal with a failure log. Not included: the law itself
//! ([`parallel`]).

pub mod blocks;
pub mod form;
pub mod lanes;
pub mod parallel;

use blocks::{LANES, LoadBlock, PropStore};

pub use parallel::{BondLoad, BondProps, BondStrength, FailureMode, stress_ratio};

use crate::engine::contact::PairForce;
use crate::engine::csr::Csr;
use crate::engine::state::Vec3;
use rapier3d::prelude::RigidBodyHandle;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// How the bond radius R̄ is chosen from the particle radii (thesis Fig. 2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum BondRadiusRule {
    /// R̄ = λ min(R_A, R_B) (the default, PFC's).
    Min,
    /// R̄ = λ (R_A + R_B) / 2.
    ArithmeticMean,
    /// R̄ = λ 2 R_A R_B / (R_A + R_B).
    HarmonicMean,
    /// R̄ = λ × this radius (m).
    User(f64),
}

impl BondRadiusRule {
    /// R̄ for radii `a`, `b` and multiplier `lambda`.
    pub fn radius(&self, a: f64, b: f64, lambda: f64) -> f64 {
        lambda
            * match *self {
                BondRadiusRule::Min => a.min(b),
                BondRadiusRule::ArithmeticMean => 0.5 * (a + b),
                BondRadiusRule::HarmonicMean => 2.0 * a * b / (a + b),
                BondRadiusRule::User(r) => r,
            }
    }
}

/// Parallel-bond parameters (LS-DYNA's *DEFINE_DE_BOND; thesis Table 13 as defaults).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ParallelBond {
    /// PBN, G_b (Pa): k̄n = G_b / (R_A + R_B). Thesis: 320 GPa.
    pub modulus_pa: f64,
    /// PBS, k̄s/k̄n. Thesis: 0.7.
    pub stiffness_ratio: f64,
    /// PBN_S, σ̄c (Pa). Thesis: 0.5 GPa.
    pub tensile_strength_pa: f64,
    /// PBS_S, τ̄c (Pa). Thesis: 0.25 GPa. With a friction angle it is the cohesion c̄,
    /// the shear strength at zero normal stress.
    pub shear_strength_pa: f64,
    /// β̄, the moment-contribution factor in both failure criteria (0–1): σ_max =
    /// F̄n/A + β̄|M̄s|R̄/I, τ_max = |F̄s|/A + β̄|M̄n|R̄/J (PFC 5's `pb_mcf`). Thesis (and
    /// LS-DYNA): 1.
    pub moment_factor: f64,
    /// φ̄ (degrees, 0 ≤ φ̄ < 90): the shear strength τ̄c = c̄ − σ tan φ̄ with σ = F̄n/A,
    /// tension positive (PFC 5's `pb_fa`). Thesis (and LS-DYNA): 0.
    pub friction_angle_deg: f64,
    /// SFA, λ: bond-radius multiplier. Thesis: 1.0.
    pub radius_multiplier: f64,
    /// Which radius λ multiplies.
    pub radius_rule: BondRadiusRule,
    /// MAXGAP, X̄ (m): pairs with gap ≤ X̄ at initialisation are bonded. Thesis: 0.01 mm.
    pub max_gap_m: f64,
}

impl Default for ParallelBond {
    fn default() -> Self {
        ParallelBond {
            modulus_pa: 320e9,
            stiffness_ratio: 0.7,
            tensile_strength_pa: 0.5e9,
            shear_strength_pa: 0.25e9,
            moment_factor: 1.0,
            friction_angle_deg: 0.0,
            radius_multiplier: 1.0,
            radius_rule: BondRadiusRule::Min,
            max_gap_m: 1e-5,
        }
    }
}

impl ParallelBond {
    /// Checks the parameters.
    pub fn validate(&self, path: &str, errors: &mut Vec<crate::Problem>) {
        crate::check_positive(errors, &format!("{path}.modulus_pa"), self.modulus_pa);
        crate::check_non_negative(
            errors,
            &format!("{path}.stiffness_ratio"),
            self.stiffness_ratio,
        );
        crate::check_positive(
            errors,
            &format!("{path}.tensile_strength_pa"),
            self.tensile_strength_pa,
        );
        crate::check_positive(
            errors,
            &format!("{path}.shear_strength_pa"),
            self.shear_strength_pa,
        );
        crate::check_positive(
            errors,
            &format!("{path}.radius_multiplier"),
            self.radius_multiplier,
        );
        crate::check_non_negative(errors, &format!("{path}.max_gap_m"), self.max_gap_m);
        crate::check_range(
            errors,
            &format!("{path}.moment_factor"),
            self.moment_factor,
            0.0,
            1.0,
        );
        if !(self.friction_angle_deg >= 0.0 && self.friction_angle_deg < 90.0) {
            errors.push(crate::Problem::new(
                format!("{path}.friction_angle_deg"),
                self.friction_angle_deg,
                "must be at least 0 and below 90 degrees",
            ));
        }
        if let BondRadiusRule::User(r) = self.radius_rule {
            crate::check_positive(errors, &format!("{path}.radius_rule.User"), r);
        }
    }

    /// Bond properties for particles of radii `ra`, `rb` at centre distance `d0`.
    pub fn props(&self, ra: f64, rb: f64, d0: f64) -> BondProps {
        BondProps::new(
            self.modulus_pa,
            self.stiffness_ratio,
            self.radius_rule.radius(ra, rb, self.radius_multiplier),
            ra + rb,
            d0,
            self.strength(),
        )
    }

    /// The strengths and factors every bond of these parameters gets.
    pub fn strength(&self) -> BondStrength {
        BondStrength {
            tensile_pa: self.tensile_strength_pa,
            cohesion_pa: self.shear_strength_pa,
            moment_factor: self.moment_factor,
            tan_friction: if self.friction_angle_deg == 0.0 {
                0.0
            } else {
                self.friction_angle_deg.to_radians().tan()
            },
        }
    }
}

/// A bond law: how one bond's load evolves and when it fails. The per-bond constants
/// are [`BondProps`] (stiffnesses, rest length, strengths), the evolving load
/// [`BondLoad`].
pub trait BondLaw: Send + Sync + 'static {
    /// Advances one bond by `dt`: updates its load and returns the force and torques
    /// and whether it fails under the new load.
    fn update(
        p: &BondProps,
        load: &mut BondLoad,
        ends: &parallel::BondEnds,
        dt: f64,
    ) -> parallel::BondUpdate;
    /// The largest tensile and shear stresses (Pa) of a bond under a load.
    fn stresses(p: &BondProps, load: &BondLoad) -> (f64, f64);
    /// The failure mode under a load, if the bond fails.
    fn failure(p: &BondProps, load: &BondLoad) -> Option<FailureMode>;
    /// Elastic energy stored in the bond (J).
    fn strain_energy(p: &BondProps, load: &BondLoad) -> f64;
    /// The bond's linear springs, as the critical step sees them.
    fn springs(p: &BondProps) -> crate::engine::timestep::Springs;
    /// The law's pass over whole blocks of bonds, if it has one; it must give the
    /// bits of [`BondLaw::update`] lane by lane. None: the pass calls `update` bond by
    /// bond.
    fn block_pass() -> Option<lanes::RunFn> {
        None
    }
}

impl BondLaw for ParallelBond {
    #[inline(always)]
    fn update(
        p: &BondProps,
        load: &mut BondLoad,
        ends: &parallel::BondEnds,
        dt: f64,
    ) -> parallel::BondUpdate {
        parallel::update(p, load, ends, dt)
    }
    fn stresses(p: &BondProps, load: &BondLoad) -> (f64, f64) {
        parallel::bond_stresses(p, load)
    }
    fn failure(p: &BondProps, load: &BondLoad) -> Option<FailureMode> {
        parallel::failure(p, load)
    }
    /// ½ (F̄n²/k̄nA + |F̄s|²/k̄sA + M̄n²/k̄sJ + |M̄s|²/k̄nI).
    fn strain_energy(p: &BondProps, l: &BondLoad) -> f64 {
        let safe_div = |a: f64, b: f64| if b == 0.0 { 0.0 } else { a / b };
        0.5 * (l.normal_force.powi(2) / p.kn_area
            + safe_div(l.shear_force.norm_squared(), p.ks_area)
            + safe_div(l.twist_moment.powi(2), p.ks_polar)
            + l.bend_moment.norm_squared() / p.kn_inertia)
    }
    /// Four bonds per instruction where the CPU allows ([`lanes`]).
    fn block_pass() -> Option<lanes::RunFn> {
        static CHOSEN: std::sync::OnceLock<lanes::RunFn> = std::sync::OnceLock::new();
        Some(*CHOSEN.get_or_init(lanes::chosen))
    }
    /// k̄n A, k̄s A, k̄n I (bending), k̄s J (twist).
    fn springs(p: &BondProps) -> crate::engine::timestep::Springs {
        crate::engine::timestep::Springs {
            normal_n_per_m: p.kn_area,
            shear_n_per_m: p.ks_area,
            bending_nm_per_rad: p.kn_inertia,
            twist_nm_per_rad: p.ks_polar,
        }
    }
}

/// Failures of `log` by mode, (tension, shear).
pub fn count_by_mode<'a>(log: impl IntoIterator<Item = &'a BondFailure>) -> (usize, usize) {
    let (mut t, mut s) = (0, 0);
    for f in log {
        match f.mode {
            FailureMode::Tension => t += 1,
            FailureMode::Shear => s += 1,
        }
    }
    (t, s)
}

/// A bond failure, as recorded.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondFailure {
    /// Step at which it failed.
    pub step: u64,
    /// Simulated time (s).
    pub time_s: f64,
    /// Contact point at failure (m).
    pub position: [f64; 3],
    /// Tensile or shear.
    pub mode: FailureMode,
    /// σ_max at failure (Pa).
    pub sigma_max_pa: f64,
    /// τ_max at failure (Pa).
    pub tau_max_pa: f64,
    /// The two particles (indices).
    pub particles: [u32; 2],
}

/// The bond graph: dense storage of intact bonds and the failure log. The gather
/// lists, handle lookups and the pass's blocks of constants are derived (not saved in
/// checkpoints, which hold one [`BondLoad`] per bond as before the blocks existed).
#[derive(Clone, Debug, Default)]
pub struct BondGraph {
    /// Particle index pairs (a < b).
    pub pairs: Vec<[u32; 2]>,
    /// Constant properties per bond (change them through [`BondGraph::set_props`],
    /// which keeps the pass's copy in step).
    props: Vec<BondProps>,
    /// Evolving loads, bond `b` in lane `b % LANES` of block `b / LANES`.
    loads: Vec<LoadBlock>,
    /// Number of loads (bonds) the blocks hold; checked against the pairs when a
    /// checkpoint is read.
    n_loads: usize,
    /// Result of the last pass per bond.
    pub out: Vec<PairForce>,
    /// Bonds that failed in the last pass (indices, ascending; empty between steps).
    failed: Vec<u32>,
    /// The last pass's failures, one mask per block (bit l: lane l).
    failed_mask: Vec<u8>,
    /// The constants the pass reads, in blocks, shared where every bond has the same
    /// (derived from `props`).
    prop_store: PropStore,
    /// Gather lists.
    pub csr: Csr,
    /// Whether every bond's first particle is below its second and the bonds come in
    /// order of their first particle (derived with the lists; [`BondGraph::ordered`]).
    ordered: bool,
    /// Bonds that broke, in order.
    pub broken: Vec<BondFailure>,
    /// Handle of each particle (for the public, handle-keyed API).
    pub handles: Vec<RigidBodyHandle>,
    index_of_handle: HashMap<RigidBodyHandle, u32>,
    n_particles: usize,
}

/// What a checkpoint holds of a graph, field for field as the graph held it before
/// its loads moved into blocks (so the format did not change).
#[derive(Serialize)]
struct GraphOut<'a> {
    pairs: &'a [[u32; 2]],
    props: &'a [BondProps],
    loads: LoadsOut<'a>,
    out: &'a [PairForce],
    broken: &'a [BondFailure],
}

struct LoadsOut<'a>(&'a BondGraph);

impl Serialize for LoadsOut<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq((0..self.0.n_loads).map(|b| self.0.load(b)))
    }
}

#[derive(Deserialize)]
struct GraphIn {
    pairs: Vec<[u32; 2]>,
    props: Vec<BondProps>,
    loads: Vec<BondLoad>,
    out: Vec<PairForce>,
    broken: Vec<BondFailure>,
}

impl Serialize for BondGraph {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        GraphOut {
            pairs: &self.pairs,
            props: &self.props,
            loads: LoadsOut(self),
            out: &self.out,
            broken: &self.broken,
        }
        .serialize(s)
    }
}

impl<'de> Deserialize<'de> for BondGraph {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let g = GraphIn::deserialize(d)?;
        Ok(BondGraph {
            pairs: g.pairs,
            prop_store: PropStore::of(&g.props),
            failed_mask: vec![0; blocks::blocks_for(g.props.len())],
            props: g.props,
            loads: blocks::load_blocks(&g.loads),
            n_loads: g.loads.len(),
            out: g.out,
            broken: g.broken,
            ..BondGraph::default()
        })
    }
}

impl BondGraph {
    /// An empty graph for `handles.len()` particles.
    pub fn new(handles: Vec<RigidBodyHandle>) -> Self {
        let mut g = BondGraph::default();
        g.attach(handles);
        g
    }

    /// Keys the graph by `handles` (one per particle) and rebuilds its gather lists.
    pub(crate) fn attach(&mut self, handles: Vec<RigidBodyHandle>) {
        self.index_of_handle = handles
            .iter()
            .enumerate()
            .map(|(k, h)| (*h, k as u32))
            .collect();
        self.n_particles = handles.len();
        self.handles = handles;
        self.rebuild_lists();
    }

    fn rebuild_lists(&mut self) {
        self.csr = Csr::build(
            self.n_particles,
            self.pairs.iter().map(|p| (p[0], Some(p[1]))),
        );
        self.ordered = self.pairs.iter().all(|p| p[0] < p[1])
            && self.pairs.windows(2).all(|w| w[0][0] <= w[1][0]);
    }

    /// Whether every bond's first particle is below its second and the bonds come in
    /// order of their first particle, as [`form`] makes them. A step may then run the
    /// bonds of the particles below a bound before the particles above it move
    /// (`World::step`'s sweep); bonds added later out of that order
    /// ([`BondGraph::add`]) turn it off.
    pub fn ordered(&self) -> bool {
        self.ordered
    }

    /// The number of bonds whose first particle is below `particle` (of an
    /// [`ordered`](BondGraph::ordered) graph: they come first).
    pub fn first_below(&self, particle: u32) -> usize {
        self.pairs.partition_point(|p| p[0] < particle)
    }

    /// Number of intact bonds.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether there is no intact bond.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// Adds bonds (pairs sorted a < b, with their properties) and rebuilds the lists.
    pub fn add(&mut self, bonds: Vec<([u32; 2], BondProps)>) {
        // Exactly the room they take: grown by doubling, the vectors kept up to
        // twice it (2 MB of a 10,000-particle cylinder's 25 MB peak).
        self.pairs.reserve_exact(bonds.len());
        self.props.reserve_exact(bonds.len());
        let blocks = (self.n_loads + bonds.len()).div_ceil(LANES);
        self.loads
            .reserve_exact(blocks.saturating_sub(self.loads.len()));
        for (p, props) in bonds {
            self.pairs.push(p);
            self.props.push(props);
            let b = self.n_loads;
            if b.is_multiple_of(LANES) {
                self.loads.push(LoadBlock::default());
            }
            self.loads[b / LANES].set(b % LANES, &BondLoad::default());
            self.n_loads += 1;
        }
        self.rebuild();
    }

    fn rebuild(&mut self) {
        self.out = vec![PairForce::default(); self.pairs.len()];
        self.failed.clear();
        self.prop_store = PropStore::of(&self.props);
        self.failed_mask = vec![0; self.prop_store.len()];
        self.rebuild_lists();
    }

    /// Constant properties per bond.
    pub fn props(&self) -> &[BondProps] {
        &self.props
    }

    /// Replaces bond `b`'s properties (the pass's copy with them).
    pub fn set_props(&mut self, b: usize, p: BondProps) {
        self.props[b] = p;
        let k = b / LANES;
        self.prop_store.refill(&self.props, k..k + 1);
    }

    /// The load of bond `b`.
    pub fn load(&self, b: usize) -> BondLoad {
        self.loads[b / LANES].get(b % LANES)
    }

    /// The load of every bond, in bond order.
    pub fn loads(&self) -> impl ExactSizeIterator<Item = BondLoad> + '_ {
        (0..self.n_loads).map(|b| self.load(b))
    }

    /// Sets bond `b`'s load (a test or a host application prestressing a bond).
    pub fn set_load(&mut self, b: usize, load: &BondLoad) {
        self.loads[b / LANES].set(b % LANES, load);
    }

    /// The number of props and loads held, for a checkpoint's consistency check.
    pub(crate) fn stored_lengths(&self) -> (usize, usize) {
        (self.props.len(), self.n_loads)
    }

    /// The bonds of the body `h`: the other body's handle and the bond index.
    pub fn bonds_of(&self, h: RigidBodyHandle) -> Vec<(RigidBodyHandle, usize)> {
        let Some(&k) = self.index_of_handle.get(&h) else {
            return Vec::new();
        };
        self.csr
            .of(k as usize)
            .iter()
            .map(|e| {
                let b = (e >> 1) as usize;
                let p = self.pairs[b];
                let other = if e & 1 == 0 { p[1] } else { p[0] };
                (self.handles[other as usize], b)
            })
            .collect()
    }

    /// Whether bodies `a` and `b` are bonded (intact bond).
    pub fn is_bonded(&self, a: RigidBodyHandle, b: RigidBodyHandle) -> bool {
        self.bonds_of(a).iter().any(|(o, _)| *o == b)
    }

    /// The failures, with the handles of both bodies.
    pub fn broken_with_handles(&self) -> Vec<(RigidBodyHandle, RigidBodyHandle, BondFailure)> {
        self.broken
            .iter()
            .map(|f| {
                (
                    self.handles[f.particles[0] as usize],
                    self.handles[f.particles[1] as usize],
                    *f,
                )
            })
            .collect()
    }

    /// Number of failures of each mode: (tension, shear).
    pub fn broken_counts(&self) -> (usize, usize) {
        count_by_mode(&self.broken)
    }

    /// The bond pass of law `B`: updates every bond, records failures (a failing bond
    /// applies no force from this step on). Returns the number of bonds processed.
    pub fn pass<B: BondLaw>(
        &mut self,
        position: &[Vec3],
        velocity: &[Vec3],
        angular_velocity: &[Vec3],
        radius: &[f64],
        dt: f64,
    ) -> u64 {
        let n = self.pass_blocks::<B>(
            0..self.prop_store.len(),
            position,
            velocity,
            angular_velocity,
            radius,
            dt,
        );
        self.collect_failed();
        n
    }

    /// The number of blocks of [`LANES`] bonds the pass runs over.
    pub fn blocks(&self) -> usize {
        self.prop_store.len()
    }

    /// [`BondGraph::pass`] over the blocks `blocks` only (a split world runs the bonds
    /// that need no ghost before its ghost update arrives, the rest after: each block
    /// is computed once, into its own slots, so the halves give the whole pass's bits).
    /// The failures are collected by [`BondGraph::collect_failed`] once every block
    /// has run. Returns the number of bonds processed.
    pub fn pass_blocks<B: BondLaw>(
        &mut self,
        blocks: std::ops::Range<usize>,
        position: &[Vec3],
        velocity: &[Vec3],
        angular_velocity: &[Vec3],
        radius: &[f64],
        dt: f64,
    ) -> u64 {
        let s = lanes::Particles {
            position,
            velocity,
            angular_velocity,
            radius,
        };
        let bonds = blocks.start * LANES..(blocks.end * LANES).min(self.pairs.len());
        let n = bonds.len() as u64;
        match B::block_pass() {
            Some(f) => lanes::pass(
                f,
                &self.pairs[bonds.clone()],
                self.prop_store.view().slice(blocks.clone()),
                &mut self.loads[blocks.clone()],
                &mut self.out[bonds],
                &mut self.failed_mask[blocks],
                s,
                dt,
            ),
            None => self.scalar_pass::<B>(blocks, s, dt),
        }
        n
    }

    /// The failing bonds of the last pass, from every block's mask: in index order
    /// whatever the thread count or the halves, so the failure log is too.
    pub fn collect_failed(&mut self) {
        self.failed.clear();
        for (k, &m) in self.failed_mask.iter().enumerate() {
            if m != 0 {
                for l in 0..LANES {
                    if m >> l & 1 == 1 {
                        self.failed.push((k * LANES + l) as u32);
                    }
                }
            }
        }
    }

    /// The pass of a law without a block pass: its scalar update, lane by lane, over
    /// the blocks `blocks`.
    fn scalar_pass<B: BondLaw>(
        &mut self,
        blocks: std::ops::Range<usize>,
        s: lanes::Particles,
        dt: f64,
    ) {
        let (pairs, props) = (&self.pairs, &self.props);
        let first = blocks.start;
        let bonds = blocks.start * LANES..(blocks.end * LANES).min(self.out.len());
        self.loads[blocks.clone()]
            .par_iter_mut()
            .zip(self.out[bonds].par_chunks_mut(LANES))
            .zip(self.failed_mask[blocks].par_iter_mut())
            .enumerate()
            .with_min_len(128)
            .for_each(|(k, ((block, out), mask))| {
                let k = first + k;
                *mask = 0;
                for (l, o) in out.iter_mut().enumerate() {
                    let b = k * LANES + l;
                    let [i, j] = pairs[b];
                    let (i, j) = (i as usize, j as usize);
                    let ends = parallel::BondEnds {
                        x: [s.position[i], s.position[j]],
                        v: [s.velocity[i], s.velocity[j]],
                        w: [s.angular_velocity[i], s.angular_velocity[j]],
                        r: [s.radius[i], s.radius[j]],
                    };
                    let mut load = block.get(l);
                    let u = B::update(&props[b], &mut load, &ends, dt);
                    block.set(l, &load);
                    if u.failing {
                        *o = PairForce::default();
                        *mask |= 1 << l;
                    } else {
                        *o = u.out;
                    }
                }
            });
    }

    /// Removes the bonds that failed in the last pass, logging them with their mode
    /// and stresses (from the load at failure) and the contact point. Returns how many.
    pub fn remove_failed(
        &mut self,
        step: u64,
        time_s: f64,
        position: &[Vec3],
        radius: &[f64],
    ) -> usize {
        if self.failed.is_empty() {
            return 0;
        }
        let failed = std::mem::take(&mut self.failed);
        for &b in &failed {
            let b = b as usize;
            let p = &self.props[b];
            let load = self.load(b);
            let (sigma, tau) = parallel::bond_stresses(p, &load);
            let mode = parallel::failure(p, &load).unwrap_or(FailureMode::Tension);
            let [i, j] = self.pairs[b];
            let (i, j) = (i as usize, j as usize);
            self.broken.push(BondFailure {
                step,
                time_s,
                position: failure_point(position[i], position[j], radius[i], radius[j]),
                mode,
                sigma_max_pa: sigma,
                tau_max_pa: tau,
                particles: self.pairs[b],
            });
        }
        // Everything before the first failed bond stays where it is; the rest moves
        // down over the gaps, in order (the gather's sums keep their order).
        let first = failed[0] as usize;
        let mut keep = first;
        let mut next = 0;
        for b in first..self.pairs.len() {
            if next < failed.len() && failed[next] as usize == b {
                next += 1;
                continue;
            }
            self.pairs[keep] = self.pairs[b];
            self.props[keep] = self.props[b];
            self.out[keep] = self.out[b];
            let load = self.load(b);
            self.set_load(keep, &load);
            keep += 1;
        }
        self.pairs.truncate(keep);
        self.props.truncate(keep);
        self.out.truncate(keep);
        let nb = blocks::blocks_for(keep);
        self.loads.truncate(nb);
        self.n_loads = keep;
        self.failed_mask.truncate(nb);
        self.prop_store.refill(&self.props, first / LANES..nb);
        self.rebuild_lists();
        failed.len()
    }

    /// Number of intact bonds of each particle.
    pub fn coordination(&self) -> Vec<u32> {
        (0..self.n_particles)
            .map(|k| self.csr.of(k).len() as u32)
            .collect()
    }
}

/// Where a failure is logged: on the line of centres, halfway across the gap between
/// the two spheres (at the end of the step it broke in).
pub(crate) fn failure_point(xi: Vec3, xj: Vec3, ri: f64, rj: f64) -> [f64; 3] {
    let n = (xj - xi).normalize();
    let d = (xj - xi).norm();
    let point = xi + n * (ri + 0.5 * (d - ri - rj));
    [point.x, point.y, point.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removal moves the bonds after the first failed one down in order, keeps their
    /// loads and last results, and leaves the pass's blocks as a fresh build from the
    /// remaining properties would be (the last block's spare lanes included).
    #[test]
    fn removal_keeps_order_loads_results_and_blocks() {
        let n = 12;
        let mut g = BondGraph::new(vec![RigidBodyHandle::invalid(); n]);
        let bond = ParallelBond::default();
        g.add(
            (0..11u32)
                .map(|b| {
                    (
                        [b, b + 1],
                        bond.props(1e-3, 1e-3 * (1.0 + b as f64 / 20.0), 2.1e-3),
                    )
                })
                .collect(),
        );
        for b in 0..11 {
            let load = BondLoad {
                normal_force: b as f64,
                shear_force: Vec3::new(1.0, 2.0, 3.0) * b as f64,
                twist_moment: -(b as f64),
                bend_moment: Vec3::new(0.5, 0.0, -1.0) * b as f64,
            };
            g.set_load(b, &load);
            g.out[b].force_j = Vec3::new(b as f64, 0.0, 0.0);
        }
        let x: Vec<Vec3> = (0..n)
            .map(|k| Vec3::new(2.1e-3 * k as f64, 0.0, 0.0))
            .collect();
        g.failed = vec![2, 7, 10];
        assert_eq!(g.remove_failed(1, 1e-6, &x, &[1e-3; 12]), 3);
        let kept = [0u32, 1, 3, 4, 5, 6, 8, 9];
        assert_eq!(g.len(), kept.len());
        for (k, &b) in kept.iter().enumerate() {
            assert_eq!(g.pairs[k], [b, b + 1]);
            assert_eq!(g.load(k).normal_force, b as f64);
            assert_eq!(g.load(k).bend_moment.z, -(b as f64));
            assert_eq!(g.out[k].force_j.x, b as f64);
        }
        assert_eq!(g.prop_store.expanded(), blocks::prop_blocks(&g.props));
        assert_eq!(g.failed_mask.len(), g.prop_store.len());
        assert_eq!(g.broken.len(), 3);
        assert_eq!(g.broken[1].particles, [7, 8]);
    }

    /// The graph says it is in order (first particle below the second, bonds by first
    /// particle) as the MAXGAP rule makes it, and through removals; a bond added out
    /// of that order says it is not, which keeps a step off the sweep.
    #[test]
    fn the_order_a_sweep_needs_is_tracked() {
        let bond = ParallelBond::default();
        let p = bond.props(1e-3, 1e-3, 2e-3);
        let mut g = BondGraph::new(vec![RigidBodyHandle::invalid(); 6]);
        g.add(vec![([0, 1], p), ([0, 2], p), ([1, 2], p), ([3, 4], p)]);
        assert!(g.ordered());
        assert_eq!(
            [0, 1, 2, 3, 4, 6].map(|k| g.first_below(k)),
            [0, 2, 3, 3, 4, 4]
        );
        let x = vec![Vec3::zeros(); 6];
        g.failed = vec![1];
        g.remove_failed(1, 1e-6, &x, &[1e-3; 6]);
        assert!(g.ordered());
        g.add(vec![([0, 5], p)]);
        assert!(!g.ordered(), "a bond of particle 0 after particle 3's");
        let mut h = BondGraph::new(vec![RigidBodyHandle::invalid(); 6]);
        h.add(vec![([2, 1], p)]);
        assert!(
            !h.ordered(),
            "a bond whose first particle is above its second"
        );
    }
}
