//! A subdomain: the particles a rank owns plus the halo copied from its neighbours, kept
//! sorted by cell, with cell table, neighbour lists and dummy → wall links.
//!
//! Storage order is `[owned interior cells | owned border cells | halo cells]`, each part
//! sorted by (global cell, global id). Stages compute owned particles only and read halo
//! particles as neighbours; interior blocks read no halo particle, so a task runtime can
//! start them before halo messages arrive (DESIGN §5). With one rank there is no halo and
//! no border.

use crate::neighbours::{BlockNeighbours, CellGrid, CellTable, RebuildScratch};
use crate::particles::{Kind, Particles};
use eisph_runtime::pool::on_pool;
use eisph_runtime::stage::Blocks;
use rayon::ThreadPool;
use rayon::prelude::*;
use std::ops::Range;
use std::sync::Arc;

/// Default number of particles per block (the unit of parallel work).
pub const DEFAULT_BLOCK_SIZE: usize = 1024;

#[derive(Clone, Debug)]
pub struct Subdomain<const D: usize> {
    pub particles: Particles<D>,
    n_owned: usize,
    n_interior: usize,
    grid: CellGrid<D>,
    /// Per local cell: true for owned cells whose particles have halo neighbours. Empty
    /// means no border (a single rank).
    border_cell: Vec<bool>,
    cells: CellTable,
    cell_of: Vec<u32>,
    blocks: Vec<BlockNeighbours>,
    n_interior_blocks: usize,
    parent_index: Vec<u32>,
    /// Per local cell: fluid in it or in a cell next to it. Wall particles of other cells
    /// have no fluid within r_c: they are idle and get no neighbour list.
    wet_cell: Vec<bool>,
    /// Per local cell: fluid in it (scratch of [`Subdomain::mark_wet_cells`]).
    has_fluid: Vec<bool>,
    block_size: usize,
    parallel: bool,
    keys: Vec<u32>,
    counts: Vec<u32>,
    order: Vec<u32>,
    /// One bit per particle: the cycles of the sort's permutation already applied.
    done: Vec<u64>,
    recv_maps: Vec<Vec<u32>>,
    /// The rank's worker pool, for the sort (the stages get theirs from the solver); none:
    /// the global rayon pool.
    pool: Option<Arc<ThreadPool>>,
    /// Scratch of the sort: a bit per leader of its permutation's cycles.
    leaders: Vec<u64>,
}

impl<const D: usize> Subdomain<D> {
    /// A subdomain owning all `particles`, with no halo.
    pub fn new(particles: Particles<D>, grid: CellGrid<D>) -> Self {
        let n = particles.len();
        Self {
            particles,
            n_owned: n,
            n_interior: n,
            grid,
            border_cell: Vec::new(),
            cells: CellTable::default(),
            cell_of: Vec::new(),
            blocks: Vec::new(),
            n_interior_blocks: 0,
            parent_index: Vec::new(),
            wet_cell: Vec::new(),
            has_fluid: Vec::new(),
            block_size: DEFAULT_BLOCK_SIZE,
            parallel: true,
            keys: Vec::new(),
            counts: Vec::new(),
            order: Vec::new(),
            done: Vec::new(),
            recv_maps: Vec::new(),
            pool: None,
            leaders: Vec::new(),
        }
    }

