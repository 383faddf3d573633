//! One EISPH step ([`Solver::step`]) and each of its stages at about 100 k particles, in
//! 2-D and 3-D.
//!
//! The scene is a dam-break column in its tank ([`Scene`]), built with
//! [`eisph_physics::geometry::Builder`] and run with the method parameters of
//! cases/dam_break_2d.toml (h/dx 1.4, Wendland C2, α 2e-5, K = 1, hydrostatic initial
//! pressure), except β = 0.8 where the case now has 0.95 (β only decides which fluid
//! particles skip the sweep as free surface), at a fixed Δt = 0.05 h/√(2gH), H the column
//! height. The solver takes [`WARM_UP_STEPS`] steps before timing so that the column has
//! started to collapse.
//!
//! Per dimension the group `step_{2d,3d}` times `full_step`, then the stages on the state
//! it leaves, in the order [`Solver::step`] runs them: `density_predict`, `source_sweep`
//! (source term and first sweep), `pressure_sweep` (a further sweep), `correct` and
//! `neighbours` (migration, sort, cell table, lists, dummy links). Repeating a stage is
//! idempotent except for the sweeps (further Jacobi iterations) and `correct` (particles
//! advance on the same lists), which changes nothing in the work done. `full_step` advances the flow by the number of iterations criterion
//! runs. A summary line gives the medians and µs per particle per step. Last,
//! `density_source_sweep` times the pass that `passes = 2` makes in place of the first two
//! ([`eisph_physics::fused`]), on its own line.
//!
//! Run with `cargo bench --bench step`; the pool size is `RAYON_NUM_THREADS`.

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use eisph_physics::Local;
use eisph_physics::geometry::{Aabb, Builder, wall_layers};
use eisph_physics::{KernelKind, Kind, Params, Solver, TimeStepPolicy, Vector};
use std::time::{Duration, Instant};

/// Column width a of Koshizuka & Oka's dam break [m] (cases/dam_break_2d.toml).
const A: f64 = 0.146;
/// Gravity [m/s²].
const G: f64 = 9.81;
/// Steps taken before timing.
const WARM_UP_STEPS: usize = 20;
/// Criterion samples per benchmark (flat sampling: a 3-D step takes a good part of a second).
const SAMPLES: usize = 20;

/// A fluid column in an open tank.
struct Scene<const D: usize> {
    label: &'static str,
    dx: f64,
    column: Aabb<D>,
    tank: Aabb<D>,
}

/// The geometry of cases/dam_break_2d.toml (column a × 2a in a tank 5a × 3a) at dx = a/216:
/// 93 312 fluid particles, 100 458 in all.
fn scene_2d() -> Scene<2> {
    Scene {
        label: "2d",
        dx: A / 216.0,
        column: Aabb { min: Vector([0.0, 0.0]), max: Vector([A, 2.0 * A]) },
        tank: Aabb { min: Vector([0.0, 0.0]), max: Vector([5.0 * A, 3.0 * A]) },
    }
}

/// The 2-D column extruded to an a × a section, in a tank 3a × a × 2a, at dx = a/29:
/// 48 778 fluid particles, 100 999 in all. (The tank of cases/dam_break_3d.toml, 5a × a/2 ×
/// 3a, would make three quarters of 100 k particles walls.)
fn scene_3d() -> Scene<3> {
    Scene {
        label: "3d",
        dx: A / 29.0,
        column: Aabb { min: Vector([0.0; 3]), max: Vector([A, A, 2.0 * A]) },
        tank: Aabb { min: Vector([0.0; 3]), max: Vector([3.0 * A, A, 2.0 * A]) },
    }
}

/// The method parameters of cases/dam_break_2d.toml (β aside, see the module docs) with a
/// fixed Δt = 0.05 h/√(2gH) for a column of height H.
fn params(dx: f64, column_height: f64) -> Params {
    let h_over_dx = 1.4;
    let h = h_over_dx * dx;
    Params {
        dx,
        h_over_dx,
        kernel: KernelKind::WendlandC2,
        rho0: 1000.0,
        nu: 1.0e-6,
        gravity: G,
        gravity_ramp: 0.0,
        alpha: 2.0e-5,
        beta: 0.8,
        sweeps: 1,
        sweep_tolerance: None,
        pressure: eisph_physics::PressureModel::Eisph,
        wall_pressure: eisph_physics::WallPressure::Extrapolated,
        wall_damping: 0.1,
        allow_negative_pressure: false,
        lattice_normalisation: true,
        ghost_surface: true,
        shifting: None,
        gradient: Default::default(),
        density_error_diffusion: 0.0,
        two_pass: false,
        time_step: TimeStepPolicy::Fixed { dt: 0.05 * h / (2.0 * G * column_height).sqrt() },
    }
}

/// A solver over the scene, hydrostatic in the column, as `eisph::setup::solver` builds it.
fn solver<const D: usize>(scene: &Scene<D>) -> Solver<D> {
    let params = params(scene.dx, scene.column.max.z() - scene.column.min.z());
    let support = params.kernel(D).support();
    let mut b = Builder::<D>::new(scene.dx, wall_layers(support, scene.dx));
    b.fluid_block(&scene.column, &[]).expect("the column is lattice-aligned");
    b.tank(&scene.tank).expect("the tank is lattice-aligned");
    let mut ps = b.finish();
    let top = scene.column.max.z();
    for i in 0..ps.len() {
        if ps.kind[i] == Kind::Fluid {
            ps.p[i] = params.rho0 * params.gravity_at(0.0) * (top - ps.pos[i].z()).max(0.0);
        }
    }
    let mut lo = Vector([f64::INFINITY; D]);
    let mut hi = Vector([f64::NEG_INFINITY; D]);
    for x in &ps.pos {
        for k in 0..D {
            lo[k] = lo[k].min(x[k] - support);
            hi[k] = hi[k].max(x[k] + support);
        }
    }
    Solver::new(params, ps, Vector::ZERO, lo, hi)
}

