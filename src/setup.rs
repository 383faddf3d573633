//! From a scene to a ready solver: parameters, particles with global ids, domain box.

use crate::scene::{
    InitialPressure, NegativePressure, PressureSolver, Scene, SceneError, TimeStep, WallKind, WallsMode,
};
use eisph_geometry::Solid;
use eisph_geometry::building::Building;
use eisph_geometry::mesh::Mesh;
use eisph_geometry::terrain::{Terrain, TerrainError};
use eisph_physics::PressureModel;
use eisph_physics::boundary::{Growth, PolygonWalls, SiteWalls, WallSet, WallSource, dependency_reach};
use eisph_physics::geometry::{Aabb, BoxWalls, GeometryError, block_sites, wall_layers};
use eisph_physics::inflow::Inflow;
use eisph_physics::neighbours::CellGrid;
use eisph_physics::shifting::Shifting;
use eisph_physics::{Kind, Params, Particles, Solver, TimeStepPolicy, Vector};
use std::sync::Arc;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum SetupError {
    #[error("{file}: {what}")]
    Geometry {
        file: String,
        what: String,
        #[source]
        source: GeometryError,
    },
    /// Geometry that only the resolution or other files show wrong, located in the scene.
    #[error(transparent)]
    Scene(#[from] SceneError),
}

/// The solver parameters a scene asks for.
pub fn params(scene: &Scene) -> Params {
    let s = &scene.simulation;
    let p = &scene.pressure;
    Params {
        dx: s.dx_m,
        h_over_dx: s.h_over_dx,
        kernel: s.kernel,
        rho0: scene.fluid.density_kg_m3,
        nu: scene.fluid.viscosity_m2_s,
        gravity: scene.fluid.gravity_m_s2,
        gravity_ramp: scene.fluid.gravity_ramp_s,
        alpha: p.alpha,
        beta: p.beta,
        sweeps: p.sweeps,
        sweep_tolerance: p.sweep_tolerance,
        pressure: match p.solver {
            PressureSolver::Eisph => PressureModel::Eisph,
            PressureSolver::Isph => PressureModel::Isph { tolerance: p.tolerance, max_iterations: p.max_iterations },
            PressureSolver::Wcsph => PressureModel::Wcsph {
                sound_speed: p
                    .sound_speed_m_s
                    .unwrap_or_else(|| 10.0 * (2.0 * scene.fluid.gravity_m_s2 * fluid_height(scene)).sqrt()),
                gamma: 7.0,
                delta: p.density_diffusion,
                artificial_viscosity: p.artificial_viscosity,
                acoustic_cfl: p.acoustic_cfl,
            },
        },
        wall_pressure: p.wall,
        wall_damping: p.wall_damping,
        allow_negative_pressure: p.negative_pressure == NegativePressure::Allow,
        lattice_normalisation: p.lattice_normalisation,
        ghost_surface: p.ghost_surface,
        shifting: (p.shifting > 0.0).then_some(Shifting {
            coefficient: p.shifting,
            max_over_dx: p.shifting_max_over_dx,
            surface: p.shifting_surface,
        }),
        gradient: p.gradient,
        density_error_diffusion: p.density_error_diffusion,
        two_pass: p.passes == 2,
        time_step: match scene.time_step {
            TimeStep::Fixed { dt_s } => TimeStepPolicy::Fixed { dt: dt_s },
            TimeStep::Adaptive { cfl, viscous, force, max_s } => {
                TimeStepPolicy::Adaptive { cfl, viscous, force, dt_max: max_s }
            }
        },
    }
}

/// Height of the fluid: from the lowest bottom to the highest top of its blocks [m].
pub fn fluid_height(scene: &Scene) -> f64 {
    let d = scene.simulation.dimension;
    let lo = scene.fluid_blocks.iter().map(|b| b.min_m[d - 1]).fold(f64::INFINITY, f64::min);
    let hi = scene.fluid_blocks.iter().map(|b| b.max_m[d - 1]).fold(f64::NEG_INFINITY, f64::max);
    (hi - lo).max(0.0)
}

/// The box every particle of the scene starts in, walls included.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Domain<const D: usize> {
    pub lo: Vector<D>,
    pub hi: Vector<D>,
}

