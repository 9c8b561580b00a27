//! The few collective operations distributed rendering needs, behind one trait: sums and extremes
//! of small `f64` vectors over all ranks, and a point-to-point exchange of `f32` buffers (image
//! pieces). [`ThreadRanks`] runs the ranks as threads of one process — what the tests and the
//! single-process check use; `MpiRanks` ([`super::mpi_ranks`], feature `mpi`) runs them as MPI
//! processes.

use std::sync::mpsc::{channel, Receiver, Sender};

/// How [`Communicator::all_reduce`] combines the ranks' values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduce {
    Sum,
    Min,
    Max,
}

impl Reduce {
    fn apply(self, a: f64, b: f64) -> f64 {
        match self {
            Reduce::Sum => a + b,
            Reduce::Min => a.min(b),
            Reduce::Max => a.max(b),
        }
    }
}

/// One rank's view of the group of ranks. Every rank makes the same sequence of calls.
pub trait Communicator {
    fn rank(&self) -> usize;
    fn size(&self) -> usize;
    /// Replaces `values` on every rank by their element-wise combination over all ranks.
    fn all_reduce(&self, values: &mut [f64], op: Reduce);
    /// Sends each buffer to its rank and returns one buffer from each rank of `from`, in that order.
    /// Sends do not wait for the matching receives, so a group may exchange with each other at once.
    fn exchange(&self, send: Vec<(usize, Vec<f32>)>, from: &[usize]) -> Vec<Vec<f32>>;
}

enum Message {
    Values(Vec<f64>),
    Pixels(Vec<f32>),
}

/// One rank of a group run as threads of this process, over channels (one per ordered pair of
/// ranks, so each pair's messages arrive in the order sent, as MPI's do).
pub struct ThreadRanks {
    rank: usize,
    size: usize,
    to: Vec<Sender<Message>>,
    from: Vec<Receiver<Message>>,
}

impl ThreadRanks {
    /// The `n` ranks of a new group; give each to its own thread.
    pub fn group(n: usize) -> Vec<ThreadRanks> {
        let mut senders: Vec<Vec<Option<Sender<Message>>>> = (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        let mut receivers: Vec<Vec<Option<Receiver<Message>>>> =
            (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        for a in 0..n {
            for b in 0..n {
                let (tx, rx) = channel();
                senders[a][b] = Some(tx);
                receivers[b][a] = Some(rx);
            }
        }
        senders
            .into_iter()
            .zip(receivers)
            .enumerate()
            .map(|(rank, (to, from))| ThreadRanks {
                rank,
                size: n,
                to: to.into_iter().map(|s| s.expect("every pair has a channel")).collect(),
                from: from.into_iter().map(|r| r.expect("every pair has a channel")).collect(),
            })
            .collect()
    }

    fn send(&self, to: usize, m: Message) {
        // A closed channel means that rank's thread ended early (it failed): its own error reports it.
        let _ = self.to[to].send(m);
    }

    fn receive(&self, from: usize) -> Message {
        self.from[from].recv().unwrap_or_else(|_| panic!("rank {from} stopped before sending to rank {}", self.rank))
    }
}

impl Communicator for ThreadRanks {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.size
    }

    fn all_reduce(&self, values: &mut [f64], op: Reduce) {
        // Gathered at rank 0 and combined in rank order, so every rank gets the same bits.
        if self.rank == 0 {
            for r in 1..self.size {
                let Message::Values(v) = self.receive(r) else { panic!("rank {r}: pixels where values were due") };
                for (a, b) in values.iter_mut().zip(v) {
                    *a = op.apply(*a, b);
                }
            }
            for r in 1..self.size {
                self.send(r, Message::Values(values.to_vec()));
            }
        } else {
            self.send(0, Message::Values(values.to_vec()));
            let Message::Values(v) = self.receive(0) else { panic!("rank 0: pixels where values were due") };
            values.copy_from_slice(&v);
        }
    }

    fn exchange(&self, send: Vec<(usize, Vec<f32>)>, from: &[usize]) -> Vec<Vec<f32>> {
        for (to, v) in send {
            self.send(to, Message::Pixels(v));
        }
        from.iter()
            .map(|&r| match self.receive(r) {
                Message::Pixels(v) => v,
                Message::Values(_) => panic!("rank {r}: values where pixels were due"),
            })
            .collect()
    }
}

/// Runs `work` on `n` ranks as threads and returns each rank's result, rank 0 first.
pub fn run_threads<T: Send>(n: usize, work: impl Fn(&ThreadRanks) -> T + Sync) -> Vec<T> {
    let ranks = ThreadRanks::group(n);
    std::thread::scope(|s| {
        // Each thread owns its rank: one that stops early drops its channels, so the others stop
        // waiting for it instead of hanging.
        let work = &work;
        let handles: Vec<_> = ranks.into_iter().map(|c| s.spawn(move || work(&c))).collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))).collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reductions_and_exchanges_reach_every_rank() {
        let out = run_threads(3, |c| {
            let mut v = [c.rank() as f64, -(c.rank() as f64)];
            c.all_reduce(&mut v, Reduce::Sum);
            let mut m = [c.rank() as f64];
            c.all_reduce(&mut m, Reduce::Max);
            let others: Vec<usize> = (0..3).filter(|&r| r != c.rank()).collect();
            let got = c.exchange(others.iter().map(|&r| (r, vec![(10 * c.rank() + r) as f32])).collect(), &others);
            (v, m[0], got)
        });
        for (r, (v, m, got)) in out.into_iter().enumerate() {
            assert_eq!(v, [3.0, -3.0]);
            assert_eq!(m, 2.0);
            let others: Vec<usize> = (0..3).filter(|&o| o != r).collect();
            assert_eq!(got, others.iter().map(|&o| vec![(10 * o + r) as f32]).collect::<Vec<_>>());
        }
    }
}
