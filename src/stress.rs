//! `eisph stress`: how far a scene's time step and pressure parameters can be pushed before
//! a run goes wrong, and how still water drifts over long runs.
//!
//! Each variant of the scene (α, K sweeps per step, optionally a fixed Δt) runs on one
//! subdomain, with these checks after every step; the first that fails stops the run with
//! a [`Diagnosis`] (check, particle id and position, step, time) instead of carrying NaNs on:
//!
//! - `finite`: x, u, p and ρ of every particle are finite (the solver's own non-finite
//!   velocity check is reported under this name too);
//! - `speed`: |u| ≤ 10 √(2 g H) for fluid, H the fluid height ([`setup::fluid_height`]):
//!   a column of height H released under gravity never exceeds √(2 g H);
//! - `wall`: no fluid centre more than dx/2 behind a tank's inner face or inside an
//!   obstacle: it has passed the wall particle layer and sits among the wall particles;
//! - `domain`: no fluid particle outside the scene's domain box (a lost particle);
//! - `ke` (only when a bound is given): KE / (M g H) after settling stays below it, for
//!   still water whose slow growth never trips the other checks;
//! - `guard`: the wall guard (`eisph_physics::correction::pressure_acceleration`) held at most
//!   [`GUARD_SHARE`] of the fluid at wall faces in the step: beyond that the walls hold the
//!   fluid by kinematics, not by pressure, and the step is too long for the flow.
//!
//! Figures of a run, over t ≥ t_s (the settling time, default the gravity ramp):
//!
//! - kinetic energy e = KE / (M g H) at the end and its maximum, M the fluid mass, so that
//!   e = ½⟨|u|²⟩ / (g H); still water should keep e ≈ 0, any growth is drift;
//! - mechanical energy change ΔE / (M g H), E = KE + Σ m g z, from t_s to the end
//!   (dissipation makes it negative; a gain is energy the scheme made);
//! - pressure noise, for still water only (one fluid block filling a tank): the standard
//!   deviation of p − ρ0 g (H_s − z) over fluid deeper than 3 dx, H_s the block's surface,
//!   in Pa and over ρ0 g H, at the end and the largest of samples every
//!   [`NOISE_INTERVAL`] steps;
//! - particles through walls and lost (non-zero only in a failed run).
//!
//! A Δt search bisects a bracket [lo, hi] of fixed time steps (geometric midpoints): a
//! Δt is stable when the run reaches the end time (or the step count) passing every check.
//! Its result is also given as the Courant-like number C = Δt √(2 g H) / dx.

use crate::check::CheckError;
use crate::driver::{Control, KnockOn, Observer, RankJob, Run, RunConfig, RunError, Stop, gather_particles, on_ranks};
use crate::output::{OutputError, write_atomic};
use crate::scene::{Scene, TimeStep};
use crate::setup::{self, Domain, SetupError};
use eisph_physics::{Kind, Particles, Solver, SolverError, StepStats};
use eisph_runtime::{Comm, LocalComm};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use thiserror::Error;

/// Steps between pressure-noise samples after settling.
pub const NOISE_INTERVAL: u64 = 100;

/// The speed bound of the `speed` check, in units of √(2 g H).
pub const SPEED_BOUND: f64 = 10.0;

/// The `guard` check's bound on the share of the fluid the wall guard may hold in one
/// step. In the shipped dam breaks it holds at most 1–2 particles per step (Marrone:
/// 0.06 % of the fluid); in dam_break_2d at a/20 (800 fluid particles) 1 at the adaptive
/// Δt and at fixed Δt = 1.1e-3 s, 10 at 2.5e-3 s, 100 at 7e-3 s.
pub const GUARD_SHARE: f64 = 0.01;

/// The most bisections of `--dt-search` (60 halvings in log of a bracket of any width
/// reach [`BRACKET_RESOLUTION`]).
pub const MAX_BISECTIONS: usize = 60;

/// A bisection stops when HI/LO − 1 is below this: Δt no longer changes.
pub const BRACKET_RESOLUTION: f64 = 1e-12;

/// Fluid shallower than this many dx is left out of the pressure noise (the free-surface
/// rows, where p is clamped and the ghost surface acts).
pub const NOISE_MIN_DEPTH_DX: f64 = 3.0;

#[derive(Debug, Error)]
pub enum StressError {
    #[error(transparent)]
    Options(#[from] CheckError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("cannot create {}: {source}", path.display())]
    Folder {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Run(#[from] RunError),
}

impl KnockOn for StressError {
    fn is_knock_on(&self) -> bool {
        matches!(self, StressError::Run(e) if e.is_knock_on())
    }
}

impl StressError {
    /// Whether the user's input (scene or options) was at fault.
    pub fn bad_input(&self) -> bool {
        matches!(self, StressError::Options(_) | StressError::Setup(_))
    }
}

/// How long each run lasts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Length {
    /// To this simulated time [s].
    Until(f64),
    /// This many steps, whatever the time.
    Steps(u64),
}

/// What `eisph stress` runs.
#[derive(Clone, Debug, PartialEq)]
pub struct StressOptions {
    pub length: Length,
    /// Figures are taken from this time on [s] (default: the gravity ramp).
    pub settle_time: Option<f64>,
    /// Bound on KE / (M g H) after settling (the `ke` check; none: not checked).
    pub max_ke: Option<f64>,
    /// α values (empty: the scene's).
    pub alphas: Vec<f64>,
    /// K values, fixed sweeps per step (empty: the scene's sweeps, chosen by their residual if it asks).
    pub sweeps: Vec<usize>,
    /// Bisect fixed Δt in [lo, hi] for every (α, K) instead of running the scene's time step.
    pub dt_search: Option<(f64, f64)>,
    pub bisections: usize,
    /// In-process ranks (ignored under MPI, where each process is a rank).
    pub ranks: Option<usize>,
    /// Worker threads per rank (default: the cores of the cpuset shared by the ranks).
    pub threads: Option<usize>,
    /// Folder for `stress.csv` and `dt_search.csv` (none: write nothing).
    pub out: Option<PathBuf>,
    /// For every failed run, replay it and write the failing particle's neighbourhood over
    /// this many steps before the failure to `failure-<row>.csv` in `out`.
    pub dump_steps: Option<u64>,
}

impl StressOptions {
    /// Runs to the scene's end time with its α, K and time step.
    pub fn new(scene: &Scene) -> Self {
        Self {
            length: Length::Until(scene.simulation.end_time_s),
            settle_time: None,
            max_ke: None,
            alphas: Vec::new(),
            sweeps: Vec::new(),
            dt_search: None,
            bisections: 6,
            ranks: None,
            threads: None,
            out: None,
            dump_steps: None,
        }
    }

    fn validate(&self) -> Result<(), CheckError> {
        let positive = |option: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(CheckError::new(option, format!("must be positive, not {v}")))
            }
        };
        match self.length {
            Length::Until(t) => positive("--end-time", t)?,
            Length::Steps(0) => return Err(CheckError::new("--steps", "must be at least 1")),
            Length::Steps(_) => {}
        }
        if let Some(t) = self.settle_time
            && !(t.is_finite() && t >= 0.0)
        {
            return Err(CheckError::new("--settle-time", format!("must be zero or positive, not {t}")));
        }
        if let Some(e) = self.max_ke {
            positive("--max-ke", e)?;
        }
        // the range of the scene's pressure.alpha
        if let Some(a) = self.alphas.iter().find(|a| !(0.0..=1.0).contains(*a)) {
            return Err(CheckError::new("--alpha", format!("{a} is outside 0 … 1 (as pressure.alpha)")));
        }
        if self.sweeps.contains(&0) {
            return Err(CheckError::new("--sweeps", "must be at least 1"));
        }
        if let Some((lo, hi)) = self.dt_search {
            positive("--dt-search", lo)?;
            positive("--dt-search", hi)?;
            if lo >= hi {
                return Err(CheckError::new("--dt-search", format!("want LO < HI, not {lo} ≥ {hi}")));
            }
            if let Length::Until(t) = self.length
                && t / lo > crate::preflight::MAX_STEPS
            {
                return Err(CheckError::new(
                    "--dt-search",
                    format!(
                        "LO = {lo:e} s makes {:.3e} steps to t = {t} s, more than {:.0e}",
                        t / lo,
                        crate::preflight::MAX_STEPS
                    ),
                ));
            }
        }
        if self.bisections > MAX_BISECTIONS {
            return Err(CheckError::new(
                "--bisections",
                format!(
                    "{} is more than {MAX_BISECTIONS}: the bracket is down to the last bits of f64 long before",
                    self.bisections
                ),
            ));
        }
        if self.dump_steps == Some(0) {
            return Err(CheckError::new("--dump-failure", "must be at least 1 step"));
        }
        if self.threads == Some(0) {
            return Err(CheckError::new("--threads", "must be at least 1"));
        }
        Ok(())
    }
}

