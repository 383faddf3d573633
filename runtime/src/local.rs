//! In-process ranks: each rank is a thread, each ordered pair of ranks a channel.

use crate::comm::{Comm, CommError, CommStats, Outgoing, Tag};
use crate::pool::thread_cpu_seconds;
use crossbeam_channel::{Receiver, Sender, unbounded};

struct Packet {
    tag: Tag,
    data: Vec<u8>,
}

/// One rank of an in-process world.
pub struct LocalComm {
    rank: usize,
    to: Vec<Sender<Packet>>,
    from: Vec<Receiver<Packet>>,
    stats: CommStats,
}

use crate::comm::{BROADCAST, GATHER};

impl LocalComm {
    /// The `n` ranks of a new world, to be moved one per thread.
    pub fn world(n: usize) -> Vec<LocalComm> {
        let mut senders: Vec<Vec<Option<Sender<Packet>>>> = (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        let mut receivers: Vec<Vec<Option<Receiver<Packet>>>> =
            (0..n).map(|_| (0..n).map(|_| None).collect()).collect();
        for a in 0..n {
            for b in 0..n {
                let (tx, rx) = unbounded();
                senders[a][b] = Some(tx);
                receivers[b][a] = Some(rx);
            }
        }
        senders
            .into_iter()
            .zip(receivers)
            .enumerate()
            .map(|(rank, (to, from))| LocalComm {
                rank,
                to: to.into_iter().flatten().collect(),
                from: from.into_iter().flatten().collect(),
                stats: CommStats::default(),
            })
            .collect()
    }

    fn send(&mut self, to: usize, tag: Tag, data: Vec<u8>) -> Result<(), CommError> {
        self.stats.sent(to, data.len());
        self.to[to].send(Packet { tag, data }).map_err(|_| CommError::Disconnected { rank: self.rank, peer: to })
    }

    fn recv(&mut self, from: usize, tag: Tag) -> Result<Vec<u8>, CommError> {
        let (start, cpu) = (std::time::Instant::now(), thread_cpu_seconds());
        let p = self.from[from].recv().map_err(|_| CommError::Disconnected { rank: self.rank, peer: from });
        self.stats.waited(start, cpu);
        let p = p?;
        if p.tag != tag {
            return Err(CommError::Protocol { rank: self.rank, from, expected: tag, got: p.tag });
        }
        Ok(p.data)
    }
}

impl Comm for LocalComm {
    fn rank(&self) -> usize {
        self.rank
    }

    fn size(&self) -> usize {
        self.to.len()
    }

    fn backend(&self) -> &'static str {
        "in-process"
    }

    fn exchange(&mut self, outgoing: Vec<Outgoing>, expected: &[(usize, Tag)]) -> Result<Vec<Vec<u8>>, CommError> {
        for (to, tag, data) in outgoing {
            self.send(to, tag, data)?;
        }
        expected.iter().map(|&(from, tag)| self.recv(from, tag)).collect()
    }

    fn gather(&mut self, data: Vec<u8>) -> Result<Option<Vec<Vec<u8>>>, CommError> {
        if self.rank != 0 {
            self.send(0, GATHER, data)?;
            return Ok(None);
        }
        let mut parts = vec![data];
        for r in 1..self.size() {
            parts.push(self.recv(r, GATHER)?);
        }
        Ok(Some(parts))
    }

    fn broadcast(&mut self, data: Vec<u8>) -> Result<Vec<u8>, CommError> {
        if self.rank == 0 {
            for r in 1..self.size() {
                self.send(r, BROADCAST, data.clone())?;
            }
            Ok(data)
        } else {
            self.recv(0, BROADCAST)
        }
    }

    fn take_stats(&mut self) -> CommStats {
        std::mem::take(&mut self.stats)
    }

    fn stats(&self) -> &CommStats {
        &self.stats
    }
}

/// Runs `rank_main` on `n` in-process ranks, one thread each, and returns their results in
/// rank order. A panic on one rank is re-raised after the others finish or disconnect.
pub fn run_ranks<R: Send>(n: usize, rank_main: impl Fn(LocalComm) -> R + Sync) -> Vec<R> {
    let comms = LocalComm::world(n);
    std::thread::scope(|s| {
        let handles: Vec<_> = comms
            .into_iter()
            .map(|c| {
                let f = &rank_main;
                std::thread::Builder::new()
                    .name(format!("rank-{}", c.rank))
                    .spawn_scoped(s, move || f(c))
                    .expect("spawning a rank thread")
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::comm::PeerTraffic;

    #[test]
    fn ring_exchange_and_collectives() {
        for n in [1, 2, 3, 5] {
            let results = run_ranks(n, |mut c| {
                let (r, size) = (c.rank(), c.size());
                let next = (r + 1) % size;
                let prev = (r + size - 1) % size;
                let got = c.exchange(vec![(next, 7, vec![r as u8; r + 1])], &[(prev, 7)]).unwrap();
                assert_eq!(got, vec![vec![prev as u8; prev + 1]]);
                let ring = c.stats().clone();
                assert_eq!((ring.messages, ring.bytes), (1, r as u64 + 1));
                assert_eq!(ring.sent_to.get(next), Some(&PeerTraffic { messages: 1, bytes: r as u64 + 1 }));
                let mut v = [r as f64, -(r as f64)];
                c.max(&mut v).unwrap();
                assert_eq!(v, [(size - 1) as f64, 0.0]);
                let mut s = [0.1 * r as f64];
                c.sum(&mut s).unwrap();
                let want = (0..size).fold(0.0, |a, k| a + 0.1 * k as f64);
                assert_eq!(s[0].to_bits(), want.to_bits(), "rank-order sum");
                c.barrier().unwrap();
                c.take_stats()
            });
            assert_eq!(results.len(), n);
            for (r, s) in results.iter().enumerate() {
                let by_peer = s.sent_to.iter().fold((0, 0), |(m, b), p| (m + p.messages, b + p.bytes));
                assert_eq!(by_peer, (s.messages, s.bytes), "rank {r}: the peers' counts are the totals");
                // the ring's message, and the reductions: rank 0 broadcasts to every other
                // rank, the others gather to rank 0
                let mut want: Vec<usize> = if r == 0 { (1..n).collect() } else { vec![0] };
                want.push((r + 1) % n);
                want.sort();
                want.dedup();
                let peers: Vec<usize> = (0..s.sent_to.len()).filter(|&q| s.sent_to[q].messages > 0).collect();
                assert_eq!(peers, want, "rank {r} of {n}");
            }
        }
    }

    #[test]
    fn wrong_tag_is_a_protocol_error() {
        let results = run_ranks(2, |mut c| {
            if c.rank() == 0 {
                c.exchange(vec![(1, 1, vec![0])], &[]).map(|_| ())
            } else {
                c.exchange(vec![], &[(0, 2)]).map(|_| ())
            }
        });
        assert_eq!(results[1], Err(CommError::Protocol { rank: 1, from: 0, expected: 2, got: 1 }));
    }
}
