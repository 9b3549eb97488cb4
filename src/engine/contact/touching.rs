//! The history and the result of the candidate pairs that touch, and of no others.
//!
//! A candidate pair that does not touch has no history (a contact's springs start
//! from zero when it begins, model.md §2a) and a zero result, so neither is stored:
//! per candidate there is one byte, its place among its block's touching pairs or
//! [`NONE`]; per touching pair its [`ContactHistory`] (64 B) and [`PairForce`] (72 B),
//! in the arrays of its block of [`BLOCK`] candidates. On the 160,000-sphere drop with
//! the 0.4 mm skin (471,000 candidates, a few thousand touching) one history and one
//! result per candidate were 64 MB, more than a third of the run's peak
//! (docs/performance.md, twentieth part).
//!
//! Within a block the touching pairs sit in no particular order: a contact that ends
//! frees its place, one that begins takes a freed place or a new one at the end. Where
//! a pair's history sits changes no arithmetic (each pair is computed from its own
//! history, the gather sums in its lists' order), so the layout never changes a bit. A
//! pair-list update lays the blocks out afresh, in pair order
//! ([`TouchingContacts::carried`]).
//!
//! Not here: the passes that fill it ([`super::sphere_pass`], [`super::lanes`],
//! [`super::plate_pass`]), the gather that reads it ([`crate::engine::integrate`]),
//! the saved form (one history and one result per candidate, as before:
//! [`super::ContactStore`]'s serde).

use super::{ContactHistory, PairForce};
use rayon::prelude::*;

/// Candidate pairs per block. A pass's chunk of pairs is a whole number of blocks,
/// and so is every range of pairs a step runs separately (a split world's
/// `HALF_GROUP_PAIRS`, [`crate::dist`]).
pub const BLOCK: usize = 128;

/// The place of a pair that does not touch.
pub const NONE: u8 = u8::MAX;

const _: () = assert!(BLOCK <= NONE as usize);

/// Which candidate pairs touch, and the history and result of each that does.
#[derive(Clone, Debug, Default)]
pub struct TouchingContacts {
    /// Per candidate pair: its place in its block's arrays, or [`NONE`].
    place: Vec<u8>,
    /// Per block: the histories of its touching pairs (and of freed places).
    history: Vec<Vec<ContactHistory>>,
    /// Per block: the results of its touching pairs (and of freed places).
    out: Vec<Vec<PairForce>>,
    /// Per block: its freed places.
    free: Vec<Vec<u8>>,
}

impl TouchingContacts {
    /// `len` candidate pairs, none touching.
    pub fn with_len(len: usize) -> Self {
        let blocks = len.div_ceil(BLOCK);
        TouchingContacts {
            place: vec![NONE; len],
            history: vec![Vec::new(); blocks],
            out: vec![Vec::new(); blocks],
            free: vec![Vec::new(); blocks],
        }
    }

    /// From one history and one result per candidate, in pair order (the saved form,
    /// a split run's records): the pairs whose history has lasted a step touch. A pair
    /// that does not touch has the default history and a zero result, and keeps
    /// nothing.
    pub fn from_each(each: impl ExactSizeIterator<Item = (ContactHistory, PairForce)>) -> Self {
        let mut t = Self::with_len(each.len());
        for (k, (h, o)) in each.enumerate() {
            if h.steps > 0 {
                t.push(k, h, o);
            }
        }
        t
    }

    /// Candidate pairs.
    pub fn len(&self) -> usize {
        self.place.len()
    }

    /// Whether there are no candidate pairs.
    pub fn is_empty(&self) -> bool {
        self.place.is_empty()
    }

    /// Whether pair `k` touched at the last pass.
    #[inline(always)]
    pub fn touches(&self, k: usize) -> bool {
        self.place[k] != NONE
    }

    /// Pair `k`'s history (the default where it does not touch).
    pub fn history(&self, k: usize) -> ContactHistory {
        match self.place[k] {
            NONE => ContactHistory::default(),
            s => self.history[k / BLOCK][s as usize],
        }
    }

    /// Pair `k`'s result, where it touches (a pair that does not has a zero result).
    #[inline(always)]
    pub fn result(&self, k: usize) -> Option<&PairForce> {
        match self.place[k] {
            NONE => None,
            s => Some(&self.out[k / BLOCK][s as usize]),
        }
    }

    /// Pair `k`'s result, zero where it does not touch.
    pub fn result_or_zero(&self, k: usize) -> PairForce {
        self.result(k).copied().unwrap_or_default()
    }

    /// Pairs that touch.
    pub fn count(&self) -> usize {
        self.history
            .iter()
            .zip(&self.free)
            .map(|(h, f)| h.len() - f.len())
            .sum()
    }

