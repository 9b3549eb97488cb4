//! The scene schema: what a `.ron` scene file may say, as serde types.
//!
//! Every struct and enum denies unknown fields, so a typo is an error with its line and
//! column, never a silently ignored setting. Units are in the field names (`radius_m`,
//! `young_modulus_pa`). The engine's own parameter types are used directly where they
//! already are plain data with `deny_unknown_fields` ([`ContactModel`], [`ParallelBond`],
//! [`Effects`]); the rest (materials with names, particles, plates, time step, stop
//! conditions, outputs) are defined here and converted by [`super::build`].
//!
//! docs/scenes.md documents every field with a commented example.

use crate::engine::bond::ParallelBond;
use crate::engine::contact::ContactModel;
use crate::engine::effects::Effects;
use serde::{Deserialize, Serialize};

/// A whole scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Name, used in outputs.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Materials of particles and plates, referred to by name.
    pub materials: Vec<NamedMaterial>,
    /// Particle sources, in order; particle indices count through them.
    pub particles: Vec<ParticleSource>,
    /// Rigid plates and walls (axis-aligned cuboids).
    #[serde(default)]
    pub plates: Vec<PlateDef>,
    /// Contact law (default Hertz–Mindlin with its defaults).
    #[serde(default)]
    pub contact: ContactModel,
    /// Parallel-bond law and formation rule (MAXGAP, bond-radius rule); none: no bonds.
    #[serde(default)]
    pub bond: Option<ParallelBond>,
    /// Which physics runs.
    #[serde(default)]
    pub effects: Effects,
    /// Time step rule (default `Auto(safety: 0.7)`, [`crate::engine::world::DEFAULT_SAFETY`]).
    #[serde(default)]
    pub time_step: TimeStepDef,
    /// Verlet skin (m); default 0.1 × the median radius.
    #[serde(default)]
    pub skin_m: Option<f64>,
    /// Which source lists the candidate pairs: `Rapier` (rapier's broad phase, the
    /// default), `Bvh` (parry's BVH, refitted at each list update) or `Grid` (a grid
    /// of cells, in parallel): the last two hold less memory and update the list
    /// faster (docs/scenes.md). The same pairs, so the same bits.
    #[serde(default)]
    pub pair_source: crate::engine::pairs::PairSourceKind,
    /// Largest initial overlap accepted, as a fraction of the smaller radius.
    #[serde(default = "default_max_overlap")]
    pub max_initial_overlap: f64,
    /// Physics sanity checks (all on by default; docs/reliability.md): e.g.
    /// `checks: (allow: [above_critical], energy_growth_factor: 2)`.
    #[serde(default)]
    pub checks: crate::engine::sanity::Sanity,
    /// Named sets of particles (by index, region or tag) for loads and fixtures; the
    /// group `all` is always defined.
    #[serde(default)]
    pub groups: Vec<GroupDef>,
    /// Constant forces and torques on groups.
    #[serde(default)]
    pub loads: Vec<LoadDef>,
    /// Groups whose velocities are prescribed (a clamp with zero velocities).
    #[serde(default)]
    pub fixtures: Vec<FixtureDef>,
    /// When to stop.
    pub stop: Stop,
    /// What to record.
    #[serde(default)]
    pub outputs: Outputs,
}

pub(crate) fn default_max_overlap() -> f64 {
    0.02
}

/// A material with a name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedMaterial {
    /// Name particles and plates use.
    pub name: String,
    /// ρ (kg/m³).
    pub density_kg_m3: f64,
    /// E (Pa).
    pub young_modulus_pa: f64,
    /// ν, in [0, 0.5).
    pub poisson_ratio: f64,
}

/// Where particles come from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ParticleSource {
    /// An explicit list.
    Explicit(Vec<ParticleDef>),
    /// A packing generated at load time (needs the packing generator).
    Packing(PackingBlock),
    /// A packing read from a CSV file with header `x_m,y_m,z_m,r_m`.
    PackingFile(PackingFileDef),
    /// A face-centred cubic block of touching spheres.
    FccBlock(FccBlockDef),
}

