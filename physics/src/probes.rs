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
mod tests {
    use super::*;
    use crate::kernel::{Kernel, KernelKind};
    use crate::neighbours::CellGrid;
    use crate::particles::{Particle, Particles};
    use crate::stages::WallPressure;

    const DX: f64 = 0.01;
    const RHO: f64 = 1000.0;
    const G: f64 = 9.81;

    fn constants(d: usize) -> Constants {
        let h = 1.4 * DX;
        Constants {
            kernel: Kernel::new(KernelKind::WendlandC2, h, d),
            mass: RHO * DX.powi(d as i32),
            rho0: RHO,
            nu: 1e-6,
            eta2: 0.01 * h * h,
            lap_scale: 1.0,
            a0: 0.0,
            alpha: 0.0,
            beta: 0.95,
            allow_negative_pressure: false,
            wall_pressure: WallPressure::Extrapolated,
            wall_gap: 0.5 * DX,
            wall_damping: 0.0,
        }
    }

    fn sample<const D: usize>(id: u64, kind: Kind, pos: Vector<D>, p: f64) -> Sample<D> {
        Sample { id, kind, pos, vel: Vector::ZERO, rho: RHO, p }
    }

    /// Still water of depth `h` in 2-D over x ∈ [0, w] (centres dx/2 inside), with a wall
    /// at x = w made of `layers` columns of boundary particles behind it (the first a wall
    /// layer at w + dx/2, dummies further out), every particle at ρ0 g (h − z).
    fn still_water_against_wall(h: f64, w: f64, layers: usize) -> Vec<Sample<2>> {
        let mut out = Vec::new();
        let nz = (h / DX).round() as usize;
        let nx = (w / DX).round() as usize;
        let p = |z: f64| RHO * G * (h - z);
        for j in 0..nz {
            let z = (j as f64 + 0.5) * DX;
            for i in 0..nx {
                let x = (i as f64 + 0.5) * DX;
                out.push(sample(out.len() as u64, Kind::Fluid, Vector([x, z]), p(z)));
            }
            for l in 0..layers {
                let kind = if l == 0 { Kind::Wall } else { Kind::Dummy };
                let x = w + (l as f64 + 0.5) * DX;
                out.push(sample(out.len() as u64, kind, Vector([x, z]), p(z)));
            }
        }
        out
    }

    #[test]
    fn hydrostatic_force_on_a_wall_is_rho_g_h2_over_2() {
        let c = constants(2);
        let h = 0.4;
        let s = canonical(still_water_against_wall(h, 0.3, 3));
        let f = structure_force(&s, &c);
        let want = 0.5 * RHO * G * h * h;
        println!("F = {:?} N/m, ρ g H²/2 = {want} N/m", f.0);
        assert!(f[0] > 0.0, "water on the wall's upstream face pushes +x");
        assert!((f[0] / want - 1.0).abs() < 0.03, "Fx = {} against {want}", f[0]);
        assert!(f[1].abs() < 0.03 * want, "Fz = {}", f[1]);
        // no fluid, no force; a structure without pressure feels none
        let dry: Vec<_> = s.iter().filter(|x| x.kind != Kind::Fluid).copied().collect();
        assert_eq!(structure_force(&dry, &c), Vector::ZERO);
        let calm: Vec<_> = s.iter().map(|x| Sample { p: 0.0, ..*x }).collect();
        assert_eq!(structure_force(&calm, &c), Vector::ZERO);
    }

    #[test]
    fn force_of_a_mirrored_set_is_mirrored() {
        let c = constants(2);
        let s = still_water_against_wall(0.2, 0.2, 3);
        let mirrored: Vec<_> = s.iter().map(|x| Sample { pos: Vector([-x.pos[0], x.pos[1]]), ..*x }).collect();
        let (f, g) = (structure_force(&s, &c), structure_force(&mirrored, &c));
        assert!((f[0] + g[0]).abs() <= 1e-9 * f[0].abs(), "{f:?} against {g:?}");
        assert!(g[0] < 0.0);
    }

