//! Stage 5 of the step, first half: the pressure acceleration of fluid particles, the
//! wall guard that keeps their centres off the walls, and the particle shift.
//!
//! The pressure gradient has two forms (`[pressure] gradient`, [`PressureGradient`]);
//! r_ij = x_i − x_j, ∇W_ij = F_ij r_ij as in [`crate::stages`], V = m/ρ0 = dx^D:
//!
//! ```text
//! symmetric (default)  a_i = −Σ_j m (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij
//! corrected            a_i = −(1/ρ0) M_i⁻¹ Σ_j V (p_j − p_i) ∇W_ij,
//!                      M_i = Σ_j V (x_j − x_i) ⊗ ∇W_ij = −V Σ_j F_ij r_ij ⊗ r_ij
//! ```
//!
//! The symmetric form conserves momentum, and its zeroth-order error p_i Σ_j m ∇W_ij/ρ_i²
//! pushes apart particles that crowd. The corrected form (kernel-gradient correction,
//! Bonet & Lok 1999; Khayyer, Gotoh & Shao 2008 for projection SPH) is exact for a pressure
//! linear in space on any arrangement of the neighbours — M_i = I on the rest lattice,
//! where W is normalised ([`crate::lattice`]) — but does not conserve momentum. Where M_i
//! says nothing reliable, on the free surface (⟨ρ_i⟩ < β ρ0: p_i = 0 and the support is
//! cut) or where det M_i < [`CORRECTED_DET_MIN`] (a splash, a sheet one particle thick),
//! the corrected form falls back to the symmetric one. Walls and dummies take part in both
//! forms with the pressure the sweep gave them (extrapolated from the fluid, so a fluid
//! row next to a wall sees a pressure field linear across it and the corrected gradient
//! there is the Neumann condition's ρ0 a·n).

use crate::neighbours::BlockNeighbours;
use crate::outputs::{Optional, PerBlock};
use crate::pairs::Pairs;
use crate::particles::Kind;
use crate::shifting::ShiftSums;
use crate::stages::{Constants, PressureGradient};
use crate::vector::Vector;
use eisph_runtime::pool::on_pool;
use rayon::ThreadPool;
use rayon::prelude::*;

/// The smallest det(M_i) (1 on the rest lattice) at which the corrected gradient is used.
/// Measured on cases/dam_break_2d_marrone (H/dx = 40): with 0.25 the impact on the far wall
/// goes unstable (Δt collapses at t = 0.71 s), with 0.6 the sensors' RMS against De Courcy
/// doubles (P1 0.24 ρgH); 0.9 keeps it to rows whose support is nearly full and regular.
pub const CORRECTED_DET_MIN: f64 = 0.9;

/// p/ρ² of every stored particle, the term the correction's symmetric gradient reads per
/// pair (computed once per particle instead of once per pair).
pub fn pressure_over_density2(on: (Option<&ThreadPool>, bool), p: &[f64], rho: &[f64], out: &mut Vec<f64>) {
    out.clear();
    let of = |(&p, &rho): (&f64, &f64)| p / (rho * rho);
    on_pool(on, |parallel| {
        if parallel { out.par_extend(p.par_iter().zip(rho).map(of)) } else { out.extend(p.iter().zip(rho).map(of)) }
    });
}

/// The outputs of [`pressure_acceleration`]: (u, |a|²) and (the guard's cuts, the shift).
pub type CorrectionOut<'a, const D: usize> =
    ((&'a mut [Vector<D>], &'a mut [f64]), (PerBlock<'a, GuardCuts>, Optional<'a, Vector<D>>));

/// What the wall guard did in a block of [`pressure_acceleration`] (its figures only, so
/// one per block rather than a value per particle): how many fluid particles it limited,
/// and the one whose normal speed it cut most (storage index, the first of equals) with
/// that cut [m/s].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuardCuts {
    pub count: usize,
    pub most: Option<(usize, f64)>,
}

impl GuardCuts {
    /// The guard took `cut` off particle `i`'s normal speed (0: it did nothing).
    fn add(&mut self, i: usize, cut: f64) {
        if cut > 0.0 {
            self.count += 1;
            if self.most.is_none_or(|(_, most)| cut > most) {
                self.most = Some((i, cut));
            }
        }
    }

