//! The slice-grid decomposition of DESIGN §4 ([FN17], [M]): the global cell grid is cut
//! along x into columns at cell faces, each column along y into pieces at its own cell
//! faces; the vertical axis (the last) is never cut. In 2-D only x is cut.
//!
//! Subdomain `s` owns the cells of its box and keeps a one-cell halo around it. Because both
//! boxes are boxes, everything a rank exchanges is a box intersection: it sends neighbour `q`
//! the cells `owned(s) ∩ halo(q)` and receives `owned(q) ∩ halo(s)`, diagonal neighbours
//! included where the y-cuts of adjacent columns differ. Nothing here knows of SPH.

// Index loops over the D axes of several boxes read more plainly than zips.
#![allow(clippy::needless_range_loop)]

use std::ops::Range;
use thiserror::Error;

pub mod balance;

#[derive(Debug, Error, PartialEq)]
pub enum DecompositionError {
    #[error("cannot cut {cells} cells along {axis} into {pieces} pieces of at least one cell")]
    TooManyPieces { axis: char, cells: usize, pieces: usize },
    #[error("a {dim}-D grid is cut along x only; pieces_per_column must be 1, not {pieces}")]
    NoYCutIn2d { dim: usize, pieces: usize },
    #[error("cuts {cuts:?} of an axis of {cells} cells must start at 0, end at {cells} and increase")]
    BadCuts { cuts: Vec<usize>, cells: usize },
}

/// A box of global cells `lo[k] .. hi[k]` (exclusive) per axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CellBox<const D: usize> {
    pub lo: [usize; D],
    pub hi: [usize; D],
}

impl<const D: usize> CellBox<D> {
    pub fn is_empty(&self) -> bool {
        (0..D).any(|k| self.hi[k] <= self.lo[k])
    }

    pub fn contains(&self, c: [usize; D]) -> bool {
        (0..D).all(|k| c[k] >= self.lo[k] && c[k] < self.hi[k])
    }

    pub fn intersect(&self, o: &Self) -> Self {
        let mut b = *self;
        for k in 0..D {
            b.lo[k] = self.lo[k].max(o.lo[k]);
            b.hi[k] = self.hi[k].min(o.hi[k]);
        }
        b
    }

    pub fn n_cells(&self) -> usize {
        if self.is_empty() { 0 } else { (0..D).map(|k| self.hi[k] - self.lo[k]).product() }
    }

    /// The box grown by `n` cells on every side, clipped to `0..dims`.
    pub fn grown(&self, n: usize, dims: [usize; D]) -> Self {
        let mut b = *self;
        for k in 0..D {
            b.lo[k] = self.lo[k].saturating_sub(n);
            b.hi[k] = (self.hi[k] + n).min(dims[k]);
        }
        b
    }
}

/// Column cuts in x and, per column, piece cuts in y (3-D), all at cell faces.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceGrid<const D: usize> {
    dims: [usize; D],
    x_cuts: Vec<usize>,
    y_cuts: Vec<Vec<usize>>,
}

fn check_cuts(cuts: &[usize], cells: usize) -> Result<(), DecompositionError> {
    let ok =
        cuts.len() >= 2 && cuts[0] == 0 && *cuts.last().unwrap_or(&0) == cells && cuts.windows(2).all(|w| w[0] < w[1]);
    if ok { Ok(()) } else { Err(DecompositionError::BadCuts { cuts: cuts.to_vec(), cells }) }
}

/// Cuts of `0..cells` into `pieces` ranges with weight as equal as cell faces allow; every
/// piece gets at least one cell. `weight[i]` is the work in cell layer `i`.
pub fn balanced_cuts(weight: &[f64], pieces: usize) -> Vec<usize> {
    let cells = weight.len();
    let total: f64 = weight.iter().sum();
    let mut cuts = vec![0];
    let mut acc = 0.0;
    for (i, w) in weight.iter().enumerate() {
        let before = acc;
        acc += w;
        // the next cut goes at a face of layer i once the running weight reaches its share
        // (the face nearer the share, if the piece before it keeps a layer), if every
        // remaining piece still gets a layer
        let next = cuts.len();
        let share = total * next as f64 / pieces as f64;
        if next < pieces && acc >= share {
            let last = *cuts.last().unwrap_or(&0);
            let cut = if i > last && share - before < acc - share { i } else { i + 1 };
            if cells - cut >= pieces - next {
                cuts.push(cut);
            }
        }
    }
    // too little weight to place every cut: spread the rest over the remaining layers
    while cuts.len() < pieces {
        let last = *cuts.last().unwrap_or(&0);
        let missing = pieces - cuts.len();
        cuts.push(last + ((cells - last) / (missing + 1)).max(1));
    }
    cuts.push(cells);
    cuts
}

