//! How the ranks of a distributed world talk: one collective, [`Comm::exchange`]
//! (each rank hands every rank a byte buffer and gets one from each), and the ways to
//! run it — one rank ([`SingleRank`]), ranks as threads of one process
//! ([`ThreadComm`], what the tests run without MPI) and, with the `mpi` feature,
//! MPI processes ([`super::mpi::MpiComm`]). Not here: what the buffers hold.

use std::sync::{Arc, Barrier, Mutex};

/// The ranks' one collective. Every rank calls [`Comm::exchange`] the same number of
/// times in the same order (it is a barrier).
pub trait Comm {
    /// This rank, `0..size()`.
    fn rank(&self) -> usize;
    /// Number of ranks.
    fn size(&self) -> usize;
    /// Hands `send[r]` to rank `r` (`send.len() == size()`, an empty buffer where
    /// nothing is to go) and returns what each rank handed this one, in rank order.
    fn exchange(&mut self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>>;

    /// The same buffer to every rank; every rank's, in rank order.
    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        let send = vec![mine; self.size()];
        self.exchange(send)
    }

    /// [`Comm::all_gather`] where every rank's buffer has the same length (a
    /// transport may then skip telling the lengths: one `MPI_Allgather`).
    fn all_gather_same_len(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        self.all_gather(mine)
    }

    /// Point to point with a few ranks only: hands each `(rank, buffer)` of `send` to
    /// its rank and returns, in the order of `recv`, the buffer each rank of `recv`
    /// hands this one. Every rank calls it the same number of times, and the lists
    /// agree: `r` is in this rank's `send` exactly when this rank is in `r`'s `recv`.
    /// The ranks in neither list are not waited for (with MPI, where each receive
    /// learns its length from a probe of the arrived message, `MPI_Mprobe` and
    /// `MPI_Mrecv`, so it costs no extra round; the default runs it as a full
    /// [`Comm::exchange`]).
    fn exchange_with_any_len(
        &mut self,
        send: Vec<(usize, Vec<u8>)>,
        recv: &[usize],
    ) -> Vec<Vec<u8>> {
        let mut got = exchange_in_full(self, send);
        recv.iter()
            .map(|&from| std::mem::take(&mut got[from]))
            .collect()
    }

    /// Starts [`Comm::exchange_with_any_len`]: hands each `(rank, buffer)` of `send` to
    /// its rank and returns at once, the receives left to [`Comm::complete_posted`]
    /// (a split world computes what needs no ghost in between). Every rank calls the
    /// two in pairs, one post then its completion, and calls nothing else of this
    /// trait in between. A transport without non-blocking messages runs the whole
    /// exchange at the completion (the default); MPI posts the sends here.
    fn post_any_len(&mut self, send: Vec<(usize, Vec<u8>)>) -> Posted {
        Posted { send, header: None }
    }

    /// Completes [`Comm::post_any_len`]: returns, in the order of `recv`, the buffer
    /// each rank of `recv` handed this one. This rank's own sends may still be on
    /// their way (a transport finishes them before its next post).
    fn complete_posted(&mut self, posted: Posted, recv: &[usize]) -> Vec<Vec<u8>> {
        self.exchange_with_any_len(posted.send, recv)
    }

    /// [`Comm::post_any_len`] of `send` together with an all-gather of `header` (every
    /// rank's of the same length), both left in flight: the update of a layout where
    /// not every rank is every other's neighbour, whose header all need and whose
    /// messages go to a few. [`Comm::complete_header`] then returns every rank's
    /// header, in rank order, and [`Comm::complete_posted`] the messages (a receiver
    /// learns from the headers whom to expect). The rules of
    /// [`Comm::post_any_len`], with the two completions in that order. A transport
    /// without non-blocking collectives all-gathers at the completion (the default);
    /// MPI starts an `MPI_Iallgather` here.
    fn post_with_header(&mut self, send: Vec<(usize, Vec<u8>)>, header: Vec<u8>) -> Posted {
        Posted {
            send,
            header: Some(header),
        }
    }

