//! Checkpoints: the complete state of a [`World`] (and of the run driving it) in one
//! file, written atomically, read back into a world that continues bit for bit as one
//! that never stopped.
//!
//! # File format (version [`FORMAT_VERSION`])
//!
//! ```text
//! offset  size  field
//!      0     8  magic  b"DEMBCKPT"
//!      8     4  format version, u32 little-endian
//!     12     8  payload length in bytes, u64 little-endian
//!     20     4  CRC-32 (IEEE) of the payload, u32 little-endian
//!     24     n  payload: postcard encoding of the envelope below
//! ```
//!
//! The payload is `{ kind, engine_version, world, extra, parts }`: `kind` names what wrote it
//! (`"world"` for [`World::save_checkpoint`], `"cylinder"` for the compression run),
//! `world` is the world's [`WorldData`], field for field (model, state, bonds with
//! their loads and results, failure log, contact pairs with their histories and
//! results, plates, law, effects, time step, skin, critical step, counters, the Verlet
//! reference positions, plate work, external loads), and `extra`
//! is the driver's own state, postcard-encoded on its own so that a plain
//! [`World::load_checkpoint`] can read any checkpoint's world, and `parts` is empty.
//!
//! # A split run's checkpoint: a manifest and one part file per rank
//!
//! A world split over ranks ([`crate::dist::DistWorld::save_checkpoint`]) writes no
//! whole world anywhere. Each rank writes what it owns (its particles, the bonds and
//! touching contacts whose first particle it owns, the failures it logged) into its
//! own part file, in the folder [`parts_dir`] next to the checkpoint, named
//! [`part_file_name`] by the step and the rank; each part file is
//! [`PART_MAGIC`] and the same 16 bytes of version, length and CRC-32 as above, then
//! the rank's records (their format is [`crate::dist`]'s). Then rank 0 writes the
//! checkpoint itself as the *manifest*: the same envelope, whose `world` holds no
//! particles (only what every rank shares: materials, plates, law, effects, time step,
//! skin, time, critical step, counters, the failures logged before the split) and
//! whose `parts` lists each part file with its length and CRC-32, in rank order. A
//! manifest is written after all its parts and replaces the previous checkpoint
//! atomically; part files of older steps are removed only after that, so a crash at
//! any moment leaves a checkpoint whose parts are all there. [`World::load_checkpoint`]
//! refuses a manifest (it cannot read the records); [`crate::dist::load_checkpoint`]
//! reads both kinds, on any number of ranks.
//!
//! Why postcard: a compact binary serde format with a documented, stable wire format
//! (1.x), no `unsafe`, actively kept; floats are stored as their exact 8 bytes (NaN
//! and −0 included), which a bit-for-bit resume needs and JSON/RON would not give
//! (RON and JSON lose NaN/∞ and are ~3× larger). bincode was the other candidate; its
//! maintenance stopped in 2025.
//!
//! What is not saved, and why it does not matter:
//! - the pair source (rapier bodies, broad phase): it holds no history, and is rebuilt
//!   at the saved Verlet reference positions (where an uninterrupted run's broad phase
//!   has its particles after partial refreshes); the saved candidate pairs and the
//!   saved Verlet references keep the next update at the same step as in an
//!   uninterrupted run;
//! - the gather lists (CSR): rebuilt from the pair lists, they are a pure function of
//!   them;
//! - the kernels and the law's pair properties: chosen and computed again from the
//!   saved law, effects, materials and plates by [`World::assemble`], the function
//!   every world is made by (a pure function of them, so the same bits);
//! - [`World::timers`]: wall time, reset to zero.
//!
//! Every way a file can be wrong gives [`DembondError::Checkpoint`] naming the file and
//! the problem: missing, shorter than its header or its stated length, longer, bad
//! magic, another format version, checksum mismatch, a payload that does not decode or
//! whose arrays disagree in length or index out of range, or another kind of run.

