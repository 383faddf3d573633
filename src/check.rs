//! `eisph check`: what a scene will cost and where it is near a known limit, without running.

use crate::driver::Counts;
use crate::scene::{Scene, TimeStep, WallsMode};
use crate::setup::{self, SetupError};
use eisph_physics::PressureModel;
use eisph_physics::boundary::Growth;
use eisph_physics::lattice::transverse_stability;
use eisph_physics::neighbours::CellGrid;
use eisph_physics::stages::PressureGradient;
use eisph_physics::{Particles, Vector};
use std::fmt::Write as _;
use thiserror::Error;

/// A bad command-line value (scene errors are [`crate::scene::SceneError`]).
#[derive(Debug, Error)]
#[error("{option}: {message}")]
pub struct CheckError {
    pub option: String,
    pub message: String,
}

impl CheckError {
    pub fn new(option: impl Into<String>, message: impl Into<String>) -> Self {
        Self { option: option.into(), message: message.into() }
    }
}

/// Lattice-stability floor below which [`warnings`] flags the kernel choice.
const TRANSVERSE_STABILITY_FLOOR: f64 = -1e-3;

/// Warnings about choices outside what the stability analysis and tests found safe.
pub fn warnings(scene: &Scene) -> Vec<String> {
    let d = scene.simulation.dimension;
    let params = setup::params(scene);
    let kernel = params.kernel(d);
    let mut w = Vec::new();
    let s = transverse_stability(&kernel, params.dx, d);
    if s < TRANSVERSE_STABILITY_FLOOR {
        w.push(format!(
            "{:?} at h/dx = {} in {d}-D has a shear mode that pressure destabilises (lattice stiffness {s:.4}); \
             still water will stir at ~0.1 m/s. h/dx = 1.4 is stable.",
            params.kernel, params.h_over_dx
        ));
    }
    if scene.pressure.gradient == PressureGradient::Corrected {
        w.push(
            "pressure.gradient = \"corrected\" has no force that keeps the particle lattice in order: still water does \
             not hold (cases/hydrostatic_2d at dx = 0.05: pressure error 15 % against 0.43 %, |u| up to 2 m/s); it is \
             for impact runs (README, \"Pressure gradient\")."
                .to_string(),
        );
    }
    let boxes = scene.fluid_blocks.iter().enumerate().map(|(i, b)| (format!("fluid_block[{i}]"), &b.min_m, &b.max_m));
    let walls = scene
        .walls
        .iter()
        .enumerate()
        .filter(|(_, w)| w.kind != crate::scene::WallKind::Polygon)
        .map(|(i, w)| (format!("wall[{i}]"), &w.min_m, &w.max_m));
    for (key, min, max) in boxes.chain(walls) {
        let mut b = eisph_physics::geometry::Aabb::<3> { min: Vector::ZERO, max: Vector::ZERO };
        for a in 0..d.min(3) {
            b.min[a] = min[a];
            b.max[a] = max[a];
        }
        for (a, moved) in b.lattice_shift(params.dx).iter().enumerate().take(d) {
            if *moved != 0.0 {
                w.push(format!(
                    "{key}: its {}-max face moves {moved:+.4} m onto the particle lattice (edges become whole numbers of dx from min_m)",
                    crate::containment::axis_name(a, d)
                ));
            }
        }
    }
    // above the bound the longest wave may grow by e every 2/α steps: a run shorter than
    // that sees no e-fold of it
    let eps = long_wave_epsilon(scene);
    let steps = estimated_steps(scene, &params, setup::fluid_height(scene));
    if params.alpha > 0.5 * eps && steps > 2.0 / params.alpha {
        w.push(format!(
            "α = {:.1e} is above {:.1e}, the bound under which the longest pressure wave of this domain is damped \
             (one sweep per step, see the stress tests); it may grow by e every {:.0} steps, of the run's ~{steps:.0}.",
            params.alpha,
            0.5 * eps,
            2.0 / params.alpha
        ));
    }
    w
}

