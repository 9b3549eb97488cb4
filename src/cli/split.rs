//! `mpirun -np N dembond COMMAND …` (feature `mpi`): the lab commands and `run` with
//! their worlds split over the MPI ranks. Rank 0, the leader, runs the command as one
//! process would (checks, folders, outputs, printing, series of seeds, pressures,
//! sweep values and calibration trials); each compression, triaxial or Brazilian test
//! and each scene it runs, it first hands to the other ranks as a [`Job`], and the run
//! is then split over all of them. The others [`follow`]: they wait for a job, are
//! handed their part of the world rank 0 builds (or read their share of the
//! checkpoint), step it writing nothing, and wait for the next, until the leader says
//! it is done. Not here: the split itself
//! ([`crate::dist`]).

use std::cell::RefCell;
use std::path::{Path, PathBuf};

use crate::dist::mpi::MpiComm;
use crate::dist::{Comm, DistOptions, Layout};
use crate::error::{DembondError, Result};
use crate::lab::cylinder::CylinderTest;
use serde::{Deserialize, Serialize};

/// What the leader hands the other ranks.
#[derive(Serialize, Deserialize)]
enum Job {
    /// A test on a freshly built specimen.
    Run {
        test: Box<CylinderTest>,
        layout: Layout,
    },
    /// A test resumed from the checkpoint in this folder.
    Resume { dir: PathBuf, layout: Layout },
    /// A scene (RON, its overrides and allowances applied); rank 0 builds its world.
    Scene { ron: String, layout: Layout },
    /// The command has ended: stop following.
    Done,
}

/// Rank 0's ranks and the decomposition its tests use.
struct Leader {
    comm: MpiComm,
    opts: DistOptions,
}

thread_local! {
    /// Set on rank 0 of an `mpirun` for the command's run (MPI calls come from the
    /// thread that initialised it: this one).
    static LEADER: RefCell<Option<Leader>> = const { RefCell::new(None) };
}

/// `r`, after telling the ranks waiting to start a run that this one cannot, if it is
/// an error ([`crate::dist::first_unready`]).
fn unready_on_error<T>(comm: &mut MpiComm, r: Result<T>) -> Result<T> {
    if r.is_err() {
        crate::dist::first_unready(comm, false);
    }
    r
}

/// The decomposition's options every rank reads alike: the layout, and the skin from
/// `--decomposition-skin-mm` (`skin_mm`) or else `DEMBOND_DECOMPOSITION_SKIN_MM` (a
/// bad value refused, naming the flag or the variable).
fn options(layout: Layout, skin_mm: Option<f64>) -> Result<DistOptions> {
    let mut opts = DistOptions {
        layout,
        ..DistOptions::default()
    };
    if let Some(mm) = skin_mm {
        if !(mm.is_finite() && mm > 0.0) {
            return Err(DembondError::Invalid(vec![crate::Problem::new(
                "--decomposition-skin-mm",
                mm.to_string(),
                "must be a length above 0 mm, such as 0.5",
            )]));
        }
        opts.decomposition_skin_m = Some(mm * 1e-3);
    } else if let Ok(v) = std::env::var("DEMBOND_DECOMPOSITION_SKIN_MM") {
        let mm = v.parse::<f64>().map_err(|_| {
            DembondError::Invalid(vec![crate::Problem::new(
                "DEMBOND_DECOMPOSITION_SKIN_MM",
                &v,
                "must be a length in mm, such as 0.5",
            )])
        })?;
        opts.decomposition_skin_m = Some(mm * 1e-3);
    }
    if let Ok(v) = std::env::var("DEMBOND_OVERLAP") {
        opts.overlap = match v.as_str() {
            "on" => true,
            "off" => false,
            _ => {
                return Err(DembondError::Invalid(vec![crate::Problem::new(
                    "DEMBOND_OVERLAP",
                    &v,
                    "must be on or off",
                )]));
            }
        };
    }
    Ok(opts)
}

/// Runs `command` under `mpirun`: on rank 0 as the leader (with `layout` and the
/// decomposition skin `skin_mm` for its tests), on the others by following it. Every
/// rank returns when the command has ended on rank 0.
pub(super) fn run_ranks(
    layout: Layout,
    skin_mm: Option<f64>,
    command: impl FnOnce() -> Result<()>,
) -> Result<()> {
    let Some(mut comm) = MpiComm::init() else {
        return Err(DembondError::Other("MPI was already initialised".into()));
    };
    // Every rank parses the same command line and reads the same environment, so
    // every rank refuses alike, before any collective.
    let opts = options(layout, skin_mm)?;
    if comm.rank() != 0 {
        // A Ctrl-C reaches every rank: the followers must outlive it and stop where
        // rank 0 says (the run's records agree on it).
        crate::cli::interrupt::install_quietly();
        return follow(&mut comm, &opts);
    }
    LEADER.with(|l| *l.borrow_mut() = Some(Leader { comm, opts }));
    let r = command();
    let leader = LEADER.with(|l| l.borrow_mut().take());
    if let Some(mut l) = leader {
        send(&mut l.comm, Some(&Job::Done));
    }
    r
}

