//! The sphere–sphere pass on [`LANES`] touching pairs at once: the same results as
//! [`super::sphere_pass`], bit for bit, in a quarter of the vector instructions.
//!
//! Each chunk of candidate pairs is walked once to find which touch (the scalar
//! pass's test, `dist² < (r_i + r_j)²`), ending the contacts that stopped; the
//! touching pairs' indices are collected and then computed [`LANES`] at a time:
//! their particles' state is gathered into lanes, the law ([`SpringLaw::springs_lanes`];
//! the normal force and friction load lane by lane through the scalar law), friction,
//! rolling and twisting run on [`Lane`] arithmetic in the scalar kernel's order
//! ([`super::pair_law`], [`super::rolling`]), with the scalar branches as selects, and
//! the results and histories are written back per pair. IEEE arithmetic rounds a lane
//! as it rounds a scalar and nothing fuses a multiply with an add, so every pair gets
//! the scalar pass's bits; `tests` checks that on random pairs for every slot
//! combination and both instances.
//!
//! The scan asks for each touching pair's history and result as it finds it, and for
//! the second particle's position [`AHEAD`] candidates early ([`prefetch`]): on the
//! paper specimen these arrays are larger than the caches and their loads, not the
//! arithmetic, were what the pass waited on.
//!
//! Compiled twice, for the x86-64 baseline and with AVX2; [`instance`] picks the one
//! the CPU has (`DEMBOND_CONTACT_ISA=baseline` asks for the baseline, `scalar` for the
//! scalar pass, for benchmarks). Not here: the plate pass (a few thousand pairs, left
//! scalar), the scalar kernels and the law traits ([`super`]).

use super::rolling::ROLLING_DAMPING_RATIO;
use super::{
    ContactDurations, ContactHistory, PairSlots, ParticleView, PassCount, SpringLaw, by_chunk,
    count_ended,
};
use crate::engine::contact::PairForce;
#[cfg(target_arch = "x86_64")]
use crate::engine::simd::avx::F4;
use crate::engine::simd::{Isa, LANES, Lane, Lanes, V, prefetch, rotate_into_plane};
use crate::engine::state::Vec3;

/// How many candidates ahead the scan asks for the second particle's position.
const AHEAD: usize = 16;

/// Candidate pairs per task handed to a thread (as the scalar pass).
const CHUNK: usize = 512;

/// One chunk of candidates with what the pass writes for them.
struct Chunk<'a> {
    pairs: &'a [[u32; 2]],
    slots: PairSlots<'a>,
}

/// What every chunk reads.
#[derive(Clone, Copy)]
struct Shared<'a, P> {
    pv: &'a ParticleView<'a>,
    props: &'a [P],
    n_materials: usize,
    dt: f64,
}

