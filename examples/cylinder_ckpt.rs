//! A small compression run with checkpoints, for the kill-and-resume test
//! (`tests/kill_resume.rs`) and for trying resume by hand.
//!
//! `cylinder_ckpt run DIR [MAX_STRAIN] [CHECKPOINT_EVERY_STEPS]` runs the `quick`
//! preset made smaller (a 12 × 5 mm cylinder of 1 mm spheres at 2 m/s, weak bonds) with its outputs
//! in DIR; `cylinder_ckpt resume DIR` continues it from its latest checkpoint. Ctrl-C
//! writes a checkpoint and closes the outputs. Prints `steps N records R stop REASON`.

use dembond::lab::cylinder::{self, CylinderTest};
use dembond::lab::cylinder_checkpoint;
use std::path::PathBuf;
use std::process::ExitCode;

/// The small test (also built by the test, which compares against it).
fn test(max_strain: f64, every: u64) -> CylinderTest {
    let mut t = CylinderTest::preset("quick").expect("preset");
    t.specimen_radius_m = 5e-3;
    t.specimen_height_m = 12e-3;
    t.loading_rate_m_s = 2.0;
    t.record_strain = 2e-5;
    t.max_strain = max_strain;
    t.vtk_frames = 8;
    // Weak bonds, so that bonds break (and the broken-bond log is checked) early.
    t.bond.tensile_strength_pa = 30e6;
    t.bond.shear_strength_pa = 15e6;
    t.checkpoint_every_steps = every;
    t.checkpoint_every_minutes = 0.0;
    t
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: cylinder_ckpt run|resume DIR [MAX_STRAIN] [CHECKPOINT_EVERY_STEPS]");
        return ExitCode::from(2);
    }
    let stop = dembond::cli::interrupt::install();
    let dir = PathBuf::from(&args[2]);
    let r = match args[1].as_str() {
        "run" => {
            let max_strain = args
                .get(3)
                .map_or(0.006, |s| s.parse().expect("MAX_STRAIN"));
            let every = args.get(4).map_or(200, |s| s.parse().expect("EVERY"));
            let t = test(max_strain, every);
            cylinder::make_specimen(&t)
                .and_then(|s| cylinder_checkpoint::run_in_dir(&t, &s, &dir, None, &stop))
        }
        "resume" => cylinder_checkpoint::resume(&dir, None, &stop),
        other => {
            eprintln!("unknown command {other}");
            return ExitCode::from(2);
        }
    };
    match r {
        Ok(out) => {
            println!(
                "steps {} records {} stop {}",
                out.summary.steps,
                out.records.len(),
                out.summary.stop_reason
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
