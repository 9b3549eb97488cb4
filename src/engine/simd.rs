//! Four f64 lanes at once: the operations the vector passes are written in
//! ([`Lane`]), on plain arrays (the portable form, which the compiler vectorises as the
//! target allows) and on AVX registers ([`avx::F4`]), vectors of lanes ([`V`]), and the
//! one piece of contact geometry both the bond and the contact pass need lane by lane
//! ([`rotate_into_plane`]).
//!
//! Every operation is IEEE's correctly rounded one per lane, and nothing here fuses a
//! multiply with an add, so a pass written on [`Lane`] in the scalar law's order gives
//! the scalar law's bits in every lane, on either instance.
//!
//! Not here: the passes ([`crate::engine::bond::lanes`], [`crate::engine::contact::lanes`])
//! and the choice of instance each makes at run time ([`Isa`]).

/// f64 lanes per vector: four, one AVX2 register.
pub const LANES: usize = 4;

/// One f64 per lane.
pub type Lanes = [f64; LANES];

use crate::engine::state::Vec3;

/// Asks the CPU to bring the cache line holding `p` closer: a hint that changes
/// nothing but when the memory arrives.
#[inline(always)]
fn prefetch_line(p: *const i8) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: a prefetch never faults and reads nothing the program sees; SSE is
        // part of the x86-64 baseline.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Asks the CPU to bring `x`'s cache line(s) closer. The passes ask for what they
/// will read out of order a few items ahead, so the loads overlap the arithmetic
/// instead of waiting in turn. The second line covers a value that straddles one (a
/// 72-byte pair result).
#[inline(always)]
pub fn prefetch<T>(x: &T) {
    let p = x as *const T as *const i8;
    prefetch_line(p);
    prefetch_line(p.wrapping_add(std::mem::size_of::<T>() - 1));
}

/// [`prefetch`] of the line `x` starts in only: half the hints for a value that
/// straddles two lines in a third of the cases (a 24-byte vector).
#[inline(always)]
pub fn prefetch_first_line<T>(x: &T) {
    prefetch_line(x as *const T as *const i8);
}

/// Which instruction set a vector pass uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The x86-64 baseline, or the target's own (SSE2 on x86-64).
    Baseline,
    /// AVX2, where the CPU has it.
    Avx2,
}

impl Isa {
    /// The best this CPU has (AVX2 where present), unless the environment variable
    /// `var` says `baseline` (benchmarks compare the two).
    pub fn chosen(var: &str) -> Isa {
        match std::env::var(var).as_deref() {
            Ok("baseline") => Isa::Baseline,
            _ if Isa::avx2_present() => Isa::Avx2,
            _ => Isa::Baseline,
        }
    }

    /// Whether this CPU has AVX2.
    pub fn avx2_present() -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            std::arch::is_x86_feature_detected!("avx2")
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            false
        }
    }
}

/// The operations a vector pass needs on [`LANES`] f64 lanes: one implementation on
/// plain arrays (the portable one, which the compiler vectorises as the target
/// allows) and one on AVX registers. Each is IEEE's correctly rounded operation per
/// lane, so both give the scalar law's bits.
pub trait Lane: Copy {
    /// Per-lane booleans.
    type Mask: Copy;
    fn splat(a: f64) -> Self;
    fn load(a: &Lanes) -> Self;
    fn store(self, a: &mut Lanes);
    fn add(self, o: Self) -> Self;
    fn sub(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn div(self, o: Self) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn neg(self) -> Self;
    fn lt(self, o: Self) -> Self::Mask;
    fn gt(self, o: Self) -> Self::Mask;
    fn le(self, o: Self) -> Self::Mask;
    fn ge(self, o: Self) -> Self::Mask;
    fn eq(self, o: Self) -> Self::Mask;
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `if m { a } else { b }`, lane by lane.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// Bit `l` set where lane `l` is true.
    fn bits(m: Self::Mask) -> u8;
    /// `|a|` with the sign of `s`, as `f64::copysign`.
    fn copysign(a: Self, s: Self) -> Self;
    /// The lanes as an array.
    #[inline(always)]
    fn to_array(self) -> Lanes {
        let mut a = [0.0; LANES];
        self.store(&mut a);
        a
    }
    /// |x| < ∞ (false for NaN), as `f64::is_finite`.
    #[inline(always)]
    fn is_finite(self) -> Self::Mask {
        self.abs().lt(Self::splat(f64::INFINITY))
    }
    /// Writes lane `l` of `c[0]`, …, `c[8]` to `out[l][0..9]`: nine vectors of lanes
    /// transposed into one row of nine per lane (a pair's force and torques).
    #[inline(always)]
    fn transpose9(c: &[Self; 9], out: &mut [[f64; 9]; LANES]) {
        for (k, c) in c.iter().enumerate() {
            let a = c.to_array();
            for l in 0..LANES {
                out[l][k] = a[l];
            }
        }
    }
    /// Lane `l` holds `of[idx[l]]`, by components: the state of [`LANES`] particles
    /// gathered for a pass (the values as they are, so any instance has the same bits).
    #[inline(always)]
    fn gather3(of: &[Vec3], idx: &[usize; LANES]) -> V<Self> {
        let mut c = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let a = &of[idx[l]];
            c[0][l] = a.x;
            c[1][l] = a.y;
            c[2][l] = a.z;
        }
        V::load(&c)
    }
}

