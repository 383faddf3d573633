//! The network figures the cost model needs, measured by the harness itself: a ping-pong
//! between ranks 0 and 1 through [`Comm::exchange`] (the call the halo exchange makes), on
//! whichever backend the process runs (in-process channels, or MPI under `mpirun`), and the
//! cost of packing particles into message bytes and back.
//!
//! Latency is half the median round trip of an 8-byte message. Over the larger messages
//! the one-way time is fitted as t = latency + size / bandwidth (least squares), so the
//! bandwidth is that of the transfer alone. The in-process backend moves a buffer through a
//! channel without copying it: its fitted slope is ~0 and the bandwidth is reported as
//! `None` (unlimited), the cost of its halo bytes then being the packing alone.
//!
//! Packing is what every halo and migration message costs on both ends whatever the
//! network: [`Particles::pack`] then [`Particles::unpack_append`] of a block of
//! particles, timed per byte of the packed message.

use crate::driver::{RankJob, RunError, on_ranks};
use eisph_physics::vector::Vector;
use eisph_physics::{Kind, Particle, Particles};
use eisph_runtime::{Comm, CommError, Tag};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Tag of the ping-pong's messages.
const PING: Tag = 7000;

/// Message sizes measured by default [bytes]: the latency's 8 bytes, then halo-sized
/// messages up to 16 MiB.
pub const DEFAULT_SIZES: [usize; 6] = [8, 4096, 65536, 1 << 20, 4 << 20, 16 << 20];

/// What [`measure`] found.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PingPong {
    /// `"in-process"` or `"mpi"`.
    pub backend: String,
    /// One-way time of an 8-byte message [s].
    pub latency_s: f64,
    /// Transfer rate of large messages [bytes/s]; `None` when the fitted slope is not
    /// positive (in-process: buffers move without a copy).
    pub bandwidth_bytes_per_s: Option<f64>,
    /// Packing and unpacking a particle message, per byte of it [s/byte].
    pub pack_s_per_byte: f64,
    /// Each size and its median one-way time [bytes, s].
    pub one_way: Vec<(usize, f64)>,
    pub repeats: usize,
}

/// The ping-pong as a job on every rank of a world of at least two.
struct Job {
    sizes: Vec<usize>,
    repeats: usize,
}

impl RankJob for Job {
    type Output = PingPong;
    type Error = RunError;

    fn run<C: Comm>(&self, comm: &mut C) -> Result<Option<PingPong>, RunError> {
        measure(comm, &self.sizes, self.repeats).map_err(RunError::from)
    }
}

/// Measures on two in-process ranks, or on the MPI world when launched by `mpirun` (ranks
/// beyond the first two only wait); the figures on rank 0 (`None` on the other MPI ranks).
pub fn run(sizes: &[usize], repeats: usize) -> Result<Option<PingPong>, RunError> {
    on_ranks(Some(2), &Job { sizes: sizes.to_vec(), repeats: repeats.max(1) })
}

/// The ping-pong on `comm` (collective: every rank calls it); rank 0 gets the figures.
pub fn measure<C: Comm + ?Sized>(comm: &mut C, sizes: &[usize], repeats: usize) -> Result<Option<PingPong>, CommError> {
    let rank = comm.rank();
    if comm.size() < 2 {
        return Err(CommError::Other { rank, message: "the ping-pong needs two ranks".into() });
    }
    let mut one_way = Vec::with_capacity(sizes.len());
    for &size in sizes {
        let mut buf = if rank == 0 { vec![0u8; size.max(1)] } else { Vec::new() };
        // one untimed round trip to set the channel or the MPI protocol up
        let mut times = Vec::with_capacity(repeats);
        for k in 0..=repeats {
            let start = Instant::now();
            match rank {
                0 => {
                    comm.exchange(vec![(1, PING, buf)], &[])?;
                    buf = take_one(comm.exchange(Vec::new(), &[(1, PING)])?, rank)?;
                }
                1 => {
                    let got = take_one(comm.exchange(Vec::new(), &[(0, PING)])?, rank)?;
                    comm.exchange(vec![(0, PING, got)], &[])?;
                }
                _ => {}
            }
            if k > 0 {
                times.push(start.elapsed().as_secs_f64() / 2.0);
            }
        }
        one_way.push((size, median(&mut times)));
    }
    comm.take_stats();
    comm.barrier()?;
    if rank != 0 {
        return Ok(None);
    }
    let latency_s = one_way.iter().min_by_key(|(s, _)| *s).map_or(0.0, |p| p.1);
    let large: Vec<(f64, f64)> = one_way.iter().filter(|(s, _)| *s >= 4096).map(|&(s, t)| (s as f64, t)).collect();
    let slope = least_squares_slope(&large);
    Ok(Some(PingPong {
        backend: comm.backend().to_string(),
        latency_s,
        bandwidth_bytes_per_s: slope.filter(|s| *s > 0.0).map(|s| 1.0 / s),
        pack_s_per_byte: pack_cost(repeats),
        one_way,
        repeats,
    }))
}

