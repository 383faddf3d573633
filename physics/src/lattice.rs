//! Rest-lattice constants of the discrete operators.
//!
//! On the initial square/cubic lattice of spacing dx the SPH sums are not exactly their
//! continuous values: for Wendland C2 at h = 1.3 dx in 2-D, Σ_j dx² W_ij = 1.0105 and the
//! gradient of a linear field comes out 2.6 % short. Left alone, still water settles to
//! ρ ≠ ρ0 and p ≠ ρ0 g depth by these amounts. Normalising the operators on the rest
//! lattice, as MPS normalises by the initial number density n0 and λ (Koshizuka & Oka
//! 1996) — the heritage of [A12]'s stabilised formulation — makes the rest state exact:
//!
//! - density:   W ← W/σ,   σ = Σ_j dx^D W(r_j)               (lattice incl. self)
//! - gradient:  F ← F/κ,   κ = −Σ_j dx^D F(r_j) x_j²          (∇W_ij = F r_ij)
//! - Laplacian: a ← a/λ,   λ = ½ Σ_j a_j x_j²                 (a_j with the normalised F)
//!
//! and gives A0 = Σ_j a_j, the weight of a full neighbourhood, used by the ghost free
//! surface (missing support counts as zero-pressure neighbours).

use crate::kernel::Kernel;

/// The constants of one kernel on the rest lattice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatticeConstants {
    pub sigma: f64,
    pub kappa: f64,
    pub lambda: f64,
    /// Σ_j a_ij over a full neighbourhood after normalisation [1/m²].
    pub a0: f64,
}

impl LatticeConstants {
    /// The identity normalisation (operators as written in DESIGN §3), with A0 still
    /// measured on the lattice.
    pub fn unnormalised(kernel: &Kernel, dx: f64, dim: usize) -> Self {
        let (_, a0, _, _) = Self::sums(kernel, dx, dim, 1.0);
        Self { sigma: 1.0, kappa: 1.0, lambda: 1.0, a0 }
    }

    /// Measures σ, κ, λ and A0 for `kernel` on the lattice of spacing `dx`.
    pub fn measure_normalised(kernel: &Kernel, dx: f64, dim: usize) -> Self {
        let (sigma, _, kappa, _) = Self::sums(kernel, dx, dim, 1.0);
        let (_, a_sum, _, lap) = Self::sums(kernel, dx, dim, 1.0 / kappa);
        Self { sigma, kappa, lambda: lap, a0: a_sum / lap }
    }

