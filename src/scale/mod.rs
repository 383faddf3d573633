//! `eisph scale`: strong and weak scaling of a scene, a cost model fitted to it, and the
//! model's projection to the seed's run [M].
//!
//! For every pair of `--ranks` × `--threads` the scene runs as a child process of this
//! executable (`eisph run … --ranks R --threads T`, or `mpirun -np R eisph run …
//! --expect-ranks R` with `--mpi`), `--repeats` times, without snapshots; the repeat with
//! the median time per step stands for the pair. Strong scaling keeps the scene; weak
//! scaling (`--weak`) sets dx = dx₀ (R T)^(−1/d) so that each core keeps about the
//! particles of the 1 × 1 run (a fixed Δt follows dx, as in `eisph study`).
//!
//! Speed-up and efficiency are against the 1 × 1 run, from the wall time per step t
//! (without the end's checkpoint): strong S = t₁/t_n, E = S/n; weak E = (t₁/N₁)/(n t_n/N_n)
//! (t₁/t_n when N_n = n N₁ exactly) and S = n E, with n = R T cores.
//!
//! First a ping-pong on two ranks of the same backend measures latency, bandwidth and the
//! packing cost ([`pingpong`]); the cost model ([`model`]) is fitted to the one-rank runs
//! and the two-rank one-thread run, and predicts the others, its error on each in `scale.csv`; [`projection`] applies it to
//! 100 M particles on 100 subdomains. Written into `--out`: `scale.csv`, `scale.md`,
//! `scale.json` (ping-pong, model, runs), `scaling.png`, `projection.md`, and `runs/`.

pub mod model;
pub mod pingpong;
pub mod projection;
mod report;
pub mod runs;

