//! The triaxial test's flexible membrane: a confining pressure p on a cylinder's
//! mantle, applied as forces on its outermost particles and kept at p as the specimen
//! bulges. Not here: the test's stages and measurements ([`super::cylinder`]).
//!
//! The mantle is divided into cells, `n_theta` sectors around the axis (z, through
//! x = y = 0) and `n_z` equal slices of the current height between the plates. In each
//! cell the particle reaching farthest from the axis, at ρ + r (ρ its centre's radial
//! distance, r its radius), carries the membrane there. It receives the inward radial
//! force p · R Δθ Δz: the pressure times the cell's area of a membrane wrapped at the
//! local envelope R, the largest reach of the cell and its eight neighbours (a membrane
//! spans a recessed particle at its neighbours' radius; drawn at each cell's own reach,
//! the area came out 8 % below the gauge's on the quick specimen, at the largest of
//! five cells 2.7 %). The cells are redrawn every step, so the area follows the bulging
//! specimen. The total is then p times the current mantle area, (Σ (ρ + r)) Δθ Δz ≈
//! 2π R̄ H. A rigid sleeve or a servo wall would hold the specimen's *radius*, not its
//! pressure, and it could not bulge unevenly (the barrelling that a flexible membrane
//! lets show). The cells are as wide and tall as a particle diameter, as in bonded-DEM
//! membrane models that load boundary particles by a tributary area (Cil & Alshibli
//! 2012; de Bono, McDowell & Wanatowski 2012). Every cell is a full sector from the axis
//! out, so it holds a particle whatever the packing.
//!
//! Determinism: particles are visited in index order and the farthest one wins (the
//! first on ties), so the forces do not depend on threads; split over ranks, the
//! ranks' cells are merged by the same rule ([`Membrane::apply_split`]), so they do not
//! depend on the ranks either.

use crate::engine::state::Vec3;
use serde::{Deserialize, Serialize};

/// A flexible membrane at pressure `pressure_pa` on a cylinder's mantle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Membrane {
    /// Confining pressure p (Pa).
    pub pressure_pa: f64,
    /// Sectors around the axis.
    pub n_theta: usize,
    /// Slices along the height.
    pub n_z: usize,
}

/// What the membrane applied in one step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MembraneLoad {
    /// The mantle's area as the cells draw it, Σ R Δθ Δz (m²).
    pub area_m2: f64,
    /// The sum of the radial forces' magnitudes (N).
    pub radial_force_n: f64,
    /// Cells whose force was applied (a particle may carry an empty neighbour's).
    pub particles: usize,
}

impl Membrane {
    /// A membrane for a cylinder of radius `radius_m` and height `height_m` of
    /// particles of radius `particle_radius_m`: cells about one particle diameter wide
    /// and tall.
    pub fn new(pressure_pa: f64, radius_m: f64, height_m: f64, particle_radius_m: f64) -> Self {
        let d = 2.0 * particle_radius_m;
        Membrane {
            pressure_pa,
            n_theta: ((2.0 * std::f64::consts::PI * radius_m / d).round() as usize).max(8),
            n_z: ((height_m / d).round() as usize).max(2),
        }
    }

    /// Writes the membrane's force on every particle into `force` (zero for those not
    /// carrying it) for the specimen between the plates' faces at `z_bottom_m` and
    /// `z_top_m`; `cells` is scratch space kept between calls.
    pub fn apply(
        &self,
        position: &[Vec3],
        radius: &[f64],
        z_bottom_m: f64,
        z_top_m: f64,
        force: &mut [Vec3],
        cells: &mut Vec<(f64, u32)>,
    ) -> MembraneLoad {
        let every = |k: usize| Some(k as u32);
        self.fill_cells(position, radius, every, z_bottom_m, z_top_m, cells);
        self.forces_from_cells(cells, z_bottom_m, z_top_m, force, |k| {
            Some((k as usize, position[k as usize]))
        })
    }