/// Steps to the end time: the fixed Δt, or the adaptive one at the speed of a fluid
/// falling from `height` (what `eisph check` prints).
fn estimated_steps(scene: &Scene, params: &eisph_physics::Params, height: f64) -> f64 {
    let end = scene.simulation.end_time_s;
    let dt = match &scene.time_step {
        TimeStep::Fixed { dt_s } => *dt_s,
        TimeStep::Adaptive { cfl, max_s, .. } => {
            let speed = (2.0 * params.gravity * height.max(0.0)).sqrt();
            if speed > 0.0 { (cfl * params.h() / speed).min(*max_s) } else { *max_s }
        }
    };
    (end / dt).ceil()
}

/// ε = k²/A0 of the domain's longest pressure wave: a quarter wave over the fluid depth or a
/// half wave across the widest fluid extent.
fn long_wave_epsilon(scene: &Scene) -> f64 {
    let d = scene.simulation.dimension;
    let params = setup::params(scene);
    let c = params.constants(d);
    let mut longest: f64 = 0.0;
    for b in &scene.fluid_blocks {
        for k in 0..d {
            let len = b.max_m[k] - b.min_m[k];
            longest = longest.max(if k == d - 1 { 2.0 * len } else { len });
        }
    }
    for w in scene.walls.iter().filter(|w| w.min_m.len() == d && w.max_m.len() == d) {
        for k in 0..d - 1 {
            longest = longest.max(w.max_m[k] - w.min_m[k]);
        }
    }
    let k = std::f64::consts::PI / longest.max(params.dx);
    k * k / c.a0.max(f64::MIN_POSITIVE)
}

/// Particle counts and memory from the lattice alone, before any particle is built or
/// visited: every fluid block's sites (obstacles not taken out), the box walls' shells
/// exactly, polygons, the site's box and its buildings from their surfaces × the boundary
/// layers (meshes are not read). [`bytes_per_particle`] prices each one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    pub fluid: f64,
    pub walls: f64,
    pub bytes_per_particle: usize,
}

impl Estimate {
    pub fn particles(&self) -> f64 {
        self.fluid + self.walls
    }

    pub fn bytes(&self) -> f64 {
        self.particles() * self.bytes_per_particle as f64
    }
}

/// The closed-form [`Estimate`] of a scene (valid scenes: boxes have `dimension` values).
pub fn estimate(scene: &Scene) -> Estimate {
    match scene.simulation.dimension {
        2 => estimate_dim::<2>(scene),
        _ => estimate_dim::<3>(scene),
    }
}

fn estimate_dim<const D: usize>(scene: &Scene) -> Estimate {
    let params = setup::params(scene);
    let dx = params.dx;
    let support = params.kernel(D).support();
    let l = eisph_physics::geometry::wall_layers(support, dx) as f64;
    // n = round(len/dx), at least 1, as [`eisph_physics::geometry::Aabb::lattice_dims`]
    let dims =
        |min: &[f64], max: &[f64]| -> Vec<f64> { (0..D).map(|a| ((max[a] - min[a]) / dx).round().max(1.0)).collect() };
    let fluid = scene.fluid_blocks.iter().map(|b| dims(&b.min_m, &b.max_m).iter().product::<f64>()).sum();
    let mut walls = 0.0;
    for w in &scene.walls {
        match w.kind {
            crate::scene::WallKind::Tank => {
                // the shell of layers below and beside the interior, open at the top
                let n = dims(&w.min_m, &w.max_m);
                let outer: f64 = (0..D - 1).map(|a| n[a] + 2.0 * l).product::<f64>() * (n[D - 1] + l);
                walls += outer - n.iter().product::<f64>();
            }
            crate::scene::WallKind::Obstacle | crate::scene::WallKind::Piston => {
                // the box less its core deeper than the layers (on the floor: none below)
                let n = dims(&w.min_m, &w.max_m);
                let core: f64 =
                    (0..D - 1).map(|a| (n[a] - 2.0 * l).max(0.0)).product::<f64>() * (n[D - 1] - l).max(0.0);
                walls += n.iter().product::<f64>() - core;
            }
            crate::scene::WallKind::Polygon => {
                let v = &w.vertices_m;
                let perimeter: f64 = (0..v.len())
                    .map(|k| {
                        let (a, b) = (&v[k], &v[(k + 1) % v.len()]);
                        a.iter().zip(b.iter()).map(|(p, q)| (p - q) * (p - q)).sum::<f64>().sqrt()
                    })
                    .sum();
                walls += (perimeter / dx + 2.0 * l * v.len() as f64) * l;
            }
        }
    }
    if let Some(site) = &scene.site {
        let e: Vec<f64> = (0..3).map(|a| site.max_m[a] - site.min_m[a]).collect();
        // floor (or terrain) and the four sides
        let mut area = e[0] * e[1] + 2.0 * (e[0] + e[1]) * e[2];
        for b in &site.buildings {
            let f = &b.footprint_m;
            let perimeter: f64 = (0..f.len())
                .map(|k| {
                    let (p, q) = (f[k], f[(k + 1) % f.len()]);
                    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
                })
                .sum();
            let plan: f64 = 0.5
                * (0..f.len())
                    .map(|k| f[k][0] * f[(k + 1) % f.len()][1] - f[(k + 1) % f.len()][0] * f[k][1])
                    .sum::<f64>()
                    .abs();
            // outer and inner faces of the walls, both faces of every slab
            area += 2.0 * perimeter * b.height_m + 2.0 * (b.floors as f64 + 1.0) * plan;
        }
        walls += area / (dx * dx) * l;
    }
    Estimate { fluid, walls, bytes_per_particle: bytes_per_particle::<D>(cell_candidates(support, dx, D)) }
}

