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
//! - `guard`: the wall guard (`eisph_physics::stages::pressure_acceleration`) held at most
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
use crate::containment::Walls;
use crate::output::{OutputError, write_atomic};
use crate::scene::{FluidBlock, Scene, TimeStep, WallKind};
use crate::setup::{self, Domain, SetupError};
use eisph_physics::{Kind, Particles, Solver, SolverError, StepStats};
use rayon::ThreadPool;
use std::fmt;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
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
    Solver(SolverError),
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
    /// K values, sweeps per step (empty: the scene's).
    pub sweeps: Vec<usize>,
    /// Bisect fixed Δt in [lo, hi] for every (α, K) instead of running the scene's time step.
    pub dt_search: Option<(f64, f64)>,
    pub bisections: usize,
    /// Worker threads (default: the global rayon pool).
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
        if let Some(a) = self.alphas.iter().find(|a| !(a.is_finite() && **a >= 0.0)) {
            return Err(CheckError::new("--alpha", format!("must be zero or positive, not {a}")));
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
    pub sweeps: usize,
    /// Fixed Δt [s]; none: the scene's time step.
    pub dt: Option<f64>,
}

impl Variant {
    /// The scene's own α, K and time step.
    pub fn of(scene: &Scene) -> Self {
        Self { alpha: scene.pressure.alpha, sweeps: scene.pressure.sweeps, dt: None }
    }

