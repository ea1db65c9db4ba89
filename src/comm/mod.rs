//! Message passing between the ranks of a distributed run: the few
//! operations the z-slab LES needs (docs/distributed.md), behind one trait so
//! that the same decomposition code runs on one rank ([`Solo`]), on ranks
//! that are threads of one process ([`Threads`], which the tests and a
//! shared-memory run use, with no MPI installed) and on MPI ranks
//! (`mpi::World`, with the `mpi` cargo feature: rsmpi over Open MPI).
//!
//! Every operation is collective over a fixed partner pattern and moves
//! `f64`s; complex spectra travel as (re, im) pairs ([`as_reals`]). Nothing
//! is summed in transit, so what a rank receives is bit for bit what was
//! sent, whatever the transport; a reduction is formed by gathering and then
//! summing in rank order ([`Comm::all_gather`]), so it too is the same on
//! every transport.

#[cfg(feature = "mpi")]
pub mod mpi;

use rustfft::num_complex::Complex64;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Mutex;

/// The operations of a group of `size()` ranks, seen from rank `rank()`.
pub trait Comm {
    /// This rank, 0 ≤ rank < size.
    fn rank(&self) -> usize;
    /// The number of ranks.
    fn size(&self) -> usize;
    /// Personalised all-to-all. `send` holds, in rank order, `send_counts[q]`
    /// values for each rank q; on return `recv` holds, in rank order,
    /// `recv_counts[q]` values from each rank q. The counts must agree in
    /// pairs (what p sends q is what q expects from p).
    fn all_to_all_v(
        &self,
        send: &[f64],
        send_counts: &[usize],
        recv: &mut [f64],
        recv_counts: &[usize],
    );
    /// One step of a chain: send `send` to `dest` and fill `recv` from
    /// `source` (`None` at an end of the chain: nothing sent or received).
    /// Every rank of the group calls it together.
    fn shift(&self, dest: Option<usize>, send: &[f64], source: Option<usize>, recv: &mut [f64]);
    /// Every rank's `values` (the same length on each), concatenated in rank
    /// order, into `out` (`size()` times as long), on every rank.
    fn all_gather_into(&self, values: &[f64], out: &mut [f64]);
    /// [`Comm::all_gather_into`] into a new vector.
    fn all_gather(&self, values: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; values.len() * self.size()];
        self.all_gather_into(values, &mut out);
        out
    }
}

/// Sum `values` over the ranks of `comm`, element by element, in rank
/// order (rank 0's, plus rank 1's, ...), on every rank: the same bits on
/// every rank and transport. A rank that holds nothing of a quantity sends
/// 0, and x + 0 is x exactly, so a sum that one rank alone contributes to
/// is that rank's value unchanged.
pub fn sum_in_rank_order(comm: &dyn Comm, values: &mut [f64]) {
    let n = values.len();
    if comm.size() == 1 || n == 0 {
        return;
    }
    let all = comm.all_gather(values);
    for (k, v) in values.iter_mut().enumerate() {
        *v = (0..comm.size()).fold(0.0, |acc, q| acc + all[q * n + k]);
    }
}

/// The largest of every rank's `x`, on every rank (a NaN anywhere gives NaN,
/// so a rank's failed check is not hidden by another's).
pub fn max_over_ranks(comm: &dyn Comm, x: f64) -> f64 {
    if comm.size() == 1 {
        return x;
    }
    comm.all_gather(&[x])
        .into_iter()
        .fold(f64::NEG_INFINITY, |m, y| {
            if m.is_nan() || y.is_nan() {
                f64::NAN
            } else {
                m.max(y)
            }
        })
}

/// A rank's endpoint kept in a value that other threads may see (a flow
/// split over ranks, which the grain engine shares with rayon's workers):
/// the endpoint is handed out only on the thread that wrapped it, so one
/// that is not thread-safe (an MPI communicator, used from one thread, as
/// MPI_THREAD_SINGLE asks) is never used from two.
pub struct RankEndpoint<'c> {
    comm: &'c dyn Comm,
    thread: std::thread::ThreadId,
}

// SAFETY: the only access to `comm` is `get`, which checks that it runs on
// the thread that made the value; other threads can hold a shared reference
// but cannot reach the endpoint through it.
unsafe impl Sync for RankEndpoint<'_> {}

impl<'c> RankEndpoint<'c> {
    /// Wrap `comm` for use on this thread.
    pub fn new(comm: &'c dyn Comm) -> RankEndpoint<'c> {
        RankEndpoint {
            comm,
            thread: std::thread::current().id(),
        }
    }

    /// The endpoint. Panics off the thread that made it (a bug in the
    /// caller: collective operations belong to the rank's own thread).
    pub fn get(&self) -> &'c dyn Comm {
        assert_eq!(
            std::thread::current().id(),
            self.thread,
            "a rank's endpoint used off the rank's own thread"
        );
        self.comm
    }
}

