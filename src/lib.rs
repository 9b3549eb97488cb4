//! dembond: a discrete element method engine for bonded-particle materials.
//!
//! Spheres bonded by Potyondy–Cundall parallel bonds, touching through Hertz–Mindlin,
//! linear spring–dashpot or adhesive (DMT) contacts, pressed by rigid plates. rapier3d's
//! collision pipeline lists the candidate pairs; dembond's explicit f64 stepper computes
//! every force. The physics is in `shared/reference/model.md`, the layout in
//! `docs/architecture.md`.
//!
//! ```
//! use dembond::prelude::*;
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
//! assert_eq!(w.bonds().len(), 1);
//! w.run(1000).unwrap();
//! // Normal force k̄n A (d − d₀), tension positive, from the positions the last step
//! // started from (one step of 1 mm/s earlier).
//! let stretch = w.state().position[1].x - 2e-3 - 1e-3 * w.dt();
//! let kn_a = 320e9 / 2e-3 * std::f64::consts::PI * 1e-6;
//! assert!((w.bonds().load(0).normal_force - kn_a * stretch).abs() < 1e-6 * kn_a * stretch);
//! ```
//!
//! Layers (each depends only on those before it; `docs/architecture.md` has one line
//! per module):
//! - [`error`], [`atomic`], [`stop`]: problems naming field and value; whole-file
//!   writes; a run's stop request.
//! - [`engine`]: the core — model and state (struct-of-arrays), contact and bond laws,
//!   pair source (rapier), passes, kernel table, stepper, critical step, checkpoints.
//!   Always compiled; needs nothing of what follows.
//! - [`embed`]: the engine inside a host's rapier world.
//! - [`dist`]: the engine split over ranks (threads, or MPI with feature `mpi`), the
//!   same bits on any number of them.
//! - [`io`] (feature `io`): CSV, VTK, JSON, and with `plots` PNG/SVG.
//! - [`pack`] (feature `pack`): packings and lattices.
//! - [`scene`] (feature `scenes`): RON scene files.
//! - [`lab`] (feature `lab`): the laboratory tests (cylinder, calibration, …).
//! - [`cli`] (feature `cli`): the `dembond` command.

pub mod atomic;
pub mod dist;
pub mod embed;
pub mod engine;
pub mod error;
pub mod limits;
pub mod prelude;
pub mod stop;

#[cfg(feature = "cli")]
pub mod cli;
#[cfg(feature = "io")]
pub mod io;
#[cfg(feature = "lab")]
pub mod lab;
#[cfg(feature = "pack")]
pub mod pack;
#[cfg(feature = "scenes")]
pub mod scene;

pub use error::{DembondError, Problem, Result, check_non_negative, check_positive, check_range};
