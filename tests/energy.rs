//! Energy behaviour: an undamped bonded pair keeps its energy over 10⁶ steps; a
//! sphere dropped on a plate under gravity comes to rest at Hertz's static overlap.

use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::{ContactModel, HertzMindlin};
use dembond::engine::effects::Effects;
use dembond::engine::model::{Material, effective_young_modulus};
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, WorldBuilder};

/// Runs the undamped bonded pair for `n` steps at `safety` × the critical step;
/// returns (largest relative energy error, drift between first and last tenth).
fn bonded_pair_energy(safety: f64, n: u64) -> (f64, f64) {
    let r = 1e-3;
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let mut p = ParticleSpec::new(Vec3::zeros(), r, m);
    // Axial, transverse and spinning motion, so every bond spring works.
    p.velocity = Vec3::new(-0.01, 0.004, 0.0);
    p.angular_velocity = Vec3::new(3.0, 0.0, 2.0);
    b.particle(p);
    let mut q = ParticleSpec::new(Vec3::new(2.0 * r, 0.0, 0.0), r, m);
    q.velocity = Vec3::new(0.01, -0.004, 0.0);
    q.angular_velocity = Vec3::new(-3.0, 1.0, 0.0);
    b.particle(q);
    b.bond = Some(ParallelBond {
        tensile_strength_pa: 1e12,
        shear_strength_pa: 1e12,
        ..ParallelBond::default()
    });
    b.law = ContactModel::None;
    b.effects = Effects {
        plates: false,
        ..Effects::default()
    };
    b.time_step = dembond::engine::world::TimeStep::Auto { safety };
    let mut w = b.build().unwrap();
    // After step k the state holds x_{k+1} and v_{k+1/2}, and the bond loads of x_k:
    // the energy at time k takes the mean of v_{k-1/2} and v_{k+1/2}.
    let total = |w: &dembond::engine::world::World, prev: &[Vec3]| {
        let e = w.energies();
        let mut ke = 0.0;
        for k in 0..2 {
            let v = 0.5 * (prev[k] + w.state().velocity[k]);
            let om = 0.5 * (prev[k + 2] + w.state().angular_velocity[k]);
            ke += 0.5 * w.model().mass[k] * v.norm_squared()
                + 0.5 * w.model().inertia[k] * om.norm_squared();
        }
        ke + e.bond_strain_j
    };
    let snapshot = |w: &dembond::engine::world::World| {
        let s = &w.state();
        vec![
            s.velocity[0],
            s.velocity[1],
            s.angular_velocity[0],
            s.angular_velocity[1],
        ]
    };
    let mut prev = snapshot(&w);
    w.step().unwrap();
    let e0 = total(&w, &prev);
    let window = n / 10;
    let (mut first, mut last) = (0.0, 0.0);
    let mut max_err: f64 = 0.0;
    for k in 0..n {
        prev = snapshot(&w);
        w.step().unwrap();
        let e = total(&w, &prev);
        max_err = max_err.max((e - e0).abs() / e0);
        if k < window {
            first += e / window as f64;
        } else if k >= n - window {
            last += e / window as f64;
        }
    }
    let drift = (last - first).abs() / e0;
    (max_err, drift)
}

#[test]
fn undamped_bonded_pair_conserves_energy_over_a_million_steps() {
    let (max_err, drift) = bonded_pair_energy(dembond::engine::world::DEFAULT_SAFETY, 1_000_000);
    println!(
        "energy over 1e6 steps: max error {max_err:.3e}, drift between first and last tenth {drift:.3e}"
    );
    // Central differences keep a shadow energy: the energy read this way oscillates
    // by O((ω dt)²) but must not drift. At the default step (0.7 of the limit, ω dt =
    // 1.4 for the stiffest mode) measured 0.198; 0.5 of the Gershgorin bound, the old
    // default (ω dt ≈ 0.7), gave a few %.
    assert!(max_err < 0.3, "max error {max_err}");
    assert!(drift < 1e-5, "drift {drift}");
    // The oscillation is the integrator's O(dt²) error: halving dt quarters it.
    let (e1, _) = bonded_pair_energy(0.2, 100_000);
    let (e2, _) = bonded_pair_energy(0.1, 100_000);
    println!("max error at 0.2 × critical {e1:.3e}, at 0.1 × critical {e2:.3e}");
    assert!(e1 / e2 > 3.5 && e1 / e2 < 4.5, "ratio {}", e1 / e2);
}

#[test]
fn sphere_dropped_on_a_plate_comes_to_rest() {
    let r = 1e-3;
    let g = 9.81;
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    b.particle(ParticleSpec::new(Vec3::new(0.0, 0.0, 3.0 * r), r, m));
    b.plate(Plate::new(
        "floor",
        Vec3::new(0.0, 0.0, -1e-3),
        Vec3::new(10e-3, 10e-3, 1e-3),
        PlateMotion::Fixed,
        steel,
    ));
    b.law = ContactModel::HertzMindlin(HertzMindlin {
        restitution: 0.5,
        ..HertzMindlin::default()
    });
    b.effects = Effects {
        gravity: Some([0.0, 0.0, -g]),
        rolling_resistance: true,
        ..Effects::default()
    };
    let mut w = b.build().unwrap();
    // 0.3 s of fall and bouncing (the bounces of e = 0.5 end after about 0.08 s).
    let steps = (0.3 / w.dt()) as u64;
    w.run(steps).unwrap();
    let z1 = w.state().position[0].z;
    w.run(steps / 4).unwrap();
    let z2 = w.state().position[0].z;
    let mass = w.model().mass[0];
    let estar = effective_young_modulus(&Material::THESIS_CONCRETE, &Material::STEEL);
    // Static Hertz overlap: m g = 4/3 E* √R δ^{3/2}.
    let delta = (mass * g / (4.0 / 3.0 * estar * r.sqrt())).powf(2.0 / 3.0);
    let v = w.state().velocity[0].norm();
    println!(
        "rest: z = {z2:.9e} m, expected {:.9e} m (overlap {delta:.3e} m), speed {v:.3e} m/s",
        r - delta
    );
    assert!((z2 - (r - delta)).abs() < 0.01 * delta);
    assert!((z2 - z1).abs() < 0.01 * delta, "still moving: {z1} → {z2}");
    assert!(v < 1e-6);
    assert_eq!(w.plates()[0].reaction.z.signum(), -1.0);
    assert!((w.plates()[0].reaction.z + mass * g).abs() < 1e-3 * mass * g);
}
