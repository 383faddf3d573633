//! `eisph run`: a scene stepped to its end by the run driver ([`crate::driver`]), writing
//! snapshots and gauges at every output interval, and plots, trace and `summary.json` at
//! the end.
//!
//! One in-process rank by default, `--ranks N` in-process ranks (threads and channels), or
//! one MPI process per rank under `mpirun` (feature `mpi`). Rank 0 gathers what it writes;
//! particles are written in id order, so files do not depend on the decomposition. The
//! outputs are observers of the driver's loop: [`Snapshots`], [`GaugeSampler`],
//! [`Progress`] and the containment check ([`ContainmentCheck`]).

use crate::accounting::{self, RankAccount};
use crate::balance::{self, BalanceReport, Balancer, Window};
use crate::compression::{Compression, CompressionCheck};
use crate::containment::{Containment, Tracker, combine_surveys};
use crate::driver::{
    Control, Counts, Observer, RankJob, Run, RunConfig, RunError, Schedule, Stop, decode_state, encode_state, on_ranks,
};
use crate::gauges::{GaugeState, Gauges, LocalPart};
use crate::output::{OutputError, SnapshotIndex, SnapshotWriter, write_atomic};
use crate::plot::{Figure, Series, write_panels};
use crate::scene::{Balance, OnFailure, Scene};
use eisph_physics::particles::Codec;
use eisph_physics::{Kind, Solver, StepStats, SweepPolicy};
use eisph_ranks::Split;
use eisph_runtime::trace::{Overlap, overlap, write_chrome_trace};
use eisph_runtime::{Comm, Event};
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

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
    /// Override the scene's `[parallel] balance` and `rebalance_every`.
    pub balance: Option<Balance>,
    pub rebalance_every: Option<u64>,
    /// (rank, factor): that rank's steps take `factor` times their time (benchmarks).
    pub slow_rank: Option<(usize, f64)>,
    /// Continue from the newest complete checkpoint in `out`.
    pub restart: bool,
    /// When to checkpoint (besides on SIGTERM/SIGINT).
    pub checkpoint: crate::checkpoint::Policy,
    /// Clear what an earlier run wrote in `out` (else a non-empty `out` is refused).
    pub overwrite: bool,
}

