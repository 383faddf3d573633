//! The run driver: one step loop per rank, for every command.
//!
//! A [`Run`] is built once from a scene, a [`Comm`] and a [`RunConfig`]: it sets the scene
//! up ([`setup::build`]), cuts the slice grid over the ranks, keeps this rank's subdomain
//! and its worker pool, and steps it with [`Run::advance_until`]. Everything a command does
//! besides stepping is an [`Observer`] of that loop — snapshots, gauges, the progress bar
//! and the containment check of `eisph run`, the checks and meters of `eisph stress`, the
//! error samplers of `eisph study` — so each works on any number of ranks, in-process or
//! under MPI ([`on_ranks`]).
//!
//! Observers are called after every step in the order given, on every rank, so collective
//! operations (gathers for output, reductions for checks) line up; what only rank 0 does
//! (writing files, printing) it decides by `run.rank()`.

use crate::accounting::Accounting;
use crate::balance::Balancer;
use crate::checkpoint::{self, CheckpointError, Policy, RunState};
use crate::containment::Walls;
use crate::gauges::GaugeError;
use crate::output::OutputError;
use crate::scene::{Balance, Scene};
use crate::setup::{self, Domain, SetupError};
use eisph_decomposition::{DecompositionError, SliceGrid};
use eisph_physics::boundary::{Growth, WallSet};
use eisph_physics::inflow::InflowTally;
use eisph_physics::{Particles, Solver, SolverError, StepStats, Vector};
use eisph_ranks::{Decomposed, Split, decompose, layout, modelled_cost, owned_part};
use eisph_runtime::pool::{Pinning, available_cores, worker_pool};
use eisph_runtime::{Comm, CommError, CommStats, Trace};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum RunError {
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error(transparent)]
    Solver(#[from] SolverError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Gauge(#[from] GaugeError),
    #[error(transparent)]
    Comm(#[from] CommError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("decomposition: {0}")]
    Decomposition(#[from] DecompositionError),
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    #[error("{0}")]
    Options(String),
    /// A fault the run stops for ([`crate::faults`]).
    #[error("{0}")]
    Fault(String),
    #[error("internal error: {0}")]
    Invariant(String),
    #[error(
        "step {step} (t = {time:.6} s): {offender} — it went through the wall, and the scene's [checks] walls = \"error\" stops the run"
    )]
    ThroughWall { step: u64, time: f64, offender: crate::containment::Offender },
}

/// Whether an error of one rank only follows from another rank's (it saw that rank go),
/// so that the cause, not the knock-on, is reported.
pub trait KnockOn {
    fn is_knock_on(&self) -> bool;
}

impl KnockOn for RunError {
    fn is_knock_on(&self) -> bool {
        match self {
            RunError::Comm(CommError::Disconnected { .. }) => true,
            RunError::Solver(e) => e.is_knock_on(),
            _ => false,
        }
    }
}

/// How a run is spread over ranks and threads (the scene says what is simulated).
#[derive(Clone, Debug, Default)]
pub struct RunConfig {
    /// Columns × pieces per column (default: the scene's `[parallel]`, else
    /// [`Split::for_ranks`]).
    pub split: Option<Split>,
    /// Worker threads per rank (default: the cores of the cpuset shared by the ranks).
    pub threads: Option<usize>,
    /// Pin worker threads to cores (hwloc; a no-op without the feature).
    pub pin: bool,
    /// Record every task and message wait for a Chrome trace.
    pub trace: bool,
    /// Fail unless the run has exactly this many ranks (guards against an MPI mismatch).
    pub expect_ranks: Option<usize>,
    /// Overrides the scene's `[parallel] balance` and `rebalance_every`.
    pub balance: Option<Balance>,
    pub rebalance_every: Option<u64>,
    /// (rank, factor): that rank's steps take `factor` times their own time (benchmarks:
    /// a slower node, or a rank sharing its cores).
    pub slow_rank: Option<(usize, f64)>,
    /// Continue from the newest complete checkpoint in this output folder.
    pub restart: Option<PathBuf>,
    /// Write checkpoints into this output folder by this policy, and on SIGTERM/SIGINT.
    pub checkpoints: Option<(PathBuf, Policy)>,
}

/// Particle counts by kind.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
pub struct Counts {
    pub fluid: usize,
    pub wall: usize,
    pub dummy: usize,
    /// Water in inflow buffers ([`eisph_physics::inflow`]).
    pub inlet: usize,
    pub total: usize,
}

impl Counts {
    pub fn of(by_kind: [usize; 4]) -> Self {
        let [fluid, wall, dummy, inlet] = by_kind;
        Self { fluid, wall, dummy, inlet, total: fluid + wall + dummy + inlet }
    }

