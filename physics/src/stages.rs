//! The stages of one EISPH step (DESIGN §3, [A12], [O17]), each over one block of owned
//! particles, reading neighbours from the block's lists ([`BlockNeighbours::decode`], once
//! per particle and pass into a buffer the pass reuses).
//!
//! Notation: r_ij = x_i − x_j, ∇W_ij = ∇_i W(|r_ij|) = F(r) r_ij (F ≤ 0, see
//! [`crate::kernel`]), m_j = ρ0 dx^D for every particle, η² = 0.01 h². W, F and a_ij are
//! normalised on the rest lattice unless the scene turns it off ([`crate::lattice`]).
//!
//! ```text
//! 1. density        ⟨ρ_i⟩ = Σ_j m_j W_ij over all kinds; dummies take ρ0   [A12 eq. 9]
//! 2. predict        u*_i = u_i + Δt (⟨ν∇²u⟩_i + g),
//!                   ⟨ν∇²u⟩_i = Σ_j m_j (2ν/ρ0) (r_ij·∇W_ij)/(r_ij² + η²) (u_i − u_j)
//!                   (laminar Morris et al. 1997 form with ρ_j ≈ ρ0, so that it shares
//!                   the density pass); walls: u*_w = 0, a moving wall's velocity at the
//!                   end of the step (set by the solver), and a_w = (u*_w − u_w)/Δt
//! 3. source term    ⟨∇·u*⟩_i = (1/ρ_i) Σ_j m_j (u*_j − u*_i)·∇W_ij,
//!                   B_i = (ρ0/Δt) ⟨∇·u*⟩_i + α (ρ0 − ⟨ρ_i⟩)/Δt²                  [A12 eq. 5]
//! 4. pressure sweep a_ij = −2 m_j (r_ij·∇W_ij) / (ρ0 (r_ij² + η²)) > 0,
//!                   p_i ← (Σ_j a_ij p_j − B_i) / max(Σ_j a_ij, A0)  (Jacobi: p_j of the
//!                   previous sweep)                                           [O17 eqs. 3–6]
//!                   The max with A0, the Σ a_ij of a full neighbourhood, makes kernel
//!                   support missing above a free surface act as zero-pressure neighbours
//!                   (a Dirichlet p = 0 just outside the fluid, continuous in the particle
//!                   positions); A0 = 0 turns it off. Free surface: fluid with
//!                   ⟨ρ_i⟩/ρ0 < β gets p_i = 0; p < 0 clamped unless allowed.
//!    wall particles (the default, `WallPressure::Extrapolated`), from the fluid
//!                   neighbours f of the previous sweep:
//!                   p_w = Σ_f W_wf (p_f + ρ0 (g − a_w)·(x_w − x_f)) / Σ_f W_wf
//!                                                       [Adami et al. 2012, eq. 27]
//!                   (a_w = 0 for fixed walls); 0 when dry (no fluid neighbour). A fluid
//!                   row then takes its wall and dummy neighbours b as p̃_b = p_i +
//!                   ρ0 (g − a_b)·(x_b − x_i) — the Neumann condition ∂p/∂n = ρ0 (g − a_b)·n
//!                   this extrapolation stands for — implicitly in p_i (g here for short):
//!                   p_i ← (Σ_f a_if p_f + ρ0 Σ_b a_ib g·(x_b − x_i) − B_i)
//!                          / (max(Σ_j a_ij, A0) − Σ_b a_ib).
//!                   With `WallPressure::Solved` wall particles take a row of the
//!                   pressure equation like fluid [A12] and fluid rows read their p.
//!    dummies        p_d = p_w + ρ0 (g − a_d)·(x_d − x_w) of their wall particle w at the
//!                   previous sweep, 0 while p_w = 0 (a dry wall).
//! 5. correction     u_i = u*_i − Δt Σ_j m_j (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij,  x_i += Δt u_i.
//! ```
//!
//! Why walls are extrapolated: a wall particle solved in the pressure equation balances
//! the divergence of the fluid's velocity along its normal, not the pressure the fluid has
//! beside it. Where fluid turns or lifts off a wall — the foot of a wall under impact —
//! that drove wall pressures to half the fluid's or to zero, the pressure gradient pulled
//! fluid particles into the wall and 2–4 % of the fluid of every impact case left the
//! tank (cases/dam_break_2d_marrone: 73 of 3 200; the wall pressure sensors sat 0.14 ρgH
//! below De Courcy's). With the wall taking the fluid's pressure plus the hydrostatic
//! difference, the fluid's pressure equation meets the Neumann condition ∂p/∂n = ρ0 g·n
//! at walls, no particle passes and the sensor bias is 0.02 ρgH.
//!
//! One neighbour pass serves two stages where the data allow: density with predict (u*
//! needs no ⟨ρ⟩ of the neighbours once Morris uses ρ0), and the source term with the
//! first sweep (the sweep reads B_i of its own particle only). A step with K = 1 makes
//! three passes here: density + predict, source + sweep, correction. EISPH with
//! `passes = 2` (and no density-error diffusion, which reads the neighbours' ⟨ρ⟩ in the
//! source term) takes two ([`crate::fused`]: the viscous term moves to the correction, so
//! density, source term and first sweep share a pass).

