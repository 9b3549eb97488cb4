//! Criterion benchmark of each pass alone, on one world: a bonded FCC block of 10,976
//! spheres (radius 0.5 mm, every touching neighbour bonded, Hertz–Mindlin with
//! friction and rolling resistance, local damping, gravity) resting on a floor plate,
//! after 20 steps of motion. The passes: pair-list rebuild (rapier's broad phase and
//! the exact f64 gaps, every particle moved), critical step (Lanczos), bond pass,
//! sphere–sphere pass (four pairs at once, as the engine runs it, and pair by pair),
//! sphere–plate pass, gather, integration.
//!
//! `cargo bench --bench passes` (threads: `RAYON_NUM_THREADS`, default all). Criterion
//! reports time per call; the first lines printed give the items per call (bonds,
//! candidate pairs, plate pairs, particles), so the cost per item is that time divided
//! by them. The whole step and its split are in `cargo bench --bench step`.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::lanes::{ContactIsa, instance};
use dembond::engine::contact::{
    ContactLaw, ContactModel, HertzMindlin, ParticleView, PlatePenalty, PlateView, plate_pass,
    sphere_pass,
};
use dembond::engine::effects::Effects;
use dembond::engine::integrate::{self, Damping, GatherList, Motion, PairResults};
use dembond::engine::model::Material;
use dembond::engine::pairs::{PairSource, RapierPairSource};
use dembond::engine::plates::{Plate, PlateMotion};
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, World, WorldBuilder};
use dembond::pack::lattice::{SplitMix64, fcc_block};
use std::hint::black_box;

fn world() -> World {
    let r = 0.5e-3;
    let cells = 14; // 4 × 14³ = 10,976 spheres
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let steel = b.material(Material::STEEL);
    let mut rng = SplitMix64(1);
    for x in fcc_block(cells, cells, cells, r) {
        let mut p = ParticleSpec::new(x, r, m);
        p.velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 1e-3;
        b.particle(p);
    }
    let side = 2.0 * std::f64::consts::SQRT_2 * r * cells as f64;
    b.plate(Plate::new(
        "floor",
        Vec3::new(0.5 * side, 0.5 * side, -1e-3),
        Vec3::new(side, side, 1e-3),
        PlateMotion::Fixed,
        steel,
    ));
    b.bond = Some(ParallelBond::default());
    b.law = ContactModel::HertzMindlin(HertzMindlin {
        rolling_friction: 0.05,
        ..HertzMindlin::default()
    });
    b.effects = Effects {
        gravity: Some([0.0, 0.0, -9.81]),
        local_damping: Some(0.2),
        rolling_resistance: true,
        ..Effects::default()
    };
    let mut w = b.build().unwrap();
    w.run(20).unwrap();
    w
}