    /// After a step whose open boundaries did `f` (all ranks).
    fn after(self, f: &InflowTally) -> Self {
        Self::of([
            self.fluid + f.entered - f.removed,
            self.wall,
            self.dummy,
            self.inlet + f.made - f.entered - f.dropped,
        ])
    }
}

/// When [`Run::advance_until`] stops: at a simulated time, or after a number of steps,
/// whichever comes first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stop {
    pub end_time: f64,
    pub max_steps: Option<u64>,
}

impl Stop {
    /// Reached once less than a millionth of the next step is left to `end_time`.
    fn reached<const D: usize>(&self, solver: &Solver<D>) -> bool {
        solver.time() >= self.end_time - 1e-6 * solver.next_dt() || self.max_steps.is_some_and(|m| solver.steps() >= m)
    }
}

/// What an observer wants after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Control {
    Continue,
    /// End the loop after this step (every rank's observers must agree).
    Stop,
}

/// A hook on the step loop. Every rank calls the same hooks at the same steps.
pub trait Observer<C: Comm + ?Sized, const D: usize> {
    /// Before the first step, on the prepared initial state.
    fn start(&mut self, _run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        Ok(())
    }
    /// After each step, with its figures (summed and maximised over ranks).
    fn after_step(&mut self, run: &mut Run<'_, C, D>, stats: &StepStats) -> Result<Control, RunError>;
    /// After the last step, when the loop ended without an error (also when a signal
    /// ended it: [`Run::interrupted`]).
    fn finish(&mut self, _run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        Ok(())
    }
    /// The observer's name in a checkpoint; "" for one with nothing to keep.
    fn key(&self) -> &'static str {
        ""
    }
    /// Collective, at a checkpoint: what the observer needs to go on as if the run had not
    /// stopped (rank 0's bytes are kept; an observer whose state is spread over the ranks
    /// gathers it there).
    fn save(&mut self, _run: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        Ok(Vec::new())
    }
    /// Instead of [`Self::start`] in a run continued from a checkpoint, with what
    /// [`Self::save`] returned on rank 0 (the same bytes on every rank; `None` if the
    /// checkpoint has nothing under [`Self::key`]).
    fn resume(&mut self, _run: &mut Run<'_, C, D>, _state: Option<&[u8]>) -> Result<(), RunError> {
        Ok(())
    }
}

/// An observer's state as CBOR (bit-exact floats, NaN included).
pub fn encode_state<T: Serialize>(state: &T) -> Vec<u8> {
    let mut bytes = Vec::new();
    ciborium::into_writer(state, &mut bytes).expect("an observer state serialises");
    bytes
}

/// An observer's state from a checkpoint ([`encode_state`]).
pub fn decode_state<T: serde::de::DeserializeOwned>(key: &str, bytes: &[u8]) -> Result<T, RunError> {
    ciborium::from_reader(bytes)
        .map_err(|e| RunError::Invariant(format!("checkpoint: the state of `{key}` does not decode: {e}")))
}

/// One rank's run: its subdomain's solver, its link to the other ranks, the scene's
/// geometry, and the figures every command reports.
pub struct Run<'c, C: Comm + ?Sized, const D: usize> {
    pub solver: Solver<D>,
    ex: Decomposed<'c, C, D>,
    /// The box every particle started in.
    pub domain: Domain<D>,
    /// The walls, for containment checks.
    pub walls: Walls<D>,
    /// Particles of all ranks at the start, by kind.
    pub counts: Counts,
    pub split: Split,
    /// Worker threads of this rank.
    pub threads: usize,
    pub trace: Option<Arc<Trace>>,
    /// Messages and bytes this rank sent since it was built.
    pub traffic: CommStats,
    /// Wall time spent in steps (observers excluded) [s].
    pub step_seconds: f64,
    /// Per-rank accounting of the steps of this process ([`crate::accounting`]).
    pub accounting: Accounting,
    /// The load balancer: windows of measured times, the faces' iteration on rank 0.
    pub balancer: Balancer,
    /// Neighbours of a particle in the bulk, for the modelled cost.
    full_neighbourhood: f64,
    /// Every boundary particle as rules, and (lazy walls) the tiles made so far.
    wall_set: WallSet<D>,
    growth: Option<Growth>,
    /// [`Setup::wall_reach`] without travel [m].
    wall_reach: f64,
    /// What the open boundaries did over the run (all ranks).
    pub inflow: InflowTally,
    /// Wall time of the run before this process took it over from a checkpoint [s].
    pub wall_before: f64,
    /// The signal that ended the loop (after a checkpoint), if one did.
    pub interrupted: Option<i32>,
    /// The newest checkpoint this run wrote (rank 0).
    pub last_checkpoint: Option<PathBuf>,
    /// Checkpoints this process wrote, and the wall time they took (observers' saves
    /// included) [s].
    pub checkpoints_written: u64,
    pub checkpoint_seconds: f64,
    /// The step the run continued from, if it was restarted.
    pub restarted_at: Option<u64>,
    /// The step of the newest checkpoint, written or continued from.
    checkpointed_at: Option<u64>,
    checkpoints: Option<Checkpointing>,
    /// Observer states of the checkpoint this run continues from, until the loop starts.
    resumed: Option<BTreeMap<String, Vec<u8>>>,
    /// The start of this process's part of the run.
    segment_start: Instant,
}