use crate::density_error::DensityError;
use crate::kernel::Kernel;
use crate::neighbours::BlockNeighbours;
use crate::pairs::Pairs;
use crate::particles::Kind;
use crate::shifting::ShiftConstants;
use crate::vector::Vector;

/// How the pressure of wall particles is found by EISPH and ISPH (WCSPH has its own
/// dynamic boundary particles).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WallPressure {
    /// From the fluid neighbours with the hydrostatic term [Adami et al. 2012, eq. 27]:
    /// the wall pushes back with the pressure the fluid has there.
    #[default]
    Extrapolated,
    /// Solved in the pressure equation like fluid particles [A12]; under impact the walls
    /// lag the fluid and let particles through (kept for comparison with the seed method).
    Solved,
}

/// The form of the pressure gradient in the correction ([`crate::correction`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PressureGradient {
    /// −Σ m (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij: momentum-conserving.
    #[default]
    Symmetric,
    /// −M⁻¹ Σ V (p_j − p_i) ∇W_ij / ρ0: exact for a linear pressure.
    Corrected,
}

/// Constants every stage reads.
#[derive(Clone, Copy, Debug)]
pub struct Constants {
    /// The kernel, lattice-normalised when the scene asks for it.
    pub kernel: Kernel,
    /// m = ρ0 dx^D [kg] (per unit length in 2-D).
    pub mass: f64,
    pub rho0: f64,
    /// Kinematic viscosity ν [m²/s].
    pub nu: f64,
    /// η² = 0.01 h² [m²].
    pub eta2: f64,
    /// Scale of the Laplacian weights a_ij (1/λ of the rest lattice, or 1).
    pub lap_scale: f64,
    /// A0: Σ_j a_ij of a full neighbourhood, the floor of the sweep's denominator (0: off).
    pub a0: f64,
    /// Density-invariance relaxation α of the source term.
    pub alpha: f64,
    /// Free-surface threshold β on ⟨ρ⟩/ρ0.
    pub beta: f64,
    /// Keep negative pressures instead of clamping them to zero.
    pub allow_negative_pressure: bool,
    /// How wall particles get their pressure.
    pub wall_pressure: WallPressure,
    /// dx/2: how close a fluid centre may come to the wall particle layer (the wall face).
    pub wall_gap: f64,
    /// θ: the share of a fluid particle's velocity normal to a wall that the extrapolated
    /// wall pressure takes away per step ([`mirror_acceleration`]).
    pub wall_damping: f64,
    /// Particle shifting in the correction (none: off).
    pub shifting: Option<ShiftConstants>,
    /// The form of the pressure gradient in the correction.
    pub gradient: PressureGradient,
    /// δ of the density error's diffusion in the source term ([`source_sweep`]; 0: off).
    pub density_error_diffusion: f64,
    /// The two-pass step ([`crate::fused`], `passes = 2`): u* without the viscous term,
    /// which the correction adds (EISPH without density-error diffusion).
    pub viscosity_in_correction: bool,
    /// Some wall particles move ([`crate::solver::Solver::set_moving_walls`]): the wall
    /// guard then tells the bodies apart ([`crate::correction::pressure_acceleration`]).
    pub moving_walls: bool,
}

