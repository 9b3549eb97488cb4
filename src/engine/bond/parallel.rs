//! The parallel-bond law (Potyondy & Cundall 2004; thesis §2.3, §3.3; model.md §3).
//!
//! A bond is a cement disc of radius R̄ between particles A and B, with
//! A = π R̄², I = π R̄⁴ / 4, J = π R̄⁴ / 2 and normal stiffness per unit area
//! k̄n = G_b / L, L = R_A + R_B (G_b is LS-DYNA's PBN), shear stiffness k̄s = (k̄s/k̄n) k̄n.
//!
//! Each step, from the relative motion at the contact point:
//! - normal force F̄n = k̄n A (d − d₀) with d the centre distance and d₀ its value at
//!   formation (the sum of ΔF̄n = k̄n A ΔU_n without its drift under rotation),
//!   tension positive;
//! - shear force ΔF̄s = −k̄s A ΔU_s, twisting moment ΔM̄n = −k̄s J Δθ_n, bending moment
//!   ΔM̄s = −k̄n I Δθ_s, the stored shear force and bending moment first turned into the
//!   current contact plane.
//!
//! Failure (thesis eqs. 21–22, tension positive):
//! σ_max = F̄n / A + β̄ |M̄s| R̄ / I ≥ σ̄c (tensile), τ_max = |F̄s| / A + β̄ |M̄n| R̄ / J
//! ≥ τ̄c = c̄ − (F̄n / A) tan φ̄ (shear). (The thesis prints R̄² in I and J: an
//! extraction error; model.md §3.)
//!
//! β̄ (the moment-contribution factor) and φ̄ (the bond's friction angle) are the two
//! remedies of the later parallel-bond formulation (Potyondy 2015, "The bonded-particle
//! model as a tool for rock mechanics research and application", §2.2; PFC 5's
//! linear parallel bond model, `pb_mcf` and `pb_fa`) for the too-low ratio of
//! compressive to tensile strength: β̄ < 1 lets a bond carry more bending before it
//! breaks, φ̄ > 0 makes a bond in compression stronger in shear. β̄ applies to both
//! moments, as in PFC 5. The thesis's (LS-DYNA's) bond is β̄ = 1, φ̄ = 0, and with
//! those values every operation below gives the bits it gave before they existed.

use crate::engine::contact::{PairForce, rotate_into_plane};
use crate::engine::state::Vec3;
use serde::{Deserialize, Serialize};

/// How a bond failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum FailureMode {
    /// σ_max ≥ σ̄c.
    Tension,
    /// τ_max ≥ τ̄c.
    Shear,
}

/// Constant properties of one bond.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondProps {
    /// Bond radius R̄ (m).
    pub radius: f64,
    /// A = π R̄² (m²).
    pub area: f64,
    /// I = π R̄⁴ / 4 (m⁴).
    pub inertia: f64,
    /// J = π R̄⁴ / 2 (m⁴).
    pub polar: f64,
    /// k̄n A (N/m).
    pub kn_area: f64,
    /// k̄s A (N/m).
    pub ks_area: f64,
    /// k̄n I (N·m/rad).
    pub kn_inertia: f64,
    /// k̄s J (N·m/rad).
    pub ks_polar: f64,
    /// Centre distance at formation d₀ (m).
    pub rest_length: f64,
    /// Tensile strength σ̄c (Pa).
    pub tensile_strength: f64,
    /// Shear strength at zero normal stress, the cohesion c̄ (Pa): τ̄c = c̄ − σ tan φ̄.
    pub shear_strength: f64,
    /// Moment-contribution factor β̄ (1: the thesis's bond).
    pub moment_factor: f64,
    /// tan φ̄ of the bond's friction angle (0: the thesis's bond).
    pub tan_friction: f64,
    /// 1 / (A σ̄c), β̄ R̄ / (I σ̄c), 1 / (A c̄), β̄ R̄ / (J c̄), tan φ̄ / (A c̄): the
    /// failure test as products (1/N and 1/(N·m)), precomputed.
    pub failure_scale: [f64; 5],
}

/// Strengths of a bond (Pa) and the two factors of the later parallel-bond
/// formulation (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BondStrength {
    /// σ̄c (Pa).
    pub tensile_pa: f64,
    /// c̄ (Pa): τ̄c at zero normal stress.
    pub cohesion_pa: f64,
    /// β̄.
    pub moment_factor: f64,
    /// tan φ̄.
    pub tan_friction: f64,
}

