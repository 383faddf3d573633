//! The communication layer: one trait, two backends with the same tests — in-process ranks
//! (threads and channels, the default that needs no MPI installation) and MPI (feature
//! `mpi`, launched with `mpirun`/`srun`).
//!
//! Point-to-point traffic is one call per exchange: post every outgoing message, then
//! receive the expected ones in order. Collectives are deterministic: the maximum is exact,
//! and the sum adds rank contributions in rank order on rank 0, so a sum does not depend on
//! the backend or on message timing.

use thiserror::Error;

/// Message tag: which stage and field a message belongs to. MPI guarantees tags up to
/// 32767; users of [`Comm`] keep below [`GATHER`].
pub type Tag = u16;

/// Tags the collectives use.
pub const GATHER: Tag = 32000;
pub const BROADCAST: Tag = 32001;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum CommError {
    #[error("rank {rank}: expected tag {expected} from rank {from}, got {got}")]
    Protocol { rank: usize, from: usize, expected: Tag, got: Tag },
    #[error("rank {rank}: rank {peer} is gone (its thread or process ended)")]
    Disconnected { rank: usize, peer: usize },
    #[error("rank {rank}: {message}")]
    Other { rank: usize, message: String },
}

/// Messages and bytes sent, and the time spent blocked receiving, counted since the last
/// [`Comm::take_stats`]. The blocked time is what a rank waited for others (a neighbour's
/// halo, a collective's slowest rank): the load balancer subtracts it from the step's time.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CommStats {
    pub messages: u64,
    pub bytes: u64,
    /// Nanoseconds blocked in receives and completions.
    pub wait_ns: u64,
    /// CPU nanoseconds the waiting thread spent in them (an MPI receive polls, a channel
    /// sleeps): not work, for the balancer's CPU measure.
    pub wait_cpu_ns: u64,
    /// The messages and bytes above by destination rank (`sent_to[r]`; ranks past the end
    /// were sent nothing). Collectives count as the point-to-point messages they are made of.
    #[serde(default)]
    pub sent_to: Vec<PeerTraffic>,
}

/// What one rank sent to one peer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct PeerTraffic {
    pub messages: u64,
    pub bytes: u64,
}

impl CommStats {
    /// Adds `other`'s counts to these.
    pub fn add(&mut self, other: &CommStats) {
        self.messages += other.messages;
        self.bytes += other.bytes;
        self.wait_ns += other.wait_ns;
        self.wait_cpu_ns += other.wait_cpu_ns;
        if self.sent_to.len() < other.sent_to.len() {
            self.sent_to.resize(other.sent_to.len(), PeerTraffic::default());
        }
        for (a, b) in self.sent_to.iter_mut().zip(&other.sent_to) {
            a.messages += b.messages;
            a.bytes += b.bytes;
        }
    }

    /// Accounts one message of `bytes` bytes sent to rank `to`.
    pub(crate) fn sent(&mut self, to: usize, bytes: usize) {
        self.messages += 1;
        self.bytes += bytes as u64;
        if self.sent_to.len() <= to {
            self.sent_to.resize(to + 1, PeerTraffic::default());
        }
        self.sent_to[to].messages += 1;
        self.sent_to[to].bytes += bytes as u64;
    }

    /// Accounts a wait that began at `start` (wall) and `cpu_start` (this thread's CPU clock).
    pub(crate) fn waited(&mut self, start: std::time::Instant, cpu_start: f64) {
        self.wait_ns += ns_since(start);
        let cpu = (crate::pool::thread_cpu_seconds() - cpu_start).max(0.0);
        self.wait_cpu_ns += (cpu * 1e9) as u64;
    }

    /// The blocked time [s].
    pub fn wait_seconds(&self) -> f64 {
        self.wait_ns as f64 * 1e-9
    }

    /// The CPU time spent blocked [s].
    pub fn wait_cpu_seconds(&self) -> f64 {
        self.wait_cpu_ns as f64 * 1e-9
    }
}

/// Nanoseconds since `start`, for [`CommStats::wait_ns`].
pub(crate) fn ns_since(start: std::time::Instant) -> u64 {
    u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX)
}

/// A message to send: destination rank, tag, payload.
pub type Outgoing = (usize, Tag, Vec<u8>);

/// Not `Send`: MPI is funnelled through the thread that initialised it.
pub trait Comm {
    fn rank(&self) -> usize;
    fn size(&self) -> usize;
    /// `"in-process"` or `"mpi"`.
    fn backend(&self) -> &'static str;

    /// Posts every message of `outgoing` (non-blocking), then receives one message from
    /// each `(from, tag)` of `expected`, returned in that order, and completes the sends.
    fn exchange(&mut self, outgoing: Vec<Outgoing>, expected: &[(usize, Tag)]) -> Result<Vec<Vec<u8>>, CommError>;

    /// Rank 0 receives every rank's `data` in rank order; the others get `None`.
    fn gather(&mut self, data: Vec<u8>) -> Result<Option<Vec<Vec<u8>>>, CommError>;

    /// Every rank gets rank 0's `data`.
    fn broadcast(&mut self, data: Vec<u8>) -> Result<Vec<u8>, CommError>;

    /// Counts since the last call, then reset.
    fn take_stats(&mut self) -> CommStats;

    /// Counts since the last [`Self::take_stats`], without resetting them (to measure a
    /// part of the traffic, e.g. the waits of one exchange, while the owner takes the whole).
    fn stats(&self) -> &CommStats;

    /// Element-wise maximum over ranks.
    fn max(&mut self, values: &mut [f64]) -> Result<(), CommError> {
        self.reduce(values, f64::max)
    }

    /// Element-wise sum over ranks, added in rank order.
    fn sum(&mut self, values: &mut [f64]) -> Result<(), CommError> {
        self.reduce(values, |a, b| a + b)
    }

    /// Reduction in rank order on rank 0, broadcast back.
    fn reduce(&mut self, values: &mut [f64], op: fn(f64, f64) -> f64) -> Result<(), CommError> {
        if self.size() == 1 {
            return Ok(());
        }
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let gathered = self.gather(bytes)?;
        let result = match gathered {
            Some(parts) => {
                let mut acc: Vec<f64> = decode_f64(&parts[0]);
                for part in &parts[1..] {
                    for (a, b) in acc.iter_mut().zip(decode_f64(part)) {
                        *a = op(*a, b);
                    }
                }
                acc.iter().flat_map(|v| v.to_le_bytes()).collect()
            }
            None => Vec::new(),
        };
        let back = decode_f64(&self.broadcast(result)?);
        if back.len() != values.len() {
            return Err(CommError::Other { rank: self.rank(), message: "reduction of mismatched lengths".into() });
        }
        values.copy_from_slice(&back);
        Ok(())
    }

    fn barrier(&mut self) -> Result<(), CommError> {
        self.max(&mut [0.0])
    }
}

fn decode_f64(b: &[u8]) -> Vec<f64> {
    b.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect()
}
