//! The cost model of one step: the time of the slowest rank, from what it holds and sends.
//!
//! For a rank with work W, T threads, M messages and B bytes per step, of which N_m
//! particles migrated, on a world of R ranks of which Q share a node of C cores:
//!
//!   t_step = t_compute + t_halo + t_migration + t_collective
//!   t_compute    = c_p W s / (T e₂^log₂T e_R^log₂Q),   s = max(1, Q T / C)
//!   t_halo       = M λ + (B − B_m) (1/β + c_b)
//!   t_migration  = B_m (1/β + c_b),   B_m = N_m P
//!   t_collective = 2 ⌈log₂R⌉ λ K
//!
//! W counts particles by stage class in fluid-particle equivalents, W = Σ_k w_k N_k with the
//! weights the initial split uses ([`eisph_ranks::work_weight`]: a fluid particle's three
//! neighbour passes and its list 1, a wet wall particle's lighter passes 0.78, dummies and
//! dry walls 0.01), and a rank's share of it is W/R: the split balances these weights and
//! the balancer the measured times. c_p is the cost of one fluid-particle-step on one
//! thread [s]; e₂ the efficiency a doubling of threads keeps; e_R the efficiency a doubling
//! of the ranks sharing a node keeps beyond the modelled communication (their threads
//! share the node's caches and memory bandwidth, and each rank sorts and lists its own
//! cells); s is the slow-down of more busy threads than cores. λ (latency), β (bandwidth)
//! and c_b (packing and unpacking per byte) are the harness's own ping-pong figures
//! ([`super::pingpong`]). P is the size of a packed particle, and K the reductions of a
//! step (each a gather to rank 0 and a broadcast back, a tree of ⌈log₂R⌉ levels under
//! MPI).
//!
//! c_p, e₂ and e_R are fitted to the runs of at most two cores ([`Model::fit`]: 1 × 1,
//! 1 × 2 and 2 × 1), and the model predicts the others. Particle counts, messages and
//! bytes are inputs: they are counted in the runs (summary.json), not timed, so a
//! prediction uses none of the predicted run's timings.

use serde::{Deserialize, Serialize};

/// Reductions over ranks per step: the time-step extremes (`Solver`'s `max`), the sums of
/// the step statistics and the driver's fault flags.
pub const REDUCTIONS_PER_STEP: f64 = 3.0;

/// What a rank holds and sends per step, and how long the step took when measured.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Point {
    pub ranks: usize,
    /// Ranks that share a node's cores and memory (Q; all of them on one machine).
    pub ranks_per_node: usize,
    pub threads: usize,
    /// Cores of a node (C).
    pub cores: usize,
    /// Work of the slowest rank: its particles in fluid-particle equivalents (W/R).
    pub load: f64,
    /// Point-to-point messages and bytes per step of the busiest rank.
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
    /// Particles the busiest rank sent and received by migration per step.
    pub migrated_per_step: f64,
    /// Measured wall time per step [s] (0 for a projection).
    pub s_per_step: f64,
}

/// The network and packing figures of the ping-pong.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Network {
    /// One-way time of a small message [s].
    pub latency_s: f64,
    /// Large-message rate [bytes/s]; `None`: no copy (in-process).
    pub bandwidth_bytes_per_s: Option<f64>,
    /// Packing plus unpacking [s per byte].
    pub pack_s_per_byte: f64,
    /// Bytes of one packed particle (P).
    pub particle_bytes: f64,
}

impl Network {
    /// Wire and packing time of `bytes` [s].
    fn bytes_s(&self, bytes: f64) -> f64 {
        bytes * (self.bandwidth_bytes_per_s.map_or(0.0, |b| 1.0 / b) + self.pack_s_per_byte)
    }
}

/// A step's predicted time by part [s].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Breakdown {
    pub compute: f64,
    pub halo: f64,
    pub migration: f64,
    pub collective: f64,
}

impl Breakdown {
    pub fn total(&self) -> f64 {
        self.compute + self.halo + self.migration + self.collective
    }
}

/// The fitted coefficients and the network they are combined with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// c_p: one fluid-particle-step on one thread [s].
    pub particle_s: f64,
    /// e₂: the share of a thread doubling's ideal speed-up that is kept.
    pub thread_efficiency_per_doubling: f64,
    /// e_R: the same for a doubling of the ranks on a node, communication apart.
    pub rank_efficiency_per_doubling: f64,
    pub network: Network,
    /// How many measured points the coefficients were fitted to.
    pub fitted_on: usize,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ModelError {
    #[error("the cost model needs a measured 1 rank × 1 thread run to fit the cost per particle")]
    NoBaseline,
    #[error("a fitted point has no work or no time ({0:?})")]
    Empty(Point),
}

