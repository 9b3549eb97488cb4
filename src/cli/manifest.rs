//! The manifest of a run folder (`manifest.json`): the command, dembond's version, the
//! run's options in full (after presets and overrides), the size and CRC-32 of every
//! input file, and each resumption with what it accepted. Written atomically when a
//! run starts; checked by `cylinder --resume`, which refuses a checkpoint that is not
//! the folder's run (copied in from another, or from a folder without a manifest) and
//! options given with `--resume` that differ from the checkpoint's, naming each field,
//! unless `--accept-mismatch` is given — then the checkpoint's options are used and
//! what was accepted is recorded here. Not here: the lock and the refusal to replace
//! results ([`super::run_folder`]).

use crate::error::{DembondError, Problem, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The manifest's file name in a run folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// An input file as it was when the run started.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    /// Its path as given.
    pub path: String,
    /// Size (bytes).
    pub bytes: u64,
    /// CRC-32 (IEEE) of its content, hexadecimal.
    pub crc32: String,
}

impl InputFile {
    /// Reads `path` and records its size and checksum.
    pub fn of(path: &Path) -> Result<InputFile> {
        let bytes = std::fs::read(path).map_err(|source| DembondError::Io {
            context: format!("reading {}", path.display()),
            source,
        })?;
        Ok(InputFile {
            path: path.display().to_string(),
            bytes: bytes.len() as u64,
            crc32: format!("{:08x}", crc32fast::hash(&bytes)),
        })
    }
}

/// One `--resume` of the run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Resumption {
    /// When (unix seconds).
    pub unix_s: u64,
    /// The step it continued from.
    pub from_step: u64,
    /// Mismatches accepted with `--accept-mismatch` (empty: none).
    pub accepted: Vec<String>,
}

/// What `manifest.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The command (`cylinder`, `run`, `calibrate`).
    pub command: String,
    /// dembond's version.
    pub dembond_version: String,
    /// When the run started (unix seconds).
    pub started_unix_s: u64,
    /// The run's options in full.
    pub options: serde_json::Value,
    /// CRC-32 of the options' JSON text, hexadecimal.
    pub options_crc32: String,
    /// Input files.
    pub inputs: Vec<InputFile>,
    /// Resumptions, in order.
    #[serde(default)]
    pub resumes: Vec<Resumption>,
}

fn now_unix_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

fn to_value<T: Serialize>(options: &T) -> Result<serde_json::Value> {
    serde_json::to_value(options)
        .map_err(|e| DembondError::Other(format!("{MANIFEST_FILE}: options: {e}")))
}

impl Manifest {
    /// The manifest of a run starting now.
    pub fn new<T: Serialize>(command: &str, options: &T, inputs: Vec<InputFile>) -> Result<Self> {
        let options = to_value(options)?;
        Ok(Manifest {
            command: command.to_string(),
            dembond_version: env!("CARGO_PKG_VERSION").to_string(),
            started_unix_s: now_unix_s(),
            options_crc32: format!("{:08x}", crc32fast::hash(options.to_string().as_bytes())),
            options,
            inputs,
            resumes: Vec::new(),
        })
    }

    /// Writes it into `dir` atomically.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let path = dir.join(MANIFEST_FILE);
        let text = serde_json::to_string_pretty(self)
            .map_err(|e| DembondError::Other(format!("{}: {e}", path.display())))?;
        crate::atomic::write_atomic(&path, text.as_bytes()).map_err(|source| DembondError::Io {
            context: path.display().to_string(),
            source,
        })
    }

    /// Reads the manifest in `dir`; `None` if there is none.
    pub fn read(dir: &Path) -> Result<Option<Self>> {
        let path = dir.join(MANIFEST_FILE);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => {
                return Err(DembondError::Io {
                    context: path.display().to_string(),
                    source,
                });
            }
        };
        serde_json::from_str(&text).map(Some).map_err(|e| {
            DembondError::Invalid(vec![Problem::new(
                MANIFEST_FILE,
                path.display(),
                &format!("does not parse ({e}): it was damaged or not written by dembond"),
            )])
        })
    }
}

/// The fields (dotted paths) where `a` and `b` differ, with both values.
pub fn differences(a: &serde_json::Value, b: &serde_json::Value) -> Vec<(String, String, String)> {
    fn walk(
        path: &str,
        a: &serde_json::Value,
        b: &serde_json::Value,
        out: &mut Vec<(String, String, String)>,
    ) {
        use serde_json::Value::Object;
        match (a, b) {
            (Object(x), Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                for k in keys {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    let null = serde_json::Value::Null;
                    walk(
                        &p,
                        x.get(k).unwrap_or(&null),
                        y.get(k).unwrap_or(&null),
                        out,
                    );
                }
            }
            _ if a != b => out.push((path.to_string(), a.to_string(), b.to_string())),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", a, b, &mut out);
    out
}

/// The check of a `--resume` in `dir`: the checkpoint's options `saved` must be the
/// folder's run (its manifest's), and `given` (the checkpoint's options with the
/// command line's applied) must not change them. Refused, naming every mismatch,
/// unless `accept`; the resumption (and what it accepted) is recorded in the manifest.
pub fn check_resume<T: Serialize>(
    dir: &Path,
    command: &str,
    saved: &T,
    given: &T,
    from_step: u64,
    accept: bool,
) -> Result<()> {
    let saved_v = to_value(saved)?;
    let given_v = to_value(given)?;
    let mut mismatches = Vec::new();
    let mut manifest = match Manifest::read(dir)? {
        Some(m) => {
            if m.command != command {
                mismatches.push(format!(
                    "{MANIFEST_FILE} is of a `{}` run, not `{command}`",
                    m.command
                ));
            }
            for (f, in_manifest, in_ckpt) in differences(&m.options, &saved_v) {
                mismatches.push(format!(
                    "checkpoint.bin is not this folder's run: {f} = {in_ckpt} in the checkpoint, {in_manifest} in {MANIFEST_FILE}"
                ));
            }
            m
        }
        None => {
            mismatches.push(format!(
                "no {MANIFEST_FILE}: the checkpoint cannot be tied to a run of this folder (copied in from another, or written before manifests)"
            ));
            Manifest::new(command, saved, Vec::new())?
        }
    };
    for (f, in_ckpt, on_cli) in differences(&saved_v, &given_v) {
        mismatches.push(format!(
            "option changed with --resume: {f} = {on_cli} given, {in_ckpt} in the checkpoint"
        ));
    }
    if !mismatches.is_empty() && !accept {
        return Err(DembondError::Invalid(
            mismatches
                .into_iter()
                .map(|m| {
                    Problem::new(
                        "--resume",
                        dir.display(),
                        &format!("{m}; resume with the checkpoint's options anyway with --accept-mismatch (recorded in {MANIFEST_FILE})"),
                    )
                })
                .collect(),
        ));
    }
    manifest.resumes.push(Resumption {
        unix_s: now_unix_s(),
        from_step,
        accepted: mismatches,
    });
    manifest.write(dir)
}
