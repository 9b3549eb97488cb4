//! What the end of a run reads of the whole world, whether one process holds it or
//! ranks share it, without gathering it onto one rank ([`Reductions`], for [`World`]
//! and [`DistWorld`]): the whole failure log (on every rank, in the order one world
//! logs it), the rows a rank owns with their whole-world numbers, a few values per row
//! sent to rank 0 in whole-world order, counts and exact sums over the ranks, and the
//! whole world's critical step, contact durations, energies, bond counts and warnings.
//! A lab test's summary and crack pictures ([`crate::lab::end_of_run`]) and a scene's
//! report (`scene::run`'s `SceneEnd`) are made of these; what travels is the failure
//! log and what a picture draws, not the world.
//!
//! Not here: what the summaries compute from them (the lab, the scenes), the frames
//! ([`super::frame`]).

use super::{Comm, DistWorld, decode, encode};
use crate::engine::bond::BondFailure;
use crate::engine::contact::ContactDurations;
use crate::engine::exact_sum::ExactSum;
use crate::engine::state::Vec3;
use crate::engine::timestep::CriticalStep;
use crate::engine::world::{Energies, World};
use crate::error::{DembondError, Result};
use serde::{Serialize, de::DeserializeOwned};

/// What the messages of this module carry, for their errors.
const WHAT: &str = "the end of a run";

/// The whole world's measures at the end of a run, on every rank (collective where
/// the world is split: every rank calls each at the same point), except
/// [`Reductions::to_root`]'s answer, which only rank 0 gets. One [`World`] answers
/// from itself; the answers are the same bits on any number of ranks.
pub trait Reductions {
    /// This rank's world (the whole world for one process, its part when split).
    fn here(&self) -> &World;
    /// Particles in the whole world.
    fn whole_len(&self) -> usize;
    /// The rows of [`Reductions::here`] this rank owns and their whole-world numbers,
    /// ascending (every row, numbered as itself, for one world).
    fn owned_rows(&self) -> Vec<(usize, u32)>;
    /// The whole world's failure log, in the order one world logs it.
    fn failure_log(&mut self) -> Result<Vec<BondFailure>>;
    /// Every rank's `items` (whole-world number, value) on rank 0, sorted by number
    /// (`None` on the others): one gather.
    fn to_root<T: Serialize + DeserializeOwned>(
        &mut self,
        items: Vec<(u32, T)>,
    ) -> Result<Option<Vec<(u32, T)>>>;
    /// Whether this rank owns each row of [`Reductions::here`].
    fn owned_mask(&self) -> Vec<bool> {
        let mut owned = vec![false; self.here().len()];
        for (k, _) in self.owned_rows() {
            owned[k] = true;
        }
        owned
    }
    /// The positions (m) of the whole world's particles `ids` (ascending, distinct;
    /// the same on every rank) on rank 0, in that order (`None` on the others), from
    /// their owners.
    fn positions_on_root(&mut self, ids: &[u32]) -> Result<Option<Vec<Vec3>>>;
    /// Counts summed over every rank.
    fn sum_counts(&mut self, mine: &[u64]) -> Vec<u64>;
    /// The exact sum of every rank's `mine`.
    fn sum_exact(&mut self, mine: &ExactSum) -> Result<f64>;
    /// The critical step (the lowest over the ranks when split).
    fn critical_step(&mut self) -> CriticalStep;
    /// The durations of the contacts that ended, as one world counts them.
    fn ended_contacts(&mut self) -> ContactDurations;
    /// The energies (exact sums).
    fn energies_over_ranks(&mut self) -> Energies;
    /// Intact bonds.
    fn intact_bonds(&mut self) -> usize;
    /// Bonds broken, (tension, shear).
    fn broken_by_mode(&mut self) -> (usize, usize);
    /// Warnings of checks allowed to pass, as [`World::summary_warnings`] gives them
    /// (split: every rank's, each once, in rank order, then the contact durations'
    /// over every rank; complete on rank 0).
    fn warnings_over_ranks(&mut self) -> Vec<String>;
}

