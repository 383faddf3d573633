//! `eisph study`: run time against error over a grid of scene variants.
//!
//! `--vary dx=0.05,0.025,pressure=eisph,wcsph` takes the Cartesian product of the listed
//! values (a token with `=` starts a key, the tokens after it are its values) and runs each
//! variant of the scene in this process, one after another, on one rank. Each variant is
//! the scene text with the keys replaced, parsed and validated like any scene, so a bad
//! value is reported with file, key and line. A fixed Δt follows dx (Δt ∝ dx, the scene's
//! Courant number) unless `dt` is varied too.
//!
//! The error of a variant is measured against the case's reference:
//! - `hydrostatic`: relative L2 error of p against ρ0 g (H − z) over fluid deeper than 3 dx
//!   at the end (H: top of the fluid blocks), as tests/hydrostatic.rs checks it;
//! - `front`: mean |ΔZ| of the front gauge's nondimensional position against its reference
//!   table over the reference points inside the simulated time (Martin & Moyce for
//!   cases/dam_break_2d), the front sampled every step, after removing the constant time
//!   shift that fits best. The experiment's gate took time to open, so an instantaneous
//!   release leads it by a near-constant time that grows as resolution removes numerical
//!   damping (ΔZ ≈ 0.1 at a/10, 0.26 at a/20, 0.30 at a/40 with EISPH): without the shift
//!   the error grows with resolution and says nothing about cost against accuracy. The
//!   shift (`lead`) and the unshifted mean |ΔZ| (`secondary`) are in study.csv;
//! - `pressure:NAME`: the pressure gauge NAME against its reference, by
//!   [`crate::pressure_error`] — RMS difference, first peak (value and time, of a moving
//!   average inside the first impact window, 0.05 wide unless `--peak-smoothing` says
//!   otherwise) of both, and correlation — in the
//!   reference's units (its `scaling`: p/(ρ0 g H) against t √(g/H) for De Courcy's
//!   sensors). The gauge is sampled as `eisph run` samples it (sensor-face average when it
//!   has `sensor_diameter_m`, the interval's mean when it says `sampling = "mean"`)
//!   at the scene's gauge interval. The window is `--window
//!   T0,T1` in the reference's time units, by default the reference's span; either is cut
//!   to the simulated time. The error is the RMS; `secondary` |peak/reference peak − 1|;
//!   `lead` the reference's peak time minus the simulation's. Each variant's gauge series
//!   and plots against the reference go to `variant-<row>/` (gauges.csv, plots/).
//! - `pressure`: every pressure gauge with a reference, each figured as above in its own
//!   columns (`P1_rms`, `P1_peak`, `P1_ref_peak`, `P1_peak_time`, `P1_ref_peak_time`,
//!   `P1_correlation`, and the window used, `P1_t0`, `P1_t1`); the error is the largest
//!   RMS, `secondary` the largest peak error, `lead` the largest peak time difference.
//!
//! A pressure gauge that is not in the scene, is of another kind or has no reference, and
//! a window outside a reference or after a variant's end, are input errors
//! ([`StudyError::Input`], exit code 2) before anything runs, as a bad `--vary` is.
//!
//! `auto` picks `front` when the scene has a front gauge with a reference, else
//! `hydrostatic`. Cost is the wall time of the step loop, µs per particle per step and the
//! subdomain's bytes per particle. Written: `study.csv` (one row per variant, unstable
//! variants included with their diagnosis) and `pareto.png`, error against wall time on
//! log-log axes with one curve per solver setting (the points of a curve are its
//! resolutions).

mod pressure;
mod report;

