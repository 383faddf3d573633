//! From a scene to a ready solver: parameters, particles with global ids, domain box.

use crate::scene::{InitialPressure, NegativePressure, PressureSolver, Scene, TimeStep, WallKind};
use eisph_physics::PressureModel;
use eisph_physics::geometry::{Aabb, Builder, GeometryError, wall_layers};
use eisph_physics::{Params, Particles, Solver, TimeStepPolicy, Vector};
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

/// Builds the particles of a scene: fluid blocks (minus obstacles), then walls, ids in
/// scene order.
pub fn particles<const D: usize>(scene: &Scene, params: &Params) -> Result<Particles<D>, SetupError> {
    let dx = params.dx;
    let layers = wall_layers(params.kernel(D).support(), dx);
    let mut b = Builder::<D>::new(dx, layers);
    let file = scene.path.display().to_string();
    let geometry = |what: String| {
        let file = file.clone();
        move |source| SetupError::Geometry { file, what, source }
    };
    let obstacles: Vec<Aabb<D>> =
        scene.walls.iter().filter(|w| w.kind == WallKind::Obstacle).map(|w| aabb(&w.min_m, &w.max_m)).collect();
    for (i, f) in scene.fluid_blocks.iter().enumerate() {
        b.fluid_block(&aabb(&f.min_m, &f.max_m), &obstacles).map_err(geometry(format!("fluid_block[{i}]")))?;
    }
    for (i, w) in scene.walls.iter().enumerate() {
        let bx = aabb(&w.min_m, &w.max_m);
        match w.kind {
            WallKind::Tank => b.tank(&bx),
            WallKind::Obstacle => b.obstacle(&bx, true),
        }
        .map_err(geometry(format!("wall[{i}]")))?;
    }
    Ok(b.finish())
}

/// The bounding box of the scene's particles, one kernel support wider on every side.
pub fn domain<const D: usize>(params: &Params, particles: &Particles<D>) -> Domain<D> {
    let margin = params.kernel(D).support();
    let mut lo = Vector([f64::INFINITY; D]);
    let mut hi = Vector([f64::NEG_INFINITY; D]);
    for x in &particles.pos {
        for k in 0..D {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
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
/// with its initial pressure, and the domain box.
#[derive(Clone, Debug)]
pub struct Setup<const D: usize> {
    pub params: Params,
    pub particles: Particles<D>,
    pub domain: Domain<D>,
}

/// The scene's parameters, particles with their initial pressure, and domain box.
pub fn build<const D: usize>(scene: &Scene) -> Result<Setup<D>, SetupError> {
    let params = params(scene);
    let mut particles = particles::<D>(scene, &params)?;
    initial_pressure(scene, &params, &mut particles);
    let domain = domain(&params, &particles);
    Ok(Setup { params, particles, domain })
}

/// A single-subdomain solver ready to step (tests and benchmarks; commands use
/// [`crate::driver::Run`]).
pub fn solver<const D: usize>(scene: &Scene) -> Result<(Solver<D>, Domain<D>), SetupError> {
    let s = build::<D>(scene)?;
    Ok((Solver::new(s.params, s.particles, Vector::ZERO, s.domain.lo, s.domain.hi), s.domain))
}