use crate::engine::pairs::{PairSource, PairSourceKind};
use crate::engine::world::{World, WorldData};
use crate::error::{DembondError, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// First bytes of every checkpoint file.
pub const MAGIC: [u8; 8] = *b"DEMBCKPT";
/// The format version this build writes and reads. Bump it whenever the payload's
/// layout changes (a field added, removed, reordered or retyped anywhere in it).
pub const FORMAT_VERSION: u32 = 10;
/// Length of the fixed header (magic, version, length, checksum).
pub const HEADER_LEN: usize = 24;
/// First bytes of a split checkpoint's part file.
pub const PART_MAGIC: [u8; 8] = *b"DEMBPART";

/// One part file of a split run's checkpoint, as its manifest lists it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PartFile {
    /// File name inside [`parts_dir`].
    pub name: String,
    /// Length of the whole file in bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE) of the whole file.
    pub crc32: u32,
}

/// The folder of a split checkpoint's part files: `checkpoint.bin` → `checkpoint.parts`.
pub fn parts_dir(checkpoint: &Path) -> std::path::PathBuf {
    checkpoint.with_extension("parts")
}

/// The part file of `rank` (of `ranks`) at `step`.
pub fn part_file_name(step: u64, rank: usize, ranks: usize) -> String {
    format!("step-{step:012}.rank-{rank}-of-{ranks}.bin")
}

/// Whether `name` is a part file's name ([`part_file_name`]'s pattern).
fn is_part_file_name(name: &str) -> bool {
    name.starts_with("step-") && name.contains(".rank-") && name.ends_with(".bin")
}
/// The `kind` of a checkpoint written by [`World::save_checkpoint`].
pub const KIND_WORLD: &str = "world";

#[derive(Serialize)]
struct EnvelopeOut<'a> {
    kind: &'a str,
    engine_version: &'a str,
    world: &'a WorldData,
    extra: &'a [u8],
    parts: &'a [PartFile],
}

impl<'a> EnvelopeOut<'a> {
    /// The envelope of `world` for driver `kind`, stamped with this engine's version.
    fn new(world: &'a WorldData, kind: &'a str, extra: &'a [u8], parts: &'a [PartFile]) -> Self {
        EnvelopeOut {
            kind,
            engine_version: env!("CARGO_PKG_VERSION"),
            world,
            extra,
            parts,
        }
    }
}

#[derive(Deserialize)]
struct Envelope {
    kind: String,
    #[allow(dead_code)]
    engine_version: String,
    world: WorldData,
    extra: Vec<u8>,
    parts: Vec<PartFile>,
}

