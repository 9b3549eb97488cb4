//! Scenes: every asset runs (shortened), every scene in docs/scenes.md parses, bad
//! scenes are refused with file:line:column or with every problem's path and value.

use dembond::DembondError;
use dembond::scene::{self, parse_scene, run_scene_file};
use std::path::{Path, PathBuf};

fn assets() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> =
        std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets"))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "ron"))
            .collect();
    v.sort();
    v
}

fn ov(k: &str, v: &str) -> (String, String) {
    (k.to_string(), v.to_string())
}

#[test]
fn every_asset_scene_runs_shortened() {
    let found = assets();
    assert!(found.len() >= 6, "{found:?}");
    for path in found {
        let dir = tempfile::tempdir().unwrap();
        let r = run_scene_file(&path, Some(dir.path()), &[ov("stop.steps", "50")]);
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        match r {
            Ok(rep) => {
                println!(
                    "{name}: {} steps, {} particles, {}",
                    rep.steps, rep.particles, rep.stop_reason
                );
                assert!(rep.steps <= 50 && rep.steps > 0, "{name}");
                assert!(dir.path().join("summary.json").exists(), "{name}");
            }
            Err(e) => panic!("{name}: {e}"),
        }
    }
}

/// A valid two-particle scene; the tests below break it one field at a time.
const GOOD: &str = r#"Scene(
    name: "pair",
    materials: [
        (name: "concrete", density_kg_m3: 2400, young_modulus_pa: 17e9, poisson_ratio: 0.15),
    ],
    particles: [
        Explicit([
            (position_m: (0, 0, 0), radius_m: 1e-3, material: "concrete"),
            (position_m: (2e-3, 0, 0), radius_m: 1e-3, material: "concrete"),
        ]),
    ],
    contact: HertzMindlin(restitution: 0.5),
    bond: (modulus_pa: 150e9),
    time_step: Auto(safety: 0.5),
    stop: (steps: 10),
)"#;

fn problems(text: &str) -> Vec<dembond::Problem> {
    let sc = parse_scene(text, "bad.ron").unwrap_or_else(|e| panic!("{e}"));
    match scene::build_world(&sc, Path::new(".")) {
        Err(DembondError::Invalid(ps)) => ps,
        Err(e) => panic!("expected a list of problems, got {e}"),
        Ok(_) => panic!("a bad scene was accepted"),
    }
}

fn has(ps: &[dembond::Problem], path: &str, value: &str) {
    assert!(
        ps.iter().any(|p| p.path == path && p.value == value),
        "no problem {path} = {value} in {ps:#?}"
    );
}

#[test]
fn the_good_scene_runs() {
    let sc = parse_scene(GOOD, "good.ron").unwrap();
    let w = scene::build_world(&sc, Path::new(".")).unwrap();
    assert_eq!(w.bonds().len(), 1);
    let run = scene::run_world(&sc, w, None).unwrap();
    assert_eq!(run.report.steps, 10);
}

