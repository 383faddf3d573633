//! Cell-linked neighbour search with neighbour lists in a deterministic order.
//!
//! The cell grid is global: edge ≥ r_c, aligned to the scene origin, so that every
//! subdomain of any decomposition sees the same cells. A subdomain keeps the box of cells
//! covering its owned and halo particles; positions outside the box are clamped into its
//! border cells, which keeps every pair within r_c in adjacent cells (clamping is
//! 1-Lipschitz per axis) and so never loses a neighbour.
//!
//! Determinism (DESIGN §4): the neighbours of a particle are listed cell by cell in
//! increasing global cell order, and inside a cell by increasing global id. Storage must
//! keep each cell's particles contiguous and sorted by id (the subdomain's sort does this);
//! then the list, and every sum taken over it, is the same on any decomposition.

use crate::masks::{select, within};
use crate::particles::shrink_slack;
use crate::vector::Vector;
use std::ops::Range;

/// A box of cells of the global cell grid.
#[derive(Clone, Debug, PartialEq)]
pub struct CellGrid<const D: usize> {
    origin: Vector<D>,
    edge: f64,
    inv_edge: f64,
    /// Global coordinates of the box's first cell.
    lo: [i64; D],
    dims: [usize; D],
    /// Linear-index strides; axis 0 is the slowest, so a box of cells enumerates in the
    /// same order as the global grid.
    strides: [usize; D],
}

impl<const D: usize> CellGrid<D> {
    /// The box of cells of edge `edge` (aligned to `origin`) that covers `[lo, hi]`.
    pub fn covering(origin: Vector<D>, edge: f64, lo: Vector<D>, hi: Vector<D>) -> Self {
        assert!(edge > 0.0 && edge.is_finite(), "cell edge must be positive");
        let inv_edge = 1.0 / edge;
        let mut glo = [0i64; D];
        let mut dims = [0usize; D];
        for k in 0..D {
            let a = ((lo[k] - origin[k]) * inv_edge).floor() as i64;
            let b = ((hi[k] - origin[k]) * inv_edge).floor() as i64;
            glo[k] = a;
            dims[k] = (b - a + 1).max(1) as usize;
        }
        Self::from_box(origin, edge, glo, dims)
    }

    /// The box of `dims` cells starting at global cell `lo`.
    pub fn from_box(origin: Vector<D>, edge: f64, lo: [i64; D], dims: [usize; D]) -> Self {
        let mut strides = [1usize; D];
        for k in (0..D.saturating_sub(1)).rev() {
            strides[k] = strides[k + 1] * dims[k + 1];
        }
        Self { origin, edge, inv_edge: 1.0 / edge, lo, dims, strides }
    }

    pub fn edge(&self) -> f64 {
        self.edge
    }

    pub fn origin(&self) -> Vector<D> {
        self.origin
    }

    pub fn dims(&self) -> [usize; D] {
        self.dims
    }

    pub fn lo(&self) -> [i64; D] {
        self.lo
    }

    pub fn n_cells(&self) -> usize {
        self.dims.iter().product()
    }

    /// Global (unclamped) cell coordinates of a point.
    #[inline]
    pub fn global_coords(&self, x: Vector<D>) -> [i64; D] {
        let mut c = [0i64; D];
        for k in 0..D {
            c[k] = ((x[k] - self.origin[k]) * self.inv_edge).floor() as i64;
        }
        c
    }

    /// Local cell coordinates of a point, clamped into the box (NaN goes to cell 0).
    #[inline]
    pub fn local_coords(&self, x: Vector<D>) -> [usize; D] {
        let mut c = [0usize; D];
        for k in 0..D {
            let g = ((x[k] - self.origin[k]) * self.inv_edge).floor();
            let l = g - self.lo[k] as f64;
            c[k] = if l >= 0.0 { (l as usize).min(self.dims[k] - 1) } else { 0 };
        }
        c
    }

    #[inline]
    pub fn linear(&self, c: [usize; D]) -> usize {
        let mut l = 0;
        for k in 0..D {
            l += c[k] * self.strides[k];
        }
        l
    }

    /// Local coordinates of a linear cell index.
    #[inline]
    pub fn coords(&self, mut l: usize) -> [usize; D] {
        let mut c = [0usize; D];
        for k in 0..D {
            c[k] = l / self.strides[k];
            l %= self.strides[k];
        }
        c
    }

