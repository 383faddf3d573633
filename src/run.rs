//! A whole run: set up from the scene, decompose over the ranks, step to the end time, write
//! snapshots and gauges at every output interval, plots, trace and `summary.json` at the end.
//!
//! Every run goes through the same rank loop: one in-process rank by default, `--ranks N`
//! in-process ranks (threads and channels), or one MPI process per rank under `mpirun`
//! (feature `mpi`). Rank 0 gathers what it writes; particles are written in id order, so
//! files do not depend on the decomposition.

use crate::containment::{Containment, Survey, Tracker, Walls};
use crate::gauges::{GaugeError, Gauges, LocalPart};
use crate::output::{OutputError, SnapshotWriter, write_atomic};
use crate::parallel::{Decomposed, Split, decompose, layout, owned_part};
use crate::scene::{OnFailure, Scene};
use crate::setup::{self, SetupError};
use eisph_decomposition::DecompositionError;
use eisph_physics::neighbours::CellGrid;
use eisph_physics::particles::Codec;
use eisph_physics::solver::{Group, Recorder};
use eisph_physics::{Kind, Particles, Solver, SolverError, Vector};
use eisph_runtime::pool::{Pinning, available_cores, worker_pool};
use eisph_runtime::trace::{Overlap, overlap, write_chrome_trace};
use eisph_runtime::{Comm, CommError, CommStats, Event, Trace};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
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
    #[error("decomposition: {0}")]
    Decomposition(#[from] DecompositionError),
    #[error("{0}")]
    Options(String),
    #[error("internal error: {0}")]
    Invariant(String),
    #[error(
        "step {step} (t = {time:.6} s): {offender} — it went through the wall, and the scene's [checks] walls = \"error\" stops the run"
    )]
    ThroughWall { step: u64, time: f64, offender: crate::containment::Offender },
}

/// Command-line choices that are not part of the scene.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    pub out: PathBuf,
    /// Overrides the scene's end time.
    pub end_time: Option<f64>,
    /// Stop after this many steps.
    pub max_steps: Option<u64>,
    pub progress: bool,
    /// In-process ranks (ignored under MPI, where each process is a rank).
    pub ranks: Option<usize>,
    /// Columns × pieces per column (default: [`Split::for_ranks`]).
    pub split: Option<Split>,
    /// Worker threads per rank (default: the cores of the cpuset shared by the ranks).
    pub threads: Option<usize>,
    /// Write a Chrome trace of every task here.
    pub trace: Option<PathBuf>,
    /// Pin worker threads to cores (hwloc; a no-op without the feature).
    pub pin: bool,
    /// Fail unless the run has exactly this many ranks (guards against an MPI mismatch).
    pub expect_ranks: Option<usize>,
}

/// Particle counts by kind.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
pub struct Counts {
    pub fluid: usize,
    pub wall: usize,
    pub dummy: usize,
    pub total: usize,
}

impl Counts {
    pub fn of(by_kind: [usize; 3]) -> Self {
        let [fluid, wall, dummy] = by_kind;
        Self { fluid, wall, dummy, total: fluid + wall + dummy }
    }
}

/// How the run was spread out.
#[derive(Clone, Debug, Serialize)]
pub struct Parallel {
    pub backend: &'static str,
    pub ranks: usize,
    pub threads_per_rank: usize,
    pub split: Split,
    /// Owned particles per rank at the end, by kind.
    pub particles_per_rank: Vec<Counts>,
    /// Point-to-point messages and bytes per step, all ranks together.
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
    /// Share of the stage exchanges' time hidden behind interior tasks (with `--trace`).
    pub overlap: Option<Overlap>,
}

