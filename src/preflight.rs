//! Refusals up front: what a command checks before it builds a particle or writes a file,
//! so that a scene or an option that cannot give a sensible run ends at once with exit
//! code 2, a message naming the key (file:line:column) or the option, and nothing written.
//!
//! - memory: the particles a scene asks for, counted in closed form from its lattice
//!   ([`check::estimate`]) and priced by the memory model of `eisph check`, against the
//!   memory available (`MemAvailable` of `/proc/meminfo`, or [`MAX_MEMORY_ENV`] GiB);
//! - steps: at most [`MAX_STEPS`] steps to the end time; a fixed Δt at most
//!   [`DT_FACTOR`] × the adaptive bound of [`eisph_physics::Params::dt_for`] at the
//!   free-fall speed √(2 g H) and the acceleration g;
//! - ranks: a `[parallel]` split run in-process at most as many ranks as `--ranks` may be;
//! - geometry: every fluid block inside its tank (or the site box), in open space (not
//!   inside an obstacle), overlapping no other block; every gauge inside the domain;
//! - references: every gauge's reference series read and non-empty;
//! - and what `eisph check` counts exactly ([`check::report`]: a block the walls swallow,
//!   inflow records, geometry files).
//!
//! Options: worker threads at most [`THREADS_PER_CORE`] × the cores (and [`MAX_THREADS`]),
//! in-process ranks likewise, a trace file that can be created, features that are built in.

use crate::check::{self, CheckError};
use crate::scene::{FluidBlock, Scene, SceneError, TimeStep, WallKind};
use crate::setup::{self, SetupError};
use eisph_physics::TimeStepPolicy;
use std::path::Path;
use thiserror::Error;

/// Environment variable: the memory a run may take [GiB], instead of `MemAvailable`.
pub const MAX_MEMORY_ENV: &str = "EISPH_MAX_MEMORY_GIB";
/// The most steps a run may take to its end time.
pub const MAX_STEPS: f64 = 1.0e9;
/// How far a fixed Δt may exceed the adaptive bound before it is refused.
pub const DT_FACTOR: f64 = 50.0;
/// Worker threads (or in-process ranks) per core of the machine, at most.
pub const THREADS_PER_CORE: usize = 8;
/// Worker threads (or in-process ranks) at most, whatever the machine.
pub const MAX_THREADS: usize = 1024;
/// In-process ranks allowed on any machine (decomposition tests on a small one).
const MIN_RANK_BOUND: usize = 16;