    /// Runs `f` on the rank's workers (the calling thread's pool without them, or when not
    /// parallel: `f`'s parallel iterators then run there): for the rank layer's loops over
    /// the owned particles.
    pub fn on_pool<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        on_pool((self.pool.as_deref(), self.parallel), |_| f())
    }

    /// `f(self)` on the rank's workers, as [`Self::on_pool`].
    fn on_own_pool(&mut self, f: impl FnOnce(&mut Self) + Send) {
        let pool = self.pool.clone();
        on_pool((pool.as_deref(), self.parallel), |_| f(self));
    }

    /// Sorts on `pool` (the rank's workers) instead of the global rayon pool.
    pub fn set_pool(&mut self, pool: Arc<ThreadPool>) {
        self.pool = Some(pool);
    }

    /// Run stages on the rayon pool (default) or on the calling thread only.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.parallel = parallel;
    }

    pub fn parallel(&self) -> bool {
        self.parallel
    }

    pub fn set_block_size(&mut self, n: usize) {
        self.block_size = n.max(1);
    }

    pub fn grid(&self) -> &CellGrid<D> {
        &self.grid
    }

    pub fn cells(&self) -> &CellTable {
        &self.cells
    }

    /// Owned particles are `0..n_owned()`.
    pub fn n_owned(&self) -> usize {
        self.n_owned
    }

    /// Owned particles whose neighbours are all owned are `0..n_interior()`.
    pub fn n_interior(&self) -> usize {
        self.n_interior
    }

    /// All blocks of owned particles, interior blocks first.
    pub fn blocks(&self) -> &[BlockNeighbours] {
        &self.blocks
    }

    /// Blocks that read only owned particles.
    pub fn interior_blocks(&self) -> &[BlockNeighbours] {
        &self.blocks[..self.n_interior_blocks]
    }

    /// Blocks that read halo particles.
    pub fn border_blocks(&self) -> &[BlockNeighbours] {
        &self.blocks[self.n_interior_blocks..]
    }

    /// For each owned particle, the storage index of the wall particle whose pressure it
    /// takes (itself unless it is a dummy).
    pub fn parent_index(&self) -> &[u32] {
        &self.parent_index
    }

    /// Cell (local linear index) of each stored particle, valid after [`Self::rebuild`].
    pub fn cell_of(&self) -> &[u32] {
        &self.cell_of
    }

    /// Sets the box of cells this subdomain keeps (owned plus halo, in global cell order)
    /// and which of them are owned border cells (read by a neighbour). Takes effect at the
    /// next [`Self::sort_owned`].
    pub fn set_layout(&mut self, grid: CellGrid<D>, border_cell: Vec<bool>) {
        debug_assert!(border_cell.is_empty() || border_cell.len() == grid.n_cells());
        self.grid = grid;
        self.border_cell = border_cell;
    }

    /// Removes the owned particles for which `destination(i)` names another subdomain and
    /// returns them per destination (`targets` of them, indexed as `destination` returns);
    /// the halo is dropped.
    pub fn take_leavers(
        &mut self,
        targets: usize,
        destination: impl Fn(usize) -> Option<usize> + Sync,
    ) -> Vec<Particles<D>> {
        self.particles.truncate(self.n_owned);
        let mut out: Vec<Particles<D>> = (0..targets).map(|_| Particles::default()).collect();
        let n = self.n_owned;
        let leaving: Vec<(usize, usize)> =
            self.on_pool(|| (0..n).into_par_iter().filter_map(|i| destination(i).map(|t| (i, t))).collect());
        for &(i, t) in &leaving {
            out[t].push(self.particles.get(i));
        }
        // remove from the back so indices stay valid
        for &(i, _) in leaving.iter().rev() {
            self.particles.swap_remove(i);
        }
        self.n_owned = self.particles.len();
        self.n_interior = self.n_owned;
        out
    }

    /// Appends particles that migrated in; they become owned at the next sort.
    pub fn append_owned(&mut self, arrivals: &Particles<D>) {
        self.particles.truncate(self.n_owned);
        self.particles.extend_from(arrivals, 0..arrivals.len());
        self.n_owned = self.particles.len();
        self.n_interior = self.n_owned;
    }

    /// Sorts the owned particles by (border?, cell, id) and drops the halo. After it,
    /// owned interior particles are `0..n_interior()` and border ones `n_interior()..n_owned()`.
    pub fn sort_owned(&mut self) {
        self.on_own_pool(Self::sort_owned_here);
    }

    /// [`Self::sort_owned`] on the current pool: the keys, the runs' order by id and the
    /// fields' permutation in parallel, the counting sort's passes on this thread.
    fn sort_owned_here(&mut self) {
        // one worker: the fused serial passes (the permutation moves every field in one walk)
        let parallel = self.parallel && rayon::current_num_threads() > 1;
        self.particles.truncate(self.n_owned);
        let n_cells = self.grid.n_cells();
        self.cell_of.clear();
        let grid = &self.grid;
        self.cell_of.par_extend(self.particles.pos.par_iter().map(|&x| grid.cell_of(x) as u32));
        let border = &self.border_cell;
        let class = |c: u32| -> u32 { u32::from(!border.is_empty() && border[c as usize]) };
        self.keys.clear();
        self.keys.par_extend(self.cell_of.par_iter().map(|&c| class(c) * n_cells as u32 + c));
        self.order.clear();
        self.order.resize(self.n_owned, 0);
        if parallel {
            counting_sort_par(&self.keys, 2 * n_cells, &mut self.counts, &mut self.order, 0);
        } else {
            counting_sort(&self.keys, 2 * n_cells, &mut self.counts, &mut self.order, 0);
        }
        let n_interior = self.keys.par_iter().filter(|&&k| (k as usize) < n_cells).count();
        let (cell_of, id) = (&self.cell_of, &self.particles.id);
        if parallel {
            self.order
                .par_chunk_by_mut(|&a, &b| cell_of[a as usize] == cell_of[b as usize])
                .for_each(|run| sort_run_by_id(run, id));
        } else {
            sort_runs_by_id(&mut self.order, cell_of, id);
        }
        if parallel {
            self.particles.permute_in_place_par(0, &self.order, (&mut self.done, &mut self.leaders));
        } else {
            self.particles.permute_in_place(0, &self.order, &mut self.done);
        }
        self.keys.clear();
        let (order, cell_of) = (&self.order, &self.cell_of);
        self.keys.par_extend(order.par_iter().map(|&k| cell_of[k as usize]));
        std::mem::swap(&mut self.keys, &mut self.cell_of);
        self.n_interior = n_interior;
        self.recv_maps.clear();
    }

    /// Appends the halo particles received from the neighbours, in parts (a link's message
    /// or consecutive pieces of one, each in the sender's storage order), and sorts the halo
    /// by (cell, id), which does not depend on how they are grouped. Records, per part, the
    /// storage index of each received particle ([`Self::recv_maps`]), so later field
    /// exchanges in the same order land in the right place.
    pub fn attach_halo(&mut self, parts: &[Particles<D>]) {
        self.on_own_pool(|s| s.attach_halo_here(parts));
    }

    /// [`Self::attach_halo`] on the current pool, its sort as [`Self::sort_owned_here`]'s.
    fn attach_halo_here(&mut self, parts: &[Particles<D>]) {
        let parallel = self.parallel && rayon::current_num_threads() > 1;
        let base = self.n_owned;
        self.particles.truncate(base);
        let mut offsets = Vec::with_capacity(parts.len() + 1);
        self.particles.reserve_with_slack(parts.iter().map(Particles::len).sum());
        for p in parts {
            offsets.push(self.particles.len() - base);
            self.particles.extend_from(p, 0..p.len());
        }
        offsets.push(self.particles.len() - base);
        let grid = &self.grid;
        self.keys.clear();
        self.keys.extend(self.particles.pos[base..].iter().map(|&x| grid.cell_of(x) as u32));
        self.order.clear();
        self.order.resize(self.keys.len(), 0);
        let (keys, id) = (&self.keys, &self.particles.id[base..]);
        if parallel {
            counting_sort_par(keys, grid.n_cells(), &mut self.counts, &mut self.order, 0);
            self.order
                .par_chunk_by_mut(|&a, &b| keys[a as usize] == keys[b as usize])
                .for_each(|r| sort_run_by_id(r, id));
            self.particles.permute_in_place_par(base, &self.order, (&mut self.done, &mut self.leaders));
        } else {
            counting_sort(keys, grid.n_cells(), &mut self.counts, &mut self.order, 0);
            sort_runs_by_id(&mut self.order, keys, id);
            self.particles.permute_in_place(base, &self.order, &mut self.done);
        }
        self.cell_of.truncate(base);
        self.cell_of.extend(self.order.iter().map(|&t| self.keys[t as usize]));
        // position in the sorted halo of each received particle
        for (k, &t) in self.order.iter().enumerate() {
            self.keys[t as usize] = k as u32;
        }
        let at = &self.keys;
        let base = base as u32;
        self.recv_maps =
            (0..parts.len()).map(|l| at[offsets[l]..offsets[l + 1]].iter().map(|&k| base + k).collect()).collect();
    }

    /// Per part of the last [`Self::attach_halo`], the storage indices of its particles, in
    /// the order they were sent.
    pub fn recv_maps(&self) -> &[Vec<u32>] {
        &self.recv_maps
    }

    /// The cell table, the neighbour lists of owned particles against all stored ones, and
    /// the dummy → wall links.
    pub fn build_lists(&mut self, support2: f64) {
        self.particles.shrink_slack();
        self.cells.rebuild(self.grid.n_cells(), &self.cell_of);
        self.mark_wet_cells();
        self.rebuild_blocks(support2);
        self.link_dummies();
    }

    /// Frees what only a step needs — the neighbour lists, the dummy links and the sort's
    /// scratch — once no more steps follow (the run's wrap-up: plots then render in the
    /// memory the lists held instead of above the steps' peak). [`Subdomain::build_lists`]
    /// makes them again; until then [`Subdomain::lists_released`] is true.
    pub fn release_lists(&mut self) {
        for v in [&mut self.keys, &mut self.counts, &mut self.order, &mut self.parent_index] {
            *v = Vec::new();
        }
        self.blocks = Vec::new();
        self.done = Vec::new();
        self.leaders = Vec::new();
    }

    /// True when owned particles have no neighbour lists ([`Subdomain::release_lists`]).
    pub fn lists_released(&self) -> bool {
        self.blocks.is_empty() && self.n_owned > 0
    }

    /// Sort, cell table, lists and links for a subdomain without halo.
    pub fn rebuild(&mut self, support2: f64) {
        self.sort_owned();
        self.build_lists(support2);
    }

    fn block_ranges(&self) -> (Vec<Range<usize>>, usize) {
        let bs = self.block_size;
        let mut ranges = Vec::new();
        for part in [0..self.n_interior, self.n_interior..self.n_owned] {
            let mut s = part.start;
            while s < part.end {
                let e = (s + bs).min(part.end);
                ranges.push(s..e);
                s = e;
            }
        }
        let n_int = self.n_interior.div_ceil(bs);
        (ranges, n_int)
    }

    /// [`Subdomain::wet_cell`]: cells with fluid, then every cell next to one.
    fn mark_wet_cells(&mut self) {
        let n = self.grid.n_cells();
        let (cells, kind) = (&self.cells, &self.particles.kind);
        self.has_fluid.clear();
        self.has_fluid.par_extend((0..n).into_par_iter().map(|c| cells.range(c).any(|i| kind[i].is_water())));
        let (grid, has_fluid) = (&self.grid, &self.has_fluid);
        self.wet_cell.clear();
        self.wet_cell.par_extend((0..n).into_par_iter().map(|c| {
            let mut wet = false;
            grid.for_each_adjacent(grid.coords(c), |a| wet |= has_fluid[a]);
            wet
        }));
    }

    /// Owned wall particles with no fluid within r_c (idle: no list, no work).
    pub fn n_idle_walls(&self) -> usize {
        (0..self.n_owned)
            .filter(|&i| self.particles.kind[i] == Kind::Wall && !self.wet_cell[self.cell_of[i] as usize])
            .count()
    }

    fn rebuild_blocks(&mut self, support2: f64) {
        let (ranges, n_int) = self.block_ranges();
        self.blocks.resize_with(ranges.len(), BlockNeighbours::default);
        self.n_interior_blocks = n_int;
        let (grid, cells, cell_of, pos, kind, wet) =
            (&self.grid, &self.cells, &self.cell_of, &self.particles.pos, &self.particles.kind, &self.wet_cell);
        // dummies and inlet particles: no stage reads their neighbours (prescribed); idle
        // walls: no fluid to see
        let idle = |i: usize| {
            matches!(kind[i], Kind::Dummy | Kind::Inlet) || (kind[i] == Kind::Wall && !wet[cell_of[i] as usize])
        };
        let build = |scratch: &mut RebuildScratch, (b, r): (&mut BlockNeighbours, Range<usize>)| {
            b.rebuild(r, (grid, cells, cell_of), pos, support2, idle, scratch)
        };
        if self.parallel {
            self.blocks.par_iter_mut().zip(ranges).for_each_init(RebuildScratch::default, build);
        } else {
            let mut scratch = RebuildScratch::default();
            self.blocks.iter_mut().zip(ranges).for_each(|b| build(&mut scratch, b));
        }
    }

    /// Finds, for each owned dummy, its parent wall particle among the adjacent cells
    /// (binary search by id: cells are sorted by id). The parent is at most two spacings
    /// away per axis, inside the adjacent cells, owned or in the halo. With lazy walls a
    /// dummy at the edge of the made tiles may have its parent in a tile not made yet: it
    /// links to itself and keeps p = 0 until that tile is made; no fluid reads it (any fluid
    /// within r_c of it has the parent within reach, `physics::boundary`).
    fn link_dummies(&mut self) {
        let (grid, cells, cell_of) = (&self.grid, &self.cells, &self.cell_of);
        let ps = &self.particles;
        self.parent_index.clear();
        let find = |i: usize| -> u32 {
            if ps.kind[i] != Kind::Dummy {
                return i as u32;
            }
            let want = ps.parent[i];
            let search = |c: usize| {
                let r = cells.range(c);
                ps.id[r.clone()].binary_search(&want).ok().map(|k| (r.start + k) as u32)
            };
            // the dummy's own cell first (the parent is often there), then the others; an id
            // is stored once, so the order of the search does not change what it finds
            let own = cell_of[i] as usize;
            let mut found = search(own);
            grid.for_each_adjacent(grid.coords(own), |c| {
                if found.is_none() && c != own {
                    found = search(c);
                }
            });
            found.unwrap_or(i as u32)
        };
        self.parent_index.par_extend((0..self.n_owned).into_par_iter().map(find));
    }

    /// Bytes held by this subdomain's arrays (capacity), for memory reports.
    pub fn bytes(&self) -> usize {
        self.memory().iter().map(|m| m.1).sum()
    }

    /// The bytes this subdomain's allocations hold (capacity × element size), by what they
    /// are: each particle field (owned and halo), then the structures built over them.
    pub fn memory(&self) -> Vec<(&'static str, usize)> {
        let u32s = |v: &Vec<u32>| 4 * v.capacity();
        let flags = |v: &Vec<bool>| v.capacity();
        let mut m = self.particles.field_bytes();
        m.extend([
            // the sort permutes in place: two bits per particle (done, and cycle leader)
            ("sort buffer", 8 * (self.done.capacity() + self.leaders.capacity())),
            (
                "neighbour lists",
                self.blocks.iter().map(|b| b.bytes()).sum::<usize>()
                    + self.blocks.capacity() * std::mem::size_of::<BlockNeighbours>(),
            ),
            (
                "cell table",
                self.cells.bytes()
                    + u32s(&self.cell_of)
                    + flags(&self.border_cell)
                    + flags(&self.wet_cell)
                    + flags(&self.has_fluid),
            ),
            ("sort scratch", u32s(&self.keys) + u32s(&self.counts) + u32s(&self.order)),
            ("dummy links", u32s(&self.parent_index)),
            ("halo maps", self.recv_maps.iter().map(u32s).sum::<usize>() + 24 * self.recv_maps.capacity()),
        ]);
        m
    }
}

