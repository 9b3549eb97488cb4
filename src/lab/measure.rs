//! Measurements of a uniaxial compression test (thesis eqs. 29–36; model.md §5).
//!
//! - stress σ = F / A₀ (eq. 29), strain ε = δ / L₀ (eq. 30), both positive in
//!   compression;
//! - lateral gauge (eqs. 31–34): D, the mean distance between the centres of the
//!   outermost particles on two diameters (x and y) at three sections (top, middle,
//!   bottom), and h, the distance between the topmost and bottommost particles; radial
//!   strain ε_r = ΔD / D₀ (positive for expansion), axial ε_h = −Δh / h₀ (positive in
//!   compression); Poisson's ratio ν = ε_r / ε_h;
//! - volumetric strain e = ε_h − 2 ε_r (eqs. 35–36 with compaction positive);
//! - a surface fit: the mean radial strain of every surface particle (centre within
//!   two radii of the mantle, away from the plates).

use crate::engine::state::Vec3;

/// The particles the thesis's gauge follows, chosen once at the start.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct LateralGauge {
    /// Pairs of outermost particles on the x and y diameters at three sections.
    pub diameter_pairs: Vec<[usize; 2]>,
    /// Topmost and bottommost particles.
    pub top: usize,
    /// Bottommost particle.
    pub bottom: usize,
    /// Surface particles used for the surface fit.
    pub surface: Vec<usize>,
    /// Initial D (m).
    pub d0: f64,
    /// Initial h (m).
    pub h0: f64,
    /// Initial radial distance of each surface particle (m).
    pub surface_r0: Vec<f64>,
}

impl LateralGauge {
    /// Chooses the gauge particles of a cylinder of radius `cyl_radius` whose base is
    /// at `z0` and top at `z1` (axis z through x = y = 0).
    pub fn new(position: &[Vec3], radius: &[f64], cyl_radius: f64, z0: f64, z1: f64) -> Self {
        let h = z1 - z0;
        let r_mean = radius.iter().sum::<f64>() / radius.len().max(1) as f64;
        let band = 2.0 * r_mean;
        let mut pairs = Vec::new();
        for frac in [0.9, 0.5, 0.1] {
            let zc = z0 + frac * h;
            for axis in 0..2 {
                let other = 1 - axis;
                let mut lo: Option<(f64, usize)> = None;
                let mut hi: Option<(f64, usize)> = None;
                for (k, x) in position.iter().enumerate() {
                    if (x.z - zc).abs() > band || x[other].abs() > band {
                        continue;
                    }
                    let c = x[axis];
                    if lo.is_none_or(|(v, _)| c < v) {
                        lo = Some((c, k));
                    }
                    if hi.is_none_or(|(v, _)| c > v) {
                        hi = Some((c, k));
                    }
                }
                if let (Some((_, a)), Some((_, b))) = (lo, hi)
                    && a != b
                {
                    pairs.push([a, b]);
                }
            }
        }
        let (top, bottom) = topmost_and_bottommost(position);
        let surface: Vec<usize> = (0..position.len())
            .filter(|&k| {
                let x = &position[k];
                let rho = (x.x * x.x + x.y * x.y).sqrt();
                rho > cyl_radius - 2.0 * radius[k] && x.z > z0 + 0.1 * h && x.z < z1 - 0.1 * h
            })
            .collect();
        let surface_r0 = surface
            .iter()
            .map(|&k| (position[k].x.powi(2) + position[k].y.powi(2)).sqrt())
            .collect();
        let mut g = LateralGauge {
            diameter_pairs: pairs,
            top,
            bottom,
            surface,
            d0: 0.0,
            h0: 0.0,
            surface_r0,
        };
        g.d0 = g.diameter(position);
        g.h0 = position[top].z - position[bottom].z;
        g
    }

