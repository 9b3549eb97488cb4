//! A compression run killed with SIGKILL (twice) and resumed, and one stopped with
//! SIGINT (Ctrl-C) and resumed, leave outputs that parse at every stop and end with the
//! outputs of an uninterrupted run: same CSV, PVD and VTK bytes, same final world,
//! same summary apart from wall times.
//!
//! The running process is this test executable itself, run again with
//! `DEMBOND_KR_CHILD` set so that only [`child_process`] does anything: no other binary
//! has to be built, whatever `cargo test` was asked for.

use dembond::engine::checkpoint::{self, KIND_WORLD};
use dembond::engine::contact::ContactModel;
use dembond::engine::world::World;
use dembond::io::csv::read_records;
use dembond::io::vtk::PvdCollection;
use dembond::lab::cylinder::{self, CylinderTest};
use dembond::lab::cylinder_checkpoint::{self as ckpt, CHECKPOINT_FILE};
use dembond::lab::cylinder_output::HEADER;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A small compression run: a 12 × 5 mm cylinder of 1 mm spheres at 2 m/s with weak
/// bonds, so bonds break and the stop rule ends it (~1200 steps, 170 records, 4 of
/// the 8 VTK frames planned to the maximum strain), a checkpoint every 150 steps.
fn test() -> CylinderTest {
    let mut t = CylinderTest::preset("quick").expect("preset");
    t.specimen_radius_m = 5e-3;
    t.specimen_height_m = 12e-3;
    t.loading_rate_m_s = 2.0;
    t.record_strain = 2e-5;
    t.max_strain = 0.006;
    t.vtk_frames = 8;
    t.bond.tensile_strength_pa = 30e6;
    t.bond.shear_strength_pa = 15e6;
    t.checkpoint_every_steps = 150;
    t.checkpoint_every_minutes = 0.0;
    // About the step this run was sized for (0.5 of the Gershgorin bound), so the
    // kills land before the stop rule ends it.
    t.time_step_safety = 0.3;
    t
}

/// The child: runs or resumes the test in a folder when asked, else does nothing.
#[test]
fn child_process() {
    let Ok(what) = std::env::var("DEMBOND_KR_CHILD") else {
        return;
    };
    let dir = PathBuf::from(std::env::var("DEMBOND_KR_DIR").unwrap());
    let stop = dembond::cli::interrupt::install();
    let out = match what.as_str() {
        "run" => {
            let t = test();
            let s = cylinder::make_specimen(&t).unwrap();
            ckpt::run_in_dir(&t, &s, &dir, None, &stop).unwrap()
        }
        "resume" => ckpt::resume(&dir, None, &stop).unwrap(),
        other => panic!("unknown child command {other}"),
    };
    println!("CHILD-STOP {}", out.summary.stop_reason);
}