/// The `--dt-search` bracket from its two values.
pub fn bracket(values: &[f64]) -> Result<(f64, f64), CheckError> {
    match values {
        [lo, hi] => Ok((*lo, *hi)),
        _ => Err(CheckError::new("--dt-search", format!("want two values LO,HI, not {}", values.len()))),
    }
}

/// The parameters one run changes in the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variant {
    pub alpha: f64,
    /// K sweeps per step, or with `sweep_tolerance` the most a step may take.
    pub sweeps: usize,
    /// The residual that ends a step's sweeps (the scene's); none: K sweeps every step.
    pub sweep_tolerance: Option<f64>,
    /// Fixed Δt [s]; none: the scene's time step.
    pub dt: Option<f64>,
}

impl Variant {
    /// The scene's own α, sweeps and time step.
    pub fn of(scene: &Scene) -> Self {
        let p = &scene.pressure;
        Self { alpha: p.alpha, sweeps: p.sweeps, sweep_tolerance: p.sweep_tolerance, dt: None }
    }

    /// Fixed K sweeps per step (`--sweeps`), whatever the scene chooses them by.
    pub fn fixed_sweeps(self, k: usize) -> Self {
        Self { sweeps: k, sweep_tolerance: None, ..self }
    }

    pub fn apply(&self, scene: &Scene) -> Scene {
        let mut s = scene.clone();
        s.pressure.alpha = self.alpha;
        s.pressure.sweeps = self.sweeps;
        s.pressure.sweep_tolerance = self.sweep_tolerance;
        if let Some(dt_s) = self.dt {
            s.time_step = TimeStep::Fixed { dt_s };
        }
        s
    }
}

/// Which check failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Check {
    Finite,
    Speed,
    Wall,
    Domain,
    KineticEnergy,
    Guard,
}

impl Check {
    pub fn name(self) -> &'static str {
        match self {
            Check::Finite => "finite",
            Check::Speed => "speed",
            Check::Wall => "wall",
            Check::Domain => "domain",
            Check::KineticEnergy => "ke",
            Check::Guard => "guard",
        }
    }
}

/// Why a run stopped: the check, the worst (or first) offending particle, when.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnosis {
    pub check: Check,
    /// Steps completed when the check failed (the failing step included).
    pub step: u64,
    /// Time at the end of the failing step [s].
    pub time: f64,
    pub id: u64,
    pub kind: Kind,
    pub pos: Vec<f64>,
    /// What is wrong with that particle.
    pub detail: String,
    /// How many particles fail the check.
    pub count: usize,
}

impl fmt::Display for Diagnosis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "check `{}` failed at step {} (t = {:.6} s): {} of {} particle id {} at x = {}",
            self.check.name(),
            self.step,
            self.time,
            self.detail,
            self.kind.name(),
            self.id,
            coordinates(&self.pos)
        )?;
        if self.count > 1 { write!(f, " ({} particles fail it)", self.count) } else { Ok(()) }
    }
}

fn coordinates(x: &[f64]) -> String {
    let parts: Vec<String> = x.iter().map(|v| format!("{v:.4}")).collect();
    format!("[{}]", parts.join(", "))
}

/// Pressure noise of still water.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Noise {
    /// Standard deviation of p − ρ0 g (H_s − z) at the end [Pa].
    pub pa: f64,
    /// The same over ρ0 g H.
    pub relative: f64,
    /// The largest relative noise of the samples after settling.
    pub max_relative: f64,
    /// Fluid particles deeper than 3 dx at the end.
    pub particles: usize,
}

/// What one run measured, up to its end or its last step that passed the checks.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figures {
    pub steps: u64,
    pub time: f64,
    pub dt_min: f64,
    pub dt_max: f64,
    pub fluid: usize,
    /// KE / (M g H) at the end.
    pub ke_end: f64,
    /// Largest KE / (M g H) after settling.
    pub ke_max: f64,
    /// (E(end) − E(t_s)) / (M g H), E = KE + Σ m g z.
    pub energy_change: f64,
    pub max_speed: f64,
    /// None unless the scene is still water.
    pub noise: Option<Noise>,
    pub through_walls: usize,
    pub lost: usize,
}

/// One run of a variant.
#[derive(Clone, Debug, PartialEq)]
pub struct RunReport {
    pub variant: Variant,
    pub figures: Figures,
    /// C = Δt √(2 g H) / dx of the fixed Δt, or of the largest Δt taken.
    pub courant: f64,
    pub failure: Option<Diagnosis>,
}