/// A complex slice as its (re, im) reals, for sending.
pub fn as_reals(c: &[Complex64]) -> &[f64] {
    // SAFETY: Complex64 is #[repr(C)] { re: f64, im: f64 }, so a slice of n
    // of them is 2n contiguous, aligned f64s.
    unsafe { std::slice::from_raw_parts(c.as_ptr().cast::<f64>(), 2 * c.len()) }
}

/// A mutable complex slice as its (re, im) reals, for receiving.
pub fn as_reals_mut(c: &mut [Complex64]) -> &mut [f64] {
    // SAFETY: as in `as_reals`; the borrow is exclusive.
    unsafe { std::slice::from_raw_parts_mut(c.as_mut_ptr().cast::<f64>(), 2 * c.len()) }
}

/// One rank alone: every operation is a copy.
#[derive(Debug, Clone, Copy, Default)]
pub struct Solo;

impl Comm for Solo {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn all_to_all_v(&self, send: &[f64], sc: &[usize], recv: &mut [f64], rc: &[usize]) {
        assert_eq!((sc, rc), (&[send.len()][..], &[recv.len()][..]));
        recv.copy_from_slice(send);
    }
    fn shift(&self, dest: Option<usize>, send: &[f64], source: Option<usize>, recv: &mut [f64]) {
        match (dest, source) {
            (None, None) => {}
            (Some(0), Some(0)) => recv.copy_from_slice(send),
            other => panic!("one rank has no partner {other:?}"),
        }
    }
    fn all_gather_into(&self, values: &[f64], out: &mut [f64]) {
        out.copy_from_slice(values);
    }
}

/// How a rank's panic reads when it waited on a rank that had failed.
const STOPPED: &str = "stopped before sending";

/// Ranks that are threads of one process, joined by channels: the
/// decomposition without MPI. [`Threads::run`] starts them.
pub struct Threads {
    rank: usize,
    size: usize,
    /// `to[q]` sends to rank q; `from[q]` receives from rank q (one channel
    /// per ordered pair keeps each pair's messages in order).
    to: Vec<Sender<Vec<f64>>>,
    from: Vec<Mutex<Receiver<Vec<f64>>>>,
}

impl Threads {
    /// Run `body` on `ranks` threads, each with its endpoint, and return
    /// what each returned, in rank order. A panic on any rank is raised
    /// here once all have stopped.
    pub fn run<T: Send>(ranks: usize, body: impl Fn(&Threads) -> T + Sync) -> Vec<T> {
        assert!(ranks > 0, "at least one rank");
        // channels[p][q]: p → q.
        let mut senders: Vec<Vec<Option<Sender<Vec<f64>>>>> = Vec::new();
        let mut receivers: Vec<Vec<Option<Receiver<Vec<f64>>>>> = (0..ranks)
            .map(|_| (0..ranks).map(|_| None).collect())
            .collect();
        for p in 0..ranks {
            let mut row = Vec::new();
            for receivers_of_q in receivers.iter_mut() {
                let (tx, rx) = channel();
                row.push(Some(tx));
                receivers_of_q[p] = Some(rx);
            }
            senders.push(row);
        }
        let endpoints: Vec<Threads> = (0..ranks)
            .map(|p| Threads {
                rank: p,
                size: ranks,
                to: senders[p]
                    .iter_mut()
                    .map(|s| s.take().expect("once"))
                    .collect(),
                from: receivers[p]
                    .iter_mut()
                    .map(|r| Mutex::new(r.take().expect("once")))
                    .collect(),
            })
            .collect();
        let body = &body;
        // Each endpoint moves into its thread, so a rank that panics drops
        // its senders and a rank waiting on it fails instead of hanging.
        let results: Vec<std::thread::Result<T>> = std::thread::scope(|s| {
            let handles: Vec<_> = endpoints
                .into_iter()
                .map(|e| s.spawn(move || body(&e)))
                .collect();
            handles.into_iter().map(|h| h.join()).collect()
        });
        if results.iter().any(|r| r.is_err()) {
            // Raise the first rank's own failure, not a neighbour's "stopped
            // before sending" that it caused.
            let secondary = |p: &Box<dyn std::any::Any + Send>| {
                p.downcast_ref::<String>()
                    .is_some_and(|m| m.contains(STOPPED))
            };
            let mut failures: Vec<_> = results.into_iter().filter_map(|r| r.err()).collect();
            let first = failures.iter().position(|p| !secondary(p)).unwrap_or(0);
            std::panic::resume_unwind(failures.swap_remove(first));
        }
        results.into_iter().map(|r| r.expect("checked")).collect()
    }