    /// The touching pairs in pair order: (pair, history, result).
    pub fn iter(&self) -> impl Iterator<Item = (usize, &ContactHistory, &PairForce)> + '_ {
        self.place
            .iter()
            .enumerate()
            .filter(|(_, s)| **s != NONE)
            .map(|(k, &s)| {
                let (b, s) = (k / BLOCK, s as usize);
                (k, &self.history[b][s], &self.out[b][s])
            })
    }

    /// Appends touching pair `k` at the end of its block (only while laying out).
    fn push(&mut self, k: usize, h: ContactHistory, o: PairForce) {
        let b = k / BLOCK;
        self.place[k] = self.history[b].len() as u8;
        self.history[b].push(h);
        self.out[b].push(o);
    }

    /// For the new candidate list `new` (sorted, unique) from the old list `old` and
    /// its contacts: a pair in both keeps its history, a new pair starts untouched;
    /// every result is zero until the next pass (what the passes read of a result is
    /// only what they wrote in the same step). Laid out in pair order.
    pub fn carried(old: &[[u32; 2]], contacts: &Self, new: &[[u32; 2]]) -> Self {
        let mut t = Self::with_len(new.len());
        let mut k = 0;
        for (n, p) in new.iter().enumerate() {
            while k < old.len() && old[k] < *p {
                k += 1;
            }
            if k < old.len() && old[k] == *p && contacts.touches(k) {
                t.push(n, contacts.history(k), PairForce::default());
            }
        }
        for (h, o) in t.history.iter_mut().zip(&mut t.out) {
            h.shrink_to_fit();
            o.shrink_to_fit();
        }
        t
    }

    /// What a pass writes, for all the pairs.
    pub fn slots(&mut self) -> PairSlots<'_> {
        PairSlots {
            place: &mut self.place,
            history: &mut self.history,
            out: &mut self.out,
            free: &mut self.free,
        }
    }
}

/// What a pass writes for a run of candidate pairs that starts at a block's start:
/// their places and their blocks' arrays.
pub struct PairSlots<'a> {
    place: &'a mut [u8],
    history: &'a mut [Vec<ContactHistory>],
    out: &'a mut [Vec<PairForce>],
    free: &'a mut [Vec<u8>],
}

impl<'a> PairSlots<'a> {
    /// The slots of the pairs `r` only; `r` starts at a block's start and ends at one's
    /// end or at the last pair.
    pub fn range(&mut self, r: std::ops::Range<usize>) -> PairSlots<'_> {
        assert!(
            r.start.is_multiple_of(BLOCK)
                && (r.end.is_multiple_of(BLOCK) || r.end == self.place.len()),
            "a run of pairs {r:?} that is not whole blocks of {BLOCK}"
        );
        let blocks = r.start / BLOCK..r.end.div_ceil(BLOCK);
        PairSlots {
            place: &mut self.place[r],
            history: &mut self.history[blocks.clone()],
            out: &mut self.out[blocks.clone()],
            free: &mut self.free[blocks],
        }
    }

    /// Candidate pairs.
    pub fn len(&self) -> usize {
        self.place.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.place.is_empty()
    }

    /// The slots in parallel chunks of `chunk` pairs (a whole number of blocks).
    pub(crate) fn par_chunks(
        self,
        chunk: usize,
    ) -> impl IndexedParallelIterator<Item = PairSlots<'a>> + 'a {
        assert!(
            chunk.is_multiple_of(BLOCK),
            "a chunk of {chunk} pairs is not whole blocks"
        );
        let blocks = chunk / BLOCK;
        self.place
            .par_chunks_mut(chunk)
            .zip(self.history.par_chunks_mut(blocks))
            .zip(self.out.par_chunks_mut(blocks))
            .zip(self.free.par_chunks_mut(blocks))
            .map(|(((place, history), out), free)| PairSlots {
                place,
                history,
                out,
                free,
            })
    }

    /// Whether pair `k` (of this run) touched at the last pass.
    #[inline(always)]
    pub fn touches(&self, k: usize) -> bool {
        self.place[k] != NONE
    }

    /// Pair `k`'s block and place, where it touched at the last pass.
    #[inline(always)]
    pub(crate) fn at(&self, k: usize) -> Option<(usize, usize)> {
        match self.place[k] {
            NONE => None,
            s => Some((k / BLOCK, s as usize)),
        }
    }

    /// Pair `k`'s history and result where it touched at the last pass.
    #[inline(always)]
    pub(crate) fn get_mut(&mut self, k: usize) -> Option<(&mut PairForce, &mut ContactHistory)> {
        let (b, s) = self.at(k)?;
        Some((&mut self.out[b][s], &mut self.history[b][s]))
    }

    /// The history at (block, place).
    #[inline(always)]
    pub(crate) fn history_at(&self, b: usize, s: usize) -> &ContactHistory {
        &self.history[b][s]
    }

    /// The result at (block, place).
    #[inline(always)]
    pub(crate) fn result_at(&self, b: usize, s: usize) -> &PairForce {
        &self.out[b][s]
    }

    /// Writes the result and history at (block, place).
    #[inline(always)]
    pub(crate) fn write(&mut self, (b, s): (usize, usize), o: PairForce, h: ContactHistory) {
        self.out[b][s] = o;
        self.history[b][s] = h;
    }

    /// Pair `k` begins to touch with history `h` and result `o`: it takes a freed
    /// place of its block, or a new one at the end. Returns its (block, place). Kept
    /// out of the passes' loops (few pairs a step begin or end; inlined, it made the
    /// lane pass's scan 1.4× slower on the granular drop).
    #[cold]
    #[inline(never)]
    pub(crate) fn begin(&mut self, k: usize, h: ContactHistory, o: PairForce) -> (usize, usize) {
        let b = k / BLOCK;
        let s = match self.free[b].pop() {
            Some(s) => {
                let s = s as usize;
                self.history[b][s] = h;
                self.out[b][s] = o;
                s
            }
            None => {
                let s = self.history[b].len();
                grow(&mut self.history[b]);
                grow(&mut self.out[b]);
                self.history[b].push(h);
                self.out[b].push(o);
                s
            }
        };
        self.place[k] = s as u8;
        (b, s)
    }

    /// Pair `k`, which touched, ends: its place is freed. Returns the history it had.
    /// Out of the loops, as [`PairSlots::begin`].
    #[cold]
    #[inline(never)]
    pub(crate) fn end(&mut self, k: usize) -> ContactHistory {
        let (b, s) = self.at(k).expect("an ended contact touched");
        self.place[k] = NONE;
        grow(&mut self.free[b]);
        self.free[b].push(s as u8);
        self.history[b][s]
    }
}

