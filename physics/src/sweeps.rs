//! How many Jacobi sweeps of the pressure equation an EISPH step takes (DESIGN §3, stage 4).
//!
//! Fixed: K sweeps every step ([O17]; K = 1 is EISPH proper). Adaptive: after each sweep the
//! step measures how far the sweeps still are from converged and sweeps again while that
//! is above a tolerance τ, at most K times, so that the steps whose pressure changes fast
//! (a collapse starting, a front hitting a wall) get more sweeps than quiet ones.
//!
//! The measure. A sweep p_i ← (Σ_j a_ij p_j − B_i)/Σ_j a_ij changes p_i by
//! Δp_i = r_i / Σ_j a_ij, the residual of the stabilised Poisson equation (DESIGN §3,
//! seed eqs. 3–6) scaled by its diagonal: a pressure [Pa]. The step's residual after sweep k
//! is
//!
//! ```text
//! ε_k = max_i |p_i^(k) − p_i^(k−1)| / max_i |p_i^(k)|      (owned particles of all subdomains)
//! ```
//!
//! and the step stops at the first k with ε_k ≤ τ, or at k = K. Why this scale:
//! - Not the first sweep's change (ε_k / ε_1, as a Krylov solver's ‖r_k‖/‖r_0‖): the first
//!   sweep carries the pressure's change over the step, small in a quiet step and large at
//!   an impact, and reducing both by the same factor spends the sweeps on the quiet steps —
//!   the opposite of the aim; and Jacobi reduces the smooth part of the residual by a
//!   factor near 1 per sweep (nearer the finer the particles), so a fixed reduction asks
//!   for many sweeps in every step.
//! - Not ρ0 g H: the solver knows no reference height (inlets, terrain, several blocks)
//!   and impact pressures are not hydrostatic. max |p| is ρ0 g H of the deepest water in a
//!   still tank and follows the peak when an impact raises it, so τ is a relative accuracy
//!   of the pressures that matter, with no scene input and the same in any unit system.
//! - Maxima, not sums: order independent, so [`Exchange::max`] gives every rank the same
//!   bits, every rank takes the same number of sweeps (each sweep exchanges the halo's p,
//!   so they must) and the result is the same for any decomposition (DESIGN §4).
//!
//! Stopping where p no longer changes (ε = 0) gives the bits more sweeps would give, as a
//! sweep is a function of p alone within a step; so τ below any reachable residual with
//! cap K is fixed K, bit for bit. The cost of adaptivity is one reduction of two numbers
//! per sweep; fixed K adds none. A non-finite ε stops the sweeps (the correction then
//! names the particle that went non-finite).
//!
//! Measured (tests/sweeps.rs, README "Sweeps chosen per step"): on the a/10 dam break with
//! τ = 10⁻² and cap 32 the release takes 9.9 sweeps a step, the run-out along the floor
//! 5.1 and the strike on the far wall 7.2.

use crate::error::ExchangeError;
use crate::exchange::Exchange;
use crate::params::Params;
use eisph_runtime::pool::on_pool;
use rayon::ThreadPool;
use rayon::prelude::*;

/// How many sweeps a step takes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SweepPolicy {
    /// K sweeps every step.
    Fixed(usize),
    /// Sweeps until ε ≤ `tolerance`, at most `max`.
    Adaptive { tolerance: f64, max: usize },
}

impl SweepPolicy {
    /// The policy `params` ask for: `sweeps` is K, or the cap when there is a tolerance.
    pub fn of(params: &Params) -> Self {
        let k = params.sweeps.max(1);
        match params.sweep_tolerance {
            Some(tolerance) => SweepPolicy::Adaptive { tolerance, max: k },
            None => SweepPolicy::Fixed(k),
        }
    }

    /// Whether a step that has swept `done` times sweeps again; `residual` gives ε of the
    /// last sweep over all subdomains (collective: asked of every rank alike, or of none).
    pub fn another<E>(&self, done: usize, residual: impl FnOnce() -> Result<f64, E>) -> Result<bool, E> {
        match *self {
            SweepPolicy::Fixed(k) => Ok(done < k),
            SweepPolicy::Adaptive { tolerance, max } => Ok(done < max && residual()? > tolerance),
        }
    }
}

/// ε of a sweep whose largest |Δp| was `change` and after which the largest |p| is
/// `largest` (module docs); 0 when nothing changed, infinite when all of p went to zero.
pub fn relative_residual(change: f64, largest: f64) -> f64 {
    if change == 0.0 { 0.0 } else { change / largest }
}