impl RunReport {
    pub fn stable(&self) -> bool {
        self.failure.is_none()
    }
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (v, g) = (&self.variant, &self.figures);
        write!(f, "α = {:.1e}, {}, ", v.alpha, SweepsLabel(v.sweeps, v.sweep_tolerance))?;
        match v.dt {
            Some(dt) => write!(f, "Δt = {dt:.4e} s (C = {:.3})", self.courant)?,
            None if g.dt_min == g.dt_max => write!(f, "Δt = {:.4e} s (C = {:.3})", g.dt_max, self.courant)?,
            None => write!(f, "Δt = {:.3e} … {:.3e} s (C ≤ {:.3})", g.dt_min, g.dt_max, self.courant)?,
        }
        write!(f, ": {} steps to t = {:.4} s, ", g.steps, g.time)?;
        write!(
            f,
            "KE/(MgH) end {:.2e} max {:.2e}, ΔE/(MgH) {:+.2e}, |u|max {:.3e} m/s",
            g.ke_end, g.ke_max, g.energy_change, g.max_speed
        )?;
        if let Some(n) = g.noise {
            write!(
                f,
                ", noise {:.2} Pa = {:.3} % ρ0gH (max {:.3} %)",
                n.pa,
                100.0 * n.relative,
                100.0 * n.max_relative
            )?;
        }
        write!(f, ", {} through walls, {} lost", g.through_walls, g.lost)?;
        match &self.failure {
            None => write!(f, ": stable"),
            Some(d) => write!(f, ": UNSTABLE, {d}"),
        }
    }
}

/// "K = 2", or "K ≤ 32 (τ = 1e-2)" for sweeps chosen by their residual.
struct SweepsLabel(usize, Option<f64>);

impl fmt::Display for SweepsLabel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.1 {
            None => write!(f, "K = {}", self.0),
            Some(t) => write!(f, "K ≤ {} (τ = {t:.0e})", self.0),
        }
    }
}

/// A bisection of fixed Δt for one (α, K).
#[derive(Clone, Debug, PartialEq)]
pub struct DtSearch {
    pub alpha: f64,
    pub sweeps: usize,
    pub sweep_tolerance: Option<f64>,
    pub bracket: (f64, f64),
    /// The largest Δt found stable (none: the bracket's bottom failed).
    pub largest_stable: Option<f64>,
    /// The smallest Δt found unstable and why (none: the bracket's top passed).
    pub smallest_unstable: Option<(f64, Diagnosis)>,
    /// √(2 g H) / dx: C = Δt times this.
    pub courant_per_s: f64,
}

impl fmt::Display for DtSearch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "α = {:.1e}, {}: largest stable Δt ", self.alpha, SweepsLabel(self.sweeps, self.sweep_tolerance))?;
        match self.largest_stable {
            Some(dt) => write!(f, "{dt:.4e} s (C = {:.3})", dt * self.courant_per_s)?,
            None => write!(f, "below the bracket's {:.4e} s", self.bracket.0)?,
        }
        match &self.smallest_unstable {
            Some((dt, d)) => write!(f, "; unstable at {dt:.4e} s (C = {:.3}): {d}", dt * self.courant_per_s),
            None => write!(f, "; the bracket's top {:.4e} s is stable", self.bracket.1),
        }
    }
}

/// Everything a stress invocation ran.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StressReport {
    pub runs: Vec<RunReport>,
    pub searches: Vec<DtSearch>,
    /// Ranks every run ran on.
    pub ranks: usize,
}

/// Runs every variant the options ask for (the product of α and K values; with a Δt search,
/// a bisection for each) on `opts.ranks` ranks (or under MPI), calling `on_run` after each
/// run, and writes `stress.csv` (one row per run) and `dt_search.csv` into `opts.out`,
/// rewritten after every run. Rank 0 prints, writes and returns the report.
pub fn stress(
    scene: &Scene,
    opts: &StressOptions,
    on_run: impl FnMut(&RunReport) + Send,
    on_dump: impl FnMut(&Path) + Send,
) -> Result<Option<StressReport>, StressError> {
    opts.validate()?;
    match scene.simulation.dimension {
        2 => drop(setup::build::<2>(scene)?),
        _ => drop(setup::build::<3>(scene)?),
    }
    if let Some(dir) = &opts.out {
        std::fs::create_dir_all(dir).map_err(|source| StressError::Folder { path: dir.clone(), source })?;
    }
    let job = StressJob { scene, opts, on_run: Mutex::new(Box::new(on_run)), on_dump: Mutex::new(Box::new(on_dump)) };
    on_ranks(opts.ranks, &job)
}

type Callback<'a, T> = Mutex<Box<dyn FnMut(&T) + Send + 'a>>;

struct StressJob<'a> {
    scene: &'a Scene,
    opts: &'a StressOptions,
    on_run: Callback<'a, RunReport>,
    on_dump: Callback<'a, Path>,
}

impl RankJob for StressJob<'_> {
    type Output = StressReport;
    type Error = StressError;

    fn run<C: Comm>(&self, comm: &mut C) -> Result<Option<StressReport>, StressError> {
        let (scene, opts) = (self.scene, self.opts);
        let root = comm.rank() == 0;
        let cfg = RunConfig { threads: opts.threads, ..RunConfig::default() };
        let base = Variant::of(scene);
        let alphas = if opts.alphas.is_empty() { vec![base.alpha] } else { opts.alphas.clone() };
        let sweeps: Vec<Option<usize>> =
            if opts.sweeps.is_empty() { vec![None] } else { opts.sweeps.iter().copied().map(Some).collect() };
        let mut report = StressReport { ranks: comm.size(), ..StressReport::default() };
        let limits = Limits { length: opts.length, settle_time: opts.settle_time, max_ke: opts.max_ke };
        for &alpha in &alphas {
            for &k in &sweeps {
                let variant = Variant { alpha, ..base };
                let variant = k.map_or(variant, |k| variant.fixed_sweeps(k));
                let record = |r: RunReport, report: &mut StressReport| -> Result<RunReport, StressError> {
                    if root {
                        (self.on_run.lock().expect("callback"))(&r);
                        report.runs.push(r.clone());
                        write_tables(opts, report)?;
                        if let (Some(n), Some(dir), Some(d)) = (opts.dump_steps, &opts.out, &r.failure) {
                            let path = dir.join(format!("failure-{}.csv", report.runs.len()));
                            dump_failure(scene, &r.variant, d, n, &path)?;
                            (self.on_dump.lock().expect("callback"))(&path);
                        }
                    }
                    Ok(r)
                };
                match opts.dt_search {
                    None => {
                        let r = run_on(comm, scene, &variant, &limits, &cfg)?;
                        record(r, &mut report)?;
                    }
                    Some(bracket) => {
                        let mut trial = |dt: f64, report: &mut StressReport| {
                            let r = run_on(comm, scene, &Variant { dt: Some(dt), ..variant }, &limits, &cfg)?;
                            record(r, report)
                        };
                        let search = bisect(scene, variant, bracket, opts.bisections, |dt| trial(dt, &mut report))?;
                        if root {
                            report.searches.push(search);
                            write_tables(opts, &report)?;
                        }
                    }
                }
            }
        }
        Ok(root.then_some(report))
    }
}

