//! Open boundaries: inlets that create water from a record of the water level η(t) and the
//! depth-averaged velocity u(t) — what a wide-area shallow-water model hands over at its
//! offshore gauge — or from an analytic solitary wave or bore, and sinks that remove it.
//!
//! **Buffer.** Behind the inlet plane lies a buffer of L ≥ r_c/dx columns of
//! [`Kind::Inlet`] particles on the lattice of the plane: (column m, transverse slot j,
//! level k). Their state is prescribed: velocity u(t) along the inflow direction, density
//! ρ0 and the hydrostatic pressure ρ0 g (η(t) − z), so the fluid beside the plane sees a
//! full kernel support of water moving as the record says. With s(t) = ∫ u dt (the
//! distance the buffer has moved; midpoint rule per step), column m sits at
//! ξ_m = s − (m + ½) dx from the plane (ξ < 0: behind it) and
//!
//! ```text
//! column m is buffer    while  entered ≤ m < made,
//!        it enters       when  s > (m + ½) dx        (its particles become fluid),
//!        it is made      when  s > (m + ½ − L) dx    (at the back of the buffer),
//!        it is dropped   when  s ≤ (m − ½ − L) dx    (flow out through the inlet),
//! slot (j, k) is filled while  z_k = bed + (k + ½) dx < η(t).
//! ```
//!
//! So the buffer is a function of (s, η) alone, the same on every rank: each rank
//! converts, moves and drops the inlet particles it owns and makes the new ones whose
//! position it owns. Ids are [`INLET_IDS`] | inlet ≪ 56 | m ≪ 24 | slot: the same particle
//! gets the same id on any decomposition, and an id is never held by two particles (a
//! dropped column is made again only after every particle of it is gone). Fluid that flows
//! back behind the plane (u < 0) leaves the domain there.
//!
//! **Sinks.** Fluid whose centre enters a sink box is removed (an outflow).
//!
//! The water a run takes in is then the columns that entered times their filled slots:
//! ∫ u (η − bed) dt per unit width, to the rounding of η to the lattice.

use crate::particles::{Kind, Particle, Particles};
use crate::subdomain::Subdomain;
use crate::vector::Vector;

/// The bit every inlet id has (fluid and wall ids stay far below it).
pub const INLET_IDS: u64 = 1 << 62;
const SLOT_BITS: u32 = 24;
const COLUMN_BITS: u32 = 32;
/// At most this many inlets per scene (the inlet field of the id).
pub const MAX_INLETS: usize = 63;
/// At most this many slots (transverse × levels) per column.
pub const MAX_SLOTS: usize = 1 << SLOT_BITS;

/// What an inlet's water does over time.
#[derive(Clone, Debug, PartialEq)]
pub enum Forcing {
    /// A record: η (surface elevation, m) and u (m/s) against t, linear in between and
    /// held beyond its ends.
    Table { time: Vec<f64>, level: Vec<f64>, speed: Vec<f64> },
    /// A solitary wave of height H on still water of depth d passing the plane at
    /// `crest_time`: η = bed + d + H sech²(k c (t − t_c)), k = √(3H/(4d³)), c = √(g(d + H)),
    /// u = c (η − bed − d)/(η − bed) (Boussinesq, depth-averaged).
    Solitary { height: f64, depth: f64, crest_time: f64 },
    /// A bore: η and u ramp linearly from (`level0`, 0) to (`level`, `speed`) over
    /// `ramp` after `start`.
    Bore { level0: f64, level: f64, speed: f64, start: f64, ramp: f64 },
}

