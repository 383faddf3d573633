//! One subdomain's EISPH time stepping: the step is the list of stages of DESIGN §3.
//!
//! ```text
//! neighbours → density → predict → source_term → K × pressure_sweep → correct
//! ```
//!
//! With several ranks, a runtime interleaves the same stages with halo exchanges (ρ after
//! density, u* after predict, p after each sweep) and migration after the correction; the
//! stage methods below take the block list they run over for that reason.

use crate::isph::{Krylov, SolveReport};
use crate::kernel::{Kernel, KernelKind};
use crate::neighbours::{BlockNeighbours, CellGrid};
use crate::par::{Split, for_blocks, lend};
use crate::particles::{Kind, Particles};
use crate::stages::{self, Constants, Wcsph};
use crate::subdomain::Subdomain;
use crate::vector::Vector;
use rayon::ThreadPool;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

/// How Δt is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TimeStepPolicy {
    Fixed {
        dt: f64,
    },
    /// Δt = min(C_cfl h/|u|max, C_ν h²/ν, C_a √(h/|a|max), Δt_max).
    Adaptive {
        cfl: f64,
        viscous: f64,
        force: f64,
        dt_max: f64,
    },
}

/// How the pressure is found each step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum PressureModel {
    /// `Params::sweeps` explicit Jacobi sweeps of the stabilised Poisson equation ([O17]).
    Eisph,
    /// The same equation solved to a relative residual by BiCGStab ([A12]).
    Isph { tolerance: f64, max_iterations: usize },
    /// Weakly compressible SPH: Tait equation of state p = B((ρ/ρ0)^γ − 1), B = c0² ρ0/γ,
    /// continuity density with δ-SPH diffusion (Molteni & Colagrossi 2009), Monaghan
    /// artificial viscosity; Δt also ≤ `acoustic_cfl` h/(c0 + |u|max).
    Wcsph { sound_speed: f64, gamma: f64, delta: f64, artificial_viscosity: f64, acoustic_cfl: f64 },
}

/// How the pressure of wall particles is found by EISPH and ISPH (WCSPH has its own
/// dynamic boundary particles). See [`crate::stages`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WallPressure {
    /// From the fluid neighbours with the hydrostatic term [Adami et al. 2012, eq. 27]:
    /// the wall pushes back with the pressure the fluid has there.
    #[default]
    Extrapolated,
    /// Solved in the pressure equation like fluid particles [A12]; under impact the walls
    /// lag the fluid and let particles through (kept for comparison with the seed method).
    Solved,
}

/// Physical and numerical parameters of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Particle spacing dx [m].
    pub dx: f64,
    /// Smoothing length over particle spacing.
    pub h_over_dx: f64,
    pub kernel: KernelKind,
    /// Reference density ρ0 [kg/m³].
    pub rho0: f64,
    /// Kinematic viscosity ν [m²/s].
    pub nu: f64,
    /// Gravity magnitude [m/s²], acting along −vertical.
    pub gravity: f64,
    /// Settling time over which gravity is ramped in [s] (0: none).
    pub gravity_ramp: f64,
    /// Density-invariance relaxation α.
    pub alpha: f64,
    /// Free-surface threshold β on ⟨ρ⟩/ρ0.
    pub beta: f64,
    /// Explicit pressure sweeps per step (K).
    pub sweeps: usize,
    pub pressure: PressureModel,
    pub wall_pressure: WallPressure,
    /// θ of extrapolated walls ([`stages::mirror_acceleration`]).
    pub wall_damping: f64,
    pub allow_negative_pressure: bool,
    /// Normalise W, ∇W and the Laplacian on the rest lattice ([`crate::lattice`]).
    pub lattice_normalisation: bool,
    /// Let missing kernel support at a free surface act as zero-pressure neighbours in the
    /// pressure sweep (denominator max(Σa, A0), see [`crate::stages`]).
    pub ghost_surface: bool,
    pub time_step: TimeStepPolicy,
}

impl Params {
    pub fn h(&self) -> f64 {
        self.h_over_dx * self.dx
    }

    pub fn kernel(&self, dim: usize) -> Kernel {
        Kernel::new(self.kernel, self.h(), dim)
    }

    /// Gravity at time t, ramped in as g·½(sin((t/t_s − ½)π) + 1) for t < t_s.
    pub fn gravity_at(&self, t: f64) -> f64 {
        let ts = self.gravity_ramp;
        if ts > 0.0 && t < ts {
            self.gravity * 0.5 * (((t / ts) - 0.5) * std::f64::consts::PI).sin() + self.gravity * 0.5
        } else {
            self.gravity
        }
    }

    pub fn constants(&self, dim: usize) -> Constants {
        let h = self.h();
        let (kernel, lattice) = stages::kernel_and_lattice(self.kernel(dim), self.dx, dim, self.lattice_normalisation);
        Constants {
            kernel,
            mass: self.rho0 * self.dx.powi(dim as i32),
            rho0: self.rho0,
            nu: self.nu,
            eta2: 0.01 * h * h,
            lap_scale: 1.0 / lattice.lambda,
            a0: if self.ghost_surface { lattice.a0 } else { 0.0 },
            alpha: self.alpha,
            beta: self.beta,
            allow_negative_pressure: self.allow_negative_pressure,
            wall_pressure: self.wall_pressure,
            wall_gap: 0.5 * self.dx,
            wall_damping: self.wall_damping,
        }
    }