impl<const D: usize> SliceGrid<D> {
    /// One subdomain covering everything.
    pub fn single(dims: [usize; D]) -> Self {
        Self { dims, x_cuts: vec![0, dims[0]], y_cuts: vec![vec![0, if D == 3 { dims[1] } else { 1 }]] }
    }

    /// Cuts given explicitly: `x_cuts` of the columns, `y_cuts[c]` of column c's pieces
    /// (3-D; in 2-D each column has the single piece `[0, 1]`).
    pub fn from_cuts(
        dims: [usize; D],
        x_cuts: Vec<usize>,
        y_cuts: Vec<Vec<usize>>,
    ) -> Result<Self, DecompositionError> {
        check_cuts(&x_cuts, dims[0])?;
        let columns = x_cuts.len() - 1;
        let y_cuts = if D == 3 {
            for c in &y_cuts {
                check_cuts(c, dims[1])?;
            }
            if y_cuts.len() != columns {
                return Err(DecompositionError::BadCuts { cuts: x_cuts, cells: dims[0] });
            }
            y_cuts
        } else {
            vec![vec![0, 1]; columns]
        };
        Ok(Self { dims, x_cuts, y_cuts })
    }

    /// `columns` × `pieces_per_column` subdomains with equal weight: `weight(cell)` is the
    /// work of a cell (e.g. its particle count); x-cuts balance columns, then each
    /// column's y-cuts balance its pieces.
    pub fn balanced(
        dims: [usize; D],
        columns: usize,
        pieces_per_column: usize,
        weight: impl Fn([usize; D]) -> f64,
    ) -> Result<Self, DecompositionError> {
        if D == 2 && pieces_per_column != 1 {
            return Err(DecompositionError::NoYCutIn2d { dim: D, pieces: pieces_per_column });
        }
        if columns == 0 || columns > dims[0] {
            return Err(DecompositionError::TooManyPieces { axis: 'x', cells: dims[0], pieces: columns });
        }
        if D == 3 && (pieces_per_column == 0 || pieces_per_column > dims[1]) {
            return Err(DecompositionError::TooManyPieces { axis: 'y', cells: dims[1], pieces: pieces_per_column });
        }
        // weight per (x layer) and per (x, y) column of cells
        let ny = if D == 3 { dims[1] } else { 1 };
        let mut w_xy = vec![0.0; dims[0] * ny];
        let mut c = [0usize; D];
        for_each_cell(dims, &mut c, &mut |cell| {
            let y = if D == 3 { cell[1] } else { 0 };
            w_xy[cell[0] * ny + y] += weight(cell);
        });
        let w_x: Vec<f64> = (0..dims[0]).map(|x| w_xy[x * ny..(x + 1) * ny].iter().sum()).collect();
        let x_cuts = balanced_cuts(&w_x, columns);
        let y_cuts = (0..columns)
            .map(|col| {
                if D == 3 {
                    let w_y: Vec<f64> =
                        (0..ny).map(|y| (x_cuts[col]..x_cuts[col + 1]).map(|x| w_xy[x * ny + y]).sum()).collect();
                    balanced_cuts(&w_y, pieces_per_column)
                } else {
                    vec![0, 1]
                }
            })
            .collect();
        Self::from_cuts(dims, x_cuts, y_cuts)
    }

    pub fn dims(&self) -> [usize; D] {
        self.dims
    }

    pub fn x_cuts(&self) -> &[usize] {
        &self.x_cuts
    }

    pub fn y_cuts(&self, column: usize) -> &[usize] {
        &self.y_cuts[column]
    }

    pub fn columns(&self) -> usize {
        self.x_cuts.len() - 1
    }

