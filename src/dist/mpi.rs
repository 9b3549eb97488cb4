//! The ranks as MPI processes (feature `mpi`): [`MpiComm`] runs [`Comm::exchange`] as
//! an `MPI_Alltoall` of the byte counts and an `MPI_Alltoallv` of the bytes, on
//! `MPI_COMM_WORLD`. Not here: anything about worlds.

use super::Comm;
use mpi::datatype::{Partition, PartitionMut};
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

/// `MPI_COMM_WORLD` of an initialised MPI (finalised when this is dropped).
pub struct MpiComm {
    _universe: Universe,
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
}

impl MpiComm {
    /// Initialises MPI; `None` if it already was (one per process).
    pub fn init() -> Option<MpiComm> {
        let universe = mpi::initialize()?;
        let world = universe.world();
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        Some(MpiComm {
            _universe: universe,
            world,
            rank,
            size,
        })
    }
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn exchange(&mut self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        assert_eq!(send.len(), self.size, "one buffer per rank");
        let counts: Vec<i32> = send
            .iter()
            .map(|b| i32::try_from(b.len()).expect("a message under 2 GiB"))
            .collect();
        let mut rcounts = vec![0i32; self.size];
        self.world.all_to_all_into(&counts[..], &mut rcounts[..]);
        let displs = offsets(&counts);
        let rdispls = offsets(&rcounts);
        let flat: Vec<u8> = send.concat();
        let total: usize = rcounts.iter().map(|&c| c as usize).sum();
        let mut rflat = vec![0u8; total];
        {
            let s = Partition::new(&flat[..], &counts[..], &displs[..]);
            let mut r = PartitionMut::new(&mut rflat[..], &rcounts[..], &rdispls[..]);
            self.world.all_to_all_varcount_into(&s, &mut r);
        }
        rdispls
            .iter()
            .zip(&rcounts)
            .map(|(&d, &c)| rflat[d as usize..(d + c) as usize].to_vec())
            .collect()
    }
}

fn offsets(counts: &[i32]) -> Vec<i32> {
    let mut at = 0i32;
    counts
        .iter()
        .map(|&c| {
            let o = at;
            at += c;
            o
        })
        .collect()
}
