//! Embedding a bonded-particle material in a rapier application.
//!
//! A host that owns a rapier `RigidBodySet`, `ColliderSet` and `PhysicsPipeline` adds
//! a [`DemMaterial`]: DEM particles that appear in its world as kinematic bodies with
//! ball colliders (it can render them, query them and read their state by its own
//! handles), bonded by parallel bonds, and coupled two ways with its own bodies.
//!
//! # What is coupled, and how
//! - **One body per particle, in the host's set.** Each particle is one kinematic body
//!   with a ball collider in the host's `RigidBodySet`/`ColliderSet`; its handle is the
//!   key of the bond graph ([`crate::engine::bond::BondGraph::bonds_of`] takes it), and
//!   there is no second rapier world: particle–particle pairs come from a broad phase
//!   over the particles' boxes (parry's BVH, the structure rapier's broad phase is built
//!   on: [`crate::engine::pairs::BvhPairSource`]), with every gap and force in f64.
//! - **Particle–host** contacts: every host collider whose collision-group *filter*
//!   contains [`DemMaterialBuilder::dem_group`] (all colliders by default, since
//!   rapier's default groups are `ALL`/`ALL`; sensors excepted), of any shape, is
//!   tested, against the particles whose boxes a BVH puts inside the collider's box
//!   (not against every particle), with `parry3d::query::contact` (in the collider's
//!   local frame, so that f32 rounding stays relative to the collider's size). The
//!   force is the world's contact law (any registered law, with the particle's
//!   material and the collider's material [`DemMaterial::set_collider_material`];
//!   friction, and rolling/twisting if the world has them), with tangential history
//!   per (particle, collider). The force goes to the particle as an external force
//!   ([`crate::engine::world::World::set_external_loads`]) and the equal and opposite force, with
//!   its moment about the body's centre of mass, is summed as an impulse F·dt over the
//!   DEM substeps and applied to the host body with `apply_impulse` /
//!   `apply_torque_impulse` before the host steps rapier.
//! - **Rapier's solver never sees the particles**: their colliders are members of
//!   `dem_group` with an empty filter (no rapier contact pair is ever made with them),
//!   and their bodies are kinematic position-based, moved with
//!   `set_next_kinematic_position` to dembond's state after each [`DemMaterial::step`]
//!   (the host sees the new poses once it has stepped its pipeline; [`DemMaterial::position`]
//!   gives them at once, in f64).
//!
//! # Contracts
//! - **Units.** Everything the host passes and reads through this API is in *host
//!   units*: lengths in host length units, `units_per_m` of them per metre (1 for a
//!   host in metres, 100 in centimetres…), times in seconds, masses in kilograms, so
//!   forces in kg·unit/s², impulses in kg·unit/s. Material constants (density, Young's
//!   modulus) and the inner [`WorldBuilder`]'s fields (gravity, bond strengths, time
//!   step) are SI. The host's body masses must be in kilograms.
//! - **Time steps.** DEM needs steps far smaller than a game's. The host calls
//!   [`DemMaterial::step`]`(&mut bodies, &colliders, host_dt)` once per frame; it runs
//!   n = ⌈host_dt / dem_dt⌉ DEM substeps of host_dt / n each (never above dembond's
//!   stable step), then the host steps its pipeline once with host_dt. During the
//!   substeps host bodies keep the pose and velocity rapier gave them at the start of
//!   the frame, advanced at their current velocity; with
//!   [`DemMaterialBuilder::sub_cycle_bodies`] (the default) that velocity also takes
//!   the DEM contact impulses received so far and the host gravity
//!   ([`DemMaterialBuilder::host_gravity`]), so that a body resting on the material is
//!   resolved at DEM resolution instead of bouncing once per frame. Rapier's own
//!   velocity at the end of its step is then the sub-cycled one, and a body that
//!   touched the material is placed (`set_position`) so that rapier's step, which
//!   moves it by its new velocity × host_dt, ends where the substeps took it. Other
//!   host forces (joints, host–host contacts, damping, gravity scale) act only in
//!   rapier's step, and a body is assumed to feel `host_gravity`.
//! - **Precision.** The host is f32 (rapier), dembond f64: particle state is kept and
//!   reported in f64 and rounded to f32 only when written into the host's bodies;
//!   host poses and velocities are read as f32 and widened.
//! - **Handles.** Particles are keyed by the host's `RigidBodyHandle`s, which stay
//!   valid for the material's life (bonds breaking remove no body).
//!
//! # Example
//! ```
//! use dembond::embed::DemMaterialBuilder;
//! use dembond::engine::model::Material;
//! use dembond::engine::bond::ParallelBond;
//! use dembond::engine::state::Vec3;
//! use rapier3d::prelude::*;
//!
//! let mut bodies = RigidBodySet::new();
//! let mut colliders = ColliderSet::new();
//! // The host works in metres.
//! let mut b = DemMaterialBuilder::new(1.0);
//! let m = b.material(Material::THESIS_CONCRETE);
//! let r = 0.005;
//! for k in 0..4 {
//!     b.particle(Vec3::new(2.0 * r * k as f64, r, 0.0), r, m);
//! }
//! b.world.bond = Some(ParallelBond::default()); // touching pairs are bonded at build
//! let mut mat = b.build(&mut bodies, &mut colliders).unwrap();
//! // A host ball falling on the chain.
//! let ball = bodies.insert(
//!     RigidBodyBuilder::dynamic()
//!         .translation(Vector::new(0.015, 0.03, 0.0))
//!         .linvel(Vector::new(0.0, -1.0, 0.0)),
//! );
//! colliders.insert_with_parent(ColliderBuilder::ball(0.01), ball, &mut bodies);
//! let h = mat.handles()[0];
//! assert_eq!(mat.bonds_of(h).len(), 1);
//! mat.step(&mut bodies, &colliders, 1.0 / 600.0).unwrap();
//! // ... then the host steps its PhysicsPipeline with the same dt.
//! let x = mat.position(h).unwrap();
//! assert!(x.y > 0.0);
//! ```