use crate::compression::CompressionCheck;
use crate::driver::{Control, KnockOn, Observer, RankJob, Run, RunConfig, RunError, Stop, gather_particles, on_ranks};
use crate::gauges::Gauges;
use crate::reference;
use crate::run::GaugeSampler;
use crate::scene::{GaugeKind, ReferenceFormat, Scene, SceneError, TimeStep};
use crate::setup;
use eisph_physics::{Kind, Particles, StepStats, probes};
use eisph_runtime::Comm;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StudyError {
    #[error("--vary: {0}")]
    Vary(String),
    /// A user's mistake in another option (`--error`, `--window`).
    #[error("{option}: {message}")]
    Input { option: &'static str, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{0}")]
    Setup(#[from] setup::SetupError),
    #[error("{0}")]
    Reference(#[from] reference::ReferenceError),
    #[error("{0}")]
    Output(#[from] crate::output::OutputError),
    #[error("{0}")]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Gauge(#[from] crate::gauges::GaugeError),
    #[error("{0}")]
    Metric(String),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error(transparent)]
    Refused(#[from] crate::preflight::Refusal),
}

impl StudyError {
    /// Whether the user's input (scene, variants or options) was at fault.
    pub fn bad_input(&self) -> bool {
        matches!(
            self,
            StudyError::Vary(_)
                | StudyError::Input { .. }
                | StudyError::Scene(_)
                | StudyError::Setup(_)
                | StudyError::Refused(_)
                | StudyError::Run(RunError::Setup(_) | RunError::Options(_) | RunError::Decomposition(_))
        )
    }
}

impl KnockOn for StudyError {
    fn is_knock_on(&self) -> bool {
        matches!(self, StudyError::Run(e) if e.is_knock_on())
    }
}

/// What a variant's error is measured against.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Metric {
    Auto,
    Hydrostatic,
    Front,
    /// One pressure gauge (`pressure:NAME`), or every one with a reference (`pressure`).
    Pressure(Option<String>),
}

impl std::str::FromStr for Metric {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Metric::Auto),
            "hydrostatic" => Ok(Metric::Hydrostatic),
            "front" => Ok(Metric::Front),
            "pressure" => Ok(Metric::Pressure(None)),
            _ => match s.strip_prefix("pressure:").map(str::trim) {
                Some("") => Err("pressure: wants a gauge name after the colon (pressure:P1)".into()),
                Some(name) => Ok(Metric::Pressure(Some(name.to_string()))),
                None => Err(format!("unknown error measure {s:?} (auto, hydrostatic, front, pressure, pressure:NAME)")),
            },
        }
    }
}

/// The measure a study takes, resolved against its scene.
enum Measure {
    Hydrostatic,
    Front,
    Pressure(Vec<pressure::Target>),
}

impl Measure {
    fn name(&self, metric: &Metric) -> String {
        match (self, metric) {
            (Measure::Hydrostatic, _) => "hydrostatic".into(),
            (Measure::Front, _) => "front".into(),
            (Measure::Pressure(_), Metric::Pressure(Some(g))) => format!("pressure:{g}"),
            (Measure::Pressure(_), _) => "pressure".into(),
        }
    }

    fn pressure_gauges(&self) -> Vec<String> {
        match self {
            Measure::Pressure(t) => t.iter().map(|t| t.name.clone()).collect(),
            _ => Vec::new(),
        }
    }
}

/// A scene key `--vary` can change: its name there, its TOML table and field, and whether
/// its values are strings.
struct Key {
    name: &'static str,
    table: &'static str,
    field: &'static str,
    kind: ValueKind,
}

#[derive(Clone, Copy, PartialEq)]
enum ValueKind {
    Float,
    Int,
    Text,
}