fn zero3() -> [f64; 3] {
    [0.0; 3]
}

/// One particle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticleDef {
    /// Centre (m).
    pub position_m: [f64; 3],
    /// Radius (m).
    pub radius_m: f64,
    /// Material name.
    pub material: String,
    /// Initial velocity (m/s).
    #[serde(default = "zero3")]
    pub velocity_m_s: [f64; 3],
    /// Initial angular velocity (rad/s).
    #[serde(default = "zero3")]
    pub angular_velocity_rad_s: [f64; 3],
    /// Kinematic: keeps its velocities whatever the forces.
    #[serde(default)]
    pub fixed: bool,
    /// A tag groups can select (`Tag("…")`).
    #[serde(default)]
    pub tag: Option<String>,
}

/// A named set of particles.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupDef {
    /// Name loads, fixtures and outputs use (`all` is taken).
    pub name: String,
    /// Which particles.
    pub select: Selection,
}

/// How a group selects its particles (centres at the start of the run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Selection {
    /// Particle indices `from..to` (`to` excluded), counted through the sources.
    Range {
        /// First index.
        from: usize,
        /// One past the last index.
        to: usize,
    },
    /// These particle indices.
    Indices(Vec<usize>),
    /// Centres inside an axis-aligned box.
    Box {
        /// Lowest corner (m).
        min_m: [f64; 3],
        /// Highest corner (m).
        max_m: [f64; 3],
    },
    /// Centres inside a cylinder along a coordinate axis.
    Cylinder {
        /// Centre of the cylinder (m).
        center_m: [f64; 3],
        /// Axis: 0 (x), 1 (y) or 2 (z).
        axis: usize,
        /// Radius (m).
        radius_m: f64,
        /// Half its length along the axis (m).
        half_length_m: f64,
    },
    /// Particles of the sources (or explicit particles) carrying this tag.
    Tag(String),
}

/// A constant force and torque on every particle of a group.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadDef {
    /// Group name.
    pub group: String,
    /// Force on each particle of the group (N).
    #[serde(default = "zero3")]
    pub force_n: [f64; 3],
    /// Torque on each particle of the group (N·m).
    #[serde(default = "zero3")]
    pub torque_n_m: [f64; 3],
}

/// Prescribed velocities: the group's particles are kinematic (they keep these
/// velocities whatever the forces); zero velocities clamp them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixtureDef {
    /// Group name.
    pub group: String,
    /// Velocity (m/s).
    #[serde(default = "zero3")]
    pub velocity_m_s: [f64; 3],
    /// Angular velocity (rad/s).
    #[serde(default = "zero3")]
    pub angular_velocity_rad_s: [f64; 3],
}

/// A packing to generate (the packing generator's `PackSpec`, in scene form).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingBlock {
    /// The region filled.
    pub domain: DomainDef,
    /// Particle sizes.
    pub distribution: DistributionDef,
    /// Generation method.
    pub method: MethodDef,
    /// Random seed.
    #[serde(default)]
    pub seed: u64,
    /// Solid fraction aimed at (method-dependent), or the method's own.
    #[serde(default)]
    pub target_density: Option<f64>,
    /// Material name.
    pub material: String,
    /// Offset added to every generated centre (m).
    #[serde(default = "zero3")]
    pub origin_m: [f64; 3],
    /// A tag groups can select (`Tag("…")`) for every particle of this source.
    #[serde(default)]
    pub tag: Option<String>,
}

/// Packing domain. A cylinder stands on z = 0 with its axis on z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum DomainDef {
    /// Cylinder of radius and height (m).
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Height (m).
        height_m: f64,
    },
    /// Box with a corner at the origin (m).
    Box {
        /// Edge lengths (m).
        size_m: [f64; 3],
    },
}