/// Where and when a run checkpoints.
struct Checkpointing {
    out: PathBuf,
    policy: Policy,
    last: Instant,
    scene: serde_json::Value,
}

impl<'c, C: Comm + ?Sized, const D: usize> Run<'c, C, D> {
    /// Sets up `scene` on this rank of `comm`: every rank builds the whole initial state,
    /// cuts the same slice grid, keeps its part and prepares its lists and halo.
    pub fn new(comm: &'c mut C, scene: &Scene, cfg: &RunConfig) -> Result<Self, RunError> {
        let (rank, size) = (comm.rank(), comm.size());
        if let Some(want) = cfg.expect_ranks
            && want != size
        {
            return Err(RunError::Options(format!(
                "{} backend has {size} rank(s) where {want} were expected (a binary built against one MPI but launched by another runs as separate size-1 processes)",
                comm.backend()
            )));
        }
        if let Some((r, _)) = cfg.slow_rank
            && r >= size
        {
            return Err(RunError::Options(format!("--slow-rank names rank {r}, but the run has {size} rank(s)")));
        }
        let split = cfg.split.unwrap_or_else(|| Split::for_ranks(size, D));
        if split.ranks() != size {
            return Err(RunError::Options(format!(
                "a split of {} columns × {} pieces needs {} ranks, not {size}",
                split.columns,
                split.pieces,
                split.ranks()
            )));
        }
        let mut built = setup::build::<D>(scene)?;
        let mut loaded = match &cfg.restart {
            Some(out) => {
                let l = checkpoint::load::<D>(out)?;
                let want = checkpoint::scene_key(scene);
                if let Some(key) = checkpoint::first_difference(&l.state.scene, &want) {
                    return Err(CheckpointError::Mismatch {
                        dir: out.clone(),
                        why: format!(
                            "the scene differs at `{key}` (only the end time may change between a run and its restart)"
                        ),
                    }
                    .into());
                }
                Some(l)
            }
            None => None,
        };
        let counts = match &loaded {
            Some(l) => Counts::of(l.state.counts),
            None => Counts::of(built.particles.count_by_kind()),
        };
        let support = built.params.kernel(D).support();
        let reach = support / built.params.dx;
        let domain = built.domain;
        let global = built.grid();
        let wall_reach = built.wall_reach(0.0);
        // a restart on the same split keeps the faces the run had; otherwise cut afresh
        let kept = loaded.as_ref().and_then(|l| {
            let s = &l.state;
            (s.split == (split.columns, split.pieces))
                .then(|| SliceGrid::from_cuts(global.dims(), s.x_cuts.clone(), s.y_cuts.clone()).ok())
                .flatten()
        });
        let same_grid = kept.is_some();
        if let (Some(l), false) = (&loaded, same_grid) {
            // the checkpoint's particles replace the initial ones: all of them, to cut afresh
            built.particles = l.read_particles(|_| true)?;
        }
        let slices = match kept {
            Some(g) => g,
            None => decompose(&built.particles, &global, split)?,
        };
        let mine = match &loaded {
            // streamed from the files: this rank's particles only
            Some(l) if same_grid => l.read_particles(|x| slices.owner(global.local_coords(x)) == rank)?,
            _ => owned_part(&built.particles, &global, &slices, rank),
        };
        // the whole initial state is not needed past this rank's part (nor held while the
        // lists are first built, the peak of the run)
        drop(std::mem::take(&mut built.particles));
        let walls = Walls::new(scene, &built.params, domain, built.walls.site().cloned().map(Arc::new));
        let (wall_set, mut growth) = (built.walls, built.growth);
        let mut solver = Solver::unprepared(built.params, mine, Vector::ZERO, domain.lo, domain.hi);
        solver.set_inflow(built.inflow);
        solver.set_moving_walls(wall_set.moving());
        if let Some(l) = &loaded {
            let mismatch =
                |why: String| CheckpointError::Mismatch { dir: cfg.restart.clone().unwrap_or_default(), why };
            solver.restore_state(&l.state.solver).map_err(|e| mismatch(e.to_string()))?;
            let fits = match (growth.as_mut(), &l.state.tiles) {
                (Some(g), Some(bits)) => g.resume(bits),
                (None, None) => true,
                _ => false,
            };
            if !fits {
                return Err(mismatch("its lazy-wall tiles do not fit the scene's walls".into()).into());
            }
        }
        let (grid, border) = layout(&global, &slices.plan(rank));
        solver.sub.set_layout(grid, border);
        let in_process = comm.backend() == "in-process";
        let threads = cfg.threads.unwrap_or_else(|| (available_cores() / if in_process { size } else { 1 }).max(1));
        let pinning = if cfg.pin {
            Pinning::Cores { offset: if in_process { rank * threads } else { 0 } }
        } else {
            Pinning::None
        };
        let pool =
            Arc::new(worker_pool(rank, threads, pinning).map_err(|e| RunError::Options(format!("worker pool: {e}")))?);
        solver.set_pool(pool);
        // Ranks of one process share the trace epoch: set it after a barrier.
        comm.barrier()?;
        let trace = cfg.trace.then(|| Arc::new(Trace::new(rank, Instant::now())));
        if let Some(t) = &trace {
            solver.set_recorder(t.clone());
        }
        let par = scene.parallel.unwrap_or_default();
        let slow = cfg.slow_rank.filter(|&(r, _)| r == rank).map_or(1.0, |(_, f)| f);
        let mut balancer = Balancer::new(
            cfg.balance.unwrap_or(par.balance),
            cfg.rebalance_every.unwrap_or(par.rebalance_every),
            split.columns,
            rank == 0,
            slow,
            size > 1,
        );
        let full_neighbourhood = if D == 2 {
            std::f64::consts::PI * reach * reach
        } else {
            4.0 / 3.0 * std::f64::consts::PI * reach.powi(3)
        };
        if let Some(l) = loaded.as_mut() {
            balancer.resume(std::mem::take(&mut l.state.balancer), same_grid);
        }
        let mut ex = Decomposed::new(comm, slices, global);
        solver.prepare(&mut ex)?;
        ex.comm().take_stats();
        let checkpoints = cfg.checkpoints.as_ref().map(|(out, policy)| Checkpointing {
            out: out.clone(),
            policy: *policy,
            last: Instant::now(),
            scene: checkpoint::scene_key(scene),
        });
        let mut run = Self {
            solver,
            ex,
            domain,
            walls,
            counts,
            split,
            threads,
            trace,
            traffic: CommStats::default(),
            step_seconds: 0.0,
            accounting: Accounting::default(),
            balancer,
            full_neighbourhood,
            wall_set,
            growth,
            wall_reach,
            inflow: InflowTally::default(),
            wall_before: 0.0,
            interrupted: None,
            last_checkpoint: None,
            checkpoints_written: 0,
            checkpoint_seconds: 0.0,
            restarted_at: None,
            checkpointed_at: None,
            checkpoints,
            resumed: None,
            segment_start: Instant::now(),
        };
        if let Some(l) = loaded {
            let s = l.state;
            (run.inflow, run.traffic, run.step_seconds, run.wall_before) =
                (s.inflow, s.traffic, s.step_seconds, s.wall_seconds);
            (run.restarted_at, run.checkpointed_at) = (Some(l.entry.step), Some(l.entry.step));
            run.resumed = Some(s.observers);
        }
        Ok(run)
    }

