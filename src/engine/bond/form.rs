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
    pairs
        .iter()
        .filter_map(|&[a, b]| {
            let (ra, rb) = (radius[a as usize], radius[b as usize]);
            let d = (position[b as usize] - position[a as usize]).norm();
            (d - ra - rb <= params.max_gap_m).then(|| ([a, b], params.props(ra, rb, d)))
        })
        .collect()
}