    #[test]
    fn velocity_is_the_shepard_mean_and_zero_when_dry() {
        let c = constants(3);
        let mut s = Vec::new();
        for (i, x) in [-0.5, 0.0, 0.5].iter().enumerate() {
            let mut a = sample(i as u64, Kind::Fluid, Vector([x * DX, 0.0, 0.0]), 0.0);
            a.vel = Vector([1.0, -2.0, 0.5]);
            s.push(a);
        }
        s.push(Sample { vel: Vector([9.0, 9.0, 9.0]), ..sample(7, Kind::Wall, Vector([0.0, 0.0, DX]), 0.0) });
        let u = velocity_at(&s, &c, Vector([0.1 * DX, 0.0, 0.0]));
        for (k, want) in [1.0, -2.0, 0.5].iter().enumerate() {
            assert!((u[k] - want).abs() < 1e-12, "{u:?}: wall particles are not fluid");
        }
        assert_eq!(velocity_at(&s, &c, Vector([1.0, 0.0, 0.0])), Vector::ZERO);
    }

    #[test]
    fn sensor_face_points_are_on_the_face_and_centred() {
        let n = Vector([-1.0, 0.0, 0.0]);
        let x = Vector([2.0, 0.5, 0.1]);
        let face = sensor_face(x, n, 0.009);
        assert_eq!(face.len(), 19);
        let mut mean = Vector::ZERO;
        for &f in &face {
            assert!((f - x).dot(n).abs() < 1e-15, "{f:?} off the face");
            assert!((f - x).norm() <= 0.0045 + 1e-15);
            mean += f * (1.0 / 19.0);
        }
        assert!((mean - x).norm() < 1e-12, "{mean:?}");
        let line = sensor_face(Vector([0.0, 0.1]), Vector([0.0, 1.0]), 0.013);
        assert_eq!(line.len(), 13);
        assert!(line.iter().all(|p| p[1] == 0.1) && (line[0][0].abs() - 0.006).abs() < 1e-12);
    }

    #[test]
    fn sensor_reads_only_the_fluid_in_front_and_averages_a_gradient() {
        let c = constants(2);
        // fluid left of x = 0 at 100 Pa, "fluid" right of it at 1 Pa behind the sensor
        let mut s = Vec::new();
        for i in -4..4 {
            for j in -4..=4 {
                let pos = Vector([(i as f64 + 0.5) * DX, j as f64 * DX]);
                s.push(sample(s.len() as u64, Kind::Fluid, pos, if i < 0 { 100.0 } else { 1.0 }));
            }
        }
        let n = Vector([-1.0, 0.0]);
        let p = sensor_pressure(&s, &c, Vector::ZERO, n, 0.0);
        assert!((p - 100.0).abs() < 1e-9, "{p}");
        assert!(pressure_at(&s, &c, Vector::ZERO) < 60.0, "the two-sided point value mixes both");
        // a linear pressure along the face averages to its centre value, a dry half reads 0
        let lin: Vec<_> = s.iter().map(|x| Sample { p: 50.0 + 1000.0 * x.pos[1], ..*x }).collect();
        let p = sensor_pressure(&lin, &c, Vector::ZERO, n, 0.02);
        assert!((p - 50.0).abs() < 1e-9, "{p}");
        let wet_below: Vec<_> = lin.iter().filter(|x| x.pos[1] < -0.5 * DX).copied().collect();
        let far = sensor_pressure(&wet_below, &c, Vector([0.0, 0.05]), n, 0.02);
        assert_eq!(far, 0.0);
    }