/// At most this many pieces for [`counting_sort_par`] (its counts are pieces × keys).
const SORT_PIECES: usize = 4;

/// [`counting_sort`] with the keys in up to [`SORT_PIECES`] pieces on the current pool:
/// each piece counts its keys, one pass over (key, piece) turns the counts into the first
/// slot of each piece's keys, then each piece writes its particles' slots. The same stable
/// order.
fn counting_sort_par(keys: &[u32], n_keys: usize, counts: &mut Vec<u32>, order: &mut [u32], offset: u32) {
    let pieces = rayon::current_num_threads().min(SORT_PIECES);
    if pieces < 2 || keys.len() < 1 << 14 {
        return counting_sort(keys, n_keys, counts, order, offset);
    }
    let piece = keys.len().div_ceil(pieces);
    counts.clear();
    counts.resize(pieces * n_keys, 0);
    counts.par_chunks_mut(n_keys).zip(keys.par_chunks(piece)).for_each(|(h, ks)| {
        for &k in ks {
            h[k as usize] += 1;
        }
    });
    let mut first = 0;
    for k in 0..n_keys {
        for c in 0..pieces {
            let n = counts[c * n_keys + k];
            counts[c * n_keys + k] = first;
            first += n;
        }
    }
    let out = Slots(order.as_mut_ptr(), order.len());
    counts.par_chunks_mut(n_keys).zip(keys.par_chunks(piece)).enumerate().for_each(|(c, (h, ks))| {
        let out = &out;
        for (o, &k) in ks.iter().enumerate() {
            let slot = &mut h[k as usize];
            out.set(*slot as usize, offset + (c * piece + o) as u32);
            *slot += 1;
        }
    });
}

