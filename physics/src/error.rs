//! Why a step failed: the state went non-finite, or the subdomains could not talk.

use thiserror::Error;

/// Why a run stopped.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SolverError {
    #[error("unstable at step {step} (t = {time:.6} s): {what} at particle id {id} (x = {pos:?})")]
    Unstable { step: u64, time: f64, what: String, id: u64, pos: Vec<f64> },
    /// Another subdomain went non-finite in this step (its error names the particle).
    #[error("step {step} failed in another subdomain")]
    UnstableElsewhere { step: u64 },
    #[error("exchange between subdomains failed at step {step}: {source}")]
    Exchange {
        step: u64,
        #[source]
        source: ExchangeError,
    },
}

impl SolverError {
    /// Whether this rank failed only because another one did (it disconnected, or it went
    /// non-finite): the cause is that other rank's error.
    pub fn is_knock_on(&self) -> bool {
        matches!(
            self,
            SolverError::Exchange { source: ExchangeError::Disconnected { .. }, .. }
                | SolverError::UnstableElsewhere { .. }
        )
    }
}

/// Why an exchange between subdomains failed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ExchangeError {
    /// A neighbour's thread or process ended, mostly because it failed first.
    #[error("rank {peer} is gone (its thread or process ended)")]
    Disconnected { peer: usize },
    /// Messages out of order or with the wrong tag: a bug in the exchange, not in the input.
    #[error("protocol: {0}")]
    Protocol(String),
    /// A message that does not decode as the field it carries.
    #[error("bad {field} message: {detail}")]
    BadMessage { field: &'static str, detail: String },
    /// A particle moved to a subdomain that is not a neighbour: it crossed more than one cell
    /// in a step.
    #[error(
        "particle {id} moved to subdomain {owner}, which is not a neighbour of {rank}: it crossed more than one cell in a step"
    )]
    Lost { id: u64, owner: usize, rank: usize },
    /// The communication layer failed (an MPI error, say).
    #[error("communication: {0}")]
    Comm(String),
}
