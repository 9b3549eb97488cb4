//! What a finished laboratory test reads of its world for its summary and its crack
//! pictures ([`EndOfRun`]), from what [`Reductions`] give without gathering the world:
//! the whole failure log, counts and an exact sum over the ranks, and, on the rank
//! that writes, the mid-section's particles and the broken bonds' ends. One process
//! and any number of ranks give the same values, bit for bit; what travels is the
//! failure log and what the pictures draw, not the world (10⁷ particles would not
//! fit one rank).
//!
//! Not here: the summary's other fields (from the records, [`super::cylinder`]), the
//! pictures' drawing ([`super::cylinder_output`]).

use super::cylinder::{bottom_face_z, tenth_of_height};
use crate::dist::Reductions;
use crate::engine::bond::BondFailure;
use crate::engine::contact::ContactDurations;
use crate::engine::exact_sum::ExactSum;
use crate::engine::state::Vec3;
use crate::engine::timestep::CriticalStep;
use crate::error::Result;

/// A particle of the mid-section slab the crack pictures draw (|y| < the mean
/// radius): its position in the x–z plane, radius and displacement since the start.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SectionParticle {
    /// x (m).
    pub x_m: f64,
    /// z (m).
    pub z_m: f64,
    /// Radius (m).
    pub radius_m: f64,
    /// Displacement along x since the start (m).
    pub dx_m: f64,
    /// Displacement along z since the start (m).
    pub dz_m: f64,
}

/// What the end of a test reads of the whole world. Every field is the whole world's
/// on every rank, except `section` and `broken_ends_m`, which only the rank that
/// writes holds (empty on the others).
#[derive(Clone, Debug)]
pub struct EndOfRun {
    /// Particles in the whole world.
    pub particles: usize,
    /// Bonds still intact.
    pub bonds_intact: usize,
    /// The failure log, in the order one world logs it.
    pub broken: Vec<BondFailure>,
    /// Where the two particles of each bond of `broken` are now (m), in its order.
    pub broken_ends_m: Vec<[Vec3; 2]>,
    /// Mean particle radius (m): the exact sum of the radii over their number.
    pub mean_radius_m: f64,
    /// The mid-section slab's particles, in whole-world order.
    pub section: Vec<SectionParticle>,
    /// The critical step (the lowest over the ranks when split).
    pub critical: CriticalStep,
    /// Warnings of checks that were allowed to pass.
    pub warnings: Vec<String>,
    /// The durations of the contacts that ended, counted once each.
    pub contact_durations: ContactDurations,
    /// Bonds per particle (intact and broken) in ten slices of the initial height
    /// `l0` above the bottom plate's face, by initial positions (NaN in a slice with
    /// no particle).
    pub coordination_by_height: [f64; 10],
}

impl EndOfRun {
    /// Reads it through `w` (a [`super::runner::Runner`]'s `reductions()`), `l0_m` the
    /// specimen's initial height. Collective when split.
    pub fn read<W: Reductions>(w: &mut W, l0_m: f64) -> Result<EndOfRun> {
        let broken = w.failure_log()?;
        let bonds_intact = w.intact_bonds();
        let critical = w.critical_step();
        let contact_durations = w.ended_contacts();
        let warnings = w.warnings_over_ranks();
        let particles = w.whole_len();
        let owned = w.owned_rows();
        let is_owned = w.owned_mask();
        let here = w.here();
        let z0_m = bottom_face_z(here);
        let s = here.state();
        let mut radii = ExactSum::new();
        for &(k, _) in &owned {
            radii.add(here.model().radius[k]);
        }
        let ids: Vec<u32> = owned.iter().map(|o| o.1).collect();
        let row_of = |g: u32| ids.binary_search(&g).ok().map(|i| owned[i].0);

        // Particles and bond ends by tenth of the height: each rank counts the
        // particles it owns and the ends of intact and broken bonds at those
        // particles; the counts add up over the ranks to one world's.
        let tenth = |k: usize| tenth_of_height(s.initial_position[k].z, z0_m, l0_m);
        let mut counts = vec![0u64; 20];
        for &(k, _) in &owned {
            counts[tenth(k)] += 1;
        }
        for p in &here.bonds().pairs {
            for e in p.iter().map(|&e| e as usize).filter(|&e| is_owned[e]) {
                counts[10 + tenth(e)] += 1;
            }
        }
        for f in &broken {
            for k in f.particles.iter().filter_map(|&g| row_of(g)) {
                counts[10 + tenth(k)] += 1;
            }
        }

        let mean_radius_m = w.sum_exact(&radii)? / particles.max(1) as f64;
        // The mid-section, from its owners.
        let here = w.here();
        let s = here.state();
        let section: Vec<(u32, SectionParticle)> = owned
            .iter()
            .filter(|&&(k, _)| s.position[k].y.abs() < mean_radius_m)
            .map(|&(k, g)| {
                let (x, x0) = (s.position[k], s.initial_position[k]);
                let p = SectionParticle {
                    x_m: x.x,
                    z_m: x.z,
                    radius_m: here.model().radius[k],
                    dx_m: x.x - x0.x,
                    dz_m: x.z - x0.z,
                };
                (g, p)
            })
            .collect();
        let counts = w.sum_counts(&counts);
        let section = w
            .to_root(section)?
            .map(|v| v.into_iter().map(|e| e.1).collect())
            .unwrap_or_default();
        // The broken bonds' ends now, from their owners.
        let mut ends: Vec<u32> = broken.iter().flat_map(|f| f.particles).collect();
        ends.sort_unstable();
        ends.dedup();
        let broken_ends_m = match w.positions_on_root(&ends)? {
            Some(points) => {
                let at = |g: u32| points[ends.binary_search(&g).expect("an end of the log")];
                broken
                    .iter()
                    .map(|f| [at(f.particles[0]), at(f.particles[1])])
                    .collect()
            }
            None => Vec::new(),
        };
        let coordination_by_height = std::array::from_fn(|t| {
            if counts[t] > 0 {
                counts[10 + t] as f64 / counts[t] as f64
            } else {
                f64::NAN
            }
        });
        Ok(EndOfRun {
            particles,
            bonds_intact,
            broken,
            broken_ends_m,
            mean_radius_m,
            section,
            critical,
            warnings,
            contact_durations,
            coordination_by_height,
        })
    }
}