    /// (σ, Σa, κ, λ) with F scaled by `f_scale`.
    fn sums(kernel: &Kernel, dx: f64, dim: usize, f_scale: f64) -> (f64, f64, f64, f64) {
        let h = kernel.h();
        let eta2 = 0.01 * h * h;
        let vol = dx.powi(dim as i32);
        let n = (kernel.support() / dx).ceil() as i64 + 1;
        let (mut sigma, mut a_sum, mut kappa, mut lap) = (0.0, 0.0, 0.0, 0.0);
        let zr = if dim == 3 { -n..=n } else { 0..=0 };
        for a in -n..=n {
            for b in -n..=n {
                for c in zr.clone() {
                    let x = a as f64 * dx;
                    let r2 = ((a * a + b * b + c * c) as f64) * dx * dx;
                    let r = r2.sqrt();
                    sigma += vol * kernel.w(r);
                    if r2 == 0.0 {
                        continue;
                    }
                    let f = kernel.f(r) * f_scale;
                    kappa -= vol * f * x * x;
                    let aij = -2.0 * vol * f * r2 / (r2 + eta2);
                    a_sum += aij;
                    lap += 0.5 * aij * x * x;
                }
            }
        }
        (sigma, a_sum, kappa, lap)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernel::KernelKind;
    use std::f64::consts::PI;

    /// (W(r), F(r) = W'(r)/r) written out from the kernels' definitions, independently of
    /// kernel.rs: Wendland C2 (Wendland 1995; Dehnen & Aly 2012, support 2h),
    /// W = α (1 − q/2)⁴ (1 + 2q), α = 7/(4πh²) in 2-D, 21/(16πh³) in 3-D, so
    /// F = −5α (1 − q/2)³/h²; the cubic spline (Monaghan & Lattanzio 1985), W = σ (1 − 3q²/2
    /// + 3q³/4) for q < 1 and σ (2 − q)³/4 for 1 ≤ q < 2, σ = 10/(7πh²) or 1/(πh³).
    fn closed_form(kind: KernelKind, h: f64, dim: usize, r: f64) -> (f64, f64) {
        let q = r / h;
        if q >= 2.0 {
            return (0.0, 0.0);
        }
        match kind {
            KernelKind::WendlandC2 => {
                let a = if dim == 2 { 7.0 / (4.0 * PI * h * h) } else { 21.0 / (16.0 * PI * h * h * h) };
                let s = 1.0 - 0.5 * q;
                (a * s.powi(4) * (1.0 + 2.0 * q), -5.0 * a * s.powi(3) / (h * h))
            }
            KernelKind::CubicSpline => {
                let a = if dim == 2 { 10.0 / (7.0 * PI * h * h) } else { 1.0 / (PI * h * h * h) };
                if q < 1.0 {
                    (a * (1.0 - 1.5 * q * q + 0.75 * q * q * q), a * (-3.0 + 2.25 * q) / (h * h))
                } else {
                    (a * 0.25 * (2.0 - q).powi(3), -0.75 * a * (2.0 - q).powi(2) / (h * r))
                }
            }
        }
    }

    /// σ, κ, λ and A0 (the module docs' definitions, a_j = −2 dx^D F_j r_j²/(r_j² + η²),
    /// η² = 0.01 h²) summed over every node of a lattice box reaching 4 spacings beyond the
    /// support, from [`closed_form`].
    fn summed(kind: KernelKind, h: f64, dx: f64, dim: usize) -> (LatticeConstants, f64) {
        let m = (2.0 * h / dx).ceil() as i64 + 4;
        let vol = dx.powi(dim as i32);
        let eta2 = 0.01 * h * h;
        let mut nodes = Vec::new();
        for a in -m..=m {
            for b in -m..=m {
                for c in if dim == 3 { -m..=m } else { 0..=0 } {
                    nodes.push([a as f64 * dx, b as f64 * dx, c as f64 * dx]);
                }
            }
        }
        let r2 = |x: &[f64; 3]| x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        let sigma: f64 = nodes.iter().map(|x| vol * closed_form(kind, h, dim, r2(x).sqrt()).0).sum();
        let kappa: f64 = nodes.iter().map(|x| -vol * closed_form(kind, h, dim, r2(x).sqrt()).1 * x[0] * x[0]).sum();
        // a_j with F scaled by `scale`, over the neighbours (not the node itself)
        let a = |x: &[f64; 3], scale: f64| {
            let s = r2(x);
            if s == 0.0 { 0.0 } else { -2.0 * vol * scale * closed_form(kind, h, dim, s.sqrt()).1 * s / (s + eta2) }
        };
        let lambda: f64 = nodes.iter().map(|x| 0.5 * a(x, 1.0 / kappa) * x[0] * x[0]).sum();
        let a_sum: f64 = nodes.iter().map(|x| a(x, 1.0 / kappa)).sum();
        let raw_a0: f64 = nodes.iter().map(|x| a(x, 1.0)).sum();
        (LatticeConstants { sigma, kappa, lambda, a0: a_sum / lambda }, raw_a0)
    }

    /// The continuum values of the same sums, ∫ g(r) dV = S_D ∫ g r^(D−1) dr (S_2 = 2π,
    /// S_3 = 4π) with x² averaged over directions to r²/D, by Simpson's rule on 20 000
    /// intervals of [0, 2h]: σ = ∫W = 1 and κ = −∫F r²/D = 1 exactly, and κλ as the
    /// η-regularised −∫F r²/(r² + η²) r²/D. (A0 has no such limit at these h: its
    /// integrand −2F r²/(r² + η²) changes over η = 0.1 h, below a spacing, near the node
    /// itself; it is checked against the direct sum only.)
    fn continuum(kind: KernelKind, h: f64, dim: usize) -> [f64; 3] {
        let shell = |r: f64| if dim == 2 { 2.0 * PI * r } else { 4.0 * PI * r * r };
        let eta2 = 0.01 * h * h;
        let n = 20_000;
        let dr = 2.0 * h / n as f64;
        let mut out = [0.0; 3];
        for k in 0..=n {
            let r = dr * k as f64;
            let weight = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            } * dr
                / 3.0;
            // F is finite at r = 0 for both kernels; only the cubic spline's outer branch
            // divides by r, and it starts at r = h
            let (w, f) = closed_form(kind, h, dim, r.max(1e-300));
            let x2 = r * r / dim as f64;
            let reg = r * r / (r * r + eta2);
            for (o, g) in out.iter_mut().zip([w, -f * x2, -f * reg * x2]) {
                *o += weight * g * shell(r);
            }
        }
        out
    }