use crate::scene::{Scene, SceneError, TimeStep};
use model::{Model, Network, Point};
use pingpong::PingPong;
use runs::{Launcher, RunFigures};
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ScaleError {
    /// A user's mistake in an option.
    #[error("{option}: {message}")]
    Input { option: &'static str, message: String },
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error("{0}")]
    Launch(String),
    #[error("{0}")]
    Summary(String),
    #[error(transparent)]
    Model(#[from] model::ModelError),
    #[error("{0}")]
    Output(#[from] crate::output::OutputError),
    #[error("{0}")]
    Plot(#[from] crate::plot::PlotError),
}

impl ScaleError {
    /// Whether the user's input (scene or options) was at fault.
    pub fn bad_input(&self) -> bool {
        matches!(self, ScaleError::Input { .. } | ScaleError::Scene(_))
    }
}

/// What `eisph scale` was asked.
#[derive(Clone, Debug)]
pub struct ScaleOptions {
    pub scene: PathBuf,
    pub ranks: Vec<usize>,
    pub threads: Vec<usize>,
    pub mpi: bool,
    pub weak: bool,
    pub steps: u64,
    pub repeats: usize,
    pub out: PathBuf,
    pub overwrite: bool,
    /// Base particle spacing [m] (default: the scene's).
    pub dx: Option<f64>,
    /// Predict every run with the model of the study in this folder (its `scale.json`)
    /// instead of fitting one: a weak study, or another backend, checked against a
    /// model fitted elsewhere.
    pub model_from: Option<PathBuf>,
    pub progress: bool,
}

/// A list of counts (`1,2,4`): each at least 1, none twice, in the order given.
pub fn parse_counts(option: &'static str, s: &str) -> Result<Vec<usize>, ScaleError> {
    let bad = |message: String| ScaleError::Input { option, message };
    let mut out = Vec::new();
    for t in s.split(',').map(str::trim) {
        let n: usize = t.parse().map_err(|_| bad(format!("{t:?} is not a whole number (e.g. 1,2,4)")))?;
        if n == 0 {
            return Err(bad("counts must be at least 1".into()));
        }
        if out.contains(&n) {
            return Err(bad(format!("{n} is given twice")));
        }
        out.push(n);
    }
    Ok(out)
}

/// One measured pair: its label, the figures of the median repeat, the model's point.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    pub label: String,
    pub cores: usize,
    pub figures: RunFigures,
    /// Wall time per step of every repeat [s].
    pub repeats_s: Vec<f64>,
    pub speedup: f64,
    pub efficiency: f64,
    pub point: Point,
    pub model: model::Breakdown,
    pub model_error: f64,
    /// Whether the model was fitted to this row ([`model::fits_on`]: 1 × T and 2 × 1).
    pub fitted: bool,
}

/// What a study found.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Study {
    pub scene: String,
    pub weak: bool,
    pub backend: String,
    /// Cores of this machine, which every run shares.
    pub machine_cores: usize,
    pub pingpong: PingPong,
    pub model: Model,
    /// The study whose model this one took (`--model-from`); `None` when fitted here.
    pub model_from: Option<String>,
    pub rows: Vec<Row>,
    pub projection: projection::Projection,
}

impl Study {
    /// The model error of largest magnitude over the rows the model was not fitted to.
    pub fn worst_unfitted_error(&self) -> Option<f64> {
        self.rows
            .iter()
            .filter(|r| !r.fitted)
            .map(|r| r.model_error)
            .reduce(|a, b| if b.abs() > a.abs() { b } else { a })
    }
}

/// The scene text for a run at `dx`: snapshots off, output far apart, a fixed Δt scaled
/// with dx; checked like any scene.
fn run_scene(text: &str, path: &Path, base: &Scene, dx: f64) -> Result<String, ScaleError> {
    let mut doc: toml_edit::DocumentMut =
        text.parse().map_err(|e| ScaleError::Input { option: "SCENE", message: format!("{}: {e}", path.display()) })?;
    doc["simulation"]["dx_m"] = toml_edit::value(dx);
    doc["simulation"]["snapshots"] = toml_edit::value(false);
    doc["simulation"]["output_interval_s"] = toml_edit::value(1e9);
    if let TimeStep::Fixed { dt_s } = base.time_step {
        doc["time_step"]["dt_s"] = toml_edit::value(dt_s * dx / base.simulation.dx_m);
    }
    let text = doc.to_string();
    Scene::parse(&text, path)?;
    Ok(text)
}

/// Scene files written beside the scene (its data paths are relative to it), removed when
/// the study ends.
struct TempScenes(Vec<PathBuf>);

impl Drop for TempScenes {
    fn drop(&mut self) {
        for p in &self.0 {
            std::fs::remove_file(p).ok();
        }
    }
}

/// Refuses a non-empty `out` unless `overwrite`, then clears the study's own files there.
fn prepare_out(out: &Path, overwrite: bool) -> Result<(), ScaleError> {
    let io = |source| crate::output::OutputError::Io { path: out.to_path_buf(), source };
    let busy = std::fs::read_dir(out).map(|mut d| d.next().is_some()).unwrap_or(false);
    if busy && !overwrite {
        return Err(ScaleError::Input {
            option: "--out",
            message: format!("{} is not empty; pass --overwrite to replace an earlier study there", out.display()),
        });
    }
    if out.join("runs").is_dir() {
        std::fs::remove_dir_all(out.join("runs")).map_err(io)?;
    }
    std::fs::create_dir_all(out.join("runs")).map_err(io)?;
    Ok(())
}

/// Runs the study and writes its files into `opts.out`.
pub fn scale(opts: &ScaleOptions) -> Result<Study, ScaleError> {
    let input = |option, message: String| ScaleError::Input { option, message };
    for (option, list) in [("--ranks", &opts.ranks), ("--threads", &opts.threads)] {
        if list.is_empty() || list.contains(&0) {
            return Err(input(option, "counts must be at least 1".into()));
        }
        if !list.contains(&1) {
            return Err(input(
                option,
                "must include 1: the 1 × 1 run is the baseline and what the model is fitted to".into(),
            ));
        }
    }
    if opts.steps == 0 || opts.repeats == 0 {
        return Err(input(if opts.steps == 0 { "--steps" } else { "--repeats" }, "must be at least 1".into()));
    }
    if let Some(dx) = opts.dx
        && !(dx.is_finite() && dx > 0.0)
    {
        return Err(input("--dx", format!("must be positive, not {dx}")));
    }
    if opts.mpi && !cfg!(feature = "mpi") {
        return Err(input(
            "--mpi",
            "this eisph is built without MPI: build it with `cargo build --release --features eisph/mpi`".into(),
        ));
    }
    let given_model = opts.model_from.as_deref().map(read_model).transpose()?;
    let text = Scene::read(&opts.scene)?;
    let base = Scene::parse(&text, &opts.scene)?;
    let dim = base.simulation.dimension;
    let dx0 = opts.dx.unwrap_or(base.simulation.dx_m);
    let launcher = Launcher::new(opts.mpi)?;
    let mut pairs: Vec<(usize, usize)> =
        opts.ranks.iter().flat_map(|&r| opts.threads.iter().map(move |&t| (r, t))).collect();
    pairs.sort_by_key(|&(r, t)| (r * t, r, t));
    // every scene is written and checked before anything runs
    let dir = opts.scene.parent().unwrap_or(Path::new("."));
    let stem = opts.scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    let mut temp = TempScenes(Vec::new());
    let mut scene_of = Vec::with_capacity(pairs.len());
    for &(r, t) in &pairs {
        let dx = if opts.weak { dx0 * ((r * t) as f64).powf(-1.0 / dim as f64) } else { dx0 };
        let path = dir.join(format!(".scale-{stem}-{}-{r}x{t}.toml", std::process::id()));
        let scene_text = run_scene(&text, &opts.scene, &base, dx)?;
        std::fs::write(&path, scene_text)
            .map_err(|source| crate::output::OutputError::Io { path: path.clone(), source })?;
        temp.0.push(path.clone());
        scene_of.push(path);
    }
    prepare_out(&opts.out, opts.overwrite)?;

    if opts.progress {
        eprintln!("ping-pong on 2 ranks ({}) ...", if opts.mpi { "mpi" } else { "in-process" });
    }
    let pp_args: Vec<String> = ["pingpong", "--repeats", "20"].map(String::from).to_vec();
    let pp_text = launcher.output("the ping-pong", 2, &pp_args, false)?;
    let pingpong: PingPong = serde_json::from_str(pp_text.trim())
        .map_err(|e| ScaleError::Summary(format!("the ping-pong's output {pp_text:?}: {e}")))?;

    let mut measured = Vec::with_capacity(pairs.len());
    for (&(r, t), scene) in pairs.iter().zip(&scene_of) {
        let label = format!("{r}x{t}");
        let mut reps = Vec::with_capacity(opts.repeats);
        for k in 1..=opts.repeats {
            if opts.progress {
                eprintln!("[{label}] run {k}/{} ...", opts.repeats);
            }
            let run_dir = opts.out.join("runs").join(format!("{label}-{k}"));
            let mut args: Vec<String> = vec!["run".into(), scene.display().to_string()];
            for (k, v) in [("--threads", t.to_string()), ("--steps", opts.steps.to_string())] {
                args.extend([k.to_string(), v]);
            }
            args.extend(["--quiet", "--overwrite", "--checkpoint-interval", "0", "--out"].map(String::from));
            args.push(run_dir.display().to_string());
            launcher.output(&format!("run {label}"), r, &args, true)?;
            reps.push(RunFigures::read(&run_dir)?);
        }
        let mut times: Vec<f64> = reps.iter().map(|f| f.s_per_step).collect();
        let mid = pingpong::median(&mut times.clone());
        let chosen = reps
            .iter()
            .min_by(|a, b| (a.s_per_step - mid).abs().total_cmp(&(b.s_per_step - mid).abs()))
            .cloned()
            .expect("at least one repeat");
        if opts.progress {
            eprintln!("    {:.4} s per step, {} particles", chosen.s_per_step, chosen.particles);
        }
        times.sort_by(f64::total_cmp);
        measured.push((label, r, t, chosen, times));
    }

    let machine_cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let network = Network {
        latency_s: pingpong.latency_s,
        bandwidth_bytes_per_s: pingpong.bandwidth_bytes_per_s,
        pack_s_per_byte: pingpong.pack_s_per_byte,
        particle_bytes: if dim == 2 {
            eisph_physics::Particles::<2>::PACKED_SIZE as f64
        } else {
            eisph_physics::Particles::<3>::PACKED_SIZE as f64
        },
    };
    let point = |r: usize, t: usize, f: &RunFigures| Point {
        ranks: r,
        ranks_per_node: r,
        threads: t,
        cores: machine_cores,
        load: f.work / r as f64,
        messages_per_step: f.rank_messages_per_step,
        bytes_per_step: f.rank_bytes_per_step,
        migrated_per_step: f.rank_migrated_per_step.unwrap_or(0.0),
        s_per_step: f.s_per_step,
    };
    let points: Vec<Point> = measured.iter().map(|(_, r, t, f, _)| point(*r, *t, f)).collect();
    let model = match &given_model {
        Some(m) => m.clone(),
        None => Model::fit(&points, network)?,
    };
    let (t1, n1) = measured
        .iter()
        .find(|m| m.1 == 1 && m.2 == 1)
        .map(|m| (m.3.s_per_step, m.3.particles as f64))
        .expect("1 × 1 is among the pairs");
    let rows: Vec<Row> = measured
        .into_iter()
        .zip(points)
        .map(|((label, r, t, figures, repeats_s), point)| {
            let n = (r * t) as f64;
            let tn = figures.s_per_step;
            let (speedup, efficiency) = if opts.weak {
                let e = (t1 / n1) / (n * tn / figures.particles as f64);
                (n * e, e)
            } else {
                (t1 / tn, t1 / (n * tn))
            };
            let predicted = model.predict(&point);
            Row {
                label,
                cores: r * t,
                model_error: (predicted.total() - tn) / tn,
                model: predicted,
                fitted: given_model.is_none() && model::fits_on(&point),
                figures,
                repeats_s,
                speedup,
                efficiency,
                point,
            }
        })
        .collect();
    let projection = projection::project(&model, &rows, base.simulation.h_over_dx);
    let study = Study {
        scene: opts.scene.display().to_string(),
        weak: opts.weak,
        backend: rows.first().map_or_else(String::new, |r| r.figures.backend.clone()),
        machine_cores,
        pingpong,
        model,
        model_from: opts.model_from.as_ref().map(|p| p.display().to_string()),
        rows,
        projection,
    };
    report::write(&opts.out, &study)?;
    Ok(study)
}

/// The model of the study in `dir` (`dir/scale.json`, as [`report::write`] writes it).
fn read_model(dir: &Path) -> Result<Model, ScaleError> {
    let bad = |message: String| ScaleError::Input { option: "--model-from", message };
    let path = dir.join("scale.json");
    let text = std::fs::read_to_string(&path).map_err(|e| bad(format!("cannot read {}: {e}", path.display())))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!("{} is not JSON: {e}", path.display())))?;
    let model = json.get("model").ok_or_else(|| bad(format!("{} has no `model`", path.display())))?;
    serde_json::from_value(model.clone()).map_err(|e| bad(format!("{}: `model`: {e}", path.display())))
}