macro_rules! lanewise {
    ($x:expr, |$a:ident| $e:expr) => {{
        let x = $x;
        let mut r = [Default::default(); LANES];
        for l in 0..LANES {
            let $a = x[l];
            r[l] = $e;
        }
        r
    }};
    ($x:expr, $y:expr, |$a:ident, $b:ident| $e:expr) => {{
        let (x, y) = ($x, $y);
        let mut r = [Default::default(); LANES];
        for l in 0..LANES {
            let ($a, $b) = (x[l], y[l]);
            r[l] = $e;
        }
        r
    }};
}

impl Lane for Lanes {
    type Mask = [bool; LANES];
    #[inline(always)]
    fn splat(a: f64) -> Self {
        [a; LANES]
    }
    #[inline(always)]
    fn load(a: &Lanes) -> Self {
        *a
    }
    #[inline(always)]
    fn store(self, a: &mut Lanes) {
        *a = self;
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        lanewise!(self, o, |a, b| a + b)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        lanewise!(self, o, |a, b| a - b)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        lanewise!(self, o, |a, b| a * b)
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        lanewise!(self, o, |a, b| a / b)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        lanewise!(self, |a| a.sqrt())
    }
    #[inline(always)]
    fn abs(self) -> Self {
        lanewise!(self, |a| a.abs())
    }
    #[inline(always)]
    fn neg(self) -> Self {
        lanewise!(self, |a| -a)
    }
    #[inline(always)]
    fn lt(self, o: Self) -> Self::Mask {
        lanewise!(self, o, |a, b| a < b)
    }
    #[inline(always)]
    fn gt(self, o: Self) -> Self::Mask {
        lanewise!(self, o, |a, b| a > b)
    }
    #[inline(always)]
    fn le(self, o: Self) -> Self::Mask {
        lanewise!(self, o, |a, b| a <= b)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> Self::Mask {
        lanewise!(self, o, |a, b| a >= b)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> Self::Mask {
        lanewise!(self, o, |a, b| a == b)
    }
    #[inline(always)]
    fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        lanewise!(a, b, |a, b| a && b)
    }
    #[inline(always)]
    fn or(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        lanewise!(a, b, |a, b| a || b)
    }
    #[inline(always)]
    fn select(m: Self::Mask, a: Self, b: Self) -> Self {
        let mut r = [0.0; LANES];
        for l in 0..LANES {
            r[l] = if m[l] { a[l] } else { b[l] };
        }
        r
    }
    #[inline(always)]
    fn copysign(a: Self, s: Self) -> Self {
        lanewise!(a, s, |a, s| a.copysign(s))
    }
    #[inline(always)]
    fn bits(m: Self::Mask) -> u8 {
        let mut b = 0;
        for (l, &m) in m.iter().enumerate() {
            b |= (m as u8) << l;
        }
        b
    }
}

/// Four lanes in one AVX register. The methods are only ever inlined into the AVX2
/// instances of the passes (functions compiled with `#[target_feature(enable =
/// "avx2")]`), which are reached only after a CPU check ([`Isa::chosen`]); so the type
/// is not exported from the crate.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx {
    use super::{LANES, Lane, Lanes, V};
    use crate::engine::state::Vec3;
    use std::arch::x86_64::*;

