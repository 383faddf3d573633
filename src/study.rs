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
//!   shift (`lead`) and the unshifted mean |ΔZ| (`secondary`) are in study.csv.
//!
//! `auto` picks `front` when the scene has a front gauge with a reference, else
//! `hydrostatic`. Cost is the wall time of the step loop, µs per particle per step and the
//! subdomain's bytes per particle. Written: `study.csv` (one row per variant, unstable
//! variants included with their diagnosis) and `pareto.png`, error against wall time on
//! log-log axes with one curve per solver setting (the points of a curve are its
//! resolutions).

use crate::driver::{Control, KnockOn, Observer, RankJob, Run, RunConfig, RunError, Stop, gather_particles, on_ranks};
use crate::output::write_atomic;
use crate::plot::{Figure, Series, write_png};
use crate::reference;
use crate::scene::{GaugeKind, ReferenceFormat, Scene, SceneError, TimeStep};
use crate::setup;
use eisph_physics::{Kind, Particles, StepStats, probes};
use eisph_runtime::Comm;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum StudyError {
    #[error("--vary: {0}")]
    Vary(String),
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
    #[error("{0}")]
    Metric(String),
    #[error(transparent)]
    Run(#[from] RunError),
}

impl KnockOn for StudyError {
    fn is_knock_on(&self) -> bool {
        matches!(self, StudyError::Run(e) if e.is_knock_on())
    }
}

/// What a variant's error is measured against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    Auto,
    Hydrostatic,
    Front,
}

impl std::str::FromStr for Metric {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Metric::Auto),
            "hydrostatic" => Ok(Metric::Hydrostatic),
            "front" => Ok(Metric::Front),
            _ => Err(format!("unknown error measure {s:?} (auto, hydrostatic, front)")),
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

const KEYS: [Key; 11] = [
    Key { name: "dx", table: "simulation", field: "dx_m", kind: ValueKind::Float },
    Key { name: "h_over_dx", table: "simulation", field: "h_over_dx", kind: ValueKind::Float },
    Key { name: "pressure", table: "pressure", field: "solver", kind: ValueKind::Text },
    Key { name: "sweeps", table: "pressure", field: "sweeps", kind: ValueKind::Int },
    Key { name: "sweep_tolerance", table: "pressure", field: "sweep_tolerance", kind: ValueKind::Float },
    Key { name: "alpha", table: "pressure", field: "alpha", kind: ValueKind::Float },
    Key { name: "beta", table: "pressure", field: "beta", kind: ValueKind::Float },
    Key { name: "tolerance", table: "pressure", field: "tolerance", kind: ValueKind::Float },
    Key { name: "dt", table: "time_step", field: "dt_s", kind: ValueKind::Float },
    Key { name: "cfl", table: "time_step", field: "cfl", kind: ValueKind::Float },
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

/// The scene text with `overrides` applied, parsed and validated under `path`'s name.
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
    pub metric: &'static str,
    pub error: f64,
    /// Front: mean |ΔZ| without the time shift; hydrostatic: pressure noise
    /// std(p − ρ0 g depth)/(ρ0 g H).
    pub secondary: f64,
    /// Front: the time shift (lead of the simulation) removed from `error`.
    pub lead: f64,
    pub isph_iterations_per_step: f64,
    /// Empty when the variant ran to its end.
    pub failure: String,
}

/// Runs the study on `ranks` ranks (or under MPI) and writes `study.csv` and `pareto.png`
/// into `out`; rank 0 returns the outcomes.
pub fn study(
    path: &Path,
    vary: &[String],
    metric: Metric,
    out: &Path,
    cfg: &StudyConfig,
) -> Result<Option<Vec<Outcome>>, StudyError> {
    let text = Scene::read(path)?;
    let axes = parse_vary(vary)?;
    let combos = product(&axes);
    // every variant is checked before any runs
    let scenes: Vec<Scene> = combos.iter().map(|o| variant(&text, path, o)).collect::<Result<_, _>>()?;
    let metric = match metric {
        Metric::Auto if front_gauge(&scenes[0]).is_some() => Metric::Front,
        Metric::Auto => Metric::Hydrostatic,
        m => m,
    };
    if metric == Metric::Front && front_gauge(&scenes[0]).is_none() {
        return Err(StudyError::Metric(format!(
            "{}: the front error needs a [[gauge]] of type \"front\" with a front_table reference",
            path.display()
        )));
    }
    std::fs::create_dir_all(out)
        .map_err(|source| crate::output::OutputError::Io { path: out.to_path_buf(), source })?;
    on_ranks(cfg.ranks, &StudyJob { path, axes: &axes, combos: &combos, scenes: &scenes, metric, out, cfg })
}

/// How a study runs: ranks, threads, progress lines.
#[derive(Clone, Debug, Default)]
pub struct StudyConfig {
    /// In-process ranks (ignored under MPI, where each process is a rank).
    pub ranks: Option<usize>,
    /// Worker threads per rank.
    pub threads: Option<usize>,
    pub progress: bool,
}