    /// These cuts followed by `later`'s (particles after these).
    pub fn then(self, later: GuardCuts) -> Self {
        let later_most = later.most.is_some_and(|(_, m)| self.most.is_none_or(|(_, here)| m > here));
        GuardCuts { count: self.count + later.count, most: if later_most { later.most } else { self.most } }
    }
}

/// Stage 5, first half: the acceleration of fluid particles over the step, −⟨∇p/ρ⟩ (in
/// the scene's [`PressureGradient`]: the symmetric form from [`pressure_over_density2`],
/// the corrected one from the pressures themselves) limited by the wall guard below, and
/// their new velocity u = u* + Δt a. The first output holds the velocity at the start of
/// the step and receives u (walls and dummies keep theirs, and no other particle's is
/// read); the second receives |(u − u_n)/Δt|² (0 for walls and dummies), the third the
/// block's [`GuardCuts`], the fourth the particle shift when shifting is on.
///
/// Wall guard (no penetration of the wall face): a fluid particle whose new centre
/// x + Δt u would come closer than dx/2 to the wall particle layer — behind the wall's
/// face — keeps only the part of its normal velocity that brings it to the face, and none
/// while it is there:
///
/// ```text
/// n = −Σ_b ∇W_ib / |Σ_b ∇W_ib| (b: wall and dummy neighbours; into the fluid),
/// d = (x_i − x_w)·n (w: the nearest wall particle),
/// (u − u*_w)·n ← max((u − u*_w)·n, min(0, (dx/2 − d)/Δt))   (u*_w: w's velocity at the end
///                                                           of the step, 0 for fixed walls)
/// ```
///
/// Where the boundary neighbours do not all move alike (a moving wall next to a fixed
/// one) the guard is applied once per velocity, each body with its own n, w and u*_w
/// (`guard_each_body`); elsewhere, and so in every case without moving walls, it is the
/// one constraint above.
///
/// The pressure holds fluid off the walls wherever it acts; free-surface particles have
/// p = 0 and nothing but this guard stops a thin jet thrown against a wall
/// (cases/dam_break_2d_marrone: a sheet running up the far wall put one centre 0.58 dx
/// behind its face).
#[allow(clippy::too_many_arguments)]
pub fn pressure_acceleration<const D: usize>(
    c: &Constants,
    nb: &BlockNeighbours,
    kind: &[Kind],
    pos: &[Vector<D>],
    rho: &[f64],
    (p, p_over_rho2): (&[f64], &[f64]),
    vel_star: &[Vector<D>],
    dt: f64,
    ((vel_out, accel2_out), (mut cuts_out, mut shift_out)): CorrectionOut<'_, D>,
) {
    let k = &c.kernel;
    let (mut pairs, mut list, mut bodies) = (Pairs::default(), Vec::new(), Vec::new());
    let mut cuts = GuardCuts::default();
    for (li, i) in nb.range().enumerate() {
        accel2_out[li] = 0.0;
        if let Some(s) = shift_out.0.as_deref_mut() {
            s[li] = Vector::ZERO;
        }
        if kind[i] != Kind::Fluid {
            continue;
        }
        let xi = pos[i];
        let pi = p_over_rho2[i];
        let mut grad = Vector::ZERO;
        let mut towards_boundary = Vector::ZERO;
        let mut nearest_wall = (f64::INFINITY, Vector::ZERO, i);
        let mut order = ShiftSums::new();
        let js = nb.decode(li, &mut list);
        pairs.load(k, xi, js, pos, false);
        for (n, &j) in js.iter().enumerate() {
            let j = j as usize;
            let (r, r2, f) = (pairs.r[n], pairs.r2[n], pairs.f[n]);
            grad += r * (c.mass * (pi + p_over_rho2[j]) * f);
            if let Some(s) = &c.shifting {
                order.add(s, (r, f), kind[j], (rho[j], rho[i]));
            }
            if !kind[j].is_water() {
                towards_boundary += r * f;
                if kind[j] == Kind::Wall && r2 < nearest_wall.0 {
                    nearest_wall = (r2, r, j);
                }
            }
        }
        let corrected = match c.gradient {
            PressureGradient::Corrected if !c.free_surface(rho[i]) => corrected_gradient(c, &pairs, js, p, p[i]),
            _ => None,
        };
        let mut acc = match corrected {
            Some(grad_p) => grad_p * (-1.0 / c.rho0),
            None => -grad,
        };
        if c.viscosity_in_correction {
            acc += viscous_acceleration(c, &mut pairs, js, vel_star, i);
        }
        let cut = if c.moving_walls && nearest_wall.0.is_finite() && moves_unlike(js, kind, vel_star) {
            guard_each_body(c, (&pairs, js, &mut bodies), kind, vel_star, i, (&mut acc, dt))
        } else {
            guard_one_body(c, (towards_boundary, nearest_wall), vel_star, i, (&mut acc, dt))
        };
        cuts.add(i, cut);
        let u = vel_star[i] + acc * dt;
        if let (Some(s), Some(out)) = (&c.shifting, shift_out.0.as_deref_mut()) {
            out[li] = order.shift(s, (rho[i], u.norm(), dt), (&pairs.r, js, kind));
        }
        let a = (u - vel_out[li]) * (1.0 / dt);
        vel_out[li] = u;
        accel2_out[li] = a.norm2();
    }
    *cuts_out.slot() = cuts;
}

