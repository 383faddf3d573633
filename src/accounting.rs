//! Accounting per rank and step (`summary.json` → `parallel.per_rank`): what each rank
//! owned and held as halo, what it migrated, what it sent to whom, where its step time went
//! and what its memory holds per particle — the measured inputs of a cost model.
//!
//! Every run keeps it (counters and a few clock reads per step, no trace). The driver takes
//! a [`Mark`] of the cumulative counters before a step, after the step and its wall growth,
//! and after the rebalance when one is due, and hands the three to [`Accounting::record`].
//! Observers (output, gauges, checks) and checkpoints are outside the marks: their time
//! and traffic are not in the accounting.
//!
//! The time split of a step:
//! - `migration`: the neighbour searches ([`Solver::neighbours`]): migration, halo rebuild,
//!   sort and lists, their waits included;
//! - `halo_wait`: the communicator blocked ([`CommStats::wait_ns`]) outside them — halo
//!   fields of the stages and the step's reductions (Δt, flags, counts). Interior blocks run
//!   on the worker pool meanwhile (DESIGN §5), so it bounds the exposed wait from above;
//! - `balance`: the rebalance (gather of the window, new faces, handovers, relayout),
//!   amortised over all steps;
//! - `compute`: the rest of the step.

use eisph_physics::Solver;
use eisph_ranks::MigrationTally;
use eisph_runtime::CommStats;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Instant;

/// The name of a rank's account in errors of its gather.
pub const KEY: &str = "accounting";

/// The cumulative counters at one moment of the loop.
#[derive(Clone, Copy, Debug)]
pub struct Mark {
    at: Instant,
    neighbour_seconds: f64,
    migration: MigrationTally,
    /// [`Accounting`]'s traffic's wait so far [ns].
    waited_ns: u64,
}

/// Sums over the steps of this process (a restarted run counts from its restart).
#[derive(Clone, Debug, Default)]
pub struct Accounting {
    steps: u64,
    owned: f64,
    halo: f64,
    migrated_out: u64,
    migrated_in: u64,
    /// Messages, bytes and waits of the steps, growth and rebalances.
    traffic: CommStats,
    seconds: Split,
}

/// Where a rank's step time went [s per step] (module doc).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Split {
    /// The whole step: stages, neighbour search, wall growth and rebalance.
    pub step: f64,
    /// `step − halo_wait − migration − balance`.
    pub compute: f64,
    pub halo_wait: f64,
    pub migration: f64,
    pub balance: f64,
}

/// What one rank sent to one peer, mean per step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Neighbour {
    pub rank: usize,
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
}

/// One rank's accounting, means over the steps of the run (`summary.json` →
/// `parallel.per_rank[r]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RankAccount {
    pub rank: usize,
    /// Owned particles, and halo particles (copies of neighbours' particles) held.
    pub owned_mean: f64,
    pub halo_mean: f64,
    /// `halo_mean / owned_mean` (0 on one rank).
    pub halo_over_owned: f64,
    /// Particles this rank handed to its neighbours by migration, and received from them.
    pub migrated_out_per_step: f64,
    pub migrated_in_per_step: f64,
    /// Point-to-point messages this rank sent (collectives as the messages they are made
    /// of) and their payload [bytes].
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
    /// The same by destination, for every rank it sent to.
    pub neighbours: Vec<Neighbour>,
    pub seconds_per_step: Split,
    /// Bytes per stored particle (owned + halo) held by each particle field and by each
    /// structure built over them, from the allocations' capacities at the end, and their
    /// `total`.
    pub memory_bytes_per_particle: BTreeMap<String, f64>,
}

impl Accounting {
    /// The counters now.
    pub fn mark<const D: usize>(&self, solver: &Solver<D>, migration: MigrationTally) -> Mark {
        Mark {
            at: Instant::now(),
            neighbour_seconds: solver.neighbour_seconds(),
            migration,
            waited_ns: self.traffic.wait_ns,
        }
    }

    /// Adds traffic taken from the communicator inside the marks.
    pub fn traffic(&mut self, comm: &CommStats) {
        self.traffic.add(comm);
    }

    /// One step: `start` before it, `stepped` after it and its wall growth, `end` after the
    /// rebalance (`stepped` again when none was due); the rank then owns `owned` particles
    /// and holds `halo`.
    pub fn record(&mut self, start: &Mark, stepped: &Mark, end: &Mark, owned: usize, halo: usize) {
        let migration_wait = stepped.migration.wait_ns - start.migration.wait_ns;
        let s = &mut self.seconds;
        s.step += (end.at - start.at).as_secs_f64();
        s.balance += (end.at - stepped.at).as_secs_f64();
        s.migration += stepped.neighbour_seconds - start.neighbour_seconds;
        s.halo_wait += (stepped.waited_ns - start.waited_ns).saturating_sub(migration_wait) as f64 * 1e-9;
        self.migrated_out += stepped.migration.sent - start.migration.sent;
        self.migrated_in += stepped.migration.received - start.migration.received;
        self.owned += owned as f64;
        self.halo += halo as f64;
        self.steps += 1;
    }

