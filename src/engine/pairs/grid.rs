//! A binned pair source: the particles sorted into a grid of cubic cells at least as
//! wide as the largest sphere plus the reach, each particle's pairs found in its own
//! and the 26 cells around it (the cell list of LAMMPS's and LIGGGHTS's `neighbor ...
//! bin`). Every pair of spheres closer than the reach has its centres less than
//! 2 r_max + reach apart, so it lies in neighbouring cells.
//!
//! It keeps no state between calls but its buffers, and lists exactly what the other
//! sources list (every pair whose exact gap is below the reach), so a run's bits do
//! not depend on it. The work is split by blocks of particles over the rayon pool,
//! each block's pairs in particle order, so the list comes out sorted and the same on
//! any thread count.
//!
//! Included: [`GridPairSource`]. Not included: the other sources and the trait
//! ([`super`]).

use super::{Candidates, PairSource, plate_in_reach, prediction_m, spheres_in_reach};
use crate::engine::contact::PlateView;
use crate::engine::state::Vec3;
use rapier3d::prelude::RigidBodyHandle;
use rayon::prelude::*;

/// Particles per task.
const BLOCK: usize = 1024;

/// At most this many cells per particle (plus 64): a world whose particles are spread
/// far apart gets wider cells rather than a grid mostly empty.
const CELLS_PER_PARTICLE: f64 = 4.0;

/// Candidate pairs from a grid of cells ([`self`]). The particle handles are its
/// owner's ([`PairSource::particle_handles`]).
pub struct GridPairSource {
    handles: Vec<RigidBodyHandle>,
    /// Each cell's first entry in `sorted`; one more than the cells.
    pub(super) start: Vec<u32>,
    /// The particles, cell by cell, in index order within a cell.
    sorted: Vec<u32>,
    /// Each particle's cell.
    cell: Vec<u32>,
}

/// The grid: its origin (m), cell width (m) and cells along each axis.
#[derive(Clone, Copy)]
struct Grid {
    lo: Vec3,
    width: f64,
    dims: [usize; 3],
}

impl Grid {
    /// A grid over `position` with cells at least `width` (m) wide. Coordinates that
    /// are not finite are left out of its box (`coords` puts them in an edge cell,
    /// where the exact test, false for them, drops them).
    fn over(position: &[Vec3], width: f64) -> Grid {
        let none = || (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
        let (lo, hi) = position
            .par_iter()
            .filter(|x| x.iter().all(|c| c.is_finite()))
            .fold(none, |(lo, hi), x| (lo.inf(x), hi.sup(x)))
            .reduce(none, |a, b| (a.0.inf(&b.0), a.1.sup(&b.1)));
        if !(lo.iter().all(|c| c.is_finite()) && width.is_finite() && width > 0.0) {
            return Grid {
                lo: Vec3::zeros(),
                width: 1.0,
                dims: [1, 1, 1],
            };
        }
        let extent = hi - lo;
        let cells = |w: f64| extent.map(|e| (e / w).floor() + 1.0);
        let most = CELLS_PER_PARTICLE * position.len() as f64 + 64.0;
        let mut width = width;
        let mut n = cells(width);
        while n.x * n.y * n.z > most {
            width *= ((n.x * n.y * n.z) / most).cbrt().max(1.01);
            n = cells(width);
        }
        Grid {
            lo,
            width,
            dims: [n.x as usize, n.y as usize, n.z as usize],
        }
    }

    /// The cell coordinates of `x`.
    fn coords(&self, x: &Vec3) -> [usize; 3] {
        let c = |k: usize| {
            let v = ((x[k] - self.lo[k]) / self.width).floor();
            (v.max(0.0) as usize).min(self.dims[k] - 1)
        };
        [c(0), c(1), c(2)]
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }
}

impl GridPairSource {
    /// A source whose particle `k` is the body `handles[k]`.
    pub fn new(handles: Vec<RigidBodyHandle>) -> Self {
        GridPairSource {
            handles,
            start: Vec::new(),
            sorted: Vec::new(),
            cell: Vec::new(),
        }
    }