use crate::engine::bond::{BondFailure, ParallelBond};
use crate::engine::contact::{ContactHistory, Touch};
use crate::engine::effects::Effects;
use crate::engine::kernels::HostKernel;
use crate::engine::model::Material;
use crate::engine::pairs::BvhPairSource;
use crate::engine::state::Vec3;
use crate::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
use crate::error::{DembondError, Result};
use nalgebra::{Quaternion, UnitQuaternion};
use rapier3d::math::{Pose, Rotation, Vector};
use rapier3d::parry::bounding_volume::Aabb;
use rapier3d::parry::partitioning::{Bvh, BvhBuildStrategy};
use rapier3d::parry::query::contact;
use rapier3d::parry::shape::{Ball, Shape};
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, ColliderSet, Group, InteractionGroups, InteractionTestMode,
    RigidBodyBuilder, RigidBodyHandle, RigidBodySet,
};
use std::collections::HashMap;

/// Builds a [`DemMaterial`]: the particles in host units, everything else SI.
#[derive(Clone, Debug)]
pub struct DemMaterialBuilder {
    /// The inner dembond world (materials, contact law, bond parameters, effects,
    /// time step; all SI). Its particles are added by [`DemMaterialBuilder::particle`].
    pub world: WorldBuilder,
    /// Host length units per metre.
    pub units_per_m: f64,
    /// The collision group the particles' colliders are members of; host colliders
    /// whose filter contains it are coupled with the particles.
    pub dem_group: Group,
    /// Material of host colliders not given one by
    /// [`DemMaterial::set_collider_material`].
    pub body_material: Material,
    /// Gravity of the host (host units/s²), used only for host bodies' motion during
    /// the substeps (rapier applies it itself in its step). Particle gravity is
    /// `world.effects.gravity` (m/s²); [`DemMaterialBuilder::gravity`] sets both.
    pub host_gravity: [f64; 3],
    /// Host bodies' velocities take the DEM contact impulses and host gravity during
    /// the substeps (true, the default), or stay as rapier left them (false).
    pub sub_cycle_bodies: bool,
}

/// The effects with orientations tracked whenever rotation is integrated: the host
/// shows the particles' poses.
fn with_orientation(effects: Effects) -> Effects {
    Effects {
        orientation: effects.rotation,
        ..effects
    }
}

impl DemMaterialBuilder {
    /// An empty material for a host with `units_per_m` length units per metre.
    pub fn new(units_per_m: f64) -> Self {
        DemMaterialBuilder {
            world: WorldBuilder::new(),
            units_per_m,
            dem_group: Group::GROUP_32,
            body_material: Material::STEEL,
            host_gravity: [0.0; 3],
            sub_cycle_bodies: true,
        }
    }

    /// Adds a particle material (SI), returning its index.
    pub fn material(&mut self, m: Material) -> u16 {
        self.world.material(m)
    }

    /// Sets gravity for particles and host bodies alike, in host units/s².
    pub fn gravity(&mut self, g: [f64; 3]) {
        self.host_gravity = g;
        let u = self.units_per_m;
        self.world.effects.gravity = Some([g[0] / u, g[1] / u, g[2] / u]);
    }

    /// Adds a particle at `position` with `radius` (host units), returning its index.
    pub fn particle(&mut self, position: Vec3, radius: f64, material: u16) -> usize {
        let u = self.units_per_m;
        self.world
            .particle(ParticleSpec::new(position / u, radius / u, material))
    }

    /// Adds a fixed particle (never moves; an anchor), returning its index.
    pub fn fixed_particle(&mut self, position: Vec3, radius: f64, material: u16) -> usize {
        let k = self.particle(position, radius, material);
        self.world.particles[k].fixed = true;
        k
    }

