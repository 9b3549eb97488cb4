//! Hertz–Mindlin normal impacts against closed forms (model.md §2a).
//!
//! Elastic (e = 1) impacts of two equal spheres and of a sphere on a plate: peak force,
//! largest overlap and contact duration within 1 % of Hertz's closed form; damped
//! impacts: measured restitution within 2 % of the requested e.

use dembond::engine::contact::hertz_mindlin::elastic_impact;
use dembond::engine::contact::{ContactModel, HertzMindlin};
use dembond::engine::effects::Effects;
use dembond::engine::model::{Material, effective_young_modulus};
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, TimeStep, WorldBuilder};

const R: f64 = 1e-3;
const V: f64 = 0.5;

fn law(e: f64) -> ContactModel {
    ContactModel::HertzMindlin(HertzMindlin {
        restitution: e,
        friction: 0.0,
        rolling_friction: 0.0,
        twisting_friction: 0.0,
    })
}

fn effects() -> Effects {
    Effects {
        friction: false,
        bonds: false,
        ..Effects::default()
    }
}

struct Impact {
    peak_force: f64,
    max_overlap: f64,
    duration: f64,
    /// Separation speed / approach speed.
    restitution: f64,
}

/// Two equal spheres approaching head-on, each at V.
fn sphere_sphere(e: f64, dt: f64) -> Impact {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let gap = 0.01 * R;
    let mut p = ParticleSpec::new(Vec3::new(-R - gap, 0.0, 0.0), R, m);
    p.velocity = Vec3::new(V, 0.0, 0.0);
    b.particle(p);
    let mut q = ParticleSpec::new(Vec3::new(R + gap, 0.0, 0.0), R, m);
    q.velocity = Vec3::new(-V, 0.0, 0.0);
    b.particle(q);
    b.law = law(e);
    b.effects = effects();
    b.time_step = TimeStep::Fixed(dt);
    let mut w = b.build().unwrap();
    let mut imp = Impact {
        peak_force: 0.0,
        max_overlap: 0.0,
        duration: 0.0,
        restitution: 0.0,
    };
    let mut touched = false;
    for _ in 0..2_000_000 {
        w.step().unwrap();
        let f = w.state().force[1].norm();
        let d = (w.state().position[1] - w.state().position[0]).norm();
        let overlap = 2.0 * R - d;
        imp.peak_force = imp.peak_force.max(f);
        imp.max_overlap = imp.max_overlap.max(overlap);
        if f > 0.0 {
            touched = true;
            imp.duration += w.dt();
        } else if touched {
            break;
        }
    }
    imp.restitution = (w.state().velocity[1].x - w.state().velocity[0].x) / (2.0 * V);
    imp
}

/// A sphere hitting a fixed steel plate at V.
fn sphere_plate(e: f64, dt: f64) -> Impact {
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let mut p = ParticleSpec::new(Vec3::new(0.0, 0.0, R + 0.01 * R), R, m);
    p.velocity = Vec3::new(0.0, 0.0, -V);
    b.particle(p);
    let mut plate = Plate::new(
        "bottom",
        Vec3::new(0.0, 0.0, -2.5e-3),
        Vec3::new(5e-3, 5e-3, 2.5e-3),
        PlateMotion::Fixed,
        steel,
    );
    plate.contact.friction = 0.0;
    // Restitution-based damping equivalent: use the Hertz law's damping for the plate
    // too by setting the damping ratio to zero for the elastic case.
    plate.contact.damping_ratio = 0.0;
    b.plate(plate);
    b.law = law(e);
    b.effects = effects();
    b.time_step = TimeStep::Fixed(dt);
    let mut w = b.build().unwrap();
    let mut imp = Impact {
        peak_force: 0.0,
        max_overlap: 0.0,
        duration: 0.0,
        restitution: 0.0,
    };
    let mut touched = false;
    for _ in 0..2_000_000 {
        w.step().unwrap();
        let f = w.plates()[0].reaction.norm();
        imp.peak_force = imp.peak_force.max(f);
        imp.max_overlap = imp.max_overlap.max(R - w.state().position[0].z);
        if f > 0.0 {
            touched = true;
            imp.duration += w.dt();
        } else if touched {
            break;
        }
    }
    imp.restitution = w.state().velocity[0].z / V;
    imp
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn elastic_sphere_sphere_impact_matches_hertz() {
    let c = Material::THESIS_CONCRETE;
    let mass = c.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let (dmax, fmax, tc) = elastic_impact(
        R / 2.0,
        mass / 2.0,
        effective_young_modulus(&c, &c),
        2.0 * V,
    );
    let imp = sphere_sphere(1.0, tc / 2000.0);
    println!(
        "sphere-sphere: peak force {:.6e} N (Hertz {:.6e}), overlap {:.6e} m ({:.6e}), duration {:.6e} s ({:.6e})",
        imp.peak_force, fmax, imp.max_overlap, dmax, imp.duration, tc
    );
    assert!(rel(imp.peak_force, fmax) < 0.01);
    assert!(rel(imp.max_overlap, dmax) < 0.01);
    assert!(rel(imp.duration, tc) < 0.01);
    assert!(rel(imp.restitution, 1.0) < 0.01);
}

#[test]
fn elastic_sphere_plate_impact_matches_hertz() {
    let c = Material::THESIS_CONCRETE;
    let mass = c.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let (dmax, fmax, tc) =
        elastic_impact(R, mass, effective_young_modulus(&c, &Material::STEEL), V);
    let imp = sphere_plate(1.0, tc / 2000.0);
    println!(
        "sphere-plate: peak force {:.6e} N (Hertz {:.6e}), overlap {:.6e} m ({:.6e}), duration {:.6e} s ({:.6e})",
        imp.peak_force, fmax, imp.max_overlap, dmax, imp.duration, tc
    );
    assert!(rel(imp.peak_force, fmax) < 0.01);
    assert!(rel(imp.max_overlap, dmax) < 0.01);
    assert!(rel(imp.duration, tc) < 0.01);
}

#[test]
fn damped_restitution_matches_requested() {
    let c = Material::THESIS_CONCRETE;
    let mass = c.density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * R.powi(3);
    let (_, _, tc) = elastic_impact(
        R / 2.0,
        mass / 2.0,
        effective_young_modulus(&c, &c),
        2.0 * V,
    );
    for e in [0.3, 0.6, 0.9] {
        let imp = sphere_sphere(e, tc / 2000.0);
        println!("requested e = {e}: measured {:.5}", imp.restitution);
        assert!(
            rel(imp.restitution, e) < 0.02,
            "e = {e}: measured {}",
            imp.restitution
        );
    }
}