    /// The headers of [`Comm::post_with_header`], every rank's in rank order.
    /// Collective. Called once on a posted update, before its
    /// [`Comm::complete_posted`].
    fn complete_header(&mut self, posted: &mut Posted) -> Vec<Vec<u8>> {
        let h = posted
            .header
            .take()
            .expect("an update posted with a header");
        self.all_gather_same_len(h)
    }

    /// Every rank's `mine` summed element by element (integers: exact in any order),
    /// on every rank. Every rank's `mine` has the same length.
    fn sum_u64s(&mut self, mine: &[u64]) -> Vec<u64> {
        let mut w = Writer(Vec::with_capacity(8 * mine.len()));
        for c in mine {
            w.0.extend_from_slice(&c.to_le_bytes());
        }
        let mut total = vec![0u64; mine.len()];
        for buf in self.all_gather(w.0) {
            for (t, c) in total.iter_mut().zip(buf.chunks_exact(8)) {
                *t += u64::from_le_bytes(c.try_into().expect("8 bytes"));
            }
        }
        total
    }
}

/// A started exchange ([`Comm::post_any_len`]): what is still to be sent, for a
/// transport that sends at the completion (empty where the sends are in flight).
#[derive(Debug, Default)]
#[must_use = "a posted exchange must be completed"]
pub struct Posted {
    pub(crate) send: Vec<(usize, Vec<u8>)>,
    /// The header of [`Comm::post_with_header`] still to be all-gathered, for a
    /// transport that gathers at the completion.
    pub(crate) header: Option<Vec<u8>>,
}

/// Point-to-point buffers as one full [`Comm::exchange`] (empty buffers to the ranks
/// not named): what a transport without point to point runs.
fn exchange_in_full<C: Comm + ?Sized>(c: &mut C, send: Vec<(usize, Vec<u8>)>) -> Vec<Vec<u8>> {
    let mut full = vec![Vec::new(); c.size()];
    for (to, buf) in send {
        full[to] = buf;
    }
    c.exchange(full)
}

/// The ranks of `C`, lent: a split world over `&mut comm` leaves `comm` to its owner
/// for the next (a series of tests on one MPI initialisation).
impl<C: Comm + ?Sized> Comm for &mut C {
    fn rank(&self) -> usize {
        (**self).rank()
    }
    fn size(&self) -> usize {
        (**self).size()
    }
    fn exchange(&mut self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        (**self).exchange(send)
    }
    fn all_gather(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        (**self).all_gather(mine)
    }
    fn all_gather_same_len(&mut self, mine: Vec<u8>) -> Vec<Vec<u8>> {
        (**self).all_gather_same_len(mine)
    }
    fn exchange_with_any_len(
        &mut self,
        send: Vec<(usize, Vec<u8>)>,
        recv: &[usize],
    ) -> Vec<Vec<u8>> {
        (**self).exchange_with_any_len(send, recv)
    }
    fn post_any_len(&mut self, send: Vec<(usize, Vec<u8>)>) -> Posted {
        (**self).post_any_len(send)
    }
    fn complete_posted(&mut self, posted: Posted, recv: &[usize]) -> Vec<Vec<u8>> {
        (**self).complete_posted(posted, recv)
    }
    fn post_with_header(&mut self, send: Vec<(usize, Vec<u8>)>, header: Vec<u8>) -> Posted {
        (**self).post_with_header(send, header)
    }
    fn complete_header(&mut self, posted: &mut Posted) -> Vec<Vec<u8>> {
        (**self).complete_header(posted)
    }
}

/// One rank: an exchange hands back what it was given.
#[derive(Debug, Default)]
pub struct SingleRank;

impl Comm for SingleRank {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn exchange(&mut self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        send
    }
}

/// Ranks as threads of one process, through a shared mailbox: each exchange fills
/// this rank's row, waits for every rank, takes this rank's column and waits again
/// (so no rank refills a slot another has not emptied).
pub struct ThreadComm {
    rank: usize,
    shared: Arc<Mailbox>,
}

struct Mailbox {
    /// `slots[from][to]`.
    slots: Mutex<Vec<Vec<Vec<u8>>>>,
    barrier: Barrier,
}

