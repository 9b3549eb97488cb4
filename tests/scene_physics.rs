//! What a DEM user expects of a scene (issue #17): a plate's `restitution` is the one
//! asked for, with the same exact dashpot as particle pairs; a `rigid` plate uses the
//! rigid limit of Hertz's contact; groups carry loads and fixtures.
//!
//! - A sphere dropped normally on a plate bounces back with the requested
//!   restitution e within 0.5 %, for e = 0.1 … 1.0, with Hertz–Mindlin (the plate
//!   dashpot is `hertz_mindlin::damping_factor(e)`) and with the linear law
//!   (`linear::damping_factor(e)`, exact for the clamped linear spring–dashpot).
//! - On a rigid plate the peak force of an elastic impact is Hertz's closed form with
//!   E* = E/(1 − ν²) of the sphere alone, within 0.5 %; on a steel plate it is not.
//! - A clamped bonded chain with a constant tip load, set up by a scene file alone
//!   (groups, a fixture, a load: `assets/cantilever.ron`), deflects as the discrete
//!   beam's closed form, within 0.01 %.

use dembond::engine::contact::hertz_mindlin::elastic_impact;
use dembond::engine::contact::{ContactModel, HertzMindlin, LinearSpringDashpot, PlateContact};
use dembond::engine::effects::Effects;
use dembond::engine::model::{Material, effective_young_modulus};
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, WorldBuilder};
use dembond::scene::{build_world, parse_scene};
use std::path::Path;

const R: f64 = 1e-3;
const V: f64 = 0.5;

/// What one drop on a plate measured: rebound / approach speed, peak plate force.
struct Drop {
    restitution: f64,
    peak_force_n: f64,
}

/// A concrete sphere of radius R at speed V onto a steel plate whose top face is
/// z = 0, with `contact` between them; steps of `dt`.
fn drop_on_plate(law: ContactModel, contact: PlateContact, dt: f64) -> Drop {
    let mut b = WorldBuilder::new();
    let concrete = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let mut s = ParticleSpec::new(Vec3::new(0.0, 0.0, R * 1.001), R, concrete);
    s.velocity = Vec3::new(0.0, 0.0, -V);
    b.particle(s);
    let mut p = Plate::new(
        "floor",
        Vec3::new(0.0, 0.0, -R),
        Vec3::new(5.0 * R, 5.0 * R, R),
        PlateMotion::Fixed,
        steel,
    );
    p.contact = contact;
    b.plate(p);
    b.law = law;
    b.effects = Effects {
        bonds: false,
        friction: false,
        rotation: false,
        ..Effects::default()
    };
    b.time_step = TimeStep::Fixed(dt);
    let mut w = b.build().unwrap();
    let mut peak: f64 = 0.0;
    let mut touched = false;
    for _ in 0..2_000_000 {
        w.step().unwrap();
        let f = w.plates()[0].reaction.z.abs();
        peak = peak.max(f);
        if f > 0.0 {
            touched = true;
        } else if touched {
            break;
        }
    }
    assert!(touched, "the sphere reached the plate");
    Drop {
        restitution: w.state().velocity[0].z / V,
        peak_force_n: peak,
    }
}

fn hertz() -> ContactModel {
    ContactModel::HertzMindlin(HertzMindlin {
        restitution: 0.5, // between particles: not what this test asks of the plate
        friction: 0.0,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    })
}

fn with_restitution(e: f64) -> PlateContact {
    PlateContact {
        friction: 0.0,
        damping_ratio: 0.2, // ignored: the restitution is given
        restitution: Some(e),
        ..PlateContact::default()
    }
}

const RESTITUTIONS: [f64; 10] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];

#[test]
fn hertz_plate_restitution_is_the_one_asked() {
    let e_star = effective_young_modulus(&Material::THESIS_CONCRETE, &Material::STEEL);
    let mass =
        Material::THESIS_CONCRETE.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let (_, _, tc) = elastic_impact(R, mass, e_star, V);
    for e in RESTITUTIONS {
        let d = drop_on_plate(hertz(), with_restitution(e), tc / 2000.0);
        let rel = (d.restitution - e) / e;
        eprintln!("Hertz plate: e asked {e}, measured {:.5}", d.restitution);
        assert!(
            rel.abs() < 5e-3,
            "Hertz plate: asked e = {e}, measured {:.5} ({rel:+.2e})",
            d.restitution
        );
    }
}

