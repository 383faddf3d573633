//! Halos, migration and overlap of the rank runtime, on in-process ranks.
//!
//! - a particle crossing a column cut and a y-cut at once lands on the right rank exactly
//!   once, and every other particle stays where it was;
//! - a particle that moved past every neighbour's slice is lost: its rank names the first
//!   such in storage order and where it went, and the other ranks stop instead of waiting;
//! - in the trace of a 2-rank run, every exchanging stage sends after its border blocks,
//!   with interior tasks of the same stage and step;
//! - over a network slower than an interior task (a gate on events, not a delay), every
//!   stage exchange of a 2-rank run overlaps an interior task of its stage in the recorded
//!   task times. How much of the wait a real run hides depends on the machine and is
//!   printed, never asserted.
//!
//! (Particle counts are checked every step by the run loop itself; tests/determinism.rs
//! runs it on 2, 3 and 4 ranks.)

mod common;

use eisph::run::{RunOptions, run};
use eisph::setup;
use eisph_decomposition::SliceGrid;
use eisph_physics::neighbours::CellGrid;
use eisph_physics::subdomain::Subdomain;
use eisph_physics::{Exchange, ExchangeError, Field};
use eisph_physics::{Kind, Particle, Particles, Solver, Vector};
use eisph_ranks::{Decomposed, Split, decompose, layout, owned_part};
use eisph_runtime::pool::{Pinning, worker_pool};
use eisph_runtime::stage::{Group, Recorder};
use eisph_runtime::{Comm, Event, Trace, run_ranks};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// One fluid particle at the centre of every cell of a 4 × 4 × 2 grid of unit cells, the
/// particle with id 1000 at (1.9, 1.9, 0.5), just below both cuts at x = 2 and y = 2.
fn particles() -> Particles<3> {
    let mut ps = Particles::default();
    let mut id = 0;
    for x in 0..4 {
        for y in 0..4 {
            for z in 0..2 {
                let pos = Vector([x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5]);
                ps.push(Particle { id, kind: Kind::Fluid, pos, vel: Vector::ZERO, rho: 1000.0, p: 0.0, parent: id });
                id += 1;
            }
        }
    }
    let pos = Vector([1.9, 1.9, 0.5]);
    ps.push(Particle { id: 1000, kind: Kind::Fluid, pos, vel: Vector::ZERO, rho: 1000.0, p: 0.0, parent: 1000 });
    ps
}

#[test]
fn particle_crossing_a_column_and_a_y_cut_lands_once() {
    let global = CellGrid::<3>::from_box(Vector::ZERO, 1.0, [0; 3], [4, 4, 2]);
    let slices = SliceGrid::from_cuts([4, 4, 2], vec![0, 2, 4], vec![vec![0, 2, 4], vec![0, 1, 4]]).unwrap();
    let owners = run_ranks(4, |mut comm| {
        let rank = comm.rank();
        let all = particles();
        let mine = eisph_ranks::owned_part(&all, &global, &slices, rank);
        let mut sub = Subdomain::new(mine, global.clone());
        let (grid, border) = layout(&global, &slices.plan(rank));
        sub.set_layout(grid, border);
        let mut ex = Decomposed::new(&mut comm, slices.clone(), global.clone());
        ex.redistribute(&mut sub).unwrap();
        let before: Vec<u64> = sub.particles.id[..sub.n_owned()].to_vec();
        // the halo holds the neighbours' border cells: the mover's cell (1, 1) is in every
        // other rank's halo, and owned by rank 0
        let in_halo = sub.particles.id[sub.n_owned()..].contains(&1000);
        assert_eq!(in_halo, rank != 0, "rank {rank}");
        // move it across both cuts, into cell (2, 2), owned by rank 3 (column 1, y 1..4)
        for i in 0..sub.n_owned() {
            if sub.particles.id[i] == 1000 {
                sub.particles.pos[i] = Vector([2.1, 2.1, 0.5]);
            }
        }
        ex.redistribute(&mut sub).unwrap();
        let after: Vec<u64> = sub.particles.id[..sub.n_owned()].to_vec();
        let mut kept: Vec<u64> = before.iter().copied().filter(|&id| id != 1000).collect();
        let mut now: Vec<u64> = after.iter().copied().filter(|&id| id != 1000).collect();
        kept.sort();
        now.sort();
        assert_eq!(kept, now, "rank {rank}: only the mover changes owner");
        (rank, after)
    });
    let holders: Vec<usize> = owners.iter().filter(|(_, ids)| ids.contains(&1000)).map(|(r, _)| *r).collect();
    assert_eq!(holders, vec![3], "exactly once, on the owner of cell (2, 2)");
    let total: usize = owners.iter().map(|(_, ids)| ids.len()).sum();
    assert_eq!(total, 4 * 4 * 2 + 1, "particle count conserved");
}