    /// Builds the dembond world (forming bonds if `world.bond` is set), then creates
    /// one kinematic body with a ball collider per particle in the host's sets.
    pub fn build(
        mut self,
        bodies: &mut RigidBodySet,
        colliders: &mut ColliderSet,
    ) -> Result<DemMaterial> {
        self.world.effects = with_orientation(self.world.effects);
        let u = self.units_per_m;
        if !(u.is_finite() && u > 0.0) {
            return Err(DembondError::Other(format!(
                "units_per_m must be a finite number > 0, not {u}"
            )));
        }
        let rule = self.world.time_step;
        // The world is built (everything checked) before the host's sets are touched;
        // its pair source is a broad phase of its own with the host's handles as keys.
        let n = self.world.particles.len();
        let placeholder = vec![RigidBodyHandle::invalid(); n];
        let mut world = self
            .world
            .build_with_source(Box::new(BvhPairSource::new(placeholder)))?;
        // The energy check counts the work of plates, fixed particles and constant
        // loads; the host's bodies push through loads that change within a host step
        // and through kinematic particles the host moves, whose work it does not see.
        let mut sanity = world.sanity().clone();
        if !sanity.allows(crate::engine::sanity::Allow::EnergyGrowth) {
            sanity
                .allow
                .push(crate::engine::sanity::Allow::EnergyGrowth);
        }
        world.set_sanity(sanity)?;
        let groups = InteractionGroups::new(self.dem_group, Group::NONE, InteractionTestMode::And);
        let mut handles = Vec::with_capacity(world.len());
        let mut particle_colliders = Vec::with_capacity(world.len());
        for k in 0..world.len() {
            let pose = to_pose(&world.state().position[k], &world.state().orientation[k], u);
            let h = bodies.insert(RigidBodyBuilder::kinematic_position_based().pose(pose));
            let c = ColliderBuilder::ball((world.model().radius[k] * u) as f32)
                .collision_groups(groups)
                .solver_groups(groups)
                .build();
            particle_colliders.push(colliders.insert_with_parent(c, h, bodies));
            handles.push(h);
        }
        let index = handles
            .iter()
            .enumerate()
            .map(|(k, h)| (*h, k as u32))
            .collect();
        world.rekey(Box::new(BvhPairSource::new(handles.clone())));
        let mut m = DemMaterial {
            world,
            units_per_m: u,
            dem_group: self.dem_group,
            host_gravity: Vec3::from(self.host_gravity) / u,
            sub_cycle: self.sub_cycle_bodies,
            rule,
            handles,
            particle_colliders,
            index,
            host_materials: vec![self.body_material],
            host: None,
            collider_material: HashMap::new(),
            history: HashMap::new(),
            spare_history: HashMap::new(),
            broad: HostBroadPhase::default(),
            contacts: Vec::new(),
            impulses: Vec::new(),
            last_host_dt: 0.0,
            placed: HashMap::new(),
        };
        m.broad.margin_m = m.world.skin_m();
        m.world
            .set_external_loads(Some(vec![Vec3::zeros(); n]), Some(vec![Vec3::zeros(); n]));
        m.refresh_props();
        Ok(m)
    }
}

fn to_pose(x: &Vec3, q: &UnitQuaternion<f64>, u: f64) -> Pose {
    let q = q.quaternion();
    Pose::from_parts(
        Vector::new((x.x * u) as f32, (x.y * u) as f32, (x.z * u) as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

fn widen(v: Vector) -> Vec3 {
    Vec3::new(v.x as f64, v.y as f64, v.z as f64)
}

fn narrow(v: &Vec3) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

fn widen_rot(q: Rotation) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(Quaternion::new(
        q.w as f64, q.x as f64, q.y as f64, q.z as f64,
    ))
}

/// A rigid pose in f64.
#[derive(Clone, Copy, Debug)]
struct PoseF64 {
    t: Vec3,
    q: UnitQuaternion<f64>,
}

impl PoseF64 {
    fn of(p: &Pose, scale: f64) -> Self {
        PoseF64 {
            t: widen(p.translation) * scale,
            q: widen_rot(p.rotation),
        }
    }
    fn mul(&self, o: &PoseF64) -> PoseF64 {
        PoseF64 {
            t: self.t + self.q * o.t,
            q: self.q * o.q,
        }
    }
    fn to_f32(self, scale: f64) -> Pose {
        let q = self.q.quaternion();
        Pose::from_parts(
            narrow(&(self.t * scale)),
            Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
        )
    }
}

/// A contact between a particle and a host collider, as found in the last substep.
#[derive(Clone, Copy, Debug)]
pub struct HostContact {
    /// The particle's body (host handle).
    pub particle: RigidBodyHandle,
    /// The host collider.
    pub collider: ColliderHandle,
    /// The host collider's body, if it has one.
    pub body: Option<RigidBodyHandle>,
    /// Contact point (host units).
    pub point: Vec3,
    /// Unit normal from the particle towards the host collider.
    pub normal: Vec3,
    /// Overlap (host units).
    pub overlap: f64,
    /// Force on the host collider (kg·unit/s²); the particle receives its opposite.
    pub force_on_body: Vec3,
}

/// What a host body received from the material during the last [`DemMaterial::step`].
#[derive(Clone, Copy, Debug)]
pub struct BodyImpulse {
    /// The host body.
    pub body: RigidBodyHandle,
    /// Linear impulse Σ F·dt (kg·unit/s), applied with `apply_impulse` if dynamic.
    pub impulse: Vec3,
    /// Angular impulse about the body's centre of mass (kg·unit²/s).
    pub torque_impulse: Vec3,
}

/// Summary of one [`DemMaterial::step`].
#[derive(Clone, Copy, Debug, Default)]
pub struct StepReport {
    /// DEM substeps run.
    pub substeps: u64,
    /// Length of each substep (s).
    pub substep_s: f64,
    /// Bonds broken in this step.
    pub bonds_broken: usize,
    /// Particle–host contacts at the last substep.
    pub host_contacts: usize,
}

struct HostCollider<'a> {
    handle: ColliderHandle,
    body: Option<usize>,
    /// Pose relative to the body (or world pose if no body), metres.
    local: PoseF64,
    shape: &'a dyn Shape,
    ball_radius_m: Option<f64>,
    material: u16,
}

/// Where one substep's particle–host forces are summed.
struct HostLoads<'a> {
    particle_force: &'a mut [Vec3],
    particle_torque: &'a mut [Vec3],
    body_force: &'a mut [Vec3],
    body_torque: &'a mut [Vec3],
}