/// What `eisph check` prints of a scene too large to count site by site: the closed-form
/// [`Estimate`].
pub fn estimate_report(scene: &Scene) -> String {
    let e = estimate(scene);
    let mut r = String::new();
    let _ = writeln!(r, "scene        {} ({}-D)", scene.path.display(), scene.simulation.dimension);
    let _ = writeln!(
        r,
        "particles    ~{:.3e} fluid, ~{:.3e} wall and dummy, ~{:.3e} in all (from the lattice, not built)",
        e.fluid,
        e.walls,
        e.particles()
    );
    let _ = writeln!(
        r,
        "memory       ~{:.1} GiB ({} bytes per particle: state, scratch, neighbour lists)",
        e.bytes() / (1024.0 * 1024.0 * 1024.0),
        e.bytes_per_particle
    );
    r
}

/// The report `eisph check` prints.
pub fn report(scene: &Scene) -> Result<String, SetupError> {
    match scene.simulation.dimension {
        2 => report_dim::<2>(scene),
        _ => report_dim::<3>(scene),
    }
}

fn report_dim<const D: usize>(scene: &Scene) -> Result<String, SetupError> {
    let params = setup::params(scene);
    let walls = setup::wall_set::<D>(scene, &params, setup::fluid_ids::<D>(scene, &params))?;
    let kernel = params.kernel(D);
    // Counted, not built: a site at full resolution may not fit in memory. Tiles depend
    // only on the grid's origin and edge, so any grid covering the walls will do.
    let (lo, hi) = walls.bounds().unwrap_or((Vector::ZERO, Vector::ZERO));
    let grid = CellGrid::covering(Vector::ZERO, kernel.support(), lo, hi);
    let growth = Growth::new(&grid, walls.bounds());
    let mut wet = vec![false; growth.n_tiles()];
    let (mut n_fluid, mut top, mut bottom) = (0usize, f64::NEG_INFINITY, f64::INFINITY);
    setup::fluid_sites(scene, &params, &walls, |_, x: Vector<D>| {
        n_fluid += 1;
        top = top.max(x.z());
        bottom = bottom.min(x.z());
        growth.mark(&grid, &mut wet, x);
    })?;
    let every = walls.count(&grid, None);
    let lazy = scene.simulation.walls == WallsMode::Lazy;
    let start = if lazy {
        let reach = setup::wall_reach::<D>(&params, params.dx);
        let mut g = growth.clone();
        let ahead = setup::WALL_TILES_AHEAD as f64 * grid.edge();
        let tiles = g.take_new(&g.mask(&grid, &wet, reach + ahead));
        let c = walls.count(&grid, Some(&tiles));
        Some((c, tiles.len()))
    } else {
        None
    };
    let made = start.map_or(every, |(c, _)| c);
    // the inlets' buffers at the start (and every inlet's record read and checked)
    let inflow = crate::inflow::build::<D>(scene, &params)?;
    let mut buffers = eisph_physics::Particles::<D>::default();
    for inlet in &inflow.inlets {
        inlet.initial(params.rho0, params.gravity_at(0.0), &mut buffers);
    }
    let counts = Counts::of([n_fluid, made[1], made[2], buffers.len()]);
    let mut r = String::new();
    let _ = writeln!(r, "scene        {} ({D}-D)", scene.path.display());
    let _ = writeln!(
        r,
        "particles    {} fluid, {} wall, {} dummy, {} inlet, {} in all{}",
        counts.fluid,
        counts.wall,
        counts.dummy,
        counts.inlet,
        counts.total,
        if lazy { " at the start" } else { "" }
    );
    if let Some((_, tiles)) = start {
        let _ = writeln!(
            r,
            "walls        lazy: {} wall + dummy particles in {tiles} of {} tiles at the start ({:.1} %); {} if every tile were made",
            made[1] + made[2],
            growth.n_tiles(),
            100.0 * (made[1] + made[2]) as f64 / ((every[1] + every[2]).max(1)) as f64,
            every[1] + every[2]
        );
    }
    let neighbours = lattice_neighbours(kernel.support(), params.dx, D);
    let per_particle = bytes_per_particle::<D>(cell_candidates(kernel.support(), params.dx, D));
    let _ = writeln!(
        r,
        "kernel       {:?}, h = {} dx = {:.4e} m, support {:.4e} m, ~{neighbours} neighbours, {} boundary layers",
        params.kernel,
        params.h_over_dx,
        params.h(),
        kernel.support(),
        eisph_physics::geometry::wall_layers(kernel.support(), params.dx)
    );
    let _ = writeln!(
        r,
        "memory       ~{:.1} MiB ({} bytes per particle: state, scratch, neighbour lists)",
        (per_particle * counts.total) as f64 / 1048576.0,
        per_particle
    );
    let end = scene.simulation.end_time_s;
    match &scene.time_step {
        TimeStep::Fixed { dt_s } => {
            let _ = writeln!(r, "time step    fixed Δt = {dt_s:.3e} s, {} steps to t = {end} s", (end / dt_s).ceil());
        }
        TimeStep::Adaptive { cfl, max_s, .. } => {
            // A fluid falling from its highest point sets the speed scale √(2 g z).
            let height = top - bottom.min(lo.z());
            let speed = (2.0 * params.gravity * height.max(0.0)).sqrt();
            let dt = if speed > 0.0 { (cfl * params.h() / speed).min(*max_s) } else { *max_s };
            let _ = writeln!(
                r,
                "time step    adaptive (CFL {cfl}, Δt ≤ {max_s:.2e} s): Δt ≈ {dt:.3e} s at the free-fall speed {speed:.2} m/s, about {} steps to t = {end} s",
                estimated_steps(scene, &params, height)
            );
        }
    }
    let p = &scene.pressure;
    let _ = match params.pressure {
        PressureModel::Eisph => writeln!(
            r,
            "pressure     EISPH, {}, α = {:.1e}, β = {}, lattice normalisation {}, ghost free surface {}",
            match p.sweep_tolerance {
                Some(t) => format!("sweeps until max|Δp|/max|p| ≤ {t:.0e}, at most K = {}", p.sweeps),
                None => format!("K = {} sweep(s)", p.sweeps),
            },
            p.alpha,
            p.beta,
            p.lattice_normalisation,
            p.ghost_surface
        ),
        PressureModel::Isph { tolerance, max_iterations } => writeln!(
            r,
            "pressure     ISPH (BiCGStab to ‖r‖/‖b‖ ≤ {tolerance:.0e}, ≤ {max_iterations} iterations), α = {:.1e}, β = {}",
            p.alpha, p.beta
        ),
        PressureModel::Wcsph { sound_speed, delta, artificial_viscosity, acoustic_cfl, .. } => writeln!(
            r,
            "pressure     WCSPH (Tait γ = 7, c0 = {sound_speed:.2} m/s, δ = {delta}, α_av = {artificial_viscosity}): \
             Δt ≤ {acoustic_cfl} h/c0 = {:.3e} s",
            acoustic_cfl * params.h() / sound_speed
        ),
    };
    let outputs = (end / scene.simulation.output_interval_s).floor() as usize + 1;
    let _ = writeln!(
        r,
        "output       {} output times{}, {} gauge(s)",
        outputs,
        if scene.simulation.snapshots { " with snapshots" } else { ", gauges only" },
        scene.gauges.len()
    );
    for w in warnings(scene) {
        let _ = writeln!(r, "warning      {w}");
    }
    Ok(r)
}