impl BondProps {
    /// Properties from G_b (Pa), k̄s/k̄n, R̄ (m), L = R_A + R_B (m), d₀ (m) and strengths.
    pub fn new(
        modulus_pa: f64,
        stiffness_ratio: f64,
        radius: f64,
        sum_radii: f64,
        rest_length: f64,
        strength: BondStrength,
    ) -> Self {
        let pi = std::f64::consts::PI;
        let area = pi * radius * radius;
        let inertia = pi * radius.powi(4) / 4.0;
        let polar = pi * radius.powi(4) / 2.0;
        let kn = modulus_pa / sum_radii;
        let ks = stiffness_ratio * kn;
        BondProps {
            radius,
            area,
            inertia,
            polar,
            kn_area: kn * area,
            ks_area: ks * area,
            kn_inertia: kn * inertia,
            ks_polar: ks * polar,
            rest_length,
            tensile_strength: strength.tensile_pa,
            shear_strength: strength.cohesion_pa,
            moment_factor: strength.moment_factor,
            tan_friction: strength.tan_friction,
            failure_scale: [0.0; 5],
        }
        .with_strengths(strength.tensile_pa, strength.cohesion_pa)
    }

    /// The same bond with tensile strength σ̄c and cohesion c̄ (Pa) replaced (β̄ and
    /// φ̄ kept), its precomputed failure test with them.
    pub fn with_strengths(&self, tensile_strength: f64, shear_strength: f64) -> Self {
        let beta = self.moment_factor;
        BondProps {
            tensile_strength,
            shear_strength,
            failure_scale: [
                1.0 / (self.area * tensile_strength),
                beta * self.radius / (self.inertia * tensile_strength),
                1.0 / (self.area * shear_strength),
                beta * self.radius / (self.polar * shear_strength),
                self.tan_friction / (self.area * shear_strength),
            ],
            ..*self
        }
    }

    /// The shear strength τ̄c = c̄ − (F̄n / A) tan φ̄ (Pa) under normal force F̄n
    /// (N, tension positive).
    #[inline(always)]
    pub fn shear_strength_under(&self, normal_force: f64) -> f64 {
        self.shear_strength - normal_force / self.area * self.tan_friction
    }
}

/// Evolving force and moment of one bond, acting on the second particle (B); the
/// first receives the opposite.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BondLoad {
    /// Normal force F̄n (N), tension positive.
    pub normal_force: f64,
    /// Shear force F̄s on B (N), in the contact plane.
    pub shear_force: Vec3,
    /// Twisting moment M̄n on B about n (N·m).
    pub twist_moment: f64,
    /// Bending moment M̄s on B (N·m), in the contact plane.
    pub bend_moment: Vec3,
}

/// Largest tensile and shear stresses of a bond under a load, eqs. 21–22 with the
/// moment-contribution factor: (σ_max, τ_max) in Pa.
#[inline(always)]
pub fn bond_stresses(p: &BondProps, l: &BondLoad) -> (f64, f64) {
    let b = p.moment_factor;
    let sigma = l.normal_force / p.area + b * l.bend_moment.norm() * p.radius / p.inertia;
    let tau = l.shear_force.norm() / p.area + b * l.twist_moment.abs() * p.radius / p.polar;
    (sigma, tau)
}

/// How close a bond is to failing: max(σ_max/σ̄c, τ_max/τ̄c) with the stresses of
/// [`bond_stresses`] and the strengths as given (τ̄c = c̄, not reduced by the normal
/// stress); 1 or more at failure in tension, or in shear without normal force.
pub fn stress_ratio(p: &BondProps, l: &BondLoad) -> f64 {
    let (s, t) = bond_stresses(p, l);
    (s / p.tensile_strength).max(t / p.shear_strength)
}

/// Failure test: the mode, if the bond fails under this load (σ_max ≥ σ̄c or
/// τ_max ≥ τ̄c = c̄ − (F̄n / A) tan φ̄). When both criteria are met the one exceeded by
/// the larger ratio is recorded; a shear strength at or below zero (tension beyond
/// c̄ / tan φ̄) is a shear failure.
#[inline(always)]
pub fn failure(p: &BondProps, l: &BondLoad) -> Option<FailureMode> {
    let (sigma, tau) = bond_stresses(p, l);
    let rs = sigma / p.tensile_strength;
    let tau_c = p.shear_strength_under(l.normal_force);
    let rt = if tau_c > 0.0 {
        tau / tau_c
    } else {
        f64::INFINITY
    };
    if rs >= 1.0 || rt >= 1.0 {
        Some(if rs >= rt {
            FailureMode::Tension
        } else {
            FailureMode::Shear
        })
    } else {
        None
    }
}

