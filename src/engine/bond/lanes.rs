//! The parallel-bond update ([`super::parallel::update`]) on [`LANES`] bonds at once,
//! over the structure-of-arrays blocks of [`super::blocks`], and its pass.
//!
//! Every operation is the scalar law's, in the scalar law's order, lane by lane
//! (the same sums of the same products, the same square roots and divisions; the
//! scalar branches become selects), so each lane gives the scalar law's bits: IEEE
//! arithmetic rounds a vector lane as it rounds a scalar, and nothing here fuses a
//! multiply with an add. `tests` checks it against the scalar law on random bonds.
//!
//! The arithmetic is written on `[f64; LANES]` arrays, which the compiler turns into
//! vector instructions; the pass is compiled twice, for the x86-64 baseline (SSE2,
//! two lanes per instruction) and with AVX2 (four), and [`chosen`] picks the one the
//! CPU running it has. Both give the same bits, so a checkpoint resumes identically
//! on either.
//!
//! Not here: the layout and conversions ([`super::blocks`]), the graph and failure
//! log ([`super::BondGraph`]).

use super::blocks::{LANES, LoadBlock, PropBlock, PropView};
use crate::engine::contact::PairForce;
#[cfg(target_arch = "x86_64")]
use crate::engine::simd::avx;
use crate::engine::simd::{Lane, Lanes, V, prefetch_first_line, rotate_into_plane};
use crate::engine::state::Vec3;
use rayon::prelude::*;

pub use crate::engine::simd::Isa;

/// How many blocks ahead the pass asks for the second particles' state.
const AHEAD_BLOCKS: usize = 4;

/// Both particles' state for the bonds of one block.
struct Ends<F> {
    x: [V<F>; 2],
    v: [V<F>; 2],
    w: [V<F>; 2],
    r: [F; 2],
}

/// Force on B and torques on A and B of each lane.
struct Out<F> {
    force_j: V<F>,
    torque_i: V<F>,
    torque_j: V<F>,
}

/// [`super::parallel::update`] on the [`LANES`] bonds of a block: updates their loads
/// and returns their results and which of them fail.
#[inline(always)]
fn update<F: Lane>(p: &PropBlock, load: &mut LoadBlock, e: &Ends<F>, dt: f64) -> (Out<F>, u8) {
    let dt = F::splat(dt);
    let one = F::splat(1.0);
    let d = e.x[1].sub(e.x[0]);
    let dist = d.norm_squared().sqrt();
    let n = d.scale(one.div(dist));
    let ra = e.r[0].add(F::splat(0.5).mul(dist.sub(e.r[0]).sub(e.r[1])));
    let rb = dist.sub(ra);
    let (wa, wb) = (e.w[0], e.w[1]);
    let vc = e.v[1]
        .sub(e.v[0])
        .sub(wa.scale(ra).add(wb.scale(rb)).cross(n));
    let du = vc.scale(dt);
    let du_s = du.sub(n.scale(du.dot(n)));
    let spin = F::splat(0.5).mul(wa.add(wb).dot(n)).mul(dt);
    let dtheta = wb.sub(wa).scale(dt);
    let dtheta_n = dtheta.dot(n);
    let dtheta_s = dtheta.sub(n.scale(dtheta_n));

    let normal = F::load(&p.kn_area).mul(dist.sub(F::load(&p.rest_length)));
    let shear =
        rotate_into_plane(V::load(&load.shear_force), n, spin).sub(du_s.scale(F::load(&p.ks_area)));
    let twist = F::load(&load.twist_moment).sub(F::load(&p.ks_polar).mul(dtheta_n));
    let bend = rotate_into_plane(V::load(&load.bend_moment), n, spin)
        .sub(dtheta_s.scale(F::load(&p.kn_inertia)));
    normal.store(&mut load.normal_force);
    shear.store(&mut load.shear_force);
    twist.store(&mut load.twist_moment);
    bend.store(&mut load.bend_moment);

    // The scalar law's square-root-free failure test (its comments say why).
    let rest_t = one.sub(normal.mul(F::load(&p.tension_per_n)));
    let rest_s = one
        .sub(twist.abs().mul(F::load(&p.twist_per_nm)))
        .sub(normal.mul(F::load(&p.friction_per_n)));
    let bend2 = bend.norm_squared().mul(F::load(&p.bending2_per_nm2));
    let shear2 = shear.norm_squared().mul(F::load(&p.shear2_per_n2));
    let finite = F::and(
        F::and(rest_t.is_finite(), rest_s.is_finite()),
        F::and(bend2.is_finite(), shear2.is_finite()),
    );
    let zero = F::splat(0.0);
    let exceeded = F::or(
        F::or(rest_t.le(zero), bend2.ge(rest_t.mul(rest_t))),
        F::or(rest_s.le(zero), shear2.ge(rest_s.mul(rest_s))),
    );
    let failing = F::bits(F::and(finite, exceeded));
    let f_b = shear.sub(n.scale(normal));
    let m_b = n.scale(twist).add(bend);
    let nxf = n.cross(f_b).neg();
    (
        Out {
            force_j: f_b,
            torque_i: nxf.scale(ra).sub(m_b),
            torque_j: nxf.scale(rb).add(m_b),
        },
        failing,
    )
}