    /// Lazy walls: the tiles made so far and the tiles of the whole wall set.
    pub fn wall_tiles(&self) -> Option<(usize, usize)> {
        self.growth.as_ref().map(|g| (g.made_tiles, g.n_tiles()))
    }

    /// Lazy walls, after a step: every rank marks the tiles holding its fluid, the ranks OR
    /// their marks, and if a tile within reach (what the fluid can read, plus twice the
    /// distance the fastest particle covers in the next step) is missing, every tile within
    /// reach + [`setup::WALL_TILES_AHEAD`] tiles not made before is made — every rank makes all of
    /// them, counts them, and keeps the particles it owns; then halo and lists are rebuilt
    /// as after a rebalance. The fluid's state does not change.
    fn grow_walls(&mut self, stats: &StepStats) -> Result<(), RunError> {
        let Some(growth) = self.growth.as_mut() else { return Ok(()) };
        let start = Instant::now();
        let dx = self.solver.params().dx;
        let reach = self.wall_reach + (2.0 * stats.max_speed * self.solver.next_dt()).max(dx);
        let grid = self.ex.global().clone();
        let ps = self.solver.particles();
        let n = self.solver.sub.n_owned();
        let fluid = (0..n).filter(|&i| ps.kind[i].is_water()).map(|i| ps.pos[i]);
        let mut wet = growth.wet_bits(&grid, fluid);
        let comm = self.ex.comm();
        if comm.size() > 1 {
            let bytes: Vec<u8> = wet.iter().flat_map(|w| w.to_le_bytes()).collect();
            let merged = match comm.gather(bytes)? {
                Some(parts) => {
                    let mut or = vec![0u64; wet.len()];
                    for p in &parts {
                        for (w, c) in or.iter_mut().zip(p.chunks_exact(8)) {
                            *w |= u64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
                        }
                    }
                    or.iter().flat_map(|w| w.to_le_bytes()).collect()
                }
                None => Vec::new(),
            };
            let merged = comm.broadcast(merged)?;
            if merged.len() != 8 * wet.len() {
                return Err(RunError::Invariant("lazy walls: bad tile message".into()));
            }
            wet = merged.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        }
        let tiles = growth.grow(&grid, &wet, reach, setup::WALL_TILES_AHEAD as f64 * grid.edge());
        if tiles.is_empty() {
            return Ok(());
        }
        let mut made = Particles::default();
        self.wall_set.generate_tiles(&grid, &tiles, &mut made);
        let [_, wall, dummy, _] = made.count_by_kind();
        let c = self.counts;
        self.counts = Counts::of([c.fluid, c.wall + wall, c.dummy + dummy, c.inlet]);
        let rank = self.ex.comm().rank();
        let slices = self.ex.slices();
        let mut mine = Particles::default();
        for i in 0..made.len() {
            if slices.owner(grid.local_coords(made.pos[i])) == rank {
                mine.push(made.get(i));
            }
        }
        self.solver.sub.append_owned(&mine);
        self.solver.relayout(&mut self.ex)?;
        if let Some(t) = &self.trace {
            t.exchange("grow walls", start, Instant::now());
        }
        Ok(())
    }