impl RunOptions {
    /// How the run is spread over ranks and threads.
    pub fn config(&self) -> RunConfig {
        RunConfig {
            split: self.split,
            threads: self.threads,
            pin: self.pin,
            trace: self.trace.is_some(),
            expect_ranks: self.expect_ranks,
            balance: self.balance,
            rebalance_every: self.rebalance_every,
            slow_rank: self.slow_rank,
            restart: self.restart.then(|| self.out.clone()),
            checkpoints: Some((self.out.clone(), self.checkpoint)),
        }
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
    /// Point-to-point messages and bytes per step, all ranks together: the sums of
    /// `per_rank` (steps, wall growth and rebalances; output and checkpoints excluded).
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
    /// Halo particles over owned particles, all ranks together (Σ halo / Σ owned).
    pub halo_over_owned: f64,
    /// Each part of the step time, its maximum over ranks [s per step].
    pub seconds_per_step: accounting::Split,
    /// Each rank's accounting, means over the steps of this process ([`crate::accounting`]).
    pub per_rank: Vec<RankAccount>,
    /// Share of the stage exchanges' time hidden behind interior tasks (with `--trace`).
    pub overlap: Option<Overlap>,
    /// The load balancer's policy, moves and the imbalance of the measured times.
    pub balance: BalanceReport,
}

/// What the open boundaries did over a run: particles made in the buffers, let into the
/// domain, dropped from the buffers (a level falling, a backflow) and removed from the
/// domain (behind an inlet or in a sink), and the water in against the record's
/// ∫ u (η − bed) dt × width, summed over inlets [m³; m² in 2-D].
#[derive(Clone, Debug, Serialize)]
pub struct InflowReport {
    pub particles: eisph_physics::inflow::InflowTally,
    pub volume_in: f64,
    pub volume_removed: f64,
    pub volume_expected: f64,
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
    /// The signal that ended the run early (after a checkpoint), if one did.
    pub interrupted: Option<String>,
    /// The step the run was continued from (`--restart`), and the newest checkpoint.
    pub restarted_from_step: Option<u64>,
    pub last_checkpoint: Option<PathBuf>,
    /// Checkpoints written by this process (the end state's included) and the wall time
    /// they took on rank 0 [s].
    pub checkpoints_written: u64,
    pub checkpoint_seconds: f64,
    pub last_dt_s: f64,
    /// ISPH: mean Krylov iterations per step and the last solve's relative residual.
    pub isph_iterations_per_step: Option<f64>,
    pub isph_last_residual: Option<f64>,
    /// EISPH: the Jacobi sweeps of the steps (fixed K, or chosen per step by the residual).
    pub eisph_sweeps: Option<SweepsReport>,
    pub final_gauges: Vec<(String, f64)>,
    /// Fluid through walls and outside the domain, checked after every step.
    pub containment: Containment,
    /// The mean ⟨ρ⟩/ρ0 of the fluid's interior over the run ([`crate::compression`]).
    pub compression: Compression,
    /// Wall and dummy particles: made up front or lazily, how many, how many idle.
    pub walls: WallsReport,
    /// Open boundaries (scenes with `[[inflow]]` or `[[outflow]]`).
    pub inflow: Option<InflowReport>,
    pub parallel: Parallel,
    /// The scene as parsed, defaults filled in.
    pub options: Scene,
}

/// The pressure sweeps of an EISPH run (`summary.json` → `eisph_sweeps`): their cost.
#[derive(Clone, Debug, Serialize)]
pub struct SweepsReport {
    /// `fixed` or `adaptive`.
    pub mode: &'static str,
    /// The cap (adaptive) or K (fixed), and the tolerance on max |Δp| / max |p|.
    pub max: usize,
    pub tolerance: Option<f64>,
    pub total: u64,
    pub mean_per_step: f64,
    pub min_per_step: usize,
    pub max_per_step: usize,
    /// The last step's max |Δp| / max |p| after its last sweep.
    pub last_residual: f64,
}

impl SweepsReport {
    fn of<const D: usize>(solver: &Solver<D>) -> Option<Self> {
        if solver.params().pressure != eisph_physics::PressureModel::Eisph {
            return None;
        }
        let c = solver.sweep_count();
        let (mode, max, tolerance) = match SweepPolicy::of(solver.params()) {
            SweepPolicy::Fixed(k) => ("fixed", k, None),
            SweepPolicy::Adaptive { tolerance, max } => ("adaptive", max, Some(tolerance)),
        };
        Some(Self {
            mode,
            max,
            tolerance,
            total: c.total,
            mean_per_step: c.mean(),
            min_per_step: c.fewest,
            max_per_step: c.most,
            last_residual: solver.last_stats().sweep_residual,
        })
    }
}

/// The boundary particles of a run (`summary.json` → `walls`).
#[derive(Clone, Debug, Serialize)]
pub struct WallsReport {
    /// `eager` (all made at the start) or `lazy` (made tile by tile as water comes near).
    pub mode: &'static str,
    /// Wall + dummy particles at the start and at the end (the peak: none are removed).
    pub at_start: usize,
    pub peak: usize,
    /// Lazy walls: tiles made by the end, of all the wall set spans.
    pub tiles_made: Option<usize>,
    pub tiles_total: Option<usize>,
    /// Wall particles with no fluid within r_c at the end: idle, no stage works on them.
    pub idle_at_end: usize,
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
    on_ranks(opts.ranks, &RunJob { scene, opts })
}

/// Whether `name`, in an output folder, is something `eisph run` writes there.
fn written_by_eisph(name: &str) -> bool {
    const NAMES: [&str; 8] = [
        "snapshots",
        crate::checkpoint::FOLDER,
        "plots",
        "eisph.xdmf",
        "gauges.csv",
        "summary.json",
        "balance.csv",
        "walls.csv",
    ];
    NAMES.contains(&name)
        || name.ends_with(".tmp")
        || (name.starts_with("inundation_") && (name.ends_with(".asc") || name.ends_with(".png")))
}

/// Before anything is built or written (the CLI calls it; a library caller that reuses a
/// folder on purpose need not): a fresh run refuses an output folder that holds anything
/// (an earlier run's results would mix with its own) unless `--overwrite`; a restart
/// needs the folder of the run it continues.
pub fn check_out(opts: &RunOptions) -> Result<(), RunError> {
    let out = &opts.out;
    let entries: Vec<String> = match std::fs::read_dir(out) {
        Ok(rd) => rd.flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect(),
        Err(_) if !out.exists() => Vec::new(),
        Err(e) => return Err(RunError::Options(format!("--out {}: {e}", out.display()))),
    };
    if opts.restart {
        if !out.join(crate::checkpoint::FOLDER).is_dir() {
            return Err(RunError::Options(format!(
                "--restart {}: no {}/ folder there — restart from the output folder of the run to continue",
                out.display(),
                crate::checkpoint::FOLDER
            )));
        }
        return Ok(());
    }
    if entries.is_empty() || opts.overwrite {
        return Ok(());
    }
    let mut shown: Vec<&str> = entries.iter().map(String::as_str).take(4).collect();
    shown.sort_unstable();
    Err(RunError::Options(format!(
        "--out {}: the folder is not empty ({}{}); pass --overwrite to clear an earlier run's output there, or --restart {} to continue it",
        out.display(),
        shown.join(", "),
        if entries.len() > shown.len() { ", …" } else { "" },
        out.display()
    )))
}

/// Rank 0, at the start of a run: `--overwrite` removes what an earlier run wrote in
/// `out` (and nothing else); a restart removes the leftovers of the killed run (`*.tmp`
/// files, checkpoints no manifest names).
fn prepare_out(opts: &RunOptions) -> Result<(), RunError> {
    let out = &opts.out;
    let io = |source| OutputError::Io { path: out.clone(), source };
    if opts.restart {
        crate::checkpoint::clean(out);
        for dir in [out.clone(), out.join("snapshots"), out.join("plots")] {
            crate::checkpoint::remove_tmp(&dir);
        }
    } else if opts.overwrite && out.is_dir() {
        for e in std::fs::read_dir(out).map_err(io)?.flatten() {
            if written_by_eisph(&e.file_name().to_string_lossy()) {
                let path = e.path();
                let removed = if path.is_dir() { std::fs::remove_dir_all(&path) } else { std::fs::remove_file(&path) };
                removed.map_err(|source| OutputError::Io { path, source })?;
            }
        }
    }
    std::fs::create_dir_all(out).map_err(io)?;
    Ok(())
}

struct RunJob<'a> {
    scene: &'a Scene,
    opts: &'a RunOptions,
}

