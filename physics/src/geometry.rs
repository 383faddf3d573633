//! Initial particle lattices for fluid blocks and box walls.
//!
//! Particles sit on the lattice x = min + (k + ½) dx. Box walls are built from layers of
//! that lattice outside (tanks) or inside (obstacles) the box face: the first layer, at
//! dx/2 from the face, is the wall layer solved in the pressure equation; the layers
//! behind it are dummy particles, as many as the kernel support needs
//! ([`wall_layers`]). Each dummy's parent is the wall particle it projects onto along the
//! wall normal (the corner wall particle for corner dummies).
//!
//! Global ids are lattice indices, offset per primitive in scene order, so they do not
//! depend on the decomposition.

use crate::neighbours::CellGrid;
use crate::particles::{Kind, Particle, Particles};
use crate::tiles::{Tile, tile_of};
use crate::vector::Vector;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum GeometryError {
    #[error("box has min ≥ max on axis {axis} ({min} ≥ {max})")]
    EmptyBox { axis: usize, min: f64, max: f64 },
}

/// An axis-aligned box `[min, max]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb<const D: usize> {
    pub min: Vector<D>,
    pub max: Vector<D>,
}

impl<const D: usize> Aabb<D> {
    pub fn contains(&self, x: Vector<D>) -> bool {
        (0..D).all(|k| x[k] >= self.min[k] && x[k] <= self.max[k])
    }

    /// Number of lattice cells of spacing `dx` along each axis: n = round(len / dx), at
    /// least 1. An edge that is not a whole number of spacings (SPHERIC Test 2's 1.228 m
    /// column at dx = 0.02 m) keeps its min corner and moves its far face to min + n dx,
    /// by at most dx/2 ([`Aabb::lattice_shift`] says how far; `eisph check` prints it).
    pub fn lattice_dims(&self, dx: f64) -> Result<[i64; D], GeometryError> {
        let mut n = [0i64; D];
        for k in 0..D {
            let len = self.max[k] - self.min[k];
            if len <= 0.0 {
                return Err(GeometryError::EmptyBox { axis: k, min: self.min[k], max: self.max[k] });
            }
            n[k] = ((len / dx).round() as i64).max(1);
        }
        Ok(n)
    }

    /// The box its particles are built on at spacing `dx`: min kept, far faces at
    /// min + n dx ([`Aabb::lattice_dims`]); the box itself when it has no lattice.
    pub fn on_lattice(&self, dx: f64) -> Self {
        let mut out = *self;
        if let Ok(n) = self.lattice_dims(dx) {
            for k in 0..D {
                out.max[k] = self.min[k] + n[k] as f64 * dx;
            }
        }
        out
    }

    /// How far the lattice rule moves the far face on each axis [m] (positive: outward).
    pub fn lattice_shift(&self, dx: f64) -> [f64; D] {
        let mut out = [0.0; D];
        if let Ok(n) = self.lattice_dims(dx) {
            for k in 0..D {
                let moved = n[k] as f64 * dx - (self.max[k] - self.min[k]);
                out[k] = if moved.abs() > 1e-6 * dx { moved } else { 0.0 };
            }
        }
        out
    }
}

/// Calls `f` for every lattice index in `lo..hi` (per axis, exclusive), axis 0 slowest.
pub fn for_each_index<const D: usize>(lo: [i64; D], hi: [i64; D], mut f: impl FnMut([i64; D])) {
    if (0..D).any(|a| hi[a] <= lo[a]) {
        return;
    }
    let mut k = lo;
    loop {
        f(k);
        let mut a = D;
        loop {
            if a == 0 {
                return;
            }
            a -= 1;
            k[a] += 1;
            if k[a] < hi[a] {
                break;
            }
            k[a] = lo[a];
        }
    }
}

/// Visits the lattice sites of block `b`, x = b.min + (k + ½) dx for k in
/// 0..[`Aabb::lattice_dims`], axis 0 slowest, with their linear index; returns the number
/// of sites (the ids a block takes, whichever sites are kept).
pub fn block_sites<const D: usize>(
    b: &Aabb<D>,
    dx: f64,
    mut visit: impl FnMut(u64, Vector<D>),
) -> Result<u64, GeometryError> {
    let n = b.lattice_dims(dx)?;
    let mut i = 0u64;
    for_each_index([0; D], n, |k| {
        let mut x = Vector::ZERO;
        for a in 0..D {
            x[a] = b.min[a] + (k[a] as f64 + 0.5) * dx;
        }
        visit(i, x);
        i += 1;
    });
    Ok(i)
}

/// Number of boundary layers (one wall layer plus dummies) needed so that a wall particle
/// at dx/2 behind the face has full kernel support: layers at k·dx behind it for k·dx < r_c.
pub fn wall_layers(support: f64, dx: f64) -> usize {
    (support / dx - 1e-9).ceil().max(1.0) as usize
}

