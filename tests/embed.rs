//! The rapier embedding (dembond::embed): one body per particle in the host's set
//! whose handles key the bonds, momentum across the coupling, a host body held up by
//! a bonded slab, handles after bonds break, a bad material refused before the host's
//! sets are touched.
use dembond::engine::effects::Effects;

use dembond::embed::{DemMaterial, DemMaterialBuilder};
use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::{ContactModel, HertzMindlin};
use dembond::engine::model::Material;
use dembond::engine::state::Vec3;
use dembond::pack::lattice::fcc_block;
use rapier3d::prelude::*;

fn soft() -> Material {
    Material {
        density_kg_m3: 2400.0,
        young_modulus_pa: 1e8,
        poisson_ratio: 0.2,
    }
}

fn bond(strength: f64) -> ParallelBond {
    ParallelBond {
        modulus_pa: 1e9,
        tensile_strength_pa: strength,
        shear_strength_pa: strength,
        ..Default::default()
    }
}

/// An FCC slab of `nx × ny × 1` cells, radius `r` (m), in host units `u` per metre;
/// particles with z below `fix_below` (m) are fixed.
#[allow(clippy::too_many_arguments)]
fn slab(
    host: &mut PhysicsWorld,
    nx: usize,
    ny: usize,
    r: f64,
    u: f64,
    strength: f64,
    fix_below: f64,
    gravity: [f64; 3],
) -> DemMaterial {
    let mut b = DemMaterialBuilder::new(u);
    let m = b.material(soft());
    b.world.bond = Some(bond(strength));
    b.world.law = ContactModel::HertzMindlin(HertzMindlin::default());
    b.gravity(gravity);
    for x in fcc_block(nx, ny, 1, r) {
        if x.z < fix_below {
            b.fixed_particle(x * u, r * u, m);
        } else {
            b.particle(x * u, r * u, m);
        }
    }
    b.build(&mut host.bodies, &mut host.colliders).unwrap()
}

#[test]
fn each_particle_is_one_host_body_and_its_handle_keys_the_bonds() {
    let mut host = PhysicsWorld::new();
    let r = 0.005;
    let mat = slab(&mut host, 2, 2, r, 1.0, 1e12, -1.0, [0.0; 3]);
    let n = mat.len();
    // Nothing but the particles' bodies and colliders in the host's sets: no second
    // rapier world behind them.
    assert_eq!(host.bodies.len(), n);
    assert_eq!(host.colliders.len(), n);
    assert_eq!(mat.world().handles(), mat.handles());
    let bonds = mat.world().bonds();
    assert!(!bonds.is_empty());
    for (k, &h) in mat.handles().iter().enumerate() {
        assert!(host.bodies.get(h).is_some());
        // The bond graph answers in the host's handles directly.
        let via_graph = bonds.bonds_of(h);
        assert_eq!(via_graph, mat.bonds_of(h));
        assert_eq!(via_graph.len(), bonds.coordination()[k] as usize);
        for (other, _) in via_graph {
            assert!(mat.is_particle(other));
        }
    }
}

#[test]
fn a_bad_material_is_refused_before_the_host_is_touched() {
    let mut host = PhysicsWorld::new();
    let mut b = DemMaterialBuilder::new(1.0);
    let m = b.material(Material {
        poisson_ratio: 0.7,
        ..soft()
    });
    b.particle(Vec3::zeros(), 0.005, m);
    let err = b
        .build(&mut host.bodies, &mut host.colliders)
        .err()
        .expect("ν = 0.7 is refused")
        .to_string();
    assert!(
        err.contains("poisson_ratio") && err.contains("0.7"),
        "{err}"
    );
    assert_eq!(host.bodies.len(), 0);
    assert_eq!(host.colliders.len(), 0);
}

#[test]
fn momentum_is_conserved_across_the_coupling() {
    let mut host = PhysicsWorld::new();
    host.gravity = Vector::ZERO;
    host.integration_parameters.dt = 1e-3;
    let r = 0.005;
    let mut mat = slab(&mut host, 2, 2, r, 1.0, 1e12, -1.0, [0.0; 3]);
    assert_eq!(
        mat.world()
            .model()
            .inv_mass
            .iter()
            .filter(|m| **m == 0.0)
            .count(),
        0
    );
    // A steel ball thrown down onto the slab's top, slightly off-centre.
    let top = 2.0 * r + std::f64::consts::SQRT_2 * r;
    let ball = host.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(0.012, 0.01, (top + 0.0105) as f32))
            .linvel(Vector::new(0.1, 0.0, -1.0)),
    );
    host.colliders.insert_with_parent(
        ColliderBuilder::ball(0.01).density(7800.0),
        ball,
        &mut host.bodies,
    );
    let mass = host.bodies[ball].mass() as f64;
    let mut total = Vec3::zeros();
    let mut hit = false;
    for _ in 0..15 {
        let p0 = mat.momentum();
        let v0 = host.bodies[ball].linvel();
        mat.step(&mut host.bodies, &host.colliders, 1e-3).unwrap();
        let j = mat.body_impulse(ball);
        let dp = mat.momentum() - p0;
        // Equal and opposite, to round-off (the particles' own forces cancel in pairs).
        let scale = j.norm().max(1e-12);
        assert!(
            (j + dp).norm() <= 1e-9 * scale + 1e-15,
            "impulse {j:?} vs particles' momentum change {dp:?}"
        );
        // What rapier received is that impulse (f32).
        let dv = host.bodies[ball].linvel() - v0;
        let dv = Vec3::new(dv.x as f64, dv.y as f64, dv.z as f64);
        assert!((dv * mass - j).norm() <= 1e-4 * (mass * 1.0) + 1e-3 * scale);
        hit |= j.norm() > 0.0;
        total += j;
        host.step();
    }
    assert!(hit, "the ball never touched the slab");
    // The ball was pushed back up (it bounced or was stopped).
    assert!(total.z > 0.2 * mass * 1.0, "impulse {total:?}");
    // The free slab (lighter than the ball) is carried along: the ball is slowed.
    assert!(host.bodies[ball].linvel().z > -0.95);
}