const KEYS: [Key; 19] = [
    Key { name: "dx", table: "simulation", field: "dx_m", kind: ValueKind::Float },
    Key { name: "h_over_dx", table: "simulation", field: "h_over_dx", kind: ValueKind::Float },
    Key { name: "kernel", table: "simulation", field: "kernel", kind: ValueKind::Text },
    Key { name: "pressure", table: "pressure", field: "solver", kind: ValueKind::Text },
    Key { name: "sweeps", table: "pressure", field: "sweeps", kind: ValueKind::Int },
    Key { name: "sweep_tolerance", table: "pressure", field: "sweep_tolerance", kind: ValueKind::Float },
    Key { name: "shifting", table: "pressure", field: "shifting", kind: ValueKind::Float },
    Key { name: "shifting_surface", table: "pressure", field: "shifting_surface", kind: ValueKind::Float },
    Key { name: "alpha", table: "pressure", field: "alpha", kind: ValueKind::Float },
    Key { name: "wall_damping", table: "pressure", field: "wall_damping", kind: ValueKind::Float },
    Key { name: "gradient", table: "pressure", field: "gradient", kind: ValueKind::Text },
    Key {
        name: "density_error_diffusion",
        table: "pressure",
        field: "density_error_diffusion",
        kind: ValueKind::Float,
    },
    Key { name: "passes", table: "pressure", field: "passes", kind: ValueKind::Int },
    Key { name: "beta", table: "pressure", field: "beta", kind: ValueKind::Float },
    Key { name: "tolerance", table: "pressure", field: "tolerance", kind: ValueKind::Float },
    Key { name: "dt", table: "time_step", field: "dt_s", kind: ValueKind::Float },
    Key { name: "cfl", table: "time_step", field: "cfl", kind: ValueKind::Float },
    Key { name: "dt_max", table: "time_step", field: "max_s", kind: ValueKind::Float },
    Key { name: "end_time", table: "simulation", field: "end_time_s", kind: ValueKind::Float },
];

/// The keys and values of `--vary`, in the order given.
pub fn parse_vary(specs: &[String]) -> Result<Vec<(String, Vec<String>)>, StudyError> {
    let mut axes: Vec<(String, Vec<String>)> = Vec::new();
    for token in specs.iter().flat_map(|s| s.split(',')).map(str::trim).filter(|t| !t.is_empty()) {
        let value = match token.split_once('=') {
            Some((k, v)) => {
                let k = k.trim();
                if !KEYS.iter().any(|key| key.name == k) {
                    let known: Vec<&str> = KEYS.iter().map(|k| k.name).collect();
                    return Err(StudyError::Vary(format!("unknown key {k:?} (known: {})", known.join(", "))));
                }
                if axes.iter().any(|(n, _)| n == k) {
                    return Err(StudyError::Vary(format!("{k} is given twice")));
                }
                axes.push((k.to_string(), Vec::new()));
                v.trim()
            }
            None => token,
        };
        let Some((name, values)) = axes.last_mut() else {
            return Err(StudyError::Vary(format!("{token:?} comes before any key=value")));
        };
        if !value.is_empty() {
            let kind = KEYS.iter().find(|k| k.name == name).map(|k| k.kind).unwrap_or(ValueKind::Text);
            let ok = match kind {
                ValueKind::Float => value.parse::<f64>().is_ok_and(f64::is_finite),
                ValueKind::Int => value.parse::<i64>().is_ok(),
                ValueKind::Text => true,
            };
            if !ok {
                return Err(StudyError::Vary(format!("{name} = {value:?} is not a number")));
            }
            values.push(value.to_string());
        }
    }
    if let Some((name, _)) = axes.iter().find(|(_, v)| v.is_empty()) {
        return Err(StudyError::Vary(format!("{name} has no values")));
    }
    Ok(axes)
}

/// Every combination of the axes' values (the last axis varies fastest).
fn product(axes: &[(String, Vec<String>)]) -> Vec<Vec<(String, String)>> {
    let mut out = vec![Vec::new()];
    for (name, values) in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                values.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push((name.clone(), v.clone()));
                    p
                })
            })
            .collect();
    }
    out
}

