//! What a frame draws of a world, as one file or as one piece per rank: the particles
//! (each rank those it owns), the intact bonds (each rank those whose first particle
//! it owns) and the broken ones of the whole world's failure log (each drawn by the
//! rank owning its first particle now), with the positions of the bond ends a piece
//! does not draw as its own particles. A split run writes its frames from these
//! pieces, each rank its own file, with no gather onto rank 0
//! ([`DistWorld::frame_piece`]); the union of the pieces is the whole world's
//! [`FramePiece::whole`], particle for particle and line for line.
//!
//! Not here: the arrays a frame carries and the files (the lab tests' and the scenes'
//! writers, over [`crate::io::vtk`]).

use super::{Comm, DistWorld, Reductions, decode, encode};
use crate::engine::bond::FailureMode;
use crate::engine::state::Vec3;
use crate::engine::world::World;
use crate::error::{DembondError, Result};
use std::collections::HashMap;

/// What the messages of this module carry, for their errors.
const WHAT: &str = "a frame piece";

/// One file's share of a frame. Its points are the particles `rows` (in that order),
/// then `end_points`; its lines index those points.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FramePiece {
    /// Local rows of the particles drawn (those this rank owns, in ascending whole-world
    /// number; every particle for one world).
    pub rows: Vec<usize>,
    /// Whole-world number of each particle of `rows`.
    pub ids: Vec<u32>,
    /// Positions (m) of the further points lines end at: bond ends this piece does not
    /// draw as particles (a ghost, or a particle of a rank that is not a neighbour).
    pub end_points: Vec<Vec3>,
    /// Whole-world number of each of `end_points`.
    pub end_ids: Vec<u32>,
    /// Intact bonds drawn: the local bond index and its two points.
    pub bonds: Vec<(usize, [u32; 2])>,
    /// Broken bonds drawn, in the order of the whole world's failure log: how each
    /// broke and its two points.
    pub broken: Vec<(FailureMode, [u32; 2])>,
    /// Bonds of the whole world broken at each particle of `rows`.
    pub broken_at: Vec<i32>,
}

impl FramePiece {
    /// All of one world: every particle, every intact bond, the whole failure log.
    pub fn whole(w: &World) -> Self {
        let n = w.len();
        let mut broken_at = vec![0i32; n];
        for f in &w.bonds().broken {
            broken_at[f.particles[0] as usize] += 1;
            broken_at[f.particles[1] as usize] += 1;
        }
        FramePiece {
            rows: (0..n).collect(),
            ids: (0..n as u32).collect(),
            end_points: Vec::new(),
            end_ids: Vec::new(),
            bonds: w.bonds().pairs.iter().copied().enumerate().collect(),
            broken: w
                .bonds()
                .broken
                .iter()
                .map(|f| (f.mode, f.particles))
                .collect(),
            broken_at,
        }
    }

    /// The number of points: the particles, then the further bond ends.
    pub fn points(&self) -> usize {
        self.rows.len() + self.end_points.len()
    }

    /// The points' positions (m), as VTK takes them: the particles' (from `w`, the
    /// world the rows index), then the further ends'.
    pub fn point_positions(&self, w: &World) -> Vec<[f64; 3]> {
        let x = &w.state().position;
        self.rows
            .iter()
            .map(|&k| x[k])
            .chain(self.end_points.iter().copied())
            .map(|p| [p.x, p.y, p.z])
            .collect()
    }

    /// Every line: the intact bonds, then the broken ones.
    pub fn lines(&self) -> Vec<[u32; 2]> {
        self.bonds
            .iter()
            .map(|b| b.1)
            .chain(self.broken.iter().map(|b| b.1))
            .collect()
    }
}

/// A piece's points as a VTK file takes them ([`FramePiece::geometry`]).
#[derive(Clone, Debug, Default)]
pub struct PieceGeometry {
    /// The particles' positions (m).
    pub points: Vec<[f64; 3]>,
    /// The particles', then the further ends', positions (m): what the lines join.
    pub bond_points: Vec<[f64; 3]>,
    /// The particles' whole-world numbers (asked for).
    pub ids: Option<Vec<i32>>,
    /// The bond points' whole-world numbers (asked for).
    pub bond_point_ids: Option<Vec<i32>>,
}