impl Constants {
    #[inline]
    pub fn free_surface(&self, rho: f64) -> bool {
        rho < self.beta * self.rho0
    }

    #[inline]
    pub(crate) fn clamp(&self, p: f64) -> f64 {
        if self.allow_negative_pressure { p } else { p.max(0.0) }
    }

    /// The Laplacian weight −2 m (r·∇W)/(ρ0 (r² + η²)) from r² and F(r).
    #[inline]
    pub(crate) fn laplacian_weight(&self, r2: f64, f: f64) -> f64 {
        -2.0 * self.mass * self.lap_scale * f * r2 / (self.rho0 * (r2 + self.eta2))
    }
}

/// Stage 1 alone: summation density of the block's particles (dummies: ρ0; their
/// truncated support says nothing about the fluid).
pub fn density<const D: usize>(c: &Constants, nb: &BlockNeighbours, kind: &[Kind], pos: &[Vector<D>], out: &mut [f64]) {
    let k = &c.kernel;
    let self_term = c.mass * k.w0();
    let mut list = Vec::new();
    for (li, i) in nb.range().enumerate() {
        if matches!(kind[i], Kind::Dummy | Kind::Inlet) {
            out[li] = c.rho0;
            continue;
        }
        let js = nb.decode(li, &mut list);
        if kind[i] == Kind::Wall && js.is_empty() {
            out[li] = c.rho0; // idle: no fluid near
            continue;
        }
        let xi = pos[i];
        let mut rho = self_term;
        for &j in js {
            rho += c.mass * k.w((xi - pos[j as usize]).norm()); // [A12 eq. 9]
        }
        out[li] = rho;
    }
}

/// Stages 1 and 2 in one pass: ⟨ρ⟩ and u* (viscosity and gravity; zero for walls and
/// dummies).
#[allow(clippy::too_many_arguments)]
pub fn density_predict<const D: usize>(
    c: &Constants,
    nb: &BlockNeighbours,
    kind: &[Kind],
    pos: &[Vector<D>],
    vel: &[Vector<D>],
    gravity: Vector<D>,
    dt: f64,
    (rho_out, vel_out): (&mut [f64], &mut [Vector<D>]),
) {
    let k = &c.kernel;
    let self_term = c.mass * k.w0();
    let (mut pairs, mut list) = (Pairs::default(), Vec::new());
    for (li, i) in nb.range().enumerate() {
        match kind[i] {
            Kind::Dummy => {
                rho_out[li] = c.rho0;
                vel_out[li] = Vector::ZERO;
            }
            Kind::Inlet => {
                // prescribed: ρ0 and the inflow's velocity
                rho_out[li] = c.rho0;
                vel_out[li] = vel[i];
            }
            Kind::Wall => {
                let mut rho = self_term;
                let js = nb.decode(li, &mut list);
                pairs.load(k, pos[i], js, pos, true);
                for &w in &pairs.w {
                    rho += c.mass * w; // [A12 eq. 9]
                }
                // an idle wall particle (no list: no fluid near) stays at rest density
                rho_out[li] = if js.is_empty() { c.rho0 } else { rho };
                vel_out[li] = Vector::ZERO;
            }
            Kind::Fluid => {
                let (xi, ui) = (pos[i], vel[i]);
                let mut rho = self_term;
                let mut visc = Vector::ZERO;
                let js = nb.decode(li, &mut list);
                pairs.load(k, xi, js, pos, true);
                pairs.weigh(|r2, f| c.nu * c.laplacian_weight(r2, f));
                for ((&j, &w), &nu_a) in js.iter().zip(&pairs.w).zip(&pairs.a) {
                    rho += c.mass * w; // [A12 eq. 9]
                    // Morris: m_j (2ν/ρ0) (r·∇W)/(r² + η²) (u_i − u_j) = −ν a_ij (u_i − u_j)
                    visc -= (ui - vel[j as usize]) * nu_a;
                }
                rho_out[li] = rho;
                vel_out[li] = ui + (visc + gravity) * dt;
            }
        }
    }
}