    pub fn comm(&mut self) -> &mut C {
        self.ex.comm()
    }

    /// The solver and the communicator together (for gathers of the solver's state).
    pub fn parts(&mut self) -> (&Solver<D>, &mut C) {
        (&self.solver, self.ex.comm())
    }

    pub fn rank(&mut self) -> usize {
        self.ex.comm().rank()
    }

    pub fn ranks(&mut self) -> usize {
        self.ex.comm().size()
    }

    /// Steps until `stop` or until an observer stops the loop, calling every observer after
    /// every step. A solver failure is the same error on every rank ([`SolverError`]'s
    /// non-finite particle, chosen by lowest id when several ranks have one).
    pub fn advance_until(&mut self, stop: Stop, observers: &mut [&mut dyn Observer<C, D>]) -> Result<(), RunError> {
        self.segment_start = Instant::now();
        match self.resumed.take() {
            Some(states) => {
                for o in observers.iter_mut() {
                    let state = states.get(o.key()).map(Vec::as_slice);
                    o.resume(self, state)?;
                }
            }
            None => {
                for o in observers.iter_mut() {
                    o.start(self)?;
                }
            }
        }
        while !stop.reached(&self.solver) {
            let stats = self.step_accounted()?;
            let mut stopped = false;
            for o in observers.iter_mut() {
                stopped |= o.after_step(self, &stats)? == Control::Stop;
            }
            let (signal, due) = self.checkpoint_due()?;
            if due || signal.is_some() {
                self.checkpoint(observers)?;
            }
            let s = self.ex.comm().take_stats();
            self.traffic.add(&s);
            if signal.is_some() {
                self.interrupted = signal;
                break;
            }
            if stopped {
                break;
            }
        }
        // the end state too, so that a finished run can be taken further (`--end-time`)
        if self.checkpoints.is_some() && self.checkpointed_at != Some(self.solver.steps()) {
            self.checkpoint(observers)?;
        }
        for o in observers.iter_mut() {
            o.finish(self)?;
        }
        Ok(())
    }

    /// After a step, the same answer on every rank: the signal received by any rank, and
    /// whether a checkpoint is due (by steps, or by rank 0's wall clock).
    fn checkpoint_due(&mut self) -> Result<(Option<i32>, bool), RunError> {
        let Some(c) = &self.checkpoints else { return Ok((None, false)) };
        let steps = self.solver.steps();
        let by_steps = c.policy.every_steps.is_some_and(|n| n > 0 && steps % n == 0);
        let by_clock = c.policy.interval_s.is_some_and(|s| s > 0.0 && c.last.elapsed().as_secs_f64() >= s);
        let signal = crate::signals::received();
        if self.ranks() == 1 {
            return Ok((signal, by_steps || by_clock));
        }
        // rank 0's clock decides; a signal seen by any rank stops all at the same step
        let root = self.rank() == 0;
        let mut flags = [signal.map_or(0.0, f64::from), f64::from(u8::from(root && by_clock))];
        self.ex.comm().max(&mut flags)?;
        let signal = (flags[0] > 0.0).then_some(flags[0] as i32);
        Ok((signal, by_steps || flags[1] > 0.0))
    }

