//! Packing statistics: density, overlaps, coordination, bonds.

use serde::Serialize;

use super::grid::{CellList, GridGeom};
use super::{Domain, Method, Packing};

/// What a packing is like. Keys carry their units; ratios are dimensionless.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PackingReport {
    /// Method that made it (when known).
    pub method: Option<Method>,
    /// RNG seed (when known).
    pub seed: Option<u64>,
    /// Requested solid fraction (when one was asked).
    pub target_density: Option<f64>,
    /// Number of spheres.
    pub particle_count: usize,
    /// Domain volume (m³).
    pub domain_volume_m3: f64,
    /// Σ 4/3 π r³ (m³).
    pub solid_volume_m3: f64,
    /// Solid volume / domain volume (thesis eq. 23, as a fraction, not %).
    pub packing_density: f64,
    /// Largest overlap (r_i + r_j − |x_i − x_j|) over the smaller radius of the pair;
    /// 0 when no pair overlaps.
    pub max_overlap_over_radius: f64,
    /// Mean of that ratio over the overlapping pairs (0 when none).
    pub mean_overlap_over_radius: f64,
    /// Number of overlapping pairs (overlap > 0).
    pub overlapping_pairs: usize,
    /// Largest protrusion through a wall over the sphere's radius (0 when none).
    pub max_wall_penetration_over_radius: f64,
    /// The gap used for contacts and bonds (m).
    pub bond_gap_m: f64,
    /// Pairs with gap ≤ bond_gap_m: the bonds the engine would form.
    pub bonded_pairs: usize,
    /// Mean coordination number at bond_gap_m: 2 × bonded_pairs / particle_count.
    pub mean_coordination: f64,
    /// Spheres with no neighbour within bond_gap_m.
    pub isolated_particles: usize,
    /// Smallest radius (m).
    pub min_radius_m: f64,
    /// Largest radius (m).
    pub max_radius_m: f64,
    /// Mean radius by number (m).
    pub mean_radius_m: f64,
    /// Time taken to generate (s), when measured.
    pub wall_time_s: Option<f64>,
}

/// Pairs `(i, j, gap_m)` with `i < j` and gap ≤ `max_gap_m`, in a deterministic order.
pub(crate) fn close_pairs(p: &Packing, max_gap_m: f64) -> Vec<(u32, u32, f64)> {
    let n = p.len();
    if n == 0 {
        return Vec::new();
    }
    let r_max = p.radii.iter().copied().fold(0.0, f64::max);
    let r_min = p.radii.iter().copied().fold(f64::INFINITY, f64::min);
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for c in &p.centers {
        for k in 0..3 {
            lo[k] = lo[k].min(c[k]);
            hi[k] = hi[k].max(c[k]);
        }
    }
    for k in 0..3 {
        hi[k] = hi[k].max(lo[k] + 2.0 * r_max);
    }
    let ext = (0..3).map(|k| hi[k] - lo[k]).product::<f64>();
    let max_cells = ((ext / (r_min * r_min * r_min)) as usize).clamp(1, (4 * n).max(1 << 20));
    let reach = 2.0 * r_max + max_gap_m;
    let geom = GridGeom::new(lo, hi, reach, max_cells);
    let cl = CellList::build(geom, &p.centers);
    let mut out = Vec::new();
    for i in 0..n {
        let ci = p.centers[i];
        let ri = p.radii[i];
        cl.for_near(&ci, ri + r_max + max_gap_m, |j| {
            let j = j as usize;
            if j <= i {
                return;
            }
            let cj = p.centers[j];
            let d = ((ci[0] - cj[0]).powi(2) + (ci[1] - cj[1]).powi(2) + (ci[2] - cj[2]).powi(2))
                .sqrt();
            let gap = d - ri - p.radii[j];
            if gap <= max_gap_m {
                out.push((i as u32, j as u32, gap));
            }
        });
    }
    out.sort_unstable_by_key(|&(i, j, _)| (i, j));
    out
}

/// Measure a packing in `domain`, counting as bonded every pair with gap ≤ `bond_gap_m`
/// (the engine's MAXGAP is [`super::MAXGAP_M`]). Method, seed and time are left `None`.
pub fn report(p: &Packing, domain: &Domain, bond_gap_m: f64) -> PackingReport {
    let n = p.len();
    let solid = p.solid_volume_m3();
    let vol = domain.volume_m3();
    let pairs = close_pairs(p, bond_gap_m);
    let mut max_ov: f64 = 0.0;
    let mut sum_ov = 0.0;
    let mut n_ov = 0;
    let mut deg = vec![0u32; n];
    for &(i, j, gap) in &pairs {
        deg[i as usize] += 1;
        deg[j as usize] += 1;
        if gap < 0.0 {
            let rel = -gap / p.radii[i as usize].min(p.radii[j as usize]);
            max_ov = max_ov.max(rel);
            sum_ov += rel;
            n_ov += 1;
        }
    }
    let max_wall = p
        .centers
        .iter()
        .zip(&p.radii)
        .map(|(c, &r)| (-domain.wall_gap_m(c, r) / r).max(0.0))
        .fold(0.0, f64::max);
    let (mut rmin, mut rmax, mut rsum) = (f64::INFINITY, 0.0f64, 0.0);
    for &r in &p.radii {
        rmin = rmin.min(r);
        rmax = rmax.max(r);
        rsum += r;
    }
    let nf = n.max(1) as f64;
    PackingReport {
        method: None,
        seed: None,
        target_density: None,
        particle_count: n,
        domain_volume_m3: vol,
        solid_volume_m3: solid,
        packing_density: solid / vol,
        max_overlap_over_radius: max_ov,
        mean_overlap_over_radius: if n_ov > 0 { sum_ov / n_ov as f64 } else { 0.0 },
        overlapping_pairs: n_ov,
        max_wall_penetration_over_radius: max_wall,
        bond_gap_m,
        bonded_pairs: pairs.len(),
        mean_coordination: 2.0 * pairs.len() as f64 / nf,
        isolated_particles: deg.iter().filter(|&&d| d == 0).count(),
        min_radius_m: if n > 0 { rmin } else { 0.0 },
        max_radius_m: rmax,
        mean_radius_m: rsum / nf,
        wall_time_s: None,
    }
}