impl RankJob for RunJob<'_> {
    type Output = Summary;
    type Error = RunError;
    fn run<C: Comm>(&self, comm: &mut C) -> Result<Option<Summary>, RunError> {
        run_on(comm, self.scene, self.opts)
    }
}

/// One rank's run, on any backend.
pub fn run_on<C: Comm + ?Sized>(comm: &mut C, scene: &Scene, opts: &RunOptions) -> Result<Option<Summary>, RunError> {
    match scene.simulation.dimension {
        2 => run_rank::<C, 2>(comm, scene, opts),
        _ => run_rank::<C, 3>(comm, scene, opts),
    }
}

/// Snapshots at every output interval and of the final state: every rank writes its own
/// particles (module [`crate::output`]), rank 0 the index over the pieces.
pub struct Snapshots {
    writer: Option<SnapshotWriter>,
    schedule: Schedule,
    attrs: [(&'static str, f64); 2],
    last_step: Option<u64>,
    pub written: usize,
}

impl Snapshots {
    /// The snapshots of rank `rank` of `ranks` into `out`; none if the scene turns them off.
    pub fn new<const D: usize>(
        scene: &Scene,
        out: &Path,
        (rank, ranks): (usize, usize),
        solver: &Solver<D>,
    ) -> Result<Self, RunError> {
        let enabled = scene.simulation.snapshots;
        let writer = if enabled { Some(SnapshotWriter::for_rank(out, "eisph", D, rank, ranks)?) } else { None };
        let p = solver.params();
        Ok(Self {
            writer,
            schedule: Schedule::new(scene.simulation.output_interval_s),
            attrs: [("dx", p.dx), ("h", p.h())],
            last_step: None,
            written: 0,
        })
    }

    /// Collective: every rank writes its piece, then rank 0 gathers the pieces' lengths
    /// (8 bytes a rank) and indexes the step. A rank that failed to write reports
    /// `u64::MAX` and its error; rank 0 then leaves the step out of the index.
    fn write<C: Comm + ?Sized, const D: usize>(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.last_step = Some(run.solver.steps());
        let Some(w) = self.writer.as_mut() else { return Ok(()) };
        run.solver.refresh_density();
        let (step, time) = (run.solver.steps(), run.solver.time());
        let (solver, comm) = run.parts();
        let order = owned_by_id(solver);
        let piece = w.write_piece_in_order(step, time, &self.attrs, &solver.particles().fields(), &order);
        let len = piece.as_ref().map_or(u64::MAX, |p| p.len() as u64);
        let gathered = comm.gather(len.to_le_bytes().to_vec())?;
        let mine = piece?;
        if let Some(parts) = gathered {
            let lens: Vec<u64> = parts
                .iter()
                .map(|b| b.as_slice().try_into().map(u64::from_le_bytes))
                .collect::<Result<_, _>>()
                .map_err(|_| RunError::Invariant("snapshot: a piece length is not 8 bytes".into()))?;
            if lens.iter().all(|&n| n != u64::MAX) {
                w.index_step(mine, &lens.iter().map(|&n| n as usize).collect::<Vec<_>>())?;
            }
        }
        self.written += 1;
        Ok(())
    }
}

/// The rank's owned particles in id order, as a piece stores them: indices into the
/// stored fields, so the writer gathers one field at a time (no copy of every field).
fn owned_by_id<const D: usize>(solver: &Solver<D>) -> Vec<u32> {
    let ps = solver.particles();
    let mut order: Vec<u32> = (0..solver.sub.n_owned() as u32).collect();
    order.sort_unstable_by_key(|&i| ps.id[i as usize]);
    order
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for Snapshots {
    fn start(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.write(run)
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, _: &StepStats) -> Result<Control, RunError> {
        if self.schedule.due(run.solver.time()) {
            self.write(run)?;
        }
        Ok(Control::Continue)
    }

    /// The final state is always written — unless a signal ended the run: then the
    /// checkpoint holds it, and the continued run writes what an uninterrupted one would.
    fn finish(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        if self.last_step != Some(run.solver.steps()) && run.interrupted.is_none() {
            self.write(run)?;
        }
        Ok(())
    }

    fn key(&self) -> &'static str {
        "snapshots"
    }

    fn save(&mut self, _: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        let index = self.writer.as_ref().map(SnapshotWriter::index).unwrap_or_default();
        Ok(encode_state(&SnapshotState {
            schedule: self.schedule.clone(),
            last_step: self.last_step,
            written: self.written,
            index,
        }))
    }

    /// Rank 0 removes the pieces the checkpoint's index does not list; the others wait
    /// for it, so that none of their new pieces is taken for a leftover.
    fn resume(&mut self, run: &mut Run<'_, C, D>, state: Option<&[u8]>) -> Result<(), RunError> {
        let Some(bytes) = state else { return Ok(()) };
        let s: SnapshotState = decode_state(Observer::<C, D>::key(self), bytes)?;
        (self.schedule, self.last_step, self.written) = (s.schedule, s.last_step, s.written);
        if let Some(w) = self.writer.as_mut() {
            if run.rank() == 0 {
                w.resume(s.index)?;
            }
            run.parts().1.barrier()?;
        }
        Ok(())
    }
}

/// What a checkpoint keeps of [`Snapshots`].
#[derive(Serialize, Deserialize)]
struct SnapshotState {
    schedule: Schedule,
    last_step: Option<u64>,
    written: usize,
    index: SnapshotIndex,
}

/// The scene's gauges at every gauge interval: each rank's samples gathered on rank 0,
/// which records them and rewrites `gauges.csv` (unless made [`GaugeSampler::in_memory`]).
pub struct GaugeSampler<'a, const D: usize> {
    pub gauges: Gauges<D>,
    schedule: Schedule,
    out: Option<&'a Path>,
}

impl<'a, const D: usize> GaugeSampler<'a, D> {
    pub fn new(scene: &Scene, gauges: Gauges<D>, out: &'a Path) -> Self {
        Self { out: Some(out), ..Self::in_memory(scene, gauges) }
    }

