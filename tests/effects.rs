//! Effects a scene does not ask for cost nothing, and turning one off changes the
//! result exactly as the physics says.
//!
//! Every scene here is RON text run through the scene layer (parse → check → build →
//! run), so these are also tests of the schema's `effects` block.

use dembond::engine::world::World;
use dembond::scene::{Scene, build_world, parse_scene, run_world};
use std::path::Path;

const MATERIALS: &str = r#"[
    (name: "concrete", density_kg_m3: 2400, young_modulus_pa: 17e9, poisson_ratio: 0.15),
    (name: "steel", density_kg_m3: 7830, young_modulus_pa: 200e9, poisson_ratio: 0.3),
]"#;

const FLOOR: &str = r#"[(name: "floor", center_m: (0, 0, -1e-3), half_extents_m: (0.1, 0.1, 1e-3),
    material: "steel", friction: 0.41, damping_ratio: 0.2)]"#;

struct S<'a> {
    particles: &'a str,
    plates: &'a str,
    contact: &'a str,
    bond: &'a str,
    effects: &'a str,
    time_step: &'a str,
    steps: u64,
}

impl Default for S<'_> {
    fn default() -> Self {
        S {
            particles: "",
            plates: "[]",
            contact: "HertzMindlin(restitution: 0.5, friction: 0.41, rolling_friction: 0.1, twisting_friction: 0.5)",
            bond: "None",
            effects: "()",
            time_step: "Auto(safety: 0.5)",
            steps: 1000,
        }
    }
}

impl S<'_> {
    fn text(&self) -> String {
        format!(
            "Scene(name: \"t\", materials: {MATERIALS}, particles: [Explicit([{}])], plates: {}, \
             contact: {}, bond: {}, effects: {}, time_step: {}, stop: (steps: {}), \
             outputs: (energies: false))",
            self.particles,
            self.plates,
            self.contact,
            self.bond,
            self.effects,
            self.time_step,
            self.steps
        )
    }
    fn scene(&self) -> Scene {
        parse_scene(&self.text(), "test").unwrap_or_else(|e| panic!("{e}\n{}", self.text()))
    }
    fn run(&self) -> World {
        let sc = self.scene();
        let w = build_world(&sc, Path::new(".")).unwrap();
        run_world(&sc, w, None).unwrap().world
    }
}

const ONE_AT_REST: &str = r#"(position_m: (0.1, 0.2, 0.3), radius_m: 1e-3, material: "concrete")"#;

#[test]
fn no_gravity_a_resting_particle_stays_put_bit_for_bit() {
    let s = S {
        particles: ONE_AT_REST,
        effects: "(gravity: None)",
        time_step: "Fixed(dt_s: 1e-6)",
        ..S::default()
    };
    let w = s.run();
    assert_eq!(w.state().step, 1000);
    assert_eq!(w.state().position[0], w.state().initial_position[0]);
    assert_eq!(w.state().velocity[0], dembond::engine::state::Vec3::zeros());
    assert_eq!(w.counters().gravity, 0);
    // With gravity the leapfrog gives x_N = x_0 − g dt² N(N+1)/2 exactly (to rounding).
    let s = S {
        effects: "(gravity: (0, 0, -9.81))",
        ..s
    };
    let w = s.run();
    assert_eq!(w.counters().gravity, 1000);
    let n = 1000.0;
    let expect = 0.3 - 9.81 * 1e-12 * n * (n + 1.0) / 2.0;
    assert!(
        (w.state().position[0].z - expect).abs() < 1e-12,
        "{}",
        w.state().position[0].z
    );
}

/// A sphere sliding at 0.1 m/s on a floor with friction, under gravity.
const SLIDER: &str = r#"(position_m: (0, 0, 1e-3), radius_m: 1e-3, material: "concrete",
    velocity_m_s: (0.1, 0, 0))"#;

