//! The weakly compressible reference solver on the same particles and stages (the
//! DualSPHysics baseline, [`crate::params::PressureModel::Wcsph`]): Tait equation of
//! state, δ-SPH density diffusion, Monaghan viscosity, dynamic boundary particles and the
//! symplectic predictor–corrector, all in [`wcsph_rates`] and below.

use crate::error::{ExchangeError, SolverError};
use crate::exchange::{Exchange, Field};
use crate::neighbours::BlockNeighbours;
use crate::particles::Kind;
use crate::solver::Solver;
use crate::stages::{Constants, Wcsph};
use crate::tally::{StepStats, Tally};
use crate::vector::Vector;
use eisph_runtime::stage::Stage;

impl<const D: usize> Solver<D> {
    /// WCSPH dummies: p_d = p_w + ρ0 g·(x_d − x_w) of their wall particle (0 for a dry
    /// wall, as in the EISPH sweep) and ρ_d from the equation of state; the halo's p from
    /// the neighbours, its dummies' ρ from that p.
    pub(crate) fn wcsph_dummies(&mut self, ex: &mut dyn Exchange<D>, w: &Wcsph) -> Result<(), SolverError> {
        let c = self.consts;
        let g = Vector::<D>::vertical(-self.params.gravity_at(self.time));
        let n = self.sub.n_owned();
        let n_interior = self.sub.n_interior();
        let (_, parent, ps) = self.sub.stage_view_mut();
        for i in 0..n {
            if ps.kind[i] == Kind::Dummy {
                let pw = ps.p[parent[i] as usize];
                ps.p[i] = if pw != 0.0 {
                    (pw + c.rho0 * g.dot(ps.pos[i] - ps.pos[parent[i] as usize])).max(0.0)
                } else {
                    0.0
                };
                ps.rho[i] = w.density(&c, ps.p[i]);
            }
        }
        if ex.has_halo() {
            let (owned, halo) = ps.p.split_at_mut(n);
            ex.exchange_f64(Field::Pressure, &owned[n_interior..], halo).map_err(|e| self.exchange_error(e))?;
            let ps = &mut self.sub.particles;
            for i in n..ps.len() {
                if ps.kind[i] == Kind::Dummy {
                    ps.rho[i] = w.density(&c, ps.p[i]);
                }
            }
        }
        Ok(())
    }

    /// One WCSPH step, the symplectic predictor–corrector of DualSPHysics (Monaghan 1989;
    /// Gómez-Gesteira et al. 2012): rates at step n, a half step of every owned particle,
    /// ρ and u of the halo's half step from the neighbours (x of the halo from its own u),
    /// rates at n + ½, then
    ///
    /// ```text
    /// u^{n+1} = u^n + Δt a^{n+½},  x^{n+1} = x^n + Δt (u^n + u^{n+1})/2,  ρ^{n+1} = ρ^n + Δt dρ^{n+½}
    /// ```
    ///
    /// (walls keep ρ ≥ ρ0; dummies keep the pressure of the step's start). A one-pass
    /// update (u and ρ from the rates at n) is unstable on the acoustic modes: still water
    /// at dx = 0.05 lost 36 % of its pressure accuracy in 3 s at Δt = 0.2 h/c0.
    pub(crate) fn wcsph_advance(
        &mut self,
        ex: &mut dyn Exchange<D>,
        w: &Wcsph,
        g: Vector<D>,
        dt: f64,
    ) -> Result<(StepStats, Option<SolverError>), SolverError> {
        let n = self.sub.n_owned();
        let n_interior = self.sub.n_interior();
        let total = self.sub.particles.len();
        let c = self.consts;
        // rates at n
        self.wcsph_rates(w, g)?;
        let s = &mut self.scratch;
        s.x0.clear();
        s.u0.clear();
        s.rho0.clear();
        let ps = &mut self.sub.particles;
        s.x0.extend_from_slice(&ps.pos[..total]);
        s.u0.extend_from_slice(&ps.vel[..total]);
        s.rho0.extend_from_slice(&ps.rho[..total]);
        let half = 0.5 * dt;
        for i in 0..n {
            match ps.kind[i] {
                Kind::Dummy | Kind::Inlet => {}
                Kind::Wall => ps.rho[i] = (ps.rho[i] + half * s.source[i]).max(c.rho0),
                Kind::Fluid => {
                    ps.pos[i] += ps.vel[i] * half;
                    ps.vel[i] += s.acc[i] * half;
                    ps.rho[i] += half * s.source[i];
                }
            }
        }
        if ex.has_halo() {
            for i in n..total {
                if ps.kind[i] == Kind::Fluid {
                    ps.pos[i] += ps.vel[i] * half;
                }
            }
            let (rho_owned, rho_halo) = ps.rho.split_at_mut(n);
            let (vel_owned, vel_halo) = ps.vel.split_at_mut(n);
            ex.exchange_density_velocity(&rho_owned[n_interior..], &vel_owned[n_interior..], rho_halo, vel_halo)
                .map_err(|e: ExchangeError| SolverError::Exchange { step: self.steps, source: e })?;
        }
        for i in 0..total {
            match ps.kind[i] {
                Kind::Dummy | Kind::Inlet => {}
                Kind::Wall => ps.p[i] = w.pressure(&c, ps.rho[i].max(c.rho0)),
                Kind::Fluid => ps.p[i] = c.clamp(w.pressure(&c, ps.rho[i])),
            }
        }
        // rates at n + ½, then the step from n
        self.wcsph_rates(w, g)?;
        let ps = &mut self.sub.particles;
        let s = &self.scratch;
        let mut tally = Tally::new(dt);
        for i in 0..n {
            match ps.kind[i] {
                Kind::Dummy | Kind::Inlet => {}
                Kind::Wall => {
                    ps.rho[i] = (s.rho0[i] + dt * s.source[i]).max(c.rho0);
                    ps.p[i] = w.pressure(&c, ps.rho[i]);
                }
                Kind::Fluid => {
                    let u = s.u0[i] + s.acc[i] * dt;
                    ps.vel[i] = u;
                    ps.pos[i] = s.x0[i] + (s.u0[i] + u) * half;
                    ps.rho[i] = s.rho0[i] + dt * s.source[i];
                    ps.p[i] = c.clamp(w.pressure(&c, ps.rho[i]));
                    tally.add(i, u.norm2(), s.acc[i].norm2(), ps.rho[i].is_finite(), c.mass);
                }
            }
        }
        Ok(tally.finish(ps, self.steps, self.time, "non-finite velocity or density"))
    }