    /// Samples as [`GaugeSampler::new`] does but writes nothing: the series stay in
    /// `gauges` (a study reads them at the end).
    pub fn in_memory(scene: &Scene, gauges: Gauges<D>) -> Self {
        let interval = scene.simulation.gauge_interval_s.unwrap_or(scene.simulation.output_interval_s);
        Self { gauges, schedule: Schedule::new(interval), out: None }
    }

    /// Gathers every gauge's part on rank 0 and records a row there; `dt`: the step just
    /// taken (`None` at the start), which the interval-mean gauges count.
    fn sample<C: Comm + ?Sized>(&mut self, run: &mut Run<'_, C, D>, dt: Option<f64>) -> Result<(), RunError> {
        if self.gauges.is_empty() {
            return Ok(());
        }
        let part = self.gauges.local_part(&run.solver).encode();
        if let Some(parts) = Self::gather(run, part)? {
            let s = &run.solver;
            self.gauges.record(s.time(), dt, parts, s.constants(), s.params().dx);
            if let Some(out) = self.out {
                self.gauges.append_csv(out)?;
            }
        }
        Ok(())
    }

    /// After a step that records no row: the interval-mean gauges count it.
    fn accumulate<C: Comm + ?Sized>(&mut self, run: &mut Run<'_, C, D>, dt: f64) -> Result<(), RunError> {
        let part = self.gauges.mean_part(&run.solver).encode();
        if let Some(parts) = Self::gather(run, part)? {
            let s = &run.solver;
            self.gauges.accumulate(s.time(), dt, parts, s.constants(), s.params().dx);
            if let Some(out) = self.out {
                self.gauges.append_csv(out)?;
            }
        }
        Ok(())
    }

