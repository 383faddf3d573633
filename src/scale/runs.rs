//! The runs of a scaling study: each a child process of this executable (`eisph run`, under
//! `mpirun` with `--mpi`), and what the study reads back from its summary.json.
//!
//! The reader takes what every summary has (wall time, steps, particles per rank, messages
//! and bytes per step) and, where the run wrote it, the per-rank accounting
//! `parallel.per_rank[i]` (halo particles, messages and bytes of each rank, migration, the
//! time split of a step, memory per particle by field): a field a summary lacks is `None`,
//! and the study falls back on what it can derive (the all-rank totals over the ranks).

use super::ScaleError;
use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The default launcher of `--mpi` runs; `EISPH_MPIRUN` replaces it (split at whitespace,
/// e.g. `srun --mpi=pmix`), `-np R` is appended.
pub const DEFAULT_MPIRUN: &str = "mpirun --allow-run-as-root --oversubscribe --bind-to none";

/// How the runs are launched.
#[derive(Clone, Debug)]
pub struct Launcher {
    pub exe: PathBuf,
    /// The MPI launcher's words, or `None` for in-process ranks.
    pub mpirun: Option<Vec<String>>,
}

impl Launcher {
    /// This executable, in-process or under the MPI launcher.
    pub fn new(mpi: bool) -> Result<Launcher, ScaleError> {
        let exe = std::env::current_exe().map_err(|e| ScaleError::Launch(format!("this executable: {e}")))?;
        let mpirun = mpi.then(|| {
            std::env::var("EISPH_MPIRUN")
                .ok()
                .filter(|s| !s.trim().is_empty())
                .unwrap_or_else(|| DEFAULT_MPIRUN.to_string())
                .split_whitespace()
                .map(String::from)
                .collect()
        });
        Ok(Launcher { exe, mpirun })
    }

    /// `eisph ARGS` on `ranks` ranks: in-process ranks take `--ranks` (when `ranks_arg`),
    /// MPI ones `-np` and `--expect-ranks` (a run of an executable without MPI would be
    /// `ranks` separate one-rank runs, and fails on it).
    fn command(&self, ranks: usize, args: &[String], ranks_arg: bool) -> Command {
        match &self.mpirun {
            Some(words) => {
                let mut c = Command::new(&words[0]);
                c.args(&words[1..]).arg("-np").arg(ranks.to_string()).arg(&self.exe).args(args);
                if ranks_arg {
                    c.arg("--expect-ranks").arg(ranks.to_string());
                }
                c
            }
            None => {
                let mut c = Command::new(&self.exe);
                c.args(args);
                if ranks_arg {
                    c.arg("--ranks").arg(ranks.to_string());
                }
                c
            }
        }
    }

    /// Runs `eisph ARGS` to its end; its standard output, or the failure with the end of
    /// its standard error.
    pub fn output(&self, what: &str, ranks: usize, args: &[String], ranks_arg: bool) -> Result<String, ScaleError> {
        let mut cmd = self.command(ranks, args, ranks_arg);
        let shown = format!("{cmd:?}");
        let out = cmd
            .stdin(Stdio::null())
            .output()
            .map_err(|e| ScaleError::Launch(format!("{what}: cannot start {shown}: {e}")))?;
        if out.status.success() {
            return Ok(String::from_utf8_lossy(&out.stdout).into_owned());
        }
        let stderr = String::from_utf8_lossy(&out.stderr);
        let tail: Vec<&str> = stderr.lines().rev().take(12).collect::<Vec<_>>().into_iter().rev().collect();
        let mut message = format!("{what} failed ({}): {shown}\n{}", out.status, tail.join("\n"));
        if self.mpirun.is_some() && stderr.contains("rank") && stderr.contains("expect") {
            message.push_str(
                "\nnote: under mpirun every process must join one MPI world: build eisph with \
                 `cargo build --release --features eisph/mpi` and run that executable",
            );
        }
        Err(ScaleError::Launch(message))
    }
}

/// The step time split of a rank or of the run, as the summary's accounting writes it.
pub use crate::accounting::Split;

/// What the study takes from one run's summary.json.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct RunFigures {
    pub backend: String,
    pub ranks: usize,
    pub threads: usize,
    pub dimension: usize,
    pub dx_m: f64,
    pub h_over_dx: f64,
    pub particles: usize,
    pub steps: u64,
    pub wall_s: f64,
    /// Wall time per step without the checkpoint the run ends with [s].
    pub s_per_step: f64,
    pub us_per_particle_step: f64,
    /// Owned particles of the fullest rank (at the end, or the mean over the run).
    pub max_owned: f64,
    /// The run's work in fluid-particle equivalents ([`work`]).
    pub work: f64,
    /// All ranks' point-to-point messages and bytes per step.
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
    /// The busiest rank's messages, bytes, migrated particles (in + out) per step.
    pub rank_messages_per_step: f64,
    pub rank_bytes_per_step: f64,
    pub rank_migrated_per_step: Option<f64>,
    /// Halo particles of the rank with the most, and the run's halo over owned.
    pub max_halo: Option<f64>,
    pub halo_over_owned: Option<f64>,
    /// Messages per step from a rank to one neighbour, the most of any pair.
    pub messages_per_neighbour: Option<f64>,
    /// The run's step split (the most of any rank per part).
    pub split: Option<Split>,
    /// Memory per particle by field, `total` included [bytes].
    pub memory_per_particle: Option<Vec<(String, f64)>>,
    /// Peak resident memory of rank 0's process per particle [bytes].
    pub peak_memory_per_particle: Option<f64>,
}

