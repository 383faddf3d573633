//! Cell-linked neighbour search at about 100 k particles, in 2-D and 3-D.
//!
//! The scene is a dam-break column in its tank ([`Scene`]), built with
//! [`eisph_physics::geometry::Builder`]; fluid particles are moved off the lattice by a
//! fixed-seed jitter of up to ±[`JITTER`] dx per axis, so that cell boundaries cut through
//! lattice rows unevenly. Per dimension the group `neighbour_search_{2d,3d}` times
//!
//! - `rebuild/sorted`: [`Subdomain::rebuild`] (sort, then lists) on storage that is already
//!   in (cell, id) order, as in every step after the first (a few particles change cell
//!   per step);
//! - `sort_owned/{sorted,lattice_order,shuffled}`: the sort alone
//!   ([`Subdomain::sort_owned`]: cell keys, counting sort by cell, id order inside cells,
//!   gather of every field) from sorted storage, from the builder's order (the first
//!   step) and from a random permutation (worst case for the gather);
//! - `build_lists`: the rest of a rebuild ([`Subdomain::build_lists`]: cell table,
//!   neighbour lists, dummy → wall links);
//! - `csr_lists`: the neighbour lists alone ([`BlockNeighbours::rebuild`] over the
//!   subdomain's blocks, serial or parallel as the subdomain runs them);
//! - `cell_table`: the cell table alone ([`CellTable::rebuild`]);
//! - `query/indices` and `query/r2`: one pass over every neighbour list summing the
//!   neighbour indices (list traversal only) or r_ij² (traversal plus the gather of x_j).
//!
//! The summary line adds `build_lists − csr_lists − cell_table` (the dummy links).
//!
//! Run with `cargo bench --bench neighbour_search`; the pool size is `RAYON_NUM_THREADS`.

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, SamplingMode, Throughput, criterion_group, criterion_main};
use eisph_physics::geometry::{Aabb, Builder, wall_layers};
use eisph_physics::neighbours::{BlockNeighbours, CellGrid, CellTable, RebuildScratch};
use eisph_physics::subdomain::Subdomain;
use eisph_physics::{Kernel, KernelKind, Kind, Particles, Vector};
use eisph_runtime::stage::for_blocks;
use rayon::prelude::*;
use std::hint::black_box;
use std::ops::Range;
use std::time::{Duration, Instant};

/// Column width a of Koshizuka & Oka's dam break [m] (cases/dam_break_2d.toml).
const A: f64 = 0.146;
/// Smoothing length over spacing, as in cases/dam_break_2d.toml (Wendland C2).
const H_OVER_DX: f64 = 1.4;
/// Largest jitter of a fluid particle off its lattice site, per axis, in spacings.
const JITTER: f64 = 0.1;
/// Seed of the jitter and of the shuffle.
const SEED: u64 = 0x5eed_2024;
/// Criterion samples per benchmark (flat sampling: each a few iterations of milliseconds).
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

