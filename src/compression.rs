//! How incompressible the fluid stays: the mean ⟨ρ⟩/ρ0 of the fluid's interior (owned
//! fluid particles with ⟨ρ⟩ ≥ β ρ0, the particles the solver does not take for free
//! surface), sampled at the start, at every gauge interval and at the end of a run.
//!
//! A projection method keeps ∇·u ≈ 0 only as well as its pressure converges, and what it
//! misses accumulates in the density, which nothing but the small α term restores
//! ([`eisph_physics::stages`]). On SPHERIC Test 2 (`cases/peer_dam_break_3d`, dx = 0.02)
//! the shipped steps (cfl 0.05, one sweep) keep the interior within 0.2 % of ρ0 to
//! t = 0.3 s, where cfl 0.3 with steps up to 5 ms compresses it by 29 % (mean
//! ⟨ρ⟩/ρ0 = 1.295), its water column falling faster and its front running behind; six
//! sweeps a step hold the same steps to 2 %. So a run reports the figure in
//! `summary.json` (`compression`) and on its closing line, and warns once when the
//! interior is compressed or expanded by more than [`WARN_AT`].
//!
//! Each rank adds its particles' ⟨ρ⟩/ρ0 rounded to 2⁻²⁰ as integers held exactly in
//! f64, so the sum, and the figure, is the same in any order: on any decomposition.

use crate::driver::Schedule;
use crate::driver::{Control, Observer, Run, RunError, decode_state, encode_state};
use crate::scene::Scene;
use eisph_physics::{Kind, StepStats};
use eisph_runtime::{Comm, CommError};
use serde::{Deserialize, Serialize};

/// The compression (or expansion) |mean ⟨ρ⟩/ρ0 − 1| above which a run warns.
pub const WARN_AT: f64 = 0.03;

/// Resolution of each particle's ⟨ρ⟩/ρ0 in the sum (2⁻²⁰ ≈ 10⁻⁶): a rank's sum of up to
/// 2³¹ particles' values (each below 2²²) is an integer f64 holds exactly.
const QUANTUM: f64 = (1u64 << 20) as f64;

/// `summary.json` → `compression`: the mean ⟨ρ⟩/ρ0 of the fluid's interior.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Compression {
    /// Samples taken (start, gauge intervals, end).
    pub samples: usize,
    pub start: f64,
    pub end: f64,
    /// The largest and smallest mean and when [s].
    pub largest: f64,
    pub largest_at_s: f64,
    pub smallest: f64,
    pub smallest_at_s: f64,
}

impl Compression {
    /// The largest departure from ρ0 over the run, |mean ⟨ρ⟩/ρ0 − 1|.
    pub fn worst(&self) -> f64 {
        (self.largest - 1.0).abs().max((self.smallest - 1.0).abs())
    }

    fn record(&mut self, t: f64, mean: f64) {
        if self.samples == 0 {
            *self = Self {
                samples: 0,
                start: mean,
                end: mean,
                largest: mean,
                largest_at_s: t,
                smallest: mean,
                smallest_at_s: t,
            };
        }
        self.samples += 1;
        self.end = mean;
        if mean > self.largest {
            (self.largest, self.largest_at_s) = (mean, t);
        }
        if mean < self.smallest {
            (self.smallest, self.smallest_at_s) = (mean, t);
        }
    }
}

/// The mean ⟨ρ⟩/ρ0 of the interior fluid particles among `kind[..n]`, `rho[..n]` of every
/// rank (collective): NaN when no rank has one.
pub fn interior_mean<C: Comm + ?Sized>(
    comm: &mut C,
    kind: &[Kind],
    rho: &[f64],
    rho0: f64,
    beta: f64,
) -> Result<f64, CommError> {
    let mut sums = [0.0, 0.0];
    for (k, &r) in kind.iter().zip(rho) {
        if *k == Kind::Fluid && r >= beta * rho0 {
            sums[0] += (r / rho0 * QUANTUM).round();
            sums[1] += 1.0;
        }
    }
    comm.sum(&mut sums)?;
    Ok(sums[0] / QUANTUM / sums[1])
}

/// The observer of a run's compression ([`Compression`]).
pub struct CompressionCheck {
    schedule: Schedule,
    pub record: Compression,
    /// The step of the last sample.
    last_step: Option<u64>,
    warned: bool,
    /// Where rank 0 prints the warning without breaking the progress bar; none: no
    /// warning (a study reports the figure in its table instead).
    bar: Option<indicatif::ProgressBar>,
}

