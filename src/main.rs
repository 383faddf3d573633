//! The `eisph` command line: `run` a scene, `check` it without running, `study` run time
//! against error over variants of it, `stress` it to find where it breaks.

use clap::{Parser, Subcommand};
use eisph::check;
use eisph::driver::RunError;
use eisph::preflight::{self, Limits};
use eisph::run::{RunOptions, run};
use eisph::scene::{Balance, Scene};
use eisph_ranks::Split;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Prints a line on stdout and carries on if nobody reads it any more (`eisph run … | head
/// -1`): the results are in files, and a closed pipe must not end a long run in a panic.
macro_rules! say {
    ($($t:tt)*) => {{
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

#[derive(Parser)]
#[command(name = "eisph", version, about = "Stabilized explicit incompressible SPH for tsunami run-up and flooding")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and write snapshots, gauges, plots and summary.json.
    Run {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Output folder (default: out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// In-process ranks (threads and channels). Under mpirun each process is a rank.
        #[arg(long)]
        ranks: Option<usize>,
        /// Worker threads per rank (default: the cores of the cpuset, shared by in-process ranks).
        #[arg(long)]
        threads: Option<usize>,
        /// Stop at this simulated time [s] instead of the scene's end time.
        #[arg(long)]
        end_time: Option<f64>,
        /// Stop after this many steps.
        #[arg(long)]
        steps: Option<u64>,
        /// Write a Chrome trace (open in Perfetto) of every task and message wait.
        #[arg(long)]
        trace: Option<PathBuf>,
        /// Pin worker threads to cores (needs the `hwloc` feature).
        #[arg(long)]
        pin: bool,
        /// Fail unless the run has exactly this many ranks.
        #[arg(long)]
        expect_ranks: Option<usize>,
        /// How the slice grid follows the load (overrides the scene's `[parallel] balance`).
        #[arg(long, value_enum)]
        balance: Option<Balance>,
        /// Steps between rebalances (overrides `[parallel] rebalance_every`).
        #[arg(long)]
        rebalance_every: Option<u64>,
        /// RANK:FACTOR — that rank's steps take FACTOR times their own time, by a spin
        /// (benchmarks: a slower node, or a rank sharing its cores).
        #[arg(long, value_parser = parse_slow_rank)]
        slow_rank: Option<(usize, f64)>,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        /// Continue the run whose output folder is DIR from its newest complete checkpoint
        /// (on any number of ranks); the output goes on in DIR.
        #[arg(long, value_name = "DIR")]
        restart: Option<PathBuf>,
        /// Clear what an earlier run wrote in the output folder (a non-empty one is refused
        /// otherwise).
        #[arg(long, conflicts_with = "restart")]
        overwrite: bool,
        /// Write a checkpoint every N steps (besides every --checkpoint-interval and on
        /// SIGTERM/SIGINT).
        #[arg(long, value_name = "N")]
        checkpoint_every: Option<u64>,
        /// Write a checkpoint every SECONDS of wall-clock time; 0: only on SIGTERM/SIGINT
        /// and by --checkpoint-every.
        #[arg(long, value_name = "SECONDS", default_value_t = 3600.0)]
        checkpoint_interval: f64,
    },
    /// Run a grid of scene variants and write study.csv and pareto.png (error against run time).
    Study {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Keys and values to combine, e.g. `dx=0.05,0.025,pressure=eisph,isph,wcsph`
        /// (keys: dx, h_over_dx, kernel, pressure, sweeps, sweep_tolerance, shifting, shifting_surface, alpha, wall_damping, gradient, density_error_diffusion, passes, beta, tolerance, dt, cfl, dt_max, end_time).
        #[arg(long, required = true)]
        vary: Vec<String>,
        /// Error measure: auto, hydrostatic (pressure against ρ0 g (H − z)), front (front gauge
        /// against its reference), pressure:NAME (that pressure gauge against its reference:
        /// RMS, first peak, correlation) or pressure (every pressure gauge with a reference;
        /// the error is the largest RMS).
        #[arg(long, default_value = "auto")]
        error: String,
        /// Pressure errors over this time window, in the reference's time units (default:
        /// the reference's span, cut to the simulated time).
        #[arg(long, value_delimiter = ',', value_name = "T0,T1", allow_hyphen_values = true)]
        window: Option<Vec<f64>>,
        /// Width of the centred moving average the first peaks are taken of, in the
        /// reference's time units (default 0.05, a tenth of the impact window; 0: the raw
        /// samples). For references in seconds, as SPHERIC Test 2's, 0.01 is a 10 ms mean.
        #[arg(long, value_name = "WIDTH", allow_hyphen_values = true)]
        peak_smoothing: Option<f64>,
        /// Output folder (default: out/<scene name>-study).
        #[arg(long)]
        out: Option<PathBuf>,
        /// In-process ranks per variant. Under mpirun each process is a rank.
        #[arg(long)]
        ranks: Option<usize>,
        /// Worker threads per rank (default: the cores of the cpuset, shared by in-process ranks).
        #[arg(long)]
        threads: Option<usize>,
        /// No per-variant progress lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Stability stress runs: α and K sweeps, fixed-Δt bisection, long still-water drift.
    ///
    /// Each variant (every --alpha × every --sweeps value; with --dt-search a bisection of fixed
    /// Δt for each) runs on --ranks ranks (default one) with checks after every step: `finite` (x, u, p, ρ),
    /// `speed` (|u| ≤ 10 √(2 g H), H the fluid height), `wall` (no fluid centre more than dx/2
    /// behind a tank face or inside an obstacle), `domain` (no fluid outside the domain box),
    /// `guard` (the wall guard held at most 1 % of the fluid at wall faces in the step) and,
    /// with --max-ke, `ke` (KE/(M g H) after settling).
    /// The first failing check stops the run and names the particle, its position, the step
    /// and the time. Each run prints one line: KE/(M g H) at the end and its maximum after
    /// settling, the energy change ΔE/(M g H), for still water the pressure noise (std of
    /// p − ρ0 g (H − z) deeper than 3 dx, in Pa and % of ρ0 g H), particles through walls and
    /// lost. A Δt search reports the largest stable Δt and C = Δt √(2 g H)/dx. Rows go to
    /// stress.csv (and dt_search.csv) in --out; unstable variants are results, not errors.
    Stress {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Run this many steps instead of to the end time.
        #[arg(long, conflicts_with = "end_time")]
        steps: Option<u64>,
        /// Run to this simulated time [s] instead of the scene's end time.
        #[arg(long)]
        end_time: Option<f64>,
        /// Take figures from this time on [s] (default: the scene's gravity ramp).
        #[arg(long)]
        settle_time: Option<f64>,
        /// Also fail a run whose KE/(M g H) exceeds this after settling (check `ke`).
        #[arg(long)]
        max_ke: Option<f64>,
        /// α values, e.g. 0,2e-5,1e-3,0.1 (default: the scene's).
        #[arg(long, value_delimiter = ',')]
        alpha: Vec<f64>,
        /// Fixed sweeps per step K, e.g. 1,2,4,8 (default: the scene's, with its sweep_tolerance if any).
        #[arg(long, value_delimiter = ',')]
        sweeps: Vec<usize>,
        /// Bisect fixed Δt [s] between LO and HI, e.g. 1e-4,2e-3.
        #[arg(long, value_delimiter = ',', value_name = "LO,HI")]
        dt_search: Option<Vec<f64>>,
        /// Bisection steps of --dt-search.
        #[arg(long, default_value_t = 6)]
        bisections: usize,
        /// In-process ranks per run. Under mpirun each process is a rank.
        #[arg(long)]
        ranks: Option<usize>,
        /// Worker threads per rank (default: the cores of the cpuset, shared by in-process ranks).
        #[arg(long)]
        threads: Option<usize>,
        /// For every failed run, replay it and write the failing particle's neighbourhood
        /// over this many steps before the failure to failure-<row>.csv in --out.
        #[arg(long, value_name = "STEPS")]
        dump_failure: Option<u64>,
        /// Output folder (default: out/<scene name>-stress).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Strong or weak scaling over ranks × threads (child runs of this executable), a cost
    /// model fitted to it and its projection to 100 M particles: scale.csv, scale.md,
    /// scaling.png, projection.md.
    Scale {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Rank counts, e.g. 1,2,4 (must include 1).
        #[arg(long, default_value = "1,2")]
        ranks: String,
        /// Threads per rank, e.g. 1,2 (must include 1).
        #[arg(long, default_value = "1")]
        threads: String,
        /// Launch the runs and the ping-pong under mpirun (`EISPH_MPIRUN` overrides the
        /// launcher; this eisph must be built with feature `mpi`).
        #[arg(long)]
        mpi: bool,
        /// Weak scaling: dx scaled by (ranks × threads)^(-1/dimension).
        #[arg(long)]
        weak: bool,
        /// Steps of each run.
        #[arg(long, default_value_t = 100)]
        steps: u64,
        /// Runs of each pair; the median time per step is kept.
        #[arg(long, default_value_t = 1)]
        repeats: usize,
        /// Base particle spacing [m] (default: the scene's).
        #[arg(long, value_name = "M")]
        dx: Option<f64>,
        /// Output folder (default: out/<scene name>-scale).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Predict every run with the model of the study in DIR (its scale.json) instead
        /// of fitting one here, e.g. a weak study against a strong study's model.
        #[arg(long, value_name = "DIR")]
        model_from: Option<PathBuf>,
        /// Replace an earlier study in --out.
        #[arg(long)]
        overwrite: bool,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Ping-pong between ranks 0 and 1 (two in-process ranks, or the MPI world under
    /// mpirun): latency, bandwidth and packing cost as JSON on stdout.
    #[command(hide = true)]
    Pingpong {
        /// Message sizes [bytes].
        #[arg(long, value_delimiter = ',')]
        sizes: Option<Vec<usize>>,
        #[arg(long, default_value_t = 20)]
        repeats: usize,
    },
    /// Print particle counts, memory estimate, Δt and step count, then exit.
    Check {
        /// Scene file (TOML).
        scene: PathBuf,
        /// Count the scene at this particle spacing instead of its own `dx_m` [m] (the
        /// geometry is in metres: a site checked at full resolution without building it).
        #[arg(long, value_name = "M")]
        dx: Option<f64>,
    },
}

/// Exit code for a user's mistake in the input.
const BAD_INPUT: u8 = 2;

/// An end already reported on stderr, with its exit code: a run a signal ended after its
/// checkpoint (the shell's code for the signal, 128 + its number, so a batch script sees
/// the run did not finish), or a fault with its note.
#[derive(Debug, thiserror::Error)]
#[error("reported")]
struct Reported(u8);

/// Arrays above 64 KiB (particle fields, neighbour lists, scratch) get mappings of their
/// own, so that what a shrink or a free gives back returns to the system. glibc's default
/// threshold rises to the largest block ever freed, after which every field comes from the
/// heap, where a list that grew and shrank leaves holes: peer_dam_break_3d's peak went from
/// 363 to 293 B per particle over 100 steps for the same allocations.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn map_large_arrays() {
    const M_MMAP_THRESHOLD: i32 = -3;
    unsafe extern "C" {
        fn mallopt(param: i32, value: i32) -> i32;
    }
    // SAFETY: glibc's mallopt with a documented parameter, called before any other thread
    // exists; a refusal (0) leaves the default, which is only more memory.
    unsafe {
        mallopt(M_MMAP_THRESHOLD, 64 * 1024);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn map_large_arrays() {}

fn main() -> ExitCode {
    map_large_arrays();
    let cli = Cli::parse();
    match execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<Reported>().is_some() => {
            ExitCode::from(e.downcast_ref::<Reported>().map_or(1, |i| i.0))
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            let bad_input = e.downcast_ref::<eisph::scene::SceneError>().is_some()
                || e.downcast_ref::<eisph::setup::SetupError>().is_some()
                || e.downcast_ref::<check::CheckError>().is_some()
                || e.downcast_ref::<preflight::Refusal>().is_some()
                || e.downcast_ref::<eisph::study::StudyError>().is_some_and(|e| e.bad_input())
                || e.downcast_ref::<eisph::stress::StressError>().is_some_and(|e| e.bad_input())
                || e.downcast_ref::<eisph::scale::ScaleError>().is_some_and(|e| e.bad_input())
                || matches!(
                    e.downcast_ref::<RunError>(),
                    Some(RunError::Setup(_) | RunError::Options(_) | RunError::Decomposition(_))
                )
                || matches!(e.downcast_ref::<RunError>(), Some(RunError::Checkpoint(c)) if c.bad_input());
            ExitCode::from(if bad_input { BAD_INPUT } else { 1 })
        }
    }
}

fn positive(option: &str, v: Option<f64>) -> Result<(), check::CheckError> {
    match v {
        Some(t) if !(t.is_finite() && t > 0.0) => {
            Err(check::CheckError::new(option, format!("must be positive, not {t}")))
        }
        _ => Ok(()),
    }
}

fn at_least_one(options: &[(&str, Option<usize>)]) -> Result<(), check::CheckError> {
    match options.iter().find(|(_, v)| *v == Some(0)) {
        Some((name, _)) => Err(check::CheckError::new(*name, "must be at least 1")),
        None => Ok(()),
    }
}

/// `RANK:FACTOR` of `--slow-rank`, the factor at least 1.
fn parse_slow_rank(s: &str) -> Result<(usize, f64), String> {
    let (r, f) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected RANK:FACTOR, e.g. 1:1.5"))?;
    let rank = r.trim().parse::<usize>().map_err(|e| format!("rank `{r}`: {e}"))?;
    let factor = f.trim().parse::<f64>().map_err(|e| format!("factor `{f}`: {e}"))?;
    if !(factor.is_finite() && factor >= 1.0) {
        return Err(format!("factor {factor}: must be a finite number ≥ 1"));
    }
    Ok((rank, factor))
}

fn execute(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            scene,
            out,
            ranks,
            threads,
            end_time,
            steps,
            trace,
            pin,
            expect_ranks,
            balance,
            rebalance_every,
            slow_rank,
            quiet,
            restart,
            overwrite,
            checkpoint_every,
            checkpoint_interval,
        } => {
            let scene = Scene::load(&scene)?;
            if checkpoint_every == Some(0) {
                return Err(check::CheckError::new("--checkpoint-every", "must be at least 1 step").into());
            }
            if !(checkpoint_interval.is_finite() && checkpoint_interval >= 0.0) {
                return Err(check::CheckError::new(
                    "--checkpoint-interval",
                    format!("must be a number of seconds ≥ 0, not {checkpoint_interval}"),
                )
                .into());
            }
            if let (Some(r), Some(o)) = (&restart, &out)
                && r != o
            {
                return Err(check::CheckError::new(
                    "--out",
                    format!("a restart goes on in the folder it continues ({}), not in {}", r.display(), o.display()),
                )
                .into());
            }
            positive("--end-time", end_time)?;
            at_least_one(&[("--ranks", ranks), ("--threads", threads), ("--expect-ranks", expect_ranks)])?;
            preflight::threads("--threads", threads)?;
            preflight::ranks(ranks)?;
            preflight::steps("--steps", steps)?;
            preflight::pin(pin)?;
            if let Some(t) = &trace {
                preflight::writable("--trace", t)?;
            }
            if rebalance_every == Some(0) {
                return Err(check::CheckError::new("--rebalance-every", "must be at least 1 step").into());
            }
            // The scene's [parallel] section fixes the split; --ranks alone takes the default one.
            let split =
                scene.parallel.and_then(|p| p.columns.map(|columns| Split { columns, pieces: p.pieces_per_column }));
            if let (Some(s), Some(n)) = (split, ranks)
                && s.ranks() != n
            {
                return Err(check::CheckError::new(
                    "--ranks",
                    format!("{n} ranks, but the scene's [parallel] section asks for {} × {}", s.columns, s.pieces),
                )
                .into());
            }
            preflight::scene(&scene, &Limits::of_machine()?, end_time)?;
            let out = out.or(restart.clone()).unwrap_or_else(|| {
                PathBuf::from("out")
                    .join(scene.path.file_stem().map(|s| s.to_os_string()).unwrap_or_else(|| "run".into()))
            });
            let opts = RunOptions {
                out: out.clone(),
                end_time,
                max_steps: steps,
                progress: !quiet,
                ranks: ranks.or(split.map(|s| s.ranks())),
                split,
                threads,
                trace,
                pin,
                expect_ranks,
                balance,
                rebalance_every,
                slow_rank,
                restart: restart.is_some(),
                overwrite,
                checkpoint: eisph::checkpoint::Policy {
                    every_steps: checkpoint_every,
                    interval_s: (checkpoint_interval > 0.0).then_some(checkpoint_interval),
                },
            };
            eisph::run::check_out(&opts)?;
            eisph::signals::install();
            let summary = match run(&scene, &opts) {
                Err(e @ (RunError::Fault(_) | RunError::Solver(_) | RunError::ThroughWall { .. }))
                    if out.join("checkpoints").join("manifest.json").is_file() =>
                {
                    eprintln!("error: {e}");
                    eprintln!(
                        "note: the run's newest complete checkpoint is kept in {}; continue with: eisph run {} --restart {}",
                        out.join("checkpoints").display(),
                        scene.path.display(),
                        out.display()
                    );
                    return Err(Reported(1).into());
                }
                result => result?,
            };
            let Some(summary) = summary else { return Ok(()) };
            if let Some(signal) = &summary.interrupted {
                let at = summary.last_checkpoint.as_ref().map_or(String::new(), |c| format!(" in {}", c.display()));
                eprintln!(
                    "{signal}: stopped at step {} (t = {:.6} s) after a checkpoint{at}; summary.json in {}. Continue with: eisph run {} --restart {}",
                    summary.steps,
                    summary.simulated_time_s,
                    out.display(),
                    summary.scene,
                    out.display()
                );
                return Err(Reported(if signal == "SIGINT" { 130 } else { 143 }).into());
            }
            for w in check::warnings(&scene) {
                eprintln!("warning: {w}");
            }
            say!(
                "{} steps to t = {:.4} s in {:.1} s wall on {} rank(s) × {} thread(s) ({}): {:.3} µs per particle per step ({:.3} per fluid particle), {} particles, peak memory {}",
                summary.steps,
                summary.simulated_time_s,
                summary.wall_time_s,
                summary.parallel.ranks,
                summary.parallel.threads_per_rank,
                summary.parallel.backend,
                summary.us_per_particle_step,
                summary.us_per_fluid_particle_step,
                summary.particles.total,
                summary
                    .peak_memory_bytes
                    .map(|b| format!(
                        "{:.1} MiB ({:.0} B per particle)",
                        b as f64 / 1048576.0,
                        b as f64 / summary.particles.total.max(1) as f64
                    ))
                    .unwrap_or_else(|| "unknown".into()),
            );
            if let Some(s) = &summary.eisph_sweeps {
                say!(
                    "pressure sweeps ({}): {} in all, {:.2} per step (fewest {}, most {})",
                    s.mode,
                    s.total,
                    s.mean_per_step,
                    s.min_per_step,
                    s.max_per_step
                );
            }
            let c = &summary.compression;
            if c.samples > 0 {
                say!(
                    "fluid interior mean ⟨ρ⟩/ρ0: {:.4} at the start, {:.4} at the end (largest {:.4} at t = {:.3} s, smallest {:.4} at t = {:.3} s)",
                    c.start,
                    c.end,
                    c.largest,
                    c.largest_at_s,
                    c.smallest,
                    c.smallest_at_s
                );
            }
            if let Some(o) = summary.parallel.overlap {
                say!("message wait hidden behind interior tasks: {:.0} %", 100.0 * o.hidden_share());
            }
            say!("output in {}", out.display());
            Ok(())
        }
        Command::Study { scene, vary, error, window, peak_smoothing, out, ranks, threads, quiet } => {
            let metric: eisph::study::Metric =
                error.parse().map_err(|m: String| check::CheckError::new("--error", m))?;
            let window = match window.as_deref() {
                None => None,
                Some(&[t0, t1]) => Some((t0, t1)),
                Some(w) => {
                    return Err(
                        check::CheckError::new("--window", format!("want T0,T1, not {} values", w.len())).into()
                    );
                }
            };
            at_least_one(&[("--ranks", ranks), ("--threads", threads)])?;
            preflight::threads("--threads", threads)?;
            preflight::ranks(ranks)?;
            let out = out.unwrap_or_else(|| eisph::study::default_out(&scene));
            let limits = Limits::of_machine()?;
            let cfg = eisph::study::StudyConfig { ranks, threads, progress: !quiet, limits };
            let pressure = eisph::study::PressureOptions { window, peak_smoothing };
            let Some(outcomes) = eisph::study::study(&scene, &vary, &metric, pressure, &out, &cfg)? else {
                return Ok(());
            };
            for o in &outcomes {
                let label: Vec<String> = o.overrides.iter().map(|(k, v)| format!("{k}={v}")).collect();
                say!(
                    "{:40} {:>11} error {:.4e}  {:8.2} s  {:.3} µs/particle/step{}",
                    label.join(" "),
                    o.metric,
                    o.error,
                    o.wall_s,
                    o.us_per_particle_step,
                    if o.failure.is_empty() { String::new() } else { format!("  FAILED: {}", o.failure) }
                );
            }
            let ranks = outcomes.first().map_or(1, |o| o.ranks);
            say!("study.csv and pareto.png in {} ({ranks} rank(s))", out.display());
            Ok(())
        }
        Command::Stress {
            scene,
            steps,
            end_time,
            settle_time,
            max_ke,
            alpha,
            sweeps,
            dt_search,
            bisections,
            ranks,
            threads,
            dump_failure,
            out,
        } => {
            at_least_one(&[("--ranks", ranks)])?;
            preflight::threads("--threads", threads)?;
            preflight::ranks(ranks)?;
            let scene = Scene::load(&scene)?;
            preflight::scene(&scene, &Limits::of_machine()?, end_time)?;
            let out = out.unwrap_or_else(|| eisph::stress::default_out(&scene));
            let length = match steps {
                Some(n) => eisph::stress::Length::Steps(n),
                None => eisph::stress::Length::Until(end_time.unwrap_or(scene.simulation.end_time_s)),
            };
            let opts = eisph::stress::StressOptions {
                length,
                settle_time,
                max_ke,
                alphas: alpha,
                sweeps,
                dt_search: dt_search.as_deref().map(eisph::stress::bracket).transpose()?,
                bisections,
                ranks,
                threads,
                out: Some(out.clone()),
                dump_steps: dump_failure,
            };
            let report = eisph::stress::stress(
                &scene,
                &opts,
                |r| say!("{r}"),
                |p| say!("  the failing particle's neighbourhood before the failure: {}", p.display()),
            )?;
            let Some(report) = report else { return Ok(()) };
            for s in &report.searches {
                say!("{s}");
            }
            say!("stress.csv in {} ({} rank(s))", out.display(), report.ranks);
            Ok(())
        }
        Command::Scale { scene, ranks, threads, mpi, weak, steps, repeats, dx, out, model_from, overwrite, quiet } => {
            let opts = eisph::scale::ScaleOptions {
                ranks: eisph::scale::parse_counts("--ranks", &ranks)?,
                threads: eisph::scale::parse_counts("--threads", &threads)?,
                out: out.unwrap_or_else(|| eisph::scale::default_out(&scene)),
                scene,
                mpi,
                weak,
                steps,
                repeats,
                overwrite,
                dx,
                model_from,
                progress: !quiet,
            };
            let study = eisph::scale::scale(&opts)?;
            for r in &study.rows {
                say!(
                    "{:6} {:>9} particles {:9.3} ms/step  speed-up {:5.2}  efficiency {:5.1} %  model {:9.3} ms ({:+.1} %{})",
                    r.label,
                    r.figures.particles,
                    r.figures.s_per_step * 1e3,
                    r.speedup,
                    100.0 * r.efficiency,
                    r.model.total() * 1e3,
                    100.0 * r.model_error,
                    if r.fitted { ", fitted" } else { "" }
                );
            }
            for c in &study.projection.cases {
                say!(
                    "seed run, {}: {:.3} s per step, {:.0} s per simulated second",
                    c.name,
                    c.s_per_step,
                    c.s_per_simulated_s
                );
            }
            say!("scale.csv, scale.md, scaling.png and projection.md in {}", opts.out.display());
            Ok(())
        }
        Command::Pingpong { sizes, repeats } => {
            let sizes = sizes.unwrap_or_else(|| eisph::scale::pingpong::DEFAULT_SIZES.to_vec());
            if sizes.is_empty() || repeats == 0 {
                return Err(check::CheckError::new("--sizes/--repeats", "need at least one size and one repeat").into());
            }
            if let Some(p) = eisph::scale::pingpong::run(&sizes, repeats)? {
                say!("{}", serde_json::to_string(&p)?);
            }
            Ok(())
        }
        Command::Check { scene, dx } => {
            positive("--dx", dx)?;
            let mut scene = Scene::load(&scene)?;
            if let Some(dx) = dx {
                scene.simulation.dx_m = dx;
            }
            // too large to count site by site: the closed-form estimate, then the refusal
            let limits = Limits::of_machine()?;
            if let Err(e) = preflight::memory(&scene, &limits) {
                let _ = std::io::stdout().write_all(check::estimate_report(&scene).as_bytes());
                return Err(e.into());
            }
            preflight::before_counting(&scene, &limits, None)?;
            let _ = std::io::stdout().write_all(check::report(&scene)?.as_bytes());
            Ok(())
        }
    }
}