/// The pressure of dummy `i` from its wall particle's pressure of the previous sweep, with
/// `g` the gravity less the dummy's acceleration.
#[inline]
pub(crate) fn dummy_pressure<const D: usize>(
    c: &Constants,
    pos: &[Vector<D>],
    p: &[f64],
    w: usize,
    i: usize,
    g: Vector<D>,
) -> f64 {
    if p[w] != 0.0 { c.clamp(p[w] + c.rho0 * g.dot(pos[i] - pos[w])) } else { 0.0 }
}

/// The walls' velocities over a step: u_w at its start, u*_w at its end (zero for fixed
/// walls, whose terms below then keep their bits).
#[derive(Clone, Copy)]
pub struct WallMotion<'a, const D: usize> {
    pub vel: &'a [Vector<D>],
    pub vel_star: &'a [Vector<D>],
    pub dt: f64,
}

impl<const D: usize> WallMotion<'_, D> {
    /// a_w = (u*_w − u_w)/Δt of boundary particle `w`.
    #[inline]
    pub(crate) fn acc(&self, w: usize) -> Vector<D> {
        (self.vel_star[w] - self.vel[w]) * (1.0 / self.dt)
    }
}

/// The acceleration a fluid particle moving at `u_star` has against the wall whose
/// direction is `into_wall` (unit, or zero without boundary neighbours), in the boundary
/// condition of extrapolated walls: g + θ m ((u* − Δt g)·m)/Δt. The projection would remove
/// the whole normal velocity, ∂p/∂n = ρ0 u*·n/Δt, but at the particle, dx from the wall,
/// that over-constrains a flow that turns or lifts off there (Marrone: sensor bias
/// −0.25 ρgH with θ = 1); θ = 0 (Adami's hydrostatic condition alone) lets still water
/// ring at the walls (hydrostatic_2d at dx = 0.05, C = 0.053: pressure noise 5.5 % of
/// ρ0 g H, against 0.27 % with θ = 0.1).
#[inline]
pub fn mirror_acceleration<const D: usize>(
    c: &Constants,
    into_wall: Vector<D>,
    u_star: Vector<D>,
    g: Vector<D>,
    dt: f64,
) -> Vector<D> {
    let normal_speed = (u_star - g * dt).dot(into_wall);
    g + into_wall * (c.wall_damping * normal_speed / dt)
}

/// The pressure of wall particle `li` of the block extrapolated from its fluid neighbours'
/// pressures `p` (the previous sweep) [Adami et al. 2012, eq. 27], with each fluid
/// particle's [`mirror_acceleration`] towards the wall in the wall's frame (velocity u*_w,
/// gravity g − a_w); 0 when it has none.
///
/// The list's kernel is evaluated once ([`Pairs`]) for both the normal ([`wall_normal`]'s
/// sum, from the boundary neighbours) and the extrapolation (from the water neighbours).
#[allow(clippy::too_many_arguments)]
#[inline]
pub(crate) fn extrapolated_wall_pressure<const D: usize>(
    c: &Constants,
    (js, pairs): (&[u32], &mut Pairs<D>),
    iw: usize,
    kind: &[Kind],
    pos: &[Vector<D>],
    p: &[f64],
    m: &WallMotion<'_, D>,
    g: Vector<D>,
    dt: f64,
) -> f64 {
    let (xw, uw, g) = (pos[iw], m.vel_star[iw], g - m.acc(iw));
    pairs.load(&c.kernel, xw, js, pos, true);
    let boundary = js.iter().enumerate().filter(|&(_, &j)| !kind[j as usize].is_water());
    let into_wall = -away_from(boundary.map(|(n, _)| (pairs.r[n], pairs.f[n])));
    let (mut sum_w, mut sum_wp) = (0.0, 0.0);
    for (n, &j) in js.iter().enumerate() {
        let j = j as usize;
        if kind[j].is_water() {
            let (r, w) = (pairs.r[n], pairs.w[n]);
            let a = mirror_acceleration(c, into_wall, m.vel_star[j] - uw, g, dt);
            sum_w += w;
            sum_wp += w * (p[j] + c.rho0 * a.dot(r)); // [Adami 2012 eq. 27]
        }
    }
    if sum_w > 0.0 { c.clamp(sum_wp / sum_w) } else { 0.0 }
}