/// A particle that moved past every neighbour's slice in one step is lost: its rank names
/// the first such particle in storage order and the rank that owns where it went, and the
/// ranks around it stop with an error instead of waiting for its messages.
#[test]
fn a_particle_past_every_neighbour_is_lost_and_named() {
    let global = CellGrid::<3>::from_box(Vector::ZERO, 1.0, [0; 3], [4, 4, 2]);
    // three columns, x in [0, 1), [1, 2), [2, 4): rank 0 borders rank 1 only
    let slices = SliceGrid::from_cuts([4, 4, 2], vec![0, 1, 2, 4], vec![vec![0, 4]; 3]).unwrap();
    let results = run_ranks(3, |mut comm| {
        let rank = comm.rank();
        let mine = owned_part(&particles(), &global, &slices, rank);
        let mut sub = Subdomain::new(mine, global.clone());
        let (grid, border) = layout(&global, &slices.plan(rank));
        sub.set_layout(grid, border);
        let mut ex = Decomposed::new(&mut comm, slices.clone(), global.clone());
        ex.redistribute(&mut sub).unwrap();
        let mut first = None;
        if rank == 0 {
            // two of its particles into column 2, the later one in storage order first
            for i in [sub.n_owned() - 1, 1] {
                sub.particles.pos[i] = Vector([2.5, 0.5, 0.5]);
                first = Some(sub.particles.id[i]);
            }
        }
        (first, ex.redistribute(&mut sub))
    });
    let (first, lost) = &results[0];
    assert_eq!(*lost, Err(ExchangeError::Lost { id: first.expect("rank 0 moved two"), owner: 2, rank: 0 }));
    for (rank, (_, r)) in results.iter().enumerate().skip(1) {
        assert!(r.is_err(), "rank {rank} should stop with its neighbour gone: {r:?}");
    }
}

/// In a real 2-rank run, every stage that exchanges does so in the overlapped form: its
/// border blocks are finished before the exchange starts and its interior blocks are tasks
/// of the same stage and step (that they run while the messages travel, whatever the
/// scheduler does, is `physics::solver::tests`). The share of message wait actually hidden
/// depends on the machine's load and is printed, not asserted.
///
/// The three-pass step exchanges ρ and u* after density + predict and p after the first
/// sweep; the two-pass step (`pressure.passes = 2`) ρ and p after its first pass, in one
/// message (K = 1).
#[test]
fn stages_exchange_after_their_border_blocks_with_interior_tasks_pending() {
    overlapped_exchanges("3", &["density_predict", "source_sweep"]);
    overlapped_exchanges("2", &["density_source_sweep"]);
}