/// The pass over one chunk on lane type `F`: touching pairs, contacts ended.
#[inline(always)]
fn run_chunk<F: Lane, L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
    c: Chunk,
    s: Shared<L::Pair>,
) -> (u64, ContactDurations) {
    let pv = s.pv;
    let Chunk {
        pairs,
        slots: mut c,
    } = c;
    let mut idx = [0u16; CHUNK];
    let mut n = 0;
    let mut acc = count_ended();
    for (k, pair) in pairs.iter().enumerate() {
        if let Some(ahead) = pairs.get(k + AHEAD) {
            // The second particle's position, which the scan reads out of order.
            prefetch(&pv.position[ahead[1] as usize]);
        }
        let (i, j) = (pair[0] as usize, pair[1] as usize);
        let d = pv.position[j] - pv.position[i];
        let sum = pv.radius[i] + pv.radius[j];
        // The scalar pass's `dist² >= sum²` ends the contact; anything else (NaN
        // included) computes it, as there.
        let touches = !matches!(
            d.norm_squared().partial_cmp(&(sum * sum)),
            Some(std::cmp::Ordering::Greater | std::cmp::Ordering::Equal)
        );
        let was = c.touches(k);
        if touches != was {
            begin_or_end(&mut c, k, touches, pv.counts(i), &mut acc.1);
        } else if touches {
            // The touching pairs' histories are read and their results written
            // after the scan: ask for them now.
            let (b, p) = c.at(k).expect("a touching pair has a place");
            prefetch(c.history_at(b, p));
            prefetch(c.result_at(b, p));
        }
        idx[n] = k as u16;
        n += touches as usize;
    }
    acc.0 = n as u64;
    for group in idx[..n].chunks(LANES) {
        // Fewer than LANES pairs repeat the last one; only the real lanes are written.
        let k: [usize; LANES] = std::array::from_fn(|l| group[l.min(group.len() - 1)] as usize);
        let at = k.map(|k| c.at(k).expect("a touching pair has a place"));
        let ends = k.map(|k| [pairs[k][0] as usize, pairs[k][1] as usize]);
        let history = at.map(|(b, p)| *c.history_at(b, p));
        let (out, history) = compute::<F, L, FR, RO, TW>(ends, history, s);
        for l in 0..group.len() {
            c.write(at[l], out[l], history[l]);
        }
    }
    acc
}

/// Pair `k` of a chunk begins to touch (from the default history; its place's result
/// is written after the scan) or stops, its duration counted where `counted`. Out of
/// the scan's loop: few pairs a step change, and with this inlined the scan took 1.4×
/// the time on the granular drop (docs/performance.md, twentieth part).
#[cold]
#[inline(never)]
fn begin_or_end(
    c: &mut PairSlots,
    k: usize,
    touches: bool,
    counted: bool,
    ended: &mut ContactDurations,
) {
    if touches {
        c.begin(k, ContactHistory::default(), PairForce::default());
    } else {
        let h = c.end(k);
        ended.add(if counted { h.steps } else { 0 });
    }
}

