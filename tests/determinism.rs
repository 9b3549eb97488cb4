//! Determinism: the same scene gives the same bits with 1 and 2 threads.

use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::ContactModel;
use dembond::engine::effects::Effects;
use dembond::engine::model::Material;
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, WorldBuilder};
use dembond::pack::lattice::{SplitMix64, fcc_block};

/// A bonded FCC block with random velocities, gravity, local damping, a floor plate
/// rising into it and weak bonds so that some break and contacts form.
fn run(threads: usize) -> (Vec<u64>, usize, usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let r = 0.5e-3;
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        let steel = b.material(Material::STEEL);
        let mut rng = SplitMix64(7);
        for x in fcc_block(6, 6, 6, r) {
            let mut p = ParticleSpec::new(x, r, m);
            p.velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 0.5;
            p.angular_velocity =
                Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 100.0;
            b.particle(p);
        }
        b.plate(Plate::new(
            "floor",
            Vec3::new(5e-3, 5e-3, -1e-3 + 1e-6),
            Vec3::new(20e-3, 20e-3, 1e-3),
            PlateMotion::Velocity([0.0, 0.0, 0.2]),
            steel,
        ));
        b.bond = Some(ParallelBond {
            tensile_strength_pa: 20e6,
            shear_strength_pa: 10e6,
            ..ParallelBond::default()
        });
        b.law = ContactModel::default();
        b.effects = Effects {
            gravity: Some([0.0, 0.0, -9.81]),
            rolling_resistance: true,
            local_damping: Some(0.2),
            ..Effects::default()
        };
        let mut w = b.build().unwrap();
        let bonds0 = w.bonds().len();
        w.run(10_000).unwrap();
        let mut bits = Vec::new();
        for k in 0..w.len() {
            for c in 0..3 {
                bits.push(w.state().position[k][c].to_bits());
                bits.push(w.state().velocity[k][c].to_bits());
                bits.push(w.state().angular_velocity[k][c].to_bits());
            }
        }
        bits.push(w.plates()[0].reaction.z.to_bits());
        // The time step and the lowest critical step seen (the Lanczos estimates at
        // build and at every rebuild run their products on the threads).
        bits.push(w.dt().to_bits());
        bits.push(w.critical().critical_s.to_bits());
        assert!(w.counters().pair_rebuilds > 0);
        (bits, bonds0, w.bonds().broken.len())
    })
}

#[test]
fn one_and_two_threads_give_the_same_bits() {
    let (a, bonds, broken) = run(1);
    let (b, _, broken2) = run(2);
    println!("{bonds} bonds, {broken} broken after 10^4 steps");
    assert!(bonds > 3000);
    assert!(
        broken > 0,
        "the scene must break bonds to test the removal path"
    );
    assert_eq!(broken, broken2);
    assert!(a == b, "states differ between 1 and 2 threads");
}