/// The particle state the pass reads.
#[derive(Clone, Copy)]
pub struct Particles<'a> {
    /// Positions (m).
    pub position: &'a [Vec3],
    /// Velocities (m/s).
    pub velocity: &'a [Vec3],
    /// Angular velocities (rad/s).
    pub angular_velocity: &'a [Vec3],
    /// Radii (m).
    pub radius: &'a [f64],
}

/// One contiguous run of blocks: `pairs`, `out` and `failed` (a mask per block, bit
/// `l` for lane `l`) hold exactly its bonds and blocks.
pub struct Run<'a> {
    /// Particle index pairs of the run's bonds.
    pub pairs: &'a [[u32; 2]],
    /// The run's constant blocks.
    pub props: PropView<'a>,
    /// The run's load blocks.
    pub loads: &'a mut [LoadBlock],
    /// One result per bond.
    pub out: &'a mut [PairForce],
    /// One failure mask per block.
    pub failed: &'a mut [u8],
}

#[inline(always)]
fn run_blocks<F: Lane>(run: Run, s: Particles, dt: f64) {
    let (pairs, out) = (run.pairs, run.out);
    let each = run.loads.iter_mut().zip(run.failed).enumerate();
    match run.props {
        PropView::PerBond(props) => {
            for ((k, (load, mask)), p) in each.zip(props) {
                block::<F>(k, p, load, mask, pairs, out, s, dt);
            }
        }
        PropView::Shared(common, rest_length) => {
            // The shared constants in one block on the stack, its rest lengths the
            // block's: the same values the per-bond blocks would hold.
            let mut p = *common;
            for ((k, (load, mask)), r) in each.zip(rest_length) {
                p.rest_length = *r;
                block::<F>(k, &p, load, mask, pairs, out, s, dt);
            }
        }
    }
}

/// Block `k` of a run: its bonds' loads and results from constants `p`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn block<F: Lane>(
    k: usize,
    p: &PropBlock,
    load: &mut LoadBlock,
    mask: &mut u8,
    pairs_all: &[[u32; 2]],
    out_all: &mut [PairForce],
    s: Particles,
    dt: f64,
) {
    // The second particles of the bonds a few blocks ahead, which sit out of
    // order (the first particles come in order, and the hardware sees to them).
    let ahead = (k + AHEAD_BLOCKS) * LANES;
    for b in pairs_all.iter().skip(ahead).take(LANES) {
        let j = b[1] as usize;
        prefetch_first_line(&s.position[j]);
        prefetch_first_line(&s.velocity[j]);
        prefetch_first_line(&s.angular_velocity[j]);
    }
    let first = k * LANES;
    let pairs = &pairs_all[first..(first + LANES).min(pairs_all.len())];
    let out = &mut out_all[first..first + pairs.len()];
    let mut idx = [[pairs[0][0] as usize, pairs[0][1] as usize]; LANES];
    for (l, p) in pairs.iter().enumerate() {
        idx[l] = [p[0] as usize, p[1] as usize];
    }
    let gather = |end: usize, of: &[Vec3]| F::gather3(of, &idx.map(|i| i[end]));
    let radius = |end: usize| {
        let mut r = [0.0; LANES];
        for (l, r) in r.iter_mut().enumerate() {
            *r = s.radius[idx[l][end]];
        }
        F::load(&r)
    };
    let ends = Ends {
        x: [gather(0, s.position), gather(1, s.position)],
        v: [gather(0, s.velocity), gather(1, s.velocity)],
        w: [gather(0, s.angular_velocity), gather(1, s.angular_velocity)],
        r: [radius(0), radius(1)],
    };
    let (o, failing) = update(p, load, &ends, dt);
    let (f, ti, tj) = (o.force_j, o.torque_i, o.torque_j);
    let rows = [f.x, f.y, f.z, ti.x, ti.y, ti.z, tj.x, tj.y, tj.z];
    if failing == 0
        && let Ok(out) = <&mut [PairForce; LANES]>::try_from(&mut *out)
    {
        F::transpose9(&rows, PairForce::rows_mut(out));
        *mask = 0;
        return;
    }
    // A short last block or a failing bond: the block's results through a buffer,
    // then each real lane's, zero where its bond fails.
    let mut all = [PairForce::default(); LANES];
    F::transpose9(&rows, PairForce::rows_mut(&mut all));
    let mut m = 0u8;
    for (l, (out, r)) in out.iter_mut().zip(all).enumerate() {
        if failing >> l & 1 == 1 {
            *out = PairForce::default();
            m |= 1 << l;
        } else {
            *out = r;
        }
    }
    *mask = m;
}