/// Room for one more in `v`, by a quarter of its length at least (not doubling: a
/// block holds at most [`BLOCK`] pairs, and most blocks' counts settle).
#[inline]
fn grow<T>(v: &mut Vec<T>) {
    if v.len() == v.capacity() {
        v.reserve_exact((v.len() / 4).max(4));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::state::Vec3;

    fn hist(steps: u32) -> ContactHistory {
        ContactHistory {
            tangential: Vec3::new(steps as f64, 0.0, 0.0),
            steps,
            ..ContactHistory::default()
        }
    }

    fn force(x: f64) -> PairForce {
        PairForce {
            force_j: Vec3::new(x, 0.0, 0.0),
            ..PairForce::default()
        }
    }

    /// Contacts that begin and end keep each pair's own history and result, whatever
    /// place they take; a pair-list update keeps the histories of the pairs in both
    /// lists, in pair order, with zero results.
    #[test]
    fn each_pair_keeps_its_own_history_through_begins_ends_and_updates() {
        let n = 3 * BLOCK + 7;
        let mut t = TouchingContacts::with_len(n);
        let mut each = vec![None; n];
        // A fixed pseudo-random walk of begins and ends.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        for step in 1..400u32 {
            let mut s = t.slots();
            for (k, e) in each.iter_mut().enumerate() {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let on = !x.is_multiple_of(3);
                match (e.is_some(), on) {
                    (false, true) => {
                        s.begin(k, hist(step), force(k as f64 + step as f64));
                        *e = Some((hist(step), force(k as f64 + step as f64)));
                    }
                    (true, false) => {
                        assert_eq!(Some(s.end(k)), e.map(|e| e.0));
                        *e = None;
                    }
                    _ => {}
                }
            }
            for (k, e) in each.iter().enumerate() {
                assert_eq!(t.touches(k), e.is_some());
                assert_eq!(t.history(k), e.map_or(ContactHistory::default(), |e| e.0));
                assert_eq!(t.result(k), e.as_ref().map(|e| &e.1));
            }
            assert_eq!(t.count(), each.iter().filter(|e| e.is_some()).count());
            // No block holds more than its pairs.
            assert!(t.history.iter().all(|h| h.len() <= BLOCK));
        }
        let old: Vec<[u32; 2]> = (0..n as u32).map(|k| [k, k + 1]).collect();
        let new: Vec<[u32; 2]> = (0..n as u32)
            .filter(|k| k % 2 == 0)
            .map(|k| [k, k + 1])
            .collect();
        let u = TouchingContacts::carried(&old, &t, &new);
        for (m, p) in new.iter().enumerate() {
            let k = p[0] as usize;
            assert_eq!(u.history(m), t.history(k));
            assert_eq!(u.result(m), t.touches(k).then_some(&PairForce::default()));
        }
        let places: Vec<u8> = u.place.iter().copied().filter(|s| *s != NONE).collect();
        let mut in_order = true;
        for w in u.place.chunks(BLOCK) {
            let s: Vec<u8> = w.iter().copied().filter(|s| *s != NONE).collect();
            in_order &= s.iter().enumerate().all(|(i, &p)| p as usize == i);
        }
        assert!(in_order && !places.is_empty());
        // The saved form and back.
        let h: Vec<ContactHistory> = (0..n).map(|k| t.history(k)).collect();
        let o: Vec<PairForce> = (0..n).map(|k| t.result_or_zero(k)).collect();
        let back = TouchingContacts::from_each(h.into_iter().zip(o));
        for k in 0..n {
            assert_eq!(back.history(k), t.history(k));
            assert_eq!(back.result(k), t.result(k));
        }
    }

    #[test]
    #[should_panic(expected = "not whole blocks")]
    fn a_run_inside_a_block_is_refused() {
        let mut t = TouchingContacts::with_len(2 * BLOCK);
        let mut s = t.slots();
        let _ = s.range(3..BLOCK);
    }
}
