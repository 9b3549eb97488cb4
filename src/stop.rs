//! A run's stop request, below every layer that runs something (scenes, the lab):
//! set by whoever drives a run — the command line's signal handler, a test, a host
//! application — and polled by the run loops between steps or records.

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