/// Bisects fixed Δt in `bracket` for `variant`'s α and K: `trial` runs one Δt.
pub fn bisect(
    scene: &Scene,
    variant: Variant,
    bracket: (f64, f64),
    bisections: usize,
    mut trial: impl FnMut(f64) -> Result<RunReport, StressError>,
) -> Result<DtSearch, StressError> {
    let mut search = DtSearch {
        alpha: variant.alpha,
        sweeps: variant.sweeps,
        sweep_tolerance: variant.sweep_tolerance,
        bracket,
        largest_stable: None,
        smallest_unstable: None,
        courant_per_s: courant_per_s(scene),
    };
    let (mut lo, mut hi) = bracket;
    if let Some(d) = trial(lo)?.failure {
        search.smallest_unstable = Some((lo, d));
        return Ok(search);
    }
    search.largest_stable = Some(lo);
    match trial(hi)?.failure {
        None => {
            search.largest_stable = Some(hi);
            return Ok(search);
        }
        Some(d) => search.smallest_unstable = Some((hi, d)),
    }
    for _ in 0..bisections {
        let mid = (lo * hi).sqrt();
        // the bracket no longer shrinks: further trials would run the same Δt again
        if hi / lo - 1.0 < BRACKET_RESOLUTION || mid <= lo || mid >= hi {
            break;
        }
        match trial(mid)?.failure {
            None => {
                lo = mid;
                search.largest_stable = Some(mid);
            }
            Some(d) => {
                hi = mid;
                search.smallest_unstable = Some((mid, d));
            }
        }
    }
    Ok(search)
}

/// √(2 g H) / dx of the scene [1/s].
fn courant_per_s(scene: &Scene) -> f64 {
    (2.0 * scene.fluid.gravity_m_s2 * setup::fluid_height(scene)).sqrt() / scene.simulation.dx_m
}

/// How long a run lasts and when its figures start.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    pub length: Length,
    /// Default: the scene's gravity ramp.
    pub settle_time: Option<f64>,
    /// Bound of the `ke` check on KE / (M g H) after settling.
    pub max_ke: Option<f64>,
}

impl Limits {
    fn stop(&self) -> Stop {
        match self.length {
            Length::Until(t) => Stop { end_time: t, max_steps: None },
            Length::Steps(n) => Stop { end_time: f64::INFINITY, max_steps: Some(n) },
        }
    }
}

/// Runs one variant of the scene on one in-process rank with the checks after every step,
/// handing back the final state (the state that failed a check, for an unstable run).
pub fn run_dim<const D: usize>(
    scene: &Scene,
    variant: &Variant,
    limits: &Limits,
    threads: Option<usize>,
) -> Result<(RunReport, Particles<D>), StressError> {
    let mut comm = LocalComm::world(1).pop().expect("one rank");
    let cfg = RunConfig { threads, ..RunConfig::default() };
    let (report, state) = run_variant::<_, D>(&mut comm, scene, variant, limits, &cfg)?;
    Ok((report, state.expect("rank 0 gathers the state")))
}

/// Runs one variant on this rank of `comm` (collective); every rank gets the report.
pub fn run_on<C: Comm + ?Sized>(
    comm: &mut C,
    scene: &Scene,
    variant: &Variant,
    limits: &Limits,
    cfg: &RunConfig,
) -> Result<RunReport, StressError> {
    match scene.simulation.dimension {
        2 => run_variant::<C, 2>(comm, scene, variant, limits, cfg).map(|(r, _)| r),
        3 => run_variant::<C, 3>(comm, scene, variant, limits, cfg).map(|(r, _)| r),
        d => Err(CheckError::new("simulation.dimension", format!("must be 2 or 3, not {d}")).into()),
    }
}

/// [`run_on`] in `D` dimensions, also giving rank 0 every particle of the final state.
fn run_variant<C: Comm + ?Sized, const D: usize>(
    comm: &mut C,
    scene: &Scene,
    variant: &Variant,
    limits: &Limits,
    cfg: &RunConfig,
) -> Result<(RunReport, Option<Particles<D>>), StressError> {
    let scene = &variant.apply(scene);
    let mut run = Run::<C, D>::new(comm, scene, cfg)?;
    let mut checks = Checks::new(scene, &mut run, limits)?;
    let failure = match run.advance_until(limits.stop(), &mut [&mut checks]) {
        Ok(()) => checks.failure.take(),
        Err(RunError::Solver(SolverError::Unstable { step, time, what, id, pos })) => Some(Diagnosis {
            check: Check::Finite,
            step: step + 1,
            time: time + run.solver.next_dt(),
            id,
            kind: Kind::Fluid,
            pos,
            detail: what,
            count: 1,
        }),
        Err(e) => return Err(e.into()),
    };
    let survey = checks.survey(&mut run)?;
    let figures = checks.meter.finish(&mut run, failure.is_none(), survey.through, survey.outside)?;
    let courant = variant.dt.unwrap_or(figures.dt_max) * courant_per_s(scene);
    let (solver, comm) = run.parts();
    let state = gather_particles(comm, solver)?;
    Ok((RunReport { variant: *variant, figures, courant, failure }, state))
}

/// Replays `variant` of `scene` on one in-process rank (deterministic: the same steps as
/// the failed run on any number of ranks) and writes, for the state after each of the
/// `steps` steps before the failure and after the failing step, the failing particle and
/// every particle within r_c of it to `path`: step, time, the Δt the next step takes, the
/// largest pressure change of the last sweep of the step that led there, who (particle or
/// neighbour), id, kind, distance in dx, position, velocity, p and ρ.
pub fn dump_failure(
    scene: &Scene,
    variant: &Variant,
    failure: &Diagnosis,
    steps: u64,
    path: &Path,
) -> Result<(), StressError> {
    let mut comm = LocalComm::world(1).pop().expect("one rank");
    let scene = &variant.apply(scene);
    let csv = match scene.simulation.dimension {
        2 => dump_dim::<2>(&mut comm, scene, failure, steps)?,
        _ => dump_dim::<3>(&mut comm, scene, failure, steps)?,
    };
    write_atomic(path, csv.as_bytes())?;
    Ok(())
}