    /// Every rank's part on rank 0 (`None` elsewhere).
    fn gather<C: Comm + ?Sized>(run: &mut Run<'_, C, D>, part: Vec<u8>) -> Result<Option<Vec<LocalPart<D>>>, RunError> {
        let Some(parts) = run.comm().gather(part)? else { return Ok(None) };
        let parts = parts
            .iter()
            .map(|b| LocalPart::decode(b).ok_or_else(|| RunError::Invariant("gathering gauges: bad message".into())))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Some(parts))
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for GaugeSampler<'_, D> {
    fn start(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.sample(run, None)
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, stats: &StepStats) -> Result<Control, RunError> {
        if self.schedule.due(run.solver.time()) {
            self.sample(run, Some(stats.dt))?;
        } else if self.gauges.averages() {
            self.accumulate(run, stats.dt)?;
        }
        Ok(Control::Continue)
    }

    /// The last row's window is cut at the run's end (after the end state's checkpoint,
    /// which keeps it open for a run taken further).
    fn finish(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        if run.rank() != 0 {
            return Ok(()); // rank 0 records the rows
        }
        self.gauges.finish();
        if let Some(out) = self.out {
            self.gauges.append_csv(out)?;
        }
        Ok(())
    }

    fn key(&self) -> &'static str {
        "gauges"
    }

    fn save(&mut self, _: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        Ok(encode_state(&(self.schedule.clone(), self.gauges.saved())))
    }

    /// Rank 0 records the series; it takes them back and writes `gauges.csv` again.
    fn resume(&mut self, run: &mut Run<'_, C, D>, state: Option<&[u8]>) -> Result<(), RunError> {
        let Some(bytes) = state else { return Ok(()) };
        let (schedule, saved): (Schedule, GaugeState) = decode_state("gauges", bytes)?;
        self.schedule = schedule;
        if run.rank() == 0 && !self.gauges.resume(saved, self.out)? {
            return Err(RunError::Invariant("checkpoint: its gauges are not the scene's".into()));
        }
        Ok(())
    }
}

/// The progress bar of rank 0 (hidden elsewhere and with `--quiet`).
pub struct Progress {
    pub bar: ProgressBar,
    started: Instant,
    last_draw: Instant,
    particles: usize,
    /// Steps of the run before this process continued it (the rate counts this one's).
    steps_before: u64,
}