fn bad(path: &Path, problem: impl Into<String>) -> DembondError {
    DembondError::Checkpoint {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

impl WorldData {
    /// Checks that every array has its length and every index its range, so a decoded
    /// but inconsistent payload is refused instead of panicking later in a pass.
    fn check(&self) -> std::result::Result<(), String> {
        let m = &self.model;
        let s = &self.state;
        let n = m.radius.len();
        let nm = m.materials.len();
        let np = self.plates.len();
        let same = |name: &str, len: usize, want: usize| {
            if len == want {
                Ok(())
            } else {
                Err(format!("{name} has {len} entries, expected {want}"))
            }
        };
        same("model.mass", m.mass.len(), n)?;
        same("model.inv_mass", m.inv_mass.len(), n)?;
        same("model.inertia", m.inertia.len(), n)?;
        same("model.inv_inertia", m.inv_inertia.len(), n)?;
        same("model.material", m.material.len(), n)?;
        same("state.position", s.position.len(), n)?;
        same("state.velocity", s.velocity.len(), n)?;
        same("state.angular_velocity", s.angular_velocity.len(), n)?;
        same("state.orientation", s.orientation.len(), n)?;
        same("state.force", s.force.len(), n)?;
        same("state.torque", s.torque.len(), n)?;
        same("state.initial_position", s.initial_position.len(), n)?;
        if let Some(k) = m.material.iter().position(|&k| k as usize >= nm) {
            return Err(format!(
                "particle {k} has material {} of {nm}",
                m.material[k]
            ));
        }
        if let Some(k) = self.plates.iter().position(|p| p.material as usize >= nm) {
            return Err(format!("plate {k} has a material out of range"));
        }
        let nb = self.bonds.pairs.len();
        let (n_props, n_loads) = self.bonds.stored_lengths();
        same("bond_props", n_props, nb)?;
        same("bond_loads", n_loads, nb)?;
        same("bond_out", self.bonds.out.len(), nb)?;
        let sphere_pairs_ok = |name: &str, pairs: &[[u32; 2]]| match pairs
            .iter()
            .position(|p| !(p[0] < p[1] && (p[1] as usize) < n))
        {
            None => Ok(()),
            Some(k) => Err(format!(
                "{name}[{k}] = {:?} is not a pair of 0..{n}",
                pairs[k]
            )),
        };
        sphere_pairs_ok("bond_pairs", &self.bonds.pairs)?;
        sphere_pairs_ok("contact_pairs", &self.contacts.pairs)?;
        // The stores merge histories of sorted, unique pair lists.
        for (name, pairs) in [
            ("contact_pairs", &self.contacts.pairs),
            ("plate_pairs", &self.plate_contacts.pairs),
        ] {
            if let Some(k) = pairs.windows(2).position(|w| w[0] >= w[1]) {
                return Err(format!("{name} is not sorted and unique at {}", k + 1));
            }
        }
        // What the rapier pair source is rebuilt from must be finite (in f32 mm too).
        let usable = |v: f64| v.is_finite() && v.abs() < 1e30;
        if let Some(k) = (0..n).position(|k| {
            !(s.position[k].iter().all(|&c| usable(c)) && usable(m.radius[k]) && m.radius[k] > 0.0)
        }) {
            return Err(format!(
                "particle {k} has a non-finite position or a bad radius"
            ));
        }
        if let Some(k) = self.plates.iter().position(|p| {
            !(p.center
                .iter()
                .chain(p.half_extents.iter())
                .all(|&c| usable(c)))
        }) {
            return Err(format!("plate {k} has a non-finite centre or extent"));
        }
        if let Some(k) = self
            .bonds
            .broken
            .iter()
            .position(|f| f.particles[0] as usize >= n || f.particles[1] as usize >= n)
        {
            return Err(format!("broken[{k}] names a particle out of range"));
        }
        // The saved form has one history and one result per pair; where their counts
        // did not match the pairs, the store kept their lengths to say so here.
        let nc = self.contacts.pairs.len();
        if let Some([h, o]) = self.contacts.loaded_mismatch() {
            same("contact_history", h, nc)?;
            same("contact_out", o, nc)?;
        }
        let npc = self.plate_contacts.pairs.len();
        if let Some([h, o]) = self.plate_contacts.loaded_mismatch() {
            same("plate_history", h, npc)?;
            same("plate_out", o, npc)?;
        }
        if let Some(k) = self
            .plate_contacts
            .pairs
            .iter()
            .position(|p| p[0] as usize >= n || p[1] as usize >= np)
        {
            return Err(format!(
                "plate_pairs[{k}] = {:?} is not (particle, plate) of ({n}, {np})",
                self.plate_contacts.pairs[k]
            ));
        }
        same("reference", self.reference.len(), n)?;
        same("plate_reference", self.plate_reference.len(), np)?;
        // The rapier pair source is rebuilt at the references.
        if let Some(k) = (0..n).position(|k| !self.reference[k].iter().all(|&c| usable(c))) {
            return Err(format!("particle {k} has a non-finite Verlet reference"));
        }
        if let Some(k) = self
            .plate_reference
            .iter()
            .position(|r| !r.iter().all(|&c| usable(c)))
        {
            return Err(format!("plate {k} has a non-finite Verlet reference"));
        }
        Ok(())
    }
}

/// Encodes a world and a driver's state as checkpoint bytes (header + payload).
pub fn encode<T: Serialize>(w: &World, kind: &str, extra: &T) -> Result<Vec<u8>> {
    encode_manifest(w.data(), kind, &encode_extra(extra)?, &[])
}

/// A driver's state encoded as a checkpoint's `extra`.
pub fn encode_extra<T: Serialize>(extra: &T) -> Result<Vec<u8>> {
    postcard::to_stdvec(extra)
        .map_err(|e| DembondError::Other(format!("encoding checkpoint state: {e}")))
}

/// Checkpoint bytes of `world`, an encoded driver state and the part files that hold
/// the rest of the world (none: `world` is the whole world).
pub(crate) fn encode_manifest(
    world: &WorldData,
    kind: &str,
    extra: &[u8],
    parts: &[PartFile],
) -> Result<Vec<u8>> {
    let env = EnvelopeOut::new(world, kind, extra, parts);
    let payload = postcard::to_stdvec(&env)
        .map_err(|e| DembondError::Other(format!("encoding checkpoint: {e}")))?;
    Ok(framed(&MAGIC, &payload))
}

/// `payload` behind a header: `magic`, the format version, its length and CRC-32.
pub(crate) fn framed(magic: &[u8; 8], payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&header(magic, payload));
    out.extend_from_slice(payload);
    out
}

/// The header [`framed`] puts before `payload`.
fn header(magic: &[u8; 8], payload: &[u8]) -> [u8; HEADER_LEN] {
    header_of(magic, payload.len() as u64, crc32fast::hash(payload))
}

/// The header of a payload of `len` bytes with CRC-32 `crc`.
fn header_of(magic: &[u8; 8], len: u64, crc: u32) -> [u8; HEADER_LEN] {
    let mut h = [0u8; HEADER_LEN];
    h[..8].copy_from_slice(magic);
    h[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    h[12..20].copy_from_slice(&len.to_le_bytes());
    h[20..24].copy_from_slice(&crc.to_le_bytes());
    h
}

/// A writer that passes its bytes on to `inner` and counts them and their CRC-32.
struct Counted<W> {
    inner: W,
    len: u64,
    crc: crc32fast::Hasher,
}

impl<W> Counted<W> {
    fn new(inner: W) -> Self {
        Counted {
            inner,
            len: 0,
            crc: crc32fast::Hasher::new(),
        }
    }

    fn len_and_crc(&self) -> (u64, u32) {
        (self.len, self.crc.clone().finalize())
    }
}

impl<W: std::io::Write> std::io::Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.len += n as u64;
        self.crc.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes `value`, postcard-encoded behind its header ([`framed`]'s bytes), to `path`
/// atomically, without the encoding in memory. The header, which comes first, needs
/// the payload's length and CRC-32: a first encoding into a sink counts them, a second
/// goes to the file after the header (postcard's encoding of a value is one sequence
/// of bytes, and the second pass is checked against the first). Holding the encoding
/// and its framed copy had raised the paper specimen's peak from 136 MB to 246 MB at
/// each checkpoint (docs/performance.md, twenty-first part).
fn write_framed<T: Serialize + ?Sized>(path: &Path, magic: &[u8; 8], value: &T) -> Result<()> {
    let encoding = |e: postcard::Error| DembondError::Other(format!("encoding checkpoint: {e}"));
    let io = |source| DembondError::Io {
        context: format!("writing checkpoint {}", path.display()),
        source,
    };
    let sink = std::io::BufWriter::with_capacity(1 << 16, Counted::new(std::io::sink()));
    let sink = postcard::to_io(value, sink).map_err(encoding)?;
    let (len, crc) = sink
        .into_inner()
        .map_err(|e| io(e.into_error()))?
        .len_and_crc();
    let mut file = crate::atomic::AtomicFile::create(path).map_err(io)?;
    std::io::Write::write_all(&mut file, &header_of(magic, len, crc)).map_err(io)?;
    let file = postcard::to_io(value, Counted::new(file)).map_err(encoding)?;
    if file.len_and_crc() != (len, crc) {
        // Dropping the file removes it: the checkpoint before stays.
        return Err(DembondError::Other(format!(
            "encoding checkpoint {}: the second encoding differs from the first",
            path.display()
        )));
    }
    file.inner.commit().map_err(io)
}

/// Checks the header and checksum and returns the payload.
fn payload<'b>(path: &Path, bytes: &'b [u8]) -> Result<&'b [u8]> {
    framed_payload(path, bytes, &MAGIC, "checkpoint")
}

/// Checks a header with `magic` (a `what` file) and its checksum; returns the payload.
pub(crate) fn framed_payload<'b>(
    path: &Path,
    bytes: &'b [u8],
    magic: &[u8; 8],
    what: &str,
) -> Result<&'b [u8]> {
    if bytes.len() < HEADER_LEN {
        return Err(bad(
            path,
            format!(
                "truncated: {} bytes, shorter than the {HEADER_LEN}-byte header",
                bytes.len()
            ),
        ));
    }
    if bytes[..8] != *magic {
        return Err(bad(
            path,
            format!(
                "not a dembond {what} (first bytes {:?}, expected {:?})",
                String::from_utf8_lossy(&bytes[..8]),
                String::from_utf8_lossy(magic)
            ),
        ));
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(bad(
            path,
            format!(
                "format version {version}, this build of dembond {} reads version \
                 {FORMAT_VERSION} only (resume it with the build that wrote it)",
                env!("CARGO_PKG_VERSION")
            ),
        ));
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let have = (bytes.len() - HEADER_LEN) as u64;
    if have < len {
        return Err(bad(
            path,
            format!("truncated: the header announces {len} payload bytes, the file has {have}"),
        ));
    }
    if have > len {
        return Err(bad(
            path,
            format!(
                "{} bytes after the announced {len}-byte payload (corrupt length or appended data)",
                have - len
            ),
        ));
    }
    let crc = u32::from_le_bytes(bytes[20..24].try_into().expect("4 bytes"));
    let body = &bytes[HEADER_LEN..];
    let actual = crc32fast::hash(body);
    if crc != actual {
        return Err(bad(
            path,
            format!(
                "checksum mismatch (stored {crc:08x}, computed {actual:08x}): the file is corrupt"
            ),
        ));
    }
    Ok(body)
}