/// The scene text with `overrides` applied, parsed and validated under `path`'s name. A
/// variant on another solver than eisph drops the scene's `sweep_tolerance`.
pub fn variant(text: &str, path: &Path, overrides: &[(String, String)]) -> Result<Scene, StudyError> {
    let base = Scene::parse(text, path)?;
    let mut doc: toml_edit::DocumentMut =
        text.parse().map_err(|e| StudyError::Vary(format!("{}: {e}", path.display())))?;
    let varied = |n: &str| overrides.iter().any(|(k, _)| k == n);
    let mut set = |table: &str, field: &str, value: toml_edit::Item| {
        if doc.get(table).is_none() {
            doc[table] = toml_edit::table();
        }
        doc[table][field] = value;
    };
    for (name, value) in overrides {
        let key = KEYS.iter().find(|k| k.name == name).expect("checked by parse_vary");
        let item = match key.kind {
            ValueKind::Float => toml_edit::value(value.parse::<f64>().expect("checked")),
            ValueKind::Int => toml_edit::value(value.parse::<i64>().expect("checked")),
            ValueKind::Text => toml_edit::value(value.as_str()),
        };
        if key.name == "dt" {
            set("time_step", "mode", toml_edit::value("fixed"));
        }
        set(key.table, key.field, item);
    }
    // a fixed Δt follows dx unless it is varied itself
    if let (TimeStep::Fixed { dt_s }, true, false) = (&base.time_step, varied("dx"), varied("dt")) {
        let dx: f64 = overrides.iter().find(|(k, _)| k == "dx").and_then(|(_, v)| v.parse().ok()).expect("checked");
        set("time_step", "dt_s", toml_edit::value(dt_s * dx / base.simulation.dx_m));
    }
    set("simulation", "snapshots", toml_edit::value(false));
    // sweeps chosen by their residual are eisph's: a variant on another solver drops the
    // scene's tolerance (one varied along with it is kept, and refused)
    let other_solver = overrides.iter().any(|(k, v)| k == "pressure" && v != "eisph");
    if other_solver && !varied("sweep_tolerance") {
        if let Some(p) = doc.get_mut("pressure").and_then(|p| p.as_table_like_mut()) {
            p.remove("sweep_tolerance");
        }
    }
    Ok(Scene::parse(&doc.to_string(), path)?)
}

/// One finished (or failed) variant.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub overrides: Vec<(String, String)>,
    pub solver: String,
    pub dx: f64,
    pub particles: usize,
    pub fluid: usize,
    /// Ranks the variant ran on.
    pub ranks: usize,
    pub steps: u64,
    pub mean_dt: f64,
    pub wall_s: f64,
    pub us_per_particle_step: f64,
    pub bytes_per_particle: f64,
    pub metric: String,
    pub error: f64,
    /// Front: mean |ΔZ| without the time shift; hydrostatic: pressure noise
    /// std(p − ρ0 g depth)/(ρ0 g H); pressure: the largest |peak/reference peak − 1|.
    pub secondary: f64,
    /// Front: the time shift (lead of the simulation) removed from `error`; pressure: the
    /// reference's first-peak time minus the simulation's, the largest of the gauges.
    pub lead: f64,
    /// Pressure: each gauge's figures (None when the variant failed).
    pub pressure: Vec<(String, Option<crate::pressure_error::PressureError>)>,
    pub isph_iterations_per_step: f64,
    /// EISPH: Jacobi sweeps per step (1 with one fixed sweep; the deterministic cost of
    /// `sweeps`/`sweep_tolerance`, where wall time is noisy).
    pub sweeps_per_step: f64,
    /// The largest |mean ⟨ρ⟩/ρ0 − 1| of the fluid's interior over the run
    /// ([`crate::compression`]): what a step too long for its sweeps costs in volume.
    pub compression: f64,
    /// Empty when the variant ran to its end.
    pub failure: String,
}

/// What `--error pressure` compares, both in the reference's time units: the window
/// (`--window T0,T1`, default the reference's span) and the width of the moving average
/// the first peaks are taken of (`--peak-smoothing`, default
/// [`crate::pressure_error::PeakRule`]'s 0.05; 0: the raw samples).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PressureOptions {
    pub window: Option<(f64, f64)>,
    pub peak_smoothing: Option<f64>,
}

