//! The world: model + state + bonds + contacts + plates + pair source, and the step.
//!
//! One step (model.md §1, design.md; [`step`]):
//! 1. bring the candidate pairs up to date if some particle or plate has moved more
//!    than half the skin since its Verlet reference: a partial refresh of the few
//!    particles that did, or a full rebuild (contact history is carried over);
//! 2. bond pass, sphere–sphere contact pass, sphere–plate pass (those the scene
//!    enables), each writing one result per pair;
//! 3. gather per particle (fixed order), damping, leapfrog integration; plates move;
//! 4. bonds that failed in this step are removed and logged.
//!
//! A world is [`WorldData`] (everything a checkpoint saves: constants, state, pair
//! lists and histories, bonds, plates, the run's law and effects) plus what is derived
//! from it in one place, [`World::assemble`]: the kernels with the law's pair
//! properties, the gather lists and the rapier pair source. Its fields are private:
//! the law and effects a world was built with cannot change under its kernels;
//! [`World::rebuild`] makes a new world when a run must simulate something else.
//!
//! Build a world with [`WorldBuilder`] ([`builder`]); energies are in [`energy`].

pub mod builder;
pub mod energy;
pub mod reading;
pub mod step;

pub use builder::{DEFAULT_SAFETY, ParticleSpec, TimeStep, WorldBuilder};
pub use energy::{Energies, EnergySums};
pub use reading::{PairForces, ParticleRow};

use crate::engine::bond::{BondGraph, ParallelBond, form};
use crate::engine::contact::{ContactModel, ContactStore, PlateContactStore, PlateView};
use crate::engine::effects::{Effects, PassCounters};
use crate::engine::kernels::Kernels;
use crate::engine::model::Model;
use crate::engine::pairs::{Candidates, PairSource, PairSourceKind};
use crate::engine::plates::Plate;
use crate::engine::sanity::{EnergyWatch, Sanity};
use crate::engine::state::{State, Vec3};
use crate::engine::timestep::{CriticalStep, StepInputs, critical_time_step};
use crate::error::{DembondError, Result};
use rapier3d::prelude::RigidBodyHandle;
use serde::{Deserialize, Serialize};
use std::num::NonZeroUsize;
use std::time::{Duration, Instant};

/// Wall time spent in each stage.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageTimers {
    /// Pair-list rebuilds and partial refreshes (rapier pipeline + history merge).
    pub pairs: Duration,
    /// Critical-step estimates at the rebuilds (the Lanczos iteration).
    pub critical_step: Duration,
    /// Bond pass.
    pub bonds: Duration,
    /// Contact passes (spheres and plates).
    pub contacts: Duration,
    /// Gathering the pair results per particle (and external loads).
    pub gather: Duration,
    /// Integration (and the plates' motion).
    pub integrate: Duration,
    /// Bond removal.
    pub failures: Duration,
}

/// How the pair list was brought up to date since the world was built or loaded
/// (not saved: a diagnostic, like the timers).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairListUpdates {
    /// Full rebuilds: every particle's Verlet reference reset, the critical step
    /// re-estimated.
    pub full: u64,
    /// Partial refreshes ([`World::set_partial_refresh`]).
    pub partial: u64,
    /// Particles the partial refreshes moved the reference of, in all.
    pub refreshed_particles: u64,
}

/// The updates of two worlds (a split rank's parts, or the ranks) together.
impl std::ops::Add for PairListUpdates {
    type Output = PairListUpdates;
    fn add(self, o: PairListUpdates) -> PairListUpdates {
        PairListUpdates {
            full: self.full + o.full,
            partial: self.partial + o.partial,
            refreshed_particles: self.refreshed_particles + o.refreshed_particles,
        }
    }
}

/// A partial refresh is taken when at most this fraction of the particles has used
/// half its allowance (half of half the skin); more, and the pair list is rebuilt.
pub const PARTIAL_REFRESH_MAX_FRACTION: f64 = 1.0 / 16.0;

/// Wall time per stage in seconds, as summaries report it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageSeconds {
    /// Pair-list rebuilds and partial refreshes (rapier).
    pub pairs: f64,
    /// Critical-step estimates at the rebuilds.
    #[serde(default)]
    pub critical_step: f64,
    /// Bond pass.
    pub bonds: f64,
    /// Contact passes.
    pub contacts: f64,
    /// Gathering the pair results per particle (summaries before it was timed apart
    /// counted it in `integrate`).
    #[serde(default)]
    pub gather: f64,
    /// Integration.
    pub integrate: f64,
    /// Bond removal.
    pub failures: f64,
}

