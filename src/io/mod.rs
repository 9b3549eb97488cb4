//! Output: everything the engine writes to disk, as plain data in, files out.
//!
//! This layer knows nothing about the engine: it takes slices and small structs of
//! numbers and writes files. Units are the caller's: SI inside the engine, converted
//! at the edge (MPa, mm, µε) before a figure is built; JSON keys and CSV columns carry
//! their unit in their name (`peak_stress_pa`).
//!
//! | module | writes | format |
//! | --- | --- | --- |
//! | [`atomic`] | any whole file | temp file in the same folder, fsync, rename, fsync folder |
//! | [`csv`] | time series (stress–strain log) | append-only CSV, header + one line per record, each batch one `write_all` |
//! | [`vtk`] | particles, bonds, frame collections for ParaView | VTK XML PolyData `.vtp` (base64 binary or ASCII), `.pvd` |
//! | [`plot`] | line charts, section pictures, broken-bond pictures | PNG and SVG via `plotters`, font shipped in the binary |
//! | [`summary`] | run summary | pretty JSON via `serde_json` |
//!
//! Crash safety: every whole file (JSON, VTK, PVD, PNG, SVG, checkpoints) goes
//! through [`atomic::write_atomic`], so a killed run leaves the old version or the new
//! one, never a torn file; the CSV log is append-only and ends at a complete record
//! after a `SIGKILL` (see [`csv`] for the one kernel caveat and how reopen repairs it).
//!
//! Not here: reading results back (except the small readers used for resuming:
//! [`csv::CsvLog::reopen_truncated`], [`vtk::PvdCollection::load`],
//! [`csv::read_records`]), deciding what to write or when (experiments do that), and
//! checkpoint contents (only their atomic write).

pub mod csv;
pub mod plot;
mod raster;
pub mod summary;
pub mod vtk;

pub use crate::atomic::{AtomicFile, write_atomic};
pub use csv::CsvLog;
pub use summary::write_json;