/// Inputs of one bond update: both particles' state.
pub struct BondEnds {
    /// Positions of A and B (m).
    pub x: [Vec3; 2],
    /// Velocities (m/s).
    pub v: [Vec3; 2],
    /// Angular velocities (rad/s).
    pub w: [Vec3; 2],
    /// Radii (m).
    pub r: [f64; 2],
}

/// Result of one bond update.
pub struct BondUpdate {
    /// Force on B and torques on A and B.
    pub out: PairForce,
    /// Whether the bond fails under this load (eqs. 21–22).
    pub failing: bool,
}

/// Advances one bond by `dt`: updates its load and returns the force and torques.
#[inline(always)]
pub fn update(p: &BondProps, load: &mut BondLoad, e: &BondEnds, dt: f64) -> BondUpdate {
    let d = e.x[1] - e.x[0];
    let dist = d.norm();
    let n = d * (1.0 / dist);
    // Contact point in the middle of the gap (or overlap).
    let ra = e.r[0] + 0.5 * (dist - e.r[0] - e.r[1]);
    let rb = dist - ra;
    let (wa, wb) = (e.w[0], e.w[1]);
    // Velocity of B relative to A at the contact point.
    let vc = e.v[1] - e.v[0] - (wa * ra + wb * rb).cross(&n);
    let du = vc * dt;
    let du_s = du - n * du.dot(&n);
    let spin = 0.5 * (wa + wb).dot(&n) * dt;
    let dtheta = (wb - wa) * dt;
    let dtheta_n = dtheta.dot(&n);
    let dtheta_s = dtheta - n * dtheta_n;

    load.normal_force = p.kn_area * (dist - p.rest_length);
    load.shear_force = rotate_into_plane(load.shear_force, &n, spin) - du_s * p.ks_area;
    load.twist_moment -= p.ks_polar * dtheta_n;
    load.bend_moment = rotate_into_plane(load.bend_moment, &n, spin) - dtheta_s * p.kn_inertia;

    // σ_max/σ̄c = a F̄n + b |M̄s| ≥ 1 or (τ_max + F̄n tan φ̄ / A)/c̄ = c |F̄s| + d |M̄n| +
    // e F̄n ≥ 1, with precomputed factors and squared norms: b|M̄s| < 1 − a F̄n ⟺
    // b²|M̄s|² < (1 − a F̄n)² when the right side is positive, so no square root and no
    // division per bond. With φ̄ = 0, e F̄n is ±0 and the subtraction leaves the bits of
    // 1 − d |M̄n| as they were (that difference is never −0).
    let fs = &p.failure_scale;
    let rest_t = 1.0 - load.normal_force * fs[0];
    let rest_s = 1.0 - load.twist_moment.abs() * fs[3] - load.normal_force * fs[4];
    let bend2 = load.bend_moment.norm_squared() * (fs[1] * fs[1]);
    let shear2 = load.shear_force.norm_squared() * (fs[2] * fs[2]);
    // A load whose stress overflowed is a numerical blow-up, not a fracture: the bond
    // keeps it, so the state turns non-finite and the step reports it (a failure here
    // would zero the force and hide the blow-up behind finite runaway particles).
    let finite =
        rest_t.is_finite() && rest_s.is_finite() && bend2.is_finite() && shear2.is_finite();
    let failing = finite
        && (rest_t <= 0.0
            || bend2 >= rest_t * rest_t
            || rest_s <= 0.0
            || shear2 >= rest_s * rest_s);
    let f_b = load.shear_force - n * load.normal_force;
    let m_b = n * load.twist_moment + load.bend_moment;
    let nxf = n.cross(&f_b);
    BondUpdate {
        out: PairForce {
            force_j: f_b,
            torque_i: -nxf * ra - m_b,
            torque_j: -nxf * rb + m_b,
        },
        failing,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The law as it was before β̄ and φ̄ existed (commit 5762c5c), kept verbatim as
    /// the reference the default bond must reproduce bit for bit.
    fn reference_update(p: &BondProps, load: &mut BondLoad, e: &BondEnds, dt: f64) -> BondUpdate {
        let d = e.x[1] - e.x[0];
        let dist = d.norm();
        let n = d * (1.0 / dist);
        let ra = e.r[0] + 0.5 * (dist - e.r[0] - e.r[1]);
        let rb = dist - ra;
        let (wa, wb) = (e.w[0], e.w[1]);
        let vc = e.v[1] - e.v[0] - (wa * ra + wb * rb).cross(&n);
        let du = vc * dt;
        let du_s = du - n * du.dot(&n);
        let spin = 0.5 * (wa + wb).dot(&n) * dt;
        let dtheta = (wb - wa) * dt;
        let dtheta_n = dtheta.dot(&n);
        let dtheta_s = dtheta - n * dtheta_n;
        load.normal_force = p.kn_area * (dist - p.rest_length);
        load.shear_force = rotate_into_plane(load.shear_force, &n, spin) - du_s * p.ks_area;
        load.twist_moment -= p.ks_polar * dtheta_n;
        load.bend_moment = rotate_into_plane(load.bend_moment, &n, spin) - dtheta_s * p.kn_inertia;
        let fs = [
            1.0 / (p.area * p.tensile_strength),
            p.radius / (p.inertia * p.tensile_strength),
            1.0 / (p.area * p.shear_strength),
            p.radius / (p.polar * p.shear_strength),
        ];
        let rest_t = 1.0 - load.normal_force * fs[0];
        let rest_s = 1.0 - load.twist_moment.abs() * fs[3];
        let bend2 = load.bend_moment.norm_squared() * (fs[1] * fs[1]);
        let shear2 = load.shear_force.norm_squared() * (fs[2] * fs[2]);
        let finite =
            rest_t.is_finite() && rest_s.is_finite() && bend2.is_finite() && shear2.is_finite();
        let failing = finite
            && (rest_t <= 0.0
                || bend2 >= rest_t * rest_t
                || rest_s <= 0.0
                || shear2 >= rest_s * rest_s);
        let f_b = load.shear_force - n * load.normal_force;
        let m_b = n * load.twist_moment + load.bend_moment;
        let nxf = n.cross(&f_b);
        BondUpdate {
            out: PairForce {
                force_j: f_b,
                torque_i: -nxf * ra - m_b,
                torque_j: -nxf * rb + m_b,
            },
            failing,
        }
    }

    fn reference_stresses(p: &BondProps, l: &BondLoad) -> (f64, f64) {
        let sigma = l.normal_force / p.area + l.bend_moment.norm() * p.radius / p.inertia;
        let tau = l.shear_force.norm() / p.area + l.twist_moment.abs() * p.radius / p.polar;
        (sigma, tau)
    }

    /// SplitMix64 in [-1, 1) (the bond tests' random bonds).
    pub(crate) struct Rng(pub(crate) u64);
    impl Rng {
        pub(crate) fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
        }
        pub(crate) fn vec(&mut self, s: f64) -> Vec3 {
            Vec3::new(self.next() * s, self.next() * s, self.next() * s)
        }
    }

    fn thesis_bond() -> crate::engine::bond::ParallelBond {
        crate::engine::bond::ParallelBond::default()
    }

    /// β̄ = 1, φ̄ = 0 (the defaults) give the bits of the law before the remedies
    /// existed: force, torques, load, failure flag, stresses and mode, over 20,000
    /// random bonds whose loads are walked through and past both thresholds.
    #[test]
    fn default_remedies_are_the_thesis_bond_bit_for_bit() {
        let bond = thesis_bond();
        assert_eq!((bond.moment_factor, bond.friction_angle_deg), (1.0, 0.0));
        let mut rng = Rng(7);
        let mut failures = [0usize; 2];
        for _ in 0..20_000 {
            let r = [
                0.75e-3 * (1.0 + 0.3 * rng.next()),
                0.75e-3 * (1.0 + 0.3 * rng.next()),
            ];
            let d0 = r[0] + r[1] + 1e-5 * rng.next();
            let p = bond.props(r[0], r[1], d0);
            let dir = rng.vec(1.0).normalize();
            let xa = rng.vec(1e-2);
            let ends = BondEnds {
                x: [xa, xa + dir * (d0 * (1.0 + 2e-3 * rng.next()))],
                v: [rng.vec(1.0), rng.vec(1.0)],
                w: [rng.vec(1e3), rng.vec(1e3)],
                r,
            };
            let start = BondLoad {
                normal_force: 0.0,
                shear_force: rng.vec(300.0),
                twist_moment: 0.2 * rng.next(),
                bend_moment: rng.vec(0.2),
            };
            let (mut a, mut b) = (start, start);
            let dt = 1e-6 * (1.0 + rng.next());
            for _ in 0..3 {
                let ua = update(&p, &mut a, &ends, dt);
                let ub = reference_update(&p, &mut b, &ends, dt);
                assert_eq!(ua.failing, ub.failing);
                for (x, y) in [
                    (ua.out.force_j, ub.out.force_j),
                    (ua.out.torque_i, ub.out.torque_i),
                    (ua.out.torque_j, ub.out.torque_j),
                    (a.shear_force, b.shear_force),
                    (a.bend_moment, b.bend_moment),
                ] {
                    for k in 0..3 {
                        assert_eq!(x[k].to_bits(), y[k].to_bits());
                    }
                }
                assert_eq!(a.normal_force.to_bits(), b.normal_force.to_bits());
                assert_eq!(a.twist_moment.to_bits(), b.twist_moment.to_bits());
                let (s, t) = bond_stresses(&p, &a);
                let (rs, rt) = reference_stresses(&p, &b);
                assert_eq!((s.to_bits(), t.to_bits()), (rs.to_bits(), rt.to_bits()));
                let reference_mode = {
                    let (xs, xt) = (rs / p.tensile_strength, rt / p.shear_strength);
                    (xs >= 1.0 || xt >= 1.0).then_some(if xs >= xt {
                        FailureMode::Tension
                    } else {
                        FailureMode::Shear
                    })
                };
                assert_eq!(failure(&p, &a), reference_mode);
                if ua.failing {
                    failures[(reference_mode == Some(FailureMode::Shear)) as usize] += 1;
                }
            }
        }
        // The sample crosses both thresholds many times, so the comparison covers
        // failing bonds of each mode as well as intact ones.
        assert!(failures[0] > 500 && failures[1] > 500, "{failures:?}");
    }

    /// β̄ scales the moment terms of both stresses; φ̄ moves the shear strength with
    /// the normal stress by tan φ̄: τ̄c = c̄ − σ tan φ̄ (compression raises it).
    #[test]
    fn remedies_change_the_criteria_as_their_formulas_say() {
        let mut bond = thesis_bond();
        bond.moment_factor = 0.25;
        bond.friction_angle_deg = 40.0;
        let r = 1e-3;
        let p = bond.props(r, r, 2.0 * r);
        let l = BondLoad {
            normal_force: -0.3 * p.area * bond.shear_strength_pa,
            shear_force: Vec3::new(0.0, 0.2 * p.area * bond.shear_strength_pa, 0.0),
            twist_moment: 1e-3,
            bend_moment: Vec3::new(2e-3, 0.0, 0.0),
        };
        let (s, t) = bond_stresses(&p, &l);
        let s_expected = l.normal_force / p.area + 0.25 * 2e-3 * p.radius / p.inertia;
        let t_expected = 0.2 * bond.shear_strength_pa + 0.25 * 1e-3 * p.radius / p.polar;
        assert!((s / s_expected - 1.0).abs() < 1e-12, "{s} {s_expected}");
        assert!((t / t_expected - 1.0).abs() < 1e-12, "{t} {t_expected}");
        let tan = 40f64.to_radians().tan();
        let tau_c = bond.shear_strength_pa * (1.0 + 0.3 * tan);
        assert!((p.shear_strength_under(l.normal_force) / tau_c - 1.0).abs() < 1e-12);
        // A shear stress just under and just over τ̄c, through the pass's own test.
        let ends = BondEnds {
            x: [
                Vec3::zeros(),
                Vec3::new(0.0, 0.0, 2.0 * r)
                    * (1.0 - 0.3 * bond.shear_strength_pa / (p.kn_area / p.area) / (2.0 * r)),
            ],
            v: [Vec3::zeros(); 2],
            w: [Vec3::zeros(); 2],
            r: [r, r],
        };
        for (f, fails) in [(0.999, false), (1.001, true)] {
            let mut load = BondLoad {
                shear_force: Vec3::new(f * tau_c * p.area, 0.0, 0.0),
                ..BondLoad::default()
            };
            let u = update(&p, &mut load, &ends, 1e-7);
            assert!((load.normal_force / l.normal_force - 1.0).abs() < 1e-9);
            assert_eq!(u.failing, fails, "shear at {f} × τ̄c");
            assert_eq!(failure(&p, &load), fails.then_some(FailureMode::Shear));
            // Without the friction angle the same shear breaks the bond.
            let p0 = thesis_bond().props(r, r, 2.0 * r);
            assert_eq!(failure(&p0, &load), Some(FailureMode::Shear));
        }
    }
}