/// −Σ ∇W = −Σ F r over the given pairs (r, F), at unit length (zero stays zero): away from
/// those neighbours.
#[inline]
fn away_from<const D: usize>(pairs: impl Iterator<Item = (Vector<D>, f64)>) -> Vector<D> {
    let mut n = Vector::ZERO;
    for (r, f) in pairs {
        n -= r * f;
    }
    n * (1.0 / n.norm().max(f64::MIN_POSITIVE))
}

/// One Jacobi update from the neighbour sums [O17 eq. 6].
#[inline]
pub(crate) fn jacobi<const D: usize>(c: &Constants, sums: &RowSums<D>, source: f64, wet: bool) -> f64 {
    let denominator = sums.a.max(c.a0) - sums.mirror.a;
    if wet && denominator > 0.0 { c.clamp((sums.ap - source) / denominator) } else { 0.0 }
}

/// The neighbour sums of one row of the pressure equation.
#[derive(Clone, Copy)]
pub(crate) struct RowSums<const D: usize> {
    /// Σ_j a_ij over every neighbour (the ghost surface compares it with A0).
    pub(crate) a: f64,
    /// Σ_j a_ij p̃_j.
    pub(crate) ap: f64,
    /// The boundary neighbours that mirror particle i.
    pub(crate) mirror: MirrorSums<D>,
}

/// Sums over the boundary neighbours b that mirror particle i. With extrapolated walls a
/// fluid row sees a wall or dummy neighbour b as p̃_b = p_i + ρ0 a_i·(x_b − x_i), the
/// Neumann condition ∂p/∂n = ρ0 a_i·n that the extrapolation stands for, taken implicitly in
/// p_i (so a_ib moves to the left side); a_i, the particle's [`mirror_acceleration`] in the
/// frame of the walls (moving at u*_b, accelerating at a_b), is added by
/// [`RowSums::finish`].
///
/// Out of line: with one `add` for both kinds Σ a p stayed in memory, a store and a load
/// per pair on the source term's critical path.
#[derive(Clone, Copy)]
pub(crate) struct MirrorSums<const D: usize> {
    /// Σ_b a_ib, Σ_b a_ib (x_b − x_i), and Σ_b ∇W_ib (towards the wall).
    a: f64,
    offset: Vector<D>,
    towards_wall: Vector<D>,
    /// Σ_b a_ib u*_b and Σ_b a_ib a_b (the walls' motion).
    motion: [Vector<D>; 2],
}

impl<const D: usize> MirrorSums<D> {
    pub(crate) fn new() -> Self {
        let zero = Vector::ZERO;
        Self { a: 0.0, offset: zero, towards_wall: zero, motion: [zero; 2] }
    }

    /// Adds boundary neighbour b of row i: a_ib, r = x_i − x_b, F(|r|), u*_b and a_b.
    #[inline(never)]
    pub(crate) fn add(&mut self, a: f64, r: Vector<D>, f: f64, (u_b, a_b): (Vector<D>, Vector<D>)) {
        self.a += a;
        self.offset -= r * a;
        self.towards_wall += r * f;
        self.motion[0] += u_b * a;
        self.motion[1] += a_b * a;
    }
}