#[test]
fn linear_plate_restitution_is_the_one_asked() {
    let law = LinearSpringDashpot {
        friction: 0.0,
        rolling_friction: 0.0,
        ..LinearSpringDashpot::default()
    };
    // k_n = NormK · K R for a plate; the contact lasts about π √(m/k).
    let m = Material::THESIS_CONCRETE;
    let kn = law.norm_k * m.bulk_modulus_pa() * R;
    let mass = m.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let tc = std::f64::consts::PI * (mass / kn).sqrt();
    for e in RESTITUTIONS {
        let d = drop_on_plate(ContactModel::Linear(law), with_restitution(e), tc / 2000.0);
        let rel = (d.restitution - e) / e;
        eprintln!("linear plate: e asked {e}, measured {:.5}", d.restitution);
        assert!(
            rel.abs() < 5e-3,
            "linear plate: asked e = {e}, measured {:.5} ({rel:+.2e})",
            d.restitution
        );
    }
}

#[test]
fn a_rigid_plate_peaks_at_the_rigid_hertz_force() {
    let m = Material::THESIS_CONCRETE;
    let mass = m.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let e_rigid = m.young_modulus_pa / (1.0 - m.poisson_ratio * m.poisson_ratio);
    let (_, f_rigid, tc) = elastic_impact(R, mass, e_rigid, V);
    let elastic = PlateContact {
        restitution: Some(1.0),
        ..with_restitution(1.0)
    };
    let rigid = drop_on_plate(
        hertz(),
        PlateContact {
            rigid: true,
            ..elastic
        },
        tc / 2000.0,
    );
    let rel = (rigid.peak_force_n - f_rigid) / f_rigid;
    eprintln!(
        "rigid plate: peak {:.6e} N, closed form {f_rigid:.6e} N",
        rigid.peak_force_n
    );
    assert!(
        rel.abs() < 5e-3,
        "rigid plate peak {:.6e} N, closed form {f_rigid:.6e} N ({rel:+.2e})",
        rigid.peak_force_n
    );
    // The steel plate (not rigid) is softer: its peak is Hertz's with steel in E*.
    let steel = drop_on_plate(hertz(), elastic, tc / 2000.0);
    let e_steel = effective_young_modulus(&m, &Material::STEEL);
    let (_, f_steel, _) = elastic_impact(R, mass, e_steel, V);
    assert!(((steel.peak_force_n - f_steel) / f_steel).abs() < 5e-3);
    // F_max ∝ E*^{2/5}: the rigid limit is 3 % above steel for concrete, six times the
    // tolerance, so the test tells the two apart.
    assert!(
        rigid.peak_force_n > 1.02 * steel.peak_force_n,
        "rigid {} N against steel {} N",
        rigid.peak_force_n,
        steel.peak_force_n
    );
}

#[test]
fn scene_plates_take_restitution_and_rigid() {
    let text = |plate_extra: &str| {
        format!(
            r#"Scene(
        name: "wall",
        materials: [
            (name: "glass", density_kg_m3: 2500, young_modulus_pa: 6.3e10, poisson_ratio: 0.2),
            (name: "steel", density_kg_m3: 7830, young_modulus_pa: 2e11, poisson_ratio: 0.3),
        ],
        particles: [Explicit([(position_m: (0, 0, 1.1e-3), radius_m: 1e-3, material: "glass")])],
        plates: [(name: "floor", center_m: (0, 0, -1e-3), half_extents_m: (5e-3, 5e-3, 1e-3),
                  material: "steel"{plate_extra})],
        effects: (bonds: false),
        stop: (steps: 10),
    )"#
        )
    };
    let sc = parse_scene(&text(", restitution: 0.6, rigid: true"), "wall").unwrap();
    let w = build_world(&sc, Path::new(".")).unwrap();
    let c = w.plates()[0].contact;
    assert_eq!(c.restitution, Some(0.6));
    assert!(c.rigid);
    // Neither given: the thesis's ζ = 0.2.
    let sc = parse_scene(&text(""), "wall").unwrap();
    let w = build_world(&sc, Path::new(".")).unwrap();
    assert_eq!(w.plates()[0].contact.damping_ratio, 0.2);
    assert_eq!(w.plates()[0].contact.restitution, None);
    // Both given, or a restitution out of range: refused, naming the field.
    for (extra, field, value) in [
        (
            ", restitution: 0.6, damping_ratio: 0.1",
            "plates[0].damping_ratio",
            "0.1",
        ),
        (", restitution: 1.5", "plates[0].restitution", "1.5"),
    ] {
        let sc = parse_scene(&text(extra), "wall").unwrap();
        let err = build_world(&sc, Path::new("."))
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains(field) && err.contains(value), "{err}");
    }
}

