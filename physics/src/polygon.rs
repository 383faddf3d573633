//! 2-D solids given as polygons — a plane beach, a sloping shore, a seawall's section — on
//! the scene lattice, with the rule of [`crate::site`]: a lattice site whose centre lies
//! inside the polygon is solid; a solid site at Chebyshev distance 1 from open water is a
//! wall particle, at 2…L a dummy, deeper nothing. A dummy's parent is the nearest wall
//! particle (fewest lattice steps squared; ties to the lowest axis, then the positive
//! side). Open means outside the polygon and inside the `world` box when one is given (the
//! tank's interior: a polygon resting on the floor or against a tank wall makes no
//! particles facing it, the tank's own are there).
//!
//! Ids are the polygon's lattice indices from `base`, so any tile, lazily or up front,
//! gets the same particle with the same id.

use crate::neighbours::CellGrid;
use crate::particles::{Kind, Particle, Particles};
use crate::tiles::{Tile, tile_of};
use crate::vector::Vector;

#[derive(Clone, Debug)]
pub struct PolygonWalls {
    vertices: Vec<[f64; 2]>,
    dx: f64,
    layers: i64,
    /// Sites are origin + (k + ½) dx.
    origin: [f64; 2],
    world: Option<([f64; 2], [f64; 2])>,
    /// Lattice indices that can hold a particle: lo..hi.
    lo: [i64; 2],
    hi: [i64; 2],
    base: u64,
}

impl PolygonWalls {
    pub fn new(
        vertices: Vec<[f64; 2]>,
        dx: f64,
        layers: usize,
        origin: [f64; 2],
        world: Option<([f64; 2], [f64; 2])>,
        base: u64,
    ) -> Self {
        let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
        for v in &vertices {
            for a in 0..2 {
                lo[a] = lo[a].min(((v[a] - origin[a]) / dx - 0.5).floor() as i64);
                hi[a] = hi[a].max(((v[a] - origin[a]) / dx - 0.5).ceil() as i64 + 1);
            }
        }
        Self { vertices, dx, layers: layers as i64, origin, world, lo, hi, base }
    }

    /// One past the last id of the polygon's lattice.
    pub fn end_id(&self) -> u64 {
        self.base + ((self.hi[0] - self.lo[0]) * (self.hi[1] - self.lo[1])) as u64
    }

    fn site(&self, k: [i64; 2]) -> [f64; 2] {
        [self.origin[0] + (k[0] as f64 + 0.5) * self.dx, self.origin[1] + (k[1] as f64 + 0.5) * self.dx]
    }

    fn id(&self, k: [i64; 2]) -> u64 {
        self.base + ((k[0] - self.lo[0]) * (self.hi[1] - self.lo[1]) + (k[1] - self.lo[1])) as u64
    }

