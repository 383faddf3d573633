//! Tiles: plan columns of the global cell grid (x in 2-D; x, y in 3-D; depth never
//! split), the unit in which boundary particles are made ([`crate::boundary`]), and the
//! record of which are made and which the water needs ([`Growth`]).

use crate::neighbours::CellGrid;
use crate::vector::Vector;

/// A plan column of the global cell grid: its cell coordinates in x and (3-D) y.
pub type Tile = [i64; 2];

/// The tile of position `x` on `grid`.
#[inline]
pub fn tile_of<const D: usize>(grid: &CellGrid<D>, x: Vector<D>) -> Tile {
    let g = grid.global_coords(x);
    [g[0], if D == 3 { g[1] } else { 0 }]
}

/// The plan box `[lo, hi)` of a tile [m] (y is 0..0 in 2-D).
pub(crate) fn tile_box<const D: usize>(grid: &CellGrid<D>, t: Tile) -> ([f64; 2], [f64; 2]) {
    let (o, e) = (grid.origin(), grid.edge());
    let y0 = if D == 3 { o[1] + t[1] as f64 * e } else { 0.0 };
    ([o[0] + t[0] as f64 * e, y0], [o[0] + (t[0] + 1) as f64 * e, if D == 3 { y0 + e } else { 0.0 }])
}

/// The inclusive tile range covering the plan of box `lo..hi`.
pub(crate) fn plan_tiles<const D: usize>(grid: &CellGrid<D>, lo: &[f64], hi: &[f64]) -> (Tile, Tile) {
    let mut a = Vector::<D>::ZERO;
    let mut b = Vector::<D>::ZERO;
    for k in 0..D.min(2) {
        a[k] = lo[k];
        b[k] = hi[k];
    }
    (tile_of(grid, a), tile_of(grid, b))
}
/// Which tiles are made, and which the water now needs.
///
/// The tiles of interest are those of the wall set's plan box (`t0..=t1`); a bitset marks
/// the made ones. Each rank marks the tiles holding its fluid ([`Growth::wet_bits`]), the
/// ranks OR their bitsets (any order gives the same), and [`Growth::grow`] makes the tiles
/// within reach of them that were not made before, in tile order.
#[derive(Clone, Debug)]
pub struct Growth {
    t0: Tile,
    dims: [usize; 2],
    made: Vec<u64>,
    /// Tiles made so far.
    pub made_tiles: usize,
    /// Per tile, reused by every check: the wet tiles, a dilation's first pass, its result.
    wet: Vec<bool>,
    pass: Vec<bool>,
    wide: Vec<bool>,
}

impl Growth {
    /// Over the tiles of the plan box `bounds` (the wall set's, [`crate::boundary::WallSet::bounds`]).
    pub fn new<const D: usize>(grid: &CellGrid<D>, bounds: Option<(Vector<D>, Vector<D>)>) -> Self {
        let (t0, dims) = match bounds {
            Some((lo, hi)) => {
                let (t0, t1) = plan_tiles(grid, &lo.0, &hi.0);
                (t0, [(t1[0] - t0[0] + 1) as usize, (t1[1] - t0[1] + 1) as usize])
            }
            None => ([0, 0], [0, 0]),
        };
        let n = dims[0] * dims[1];
        Self {
            t0,
            dims,
            made: vec![0; n.div_ceil(64)],
            made_tiles: 0,
            wet: vec![false; n],
            pass: vec![false; n],
            wide: vec![false; n],
        }
    }

    /// The first tile and the tile counts along x and y.
    pub fn t0(&self) -> Tile {
        self.t0
    }

    pub fn dims(&self) -> [usize; 2] {
        self.dims
    }

    /// Number of tiles the wall set spans.
    pub fn n_tiles(&self) -> usize {
        self.dims[0] * self.dims[1]
    }