/// Runs the study on `ranks` ranks (or under MPI) and writes `study.csv` and `pareto.png`
/// into `out`; rank 0 returns the outcomes. `pressure` is for the pressure measure only.
pub fn study(
    path: &Path,
    vary: &[String],
    metric: &Metric,
    pressure: PressureOptions,
    out: &Path,
    cfg: &StudyConfig,
) -> Result<Option<Vec<Outcome>>, StudyError> {
    let text = Scene::read(path)?;
    let axes = parse_vary(vary)?;
    let combos = product(&axes);
    // every variant is checked before any runs
    let scenes: Vec<Scene> = combos.iter().map(|o| variant(&text, path, o)).collect::<Result<_, _>>()?;
    for s in &scenes {
        crate::preflight::scene(s, &cfg.limits, None)?;
    }
    for (option, given) in
        [("--window", pressure.window.is_some()), ("--peak-smoothing", pressure.peak_smoothing.is_some())]
    {
        if given && !matches!(metric, Metric::Pressure(_)) {
            return Err(StudyError::Input { option, message: "applies to --error pressure only".into() });
        }
    }
    let measure = match metric {
        Metric::Auto if front_gauge(&scenes[0]).is_some() => Measure::Front,
        Metric::Auto | Metric::Hydrostatic => {
            crate::preflight::still_water(&scenes[0]).map_err(|m| StudyError::Input {
                option: "--error",
                message: format!(
                    "hydrostatic: {}: {m}; measure it with --error front or --error pressure",
                    path.display()
                ),
            })?;
            Measure::Hydrostatic
        }
        Metric::Front if front_gauge(&scenes[0]).is_some() => Measure::Front,
        Metric::Front => {
            return Err(StudyError::Input {
                option: "--error",
                message: format!(
                    "front: {} has no [[gauge]] of type \"front\" with a front_table reference",
                    path.display()
                ),
            });
        }
        Metric::Pressure(gauge) => {
            let labelled: Vec<(String, &Scene)> = combos.iter().map(|o| label(o).join(" ")).zip(&scenes).collect();
            Measure::Pressure(pressure::targets(&scenes[0], gauge.as_deref(), pressure, &labelled)?)
        }
    };
    std::fs::create_dir_all(out)
        .map_err(|source| crate::output::OutputError::Io { path: out.to_path_buf(), source })?;
    let metric = measure.name(metric);
    on_ranks(
        cfg.ranks,
        &StudyJob { path, axes: &axes, combos: &combos, scenes: &scenes, measure: &measure, metric: &metric, out, cfg },
    )
}

/// `key=value` of every override.
fn label(overrides: &[(String, String)]) -> Vec<String> {
    overrides.iter().map(|(a, b)| format!("{a}={b}")).collect()
}

/// How a study runs: ranks, threads, progress lines.
#[derive(Clone, Debug, Default)]
pub struct StudyConfig {
    /// In-process ranks (ignored under MPI, where each process is a rank).
    pub ranks: Option<usize>,
    /// Worker threads per rank.
    pub threads: Option<usize>,
    pub progress: bool,
    /// What the machine allows each variant ([`crate::preflight`]).
    pub limits: crate::preflight::Limits,
}

struct StudyJob<'a> {
    path: &'a Path,
    axes: &'a [(String, Vec<String>)],
    combos: &'a [Vec<(String, String)>],
    scenes: &'a [Scene],
    measure: &'a Measure,
    metric: &'a str,
    out: &'a Path,
    cfg: &'a StudyConfig,
}