    /// The weakly compressible constants, when that is the pressure model.
    pub fn wcsph(&self) -> Option<Wcsph> {
        match self.pressure {
            PressureModel::Wcsph { sound_speed, gamma, delta, artificial_viscosity, .. } => Some(Wcsph {
                c0: sound_speed,
                gamma,
                stiffness: sound_speed * sound_speed * self.rho0 / gamma,
                delta,
                alpha_av: artificial_viscosity,
            }),
            _ => None,
        }
    }

    /// Δt for the given maximum speed and acceleration.
    pub fn dt_for(&self, max_speed: f64, max_accel: f64) -> f64 {
        let acoustic = match self.pressure {
            PressureModel::Wcsph { sound_speed, acoustic_cfl, .. } => {
                acoustic_cfl * self.h() / (sound_speed + max_speed)
            }
            _ => f64::INFINITY,
        };
        self.dt_unlimited(max_speed, max_accel).min(acoustic)
    }

    fn dt_unlimited(&self, max_speed: f64, max_accel: f64) -> f64 {
        match self.time_step {
            TimeStepPolicy::Fixed { dt } => dt,
            TimeStepPolicy::Adaptive { cfl, viscous, force, dt_max } => {
                let h = self.h();
                let mut dt = dt_max;
                if max_speed > 0.0 {
                    dt = dt.min(cfl * h / max_speed);
                }
                if self.nu > 0.0 {
                    dt = dt.min(viscous * h * h / self.nu);
                }
                if max_accel > 0.0 {
                    dt = dt.min(force * (h / max_accel).sqrt());
                }
                dt
            }
        }
    }
}

/// Why a run stopped.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SolverError {
    #[error("unstable at step {step} (t = {time:.6} s): {what} at particle id {id} (x = {pos:?})")]
    Unstable { step: u64, time: f64, what: String, id: u64, pos: Vec<f64> },
    #[error("exchange between subdomains failed at step {step}: {message}")]
    Exchange { step: u64, message: String },
}

/// The fields a stage writes that later stages read from neighbours' halos, one message
/// each: ⟨ρ⟩ and u* after density + predict (read by the source term and the
/// correction), p after each sweep (read by the next sweep and the correction).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Field {
    DensityAndVelocity,
    Pressure,
}

impl Field {
    pub fn name(self) -> &'static str {
        match self {
            Field::DensityAndVelocity => "rho, u*",
            Field::Pressure => "p",
        }
    }
}

/// How a subdomain talks to the others: migration and halo rebuild at the start of a step,
/// halo values of the fields stages read, and global reductions. Implemented by the
/// runtime; [`Local`] is the single subdomain.
pub trait Exchange<const D: usize> {
    /// Whether there are neighbours at all (false: no halo tasks, no packing).
    fn has_halo(&self) -> bool;
    /// Moves owned particles that left the subdomain to their owners, sorts the owned
    /// particles ([`Subdomain::sort_owned`]) and attaches the new halo
    /// ([`Subdomain::attach_halo`]).
    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), String>;
    /// Sends the border values of `field` (`border[k]` is owned particle
    /// `n_interior + k`) and fills `halo` (`halo[k]` is stored particle `n_owned + k`).
    fn exchange_f64(&mut self, field: Field, border: &[f64], halo: &mut [f64]) -> Result<(), String>;
    /// ⟨ρ⟩ and u* together, in one message per neighbour (they come from one pass).
    fn exchange_density_velocity(
        &mut self,
        rho_border: &[f64],
        vel_border: &[Vector<D>],
        rho_halo: &mut [f64],
        vel_halo: &mut [Vector<D>],
    ) -> Result<(), String>;
    /// Element-wise maximum over all subdomains (order independent, so deterministic).
    fn max(&mut self, values: &mut [f64]) -> Result<(), String>;
    /// Element-wise sum over all subdomains in rank order (diagnostics only).
    fn sum(&mut self, values: &mut [f64]) -> Result<(), String>;
    /// Element-wise integer sum over all subdomains: exact, so order independent (for
    /// reproducible dot products).
    fn sum_i128(&mut self, values: &mut [i128]) -> Result<(), String>;
}

/// The single subdomain: no neighbours, reductions are identities.
#[derive(Clone, Copy, Debug, Default)]
pub struct Local;

impl<const D: usize> Exchange<D> for Local {
    fn has_halo(&self) -> bool {
        false
    }
    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), String> {
        sub.sort_owned();
        Ok(())
    }
    fn exchange_f64(&mut self, _: Field, _: &[f64], _: &mut [f64]) -> Result<(), String> {
        Ok(())
    }
    fn exchange_density_velocity(
        &mut self,
        _: &[f64],
        _: &[Vector<D>],
        _: &mut [f64],
        _: &mut [Vector<D>],
    ) -> Result<(), String> {
        Ok(())
    }
    fn max(&mut self, _: &mut [f64]) -> Result<(), String> {
        Ok(())
    }
    fn sum(&mut self, _: &mut [f64]) -> Result<(), String> {
        Ok(())
    }
    fn sum_i128(&mut self, _: &mut [i128]) -> Result<(), String> {
        Ok(())
    }
}