/// The tip deflection of a discrete bonded cantilever under a tip load F: particles
/// 0 and 1 clamped, bond j between particles j and j + 1 (contact point at
/// x_c = 2rj + r) carries the shear F and the moment M_j = F (x_tip − x_c); its
/// slope jumps by M_j / (k̄n I) and its contact point's deflection by F / (k̄s A), and
/// w_{j+1} = w_j + r φ_j + r φ_{j+1} + F / (k̄s A) (small deflections, rigid spheres).
fn discrete_cantilever_tip(n: usize, r: f64, f: f64, kn_i: f64, ks_a: f64) -> f64 {
    let (mut w, mut phi) = (0.0, 0.0);
    for j in 1..n - 1 {
        let x_c = 2.0 * r * j as f64 + r;
        let m = f * (2.0 * r * (n - 1) as f64 - x_c);
        let phi_next = phi + m / kn_i;
        w += r * phi + r * phi_next + f / ks_a;
        phi = phi_next;
    }
    w
}

#[test]
fn a_tip_load_on_a_clamped_bonded_chain_from_a_scene_file() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/cantilever.ron");
    let sc = dembond::scene::load_scene(&path).unwrap();
    let mut w = build_world(&sc, path.parent().unwrap()).unwrap();
    assert_eq!(w.bonds().len(), 9);
    assert!(w.model().inv_mass[0] == 0.0 && w.model().inv_mass[1] == 0.0);
    let b = w.bonds().props()[1];
    let (n, r, f) = (10, 1e-3, 1e-3);
    let want = discrete_cantilever_tip(n, r, f, b.kn_inertia, b.ks_area);
    let z0 = w.state().position[n - 1].z;
    w.run(sc.stop.steps.unwrap()).unwrap();
    let got = z0 - w.state().position[n - 1].z;
    let v = w
        .state()
        .velocity
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f64::max);
    let rel = (got - want) / want;
    eprintln!(
        "cantilever tip: {got:.9e} m, discrete beam {want:.9e} m ({rel:+.1e}), |v|max {v:.1e} m/s"
    );
    assert!(
        rel.abs() < 1e-4,
        "tip deflection {got:e} m against {want:e} m ({rel:+.2e})"
    );
    // The clamp held.
    assert_eq!(w.state().position[0], Vec3::zeros());
}

#[test]
fn groups_that_select_nothing_or_do_not_exist_are_refused() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/cantilever.ron");
    let text = std::fs::read_to_string(&path).unwrap();
    for (from, to, field, value) in [
        (
            r#"(group: "tip", force_n"#,
            r#"(group: "tips", force_n"#,
            "loads[0].group",
            "\"tips\"",
        ),
        (
            "Range(from: 0, to: 2)",
            "Range(from: 0, to: 20)",
            "groups[0].select.Range",
            "0..20",
        ),
        (
            r#"Tag("tip")"#,
            r#"Tag("top")"#,
            "groups[1].select",
            "Tag(\"top\")",
        ),
    ] {
        assert!(text.contains(from), "{from}");
        let sc = parse_scene(&text.replace(from, to), "cantilever").unwrap();
        let err = build_world(&sc, path.parent().unwrap())
            .err()
            .expect("refused")
            .to_string();
        assert!(err.contains(field) && err.contains(value), "{field}: {err}");
    }
}

#[test]
fn packing_files_carry_velocities_and_comments() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("drop.csv"),
        "# two spheres falling, the second spinning\n\
         x_m,y_m,z_m,r_m,vx_m_s,vy_m_s,vz_m_s,wx_rad_s,wy_rad_s,wz_rad_s\n\
         0,0,1e-2,1e-3,0,0,-1.5,0,0,0\n\
         # a comment between records\n\
         5e-3,0,1e-2,1e-3,0.25,0,-1,0,0,30\n",
    )
    .unwrap();
    let text = r#"Scene(
        name: "drop",
        materials: [(name: "glass", density_kg_m3: 2500, young_modulus_pa: 6.3e10, poisson_ratio: 0.2)],
        particles: [PackingFile(path: "drop.csv", material: "glass", tag: "drop")],
        groups: [(name: "d", select: Tag("drop"))],
        effects: (bonds: false, plates: false),
        stop: (steps: 1),
    )"#;
    let sc = parse_scene(text, "drop").unwrap();
    let w = build_world(&sc, dir.path()).unwrap();
    assert_eq!(w.len(), 2);
    assert_eq!(w.state().velocity[0], Vec3::new(0.0, 0.0, -1.5));
    assert_eq!(w.state().velocity[1], Vec3::new(0.25, 0.0, -1.0));
    assert_eq!(w.state().angular_velocity[1], Vec3::new(0.0, 0.0, 30.0));
    // Positions only, as `dembond pack` writes them: at rest.
    std::fs::write(
        dir.path().join("drop.csv"),
        "x_m,y_m,z_m,r_m\n0,0,1e-2,1e-3\n",
    )
    .unwrap();
    let w = build_world(&sc, dir.path()).unwrap();
    assert_eq!(w.state().velocity[0], Vec3::zeros());
    // A record short of its header's columns names the line.
    std::fs::write(
        dir.path().join("drop.csv"),
        "x_m,y_m,z_m,r_m,vx_m_s,vy_m_s,vz_m_s\n0,0,1e-2,1e-3,0,0\n",
    )
    .unwrap();
    let err = build_world(&sc, dir.path()).err().unwrap().to_string();
    assert!(
        err.contains("drop.csv:2") && err.contains("expected 7"),
        "{err}"
    );
}