fn vector<const D: usize>(v: &[f64]) -> Vector<D> {
    Vector::from_slice(v).unwrap_or(Vector::ZERO)
}

fn aabb<const D: usize>(min: &[f64], max: &[f64]) -> Aabb<D> {
    Aabb { min: vector(min), max: vector(max) }
}

/// The scene's analytic site ([`SiteWalls`]) with its solids, checked against the
/// resolution: terrain heights from the ESRI grid (no NODATA under the site), buildings
/// (walls at least as thick as the boundary), closed meshes. Ids start at `base`.
pub fn site_walls(scene: &Scene, params: &Params, base: u64) -> Result<Option<SiteWalls>, SetupError> {
    let Some(site) = &scene.site else { return Ok(None) };
    let dx = params.dx;
    let layers = wall_layers(params.kernel(3).support(), dx);
    let err = |key: &str, m: String| SetupError::Scene(scene.error_at(key, m));
    let mut solids: Vec<Arc<dyn Solid>> = Vec::new();
    let (min, max) = ([site.min_m[0], site.min_m[1], site.min_m[2]], [site.max_m[0], site.max_m[1], site.max_m[2]]);
    if let Some(t) = &site.terrain {
        let file = scene.resolve(&t.file);
        let mut terrain = Terrain::load(&file).map_err(|e| match e {
            TerrainError::Io { .. } => err("site.terrain.file", e.to_string()),
            e => err("site.terrain.file", format!("{}: {e}", file.display())),
        })?;
        if let Some(o) = &t.offset_m {
            terrain = terrain.with_offset([o[0], o[1], o[2]]);
        }
        if let Some(gap) = terrain.first_gap([min[0], min[1]], [max[0], max[1]]) {
            return Err(err(
                "site.terrain.file",
                format!("{}: no ground height under the site (site.min_m–max_m): {gap}", file.display()),
            ));
        }
        solids.push(Arc::new(terrain));
    }
    // the kernel support a wall must cover: its boundary layers (to a nanometre, so that
    // 3 × 0.1 m is 0.3 m)
    let min_thickness = (layers as f64 * dx * 1e9).round() / 1e9;
    for (i, b) in site.buildings.iter().enumerate() {
        let building = Building::new(b, min_thickness).map_err(|e| {
            let message = e.to_string();
            // the element the message begins with (`opening[2]`, `wall_thickness_m`), if any
            let first = message.split([' ', ':']).next().unwrap_or("");
            let element = !first.is_empty() && first.chars().all(|c| c.is_ascii_alphanumeric() || "_[]".contains(c));
            let key = if element { format!("site.building[{i}].{first}") } else { format!("site.building[{i}]") };
            err(&key, format!("building[{i}]: {message}"))
        })?;
        solids.push(Arc::new(building));
    }
    for (i, m) in site.meshes.iter().enumerate() {
        let file = scene.resolve(&m.file);
        let key = format!("site.mesh[{i}].file");
        let mesh = Mesh::load(&file).map_err(|e| err(&key, e.to_string()))?;
        let o = m.offset_m.as_deref().unwrap_or(&[0.0; 3]);
        solids.push(Arc::new(mesh.transformed(m.scale, [o[0], o[1], o[2]])));
    }
    Ok(Some(SiteWalls::new(solids, dx, layers, min, max, base)))
}