impl FramePiece {
    /// The points of this piece of `w` (the world its rows index), with their
    /// whole-world numbers if `with_ids` (a split run's pieces carry them).
    pub fn geometry(&self, w: &World, with_ids: bool) -> PieceGeometry {
        let x = &w.state().position;
        let ids = |g: &mut dyn Iterator<Item = &u32>| g.map(|&g| g as i32).collect();
        PieceGeometry {
            points: self
                .rows
                .iter()
                .map(|&k| [x[k].x, x[k].y, x[k].z])
                .collect(),
            bond_points: self.point_positions(w),
            ids: with_ids.then(|| ids(&mut self.ids.iter())),
            bond_point_ids: with_ids.then(|| ids(&mut self.ids.iter().chain(&self.end_ids))),
        }
    }
}

impl<C: Comm> DistWorld<C> {
    /// This rank's piece of a frame of the whole world ([`FramePiece`]): the particles
    /// it owns, the intact bonds whose first particle it owns, the broken bonds of the
    /// whole world's log whose first particle it owns now, and the positions of the
    /// bond ends it does not own, from its ghosts or, for a broken bond whose ends have
    /// drifted further apart than the ghosts reach, from their owners. Collective: two
    /// gathers of the failure log and of the few far ends, not of the world.
    pub fn frame_piece(&mut self) -> Result<FramePiece> {
        let me = self.comm.rank() as u32;
        let (rows, ids): (Vec<usize>, Vec<u32>) = self.owned_rows().into_iter().unzip();
        // The whole world's failure log, in the order one world logs it.
        let log = self.whole_failure_log(|f| (f.particles, f.mode))?;

        // A particle's point: its row where this rank owns it (`ids` ascends), else a
        // further end, its position from the ghosts or, past them (`far`), from its
        // owner below.
        let row_of = |g: u32| ids.binary_search(&g).ok();
        let mut end_of: HashMap<u32, u32> = HashMap::new();
        let (mut end_ids, mut end_points, mut far) = (Vec::new(), Vec::new(), Vec::new());
        let mut point_of = |g: u32| -> u32 {
            if let Some(p) = row_of(g) {
                return p as u32;
            }
            *end_of.entry(g).or_insert_with(|| {
                let p = (rows.len() + end_ids.len()) as u32;
                end_ids.push(g);
                end_points.push(match self.ids.binary_search(&g) {
                    Ok(k) => self.local.state().position[k],
                    Err(_) => {
                        far.push((g, p));
                        Vec3::zeros()
                    }
                });
                p
            })
        };
        let mut bonds = Vec::new();
        for (b, p) in self.local.bonds().pairs.iter().enumerate() {
            if self.owner[p[0] as usize] == me {
                let [gi, gj] = [self.ids[p[0] as usize], self.ids[p[1] as usize]];
                bonds.push((b, [point_of(gi), point_of(gj)]));
            }
        }
        let mut broken = Vec::new();
        let mut broken_at = vec![0i32; rows.len()];
        for &([gi, gj], mode) in &log {
            for p in [gi, gj].into_iter().filter_map(row_of) {
                broken_at[p] += 1;
            }
            if row_of(gi).is_some() {
                broken.push((mode, [point_of(gi), point_of(gj)]));
            }
        }

        // The far ends' positions, from whichever rank owns each.
        let wanted: Vec<u32> = far.iter().map(|f| f.0).collect();
        let asked = self.comm.all_gather(encode(&wanted, WHAT)?);
        let mut answer: Vec<(u32, [f64; 3])> = Vec::new();
        for b in &asked {
            for g in decode::<Vec<u32>>(b, WHAT)? {
                if let Some(p) = row_of(g) {
                    let x = self.local.state().position[rows[p]];
                    answer.push((g, [x.x, x.y, x.z]));
                }
            }
        }
        answer.sort_unstable_by_key(|a| a.0);
        answer.dedup_by_key(|a| a.0);
        let mut found: HashMap<u32, Vec3> = HashMap::new();
        for b in self.comm.all_gather(encode(&answer, WHAT)?) {
            for (g, x) in decode::<Vec<(u32, [f64; 3])>>(&b, WHAT)? {
                found.insert(g, Vec3::new(x[0], x[1], x[2]));
            }
        }
        for (g, p) in far {
            let x = found.get(&g).ok_or_else(|| {
                DembondError::Other(format!(
                    "a frame piece: no rank owns particle {g}, an end of a broken bond"
                ))
            })?;
            end_points[p as usize - rows.len()] = *x;
        }
        Ok(FramePiece {
            rows,
            ids,
            end_points,
            end_ids,
            bonds,
            broken,
            broken_at,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::{DistOptions, ThreadComm};
    use crate::engine::bond::{BondFailure, ParallelBond};
    use crate::engine::model::Material;
    use crate::engine::world::{ParticleSpec, WorldBuilder};

    /// A bonded row of 40 spheres along x, with one failure logged before the split
    /// between its two ends (as a world resumed from a checkpoint has it).
    fn row() -> World {
        let r = 0.5e-3;
        let mut b = WorldBuilder::new();
        let m = b.material(Material::THESIS_CONCRETE);
        for k in 0..40 {
            b.particle(ParticleSpec::new(
                Vec3::new(2.0 * r * k as f64, 0.0, 0.0),
                r,
                m,
            ));
        }
        b.bond = Some(ParallelBond::default());
        let mut w = b.build().unwrap();
        w.data_mut().bonds.broken.push(BondFailure {
            step: 0,
            time_s: 0.0,
            position: [0.0; 3],
            mode: FailureMode::Shear,
            sigma_max_pa: 0.0,
            tau_max_pa: 0.0,
            particles: [0, 39],
        });
        w
    }

    /// A broken bond whose ends are on ranks that are not neighbours: drawn once, by
    /// the owner of its first particle, its far end at the position its owner holds;
    /// both ends count it.
    #[test]
    fn a_broken_bond_between_far_ranks_is_drawn_with_its_far_end() {
        let whole = row();
        let pieces: Vec<FramePiece> = std::thread::scope(|s| {
            let hs: Vec<_> = ThreadComm::group(3)
                .into_iter()
                .map(|c| {
                    s.spawn(move || {
                        let opts = DistOptions {
                            axis: 0,
                            decomposition_skin_m: Some(0.1e-3),
                            ..DistOptions::default()
                        };
                        let mut d = DistWorld::new(row(), c, opts).unwrap();
                        assert_eq!(d.ghost_peers(), if d.rank() == 1 { 2 } else { 1 });
                        d.frame_piece().unwrap()
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let drawn: Vec<&FramePiece> = pieces.iter().filter(|p| !p.broken.is_empty()).collect();
        assert_eq!(drawn.len(), 1, "drawn once");
        let p = drawn[0];
        assert!(p.ids.contains(&0) && !p.ids.contains(&39));
        let [a, b] = p.broken[0].1;
        assert_eq!(p.ids[a as usize], 0);
        let far = b as usize - p.ids.len();
        assert_eq!(p.end_ids[far], 39);
        assert_eq!(p.end_points[far], whole.state().position[39]);
        for (g, n) in [(0, 1), (39, 1), (20, 0)] {
            let owner = pieces.iter().find(|p| p.ids.contains(&g)).unwrap();
            let k = owner.ids.iter().position(|&i| i == g).unwrap();
            assert_eq!(owner.broken_at[k], n, "particle {g}'s broken bonds");
        }
        let bonds: usize = pieces.iter().map(|p| p.bonds.len()).sum();
        assert_eq!(bonds, whole.bonds().len(), "every intact bond drawn once");
    }
}