/// Builds particles; ids are handed out in call order.
pub struct Builder<const D: usize> {
    dx: f64,
    layers: usize,
    next_id: u64,
    pub particles: Particles<D>,
}

impl<const D: usize> Builder<D> {
    /// `layers` is the total boundary thickness in particles (see [`wall_layers`]).
    pub fn new(dx: f64, layers: usize) -> Self {
        Self { dx, layers, next_id: 0, particles: Particles::default() }
    }

    pub fn finish(self) -> Particles<D> {
        self.particles
    }

    /// A block of fluid filling `b`; `exclude` removes sites inside obstacles. Returns the
    /// number of particles made.
    pub fn fluid_block(&mut self, b: &Aabb<D>, exclude: &[Aabb<D>]) -> Result<usize, GeometryError> {
        let (before, base) = (self.particles.len(), self.next_id);
        let ps = &mut self.particles;
        self.next_id += block_sites(b, self.dx, |i, x| {
            if !exclude.iter().any(|e| e.contains(x)) {
                let id = base + i;
                ps.push(Particle { id, kind: Kind::Fluid, pos: x, vel: Vector::ZERO, rho: 0.0, p: 0.0, parent: id });
            }
        })?;
        Ok(self.particles.len() - before)
    }

    /// The walls of a tank whose inner faces are `b` ([`BoxWalls::tank`]), all made now.
    pub fn tank(&mut self, b: &Aabb<D>) -> Result<usize, GeometryError> {
        let w = BoxWalls::tank(b, self.dx, self.layers, self.next_id)?;
        self.add_walls(&w)
    }

    /// A solid obstacle filling `b` ([`BoxWalls::obstacle`]), all made now.
    pub fn obstacle(&mut self, b: &Aabb<D>, on_floor: bool) -> Result<usize, GeometryError> {
        let w = BoxWalls::obstacle(b, on_floor, self.dx, self.layers, self.next_id)?;
        self.add_walls(&w)
    }

    /// Reserves the ids of `w` and makes all its particles.
    fn add_walls(&mut self, w: &BoxWalls<D>) -> Result<usize, GeometryError> {
        self.next_id = w.end_id();
        let before = self.particles.len();
        w.generate_all(&mut self.particles);
        Ok(self.particles.len() - before)
    }
}

/// Which rule a [`BoxWalls`] follows.
#[derive(Clone, Copy, Debug, PartialEq)]
enum BoxRule {
    /// Walls around the box, open at the top.
    Tank,
    /// The box is solid; `on_floor`: its bottom face rests on the floor and is no surface.
    Obstacle { on_floor: bool },
}

/// The wall and dummy particles of a tank or an obstacle, kept as a rule over lattice
/// indices so that any part of them can be made when it is needed, with the same ids.
///
/// Sites are x = b.min + (k + ½) dx for k in `lo..hi` (per axis); the id of site k is
/// `base` + its linear index in `lo..hi` (axis 0 slowest), whether or not a particle is
/// made there.
#[derive(Clone, Debug, PartialEq)]
pub struct BoxWalls<const D: usize> {
    rule: BoxRule,
    b: Aabb<D>,
    dx: f64,
    layers: i64,
    /// Lattice cells of the box per axis.
    n: [i64; D],
    lo: [i64; D],
    hi: [i64; D],
    base: u64,
}

impl<const D: usize> BoxWalls<D> {
    /// The walls of a tank whose inner faces are `b`: bottom and sides, open at the top
    /// (walls rise to `b.max` on the vertical axis), `layers` particles thick. The top row
    /// of each side wall is wall particles across its thickness: splashes over the rim
    /// land on a surface, not among dummies.
    pub fn tank(b: &Aabb<D>, dx: f64, layers: usize, base: u64) -> Result<Self, GeometryError> {
        let n = b.lattice_dims(dx)?;
        let l = layers as i64;
        let mut lo = [0i64; D];
        let mut hi = [0i64; D];
        for a in 0..D {
            lo[a] = -l;
            hi[a] = n[a] + l;
        }
        hi[D - 1] = n[D - 1]; // open top
        Ok(Self { rule: BoxRule::Tank, b: *b, dx, layers: l, n, lo, hi, base })
    }

    /// A solid obstacle filling `b`: its surface layer is wall, its inside dummies down to
    /// the boundary thickness. With `on_floor` its bottom face rests on the tank floor, so
    /// no wall layer is made there (the floor's own wall layer serves).
    pub fn obstacle(b: &Aabb<D>, on_floor: bool, dx: f64, layers: usize, base: u64) -> Result<Self, GeometryError> {
        let n = b.lattice_dims(dx)?;
        Ok(Self { rule: BoxRule::Obstacle { on_floor }, b: *b, dx, layers: layers as i64, n, lo: [0; D], hi: n, base })
    }