    /// Collective: writes a checkpoint of the state after the last step (module
    /// [`checkpoint`]): every rank its particles, rank 0 the run's state with every
    /// observer's, then the manifest that makes it the newest.
    pub fn checkpoint(&mut self, observers: &mut [&mut dyn Observer<C, D>]) -> Result<(), RunError> {
        let Some(c) = &self.checkpoints else { return Ok(()) };
        let started = Instant::now();
        let (out, scene) = (c.out.clone(), c.scene.clone());
        let mut states = BTreeMap::new();
        for o in observers.iter_mut() {
            let key = o.key();
            if !key.is_empty() {
                states.insert(key.to_string(), o.save(self)?);
            }
        }
        let (step, time) = (self.solver.steps(), self.solver.time());
        let (rank, size) = (self.rank(), self.ranks());
        let folder = checkpoint::folder_of(&out, step);
        let n = self.solver.sub.n_owned();
        let mine = checkpoint::write_particles(&folder, self.solver.particles(), n, rank)?;
        let encoded = serde_json::to_vec(&mine).map_err(|e| RunError::Invariant(format!("checkpoint: {e}")))?;
        if let Some(parts) = self.ex.comm().gather(encoded)? {
            let mut files = Vec::with_capacity(size + 1);
            for p in &parts {
                files.push(
                    serde_json::from_slice::<checkpoint::FileEntry>(p)
                        .map_err(|e| RunError::Invariant(format!("checkpoint: bad file message: {e}")))?,
                );
            }
            let slices = self.ex.slices();
            let state = RunState {
                scene,
                dimension: D,
                solver: self.solver.state(),
                counts: [self.counts.fluid, self.counts.wall, self.counts.dummy, self.counts.inlet],
                inflow: self.inflow,
                traffic: self.traffic.clone(),
                step_seconds: self.step_seconds,
                wall_seconds: self.wall_before + self.segment_start.elapsed().as_secs_f64(),
                tiles: self.growth.as_ref().map(|g| g.made_bits().to_vec()),
                split: (self.split.columns, self.split.pieces),
                x_cuts: slices.x_cuts().to_vec(),
                y_cuts: (0..slices.columns()).map(|k| slices.y_cuts(k).to_vec()).collect(),
                balancer: self.balancer.saved(),
                observers: states,
            };
            files.push(checkpoint::write_file(&folder, checkpoint::state_file(), &checkpoint::encode_state(&state))?);
            let name = folder.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
            checkpoint::commit(&out, checkpoint::Entry { folder: name, step, time_s: time, ranks: size, files })?;
            self.last_checkpoint = Some(folder);
        }
        if let Some(c) = self.checkpoints.as_mut() {
            c.last = Instant::now();
        }
        self.checkpointed_at = Some(step);
        self.checkpoints_written += 1;
        self.checkpoint_seconds += started.elapsed().as_secs_f64();
        Ok(())
    }

    /// A step, the wall growth after it and the rebalance when one is due, accounted
    /// ([`crate::accounting`]: marks before, after the growth and after the rebalance).
    fn step_accounted(&mut self) -> Result<StepStats, RunError> {
        let start = self.accounting.mark(&self.solver, self.ex.tally());
        let stats = self.step()?;
        self.grow_walls(&stats)?;
        let grown = self.ex.comm().take_stats();
        self.traffic.add(&grown);
        self.accounting.traffic(&grown);
        let stepped = self.accounting.mark(&self.solver, self.ex.tally());
        let end = if self.ranks() > 1 && self.balancer.due(self.solver.steps()) {
            self.rebalance()?;
            let balanced = self.ex.comm().take_stats();
            self.traffic.add(&balanced);
            self.accounting.traffic(&balanced);
            self.accounting.mark(&self.solver, self.ex.tally())
        } else {
            stepped
        };
        let (owned, stored) = (self.solver.sub.n_owned(), self.solver.particles().len());
        self.accounting.record(&start, &stepped, &end, owned, stored - owned);
        Ok(stats)
    }

    /// The bytes this rank's allocations hold (capacity), by what ([`Solver::memory`] and
    /// the halo's send and receive lists).
    pub fn memory(&self) -> Vec<(&'static str, usize)> {
        let mut m = self.solver.memory();
        m.push(("exchange lists", self.ex.bytes()));
        m
    }

