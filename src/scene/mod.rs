//! Scenes: RON files that describe a whole run, checked before anything runs.
//!
//! A scene names its materials, particles (explicit list, FCC block, packing file or
//! generated packing), plates, contact law, bond law and formation rule, effects, time
//! step, stop conditions and outputs. docs/scenes.md documents the schema with a
//! commented example; `assets/*.ron` hold a scene for every built-in experiment.
//!
//! Included: the schema ([`schema`]), parsing with file:line:column errors, overrides,
//! the checks that list every problem with its field path and value ([`build`]), the
//! step loop with stop conditions and recorded outputs ([`run`]). Not included: the
//! physics (the [`crate::engine::world::World`] does it) and particle generation
//! ([`crate::pack`]; see [`packing`]).
//!
//! ```no_run
//! use std::path::Path;
//! let report = dembond::scene::run_scene_file(
//!     Path::new("assets/two_particle.ron"),
//!     Some(Path::new("out/two_particle")),
//!     &[("stop.steps".into(), "100".into())],
//! )?;
//! println!("{} steps, stopped by {}", report.steps, report.stop_reason);
//! # Ok::<(), dembond::DembondError>(())
//! ```

pub mod build;
pub mod groups;
pub mod packing;
pub mod run;
pub mod schema;

pub use build::{apply_overrides, build_world, build_world_and_outputs, load_scene, parse_scene};
pub use run::{
    Progress, RunHooks, SceneReport, SceneRun, max_bond_stress_ratio, run_world, run_world_split,
    run_world_with,
};
pub use schema::Scene;

use crate::error::Result;
use std::path::Path;

/// Loads, checks and runs a scene with overrides; relative paths in the scene are
/// taken from `base_dir`.
pub fn run_scene(
    scene: &Scene,
    base_dir: &Path,
    out_dir: Option<&Path>,
    overrides: &[(String, String)],
) -> Result<SceneRun> {
    let scene = apply_overrides(scene.clone(), overrides)?;
    let world = build_world(&scene, base_dir)?;
    run_world(&scene, world, out_dir)
}

/// Loads a scene file, applies `overrides` (`("stop.steps", "100")`), checks it and
/// runs it, writing outputs under `out_dir` when given. This is `dembond run`.
pub fn run_scene_file(
    path: &Path,
    out_dir: Option<&Path>,
    overrides: &[(String, String)],
) -> Result<SceneReport> {
    Ok(run_scene_file_world(path, out_dir, overrides)?.report)
}

/// Like [`run_scene_file`], also handing back the final world.
pub fn run_scene_file_world(
    path: &Path,
    out_dir: Option<&Path>,
    overrides: &[(String, String)],
) -> Result<SceneRun> {
    let scene = load_scene(path)?;
    let base = path.parent().unwrap_or(Path::new("."));
    run_scene(&scene, base, out_dir, overrides)
}

/// Loads and checks a scene file without running it: the world it would run.
pub fn check_scene_file(
    path: &Path,
    overrides: &[(String, String)],
) -> Result<crate::engine::world::World> {
    let scene = apply_overrides(load_scene(path)?, overrides)?;
    build_world(&scene, path.parent().unwrap_or(Path::new(".")))
}