/// Lattice neighbours within the support (excluding the particle itself); past 32 dx of
/// support (no validated scene has one) the ball's volume over dx^dim, so that a fuzzed or
/// absurd scene gets an answer, not a loop of (2n + 1)^dim.
fn lattice_neighbours(support: f64, dx: f64, dim: usize) -> usize {
    let reach = support / dx;
    if !(reach.is_finite() && reach <= 32.0) {
        let ball = if dim == 3 {
            4.0 / 3.0 * std::f64::consts::PI * reach.powi(3)
        } else {
            std::f64::consts::PI * reach * reach
        };
        return if ball.is_finite() { ball as usize } else { usize::MAX / 8 };
    }
    let n = reach.ceil() as i64;
    let zr = if dim == 3 { -n..=n } else { 0..=0 };
    let mut count = 0;
    for a in -n..=n {
        for b in -n..=n {
            for c in zr.clone() {
                let r2 = ((a * a + b * b + c * c) as f64) * dx * dx;
                if r2 > 0.0 && r2 < support * support {
                    count += 1;
                }
            }
        }
    }
    count
}

/// State (with the sixteenth of slack [`eisph_physics::particles::shrink_slack`] leaves),
/// per-step scratch and the neighbour lists, priced for every particle as for a fluid one.
/// The scratch is the solver's (u*; the source term, the next sweep and the wall guard's
/// cut) and the subdomain's (cell, sort key, order, dummy link). The lists
/// ([`eisph_physics::neighbours::BlockNeighbours`]) are, per particle, its mask of one bit
/// per candidate of its cell's run in whole u64 words and two u32 offsets, and its share of
/// the run's candidate list, from a cell's lattice `sites` and its run's `candidates`
/// ([`cell_candidates`]).
fn bytes_per_particle<const D: usize>((sites, candidates): (f64, f64)) -> usize {
    let state = Particles::<D>::BYTES_PER_PARTICLE as f64 * 17.0 / 16.0;
    let scratch = (8 * D + 3 * 8 + 4 * 4) as f64;
    let lists = 8.0 * (candidates / 64.0).ceil() + 2.0 * 4.0 + 4.0 * candidates / sites.max(1.0);
    (state + scratch + lists).ceil() as usize
}

