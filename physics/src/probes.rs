//! Gauges evaluated on the particles: front position, water level, point pressure.
//!
//! A probe first collects the owned fluid particles near its point or line ([`near`]):
//! each subdomain contributes its own, and the collection is sorted by global id before any
//! sum, so a gauge has the same value, to the bit, on any decomposition. Collection reads
//! the cell table, which is rebuilt at the end of every step, so the adjacent cells hold
//! every particle within r_c.

use crate::particles::Kind;
use crate::stages::Constants;
use crate::subdomain::Subdomain;
use crate::vector::Vector;

/// A fluid particle near a probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample<const D: usize> {
    pub id: u64,
    pub pos: Vector<D>,
    pub p: f64,
}

/// Where a probe looks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Region<const D: usize> {
    /// Within r_c of a point.
    Point(Vector<D>),
    /// Within r_c (horizontally) of the vertical line through a point.
    Vertical(Vector<D>),
}

/// The owned fluid particles within r_c of `region`, in no particular order.
pub fn near<const D: usize>(sub: &Subdomain<D>, c: &Constants, region: Region<D>) -> Vec<Sample<D>> {
    let (x, vertical) = match region {
        Region::Point(x) => (x, false),
        Region::Vertical(x) => (x, true),
    };
    let grid = sub.grid();
    let dims = grid.dims();
    let centre = grid.local_coords(x);
    let mut lo = [0usize; D];
    let mut hi = [0usize; D];
    for k in 0..D {
        lo[k] = centre[k].saturating_sub(1);
        hi[k] = (centre[k] + 1).min(dims[k] - 1);
    }
    if vertical {
        lo[D - 1] = 0;
        hi[D - 1] = dims[D - 1] - 1;
    }
    let r2 = c.kernel.support2();
    let ps = &sub.particles;
    let mut out = Vec::new();
    let mut at = lo;
    loop {
        for j in sub.cells().range(grid.linear(at)) {
            if j >= sub.n_owned() || !ps.kind[j].is_water() {
                continue;
            }
            let mut d = x - ps.pos[j];
            if vertical {
                d[D - 1] = 0.0;
            }
            if d.norm2() < r2 {
                out.push(Sample { id: ps.id[j], pos: ps.pos[j], p: ps.p[j] });
            }
        }
        let mut k = D;
        loop {
            if k == 0 {
                return out;
            }
            k -= 1;
            if at[k] < hi[k] {
                at[k] += 1;
                break;
            }
            at[k] = lo[k];
        }
    }
}

/// Sorts samples gathered from any number of subdomains into the canonical order.
pub fn canonical<const D: usize>(mut samples: Vec<Sample<D>>) -> Vec<Sample<D>> {
    samples.sort_by_key(|s| s.id);
    samples
}

/// Largest x of the owned fluid particles, counting only those below `max_height` if set.
pub fn front<const D: usize>(sub: &Subdomain<D>, max_height: Option<f64>) -> Option<f64> {
    let ps = &sub.particles;
    (0..sub.n_owned())
        .filter(|&i| ps.kind[i] == Kind::Fluid && max_height.is_none_or(|h| ps.pos[i].z() <= h))
        .map(|i| ps.pos[i][0])
        .reduce(f64::max)
}

/// Fluid volume fraction φ(x) = Σ (m/ρ0) W(x − x_j) over `samples`: 1 inside still water.
pub fn fluid_fraction<const D: usize>(samples: &[Sample<D>], c: &Constants, x: Vector<D>) -> f64 {
    let vol = c.mass / c.rho0;
    samples.iter().map(|s| vol * c.kernel.w((x - s.pos).norm())).sum()
}

/// Height of the free surface on the vertical line through `xh` (its vertical coordinate
/// is ignored): the highest z in `z_range` where the fluid fraction of `samples` (collected
/// with [`Region::Vertical`]) is ½, sampled every `dz` and linearly interpolated. `None`
/// when dry.
pub fn water_level<const D: usize>(
    samples: &[Sample<D>],
    c: &Constants,
    xh: Vector<D>,
    z_range: (f64, f64),
    dz: f64,
) -> Option<f64> {
    let (z0, z1) = z_range;
    let n = ((z1 - z0) / dz).ceil().max(1.0) as usize;
    let at = |k: usize| {
        let mut x = xh;
        x[D - 1] = z0 + k as f64 * dz;
        x
    };
    let mut above = fluid_fraction(samples, c, at(n));
    for k in (0..n).rev() {
        let phi = fluid_fraction(samples, c, at(k));
        if phi >= 0.5 {
            let t = if phi > above { (phi - 0.5) / (phi - above) } else { 0.0 };
            return Some(z0 + (k as f64 + t) * dz);
        }
        above = phi;
    }
    None
}

/// Pressure at `x`: Shepard interpolation over `samples` (collected with
/// [`Region::Point`]); 0 when there are none.
pub fn pressure_at<const D: usize>(samples: &[Sample<D>], c: &Constants, x: Vector<D>) -> f64 {
    let (mut sw, mut swp) = (0.0, 0.0);
    for s in samples {
        let w = c.kernel.w((x - s.pos).norm());
        sw += w;
        swp += w * s.p;
    }
    if sw > 0.0 { swp / sw } else { 0.0 }
}

/// Water level on one subdomain (collect, order, evaluate).
pub fn water_level_local<const D: usize>(
    sub: &Subdomain<D>,
    c: &Constants,
    xh: Vector<D>,
    z_range: (f64, f64),
    dz: f64,
) -> Option<f64> {
    water_level(&canonical(near(sub, c, Region::Vertical(xh))), c, xh, z_range, dz)
}

/// Point pressure on one subdomain (collect, order, evaluate).
pub fn pressure_local<const D: usize>(sub: &Subdomain<D>, c: &Constants, x: Vector<D>) -> f64 {
    pressure_at(&canonical(near(sub, c, Region::Point(x))), c, x)
}
