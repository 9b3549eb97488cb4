//! Building a [`World`]: [`WorldBuilder`] checks every input and lists every problem
//! (with its path and value) before anything is built; [`TimeStep`] is the time-step
//! rule; [`ParticleSpec`] one particle to create. Not here: the world itself
//! ([`super`]), the step ([`super::step`]).

use super::{World, WorldData};
use crate::engine::bond::{BondGraph, ParallelBond, form};
use crate::engine::contact::{
    ContactModel, ContactStore, PlateContactStore, PlateView, sphere_plate,
};
use crate::engine::effects::{Effects, PassCounters};
use crate::engine::model::{Material, Model};
use crate::engine::pairs::{PairSource, PairSourceKind};
use crate::engine::plates::Plate;
use crate::engine::sanity::{Allow, Sanity};
use crate::engine::state::{State, Vec3};
use crate::engine::timestep::CriticalStep;
use crate::error::{DembondError, Problem, Result};
use serde::{Deserialize, Serialize};

/// How the time step is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TimeStep {
    /// A fraction of the critical step (the default: [`DEFAULT_SAFETY`]).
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

/// Default fraction of the critical step (the operator estimate,
/// [`crate::engine::timestep`]).
///
/// The estimate is within 0.1 % of the true limit of undamped linear springs; what it
/// leaves out lowers the limit: contact damping (restitution 0.5, ζ ≈ 0.2, to about
/// 0.82 of it), local damping α (up to 1/√(1 + α), 0.91 at the cylinder's 0.2), and
/// contacts that form or stiffen between two rebuilds. The quick cylinder (Hertz,
/// e = 0.5, α = 0.2) runs at 0.9 and blows up at 1.0 within 32 steps; 0.7 leaves that a
/// margin of 1.3–1.4 and keeps its median contact at 10 steps, the accuracy
/// criterion's floor ([`crate::engine::contact::ContactDurations::WARN_BELOW`]). Until
/// the operator estimate this was 0.5 of the Gershgorin bound, about 0.28–0.34 of the
/// true limit.
pub const DEFAULT_SAFETY: f64 = 0.7;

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
    pub law: ContactModel,
    /// Bond parameters (bonds form only if `effects.bonds`).
    pub bond: Option<ParallelBond>,
    /// Effects.
    pub effects: Effects,
    /// Time step rule.
    pub time_step: TimeStep,
    /// Verlet skin (m); `None`: 0.1 × the median radius (at least the bond MAXGAP).
    pub skin_m: Option<f64>,
    /// Largest initial overlap accepted, sphere–sphere and sphere–plate, as a fraction
    /// of the smaller radius (of the sphere's own against a plate): a sanity check
    /// ([`crate::engine::sanity`]), off with `Allow::StartOverlap` in `sanity`.
    pub max_initial_overlap: f64,
    /// The physics sanity checks the world runs (default: all on).
    pub sanity: Sanity,
    /// Overlap at which Hertz contacts are linearised for the critical step, as a
    /// fraction of the smaller radius.
    pub reference_overlap: f64,
    /// A constant force (N) on each particle, added after the gather every step
    /// (`None`: none, at no cost). One entry per particle.
    pub external_force: Option<Vec<Vec3>>,
    /// A constant torque (N·m) on each particle, as `external_force`.
    pub external_torque: Option<Vec<Vec3>>,
    /// Which source lists the candidate pairs (default rapier's broad phase; the same
    /// pairs, so the same bits, with either).
    pub pair_source: PairSourceKind,
}