/// What `summary.json` holds.
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub eisph_version: &'static str,
    pub scene: String,
    pub dimension: usize,
    pub particles: Counts,
    pub steps: u64,
    pub simulated_time_s: f64,
    pub wall_time_s: f64,
    /// Worker threads in all.
    pub threads: usize,
    /// Wall time per particle (all kinds) per step.
    pub us_per_particle_step: f64,
    pub us_per_fluid_particle_step: f64,
    /// Peak resident memory of rank 0's process.
    pub peak_memory_bytes: Option<u64>,
    pub peak_memory_per_particle_bytes: Option<f64>,
    pub snapshots: usize,
    pub last_dt_s: f64,
    /// ISPH: mean Krylov iterations per step and the last solve's relative residual.
    pub isph_iterations_per_step: Option<f64>,
    pub isph_last_residual: Option<f64>,
    pub final_gauges: Vec<(String, f64)>,
    /// Fluid through walls and outside the domain, checked after every step.
    pub containment: Containment,
    pub parallel: Parallel,
    /// The scene as parsed, defaults filled in.
    pub options: Scene,
}

/// Peak resident memory of this process (Linux `VmHWM`).
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Runs a scene to its end: under MPI if launched by `mpirun` (feature `mpi`), else on
/// `opts.ranks` in-process ranks. Returns rank 0's summary (`None` on other MPI ranks).
pub fn run(scene: &Scene, opts: &RunOptions) -> Result<Option<Summary>, RunError> {
    #[cfg(feature = "mpi")]
    if eisph_runtime::mpi::launched_by_mpi() {
        let mut comm = eisph_runtime::mpi::MpiComm::init()?;
        return run_on(&mut comm, scene, opts);
    }
    let n = opts.ranks.unwrap_or(1).max(1);
    let results = eisph_runtime::run_ranks(n, |mut comm| run_on(&mut comm, scene, opts));
    // A failing rank disconnects the others; report the cause, not the disconnections.
    let mut first_error = None;
    let mut summary = None;
    for r in results {
        match r {
            Ok(Some(s)) => summary = Some(s),
            Ok(None) => {}
            Err(RunError::Comm(CommError::Disconnected { .. }))
            | Err(RunError::Solver(SolverError::Exchange { .. }))
                if first_error.is_some() => {}
            Err(e) => {
                let replace = matches!(
                    first_error,
                    None | Some(RunError::Comm(CommError::Disconnected { .. }))
                        | Some(RunError::Solver(SolverError::Exchange { .. }))
                );
                if replace {
                    first_error = Some(e);
                }
            }
        }
    }
    match first_error {
        Some(e) => Err(e),
        None => Ok(summary),
    }
}

/// One rank's run, on any backend.
pub fn run_on<C: Comm>(comm: &mut C, scene: &Scene, opts: &RunOptions) -> Result<Option<Summary>, RunError> {
    if let Some(want) = opts.expect_ranks
        && want != comm.size()
    {
        return Err(RunError::Options(format!(
            "{} backend has {} rank(s) where {want} were expected (a binary built against one MPI but launched by another runs as separate size-1 processes)",
            comm.backend(),
            comm.size()
        )));
    }
    match scene.simulation.dimension {
        2 => run_rank::<C, 2>(comm, scene, opts),
        _ => run_rank::<C, 3>(comm, scene, opts),
    }
}

/// Passes task times of the physics stages to a runtime trace.
struct TraceRecorder(Arc<Trace>);

impl Recorder for TraceRecorder {
    fn task(&self, stage: &'static str, group: Group, block: usize, particles: usize, start: Instant, end: Instant) {
        let category = match group {
            Group::Interior => "interior",
            Group::Border => "border",
        };
        self.0.task(stage, category, block, particles, start, end);
    }

    fn exchange(&self, what: &'static str, start: Instant, end: Instant) {
        self.0.exchange(what, start, end);
    }
}

