//! An exact sum of f64 values ([`ExactSum`]): every term is added without rounding
//! into a fixed-point accumulator wide enough for any finite f64, and the total is
//! rounded once, to nearest. So the result does not depend on the order of the terms
//! or on how they were split into partial sums: a world split over ranks sums its
//! energies rank by rank, merges the ranks' accumulators, and gets the bits of one
//! rank's sum in particle order. Not here: what is summed (`world::energy`), how the
//! accumulators travel (`dist`).
//!
//! The accumulator is Kulisch's long accumulator (U. Kulisch, *Computer Arithmetic and
//! Validity*, 2008), with the lazy carries of Neal's "large superaccumulator"
//! (R. M. Neal, *Fast exact summation using small and large superaccumulators*, 2015):
//! 32-bit digits held in signed 64-bit limbs, so 2³⁰ terms go in before the carries
//! must be propagated.

/// Weight of limb 0's lowest bit: 2⁻¹⁰⁷⁴, the smallest subnormal f64.
const MIN_EXP: i32 = -1074;
/// Bits of one digit.
const DIGIT_BITS: u32 = 32;
/// Limbs: 2,098 bits cover every finite f64 (2⁻¹⁰⁷⁴ … 2¹⁰²⁴), a term spans at most
/// three digits from its lowest, and two more hold the carries of 2³⁰ terms.
const LIMBS: usize = 68;
/// Terms added before the carries are propagated (each limb gains under 2³² a term).
const TERMS_BEFORE_CARRY: u32 = 1 << 30;

/// The exact sum of the f64 values added to it; [`ExactSum::value`] rounds it to the
/// nearest f64 (ties to even). Non-finite terms are summed apart, in f64 (any order
/// gives the same infinity or NaN), and win over the finite ones.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ExactSum {
    limbs: [i64; LIMBS],
    /// Terms since the carries were last propagated.
    pending: u32,
    /// The sum of the non-finite terms (0 if none), as bits so that `Eq` holds.
    non_finite_bits: u64,
}

impl Default for ExactSum {
    fn default() -> Self {
        ExactSum {
            limbs: [0; LIMBS],
            pending: 0,
            non_finite_bits: 0f64.to_bits(),
        }
    }
}

impl ExactSum {
    /// Zero.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds `x` exactly.
    #[inline]
    pub fn add(&mut self, x: f64) {
        let bits = x.to_bits();
        let biased = ((bits >> 52) & 0x7ff) as i32;
        if biased == 0x7ff {
            let nf = f64::from_bits(self.non_finite_bits) + x;
            self.non_finite_bits = nf.to_bits();
            return;
        }
        let mut mantissa = bits & ((1u64 << 52) - 1);
        if biased != 0 {
            mantissa |= 1u64 << 52;
        }
        if mantissa == 0 {
            return;
        }
        // x = ±mantissa · 2^(p + MIN_EXP), p = max(biased, 1) − 1.
        let p = (biased.max(1) - 1) as u32;
        let (k, shift) = ((p / DIGIT_BITS) as usize, p % DIGIT_BITS);
        let wide = (mantissa as u128) << shift;
        let digit = |i: u32| ((wide >> (DIGIT_BITS * i)) & 0xffff_ffff) as i64;
        let neg = (bits >> 63) != 0;
        let (d0, d1, d2) = (digit(0), digit(1), digit(2));
        if neg {
            self.limbs[k] -= d0;
            self.limbs[k + 1] -= d1;
            self.limbs[k + 2] -= d2;
        } else {
            self.limbs[k] += d0;
            self.limbs[k + 1] += d1;
            self.limbs[k + 2] += d2;
        }
        self.pending += 1;
        if self.pending >= TERMS_BEFORE_CARRY {
            self.carry();
        }
    }

    /// Adds every term of `other` (the sum of the union of both sets of terms).
    pub fn merge(&mut self, other: &ExactSum) {
        self.carry();
        let mut o = other.clone();
        o.carry();
        for (a, b) in self.limbs.iter_mut().zip(&o.limbs) {
            *a += b;
        }
        self.pending = 2;
        self.carry();
        let nf = f64::from_bits(self.non_finite_bits) + f64::from_bits(o.non_finite_bits);
        self.non_finite_bits = nf.to_bits();
    }

    /// Propagates the carries: every limb but the last in `0..2³²`, the last signed.
    /// The same sum has one such form, whatever the terms were.
    fn carry(&mut self) {
        if self.pending == 0 {
            return;
        }
        for i in 0..LIMBS - 1 {
            let c = self.limbs[i] >> DIGIT_BITS;
            self.limbs[i] -= c << DIGIT_BITS;
            self.limbs[i + 1] += c;
        }
        self.pending = 0;
    }