#[test]
fn no_friction_a_sliding_sphere_keeps_its_tangential_speed() {
    let on = S {
        particles: SLIDER,
        plates: FLOOR,
        effects: "(gravity: (0, 0, -9.81))",
        steps: 5000,
        ..S::default()
    };
    let off = S {
        effects: "(gravity: (0, 0, -9.81), friction: false)",
        ..on
    };
    let w = off.run();
    assert_eq!(w.counters().friction, 0);
    assert!(w.counters().plate_contacts > 0);
    assert_eq!(
        w.state().velocity[0].x,
        0.1,
        "tangential speed changed without friction"
    );
    assert_eq!(
        w.state().angular_velocity[0],
        dembond::engine::state::Vec3::zeros()
    );
    let w = on.run();
    assert!(w.counters().friction > 0);
    assert!(
        w.state().velocity[0].x < 0.1 - 1e-4,
        "{}",
        w.state().velocity[0].x
    );
    assert!(
        w.state().angular_velocity[0].y > 0.0,
        "friction spins it up about +y"
    );
}

#[test]
fn no_rotation_angular_velocities_stay_zero() {
    let on = S {
        particles: SLIDER,
        plates: FLOOR,
        effects: "(gravity: (0, 0, -9.81), rolling_resistance: true, twisting_resistance: true)",
        steps: 5000,
        ..S::default()
    };
    let off = S {
        // Rolling and twisting resistance with rotation off are refused (they act
        // through moments): tests/reliability.rs.
        effects: "(gravity: (0, 0, -9.81), rotation: false)",
        ..on
    };
    let w = off.run();
    assert_eq!(w.counters().rotation, 0);
    assert_eq!(w.counters().rolling, 0, "rolling resistance needs rotation");
    assert_eq!(
        w.counters().twisting,
        0,
        "twisting resistance needs rotation"
    );
    assert_eq!(
        w.state().angular_velocity[0],
        dembond::engine::state::Vec3::zeros()
    );
    let w = on.run();
    assert!(w.counters().rotation > 0 && w.counters().rolling > 0);
    assert!(w.state().angular_velocity[0].y > 0.0);
}

/// Sliding turns into rolling at 5/7 of the initial speed only if the sphere may turn:
/// without rotation, friction keeps braking it.
#[test]
fn no_rotation_sliding_never_turns_into_rolling() {
    let on = S {
        particles: SLIDER,
        plates: FLOOR,
        effects: "(gravity: (0, 0, -9.81))",
        time_step: "Fixed(dt_s: 1e-6)",
        steps: 12000,
        ..S::default()
    };
    let off = S {
        effects: "(gravity: (0, 0, -9.81), rotation: false)",
        ..on
    };
    let w = on.run();
    let (v, om) = (w.state().velocity[0].x, w.state().angular_velocity[0].y);
    // Sliding stops at t = 2 v0 / (7 μ g) ≈ 5 ms < 12 ms; then v = 5/7 v0 = ω R.
    assert!((v - 0.1 * 5.0 / 7.0).abs() < 0.002, "{v}");
    assert!((om * 1e-3 - v).abs() < 0.002 * v, "{om} {v}");
    let w = off.run();
    let v_off = w.state().velocity[0].x;
    // Braked at μ g for 12 ms: 0.1 − 0.41 × 9.81 × 0.012 ≈ 0.0517.
    assert!(
        (v_off - (0.1 - 0.41 * 9.81 * 0.012)).abs() < 0.003,
        "{v_off}"
    );
    assert_eq!(
        w.state().angular_velocity[0],
        dembond::engine::state::Vec3::zeros()
    );
}

/// Rolling without slip: ω_y = v / R.
const ROLLER: &str = r#"(position_m: (0, 0, 1e-3), radius_m: 1e-3, material: "concrete",
    velocity_m_s: (0.1, 0, 0), angular_velocity_rad_s: (0, 100, 0))"#;