impl StageTimers {
    /// The same in seconds.
    pub fn seconds(&self) -> StageSeconds {
        StageSeconds {
            pairs: self.pairs.as_secs_f64(),
            critical_step: self.critical_step.as_secs_f64(),
            bonds: self.bonds.as_secs_f64(),
            contacts: self.contacts.as_secs_f64(),
            gather: self.gather.as_secs_f64(),
            integrate: self.integrate.as_secs_f64(),
            failures: self.failures.as_secs_f64(),
        }
    }
}

/// Everything a world holds that is not derived: what a checkpoint saves, field for
/// field (the order is the checkpoint's wire order: changing it is a format change,
/// [`crate::engine::checkpoint::FORMAT_VERSION`]). Gather lists, kernels, pair
/// properties and the pair source are rebuilt from it by [`World::assemble`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct WorldData {
    pub(crate) model: Model,
    pub(crate) state: State,
    pub(crate) bonds: BondGraph,
    pub(crate) contacts: ContactStore,
    pub(crate) plate_contacts: PlateContactStore,
    pub(crate) plates: Vec<Plate>,
    pub(crate) law: ContactModel,
    pub(crate) effects: Effects,
    pub(crate) dt: f64,
    pub(crate) skin_m: f64,
    pub(crate) critical: CriticalStep,
    pub(crate) counters: PassCounters,
    pub(crate) reference: Vec<Vec3>,
    pub(crate) plate_reference: Vec<Vec3>,
    pub(crate) needs_rebuild: bool,
    pub(crate) plate_work_j: f64,
    pub(crate) reference_overlap: f64,
    pub(crate) external_force: Option<Vec<Vec3>>,
    pub(crate) external_torque: Option<Vec<Vec3>>,
}

impl WorldData {
    /// Hands the contact stores a new candidate list (histories carried over by pair)
    /// and counts the update; the caller sets the Verlet references.
    fn sync_pairs(&mut self, c: Candidates) {
        let n = self.model.len();
        self.contacts.sync(n, c.spheres);
        let plates = if self.effects.plates {
            c.plates
        } else {
            Vec::new()
        };
        self.plate_contacts.sync(n, plates);
        self.counters.pair_rebuilds += 1;
    }

    /// A pair source of `kind` over the particles and plates at their Verlet references
    /// (where the pair list last listed them): what a world made from this data lists
    /// with.
    pub(crate) fn source_at_reference(&self, kind: PairSourceKind) -> Box<dyn PairSource> {
        let views = self.plate_views_at_reference();
        kind.source(&self.reference, &self.model.radius, &views)
    }

    /// The plates as the passes see them, each at its Verlet reference (where the pair
    /// list last listed its pairs).
    pub(crate) fn plate_views_at_reference(&self) -> Vec<PlateView> {
        self.plates
            .iter()
            .zip(&self.plate_reference)
            .map(|(p, r)| PlateView {
                center: *r,
                ..p.view()
            })
            .collect()
    }
}

/// A DEM world.
pub struct World {
    data: WorldData,
    kernels: Kernels,
    source: Box<dyn PairSource>,
    timers: StageTimers,
    /// The sanity checks it runs ([`crate::engine::sanity`]); not part of the
    /// checkpoint: a loaded world runs the defaults until told otherwise.
    sanity: Sanity,
    watch: EnergyWatch,
    /// Particles with a prescribed motion (zero inverse mass), whose work on the rest
    /// the energy check counts.
    fixed: Vec<u32>,
    /// The step was set by `TimeStep::Unchecked`: above the critical step is asked for.
    dt_unchecked: bool,
    /// The allowed above-critical step has been warned about.
    warned_above_critical: bool,
    /// The state may have been set from outside since the last step's input check
    /// ([`World::state_mut`], or a world just assembled): the next step checks it.
    inputs_unchecked: bool,
    warnings: Vec<String>,
    /// What set the time step, as summaries report it.
    dt_rule: String,
    /// Whether a few fast particles refresh only their own pairs (the default).
    partial_refresh: bool,
    /// The kind of source this world lists with, for a world made again from its
    /// data. Kept, not read off `source`: a released part ([`World::release_pair_source`])
    /// holds a placeholder BVH source, and an embedding's BVH source is keyed by the
    /// host's handles, which a world made again could not have.
    pair_source: PairSourceKind,
    updates: PairListUpdates,
    /// The particles whose ended contacts this world counts (a split world's part:
    /// its owned ones); all where `None`.
    counted: Option<Vec<bool>>,
    /// Particles per block of a one-thread step's sweep; `None`: the passes whole
    /// ([`World::set_sweep`]). Not saved: it changes no bit.
    sweep_particles: Option<NonZeroUsize>,
    /// Whether the last step ran as a sweep ([`World::last_step_swept`]).
    swept: bool,
}

