//! Gathering per-pair results per particle, damping and central-difference
//! integration (model.md §4).
//!
//! Leapfrog (central differences): v(t + dt/2) = v(t − dt/2) + dt F(t)/m,
//! x(t + dt) = x(t) + dt v(t + dt/2); the same for ω with the sphere's isotropic
//! inertia 2/5 m R² (no gyroscopic term for a sphere).
//!
//! Local (non-viscous) damping, Potyondy & Cundall 2004: each component of force and
//! moment is reduced by α |F_i| sign(v_i). Viscous damping: F −= c m v with c in 1/s.

use crate::engine::contact::{PairForce, TouchingContacts};
use crate::engine::csr::Csr;
use crate::engine::state::Vec3;
use nalgebra::{Quaternion, UnitQuaternion};
use rayon::prelude::*;

/// One kind of pair result the gather sums: the gather lists and the results.
#[derive(Clone, Copy)]
pub struct GatherList<'a> {
    /// Per-particle lists of (pair, side).
    pub csr: &'a Csr,
    /// The pairs' results.
    pub results: PairResults<'a>,
}

/// Where a kind of pair keeps its results.
#[derive(Clone, Copy)]
pub enum PairResults<'a> {
    /// One result per pair, every one read (bonds).
    Each(&'a [PairForce]),
    /// The results of the touching pairs only: the others' are zero and are not read
    /// (contacts).
    Touching(&'a TouchingContacts),
}

/// Particles per task of the gather: each task is a plain loop over its particles,
/// so the per-particle sum is compiled into it (a closure per particle handed to
/// rayon was left as a call per particle in one build of the same code, and took 1.2×
/// the time: docs/performance.md, tenth part).
const GATHER_CHUNK: usize = 1024;

/// Sums, for every particle, the results of its pairs (bonds, contacts, plates) and
/// gravity into `force` and `torque`. The order of the sum is fixed by the CSR lists.
/// Pairs that do not touch are skipped: their results are exact zeros, and x − 0 = x
/// and x + 0 = x for every x but −0 (which becomes +0 when a +0 is added, a sign of
/// zero no later step can see).
#[allow(clippy::too_many_arguments)]
pub fn gather<const GRAVITY: bool>(
    first: usize,
    force: &mut [Vec3],
    torque: &mut [Vec3],
    mass: &[f64],
    gravity: Vec3,
    lists: &[GatherList],
    plate_list: Option<GatherList>,
) -> (u64, u64) {
    force
        .par_chunks_mut(GATHER_CHUNK)
        .zip(torque.par_chunks_mut(GATHER_CHUNK))
        .enumerate()
        .for_each(|(c, (fc, tc))| {
            let k0 = first + c * GATHER_CHUNK;
            for (i, (f, t)) in fc.iter_mut().zip(tc.iter_mut()).enumerate() {
                let k = k0 + i;
                let (mut fs, ts) = sum_of_pairs(k, lists, plate_list.as_ref());
                if GRAVITY {
                    fs += gravity * mass[k];
                }
                *f = fs;
                *t = ts;
            }
        });
    let n = force.len() as u64;
    (n, if GRAVITY { n } else { 0 })
}

/// Particle `k`'s force and torque from its pairs, in list order.
#[inline(always)]
fn sum_of_pairs(k: usize, lists: &[GatherList], plate_list: Option<&GatherList>) -> (Vec3, Vec3) {
    let mut fs = Vec3::zeros();
    let mut ts = Vec3::zeros();
    // Entry `e` names pair e >> 1 and its side: 0 for i (−force on j, torque on i),
    // 1 for j. Without a branch on the side: the force is added times ∓1, and
    // x + (−1 · y) is x − y bit for bit (IEEE 754 defines x − y as x + (−y), and
    // −1 · y is y with its sign flipped, zeros and infinities included); the torque is
    // the side's row of the result. Within a particle's list the sides come in runs
    // that change, and the branch they made was mispredicted at each change.
    let mut add = |e: u32, o: &PairForce| {
        let side = (e & 1) as usize;
        fs += o.force_j * [-1.0, 1.0][side];
        ts += o.torques()[side];
    };
    for list in lists {
        match list.results {
            PairResults::Each(out) => {
                for &e in list.csr.of(k) {
                    add(e, &out[(e >> 1) as usize]);
                }
            }
            PairResults::Touching(t) => {
                for &e in list.csr.of(k) {
                    if let Some(o) = t.result((e >> 1) as usize) {
                        add(e, o);
                    }
                }
            }
        }
    }
    if let Some(list) = plate_list {
        // A plate pair's entries are all on the particle's side.
        let each = |p: usize| match list.results {
            PairResults::Each(out) => Some(&out[p]),
            PairResults::Touching(t) => t.result(p),
        };
        for &e in list.csr.of(k) {
            if let Some(o) = each((e >> 1) as usize) {
                fs -= o.force_j;
                ts += o.torque_i;
            }
        }
    }
    (fs, ts)
}

/// Local damping: F_i − α |F_i| sign(v_i) per component.
#[inline(always)]
fn local_damping(f: Vec3, v: &Vec3, alpha: f64) -> Vec3 {
    Vec3::new(
        f.x - alpha * f.x.abs() * sign(v.x),
        f.y - alpha * f.y.abs() * sign(v.y),
        f.z - alpha * f.z.abs() * sign(v.z),
    )
}

#[inline(always)]
fn sign(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Damping parameters.
#[derive(Clone, Copy, Debug, Default)]
pub struct Damping {
    /// Local damping coefficient α.
    pub local: f64,
    /// Viscous damping c (1/s): F −= c m v, M −= c I ω.
    pub viscous_per_s: f64,
}

/// What one integration did: particles integrated, and those whose rotation was
/// integrated, locally damped, viscously damped (as the compiled kernel ran them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IntegrateCount {
    /// Particles integrated.
    pub integrated: u64,
    /// Particles whose rotation was integrated.
    pub rotation: u64,
    /// Particles whose orientation was integrated.
    pub orientation: u64,
    /// Particles locally damped.
    pub local_damping: u64,
    /// Particles viscously damped.
    pub viscous_damping: u64,
}

/// Mutable per-particle arrays the integrator updates.
pub struct Motion<'a> {
    /// Positions (m).
    pub position: &'a mut [Vec3],
    /// Velocities (m/s).
    pub velocity: &'a mut [Vec3],
    /// Angular velocities (rad/s).
    pub angular_velocity: &'a mut [Vec3],
    /// Orientations.
    pub orientation: &'a mut [UnitQuaternion<f64>],
}

