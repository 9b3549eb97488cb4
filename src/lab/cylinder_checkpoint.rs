//! Checkpoints and resume of a compression run, and its stress–strain CSV written so a
//! killed run never leaves it torn.
//!
//! A run in a folder ([`run_in_dir`]) writes `checkpoint.bin` there (see
//! [`crate::engine::checkpoint`] for the format) every [`CylinderTest::checkpoint_every_steps`]
//! steps and every [`CylinderTest::checkpoint_every_minutes`] minutes, on Ctrl-C
//! (then the outputs are closed and the run returns "interrupted"), and once at the end
//! marked as stopped. [`resume`] goes on from the latest checkpoint: the CSV is cut back
//! to the records of the checkpoint, the PVD collections to its frames (later VTK
//! frames are written again, with the same numbers), and the run ends with the outputs
//! an uninterrupted run writes (same records, frames and final state, bit for bit; the
//! summary's wall times differ).
//!
//! # The CSV: rewritten whole, atomically
//!
//! [`crate::io::CsvLog`] appends each batch with one `write`; a `SIGKILL` inside a
//! write that crosses a page boundary can cut it short (the output layer measured about
//! 1 in 100 kills of a process that does nothing but write), leaving a last line cut in
//! the middle of a number. `read_records` and `reopen_*` skip it, but a spreadsheet or
//! `pandas` would read the cut number as a valid, wrong value. That does not meet "ends
//! at a complete record", so [`WholeCsv`] keeps the (small) text in memory and replaces
//! the file atomically (temporary file, fsync, rename) after each batch: a reader sees
//! the previous batch or the new one, never a cut line. The cost is writing the file
//! again per batch: batches grow with the file (at least 50 records, at least 1/20 of
//! those written), so the bytes written stay under ~40× the final size — 1000 records
//! of ~200 bytes (the thesis's run) are 20 rewrites, 2 MB, a few fsyncs, nothing next to
//! hours of stepping. Resuming needs no truncation: the checkpoint holds every record
//! and the file is rewritten from them.

use super::cylinder::{CylinderTest, Outcome, RunProgress, Specimen, continue_run, run};
use super::cylinder_output::{FileObserver, ProgressFn, write_final};
use crate::engine::checkpoint;
use crate::engine::world::World;
use crate::error::{DembondError, Result};
use crate::io::write_atomic;
use crate::lab::StopFlag;
use crate::lab::runner::CheckpointFile;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The checkpoint's file name in a run's folder.
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
/// The checkpoint kind of a compression run.
pub const KIND: &str = "cylinder";

/// What a compression run's checkpoint holds besides the world (wire order matters:
/// [`SavedRunRef`] must match it).
#[derive(Deserialize)]
pub struct SavedRun {
    /// The run's own state.
    pub progress: RunProgress,
    /// VTK frames written so far.
    pub frames: u64,
}

#[derive(Serialize)]
struct SavedRunRef<'a> {
    progress: &'a RunProgress,
    frames: u64,
}

/// Writes a run's checkpoint into `dir` atomically.
pub fn save(dir: &Path, w: &World, p: &RunProgress, frames: u64) -> Result<()> {
    let f = file(dir, p, frames)?;
    checkpoint::save_encoded(&f.path, w, f.kind, &f.extra)
}

/// The checkpoint of the run in `dir` at `p` with `frames` VTK frames written, for
/// [`crate::lab::runner::Runner::save_checkpoint`] (one world or split).
pub fn file(dir: &Path, p: &RunProgress, frames: u64) -> Result<CheckpointFile> {
    Ok(CheckpointFile {
        path: dir.join(CHECKPOINT_FILE),
        kind: KIND,
        extra: checkpoint::encode_extra(&SavedRunRef {
            progress: p,
            frames,
        })?,
    })
}

/// Reads the checkpoint of the run in `dir`, written by one process or split over
/// any number of ranks ([`crate::dist::load_checkpoint`]).
pub fn load(dir: &Path) -> Result<(World, SavedRun)> {
    crate::dist::load_checkpoint_with(dir.join(CHECKPOINT_FILE), KIND, |s: &SavedRun| {
        s.progress.test.pair_source
    })
}

/// Runs a test with its outputs in `dir`: the CSV and VTK frames while it runs,
/// checkpoints as the test asks, and the summary, plots and pictures at the end (also
/// after an interrupt, with the records so far). A checkpoint left in `dir` by an
/// earlier run is removed first. A `stop` request ends it at the next record with
/// every output written and `stop_reason` "interrupted".
pub fn run_in_dir(
    t: &CylinderTest,
    s: &Specimen,
    dir: &Path,
    progress: Option<ProgressFn>,
    stop: &StopFlag,
) -> Result<Outcome> {
    let mut obs = FileObserver::create(dir)?;
    obs.progress = progress;
    obs.stop = stop.clone();
    let out = run(t, s, &mut obs);
    finish(dir, &mut obs, out)
}