struct StudyJob<'a> {
    path: &'a Path,
    axes: &'a [(String, Vec<String>)],
    combos: &'a [Vec<(String, String)>],
    scenes: &'a [Scene],
    metric: Metric,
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
            let label: Vec<String> = overrides.iter().map(|(a, b)| format!("{a}={b}")).collect();
            if root && self.cfg.progress {
                eprintln!("[{}/{}] {} ...", k + 1, self.scenes.len(), label.join(" "));
            }
            let o = match scene.simulation.dimension {
                2 => run_variant::<C, 2>(comm, scene, overrides, self.metric, &run_cfg)?,
                _ => run_variant::<C, 3>(comm, scene, overrides, self.metric, &run_cfg)?,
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
            write_csv(&self.out.join("study.csv"), self.axes, &outcomes)?;
        }
        if !root {
            return Ok(None);
        }
        write_pareto(&self.out.join("pareto.png"), self.path, self.axes, &outcomes)?;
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

/// One variant on this rank of `comm` (collective); rank 0 gets its outcome.
fn run_variant<C: Comm + ?Sized, const D: usize>(
    comm: &mut C,
    scene: &Scene,
    overrides: &[(String, String)],
    metric: Metric,
    cfg: &RunConfig,
) -> Result<Option<Outcome>, StudyError> {
    let mut run = Run::<C, D>::new(comm, scene, cfg)?;
    let ranks = run.ranks();
    let counts = run.counts;
    let particles = counts.total;
    let end = scene.simulation.end_time_s;
    let front_def = front_gauge(scene);
    let mut front = FrontSampler { max_height: front_def.and_then(|g| g.max_height_m), series: Vec::new() };
    let started = Instant::now();
    let stop = Stop { end_time: end, max_steps: None };
    let result = if metric == Metric::Front {
        run.advance_until(stop, &mut [&mut front])
    } else {
        run.advance_until(stop, &mut [])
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
    if failure.is_empty() {
        match metric {
            Metric::Front => {
                let g = front_def.expect("checked by study");
                let r = g.reference.as_ref().expect("checked by front_gauge");
                let data = reference::read_front_table(&scene.resolve(&r.file), &r.series)?;
                let scale =
                    crate::gauges::Scale::new(r, GaugeKind::Front, scene.fluid.density_kg_m3, scene.fluid.gravity_m_s2);
                let sim: Vec<(f64, f64)> = front.series.iter().map(|&p| scale.apply(p)).collect();
                let f = front_error(&sim, &data);
                (error, secondary, lead) = (f.shifted, f.raw, f.lead);
            }
            _ => {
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
        metric: if metric == Metric::Front { "front" } else { "hydrostatic" },
        error,
        secondary,
        lead,
        isph_iterations_per_step: solver.solve_iterations() as f64 / steps_f,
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

fn write_csv(path: &Path, axes: &[(String, Vec<String>)], outcomes: &[Outcome]) -> Result<(), StudyError> {
    let mut s = String::new();
    for (name, _) in axes {
        let _ = write!(s, "{name},");
    }
    s.push_str(
        "solver,dx_m,particles,fluid,ranks,steps,mean_dt_s,wall_s,us_per_particle_step,bytes_per_particle,metric,error,\
         secondary,lead,isph_iterations_per_step,failure\n",
    );
    for o in outcomes {
        for (_, v) in &o.overrides {
            let _ = write!(s, "{v},");
        }
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.6e},{:.3},{:.4},{:.0},{},{:.6e},{:.6e},{:.4},{:.2},\"{}\"",
            o.solver,
            o.dx,
            o.particles,
            o.fluid,
            o.ranks,
            o.steps,
            o.mean_dt,
            o.wall_s,
            o.us_per_particle_step,
            o.bytes_per_particle,
            o.metric,
            o.error,
            o.secondary,
            o.lead,
            o.isph_iterations_per_step,
            o.failure.replace('"', "'")
        );
    }
    write_atomic(path, s.as_bytes())?;
    Ok(())
}

/// Error against wall time, one curve per setting of the keys other than dx.
fn write_pareto(
    path: &Path,
    scene: &Path,
    axes: &[(String, Vec<String>)],
    outcomes: &[Outcome],
) -> Result<(), StudyError> {
    let curve_keys: Vec<&str> = axes.iter().map(|(n, _)| n.as_str()).filter(|n| *n != "dx").collect();
    let mut curves: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for o in outcomes.iter().filter(|o| o.failure.is_empty()) {
        let label: Vec<String> = o
            .overrides
            .iter()
            .filter(|(k, _)| curve_keys.contains(&k.as_str()))
            .map(|(k, v)| if k == "pressure" { v.clone() } else { format!("{k}={v}") })
            .collect();
        let label = if label.is_empty() { o.solver.clone() } else { label.join(" ") };
        match curves.iter_mut().find(|(l, _)| *l == label) {
            Some((_, pts)) => pts.push((o.wall_s, o.error)),
            None => curves.push((label, vec![(o.wall_s, o.error)])),
        }
    }
    let what = match outcomes.first().map(|o| o.metric) {
        Some("front") => "front error: mean |ΔZ| against the reference, lead removed",
        _ => "pressure error: relative L2 against ρ0 g (H − z)",
    };
    let name = scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let mut fig = Figure::new(format!("{name}: error against run time"), "wall time of the run [s]", what).log_log();
    for (label, mut pts) in curves {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        fig = fig.with_series(Series::line(label, pts));
    }
    write_png(path, &fig)?;
    Ok(())
}

/// Default output folder of a study of `scene`.
pub fn default_out(scene: &Path) -> PathBuf {
    PathBuf::from("out").join(format!(
        "{}-study",
        scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into())
    ))
}