impl CompressionCheck {
    pub fn new(scene: &Scene, bar: Option<indicatif::ProgressBar>) -> Self {
        let interval = scene.simulation.gauge_interval_s.unwrap_or(scene.simulation.output_interval_s);
        Self { schedule: Schedule::new(interval), record: Compression::default(), last_step: None, warned: false, bar }
    }

    fn sample<C: Comm + ?Sized, const D: usize>(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        let (rho0, beta, n) = (run.solver.params().rho0, run.solver.params().beta, run.solver.sub.n_owned());
        let t = run.solver.time();
        self.last_step = Some(run.solver.steps());
        let (solver, comm) = run.parts();
        let ps = solver.particles();
        let mean = interior_mean(comm, &ps.kind[..n], &ps.rho[..n], rho0, beta)?;
        if !mean.is_finite() {
            return Ok(());
        }
        self.record.record(t, mean);
        if (mean - 1.0).abs() > WARN_AT && !self.warned {
            self.warned = true;
            if let (0, Some(bar)) = (run.rank(), &self.bar) {
                let how = if mean > 1.0 { "compressed" } else { "expanded" };
                let pct = 100.0 * (mean - 1.0).abs();
                bar.suspend(|| {
                    eprintln!(
                        "warning: t = {t:.4} s: the fluid's interior is {how} by {pct:.1} % (mean ⟨ρ⟩/ρ0 = {mean:.3}): the pressure does not keep it incompressible at these steps; more sweeps ([pressure] sweeps) or shorter steps ([time_step] cfl, max_s) do; summary.json → compression"
                    )
                });
            }
        }
        Ok(())
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for CompressionCheck {
    fn start(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.sample(run)
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, _: &StepStats) -> Result<Control, RunError> {
        if self.schedule.due(run.solver.time()) {
            self.sample(run)?;
        }
        Ok(Control::Continue)
    }

    /// The last state is sampled unless the last step was.
    fn finish(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        if self.last_step != Some(run.solver.steps()) {
            self.sample(run)?;
        }
        Ok(())
    }

    fn key(&self) -> &'static str {
        "compression"
    }

    fn save(&mut self, _: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        Ok(encode_state(&(self.schedule.clone(), self.record.clone(), self.last_step, self.warned)))
    }

    fn resume(&mut self, _: &mut Run<'_, C, D>, state: Option<&[u8]>) -> Result<(), RunError> {
        let Some(bytes) = state else { return Ok(()) };
        (self.schedule, self.record, self.last_step, self.warned) = decode_state("compression", bytes)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_record_keeps_start_end_and_extremes() {
        let mut c = Compression::default();
        for (t, m) in [(0.0, 0.9995), (0.1, 1.02), (0.2, 0.98), (0.3, 1.001)] {
            c.record(t, m);
        }
        assert_eq!((c.samples, c.start, c.end), (4, 0.9995, 1.001));
        assert_eq!((c.largest, c.largest_at_s, c.smallest, c.smallest_at_s), (1.02, 0.1, 0.98, 0.2));
        assert!((c.worst() - 0.02).abs() < 1e-12);
    }

    /// The same particles split over ranks in any way give the same bits.
    #[test]
    fn the_interior_mean_is_the_same_on_any_split() {
        let rho: Vec<f64> = (0..1000).map(|i| 940.0 + 0.1234567 * i as f64).collect();
        let kind: Vec<Kind> = (0..1000).map(|i| if i % 7 == 0 { Kind::Wall } else { Kind::Fluid }).collect();
        let on = |cuts: Vec<usize>| {
            let ranks = cuts.len() - 1;
            let (kind, rho) = (&kind, &rho);
            let cuts = &cuts;
            eisph_runtime::run_ranks(ranks, |mut c| {
                let r = c.rank();
                let (a, b) = (cuts[r], cuts[r + 1]);
                interior_mean(&mut c, &kind[a..b], &rho[a..b], 1000.0, 0.95).unwrap()
            })
        };
        let one = on(vec![0, 1000])[0];
        let inside: Vec<f64> = (0..1000).filter(|i| i % 7 != 0 && rho[*i] >= 950.0).map(|i| rho[i] / 1000.0).collect();
        assert!((one - inside.iter().sum::<f64>() / inside.len() as f64).abs() < 1e-6, "{one}");
        for cuts in [vec![0, 333, 1000], vec![0, 1, 500, 999, 1000]] {
            assert!(on(cuts).iter().all(|m| m.to_bits() == one.to_bits()));
        }
    }
}