/// A compiled instance of the pass over one run of blocks.
pub type RunFn = fn(Run, Particles, f64);

/// The x86-64 baseline instance.
fn run_baseline(run: Run, s: Particles, dt: f64) {
    run_blocks::<Lanes>(run, s, dt)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn run_avx2_unchecked(run: Run, s: Particles, dt: f64) {
    run_blocks::<avx::F4>(run, s, dt)
}

/// The AVX2 instance; [`chosen`] returns it only where the CPU has AVX2.
#[cfg(target_arch = "x86_64")]
fn run_avx2(run: Run, s: Particles, dt: f64) {
    // SAFETY: `chosen` hands this out only after `is_x86_feature_detected!("avx2")`.
    unsafe { run_avx2_unchecked(run, s, dt) }
}

/// The instance for `isa` (AVX2 falls back to the baseline where the CPU lacks it).
pub fn instance(isa: Isa) -> RunFn {
    #[cfg(target_arch = "x86_64")]
    if isa == Isa::Avx2 && Isa::avx2_present() {
        return run_avx2;
    }
    let _ = isa;
    run_baseline
}

/// The best instance for this CPU (AVX2 where present), unless `DEMBOND_BOND_ISA=baseline`
/// asks for the baseline (benchmarks compare the two).
pub fn chosen() -> RunFn {
    instance(Isa::chosen("DEMBOND_BOND_ISA"))
}

/// Blocks per task handed to a thread.
const BLOCKS_PER_TASK: usize = 256;

/// The pass over every block, on the threads of the current pool; each lane's result
/// into `out`, each block's failure mask into `failed`.
#[allow(clippy::too_many_arguments)]
pub fn pass(
    f: RunFn,
    pairs: &[[u32; 2]],
    props: PropView,
    loads: &mut [LoadBlock],
    out: &mut [PairForce],
    failed: &mut [u8],
    s: Particles,
    dt: f64,
) {
    let bonds = BLOCKS_PER_TASK * LANES;
    pairs
        .par_chunks(bonds)
        .zip(out.par_chunks_mut(bonds))
        .zip(loads.par_chunks_mut(BLOCKS_PER_TASK))
        .zip(failed.par_chunks_mut(BLOCKS_PER_TASK))
        .enumerate()
        .for_each(|(t, (((pairs, out), loads), failed))| {
            let first = t * BLOCKS_PER_TASK;
            f(
                Run {
                    pairs,
                    props: props.slice(first..first + loads.len()),
                    loads,
                    out,
                    failed,
                },
                s,
                dt,
            )
        });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::bond::blocks::{PropStore, load_blocks};
    use crate::engine::bond::parallel::tests::Rng;
    use crate::engine::bond::parallel::{self, BondEnds};
    use crate::engine::bond::{BondLoad, ParallelBond};

    /// Every lane of both instances gives the scalar law's bits (loads, results,
    /// failure flags) over random bonds walked past both thresholds, with and without
    /// the remedies, a zero stored shear (the rotation's first branch) and large turns
    /// (its exact root); 4,003 bonds, so the last block has spare lanes. Bonds of
    /// random radii (constants per bond) and of one radius (constants shared, rest
    /// lengths per bond).
    #[test]
    fn lanes_give_the_scalar_law_bit_for_bit() {
        let cases = [(1.0, 0.0), (0.0, 50.0), (0.3, 20.0)];
        for ((beta, phi), one_radius) in cases.into_iter().flat_map(|c| [(c, false), (c, true)]) {
            let bond = ParallelBond {
                moment_factor: beta,
                friction_angle_deg: phi,
                ..ParallelBond::default()
            };
            let mut rng = Rng(11);
            let nb = 4_003;
            let mut position = Vec::new();
            let mut velocity = Vec::new();
            let mut spin = Vec::new();
            let mut radius = Vec::new();
            let mut pairs = Vec::new();
            let mut props = Vec::new();
            let mut loads = Vec::new();
            for b in 0..nb {
                let r = if one_radius {
                    [0.75e-3; 2]
                } else {
                    [
                        0.75e-3 * (1.0 + 0.3 * rng.next()),
                        0.75e-3 * (1.0 + 0.3 * rng.next()),
                    ]
                };
                let d0 = r[0] + r[1] + 1e-5 * rng.next();
                let dir = rng.vec(1.0).normalize();
                let xa = rng.vec(1e-2);
                position.push(xa);
                position.push(xa + dir * (d0 * (1.0 + 2e-3 * rng.next())));
                let big = if b % 7 == 0 { 1e6 } else { 1e3 };
                for _ in 0..2 {
                    velocity.push(rng.vec(1.0));
                    spin.push(rng.vec(big));
                }
                radius.extend(r);
                pairs.push([2 * b as u32, 2 * b as u32 + 1]);
                props.push(bond.props(r[0], r[1], d0));
                loads.push(if b % 5 == 0 {
                    BondLoad::default()
                } else {
                    BondLoad {
                        normal_force: 0.0,
                        shear_force: rng.vec(300.0),
                        twist_moment: 0.2 * rng.next(),
                        bend_moment: rng.vec(0.2),
                    }
                });
            }
            let dt = 1e-6;
            let s = Particles {
                position: &position,
                velocity: &velocity,
                angular_velocity: &spin,
                radius: &radius,
            };
            for isa in [Isa::Baseline, Isa::Avx2] {
                let store = PropStore::of(&props);
                assert_eq!(matches!(store, PropStore::Shared { .. }), one_radius);
                let mut lb = load_blocks(&loads);
                let mut out = vec![PairForce::default(); nb];
                let mut failed = vec![0u8; store.len()];
                let mut scalar = loads.clone();
                let mut fails = 0;
                for _ in 0..3 {
                    pass(
                        instance(isa),
                        &pairs,
                        store.view(),
                        &mut lb,
                        &mut out,
                        &mut failed,
                        s,
                        dt,
                    );
                    for b in 0..nb {
                        let (i, j) = (2 * b, 2 * b + 1);
                        let ends = BondEnds {
                            x: [position[i], position[j]],
                            v: [velocity[i], velocity[j]],
                            w: [spin[i], spin[j]],
                            r: [radius[i], radius[j]],
                        };
                        let u = parallel::update(&props[b], &mut scalar[b], &ends, dt);
                        let lane_fails = failed[b / LANES] >> (b % LANES) & 1 == 1;
                        assert_eq!(lane_fails, u.failing, "bond {b} ({isa:?})");
                        fails += u.failing as usize;
                        let got = lb[b / LANES].get(b % LANES);
                        let bits = |l: &BondLoad| {
                            let mut v = vec![l.normal_force.to_bits(), l.twist_moment.to_bits()];
                            v.extend(l.shear_force.iter().map(|c| c.to_bits()));
                            v.extend(l.bend_moment.iter().map(|c| c.to_bits()));
                            v
                        };
                        assert_eq!(bits(&got), bits(&scalar[b]), "load of bond {b} ({isa:?})");
                        let want = if u.failing {
                            PairForce::default()
                        } else {
                            u.out
                        };
                        for (x, y) in [
                            (out[b].force_j, want.force_j),
                            (out[b].torque_i, want.torque_i),
                            (out[b].torque_j, want.torque_j),
                        ] {
                            for c in 0..3 {
                                assert_eq!(x[c].to_bits(), y[c].to_bits(), "bond {b} ({isa:?})");
                            }
                        }
                    }
                }
                // The sample fails some bonds and keeps most.
                assert!(fails > 100 && fails < 3 * nb - 100, "{fails} failures");
            }
        }
    }
}