    pub fn apply(&self, scene: &Scene) -> Scene {
        let mut s = scene.clone();
        s.pressure.alpha = self.alpha;
        s.pressure.sweeps = self.sweeps;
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
        write!(f, "α = {:.1e}, K = {}, ", v.alpha, v.sweeps)?;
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

/// A bisection of fixed Δt for one (α, K).
#[derive(Clone, Debug, PartialEq)]
pub struct DtSearch {
    pub alpha: f64,
    pub sweeps: usize,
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
        write!(f, "α = {:.1e}, K = {}: largest stable Δt ", self.alpha, self.sweeps)?;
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
}

/// Runs every variant the options ask for (the product of α and K values; with a Δt search,
/// a bisection for each), calling `on_run` after each run, and writes `stress.csv` (one row
/// per run) and `dt_search.csv` into `opts.out`, rewritten after every run.
pub fn stress(
    scene: &Scene,
    opts: &StressOptions,
    mut on_run: impl FnMut(&RunReport),
    mut on_dump: impl FnMut(&Path),
) -> Result<StressReport, StressError> {
    opts.validate()?;
    match scene.simulation.dimension {
        2 => drop(setup::particles::<2>(scene)?),
        _ => drop(setup::particles::<3>(scene)?),
    }
    let pool = match opts.threads {
        Some(n) => Some(Arc::new(
            eisph_runtime::pool::worker_pool(0, n, eisph_runtime::pool::Pinning::None)
                .map_err(|e| CheckError::new("--threads", format!("worker pool: {e}")))?,
        )),
        None => None,
    };
    if let Some(dir) = &opts.out {
        std::fs::create_dir_all(dir).map_err(|source| StressError::Folder { path: dir.clone(), source })?;
    }
    let base = Variant::of(scene);
    let alphas = if opts.alphas.is_empty() { vec![base.alpha] } else { opts.alphas.clone() };
    let sweeps = if opts.sweeps.is_empty() { vec![base.sweeps] } else { opts.sweeps.clone() };
    let mut report = StressReport::default();
    let limits = Limits { length: opts.length, settle_time: opts.settle_time, max_ke: opts.max_ke };
    for &alpha in &alphas {
        for &k in &sweeps {
            let variant = Variant { alpha, sweeps: k, dt: None };
            let mut record = |r: RunReport, report: &mut StressReport| -> Result<RunReport, StressError> {
                on_run(&r);
                report.runs.push(r.clone());
                write_tables(opts, report)?;
                if let (Some(n), Some(dir), Some(d)) = (opts.dump_steps, &opts.out, &r.failure) {
                    let path = dir.join(format!("failure-{}.csv", report.runs.len()));
                    dump_failure(scene, &r.variant, d, n, pool.as_ref(), &path)?;
                    on_dump(&path);
                }
                Ok(r)
            };
            match opts.dt_search {
                None => {
                    let r = run(scene, &variant, &limits, pool.as_ref())?;
                    record(r, &mut report)?;
                }
                Some(bracket) => {
                    let mut trial = |dt: f64, report: &mut StressReport| {
                        let r = run(scene, &Variant { dt: Some(dt), ..variant }, &limits, pool.as_ref())?;
                        record(r, report)
                    };
                    let search = bisect(scene, variant, bracket, opts.bisections, |dt| trial(dt, &mut report))?;
                    report.searches.push(search);
                    write_tables(opts, &report)?;
                }
            }
        }
    }
    Ok(report)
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

/// Runs one variant of the scene with the checks after every step.
pub fn run(
    scene: &Scene,
    variant: &Variant,
    limits: &Limits,
    pool: Option<&Arc<ThreadPool>>,
) -> Result<RunReport, StressError> {
    match scene.simulation.dimension {
        2 => run_dim::<2>(scene, variant, limits, pool).map(|(r, _)| r),
        3 => run_dim::<3>(scene, variant, limits, pool).map(|(r, _)| r),
        d => Err(CheckError::new("simulation.dimension", format!("must be 2 or 3, not {d}")).into()),
    }
}

/// [`run`] in `D` dimensions, also handing back the solver in its final state (the state
/// that failed a check, for an unstable run).
pub fn run_dim<const D: usize>(
    scene: &Scene,
    variant: &Variant,
    limits: &Limits,
    pool: Option<&Arc<ThreadPool>>,
) -> Result<(RunReport, Solver<D>), StressError> {
    let scene = &variant.apply(scene);
    let (mut solver, domain) = setup::solver::<D>(scene)?;
    if let Some(p) = pool {
        solver.set_pool(p.clone());
    }
    let checks = Checks::new(scene, domain);
    let mut meter = Meter::new(scene, &solver, limits.settle_time.unwrap_or(scene.fluid.gravity_ramp_s));
    let mut failure = checks.check(solver.particles(), 0, 0.0).err();
    while failure.is_none() && !finished(&solver, limits.length) {
        let stats = match solver.step() {
            Ok(s) => s,
            Err(SolverError::Unstable { step, time, what, id, pos }) => {
                let kind = solver.particles().id.iter().position(|&i| i == id).map(|i| solver.particles().kind[i]);
                failure = Some(Diagnosis {
                    check: Check::Finite,
                    step: step + 1,
                    time: time + solver.next_dt(),
                    id,
                    kind: kind.unwrap_or(Kind::Fluid),
                    pos,
                    detail: what,
                    count: 1,
                });
                break;
            }
            Err(e) => return Err(StressError::Solver(e)),
        };
        failure = checks.check(solver.particles(), solver.steps(), solver.time()).err();
        if failure.is_none() {
            failure = checks.guard_check(solver.particles(), &stats, solver.steps(), solver.time());
        }
        if failure.is_none() {
            meter.after_step(&solver, stats.kinetic_energy, stats.dt, stats.max_speed);
            failure = limits.max_ke.and_then(|bound| meter.kinetic_check(solver.particles(), bound));
        }
    }
    let (through_walls, lost) = checks.counts(solver.particles());
    let figures = meter.finish(solver.particles(), failure.is_none(), through_walls, lost);
    let courant = variant.dt.unwrap_or(figures.dt_max) * courant_per_s(scene);
    Ok((RunReport { variant: *variant, figures, courant, failure }, solver))
}

/// Replays `variant` of `scene` (deterministic: the same steps as the failed run) and
/// writes, for the state after each of the `steps` steps before the failure and after the
/// failing step, the failing particle and every particle within r_c of it to `path`: step,
/// time, the Δt the next step takes, the largest pressure change of the last sweep of the
/// step that led there, who (particle or neighbour), id, kind, distance in dx, position,
/// velocity, p and ρ.
pub fn dump_failure(
    scene: &Scene,
    variant: &Variant,
    failure: &Diagnosis,
    steps: u64,
    pool: Option<&Arc<ThreadPool>>,
    path: &Path,
) -> Result<(), StressError> {
    match scene.simulation.dimension {
        2 => dump_dim::<2>(scene, variant, failure, steps, pool, path),
        _ => dump_dim::<3>(scene, variant, failure, steps, pool, path),
    }
}

fn dump_dim<const D: usize>(
    scene: &Scene,
    variant: &Variant,
    failure: &Diagnosis,
    steps: u64,
    pool: Option<&Arc<ThreadPool>>,
    path: &Path,
) -> Result<(), StressError> {
    let scene = &variant.apply(scene);
    let (mut solver, _) = setup::solver::<D>(scene)?;
    if let Some(p) = pool {
        solver.set_pool(p.clone());
    }
    let dx = scene.simulation.dx_m;
    let support = solver.constants().kernel.support();
    let axes: Vec<&str> = (0..D).map(|k| crate::containment::axis_name(k, D)).collect();
    let mut csv = format!(
        "step,time_s,dt_s,sweep_change_pa,who,id,kind,r_over_dx,{},{},p_pa,rho_kg_m3\n",
        axes.iter().map(|a| format!("{a}_m")).collect::<Vec<_>>().join(","),
        axes.iter().map(|a| format!("u{a}_m_s")).collect::<Vec<_>>().join(",")
    );
    let first = failure.step.saturating_sub(steps);
    let mut sweep_change = 0.0;
    loop {
        if solver.steps() >= first {
            let ps = solver.particles();
            let n = solver.sub.n_owned();
            let Some(i) = (0..n).find(|&i| ps.id[i] == failure.id) else { break };
            let xi = ps.pos[i];
            let mut near: Vec<(f64, usize)> =
                (0..n).map(|j| ((ps.pos[j] - xi).norm(), j)).filter(|&(r, j)| j == i || r < support).collect();
            near.sort_by(|a, b| a.0.total_cmp(&b.0).then(ps.id[a.1].cmp(&ps.id[b.1])));
            for (r, j) in near {
                let who = if j == i { "particle" } else { "neighbour" };
                let x: Vec<String> = ps.pos[j].0.iter().map(|v| format!("{v:.9e}")).collect();
                let u: Vec<String> = ps.vel[j].0.iter().map(|v| format!("{v:.9e}")).collect();
                let _ = writeln!(
                    csv,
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
        if solver.steps() >= failure.step {
            break;
        }
        match solver.step() {
            Ok(stats) => sweep_change = stats.sweep_change,
            Err(_) => break,
        }
    }
    write_atomic(path, csv.as_bytes())?;
    Ok(())
}

fn finished<const D: usize>(solver: &Solver<D>, length: Length) -> bool {
    match length {
        Length::Until(t) => solver.time() >= t - 1e-3 * solver.next_dt(),
        Length::Steps(n) => solver.steps() >= n,
    }
}

/// The per-step checks of a scene.
struct Checks<const D: usize> {
    dx: f64,
    speed_bound: f64,
    walls: Walls<D>,
    domain: Domain<D>,
}

impl<const D: usize> Checks<D> {
    fn new(scene: &Scene, domain: Domain<D>) -> Self {
        Self {
            dx: scene.simulation.dx_m,
            speed_bound: SPEED_BOUND * (2.0 * scene.fluid.gravity_m_s2 * setup::fluid_height(scene)).sqrt(),
            walls: Walls::new(scene, domain),
            domain,
        }
    }

    /// All checks on the particles after `step` steps at `time`; the first failing one.
    fn check(&self, ps: &Particles<D>, step: u64, time: f64) -> Result<(), Diagnosis> {
        let fail = |check, i: usize, detail: String, count| Diagnosis {
            check,
            step,
            time,
            id: ps.id[i],
            kind: ps.kind[i],
            pos: ps.pos[i].0.to_vec(),
            detail,
            count,
        };
        let non_finite = |i: usize| {
            [
                ("x", ps.pos[i].is_finite()),
                ("u", ps.vel[i].is_finite()),
                ("p", ps.p[i].is_finite()),
                ("ρ", ps.rho[i].is_finite()),
            ]
            .into_iter()
            .find(|(_, ok)| !ok)
            .map(|(field, _)| field)
        };
        let bad: Vec<usize> = (0..ps.len()).filter(|&i| non_finite(i).is_some()).collect();
        if let Some(&i) = bad.first() {
            let field = non_finite(i).unwrap_or("state");
            return Err(fail(Check::Finite, i, format!("non-finite {field}"), bad.len()));
        }
        let fluid = || (0..ps.len()).filter(|&i| ps.kind[i] == Kind::Fluid);
        let fast: Vec<usize> = fluid().filter(|&i| ps.vel[i].norm() > self.speed_bound).collect();
        if let Some(&i) = fast.iter().max_by(|&&a, &&b| ps.vel[a].norm().total_cmp(&ps.vel[b].norm())) {
            let detail = format!(
                "|u| = {:.3e} m/s above the bound {:.3} m/s = {SPEED_BOUND} √(2 g H)",
                ps.vel[i].norm(),
                self.speed_bound
            );
            return Err(fail(Check::Speed, i, detail, fast.len()));
        }
        let survey = self.walls.survey(ps, ps.len());
        if let Some(w) = &survey.worst {
            let detail =
                format!("centre {:.3} dx behind the {} (past its wall layer at dx/2)", w.depth_m / self.dx, w.wall);
            let i = (0..ps.len()).find(|&i| ps.id[i] == w.id).unwrap_or(0);
            return Err(fail(Check::Wall, i, detail, survey.through));
        }
        let lost: Vec<usize> = fluid().filter(|&i| self.walls.outside_domain(ps.pos[i])).collect();
        if let Some(&i) = lost.first() {
            let detail =
                format!("left the domain box {} … {}", coordinates(&self.domain.lo.0), coordinates(&self.domain.hi.0));
            return Err(fail(Check::Domain, i, detail, lost.len()));
        }
        Ok(())
    }

    /// The `guard` check: the wall guard may hold at most [`GUARD_SHARE`] of the fluid in
    /// one step (`stats` of the step just taken).
    fn guard_check(&self, ps: &Particles<D>, stats: &StepStats, step: u64, time: f64) -> Option<Diagnosis> {
        let fluid = ps.kind.iter().filter(|k| **k == Kind::Fluid).count();
        if (stats.guarded as f64) <= GUARD_SHARE * fluid as f64 {
            return None;
        }
        let id = stats.guarded_most?;
        let i = ps.id.iter().position(|&j| j == id)?;
        Some(Diagnosis {
            check: Check::Guard,
            step,
            time,
            id,
            kind: ps.kind[i],
            pos: ps.pos[i].0.to_vec(),
            detail: format!(
                "the wall guard held {} of {fluid} fluid particles ({:.1} %, bound {:.0} %) at wall faces, this one most: the pressure no longer holds the fluid off the walls",
                stats.guarded,
                100.0 * stats.guarded as f64 / fluid as f64,
                100.0 * GUARD_SHARE
            ),
            count: stats.guarded,
        })
    }

    /// Fluid particles through a wall and outside the domain.
    fn counts(&self, ps: &Particles<D>) -> (usize, usize) {
        let survey = self.walls.survey(ps, ps.len());
        (survey.through, survey.outside)
    }
}

/// The surface H_s of still water: a single fluid block filling a tank's horizontal extent.
fn still_surface(scene: &Scene) -> Option<f64> {
    let d = scene.simulation.dimension;
    let [block]: &[FluidBlock; 1] = scene.fluid_blocks.as_slice().try_into().ok()?;
    let tol = 0.5 * scene.simulation.dx_m;
    let fills = |min: &[f64], max: &[f64]| {
        (0..d - 1).all(|k| (min[k] - block.min_m[k]).abs() < tol && (max[k] - block.max_m[k]).abs() < tol)
    };
    let filled = scene.walls.iter().any(|w| w.kind == WallKind::Tank && fills(&w.min_m, &w.max_m));
    let obstacles = scene.walls.iter().any(|w| w.kind == WallKind::Obstacle);
    (filled && !obstacles).then(|| block.surface_m.unwrap_or(block.max_m[d - 1]))
}

/// Figures accumulated over a run.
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
    steps: u64,
    time: f64,
    dt_min: f64,
    dt_max: f64,
    ke_end: f64,
    ke_max: f64,
    energy_end: f64,
    max_speed: f64,
    noise: Option<Noise>,
    fluid: usize,
}

impl Meter {
    fn new<const D: usize>(scene: &Scene, solver: &Solver<D>, settle: f64) -> Self {
        let ps = solver.particles();
        let fluid = ps.kind.iter().filter(|&&k| k == Kind::Fluid).count();
        let mass = solver.constants().mass;
        let (g, h) = (scene.fluid.gravity_m_s2, setup::fluid_height(scene));
        let mut m = Self {
            settle,
            rho0: scene.fluid.density_kg_m3,
            g,
            mass,
            scale: (fluid as f64 * mass * g * h).max(f64::MIN_POSITIVE),
            dx: scene.simulation.dx_m,
            surface: still_surface(scene),
            settled_energy: None,
            steps: 0,
            time: 0.0,
            dt_min: f64::INFINITY,
            dt_max: 0.0,
            ke_end: 0.0,
            ke_max: 0.0,
            energy_end: 0.0,
            max_speed: 0.0,
            noise: None,
            fluid,
        };
        let ke = kinetic_energy(ps, mass);
        m.ke_end = ke / m.scale;
        m.energy_end = m.energy(ps, ke);
        if settle <= 0.0 {
            m.settled(ps, ke);
        }
        m
    }

    /// (KE + Σ m g z) / (M g H).
    fn energy<const D: usize>(&self, ps: &Particles<D>, ke: f64) -> f64 {
        let pe: f64 =
            (0..ps.len()).filter(|&i| ps.kind[i] == Kind::Fluid).map(|i| self.mass * self.g * ps.pos[i].z()).sum();
        (ke + pe) / self.scale
    }

    fn settled<const D: usize>(&mut self, ps: &Particles<D>, ke: f64) {
        self.settled_energy = Some(self.energy(ps, ke));
        self.ke_max = ke / self.scale;
        self.sample_noise(ps);
    }

    fn after_step<const D: usize>(&mut self, solver: &Solver<D>, ke: f64, dt: f64, max_speed: f64) {
        let ps = solver.particles();
        self.steps = solver.steps();
        self.time = solver.time();
        self.dt_min = self.dt_min.min(dt);
        self.dt_max = self.dt_max.max(dt);
        self.ke_end = ke / self.scale;
        self.max_speed = max_speed;
        if self.time < self.settle - 1e-9 * dt {
            return;
        }
        if self.settled_energy.is_none() {
            self.settled(ps, ke);
        }
        self.ke_max = self.ke_max.max(self.ke_end);
        if self.steps % NOISE_INTERVAL == 0 {
            self.sample_noise(ps);
        }
        self.energy_end = self.energy(ps, ke);
    }

    /// The `ke` check after settling: KE / (M g H) of the last step within `bound`; the
    /// diagnosis names the fastest fluid particle.
    fn kinetic_check<const D: usize>(&self, ps: &Particles<D>, bound: f64) -> Option<Diagnosis> {
        if self.settled_energy.is_none() || self.ke_end <= bound {
            return None;
        }
        let fluid = (0..ps.len()).filter(|&i| ps.kind[i] == Kind::Fluid);
        let i = fluid.max_by(|&a, &b| ps.vel[a].norm2().total_cmp(&ps.vel[b].norm2()))?;
        Some(Diagnosis {
            check: Check::KineticEnergy,
            step: self.steps,
            time: self.time,
            id: ps.id[i],
            kind: ps.kind[i],
            pos: ps.pos[i].0.to_vec(),
            detail: format!(
                "KE/(M g H) = {:.5e} above the bound {bound:.3e}; the fastest, |u| = {:.3e} m/s,",
                self.ke_end,
                ps.vel[i].norm()
            ),
            count: 1,
        })
    }

    /// Standard deviation of p − ρ0 g (H_s − z) over fluid deeper than 3 dx.
    fn sample_noise<const D: usize>(&mut self, ps: &Particles<D>) {
        let Some(surface) = self.surface else { return };
        let e = crate::study::hydrostatic_error(ps, self.rho0, self.g, surface, NOISE_MIN_DEPTH_DX * self.dx);
        if e.particles == 0 {
            return;
        }
        let (pa, n) = (e.noise, e.particles);
        let relative = pa / (self.rho0 * self.g * surface.max(self.dx));
        let max_relative = self.noise.map_or(relative, |o| o.max_relative.max(relative));
        self.noise = Some(Noise { pa, relative, max_relative, particles: n });
    }

    /// The figures; the noise is sampled once more at the end of a stable run.
    fn finish<const D: usize>(mut self, ps: &Particles<D>, stable: bool, through_walls: usize, lost: usize) -> Figures {
        if stable && self.settled_energy.is_some() {
            self.sample_noise(ps);
        }
        if self.dt_max == 0.0 {
            self.dt_min = 0.0;
        }
        let energy_change = self.settled_energy.map_or(0.0, |e| self.energy_end - e);
        Figures {
            steps: self.steps,
            time: self.time,
            dt_min: self.dt_min,
            dt_max: self.dt_max,
            fluid: self.fluid,
            ke_end: self.ke_end,
            ke_max: self.ke_max,
            energy_change,
            max_speed: self.max_speed,
            noise: self.noise,
            through_walls,
            lost,
        }
    }
}

fn kinetic_energy<const D: usize>(ps: &Particles<D>, mass: f64) -> f64 {
    (0..ps.len()).filter(|&i| ps.kind[i] == Kind::Fluid).map(|i| 0.5 * mass * ps.vel[i].norm2()).sum()
}

/// Header of `stress.csv`.
const RUNS_HEADER: &str = "alpha,sweeps,dt_mode,dt_min_s,dt_max_s,courant,steps,time_s,fluid,ke_end,ke_max,\
energy_change,max_speed_m_s,noise_pa,noise_rel,noise_max_rel,through_walls,lost,status,check,step,diagnosis";

/// Header of `dt_search.csv`.
const SEARCH_HEADER: &str =
    "alpha,sweeps,lo_s,hi_s,largest_stable_s,courant_stable,smallest_unstable_s,courant_unstable,diagnosis";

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
            "{:e},{},{},{:e},{:e},{:.4},{},{:e},{},{:e},{:e},{:e},{:e},{},{},{},{},{},{},{},{},{}",
            v.alpha,
            v.sweeps,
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
            "{:e},{},{:e},{:e},{},{},{},{},{}",
            d.alpha,
            d.sweeps,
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
    fn still_water_is_one_block_filling_a_tank() {
        assert_eq!(still_surface(&case("hydrostatic_2d.toml")), Some(0.9));
        assert_eq!(still_surface(&case("dam_break_2d.toml")), None);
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
        assert!(bracket(&[1e-4]).is_err() && bracket(&[1e-4, 1e-3]).ok() == Some((1e-4, 1e-3)));
    }
}