impl<const D: usize> RowSums<D> {
    /// Adds the mirrored neighbours' ρ0 a_i·Σ_b a_ib (x_b − x_i) for a particle at `u_star`.
    #[inline]
    pub(crate) fn finish(&mut self, c: &Constants, u_star: Vector<D>, g: Vector<D>, dt: f64) {
        let m = &self.mirror;
        if m.a > 0.0 {
            let n = m.towards_wall.norm();
            let into_wall = if n > 0.0 { m.towards_wall * (1.0 / n) } else { Vector::ZERO };
            let [u_b, a_b] = m.motion.map(|v| v * (1.0 / m.a));
            self.ap += c.rho0 * mirror_acceleration(c, into_wall, u_star - u_b, g - a_b, dt).dot(m.offset);
        }
    }
}

/// The source term from the divergence [A12 eq. 5].
#[inline]
pub(crate) fn source_of(c: &Constants, div: f64, rho: f64, dt: f64) -> f64 {
    source_with_error(c, div, rho, c.rho0 - rho, dt)
}

/// The source term with the density error ε = ρ0 − ⟨ρ⟩ given ([`DensityError`]).
#[inline]
fn source_with_error(c: &Constants, div: f64, rho: f64, error: f64, dt: f64) -> f64 {
    c.rho0 / dt * (div / rho) + c.alpha * error / (dt * dt)
}

/// The normal of wall particle `i` with neighbours `js`: away from its boundary neighbours
/// (−Σ_b ∇W_wb, unit length).
#[inline]
pub(crate) fn wall_normal<const D: usize>(
    c: &Constants,
    js: &[u32],
    i: usize,
    kind: &[Kind],
    pos: &[Vector<D>],
) -> Vector<D> {
    let xi = pos[i];
    let boundary = js.iter().map(|&j| j as usize).filter(|&j| !kind[j].is_water());
    away_from(boundary.map(|j| {
        let r = xi - pos[j];
        (r, c.kernel.f(r.norm()))
    }))
}

/// Stages 3 and 4 (first sweep) in one pass: B of fluid (and solved wall) particles, then
/// one Jacobi sweep from `p` into the second output; extrapolated walls take their
/// pressure from the fluid's `p`.
///
/// A solved wall is impermeable, not sticky, in the source term: a wall particle counts
/// only the component of its fluid neighbours' u* along the wall normal. With u*_w = 0 and
/// the full u*_j, fluid sliding along a wall reads as compression ahead of a surge front,
/// which lifts and slows the front (cases/dam_break_2d_marrone at H/dx = 40: x/H at
/// t√(g/H) = 2 was 3.5 % short, 1.9 % with the normal component).
#[allow(clippy::too_many_arguments)]
pub fn source_sweep<const D: usize>(
    c: &Constants,
    nb: &BlockNeighbours,
    kind: &[Kind],
    pos: &[Vector<D>],
    (vel, vel_star): (&[Vector<D>], &[Vector<D>]),
    rho: &[f64],
    p: &[f64],
    parent_index: &[u32],
    gravity: Vector<D>,
    dt: f64,
    outputs: (&mut [f64], &mut [f64]),
) {
    let inputs = (kind, pos, (vel, vel_star), rho, p, parent_index);
    // two loops, so that the shipped one (δ = 0) carries nothing of the diffusion
    if c.density_error_diffusion > 0.0 {
        source_sweep_rows::<D, true>(c, nb, inputs, gravity, dt, outputs);
    } else {
        source_sweep_rows::<D, false>(c, nb, inputs, gravity, dt, outputs);
    }
}