/// All owned particles of all ranks at rank 0, in id order.
fn gather_particles<C: Comm + ?Sized, const D: usize>(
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

fn run_rank<C: Comm, const D: usize>(
    comm: &mut C,
    scene: &Scene,
    opts: &RunOptions,
) -> Result<Option<Summary>, RunError> {
    let rank = comm.rank();
    let size = comm.size();
    let root = rank == 0;
    let split = opts.split.unwrap_or_else(|| Split::for_ranks(size, D));
    if split.ranks() != size {
        return Err(RunError::Options(format!(
            "a split of {} columns × {} pieces needs {} ranks, not {size}",
            split.columns,
            split.pieces,
            split.ranks()
        )));
    }
    let params = setup::params(scene);
    let (all, domain) = setup::initial_state::<D>(scene)?;
    let counts = Counts::of(all.count_by_kind());
    let support = params.kernel(D).support();
    let global = CellGrid::covering(Vector::ZERO, support, domain.lo, domain.hi);
    let slices = decompose(&all, &global, split)?;
    let mine = owned_part(&all, &global, &slices, rank);
    drop(all);

    let mut solver = Solver::unprepared(params, mine, Vector::ZERO, domain.lo, domain.hi);
    let (grid, border) = layout(&global, &slices.plan(rank));
    solver.sub.set_layout(grid, border);
    let in_process = comm.backend() == "in-process";
    let threads = opts.threads.unwrap_or_else(|| (available_cores() / if in_process { size } else { 1 }).max(1));
    let pinning =
        if opts.pin { Pinning::Cores { offset: if in_process { rank * threads } else { 0 } } } else { Pinning::None };
    let pool =
        Arc::new(worker_pool(rank, threads, pinning).map_err(|e| RunError::Options(format!("worker pool: {e}")))?);
    solver.set_pool(pool);
    // Ranks of one process share the trace epoch: set it after a barrier.
    comm.barrier()?;
    let trace = opts.trace.as_ref().map(|_| Arc::new(Trace::new(rank, Instant::now())));
    if let Some(t) = &trace {
        solver.set_recorder(Arc::new(TraceRecorder(t.clone())));
    }
    let mut ex = Decomposed::new(comm, slices, global);
    solver.prepare(&mut ex)?;

    let end = opts.end_time.unwrap_or(scene.simulation.end_time_s);
    let interval = scene.simulation.output_interval_s;
    if root {
        std::fs::create_dir_all(&opts.out).map_err(|source| OutputError::Io { path: opts.out.clone(), source })?;
    }
    let mut snapshots =
        if root && scene.simulation.snapshots { Some(SnapshotWriter::new(&opts.out, "eisph", D)?) } else { None };
    let mut gauges = Gauges::new(scene, &domain);
    let walls = Walls::new(scene, domain);
    let mut containment = Tracker::default();
    let bar = progress_bar(root && opts.progress, end, counts.total);
    let started = Instant::now();
    let mut written = 0;
    let h = solver.params().h();
    let attrs = [("dx", solver.params().dx), ("h", h)];

    // Output steps are collective: every rank reaches them in the same step.
    let mut snapshot = |ex: &mut Decomposed<'_, C, D>, solver: &mut Solver<D>| -> Result<(), RunError> {
        if !scene.simulation.snapshots {
            return Ok(());
        }
        solver.refresh_density();
        if let Some(all) = gather_particles(ex.comm(), solver)?
            && let Some(w) = snapshots.as_mut()
        {
            w.write(solver.steps(), solver.time(), &attrs, &all.fields())?;
            written += 1;
        }
        Ok(())
    };
    let sample = |ex: &mut Decomposed<'_, C, D>, solver: &Solver<D>, gauges: &mut Gauges<D>| -> Result<(), RunError> {
        if gauges.is_empty() {
            return Ok(());
        }
        let part = gauges.local_part(solver).encode();
        if let Some(parts) = ex.comm().gather(part)? {
            let parts = parts
                .iter()
                .map(|b| {
                    LocalPart::decode(b).ok_or_else(|| RunError::Invariant("gathering gauges: bad message".into()))
                })
                .collect::<Result<Vec<_>, _>>()?;
            gauges.record(solver.time(), parts, solver.constants(), solver.params().dx);
            gauges.write_csv(&opts.out)?;
        }
        Ok(())
    };
    snapshot(&mut ex, &mut solver)?;
    sample(&mut ex, &solver, &mut gauges)?;
    let mut next_snapshot = Schedule::new(interval);
    let mut next_sample = Schedule::new(scene.simulation.gauge_interval_s.unwrap_or(interval));
    let eps = 1e-9 * interval;
    let mut last_draw = Instant::now();
    let mut last_snapshot_step = solver.steps();
    let mut traffic = CommStats::default();
    ex.comm().take_stats();
    while solver.time() < end - eps && opts.max_steps.is_none_or(|m| solver.steps() < m) {
        if let Some(t) = &trace {
            t.set_step(solver.steps() + 1);
        }
        let stats = solver.step_with(&mut ex)?;
        if stats.particles != counts.total {
            return Err(RunError::Invariant(format!(
                "particle count changed from {} to {} at step {}: a migration lost or doubled particles",
                counts.total,
                stats.particles,
                solver.steps()
            )));
        }
        let local = walls.survey(solver.particles(), solver.sub.n_owned());
        let combined = combine_surveys(ex.comm(), &local, D)?;
        if containment.record(solver.steps(), solver.time(), &local, combined, stats.guarded)
            && let Some(offender) = containment.first.as_ref().map(|f| f.particle.clone())
        {
            if scene.checks.walls == OnFailure::Error {
                return Err(RunError::ThroughWall { step: solver.steps(), time: solver.time(), offender });
            }
            if root {
                bar.suspend(|| {
                    eprintln!(
                        "warning: step {} (t = {:.6} s): {offender} — it went through the wall; summary.json counts all that do ([checks] walls = \"error\" stops the run instead)",
                        solver.steps(),
                        solver.time()
                    )
                });
            }
        }
        let s = ex.comm().take_stats();
        traffic.messages += s.messages;
        traffic.bytes += s.bytes;
        if next_snapshot.due(solver.time()) {
            snapshot(&mut ex, &mut solver)?;
            last_snapshot_step = solver.steps();
        }
        if next_sample.due(solver.time()) {
            sample(&mut ex, &solver, &mut gauges)?;
        }
        if root && last_draw.elapsed() > Duration::from_millis(200) {
            last_draw = Instant::now();
            update_bar(&bar, &solver, started, counts.total);
        }
    }
    bar.finish_and_clear();
    let wall = started.elapsed().as_secs_f64();
    // the final state is always written
    if last_snapshot_step != solver.steps() {
        snapshot(&mut ex, &mut solver)?;
    }

    // Collective wrap-up: traffic, particle counts per rank, trace.
    let mut totals = [traffic.messages as f64, traffic.bytes as f64];
    ex.comm().sum(&mut totals)?;
    let mut owned = Vec::with_capacity(3 * u64::SIZE);
    for n in solver.particles().count_by_kind_of(solver.sub.n_owned()) {
        (n as u64).put(&mut owned);
    }
    let per_rank: Vec<Counts> = match ex.comm().gather(owned)? {
        Some(parts) => parts
            .iter()
            .map(|b| {
                let n = |k: usize| b.get(8 * k..8 * k + 8).and_then(u64::get).map(|n| n as usize);
                Some(Counts::of([n(0)?, n(1)?, n(2)?]))
            })
            .collect::<Option<_>>()
            .ok_or_else(|| RunError::Invariant("gathering particle counts: bad message".into()))?,
        None => Vec::new(),
    };
    let containment = match ex.comm().gather(containment.encode_ids())? {
        Some(parts) => Some(
            containment
                .summary(&parts, solver.params().dx)
                .ok_or_else(|| RunError::Invariant("gathering containment: bad message".into()))?,
        ),
        None => None,
    };
    let events = match &trace {
        Some(t) => {
            let mine = serde_json::to_vec(&t.take()).map_err(|e| RunError::Invariant(format!("trace: {e}")))?;
            ex.comm().gather(mine)?.map(|parts| {
                parts
                    .iter()
                    .flat_map(|p| serde_json::from_slice::<Vec<Event>>(p).unwrap_or_default())
                    .collect::<Vec<_>>()
            })
        }
        None => None,
    };
    if !root {
        return Ok(None);
    }
    if let (Some(path), Some(events)) = (&opts.trace, &events) {
        write_chrome_trace(path, events).map_err(|source| OutputError::Io { path: path.clone(), source })?;
    }
    if !gauges.is_empty() {
        gauges.write_plots(&opts.out)?;
    }
    let steps = solver.steps().max(1) as f64;
    let isph = matches!(solver.params().pressure, eisph_physics::solver::PressureModel::Isph { .. });
    let peak = peak_memory_bytes();
    let summary = Summary {
        eisph_version: env!("CARGO_PKG_VERSION"),
        scene: scene.path.display().to_string(),
        dimension: D,
        particles: counts,
        steps: solver.steps(),
        simulated_time_s: solver.time(),
        wall_time_s: wall,
        threads: threads * size,
        us_per_particle_step: wall * 1e6 / (steps * counts.total as f64),
        us_per_fluid_particle_step: wall * 1e6 / (steps * counts.fluid.max(1) as f64),
        peak_memory_bytes: peak,
        peak_memory_per_particle_bytes: peak.map(|b| b as f64 / counts.total as f64),
        snapshots: written,
        last_dt_s: solver.last_stats().dt,
        isph_iterations_per_step: isph.then(|| solver.solve_iterations() as f64 / steps),
        isph_last_residual: isph.then(|| solver.last_solve().residual),
        final_gauges: gauges.latest(),
        containment: containment.unwrap_or_default(),
        parallel: Parallel {
            backend: ex.comm().backend(),
            ranks: size,
            threads_per_rank: threads,
            split,
            particles_per_rank: per_rank,
            messages_per_step: totals[0] / steps,
            bytes_per_step: totals[1] / steps,
            overlap: events.as_deref().map(overlap),
        },
        options: scene.clone(),
    };
    write_summary(&opts.out, &summary)?;
    Ok(Some(summary))
}