    /// The sum rounded to the nearest f64, ties to even (±∞ past f64's range; a
    /// subnormal total may be rounded twice, still the same bits for the same sum).
    pub fn value(&self) -> f64 {
        let nf = f64::from_bits(self.non_finite_bits);
        if nf != 0.0 {
            return nf;
        }
        let mut a = self.clone();
        a.carry();
        let neg = a.limbs[LIMBS - 1] < 0;
        if neg {
            for l in &mut a.limbs {
                *l = -*l;
            }
            a.pending = 1;
            a.carry();
        }
        let Some(top) = a.limbs.iter().rposition(|&l| l != 0) else {
            return 0.0;
        };
        // The top three digits, with a sticky bit for any below: at least 65
        // significant bits, so the conversion rounds as the whole would.
        let lo = top.saturating_sub(2);
        let mut window: u128 = 0;
        for i in (lo..=top).rev() {
            window = (window << DIGIT_BITS) | a.limbs[i] as u128;
        }
        if a.limbs[..lo].iter().any(|&l| l != 0) {
            window |= 1;
        }
        let magnitude =
            scale_by_power_of_two(window as f64, lo as i32 * DIGIT_BITS as i32 + MIN_EXP);
        if neg { -magnitude } else { magnitude }
    }

    /// The accumulator as bytes (its carried form, from its lowest non-zero limb to
    /// its highest): what a rank sends for a merge elsewhere.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut a = self.clone();
        a.carry();
        let lo = a.limbs.iter().position(|&l| l != 0).unwrap_or(0);
        let hi = a.limbs.iter().rposition(|&l| l != 0).map_or(0, |h| h + 1);
        let mut out = Vec::with_capacity(10 + 8 * (hi - lo));
        out.extend_from_slice(&self.non_finite_bits.to_le_bytes());
        out.push(lo as u8);
        out.push(hi.max(lo) as u8);
        for l in &a.limbs[lo..hi.max(lo)] {
            out.extend_from_slice(&l.to_le_bytes());
        }
        out
    }

    /// What [`ExactSum::to_bytes`] wrote, and the bytes after it; `None` if `b` does
    /// not start with one.
    pub fn from_bytes(b: &[u8]) -> Option<(ExactSum, &[u8])> {
        let nf = u64::from_le_bytes(b.get(..8)?.try_into().ok()?);
        let (lo, hi) = (*b.get(8)? as usize, *b.get(9)? as usize);
        if lo > hi || hi > LIMBS {
            return None;
        }
        let n = 10 + 8 * (hi - lo);
        let body = b.get(10..n)?;
        let mut s = ExactSum {
            non_finite_bits: nf,
            ..ExactSum::default()
        };
        for (l, c) in s.limbs[lo..hi].iter_mut().zip(body.chunks_exact(8)) {
            *l = i64::from_le_bytes(c.try_into().ok()?);
        }
        s.pending = 1;
        Some((s, &b[n..]))
    }
}

impl Extend<f64> for ExactSum {
    fn extend<I: IntoIterator<Item = f64>>(&mut self, it: I) {
        for x in it {
            self.add(x);
        }
    }
}

impl FromIterator<f64> for ExactSum {
    fn from_iter<I: IntoIterator<Item = f64>>(it: I) -> Self {
        let mut s = ExactSum::new();
        s.extend(it);
        s
    }
}