    fn send(&self, q: usize, values: &[f64]) {
        // A rank that has stopped (it panicked) drops its receivers; the
        // panic is reported by `run`, so a failed send here is not the story.
        let _ = self.to[q].send(values.to_vec());
    }

    fn receive(&self, q: usize, into: &mut [f64]) {
        let msg = self.from[q]
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .recv()
            .unwrap_or_else(|_| panic!("rank {q} {STOPPED} to rank {}", self.rank));
        assert_eq!(
            msg.len(),
            into.len(),
            "rank {} expected {} values from rank {q}, got {}",
            self.rank,
            into.len(),
            msg.len()
        );
        into.copy_from_slice(&msg);
    }
}

impl Comm for Threads {
    fn rank(&self) -> usize {
        self.rank
    }
    fn size(&self) -> usize {
        self.size
    }
    fn all_to_all_v(&self, send: &[f64], sc: &[usize], recv: &mut [f64], rc: &[usize]) {
        assert_eq!((sc.len(), rc.len()), (self.size, self.size));
        let mut at = 0;
        for (q, &n) in sc.iter().enumerate() {
            self.send(q, &send[at..at + n]);
            at += n;
        }
        let mut at = 0;
        for (q, &n) in rc.iter().enumerate() {
            self.receive(q, &mut recv[at..at + n]);
            at += n;
        }
    }
    fn shift(&self, dest: Option<usize>, send: &[f64], source: Option<usize>, recv: &mut [f64]) {
        if let Some(q) = dest {
            self.send(q, send);
        }
        if let Some(q) = source {
            self.receive(q, recv);
        }
    }
    fn all_gather_into(&self, values: &[f64], out: &mut [f64]) {
        let n = values.len();
        assert_eq!(
            out.len(),
            n * self.size,
            "all_gather_into: out holds size() × values"
        );
        for q in 0..self.size {
            self.send(q, values);
        }
        for q in 0..self.size {
            self.receive(q, &mut out[q * n..(q + 1) * n]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_to_all_delivers_each_block_to_its_rank() {
        // Rank p sends q the values 100 p + q repeated q + 1 times.
        let got = Threads::run(3, |c| {
            let p = c.rank();
            let sc: Vec<usize> = (0..3).map(|q| q + 1).collect();
            let send: Vec<f64> = (0..3)
                .flat_map(|q| std::iter::repeat_n((100 * p + q) as f64, q + 1))
                .collect();
            let rc = vec![p + 1; 3];
            let mut recv = vec![0.0; 3 * (p + 1)];
            c.all_to_all_v(&send, &sc, &mut recv, &rc);
            recv
        });
        for (q, recv) in got.iter().enumerate() {
            let want: Vec<f64> = (0..3)
                .flat_map(|p| std::iter::repeat_n((100 * p + q) as f64, q + 1))
                .collect();
            assert_eq!(recv, &want, "rank {q}");
        }
    }

    #[test]
    fn a_chain_shift_moves_each_value_one_rank_up() {
        let got = Threads::run(4, |c| {
            let p = c.rank();
            let dest = (p + 1 < c.size()).then_some(p + 1);
            let source = p.checked_sub(1);
            let mut recv = [f64::NAN];
            c.shift(dest, &[p as f64], source, &mut recv);
            recv[0]
        });
        assert!(got[0].is_nan());
        assert_eq!(&got[1..], &[0.0, 1.0, 2.0]);
    }

    #[test]
    fn all_gather_is_in_rank_order_on_every_rank() {
        let got = Threads::run(3, |c| c.all_gather(&[c.rank() as f64, 0.5]));
        for g in got {
            assert_eq!(g, vec![0.0, 0.5, 1.0, 0.5, 2.0, 0.5]);
        }
        assert_eq!(Solo.all_gather(&[1.0]), vec![1.0]);
    }

    #[test]
    fn a_rank_that_fails_fails_the_run_instead_of_hanging_its_partners() {
        let got = std::panic::catch_unwind(|| {
            Threads::run(3, |c| {
                if c.rank() == 1 {
                    panic!("rank 1 gives up");
                }
                let mut recv = [0.0];
                // Everyone waits on rank 1, which never sends.
                c.shift(None, &[], Some(1), &mut recv);
            })
        });
        let payload = got.expect_err("the run fails");
        let text = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        assert_eq!(text, "rank 1 gives up", "the failing rank's own message");
    }

    #[test]
    fn complex_values_travel_as_their_reals() {
        let c = [Complex64::new(1.0, -2.0), Complex64::new(3.5, 0.25)];
        assert_eq!(as_reals(&c), &[1.0, -2.0, 3.5, 0.25]);
        let mut d = [Complex64::new(0.0, 0.0); 2];
        as_reals_mut(&mut d).copy_from_slice(as_reals(&c));
        assert_eq!(d, c);
    }
}