#[test]
fn a_typo_gives_file_line_column_and_the_field() {
    let bad = GOOD.replace(
        "(position_m: (2e-3, 0, 0), radius_m: 1e-3",
        "(position_m: (2e-3, 0, 0), radius_mm: 1e-3",
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("typo.ron");
    std::fs::write(&path, &bad).unwrap();
    let err = run_scene_file(&path, None, &[]).unwrap_err();
    let text = err.to_string();
    println!("{text}");
    match err {
        DembondError::Parse {
            file,
            line,
            column,
            message,
        } => {
            assert_eq!(file, path.display().to_string());
            assert_eq!(line, 9, "the typo is on line 9");
            let at = bad.lines().nth(8).unwrap().find("radius_mm").unwrap() + 1;
            assert!(
                column >= at && column <= at + "radius_mm".len(),
                "{column} vs {at}"
            );
            assert!(message.contains("radius_mm"), "{message}");
        }
        e => panic!("{e}"),
    }
    assert!(
        text.starts_with(&format!("{}:9:", path.display())),
        "{text}"
    );
}

#[test]
fn a_wrong_type_gives_line_and_column() {
    let bad = GOOD.replace("poisson_ratio: 0.15", "poisson_ratio: \"low\"");
    match parse_scene(&bad, "bad.ron").unwrap_err() {
        DembondError::Parse { line, message, .. } => {
            assert_eq!(line, 4);
            println!("{message}");
        }
        e => panic!("{e}"),
    }
}

#[test]
fn a_negative_radius_names_the_field_and_value() {
    let ps = problems(&GOOD.replace(
        "(position_m: (0, 0, 0), radius_m: 1e-3",
        "(position_m: (0, 0, 0), radius_m: -1e-3",
    ));
    has(&ps, "particles[0].Explicit[0].radius_m", "-0.001");
}

#[test]
fn poisson_ratio_one_half_names_the_field_and_value() {
    let ps = problems(&GOOD.replace("poisson_ratio: 0.15", "poisson_ratio: 0.5"));
    has(&ps, "materials[0].poisson_ratio", "0.5");
}

#[test]
fn nan_names_the_field_and_value() {
    let ps = problems(&GOOD.replace("young_modulus_pa: 17e9", "young_modulus_pa: NaN"));
    has(&ps, "materials[0].young_modulus_pa", "NaN");
}

#[test]
fn a_time_step_above_critical_names_the_field_value_and_the_limit() {
    let ps = problems(&GOOD.replace("Auto(safety: 0.5)", "Fixed(dt_s: 1e-6)"));
    has(&ps, "time_step.Fixed.dt_s", "0.000001");
    let p = ps
        .iter()
        .find(|p| p.path == "time_step.Fixed.dt_s")
        .unwrap();
    assert!(p.message.contains("critical"), "{p}");
    println!("{p}");
}

#[test]
fn three_problems_are_all_listed() {
    let bad = GOOD
        .replace(
            "(position_m: (0, 0, 0), radius_m: 1e-3",
            "(position_m: (0, 0, 0), radius_m: -1e-3",
        )
        .replace("poisson_ratio: 0.15", "poisson_ratio: 0.5")
        .replace("restitution: 0.5", "restitution: 1.5");
    let ps = problems(&bad);
    println!("{}", DembondError::Invalid(ps.clone()));
    assert_eq!(ps.len(), 3, "{ps:#?}");
    has(&ps, "particles[0].Explicit[0].radius_m", "-0.001");
    has(&ps, "materials[0].poisson_ratio", "0.5");
    has(&ps, "contact.HertzMindlin.restitution", "1.5");
}

#[test]
fn overlaps_and_scene_checks_are_listed_together() {
    // An overlap the builder finds, and a stop condition the scene layer finds.
    let bad = GOOD.replace("(2e-3, 0, 0)", "(1.5e-3, 0, 0)").replace(
        "stop: (steps: 10)",
        "stop: (steps: 10, bond_stress_ratio_above: 2)",
    );
    let ps = problems(&bad);
    has(&ps, "stop.bond_stress_ratio_above", "2");
    assert!(
        ps.iter()
            .any(|p| p.path == "particles[0].Explicit[0]/particles[0].Explicit[1]"),
        "{ps:#?}"
    );
}

#[test]
fn a_particle_outside_every_wall_is_refused() {
    let bad = GOOD.replace(
        "    contact:",
        r#"    plates: [
        (name: "floor", center_m: (0, 0, -2e-3), half_extents_m: (5e-3, 5e-3, 1e-3), material: "concrete"),
        (name: "roof", center_m: (0, 0, 2e-3), half_extents_m: (5e-3, 5e-3, 1e-3), material: "concrete"),
    ],
    contact:"#,
    )
    .replace("(2e-3, 0, 0)", "(2e-3, 0, 9e-3)");
    let ps = problems(&bad);
    has(
        &ps,
        "particles[0].Explicit[1].position_m",
        "(2e-3, 0e0, 9e-3)",
    );
    assert!(ps[0].message.contains("outside every wall"), "{ps:#?}");
}

#[test]
fn a_packing_block_generates_its_particles() {
    // The two explicit particles sit at x ≤ 3 mm; the packed box starts at x = 5 mm.
    let text = GOOD.replace(
        "Explicit([",
        r#"Packing(domain: Box(size_m: (0.01, 0.01, 0.01)), distribution: Mono(radius_m: 1e-3),
            method: Constructive, material: "concrete", origin_m: (5e-3, -5e-3, -5e-3)),
        Explicit(["#,
    );
    let sc = parse_scene(&text, "packed.ron").unwrap();
    let w = scene::build_world(&sc, Path::new(".")).unwrap();
    // A 10 mm box of 1 mm spheres holds well over a hundred; the packing's spheres touch
    // (constructive), so the MAXGAP rule bonds them.
    assert!(w.len() > 100, "{} particles", w.len());
    assert!(w.bonds().len() > w.len(), "{} bonds", w.bonds().len());
    for k in 0..w.len() - 2 {
        let x = w.state().position[k];
        assert!(x.x >= 5e-3 + 1e-3 - 1e-9 && x.x <= 15e-3 - 1e-3 + 1e-9);
    }
}

#[test]
fn a_packing_file_is_read_relative_to_the_scene() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("pack.csv"),
        "x_m,y_m,z_m,r_m\n0,0,0,1e-3\n2e-3,0,0,1e-3\n0,2e-3,0,1e-3\n",
    )
    .unwrap();
    let text = GOOD.replace(
        r#"Explicit([
            (position_m: (0, 0, 0), radius_m: 1e-3, material: "concrete"),
            (position_m: (2e-3, 0, 0), radius_m: 1e-3, material: "concrete"),
        ]),"#,
        r#"PackingFile(path: "pack.csv", material: "concrete"),"#,
    );
    std::fs::write(dir.path().join("s.ron"), &text).unwrap();
    let w = scene::check_scene_file(&dir.path().join("s.ron"), &[]).unwrap();
    assert_eq!(w.len(), 3);
    assert_eq!(w.bonds().len(), 2);
    // A bad header is refused with the file's name.
    std::fs::write(dir.path().join("pack.csv"), "x,y,z,r\n0,0,0,1e-3\n").unwrap();
    match scene::check_scene_file(&dir.path().join("s.ron"), &[]) {
        Err(DembondError::Invalid(ps)) => {
            assert_eq!(ps[0].path, "particles[0].PackingFile.path");
            assert!(ps[0].message.contains("x_m,y_m,z_m,r_m"), "{}", ps[0]);
        }
        r => panic!("{:?}", r.err()),
    }
}