#[test]
fn no_rolling_resistance_a_rolling_sphere_keeps_rolling() {
    let on = S {
        particles: ROLLER,
        plates: FLOOR,
        effects: "(gravity: (0, 0, -9.81), rolling_resistance: true)",
        steps: 5000,
        ..S::default()
    };
    let off = S {
        effects: "(gravity: (0, 0, -9.81), rolling_resistance: false)",
        ..on
    };
    let w = off.run();
    assert_eq!(w.counters().rolling, 0);
    let v_off = w.state().velocity[0].x;
    assert!((v_off - 0.1).abs() < 1e-6, "{v_off}");
    let w = on.run();
    assert!(w.counters().rolling > 0);
    let v_on = w.state().velocity[0].x;
    assert!(
        v_on < 0.1 - 1e-3,
        "rolling resistance did not slow it: {v_on}"
    );
}

/// Spinning about the vertical at 100 rad/s on the floor.
const SPINNER: &str = r#"(position_m: (0, 0, 1e-3), radius_m: 1e-3, material: "concrete",
    angular_velocity_rad_s: (0, 0, 100))"#;

#[test]
fn no_twisting_resistance_a_spinning_sphere_keeps_its_spin() {
    let on = S {
        particles: SPINNER,
        plates: FLOOR,
        effects: "(gravity: (0, 0, -9.81), twisting_resistance: true)",
        steps: 5000,
        ..S::default()
    };
    let off = S {
        effects: "(gravity: (0, 0, -9.81), twisting_resistance: false)",
        ..on
    };
    let w = off.run();
    assert_eq!(w.counters().twisting, 0);
    assert_eq!(w.state().angular_velocity[0].z, 100.0);
    let w = on.run();
    assert!(w.counters().twisting > 0);
    assert!(
        w.state().angular_velocity[0].z < 100.0 - 1e-6,
        "{}",
        w.state().angular_velocity[0].z
    );
}

/// Two touching particles moving apart at 0.1 m/s each.
const PULLED_PAIR: &str = r#"
    (position_m: (0, 0, 0), radius_m: 1e-3, material: "concrete", velocity_m_s: (-0.1, 0, 0)),
    (position_m: (2e-3, 0, 0), radius_m: 1e-3, material: "concrete", velocity_m_s: (0.1, 0, 0))"#;

#[test]
fn no_bonds_a_pulled_pair_separates_freely() {
    let on = S {
        particles: PULLED_PAIR,
        bond: "(modulus_pa: 150e9)",
        steps: 2000,
        ..S::default()
    };
    let off = S {
        effects: "(bonds: false)",
        ..on
    };
    let w = off.run();
    assert_eq!(w.counters().bonds, 0);
    assert!(w.bonds().is_empty());
    let d = (w.state().position[1] - w.state().position[0]).norm();
    let expect = 2e-3 + 0.2 * w.state().time_s;
    assert!((d - expect).abs() < 1e-15, "{d} vs {expect}");
    let w = on.run();
    assert_eq!(w.counters().bonds, 2000);
    assert_eq!(w.bonds().len(), 1);
    let d = (w.state().position[1] - w.state().position[0]).norm();
    // The bond holds: the stretch stays below the elastic amplitude v_rel √(m*/k).
    let k = 150e9 / 2e-3 * std::f64::consts::PI * 1e-6;
    let m_star = 0.5 * w.model().mass[0];
    let amp = 0.2 * (m_star / k).sqrt();
    assert!(d - 2e-3 < 1.01 * amp, "{} vs {amp}", d - 2e-3);
}

/// Two bonded particles vibrating: without damping the amplitude stays, with local
/// damping it goes. (Amplitudes rather than energies: leapfrog velocities are half a
/// step off the positions, which makes the sampled energy oscillate by a few %.)
#[test]
fn no_local_damping_a_bonded_pair_keeps_its_amplitude() {
    let off = S {
        particles: PULLED_PAIR,
        bond: "(modulus_pa: 150e9)",
        contact: "None",
        time_step: "Auto(safety: 0.2)",
        effects: "(plates: false)",
        ..S::default()
    };
    let on = S {
        effects: "(plates: false, local_damping: 0.2)",
        ..off
    };
    // Stretch amplitude over the first and the last 1000 of 6000 steps.
    let amplitudes = |s: &S| {
        let sc = s.scene();
        let mut w = build_world(&sc, Path::new(".")).unwrap();
        let (mut first, mut last) = (0.0f64, 0.0f64);
        for k in 0..6000 {
            w.step().unwrap();
            let d = ((w.state().position[1] - w.state().position[0]).norm() - 2e-3).abs();
            if k < 1000 {
                first = first.max(d);
            } else if k >= 5000 {
                last = last.max(d);
            }
        }
        (first, last, *w.counters())
    };
    let (a0, a1, c) = amplitudes(&off);
    assert_eq!(c.local_damping, 0);
    assert!((a1 - a0).abs() < 1e-3 * a0, "{a0} {a1}");
    let (a0, a1, c) = amplitudes(&on);
    assert_eq!(c.local_damping, 2 * 6000);
    assert!(a1 < 0.01 * a0, "{a0} {a1}");
}

