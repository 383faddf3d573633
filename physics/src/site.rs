//! Boundary particles of analytic solids — terrain, buildings, meshes, any
//! [`eisph_geometry::Solid`] — on the scene lattice x = (k + ½) dx, by the rule of
//! [`crate::boundary`]: a solid site at Chebyshev lattice distance d from open space is a
//! wall particle for d = 1 and a dummy for 2 ≤ d ≤ L.
//!
//! A tile chunk is classified at once: each column of sites within 2L − 1 of it gets its
//! solid runs from the solids (one [`Solid::column`] query per solid), f0 = the lattice
//! steps to the nearest open site along the column, and the Chebyshev distance follows by
//! two separable min-filters, f1 = min_|a|≤L max(|a|, f0(i + a)) along x and the same
//! along y.

use crate::neighbours::CellGrid;
use crate::particles::{Kind, Particle, Particles};
use crate::tiles::{Tile, plan_tiles, tile_box, tile_of};
use crate::vector::Vector;
use eisph_geometry::{Interval, Solid};
use std::sync::Arc;

/// The boundary particles of analytic solids on the scene lattice (3-D).
///
/// `world` is the region water may occupy, as lattice sites `wlo..whi`: beside and below
/// it is solid (the site is a closed basin with vertical sides), above its top is air.
#[derive(Clone, Debug)]
pub struct SiteWalls {
    solids: Vec<Arc<dyn Solid>>,
    /// Each solid's plan box and top: nothing of it is outside (a quick reject).
    reach: Vec<([f64; 2], [f64; 2], f64)>,
    dx: f64,
    layers: i64,
    wlo: [i64; 3],
    whi: [i64; 3],
    /// The id lattice: every site that can hold a particle.
    lo: [i64; 3],
    hi: [i64; 3],
    base: u64,
}

/// A column's solid sites as sorted, disjoint runs `[a, b)` of k; everything below the
/// first run's start when it is [`SiteWalls::floor`] counts as solid.
type Runs = Vec<(i64, i64)>;

impl SiteWalls {
    /// `world_min`, `world_max` [m]: the region of water and air; the lattice sites whose
    /// centres lie inside it are the world.
    pub fn new(
        solids: Vec<Arc<dyn Solid>>,
        dx: f64,
        layers: usize,
        world_min: [f64; 3],
        world_max: [f64; 3],
        base: u64,
    ) -> Self {
        let l = layers as i64;
        let mut wlo = [0i64; 3];
        let mut whi = [0i64; 3];
        for a in 0..3 {
            wlo[a] = (world_min[a] / dx - 0.5).ceil() as i64;
            whi[a] = (world_max[a] / dx - 0.5).ceil() as i64;
        }
        let lo = [wlo[0] - l, wlo[1] - l, wlo[2] - l];
        let hi = [whi[0] + l, whi[1] + l, whi[2]];
        let reach = solids
            .iter()
            .map(|s| {
                let b = s.bounds();
                ([b.min[0], b.min[1]], [b.max[0], b.max[1]], b.max[2])
            })
            .collect();
        Self { solids, reach, dx, layers: l, wlo, whi, lo, hi, base }
    }

    /// One past the last id of the site's lattice.
    pub fn end_id(&self) -> u64 {
        self.base + (0..3).map(|a| (self.hi[a] - self.lo[a]) as u64).product::<u64>()
    }

