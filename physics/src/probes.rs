//! Gauges evaluated on the particles: front, water level and flow depth, point and
//! sensor-face pressure, velocity, the force on a structure, run-up and inundation.
//!
//! A probe first collects the owned particles near its point, line, ball or box
//! ([`near`]): each subdomain contributes its own, and the collection is sorted by global
//! id before any sum ([`canonical`]), so a gauge has the same value, to the bit, on any
//! decomposition. Collection reads the cell table, which is rebuilt at the end of every
//! step, so the cells overlapping a region's reach hold every particle within it. The
//! extrema ([`front`], [`highest_in`], [`plan_cells`]) are max/min reductions, which do not
//! depend on the order either.
//!
//! ```text
//! Shepard value      ⟨f⟩(x) = Σ_j W(x − x_j) f_j / Σ_j W(x − x_j), fluid j only
//! fluid fraction     φ(x) = Σ_j (m/ρ0) W(x − x_j); the surface is the highest φ = ½
//! sensor face        p̄ = (1/K) Σ_k ⟨p⟩⁺(x_k) over K equal-area points x_k of the face
//!                    (2-D: a segment, K = 13; 3-D: a disc, K = 19), ⟨·⟩⁺ over the fluid
//!                    in front of it only: (x_j − x_k)·n > 0
//! structure force    F = Σ_b Σ_i m_i m_b (p_i/ρ_i² + p_b/ρ_b²) ∇_i W_ib
//!                    (b: wall and dummy particles of the structure, i: fluid; the
//!                    reaction to the pressure term of the correction stage, see
//!                    [`crate::stages`] step 5)
//! ```

use crate::particles::Kind;
use crate::stages::Constants;
use crate::subdomain::Subdomain;
use crate::vector::Vector;

/// A particle near a probe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample<const D: usize> {
    pub id: u64,
    pub kind: Kind,
    pub pos: Vector<D>,
    pub vel: Vector<D>,
    pub rho: f64,
    pub p: f64,
}

impl<const D: usize> Sample<D> {
    fn of(ps: &crate::particles::Particles<D>, j: usize) -> Self {
        Sample { id: ps.id[j], kind: ps.kind[j], pos: ps.pos[j], vel: ps.vel[j], rho: ps.rho[j], p: ps.p[j] }
    }
}

/// Where a probe looks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Region<const D: usize> {
    /// Fluid within r_c of a point.
    Point(Vector<D>),
    /// Fluid within r_c (horizontally) of the vertical line through a point.
    Vertical(Vector<D>),
    /// Fluid within `radius` of a point.
    Ball(Vector<D>, f64),
    /// The wall and dummy particles inside the box [lo, hi] and the fluid within r_c of it.
    Box(Vector<D>, Vector<D>),
}

/// The owned particles of `region`, in no particular order.
pub fn near<const D: usize>(sub: &Subdomain<D>, c: &Constants, region: Region<D>) -> Vec<Sample<D>> {
    let rc = c.kernel.support();
    let r2 = c.kernel.support2();
    let (lo, hi) = match region {
        Region::Point(x) | Region::Vertical(x) => (x - Vector([rc; D]), x + Vector([rc; D])),
        Region::Ball(x, r) => (x - Vector([r; D]), x + Vector([r; D])),
        Region::Box(lo, hi) => (lo - Vector([rc; D]), hi + Vector([rc; D])),
    };
    let wanted = |x: Vector<D>, kind: Kind| match region {
        Region::Point(at) => kind.is_water() && (at - x).norm2() < r2,
        Region::Ball(at, r) => kind.is_water() && (at - x).norm2() < r * r,
        Region::Vertical(at) => {
            let mut d = at - x;
            d[D - 1] = 0.0;
            kind.is_water() && d.norm2() < r2
        }
        Region::Box(blo, bhi) => match kind {
            Kind::Fluid => box_distance2(x, blo, bhi) < r2,
            Kind::Inlet => false,
            _ => (0..D).all(|k| x[k] >= blo[k] && x[k] <= bhi[k]),
        },
    };
    let grid = sub.grid();
    let dims = grid.dims();
    let (mut clo, mut chi) = (grid.local_coords(lo), grid.local_coords(hi));
    if matches!(region, Region::Vertical(_)) {
        (clo[D - 1], chi[D - 1]) = (0, dims[D - 1] - 1);
    }
    let ps = &sub.particles;
    let mut out = Vec::new();
    let mut at = clo;
    loop {
        for j in sub.cells().range(grid.linear(at)) {
            if j < sub.n_owned() && wanted(ps.pos[j], ps.kind[j]) {
                out.push(Sample::of(ps, j));
            }
        }
        let mut k = D;
        loop {
            if k == 0 {
                return out;
            }
            k -= 1;
            if at[k] < chi[k] {
                at[k] += 1;
                break;
            }
            at[k] = clo[k];
        }
    }
}