impl Progress {
    pub fn new(enabled: bool, end: f64, particles: usize) -> Self {
        let now = Instant::now();
        Self { bar: progress_bar(enabled, end, particles), started: now, last_draw: now, particles, steps_before: 0 }
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for Progress {
    fn start(&mut self, _: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.started = Instant::now();
        Ok(())
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, _: &StepStats) -> Result<Control, RunError> {
        if !self.bar.is_hidden() && self.last_draw.elapsed() > Duration::from_millis(200) {
            self.last_draw = Instant::now();
            update_bar(&self.bar, &run.solver, self.started, self.steps_before, self.particles);
        }
        Ok(Control::Continue)
    }

    fn finish(&mut self, _: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.bar.finish_and_clear();
        Ok(())
    }

    fn resume(&mut self, run: &mut Run<'_, C, D>, _: Option<&[u8]>) -> Result<(), RunError> {
        self.started = Instant::now();
        self.steps_before = run.solver.steps();
        Ok(())
    }
}

/// Lazy walls: one row per growth of the walls (`walls.csv`: step, time, wall + dummy
/// particles, tiles made), from the start; counts are global, so every rank keeps the same
/// rows and rank 0 writes them.
#[derive(Default)]
pub struct WallLog {
    rows: Vec<(u64, f64, usize, usize)>,
}

impl WallLog {
    fn record<C: Comm + ?Sized, const D: usize>(&mut self, run: &Run<'_, C, D>) {
        let Some((tiles, _)) = run.wall_tiles() else { return };
        let walls = run.counts.wall + run.counts.dummy;
        if self.rows.last().is_none_or(|r| r.2 != walls) {
            self.rows.push((run.solver.steps(), run.solver.time(), walls, tiles));
        }
    }

    /// Writes `walls.csv` (lazy walls only).
    pub fn write(&self, out: &Path) -> Result<(), OutputError> {
        if self.rows.is_empty() {
            return Ok(());
        }
        let mut text = String::from("step,time_s,wall_and_dummy_particles,tiles_made\n");
        for (step, time, walls, tiles) in &self.rows {
            text += &format!("{step},{time:.6},{walls},{tiles}\n");
        }
        write_atomic(&out.join("walls.csv"), text.as_bytes())
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for WallLog {
    fn start(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.record(run);
        Ok(())
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, _: &StepStats) -> Result<Control, RunError> {
        self.record(run);
        Ok(Control::Continue)
    }

    fn key(&self) -> &'static str {
        "walls"
    }

    fn save(&mut self, _: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        Ok(encode_state(&self.rows))
    }

    fn resume(&mut self, _: &mut Run<'_, C, D>, state: Option<&[u8]>) -> Result<(), RunError> {
        if let Some(bytes) = state {
            self.rows = decode_state("walls", bytes)?;
        }
        Ok(())
    }
}

/// The containment check of every `eisph run` ([`crate::containment`]): surveys each rank's fluid after each step,
/// warns at the first particle through a wall (or stops the run with
/// `[checks] walls = "error"`), and gives `summary.json` its [`Containment`].
pub struct ContainmentCheck {
    on_failure: OnFailure,
    tracker: Tracker,
    /// Whether the first fluid outside the domain was reported.
    warned_outside: bool,
    /// Where rank 0 prints the warning without breaking the progress bar.
    bar: indicatif::ProgressBar,
}

impl ContainmentCheck {
    pub fn new(scene: &Scene, bar: indicatif::ProgressBar) -> Self {
        Self { on_failure: scene.checks.walls, tracker: Tracker::default(), warned_outside: false, bar }
    }

    /// Collective: the run's containment, on rank 0.
    pub fn summary<C: Comm + ?Sized, const D: usize>(
        &self,
        run: &mut Run<'_, C, D>,
    ) -> Result<Option<Containment>, RunError> {
        let dx = run.solver.params().dx;
        match run.comm().gather(self.tracker.encode_ids())? {
            Some(parts) => Ok(Some(
                self.tracker
                    .summary(&parts, dx)
                    .ok_or_else(|| RunError::Invariant("gathering containment: bad message".into()))?,
            )),
            None => Ok(None),
        }
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for ContainmentCheck {
    fn after_step(&mut self, run: &mut Run<'_, C, D>, stats: &StepStats) -> Result<Control, RunError> {
        let local = run.walls.survey_on(run.solver.particles(), run.solver.sub.n_owned(), run.solver.pool());
        let combined = combine_surveys(run.comm(), &local, D)?;
        let (step, time) = (run.solver.steps(), run.solver.time());
        let outside = combined.outside;
        if outside > 0 && !self.warned_outside {
            self.warned_outside = true;
            let text = format!(
                "step {step} (t = {time:.6} s): {outside} fluid particle(s) left the domain box [{:?} … {:?}] m (the box of the initial particles and walls, widened by r_c)",
                run.domain.lo.0, run.domain.hi.0
            );
            if self.on_failure == OnFailure::Error {
                return Err(RunError::Fault(format!(
                    "{text}, and the scene's [checks] walls = \"error\" stops the run"
                )));
            }
            if run.rank() == 0 {
                self.bar.suspend(|| eprintln!("warning: {text}; summary.json counts them"));
            }
        }
        if self.tracker.record(step, time, &local, combined, stats.guarded)
            && let Some(offender) = self.tracker.first.as_ref().map(|f| f.particle.clone())
        {
            if self.on_failure == OnFailure::Error {
                return Err(RunError::ThroughWall { step, time, offender });
            }
            if run.rank() == 0 {
                self.bar.suspend(|| {
                    eprintln!(
                        "warning: step {step} (t = {time:.6} s): {offender} — it went through the wall; summary.json counts all that do ([checks] walls = \"error\" stops the run instead)"
                    )
                });
            }
        }
        Ok(Control::Continue)
    }

    fn key(&self) -> &'static str {
        "containment"
    }

    /// Collective: every rank's ids go to rank 0, which keeps them all.
    fn save(&mut self, run: &mut Run<'_, C, D>) -> Result<Vec<u8>, RunError> {
        match run.comm().gather(self.tracker.encode_ids())? {
            Some(parts) => {
                let merged = self
                    .tracker
                    .merged(&parts)
                    .ok_or_else(|| RunError::Invariant("gathering containment: bad message".into()))?;
                Ok(encode_state(&merged))
            }
            None => Ok(Vec::new()),
        }
    }

    fn resume(&mut self, run: &mut Run<'_, C, D>, state: Option<&[u8]>) -> Result<(), RunError> {
        if let Some(bytes) = state {
            let saved: Tracker = decode_state("containment", bytes)?;
            self.tracker = Tracker::resumed(saved, run.rank() == 0);
        }
        Ok(())
    }
}

fn run_rank<C: Comm + ?Sized, const D: usize>(
    comm: &mut C,
    scene: &Scene,
    opts: &RunOptions,
) -> Result<Option<Summary>, RunError> {
    if comm.rank() == 0 {
        prepare_out(opts)?;
    }
    let mut run = Run::<C, D>::new(comm, scene, &opts.config())?;
    let root = run.rank() == 0;
    let size = run.ranks();
    let end = opts.end_time.unwrap_or(scene.simulation.end_time_s);
    let counts = run.counts;
    let mut progress = Progress::new(root && opts.progress, end, counts.total);
    let mut check = ContainmentCheck::new(scene, progress.bar.clone());
    let mut compression = CompressionCheck::new(scene, Some(progress.bar.clone()));
    let mut snapshots = Snapshots::new(scene, &opts.out, (run.rank(), size), &run.solver)?;
    let mut gauges = GaugeSampler::new(scene, Gauges::new(scene, &run.domain), &opts.out);
    let mut wall_log = WallLog::default();
    let mut faults = crate::faults::Faults::new(progress.bar.clone());
    let started = Instant::now();
    run.advance_until(
        Stop { end_time: end, max_steps: opts.max_steps },
        &mut [&mut faults, &mut check, &mut compression, &mut snapshots, &mut gauges, &mut wall_log, &mut progress],
    )?;
    let wall = run.wall_before + started.elapsed().as_secs_f64();

    // Collective wrap-up: accounting and particle counts per rank, containment, trace.
    let rank = run.rank();
    let account = run.accounting.report(rank, &run.memory(), run.solver.particles().len());
    let accounts: Vec<RankAccount> = match run.comm().gather(encode_state(&account))? {
        Some(parts) => parts.iter().map(|p| decode_state(accounting::KEY, p)).collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    let mut owned = Vec::with_capacity(5 * u64::SIZE);
    for n in run.solver.particles().count_by_kind_of(run.solver.sub.n_owned()) {
        (n as u64).put(&mut owned);
    }
    (run.solver.sub.n_idle_walls() as u64).put(&mut owned);
    let (per_rank, idle): (Vec<Counts>, Vec<usize>) = match run.comm().gather(owned)? {
        Some(parts) => parts
            .iter()
            .map(|b| {
                let n = |k: usize| b.get(8 * k..8 * k + 8).and_then(u64::get).map(|n| n as usize);
                Some((Counts::of([n(0)?, n(1)?, n(2)?, n(3)?]), n(4)?))
            })
            .collect::<Option<Vec<_>>>()
            .ok_or_else(|| RunError::Invariant("gathering particle counts: bad message".into()))?
            .into_iter()
            .unzip(),
        None => (Vec::new(), Vec::new()),
    };
    let containment = check.summary(&mut run)?;
    // No more steps: the trace and the plots take the memory the lists held instead of
    // rising above the steps' peak (everything the summary reads of the solver is kept).
    run.solver.release_step_buffers();
    let events = match run.trace.clone() {
        Some(t) => {
            let mine = serde_json::to_vec(&t.take()).map_err(|e| RunError::Invariant(format!("trace: {e}")))?;
            run.comm().gather(mine)?.map(|parts| {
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
    write_balance(&run.balancer, &opts.out, D)?;
    wall_log.write(&opts.out)?;
    let gauges = gauges.gauges;
    if !gauges.is_empty() {
        gauges.write_plots(&opts.out)?;
        gauges.write_maps(&opts.out)?;
    }
    let solver = &run.solver;
    let steps = solver.steps().max(1) as f64;
    let isph = matches!(solver.params().pressure, eisph_physics::PressureModel::Isph { .. });
    let peak = peak_memory_bytes();
    let tiles = run.wall_tiles();
    let walls = WallsReport {
        mode: scene.simulation.walls.name(),
        at_start: counts.wall + counts.dummy,
        peak: run.counts.wall + run.counts.dummy,
        tiles_made: tiles.map(|t| t.0),
        tiles_total: tiles.map(|t| t.1),
        idle_at_end: idle.iter().sum(),
    };
    let counts = run.counts;
    let (halo_over_owned, seconds_per_step) = accounting::run_wide(&accounts);
    let summary = Summary {
        eisph_version: env!("CARGO_PKG_VERSION"),
        scene: scene.path.display().to_string(),
        dimension: D,
        particles: counts,
        steps: solver.steps(),
        simulated_time_s: solver.time(),
        wall_time_s: wall,
        threads: run.threads * size,
        us_per_particle_step: wall * 1e6 / (steps * counts.total as f64),
        us_per_fluid_particle_step: wall * 1e6 / (steps * counts.fluid.max(1) as f64),
        peak_memory_bytes: peak,
        peak_memory_per_particle_bytes: peak.map(|b| b as f64 / counts.total as f64),
        snapshots: snapshots.written,
        interrupted: run.interrupted.map(crate::signals::name),
        restarted_from_step: run.restarted_at,
        last_checkpoint: run.last_checkpoint.clone(),
        checkpoints_written: run.checkpoints_written,
        checkpoint_seconds: run.checkpoint_seconds,
        last_dt_s: solver.last_stats().dt,
        isph_iterations_per_step: isph.then(|| solver.solve_iterations() as f64 / steps),
        isph_last_residual: isph.then(|| solver.last_solve().residual),
        eisph_sweeps: SweepsReport::of(solver),
        final_gauges: gauges.latest(),
        containment: containment.unwrap_or_default(),
        compression: compression.record,
        walls,
        inflow: (!run.solver.inflow().is_empty()).then(|| {
            let cell = solver.params().dx.powi(D as i32);
            InflowReport {
                particles: run.inflow,
                volume_in: run.inflow.entered as f64 * cell,
                volume_removed: run.inflow.removed as f64 * cell,
                volume_expected: run.solver.inflow().inlets.iter().map(|i| i.expected_volume).sum(),
            }
        }),
        parallel: Parallel {
            backend: run.comm().backend(),
            ranks: size,
            threads_per_rank: run.threads,
            split: run.split,
            particles_per_rank: per_rank,
            messages_per_step: accounts.iter().map(|a| a.messages_per_step).sum(),
            bytes_per_step: accounts.iter().map(|a| a.bytes_per_step).sum(),
            halo_over_owned,
            seconds_per_step,
            per_rank: accounts,
            overlap: events.as_deref().map(overlap),
            balance: run.balancer.report(),
        },
        options: scene.clone(),
    };
    write_summary(&opts.out, &summary)?;
    Ok(Some(summary))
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

fn update_bar<const D: usize>(bar: &ProgressBar, solver: &Solver<D>, started: Instant, before: u64, particles: usize) {
    let rate = (solver.steps() - before) as f64 / started.elapsed().as_secs_f64().max(1e-9);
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

/// `balance.csv` and `plots/balance.png` in `out` (rank 0; nothing without windows):
/// (a) time per step and particles against step, (b) each rank's share of the plan.
fn write_balance(balancer: &Balancer, out: &Path, dim: usize) -> Result<(), RunError> {
    if balancer.log.is_empty() {
        return Ok(());
    }
    write_atomic(&out.join("balance.csv"), balance::csv(&balancer.log).as_bytes())?;
    let dir = out.join("plots");
    std::fs::create_dir_all(&dir).map_err(|source| OutputError::Io { path: dir.clone(), source })?;
    let steps = |f: &dyn Fn(&Window) -> f64| balancer.log.iter().map(|w| (w.step as f64, f(w))).collect::<Vec<_>>();
    let ranks = balancer.log[0].measured.len();
    let mut time = Figure::new(
        format!("(a) time per step, balance = {}", balancer.policy.name()),
        "step",
        "ms per step; particles / 10⁴",
    )
    .with_series(Series::line("wall time per step [ms]", steps(&|w| w.step_seconds * 1e3)))
    .with_series(Series::line(
        "slowest rank's busy time [ms]",
        steps(&|w| w.measured.iter().fold(0.0_f64, |a, &b| a.max(b)) * 1e3),
    ))
    .with_series(Series::line("particles / 10⁴", steps(&|w| w.particles as f64 * 1e-4)));
    time.log_y = false;
    let unit = if dim == 3 { "area in x–y [m²]" } else { "width in x [m]" };
    let mut share = Figure::new("(b) each rank's share of the plan", "step", unit);
    for r in 0..ranks {
        share =
            share.with_series(Series::line(format!("rank {r}"), steps(&|w| w.extent.get(r).copied().unwrap_or(0.0))));
    }
    write_panels(&dir.join("balance.png"), &[time, share])?;
    Ok(())
}