/// Benchmarks `one` (which runs and times one iteration) and returns the median time per
/// iteration of criterion's measurement samples [s] (the last [`SAMPLES`] calls; the
/// warm-up calls come first).
fn timed(group: &mut BenchmarkGroup<'_, WallTime>, name: &str, mut one: impl FnMut() -> Duration) -> Option<Median> {
    let mut per_iteration = Vec::new();
    group.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let total: Duration = (0..iters).map(|_| one()).sum();
            per_iteration.push(total.as_secs_f64() / iters.max(1) as f64);
            total
        })
    });
    let mut samples = per_iteration.split_off(per_iteration.len().saturating_sub(SAMPLES));
    samples.sort_by(f64::total_cmp);
    let n = samples.len();
    let seconds = match n {
        0 => return None,
        _ if n % 2 == 1 => samples[n / 2],
        _ => 0.5 * (samples[n / 2 - 1] + samples[n / 2]),
    };
    Some(Median { seconds, samples: n })
}

/// The median time per iteration [s] of a benchmark's samples.
#[derive(Clone, Copy, Debug)]
struct Median {
    seconds: f64,
    samples: usize,
}

/// Times `f` once.
fn time(f: impl FnOnce()) -> Duration {
    let start = Instant::now();
    f();
    start.elapsed()
}

fn bench_scene<const D: usize>(c: &mut Criterion, scene: &Scene<D>) {
    let mut solver = solver(scene);
    for _ in 0..WARM_UP_STEPS {
        solver.step().expect("the warm-up steps are stable");
    }
    let n = solver.particles().len();
    let [fluid, wall, dummy, _] = solver.particles().count_by_kind();
    let threads = rayon::current_num_threads();
    let dt = solver.next_dt();
    eprintln!(
        "step {}: {n} particles ({fluid} fluid, {wall} wall, {dummy} dummy), dx = {:.3e} m, Δt = {dt:.3e} s; after \
         {WARM_UP_STEPS} steps t = {:.3e} s, max |u| = {:.3e} m/s; {threads} rayon thread(s)",
        scene.label,
        scene.dx,
        solver.time(),
        solver.last_stats().max_speed,
    );

    let mut group = c.benchmark_group(format!("step_{}", scene.label));
    group.sample_size(SAMPLES).sampling_mode(SamplingMode::Flat).throughput(Throughput::Elements(n as u64));
    let full = timed(&mut group, "full_step", || {
        time(|| {
            solver.step().expect("the benchmarked steps are stable");
        })
    });

    let g = Vector::<D>::vertical(-solver.params().gravity_at(solver.time()));
    let stable = "the benchmarked stages are stable";
    let stages = [
        (
            "density_predict",
            timed(&mut group, "density_predict", || time(|| solver.density_predict(&mut Local, g, dt).expect(stable))),
        ),
        (
            "source_sweep",
            timed(&mut group, "source_sweep", || time(|| solver.source_sweep(&mut Local, g, dt).expect(stable))),
        ),
        (
            "pressure_sweep",
            timed(&mut group, "pressure_sweep", || time(|| solver.pressure_sweep(&mut Local, g, dt).expect(stable))),
        ),
        (
            "correct",
            timed(&mut group, "correct", || {
                time(|| {
                    solver.correct(dt).expect(stable);
                })
            }),
        ),
        ("neighbours", timed(&mut group, "neighbours", || time(|| solver.neighbours(&mut Local).expect(stable)))),
    ];
    // not in the sum: what `passes = 2` runs in place of density_predict and source_sweep
    let merged = timed(&mut group, "density_source_sweep", || {
        time(|| solver.density_source_sweep(&mut Local, g, dt).expect(stable))
    });
    group.finish();
    if let Some(m) = merged {
        eprintln!("step {}: the two-pass step's first pass {:.2} ms", scene.label, 1e3 * m.seconds);
    }

    if let Some(step) = full {
        let stage_list: Vec<String> =
            stages.iter().filter_map(|(name, m)| m.map(|m| format!("{name} {:.2}", 1e3 * m.seconds))).collect();
        let stage_sum: f64 = stages.iter().filter_map(|(_, m)| m.map(|m| m.seconds)).sum();
        eprintln!(
            "step {} medians of {} samples ({threads} thread(s)): {:.2} ms per step = {:.3} µs per particle per step \
             ({:.3} per fluid particle); stages [ms]: {} (sum {:.2})",
            scene.label,
            step.samples,
            1e3 * step.seconds,
            1e6 * step.seconds / n as f64,
            1e6 * step.seconds / fluid as f64,
            stage_list.join(", "),
            1e3 * stage_sum,
        );
    }
}

fn step(c: &mut Criterion) {
    bench_scene(c, &scene_2d());
    bench_scene(c, &scene_3d());
}

// No plots: criterion's plotters backend panics on machines without system fonts, and the
// console output and the summary lines carry the figures.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = step
}
criterion_main!(benches);
