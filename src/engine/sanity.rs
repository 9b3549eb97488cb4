//! Physics sanity checks, on by default, each with a switch ([`Allow`]): what a run
//! refuses to go on with instead of producing garbage with exit status 0.
//!
//! - **Start-up overlap** (at build, [`crate::engine::world::WorldBuilder`], so also
//!   by `dembond run --check`): a sphere–sphere or sphere–plate overlap at the start
//!   deeper than the builder's `max_initial_overlap` times the smaller radius (default
//!   0.02) is refused, naming the pairs: such a pair starts with the force of a deeply
//!   compressed spring and throws the sphere out (a sphere half inside a plate left at
//!   555 m/s).
//! - **Fast particles** (in the step): a particle that moves, in one step, more than
//!   half the Verlet skin *and* more than [`FAST_STEP_FRACTION_OF_RADIUS`] of its radius,
//!   or a plate that moves more than half the skin, is an error. The pair lists stay
//!   valid either way (they are rebuilt before the next force evaluation), but a
//!   sphere that moves a fair fraction of its size per step meets walls and other
//!   spheres at an overlap the step never resolved, or passes through them between two
//!   force evaluations (a 10⁴ m/s impact tunnelled through a plate). The radius
//!   allowance keeps a deliberately thin skin from refusing a well-resolved impact (a
//!   32 m/s impact at 3 % of the radius per step, through a skin of 1 % of it,
//!   rebounds at the asked restitution: tests/stability.rs). Checked only on the steps
//!   that trigger a rebuild, the only ones where half the skin can be passed: free
//!   otherwise.
//! - **Energy growth** (every [`ENERGY_CHECK_EVERY_STEPS`] steps): kinetic energy above
//!   [`Sanity::energy_growth_factor`] times all the energy the system can have drawn on
//!   — its kinetic and elastic (bond and contact) energy at the first check, the gravity
//!   potential released since, and the work put in since by plates, prescribed-velocity
//!   (fixed) particles and external loads — is named as a blow-up. Damping and friction
//!   only take energy out, so a physical run stays below factor 1 (up to the leapfrog's
//!   small energy error); an unstable one grows exponentially past it.
//! - **Above the critical step** (at every pair-list rebuild): contacts that formed
//!   since the build can lower the critical step below the time step (a radius-ratio-10
//!   settling did). That is an error unless allowed, or unless the step was set by
//!   [`crate::engine::world::TimeStep::Unchecked`]; when allowed it is a warning in
//!   [`World::warnings`], which the summaries carry.
//!
//! Not here: input validation (each builder's `validate`), resource limits (the
//! commands' `limits`), non-finite values (always an error, [`super::world::step`]).
//!
//! [`World::warnings`]: crate::engine::world::World::warnings

use serde::{Deserialize, Serialize};

/// How often (in steps) the energy-growth check runs: one pass over the particles,
/// negligible against the step's own passes at this interval.
pub const ENERGY_CHECK_EVERY_STEPS: u64 = 16;

/// A particle may move this fraction of its radius in one step even through a thinner
/// skin (the fast-particle check).
pub const FAST_STEP_FRACTION_OF_RADIUS: f64 = 0.05;

/// A check a run may be allowed to pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Allow {
    /// Start-up overlaps deeper than the builder's `max_initial_overlap`.
    StartOverlap,
    /// A particle or plate moving more than half the skin in one step.
    FastParticles,
    /// Kinetic energy growing beyond what was put in.
    EnergyGrowth,
    /// A time step above the critical step of contacts formed during the run (then a
    /// warning).
    AboveCritical,
}

impl Allow {
    /// The name in scene files (`checks: (allow: [fast_particles])`) and, with `-` for
    /// `_`, on the command line (`--allow fast-particles`).
    pub fn name(self) -> &'static str {
        match self {
            Allow::StartOverlap => "start_overlap",
            Allow::FastParticles => "fast_particles",
            Allow::EnergyGrowth => "energy_growth",
            Allow::AboveCritical => "above_critical",
        }
    }
}

/// Which sanity checks a world runs, and their thresholds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sanity {
    /// Kinetic energy may reach this many times the energy available before it is
    /// named a blow-up. Default 2.
    pub energy_growth_factor: f64,
    /// The checks turned off (an above-critical step then becomes a warning).
    pub allow: Vec<Allow>,
}

