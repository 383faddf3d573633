//! The EISPH step in two neighbour passes (`[pressure] passes = 2`, eisph without
//! density-error diffusion): density, source term and first sweep in one pass, then the
//! correction.
//!
//! The three-pass step ([`crate::stages`]) needs a pass of its own for density + predict
//! because u* carries the viscous term ⟨ν∇²u⟩, a sum over the neighbours, and the source
//! term then reads the neighbours' u* — an exchange of ⟨ρ⟩ and u* between the passes. Here
//! the predictor is each particle's own
//!
//! ```text
//! u*_i = u_i + Δt g        (fluid; inlets keep their velocity, walls and dummies 0 or the
//!                           prescribed velocity of a moving wall, as before)
//! ```
//!
//! which every subdomain computes for its halo too (the same inputs, so the same bits as
//! the owner's), so one pass over the lists gives ⟨ρ_i⟩, B_i and the first sweep, and one
//! message per neighbour carries ⟨ρ⟩ and p. The viscous term moves to the correction,
//!
//! ```text
//! u_i = u*_i + Δt (⟨ν∇²u*⟩_i − ⟨∇p/ρ⟩_i),   ⟨ν∇²u*⟩_i = −ν Σ_j a_ij (u*_i − u*_j)
//! ```
//!
//! (the Morris form of the three-pass predictor with a_ij the sweep's Laplacian weight; for
//! two fluid particles u*_i − u*_j = u_i − u_j up to rounding). What the projection no longer
//! sees is the divergence of the viscous increment, Δt ν ∇·∇²u = Δt ν ∇²(∇·u), which the
//! previous step's projection has made small. K > 1 sweeps follow as in the three-pass
//! step.
//!
//! Without viscosity the two steps are the same bits (`physics/tests/stages.rs`). With it
//! they are different draws of the same flows, and not always alike in the mean: on
//! SPHERIC Test 2 at dx = 0.04 the two-pass step's H2 error is larger over six draws (the
//! README's "The step"), so the three-pass step stays the default.

use crate::error::SolverError;
use crate::exchange::Exchange;
use crate::neighbours::BlockNeighbours;
use crate::pairs::Pairs;
use crate::particles::Kind;
use crate::solver::Solver;
use crate::stages::{
    Constants, MirrorSums, RowSums, WallMotion, WallPressure, dummy_pressure, extrapolated_wall_pressure, jacobi,
    source_of, wall_normal,
};
use crate::sweeps::largest_change_on;
use crate::vector::Vector;
use eisph_runtime::stage::{HaloFill, Stage};
use rayon::prelude::*;

/// u* without the viscous term, of every stored particle (owned and halo): u + Δt g for
/// fluid, the inflow's velocity for inlets, 0 for walls and dummies (the solver then sets
/// moving walls').
pub fn predict_own<const D: usize>(
    kind: &[Kind],
    vel: &[Vector<D>],
    gravity: Vector<D>,
    dt: f64,
    out: &mut [Vector<D>],
) {
    out.par_iter_mut().zip(kind.par_iter().zip(vel.par_iter())).for_each(|(u_star, (&k, &u))| {
        *u_star = match k {
            Kind::Fluid => u + gravity * dt,
            Kind::Inlet => u,
            Kind::Wall | Kind::Dummy => Vector::ZERO,
        };
    });
}

/// The outputs of [`density_source_sweep`]: (⟨ρ⟩, B) and the first sweep's p.
pub type FusedOut<'a> = ((&'a mut [f64], &'a mut [f64]), &'a mut [f64]);