/// Whether the boundary neighbours `js` do not all move at one velocity.
fn moves_unlike<const D: usize>(js: &[u32], kind: &[Kind], vel_star: &[Vector<D>]) -> bool {
    let mut boundary = js.iter().map(|&j| j as usize).filter(|&j| !kind[j].is_water());
    match boundary.next() {
        Some(first) => boundary.any(|j| vel_star[j] != vel_star[first]),
        None => false,
    }
}

/// What the wall guard needs of one rigid body near a fluid particle: Σ_b F_ib r_ib over
/// its boundary neighbours b, and (r², r_iw, w) of its nearest wall particle w.
type BodySums<const D: usize> = (Vector<D>, (f64, Vector<D>, usize));

/// The wall guard against one rigid body, from its [`BodySums`] (r² = ∞: no wall particle
/// in reach). Adds the guard's push to `acc` and returns the normal speed it took away.
#[inline]
fn guard_one_body<const D: usize>(
    c: &Constants,
    (towards, nearest): BodySums<D>,
    vel_star: &[Vector<D>],
    i: usize,
    (acc, dt): (&mut Vector<D>, f64),
) -> f64 {
    let norm = towards.norm();
    if !nearest.0.is_finite() || norm == 0.0 {
        return 0.0;
    }
    let n = towards * (-1.0 / norm);
    let d = nearest.1.dot(n);
    let un = (vel_star[i] + *acc * dt - vel_star[nearest.2]).dot(n);
    let floor = ((c.wall_gap - d) / dt).min(0.0);
    if un >= floor {
        return 0.0;
    }
    *acc += n * ((floor - un) / dt);
    floor - un
}

/// The wall guard where the boundary neighbours move at different velocities (a piston
/// over a fixed floor): one [`guard_one_body`] per velocity, each with its own normal and
/// its own nearest wall particle, applied in turn [`GUARD_PASSES`] times over (the normals
/// of two bodies that meet are not orthogonal where one body's support is cut by the
/// other: at the paddle's foot its normal tilts 25° towards the floor, and one pass of the
/// paddle's constraint would undo part of the floor's). With one normal averaged over both
/// the paddle's foot tilted the floor's normal towards the paddle and the speed was taken
/// relative to a floor particle, so a particle pushed along the floor while sinking read
/// as leaving the wall (cases/piston_solitary_2d: one went 0.5 dx through the floor at
/// t = 1.73 s). `bodies` is scratch for each body's sums, reused from particle to
/// particle. Returns the normal speed taken away in all.
#[cold]
fn guard_each_body<const D: usize>(
    c: &Constants,
    (pairs, js, bodies): (&Pairs<D>, &[u32], &mut Vec<BodySums<D>>),
    kind: &[Kind],
    vel_star: &[Vector<D>],
    i: usize,
    (acc, dt): (&mut Vector<D>, f64),
) -> f64 {
    let boundary = |n: &usize| !kind[js[*n] as usize].is_water();
    let velocity = |n: usize| vel_star[js[n] as usize];
    bodies.clear();
    for first in (0..js.len()).filter(boundary) {
        let v = velocity(first);
        if (0..first).filter(boundary).any(|m| velocity(m) == v) {
            continue;
        }
        let (mut towards, mut nearest) = (Vector::ZERO, (f64::INFINITY, Vector::ZERO, i));
        for n in (first..js.len()).filter(boundary).filter(|&n| velocity(n) == v) {
            let (j, r) = (js[n] as usize, pairs.r[n]);
            towards += r * pairs.f[n];
            if kind[j] == Kind::Wall && pairs.r2[n] < nearest.0 {
                nearest = (pairs.r2[n], r, j);
            }
        }
        bodies.push((towards, nearest));
    }
    let mut cut = 0.0;
    for _ in 0..GUARD_PASSES {
        for &body in bodies.iter() {
            cut += guard_one_body(c, body, vel_star, i, (&mut *acc, dt));
        }
    }
    cut
}

