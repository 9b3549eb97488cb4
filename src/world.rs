//! The world: model + state + bonds + contacts + plates + pair source, and the step.
//!
//! One step (model.md §1, design.md):
//! 1. rebuild the candidate pairs if some particle or plate has moved more than half
//!    the skin since the last rebuild (contact history is carried over);
//! 2. bond pass, sphere–sphere contact pass, sphere–plate pass (those the scene
//!    enables), each writing one result per pair;
//! 3. gather per particle (fixed order), damping, leapfrog integration; plates move;
//! 4. bonds that failed in this step are removed and logged.
//!
//! Build a world with [`WorldBuilder`].

use crate::bond::{BondGraph, ParallelBond, form};
use crate::broadphase::{Candidates, PairSource, RapierPairSource};
use crate::contact::{
    ContactLaw, ContactStore, PairProps, ParticleView, PlateContactStore, PlateView,
};
use crate::effects::{Effects, Kernels, PassCounters};
use crate::error::{DembondError, Problem, Result};
use crate::integrate::{Damping, Motion};
use crate::model::{Material, Model};
use crate::plates::{Plate, gather_reactions};
use crate::state::{State, Vec3};
use crate::timestep::{CriticalStep, StepInputs, critical_time_step};
use rapier3d::prelude::RigidBodyHandle;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// How the time step is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TimeStep {
    /// A fraction of the critical step (the default: 0.5).
    Auto {
        /// Safety factor in (0, 1].
        safety: f64,
    },
    /// A given step (s); refused if above the critical step.
    Fixed(f64),
    /// A given step (s), not checked against the critical one (for stability studies;
    /// a blow-up is still caught as a non-finite state).
    Unchecked(f64),
}

impl Default for TimeStep {
    fn default() -> Self {
        TimeStep::Auto {
            safety: DEFAULT_SAFETY,
        }
    }
}

/// Default fraction of the critical step.
pub const DEFAULT_SAFETY: f64 = 0.5;

/// One particle to create.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleSpec {
    /// Centre (m).
    pub position: Vec3,
    /// Radius (m).
    pub radius: f64,
    /// Material index.
    pub material: u16,
    /// Initial velocity (m/s).
    pub velocity: Vec3,
    /// Initial angular velocity (rad/s).
    pub angular_velocity: Vec3,
    /// Kinematic: keeps its given velocity and angular velocity whatever the forces
    /// (a fixed particle when both are zero).
    pub fixed: bool,
}

impl ParticleSpec {
    /// A particle at rest.
    pub fn new(position: Vec3, radius: f64, material: u16) -> Self {
        ParticleSpec {
            position,
            radius,
            material,
            velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
            fixed: false,
        }
    }
}

/// Builds a [`World`], checking every input first.
#[derive(Clone, Debug)]
pub struct WorldBuilder {
    /// Materials (particles and plates).
    pub materials: Vec<Material>,
    /// Particles.
    pub particles: Vec<ParticleSpec>,
    /// Plates.
    pub plates: Vec<Plate>,
    /// Contact law between particles (and, with the plate's material, with plates).
    pub law: ContactLaw,
    /// Bond parameters (bonds form only if `effects.bonds`).
    pub bond: Option<ParallelBond>,
    /// Effects.
    pub effects: Effects,
    /// Time step rule.
    pub time_step: TimeStep,
    /// Verlet skin (m); `None`: 0.1 × the median radius (at least the bond MAXGAP).
    pub skin_m: Option<f64>,
    /// Largest initial overlap accepted, as a fraction of the smaller radius.
    pub max_initial_overlap: f64,
    /// Overlap at which Hertz contacts are linearised for the critical step, as a
    /// fraction of the smaller radius.
    pub reference_overlap: f64,
}

impl Default for WorldBuilder {
    fn default() -> Self {
        WorldBuilder {
            materials: Vec::new(),
            particles: Vec::new(),
            plates: Vec::new(),
            law: ContactLaw::default(),
            bond: None,
            effects: Effects::default(),
            time_step: TimeStep::default(),
            skin_m: None,
            max_initial_overlap: 0.02,
            reference_overlap: 0.05,
        }
    }
}