/// One leapfrog step. Returns the largest squared displacement from `reference`
/// (the positions at the last pair-list rebuild), or +∞ if any updated value is not
/// finite, and what it did. `ROTATION` off leaves ω and orientation untouched;
/// `ORIENTATION` off (or `ROTATION` off) leaves the orientation untouched.
#[allow(clippy::too_many_arguments)]
pub fn step<
    const ROTATION: bool,
    const ORIENTATION: bool,
    const LOCAL: bool,
    const VISCOUS: bool,
>(
    m: Motion,
    force: &[Vec3],
    torque: &[Vec3],
    inv_mass: &[f64],
    inv_inertia: &[f64],
    reference: &[Vec3],
    damping: Damping,
    dt: f64,
) -> (f64, IntegrateCount) {
    let n = m.position.len() as u64;
    // Each task a plain loop over its own particles, as the gather's (a closure per
    // particle handed to rayon need not be inlined into its loop).
    let max_d2 = m
        .position
        .par_chunks_mut(INTEGRATE_CHUNK)
        .zip(m.velocity.par_chunks_mut(INTEGRATE_CHUNK))
        .zip(m.angular_velocity.par_chunks_mut(INTEGRATE_CHUNK))
        .zip(m.orientation.par_chunks_mut(INTEGRATE_CHUNK))
        .enumerate()
        .map(|(c, (((xc, vc), wc), qc))| {
            let k0 = c * INTEGRATE_CHUNK;
            let mut max_d2: f64 = 0.0;
            for (i, (((x, v), w), q)) in xc
                .iter_mut()
                .zip(vc.iter_mut())
                .zip(wc.iter_mut())
                .zip(qc.iter_mut())
                .enumerate()
            {
                let k = k0 + i;
                let d2 = advance::<ROTATION, ORIENTATION, LOCAL, VISCOUS>(
                    x,
                    v,
                    w,
                    q,
                    force[k],
                    torque[k],
                    inv_mass[k],
                    inv_inertia[k],
                    &reference[k],
                    damping,
                    dt,
                );
                max_d2 = max_d2.max(d2);
            }
            max_d2
        })
        .reduce(|| 0.0, f64::max);
    let count = IntegrateCount {
        integrated: n,
        rotation: if ROTATION { n } else { 0 },
        orientation: if ROTATION && ORIENTATION { n } else { 0 },
        local_damping: if LOCAL { n } else { 0 },
        viscous_damping: if VISCOUS { n } else { 0 },
    };
    (max_d2, count)
}

/// Particles per task of the integration.
const INTEGRATE_CHUNK: usize = 1024;

/// One particle's leapfrog step ([`step`]); returns its squared displacement from
/// `reference`, or +∞ where an updated value is not finite.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn advance<
    const ROTATION: bool,
    const ORIENTATION: bool,
    const LOCAL: bool,
    const VISCOUS: bool,