/// A checkpoint's envelope, decoded but not checked: the world (no particles where
/// `parts` lists part files), the driver's state still encoded, and the parts.
pub(crate) struct Decoded {
    pub(crate) world: WorldData,
    pub(crate) extra: Vec<u8>,
    pub(crate) parts: Vec<PartFile>,
}

/// Decodes checkpoint bytes read from `path` (named in errors) into their envelope.
/// With `kind`, a checkpoint of another kind is refused.
pub(crate) fn decode_envelope(path: &Path, bytes: &[u8], kind: Option<&str>) -> Result<Decoded> {
    let body = payload(path, bytes)?;
    let (env, rest): (Envelope, &[u8]) = postcard::take_from_bytes(body)
        .map_err(|e| bad(path, format!("payload does not decode: {e}")))?;
    if !rest.is_empty() {
        return Err(bad(
            path,
            format!("{} bytes left after the payload", rest.len()),
        ));
    }
    if let Some(k) = kind
        && env.kind != k
    {
        return Err(bad(
            path,
            format!("a checkpoint of a {:?} run, expected a {k:?} one", env.kind),
        ));
    }
    Ok(Decoded {
        world: env.world,
        extra: env.extra,
        parts: env.parts,
    })
}

/// Decodes checkpoint bytes read from `path` (named in errors): the world and the
/// driver's state, still encoded. With `kind`, a checkpoint of another kind is refused.
/// A split run's manifest is refused (see the module's documentation).
pub fn decode(
    path: &Path,
    bytes: &[u8],
    kind: Option<&str>,
    source: Option<Box<dyn PairSource>>,
) -> Result<(World, Vec<u8>)> {
    let d = decode_envelope(path, bytes, kind)?;
    if !d.parts.is_empty() {
        return Err(bad(
            path,
            format!(
                "a split run's checkpoint, its world in {} part files in {}: \
                 read it with dembond::dist::load_checkpoint",
                d.parts.len(),
                parts_dir(path).display()
            ),
        ));
    }
    Ok((assemble_checked(path, d.world, source)?, d.extra))
}

