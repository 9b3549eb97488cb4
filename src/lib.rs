//! dembond: a discrete element method engine for bonded-particle materials.
//!
//! Spheres bonded by Potyondy–Cundall parallel bonds, touching through Hertz–Mindlin or
//! linear spring–dashpot contacts, pressed by rigid plates. rapier3d's collision
//! pipeline lists the candidate pairs; dembond's explicit f64 stepper computes every
//! force. The physics is in `shared/reference/model.md`, the layout in
//! `docs/architecture.md`.
//!
//! ```
//! use dembond::bond::ParallelBond;
//! use dembond::effects::Effects;
//! use dembond::model::Material;
//! use dembond::state::Vec3;
//! use dembond::world::{ParticleSpec, WorldBuilder};
//!
//! // Two bonded concrete spheres of radius 1 mm; the second is pulled away at 1 mm/s.
//! let mut b = WorldBuilder::new();
//! let concrete = b.material(Material::THESIS_CONCRETE);
//! let mut a = ParticleSpec::new(Vec3::zeros(), 1e-3, concrete);
//! a.fixed = true;
//! let mut c = ParticleSpec::new(Vec3::new(2e-3, 0.0, 0.0), 1e-3, concrete);
//! c.fixed = true;
//! c.velocity = Vec3::new(1e-3, 0.0, 0.0);
//! b.particle(a);
//! b.particle(c);
//! b.bond = Some(ParallelBond::default()); // thesis Table 13: G_b 320 GPa, σ̄c 0.5 GPa
//! b.effects = Effects { plates: false, ..Effects::default() };
//! let mut w = b.build().unwrap();
//! assert_eq!(w.bonds.len(), 1);
//! w.run(1000).unwrap();
//! // Normal force k̄n A (d − d₀), tension positive, from the positions the last step
//! // started from (one step of 1 mm/s earlier).
//! let stretch = w.state.position[1].x - 2e-3 - 1e-3 * w.dt;
//! let kn_a = 320e9 / 2e-3 * std::f64::consts::PI * 1e-6;
//! assert!((w.bonds.loads[0].normal_force - kn_a * stretch).abs() < 1e-6 * kn_a * stretch);
//! ```
//!
//! Module map: [`model`] and [`state`] (struct-of-arrays data), [`broadphase`]
//! (rapier), [`contact`], [`bond`], [`integrate`], [`plates`], [`timestep`],
//! [`effects`], [`world`] (the stepper), [`measure`], [`experiments`] (cylinder
//! compression, three-particle study, specimens), [`pack`] (packings), [`scene`] (RON
//! scenes), [`output`] (CSV, VTK, plots, JSON), [`interrupt`], [`error`].

pub mod bond;
pub mod broadphase;
pub mod checkpoint;
pub mod contact;
pub mod csr;
pub mod effects;
pub mod embed;
pub mod error;
pub mod experiments;
pub mod integrate;
pub mod interrupt;
pub mod measure;
pub mod model;
pub mod output;
pub mod pack;
pub mod plates;
pub mod scene;
pub mod state;
pub mod timestep;
pub mod world;

pub use error::{DembondError, Problem, Result, check_non_negative, check_positive, check_range};
