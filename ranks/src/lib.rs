//! The rank layer: the slice-grid decomposition of a scene's particles over the ranks, and
//! the [`Exchange`] that migrates particles, rebuilds halos and exchanges fields through a
//! [`Comm`] (in-process ranks or MPI). It joins the runtime (bytes between ranks), the
//! physics (particles, subdomains, the fields stages exchange) and the decomposition (who
//! owns which cells), and knows no SPH formula.
//!
//! Per step (DESIGN §4): after the correction, owned particles that left the owned cells
//! migrate to the neighbour that owns their new cell; then each rank sorts its owned
//! particles and sends every neighbour the particles of the cells in that neighbour's halo;
//! during the step only the fields later stages read cross the boundary (ρ and u* after
//! the density + predict pass, p after each sweep). Send lists are in the sender's storage order,
//! which is (cell, id) order; the receiver keeps, per neighbour, where each received
//! particle went, so field messages carry bare values.

use eisph_decomposition::{DecompositionError, HaloPlan, SliceGrid};
use eisph_physics::neighbours::CellGrid;
use eisph_physics::particles::{Codec, PackError, Particles, pack_values, unpack_values};
use eisph_physics::subdomain::Subdomain;
use eisph_physics::{Exchange, ExchangeError, Field, Kind, Vector};
use eisph_runtime::{Comm, CommError, Tag};
use rayon::prelude::*;

/// Tags of the messages that are not halo fields (those have theirs in
/// [`eisph_physics::exchange::FIELDS`]).
const MIGRATE: Tag = 1;
const HALO: Tag = 2;
/// Border particles per chunk of the halo's selection, packing and unpacking on the rank's
/// workers (the result is that of one pass: chunks are joined in order).
const HALO_CHUNK: usize = 1024;
/// Particles handed over when the faces of the slice grid move ([`Decomposed::resplit`]).
const RESPLIT: Tag = 9;

/// The exchange error of a communication failure.
fn comm_error(e: CommError) -> ExchangeError {
    match e {
        CommError::Disconnected { peer, .. } => ExchangeError::Disconnected { peer },
        e @ CommError::Protocol { .. } => ExchangeError::Protocol(e.to_string()),
        e @ CommError::Other { .. } => ExchangeError::Comm(e.to_string()),
    }
}

/// The exchange error of a message that does not decode.
fn bad(field: &'static str) -> impl Fn(PackError) -> ExchangeError {
    move |e| ExchangeError::BadMessage { field, detail: e.to_string() }
}

/// How the ranks split the plan: `columns` in x, `pieces` per column in y (3-D).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Split {
    pub columns: usize,
    pub pieces: usize,
}

impl Split {
    /// The default split of `ranks`: x only in 2-D; in 3-D the most square factorisation
    /// with at least as many columns as pieces.
    pub fn for_ranks(ranks: usize, dim: usize) -> Self {
        if dim == 2 {
            return Self { columns: ranks, pieces: 1 };
        }
        let mut pieces = (ranks as f64).sqrt().floor() as usize;
        while pieces > 1 && ranks % pieces != 0 {
            pieces -= 1;
        }
        Self { columns: ranks / pieces.max(1), pieces: pieces.max(1) }
    }

    pub fn ranks(&self) -> usize {
        self.columns * self.pieces
    }
}

/// Work of a particle in a step, relative to a fluid particle in the bulk, for the initial
/// split. Two parts: the stages proper (a fluid particle makes three neighbour passes:
/// density + predict, source + sweep, correction; a wall particle a lighter density pass
/// and the sweep; a dummy takes its wall particle's pressure), and building its neighbour
/// list, which scans every particle of the adjacent cells, so costs in proportion to how
/// full they are (`fill`: candidates over those of a full neighbourhood; dummies get no
/// list). The shares were measured in traces of dam_break_3d at 300 k particles (README,
/// "Ranks and threads"); the measured-time balancer refines the split from there.
///
/// A wall particle with no fluid within r_c is idle (no list, no stage works on it,
/// `physics::subdomain`): it weighs what a dummy does, so the slice grid is spent where the
/// water is, not on dry walls (DESIGN §7).
pub fn work_weight(kind: Kind, fill: f64, idle: bool) -> f64 {
    const LISTS: f64 = 0.5;
    match kind {
        Kind::Fluid => 0.5 + LISTS * fill,
        Kind::Wall if idle => 0.01,
        Kind::Wall => 0.28 + LISTS * fill,
        // inlet particles are prescribed: no list, no stage work
        Kind::Dummy | Kind::Inlet => 0.01,
    }
}