/// The world of a checkpoint's whole-world data, checked, with `source` or a rapier
/// pair source rebuilt at the saved Verlet references.
fn assemble_checked(
    path: &Path,
    world: WorldData,
    source: Option<Box<dyn PairSource>>,
) -> Result<World> {
    let Some(source) = source else {
        return assemble_listing(path, world, PairSourceKind::Rapier);
    };
    check_data(path, &world)?;
    Ok(World::assemble(world, source))
}

/// The world of a checkpoint's whole-world data, checked, listing its pairs with a
/// source of `kind` made at the saved Verlet references (the only source it makes;
/// at the references, where an uninterrupted run's list has them, since a partial
/// refresh moves only some of them).
pub(crate) fn assemble_listing(
    path: &Path,
    world: WorldData,
    kind: PairSourceKind,
) -> Result<World> {
    check_data(path, &world)?;
    let source = world.source_at_reference(kind);
    let mut w = World::assemble(world, source);
    w.set_pair_source_kind(kind);
    Ok(w)
}

/// Refuses data whose parts do not fit together.
fn check_data(path: &Path, world: &WorldData) -> Result<()> {
    world
        .check()
        .map_err(|e| bad(path, format!("inconsistent world: {e}")))
}

/// The payload of part file `name` of the checkpoint at `path`, checked against the
/// manifest's length and CRC-32 and its own header.
pub(crate) fn read_part(path: &Path, part: &PartFile) -> Result<Vec<u8>> {
    let file = parts_dir(path).join(&part.name);
    let bytes = std::fs::read(&file).map_err(|e| {
        bad(
            &file,
            format!(
                "part file of the checkpoint {} cannot be read: {e}",
                path.display()
            ),
        )
    })?;
    if bytes.len() as u64 != part.bytes || crc32fast::hash(&bytes) != part.crc32 {
        return Err(bad(
            &file,
            format!(
                "part file is {} bytes with CRC-32 {:08x}, the manifest {} lists {} bytes \
                 with {:08x}: not the part this checkpoint was written with",
                bytes.len(),
                crc32fast::hash(&bytes),
                path.display(),
                part.bytes,
                part.crc32
            ),
        ));
    }
    Ok(framed_payload(&file, &bytes, &PART_MAGIC, "checkpoint part file")?.to_vec())
}

