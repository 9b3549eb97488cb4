//! Per-particle gather lists (compressed sparse rows) for pair results.
//!
//! Pair passes write one result per pair; the gather then sums, for each particle,
//! the results of its pairs in a fixed order (pair index order). No atomics and no
//! order that depends on thread scheduling, so 1 and N threads give the same bits.

/// For each particle, the pairs it belongs to and on which side.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct Csr {
    /// `offsets[k]..offsets[k+1]` indexes `entries` for particle k (length n + 1).
    pub offsets: Vec<u32>,
    /// `(pair index << 1) | side`, side 0 = first particle of the pair, 1 = second.
    pub entries: Vec<u32>,
}

impl Csr {
    /// Builds the lists for `n` particles from pairs `(a, b)`; `b = None` for pairs
    /// with a plate (only `a` is a particle).
    pub fn build(n: usize, pairs: impl Iterator<Item = (u32, Option<u32>)> + Clone) -> Csr {
        let mut count = vec![0u32; n + 1];
        for (a, b) in pairs.clone() {
            count[a as usize + 1] += 1;
            if let Some(b) = b {
                count[b as usize + 1] += 1;
            }
        }
        for k in 0..n {
            count[k + 1] += count[k];
        }
        let offsets = count.clone();
        let mut fill = count;
        let mut entries = vec![0u32; offsets[n] as usize];
        for (p, (a, b)) in pairs.enumerate() {
            let p = p as u32;
            entries[fill[a as usize] as usize] = p << 1;
            fill[a as usize] += 1;
            if let Some(b) = b {
                entries[fill[b as usize] as usize] = (p << 1) | 1;
                fill[b as usize] += 1;
            }
        }
        Csr { offsets, entries }
    }

    /// The entries of particle `k`.
    #[inline]
    pub fn of(&self, k: usize) -> &[u32] {
        if self.offsets.is_empty() {
            return &[];
        }
        &self.entries[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }
}