    /// [`Membrane::apply`] on a world split over ranks: each rank draws the cells
    /// of the particles it owns, every rank merges every rank's (the farthest reach
    /// wins, the lowest global index on ties: what one pass in index order picks), and
    /// each sets the forces on its own particles. The forces and the load are those of
    /// [`Membrane::apply`] on the whole world, bit for bit. Collective.
    pub fn apply_split<C: crate::dist::Comm>(
        &self,
        d: &mut crate::dist::DistWorld<C>,
        z_bottom_m: f64,
        z_top_m: f64,
        force: &mut [Vec3],
        cells: &mut Vec<(f64, u32)>,
    ) -> MembraneLoad {
        {
            let (w, ids) = (d.local(), d.global_ids());
            let (x, r) = (&w.state().position, &w.model().radius);
            let owned = |k: usize| d.owns(k).then(|| ids[k]);
            self.fill_cells(x, r, owned, z_bottom_m, z_top_m, cells);
        }
        let mut mine = Vec::with_capacity(12 * cells.len());
        for &(reach, id) in cells.iter() {
            mine.extend_from_slice(&reach.to_le_bytes());
            mine.extend_from_slice(&id.to_le_bytes());
        }
        for buf in d.comm().all_gather(mine) {
            for (c, b) in cells.iter_mut().zip(buf.chunks_exact(12)) {
                let reach = f64::from_le_bytes(b[..8].try_into().expect("8 bytes"));
                let id = u32::from_le_bytes(b[8..].try_into().expect("4 bytes"));
                if reach > c.0 || (reach == c.0 && id < c.1) {
                    *c = (reach, id);
                }
            }
        }
        let (x, ids) = (&d.local().state().position, d.global_ids());
        self.forces_from_cells(cells, z_bottom_m, z_top_m, force, |g| {
            let k = ids.binary_search(&g).ok()?;
            d.owns(k).then(|| (k, x[k]))
        })
    }

    /// Each cell's farthest-reaching particle among those `id` gives a global index
    /// (`None`: not this rank's), visited in index order (the first wins on ties):
    /// `(ρ + r, its global index)`, or `(-∞, u32::MAX)` for a cell with none.
    fn fill_cells(
        &self,
        position: &[Vec3],
        radius: &[f64],
        id: impl Fn(usize) -> Option<u32>,
        z_bottom_m: f64,
        z_top_m: f64,
        cells: &mut Vec<(f64, u32)>,
    ) {
        let (nt, nz) = (self.n_theta, self.n_z);
        let dtheta = 2.0 * std::f64::consts::PI / nt as f64;
        let dz = (z_top_m - z_bottom_m) / nz as f64;
        cells.clear();
        cells.resize(nt * nz, (f64::NEG_INFINITY, u32::MAX));
        for (k, (x, &r)) in position.iter().zip(radius).enumerate() {
            let Some(g) = id(k) else {
                continue;
            };
            let rho = x.x.hypot(x.y);
            let theta = x.y.atan2(x.x).rem_euclid(2.0 * std::f64::consts::PI);
            let it = ((theta / dtheta) as usize).min(nt - 1);
            let iz = (((x.z - z_bottom_m) / dz).floor().max(0.0) as usize).min(nz - 1);
            let c = &mut cells[iz * nt + it];
            if rho + r > c.0 {
                *c = (rho + r, g);
            }
        }
    }