/// Slow-down of a node's busy threads over its cores (s).
fn oversubscription(p: &Point) -> f64 {
    ((p.ranks_per_node * p.threads) as f64 / p.cores.max(1) as f64).max(1.0)
}

/// Whether [`Model::fit`] uses a point: one rank, or two ranks of one thread.
pub fn fits_on(p: &Point) -> bool {
    p.ranks == 1 || (p.ranks == 2 && p.threads == 1)
}

impl Model {
    /// Fits c_p to the one-rank one-thread points (least squares through the origin of
    /// t = c_p W), e₂ to the one-rank multi-thread points and e_R to the two-rank
    /// one-thread points (geometric means of each point's value; 1 when there are none).
    /// Other points are not used.
    pub fn fit(points: &[Point], network: Network) -> Result<Model, ModelError> {
        let fitted: Vec<&Point> = points.iter().filter(|p| fits_on(p)).collect();
        if let Some(p) = fitted.iter().find(|p| !(p.load > 0.0 && p.s_per_step > 0.0)) {
            return Err(ModelError::Empty((*p).clone()));
        }
        let serial: Vec<&&Point> = fitted.iter().filter(|p| p.ranks == 1 && p.threads == 1).collect();
        if serial.is_empty() {
            return Err(ModelError::NoBaseline);
        }
        let num: f64 = serial.iter().map(|p| p.s_per_step * p.load).sum();
        let den: f64 = serial.iter().map(|p| p.load * p.load).sum();
        let mut model = Model {
            particle_s: num / den,
            thread_efficiency_per_doubling: 1.0,
            rank_efficiency_per_doubling: 1.0,
            network,
            fitted_on: fitted.len(),
        };
        // the compute of a point at e = 1 over its measured compute gives e^log₂n
        let geometric_mean = |model: &Model, pick: &dyn Fn(&Point) -> Option<f64>| {
            let logs: Vec<f64> = fitted
                .iter()
                .filter_map(|p| {
                    let doublings = pick(p)?.log2();
                    let ideal = model.predict(p);
                    let compute = p.s_per_step - (ideal.total() - ideal.compute);
                    (compute > 0.0).then(|| (ideal.compute / compute).log2() / doublings)
                })
                .collect();
            // at most 1: a doubling faster than ideal is a slow baseline on shared cores
            // (seen here: 1 × 1 at 258 ms against 213–233 in other series), and raised to
            // the seed's five doublings it would promise a super-linear node
            if logs.is_empty() { 1.0 } else { (logs.iter().sum::<f64>() / logs.len() as f64).exp2().min(1.0) }
        };
        model.thread_efficiency_per_doubling =
            geometric_mean(&model, &|p| (p.ranks == 1 && p.threads > 1).then_some(p.threads as f64));
        model.rank_efficiency_per_doubling =
            geometric_mean(&model, &|p| (p.ranks > 1 && p.threads == 1).then_some(p.ranks_per_node as f64));
        Ok(model)
    }

    /// Thread efficiency e(T) at `threads`.
    pub fn thread_efficiency(&self, threads: usize) -> f64 {
        self.thread_efficiency_per_doubling.powf((threads.max(1) as f64).log2())
    }

    /// The predicted step of `p` by part.
    pub fn predict(&self, p: &Point) -> Breakdown {
        let net = &self.network;
        let t = p.threads.max(1) as f64;
        let sharing = self.rank_efficiency_per_doubling.powf((p.ranks_per_node.max(1) as f64).log2());
        let compute =
            self.particle_s * p.load * oversubscription(p) / (t * self.thread_efficiency(p.threads) * sharing);
        if p.ranks <= 1 {
            return Breakdown { compute, ..Breakdown::default() };
        }
        let migrated_bytes = (p.migrated_per_step * net.particle_bytes).min(p.bytes_per_step);
        let levels = (p.ranks as f64).log2().ceil();
        Breakdown {
            compute,
            halo: p.messages_per_step * net.latency_s + net.bytes_s(p.bytes_per_step - migrated_bytes),
            migration: net.bytes_s(migrated_bytes),
            collective: 2.0 * levels * net.latency_s * REDUCTIONS_PER_STEP,
        }
    }

