//! The default cylinder test on its own specimen turned upside down, to tell whether
//! the extra damage at the bottom plate follows the packing or the set-up (the
//! bottom plate fixed, the top one driven).
//!
//! `cargo run --release --example mirrored_specimen -- OUT [STOP_BELOW_PEAK]` packs the
//! default preset's specimen, mirrors every centre about the specimen's mid-height
//! (z → z_min + z_max − z) and runs the default test on it with its outputs in OUT
//! (the same files as `dembond cylinder`); `STOP_BELOW_PEAK` defaults to 0.5, as the
//! crack-pattern runs of docs/validation.md. `RAYON_NUM_THREADS` sets the threads.
//! Compare `broken_bonds_by_height` in OUT/summary.json with the unmirrored run's:
//! if the damage moves to the top tenth, the packing decides where it goes.

use dembond::lab::cylinder::{self, CylinderTest};
use dembond::lab::cylinder_checkpoint;
use std::path::PathBuf;
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let Some(out) = args.get(1).map(PathBuf::from) else {
        eprintln!("usage: mirrored_specimen OUT [STOP_BELOW_PEAK]");
        return ExitCode::from(2);
    };
    let mut t = CylinderTest::preset("thesis-parameters").expect("preset");
    t.stop_below_peak = match args.get(2).map(|s| s.parse::<f64>()) {
        None => 0.5,
        Some(Ok(f)) => f,
        Some(Err(e)) => {
            eprintln!("STOP_BELOW_PEAK: {e}");
            return ExitCode::from(2);
        }
    };
    if let Err(e) = t.validate() {
        eprintln!("{e}");
        return ExitCode::from(2);
    }
    let stop = dembond::cli::interrupt::install();
    let r = cylinder::make_specimen(&t).and_then(|mut s| {
        let (zmin, zmax) = s.z_range();
        for c in &mut s.centers {
            c[2] = zmin + zmax - c[2];
        }
        cylinder_checkpoint::run_in_dir(&t, &s, &out, None, &stop)
    });
    match r {
        Ok(o) => {
            let s = &o.summary;
            println!(
                "peak {:.2} MPa at strain {:.5}; broken bonds by tenth of the height, bottom to top: {:?}",
                s.peak_stress_pa / 1e6,
                s.strain_at_peak,
                s.broken_bonds_by_height
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}