impl RankJob for StudyJob<'_> {
    type Output = Vec<Outcome>;
    type Error = StudyError;

    fn run<C: Comm>(&self, comm: &mut C) -> Result<Option<Vec<Outcome>>, StudyError> {
        let root = comm.rank() == 0;
        let run_cfg = RunConfig { threads: self.cfg.threads, ..RunConfig::default() };
        let mut outcomes = Vec::new();
        for (k, (scene, overrides)) in self.scenes.iter().zip(self.combos).enumerate() {
            if root && self.cfg.progress {
                eprintln!("[{}/{}] {} ...", k + 1, self.scenes.len(), label(overrides).join(" "));
            }
            let v = Variant { scene, overrides, measure: self.measure, metric: self.metric };
            let gauge_dir = self.out.join(format!("variant-{}", k + 1));
            let o = match scene.simulation.dimension {
                2 => run_variant::<C, 2>(comm, &v, &gauge_dir, &run_cfg)?,
                _ => run_variant::<C, 3>(comm, &v, &gauge_dir, &run_cfg)?,
            };
            let Some(o) = o else { continue };
            if self.cfg.progress {
                eprintln!(
                    "    {} error {:.4e}, {:.1} s wall, {} steps, {:.3} µs/particle/step{}",
                    o.metric,
                    o.error,
                    o.wall_s,
                    o.steps,
                    o.us_per_particle_step,
                    if o.failure.is_empty() { String::new() } else { format!(" — {}", o.failure) }
                );
            }
            outcomes.push(o);
            report::write_csv(&self.out.join("study.csv"), self.axes, &self.measure.pressure_gauges(), &outcomes)?;
        }
        if !root {
            return Ok(None);
        }
        report::write_pareto(&self.out.join("pareto.png"), self.path, self.axes, self.measure, &outcomes)?;
        Ok(Some(outcomes))
    }
}

/// The first front gauge with a front-table reference.
fn front_gauge(scene: &Scene) -> Option<&crate::scene::Gauge> {
    scene.gauges.iter().find(|g| {
        g.kind == GaugeKind::Front && g.reference.as_ref().is_some_and(|r| r.format == ReferenceFormat::FrontTable)
    })
}

/// The front gauge's position after every step: the largest x of the fluid of all ranks.
struct FrontSampler {
    max_height: Option<f64>,
    series: Vec<(f64, f64)>,
}

impl FrontSampler {
    fn sample<C: Comm + ?Sized, const D: usize>(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        let mut x = [probes::front(&run.solver.sub, self.max_height).unwrap_or(f64::NEG_INFINITY)];
        run.comm().max(&mut x)?;
        if x[0] > f64::NEG_INFINITY {
            self.series.push((run.solver.time(), x[0]));
        }
        Ok(())
    }
}

impl<C: Comm + ?Sized, const D: usize> Observer<C, D> for FrontSampler {
    fn start(&mut self, run: &mut Run<'_, C, D>) -> Result<(), RunError> {
        self.sample(run)
    }

    fn after_step(&mut self, run: &mut Run<'_, C, D>, _: &StepStats) -> Result<Control, RunError> {
        self.sample(run)?;
        Ok(Control::Continue)
    }
}

/// A variant of the scene and how it is measured.
struct Variant<'a> {
    scene: &'a Scene,
    overrides: &'a [(String, String)],
    measure: &'a Measure,
    metric: &'a str,
}