/// SplitMix64 (Steele, Lea & Flood 2014): a fixed-seed stream, the same on every machine.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [−1, 1).
    fn symmetric(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// Uniform in 0..n (n ≪ 2⁶⁴, so the modulo bias is negligible).
    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// The scene's particles in builder order, fluid jittered off the lattice.
fn jittered_particles<const D: usize>(scene: &Scene<D>, support: f64, rng: &mut SplitMix64) -> Particles<D> {
    let mut b = Builder::<D>::new(scene.dx, wall_layers(support, scene.dx));
    b.fluid_block(&scene.column, &[]).expect("the column is lattice-aligned");
    b.tank(&scene.tank).expect("the tank is lattice-aligned");
    let mut ps = b.finish();
    for (x, kind) in ps.pos.iter_mut().zip(&ps.kind) {
        if *kind == Kind::Fluid {
            for k in 0..D {
                x[k] += JITTER * scene.dx * rng.symmetric();
            }
        }
    }
    ps
}

/// `ps` in a random order (Fisher–Yates).
fn shuffled<const D: usize>(ps: &Particles<D>, rng: &mut SplitMix64) -> Particles<D> {
    let mut order: Vec<u32> = (0..ps.len() as u32).collect();
    for i in (1..order.len()).rev() {
        order.swap(i, rng.below(i + 1));
    }
    let mut out = Particles::default();
    ps.gather_into(&order, &mut out);
    out
}

/// The cell grid of edge r_c over the particles' bounding box widened by r_c, as
/// `eisph::setup::domain` and `Solver::new` make it.
fn grid<const D: usize>(ps: &Particles<D>, support: f64) -> CellGrid<D> {
    let mut lo = Vector([f64::INFINITY; D]);
    let mut hi = Vector([f64::NEG_INFINITY; D]);
    for x in &ps.pos {
        for k in 0..D {
            lo[k] = lo[k].min(x[k] - support);
            hi[k] = hi[k].max(x[k] + support);
        }
    }
    CellGrid::covering(Vector::ZERO, support, lo, hi)
}

/// Benchmarks `one` (which runs and times one iteration, with untimed setup of its own
/// if it needs it) and returns the median time per iteration of criterion's measurement
/// samples [s] (the last [`SAMPLES`] calls; the warm-up calls come first).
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

/// Sum over each owned particle's neighbour list of `term(i, j)`, into `out[i]`, with the
/// stages' block loop.
fn query<const D: usize>(sub: &Subdomain<D>, out: &mut [f64], term: &(impl Fn(usize, usize) -> f64 + Sync)) {
    for_blocks(sub.parallel(), sub.blocks(), 0, out, &|b: &BlockNeighbours, out: &mut [f64]| {
        let mut list = Vec::new();
        for (li, i) in b.range().enumerate() {
            out[li] = b.decode(li, &mut list).iter().map(|&j| term(i, j as usize)).sum();
        }
    });
}

fn bench_scene<const D: usize>(c: &mut Criterion, scene: &Scene<D>) {
    let support = Kernel::new(KernelKind::WendlandC2, H_OVER_DX * scene.dx, D).support();
    let support2 = support * support;
    let mut rng = SplitMix64(SEED);
    let lattice_order = jittered_particles(scene, support, &mut rng);
    let random_order = shuffled(&lattice_order, &mut rng);
    let grid = grid(&lattice_order, support);
    let n = lattice_order.len();

    // One rebuild sizes every buffer (as the solver's first step does) and sorts storage.
    let mut sub = Subdomain::new(lattice_order.clone(), grid.clone());
    sub.rebuild(support2);
    let sorted = sub.particles.clone();
    let pairs: usize = sub.blocks().iter().map(BlockNeighbours::n_pairs).sum();
    let [fluid, wall, dummy, _] = sorted.count_by_kind();
    let threads = rayon::current_num_threads();
    eprintln!(
        "neighbour_search {}: {n} particles ({fluid} fluid, {wall} wall, {dummy} dummy), {:.1} neighbours per \
         particle, {:?} cells of {:.3e} m, {threads} rayon thread(s)",
        scene.label,
        pairs as f64 / n as f64,
        grid.dims(),
        support,
    );

    let mut group = c.benchmark_group(format!("neighbour_search_{}", scene.label));
    group.sample_size(SAMPLES).sampling_mode(SamplingMode::Flat).throughput(Throughput::Elements(n as u64));
    let mut medians: Vec<(&str, Option<Median>)> = Vec::new();

    let m = timed(&mut group, "rebuild/sorted", || {
        sub.particles.clear();
        sub.particles.extend_from(&sorted, 0..n);
        time(|| sub.rebuild(support2))
    });
    medians.push(("rebuild/sorted", m));
    for (name, start) in [
        ("sort_owned/sorted", &sorted),
        ("sort_owned/lattice_order", &lattice_order),
        ("sort_owned/shuffled", &random_order),
    ] {
        let m = timed(&mut group, name, || {
            sub.particles.clear();
            sub.particles.extend_from(start, 0..n);
            time(|| sub.sort_owned())
        });
        medians.push((name, m));
    }
    // Every sort above ends in the same (cell, id) order.
    debug_assert_eq!(sub.particles, sorted);
    let m = timed(&mut group, "build_lists", || time(|| sub.build_lists(support2)));
    medians.push(("build_lists", m));

    let ranges: Vec<Range<usize>> = sub.blocks().iter().map(BlockNeighbours::range).collect();
    let mut lists = sub.blocks().to_vec();
    let (grid, cells, cell_of, pos) = (sub.grid(), sub.cells(), sub.cell_of(), &sub.particles.pos);
    let build = |scratch: &mut RebuildScratch, (b, r): (&mut BlockNeighbours, &Range<usize>)| {
        b.rebuild(r.clone(), (grid, cells, cell_of), pos, support2, |_| false, scratch)
    };
    let m = timed(&mut group, "csr_lists", || {
        time(|| {
            if sub.parallel() {
                lists.par_iter_mut().zip(ranges.par_iter()).for_each_init(RebuildScratch::default, build);
            } else {
                let mut scratch = RebuildScratch::default();
                lists.iter_mut().zip(ranges.iter()).for_each(|b| build(&mut scratch, b));
            }
        })
    });
    medians.push(("csr_lists", m));
    black_box(&lists);

    let mut table = CellTable::default();
    let m = timed(&mut group, "cell_table", || time(|| table.rebuild(grid.n_cells(), cell_of)));
    medians.push(("cell_table", m));
    black_box(&table);

    let mut out = vec![0.0; sub.n_owned()];
    let m = timed(&mut group, "query/indices", || time(|| query(&sub, &mut out, &|_, j| j as f64)));
    medians.push(("query/indices", m));
    black_box(&out);
    let m = timed(&mut group, "query/r2", || time(|| query(&sub, &mut out, &|i, j| (pos[i] - pos[j]).norm2())));
    medians.push(("query/r2", m));
    black_box(&out);
    group.finish();

    let seconds = |name: &str| medians.iter().find(|(k, _)| *k == name).and_then(|(_, m)| *m).map(|m| m.seconds);
    let links = match (seconds("build_lists"), seconds("csr_lists"), seconds("cell_table")) {
        // Below the noise when the machine is busy; not printed then.
        (Some(b), Some(l), Some(t)) if b > l + t => Some(b - l - t),
        _ => None,
    };
    let samples = medians.iter().filter_map(|(_, m)| m.map(|m| m.samples)).min().unwrap_or(0);
    let mut figures: Vec<(&str, f64)> = medians.iter().filter_map(|(k, m)| m.map(|m| (*k, m.seconds))).collect();
    figures.extend(links.map(|s| ("dummy links (build_lists − csr_lists − cell_table)", s)));
    if !figures.is_empty() {
        let figures: Vec<String> = figures
            .iter()
            .map(|(name, s)| format!("{name} {:.2} ms = {:.3} µs/particle", 1e3 * s, 1e6 * s / n as f64))
            .collect();
        eprintln!(
            "neighbour_search {} medians of {samples} samples ({threads} thread(s), {n} particles): {}",
            scene.label,
            figures.join("; ")
        );
    }
}

fn neighbour_search(c: &mut Criterion) {
    bench_scene(c, &scene_2d());
    bench_scene(c, &scene_3d());
}

// No plots: criterion's plotters backend panics on machines without system fonts, and the
// console output and the summary lines carry the figures.
criterion_group! {
    name = benches;
    config = Criterion::default().without_plots();
    targets = neighbour_search
}
criterion_main!(benches);
