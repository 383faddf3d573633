//! The implicit reference solver: the stabilised Poisson equation of [A12] that one EISPH
//! sweep relaxes, solved to a tolerance every step by Jacobi-preconditioned BiCGStab on
//! the matrix-free operator (van der Vorst 1992).
//!
//! The system is the one whose Jacobi iteration is the EISPH sweep: for every active row
//! (fluid not at the free surface, wet wall particles)
//!
//! ```text
//! d_i p_i − Σ_j a_ij p̃_j = −B_i,   d_i = max(Σ_j a_ij, A0),
//! p̃_j = p_j, or p_w + ρ0 g·(x_j − x_w) for a dummy j of an active wall particle w
//! ```
//!
//! and p_i = 0 on the others. Dummies are eliminated (their hydrostatic offsets move to
//! the right-hand side), which makes the operator non-symmetric: hence BiCGStab, not CG.
//! With extrapolated walls (the default, [`WallPressure::Extrapolated`]) the rows are
//! those of [`crate::stages`] instead: a fluid row sees its wall and dummy neighbours b as
//! p_i + ρ0 g·(x_b − x_i) (Neumann), and a wet wall particle's row is the extrapolation,
//!
//! ```text
//! (d_i − Σ_b a_ib) p_i − Σ_f a_if p_f = −B_i + ρ0 Σ_b a_ib g·(x_b − x_i)
//! p_w − Σ_f ω_wf p_f = ρ0 Σ_f ω_wf g·(x_w − x_f),   ω_wf = W_wf / Σ_f W_wf   [Adami 2012]
//! ```
//! Negative pressures are clamped after the solve. Dot products are exact
//! ([`exact_dot`]), so the iteration, and the result, are the same on any decomposition.

use crate::error::ExchangeError;
use crate::exchange::{Exchange, Field};
use crate::neighbours::BlockNeighbours;
use crate::particles::Kind;
use crate::stages::{self, Constants, WallPressure};
use crate::subdomain::Subdomain;
use crate::vector::Vector;
use rayon::ThreadPool;
use rayon::prelude::*;

/// Per-step scratch of the solve, sized to the stored particles and reused.
#[derive(Clone, Debug, Default)]
pub(crate) struct Krylov {
    active: Vec<f64>,
    offset: Vec<f64>,
    diag: Vec<f64>,
    rhs: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
    r_hat: Vec<f64>,
    p: Vec<f64>,
    v: Vec<f64>,
    s: Vec<f64>,
    t: Vec<f64>,
    p_hat: Vec<f64>,
    s_hat: Vec<f64>,
    /// a_ij of every listed pair, per block, fixed during a step.
    a: Vec<Vec<f64>>,
}

impl Krylov {
    /// Bytes held by the solver's vectors and pair coefficients (capacity).
    pub(crate) fn bytes(&self) -> usize {
        let vectors = [
            &self.active,
            &self.offset,
            &self.diag,
            &self.rhs,
            &self.x,
            &self.r,
            &self.r_hat,
            &self.p,
            &self.v,
            &self.s,
            &self.t,
            &self.p_hat,
            &self.s_hat,
        ];
        8 * (vectors.iter().map(|v| v.capacity()).sum::<usize>() + self.a.iter().map(Vec::capacity).sum::<usize>())
    }
}

/// How a solve went.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SolveReport {
    pub iterations: usize,
    /// ‖b − A p‖ / ‖b‖ at the end.
    pub residual: f64,
}

