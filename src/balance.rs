//! The load balancer of a run (DESIGN §6): every `rebalance_every` steps the ranks report
//! a time per step of the last window, rank 0 moves the faces of the slice grid to even
//! them out ([`GridBalancer`], the quasi-Newton face iteration), and the particles whose
//! cells changed hands migrate.
//!
//! What a rank's time is depends on the policy ([`Balance`]): its owned particles, its
//! modelled cost, or its measured busy time — busy thread-time, in CPU seconds:
//!
//! ```text
//! T = Σ_workers ΔCPU / workers + (ΔCPU of the driving thread − its CPU in message waits)
//! ```
//!
//! the time the rank's work needs on its own cores (stage tasks, neighbour lists and
//! sorting on the workers; packing, posting, unpacking and migration on the driving
//! thread, which is the communication it does itself), without the time it waits for a
//! slower neighbour or a collective — an MPI receive polls, so its CPU is taken out, a
//! channel sleeps. CPU clocks, not the step's wall time less its waits (the critical
//! path), because on a shared or oversubscribed node the wall clock also counts the time
//! the OS gave the core to another rank: measured that way on 2 cores the times of two
//! ranks scattered by 10–20 % from window to window with the faces fixed, more than the
//! imbalance to correct, and the balancer chased the noise. On dedicated cores the two
//! agree up to the workers' idle time at the stage joins.
//!
//! Whatever the policy, the measured times are reported (`balance.csv`, the imbalance in
//! `summary.json`), so policies can be compared on what matters.

use crate::scene::Balance;
use eisph_decomposition::SliceGrid;
use eisph_decomposition::balance::{GridBalancer, Limits, imbalance};
use eisph_runtime::CommStats;
use eisph_runtime::pool::{pool_cpu_seconds, thread_cpu_seconds};
use rayon::ThreadPool;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// A balancer as a checkpoint keeps it ([`Balancer::saved`]).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct BalancerState {
    log: Vec<Window>,
    faces: Option<GridBalancer>,
}

/// One rebalance window, as `balance.csv` writes it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Window {
    /// The step and simulated time at the window's end.
    pub step: u64,
    pub time: f64,
    /// Mean wall time per step over the window, on rank 0 [s].
    pub step_seconds: f64,
    /// Particles of all ranks.
    pub particles: usize,
    /// Per rank, over the window: measured busy time per step (median) [s], owned
    /// particles at its end, modelled cost.
    pub measured: Vec<f64>,
    pub count: Vec<usize>,
    pub cost: Vec<f64>,
    /// Max/mean − 1 of the measured times.
    pub imbalance: f64,
    /// Whether the faces moved after this window.
    pub moved: bool,
    /// The faces in force after the window [m]: column x-faces, and each column's y-faces
    /// (3-D).
    pub x_faces: Vec<f64>,
    pub y_faces: Vec<Vec<f64>>,
    /// Each rank's share of the plan after the window: width in x [m] (2-D) or area in
    /// x–y [m²] (3-D).
    pub extent: Vec<f64>,
}

/// Imbalance over a run's windows.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct ImbalanceSummary {
    pub windows: usize,
    /// Mean and worst of max/mean − 1 of the measured busy times per window.
    pub mean: f64,
    pub worst: f64,
}

/// A rank's side of the balancer: the window's measurements, and on rank 0 the face
/// iteration and the log.
pub struct Balancer {
    pub policy: Balance,
    pub every: u64,
    /// This rank's slow-down factor (benchmarks: a stand-in for a slower node).
    slow: f64,
    /// Whether anything is measured (several ranks).
    active: bool,
    /// At the start of the current step: wall clock, this thread's and the workers' CPU.
    mark: Option<(Instant, f64, f64)>,
    /// Busy time of each step of the window [s].
    busy: Vec<f64>,
    wall: f64,
    faces: Option<GridBalancer>,
    pub log: Vec<Window>,
}

impl Balancer {
    /// The balancer of one rank; `active` when the run has several.
    pub fn new(policy: Balance, every: u64, columns: usize, root: bool, slow: f64, active: bool) -> Self {
        Self {
            policy,
            every: every.max(1),
            slow: slow.max(1.0),
            active,
            mark: None,
            busy: Vec::new(),
            wall: 0.0,
            faces: root.then(|| GridBalancer::new(columns)),
            log: Vec::new(),
        }
    }