/// Which blocks a task belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Reads owned particles only: runs while halo messages are in flight.
    Interior,
    /// Reads halo particles: waits for them; its results are what neighbours receive.
    Border,
}

/// Receives the timing of every task and message wait (for traces and load balancing).
pub trait Recorder: Sync + Send {
    /// A block of a stage ran from `start` to `end` on the calling thread.
    fn task(&self, stage: &'static str, group: Group, block: usize, particles: usize, start: Instant, end: Instant);
    /// The calling (communication) thread exchanged `what` from `start` to `end`.
    fn exchange(&self, what: &'static str, start: Instant, end: Instant);
}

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
    /// ([`stages::pressure_acceleration`]).
    pub guarded: usize,
    /// Of this subdomain's, the id of the one whose normal speed it cut most (not reduced
    /// over subdomains: for single-subdomain diagnostics).
    pub guarded_most: Option<u64>,
    /// The largest pressure change of any particle in the step's last Jacobi sweep [Pa]
    /// (EISPH: how far the sweeps are from converged; ISPH: its first sweep; WCSPH: 0).
    pub sweep_change: f64,
}

/// The figures of the fluid particles a step has advanced, and the first that went
/// non-finite.
struct Tally {
    stats: StepStats,
    bad: Option<usize>,
}

impl Tally {
    fn new(dt: f64) -> Self {
        Self { stats: StepStats { dt, ..Default::default() }, bad: None }
    }

    /// Fluid particle `i` now moves at `u` after accelerating at `a`.
    fn add(&mut self, i: usize, u2: f64, a2: f64, finite: bool, mass: f64) {
        if !(finite && u2.is_finite() && a2.is_finite()) && self.bad.is_none() {
            self.bad = Some(i);
        }
        self.stats.max_speed = self.stats.max_speed.max(u2);
        self.stats.max_accel = self.stats.max_accel.max(a2);
        self.stats.kinetic_energy += 0.5 * mass * u2;
    }

    /// The step's figures, or the diagnosis of the first non-finite particle (`what`).
    fn finish<const D: usize>(
        self,
        ps: &Particles<D>,
        step: u64,
        time: f64,
        what: &str,
    ) -> Result<StepStats, SolverError> {
        if let Some(i) = self.bad {
            return Err(SolverError::Unstable {
                step,
                time,
                what: what.into(),
                id: ps.id[i],
                pos: ps.pos[i].0.to_vec(),
            });
        }
        let mut stats = self.stats;
        stats.max_speed = stats.max_speed.sqrt();
        stats.max_accel = stats.max_accel.sqrt();
        Ok(stats)
    }
}

/// Per-step scratch arrays, owned by the solver and reused every step.
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch<const D: usize> {
    vel_star: Vec<Vector<D>>,
    pub(crate) source: Vec<f64>,
    p_next: Vec<f64>,
    acc: Vec<Vector<D>>,
    /// Normal speed the wall guard took from each fluid particle this step.
    guard: Vec<f64>,
    /// WCSPH: the state at the start of the step.
    x0: Vec<Vector<D>>,
    u0: Vec<Vector<D>>,
    rho0: Vec<f64>,
}

pub struct Solver<const D: usize> {
    params: Params,
    pub(crate) consts: Constants,
    pub sub: Subdomain<D>,
    pub(crate) scratch: Scratch<D>,
    time: f64,
    pub(crate) steps: u64,
    dt_next: f64,
    last: StepStats,
    pub(crate) pool: Option<Arc<ThreadPool>>,
    recorder: Option<Arc<dyn Recorder>>,
    pub(crate) krylov: Krylov,
    last_solve: SolveReport,
    /// Krylov iterations of all ISPH solves so far.
    solve_iterations: u64,
    /// WCSPH: ρ has been set from the initial pressure (it is a state variable there).
    wcsph_ready: bool,
    /// max |Δp| of the owned particles in the last Jacobi sweep [Pa].
    sweep_change: f64,
}

/// max_i |new_i − old_i| over `old`'s entries.
fn largest_change(old: &[f64], new: &[f64]) -> f64 {
    old.iter().zip(new).map(|(a, b)| (b - a).abs()).fold(0.0, f64::max)
}

/// Fills the halo part of a stage's output from its border part (through the neighbours).
type HaloFill<'a, O> = &'a mut dyn FnMut(O, O) -> Result<(), String>;

/// How one stage runs: on which pool, recorded where, and with which exchange.
struct StageRun<'a> {
    pool: Option<&'a ThreadPool>,
    recorder: Option<&'a dyn Recorder>,
    parallel: bool,
}

