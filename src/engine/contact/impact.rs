//! The normal impact a dashpot factor is solved from, shared by the laws: a rebound
//! integrated by RK4 in dimensionless units, the bisection that finds the factor giving
//! a restitution, and a per-process memo of the results. Each law gives its own
//! acceleration (its spring shape with the dashpot, the force clamped at zero).

use std::sync::Mutex;

/// Rebound speed of an impact at unit approach speed from x = 0: x'' = `acc`(x, x'),
/// RK4 with step `h`, until the force vanishes on unloading (or `max_steps`).
pub fn rebound_speed(acc: impl Fn(f64, f64) -> f64, h: f64, max_steps: usize) -> f64 {
    let (mut x, mut v) = (0.0f64, 1.0f64);
    for _ in 0..max_steps {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        if v < 0.0 && (x <= 0.0 || acc(x, v) == 0.0) {
            break;
        }
    }
    -v
}

/// The dashpot factor that gives `restitution` through `restitution_of_factor`
/// (decreasing in the factor): bracketed by doubling from 1 (capped at 10³), then 40
/// bisections.
pub fn solve_factor(restitution: f64, restitution_of_factor: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    while restitution_of_factor(hi) > restitution {
        hi *= 2.0;
        if hi > 1e3 {
            return hi;
        }
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if restitution_of_factor(mid) > restitution {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A memo of solved factors per restitution (the bisection integrates ~45 impacts).
pub type FactorMemo = Mutex<Vec<(u64, f64)>>;

/// `solve(restitution)`, remembered in `memo`; 0 for `restitution` ≥ 1.
pub fn memoized(memo: &FactorMemo, restitution: f64, solve: impl Fn(f64) -> f64) -> f64 {
    if restitution >= 1.0 {
        return 0.0;
    }
    let key = restitution.to_bits();
    if let Some(&(_, f)) = memo.lock().unwrap().iter().find(|(k, _)| *k == key) {
        return f;
    }
    let f = solve(restitution);
    memo.lock().unwrap().push((key, f));
    f
}
