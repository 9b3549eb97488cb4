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
        stderr.contains("No space left") && stderr.contains("complete records"),
        "{stderr}"
    );
    for name in ["energies.csv", "particles.csv", "plates.csv"] {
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

fn write_scene(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

/// A glass sphere above a steel wall, at `z_m`, moving down at `v_m_s`.
fn sphere_on_wall(z_m: f64, v_m_s: f64, time_s: f64) -> String {
    format!(
        r#"Scene(
    name: "sphere_on_wall",
    materials: [
        (name: "glass", density_kg_m3: 2500, young_modulus_pa: 6.3e10, poisson_ratio: 0.2),
        (name: "steel", density_kg_m3: 7830, young_modulus_pa: 200e9, poisson_ratio: 0.3),
    ],
    particles: [Explicit([(position_m: (0, 0, {z_m:e}), radius_m: 1e-3, material: "glass",
                           velocity_m_s: (0, 0, {v:e}))])],
    plates: [(name: "wall", center_m: (0, 0, -1e-3), half_extents_m: (5e-3, 5e-3, 1e-3),
              material: "steel")],
    effects: (friction: false, bonds: false, rotation: false),
    time_step: Auto(safety: 0.5),
    stop: (time_s: {time_s:e}),
)"#,
        v = -v_m_s
    )
}

/// A sphere starting half inside a plate is refused at `--check` (it passed on
/// 8004f45 and the run threw it out at 555 m/s), naming the pair and the overlap;
/// `--allow start-overlap` lets it through.
#[test]
fn a_sphere_half_inside_a_plate_is_refused_at_check() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "s.ron", &sphere_on_wall(0.5e-3, 0.0, 1e-5));
    let o = dembond(&["run", &scene, "--check"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/plates[0] (`wall`)") && stderr.contains("overlap 5e-4 m"),
        "{stderr}"
    );
    let o = dembond(&["run", &scene, "--check", "--allow", "start-overlap"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // Just touching is fine.
    let scene = write_scene(dir.path(), "t.ron", &sphere_on_wall(1e-3, 0.0, 1e-5));
    let o = dembond(&["run", &scene, "--check"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A 10⁴ m/s impact moves the sphere farther per step than half the skin and 5 % of
/// its radius: the run fails naming the check and its switch, instead of tunnelling
/// through the plate and exiting 0 (on 8004f45 it ended at z = −1.1 m).
#[test]
fn a_particle_faster_than_the_skin_per_step_is_an_error_not_a_tunnel() {
    let dir = tempfile::tempdir().unwrap();
    let scene = write_scene(dir.path(), "s.ron", &sphere_on_wall(3e-3, 1e4, 1e-6));
    let o = dembond(&["run", &scene]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("physics check fast_particles")
            && stderr.contains("--allow fast-particles"),
        "{stderr}"
    );
    // Allowed, it runs (and what it gives is the user's to judge).
    let o = dembond(&["run", &scene, "--allow", "fast-particles,energy-growth"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // At 5 m/s (0.3 % of the radius per step) the same scene runs clean.
    let scene = write_scene(dir.path(), "t.ron", &sphere_on_wall(1.2e-3, 5.0, 1e-4));
    let o = dembond(&["run", &scene]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The bonded beam at `Unchecked` 3 × its critical step: on 8004f45 it broke 213
/// bonds in 26 steps without a word; now the blow-up is named within a few steps.
#[test]
fn an_unstable_bonded_run_is_named_a_blow_up() {
    use dembond::scene::{build_world, load_scene, run_world};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/bonded_beam.ron");
    let base = path.parent().unwrap();
    let mut scene = load_scene(&path).unwrap();
    let critical = build_world(&scene, base).unwrap().critical().critical_s;
    scene.time_step = dembond::scene::schema::TimeStepDef::Unchecked {
        dt_s: 3.0 * critical,
    };
    scene.stop.steps = Some(2000);
    let w = build_world(&scene, base).unwrap();
    match run_world(&scene, w, None) {
        Err(dembond::DembondError::PhysicsCheck { check, step, .. }) => {
            assert!(
                ["energy_growth", "fast_particles"].contains(&check),
                "{check}"
            );
            assert!(step <= 26, "{check} only at step {step}");
        }
        Err(other) => panic!("another error: {other}"),
        Ok(r) => panic!(
            "ran on: {} steps, {} bonds broken",
            r.report.steps,
            r.report.bonds_broken_tension + r.report.bonds_broken_shear
        ),
    }
}

/// Two large spheres touching (they set the critical step at build) and a small,
/// softer one falling at 0.5 m/s into the notch between them. The critical step at
/// build covers one contact it may form with a sphere like itself; it lands on two
/// stiffer spheres at once (E* and R* both about twice as large), which that does not
/// cover. No bonds, no plates; the time step and checks left to the test.
fn landing() -> dembond::engine::world::WorldBuilder {
    use dembond::engine::world::{ParticleSpec, WorldBuilder};
    use dembond::engine::{effects::Effects, model::Material, state::Vec3};
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    b.particle(ParticleSpec::new(Vec3::new(0.0, 0.0, 0.0), 1e-3, m));
    b.particle(ParticleSpec::new(Vec3::new(2e-3, 0.0, 0.0), 1e-3, m));
    let soft = b.material(Material {
        young_modulus_pa: Material::THESIS_CONCRETE.young_modulus_pa / 10.0,
        ..Material::THESIS_CONCRETE
    });
    let mut p = ParticleSpec::new(Vec3::new(1e-3, 0.0, 1.0e-3), 1e-4, soft);
    p.velocity = Vec3::new(0.0, 0.0, -0.5);
    b.particle(p);
    b.effects = Effects {
        bonds: false,
        plates: false,
        ..Effects::default()
    };
    b
}

/// Contacts formed during a run can lower the critical step below the step in use
/// (a small sphere hitting a large one, here 1000 × lighter): an error by default,
/// a warning in the summary when allowed.
#[test]
fn a_step_above_the_critical_one_of_later_contacts_is_an_error_unless_allowed() {
    use dembond::engine::sanity::{Allow, Sanity};
    use dembond::engine::world::TimeStep;
    let build = |allow: Vec<Allow>| {
        let mut b = landing();
        b.time_step = TimeStep::Auto { safety: 0.9 };
        b.sanity = Sanity {
            allow,
            ..Sanity::default()
        };
        b.build().unwrap()
    };
    let mut w = build(Vec::new());
    let dt0 = w.dt();
    let err = (0..200_000).find_map(|_| w.step().err()).expect("an error");
    match err {
        dembond::DembondError::PhysicsCheck { check, message, .. } => {
            assert_eq!(check, "above_critical", "{message}");
            assert!(message.contains(&format!("{dt0:e}")), "{message}");
        }
        other => panic!("{other}"),
    }
    let mut w = build(vec![Allow::AboveCritical]);
    for _ in 0..20_000 {
        if w.step().is_err() {
            break;
        }
    }
    assert!(
        w.warnings()
            .iter()
            .any(|m| m.contains("above the critical step")),
        "{:?}",
        w.warnings()
    );
}

/// The same landing at a fixed step under the Gershgorin bound of the contacts that
/// form (a lower bound of the critical step): the rebuilds prove the step stable from
/// the bound and leave the operator's re-estimate out, so the reported critical step
/// stays the build's, with no warning; at 0.9 of the operator's step (the test
/// above) the re-estimates run and catch it.
#[test]
fn a_step_under_the_gershgorin_bound_skips_the_re_estimate_at_rebuilds() {
    use dembond::engine::world::TimeStep;
    let mut b = landing();
    b.time_step = TimeStep::Auto { safety: 0.9 };
    let probe = b.clone().build().unwrap();
    // A tenth of the build's Gershgorin bound: under the bound of the landed state
    // (the landing lowers the critical step by less than that, the test above).
    let dt = 0.1 * probe.critical().gershgorin_s;
    b.time_step = TimeStep::Fixed(dt);
    let mut w = b.build().unwrap();
    let at_build = w.critical().clone();
    let rebuilds_before = w.pair_list_updates().full;
    // Until the small sphere touches both (it falls 0.54 mm at 0.5 m/s, 1.1 ms).
    let most = (3e-3 / dt) as u64;
    let landed = (0..most).find(|_| {
        w.step().unwrap();
        let c = w.contacts();
        let on_small = c.pairs.iter().enumerate();
        on_small
            .filter(|(k, p)| c.touching.touches(*k) && p.contains(&2))
            .count()
            == 2
    });
    assert!(
        landed.is_some(),
        "the small sphere did not land on both in {most} steps of {dt:e} s: {:?}",
        w.state().position
    );
    assert!(w.pair_list_updates().full > rebuilds_before, "no rebuild");
    assert_eq!(w.critical(), &at_build);
    assert!(w.warnings().is_empty(), "{:?}", w.warnings());
}

/// Requests whose size is wrong by orders of magnitude are refused before anything is
/// allocated or run, naming the estimate, the limit and the option that raises it (on
/// 8004f45: an allocation abort with status 134, or a hang).
#[test]
fn oversized_requests_are_refused_before_allocation() {
    let dir = tempfile::tempdir().unwrap();
    let out = |name: &str| dir.path().join(name).to_string_lossy().into_owned();
    for (args, expect) in [
        (
            vec!["cylinder", "--radius-mm", "0.01", "--out", &out("a")],
            "--max-particles",
        ),
        (
            vec!["cylinder", "--height-mm=1e308", "--out", &out("b")],
            "--max-particles",
        ),
        (
            vec!["--threads", "100000000", "cylinder", "--out", &out("c")],
            "--threads",
        ),
        (
            vec![
                "cylinder",
                "--preset",
                "quick",
                "--vtk-frames",
                "100000000000",
                "--out",
                &out("d"),
            ],
            "--max-frames",
        ),
        (
            vec![
                "cylinder",
                "--preset",
                "quick",
                "--density-scale",
                "1e-11",
                "--out",
                &out("e"),
            ],
            "--max-steps",
        ),
        (
            vec!["pack", "--radius-mm", "0.01", "--out", &out("f.csv")],
            "--max-particles",
        ),
    ] {
        let t0 = std::time::Instant::now();
        let o = dembond(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(stderr.contains(expect), "{args:?}: {stderr}");
        assert!(
            t0.elapsed().as_secs() < 30,
            "{args:?} took {:?}",
            t0.elapsed()
        );
    }
    // A block of 2³² cells, and a material so stiff the step is 1e-156 s.
    let scene = write_scene(
        dir.path(),
        "block.ron",
        r#"Scene(name: "b", materials: [(name: "m", density_kg_m3: 2500, young_modulus_pa: 1e9, poisson_ratio: 0.2)],
           particles: [FccBlock(cells: (65536, 65536, 1), radius_m: 1e-3, material: "m")],
           stop: (steps: 10))"#,
    );
    let o = dembond(&["run", &scene, "--check"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("particles[0].FccBlock.cells") && stderr.contains("--max-particles"),
        "{stderr}"
    );
    let scene = write_scene(
        dir.path(),
        "stiff.ron",
        &sphere_on_wall(1.5e-3, 1.0, 1e-3).replace("6.3e10", "1e308"),
    );
    let o = dembond(&["run", &scene, "--out", &out("g")]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--max-steps"), "{stderr}");
    assert!(!dir.path().join("g/particles.csv").exists());
}

/// A quick cylinder in `dir` stopped by SIGTERM after a few records: a checkpoint to
/// resume from.
fn interrupted_quick_cylinder(dir: &Path, extra: &[&str]) {
    let child = Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(["cylinder", "--preset", "quick", "--quiet", "--out"])
        .arg(dir)
        .args(extra)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let csv = dir.join("stress_strain.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |s| s.lines().count()) < 3 {
        assert!(t0.elapsed().as_secs() < 120, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert!(dir.join("checkpoint.bin").exists() && dir.join("manifest.json").exists());
}

/// `--resume` checks the checkpoint against the folder's manifest and the options
/// given with it: a checkpoint copied in from another run, one without a manifest, and
/// a changed option are each refused naming the field (on 8004f45 all three resumed
/// without a word); `--accept-mismatch` goes on with the checkpoint's options and
/// records what it accepted.
#[test]
fn resume_refuses_foreign_checkpoints_and_changed_options() {
    let root = tempfile::tempdir().unwrap();
    let a = root.path().join("a");
    interrupted_quick_cylinder(&a, &[]);
    let resume = |dir: &Path, extra: &[&str]| {
        let mut args = vec![
            "cylinder",
            "--resume",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        dembond(&args)
    };
    // A changed option.
    let o = resume(&a, &["--radius-mm", "1.0"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("option changed with --resume: particle_radius_m = 0.001 given, 0.00125 in the checkpoint"),
        "{stderr}"
    );
    // A checkpoint alone, copied into a folder without a manifest.
    let b = root.path().join("b");
    std::fs::create_dir_all(&b).unwrap();
    for e in std::fs::read_dir(&a).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() && e.file_name() != "manifest.json" {
            std::fs::copy(e.path(), b.join(e.file_name())).unwrap();
        }
    }
    let o = resume(&b, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("no manifest.json"), "{stderr}");
    // Copied over another run's folder (another radius).
    let c = root.path().join("c");
    interrupted_quick_cylinder(&c, &["--radius-mm", "1.1"]);
    std::fs::copy(a.join("checkpoint.bin"), c.join("checkpoint.bin")).unwrap();
    let o = resume(&c, &[]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("checkpoint.bin is not this folder's run: particle_radius_m = 0.00125 in the checkpoint, 0.0011 in manifest.json"),
        "{stderr}"
    );
    // Accepted explicitly: it runs, and the manifest says what was accepted.
    let o = resume(&b, &["--accept-mismatch"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(b.join("manifest.json")).unwrap()).unwrap();
    let accepted = m["resumes"][0]["accepted"][0].as_str().unwrap();
    assert!(accepted.contains("no manifest.json"), "{accepted}");
    // The folder's own run resumes cleanly and records it.
    let o = resume(&a, &[]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["command"], "cylinder");
    assert_eq!(m["options"]["particle_radius_m"], 0.00125);
    assert!(m["resumes"][0]["accepted"].as_array().unwrap().is_empty());
}

/// The smaller items of the issue's list 10, each refused or fixed.
#[test]
fn small_input_items_of_list_10() {
    let dir = tempfile::tempdir().unwrap();
    // `--radius-range-mm MIN,MAX` as docs/packing.md writes it.
    let o = dembond(&[
        "pack",
        "--shape",
        "box",
        "--box-mm",
        "3,3,3",
        "--radius-range-mm",
        "0.2,0.4",
        "--method",
        "rearrange",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // An output that cannot be written is found before packing (161k particles).
    let t0 = std::time::Instant::now();
    let o = dembond(&[
        "pack",
        "--radius-mm",
        "0.5",
        "--out",
        "/nonexistent-dir/p.csv",
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("/nonexistent-dir"), "{stderr}");
    assert!(t0.elapsed().as_secs_f64() < 5.0, "{:?}", t0.elapsed());
    // An existing packing is not replaced without --overwrite.
    let csv = dir.path().join("p.csv");
    std::fs::write(&csv, "the previous packing").unwrap();
    let args = [
        "pack",
        "--shape",
        "box",
        "--box-mm",
        "3,3,3",
        "--radius-mm",
        "0.5",
        "--out",
        csv.to_str().unwrap(),
    ];
    let o = dembond(&args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("--overwrite"), "{stderr}");
    assert_eq!(
        std::fs::read_to_string(&csv).unwrap(),
        "the previous packing"
    );
    let mut with = args.to_vec();
    with.push("--overwrite");
    assert_eq!(dembond(&with).status.code(), Some(0));
    assert!(std::fs::read_to_string(&csv).unwrap().starts_with("x_m"));
    // The same seed twice.
    let out = dir.path().join("seeds");
    let o = dembond(&[
        "cylinder",
        "--preset",
        "quick",
        "--seeds",
        "1,1",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("--seeds") && stderr.contains("1 is given twice"),
        "{stderr}"
    );
    assert!(!out.exists());
    // Rolling resistance without rotation.
    let scene = write_scene(
        dir.path(),
        "r.ron",
        &sphere_on_wall(1.5e-3, 1.0, 1e-4).replace(
            "rotation: false",
            "rotation: false, rolling_resistance: true",
        ),
    );
    let o = dembond(&["run", &scene, "--check"]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("effects.rolling_resistance") && stderr.contains("rotation: true"),
        "{stderr}"
    );
    // A run in which no bond broke prints no "NaN %".
    let out = dir.path().join("c");
    let o = dembond(&[
        "cylinder",
        "--preset",
        "quick",
        "--quiet",
        "--max-strain",
        "0.0001",
        "--out",
        out.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        stdout.contains("broken bonds: 0 tension, 0 shear;"),
        "{stdout}"
    );
    assert!(!stdout.contains("NaN"), "{stdout}");
}