impl Forcing {
    /// (η, u) at time `t`, for an inlet with its bed at `bed` under gravity `g`.
    pub fn at(&self, t: f64, bed: f64, g: f64) -> (f64, f64) {
        match self {
            Forcing::Table { time, level, speed } => (interpolate(time, level, t), interpolate(time, speed, t)),
            Forcing::Solitary { height, depth, crest_time } => {
                let (h, d) = (*height, *depth);
                let c = (g * (d + h)).sqrt();
                let k = (3.0 * h / (4.0 * d * d * d)).sqrt();
                let eta = h / (k * c * (t - crest_time)).cosh().powi(2);
                (bed + d + eta, c * eta / (d + eta))
            }
            Forcing::Bore { level0, level, speed, start, ramp } => {
                let f = if t <= *start {
                    0.0
                } else if *ramp > 0.0 {
                    ((t - start) / ramp).min(1.0)
                } else {
                    1.0
                };
                (level0 + f * (level - level0), f * speed)
            }
        }
    }
}

/// Linear interpolation in a table sorted by `x`, held constant beyond its ends.
fn interpolate(x: &[f64], y: &[f64], at: f64) -> f64 {
    match x.iter().position(|&v| v > at) {
        None => *y.last().unwrap_or(&0.0),
        Some(0) => y[0],
        Some(i) => {
            let t = (at - x[i - 1]) / (x[i] - x[i - 1]);
            y[i - 1] + t * (y[i] - y[i - 1])
        }
    }
}

/// One inlet: its plane, lattice, forcing and the state every rank keeps alike.
#[derive(Clone, Debug)]
pub struct Inlet<const D: usize> {
    /// Index of the inlet in the scene (its field of the ids).
    pub index: u64,
    /// The horizontal axis the water flows along and its sign (+1: towards +axis).
    pub axis: usize,
    pub sign: f64,
    /// Position of the plane along `axis` [m].
    pub plane: f64,
    /// 3-D: the transverse extent [m] (the other horizontal axis), on whole dx from `lo`.
    pub span: (f64, f64),
    /// z of the ground under the buffer [m].
    pub bed: f64,
    /// Buffer columns L.
    pub layers: usize,
    /// Slots per column: transverse × levels.
    pub transverse: usize,
    pub levels: usize,
    pub forcing: Forcing,
    dx: f64,
    /// s, entered and made (see the module notes) and η at the last update.
    travelled: f64,
    entered: u64,
    made: u64,
    level: f64,
    /// ∫ u (η − bed) dt × width so far [m³; m² in 2-D]: the water the record lets in.
    pub expected_volume: f64,
}

/// An inlet's progress: how far the record has pushed the water, the particles let in
/// and made, the level at the last update and the volume the record let in so far.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct InletState {
    pub travelled: f64,
    pub entered: u64,
    pub made: u64,
    pub level: f64,
    pub expected_volume: f64,
}

/// What an update did on one subdomain.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct InflowTally {
    /// Inlet particles made, inlet particles that became fluid, inlet particles dropped,
    /// fluid removed (behind an inlet or in a sink).
    pub made: usize,
    pub entered: usize,
    pub dropped: usize,
    pub removed: usize,
}

