//! Append-only CSV time series that a killed process leaves readable.
//!
//! Format: one header line of column names, then one line per record, fields separated
//! by `,`, lines ended by `\n`. Numbers: `f64` in Rust's shortest round-trip form
//! (`0.1`, `1e-7`, `-2.5e20`, `NaN`, `inf`, `-inf`), integers in decimal. Text fields
//! are quoted (RFC 4180 style) only when they hold `,`, `"`, `\r` or `\n`.
//!
//! Durability rule: records are formatted into memory and handed to an unbuffered
//! `File` opened in append mode with one `write_all` per batch (batch size
//! configurable, default 1 = every record goes straight to the kernel). So a
//! `SIGKILL` at any moment leaves the file ending at a complete record: the records
//! of the unflushed batch are lost, no half line is written by us. One case the
//! kernel does not rule out: a kill *inside* the `write` system call of a batch that
//! crosses a page boundary can cut that write short (Linux checks for a fatal signal
//! between pages; the test suite sees it about once in a hundred kills of a writer that
//! does nothing but write). The file then ends with a torn line: [`read_records`]
//! ignores an unterminated last line, and [`CsvLog::reopen_complete`] /
//! [`CsvLog::reopen_truncated`] cut it off, so readers of a live or killed log must
//! treat a last line without `\n` as absent. A power cut can lose what was not yet
//! synced; [`CsvLog::sync`] forces it.
//!
//! Resuming a run from a checkpoint taken after `n` records:
//! `CsvLog::reopen_truncated(path, header, n)` cuts the file back to exactly the
//! header and its first `n` records and appends from there.
//!
//! Not here: reading CSV in general (only [`read_records`], a small reader for files
//! this module wrote, used by tests and resume), or any notion of units (put them in the
//! column names: `stress_pa`, `strain`).

use std::fmt::Write as _;
use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

/// One CSV field. Built with `From` from `f64`, integers and `&str`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Field<'a> {
    /// Written in shortest round-trip form.
    F64(f64),
    /// Signed integer.
    I64(i64),
    /// Unsigned integer (step counts, ids).
    U64(u64),
    /// Text, quoted when needed.
    Text(&'a str),
}

impl From<f64> for Field<'_> {
    fn from(v: f64) -> Self {
        Field::F64(v)
    }
}
impl From<i64> for Field<'_> {
    fn from(v: i64) -> Self {
        Field::I64(v)
    }
}
impl From<i32> for Field<'_> {
    fn from(v: i32) -> Self {
        Field::I64(v.into())
    }
}
impl From<u64> for Field<'_> {
    fn from(v: u64) -> Self {
        Field::U64(v)
    }
}
impl From<usize> for Field<'_> {
    fn from(v: usize) -> Self {
        Field::U64(v as u64)
    }
}
impl<'a> From<&'a str> for Field<'a> {
    fn from(v: &'a str) -> Self {
        Field::Text(v)
    }
}

/// An append-only CSV log: header once, then records, each batch one `write_all`.
///
/// Pending records are written on [`flush_batch`](Self::flush_batch), when the batch
/// is full, and on drop (errors on drop are ignored; call `flush_batch` to see them).
#[derive(Debug)]
pub struct CsvLog {
    file: File,
    path: PathBuf,
    /// Bytes of the file known to end at a complete record.
    complete_len: u64,
    columns: usize,
    buf: String,
    pending: usize,
    batch: usize,
    records: u64,
}

impl CsvLog {
    /// Creates (or replaces) `path` holding the header line. The header is written
    /// atomically: the path holds either its old content or the header, never an
    /// empty or half-written header.
    pub fn create(path: impl AsRef<Path>, header: &[&str]) -> io::Result<Self> {
        let path = path.as_ref().to_path_buf();
        check_header(header)?;
        // The header lands atomically, so the file never exists without it.
        let mut line = String::new();
        push_header(&mut line, header);
        crate::atomic::write_atomic(&path, line.as_bytes())?;
        let file = OpenOptions::new().append(true).open(&path)?;
        Ok(Self::from_parts(
            file,
            path,
            header.len(),
            0,
            line.len() as u64,
        ))
    }

    /// Reopens a log written by this module, keeping its header and exactly its first
    /// `keep_records` records (anything after, complete or torn, is cut off), and
    /// appends from there. Fails with `InvalidData` if the header differs from
    /// `header`, or `UnexpectedEof` if the file has fewer than `keep_records` complete
    /// records.
    pub fn reopen_truncated(
        path: impl AsRef<Path>,
        header: &[&str],
        keep_records: u64,
    ) -> io::Result<Self> {
        Self::reopen(path.as_ref(), header, Some(keep_records))
    }