/// Every rank's containment survey combined in rank order, on every rank (a gather and a
/// broadcast).
fn combine_surveys<C: Comm + ?Sized>(comm: &mut C, local: &Survey, dim: usize) -> Result<Survey, RunError> {
    if comm.size() == 1 {
        return Ok(local.clone());
    }
    let bad = || RunError::Invariant("combining containment surveys: bad message".into());
    let combined = match comm.gather(local.encode())? {
        Some(parts) => {
            let mut all = Survey::default();
            for p in &parts {
                all.combine(Survey::decode(p, dim).ok_or_else(bad)?);
            }
            all.encode()
        }
        None => Vec::new(),
    };
    Survey::decode(&comm.broadcast(combined)?, dim).ok_or_else(bad)
}

/// Multiples of an interval, each due once at the first time at or past it.
struct Schedule {
    interval: f64,
    next: f64,
}

impl Schedule {
    fn new(interval: f64) -> Self {
        Self { interval, next: interval }
    }

    fn due(&mut self, t: f64) -> bool {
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

fn write_summary(out: &Path, s: &Summary) -> Result<(), OutputError> {
    let path = out.join("summary.json");
    let text = serde_json::to_string_pretty(s).map_err(|e| OutputError::Io { path: path.clone(), source: e.into() })?;
    write_atomic(&path, text.as_bytes())
}

fn progress_bar(enabled: bool, end: f64, particles: usize) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new((end * 1e3).ceil() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {msg} ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(format!("t = 0 s, {particles} particles"));
    bar
}

fn update_bar<const D: usize>(bar: &ProgressBar, solver: &Solver<D>, started: Instant, particles: usize) {
    let rate = solver.steps() as f64 / started.elapsed().as_secs_f64().max(1e-9);
    let fluid_here = solver.particles().kind[..solver.sub.n_owned()].iter().filter(|k| **k == Kind::Fluid).count();
    bar.set_position((solver.time() * 1e3) as u64);
    bar.set_message(format!(
        "t = {:.4} s, step {}, {:.0} steps/s, Δt = {:.2e} s, {} particles ({} fluid on rank 0)",
        solver.time(),
        solver.steps(),
        rate,
        solver.last_stats().dt,
        particles,
        fluid_here
    ));
}