/// Particles per block of the sweep by default, as measured on the 161,100-particle
/// cylinder: blocks of 256 were slower, of 2,048 to 8,192 no faster
/// (docs/performance.md, twenty-second part).
pub const SWEEP_PARTICLES: usize = 1024;

/// The sweep's block from `DEMBOND_SWEEP`: `off`, or a particle count (the default,
/// [`SWEEP_PARTICLES`], where unset). A measurement's switch; both give the same bits.
pub(crate) fn sweep_from_env() -> std::result::Result<Option<NonZeroUsize>, crate::Problem> {
    match std::env::var("DEMBOND_SWEEP") {
        Err(_) => Ok(NonZeroUsize::new(SWEEP_PARTICLES)),
        Ok(v) if v == "off" => Ok(None),
        Ok(v) => match v.parse::<usize>().ok().and_then(NonZeroUsize::new) {
            Some(n) => Ok(Some(n)),
            None => Err(crate::Problem::new(
                "DEMBOND_SWEEP",
                &v,
                "must be off or a number of particles per block, such as 1024",
            )),
        },
    }
}

/// What a world runs by that is not in its data (so not in a checkpoint): its sanity
/// checks, how its time step was set, whether fast particles refresh only their own
/// pairs and which source lists them. A world made again from its data with these
/// runs as it did.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct RunSettings {
    sanity: Sanity,
    dt_unchecked: bool,
    warned_above_critical: bool,
    dt_rule: String,
    partial_refresh: bool,
    pair_source: PairSourceKind,
}

impl World {
    /// The one place a world is put together from its data: the kernels (with the
    /// law's pair properties) chosen from the law, effects, materials and plates, the
    /// bond graph's gather lists and handle lookups from the pair source's handles,
    /// the contact stores' gather lists from their pairs.
    pub(crate) fn assemble(mut data: WorldData, source: Box<dyn PairSource>) -> World {
        let n = data.model.len();
        data.bonds.attach(source.particle_handles());
        data.contacts.rebuild_lists(n);
        data.plate_contacts.rebuild_lists(n);
        let kernels = Kernels::choose(
            &data.law,
            &data.effects,
            &data.model.materials,
            &data.plates,
        );
        let fixed = (0..n as u32)
            .filter(|&k| data.model.inv_mass[k as usize] == 0.0)
            .collect();
        World {
            data,
            kernels,
            source,
            timers: StageTimers::default(),
            sanity: Sanity::default(),
            watch: EnergyWatch::default(),
            fixed,
            dt_unchecked: false,
            warned_above_critical: false,
            inputs_unchecked: true,
            warnings: Vec::new(),
            dt_rule: String::new(),
            partial_refresh: true,
            pair_source: PairSourceKind::default(),
            updates: PairListUpdates::default(),
            counted: None,
            sweep_particles: sweep_from_env().unwrap_or(NonZeroUsize::new(SWEEP_PARTICLES)),
            swept: false,
        }
    }

    /// A world made of `data` that runs as this one does: the same sanity checks,
    /// time-step rule and refresh setting (a distributed world's part after its
    /// particles moved between ranks, [`crate::dist`]). Its rapier pair source is made
    /// afresh at the Verlet references.
    pub(crate) fn respawn(&self, data: WorldData) -> World {
        World::made_of(data, self.run_settings())
    }

    /// [`World::respawn`] with a given pair source.
    pub(crate) fn respawn_with(&self, data: WorldData, source: Box<dyn PairSource>) -> World {
        World::made_with(data, source, self.run_settings())
    }

