//! Parallel-bond breakage thresholds and stiffness against closed forms
//! (model.md §3; thesis Tables 5 and 9).
//!
//! Two particles are bonded at contact; both are kinematic and driven at a slow,
//! constant relative velocity or spin, so the load grows linearly and the load at the
//! failing step is read off the failure log. The increment per step is below 1e-4 of
//! the threshold, so "breaks at X" is checked within 0.1 %.

use dembond::engine::bond::{BondRadiusRule, FailureMode, ParallelBond};
use dembond::engine::contact::ContactModel;
use dembond::engine::effects::Effects;
use dembond::engine::model::Material;
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
use std::f64::consts::PI;

const STEPS_TO_BREAK: f64 = 20_000.0;

fn params(lambda: f64) -> ParallelBond {
    ParallelBond {
        radius_multiplier: lambda,
        ..ParallelBond::default()
    }
}

/// Two kinematic bonded particles of radii `ra` (at the origin) and `rb` (on +x).
fn pair(ra: f64, rb: f64, bond: ParallelBond) -> World {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let mut p = ParticleSpec::new(Vec3::zeros(), ra, m);
    p.fixed = true;
    b.particle(p);
    let mut q = ParticleSpec::new(Vec3::new(ra + rb, 0.0, 0.0), rb, m);
    q.fixed = true;
    b.particle(q);
    b.bond = Some(bond);
    b.law = ContactModel::None;
    b.effects = Effects {
        plates: false,
        ..Effects::default()
    };
    b.time_step = TimeStep::Unchecked(1e-7);
    let w = b.build().unwrap();
    assert_eq!(w.bonds().len(), 1);
    w
}

