//! λ_max of the mass-normalised stiffness by the Lanczos iteration.
//!
//! The operator is A = M^{-1/2} K M^{-1/2} over the 6 degrees of freedom of every
//! particle (translation u, rotation θ), K the stiffness of the linear springs of
//! [`super::LinearSprings`]. K is never assembled: a spring between i and j (unit
//! normal n from i to j, lever arms r_i, r_j) sees the relative displacement of its
//! contact point Δu = u_j − u_i − (r_i θ_i + r_j θ_j) × n and the relative rotation
//! Δθ = θ_j − θ_i, and pulls with f = k_n (n·Δu) n + k_s (Δu − (n·Δu) n) and
//! m = k_t (n·Δθ) n + k_b (Δθ − (n·Δθ) n); the energy ½ Δu·f + ½ Δθ·m gives
//! (K x)_{u_i} = −f, (K x)_{u_j} = f, (K x)_{θ_i} = −r_i n × f − m,
//! (K x)_{θ_j} = −r_j n × f + m. A fixed particle (1/m = 0) or a plate contributes
//! no degree of freedom.
//!
//! The iteration (Golub & Van Loan, *Matrix Computations*, §10.1) builds the
//! tridiagonal T_k of A on the Krylov space of a fixed pseudo-random start vector;
//! its largest eigenvalue θ_k (by Sturm bisection) rises to λ_max from below. With y
//! the eigenvector of T_k for θ_k, A has an eigenvalue within β_k |y_k| of θ_k (the
//! residual bound, §10.1.4); the iteration stops when that bound is below
//! [`TOLERANCE`] × θ_k, and the estimate is θ_k + β_k |y_k|. No reorthogonalisation:
//! lost orthogonality only repeats converged Ritz values, never pushes one past
//! λ_max. The products run on the threads in a fixed order per particle and the
//! rest serially, so the estimate, and the time step taken from it, have the same
//! bits on any thread count.
//!
//! Not here: the springs ([`super::LinearSprings`]), the fallback
//! ([`super::gershgorin`]).

use super::{FIXED, LinearSpring, SpringList};
use crate::engine::contact::PairForce;
use crate::engine::csr::Csr;
use crate::engine::model::Model;
use crate::engine::state::Vec3;
use rayon::prelude::*;

/// Relative residual bound at which the largest Ritz value is taken (10⁻³ in λ_max,
/// 5 × 10⁻⁴ in the critical step).
pub const TOLERANCE: f64 = 1e-3;

/// The tolerance of the re-estimates at pair-list rebuilds, which only look for a
/// critical step fallen below the one in use: 10⁻² in λ_max (0.5 % in the step, on the
/// safe side), about half the iterations of [`TOLERANCE`].
pub const REBUILD_TOLERANCE: f64 = 1e-2;

/// Most iterations (each one product with K).
pub const MAX_ITERATIONS: usize = 300;

/// The estimate.
#[derive(Clone, Copy, Debug)]
pub struct Estimate {
    /// λ_max of M^{-1/2} K M^{-1/2} (1/s²): the Ritz value plus its residual bound.
    pub lambda_max: f64,
    /// Iterations run.
    pub iterations: u32,
    /// Whether the residual bound fell below [`TOLERANCE`].
    pub converged: bool,
}

/// The operator M^{-1/2} K M^{-1/2} over a list of springs, applied in one parallel
/// pass over the particles: each particle sums the pulls of its springs in spring
/// order ([`Csr`]), each pull computed where it is summed (so twice per spring, once
/// for each end, with the same bits both times). Every particle's sum runs in the
/// order a serial loop over the springs would, so the result has the same bits on any
/// thread count. No buffer of pulls: 72 bytes a spring less at the build's peak.
struct Operator<'a, S: SpringList + ?Sized> {
    springs: &'a S,
    s_t: Vec<f64>,
    s_r: Vec<f64>,
    csr: Csr,
}

impl<'a, S: SpringList + ?Sized> Operator<'a, S> {
    fn new(model: &Model, springs: &'a S) -> Self {
        let csr = Csr::build(
            model.len(),
            (0..springs.len()).map(|k| {
                let (i, j) = springs.ends(k);
                (i, (j != FIXED).then_some(j))
            }),
        );
        Operator {
            springs,
            s_t: model.inv_mass.iter().map(|m| m.sqrt()).collect(),
            s_r: model.inv_inertia.iter().map(|m| m.sqrt()).collect(),
            csr,
        }
    }