    /// Whether `x` is inside the polygon (even–odd rule; a point on an edge counts on the
    /// side the half-open crossing test puts it, the same for every caller).
    pub fn contains(&self, x: [f64; 2]) -> bool {
        let v = &self.vertices;
        let mut inside = false;
        let mut j = v.len() - 1;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[j]);
            if (a[1] > x[1]) != (b[1] > x[1]) {
                let t = (x[1] - a[1]) / (b[1] - a[1]);
                if x[0] < a[0] + t * (b[0] - a[0]) {
                    inside = !inside;
                }
            }
            j = i;
        }
        inside
    }

    /// Whether the lattice cell holding `x` is solid (its site's centre is inside).
    fn solid_cell(&self, x: [f64; 2]) -> bool {
        let k =
            [((x[0] - self.origin[0]) / self.dx).floor() as i64, ((x[1] - self.origin[1]) / self.dx).floor() as i64];
        self.contains(self.site(k))
    }

    /// How far `x` is inside the solid the particles stand for — the union of the solid
    /// sites' cells, whose face is dx/2 in front of the wall particle layer: the shortest
    /// way out along ±x, ±z in steps of dx/8 up to `limit` (0 outside).
    pub fn depth_inside(&self, x: [f64; 2], limit: f64) -> f64 {
        crate::site::way_out(x, self.dx / 8.0, limit, |p| self.solid_cell(p))
    }

    fn open(&self, k: [i64; 2]) -> bool {
        let x = self.site(k);
        // the tank's interior; above its rim is open air
        let in_world = self.world.is_none_or(|(lo, hi)| x[0] > lo[0] && x[0] < hi[0] && x[1] > lo[1]);
        in_world && !self.contains(x)
    }

    /// The particles of the polygon whose position `keep` accepts.
    fn generate<const D: usize>(&self, keep: impl Fn(Vector<D>) -> bool, out: &mut Particles<D>) {
        assert_eq!(D, 2, "polygon walls are 2-D");
        let l = self.layers;
        // depth on the lattice box grown by L (open sites beyond the polygon's box)
        let (g0, g1) = ([self.lo[0] - l, self.lo[1] - l], [self.hi[0] + l, self.hi[1] + l]);
        let w = [(g1[0] - g0[0]) as usize, (g1[1] - g0[1]) as usize];
        let open: Vec<bool> =
            (0..w[0] * w[1]).map(|n| self.open([g0[0] + (n / w[1]) as i64, g0[1] + (n % w[1]) as i64])).collect();
        let at = |k: [i64; 2]| -> Option<usize> {
            let (i, j) = (k[0] - g0[0], k[1] - g0[1]);
            (i >= 0 && j >= 0 && i < w[0] as i64 && j < w[1] as i64).then(|| i as usize * w[1] + j as usize)
        };
        let depth = |k: [i64; 2]| -> i64 {
            let solid = at(k).is_some_and(|n| !open[n]) && self.contains(self.site(k));
            if !solid {
                return 0;
            }
            for n in 1..=l {
                for a in -n..=n {
                    for b in -n..=n {
                        if (a.abs() == n || b.abs() == n) && at([k[0] + a, k[1] + b]).is_some_and(|q| open[q]) {
                            return n;
                        }
                    }
                }
            }
            l + 1
        };
        let offsets = crate::site::parent_offsets::<2>(l - 1);
        for i in self.lo[0]..self.hi[0] {
            for j in self.lo[1]..self.hi[1] {
                let d = depth([i, j]);
                if d == 0 || d > l {
                    continue;
                }
                let s = self.site([i, j]);
                let pos = Vector::<D>::from_slice(&s).unwrap_or(Vector::ZERO);
                if !keep(pos) {
                    continue;
                }
                let parent = if d == 1 {
                    [i, j]
                } else {
                    match offsets.iter().map(|o| [i + o[0], j + o[1]]).find(|&q| depth(q) == 1) {
                        Some(q) => q,
                        None => continue, // cannot happen: a wall site is ≤ L − 1 away
                    }
                };
                out.push(Particle {
                    id: self.id([i, j]),
                    kind: if d == 1 { Kind::Wall } else { Kind::Dummy },
                    pos,
                    vel: Vector::ZERO,
                    rho: 0.0,
                    p: 0.0,
                    parent: self.id(parent),
                });
            }
        }
    }

    pub fn generate_all<const D: usize>(&self, out: &mut Particles<D>) {
        self.generate(|_| true, out);
    }

    pub fn generate_tiles<const D: usize>(&self, grid: &CellGrid<D>, tiles: &[Tile], out: &mut Particles<D>) {
        let wanted: std::collections::HashSet<Tile> = tiles.iter().copied().collect();
        self.generate(|x| wanted.contains(&tile_of(grid, x)), out);
    }

    /// Centres of the extreme sites a particle can be at, and the box of every particle.
    pub fn site_extremes(&self) -> ([f64; 2], [f64; 2]) {
        (self.site(self.lo), self.site([self.hi[0] - 1, self.hi[1] - 1]))
    }

    pub fn bounds(&self) -> ([f64; 2], [f64; 2]) {
        let (a, b) = self.site_extremes();
        let h = 0.5 * self.dx;
        ([a[0] - h, a[1] - h], [b[0] + h, b[1] + h])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Aabb, BoxWalls};
    use std::collections::HashMap;

    /// A rectangle as a polygon gives the particles of the `obstacle` box walls on the
    /// same lattice: the same sites, kinds and parents.
    #[test]
    fn a_rectangle_is_the_obstacle_box() {
        let dx = 0.1;
        let (x0, x1, z0, z1) = (1.0, 1.6, 0.0, 0.5);
        let poly = PolygonWalls::new(
            vec![[x0, z0], [x1, z0], [x1, z1], [x0, z1]],
            dx,
            3,
            [0.0, 0.0],
            Some(([0.0, 0.0], [3.0, 2.0])),
            0,
        );
        let mut a = Particles::<2>::default();
        poly.generate_all(&mut a);
        let bx = Aabb { min: Vector([x0, z0]), max: Vector([x1, z1]) };
        let walls = BoxWalls::obstacle(&bx, true, dx, 3, 0).unwrap();
        let mut b = Particles::<2>::default();
        walls.generate_all(&mut b);
        let key = |ps: &Particles<2>| -> HashMap<[i64; 2], (Kind, [i64; 2])> {
            let by_id: HashMap<u64, usize> = ps.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
            let q = |x: Vector<2>| [(x[0] / dx).floor() as i64, (x[1] / dx).floor() as i64];
            (0..ps.len()).map(|i| (q(ps.pos[i]), (ps.kind[i], q(ps.pos[by_id[&ps.parent[i]]])))).collect()
        };
        let (ka, kb) = (key(&a), key(&b));
        assert_eq!(ka.len(), a.len());
        assert_eq!(ka, kb, "polygon and obstacle rules agree");
    }

    #[test]
    fn a_beach_is_lined_by_one_wall_layer() {
        let dx = 0.05;
        let poly = PolygonWalls::new(
            vec![[1.0, 0.0], [3.0, 0.0], [3.0, 0.5]],
            dx,
            3,
            [0.0, 0.0],
            Some(([0.0, 0.0], [3.0, 1.0])),
            0,
        );
        let mut ps = Particles::<2>::default();
        poly.generate_all(&mut ps);
        let mut ids = ps.id.clone();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), ps.len());
        for i in 0..ps.len() {
            let x = ps.pos[i];
            let surface = 0.25 * (x[0] - 1.0);
            assert!(x[1] < surface, "inside the beach: {x:?}");
            if ps.kind[i] == Kind::Wall {
                assert!(surface - x[1] < 1.5 * dx * (1.0f64 + 0.0625).sqrt(), "wall layer at the surface: {x:?}");
            }
            // nothing facing the floor or the end wall (the tank's own particles are there)
            assert!(x[1] > 0.0 && x[0] < 3.0);
        }
    }
}