/// The lanes' inputs and the arithmetic of [`super::sphere_pass`]'s body and
/// [`super::pair_law`]; returns each lane's result and new history.
#[inline(always)]
#[allow(clippy::type_complexity)]
fn compute<F: Lane, L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
    pairs: [[usize; 2]; LANES],
    history: [ContactHistory; LANES],
    s: Shared<L::Pair>,
) -> ([PairForce; LANES], [ContactHistory; LANES]) {
    let pv = s.pv;
    let dt = F::splat(s.dt);
    let zero = F::splat(0.0);
    let end = |e: usize, of: &[Vec3]| V::<F>::gather(|l| of[pairs[l][e]]);
    let scalar = |e: usize, of: &[f64]| F::load(&std::array::from_fn(|l| of[pairs[l][e]]));
    let (xi, xj) = (end(0, pv.position), end(1, pv.position));
    let (ri0, rj0) = (scalar(0, pv.radius), scalar(1, pv.radius));
    let d = xj.sub(xi);
    let sum = ri0.add(rj0);
    let dist = d.norm_squared().sqrt();
    let n = d.div(dist);
    let delta = sum.sub(dist);
    let half = F::splat(0.5);
    let ri = ri0.sub(half.mul(delta));
    let rj = rj0.sub(half.mul(delta));
    let (wi, wj) = (end(0, pv.angular_velocity), end(1, pv.angular_velocity));
    let vc = end(1, pv.velocity)
        .sub(end(0, pv.velocity))
        .sub(wi.scale(ri).add(wj.scale(rj)).cross(n));
    let (mi, mj) = (scalar(0, pv.mass), scalar(1, pv.mass));
    let m_star = mi.mul(mj).div(mi.add(mj));
    let r_star = ri0.mul(rj0).div(sum);
    let props: [&L::Pair; LANES] = std::array::from_fn(|l| {
        let (a, b) = (pv.material[pairs[l][0]], pv.material[pairs[l][1]]);
        &s.props[a as usize * s.n_materials + b as usize]
    });
    let common = |f: fn(&super::PairCommon) -> f64| {
        F::load(&std::array::from_fn(|l| f(L::common(props[l]))))
    };
    let rot_inertia = if RO || TW {
        let a = scalar(0, pv.inertia).add(mi.mul(ri).mul(ri));
        let b = scalar(1, pv.inertia).add(mj.mul(rj).mul(rj));
        a.mul(b).div(a.add(b))
    } else {
        zero
    };
    let rel_spin = wi.sub(wj);
    let spin_angle = half.mul(wi.add(wj).dot(n)).mul(dt);

    // pair_law
    let (fn_el, sn, st) = L::springs_lanes(props, delta, r_star, ri0, rj0);
    let vn = vc.dot(n);
    let dashpot = common(|c| c.cn_factor).mul(sn.mul(m_star).sqrt()).mul(vn);
    let (fe, dp, rs) = (fn_el.to_array(), dashpot.to_array(), r_star.to_array());
    let f_n: Lanes = std::array::from_fn(|l| L::normal_force(props[l], fe[l], dp[l], rs[l]));
    let load = F::load(&std::array::from_fn(|l| {
        L::friction_load(props[l], f_n[l], rs[l])
    }));
    let mut force = n.scale(F::load(&f_n));
    let hist = |f: fn(&ContactHistory) -> Vec3| V::<F>::gather(|l| f(&history[l]));
    let mut tangential = V::zeros();
    if FR {
        let vt = vc.sub(n.scale(vn));
        let s0 = rotate_into_plane(hist(|h| h.tangential), n, spin_angle).sub(vt.scale(st.mul(dt)));
        let f = s0.sub(vt.scale(common(|c| c.ct_factor).mul(st.mul(m_star).sqrt())));
        let limit = common(|c| c.friction).mul(load);
        let norm = f.norm_squared().sqrt();
        let factor = F::select(norm.gt(zero), limit.div(norm), zero);
        let capped = f.scale(factor);
        let over = norm.gt(limit);
        let f = V::select(over, capped, f);
        tangential = V::select(over, capped, s0);
        force = force.add(f);
    }
    let mut moment_i = V::<F>::zeros();
    let mut rolling = V::zeros();
    if RO {
        let mu_r = common(|c| c.rolling_friction);
        let kr = F::splat(2.25)
            .mul(sn)
            .mul(mu_r)
            .mul(mu_r)
            .mul(r_star)
            .mul(r_star);
        let w_roll = rel_spin.sub(n.scale(rel_spin.dot(n)));
        let m = rotate_into_plane(hist(|h| h.rolling), n, spin_angle).sub(w_roll.scale(kr.mul(dt)));
        let limit = mu_r.mul(r_star).mul(load);
        let norm = m.norm_squared().sqrt();
        let capped = V::select(norm.gt(zero), m.scale(limit.div(norm)), m);
        let cr = F::splat(2.0 * ROLLING_DAMPING_RATIO).mul(rot_inertia.mul(kr).sqrt());
        let damped = m.sub(w_roll.scale(cr));
        let at_limit = norm.ge(limit);
        rolling = V::select(at_limit, capped, m);
        moment_i = moment_i.add(V::select(at_limit, capped, damped));
    }
    let mut twisting = zero;
    if TW {
        let a = r_star.mul(delta).sqrt();
        let ktw = half.mul(st).mul(a).mul(a);
        let rel_n = rel_spin.dot(n);
        let spring = F::load(&std::array::from_fn(|l| history[l].twisting));
        let m = spring.sub(ktw.mul(rel_n).mul(dt));
        let limit = common(|c| c.twisting_friction).mul(a).mul(load);
        let capped = F::copysign(limit, m);
        let damped = m.sub(
            F::splat(2.0 * ROLLING_DAMPING_RATIO)
                .mul(rot_inertia.mul(ktw).sqrt())
                .mul(rel_n),
        );
        let at_limit = m.abs().ge(limit);
        twisting = F::select(at_limit, capped, m);
        moment_i = moment_i.add(n.scale(F::select(at_limit, capped, damped)));
    }

    let nxf = n.cross(force).neg();
    let torque_i = nxf.scale(ri).add(moment_i).lanes();
    let torque_j = nxf.scale(rj).sub(moment_i).lanes();
    let force = force.lanes();
    let (tangential, rolling, twisting) =
        (tangential.lanes(), rolling.lanes(), twisting.to_array());
    let out = std::array::from_fn(|l| PairForce {
        force_j: force[l],
        torque_i: torque_i[l],
        torque_j: torque_j[l],
    });
    let new_history = std::array::from_fn(|l| ContactHistory {
        tangential: if FR {
            tangential[l]
        } else {
            history[l].tangential
        },
        rolling: if RO { rolling[l] } else { history[l].rolling },
        twisting: if TW { twisting[l] } else { history[l].twisting },
        steps: history[l].steps.saturating_add(1),
    });
    (out, new_history)
}