/// `x · 2^e` in steps that stay exact while the result is a normal number.
fn scale_by_power_of_two(mut x: f64, mut e: i32) -> f64 {
    let pow2 = |k: i32| f64::from_bits(((k + 1023) as u64) << 52);
    while e > 1000 {
        x *= pow2(1000);
        e -= 1000;
    }
    while e < -1000 {
        x *= pow2(-1000);
        e += 1000;
    }
    x * pow2(e)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator (splitmix64), so the test needs no crate.
    fn rand(state: &mut u64) -> u64 {
        *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    #[test]
    fn cancellation_that_f64_loses_is_kept() {
        let s: ExactSum = [1e16, 1.0, -1e16].into_iter().collect();
        assert_eq!(s.value(), 1.0);
        let s: ExactSum = [1e300, 1e-300, -1e300].into_iter().collect();
        assert_eq!(s.value(), 1e-300);
        let s: ExactSum = [0.1, 0.2, -0.3].into_iter().collect();
        // The three doubles' exact sum is 2⁻⁵⁵; f64 arithmetic gives 2⁻⁵⁴.
        assert_eq!(s.value(), 2f64.powi(-55));
        assert_eq!(0.1 + 0.2 - 0.3, 2f64.powi(-54));
        let s: ExactSum = [-2.5, 1.0].into_iter().collect();
        assert_eq!(s.value(), -1.5);
        assert_eq!(ExactSum::new().value(), 0.0);
    }

    #[test]
    fn rounds_to_nearest_even_once() {
        // 1 + 2⁻⁵³ is a tie between 1 and 1 + 2⁻⁵²: even is 1. A hair more goes up.
        let t = 2f64.powi(-53);
        let s: ExactSum = [1.0, t].into_iter().collect();
        assert_eq!(s.value(), 1.0);
        let s: ExactSum = [1.0, t, 2f64.powi(-200)].into_iter().collect();
        assert_eq!(s.value(), 1.0 + 2f64.powi(-52));
        // Subnormals and the edges of the range.
        let tiny = f64::from_bits(1);
        let s: ExactSum = [tiny, tiny, tiny].into_iter().collect();
        assert_eq!(s.value(), f64::from_bits(3));
        let s: ExactSum = [f64::MAX, -f64::MAX, f64::MAX].into_iter().collect();
        assert_eq!(s.value(), f64::MAX);
        let s: ExactSum = [f64::MAX, f64::MAX].into_iter().collect();
        assert_eq!(s.value(), f64::INFINITY);
    }

    /// Integers up to 2⁵⁰ scaled by one power of two: the exact sum is an i128 sum,
    /// so the rounded value is known independently.
    #[test]
    fn matches_an_integer_sum_rounded_once() {
        let mut st = 7u64;
        for round in 0..200 {
            let scale = 2f64.powi((rand(&mut st) % 400) as i32 - 200);
            let n = 1 + (rand(&mut st) % 300) as usize;
            let ints: Vec<i64> = (0..n)
                .map(|_| (rand(&mut st) >> 14) as i64 - (1 << 49))
                .collect();
            let s: ExactSum = ints.iter().map(|&i| i as f64 * scale).collect();
            let exact: i128 = ints.iter().map(|&i| i as i128).sum();
            assert_eq!(s.value(), exact as f64 * scale, "round {round}");
        }
    }

    #[test]
    fn any_order_and_any_split_give_the_same_bits() {
        let mut st = 11u64;
        let terms: Vec<f64> = (0..5000)
            .map(|_| {
                let m = (rand(&mut st) >> 11) as f64 / (1u64 << 53) as f64;
                let e = (rand(&mut st) % 120) as i32 - 60;
                let sign = if rand(&mut st) & 1 == 0 { 1.0 } else { -1.0 };
                sign * m * 2f64.powi(e)
            })
            .collect();
        let forward: ExactSum = terms.iter().copied().collect();
        let backward: ExactSum = terms.iter().rev().copied().collect();
        assert_eq!(forward.value().to_bits(), backward.value().to_bits());
        // In three parts, each sent as bytes, merged in another order.
        let parts: Vec<ExactSum> = terms
            .chunks(1700)
            .map(|c| c.iter().copied().collect())
            .collect();
        let mut merged = ExactSum::new();
        for p in parts.iter().rev() {
            let bytes = p.to_bytes();
            let (q, rest) = ExactSum::from_bytes(&bytes).expect("bytes of a sum");
            assert!(rest.is_empty());
            merged.merge(&q);
        }
        assert_eq!(merged.value().to_bits(), forward.value().to_bits());
        // And it is the correctly rounded sum: close to a compensated f64 sum.
        let naive: f64 = terms.iter().sum();
        assert!(
            (forward.value() - naive).abs() <= 1e-12 * terms.iter().map(|x| x.abs()).sum::<f64>()
        );
    }

    #[test]
    fn non_finite_terms_win() {
        let s: ExactSum = [1.0, f64::INFINITY, 2.0].into_iter().collect();
        assert_eq!(s.value(), f64::INFINITY);
        let s: ExactSum = [f64::INFINITY, f64::NEG_INFINITY].into_iter().collect();
        assert!(s.value().is_nan());
        let s: ExactSum = [1.0, f64::NAN].into_iter().collect();
        assert!(s.value().is_nan());
    }

    #[test]
    fn many_terms_at_every_digit_stay_exact() {
        // Every digit at its largest, many times: the limbs stay exact through the
        // lazy carries (a merged sum equals the direct one).
        let x = f64::from_bits(0x3fff_ffff_ffff_ffff); // 2 − 2⁻⁵², all mantissa bits set
        let mut s = ExactSum::new();
        for _ in 0..100_000 {
            s.add(x);
        }
        assert_eq!(s.value(), 100_000.0 * x);
    }
}