#[test]
fn no_viscous_damping_a_free_particle_keeps_its_speed() {
    let p = r#"(position_m: (0, 0, 0), radius_m: 1e-3, material: "concrete", velocity_m_s: (0.1, 0, 0))"#;
    let off = S {
        particles: p,
        time_step: "Fixed(dt_s: 1e-6)",
        ..S::default()
    };
    let on = S {
        effects: "(viscous_damping_per_s: 100)",
        ..off
    };
    let w = off.run();
    assert_eq!(w.counters().viscous_damping, 0);
    assert_eq!(w.state().velocity[0].x, 0.1);
    let w = on.run();
    assert_eq!(w.counters().viscous_damping, 1000);
    // v_N = v_0 (1 − c dt)^N.
    let expect = 0.1 * (1.0f64 - 100.0 * 1e-6).powi(1000);
    assert!((w.state().velocity[0].x - expect).abs() < 1e-12);
}

#[test]
fn no_plates_a_falling_particle_passes_through_the_floor() {
    let p = r#"(position_m: (0, 0, 1.2e-3), radius_m: 1e-3, material: "concrete", velocity_m_s: (0, 0, -0.5))"#;
    let on = S {
        particles: p,
        plates: FLOOR,
        effects: "(gravity: (0, 0, -9.81))",
        steps: 4000,
        ..S::default()
    };
    let off = S {
        effects: "(gravity: (0, 0, -9.81), plates: false)",
        ..on
    };
    let w = off.run();
    assert_eq!(w.counters().plate_contacts, 0);
    let t = w.state().time_s;
    let n = w.state().step as f64;
    let dt = w.dt();
    let expect = 1.2e-3 - 0.5 * t - 9.81 * dt * dt * n * (n + 1.0) / 2.0;
    assert!((w.state().position[0].z - expect).abs() < 1e-12);
    let w = on.run();
    assert!(w.counters().plate_contacts > 0);
    assert!(w.state().velocity[0].z > 0.0, "it bounces off the floor");
}

