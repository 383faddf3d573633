//! Particle shifting: fluid particles move a little across the streamlines, from where
//! they crowd to where they are sparse, so that the particle distribution stays close to
//! a lattice (Xu et al. 2009; Lind et al. 2012, J. Comput. Phys. 231, 1499; free-surface
//! treatment after Khayyer et al. 2017, Appl. Ocean Res. 62, 106).
//!
//! ```text
//! ∇C_i  = Σ_j (m/ρ_j) ∇W_ij     (all kinds: walls and dummies fill the support as fluid)
//! δr_i  = −D_i ∇C_i,  D_i = A h |u_i| Δt                           [Lind et al. 2012]
//! ∇·r_i = −Σ_j V F_ij r_ij²       (D on a full rest lattice, less where the support is cut)
//! surface row  (∇·r_i < 0.85 of the lattice's, or ⟨ρ_i⟩ < 0.95 ρ0):  δr_i = 0
//! surface zone (∇·r_i < 0.98 of it, or a water neighbour's ⟨ρ⟩ < 0.95 ρ0):
//!              δr_i = −D_i (I − n_i ⊗ n_i) ∇C_i,  n_i = ∇ρ_i/|∇ρ_i|,
//!              ∇ρ_i = Σ_water j V (⟨ρ_j⟩ − ⟨ρ_i⟩) ∇W_ij
//! surface row with the spacing shift B > 0 (`shifting_surface`; B = 0: δr_i = 0 there):
//!              δr_i = ½ B K D_i P_i (I − s_i ⊗ s_i) Σ_j∈R_i (dx − r_ij) r_ij/r_ij,
//!              s_i = −∇C_i/|∇C_i| (outward),
//!              R_i: fluid j with r_ij < dx and |r_ij·s_i| < dx/2 (the row's close pairs),
//!              K: ∇C = K ε for a particle displaced by ε on the rest lattice (0.48/dx²
//!              for Wendland C2, h = 1.4 dx), so B = 1 is the interior's rate D K,
//!              P_i: takes away the component along b_i = Σ_wall,dummy F r_ib (towards
//!              the walls) when the push has one
//! |δr_i| ≤ s_max dx
//! ```
//!
//! Why the surface row has its own shift (cases/dam_break_2d_marrone, H/dx = 40, A = 20;
//! `benches/particle_order.py --where`): of the 6.9 % of the fluid crowded in the worst
//! snapshot, 5.3 % sat within a row of the free surface, 0.6 % in splash, 0.9 % inside;
//! the crowded pairs lay along the surface (median |cos| of pair and normal 0.0–0.2 mid-run)
//! and hardly approached (median relative normal speed ≈ 0). Surface particles have p = 0:
//! where the surface contracts nothing holds them apart along it, and their ∇C, dominated
//! by the cut-off support, is no measure of disorder. So only the row's close pairs push,
//! each by its deficit dx − r: a row at the lattice spacing, the tip of a jet and the row
//! beneath (|r·s| ≈ dx, the interior shift's) give nothing. B = 1 left 0.38 % crowded
//! (0.27 % at H/dx = 80, 0.19 % on dam_break_2d) with the mean ⟨ρ⟩ within 0.986–1.017 ρ0;
//! B = 0.5 0.38 %; B = 2 overshoots (two close neighbours, 2 D K > 1) and packed the fluid
//! by 13 %. The normal from ∇⟨ρ⟩ (0.38 % but ⟨ρ⟩ down to 0.96 ρ0; 0.94 % at B = 0.5) or from
//! ∇C without the neighbours closer than 0.9 dx (0.9 %, the fluid expanded by 7 %) did worse
//! than ∇C itself, though a crowding neighbour tilts it. Without P_i the push (tangential,
//! or for splash in full) put a fluid particle through the floor at the front's tip: δr
//! bypasses the wall guard, which limits u. Left out of the walls' supports altogether
//! (0.66 %) or parting pairs to 0.75 dx only, the sensors did no better. It is off by
//! default: every form measured raised the Marrone case's De Courcy sensor RMS over
//! 2.5 ≤ t√(g/H) ≤ 7 (B = 1, means of nine θ draws: P1 0.149 → 0.179 ρgH, P2 0.129 →
//! 0.160; B = 0.5, one draw: P1's first peak 3.00 against 2.30), and on
//! dam_break_2d it moved the front's lead (a/10: 0.085 → 0.12; error 0.033 → 0.045).
//!
//! Why the surface is treated so (each measured on cases/dam_break_2d_marrone, README
//! "Particle shifting"): ∇C at the surface row is dominated by the cut-off support and
//! points into the fluid; the plain shift lifts those particles off the surface, and even
//! a tangential one with a normal a few degrees off keeps a share of that large ∇C along
//! the true normal — the fluid expanded by 5 %. Beneath the surface row ∇C is the
//! disorder to remove; its normal part would still push mass towards the surface (the
//! rows there have a support cut at its far end), hence the tangential shift within a
//! support of it. The normal is not ∇C itself — its projection would vanish — but the
//! gradient of the summation density, which falls smoothly over a kernel width towards the
//! surface. ∇·r sees a cut-off support two rows down where ⟨ρ⟩, dominated by the near
//! neighbours, does not. Volumes m/ρ_j make ∇C vanish on a smoothly compressed lattice
//! (the hydrostatic stratification of a one-sweep run) instead of driving mass upwards.
//!
//! The shift is computed in the correction pass from the positions the step's lists were
//! built on and added to Δt u; velocity and pressure are not re-interpolated to the new
//! position (u += δr·∇u went unstable). It needs nothing of the neighbours that the step
//! has not exchanged already (positions, ⟨ρ⟩), so it costs no pass and no message, and
//! every decomposition shifts every particle by the same bits.