#[test]
fn a_stop_request_ends_a_scene_run_with_its_outputs() {
    // Spheres 0 and 1 overlap by 1 % of a radius, sphere 2 is far from both.
    let text = r#"Scene(
        name: "three",
        materials: [(name: "glass", density_kg_m3: 2500, young_modulus_pa: 6.3e10, poisson_ratio: 0.2)],
        particles: [Explicit([
            (position_m: (0, 0, 0), radius_m: 1e-3, material: "glass"),
            (position_m: (1.99e-3, 0, 0), radius_m: 1e-3, material: "glass"),
            (position_m: (10e-3, 0, 0), radius_m: 1e-3, material: "glass"),
        ])],
        effects: (bonds: false, plates: false),
        stop: (steps: 1000),
    )"#;
    let sc = parse_scene(text, "three").unwrap();
    let w = build_world(&sc, Path::new(".")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let stop = dembond::stop::StopFlag::new();
    stop.request();
    let run = dembond::scene::run_world_with(
        &sc,
        w,
        Some(dir.path()),
        dembond::scene::RunHooks {
            progress: None,
            stop: Some(&stop),
        },
    )
    .unwrap();
    assert_eq!(run.report.stop_reason, "interrupted");
    assert_eq!(run.report.steps, 0);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["stop_reason"], "interrupted");
    assert_eq!(summary["touching_contacts"], 1);
    // Equal masses at x = 0, 1.99 and 10 mm.
    let com = summary["centre_of_mass_m"][0].as_f64().unwrap();
    assert!((com - 11.99e-3 / 3.0).abs() < 1e-15, "{com}");
    assert!(summary["stage_wall_s"]["contacts"].as_f64().is_some());
}

/// `dembond run` stops at SIGINT, SIGTERM and SIGHUP (Ctrl-C, `timeout`, a batch
/// scheduler, a closed terminal) with every output written and exit status 3: the
/// scene would run for minutes.
#[test]
fn dembond_run_stops_on_signals_and_writes_its_summary() {
    for signal in ["-INT", "-TERM", "-HUP"] {
        let dir = tempfile::tempdir().unwrap();
        let scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/granular_drop.ron");
        let child = std::process::Command::new(env!("CARGO_BIN_EXE_dembond"))
            .args(["run", scene.to_str().unwrap(), "--out"])
            .arg(dir.path())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // Wait until it is stepping (the first record is written at step 0).
        let t0 = std::time::Instant::now();
        while !dir.path().join("energies.csv").exists() {
            assert!(t0.elapsed().as_secs() < 60, "the run did not start");
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        let ok = std::process::Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok);
        let t1 = std::time::Instant::now();
        let out = child.wait_with_output().unwrap();
        assert!(t1.elapsed().as_secs() < 30, "{signal}: it went on");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{signal}: {stderr}");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(summary["stop_reason"], "interrupted", "{signal}: {stderr}");
        assert!(summary["steps"].as_u64().unwrap() > 0);
    }
}

/// An interrupted cylinder exits with status 3, says how to resume, prints no peak
/// (it has none) and leaves its checkpoint.
#[test]
fn an_interrupted_cylinder_exits_3_without_a_peak() {
    let dir = tempfile::tempdir().unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args(["cylinder", "--preset", "quick", "--out"])
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let csv = dir.path().join("stress_strain.csv");
    let t0 = std::time::Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |s| s.lines().count()) < 3 {
        assert!(t0.elapsed().as_secs() < 120, "the run did not start");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let ok = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok);
    let out = child.wait_with_output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(3), "{stdout}\n{stderr}");
    assert!(!stdout.contains("peak stress"), "{stdout}");
    assert!(stderr.contains("--resume"), "{stderr}");
    assert!(dir.path().join("checkpoint.bin").exists());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["stop_reason"], "interrupted");
}