/// Σ_k x_k y_k over the owned entries of all subdomains, exact up to 2^−62 of the largest
/// term: each term is scaled to a common fixed point and summed as an integer, which no
/// summation order changes.
pub fn exact_dot<const D: usize>(ex: &mut dyn Exchange<D>, x: &[f64], y: &[f64]) -> Result<f64, ExchangeError> {
    let mut largest = [x.iter().zip(y).map(|(a, b)| (a * b).abs()).fold(0.0, f64::max)];
    ex.max(&mut largest)?;
    let m = largest[0];
    if m == 0.0 || !m.is_finite() {
        return Ok(if m == 0.0 { 0.0 } else { f64::NAN });
    }
    // 2^(62 − e): every term below 2^63 in magnitude converts exactly to i64 (a hardware
    // conversion, unlike i128), keeping 2^−62 of the largest term; the sum is an i128
    // the binary exponent, exact (m ≥ 2^e, m < 2^(e+1)); subnormals count as 2^−1023
    let e = ((m.to_bits() >> 52) & 0x7ff) as i32 - 1023;
    let shift = 62 - e;
    let scale = ldexp(1.0, shift);
    let fixed = |v: f64| if shift.abs() < 1000 { v * scale } else { ldexp(v, shift) };
    let mut total = [x.iter().zip(y).map(|(a, b)| fixed(a * b) as i64 as i128).sum::<i128>()];
    ex.sum_i128(&mut total)?;
    Ok(ldexp(total[0] as f64, -shift))
}

/// v · 2^k without overflow in the factor.
fn ldexp(mut v: f64, mut k: i32) -> f64 {
    while k > 1000 {
        v *= 2f64.powi(1000);
        k -= 1000;
    }
    while k < -1000 {
        v *= 2f64.powi(-1000);
        k += 1000;
    }
    v * 2f64.powi(k)
}

/// One solve's view of a subdomain: its particles and lists, the stage constants, the
/// Krylov scratch, the source term B and u* of the step, and the worker pool.
pub(crate) struct Isph<'a, const D: usize> {
    pub sub: &'a mut Subdomain<D>,
    pub consts: &'a Constants,
    pub krylov: &'a mut Krylov,
    pub source: &'a [f64],
    /// u* and Δt of the step: the extrapolated walls' boundary condition takes a share of
    /// the fluid's normal velocity ([`stages::mirror_acceleration`]).
    pub vel_star: &'a [Vector<D>],
    pub dt: f64,
    pub pool: Option<&'a ThreadPool>,
}