use crate::kernel::Kernel;
use crate::particles::Kind;
use crate::vector::Vector;
use serde::{Deserialize, Serialize};

/// A scene's shifting options.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shifting {
    /// A of D = A h |u| Δt (Lind et al. 2012 use 1–6).
    pub coefficient: f64,
    /// The largest shift of one step over dx.
    pub max_over_dx: f64,
    /// B of the surface row's spacing shift (0: the surface row stays): the share of the
    /// interior's restoring rate D K with which surface-row pairs closer than dx part along
    /// the surface.
    #[serde(default)]
    pub surface: f64,
}

/// What the correction stage needs of [`Shifting`], in lengths of the run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShiftConstants {
    /// A h [m].
    pub coefficient_h: f64,
    /// s_max dx [m].
    pub max_step: f64,
    /// V_j = dx^D [m^D].
    pub volume: f64,
    /// [`SURFACE_ZONE`] times ∇·r of a full rest lattice: below it a particle's support
    /// is cut off by the free surface.
    pub zone_spread: f64,
    /// ρ0 [kg/m^D].
    pub rho0: f64,
    /// [`SURFACE_DENSITY`] ρ0: below it a particle is in the surface row.
    pub surface_rho: f64,
    /// ½ B K: K the restoring stiffness of ∇C on the rest lattice (∇C = K ε for a
    /// particle displaced by ε) [1/m²]; 0: the surface row stays.
    pub row_stiffness: f64,
    /// dx [m]: the spacing the surface row is restored to.
    pub dx: f64,
}

/// The share of a full neighbourhood's ∇·r below which a particle is taken to be within
/// a support of the free surface (∇·r weights far neighbours, r² F, so it sees a support
/// cut off at its far end where ⟨ρ⟩, dominated by the near ones, does not; a compressed
/// or disordered interior stays within a few % of the lattice's).
pub const SURFACE_ZONE: f64 = 0.98;

/// The share of a full neighbourhood's ∇·r below which a particle is in the surface row.
pub const SURFACE_ROW: f64 = 0.85;

/// ⟨ρ⟩/ρ0 below which a particle is in the surface row, whatever the pressure's free-surface
/// threshold β: the restrictions above were measured with 0.95, and with the pressure's
/// β = 0.8 (README, Method, "β = 0.95") the shift took rows that are surface for it as
/// interior and packed the Marrone fluid to a mean ⟨ρ⟩ of 1.020 ρ0 with the surface row's
/// shift on.
pub const SURFACE_DENSITY: f64 = 0.95;