/// The modelled work of a subdomain's step (balance policy `cost_model`): [`work_weight`]
/// of each owned particle, its list part in proportion to the neighbours it has over
/// `full` (the neighbours of a particle in the bulk). It depends on positions only, not on
/// clocks, so it is the same on every run, backend and thread count.
pub fn modelled_cost<const D: usize>(sub: &Subdomain<D>, full: f64) -> f64 {
    let kind = &sub.particles.kind;
    sub.blocks()
        .iter()
        .flat_map(|b| b.range().map(move |i| (i, b.count(i - b.range().start))))
        .map(|(i, n)| work_weight(kind[i], n as f64 / full.max(1.0), n == 0))
        .sum()
}

/// The slice grid of `split` over the global cell grid, balanced by [`estimated_work`].
pub fn decompose<const D: usize>(
    particles: &Particles<D>,
    global: &CellGrid<D>,
    split: Split,
) -> Result<SliceGrid<D>, DecompositionError> {
    let work = estimated_work(particles, global);
    SliceGrid::balanced(global.dims(), split.columns, split.pieces, |c| work[global.linear(c)])
}

/// The [`work_weight`] of each cell of `global`: the sum over its particles, whose list
/// fill is the particle count of the cell's neighbourhood over the fullest one's.
pub fn estimated_work<const D: usize>(particles: &Particles<D>, global: &CellGrid<D>) -> Vec<f64> {
    let n_cells = global.n_cells();
    let cells: Vec<usize> = particles.pos.iter().map(|&x| global.cell_of(x)).collect();
    let mut count = vec![0usize; n_cells];
    let mut fluid = vec![false; n_cells];
    for (&c, &k) in cells.iter().zip(&particles.kind) {
        count[c] += 1;
        fluid[c] |= k == Kind::Fluid;
    }
    // cells with fluid in or next to them: their wall particles are not idle
    let wet: Vec<bool> = (0..n_cells)
        .map(|c| {
            let mut w = false;
            global.for_each_adjacent(global.coords(c), |a| w |= fluid[a]);
            w
        })
        .collect();
    let candidates: Vec<usize> = (0..n_cells)
        .map(|c| {
            let mut n = 0;
            global.for_each_adjacent(global.coords(c), |a| n += count[a]);
            n
        })
        .collect();
    let full = candidates.iter().copied().max().unwrap_or(1).max(1) as f64;
    let mut work = vec![0.0; n_cells];
    for (&c, &k) in cells.iter().zip(&particles.kind) {
        work[c] += work_weight(k, candidates[c] as f64 / full, !wet[c]);
    }
    work
}

/// The cell box subdomain `rank` keeps, as a physics cell grid, and its border mask.
pub fn layout<const D: usize>(global: &CellGrid<D>, plan: &HaloPlan<D>) -> (CellGrid<D>, Vec<bool>) {
    let hb = plan.halo_box;
    let mut lo = [0i64; D];
    let mut dims = [0usize; D];
    for k in 0..D {
        lo[k] = global.lo()[k] + hb.lo[k] as i64;
        dims[k] = hb.hi[k] - hb.lo[k];
    }
    let grid = CellGrid::from_box(global.origin(), global.edge(), lo, dims);
    let border = (0..grid.n_cells())
        .map(|l| {
            let c = grid.coords(l);
            let mut g = [0usize; D];
            for k in 0..D {
                g[k] = c[k] + hb.lo[k];
            }
            plan.owned.contains(g) && plan.is_border(g)
        })
        .collect();
    (grid, border)
}

/// The particles of `all` that subdomain `rank` owns.
pub fn owned_part<const D: usize>(
    all: &Particles<D>,
    global: &CellGrid<D>,
    slices: &SliceGrid<D>,
    rank: usize,
) -> Particles<D> {
    let mut mine = Particles::default();
    for i in 0..all.len() {
        if slices.owner(global.local_coords(all.pos[i])) == rank {
            mine.push(all.get(i));
        }
    }
    mine
}

/// What a rank's migrations ([`Exchange::redistribute`]) moved and waited for, since its
/// [`Decomposed`] was built. Handovers of a rebalance ([`Decomposed::resplit`]) are not
/// migrations and are not counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MigrationTally {
    /// Owned particles handed to neighbours, and received from them.
    pub sent: u64,
    pub received: u64,
    /// Nanoseconds the redistributions (migration and halo rebuild) were blocked receiving:
    /// the part of the communicator's wait time ([`eisph_runtime::CommStats::wait_ns`])
    /// spent in them.
    pub wait_ns: u64,
}

