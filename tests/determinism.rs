//! Determinism: the same scene gives the same bits with 1 and 2 threads.

use crate::common;

/// The bonded FCC block (`common::block`: random velocities, gravity, local damping, a
/// floor plate rising into it and weak bonds so that some break and contacts form).
fn run(threads: usize) -> (Vec<u64>, usize, usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut w = common::block();
        let bonds0 = w.bonds().len();
        w.run(10_000).unwrap();
        let mut bits = Vec::new();
        for k in 0..w.len() {
            for c in 0..3 {
                bits.push(w.state().position[k][c].to_bits());
                bits.push(w.state().velocity[k][c].to_bits());
                bits.push(w.state().angular_velocity[k][c].to_bits());
            }
        }
        bits.push(w.plates()[0].reaction.z.to_bits());
        // The time step and the lowest critical step seen (the Lanczos estimates at
        // build and at every rebuild run their products on the threads).
        bits.push(w.dt().to_bits());
        bits.push(w.critical().critical_s.to_bits());
        assert!(w.counters().pair_rebuilds > 0);
        (bits, bonds0, w.bonds().broken.len())
    })
}

#[test]
fn one_and_two_threads_give_the_same_bits() {
    let (a, bonds, broken) = run(1);
    let (b, _, broken2) = run(2);
    println!("{bonds} bonds, {broken} broken after 10^4 steps");
    assert!(bonds > 3000);
    assert!(
        broken > 0,
        "the scene must break bonds to test the removal path"
    );
    assert_eq!(broken, broken2);
    assert!(a == b, "states differ between 1 and 2 threads");
}