/// Why a command refused to start.
#[derive(Debug, Error)]
pub enum Refusal {
    #[error(transparent)]
    Scene(#[from] SceneError),
    #[error(transparent)]
    Setup(#[from] SetupError),
    #[error(transparent)]
    Option(#[from] CheckError),
}

/// What the machine allows a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Limits {
    /// Bytes a run may take, and where the figure comes from; none: not checked.
    pub memory: Option<(f64, String)>,
}

impl Limits {
    /// [`MAX_MEMORY_ENV`] if set, else `MemAvailable` (or `MemTotal`) of `/proc/meminfo`,
    /// else no memory bound.
    pub fn of_machine() -> Result<Self, CheckError> {
        if let Ok(v) = std::env::var(MAX_MEMORY_ENV) {
            return match v.trim().parse::<f64>() {
                Ok(g) if g.is_finite() && g > 0.0 => {
                    Ok(Self { memory: Some((g * GIB, format!("{MAX_MEMORY_ENV} = {v}"))) })
                }
                _ => Err(CheckError::new(MAX_MEMORY_ENV, format!("must be a positive number of GiB, not `{v}`"))),
            };
        }
        let info = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
        let field = |name: &str| {
            info.lines()
                .find_map(|l| l.strip_prefix(name))
                .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        };
        let memory = match (field("MemAvailable:"), field("MemTotal:")) {
            (Some(kb), _) => Some((kb * 1024.0, "MemAvailable in /proc/meminfo".to_string())),
            (None, Some(kb)) => Some((kb * 1024.0, "MemTotal in /proc/meminfo".to_string())),
            (None, None) => None,
        };
        Ok(Self { memory })
    }
}

const GIB: f64 = 1024.0 * 1024.0 * 1024.0;

/// Bytes in GiB, or MiB below one GiB.
fn size(bytes: f64) -> String {
    if bytes >= GIB { format!("{:.1} GiB", bytes / GIB) } else { format!("{:.2} MiB", bytes / (1024.0 * 1024.0)) }
}

/// Every refusal of a scene, `end_time` overriding its end (`--end-time`).
pub fn scene(scene: &Scene, limits: &Limits, end_time: Option<f64>) -> Result<(), Refusal> {
    before_counting(scene, limits, end_time)?;
    check::report(scene)?;
    Ok(())
}

/// The refusals of [`scene`] but the exact count of [`check::report`] (which `eisph check`
/// makes anyway).
pub fn before_counting(scene: &Scene, limits: &Limits, end_time: Option<f64>) -> Result<(), SceneError> {
    memory(scene, limits)?;
    time_step(scene, end_time)?;
    split(scene)?;
    fluid_blocks(scene)?;
    gauges(scene)?;
    references(scene)?;
    Ok(())
}

/// The closed-form estimate against the memory bound, located at `simulation.dx_m`.
pub fn memory(scene: &Scene, limits: &Limits) -> Result<(), SceneError> {
    let Some((bytes, source)) = &limits.memory else { return Ok(()) };
    let e = check::estimate(scene);
    if e.bytes() <= *bytes {
        return Ok(());
    }
    Err(scene.error_at(
        "simulation.dx_m",
        format!(
            "at dx = {} m the scene needs ~{:.3e} particles ({:.3e} fluid, {:.3e} wall and dummy), ~{} at {} B \
             per particle, more than the {} allowed ({source}; set {MAX_MEMORY_ENV} to change the bound)",
            scene.simulation.dx_m,
            e.particles(),
            e.fluid,
            e.walls,
            size(e.bytes()),
            e.bytes_per_particle,
            size(*bytes)
        ),
    ))
}

/// The steps to the end time, and a fixed Δt against the adaptive bound.
pub fn time_step(scene: &Scene, end_time: Option<f64>) -> Result<(), SceneError> {
    let params = setup::params(scene);
    let end = end_time.unwrap_or(scene.simulation.end_time_s);
    let height = setup::fluid_height(scene);
    let speed = (2.0 * params.gravity * height.max(0.0)).sqrt();
    let (key, dt) = match &scene.time_step {
        TimeStep::Fixed { dt_s } => ("time_step.dt_s", *dt_s),
        TimeStep::Adaptive { cfl, max_s, .. } => {
            let by_cfl = if speed > 0.0 { cfl * params.h() / speed } else { f64::INFINITY };
            if by_cfl < *max_s { ("time_step.cfl", by_cfl) } else { ("time_step.max_s", *max_s) }
        }
    };
    let steps = end / dt;
    // NaN too: end/dt of a dt that underflows
    if steps.is_nan() || steps > MAX_STEPS {
        return Err(scene.error_at(
            key,
            format!(
                "Δt ≈ {dt:.3e} s makes ~{steps:.3e} steps to t = {end} s, more than {MAX_STEPS:.0e}: \
                 no run ends in reasonable time"
            ),
        ));
    }
    if let TimeStep::Fixed { dt_s } = scene.time_step {
        let mut adaptive = params;
        let (cfl, viscous, force) = crate::scene::adaptive_defaults();
        adaptive.time_step = TimeStepPolicy::Adaptive { cfl, viscous, force, dt_max: f64::INFINITY };
        let bound = adaptive.dt_for(speed, adaptive.gravity);
        if dt_s > DT_FACTOR * bound {
            return Err(scene.error_at(
                "time_step.dt_s",
                format!(
                    "Δt = {dt_s} s is more than {DT_FACTOR} × the adaptive bound {bound:.3e} s (the least of \
                     {cfl} h/√(2 g H) at the free-fall speed {speed:.3} m/s, {viscous} h²/ν, {force} √(h/g) and, \
                     for wcsph, the acoustic bound): the first steps move particles by many h"
                ),
            ));
        }
    }
    Ok(())
}

/// A box `[min, max]`, per axis.
type Span = (Vec<f64>, Vec<f64>);

/// The box `[min, max]` of a scene vector, on the first `n` axes.
fn span(min: &[f64], max: &[f64], n: usize) -> Span {
    (min[..n].to_vec(), max[..n].to_vec())
}

/// Every fluid block in its tank (or the site box; beside and below it), not inside an
/// obstacle, and overlapping no earlier block by more than half a spacing on every axis.
pub fn fluid_blocks(scene: &Scene) -> Result<(), SceneError> {
    let d = scene.simulation.dimension;
    let tol = 0.5 * scene.simulation.dx_m;
    let tanks: Vec<(usize, Span)> = scene
        .walls
        .iter()
        .enumerate()
        .filter(|(_, w)| w.kind == WallKind::Tank)
        .map(|(i, w)| (i, span(&w.min_m, &w.max_m, d)))
        .collect();
    let solids: Vec<(usize, Span)> = scene
        .walls
        .iter()
        .enumerate()
        .filter(|(_, w)| matches!(w.kind, WallKind::Obstacle | WallKind::Piston))
        .map(|(i, w)| (i, span(&w.min_m, &w.max_m, d)))
        .collect();
    let inside = |b: &Span, o: &Span, axes: usize| (0..axes).all(|a| b.0[a] >= o.0[a] - tol && b.1[a] <= o.1[a] + tol);
    let blocks: Vec<Span> = scene.fluid_blocks.iter().map(|b| span(&b.min_m, &b.max_m, d)).collect();
    for (i, b) in blocks.iter().enumerate() {
        let key = format!("fluid_block[{i}]");
        let at = |m: String| scene.error_at(&key, format!("{key}: {m}"));
        if !tanks.is_empty() && !tanks.iter().any(|(_, t)| inside(b, t, d)) {
            let (k, t) = &tanks[0];
            return Err(at(format!(
                "the block {:?} … {:?} is not inside the tank wall[{k}] ({:?} … {:?}): water starts inside the tank's \
                 inner faces, not in or beyond its walls",
                b.0, b.1, t.0, t.1
            )));
        }
        if let Some(site) = &scene.site {
            let s = span(&site.min_m, &site.max_m, 3);
            let below = b.0[2] < s.0[2] - tol;
            if below || !inside(b, &s, 2) {
                return Err(at(format!(
                    "the block {:?} … {:?} reaches beyond the site box ({:?} … {:?}), where the site is solid",
                    b.0, b.1, s.0, s.1
                )));
            }
        }
        if let Some((k, o)) = solids.iter().find(|(_, o)| inside(b, o, d)) {
            return Err(at(format!(
                "the block lies inside wall[{k}] ({:?}, {:?} … {:?}): it would hold no water",
                scene.walls[*k].kind, o.0, o.1
            )));
        }
        for (j, c) in blocks[..i].iter().enumerate() {
            let overlap = (0..d).all(|a| b.1[a].min(c.1[a]) - b.0[a].max(c.0[a]) > tol);
            if overlap {
                return Err(at(format!(
                    "overlaps fluid_block[{j}]: the particles of both would sit on one another (twice the density)"
                )));
            }
        }
    }
    Ok(())
}

/// The box the scene's water can be in: its tanks' inner faces, its site box, its fluid
/// blocks, obstacles and polygons.
fn domain_box(scene: &Scene) -> Span {
    let d = scene.simulation.dimension;
    let mut lo = vec![f64::INFINITY; d];
    let mut hi = vec![f64::NEG_INFINITY; d];
    let mut add = |min: &[f64], max: &[f64]| {
        for a in 0..d {
            lo[a] = lo[a].min(min[a]);
            hi[a] = hi[a].max(max[a]);
        }
    };
    for b in &scene.fluid_blocks {
        add(&b.min_m, &b.max_m);
    }
    for w in &scene.walls {
        if w.kind == WallKind::Polygon {
            for v in &w.vertices_m {
                add(v, v);
            }
        } else {
            add(&w.min_m, &w.max_m);
        }
    }
    if let Some(s) = &scene.site {
        add(&s.min_m, &s.max_m);
    }
    (lo, hi)
}

/// Every gauge's position (or box) inside the domain box, on the axes it has.
pub fn gauges(scene: &Scene) -> Result<(), SceneError> {
    let (lo, hi) = domain_box(scene);
    let tol = 0.5 * scene.simulation.dx_m;
    for (i, g) in scene.gauges.iter().enumerate() {
        let name = &g.name;
        let outside = |x: &[f64]| x.iter().enumerate().any(|(a, v)| *v < lo[a] - tol || *v > hi[a] + tol);
        if !g.position_m.is_empty() && outside(&g.position_m) {
            return Err(scene.error_at(
                &format!("gauge[{i}].position_m"),
                format!(
                    "gauge `{name}` at {:?} is outside the domain {:?} … {:?} (tanks, site, fluid blocks and walls): \
                     it would never see water",
                    g.position_m,
                    &lo[..g.position_m.len()],
                    &hi[..g.position_m.len()]
                ),
            ));
        }
        if let (Some(min), Some(max)) = (&g.min_m, &g.max_m) {
            let misses = (0..min.len()).any(|a| max[a] < lo[a] - tol || min[a] > hi[a] + tol);
            if misses {
                let kind = g.kind.name();
                return Err(scene.error_at(
                    &format!("gauge[{i}].min_m"),
                    format!(
                        "gauge `{name}` ({kind}): its box {min:?} … {max:?} lies outside the domain {:?} … {:?}",
                        &lo[..min.len()],
                        &hi[..min.len()]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Every gauge's reference series read, with at least one point.
pub fn references(scene: &Scene) -> Result<(), SceneError> {
    let dir = scene.path.parent().unwrap_or(Path::new("."));
    for (i, g) in scene.gauges.iter().enumerate() {
        let Some(r) = &g.reference else { continue };
        let key = format!("gauge[{i}].reference");
        match crate::gauges::read_reference(dir, r) {
            Ok(series) if series.is_empty() => {
                return Err(scene.error_at(
                    &key,
                    format!("gauge `{}`: series `{}` of {} has no points", g.name, r.series, r.file.display()),
                ));
            }
            Ok(_) => {}
            Err(e) => return Err(scene.error_at(&key, format!("gauge `{}`: {e}", g.name))),
        }
    }
    Ok(())
}

/// The surface H_s of still water: a single fluid block filling a tank's horizontal extent,
/// no obstacle in it.
pub fn still_surface(scene: &Scene) -> Option<f64> {
    let d = scene.simulation.dimension;
    let [block]: &[FluidBlock; 1] = scene.fluid_blocks.as_slice().try_into().ok()?;
    let tol = 0.5 * scene.simulation.dx_m;
    let fills = |min: &[f64], max: &[f64]| {
        (0..d - 1).all(|k| (min[k] - block.min_m[k]).abs() < tol && (max[k] - block.max_m[k]).abs() < tol)
    };
    let filled = scene.walls.iter().any(|w| w.kind == WallKind::Tank && fills(&w.min_m, &w.max_m));
    let obstacles = scene.walls.iter().any(|w| w.kind == WallKind::Obstacle);
    (filled && !obstacles).then(|| block.surface_m.unwrap_or(block.max_m[d - 1]))
}

/// Still water, what `--error hydrostatic` measures against ρ0 g (H − z): a
/// [`still_surface`], nothing flowing in or out, no wall moving.
pub fn still_water(scene: &Scene) -> Result<(), String> {
    if !scene.inflows.is_empty() || !scene.outflows.is_empty() {
        return Err("the scene has inflows or outflows: it is not still water".into());
    }
    if let Some(i) = scene.walls.iter().position(|w| w.motion.is_some()) {
        return Err(format!("wall[{i}] moves: it is not still water"));
    }
    match still_surface(scene) {
        Some(_) => Ok(()),
        None => Err("it is not still water (one fluid block filling its tank's plan, no obstacle in it)".into()),
    }
}

/// Worker threads per rank: at least 1, at most [`THREADS_PER_CORE`] × the cores and
/// [`MAX_THREADS`].
pub fn threads(option: &str, n: Option<usize>) -> Result<(), CheckError> {
    let Some(n) = n else { return Ok(()) };
    let bound = (THREADS_PER_CORE * cores()).min(MAX_THREADS);
    if n == 0 {
        return Err(CheckError::new(option, "must be at least 1"));
    }
    if n > bound {
        return Err(CheckError::new(
            option,
            format!("{n} is more than {bound} ({THREADS_PER_CORE} per core of {}, at most {MAX_THREADS})", cores()),
        ));
    }
    Ok(())
}

/// The ranks a scene's `[parallel]` split asks for, in-process (under MPI the processes
/// are the ranks, and the run checks the split against their number).
pub fn split(scene: &Scene) -> Result<(), SceneError> {
    let Some(columns) = scene.parallel.and_then(|p| p.columns) else { return Ok(()) };
    let pieces = scene.parallel.map_or(1, |p| p.pieces_per_column);
    let n = columns.saturating_mul(pieces);
    if under_mpi() || n <= rank_bound() {
        return Ok(());
    }
    Err(scene.error_at(
        "parallel.columns",
        format!(
            "{columns} × {pieces} = {n} in-process ranks is more than {} ({THREADS_PER_CORE} per core of {}, at \
             least {MIN_RANK_BOUND}, at most {MAX_THREADS}); more ranks need more nodes (mpirun)",
            rank_bound(),
            cores()
        ),
    ))
}

fn under_mpi() -> bool {
    #[cfg(feature = "mpi")]
    {
        eisph_runtime::mpi::launched_by_mpi()
    }
    #[cfg(not(feature = "mpi"))]
    {
        false
    }
}

fn rank_bound() -> usize {
    (THREADS_PER_CORE * cores()).clamp(MIN_RANK_BOUND, MAX_THREADS)
}

/// In-process ranks (each at least one thread): at least 1, at most
/// [`THREADS_PER_CORE`] × the cores (16 on any machine) and [`MAX_THREADS`].
pub fn ranks(n: Option<usize>) -> Result<(), CheckError> {
    let Some(n) = n else { return Ok(()) };
    let bound = rank_bound();
    if n == 0 {
        return Err(CheckError::new("--ranks", "must be at least 1"));
    }
    if n > bound {
        return Err(CheckError::new(
            "--ranks",
            format!(
                "{n} in-process ranks is more than {bound} ({THREADS_PER_CORE} per core of {}, at least \
                 {MIN_RANK_BOUND}, at most {MAX_THREADS}); more ranks need more nodes (mpirun)",
                cores()
            ),
        ));
    }
    Ok(())
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A step count option: at least 1.
pub fn steps(option: &str, n: Option<u64>) -> Result<(), CheckError> {
    match n {
        Some(0) => Err(CheckError::new(option, "must be at least 1 step")),
        _ => Ok(()),
    }
}

/// `--pin` needs the `hwloc` feature.
pub fn pin(pin: bool) -> Result<(), CheckError> {
    if pin && !cfg!(feature = "hwloc") {
        return Err(CheckError::new(
            "--pin",
            "this eisph is built without thread pinning: build it with `cargo build --release --features hwloc`",
        ));
    }
    Ok(())
}

/// A file the run will write at its end: its folder exists and takes a new file (tried
/// with a temporary one, removed again), and the path is not a folder.
pub fn writable(option: &str, path: &Path) -> Result<(), CheckError> {
    if path.is_dir() {
        return Err(CheckError::new(option, format!("{} is a folder, not a file", path.display())));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(CheckError::new(
            option,
            format!("{}: the folder {} does not exist", path.display(), parent.display()),
        ));
    }
    let probe = parent.join(format!(".eisph-probe-{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => {
            Err(CheckError::new(option, format!("{}: cannot write in {}: {e}", path.display(), parent.display())))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn case(name: &str) -> Scene {
        let path = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("cases").join(name);
        Scene::load(&path).expect("case")
    }

    #[test]
    fn still_water_is_one_block_filling_a_tank() {
        assert_eq!(still_surface(&case("hydrostatic_2d.toml")), Some(0.9));
        assert_eq!(still_surface(&case("dam_break_2d.toml")), None);
        assert!(still_water(&case("hydrostatic_3d.toml")).is_ok());
        assert!(still_water(&case("piston_solitary_2d.toml")).is_err_and(|m| m.contains("moves")));
    }

    #[test]
    fn the_estimate_counts_box_walls_exactly() {
        // the shells of dam_break_2d's tank, as `eisph check` counts them site by site
        let scene = case("dam_break_2d.toml");
        let e = check::estimate(&scene);
        assert_eq!(e.fluid, 3200.0);
        assert_eq!(e.walls, 1338.0);
        assert!(e.bytes() > 4538.0 * 100.0);
    }

    #[test]
    fn the_memory_model_prices_the_layout_of_the_lists() {
        // peer_dam_break_3d: 211 B per particle counted in summary.json after 100 steps
        // (state 90, scratch 64, lists 58); the model prices every particle's list as a
        // fluid one's from the rest lattice
        let e = check::estimate(&case("peer_dam_break_3d.toml"));
        assert!((200..=230).contains(&e.bytes_per_particle), "{} B per particle", e.bytes_per_particle);
    }

    #[test]
    fn every_shipped_case_passes_with_the_machine_limits() {
        for name in ["dam_break_2d.toml", "hydrostatic_3d.toml", "piston_solitary_2d.toml", "site_flood_3d.toml"] {
            let limits = Limits { memory: Some((4.0 * GIB, "test".into())) };
            assert!(scene(&case(name), &limits, None).is_ok(), "{name}");
        }
    }

    #[test]
    fn a_tiny_bound_refuses_at_dx() {
        let limits = Limits { memory: Some((1024.0, "test".into())) };
        let e = memory(&case("dam_break_2d.toml"), &limits).unwrap_err();
        assert_eq!((e.key.as_str(), e.line), ("simulation.dx_m", 11));
    }

    #[test]
    fn threads_and_ranks_are_bounded_by_the_cores() {
        let bound = (THREADS_PER_CORE * cores()).min(MAX_THREADS);
        assert!(threads("--threads", Some(bound)).is_ok());
        assert!(threads("--threads", Some(bound + 1)).is_err());
        assert!(threads("--threads", Some(0)).is_err());
        assert!(ranks(Some(MIN_RANK_BOUND)).is_ok());
        assert!(ranks(Some(MAX_THREADS + 1)).is_err());
    }

    #[test]
    fn a_trace_path_is_tried_and_nothing_left() {
        let dir = std::env::temp_dir().join(format!("eisph-preflight-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(writable("--trace", &dir.join("t.json")).is_ok());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "the probe file is removed");
        assert!(writable("--trace", &dir.join("no/t.json")).is_err());
        assert!(writable("--trace", &dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
