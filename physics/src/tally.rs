//! A step's figures ([`StepStats`]) and the last part of the correction that EISPH and ISPH
//! share: x += Δt u for the owned fluid particles with the figures of their new state,
//! in fixed chunks on the rank's pool, merged in chunk order, so that the figures are the
//! same on any number of threads (the kinetic energy is summed chunk by chunk, then over
//! the chunks in order).

use crate::correction::GuardCuts;
use crate::error::SolverError;
use crate::inflow::InflowTally;
use crate::particles::{Kind, Particles};
use crate::vector::Vector;
use eisph_runtime::pool::on_pool;
use rayon::ThreadPool;
use rayon::prelude::*;

/// Particles per chunk of [`advance`] (a fixed size: the kinetic energy's partial sums, and
/// so its bits, do not depend on the number of threads).
const CHUNK: usize = 4096;

/// Figures of the last step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepStats {
    pub dt: f64,
    pub max_speed: f64,
    pub max_accel: f64,
    pub kinetic_energy: f64,
    /// Owned particles of all subdomains after the step's migration.
    pub particles: usize,
    /// Fluid particles of all subdomains whose normal velocity the wall guard limited
    /// ([`correction::pressure_acceleration`]).
    pub guarded: usize,
    /// Of this subdomain's, the id of the one whose normal speed it cut most and that cut
    /// [m/s] (not reduced over subdomains).
    pub guarded_most: Option<(u64, f64)>,
    /// The largest pressure change of any particle in the step's last Jacobi sweep [Pa]
    /// (EISPH: how far the sweeps are from converged; ISPH: its first sweep; WCSPH: 0).
    pub sweep_change: f64,
    /// EISPH: the Jacobi sweeps the step took, and the last one's max |Δp| over max |p|
    /// ([`crate::sweeps`]); 0 for the other models.
    pub sweeps: usize,
    pub sweep_residual: f64,
    /// Particles the open boundaries made, let in, dropped and removed in the step (all
    /// subdomains; [`crate::inflow`]).
    pub inflow: InflowTally,
}

/// The figures of the fluid particles a step has advanced, and the first that went
/// non-finite.
pub(crate) struct Tally {
    pub(crate) stats: StepStats,
    bad: Option<usize>,
}

impl Tally {
    pub(crate) fn new(dt: f64) -> Self {
        Self { stats: StepStats { dt, ..Default::default() }, bad: None }
    }

    /// Fluid particle `i` now moves at `u` after accelerating at `a`.
    pub(crate) fn add(&mut self, i: usize, u2: f64, a2: f64, finite: bool, mass: f64) {
        if !(finite && u2.is_finite() && a2.is_finite()) && self.bad.is_none() {
            self.bad = Some(i);
        }
        self.stats.max_speed = self.stats.max_speed.max(u2);
        self.stats.max_accel = self.stats.max_accel.max(a2);
        self.stats.kinetic_energy += 0.5 * mass * u2;
    }

    /// The step's figures, and the diagnosis of the first non-finite particle (`what`) if
    /// there is one (the caller decides, with the other subdomains, whether the step failed).
    pub(crate) fn finish<const D: usize>(
        self,
        ps: &Particles<D>,
        step: u64,
        time: f64,
        what: &str,
    ) -> (StepStats, Option<SolverError>) {
        let unstable = self.bad.map(|i| SolverError::Unstable {
            step,
            time,
            what: what.into(),
            id: ps.id[i],
            pos: ps.pos[i].0.to_vec(),
        });
        let mut stats = self.stats;
        stats.max_speed = stats.max_speed.sqrt();
        stats.max_accel = stats.max_accel.sqrt();
        (stats, unstable)
    }
}

impl Tally {
    /// This tally followed by `later`'s (particles after this one's): maxima, sums in
    /// that order, and the first non-finite particle.
    fn then(mut self, later: Tally) -> Self {
        let (s, l) = (&mut self.stats, later.stats);
        s.max_speed = s.max_speed.max(l.max_speed);
        s.max_accel = s.max_accel.max(l.max_accel);
        s.kinetic_energy += l.kinetic_energy;
        self.bad = self.bad.or(later.bad);
        self
    }
}

/// x += Δt u + (the particle shift) for the owned fluid particles `..n`, with the figures of
/// their new state: |a|² from `accel2`, the wall guard's from its `cuts` (the id of the
/// one it cut most), and the step's kinetic energy.
pub(crate) fn advance<const D: usize>(
    ps: &mut Particles<D>,
    n: usize,
    (accel2, cuts, shift): (&[f64], GuardCuts, &[Vector<D>]),
    (dt, mass): (f64, f64),
    on: (Option<&ThreadPool>, bool),
) -> Tally {
    let (kind, vel, id) = (&ps.kind[..n], &ps.vel[..n], &ps.id[..n]);
    let chunk = |(k, pos): (usize, &mut [Vector<D>])| {
        let mut tally = Tally::new(dt);
        for (o, x) in pos.iter_mut().enumerate() {
            let i = k * CHUNK + o;
            if kind[i] != Kind::Fluid {
                continue;
            }
            let u = vel[i];
            *x += u * dt + shift.get(i).copied().unwrap_or(Vector::ZERO);
            tally.add(i, u.norm2(), accel2[i], true, mass);
        }
        tally
    };
    let pos = &mut ps.pos[..n];
    let tallies: Vec<Tally> = on_pool(on, |parallel| {
        if parallel {
            pos.par_chunks_mut(CHUNK).enumerate().map(chunk).collect()
        } else {
            pos.chunks_mut(CHUNK).enumerate().map(chunk).collect()
        }
    });
    let mut tally = tallies.into_iter().fold(Tally::new(dt), Tally::then);
    tally.stats.guarded = cuts.count;
    tally.stats.guarded_most = cuts.most.map(|(i, cut)| (id[i], cut));
    tally
}