/// `order` as the pieces of [`counting_sort_par`] write it: each slot by one piece only.
struct Slots(*mut u32, usize);

// SAFETY: the pieces write disjoint slots (the counts give every key's slots of one piece
// to that piece alone), and the slice outlives the parallel loop that holds this.
unsafe impl Sync for Slots {}

impl Slots {
    #[inline]
    fn set(&self, slot: usize, value: u32) {
        assert!(slot < self.1, "a sort slot past the end");
        // SAFETY: in bounds (above), and no other piece writes this slot (see `Sync`).
        unsafe { *self.0.add(slot) = value };
    }
}

/// Stable counting sort: `order[k] = offset + i` for the `k`-th smallest key `keys[i]`.
fn counting_sort(keys: &[u32], n_keys: usize, counts: &mut Vec<u32>, order: &mut [u32], offset: u32) {
    counts.clear();
    counts.resize(n_keys + 1, 0);
    for &k in keys {
        counts[k as usize + 1] += 1;
    }
    for c in 1..counts.len() {
        counts[c] += counts[c - 1];
    }
    for (i, &k) in keys.iter().enumerate() {
        let slot = &mut counts[k as usize];
        order[*slot as usize] = offset + i as u32;
        *slot += 1;
    }
}

/// Insertion sort by id inside each run of equal cells (runs are short and nearly sorted).
fn sort_runs_by_id(order: &mut [u32], cell_of: &[u32], id: &[u64]) {
    let mut s = 0;
    while s < order.len() {
        let c = cell_of[order[s] as usize];
        let mut e = s + 1;
        while e < order.len() && cell_of[order[e] as usize] == c {
            e += 1;
        }
        sort_run_by_id(&mut order[s..e], id);
        s = e;
    }
}