/// Particles in fluid-particle equivalents, by the weights of the initial split
/// ([`eisph_ranks::work_weight`], full neighbourhoods): fluid, wet wall particles, and the
/// particles no stage works on (dummies, dry walls, inlet buffers).
pub fn work(fluid: f64, wet_walls: f64, passive: f64) -> f64 {
    use eisph_physics::Kind;
    let w = |k| eisph_ranks::work_weight(k, 1.0, false);
    fluid * w(Kind::Fluid) + wet_walls.max(0.0) * w(Kind::Wall) + passive * w(Kind::Dummy)
}

fn f64_at(v: &Value, path: &[&str]) -> Option<f64> {
    path.iter().try_fold(v, |v, k| v.get(k))?.as_f64()
}

fn max_of<'a>(items: impl Iterator<Item = &'a Value>, key: &str) -> Option<f64> {
    items.filter_map(|r| r.get(key).and_then(Value::as_f64)).reduce(f64::max)
}

impl RunFigures {
    /// Reads `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<RunFigures, ScaleError> {
        let path = dir.join("summary.json");
        let text =
            std::fs::read_to_string(&path).map_err(|e| ScaleError::Summary(format!("{}: {e}", path.display())))?;
        let v: Value =
            serde_json::from_str(&text).map_err(|e| ScaleError::Summary(format!("{}: {e}", path.display())))?;
        Self::parse(&v).ok_or_else(|| ScaleError::Summary(format!("{}: a required field is missing", path.display())))
    }

    /// The figures of a parsed summary; `None` when one every summary has is missing.
    pub fn parse(v: &Value) -> Option<RunFigures> {
        let par = v.get("parallel")?;
        let ranks = par.get("ranks")?.as_u64()? as usize;
        let steps = v.get("steps")?.as_u64()?;
        let wall_s = v.get("wall_time_s")?.as_f64()?;
        let checkpoint_s = v.get("checkpoint_seconds").and_then(Value::as_f64).unwrap_or(0.0);
        let per_rank: Vec<&Value> =
            par.get("per_rank").and_then(Value::as_array).map(|a| a.iter().collect()).unwrap_or_default();
        let counts: Vec<f64> = par
            .get("particles_per_rank")
            .and_then(Value::as_array)
            .map(|a| a.iter().filter_map(|c| c.get("total").and_then(Value::as_f64)).collect())
            .unwrap_or_default();
        let particles = f64_at(v, &["particles", "total"])? as usize;
        let max_owned = max_of(per_rank.iter().copied(), "owned_mean")
            .or_else(|| counts.iter().copied().reduce(f64::max))
            .unwrap_or(particles as f64 / ranks.max(1) as f64);
        let kind = |k: &str| f64_at(v, &["particles", k]).unwrap_or(0.0);
        let idle = f64_at(v, &["walls", "idle_at_end"]).unwrap_or(0.0);
        let work = work(kind("fluid"), kind("wall") - idle, idle + kind("dummy") + kind("inlet"));
        let messages_per_step = par.get("messages_per_step")?.as_f64()?;
        let bytes_per_step = par.get("bytes_per_step")?.as_f64()?;
        let share = ranks.max(1) as f64;
        let migrated = per_rank
            .iter()
            .filter_map(|r| Some(r.get("migrated_out_per_step")?.as_f64()? + r.get("migrated_in_per_step")?.as_f64()?))
            .reduce(f64::max);
        let neighbours = per_rank
            .iter()
            .filter_map(|r| r.get("neighbours").and_then(Value::as_array))
            .flatten()
            .filter_map(|n| n.get("messages_per_step").and_then(Value::as_f64))
            .reduce(f64::max);
        let memory = per_rank
            .first()
            .and_then(|r| r.get("memory_bytes_per_particle"))
            .and_then(Value::as_object)
            .map(|m| m.iter().filter_map(|(k, x)| Some((k.clone(), x.as_f64()?))).collect::<Vec<_>>());
        Some(RunFigures {
            backend: par.get("backend")?.as_str()?.to_string(),
            ranks,
            threads: par.get("threads_per_rank")?.as_u64()? as usize,
            dimension: v.get("dimension")?.as_u64()? as usize,
            dx_m: f64_at(v, &["options", "simulation", "dx_m"])?,
            h_over_dx: f64_at(v, &["options", "simulation", "h_over_dx"])?,
            particles,
            steps,
            wall_s,
            s_per_step: (wall_s - checkpoint_s).max(0.0) / steps.max(1) as f64,
            us_per_particle_step: v.get("us_per_particle_step")?.as_f64()?,
            max_owned,
            work,
            messages_per_step,
            bytes_per_step,
            rank_messages_per_step: max_of(per_rank.iter().copied(), "messages_per_step")
                .unwrap_or(messages_per_step / share),
            rank_bytes_per_step: max_of(per_rank.iter().copied(), "bytes_per_step").unwrap_or(bytes_per_step / share),
            rank_migrated_per_step: migrated,
            max_halo: max_of(per_rank.iter().copied(), "halo_mean"),
            halo_over_owned: par.get("halo_over_owned").and_then(Value::as_f64),
            messages_per_neighbour: neighbours,
            split: par.get("seconds_per_step").and_then(|v| Split::deserialize(v).ok()),
            memory_per_particle: memory.filter(|m| !m.is_empty()),
            peak_memory_per_particle: v.get("peak_memory_per_particle_bytes").and_then(Value::as_f64),
        })
    }

    /// Memory per particle [bytes]: the accounted total, else rank 0's peak over the
    /// particles (an upper bound: the executable and buffers count too).
    /// Bytes per stored particle of the particle fields alone (`pos`, `vel`, `rho`, `p`,
    /// `id`, `parent`, `kind`: the entries of the accounting that are no structure).
    pub fn field_bytes_per_particle(&self) -> Option<f64> {
        const FIELDS: [&str; 7] = ["pos", "vel", "rho", "p", "id", "parent", "kind"];
        let m = self.memory_per_particle.as_ref()?;
        let sum: f64 = m.iter().filter(|(k, _)| FIELDS.contains(&k.as_str())).map(|p| p.1).sum();
        (sum > 0.0).then_some(sum)
    }

    pub fn bytes_per_particle(&self) -> Option<f64> {
        self.memory_per_particle
            .as_ref()
            .and_then(|m| m.iter().find(|(k, _)| k == "total").map(|p| p.1))
            .or(self.peak_memory_per_particle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(per_rank: bool) -> Value {
        let mut v = serde_json::json!({
            "dimension": 2, "steps": 10, "wall_time_s": 1.5, "checkpoint_seconds": 0.5,
            "us_per_particle_step": 2.0, "particles": {"fluid": 500, "wall": 200, "dummy": 300, "total": 1000},
            "walls": {"idle_at_end": 50},
            "peak_memory_per_particle_bytes": 3000.0,
            "options": {"simulation": {"dx_m": 0.01, "h_over_dx": 1.4}},
            "parallel": {"backend": "in-process", "ranks": 2, "threads_per_rank": 1,
                "particles_per_rank": [{"total": 400}, {"total": 600}],
                "messages_per_step": 20.0, "bytes_per_step": 8000.0}
        });
        if per_rank {
            let rank = |r: usize, halo: f64| {
                serde_json::json!({"rank": r, "owned_mean": 500.0 + r as f64, "halo_mean": halo,
                    "halo_over_owned": 0.1, "migrated_out_per_step": 1.0, "migrated_in_per_step": 2.0 + r as f64,
                    "messages_per_step": 10.0, "bytes_per_step": 4000.0 + r as f64,
                    "neighbours": [{"rank": 1 - r, "messages_per_step": 10.0, "bytes_per_step": 4000.0}],
                    "seconds_per_step": {"step": 0.1, "compute": 0.08, "halo_wait": 0.01, "migration": 0.005, "balance": 0.0},
                    "memory_bytes_per_particle": {"pos": 16.0, "total": 200.0}})
            };
            v["parallel"]["per_rank"] = serde_json::json!([rank(0, 50.0), rank(1, 70.0)]);
            v["parallel"]["halo_over_owned"] = serde_json::json!(0.12);
            v["parallel"]["seconds_per_step"] = serde_json::json!({"step": 0.1, "compute": 0.08, "halo_wait": 0.01, "migration": 0.005, "balance": 0.0});
        }
        v
    }

    #[test]
    fn a_summary_without_accounting_falls_back_on_totals() {
        let f = RunFigures::parse(&summary(false)).expect("figures");
        assert_eq!((f.ranks, f.threads, f.steps, f.particles), (2, 1, 10, 1000));
        assert_eq!(f.s_per_step, 0.1);
        assert_eq!(f.max_owned, 600.0);
        assert!((f.work - (500.0 + 150.0 * 0.78 + 350.0 * 0.01)).abs() < 1e-9, "{}", f.work);
        assert_eq!((f.rank_messages_per_step, f.rank_bytes_per_step), (10.0, 4000.0));
        assert_eq!((f.max_halo, f.split, f.rank_migrated_per_step), (None, None, None));
        assert_eq!(f.bytes_per_particle(), Some(3000.0));
    }

    #[test]
    fn the_per_rank_accounting_is_read() {
        let f = RunFigures::parse(&summary(true)).expect("figures");
        assert_eq!(f.max_owned, 501.0);
        assert_eq!(f.max_halo, Some(70.0));
        assert_eq!(f.rank_bytes_per_step, 4001.0);
        assert_eq!(f.rank_migrated_per_step, Some(4.0));
        assert_eq!(f.messages_per_neighbour, Some(10.0));
        assert_eq!(f.halo_over_owned, Some(0.12));
        assert_eq!(f.split.map(|s| s.compute), Some(0.08));
        assert_eq!(f.bytes_per_particle(), Some(200.0));
    }

    #[test]
    fn a_summary_missing_the_basics_is_refused() {
        let mut v = summary(false);
        v.as_object_mut().unwrap().remove("steps");
        assert_eq!(RunFigures::parse(&v), None);
    }
}
