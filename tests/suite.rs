//! Every integration test, one module per file of `tests/` (each file's first lines
//! say what it checks), built as one test crate.
//!
//! Why one crate and not one per file: each crate links the whole library, so 28 of
//! them spent about 70 s of the test command's build linking; and cargo runs test
//! crates one after another, so a file's last long test (the MPI build and runs of
//! `mpi`, 220 s; the split worlds of `dist`) left the second core idle. In one crate
//! libtest's two threads take every file's tests from one queue.
//!
//! `cargo test --release --test suite dist::` runs one file's tests.

/// The full name libtest knows the test `$f` of the calling file by (`FILE::$f` in
/// this crate): for the tests that run their own binary again as a child with
/// `--exact NAME`.
macro_rules! this_test {
    ($f:expr) => {{
        let path = module_path!();
        match path.split_once("::") {
            Some((_crate, module)) => format!("{module}::{}", $f),
            None => $f.to_string(),
        }
    }};
}

// The helpers some files share (examples/mpi_block.rs includes the first too).
#[path = "common/block.rs"]
mod common;
#[path = "common/vtk.rs"]
mod vtk;

mod bond_breakage;
mod brazilian;
mod checkpoint;
mod cli_fuzz;
mod cli_seeds;
mod compaction;
mod cylinder;
mod determinism;
mod dist;
mod effects;
mod embed;
mod energy;
mod hertz;
mod kill_resume;
mod lab_cli;
mod laws;
mod mpi;
mod output;
mod packing;
mod partial_refresh;
mod polydisperse;
mod reliability;
mod run_folder;
mod scene_fuzz;
mod scene_physics;
mod scenes;
mod stability;
mod three_particle;
mod triaxial;
