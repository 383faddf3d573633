//! Sign and unit tests of the EISPH stages (DESIGN §3): lattice sums of the kernels, the
//! density, source-term, pressure-sweep and correction stages on full lattices, dummy
//! pressures in a tank, and bitwise determinism of whole steps across thread counts and
//! block sizes.
//!
//! Tolerances: "round-off" checks compare a sum against the scale of its terms; a sum of
//! N ≲ 300 terms of one sign-alternating size S has an error of a few N ε S ≈ 1e-13 S, so
//! 1e-12 of the term scale (or 1e-10 relative, for quantities that are themselves
//! differences of such sums) leaves a margin of 10–1000 while any wrong sign, missing
//! term or wrong constant shows up at the 1e-3 level or above.

// Index loops over particles and over the D components of several arrays read more plainly
// than zips (as in the library).
#![allow(clippy::needless_range_loop)]

mod common;

use common::*;
use eisph_physics::Local;
use eisph_physics::correction::GuardCuts;
use eisph_physics::geometry::{Aabb, Builder, wall_layers};
use eisph_physics::lattice::LatticeConstants;
use eisph_physics::outputs::{Optional, PerBlock};
use eisph_physics::stages::{self, Constants};
use eisph_physics::*;
use std::collections::HashMap;

fn unit<const D: usize>(v: &[f64]) -> Vector<D> {
    Vector(std::array::from_fn(|k| v[k]))
}

// ---------------------------------------------------------------------------------------
// 1. Kernel sums on the rest lattice.

/// Worst deviations over the interior of one lattice: (|ΣVW − σ|/σ, |ΣV∇W|/ΣV|∇W|,
/// |ΣV W_norm − 1|, |−ΣV F x_k² − κ|/κ), and σ, κ.
fn lattice_sums<const D: usize>(kind: KernelKind, hdx: f64) -> ([f64; 4], f64, f64) {
    let p = params(kind, hdx, true);
    let raw = p.kernel(D);
    let lc = LatticeConstants::measure_normalised(&raw, DX, D);
    let b = Block::<D>::new(p, DX, 3);
    let s = &b.solver;
    let norm = s.constants().kernel;
    let pos = &s.particles().pos;
    let vol = DX.powi(D as i32);
    let mut worst = [0.0f64; 4];
    let mut seen = 0;
    for_each_list(s.sub.blocks(), |i, nbrs| {
        if !b.interior[i] {
            return;
        }
        seen += 1;
        let (mut w, mut wn, mut grad, mut scale, mut kappa) =
            (vol * raw.w0(), vol * norm.w0(), Vector::<D>::ZERO, 0.0, [0.0; D]);
        for &j in nbrs {
            let r = pos[i] - pos[j as usize];
            let d = r.norm();
            w += vol * raw.w(d);
            wn += vol * norm.w(d);
            grad += r * (vol * raw.f(d));
            scale += vol * raw.f(d).abs() * d;
            for k in 0..D {
                kappa[k] -= vol * raw.f(d) * r[k] * r[k];
            }
        }
        worst[0] = worst[0].max((w - lc.sigma).abs() / lc.sigma);
        worst[1] = worst[1].max(grad.norm() / scale);
        worst[2] = worst[2].max((wn - 1.0).abs());
        for k in 0..D {
            worst[3] = worst[3].max((kappa[k] - lc.kappa).abs() / lc.kappa);
        }
    });
    assert!(seen >= 3usize.pow(D as u32), "{kind:?} {hdx}: only {seen} interior particles");
    (worst, lc.sigma, lc.kappa)
}