impl ThreadComm {
    /// `size` connected ranks, one per thread that will run one of them.
    pub fn group(size: usize) -> Vec<ThreadComm> {
        let shared = Arc::new(Mailbox {
            slots: Mutex::new(vec![vec![Vec::new(); size]; size]),
            barrier: Barrier::new(size),
        });
        (0..size)
            .map(|rank| ThreadComm {
                rank,
                shared: shared.clone(),
            })
            .collect()
    }
}

impl Comm for ThreadComm {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.shared.barrier_size()
    }
    fn exchange(&mut self, send: Vec<Vec<u8>>) -> Vec<Vec<u8>> {
        assert_eq!(send.len(), self.size(), "one buffer per rank");
        {
            let mut s = self.shared.slots.lock().unwrap();
            for (to, buf) in send.into_iter().enumerate() {
                s[self.rank][to] = buf;
            }
        }
        self.shared.barrier.wait();
        let got = {
            let mut s = self.shared.slots.lock().unwrap();
            (0..s.len())
                .map(|from| std::mem::take(&mut s[from][self.rank]))
                .collect()
        };
        self.shared.barrier.wait();
        got
    }
}

impl Mailbox {
    fn barrier_size(&self) -> usize {
        self.slots.lock().unwrap().len()
    }
}

/// Little-endian packing of the per-step messages (no framing beyond what the reader
/// knows to expect).
#[derive(Default)]
pub(crate) struct Writer(pub(crate) Vec<u8>);

impl Writer {
    pub(crate) fn u8(&mut self, x: u8) {
        self.0.push(x);
    }
    pub(crate) fn u32(&mut self, x: u32) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub(crate) fn f64(&mut self, x: f64) {
        self.0.extend_from_slice(&x.to_le_bytes());
    }
    pub(crate) fn f64s(&mut self, xs: &[f64]) {
        for &x in xs {
            self.f64(x);
        }
    }
}

/// Reads what a [`Writer`] wrote, in the same order.
pub(crate) struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Reader { buf, at: 0 }
    }
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let b: [u8; N] = self.buf[self.at..self.at + N].try_into().unwrap();
        self.at += N;
        b
    }
    pub(crate) fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    pub(crate) fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    pub(crate) fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }
    pub(crate) fn done(&self) -> bool {
        self.at == self.buf.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_exchange_what_each_sent_each() {
        let n = 3;
        let got: Vec<Vec<Vec<u8>>> = std::thread::scope(|s| {
            let hs: Vec<_> = ThreadComm::group(n)
                .into_iter()
                .map(|mut c| {
                    s.spawn(move || {
                        let mut last = Vec::new();
                        for round in 0..50u8 {
                            let me = c.rank() as u8;
                            let send = (0..n as u8).map(|to| vec![me, to, round]).collect();
                            last = c.exchange(send);
                            for (from, b) in last.iter().enumerate() {
                                assert_eq!(b, &vec![from as u8, me, round]);
                            }
                        }
                        last
                    })
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(got.len(), n);
    }

    /// A ring: each rank sends to the next and hears from the one before only, in
    /// the order its `recv` names them.
    #[test]
    fn threads_exchange_with_a_few_ranks() {
        let n = 4;
        std::thread::scope(|s| {
            for mut c in ThreadComm::group(n) {
                s.spawn(move || {
                    let me = c.rank();
                    for round in 0..20u8 {
                        let next = (me + 1) % n;
                        let prev = (me + n - 1) % n;
                        let send = vec![(next, vec![me as u8, round, 7])];
                        let got = c.exchange_with_any_len(send, &[prev]);
                        assert_eq!(got, vec![vec![prev as u8, round, 7]]);
                        // Lengths the receiver does not know: round-dependent.
                        let send = vec![(next, vec![me as u8; 1 + (round as usize + me) % 5])];
                        let got = c.exchange_with_any_len(send, &[prev]);
                        assert_eq!(got, vec![vec![prev as u8; 1 + (round as usize + prev) % 5]]);
                        let all = c.all_gather_same_len(vec![me as u8, round]);
                        let want: Vec<Vec<u8>> = (0..n as u8).map(|r| vec![r, round]).collect();
                        assert_eq!(all, want);
                    }
                });
            }
        });
    }
}