    /// |predicted − measured| / measured of a measured point.
    pub fn error(&self, p: &Point) -> f64 {
        (self.predict(p).total() - p.s_per_step).abs() / p.s_per_step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net() -> Network {
        Network { latency_s: 2e-6, bandwidth_bytes_per_s: Some(5e9), pack_s_per_byte: 1e-10, particle_bytes: 80.0 }
    }

    fn point(ranks: usize, threads: usize, load: f64) -> Point {
        Point {
            ranks,
            ranks_per_node: ranks,
            threads,
            cores: 8,
            load,
            messages_per_step: if ranks > 1 { 20.0 } else { 0.0 },
            bytes_per_step: if ranks > 1 { 4e5 } else { 0.0 },
            migrated_per_step: if ranks > 1 { 10.0 } else { 0.0 },
            s_per_step: 0.0,
        }
    }

    fn truth() -> Model {
        Model {
            particle_s: 1.5e-6,
            thread_efficiency_per_doubling: 0.93,
            rank_efficiency_per_doubling: 0.85,
            network: net(),
            fitted_on: 0,
        }
    }

    /// Points timed by a known model, then fitted: the coefficients come back, and so do
    /// the times of the points of more cores the fit did not see.
    #[test]
    fn fit_recovers_the_coefficients_of_synthetic_runs() {
        let truth = truth();
        let mut pts = vec![
            point(1, 1, 1e5),
            point(1, 1, 2e5),
            point(1, 2, 1e5),
            point(1, 4, 1e5),
            point(2, 1, 5e4),
            point(2, 2, 6e4),
            point(4, 1, 2.5e4),
        ];
        pts.push(Point { cores: 2, ..point(2, 4, 5e4) });
        for p in &mut pts {
            p.s_per_step = truth.predict(p).total();
        }
        let fit = Model::fit(&pts, net()).expect("fit");
        assert!((fit.particle_s / truth.particle_s - 1.0).abs() < 1e-12, "{fit:?}");
        assert!((fit.thread_efficiency_per_doubling - 0.93).abs() < 1e-12, "{fit:?}");
        assert!((fit.rank_efficiency_per_doubling - 0.85).abs() < 1e-12, "{fit:?}");
        assert_eq!(fit.fitted_on, 5);
        assert_eq!(pts.iter().filter(|p| fits_on(p)).count(), 5);
        for p in &pts {
            assert!(fit.error(p) < 1e-12, "{p:?}: {}", fit.error(p));
        }
        // the parts of a two-rank step, by hand
        let b = fit.predict(&pts[5]);
        let bytes = |n: f64| n * (1.0 / 5e9 + 1e-10);
        assert!((b.halo - (20.0 * 2e-6 + bytes(4e5 - 800.0))).abs() < 1e-15, "{b:?}");
        assert!((b.migration - bytes(800.0)).abs() < 1e-15);
        assert!((b.collective - 2.0 * 2e-6 * REDUCTIONS_PER_STEP).abs() < 1e-15);
        // eight threads of two ranks on two cores run at a quarter of the speed
        let b = fit.predict(&pts[7]);
        let ideal = 1.5e-6 * 5e4 / (4.0 * 0.93f64.powi(2) * 0.85);
        assert!((b.compute / ideal - 4.0).abs() < 1e-9, "{b:?}");
        // a hundred ranks two to a node lose e_R once, not per doubling of the world
        let wide = Point { ranks: 100, ranks_per_node: 2, ..point(100, 1, 1e4) };
        assert!((fit.predict(&wide).compute - 1.5e-6 * 1e4 / 0.85).abs() < 1e-12);
    }

    #[test]
    fn noisy_serial_runs_fit_by_least_squares() {
        let mut pts = vec![point(1, 1, 1e5), point(1, 1, 3e5)];
        pts[0].s_per_step = 0.11;
        pts[1].s_per_step = 0.29;
        let fit = Model::fit(&pts, net()).expect("fit");
        // Σ t W / Σ W² = (0.11e5 + 0.87e5) / 10e10
        assert!((fit.particle_s - 0.98e5 / 10e10).abs() < 1e-18);
        assert_eq!((fit.thread_efficiency_per_doubling, fit.rank_efficiency_per_doubling), (1.0, 1.0));
    }

    #[test]
    fn efficiencies_above_one_are_fitted_as_one() {
        let mut pts = vec![point(1, 1, 1e5), point(1, 2, 1e5), point(2, 1, 5e4)];
        // a slow serial run: both doublings look better than ideal
        pts[0].s_per_step = 0.26;
        pts[1].s_per_step = 0.12;
        pts[2].s_per_step = 0.12;
        let fit = Model::fit(&pts, net()).expect("fit");
        assert_eq!((fit.thread_efficiency_per_doubling, fit.rank_efficiency_per_doubling), (1.0, 1.0));
    }

    #[test]
    fn a_fit_needs_the_serial_run() {
        let mut p = point(1, 2, 1e5);
        p.s_per_step = 0.1;
        assert_eq!(Model::fit(&[p], net()), Err(ModelError::NoBaseline));
        let mut q = point(2, 1, 1e5);
        q.s_per_step = 0.1;
        assert_eq!(Model::fit(&[q], net()), Err(ModelError::NoBaseline));
        assert!(matches!(Model::fit(&[point(1, 1, 1e5)], net()), Err(ModelError::Empty(_))));
    }
}