/// One rank's link to the others.
pub struct Decomposed<'c, C: Comm + ?Sized, const D: usize> {
    comm: &'c mut C,
    slices: SliceGrid<D>,
    plan: HaloPlan<D>,
    global: CellGrid<D>,
    /// Per link: owned particles sent, as offsets from `n_interior` (they are border).
    send: Vec<Vec<u32>>,
    /// Per link: where the received particles went, as offsets from `n_owned`.
    recv: Vec<Vec<u32>>,
    tally: MigrationTally,
}

impl<'c, C: Comm + ?Sized, const D: usize> Decomposed<'c, C, D> {
    pub fn new(comm: &'c mut C, slices: SliceGrid<D>, global: CellGrid<D>) -> Self {
        let plan = slices.plan(comm.rank());
        Self { comm, slices, plan, global, send: Vec::new(), recv: Vec::new(), tally: MigrationTally::default() }
    }

    /// The migrations so far.
    pub fn tally(&self) -> MigrationTally {
        self.tally
    }

    /// Bytes held by the per-link send and receive lists of the halo (capacity).
    pub fn bytes(&self) -> usize {
        let lists = |v: &Vec<Vec<u32>>| v.iter().map(|l| 4 * l.capacity()).sum::<usize>() + 24 * v.capacity();
        lists(&self.send) + lists(&self.recv)
    }

    pub fn comm(&mut self) -> &mut C {
        self.comm
    }

    pub fn plan(&self) -> &HaloPlan<D> {
        &self.plan
    }

    pub fn slices(&self) -> &SliceGrid<D> {
        &self.slices
    }

    /// The global cell grid the slice grid cuts.
    pub fn global(&self) -> &CellGrid<D> {
        &self.global
    }

    /// Moves to the slice grid `slices`: every owned particle whose cell another rank now
    /// owns goes to it (any rank, not only a neighbour: a rebalance may change who the
    /// neighbours are, so every pair of ranks exchanges one message, empty if nothing
    /// moves), and `sub` takes the new owned box as its layout. The halo is dropped; the
    /// next [`Exchange::redistribute`] sorts the owned particles and rebuilds it.
    pub fn resplit(&mut self, sub: &mut Subdomain<D>, slices: SliceGrid<D>) -> Result<(), ExchangeError> {
        let rank = self.comm.rank();
        let size = self.comm.size();
        let global = &self.global;
        let ps = &sub.particles;
        let dest: Vec<usize> = (0..sub.n_owned()).map(|i| slices.owner(global.local_coords(ps.pos[i]))).collect();
        // leavers by destination rank (index `size` would be this rank: none go there)
        let leavers = sub.take_leavers(size, |i| (dest[i] != rank).then_some(dest[i]));
        let outgoing = (0..size)
            .filter(|&r| r != rank)
            .map(|r| {
                let p = &leavers[r];
                let mut bytes = Vec::with_capacity(p.len() * Particles::<D>::PACKED_SIZE);
                p.pack(&(0..p.len() as u32).collect::<Vec<_>>(), &mut bytes);
                (r, RESPLIT, bytes)
            })
            .collect();
        let expected: Vec<(usize, Tag)> = (0..size).filter(|&r| r != rank).map(|r| (r, RESPLIT)).collect();
        let got = self.comm.exchange(outgoing, &expected).map_err(comm_error)?;
        let mut arrivals = Particles::default();
        for bytes in &got {
            arrivals.unpack_append(bytes).map_err(bad("rebalance"))?;
        }
        sub.append_owned(&arrivals);
        self.plan = slices.plan(rank);
        self.slices = slices;
        let (grid, border) = layout(&self.global, &self.plan);
        sub.set_layout(grid, border);
        self.send.clear();
        self.recv.clear();
        Ok(())
    }

    fn expected(&self, tag: Tag) -> Vec<(usize, Tag)> {
        self.plan.links.iter().map(|l| (l.rank, tag)).collect()
    }

