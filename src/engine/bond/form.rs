//! Which pairs are bonded: the MAXGAP rule (LS-DYNA's MAXGAP, model.md §3).
//!
//! Every candidate pair with gap d − (R_A + R_B) ≤ X̄ at initialisation is bonded;
//! the bond starts with zero force and moment (its rest length is the distance at
//! formation).

use super::{BondProps, ParallelBond};
use crate::engine::state::Vec3;

/// Bonds among `pairs` (sorted, a < b) with gap ≤ `params.max_gap_m`.
pub fn by_max_gap(
    params: &ParallelBond,
    pairs: &[[u32; 2]],
    position: &[Vec3],
    radius: &[f64],
) -> Vec<([u32; 2], BondProps)> {
    let distance = |&[a, b]: &[u32; 2]| (position[b as usize] - position[a as usize]).norm();
    let bonded = |p: &[u32; 2]| {
        distance(p) - radius[p[0] as usize] - radius[p[1] as usize] <= params.max_gap_m
    };
    // Counted first, so the list is allocated once at its size (it is 152 bytes a
    // bond, and the build's peak holds it with the graph).
    let mut bonds = Vec::with_capacity(pairs.iter().filter(|p| bonded(p)).count());
    for p in pairs.iter().filter(|p| bonded(p)) {
        let (ra, rb) = (radius[p[0] as usize], radius[p[1] as usize]);
        bonds.push((*p, params.props(ra, rb, distance(p))));
    }
    bonds
}