/// A compiled instance of the pass over one chunk: the baseline or AVX2.
trait ChunkIsa {
    fn run<L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
        c: Chunk,
        s: Shared<L::Pair>,
    ) -> (u64, ContactDurations);
}

/// The x86-64 baseline (or the target's own) instance.
struct Baseline;

impl ChunkIsa for Baseline {
    fn run<L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
        c: Chunk,
        s: Shared<L::Pair>,
    ) -> (u64, ContactDurations) {
        run_chunk::<Lanes, L, FR, RO, TW>(c, s)
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2_unchecked<L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
    c: Chunk,
    s: Shared<L::Pair>,
) -> (u64, ContactDurations) {
    run_chunk::<F4, L, FR, RO, TW>(c, s)
}

/// The AVX2 instance; [`instance`] hands out its pass only where the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
impl ChunkIsa for Avx2 {
    fn run<L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
        c: Chunk,
        s: Shared<L::Pair>,
    ) -> (u64, ContactDurations) {
        // SAFETY: reached only through `pass::<Avx2, ..>`, which `instance` returns
        // only after `Isa::avx2_present()`.
        unsafe { chunk_avx2_unchecked::<L, FR, RO, TW>(c, s) }
    }
}

/// The lane pass over every candidate with chunk instance `I`, on the threads of the
/// current pool (the signature of [`super::sphere_pass`]).
fn pass<I: ChunkIsa, L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
    pv: &ParticleView,
    pairs: &[[u32; 2]],
    slots: PairSlots,
    props: &[L::Pair],
    n_materials: usize,
    dt: f64,
) -> PassCount {
    let s = Shared {
        pv,
        props,
        n_materials,
        dt,
    };
    let counts = by_chunk(slots, pairs, CHUNK, |pairs, slots| {
        I::run::<L, FR, RO, TW>(Chunk { pairs, slots }, s)
    });
    PassCount::of::<FR, RO, TW>(pairs.len(), counts)
}

/// A sphere–sphere pass with [`super::sphere_pass`]'s signature.
pub type SpherePassFn<P> = fn(&ParticleView, &[[u32; 2]], PairSlots, &[P], usize, f64) -> PassCount;

/// Which sphere–sphere pass a run uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ContactIsa {
    /// [`super::sphere_pass`], pair by pair.
    Scalar,
    /// The lane pass on the given instruction set.
    Lanes(Isa),
}

impl ContactIsa {
    /// The lane pass with AVX2 where the CPU has it; `DEMBOND_CONTACT_ISA=baseline` or
    /// `scalar` asks for the others (benchmarks compare them).
    pub fn chosen() -> ContactIsa {
        match std::env::var("DEMBOND_CONTACT_ISA").as_deref() {
            Ok("scalar") => ContactIsa::Scalar,
            _ => ContactIsa::Lanes(Isa::chosen("DEMBOND_CONTACT_ISA")),
        }
    }
}