/// Insertion sort of one run by id.
fn sort_run_by_id(run: &mut [u32], id: &[u64]) {
    for a in 1..run.len() {
        let v = run[a];
        let mut b = a;
        while b > 0 && id[run[b - 1] as usize] > id[v as usize] {
            run[b] = run[b - 1];
            b -= 1;
        }
        run[b] = v;
    }
}

impl<const D: usize> Subdomain<D> {
    /// The blocks of a stage, the dummy → wall links and the particles, borrowed apart so
    /// a stage can read the lists and write a field.
    pub fn stage_view_mut(&mut self) -> (Blocks<'_, BlockNeighbours>, &[u32], &mut Particles<D>) {
        let (interior, border) = self.blocks.split_at(self.n_interior_blocks);
        let blocks = Blocks { interior, border, n_interior: self.n_interior, n_owned: self.n_owned };
        (blocks, &self.parent_index, &mut self.particles)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::Particle;
    use crate::vector::Vector;

    #[test]
    fn the_counting_sort_in_pieces_is_the_serial_stable_sort() {
        // 50 000 keys of 300 (many equal keys in every piece), on pools of 1 to 5 threads
        let keys: Vec<u32> = (0..50_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 7) % 300).collect();
        let (mut counts, mut serial) = (Vec::new(), vec![0; keys.len()]);
        counting_sort(&keys, 300, &mut counts, &mut serial, 7);
        assert!(serial.windows(2).all(|w| (keys[w[0] as usize - 7], w[0]) < (keys[w[1] as usize - 7], w[1])));
        for threads in 1..=5 {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
            let mut pieces = vec![0; keys.len()];
            pool.install(|| counting_sort_par(&keys, 300, &mut counts, &mut pieces, 7));
            assert_eq!(pieces, serial, "{threads} threads");
        }
    }

