//! What one pair-list rebuild costs in a cylinder run's checkpoint, split into the
//! candidate search and the critical step's re-estimate:
//! `cargo run --release --example rebuild_cost -- DIR [REPEATS]`.
//!
//! The world is loaded as the run left it and rebuilt `REPEATS` times in place (the
//! positions do not move, so every rebuild finds the same candidates).
use dembond::lab::cylinder_checkpoint::load;
use std::time::Instant;
fn main() {
    let mut args = std::env::args().skip(1);
    let dir = args.next().expect("a run folder");
    let repeats: u32 = args.next().map_or(3, |s| s.parse().expect("REPEATS"));
    let (mut w, _) = load(std::path::Path::new(&dir)).unwrap();
    println!(
        "{} particles, {} bonds, {} sphere candidates, {} plate candidates, {} pair-list updates so far, at step {}",
        w.len(),
        w.bonds().len(),
        w.contacts().pairs.len(),
        w.plate_contacts().pairs.len(),
        w.counters().pair_rebuilds,
        w.state().step
    );
    let t = Instant::now();
    let c = w.critical_time_step();
    println!(
        "full estimate: {:.1} ms, {:e} s, {}",
        t.elapsed().as_secs_f64() * 1e3,
        c.critical_s,
        c.limit
    );
    let steps: u64 = std::env::var("STEPS").map_or(0, |s| s.parse().unwrap());
    if steps > 0 {
        w.reset_timers();
        let c0 = *w.counters();
        let t = Instant::now();
        if std::env::var("INSTALL").is_ok() {
            let pool = rayon::ThreadPoolBuilder::new().build().unwrap();
            pool.install(|| w.run(steps)).unwrap();
        } else {
            w.run(steps).unwrap();
        }
        let c = w.counters();
        println!(
            "{steps} steps in {:.2} s: {:?}; {:?}; contact evaluations {}, touching {}",
            t.elapsed().as_secs_f64(),
            w.timers().seconds(),
            w.pair_list_updates(),
            c.contacts - c0.contacts,
            c.touching - c0.touching
        );
    }
    for _ in 0..repeats {
        w.reset_timers();
        w.rebuild_pairs();
        let s = w.timers().seconds();
        println!(
            "rebuild: pairs {:.1} ms, critical step {:.1} ms ({} iterations, {:e} s), {} sphere candidates",
            s.pairs * 1e3,
            s.critical_step * 1e3,
            w.critical().lanczos_iterations,
            w.critical().critical_s,
            w.contacts().pairs.len()
        );
    }
}
