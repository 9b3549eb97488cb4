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
    /// Initialises MPI (threads: `Funneled`, every MPI call from the thread that
    /// called this one; rayon's workers never call it); `None` if it already was
    /// (one per process).
    pub fn init() -> Option<MpiComm> {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Funneled)?;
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

/// The number of ranks `mpirun` (Open MPI, MPICH, or a PMI launcher such as Slurm's)
/// started this process among, from its environment, without initialising MPI; 1
/// when it was not started by one.
pub fn launched_ranks() -> usize {
    [
        "OMPI_COMM_WORLD_SIZE",
        "PMI_SIZE",
        "PMIX_SIZE",
        "MPI_LOCALNRANKS",
    ]
    .iter()
    .find_map(|v| std::env::var(v).ok()?.parse().ok())
    .unwrap_or(1)
}

/// Ranks on this node (Open MPI's and MPICH's launchers say), 1 when not known.
pub fn ranks_on_this_node() -> usize {
    ["OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"]
        .iter()
        .find_map(|v| std::env::var(v).ok()?.parse().ok())
        .unwrap_or(1)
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
        self.move_bytes(send, counts, rcounts)
    }

    fn exchange_sized(&mut self, send: Vec<Vec<u8>>, recv_len: &[usize]) -> Vec<Vec<u8>> {
        assert_eq!(send.len(), self.size, "one buffer per rank");
        let counts: Vec<i32> = send
            .iter()
            .map(|b| i32::try_from(b.len()).expect("a message under 2 GiB"))
            .collect();
        let rcounts = recv_len
            .iter()
            .map(|&n| i32::try_from(n).expect("a message under 2 GiB"))
            .collect();
        self.move_bytes(send, counts, rcounts)
    }
}

impl MpiComm {
    /// The `MPI_Alltoallv` of the buffers, their lengths and the lengths to come known.
    fn move_bytes(
        &mut self,
        send: Vec<Vec<u8>>,
        counts: Vec<i32>,
        rcounts: Vec<i32>,
    ) -> Vec<Vec<u8>> {
        let displs = offsets(&counts);
        let rdispls = offsets(&rcounts);
        // Never an empty buffer: an empty Vec's pointer is 0x1, which is Open MPI's
        // MPI_IN_PLACE (MPI_ERR_ARG for a receive buffer, in-place for a send one).
        let mut flat: Vec<u8> = send.concat();
        if flat.is_empty() {
            flat.push(0);
        }
        let total: usize = rcounts.iter().map(|&c| c as usize).sum();
        let mut rflat = vec![0u8; total.max(1)];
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