    /// The box of every particle this site can make [m].
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let f = |k: [i64; 3]| k.map(|v| v as f64 * self.dx);
        (f(self.lo), f(self.hi))
    }

    /// Which solid point `x` is in: the index of the first solid containing it,
    /// `usize::MAX` beside or below the world, `None` in open space (water or air).
    /// `scratch` holds the column stretches (reused: containment asks every fluid
    /// particle every step).
    pub fn solid_at(&self, x: [f64; 3], scratch: &mut Vec<Interval>) -> Option<usize> {
        let inside_plan = (0..2).all(|a| x[a] >= self.wlo[a] as f64 * self.dx && x[a] < self.whi[a] as f64 * self.dx);
        if !inside_plan || x[2] < self.wlo[2] as f64 * self.dx {
            return (x[2] < self.whi[2] as f64 * self.dx).then_some(usize::MAX);
        }
        self.solids.iter().zip(&self.reach).position(|(s, (lo, hi, top))| {
            if x[0] < lo[0] || x[0] > hi[0] || x[1] < lo[1] || x[1] > hi[1] || x[2] >= *top {
                return false;
            }
            scratch.clear();
            s.column(x[0], x[1], scratch);
            scratch.iter().any(|iv| x[2] >= iv.lo && x[2] < iv.hi)
        })
    }

    /// How far `x` is inside the solid [m]: the shortest way out along ±x, ±y, ±z, found
    /// in steps of dx/8 up to `limit` (0 in open space; `limit` if no way out is nearer).
    pub fn depth_inside(&self, x: [f64; 3], limit: f64, scratch: &mut Vec<Interval>) -> f64 {
        way_out(x, self.dx / 8.0, limit, |p| self.solid_at(p, scratch).is_some())
    }

    /// The centres of the lowest and highest sites of the id lattice.
    pub fn site_extremes(&self) -> ([f64; 3], [f64; 3]) {
        (self.site(self.lo), self.site([self.hi[0] - 1, self.hi[1] - 1, self.hi[2] - 1]))
    }

    fn site(&self, k: [i64; 3]) -> [f64; 3] {
        k.map(|v| (v as f64 + 0.5) * self.dx)
    }

    fn id(&self, k: [i64; 3]) -> u64 {
        let mut l = 0u64;
        for a in 0..3 {
            l = l * (self.hi[a] - self.lo[a]) as u64 + (k[a] - self.lo[a]) as u64;
        }
        self.base + l
    }

    /// The lowest k the classification looks at; below it everything is solid.
    fn floor(&self) -> i64 {
        self.lo[2] - self.layers - 1
    }

    /// The solid runs of column (i, j), clipped to `floor..hi_z + L`.
    fn column(&self, i: i64, j: i64, scratch: &mut Vec<Interval>) -> Runs {
        let (floor, top) = (self.floor(), self.hi[2] + self.layers + 1);
        let inside_plan = i >= self.wlo[0] && i < self.whi[0] && j >= self.wlo[1] && j < self.whi[1];
        if !inside_plan {
            return vec![(floor, self.whi[2])];
        }
        scratch.clear();
        let [x, y, _] = self.site([i, j, 0]);
        for s in &self.solids {
            s.column(x, y, scratch);
        }
        // site k is solid when (k + ½) dx ∈ [lo, hi): k ∈ [⌈lo/dx − ½⌉, ⌈hi/dx − ½⌉)
        let to_k = |z: f64| -> i64 {
            if z.is_finite() {
                ((z / self.dx - 0.5).ceil() as i64).clamp(floor, top)
            } else if z < 0.0 {
                floor
            } else {
                top
            }
        };
        let mut runs: Runs = scratch.iter().map(|iv| (to_k(iv.lo), to_k(iv.hi))).filter(|r| r.1 > r.0).collect();
        runs.push((floor, self.wlo[2])); // below the world
        runs.sort_unstable();
        let mut merged: Runs = Vec::with_capacity(runs.len());
        for r in runs {
            match merged.last_mut() {
                Some(last) if r.0 <= last.1 => last.1 = last.1.max(r.1),
                _ => merged.push(r),
            }
        }
        merged
    }

    /// Lattice steps from site k of a column with solid `runs` to its nearest open site,
    /// capped at `cap`.
    fn to_open(runs: &Runs, floor: i64, k: i64, cap: u8) -> u8 {
        let at = runs.partition_point(|r| r.1 <= k);
        match runs.get(at) {
            Some(&(a, b)) if a <= k => {
                let up = b - k;
                let down = if a <= floor { i64::MAX } else { k - a + 1 };
                up.min(down).min(cap as i64) as u8
            }
            _ => 0,
        }
    }

    /// Every tile of the site's plan box.
    pub fn tiles<const D: usize>(&self, grid: &CellGrid<D>) -> Vec<Tile> {
        let (lo, hi) = self.bounds();
        let (t0, t1) = plan_tiles(grid, &lo, &hi);
        (t0[0]..=t1[0]).flat_map(|a| (t0[1]..=t1[1]).map(move |b| [a, b])).collect()
    }

    /// Makes the particles of this site that lie in `tiles` of `grid` (any order, no
    /// repeats), tile chunks at a time.
    pub fn generate_tiles<const D: usize>(&self, grid: &CellGrid<D>, tiles: &[Tile], out: &mut Particles<D>) {
        const CHUNK: i64 = 8;
        let mut sorted: Vec<Tile> = tiles.to_vec();
        sorted.sort_unstable_by_key(|t| (t[0].div_euclid(CHUNK), t[1].div_euclid(CHUNK), t[0], t[1]));
        let mut s = 0;
        while s < sorted.len() {
            let chunk = [sorted[s][0].div_euclid(CHUNK), sorted[s][1].div_euclid(CHUNK)];
            let mut e = s + 1;
            while e < sorted.len() && [sorted[e][0].div_euclid(CHUNK), sorted[e][1].div_euclid(CHUNK)] == chunk {
                e += 1;
            }
            self.generate_chunk(grid, &sorted[s..e], out);
            s = e;
        }
    }

    /// The site index range `[k0, k1)` of axis `a` whose centres may lie in `[x0, x1)`.
    fn index_range(&self, a: usize, x0: f64, x1: f64) -> (i64, i64) {
        let k0 = ((x0 / self.dx - 0.5).floor() as i64 - 1).max(self.lo[a]);
        let k1 = ((x1 / self.dx - 0.5).ceil() as i64 + 1).min(self.hi[a]);
        (k0, k1)
    }

    fn generate_chunk<const D: usize>(&self, grid: &CellGrid<D>, tiles: &[Tile], out: &mut Particles<D>) {
        let l = self.layers;
        let cap = (l + 1) as u8;
        // plan sites of the tiles
        let (mut p0, mut p1) = ([i64::MAX; 2], [i64::MIN; 2]);
        for &t in tiles {
            let (b0, b1) = tile_box(grid, t);
            for a in 0..2 {
                let (k0, k1) = self.index_range(a, b0[a], b1[a]);
                p0[a] = p0[a].min(k0);
                p1[a] = p1[a].max(k1);
            }
        }
        if (0..2).any(|a| p1[a] <= p0[a]) {
            return;
        }
        // depth is needed L − 1 around the sites (parents), columns 2L − 1 around
        let m_depth = l - 1;
        let m_col = 2 * l - 1;
        let (c0, c1) = ([p0[0] - m_col, p0[1] - m_col], [p1[0] + m_col, p1[1] + m_col]);
        let cw = [(c1[0] - c0[0]) as usize, (c1[1] - c0[1]) as usize];
        let mut scratch = Vec::new();
        let cols: Vec<Runs> = (0..cw[0] * cw[1])
            .map(|n| self.column(c0[0] + (n / cw[1]) as i64, c0[1] + (n % cw[1]) as i64, &mut scratch))
            .collect();
        // z range: from L below the lowest open site to the highest solid one, inside the
        // id lattice (only solid sites there can be within L of an open one)
        let (floor, mut z0, mut z1) = (self.floor(), i64::MAX, i64::MIN);
        for runs in &cols {
            let lowest_open = match runs.first() {
                Some(&(a, b)) if a <= floor => b,
                _ => floor,
            };
            z0 = z0.min(lowest_open - l);
            if let Some(&(_, b)) = runs.last() {
                z1 = z1.max(b);
            }
        }
        let (z0, z1) = (z0.max(self.lo[2]), z1.min(self.hi[2]));
        if z1 <= z0 {
            return;
        }
        let nz = (z1 - z0) as usize;
        // Chebyshev distance to open, separable: f0 per column, then min over x, then y
        let f0: Vec<u8> =
            cols.iter().flat_map(|runs| (z0..z1).map(move |k| Self::to_open(runs, floor, k, cap))).collect();
        let spread = |src: &[u8], w: [usize; 2], axis: usize, m: i64| -> (Vec<u8>, [usize; 2]) {
            let mut nw = w;
            nw[axis] -= 2 * m as usize;
            let mut dst = vec![cap; nw[0] * nw[1] * nz];
            for i in 0..nw[0] {
                for j in 0..nw[1] {
                    for z in 0..nz {
                        let mut best = cap;
                        for d in -m..=m {
                            let (si, sj) = if axis == 0 {
                                ((i as i64 + m + d) as usize, j)
                            } else {
                                (i, (j as i64 + m + d) as usize)
                            };
                            let v = src[(si * w[1] + sj) * nz + z].max(d.unsigned_abs() as u8);
                            best = best.min(v);
                        }
                        dst[(i * nw[1] + j) * nz + z] = best;
                    }
                }
            }
            (dst, nw)
        };
        let (f1, w1) = spread(&f0, cw, 0, l);
        let (depth, dw) = spread(&f1, w1, 1, l);
        // depth covers plan sites c0 + L .. c1 − L = p0 − m_depth .. p1 + m_depth
        let d0 = [c0[0] + l, c0[1] + l];
        let depth_at = |k: [i64; 3]| -> u8 {
            let (i, j) = (k[0] - d0[0], k[1] - d0[1]);
            if i < 0 || j < 0 || i >= dw[0] as i64 || j >= dw[1] as i64 || k[2] < z0 || k[2] >= z1 {
                return cap;
            }
            depth[(i as usize * dw[1] + j as usize) * nz + (k[2] - z0) as usize]
        };
        let offsets = parent_offsets::<3>(m_depth);
        let wanted: std::collections::HashSet<Tile> = tiles.iter().copied().collect();
        for i in p0[0]..p1[0] {
            for j in p0[1]..p1[1] {
                let [x, y, _] = self.site([i, j, 0]);
                let mut probe = Vector::<D>::ZERO;
                probe[0] = x;
                if D == 3 {
                    probe[1] = y;
                }
                if !wanted.contains(&tile_of(grid, probe)) {
                    continue;
                }
                for k in z0..z1 {
                    let d = depth_at([i, j, k]);
                    if d == 0 || d as i64 > l {
                        continue;
                    }
                    let (kind, parent) = if d == 1 {
                        (Kind::Wall, [i, j, k])
                    } else {
                        let p = offsets
                            .iter()
                            .map(|o| [i + o[0], j + o[1], k + o[2]])
                            .find(|&q| depth_at(q) == 1 && (0..3).all(|a| q[a] >= self.lo[a] && q[a] < self.hi[a]));
                        match p {
                            Some(p) => (Kind::Dummy, p),
                            None => continue, // cannot happen: an open site is ≤ L away
                        }
                    };
                    let pos = Vector::from_slice(&self.site([i, j, k])[..D]).unwrap_or(Vector::ZERO);
                    out.push(Particle {
                        id: self.id([i, j, k]),
                        kind,
                        pos,
                        vel: Vector::ZERO,
                        rho: 0.0,
                        p: 0.0,
                        parent: self.id(parent),
                    });
                }
            }
        }
    }
}