impl<const D: usize> Isph<'_, D> {
    /// Solves for the pressure of this step; on entry `p` holds the first Jacobi sweep
    /// (the initial guess).
    pub fn solve(
        &mut self,
        ex: &mut dyn Exchange<D>,
        g: Vector<D>,
        tolerance: f64,
        max_iterations: usize,
    ) -> Result<SolveReport, ExchangeError> {
        self.isph_setup(ex, g)?;
        let n = self.sub.n_owned();
        let k = &mut *self.krylov;
        // x0 = the Jacobi sweep, zero outside the active rows
        let ps = &self.sub.particles;
        for i in 0..ps.len() {
            k.x[i] = if k.active[i] > 0.0 && ps.kind[i] != Kind::Dummy { ps.p[i] } else { 0.0 };
        }
        self.apply(ex, Slot::X, Slot::V)?;
        let k = &mut *self.krylov;
        for i in 0..n {
            k.r[i] = k.rhs[i] - k.v[i];
            k.r_hat[i] = k.r[i];
            k.p[i] = 0.0;
            k.v[i] = 0.0;
        }
        let norm_b = exact_dot(ex, &k.rhs[..n], &k.rhs[..n])?.sqrt();
        let mut report = SolveReport { iterations: 0, residual: 0.0 };
        if norm_b == 0.0 {
            return self.isph_finish(ex, g, report);
        }
        let (mut rho_old, mut alpha, mut omega) = (1.0, 1.0, 1.0);
        let mut residual = exact_dot(ex, &k.r[..n], &k.r[..n])?.sqrt() / norm_b;
        while residual > tolerance && report.iterations < max_iterations {
            report.iterations += 1;
            let k = &mut *self.krylov;
            let rho = exact_dot(ex, &k.r_hat[..n], &k.r[..n])?;
            if rho == 0.0 || !rho.is_finite() {
                break;
            }
            let beta = (rho / rho_old) * (alpha / omega);
            for i in 0..n {
                k.p[i] = k.r[i] + beta * (k.p[i] - omega * k.v[i]);
                k.p_hat[i] = k.p[i] / k.diag[i];
            }
            self.apply(ex, Slot::PHat, Slot::V)?;
            let k = &mut *self.krylov;
            let rv = exact_dot(ex, &k.r_hat[..n], &k.v[..n])?;
            if rv == 0.0 || !rv.is_finite() {
                break;
            }
            alpha = rho / rv;
            for i in 0..n {
                k.s[i] = k.r[i] - alpha * k.v[i];
                k.s_hat[i] = k.s[i] / k.diag[i];
            }
            let norm_s = exact_dot(ex, &k.s[..n], &k.s[..n])?.sqrt() / norm_b;
            if norm_s <= tolerance {
                for i in 0..n {
                    k.x[i] += alpha * k.p_hat[i];
                }
                residual = norm_s;
                break;
            }
            self.apply(ex, Slot::SHat, Slot::T)?;
            let k = &mut *self.krylov;
            let ts = exact_dot(ex, &k.t[..n], &k.s[..n])?;
            let tt = exact_dot(ex, &k.t[..n], &k.t[..n])?;
            omega = if tt > 0.0 { ts / tt } else { 0.0 };
            for i in 0..n {
                k.x[i] += alpha * k.p_hat[i] + omega * k.s_hat[i];
                k.r[i] = k.s[i] - omega * k.t[i];
            }
            residual = exact_dot(ex, &k.r[..n], &k.r[..n])?.sqrt() / norm_b;
            if omega == 0.0 {
                break;
            }
            rho_old = rho;
        }
        report.residual = residual;
        self.isph_finish(ex, g, report)
    }

    /// Active rows, diagonal, right-hand side and the cached a_ij of this step.
    fn isph_setup(&mut self, ex: &mut dyn Exchange<D>, g: Vector<D>) -> Result<(), ExchangeError> {
        let c = *self.consts;
        let nt = self.sub.particles.len();
        let n = self.sub.n_owned();
        let k = &mut *self.krylov;
        for v in [
            &mut k.active,
            &mut k.offset,
            &mut k.diag,
            &mut k.rhs,
            &mut k.x,
            &mut k.r,
            &mut k.r_hat,
            &mut k.p,
            &mut k.v,
            &mut k.s,
            &mut k.t,
            &mut k.p_hat,
            &mut k.s_hat,
        ] {
            v.clear();
            v.resize(nt, 0.0);
        }
        let ps = &self.sub.particles;
        let parent = self.sub.parent_index();
        let mut list = Vec::new();
        let mut wet = |b: &BlockNeighbours, li: usize, i: usize| {
            ps.kind[i] == Kind::Fluid || b.decode(li, &mut list).iter().any(|&j| ps.kind[j as usize] == Kind::Fluid)
        };
        // active rows of owned fluid and wall particles
        for b in self.sub.blocks() {
            for (li, i) in b.range().enumerate() {
                let active = match ps.kind[i] {
                    Kind::Fluid => !c.free_surface(ps.rho[i]),
                    Kind::Wall => wet(b, li, i),
                    Kind::Dummy | Kind::Inlet => false,
                };
                k.active[i] = f64::from(u8::from(active));
            }
        }
        // owned dummies follow their wall particle (owned or in the halo: exchanged below)
        let (owned_active, halo_active) = k.active.split_at_mut(n);
        ex.exchange_f64(Field::IsphRows, &owned_active[self.sub.n_interior()..], halo_active)?;
        for i in 0..n {
            if ps.kind[i] == Kind::Dummy {
                let w = parent[i] as usize;
                k.active[i] = k.active[w];
                k.offset[i] = c.rho0 * g.dot(ps.pos[i] - ps.pos[w]);
            }
        }
        let (owned_active, halo_active) = k.active.split_at_mut(n);
        ex.exchange_f64(Field::IsphRows, &owned_active[self.sub.n_interior()..], halo_active)?;
        let (owned_offset, halo_offset) = k.offset.split_at_mut(n);
        ex.exchange_f64(Field::IsphRows, &owned_offset[self.sub.n_interior()..], halo_offset)?;
        // a_ij per pair, diagonal and right-hand side
        let blocks = self.sub.blocks();
        k.a.resize_with(blocks.len(), Vec::new);
        let kernel = c.kernel;
        let mirror = c.wall_pressure == WallPressure::Extrapolated;
        let extrapolated = |i: usize| ps.kind[i] == Kind::Wall && mirror;
        // fluid rows leave mirrored boundary neighbours out of the product
        let mirrored = |i: usize, j: usize| mirror && ps.kind[i] == Kind::Fluid && ps.kind[j] != Kind::Fluid;
        let fill = |(cache, b): (&mut Vec<f64>, &BlockNeighbours)| {
            cache.clear();
            let mut list = Vec::new();
            for (li, i) in b.range().enumerate() {
                let js = b.decode(li, &mut list);
                if extrapolated(i) {
                    // ω_wf = W_wf / Σ_f W_wf over fluid neighbours, 0 for the others
                    let start = cache.len();
                    for &j in js {
                        let j = j as usize;
                        let fluid = ps.kind[j] == Kind::Fluid;
                        cache.push(if fluid { kernel.w((ps.pos[i] - ps.pos[j]).norm()) } else { 0.0 });
                    }
                    let total: f64 = cache[start..].iter().sum();
                    if total > 0.0 {
                        cache[start..].iter_mut().for_each(|w| *w /= total);
                    }
                    continue;
                }
                for &j in js {
                    let j = j as usize;
                    let r2 = (ps.pos[i] - ps.pos[j]).norm2();
                    cache.push(if mirrored(i, j) { 0.0 } else { c.laplacian_weight(r2, kernel.f(r2.sqrt())) });
                }
            }
        };
        match self.pool {
            Some(pool) => pool.install(|| k.a.par_iter_mut().zip(blocks).for_each(fill)),
            None => k.a.par_iter_mut().zip(blocks).for_each(fill),
        }
        let (source, vel_star, dt) = (self.source, self.vel_star, self.dt);
        let mut list = Vec::new();
        for (b, cache) in blocks.iter().zip(&k.a) {
            let mut at = 0;
            for (li, i) in b.range().enumerate() {
                let (mut sum_a, mut shift) = (0.0, 0.0);
                let js = b.decode(li, &mut list);
                if extrapolated(i) {
                    let into_wall = -stages::wall_normal(&c, js, i, &ps.kind, &ps.pos);
                    for &j in js {
                        let j = j as usize;
                        if cache[at] != 0.0 {
                            let a = stages::mirror_acceleration(&c, into_wall, vel_star[j], g, dt);
                            shift += cache[at] * c.rho0 * a.dot(ps.pos[i] - ps.pos[j]); // [Adami 2012]
                        }
                        at += 1;
                    }
                    (k.diag[i], k.rhs[i]) = if k.active[i] > 0.0 { (1.0, shift) } else { (1.0, 0.0) };
                    continue;
                }
                let mut sum_mirrored = 0.0;
                let (mut offset, mut towards_wall) = (Vector::<D>::ZERO, Vector::<D>::ZERO);
                for &j in js {
                    let j = j as usize;
                    let mut a = cache[at];
                    at += 1;
                    if mirrored(i, j) {
                        let r = ps.pos[i] - ps.pos[j];
                        let r2 = r.norm2();
                        let f = kernel.f(r2.sqrt());
                        a = c.laplacian_weight(r2, f);
                        sum_mirrored += a;
                        offset -= r * a;
                        towards_wall += r * f;
                    } else if ps.kind[j] == Kind::Dummy && k.active[j] > 0.0 {
                        shift += a * k.offset[j];
                    }
                    sum_a += a;
                }
                if sum_mirrored > 0.0 {
                    let n = towards_wall.norm();
                    let into_wall = if n > 0.0 { towards_wall * (1.0 / n) } else { Vector::ZERO };
                    shift += c.rho0 * stages::mirror_acceleration(&c, into_wall, vel_star[i], g, dt).dot(offset);
                }
                let diag = sum_a.max(c.a0) - sum_mirrored;
                if k.active[i] > 0.0 && ps.kind[i] != Kind::Dummy && diag > 0.0 {
                    k.diag[i] = diag;
                    k.rhs[i] = -source[i] + shift;
                } else {
                    k.diag[i] = 1.0;
                    k.rhs[i] = 0.0;
                }
            }
        }
        Ok(())
    }

    /// `out` = A `input` over the owned rows (after filling the dummies and the halo of
    /// `input`).
    fn apply(&mut self, ex: &mut dyn Exchange<D>, input: Slot, out: Slot) -> Result<(), ExchangeError> {
        let n = self.sub.n_owned();
        let n_interior = self.sub.n_interior();
        let parent = self.sub.parent_index();
        let ps = &self.sub.particles;
        let k = &mut *self.krylov;
        let mut x = std::mem::take(k.vector(input));
        for i in 0..n {
            if ps.kind[i] == Kind::Dummy {
                x[i] = if k.active[i] > 0.0 { x[parent[i] as usize] } else { 0.0 };
            }
        }
        let (owned, halo) = x.split_at_mut(n);
        let result = ex.exchange_f64(Field::Krylov, &owned[n_interior..], halo);
        let mut y = std::mem::take(k.vector(out));
        // one output slice per block (blocks cover the owned particles in order)
        let mut rows = Vec::with_capacity(self.sub.blocks().len());
        let mut rest = &mut y[..n];
        for b in self.sub.blocks() {
            let (head, tail) = rest.split_at_mut(b.range().len());
            rows.push(head);
            rest = tail;
        }
        let (active, diag, kind, xs) = (&k.active, &k.diag, &ps.kind, &x);
        let row = |((b, cache), out): ((&BlockNeighbours, &Vec<f64>), &mut [f64])| {
            let (mut at, mut buf) = (0, Vec::new());
            for (li, i) in b.range().enumerate() {
                let list = if kind[i] == Kind::Dummy { &[][..] } else { b.decode(li, &mut buf) };
                out[li] = match kind[i] {
                    Kind::Dummy => 0.0,
                    _ if active[i] > 0.0 => {
                        let mut sum = 0.0;
                        for (&j, &a) in list.iter().zip(&cache[at..at + list.len()]) {
                            sum += a * xs[j as usize];
                        }
                        diag[i] * xs[i] - sum
                    }
                    _ => xs[i],
                };
                at += list.len();
            }
        };
        let blocks = self.sub.blocks();
        match self.pool {
            _ if blocks.len() < 2 || !self.sub.parallel() => blocks.iter().zip(&k.a).zip(rows).for_each(row),
            Some(pool) => pool.install(|| blocks.par_iter().zip(&k.a).zip(rows).for_each(row)),
            None => blocks.par_iter().zip(&k.a).zip(rows).for_each(row),
        }
        *k.vector(input) = x;
        *k.vector(out) = y;
        result
    }

    /// p from the solution: clamped on active rows, zero elsewhere, dummies from their wall
    /// particle; then the halo's p.
    fn isph_finish(
        &mut self,
        ex: &mut dyn Exchange<D>,
        _g: Vector<D>,
        report: SolveReport,
    ) -> Result<SolveReport, ExchangeError> {
        let n = self.sub.n_owned();
        let n_interior = self.sub.n_interior();
        let c = *self.consts;
        let (_, parent, ps) = self.sub.stage_view_mut();
        let k = &*self.krylov;
        let clamp = |p: f64| if c.allow_negative_pressure { p } else { p.max(0.0) };
        for i in 0..n {
            if ps.kind[i] != Kind::Dummy {
                ps.p[i] = if k.active[i] > 0.0 { clamp(k.x[i]) } else { 0.0 };
            }
        }
        for i in 0..n {
            if ps.kind[i] == Kind::Dummy {
                let w = parent[i] as usize;
                ps.p[i] = if k.active[i] > 0.0 { clamp(k.x[w] + k.offset[i]) } else { 0.0 };
            }
        }
        let (owned, halo) = ps.p.split_at_mut(n);
        ex.exchange_f64(Field::Pressure, &owned[n_interior..], halo)?;
        Ok(report)
    }
}

/// The Krylov vectors that [`Solver::apply`] reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    X,
    V,
    T,
    PHat,
    SHat,
}

impl Krylov {
    fn vector(&mut self, v: Slot) -> &mut Vec<f64> {
        match v {
            Slot::X => &mut self.x,
            Slot::V => &mut self.v,
            Slot::T => &mut self.t,
            Slot::PHat => &mut self.p_hat,
            Slot::SHat => &mut self.s_hat,
        }
    }
}