impl WorldBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a material, returning its index.
    pub fn material(&mut self, m: Material) -> u16 {
        self.materials.push(m);
        (self.materials.len() - 1) as u16
    }

    /// Adds a particle, returning its index.
    pub fn particle(&mut self, p: ParticleSpec) -> usize {
        self.particles.push(p);
        self.particles.len() - 1
    }

    /// Adds a plate, returning its index.
    pub fn plate(&mut self, p: Plate) -> usize {
        self.plates.push(p);
        self.plates.len() - 1
    }

    fn validate(&self) -> Vec<Problem> {
        let mut e = Vec::new();
        for (k, m) in self.materials.iter().enumerate() {
            m.validate(&format!("materials[{k}]"), &mut e);
        }
        let nm = self.materials.len();
        for (k, p) in self.particles.iter().enumerate() {
            let path = format!("particles[{k}]");
            crate::check_positive(&mut e, &format!("{path}.radius"), p.radius);
            for (name, v) in [
                ("position", &p.position),
                ("velocity", &p.velocity),
                ("angular_velocity", &p.angular_velocity),
            ] {
                for c in 0..3 {
                    if !v[c].is_finite() {
                        e.push(Problem::new(
                            format!("{path}.{name}[{c}]"),
                            v[c],
                            "must be finite",
                        ));
                    }
                }
            }
            if p.material as usize >= nm {
                e.push(Problem::new(
                    format!("{path}.material"),
                    p.material,
                    &format!("no such material ({nm} defined)"),
                ));
            }
        }
        for (k, p) in self.plates.iter().enumerate() {
            let path = format!("plates[{k}]");
            for c in 0..3 {
                if !(p.half_extents[c].is_finite() && p.half_extents[c] > 0.0) {
                    e.push(Problem::new(
                        format!("{path}.half_extents[{c}]"),
                        p.half_extents[c],
                        "must be a finite number > 0",
                    ));
                }
                if !p.center[c].is_finite() {
                    e.push(Problem::new(
                        format!("{path}.center[{c}]"),
                        p.center[c],
                        "must be finite",
                    ));
                }
            }
            if p.material as usize >= nm {
                e.push(Problem::new(
                    format!("{path}.material"),
                    p.material,
                    "no such material",
                ));
            }
            crate::check_non_negative(
                &mut e,
                &format!("{path}.contact.friction"),
                p.contact.friction,
            );
            crate::check_range(
                &mut e,
                &format!("{path}.contact.damping_ratio"),
                p.contact.damping_ratio,
                0.0,
                1.0,
            );
        }
        self.law.validate("contact", &mut e);
        if let Some(b) = &self.bond {
            b.validate("bond", &mut e);
        }
        self.effects.validate("effects", &mut e);
        match self.time_step {
            TimeStep::Auto { safety } => {
                if !(safety.is_finite() && safety > 0.0 && safety <= 1.0) {
                    e.push(Problem::new(
                        "time_step.Auto.safety",
                        safety,
                        "must be in (0, 1]",
                    ));
                }
            }
            TimeStep::Fixed(dt) => crate::check_positive(&mut e, "time_step.Fixed", dt),
            TimeStep::Unchecked(dt) => crate::check_positive(&mut e, "time_step.Unchecked", dt),
        }
        if let Some(s) = self.skin_m {
            crate::check_positive(&mut e, "skin_m", s);
        }
        e
    }

    /// Checks everything, creates rapier bodies, finds the first pairs, forms bonds and
    /// fixes the time step. Nothing is built if any input is wrong: every problem is
    /// listed.
    pub fn build(self) -> Result<World> {
        let plate_views: Vec<PlateView> = self.plates.iter().map(|p| p.view()).collect();
        let positions: Vec<Vec3> = self.particles.iter().map(|p| p.position).collect();
        let radii: Vec<f64> = self.particles.iter().map(|p| p.radius).collect();
        // Validated before rapier sees anything (a NaN or negative radius never
        // reaches it): `build_with_source` checks again, at no cost worth counting.
        let problems = self.validate();
        if !problems.is_empty() {
            return Err(DembondError::Invalid(problems));
        }
        let source = RapierPairSource::new(&positions, &radii, &plate_views);
        self.build_with_source(Box::new(source))
    }

    /// Like [`WorldBuilder::build`] with another pair source.
    pub fn build_with_source(self, source: Box<dyn PairSource>) -> Result<World> {
        let problems = self.validate();
        if !problems.is_empty() {
            return Err(DembondError::Invalid(problems));
        }
        let mut model = Model {
            materials: self.materials.clone(),
            ..Default::default()
        };
        let mut state = State::default();
        for p in &self.particles {
            model.push_particle(p.radius, p.material, p.fixed);
            state.push_particle(p.position, p.velocity, p.angular_velocity);
        }
        Self::finish(self, model, state, source)
    }

    fn finish(
        b: WorldBuilder,
        model: Model,
        state: State,
        mut source: Box<dyn PairSource>,
    ) -> Result<World> {
        let n = model.len();
        let nm = model.materials.len();
        let mut radii: Vec<f64> = model.radius.clone();
        radii.sort_by(f64::total_cmp);
        let median = radii.get(n / 2).copied().unwrap_or(1e-3);
        let max_gap = b
            .bond
            .map_or(0.0, |p| if b.effects.bonds { p.max_gap_m } else { 0.0 });
        let skin = b.skin_m.unwrap_or(0.1 * median).max(max_gap * 1.0001);
        let plate_views: Vec<PlateView> = b.plates.iter().map(|p| p.view()).collect();
        let cands = source.candidates(&state.position, &model.radius, &plate_views, skin);

        // Initial overlaps.
        let mut problems = Vec::new();
        for &[i, j] in &cands.spheres {
            let (i, j) = (i as usize, j as usize);
            let d = (state.position[j] - state.position[i]).norm();
            let overlap = model.radius[i] + model.radius[j] - d;
            let rmin = model.radius[i].min(model.radius[j]);
            if overlap > b.max_initial_overlap * rmin {
                problems.push(Problem::new(
                    format!("particles[{i}]/particles[{j}]"),
                    format!("overlap {overlap:e} m"),
                    &format!(
                        "initial overlap above {} of the smaller radius",
                        b.max_initial_overlap
                    ),
                ));
                if problems.len() >= 20 {
                    break;
                }
            }
        }
        if !problems.is_empty() {
            return Err(DembondError::Invalid(problems));
        }

        let handles = source.particle_handles();
        let mut bonds = BondGraph::new(handles);
        if b.effects.bonds
            && let Some(params) = &b.bond
        {
            bonds.add(form::by_max_gap(
                params,
                &cands.spheres,
                &state.position,
                &model.radius,
            ));
        }
        let mut sphere_props = vec![PairProps::default(); nm * nm];
        for a in 0..nm {
            for c in 0..nm {
                sphere_props[a * nm + c] =
                    PairProps::new(&b.law, &model.materials[a], &model.materials[c], None);
            }
        }
        let np = b.plates.len();
        let mut plate_props = vec![PairProps::default(); nm * np];
        for a in 0..nm {
            for (k, p) in b.plates.iter().enumerate() {
                plate_props[a * np + k] = PairProps::new(
                    &b.law,
                    &model.materials[a],
                    &model.materials[p.material as usize],
                    Some(&p.contact),
                );
            }
        }
        let penalty = b.plates.iter().any(|p| {
            matches!(
                p.contact.stiffness,
                crate::contact::PlateStiffness::Linear { .. }
            )
        });
        let kernels = Kernels::choose(&b.law, &b.effects, penalty);
        let mut w = World {
            reference: state.position.clone(),
            plate_reference: b.plates.iter().map(|p| p.center).collect(),
            model,
            state,
            bonds,
            contacts: ContactStore::default(),
            plate_contacts: PlateContactStore::default(),
            plates: b.plates,
            law: b.law,
            effects: b.effects,
            dt: f64::NAN,
            skin_m: skin,
            critical: CriticalStep {
                critical_s: f64::NAN,
                particle: 0,
                limit: String::new(),
            },
            reference_overlap: b.reference_overlap,
            counters: PassCounters::default(),
            timers: StageTimers::default(),
            source,
            kernels,
            sphere_props,
            plate_props,
            needs_rebuild: false,
            plate_work_j: 0.0,
            external_force: None,
            external_torque: None,
        };
        w.apply_candidates(cands);
        w.set_time_step(b.time_step)?;
        Ok(w)
    }
}