    /// The gauge of a Brazilian disc lying with its axis along y between `z0` and `z1`
    /// (loaded along z): D is the horizontal diameter, between the outermost particles
    /// along x within two mean radii of the centre line (z = (z0 + z1)/2, y = 0), so
    /// ε_r is the disc's lateral expansion across the loaded diameter; h is the loaded
    /// diameter between the topmost and bottommost particles. There is no surface fit
    /// (its strain is NaN).
    pub fn across_disc(position: &[Vec3], radius: &[f64], z0: f64, z1: f64) -> Self {
        let r_mean = radius.iter().sum::<f64>() / radius.len().max(1) as f64;
        let band = 2.0 * r_mean;
        let zc = 0.5 * (z0 + z1);
        let near: Vec<usize> = (0..position.len())
            .filter(|&k| (position[k].z - zc).abs() <= band && position[k].y.abs() <= band)
            .collect();
        let by_x = |a: &usize, b: &usize| position[*a].x.total_cmp(&position[*b].x);
        let mut g = LateralGauge::default();
        if let (Some(a), Some(b)) = (
            near.iter().copied().min_by(by_x),
            near.iter().copied().max_by(by_x),
        ) && a != b
        {
            g.diameter_pairs.push([a, b]);
        }
        (g.top, g.bottom) = topmost_and_bottommost(position);
        g.d0 = g.diameter(position);
        g.h0 = position[g.top].z - position[g.bottom].z;
        g
    }

    /// The mean diameter D (m) of the gauge pairs.
    pub fn diameter(&self, position: &[Vec3]) -> f64 {
        let n = self.diameter_pairs.len().max(1) as f64;
        self.diameter_pairs
            .iter()
            .map(|&[a, b]| (position[b] - position[a]).xy().norm())
            .sum::<f64>()
            / n
    }

    /// The particles the gauge reads, sorted, each once.
    pub fn particles(&self) -> Vec<u32> {
        let mut ids: Vec<u32> = self
            .diameter_pairs
            .iter()
            .flatten()
            .chain([&self.top, &self.bottom])
            .chain(&self.surface)
            .map(|&k| k as u32)
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// The same gauge reading a list of positions of [`LateralGauge::particles`] only,
    /// in that order: [`LateralGauge::strains`] of it gives the same bits as of the
    /// whole world's positions.
    pub fn compact(&self) -> LateralGauge {
        let ids = self.particles();
        let at = |k: &usize| {
            ids.binary_search(&(*k as u32))
                .expect("every gauge particle is listed")
        };
        LateralGauge {
            diameter_pairs: self
                .diameter_pairs
                .iter()
                .map(|[a, b]| [at(a), at(b)])
                .collect(),
            top: at(&self.top),
            bottom: at(&self.bottom),
            surface: self.surface.iter().map(at).collect(),
            d0: self.d0,
            h0: self.h0,
            surface_r0: self.surface_r0.clone(),
        }
    }

    /// Strains now: (ε_r thesis gauge, ε_h, ε_r surface fit).
    pub fn strains(&self, position: &[Vec3]) -> (f64, f64, f64) {
        let eps_r = self.diameter(position) / self.d0 - 1.0;
        let h = position[self.top].z - position[self.bottom].z;
        let eps_h = 1.0 - h / self.h0;
        let mut s = 0.0;
        for (&k, &r0) in self.surface.iter().zip(&self.surface_r0) {
            let r = (position[k].x.powi(2) + position[k].y.powi(2)).sqrt();
            s += r / r0 - 1.0;
        }
        let eps_surface = if self.surface.is_empty() {
            f64::NAN
        } else {
            s / self.surface.len() as f64
        };
        (eps_r, eps_h, eps_surface)
    }
}

/// The indices of the topmost and bottommost particles (0 for none).
fn topmost_and_bottommost(position: &[Vec3]) -> (usize, usize) {
    let by_z = |a: &usize, b: &usize| position[*a].z.total_cmp(&position[*b].z);
    (
        (0..position.len()).max_by(by_z).unwrap_or(0),
        (0..position.len()).min_by(by_z).unwrap_or(0),
    )
}

/// Linear interpolation of `ys` at the first crossing of `xs` through `x` on the way
/// up (xs need not be monotone after the crossing).
pub fn at_first_crossing(xs: &[f64], ys: &[f64], x: f64) -> Option<f64> {
    for k in 1..xs.len() {
        if xs[k - 1] < x && xs[k] >= x {
            let t = (x - xs[k - 1]) / (xs[k] - xs[k - 1]);
            return Some(ys[k - 1] + t * (ys[k] - ys[k - 1]));
        }
    }
    None
}

/// Least-squares slope through the origin of y against x over points with
/// x ≤ x_max: Σxy / Σx².
pub fn slope_through_origin(xs: &[f64], ys: &[f64], x_max: f64) -> Option<f64> {
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (x, y) in xs.iter().zip(ys) {
        if *x <= x_max {
            sxy += x * y;
            sxx += x * x;
        }
    }
    (sxx > 0.0).then(|| sxy / sxx)
}