impl StageRun<'_> {
    /// Runs `compute` over the stage's blocks and exchanges its output: border blocks
    /// first, then the interior blocks on the pool while the calling thread hands the
    /// border values to the neighbours and fills the halo (DESIGN §5). Without `exchange`
    /// all blocks run at once and nothing is packed.
    fn run<O, F>(
        &self,
        name: &'static str,
        blocks: StageBlocks<'_>,
        out: O,
        compute: &F,
        exchange: Option<HaloFill<'_, O>>,
    ) -> Result<(), String>
    where
        O: Split,
        F: Fn(&BlockNeighbours, O) + Sync,
    {
        let recorder = self.recorder;
        let record = |group: Group, b: &BlockNeighbours, start: Instant| {
            if let Some(r) = recorder {
                r.task(name, group, b.range().start, b.range().len(), start, Instant::now());
            }
        };
        let interior_task = |b: &BlockNeighbours, o: O| {
            let start = Instant::now();
            compute(b, o);
            record(Group::Interior, b, start);
        };
        let border_task = |b: &BlockNeighbours, o: O| {
            let start = Instant::now();
            compute(b, o);
            record(Group::Border, b, start);
        };
        let (owned, halo) = out.split(blocks.n_owned);
        let (interior, border) = owned.split(blocks.n_interior);
        let parallel = self.parallel;
        let in_pool = |job: &mut (dyn FnMut() + Send)| match self.pool {
            Some(p) => p.install(job),
            None => job(),
        };
        let Some(exchange) = exchange else {
            let (mut interior, mut border) = (Some(interior), Some(border));
            in_pool(&mut || {
                if let (Some(i), Some(b)) = (interior.take(), border.take()) {
                    for_blocks(parallel, blocks.border, blocks.n_interior, b, &border_task);
                    for_blocks(parallel, blocks.interior, 0, i, &interior_task);
                }
            });
            return Ok(());
        };
        let border = lend(border, |b| {
            let mut b = Some(b);
            in_pool(&mut || {
                if let Some(b) = b.take() {
                    for_blocks(parallel, blocks.border, blocks.n_interior, b, &border_task)
                }
            })
        });
        let exchange_job = move || {
            let start = Instant::now();
            let result = exchange(border, halo);
            if let Some(r) = recorder {
                r.exchange(name, start, Instant::now());
            }
            result
        };
        match self.pool {
            Some(p) => p.in_place_scope(move |s| {
                s.spawn(move |_| for_blocks(parallel, blocks.interior, 0, interior, &interior_task));
                exchange_job()
            }),
            None => rayon::in_place_scope(move |s| {
                s.spawn(move |_| for_blocks(parallel, blocks.interior, 0, interior, &interior_task));
                exchange_job()
            }),
        }
    }
}

/// The blocks of a stage, split at the interior/border boundary of storage.
#[derive(Clone, Copy)]
pub struct StageBlocks<'a> {
    pub interior: &'a [BlockNeighbours],
    pub border: &'a [BlockNeighbours],
    pub n_interior: usize,
    pub n_owned: usize,
}

impl<const D: usize> Solver<D> {
    /// A single-subdomain solver over `particles`; the cell grid has edge r_c, aligned to
    /// `origin`, and covers `[lo, hi]` (particles outside are clamped into border cells).
    /// Cells, lists and ⟨ρ⟩ of the initial state are ready, so probes and output at t = 0
    /// see a consistent state.
    pub fn new(params: Params, particles: Particles<D>, origin: Vector<D>, lo: Vector<D>, hi: Vector<D>) -> Self {
        let mut s = Self::unprepared(params, particles, origin, lo, hi);
        s.prepare(&mut Local).expect("a single subdomain has nothing to exchange");
        s
    }

    /// A solver whose subdomain layout the caller sets ([`Subdomain::set_layout`]) before
    /// calling [`Self::prepare`] with its exchange.
    pub fn unprepared(
        params: Params,
        particles: Particles<D>,
        origin: Vector<D>,
        lo: Vector<D>,
        hi: Vector<D>,
    ) -> Self {
        let consts = params.constants(D);
        let grid = CellGrid::covering(origin, consts.kernel.support(), lo, hi);
        let dt_next = params.dt_for(0.0, params.gravity_at(0.0));
        Self {
            params,
            consts,
            sub: Subdomain::new(particles, grid),
            scratch: Scratch::default(),
            time: 0.0,
            steps: 0,
            dt_next,
            last: StepStats::default(),
            pool: None,
            recorder: None,
            krylov: Krylov::default(),
            last_solve: SolveReport::default(),
            solve_iterations: 0,
            wcsph_ready: false,
            sweep_change: 0.0,
        }
    }

    /// Run the stages on `pool` (default: the global rayon pool).
    pub fn set_pool(&mut self, pool: Arc<ThreadPool>) {
        self.pool = Some(pool);
    }

    /// Report every task and exchange to `recorder`.
    pub fn set_recorder(&mut self, recorder: Arc<dyn Recorder>) {
        self.recorder = Some(recorder);
    }

    /// Distributes and builds the lists of the current state, and its ⟨ρ⟩.
    /// Under WCSPH, where ρ is a state variable, ρ comes from the initial pressure instead.
    pub fn prepare(&mut self, ex: &mut dyn Exchange<D>) -> Result<(), SolverError> {
        self.neighbours(ex)?;
        match self.params.wcsph() {
            Some(w) if !self.wcsph_ready => {
                let n = self.sub.n_owned();
                let ps = &mut self.sub.particles;
                for i in 0..n {
                    if ps.kind[i] != Kind::Dummy {
                        let p = if ps.kind[i] == Kind::Wall { ps.p[i].max(0.0) } else { ps.p[i] };
                        ps.rho[i] = w.density(&self.consts, p);
                        ps.p[i] = w.pressure(&self.consts, ps.rho[i]);
                    }
                }
                self.wcsph_ready = true;
                // walls' fresh ρ reach the halo with the next redistribution
                self.neighbours(ex)?;
                self.wcsph_dummies(ex, &w)?;
            }
            Some(_) => {}
            None => self.refresh_density(),
        }
        Ok(())
    }