/// How often [`guard_each_body`] applies every body's constraint. Two constraints whose
/// normals meet at 115° (the paddle's foot) leave cos²(65°) = 18 % of the violation per
/// pass; three passes leave 0.6 %.
const GUARD_PASSES: usize = 3;

/// ⟨ν∇²u*⟩_i = −ν Σ_j a_ij (u*_i − u*_j) over the loaded pairs (the two-pass step,
/// [`crate::fused`]; Morris et al. 1997 as the three-pass predictor has it).
#[inline]
fn viscous_acceleration<const D: usize>(
    c: &Constants,
    pairs: &mut Pairs<D>,
    js: &[u32],
    vel_star: &[Vector<D>],
    i: usize,
) -> Vector<D> {
    pairs.weigh(|r2, f| c.nu * c.laplacian_weight(r2, f));
    let ui = vel_star[i];
    let mut visc = Vector::ZERO;
    for (&j, &nu_a) in js.iter().zip(&pairs.a) {
        visc -= (ui - vel_star[j as usize]) * nu_a;
    }
    visc
}

/// ∇p_i = M_i⁻¹ Σ_j V (p_j − p_i) ∇W_ij over the loaded pairs, or none where det M_i <
/// [`CORRECTED_DET_MIN`] (module documentation).
fn corrected_gradient<const D: usize>(
    c: &Constants,
    pairs: &Pairs<D>,
    js: &[u32],
    p: &[f64],
    pi: f64,
) -> Option<Vector<D>> {
    let volume = c.mass / c.rho0;
    let mut m = [[0.0; D]; D];
    let mut g = Vector::ZERO;
    for (n, &j) in js.iter().enumerate() {
        let (r, f) = (pairs.r[n], pairs.f[n]);
        g += r * (volume * f * (p[j as usize] - pi));
        for a in 0..D {
            for b in 0..=a {
                m[a][b] -= volume * f * r.0[a] * r.0[b];
            }
        }
    }
    solve_positive_definite(m, g, CORRECTED_DET_MIN)
}