#[test]
fn overrides_set_fields_and_refuse_unknown_paths() {
    let sc = parse_scene(GOOD, "good.ron").unwrap();
    let sc2 = scene::apply_overrides(
        sc.clone(),
        &[ov("stop.steps", "3"), ov("bond.stiffness_ratio", "0.9")],
    )
    .unwrap();
    assert_eq!(sc2.stop.steps, Some(3));
    assert_eq!(sc2.bond.unwrap().stiffness_ratio, 0.9);
    let sc3 = scene::apply_overrides(
        sc.clone(),
        &[ov("particles[0].Explicit[1].radius_m", "2e-3")],
    )
    .unwrap();
    match &sc3.particles[0] {
        scene::schema::ParticleSource::Explicit(v) => assert_eq!(v[1].radius_m, 2e-3),
        _ => unreachable!(),
    }
    assert!(scene::apply_overrides(sc.clone(), &[ov("stop.stpes", "3")]).is_err());
    assert!(scene::apply_overrides(sc, &[ov("stop.steps", "\"many\"")]).is_err());
}

/// Every ```ron block of docs/scenes.md parses as a scene (and is checked).
#[test]
fn every_scene_in_the_docs_parses() {
    let doc = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/scenes.md"))
        .unwrap();
    let mut blocks = Vec::new();
    let mut cur: Option<String> = None;
    for line in doc.lines() {
        match (&mut cur, line.trim_start().starts_with("```")) {
            (None, true) if line.trim_start().starts_with("```ron") => cur = Some(String::new()),
            (Some(_), true) => blocks.push(cur.take().unwrap()),
            (Some(b), false) => {
                b.push_str(line);
                b.push('\n');
            }
            _ => {}
        }
    }
    assert!(blocks.len() >= 2, "{}", blocks.len());
    for (k, b) in blocks.iter().enumerate() {
        let sc =
            parse_scene(b, &format!("docs/scenes.md block {k}")).unwrap_or_else(|e| panic!("{e}"));
        // Built too.
        match scene::build_world(
            &sc,
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("assets")
                .as_path(),
        ) {
            Ok(_) => {}
            Err(e) => panic!("docs block {k}: {e}"),
        }
    }
}

/// A scene plate may be a curved jaw (`jaw`), checked with its path: a radius not
/// above the plate's half width is refused, naming `plates[0].jaw.radius_m`.
#[test]
fn a_curved_jaw_plate_is_built_and_checked() {
    let with_plate = |jaw: &str| {
        GOOD.replace(
            "poisson_ratio: 0.15),\n    ],",
            "poisson_ratio: 0.15),\n        (name: \"steel\", density_kg_m3: 7830, young_modulus_pa: 200e9, poisson_ratio: 0.3),\n    ],",
        )
        .replace(
            "    contact: HertzMindlin",
            &format!(
                "    plates: [(name: \"jaw\", center_m: (1e-3, 0, -3e-3), half_extents_m: (3e-3, 3e-3, 1e-3), material: \"steel\", jaw: {jaw})],\n    contact: HertzMindlin"
            ),
        )
    };
    let sc = parse_scene(&with_plate("(radius_m: 5e-3, face: 1)"), "jaw.ron").unwrap();
    let w = scene::build_world(&sc, Path::new(".")).unwrap();
    let jaw = w.plates()[0].jaw.expect("a jaw");
    assert_eq!((jaw.radius_m, jaw.face), (5e-3, 1));
    let ps = problems(&with_plate("(radius_m: 1e-3, face: 1)"));
    has(&ps, "plates[0].jaw.radius_m", "0.001");
}