impl ShiftConstants {
    /// For a run with `kernel` (lattice-normalised as the stages use it), spacing `dx` and
    /// reference density ρ0.
    pub fn new(s: &Shifting, kernel: &Kernel, dx: f64, dim: usize, rho0: f64) -> Self {
        let volume = dx.powi(dim as i32);
        let reach = (kernel.support() / dx).ceil() as i64;
        let mut spread = 0.0;
        let side = 2 * reach + 1;
        for k in 0..side.pow(dim as u32) {
            let r2: f64 = (0..dim).map(|a| ((k / side.pow(a as u32)) % side - reach) as f64 * dx).map(|x| x * x).sum();
            if r2 > 0.0 && r2 < kernel.support2() {
                spread -= volume * kernel.f(r2.sqrt()) * r2;
            }
        }
        // K from a particle displaced by ε along the first axis: ∇C = Σ_j V F r_ij
        let eps = 1e-3 * dx;
        let mut grad = 0.0;
        for k in 0..side.pow(dim as u32) {
            let x: Vec<f64> = (0..dim).map(|a| ((k / side.pow(a as u32)) % side - reach) as f64 * dx).collect();
            let r: Vec<f64> = x.iter().enumerate().map(|(a, v)| if a == 0 { eps - v } else { -v }).collect();
            let d = r.iter().map(|v| v * v).sum::<f64>().sqrt();
            if x.iter().any(|v| *v != 0.0) && d < kernel.support() {
                grad += volume * kernel.f(d) * r[0];
            }
        }
        Self {
            row_stiffness: 0.5 * s.surface * grad / eps,
            dx,
            coefficient_h: s.coefficient * kernel.h(),
            max_step: s.max_over_dx * dx,
            volume,
            zone_spread: SURFACE_ZONE * spread,
            rho0,
            surface_rho: SURFACE_DENSITY * rho0,
        }
    }
}

/// A particle's sums over its neighbours.
pub(crate) struct ShiftSums<const D: usize> {
    grad_c: Vector<D>,
    grad_rho: Vector<D>,
    /// −Σ_j F r²: ∇·r over V.
    spread: f64,
    near_surface: bool,
    /// Σ_b F r_ib over wall and dummy neighbours: towards the walls.
    boundary: Vector<D>,
}

impl<const D: usize> ShiftSums<D> {
    #[inline]
    pub(crate) fn new() -> Self {
        Self { grad_c: Vector::ZERO, grad_rho: Vector::ZERO, spread: 0.0, near_surface: false, boundary: Vector::ZERO }
    }

    /// Neighbour j at r = x_i − x_j with F(|r|), its kind and ⟨ρ_j⟩, of particle i with ⟨ρ_i⟩.
    #[inline]
    pub(crate) fn add(&mut self, s: &ShiftConstants, (r, f): (Vector<D>, f64), kind: Kind, (rho_j, rho_i): (f64, f64)) {
        let r2 = r.norm2();
        self.grad_c += r * (f * s.rho0 / rho_j);
        self.spread -= f * r2;
        if kind.is_water() {
            self.grad_rho += r * (f * (rho_j - rho_i));
            self.near_surface |= rho_j < s.surface_rho;
        } else {
            self.boundary += r * f;
        }
    }

    /// δr_i of a fluid particle with ⟨ρ_i⟩ = `rho` moving at `speed` over Δt; its
    /// neighbours (r_ij in list order, their indices and the kinds) for the surface row.
    #[inline]
    pub(crate) fn shift(
        self,
        s: &ShiftConstants,
        (rho, speed, dt): (f64, f64, f64),
        (r, js, kind): (&[Vector<D>], &[u32], &[Kind]),
    ) -> Vector<D> {
        let spread = self.spread * s.volume;
        if rho < s.surface_rho || spread < SURFACE_ROW * s.zone_spread / SURFACE_ZONE {
            if s.row_stiffness == 0.0 {
                return Vector::ZERO;
            }
            return self.row_shift(s, speed * dt, (r, js, kind));
        }
        let mut g = self.grad_c * s.volume;
        if self.near_surface || spread < s.zone_spread {
            let n2 = self.grad_rho.norm2();
            if n2 == 0.0 {
                return Vector::ZERO; // alone: no surface to keep, nothing to order
            }
            let n = self.grad_rho * (1.0 / n2.sqrt());
            g -= n * g.dot(n);
        }
        let dr = g * (-s.coefficient_h * speed * dt);
        let len = dr.norm();
        if len > s.max_step { dr * (s.max_step / len) } else { dr }
    }

