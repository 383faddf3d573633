//! The geometry of one particle's neighbour pairs, evaluated a list at a time.
//!
//! A stage loads a particle's list (r_ij = x_i − x_j and r_ij² per neighbour, in list
//! order), has the kernel evaluated over the whole batch — the square roots, polynomials
//! and divisions of every pair in loops that run 4 doubles wide ([`Kernel::batch`]) — and
//! then sums the pairs in list order, as before: the same values in the same order, so
//! the same bits on any decomposition (DESIGN §4). One `Pairs` serves one block of a
//! stage; its buffers grow to the longest list and are then reused.

use crate::kernel::Kernel;
use crate::vector::Vector;

#[derive(Clone, Debug, Default)]
pub(crate) struct Pairs<const D: usize> {
    /// r_ij and r_ij².
    pub(crate) r: Vec<Vector<D>>,
    pub(crate) r2: Vec<f64>,
    /// W(r_ij) (when asked for), F(r_ij), and a per-pair weight a stage derives from r² and F.
    pub(crate) w: Vec<f64>,
    pub(crate) f: Vec<f64>,
    pub(crate) a: Vec<f64>,
}

impl<const D: usize> Pairs<D> {
    /// The pairs of the particle at `xi` with neighbours `js` (storage indices into `pos`),
    /// with F (and W if `with_w`) of each.
    #[inline]
    pub(crate) fn load(&mut self, kernel: &Kernel, xi: Vector<D>, js: &[u32], pos: &[Vector<D>], with_w: bool) {
        self.r.clear();
        self.r.extend(js.iter().map(|&j| xi - pos[j as usize]));
        self.r2.clear();
        self.r2.extend(self.r.iter().map(|r| r.norm2()));
        let n = js.len();
        self.f.resize(n, 0.0);
        self.w.resize(if with_w { n } else { 0 }, 0.0);
        kernel.batch(&self.r2, &mut self.w, &mut self.f);
    }

    /// `a[n] = weight(r2[n], f[n])` for every pair (a loop the division in the weight does
    /// not keep from vectorising).
    #[inline]
    pub(crate) fn weigh(&mut self, weight: impl Fn(f64, f64) -> f64) {
        self.a.clear();
        self.a.extend(self.r2.iter().zip(&self.f).map(|(&r2, &f)| weight(r2, f)));
    }
}