    /// Number of subdomains, numbered column by column, pieces within a column by y.
    pub fn len(&self) -> usize {
        self.y_cuts.iter().map(|c| c.len() - 1).sum()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn first_of_column(&self, column: usize) -> usize {
        self.y_cuts[..column].iter().map(|c| c.len() - 1).sum()
    }

    /// (column, piece) of subdomain `s`.
    pub fn position(&self, s: usize) -> (usize, usize) {
        let mut first = 0;
        for (col, cuts) in self.y_cuts.iter().enumerate() {
            let n = cuts.len() - 1;
            if s < first + n {
                return (col, s - first);
            }
            first += n;
        }
        (self.columns() - 1, 0)
    }

    /// The subdomain owning global cell `c` (cells outside the grid belong to the nearest).
    pub fn owner(&self, c: [usize; D]) -> usize {
        let col = interval(&self.x_cuts, c[0]);
        let piece = if D == 3 { interval(&self.y_cuts[col], c[1]) } else { 0 };
        self.first_of_column(col) + piece
    }

    /// The cells subdomain `s` owns.
    pub fn owned(&self, s: usize) -> CellBox<D> {
        let (col, piece) = self.position(s);
        let mut lo = [0; D];
        let mut hi = self.dims;
        lo[0] = self.x_cuts[col];
        hi[0] = self.x_cuts[col + 1];
        if D == 3 {
            lo[1] = self.y_cuts[col][piece];
            hi[1] = self.y_cuts[col][piece + 1];
        }
        CellBox { lo, hi }
    }

    /// The owned cells plus the one-cell halo, clipped to the grid.
    pub fn halo_box(&self, s: usize) -> CellBox<D> {
        self.owned(s).grown(1, self.dims)
    }

    /// The subdomains whose owned cells touch `s`'s halo, in increasing order.
    pub fn neighbours(&self, s: usize) -> Vec<usize> {
        let halo = self.halo_box(s);
        (0..self.len()).filter(|&q| q != s && !self.owned(q).intersect(&halo).is_empty()).collect()
    }

    /// What `s` exchanges with each neighbour.
    pub fn plan(&self, s: usize) -> HaloPlan<D> {
        let owned = self.owned(s);
        let halo = self.halo_box(s);
        let links = self
            .neighbours(s)
            .into_iter()
            .map(|q| Link { rank: q, send: owned.intersect(&self.halo_box(q)), recv: self.owned(q).intersect(&halo) })
            .collect();
        HaloPlan { rank: s, owned, halo_box: halo, links }
    }
}

/// The index of the interval `cuts[i] .. cuts[i + 1]` holding `x` (clamped to the ends).
fn interval(cuts: &[usize], x: usize) -> usize {
    match cuts.binary_search(&x) {
        Ok(i) => i.min(cuts.len() - 2),
        Err(i) => i.saturating_sub(1).min(cuts.len() - 2),
    }
}

fn for_each_cell<const D: usize>(dims: [usize; D], c: &mut [usize; D], f: &mut impl FnMut([usize; D])) {
    if dims.contains(&0) {
        return;
    }
    *c = [0; D];
    loop {
        f(*c);
        let mut k = D;
        loop {
            if k == 0 {
                return;
            }
            k -= 1;
            c[k] += 1;
            if c[k] < dims[k] {
                break;
            }
            c[k] = 0;
        }
    }
}

/// One neighbour relation of a subdomain.
#[derive(Clone, Debug, PartialEq)]
pub struct Link<const D: usize> {
    pub rank: usize,
    /// Owned cells the neighbour keeps in its halo.
    pub send: CellBox<D>,
    /// The neighbour's cells in this subdomain's halo.
    pub recv: CellBox<D>,
}

/// Everything subdomain `rank` exchanges.
#[derive(Clone, Debug, PartialEq)]
pub struct HaloPlan<const D: usize> {
    pub rank: usize,
    pub owned: CellBox<D>,
    pub halo_box: CellBox<D>,
    pub links: Vec<Link<D>>,
}

impl<const D: usize> HaloPlan<D> {
    /// Whether owned cell `c` is sent to some neighbour (a border cell).
    pub fn is_border(&self, c: [usize; D]) -> bool {
        self.links.iter().any(|l| l.send.contains(c))
    }

    /// Index into `links` of the neighbour owning halo cell `c`, if any.
    pub fn link_of_halo_cell(&self, c: [usize; D]) -> Option<usize> {
        self.links.iter().position(|l| l.recv.contains(c))
    }

