//! Smoothing kernels W(r, h) with compact support.
//!
//! Both kernels are written as W(r) = σ_D f(q), q = r/h, support q < 2. The gradient is
//! returned as the scalar F(r) = W'(r)/r, so that ∇_i W_ij = F(r_ij) r_ij with
//! r_ij = x_i − x_j, which needs no division by r and is exactly zero for i = j.
//!
//! - Wendland C2 (Wendland 1995; Dehnen & Aly 2012): f = (1 − q/2)⁴ (2q + 1),
//!   σ₂ = 7/(4π h²), σ₃ = 21/(16π h³).
//! - Cubic spline (Monaghan & Lattanzio 1985): f = 1 − 3q²/2 + 3q³/4 (q < 1),
//!   (2 − q)³/4 (1 ≤ q < 2), σ₂ = 10/(7π h²), σ₃ = 1/(π h³).

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Which kernel a scene uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum KernelKind {
    #[default]
    WendlandC2,
    CubicSpline,
}

/// A kernel of a given kind, smoothing length and dimension.
#[derive(Clone, Copy, Debug)]
pub struct Kernel {
    kind: KernelKind,
    h: f64,
    inv_h: f64,
    /// σ_D: the normalisation, including 1/h^D.
    sigma: f64,
    /// σ_D/h²: the prefactor of F(r).
    sigma_grad: f64,
    support2: f64,
}

impl Kernel {
    pub fn new(kind: KernelKind, h: f64, dim: usize) -> Self {
        assert!(dim == 2 || dim == 3, "kernels are defined for 2-D and 3-D");
        let sigma = match (kind, dim) {
            (KernelKind::WendlandC2, 2) => 7.0 / (4.0 * PI * h * h),
            (KernelKind::WendlandC2, _) => 21.0 / (16.0 * PI * h * h * h),
            (KernelKind::CubicSpline, 2) => 10.0 / (7.0 * PI * h * h),
            (KernelKind::CubicSpline, _) => 1.0 / (PI * h * h * h),
        };
        Self { kind, h, inv_h: 1.0 / h, sigma, sigma_grad: sigma / (h * h), support2: 4.0 * h * h }
    }

    /// The same kernel with W scaled by `w_scale` and F = W'/r by `f_scale` (lattice
    /// normalisation, see [`crate::lattice`]).
    pub fn scaled(mut self, w_scale: f64, f_scale: f64) -> Self {
        self.sigma *= w_scale;
        self.sigma_grad *= f_scale;
        self
    }

    pub fn kind(&self) -> KernelKind {
        self.kind
    }

    pub fn h(&self) -> f64 {
        self.h
    }

    /// Support radius r_c = 2h.
    pub fn support(&self) -> f64 {
        2.0 * self.h
    }

    /// r_c².
    #[inline]
    pub fn support2(&self) -> f64 {
        self.support2
    }

    /// W(r).
    #[inline]
    pub fn w(&self, r: f64) -> f64 {
        self.at(r * self.inv_h).0
    }

    /// F(r) = W'(r)/r, so that ∇_i W_ij = F(r) r_ij. Non-positive on the support.
    #[inline]
    pub fn f(&self, r: f64) -> f64 {
        self.at(r * self.inv_h).1
    }

    /// (W, F) at q = r/h.
    #[inline(always)]
    fn at(&self, q: f64) -> (f64, f64) {
        match self.kind {
            KernelKind::WendlandC2 => wendland(self.sigma, self.sigma_grad, q),
            KernelKind::CubicSpline => cubic_spline(self.sigma, self.sigma_grad, q),
        }
    }

    /// W and F of a batch of squared distances: `w[n]` = W(√`r2[n]`) and `f[n]` =
    /// F(√`r2[n]`), pair by pair what [`Self::w`] and [`Self::f`] give, with the kernel
    /// chosen once for the batch so that the loop (selects, no branches) vectorises. `w` may
    /// be empty (F only).
    pub fn batch(&self, r2: &[f64], w: &mut [f64], f: &mut [f64]) {
        let (sigma, sigma_grad, inv_h) = (self.sigma, self.sigma_grad, self.inv_h);
        match self.kind {
            KernelKind::WendlandC2 => fill(r2, w, f, |r2| wendland(sigma, sigma_grad, r2.sqrt() * inv_h)),
            KernelKind::CubicSpline => fill(r2, w, f, |r2| cubic_spline(sigma, sigma_grad, r2.sqrt() * inv_h)),
        }
    }

    /// W(0), the self contribution to summation density.
    pub fn w0(&self) -> f64 {
        self.w(0.0)
    }
}

/// Wendland C2 (σ, σ/h² of the kernel) at q: W = σ (1 − q/2)⁴ (2q + 1) and, from
/// d/dq[(1 − q/2)⁴(2q + 1)] = −5q (1 − q/2)³, F = W'/r = −5 σ (1 − q/2)³ / h²; both 0 from
/// q = 2 on (selects, not branches, so that batches vectorise).
#[inline(always)]
fn wendland(sigma: f64, sigma_grad: f64, q: f64) -> (f64, f64) {
    let t = 1.0 - 0.5 * q;
    let t2 = t * t;
    // `q >= 2` rather than `q < 2`, so that a NaN distance gives NaN, not a silent 0
    let outside = q >= 2.0;
    let w = if outside { 0.0 } else { sigma * t2 * t2 * (2.0 * q + 1.0) };
    let f = if outside { 0.0 } else { -5.0 * sigma_grad * t * t * t };
    (w, f)
}

