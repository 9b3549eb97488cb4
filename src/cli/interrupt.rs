//! Ctrl-C for the command line: the handler sets the process's [`StopFlag`], which
//! the runs it drives poll between records, so that an interrupted run stops at a
//! record boundary and writes every output (and its checkpoint) cleanly. A second
//! Ctrl-C exits at once (status 130).

use crate::lab::StopFlag;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicBool, Ordering};

static FLAG: OnceLock<StopFlag> = OnceLock::new();

/// Set on the ranks that follow rank 0 under `mpirun`: they stop where rank 0 says,
/// and rank 0 alone tells the user.
static QUIET: AtomicBool = AtomicBool::new(false);

/// [`install`] on a rank that follows rank 0: the first Ctrl-C (which `mpirun` hands
/// every rank) leaves the run to rank 0's decision and prints nothing.
pub fn install_quietly() -> StopFlag {
    QUIET.store(true, Ordering::Relaxed);
    install()
}

/// Installs the Ctrl-C handler (once; later calls do nothing) and returns the flag it
/// sets.
pub fn install() -> StopFlag {
    FLAG.get_or_init(|| {
        let flag = StopFlag::new();
        let f = flag.clone();
        let _ = ctrlc::set_handler(move || {
            if f.requested() {
                // Second Ctrl-C: leave now.
                std::process::exit(130);
            }
            f.request();
            if QUIET.load(Ordering::Relaxed) {
                return;
            }
            eprintln!(
                "\ninterrupt: finishing the current record and writing outputs (Ctrl-C again to quit now)"
            );
        });
        flag
    })
    .clone()
}