    /// What a checkpoint keeps (rank 0's is the one that counts): the logged windows and
    /// the faces' secant history.
    pub fn saved(&self) -> BalancerState {
        BalancerState { log: self.log.clone(), faces: self.faces.clone() }
    }

    /// Continues from a checkpoint's [`Self::saved`]: the log goes on; the faces' history
    /// only if the run keeps the slice grid it was measured on (`same_grid`), and only on
    /// rank 0. The window in progress at the checkpoint starts again.
    pub fn resume(&mut self, state: BalancerState, same_grid: bool) {
        self.log = state.log;
        if same_grid && self.faces.is_some() {
            self.faces = state.faces;
        }
    }

    /// Marks the start of a step (on the driving thread).
    pub fn begin(&mut self, pool: Option<&ThreadPool>) {
        if self.active {
            self.mark = Some((Instant::now(), thread_cpu_seconds(), pool.map_or(0.0, pool_cpu_seconds)));
        }
    }

    /// Records the step begun at [`Self::begin`], with the communication it did: its busy
    /// time (module doc). A slowed rank first spins (factor − 1) × that busy time on the
    /// driving thread's CPU clock, so its work takes longer in proportion to itself.
    pub fn record(&mut self, comm: CommStats, pool: Option<&ThreadPool>) {
        let Some((started, main0, workers0)) = self.mark.take() else { return };
        let threads = pool.map_or(1, |p| p.current_num_threads()).max(1) as f64;
        let workers = (pool.map_or(0.0, pool_cpu_seconds) - workers0).max(0.0) / threads;
        let main = |now: f64| (now - main0 - comm.wait_cpu_seconds()).max(0.0);
        let mut busy = workers + main(thread_cpu_seconds());
        if self.slow > 1.0 {
            spin_cpu(busy * (self.slow - 1.0));
            busy = workers + main(thread_cpu_seconds());
        }
        self.busy.push(busy);
        self.wall += started.elapsed().as_secs_f64();
    }

    /// Whether the window ends after step `steps`.
    pub fn due(&self, steps: u64) -> bool {
        steps > 0 && steps % self.every == 0
    }

    /// This rank's figures of the window that ends, for the gather: the median busy time
    /// of its steps (a step the OS took the core from, or that a page fault or an output
    /// gather stretched, does not move faces; a rank slower throughout does) and the mean
    /// wall time per step; the window restarts.
    pub fn take_window(&mut self) -> (f64, f64) {
        let n = self.busy.len().max(1) as f64;
        let wall = self.wall / n;
        self.busy.sort_by(f64::total_cmp);
        let median = match self.busy.len() {
            0 => 0.0,
            m if m % 2 == 1 => self.busy[m / 2],
            m => 0.5 * (self.busy[m / 2 - 1] + self.busy[m / 2]),
        };
        self.busy.clear();
        self.wall = 0.0;
        (median, wall)
    }

    /// On rank 0: the slice grid after a window with these per-rank figures (`None`: the
    /// faces stay, by policy or because they did not move).
    pub fn next_grid<const D: usize>(
        &mut self,
        grid: &SliceGrid<D>,
        measured: &[f64],
        count: &[usize],
        cost: &[f64],
    ) -> Option<SliceGrid<D>> {
        let signal: Vec<f64> = match self.policy {
            Balance::None => return None,
            Balance::ParticleCount => count.iter().map(|&n| n as f64).collect(),
            Balance::MeasuredTime => measured.to_vec(),
            Balance::CostModel => cost.to_vec(),
        };
        let faces = self.faces.as_mut()?;
        let next = faces.rebalance(grid, &signal, &limits(grid));
        (next != *grid).then_some(next)
    }

    /// Mean and worst imbalance of the measured times over the logged windows.
    pub fn summary(&self) -> ImbalanceSummary {
        let n = self.log.len();
        if n == 0 {
            return ImbalanceSummary::default();
        }
        ImbalanceSummary {
            windows: n,
            mean: self.log.iter().map(|w| w.imbalance).sum::<f64>() / n as f64,
            worst: self.log.iter().map(|w| w.imbalance).fold(0.0, f64::max),
        }
    }