    /// Krylov iterations of all ISPH solves so far (zero for the other models).
    pub fn solve_iterations(&self) -> u64 {
        self.solve_iterations
    }

    /// How the last ISPH solve went (zero otherwise).
    pub fn last_solve(&self) -> SolveReport {
        self.last_solve
    }

    pub fn params(&self) -> &Params {
        &self.params
    }

    pub fn constants(&self) -> &Constants {
        &self.consts
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The Δt the next step will take.
    pub fn next_dt(&self) -> f64 {
        self.dt_next
    }

    pub fn last_stats(&self) -> StepStats {
        self.last
    }

    pub fn particles(&self) -> &Particles<D> {
        &self.sub.particles
    }

    /// Advances one time step of a single subdomain.
    pub fn step(&mut self) -> Result<StepStats, SolverError> {
        self.step_with(&mut Local)
    }

    /// Advances one time step, talking to the other subdomains through `ex`:
    /// density + predict → source term + first sweep → K − 1 sweeps → correct →
    /// neighbours. The neighbour search belongs to the next step; doing it at the end
    /// leaves the cells of the new positions ready for probes.
    pub fn step_with(&mut self, ex: &mut dyn Exchange<D>) -> Result<StepStats, SolverError> {
        let dt = self.dt_next;
        let g = Vector::<D>::vertical(-self.params.gravity_at(self.time));
        let mut stats = match self.params.pressure {
            PressureModel::Eisph => {
                self.density_predict(ex, g, dt)?;
                self.source_sweep(ex, g, dt)?;
                for _ in 1..self.params.sweeps.max(1) {
                    self.pressure_sweep(ex, g, dt)?;
                }
                self.correct(dt)?
            }
            PressureModel::Isph { tolerance, max_iterations } => {
                self.density_predict(ex, g, dt)?;
                self.source_sweep(ex, g, dt)?;
                self.last_solve = self.isph_solve(ex, g, tolerance, max_iterations)?;
                self.solve_iterations += self.last_solve.iterations as u64;
                self.correct(dt)?
            }
            PressureModel::Wcsph { .. } => {
                let w = self.params.wcsph().expect("the model is WCSPH");
                self.wcsph_advance(ex, &w, g, dt)?
            }
        };
        stats.sweep_change = if self.params.wcsph().is_some() { 0.0 } else { self.sweep_change };
        let mut extremes = [stats.max_speed, stats.max_accel, stats.sweep_change];
        ex.max(&mut extremes).map_err(|m| self.exchange_error(m))?;
        [stats.max_speed, stats.max_accel, stats.sweep_change] = extremes;
        self.time += dt;
        self.steps += 1;
        self.dt_next = self.params.dt_for(stats.max_speed, stats.max_accel);
        self.neighbours(ex)?;
        if let Some(w) = self.params.wcsph() {
            self.wcsph_dummies(ex, &w)?;
        }
        let mut sums = [stats.kinetic_energy, self.sub.n_owned() as f64, stats.guarded as f64];
        ex.sum(&mut sums).map_err(|m| self.exchange_error(m))?;
        stats.kinetic_energy = sums[0];
        stats.particles = sums[1] as usize;
        stats.guarded = sums[2] as usize;
        self.last = stats;
        Ok(stats)
    }

    fn exchange_error(&self, message: String) -> SolverError {
        SolverError::Exchange { step: self.steps, message }
    }

    /// Migration and halo (through `ex`), sort, cell table, neighbour lists and dummy
    /// links; scratch sized to the stored particles.
    pub fn neighbours(&mut self, ex: &mut dyn Exchange<D>) -> Result<(), SolverError> {
        let start = Instant::now();
        ex.redistribute(&mut self.sub).map_err(|m| self.exchange_error(m))?;
        let support2 = self.consts.kernel.support2();
        match self.pool.clone() {
            Some(p) => p.install(|| self.sub.build_lists(support2)),
            None => self.sub.build_lists(support2),
        }
        if let Some(r) = &self.recorder {
            r.exchange("neighbours", start, Instant::now());
        }
        let n = self.sub.particles.len();
        let s = &mut self.scratch;
        s.vel_star.resize(n, Vector::ZERO);
        s.source.resize(n, 0.0);
        s.p_next.resize(n, 0.0);
        s.acc.resize(n, Vector::ZERO);
        s.guard.resize(n, 0.0);
        Ok(())
    }

    /// ⟨ρ⟩ of the owned particles at their current positions, for output and probes (the
    /// step computes it again with the predictor; nothing is exchanged).
    pub fn refresh_density(&mut self) {
        if self.params.wcsph().is_some() {
            return; // ρ is a state variable there
        }
        let c = self.consts;
        let run = StageRun { pool: self.pool.as_deref(), recorder: None, parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos) = (&ps.kind, &ps.pos);
        let _ = run.run(
            "density",
            blocks,
            &mut ps.rho[..],
            &|b, out: &mut [f64]| stages::density(&c, b, kind, pos, out),
            None,
        );
    }

    /// Stages 1 and 2: ⟨ρ⟩ and u* of owned particles in one pass, then both of the halo.
    pub fn density_predict(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>, dt: f64) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            StageRun { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel) = (&ps.kind, &ps.pos, &ps.vel);
        let halo = ex.has_halo();
        let mut x = |b: (&mut [f64], &mut [Vector<D>]), h: (&mut [f64], &mut [Vector<D>])| {
            ex.exchange_density_velocity(b.0, b.1, h.0, h.1)
        };
        let exchange: Option<HaloFill<'_, (&mut [f64], &mut [Vector<D>])>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "density_predict",
            blocks,
            (&mut ps.rho[..], &mut self.scratch.vel_star[..]),
            &|b, out| stages::density_predict(&c, b, kind, pos, vel, g, dt, out),
            exchange,
        );
        r.map_err(|m| self.exchange_error(m))
    }

    /// Stages 3 and 4: B and the first Jacobi sweep of owned particles in one pass, then p
    /// of the halo.
    pub fn source_sweep(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>, dt: f64) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            StageRun { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let n_owned = self.sub.n_owned();
        let (blocks, parent, ps) = self.sub.stage_view_mut();
        let (kind, pos, rho, p) = (&ps.kind, &ps.pos, &ps.rho, &ps.p);
        let vel_star = &self.scratch.vel_star;
        let halo = ex.has_halo();
        let mut x =
            |b: (&mut [f64], &mut [f64]), h: (&mut [f64], &mut [f64])| ex.exchange_f64(Field::Pressure, b.1, h.1);
        let exchange: Option<HaloFill<'_, (&mut [f64], &mut [f64])>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "source_sweep",
            blocks,
            (&mut self.scratch.source[..], &mut self.scratch.p_next[..]),
            &|b, out| stages::source_sweep(&c, b, kind, pos, vel_star, rho, p, parent, g, dt, out),
            exchange,
        );
        self.sweep_change = largest_change(&ps.p[..n_owned], &self.scratch.p_next);
        std::mem::swap(&mut ps.p, &mut self.scratch.p_next);
        r.map_err(|m| self.exchange_error(m))
    }

    /// Stage 4 after the first sweep: p → p_next for owned particles, the halo's p_next
    /// from the neighbours, then swap.
    pub fn pressure_sweep(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>, dt: f64) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            StageRun { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let n_owned = self.sub.n_owned();
        let (blocks, parent, ps) = self.sub.stage_view_mut();
        let (kind, pos, rho, p) = (&ps.kind, &ps.pos, &ps.rho, &ps.p);
        let (vel_star, source) = (&self.scratch.vel_star[..], &self.scratch.source[..]);
        let halo = ex.has_halo();
        let mut x = |b: &mut [f64], h: &mut [f64]| ex.exchange_f64(Field::Pressure, b, h);
        let exchange: Option<HaloFill<'_, &mut [f64]>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "pressure_sweep",
            blocks,
            &mut self.scratch.p_next[..],
            &|b, out: &mut [f64]| {
                stages::pressure_sweep(&c, b, kind, pos, rho, p, (vel_star, source), parent, g, dt, out)
            },
            exchange,
        );
        self.sweep_change = largest_change(&ps.p[..n_owned], &self.scratch.p_next);
        std::mem::swap(&mut ps.p, &mut self.scratch.p_next);
        r.map_err(|m| self.exchange_error(m))
    }

    /// Stage 5: u = u* − Δt ⟨∇p/ρ⟩, x += Δt u for owned fluid particles; returns this
    /// subdomain's figures (maxima before the global reduction) and fails on a
    /// non-finite velocity.
    pub fn correct(&mut self, dt: f64) -> Result<StepStats, SolverError> {
        let c = self.consts;
        let run =
            StageRun { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos, rho, p) = (&ps.kind, &ps.pos, &ps.rho, &ps.p);
        let vel_star = &self.scratch.vel_star;
        run.run(
            "correct",
            blocks,
            (&mut self.scratch.acc[..], &mut self.scratch.guard[..]),
            &|b, out| stages::pressure_acceleration(&c, b, kind, pos, rho, p, vel_star, dt, out),
            None,
        )
        .map_err(|m| SolverError::Exchange { step: self.steps, message: m })?;
        let n = self.sub.n_owned();
        let ps = &mut self.sub.particles;
        let (vs, acc, guard) = (&self.scratch.vel_star, &self.scratch.acc, &self.scratch.guard);
        let mut tally = Tally::new(dt);
        let mut most = 0.0;
        for i in 0..n {
            if ps.kind[i] != Kind::Fluid {
                continue;
            }
            if guard[i] > 0.0 {
                tally.stats.guarded += 1;
                if guard[i] > most {
                    most = guard[i];
                    tally.stats.guarded_most = Some(ps.id[i]);
                }
            }
            let u = vs[i] + acc[i] * dt;
            let a = (u - ps.vel[i]) * (1.0 / dt);
            ps.vel[i] = u;
            ps.pos[i] += u * dt;
            tally.add(i, u.norm2(), a.norm2(), true, c.mass);
        }
        tally.finish(ps, self.steps, self.time, "non-finite velocity")
    }

    /// WCSPH dummies: p_d = p_w + ρ0 g·(x_d − x_w) of their wall particle (0 for a dry
    /// wall, as in the EISPH sweep) and ρ_d from the equation of state; the halo's p from
    /// the neighbours, its dummies' ρ from that p.
    fn wcsph_dummies(&mut self, ex: &mut dyn Exchange<D>, w: &Wcsph) -> Result<(), SolverError> {
        let c = self.consts;
        let g = Vector::<D>::vertical(-self.params.gravity_at(self.time));
        let n = self.sub.n_owned();
        let n_interior = self.sub.n_interior();
        let (_, parent, ps) = self.sub.stage_view_mut();
        for i in 0..n {
            if ps.kind[i] == Kind::Dummy {
                let pw = ps.p[parent[i] as usize];
                ps.p[i] = if pw != 0.0 {
                    (pw + c.rho0 * g.dot(ps.pos[i] - ps.pos[parent[i] as usize])).max(0.0)
                } else {
                    0.0
                };
                ps.rho[i] = w.density(&c, ps.p[i]);
            }
        }
        if ex.has_halo() {
            let (owned, halo) = ps.p.split_at_mut(n);
            ex.exchange_f64(Field::Pressure, &owned[n_interior..], halo).map_err(|m| self.exchange_error(m))?;
            let ps = &mut self.sub.particles;
            for i in n..ps.len() {
                if ps.kind[i] == Kind::Dummy {
                    ps.rho[i] = w.density(&c, ps.p[i]);
                }
            }
        }
        Ok(())
    }

    /// One WCSPH step, the symplectic predictor–corrector of DualSPHysics (Monaghan 1989;
    /// Gómez-Gesteira et al. 2012): rates at step n, a half step of every owned particle,
    /// ρ and u of the halo's half step from the neighbours (x of the halo from its own u),
    /// rates at n + ½, then
    ///
    /// ```text
    /// u^{n+1} = u^n + Δt a^{n+½},  x^{n+1} = x^n + Δt (u^n + u^{n+1})/2,  ρ^{n+1} = ρ^n + Δt dρ^{n+½}
    /// ```
    ///
    /// (walls keep ρ ≥ ρ0; dummies keep the pressure of the step's start). A one-pass
    /// update (u and ρ from the rates at n) is unstable on the acoustic modes: still water
    /// at dx = 0.05 lost 36 % of its pressure accuracy in 3 s at Δt = 0.2 h/c0.
    fn wcsph_advance(
        &mut self,
        ex: &mut dyn Exchange<D>,
        w: &Wcsph,
        g: Vector<D>,
        dt: f64,
    ) -> Result<StepStats, SolverError> {
        let n = self.sub.n_owned();
        let n_interior = self.sub.n_interior();
        let total = self.sub.particles.len();
        let c = self.consts;
        // rates at n
        self.wcsph_rates(w, g)?;
        let s = &mut self.scratch;
        s.x0.clear();
        s.u0.clear();
        s.rho0.clear();
        let ps = &mut self.sub.particles;
        s.x0.extend_from_slice(&ps.pos[..total]);
        s.u0.extend_from_slice(&ps.vel[..total]);
        s.rho0.extend_from_slice(&ps.rho[..total]);
        let half = 0.5 * dt;
        for i in 0..n {
            match ps.kind[i] {
                Kind::Dummy => {}
                Kind::Wall => ps.rho[i] = (ps.rho[i] + half * s.source[i]).max(c.rho0),
                Kind::Fluid => {
                    ps.pos[i] += ps.vel[i] * half;
                    ps.vel[i] += s.acc[i] * half;
                    ps.rho[i] += half * s.source[i];
                }
            }
        }
        if ex.has_halo() {
            for i in n..total {
                if ps.kind[i] == Kind::Fluid {
                    ps.pos[i] += ps.vel[i] * half;
                }
            }
            let (rho_owned, rho_halo) = ps.rho.split_at_mut(n);
            let (vel_owned, vel_halo) = ps.vel.split_at_mut(n);
            ex.exchange_density_velocity(&rho_owned[n_interior..], &vel_owned[n_interior..], rho_halo, vel_halo)
                .map_err(|m| SolverError::Exchange { step: self.steps, message: m })?;
        }
        for i in 0..total {
            match ps.kind[i] {
                Kind::Dummy => {}
                Kind::Wall => ps.p[i] = w.pressure(&c, ps.rho[i].max(c.rho0)),
                Kind::Fluid => ps.p[i] = c.clamp(w.pressure(&c, ps.rho[i])),
            }
        }
        // rates at n + ½, then the step from n
        self.wcsph_rates(w, g)?;
        let ps = &mut self.sub.particles;
        let s = &self.scratch;
        let mut tally = Tally::new(dt);
        for i in 0..n {
            match ps.kind[i] {
                Kind::Dummy => {}
                Kind::Wall => {
                    ps.rho[i] = (s.rho0[i] + dt * s.source[i]).max(c.rho0);
                    ps.p[i] = w.pressure(&c, ps.rho[i]);
                }
                Kind::Fluid => {
                    let u = s.u0[i] + s.acc[i] * dt;
                    ps.vel[i] = u;
                    ps.pos[i] = s.x0[i] + (s.u0[i] + u) * half;
                    ps.rho[i] = s.rho0[i] + dt * s.source[i];
                    ps.p[i] = c.clamp(w.pressure(&c, ps.rho[i]));
                    tally.add(i, u.norm2(), s.acc[i].norm2(), ps.rho[i].is_finite(), c.mass);
                }
            }
        }
        tally.finish(ps, self.steps, self.time, "non-finite velocity or density")
    }

    /// WCSPH rates of the owned particles from the stored state: acceleration into
    /// `scratch.acc`, dρ/dt into `scratch.source`.
    fn wcsph_rates(&mut self, w: &Wcsph, g: Vector<D>) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            StageRun { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel, rho, p) = (&ps.kind, &ps.pos, &ps.vel, &ps.rho, &ps.p);
        run.run(
            "wcsph_rates",
            blocks,
            (&mut self.scratch.acc[..], &mut self.scratch.source[..]),
            &|b, out| stages::wcsph_rates(&c, w, b, kind, pos, vel, rho, p, g, out),
            None,
        )
        .map_err(|m| SolverError::Exchange { step: self.steps, message: m })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::CellTable;
    use std::sync::{Condvar, Mutex};
    use std::time::Duration;

    /// Counts the finished interior tasks and wakes whoever waits for them.
    #[derive(Default)]
    struct Counter {
        interior_done: Mutex<usize>,
        changed: Condvar,
        border_after_exchange: Mutex<bool>,
        exchanging: Mutex<bool>,
    }

    impl Recorder for Counter {
        fn task(&self, _: &'static str, group: Group, _: usize, _: usize, _: Instant, _: Instant) {
            match group {
                Group::Interior => {
                    *self.interior_done.lock().unwrap() += 1;
                    self.changed.notify_all();
                }
                Group::Border => {
                    if *self.exchanging.lock().unwrap() {
                        *self.border_after_exchange.lock().unwrap() = true;
                    }
                }
            }
        }

        fn exchange(&self, _: &'static str, _: Instant, _: Instant) {}
    }

    /// Blocks of two particles each over 8 owned particles in one cell (4 interior, 4 border).
    fn blocks() -> Vec<BlockNeighbours> {
        let grid = CellGrid::<1>::from_box(Vector::ZERO, 1.0, [0], [1]);
        let cell_of = vec![0u32; 8];
        let mut table = CellTable::default();
        table.rebuild(1, &cell_of);
        let pos: Vec<Vector<1>> = (0..8).map(|i| Vector([0.1 * i as f64])).collect();
        (0..4)
            .map(|b| {
                let mut nb = BlockNeighbours::default();
                nb.rebuild(2 * b..2 * b + 2, &grid, &table, &cell_of, &pos, 1.0, |_| false);
                nb
            })
            .collect()
    }

    /// The exchange of a stage does not return before every interior task has finished: if
    /// the runner ran the interior blocks only after the exchange (no overlap), the exchange
    /// would time out. No timing decides it, only the order of events.
    fn interior_runs_while_exchange_waits(pool: Option<&ThreadPool>, parallel: bool) {
        let all = blocks();
        let blocks = StageBlocks { interior: &all[..2], border: &all[2..], n_interior: 4, n_owned: 8 };
        let counter = Counter::default();
        let stage = StageRun { pool, recorder: Some(&counter), parallel };
        let mut out = vec![f64::NAN; 10];
        let compute = |b: &BlockNeighbours, o: &mut [f64]| {
            for (k, v) in b.range().zip(o.iter_mut()) {
                *v = k as f64;
            }
        };
        let mut fill = |border: &mut [f64], halo: &mut [f64]| -> Result<(), String> {
            assert_eq!(border, &[4.0, 5.0, 6.0, 7.0], "border blocks are computed before they are sent");
            *counter.exchanging.lock().unwrap() = true;
            let mut done = counter.interior_done.lock().unwrap();
            while *done < 2 {
                let (d, timeout) = counter.changed.wait_timeout(done, Duration::from_secs(120)).unwrap();
                if timeout.timed_out() {
                    return Err("interior tasks did not run while the exchange waited".into());
                }
                done = d;
            }
            halo.copy_from_slice(&[-1.0, -2.0]);
            Ok(())
        };
        stage.run("test", blocks, out.as_mut_slice(), &compute, Some(&mut fill)).unwrap();
        assert_eq!(out, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, -1.0, -2.0]);
        assert!(!*counter.border_after_exchange.lock().unwrap(), "no border task after the exchange began");
    }

    #[test]
    fn interior_blocks_overlap_the_exchange_on_a_one_thread_pool() {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        interior_runs_while_exchange_waits(Some(&pool), false);
        interior_runs_while_exchange_waits(Some(&pool), true);
    }

    #[test]
    fn interior_blocks_overlap_the_exchange_on_the_global_pool() {
        interior_runs_while_exchange_waits(None, true);
    }
}