impl Default for Sanity {
    fn default() -> Self {
        Sanity {
            energy_growth_factor: 2.0,
            allow: Vec::new(),
        }
    }
}

impl Sanity {
    /// Whether `check` is turned off.
    pub fn allows(&self, check: Allow) -> bool {
        self.allow.contains(&check)
    }

    /// Problems with the thresholds, under `path`.
    pub fn validate(&self, path: &str, problems: &mut Vec<crate::Problem>) {
        if !(self.energy_growth_factor.is_finite() && self.energy_growth_factor >= 1.0) {
            problems.push(crate::Problem::new(
                format!("{path}.energy_growth_factor"),
                self.energy_growth_factor,
                "must be a finite number ≥ 1 (kinetic energy cannot physically exceed the energy available)",
            ));
        }
    }

    /// How to turn `check` off, for error messages.
    pub fn switch(check: Allow) -> String {
        format!(
            "`checks: (allow: [{}])` in a scene, `--allow {}` on the command line",
            check.name(),
            check.name().replace('_', "-")
        )
    }
}

/// What the energy-growth check compares against, taken at its first run.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct EnergyBaseline {
    /// Kinetic + bond strain + contact strain energy at the baseline (J).
    pub(crate) stored_j: f64,
    /// Gravity potential at the baseline (J).
    pub(crate) gravity_potential_j: f64,
    /// Plate work at the baseline (J).
    pub(crate) plate_work_j: f64,
}

/// What the energy-growth check compares with a baseline: the kinetic energy and
/// gravity potential now, the plate work and the work put in by fixed particles and
/// loads since the baseline.
#[derive(Clone, Copy, Debug)]
pub(crate) struct EnergyNow {
    pub(crate) kinetic_j: f64,
    pub(crate) gravity_potential_j: f64,
    pub(crate) plate_work_j: f64,
    pub(crate) work_in_j: f64,
}

/// Where and with which step a run is checked, for the message.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CheckedAt {
    pub(crate) step: u64,
    pub(crate) time_s: f64,
    pub(crate) dt_s: f64,
    pub(crate) critical_s: f64,
}

/// The energy-growth check (module docs): kinetic energy against `factor` times all
/// the energy available since the baseline. One world runs it on its own sums; a world
/// split over ranks on the sums over every rank ([`crate::dist`]).
pub(crate) fn check_energy_growth(
    b: &EnergyBaseline,
    now: &EnergyNow,
    factor: f64,
    at: CheckedAt,
) -> crate::error::Result<()> {
    let kinetic = now.kinetic_j;
    let terms = [
        b.stored_j,
        b.gravity_potential_j - now.gravity_potential_j,
        now.plate_work_j - b.plate_work_j,
        now.work_in_j,
    ];
    let available: f64 = terms.iter().sum();
    let limit = factor * available.max(0.0);
    // Near rest the terms nearly cancel and the leapfrog's bookkeeping (forces at
    // whole steps, velocities at half steps) leaves round-off of their size: a
    // tolerance of 5 % of their magnitudes keeps that from counting, where a
    // blow-up grows by orders of magnitude past all of them.
    let floor = 0.05 * terms.iter().map(|t| t.abs()).sum::<f64>() + 1e-300;
    if kinetic > limit + floor || !kinetic.is_finite() {
        return Err(crate::error::DembondError::PhysicsCheck {
            check: Allow::EnergyGrowth.name(),
            step: at.step,
            time_s: at.time_s,
            message: format!(
                "kinetic energy {kinetic:e} J is {:.3e} times the energy available ({available:e} J: the kinetic and elastic energy at the run's first step, the gravity potential released and the work of plates, fixed particles and loads since); the integration is unstable (time step {:e} s, critical {:e} s)",
                kinetic / available.max(f64::MIN_POSITIVE),
                at.dt_s,
                at.critical_s
            ),
            switch: Sanity::switch(Allow::EnergyGrowth),
        });
    }
    Ok(())
}

/// The energy-growth watch of a world: its baseline and the work put in by fixed
/// particles and external loads since the world was built or loaded.
#[derive(Clone, Debug, Default)]
pub(crate) struct EnergyWatch {
    pub(crate) baseline: Option<EnergyBaseline>,
    pub(crate) work_in_j: f64,
}