    #[derive(Clone, Copy)]
    pub(crate) struct F4(__m256d);

    macro_rules! op2 {
        ($name:ident, $f:ident) => {
            #[inline(always)]
            fn $name(self, o: Self) -> Self {
                // SAFETY: reached only through the AVX2 instance (module docs).
                F4(unsafe { $f(self.0, o.0) })
            }
        };
    }
    macro_rules! cmp {
        ($name:ident, $imm:ident) => {
            #[inline(always)]
            fn $name(self, o: Self) -> Self::Mask {
                // SAFETY: as above.
                F4(unsafe { _mm256_cmp_pd::<$imm>(self.0, o.0) })
            }
        };
    }

    impl Lane for F4 {
        type Mask = F4;
        #[inline(always)]
        fn splat(a: f64) -> Self {
            // SAFETY: as above.
            F4(unsafe { _mm256_set1_pd(a) })
        }
        #[inline(always)]
        fn load(a: &Lanes) -> Self {
            // SAFETY: as above; `a` is LANES = 4 readable f64.
            F4(unsafe { _mm256_loadu_pd(a.as_ptr()) })
        }
        #[inline(always)]
        fn store(self, a: &mut Lanes) {
            // SAFETY: as above; `a` is 4 writable f64.
            unsafe { _mm256_storeu_pd(a.as_mut_ptr(), self.0) }
        }
        op2!(add, _mm256_add_pd);
        op2!(sub, _mm256_sub_pd);
        op2!(mul, _mm256_mul_pd);
        op2!(div, _mm256_div_pd);
        #[inline(always)]
        fn sqrt(self) -> Self {
            // SAFETY: as above.
            F4(unsafe { _mm256_sqrt_pd(self.0) })
        }
        #[inline(always)]
        fn abs(self) -> Self {
            // SAFETY: as above. Clears the sign bit, as `f64::abs`.
            F4(unsafe { _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        #[inline(always)]
        fn neg(self) -> Self {
            // SAFETY: as above. Flips the sign bit, as `-x`.
            F4(unsafe { _mm256_xor_pd(_mm256_set1_pd(-0.0), self.0) })
        }
        cmp!(lt, _CMP_LT_OQ);
        cmp!(gt, _CMP_GT_OQ);
        cmp!(le, _CMP_LE_OQ);
        cmp!(ge, _CMP_GE_OQ);
        cmp!(eq, _CMP_EQ_OQ);
        #[inline(always)]
        fn and(a: Self, b: Self) -> Self {
            // SAFETY: as above.
            F4(unsafe { _mm256_and_pd(a.0, b.0) })
        }
        #[inline(always)]
        fn or(a: Self, b: Self) -> Self {
            // SAFETY: as above.
            F4(unsafe { _mm256_or_pd(a.0, b.0) })
        }
        #[inline(always)]
        fn select(m: Self, a: Self, b: Self) -> Self {
            // SAFETY: as above. Takes `a` where the mask's lane is set.
            F4(unsafe { _mm256_blendv_pd(b.0, a.0, m.0) })
        }
        #[inline(always)]
        fn copysign(a: Self, s: Self) -> Self {
            // SAFETY: as above. |a| with the sign bit of s.
            F4(unsafe {
                let sign = _mm256_set1_pd(-0.0);
                _mm256_or_pd(_mm256_andnot_pd(sign, a.0), _mm256_and_pd(sign, s.0))
            })
        }
        #[inline(always)]
        fn bits(m: Self) -> u8 {
            // SAFETY: as above.
            (unsafe { _mm256_movemask_pd(m.0) }) as u8 & ((1 << LANES) - 1)
        }
        /// Two 4 × 4 transposes (rows 0–3 and 4–7) stored as a lane's first eight
        /// values, and row 8 lane by lane: 8 vector and 4 scalar stores where the
        /// generic form takes 36 scalar ones.
        #[inline(always)]
        fn transpose9(c: &[Self; 9], out: &mut [[f64; 9]; LANES]) {
            // SAFETY: as above; each store writes four f64 of one `out[l]` row.
            unsafe {
                // A macro, not a closure: a closure would not inherit the caller's
                // AVX2 and would call each intrinsic out of line.
                macro_rules! transpose4 {
                    ($r0:expr, $r1:expr, $r2:expr, $r3:expr) => {{
                        let t0 = _mm256_unpacklo_pd($r0, $r1); // r0₀ r1₀ r0₂ r1₂
                        let t1 = _mm256_unpackhi_pd($r0, $r1); // r0₁ r1₁ r0₃ r1₃
                        let t2 = _mm256_unpacklo_pd($r2, $r3);
                        let t3 = _mm256_unpackhi_pd($r2, $r3);
                        [
                            _mm256_permute2f128_pd::<0x20>(t0, t2),
                            _mm256_permute2f128_pd::<0x20>(t1, t3),
                            _mm256_permute2f128_pd::<0x31>(t0, t2),
                            _mm256_permute2f128_pd::<0x31>(t1, t3),
                        ]
                    }};
                }
                let lo = transpose4!(c[0].0, c[1].0, c[2].0, c[3].0);
                let hi = transpose4!(c[4].0, c[5].0, c[6].0, c[7].0);
                let last = c[8].to_array();
                for l in 0..LANES {
                    _mm256_storeu_pd(out[l].as_mut_ptr(), lo[l]);
                    _mm256_storeu_pd(out[l].as_mut_ptr().add(4), hi[l]);
                    out[l][8] = last[l];
                }
            }
        }
        /// Four masked loads of (x, y, z, ·) and a 4 × 4 transpose: 11 instructions
        /// where the scalar gather takes 12 loads and 8 inserts.
        #[inline(always)]
        fn gather3(of: &[Vec3], idx: &[usize; LANES]) -> V<Self> {
            let p = idx.map(|i| of[i].as_ptr());
            // SAFETY: as above; each `p[l]` points at a `Vec3`, three contiguous f64
            // (nalgebra's array storage), and the mask reads only those three: a masked
            // lane is never accessed and cannot fault.
            unsafe {
                let m = _mm256_setr_epi64x(-1, -1, -1, 0);
                let a = _mm256_maskload_pd(p[0], m);
                let b = _mm256_maskload_pd(p[1], m);
                let c = _mm256_maskload_pd(p[2], m);
                let d = _mm256_maskload_pd(p[3], m);
                let ab_xz = _mm256_unpacklo_pd(a, b); // ax bx az bz
                let ab_y = _mm256_unpackhi_pd(a, b); // ay by · ·
                let cd_xz = _mm256_unpacklo_pd(c, d);
                let cd_y = _mm256_unpackhi_pd(c, d);
                V {
                    x: F4(_mm256_permute2f128_pd::<0x20>(ab_xz, cd_xz)),
                    y: F4(_mm256_permute2f128_pd::<0x20>(ab_y, cd_y)),
                    z: F4(_mm256_permute2f128_pd::<0x31>(ab_xz, cd_xz)),
                }
            }
        }
    }
}

/// A vector per lane, by components.
#[derive(Clone, Copy)]
pub struct V<F> {
    /// x of each lane.
    pub x: F,
    /// y of each lane.
    pub y: F,
    /// z of each lane.
    pub z: F,
}

// Methods, not operator traits: a pass spells out each operation in the scalar
// kernel's order, which is what keeps its bits.
#[allow(clippy::should_implement_trait)]
impl<F: Lane> V<F> {
    /// All lanes zero.
    #[inline(always)]
    pub fn zeros() -> Self {
        V {
            x: F::splat(0.0),
            y: F::splat(0.0),
            z: F::splat(0.0),
        }
    }
    /// Lane l holds `of(l)`.
    #[inline(always)]
    pub fn gather(of: impl Fn(usize) -> Vec3) -> Self {
        let v: [Vec3; LANES] = std::array::from_fn(of);
        V::load(&[v.map(|a| a.x), v.map(|a| a.y), v.map(|a| a.z)])
    }
    /// Lane l's vector.
    #[inline(always)]
    pub fn lanes(self) -> [Vec3; LANES] {
        let mut c = [[0.0; LANES]; 3];
        self.store(&mut c);
        std::array::from_fn(|l| Vec3::new(c[0][l], c[1][l], c[2][l]))
    }
    /// The sum, component by component.
    #[inline(always)]
    pub fn add(self, o: Self) -> Self {
        V {
            x: self.x.add(o.x),
            y: self.y.add(o.y),
            z: self.z.add(o.z),
        }
    }
    #[inline(always)]
    pub fn sub(self, o: Self) -> Self {
        V {
            x: self.x.sub(o.x),
            y: self.y.sub(o.y),
            z: self.z.sub(o.z),
        }
    }
    /// Each lane's vector divided by that lane's scalar (component by component, as
    /// nalgebra's `v / s`).
    #[inline(always)]
    pub fn div(self, s: F) -> Self {
        V {
            x: self.x.div(s),
            y: self.y.div(s),
            z: self.z.div(s),
        }
    }
    /// Each lane's vector times that lane's scalar.
    #[inline(always)]
    pub fn scale(self, s: F) -> Self {
        V {
            x: self.x.mul(s),
            y: self.y.mul(s),
            z: self.z.mul(s),
        }
    }
    #[inline(always)]
    pub fn neg(self) -> Self {
        V {
            x: self.x.neg(),
            y: self.y.neg(),
            z: self.z.neg(),
        }
    }
    /// nalgebra's order: (x x' + y y') + z z'.
    #[inline(always)]
    pub fn dot(self, o: Self) -> F {
        self.x.mul(o.x).add(self.y.mul(o.y)).add(self.z.mul(o.z))
    }
    #[inline(always)]
    pub fn norm_squared(self) -> F {
        self.dot(self)
    }
    /// nalgebra's cross product, component by component.
    #[inline(always)]
    pub fn cross(self, b: Self) -> Self {
        V {
            x: self.y.mul(b.z).sub(self.z.mul(b.y)),
            y: self.z.mul(b.x).sub(self.x.mul(b.z)),
            z: self.x.mul(b.y).sub(self.y.mul(b.x)),
        }
    }
    #[inline(always)]
    pub fn select(m: F::Mask, a: Self, b: Self) -> Self {
        V {
            x: F::select(m, a.x, b.x),
            y: F::select(m, a.y, b.y),
            z: F::select(m, a.z, b.z),
        }
    }
    #[inline(always)]
    pub fn load(c: &[Lanes; 3]) -> Self {
        V {
            x: F::load(&c[0]),
            y: F::load(&c[1]),
            z: F::load(&c[2]),
        }
    }
    #[inline(always)]
    pub fn store(self, c: &mut [Lanes; 3]) {
        self.x.store(&mut c[0]);
        self.y.store(&mut c[1]);
        self.z.store(&mut c[2]);
    }
}

/// [`crate::engine::contact::rotate_into_plane`] lane by lane: both of its branches
/// computed, the taken one selected (the square root only where a lane takes it).
#[inline(always)]
pub fn rotate_into_plane<F: Lane>(v: V<F>, n: V<F>, spin: F) -> V<F> {
    let len2 = v.norm_squared();
    let p = v.sub(n.scale(v.dot(n)));
    let p = p.add(n.cross(p).scale(spin));
    let plen2 = p.norm_squared();
    let q = len2.div(plen2);
    let newton = F::splat(0.5).mul(F::splat(1.0).add(q));
    let near = q.sub(F::splat(1.0)).abs().lt(F::splat(1e-4));
    // The square root only where a lane needs it: a step turns a stored vector by a
    // tiny angle, so every lane of a block is near in practice, and the root is the
    // slowest instruction of the block (the selected lanes are the same either way).
    let scale = if F::bits(near) == (1 << LANES) - 1 {
        newton
    } else {
        F::select(near, newton, q.sqrt())
    };
    let scaled = V::select(plen2.gt(F::splat(0.0)), p.scale(scale), p);
    V::select(len2.eq(F::splat(0.0)), v, scaled)
}