/// One variant on this rank of `comm` (collective); rank 0 gets its outcome, and with the
/// pressure measure writes the gauges' series and plots into `gauge_dir`.
fn run_variant<C: Comm + ?Sized, const D: usize>(
    comm: &mut C,
    v: &Variant<'_>,
    gauge_dir: &Path,
    cfg: &RunConfig,
) -> Result<Option<Outcome>, StudyError> {
    let (scene, overrides) = (v.scene, v.overrides);
    let mut run = Run::<C, D>::new(comm, scene, cfg)?;
    let ranks = run.ranks();
    let counts = run.counts;
    let particles = counts.total;
    let end = scene.simulation.end_time_s;
    let front_def = front_gauge(scene);
    let mut front = FrontSampler { max_height: front_def.and_then(|g| g.max_height_m), series: Vec::new() };
    let sampled = match v.measure {
        Measure::Pressure(targets) => pressure::sampled_scene(scene, targets),
        _ => Scene { gauges: Vec::new(), ..scene.clone() },
    };
    let mut gauges = GaugeSampler::in_memory(&sampled, Gauges::new(&sampled, &run.domain));
    let started = Instant::now();
    let stop = Stop { end_time: end, max_steps: None };
    let mut compression = CompressionCheck::new(scene, None);
    let result = match v.measure {
        Measure::Front => run.advance_until(stop, &mut [&mut front, &mut compression]),
        Measure::Pressure(_) => run.advance_until(stop, &mut [&mut gauges, &mut compression]),
        Measure::Hydrostatic => run.advance_until(stop, &mut [&mut compression]),
    };
    let wall_s = started.elapsed().as_secs_f64();
    let failure = match result {
        Ok(()) => String::new(),
        Err(RunError::Solver(e)) => e.to_string(),
        Err(e) => return Err(e.into()),
    };
    let mut bytes = [run.solver.sub.bytes() as f64];
    run.comm().sum(&mut bytes).map_err(RunError::from)?;
    let (solver, comm) = run.parts();
    let all = gather_particles(comm, solver)?;
    let Some(all) = all else { return Ok(None) };
    let steps = solver.steps();
    let mut error = f64::NAN;
    let mut secondary = f64::NAN;
    let mut lead = f64::NAN;
    let mut pressure_figures = Vec::new();
    if let Measure::Pressure(targets) = v.measure {
        let gauges = &gauges.gauges;
        std::fs::create_dir_all(gauge_dir)
            .map_err(|source| crate::output::OutputError::Io { path: gauge_dir.to_path_buf(), source })?;
        gauges.write_csv(gauge_dir)?;
        gauges.write_plots(gauge_dir)?;
        let figures = if failure.is_empty() { pressure::figures(targets, gauges) } else { vec![None; targets.len()] };
        pressure_figures = targets.iter().map(|t| t.name.clone()).zip(figures).collect();
    }
    if failure.is_empty() {
        match v.measure {
            Measure::Pressure(_) => {
                let figures: Vec<_> = pressure_figures.iter().map(|(_, f)| *f).collect();
                (error, secondary, lead) = pressure::summary(&figures);
            }
            Measure::Front => {
                let g = front_def.expect("checked by study");
                let r = g.reference.as_ref().expect("checked by front_gauge");
                let data = reference::read_front_table(&scene.resolve(&r.file), &r.series)?;
                let scale =
                    crate::gauges::Scale::new(r, GaugeKind::Front, scene.fluid.density_kg_m3, scene.fluid.gravity_m_s2);
                let sim: Vec<(f64, f64)> = front.series.iter().map(|&p| scale.apply(p)).collect();
                let f = front_error(&sim, &data);
                (error, secondary, lead) = (f.shifted, f.raw, f.lead);
            }
            Measure::Hydrostatic => {
                let h = setup::fluid_height(scene) + lowest_fluid(scene);
                let rho0 = scene.fluid.density_kg_m3;
                let g = scene.fluid.gravity_m_s2;
                let e = hydrostatic_error(&all, rho0, g, h, 3.0 * scene.simulation.dx_m);
                error = e.l2;
                secondary = e.noise / (rho0 * g * setup::fluid_height(scene));
            }
        }
    }
    let steps_f = steps.max(1) as f64;
    Ok(Some(Outcome {
        overrides: overrides.to_vec(),
        solver: format!("{:?}", scene.pressure.solver).to_lowercase(),
        dx: scene.simulation.dx_m,
        particles,
        fluid: counts.fluid,
        ranks,
        steps,
        mean_dt: solver.time() / steps_f,
        wall_s,
        us_per_particle_step: wall_s * 1e6 / (steps_f * particles as f64),
        bytes_per_particle: bytes[0] / particles as f64,
        metric: v.metric.to_string(),
        error,
        secondary,
        lead,
        pressure: pressure_figures,
        isph_iterations_per_step: solver.solve_iterations() as f64 / steps_f,
        sweeps_per_step: solver.sweep_count().total as f64 / steps_f,
        compression: compression.record.worst(),
        failure,
    }))
}

