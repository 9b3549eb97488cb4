//! Collective rearrangement: random placement with overlaps, then overlap relaxation.
//!
//! The number of spheres is fixed first: radii are drawn from the distribution until
//! their volume reaches the target fraction of the domain (so the sizes are exactly the
//! requested ones). The centres are put uniformly at random, overlapping. Then the
//! harmonic overlap energy E = ½ Σ δᵢⱼ² + ½ Σ (wall penetration)², δ = rᵢ + rⱼ − |xᵢ − xⱼ|,
//! is minimised with FIRE (Bitzek, Koskinen, Gähler, Moseler & Gumbsch 2006; unit
//! masses, each step's displacement capped at 0.1 r_min) until every overlap and wall
//! penetration is below the spec's tolerance × the smaller radius. Below jamming
//! (φ_J ≈ 0.64 for equal spheres) the minimum is E = 0, a valid hard-sphere packing:
//! the soft-sphere protocol of O'Hern, Silbert, Liu & Nagel (2003), akin to the
//! force-biased algorithm (Mościński et al. 1989; Bezrukov, Bargieł & Stoyan 2002).
//!
//! Each step is O(N) with a cell list rebuilt every step (counting sort); forces are
//! gathered per sphere in parallel with rayon in a fixed neighbour order and FIRE's
//! global sums are taken serially, so the result is the same bits for any number of
//! threads.
//!
//! Without a density target the method aims at [`BULK_DENSITY`] on the volume farther
//! than half a radius from the walls and, each time a stage of [`STAGE_SWEEPS`] steps
//! does not converge, removes 0.5 % of the spheres at random and goes on. With a target
//! it removes nothing and fails with [`PackError::TargetUnreachable`] when it cannot
//! relax.

use rand::RngExt;
use rayon::prelude::*;

use super::domain::{Domain, Wall};
use super::grid::{CellList, GridGeom};
use super::{Method, PackError, PackSpec, Packing};

/// FIRE steps allowed per stage before a stage counts as jammed.
pub(crate) const STAGE_SWEEPS: usize = 4000;
/// Bulk density aimed at without a target (random close packing is about 0.64).
pub(crate) const BULK_DENSITY: f64 = 0.60;
/// At most this many stages (removals) without a target.
const MAX_STAGES: usize = 40;

/// Solid fraction the method aims at without a target: the bulk density on the volume
/// that is not within half a mean radius of a wall (where the spheres are sparser).
pub(crate) fn natural_density(domain: &Domain, r_mean: f64) -> f64 {
    let h = 0.5 * r_mean;
    let inner = match domain {
        Domain::Cylinder { radius_m, height_m } => {
            std::f64::consts::PI * (radius_m - h).max(0.0).powi(2) * (height_m - 2.0 * h).max(0.0)
        }
        Domain::Box { size_m } => size_m.iter().map(|s| (s - 2.0 * h).max(0.0)).product(),
    };
    BULK_DENSITY * inner / domain.volume_m3()
}

/// Overlap "forces" of the harmonic energy E = ½ Σ δ² (pairs and walls) and the largest
/// overlap per sphere (over the smaller radius), gathered per sphere in a fixed order.
fn forces(
    c: &[[f64; 3]],
    r: &[f64],
    walls: &[Wall],
    r_max: f64,
    geom: &GridGeom,
    out: &mut Vec<([f64; 3], f64)>,
) {
    let cl = CellList::build(geom.clone(), c);
    (0..c.len())
        .into_par_iter()
        .map(|i| {
            let ci = c[i];
            let ri = r[i];
            let mut f = [0.0; 3];
            let mut worst: f64 = 0.0;
            cl.for_near(&ci, ri + r_max, |j| {
                let j = j as usize;
                if j == i {
                    return;
                }
                let rj = r[j];
                let dx = [ci[0] - c[j][0], ci[1] - c[j][1], ci[2] - c[j][2]];
                let d2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                let sum = ri + rj;
                if d2 >= sum * sum {
                    return;
                }
                let dist = d2.sqrt();
                let ov = sum - dist;
                worst = worst.max(ov / ri.min(rj));
                if dist > 1e-12 * sum {
                    let k = ov / dist;
                    f[0] += dx[0] * k;
                    f[1] += dx[1] * k;
                    f[2] += dx[2] * k;
                } else {
                    // Coincident centres: split along a direction fixed by the ids.
                    f[0] += if i < j { ov } else { -ov };
                }
            });
            for w in walls {
                let g = w.gap(&ci, ri);
                if g < 0.0 {
                    worst = worst.max(-g / ri);
                    let n = match *w {
                        Wall::Plane { n, .. } => n,
                        Wall::CylinderSide { .. } => {
                            let h = (ci[0] * ci[0] + ci[1] * ci[1]).sqrt();
                            if h > 0.0 {
                                [-ci[0] / h, -ci[1] / h, 0.0]
                            } else {
                                [0.0; 3]
                            }
                        }
                    };
                    for k in 0..3 {
                        f[k] -= n[k] * g;
                    }
                }
            }
            (f, worst)
        })
        .collect_into_vec(out);
}

/// FIRE state (Bitzek, Koskinen, Gähler, Moseler & Gumbsch 2006), unit masses.
struct Fire {
    v: Vec<[f64; 3]>,
    dt: f64,
    alpha: f64,
    n_pos: usize,
}