    fn migrate(&mut self, sub: &mut Subdomain<D>) -> Result<(), ExchangeError> {
        let (global, slices, plan) = (&self.global, &self.slices, &self.plan);
        let rank = self.comm.rank();
        let n = sub.n_owned();
        let ps = &sub.particles;
        // the link each leaver goes through, or the owner no link reaches (the first such
        // particle in storage order is the error's)
        let route = |i: usize| -> Result<Option<usize>, usize> {
            let g = global.local_coords(ps.pos[i]);
            if plan.owned.contains(g) {
                return Ok(None);
            }
            let owner = slices.owner(g);
            match plan.link_to(owner) {
                None if owner != rank => Err(owner),
                link => Ok(link),
            }
        };
        let routes: Vec<Result<Option<usize>, usize>> = sub.on_pool(|| (0..n).into_par_iter().map(route).collect());
        if let Some(i) = sub.on_pool(|| routes.par_iter().position_first(Result::is_err))
            && let Err(owner) = routes[i]
        {
            return Err(ExchangeError::Lost { id: ps.id[i], owner, rank });
        }
        let leavers = sub.take_leavers(plan.links.len(), |i| routes[i].ok().flatten());
        self.tally.sent += leavers.iter().map(|p| p.len() as u64).sum::<u64>();
        let outgoing = plan
            .links
            .iter()
            .zip(&leavers)
            .map(|(l, p)| {
                let mut bytes = Vec::with_capacity(p.len() * Particles::<D>::PACKED_SIZE);
                p.pack(&(0..p.len() as u32).collect::<Vec<_>>(), &mut bytes);
                (l.rank, MIGRATE, bytes)
            })
            .collect();
        let got = self.comm.exchange(outgoing, &self.expected(MIGRATE)).map_err(comm_error)?;
        let mut arrivals = Particles::default();
        for bytes in &got {
            arrivals.unpack_append(bytes).map_err(bad("migration"))?;
        }
        self.tally.received += arrivals.len() as u64;
        sub.append_owned(&arrivals);
        Ok(())
    }

    fn rebuild_halo(&mut self, sub: &mut Subdomain<D>) -> Result<(), ExchangeError> {
        let (links, hb) = (&self.plan.links, self.plan.halo_box);
        let (n_interior, n_owned) = (sub.n_interior(), sub.n_owned());
        // per link, the border particles in its send box in storage order (offsets from
        // n_interior): chunks of the border on the rank's workers, joined in chunk order
        let (grid, border_cells) = (sub.grid(), &sub.cell_of()[n_interior..n_owned]);
        let select = |(c, cells): (usize, &[u32])| -> Vec<Vec<u32>> {
            let mut lists = vec![Vec::new(); links.len()];
            for (k, &cell) in cells.iter().enumerate() {
                let at = grid.coords(cell as usize);
                let g: [usize; D] = std::array::from_fn(|a| at[a] + hb.lo[a]);
                for (l, link) in links.iter().enumerate() {
                    if link.send.contains(g) {
                        lists[l].push((c * HALO_CHUNK + k) as u32);
                    }
                }
            }
            lists
        };
        let pieces: Vec<Vec<Vec<u32>>> =
            sub.on_pool(|| border_cells.par_chunks(HALO_CHUNK).enumerate().map(select).collect());
        self.send = (0..links.len()).map(|l| pieces.iter().flat_map(|p| p[l].iter().copied()).collect()).collect();
        // each link's message packed in chunks on the workers, then joined
        let ps = &sub.particles;
        let pack = |list: &[u32]| -> Vec<u8> {
            let absolute: Vec<u32> = list.iter().map(|&k| k + n_interior as u32).collect();
            let mut bytes = Vec::with_capacity(list.len() * Particles::<D>::PACKED_SIZE);
            ps.pack(&absolute, &mut bytes);
            bytes
        };
        let packed: Vec<Vec<Vec<u8>>> =
            sub.on_pool(|| self.send.par_iter().map(|list| list.par_chunks(HALO_CHUNK).map(pack).collect()).collect());
        let outgoing = links.iter().zip(packed).map(|(l, chunks)| (l.rank, HALO, chunks.concat())).collect();
        let got = self.comm.exchange(outgoing, &self.expected(HALO)).map_err(comm_error)?;
        // and each message unpacked in chunks (the first message that does not decode, in
        // link order, is the error, as in one pass)
        let chunk_bytes = HALO_CHUNK * Particles::<D>::PACKED_SIZE;
        let unpack = |bytes: &[u8]| -> Result<Particles<D>, PackError> {
            let mut p = Particles::default();
            p.unpack_append(bytes).map(|_| p)
        };
        let unpacked: Vec<Vec<Result<Particles<D>, PackError>>> =
            sub.on_pool(|| got.par_iter().map(|bytes| bytes.par_chunks(chunk_bytes).map(unpack).collect()).collect());
        // the chunks are the halo's parts as they are (its sort does not depend on how the
        // received particles are grouped); a link's map is its chunks' maps in order
        let (mut parts, mut per_link) = (Vec::new(), Vec::with_capacity(got.len()));
        for (bytes, chunks) in got.iter().zip(unpacked) {
            if bytes.len() % Particles::<D>::PACKED_SIZE != 0 {
                // the whole message's length in the error, as one pass reports it
                unpack(bytes).map_err(bad("halo particles"))?;
            }
            per_link.push(chunks.len());
            for c in chunks {
                parts.push(c.map_err(bad("halo particles"))?);
            }
        }
        sub.attach_halo(&parts);
        let base = sub.n_owned() as u32;
        let mut maps = sub.recv_maps().iter();
        self.recv = per_link.iter().map(|&n| maps.by_ref().take(n).flatten().map(|&k| k - base).collect()).collect();
        Ok(())
    }