fn dump_dim<const D: usize>(
    comm: &mut LocalComm,
    scene: &Scene,
    failure: &Diagnosis,
    steps: u64,
) -> Result<String, StressError> {
    let mut run = Run::<LocalComm, D>::new(comm, scene, &RunConfig::default())?;
    let axes: Vec<&str> = (0..D).map(|k| crate::containment::axis_name(k, D)).collect();
    let header = format!(
        "step,time_s,dt_s,sweep_change_pa,who,id,kind,r_over_dx,{},{},p_pa,rho_kg_m3\n",
        axes.iter().map(|a| format!("{a}_m")).collect::<Vec<_>>().join(","),
        axes.iter().map(|a| format!("u{a}_m_s")).collect::<Vec<_>>().join(",")
    );
    let mut dump = Neighbourhood { failure, first: failure.step.saturating_sub(steps), csv: header };
    dump.write(&run.solver, 0.0);
    // the replay ends at the failing step, or earlier where the failure stopped it
    let stop = Stop { end_time: f64::INFINITY, max_steps: Some(failure.step) };
    match run.advance_until(stop, &mut [&mut dump]) {
        Ok(()) | Err(RunError::Solver(_)) => Ok(dump.csv),
        Err(e) => Err(e.into()),
    }
}

/// The observer of [`dump_failure`]: one block of rows per step from `first` on.
struct Neighbourhood<'a> {
    failure: &'a Diagnosis,
    first: u64,
    csv: String,
}

impl Neighbourhood<'_> {
    fn write<const D: usize>(&mut self, solver: &Solver<D>, sweep_change: f64) {
        if solver.steps() < self.first {
            return;
        }
        let dx = solver.params().dx;
        let support = solver.constants().kernel.support();
        let ps = solver.particles();
        let n = solver.sub.n_owned();
        let Some(i) = (0..n).find(|&i| ps.id[i] == self.failure.id) else { return };
        let xi = ps.pos[i];
        let mut near: Vec<(f64, usize)> =
            (0..n).map(|j| ((ps.pos[j] - xi).norm(), j)).filter(|&(r, j)| j == i || r < support).collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(ps.id[a.1].cmp(&ps.id[b.1])));
        for (r, j) in near {
            let who = if j == i { "particle" } else { "neighbour" };
            let x: Vec<String> = ps.pos[j].0.iter().map(|v| format!("{v:.9e}")).collect();
            let u: Vec<String> = ps.vel[j].0.iter().map(|v| format!("{v:.9e}")).collect();
            let _ = writeln!(
                self.csv,
                "{},{:.9e},{:.6e},{:.6e},{who},{},{},{:.4},{},{},{:.9e},{:.9e}",
                solver.steps(),
                solver.time(),
                solver.next_dt(),
                sweep_change,
                ps.id[j],
                ps.kind[j].name(),
                r / dx,
                x.join(","),
                u.join(","),
                ps.p[j],
                ps.rho[j]
            );
        }
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for Neighbourhood<'_> {
    fn after_step(&mut self, run: &mut Run<'_, C, D>, stats: &StepStats) -> Result<Control, RunError> {
        self.write(&run.solver, stats.sweep_change);
        Ok(Control::Continue)
    }
}

/// A check's worst offender on one rank (or of all ranks, combined).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Candidate {
    /// Position of the check in [`CHECK_ORDER`].
    check: usize,
    /// Larger is worse; ties go to the lower id.
    worse: f64,
    id: u64,
    kind: Kind,
    pos: Vec<f64>,
    /// |u|, depth, speed cut: what the detail reports.
    value: f64,
    count: usize,
}

/// The checks in the order they are made (the first that fails is reported).
const CHECK_ORDER: [Check; 6] =
    [Check::Finite, Check::Speed, Check::Wall, Check::Domain, Check::Guard, Check::KineticEnergy];

/// The per-step checks of a run and its meter, as an observer of the run's loop: each rank
/// checks its own particles, rank 0 combines the candidates in check order and every rank
/// learns the verdict, so all stop at the same step with the same diagnosis.
struct Checks<const D: usize> {
    speed_bound: f64,
    domain: Domain<D>,
    dx: f64,
    max_ke: Option<f64>,
    meter: Meter,
    failure: Option<Diagnosis>,
}

impl<const D: usize> Checks<D> {
    fn new<C: Comm + ?Sized>(scene: &Scene, run: &mut Run<'_, C, D>, limits: &Limits) -> Result<Self, RunError> {
        let meter = Meter::new(scene, run, limits.settle_time.unwrap_or(scene.fluid.gravity_ramp_s))?;
        Ok(Self {
            speed_bound: SPEED_BOUND * (2.0 * scene.fluid.gravity_m_s2 * setup::fluid_height(scene)).sqrt(),
            domain: run.domain,
            dx: scene.simulation.dx_m,
            max_ke: limits.max_ke,
            meter,
            failure: None,
        })
    }

    /// This rank's worst offender of each failing check.
    fn candidates<C: Comm + ?Sized>(&self, run: &Run<'_, C, D>, stats: Option<&StepStats>) -> Vec<Candidate> {
        let ps = run.solver.particles();
        let n = run.solver.sub.n_owned();
        let mut out = Vec::new();
        let mut add = |check: Check, worse: f64, i: usize, value: f64, count: usize| {
            let check = CHECK_ORDER.iter().position(|&c| c == check).expect("listed");
            out.push(Candidate {
                check,
                worse,
                id: ps.id[i],
                kind: ps.kind[i],
                pos: ps.pos[i].0.to_vec(),
                value,
                count,
            });
        };
        let finite =
            |i: usize| ps.pos[i].is_finite() && ps.vel[i].is_finite() && ps.p[i].is_finite() && ps.rho[i].is_finite();
        let bad: Vec<usize> = (0..n).filter(|&i| !finite(i)).collect();
        if let Some(&i) = bad.iter().min_by_key(|&&i| ps.id[i]) {
            add(Check::Finite, -(ps.id[i] as f64), i, 0.0, bad.len());
        }
        let fluid = || (0..n).filter(|&i| ps.kind[i] == Kind::Fluid);
        let fast: Vec<usize> = fluid().filter(|&i| ps.vel[i].norm() > self.speed_bound).collect();
        if let Some(&i) = fast.iter().max_by(|&&a, &&b| ps.vel[a].norm().total_cmp(&ps.vel[b].norm())) {
            add(Check::Speed, ps.vel[i].norm(), i, ps.vel[i].norm(), fast.len());
        }
        let survey = run.walls.survey(ps, n);
        if let Some(w) = &survey.worst
            && let Some(i) = (0..n).find(|&i| ps.id[i] == w.id)
        {
            add(Check::Wall, w.depth_m, i, w.depth_m, survey.through);
        }
        let lost: Vec<usize> = fluid().filter(|&i| run.walls.outside_domain(ps.pos[i])).collect();
        if let Some(&i) = lost.iter().min_by_key(|&&i| ps.id[i]) {
            add(Check::Domain, -(ps.id[i] as f64), i, 0.0, lost.len());
        }
        if let Some(stats) = stats
            && (stats.guarded as f64) > GUARD_SHARE * self.meter.fluid as f64
            && let Some((id, cut)) = stats.guarded_most
            && let Some(i) = (0..n).find(|&i| ps.id[i] == id)
        {
            add(Check::Guard, cut, i, cut, stats.guarded);
        }
        if let Some(bound) = self.max_ke
            && self.meter.settled_energy.is_some()
            && self.meter.ke_end > bound
            && let Some(i) = fluid().max_by(|&a, &b| ps.vel[a].norm2().total_cmp(&ps.vel[b].norm2()))
        {
            add(Check::KineticEnergy, ps.vel[i].norm(), i, ps.vel[i].norm(), 1);
        }
        out
    }