/// Wall time spent in each stage.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct StageTimers {
    /// Pair-list rebuilds (rapier pipeline + history merge).
    pub pairs: Duration,
    /// Bond pass.
    pub bonds: Duration,
    /// Contact passes (spheres and plates).
    pub contacts: Duration,
    /// Gather and integration.
    pub integrate: Duration,
    /// Bond removal.
    pub failures: Duration,
}

/// Energies of the system (J).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Energies {
    /// Translational kinetic energy ½ m v².
    pub kinetic_translation_j: f64,
    /// Rotational kinetic energy ½ I ω².
    pub kinetic_rotation_j: f64,
    /// Elastic energy stored in the bonds.
    pub bond_strain_j: f64,
    /// Elastic energy of Hertz/linear normal springs of touching pairs.
    pub contact_strain_j: f64,
    /// Gravitational potential −m g·x (relative to the origin).
    pub gravity_potential_j: f64,
    /// Work done by the plates on the particles since the start.
    pub plate_work_j: f64,
}

impl Energies {
    /// Kinetic energy, translation + rotation.
    pub fn kinetic_j(&self) -> f64 {
        self.kinetic_translation_j + self.kinetic_rotation_j
    }
}

/// A DEM world.
pub struct World {
    /// Constants.
    pub model: Model,
    /// Evolving state.
    pub state: State,
    /// The bond graph.
    pub bonds: BondGraph,
    /// Sphere–sphere contacts.
    pub contacts: ContactStore,
    /// Sphere–plate contacts.
    pub plate_contacts: PlateContactStore,
    /// Plates.
    pub plates: Vec<Plate>,
    /// The contact law.
    pub law: ContactLaw,
    /// The effects.
    pub effects: Effects,
    /// Time step (s).
    pub dt: f64,
    /// Verlet skin (m).
    pub skin_m: f64,
    /// The lowest critical step seen: at build, then at every pair-list rebuild.
    pub critical: CriticalStep,
    /// Items processed per pass.
    pub counters: PassCounters,
    /// Wall time per stage.
    pub timers: StageTimers,
    pub(crate) source: Box<dyn PairSource>,
    pub(crate) kernels: Kernels,
    pub(crate) sphere_props: Vec<PairProps>,
    pub(crate) plate_props: Vec<PairProps>,
    pub(crate) reference: Vec<Vec3>,
    pub(crate) plate_reference: Vec<Vec3>,
    pub(crate) needs_rebuild: bool,
    pub(crate) plate_work_j: f64,
    pub(crate) reference_overlap: f64,
    /// Optional external force (N) added to each particle's force after the gather
    /// (e.g. contacts with a host application's bodies, [`crate::embed`]); `None`
    /// costs nothing.
    pub external_force: Option<Vec<Vec3>>,
    /// Optional external torque (N·m) per particle, as `external_force`.
    pub external_torque: Option<Vec<Vec3>>,
}

