//! The laboratory: test protocols run on an [`crate::engine::world::World`] — the
//! uniaxial compression of the concrete cylinder with its outputs and checkpoints,
//! the calibration of bond parameters, the three-particle study — and the
//! measurements they share (the thesis's lateral gauge). Not here: the engine's
//! physics, packings ([`crate::pack`]), files' formats ([`crate::io`]).

pub mod calibrate;
pub mod cylinder;
pub mod cylinder_checkpoint;
pub mod cylinder_output;
pub mod measure;
pub mod three_particle;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A request to stop a run cleanly at its next record (outputs and checkpoint written):
/// set by whoever drives the run — the command line's signal handler, a test, a host
/// application — and polled by the lab's run loops. Clones share one request.
#[derive(Clone, Debug, Default)]
pub struct StopFlag(Arc<AtomicBool>);

impl StopFlag {
    /// A flag nobody has set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the runs polling this flag to stop.
    pub fn request(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether a stop was asked for.
    pub fn requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