    /// A spring's pull on `x`: the force f on j, and the unscaled moments
    /// r_i n × f + m (taken from i) and m − r_j n × f (given to j).
    #[inline]
    fn pull(&self, s: &LinearSpring, x_t: &[Vec3], x_r: &[Vec3]) -> PairForce {
        let (s_t, s_r) = (&self.s_t, &self.s_r);
        let i = s.i as usize;
        let n = s.normal;
        let (ui, ti) = (x_t[i] * s_t[i], x_r[i] * s_r[i]);
        let (uj, tj) = if s.j == FIXED {
            (Vec3::zeros(), Vec3::zeros())
        } else {
            let j = s.j as usize;
            (x_t[j] * s_t[j], x_r[j] * s_r[j])
        };
        let du = uj - ui - (ti * s.lever_i + tj * s.lever_j).cross(&n);
        let dn = n.dot(&du);
        let f = n * (s.k.normal_n_per_m * dn) + (du - n * dn) * s.k.shear_n_per_m;
        let dth = tj - ti;
        let tn = n.dot(&dth);
        let m = n * (s.k.twist_nm_per_rad * tn) + (dth - n * tn) * s.k.bending_nm_per_rad;
        let nf = n.cross(&f);
        PairForce {
            force_j: f,
            torque_i: nf * s.lever_i + m,
            torque_j: m - nf * s.lever_j,
        }
    }

    /// y = M^{-1/2} K M^{-1/2} x, each vector as translation and rotation parts.
    fn apply(&self, x: (&[Vec3], &[Vec3]), y: (&mut [Vec3], &mut [Vec3])) {
        let (x_t, x_r) = x;
        let (s_t, s_r) = (&self.s_t, &self.s_r);
        let (y_t, y_r) = y;
        y_t.par_iter_mut()
            .zip(y_r.par_iter_mut())
            .enumerate()
            .with_min_len(1024)
            .for_each(|(k, (yt, yr))| {
                let (mut a, mut b) = (Vec3::zeros(), Vec3::zeros());
                for &e in self.csr.of(k) {
                    let o = self.pull(&self.springs.spring((e >> 1) as usize), x_t, x_r);
                    if e & 1 == 0 {
                        a -= o.force_j * s_t[k];
                        b -= o.torque_i * s_r[k];
                    } else {
                        a += o.force_j * s_t[k];
                        b += o.torque_j * s_r[k];
                    }
                }
                *yt = a;
                *yr = b;
            });
    }
}

fn dot(a: (&[Vec3], &[Vec3]), b: (&[Vec3], &[Vec3])) -> f64 {
    let mut s = 0.0;
    for (p, q) in a.0.iter().zip(b.0) {
        s += p.dot(q);
    }
    for (p, q) in a.1.iter().zip(b.1) {
        s += p.dot(q);
    }
    s
}

/// Number of eigenvalues of the symmetric tridiagonal (diagonal `a`, off-diagonal
/// `b`) greater than `x` (Sturm sequence of the LDLᵀ pivots).
fn count_above(a: &[f64], b: &[f64], x: f64) -> usize {
    let mut below = 0;
    let mut d = 1.0f64;
    for k in 0..a.len() {
        let off = if k == 0 { 0.0 } else { b[k - 1] * b[k - 1] };
        d = a[k] - x - if k == 0 { 0.0 } else { off / d };
        if d == 0.0 {
            d = -f64::MIN_POSITIVE;
        }
        if d < 0.0 {
            below += 1;
        }
    }
    a.len() - below
}

