//! `mpirun -np N dembond cylinder …` (feature `mpi`): the compression test with its
//! world split over the MPI ranks. Rank 0 claims the folder, checks the options and a
//! resume, writes every output and prints; the others build the same specimen (or read
//! the same checkpoint) and only step. Not here: the split itself ([`crate::dist`]).

use super::{LabCommand, Manifest, RunFolder, check_cylinder_resume, cylinder_test};
use crate::dist::mpi::MpiComm;
use crate::dist::{Comm, DistOptions, agree};
use crate::error::{DembondError, Result};
use crate::lab::cylinder;

/// The compression (or Brazilian) test of `c` on every rank of `mpirun`.
pub(super) fn run_cylinder(c: &LabCommand) -> Result<()> {
    let a = c.a;
    let Some(mut comm) = MpiComm::init() else {
        return Err(DembondError::Other("MPI was already initialised".into()));
    };
    if !a.seeds.is_empty() {
        return Err(DembondError::Invalid(vec![crate::Problem::new(
            "--seeds",
            format!("{:?}", a.seeds),
            "a series of seeds does not run split over ranks yet: run it without mpirun, or one seed per mpirun",
        )]));
    }
    let mut opts = DistOptions {
        layout: a.decomposition.unwrap_or_default(),
        ..DistOptions::default()
    };
    // Every rank reads the same environment, so every rank refuses alike, before any
    // collective.
    if let Ok(v) = std::env::var("DEMBOND_DECOMPOSITION_SKIN_MM") {
        let mm = v.parse::<f64>().map_err(|_| {
            DembondError::Invalid(vec![crate::Problem::new(
                "DEMBOND_DECOMPOSITION_SKIN_MM",
                &v,
                "must be a length in mm, such as 0.5",
            )])
        })?;
        opts.decomposition_skin_m = Some(mm * 1e-3);
    }
    if comm.rank() == 0 {
        // Everything that can refuse the run, before any rank starts it.
        let prepared = prepare(c);
        if !agree(&mut comm, prepared.is_ok()) {
            return prepared.map(|_| ());
        }
        let (t, checkpoint, _folder) = prepared?;
        let out = super::run_one_cylinder_on(&t, &c.out, a.quiet, checkpoint, Some((comm, opts)))?;
        if out.summary.stop_reason == "interrupted" {
            return Err(super::interrupted_cylinder(&out, c));
        }
        return Ok(());
    }
    if !agree(&mut comm, false) {
        return Err(DembondError::Other(format!(
            "rank {}: rank 0 refused the run",
            comm.rank()
        )));
    }
    if a.resume {
        let loaded = crate::lab::cylinder_checkpoint::load(&c.out)?;
        crate::lab::cylinder_checkpoint::resume_split_quietly(loaded, comm, opts)?;
    } else {
        struct Quiet;
        impl cylinder::Observer for Quiet {}
        let t = cylinder_test(c)?;
        let s = cylinder::make_specimen(&t)?;
        cylinder::run_split(&t, &s, comm, opts, &mut Quiet)?;
    }
    Ok(())
}

type Checkpoint = (
    crate::engine::world::World,
    crate::lab::cylinder_checkpoint::SavedRun,
);

/// Rank 0's checks: the test, the folder (claimed, held for the run), the manifest,
/// or the checkpoint to resume.
fn prepare(c: &LabCommand) -> Result<(cylinder::CylinderTest, Option<Checkpoint>, RunFolder)> {
    let a = c.a;
    let t = if a.resume {
        None
    } else {
        Some(cylinder_test(c)?)
    };
    let folder = RunFolder::claim(&c.out, "--out", a.resume, a.overwrite)?;
    match t {
        Some(t) => {
            Manifest::new(c.name, &t, Vec::new())?.write(&c.out)?;
            Ok((t, None, folder))
        }
        None => {
            let loaded = check_cylinder_resume(c)?;
            if let Some(why) = &loaded.1.progress.stopped {
                return Err(DembondError::Other(format!(
                    "{}: the run had already stopped ({why}): nothing to resume",
                    c.out.display()
                )));
            }
            Ok((loaded.1.progress.test.clone(), Some(loaded), folder))
        }
    }
}
