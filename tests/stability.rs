//! Hard cases stay numerically stable (issue 6).
//!
//! Each test drives the engine into a regime where an explicit DEM code usually goes
//! wrong (a step near the stability limit, a fast impact, a wide size range, a block
//! breaking at once, a long static run, rolling to rest, fast rigid spin, NaN input)
//! and asserts bounded energy and finite state against closed forms with stated
//! tolerances.
//!
//! The worlds are small, so every test runs in a one-thread rayon pool: the passes
//! then run inline on the calling thread instead of waking the global pool for a few
//! particles every step (same results, several times faster here).

use dembond::DembondError;
use dembond::engine::bond::{FailureMode, ParallelBond};
use dembond::engine::contact::hertz_mindlin::elastic_impact;
use dembond::engine::contact::{ContactModel, HertzMindlin};
use dembond::engine::effects::Effects;
use dembond::engine::model::{Material, effective_young_modulus};
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::sanity::Allow;
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
use dembond::pack::lattice::{SplitMix64, fcc_block};
use std::f64::consts::PI;

/// Runs `f` in a one-thread rayon pool (see the module docs).
fn serial<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(f)
}

fn rand_vec(rng: &mut SplitMix64) -> Vec3 {
    Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn unbreakable() -> ParallelBond {
    ParallelBond {
        tensile_strength_pa: 1e300,
        shear_strength_pa: 1e300,
        ..ParallelBond::default()
    }
}

// ---------------------------------------------------------------------------------
// Time step near and above the critical one: a stiff bonded chain.
// ---------------------------------------------------------------------------------

const CHAIN: usize = 20;
const R: f64 = 1e-3;
/// Scale of the random initial velocities (m/s): small, so the chain stays linear.
const V0: f64 = 1e-3;

/// 20 touching particles on the x axis, bonded (unbreakable), no contact law, random
/// velocities and spins so every mode of the chain is excited.
fn chain(time_step: TimeStep) -> dembond::Result<World> {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let mut rng = SplitMix64(42);
    for k in 0..CHAIN {
        let mut p = ParticleSpec::new(Vec3::new(2.0 * R * k as f64, 0.0, 0.0), R, m);
        p.velocity = rand_vec(&mut rng) * V0;
        p.angular_velocity = rand_vec(&mut rng) * (V0 / R);
        b.particle(p);
    }
    b.bond = Some(unbreakable());
    b.law = ContactModel::None;
    b.effects = Effects {
        plates: false,
        ..Effects::default()
    };
    b.time_step = time_step;
    let w = b.build()?;
    assert_eq!(w.bonds().len(), CHAIN - 1);
    Ok(w)
}

/// The chain's Gershgorin critical step (s).
fn chain_critical() -> f64 {
    chain(TimeStep::default()).unwrap().critical().critical_s
}

fn velocities(w: &World) -> (Vec<Vec3>, Vec<Vec3>) {
    (
        w.state().velocity.clone(),
        w.state().angular_velocity.clone(),
    )
}

/// The energy leapfrog conserves exactly for linear springs: after step k the state
/// holds v(k+½) and the bond loads of x(k); with v(k−½) from before the step,
/// H = Σ ½ m v(k−½)·v(k+½) + ½ I ω(k−½)·ω(k+½) + U(x(k)).
fn leapfrog_energy(w: &World, prev: &(Vec<Vec3>, Vec<Vec3>)) -> f64 {
    let s = &w.state();
    let m = &w.model();
    let mut e = w.energies().bond_strain_j;
    for k in 0..w.len() {
        e += 0.5 * m.mass[k] * prev.0[k].dot(&s.velocity[k])
            + 0.5 * m.inertia[k] * prev.1[k].dot(&s.angular_velocity[k]);
    }
    e
}

/// Whether the chain blows up within `steps` at `ratio` × the Gershgorin step: a
/// non-finite state or a speed 10⁴ × the largest initial one. Below the limit the
/// amplitude of the fastest mode stays within 1/√(1 − (ω dt / 2)²) of its start
/// (≈ 700 at 10⁻⁶ below the limit); above it grows by ≈ e^{√(8ε)} per step, more than
/// e⁵⁰ in 20 000 steps at ε = 10⁻⁶ above.
fn chain_blows_up(ratio: f64, steps: u64) -> bool {
    let crit = chain_critical();
    let mut w = chain(TimeStep::Unchecked(ratio * crit)).unwrap();
    // The blow-up criterion is this function's: the energy check counts the half-step
    // kinetic energy, which the fastest mode inflates by 1/(1 − (ω dt/2)²) just below
    // the limit (20× at 0.975 of it), and would stop a stable run.
    w.set_sanity(dembond::engine::sanity::Sanity {
        allow: vec![Allow::FastParticles, Allow::EnergyGrowth],
        ..Default::default()
    })
    .unwrap();
    let v_max0 = w
        .state()
        .velocity
        .iter()
        .map(|v| v.norm())
        .fold(0.0, f64::max);
    for _ in 0..steps {
        if w.step().is_err() {
            return true;
        }
        let v_max = w
            .state()
            .velocity
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max);
        if v_max > 1e4 * v_max0 {
            return true;
        }
    }
    false
}

#[test]
fn chain_at_09_critical_is_stable_for_1e5_steps() {
    serial(|| {
        let crit = chain_critical();
        let mut w = chain(TimeStep::Auto { safety: 0.9 }).unwrap();
        assert!(rel(w.dt(), 0.9 * crit) < 1e-15);
        let mut prev = velocities(&w);
        w.step().unwrap();
        let h0 = leapfrog_energy(&w, &prev);
        let e0 = w.energies().kinetic_j() + w.energies().bond_strain_j;
        let (mut h_err, mut e_max, mut e_min) = (0.0f64, e0, e0);
        for _ in 0..100_000 {
            prev = velocities(&w);
            w.step().unwrap();
            h_err = h_err.max(rel(leapfrog_energy(&w, &prev), h0));
            let e = w.energies().kinetic_j() + w.energies().bond_strain_j;
            e_max = e_max.max(e);
            e_min = e_min.min(e);
        }
        let finite = w
            .state()
            .position
            .iter()
            .chain(&w.state().velocity)
            .chain(&w.state().angular_velocity)
            .all(|v| v.iter().all(|c| c.is_finite()));
        println!(
            "chain at 0.9 × critical ({:.4e} s): leapfrog energy error {h_err:.3e}; \
             ½mv² + U between {:.3} and {:.3} × its start",
            w.dt(),
            e_min / e0,
            e_max / e0
        );
        assert!(finite);
        // Leapfrog's own energy is conserved to round-off and the chain's (tiny)
        // geometric nonlinearity.
        assert!(h_err < 5e-6, "leapfrog energy error {h_err}");
        // ½mv² + U with half-step velocities oscillates about it but stays bounded
        // (measured: 0.90 to 1.39 × its start; leapfrog energy error 5.8e-7).
        assert!(e_max < 3.0 * e0 && e_min > e0 / 3.0);
    });
}