/// The sphere–sphere pass for `isa` (AVX2 falls back to the baseline where the CPU
/// lacks it); every choice gives the same bits.
pub fn instance<L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
    isa: ContactIsa,
) -> SpherePassFn<L::Pair> {
    match isa {
        ContactIsa::Scalar => super::sphere_pass::<L, FR, RO, TW>,
        #[cfg(target_arch = "x86_64")]
        ContactIsa::Lanes(Isa::Avx2) if Isa::avx2_present() => pass::<Avx2, L, FR, RO, TW>,
        ContactIsa::Lanes(_) => pass::<Baseline, L, FR, RO, TW>,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::bond::parallel::tests::Rng;
    use crate::engine::contact::{
        ContactLaw, Dmt, HertzMindlin, LinearSpringDashpot, TouchingContacts,
    };
    use crate::engine::model::Material;

    /// Random pairs around contact (about half touching), spins up to 10⁶ rad/s,
    /// histories zero (the rotation's first branch), moderate and beyond the Coulomb,
    /// rolling and twisting limits, some pairs that touched and no longer do.
    struct Sample {
        radius: Vec<f64>,
        mass: Vec<f64>,
        inertia: Vec<f64>,
        material: Vec<u16>,
        position: Vec<Vec3>,
        velocity: Vec<Vec3>,
        spin: Vec<Vec3>,
        pairs: Vec<[u32; 2]>,
        history: Vec<ContactHistory>,
    }

    fn sample(np: usize, seed: u64) -> Sample {
        let mut rng = Rng(seed);
        let mut s = Sample {
            radius: Vec::new(),
            mass: Vec::new(),
            inertia: Vec::new(),
            material: Vec::new(),
            position: Vec::new(),
            velocity: Vec::new(),
            spin: Vec::new(),
            pairs: Vec::new(),
            history: Vec::new(),
        };
        for b in 0..np {
            let r = [
                0.75e-3 * (1.0 + 0.3 * rng.next()),
                0.75e-3 * (1.0 + 0.3 * rng.next()),
            ];
            let dir = rng.vec(1.0).normalize();
            let xa = rng.vec(1e-2);
            let dist = (r[0] + r[1]) * (1.0 + 0.02 * rng.next());
            s.position.push(xa);
            s.position.push(xa + dir * dist);
            let big = if b % 7 == 0 { 1e6 } else { 1e3 };
            for (e, &r) in r.iter().enumerate() {
                let m = 2400.0 * 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
                s.radius.push(r);
                s.mass.push(m);
                s.inertia.push(0.4 * m * r * r);
                s.material.push(((b + e) % 2) as u16);
                s.velocity.push(rng.vec(1.0));
                s.spin.push(rng.vec(big));
            }
            s.pairs.push([2 * b as u32, 2 * b as u32 + 1]);
            s.history.push(if b % 5 == 0 {
                ContactHistory::default()
            } else {
                ContactHistory {
                    tangential: rng.vec(20.0),
                    rolling: rng.vec(1e-3),
                    twisting: 5e-5 * rng.next(),
                    steps: 1 + (b % 40) as u32,
                }
            });
        }
        s
    }

    fn bits(v: Vec3) -> [u64; 3] {
        [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]
    }

    /// Three passes of the scalar pass and of a lane instance from the same start:
    /// the same counts, touching flags, results and histories, bit for bit.
    fn check<L: SpringLaw, const FR: bool, const RO: bool, const TW: bool>(
        props: &[L::Pair],
        isa: Isa,
    ) {
        let s = sample(3_001, 5);
        let pv = ParticleView {
            radius: &s.radius,
            mass: &s.mass,
            inertia: &s.inertia,
            material: &s.material,
            position: &s.position,
            velocity: &s.velocity,
            angular_velocity: &s.spin,
            counted: None,
        };
        let n = s.pairs.len();
        let start =
            || TouchingContacts::from_each(s.history.iter().map(|h| (*h, PairForce::default())));
        let (mut t1, mut t2) = (start(), start());
        let lanes = instance::<L, FR, RO, TW>(ContactIsa::Lanes(isa));
        let dt = 2e-8;
        let mut touched = 0;
        for pass in 0..3 {
            let a =
                super::super::sphere_pass::<L, FR, RO, TW>(&pv, &s.pairs, t1.slots(), props, 2, dt);
            let b = lanes(&pv, &s.pairs, t2.slots(), props, 2, dt);
            let what = format!(
                "{} {FR} {RO} {TW} {isa:?} pass {pass}",
                std::any::type_name::<L>()
            );
            assert_eq!(a, b, "{what}");
            for k in 0..n {
                assert_eq!(t1.touches(k), t2.touches(k), "pair {k}, {what}");
                let (x, y) = (&t1.result_or_zero(k), &t2.result_or_zero(k));
                assert_eq!(bits(x.force_j), bits(y.force_j), "force, pair {k}, {what}");
                assert_eq!(
                    bits(x.torque_i),
                    bits(y.torque_i),
                    "torque i, pair {k}, {what}"
                );
                assert_eq!(
                    bits(x.torque_j),
                    bits(y.torque_j),
                    "torque j, pair {k}, {what}"
                );
                let (x, y) = (&t1.history(k), &t2.history(k));
                assert_eq!(bits(x.tangential), bits(y.tangential), "pair {k}, {what}");
                assert_eq!(bits(x.rolling), bits(y.rolling), "pair {k}, {what}");
                assert_eq!(
                    x.twisting.to_bits(),
                    y.twisting.to_bits(),
                    "pair {k}, {what}"
                );
                assert_eq!(x.steps, y.steps, "pair {k}, {what}");
            }
            touched = a.touching;
        }
        // The sample has pairs on both sides of contact.
        assert!(touched > 1_000 && touched < 2_000, "{touched} touching");
    }

    fn all_slots<L: SpringLaw>(props: &[L::Pair]) {
        for isa in [Isa::Baseline, Isa::Avx2] {
            check::<L, false, false, false>(props, isa);
            check::<L, false, false, true>(props, isa);
            check::<L, false, true, false>(props, isa);
            check::<L, false, true, true>(props, isa);
            check::<L, true, false, false>(props, isa);
            check::<L, true, false, true>(props, isa);
            check::<L, true, true, false>(props, isa);
            check::<L, true, true, true>(props, isa);
        }
    }

    fn props<L: ContactLaw>(law: &L) -> Vec<L::Pair> {
        let m = [Material::THESIS_CONCRETE, Material::STEEL];
        m.iter()
            .flat_map(|a| m.iter().map(move |b| law.pair(a, b)))
            .collect()
    }

    #[test]
    fn hertz_mindlin_lanes_give_the_scalar_pass_bit_for_bit() {
        let law = HertzMindlin {
            rolling_friction: 0.05,
            twisting_friction: 0.02,
            ..HertzMindlin::default()
        };
        all_slots::<HertzMindlin>(&props(&law));
    }

    #[test]
    fn linear_and_dmt_lanes_give_the_scalar_pass_bit_for_bit() {
        let linear = LinearSpringDashpot {
            rolling_friction: 0.05,
            twisting_friction: 0.02,
            ..LinearSpringDashpot::default()
        };
        all_slots::<LinearSpringDashpot>(&props(&linear));
        let dmt = Dmt {
            hertz: HertzMindlin {
                rolling_friction: 0.05,
                twisting_friction: 0.02,
                ..HertzMindlin::default()
            },
            work_of_adhesion_j_m2: 0.5,
        };
        all_slots::<Dmt>(&props(&dmt));
    }
}
