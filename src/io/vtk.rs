//! ParaView files: particles and bonds as VTK XML PolyData (`.vtp`), frames gathered
//! in a `.pvd` collection.
//!
//! # Formats
//!
//! * **Particles** ([`write_particles`]): a `VTKFile type="PolyData" version="1.0"`,
//!   little-endian, `header_type="UInt64"`, one `Piece` with `NumberOfPoints = n`
//!   and `n` vertex cells (`Verts`, one per point, so ParaView draws the points
//!   without a filter), the caller's arrays as `PointData`. Give a `radius` array to
//!   see spheres with ParaView's *Glyph* filter: glyph type Sphere, scale array
//!   `radius`, scale factor 2 (ParaView's sphere glyph has radius 0.5).
//! * **Bonds** ([`write_bonds`]): the same points and one `Lines` cell (two point
//!   indices) per bond; the caller's per-bond arrays as `CellData` (for example
//!   `state`: 0 intact, 1 broken in tension, 2 broken in shear), per-point arrays as
//!   `PointData`.
//! * **Pieces** ([`write_parallel`]): a `VTKFile type="PPolyData"` naming the `.vtp`
//!   files a split run's ranks wrote, one each, and declaring their arrays; ParaView
//!   reads it as one dataset. A collection's frame can be one.
//! * **Collection** ([`PvdCollection`]): `VTKFile type="Collection"` with one
//!   `DataSet timestep=… part=… file=…` per frame; rewritten atomically after every
//!   frame, so ParaView can open it while the run goes on and a killed run leaves a
//!   valid one. Keep one collection per kind of file (particles.pvd, bonds.pvd).
//!
//! Arrays are `Float64` (scalars and 3-vectors) or `Int32`; cell connectivity and
//! offsets are `Int64`. [`Encoding::Base64`] (the default) writes VTK's inline
//! `format="binary"`: base64 of a `UInt64` byte count followed by the raw
//! little-endian values, exact for every value including NaN and infinities.
//! [`Encoding::Ascii`] writes text (Rust's shortest round-trip `f64`), easy to read
//! by eye; non-finite values come out as `NaN`/`inf`, which VTK's ASCII reader may
//! not accept, so prefer Base64 for such data.
//!
//! All files are written with [`write_atomic`]. Values are whatever the caller
//! passes: SI inside the engine (m, m/s), so a ParaView ruler reads metres.
//!
//! Not here: reading VTK files, unstructured grids, compression, appended data.

use base64::Engine as _;
use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use crate::atomic::{parent_dir, write_atomic};

/// How array values are written inside the XML.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Encoding {
    /// VTK inline binary: base64 of (UInt64 byte count + little-endian data).
    #[default]
    Base64,
    /// Plain text numbers separated by spaces.
    Ascii,
}

/// The values of one data array, one entry per point (or per cell).
#[derive(Debug, Clone, Copy)]
pub enum Values<'a> {
    /// One `f64` per entry (`Float64`, 1 component).
    F64(&'a [f64]),
    /// One `i32` per entry (`Int32`, 1 component).
    I32(&'a [i32]),
    /// One 3-vector per entry (`Float64`, 3 components).
    Vec3(&'a [[f64; 3]]),
}

impl Values<'_> {
    /// The VTK type and the number of components of an entry.
    fn vtk_type(&self) -> (&'static str, usize) {
        match self {
            Values::F64(_) => ("Float64", 1),
            Values::I32(_) => ("Int32", 1),
            Values::Vec3(_) => ("Float64", 3),
        }
    }
}

/// A named array of per-point or per-cell values.
#[derive(Debug, Clone, Copy)]
pub struct DataArray<'a> {
    /// The name ParaView shows.
    pub name: &'a str,
    /// The values.
    pub values: Values<'a>,
}