/// The scene's boundary particles as rules ([`WallSet`]): box walls in scene order, then
/// the site; ids from `base` on, as if every one were made.
pub fn wall_set<const D: usize>(scene: &Scene, params: &Params, base: u64) -> Result<WallSet<D>, SetupError> {
    let dx = params.dx;
    let layers = wall_layers(params.kernel(D).support(), dx);
    let file = scene.path.display().to_string();
    let mut next = base;
    let mut set = WallSet::default();
    for (i, w) in scene.walls.iter().enumerate() {
        if w.kind == WallKind::Polygon {
            let walls = polygon_walls(scene, w, dx, layers, next);
            next = walls.end_id();
            set.sources.push(WallSource::Polygon(Arc::new(walls)));
            continue;
        }
        let bx = aabb(&w.min_m, &w.max_m);
        let walls = match w.kind {
            WallKind::Tank => BoxWalls::tank(&bx, dx, layers, next),
            WallKind::Obstacle | WallKind::Polygon | WallKind::Piston => {
                BoxWalls::obstacle(&bx, true, dx, layers, next)
            }
        }
        .map_err(|source| SetupError::Geometry { file: file.clone(), what: format!("wall[{i}]"), source })?;
        next = walls.end_id();
        match w.motion {
            Some(motion) => {
                // the dummies behind the face the water sees take its pressure: as many
                // layers again behind them before the back face's own
                let n = bx.lattice_dims(dx).map_or(0, |n| n[0]);
                if n < 2 * layers as i64 {
                    return Err(SetupError::Scene(scene.error_at(
                        &format!("wall[{i}].max_m"),
                        format!(
                            "wall[{i}]: a piston {n} particle(s) thick along x at dx = {dx} m; it needs {} (twice the boundary thickness)",
                            2 * layers
                        ),
                    )));
                }
                set.sources.push(WallSource::Piston(walls, motion.piston(params.gravity)));
            }
            None => set.sources.push(WallSource::Box(walls)),
        }
    }
    if let Some(site) = site_walls(scene, params, next)? {
        set.sources.push(WallSource::Site(Arc::new(site)));
    }
    Ok(set)
}

/// A polygon wall on the lattice of the scene's tank (its inner faces are the open
/// region's), or on x = (k + ½) dx without one.
pub fn polygon_walls(scene: &Scene, w: &crate::scene::Wall, dx: f64, layers: usize, base: u64) -> PolygonWalls {
    let tank = scene.walls.iter().find(|t| t.kind == WallKind::Tank);
    let origin = tank.map_or([0.0, 0.0], |t| [t.min_m[0], t.min_m[1]]);
    let world = tank.map(|t| ([t.min_m[0], t.min_m[1]], [t.max_m[0], t.max_m[1]]));
    let vertices = w.vertices_m.iter().map(|c| [c[0], c[1]]).collect();
    PolygonWalls::new(vertices, dx, layers, origin, world, base)
}

/// The fluid particles of a scene: fluid blocks minus obstacles and minus the sites under
/// the terrain (water fills the ground's hollows); a block reaching into a building, a
/// mesh or beside the site is an error.
pub fn fluid<const D: usize>(scene: &Scene, params: &Params, walls: &WallSet<D>) -> Result<Particles<D>, SetupError> {
    let mut ps = Particles::default();
    fluid_sites(scene, params, walls, |id, x| {
        ps.push(eisph_physics::Particle {
            id,
            kind: Kind::Fluid,
            pos: x,
            vel: Vector::ZERO,
            rho: 0.0,
            p: 0.0,
            parent: id,
        })
    })?;
    Ok(ps)
}