    /// Collective: every rank's candidates combined on rank 0 into the first failing
    /// check's diagnosis, sent back to all.
    fn verdict<C: Comm + ?Sized>(
        &self,
        run: &mut Run<'_, C, D>,
        stats: Option<&StepStats>,
    ) -> Result<Option<Diagnosis>, RunError> {
        let mine = self.candidates(run, stats);
        let (step, time) = (run.solver.steps(), run.solver.time());
        let comm = run.comm();
        let all: Vec<Candidate> = if comm.size() == 1 {
            mine
        } else {
            let encoded = serde_json::to_vec(&mine).map_err(|e| RunError::Invariant(format!("checks: {e}")))?;
            let combined = match comm.gather(encoded)? {
                Some(parts) => {
                    let all: Vec<Candidate> = parts
                        .iter()
                        .flat_map(|p| serde_json::from_slice::<Vec<Candidate>>(p).unwrap_or_default())
                        .collect();
                    serde_json::to_vec(&all).unwrap_or_default()
                }
                None => Vec::new(),
            };
            serde_json::from_slice(&comm.broadcast(combined)?)
                .map_err(|e| RunError::Invariant(format!("checks: {e}")))?
        };
        let Some(first) = all.iter().map(|c| c.check).min() else { return Ok(None) };
        let of_check: Vec<&Candidate> = all.iter().filter(|c| c.check == first).collect();
        let count =
            if CHECK_ORDER[first] == Check::Guard { of_check[0].count } else { of_check.iter().map(|c| c.count).sum() };
        let worst = of_check
            .iter()
            .copied()
            .max_by(|a, b| a.worse.total_cmp(&b.worse).then(b.id.cmp(&a.id)))
            .expect("one at least");
        Ok(Some(self.diagnose(CHECK_ORDER[first], worst, count, step, time)))
    }

    fn diagnose(&self, check: Check, c: &Candidate, count: usize, step: u64, time: f64) -> Diagnosis {
        let detail = match check {
            Check::Finite => "non-finite state".to_string(),
            Check::Speed => format!(
                "|u| = {:.3e} m/s above the bound {:.3} m/s = {SPEED_BOUND} √(2 g H)",
                c.value, self.speed_bound
            ),
            Check::Wall => {
                format!("centre {:.3} dx behind a wall face (past its wall layer at dx/2)", c.value / self.dx)
            }
            Check::Domain => {
                format!("left the domain box {} … {}", coordinates(&self.domain.lo.0), coordinates(&self.domain.hi.0))
            }
            Check::Guard => format!(
                "the wall guard held {count} of {} fluid particles ({:.1} %, bound {:.0} %) at wall faces, this one most: the pressure no longer holds the fluid off the walls",
                self.meter.fluid,
                100.0 * count as f64 / self.meter.fluid as f64,
                100.0 * GUARD_SHARE
            ),
            Check::KineticEnergy => format!(
                "KE/(M g H) = {:.5e} above the bound {:.3e}; the fastest, |u| = {:.3e} m/s,",
                self.meter.ke_end,
                self.max_ke.unwrap_or(0.0),
                c.value
            ),
        };
        Diagnosis { check, step, time, id: c.id, kind: c.kind, pos: c.pos.clone(), detail, count }
    }