impl<'a> DataArray<'a> {
    /// A scalar `f64` array.
    pub fn f64(name: &'a str, values: &'a [f64]) -> Self {
        Self {
            name,
            values: Values::F64(values),
        }
    }
    /// A scalar `i32` array.
    pub fn i32(name: &'a str, values: &'a [i32]) -> Self {
        Self {
            name,
            values: Values::I32(values),
        }
    }
    /// A 3-vector `f64` array.
    pub fn vec3(name: &'a str, values: &'a [[f64; 3]]) -> Self {
        Self {
            name,
            values: Values::Vec3(values),
        }
    }
    /// Number of entries (points or cells), not of components.
    pub fn len(&self) -> usize {
        match self.values {
            Values::F64(v) => v.len(),
            Values::I32(v) => v.len(),
            Values::Vec3(v) => v.len(),
        }
    }
    /// Whether the array has no entries.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Writes particles as a `.vtp` file: points, one vertex cell per point, and the
/// given per-point arrays. Every array must have `points.len()` entries.
pub fn write_particles(
    path: impl AsRef<Path>,
    points: &[[f64; 3]],
    point_data: &[DataArray<'_>],
    encoding: Encoding,
) -> io::Result<()> {
    check_arrays(points.len(), point_data, "point")?;
    let n = points.len();
    let mut x = Xml::new(encoding);
    x.open_piece(n, n, 0);
    x.data_section("PointData", point_data);
    x.points(points);
    let conn: Vec<i64> = (0..n as i64).collect();
    let offs: Vec<i64> = (1..=n as i64).collect();
    x.cells("Verts", &conn, &offs);
    x.close_piece();
    write_atomic(path, x.out.as_bytes())
}

/// Writes bonds as a `.vtp` file: the points, one line cell per bond between two
/// point indices, per-point arrays (`points.len()` entries each) and per-bond arrays
/// (`bonds.len()` entries each). Fails with `InvalidInput` if an index is out of range.
pub fn write_bonds(
    path: impl AsRef<Path>,
    points: &[[f64; 3]],
    bonds: &[[u32; 2]],
    point_data: &[DataArray<'_>],
    cell_data: &[DataArray<'_>],
    encoding: Encoding,
) -> io::Result<()> {
    check_arrays(points.len(), point_data, "point")?;
    check_arrays(bonds.len(), cell_data, "bond")?;
    if let Some((k, b)) = bonds
        .iter()
        .enumerate()
        .find(|(_, b)| b.iter().any(|&i| i as usize >= points.len()))
    {
        return Err(invalid(format!(
            "bond {k} joins {b:?} but there are {} points",
            points.len()
        )));
    }
    let mut x = Xml::new(encoding);
    x.open_piece(points.len(), 0, bonds.len());
    x.data_section("PointData", point_data);
    x.data_section("CellData", cell_data);
    x.points(points);
    let conn: Vec<i64> = bonds
        .iter()
        .flat_map(|b| [b[0] as i64, b[1] as i64])
        .collect();
    let offs: Vec<i64> = (1..=bonds.len() as i64).map(|k| 2 * k).collect();
    x.cells("Lines", &conn, &offs);
    x.close_piece();
    write_atomic(path, x.out.as_bytes())
}

/// Writes a parallel PolyData file (`.pvtp`, `VTKFile type="PPolyData"`) that puts
/// together the `.vtp` pieces `sources` (paths relative to the `.pvtp`'s folder), each
/// written by [`write_particles`] or [`write_bonds`] with arrays of the names, types
/// and components of `point_data` and `cell_data` (only those are read here, not the
/// values). ParaView opens it as one dataset.
pub fn write_parallel(
    path: impl AsRef<Path>,
    sources: &[String],
    point_data: &[DataArray<'_>],
    cell_data: &[DataArray<'_>],
) -> io::Result<()> {
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\"?>\n");
    out.push_str(
        "<VTKFile type=\"PPolyData\" version=\"1.0\" byte_order=\"LittleEndian\" \
         header_type=\"UInt64\">\n  <PPolyData GhostLevel=\"0\">\n",
    );
    let declare = |out: &mut String, tag: &str, arrays: &[DataArray<'_>]| {
        if arrays.is_empty() {
            return;
        }
        writeln!(out, "    <{tag}>").unwrap();
        for a in arrays {
            let (ty, comps) = a.values.vtk_type();
            write!(
                out,
                "      <PDataArray type=\"{ty}\" Name=\"{}\"",
                escape(a.name)
            )
            .unwrap();
            if comps != 1 {
                write!(out, " NumberOfComponents=\"{comps}\"").unwrap();
            }
            out.push_str("/>\n");
        }
        writeln!(out, "    </{tag}>").unwrap();
    };
    declare(&mut out, "PPointData", point_data);
    declare(&mut out, "PCellData", cell_data);
    out.push_str(
        "    <PPoints>\n      <PDataArray type=\"Float64\" NumberOfComponents=\"3\"/>\n    \
         </PPoints>\n",
    );
    for s in sources {
        writeln!(out, "    <Piece Source=\"{}\"/>", escape(s)).unwrap();
    }
    out.push_str("  </PPolyData>\n</VTKFile>\n");
    write_atomic(path, out.as_bytes())
}

/// Removes what an earlier run wrote into `dir` for the frame file `stem` (say
/// `particles_0003`) in another form than the one now written: with `pieces` =
/// `None` (one whole `stem.vtp`), its `stem.pvtp` and pieces `stem_R.vtp`; with
/// `Some(n)` (`n` pieces and a `stem.pvtp`), the whole `stem.vtp` and the pieces
/// `stem_R.vtp` for R ≥ n. A run resumed in another form (one process after ranks, or
/// on fewer ranks) rewrites its later frames, and the files of the old form would stay
/// beside them, named like them but listed by no collection. Missing files are fine.
pub fn remove_other_forms(dir: &Path, stem: &str, pieces: Option<usize>) -> io::Result<()> {
    let remove = |name: String| match std::fs::remove_file(dir.join(&name)) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    };
    match pieces {
        None => remove(format!("{stem}.pvtp"))?,
        Some(_) => remove(format!("{stem}.vtp"))?,
    }
    // The pieces are numbered 0, 1, … with no gap: the old ones end at the first
    // missing number.
    let mut r = pieces.unwrap_or(0);
    while dir.join(format!("{stem}_{r}.vtp")).exists() {
        remove(format!("{stem}_{r}.vtp"))?;
        r += 1;
    }
    Ok(())
}

/// One frame's pair of files: the particles (points, with `particle_data`) and the
/// bonds (lines between `bond_points`, with `bond_data` per line). A split run's piece
/// also gives its points' whole-world numbers (`ids`, `bond_point_ids`), written as
/// an `id` point array in each file.
pub struct Frame<'a> {
    /// The particles' positions (m).
    pub points: &'a [[f64; 3]],
    /// Their whole-world numbers (a piece).
    pub ids: Option<&'a [i32]>,
    /// One array per particle each.
    pub particle_data: Vec<DataArray<'a>>,
    /// The points the bond lines join (m).
    pub bond_points: &'a [[f64; 3]],
    /// Their whole-world numbers (a piece).
    pub bond_point_ids: Option<&'a [i32]>,
    /// The lines, as two indices into `bond_points`.
    pub bonds: &'a [[u32; 2]],
    /// One array per line each.
    pub bond_data: Vec<DataArray<'a>>,
}

impl<'a> Frame<'a> {
    fn particle_arrays(&self) -> Vec<DataArray<'a>> {
        let mut a = self.particle_data.clone();
        a.extend(self.ids.map(|ids| DataArray::i32("id", ids)));
        a
    }

    fn bond_point_arrays(&self) -> Vec<DataArray<'a>> {
        self.bond_point_ids
            .map(|ids| DataArray::i32("id", ids))
            .into_iter()
            .collect()
    }

    /// Writes the particle file and the bond file; an error names the file.
    pub fn write(&self, particles: &Path, bonds: &Path) -> io::Result<()> {
        write_particles(
            particles,
            self.points,
            &self.particle_arrays(),
            Encoding::Base64,
        )
        .map_err(|e| naming(particles, e))?;
        write_bonds(
            bonds,
            self.bond_points,
            self.bonds,
            &self.bond_point_arrays(),
            &self.bond_data,
            Encoding::Base64,
        )
        .map_err(|e| naming(bonds, e))
    }

    /// [`Frame::write`] for a whole frame, then removes the index and pieces an
    /// earlier run may have written for the same files ([`remove_other_forms`]).
    pub fn write_whole(&self, particles: &Path, bonds: &Path) -> io::Result<()> {
        self.write(particles, bonds)?;
        remove_other_forms_of(particles, None)?;
        remove_other_forms_of(bonds, None)
    }

    /// Writes the `.pvtp` files ([`write_parallel`]) that put together pieces written
    /// by [`Frame::write`] with this frame's arrays: `particle_sources` and
    /// `bond_sources` (relative to the index files' folder), then removes the whole
    /// file or further pieces an earlier run may have written for them
    /// ([`remove_other_forms`]); an error names the file.
    pub fn write_index(
        &self,
        particles: &Path,
        bonds: &Path,
        particle_sources: &[String],
        bond_sources: &[String],
    ) -> io::Result<()> {
        write_parallel(particles, particle_sources, &self.particle_arrays(), &[])
            .map_err(|e| naming(particles, e))?;
        write_parallel(
            bonds,
            bond_sources,
            &self.bond_point_arrays(),
            &self.bond_data,
        )
        .map_err(|e| naming(bonds, e))?;
        remove_other_forms_of(particles, Some(particle_sources.len()))?;
        remove_other_forms_of(bonds, Some(bond_sources.len()))
    }
}

/// [`remove_other_forms`] for the frame file `path` (`DIR/STEM.vtp` or
/// `DIR/STEM.pvtp`); an error names the folder.
fn remove_other_forms_of(path: &Path, pieces: Option<usize>) -> io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let stem = path
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or_default();
    remove_other_forms(dir, stem, pieces).map_err(|e| naming(dir, e))
}