    /// The ids of the box's lattice, made or not.
    pub fn ids(&self) -> std::ops::Range<u64> {
        self.base..self.end_id()
    }

    /// One past the last id of the box's lattice.
    pub fn end_id(&self) -> u64 {
        self.base + (0..D).map(|a| (self.hi[a] - self.lo[a]) as u64).product::<u64>()
    }

    /// The box of every particle this rule can make.
    pub fn bounds(&self) -> Aabb<D> {
        let mut out = Aabb { min: self.site(self.lo), max: self.site(self.hi) };
        for a in 0..D {
            out.min[a] -= 0.5 * self.dx;
            out.max[a] -= 0.5 * self.dx;
        }
        out
    }

    fn site(&self, k: [i64; D]) -> Vector<D> {
        let mut x = Vector::ZERO;
        for a in 0..D {
            x[a] = self.b.min[a] + (k[a] as f64 + 0.5) * self.dx;
        }
        x
    }

    /// The centres of the lowest and highest sites of the rule's lattice (both hold
    /// particles: the lattice's corners are dummies or walls).
    pub fn site_extremes(&self) -> (Vector<D>, Vector<D>) {
        let mut last = self.hi;
        for a in 0..D {
            last[a] -= 1;
        }
        (self.site(self.lo), self.site(last))
    }

    fn id(&self, k: [i64; D]) -> u64 {
        let mut l = 0u64;
        for a in 0..D {
            l = l * (self.hi[a] - self.lo[a]) as u64 + (k[a] - self.lo[a]) as u64;
        }
        self.base + l
    }

    /// The particle of site `k`, if the rule makes one there: its kind and its parent's
    /// site (itself for wall particles).
    fn classify(&self, k: [i64; D]) -> Option<(Kind, [i64; D])> {
        let n = self.n;
        match self.rule {
            BoxRule::Tank => {
                // Chebyshev depth outside the interior box: 0 inside, 1 for the wall layer.
                let depth = (0..D).map(|a| (-k[a]).max(k[a] - (n[a] - 1)).max(0)).max().unwrap_or(0);
                if depth == 0 {
                    return None;
                }
                // the top row of a side wall is its rim, a surface water can land on
                let rim = k[D - 1] == n[D - 1] - 1;
                if depth == 1 || rim {
                    return Some((Kind::Wall, k));
                }
                let mut pk = k;
                for a in 0..D {
                    pk[a] = k[a].clamp(-1, n[a]);
                }
                Some((Kind::Dummy, pk))
            }
            BoxRule::Obstacle { on_floor } => {
                // Distance to the nearest exposed face, per axis, in layers (1 = surface).
                let depth_axis = |a: usize| -> i64 {
                    let from_low = k[a] + 1;
                    let from_high = n[a] - k[a];
                    if a == D - 1 && on_floor { from_high } else { from_low.min(from_high) }
                };
                let (axis, depth) = (0..D).map(|a| (a, depth_axis(a))).min_by_key(|&(a, d)| (d, a)).unwrap_or((0, 1));
                if depth > self.layers {
                    return None;
                }
                if depth == 1 {
                    return Some((Kind::Wall, k));
                }
                // project onto the nearest exposed face along `axis`
                let mut pk = k;
                let from_low = k[axis] + 1;
                let from_high = n[axis] - k[axis];
                pk[axis] = if (axis == D - 1 && on_floor) || from_high <= from_low { n[axis] - 1 } else { 0 };
                Some((Kind::Dummy, pk))
            }
        }
    }

    fn visit(&self, lo: [i64; D], hi: [i64; D], mut keep: impl FnMut(Vector<D>) -> bool, out: &mut Particles<D>) {
        for_each_index(lo, hi, |k| {
            if let Some((kind, pk)) = self.classify(k) {
                let x = self.site(k);
                if keep(x) {
                    let (id, parent) = (self.id(k), self.id(pk));
                    out.push(Particle { id, kind, pos: x, vel: Vector::ZERO, rho: 0.0, p: 0.0, parent });
                }
            }
        });
    }

    /// Makes every particle of the rule.
    pub fn generate_all(&self, out: &mut Particles<D>) {
        self.visit(self.lo, self.hi, |_| true, out);
    }

