//! Worker pools: one rayon pool per rank, its size by default the cores of the rank's cpuset,
//! its threads pinned to those cores with hwloc (feature `hwloc`).

use rayon::{ThreadPool, ThreadPoolBuildError, ThreadPoolBuilder};
use std::time::Instant;

/// CPU time the calling thread has run [s] (`CLOCK_THREAD_CPUTIME_ID`): unlike wall time
/// it does not grow while the OS runs another rank's thread on the core, which is what
/// makes it the load balancer's measure on shared and oversubscribed nodes. Where the clock
/// is missing, wall time since the first call.
pub fn thread_cpu_seconds() -> f64 {
    #[cfg(unix)]
    {
        let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `ts` is a valid, writable timespec; the call only writes it.
        if unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) } == 0 {
            return ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9;
        }
    }
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// The CPU time of every worker of `pool` [s], summed (each worker reads its own clock).
pub fn pool_cpu_seconds(pool: &ThreadPool) -> f64 {
    pool.broadcast(|_| thread_cpu_seconds()).iter().sum()
}

/// Runs `f` on `pool` when `parallel` (without a pool: on the calling thread, whose
/// parallel iterators then use the global rayon pool), or on the calling thread when not;
/// `f` gets the flag, to take its parallel or its serial loop.
pub fn on_pool<R: Send>((pool, parallel): (Option<&ThreadPool>, bool), f: impl FnOnce(bool) -> R + Send) -> R {
    match pool {
        Some(p) if parallel => p.install(|| f(true)),
        _ => f(parallel),
    }
}

/// Cores this process may run on (its affinity mask), at least 1.
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1)
}

/// How worker threads are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pinning {
    /// Leave placement to the OS.
    None,
    /// Bind worker `i` to the `offset + i`-th core of the process's cpuset (hwloc).
    Cores { offset: usize },
}

/// A pool of `threads` workers named `rank R worker I`.
pub fn worker_pool(rank: usize, threads: usize, pinning: Pinning) -> Result<ThreadPool, ThreadPoolBuildError> {
    let builder =
        ThreadPoolBuilder::new().num_threads(threads.max(1)).thread_name(move |i| format!("rank {rank} worker {i}"));
    match pinning {
        Pinning::None => builder.build(),
        Pinning::Cores { offset } => builder.start_handler(move |i| pin_current_thread(offset + i)).build(),
    }
}

/// Binds the calling thread to the `index`-th core of the process's cpuset (modulo the
/// number of cores); a no-op without the `hwloc` feature.
#[cfg(feature = "hwloc")]
pub fn pin_current_thread(index: usize) {
    use hwlocality::Topology;
    use hwlocality::cpu::binding::CpuBindingFlags;
    use hwlocality::object::types::ObjectType;
    let Ok(topology) = Topology::new() else { return };
    let Ok(allowed) = topology.process_cpu_binding(std::process::id(), CpuBindingFlags::empty()) else { return };
    let cores: Vec<_> = topology
        .objects_with_type(ObjectType::Core)
        .filter_map(|c| c.cpuset().map(|s| s & &allowed))
        .filter(|s| !s.is_empty())
        .collect();
    if cores.is_empty() {
        return;
    }
    let mut set = cores[index % cores.len()].clone();
    set.singlify();
    let _ = topology.bind_cpu(&set, CpuBindingFlags::THREAD);
}

#[cfg(not(feature = "hwloc"))]
pub fn pin_current_thread(_index: usize) {}
