//! The runtime of eisph: the stage scheduler (tasks over blocks, border tasks before the
//! exchange, interior tasks while messages travel), communication between ranks
//! (in-process threads or MPI), worker pools with thread pinning, and per-task traces.
//! Knows nothing of SPH or of the decomposition: it moves bytes, runs closures and records
//! times.

pub mod comm;
pub mod local;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod pool;
pub mod stage;
pub mod trace;

pub use comm::{Comm, CommError, CommStats, Outgoing, PeerTraffic, Tag};
pub use local::{LocalComm, run_ranks};
pub use trace::{Event, Trace};