/// Squared distance from `x` to the box [lo, hi] (0 inside).
fn box_distance2<const D: usize>(x: Vector<D>, lo: Vector<D>, hi: Vector<D>) -> f64 {
    (0..D).map(|k| (lo[k] - x[k]).max(x[k] - hi[k]).max(0.0).powi(2)).sum()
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

/// Whether the plan coordinates (all but the vertical) of `x` lie in [lo, hi].
fn in_plan<const D: usize>(x: Vector<D>, lo: Vector<D>, hi: Vector<D>) -> bool {
    (0..D - 1).all(|k| x[k] >= lo[k] && x[k] <= hi[k])
}

/// Run-up on one subdomain: the highest z and the largest x of the owned fluid particles
/// whose plan position lies in [lo, hi] (vertical components ignored); `None` when none do.
pub fn highest_in<const D: usize>(sub: &Subdomain<D>, lo: Vector<D>, hi: Vector<D>) -> Option<(f64, f64)> {
    let ps = &sub.particles;
    (0..sub.n_owned())
        .filter(|&i| ps.kind[i] == Kind::Fluid && in_plan(ps.pos[i], lo, hi))
        .map(|i| (ps.pos[i].z(), ps.pos[i][0]))
        .reduce(|a, b| (a.0.max(b.0), a.1.max(b.1)))
}

/// A plan grid of square cells (of the horizontal coordinates: x in 2-D, x–y in 3-D)
/// starting at `lo`, cells numbered x fastest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanGrid<const D: usize> {
    pub lo: Vector<D>,
    pub cell: f64,
    /// Cells per horizontal axis; the vertical entry is 1.
    pub dims: [usize; D],
}

impl<const D: usize> PlanGrid<D> {
    /// The grid of `cell`-sized cells covering the plan box [lo, hi] (the last cell of each
    /// axis may reach past hi).
    pub fn covering(lo: Vector<D>, hi: Vector<D>, cell: f64) -> Self {
        let mut dims = [1; D];
        for k in 0..D - 1 {
            dims[k] = ((hi[k] - lo[k]) / cell).ceil().max(1.0) as usize;
        }
        Self { lo, cell, dims }
    }

    pub fn n_cells(&self) -> usize {
        self.dims.iter().product()
    }

    /// The cell holding the plan position of `x`, if inside the grid.
    pub fn index(&self, x: Vector<D>) -> Option<usize> {
        let mut at = 0;
        for k in (0..D - 1).rev() {
            let c = ((x[k] - self.lo[k]) / self.cell).floor();
            if !(c >= 0.0 && c < self.dims[k] as f64) {
                return None;
            }
            at = at * self.dims[k] + c as usize;
        }
        Some(at)
    }
}

/// Per plan cell of `grid`, from this subdomain's owned particles: (highest fluid centre
/// z, lowest wall-particle centre z), NaN where the cell has none. Reduce over subdomains
/// with max and min.
pub fn plan_cells<const D: usize>(sub: &Subdomain<D>, grid: &PlanGrid<D>) -> Vec<(f64, f64)> {
    let mut out = vec![(f64::NAN, f64::NAN); grid.n_cells()];
    let ps = &sub.particles;
    for i in 0..sub.n_owned() {
        let Some(k) = grid.index(ps.pos[i]) else { continue };
        let z = ps.pos[i].z();
        match ps.kind[i] {
            Kind::Fluid | Kind::Inlet => out[k].0 = max_defined(out[k].0, z),
            Kind::Wall => out[k].1 = min_defined(out[k].1, z),
            Kind::Dummy => {}
        }
    }
    out
}

/// max(a, b), NaN standing for "none".
pub fn max_defined(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        b
    } else if b.is_nan() {
        a
    } else {
        a.max(b)
    }
}