/// A bonded FCC block on a floor with everything on; each effect off in turn processes
/// zero items in its pass while the others keep working.
#[test]
fn each_effect_off_processes_zero_items() {
    let all = [
        "gravity: (0, 0, -9.81)",
        "rotation: true",
        "orientation: true",
        "friction: true",
        "rolling_resistance: true",
        "twisting_resistance: true",
        "bonds: true",
        "local_damping: 0.2",
        "viscous_damping_per_s: 1",
        "plates: true",
    ];
    let text = |effects: &str| {
        format!(
            "Scene(name: \"block\", materials: {MATERIALS}, \
             particles: [FccBlock(cells: (2, 2, 2), radius_m: 1e-3, material: \"concrete\", velocity_m_s: (0.01, 0, -0.05))], \
             plates: [(name: \"floor\", center_m: (0, 0, -1e-3), half_extents_m: (0.1, 0.1, 1e-3), material: \"steel\")], \
             contact: HertzMindlin(twisting_friction: 0.3), bond: (tensile_strength_pa: 1e5, shear_strength_pa: 1e5), \
             effects: ({effects}), stop: (steps: 300))"
        )
    };
    type Get = fn(&dembond::engine::effects::PassCounters) -> u64;
    let cases: [(&str, &str, Get); 10] = [
        ("gravity", "gravity: None", |c| c.gravity),
        ("rotation", "rotation: false", |c| c.rotation),
        ("orientation", "orientation: false", |c| c.orientation),
        ("friction", "friction: false", |c| c.friction),
        ("rolling", "rolling_resistance: false", |c| c.rolling),
        ("twisting", "twisting_resistance: false", |c| c.twisting),
        ("bonds", "bonds: false", |c| c.bonds),
        ("local damping", "local_damping: None", |c| c.local_damping),
        ("viscous damping", "viscous_damping_per_s: None", |c| {
            c.viscous_damping
        }),
        ("plates", "plates: false", |c| c.plate_contacts),
    ];
    let run = |effects: &str| {
        let sc = parse_scene(&text(effects), "block").unwrap();
        let w = build_world(&sc, Path::new(".")).unwrap();
        *run_world(&sc, w, None).unwrap().world.counters()
    };
    let full = run(&all.join(", "));
    for (name, _, get) in &cases {
        assert!(
            get(&full) > 0,
            "{name} did nothing with everything on: {full:?}"
        );
    }
    for (name, off, get) in &cases {
        // RON refuses a field given twice: replace it in the list.
        let key = off.split(':').next().unwrap();
        // Rotation off takes rolling and twisting resistance (they act through
        // moments) and orientation with it (the combinations are refused).
        let fields: Vec<&str> = all
            .iter()
            .copied()
            .filter(|f| !f.starts_with(key))
            .filter(|f| {
                key != "rotation" || !(f.contains("_resistance") || f.starts_with("orientation"))
            })
            .collect();
        let effects = format!("{}, {off}", fields.join(", "));
        let c = run(&effects);
        assert_eq!(get(&c), 0, "{name} off still processed items: {c:?}");
        assert_eq!(
            c.integrate, full.integrate,
            "{name}: integration always runs"
        );
    }
}

/// Orientation is kept for hosts and outputs only: a bonded block tumbling on a floor
/// with every force on moves the same, bit for bit, with its orientations tracked or
/// not; tracked, they turn (unit quaternions away from the identity).
#[test]
fn orientation_changes_no_motion() {
    let text = |orientation: bool| {
        format!(
            "Scene(name: \"block\", materials: {MATERIALS}, \
             particles: [FccBlock(cells: (2, 2, 2), radius_m: 1e-3, material: \"concrete\", velocity_m_s: (0.01, 0, -0.05))], \
             plates: [(name: \"floor\", center_m: (0, 0, -1e-3), half_extents_m: (0.1, 0.1, 1e-3), material: \"steel\")], \
             contact: HertzMindlin(rolling_friction: 0.1), bond: (tensile_strength_pa: 1e5, shear_strength_pa: 1e5), \
             effects: (gravity: (0, 0, -9.81), rolling_resistance: true, orientation: {orientation}), stop: (steps: 2000))"
        )
    };
    let run = |orientation: bool| {
        let sc = parse_scene(&text(orientation), "block").unwrap();
        let w = build_world(&sc, Path::new(".")).unwrap();
        run_world(&sc, w, None).unwrap().world
    };
    let (on, off) = (run(true), run(false));
    let bits = |v: &[nalgebra::Vector3<f64>]| -> Vec<u64> {
        v.iter()
            .flat_map(|x| x.iter().map(|c| c.to_bits()))
            .collect()
    };
    let (a, b) = (on.state(), off.state());
    assert_eq!(bits(&a.position), bits(&b.position));
    assert_eq!(bits(&a.velocity), bits(&b.velocity));
    assert_eq!(bits(&a.angular_velocity), bits(&b.angular_velocity));
    assert!(
        b.angular_velocity.iter().any(|w| w.norm() > 1e-3),
        "it turns"
    );
    let turned = |q: &nalgebra::UnitQuaternion<f64>| q.angle() > 1e-6;
    assert!(
        a.orientation.iter().any(turned),
        "tracked orientations turn"
    );
    assert!(
        !b.orientation.iter().any(turned),
        "untracked ones stay as built"
    );
    assert!(a.orientation.iter().all(|q| (q.norm() - 1.0).abs() < 1e-12));
}