    /// Reopens a log keeping every complete record (a torn last line, if any, is cut
    /// off) and appends from there. [`records`](Self::records) tells how many were kept.
    pub fn reopen_complete(path: impl AsRef<Path>, header: &[&str]) -> io::Result<Self> {
        Self::reopen(path.as_ref(), header, None)
    }

    fn reopen(path: &Path, header: &[&str], keep: Option<u64>) -> io::Result<Self> {
        check_header(header)?;
        let bytes = fs::read(path)?;
        let mut expected = String::new();
        push_header(&mut expected, header);
        if !bytes.starts_with(expected.as_bytes()) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("{}: header differs from {:?}", path.display(), header),
            ));
        }
        let mut end = expected.len();
        let mut kept = 0u64;
        for line in bytes[expected.len()..].split_inclusive(|&b| b == b'\n') {
            if keep == Some(kept) || !line.ends_with(b"\n") {
                break;
            }
            end += line.len();
            kept += 1;
        }
        if let Some(k) = keep
            && kept < k
        {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                format!(
                    "{}: asked to keep {k} records, file has {kept}",
                    path.display()
                ),
            ));
        }
        let file = OpenOptions::new().write(true).open(path)?;
        file.set_len(end as u64)?;
        file.sync_all()?;
        drop(file);
        let file = OpenOptions::new().append(true).open(path)?;
        Ok(Self::from_parts(
            file,
            path.to_path_buf(),
            header.len(),
            kept,
            end as u64,
        ))
    }

    fn from_parts(
        file: File,
        path: PathBuf,
        columns: usize,
        records: u64,
        complete_len: u64,
    ) -> Self {
        Self {
            file,
            path,
            complete_len,
            columns,
            buf: String::new(),
            pending: 0,
            batch: 1,
            records,
        }
    }

    /// Sets how many records are gathered before one `write_all` (at least 1).
    /// Larger batches cost fewer system calls; a kill loses up to `n - 1` records.
    pub fn with_batch_size(mut self, n: usize) -> Self {
        self.batch = n.max(1);
        self
    }

    /// Same as [`with_batch_size`](Self::with_batch_size), in place.
    pub fn set_batch_size(&mut self, n: usize) -> io::Result<()> {
        self.batch = n.max(1);
        if self.pending >= self.batch {
            self.flush_batch()?;
        }
        Ok(())
    }

    /// Appends one record of numbers. Its length must equal the header's.
    pub fn append(&mut self, values: &[f64]) -> io::Result<()> {
        self.check_len(values.len())?;
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                self.buf.push(',');
            }
            write!(self.buf, "{v}").expect("write to String");
        }
        self.end_record()
    }

    /// Appends one record of mixed fields. Its length must equal the header's.
    pub fn append_fields(&mut self, fields: &[Field<'_>]) -> io::Result<()> {
        self.check_len(fields.len())?;
        for (i, f) in fields.iter().enumerate() {
            if i > 0 {
                self.buf.push(',');
            }
            match *f {
                Field::F64(v) => write!(self.buf, "{v}"),
                Field::I64(v) => write!(self.buf, "{v}"),
                Field::U64(v) => write!(self.buf, "{v}"),
                Field::Text(s) => {
                    push_text(&mut self.buf, s);
                    Ok(())
                }
            }
            .expect("write to String");
        }
        self.end_record()
    }

    fn check_len(&self, n: usize) -> io::Result<()> {
        if n == self.columns {
            Ok(())
        } else {
            Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "{}: record has {n} fields, header has {}",
                    self.path.display(),
                    self.columns
                ),
            ))
        }
    }

    fn end_record(&mut self) -> io::Result<()> {
        self.buf.push('\n');
        self.pending += 1;
        self.records += 1;
        if self.pending >= self.batch {
            self.flush_batch()?;
        }
        Ok(())
    }

    /// Writes the pending records with one `write_all`. On error (a full disk, a
    /// quota) the pending records are dropped from memory and the file is cut back to
    /// its last complete record, so it never ends in a cut number; the error names the
    /// file and how many records it holds.
    pub fn flush_batch(&mut self) -> io::Result<()> {
        if self.pending == 0 {
            return Ok(());
        }
        let r = self.file.write_all(self.buf.as_bytes());
        let written = self.buf.len() as u64;
        let lost = self.pending as u64;
        self.buf.clear();
        self.pending = 0;
        match r {
            Ok(()) => {
                self.complete_len += written;
                Ok(())
            }
            Err(e) => {
                // Shrinking a file needs no space: this works on a full disk.
                let cut = self.file.set_len(self.complete_len);
                self.records -= lost;
                Err(io::Error::new(
                    e.kind(),
                    format!(
                        "{}: {e}; the file keeps its header and first {} complete records{}",
                        self.path.display(),
                        self.records,
                        match cut {
                            Ok(()) => String::new(),
                            Err(c) => format!(" (cutting off the torn record failed: {c})"),
                        }
                    ),
                ))
            }
        }
    }

    /// Flushes the batch and asks the kernel to put the data on disk (`sync_data`).
    pub fn sync(&mut self) -> io::Result<()> {
        self.flush_batch()?;
        self.file.sync_data()
    }

    /// Records appended so far, counting those kept on reopen and those still pending.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Records appended but not yet written to the file.
    pub fn pending(&self) -> usize {
        self.pending
    }

    /// Number of columns.
    pub fn columns(&self) -> usize {
        self.columns
    }

    /// The log's path.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for CsvLog {
    fn drop(&mut self) {
        let _ = self.flush_batch();
    }
}

