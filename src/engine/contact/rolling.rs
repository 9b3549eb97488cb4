//! Rolling and twisting resistance: elastic–plastic spring–dashpots (Ai, Chen,
//! Rotter & Ooi 2011, "Assessment of rolling resistance models in discrete element
//! simulations", Powder Technology 206, model type C).
//!
//! Rolling: k_r = 2.25 S_n μ_r² R*²; the spring moment M_r ← M_r − k_r Δθ_r with
//! Δθ_r the tangential part of the relative rotation (ω_i − ω_j) Δt, capped at
//! M_max = μ_r R* F_n (full mobilisation); a dashpot C_r = 2 η_r √(I_r k_r) acts
//! below the cap (η_r = 0.3), with I_r the pair's rotational inertia about the contact
//! point. The spring form makes the torque come to rest with the rolling instead of
//! flipping sign every step, as a constant −μ_r R* F_n ω/|ω| torque would.
//!
//! Twisting: the same form about n, k_tw = S_t a² / 2 (a = √(R* δ) the contact radius),
//! capped at μ_tw a F_n.

use crate::engine::contact::rotate_into_plane;
use crate::engine::state::Vec3;

/// Viscous damping ratio η of the rolling and twisting dashpots.
pub const ROLLING_DAMPING_RATIO: f64 = 0.3;

/// Rolling-resistance moment on i; updates the stored spring moment.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn rolling_moment(
    mu_r: f64,
    sn: f64,
    r_star: f64,
    f_n: f64,
    rot_inertia: f64,
    rel_spin: Vec3,
    n: &Vec3,
    spin_angle: f64,
    spring: &mut Vec3,
    dt: f64,
) -> Vec3 {
    let kr = 2.25 * sn * mu_r * mu_r * r_star * r_star;
    let w_roll = rel_spin - n * rel_spin.dot(n);
    let mut m = rotate_into_plane(*spring, n, spin_angle) - w_roll * (kr * dt);
    let limit = mu_r * r_star * f_n;
    let norm = m.norm();
    if norm >= limit {
        if norm > 0.0 {
            m *= limit / norm;
        }
        *spring = m;
        m
    } else {
        *spring = m;
        let cr = 2.0 * ROLLING_DAMPING_RATIO * (rot_inertia * kr).sqrt();
        m - w_roll * cr
    }
}

/// Twisting-resistance moment on i about n (scalar); updates the stored spring.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn twisting_moment(
    mu_tw: f64,
    st: f64,
    contact_radius: f64,
    f_n: f64,
    rot_inertia: f64,
    rel_spin_n: f64,
    spring: &mut f64,
    dt: f64,
) -> f64 {
    let ktw = 0.5 * st * contact_radius * contact_radius;
    let mut m = *spring - ktw * rel_spin_n * dt;
    let limit = mu_tw * contact_radius * f_n;
    if m.abs() >= limit {
        m = limit.copysign(m);
        *spring = m;
        m
    } else {
        *spring = m;
        m - 2.0 * ROLLING_DAMPING_RATIO * (rot_inertia * ktw).sqrt() * rel_spin_n
    }
}