#[test]
fn chain_above_critical_is_refused_with_both_numbers() {
    let crit = chain_critical();
    let asked = 1.1 * crit;
    let err = chain(TimeStep::Fixed(asked)).err().expect("refused");
    let msg = err.to_string();
    println!("{msg}");
    match err {
        DembondError::TimeStepTooLarge {
            requested_s,
            critical_s,
            particle,
            ..
        } => {
            assert_eq!(requested_s, asked);
            assert_eq!(critical_s, crit);
            assert!(particle < CHAIN);
        }
        other => panic!("wrong error {other:?}"),
    }
    assert!(msg.contains(&format!("{asked:e}")), "{msg}");
    assert!(msg.contains(&format!("{crit:e}")), "{msg}");
    // The same on a built world: refused and nothing changes.
    let mut w = chain(TimeStep::default()).unwrap();
    let dt = w.dt();
    assert!(matches!(
        w.set_time_step(TimeStep::Fixed(asked)),
        Err(DembondError::TimeStepTooLarge { .. })
    ));
    assert_eq!(w.dt(), dt);
    assert_eq!(w.state().step, 0);
    // Exactly the critical step is accepted.
    assert!(chain(TimeStep::Fixed(crit)).is_ok());
}

#[test]
fn chain_forced_at_3x_critical_fails_as_non_finite() {
    serial(|| {
        let crit = chain_critical();
        // By default the sanity checks name the blow-up within a few steps, long
        // before anything overflows (the fast-particle or the energy check).
        let mut w = chain(TimeStep::Unchecked(3.0 * crit)).unwrap();
        let mut err = None;
        for _ in 0..100_000 {
            if let Err(e) = w.step() {
                err = Some(e);
                break;
            }
        }
        match err.expect("a blow-up at 3 × critical") {
            DembondError::PhysicsCheck { check, step, .. } => {
                assert!(["fast_particles", "energy_growth"].contains(&check));
                assert!(step < 20, "{check} at step {step}");
            }
            other => panic!("wrong error {other:?}"),
        }
        // With both checks turned off the blow-up runs on to a non-finite value.
        let mut w = chain(TimeStep::Unchecked(3.0 * crit)).unwrap();
        w.set_sanity(dembond::engine::sanity::Sanity {
            allow: vec![Allow::FastParticles, Allow::EnergyGrowth],
            ..Default::default()
        })
        .unwrap();
        let mut err = None;
        for _ in 0..100_000 {
            if let Err(e) = w.step() {
                err = Some(e);
                break;
            }
        }
        let err = err.expect("a blow-up at 3 × critical");
        println!("{err}");
        match &err {
            DembondError::NonFinite {
                quantity,
                particle,
                step,
                time_s,
                value,
            } => {
                assert!(*particle < CHAIN);
                assert_eq!(*step, w.state().step);
                assert!(rel(*time_s, *step as f64 * w.dt()) < 1e-9);
                // Either a value overflowed, or positions grew past 1e154 m so the
                // displacement since the last pair rebuild overflows when squared.
                if *quantity == "squared displacement" {
                    assert!(w.state().position[*particle].norm() > 1e150, "{value}");
                } else {
                    assert!(
                        [
                            "position",
                            "velocity",
                            "angular velocity",
                            "force",
                            "torque"
                        ]
                        .contains(quantity)
                    );
                    assert!(value.contains("NaN") || value.contains("inf"), "{value}");
                }
                // From 1e-10 m of motion to overflow in a few steps (measured: 13, as
                // "squared displacement" of particle 0, positions ~1e158 m).
                assert!(*step < 100, "took {step} steps");
            }
            other => panic!("wrong error {other:?}"),
        }
        // The overflowing bond loads were not logged as failures (which would zero
        // their forces and hide the blow-up behind finite runaway particles).
        assert!(
            w.bonds().broken.is_empty(),
            "{:?}",
            w.bonds().broken.first()
        );
        // The world does not carry on silently: the next step fails too.
        assert!(w.step().is_err());
    });
}

