//! Particle packing generation: fill a [`Domain`] with spheres drawn from a
//! [`SizeDistribution`], by a geometric constructive method or by collective
//! rearrangement, to a chosen or the densest reachable solid fraction.
//!
//! ```
//! use dembond::pack::{pack, report, Domain, Method, PackSpec, SizeDistribution};
//! let spec = PackSpec::new(
//!     Domain::Box { size_m: [4e-3, 4e-3, 4e-3] },
//!     SizeDistribution::Mono { radius_m: 0.4e-3 },
//!     Method::Constructive,
//! );
//! let p = pack(&spec).unwrap();
//! let r = report(&p, &spec.domain, 1e-5);
//! assert!(r.packing_density > 0.4 && r.max_overlap_over_radius < 1e-9);
//! ```
//!
//! Units are SI throughout (metres). See `docs/packing.md` for the methods, their
//! sources and measured densities.

mod constructive;
pub mod distribution;
pub mod domain;
pub mod dynamic;
pub(crate) mod geom;
pub(crate) mod grid;
mod io;
pub use io::{CSV_HEADER, CSV_HEADER_MOTION, CSV_HEADER_VELOCITY, PackingMotion, read_csv_motion};
mod rearrange;
pub mod report;
mod thin;

pub mod lattice;

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};

pub use distribution::{Basis, GradingPoint, Sampler, SizeDistribution};
pub use domain::Domain;
pub use report::{PackingReport, report};

/// The bond-forming gap of the engine, MAXGAP = 0.01 mm (m): every pair of spheres
/// closer than this is bonded.
pub const MAXGAP_M: f64 = 1e-5;

/// Densest packing of equal spheres (Kepler, π / √18 ≈ 0.7405): the upper bound of a
/// target density.
pub const MAX_DENSITY: f64 = 0.74;

/// A set of spheres. Metres.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Packing {
    /// Sphere centres (m).
    pub centers: Vec<[f64; 3]>,
    /// Sphere radii (m), one per centre.
    pub radii: Vec<f64>,
}

impl Packing {
    /// Number of spheres.
    pub fn len(&self) -> usize {
        self.radii.len()
    }

    /// True when there is no sphere.
    pub fn is_empty(&self) -> bool {
        self.radii.is_empty()
    }

    /// Renumbers the spheres along a Z-order (Morton) curve through their bounding
    /// box, 21 bits per axis, ties kept in the old order. Spheres close in space then
    /// sit close in memory, so a pass over bonds or contacts (pairs sorted by index)
    /// reads its particles from cache instead of from all over the arrays: every
    /// method's packing leaves here in this order.
    pub fn sort_spatially(&mut self) {
        let n = self.len();
        if n < 2 {
            return;
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for c in &self.centers {
            for a in 0..3 {
                lo[a] = lo[a].min(c[a]);
                hi[a] = hi[a].max(c[a]);
            }
        }
        // One scale for all axes, so the curve's cells are cubes.
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        if !(extent > 0.0 && extent.is_finite()) {
            return;
        }
        let levels = ((1u64 << 21) - 1) as f64;
        let key = |c: &[f64; 3]| -> u64 {
            let mut k = 0u64;
            for a in 0..3 {
                let q = (((c[a] - lo[a]) / extent) * levels).clamp(0.0, levels) as u64;
                k |= spread_bits_3(q) << a;
            }
            k
        };
        let mut order: Vec<(u64, u32)> = self
            .centers
            .iter()
            .enumerate()
            .map(|(i, c)| (key(c), i as u32))
            .collect();
        order.sort_unstable();
        self.centers = order
            .iter()
            .map(|&(_, i)| self.centers[i as usize])
            .collect();
        self.radii = order.iter().map(|&(_, i)| self.radii[i as usize]).collect();
    }

    /// Total solid volume Σ 4/3 π r³ (m³).
    pub fn solid_volume_m3(&self) -> f64 {
        self.radii
            .iter()
            .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .sum()
    }
}

/// The low 21 bits of `x` spread to every third bit (bit k to bit 3k), for Morton keys.
fn spread_bits_3(x: u64) -> u64 {
    let mut x = x & 0x1f_ffff;
    x = (x | (x << 32)) & 0x001f_0000_0000_ffff;
    x = (x | (x << 16)) & 0x001f_0000_ff00_00ff;
    x = (x | (x << 8)) & 0x100f_00f0_0f00_f00f;
    x = (x | (x << 4)) & 0x10c3_0c30_c30c_30c3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

/// How the spheres are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Geometric advancing front: each sphere is put at the lowest free position where
    /// it touches three objects (spheres or walls). No overlap, every sphere in contact.
    Constructive,
    /// Collective rearrangement: random placement with overlaps, then FIRE relaxation
    /// of the overlap energy until every overlap is below the tolerance.
    Rearrange,
    /// Dynamic: gravity deposition with the engine itself, then settling
    /// ([`dynamic`]).
    GravityDeposition,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Method::Constructive => "constructive",
            Method::Rearrange => "rearrange",
            Method::GravityDeposition => "gravity_deposition",
        })
    }
}