fn take_one(mut v: Vec<Vec<u8>>, rank: usize) -> Result<Vec<u8>, CommError> {
    v.pop().ok_or_else(|| CommError::Other { rank, message: "ping-pong: no message".into() })
}

/// Median of `v` (sorted in place); 0 for none.
pub fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// Slope of the least-squares line through `pts` (`None` for fewer than two distinct x).
pub fn least_squares_slope(pts: &[(f64, f64)]) -> Option<f64> {
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (pts.len() >= 2 && sxx > 0.0).then(|| sxy / sxx)
}

/// Packing then unpacking 3-D particles, median over `repeats` of a 20 000-particle block,
/// per byte of the packed message [s/byte].
pub fn pack_cost(repeats: usize) -> f64 {
    const N: usize = 20_000;
    let mut ps = Particles::<3>::with_capacity(N);
    for i in 0..N {
        let x = i as f64 * 1e-3;
        ps.push(Particle {
            id: i as u64,
            kind: Kind::Fluid,
            pos: Vector([x, 0.5 * x, 0.25 * x]),
            vel: Vector([0.1, 0.0, -0.1]),
            rho: 1000.0,
            p: x,
            parent: i as u64,
        });
    }
    let indices: Vec<u32> = (0..N as u32).collect();
    let mut bytes = Vec::with_capacity(N * Particles::<3>::PACKED_SIZE);
    let mut back = Particles::<3>::with_capacity(N);
    let mut times = Vec::with_capacity(repeats.max(1));
    for _ in 0..repeats.max(1) {
        bytes.clear();
        back.clear();
        let start = Instant::now();
        ps.pack(&indices, &mut bytes);
        let unpacked = back.unpack_append(&bytes).map(|_| ());
        times.push(start.elapsed().as_secs_f64());
        debug_assert!(unpacked.is_ok() && back.len() == N);
    }
    median(&mut times) / (N * Particles::<3>::PACKED_SIZE) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ping_pong_on_two_in_process_ranks_reports_every_size() {
        let p = run(&[8, 1 << 16, 1 << 20], 3).expect("ping-pong").expect("rank 0");
        assert_eq!(p.backend, "in-process");
        assert_eq!(p.one_way.iter().map(|s| s.0).collect::<Vec<_>>(), vec![8, 1 << 16, 1 << 20]);
        assert!(p.latency_s > 0.0 && p.latency_s < 1.0, "{p:?}");
        assert!(p.pack_s_per_byte > 0.0 && p.pack_s_per_byte < 1e-6, "{p:?}");
    }

    #[test]
    fn one_rank_is_refused() {
        let r = eisph_runtime::run_ranks(1, |mut c| measure(&mut c, &[8], 1));
        assert!(matches!(r[0], Err(CommError::Other { .. })));
    }

    #[test]
    fn slope_and_median() {
        assert_eq!(least_squares_slope(&[(1.0, 3.0), (2.0, 5.0), (4.0, 9.0)]), Some(2.0));
        assert_eq!(least_squares_slope(&[(1.0, 3.0)]), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