/// min(a, b), NaN standing for "none".
pub fn min_defined(a: f64, b: f64) -> f64 {
    if a.is_nan() {
        b
    } else if b.is_nan() {
        a
    } else {
        a.min(b)
    }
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

/// Flow depth on the vertical line through `xh` over ground at `bed`: the free surface
/// found between `bed` and `top` (a ceiling: fluid centres above it are left out, so water
/// on a slab above does not count) minus `bed`; 0 when dry.
pub fn flow_depth<const D: usize>(
    samples: &[Sample<D>],
    c: &Constants,
    xh: Vector<D>,
    (bed, top): (f64, f64),
    dz: f64,
) -> f64 {
    let below: Vec<Sample<D>> = samples.iter().filter(|s| s.pos.z() <= top).copied().collect();
    water_level(&below, c, xh, (bed, top), dz).map_or(0.0, |z| (z - bed).max(0.0))
}

/// Shepard interpolation at `x` of `f` over the fluid `samples` that `keep` admits and
/// that lie within r_c; `None` when there are none.
fn shepard<const D: usize, T>(
    samples: &[Sample<D>],
    c: &Constants,
    x: Vector<D>,
    keep: impl Fn(&Sample<D>) -> bool,
    f: impl Fn(&Sample<D>) -> T,
) -> Option<T>
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let mut sw = 0.0;
    let mut sum: Option<T> = None;
    for s in samples.iter().filter(|s| s.kind == Kind::Fluid && keep(s)) {
        let w = c.kernel.w((x - s.pos).norm());
        if w > 0.0 {
            sw += w;
            let v = f(s) * w;
            sum = Some(sum.map_or(v, |a| a + v));
        }
    }
    sum.map(|s| s * (1.0 / sw))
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

/// Fluid velocity at `x`: Shepard interpolation over `samples` (collected with
/// [`Region::Point`]); zero when there are none.
pub fn velocity_at<const D: usize>(samples: &[Sample<D>], c: &Constants, x: Vector<D>) -> Vector<D> {
    shepard(samples, c, x, |_| true, |s| s.vel).unwrap_or(Vector::ZERO)
}

/// Two unit vectors perpendicular to the unit vector `n` and to each other (in 2-D the
/// second is zero).
fn tangents<const D: usize>(n: Vector<D>) -> (Vector<D>, Vector<D>) {
    let mut t1 = Vector::ZERO;
    let mut t2 = Vector::ZERO;
    if D == 2 {
        (t1[0], t1[1]) = (-n[1], n[0]);
    } else if D == 3 {
        // the axis least aligned with n, made perpendicular to it
        let k = (0..3).min_by(|&a, &b| n[a].abs().total_cmp(&n[b].abs())).unwrap_or(0);
        let mut e = Vector::ZERO;
        e[k] = 1.0;
        t1 = e - n * e.dot(n);
        t1 = t1 * (1.0 / t1.norm());
        (t2[0], t2[1], t2[2]) = (n[1] * t1[2] - n[2] * t1[1], n[2] * t1[0] - n[0] * t1[2], n[0] * t1[1] - n[1] * t1[0]);
    }
    (t1, t2)
}

/// The equal-area points of a sensor face of `diameter` centred at `x`, perpendicular to
/// the unit normal `n`: in 2-D the midpoints of 13 equal pieces of the segment; in 3-D
/// the disc cut into 19 cells of equal area (a centre disc of radius R/√19 and two rings
/// of 6 and 12 cells out to R√(7/19) and R), each cell's point at its ring's area-halving
/// radius (0, R√(4/19), R√(13/19)) and mid-angle.
pub fn sensor_face<const D: usize>(x: Vector<D>, n: Vector<D>, diameter: f64) -> Vec<Vector<D>> {
    let r = 0.5 * diameter;
    let (t1, t2) = tangents(n);
    if D == 2 {
        const K: usize = 13;
        return (0..K).map(|k| x + t1 * (r * (-1.0 + (2 * k + 1) as f64 / K as f64))).collect();
    }
    let mut out = vec![x];
    for (count, radius2, phase) in [(6, 4.0 / 19.0, 0.0), (12, 13.0 / 19.0, 0.5)] {
        let radius = r * f64::sqrt(radius2);
        for k in 0..count {
            let a = std::f64::consts::TAU * (k as f64 + phase) / count as f64;
            out.push(x + t1 * (radius * a.cos()) + t2 * (radius * a.sin()));
        }
    }
    out
}

/// What a pressure transducer of `diameter` with its face at `x` (unit normal `n`, from
/// the wall into the fluid) reads: the mean over its [`sensor_face`] points of the Shepard
/// pressure of the fluid in front of each point; a point without fluid in front reads 0.
/// `diameter` 0 is a one-sided point sensor. `samples` must hold the fluid within
/// r_c + diameter/2 of `x` ([`Region::Ball`]).
pub fn sensor_pressure<const D: usize>(
    samples: &[Sample<D>],
    c: &Constants,
    x: Vector<D>,
    n: Vector<D>,
    diameter: f64,
) -> f64 {
    let face = if diameter > 0.0 { sensor_face(x, n, diameter) } else { vec![x] };
    let r2 = c.kernel.support2();
    let sum: f64 = face
        .iter()
        .map(|&xf| {
            let front = |s: &Sample<D>| (s.pos - xf).dot(n) > 0.0 && (s.pos - xf).norm2() < r2;
            shepard(samples, c, xf, front, |s| s.p).unwrap_or(0.0)
        })
        .sum();
    sum / face.len() as f64
}

/// Force of the fluid on the wall and dummy particles among `samples` (collected with
/// [`Region::Box`], in canonical order): F = Σ_b Σ_i m² (p_i/ρ_i² + p_b/ρ_b²) ∇_i W_ib,
/// with ∇_i W_ib = F(r) (x_i − x_b) pointing from the fluid towards the structure (F < 0),
/// so water pushing on a face gives a force into the structure: +x on an upstream face
/// that looks towards −x. N in 3-D, N per metre in 2-D.
pub fn structure_force<const D: usize>(samples: &[Sample<D>], c: &Constants) -> Vector<D> {
    let rc = c.kernel.support();
    let fluid: Vec<&Sample<D>> = samples.iter().filter(|s| s.kind == Kind::Fluid).collect();
    if fluid.is_empty() {
        return Vector::ZERO;
    }
    // bin the fluid into cells of edge r_c, sorted by (cell, id)
    let mut lo = fluid[0].pos;
    let mut hi = fluid[0].pos;
    for s in &fluid {
        for k in 0..D {
            lo[k] = lo[k].min(s.pos[k]);
            hi[k] = hi[k].max(s.pos[k]);
        }
    }
    let mut dims = [0usize; D];
    for k in 0..D {
        dims[k] = ((hi[k] - lo[k]) / rc).floor() as usize + 1;
    }
    let coords = |x: Vector<D>| -> [i64; D] {
        let mut c = [0i64; D];
        for k in 0..D {
            c[k] = ((x[k] - lo[k]) / rc).floor() as i64;
        }
        c
    };
    let linear = |c: [i64; D]| -> Option<usize> {
        let mut at = 0usize;
        for k in (0..D).rev() {
            if c[k] < 0 || c[k] >= dims[k] as i64 {
                return None;
            }
            at = at * dims[k] + c[k] as usize;
        }
        Some(at)
    };
    let mut order: Vec<(usize, usize)> =
        fluid.iter().enumerate().map(|(i, s)| (linear(coords(s.pos)).unwrap_or(0), i)).collect();
    order.sort_unstable();
    let m2 = c.mass * c.mass;
    let mut total = Vector::ZERO;
    for b in samples.iter().filter(|s| s.kind != Kind::Fluid) {
        let pb = b.p / (b.rho * b.rho);
        let cb = coords(b.pos);
        let mut on_b = Vector::ZERO;
        let mut offset = [-1i64; D];
        loop {
            let mut at = cb;
            for k in 0..D {
                at[k] += offset[k];
            }
            if let Some(l) = linear(at) {
                let cell = order.partition_point(|o| o.0 < l)..order.partition_point(|o| o.0 <= l);
                for &(_, i) in &order[cell] {
                    let s = fluid[i];
                    let r = s.pos - b.pos;
                    let d = r.norm();
                    if d < rc && d > 0.0 {
                        on_b += r * (m2 * (s.p / (s.rho * s.rho) + pb) * c.kernel.f(d));
                    }
                }
            }
            let mut k = 0;
            while k < D && offset[k] == 1 {
                offset[k] = -1;
                k += 1;
            }
            if k == D {
                break;
            }
            offset[k] += 1;
        }
        total += on_b;
    }
    total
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

#[cfg(test)]
#[path = "probes_tests.rs"]
mod tests;
