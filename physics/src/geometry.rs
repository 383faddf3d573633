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

use crate::particles::{Kind, Particle, Particles};
use crate::vector::Vector;
use thiserror::Error;

#[derive(Debug, Error, PartialEq)]
pub enum GeometryError {
    #[error("box has min ≥ max on axis {axis} ({min} ≥ {max})")]
    EmptyBox { axis: usize, min: f64, max: f64 },
    #[error("box edge {len} m on axis {axis} is not a whole number of particle spacings dx = {dx} m")]
    NotLatticeAligned { axis: usize, len: f64, dx: f64 },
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

    /// Number of lattice cells of spacing `dx` along each axis, checking alignment.
    fn lattice_dims(&self, dx: f64) -> Result<[i64; D], GeometryError> {
        let mut n = [0i64; D];
        for k in 0..D {
            let len = self.max[k] - self.min[k];
            if len <= 0.0 {
                return Err(GeometryError::EmptyBox { axis: k, min: self.min[k], max: self.max[k] });
            }
            let cells = (len / dx).round();
            if (cells * dx - len).abs() > 1e-6 * dx.max(len) {
                return Err(GeometryError::NotLatticeAligned { axis: k, len, dx });
            }
            n[k] = cells as i64;
        }
        Ok(n)
    }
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

    fn site(&self, b: &Aabb<D>, k: [i64; D]) -> Vector<D> {
        let mut x = Vector::ZERO;
        for a in 0..D {
            x[a] = b.min[a] + (k[a] as f64 + 0.5) * self.dx;
        }
        x
    }

    /// Visits every lattice index in `lo..hi` (per axis, exclusive) in lexicographic order
    /// (axis 0 slowest), handing out one id per index whether or not `keep` accepts it, so
    /// that ids are pure lattice indices.
    fn for_lattice(&mut self, lo: [i64; D], hi: [i64; D], mut visit: impl FnMut(&mut Self, u64, [i64; D])) {
        if (0..D).any(|a| hi[a] <= lo[a]) {
            return;
        }
        let base = self.next_id;
        let mut count: u64 = 1;
        for a in 0..D {
            count *= (hi[a] - lo[a]) as u64;
        }
        self.next_id += count;
        let mut at = lo;
        let mut id = base;
        loop {
            visit(self, id, at);
            id += 1;
            let mut a = D;
            loop {
                if a == 0 {
                    return;
                }
                a -= 1;
                at[a] += 1;
                if at[a] < hi[a] {
                    break;
                }
                at[a] = lo[a];
            }
        }
    }

    fn push(&mut self, id: u64, kind: Kind, pos: Vector<D>, parent: u64) {
        self.particles.push(Particle { id, kind, pos, vel: Vector::ZERO, rho: 0.0, p: 0.0, parent });
    }

    /// A block of fluid filling `b`; `exclude` removes sites inside obstacles. Returns the
    /// number of particles made.
    pub fn fluid_block(&mut self, b: &Aabb<D>, exclude: &[Aabb<D>]) -> Result<usize, GeometryError> {
        let n = b.lattice_dims(self.dx)?;
        let before = self.particles.len();
        self.for_lattice([0; D], n, |s, id, k| {
            let x = s.site(b, k);
            if !exclude.iter().any(|e| e.contains(x)) {
                s.push(id, Kind::Fluid, x, id);
            }
        });
        Ok(self.particles.len() - before)
    }

    /// The walls of a tank whose inner faces are `b`: bottom and sides, open at the top
    /// (walls rise to `b.max` on the vertical axis), `layers` particles thick. The top row
    /// of each side wall is wall particles across its thickness: splashes over the rim
    /// land on a surface, not among dummies.
    pub fn tank(&mut self, b: &Aabb<D>) -> Result<usize, GeometryError> {
        let n = b.lattice_dims(self.dx)?;
        let l = self.layers as i64;
        let mut lo = [0i64; D];
        let mut hi = [0i64; D];
        for a in 0..D {
            lo[a] = -l;
            hi[a] = n[a] + l;
        }
        hi[D - 1] = n[D - 1]; // open top
        let before = self.particles.len();
        // Lattice index → id of the same site, to name parents: id = base + linear index.
        let base = self.next_id;
        let dims: Vec<i64> = (0..D).map(|a| hi[a] - lo[a]).collect();
        let linear = |k: [i64; D]| -> u64 {
            let mut l = 0i64;
            for a in 0..D {
                l = l * dims[a] + (k[a] - lo[a]);
            }
            l as u64
        };
        self.for_lattice(lo, hi, |s, id, k| {
            // Chebyshev depth outside the interior box: 0 inside, 1 for the wall layer.
            let depth = (0..D).map(|a| (-k[a]).max(k[a] - (n[a] - 1)).max(0)).max().unwrap_or(0);
            if depth == 0 {
                return;
            }
            let x = s.site(b, k);
            // the top row of a side wall is its rim, a surface water can land on
            let rim = k[D - 1] == n[D - 1] - 1;
            if depth == 1 || rim {
                s.push(id, Kind::Wall, x, id);
            } else {
                let mut pk = k;
                for a in 0..D {
                    pk[a] = k[a].clamp(-1, n[a]);
                }
                s.push(id, Kind::Dummy, x, base + linear(pk));
            }
        });
        Ok(self.particles.len() - before)
    }

    /// A solid obstacle filling `b`: its surface layer is wall, its inside dummies down to
    /// the boundary thickness. Its bottom face rests on the tank floor, so no wall layer is
    /// made there (the floor's own wall layer serves).
    pub fn obstacle(&mut self, b: &Aabb<D>, on_floor: bool) -> Result<usize, GeometryError> {
        let n = b.lattice_dims(self.dx)?;
        let l = self.layers as i64;
        let before = self.particles.len();
        let base = self.next_id;
        let linear = |k: [i64; D]| -> u64 {
            let mut li = 0i64;
            for a in 0..D {
                li = li * n[a] + k[a];
            }
            li as u64
        };
        // Distance to the nearest exposed face, per axis, in layers (1 = surface).
        let depth_axis = |k: [i64; D], a: usize| -> i64 {
            let from_low = k[a] + 1;
            let from_high = n[a] - k[a];
            if a == D - 1 && on_floor { from_high } else { from_low.min(from_high) }
        };
        self.for_lattice([0; D], n, |s, id, k| {
            let (axis, depth) = (0..D).map(|a| (a, depth_axis(k, a))).min_by_key(|&(a, d)| (d, a)).unwrap_or((0, 1));
            if depth > l {
                return;
            }
            let x = s.site(b, k);
            if depth == 1 {
                s.push(id, Kind::Wall, x, id);
            } else {
                // project onto the nearest exposed face along `axis`
                let mut pk = k;
                let from_low = k[axis] + 1;
                let from_high = n[axis] - k[axis];
                pk[axis] = if (axis == D - 1 && on_floor) || from_high <= from_low { n[axis] - 1 } else { 0 };
                s.push(id, Kind::Dummy, x, base + linear(pk));
            }
        });
        Ok(self.particles.len() - before)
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
    fn misaligned_box_is_an_error() {
        let mut b = Builder::<2>::new(0.1, 3);
        let e = b.fluid_block(&Aabb { min: Vector([0.0, 0.0]), max: Vector([0.35, 0.3]) }, &[]);
        assert!(matches!(e, Err(GeometryError::NotLatticeAligned { axis: 0, .. })));
    }
}
