//! The ranks as MPI processes (feature `mpi`): [`MpiComm`] runs [`Comm::exchange`] as
//! an `MPI_Alltoall` of the byte counts and an `MPI_Alltoallv` of the bytes,
//! [`Comm::all_gather`] as `MPI_Allgather(v)`, [`Comm::exchange_with_any_len`] as
//! non-blocking sends to the named ranks only and matched probes and receives, [`Comm::post_any_len`] as sends left in flight until the next post, and
//! [`Comm::post_with_header`] as those sends and an `MPI_Iallgather` left in flight
//! until [`Comm::complete_header`], on `MPI_COMM_WORLD`.
//! Not here: anything about worlds.

use super::Comm;
use super::comm::Posted;
use mpi::datatype::{Partition, PartitionMut};
use mpi::environment::Universe;
use mpi::request::{LocalScope, Request, StaticScope};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

/// `MPI_COMM_WORLD` of an initialised MPI (finalised when this is dropped).
pub struct MpiComm {
    _universe: Universe,
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
    /// The sends of [`Comm::post_any_len`] in flight, each with its buffer (owned
    /// here, freed once its request is complete).
    in_flight: Vec<InFlight>,
    /// The header all-gather of [`Comm::post_with_header`] in flight.
    gathering: Option<Gathering>,
}

/// A non-blocking all-gather (`MPI_Iallgather`) and the two buffers it reads and
/// writes.
struct Gathering {
    request: Request<'static, [u8], StaticScope>,
    mine: *mut [u8],
    all: *mut [u8],
    /// Each rank's header length (not zero).
    n: usize,
}

impl Gathering {
    /// Waits for the all-gather, frees both buffers, and returns every rank's header.
    fn finish(self) -> Vec<Vec<u8>> {
        self.request.wait();
        // SAFETY: the request has completed; both buffers came from `Box::into_raw`
        // and nothing else holds them.
        let all = unsafe {
            drop(Box::from_raw(self.mine));
            Box::from_raw(self.all)
        };
        all.chunks_exact(self.n).map(<[u8]>::to_vec).collect()
    }
}

/// A non-blocking send and the buffer it reads.
struct InFlight {
    request: Request<'static, [u8], StaticScope>,
    buffer: *mut [u8],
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
            in_flight: Vec::new(),
            gathering: None,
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

    /// An `MPI_Allgather` of the lengths and an `MPI_Allgatherv` of the bytes.
    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let n = i32::try_from(mine.len()).expect("a message under 2 GiB");
        let mut counts = vec![0i32; self.size];
        self.world.all_gather_into(&n, &mut counts[..]);
        let displs = offsets(&counts);
        let total: usize = counts.iter().map(|&c| c as usize).sum();
        let mine = non_empty(mine);
        let mut flat = vec![0u8; total.max(1)];
        {
            let mut r = PartitionMut::new(&mut flat[..], &counts[..], &displs[..]);
            self.world
                .all_gather_varcount_into(&mine[..n as usize], &mut r);
        }
        split(&flat, &counts, &displs)
    }

    /// One `MPI_Allgather`.
    fn all_gather_same_len(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let n = mine.len();
        if n == 0 {
            return vec![Vec::new(); self.size];
        }
        let mut flat = vec![0u8; n * self.size];
        self.world.all_gather_into(&mine[..], &mut flat[..]);
        flat.chunks_exact(n).map(<[u8]>::to_vec).collect()
    }

    /// Non-blocking sends (`MPI_Isend`) to the named ranks; from each rank of `recv`,
    /// in turn, a matched probe of its message (`MPI_Mprobe`), which gives the length,
    /// and its receive (`MPI_Mrecv`); then a wait for the sends.
    fn exchange_with_any_len(
        &mut self,
        send: Vec<(usize, Vec<u8>)>,
        recv: &[usize],
    ) -> Vec<Vec<u8>> {
        let send = with_lengths(send);
        let world = &self.world;
        mpi::request::scope(|scope| {
            let sends = post_sends(world, scope, &send, ANY_LEN_TAG);
            let got = recv
                .iter()
                .map(|&from| probe_and_receive(world, from, ANY_LEN_TAG))
                .collect();
            for s in sends {
                s.wait();
            }
            got
        })
    }

    /// Non-blocking sends (`MPI_Isend`) whose buffers this communicator keeps until
    /// they are done. The last post's sends are waited for here, not at their
    /// completion: a completion then needs only the others' messages to have arrived
    /// (Open MPI's shared-memory transport reads a large one straight from the
    /// sender's memory), not the others to have reached their completions too, which
    /// would tie the ranks together at every step again.
    fn post_any_len(&mut self, send: Vec<(usize, Vec<u8>)>) -> Posted {
        self.wait_in_flight();
        for (to, b) in send {
            let n = b.len();
            let buffer: *mut [u8] = Box::into_raw(non_empty(b).into_boxed_slice());
            // SAFETY: the buffer is freed only in `wait_in_flight`, after its request
            // has completed; nothing writes it meanwhile.
            let data: &'static [u8] = unsafe { &(&*buffer)[..n] };
            let request = self
                .world
                .process_at_rank(to as i32)
                .immediate_send_with_tag(StaticScope, data, POSTED_TAG);
            self.in_flight.push(InFlight { request, buffer });
        }
        Posted::default()
    }

    /// The sends as [`Comm::post_any_len`]'s, and an `MPI_Iallgather` of `header`
    /// (its buffers owned here until [`Comm::complete_header`]).
    fn post_with_header(&mut self, send: Vec<(usize, Vec<u8>)>, header: Vec<u8>) -> Posted {
        assert!(self.gathering.is_none(), "one header gather at a time");
        let n = header.len();
        assert!(n > 0, "a header is not empty");
        let posted = self.post_any_len(send);
        let mine: *mut [u8] = Box::into_raw(non_empty(header).into_boxed_slice());
        let all: *mut [u8] = Box::into_raw(vec![0u8; (n * self.size).max(1)].into_boxed_slice());
        // SAFETY: both buffers are freed only in `complete_header` (or on drop), after
        // the request has completed; nothing else reads or writes them meanwhile.
        let (send_buf, recv_buf): (&'static [u8], &'static mut [u8]) =
            unsafe { (&(&*mine)[..n], &mut (&mut *all)[..n * self.size]) };
        let request = self
            .world
            .immediate_all_gather_into(StaticScope, send_buf, recv_buf);
        self.gathering = Some(Gathering {
            request,
            mine,
            all,
            n,
        });
        posted
    }

    /// Waits for the `MPI_Iallgather` and splits what it gathered.
    fn complete_header(&mut self, _posted: &mut Posted) -> Vec<Vec<u8>> {
        let g = self.gathering.take().expect("a header gather in flight");
        g.finish()
    }

    /// From each rank of `recv`, in turn, a matched probe and receive of its posted
    /// message (`MPI_Mprobe`, `MPI_Mrecv`). This rank's sends may still be in flight
    /// (done at the next post, or when the communicator is dropped).
    fn complete_posted(&mut self, posted: Posted, recv: &[usize]) -> Vec<Vec<u8>> {
        debug_assert!(posted.send.is_empty(), "MPI sends at the post");
        recv.iter()
            .map(|&from| probe_and_receive(&self.world, from, POSTED_TAG))
            .collect()
    }
}

