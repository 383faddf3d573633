//! One subdomain's time stepping: the step is the list of stages of DESIGN §3.
//!
//! ```text
//! neighbours → density + predict → source term + first sweep → more sweeps → correct
//! ```
//!
//! (`passes = 2`, [`crate::fused`]: density, source term and first sweep in one pass, the
//! viscous term in the correction). Each stage runs as a task graph of the runtime
//! ([`eisph_runtime::stage`]): its border blocks, then their exchange with the neighbours
//! (ρ and p after the first pass, or ρ and u* after density + predict; p after each sweep;
//! [`crate::exchange::FIELDS`]) while the interior blocks run; migration comes with the
//! neighbour search at the end of the step. ISPH replaces the sweeps by a solve
//! ([`crate::isph`]), WCSPH the whole step ([`crate::wcsph`]).

use crate::correction::{self, GuardCuts};
use crate::error::{ExchangeError, SolverError};
use crate::exchange::{Exchange, Field, Local};
use crate::inflow::{Inflow, InflowTally};
use crate::isph::{self, Krylov, SolveReport};
use crate::neighbours::CellGrid;
use crate::outputs::{Optional, PerBlock};
use crate::params::{Params, PressureModel};
use crate::particles::{Kind, Particles};
use crate::piston::MovingWalls;
use crate::stages::{self, Constants};
use crate::subdomain::Subdomain;
use crate::sweeps::{self, SweepCount, SweepPolicy, largest_change_on};
pub use crate::tally::StepStats;
use crate::tally::advance;
use crate::vector::Vector;
use eisph_runtime::stage::{HaloFill, Recorder, Stage};
use rayon::ThreadPool;
use std::sync::Arc;
use std::time::Instant;

/// A stage's halo fill through the neighbours.
type Fill<'a, O> = HaloFill<'a, O, ExchangeError>;

/// Per-step scratch arrays, owned by the solver and reused every step. Buffers whose
/// lifetimes within a step do not overlap are one: `p_next` holds p/ρ² in the correction
/// (after the last sweep) and `source` |a|² (after the pressure is found).
#[derive(Clone, Debug, Default)]
pub(crate) struct Scratch<const D: usize> {
    pub(crate) vel_star: Vec<Vector<D>>,
    /// B, then in the correction |a|² of each fluid particle.
    pub(crate) source: Vec<f64>,
    /// The next sweep's p, then in the correction p/ρ² of every stored particle.
    pub(crate) p_next: Vec<f64>,
    /// WCSPH: the acceleration (empty for the other models).
    pub(crate) acc: Vec<Vector<D>>,
    /// The wall guard's figures of each block of the correction, and the blocks' first
    /// particles (one per block, not per particle).
    pub(crate) guard_cuts: Vec<GuardCuts>,
    pub(crate) block_starts: Vec<usize>,
    /// Particle shift of each fluid particle this step ([`crate::shifting`]; empty when
    /// shifting is off).
    pub(crate) shift: Vec<Vector<D>>,
    /// WCSPH: the state at the start of the step.
    pub(crate) x0: Vec<Vector<D>>,
    pub(crate) u0: Vec<Vector<D>>,
    pub(crate) rho0: Vec<f64>,
}

impl<const D: usize> Scratch<D> {
    /// Bytes held by the scratch arrays (capacity).
    fn bytes(&self) -> usize {
        let vectors = [&self.vel_star, &self.acc, &self.shift, &self.x0, &self.u0];
        let scalars = [&self.source, &self.p_next, &self.rho0];
        8 * D * vectors.iter().map(|v| v.capacity()).sum::<usize>()
            + 8 * scalars.iter().map(|v| v.capacity()).sum::<usize>()
            + self.guard_cuts.capacity() * std::mem::size_of::<GuardCuts>()
            + self.block_starts.capacity() * std::mem::size_of::<usize>()
    }
}