impl Reductions for World {
    fn here(&self) -> &World {
        self
    }
    fn whole_len(&self) -> usize {
        self.len()
    }
    fn owned_rows(&self) -> Vec<(usize, u32)> {
        (0..self.len()).map(|k| (k, k as u32)).collect()
    }
    fn failure_log(&mut self) -> Result<Vec<BondFailure>> {
        Ok(self.bonds().broken.clone())
    }
    fn to_root<T: Serialize + DeserializeOwned>(
        &mut self,
        items: Vec<(u32, T)>,
    ) -> Result<Option<Vec<(u32, T)>>> {
        Ok(Some(items))
    }
    fn positions_on_root(&mut self, ids: &[u32]) -> Result<Option<Vec<Vec3>>> {
        let x = &self.state().position;
        Ok(Some(ids.iter().map(|&g| x[g as usize]).collect()))
    }
    fn sum_counts(&mut self, mine: &[u64]) -> Vec<u64> {
        mine.to_vec()
    }
    fn sum_exact(&mut self, mine: &ExactSum) -> Result<f64> {
        Ok(mine.value())
    }
    fn critical_step(&mut self) -> CriticalStep {
        self.critical().clone()
    }
    fn ended_contacts(&mut self) -> ContactDurations {
        self.counters().contact_durations
    }
    fn energies_over_ranks(&mut self) -> Energies {
        self.energies()
    }
    fn intact_bonds(&mut self) -> usize {
        self.bonds().len()
    }
    fn broken_by_mode(&mut self) -> (usize, usize) {
        self.bonds().broken_counts()
    }
    fn warnings_over_ranks(&mut self) -> Vec<String> {
        self.summary_warnings()
    }
}

impl<C: Comm> Reductions for DistWorld<C> {
    fn here(&self) -> &World {
        self.local()
    }
    fn whole_len(&self) -> usize {
        self.global_len()
    }
    fn owned_rows(&self) -> Vec<(usize, u32)> {
        let me = self.comm.rank() as u32;
        (0..self.ids.len())
            .filter(|&k| self.owner[k] == me)
            .map(|k| (k, self.ids[k]))
            .collect()
    }
    fn failure_log(&mut self) -> Result<Vec<BondFailure>> {
        self.whole_failure_log(|f| *f)
    }
    fn to_root<T: Serialize + DeserializeOwned>(
        &mut self,
        items: Vec<(u32, T)>,
    ) -> Result<Option<Vec<(u32, T)>>> {
        let mut send = vec![Vec::new(); self.comm.size()];
        send[0] = encode(&items, WHAT)?;
        let got = self.comm.exchange(send);
        if self.comm.rank() != 0 {
            return Ok(None);
        }
        let mut all = Vec::new();
        for b in &got {
            all.extend(decode::<Vec<(u32, T)>>(b, WHAT)?);
        }
        all.sort_by_key(|e| e.0);
        Ok(Some(all))
    }
    fn positions_on_root(&mut self, ids: &[u32]) -> Result<Option<Vec<Vec3>>> {
        self.positions_of(ids)
    }
    fn sum_counts(&mut self, mine: &[u64]) -> Vec<u64> {
        self.comm.sum_u64s(mine)
    }
    fn sum_exact(&mut self, mine: &ExactSum) -> Result<f64> {
        let mut total = ExactSum::new();
        for b in self.comm.all_gather(mine.to_bytes()) {
            let (s, _) = ExactSum::from_bytes(&b).ok_or_else(|| {
                DembondError::Other("the end of a run: an exact sum does not decode".into())
            })?;
            total.merge(&s);
        }
        Ok(total.value())
    }
    fn critical_step(&mut self) -> CriticalStep {
        self.critical()
    }
    fn ended_contacts(&mut self) -> ContactDurations {
        self.contact_durations()
    }
    fn energies_over_ranks(&mut self) -> Energies {
        self.energies()
    }
    fn intact_bonds(&mut self) -> usize {
        self.bonds_intact()
    }
    fn broken_by_mode(&mut self) -> (usize, usize) {
        self.broken_counts()
    }
    fn warnings_over_ranks(&mut self) -> Vec<String> {
        // Every rank's own warnings on rank 0, in rank order, each once.
        let durations = self.contact_durations();
        let rank = self.comm.rank() as u32;
        let mine = self.local().warnings().to_vec();
        let mut all: Vec<String> = match self.to_root(vec![(rank, mine.clone())]) {
            Ok(Some(by_rank)) => by_rank.into_iter().flat_map(|(_, w)| w).collect(),
            _ => mine,
        };
        let mut seen = std::collections::HashSet::new();
        all.retain(|w| seen.insert(w.clone()));
        all.into_iter().chain(durations.warning()).collect()
    }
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
        for b in self.comm.all_gather(encode(&mine, WHAT)?) {
            log.extend(decode::<Vec<(u64, u64, T)>>(&b, WHAT)?);
        }
        log.sort_by_key(|e| (e.0, e.1));
        Ok(log.into_iter().map(|e| e.2).collect())
    }
}