fn overlapped_exchanges(passes: &str, exchanging: &[&str]) {
    let out = std::env::temp_dir().join(format!("eisph-overlap-{}-{passes}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let trace = out.join("trace.json");
    let scene = common::case_with("hydrostatic_2d", &[("simulation.snapshots", "false"), ("pressure.passes", passes)]);
    let steps = 20;
    let opts = RunOptions {
        out: out.clone(),
        max_steps: Some(steps),
        ranks: Some(2),
        threads: Some(1),
        trace: Some(trace.clone()),
        ..RunOptions::default()
    };
    let summary = run(&scene, &opts).expect("run").expect("summary");
    let events: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).expect("trace")).expect("json");
    let events = events["traceEvents"].as_array().expect("events");
    let of = |cat: &str| -> Vec<&serde_json::Value> { events.iter().filter(|e| e["cat"] == cat).collect() };
    let (exchanges, interior, border) = (of("exchange"), of("interior"), of("border"));
    let same = |t: &serde_json::Value, x: &serde_json::Value, stage: &str| {
        t["pid"] == x["pid"] && t["args"]["step"] == x["args"]["step"] && t["name"].as_str().unwrap().starts_with(stage)
    };
    let start = |e: &serde_json::Value| e["ts"].as_f64().unwrap();
    let end = |e: &serde_json::Value| start(e) + e["dur"].as_f64().unwrap();
    let mut stages = std::collections::BTreeMap::<(u64, String), usize>::new();
    for x in exchanges.iter().filter(|e| e["name"] != "exchange neighbours") {
        let stage = x["name"].as_str().unwrap().trim_start_matches("exchange ");
        let step = x["args"]["step"].as_u64().unwrap();
        *stages.entry((x["pid"].as_u64().unwrap(), stage.to_string())).or_default() += 1;
        let mine: Vec<_> = border.iter().filter(|t| same(t, x, stage)).collect();
        assert!(!mine.is_empty(), "rank {} step {step}: exchange {stage} without border tasks", x["pid"]);
        for t in mine {
            // (1 ns of slack for the µs floats of the trace file)
            assert!(
                end(t) <= start(x) + 1e-3,
                "rank {} step {step}: {stage} border block still running at its exchange",
                x["pid"]
            );
        }
        assert!(
            interior.iter().any(|t| same(t, x, stage)),
            "rank {} step {step}: exchange {stage} without interior tasks of its stage",
            x["pid"]
        );
    }
    for rank in 0..2u64 {
        for stage in exchanging {
            let n = stages.get(&(rank, stage.to_string())).copied().unwrap_or(0);
            assert!(n as u64 >= steps, "rank {rank}: {n} {stage} exchanges in {steps} steps: {stages:?}");
        }
    }
    let overlap = summary.parallel.overlap.expect("overlap figures");
    println!("stage exchanges {stages:?}; {:.0} % of message wait hidden", 100.0 * overlap.hidden_share());
    std::fs::remove_dir_all(&out).ok();
}

/// A rank's recorder that keeps the runtime trace and tells a waiting exchange when an
/// interior task of a stage has finished.
struct Watched {
    trace: Arc<Trace>,
    /// (stage, end) of every finished interior task.
    interior: Mutex<Vec<(&'static str, Instant)>>,
    finished: Condvar,
}

impl Recorder for Watched {
    fn task(&self, stage: &'static str, group: Group, block: usize, particles: usize, start: Instant, end: Instant) {
        let category = if group == Group::Interior { "interior" } else { "border" };
        self.trace.task(stage, category, block, particles, start, end);
        if group == Group::Interior {
            self.interior.lock().unwrap().push((stage, end));
            self.finished.notify_all();
        }
    }

    fn exchange(&self, what: &'static str, start: Instant, end: Instant) {
        self.trace.exchange(what, start, end);
    }
}

/// A network slower than any interior task: a halo message arrives only after an interior
/// task of its stage has finished on the receiving rank (a gate on events, not a delay:
/// nothing depends on the machine's speed). If the runtime ran interior blocks only after
/// the exchange, the gate would never open and the step would fail.
struct SlowNetwork<'a, E> {
    inner: E,
    watched: &'a Watched,
}

impl<E> SlowNetwork<'_, E> {
    fn deliver_after_interior(&self, stage: &'static str, entered: Instant) -> Result<(), ExchangeError> {
        let mut done = self.watched.interior.lock().unwrap();
        while !done.iter().any(|&(s, end)| s == stage && end >= entered) {
            let (d, wait) = self.watched.finished.wait_timeout(done, Duration::from_secs(120)).unwrap();
            if wait.timed_out() {
                return Err(ExchangeError::Protocol(format!(
                    "no interior {stage} task ran while its halo message was in flight"
                )));
            }
            done = d;
        }
        Ok(())
    }
}

