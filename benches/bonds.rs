//! The bond pass alone on the default preset's specimen (9,869 particles of radius
//! 1.25 mm packed at 51.4 % and bonded by MAXGAP, Morton-ordered as every packing is),
//! in ns per bond-step: 15 rounds of 200 passes, the fastest and the median round
//! (the fastest is the one least disturbed by other work on the machine). The
//! particles get small random velocities and spins so the shear and moment updates do
//! real work (zero motion would take the early exits); the time step is tiny so no
//! bond ever nears failure. Runs inside a rayon pool, as the CLI does.
//!
//! `cargo bench --bench bonds` (one thread: `RAYON_NUM_THREADS=1`; the paper preset's
//! 46,933-particle specimen: `BONDS_PRESET=paper`; the x86-64 baseline instance of
//! the pass instead of AVX2: `DEMBOND_BOND_ISA=baseline`).

use dembond::engine::bond::ParallelBond;
use dembond::engine::state::Vec3;
use dembond::lab::cylinder::{CylinderTest, build_world, make_specimen};
use dembond::pack::lattice::SplitMix64;
use std::time::Instant;

fn main() {
    let preset = std::env::var("BONDS_PRESET").unwrap_or_else(|_| "thesis-parameters".into());
    let t = CylinderTest::preset(&preset).unwrap();
    let s = make_specimen(&t).unwrap();
    let (mut w, _) = build_world(&t, &s).unwrap();
    let mut rng = SplitMix64(3);
    for k in 0..w.len() {
        w.state_mut().velocity[k] =
            Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 1e-3;
        w.state_mut().angular_velocity[k] =
            Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric());
    }
    let n_bonds = w.bonds().len();
    let (pos, vel, ang) = (
        w.state().position.clone(),
        w.state().velocity.clone(),
        w.state().angular_velocity.clone(),
    );
    let radius = w.model().radius.clone();
    let mut graph = w.bonds().clone();
    let pool = rayon::ThreadPoolBuilder::new().build().unwrap();
    let threads = pool.current_num_threads();
    let passes = 200;
    let mut rounds: Vec<f64> = pool.install(|| {
        for _ in 0..passes {
            graph.pass::<ParallelBond>(&pos, &vel, &ang, &radius, 1e-15);
        }
        (0..15)
            .map(|_| {
                let t0 = Instant::now();
                for _ in 0..passes {
                    graph.pass::<ParallelBond>(&pos, &vel, &ang, &radius, 1e-15);
                }
                t0.elapsed().as_secs_f64() * 1e9 / (passes * n_bonds) as f64
            })
            .collect()
    });
    rounds.sort_by(f64::total_cmp);
    println!(
        "bond pass, {preset} specimen, {} particles, {n_bonds} bonds, {threads} thread(s), {}: fastest {:.1} ns/bond-step, median {:.1}",
        w.len(),
        std::env::var("DEMBOND_BOND_ISA").unwrap_or_else(|_| "best ISA".into()),
        rounds[0],
        rounds[rounds.len() / 2]
    );
}