    /// The shipped kernel at h = 1.3 dx: the constants are the lattice sums, summed here
    /// from the kernel's closed form over a box wider than the code's, and their values
    /// (σ = 1.01047, κ = 0.97392, A0 dx² = 2.660 unnormalised, the figures of the module
    /// docs) come out the same by a third route (a Python loop over the same sums).
    #[test]
    fn wendland_lattice_constants() {
        let dx = 0.02;
        let k = Kernel::new(KernelKind::WendlandC2, 1.3 * dx, 2);
        let c = LatticeConstants::measure_normalised(&k, dx, 2);
        let (want, raw_a0) = summed(KernelKind::WendlandC2, 1.3 * dx, dx, 2);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
        assert!(close(c.sigma, want.sigma) && close(c.kappa, want.kappa), "{c:?} against {want:?}");
        assert!(close(c.lambda, want.lambda) && close(c.a0, want.a0), "{c:?} against {want:?}");
        assert!((c.sigma - 1.010473).abs() < 1e-6, "{c:?}");
        assert!((c.kappa - 0.973921).abs() < 1e-6, "{c:?}");
        assert!((c.lambda - 0.988461).abs() < 1e-6, "{c:?}");
        assert!((c.a0 * dx * dx - 2.762966).abs() < 1e-6, "{c:?}");
        // A0 in units of 1/dx²: 2.660 unnormalised, divided by κλ after normalisation
        let raw = LatticeConstants::unnormalised(&k, dx, 2);
        assert!(close(raw.a0, raw_a0), "{raw:?} against {raw_a0}");
        assert!((raw.a0 * dx * dx - 2.659862).abs() < 1e-6, "{raw:?}");
        assert!(close(c.a0, raw.a0 / (c.kappa * c.lambda)));
    }

    /// Every kernel, dimension and h/dx the scenes use: the code's constants are the direct
    /// lattice sums; and as the lattice refines against h (h = 4 dx) they tend to their
    /// continuum values, σ and κ to 1 (∫W = 1, ∫x ∂W/∂x = −1), λ to its integral: within
    /// 5e-4 (the largest gap is λ's, 3.0e-4, Wendland C2 in 2-D; at h = 1.3 dx the gaps are
    /// 1–3 %, the module docs' point).
    #[test]
    fn lattice_constants_are_the_lattice_sums_and_tend_to_the_integrals() {
        let dx = 0.01;
        for kind in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
            for dim in [2, 3] {
                for h_over_dx in [1.3, 1.4, 2.0, 4.0] {
                    let h = h_over_dx * dx;
                    let k = Kernel::new(kind, h, dim);
                    let c = LatticeConstants::measure_normalised(&k, dx, dim);
                    let raw = LatticeConstants::unnormalised(&k, dx, dim);
                    let (want, raw_a0) = summed(kind, h, dx, dim);
                    let what = format!("{kind:?} {dim}-D h = {h_over_dx} dx: {c:?} against {want:?}");
                    let close = |a: f64, b: f64| (a - b).abs() <= 1e-11 * b.abs();
                    assert!(close(c.sigma, want.sigma) && close(c.kappa, want.kappa), "{what}");
                    assert!(close(c.lambda, want.lambda) && close(c.a0, want.a0), "{what}");
                    assert!(close(raw.a0, raw_a0), "{what}: raw A0 {} against {raw_a0}", raw.a0);
                    if h_over_dx == 4.0 {
                        let [sigma, kappa, lambda] = continuum(kind, h, dim);
                        assert!((sigma - 1.0).abs() < 1e-9 && (kappa - 1.0).abs() < 1e-9, "{sigma} {kappa}");
                        for (name, got, limit) in
                            [("σ", c.sigma, sigma), ("κ", c.kappa, kappa), ("λ", c.lambda, lambda / c.kappa)]
                        {
                            assert!((got / limit - 1.0).abs() < 5e-4, "{what}: {name} {got} against {limit}");
                        }
                    }
                }
            }
        }
    }
}