/// Visits the fluid sites of the scene ([`fluid`]) with their ids, in id order, without
/// storing them (`eisph check` counts scenes too large to build).
pub fn fluid_sites<const D: usize>(
    scene: &Scene,
    params: &Params,
    walls: &WallSet<D>,
    mut visit: impl FnMut(u64, Vector<D>),
) -> Result<(), SetupError> {
    let dx = params.dx;
    let file = scene.path.display().to_string();
    let obstacles: Vec<Aabb<D>> = scene
        .walls
        .iter()
        .filter(|w| matches!(w.kind, WallKind::Obstacle | WallKind::Piston))
        .map(|w| aabb(&w.min_m, &w.max_m))
        .collect();
    let polygons: Vec<&PolygonWalls> = walls
        .sources
        .iter()
        .filter_map(|s| match s {
            WallSource::Polygon(p) => Some(&**p),
            _ => None,
        })
        .collect();
    let site = walls.site();
    let names = site_solid_keys(scene);
    let terrain = scene.site.as_ref().is_some_and(|s| s.terrain.is_some());
    let mut base = 0u64;
    for (i, f) in scene.fluid_blocks.iter().enumerate() {
        let mut wrong: Option<(Vector<D>, usize)> = None;
        let mut scratch = Vec::new();
        let mut made = 0u64;
        let bx = aabb::<D>(&f.min_m, &f.max_m);
        let sites = block_sites(&bx, dx, |li, x| {
            if obstacles.iter().any(|e| e.contains(x)) || polygons.iter().any(|p| p.contains([x[0], x[D - 1]])) {
                return;
            }
            if let Some(site) = site {
                match site.solid_at([x[0], x[1], x[D - 1]], &mut scratch) {
                    None => {}
                    Some(0) if terrain => return,
                    Some(k) => {
                        wrong.get_or_insert((x, k));
                        return;
                    }
                }
            }
            made += 1;
            visit(base + li, x);
        })
        .map_err(|source| SetupError::Geometry {
            file: file.clone(),
            what: format!("fluid_block[{i}]"),
            source,
        })?;
        if let Some((x, k)) = wrong {
            let what = names
                .get(k)
                .map_or("beside or below the site box (site.min_m–max_m)".to_string(), |n| format!("inside {n}"));
            return Err(SetupError::Scene(scene.error_at(
                &format!("fluid_block[{i}]"),
                format!(
                    "fluid_block[{i}] puts water {what}, at ({:.3}, {:.3}, {:.3}) m: water starts in open space only",
                    x[0],
                    x[1],
                    x[D - 1]
                ),
            )));
        }
        if made == 0 {
            return Err(SetupError::Scene(scene.error_at(
                &format!("fluid_block[{i}]"),
                format!("fluid_block[{i}] holds no water: every site of it lies inside a wall, obstacle or solid"),
            )));
        }
        base += sites;
    }
    Ok(())
}

/// The scene keys of the site's solids, in [`site_walls`]' order.
fn site_solid_keys(scene: &Scene) -> Vec<String> {
    let Some(site) = &scene.site else { return Vec::new() };
    let mut keys = Vec::new();
    if site.terrain.is_some() {
        keys.push("the terrain (site.terrain)".to_string());
    }
    for (i, b) in site.buildings.iter().enumerate() {
        let name = b.name.as_deref().map(|n| format!(" `{n}`")).unwrap_or_default();
        keys.push(format!("building{name} (site.building[{i}])"));
    }
    for i in 0..site.meshes.len() {
        keys.push(format!("the mesh site.mesh[{i}]"));
    }
    keys
}

