//! What the end of a run reads of the whole world without gathering it onto one rank:
//! the whole failure log (on every rank, in the order one world logs it), the rows a
//! rank owns with their whole-world numbers, a few values per row sent to rank 0 in
//! whole-world order, counts and exact sums over the ranks. A lab test's summary and
//! crack pictures are made of these ([`crate::lab::cylinder`]); what travels is the
//! failure log and what a picture draws, not the world.
//!
//! Not here: what the summary computes from them (the lab), the frames ([`super::frame`]).

use super::{Comm, DistWorld};
use crate::engine::bond::BondFailure;
use crate::engine::exact_sum::ExactSum;
use crate::error::{DembondError, Result};
use serde::{Serialize, de::DeserializeOwned};

fn encode<T: Serialize>(v: &T) -> Result<Vec<u8>> {
    postcard::to_allocvec(v).map_err(|e| DembondError::Other(format!("the end of a run: {e}")))
}

fn decode<T: DeserializeOwned>(b: &[u8]) -> Result<T> {
    postcard::from_bytes(b).map_err(|e| DembondError::Other(format!("the end of a run: {e}")))
}

impl<C: Comm> DistWorld<C> {
    /// `f` of every failure of the whole world's log, on every rank, in the order one
    /// world logs them: those logged before the split (rank 0's, in their order), then
    /// by step and by the bond's place in the global order. Collective: one all-gather
    /// of what `f` gives.
    pub fn whole_failure_log<T: Serialize + DeserializeOwned>(
        &mut self,
        f: impl Fn(&BondFailure) -> T,
    ) -> Result<Vec<T>> {
        // Sorted by (0, 0) for a failure logged before the split, else (its step + 1,
        // its bond's serial); a stable sort keeps the prior ones' order.
        let mine: Vec<(u64, u64, T)> = self
            .prior_failures
            .iter()
            .map(|g| (0, 0, f(g)))
            .chain(
                self.failures
                    .iter()
                    .map(|r| (r.failure.step + 1, r.serial, f(&r.failure))),
            )
            .collect();
        let mut log: Vec<(u64, u64, T)> = Vec::new();
        for b in self.comm.all_gather(encode(&mine)?) {
            log.extend(decode::<Vec<(u64, u64, T)>>(&b)?);
        }
        log.sort_by_key(|e| (e.0, e.1));
        Ok(log.into_iter().map(|e| e.2).collect())
    }

    /// The whole world's failure log ([`DistWorld::whole_failure_log`]), as one world's
    /// `bonds().broken`. Collective.
    pub fn failure_log(&mut self) -> Result<Vec<BondFailure>> {
        self.whole_failure_log(|f| *f)
    }

    /// The rows this rank owns and their whole-world numbers, ascending.
    pub fn owned_rows(&self) -> Vec<(usize, u32)> {
        let me = self.comm.rank() as u32;
        (0..self.ids.len())
            .filter(|&k| self.owner[k] == me)
            .map(|k| (k, self.ids[k]))
            .collect()
    }

    /// Every rank's `items` (whole-world number, value) on rank 0, sorted by number
    /// (`None` on the others): what a picture draws of the particles, not the world.
    /// Collective: one gather onto rank 0.
    pub fn to_root<T: Serialize + DeserializeOwned>(
        &mut self,
        items: Vec<(u32, T)>,
    ) -> Result<Option<Vec<(u32, T)>>> {
        let mut send = vec![Vec::new(); self.comm.size()];
        send[0] = encode(&items)?;
        let got = self.comm.exchange(send);
        if self.comm.rank() != 0 {
            return Ok(None);
        }
        let mut all = Vec::new();
        for b in &got {
            all.extend(decode::<Vec<(u32, T)>>(b)?);
        }
        all.sort_by_key(|e| e.0);
        Ok(Some(all))
    }

    /// Counts summed over every rank, on every rank. Collective.
    pub fn sum_counts(&mut self, mine: &[u64]) -> Vec<u64> {
        self.comm.sum_u64s(mine)
    }

    /// The exact sum over every rank of each rank's `mine` (the same bits in any
    /// order and on any number of ranks), on every rank. Collective.
    pub fn sum_exact(&mut self, mine: &ExactSum) -> Result<f64> {
        let mut total = ExactSum::new();
        for b in self.comm.all_gather(mine.to_bytes()) {
            let (s, _) = ExactSum::from_bytes(&b).ok_or_else(|| {
                DembondError::Other("the end of a run: an exact sum does not decode".into())
            })?;
            total.merge(&s);
        }
        Ok(total.value())
    }
}
