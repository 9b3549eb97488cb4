//! A rapier dynamic box thrown into a bonded-particle wall that cracks.
//!
//! `cargo run --release --example box_into_wall`: the host works in metres; the wall is
//! an FCC slab (weak parallel bonds, bottom row fixed), the box a steel cube thrown at
//! 4 m/s. Prints bonds broken and the box's speed before and after.

use dembond::embed::DemMaterialBuilder;
use dembond::engine::bond::ParallelBond;
use dembond::engine::model::Material;
use dembond::pack::lattice::fcc_block;
use rapier3d::prelude::*;

fn main() {
    let mut host = PhysicsWorld::new();
    host.gravity = Vector::new(0.0, 0.0, -9.81);
    let dt = 1e-3_f32;
    host.integration_parameters.dt = dt;

    let r = 0.005;
    let mut b = DemMaterialBuilder::new(1.0);
    let m = b.material(Material {
        density_kg_m3: 2400.0,
        young_modulus_pa: 1e8,
        poisson_ratio: 0.2,
    });
    b.world.bond = Some(ParallelBond {
        modulus_pa: 1e9,
        tensile_strength_pa: 3e5,
        shear_strength_pa: 3e5,
        ..Default::default()
    });
    b.world.effects.local_damping = Some(0.1);
    b.gravity([0.0, 0.0, -9.81]);
    // A wall 6 cells wide (x), 1 thick (y), 6 high (z).
    let wall = fcc_block(6, 1, 6, r);
    for x in &wall {
        if x.z < 1.5 * r {
            b.fixed_particle(*x, r, m);
        } else {
            b.particle(*x, r, m);
        }
    }
    let mut mat = b.build(&mut host.bodies, &mut host.colliders).unwrap();
    let bonds0 = mat.bond_count();

    let (cx, cz) = (
        wall.iter().map(|x| x.x).sum::<f64>() / wall.len() as f64,
        0.05,
    );
    let bx = host.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(cx as f32, -0.03, cz as f32))
            .linvel(Vector::new(0.0, 4.0, 0.0)),
    );
    host.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.01, 0.01, 0.01).density(7800.0),
        bx,
        &mut host.bodies,
    );
    let v0 = host.bodies[bx].linvel().length();
    println!(
        "wall: {} particles, {} bonds; DEM dt {:.2e} s, host dt {dt} s; box {:.3} kg at {v0:.2} m/s",
        mat.len(),
        bonds0,
        mat.dem_dt(),
        host.bodies[bx].mass()
    );
    let mut max_force: f64 = 0.0;
    for frame in 0..40 {
        let rep = mat.step(&mut host.bodies, &host.colliders, dt).unwrap();
        max_force = max_force.max(mat.body_force(bx).norm());
        host.step();
        if rep.bonds_broken > 0 {
            println!(
                "frame {frame:2}: {} bonds broke, box at {:.2} m/s",
                rep.bonds_broken,
                host.bodies[bx].linvel().length()
            );
        }
    }
    let broken = mat.broken_with_handles();
    let (t, s) = mat.world().bonds().broken_counts();
    let moved = mat
        .handles()
        .iter()
        .filter(|h| {
            let k = mat.index_of(**h).unwrap();
            (mat.position(**h).unwrap() - wall[k]).norm() > r
        })
        .count();
    println!(
        "bonds broken: {} of {} ({t} tension, {s} shear); particles moved more than a radius: {moved}",
        broken.len(),
        bonds0
    );
    println!(
        "box speed before {v0:.2} m/s, after {:.2} m/s; peak mean force on the box {max_force:.1} N",
        host.bodies[bx].linvel().length()
    );
}