fn naming(path: &Path, e: io::Error) -> io::Error {
    io::Error::new(e.kind(), format!("{}: {e}", path.display()))
}

fn invalid(m: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, m)
}

fn check_arrays(n: usize, arrays: &[DataArray<'_>], what: &str) -> io::Result<()> {
    for a in arrays {
        if a.len() != n {
            return Err(invalid(format!(
                "{what} array {:?} has {} entries, expected {n}",
                a.name,
                a.len()
            )));
        }
    }
    Ok(())
}

struct Xml {
    out: String,
    enc: Encoding,
}

impl Xml {
    fn new(enc: Encoding) -> Self {
        let mut out = String::new();
        out.push_str("<?xml version=\"1.0\"?>\n");
        out.push_str(
            "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" \
             header_type=\"UInt64\">\n  <PolyData>\n",
        );
        Self { out, enc }
    }

    fn open_piece(&mut self, points: usize, verts: usize, lines: usize) {
        writeln!(
            self.out,
            "    <Piece NumberOfPoints=\"{points}\" NumberOfVerts=\"{verts}\" \
             NumberOfLines=\"{lines}\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
        )
        .unwrap();
    }

    fn close_piece(&mut self) {
        self.out
            .push_str("    </Piece>\n  </PolyData>\n</VTKFile>\n");
    }

    fn data_section(&mut self, tag: &str, arrays: &[DataArray<'_>]) {
        if arrays.is_empty() {
            return;
        }
        writeln!(self.out, "      <{tag}>").unwrap();
        for a in arrays {
            let (ty, comps) = a.values.vtk_type();
            let data = match a.values {
                Values::F64(v) => Num::F64(v),
                Values::I32(v) => Num::I32(v),
                Values::Vec3(v) => Num::F64(v.as_flattened()),
            };
            self.array(ty, Some(a.name), comps, data);
        }
        writeln!(self.out, "      </{tag}>").unwrap();
    }

    fn points(&mut self, points: &[[f64; 3]]) {
        self.out.push_str("      <Points>\n");
        self.array("Float64", None, 3, Num::F64(points.as_flattened()));
        self.out.push_str("      </Points>\n");
    }

    fn cells(&mut self, tag: &str, conn: &[i64], offs: &[i64]) {
        writeln!(self.out, "      <{tag}>").unwrap();
        self.array("Int64", Some("connectivity"), 1, Num::I64(conn));
        self.array("Int64", Some("offsets"), 1, Num::I64(offs));
        writeln!(self.out, "      </{tag}>").unwrap();
    }

    fn array(&mut self, ty: &str, name: Option<&str>, comps: usize, data: Num<'_>) {
        let format = match self.enc {
            Encoding::Base64 => "binary",
            Encoding::Ascii => "ascii",
        };
        write!(self.out, "        <DataArray type=\"{ty}\"").unwrap();
        if let Some(n) = name {
            write!(self.out, " Name=\"{}\"", escape(n)).unwrap();
        }
        if comps != 1 {
            write!(self.out, " NumberOfComponents=\"{comps}\"").unwrap();
        }
        writeln!(self.out, " format=\"{format}\">").unwrap();
        self.out.push_str("          ");
        match self.enc {
            Encoding::Ascii => data.write_ascii(&mut self.out),
            Encoding::Base64 => {
                let mut bytes = Vec::with_capacity(8 + data.byte_len());
                bytes.extend_from_slice(&(data.byte_len() as u64).to_le_bytes());
                data.extend_le(&mut bytes);
                base64::engine::general_purpose::STANDARD.encode_string(&bytes, &mut self.out);
            }
        }
        self.out.push_str("\n        </DataArray>\n");
    }
}

enum Num<'a> {
    F64(&'a [f64]),
    I32(&'a [i32]),
    I64(&'a [i64]),
}

impl Num<'_> {
    fn byte_len(&self) -> usize {
        match self {
            Num::F64(v) => v.len() * 8,
            Num::I32(v) => v.len() * 4,
            Num::I64(v) => v.len() * 8,
        }
    }
    fn extend_le(&self, out: &mut Vec<u8>) {
        match self {
            Num::F64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Num::I32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            Num::I64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        }
    }
    fn write_ascii(&self, out: &mut String) {
        fn join<T: std::fmt::Display>(v: &[T], out: &mut String) {
            for (i, x) in v.iter().enumerate() {
                if i > 0 {
                    out.push(' ');
                }
                write!(out, "{x}").unwrap();
            }
        }
        match self {
            Num::F64(v) => join(v, out),
            Num::I32(v) => join(v, out),
            Num::I64(v) => join(v, out),
        }
    }
}

fn escape(s: &str) -> String {
    quick_xml::escape::escape(s).into_owned()
}

/// One frame of a collection.
#[derive(Debug, Clone, PartialEq)]
pub struct PvdEntry {
    /// Simulation time of the frame (the caller's unit; SI seconds in the engine).
    pub time: f64,
    /// Part number (0 unless several files make up one frame).
    pub part: u32,
    /// The frame's file, relative to the collection's folder when it lies under it.
    pub file: String,
}

/// A `.pvd` time series of frame files, rewritten atomically after every change.
#[derive(Debug, Clone)]
pub struct PvdCollection {
    path: PathBuf,
    entries: Vec<PvdEntry>,
}

impl PvdCollection {
    /// Creates the collection file now, empty (already a valid file).
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        let c = Self {
            path: path.as_ref().to_path_buf(),
            entries: Vec::new(),
        };
        c.write()?;
        Ok(c)
    }

    /// Reads a collection written by this module (for resuming a run).
    pub fn load(path: impl AsRef<Path>) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        let text = fs::read_to_string(&path)?;
        let bad = |m: &str| io::Error::new(io::ErrorKind::InvalidData, m.to_owned());
        if !text.contains("type=\"Collection\"") || !text.contains("</VTKFile>") {
            return Err(bad("not a complete VTK collection file"));
        }
        let mut entries = Vec::new();
        let mut reader = quick_xml::Reader::from_str(&text);
        loop {
            let event = reader
                .read_event()
                .map_err(|e| bad(&format!("not well-formed XML: {e}")))?;
            let e = match event {
                quick_xml::events::Event::Empty(e) | quick_xml::events::Event::Start(e) => e,
                quick_xml::events::Event::Eof => break,
                _ => continue,
            };
            if e.name().as_ref() != "DataSet" {
                continue;
            }
            let (mut time, mut part, mut file) = (None, 0u32, None);
            for a in e.attributes() {
                let a = a.map_err(|e| bad(&format!("bad DataSet attribute: {e}")))?;
                let value = a
                    .normalized_value(quick_xml::XmlVersion::Implicit1_0)
                    .map_err(|e| bad(&format!("bad DataSet attribute: {e}")))?;
                match a.key.as_ref() {
                    "timestep" => time = value.parse::<f64>().ok(),
                    "part" => {
                        part = value
                            .parse()
                            .map_err(|_| bad("DataSet with an invalid part"))?
                    }
                    "file" => file = Some(value.into_owned()),
                    _ => {}
                }
            }
            let time = time.ok_or_else(|| bad("DataSet without a valid timestep"))?;
            let file = file.ok_or_else(|| bad("DataSet without a file"))?;
            entries.push(PvdEntry { time, part, file });
        }
        Ok(Self { path, entries })
    }

    /// Adds a frame (part 0) and rewrites the collection.
    pub fn push(&mut self, time: f64, file: impl AsRef<Path>) -> io::Result<()> {
        self.push_part(time, 0, file)
    }

    /// Adds one part of a frame and rewrites the collection. `file` is the frame's path
    /// as written (for example `out/frames/p_000010.vtp` for `out/particles.pvd`); it is
    /// stored relative to the collection's folder when it lies under it, else as given.
    pub fn push_part(&mut self, time: f64, part: u32, file: impl AsRef<Path>) -> io::Result<()> {
        if !time.is_finite() {
            return Err(invalid(format!("frame time {time} is not finite")));
        }
        let file = file.as_ref();
        let dir = parent_dir(&self.path);
        let rel = file.strip_prefix(dir).unwrap_or(file);
        self.entries.push(PvdEntry {
            time,
            part,
            file: rel.to_string_lossy().into_owned(),
        });
        self.write()
    }

    /// Drops the frames later than `time` (for resuming from a checkpoint) and
    /// rewrites the collection.
    pub fn retain_until(&mut self, time: f64) -> io::Result<()> {
        self.entries.retain(|e| e.time <= time);
        self.write()
    }

    /// The frames, in the order they were added.
    pub fn entries(&self) -> &[PvdEntry] {
        &self.entries
    }

    /// The collection's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn write(&self) -> io::Result<()> {
        let mut s = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" \
             byte_order=\"LittleEndian\">\n  <Collection>\n",
        );
        for e in &self.entries {
            writeln!(
                s,
                "    <DataSet timestep=\"{}\" group=\"\" part=\"{}\" file=\"{}\"/>",
                e.time,
                e.part,
                escape(&e.file)
            )
            .unwrap();
        }
        s.push_str("  </Collection>\n</VTKFile>\n");
        write_atomic(&self.path, s.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_of_a_frame_in_another_form_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let touch = |names: &[&str]| {
            for n in names {
                std::fs::write(d.join(n), b"x").unwrap();
            }
        };
        let exists = |n: &str| d.join(n).exists();
        // Three pieces of an earlier run on 3 ranks; now on 2 ranks.
        touch(&[
            "p_0001_0.vtp",
            "p_0001_1.vtp",
            "p_0001_2.vtp",
            "p_0001.pvtp",
            "p_0001.vtp",
        ]);
        remove_other_forms(d, "p_0001", Some(2)).unwrap();
        assert!(exists("p_0001_0.vtp") && exists("p_0001_1.vtp") && exists("p_0001.pvtp"));
        assert!(!exists("p_0001_2.vtp") && !exists("p_0001.vtp"));
        // Now one whole file: every piece and the index go; other frames stay.
        touch(&["p_0001.vtp", "p_0002_0.vtp"]);
        remove_other_forms(d, "p_0001", None).unwrap();
        assert!(exists("p_0001.vtp") && exists("p_0002_0.vtp"));
        assert!(!exists("p_0001_0.vtp") && !exists("p_0001_1.vtp") && !exists("p_0001.pvtp"));
        // Nothing to remove is fine.
        remove_other_forms(d, "p_0009", Some(1)).unwrap();
    }

    #[test]
    fn mismatched_lengths_and_bad_indices_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("x.vtp");
        let pts = [[0.0; 3]; 2];
        let r = [1.0];
        assert!(write_particles(&p, &pts, &[DataArray::f64("r", &r)], Encoding::Ascii).is_err());
        assert!(write_bonds(&p, &pts, &[[0, 2]], &[], &[], Encoding::Ascii).is_err());
        assert!(!p.exists());
    }

    #[test]
    fn pvd_stores_relative_paths_and_reloads() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("particles.pvd");
        let mut c = PvdCollection::create(&p).unwrap();
        c.push(0.5, dir.path().join("frames/a&b.vtp")).unwrap();
        c.push_part(1e-3, 1, "elsewhere/b.vtp").unwrap();
        let l = PvdCollection::load(&p).unwrap();
        assert_eq!(l.entries(), c.entries());
        assert_eq!(l.entries()[0].file, "frames/a&b.vtp");
        assert_eq!(l.entries()[1].part, 1);
        assert!(c.push(f64::NAN, "x.vtp").is_err());
    }
}