struct HostBody {
    handle: RigidBodyHandle,
    dynamic: bool,
    mass: f64,
    /// Body origin pose (metres).
    pose: PoseF64,
    /// Centre of mass (metres).
    com: Vec3,
    v: Vec3,
    w: Vec3,
    impulse: Vec3,
    torque_impulse: Vec3,
}

/// A bonded-particle material living in a host's rapier world. See the module docs.
pub struct DemMaterial {
    world: World,
    units_per_m: f64,
    dem_group: Group,
    host_gravity: Vec3,
    sub_cycle: bool,
    rule: TimeStep,
    handles: Vec<RigidBodyHandle>,
    particle_colliders: Vec<ColliderHandle>,
    index: HashMap<RigidBodyHandle, u32>,
    host_materials: Vec<Material>,
    /// The world's law and slots between particle and host materials.
    host: Option<Box<dyn HostKernel>>,
    collider_material: HashMap<ColliderHandle, u16>,
    history: HashMap<(u32, ColliderHandle), ContactHistory>,
    spare_history: HashMap<(u32, ColliderHandle), ContactHistory>,
    broad: HostBroadPhase,
    contacts: Vec<HostContact>,
    impulses: Vec<BodyImpulse>,
    last_host_dt: f64,
    placed: HashMap<RigidBodyHandle, Placed>,
}

/// The particles' boxes for the host coupling: a BVH (parry's, rapier's broad-phase
/// structure) over spheres grown by half a margin, in host units, rebuilt when a
/// particle has moved more than half the margin since; a host collider's box then
/// finds the particles that may touch it without testing every particle.
#[derive(Default)]
struct HostBroadPhase {
    bvh: Bvh,
    at: Vec<Vec3>,
    margin_m: f64,
}

impl HostBroadPhase {
    fn update(&mut self, position: &[Vec3], radius: &[f64], u: f64) {
        let half = 0.5 * self.margin_m;
        let fresh = self.at.len() == position.len()
            && self
                .at
                .iter()
                .zip(position)
                .all(|(a, x)| (x - a).norm_squared() <= half * half);
        if fresh {
            return;
        }
        let leaves: Vec<Aabb> = position
            .iter()
            .zip(radius)
            .map(|(x, r)| {
                let e = Vec3::repeat(r + half);
                Aabb::new(narrow(&((x - e) * u)), narrow(&((x + e) * u)))
            })
            .collect();
        self.bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        self.at = position.to_vec();
    }
}

/// Where a sub-cycled body was placed before the host's step, to measure how far
/// rapier's step moved it beyond v·dt.
struct Placed {
    com: Vec3,
    v: Vec3,
    dt: f64,
    excess: Vec3,
}

impl DemMaterial {
    fn refresh_props(&mut self) {
        self.host = self
            .world
            .kernels()
            .contacts
            .as_ref()
            .map(|c| c.host(&self.world.model().materials, &self.host_materials));
    }

    /// The inner dembond world (SI units, dembond's own indices and handles).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Makes the inner world simulate another contact law and effects (an explicit
    /// rebuild of its kernels, [`World::rebuild`]), keeping its state.
    pub fn rebuild(
        &mut self,
        law: crate::engine::contact::ContactModel,
        effects: crate::engine::effects::Effects,
    ) -> Result<()> {
        self.world.rebuild(law, with_orientation(effects))?;
        self.refresh_props();
        Ok(())
    }

    /// The inner world's state, mutable (positions, velocities); SI units. What the
    /// world simulates is fixed at build.
    pub fn state_mut(&mut self) -> &mut crate::engine::state::State {
        self.world.state_mut()
    }

    /// Host length units per metre.
    pub fn units_per_m(&self) -> f64 {
        self.units_per_m
    }

    /// The DEM time step (s).
    pub fn dem_dt(&self) -> f64 {
        self.world.dt()
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.handles.len()
    }

    /// Whether there is no particle.
    pub fn is_empty(&self) -> bool {
        self.handles.is_empty()
    }