/// The cubic spline at q: W = σ (1 − 3q²/2 + 3q³/4) below q = 1, σ (2 − q)³/4 below 2;
/// F = σ/h² (−3 + 9q/4), then −3/4 σ/h² (2 − q)²/q; both 0 from q = 2 on.
#[inline(always)]
fn cubic_spline(sigma: f64, sigma_grad: f64, q: f64) -> (f64, f64) {
    let t = 2.0 - q;
    let (w, f) = if q < 1.0 {
        (sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q), sigma_grad * (-3.0 + 2.25 * q))
    } else {
        (sigma * 0.25 * t * t * t, -0.75 * sigma_grad * t * t / q)
    };
    if q >= 2.0 { (0.0, 0.0) } else { (w, f) }
}

/// `(w[n], f[n]) = kernel(r2[n])`, or `f[n]` alone when `w` is empty.
#[inline(always)]
fn fill(r2: &[f64], w: &mut [f64], f: &mut [f64], kernel: impl Fn(f64) -> (f64, f64)) {
    if w.is_empty() {
        for (f, &r2) in f.iter_mut().zip(r2) {
            *f = kernel(r2).1;
        }
    } else {
        for ((w, f), &r2) in w.iter_mut().zip(f.iter_mut()).zip(r2) {
            (*w, *f) = kernel(r2);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// ∫W dV by the midpoint rule on a fine polar/spherical shell grid.
    fn integral(k: &Kernel, dim: usize) -> f64 {
        let n = 20_000;
        let dr = k.support() / n as f64;
        (0..n)
            .map(|i| {
                let r = (i as f64 + 0.5) * dr;
                let shell = if dim == 2 { 2.0 * PI * r } else { 4.0 * PI * r * r };
                k.w(r) * shell * dr
            })
            .sum()
    }

    #[test]
    fn normalised_in_2d_and_3d() {
        for kind in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
            for dim in [2, 3] {
                let k = Kernel::new(kind, 0.013, dim);
                let i = integral(&k, dim);
                assert!((i - 1.0).abs() < 1e-6, "{kind:?} {dim}-D: ∫W = {i}");
            }
        }
    }

    #[test]
    fn gradient_matches_finite_difference() {
        for kind in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
            let k = Kernel::new(kind, 0.1, 3);
            for i in 1..199 {
                let r = i as f64 * 0.001;
                let eps = 1e-7;
                let fd = (k.w(r + eps) - k.w(r - eps)) / (2.0 * eps);
                let analytic = k.f(r) * r;
                assert!((fd - analytic).abs() < 1e-5 * k.w0().max(1.0), "{kind:?} r={r}: {fd} vs {analytic}");
                assert!(k.f(r) <= 0.0);
            }
        }
    }

    proptest! {
        #[test]
        fn batch_is_pair_by_pair(h in 1e-3f64..10.0, qs in prop::collection::vec(0.0f64..2.5, 1..40)) {
            for kind in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
                let k = Kernel::new(kind, h, 3).scaled(1.01, 0.99);
                let r2: Vec<f64> = qs.iter().map(|q| (q * h) * (q * h)).collect();
                let (mut w, mut f) = (vec![0.0; r2.len()], vec![0.0; r2.len()]);
                k.batch(&r2, &mut w, &mut f);
                let mut f_only = vec![0.0; r2.len()];
                k.batch(&r2, &mut [], &mut f_only);
                let mut nan = [0.0];
                k.batch(&[f64::NAN], &mut [0.0], &mut nan);
                prop_assert!(nan[0].is_nan() && k.w(f64::NAN).is_nan(), "a NaN distance must not read as out of reach");
                for n in 0..r2.len() {
                    let r = r2[n].sqrt();
                    prop_assert_eq!(w[n].to_bits(), k.w(r).to_bits());
                    prop_assert_eq!(f[n].to_bits(), k.f(r).to_bits());
                    prop_assert_eq!(f_only[n].to_bits(), k.f(r).to_bits());
                }
            }
        }

        #[test]
        fn compact_support(h in 1e-3f64..10.0, q in 2.0f64..100.0) {
            for kind in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
                let k = Kernel::new(kind, h, 3);
                prop_assert_eq!(k.w(q * h), 0.0);
                prop_assert_eq!(k.f(q * h), 0.0);
            }
        }

        #[test]
        fn positive_and_decreasing_inside(h in 1e-3f64..10.0, q1 in 0.0f64..1.99, dq in 1e-6f64..0.5) {
            for kind in [KernelKind::WendlandC2, KernelKind::CubicSpline] {
                let k = Kernel::new(kind, h, 2);
                let q2 = (q1 + dq).min(1.999_999);
                prop_assert!(k.w(q1 * h) > 0.0);
                prop_assert!(k.w(q2 * h) <= k.w(q1 * h));
            }
        }
    }
}
