//! Output writers. Being written.