impl Default for WorldBuilder {
    fn default() -> Self {
        WorldBuilder {
            materials: Vec::new(),
            particles: Vec::new(),
            plates: Vec::new(),
            law: ContactModel::default(),
            bond: None,
            effects: Effects::default(),
            time_step: TimeStep::default(),
            skin_m: None,
            max_initial_overlap: 0.02,
            sanity: Sanity::default(),
            reference_overlap: 0.05,
            external_force: None,
            external_torque: None,
            pair_source: PairSourceKind::default(),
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
            if let Some(j) = &p.jaw {
                let h = p.half_extents;
                if !(j.radius_m.is_finite() && j.radius_m > h.x) {
                    e.push(Problem::new(
                        format!("{path}.jaw.radius_m"),
                        j.radius_m,
                        &format!(
                            "must be finite and more than the plate's half width along x ({} m)",
                            h.x
                        ),
                    ));
                } else if j.sagitta_m(h.x) >= 2.0 * h.z {
                    e.push(Problem::new(
                        format!("{path}.jaw.radius_m"),
                        j.radius_m,
                        &format!(
                            "the arc's depth is more than the plate's thickness ({} m)",
                            2.0 * h.z
                        ),
                    ));
                }
                if j.face != 1 && j.face != -1 {
                    e.push(Problem::new(
                        format!("{path}.jaw.face"),
                        j.face,
                        "must be -1 (the lower face) or 1 (the upper face)",
                    ));
                }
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
            if let Some(r) = p.contact.restitution
                && !(r.is_finite() && r > 0.0 && r <= 1.0)
            {
                e.push(Problem::new(
                    format!("{path}.contact.restitution"),
                    r,
                    "must be in (0, 1]",
                ));
            }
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
        for (name, loads) in [
            ("external_force", &self.external_force),
            ("external_torque", &self.external_torque),
        ] {
            let Some(loads) = loads else { continue };
            if loads.len() != self.particles.len() {
                e.push(Problem::new(
                    name,
                    format!("{} entries", loads.len()),
                    &format!("needs one per particle ({})", self.particles.len()),
                ));
            }
            if let Some(k) = loads.iter().position(|f| !f.iter().all(|c| c.is_finite())) {
                e.push(Problem::new(
                    format!("{name}[{k}]"),
                    format!("{:?}", loads[k].as_slice()),
                    "must be finite",
                ));
            }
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
        let kind = self.pair_source;
        let source = kind.source(&positions, &radii, &plate_views);
        let mut w = self.build_with_source(source)?;
        w.set_pair_source_kind(kind);
        Ok(w)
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
        model.reserve_exact(self.particles.len());
        state.reserve_exact(self.particles.len());
        for p in &self.particles {
            model.push_particle(p.radius, p.material, p.fixed);
            state.push_particle(p.position, p.velocity, p.angular_velocity);
        }
        Self::finish(self, model, state, source)
    }

    fn finish(
        mut b: WorldBuilder,
        model: Model,
        state: State,
        mut source: Box<dyn PairSource>,
    ) -> Result<World> {
        // The specs are in `model` and `state` now: freed before the build's peak
        // (the critical-step estimate below), 146 bytes a particle.
        drop(std::mem::take(&mut b.particles));
        let n = model.len();
        let mut radii: Vec<f64> = model.radius.clone();
        radii.sort_by(f64::total_cmp);
        let median = radii.get(n / 2).copied().unwrap_or(1e-3);
        let max_gap = b
            .bond
            .map_or(0.0, |p| if b.effects.bonds { p.max_gap_m } else { 0.0 });
        let skin = b.skin_m.unwrap_or(0.1 * median).max(max_gap * 1.0001);
        let largest = radii.last().copied().unwrap_or(0.0);
        if n > 1 && skin > 10.0 * largest {
            // Every pair within ten radii would be a candidate: memory grows with the
            // square of the neighbours (a MAXGAP of 1e308 m asked for all N² pairs).
            return Err(DembondError::Invalid(vec![Problem::new(
                if b.skin_m.is_some_and(|s| s >= max_gap) {
                    "skin_m"
                } else {
                    "bond.max_gap_m"
                },
                format!("{skin:e} m"),
                &format!(
                    "the pair reach is more than 10 times the largest radius ({largest:e} m): a skin or bond gap of a fraction of a radius is what DEM needs"
                ),
            )]));
        }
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
        for &[i, k] in &cands.plates {
            if problems.len() >= 20 {
                break;
            }
            let i = i as usize;
            let plate = &b.plates[k as usize];
            let (_, dist) = sphere_plate(&state.position[i], &plate.view());
            let overlap = model.radius[i] - dist;
            if overlap > b.max_initial_overlap * model.radius[i] {
                problems.push(Problem::new(
                    format!("particles[{i}]/plates[{k}] (`{}`)", plate.name),
                    format!("overlap {overlap:e} m"),
                    &format!(
                        "initial overlap above {} of the sphere's radius: it would start with the force of a deeply compressed spring",
                        b.max_initial_overlap
                    ),
                ));
            }
        }
        if !problems.is_empty() && !b.sanity.allows(Allow::StartOverlap) {
            return Err(DembondError::Invalid(problems));
        }

        let mut bonds = BondGraph::new(source.particle_handles());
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
        let data = WorldData {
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
                gershgorin_s: f64::NAN,
                lanczos_iterations: 0,
                particle: 0,
                limit: String::new(),
            },
            reference_overlap: b.reference_overlap,
            counters: PassCounters::default(),
            needs_rebuild: false,
            plate_work_j: 0.0,
            external_force: b.external_force,
            external_torque: b.external_torque,
        };
        let mut w = World::assemble(data, source);
        w.set_sanity(b.sanity)?;
        w.apply_candidates(cands);
        w.set_time_step(b.time_step)?;
        Ok(w)
    }
}