/// How far `x` is inside what `solid` says is solid: the shortest way out along the ±
/// axes, in `step`s up to `limit` (0 when `x` is not solid; `limit` if no way out is
/// nearer).
pub(crate) fn way_out<const N: usize>(
    x: [f64; N],
    step: f64,
    limit: f64,
    mut solid: impl FnMut([f64; N]) -> bool,
) -> f64 {
    if !solid(x) {
        return 0.0;
    }
    let mut s = step;
    while s < limit {
        for a in 0..N {
            for sign in [-1.0, 1.0] {
                let mut p = x;
                p[a] += sign * s;
                if !solid(p) {
                    return s;
                }
            }
        }
        s += step;
    }
    limit
}

/// Offsets within Chebyshev radius `m` in `N` dimensions, nearest first: by squared
/// length, then the lowest axis along which they move, then the positive side (a dummy's
/// parent search order; polygon walls use it in 2-D).
pub(crate) fn parent_offsets<const N: usize>(m: i64) -> Vec<[i64; N]> {
    let side = (2 * m + 1) as usize;
    let mut v: Vec<[i64; N]> = (0..side.pow(N as u32))
        .map(|mut n| {
            let mut o = [0i64; N];
            for a in (0..N).rev() {
                o[a] = (n % side) as i64 - m;
                n /= side;
            }
            o
        })
        .filter(|o| o.iter().any(|&c| c != 0))
        .collect();
    let key = |o: &[i64; N]| {
        let first = (0..N).find(|&a| o[a] != 0).unwrap_or(0);
        (o.iter().map(|c| c * c).sum::<i64>(), first, -o[first].signum(), o.map(|c| -c))
    };
    v.sort_by_key(key);
    v
}
#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::{Aabb, BoxWalls};
    use eisph_geometry::Bounds;
    use std::collections::HashMap;

    /// An axis-aligned solid box, the oracle's shape.
    #[derive(Debug)]
    pub(crate) struct SolidBox(pub(crate) Bounds);
    impl Solid for SolidBox {
        fn column(&self, x: f64, y: f64, out: &mut Vec<Interval>) {
            let b = &self.0;
            if x >= b.min[0] && x < b.max[0] && y >= b.min[1] && y < b.max[1] {
                out.push(Interval { lo: b.min[2], hi: b.max[2] });
            }
        }
        fn bounds(&self) -> Bounds {
            self.0
        }
    }

    fn grid(dx: f64) -> CellGrid<3> {
        let e = 2.8 * dx;
        CellGrid::covering(Vector::ZERO, e, Vector([-1.0; 3]), Vector([2.0; 3]))
    }

    #[test]
    fn a_free_box_solid_makes_the_obstacle_rule_s_particles() {
        let dx = 0.1;
        let layers = 3;
        let b = Aabb { min: Vector([0.2, 0.3, 0.4]), max: Vector([0.9, 0.8, 1.0]) };
        let solid = SolidBox(Bounds { min: b.min.0, max: b.max.0 });
        let site = SiteWalls::new(vec![Arc::new(solid)], dx, layers, [-0.5; 3], [1.5; 3], 0);
        let g = grid(dx);
        let mut ps = Particles::default();
        site.generate_tiles(&g, &site.tiles(&g), &mut ps);
        let obstacle = BoxWalls::obstacle(&b, false, dx, layers, 0).unwrap();
        let mut reference = Particles::default();
        obstacle.generate_all(&mut reference);
        // lattice site → (kind, parent's site), for the particles inside the box
        let sites = |ps: &Particles<3>| -> HashMap<[i64; 3], (Kind, [i64; 3])> {
            let pos: HashMap<u64, [f64; 3]> = (0..ps.len()).map(|i| (ps.id[i], ps.pos[i].0)).collect();
            let key = |x: [f64; 3]| x.map(|v| (v / dx).floor() as i64);
            (0..ps.len())
                .filter(|&i| b.contains(ps.pos[i]))
                .map(|i| (key(ps.pos[i].0), (ps.kind[i], key(pos[&ps.parent[i]]))))
                .collect()
        };
        let (mine, theirs) = (sites(&ps), sites(&reference));
        assert_eq!(theirs.len(), reference.len());
        assert!(mine.values().any(|v| v.0 == Kind::Dummy));
        assert_eq!(mine, theirs);
    }

    /// A closed mesh of the box `lo`–`hi`: 12 triangles, outward normals.
    fn box_mesh(lo: [f64; 3], hi: [f64; 3]) -> eisph_geometry::mesh::Mesh {
        let v: Vec<[f64; 3]> = (0..8)
            .map(|i| {
                [
                    if i & 1 == 0 { lo[0] } else { hi[0] },
                    if i & 2 == 0 { lo[1] } else { hi[1] },
                    if i & 4 == 0 { lo[2] } else { hi[2] },
                ]
            })
            .collect();
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let tris = quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        eisph_geometry::mesh::Mesh::from_triangles(v, tris).expect("a closed box")
    }

    #[test]
    fn an_stl_cube_makes_the_box_s_wall_particles() {
        let dx = 0.1;
        let layers = 3;
        let b = Aabb { min: Vector([0.2, 0.3, 0.4]), max: Vector([0.9, 0.8, 1.0]) };
        let mesh = box_mesh(b.min.0, b.max.0);
        let site = SiteWalls::new(vec![Arc::new(mesh)], dx, layers, [-0.5; 3], [1.5; 3], 0);
        let g = grid(dx);
        let mut ps = Particles::default();
        site.generate_tiles(&g, &site.tiles(&g), &mut ps);
        let mut reference = Particles::default();
        BoxWalls::obstacle(&b, false, dx, layers, 0).unwrap().generate_all(&mut reference);
        let key = |x: [f64; 3]| x.map(|v| (v / dx).floor() as i64);
        let sites = |ps: &Particles<3>| -> HashMap<[i64; 3], (Kind, [i64; 3])> {
            let pos: HashMap<u64, [f64; 3]> = (0..ps.len()).map(|i| (ps.id[i], ps.pos[i].0)).collect();
            (0..ps.len())
                .filter(|&i| b.contains(ps.pos[i]))
                .map(|i| (key(ps.pos[i].0), (ps.kind[i], key(pos[&ps.parent[i]]))))
                .collect()
        };
        assert_eq!(sites(&ps), sites(&reference));
        // and the same positions, to rounding
        let mut a: Vec<[u64; 3]> =
            (0..ps.len()).filter(|&i| b.contains(ps.pos[i])).map(|i| ps.pos[i].0.map(f64::to_bits)).collect();
        let mut r: Vec<[u64; 3]> = reference.pos.iter().map(|x| x.0.map(f64::to_bits)).collect();
        a.sort_unstable();
        r.sort_unstable();
        assert_eq!(a.len(), r.len());
        let close =
            a.iter().zip(&r).all(|(p, q)| (0..3).all(|k| (f64::from_bits(p[k]) - f64::from_bits(q[k])).abs() < 1e-12));
        assert!(close, "same sites");
    }
}