    /// The host handles of the particles' bodies, by dembond index.
    pub fn handles(&self) -> &[RigidBodyHandle] {
        &self.handles
    }

    /// The host handles of the particles' colliders, by dembond index.
    pub fn colliders(&self) -> &[ColliderHandle] {
        &self.particle_colliders
    }

    /// The dembond index of a particle's host body.
    pub fn index_of(&self, h: RigidBodyHandle) -> Option<usize> {
        self.index.get(&h).map(|&k| k as usize)
    }

    /// Whether `h` is one of the material's particles.
    pub fn is_particle(&self, h: RigidBodyHandle) -> bool {
        self.index.contains_key(&h)
    }

    /// Position of a particle (host units, f64).
    pub fn position(&self, h: RigidBodyHandle) -> Option<Vec3> {
        self.index_of(h)
            .map(|k| self.world.state().position[k] * self.units_per_m)
    }

    /// Velocity of a particle (host units/s; leapfrog half-step value).
    pub fn velocity(&self, h: RigidBodyHandle) -> Option<Vec3> {
        self.index_of(h)
            .map(|k| self.world.state().velocity[k] * self.units_per_m)
    }

    /// Angular velocity of a particle (rad/s).
    pub fn angular_velocity(&self, h: RigidBodyHandle) -> Option<Vec3> {
        self.index_of(h)
            .map(|k| self.world.state().angular_velocity[k])
    }

    /// Radius of a particle (host units).
    pub fn radius(&self, h: RigidBodyHandle) -> Option<f64> {
        self.index_of(h)
            .map(|k| self.world.model().radius[k] * self.units_per_m)
    }

    /// Mass of a particle (kg).
    pub fn mass(&self, h: RigidBodyHandle) -> Option<f64> {
        self.index_of(h).map(|k| self.world.model().mass[k])
    }

    /// Total linear momentum of the movable particles (kg·unit/s).
    pub fn momentum(&self) -> Vec3 {
        let m = self.world.model();
        let mut p = Vec3::zeros();
        for k in 0..m.len() {
            if m.inv_mass[k] != 0.0 {
                p += self.world.state().velocity[k] * m.mass[k];
            }
        }
        p * self.units_per_m
    }

    /// The particles bonded to `h` (host handles), with the bond index.
    pub fn bonds_of(&self, h: RigidBodyHandle) -> Vec<(RigidBodyHandle, usize)> {
        // The bond graph is keyed by the host's handles.
        self.world.bonds().bonds_of(h)
    }

    /// Whether `a` and `b` are bonded by an intact bond.
    pub fn is_bonded(&self, a: RigidBodyHandle, b: RigidBodyHandle) -> bool {
        self.bonds_of(a).iter().any(|(o, _)| *o == b)
    }

    /// Number of intact bonds.
    pub fn bond_count(&self) -> usize {
        self.world.bonds().len()
    }

    /// Intact bonds as pairs of host handles.
    pub fn bonds(&self) -> Vec<(RigidBodyHandle, RigidBodyHandle)> {
        self.world
            .bonds()
            .pairs
            .iter()
            .map(|p| (self.handles[p[0] as usize], self.handles[p[1] as usize]))
            .collect()
    }