pub struct Solver<const D: usize> {
    pub(crate) params: Params,
    pub(crate) consts: Constants,
    pub sub: Subdomain<D>,
    pub(crate) scratch: Scratch<D>,
    pub(crate) time: f64,
    pub(crate) steps: u64,
    pub(crate) dt_next: f64,
    pub(crate) last: StepStats,
    pub(crate) pool: Option<Arc<ThreadPool>>,
    pub(crate) recorder: Option<Arc<dyn Recorder>>,
    pub(crate) krylov: Krylov,
    pub(crate) last_solve: SolveReport,
    /// Krylov iterations of all ISPH solves so far.
    pub(crate) solve_iterations: u64,
    /// WCSPH: ρ has been set from the initial pressure (it is a state variable there).
    pub(crate) wcsph_ready: bool,
    /// max |Δp| of the owned particles in the last Jacobi sweep [Pa].
    pub(crate) sweep_change: f64,
    /// EISPH: the sweeps of the steps so far.
    pub(crate) sweep_count: SweepCount,
    /// Inlets and sinks, stepped between the correction and the neighbour search.
    pub(crate) inflow: Inflow<D>,
    /// What the open boundaries did on this subdomain in the last step.
    pub(crate) last_inflow: InflowTally,
    /// Wall particles whose motion is prescribed (pistons); the others are fixed.
    pub(crate) moving: Vec<MovingWalls>,
    /// Wall time of the neighbour searches so far: migration, halo rebuild, sort and lists,
    /// waits included [s].
    pub(crate) neighbour_seconds: f64,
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
            sweep_count: SweepCount::default(),
            inflow: Inflow::default(),
            last_inflow: InflowTally::default(),
            moving: Vec::new(),
            neighbour_seconds: 0.0,
        }
    }

    /// The worker pool the stages run on (none: the global rayon pool).
    pub fn pool(&self) -> Option<&ThreadPool> {
        self.pool.as_deref()
    }

    /// Run the stages on `pool` (default: the global rayon pool).
    /// The scene's inlets and sinks (their initial buffer is among the particles).
    pub fn set_inflow(&mut self, inflow: Inflow<D>) {
        self.inflow = inflow;
    }

    pub fn inflow(&self) -> &Inflow<D> {
        &self.inflow
    }

    /// Steps the open boundaries over the step from `t` that just ended (before the
    /// neighbour search, which migrates what they moved and made); the fastest inlet
    /// speed, for the next time step.
    fn advance_inflow(&mut self, ex: &dyn Exchange<D>, t: f64, dt: f64) -> f64 {
        if self.inflow.is_empty() {
            self.last_inflow = InflowTally::default();
            return 0.0;
        }
        let g = self.params.gravity_at(t + dt);
        let fluid = (self.consts.rho0, g);
        self.last_inflow = self.inflow.advance(&mut self.sub, (t, dt), fluid, &|x| ex.owns(x));
        let now = self.time;
        self.inflow.inlets.iter().map(|i| i.state(now, g).1.abs()).fold(0.0, f64::max)
    }

    /// Run the stages, and the subdomain's sort, on `pool` (the rank's workers).
    pub fn set_pool(&mut self, pool: Arc<ThreadPool>) {
        self.sub.set_pool(pool.clone());
        self.pool = Some(pool);
    }

    /// Move these wall particles by their prescribed motion (EISPH; see [`Self::move_walls`]).
    pub fn set_moving_walls(&mut self, moving: Vec<MovingWalls>) {
        (self.consts.moving_walls, self.moving) = (!moving.is_empty(), moving);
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

    /// EISPH: the Jacobi sweeps of the steps so far ([`crate::sweeps`]).
    pub fn sweep_count(&self) -> SweepCount {
        self.sweep_count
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

    /// Wall time of all neighbour searches so far ([`Self::neighbours`]) [s].
    pub fn neighbour_seconds(&self) -> f64 {
        self.neighbour_seconds
    }

    /// The bytes this solver's allocations hold (capacity), by what: the subdomain's
    /// ([`Subdomain::memory`]), the stages' scratch and the ISPH solver's vectors.
    pub fn memory(&self) -> Vec<(&'static str, usize)> {
        let mut m = self.sub.memory();
        m.push(("stage scratch", self.scratch.bytes()));
        m.push(("isph solver", self.krylov.bytes()));
        m
    }

    pub fn particles(&self) -> &Particles<D> {
        &self.sub.particles
    }

    /// Frees the lists and step scratch after the last step; a step after needs [`Solver::neighbours`].
    pub fn release_step_buffers(&mut self) {
        self.sub.release_lists();
        (self.scratch, self.krylov) = (Scratch::default(), Krylov::default());
    }

    /// Advances one time step of a single subdomain.
    pub fn step(&mut self) -> Result<StepStats, SolverError> {
        self.step_with(&mut Local)
    }

    /// Advances one time step, talking to the other subdomains through `ex`: density +
    /// predict → source term + first sweep (or the two-pass step's one pass) → more sweeps
    /// ([`crate::sweeps`]) → correct → neighbours. The neighbour search belongs to the next
    /// step; doing it at the end leaves the cells of the new positions ready for probes.
    pub fn step_with(&mut self, ex: &mut dyn Exchange<D>) -> Result<StepStats, SolverError> {
        assert!(!self.sub.lists_released(), "a step needs neighbour lists: neighbours() first");
        let dt = self.dt_next;
        let g = Vector::<D>::vertical(-self.params.gravity_at(self.time));
        let (mut stats, unstable) = match self.params.pressure {
            PressureModel::Eisph => {
                if self.consts.viscosity_in_correction {
                    self.density_source_sweep(ex, g, dt)?; // the two-pass step
                } else {
                    self.density_predict(ex, g, dt)?;
                    self.prescribe_wall_velocity(dt);
                    self.source_sweep(ex, g, dt)?;
                }
                let (policy, mut done) = (SweepPolicy::of(&self.params), 1);
                let n = self.sub.n_owned();
                while policy
                    .another(done, || sweeps::global_residual(ex, self.sweep_change, &self.sub.particles.p[..n]))
                    .map_err(|e| self.exchange_error(e))?
                {
                    self.pressure_sweep(ex, g, dt)?;
                    done += 1;
                }
                self.sweep_count.add(done);
                self.correct_step(dt)?
            }
            PressureModel::Isph { tolerance, max_iterations } => {
                self.density_predict(ex, g, dt)?;
                self.source_sweep(ex, g, dt)?;
                self.last_solve = self.isph_solve(ex, g, tolerance, max_iterations)?;
                self.solve_iterations += self.last_solve.iterations as u64;
                self.correct_step(dt)?
            }
            PressureModel::Wcsph { .. } => {
                let w = self.params.wcsph().expect("the model is WCSPH");
                self.wcsph_advance(ex, &w, g, dt)?
            }
        };
        stats.sweep_change = if self.params.wcsph().is_some() { 0.0 } else { self.sweep_change };
        let eisph = self.params.pressure == PressureModel::Eisph;
        // every subdomain learns whether any went non-finite, so all fail the same step
        let failed = f64::from(u8::from(unstable.is_some()));
        let on = (self.pool.as_deref(), self.sub.parallel());
        let largest_p = if eisph { sweeps::largest_on(on, &self.sub.particles.p[..self.sub.n_owned()]) } else { 0.0 };
        let mut extremes = [stats.max_speed, stats.max_accel, stats.sweep_change, largest_p, failed];
        ex.max(&mut extremes).map_err(|e| self.exchange_error(e))?;
        [stats.max_speed, stats.max_accel, stats.sweep_change] = [extremes[0], extremes[1], extremes[2]];
        if eisph {
            stats.sweeps = self.sweep_count.last;
            stats.sweep_residual = sweeps::relative_residual(stats.sweep_change, extremes[3]);
        }
        if extremes[4] > 0.0 {
            return Err(unstable.unwrap_or(SolverError::UnstableElsewhere { step: self.steps }));
        }
        self.move_walls(dt);
        let t = self.time;
        self.time += dt;
        self.steps += 1;
        let inflow_speed = self.advance_inflow(ex, t, dt);
        self.dt_next = self.params.dt_for(stats.max_speed.max(inflow_speed), stats.max_accel);
        self.neighbours(ex)?;
        if let Some(w) = self.params.wcsph() {
            self.wcsph_dummies(ex, &w)?;
        }
        let f = self.last_inflow;
        let mut sums = [
            stats.kinetic_energy,
            self.sub.n_owned() as f64,
            stats.guarded as f64,
            f.made as f64,
            f.entered as f64,
            f.dropped as f64,
            f.removed as f64,
        ];
        ex.sum(&mut sums).map_err(|e| self.exchange_error(e))?;
        stats.kinetic_energy = sums[0];
        stats.particles = sums[1] as usize;
        stats.guarded = sums[2] as usize;
        stats.inflow = InflowTally {
            made: sums[3] as usize,
            entered: sums[4] as usize,
            dropped: sums[5] as usize,
            removed: sums[6] as usize,
        };
        self.last = stats;
        Ok(stats)
    }

    /// u*_w of moving wall and dummy particles, owned and halo: their velocity U(t + Δt) at
    /// the end of the step (the predictor gave every wall u* = 0). The stages then read the
    /// wall's acceleration over the step as (u*_w − u_w)/Δt ([`stages`]).
    pub(crate) fn prescribe_wall_velocity(&mut self, dt: f64) {
        let t = self.time + dt;
        let ps = &self.sub.particles;
        for m in &self.moving {
            let mut u = Vector::<D>::ZERO;
            u[0] = m.motion.velocity(t);
            for i in 0..ps.len() {
                if ps.kind[i] != Kind::Fluid && m.ids.contains(&ps.id[i]) {
                    self.scratch.vel_star[i] = u;
                }
            }
        }
    }

    /// Moves owned moving wall and dummy particles rigidly by X(t + Δt) − X(t) along x and
    /// gives them the velocity U(t + Δt), both functions of time alone (the same bits on
    /// every rank); the neighbour search then migrates them like fluid.
    fn move_walls(&mut self, dt: f64) {
        let (t0, t1) = (self.time, self.time + dt);
        let n = self.sub.n_owned();
        let ps = &mut self.sub.particles;
        for m in &self.moving {
            let shift = m.motion.displacement(t1) - m.motion.displacement(t0);
            let mut u = Vector::<D>::ZERO;
            u[0] = m.motion.velocity(t1);
            for i in 0..n {
                if ps.kind[i] != Kind::Fluid && m.ids.contains(&ps.id[i]) {
                    ps.pos[i][0] += shift;
                    ps.vel[i] = u;
                }
            }
        }
    }

    pub(crate) fn exchange_error(&self, source: ExchangeError) -> SolverError {
        SolverError::Exchange { step: self.steps, source }
    }

    /// ISPH: the pressure of this step by BiCGStab ([`crate::isph`]); `p` holds the first
    /// sweep and the scratch the source term.
    fn isph_solve(
        &mut self,
        ex: &mut dyn Exchange<D>,
        g: Vector<D>,
        tolerance: f64,
        max_iterations: usize,
    ) -> Result<SolveReport, SolverError> {
        let step = self.steps;
        isph::Isph {
            sub: &mut self.sub,
            consts: &self.consts,
            krylov: &mut self.krylov,
            source: &self.scratch.source,
            vel_star: &self.scratch.vel_star,
            dt: self.dt_next,
            pool: self.pool.as_deref(),
        }
        .solve(ex, g, tolerance, max_iterations)
        .map_err(|source| SolverError::Exchange { step, source })
    }

    /// Migration and halo (through `ex`), sort, cell table, neighbour lists and dummy
    /// links; scratch sized to the stored particles.
    pub fn neighbours(&mut self, ex: &mut dyn Exchange<D>) -> Result<(), SolverError> {
        let start = Instant::now();
        ex.redistribute(&mut self.sub).map_err(|e| self.exchange_error(e))?;
        let support2 = self.consts.kernel.support2();
        match self.pool.clone() {
            Some(p) => p.install(|| self.sub.build_lists(support2)),
            None => self.sub.build_lists(support2),
        }
        let end = Instant::now();
        self.neighbour_seconds += (end - start).as_secs_f64();
        if let Some(r) = &self.recorder {
            r.exchange("neighbours", start, end);
        }
        let n = self.sub.particles.len();
        let wcsph = self.params.wcsph().is_some();
        let shifting = self.consts.shifting.is_some() && !wcsph;
        let s = &mut self.scratch;
        s.vel_star.resize(n, Vector::ZERO);
        s.source.resize(n, 0.0);
        s.p_next.resize(n, 0.0);
        s.acc.resize(if wcsph { n } else { 0 }, Vector::ZERO);
        s.shift.resize(if shifting { n } else { 0 }, Vector::ZERO);
        Ok(())
    }

    /// Rebuilds halo, lists and (WCSPH) dummy states after the subdomain's box changed
    /// between steps (a rebalance moved its faces and the particles it now owns arrived):
    /// what the end of the last step did, on the new box, so the next step is the same as
    /// without the move.
    pub fn relayout(&mut self, ex: &mut dyn Exchange<D>) -> Result<(), SolverError> {
        self.neighbours(ex)?;
        if let Some(w) = self.params.wcsph() {
            self.wcsph_dummies(ex, &w)?;
        }
        Ok(())
    }

    /// ⟨ρ⟩ of the owned particles at their current positions, for output and probes (the
    /// step computes it again with the predictor; nothing is exchanged).
    pub fn refresh_density(&mut self) {
        if self.params.wcsph().is_some() {
            return; // ρ is a state variable there
        }
        let c = self.consts;
        let run = Stage { pool: self.pool.as_deref(), recorder: None, parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos) = (&ps.kind, &ps.pos);
        let _ = run.run::<_, _, _, ExchangeError>(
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
            Stage { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel) = (&ps.kind, &ps.pos, &ps.vel);
        let halo = ex.has_halo();
        let mut x = |b: (&mut [f64], &mut [Vector<D>]), h: (&mut [f64], &mut [Vector<D>])| {
            ex.exchange_density_velocity(b.0, b.1, h.0, h.1)
        };
        let exchange: Option<Fill<'_, (&mut [f64], &mut [Vector<D>])>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "density_predict",
            blocks,
            (&mut ps.rho[..], &mut self.scratch.vel_star[..]),
            &|b, out| stages::density_predict(&c, b, kind, pos, vel, g, dt, out),
            exchange,
        );
        r.map_err(|e| self.exchange_error(e))
    }

    /// Stages 3 and 4: B and the first Jacobi sweep of owned particles in one pass, then p
    /// of the halo.
    pub fn source_sweep(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>, dt: f64) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            Stage { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (n_owned, on) = (self.sub.n_owned(), (self.pool.as_deref(), self.sub.parallel()));
        let (blocks, parent, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel, rho, p) = (&ps.kind, &ps.pos, &ps.vel, &ps.rho, &ps.p);
        let vel_star = &self.scratch.vel_star;
        let halo = ex.has_halo();
        let mut x =
            |b: (&mut [f64], &mut [f64]), h: (&mut [f64], &mut [f64])| ex.exchange_f64(Field::Pressure, b.1, h.1);
        let exchange: Option<Fill<'_, (&mut [f64], &mut [f64])>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "source_sweep",
            blocks,
            (&mut self.scratch.source[..], &mut self.scratch.p_next[..]),
            &|b, out| stages::source_sweep(&c, b, kind, pos, (vel, vel_star), rho, p, parent, g, dt, out),
            exchange,
        );
        self.sweep_change = largest_change_on(on, &ps.p[..n_owned], &self.scratch.p_next);
        std::mem::swap(&mut ps.p, &mut self.scratch.p_next);
        r.map_err(|e| self.exchange_error(e))
    }

    /// Stage 4 after the first sweep: p → p_next for owned particles, the halo's p_next
    /// from the neighbours, then swap.
    pub fn pressure_sweep(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>, dt: f64) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            Stage { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (n_owned, on) = (self.sub.n_owned(), (self.pool.as_deref(), self.sub.parallel()));
        let (blocks, parent, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel, rho, p) = (&ps.kind, &ps.pos, &ps.vel, &ps.rho, &ps.p);
        let (vel_star, source) = (&self.scratch.vel_star[..], &self.scratch.source[..]);
        let halo = ex.has_halo();
        let mut x = |b: &mut [f64], h: &mut [f64]| ex.exchange_f64(Field::Pressure, b, h);
        let exchange: Option<Fill<'_, &mut [f64]>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "pressure_sweep",
            blocks,
            &mut self.scratch.p_next[..],
            &|b, out: &mut [f64]| {
                stages::pressure_sweep(&c, b, kind, pos, rho, p, (vel, vel_star, source), parent, g, dt, out)
            },
            exchange,
        );
        self.sweep_change = largest_change_on(on, &ps.p[..n_owned], &self.scratch.p_next);
        std::mem::swap(&mut ps.p, &mut self.scratch.p_next);
        r.map_err(|e| self.exchange_error(e))
    }

    /// Stage 5 on a single subdomain: [`Self::correct_step`], failing on a non-finite
    /// velocity.
    pub fn correct(&mut self, dt: f64) -> Result<StepStats, SolverError> {
        match self.correct_step(dt)? {
            (_, Some(e)) => Err(e),
            (stats, None) => Ok(stats),
        }
    }

    /// Stage 5: u = u* − Δt ⟨∇p/ρ⟩, x += Δt u for owned fluid particles; returns this
    /// subdomain's figures (maxima before the global reduction) and the first particle
    /// whose velocity went non-finite, if one did.
    fn correct_step(&mut self, dt: f64) -> Result<(StepStats, Option<SolverError>), SolverError> {
        let c = self.consts;
        let run =
            Stage { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let on = (self.pool.as_deref(), self.sub.parallel());
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos, rho, p, vel) = (&ps.kind, &ps.pos, &ps.rho, &ps.p, &mut ps.vel);
        let s = &mut self.scratch;
        correction::pressure_over_density2(on, p, rho, &mut s.p_next);
        let (vel_star, p_over_rho2) = (&s.vel_star, &s.p_next);
        let shift = Optional((!s.shift.is_empty()).then_some(&mut s.shift[..]));
        s.block_starts.clear();
        s.block_starts.extend(blocks.interior.iter().chain(blocks.border).map(|b| b.range().start));
        s.guard_cuts.clear();
        s.guard_cuts.resize(s.block_starts.len(), GuardCuts::default());
        let cuts = PerBlock::new(&mut s.guard_cuts, &s.block_starts);
        run.run(
            "correct",
            blocks,
            ((&mut vel[..], &mut s.source[..]), (cuts, shift)),
            &|b, out| correction::pressure_acceleration(&c, b, kind, pos, rho, (p, p_over_rho2), vel_star, dt, out),
            None,
        )
        .map_err(|e: ExchangeError| SolverError::Exchange { step: self.steps, source: e })?;
        let n = self.sub.n_owned();
        let on = (self.pool.as_deref(), self.sub.parallel());
        let s = &self.scratch;
        let cuts = s.guard_cuts.iter().fold(GuardCuts::default(), |all, &b| all.then(b));
        let tally = advance(&mut self.sub.particles, n, (&s.source, cuts, &s.shift), (dt, c.mass), on);
        let ps = &self.sub.particles;
        Ok(tally.finish(ps, self.steps, self.time, "non-finite velocity"))
    }
}