/// Default output folder of a study of `scene`.
pub fn default_out(scene: &Path) -> PathBuf {
    PathBuf::from("out").join(format!(
        "{}-scale",
        scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into())
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_are_whole_positive_and_distinct() {
        assert_eq!(parse_counts("--ranks", "1, 2,4").unwrap(), vec![1, 2, 4]);
        for bad in ["0", "a", "1,,2", "1,1", "-1", "1.5"] {
            let e = parse_counts("--ranks", bad).unwrap_err();
            assert!(e.bad_input(), "{bad}: {e}");
        }
    }

    #[test]
    fn a_run_scene_has_no_snapshots_and_its_fixed_step_follows_dx() {
        let path = Path::new("cases/hydrostatic_2d.toml");
        let text = Scene::read(path).unwrap();
        let base = Scene::parse(&text, path).unwrap();
        let dx = base.simulation.dx_m / 2.0;
        let s = Scene::parse(&run_scene(&text, path, &base, dx).unwrap(), path).unwrap();
        assert_eq!(s.simulation.dx_m, dx);
        assert!(!s.simulation.snapshots);
        if let (TimeStep::Fixed { dt_s: a }, TimeStep::Fixed { dt_s: b }) = (&base.time_step, &s.time_step) {
            assert!((b / a - 0.5).abs() < 1e-12);
        }
    }
}