    /// Logs a window (rank 0).
    #[allow(clippy::too_many_arguments)]
    pub fn log_window<const D: usize>(
        &mut self,
        step: u64,
        time: f64,
        step_seconds: f64,
        measured: Vec<f64>,
        count: Vec<usize>,
        cost: Vec<f64>,
        grid: &SliceGrid<D>,
        edge: f64,
        moved: bool,
    ) {
        let x_faces = grid.x_cuts().iter().map(|&c| c as f64 * edge).collect();
        let y_faces = if D == 3 {
            (0..grid.columns()).map(|c| grid.y_cuts(c).iter().map(|&y| y as f64 * edge).collect()).collect()
        } else {
            Vec::new()
        };
        let extent = (0..grid.len())
            .map(|s| {
                let b = grid.owned(s);
                let w = (b.hi[0] - b.lo[0]) as f64 * edge;
                if D == 3 { w * (b.hi[1] - b.lo[1]) as f64 * edge } else { w }
            })
            .collect();
        self.log.push(Window {
            step,
            time,
            step_seconds,
            particles: count.iter().sum(),
            imbalance: imbalance(&measured),
            measured,
            count,
            cost,
            moved,
            x_faces,
            y_faces,
            extent,
        });
    }
}

/// How far faces may move in one rebalance: at most a sixteenth of the mean piece along
/// the axis (at least one cell: water moves a cell in tens of steps, and one noisy window
/// must not move much), never leaving a piece narrower than the one-cell halo; nothing
/// moves while the measured imbalance is under 4 % (the scatter of measured times between
/// windows on a shared node, `benches/balance.sh`).
fn limits<const D: usize>(grid: &SliceGrid<D>) -> Limits {
    let dims = grid.dims();
    let per_column = dims[0] / grid.columns().max(1);
    let per_piece = if D == 3 {
        (0..grid.columns()).map(|c| dims[1] / (grid.y_cuts(c).len() - 1).max(1)).min().unwrap_or(dims[1])
    } else {
        per_column
    };
    Limits { min_width: 1, max_move: (per_column.min(per_piece) / 16).max(1), damping: 0.7, tolerance: 0.04 }
}

/// Busy-waits until this thread has run `seconds` more CPU time (a slowed rank's extra
/// work: it occupies the core, and takes longer when the core is shared).
fn spin_cpu(seconds: f64) {
    let until = thread_cpu_seconds() + seconds;
    while thread_cpu_seconds() < until {
        std::hint::spin_loop();
    }
}

/// `balance.csv`: one row per window; faces, measured times, counts, costs and extents as
/// `;`-separated lists (the number of ranks varies between runs, not within one).
pub fn csv(log: &[Window]) -> String {
    let list = |v: &mut dyn Iterator<Item = String>| v.collect::<Vec<_>>().join(";");
    let mut out = String::from(
        "step,time_s,step_seconds,particles,imbalance,moved,x_faces_m,y_faces_m,measured_s,count,cost,extent\n",
    );
    for w in log {
        let y = w.y_faces.iter().map(|c| list(&mut c.iter().map(|v| format!("{v:.6}")))).collect::<Vec<_>>().join("|");
        out.push_str(&format!(
            "{},{:.6},{:.6e},{},{:.5},{},{},{},{},{},{},{}\n",
            w.step,
            w.time,
            w.step_seconds,
            w.particles,
            w.imbalance,
            u8::from(w.moved),
            list(&mut w.x_faces.iter().map(|v| format!("{v:.6}"))),
            y,
            list(&mut w.measured.iter().map(|v| format!("{v:.6e}"))),
            list(&mut w.count.iter().map(|v| v.to_string())),
            list(&mut w.cost.iter().map(|v| format!("{v:.1}"))),
            list(&mut w.extent.iter().map(|v| format!("{v:.6}"))),
        ));
    }
    out
}

/// What `summary.json` says of the balancer.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct BalanceReport {
    pub policy: Balance,
    pub rebalance_every: u64,
    /// Windows after which the faces moved.
    pub moves: usize,
    /// Of the measured busy times per window (also under `none`, to compare policies).
    pub imbalance: ImbalanceSummary,
}

impl Balancer {
    pub fn report(&self) -> BalanceReport {
        BalanceReport {
            policy: self.policy,
            rebalance_every: self.every,
            moves: self.log.iter().filter(|w| w.moved).count(),
            imbalance: self.summary(),
        }
    }
}