/// x with M x = g for a symmetric positive definite M given by its lower triangle (Cholesky),
/// or none when M is not positive definite or det M < `det_min`.
fn solve_positive_definite<const D: usize>(mut m: [[f64; D]; D], g: Vector<D>, det_min: f64) -> Option<Vector<D>> {
    let mut det = 1.0;
    for k in 0..D {
        let mut d = m[k][k];
        for s in 0..k {
            d -= m[k][s] * m[k][s];
        }
        if d.is_nan() || d <= 0.0 {
            return None;
        }
        det *= d;
        let l = d.sqrt();
        m[k][k] = l;
        for i in k + 1..D {
            let mut v = m[i][k];
            for s in 0..k {
                v -= m[i][s] * m[k][s];
            }
            m[i][k] = v / l;
        }
    }
    if det < det_min {
        return None;
    }
    let mut x = g.0;
    for i in 0..D {
        for s in 0..i {
            x[i] -= m[i][s] * x[s];
        }
        x[i] /= m[i][i];
    }
    for i in (0..D).rev() {
        for s in i + 1..D {
            x[i] -= m[s][i] * x[s];
        }
        x[i] /= m[i][i];
    }
    Some(Vector(x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    fn constants(dim: usize) -> (Constants, f64) {
        let p = Params { gradient: PressureGradient::Corrected, ..Params::for_tests() };
        (p.constants(dim), p.dx)
    }

    #[test]
    fn guard_cuts_merged_over_blocks_are_those_of_one_scan() {
        // cuts with ties (the first of equals is the one) and zeros (the guard did nothing)
        let cut: Vec<f64> =
            (0..40).map(|i| [0.0, 0.5, 0.0, 2.0, 1.0, 2.0, 0.0, 0.25][i * 7 % 8] * (i % 3) as f64).collect();
        let mut all = GuardCuts::default();
        cut.iter().enumerate().for_each(|(i, &c)| all.add(i, c));
        assert_eq!((all.count, all.most), (cut.iter().filter(|&&c| c > 0.0).count(), Some((5, 4.0))));
        for size in [1, 3, 7, 40] {
            let merged = cut.chunks(size).enumerate().fold(GuardCuts::default(), |m, (b, chunk)| {
                let mut here = GuardCuts::default();
                chunk.iter().enumerate().for_each(|(k, &c)| here.add(b * size + k, c));
                m.then(here)
            });
            assert_eq!(merged, all, "blocks of {size}");
        }
    }

    /// The lattice sites around the origin within the support, each moved by up to
    /// `jitter` dx per axis (a fixed pseudo-random sequence); the origin's particle is
    /// the last.
    fn neighbourhood<const D: usize>(dx: f64, jitter: f64) -> Vec<Vector<D>> {
        let mut seed = 12345u64;
        let mut next = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut sites = Vec::new();
        let n = 4i32;
        let count = (2 * n + 1).pow(D as u32);
        for k in 0..count {
            let mut x = Vector::<D>::ZERO;
            let mut rest = k;
            for a in 0..D {
                x.0[a] = ((rest % (2 * n + 1)) - n) as f64 * dx;
                rest /= 2 * n + 1;
            }
            if x.norm2() > 0.0 && x.norm() < 2.0 * 1.4 * dx {
                for a in 0..D {
                    x.0[a] += jitter * dx * next();
                }
                sites.push(x);
            }
        }
        sites.push(Vector::ZERO);
        sites
    }

    /// A linear pressure's gradient comes out exact on a disordered neighbourhood, where
    /// the uncorrected difference sum is off by per cents; on the rest lattice M = I.
    fn linear_pressure_is_exact<const D: usize>() {
        let (c, dx) = constants(D);
        let slope = Vector::<D>(std::array::from_fn(|a| 1.0e4 * (1.0 + a as f64)));
        for jitter in [0.0, 0.3] {
            let pos = neighbourhood::<D>(dx, jitter);
            let i = pos.len() - 1;
            let p: Vec<f64> = pos.iter().map(|x| 2.0e3 + slope.dot(*x)).collect();
            let js: Vec<u32> = (0..i as u32).collect();
            let mut pairs = Pairs::default();
            pairs.load(&c.kernel, pos[i], &js, &pos, false);
            let grad = corrected_gradient(&c, &pairs, &js, &p, p[i]).expect("a full support");
            assert!((grad - slope).norm() < 1e-9 * slope.norm(), "{D}-D, jitter {jitter}: {grad:?}");
            let volume = c.mass / c.rho0;
            let plain = js
                .iter()
                .enumerate()
                .fold(Vector::<D>::ZERO, |g, (n, &j)| g + pairs.r[n] * (volume * pairs.f[n] * (p[j as usize] - p[i])));
            let plain_error = (plain - slope).norm() / slope.norm();
            if jitter == 0.0 {
                assert!(plain_error < 1e-9, "{D}-D lattice: M = I, so the plain sum is exact too ({plain_error})");
            } else {
                assert!(plain_error > 1e-2, "{D}-D, jitter {jitter}: plain sum off by only {plain_error}");
            }
        }
    }

    #[test]
    fn corrected_gradient_is_exact_for_a_linear_pressure() {
        linear_pressure_is_exact::<2>();
        linear_pressure_is_exact::<3>();
    }

    #[test]
    fn positive_definite_solve_inverts_and_refuses_what_it_should() {
        let m = [[4.0, 0.0, 0.0], [2.0, 5.0, 0.0], [1.0, 3.0, 6.0]];
        let want = Vector([1.0, -2.0, 0.5]);
        let full = |a: usize, b: usize| if a >= b { m[a][b] } else { m[b][a] };
        let g = Vector(std::array::from_fn(|a| (0..3).map(|b| full(a, b) * want.0[b]).sum::<f64>()));
        let x = solve_positive_definite(m, g, 0.0).unwrap();
        assert!((x - want).norm() < 1e-12, "{x:?}");
        assert!(solve_positive_definite(m, g, 1e3).is_none(), "its det is 67");
        assert!(solve_positive_definite([[1.0, 0.0], [2.0, 1.0]], Vector([1.0, 1.0]), 0.0).is_none(), "indefinite");
    }
}