>(
    x: &mut Vec3,
    v: &mut Vec3,
    w: &mut Vec3,
    q: &mut UnitQuaternion<f64>,
    force: Vec3,
    torque: Vec3,
    im: f64,
    ii: f64,
    reference: &Vec3,
    damping: Damping,
    dt: f64,
) -> f64 {
    if im == 0.0 {
        // A fixed particle keeps its prescribed velocities.
        *x += *v * dt;
        if ROTATION && ORIENTATION {
            turn(q, w, dt);
        }
        return (*x - reference).norm_squared();
    }
    let mut f = force;
    if VISCOUS {
        f -= *v * (damping.viscous_per_s / im);
    }
    if LOCAL {
        f = local_damping(f, v, damping.local);
    }
    *v += f * (im * dt);
    *x += *v * dt;
    let mut finite = x.iter().chain(v.iter()).all(|c| c.is_finite());
    if ROTATION {
        let mut t = torque;
        if VISCOUS {
            t -= *w * (damping.viscous_per_s / ii);
        }
        if LOCAL {
            t = local_damping(t, w, damping.local);
        }
        *w += t * (ii * dt);
        if ORIENTATION {
            turn(q, w, dt);
        }
        finite &= w.iter().all(|c| c.is_finite());
    }
    if !finite {
        return f64::INFINITY;
    }
    (*x - reference).norm_squared()
}

/// q(t + dt) = normalise(q + ½ dt (0, ω) q): the orientation turned by ω over dt.
#[inline(always)]
fn turn(q: &mut UnitQuaternion<f64>, w: &Vec3, dt: f64) {
    let half = *w * (0.5 * dt);
    let dq = Quaternion::new(0.0, half.x, half.y, half.z) * q.into_inner();
    *q = UnitQuaternion::new_normalize(q.into_inner() + dq);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pack::lattice::SplitMix64;

    /// The gather's branch-free sum gives, particle by particle, the bits of the sum
    /// the branch on the side made (−force and the torque on i where the particle is
    /// a pair's first, +force and the torque on j where it is the second), over
    /// particles whose lists mix both sides, results with zeros of both signs among
    /// their components, and pairs whose results cancel.
    #[test]
    fn the_gather_adds_each_side_as_the_branch_on_it_did() {
        let n = 7;
        let mut rng = SplitMix64(19);
        let mut pairs = Vec::new();
        let mut out = Vec::new();
        for p in 0..60u64 {
            let a = (rng.next_u64() % n as u64) as u32;
            let b = (a + 1 + (rng.next_u64() % (n as u64 - 1)) as u32) % n as u32;
            pairs.push((a.min(b), Some(a.max(b))));
            let mut v = || {
                let mut c = Vec3::new(rng.symmetric(), rng.symmetric(), rng.symmetric());
                match p % 5 {
                    0 => c.x = 0.0,
                    1 => c.y = -0.0,
                    _ => {}
                }
                c
            };
            let r = PairForce {
                force_j: v(),
                torque_i: v(),
                torque_j: v(),
            };
            out.push(r);
            if p % 9 == 0 {
                // The same pair again with the opposite result: sums that cancel.
                pairs.push((a.min(b), Some(a.max(b))));
                out.push(PairForce {
                    force_j: -r.force_j,
                    torque_i: -r.torque_i,
                    torque_j: -r.torque_j,
                });
            }
        }
        let csr = Csr::build(n, pairs.iter().copied());
        let mut force = vec![Vec3::zeros(); n];
        let mut torque = vec![Vec3::zeros(); n];
        let lists = [GatherList {
            csr: &csr,
            results: PairResults::Each(&out),
        }];
        gather::<false>(
            0,
            &mut force,
            &mut torque,
            &[1.0; 7],
            Vec3::zeros(),
            &lists,
            None,
        );
        let mut sides = [0usize; 2];
        for k in 0..n {
            let (mut f, mut t) = (Vec3::zeros(), Vec3::zeros());
            for &e in csr.of(k) {
                let o = &out[(e >> 1) as usize];
                sides[(e & 1) as usize] += 1;
                if e & 1 == 0 {
                    f -= o.force_j;
                    t += o.torque_i;
                } else {
                    f += o.force_j;
                    t += o.torque_j;
                }
            }
            for c in 0..3 {
                assert_eq!(force[k][c].to_bits(), f[c].to_bits(), "force of {k}");
                assert_eq!(torque[k][c].to_bits(), t[c].to_bits(), "torque of {k}");
            }
        }
        assert!(sides[0] > 50 && sides[1] > 50, "{sides:?}");
    }
}