    /// Broken bonds, with both particles' host handles (the failure's position is in
    /// metres, as dembond records it).
    pub fn broken_with_handles(&self) -> Vec<(RigidBodyHandle, RigidBodyHandle, BondFailure)> {
        self.world
            .bonds()
            .broken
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

    /// Forms bonds by the MAXGAP rule among current neighbours, then re-derives the
    /// time step (bonds stiffen the model). Returns the number of new bonds.
    pub fn form_bonds(&mut self, params: &ParallelBond) -> Result<usize> {
        let n = self.world.form_bonds(params);
        self.world.set_time_step(self.rule)?;
        Ok(n)
    }

    /// Bonds two particles (whatever their gap), then re-derives the time step.
    pub fn bond(
        &mut self,
        a: RigidBodyHandle,
        b: RigidBodyHandle,
        params: &ParallelBond,
    ) -> Result<()> {
        let (Some(i), Some(j)) = (self.index_of(a), self.index_of(b)) else {
            return Err(DembondError::Other(
                "bond: not a particle of this material".into(),
            ));
        };
        if i == j || self.is_bonded(a, b) {
            return Err(DembondError::Other(
                "bond: same particle or already bonded".into(),
            ));
        }
        let (i, j) = (i.min(j), i.max(j));
        self.world.add_bond(i, j, params);
        self.world.set_time_step(self.rule)
    }

    /// Gives a host collider a material (SI) for its contacts with the particles.
    pub fn set_collider_material(&mut self, c: ColliderHandle, m: Material) {
        let k = match self.host_materials.iter().position(|x| *x == m) {
            Some(k) => k,
            None => {
                self.host_materials.push(m);
                self.refresh_props();
                self.host_materials.len() - 1
            }
        };
        self.collider_material.insert(c, k as u16);
    }

    /// Particle–host contacts found in the last substep of the last step.
    pub fn host_contacts(&self) -> &[HostContact] {
        &self.contacts
    }

    /// What each host body touched in the last step received (dynamic or not).
    pub fn body_impulses(&self) -> &[BodyImpulse] {
        &self.impulses
    }

    /// Impulse a host body received in the last step (kg·unit/s), zero if none.
    pub fn body_impulse(&self, body: RigidBodyHandle) -> Vec3 {
        self.impulses
            .iter()
            .find(|b| b.body == body)
            .map_or(Vec3::zeros(), |b| b.impulse)
    }

    /// Mean force the particles exerted on a host body over the last step
    /// (kg·unit/s²): its impulse / host_dt.
    pub fn body_force(&self, body: RigidBodyHandle) -> Vec3 {
        if self.last_host_dt > 0.0 {
            self.body_impulse(body) / self.last_host_dt
        } else {
            Vec3::zeros()
        }
    }

    /// Advances the material by `host_dt` (s) in ⌈host_dt / dem_dt⌉ substeps, coupled
    /// with the host's bodies; applies the contact impulses to the host's dynamic bodies
    /// and sets the particles' bodies' next kinematic poses. Call it just before
    /// stepping the host's pipeline with the same `host_dt`.
    pub fn step(
        &mut self,
        bodies: &mut RigidBodySet,
        colliders: &ColliderSet,
        host_dt: f32,
    ) -> Result<StepReport> {
        let u = self.units_per_m;
        let host_dt = host_dt as f64;
        if !(host_dt.is_finite() && host_dt > 0.0) {
            return Err(DembondError::Other(format!(
                "host_dt must be a finite number > 0, not {host_dt}"
            )));
        }
        let dem_dt = self.world.dt();
        let n = (host_dt / dem_dt).ceil().max(1.0) as u64;
        let dt = host_dt / n as f64;
        let broken0 = self.world.bonds().broken.len();

        let (mut hbodies, hcols) = self.coupled_colliders(bodies, colliders);
        // Dynamic bodies' inverse inertia is applied through rapier's own tensor.
        let inv_inertia: Vec<_> = hbodies
            .iter()
            .map(|b| {
                bodies[b.handle]
                    .mass_properties()
                    .effective_world_inv_inertia
            })
            .collect();

        self.world.set_dt_unchecked(dt);
        let nparts = self.world.len();
        let (ext_f, ext_t) = self.world.take_external_loads();
        let mut ext_f = ext_f.unwrap_or_default();
        let mut ext_t = ext_t.unwrap_or_default();
        ext_f.resize(nparts, Vec3::zeros());
        ext_t.resize(nparts, Vec3::zeros());
        let mut result = Ok(());
        let mut near: Vec<u32> = Vec::new();
        for s in 0..n {
            if !hcols.is_empty() {
                self.broad
                    .update(&self.world.state().position, &self.world.model().radius, u);
            }
            ext_f.iter_mut().for_each(|f| *f = Vec3::zeros());
            ext_t.iter_mut().for_each(|t| *t = Vec3::zeros());
            let mut body_f = vec![Vec3::zeros(); hbodies.len()];
            let mut body_t = vec![Vec3::zeros(); hbodies.len()];
            let last = s + 1 == n;
            if last {
                self.contacts.clear();
            }
            if !hcols.is_empty() {
                self.host_forces(
                    &hbodies,
                    &hcols,
                    HostLoads {
                        particle_force: &mut ext_f,
                        particle_torque: &mut ext_t,
                        body_force: &mut body_f,
                        body_torque: &mut body_t,
                    },
                    dt,
                    last,
                    &mut near,
                );
            }
            self.world.set_external_loads(
                Some(std::mem::take(&mut ext_f)),
                Some(std::mem::take(&mut ext_t)),
            );
            let r = self.world.step();
            let (f, t) = self.world.take_external_loads();
            ext_f = f.unwrap_or_default();
            ext_t = t.unwrap_or_default();
            if let Err(e) = r {
                result = Err(e);
                break;
            }
            self.advance_bodies(&mut hbodies, &body_f, &body_t, &inv_inertia, dt);
        }
        self.world.set_external_loads(Some(ext_f), Some(ext_t));
        self.world.set_dt_unchecked(dem_dt);
        self.last_host_dt = host_dt;

        self.apply_impulses(bodies, &hbodies, host_dt);
        self.sync_particle_bodies(bodies);
        result?;
        Ok(StepReport {
            substeps: n,
            substep_s: dt,
            bonds_broken: self.world.bonds().broken.len() - broken0,
            host_contacts: self.contacts.len(),
        })
    }

    /// The host's colliders the particles couple with (group filter, no sensors, not
    /// the particles' own), and their bodies with pose and velocity in metres.
    fn coupled_colliders<'c>(
        &mut self,
        bodies: &RigidBodySet,
        colliders: &'c ColliderSet,
    ) -> (Vec<HostBody>, Vec<HostCollider<'c>>) {
        let u = self.units_per_m;
        let probe = InteractionGroups::new(self.dem_group, Group::ALL, InteractionTestMode::And);
        let mut hbodies: Vec<HostBody> = Vec::new();
        let mut body_slot: HashMap<RigidBodyHandle, usize> = HashMap::new();
        let mut hcols: Vec<HostCollider> = Vec::new();
        for (ch, c) in colliders.iter() {
            if c.is_sensor() || !c.collision_groups().test(probe) {
                continue;
            }
            let parent = c.parent();
            if parent.is_some_and(|p| self.index.contains_key(&p)) {
                continue;
            }
            let (body, local) = match parent.and_then(|p| bodies.get(p).map(|b| (p, b))) {
                Some((p, b)) => {
                    if let Some(pl) = self.placed.get_mut(&p) {
                        let com = widen(b.center_of_mass()) / u;
                        pl.excess = com - pl.com - pl.v * pl.dt;
                    }
                    let slot = *body_slot.entry(p).or_insert_with(|| {
                        hbodies.push(HostBody {
                            handle: p,
                            dynamic: b.is_dynamic(),
                            mass: b.mass() as f64,
                            pose: PoseF64::of(b.position(), 1.0 / u),
                            com: widen(b.center_of_mass()) / u,
                            v: widen(b.linvel()) / u,
                            w: widen(b.angvel()),
                            impulse: Vec3::zeros(),
                            torque_impulse: Vec3::zeros(),
                        });
                        hbodies.len() - 1
                    });
                    let local = c
                        .position_wrt_parent()
                        .map_or(PoseF64::of(&Pose::IDENTITY, 1.0), |p| {
                            PoseF64::of(p, 1.0 / u)
                        });
                    (Some(slot), local)
                }
                None => (None, PoseF64::of(c.position(), 1.0 / u)),
            };
            hcols.push(HostCollider {
                handle: ch,
                body,
                local,
                shape: c.shape(),
                ball_radius_m: c.shape().as_ball().map(|b| b.radius as f64 / u),
                material: self.collider_material.get(&ch).copied().unwrap_or(0),
            });
        }
        (hbodies, hcols)
    }