    /// Marks the tile of fluid at `x` in `wet` (one flag per tile of the set; fluid beyond
    /// the walls' box marks the nearest tile of it).
    pub fn mark<const D: usize>(&self, grid: &CellGrid<D>, wet: &mut [bool], x: Vector<D>) {
        if self.n_tiles() == 0 {
            return;
        }
        let t = tile_of(grid, x);
        let a = (t[0] - self.t0[0]).clamp(0, self.dims[0] as i64 - 1) as usize;
        let b = (t[1] - self.t0[1]).clamp(0, self.dims[1] as i64 - 1) as usize;
        wet[a * self.dims[1] + b] = true;
    }

    /// `out` = the tiles at most ⌈reach / edge⌉ tiles from a `wet` one, in x and y (a
    /// Chebyshev square, dilated along x into `pass`, then along y).
    fn dilate<const D: usize>(
        &self,
        grid: &CellGrid<D>,
        wet: &[bool],
        reach: f64,
        pass: &mut [bool],
        out: &mut [bool],
    ) {
        let m = (reach / grid.edge()).ceil().max(0.0) as usize;
        let [nx, ny] = self.dims;
        let spread = |src: &[bool], dst: &mut [bool], axis: usize| {
            dst.fill(false);
            for a in 0..nx {
                for b in 0..ny {
                    if !src[a * ny + b] {
                        continue;
                    }
                    if axis == 0 {
                        (a.saturating_sub(m)..=(a + m).min(nx - 1)).for_each(|v| dst[v * ny + b] = true);
                    } else {
                        (b.saturating_sub(m)..=(b + m).min(ny - 1)).for_each(|v| dst[a * ny + v] = true);
                    }
                }
            }
        };
        spread(wet, pass, 0);
        spread(pass, out, 1);
    }

    /// The mask (bitset words) of tiles within `reach` of the `wet` ones ([`Growth::mark`]).
    pub fn mask<const D: usize>(&self, grid: &CellGrid<D>, wet: &[bool], reach: f64) -> Vec<u64> {
        let (mut pass, mut wide) = (vec![false; self.n_tiles()], vec![false; self.n_tiles()]);
        self.dilate(grid, wet, reach, &mut pass, &mut wide);
        let mut mask = vec![0u64; self.made.len()];
        for (i, _) in wide.iter().enumerate().filter(|(_, w)| **w) {
            mask[i / 64] |= 1 << (i % 64);
        }
        mask
    }

    /// The wet tiles ([`Growth::mark`]) of `fluid` positions as a bitset, for the ranks to
    /// OR together.
    pub fn wet_bits<const D: usize>(&mut self, grid: &CellGrid<D>, fluid: impl Iterator<Item = Vector<D>>) -> Vec<u64> {
        let mut wet = std::mem::take(&mut self.wet);
        wet.fill(false);
        for x in fluid {
            self.mark(grid, &mut wet, x);
        }
        let mut bits = vec![0u64; self.made.len()];
        for (i, _) in wet.iter().enumerate().filter(|(_, w)| **w) {
            bits[i / 64] |= 1 << (i % 64);
        }
        self.wet = wet;
        bits
    }

    /// With every rank's wet tiles `wet_bits`: if a tile within `reach` of them is not
    /// made, makes (marks and returns) every tile within `reach + ahead` not made before —
    /// so that a front advancing steadily triggers a growth every `ahead` of travel, not
    /// at every step. Empty when nothing within `reach` is missing.
    pub fn grow<const D: usize>(&mut self, grid: &CellGrid<D>, wet_bits: &[u64], reach: f64, ahead: f64) -> Vec<Tile> {
        let (mut wet, mut pass, mut wide) =
            (std::mem::take(&mut self.wet), std::mem::take(&mut self.pass), std::mem::take(&mut self.wide));
        for (i, w) in wet.iter_mut().enumerate() {
            *w = wet_bits.get(i / 64).is_some_and(|b| b >> (i % 64) & 1 == 1);
        }
        self.dilate(grid, &wet, reach, &mut pass, &mut wide);
        let missing = wide.iter().enumerate().any(|(i, &w)| w && self.made[i / 64] >> (i % 64) & 1 == 0);
        let tiles = if missing {
            self.dilate(grid, &wet, reach + ahead, &mut pass, &mut wide);
            let mut mask = vec![0u64; self.made.len()];
            for (i, _) in wide.iter().enumerate().filter(|(_, w)| **w) {
                mask[i / 64] |= 1 << (i % 64);
            }
            self.take_new(&mask)
        } else {
            Vec::new()
        };
        (self.wet, self.pass, self.wide) = (wet, pass, wide);
        tiles
    }

