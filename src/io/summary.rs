//! Run summaries as pretty JSON, written atomically.
//!
//! The value is any `serde::Serialize` type chosen by the caller; keys carry their unit
//! in their name (`peak_stress_pa`, `wall_time_s`), as the design's Units section asks.
//! The file ends with a newline. Not here: the summary's schema (that belongs to the
//! experiment that produces it) or reading summaries back (use `serde_json`).

use std::io;
use std::path::Path;

use serde::Serialize;

use crate::atomic::write_atomic;

/// Serialises `value` as pretty JSON (two-space indent, trailing newline) and writes it
/// to `path` atomically. Serialisation errors (a map with non-string keys, a
/// failing `Serialize` impl) come back as `InvalidData`; non-finite floats are written
/// as `null` by `serde_json`.
pub fn write_json<T: Serialize + ?Sized>(path: impl AsRef<Path>, value: &T) -> io::Result<()> {
    let mut bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?;
    bytes.push(b'\n');
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct S {
        peak_stress_pa: f64,
        n: u32,
    }

    #[test]
    fn writes_pretty_json_that_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("summary.json");
        write_json(
            &p,
            &S {
                peak_stress_pa: 4.25e7,
                n: 3,
            },
        )
        .unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.ends_with("}\n"));
        assert!(text.contains("\n  \"n\": 3"));
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["peak_stress_pa"].as_f64(), Some(4.25e7));
    }
}