/// Runs until the bond breaks; returns the failure record.
fn run_to_failure(w: &mut World) -> dembond::engine::bond::BondFailure {
    for _ in 0..(3.0 * STEPS_TO_BREAK) as u64 {
        w.step().unwrap();
        if let Some(f) = w.bonds().broken.first() {
            assert!(w.bonds().is_empty());
            return *f;
        }
    }
    panic!("bond did not break");
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// Cases: λ = 1 and 0.5, equal and unequal radii.
fn cases() -> Vec<(f64, f64, f64)> {
    vec![
        (1e-3, 1e-3, 1.0),
        (1e-3, 1e-3, 0.5),
        (1e-3, 0.6e-3, 1.0),
        (0.6e-3, 1e-3, 0.5),
    ]
}

#[test]
fn pure_tension_breaks_at_sigma_c_times_area() {
    for (ra, rb, lambda) in cases() {
        let bp = params(lambda);
        let rbar = lambda * ra.min(rb);
        let area = PI * rbar * rbar;
        let f_c = bp.tensile_strength_pa * area;
        let k = bp.modulus_pa / (ra + rb) * area;
        let mut w = pair(ra, rb, bp);
        let v = f_c / k / (STEPS_TO_BREAK * w.dt());
        w.state_mut().velocity[1] = Vec3::new(v, 0.0, 0.0);
        let f = run_to_failure(&mut w);
        assert_eq!(f.mode, FailureMode::Tension);
        let f_break = f.sigma_max_pa * area;
        println!(
            "ra {ra} rb {rb} λ {lambda}: tension break at {f_break:.6e} N, σc·A = {f_c:.6e} N"
        );
        assert!(rel(f_break, f_c) < 1e-3);
        // Holds at 0.99 σc·A for many steps.
        let mut w = pair(ra, rb, bp);
        w.state_mut().velocity[1] = Vec3::new(v, 0.0, 0.0);
        let steps = (0.99 * STEPS_TO_BREAK) as u64;
        w.run(steps).unwrap();
        w.state_mut().velocity[1] = Vec3::zeros();
        w.run(10_000).unwrap();
        assert_eq!(w.bonds().len(), 1, "broke below σc·A");
        let fn_now = w.bonds().load(0).normal_force;
        assert!(fn_now > 0.985 * f_c && fn_now < f_c);
    }
}

/// A bond given other strengths (`BondProps::with_strengths`, as the cylinder's end
/// caps do) breaks at the new σ̄c·A in tension and τ̄c·A in shear.
#[test]
fn with_strengths_moves_both_thresholds() {
    let (ra, rb) = (1e-3, 1e-3);
    let bp = params(1.0);
    let area = PI * ra * ra;
    let factor = 2.5;
    let (sigma, tau) = (
        factor * bp.tensile_strength_pa,
        factor * bp.shear_strength_pa,
    );
    let k = bp.modulus_pa / (ra + rb) * area;
    for (axis, f_c, k_dir, mode) in [
        (Vec3::x(), sigma * area, k, FailureMode::Tension),
        (
            Vec3::y(),
            tau * area,
            bp.stiffness_ratio * k,
            FailureMode::Shear,
        ),
    ] {
        let mut w = pair(ra, rb, bp);
        w.set_bond_strengths(0, sigma, tau);
        w.state_mut().velocity[1] = axis * (f_c / k_dir / (STEPS_TO_BREAK * w.dt()));
        let f = run_to_failure(&mut w);
        assert_eq!(f.mode, mode);
        let f_break = match mode {
            FailureMode::Tension => f.sigma_max_pa * area,
            FailureMode::Shear => f.tau_max_pa * area,
        };
        println!("{mode:?}: broke at {f_break:.6e} N, {factor} × strength · A = {f_c:.6e} N");
        assert!(rel(f_break, f_c) < 2e-3, "{f_break} vs {f_c}");
    }
}

#[test]
fn pure_shear_breaks_at_tau_c_times_area() {
    for (ra, rb, lambda) in cases() {
        let bp = params(lambda);
        let rbar = lambda * ra.min(rb);
        let area = PI * rbar * rbar;
        let f_c = bp.shear_strength_pa * area;
        let ks = bp.stiffness_ratio * bp.modulus_pa / (ra + rb) * area;
        let mut w = pair(ra, rb, bp);
        let v = f_c / ks / (STEPS_TO_BREAK * w.dt());
        w.state_mut().velocity[1] = Vec3::new(0.0, v, 0.0);
        let f = run_to_failure(&mut w);
        assert_eq!(f.mode, FailureMode::Shear);
        let f_break = f.tau_max_pa * area;
        println!("ra {ra} rb {rb} λ {lambda}: shear break at {f_break:.6e} N, τc·A = {f_c:.6e} N");
        assert!(rel(f_break, f_c) < 1e-3);
    }
}

/// Spins the particles about `axis` in opposite senses at rates chosen so that the
/// contact point does not slide (ω_a r_a = ω_b r_b), giving a pure relative rotation.
fn spin(w: &mut World, ra: f64, rb: f64, axis: Vec3, rate: f64) {
    // Relative rotation rate ω_b − ω_a = rate, with ω_a r_a + ω_b r_b = 0 for bending.
    let wa = -rate * rb / (ra + rb);
    let wb = rate * ra / (ra + rb);
    w.state_mut().angular_velocity[0] = axis * wa;
    w.state_mut().angular_velocity[1] = axis * wb;
}

#[test]
fn pure_bending_breaks_at_sigma_c_i_over_r() {
    for (ra, rb, lambda) in cases() {
        let bp = params(lambda);
        let rbar = lambda * ra.min(rb);
        let inertia = PI * rbar.powi(4) / 4.0;
        let m_c = bp.tensile_strength_pa * inertia / rbar;
        let kb = bp.modulus_pa / (ra + rb) * inertia;
        let mut w = pair(ra, rb, bp);
        let rate = m_c / kb / (STEPS_TO_BREAK * w.dt());
        spin(&mut w, ra, rb, Vec3::y(), rate);
        let f = run_to_failure(&mut w);
        assert_eq!(f.mode, FailureMode::Tension);
        let m_break = f.sigma_max_pa * inertia / rbar;
        println!(
            "ra {ra} rb {rb} λ {lambda}: bending break at {m_break:.6e} N·m, σc·I/R̄ = {m_c:.6e}"
        );
        assert!(rel(m_break, m_c) < 1e-3);
    }
}

#[test]
fn pure_twist_breaks_at_tau_c_j_over_r() {
    for (ra, rb, lambda) in cases() {
        let bp = params(lambda);
        let rbar = lambda * ra.min(rb);
        let polar = PI * rbar.powi(4) / 2.0;
        let m_c = bp.shear_strength_pa * polar / rbar;
        let kt = bp.stiffness_ratio * bp.modulus_pa / (ra + rb) * polar;
        let mut w = pair(ra, rb, bp);
        let rate = m_c / kt / (STEPS_TO_BREAK * w.dt());
        w.state_mut().angular_velocity[0] = Vec3::x() * (-0.5 * rate);
        w.state_mut().angular_velocity[1] = Vec3::x() * (0.5 * rate);
        let f = run_to_failure(&mut w);
        assert_eq!(f.mode, FailureMode::Shear);
        let m_break = f.tau_max_pa * polar / rbar;
        println!(
            "ra {ra} rb {rb} λ {lambda}: twist break at {m_break:.6e} N·m, τc·J/R̄ = {m_c:.6e}"
        );
        assert!(rel(m_break, m_c) < 1e-3);
    }
}

#[test]
fn tension_with_bending_breaks_where_eq_21_predicts() {
    for (ra, rb, lambda) in cases() {
        let bp = params(lambda);
        let rbar = lambda * ra.min(rb);
        let area = PI * rbar * rbar;
        let inertia = PI * rbar.powi(4) / 4.0;
        let kn = bp.modulus_pa / (ra + rb);
        let mut w = pair(ra, rb, bp);
        let dt = w.dt();
        // Tension rate and bending rate each reaching σc alone in 2 × STEPS_TO_BREAK.
        let t_alone = 2.0 * STEPS_TO_BREAK * dt;
        let v = bp.tensile_strength_pa / kn / t_alone;
        let rate = bp.tensile_strength_pa / (kn * rbar) / t_alone;
        w.state_mut().velocity[1] = Vec3::new(v, 0.0, 0.0);
        spin(&mut w, ra, rb, Vec3::y(), rate);
        let f = run_to_failure(&mut w);
        assert_eq!(f.mode, FailureMode::Tension);
        // σ(t) = kn v t + kn rate t R̄ (eq. 21: F/A + M R̄ / I) = σc at t = t_alone / 2.
        let t_pred = bp.tensile_strength_pa / (kn * v + kn * rate * rbar);
        println!(
            "ra {ra} rb {rb} λ {lambda}: combined break at t = {:.6e} s, eq. 21 predicts {t_pred:.6e} s",
            f.time_s
        );
        assert!(rel(f.time_s, t_pred) < 1e-3);
        let _ = (area, inertia);
    }
}

#[test]
fn radius_rules_give_the_documented_bond_radius() {
    let (a, b) = (1e-3, 0.5e-3);
    assert_eq!(BondRadiusRule::Min.radius(a, b, 1.0), 0.5e-3);
    assert_eq!(BondRadiusRule::ArithmeticMean.radius(a, b, 1.0), 0.75e-3);
    assert!((BondRadiusRule::HarmonicMean.radius(a, b, 1.0) - 2.0 * a * b / (a + b)).abs() < 1e-18);
    assert_eq!(BondRadiusRule::User(0.2e-3).radius(a, b, 0.5), 0.1e-3);
    // The rule reaches the bond's area and strength.
    let bp = ParallelBond {
        radius_rule: BondRadiusRule::ArithmeticMean,
        ..ParallelBond::default()
    };
    let p = bp.props(a, b, a + b);
    assert!((p.area - PI * 0.75e-3f64.powi(2)).abs() < 1e-15);
}

/// Thesis Table 5: axial displacement of particle 2 (mm) under 1.5–3.0 kN for
/// G_b = 100, 150, 200 GPa, radius 1 mm. The load is applied as a body force on
/// particle 2 (gravity, particle 1 fixed) and the pair settles with local damping.
#[test]
fn thesis_table_5_axial_displacement() {
    let thesis = [
        (100e9, [0.00955, 0.0127, 0.0159, 0.0191]),
        (150e9, [0.00637, 0.00849, 0.0106, 0.0127]),
        (200e9, [0.00477, 0.00637, 0.00796, 0.00955]),
    ];
    let forces = [1.5e3, 2.0e3, 2.5e3, 3.0e3];
    let r = 1e-3;
    let area = PI * r * r;
    println!("G_b (GPa) | F (kN) | ours (mm) | closed form (mm) | thesis (mm)");
    for (gb, row) in thesis {
        for (f, t) in forces.iter().zip(row) {
            let mut b = WorldBuilder::new();
            let m = b.material(Material::THESIS_CONCRETE);
            let mut p = ParticleSpec::new(Vec3::zeros(), r, m);
            p.fixed = true;
            b.particle(p);
            b.particle(ParticleSpec::new(Vec3::new(2.0 * r, 0.0, 0.0), r, m));
            b.bond = Some(ParallelBond {
                modulus_pa: gb,
                tensile_strength_pa: 1e12,
                shear_strength_pa: 1e12,
                ..ParallelBond::default()
            });
            b.law = ContactModel::None;
            let mass = Material::THESIS_CONCRETE.density_kg_m3 * 4.0 / 3.0 * PI * r.powi(3);
            b.effects = Effects {
                gravity: Some([f / mass, 0.0, 0.0]),
                local_damping: Some(0.7),
                plates: false,
                ..Effects::default()
            };
            let mut w = b.build().unwrap();
            w.run(4000).unwrap();
            let ours_mm = (w.state().position[1].x - 2.0 * r) * 1e3;
            let closed_mm = f * 2.0 * r / (gb * area) * 1e3;
            println!(
                "{:.0} | {:.1} | {ours_mm:.5} | {closed_mm:.5} | {t}",
                gb / 1e9,
                f / 1e3
            );
            assert!(rel(ours_mm, closed_mm) < 0.005, "{ours_mm} vs {closed_mm}");
            // The thesis's own values (read at LS-DYNA's precision) within 1 %.
            assert!(rel(ours_mm, t) < 0.01, "{ours_mm} vs thesis {t}");
        }
    }
}

/// Thesis Table 9: force at failure for σ̄c = 0.25–1.25 GPa (radius 1 mm, G_b 150 GPa).
/// LS-DYNA read these at discrete load levels (0.9, 1.6, 2.4, 3.20, 3.95 kN); the exact
/// answer is σ̄c π R̄².
#[test]
fn thesis_table_9_force_at_failure() {
    let thesis_kn = [0.9, 1.6, 2.4, 3.20, 3.95];
    let r = 1e-3;
    let area = PI * r * r;
    println!("σc (GPa) | ours (kN) | σc·πR̄² (kN) | thesis (kN)");
    for (k, t) in thesis_kn.iter().enumerate() {
        let sc = 0.25e9 * (k + 1) as f64;
        let bp = ParallelBond {
            modulus_pa: 150e9,
            tensile_strength_pa: sc,
            shear_strength_pa: 10.0 * sc,
            ..ParallelBond::default()
        };
        let mut w = pair(r, r, bp);
        let kn = 150e9 / (2.0 * r) * area;
        let v = sc * area / kn / (STEPS_TO_BREAK * w.dt());
        w.state_mut().velocity[1] = Vec3::new(v, 0.0, 0.0);
        let f = run_to_failure(&mut w);
        let ours = f.sigma_max_pa * area / 1e3;
        let exact = sc * area / 1e3;
        println!("{:.2} | {ours:.4} | {exact:.4} | {t}", sc / 1e9);
        assert!(rel(ours, exact) < 1e-3);
        // LS-DYNA's discrete load levels bracket the exact value within 15 %.
        assert!(rel(*t, exact) < 0.15);
    }
}
