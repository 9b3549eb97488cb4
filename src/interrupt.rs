//! Ctrl-C: a flag the long runs poll between records, so that an interrupted run
//! stops at a record boundary and writes every output (and its checkpoint) cleanly.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Installs the Ctrl-C handler (once; later calls do nothing).
pub fn install() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ctrlc::set_handler(|| {
            if REQUESTED.swap(true, Ordering::SeqCst) {
                // Second Ctrl-C: leave now.
                std::process::exit(130);
            }
            eprintln!("\ninterrupt: finishing the current record and writing outputs (Ctrl-C again to quit now)");
        });
    });
}

/// Whether an interrupt was requested.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// Requests an interrupt (as Ctrl-C does); for tests and host applications.
pub fn request() {
    REQUESTED.store(true, Ordering::SeqCst);
}
