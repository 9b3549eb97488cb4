//! Packing files: CSV, one sphere per line.
//!
//! Format: the header line `x_m,y_m,z_m,r_m`, then one line per sphere with the centre
//! and radius in metres, written with Rust's shortest round-trip formatting (`{:e}`),
//! so reading a file back gives the same bits. Lines starting with `#` and blank lines
//! are ignored on reading. A file may carry each sphere's initial motion in three more
//! columns `vx_m_s,vy_m_s,vz_m_s` (m/s), and then three more `wx_rad_s,wy_rad_s,wz_rad_s`
//! (rad/s): [`read_csv_motion`] reads them, a scene's `PackingFile` uses them. Files are written atomically: to a temporary file beside the
//! target, flushed and synced, then renamed over it, so a killed process leaves either
//! the old file or the new one, never a torn one.

use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::Path;

use super::{PackError, Packing};

/// The CSV header.
pub const CSV_HEADER: &str = "x_m,y_m,z_m,r_m";
/// The header with velocities.
pub const CSV_HEADER_VELOCITY: &str = "x_m,y_m,z_m,r_m,vx_m_s,vy_m_s,vz_m_s";
/// The header with velocities and angular velocities.
pub const CSV_HEADER_MOTION: &str =
    "x_m,y_m,z_m,r_m,vx_m_s,vy_m_s,vz_m_s,wx_rad_s,wy_rad_s,wz_rad_s";

/// A packing read with its initial motion: velocities (m/s) and angular velocities
/// (rad/s), where the file has those columns.
pub type PackingMotion = (Packing, Option<Vec<[f64; 3]>>, Option<Vec<[f64; 3]>>);

/// Reads a packing file with any of the three headers (see the module docs); errors
/// give the line number.
pub fn read_csv_motion(path: impl AsRef<Path>) -> Result<PackingMotion, PackError> {
    let path = path.as_ref();
    let f = std::fs::File::open(path)
        .map_err(|e| PackError::Io(format!("reading {}: {e}", path.display())))?;
    let mut p = Packing::default();
    let (mut vel, mut ang) = (Vec::new(), Vec::new());
    let mut columns = 0;
    for (k, line) in BufReader::new(f).lines().enumerate() {
        let line = line.map_err(|e| PackError::Io(format!("reading {}: {e}", path.display())))?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        if columns == 0 {
            columns = match t {
                CSV_HEADER => 4,
                CSV_HEADER_VELOCITY => 7,
                CSV_HEADER_MOTION => 10,
                _ => {
                    return Err(PackError::Io(format!(
                        "{}:{}: expected header `{CSV_HEADER}` (optionally with \
                         `,vx_m_s,vy_m_s,vz_m_s` and then `,wx_rad_s,wy_rad_s,wz_rad_s`), \
                         found `{t}`",
                        path.display(),
                        k + 1
                    )));
                }
            };
            continue;
        }
        let v: Vec<f64> = t
            .split(',')
            .map(|s| s.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .map_err(|e| PackError::Io(format!("{}:{}: {e}", path.display(), k + 1)))?;
        if v.len() != columns || v.iter().any(|x| !x.is_finite()) || v[3] <= 0.0 {
            return Err(PackError::Io(format!(
                "{}:{}: expected {columns} finite numbers with r_m > 0, found `{t}`",
                path.display(),
                k + 1
            )));
        }
        p.centers.push([v[0], v[1], v[2]]);
        p.radii.push(v[3]);
        if columns >= 7 {
            vel.push([v[4], v[5], v[6]]);
        }
        if columns == 10 {
            ang.push([v[7], v[8], v[9]]);
        }
    }
    if columns == 0 {
        return Err(PackError::Io(format!(
            "{}: empty file, no header",
            path.display()
        )));
    }
    Ok((
        p,
        (columns >= 7).then_some(vel),
        (columns == 10).then_some(ang),
    ))
}

impl Packing {
    /// Write the packing as CSV (see the module docs), atomically.
    pub fn write_csv(&self, path: impl AsRef<Path>) -> Result<(), PackError> {
        let path = path.as_ref();
        let io = |e: std::io::Error| PackError::Io(format!("writing {}: {e}", path.display()));
        let dir = path
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let name = path
            .file_name()
            .ok_or_else(|| PackError::Io(format!("{}: not a file name", path.display())))?;
        let tmp = dir.join(format!(
            ".{}.tmp{}",
            name.to_string_lossy(),
            std::process::id()
        ));
        let res = (|| {
            let f = std::fs::File::create(&tmp)?;
            let mut w = BufWriter::new(f);
            writeln!(w, "{CSV_HEADER}")?;
            for (c, r) in self.centers.iter().zip(&self.radii) {
                writeln!(w, "{:e},{:e},{:e},{:e}", c[0], c[1], c[2], r)?;
            }
            let f = w.into_inner().map_err(|e| e.into_error())?;
            f.sync_all()?;
            drop(f);
            std::fs::rename(&tmp, path)?;
            // Make the rename itself durable where the platform allows it.
            if let Ok(d) = std::fs::File::open(dir) {
                let _ = d.sync_all();
            }
            Ok(())
        })();
        if res.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        res.map_err(io)
    }

    /// Read a packing written by [`Packing::write_csv`] (velocity columns, if any, are
    /// read and dropped: [`read_csv_motion`] keeps them). Errors give the line number.
    pub fn read_csv(path: impl AsRef<Path>) -> Result<Packing, PackError> {
        read_csv_motion(path).map(|(p, _, _)| p)
    }
}