fn lowest_fluid(scene: &Scene) -> f64 {
    let d = scene.simulation.dimension;
    scene.fluid_blocks.iter().map(|b| b.min_m[d - 1]).fold(f64::INFINITY, f64::min)
}

/// Pressure against still water.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HydrostaticError {
    /// √(Σ (p − p_h)² / Σ p_h²), p_h = ρ0 g (H − z).
    pub l2: f64,
    /// std(p − p_h) [Pa].
    pub noise: f64,
    pub particles: usize,
}

/// The hydrostatic error of the fluid particles deeper than `min_depth` below `surface`.
pub fn hydrostatic_error<const D: usize>(
    ps: &Particles<D>,
    rho0: f64,
    g: f64,
    surface: f64,
    min_depth: f64,
) -> HydrostaticError {
    let deep: Vec<(f64, f64)> = (0..ps.len())
        .filter(|&i| ps.kind[i] == Kind::Fluid && surface - ps.pos[i].z() > min_depth)
        .map(|i| (ps.p[i], rho0 * g * (surface - ps.pos[i].z())))
        .collect();
    let n = deep.len().max(1) as f64;
    let num: f64 = deep.iter().map(|(p, r)| (p - r).powi(2)).sum();
    let den: f64 = deep.iter().map(|(_, r)| r * r).sum();
    let mean = deep.iter().map(|(p, r)| p - r).sum::<f64>() / n;
    let var = deep.iter().map(|(p, r)| (p - r - mean).powi(2)).sum::<f64>() / n;
    HydrostaticError { l2: (num / den).sqrt(), noise: var.sqrt(), particles: deep.len() }
}

/// How a front compares with its reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontError {
    /// Mean |ΔZ| over the reference points inside the simulated times.
    pub raw: f64,
    /// The same after the constant time shift that minimises it: the error in the front's
    /// course, without the lead an instantaneous release has over an opening gate.
    pub shifted: f64,
    /// That shift (positive: the simulation leads).
    pub lead: f64,
    /// Least-squares front speed over the second half of those times, over the
    /// reference's.
    pub speed_ratio: f64,
}

/// Compares a simulated front with a reference, both as (T, Z).
pub fn front_error(sim: &[(f64, f64)], reference: &[(f64, f64)]) -> FrontError {
    let t_end = sim.last().map_or(0.0, |p| p.0);
    let mean_abs = |lead: f64| {
        let diffs: Vec<f64> = reference
            .iter()
            .filter(|(t, _)| *t <= t_end - lead && *t + lead >= 0.0)
            .filter_map(|&(t, z)| reference::interpolate(sim, t + lead).map(|s| (s - z).abs()))
            .collect();
        if diffs.is_empty() { f64::NAN } else { diffs.iter().sum::<f64>() / diffs.len() as f64 }
    };
    let raw = mean_abs(0.0);
    // the lead in steps of 0.005 (nondimensional time) up to 1
    let (mut shifted, mut lead) = (raw, 0.0);
    for k in 1..=200 {
        let l = 0.005 * k as f64;
        let e = mean_abs(-l);
        if e < shifted {
            (shifted, lead) = (e, l);
        }
    }
    let range = 0.5 * t_end..=t_end;
    let speed_ratio =
        match (reference::least_squares_slope(sim, range.clone()), reference::least_squares_slope(reference, range)) {
            (Some(a), Some(b)) if b != 0.0 => a / b,
            _ => f64::NAN,
        };
    FrontError { raw, shifted, lead, speed_ratio }
}

/// Default output folder of a study of `scene`.
pub fn default_out(scene: &Path) -> PathBuf {
    PathBuf::from("out").join(format!(
        "{}-study",
        scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into())
    ))
}