/// Stages 1, 3 and 4 (first sweep) in one pass: ⟨ρ⟩ of every kind (dummies and idle
/// walls ρ0), B of fluid (and solved wall) particles from the u* of [`predict_own`], and
/// one Jacobi sweep from `p`; extrapolated walls take their pressure from the fluid's `p`.
/// Row by row the same sums as [`crate::stages::density_predict`] and
/// [`crate::stages::source_sweep`] with a fluid row's own ⟨ρ⟩ (the sweep reads no
/// neighbour's).
#[allow(clippy::too_many_arguments)]
pub fn density_source_sweep<const D: usize>(
    c: &Constants,
    nb: &BlockNeighbours,
    kind: &[Kind],
    pos: &[Vector<D>],
    (vel, vel_star): (&[Vector<D>], &[Vector<D>]),
    p: &[f64],
    parent_index: &[u32],
    gravity: Vector<D>,
    dt: f64,
    ((rho_out, source_out), p_out): FusedOut<'_>,
) {
    let k = &c.kernel;
    let self_term = c.mass * k.w0();
    let mirror_walls = c.wall_pressure == WallPressure::Extrapolated;
    let m = WallMotion { vel, vel_star, dt };
    let (mut pairs, mut list) = (Pairs::default(), Vec::new());
    let density = |pairs: &Pairs<D>| pairs.w.iter().fold(self_term, |rho, &w| rho + c.mass * w); // [A12 eq. 9]
    for (li, i) in nb.range().enumerate() {
        source_out[li] = 0.0;
        match kind[i] {
            Kind::Dummy => {
                rho_out[li] = c.rho0;
                p_out[li] = dummy_pressure(c, pos, p, parent_index[i] as usize, i, gravity - m.acc(i));
            }
            Kind::Inlet => {
                rho_out[li] = c.rho0;
                p_out[li] = p[i];
            }
            Kind::Wall if mirror_walls => {
                let js = nb.decode(li, &mut list);
                // an idle wall particle (no list: no fluid near) stays at rest density
                p_out[li] = extrapolated_wall_pressure(c, (js, &mut pairs), i, kind, pos, p, &m, gravity, dt);
                rho_out[li] = if js.is_empty() { c.rho0 } else { density(&pairs) };
            }
            Kind::Wall => {
                let js = nb.decode(li, &mut list);
                pairs.load(k, pos[i], js, pos, true);
                let rho = if js.is_empty() { c.rho0 } else { density(&pairs) };
                let n = wall_normal(c, js, i, kind, pos);
                let (mut div, mut a_sum, mut ap, mut wet) = (0.0, 0.0, 0.0, false);
                for (q, &j) in js.iter().enumerate() {
                    let j = j as usize;
                    let (r, r2, f) = (pairs.r[q], pairs.r2[q], pairs.f[q]);
                    if kind[j].is_water() {
                        div += c.mass * vel_star[j].dot(n) * n.dot(r * f);
                        wet = true;
                    }
                    let a = c.laplacian_weight(r2, f);
                    a_sum += a;
                    ap += a * p[j];
                }
                let b = source_of(c, div, rho, dt);
                let sums = RowSums::<D> { a: a_sum, ap, mirror: MirrorSums::new() };
                rho_out[li] = rho;
                source_out[li] = b;
                p_out[li] = jacobi(c, &sums, b, wet);
            }
            Kind::Fluid => {
                let (xi, ui) = (pos[i], vel_star[i]);
                let js = nb.decode(li, &mut list);
                pairs.load(k, xi, js, pos, true);
                pairs.weigh(|r2, f| c.laplacian_weight(r2, f));
                let (mut rho, mut div) = (self_term, 0.0);
                let (mut a_sum, mut ap, mut mirror) = (0.0, 0.0, MirrorSums::new());
                for (n, &j) in js.iter().enumerate() {
                    let j = j as usize;
                    let (r, w, f, a) = (pairs.r[n], pairs.w[n], pairs.f[n], pairs.a[n]);
                    rho += c.mass * w; // [A12 eq. 9]
                    div += c.mass * (vel_star[j] - ui).dot(r * f);
                    a_sum += a;
                    if mirror_walls && !kind[j].is_water() {
                        mirror.add(a, r, f, (vel_star[j], m.acc(j)));
                    } else {
                        ap += a * p[j];
                    }
                }
                let mut sums = RowSums { a: a_sum, ap, mirror };
                sums.finish(c, ui, gravity, dt);
                let b = source_of(c, div, rho, dt);
                rho_out[li] = rho;
                source_out[li] = b;
                p_out[li] = if c.free_surface(rho) { 0.0 } else { jacobi(c, &sums, b, true) };
            }
        }
    }
}

impl<const D: usize> Solver<D> {
    /// The first pass of the two-pass step: u* of every stored particle ([`predict_own`],
    /// then moving walls'), ⟨ρ⟩, B and the first sweep of owned particles, then ⟨ρ⟩ and p
    /// of the halo in one message per neighbour.
    pub fn density_source_sweep(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>, dt: f64) -> Result<(), SolverError> {
        {
            let ps = &self.sub.particles;
            predict_own(&ps.kind, &ps.vel, g, dt, &mut self.scratch.vel_star);
        }
        self.prescribe_wall_velocity(dt);
        let c = self.consts;
        let run =
            Stage { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (n_owned, on) = (self.sub.n_owned(), (self.pool.as_deref(), self.sub.parallel()));
        let (blocks, parent, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel, p) = (&ps.kind, &ps.pos, &ps.vel, &ps.p);
        let vel_star = &self.scratch.vel_star;
        let halo = ex.has_halo();
        let mut x = |b: FusedOut<'_>, h: FusedOut<'_>| ex.exchange_density_pressure(b.0.0, b.1, h.0.0, h.1);
        let exchange: Option<HaloFill<'_, FusedOut<'_>, _>> = if halo { Some(&mut x) } else { None };
        let r = run.run(
            "density_source_sweep",
            blocks,
            ((&mut ps.rho[..], &mut self.scratch.source[..]), &mut self.scratch.p_next[..]),
            &|b, out| density_source_sweep(&c, b, kind, pos, (vel, vel_star), p, parent, g, dt, out),
            exchange,
        );
        self.sweep_change = largest_change_on(on, &ps.p[..n_owned], &self.scratch.p_next);
        std::mem::swap(&mut ps.p, &mut self.scratch.p_next);
        r.map_err(|e| self.exchange_error(e))
    }
}
