//! Ranks: the slice-grid decomposition of a scene's particles, and the [`Exchange`] that
//! migrates particles and fills halos through a [`Comm`] (in-process ranks or MPI).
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
use eisph_physics::solver::{Exchange, Field};
use eisph_physics::subdomain::Subdomain;
use eisph_physics::{Kind, Vector};
use eisph_runtime::{Comm, Tag};

const MIGRATE: Tag = 1;
const HALO: Tag = 2;

fn tag(field: Field) -> Tag {
    match field {
        Field::DensityAndVelocity => 3,
        Field::Pressure => 4,
    }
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

/// Work of a particle of each kind relative to a fluid particle, for the initial split: a
/// fluid particle makes three neighbour passes a step (density + predict, source + sweep,
/// correction), a wall particle about two and a half, a dummy none (its ⟨ρ⟩ is ρ0 and its
/// pressure its wall particle's). The measured-time balancer refines this.
pub fn work_weight(kind: Kind) -> f64 {
    match kind {
        Kind::Fluid => 1.0,
        Kind::Wall => 0.8,
        Kind::Dummy => 0.05,
    }
}

/// The slice grid of `split` over the global cell grid, balanced by estimated work.
pub fn decompose<const D: usize>(
    particles: &Particles<D>,
    global: &CellGrid<D>,
    split: Split,
) -> Result<SliceGrid<D>, DecompositionError> {
    let dims = global.dims();
    let mut count = vec![0.0; global.n_cells()];
    for (&x, &k) in particles.pos.iter().zip(&particles.kind) {
        count[global.cell_of(x)] += work_weight(k);
    }
    SliceGrid::balanced(dims, split.columns, split.pieces, |c| count[global.linear(c)])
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
}

impl<'c, C: Comm + ?Sized, const D: usize> Decomposed<'c, C, D> {
    pub fn new(comm: &'c mut C, slices: SliceGrid<D>, global: CellGrid<D>) -> Self {
        let plan = slices.plan(comm.rank());
        Self { comm, slices, plan, global, send: Vec::new(), recv: Vec::new() }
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

    fn expected(&self, tag: Tag) -> Vec<(usize, Tag)> {
        self.plan.links.iter().map(|l| (l.rank, tag)).collect()
    }

    fn migrate(&mut self, sub: &mut Subdomain<D>) -> Result<(), String> {
        let (global, slices, plan) = (&self.global, &self.slices, &self.plan);
        let rank = self.comm.rank();
        let n = sub.n_owned();
        let ps = &sub.particles;
        let mut lost = None;
        let dest: Vec<Option<usize>> = (0..n)
            .map(|i| {
                let g = global.local_coords(ps.pos[i]);
                if plan.owned.contains(g) {
                    return None;
                }
                let owner = slices.owner(g);
                let link = plan.link_to(owner);
                if link.is_none() && owner != rank && lost.is_none() {
                    lost = Some((ps.id[i], owner));
                }
                link
            })
            .collect();
        if let Some((id, owner)) = lost {
            return Err(format!(
                "particle {id} moved to subdomain {owner}, which is not a neighbour of {rank}: it crossed more than one cell in a step"
            ));
        }
        let leavers = sub.take_leavers(plan.links.len(), |i| dest[i]);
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
        let got = self.comm.exchange(outgoing, &self.expected(MIGRATE)).map_err(|e| e.to_string())?;
        let mut arrivals = Particles::default();
        for bytes in &got {
            arrivals.unpack_append(bytes).map_err(|e| e.to_string())?;
        }
        sub.append_owned(&arrivals);
        Ok(())
    }

    fn rebuild_halo(&mut self, sub: &mut Subdomain<D>) -> Result<(), String> {
        let hb = self.plan.halo_box;
        let grid = sub.grid().clone();
        let n_interior = sub.n_interior();
        self.send = self.plan.links.iter().map(|_| Vec::new()).collect();
        for i in n_interior..sub.n_owned() {
            let c = grid.coords(sub.cell_of()[i] as usize);
            let mut g = [0usize; D];
            for k in 0..D {
                g[k] = c[k] + hb.lo[k];
            }
            for (l, link) in self.plan.links.iter().enumerate() {
                if link.send.contains(g) {
                    self.send[l].push((i - n_interior) as u32);
                }
            }
        }
        let outgoing = self
            .plan
            .links
            .iter()
            .zip(&self.send)
            .map(|(l, list)| {
                let absolute: Vec<u32> = list.iter().map(|&k| k + n_interior as u32).collect();
                let mut bytes = Vec::with_capacity(list.len() * Particles::<D>::PACKED_SIZE);
                sub.particles.pack(&absolute, &mut bytes);
                (l.rank, HALO, bytes)
            })
            .collect();
        let got = self.comm.exchange(outgoing, &self.expected(HALO)).map_err(|e| e.to_string())?;
        let mut parts = Vec::with_capacity(got.len());
        for bytes in &got {
            let mut p = Particles::default();
            p.unpack_append(bytes).map_err(|e| e.to_string())?;
            parts.push(p);
        }
        sub.attach_halo(&parts);
        let base = sub.n_owned() as u32;
        self.recv = sub.recv_maps().iter().map(|m| m.iter().map(|&k| k - base).collect()).collect();
        Ok(())
    }

    /// Sends `pack(list)` to each neighbour and hands each reply to `unpack(bytes, map)`.
    fn exchange_with(
        &mut self,
        field: Field,
        pack: impl Fn(&[u32], &mut Vec<u8>),
        mut unpack: impl FnMut(&[u8], &[u32]) -> Result<(), PackError>,
    ) -> Result<(), String> {
        let t = tag(field);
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
        let got = self.comm.exchange(outgoing, &self.expected(t)).map_err(|e| e.to_string())?;
        for (bytes, map) in got.iter().zip(&self.recv) {
            unpack(bytes, map).map_err(|e| format!("{} halo: {e}", field.name()))?;
        }
        Ok(())
    }
}

impl<C: Comm + ?Sized, const D: usize> Exchange<D> for Decomposed<'_, C, D> {
    fn has_halo(&self) -> bool {
        !self.plan.links.is_empty()
    }

    fn redistribute(&mut self, sub: &mut Subdomain<D>) -> Result<(), String> {
        if !self.has_halo() {
            sub.sort_owned();
            return Ok(());
        }
        self.migrate(sub)?;
        sub.sort_owned();
        self.rebuild_halo(sub)
    }

    fn exchange_f64(&mut self, field: Field, border: &[f64], halo: &mut [f64]) -> Result<(), String> {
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
    ) -> Result<(), String> {
        self.exchange_with(
            Field::DensityAndVelocity,
            |list, out| {
                pack_values(rho_border, list, out);
                pack_values(vel_border, list, out);
            },
            |bytes, map| {
                let split = (map.len() * f64::SIZE).min(bytes.len());
                unpack_values(&bytes[..split], rho_halo, map)?;
                unpack_values(&bytes[split..], vel_halo, map)
            },
        )
    }

    fn max(&mut self, values: &mut [f64]) -> Result<(), String> {
        self.comm.max(values).map_err(|e| e.to_string())
    }

    fn sum(&mut self, values: &mut [f64]) -> Result<(), String> {
        self.comm.sum(values).map_err(|e| e.to_string())
    }

    fn sum_i128(&mut self, values: &mut [i128]) -> Result<(), String> {
        if self.comm.size() == 1 {
            return Ok(());
        }
        let mine: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let decode = |b: &[u8]| -> Vec<i128> {
            b.chunks_exact(16).map(|c| i128::from_le_bytes(c.try_into().unwrap_or([0; 16]))).collect()
        };
        let total = match self.comm.gather(mine).map_err(|e| e.to_string())? {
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
        let back = decode(&self.comm.broadcast(total).map_err(|e| e.to_string())?);
        if back.len() != values.len() {
            return Err("integer reduction of mismatched lengths".into());
        }
        values.copy_from_slice(&back);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_splits() {
        assert_eq!(Split::for_ranks(4, 2), Split { columns: 4, pieces: 1 });
        assert_eq!(Split::for_ranks(4, 3), Split { columns: 2, pieces: 2 });
        assert_eq!(Split::for_ranks(6, 3), Split { columns: 3, pieces: 2 });
        assert_eq!(Split::for_ranks(3, 3), Split { columns: 3, pieces: 1 });
    }
}