    /// Collective: fluid through walls and outside the domain, all ranks together.
    fn survey<C: Comm + ?Sized>(&self, run: &mut Run<'_, C, D>) -> Result<crate::containment::Survey, RunError> {
        let local = run.walls.survey_on(run.solver.particles(), run.solver.sub.n_owned(), run.solver.pool());
        Ok(crate::containment::combine_surveys(run.comm(), &local, D)?)
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for Checks<D> {
    fn start(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.failure = self.verdict(run, None)?;
        Ok(())
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, stats: &StepStats) -> Result<Control, RunError> {
        if self.failure.is_some() {
            return Ok(Control::Stop);
        }
        self.meter.after_step(run, stats)?;
        // the meter's KE of this step decides the `ke` check
        self.failure = self.verdict(run, Some(stats))?;
        if self.failure.is_some() {
            // figures stop at the last step that passed
            self.meter.rewind();
            return Ok(Control::Stop);
        }
        self.meter.commit();
        Ok(Control::Continue)
    }
}

/// Figures accumulated over a run (collective: sums over ranks).
struct Meter {
    settle: f64,
    rho0: f64,
    g: f64,
    mass: f64,
    /// M g H.
    scale: f64,
    dx: f64,
    surface: Option<f64>,
    settled_energy: Option<f64>,
    /// Figures up to the last step that passed every check, and of the step being checked.
    passed: Progress,
    current: Progress,
    noise: Option<Noise>,
    fluid: usize,
    ke_end: f64,
}

/// The figures that move with each step.
#[derive(Clone, Copy, Debug, Default)]
struct Progress {
    steps: u64,
    time: f64,
    dt_min: f64,
    dt_max: f64,
    ke_end: f64,
    ke_max: f64,
    energy_end: f64,
    max_speed: f64,
}

impl Meter {
    fn new<C: Comm + ?Sized, const D: usize>(
        scene: &Scene,
        run: &mut Run<'_, C, D>,
        settle: f64,
    ) -> Result<Self, RunError> {
        let fluid = run.counts.fluid;
        let mass = run.solver.constants().mass;
        let (g, h) = (scene.fluid.gravity_m_s2, setup::fluid_height(scene));
        let mut m = Self {
            settle,
            rho0: scene.fluid.density_kg_m3,
            g,
            mass,
            scale: (fluid as f64 * mass * g * h).max(f64::MIN_POSITIVE),
            dx: scene.simulation.dx_m,
            surface: crate::preflight::still_surface(scene),
            settled_energy: None,
            passed: Progress { dt_min: f64::INFINITY, ..Progress::default() },
            current: Progress::default(),
            noise: None,
            fluid,
            ke_end: 0.0,
        };
        let [ke, pe] = m.energies(run)?;
        m.passed.ke_end = ke / m.scale;
        m.passed.energy_end = (ke + pe) / m.scale;
        m.ke_end = m.passed.ke_end;
        if settle <= 0.0 {
            m.settled_energy = Some(m.passed.energy_end);
            m.passed.ke_max = m.passed.ke_end;
            m.sample_noise(run)?;
        }
        m.current = m.passed;
        Ok(m)
    }

    /// Collective: kinetic and potential energy of the fluid, summed over ranks.
    fn energies<C: Comm + ?Sized, const D: usize>(&self, run: &mut Run<'_, C, D>) -> Result<[f64; 2], RunError> {
        let ps = run.solver.particles();
        let n = run.solver.sub.n_owned();
        let fluid = || (0..n).filter(|&i| ps.kind[i] == Kind::Fluid);
        let mut e = [
            fluid().map(|i| 0.5 * self.mass * ps.vel[i].norm2()).sum::<f64>(),
            fluid().map(|i| self.mass * self.g * ps.pos[i].z()).sum::<f64>(),
        ];
        run.comm().sum(&mut e)?;
        Ok(e)
    }

    fn after_step<C: Comm + ?Sized, const D: usize>(
        &mut self,
        run: &mut Run<'_, C, D>,
        stats: &StepStats,
    ) -> Result<(), RunError> {
        let c = &mut self.current;
        *c = self.passed;
        c.steps = run.solver.steps();
        c.time = run.solver.time();
        c.dt_min = c.dt_min.min(stats.dt);
        c.dt_max = c.dt_max.max(stats.dt);
        c.ke_end = stats.kinetic_energy / self.scale;
        c.max_speed = stats.max_speed;
        self.ke_end = c.ke_end;
        if c.time < self.settle - 1e-9 * stats.dt {
            return Ok(());
        }
        let [ke, pe] = self.energies(run)?;
        let energy = (ke + pe) / self.scale;
        if self.settled_energy.is_none() {
            self.settled_energy = Some(energy);
            self.current.ke_max = ke / self.scale;
            self.sample_noise(run)?;
        }
        let c = &mut self.current;
        c.ke_max = c.ke_max.max(c.ke_end);
        c.energy_end = energy;
        if c.steps % NOISE_INTERVAL == 0 {
            self.sample_noise(run)?;
        }
        Ok(())
    }

    fn commit(&mut self) {
        self.passed = self.current;
    }

    fn rewind(&mut self) {
        self.current = self.passed;
    }

    /// Collective: the standard deviation of p − ρ0 g (H_s − z) over fluid deeper than 3 dx,
    /// from every particle gathered on rank 0 in id order (so it is the same on any
    /// decomposition), sent back to all.
    fn sample_noise<C: Comm + ?Sized, const D: usize>(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        let Some(surface) = self.surface else { return Ok(()) };
        let (solver, comm) = run.parts();
        let all = gather_particles(comm, solver)?;
        let found = all
            .map(|ps| crate::study::hydrostatic_error(&ps, self.rho0, self.g, surface, NOISE_MIN_DEPTH_DX * self.dx));
        let mut v = found.map_or([0.0, 0.0], |e| [e.noise, e.particles as f64]);
        if comm.size() > 1 {
            let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
            let back = comm.broadcast(bytes)?;
            for (k, c) in back.chunks_exact(8).take(2).enumerate() {
                v[k] = f64::from_le_bytes(c.try_into().unwrap_or([0; 8]));
            }
        }
        let [pa, n] = v;
        if n == 0.0 {
            return Ok(());
        }
        let relative = pa / (self.rho0 * self.g * surface.max(self.dx));
        let max_relative = self.noise.map_or(relative, |o| o.max_relative.max(relative));
        self.noise = Some(Noise { pa, relative, max_relative, particles: n as usize });
        Ok(())
    }

    /// The figures; the noise is sampled once more at the end of a stable run.
    fn finish<C: Comm + ?Sized, const D: usize>(
        mut self,
        run: &mut Run<'_, C, D>,
        stable: bool,
        through_walls: usize,
        lost: usize,
    ) -> Result<Figures, RunError> {
        if stable && self.settled_energy.is_some() {
            self.sample_noise(run)?;
        }
        let p = self.passed;
        let (dt_min, dt_max) = if p.dt_max == 0.0 { (0.0, 0.0) } else { (p.dt_min, p.dt_max) };
        let energy_change = self.settled_energy.map_or(0.0, |e| p.energy_end - e);
        Ok(Figures {
            steps: p.steps,
            time: p.time,
            dt_min,
            dt_max,
            fluid: self.fluid,
            ke_end: p.ke_end,
            ke_max: p.ke_max,
            energy_change,
            max_speed: p.max_speed,
            noise: self.noise,
            through_walls,
            lost,
        })
    }
}

/// Header of `stress.csv`.
const RUNS_HEADER: &str = "alpha,sweeps,sweep_tolerance,dt_mode,dt_min_s,dt_max_s,courant,steps,time_s,fluid,ke_end,ke_max,\
energy_change,max_speed_m_s,noise_pa,noise_rel,noise_max_rel,through_walls,lost,status,check,step,diagnosis";

/// Header of `dt_search.csv`.
const SEARCH_HEADER: &str = "alpha,sweeps,sweep_tolerance,lo_s,hi_s,largest_stable_s,courant_stable,smallest_unstable_s,courant_unstable,diagnosis";

/// A CSV field: empty when the value is missing, quoted text.
fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:e}")).unwrap_or_default()
}

fn quoted(s: &str) -> String {
    format!("\"{}\"", s.replace('"', "\"\""))
}

fn runs_csv(runs: &[RunReport]) -> String {
    let mut s = format!("{RUNS_HEADER}\n");
    for r in runs {
        let (v, g) = (&r.variant, &r.figures);
        let noise = g.noise;
        let _ = writeln!(
            s,
            "{:e},{},{},{},{:e},{:e},{:.4},{},{:e},{},{:e},{:e},{:e},{:e},{},{},{},{},{},{},{},{},{}",
            v.alpha,
            v.sweeps,
            opt(v.sweep_tolerance),
            if v.dt.is_some() { "fixed" } else { "scene" },
            g.dt_min,
            g.dt_max,
            r.courant,
            g.steps,
            g.time,
            g.fluid,
            g.ke_end,
            g.ke_max,
            g.energy_change,
            g.max_speed,
            opt(noise.map(|n| n.pa)),
            opt(noise.map(|n| n.relative)),
            opt(noise.map(|n| n.max_relative)),
            g.through_walls,
            g.lost,
            if r.stable() { "stable" } else { "unstable" },
            r.failure.as_ref().map_or("", |d| d.check.name()),
            r.failure.as_ref().map_or(String::new(), |d| d.step.to_string()),
            r.failure.as_ref().map_or(String::new(), |d| quoted(&d.to_string())),
        );
    }
    s
}