impl<const D: usize, E: Exchange<D>> Exchange<D> for SlowNetwork<'_, E> {
    fn has_halo(&self) -> bool {
        self.inner.has_halo()
    }
    fn owns(&self, x: Vector<D>) -> bool {
        self.inner.owns(x)
    }
    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), ExchangeError> {
        self.inner.redistribute(sub)
    }
    fn exchange_f64(&mut self, field: Field, border: &[f64], halo: &mut [f64]) -> Result<(), ExchangeError> {
        let entered = Instant::now();
        self.inner.exchange_f64(field, border, halo)?;
        self.deliver_after_interior("source_sweep", entered)
    }
    fn exchange_density_velocity(
        &mut self,
        rho_border: &[f64],
        vel_border: &[Vector<D>],
        rho_halo: &mut [f64],
        vel_halo: &mut [Vector<D>],
    ) -> Result<(), ExchangeError> {
        let entered = Instant::now();
        self.inner.exchange_density_velocity(rho_border, vel_border, rho_halo, vel_halo)?;
        self.deliver_after_interior("density_predict", entered)
    }
    fn exchange_density_pressure(
        &mut self,
        rho_border: &[f64],
        p_border: &[f64],
        rho_halo: &mut [f64],
        p_halo: &mut [f64],
    ) -> Result<(), ExchangeError> {
        let entered = Instant::now();
        self.inner.exchange_density_pressure(rho_border, p_border, rho_halo, p_halo)?;
        self.deliver_after_interior("density_source_sweep", entered)
    }
    fn max(&mut self, values: &mut [f64]) -> Result<(), ExchangeError> {
        self.inner.max(values)
    }
    fn sum(&mut self, values: &mut [f64]) -> Result<(), ExchangeError> {
        self.inner.sum(values)
    }
    fn sum_i128(&mut self, values: &mut [i128]) -> Result<(), ExchangeError> {
        self.inner.sum_i128(values)
    }
}

/// In the trace of a 2-rank run (one worker thread each) over a network slower than an
/// interior task, every stage exchange overlaps an interior task of its stage, rank and
/// step in the recorded task times: two exchanges a step in the three-pass step, one in the
/// two-pass step.
#[test]
fn interior_tasks_run_while_halo_messages_are_in_flight() {
    hidden_exchanges("3", 2);
    hidden_exchanges("2", 1);
}

fn hidden_exchanges(passes: &str, per_step: u64) {
    let scene = common::case_with("hydrostatic_2d", &[("simulation.snapshots", "false"), ("pressure.passes", passes)]);
    let steps = 10;
    let built = setup::build::<2>(&scene).expect("setup");
    let (params, all, domain) = (built.params, built.particles, built.domain);
    let global = CellGrid::covering(Vector::ZERO, params.kernel(2).support(), domain.lo, domain.hi);
    let slices = decompose(&all, &global, Split { columns: 2, pieces: 1 }).expect("slices");
    let epoch = Instant::now();
    let events: Vec<Event> = run_ranks(2, |mut comm| {
        let rank = comm.rank();
        let mut solver = Solver::unprepared(
            params.clone(),
            owned_part(&all, &global, &slices, rank),
            Vector::ZERO,
            domain.lo,
            domain.hi,
        );
        let (grid, border) = layout(&global, &slices.plan(rank));
        solver.sub.set_layout(grid, border);
        solver.set_pool(Arc::new(worker_pool(rank, 1, Pinning::None).expect("pool")));
        let watched = Arc::new(Watched {
            trace: Arc::new(Trace::new(rank, epoch)),
            interior: Mutex::default(),
            finished: Condvar::new(),
        });
        solver.set_recorder(watched.clone());
        let mut ex =
            SlowNetwork { inner: Decomposed::new(&mut comm, slices.clone(), global.clone()), watched: &watched };
        solver.prepare(&mut ex).expect("prepare");
        for step in 1..=steps {
            watched.trace.set_step(step);
            solver.step_with(&mut ex).unwrap_or_else(|e| panic!("rank {rank}, step {step}: {e}"));
        }
        watched.trace.take()
    })
    .into_iter()
    .flatten()
    .collect();
    let stage_exchanges: Vec<&Event> =
        events.iter().filter(|e| e.category == "exchange" && e.name != "neighbours").collect();
    assert_eq!(stage_exchanges.len() as u64, per_step * 2 * steps, "{per_step} exchange(s) per step and rank");
    for x in &stage_exchanges {
        let (a, b) = (x.start_us, x.start_us + x.duration_us);
        let hidden = events.iter().any(|t| {
            t.category == "interior"
                && (t.rank, t.step) == (x.rank, x.step)
                && t.name == x.name
                && t.start_us < b
                && t.start_us + t.duration_us > a
        });
        assert!(
            hidden,
            "rank {} step {}: no interior {} task during its exchange {a:.0}..{b:.0} µs",
            x.rank, x.step, x.name
        );
    }
    let share = eisph_runtime::trace::overlap(&events).hidden_share();
    println!(
        "{} stage exchanges, each overlapped by interior tasks; {:.0} % of their time hidden",
        stage_exchanges.len(),
        100.0 * share
    );
    assert!(share > 0.0);
}