#[test]
fn lattice_sums_of_both_kernels() {
    for kind in KERNELS {
        for hdx in H_OVER_DX {
            for dim in [2, 3] {
                let (w, sigma, kappa) =
                    if dim == 2 { lattice_sums::<2>(kind, hdx) } else { lattice_sums::<3>(kind, hdx) };
                println!(
                    "{dim}-D {kind:?} h/dx {hdx}: σ = {sigma:.6}, κ = {kappa:.6}; worst |ΣVW−σ|/σ {:.1e}, \
                     |ΣV∇W|/ΣV|∇W| {:.1e}, |ΣVW_norm−1| {:.1e}, |κ_k−κ|/κ {:.1e}",
                    w[0], w[1], w[2], w[3]
                );
                // Round-off of sums of ≲ 300 terms (see the module doc).
                assert!(w[0] < 1e-12 && w[2] < 1e-12 && w[3] < 1e-12, "{dim}-D {kind:?} {hdx}: {w:?}");
                // ΣV∇W cancels in pairs ±r on the lattice; the residue is the rounding of
                // x_i − x_j relative to |r| (≈ ε |x|/dx ≈ 1e-15).
                assert!(w[1] < 1e-12, "{dim}-D {kind:?} {hdx}: ΣV∇W = {}", w[1]);
                // Independently of LatticeConstants: the lattice sums are quadratures of
                // ∫W dV = 1 and ∫F x² dV = −1 (the continuous kernel's normalisation).
                // Measured worst: σ = 1.0105 and κ = 0.9739 (Wendland, h/dx 1.3, 2-D); the
                // bounds 1.2 % and 3 % sit just above, so that a kernel constant off by
                // 2 % (7/(4π) → 7/(4.1π)) fails here.
                assert!(
                    (sigma - 1.0).abs() < 0.012 && (kappa - 1.0).abs() < 0.03,
                    "{dim}-D {kind:?} {hdx}: σ {sigma} κ {kappa}"
                );
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 2. Density.

/// (worst |ρ/ρ_expected − 1| over the interior, mean ρ/ρ0) on a lattice of spacing
/// dx/`squeeze` with m = ρ0 dx^D, lattice normalisation on; ρ_expected is ρ0 times
/// squeeze^D σ(spacing)/σ(dx), the lattice sum at the new spacing over the normalisation.
fn density_of_lattice<const D: usize>(kind: KernelKind, hdx: f64, squeeze: f64) -> (f64, f64) {
    let p = params(kind, hdx, true);
    let spacing = DX / squeeze;
    let raw = p.kernel(D);
    let ratio = squeeze.powi(D as i32) * LatticeConstants::measure_normalised(&raw, spacing, D).sigma
        / LatticeConstants::measure_normalised(&raw, DX, D).sigma;
    let mut b = Block::<D>::new(p, spacing, 3);
    b.solver.refresh_density();
    let ps = b.solver.particles();
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
    for i in 0..ps.len() {
        if b.interior[i] {
            worst = worst.max((ps.rho[i] / (RHO0 * ratio) - 1.0).abs());
            sum += ps.rho[i] / RHO0;
            n += 1;
        }
    }
    (worst, sum / n as f64)
}

#[test]
fn density_of_rest_and_compressed_lattice() {
    for kind in KERNELS {
        for hdx in H_OVER_DX {
            for dim in [2usize, 3] {
                let run = |s| {
                    if dim == 2 { density_of_lattice::<2>(kind, hdx, s) } else { density_of_lattice::<3>(kind, hdx, s) }
                };
                let (rest_err, rest) = run(1.0);
                let (sq_err, squeezed) = run(1.02);
                let nominal = 1.02f64.powi(dim as i32) - 1.0;
                let rise = squeezed - 1.0;
                println!(
                    "{dim}-D {kind:?} h/dx {hdx}: rest ⟨ρ⟩/ρ0 − 1 = {:.1e}; 2 % compressed: rise {rise:.5} \
                     vs (1.02^D − 1) = {nominal:.5} (ratio {:.4}); worst deviation from the lattice prediction {sq_err:.1e}",
                    rest - 1.0,
                    rise / nominal
                );
                // normalised on the rest lattice: ⟨ρ⟩ = ρ0 to round-off
                assert!(rest_err < 1e-12 && (rest - 1.0).abs() < 1e-12, "{dim}-D {kind:?} {hdx}: rest {rest}");
                // compressed: exactly the lattice sum at the new spacing
                assert!(sq_err < 1e-12, "{dim}-D {kind:?} {hdx}: {sq_err}");
                // ≈ (1.02^D − 1): the number density rises by 1.02^D, and σ(h/spacing)
                // moves with h/spacing too, by −0.14 % (Wendland, h/dx 1.3, 2-D: the rise
                // is 0.966 of nominal) to +0.09 % (cubic spline, h/dx 1.4, 3-D: 1.016);
                // 10 % of the rise bounds both with room.
                assert!((rise / nominal - 1.0).abs() < 0.1, "{dim}-D {kind:?} {hdx}: rise {rise} vs {nominal}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 3. A compressed lattice gets positive pressure, an expanded one zero or negative.

struct Squeezed {
    /// Interior ⟨ρ⟩/ρ0 − 1, worst towards ρ0.
    rho_offset: f64,
    /// Interior p after one sweep: (min, max, worst relative error against
    /// −B/max(Σa, A0) with B = α(ρ0 − ρ)/Δt²).
    first: (f64, f64, f64),
    /// Interior p after `sweeps` sweeps: (min, max).
    last: (f64, f64),
}

fn squeezed_pressure<const D: usize>(
    kind: KernelKind,
    spacing_factor: f64,
    allow_negative: bool,
    sweeps: usize,
) -> Squeezed {
    let mut p = params(kind, 1.4, true);
    let (dt, alpha) = (5e-4, 2e-4);
    p.alpha = alpha;
    p.allow_negative_pressure = allow_negative;
    // β below the expanded lattice's density (≈ 0.97 in 3-D), so that the free-surface
    // rule cannot produce the zero pressure this test expects from the clamp.
    p.beta = 0.9;
    let mut b = Block::<D>::new(p, spacing_factor * DX, 3);
    let s = &mut b.solver;
    let g = Vector::<D>::ZERO;
    s.neighbours(&mut Local).expect("local");
    s.density_predict(&mut Local, g, dt).expect("local");
    s.source_sweep(&mut Local, g, dt).expect("local");
    let c = *s.constants();
    let ps = s.particles();
    let (mut first, mut rho_offset) = ((f64::INFINITY, f64::NEG_INFINITY, 0.0f64), f64::INFINITY);
    let mut expected_sign = 0.0;
    for_each_list(s.sub.blocks(), |i, nbrs| {
        if !b.interior[i] {
            return;
        }
        let off = ps.rho[i] / RHO0 - 1.0;
        if off.abs() < rho_offset.abs() {
            rho_offset = off;
        }
        let source = alpha * (RHO0 - ps.rho[i]) / (dt * dt); // u* = 0: no divergence part
        let mut expected = -source / sum_a(&c, &ps.pos, i, nbrs).max(c.a0);
        expected_sign = expected.signum();
        if !allow_negative {
            expected = expected.max(0.0);
        }
        let pi = ps.p[i];
        first.0 = first.0.min(pi);
        first.1 = first.1.max(pi);
        let err = if expected == 0.0 { pi.abs() } else { (pi / expected - 1.0).abs() };
        first.2 = first.2.max(err);
    });
    assert!(expected_sign != 0.0);
    for _ in 1..sweeps {
        s.pressure_sweep(&mut Local, g, dt).expect("local");
    }
    let ps = s.particles();
    let mut last = (f64::INFINITY, f64::NEG_INFINITY);
    for i in 0..ps.len() {
        if b.interior[i] {
            last = (last.0.min(ps.p[i]), last.1.max(ps.p[i]));
        }
    }
    Squeezed { rho_offset, first, last }
}

#[test]
fn compressed_lattice_gets_positive_pressure() {
    for kind in KERNELS {
        for dim in [2, 3] {
            let run = |f, neg| {
                if dim == 2 { squeezed_pressure::<2>(kind, f, neg, 5) } else { squeezed_pressure::<3>(kind, f, neg, 5) }
            };
            let c = run(0.99, false);
            let e = run(1.01, false);
            let n = run(1.01, true);
            for (what, r) in [("compressed", &c), ("expanded", &e), ("expanded, negative allowed", &n)] {
                println!(
                    "{dim}-D {kind:?} {what}: interior ⟨ρ⟩/ρ0 − 1 ≥ {:+.4} in magnitude; p after 1 sweep in [{:.4}, {:.4}] Pa \
                     (worst rel. error vs −B/Σa {:.1e}); after 5 sweeps in [{:.4}, {:.4}] Pa",
                    r.rho_offset, r.first.0, r.first.1, r.first.2, r.last.0, r.last.1
                );
            }
            // 1 % spacing change: ⟨ρ⟩ off by ≈ D %; the sign is what matters here.
            assert!(c.rho_offset > 0.005 && e.rho_offset < -0.005 && n.rho_offset < -0.005);
            // The first sweep from p = 0 is −B/Σa exactly (a ratio of two sums: 1e-10).
            for r in [&c, &e, &n] {
                assert!(r.first.2 < 1e-10, "{dim}-D {kind:?}: first sweep off by {}", r.first.2);
            }
            assert!(c.first.0 > 0.0 && c.last.0 > 0.0, "{dim}-D {kind:?}: compressed lattice p ≤ 0");
            assert!(c.last.0 >= c.first.0, "Jacobi from 0 with a positive source rises");
            assert!(
                e.first == (0.0, 0.0, 0.0) && e.last == (0.0, 0.0),
                "{dim}-D {kind:?}: expanded lattice not clamped"
            );
            assert!(
                n.first.1 < 0.0 && n.last.1 < 0.0,
                "{dim}-D {kind:?}: expanded lattice p ≥ 0 with negatives allowed"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------
// 4. Divergence of uniform and linear velocity fields.

/// For the velocity field u(x): the worst interior |div − expected| / scale and the
/// interior values of ⟨∇·u*⟩ = B Δt/ρ0 (α = 0, g = 0), recovered from the source-term
/// stage; `expected` gives the exact value at ⟨ρ_i⟩.
fn divergence<const D: usize>(
    params: Params,
    u: impl Fn(Vector<D>) -> Vector<D>,
    expected: impl Fn(&Constants, f64) -> f64,
    scale: f64,
) -> (f64, Vec<f64>) {
    let dt = 5e-4;
    let mut b = Block::<D>::new(params, DX, 3);
    let s = &mut b.solver;
    for i in 0..s.sub.particles.len() {
        let x = s.sub.particles.pos[i];
        s.sub.particles.vel[i] = u(x);
    }
    s.refresh_density();
    let c = *s.constants();
    let n = s.sub.n_owned();
    let (blocks, ps) = (s.sub.blocks(), &s.sub.particles);
    let mut rho = vec![0.0; n];
    let vel_star = run_stage(blocks, n, Vector::ZERO, |bl, out| {
        let r = &mut rho.clone()[bl.range()];
        stages::density_predict(&c, bl, &ps.kind, &ps.pos, &ps.vel, Vector::ZERO, dt, (r, out))
    });
    rho.copy_from_slice(&ps.rho[..n]);
    let parents: Vec<u32> = s.sub.parent_index().to_vec();
    let source = run_stage(blocks, n, 0.0, |bl, out| {
        let mut p_next = vec![0.0; bl.range().len()];
        stages::source_sweep(
            &c,
            bl,
            &ps.kind,
            &ps.pos,
            (&ps.vel, &vel_star),
            &rho,
            &ps.p,
            &parents,
            Vector::ZERO,
            dt,
            (out, &mut p_next),
        )
    });
    let (mut worst, mut values) = (0.0f64, Vec::new());
    for i in 0..n {
        if b.interior[i] {
            let div = source[i] * dt / RHO0;
            worst = worst.max((div - expected(&c, ps.rho[i])).abs() / scale);
            values.push(div);
        }
    }
    (worst, values)
}

#[test]
fn uniform_velocity_has_zero_divergence() {
    let u0 = [0.3, -0.7, 0.2];
    for kind in KERNELS {
        for hdx in H_OVER_DX {
            let h = hdx * DX;
            // scale |u|/h: the size of one term of the divergence sum
            let (w2, _) = divergence::<2>(params(kind, hdx, true), |_| unit(&u0), |_, _| 0.0, 0.76 / h);
            let (w3, _) = divergence::<3>(params(kind, hdx, true), |_| unit(&u0), |_, _| 0.0, 0.79 / h);
            println!("{kind:?} h/dx {hdx}: uniform u, worst |∇·u*| h/|u| = {w2:.1e} (2-D), {w3:.1e} (3-D)");
            // u_j − u_i = 0 exactly and the viscous term of a uniform field is exactly 0
            assert!(w2 < 1e-12 && w3 < 1e-12, "{kind:?} {hdx}: {w2} {w3}");
        }
    }
}

#[test]
fn linear_expansion_has_divergence_d_c() {
    let c0 = 0.5; // u = c x [1/s]
    for kind in KERNELS {
        for hdx in H_OVER_DX {
            for normalise in [true, false] {
                // ν = 0: the Morris term of a linear field vanishes only where the ρ_j of
                // all neighbours are equal, which fails within 2 r_c of the block's faces
                // (measured: it shifts interior ∇·u* by 1e-9 relative at ν = 1e-6).
                let inviscid = Params { nu: 0.0, ..params(kind, hdx, normalise) };
                let raw = params(kind, hdx, false).kernel(2);
                let raw3 = params(kind, hdx, false).kernel(3);
                // ⟨∇·u⟩_i = (m/ρ_i) Σ_j c (−r_ij)·F r_ij = (c ρ0/ρ_i) D κ on the lattice
                // (κ = 1 after normalisation).
                let exact = |c: &Constants, rho: f64, dim: usize| {
                    let kappa = if normalise {
                        1.0
                    } else {
                        let k = if dim == 2 { raw } else { raw3 };
                        LatticeConstants::measure_normalised(&k, DX, dim).kappa
                    };
                    c.rho0 / rho * dim as f64 * c0 * kappa
                };
                let (e2, d2) = divergence::<2>(inviscid.clone(), |x| x * c0, |c, r| exact(c, r, 2), 2.0 * c0);
                let (e3, d3) = divergence::<3>(inviscid, |x| x * c0, |c, r| exact(c, r, 3), 3.0 * c0);
                // the interior value farthest from D c, relative
                let off = |d: &[f64], dim: f64| {
                    d.iter().map(|v| v / (dim * c0) - 1.0).fold(0.0f64, |a, r| if r.abs() > a.abs() { r } else { a })
                };
                let (r2, r3) = (off(&d2, 2.0), off(&d3, 3.0));
                println!(
                    "{kind:?} h/dx {hdx} normalised {normalise}: ∇·u / (D c) − 1 = {r2:+.2e} (2-D), {r3:+.2e} (3-D); \
                     worst rel. error vs the lattice value D c κ ρ0/ρ: {e2:.1e}, {e3:.1e}"
                );
                // exact lattice value to round-off (x_j − x_i loses ε|x|/dx ≈ 1e-14)
                assert!(e2 < 1e-10 && e3 < 1e-10, "{kind:?} {hdx} {normalise}: {e2} {e3}");
                if normalise {
                    assert!(r2.abs() < 1e-10 && r3.abs() < 1e-10, "{kind:?} {hdx}: {r2} {r3}");
                } else {
                    // κ/σ of the raw lattice: 0.964 at worst (Wendland, h/dx 1.3, 2-D)
                    assert!(r2.abs() < 0.04 && r3.abs() < 0.04, "{kind:?} {hdx}: {r2} {r3}");
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 5. Gradient of a linear pressure field.

/// (worst |a − a_exact|/|b/ρ0| from the stage, worst |u/Δt − a|/|a| through
/// Solver::correct, a_x ρ0/(−b_x) measured) for p = a + b·x, ρ = ρ0.
fn pressure_gradient<const D: usize>(kind: KernelKind, hdx: f64, normalise: bool) -> (f64, f64, f64) {
    let (p0, bv) = (2000.0, [3000.0, 1500.0, -RHO0 * G]);
    let b_vec: Vector<D> = Vector(std::array::from_fn(|k| bv[3 - D + k]));
    let p = params(kind, hdx, normalise);
    let kappa = if normalise { 1.0 } else { LatticeConstants::measure_normalised(&p.kernel(D), DX, D).kappa };
    let mut blk = Block::<D>::new(p, DX, 3);
    let s = &mut blk.solver;
    let ps = &mut s.sub.particles;
    for i in 0..ps.len() {
        ps.p[i] = p0 + b_vec.dot(ps.pos[i]);
        ps.rho[i] = RHO0;
        ps.vel[i] = Vector::ZERO;
    }
    let c = *s.constants();
    let n = s.sub.n_owned();
    let (blocks, ps) = (s.sub.blocks(), &s.sub.particles);
    // no walls: the wall guard never acts
    let still = vec![Vector::ZERO; ps.len()];
    let mut p_over_rho2 = Vec::new();
    eisph_physics::correction::pressure_over_density2((None, false), &ps.p, &ps.rho, &mut p_over_rho2);
    // from rest (u* = u_n = 0, the output's start) over Δt = 1 the new velocity is the
    // acceleration, bit for bit
    let acc = run_stage(blocks, n, Vector::ZERO, |bl, out| {
        let (mut cuts, start) = ([GuardCuts::default()], [bl.range().start]);
        let mut accel2 = vec![0.0; out.len()];
        eisph_physics::correction::pressure_acceleration(
            &c,
            bl,
            &ps.kind,
            &ps.pos,
            &ps.rho,
            (&ps.p, &p_over_rho2),
            &still,
            1.0,
            ((out, &mut accel2), (PerBlock::new(&mut cuts, &start), Optional(None))),
        );
        assert_eq!(cuts[0], GuardCuts::default());
    });
    // −(1/ρ)∇p: the symmetric sum is Σ_j m (p_i + p_j)/ρ0² F r_ij = κ b/ρ0 on the lattice.
    let exact = b_vec * (-kappa / RHO0);
    let scale = b_vec.norm() / RHO0;
    let (mut worst, mut measured) = (0.0f64, 0.0);
    for i in 0..n {
        if blk.interior[i] {
            worst = worst.max((acc[i] - exact).norm() / scale);
            measured = acc[i][0] * RHO0 / -b_vec[0];
        }
    }
    // The same through the solver: u* = 0 (at rest, g = 0), then u = −Δt ⟨∇p/ρ⟩.
    let dt = 1e-6;
    s.density_predict(&mut Local, Vector::ZERO, dt).expect("local");
    // the pass also sums ⟨ρ⟩; keep ρ = ρ0 of the stage check
    s.sub.particles.rho.iter_mut().for_each(|r| *r = RHO0);
    s.correct(dt).expect("finite");
    let ps = s.particles();
    let mut worst_solver = 0.0f64;
    for i in 0..n {
        if blk.interior[i] {
            worst_solver = worst_solver.max((ps.vel[i] * (1.0 / dt) - acc[i]).norm() / acc[i].norm());
        }
    }
    (worst, worst_solver, measured)
}

#[test]
fn gradient_of_linear_pressure_is_exact() {
    for kind in KERNELS {
        for hdx in H_OVER_DX {
            for normalise in [true, false] {
                let kappa2 = LatticeConstants::measure_normalised(&params(kind, hdx, false).kernel(2), DX, 2).kappa;
                let kappa3 = LatticeConstants::measure_normalised(&params(kind, hdx, false).kernel(3), DX, 3).kappa;
                let (e2, s2, m2) = pressure_gradient::<2>(kind, hdx, normalise);
                let (e3, s3, m3) = pressure_gradient::<3>(kind, hdx, normalise);
                println!(
                    "{kind:?} h/dx {hdx} normalised {normalise}: −(ρ0/b)⟨∇p/ρ⟩ = {m2:.8} (2-D, κ = {kappa2:.6}), \
                     {m3:.8} (3-D, κ = {kappa3:.6}); worst rel. error vs −κb/ρ0 {e2:.1e}, {e3:.1e}; \
                     Solver::correct vs stage {s2:.1e}, {s3:.1e}"
                );
                // p_i + p_j = 2p_i − b·r_ij: the 2p_i part cancels by symmetry with error
                // ε (p_i/|b| dx) ≈ 1e-14; 1e-10 bounds it.
                assert!(e2 < 1e-10 && e3 < 1e-10, "{kind:?} {hdx} {normalise}: {e2} {e3}");
                // u = u* + Δt a with u* = 0, then u/Δt: two roundings
                assert!(s2 < 1e-12 && s3 < 1e-12, "{kind:?} {hdx} {normalise}: solver {s2} {s3}");
                if normalise {
                    assert!((m2 - 1.0).abs() < 1e-10 && (m3 - 1.0).abs() < 1e-10);
                } else {
                    // the raw gradient is κ times the exact one, κ within 4 % of 1
                    assert!((m2 - kappa2).abs() < 1e-10 && (m3 - kappa3).abs() < 1e-10);
                    assert!((m2 - 1.0).abs() < 0.04 && (m3 - 1.0).abs() < 0.04);
                }
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 6. A hydrostatic field is a fixed point of the sweep.

/// Worst interior |p_new − p_old| / (ρ0 g H) after one sweep from p = ρ0 g (H − z).
fn hydrostatic_sweep<const D: usize>(kind: KernelKind, hdx: f64, normalise: bool) -> f64 {
    let mut p = params(kind, hdx, normalise);
    p.gravity = G;
    // A0 is the Σa of a full neighbourhood: it must not bias interior particles.
    p.ghost_surface = true;
    let dt = 5e-4;
    let mut b = Block::<D>::new(p, DX, 3);
    let top = b.extent + DX; // above the block: p > 0 everywhere
    let s = &mut b.solver;
    let g = Vector::<D>::vertical(-G);
    for i in 0..s.sub.particles.len() {
        let z = s.sub.particles.pos[i].z();
        s.sub.particles.p[i] = RHO0 * G * (top - z);
    }
    let before = s.particles().p.clone();
    // u* = Δt g, the same for every particle: ∇·u* = 0; α = 0: B = 0.
    s.density_predict(&mut Local, g, dt).expect("local");
    s.source_sweep(&mut Local, g, dt).expect("local");
    let ps = s.particles();
    let mut worst = 0.0f64;
    for i in 0..ps.len() {
        if b.interior[i] {
            worst = worst.max((ps.p[i] - before[i]).abs() / (RHO0 * G * top));
        }
    }
    worst
}

#[test]
fn hydrostatic_pressure_is_a_fixed_point_of_the_sweep() {
    for kind in KERNELS {
        for hdx in H_OVER_DX {
            for normalise in [true, false] {
                let w2 = hydrostatic_sweep::<2>(kind, hdx, normalise);
                let w3 = hydrostatic_sweep::<3>(kind, hdx, normalise);
                println!(
                    "{kind:?} h/dx {hdx} normalised {normalise}: worst |Δp|/(ρ0 g H) after a sweep {w2:.1e} (2-D), {w3:.1e} (3-D)"
                );
                // Σ a_ij (p_j − p_i) = −ρ0 g Σ a_ij (z_j − z_i) = 0 by symmetry; rounding
                // of p ≈ ρ0 g H: a few ε.
                assert!(w2 < 1e-12 && w3 < 1e-12, "{kind:?} {hdx} {normalise}: {w2} {w3}");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// 7. Dummy pressures in a tank.

/// (dummies checked, of which behind a dry (p = 0) wall particle, of which below it (where
/// p_w + ρ0 g Δz would be positive), worst error / (ρ0 g H)).
fn dummy_pressures<const D: usize>(fluid: &[f64], tank: &[f64]) -> (usize, usize, usize, f64) {
    let mut p = params(KernelKind::WendlandC2, 1.3, true);
    p.gravity = G;
    let dt = 5e-4;
    let layers = wall_layers(p.kernel(D).support(), DX);
    let mut builder = Builder::<D>::new(DX, layers);
    builder.fluid_block(&Aabb { min: Vector::ZERO, max: unit(fluid) }, &[]).unwrap();
    builder.tank(&Aabb { min: Vector::ZERO, max: unit(tank) }).unwrap();
    let ps = builder.finish();
    let pad = Vector([(layers + 2) as f64 * DX; D]);
    let mut s = Solver::new(p, ps, Vector::ZERO, Vector::ZERO - pad, unit::<D>(tank) + pad);
    // A previous pressure that is hydrostatic below `wet` under the fluid block, with a
    // horizontal trend added, and 0 above it and over the dry floor beyond the block:
    // dummies behind dry wall particles must get 0, also under the dry floor.
    let wet = 0.6 * fluid[D - 1];
    let scale = RHO0 * G * tank[D - 1];
    let g = Vector::<D>::vertical(-G);
    for i in 0..s.sub.particles.len() {
        let x = s.sub.particles.pos[i];
        s.sub.particles.p[i] =
            if x.z() < wet && x[0] < fluid[0] { RHO0 * G * (wet - x.z()) + 300.0 * (1.0 + x[0]) } else { 0.0 };
    }
    let before = s.particles().p.clone();
    s.density_predict(&mut Local, g, dt).expect("local");
    s.source_sweep(&mut Local, g, dt).expect("local");
    let ps = s.particles();
    let by_id: HashMap<u64, usize> = ps.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
    let (mut n, mut dry, mut dry_below, mut worst) = (0, 0, 0, 0.0f64);
    for d in 0..ps.len() {
        if ps.kind[d] != Kind::Dummy {
            continue;
        }
        let w = by_id[&ps.parent[d]];
        assert_eq!(ps.kind[w], Kind::Wall);
        assert_eq!(s.sub.parent_index()[d] as usize, w, "dummy {} linked to the wrong wall particle", ps.id[d]);
        let expected = if before[w] == 0.0 {
            dry += 1;
            dry_below += usize::from(ps.pos[d].z() < ps.pos[w].z());
            0.0
        } else {
            before[w] + RHO0 * G * (ps.pos[w].z() - ps.pos[d].z())
        };
        worst = worst.max((ps.p[d] - expected).abs() / scale);
        n += 1;
    }
    (n, dry, dry_below, worst)
}

#[test]
fn dummies_take_wall_pressure_plus_hydrostatic_difference() {
    let (n2, dry2, below2, w2) = dummy_pressures::<2>(&[0.4, 0.3], &[0.8, 0.5]);
    let (n3, dry3, below3, w3) = dummy_pressures::<3>(&[0.2, 0.2, 0.16], &[0.3, 0.26, 0.3]);
    println!(
        "dummies: 2-D {n2} ({dry2} behind dry walls, {below2} of them below), worst error {w2:.1e} ρ0gH; \
         3-D {n3} ({dry3} dry, {below3} below), {w3:.1e}"
    );
    // both branches are exercised, the dry one where it differs from p_w + ρ0 g Δz
    assert!(below2 > 0 && n2 > dry2 && below3 > 0 && n3 > dry3);
    // one addition of ρ0 g Δz to p_w: one rounding of ρ0 g H
    assert!(w2 < 1e-14 && w3 < 1e-14, "{w2} {w3}");
}

// ---------------------------------------------------------------------------------------
// 7b. Extrapolated wall pressure and the wall guard.

/// Worst |p_w − max(0, ρ0 g (H − z_w))| / (ρ0 g H) over the wet wall particles of a tank
/// after one sweep from the hydrostatic fluid pressure ρ0 g (H − z), and how many of them
/// sit above the surface (where the clamp acts); dry wall particles must get 0.
fn extrapolated_wall_pressures<const D: usize>(fluid: &[f64], tank: &[f64]) -> (f64, usize, usize) {
    let mut p = params(KernelKind::WendlandC2, 1.4, true);
    p.gravity = G;
    let layers = wall_layers(p.kernel(D).support(), DX);
    let mut builder = Builder::<D>::new(DX, layers);
    builder.fluid_block(&Aabb { min: Vector::ZERO, max: unit(fluid) }, &[]).unwrap();
    builder.tank(&Aabb { min: Vector::ZERO, max: unit(tank) }).unwrap();
    let pad = Vector([(layers + 2) as f64 * DX; D]);
    let mut s = Solver::new(p, builder.finish(), Vector::ZERO, Vector::ZERO - pad, unit::<D>(tank) + pad);
    let surface = fluid[D - 1];
    for i in 0..s.sub.particles.len() {
        let fluid = s.sub.particles.kind[i] == Kind::Fluid;
        s.sub.particles.p[i] = if fluid { RHO0 * G * (surface - s.sub.particles.pos[i].z()) } else { 0.0 };
    }
    let g = Vector::<D>::vertical(-G);
    s.density_predict(&mut Local, g, 1e-4).expect("local");
    s.source_sweep(&mut Local, g, 1e-4).expect("local");
    let ps = s.particles();
    let (mut worst, mut above, mut wet) = (0.0f64, 0, 0);
    for_each_list(s.sub.blocks(), |i, nbrs| {
        if ps.kind[i] != Kind::Wall {
            return;
        }
        if !nbrs.iter().any(|&j| ps.kind[j as usize] == Kind::Fluid) {
            assert_eq!(ps.p[i], 0.0, "a dry wall particle has no pressure");
            return;
        }
        wet += 1;
        let depth = surface - ps.pos[i].z();
        above += usize::from(depth < 0.0);
        worst = worst.max((ps.p[i] - RHO0 * G * depth.max(0.0)).abs() / (RHO0 * G * surface));
    });
    (worst, wet, above)
}

#[test]
fn extrapolated_walls_carry_the_hydrostatic_pressure() {
    let (w2, n2, above2) = extrapolated_wall_pressures::<2>(&[0.4, 0.3], &[0.4, 0.5]);
    let (w3, n3, above3) = extrapolated_wall_pressures::<3>(&[0.2, 0.2, 0.16], &[0.2, 0.26, 0.3]);
    println!(
        "extrapolated walls: 2-D {n2} wet ({above2} above the surface), worst {w2:.1e} ρ0gH; 3-D {n3} ({above3}), {w3:.1e}"
    );
    assert!(above2 > 0 && above3 > 0, "wall particles above the surface are exercised");
    // each term p_f + ρ0 g (z_f − z_w) is ρ0 g (H − z_w): a Shepard mean of equal values
    assert!(w2 < 1e-12 && w3 < 1e-12, "{w2} {w3}");
}

/// One fluid particle at height `z0` above a tank floor (face at z = 0) moving at `w`
/// vertically for Δt: its height and vertical speed after the correction, and the count
/// of guarded particles.
fn guarded_fall(z0: f64, w: f64, dt: f64) -> (f64, f64, usize) {
    // no viscosity: the wall particles at rest would slow it
    let mut p = params(KernelKind::WendlandC2, 1.4, true);
    p.nu = 0.0;
    let layers = wall_layers(p.kernel(2).support(), DX);
    let mut builder = Builder::<2>::new(DX, layers);
    builder.tank(&Aabb { min: Vector::ZERO, max: Vector([0.2, 0.2]) }).unwrap();
    let mut ps = builder.finish();
    ps.push(Particle {
        id: 1 << 40,
        kind: Kind::Fluid,
        pos: Vector([0.1, z0]),
        vel: Vector([0.0, w]),
        rho: 0.0,
        p: 0.0,
        parent: 1 << 40,
    });
    let pad = Vector([(layers + 2) as f64 * DX; 2]);
    let mut s = Solver::new(p, ps, Vector::ZERO, Vector::ZERO - pad, Vector([0.2, 0.2]) + pad);
    s.density_predict(&mut Local, Vector::ZERO, dt).expect("local");
    s.source_sweep(&mut Local, Vector::ZERO, dt).expect("local");
    let stats = s.correct(dt).expect("finite");
    let ps = s.particles();
    let i = (0..ps.len()).find(|&i| ps.kind[i] == Kind::Fluid).expect("the fluid particle");
    (ps.pos[i].z(), ps.vel[i].z(), stats.guarded)
}

#[test]
fn wall_guard_stops_fluid_at_the_wall_face() {
    let dt = 1e-3;
    // 2 m/s towards the floor from 0.05 dx above its face: stops on the face
    let (z, w, n) = guarded_fall(0.05 * DX, -2.0, dt);
    println!("guarded fall: z = {z:.3e} m, w = {w:.4} m/s, {n} guarded");
    assert_eq!(n, 1);
    assert!(z.abs() < 1e-15, "stops on the face, not behind it: z = {z}");
    assert!((w + 0.05 * DX / dt).abs() < 1e-9, "keeps the speed that brings it to the face: {w}");
    // already behind the face: it may not go deeper, and is not pushed out
    let (z, w, n) = guarded_fall(-0.1 * DX, -2.0, dt);
    assert_eq!((n, w), (1, 0.0));
    assert_eq!(z, -0.1 * DX);
    // moving away, or far from the wall: untouched
    assert_eq!(guarded_fall(0.05 * DX, 2.0, dt), (0.05 * DX + 2.0 * dt, 2.0, 0));
    assert_eq!(guarded_fall(3.0 * DX, -2.0, dt), (3.0 * DX - 2.0 * dt, -2.0, 0));
}

/// One fluid particle in the corner between a tank's fixed floor (face z = 0) and a paddle
/// standing on it (face x = 0.05 m) that moves along +x at its crest speed U: it starts
/// at `(x0, z0)` with velocity `(U + du, w)` and is taken through one step. Its position
/// and velocity after the step, the paddle's U and the count of guarded particles.
fn guarded_in_a_paddle_corner((x0, z0): (f64, f64), (du, w): (f64, f64)) -> ([f64; 2], [f64; 2], f64, usize) {
    let dt = 2.5e-4;
    let mut p = params(KernelKind::WendlandC2, 1.4, true);
    p.nu = 0.0;
    p.time_step = TimeStepPolicy::Fixed { dt };
    let layers = wall_layers(p.kernel(2).support(), DX);
    let mut builder = Builder::<2>::new(DX, layers);
    builder.tank(&Aabb { min: Vector::ZERO, max: Vector([0.2, 0.2]) }).unwrap();
    let mut ps = builder.finish();
    let paddle =
        geometry::BoxWalls::obstacle(&Aabb { min: Vector::ZERO, max: Vector([0.05, 0.1]) }, true, DX, layers, 1 << 30)
            .unwrap();
    paddle.generate_all(&mut ps);
    // started so that t = Δt is the crest's time, when the paddle is fastest (θ = 0: X is
    // half the stroke)
    let at_rest = piston::PistonMotion::solitary(0.04, 0.2, 9.81, 0.0);
    let (k, c) = at_rest.wave();
    let crest = (piston::PHASE + 0.5 * k * at_rest.stroke()) / (k * c);
    let motion = piston::PistonMotion::solitary(0.04, 0.2, 9.81, dt - crest);
    let u = motion.velocity(dt);
    // the paddle already moves at U (at the crest its acceleration is 0)
    for i in 0..ps.len() {
        if paddle.ids().contains(&ps.id[i]) {
            ps.vel[i] = Vector([motion.velocity(0.0), 0.0]);
        }
    }
    ps.push(Particle {
        id: 1 << 40,
        kind: Kind::Fluid,
        pos: Vector([x0, z0]),
        vel: Vector([u + du, w]),
        rho: 0.0,
        p: 0.0,
        parent: 1 << 40,
    });
    let pad = Vector([(layers + 2) as f64 * DX; 2]);
    let mut s = Solver::new(p, ps, Vector::ZERO, Vector::ZERO - pad, Vector([0.2, 0.2]) + pad);
    s.set_moving_walls(vec![piston::MovingWalls { ids: paddle.ids(), motion }]);
    let stats = s.step().expect("finite");
    let ps = s.particles();
    let i = (0..ps.len()).find(|&i| ps.kind[i] == Kind::Fluid).expect("the fluid particle");
    (ps.pos[i].0, ps.vel[i].0, u, stats.guarded)
}

#[test]
fn wall_guard_holds_fluid_on_a_fixed_floor_in_front_of_a_moving_paddle() {
    // pushed along the floor at the paddle's speed while sinking, 0.05 dx behind the
    // floor's face and 0.02 dx in front of the paddle's (cases/piston_solitary_2d's corner
    // particle at t = 1.5 s): one normal averaged over paddle and floor, (0.8, 0.6), with
    // the speed taken relative to a floor particle read it as leaving the wall (the
    // obstacle's outer wall layer lies on its box, the face dx/2 outside)
    let (x0, z0) = (0.05 + 0.52 * DX, -0.05 * DX);
    let ([x, z], [ux, uz], u, n) = guarded_in_a_paddle_corner((x0, z0), (0.0, -0.02));
    println!(
        "paddle corner: U = {u:.4} m/s, after a step x − x0 = {:.3e} m, z = {z:.3e} m, u = ({ux:.4}, {uz:.4}), {n} guarded",
        x - x0
    );
    assert!(u > 0.2, "the paddle moves: U = {u}");
    assert_eq!(n, 1);
    // it stops sinking, to the floor's kernel normal (tilted by ~1e-3 where the particle
    // sits 0.02 dx off the floor's lattice: u_z ≥ −1e-3 u_x)
    assert!(uz > -0.02 * 0.05 && z - z0 > -0.02 * 0.05 * 2.5e-4, "sinks on into the floor: u_z = {uz}, z = {z}");
    // and goes on with the paddle, not thrown off it by the paddle's tilted normal
    assert!((ux - u).abs() < 1e-3, "u_x = {ux}, U = {u}");
    // a particle leaving both walls is untouched
    let ([_, _], [ux, uz], u, n) = guarded_in_a_paddle_corner((x0 + 0.3 * DX, 0.5 * DX), (0.1, 0.3));
    println!("leaving both: u = ({ux:.6}, {uz:.6}) for ({:.6}, 0.3), {n} guarded", u + 0.1);
    assert_eq!(n, 0);
    assert!((ux - (u + 0.1)).abs() < 1e-6 && (uz - 0.3).abs() < 1e-6, "({ux}, {uz})");
}

// ---------------------------------------------------------------------------------------
// 8. Determinism across threads and block sizes.

/// A 2-D dam break: a 0.4 m × 0.4 m column at the left of a 1.6 m tank, two sweeps a step.
fn dam_break_solver() -> Solver<2> {
    dam_break_solver_with(|_| {})
}

/// [`dam_break_solver`] with its parameters changed by `change`.
fn dam_break_solver_with(change: impl FnOnce(&mut Params)) -> Solver<2> {
    let dx = 0.01;
    let mut p = params(KernelKind::WendlandC2, 1.4, true);
    p.dx = dx;
    p.gravity = G;
    p.alpha = 2e-4;
    p.sweeps = 2;
    p.ghost_surface = true;
    change(&mut p);
    let layers = wall_layers(p.kernel(2).support(), dx);
    let mut builder = Builder::<2>::new(dx, layers);
    builder.fluid_block(&Aabb { min: Vector::ZERO, max: Vector([0.4, 0.4]) }, &[]).unwrap();
    builder.tank(&Aabb { min: Vector::ZERO, max: Vector([1.6, 0.8]) }).unwrap();
    let pad = Vector([0.1, 0.1]);
    Solver::new(p, builder.finish(), Vector::ZERO, Vector::ZERO - pad, Vector([1.6, 0.8]) + pad)
}

/// 100 steps of [`dam_break_solver`]; the state sorted by id as bits, and the last step's
/// maximum speed.
fn dam_break(parallel: bool, block_size: usize) -> (State, f64) {
    let mut s = dam_break_solver();
    s.sub.set_parallel(parallel);
    s.sub.set_block_size(block_size);
    let mut speed = 0.0;
    for _ in 0..100 {
        speed = s.step().expect("stable").max_speed;
    }
    assert!(s.sub.blocks().len() >= 2 || block_size > s.sub.n_owned(), "the run must be split into blocks");
    (state_by_id(s.particles()), speed)
}

/// The two-pass step (eisph_physics::fused) differs from the three-pass one only in where
/// the viscous term sits: without viscosity the two are the same bits over 60 steps of a
/// collapsing column (K = 2, so a sweep follows the merged pass), and with it they differ.
#[test]
fn the_two_pass_step_is_the_three_pass_step_without_viscosity() {
    let run = |two_pass: bool, nu: f64| {
        let mut s = dam_break_solver_with(|p| {
            p.two_pass = two_pass;
            p.nu = nu;
        });
        for _ in 0..60 {
            s.step().expect("stable");
        }
        state_by_id(s.particles())
    };
    assert!(run(false, 0.0) == run(true, 0.0), "two passes against three without viscosity");
    assert!(run(false, 1e-3) != run(true, 1e-3), "the viscous term's place should change the bits");
}

/// The run's wrap-up frees the lists and the step's scratch; `neighbours` makes them again,
/// and the steps after are the same bits as without the release.
#[test]
fn released_step_buffers_come_back_the_same() {
    let mut kept = dam_break_solver();
    let mut released = dam_break_solver();
    for s in [&mut kept, &mut released] {
        for _ in 0..20 {
            s.step().expect("stable");
        }
    }
    let bytes = |s: &Solver<2>, what: &str| s.memory().iter().filter(|m| m.0 == what).map(|m| m.1).sum::<usize>();
    assert!(bytes(&released, "neighbour lists") > 0 && bytes(&released, "stage scratch") > 0);
    released.release_step_buffers();
    assert_eq!(bytes(&released, "neighbour lists"), 0);
    assert_eq!(bytes(&released, "stage scratch"), 0);
    assert_eq!(bytes(&released, "dummy links"), 0);
    released.neighbours(&mut Local).expect("local");
    for s in [&mut kept, &mut released] {
        for _ in 0..20 {
            s.step().expect("stable");
        }
    }
    assert!(state_by_id(released.particles()) == state_by_id(kept.particles()), "not the same bits");
}

#[test]
#[should_panic(expected = "neighbours() first")]
fn a_step_after_the_release_needs_the_lists_again() {
    let mut s = dam_break_solver();
    s.release_step_buffers();
    let _ = s.step();
}

#[test]
fn steps_are_bitwise_identical_across_threads_and_blocks() {
    let pool = |n| rayon::ThreadPoolBuilder::new().num_threads(n).build().expect("pool");
    let (reference, speed) = dam_break(false, 1024);
    println!("dam break: {} particles, |u|max {speed:.3} m/s after 100 steps", reference.len());
    // free fall over 0.05 s reaches 0.49 m/s: the run did move
    assert!(speed > 0.3, "{speed}");
    let runs = [
        ("serial, blocks of 64", dam_break(false, 64).0),
        ("1 thread", pool(1).install(|| dam_break(true, 1024).0)),
        ("2 threads", pool(2).install(|| dam_break(true, 1024).0)),
        ("2 threads, blocks of 64", pool(2).install(|| dam_break(true, 64).0)),
        ("4 threads, blocks of 64", pool(4).install(|| dam_break(true, 64).0)),
        ("default pool, blocks of 64", dam_break(true, 64).0),
    ];
    for (what, state) in runs {
        assert_eq!(state.len(), reference.len(), "{what}");
        let differ = state.iter().zip(&reference).filter(|(a, b)| a != b).count();
        println!("{what}: {differ} particles differ from the serial run");
        assert_eq!(differ, 0, "{what}: not bitwise identical");
    }
}
