//! Run-time faults of `eisph run` that the solver's own check (a non-finite particle, the
//! same error on every rank) does not see: a time step that collapses, and an ISPH solve
//! that does not converge. Every rank sees the same figures (they are reduced over ranks),
//! so every rank stops at the same step with the same message; the run's last checkpoint
//! stays as it was (the loop never writes one after a fault).

use crate::driver::{Control, Observer, Run, RunError, decode_state, encode_state};
use eisph_physics::{PressureModel, StepStats};
use eisph_runtime::Comm;
use serde::{Deserialize, Serialize};

/// A Δt this many times below the first step's is a collapse: violent impacts shorten the
/// step by 10–30× (the acceleration bound), an instability by orders more.
pub const DT_COLLAPSE: f64 = 1e-3;
/// Unconverged ISPH solves in a row that end the run (each one is warned about).
pub const UNCONVERGED_STEPS: u64 = 50;
/// Warnings printed for unconverged solves before they are only counted (then one in 100).
const WARNINGS: u64 = 3;

/// The fault checks of one run ([`Observer`]); its state goes into checkpoints.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Faults {
    /// Δt of the first step [s].
    first_dt: Option<f64>,
    /// Unconverged ISPH solves: in a row, and in all.
    unconverged_run: u64,
    unconverged: u64,
    #[serde(skip)]
    bar: Option<indicatif::ProgressBar>,
}

impl Faults {
    /// Prints its warnings through `bar` (so that they do not break the progress bar).
    pub fn new(bar: indicatif::ProgressBar) -> Self {
        Self { bar: Some(bar), ..Self::default() }
    }

    /// Unconverged ISPH solves of the run so far.
    pub fn unconverged(&self) -> u64 {
        self.unconverged
    }

    fn warn(&self, root: bool, text: String) {
        if !root {
            return;
        }
        match &self.bar {
            Some(b) => b.suspend(|| eprintln!("warning: {text}")),
            None => eprintln!("warning: {text}"),
        }
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for Faults {
    fn after_step(&mut self, run: &mut Run<'_, C, D>, stats: &StepStats) -> Result<Control, RunError> {
        let (step, time) = (run.solver.steps(), run.solver.time());
        let first = *self.first_dt.get_or_insert(stats.dt);
        let next = run.solver.next_dt();
        if next < DT_COLLAPSE * first {
            return Err(RunError::Fault(format!(
                "step {step} (t = {time:.6} s): the time step collapsed to {next:.3e} s, {:.0} times below the first step's {first:.3e} s (fastest particle {:.3e} m/s, largest acceleration {:.3e} m/s²): the run is going unstable",
                first / next,
                stats.max_speed,
                stats.max_accel
            )));
        }
        if let PressureModel::Isph { tolerance, max_iterations } = run.solver.params().pressure {
            let solve = run.solver.last_solve();
            if solve.residual > tolerance {
                self.unconverged += 1;
                self.unconverged_run += 1;
                let root = run.rank() == 0;
                if self.unconverged <= WARNINGS || self.unconverged % 100 == 0 {
                    self.warn(
                        root,
                        format!(
                            "step {step} (t = {time:.6} s): the ISPH solve stopped at relative residual {:.3e} after {} iterations, above [pressure] tolerance = {tolerance:.1e} ({} unconverged step(s) so far; raise [pressure] max_iterations = {max_iterations})",
                            solve.residual, solve.iterations, self.unconverged
                        ),
                    );
                }
                if self.unconverged_run >= UNCONVERGED_STEPS {
                    return Err(RunError::Fault(format!(
                        "step {step} (t = {time:.6} s): {UNCONVERGED_STEPS} ISPH solves in a row did not reach [pressure] tolerance = {tolerance:.1e} within max_iterations = {max_iterations} (last residual {:.3e})",
                        solve.residual
                    )));
                }
            } else {
                self.unconverged_run = 0;
            }
        }
        Ok(Control::Continue)
    }

    fn key(&self) -> &'static str {
        "faults"
    }

    fn save(&mut self, _: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        Ok(encode_state(self))
    }

    fn resume(&mut self, _: &mut Run<'_, C, D>, state: Option<&[u8]>) -> Result<(), RunError> {
        if let Some(bytes) = state {
            let saved: Faults = decode_state("faults", bytes)?;
            *self = Faults { bar: self.bar.take(), ..saved };
        }
        Ok(())
    }
}