/// Output selections by group: `outputs.groups: ["all"]` records every particle,
/// a named group its members; an unknown group is refused naming it.
#[test]
fn outputs_select_particles_by_group_including_all() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/cantilever.ron");
    let dir = tempfile::tempdir().unwrap();
    let rows = |set: &str, out: &Path| -> Vec<u64> {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_dembond"))
            .args([
                "run",
                path.to_str().unwrap(),
                "--set",
                set,
                "--set",
                "stop.steps=2000",
                "--out",
            ])
            .arg(out)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = std::fs::read_to_string(out.join("particles.csv")).unwrap();
        // The particle column of every row at step 0.
        text.lines()
            .skip(1)
            .filter(|l| l.starts_with("0,"))
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect()
    };
    let all = rows(r#"outputs.groups=["all"]"#, &dir.path().join("a"));
    assert_eq!(all, (0..10).collect::<Vec<u64>>());
    // The clamp group (particles 0 and 1) with particle 9 from `particles`.
    let sc = dembond::scene::load_scene(&path).unwrap();
    let clamp = &sc.fixtures[0].group;
    let some = rows(
        &format!(r#"outputs.groups=["{clamp}"]"#),
        &dir.path().join("b"),
    );
    assert_eq!(some, vec![0, 1, 9]);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dembond"))
        .args([
            "run",
            path.to_str().unwrap(),
            "--check",
            "--set",
            r#"outputs.groups=["nope"]"#,
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("outputs.groups[0]") && stderr.contains("\"nope\""),
        "{stderr}"
    );
}

/// The elastic contact duration the resolution target uses, from the law's strain
/// energy, against Hertz's closed form t_c = 2.87 (m*²/(R* E*² v))^{1/5}.
#[test]
fn the_contact_duration_from_strain_energy_is_hertz_closed_form() {
    use dembond::engine::contact::hertz_mindlin::elastic_impact;
    use dembond::engine::resolution::contact_duration;
    let (r_star, m_star, e_star) = (0.5e-3, 4e-6, 1e10);
    for v in [0.5, 5.0, 20.0] {
        let (_, _, tc) = elastic_impact(r_star, m_star, e_star, v);
        // Hertz: U = (8/15) E* √R* δ^{5/2}.
        let u = |d: f64| 8.0 / 15.0 * e_star * r_star.sqrt() * d.powf(2.5);
        let t = contact_duration(u, m_star, v, 1e-3).unwrap();
        assert!(((t - tc) / tc).abs() < 1e-4, "v {v}: {t:e} against {tc:e}");
    }
}

/// Every run reports the fewest and median steps its contacts lasted and warns below
/// 10; `Auto(steps_per_contact: N)` lowers the step until the shortest contact at the
/// approach speed lasts N steps.
#[test]
fn steps_per_contact_are_reported_warned_and_targeted() {
    use dembond::scene::schema::TimeStepDef;
    use dembond::scene::{build_world, load_scene, run_world};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/wall_impact.ron");
    let base = path.parent().unwrap();
    let mut sc = load_scene(&path).unwrap();
    let run = |sc: &dembond::scene::Scene| {
        let w = build_world(sc, base).unwrap();
        run_world(sc, w, None).unwrap().report
    };
    sc.time_step = TimeStepDef::Auto {
        safety: 0.9,
        steps_per_contact: None,
        approach_speed_m_s: None,
    };
    let coarse = run(&sc);
    let median = coarse.contact_steps.median.unwrap();
    assert_eq!(coarse.contact_steps.ended, 1);
    assert!(median < 10, "{median}");
    assert!(
        coarse.warnings.iter().any(|w| w.contains("under-resolved")),
        "{:?}",
        coarse.warnings
    );
    for n in [12.0, 20.0, 30.0] {
        sc.time_step = TimeStepDef::Auto {
            safety: 0.9,
            steps_per_contact: Some(n),
            approach_speed_m_s: Some(5.0),
        };
        let fine = run(&sc);
        let got = fine.contact_steps.median.unwrap() as f64;
        // The elastic duration is the target's; the damped contact (e = 0.6) lasts a
        // little longer than the elastic one, so it gets at least N steps, at most 15 %
        // more.
        assert!(got >= n && got <= 1.15 * n + 1.0, "target {n}: {got} steps");
        assert!(
            fine.time_step_rule.starts_with("resolution"),
            "{}",
            fine.time_step_rule
        );
        assert!(fine.warnings.is_empty(), "{:?}", fine.warnings);
    }
}
