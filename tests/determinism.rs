//! Determinism: the same scene gives the same bits with 1 and 2 threads, and on one
//! thread whether its step runs as a sweep in blocks of particles or pass by pass.

use crate::common;
use std::num::NonZeroUsize;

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

/// The block on one thread, its steps as sweeps in blocks of `particles` (or pass by
/// pass), `steps` steps: every bit a step depends on and the failure log.
fn swept(particles: Option<usize>, steps: u64) -> (Vec<u64>, usize) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let mut w = common::block();
        w.set_sweep(particles.and_then(NonZeroUsize::new));
        w.run(steps).unwrap();
        assert_eq!(w.last_step_swept(), particles.is_some());
        assert!(w.counters().pair_rebuilds > 0 && w.contacts().touching.count() > 0);
        (common::bits(&w), w.bonds().broken.len())
    })
}

/// A sweep computes each block's pairs, then gathers and moves its particles, before
/// the next block's pairs: blocks of 37 and 300 particles (the block's 864 cut
/// unevenly, bond and contact runs ending inside blocks) give the bits of the passes
/// one after the other, through bond failures, contacts that begin and end, the
/// plate and pair-list rebuilds.
#[test]
fn a_sweep_in_blocks_gives_the_bits_of_the_passes_whole() {
    let steps = 6_000;
    let (whole, broken) = swept(None, steps);
    assert!(
        broken > 0,
        "the scene must break bonds within {steps} steps"
    );
    for particles in [37, 300] {
        let (s, b) = swept(Some(particles), steps);
        assert_eq!(b, broken, "blocks of {particles}: failures differ");
        assert!(s == whole, "blocks of {particles}: states differ");
    }
}