impl MpiComm {
    /// Each buffer's send completed, and its buffer freed.
    fn wait_in_flight(&mut self) {
        for f in self.in_flight.drain(..) {
            f.request.wait();
            // SAFETY: `buffer` came from `Box::into_raw` in `post_any_len` and was
            // read only by this request, which has completed.
            drop(unsafe { Box::from_raw(f.buffer) });
        }
    }
}

impl Drop for MpiComm {
    fn drop(&mut self) {
        // A send still in flight reads its buffer: complete it before it is freed
        // (and before MPI is finalised), and so does a header gather.
        self.wait_in_flight();
        if let Some(g) = self.gathering.take() {
            g.finish();
        }
    }
}

/// The tag of [`Comm::post_any_len`]'s messages (apart from the blocking
/// exchanges', so that no receive of theirs can match one of these).
const POSTED_TAG: i32 = 21;

/// The message with `tag` from rank `from`: a matched probe (`MPI_Mprobe`), which
/// gives its length, and its receive (`MPI_Mrecv`).
fn probe_and_receive(world: &SimpleCommunicator, from: usize, tag: i32) -> Vec<u8> {
    let (msg, status) = world
        .process_at_rank(from as i32)
        .matched_probe_with_tag(tag);
    let n: usize = status
        .count(u8::equivalent_datatype())
        .try_into()
        .expect("a message's length is not negative");
    // At least one byte of buffer (see `move_bytes`), trimmed after.
    let mut buf = vec![0u8; n.max(1)];
    msg.matched_receive_into(&mut buf[..n]);
    buf.truncate(n);
    buf
}

/// The tag of [`Comm::exchange_with_any_len`]'s messages.
const ANY_LEN_TAG: i32 = 20;

/// Each `(rank, buffer)` as `(rank, length, buffer of at least one byte)` (see
/// `move_bytes`).
fn with_lengths(send: Vec<(usize, Vec<u8>)>) -> Vec<(usize, usize, Vec<u8>)> {
    send.into_iter()
        .map(|(to, b)| (to, b.len(), non_empty(b)))
        .collect()
}

/// A non-blocking send (`MPI_Isend`) of each `(rank, length, buffer)` with `tag`.
fn post_sends<'a, 'b>(
    world: &SimpleCommunicator,
    scope: &'b LocalScope<'a>,
    send: &'a [(usize, usize, Vec<u8>)],
    tag: i32,
) -> Vec<Request<'a, [u8], &'b LocalScope<'a>>> {
    send.iter()
        .map(|(to, n, buf)| {
            world
                .process_at_rank(*to as i32)
                .immediate_send_with_tag(scope, &buf[..*n], tag)
        })
        .collect()
}

/// `b`, or one byte if it is empty (see `move_bytes`); the length to send is kept
/// by the caller.
fn non_empty(mut b: Vec<u8>) -> Vec<u8> {
    if b.is_empty() {
        b.push(0);
    }
    b
}

/// The buffers of a flat receive.
fn split(flat: &[u8], counts: &[i32], displs: &[i32]) -> Vec<Vec<u8>> {
    displs
        .iter()
        .zip(counts)
        .map(|(&d, &c)| flat[d as usize..(d + c) as usize].to_vec())
        .collect()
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
        split(&rflat, &rcounts, &rdispls)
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