    /// ⟨ρ⟩ and a second field of the border in one message per neighbour (ρ's values
    /// first), into the halo's.
    fn exchange_density_and<T: Codec>(
        &mut self,
        field: Field,
        (rho_border, other_border): (&[f64], &[T]),
        (rho_halo, other_halo): (&mut [f64], &mut [T]),
    ) -> Result<(), ExchangeError> {
        self.exchange_with(
            field,
            |list, out| {
                pack_values(rho_border, list, out);
                pack_values(other_border, list, out);
            },
            |bytes, map| {
                let split = (map.len() * f64::SIZE).min(bytes.len());
                unpack_values(&bytes[..split], rho_halo, map)?;
                unpack_values(&bytes[split..], other_halo, map)
            },
        )
    }

    /// Sends `pack(list)` to each neighbour and hands each reply to `unpack(bytes, map)`.
    fn exchange_with(
        &mut self,
        field: Field,
        pack: impl Fn(&[u32], &mut Vec<u8>),
        mut unpack: impl FnMut(&[u8], &[u32]) -> Result<(), PackError>,
    ) -> Result<(), ExchangeError> {
        let t = field.tag();
        let outgoing = self
            .plan
            .links
            .iter()
            .zip(&self.send)
            .map(|(l, list)| {
                let mut bytes = Vec::new();
                pack(list, &mut bytes);
                (l.rank, t, bytes)
            })
            .collect();
        let got = self.comm.exchange(outgoing, &self.expected(t)).map_err(comm_error)?;
        for (bytes, map) in got.iter().zip(&self.recv) {
            unpack(bytes, map).map_err(bad(field.name()))?;
        }
        Ok(())
    }
}