/// Everything a packing is made from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PackSpec {
    /// The region to fill.
    pub domain: Domain,
    /// Particle sizes.
    pub distribution: SizeDistribution,
    /// Placement method.
    pub method: Method,
    /// RNG seed (ChaCha8): the same seed gives the same packing, bit for bit.
    #[serde(default)]
    pub seed: u64,
    /// Target solid volume fraction in (0, 0.74]; `None` packs as densely as the method
    /// gets. Reached within ±0.005 (one particle's share of the volume where that is
    /// coarser).
    #[serde(default)]
    pub target_density: Option<f64>,
    /// Gap below which two spheres count as bonded/in contact (m); default MAXGAP.
    #[serde(default = "default_bond_gap")]
    pub bond_gap_m: f64,
    /// Collective rearrangement stops when every overlap (and wall penetration) is
    /// below this fraction of the smaller radius; default 1e-4.
    #[serde(default = "default_overlap_tolerance")]
    pub overlap_tolerance: f64,
}

fn default_bond_gap() -> f64 {
    MAXGAP_M
}

fn default_overlap_tolerance() -> f64 {
    1e-4
}

impl PackSpec {
    /// A spec with seed 0, no density target, bond gap MAXGAP and overlap tolerance 1e-4.
    pub fn new(domain: Domain, distribution: SizeDistribution, method: Method) -> Self {
        Self {
            domain,
            distribution,
            method,
            seed: 0,
            target_density: None,
            bond_gap_m: MAXGAP_M,
            overlap_tolerance: default_overlap_tolerance(),
        }
    }

    /// The particle count a packing of this spec will have, about: the target solid
    /// fraction (or the densest possible) of the domain over the mean sphere volume.
    pub fn estimated_particles(&self) -> f64 {
        self.target_density.unwrap_or(MAX_DENSITY) * self.domain.volume_m3()
            / self.distribution.sampler().mean_volume_m3()
    }

    /// Check every field; the error names the first bad field and its value.
    pub fn validate(&self) -> Result<(), PackError> {
        self.domain.validate()?;
        self.distribution.validate()?;
        let rmax = self.distribution.max_radius_m();
        let fit = self.domain.largest_sphere_radius_m();
        if rmax > fit {
            return Err(PackError::Invalid {
                field: "distribution (largest radius)".into(),
                value: format!("{rmax} m"),
                reason: format!("larger than the largest sphere the domain holds, {fit} m"),
            });
        }
        if let Some(t) = self.target_density
            && !(t > 0.0 && t <= MAX_DENSITY)
        {
            return Err(PackError::Invalid {
                field: "target_density".into(),
                value: t.to_string(),
                reason: format!("must be in (0, {MAX_DENSITY}]"),
            });
        }
        // The particle count, before anything is allocated (a radius of 0.01 mm or a
        // height of 1e308 mm aborted or hung).
        if let Err(crate::DembondError::Invalid(p)) = crate::limits::current().check_particles(
            "domain and distribution (particle count)",
            self.estimated_particles(),
        ) {
            return Err(PackError::Invalid {
                field: p[0].path.clone(),
                value: p[0].value.clone(),
                reason: p[0].message.clone(),
            });
        }
        if !(self.bond_gap_m.is_finite() && self.bond_gap_m >= 0.0) {
            return Err(PackError::Invalid {
                field: "bond_gap_m".into(),
                value: self.bond_gap_m.to_string(),
                reason: "must be finite and ≥ 0".into(),
            });
        }
        if !(self.overlap_tolerance > 0.0 && self.overlap_tolerance < 0.1) {
            return Err(PackError::Invalid {
                field: "overlap_tolerance".into(),
                value: self.overlap_tolerance.to_string(),
                reason: "must be in (0, 0.1)".into(),
            });
        }
        Ok(())
    }
}