    /// This rank's means; `memory` is what its allocations hold [bytes] over `stored`
    /// particles.
    pub fn report(&self, rank: usize, memory: &[(&'static str, usize)], stored: usize) -> RankAccount {
        let steps = self.steps.max(1) as f64;
        let (owned, halo) = (self.owned / steps, self.halo / steps);
        let t = &self.traffic;
        let neighbours = t
            .sent_to
            .iter()
            .enumerate()
            .filter(|(_, p)| p.messages > 0)
            .map(|(rank, p)| Neighbour {
                rank,
                messages_per_step: p.messages as f64 / steps,
                bytes_per_step: p.bytes as f64 / steps,
            })
            .collect();
        let s = self.seconds;
        let seconds_per_step = Split {
            step: s.step / steps,
            compute: (s.step - s.halo_wait - s.migration - s.balance) / steps,
            halo_wait: s.halo_wait / steps,
            migration: s.migration / steps,
            balance: s.balance / steps,
        };
        let per = |bytes: usize| bytes as f64 / stored.max(1) as f64;
        let mut memory_bytes_per_particle: BTreeMap<String, f64> = BTreeMap::new();
        for &(name, bytes) in memory {
            *memory_bytes_per_particle.entry(name.to_string()).or_default() += per(bytes);
        }
        memory_bytes_per_particle.insert("total".into(), per(memory.iter().map(|m| m.1).sum()));
        RankAccount {
            rank,
            owned_mean: owned,
            halo_mean: halo,
            halo_over_owned: if owned > 0.0 { halo / owned } else { 0.0 },
            migrated_out_per_step: self.migrated_out as f64 / steps,
            migrated_in_per_step: self.migrated_in as f64 / steps,
            messages_per_step: t.messages as f64 / steps,
            bytes_per_step: t.bytes as f64 / steps,
            neighbours,
            seconds_per_step,
            memory_bytes_per_particle,
        }
    }
}

/// The run-wide figures of the ranks' accounts: Σ halo / Σ owned, and each part of the
/// step time's maximum over ranks (the slowest rank's, part by part).
pub fn run_wide(ranks: &[RankAccount]) -> (f64, Split) {
    let owned: f64 = ranks.iter().map(|r| r.owned_mean).sum();
    let halo: f64 = ranks.iter().map(|r| r.halo_mean).sum();
    let mut max = Split::default();
    for r in ranks {
        let s = &r.seconds_per_step;
        max.step = max.step.max(s.step);
        max.compute = max.compute.max(s.compute);
        max.halo_wait = max.halo_wait.max(s.halo_wait);
        max.migration = max.migration.max(s.migration);
        max.balance = max.balance.max(s.balance);
    }
    (if owned > 0.0 { halo / owned } else { 0.0 }, max)
}

#[cfg(test)]
mod tests {
    use super::*;
    use eisph_runtime::PeerTraffic;

    #[test]
    fn means_split_and_memory_add_up() {
        let mut a = Accounting::default();
        a.traffic(&CommStats {
            messages: 6,
            bytes: 600,
            sent_to: vec![
                PeerTraffic::default(),
                PeerTraffic { messages: 4, bytes: 500 },
                PeerTraffic { messages: 2, bytes: 100 },
            ],
            ..Default::default()
        });
        a.steps = 2;
        a.owned = 200.0;
        a.halo = 50.0;
        a.seconds = Split { step: 1.0, compute: 0.0, halo_wait: 0.25, migration: 0.25, balance: 0.1 };
        let r = a.report(0, &[("pos", 800), ("vel", 800), ("pos", 400)], 100);
        assert_eq!((r.owned_mean, r.halo_mean, r.halo_over_owned), (100.0, 25.0, 0.25));
        assert_eq!(r.neighbours.len(), 2, "a rank sent nothing is no neighbour");
        assert_eq!(r.neighbours[0], Neighbour { rank: 1, messages_per_step: 2.0, bytes_per_step: 250.0 });
        assert_eq!(r.messages_per_step, 3.0);
        let s = r.seconds_per_step;
        assert!((s.compute - 0.2).abs() < 1e-12);
        assert!((s.compute + s.halo_wait + s.migration + s.balance - s.step).abs() < 1e-12);
        assert_eq!(r.memory_bytes_per_particle["pos"], 12.0);
        assert_eq!(r.memory_bytes_per_particle["total"], 20.0);
        let (ratio, max) = run_wide(&[r.clone(), RankAccount { owned_mean: 300.0, halo_mean: 0.0, ..r }]);
        assert_eq!(ratio, 25.0 / 400.0);
        assert_eq!(max, s);
    }
}