impl World {
    /// Number of particles.
    pub fn len(&self) -> usize {
        self.model.len()
    }

    /// Whether the world has no particle.
    pub fn is_empty(&self) -> bool {
        self.model.is_empty()
    }

    /// Rapier handle of each particle's body.
    pub fn handles(&self) -> &[RigidBodyHandle] {
        &self.bonds.handles
    }

    fn apply_candidates(&mut self, c: Candidates) {
        let n = self.model.len();
        self.contacts.sync(n, c.spheres);
        self.plate_contacts.sync(
            n,
            if self.effects.plates {
                c.plates
            } else {
                Vec::new()
            },
        );
        self.reference.copy_from_slice(&self.state.position);
        for (r, p) in self.plate_reference.iter_mut().zip(&self.plates) {
            *r = p.center;
        }
        self.counters.pair_rebuilds += 1;
    }

    /// The critical time step of the world as it is now (bonds, candidate contacts).
    pub fn critical_time_step(&self) -> CriticalStep {
        critical_time_step(&StepInputs {
            model: &self.model,
            position: &self.state.position,
            bonds: &self.bonds,
            law: &self.law,
            sphere_props: &self.sphere_props,
            n_materials: self.model.materials.len(),
            sphere_pairs: &self.contacts.pairs,
            plate_pairs: &self.plate_contacts.pairs,
            plate_props: &self.plate_props,
            n_plates: self.plates.len(),
            reference_overlap: self.reference_overlap,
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
        self.dt = dt;
        self.critical = critical;
        Ok(())
    }

    /// Forms parallel bonds by the MAXGAP rule among the current candidate pairs (the
    /// pair list is rebuilt first, with a skin of at least MAXGAP). Pairs already
    /// bonded are skipped. Returns the number of new bonds. The time step is not
    /// changed: call [`World::set_time_step`] after, since bonds stiffen the model.
    pub fn form_bonds(&mut self, params: &ParallelBond) -> usize {
        if self.skin_m < params.max_gap_m {
            self.skin_m = params.max_gap_m * 1.0001;
        }
        self.rebuild_pairs();
        let existing: std::collections::HashSet<[u32; 2]> =
            self.bonds.pairs.iter().copied().collect();
        let candidates: Vec<[u32; 2]> = self
            .contacts
            .pairs
            .iter()
            .copied()
            .filter(|p| !existing.contains(p))
            .collect();
        let new = form::by_max_gap(
            params,
            &candidates,
            &self.state.position,
            &self.model.radius,
        );
        let n = new.len();
        self.bonds.add(new);
        self.effects.bonds = true;
        n
    }

    /// Rebuilds the candidate pairs now.
    pub fn rebuild_pairs(&mut self) {
        let t0 = Instant::now();
        let views: Vec<PlateView> = self.plates.iter().map(|p| p.view()).collect();
        let c = self.source.candidates(
            &self.state.position,
            &self.model.radius,
            &views,
            self.skin_m,
        );
        self.apply_candidates(c);
        // Contacts that formed since the build can lower the critical step: keep the
        // lowest seen, so a run can tell (and report) when its step went above it.
        let critical = self.critical_time_step();
        if critical.critical_s < self.critical.critical_s {
            self.critical = critical;
        }
        self.needs_rebuild = false;
        self.timers.pairs += t0.elapsed();
    }

    /// Advances the world by one time step.
    pub fn step(&mut self) -> Result<()> {
        self.check_inputs()?;
        if self.needs_rebuild {
            self.rebuild_pairs();
        }
        let dt = self.dt;
        let t0 = Instant::now();
        if self.effects.bonds && !self.bonds.is_empty() {
            self.counters.bonds += self.bonds.pass(
                &self.state.position,
                &self.state.velocity,
                &self.state.angular_velocity,
                &self.model.radius,
                dt,
            );
        }
        let t1 = Instant::now();
        let pv = ParticleView {
            radius: &self.model.radius,
            mass: &self.model.mass,
            inertia: &self.model.inertia,
            material: &self.model.material,
            position: &self.state.position,
            velocity: &self.state.velocity,
            angular_velocity: &self.state.angular_velocity,
        };
        let mut slot_items = 0;
        if let Some(k) = self.kernels.sphere {
            let c = &mut self.contacts;
            let n = k(
                &pv,
                &c.pairs,
                &mut c.history,
                &mut c.out,
                &self.sphere_props,
                self.model.materials.len(),
                dt,
            );
            self.counters.contacts += n;
            slot_items += n;
        }
        if let Some(k) = self.kernels.plate {
            let views: Vec<PlateView> = self.plates.iter().map(|p| p.view()).collect();
            let c = &mut self.plate_contacts;
            let n = k(
                &pv,
                &views,
                &c.pairs,
                &mut c.history,
                &mut c.out,
                &self.plate_props,
                dt,
            );
            self.counters.plate_contacts += n;
            slot_items += n;
            gather_reactions(&mut self.plates, &c.pairs, &c.out);
        }
        if self.effects.friction {
            self.counters.friction += slot_items;
        }
        if self.effects.rotation {
            if self.effects.rolling_resistance {
                self.counters.rolling += slot_items;
            }
            if self.effects.twisting_resistance {
                self.counters.twisting += slot_items;
            }
        }
        let t2 = Instant::now();
        let g = self.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
        let mut lists: Vec<(&crate::csr::Csr, &[crate::contact::PairForce])> =
            Vec::with_capacity(2);
        if self.effects.bonds && !self.bonds.is_empty() {
            lists.push((&self.bonds.csr, &self.bonds.out));
        }
        if self.kernels.sphere.is_some() {
            lists.push((&self.contacts.csr, &self.contacts.out));
        }
        let plate_list = self
            .kernels
            .plate
            .map(|_| (&self.plate_contacts.csr, &self.plate_contacts.out[..]));
        let n = (self.kernels.gather)(
            &mut self.state.force,
            &mut self.state.torque,
            &self.model.mass,
            g,
            &lists,
            plate_list,
        );
        self.counters.gather += n;
        if let Some(ext) = &self.external_force {
            for (f, e) in self.state.force.iter_mut().zip(ext) {
                *f += e;
            }
        }
        if let Some(ext) = &self.external_torque {
            for (t, e) in self.state.torque.iter_mut().zip(ext) {
                *t += e;
            }
        }
        if self.effects.gravity.is_some() {
            self.counters.gravity += n;
        }
        let damping = Damping {
            local: self.effects.local_damping.unwrap_or(0.0),
            viscous_per_s: self.effects.viscous_damping_per_s.unwrap_or(0.0),
        };
        let max_d2 = (self.kernels.integrate)(
            Motion {
                position: &mut self.state.position,
                velocity: &mut self.state.velocity,
                angular_velocity: &mut self.state.angular_velocity,
                orientation: &mut self.state.orientation,
            },
            &self.state.force,
            &self.state.torque,
            &self.model.inv_mass,
            &self.model.inv_inertia,
            &self.reference,
            damping,
            dt,
        );
        self.counters.integrate += n;
        if self.effects.rotation {
            self.counters.rotation += n;
        }
        if self.effects.local_damping.is_some() {
            self.counters.local_damping += n;
        }
        if self.effects.viscous_damping_per_s.is_some() {
            self.counters.viscous_damping += n;
        }
        let mut plate_moved2: f64 = 0.0;
        for (p, r) in self.plates.iter_mut().zip(&self.plate_reference) {
            let before = p.center;
            p.advance(dt);
            self.plate_work_j -= p.reaction.dot(&(p.center - before));
            plate_moved2 = plate_moved2.max((p.center - r).norm_squared());
        }
        let t3 = Instant::now();
        self.state.step += 1;
        self.state.time_s += dt;
        if self.effects.bonds {
            self.bonds.remove_failed(
                self.state.step,
                self.state.time_s,
                &self.state.position,
                &self.model.radius,
            );
        }
        let t4 = Instant::now();
        self.timers.bonds += t1 - t0;
        self.timers.contacts += t2 - t1;
        self.timers.integrate += t3 - t2;
        self.timers.failures += t4 - t3;
        if !max_d2.is_finite() {
            return Err(self.non_finite());
        }
        let half = 0.5 * self.skin_m;
        self.needs_rebuild = max_d2 > half * half || plate_moved2 > half * half;
        Ok(())
    }

    /// Runs `n` steps.
    pub fn run(&mut self, n: u64) -> Result<()> {
        for _ in 0..n {
            self.step()?;
        }
        Ok(())
    }

    /// Refuses to step from a non-finite position, velocity or angular velocity (one
    /// set between steps: the state is public). Checked before the passes, so the
    /// error names the particle and quantity it was set on, at the step that would
    /// have run, rather than a neighbour it spread to through a bond or contact.
    /// One multiply-add per component: `c × 0` is NaN only for a non-finite `c`.
    fn check_inputs(&self) -> Result<()> {
        let s = &self.state;
        let mut acc = 0.0f64;
        for ((x, v), w) in s.position.iter().zip(&s.velocity).zip(&s.angular_velocity) {
            acc += (x.x + x.y + x.z + v.x + v.y + v.z + w.x + w.y + w.z) * 0.0;
        }
        if acc == 0.0 {
            return Ok(());
        }
        for k in 0..s.len() {
            for (q, v) in [
                ("position", s.position[k]),
                ("velocity", s.velocity[k]),
                ("angular velocity", s.angular_velocity[k]),
            ] {
                if !v.iter().all(|c| c.is_finite()) {
                    return Err(DembondError::NonFinite {
                        quantity: q,
                        particle: k,
                        step: s.step + 1,
                        time_s: s.time_s,
                        value: format!("[{}, {}, {}]", v.x, v.y, v.z),
                    });
                }
            }
        }
        // Finite values whose sum overflowed: nothing to refuse.
        Ok(())
    }

    fn non_finite(&self) -> DembondError {
        let s = &self.state;
        for k in 0..s.len() {
            for (q, v) in [
                ("position", s.position[k]),
                ("velocity", s.velocity[k]),
                ("angular velocity", s.angular_velocity[k]),
                ("force", s.force[k]),
                ("torque", s.torque[k]),
            ] {
                if !v.iter().all(|c| c.is_finite()) {
                    return DembondError::NonFinite {
                        quantity: q,
                        particle: k,
                        step: s.step,
                        time_s: s.time_s,
                        value: format!("[{}, {}, {}]", v.x, v.y, v.z),
                    };
                }
            }
        }
        // Finite but so large that the displacement since the last pair-list rebuild
        // overflows when squared (|x| > 1e154 m): a blow-up all the same.
        for k in 0..s.len() {
            let d = s.position[k] - self.reference[k];
            if !d.norm_squared().is_finite() {
                return DembondError::NonFinite {
                    quantity: "squared displacement",
                    particle: k,
                    step: s.step,
                    time_s: s.time_s,
                    value: format!("[{:e}, {:e}, {:e}]", d.x, d.y, d.z),
                };
            }
        }
        DembondError::Other("non-finite state".into())
    }

    /// Energies, summed in particle and pair order (deterministic).
    pub fn energies(&self) -> Energies {
        let m = &self.model;
        let s = &self.state;
        let mut e = Energies {
            plate_work_j: self.plate_work_j,
            ..Default::default()
        };
        let g = self.effects.gravity.map_or(Vec3::zeros(), Vec3::from);
        for k in 0..m.len() {
            if m.inv_mass[k] == 0.0 {
                continue;
            }
            e.kinetic_translation_j += 0.5 * m.mass[k] * s.velocity[k].norm_squared();
            e.kinetic_rotation_j += 0.5 * m.inertia[k] * s.angular_velocity[k].norm_squared();
            e.gravity_potential_j -= m.mass[k] * g.dot(&s.position[k]);
        }
        if self.effects.bonds {
            for (p, l) in self.bonds.props.iter().zip(&self.bonds.loads) {
                e.bond_strain_j += 0.5
                    * (l.normal_force.powi(2) / p.kn_area
                        + safe_div(l.shear_force.norm_squared(), p.ks_area)
                        + safe_div(l.twist_moment.powi(2), p.ks_polar)
                        + l.bend_moment.norm_squared() / p.kn_inertia);
            }
        }
        e.contact_strain_j = self.contact_strain_energy();
        e
    }

    fn contact_strain_energy(&self) -> f64 {
        let m = &self.model;
        let s = &self.state;
        let nm = m.materials.len();
        let mut total = 0.0;
        let spring_energy = |p: &PairProps, delta: f64, r_star: f64, r1: f64, r2: f64| match self
            .law
        {
            ContactLaw::HertzMindlin(_) => {
                0.4 * 2.0 * p.e_star * (r_star * delta).sqrt() * delta * delta * (2.0 / 3.0) * 1.5
            }
            ContactLaw::Linear(_) => {
                0.5 * crate::contact::linear::normal_stiffness(p, r1, r2) * delta * delta
            }
            ContactLaw::None => 0.0,
        };
        if self.kernels.sphere.is_some() {
            for &[i, j] in &self.contacts.pairs {
                let (i, j) = (i as usize, j as usize);
                let d = (s.position[j] - s.position[i]).norm();
                let delta = m.radius[i] + m.radius[j] - d;
                if delta > 0.0 {
                    let p =
                        &self.sphere_props[m.material[i] as usize * nm + m.material[j] as usize];
                    let r_star = m.radius[i] * m.radius[j] / (m.radius[i] + m.radius[j]);
                    total += spring_energy(p, delta, r_star, m.radius[i], m.radius[j]);
                }
            }
        }
        if self.kernels.plate.is_some() {
            let np = self.plates.len();
            for &[i, k] in &self.plate_contacts.pairs {
                let i = i as usize;
                let (_, dist) =
                    crate::contact::sphere_box(&s.position[i], &self.plates[k as usize].view());
                let delta = m.radius[i] - dist;
                if delta > 0.0 {
                    let p = &self.plate_props[m.material[i] as usize * np + k as usize];
                    total += if p.penalty[0] > 0.0 {
                        0.5 * p.penalty[0] * delta * delta
                    } else {
                        spring_energy(p, delta, m.radius[i], m.radius[i], f64::INFINITY)
                    };
                }
            }
        }
        total
    }
}

fn safe_div(a: f64, b: f64) -> f64 {
    if b == 0.0 { 0.0 } else { a / b }
}