/// What [`source_sweep`] reads of the particles: kind, x, (u, u*), ⟨ρ⟩, p and the dummies'
/// parents.
type SourceInputs<'a, const D: usize> =
    (&'a [Kind], &'a [Vector<D>], (&'a [Vector<D>], &'a [Vector<D>]), &'a [f64], &'a [f64], &'a [u32]);

/// [`source_sweep`]'s rows, with the density error diffused if `DIFFUSE`.
#[inline(always)]
fn source_sweep_rows<const D: usize, const DIFFUSE: bool>(
    c: &Constants,
    nb: &BlockNeighbours,
    (kind, pos, (vel, vel_star), rho, p, parent_index): SourceInputs<'_, D>,
    gravity: Vector<D>,
    dt: f64,
    (source_out, p_out): (&mut [f64], &mut [f64]),
) {
    let k = &c.kernel;
    let mirror_walls = c.wall_pressure == WallPressure::Extrapolated;
    let m = WallMotion { vel, vel_star, dt };
    let (mut pairs, mut list) = (Pairs::default(), Vec::new());
    for (li, i) in nb.range().enumerate() {
        let xi = pos[i];
        let mut div = 0.0;
        let (mut a_sum, mut ap, mut mirror) = (0.0, 0.0, MirrorSums::new());
        let mut error = DensityError::new(c.rho0, c.beta, c.density_error_diffusion);
        let mut wet = false;
        match kind[i] {
            Kind::Dummy => {
                source_out[li] = 0.0;
                p_out[li] = dummy_pressure(c, pos, p, parent_index[i] as usize, i, gravity - m.acc(i));
                continue;
            }
            Kind::Inlet => {
                source_out[li] = 0.0;
                p_out[li] = p[i];
                continue;
            }
            Kind::Fluid => {
                let ui = vel_star[i];
                wet = true;
                let js = nb.decode(li, &mut list);
                pairs.load(k, xi, js, pos, false);
                pairs.weigh(|r2, f| c.laplacian_weight(r2, f));
                for (n, &j) in js.iter().enumerate() {
                    let j = j as usize;
                    let (r, f, a) = (pairs.r[n], pairs.f[n], pairs.a[n]);
                    div += c.mass * (vel_star[j] - ui).dot(r * f);
                    a_sum += a;
                    if mirror_walls && !kind[j].is_water() {
                        mirror.add(a, r, f, (vel_star[j], m.acc(j)));
                    } else {
                        ap += a * p[j];
                    }
                    if DIFFUSE && kind[j].is_water() {
                        error.add(a, rho[j]);
                    }
                }
            }
            Kind::Wall if c.wall_pressure == WallPressure::Extrapolated => {
                source_out[li] = 0.0;
                let js = nb.decode(li, &mut list);
                p_out[li] = extrapolated_wall_pressure(c, (js, &mut pairs), i, kind, pos, p, &m, gravity, dt);
                continue;
            }
            Kind::Wall => {
                let js = nb.decode(li, &mut list);
                let n = wall_normal(c, js, i, kind, pos);
                for &j in js {
                    let j = j as usize;
                    let r = xi - pos[j];
                    let r2 = r.norm2();
                    let f = k.f(r2.sqrt());
                    if kind[j].is_water() {
                        div += c.mass * vel_star[j].dot(n) * n.dot(r * f);
                        wet = true;
                    }
                    let a = c.laplacian_weight(r2, f);
                    a_sum += a;
                    ap += a * p[j];
                }
            }
        }
        // (a solved wall's row has no mirrored neighbours: `finish` adds nothing to it)
        let mut sums = RowSums { a: a_sum, ap, mirror };
        sums.finish(c, vel_star[i], gravity, dt);
        let b = if DIFFUSE && kind[i] == Kind::Fluid {
            source_with_error(c, div, rho[i], error.of(rho[i]), dt)
        } else {
            source_of(c, div, rho[i], dt)
        };
        source_out[li] = b;
        p_out[li] = if kind[i] == Kind::Fluid && c.free_surface(rho[i]) { 0.0 } else { jacobi(c, &sums, b, wet) };
    }
}

/// Stage 4, sweeps after the first: one Jacobi sweep from `p` into `out`.
#[allow(clippy::too_many_arguments)]
pub fn pressure_sweep<const D: usize>(
    c: &Constants,
    nb: &BlockNeighbours,
    kind: &[Kind],
    pos: &[Vector<D>],
    rho: &[f64],
    p: &[f64],
    (vel, vel_star, source): (&[Vector<D>], &[Vector<D>], &[f64]),
    parent_index: &[u32],
    gravity: Vector<D>,
    dt: f64,
    out: &mut [f64],
) {
    let k = &c.kernel;
    let mirror_walls = c.wall_pressure == WallPressure::Extrapolated;
    let m = WallMotion { vel, vel_star, dt };
    let (mut pairs, mut list) = (Pairs::default(), Vec::new());
    for (li, i) in nb.range().enumerate() {
        out[li] = match kind[i] {
            Kind::Dummy => dummy_pressure(c, pos, p, parent_index[i] as usize, i, gravity - m.acc(i)),
            Kind::Inlet => p[i],
            Kind::Fluid if c.free_surface(rho[i]) => 0.0,
            Kind::Wall if c.wall_pressure == WallPressure::Extrapolated => {
                let js = nb.decode(li, &mut list);
                extrapolated_wall_pressure(c, (js, &mut pairs), i, kind, pos, p, &m, gravity, dt)
            }
            _ => {
                let xi = pos[i];
                let (mut a_sum, mut ap, mut mirror) = (0.0, 0.0, MirrorSums::new());
                let fluid = kind[i] == Kind::Fluid;
                let mut wet = fluid;
                let js = nb.decode(li, &mut list);
                pairs.load(k, xi, js, pos, false);
                pairs.weigh(|r2, f| c.laplacian_weight(r2, f));
                for (n, &j) in js.iter().enumerate() {
                    let j = j as usize;
                    let a = pairs.a[n];
                    a_sum += a;
                    if fluid && mirror_walls && !kind[j].is_water() {
                        mirror.add(a, pairs.r[n], pairs.f[n], (vel_star[j], m.acc(j)));
                    } else {
                        ap += a * p[j];
                    }
                    wet |= kind[j].is_water();
                }
                let mut sums = RowSums { a: a_sum, ap, mirror };
                sums.finish(c, vel_star[i], gravity, dt);
                jacobi(c, &sums, source[i], wet)
            }
        };
    }
}

/// Constants of the weakly compressible reference solver.
#[derive(Clone, Copy, Debug)]
pub struct Wcsph {
    /// Numerical sound speed c0 [m/s].
    pub c0: f64,
    /// Tait exponent γ and stiffness B = c0² ρ0 / γ.
    pub gamma: f64,
    pub stiffness: f64,
    /// δ of the density diffusion.
    pub delta: f64,
    /// Monaghan artificial viscosity α.
    pub alpha_av: f64,
}

impl Wcsph {
    /// Tait: p = B ((ρ/ρ0)^γ − 1).
    #[inline]
    pub fn pressure(&self, c: &Constants, rho: f64) -> f64 {
        self.stiffness * ((rho / c.rho0).powf(self.gamma) - 1.0)
    }

    /// The inverse of [`Self::pressure`]: ρ = ρ0 (1 + p/B)^(1/γ).
    #[inline]
    pub fn density(&self, c: &Constants, p: f64) -> f64 {
        c.rho0 * (1.0 + p / self.stiffness).max(0.0).powf(1.0 / self.gamma)
    }
}

/// The kernel a scene's options ask for, with its rest-lattice constants.
pub fn kernel_and_lattice(
    raw: Kernel,
    dx: f64,
    dim: usize,
    normalise: bool,
) -> (Kernel, crate::lattice::LatticeConstants) {
    use crate::lattice::LatticeConstants;
    if normalise {
        let lc = LatticeConstants::measure_normalised(&raw, dx, dim);
        (raw.scaled(1.0 / lc.sigma, 1.0 / lc.kappa), lc)
    } else {
        (raw, LatticeConstants::unnormalised(&raw, dx, dim))
    }
}