/// Smallest transverse stiffness of the rest lattice under a uniform pressure, relative to
/// Σ|F|: the minimum over wave vectors k of the lowest eigenvalue of
/// M(k) = Σ_j H(r_j) (1 − cos k·r_j), H the Hessian of W.
///
/// The symmetric pressure gradient linearised about a uniform pressure P gives the force
/// −(2PV/ρ) M(k) ξ on a displacement wave ξ e^{ik·x}; shear-like waves change no density,
/// so the pressure solve does not resist them, and a negative eigenvalue of M grows at the
/// rate √(2P|λ|/ρ)/dx (a tensile-type instability under compression, Swegle et al. 1995).
/// Wendland C2 is stable at h/dx = 1.4 (and 2.0 in 2-D) and unstable at 1.3: measured
/// still water then moves at ~0.1–0.2 m/s instead of ~0.002 m/s.
pub fn transverse_stability(kernel: &Kernel, dx: f64, dim: usize) -> f64 {
    let h = kernel.h();
    let n = (kernel.support() / dx).ceil() as i64;
    let mut offsets = Vec::new();
    let zr = if dim == 3 { -n..=n } else { 0..=0 };
    for a in -n..=n {
        for b in -n..=n {
            for c in zr.clone() {
                let v = [a as f64 * dx, b as f64 * dx, c as f64 * dx];
                let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                if r > 0.0 && r < kernel.support() {
                    offsets.push((v, r));
                }
            }
        }
    }
    // W'' from F = W'/r: W'' = F + r F'; F' by central difference.
    let eps = 1e-6 * h;
    let hessian = |v: [f64; 3], r: f64| -> [[f64; 3]; 3] {
        let f = kernel.f(r);
        let w2 = f + r * (kernel.f(r + eps) - kernel.f(r - eps)) / (2.0 * eps);
        let mut m = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let e = v[i] * v[j] / (r * r);
                m[i][j] = w2 * e + f * (if i == j { 1.0 } else { 0.0 } - e);
            }
        }
        m
    };
    let hs: Vec<_> = offsets.iter().map(|&(v, r)| (v, hessian(v, r))).collect();
    let scale: f64 = offsets.iter().map(|&(_, r)| kernel.f(r).abs()).sum();
    let steps = if dim == 3 { 12 } else { 32 };
    let mut worst = f64::INFINITY;
    let kz: Vec<usize> = if dim == 3 { (0..=steps).collect() } else { vec![0] };
    for ix in 0..=steps {
        for iy in 0..=steps {
            for &iz in &kz {
                let k = [ix, iy, iz].map(|i| std::f64::consts::PI * i as f64 / (steps as f64 * dx));
                let mut m = [[0.0; 3]; 3];
                for (v, hm) in &hs {
                    let w = 1.0 - (k[0] * v[0] + k[1] * v[1] + k[2] * v[2]).cos();
                    for i in 0..3 {
                        for j in 0..3 {
                            m[i][j] += w * hm[i][j];
                        }
                    }
                }
                worst = worst.min(min_eigenvalue(&m, dim));
            }
        }
    }
    worst / scale
}

/// Smallest eigenvalue of the leading `dim` × `dim` block of a symmetric matrix.
fn min_eigenvalue(m: &[[f64; 3]; 3], dim: usize) -> f64 {
    if dim == 2 {
        let (a, b, d) = (m[0][0], m[0][1], m[1][1]);
        let mean = 0.5 * (a + d);
        mean - (0.25 * (a - d) * (a - d) + b * b).sqrt()
    } else {
        // trigonometric solution of the characteristic cubic
        let p1 = m[0][1] * m[0][1] + m[0][2] * m[0][2] + m[1][2] * m[1][2];
        let q = (m[0][0] + m[1][1] + m[2][2]) / 3.0;
        let p2 = (m[0][0] - q).powi(2) + (m[1][1] - q).powi(2) + (m[2][2] - q).powi(2) + 2.0 * p1;
        let p = (p2 / 6.0).sqrt();
        if p == 0.0 {
            return q;
        }
        let b: Vec<Vec<f64>> =
            (0..3).map(|i| (0..3).map(|j| (m[i][j] - if i == j { q } else { 0.0 }) / p).collect()).collect();
        let det = b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1]) - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
            + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]);
        let r = (det / 2.0).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()
    }
}

#[cfg(test)]
mod stability_tests {
    use super::*;
    use crate::kernel::KernelKind;

    #[test]
    fn wendland_is_transversely_stable_at_1_4_not_1_3() {
        let dx = 0.01;
        for dim in [2, 3] {
            let at = |hdx: f64| transverse_stability(&Kernel::new(KernelKind::WendlandC2, hdx * dx, dim), dx, dim);
            assert!(at(1.3) < -0.02, "{dim}-D 1.3: {}", at(1.3));
            assert!(at(1.4) > -1e-3, "{dim}-D 1.4: {}", at(1.4));
        }
    }
}
