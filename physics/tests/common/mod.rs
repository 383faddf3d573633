//! Helpers of the stage tests: full lattices without walls, the parameters of a test run,
//! and loops over the neighbour lists a solver built.

use eisph_physics::neighbours::BlockNeighbours;
use eisph_physics::stages::Constants;
use eisph_physics::{KernelKind, Kind, Params, Particle, Particles, Solver, TimeStepPolicy, Vector};

/// Reference density ρ0 [kg/m³].
pub const RHO0: f64 = 1000.0;
/// Particle spacing of the rest lattice [m] (the mass m = ρ0 dx^D comes from it).
pub const DX: f64 = 0.02;
/// Gravity magnitude [m/s²].
pub const G: f64 = 9.81;
/// Both kernels and the smoothing lengths the scenes use.
pub const KERNELS: [KernelKind; 2] = [KernelKind::WendlandC2, KernelKind::CubicSpline];
pub const H_OVER_DX: [f64; 3] = [1.3, 1.4, 2.0];

/// Parameters of a test run: no gravity, no relaxation, one sweep, clamped pressure, no
/// ghost free surface; tests switch on what they exercise.
pub fn params(kernel: KernelKind, h_over_dx: f64, normalise: bool) -> Params {
    Params {
        dx: DX,
        h_over_dx,
        kernel,
        rho0: RHO0,
        nu: 1e-6,
        gravity: 0.0,
        gravity_ramp: 0.0,
        alpha: 0.0,
        beta: 0.97,
        sweeps: 1,
        sweep_tolerance: None,
        pressure: eisph_physics::PressureModel::Eisph,
        wall_pressure: eisph_physics::WallPressure::Extrapolated,
        wall_damping: 0.1,
        allow_negative_pressure: false,
        lattice_normalisation: normalise,
        ghost_surface: false,
        shifting: None,
        gradient: Default::default(),
        density_error_diffusion: 0.0,
        two_pass: false,
        time_step: TimeStepPolicy::Fixed { dt: 5e-4 },
    }
}

/// A square/cubic block of `n`^D fluid particles at rest at x = (k + ½) `spacing`, ids the
/// lattice index.
pub fn lattice<const D: usize>(n: usize, spacing: f64) -> Particles<D> {
    let mut ps = Particles::default();
    let total = n.pow(D as u32);
    for id in 0..total {
        let mut rest = id;
        let mut pos = Vector::ZERO;
        for k in (0..D).rev() {
            pos[k] = ((rest % n) as f64 + 0.5) * spacing;
            rest /= n;
        }
        ps.push(Particle {
            id: id as u64,
            kind: Kind::Fluid,
            pos,
            vel: Vector::ZERO,
            rho: 0.0,
            p: 0.0,
            parent: id as u64,
        });
    }
    ps
}

/// A full lattice block and the set of its particles far from the block's faces.
pub struct Block<const D: usize> {
    pub solver: Solver<D>,
    /// Edge of the block [m]: particles fill [0, extent]^D.
    pub extent: f64,
    /// `interior[i]`: stored particle `i` is at least `margin` from every face.
    pub interior: Vec<bool>,
}

impl<const D: usize> Block<D> {
    /// A block of spacing `spacing` with at least `inner` interior sites per axis, where
    /// interior means farther than r_c + spacing from every face, so that every lattice
    /// site within r_c of an interior particle exists.
    pub fn new(params: Params, spacing: f64, inner: usize) -> Self {
        let support = params.kernel(D).support();
        let margin = support + spacing;
        let n = 2 * (margin / spacing).ceil() as usize + inner;
        let extent = n as f64 * spacing;
        let ps = lattice::<D>(n, spacing);
        let pad = Vector([support; D]);
        let solver = Solver::new(params, ps, Vector::ZERO, Vector::ZERO - pad, Vector([extent; D]) + pad);
        let mut b = Self { solver, extent, interior: Vec::new() };
        b.mark_interior(margin);
        b
    }

    /// Recomputes `interior` for the current storage order.
    pub fn mark_interior(&mut self, margin: f64) {
        let ext = self.extent;
        self.interior =
            self.solver.particles().pos.iter().map(|x| x.0.iter().all(|&c| c >= margin && c <= ext - margin)).collect();
    }
}

/// Calls `f(i, neighbours of i)` for every owned particle `i` of the blocks.
pub fn for_each_list(blocks: &[BlockNeighbours], mut f: impl FnMut(usize, &[u32])) {
    let mut list = Vec::new();
    for b in blocks {
        for (li, i) in b.range().enumerate() {
            f(i, b.decode(li, &mut list));
        }
    }
}

/// Runs one stage function over every block into a fresh array of `n` values.
pub fn run_stage<T: Clone>(
    blocks: &[BlockNeighbours],
    n: usize,
    init: T,
    f: impl Fn(&BlockNeighbours, &mut [T]),
) -> Vec<T> {
    let mut out = vec![init; n];
    for b in blocks {
        f(b, &mut out[b.range()]);
    }
    out
}

/// Σ_j a_ij of particle `i` from its neighbour list, with
/// a_ij = −2 m (r_ij·∇W_ij) / (ρ0 (r_ij² + η²)) (DESIGN §3 step 4, times the lattice
/// Laplacian scale), written out here independently of the stage code.
pub fn sum_a<const D: usize>(c: &Constants, pos: &[Vector<D>], i: usize, nbrs: &[u32]) -> f64 {
    nbrs.iter()
        .map(|&j| {
            let r = pos[i] - pos[j as usize];
            let r2 = r.norm2();
            let grad = r * c.kernel.f(r2.sqrt()); // ∇_i W_ij
            -2.0 * c.mass * c.lap_scale * r.dot(grad) / (c.rho0 * (r2 + c.eta2))
        })
        .sum()
}

/// Particle state sorted by id, as bit patterns: (id, position, velocity, pressure).
pub type State = Vec<(u64, Vec<u64>, Vec<u64>, u64)>;

pub fn state_by_id<const D: usize>(ps: &Particles<D>) -> State {
    let mut s: State = (0..ps.len())
        .map(|i| {
            (
                ps.id[i],
                ps.pos[i].0.iter().map(|c| c.to_bits()).collect(),
                ps.vel[i].0.iter().map(|c| c.to_bits()).collect(),
                ps.p[i].to_bits(),
            )
        })
        .collect();
    s.sort_by_key(|e| e.0);
    s
}