/// Particle size distribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum DistributionDef {
    /// One radius.
    Mono {
        /// Radius (m).
        radius_m: f64,
    },
    /// Radii uniform in [min, max].
    Uniform {
        /// Smallest radius (m).
        min_radius_m: f64,
        /// Largest radius (m).
        max_radius_m: f64,
    },
}

/// Packing method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum MethodDef {
    /// Constructive (advancing front / sequential placement).
    Constructive,
    /// Collective rearrangement.
    Rearrange,
}

/// A packing read from a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PackingFileDef {
    /// CSV path, relative to the scene file's folder; header `x_m,y_m,z_m,r_m`.
    pub path: String,
    /// Material name.
    pub material: String,
    /// Offset added to every centre (m).
    #[serde(default = "zero3")]
    pub origin_m: [f64; 3],
    /// A tag groups can select (`Tag("…")`) for every particle of this source.
    #[serde(default)]
    pub tag: Option<String>,
}

/// An FCC block (see [`crate::pack::lattice::fcc_block`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FccBlockDef {
    /// Cubic cells along x, y, z (4 spheres each).
    pub cells: [usize; 3],
    /// Radius (m).
    pub radius_m: f64,
    /// Material name.
    pub material: String,
    /// Offset of the block's corner (m): the first centre is at origin + r.
    #[serde(default = "zero3")]
    pub origin_m: [f64; 3],
    /// Initial velocity of every particle (m/s).
    #[serde(default = "zero3")]
    pub velocity_m_s: [f64; 3],
    /// A tag groups can select (`Tag("…")`) for every particle of this source.
    #[serde(default)]
    pub tag: Option<String>,
}

/// A rigid plate or wall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlateDef {
    /// Name (outputs).
    pub name: String,
    /// Centre (m).
    pub center_m: [f64; 3],
    /// Half extents (m).
    pub half_extents_m: [f64; 3],
    /// Material name.
    pub material: String,
    /// Motion (default fixed).
    #[serde(default)]
    pub motion: MotionDef,
    /// Particle–plate sliding friction (thesis §5.3: 0.3).
    #[serde(default = "default_plate_friction")]
    pub friction: f64,
    /// Particle–plate viscous damping, fraction ζ of critical (c = 2ζ√(m S));
    /// default 0.2 (thesis §5.3) unless `restitution` is given. Give one or the other.
    #[serde(default)]
    pub damping_ratio: Option<f64>,
    /// Coefficient of restitution of a normal impact on the plate, in (0, 1]: the
    /// dashpot is the contact law's exact one for it, as between particles
    /// ([`crate::engine::contact::PlateContact::restitution`]).
    #[serde(default)]
    pub restitution: Option<f64>,
    /// Rigid: the contact stiffness is the particle's alone (E* = E/(1 − ν²)), the
    /// limit of an infinitely stiff plate; otherwise the plate's material counts
    /// ([`crate::engine::contact::PlateContact::rigid`]).
    #[serde(default)]
    pub rigid: bool,
    /// One z face cut to a concave arc, a curved loading jaw (ISRM's for the
    /// Brazilian test; [`crate::engine::contact::CurvedJaw`]): e.g.
    /// `jaw: (radius_m: 0.0375, face: -1)` on a top plate. Default flat.
    #[serde(default)]
    pub jaw: Option<crate::engine::contact::CurvedJaw>,
}

fn default_plate_friction() -> f64 {
    0.3
}

/// The plate damping ratio when a scene gives neither it nor a restitution.
pub const DEFAULT_PLATE_DAMPING_RATIO: f64 = 0.2;

