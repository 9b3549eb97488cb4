//! Uniform spatial grids for neighbour queries, O(1) per query for bounded sphere sizes.
//!
//! The cell edge is chosen by the caller (normally 2 × the largest radius, so that any
//! two touching spheres are in the same or adjacent cells). Positions outside the
//! bounds are clamped to the border cells, so nothing is ever lost.

const NIL: u32 = u32::MAX;

/// Cell geometry: origin, edge, number of cells per axis.
#[derive(Clone, Debug)]
pub(crate) struct GridGeom {
    origin: [f64; 3],
    inv_cell: f64,
    dims: [usize; 3],
}

impl GridGeom {
    /// Cover `[lo, hi]` with cubic cells of edge ≥ `cell` (the edge grows if there would
    /// be more than `max_cells` cells).
    pub(crate) fn new(lo: [f64; 3], hi: [f64; 3], cell: f64, max_cells: usize) -> Self {
        let mut cell = cell;
        loop {
            let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / cell).floor() as usize).max(1));
            if dims[0] * dims[1] * dims[2] <= max_cells.max(1) {
                // Stretch to cover exactly: edge = extent / dims ≥ requested cell.
                let edge = (0..3)
                    .map(|k| (hi[k] - lo[k]) / dims[k] as f64)
                    .fold(cell, f64::max);
                let dims = [0, 1, 2].map(|k| (((hi[k] - lo[k]) / edge).ceil() as usize).max(1));
                return Self {
                    origin: lo,
                    inv_cell: 1.0 / edge,
                    dims,
                };
            }
            cell *= 1.26;
        }
    }

    #[inline]
    fn coord(&self, x: f64, k: usize) -> usize {
        let c = ((x - self.origin[k]) * self.inv_cell).floor();
        if c <= 0.0 {
            0
        } else {
            (c as usize).min(self.dims[k] - 1)
        }
    }

    #[inline]
    pub(crate) fn cell_of(&self, p: &[f64; 3]) -> usize {
        let (i, j, k) = (
            self.coord(p[0], 0),
            self.coord(p[1], 1),
            self.coord(p[2], 2),
        );
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    pub(crate) fn n_cells(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// Call `f(cell_index)` for every cell overlapping the cube of half-side `reach`
    /// around `p`, in a fixed order (z, then y, then x).
    #[inline]
    pub(crate) fn for_cells_near(&self, p: &[f64; 3], reach: f64, mut f: impl FnMut(usize)) {
        let lo = [0, 1, 2].map(|k| self.coord(p[k] - reach, k));
        let hi = [0, 1, 2].map(|k| self.coord(p[k] + reach, k));
        for k in lo[2]..=hi[2] {
            for j in lo[1]..=hi[1] {
                let row = (k * self.dims[1] + j) * self.dims[0];
                for i in lo[0]..=hi[0] {
                    f(row + i);
                }
            }
        }
    }
}

/// A grid one can insert into one sphere at a time (linked lists per cell).
#[derive(Clone, Debug)]
pub(crate) struct DynGrid {
    pub(crate) geom: GridGeom,
    head: Vec<u32>,
    next: Vec<u32>,
}

impl DynGrid {
    pub(crate) fn new(geom: GridGeom) -> Self {
        let n = geom.n_cells();
        Self {
            geom,
            head: vec![NIL; n],
            next: Vec::new(),
        }
    }

    /// Insert sphere `id` (ids must be inserted as 0, 1, 2, …) at `p`.
    pub(crate) fn insert(&mut self, id: u32, p: &[f64; 3]) {
        debug_assert_eq!(id as usize, self.next.len());
        let c = self.geom.cell_of(p);
        self.next.push(self.head[c]);
        self.head[c] = id;
    }

    /// Call `f(id)` for every sphere in the cells within `reach` of `p`.
    #[inline]
    pub(crate) fn for_near(&self, p: &[f64; 3], reach: f64, mut f: impl FnMut(u32)) {
        self.geom.for_cells_near(p, reach, |c| {
            let mut i = self.head[c];
            while i != NIL {
                f(i);
                i = self.next[i as usize];
            }
        });
    }
}

/// A static cell list built by counting sort: `order[start[c]..start[c + 1]]` are the
/// spheres in cell `c`, in increasing id order (deterministic).
#[derive(Clone, Debug)]
pub(crate) struct CellList {
    pub(crate) geom: GridGeom,
    start: Vec<u32>,
    order: Vec<u32>,
}

impl CellList {
    pub(crate) fn build(geom: GridGeom, centers: &[[f64; 3]]) -> Self {
        let n = geom.n_cells();
        let cells: Vec<u32> = centers.iter().map(|p| geom.cell_of(p) as u32).collect();
        let mut start = vec![0u32; n + 1];
        for &c in &cells {
            start[c as usize + 1] += 1;
        }
        for c in 0..n {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0u32; centers.len()];
        for (i, &c) in cells.iter().enumerate() {
            order[fill[c as usize] as usize] = i as u32;
            fill[c as usize] += 1;
        }
        Self { geom, start, order }
    }

    /// Call `f(id)` for every sphere in the cells within `reach` of `p`.
    #[inline]
    pub(crate) fn for_near(&self, p: &[f64; 3], reach: f64, mut f: impl FnMut(u32)) {
        self.geom.for_cells_near(p, reach, |c| {
            for &i in &self.order[self.start[c] as usize..self.start[c + 1] as usize] {
                f(i);
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cell_list_finds_all_neighbours() {
        let pts: Vec<[f64; 3]> = (0..200)
            .map(|i| {
                let t = i as f64;
                [
                    (t * 0.37).sin() * 5.0,
                    (t * 0.71).cos() * 5.0,
                    (t * 0.13) % 10.0,
                ]
            })
            .collect();
        let g = GridGeom::new([-5.0, -5.0, 0.0], [5.0, 5.0, 10.0], 1.0, 1 << 20);
        let cl = CellList::build(g.clone(), &pts);
        let mut dg = DynGrid::new(g);
        for (i, p) in pts.iter().enumerate() {
            dg.insert(i as u32, p);
        }
        for p in &pts {
            let mut a = Vec::new();
            cl.for_near(p, 1.0, |j| {
                let q = pts[j as usize];
                if (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>() <= 1.0 {
                    a.push(j)
                }
            });
            let brute: Vec<u32> = (0..pts.len() as u32)
                .filter(|&j| {
                    let q = pts[j as usize];
                    (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>() <= 1.0
                })
                .collect();
            a.sort();
            assert_eq!(a, brute);
            let mut b = Vec::new();
            dg.for_near(p, 1.0, |j| {
                let q = pts[j as usize];
                if (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>() <= 1.0 {
                    b.push(j)
                }
            });
            b.sort();
            assert_eq!(b, brute);
        }
    }
}
