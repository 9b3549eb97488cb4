//! The laboratory: test protocols run on an [`crate::engine::world::World`] — the
//! uniaxial compression of the concrete cylinder with its outputs and checkpoints,
//! the Brazilian and triaxial tests on the same protocol, parametric sweeps, the
//! calibration of bond parameters, the three-particle study — and the
//! measurements they share (the thesis's lateral gauge). Not here: the engine's
//! physics, packings ([`crate::pack`]), files' formats ([`crate::io`]).

pub mod calibrate;
pub mod cylinder;
pub mod cylinder_checkpoint;
pub mod cylinder_output;
pub mod end_of_run;
pub mod measure;
pub mod membrane;
pub mod runner;
pub mod sweep;
pub mod three_particle;

pub use crate::stop::StopFlag;