    /// Index into `links` of neighbour `rank`.
    pub fn link_to(&self, rank: usize) -> Option<usize> {
        self.links.iter().position(|l| l.rank == rank)
    }

    /// The range of x layers of the owned box.
    pub fn x_range(&self) -> Range<usize> {
        self.owned.lo[0]..self.owned.hi[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balanced_cuts_split_weight_evenly() {
        assert_eq!(balanced_cuts(&[1.0; 8], 4), vec![0, 2, 4, 6, 8]);
        assert_eq!(balanced_cuts(&[0.0, 0.0, 4.0, 4.0, 0.0, 0.0], 2), vec![0, 3, 6]);
        let c = balanced_cuts(&[0.0; 5], 3);
        assert_eq!((c.len(), c[0], c[3]), (4, 0, 5));
        assert!(c.windows(2).all(|w| w[0] < w[1]), "{c:?}");
        let c = balanced_cuts(&[10.0, 0.0, 0.0, 0.0], 4);
        assert_eq!(c, vec![0, 1, 2, 3, 4]);
        // the nearer face: 3 | 1 + 5 is off by 3, 3 + 1 | 5 by 1
        assert_eq!(balanced_cuts(&[3.0, 1.0, 5.0], 2), vec![0, 2, 3]);
        assert_eq!(balanced_cuts(&[3.0, 5.0, 1.0], 2), vec![0, 1, 3]);
    }

    #[test]
    fn every_cell_has_exactly_one_owner_and_boxes_tile_the_grid() {
        let dims = [9, 7, 4];
        let g = SliceGrid::<3>::from_cuts(dims, vec![0, 3, 9], vec![vec![0, 2, 7], vec![0, 5, 6, 7]]).unwrap();
        assert_eq!(g.len(), 5);
        let mut c = [0; 3];
        let mut count = vec![0; g.len()];
        for_each_cell(dims, &mut c, &mut |cell| {
            let o = g.owner(cell);
            assert!(g.owned(o).contains(cell));
            count[o] += 1;
        });
        assert_eq!(count.iter().sum::<usize>(), 9 * 7 * 4);
        for s in 0..g.len() {
            assert_eq!(count[s], g.owned(s).n_cells());
        }
    }

    #[test]
    fn differing_y_cuts_make_diagonal_neighbours_and_symmetric_plans() {
        let g = SliceGrid::<3>::from_cuts([8, 8, 3], vec![0, 4, 8], vec![vec![0, 3, 8], vec![0, 5, 8]]).unwrap();
        // subdomain 1 (column 0, y 3..8) touches both pieces of column 1 (y 0..5 and 5..8)
        assert_eq!(g.neighbours(1), vec![0, 2, 3]);
        for s in 0..g.len() {
            let plan = g.plan(s);
            for link in &plan.links {
                let back = g.plan(link.rank);
                let mirror = &back.links[back.link_to(s).unwrap()];
                assert_eq!(link.send, mirror.recv, "{s} → {}", link.rank);
                assert_eq!(link.recv, mirror.send);
            }
            // every halo cell outside the owned box belongs to exactly one link
            let mut c = [0; 3];
            for_each_cell(g.dims(), &mut c, &mut |cell| {
                if plan.halo_box.contains(cell) && !plan.owned.contains(cell) {
                    let l = plan.link_of_halo_cell(cell).expect("halo cell has a neighbour");
                    assert_eq!(plan.links[l].rank, g.owner(cell));
                }
            });
        }
    }

    #[test]
    fn two_d_cuts_x_only() {
        let g = SliceGrid::<2>::balanced([12, 5], 4, 1, |c| if c[0] < 6 { 3.0 } else { 1.0 }).unwrap();
        assert_eq!(g.len(), 4);
        assert_eq!(g.owned(0).lo, [0, 0]);
        assert_eq!(g.owned(3).hi, [12, 5]);
        assert!(matches!(SliceGrid::<2>::balanced([12, 5], 2, 2, |_| 1.0), Err(DecompositionError::NoYCutIn2d { .. })));
        assert!(matches!(
            SliceGrid::<2>::balanced([3, 5], 4, 1, |_| 1.0),
            Err(DecompositionError::TooManyPieces { .. })
        ));
    }
}