impl<C: Comm + ?Sized, const D: usize> Exchange<D> for Decomposed<'_, C, D> {
    fn has_halo(&self) -> bool {
        !self.plan.links.is_empty()
    }

    fn owns(&self, x: Vector<D>) -> bool {
        self.plan.owned.contains(self.global.local_coords(x))
    }

    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), ExchangeError> {
        if !self.has_halo() {
            sub.sort_owned();
            return Ok(());
        }
        let waited = self.comm.stats().wait_ns;
        self.migrate(sub)?;
        sub.sort_owned();
        let halo = self.rebuild_halo(sub);
        self.tally.wait_ns += self.comm.stats().wait_ns.saturating_sub(waited);
        halo
    }

    fn exchange_f64(&mut self, field: Field, border: &[f64], halo: &mut [f64]) -> Result<(), ExchangeError> {
        self.exchange_with(
            field,
            |list, out| pack_values(border, list, out),
            |bytes, map| unpack_values(bytes, halo, map),
        )
    }

    fn exchange_density_velocity(
        &mut self,
        rho_border: &[f64],
        vel_border: &[Vector<D>],
        rho_halo: &mut [f64],
        vel_halo: &mut [Vector<D>],
    ) -> Result<(), ExchangeError> {
        self.exchange_density_and(Field::DensityAndVelocity, (rho_border, vel_border), (rho_halo, vel_halo))
    }

    fn exchange_density_pressure(
        &mut self,
        rho_border: &[f64],
        p_border: &[f64],
        rho_halo: &mut [f64],
        p_halo: &mut [f64],
    ) -> Result<(), ExchangeError> {
        self.exchange_density_and(Field::DensityAndPressure, (rho_border, p_border), (rho_halo, p_halo))
    }

    fn max(&mut self, values: &mut [f64]) -> Result<(), ExchangeError> {
        self.comm.max(values).map_err(comm_error)
    }

    fn sum(&mut self, values: &mut [f64]) -> Result<(), ExchangeError> {
        self.comm.sum(values).map_err(comm_error)
    }

    fn sum_i128(&mut self, values: &mut [i128]) -> Result<(), ExchangeError> {
        if self.comm.size() == 1 {
            return Ok(());
        }
        let mine: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let decode = |b: &[u8]| -> Vec<i128> {
            b.chunks_exact(16).map(|c| i128::from_le_bytes(c.try_into().unwrap_or([0; 16]))).collect()
        };
        let total = match self.comm.gather(mine).map_err(comm_error)? {
            Some(parts) => {
                let mut acc = vec![0i128; values.len()];
                for part in &parts {
                    for (a, v) in acc.iter_mut().zip(decode(part)) {
                        *a = a.wrapping_add(v);
                    }
                }
                acc.iter().flat_map(|v| v.to_le_bytes()).collect()
            }
            None => Vec::new(),
        };
        let back = decode(&self.comm.broadcast(total).map_err(comm_error)?);
        if back.len() != values.len() {
            return Err(ExchangeError::Protocol("integer reduction of mismatched lengths".into()));
        }
        values.copy_from_slice(&back);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use eisph_physics::Particle;

    /// A 2-D tank floor 12 cells long (one wall row, one dummy row per cell) under fluid in
    /// its first 4 cells, 2 cells deep; cells of edge 1, 4 particles per cell row.
    fn wet_and_dry_floor() -> Particles<2> {
        let mut ps = Particles::default();
        let mut add = |kind: Kind, x: f64, y: f64| {
            let id = ps.len() as u64;
            ps.push(Particle { id, kind, pos: Vector([x, y]), vel: Vector::ZERO, rho: 1000.0, p: 0.0, parent: id });
        };
        for i in 0..48 {
            let x = 0.125 + 0.25 * i as f64;
            add(Kind::Dummy, x, 0.25);
            add(Kind::Wall, x, 0.75);
            if x < 4.0 {
                for j in 0..8 {
                    add(Kind::Fluid, x, 1.125 + 0.25 * j as f64);
                }
            }
        }
        ps
    }

    #[test]
    fn wet_cells_weigh_more_than_dry_ones_and_the_split_halves_the_work() {
        let ps = wet_and_dry_floor();
        let global = CellGrid::from_box(Vector::ZERO, 1.0, [0, 0], [12, 3]);
        let work = estimated_work(&ps, &global);
        let floor = |x: usize| work[global.linear([x, 0])];
        // same particles in every floor cell: the one under the water scans more candidates
        assert!(floor(2) > floor(8), "wet {} dry {}", floor(2), floor(8));
        assert_eq!(floor(8), floor(9), "dry cells alike");
        assert!(work_weight(Kind::Dummy, 1.0, false) < work_weight(Kind::Wall, 0.0, false));
        assert!(work_weight(Kind::Wall, 1.0, false) < work_weight(Kind::Fluid, 1.0, false));
        // a dry wall cell is idle: it weighs what its dummies do
        assert!(floor(8) < 0.1 * floor(2), "idle {} wet {}", floor(8), floor(2));
        assert_eq!(work_weight(Kind::Wall, 1.0, true), work_weight(Kind::Dummy, 1.0, false));
        let slices = decompose(&ps, &global, Split { columns: 2, pieces: 1 }).unwrap();
        let share = |rank: usize| -> f64 {
            (0..global.n_cells()).filter(|&l| slices.owner(global.coords(l)) == rank).map(|l| work[l]).sum()
        };
        let (a, b) = (share(0), share(1));
        let layer = (0..3).map(|y| work[global.linear([3, y])]).sum::<f64>();
        assert!((a - b).abs() <= layer, "work {a} and {b} differ by more than the heaviest layer {layer}");
        // the wet rank holds fewer particles than the dry one
        let n = |rank: usize| ps.pos.iter().filter(|&&x| slices.owner(global.local_coords(x)) == rank).count();
        assert!(n(0) < n(1), "{} {}", n(0), n(1));
    }

    #[test]
    fn default_splits() {
        assert_eq!(Split::for_ranks(4, 2), Split { columns: 4, pieces: 1 });
        assert_eq!(Split::for_ranks(4, 3), Split { columns: 2, pieces: 2 });
        assert_eq!(Split::for_ranks(6, 3), Split { columns: 3, pieces: 2 });
        assert_eq!(Split::for_ranks(3, 3), Split { columns: 3, pieces: 1 });
    }
}