/// The box every particle of the scene can be in: the fluid's sites and every site the
/// walls can make, one kernel support wider on every side.
pub fn domain<const D: usize>(params: &Params, fluid: &Particles<D>, walls: &WallSet<D>) -> Domain<D> {
    let margin = params.kernel(D).support();
    let mut lo = Vector([f64::INFINITY; D]);
    let mut hi = Vector([f64::NEG_INFINITY; D]);
    for x in &fluid.pos {
        for k in 0..D {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    if let Some((a, b)) = walls.site_extremes() {
        for k in 0..D {
            lo[k] = lo[k].min(a[k]);
            hi[k] = hi[k].max(b[k]);
        }
    }
    for k in 0..D {
        lo[k] -= margin;
        hi[k] += margin;
    }
    Domain { lo, hi }
}

/// Sets the initial pressure the scene asks for: ρ0 g (surface − z) below each fluid
/// block's surface with the gravity of t = 0, or zero.
pub fn initial_pressure<const D: usize>(scene: &Scene, params: &Params, ps: &mut Particles<D>) {
    if scene.simulation.initial_pressure != InitialPressure::Hydrostatic {
        return;
    }
    let g = params.gravity_at(0.0);
    let blocks: Vec<(Aabb<D>, f64)> =
        scene.fluid_blocks.iter().map(|f| (aabb(&f.min_m, &f.max_m), f.surface_m.unwrap_or(f.max_m[D - 1]))).collect();
    for i in 0..ps.len() {
        if ps.kind[i] != eisph_physics::Kind::Fluid {
            continue;
        }
        let x = ps.pos[i];
        if let Some((_, top)) = blocks.iter().find(|(b, _)| b.contains(x)) {
            ps.p[i] = params.rho0 * g * (top - x.z()).max(0.0);
        }
    }
}

/// What a run starts from, built once from a scene: the solver parameters, every particle
/// made at the start with its initial pressure, the rules of all boundary particles, and
/// the domain box.
#[derive(Clone, Debug)]
pub struct Setup<const D: usize> {
    pub params: Params,
    pub particles: Particles<D>,
    pub walls: WallSet<D>,
    /// Lazy walls: the tiles made so far (the start: those the water needs).
    pub growth: Option<Growth>,
    pub domain: Domain<D>,
    /// Inlets and sinks; the inlets' initial buffers are among `particles`.
    pub inflow: Inflow<D>,
}

impl<const D: usize> Setup<D> {
    /// The global cell grid every rank cuts and every tile is a column of.
    pub fn grid(&self) -> CellGrid<D> {
        CellGrid::covering(Vector::ZERO, self.params.kernel(D).support(), self.domain.lo, self.domain.hi)
    }

    /// [`wall_reach`] of this setup.
    pub fn wall_reach(&self, travel: f64) -> f64 {
        wall_reach::<D>(&self.params, travel)
    }
}

/// Tiles lazy walls are made ahead of the reach the fluid needs, so that an advancing
/// front rebuilds the halo and lists once every few tiles of travel, not at every step.
pub const WALL_TILES_AHEAD: usize = 2;

/// The distance from fluid within which lazy walls are made: what the fluid can read
/// ([`dependency_reach`]) plus `travel`.
pub fn wall_reach<const D: usize>(params: &Params, travel: f64) -> f64 {
    let support = params.kernel(D).support();
    dependency_reach(support, params.dx, wall_layers(support, params.dx), D) + travel
}

/// The scene's parameters, particles with their initial pressure, wall rules and domain
/// box. Lazy walls: only the tiles within reach of the water are made.
pub fn build<const D: usize>(scene: &Scene) -> Result<Setup<D>, SetupError> {
    let params = params(scene);
    let n_fluid_ids: u64 = fluid_ids::<D>(scene, &params);
    let walls = wall_set::<D>(scene, &params, n_fluid_ids)?;
    let mut particles = fluid::<D>(scene, &params, &walls)?;
    let inflow = crate::inflow::build::<D>(scene, &params)?;
    for inlet in &inflow.inlets {
        inlet.initial(params.rho0, params.gravity_at(0.0), &mut particles);
    }
    let domain = domain(&params, &particles, &walls);
    let mut setup = Setup { params, particles: Particles::default(), walls, growth: None, domain, inflow };
    let grid = setup.grid();
    match scene.simulation.walls {
        WallsMode::Eager => setup.walls.generate_all(&grid, &mut particles),
        WallsMode::Lazy => {
            let mut growth = Growth::new(&grid, setup.walls.bounds());
            let reach = setup.wall_reach(setup.params.dx);
            let wet = growth.wet_bits(&grid, particles.pos.iter().copied());
            let ahead = WALL_TILES_AHEAD as f64 * grid.edge();
            let tiles = growth.grow(&grid, &wet, reach, ahead);
            setup.walls.generate_tiles(&grid, &tiles, &mut particles);
            setup.walls.generate_moving(&mut particles);
            setup.growth = Some(growth);
        }
    }
    initial_pressure(scene, &setup.params, &mut particles);
    setup.particles = particles;
    Ok(setup)
}

/// Ids the fluid blocks take (a lattice index per site of each block, in scene order).
pub fn fluid_ids<const D: usize>(scene: &Scene, params: &Params) -> u64 {
    let sites = |f: &crate::scene::FluidBlock| {
        aabb::<D>(&f.min_m, &f.max_m).lattice_dims(params.dx).map_or(0, |n| n.iter().map(|&c| c as u64).product())
    };
    scene.fluid_blocks.iter().map(sites).sum()
}

/// A single-subdomain solver ready to step (tests and benchmarks; commands use
/// [`crate::driver::Run`]).
pub fn solver<const D: usize>(scene: &Scene) -> Result<(Solver<D>, Domain<D>), SetupError> {
    let s = build::<D>(scene)?;
    let mut solver = Solver::new(s.params, s.particles, Vector::ZERO, s.domain.lo, s.domain.hi);
    solver.set_inflow(s.inflow);
    solver.set_moving_walls(s.walls.moving());
    Ok((solver, s.domain))
}