    /// Drops the pair source's state (rapier's bodies, colliders and broad phase), for a
    /// world that is about to be made again from its data and will not step: a split
    /// world's old part at a redistribution, which then holds only what its records
    /// are made of ([`crate::dist`]). Stepping it afterwards finds no candidate pairs.
    pub(crate) fn release_pair_source(&mut self) {
        self.source = Box::new(crate::engine::pairs::BvhPairSource::new(Vec::new()));
    }

    /// What this world runs by beyond its data ([`RunSettings`]).
    pub(crate) fn run_settings(&self) -> RunSettings {
        RunSettings {
            sanity: self.sanity.clone(),
            dt_unchecked: self.dt_unchecked,
            warned_above_critical: self.warned_above_critical,
            dt_rule: self.dt_rule.clone(),
            partial_refresh: self.partial_refresh,
            pair_source: self.pair_source,
        }
    }

    /// The world of `data` that runs by `settings`, its pair source (of the settings'
    /// kind) made at the Verlet references: [`World::respawn`] for a world this process
    /// does not hold (a split world's rank that never held the whole, [`crate::dist`]).
    pub(crate) fn made_of(data: WorldData, settings: RunSettings) -> World {
        let source = data.source_at_reference(settings.pair_source);
        World::made_with(data, source, settings)
    }

    /// [`World::made_of`] with a given pair source.
    fn made_with(data: WorldData, source: Box<dyn PairSource>, settings: RunSettings) -> World {
        let mut w = World::assemble(data, source);
        w.sanity = settings.sanity;
        w.dt_unchecked = settings.dt_unchecked;
        w.warned_above_critical = settings.warned_above_critical;
        w.dt_rule = settings.dt_rule;
        w.partial_refresh = settings.partial_refresh;
        w.pair_source = settings.pair_source;
        w
    }

    /// Counts ended contacts only where their first particle is marked in `counted`
    /// (one entry per particle; a split world's part marks the particles it owns).
    pub(crate) fn count_contacts_of(&mut self, counted: Option<Vec<bool>>) {
        debug_assert!(counted.as_ref().is_none_or(|c| c.len() == self.len()));
        self.counted = counted;
    }

    pub(crate) fn data_mut(&mut self) -> &mut WorldData {
        &mut self.data
    }

    /// The sanity checks this world runs.
    pub fn sanity(&self) -> &Sanity {
        &self.sanity
    }

    /// Sets the sanity checks (thresholds checked; nothing changes on a problem).
    pub fn set_sanity(&mut self, sanity: Sanity) -> Result<()> {
        let mut problems = Vec::new();
        sanity.validate("checks", &mut problems);
        if !problems.is_empty() {
            return Err(DembondError::Invalid(problems));
        }
        self.sanity = sanity;
        Ok(())
    }

    /// Every warning a run's summary carries: the checks allowed to pass
    /// ([`World::warnings`]), then under-resolved contacts
    /// ([`crate::engine::contact::ContactDurations::warning`]).
    pub fn summary_warnings(&self) -> Vec<String> {
        self.warnings
            .iter()
            .cloned()
            .chain(self.data.counters.contact_durations.warning())
            .collect()
    }

    /// What set the time step: the rule of [`World::set_time_step`], or the
    /// resolution target of [`World::resolve_contacts`].
    pub fn time_step_rule(&self) -> &str {
        &self.dt_rule
    }

    pub(crate) fn set_time_step_rule(&mut self, rule: String) {
        self.dt_rule = rule;
    }

