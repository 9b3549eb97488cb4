//! Partial Verlet refreshes (`World::set_partial_refresh`): a few fast particles
//! refresh only their own pairs, and the run gives the same bits as one that rebuilds
//! the whole pair list each time.

use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::ContactModel;
use dembond::engine::effects::Effects;
use dembond::engine::model::Material;
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{PairListUpdates, ParticleSpec, World, WorldBuilder};

/// Steps of each run.
const STEPS: u64 = 6_000;
use dembond::pack::lattice::fcc_block;

/// A bonded FCC block (864 spheres of 0.5 mm) resting on a floor, hit by four loose
/// spheres at 20 m/s from two sides; weak bonds, so the impacts break some. Returns the
/// bits of every particle's position, velocity and angular velocity, the plate's
/// reaction, the broken bonds and how the pair list was updated.
fn run(partial: bool) -> (Vec<u64>, usize, PairListUpdates) {
    run_with(partial, None)
}

/// [`run`], saved to a checkpoint and loaded again after `resume_at` steps.
fn run_with(partial: bool, resume_at: Option<u64>) -> (Vec<u64>, usize, PairListUpdates) {
    let r = 0.5e-3;
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let block = fcc_block(6, 6, 6, r);
    let (lo, hi) = block.iter().fold(
        (Vec3::repeat(f64::MAX), Vec3::repeat(f64::MIN)),
        |(lo, hi), x| (lo.inf(x), hi.sup(x)),
    );
    let mid = 0.5 * (lo + hi);
    for x in &block {
        b.particle(ParticleSpec::new(*x, r, m));
    }
    for (x, v) in [
        (
            Vec3::new(lo.x - 1.4e-3, mid.y, mid.z),
            Vec3::new(30.0, 0.0, 0.0),
        ),
        (
            Vec3::new(lo.x - 1.8e-3, mid.y + 1e-3, mid.z + 0.5e-3),
            Vec3::new(20.0, -1.0, 0.0),
        ),
        (
            Vec3::new(hi.x + 1.4e-3, mid.y - 1e-3, mid.z),
            Vec3::new(-30.0, 0.0, 0.5),
        ),
        (
            Vec3::new(mid.x, hi.y + 1.6e-3, mid.z + 1e-3),
            Vec3::new(0.0, -20.0, 0.0),
        ),
    ] {
        let mut p = ParticleSpec::new(x, r, m);
        p.velocity = v;
        b.particle(p);
    }
    b.plate(Plate::new(
        "floor",
        Vec3::new(mid.x, mid.y, lo.z - r - 1e-3),
        Vec3::new(20e-3, 20e-3, 1e-3),
        PlateMotion::Velocity([0.0, 0.0, 0.0]),
        steel,
    ));
    b.bond = Some(ParallelBond {
        tensile_strength_pa: 1e6,
        shear_strength_pa: 1e6,
        ..ParallelBond::default()
    });
    b.law = ContactModel::default();
    b.effects = Effects {
        rolling_resistance: true,
        ..Effects::default()
    };
    let mut w = b.build().unwrap();
    w.set_partial_refresh(partial);
    if let Some(n) = resume_at {
        w.run(n).unwrap();
        let dir =
            std::env::temp_dir().join(format!("dembond-partial-refresh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("world.ckpt");
        w.save_checkpoint(&path).unwrap();
        w = World::load_checkpoint(&path).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        w.run(STEPS - n).unwrap();
    } else {
        w.run(STEPS).unwrap();
    }
    let s = w.state();
    let mut bits = Vec::new();
    for k in 0..w.len() {
        for c in 0..3 {
            bits.push(s.position[k][c].to_bits());
            bits.push(s.velocity[k][c].to_bits());
            bits.push(s.angular_velocity[k][c].to_bits());
        }
    }
    bits.push(w.plates()[0].reaction.z.to_bits());
    let touching = w.contacts().touching_count();
    println!(
        "partial {partial}: dt {:e} s, {:?}, {} broken, {} candidates, {touching} touching",
        w.dt(),
        w.pair_list_updates(),
        w.bonds().broken.len(),
        w.contacts().pairs.len()
    );
    (bits, w.bonds().broken.len(), w.pair_list_updates())
}

#[test]
fn partial_refreshes_give_the_same_bits_as_full_rebuilds() {
    let (full_bits, full_broken, full) = run(false);
    let (part_bits, part_broken, part) = run(true);
    assert_eq!(full.partial, 0);
    assert!(
        part.partial >= 10,
        "the projectiles must refresh the list many times: {part:?}"
    );
    assert!(
        part.full < full.full,
        "partial refreshes must replace full rebuilds: {part:?} against {full:?}"
    );
    assert!(full_broken > 0, "the impacts must break bonds");
    assert_eq!(part_broken, full_broken);
    assert!(part_bits == full_bits, "the states differ");
}

/// A world loaded from a checkpoint refreshes from a broad phase made afresh at the
/// saved Verlet references, and continues with the same bits.
#[test]
fn a_loaded_world_refreshes_with_the_same_bits() {
    let (full_bits, _, _) = run(false);
    let (bits, broken, updates) = run_with(true, Some(2_500));
    assert!(updates.partial >= 10, "{updates:?}");
    assert!(broken > 0);
    assert!(bits == full_bits, "the states differ after the load");
}