/// The largest eigenvalue of the symmetric tridiagonal, by bisection to round-off.
fn largest_tridiagonal(a: &[f64], b: &[f64]) -> f64 {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for k in 0..a.len() {
        let r = if k > 0 { b[k - 1].abs() } else { 0.0 } + b.get(k).map_or(0.0, |v| v.abs());
        lo = lo.min(a[k] - r);
        hi = hi.max(a[k] + r);
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if count_above(a, b, mid) >= 1 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

/// |last component| of the unit eigenvector of the tridiagonal for eigenvalue `theta`
/// (forward recurrence through the first k−1 rows; None if it breaks down).
fn last_component(a: &[f64], b: &[f64], theta: f64) -> Option<f64> {
    let k = a.len();
    let (mut prev, mut cur, mut norm2) = (0.0f64, 1.0f64, 1.0f64);
    for i in 0..k - 1 {
        if b[i] == 0.0 {
            return None;
        }
        let back = if i == 0 { 0.0 } else { b[i - 1] * prev };
        let next = ((theta - a[i]) * cur - back) / b[i];
        prev = cur;
        cur = next;
        norm2 += cur * cur;
        if norm2 > 1e200 {
            let s = norm2.sqrt();
            prev /= s;
            cur /= s;
            norm2 = 1.0;
        }
    }
    let y = cur.abs() / norm2.sqrt();
    y.is_finite().then_some(y)
}

/// λ_max of M^{-1/2} K M^{-1/2} over `springs` to a relative residual bound
/// `tolerance` in at most `max_iterations`, or None with no degree of freedom or no
/// spring.
pub(crate) fn largest_eigenvalue_to<S: SpringList + ?Sized>(
    model: &Model,
    springs: &S,
    tolerance: f64,
    max_iterations: usize,
) -> Option<Estimate> {
    let n = model.len();
    if springs.is_empty() || n == 0 {
        return None;
    }
    let op = Operator::new(model, springs);
    // A fixed pseudo-random start (SplitMix64), zero on fixed degrees of freedom.
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut q_t: Vec<Vec3> = Vec::with_capacity(n);
    let mut q_r: Vec<Vec3> = Vec::with_capacity(n);
    for k in 0..n {
        let t = Vec3::new(next(), next(), next());
        let r = Vec3::new(next(), next(), next());
        q_t.push(if op.s_t[k] > 0.0 { t } else { Vec3::zeros() });
        q_r.push(if op.s_r[k] > 0.0 { r } else { Vec3::zeros() });
    }
    let norm = dot((&q_t, &q_r), (&q_t, &q_r)).sqrt();
    if norm == 0.0 {
        return None;
    }
    q_t.iter_mut()
        .chain(q_r.iter_mut())
        .for_each(|v| *v /= norm);
    let mut p_t = vec![Vec3::zeros(); n];
    let mut p_r = vec![Vec3::zeros(); n];
    let mut w_t = vec![Vec3::zeros(); n];
    let mut w_r = vec![Vec3::zeros(); n];
    let (mut alpha, mut beta) = (Vec::new(), Vec::new());
    let mut estimate = None;
    for it in 1..=max_iterations {
        op.apply((&q_t, &q_r), (&mut w_t, &mut w_r));
        let a = dot((&w_t, &w_r), (&q_t, &q_r));
        let b_prev = beta.last().copied().unwrap_or(0.0);
        for k in 0..n {
            w_t[k] -= q_t[k] * a + p_t[k] * b_prev;
            w_r[k] -= q_r[k] * a + p_r[k] * b_prev;
        }
        alpha.push(a);
        let b = dot((&w_t, &w_r), (&w_t, &w_r)).sqrt();
        let theta = largest_tridiagonal(&alpha, &beta);
        if !(theta.is_finite() && theta > 0.0) {
            return None;
        }
        // An invariant subspace (b = 0): θ is exact for it.
        let bound = if b <= 1e-14 * theta {
            Some(0.0)
        } else {
            last_component(&alpha, &beta, theta).map(|y| b * y)
        };
        let converged = bound.is_some_and(|r| r <= tolerance * theta);
        estimate = Some(Estimate {
            lambda_max: theta + bound.unwrap_or(0.0),
            iterations: it as u32,
            converged,
        });
        if converged || b <= 1e-14 * theta {
            break;
        }
        beta.push(b);
        std::mem::swap(&mut p_t, &mut q_t);
        std::mem::swap(&mut p_r, &mut q_r);
        for k in 0..n {
            q_t[k] = w_t[k] / b;
            q_r[k] = w_r[k] / b;
        }
    }
    estimate
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tridiagonal_largest_eigenvalue_matches_the_closed_form() {
        // The (1, 2, 1)/h² Laplacian of size k: eigenvalues 2 − 2 cos(jπ/(k+1)).
        let k = 30;
        let a = vec![2.0; k];
        let b = vec![-1.0; k - 1];
        let exact = 2.0 - 2.0 * (k as f64 * std::f64::consts::PI / (k as f64 + 1.0)).cos();
        let got = largest_tridiagonal(&a, &b);
        assert!((got - exact).abs() < 1e-12, "{got} vs {exact}");
        // Its eigenvector's last component: √(2/(k+1)) sin(k jπ/(k+1)) for j = k.
        let y = last_component(&a, &b, got).unwrap();
        let y_exact = (2.0 / (k as f64 + 1.0)).sqrt()
            * (k as f64 * k as f64 * std::f64::consts::PI / (k as f64 + 1.0))
                .sin()
                .abs();
        assert!((y - y_exact).abs() < 1e-6, "{y} vs {y_exact}");
    }
}