    /// One substep's particle–host contacts: for each coupled collider, the particles
    /// the broad phase puts in its box, tested exactly; the forces go to `loads`, the
    /// histories carry over, and on the `last` substep the contacts are recorded.
    #[allow(clippy::too_many_arguments)]
    fn host_forces(
        &mut self,
        hbodies: &[HostBody],
        hcols: &[HostCollider<'_>],
        loads: HostLoads<'_>,
        dt: f64,
        last: bool,
        near: &mut Vec<u32>,
    ) {
        let u = self.units_per_m;
        let HostLoads {
            particle_force: ext_f,
            particle_torque: ext_t,
            body_force: body_f,
            body_torque: body_t,
        } = loads;
        if let Some(kernel) = &self.host {
            // Only the contacts of this substep keep their history: the map is
            // refilled each substep, reusing last substep's allocation.
            let mut history = std::mem::take(&mut self.spare_history);
            history.clear();
            let st = self.world.state();
            let m = self.world.model();
            for c in hcols {
                let (pose, bstate) = match c.body {
                    Some(b) => (hbodies[b].pose.mul(&c.local), Some(&hbodies[b])),
                    None => (c.local, None),
                };
                let pose32 = pose.to_f32(u);
                let aabb = c.shape.compute_aabb(&pose32);
                let qinv = pose.q.inverse();
                // The particles whose boxes the collider's box meets, in index
                // order (so each body's force sums in the same order as a scan).
                near.clear();
                near.extend(self.broad.bvh.intersect_aabb(&aabb));
                near.sort_unstable();
                for &i in near.iter() {
                    let i = i as usize;
                    let x = st.position[i];
                    let r = m.radius[i];
                    let xl = qinv * (x - pose.t) * u;
                    let Ok(Some(ct)) = contact(
                        &Pose::IDENTITY,
                        c.shape,
                        &Pose::from_translation(narrow(&xl)),
                        &Ball::new((r * u) as f32),
                        0.0,
                    ) else {
                        continue;
                    };
                    if ct.dist >= 0.0 {
                        continue;
                    }
                    let delta = -(ct.dist as f64) / u;
                    // normal1 points out of the host shape towards the ball.
                    let n_ij = -(pose.q * widen(ct.normal1)).normalize();
                    let ri = (r - delta).max(0.0);
                    let pc = x + n_ij * ri;
                    let (vb, wb, mass_b, com) = match bstate {
                        Some(b) => (
                            b.v + b.w.cross(&(pc - b.com)),
                            b.w,
                            if b.dynamic { b.mass } else { f64::INFINITY },
                            b.com,
                        ),
                        None => (Vec3::zeros(), Vec3::zeros(), f64::INFINITY, pc),
                    };
                    let wi = st.angular_velocity[i];
                    let vc = vb - st.velocity[i] - (wi * ri).cross(&n_ij);
                    let mi = m.mass[i];
                    let m_star = if mass_b.is_finite() && mass_b > 0.0 {
                        mi * mass_b / (mi + mass_b)
                    } else {
                        mi
                    };
                    let (r_star, r2) = match c.ball_radius_m {
                        Some(rb) => (r * rb / (r + rb), rb),
                        None => (r, f64::INFINITY),
                    };
                    let key = (i as u32, c.handle);
                    let mut h = self.history.get(&key).copied().unwrap_or_default();
                    let touch = Touch {
                        n: n_ij,
                        delta,
                        ri,
                        rj: 0.0,
                        vc,
                    };
                    let (f, m_i) = kernel.eval(
                        m.material[i],
                        c.material,
                        &touch,
                        r_star,
                        r,
                        r2,
                        m_star,
                        m.inertia[i] + mi * ri * ri,
                        wi - wb,
                        0.5 * (wi + wb).dot(&n_ij),
                        &mut h,
                        dt,
                    );
                    history.insert(key, h);
                    ext_f[i] -= f;
                    ext_t[i] += -n_ij.cross(&f) * ri + m_i;
                    if let Some(b) = c.body {
                        body_f[b] += f;
                        body_t[b] += (pc - com).cross(&f) - m_i;
                    }
                    if last {
                        self.contacts.push(HostContact {
                            particle: self.handles[i],
                            collider: c.handle,
                            body: c.body.map(|b| hbodies[b].handle),
                            point: pc * u,
                            normal: n_ij,
                            overlap: delta * u,
                            force_on_body: f * u,
                        });
                    }
                }
            }
            self.spare_history = std::mem::replace(&mut self.history, history);
        }
    }

    /// Moves the host bodies on by one substep (with the impulses received so far and
    /// the host gravity when sub-cycling).
    fn advance_bodies(
        &self,
        hbodies: &mut [HostBody],
        body_f: &[Vec3],
        body_t: &[Vec3],
        inv_inertia: &[rapier3d::math::AngularInertia],
        dt: f64,
    ) {
        let u = self.units_per_m;
        for (k, b) in hbodies.iter_mut().enumerate() {
            b.impulse += body_f[k] * dt;
            b.torque_impulse += body_t[k] * dt;
            if self.sub_cycle && b.dynamic && b.mass > 0.0 {
                b.v += (body_f[k] / b.mass + self.host_gravity) * dt;
                let dl = narrow(&(body_t[k] * (dt * u * u)));
                b.w += widen(inv_inertia[k] * dl);
            }
            let dx = b.v * dt;
            let dq = UnitQuaternion::from_scaled_axis(b.w * dt);
            let arm = b.pose.t - b.com;
            b.com += dx;
            b.pose.t = b.com + dq * arm;
            b.pose.q = dq * b.pose.q;
        }
    }

    /// Applies the impulses of the step to the host's dynamic bodies (placing a
    /// sub-cycled body so that rapier's step ends where the substeps took it) and
    /// records them.
    fn apply_impulses(&mut self, bodies: &mut RigidBodySet, hbodies: &[HostBody], host_dt: f64) {
        let u = self.units_per_m;
        self.impulses.clear();
        let mut placed = HashMap::new();
        for b in hbodies {
            if b.impulse == Vec3::zeros() && b.torque_impulse == Vec3::zeros() {
                continue;
            }
            let j = b.impulse * u;
            let l = b.torque_impulse * (u * u);
            if b.dynamic
                && let Some(rb) = bodies.get_mut(b.handle)
            {
                if self.sub_cycle {
                    // Place the body so that rapier's step (x += v dt with the velocity
                    // it will then have, the sub-cycled one) ends where the substeps
                    // took it: otherwise the difference between the sub-cycled
                    // trajectory and rapier's one straight line is an overlap error
                    // that pumps energy into resting contacts every frame.
                    // Rapier's step also moves a body by more than v·dt (gravity
                    // inside its own substeps): that excess, measured in the last
                    // step, is taken off as well.
                    let excess = self
                        .placed
                        .get(&b.handle)
                        .map_or(Vec3::zeros(), |p| p.excess);
                    let back = UnitQuaternion::from_scaled_axis(-b.w * host_dt);
                    let com = b.com - b.v * host_dt - excess;
                    placed.insert(
                        b.handle,
                        Placed {
                            com,
                            v: b.v,
                            dt: host_dt,
                            excess,
                        },
                    );
                    let set = PoseF64 {
                        t: com + back * (b.pose.t - b.com),
                        q: back * b.pose.q,
                    };
                    rb.set_position(set.to_f32(u), true);
                }
                rb.apply_impulse(narrow(&j), true);
                rb.apply_torque_impulse(narrow(&l), true);
            }
            self.impulses.push(BodyImpulse {
                body: b.handle,
                impulse: j,
                torque_impulse: l,
            });
        }
        self.placed = placed;
    }

    /// Sets the particles' bodies' next kinematic poses to dembond's state.
    fn sync_particle_bodies(&self, bodies: &mut RigidBodySet) {
        let u = self.units_per_m;
        for (k, h) in self.handles.iter().enumerate() {
            if let Some(rb) = bodies.get_mut(*h) {
                rb.set_next_kinematic_position(to_pose(
                    &self.world.state().position[k],
                    &self.world.state().orientation[k],
                    u,
                ));
            }
        }
    }
}
