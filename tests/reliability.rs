//! Issue #16, the parts beyond signals and run folders: a full disk leaves every
//! output complete or absent, physics sanity checks on by default (start-up overlaps,
//! tunnelling, energy blow-up, a step above the critical one), limits estimated before
//! anything is allocated, the resume manifest, and the smaller input checks.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn dembond(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(args)
        .output()
        .unwrap()
}

fn asset(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// A 64 KiB tmpfs mounted for the test, unmounted on drop; `None` (and a message)
/// where mounting is not allowed (not root, no CAP_SYS_ADMIN).
struct SmallDisk(PathBuf, #[allow(dead_code)] tempfile::TempDir);

impl SmallDisk {
    fn mount() -> Option<SmallDisk> {
        let dir = tempfile::tempdir().unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
            .arg(dir.path())
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("skipped: cannot mount a small tmpfs here (needs root)");
            return None;
        }
        Some(SmallDisk(dir.path().to_path_buf(), dir))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// `dembond run` on a disk that fills up fails (status 1, naming the file) and leaves
/// energies.csv ending at a complete record, never in a cut number.
#[test]
fn a_full_disk_fails_the_run_and_leaves_complete_records() {
    let Some(disk) = SmallDisk::mount() else {
        return;
    };
    let out = disk.0.join("run");
    let o = dembond(&[
        "run",
        &asset("wall_impact.ron"),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "outputs.every_steps=1",
        "--set",
        "outputs.energies=true",
        "--set",
        "stop.time_s=1e-2",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("energies.csv") || stderr.contains("particles.csv"),
        "{stderr}"
    );
    for name in ["energies.csv", "particles.csv"] {
        let Ok(bytes) = std::fs::read(out.join(name)) else {
            continue;
        };
        assert!(bytes.ends_with(b"\n"), "{name} ends in a cut record");
        let text = String::from_utf8(bytes).unwrap();
        let columns = text.lines().next().unwrap().split(',').count();
        for line in text.lines() {
            assert_eq!(line.split(',').count(), columns, "{name}: {line}");
        }
    }
}
