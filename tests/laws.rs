//! Contact laws as plug-ins: the adhesive DMT law against its closed forms, and three
//! defects of the closed-enum design, each with the test that failed before its fix.
//!
//! - DMT pull-off: a pair pulled apart slowly carries at most F_ad = 2π w R*
//!   (Derjaguin, Muller & Toporov 1975), within 0.5 %; with w = 0 the law is
//!   Hertz–Mindlin bit for bit.
//! - The Hertz strain energy is ∫F dδ = 8/15 E* √R* δ^{5/2} (it was 0.8 E* √(R*δ) δ²,
//!   1.5× too large), to 1e-12.
//! - A plate on the particle law beside a penalty plate pushes with the Hertz force
//!   (it exerted none: the penalty kernel was chosen for every plate), to 1e-12.
//! - The critical step sees a penalty plate's k_n: it is at most 2 √(m/k_n), the
//!   one-spring limit (it used the Hertz springs of the plate's material instead).

use dembond::engine::contact::{ContactModel, Dmt, HertzMindlin, PlateContact, PlateStiffness};
use dembond::engine::effects::Effects;
use dembond::engine::model::{Material, effective_young_modulus};
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
use dembond::scene::{build_world, parse_scene};
use std::path::Path;

const R: f64 = 1e-3;

fn frictionless(e: f64) -> HertzMindlin {
    HertzMindlin {
        restitution: e,
        friction: 0.0,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    }
}

fn no_bonds() -> Effects {
    Effects {
        bonds: false,
        friction: false,
        plates: false,
        ..Effects::default()
    }
}

/// Sphere 0 fixed at the origin, sphere 1 at centre distance `d` on x, kinematic at
/// speed `v` along +x.
fn pulled_pair(law: ContactModel, d: f64, v: f64, dt: f64) -> World {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let mut a = ParticleSpec::new(Vec3::zeros(), R, m);
    a.fixed = true;
    b.particle(a);
    let mut c = ParticleSpec::new(Vec3::new(d, 0.0, 0.0), R, m);
    c.fixed = true;
    c.velocity = Vec3::new(v, 0.0, 0.0);
    b.particle(c);
    b.law = law;
    b.effects = no_bonds();
    b.time_step = TimeStep::Fixed(dt);
    b.build().unwrap()
}

#[test]
fn dmt_pull_off_force_is_two_pi_w_r_star() {
    let w_adh = 0.5; // J/m²
    let law = Dmt {
        hertz: frictionless(1.0),
        work_of_adhesion_j_m2: w_adh,
    };
    let r_star = R / 2.0;
    let pull_off = law.pull_off_force(r_star);
    assert!((pull_off - 2.0 * std::f64::consts::PI * w_adh * r_star).abs() < 1e-15);
    // From an overlap of 0.5 % of R, pulled apart at 1 m/s in steps of 0.1 ns: the last
    // overlap before separation is below 1e-10 m, where the Hertz part is ~2e-4 of F_ad.
    let mut w = pulled_pair(ContactModel::Dmt(law), 2.0 * R - 0.005 * R, 1.0, 1e-10);
    let mut most_tensile: f64 = 0.0;
    let mut compressive_seen = false;
    let mut separated_at = None;
    for k in 0..100_000 {
        w.step().unwrap();
        let fx = w.state().force[1].x; // > 0 pushes sphere 1 away
        compressive_seen |= fx > 0.0;
        most_tensile = most_tensile.min(fx);
        let gap = w.state().position[1].x - 2.0 * R;
        if gap > 1e-9 {
            separated_at = Some(k);
            assert_eq!(fx, 0.0, "no force once apart (DMT separates at δ = 0)");
            break;
        }
    }
    assert!(compressive_seen, "the contact starts in compression");
    assert!(separated_at.is_some(), "the pair separated");
    let rel = (-most_tensile - pull_off) / pull_off;
    eprintln!(
        "DMT pull-off: largest tension {:.6e} N, 2π w R* {pull_off:.6e} N ({rel:+.1e})",
        -most_tensile
    );
    assert!(
        rel.abs() < 5e-3,
        "largest tension {:.6e} N against 2π w R* = {pull_off:.6e} N ({:+.3e})",
        -most_tensile,
        rel
    );
    // Apart, nothing is stored.
    assert_eq!(w.energies().contact_strain_j, 0.0);
}