fn searches_csv(searches: &[DtSearch]) -> String {
    let mut s = format!("{SEARCH_HEADER}\n");
    for d in searches {
        let unstable = d.smallest_unstable.as_ref();
        let _ = writeln!(
            s,
            "{:e},{},{},{:e},{:e},{},{},{},{},{}",
            d.alpha,
            d.sweeps,
            opt(d.sweep_tolerance),
            d.bracket.0,
            d.bracket.1,
            opt(d.largest_stable),
            opt(d.largest_stable.map(|t| t * d.courant_per_s)),
            opt(unstable.map(|u| u.0)),
            opt(unstable.map(|u| u.0 * d.courant_per_s)),
            unstable.map_or(String::new(), |u| quoted(&u.1.to_string())),
        );
    }
    s
}

fn write_tables(opts: &StressOptions, report: &StressReport) -> Result<(), StressError> {
    let Some(dir) = &opts.out else { return Ok(()) };
    write_atomic(&dir.join("stress.csv"), runs_csv(&report.runs).as_bytes())?;
    if opts.dt_search.is_some() {
        write_atomic(&dir.join("dt_search.csv"), searches_csv(&report.searches).as_bytes())?;
    }
    Ok(())
}

/// `out/<scene name>-stress`.
pub fn default_out(scene: &Scene) -> PathBuf {
    let mut name = scene.path.file_stem().map(|s| s.to_os_string()).unwrap_or_else(|| "scene".into());
    name.push("-stress");
    PathBuf::from("out").join(name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn case(name: &str) -> Scene {
        Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("cases").join(name)).expect("shipped case")
    }

    fn diagnosis(check: Check) -> Diagnosis {
        Diagnosis {
            check,
            step: 1,
            time: 0.0,
            id: 0,
            kind: Kind::Fluid,
            pos: vec![0.0, 0.0],
            detail: String::new(),
            count: 1,
        }
    }

    #[test]
    fn bisection_brackets_a_sharp_limit_geometrically() {
        let scene = case("dam_break_2d.toml");
        let limit = 1.234e-3;
        let mut tried = Vec::new();
        let search = bisect(&scene, Variant::of(&scene), (1e-4, 1e-2), 10, |dt| {
            tried.push(dt);
            let failure = (dt > limit).then(|| diagnosis(Check::Speed));
            Ok(RunReport {
                variant: Variant { dt: Some(dt), ..Variant::of(&scene) },
                figures: Figures::default(),
                courant: 0.0,
                failure,
            })
        })
        .unwrap();
        assert_eq!(tried.len(), 12, "bottom, top and 10 bisections");
        let (stable, (unstable, _)) = (search.largest_stable.unwrap(), search.smallest_unstable.unwrap());
        assert!(stable <= limit && limit < unstable, "{stable} … {unstable}");
        assert!((unstable / stable - 100f64.powf(1.0 / 1024.0)).abs() < 1e-9, "100× bracket halved 10 times in log");
    }

    #[test]
    fn bisection_stops_when_the_bracket_no_longer_shrinks() {
        let scene = case("dam_break_2d.toml");
        let limit = 1.234e-3;
        let mut tried = Vec::new();
        let search = bisect(&scene, Variant::of(&scene), (1e-4, 1e-2), MAX_BISECTIONS, |dt| {
            tried.push(dt);
            let failure = (dt > limit).then(|| diagnosis(Check::Speed));
            Ok(RunReport { variant: Variant::of(&scene), figures: Figures::default(), courant: 0.0, failure })
        })
        .unwrap();
        let (stable, (unstable, _)) = (search.largest_stable.unwrap(), search.smallest_unstable.unwrap());
        assert!(unstable / stable - 1.0 < 1e-11, "{stable} … {unstable}");
        // ln(100)/ln(1 + 1e-12) halvings in log: 45, not the 60 allowed
        assert!(tried.len() < 2 + MAX_BISECTIONS, "{} trials", tried.len());
        let mut distinct = tried.clone();
        distinct.sort_by(f64::total_cmp);
        distinct.dedup();
        assert_eq!(distinct.len(), tried.len(), "no Δt is run twice");
    }

    #[test]
    fn bisection_reports_a_bracket_that_holds_no_limit() {
        let scene = case("dam_break_2d.toml");
        let all = |stable: bool| {
            bisect(&scene, Variant::of(&scene), (1e-4, 1e-2), 5, |_| {
                let failure = (!stable).then(|| diagnosis(Check::Wall));
                Ok(RunReport { variant: Variant::of(&scene), figures: Figures::default(), courant: 0.0, failure })
            })
            .unwrap()
        };
        let s = all(true);
        assert_eq!((s.largest_stable, s.smallest_unstable.is_none()), (Some(1e-2), true));
        let u = all(false);
        assert_eq!((u.largest_stable, u.smallest_unstable.map(|u| u.0)), (None, Some(1e-4)));
    }

    #[test]
    fn bad_options_are_check_errors() {
        let scene = case("dam_break_2d.toml");
        let with = |f: &dyn Fn(&mut StressOptions)| {
            let mut o = StressOptions::new(&scene);
            f(&mut o);
            o.validate().map_err(|e| e.option)
        };
        assert_eq!(with(&|_| {}), Ok(()));
        assert_eq!(with(&|o| o.dt_search = Some((1e-3, 1e-4))), Err("--dt-search".into()));
        assert_eq!(with(&|o| o.alphas = vec![0.0, -1.0]), Err("--alpha".into()));
        assert_eq!(with(&|o| o.sweeps = vec![0]), Err("--sweeps".into()));
        assert_eq!(with(&|o| o.length = Length::Steps(0)), Err("--steps".into()));
        assert_eq!(with(&|o| o.max_ke = Some(0.0)), Err("--max-ke".into()));
        assert_eq!(with(&|o| o.alphas = vec![1.5]), Err("--alpha".into()), "pressure.alpha's range");
        assert_eq!(with(&|o| o.bisections = MAX_BISECTIONS + 1), Err("--bisections".into()));
        assert_eq!(with(&|o| o.dump_steps = Some(0)), Err("--dump-failure".into()));
        assert_eq!(with(&|o| o.dt_search = Some((1e-300, 1e-3))), Err("--dt-search".into()), "10⁹ steps at most");
        assert!(bracket(&[1e-4]).is_err() && bracket(&[1e-4, 1e-3]).ok() == Some((1e-4, 1e-3)));
    }
}