    /// Linear index of the cell holding `x` (clamped).
    #[inline]
    pub fn cell_of(&self, x: Vector<D>) -> usize {
        self.linear(self.local_coords(x))
    }

    /// Calls `f` with the linear index of every cell adjacent to (and including) `c`, in
    /// increasing linear order, which is increasing global order.
    #[inline]
    pub fn for_each_adjacent(&self, c: [usize; D], mut f: impl FnMut(usize)) {
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for k in 0..D {
            lo[k] = c[k].saturating_sub(1);
            hi[k] = (c[k] + 1).min(self.dims[k] - 1);
        }
        let mut at = lo;
        loop {
            f(self.linear(at));
            let mut k = D;
            loop {
                if k == 0 {
                    return;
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
}

/// For every cell of a [`CellGrid`], the contiguous range of storage holding its particles.
#[derive(Clone, Debug, Default)]
pub struct CellTable {
    start: Vec<u32>,
    end: Vec<u32>,
}

impl CellTable {
    /// Bytes held by the table (capacity).
    pub fn bytes(&self) -> usize {
        4 * (self.start.capacity() + self.end.capacity())
    }

    /// Rebuilds from the cell index of each stored particle; particles of one cell must be
    /// contiguous (any cell order is allowed, so interior and border cells may be grouped).
    pub fn rebuild(&mut self, n_cells: usize, cell_of: &[u32]) {
        self.start.clear();
        self.start.resize(n_cells, 0);
        self.end.clear();
        self.end.resize(n_cells, 0);
        let mut i = 0;
        while i < cell_of.len() {
            let c = cell_of[i] as usize;
            let mut j = i + 1;
            while j < cell_of.len() && cell_of[j] as usize == c {
                j += 1;
            }
            debug_assert_eq!(self.end[c], 0, "cell {c} is not contiguous in storage");
            self.start[c] = i as u32;
            self.end[c] = j as u32;
            i = j;
        }
    }

    #[inline]
    pub fn range(&self, cell: usize) -> Range<usize> {
        self.start[cell] as usize..self.end[cell] as usize
    }
}

impl eisph_runtime::stage::Block for BlockNeighbours {
    fn range(&self) -> Range<usize> {
        self.range.clone()
    }
}

/// Neighbour lists of one block of consecutive stored particles, as candidates per cell
/// run and a bit per candidate per particle.
///
/// The particles of a run (consecutive particles of one cell) share one candidate list:
/// the particles of the adjacent cells within r_c of the run's bounding box, in cell
/// order and by id inside a cell. Each particle keeps a mask of one bit per candidate, set
/// for the candidates within r_c of it other than itself. Its neighbours are its set bits
/// in candidate order — the order a list compacted cell by cell would have — at about a
/// third of a u32 list's bytes (~240 candidates shared by the ~20 particles of a 3-D cell,
/// four u64 words per particle, against ~80 u32). [`Self::decode`] writes them out into a
/// buffer a stage reuses for every particle of its pass.
#[derive(Clone, Debug, Default)]
pub struct BlockNeighbours {
    range: Range<usize>,
    /// Per particle: where its run's candidates start in `candidates`.
    first: Vec<u32>,
    /// Per particle (and one past the last): where its mask starts in `masks`; a particle
    /// without a list (`skip` at the rebuild) has no words.
    words: Vec<u32>,
    candidates: Vec<u32>,
    /// Bit `b` of word `w` of a particle's mask: candidate `64 w + b` is a neighbour.
    masks: Vec<u64>,
}

/// Scratch of [`BlockNeighbours::rebuild`], one per worker (not per block: the blocks'
/// lists outlive a rebuild, this does not): the candidates' positions of one run (axis by
/// axis: all x, then all y, …) and a particle's squared distances to them.
#[derive(Clone, Debug, Default)]
pub struct RebuildScratch {
    candidate_pos: Vec<f64>,
    r2: Vec<f64>,
}

impl BlockNeighbours {
    /// The stored particles this block covers.
    pub fn range(&self) -> Range<usize> {
        self.range.clone()
    }

    /// The mask words of the block's `local`-th particle and its run's candidates (which
    /// may run past the run's: no bit is set there).
    #[inline]
    fn mask(&self, local: usize) -> (&[u64], &[u32]) {
        let words = &self.masks[self.words[local] as usize..self.words[local + 1] as usize];
        (words, &self.candidates[self.first[local] as usize..])
    }

    /// Neighbours of the block's `local`-th particle (global index `range.start + local`),
    /// excluding the particle itself, in deterministic order: written to `buf` (resized to
    /// them) and returned.
    #[inline]
    pub fn decode<'b>(&self, local: usize, buf: &'b mut Vec<u32>) -> &'b [u32] {
        let (words, candidates) = self.mask(local);
        select(words, candidates, buf);
        buf
    }

    /// How many neighbours the block's `local`-th particle has.
    #[inline]
    pub fn count(&self, local: usize) -> usize {
        self.mask(local).0.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Number of stored pairs.
    pub fn n_pairs(&self) -> usize {
        self.masks.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Bytes held by the lists (capacity).
    pub fn bytes(&self) -> usize {
        4 * (self.first.capacity() + self.words.capacity() + self.candidates.capacity()) + 8 * self.masks.capacity()
    }

    /// Rebuilds the lists of particles `range` against all stored particles; particles for
    /// which `skip(i)` holds get empty lists (dummies: no stage reads their neighbours).
    ///
    /// Consecutive particles of one cell share their candidates: the adjacent cells are
    /// gathered once per run of a cell (indices, and the positions axis by axis so that the
    /// distance loop vectorises), pruned to those within r_c of the run's box, then each
    /// particle sets its bits by distance without a branch per candidate. The order is the
    /// same as cell-by-cell: cells in increasing order, particles by id.
    #[allow(clippy::too_many_arguments)]
    pub fn rebuild<const D: usize>(
        &mut self,
        range: Range<usize>,
        (grid, table, cell_of): (&CellGrid<D>, &CellTable, &[u32]),
        pos: &[Vector<D>],
        support2: f64,
        skip: impl Fn(usize) -> bool,
        scratch: &mut RebuildScratch,
    ) {
        self.range = range.clone();
        self.first.clear();
        self.words.clear();
        self.candidates.clear();
        self.masks.clear();
        self.words.push(0);
        let (at, r2) = (&mut scratch.candidate_pos, &mut scratch.r2);
        let mut i = range.start;
        while i < range.end {
            let cell = cell_of[i];
            let mut run_end = i + 1;
            while run_end < range.end && cell_of[run_end] == cell {
                run_end += 1;
            }
            let start = self.candidates.len();
            if (i..run_end).all(&skip) {
                self.first.extend(std::iter::repeat_n(start as u32, run_end - i));
                self.words.extend(std::iter::repeat_n(self.masks.len() as u32, run_end - i));
                i = run_end;
                continue;
            }
            // the run's box, and the candidates within r_c of it: the corners and edges of
            // the adjacent cells are out of reach (exact: a pair within r_c is within r_c of
            // the box, and rounding is monotone)
            let (mut lo, mut hi) = (pos[i], pos[i]);
            for x in &pos[i + 1..run_end] {
                for a in 0..D {
                    lo[a] = lo[a].min(x[a]);
                    hi[a] = hi[a].max(x[a]);
                }
            }
            // every particle of a cell is written and the count moves on for those in
            // reach: no branch on the distance, which about half the particles pass
            let candidates = &mut self.candidates;
            grid.for_each_adjacent(grid.coords(cell as usize), |c| {
                let range = table.range(c);
                let mut kept = candidates.len();
                candidates.resize(kept + range.len(), 0);
                for j in range {
                    let x = pos[j];
                    let mut d2 = 0.0;
                    for a in 0..D {
                        let d = (lo[a] - x[a]).max(x[a] - hi[a]).max(0.0);
                        d2 += d * d;
                    }
                    candidates[kept] = j as u32;
                    kept += usize::from(d2 < support2);
                }
                candidates.truncate(kept);
            });
            let run = &self.candidates[start..];
            let n = run.len();
            at.clear();
            for a in 0..D {
                at.extend(run.iter().map(|&j| pos[j as usize][a]));
            }
            r2.resize(n, 0.0);
            for k in i..run_end {
                if !skip(k) {
                    within(pos[k], k as u32, (run, at), support2, r2, &mut self.masks);
                }
                self.first.push(start as u32);
                self.words.push(self.masks.len() as u32);
            }
            i = run_end;
        }
        shrink_slack(&mut self.first);
        shrink_slack(&mut self.words);
        shrink_slack(&mut self.candidates);
        shrink_slack(&mut self.masks);
    }
}

/// The O(N²) oracle: indices of all particles within r_c of particle `i`, sorted by
/// (global cell, id) — the order the cell-linked list must produce.
pub fn brute_force_neighbours<const D: usize>(
    i: usize,
    grid: &CellGrid<D>,
    pos: &[Vector<D>],
    ids: &[u64],
    support2: f64,
) -> Vec<u32> {
    let mut js: Vec<u32> =
        (0..pos.len()).filter(|&j| j != i && (pos[i] - pos[j]).norm2() < support2).map(|j| j as u32).collect();
    js.sort_by_key(|&j| (grid.cell_of(pos[j as usize]), ids[j as usize]));
    js
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Sorts particles by (cell, id) as the subdomain does and returns the permuted
    /// positions, ids and cells.
    fn sorted<const D: usize>(
        grid: &CellGrid<D>,
        pos: &[Vector<D>],
        ids: &[u64],
    ) -> (Vec<Vector<D>>, Vec<u64>, Vec<u32>) {
        let mut order: Vec<usize> = (0..pos.len()).collect();
        order.sort_by_key(|&i| (grid.cell_of(pos[i]), ids[i]));
        (
            order.iter().map(|&i| pos[i]).collect(),
            order.iter().map(|&i| ids[i]).collect(),
            order.iter().map(|&i| grid.cell_of(pos[i]) as u32).collect(),
        )
    }

    fn check_against_oracle<const D: usize>(raw: Vec<[f64; D]>, support: f64, lo: Vector<D>, hi: Vector<D>) {
        let pos: Vec<Vector<D>> = raw.into_iter().map(Vector).collect();
        // ids in reverse order of generation so that id order differs from input order
        let ids: Vec<u64> = (0..pos.len() as u64).rev().map(|k| 1000 + 7 * k).collect();
        let grid = CellGrid::covering(Vector::ZERO, support * 1.01, lo, hi);
        let (pos, ids, cells) = sorted(&grid, &pos, &ids);
        let mut table = CellTable::default();
        table.rebuild(grid.n_cells(), &cells);
        let mut nb = BlockNeighbours::default();
        let mut scratch = RebuildScratch::default();
        nb.rebuild(0..pos.len(), (&grid, &table, &cells), &pos, support * support, |_| false, &mut scratch);
        let mut buf = Vec::new();
        for i in 0..pos.len() {
            assert_eq!(nb.count(i), nb.decode(i, &mut buf).len());
            assert_eq!(
                nb.decode(i, &mut buf),
                brute_force_neighbours(i, &grid, &pos, &ids, support * support).as_slice(),
                "particle {i}"
            );
        }
    }

    proptest! {
        #[test]
        fn cell_list_matches_oracle_2d(raw in prop::collection::vec(prop::array::uniform2(-0.1f64..1.0), 1..300)) {
            // the box is smaller than the cloud on one side: clamped particles must still be found
            check_against_oracle::<2>(raw, 0.13, Vector([0.0, 0.0]), Vector([1.0, 1.0]));
        }

        #[test]
        fn cell_list_matches_oracle_3d(raw in prop::collection::vec(prop::array::uniform3(0.0f64..0.5), 1..300)) {
            check_against_oracle::<3>(raw, 0.11, Vector([0.0; 3]), Vector([0.4; 3]));
        }
    }

    #[test]
    fn adjacent_cells_increase_and_stay_in_box() {
        let grid = CellGrid::<3>::from_box(Vector::ZERO, 1.0, [0; 3], [4, 3, 5]);
        for l in 0..grid.n_cells() {
            let mut seen = vec![];
            grid.for_each_adjacent(grid.coords(l), |c| seen.push(c));
            assert!(seen.windows(2).all(|w| w[0] < w[1]));
            assert!(seen.contains(&l));
            let c = grid.coords(l);
            let interior = (0..3).all(|k| c[k] > 0 && c[k] + 1 < grid.dims()[k]);
            if interior {
                assert_eq!(seen.len(), 27);
            }
        }
    }

    #[test]
    fn grid_is_aligned_to_origin() {
        let origin = Vector([0.0, 0.0]);
        let a = CellGrid::covering(origin, 0.1, Vector([0.05, 0.0]), Vector([0.5, 0.5]));
        let b = CellGrid::covering(origin, 0.1, Vector([0.25, 0.0]), Vector([0.5, 0.5]));
        let x = Vector([0.33, 0.27]);
        assert_eq!(a.global_coords(x), b.global_coords(x));
        assert_eq!(b.lo(), [2, 0]);
    }
}