    /// Sorts the particles into `grid`'s cells (a counting sort: index order within a
    /// cell).
    fn bin(&mut self, grid: &Grid, position: &[Vec3]) {
        let cells = grid.dims.iter().product::<usize>();
        position
            .par_iter()
            .map(|x| grid.index(grid.coords(x)) as u32)
            .collect_into_vec(&mut self.cell);
        self.start.clear();
        self.start.resize(cells + 1, 0);
        for &c in &self.cell {
            self.start[c as usize + 1] += 1;
        }
        for k in 0..cells {
            self.start[k + 1] += self.start[k];
        }
        self.sorted.clear();
        self.sorted.resize(position.len(), 0);
        let mut next = self.start.clone();
        for (i, &c) in self.cell.iter().enumerate() {
            let slot = &mut next[c as usize];
            self.sorted[*slot as usize] = i as u32;
            *slot += 1;
        }
    }
}

impl PairSource for GridPairSource {
    fn candidates(
        &mut self,
        position: &[Vec3],
        radius: &[f64],
        plates: &[PlateView],
        skin_m: f64,
    ) -> Candidates {
        let reach = prediction_m(skin_m);
        let n = position.len();
        if n == 0 {
            return Candidates::default();
        }
        let r_max = radius.iter().copied().fold(0.0f64, f64::max);
        // Widened past rounding, so two centres closer than it are at most a cell apart.
        let grid = Grid::over(position, (2.0 * r_max + reach) * (1.0 + 1e-9) + 1e-12);
        self.bin(&grid, position);
        let (start, sorted) = (&self.start, &self.sorted);
        let blocks: Vec<Candidates> = (0..n.div_ceil(BLOCK))
            .into_par_iter()
            .map(|blk| {
                let (mut spheres, mut on_plates) = (Vec::new(), Vec::new());
                let mut near: Vec<u32> = Vec::new();
                for i in blk * BLOCK..((blk + 1) * BLOCK).min(n) {
                    let (xi, ri) = (position[i], radius[i]);
                    let c = grid.coords(&xi);
                    near.clear();
                    for z in c[2].saturating_sub(1)..=(c[2] + 1).min(grid.dims[2] - 1) {
                        for y in c[1].saturating_sub(1)..=(c[1] + 1).min(grid.dims[1] - 1) {
                            let row = grid.index([0, y, z]);
                            let x0 = c[0].saturating_sub(1);
                            let x1 = (c[0] + 1).min(grid.dims[0] - 1);
                            let (a, b) = (start[row + x0] as usize, start[row + x1 + 1] as usize);
                            for &j in &sorted[a..b] {
                                let ju = j as usize;
                                if ju <= i {
                                    continue;
                                }
                                // A pair clearly beyond reach is dropped on its squared
                                // distance; the rest take the other sources' exact test.
                                let far = ri + radius[ju] + reach;
                                if (position[ju] - xi).norm_squared() <= far * far * (1.0 + 1e-9)
                                    && spheres_in_reach(position, radius, i, ju, reach)
                                {
                                    near.push(j);
                                }
                            }
                        }
                    }
                    near.sort_unstable();
                    spheres.extend(near.iter().map(|&j| [i as u32, j]));
                    for (k, p) in plates.iter().enumerate() {
                        if plate_in_reach(position, radius, i, p, reach) {
                            on_plates.push([i as u32, k as u32]);
                        }
                    }
                }
                Candidates {
                    spheres,
                    plates: on_plates,
                }
            })
            .collect();
        let mut out = Candidates {
            spheres: Vec::with_capacity(blocks.iter().map(|b| b.spheres.len()).sum()),
            plates: Vec::new(),
        };
        for b in blocks {
            out.spheres.extend_from_slice(&b.spheres);
            out.plates.extend_from_slice(&b.plates);
        }
        out
    }

    fn particle_handles(&self) -> Vec<RigidBodyHandle> {
        self.handles.clone()
    }
}
