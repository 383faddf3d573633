//! What a solver carries from one step to the next besides its particles, so that a run
//! continued from a checkpoint takes the steps the uninterrupted run takes, bit for bit.
//!
//! The particles' persistent fields ([`crate::Particles`]) hold the rest: positions,
//! velocities, ⟨ρ⟩ and the pressure the first sweep of the next step starts from. Lists,
//! halos and every scratch array are rebuilt from them ([`Solver::prepare`]).

use crate::inflow::{Inlet, InletState};
use crate::isph::SolveReport;
use crate::solver::{Solver, StepStats};
use crate::sweeps::SweepCount;
use serde::{Deserialize, Serialize};

/// A solver's scalars between steps (the same on every subdomain).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverState {
    pub time: f64,
    pub steps: u64,
    pub dt_next: f64,
    /// The last step's Δt and sweep figures (reported at the end).
    pub last_dt: f64,
    pub last_sweeps: usize,
    pub last_sweep_residual: f64,
    pub sweeps: SweepTotals,
    pub solve_iterations: u64,
    pub last_solve_iterations: usize,
    pub last_solve_residual: f64,
    /// WCSPH: ρ was already set from the initial pressure (it is a state variable there).
    pub wcsph_ready: bool,
    /// Each inlet's progress, in the scene's order.
    pub inlets: Vec<InletState>,
}

/// [`SweepCount`] as stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SweepTotals {
    pub last: usize,
    pub total: u64,
    pub fewest: usize,
    pub most: usize,
    pub steps: u64,
}

/// Why a stored state does not fit the solver it is given to.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ResumeError {
    #[error("the checkpoint has {stored} inlet(s), the scene {scene}")]
    Inlets { stored: usize, scene: usize },
}

impl<const D: usize> Solver<D> {
    /// The scalars the next step reads, and the figures the run reports.
    pub fn state(&self) -> SolverState {
        let c = self.sweep_count;
        SolverState {
            time: self.time,
            steps: self.steps,
            dt_next: self.dt_next,
            last_dt: self.last.dt,
            last_sweeps: self.last.sweeps,
            last_sweep_residual: self.last.sweep_residual,
            sweeps: SweepTotals { last: c.last, total: c.total, fewest: c.fewest, most: c.most, steps: c.steps },
            solve_iterations: self.solve_iterations,
            last_solve_iterations: self.last_solve.iterations,
            last_solve_residual: self.last_solve.residual,
            wcsph_ready: self.wcsph_ready,
            inlets: self.inflow.inlets.iter().map(Inlet::progress).collect(),
        }
    }

    /// Takes `s` as its own (before [`Solver::prepare`], which then keeps a WCSPH density).
    pub fn restore_state(&mut self, s: &SolverState) -> Result<(), ResumeError> {
        if s.inlets.len() != self.inflow.inlets.len() {
            return Err(ResumeError::Inlets { stored: s.inlets.len(), scene: self.inflow.inlets.len() });
        }
        (self.time, self.steps, self.dt_next) = (s.time, s.steps, s.dt_next);
        self.last = StepStats {
            dt: s.last_dt,
            sweeps: s.last_sweeps,
            sweep_residual: s.last_sweep_residual,
            ..StepStats::default()
        };
        let c = s.sweeps;
        self.sweep_count = SweepCount { last: c.last, total: c.total, fewest: c.fewest, most: c.most, steps: c.steps };
        self.solve_iterations = s.solve_iterations;
        self.last_solve = SolveReport { iterations: s.last_solve_iterations, residual: s.last_solve_residual };
        self.wcsph_ready = s.wcsph_ready;
        for (inlet, p) in self.inflow.inlets.iter_mut().zip(&s.inlets) {
            inlet.resume(p);
        }
        Ok(())
    }
}