/// Whether this process leads split tests (rank 0 of an `mpirun`).
pub(super) fn leading() -> bool {
    LEADER.with(|l| l.borrow().is_some())
}

/// On the leader: hands the other ranks the test `t` (resumed from `resume_dir` if
/// given), then runs `f` with the ranks and the options to split it over. `None`
/// when this process does not lead: `f` is not called.
pub(super) fn lead<T>(
    t: &CylinderTest,
    resume_dir: Option<&Path>,
    f: impl FnOnce(&mut MpiComm, DistOptions) -> Result<T>,
) -> Option<Result<T>> {
    let job = |layout| match resume_dir {
        Some(dir) => Job::Resume {
            dir: dir.to_path_buf(),
            layout,
        },
        None => Job::Run {
            test: Box::new(t.clone()),
            layout,
        },
    };
    lead_job(job, f)
}

/// [`lead`] for the scene `scene`.
pub(super) fn lead_scene<T>(
    scene: &crate::scene::Scene,
    f: impl FnOnce(&mut MpiComm, DistOptions) -> Result<T>,
) -> Option<Result<T>> {
    let ron = match ron::to_string(scene) {
        Ok(r) => r,
        Err(e) => return Some(Err(DembondError::Other(format!("the scene as RON: {e}")))),
    };
    let job = |layout| Job::Scene { ron, layout };
    lead_job(job, f)
}

fn lead_job<T>(
    job: impl FnOnce(Layout) -> Job,
    f: impl FnOnce(&mut MpiComm, DistOptions) -> Result<T>,
) -> Option<Result<T>> {
    LEADER.with(|l| {
        let mut guard = l.borrow_mut();
        let leader = guard.as_mut()?;
        send(&mut leader.comm, Some(&job(leader.opts.layout)));
        Some(f(&mut leader.comm, leader.opts.clone()))
    })
}

/// Rank 0's job on every rank (`job` given on rank 0 only). Collective.
fn send(comm: &mut MpiComm, job: Option<&Job>) -> Option<Job> {
    let mine = job.map_or_else(Vec::new, |j| {
        postcard::to_allocvec(j).expect("a job always encodes")
    });
    let got = comm.all_gather(mine);
    if job.is_some() {
        return None;
    }
    Some(postcard::from_bytes(&got[0]).expect("rank 0 sends a job"))
}

/// A rank other than 0: runs each job the leader hands out, writing nothing, until it
/// is done. A job that fails here has failed on rank 0 too (every rank stops at the
/// same step), which says why; the first such error is returned at the end.
fn follow(comm: &mut MpiComm, base: &DistOptions) -> Result<()> {
    let options = |layout| -> Result<DistOptions> {
        Ok(DistOptions {
            layout,
            ..base.clone()
        })
    };
    let mut first_error = None;
    loop {
        let job = send(comm, None).expect("a follower receives");
        let r = match job {
            Job::Done => break,
            // Rank 0 makes the specimen and hands this rank its part of the world. A rank
            // that cannot start (rank 0's specimen or outputs, a checkpoint share this
            // rank cannot read) says so to the others, waiting to start, and the run
            // stops on every rank.
            Job::Run { test, layout } => options(layout).and_then(|opts| {
                crate::lab::cylinder_checkpoint::run_split_quietly(&test, &mut *comm, opts)
                    .map(|_| ())
            }),
            Job::Resume { dir, layout } => options(layout).and_then(|opts| {
                crate::lab::cylinder_checkpoint::resume_split_quietly(&dir, &mut *comm, opts)
                    .map(|_| ())
            }),
            // Rank 0 builds the world (its files read from its folder) and resolves the
            // particles its outputs name; this rank is handed its part and that list.
            Job::Scene { ron, layout } => {
                options(layout).and_then(|opts| match ron::from_str::<crate::scene::Scene>(&ron) {
                    Ok(scene) => {
                        let hooks = crate::scene::RunHooks::default();
                        crate::scene::run::run_world_split(
                            &scene, None, &mut *comm, opts, None, hooks,
                        )
                        .map(|_| ())
                    }
                    Err(e) => unready_on_error(
                        comm,
                        Err(DembondError::Other(format!("the scene from rank 0: {e}"))),
                    ),
                })
            }
        };
        if let Err(e) = r {
            // Named by its rank once (the split's own errors already say which rank).
            let me = format!("rank {}: ", comm.rank());
            let text = e.to_string();
            let named = if text.starts_with(&me) {
                text
            } else {
                format!("{me}{text}")
            };
            first_error.get_or_insert(DembondError::Other(named));
        }
    }
    first_error.map_or(Ok(()), Err)
}
