//! Ctrl-C for the command line: the handler sets the process's [`StopFlag`], which
//! the runs it drives poll between records, so that an interrupted run stops at a
//! record boundary and writes every output (and its checkpoint) cleanly. A second
//! Ctrl-C exits at once (status 130).

use crate::lab::StopFlag;
use std::sync::OnceLock;

static FLAG: OnceLock<StopFlag> = OnceLock::new();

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
            eprintln!(
                "\ninterrupt: finishing the current record and writing outputs (Ctrl-C again to quit now)"
            );
        });
        flag
    })
    .clone()
}