const FIRE_DT0: f64 = 0.05;
const FIRE_DT_MAX: f64 = 0.5;
const FIRE_ALPHA0: f64 = 0.1;

impl Fire {
    fn new(n: usize) -> Self {
        Self {
            v: vec![[0.0; 3]; n],
            dt: FIRE_DT0,
            alpha: FIRE_ALPHA0,
            n_pos: 0,
        }
    }

    /// One FIRE step (semi-implicit Euler), every displacement capped at `max_step`.
    /// The sums are taken serially, so the result does not depend on the thread count.
    fn step(&mut self, c: &mut [[f64; 3]], f: &[([f64; 3], f64)], max_step: f64) {
        let dot = |a: &[f64; 3], b: &[f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let p: f64 = f.iter().zip(&self.v).map(|((fi, _), vi)| dot(fi, vi)).sum();
        if p > 0.0 {
            self.n_pos += 1;
            if self.n_pos > 5 {
                self.dt = (self.dt * 1.1).min(FIRE_DT_MAX);
                self.alpha *= 0.99;
            }
        } else {
            self.n_pos = 0;
            self.dt *= 0.5;
            self.alpha = FIRE_ALPHA0;
            for vi in &mut self.v {
                *vi = [0.0; 3];
            }
        }
        let dt = self.dt;
        for (vi, (fi, _)) in self.v.iter_mut().zip(f) {
            for k in 0..3 {
                vi[k] += dt * fi[k];
            }
        }
        let vn: f64 = self.v.iter().map(|v| dot(v, v)).sum::<f64>().sqrt();
        let fnorm: f64 = f.iter().map(|(fi, _)| dot(fi, fi)).sum::<f64>().sqrt();
        let (a, mix) = if fnorm > 0.0 {
            (1.0 - self.alpha, self.alpha * vn / fnorm)
        } else {
            (1.0, 0.0)
        };
        for ((ci, vi), (fi, _)) in c.iter_mut().zip(self.v.iter_mut()).zip(f) {
            let mut dx = [0.0; 3];
            for k in 0..3 {
                vi[k] = a * vi[k] + mix * fi[k];
                dx[k] = dt * vi[k];
            }
            let m = dot(&dx, &dx).sqrt();
            let cap = if m > max_step { max_step / m } else { 1.0 };
            for k in 0..3 {
                ci[k] += cap * dx[k];
            }
        }
    }
}

pub(crate) fn pack<R: rand::Rng + ?Sized>(
    spec: &PackSpec,
    rng: &mut R,
) -> Result<Packing, PackError> {
    let domain = &spec.domain;
    let sampler = spec.distribution.sampler();
    let vol = domain.volume_m3();
    let r_max = spec.distribution.max_radius_m();
    let r_mean_est = 0.5 * (spec.distribution.min_radius_m() + r_max);
    let phi = spec
        .target_density
        .unwrap_or_else(|| natural_density(domain, r_mean_est));
    // Radii: draw until the volume reaches phi V, keep the count closest to it.
    let v = |r: f64| 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
    let mut radii = Vec::new();
    let mut solid = 0.0;
    loop {
        let r = sampler.sample(rng);
        if solid + v(r) > phi * vol {
            if (solid + v(r) - phi * vol) < (phi * vol - solid) || radii.is_empty() {
                radii.push(r);
            }
            break;
        }
        solid += v(r);
        radii.push(r);
    }
    let mut centers: Vec<[f64; 3]> = radii
        .iter()
        .map(|&r| domain.random_centre(r, rng))
        .collect();
    let walls = domain.walls();
    let (lo, hi) = domain.bounds();
    let r_min = spec.distribution.min_radius_m();
    let mut fire = Fire::new(centers.len());
    let mut f = Vec::new();
    let mut stages = 0;
    let mut in_stage = 0;
    let debug = std::env::var_os("DEMBOND_PACK_DEBUG").is_some();
    loop {
        let n = centers.len();
        let max_cells = ((vol / (r_min * r_min * r_min)) as usize).clamp(1, (8 * n).max(1));
        let geom = GridGeom::new(lo, hi, 2.0 * r_max, max_cells);
        forces(&centers, &radii, &walls, r_max, &geom, &mut f);
        let max_overlap = f.iter().map(|x| x.1).fold(0.0, f64::max);
        if debug && in_stage % 100 == 0 {
            eprintln!(
                "n {n} stage {stages} step {in_stage} dt {:.3} max_overlap {max_overlap:.3e}",
                fire.dt
            );
        }
        if max_overlap < spec.overlap_tolerance {
            break;
        }
        fire.step(&mut centers, &f, 0.1 * r_min);
        in_stage += 1;
        if in_stage >= STAGE_SWEEPS {
            if spec.target_density.is_some() || stages >= MAX_STAGES || n <= 1 {
                let reached = radii.iter().map(|&r| v(r)).sum::<f64>() / vol;
                return Err(PackError::TargetUnreachable {
                    method: Method::Rearrange,
                    target: spec.target_density.unwrap_or(reached),
                    reached,
                });
            }
            // Jammed: take 0.5 % of the spheres out at random and go on.
            let k = (n / 200).max(1);
            for _ in 0..k {
                let i = rng.random_range(0..centers.len());
                centers.swap_remove(i);
                radii.swap_remove(i);
                fire.v.swap_remove(i);
            }
            stages += 1;
            in_stage = 0;
        }
    }
    Ok(Packing { centers, radii })
}