/// How a plate moves (see [`crate::engine::plates::PlateMotion`]).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum MotionDef {
    /// Does not move.
    #[default]
    Fixed,
    /// Constant velocity.
    Velocity {
        /// Velocity (m/s).
        velocity_m_s: [f64; 3],
    },
    /// Servo towards a target force along one axis.
    ForceControlled {
        /// Axis index 0, 1, 2.
        axis: usize,
        /// Target force received from the particles along the axis (N).
        target_force_n: f64,
        /// Gain (m/s per N).
        gain_m_per_n_s: f64,
        /// Speed cap (m/s).
        max_speed_m_s: f64,
    },
}

/// Time step rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum TimeStepDef {
    /// A fraction of the critical step.
    Auto {
        /// In (0, 1].
        safety: f64,
        /// Resolution target: at least this many steps over the shortest contact at
        /// the approach speed (the step is lowered below the stability one if need
        /// be; docs/accuracy-cost.md). `None`: stability only.
        #[serde(default)]
        steps_per_contact: Option<f64>,
        /// The approach speed the target is for (m/s); `None`: estimated from the
        /// initial velocities, plate speeds and free fall over the scene's height.
        #[serde(default)]
        approach_speed_m_s: Option<f64>,
    },
    /// A given step, refused if above the critical one.
    Fixed {
        /// Step (s).
        dt_s: f64,
    },
    /// A given step, not checked (stability studies).
    Unchecked {
        /// Step (s).
        dt_s: f64,
    },
}

impl Default for TimeStepDef {
    fn default() -> Self {
        TimeStepDef::Auto {
            safety: crate::engine::world::DEFAULT_SAFETY,
            steps_per_contact: None,
            approach_speed_m_s: None,
        }
    }
}

/// When to stop: the first condition met ends the run. At least one of `time_s` and
/// `steps` must be given.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stop {
    /// Simulated time (s).
    #[serde(default)]
    pub time_s: Option<f64>,
    /// Number of steps.
    #[serde(default)]
    pub steps: Option<u64>,
    /// Kinetic energy (translation + rotation) below this (J), checked from
    /// `min_steps` on.
    #[serde(default)]
    pub kinetic_energy_below_j: Option<f64>,
    /// The largest bond stress ratio max(σ/σ̄c, τ/τ̄c) over intact bonds reaches this.
    #[serde(default)]
    pub bond_stress_ratio_above: Option<f64>,
    /// At least this many bonds have broken.
    #[serde(default)]
    pub bonds_broken_at_least: Option<usize>,
    /// Steps before the energy and stress conditions are checked.
    #[serde(default)]
    pub min_steps: u64,
}

/// What to record (files only when the run is given an output folder).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outputs {
    /// Record the time series every this many steps (and at the first and last step).
    #[serde(default = "default_every")]
    pub every_steps: u64,
    /// Particles whose position, velocity, angular velocity and force go to
    /// `particles.csv`.
    #[serde(default)]
    pub particles: Vec<usize>,
    /// Groups whose particles also go to `particles.csv` (`"all"`: every particle).
    #[serde(default)]
    pub groups: Vec<String>,
    /// Plate reactions and displacements to `plates.csv`.
    #[serde(default = "yes")]
    pub plate_forces: bool,
    /// Pairs whose contact and bond forces go to `pairs.csv`.
    #[serde(default)]
    pub pairs: Vec<[usize; 2]>,
    /// Energies and bond counts to `energies.csv`.
    #[serde(default = "yes")]
    pub energies: bool,
    /// VTK frames (particles, bonds) every this many steps, in `vtk/` with `particles.pvd`.
    #[serde(default)]
    pub vtk_every_steps: Option<u64>,
    /// `summary.json` with the run report.
    #[serde(default = "yes")]
    pub summary: bool,
}

fn default_every() -> u64 {
    100
}
fn yes() -> bool {
    true
}

impl Default for Outputs {
    fn default() -> Self {
        Outputs {
            every_steps: default_every(),
            particles: Vec::new(),
            groups: Vec::new(),
            plate_forces: true,
            pairs: Vec::new(),
            energies: true,
            vtk_every_steps: None,
            summary: true,
        }
    }
}