impl<const D: usize> Inlet<D> {
    /// An inlet at rest (s = 0: columns 0..L behind the plane, filled to η(0)).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        index: usize,
        axis: usize,
        sign: f64,
        plane: f64,
        span: (f64, f64),
        bed: f64,
        top: f64,
        layers: usize,
        forcing: Forcing,
        dx: f64,
        g: f64,
    ) -> Self {
        let transverse = if D == 3 { (((span.1 - span.0) / dx).round() as usize).max(1) } else { 1 };
        let levels = (((top - bed) / dx).ceil() as usize).max(1);
        let level = forcing.at(0.0, bed, g).0;
        Self {
            index: index as u64,
            axis,
            sign,
            plane,
            span,
            bed,
            layers,
            transverse,
            levels,
            forcing,
            dx,
            travelled: 0.0,
            entered: 0,
            made: layers as u64,
            level,
            expected_volume: 0.0,
        }
    }

    fn id(&self, m: u64, slot: usize) -> u64 {
        INLET_IDS | self.index << (SLOT_BITS + COLUMN_BITS) | m << SLOT_BITS | slot as u64
    }

    /// (column, transverse slot, level) of an id of this inlet, `None` for another's.
    fn decode(&self, id: u64) -> Option<(u64, usize, usize)> {
        if id & INLET_IDS == 0 || (id & !INLET_IDS) >> (SLOT_BITS + COLUMN_BITS) != self.index {
            return None;
        }
        let slot = (id & ((1 << SLOT_BITS) - 1)) as usize;
        let m = (id >> SLOT_BITS) & ((1 << COLUMN_BITS) - 1);
        Some((m, slot % self.transverse, slot / self.transverse))
    }

    fn z(&self, k: usize) -> f64 {
        self.bed + (k as f64 + 0.5) * self.dx
    }

    /// Where slot (m, j, k) is at travel `s`.
    fn position(&self, m: u64, j: usize, k: usize, s: f64) -> Vector<D> {
        let mut x = Vector::ZERO;
        x[self.axis] = self.plane + self.sign * (s - (m as f64 + 0.5) * self.dx);
        if D == 3 {
            x[1 - self.axis] = self.span.0 + (j as f64 + 0.5) * self.dx;
        }
        x[D - 1] = self.z(k);
        x
    }

    /// ξ: signed distance of `x` in front of the plane (negative behind it), or `None`
    /// outside the inlet's transverse extent.
    fn ahead(&self, x: Vector<D>) -> Option<f64> {
        if D == 3 {
            let t = x[1 - self.axis];
            if t < self.span.0 || t > self.span.1 {
                return None;
            }
        }
        Some(self.sign * (x[self.axis] - self.plane))
    }

    /// The buffer's columns at travel `s`: (entered, made) from the previous ones.
    fn columns(&self, s: f64) -> (u64, u64) {
        let dx = self.dx;
        let mut entered = self.entered;
        while s > (entered as f64 + 0.5) * dx {
            entered += 1;
        }
        let mut made = self.made.max(entered);
        while s > (made as f64 + 0.5 - self.layers as f64) * dx {
            made += 1;
        }
        while made > entered && s <= (made as f64 - 0.5 - self.layers as f64) * dx {
            made -= 1;
        }
        (entered, made)
    }

    /// The prescribed state of a slot at level η and speed u.
    fn particle(
        &self,
        (m, j, k): (u64, usize, usize),
        s: f64,
        (eta, u): (f64, f64),
        (rho0, g): (f64, f64),
    ) -> Particle<D> {
        let id = self.id(m, k * self.transverse + j);
        let mut vel = Vector::ZERO;
        vel[self.axis] = self.sign * u;
        Particle {
            id,
            kind: Kind::Inlet,
            pos: self.position(m, j, k, s),
            vel,
            rho: rho0,
            p: rho0 * g * (eta - self.z(k)).max(0.0),
            parent: id,
        }
    }

    /// The buffer at the start of the run (every rank makes all of it; the caller keeps
    /// what it owns).
    pub fn initial(&self, rho0: f64, g: f64, out: &mut Particles<D>) {
        let state = self.forcing.at(0.0, self.bed, g);
        for m in self.entered..self.made {
            for k in 0..self.levels {
                if self.z(k) >= state.0 {
                    break;
                }
                for j in 0..self.transverse {
                    out.push(self.particle((m, j, k), 0.0, state, (rho0, g)));
                }
            }
        }
    }

    /// The inlet's water level and velocity now (η, u).
    pub fn state(&self, t: f64, g: f64) -> (f64, f64) {
        self.forcing.at(t, self.bed, g)
    }

    /// Advances the buffer over the step from `t` to `t + dt` on the first `remove.len()`
    /// (owned) particles of `ps`: inlet particles of columns that entered become fluid,
    /// those no longer in the buffer are marked in `remove` (dropped), the others take the
    /// prescribed state; fluid behind the plane is marked too (u < 0) or put back onto it;
    /// slots that join the buffer go to `fresh` where `owns` says this subdomain owns their
    /// position. [`Inflow::advance`] removes and appends.
    #[allow(clippy::too_many_arguments)]
    fn advance(
        &mut self,
        ps: &mut Particles<D>,
        (t, dt): (f64, f64),
        (rho0, g): (f64, f64),
        owns: &dyn Fn(Vector<D>) -> bool,
        remove: &mut [bool],
        fresh: &mut Particles<D>,
        tally: &mut InflowTally,
    ) {
        let (eta_mid, u_mid) = self.forcing.at(t + 0.5 * dt, self.bed, g);
        let s = self.travelled + u_mid * dt;
        let width = if D == 3 { self.transverse as f64 * self.dx } else { 1.0 };
        self.expected_volume += u_mid * (eta_mid - self.bed).max(0.0) * dt * width;
        let (entered, made) = self.columns(s);
        let state = self.forcing.at(t + dt, self.bed, g);
        for (i, gone) in remove.iter_mut().enumerate() {
            match ps.kind[i] {
                Kind::Inlet => {
                    let Some((m, j, k)) = self.decode(ps.id[i]) else { continue };
                    if m >= made || (m >= entered && self.z(k) >= state.0) {
                        *gone = true;
                        tally.dropped += 1;
                        continue;
                    }
                    let q = self.particle((m, j, k), s, state, (rho0, g));
                    (ps.pos[i], ps.vel[i], ps.rho[i], ps.p[i]) = (q.pos, q.vel, q.rho, q.p);
                    if m < entered {
                        // in front of the plane now: water of the domain from here on
                        ps.kind[i] = Kind::Fluid;
                        tally.entered += 1;
                    }
                }
                Kind::Fluid => {
                    let Some(xi) = self.ahead(ps.pos[i]) else { continue };
                    if xi >= 0.0 || xi < -(self.layers as f64 + 1.0) * self.dx {
                        continue;
                    }
                    if state.1 < 0.0 {
                        // the record's water flows out: so does the fluid behind the plane
                        *gone = true;
                        tally.removed += 1;
                    } else {
                        // inflow: the plane is a wall moving at u for the fluid, which
                        // comes back onto it and moves no slower than it into the domain
                        ps.pos[i][self.axis] = self.plane;
                        let un = self.sign * ps.vel[i][self.axis];
                        if un < state.1 {
                            ps.vel[i][self.axis] = self.sign * state.1;
                        }
                    }
                }
                _ => {}
            }
        }
        // slots in the buffer now that were not before
        for m in entered..made {
            let column_was = m >= self.entered && m < self.made;
            for k in 0..self.levels {
                if self.z(k) >= state.0 {
                    break;
                }
                if column_was && self.z(k) < self.level {
                    continue;
                }
                for j in 0..self.transverse {
                    let q = self.particle((m, j, k), s, state, (rho0, g));
                    if owns(q.pos) {
                        fresh.push(q);
                        tally.made += 1;
                    }
                }
            }
        }
        (self.travelled, self.entered, self.made, self.level) = (s, entered, made, state.0);
    }

    /// What the inlet has done so far, for a checkpoint.
    pub fn progress(&self) -> InletState {
        InletState {
            travelled: self.travelled,
            entered: self.entered,
            made: self.made,
            level: self.level,
            expected_volume: self.expected_volume,
        }
    }

    /// Continues from a checkpoint's [`Self::progress`].
    pub fn resume(&mut self, p: &InletState) {
        (self.travelled, self.entered, self.made, self.level) = (p.travelled, p.entered, p.made, p.level);
        self.expected_volume = p.expected_volume;
    }
}

