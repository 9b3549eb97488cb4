//! The bonded block the split-world tests run (tests/dist.rs, tests/mpi.rs,
//! examples/mpi_block.rs): the determinism test's scene, and every bit a step
//! depends on.

// Each file that uses it uses a part of it.
#![allow(dead_code)]

use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::ContactModel;
use dembond::engine::effects::Effects;
use dembond::engine::model::Material;
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, World, WorldBuilder};
use dembond::pack::lattice::{SplitMix64, fcc_block};

/// The determinism test's scene: a bonded FCC block (864 particles, 0.5 mm) with
/// random velocities and spins, gravity, local damping, rolling resistance, a floor
/// plate rising into it and weak bonds, so that bonds break and contacts form.
pub fn block() -> World {
    block_builder().build().unwrap()
}

/// The block's builder.
pub fn block_builder() -> WorldBuilder {
    let r = 0.5e-3;
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let mut rng = SplitMix64(7);
    for x in fcc_block(6, 6, 6, r) {
        let mut p = ParticleSpec::new(x, r, m);
        p.velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 0.5;
        p.angular_velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 100.0;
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
    b
}

/// The block stepped at three times its critical step, with the fast-particle check
/// off: it blows up, and the energy-growth check is what names it.
pub fn unstable_block() -> World {
    let critical = block().critical().critical_s;
    let mut b = block_builder();
    b.time_step = TimeStep::Unchecked(3.0 * critical);
    let mut w = b.build().unwrap();
    w.set_sanity(dembond::engine::sanity::Sanity {
        allow: vec![dembond::engine::sanity::Allow::FastParticles],
        ..Default::default()
    })
    .unwrap();
    w
}

/// Every bit a step depends on, and the failure log.
pub fn bits(w: &World) -> Vec<u64> {
    let s = w.state();
    let mut b = Vec::new();
    for k in 0..w.len() {
        for c in 0..3 {
            b.push(s.position[k][c].to_bits());
            b.push(s.velocity[k][c].to_bits());
            b.push(s.angular_velocity[k][c].to_bits());
        }
    }
    for p in w.plates() {
        for c in 0..3 {
            b.push(p.reaction[c].to_bits());
            b.push(p.center[c].to_bits());
        }
    }
    b.push(w.plate_work_j().to_bits());
    for (pair, load) in w.bonds().pairs.iter().zip(w.bonds().loads()) {
        b.push(u64::from(pair[0]) << 32 | u64::from(pair[1]));
        b.push(load.normal_force.to_bits());
        b.push(load.twist_moment.to_bits());
        for c in 0..3 {
            b.push(load.shear_force[c].to_bits());
            b.push(load.bend_moment[c].to_bits());
        }
    }
    for f in &w.bonds().broken {
        b.push(f.step);
        b.push(u64::from(f.particles[0]) << 32 | u64::from(f.particles[1]));
        b.push(f.sigma_max_pa.to_bits());
        b.push(f.position[0].to_bits());
    }
    let c = w.contacts();
    for (k, p) in c.pairs.iter().enumerate() {
        let h = c.history(k);
        if h.steps > 0 {
            b.push(u64::from(p[0]) << 32 | u64::from(p[1]));
            b.push(u64::from(h.steps));
            b.push(h.tangential.x.to_bits());
            b.push(h.rolling.y.to_bits());
        }
    }
    b
}

/// The decomposition the tests use: slabs across the plate (the bonds near it
/// break), and a small decomposition skin, so that particles are redistributed.
pub fn split_options() -> dembond::dist::DistOptions {
    dembond::dist::DistOptions {
        axis: 0,
        decomposition_skin_m: Some(0.02e-3),
        ..Default::default()
    }
}