    /// δr_i of a surface-row particle: its close row neighbours push it along the surface.
    fn row_shift(&self, s: &ShiftConstants, travel: f64, (r, js, kind): (&[Vector<D>], &[u32], &[Kind])) -> Vector<D> {
        let outward = -self.grad_c;
        let n2 = outward.norm2();
        if n2 == 0.0 {
            return Vector::ZERO;
        }
        let n = outward * (1.0 / n2.sqrt());
        let mut push = Vector::ZERO;
        for (&r, &j) in r.iter().zip(js) {
            let d2 = r.norm2();
            if kind[j as usize] == Kind::Fluid && d2 < s.dx * s.dx && d2 > 0.0 && r.dot(n).abs() < 0.5 * s.dx {
                let d = d2.sqrt();
                push += r * ((s.dx - d) / d);
            }
        }
        push -= n * push.dot(n);
        let into_wall = self.boundary.dot(push);
        if into_wall > 0.0 {
            push -= self.boundary * (into_wall / self.boundary.norm2()); // the wall guard acts on u only
        }
        let dr = push * (s.coefficient_h * travel * s.row_stiffness);
        let len = dr.norm();
        if len > s.max_step { dr * (s.max_step / len) } else { dr }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;
    use crate::stages::Constants;

    fn constants_with(surface: f64) -> (Constants, ShiftConstants, f64) {
        let p = Params::for_tests();
        let c = p.constants(2);
        let s =
            ShiftConstants::new(&Shifting { coefficient: 2.0, max_over_dx: 0.2, surface }, &c.kernel, p.dx, 2, p.rho0);
        (c, s, p.dx)
    }

    fn constants() -> (Constants, ShiftConstants, f64) {
        constants_with(0.0)
    }

    /// A particle's sums and its fluid neighbours' r_ij, as the correction stage has them.
    struct Near {
        sums: ShiftSums<2>,
        r: Vec<Vector<2>>,
    }

    impl Near {
        fn shift(self, s: &ShiftConstants, rho: f64, speed: f64, dt: f64) -> Vector<2> {
            let (js, kind): (Vec<u32>, Vec<Kind>) = (0..self.r.len()).map(|j| (j as u32, Kind::Fluid)).unzip();
            self.sums.shift(s, (rho, speed, dt), (&self.r, &js, &kind))
        }
    }

    /// The sums of particle `xi` over the lattice points `others`, all at ⟨ρ⟩ = `rho(x)`.
    fn sums(
        c: &Constants,
        sc: &ShiftConstants,
        xi: Vector<2>,
        others: &[Vector<2>],
        rho: &dyn Fn(Vector<2>) -> f64,
    ) -> Near {
        let mut near = Near { sums: ShiftSums::new(), r: Vec::new() };
        for &xj in others {
            let r = xi - xj;
            if r.norm2() > 0.0 && r.norm() < c.kernel.support() {
                near.sums.add(sc, (r, c.kernel.f(r.norm())), Kind::Fluid, (rho(xj), rho(xi)));
                near.r.push(r);
            }
        }
        near
    }

    fn lattice(dx: f64, n: i32, top: i32) -> Vec<Vector<2>> {
        (-n..=n).flat_map(|i| (-n..=top).map(move |k| Vector([i as f64 * dx, k as f64 * dx]))).collect()
    }

    #[test]
    fn a_crowded_particle_moves_away_from_its_neighbour() {
        let (c, s, dx) = constants();
        let mut pts = lattice(dx, 6, 6);
        let xi = Vector([0.3 * dx, 0.0]); // pushed towards (dx, 0)
        pts.retain(|x| x.norm2() > 0.0);
        let dr = sums(&c, &s, xi, &pts, &|_| c.rho0).shift(&s, c.rho0, 1.0, 1e-3);
        assert!(dr[0] < 0.0, "moves back towards the hole it left: {dr:?}");
        assert!(dr[1].abs() < 1e-12 * dx, "symmetric across x: {dr:?}");
        assert!(dr.norm() <= s.max_step * (1.0 + 1e-12));
    }

    #[test]
    fn the_surface_row_stays_and_the_rows_beneath_move_along_it() {
        let (c, s, dx) = constants();
        // fluid below z = 0; the surface row at z = 0, ⟨ρ⟩ falling towards it
        let pts = lattice(dx, 12, 0);
        let rho = |x: Vector<2>| c.rho0 * (1.0 - 0.05 * (x[1] / dx + 2.0).max(0.0));
        let beside = |x: Vector<2>, crowd: Option<Vector<2>>| {
            let mut others: Vec<_> = pts.iter().copied().filter(|y| (*y - x).norm2() > 0.0).collect();
            others.extend(crowd);
            sums(&c, &s, x, &others, &rho)
        };
        let top = Vector([0.0, 0.0]);
        assert!(beside(top, None).sums.grad_c[1] < 0.0, "a plain Fickian shift would lift it out");
        for crowd in [None, Some(Vector([0.4 * dx, 0.0])), Some(Vector([0.0, -0.4 * dx]))] {
            assert_eq!(beside(top, crowd).shift(&s, rho(top), 1.0, 1e-3), Vector::ZERO, "surface row, {crowd:?}");
        }
        let below = Vector([0.0, -dx]);
        assert!(rho(below) >= s.surface_rho, "the row beneath is not free surface by ⟨ρ⟩");
        let dr = beside(below, Some(Vector([0.4 * dx, -dx]))).shift(&s, rho(below), 1.0, 1e-3);
        assert!(dr[0] < 0.0, "away from the crowding: {dr:?}");
        assert!(dr[1].abs() < 1e-9 * dx, "along the surface only: {dr:?}");
        // deep inside, the full shift
        let deep = Vector([0.0, -5.0 * dx]);
        let dr = beside(deep, Some(Vector([0.0, -5.4 * dx]))).shift(&s, rho(deep), 1.0, 1e-3);
        assert!(dr[1] > 0.0 && dr[0].abs() < 1e-9 * dx, "away from the crowding, across: {dr:?}");
    }

    /// With `shifting_surface` the surface row parts from its close row neighbours along the
    /// surface (perpendicular to ∇C) and nothing else: not on the lattice, not for a
    /// neighbour beneath, never towards a wall.
    #[test]
    fn the_surface_row_parts_along_the_surface_from_close_row_neighbours() {
        let (c, s, dx) = constants_with(1.0);
        let pts = lattice(dx, 12, 0);
        let rho = |x: Vector<2>| c.rho0 * (1.0 - 0.05 * (x[1] / dx + 2.0).max(0.0));
        let top = Vector([0.0, 0.0]);
        let others = |crowd: &[Vector<2>]| {
            let mut o: Vec<_> = pts.iter().copied().filter(|y| y.norm2() > 0.0).collect();
            o.extend_from_slice(crowd);
            o
        };
        let at = |crowd: &[Vector<2>]| sums(&c, &s, top, &others(crowd), &rho).shift(&s, rho(top), 1.0, 1e-3);
        assert_eq!(at(&[]), Vector::ZERO, "a row at the lattice spacing stays");
        let crowd = [Vector([0.4 * dx, 0.0])];
        let dr = at(&crowd);
        assert!(dr[0] < 0.0, "away from the crowding, along the row: {dr:?}");
        let g = sums(&c, &s, top, &others(&crowd), &rho).sums.grad_c;
        assert!(dr.dot(g).abs() < 1e-9 * dr.norm() * g.norm(), "nothing along the normal −∇C: {dr:?}");
        assert!(dr[1].abs() < 0.5 * dr[0].abs(), "which the crowding tilts a little: {dr:?}");
        assert!(dr.norm() <= s.max_step * (1.0 + 1e-12));
        let dr = at(&[Vector([0.0, -0.4 * dx])]);
        assert!(dr.norm() < 1e-9 * dx, "a neighbour beneath is the interior's to order: {dr:?}");
        // a wall particle to the left: the push towards it is taken away
        let mut near = sums(&c, &s, top, &others(&[]), &rho);
        near.sums.add(&s, (Vector([dx, 0.0]), c.kernel.f(dx)), Kind::Wall, (c.rho0, rho(top)));
        near.sums.add(&s, (Vector([-0.4 * dx, 0.0]), c.kernel.f(0.4 * dx)), Kind::Fluid, (rho(top), rho(top)));
        near.r.push(Vector([-0.4 * dx, 0.0]));
        let dr = near.shift(&s, rho(top), 1.0, 1e-3);
        assert!(dr[0] >= -1e-12 * dx, "not towards the wall: {dr:?}");
    }

    /// A particle displaced by ε from its lattice site feels ∇C = K ε with K = 0.48/dx²
    /// (Wendland C2, h = 1.4 dx, lattice-normalised): the shift −D ∇C restores it without
    /// overshoot while D K < 1, i.e. A h |u| Δt < 2.1 dx² (A = 20 at Marrone's H/dx = 40:
    /// D K ≈ 0.9 at 5 m/s and Δt = 2·10⁻⁴ s — the cap and A ≤ 20 matter).
    #[test]
    fn a_displaced_particle_is_pulled_back_with_the_stiffness_the_docs_state() {
        let (c, s, dx) = constants();
        let mut pts = lattice(dx, 6, 6);
        pts.retain(|x| x.norm2() > 0.0);
        let eps = 1e-3 * dx;
        let g = sums(&c, &s, Vector([eps, 0.0]), &pts, &|_| c.rho0).sums.grad_c * s.volume;
        let k = g[0] / eps * dx * dx;
        assert!((0.45..0.51).contains(&k), "K = {k:.4}/dx²");
        assert!(g[1].abs() < 1e-9 * g[0]);
    }

    #[test]
    fn a_still_particle_does_not_move() {
        let (c, s, dx) = constants();
        let pts = lattice(dx, 4, 4);
        let dr = sums(&c, &s, Vector([0.3 * dx, 0.0]), &pts, &|_| c.rho0).shift(&s, c.rho0, 0.0, 1e-3);
        assert_eq!(dr, Vector::ZERO);
    }
}