    /// One step of the solver, with the checks every run makes: particles are conserved.
    fn step(&mut self) -> Result<StepStats, RunError> {
        if let Some(t) = &self.trace {
            t.set_step(self.solver.steps() + 1);
        }
        let started = Instant::now();
        self.balancer.begin(self.solver.pool());
        let result = self.solver.step_with(&mut self.ex);
        let comm = self.ex.comm().take_stats();
        self.traffic.add(&comm);
        self.accounting.traffic(&comm);
        if result.is_ok() {
            self.balancer.record(comm, self.solver.pool());
        }
        self.step_seconds += started.elapsed().as_secs_f64();
        let stats = match result {
            Ok(s) => s,
            Err(e @ (SolverError::Unstable { .. } | SolverError::UnstableElsewhere { .. })) => {
                return Err(self.agree_on(e));
            }
            Err(e) => return Err(e.into()),
        };
        self.counts = self.counts.after(&stats.inflow);
        let (t, f) = (&mut self.inflow, &stats.inflow);
        (t.made, t.entered, t.dropped, t.removed) =
            (t.made + f.made, t.entered + f.entered, t.dropped + f.dropped, t.removed + f.removed);
        if stats.particles != self.counts.total {
            return Err(RunError::Invariant(format!(
                "particle count changed from {} to {} at step {}: a migration lost or doubled particles",
                self.counts.total,
                stats.particles,
                self.solver.steps()
            )));
        }
        Ok(stats)
    }

    /// The end of a balancer window: every rank's figures go to rank 0, which logs them and
    /// (by policy) moves the faces; then every rank takes the new grid, hands over the
    /// particles it no longer owns, and rebuilds its halo and lists. Results do not change
    /// (DESIGN §4): only who computes which particle.
    fn rebalance(&mut self) -> Result<(), RunError> {
        let start = Instant::now();
        let (measured, wall) = self.balancer.take_window();
        let count = self.solver.sub.n_owned();
        let cost = modelled_cost(&self.solver.sub, self.full_neighbourhood);
        let mine: Vec<u8> = [measured, wall, count as f64, cost].iter().flat_map(|v| v.to_le_bytes()).collect();
        let (step, time) = (self.solver.steps(), self.solver.time());
        let reply = match self.ex.comm().gather(mine)? {
            Some(parts) => {
                let rows: Vec<[f64; 4]> = parts
                    .iter()
                    .map(|p| {
                        let v: Vec<f64> =
                            p.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
                        <[f64; 4]>::try_from(v).map_err(|_| RunError::Invariant("balancer: bad window message".into()))
                    })
                    .collect::<Result<_, _>>()?;
                let measured: Vec<f64> = rows.iter().map(|r| r[0]).collect();
                let count: Vec<usize> = rows.iter().map(|r| r[2] as usize).collect();
                let cost: Vec<f64> = rows.iter().map(|r| r[3]).collect();
                let grid = self.ex.slices().clone();
                let next = self.balancer.next_grid(&grid, &measured, &count, &cost);
                let edge = self.ex.global().edge();
                let after = next.as_ref().unwrap_or(&grid);
                self.balancer.log_window(step, time, wall, measured, count, cost, after, edge, next.is_some());
                encode_grid(next.as_ref())
            }
            None => Vec::new(),
        };
        let reply = self.ex.comm().broadcast(reply)?;
        let dims = self.ex.slices().dims();
        if let Some(grid) = decode_grid(&reply, dims)? {
            let exchange = |source| SolverError::Exchange { step, source };
            self.ex.resplit(&mut self.solver.sub, grid).map_err(exchange)?;
            self.solver.relayout(&mut self.ex)?;
        }
        if let Some(t) = &self.trace {
            t.exchange("rebalance", start, Instant::now());
        }
        Ok(())
    }

    /// The non-finite particle of a failed step, the same on every rank: the one with the
    /// lowest id among the ranks that have one.
    fn agree_on(&mut self, e: SolverError) -> RunError {
        #[derive(Serialize, Deserialize)]
        struct Found {
            step: u64,
            time: f64,
            what: String,
            id: u64,
            pos: Vec<f64>,
        }
        let comm = self.ex.comm();
        if comm.size() == 1 {
            return e.into();
        }
        let mine = match &e {
            SolverError::Unstable { step, time, what, id, pos } => {
                Some(Found { step: *step, time: *time, what: what.clone(), id: *id, pos: pos.clone() })
            }
            _ => None,
        };
        let encoded = serde_json::to_vec(&mine).unwrap_or_default();
        let chosen = match comm.gather(encoded) {
            Ok(Some(parts)) => {
                let found = parts.iter().filter_map(|p| serde_json::from_slice::<Option<Found>>(p).ok().flatten());
                serde_json::to_vec(&found.min_by_key(|f| f.id)).unwrap_or_default()
            }
            Ok(None) => Vec::new(),
            Err(c) => return c.into(),
        };
        match comm.broadcast(chosen).map(|b| serde_json::from_slice::<Option<Found>>(&b)) {
            Ok(Ok(Some(f))) => {
                SolverError::Unstable { step: f.step, time: f.time, what: f.what, id: f.id, pos: f.pos }.into()
            }
            Ok(_) => e.into(),
            Err(c) => c.into(),
        }
    }
}