fn check_header(header: &[&str]) -> io::Result<()> {
    if header.is_empty() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "CSV header has no columns",
        ));
    }
    Ok(())
}

fn push_header(out: &mut String, header: &[&str]) {
    for (i, h) in header.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        push_text(out, h);
    }
    out.push('\n');
}

fn push_text(out: &mut String, s: &str) {
    if s.contains([',', '"', '\n', '\r']) {
        out.push('"');
        out.push_str(&s.replace('"', "\"\""));
        out.push('"');
    } else {
        out.push_str(s);
    }
}

/// Reads a CSV file of numbers as this module writes it: returns the header and the
/// complete records (a torn last line without `\n` is ignored). Fails with
/// `InvalidData` on a field that is not a number or a record of the wrong length.
/// Parsed with the `csv` crate (quoted fields in the header are read as such).
pub fn read_records(path: impl AsRef<Path>) -> io::Result<(Vec<String>, Vec<Vec<f64>>)> {
    let text = fs::read_to_string(path.as_ref())?;
    let bad = |m: String| io::Error::new(io::ErrorKind::InvalidData, m);
    // Only complete lines: a run killed mid-write leaves a torn last one.
    let complete = match text.rfind('\n') {
        Some(k) => &text[..=k],
        None => return Err(bad("no complete header line".into())),
    };
    let mut reader = ::csv::ReaderBuilder::new()
        .has_headers(true)
        .from_reader(complete.as_bytes());
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| bad(format!("header: {e}")))?
        .iter()
        .map(str::to_owned)
        .collect();
    let mut records = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| bad(format!("record {i}: {e}")))?;
        let values = rec
            .iter()
            .map(|f| {
                f.parse::<f64>()
                    .map_err(|e| bad(format!("record {i}: field {f:?}: {e}")))
            })
            .collect::<io::Result<Vec<f64>>>()?;
        records.push(values);
    }
    Ok((header, records))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_round_trip_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let vals = [0.1, 1.0 / 3.0, -2.5e-300, 6.02214076e23, f64::MIN_POSITIVE];
        {
            let mut log = CsvLog::create(&p, &["a", "b", "c", "d", "e"]).unwrap();
            log.append(&vals).unwrap();
        }
        let (h, r) = read_records(&p).unwrap();
        assert_eq!(h, ["a", "b", "c", "d", "e"]);
        assert_eq!(r.len(), 1);
        for (a, b) in r[0].iter().zip(vals) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn wrong_length_is_rejected_and_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let mut log = CsvLog::create(&p, &["a", "b"]).unwrap();
        assert!(log.append(&[1.0]).is_err());
        assert_eq!(log.records(), 0);
        drop(log);
        assert_eq!(fs::read_to_string(&p).unwrap(), "a,b\n");
    }

    #[test]
    fn batch_is_held_until_full() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let mut log = CsvLog::create(&p, &["x"]).unwrap().with_batch_size(3);
        log.append(&[1.0]).unwrap();
        log.append(&[2.0]).unwrap();
        assert_eq!(log.pending(), 2);
        assert_eq!(read_records(&p).unwrap().1.len(), 0);
        log.append(&[3.0]).unwrap();
        assert_eq!(log.pending(), 0);
        assert_eq!(read_records(&p).unwrap().1.len(), 3);
    }

    #[test]
    fn mixed_fields_and_quoting() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        {
            let mut log = CsvLog::create(&p, &["step", "name", "v"]).unwrap();
            log.append_fields(&[7u64.into(), "a,\"b\"".into(), (-1i64).into()])
                .unwrap();
        }
        assert_eq!(
            fs::read_to_string(&p).unwrap(),
            "step,name,v\n7,\"a,\"\"b\"\"\",-1\n"
        );
    }
}