/// The lattice sites of one cell (edge: the support) and the candidates of their run: the
/// sites within the support of the box the run's sites span, counted on the lattice (as
/// [`lattice_neighbours`], with the same bound past 32 dx).
fn cell_candidates(support: f64, dx: f64, dim: usize) -> (f64, f64) {
    let per_axis = (support / dx).max(1.0);
    let sites = per_axis.powi(dim as i32);
    let reach = support / dx;
    if !(reach.is_finite() && reach <= 32.0) {
        return (sites, (lattice_neighbours(support, dx, dim) as f64).max(sites));
    }
    // the run's box spans (sites per axis − 1) dx; a site is a candidate within the
    // support of it
    let span = (per_axis.floor() - 1.0).max(0.0);
    let n = reach.ceil() as i64 + span as i64;
    let gap = |a: i64| if a < 0 { -a as f64 } else { (a as f64 - span).max(0.0) };
    let zr = if dim == 3 { -n..=n } else { 0..=0 };
    let mut count = 0.0;
    for a in -n..=n {
        for b in -n..=n {
            for c in zr.clone() {
                let d2 = gap(a).powi(2) + gap(b).powi(2) + if dim == 3 { gap(c).powi(2) } else { 0.0 };
                if d2 < reach * reach {
                    count += 1.0;
                }
            }
        }
    }
    (sites, count)
}