/// The sweeps of a run so far.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SweepCount {
    /// Sweeps of the last step.
    pub last: usize,
    /// All steps' sweeps.
    pub total: u64,
    /// The fewest and most of one step (0 before the first EISPH step).
    pub fewest: usize,
    pub most: usize,
    /// Steps counted.
    pub steps: u64,
}

impl SweepCount {
    pub(crate) fn add(&mut self, sweeps: usize) {
        self.fewest = if self.steps == 0 { sweeps } else { self.fewest.min(sweeps) };
        self.most = self.most.max(sweeps);
        self.last = sweeps;
        self.total += sweeps as u64;
        self.steps += 1;
    }

    /// Mean sweeps per step (0 before the first).
    pub fn mean(&self) -> f64 {
        if self.steps == 0 { 0.0 } else { self.total as f64 / self.steps as f64 }
    }
}

/// ε of the last sweep over all subdomains: its largest |Δp| on this one is `change`, `p`
/// the owned particles' pressure after it (collective).
pub fn global_residual<const D: usize>(ex: &mut dyn Exchange<D>, change: f64, p: &[f64]) -> Result<f64, ExchangeError> {
    let mut r = [change, largest(p)];
    ex.max(&mut r)?;
    Ok(relative_residual(r[0], r[1]))
}

/// max_i |new_i − old_i| over `old`'s entries [Pa].
pub fn largest_change(old: &[f64], new: &[f64]) -> f64 {
    old.iter().zip(new).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max)
}

/// max |p| [Pa].
pub fn largest(p: &[f64]) -> f64 {
    p.iter().fold(0.0, |m, p| m.max(p.abs()))
}

/// [`largest_change`] on a pool (`on`: the pool and whether to use it; max is exact and
/// ignores order, so the same value).
pub(crate) fn largest_change_on(on: (Option<&ThreadPool>, bool), old: &[f64], new: &[f64]) -> f64 {
    on_pool(on, |parallel| {
        if parallel {
            old.par_iter().zip(new).map(|(a, b)| (b - a).abs()).reduce(|| 0.0, f64::max)
        } else {
            largest_change(old, new)
        }
    })
}

/// [`largest`] on a pool, as [`largest_change_on`].
pub(crate) fn largest_on(on: (Option<&ThreadPool>, bool), p: &[f64]) -> f64 {
    on_pool(on, |parallel| if parallel { p.par_iter().map(|p| p.abs()).reduce(|| 0.0, f64::max) } else { largest(p) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_residual_is_relative_and_zero_only_when_nothing_changed() {
        assert_eq!(relative_residual(0.0, 0.0), 0.0);
        assert_eq!(relative_residual(0.0, 5.0), 0.0);
        assert_eq!(relative_residual(2.0, 1000.0), 2e-3);
        assert!(relative_residual(1.0, 0.0).is_infinite());
    }

    #[test]
    fn fixed_never_asks_for_the_residual_and_the_cap_needs_no_reduction() {
        let asked = std::cell::Cell::new(0);
        let eps = |e: f64| {
            let asked = &asked;
            move || {
                asked.set(asked.get() + 1);
                Ok::<f64, ()>(e)
            }
        };
        let fixed = SweepPolicy::Fixed(3);
        assert_eq!(
            [1, 2, 3].map(|k| fixed.another(k, || -> Result<f64, ()> { panic!("asked") })),
            [Ok(true), Ok(true), Ok(false)]
        );
        let adaptive = SweepPolicy::Adaptive { tolerance: 1e-2, max: 4 };
        assert_eq!(adaptive.another(1, eps(0.5)), Ok(true));
        assert_eq!(adaptive.another(2, eps(1e-2)), Ok(false), "ε = τ is converged");
        assert_eq!(adaptive.another(2, eps(f64::NAN)), Ok(false), "a non-finite ε stops");
        assert_eq!(asked.get(), 3);
        assert_eq!(adaptive.another(4, eps(0.5)), Ok(false));
        assert_eq!(asked.get(), 3, "at the cap no residual is needed");
        assert_eq!(adaptive.another(1, || Err::<f64, _>("exchange")), Err("exchange"));
    }

    #[test]
    fn counts_keep_the_extremes_and_the_mean() {
        let mut c = SweepCount::default();
        for k in [3, 1, 7, 1] {
            c.add(k);
        }
        assert_eq!((c.last, c.total, c.fewest, c.most, c.steps), (1, 12, 1, 7, 4));
        assert_eq!(c.mean(), 3.0);
    }
}