    /// The made tiles as bits (tile `a * dims[1] + b` is bit `i % 64` of word `i / 64`).
    pub fn made_bits(&self) -> &[u64] {
        &self.made
    }

    /// Continues from a checkpoint's [`Self::made_bits`]: those tiles are made (their
    /// particles are among the checkpoint's) and no others; false if `bits` does not fit
    /// this wall set.
    pub fn resume(&mut self, bits: &[u64]) -> bool {
        let n = self.n_tiles();
        let beyond = |(w, b): (usize, &u64)| (0..64).any(|k| b >> k & 1 == 1 && w * 64 + k >= n);
        if bits.len() != self.made.len() || bits.iter().enumerate().any(beyond) {
            return false;
        }
        self.made.copy_from_slice(bits);
        self.made_tiles = bits.iter().map(|b| b.count_ones() as usize).sum();
        true
    }

    /// Marks the tiles of `mask` made and returns those not made before.
    pub fn take_new(&mut self, mask: &[u64]) -> Vec<Tile> {
        let mut out = Vec::new();
        let (n, t0, dims) = (self.n_tiles(), self.t0, self.dims);
        for (w, (&m, made)) in mask.iter().zip(self.made.iter_mut()).enumerate() {
            let mut fresh = m & !*made;
            *made |= m;
            while fresh != 0 {
                let bit = fresh.trailing_zeros() as usize;
                fresh &= fresh - 1;
                let i = w * 64 + bit;
                if i < n {
                    out.push([t0[0] + (i / dims[1]) as i64, t0[1] + (i % dims[1]) as i64]);
                }
            }
        }
        self.made_tiles += out.len();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::boundary::{WallSet, WallSource};
    use crate::geometry::{Aabb, BoxWalls};

    #[test]
    fn growth_marks_tiles_near_fluid_once() {
        let dx = 0.1;
        let tank = BoxWalls::tank(&Aabb { min: Vector([0.0, 0.0]), max: Vector([4.0, 1.0]) }, dx, 3, 0).unwrap();
        let set = WallSet { sources: vec![WallSource::Box(tank)] };
        let g = CellGrid::covering(Vector::ZERO, 0.28, Vector([-0.5, -0.5]), Vector([4.5, 1.5]));
        let mut growth = Growth::new(&g, set.bounds());
        let fluid = [Vector([0.05, 0.05]), Vector([0.3, 0.2])];
        let wanted = |growth: &Growth, fluid: &[Vector<2>]| {
            let mut wet = vec![false; growth.n_tiles()];
            fluid.iter().for_each(|&x| growth.mark(&g, &mut wet, x));
            growth.mask(&g, &wet, 0.5)
        };
        let mask = wanted(&growth, &fluid);
        let first = growth.take_new(&mask);
        // tiles within ⌈0.5/0.28⌉ = 2 of tile 0 and tile 1: −2..=3, clipped to the box's tiles
        let xs: Vec<i64> = first.iter().map(|t| t[0]).collect();
        assert_eq!(xs, vec![-2, -1, 0, 1, 2, 3]);
        assert!(growth.take_new(&mask).is_empty(), "made once");
        let far = wanted(&growth, &[Vector([2.0, 0.1])]);
        let next: Vec<i64> = growth.take_new(&far).iter().map(|t| t[0]).collect();
        assert_eq!(next, vec![5, 6, 7, 8, 9]);
    }
}
