//! Cost of one step as effects are switched on, on the same packing: an FCC block of
//! touching spheres (radius 0.5 mm) resting on a floor plate, each particle given a
//! small random velocity so contacts load and unload.
//!
//! Stages: granular without rotation → + rotation and friction → + rolling resistance
//! → bonded (parallel bonds, local damping). Each is built through the scene layer
//! (`effects` block), so the kernels are the ones a scene gets.
//!
//! `cargo bench --bench effects` (`DEMBOND_BENCH_CELLS=12` for 12³ cells × 4 = 6912
//! particles, the default; `DEMBOND_BENCH_STEPS=300` steps timed after 30 warm-up).

use dembond::engine::state::Vec3;
use dembond::scene::{build_world, parse_scene};
use std::path::Path;
use std::time::Instant;

const STAGES: [(&str, &str, &str); 4] = [
    (
        "granular, no rotation, no friction",
        "rotation: false, friction: false, rolling_resistance: false, bonds: false",
        "friction: 0.0, rolling_friction: 0.0",
    ),
    (
        "+ rotation and friction",
        "rotation: true, friction: true, rolling_resistance: false, bonds: false",
        "friction: 0.41, rolling_friction: 0.0",
    ),
    (
        "+ rolling resistance",
        "rotation: true, friction: true, rolling_resistance: true, bonds: false",
        "friction: 0.41, rolling_friction: 0.001",
    ),
    (
        "bonded (+ bonds, local damping 0.2)",
        "rotation: true, friction: true, rolling_resistance: true, bonds: true, local_damping: 0.2",
        "friction: 0.41, rolling_friction: 0.001",
    ),
];

fn main() {
    let cells: usize = std::env::var("DEMBOND_BENCH_CELLS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(12);
    let steps: u64 = std::env::var("DEMBOND_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    let threads = rayon::current_num_threads();
    println!("FCC block {cells}³ cells, {steps} steps timed, {threads} rayon threads");
    println!("| stage | particles | bonds | contact pairs | dt (s) | µs/step | ns/particle-step |");
    println!("|---|---|---|---|---|---|---|");
    for (name, effects, law) in STAGES {
        let text = format!(
            "Scene(name: \"bench\", materials: [
                (name: \"concrete\", density_kg_m3: 2400, young_modulus_pa: 17e9, poisson_ratio: 0.15),
                (name: \"steel\", density_kg_m3: 7830, young_modulus_pa: 200e9, poisson_ratio: 0.3)],
             particles: [FccBlock(cells: ({cells}, {cells}, {cells}), radius_m: 0.5e-3, material: \"concrete\")],
             plates: [(name: \"floor\", center_m: (0.05, 0.05, -1e-3), half_extents_m: (0.1, 0.1, 1e-3), material: \"steel\")],
             contact: HertzMindlin(restitution: 0.5, {law}),
             bond: (),
             effects: ({effects}),
             time_step: Fixed(dt_s: 1e-8),
             stop: (steps: 1))"
        );
        let sc = parse_scene(&text, "bench").unwrap();
        let mut w = build_world(&sc, Path::new(".")).unwrap();
        let mut rng = dembond::pack::lattice::SplitMix64(3);
        for v in w.state_mut().velocity.iter_mut() {
            *v = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric()) * 1e-2;
        }
        w.run(30).unwrap();
        let t0 = Instant::now();
        w.run(steps).unwrap();
        let s = t0.elapsed().as_secs_f64() / steps as f64;
        println!(
            "| {name} | {} | {} | {} | {:.1e} | {:.1} | {:.1} |",
            w.len(),
            w.bonds().len(),
            w.contacts().pairs.len(),
            w.dt(),
            s * 1e6,
            s * 1e9 / w.len() as f64
        );
    }
}