/// A slice grid as rank 0 broadcasts it after a rebalance: nothing (the faces stay), or
/// the x cuts and each column's y cuts as little-endian u64 lists, each led by its length.
fn encode_grid<const D: usize>(grid: Option<&SliceGrid<D>>) -> Vec<u8> {
    let Some(g) = grid else { return Vec::new() };
    let mut words = vec![g.x_cuts().len() as u64];
    words.extend(g.x_cuts().iter().map(|&c| c as u64));
    for c in 0..g.columns() {
        words.push(g.y_cuts(c).len() as u64);
        words.extend(g.y_cuts(c).iter().map(|&y| y as u64));
    }
    words.iter().flat_map(|w| w.to_le_bytes()).collect()
}

fn decode_grid<const D: usize>(bytes: &[u8], dims: [usize; D]) -> Result<Option<SliceGrid<D>>, RunError> {
    if bytes.is_empty() {
        return Ok(None);
    }
    let bad = || RunError::Invariant("balancer: bad slice-grid message".into());
    let mut words = bytes.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as usize);
    let list = |words: &mut dyn Iterator<Item = usize>| -> Result<Vec<usize>, RunError> {
        let n = words.next().ok_or_else(bad)?;
        let v: Vec<usize> = words.take(n).collect();
        if v.len() == n { Ok(v) } else { Err(bad()) }
    };
    let x = list(&mut words)?;
    let y = (0..x.len().saturating_sub(1)).map(|_| list(&mut words)).collect::<Result<Vec<_>, _>>()?;
    Ok(Some(SliceGrid::from_cuts(dims, x, y)?))
}

/// All owned particles of all ranks at rank 0, in id order (`None` on the other ranks).
pub fn gather_particles<C: Comm + ?Sized, const D: usize>(
    comm: &mut C,
    solver: &Solver<D>,
) -> Result<Option<Particles<D>>, RunError> {
    let ps = solver.particles();
    let n = solver.sub.n_owned();
    let mut bytes = Vec::with_capacity(n * Particles::<D>::PACKED_SIZE);
    ps.pack(&(0..n as u32).collect::<Vec<_>>(), &mut bytes);
    let Some(parts) = comm.gather(bytes)? else { return Ok(None) };
    let mut all = Particles::default();
    for p in &parts {
        all.unpack_append(p).map_err(|e| RunError::Invariant(format!("gathering particles: {e}")))?;
    }
    let mut order: Vec<u32> = (0..all.len() as u32).collect();
    order.sort_by_key(|&i| all.id[i as usize]);
    let mut sorted = Particles::default();
    all.gather_into(&order, &mut sorted);
    Ok(Some(sorted))
}

/// What a command does on each rank ([`on_ranks`]).
pub trait RankJob: Sync {
    type Output: Send;
    type Error: KnockOn + From<RunError> + Send;
    /// The job on one rank of `comm`; rank 0 returns `Some`.
    fn run<C: Comm>(&self, comm: &mut C) -> Result<Option<Self::Output>, Self::Error>;
}

/// Runs `job` under MPI when launched by `mpirun` (feature `mpi`), else on `ranks`
/// in-process ranks (threads and channels); rank 0's output (`None` on other MPI ranks).
/// A failing rank disconnects the others: the cause is reported, not the disconnections.
pub fn on_ranks<J: RankJob>(ranks: Option<usize>, job: &J) -> Result<Option<J::Output>, J::Error> {
    #[cfg(feature = "mpi")]
    if eisph_runtime::mpi::launched_by_mpi() {
        let mut comm = eisph_runtime::mpi::MpiComm::init().map_err(|e| J::Error::from(RunError::Comm(e)))?;
        return job.run(&mut comm);
    }
    let n = ranks.unwrap_or(1).max(1);
    let results = eisph_runtime::run_ranks(n, |mut comm| job.run(&mut comm));
    let mut first_error: Option<J::Error> = None;
    let mut output = None;
    for r in results {
        match r {
            Ok(Some(o)) => output = Some(o),
            Ok(None) => {}
            Err(e) => {
                if first_error.as_ref().is_none_or(|f| f.is_knock_on() && !e.is_knock_on()) {
                    first_error = Some(e);
                }
            }
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(output),
    }
}

/// Multiples of an interval, each due once at the first time at or past it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Schedule {
    interval: f64,
    next: f64,
}

impl Schedule {
    pub(crate) fn new(interval: f64) -> Self {
        Self { interval, next: interval }
    }

    pub(crate) fn due(&mut self, t: f64) -> bool {
        let eps = 1e-9 * self.interval;
        if t < self.next - eps {
            return false;
        }
        while self.next <= t + eps {
            self.next += self.interval;
        }
        true
    }
}