/// Continues the run in `dir` from its latest checkpoint to the stop rule, and writes
/// the final outputs as [`run_in_dir`] does. Refused with a clear error when the
/// checkpoint is missing or damaged, when the run had already stopped, or when the
/// outputs in `dir` hold less than the checkpoint says was written.
pub fn resume(dir: &Path, progress: Option<ProgressFn>, stop: &StopFlag) -> Result<Outcome> {
    resume_loaded(dir, load(dir)?, progress, stop)
}

/// [`resume`] from the checkpoint of `dir` already [`load`]ed (a caller that looked
/// at it first, e.g. to check it against the folder's manifest, reads it once).
pub fn resume_loaded(
    dir: &Path,
    (mut w, saved): (World, SavedRun),
    progress: Option<ProgressFn>,
    stop: &StopFlag,
) -> Result<Outcome> {
    let path = dir.join(CHECKPOINT_FILE);
    // Sanity checks and the pair source are the run's options, not part of the
    // world's checkpoint ([`load`] made its source already; a world loaded otherwise
    // is switched to it).
    w.set_sanity(saved.progress.test.checks.clone())?;
    w.use_pair_source(saved.progress.test.pair_source);
    if let Some(why) = &saved.progress.stopped {
        return Err(DembondError::Checkpoint {
            path,
            problem: format!("the run had already stopped ({why}): nothing to resume"),
        });
    }
    let mut obs =
        FileObserver::reopen(dir, &saved.progress.records, saved.frames, w.state().time_s)?;
    obs.progress = progress;
    obs.stop = stop.clone();
    let out = continue_run(w, saved.progress, &mut obs);
    finish(dir, &mut obs, out)
}

/// [`run_in_dir`] with the world split over the ranks of `comm`, on rank 0 (the
/// other ranks call [`run_split_quietly`]). Every rank first says whether it is ready
/// (rank 0: its outputs open; [`crate::dist::first_unready`]); if one is not, every
/// rank returns an error and nothing runs.
pub fn run_in_dir_split<C: crate::dist::Comm>(
    t: &CylinderTest,
    s: &Specimen,
    dir: &Path,
    progress: Option<ProgressFn>,
    stop: &StopFlag,
    mut comm: C,
    opts: crate::dist::DistOptions,
) -> Result<Outcome> {
    let obs = FileObserver::create(dir);
    let unready = crate::dist::first_unready(&mut comm, obs.is_ok());
    let mut obs = obs?;
    if let Some(r) = unready {
        return Err(unready_rank(&comm, r));
    }
    obs.progress = progress;
    obs.stop = stop.clone();
    let out = super::cylinder::run_split(t, Some(s), comm, opts, &mut obs);
    finish(dir, &mut obs, out)
}

/// The driver's state of the checkpoint in `dir`, with its step and time, without
/// building its world: what a resume checks before the ranks read their shares
/// ([`resume_split`]). A split run's manifest holds no particles, so this reads a few
/// kilobytes; a one-file checkpoint is read and decoded whole.
pub fn read_saved(dir: &Path) -> Result<(SavedRun, u64, f64)> {
    let path = dir.join(CHECKPOINT_FILE);
    let bytes = crate::engine::checkpoint::read(&path)?;
    let d = crate::engine::checkpoint::decode_envelope(&path, &bytes, Some(KIND))?;
    let saved = crate::engine::checkpoint::decode_extra(&path, &d.extra)?;
    Ok((saved, d.world.state.step, d.world.state.time_s))
}

/// [`resume`] with the world split over the ranks of `comm`, on rank 0 (the others
/// call [`resume_split_quietly`]): the checkpoint of one rank count resumes on any
/// other, each rank reading its share of it ([`crate::dist::load_split_with`]).
/// `saved` and `time_s` are the checkpoint's driver state and time
/// ([`read_saved`]). Rank 0 first says whether it could reopen its outputs, as
/// [`run_in_dir_split`].
pub fn resume_split<C: crate::dist::Comm>(
    dir: &Path,
    (saved, time_s): (&SavedRun, f64),
    progress: Option<ProgressFn>,
    stop: &StopFlag,
    mut comm: C,
    opts: crate::dist::DistOptions,
) -> Result<Outcome> {
    let obs = FileObserver::reopen(dir, &saved.progress.records, saved.frames, time_s);
    let unready = crate::dist::first_unready(&mut comm, obs.is_ok());
    let mut obs = obs?;
    if let Some(r) = unready {
        return Err(unready_rank(&comm, r));
    }
    obs.progress = progress;
    obs.stop = stop.clone();
    let (d, saved) = load_split(dir, comm, opts)?;
    let out = super::cylinder::continue_on(
        crate::lab::runner::SplitRunner::new(d),
        saved.progress,
        &mut obs,
    );
    finish(dir, &mut obs, out)
}

/// The checkpoint of `dir` split over the ranks of `comm`, each rank's world with
/// the run's checks (they are the run's options, not part of the world's
/// checkpoint). Collective.
fn load_split<C: crate::dist::Comm>(
    dir: &Path,
    comm: C,
    opts: crate::dist::DistOptions,
) -> Result<(crate::dist::DistWorld<C>, SavedRun)> {
    crate::dist::load_split_with(
        dir.join(CHECKPOINT_FILE),
        KIND,
        comm,
        opts,
        |saved: &SavedRun| saved.progress.test.pair_source,
        |w, saved: &SavedRun| w.set_sanity(saved.progress.test.checks.clone()),
    )
}

