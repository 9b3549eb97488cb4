//! A bonded cantilever beam sagging under gravity, compared with Euler–Bernoulli.
//!
//! `cargo run --release --example beam_sag`: a row of particles along x, the first two
//! fixed (the clamp), parallel bonds between neighbours, gravity −z, local damping to
//! settle. A parallel bond of radius R_b between spheres of radius r acts as a beam
//! segment of length 2r with E = G_b (k̄n = G_b / 2r times the segment length) and
//! I = π R_b⁴ / 4, so the tip deflection should be close to q L⁴ / (8 E I) with
//! q = m g / 2r (shear deformation of the short segments makes it a little larger).

use dembond::embed::DemMaterialBuilder;
use dembond::engine::bond::ParallelBond;
use dembond::engine::model::Material;
use dembond::engine::state::Vec3;
use rapier3d::prelude::*;

fn main() {
    let mut host = PhysicsWorld::new();
    host.gravity = Vector::new(0.0, 0.0, -9.81);
    let r = 0.005;
    let n = 20;
    let bond = ParallelBond {
        modulus_pa: 2e8,
        ..Default::default()
    };
    let mut b = DemMaterialBuilder::new(1.0);
    let mat_id = b.material(Material {
        density_kg_m3: 2400.0,
        young_modulus_pa: 1e9,
        poisson_ratio: 0.2,
    });
    b.world.bond = Some(bond);
    b.world.effects.local_damping = Some(0.7);
    b.gravity([0.0, 0.0, -9.81]);
    for k in 0..n {
        let x = Vec3::new(2.0 * r * k as f64, 0.0, 0.1);
        if k < 2 {
            b.fixed_particle(x, r, mat_id);
        } else {
            b.particle(x, r, mat_id);
        }
    }
    let mut mat = b.build(&mut host.bodies, &mut host.colliders).unwrap();
    let tip = mat.handles()[n - 1];
    let z0 = mat.position(tip).unwrap().z;
    let dt = 1.0 / 240.0;
    host.integration_parameters.dt = dt;
    let mut last = 0.0;
    for frame in 0..120 {
        mat.step(&mut host.bodies, &host.colliders, dt).unwrap();
        host.step();
        let w = z0 - mat.position(tip).unwrap().z;
        if frame % 20 == 19 {
            println!(
                "t = {:.3} s: tip deflection {:.4} mm",
                (frame + 1) as f64 * dt as f64,
                w * 1e3
            );
        }
        last = w;
    }
    let mass = mat.mass(tip).unwrap();
    let q = mass * 9.81 / (2.0 * r);
    let l = 2.0 * r * (n - 2) as f64;
    let e = bond.modulus_pa;
    let i = std::f64::consts::PI * r.powi(4) / 4.0;
    let eb = q * l.powi(4) / (8.0 * e * i);
    println!(
        "{n} particles, {} bonds, DEM dt {:.2e} s; cantilever L = {:.0} mm",
        mat.bond_count(),
        mat.dem_dt(),
        l * 1e3
    );
    println!(
        "tip deflection {:.4} mm; Euler–Bernoulli q L^4 / 8EI = {:.4} mm (ratio {:.3})",
        last * 1e3,
        eb * 1e3,
        last / eb
    );
}