/// A box where fluid leaves the domain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sink<const D: usize> {
    pub min: Vector<D>,
    pub max: Vector<D>,
}

impl<const D: usize> Sink<D> {
    fn contains(&self, x: Vector<D>) -> bool {
        (0..D).all(|k| x[k] >= self.min[k] && x[k] <= self.max[k])
    }
}

/// A scene's open boundaries.
#[derive(Clone, Debug, Default)]
pub struct Inflow<const D: usize> {
    pub inlets: Vec<Inlet<D>>,
    pub sinks: Vec<Sink<D>>,
    /// Per step: the owned particles that leave, and the inlet particles made (kept, so
    /// that a step allocates nothing once they have grown).
    remove: Vec<bool>,
    fresh: Particles<D>,
}

impl<const D: usize> Inflow<D> {
    pub fn is_empty(&self) -> bool {
        self.inlets.is_empty() && self.sinks.is_empty()
    }

    /// One step of every inlet and sink on `sub` (see [`Inlet::advance`]).
    pub fn advance(
        &mut self,
        sub: &mut Subdomain<D>,
        step: (f64, f64),
        fluid: (f64, f64),
        owns: &dyn Fn(Vector<D>) -> bool,
    ) -> InflowTally {
        let mut tally = InflowTally::default();
        let n = sub.n_owned();
        let (remove, fresh) = (&mut self.remove, &mut self.fresh);
        remove.clear();
        remove.resize(n, false);
        fresh.clear();
        for inlet in &mut self.inlets {
            inlet.advance(&mut sub.particles, step, fluid, owns, remove, fresh, &mut tally);
        }
        if !self.sinks.is_empty() {
            let ps = &sub.particles;
            for (i, gone) in remove.iter_mut().enumerate() {
                if !*gone && ps.kind[i] == Kind::Fluid && self.sinks.iter().any(|s| s.contains(ps.pos[i])) {
                    *gone = true;
                    tally.removed += 1;
                }
            }
        }
        // the order of removals and arrivals does not matter: the neighbour search sorts
        if tally.dropped + tally.removed > 0 {
            sub.take_leavers(1, |i| remove[i].then_some(0));
        }
        if !fresh.is_empty() {
            sub.append_owned(fresh);
        }
        tally
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::neighbours::CellGrid;

    fn inlet(forcing: Forcing) -> Inlet<2> {
        Inlet::new(2, 0, 1.0, 0.0, (0.0, 0.0), 0.0, 1.0, 3, forcing, 0.1, 9.81)
    }

    /// One step of `inflow` from `step · 0.01` s, its tally added to `total`.
    fn step(inflow: &mut Inflow<2>, s: &mut Subdomain<2>, step: usize, total: &mut InflowTally) {
        let t = inflow.advance(s, (step as f64 * 0.01, 0.01), (1000.0, 9.81), &|_| true);
        (total.made, total.entered, total.dropped, total.removed) =
            (total.made + t.made, total.entered + t.entered, total.dropped + t.dropped, total.removed + t.removed);
    }

    fn sub() -> Subdomain<2> {
        let grid = CellGrid::covering(Vector::ZERO, 0.25, Vector([-1.0, -0.5]), Vector([3.0, 1.5]));
        Subdomain::new(Particles::default(), grid)
    }

    #[test]
    fn ids_round_trip_and_stay_apart() {
        let i = inlet(Forcing::Bore { level0: 0.5, level: 0.5, speed: 0.0, start: 0.0, ramp: 0.0 });
        let id = i.id(123_456, 7);
        assert_eq!(i.decode(id), Some((123_456, 0, 7)));
        let other = Inlet::<2> { index: 3, ..i.clone() };
        assert_eq!(other.decode(id), None);
        assert_eq!(i.decode(42), None);
    }

    #[test]
    fn still_water_makes_nothing() {
        let i = inlet(Forcing::Bore { level0: 0.45, level: 0.45, speed: 0.0, start: 0.0, ramp: 0.0 });
        let mut s = sub();
        let mut ps = Particles::default();
        i.initial(1000.0, 9.81, &mut ps);
        assert_eq!(ps.len(), 3 * 4, "3 columns of 4 levels below η = 0.45");
        s.append_owned(&ps);
        let mut f = Inflow { inlets: vec![i], ..Default::default() };
        let mut total = InflowTally::default();
        for k in 0..50 {
            step(&mut f, &mut s, k, &mut total);
        }
        assert_eq!(total, InflowTally::default());
        let [fluid, _, _, inlet] = s.particles.count_by_kind_of(s.n_owned());
        assert_eq!((fluid, inlet), (0, 12));
    }

    #[test]
    fn a_steady_inflow_takes_in_u_h_per_second() {
        // u = 0.5 m/s, η = 0.4 m (4 levels of 0.1 m), 2 s: 0.4 m² in, i.e. 40 particles
        let i = inlet(Forcing::Bore { level0: 0.4, level: 0.4, speed: 0.5, start: 0.0, ramp: 0.0 });
        let mut s = sub();
        let mut ps = Particles::default();
        i.initial(1000.0, 9.81, &mut ps);
        s.append_owned(&ps);
        let mut f = Inflow { inlets: vec![i], ..Default::default() };
        let mut total = InflowTally::default();
        for k in 0..200 {
            step(&mut f, &mut s, k, &mut total);
        }
        let [fluid, _, _, inlet] = s.particles.count_by_kind_of(s.n_owned());
        assert_eq!(fluid, 40);
        assert_eq!(total.entered, 40);
        assert_eq!(inlet, 12, "the buffer stays full");
        let mut ids: Vec<u64> = s.particles.id.clone();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), s.n_owned(), "no id twice");
        // the buffer sits behind the plane on the lattice, moving at u
        for k in 0..s.n_owned() {
            if s.particles.kind[k] == Kind::Inlet {
                let x = s.particles.pos[k];
                assert!(x[0] <= 0.0 && x[0] > -0.3, "{x:?}");
                assert_eq!(s.particles.vel[k][0], 0.5);
                assert!((s.particles.p[k] - 1000.0 * 9.81 * (0.4 - x[1])).abs() < 1e-9);
            }
        }
    }

    #[test]
    fn backflow_drops_the_buffer_and_removes_fluid_behind_the_plane() {
        let i = inlet(Forcing::Table {
            time: vec![0.0, 1.0, 1.01, 3.0],
            level: vec![0.3; 4],
            speed: vec![0.5, 0.5, -0.5, -0.5],
        });
        let mut s = sub();
        let mut ps = Particles::default();
        i.initial(1000.0, 9.81, &mut ps);
        s.append_owned(&ps);
        let mut f = Inflow { inlets: vec![i], ..Default::default() };
        let mut total = InflowTally::default();
        for n in 0..300 {
            step(&mut f, &mut s, n, &mut total);
            // the fluid does not move here: a backflow past the plane is what removes it
            for k in 0..s.n_owned() {
                if s.particles.kind[k] == Kind::Fluid {
                    let u = f.inlets[0].state(n as f64 * 0.01, 9.81).1;
                    s.particles.pos[k][0] += u * 0.01;
                }
            }
        }
        let [fluid, _, _, inlet] = s.particles.count_by_kind_of(s.n_owned());
        assert!(total.entered >= 15 && total.removed >= total.entered - 3, "{total:?}");
        assert!(fluid <= 3 && inlet <= 9, "{fluid} {inlet}");
    }

    #[test]
    fn solitary_forcing_peaks_at_the_crest() {
        let f = Forcing::Solitary { height: 0.1, depth: 1.0, crest_time: 5.0 };
        let (eta, u) = f.at(5.0, 0.0, 9.81);
        assert!((eta - 1.1).abs() < 1e-12);
        assert!((u - (9.81f64 * 1.1).sqrt() * 0.1 / 1.1).abs() < 1e-12);
        assert!(f.at(0.0, 0.0, 9.81).0 < 1.0 + 1e-3);
    }
}