    #[test]
    fn flow_depth_stops_at_the_ceiling_and_is_zero_when_dry() {
        let c = constants(2);
        let mut s = Vec::new();
        // a layer 0.1 m deep on a bed at z = 0.2, and water on a slab from 0.5 to 0.6
        for (z0, z1) in [(0.2, 0.3), (0.5, 0.6)] {
            let n = ((z1 - z0) / DX).round() as usize;
            for j in 0..n {
                for i in -3..=3 {
                    let pos = Vector([i as f64 * DX, z0 + (j as f64 + 0.5) * DX]);
                    s.push(sample(s.len() as u64, Kind::Fluid, pos, 0.0));
                }
            }
        }
        let d = flow_depth(&s, &c, Vector::ZERO, (0.2, 0.45), DX / 4.0);
        assert!((d - 0.1).abs() < 0.5 * DX, "depth {d}");
        let whole = flow_depth(&s, &c, Vector::ZERO, (0.2, 1.0), DX / 4.0);
        assert!((whole - 0.4).abs() < 0.5 * DX, "without a ceiling the slab's water counts: {whole}");
        assert_eq!(flow_depth(&s, &c, Vector([1.0, 0.0]), (0.2, 0.45), DX / 4.0), 0.0);
    }

    fn subdomain(raw: &[(Kind, [f64; 2])]) -> Subdomain<2> {
        let mut ps = Particles::default();
        for (id, (kind, x)) in raw.iter().enumerate() {
            let id = id as u64;
            ps.push(Particle { id, kind: *kind, pos: Vector(*x), vel: Vector::ZERO, rho: RHO, p: 0.0, parent: id });
        }
        let grid = CellGrid::covering(Vector::ZERO, 0.1, Vector([-0.2, -0.2]), Vector([1.0, 1.0]));
        let mut s = Subdomain::new(ps, grid);
        s.rebuild(0.01);
        s
    }

    #[test]
    fn run_up_and_plan_cells_reduce_over_their_region() {
        let raw = [
            (Kind::Fluid, [0.15, 0.30]),
            (Kind::Fluid, [0.35, 0.42]),
            (Kind::Fluid, [0.55, 0.60]),
            (Kind::Wall, [0.35, 0.20]),
            (Kind::Wall, [0.31, 0.25]),
            (Kind::Dummy, [0.33, 0.10]),
        ];
        let sub = subdomain(&raw);
        let (lo, hi) = (Vector([0.1, 0.0]), Vector([0.5, 0.0]));
        assert_eq!(highest_in(&sub, lo, hi), Some((0.42, 0.35)));
        assert_eq!(highest_in(&sub, Vector([0.7, 0.0]), Vector([0.9, 0.0])), None);
        let grid = PlanGrid::covering(Vector([0.1, 0.0]), Vector([0.45, 0.0]), 0.1);
        assert_eq!(grid.dims, [4, 1]);
        let cells = plan_cells(&sub, &grid);
        assert_eq!(cells[0].0, 0.30);
        assert!(cells[0].1.is_nan() && cells[1].0.is_nan() && cells[1].1.is_nan());
        assert_eq!(cells[2], (0.42, 0.20), "the dummy is not ground");
        assert_eq!(grid.index(Vector([0.55, 0.0])), None);
    }

    #[test]
    fn box_region_takes_the_structure_and_the_fluid_near_it() {
        let raw = [
            (Kind::Wall, [0.50, 0.05]),
            (Kind::Dummy, [0.52, 0.05]),
            (Kind::Wall, [0.70, 0.05]),
            (Kind::Fluid, [0.48, 0.05]),
            (Kind::Fluid, [0.30, 0.05]),
        ];
        let sub = subdomain(&raw);
        let c = constants(2);
        let got = canonical(near(&sub, &c, Region::Box(Vector([0.495, 0.0]), Vector([0.6, 0.1]))));
        assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), [0, 1, 3]);
        let ball = canonical(near(&sub, &c, Region::Ball(Vector([0.3, 0.05]), 0.15)));
        assert_eq!(ball.iter().map(|s| s.id).collect::<Vec<_>>(), [4], "fluid only");
    }
}