/// Writes one part file of the checkpoint at `path` atomically; returns its entry.
/// The records go to the file behind their header, not copied into one buffer first
/// (a part is a rank's share of the world).
pub(crate) fn write_part(path: &Path, name: String, records: &[u8]) -> Result<PartFile> {
    let dir = parts_dir(path);
    std::fs::create_dir_all(&dir).map_err(|source| DembondError::Io {
        context: format!("creating {}", dir.display()),
        source,
    })?;
    let file = dir.join(&name);
    let head = header(&PART_MAGIC, records);
    let written = (|| {
        use std::io::Write;
        let mut f = crate::atomic::AtomicFile::create(&file)?;
        f.write_all(&head)?;
        f.write_all(records)?;
        f.commit()
    })();
    written.map_err(|source| DembondError::Io {
        context: format!("writing checkpoint part {}", file.display()),
        source,
    })?;
    let mut crc = crc32fast::Hasher::new();
    crc.update(&head);
    crc.update(records);
    Ok(PartFile {
        name,
        bytes: (HEADER_LEN + records.len()) as u64,
        crc32: crc.finalize(),
    })
}

/// Writes a split run's manifest atomically, then removes the part files next to it
/// that it does not list (an earlier step's, another rank count's) and, for a
/// whole-world checkpoint (`parts` empty), the part folder.
pub(crate) fn write_manifest(path: &Path, bytes: &[u8], parts: &[PartFile]) -> Result<()> {
    write(path, bytes)?;
    remove_stale_parts(path, parts)
}