/// What can go wrong.
#[derive(Clone, Debug, PartialEq)]
pub enum PackError {
    /// A bad input value.
    Invalid {
        /// Which field (dotted path).
        field: String,
        /// The value given.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The method cannot reach the requested density.
    TargetUnreachable {
        /// Method used.
        method: Method,
        /// Requested solid fraction.
        target: f64,
        /// Best reached.
        reached: f64,
    },
    /// Reading or writing a file failed.
    Io(String),
}

impl std::fmt::Display for PackError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PackError::Invalid {
                field,
                value,
                reason,
            } => {
                write!(f, "invalid {field} = {value}: {reason}")
            }
            PackError::TargetUnreachable {
                method,
                target,
                reached,
            } => write!(
                f,
                "target_density = {target} cannot be reached by the {method} method here \
                 (it gets {reached:.4}); lower the target or use smaller particles"
            ),
            PackError::Io(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for PackError {}

/// Generate a packing. Deterministic: the same spec gives the same bits (also for any
/// rayon thread count).
pub fn pack(spec: &PackSpec) -> Result<Packing, PackError> {
    spec.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let packing = match spec.method {
        Method::Constructive => {
            // Small domains: the densest of a few independent fronts (their seeds drawn
            // from the spec's RNG), since one greedy front can lose a whole sphere to
            // the wall there. About 20 000 spheres' worth of work in all, at most 16.
            let n_est =
                0.6 * spec.domain.volume_m3() / spec.distribution.sampler().mean_volume_m3();
            let trials = ((20_000.0 / n_est.max(1.0)) as usize).clamp(1, 16);
            let mut full = Packing::default();
            let mut best = -1.0;
            for k in 0..trials {
                let mut sub = ChaCha8Rng::seed_from_u64(rand::Rng::next_u64(&mut rng));
                // Trial 0 is strictly lowest-first; the others randomise the order of
                // the front a little more each (key = z + 0.1 k r U).
                let jitter = 0.1 * k as f64;
                let p = constructive::pack(&spec.domain, &spec.distribution, jitter, &mut sub);
                let v = p.solid_volume_m3();
                if v > best {
                    best = v;
                    full = p;
                }
            }
            match spec.target_density {
                None => full,
                Some(t) => thin::thin_to_density(full, &spec.domain, t, spec.bond_gap_m, &mut rng)?,
            }
        }
        Method::Rearrange => rearrange::pack(spec, &mut rng)?,
        Method::GravityDeposition => dynamic::pack(spec, &mut rng)?,
    };
    let mut packing = packing;
    packing.sort_spatially();
    Ok(packing)
}

/// [`pack`], then [`report()`] with the spec's bond gap, the method, seed and wall time.
pub fn pack_with_report(spec: &PackSpec) -> Result<(Packing, PackingReport), PackError> {
    let t0 = std::time::Instant::now();
    let p = pack(spec)?;
    let wall = t0.elapsed().as_secs_f64();
    let mut r = report(&p, &spec.domain, spec.bond_gap_m);
    r.method = Some(spec.method);
    r.seed = Some(spec.seed);
    r.target_density = spec.target_density;
    r.wall_time_s = Some(wall);
    Ok((p, r))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn morton_bits_interleave() {
        assert_eq!(spread_bits_3(0b1), 0b1);
        assert_eq!(spread_bits_3(0b11), 0b1001);
        assert_eq!(spread_bits_3(0b101), 0b1_000_001);
        assert_eq!(spread_bits_3((1 << 21) - 1), 0x1249_2492_4924_9249);
        // Bits above 21 are dropped.
        assert_eq!(spread_bits_3(1 << 21), 0);
    }

    /// A shuffled grid comes back as the same spheres, now in Z order: the mean step
    /// between consecutive spheres is close to the grid spacing instead of a third of
    /// the box.
    #[test]
    fn spatial_sort_is_a_permutation_in_z_order() {
        let n = 16;
        let mut p = Packing::default();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for i in 0..n * n * n {
            let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
            p.centers.push([x as f64, y as f64, z as f64]);
            p.radii.push(0.1 + 1e-3 * i as f64);
        }
        let orig = p.clone();
        use rand::seq::SliceRandom;
        let mut idx: Vec<usize> = (0..p.len()).collect();
        idx.shuffle(&mut rng);
        p.centers = idx.iter().map(|&i| orig.centers[i]).collect();
        p.radii = idx.iter().map(|&i| orig.radii[i]).collect();
        let mean_step = |p: &Packing| {
            p.centers
                .windows(2)
                .map(|w| {
                    let d: f64 = (0..3).map(|a| (w[1][a] - w[0][a]).powi(2)).sum();
                    d.sqrt()
                })
                .sum::<f64>()
                / (p.len() - 1) as f64
        };
        assert!(mean_step(&p) > 5.0, "shuffled: {}", mean_step(&p));
        p.sort_spatially();
        // Z order on a 16³ grid: mean step 1.40 cells (the jumps between blocks).
        assert!(mean_step(&p) < 1.6, "sorted: {}", mean_step(&p));
        // Same spheres: each radius is unique and still beside its centre.
        for (c, r) in p.centers.iter().zip(&p.radii) {
            let i = ((r - 0.1) / 1e-3).round() as usize;
            assert_eq!(*c, orig.centers[i]);
        }
        assert_eq!(p.len(), orig.len());
        // The first sphere is the grid's corner, the last the opposite one.
        assert_eq!(p.centers[0], [0.0, 0.0, 0.0]);
        assert_eq!(p.centers[p.len() - 1], [15.0, 15.0, 15.0]);
    }
}