    /// The forces of the drawn `cells` on the particles `local` finds (their index in
    /// `force` and position, by global index; `None` for a particle held elsewhere),
    /// and the load over every cell.
    fn forces_from_cells(
        &self,
        cells: &[(f64, u32)],
        z_bottom_m: f64,
        z_top_m: f64,
        force: &mut [Vec3],
        local: impl Fn(u32) -> Option<(usize, Vec3)>,
    ) -> MembraneLoad {
        let (nt, nz) = (self.n_theta, self.n_z);
        let dtheta = 2.0 * std::f64::consts::PI / nt as f64;
        let dz = (z_top_m - z_bottom_m) / nz as f64;
        force.iter_mut().for_each(|f| *f = Vec3::zeros());
        let mut load = MembraneLoad::default();
        for (c, &(_, own)) in cells.iter().enumerate() {
            // The membrane spans a recessed particle, or a cell no particle's centre
            // falls in (a sector one diameter wide holds about 0.25 R/r centres, so a
            // few percent of them are empty on a small specimen), at its neighbours'
            // reach: the cell's area is drawn at the largest reach of the cell and the
            // eight cells around it, and an empty cell's force goes to the particle
            // reaching that far.
            let (iz, it) = (c / nt, c % nt);
            let mut best = (f64::NEG_INFINITY, u32::MAX);
            for jz in [iz.saturating_sub(1), iz, (iz + 1).min(nz - 1)] {
                for jt in [(it + nt - 1) % nt, it, (it + 1) % nt] {
                    let n = cells[jz * nt + jt];
                    if n.0 > best.0 {
                        best = n;
                    }
                }
            }
            let (reach, k) = (best.0, if own == u32::MAX { best.1 } else { own });
            if k == u32::MAX {
                continue;
            }
            let area = reach * dtheta * dz;
            let magnitude = self.pressure_pa * area;
            if let Some((i, x)) = local(k) {
                let rho = x.x.hypot(x.y);
                if rho > 0.0 {
                    force[i] += Vec3::new(-x.x / rho, -x.y / rho, 0.0) * magnitude;
                }
            }
            load.area_m2 += area;
            load.radial_force_n += magnitude;
            load.particles += 1;
        }
        load
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a ring of particles at radius R (one per sector and slice), the membrane's
    /// total radial force is p times the cylinder's area 2π (R + r) H, and each force
    /// points at the axis.
    #[test]
    fn total_force_is_pressure_times_mantle_area() {
        let (rad, h, r, p) = (25e-3, 80e-3, 1.25e-3, 5e6);
        let m = Membrane::new(p, rad, h, r);
        let mut x = Vec::new();
        for iz in 0..m.n_z {
            for it in 0..m.n_theta {
                let th = (it as f64 + 0.5) / m.n_theta as f64 * 2.0 * std::f64::consts::PI;
                let z = (iz as f64 + 0.5) / m.n_z as f64 * h;
                x.push(Vec3::new(rad * th.cos(), rad * th.sin(), z));
                // An inner particle in the same cell carries nothing.
                x.push(Vec3::new(0.5 * rad * th.cos(), 0.5 * rad * th.sin(), z));
            }
        }
        let radius = vec![r; x.len()];
        let mut f = vec![Vec3::zeros(); x.len()];
        let load = m.apply(&x, &radius, 0.0, h, &mut f, &mut Vec::new());
        let mantle = 2.0 * std::f64::consts::PI * (rad + r) * h;
        assert!(
            (load.area_m2 / mantle - 1.0).abs() < 1e-12,
            "{} {}",
            load.area_m2,
            mantle
        );
        assert!((load.radial_force_n / (p * mantle) - 1.0).abs() < 1e-12);
        assert_eq!(load.particles, m.n_z * m.n_theta);
        for (k, fk) in f.iter().enumerate() {
            if k % 2 == 1 {
                assert_eq!(*fk, Vec3::zeros());
            } else {
                let inward = -Vec3::new(x[k].x, x[k].y, 0.0).normalize();
                assert!((fk.normalize() - inward).norm() < 1e-12);
            }
        }
        // Bulged by 5 %: the area, and so the force, follows.
        let bulged: Vec<Vec3> = x
            .iter()
            .map(|v| Vec3::new(1.05 * v.x, 1.05 * v.y, v.z))
            .collect();
        let load = m.apply(&bulged, &radius, 0.0, h, &mut f, &mut Vec::new());
        let mantle = 2.0 * std::f64::consts::PI * (1.05 * rad + r) * h;
        assert!((load.radial_force_n / (p * mantle) - 1.0).abs() < 1e-12);
    }
}
