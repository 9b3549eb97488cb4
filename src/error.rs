//! Errors: every problem names the field (as a path) and the value.

use std::fmt;

/// One problem found in an input: the field's path, its value and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Path of the field, e.g. `materials[0].poisson_ratio`.
    pub path: String,
    /// The offending value, as written.
    pub value: String,
    /// What is wrong with it.
    pub message: String,
}

impl Problem {
    /// A problem with a value that has a `Display` form.
    pub fn new(path: impl Into<String>, value: impl fmt::Display, message: &str) -> Self {
        Problem {
            path: path.into(),
            value: value.to_string(),
            message: message.to_string(),
        }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} = {}: {}", self.path, self.value, self.message)
    }
}

/// Pushes a problem unless `v` is finite and > 0.
pub fn check_positive(errors: &mut Vec<Problem>, path: &str, v: f64) {
    if !(v.is_finite() && v > 0.0) {
        errors.push(Problem::new(path, v, "must be a finite number > 0"));
    }
}

/// Pushes a problem unless `v` is finite and ≥ 0.
pub fn check_non_negative(errors: &mut Vec<Problem>, path: &str, v: f64) {
    if !(v.is_finite() && v >= 0.0) {
        errors.push(Problem::new(path, v, "must be a finite number ≥ 0"));
    }
}

/// Pushes a problem unless `v` is finite and in `[lo, hi]`.
pub fn check_range(errors: &mut Vec<Problem>, path: &str, v: f64, lo: f64, hi: f64) {
    if !(v.is_finite() && v >= lo && v <= hi) {
        errors.push(Problem::new(path, v, &format!("must be in [{lo}, {hi}]")));
    }
}

/// The engine's error type.
#[derive(Debug, thiserror::Error)]
pub enum DembondError {
    /// The input (scene, builder call) has one or more problems; nothing ran.
    #[error("invalid input:\n{}", list(.0))]
    Invalid(Vec<Problem>),
    /// The requested time step is above the critical one.
    #[error(
        "time step {requested_s:e} s is above the critical time step {critical_s:e} s \
         (limited by particle {particle}, {limit}); use at most {critical_s:e} s"
    )]
    TimeStepTooLarge {
        /// The step asked for (s).
        requested_s: f64,
        /// The computed critical step (s).
        critical_s: f64,
        /// The particle whose stiffness limits the step.
        particle: usize,
        /// What limits it.
        limit: String,
    },
    /// A non-finite value appeared in the state.
    #[error(
        "non-finite {quantity} of particle {particle} at step {step} (t = {time_s:e} s): {value}"
    )]
    NonFinite {
        /// Which quantity (position, velocity, force, ...).
        quantity: &'static str,
        /// Particle index.
        particle: usize,
        /// Step at which it was found.
        step: u64,
        /// Simulated time (s).
        time_s: f64,
        /// The value found.
        value: String,
    },
    /// A scene file could not be read as the schema says (syntax, unknown field,
    /// wrong type): where and what.
    #[error("{file}:{line}:{column}: {message}")]
    Parse {
        /// The file (or a label for text that did not come from a file).
        file: String,
        /// Line, from 1.
        line: usize,
        /// Column, from 1.
        column: usize,
        /// What is wrong (names the field for unknown or missing fields).
        message: String,
    },
    /// Input/output failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A checkpoint file cannot be used (missing, truncated, corrupt, another format
    /// version or another kind of run): which file and what is wrong.
    #[error("checkpoint {}: {problem}", path.display())]
    Checkpoint {
        /// The checkpoint file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        problem: String,
    },
    /// A run stopped on request (a signal, a stop flag) with its outputs, and where it
    /// has one its checkpoint, written: what stopped and how to continue. The command
    /// line exits with status 3 for it.
    #[error("interrupted: {0}")]
    Interrupted(String),
    /// A physics sanity check failed during a run ([`crate::engine::sanity`]): which
    /// check, where, what was seen, and how to turn it off.
    #[error(
        "physics check {check} failed at step {step} (t = {time_s:e} s): {message}; if this is intended, allow it with {switch}"
    )]
    PhysicsCheck {
        /// The check ([`crate::engine::sanity::Allow::name`]).
        check: &'static str,
        /// Step at which it failed.
        step: u64,
        /// Simulated time (s).
        time_s: f64,
        /// What was seen, with the numbers.
        message: String,
        /// How to turn the check off.
        switch: String,
    },
    /// Anything else, described.
    #[error("{0}")]
    Other(String),
}

/// Exit status of a command that finished.
pub const EXIT_FINISHED: u8 = 0;
/// Exit status of a command that failed: bad input (nothing ran) or an error.
pub const EXIT_FAILED: u8 = 1;
/// Exit status of a run stopped by SIGINT, SIGTERM or SIGHUP with its outputs (and
/// checkpoint, where the command keeps one) written.
pub const EXIT_INTERRUPTED: u8 = 3;

fn list(p: &[Problem]) -> String {
    p.iter()
        .map(|p| format!("  - {p}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Result with [`DembondError`].
pub type Result<T> = std::result::Result<T, DembondError>;