#[test]
fn dmt_without_adhesion_is_hertz_mindlin_bit_for_bit() {
    let run = |law: ContactModel| {
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let mut p = ParticleSpec::new(Vec3::new(-1.01 * R, 0.0, 0.0), R, m);
        p.velocity = Vec3::new(0.5, 0.1, 0.0);
        b.particle(p);
        let mut q = ParticleSpec::new(Vec3::new(1.01 * R, 0.0, 0.0), R, m);
        q.velocity = Vec3::new(-0.5, 0.0, 0.0);
        b.particle(q);
        b.law = law;
        b.effects = Effects {
            bonds: false,
            plates: false,
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        w.run(3000).unwrap();
        let s = w.state();
        (
            s.position.clone(),
            s.velocity.clone(),
            s.angular_velocity.clone(),
        )
    };
    let h = HertzMindlin::default();
    let a = run(ContactModel::HertzMindlin(h));
    let b = run(ContactModel::Dmt(Dmt {
        hertz: h,
        work_of_adhesion_j_m2: 0.0,
    }));
    assert_eq!(a, b);
    assert!(a.1[1].x > -0.5, "the impact happened");
}

#[test]
fn dmt_is_a_scene_law() {
    let text = r#"Scene(
        name: "dmt",
        materials: [(name: "glass", density_kg_m3: 2500, young_modulus_pa: 6.3e10, poisson_ratio: 0.2)],
        contact: Dmt(hertz: (restitution: 0.9), work_of_adhesion_j_m2: 0.1),
        particles: [Explicit([
            (position_m: (0, 0, 0), radius_m: 1e-3, material: "glass"),
            (position_m: (2.001e-3, 0, 0), radius_m: 1e-3, material: "glass"),
        ])],
        effects: (bonds: false, plates: false),
        stop: (steps: 10),
    )"#;
    let sc = parse_scene(text, "dmt").unwrap();
    let w = build_world(&sc, Path::new(".")).unwrap();
    assert_eq!(w.law().name(), "Dmt");
    let bad = text.replace("work_of_adhesion_j_m2: 0.1", "work_of_adhesion_j_m2: -1");
    let err = build_world(&parse_scene(&bad, "dmt").unwrap(), Path::new("."))
        .err()
        .expect("a negative work of adhesion is refused")
        .to_string();
    assert!(
        err.contains("contact.Dmt.work_of_adhesion_j_m2") && err.contains("-1"),
        "{err}"
    );
}

/// Two concrete spheres overlapping by δ, at rest: the stored energy is the integral
/// of the Hertz force, 8/15 E* √R* δ^{5/2}.
#[test]
fn hertz_strain_energy_is_the_integral_of_its_force() {
    let delta = 0.01 * R;
    let w = pulled_pair(
        ContactModel::HertzMindlin(frictionless(0.5)),
        2.0 * R - delta,
        0.0,
        1e-9,
    );
    let m = Material::THESIS_CONCRETE;
    let e_star = effective_young_modulus(&m, &m);
    let r_star = R / 2.0;
    let want = 8.0 / 15.0 * e_star * r_star.sqrt() * delta.powf(2.5);
    let got = w.energies().contact_strain_j;
    assert!(
        ((got - want) / want).abs() < 1e-12,
        "contact strain energy {got:e} J, ∫F dδ = {want:e} J"
    );
}

fn plate(name: &str, z: f64, stiffness: PlateStiffness, steel: u16) -> Plate {
    let mut p = Plate::new(
        name,
        Vec3::new(0.0, 0.0, z),
        Vec3::new(5.0 * R, 5.0 * R, R),
        PlateMotion::Fixed,
        steel,
    );
    p.contact = PlateContact {
        friction: 0.0,
        damping_ratio: 0.0,
        stiffness,
        ..PlateContact::default()
    };
    p
}

/// A sphere pressed by δ into a plate on the particle law, with a penalty plate far
/// above it: the law plate's reaction is the Hertz force of concrete on steel.
#[test]
fn a_law_plate_beside_a_penalty_plate_pushes_with_the_hertz_force() {
    let delta = 0.01 * R;
    let mut b = WorldBuilder::new();
    let concrete = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let mut s = ParticleSpec::new(Vec3::new(0.0, 0.0, R - delta), R, concrete);
    s.fixed = true;
    b.particle(s);
    b.plate(plate("floor", -R, PlateStiffness::Law, steel));
    b.plate(plate(
        "ceiling",
        20.0 * R,
        PlateStiffness::Linear {
            normal_n_per_m: 1e7,
            tangential_n_per_m: 1e7,
        },
        steel,
    ));
    b.law = ContactModel::HertzMindlin(frictionless(0.5));
    b.effects = Effects {
        bonds: false,
        friction: false,
        ..Effects::default()
    };
    b.time_step = TimeStep::Fixed(1e-9);
    let mut w = b.build().unwrap();
    w.step().unwrap();
    let e_star = effective_young_modulus(&Material::THESIS_CONCRETE, &Material::STEEL);
    let hertz = 4.0 / 3.0 * e_star * R.sqrt() * delta.powf(1.5);
    let got = -w.plates()[0].reaction.z;
    assert!(
        ((got - hertz) / hertz).abs() < 1e-12,
        "floor reaction {got:e} N, Hertz {hertz:e} N"
    );
    assert_eq!(w.plates()[1].reaction, Vec3::zeros());
}

/// A sphere touching a penalty plate of k_n = 10¹² N/m: the critical step is at most
/// that of the one spring, 2 √(m/k_n).
#[test]
fn the_critical_step_sees_a_penalty_plate() {
    let kn = 1e12;
    let mut b = WorldBuilder::new();
    let concrete = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    b.particle(ParticleSpec::new(Vec3::new(0.0, 0.0, R), R, concrete));
    b.plate(plate(
        "floor",
        -R,
        PlateStiffness::Linear {
            normal_n_per_m: kn,
            tangential_n_per_m: kn,
        },
        steel,
    ));
    b.law = ContactModel::HertzMindlin(frictionless(0.5));
    b.effects = no_bonds();
    b.effects.plates = true;
    let w = b.build().unwrap();
    let mass = w.model().mass[0];
    let one_spring = 2.0 * (mass / kn).sqrt();
    let c = w.critical_time_step();
    assert!(
        c.critical_s <= one_spring,
        "critical step {:e} s ({}) above the penalty spring's 2√(m/k) = {one_spring:e} s",
        c.critical_s,
        c.limit
    );
}
