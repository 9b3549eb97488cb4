//! The run-folder discipline of the command line (issue #16): a new run never replaces
//! a previous run's results without `--overwrite`, and a folder has one writer at a
//! time (a lock naming its holder's pid; a lock whose holder is gone is taken over).

use std::path::Path;
use std::process::{Command, Output};

fn dembond(args: &[&str], out: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn scene(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

#[test]
fn a_new_cylinder_run_does_not_delete_a_previous_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let ckpt = dir.path().join("checkpoint.bin");
    std::fs::write(&ckpt, b"the two-hour run's checkpoint").unwrap();
    let out = dembond(&["cylinder", "--preset", "quick"], dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--out")
            && stderr.contains("checkpoint.bin")
            && stderr.contains("--resume"),
        "{stderr}"
    );
    assert_eq!(
        std::fs::read(&ckpt).unwrap(),
        b"the two-hour run's checkpoint"
    );
    assert!(
        !dir.path().join("stress_strain.csv").exists(),
        "nothing ran"
    );
}

#[test]
fn a_scene_run_over_a_previous_one_needs_overwrite() {
    let dir = tempfile::tempdir().unwrap();
    let two = scene("two_particle.ron");
    let first = dembond(&["run", &two, "--set", "stop.steps=200"], dir.path());
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let summary = std::fs::read(dir.path().join("summary.json")).unwrap();
    let again = dembond(&["run", &two, "--set", "stop.steps=100"], dir.path());
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert_eq!(again.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--overwrite"), "{stderr}");
    assert_eq!(
        std::fs::read(dir.path().join("summary.json")).unwrap(),
        summary
    );
    let forced = dembond(
        &["run", &two, "--set", "stop.steps=100", "--overwrite"],
        dir.path(),
    );
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    assert_ne!(
        std::fs::read(dir.path().join("summary.json")).unwrap(),
        summary
    );
    assert!(
        !dir.path().join(".dembond.lock").exists(),
        "the lock is released"
    );
}

#[test]
fn a_folder_in_use_is_refused_with_its_holder_and_a_stale_lock_is_taken_over() {
    let dir = tempfile::tempdir().unwrap();
    let two = scene("two_particle.ron");
    // This test process holds the folder: a second process is refused.
    let me = std::process::id();
    std::fs::write(
        dir.path().join(".dembond.lock"),
        format!("pid {me}\nstarted_unix_s 1700000000\n"),
    )
    .unwrap();
    let out = dembond(&["run", &two, "--set", "stop.steps=50"], dir.path());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("process {me}")) && stderr.contains("1700000000"),
        "{stderr}"
    );
    assert!(!dir.path().join("summary.json").exists(), "nothing ran");
    // A lock left by a process that is gone (pid beyond the kernel's maximum).
    std::fs::write(dir.path().join(".dembond.lock"), "pid 4294967295\n").unwrap();
    let out = dembond(&["run", &two, "--set", "stop.steps=50"], dir.path());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.path().join("summary.json").exists());
}

fn calibrate(args: &[&str], out: &Path) -> (Option<i32>, String) {
    let mut all = vec!["calibrate", "--preset", "quick"];
    all.extend_from_slice(args);
    let o = dembond(&all, out);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// `calibrate` checks every input before its first trial (a trial is 20 s or more):
/// these come back at once, naming the field and the value, and touch no folder.
#[test]
fn calibrate_refuses_bad_inputs_before_any_trial() {
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("cal");
    for (args, field, value) in [
        (
            &["--strength-mpa=-5"][..],
            "targets.strength_pa",
            "-5000000",
        ),
        (&["--poisson", "0.7"][..], "targets.poisson_ratio", "0.7"),
        (
            &["--strength-mpa", "40", "--max-trials", "0"][..],
            "max_trials_per_pass",
            "0",
        ),
        (&[][..], "targets", "none"),
        (
            &["--tensile-mpa=-4"][..],
            "targets.tensile_strength_pa",
            "-4000000",
        ),
        (
            &["--tensile-mpa", "4", "--disc-thickness-mm", "0"][..],
            "tensile_test.specimen_height_m",
            "0",
        ),
    ] {
        let t0 = std::time::Instant::now();
        let (code, stderr) = calibrate(args, &out);
        assert_eq!(code, Some(1), "{args:?}: {stderr}");
        assert!(
            stderr.contains(field) && stderr.contains(value),
            "{args:?}: {stderr}"
        );
        assert!(t0.elapsed().as_secs() < 10, "{args:?} started a trial");
        assert!(!out.exists(), "{args:?} created the folder");
    }
}

/// A trial log belongs to the targets it was started for.
#[test]
fn a_calibration_log_is_not_continued_towards_other_targets() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("targets.json"),
        r#"{"strength_pa": 47560000.0, "young_modulus_pa": null, "poisson_ratio": null, "strain_at_peak": null}"#,
    )
    .unwrap();
    std::fs::write(dir.path().join("trials.jsonl"), "").unwrap();
    let (code, stderr) = calibrate(&["--strength-mpa", "40"], dir.path());
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains("belongs to the targets") && stderr.contains("47560000"),
        "{stderr}"
    );
    // A log without its targets is refused too: they are unknown.
    std::fs::remove_file(dir.path().join("targets.json")).unwrap();
    let (code, stderr) = calibrate(&["--strength-mpa", "40"], dir.path());
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("targets are unknown"), "{stderr}");
}
