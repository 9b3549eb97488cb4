//! Cost of one step of an FCC block, granular (contacts only) and bonded, against the
//! particle count (default 1k, 10k, 50k) at 1 and 2 threads, split into pair rebuild,
//! bonds, contacts, gather + integration, with the memory per particle.
//!
//! `cargo bench --bench step` (set `DEMBOND_BENCH_SIZES=1000,10000,50000,160000` to
//! change the sizes and `DEMBOND_BENCH_STEPS` the steps timed).

use dembond::engine::bond::ParallelBond;
use dembond::engine::contact::ContactModel;
use dembond::engine::effects::Effects;
use dembond::engine::model::Material;
use dembond::engine::state::Vec3;
use dembond::engine::world::{ParticleSpec, World, WorldBuilder};
use dembond::pack::lattice::{SplitMix64, fcc_block};
use std::time::Instant;

/// Resident memory of this process (bytes), from /proc/self/statm (Linux; 0 elsewhere).
fn resident_bytes() -> usize {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| {
            s.split_whitespace()
                .nth(1)
                .and_then(|x| x.parse::<usize>().ok())
        })
        .map_or(0, |pages| pages * 4096)
}

fn block(n_target: usize, bonded: bool) -> World {
    let r = 0.5e-3;
    let cells = ((n_target as f64 / 4.0).cbrt()).round() as usize;
    let mut b = WorldBuilder::new();
    let m = b.material(Material::THESIS_CONCRETE);
    let mut rng = SplitMix64(1);
    for x in fcc_block(cells, cells, cells, r) {
        let mut p = ParticleSpec::new(x, r, m);
        p.velocity = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 1e-3;
        b.particle(p);
    }
    b.bond = bonded.then(ParallelBond::default);
    b.law = ContactModel::default();
    b.effects = Effects {
        local_damping: Some(0.2),
        rolling_resistance: true,
        bonds: bonded,
        plates: false,
        ..Effects::default()
    };
    b.build().unwrap()
}

fn main() {
    let sizes: Vec<usize> = std::env::var("DEMBOND_BENCH_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1_000, 10_000, 50_000]);
    let steps: u64 = std::env::var("DEMBOND_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    println!(
        "| scene | particles | bonds | threads | ns/particle-step | ns/bond-step (bond pass) | ns/bond-step/core | rebuild % | bonds % | contacts % | integrate % | bytes/particle |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for bonded in [false, true] {
        for &n in &sizes {
            for threads in [1usize, 2] {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .unwrap();
                pool.install(|| {
                let mem0 = resident_bytes();
                let mut w = block(n, bonded);
                let mem = resident_bytes().saturating_sub(mem0) / w.len().max(1);
                w.run(20).unwrap();
                w.reset_timers();
                let t0 = Instant::now();
                w.run(steps).unwrap();
                let wall = t0.elapsed().as_secs_f64();
                let t = *w.timers();
                let total = wall;
                let per_particle = wall / (steps as f64 * w.len() as f64) * 1e9;
                let bond_pass = if w.bonds().is_empty() {
                    0.0
                } else {
                    t.bonds.as_secs_f64() / (steps as f64 * w.bonds().len() as f64) * 1e9
                };
                println!(
                    "| {} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {} |",
                    if bonded { "bonded" } else { "granular" },
                    w.len(),
                    w.bonds().len(),
                    threads,
                    per_particle,
                    bond_pass,
                    bond_pass * threads as f64,
                    100.0 * t.pairs.as_secs_f64() / total,
                    100.0 * t.bonds.as_secs_f64() / total,
                    100.0 * t.contacts.as_secs_f64() / total,
                    100.0 * t.integrate.as_secs_f64() / total,
                    mem,
                );
            });
            }
        }
    }
}