    /// WCSPH rates of the owned particles from the stored state: acceleration into
    /// `scratch.acc`, dρ/dt into `scratch.source`.
    fn wcsph_rates(&mut self, w: &Wcsph, g: Vector<D>) -> Result<(), SolverError> {
        let c = self.consts;
        let run =
            Stage { pool: self.pool.as_deref(), recorder: self.recorder.as_deref(), parallel: self.sub.parallel() };
        let (blocks, _, ps) = self.sub.stage_view_mut();
        let (kind, pos, vel, rho, p) = (&ps.kind, &ps.pos, &ps.vel, &ps.rho, &ps.p);
        run.run(
            "wcsph_rates",
            blocks,
            (&mut self.scratch.acc[..], &mut self.scratch.source[..]),
            &|b, out| wcsph_rates(&c, w, b, kind, pos, vel, rho, p, g, out),
            None,
        )
        .map_err(|e: ExchangeError| SolverError::Exchange { step: self.steps, source: e })
    }
}

/// WCSPH rates in one pass: the acceleration of fluid particles and the density rate of
/// every particle (continuity; for walls and dummies the dynamic boundary condition of
/// Crespo et al. 2007: boundary particles gain density as fluid approaches).
///
/// ```text
/// dρ_i/dt = Σ_j m_j (u_i − u_j)·∇W_ij + δ h c0 Σ_j 2 (ρ_j − ρ_i − ρ^H_ji) (r_ji·∇W_ij)/(r² + η²) V_j
/// du_i/dt = −Σ_j m_j (p_i/ρ_i² + p_j/ρ_j² + Π_ij) ∇W_ij + ⟨ν∇²u⟩_i + g
/// Π_ij = −α_av c0 h (u_ij·r_ij) / (ρ̄_ij (r² + η²)) when u_ij·r_ij < 0
/// ```
/// (density diffusion of Molteni & Colagrossi 2009 for fluid pairs only, less the
/// hydrostatic density difference ρ^H_ji = ρ0² g·(x_j − x_i)/(γB) as in Fourtakas et al.
/// 2019 and DualSPHysics' default, without which diffusion flattens the hydrostatic
/// density profile next to walls; artificial viscosity of Monaghan 1992.)
#[allow(clippy::too_many_arguments)]
pub fn wcsph_rates<const D: usize>(
    c: &Constants,
    w: &Wcsph,
    nb: &BlockNeighbours,
    kind: &[Kind],
    pos: &[Vector<D>],
    vel: &[Vector<D>],
    rho: &[f64],
    p: &[f64],
    gravity: Vector<D>,
    (acc_out, drho_out): (&mut [Vector<D>], &mut [f64]),
) {
    let k = &c.kernel;
    let h = k.h();
    // ρ^H_j − ρ^H_i = ρ0² g·(x_j − x_i) / (γ B), the Tait law linearised at ρ0
    let hydro = c.rho0 * c.rho0 / (w.gamma * w.stiffness);
    let mut list = Vec::new();
    for (li, i) in nb.range().enumerate() {
        let (xi, ui, rhoi) = (pos[i], vel[i], rho[i]);
        let fluid = kind[i] == Kind::Fluid;
        let pi = p[i] / (rhoi * rhoi);
        let (mut drho, mut grad, mut visc) = (0.0, Vector::ZERO, Vector::ZERO);
        for &j in nb.decode(li, &mut list) {
            let j = j as usize;
            let r = xi - pos[j];
            let r2 = r.norm2();
            let f = k.f(r2.sqrt());
            let gradw = r * f;
            let uij = ui - vel[j];
            drho += c.mass * uij.dot(gradw);
            if !fluid {
                continue;
            }
            if kind[j] == Kind::Fluid {
                // r_ji·∇W_ij = −F r²; the hydrostatic part of ρ_j − ρ_i is not diffused
                let hydrostatic = hydro * gravity.dot(-r);
                let diff = rho[j] - rhoi - hydrostatic;
                drho += w.delta * h * w.c0 * 2.0 * diff * (-f * r2) / (r2 + c.eta2) * (c.mass / rho[j]);
            }
            let mut term = pi + p[j] / (rho[j] * rho[j]);
            let ur = uij.dot(r);
            if ur < 0.0 {
                term -= w.alpha_av * w.c0 * h * ur / (0.5 * (rhoi + rho[j]) * (r2 + c.eta2));
            }
            grad += gradw * (c.mass * term);
            visc -= uij * (c.nu * c.laplacian_weight(r2, f));
        }
        drho_out[li] = drho;
        acc_out[li] = if fluid { visc + gravity - grad } else { Vector::ZERO };
    }
}