/// The operator estimate against the true limit of the chain (bisection on the ratio
/// dt / estimate, 20 000 steps per try, to 2 × 10⁻⁴), and the Gershgorin bound below
/// both.
///
/// Measured: the chain of 20 is stable up to RATIO × the operator estimate (Lanczos),
/// whose Gershgorin bound is GERSH × lower.
#[test]
fn chain_true_stability_limit_by_bisection() {
    serial(|| {
        let c = chain(TimeStep::default()).unwrap().critical().clone();
        let (mut lo, mut hi) = (0.9f64, 1.2f64);
        assert!(!chain_blows_up(lo, 20_000), "unstable below the estimate");
        assert!(chain_blows_up(hi, 20_000));
        while hi - lo > 2e-4 {
            let mid = 0.5 * (lo + hi);
            if chain_blows_up(mid, 20_000) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        let gersh = c.critical_s / c.gershgorin_s;
        println!(
            "chain of {CHAIN}: true stability limit {:.5} × the operator estimate ({:.5e} s, {}); \
             the Gershgorin bound ({:.5e} s) is {gersh:.4} × below it",
            0.5 * (lo + hi),
            c.critical_s,
            c.limit,
            c.gershgorin_s,
        );
        assert!(lo > 0.999 && hi < 1.002, "limit {lo}..{hi} × the estimate");
        assert!(gersh > 1.3 && gersh < 1.8, "Gershgorin {gersh} × below");
    });
}

// ---------------------------------------------------------------------------------
// A fast head-on impact: the overlap reaches 10 % of the radius in a few steps.
// ---------------------------------------------------------------------------------

fn hertz(e: f64) -> ContactModel {
    ContactModel::HertzMindlin(HertzMindlin {
        restitution: e,
        friction: 0.0,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    })
}

/// Relative speed (m/s) at which two equal concrete spheres of radius R reach a
/// largest elastic overlap of `frac` × R (inverse of Hertz's δ_max).
fn speed_for_overlap(frac: f64) -> f64 {
    let c = Material::THESIS_CONCRETE;
    let mass = c.density_kg_m3 * 4.0 / 3.0 * PI * R.powi(3);
    let (r_star, m_star, e_star) = (R / 2.0, mass / 2.0, effective_young_modulus(&c, &c));
    // δ_max = (15 m* v² / (16 E* √R*))^{2/5}
    ((frac * R).powf(2.5) * 16.0 * e_star * r_star.sqrt() / (15.0 * m_star)).sqrt()
}

struct FastImpact {
    peak_force: f64,
    max_overlap: f64,
    restitution: f64,
    contact_steps: u64,
    approach_steps: u64,
    rebuilds: u64,
    dt: f64,
    crossed_centres: bool,
}

/// Two spheres 2 R apart (gap) closing at `v` with a skin of `skin` × R.
fn fast_impact(e: f64, v: f64, skin: f64, safety: f64) -> FastImpact {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let mut p = ParticleSpec::new(Vec3::new(-2.0 * R, 0.0, 0.0), R, m);
    p.velocity = Vec3::new(0.5 * v, 0.0, 0.0);
    b.particle(p);
    let mut q = ParticleSpec::new(Vec3::new(2.0 * R, 0.0, 0.0), R, m);
    q.velocity = Vec3::new(-0.5 * v, 0.0, 0.0);
    b.particle(q);
    b.law = hertz(e);
    b.effects = Effects {
        friction: false,
        bonds: false,
        plates: false,
        ..Effects::default()
    };
    b.skin_m = Some(skin * R);
    b.time_step = TimeStep::Auto { safety };
    let mut w = b.build().unwrap();
    let mut out = FastImpact {
        peak_force: 0.0,
        max_overlap: 0.0,
        restitution: 0.0,
        contact_steps: 0,
        approach_steps: 0,
        rebuilds: 0,
        dt: w.dt(),
        crossed_centres: false,
    };
    let mut touched = false;
    for _ in 0..100_000 {
        w.step().unwrap();
        let f = w.state().force[1].norm();
        let d = w.state().position[1].x - w.state().position[0].x;
        out.crossed_centres |= d <= 0.0;
        out.peak_force = out.peak_force.max(f);
        out.max_overlap = out.max_overlap.max(2.0 * R - d);
        if f > 0.0 {
            touched = true;
            out.contact_steps += 1;
        } else if touched {
            break;
        } else {
            out.approach_steps += 1;
        }
    }
    out.rebuilds = w.counters().pair_rebuilds;
    out.restitution = (w.state().velocity[1].x - w.state().velocity[0].x) / v;
    out
}

#[test]
fn fast_impact_is_caught_through_a_thin_skin_and_rebounds_at_e() {
    serial(|| {
        let c = Material::THESIS_CONCRETE;
        let mass = c.density_kg_m3 * 4.0 / 3.0 * PI * R.powi(3);
        let v = speed_for_overlap(0.1);
        let (dmax, fmax, tc) =
            elastic_impact(R / 2.0, mass / 2.0, effective_young_modulus(&c, &c), v);
        assert!(rel(dmax, 0.1 * R) < 1e-12);
        // Elastic, at the default step, skin 1 % of R: the pair closes by several
        // skins per step, so the list must be rebuilt every step of the approach.
        let el = fast_impact(1.0, v, 0.01, 0.5);
        println!(
            "v = {v:.2} m/s, dt {:.3e} s, contact {} steps (Hertz t_c = {:.2} dt), approach \
             {} steps of {:.1} skins each, {} rebuilds; peak force {:.4e} N (Hertz {fmax:.4e}), \
             overlap {:.4} R (Hertz 0.1), e = {:.4}",
            el.dt,
            el.contact_steps,
            tc / el.dt,
            el.approach_steps,
            v * el.dt / (0.01 * R),
            el.rebuilds,
            el.peak_force,
            el.max_overlap / R,
            el.restitution
        );
        assert!(!el.crossed_centres);
        // (4.8 skins per step since the build-time step covers the contact the pair
        // may form; 5.3 with Rayleigh's alone.)
        assert!(v * el.dt > 4.0 * 0.01 * R, "not a fast impact");
        assert!(el.rebuilds >= el.approach_steps);
        assert!(el.contact_steps >= 3);
        // Coarse (t_c ≈ 6–7 dt) but right: sampled peak force and overlap within 10 %
        // of Hertz, elastic rebound within 1 %.
        assert!(
            rel(el.peak_force, fmax) < 0.1,
            "peak force {}",
            el.peak_force
        );
        assert!(rel(el.max_overlap, dmax) < 0.1);
        assert!(rel(el.restitution, 1.0) < 0.01);
        // Damped (e = 0.5): the rebound follows the exact Hertz restitution mapping,
        // within 5 % at the default step (3 steps in contact; measured 0.483) and 2 %
        // at a tenth of the critical step (20 steps; measured 0.492: the dashpot
        // sees the half-step velocity, a first-order lag).
        for (safety, tol) in [(0.5, 0.05), (0.1, 0.02)] {
            let d = fast_impact(0.5, v, 0.01, safety);
            println!(
                "e = 0.5 at {safety} × critical: measured {:.4} ({} contact steps)",
                d.restitution, d.contact_steps
            );
            assert!(!d.crossed_centres);
            assert!(rel(d.restitution, 0.5) < tol, "e = {}", d.restitution);
        }
    });
}

// ---------------------------------------------------------------------------------
// A polydisperse packing (radius ratio 10) settling under gravity in a box.
// ---------------------------------------------------------------------------------

/// Rayleigh time step of a concrete sphere of radius r (s).
fn rayleigh(r: f64) -> f64 {
    let c = Material::THESIS_CONCRETE;
    PI * r * (c.density_kg_m3 / c.shear_modulus_pa()).sqrt() / (0.1631 * c.poisson_ratio + 0.8766)
}

#[test]
fn polydisperse_packing_settles_at_the_small_particles_step() {
    serial(|| {
        let (r_max, r_min) = (1e-3f64, 1e-4f64);
        let a = 2.1 * r_max;
        let (nx, nz) = (3usize, 6usize);
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let steel = b.material(Material::STEEL);
        let mut rng = SplitMix64(3);
        // Horizontal jitter (±0.04 r_max, within the lattice's room), so that the
        // columns do not fall straight onto each other.
        let jitter = |rng: &mut SplitMix64| {
            Vec3::new(rng.symmetric(), rng.symmetric(), 0.0) * (0.04 * r_max)
        };
        // Large sites on a loose cubic lattice, radii uniform in [r_max / 2, r_max]
        // (the first two sites r_max and r_min exactly); spheres of r_min at the cube
        // centres.
        for k in 0..nz {
            for j in 0..nx {
                for i in 0..nx {
                    let n = b.particles.len();
                    let r = match n {
                        0 => r_max,
                        1 => r_min,
                        _ => r_max * (0.75 + 0.25 * rng.symmetric()),
                    };
                    let c = Vec3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5) * a
                        + jitter(&mut rng);
                    b.particle(ParticleSpec::new(c, r, m));
                }
            }
        }
        for k in 0..nz - 1 {
            for j in 0..nx - 1 {
                for i in 0..nx - 1 {
                    let c = Vec3::new(i as f64 + 1.0, j as f64 + 1.0, k as f64 + 1.0) * a
                        + jitter(&mut rng);
                    b.particle(ParticleSpec::new(c, r_min, m));
                }
            }
        }
        let n = b.particles.len();
        let l = nx as f64 * a;
        let h = 2.0 * l;
        let t = 1e-3;
        // Floor and four walls, all fixed.
        for (name, c, he) in [
            ("floor", Vec3::new(l / 2.0, l / 2.0, -t), Vec3::new(l, l, t)),
            ("x-", Vec3::new(-t, l / 2.0, h / 2.0), Vec3::new(t, l, h)),
            ("x+", Vec3::new(l + t, l / 2.0, h / 2.0), Vec3::new(t, l, h)),
            ("y-", Vec3::new(l / 2.0, -t, h / 2.0), Vec3::new(l, t, h)),
            ("y+", Vec3::new(l / 2.0, l + t, h / 2.0), Vec3::new(l, t, h)),
        ] {
            b.plate(Plate::new(name, c, he, PlateMotion::Fixed, steel));
        }
        b.law = ContactModel::HertzMindlin(HertzMindlin {
            restitution: 0.5,
            ..HertzMindlin::default()
        });
        b.effects = Effects {
            gravity: Some([0.0, 0.0, -9.81]),
            rolling_resistance: true,
            bonds: false,
            // The thesis's α, as a deposition would use it.
            local_damping: Some(0.2),
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        let smallest = w
            .model()
            .radius
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let largest = w.model().radius.iter().copied().fold(0.0, f64::max);
        assert_eq!(largest / smallest, 10.0);
        // The step is set by the smallest spheres: at most the default safety × their
        // Rayleigh step, and the limiting particle is one of them.
        assert!(w.dt() <= dembond::engine::world::DEFAULT_SAFETY * rayleigh(r_min) * (1.0 + 1e-12));
        assert_eq!(w.model().radius[w.critical().particle], r_min);
        let steps_per_ms = (1e-3 / w.dt()) as u64;
        let mut ke_max = 0.0f64;
        let mut ke_at = Vec::new();
        // Mechanical energy KE + gravity + contact springs, sampled every ms: with
        // restitution damping, friction and local damping it can only fall; a rise is
        // energy made by the integrator.
        let mechanical = |w: &World| {
            let e = w.energies();
            e.kinetic_j() + e.gravity_potential_j + e.contact_strain_j
        };
        let (mut lowest, mut rise) = (mechanical(&w), 0.0f64);
        for ms in 1..=120 {
            for _ in 0..steps_per_ms {
                w.step().unwrap();
                ke_max = ke_max.max(w.energies().kinetic_j());
            }
            ke_at.push((ms, w.energies().kinetic_j()));
            let e = mechanical(&w);
            rise = rise.max(e - lowest);
            lowest = lowest.min(e);
        }
        // Largest overlap of a pair with a small sphere, relative to the small radius.
        let mut small_overlap = 0.0f64;
        for &[i, j] in &w.contacts().pairs {
            let (i, j) = (i as usize, j as usize);
            let d = (w.state().position[j] - w.state().position[i]).norm();
            let rmin = w.model().radius[i].min(w.model().radius[j]);
            small_overlap =
                small_overlap.max((w.model().radius[i] + w.model().radius[j] - d) / rmin);
        }
        let crit_now = w.critical_time_step();
        let finite = w
            .state()
            .position
            .iter()
            .chain(&w.state().velocity)
            .all(|v| v.iter().all(|c| c.is_finite()));
        let inside = w
            .state()
            .position
            .iter()
            .zip(&w.model().radius)
            .all(|(x, r)| x.x > 0.0 && x.x < l && x.y > 0.0 && x.y < l && x.z > 0.5 * r);
        println!(
            "{n} spheres, radius ratio 10, dt {:.3e} s (Rayleigh of the smallest {:.3e} s); \
             critical now {:.3e} s ({}); largest overlap {:.2e} × smaller radius; \
             mechanical energy rise {rise:.2e} J; KE max {ke_max:.3e} J, by ms: {:?}",
            w.dt(),
            rayleigh(r_min),
            crit_now.critical_s,
            crit_now.limit,
            small_overlap,
            ke_at
                .iter()
                .filter(|(ms, _)| ms % 10 == 0)
                .map(|(ms, e)| format!("{ms}: {e:.2e}"))
                .collect::<Vec<_>>()
        );
        assert!(finite && inside);
        assert!(small_overlap < 0.05);
        assert!(rise < 1e-3 * ke_max, "mechanical energy rose by {rise} J");
        // Settled: the last 20 ms hold below 5 % of the peak KE and it ends below 1 %
        // (measured: 0.3–1.4 % over the last 20 ms, 0.3 % at the end; the settling is
        // chaotic, and a round-off change moves the small rearrangements that keep
        // the energy from falling monotonically).
        let ke_end = ke_at[100..].iter().map(|(_, e)| *e).fold(0.0, f64::max);
        assert!(ke_end < 5e-2 * ke_max, "KE {ke_end} of max {ke_max}");
        let ke_last = ke_at.last().unwrap().1;
        assert!(
            ke_last < 1e-2 * ke_max,
            "final KE {ke_last} of max {ke_max}"
        );
        // The step taken at build covers the contacts that formed since: the build
        // took the stiffest contact each particle may form (a small sphere with one
        // like it, or with a steel wall), and the checks at every rebuild found no
        // critical step below the step in use (measured: dt 9.26e-8 s, critical of
        // the settled packing 1.06e-7 s). Before the operator estimate the step came
        // from Rayleigh's bound alone, which covers neither, and the bound of the
        // settled packing fell to 0.7–1.0 × the step in use.
        assert!(w.dt() <= crit_now.critical_s, "{}", crit_now.limit);
        assert!(w.warnings().is_empty(), "{:?}", w.warnings());
    });
}

// ---------------------------------------------------------------------------------
// Every bond of a block breaking in the same step.
// ---------------------------------------------------------------------------------

#[test]
fn every_bond_of_a_block_breaks_in_one_step_and_forces_vanish() {
    serial(|| {
        let r = 0.5e-3;
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let xs = fcc_block(3, 3, 3, r);
        let centre = xs.iter().sum::<Vec3>() / xs.len() as f64;
        // A uniform expansion v = ε̇ (x − c) at ε̇ = 10³ /s (corners at ~2 m/s): every
        // bond stretches at the same rate ε̇ d₀ and none shears.
        let rate = 1e3;
        for x in &xs {
            let mut p = ParticleSpec::new(*x, r, m);
            p.velocity = (x - centre) * rate;
            b.particle(p);
        }
        // Tensile strength 0.1 MPa: breaks at an elongation σ̄c L / G_b = 3e-10 m,
        // below one step's ε̇ d₀ dt (≈ 1e-8 m), so every bond fails at the first step
        // that sees it stretched.
        b.bond = Some(ParallelBond {
            tensile_strength_pa: 0.1e6,
            ..ParallelBond::default()
        });
        b.law = ContactModel::default();
        b.effects = Effects {
            plates: false,
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        let n_bonds = w.bonds().len();
        let v0 = w.state().velocity.clone();
        assert!(n_bonds > 400, "{n_bonds} bonds");
        assert!(rate * 2.0 * r * w.dt() > 10.0 * 0.1e6 * 2.0 * r / 320e9);
        let ke0 = w.energies().kinetic_j();
        w.run(2).unwrap();
        let (tension, shear) = w.bonds().broken_counts();
        let steps: Vec<u64> = w.bonds().broken.iter().map(|f| f.step).collect();
        println!(
            "{} particles, {n_bonds} bonds: {tension} broke in tension, {shear} in shear, \
             at steps {:?}..{:?}; dt {:.3e} s",
            w.len(),
            steps.iter().min(),
            steps.iter().max(),
            w.dt()
        );
        assert_eq!(w.bonds().broken.len(), n_bonds);
        assert_eq!((tension, shear), (n_bonds, 0));
        assert!(
            w.bonds()
                .broken
                .iter()
                .all(|f| f.mode == FailureMode::Tension)
        );
        assert!(steps.iter().all(|&s| s == 2));
        assert!(w.bonds().is_empty());
        for f in &w.bonds().broken {
            assert!(f.sigma_max_pa.is_finite() && f.sigma_max_pa >= 0.1e6);
        }
        // The first step saw unstretched bonds (zero load up to round-off), the second
        // failing ones, which apply nothing: velocities are the initial ones.
        let dv = w
            .state()
            .velocity
            .iter()
            .zip(&v0)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max);
        assert!(dv < 1e-12, "velocity changed by {dv}");
        // From then on the fragments fly apart: no bond, no contact, forces exactly
        // zero, kinetic energy constant to the bit.
        let ke2 = w.energies().kinetic_j();
        assert!(rel(ke2, ke0) < 1e-12);
        for _ in 0..1000 {
            w.step().unwrap();
            assert!(w.state().force.iter().all(|f| *f == Vec3::zeros()));
        }
        assert_eq!(w.energies().kinetic_j(), ke2);
        assert_eq!(w.bonds().broken.len(), n_bonds);
    });
}

/// Half a bonded block pulled from the other half at 2 × 25 m/s with the thesis's
/// strengths: only the bonds across the cut break, within a few steps (measured: at
/// steps 5, 6 and 9), and the halves fly apart intact.
#[test]
fn block_torn_in_two_breaks_exactly_the_bonds_across_the_cut() {
    serial(|| {
        let r = 0.5e-3;
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let xs = fcc_block(4, 2, 2, r);
        let cut = xs.iter().map(|x| x.x).sum::<f64>() / xs.len() as f64 + 1e-9;
        let v = 25.0;
        for x in &xs {
            let mut p = ParticleSpec::new(*x, r, m);
            p.velocity = Vec3::new(if x.x > cut { v } else { -v }, 0.0, 0.0);
            b.particle(p);
        }
        b.bond = Some(ParallelBond::default());
        b.effects = Effects {
            plates: false,
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        let across = w
            .bonds()
            .pairs
            .iter()
            .filter(|[i, j]| (xs[*i as usize].x > cut) != (xs[*j as usize].x > cut))
            .count();
        let n_bonds = w.bonds().len();
        w.run(2000).unwrap();
        let steps: std::collections::BTreeSet<u64> =
            w.bonds().broken.iter().map(|f| f.step).collect();
        println!(
            "{n_bonds} bonds, {across} across the cut; broken {} at steps {steps:?}",
            w.bonds().broken.len()
        );
        assert_eq!(w.bonds().broken.len(), across);
        assert_eq!(w.bonds().len(), n_bonds - across);
        assert!(*steps.last().unwrap() < 20);
        for f in &w.bonds().broken {
            assert!((xs[f.particles[0] as usize].x > cut) != (xs[f.particles[1] as usize].x > cut));
        }
        let finite = w
            .state()
            .velocity
            .iter()
            .all(|v| v.iter().all(|c| c.is_finite()));
        assert!(finite);
        // Momentum is conserved exactly in form (pair forces are equal and opposite).
        let p: Vec3 = w
            .state()
            .velocity
            .iter()
            .zip(&w.model().mass)
            .map(|(v, m)| v * *m)
            .sum();
        assert!(p.norm() < 1e-12 * w.model().mass[0] * v * xs.len() as f64);
    });
}

// ---------------------------------------------------------------------------------
// A bonded column under its own weight on a plate, 10⁶ steps.
// ---------------------------------------------------------------------------------

#[test]
fn bonded_column_under_gravity_holds_the_static_solution_for_1e6_steps() {
    serial(|| {
        let n = 5usize;
        let g = 9.81;
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let steel = b.material(Material::STEEL);
        for k in 0..n {
            b.particle(ParticleSpec::new(
                Vec3::new(0.0, 0.0, R + 2.0 * R * k as f64),
                R,
                m,
            ));
        }
        b.plate(Plate::new(
            "floor",
            Vec3::new(0.0, 0.0, -1e-3),
            Vec3::new(5e-3, 5e-3, 1e-3),
            PlateMotion::Fixed,
            steel,
        ));
        b.bond = Some(ParallelBond::default());
        b.effects = Effects {
            gravity: Some([0.0, 0.0, -g]),
            local_damping: Some(0.2),
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        assert_eq!(w.bonds().len(), n - 1);
        let mass = w.model().mass[0];
        let kn = w.bonds().props()[0].kn_area;
        let c = Material::THESIS_CONCRETE;
        // Static closed form. Bond k (above particle k) carries the weight above it,
        // (n − 1 − k) m g, shared with the Hertz contact of the same touching pair:
        // W = k̄n A δ + 4/3 E* √(R/2) δ^{3/2}, solved by Newton. The bottom sphere sinks
        // into the plate by (n m g / (4/3 E*ₛ √R))^{2/3}.
        let kh = 4.0 / 3.0 * effective_young_modulus(&c, &c) * (R / 2.0).sqrt();
        let bond_delta = |load: f64| {
            let mut d = load / kn;
            for _ in 0..50 {
                d -= (kn * d + kh * d.powf(1.5) - load) / (kn + 1.5 * kh * d.sqrt());
            }
            d
        };
        let ks = 4.0 / 3.0 * effective_young_modulus(&c, &Material::STEEL) * R.sqrt();
        let plate_delta = (n as f64 * mass * g / ks).powf(2.0 / 3.0);
        let mut z_expected = vec![R - plate_delta];
        for k in 1..n {
            let d = bond_delta((n - k) as f64 * mass * g);
            z_expected.push(z_expected[k - 1] + 2.0 * R - d);
        }
        let bond_expected: Vec<f64> = (0..n - 1)
            .map(|k| -kn * bond_delta((n - 1 - k) as f64 * mass * g))
            .collect();
        let snapshot = |w: &World| {
            (
                w.state().position.iter().map(|x| x.z).collect::<Vec<f64>>(),
                w.bonds()
                    .loads()
                    .map(|l| l.normal_force)
                    .collect::<Vec<f64>>(),
                w.energies(),
            )
        };
        w.run(200_000).unwrap();
        let (z1, f1, e1) = snapshot(&w);
        w.run(800_000).unwrap();
        let (z2, f2, e2) = snapshot(&w);
        let total_compression =
            z_expected[0] + 2.0 * R * (n - 1) as f64 - z_expected[n - 1] + plate_delta;
        let z_err = z2
            .iter()
            .zip(&z_expected)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let z_drift = z2
            .iter()
            .zip(&z1)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let f_err = f2
            .iter()
            .zip(&bond_expected)
            .map(|(a, b)| rel(*a, *b))
            .fold(0.0, f64::max);
        let f_drift = f2
            .iter()
            .zip(&f1)
            .map(|(a, b)| rel(*a, *b))
            .fold(0.0, f64::max);
        let pot = |e: &dembond::engine::world::Energies| {
            e.gravity_potential_j + e.bond_strain_j + e.contact_strain_j
        };
        let lateral = w
            .state()
            .position
            .iter()
            .map(|x| x.x.hypot(x.y))
            .fold(0.0, f64::max);
        println!(
            "column of {n}, {} steps of {:.3e} s: height error {z_err:.2e} m (compression \
             {total_compression:.3e} m), drift {z_drift:.2e} m; bond force error {f_err:.2e}, \
             drift {f_drift:.2e}; KE {:.2e} J; potential drift {:.2e} J; lateral {lateral:.1e} m; \
             plate reaction {:.6e} N (n m g {:.6e})",
            w.state().step,
            w.dt(),
            e2.kinetic_j(),
            (pot(&e2) - pot(&e1)).abs(),
            -w.plates()[0].reaction.z,
            n as f64 * mass * g
        );
        // The bond force is k̄n A (d − d₀): one ulp of d (4.3e-19 m at 2 mm) is 2.2e-10 N,
        // 2.2e-6 of the top bond's load m g, so forces are resolved to ~1e-6 at best.
        // Matches the static closed form: heights within 0.1 % of the compression
        // (measured 1e-8), bond forces within 5 ulps (measured 6.5e-7).
        assert!(z_err < 1e-3 * total_compression, "height error {z_err}");
        assert!(f_err < 1e-5, "bond force error {f_err}");
        let reaction_err = rel(-w.plates()[0].reaction.z, n as f64 * mass * g);
        // The plate balances the (ulp-quantised) bond forces: measured 1.9e-8.
        assert!(reaction_err < 1e-6, "plate reaction error {reaction_err}");
        // And does not drift over the last 800 000 steps (measured: 1.7e-16 m, 7.4e-7).
        assert!(z_drift < 1e-6 * total_compression);
        assert!(f_drift < 1e-5, "bond force drift {f_drift}");
        assert!((pot(&e2) - pot(&e1)).abs() < 1e-12 * n as f64 * mass * g * R);
        assert!(e2.kinetic_j() < 1e-20 * n as f64 * mass * g * R);
        assert!(lateral < 1e-15);
    });
}

// ---------------------------------------------------------------------------------
// Rolling resistance: a sphere rolling on a plate stops and stays stopped.
// ---------------------------------------------------------------------------------

#[test]
fn rolling_sphere_stops_at_the_closed_form_rate_and_stays_stopped() {
    serial(|| {
        let (g, mu_r, v0) = (9.81, 0.1, 0.01);
        let c = Material::THESIS_CONCRETE;
        let mass = c.density_kg_m3 * 4.0 / 3.0 * PI * R.powi(3);
        let ks = 4.0 / 3.0 * effective_young_modulus(&c, &Material::STEEL) * R.sqrt();
        let delta = (mass * g / ks).powf(2.0 / 3.0);
        let mut b = WorldBuilder::new();
        let m = b.material(c);
        let steel = b.material(Material::STEEL);
        // Resting at Hertz's static overlap, rolling without slip along +x.
        let mut p = ParticleSpec::new(Vec3::new(0.0, 0.0, R - delta), R, m);
        p.velocity = Vec3::new(v0, 0.0, 0.0);
        p.angular_velocity = Vec3::new(0.0, v0 / R, 0.0);
        b.particle(p);
        b.plate(Plate::new(
            "floor",
            Vec3::new(0.0, 0.0, -1e-3),
            Vec3::new(10e-3, 10e-3, 1e-3),
            PlateMotion::Fixed,
            steel,
        ));
        b.law = ContactModel::HertzMindlin(HertzMindlin {
            rolling_friction: mu_r,
            ..HertzMindlin::default()
        });
        b.effects = Effects {
            gravity: Some([0.0, 0.0, -g]),
            rolling_resistance: true,
            bonds: false,
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        // Rolling without slip under a full rolling moment μ_r R m g:
        // a = −μ_r R m g R / (I + m R²) = −μ_r g / 1.4, stop at t = 1.4 v₀ / (μ_r g).
        let a_expected = mu_r * g / 1.4;
        let t_stop_expected = v0 / a_expected;
        let mut t_hi = None;
        let mut t_lo = None;
        let mut t_stop = None;
        let n_total = (3.0 * t_stop_expected / w.dt()) as u64;
        let mut omega = Vec::with_capacity(n_total as usize);
        let mut moment = Vec::with_capacity(n_total as usize);
        for _ in 0..n_total {
            w.step().unwrap();
            let v = w.state().velocity[0].x;
            let t = w.state().time_s;
            if t_hi.is_none() && v < 0.8 * v0 {
                t_hi = Some(t);
            }
            if t_lo.is_none() && v < 0.2 * v0 {
                t_lo = Some(t);
            }
            if t_stop.is_none() && w.state().angular_velocity[0].y <= 0.0 {
                t_stop = Some(t);
            }
            omega.push(w.state().angular_velocity[0].y);
            moment.push(w.plate_contacts().history(0).rolling.y);
        }
        let a = 0.6 * v0 / (t_lo.unwrap() - t_hi.unwrap());
        let t_stop = t_stop.expect("stopped");
        let k_stop = (t_stop / w.dt()) as usize;
        // After the stop: sign changes of ω and of the rolling moment, and whether any
        // two come on consecutive steps (chatter).
        // (number, consecutive pairs, fewest steps between two).
        let flips = |s: &[f64]| {
            let ks: Vec<usize> = (1..s.len()).filter(|&k| s[k] * s[k - 1] < 0.0).collect();
            let chatter = ks.windows(2).filter(|p| p[1] == p[0] + 1).count();
            let gap = ks
                .windows(2)
                .map(|p| p[1] - p[0])
                .min()
                .unwrap_or(usize::MAX);
            (ks.len(), chatter, gap)
        };
        let (w_flips, w_chatter, w_gap) = flips(&omega[k_stop..]);
        let (m_flips, m_chatter, m_gap) = flips(&moment[k_stop..]);
        // At rest the rolling spring k_r = 2.25 S_n μ_r² R² (S_n = 3/2 m g / δ) rocks
        // the sphere about its contact point (I_r = 1.4 m R²), damped: ω changes sign
        // every half period π √(I_r / k_r), not every step.
        let k_r = 2.25 * 1.5 * mass * g / delta * mu_r * mu_r * R * R;
        let half_period_steps = PI * (1.4 * mass * R * R / k_r).sqrt() / w.dt();
        let w_end = omega[omega.len() - 1000..]
            .iter()
            .map(|x| x.abs())
            .fold(0.0, f64::max);
        // What a constant torque −μ_r R F_n sign(ω) would leave: |ω| chattering at
        // μ_r R m g dt / (1.4 m R²) every step.
        let chatter_scale = mu_r * R * mass * g * w.dt() / (1.4 * mass * R * R);
        let x_end = w.state().position[0].x;
        println!(
            "deceleration {a:.5} m/s² (closed form {a_expected:.5}); stop at {:.4} ms \
             (closed form {:.4}); after the stop ω changed sign {w_flips} times ({w_chatter} \
             on consecutive steps, ≥ {w_gap} steps apart), the rolling moment {m_flips} \
             ({m_chatter}, ≥ {m_gap}); rocking half period {half_period_steps:.0} steps; |ω| over the \
             last 1000 steps ≤ {w_end:.2e} rad/s (constant-torque chatter {chatter_scale:.2e}); \
             rolled {:.4e} m (closed form {:.4e})",
            t_stop * 1e3,
            t_stop_expected * 1e3,
            x_end,
            0.5 * v0 * t_stop_expected
        );
        assert!(rel(a, a_expected) < 0.02, "deceleration {a}");
        assert!(rel(t_stop, t_stop_expected) < 0.03);
        assert!(rel(x_end, 0.5 * v0 * t_stop_expected) < 0.03);
        assert_eq!(w_chatter, 0);
        assert_eq!(m_chatter, 0);
        assert!(w_gap as f64 > 0.8 * half_period_steps && m_gap as f64 > 0.8 * half_period_steps);
        assert!(w_end < 1e-3 * chatter_scale);
    });
}

// ---------------------------------------------------------------------------------
// Large rotations: a bonded pair spinning as a rigid body.
// ---------------------------------------------------------------------------------

#[test]
fn rigid_spin_of_a_bonded_pair_loads_only_the_centripetal_tension() {
    serial(|| {
        let omega0 = 1e5; // rad/s: rim speed 100 m/s, 1.6e4 rev/s
        let n = Vec3::new(1.0, 2.0, 3.0).normalize();
        let axis = n.cross(&Vec3::z()).normalize();
        let omega = axis * omega0;
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let c0 = Vec3::new(1e-3, -2e-3, 0.5e-3);
        for s in [-1.0, 1.0] {
            let mut p = ParticleSpec::new(c0 + n * (s * R), R, m);
            p.angular_velocity = omega;
            b.particle(p);
        }
        b.bond = Some(ParallelBond::default());
        b.effects = Effects {
            plates: false,
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        assert_eq!(w.bonds().len(), 1);
        // Start on the equilibrium orbit, leapfrog's own: with v at half steps a
        // circle of angle θ per step needs the centripetal acceleration
        // Ω² r, Ω² = 2 (1 − cos θ) / dt², and the half-step velocity along the chord,
        // (r (1 − cos θ) + (â × r) sin θ) / dt; sin θ = ω dt makes the chord's
        // tangential part ω × r, so the spins ω follow the bond axis exactly. (Starting
        // with v = ω × r itself puts the pair off that orbit by ω² dt² / 2 in radius,
        // 15 % of the stretch here, and the bond then breathes, which is no longer a
        // rigid rotation.) The bond's tension k̄n A (d − d₀) balances m Ω² d / 2 (the
        // bond formed at d₀ = 2R).
        let (mass, kn, dt) = (w.model().mass[0], w.bonds().props()[0].kn_area, w.dt());
        let theta = (omega0 * dt).asin();
        let big_omega2 = 2.0 * (1.0 - theta.cos()) / (dt * dt);
        let d0 = 2.0 * R;
        let d = d0 / (1.0 - mass * big_omega2 / (2.0 * kn));
        let f_c = mass * big_omega2 * d / 2.0;
        for (k, s) in [-1.0, 1.0].into_iter().enumerate() {
            let r = n * (s * d / 2.0);
            w.state_mut().position[k] = c0 + r;
            w.state_mut().velocity[k] =
                (r * (1.0 - theta.cos()) + axis.cross(&r) * theta.sin()) / dt;
        }
        let period = 2.0 * PI / omega0;
        let revolutions = 100.0;
        let steps = (revolutions * period / w.dt()) as u64;
        let (mut fn_err, mut fs_max, mut mb_max, mut mt_max, mut d_err) =
            (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for _ in 0..steps {
            w.step().unwrap();
            let l = &w.bonds().load(0);
            fn_err = fn_err.max(rel(l.normal_force, f_c));
            fs_max = fs_max.max(l.shear_force.norm() / f_c);
            mb_max = mb_max.max(l.bend_moment.norm() / (f_c * R));
            mt_max = mt_max.max(l.twist_moment.abs() / (f_c * R));
            let dist = (w.state().position[1] - w.state().position[0]).norm();
            d_err = d_err.max(rel(dist, d));
        }
        let spin_err = w
            .state()
            .angular_velocity
            .iter()
            .map(|x| (x - omega).norm() / omega0)
            .fold(0.0, f64::max);
        let axis_now = (w.state().position[1] - w.state().position[0]).normalize();
        println!(
            "{revolutions} revolutions at {omega0:.0e} rad/s in {steps} steps (ω dt {:.2e}): \
             centripetal tension {f_c:.3} N, normal force error {fn_err:.2e}; shear / F_c \
             {fs_max:.2e}; bending / (F_c R) {mb_max:.2e}; twist / (F_c R) {mt_max:.2e}; \
             distance error {d_err:.2e}; spin error {spin_err:.2e}; axis ⊥ ω to {:.1e}",
            omega0 * w.dt(),
            axis_now.dot(&axis).abs()
        );
        assert!(w.bonds().broken.is_empty());
        // Measured: 2.2e-10 (one ulp of d − d₀ is 2e-10 of the stretch), 3.8e-12, 0, 0,
        // 2.2e-14, 4.9e-15.
        assert!(fn_err < 1e-8, "normal force error {fn_err}");
        assert!(fs_max < 1e-10 && mb_max < 1e-10 && mt_max < 1e-10);
        assert!(d_err < 1e-12);
        assert!(spin_err < 1e-12);
        assert!(axis_now.dot(&axis).abs() < 1e-9);
    });
}

// ---------------------------------------------------------------------------------
// Non-finite input and state.
// ---------------------------------------------------------------------------------

#[test]
fn nan_in_a_builder_particle_is_refused_with_its_field_path() {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    b.particle(ParticleSpec::new(Vec3::zeros(), R, m));
    b.particle(ParticleSpec::new(Vec3::new(f64::NAN, 0.0, 0.0), R, m));
    let mut p = ParticleSpec::new(Vec3::new(5.0 * R, 0.0, 0.0), R, m);
    p.velocity.y = f64::NAN;
    p.angular_velocity.z = f64::INFINITY;
    b.particle(p);
    match b.build() {
        Err(DembondError::Invalid(problems)) => {
            let paths: Vec<&str> = problems.iter().map(|p| p.path.as_str()).collect();
            println!("{paths:?}");
            assert_eq!(
                paths,
                [
                    "particles[1].position[0]",
                    "particles[2].velocity[1]",
                    "particles[2].angular_velocity[2]"
                ]
            );
            assert_eq!(problems[0].value, "NaN");
            assert_eq!(problems[2].value, "inf");
        }
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("built a world with NaN"),
    }
}

/// External loads of the wrong length (one entry a particle is the rule) are refused
/// by the next step, naming the list and its length, before anything runs; the right
/// length steps.
#[test]
fn external_loads_of_the_wrong_length_fail_the_next_step_naming_them() {
    serial(|| {
        let mut w = chain(TimeStep::default()).unwrap();
        w.run(3).unwrap();
        let n = w.len();
        for (force, torque, name, len) in [
            (Some(n - 1), None, "external forces", n - 1),
            (None, Some(n + 2), "external torques", n + 2),
        ] {
            let loads = |l: Option<usize>| l.map(|l| vec![Vec3::zeros(); l]);
            w.set_external_loads(loads(force), loads(torque));
            match w
                .step()
                .expect_err("a list of the wrong length must fail the step")
            {
                DembondError::Invalid(p) => {
                    assert_eq!(p[0].path, name);
                    assert_eq!(p[0].value, format!("{len} entries"));
                }
                other => panic!("wrong error {other:?}"),
            }
            assert_eq!(w.state().step, 3, "refused before the step ran");
        }
        w.set_external_loads(Some(vec![Vec3::zeros(); n]), None);
        w.step().unwrap();
        assert_eq!(w.state().step, 4);
    });
}

#[test]
fn nan_set_between_steps_fails_the_next_step_naming_it() {
    serial(|| {
        for (quantity, k) in [
            ("velocity", 7usize),
            ("angular velocity", 12),
            ("position", 0),
        ] {
            let mut w = chain(TimeStep::default()).unwrap();
            w.run(10).unwrap();
            match quantity {
                "velocity" => w.state_mut().velocity[k].y = f64::NAN,
                "angular velocity" => w.state_mut().angular_velocity[k].x = f64::NAN,
                _ => w.state_mut().position[k].z = f64::NAN,
            }
            let before = w.state().position.clone();
            let err = w.step().expect_err("a NaN must fail the step");
            // Refused before anything ran: nothing was written.
            assert_eq!(w.state().step, 10);
            for (a, b) in w.state().position.iter().zip(&before) {
                assert!(a == b || a.iter().any(|c| c.is_nan()));
            }
            println!("{err}");
            match err {
                DembondError::NonFinite {
                    quantity: q,
                    particle,
                    step,
                    ..
                } => {
                    assert_eq!((q, particle, step), (quantity, k, 11));
                }
                other => panic!("wrong error {other:?}"),
            }
        }
    });
}
