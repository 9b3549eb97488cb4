//! The run-folder discipline every command that writes a folder goes through: one
//! writer at a time (a lock file naming the holder's pid and start time), and a new run
//! never replaces a previous run's results unless asked (`--overwrite`) — continuing
//! one is `--resume`. Not here: what the run writes (the lab and scene layers).

use crate::error::{DembondError, Problem, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The lock's file name inside a run folder.
pub const LOCK_FILE: &str = ".dembond.lock";

/// Files that mean a folder holds a previous run's results.
const RESULTS: [&str; 7] = [
    "checkpoint.bin",
    "seeds_summary.json",
    "summary.json",
    "stress_strain.csv",
    "energies.csv",
    "trials.jsonl",
    "report.json",
];

/// A claimed run folder: the lock is held until this is dropped.
#[derive(Debug)]
pub struct RunFolder {
    lock: PathBuf,
}

/// Whether a process with this pid is alive (Linux: `/proc/PID` exists).
fn alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

impl RunFolder {
    /// Claims `dir` for one run: creates it, takes its lock (a lock left by a process
    /// that is no longer alive is taken over), and unless `continuing` (a `--resume`,
    /// or a calibration that continues its log) or `overwrite`, refuses a folder that
    /// holds a previous run's results. `option` names the folder's option in errors.
    pub fn claim(dir: &Path, option: &str, continuing: bool, overwrite: bool) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|source| DembondError::Io {
            context: format!("creating {}", dir.display()),
            source,
        })?;
        let lock = dir.join(LOCK_FILE);
        let me = std::process::id();
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&lock)
            {
                Ok(mut f) => {
                    let _ = writeln!(f, "pid {me}\nstarted_unix_s {now}");
                    let claimed = RunFolder { lock };
                    if !continuing && !overwrite {
                        let found: Vec<&str> = RESULTS
                            .iter()
                            .copied()
                            .filter(|f| dir.join(f).exists())
                            .collect();
                        if !found.is_empty() {
                            return Err(DembondError::Invalid(vec![Problem::new(
                                option,
                                dir.display(),
                                &format!(
                                    "holds a previous run's results ({}): continue it with \
                                     --resume, replace it with --overwrite, or choose another \
                                     folder",
                                    found.join(", ")
                                ),
                            )]));
                        }
                    }
                    return Ok(claimed);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&lock).unwrap_or_default();
                    let field = |name: &str| {
                        text.lines()
                            .find_map(|l| l.strip_prefix(name))
                            .map(|v| v.trim().to_string())
                    };
                    let pid = field("pid ").and_then(|p| p.parse::<u32>().ok());
                    match pid {
                        Some(pid) if pid != me && alive(pid) => {
                            return Err(DembondError::Invalid(vec![Problem::new(
                                option,
                                dir.display(),
                                &format!(
                                    "is in use by dembond process {pid} (started at unix time \
                                     {} s; lock {}): wait for it, or choose another folder",
                                    field("started_unix_s ").unwrap_or_else(|| "?".into()),
                                    lock.display()
                                ),
                            )]));
                        }
                        // A lock its holder left behind (killed): take it over.
                        _ => {
                            let _ = std::fs::remove_file(&lock);
                        }
                    }
                }
                Err(source) => {
                    return Err(DembondError::Io {
                        context: format!("locking {}", lock.display()),
                        source,
                    });
                }
            }
        }
        Err(DembondError::Other(format!(
            "could not take the lock {}",
            lock.display()
        )))
    }
}

impl Drop for RunFolder {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.lock);
    }
}