    /// Warnings of checks that were allowed to pass (e.g. the time step above the
    /// critical step of contacts formed during the run), in the order they arose.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    pub(crate) fn data(&self) -> &WorldData {
        &self.data
    }

    /// Makes the world simulate another contact law and effects from its current state
    /// (positions, velocities, bonds with their loads, contact histories, plates): the
    /// explicit way to change what a run simulates; the kernels are chosen again and the
    /// pair lists rebuilt. The time step is kept; call
    /// [`World::set_time_step`] after if the change stiffens the model.
    pub fn rebuild(&mut self, law: ContactModel, effects: Effects) -> Result<()> {
        let mut problems = Vec::new();
        law.validate("contact", &mut problems);
        effects.validate("effects", &mut problems);
        if !problems.is_empty() {
            return Err(DembondError::Invalid(problems));
        }
        self.data.law = law;
        self.data.effects = effects;
        self.choose_kernels();
        self.rebuild_pairs();
        Ok(())
    }

    fn choose_kernels(&mut self) {
        self.kernels = Kernels::choose(
            &self.data.law,
            &self.data.effects,
            &self.data.model.materials,
            &self.data.plates,
        );
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.data.model.len()
    }

    /// Whether the world has no particle.
    pub fn is_empty(&self) -> bool {
        self.data.model.is_empty()
    }

    /// Rapier handle of each particle's body.
    pub fn handles(&self) -> &[RigidBodyHandle] {
        &self.data.bonds.handles
    }

    /// Constants per particle and the materials.
    pub fn model(&self) -> &Model {
        &self.data.model
    }

    /// The evolving state.
    pub fn state(&self) -> &State {
        &self.data.state
    }

    /// The evolving state, to set positions or velocities between steps (a
    /// non-finite value is refused by the next step, naming it).
    pub fn state_mut(&mut self) -> &mut State {
        self.inputs_unchecked = true;
        &mut self.data.state
    }

    /// The bond graph.
    pub fn bonds(&self) -> &crate::engine::bond::BondGraph {
        &self.data.bonds
    }

    /// Gives bond `bond` tensile strength σ̄c and shear strength τ̄c (Pa); the
    /// stiffnesses, and so the time step, are unchanged.
    pub fn set_bond_strengths(&mut self, bond: usize, tensile_pa: f64, shear_pa: f64) {
        let p = self.data.bonds.props()[bond].with_strengths(tensile_pa, shear_pa);
        self.data.bonds.set_props(bond, p);
    }

    /// Sphere–sphere candidate pairs, their histories and last results.
    pub fn contacts(&self) -> &ContactStore {
        &self.data.contacts
    }

    /// Sphere–plate candidate pairs, their histories and last results.
    pub fn plate_contacts(&self) -> &PlateContactStore {
        &self.data.plate_contacts
    }

    /// The plates.
    pub fn plates(&self) -> &[Plate] {
        &self.data.plates
    }

    /// Changes how plate `k` moves from the next step on (its velocity set from a
    /// `Velocity` motion, zero otherwise until a servo sets it): a test's stage change,
    /// e.g. a force-held plate that then moves at the loading rate.
    pub fn set_plate_motion(&mut self, k: usize, motion: crate::engine::plates::PlateMotion) {
        let p = &mut self.data.plates[k];
        p.motion = motion;
        p.velocity = match motion {
            crate::engine::plates::PlateMotion::Velocity(v) => Vec3::from(v),
            _ => Vec3::zeros(),
        };
    }

    /// The contact law the kernels were chosen for.
    pub fn law(&self) -> &ContactModel {
        &self.data.law
    }

    /// The effects the kernels were chosen for.
    pub fn effects(&self) -> &Effects {
        &self.data.effects
    }

    /// Time step (s).
    pub fn dt(&self) -> f64 {
        self.data.dt
    }

    /// Verlet skin (m).
    pub fn skin_m(&self) -> f64 {
        self.data.skin_m
    }

    /// The lowest critical step seen: at build, then at every pair-list rebuild.
    pub fn critical(&self) -> &CriticalStep {
        &self.data.critical
    }

    /// Items processed per pass since the world was built.
    pub fn counters(&self) -> &PassCounters {
        &self.data.counters
    }

    /// Wall time per stage since the world was built or loaded.
    pub fn timers(&self) -> &StageTimers {
        &self.timers
    }

    /// How the pair list was brought up to date since the world was built or loaded.
    pub fn pair_list_updates(&self) -> PairListUpdates {
        self.updates
    }

    /// Whether a pair list whose Verlet criterion is broken by a few particles is
    /// refreshed for those particles only (`true`, the default) or rebuilt whole.
    /// Either gives the same bits: see [`World::refresh_pairs`].
    pub fn set_partial_refresh(&mut self, on: bool) {
        self.partial_refresh = on;
    }

    /// Whether a step on one thread runs as a sweep, in blocks of `particles` (the
    /// default: [`SWEEP_PARTICLES`], or `DEMBOND_SWEEP`), or its passes whole, one
    /// after the other, as on several threads (`None`). A sweep computes a block's
    /// pairs, then gathers and moves its particles while their pairs' results are in
    /// the cache. Either gives the same bits; a world of several threads, a split
    /// world's part, or a bond graph out of order ([`crate::engine::bond::BondGraph::ordered`])
    /// runs the passes whole.
    pub fn set_sweep(&mut self, particles: Option<NonZeroUsize>) {
        self.sweep_particles = particles;
    }

    /// Whether the last step ran as a sweep ([`World::set_sweep`]).
    pub fn last_step_swept(&self) -> bool {
        self.swept
    }

    /// Sets the stage timers back to zero.
    pub fn reset_timers(&mut self) {
        self.timers = StageTimers::default();
    }

    /// Work done by the plates on the particles since the start (J).
    pub fn plate_work_j(&self) -> f64 {
        self.data.plate_work_j
    }

    /// External forces (N) and torques (N·m) per particle added after the gather
    /// (e.g. contacts with a host application's bodies, [`crate::embed`]); `None`
    /// (the default) costs nothing. Each list has one entry per particle: the next
    /// step refuses one of another length, naming it.
    pub fn set_external_loads(&mut self, force: Option<Vec<Vec3>>, torque: Option<Vec<Vec3>>) {
        self.inputs_unchecked = true;
        self.data.external_force = force;
        self.data.external_torque = torque;
    }

    /// The external forces per particle (N) added after the gather, if any.
    pub fn external_forces(&self) -> Option<&[Vec3]> {
        self.data.external_force.as_deref()
    }

    /// The external forces and torques, taken out of the world (left `None`).
    pub fn take_external_loads(&mut self) -> (Option<Vec<Vec3>>, Option<Vec<Vec3>>) {
        (
            self.data.external_force.take(),
            self.data.external_torque.take(),
        )
    }

    /// Sets the time step without checking it (the host coupling's substeps, which are
    /// never above the checked step).
    pub(crate) fn set_dt_unchecked(&mut self, dt: f64) {
        self.data.dt = dt;
    }

    /// Which kind of source lists this world's candidate pairs.
    pub fn pair_source(&self) -> PairSourceKind {
        self.pair_source
    }

    /// Lists the candidate pairs with a source of `kind` from now on (a loaded
    /// checkpoint's world, which comes with rapier's, run as its scene asks): the new
    /// source is made at the Verlet references, and the bond graph keyed by its
    /// handles. The pairs it lists are the old source's, so the bits do not change.
    pub fn use_pair_source(&mut self, kind: PairSourceKind) {
        if kind == self.pair_source {
            return;
        }
        let source = self.data.source_at_reference(kind);
        self.rekey(source);
        self.pair_source = kind;
    }

    /// Records the kind of the source a world was built with.
    pub(crate) fn set_pair_source_kind(&mut self, kind: PairSourceKind) {
        self.pair_source = kind;
    }

    /// Replaces the pair source by one listing the same particles under other handles
    /// (an embedding's host bodies): the bond graph is keyed by its handles from now on.
    pub(crate) fn rekey(&mut self, source: Box<dyn PairSource>) {
        self.data.bonds.attach(source.particle_handles());
        self.source = source;
    }

    /// The chosen kernels.
    pub(crate) fn kernels(&self) -> &Kernels {
        &self.kernels
    }

    fn apply_candidates(&mut self, c: Candidates) {
        self.data.sync_pairs(c);
        self.data
            .reference
            .copy_from_slice(&self.data.state.position);
        for (r, p) in self.data.plate_reference.iter_mut().zip(&self.data.plates) {
            *r = p.center;
        }
    }

    /// The critical time step of the world as it is now (bonds, candidate contacts).
    pub fn critical_time_step(&self) -> CriticalStep {
        let plates: Vec<PlateView> = self.data.plates.iter().map(|p| p.view()).collect();
        self.critical_time_step_to(crate::engine::timestep::lanczos::TOLERANCE, &plates, None)
    }

    /// The same to a Lanczos tolerance, with the plates' views already at hand;
    /// without the operator's estimate where the time step `skip_at_or_below_s` is
    /// under the Gershgorin bound (see [`StepInputs`]).
    fn critical_time_step_to(
        &self,
        tolerance: f64,
        plates: &[PlateView],
        skip_at_or_below_s: Option<f64>,
    ) -> CriticalStep {
        critical_time_step(&StepInputs {
            plates,
            model: &self.data.model,
            position: &self.data.state.position,
            bonds: &self.data.bonds,
            contacts: self.kernels.contacts.as_deref(),
            sphere_pairs: &self.data.contacts.pairs,
            plate_pairs: &self.data.plate_contacts.pairs,
            reference_overlap: self.data.reference_overlap,
            tolerance,
            skip_operator_at_or_below_s: skip_at_or_below_s,
        })
    }

    /// Sets the time step by a rule, from the critical step of the world as it is now;
    /// a fixed step above the critical one is refused (and nothing changes).
    pub fn set_time_step(&mut self, rule: TimeStep) -> Result<()> {
        let critical = self.critical_time_step();
        let dt = match rule {
            TimeStep::Auto { safety } => {
                if critical.critical_s.is_finite() {
                    safety * critical.critical_s
                } else {
                    return Err(DembondError::Other(
                        "no spring in the model: give a fixed time step".into(),
                    ));
                }
            }
            TimeStep::Fixed(dt) => {
                if dt > critical.critical_s {
                    return Err(DembondError::TimeStepTooLarge {
                        requested_s: dt,
                        critical_s: critical.critical_s,
                        particle: critical.particle,
                        limit: critical.limit.clone(),
                    });
                }
                dt
            }
            TimeStep::Unchecked(dt) => dt,
        };
        self.dt_unchecked = matches!(rule, TimeStep::Unchecked(_));
        self.dt_rule = match rule {
            TimeStep::Auto { safety } => format!("stability: {safety} × the critical step"),
            TimeStep::Fixed(_) => "fixed (checked against the critical step)".into(),
            TimeStep::Unchecked(_) => "unchecked (as given)".into(),
        };
        self.data.dt = dt;
        self.data.critical = critical;
        Ok(())
    }

    /// Forms parallel bonds by the MAXGAP rule among the current candidate pairs (the
    /// pair list is rebuilt first, with a skin of at least MAXGAP). Pairs already
    /// bonded are skipped. Returns the number of new bonds. The time step is not
    /// changed: call [`World::set_time_step`] after, since bonds stiffen the model.
    pub fn form_bonds(&mut self, params: &ParallelBond) -> usize {
        if self.data.skin_m < params.max_gap_m {
            self.data.skin_m = params.max_gap_m * 1.0001;
        }
        self.rebuild_pairs();
        let existing: std::collections::HashSet<[u32; 2]> =
            self.data.bonds.pairs.iter().copied().collect();
        let candidates: Vec<[u32; 2]> = self
            .contacts()
            .pairs
            .iter()
            .copied()
            .filter(|p| !existing.contains(p))
            .collect();
        let new = form::by_max_gap(
            params,
            &candidates,
            &self.data.state.position,
            &self.data.model.radius,
        );
        let n = new.len();
        self.data.bonds.add(new);
        if !self.data.effects.bonds {
            self.data.effects.bonds = true;
            self.choose_kernels();
        }
        n
    }

    /// Bonds particles `i` and `j` (whatever their gap) at their current distance,
    /// turning bonds on if they were off. The time step is not changed: call
    /// [`World::set_time_step`] after, since a bond stiffens the model.
    pub fn add_bond(&mut self, i: usize, j: usize, params: &ParallelBond) {
        self.add_bonds(&[[i, j]], params);
    }

    /// [`World::add_bond`] for each pair of `pairs`, at once.
    pub fn add_bonds(&mut self, pairs: &[[usize; 2]], params: &ParallelBond) {
        let s = &self.data.state;
        let r = &self.data.model.radius;
        let new = pairs
            .iter()
            .map(|&[i, j]| {
                let (i, j) = (i.min(j), i.max(j));
                let d0 = (s.position[j] - s.position[i]).norm();
                ([i as u32, j as u32], params.props(r[i], r[j], d0))
            })
            .collect();
        self.data.bonds.add(new);
        if !self.data.effects.bonds && !pairs.is_empty() {
            self.data.effects.bonds = true;
            self.choose_kernels();
        }
    }

    /// Rebuilds the candidate pairs now.
    pub fn rebuild_pairs(&mut self) {
        let t0 = Instant::now();
        let views: Vec<PlateView> = self.data.plates.iter().map(|p| p.view()).collect();
        let c = self.source.candidates(
            &self.data.state.position,
            &self.data.model.radius,
            &views,
            self.data.skin_m,
        );
        self.apply_candidates(c);
        let t1 = Instant::now();
        // Contacts that formed since the build can lower the critical step: keep the
        // lowest seen, so a run can tell (and report) when its step went above it.
        // Only a critical step below the step in use matters here, so the operator's
        // estimate is left out where the step is under the Gershgorin bound (a lower
        // bound of the critical step: nothing the estimate could find would be below
        // it). A step not yet set (0 before the build sets it) skips it too; the build
        // estimates afresh when it sets the step.
        let skip = (!self.dt_unchecked).then_some(self.data.dt);
        let critical = self.critical_time_step_to(
            crate::engine::timestep::lanczos::REBUILD_TOLERANCE,
            &views,
            skip,
        );
        if critical.critical_s < self.data.critical.critical_s {
            self.data.critical = critical;
        }
        self.data.needs_rebuild = false;
        self.updates.full += 1;
        self.timers.pairs += t1 - t0;
        self.timers.critical_step += t1.elapsed();
    }

    /// The particles a partial refresh would move the Verlet reference of: those that
    /// moved more than half their allowance (a quarter of the skin) since theirs, if
    /// partial refreshes are on, no plate moved more than half the skin since its
    /// reference, and they are at most [`PARTIAL_REFRESH_MAX_FRACTION`] of the
    /// particles. `None`: rebuild the whole list. A function of the saved state only,
    /// so a resumed run refreshes at the same steps, the same particles.
    fn refresh_set(&self) -> Option<Vec<u32>> {
        if !self.partial_refresh {
            return None;
        }
        let d = &self.data;
        let half = 0.5 * d.skin_m;
        if d.plates
            .iter()
            .zip(&d.plate_reference)
            .any(|(p, r)| (p.center - r).norm_squared() > half * half)
        {
            return None;
        }
        let most = (PARTIAL_REFRESH_MAX_FRACTION * d.model.len() as f64) as usize;
        let limit2 = 0.25 * half * half;
        let mut moved = Vec::new();
        for (k, (x, r)) in d.state.position.iter().zip(&d.reference).enumerate() {
            if (x - r).norm_squared() > limit2 {
                if moved.len() == most {
                    return None;
                }
                moved.push(k as u32);
            }
        }
        (!moved.is_empty()).then_some(moved)
    }

    /// A partial Verlet refresh: the particles `moved` take their current positions as
    /// their references and the pair list becomes every pair whose gap between the
    /// references is below the skin (the plates' references stay).
    ///
    /// Why the list stays valid: a pair left out has a gap of at least the skin s
    /// between its references, and each particle is within s/2 of its own (the
    /// rebuild criterion, per particle), so it cannot touch before the next refresh;
    /// a pair touching now is within s of its references and stays listed, with its
    /// history.
    ///
    /// Why the bits are the same as a full rebuild's: lists that hold every touching
    /// pair differ only in pairs that do not touch, whose history is zero in both (a
    /// contact's history is reset when it ends, and a new pair starts from zero) and
    /// whose results the gather skips; the touching pairs keep their relative order
    /// (pairs are sorted), so every particle's sum runs in the same order. The time
    /// step is fixed after the build. The critical step is re-estimated at the next
    /// full rebuild (the stiffest contact a particle may form is already in the
    /// estimate, [`crate::engine::timestep`]), at the latest when a plate has moved
    /// half the skin.
    fn refresh_pairs(&mut self, moved: &[u32]) {
        let t0 = Instant::now();
        let d = &mut self.data;
        for &k in moved {
            d.reference[k as usize] = d.state.position[k as usize];
        }
        let views = d.plate_views_at_reference();
        let c = self
            .source
            .refresh(moved, &d.reference, &d.model.radius, &views, d.skin_m);
        d.sync_pairs(c);
        d.needs_rebuild = false;
        self.updates.partial += 1;
        self.updates.refreshed_particles += moved.len() as u64;
        self.timers.pairs += t0.elapsed();
    }

    /// Brings the pair list up to date: a partial refresh where
    /// [`World::refresh_set`] allows one, else a full rebuild.
    pub(crate) fn update_pairs(&mut self) -> Result<()> {
        match self.refresh_set() {
            Some(moved) => self.refresh_pairs(&moved),
            None => {
                self.rebuild_pairs();
                self.check_critical_step()?;
            }
        }
        Ok(())
    }
}