#[test]
fn a_host_body_resting_on_a_bonded_slab_is_held_up() {
    // The host works in centimetres: forces are kg·cm/s².
    let u = 100.0;
    let mut host = PhysicsWorld::new();
    let g = -981.0_f32;
    host.gravity = Vector::new(0.0, 0.0, g);
    host.integration_parameters.dt = 0.01;
    let r = 0.005;
    let mut mat = slab(&mut host, 3, 3, r, u, 1e12, 1.5 * r, [0.0, 0.0, g as f64]);
    let effects = Effects {
        local_damping: Some(0.3),
        ..*mat.world().effects()
    };
    let law = *mat.world().law();
    mat.rebuild(law, effects).unwrap();
    let top = (2.0 * r + std::f64::consts::SQRT_2 * r) * u; // top of the top layer
    let mass = 0.1;
    let c = (1.5 * 2.0 * std::f64::consts::SQRT_2 * r + r) * u; // the slab's centre
    let bx = host.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(c as f32, c as f32, (top + 0.5) as f32))
            .can_sleep(false),
    );
    host.colliders.insert_with_parent(
        ColliderBuilder::cuboid(1.2, 1.2, 0.5).mass(mass),
        bx,
        &mut host.bodies,
    );
    let mut forces = Vec::new();
    for _ in 0..40 {
        mat.step(&mut host.bodies, &host.colliders, 0.01).unwrap();
        forces.push(mat.body_force(bx));
        host.step();
    }
    let weight = mass as f64 * g.abs() as f64;
    let last: Vec3 = forces[forces.len() - 10..].iter().sum::<Vec3>() / 10.0;
    assert!(
        (last.z - weight).abs() < 0.02 * weight,
        "mean contact force {last:?} vs weight {weight}"
    );
    assert!(last.x.abs() < 0.02 * weight && last.y.abs() < 0.02 * weight);
    // It rests on the slab: barely moving, its bottom at the particles' tops.
    let z = host.bodies[bx].translation().z as f64 - 0.5;
    assert!(
        (z - top).abs() < 0.01 * r * u,
        "bottom at {z}, top of slab {top}"
    );
    assert!(host.bodies[bx].linvel().length() < 1e-2);
    assert!(!mat.host_contacts().is_empty());
    let summed: Vec3 = mat.host_contacts().iter().map(|c| c.force_on_body).sum();
    assert!((summed.z + weight).abs() < 0.05 * weight || (summed.z - weight).abs() < 0.05 * weight);
    assert_eq!(mat.world().bonds().broken.len(), 0);
}

#[test]
fn handles_stay_valid_after_bonds_break() {
    let mut host = PhysicsWorld::new();
    host.gravity = Vector::ZERO;
    host.integration_parameters.dt = 1e-3;
    let r = 0.005;
    let mut b = DemMaterialBuilder::new(1.0);
    let m = b.material(soft());
    b.world.bond = Some(bond(2e5));
    for k in 0..3 {
        b.particle(Vec3::new(2.0 * r * k as f64, 0.0, 0.0), r, m);
    }
    let mut mat = b.build(&mut host.bodies, &mut host.colliders).unwrap();
    let h = mat.handles().to_vec();
    assert!(mat.is_bonded(h[0], h[1]) && mat.is_bonded(h[1], h[2]));
    assert!(!mat.is_bonded(h[0], h[2]));
    assert_eq!(mat.bonds_of(h[1]).len(), 2);
    // Pull the first particle away hard: its bond fails.
    mat.state_mut().velocity[0] = Vec3::new(-5.0, 0.0, 0.0);
    for _ in 0..5 {
        mat.step(&mut host.bodies, &host.colliders, 1e-3).unwrap();
        host.step();
    }
    let broken = mat.broken_with_handles();
    assert!(!broken.is_empty());
    assert!(
        broken
            .iter()
            .any(|(a, b, _)| (*a, *b) == (h[0], h[1]) || (*a, *b) == (h[1], h[0]))
    );
    for (a, b, _) in &broken {
        assert!(mat.is_particle(*a) && mat.is_particle(*b));
        assert!(host.bodies.get(*a).is_some() && host.bodies.get(*b).is_some());
        assert!(!mat.is_bonded(*a, *b));
    }
    assert!(mat.bonds_of(h[0]).is_empty());
    for (a, b) in mat.bonds() {
        assert!(h.contains(&a) && h.contains(&b));
    }
    // The host's bodies follow dembond, by the same handles.
    for &k in &h {
        let x = mat.position(k).unwrap();
        let t = host.bodies[k].translation();
        assert!((x.x - t.x as f64).abs() < 1e-6, "{x:?} vs {t:?}");
    }
    assert!(mat.position(h[0]).unwrap().x < -0.01);
}