    #[test]
    fn rebuild_sorts_by_cell_then_id_and_links_dummies() {
        let mut ps = Particles::<2>::default();
        // ids deliberately out of order; two dummies pointing at wall particles
        let raw = [
            (7, Kind::Fluid, 0.05, 0.05, 7),
            (3, Kind::Fluid, 0.06, 0.04, 3),
            (9, Kind::Wall, 0.55, 0.05, 9),
            (2, Kind::Dummy, 0.55, -0.05, 9),
            (5, Kind::Wall, 0.25, 0.35, 5),
            (4, Kind::Dummy, 0.35, 0.35, 5),
        ];
        for (id, kind, x, z, parent) in raw {
            ps.push(Particle { id, kind, pos: Vector([x, z]), vel: Vector::ZERO, rho: 0.0, p: 0.0, parent });
        }
        let grid = CellGrid::covering(Vector::ZERO, 0.2, Vector([0.0, -0.1]), Vector([1.0, 1.0]));
        let mut s = Subdomain::new(ps, grid);
        s.set_block_size(4);
        s.rebuild(0.2 * 0.2);
        let keyed: Vec<(u32, u64)> = (0..6).map(|i| (s.cell_of()[i], s.particles.id[i])).collect();
        let mut sorted = keyed.clone();
        sorted.sort();
        assert_eq!(keyed, sorted);
        for i in 0..6 {
            let j = s.parent_index()[i] as usize;
            assert_eq!(s.particles.id[j], s.particles.parent[i]);
        }
        assert_eq!(s.blocks().len(), 2);
    }
}