/// A rank other than 0 of [`run_in_dir_split`]: the same run, writing nothing, on the
/// part of rank 0's world it is handed (it makes no specimen of its own). An error,
/// and nothing run, if a rank could not start it: every rank says whether it is ready
/// first.
pub fn run_split_quietly<C: crate::dist::Comm>(
    t: &CylinderTest,
    mut comm: C,
    opts: crate::dist::DistOptions,
) -> Result<Outcome> {
    if let Some(r) = crate::dist::first_unready(&mut comm, true) {
        return Err(unready_rank(&comm, r));
    }
    super::cylinder::run_split(t, None, comm, opts, &mut Quiet)
}

/// An observer that keeps nothing.
struct Quiet;
impl super::cylinder::Observer for Quiet {}

/// What a rank says when rank `r` could not start the run.
fn unready_rank<C: crate::dist::Comm>(comm: &C, r: usize) -> crate::DembondError {
    crate::DembondError::Other(format!(
        "rank {}: rank {r} could not start the run (rank 0's outputs, or another rank's specimen or checkpoint)",
        comm.rank()
    ))
}

/// A rank other than 0 of a split resume ([`resume_split`]): the run from the
/// checkpoint of `dir`, this rank reading its share of it, writing nothing.
pub fn resume_split_quietly<C: crate::dist::Comm>(
    dir: &Path,
    mut comm: C,
    opts: crate::dist::DistOptions,
) -> Result<Outcome> {
    if let Some(r) = crate::dist::first_unready(&mut comm, true) {
        return Err(unready_rank(&comm, r));
    }
    let (d, saved) = load_split(dir, comm, opts)?;
    super::cylinder::continue_on(
        crate::lab::runner::SplitRunner::new(d),
        saved.progress,
        &mut Quiet,
    )
}

fn finish(dir: &Path, obs: &mut FileObserver, out: Result<Outcome>) -> Result<Outcome> {
    obs.flush()?;
    let out = out?;
    write_final(dir, &out)?;
    Ok(out)
}

/// Removes the temporary files a killed atomic write leaves (`.NAME.tmp.PID.N`).
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') && name.contains(".tmp.") && e.path().is_file() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// A CSV time series kept in memory and written whole, atomically, after each batch
/// (see the module docs for why). Same text as [`crate::io::CsvLog`] writes:
/// header line, then one line per record, `f64` in shortest round-trip form.
#[derive(Debug)]
pub struct WholeCsv {
    path: PathBuf,
    text: String,
    columns: usize,
    records: u64,
    written: u64,
    batch: u64,
}

impl WholeCsv {
    /// Creates (or replaces) `path` holding the header line.
    pub fn create(path: &Path, header: &[&str], batch: u64) -> std::io::Result<Self> {
        Self::with_records(path, header, batch, std::iter::empty::<&[f64]>())
    }

    /// Replaces `path` with the header and these records, and appends from there.
    pub fn with_records<'a>(
        path: &Path,
        header: &[&str],
        batch: u64,
        rows: impl IntoIterator<Item = &'a [f64]>,
    ) -> std::io::Result<Self> {
        let mut c = WholeCsv {
            path: path.to_path_buf(),
            text: header.join(",") + "\n",
            columns: header.len(),
            records: 0,
            written: 0,
            batch: batch.max(1),
        };
        for r in rows {
            c.push(r)?;
        }
        c.written = c.records;
        write_atomic(&c.path, c.text.as_bytes())?;
        Ok(c)
    }

    fn push(&mut self, values: &[f64]) -> std::io::Result<()> {
        if values.len() != self.columns {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!(
                    "{}: record has {} fields, header has {}",
                    self.path.display(),
                    values.len(),
                    self.columns
                ),
            ));
        }
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.text.push(',');
            }
            write!(self.text, "{v}").expect("write to String");
        }
        self.text.push('\n');
        self.records += 1;
        Ok(())
    }

    /// Appends a record; the file is rewritten when the batch is full.
    pub fn append(&mut self, values: &[f64]) -> std::io::Result<()> {
        self.push(values)?;
        if self.records - self.written >= self.batch.max(self.written / 20) {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes the file if records are pending.
    pub fn flush(&mut self) -> std::io::Result<()> {
        if self.written < self.records {
            write_atomic(&self.path, self.text.as_bytes())?;
            self.written = self.records;
        }
        Ok(())
    }

    /// Records so far (written or pending).
    pub fn records(&self) -> u64 {
        self.records
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// [`super::cylinder::Observer::checkpoint`] for the file observer: the CSV is flushed first, so the file
/// always holds at least the records of the latest checkpoint.
pub(super) fn observer_checkpoint(
    dir: &Path,
    csv: &mut WholeCsv,
    frames: u64,
    p: &RunProgress,
) -> Result<CheckpointFile> {
    csv.flush().map_err(|source| DembondError::Io {
        context: format!("writing {}", csv.path().display()),
        source,
    })?;
    file(dir, p, frames)
}