fn spawn(what: &str, dir: &Path) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            &this_test!("child_process"),
            "--nocapture",
            "--test-threads=1",
        ])
        .env("DEMBOND_KR_CHILD", what)
        .env("DEMBOND_KR_DIR", dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn finish(child: Child) -> String {
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "child failed: {}\n{text}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// The step of the checkpoint in `dir`, if there is one.
fn checkpoint_step(dir: &Path) -> Option<u64> {
    World::load_checkpoint(dir.join(CHECKPOINT_FILE))
        .ok()
        .map(|w| w.state().step)
}

/// Waits until the child has written a checkpoint later than `after`, then signals
/// it (the run goes on after each checkpoint, so the signal lands mid-run).
fn signal_after_checkpoint(child: &mut Child, dir: &Path, after: u64, signal: &str) -> u64 {
    let t0 = Instant::now();
    loop {
        if let Some(s) = checkpoint_step(dir)
            && s > after
        {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the run ended before it could be signalled"
            );
            let ok = Command::new("kill")
                .args([signal, &child.id().to_string()])
                .status()
                .unwrap()
                .success();
            assert!(ok, "kill {signal} failed");
            return s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no checkpoint after step {after}"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

/// What a stopped run leaves must parse: the CSV ends at a complete record and holds
/// at least the checkpoint's records, the PVD collections are complete and every frame
/// they list is a complete VTK file, the checkpoint loads.
fn check_outputs_parse(dir: &Path) {
    let csv = std::fs::read(dir.join("stress_strain.csv")).unwrap();
    assert_eq!(
        csv.last(),
        Some(&b'\n'),
        "CSV does not end at a complete record"
    );
    let (header, rows) = read_records(dir.join("stress_strain.csv")).unwrap();
    assert_eq!(header, HEADER);
    let (_, saved) = ckpt::load(dir).unwrap();
    assert!(rows.len() >= saved.progress.records.len());
    for name in ["particles.pvd", "bonds.pvd"] {
        let c = PvdCollection::load(dir.join(name)).unwrap();
        for e in c.entries() {
            let text = std::fs::read_to_string(dir.join(&e.file)).unwrap();
            assert!(text.trim_end().ends_with("</VTKFile>"), "{} torn", e.file);
        }
    }
}

/// Everything the two folders must share, and the summaries apart from wall times.
fn assert_same_outputs(a: &Path, b: &Path) {
    for name in ["stress_strain.csv", "particles.pvd", "bonds.pvd"] {
        assert!(
            std::fs::read(a.join(name)).unwrap() == std::fs::read(b.join(name)).unwrap(),
            "{name} differs"
        );
    }
    let frames = PvdCollection::load(a.join("particles.pvd")).unwrap();
    assert!(frames.entries().len() >= 3, "too few frames to compare");
    let bonds = PvdCollection::load(a.join("bonds.pvd")).unwrap();
    for e in frames.entries().iter().chain(bonds.entries()) {
        assert!(
            std::fs::read(a.join(&e.file)).unwrap() == std::fs::read(b.join(&e.file)).unwrap(),
            "{} differs",
            e.file
        );
    }
    let summary = |d: &Path| -> serde_json::Value {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join("summary.json")).unwrap()).unwrap();
        for k in [
            "wall_s",
            "particle_steps_per_s",
            "packing_wall_s",
            "stage_wall_s",
            "pair_list_updates",
        ] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(summary(a), summary(b));
    // The final world, every saved field of it.
    let image = |d: &Path| {
        let w = World::load_checkpoint(d.join(CHECKPOINT_FILE)).unwrap();
        checkpoint::encode(&w, KIND_WORLD, &()).unwrap()
    };
    assert!(image(a) == image(b), "final worlds differ");
    let (_, sa) = ckpt::load(a).unwrap();
    assert!(sa.progress.stopped.is_some());
    assert!(sa.progress.test.bond.tensile_strength_pa == 30e6);
}

#[test]
fn sigkill_twice_then_resume_matches_an_uninterrupted_run() {
    let root = tempfile::tempdir().unwrap();
    let straight = root.path().join("straight");
    let killed = root.path().join("killed");

    let text = finish(spawn("run", &straight));
    assert!(text.contains("CHILD-STOP stress fell below"), "{text}");
    let (_, s) = ckpt::load(&straight).unwrap();
    let broken = s.progress.records.last().unwrap();
    assert!(
        broken.broken_tension + broken.broken_shear > 0,
        "no bond broke"
    );

    let mut child = spawn("run", &killed);
    let first = signal_after_checkpoint(&mut child, &killed, 0, "-KILL");
    let status = child.wait().unwrap();
    assert!(!status.success(), "SIGKILL: {status}");
    check_outputs_parse(&killed);

    // Resume, and kill the resumed run too, after a later checkpoint.
    let mut child = spawn("resume", &killed);
    let second = signal_after_checkpoint(&mut child, &killed, first, "-KILL");
    assert!(second > first);
    assert!(!child.wait().unwrap().success());
    check_outputs_parse(&killed);

    let text = finish(spawn("resume", &killed));
    assert!(text.contains("CHILD-STOP stress fell below"), "{text}");
    assert_same_outputs(&straight, &killed);

    // A finished run is not resumed past its end.
    let e = ckpt::resume(&killed, None, &Default::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("already stopped"), "{e}");
}

#[test]
fn ctrl_c_writes_a_checkpoint_and_closes_outputs_then_resume_matches() {
    // Loading a checkpoint computes the law's dashpot factor (a bisection over Hertz
    // impacts, ~0.2 s the first time in a process): done here first, so that this
    // process's first look at the child's checkpoint does not delay the signal past
    // the end of the (one-second) run.
    if let ContactModel::HertzMindlin(h) = test().contact {
        dembond::engine::contact::hertz_mindlin::damping_factor(h.restitution);
    }
    let root = tempfile::tempdir().unwrap();
    let straight = root.path().join("straight");
    let stopped = root.path().join("sigint");
    let mut child = spawn("run", &stopped);
    let t = spawn("run", &straight);
    let at = signal_after_checkpoint(&mut child, &stopped, 0, "-INT");
    let text = finish(child);
    assert!(text.contains("CHILD-STOP interrupted"), "{text}");
    finish(t);
    check_outputs_parse(&stopped);
    // The interrupt wrote a checkpoint at the interrupted step, with every record the
    // CSV holds, and the summary of the partial run.
    let (w, saved) = ckpt::load(&stopped).unwrap();
    assert!(w.state().step > at);
    assert!(saved.progress.stopped.is_none());
    let (_, rows) = read_records(stopped.join("stress_strain.csv")).unwrap();
    assert_eq!(rows.len(), saved.progress.records.len());
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(stopped.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["stop_reason"], "interrupted");

    let text = finish(spawn("resume", &stopped));
    assert!(text.contains("CHILD-STOP stress fell below"), "{text}");
    assert_same_outputs(&straight, &stopped);
}

#[test]
fn resume_refuses_a_damaged_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let e = ckpt::resume(dir.path(), None, &Default::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains(CHECKPOINT_FILE) && e.contains("cannot be read"),
        "{e}"
    );
    std::fs::write(dir.path().join(CHECKPOINT_FILE), b"DEMBCKPT\x01\0\0\0").unwrap();
    let e = ckpt::resume(dir.path(), None, &Default::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("truncated"), "{e}");
}