    /// Makes the particles whose position lies in the plan tile `tile` of `grid`
    /// ([`crate::tiles::tile_of`]).
    pub fn generate_tile(&self, grid: &CellGrid<D>, tile: Tile, out: &mut Particles<D>) {
        let plan = if D == 3 { 2 } else { 1 };
        let mut lo = self.lo;
        let mut hi = self.hi;
        for a in 0..plan {
            // sites whose centre may fall in the tile, one spare on each side
            let t0 = grid.origin()[a] + tile[a] as f64 * grid.edge();
            let k0 = ((t0 - self.b.min[a]) / self.dx - 0.5).floor() as i64 - 1;
            let k1 = ((t0 + grid.edge() - self.b.min[a]) / self.dx - 0.5).ceil() as i64 + 1;
            lo[a] = lo[a].max(k0);
            hi[a] = hi[a].min(k1);
        }
        self.visit(lo, hi, |x| tile_of(grid, x) == tile, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn layers_fill_the_support() {
        assert_eq!(wall_layers(2.6 * 0.01, 0.01), 3);
        assert_eq!(wall_layers(2.0 * 0.01, 0.01), 2);
        assert_eq!(wall_layers(4.0 * 1.3 * 0.01, 0.01), 6);
    }

    #[test]
    fn tank_dummies_point_to_wall_particles_nearby() {
        let dx = 0.1;
        let mut b = Builder::<2>::new(dx, 3);
        let tank = Aabb { min: Vector([0.0, 0.0]), max: Vector([1.0, 0.5]) };
        b.fluid_block(&Aabb { min: Vector([0.0, 0.0]), max: Vector([0.3, 0.3]) }, &[]).unwrap();
        b.tank(&tank).unwrap();
        let ps = b.finish();
        let by_id: HashMap<u64, usize> = ps.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        assert_eq!(by_id.len(), ps.len(), "ids are unique");
        let c = ps.count_by_kind();
        assert_eq!(c[Kind::Fluid as usize], 9);
        // wall layer: bottom 10 + 2 corners, sides 5 each, and the two dummies of each rim
        assert_eq!(c[Kind::Wall as usize], 12 + 10 + 4);
        for i in 0..ps.len() {
            let x = ps.pos[i];
            match ps.kind[i] {
                Kind::Fluid => assert!(tank.contains(x)),
                Kind::Wall => {
                    assert!(!tank.contains(x));
                    assert_eq!(ps.parent[i], ps.id[i]);
                    let layer = (0..2).any(|k| (x[k] - tank.min[k]).abs() < dx || (x[k] - tank.max[k]).abs() < dx);
                    assert!(layer || x[1] > 0.5 - dx, "wall particles line the faces and the rims: {x:?}");
                }
                Kind::Dummy => {
                    let j = by_id[&ps.parent[i]];
                    assert_eq!(ps.kind[j], Kind::Wall);
                    let d = ps.pos[j] - x;
                    assert!(d.0.iter().all(|c| c.abs() <= 2.0 * dx + 1e-12), "parent within two spacings per axis");
                }
                Kind::Inlet => panic!("walls make no inlet particles"),
            }
        }
        // open top: nothing above the tank
        assert!(ps.pos.iter().all(|x| x[1] < 0.5));
    }

    #[test]
    fn obstacle_in_3d() {
        let dx = 0.1;
        let mut b = Builder::<3>::new(dx, 2);
        let ob = Aabb { min: Vector([0.0; 3]), max: Vector([0.5, 0.4, 0.3]) };
        b.obstacle(&ob, true).unwrap();
        let ps = b.finish();
        let by_id: HashMap<u64, usize> = ps.id.iter().enumerate().map(|(i, &id)| (id, i)).collect();
        for i in 0..ps.len() {
            if ps.kind[i] == Kind::Dummy {
                assert_eq!(ps.kind[by_id[&ps.parent[i]]], Kind::Wall);
            }
            assert!(ob.contains(ps.pos[i]));
        }
        // the floor side is not a surface: the bottom layer at the centre is a dummy or absent
        let top_layer = ps.pos.iter().zip(&ps.kind).filter(|(x, k)| x[2] > 0.2 && **k == Kind::Wall).count();
        assert_eq!(top_layer, 5 * 4);
    }

    #[test]
    fn an_edge_off_the_lattice_rounds_to_the_nearest_whole_spacing() {
        let mut b = Builder::<2>::new(0.1, 3);
        // 0.34 m = 3.4 spacings: 3 sites, the far face moves in by 0.04 m; 0.36 m: 4, out
        let block = Aabb { min: Vector([0.0, 0.0]), max: Vector([0.34, 0.36]) };
        assert_eq!(b.fluid_block(&block, &[]), Ok(12));
        let shift = block.lattice_shift(0.1);
        assert!((shift[0] + 0.04).abs() < 1e-12 && (shift[1] - 0.04).abs() < 1e-12, "{shift:?}");
        let ps = b.finish();
        assert!(ps.pos.iter().all(|x| x[0] < 0.3 && x[1] < 0.4), "sites stay on the lattice from min");
        assert_eq!(Aabb { min: Vector([0.0, 0.0]), max: Vector([0.3, 0.2]) }.lattice_shift(0.1), [0.0, 0.0]);
    }
}