/// Removes the checkpoint at `path` and its part files, if there are any.
pub fn remove(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(source) => {
            return Err(DembondError::Io {
                context: format!("removing the checkpoint {}", path.display()),
                source,
            });
        }
    }
    remove_stale_parts(path, &[])
}

fn remove_stale_parts(path: &Path, keep: &[PartFile]) -> Result<()> {
    let dir = parts_dir(path);
    let entries = match std::fs::read_dir(&dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(source) => {
            return Err(DembondError::Io {
                context: format!("listing {}", dir.display()),
                source,
            });
        }
    };
    let io = |p: &Path, source| DembondError::Io {
        context: format!("removing the stale checkpoint part {}", p.display()),
        source,
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if is_part_file_name(&name) && !keep.iter().any(|k| k.name == name) {
            std::fs::remove_file(e.path()).map_err(|s| io(&e.path(), s))?;
        }
    }
    if keep.is_empty() {
        // Empty now, unless someone put other files there: then it stays.
        let _ = std::fs::remove_dir(&dir);
    }
    Ok(())
}

/// Decodes a driver's state from the bytes [`decode`] returned.
pub fn decode_extra<T: DeserializeOwned>(path: &Path, extra: &[u8]) -> Result<T> {
    match postcard::take_from_bytes::<T>(extra) {
        Ok((v, [])) => Ok(v),
        Ok((_, rest)) => Err(bad(
            path,
            format!("{} bytes left after the run state", rest.len()),
        )),
        Err(e) => Err(bad(path, format!("run state does not decode: {e}"))),
    }
}

/// Writes `bytes` to `path` atomically (temporary file, fsync, rename).
fn write(path: &Path, bytes: &[u8]) -> Result<()> {
    crate::atomic::write_atomic(path, bytes).map_err(|source| DembondError::Io {
        context: format!("writing checkpoint {}", path.display()),
        source,
    })
}

pub(crate) fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| bad(path, format!("cannot be read: {e}")))
}

/// Saves a world and a driver's state (`kind` names the driver) atomically.
pub fn save_with<T: Serialize>(path: &Path, w: &World, kind: &str, extra: &T) -> Result<()> {
    save_encoded(path, w, kind, &encode_extra(extra)?)
}

/// Saves a world and a driver's state already encoded ([`encode_extra`]) atomically.
pub fn save_encoded(path: &Path, w: &World, kind: &str, extra: &[u8]) -> Result<()> {
    write_framed(path, &MAGIC, &EnvelopeOut::new(w.data(), kind, extra, &[]))?;
    remove_stale_parts(path, &[])
}

/// Loads a checkpoint written by [`save_with`] with the same `kind`.
pub fn load_with<T: DeserializeOwned>(path: &Path, kind: &str) -> Result<(World, T)> {
    let (w, extra) = decode(path, &read(path)?, Some(kind), None)?;
    Ok((w, decode_extra(path, &extra)?))
}

impl World {
    /// Saves the complete state of the world to `path`, atomically (see
    /// [`crate::engine::checkpoint`] for the format). A world loaded from it with
    /// [`World::load_checkpoint`] continues bit for bit as this one.
    pub fn save_checkpoint(&self, path: impl AsRef<Path>) -> Result<()> {
        save_with(path.as_ref(), self, KIND_WORLD, &())
    }

    /// Loads a world from a checkpoint (of any kind: a run's checkpoint gives its
    /// world), with a rapier pair source rebuilt at the saved Verlet references.
    pub fn load_checkpoint(path: impl AsRef<Path>) -> Result<World> {
        let path = path.as_ref();
        Ok(decode(path, &read(path)?, None, None)?.0)
    }

    /// Like [`World::load_checkpoint`] with another pair source (one made for the same
    /// particles and plates, as for [`crate::engine::world::WorldBuilder::build_with_source`]).
    pub fn load_checkpoint_with_source(
        path: impl AsRef<Path>,
        source: Box<dyn PairSource>,
    ) -> Result<World> {
        let path = path.as_ref();
        Ok(decode(path, &read(path)?, None, Some(source))?.0)
    }
}
