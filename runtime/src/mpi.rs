//! The MPI backend (feature `mpi`), through the `mpi` crate. MPI is driven from one
//! progress point, the rank's main thread, so funnelled threading suffices; [`MpiComm::init`]
//! asks for it and refuses to run if MPI grants less.

use crate::comm::{BROADCAST, Comm, CommError, CommStats, GATHER, Outgoing, Tag};
use crate::pool::thread_cpu_seconds;
use mpi::Threading;
use mpi::environment::Universe;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::time::Instant;

pub struct MpiComm {
    world: SimpleCommunicator,
    stats: CommStats,
    threading: Threading,
    // Finalises MPI when dropped: keep last.
    _universe: Universe,
}

/// Whether this process was started by an MPI launcher (mpirun, mpiexec, srun).
pub fn launched_by_mpi() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "MPI_LOCALNRANKS", "SLURM_PROCID"]
        .iter()
        .any(|v| std::env::var_os(v).is_some())
}

impl MpiComm {
    /// Initialises MPI (once per process) with funnelled threading.
    pub fn init() -> Result<Self, CommError> {
        let (universe, threading) = mpi::initialize_with_threading(Threading::Funneled)
            .ok_or(CommError::Other { rank: 0, message: "MPI was already initialised in this process".into() })?;
        if matches!(threading, Threading::Single) {
            return Err(CommError::Other {
                rank: 0,
                message: "MPI grants only MPI_THREAD_SINGLE; worker threads need at least MPI_THREAD_FUNNELED".into(),
            });
        }
        let world = universe.world();
        Ok(Self { world, stats: CommStats::default(), threading, _universe: universe })
    }

    /// The threading level MPI granted.
    pub fn threading(&self) -> Threading {
        self.threading
    }

    fn err(&self, message: String) -> CommError {
        CommError::Other { rank: self.rank(), message }
    }
}

impl Comm for MpiComm {
    fn rank(&self) -> usize {
        self.world.rank() as usize
    }

    fn size(&self) -> usize {
        self.world.size() as usize
    }

    fn backend(&self) -> &'static str {
        "mpi"
    }

    fn exchange(&mut self, outgoing: Vec<Outgoing>, expected: &[(usize, Tag)]) -> Result<Vec<Vec<u8>>, CommError> {
        for (to, _, data) in &outgoing {
            self.stats.sent(*to, data.len());
        }
        let world = &self.world;
        let mut waited = None;
        let received = mpi::request::multiple_scope(outgoing.len(), |scope, coll| {
            for (to, tag, data) in &outgoing {
                coll.add(world.process_at_rank(*to as i32).immediate_send_with_tag(scope, &data[..], i32::from(*tag)));
            }
            let (start, cpu) = (Instant::now(), thread_cpu_seconds());
            let received: Vec<Vec<u8>> = expected
                .iter()
                .map(|&(from, tag)| world.process_at_rank(from as i32).receive_vec_with_tag::<u8>(i32::from(tag)).0)
                .collect();
            let mut done = Vec::new();
            coll.wait_all(&mut done);
            waited = Some((start, cpu));
            received
        });
        if let Some((start, cpu)) = waited {
            self.stats.waited(start, cpu);
        }
        if received.len() != expected.len() {
            return Err(self.err("lost a message".into()));
        }
        Ok(received)
    }

    fn gather(&mut self, data: Vec<u8>) -> Result<Option<Vec<Vec<u8>>>, CommError> {
        if self.rank() != 0 {
            self.stats.sent(0, data.len());
            self.world.process_at_rank(0).send_with_tag(&data[..], i32::from(GATHER));
            return Ok(None);
        }
        let mut parts = vec![data];
        let (start, cpu) = (Instant::now(), thread_cpu_seconds());
        for r in 1..self.size() {
            parts.push(self.world.process_at_rank(r as i32).receive_vec_with_tag::<u8>(i32::from(GATHER)).0);
        }
        self.stats.waited(start, cpu);
        Ok(Some(parts))
    }

    fn broadcast(&mut self, data: Vec<u8>) -> Result<Vec<u8>, CommError> {
        if self.rank() == 0 {
            for r in 1..self.size() {
                self.stats.sent(r, data.len());
                self.world.process_at_rank(r as i32).send_with_tag(&data[..], i32::from(BROADCAST));
            }
            Ok(data)
        } else {
            let (start, cpu) = (Instant::now(), thread_cpu_seconds());
            let data = self.world.process_at_rank(0).receive_vec_with_tag::<u8>(i32::from(BROADCAST)).0;
            self.stats.waited(start, cpu);
            Ok(data)
        }
    }

    fn take_stats(&mut self) -> CommStats {
        std::mem::take(&mut self.stats)
    }

    fn stats(&self) -> &CommStats {
        &self.stats
    }
}
