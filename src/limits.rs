//! Resource limits, checked against estimates before anything is allocated or run: the
//! particle count of a packing or a generated block, the steps of a run, the bytes its
//! outputs will take, the VTK frames, the worker threads. A request above a limit is
//! refused with the estimate, the limit and the option that raises it, instead of an
//! allocation abort, a hang or a disk filled with CSV.
//!
//! The limits are process-wide settings: the command line sets them once from its
//! options (`--max-particles`, `--max-steps`, `--max-output-gb`, `--max-frames`); a
//! program embedding dembond gets the defaults or calls [`set`]. They never change a
//! result, only whether a run starts. Not here: input validation (each type's
//! `validate`), physics checks ([`crate::engine::sanity`]).

use crate::error::{DembondError, Problem, Result};
use std::sync::RwLock;

/// The limits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Most particles a packing, a scene or a test may have (default 10⁷: about 100
    /// GB at the measured 9.5 KB per particle while building).
    pub max_particles: f64,
    /// Most steps a run may need to reach its stop rule (default 10⁹; the paper
    /// cylinder takes 6.4 × 10⁵).
    pub max_steps: f64,
    /// Most bytes of output a run may write (default 50 GB).
    pub max_output_bytes: f64,
    /// Most VTK frames a run may write (default 10⁴).
    pub max_frames: f64,
}

impl Default for Limits {
    fn default() -> Self {
        DEFAULT
    }
}

/// The defaults.
pub const DEFAULT: Limits = Limits {
    max_particles: 1e7,
    max_steps: 1e9,
    max_output_bytes: 50e9,
    max_frames: 1e4,
};

/// Most worker threads `--threads` accepts: 256 or 4 per core, whichever is more
/// (rayon starts them all at once; 10⁸ asked hung the machine).
pub fn max_threads() -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (4 * cores).max(256)
}

static CURRENT: RwLock<Limits> = RwLock::new(DEFAULT);

/// Sets the process-wide limits.
pub fn set(l: Limits) {
    *CURRENT.write().unwrap_or_else(|e| e.into_inner()) = l;
}

/// The process-wide limits.
pub fn current() -> Limits {
    *CURRENT.read().unwrap_or_else(|e| e.into_inner())
}

impl Limits {
    /// Refuses `estimate` particles for `what` (a field path) above the limit.
    pub fn check_particles(&self, what: &str, estimate: f64) -> Result<()> {
        check(
            what,
            estimate,
            self.max_particles,
            "--max-particles",
            " particles",
        )
    }

    /// Refuses a run of `estimate` steps.
    pub fn check_steps(&self, what: &str, estimate: f64) -> Result<()> {
        check(
            what,
            estimate,
            self.max_steps,
            "--max-steps",
            " steps (the time step, the stop rule or a material's stiffness may be off)",
        )
    }

    /// Refuses outputs of `bytes` bytes.
    pub fn check_output(&self, what: &str, bytes: f64) -> Result<()> {
        check(
            what,
            bytes,
            self.max_output_bytes,
            "--max-output-gb",
            " bytes of output",
        )
    }

    /// Refuses `frames` VTK frames.
    pub fn check_frames(&self, what: &str, frames: f64) -> Result<()> {
        check(what, frames, self.max_frames, "--max-frames", " frames")
    }
}

/// `estimate` for `what` against `limit`: refused with the estimate, the limit (in
/// `unit`) and the `option` that raises it when above it or not finite.
fn check(what: &str, estimate: f64, limit: f64, option: &str, unit: &str) -> Result<()> {
    if estimate.is_finite() && estimate <= limit {
        return Ok(());
    }
    Err(DembondError::Invalid(vec![Problem::new(
        what,
        format!("{estimate:.4e} (estimated)"),
        &format!(
            "above the limit of {limit:.4e}{unit}; raise it with {option} if this is intended"
        ),
    )]))
}