fn passes(c: &mut Criterion) {
    let w = world();
    let (model, state) = (w.model(), w.state());
    let dt = w.dt();
    let ContactModel::HertzMindlin(law) = *w.law() else {
        unreachable!()
    };
    let views: Vec<PlateView> = w.plates().iter().map(|p| p.view()).collect();
    let nm = model.materials.len();
    let sphere_props: Vec<_> = model
        .materials
        .iter()
        .flat_map(|a| model.materials.iter().map(move |b| law.pair(a, b)))
        .collect();
    let plate_props: Vec<_> = model
        .materials
        .iter()
        .flat_map(|a| {
            w.plates()
                .iter()
                .map(move |p| law.plate_pair(a, &model.materials[p.material as usize], &p.contact))
        })
        .collect();
    let pv = ParticleView::new(model, state, None);
    let (bonds, contacts, plates) = (w.bonds(), w.contacts(), w.plate_contacts());
    println!(
        "items per call: {} particles, {} bonds, {} sphere candidate pairs ({} touching), {} plate pairs",
        w.len(),
        bonds.pairs.len(),
        contacts.pairs.len(),
        contacts.touching_count(),
        plates.pairs.len()
    );

    let mut g = c.benchmark_group("pass");
    g.bench_function("bonds (ParallelBond)", |b| {
        b.iter_batched_ref(
            || bonds.clone(),
            |graph| {
                graph.pass::<ParallelBond>(
                    &state.position,
                    &state.velocity,
                    &state.angular_velocity,
                    &model.radius,
                    dt,
                )
            },
            BatchSize::LargeInput,
        )
    });
    let lanes = instance::<HertzMindlin, true, true, false>(ContactIsa::chosen());
    g.bench_function(
        "sphere-sphere, four pairs at once (HertzMindlin, friction, rolling)",
        |b| {
            b.iter_batched_ref(
                || contacts.clone(),
                |s| {
                    let (pairs, slots) = s.slots();
                    lanes(&pv, pairs, slots, &sphere_props, nm, dt)
                },
                BatchSize::LargeInput,
            )
        },
    );
    g.bench_function("sphere-sphere (HertzMindlin, friction, rolling)", |b| {
        b.iter_batched_ref(
            || contacts.clone(),
            |s| {
                let (pairs, slots) = s.slots();
                sphere_pass::<HertzMindlin, true, true, false>(
                    &pv,
                    pairs,
                    slots,
                    &sphere_props,
                    nm,
                    dt,
                )
            },
            BatchSize::LargeInput,
        )
    });
    g.bench_function("sphere-plate (HertzMindlin, friction, rolling)", |b| {
        b.iter_batched_ref(
            || plates.clone(),
            |s| {
                let (pairs, slots) = s.slots();
                plate_pass::<HertzMindlin, PlatePenalty, false, true, true, false>(
                    &pv,
                    &views,
                    pairs,
                    slots,
                    &plate_props,
                    &[],
                    &[],
                    dt,
                )
            },
            BatchSize::LargeInput,
        )
    });
    let lists = [
        GatherList {
            csr: &bonds.csr,
            results: PairResults::Each(&bonds.out),
        },
        GatherList {
            csr: &contacts.csr,
            results: PairResults::Touching(&contacts.touching),
        },
    ];
    let plate_list = GatherList {
        csr: &plates.csr,
        results: PairResults::Touching(&plates.touching),
    };
    g.bench_function("gather (bonds, contacts, plates, gravity)", |b| {
        let (mut f, mut t) = (state.force.clone(), state.torque.clone());
        b.iter(|| {
            integrate::gather::<true>(
                0,
                &mut f,
                &mut t,
                &model.mass,
                Vec3::new(0.0, 0.0, -9.81),
                &lists,
                Some(plate_list),
            )
        })
    });
    g.bench_function("integrate (rotation, local damping)", |b| {
        b.iter_batched_ref(
            || state.clone(),
            |s| {
                integrate::step::<true, false, true, false>(
                    Motion {
                        position: &mut s.position,
                        velocity: &mut s.velocity,
                        angular_velocity: &mut s.angular_velocity,
                        orientation: &mut s.orientation,
                    },
                    &state.force,
                    &state.torque,
                    &model.inv_mass,
                    &model.inv_inertia,
                    &state.position,
                    Damping {
                        local: 0.2,
                        viscous_per_s: 0.0,
                    },
                    dt,
                )
            },
            BatchSize::LargeInput,
        )
    });
    g.bench_function("pair rebuild (rapier broad phase, all moved)", |b| {
        let mut source = RapierPairSource::new(&state.position, &model.radius, &views);
        let moved: Vec<Vec3> = state
            .position
            .iter()
            .map(|x| x + Vec3::new(2e-5, -1e-5, 3e-5))
            .collect();
        let mut flip = false;
        b.iter(|| {
            flip = !flip;
            let x = if flip { &moved } else { &state.position };
            black_box(source.candidates(x, &model.radius, &views, w.skin_m()))
        })
    });
    g.sample_size(10);
    g.bench_function("critical step (Lanczos)", |b| {
        b.iter(|| black_box(w.critical_time_step()))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    // Criterion's plots need a system font this project does not ship or require.
    config = Criterion::default().without_plots();
    targets = passes
}
criterion_main!(benches);
