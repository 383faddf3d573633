//! Structure-of-arrays particle storage, f64 throughout.
//!
//! The persistent per-particle fields are declared once, in the `particle_fields!`
//! invocation below; permutation (cell sorting), appending, removal, the single-particle
//! record used by migration, and the field list walked by output and checkpointing are all
//! generated from that one list, so a new field cannot be forgotten in any of them.
//! Per-step scratch (u*, the source term, the next pressure sweep) is not persistent and
//! lives with the stages, not here.

use crate::vector::Vector;
use rayon::prelude::*;

/// What a particle is. Wall particles form the surface layer of a wall and are solved in
/// the pressure equation; dummy particles fill the kernel support behind them and take the
/// pressure of their wall particle plus the hydrostatic difference (DESIGN §3, step 4).
/// Inlet particles are water in an inflow's buffer layer ([`crate::inflow`]): fluid to
/// their neighbours, but their velocity, density and pressure are prescribed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum Kind {
    Fluid = 0,
    Wall = 1,
    Dummy = 2,
    Inlet = 3,
}

impl Kind {
    pub const ALL: [Kind; 4] = [Kind::Fluid, Kind::Wall, Kind::Dummy, Kind::Inlet];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Fluid => "fluid",
            Kind::Wall => "wall",
            Kind::Dummy => "dummy",
            Kind::Inlet => "inlet",
        }
    }

    /// Whether this kind is water to its neighbours (fluid and inlet buffer particles);
    /// the others are the boundary.
    #[inline]
    pub fn is_water(self) -> bool {
        matches!(self, Kind::Fluid | Kind::Inlet)
    }

    /// Whether the pressure of this kind is computed by the pressure sweep (fluid and wall).
    #[inline]
    pub fn solved(self) -> bool {
        matches!(self, Kind::Fluid | Kind::Wall)
    }
}

/// A read-only view of one field, as handed to output and checkpoint writers.
#[derive(Clone, Copy, Debug)]
pub enum FieldRef<'a> {
    F64(&'a [f64]),
    /// `dim` components per particle, flattened.
    Vector {
        data: &'a [f64],
        dim: usize,
    },
    U64(&'a [u64]),
    Kind(&'a [Kind]),
}

/// Conversion of a field's storage to a [`FieldRef`].
pub trait AsFieldRef {
    fn field_ref(v: &[Self]) -> FieldRef<'_>
    where
        Self: Sized;
}

impl AsFieldRef for f64 {
    fn field_ref(v: &[f64]) -> FieldRef<'_> {
        FieldRef::F64(v)
    }
}

impl AsFieldRef for u64 {
    fn field_ref(v: &[u64]) -> FieldRef<'_> {
        FieldRef::U64(v)
    }
}

impl AsFieldRef for Kind {
    fn field_ref(v: &[Kind]) -> FieldRef<'_> {
        FieldRef::Kind(v)
    }
}

impl<const D: usize> AsFieldRef for Vector<D> {
    fn field_ref(v: &[Vector<D>]) -> FieldRef<'_> {
        FieldRef::Vector { data: crate::vector::flatten(v), dim: D }
    }
}

/// Fixed-size little-endian encoding of one field value, for halo packing and migration.
pub trait Codec: Sized + Copy {
    const SIZE: usize;
    fn put(self, out: &mut Vec<u8>);
    /// Decodes from exactly `SIZE` bytes; `None` for an invalid value.
    fn get(bytes: &[u8]) -> Option<Self>;
}

impl Codec for f64 {
    const SIZE: usize = 8;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Option<Self> {
        Some(f64::from_le_bytes(b.try_into().ok()?))
    }
}

impl Codec for u64 {
    const SIZE: usize = 8;
    fn put(self, out: &mut Vec<u8>) {
        out.extend_from_slice(&self.to_le_bytes());
    }
    fn get(b: &[u8]) -> Option<Self> {
        Some(u64::from_le_bytes(b.try_into().ok()?))
    }
}

impl Codec for Kind {
    const SIZE: usize = 1;
    fn put(self, out: &mut Vec<u8>) {
        out.push(self as u8);
    }
    fn get(b: &[u8]) -> Option<Self> {
        match b.first()? {
            0 => Some(Kind::Fluid),
            1 => Some(Kind::Wall),
            2 => Some(Kind::Dummy),
            3 => Some(Kind::Inlet),
            _ => None,
        }
    }
}

impl<const D: usize> Codec for Vector<D> {
    const SIZE: usize = 8 * D;
    fn put(self, out: &mut Vec<u8>) {
        for c in self.0 {
            out.extend_from_slice(&c.to_le_bytes());
        }
    }
    fn get(b: &[u8]) -> Option<Self> {
        let mut v = Vector::ZERO;
        for k in 0..D {
            v[k] = f64::from_le_bytes(b.get(8 * k..8 * k + 8)?.try_into().ok()?);
        }
        Some(v)
    }
}

/// Appends `values[i]` for every `i` of `indices` to `out`.
pub fn pack_values<T: Codec>(values: &[T], indices: &[u32], out: &mut Vec<u8>) {
    out.reserve(indices.len() * T::SIZE);
    for &i in indices {
        values[i as usize].put(out);
    }
}

/// Writes the values in `bytes` (as packed by [`pack_values`]) to `dest[i]` for the
/// `indices` in order; fails if the byte count does not match.
pub fn unpack_values<T: Codec>(bytes: &[u8], dest: &mut [T], indices: &[u32]) -> Result<(), PackError> {
    if bytes.len() != indices.len() * T::SIZE {
        return Err(PackError::Length { bytes: bytes.len(), expected: indices.len() * T::SIZE });
    }
    for (chunk, &i) in bytes.chunks_exact(T::SIZE).zip(indices) {
        dest[i as usize] = T::get(chunk).ok_or(PackError::Invalid)?;
    }
    Ok(())
}

/// A message that does not decode.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PackError {
    #[error("message of {bytes} bytes where {expected} were expected")]
    Length { bytes: usize, expected: usize },
    #[error("message holds an invalid value")]
    Invalid,
}

/// Gives back the capacity beyond an eighth over a vector's length that growth by
/// doubling leaves, keeping a sixteenth. Storage rebuilt every step at nearly the same size
/// (fields, neighbour lists) reallocates rarely.
pub fn shrink_slack<T>(v: &mut Vec<T>) {
    if v.capacity() > v.len() + v.len() / 8 {
        v.shrink_to(v.len() + v.len() / 16);
    }
}

/// Marks in `leaders` (one bit per index) the first index of each cycle of `order` longer
/// than one, with `done` as one bit per index of scratch: two bitmaps, however many cycles.
fn cycle_leaders(order: &[u32], done: &mut Vec<u64>, leaders: &mut Vec<u64>) {
    let words = order.len().div_ceil(64);
    done.clear();
    done.resize(words, 0);
    leaders.clear();
    leaders.resize(words, 0);
    for k in 0..order.len() {
        if done[k / 64] >> (k % 64) & 1 != 0 {
            continue;
        }
        done[k / 64] |= 1 << (k % 64);
        let mut at = order[k] as usize;
        if at == k {
            continue;
        }
        leaders[k / 64] |= 1 << (k % 64);
        while at != k {
            done[at / 64] |= 1 << (at % 64);
            at = order[at] as usize;
        }
    }
}

/// Permutes `field` (`field[k]` becomes `field[order[k]]`) along the cycles that start at
/// the set bits of `leaders`.
fn follow_cycles<T: Copy>(field: &mut [T], order: &[u32], leaders: &[u64]) {
    for (w, &word) in leaders.iter().enumerate() {
        let mut bits = word;
        while bits != 0 {
            let k = 64 * w + bits.trailing_zeros() as usize;
            bits &= bits - 1;
            let first = field[k];
            let (mut at, mut src) = (k, order[k] as usize);
            while src != k {
                field[at] = field[src];
                at = src;
                src = order[at] as usize;
            }
            field[at] = first;
        }
    }
}

macro_rules! particle_fields {
    ($( $(#[$doc:meta])* $name:ident : $ty:ty ),* $(,)?) => {
        /// The persistent particle state, one `Vec` per field.
        #[derive(Clone, Debug, Default, PartialEq)]
        pub struct Particles<const D: usize> {
            $( $(#[$doc])* pub $name: Vec<$ty>, )*
        }

        /// One particle's persistent state, used to build scenes, migrate and inspect.
        #[derive(Clone, Copy, Debug, PartialEq)]
        pub struct Particle<const D: usize> {
            $( $(#[$doc])* pub $name: $ty, )*
        }

        impl<const D: usize> Particles<D> {
            /// The names of the persistent fields, in declaration order.
            pub const FIELD_NAMES: &'static [&'static str] = &[$(stringify!($name)),*];

            pub fn with_capacity(n: usize) -> Self {
                Self { $( $name: Vec::with_capacity(n), )* }
            }

            pub fn len(&self) -> usize {
                self.id.len()
            }

            pub fn is_empty(&self) -> bool {
                self.id.is_empty()
            }

            pub fn push(&mut self, p: Particle<D>) {
                $( self.$name.push(p.$name); )*
            }

            pub fn get(&self, i: usize) -> Particle<D> {
                Particle { $( $name: self.$name[i], )* }
            }

            pub fn clear(&mut self) {
                $( self.$name.clear(); )*
            }

            pub fn truncate(&mut self, n: usize) {
                $( self.$name.truncate(n); )*
            }

            /// Removes particle `i` by moving the last one into its place.
            pub fn swap_remove(&mut self, i: usize) -> Particle<D> {
                Particle { $( $name: self.$name.swap_remove(i), )* }
            }

            /// Makes room for `n` more particles in every field: when a field must grow, to
            /// a sixteenth over what it then holds (the slack [`shrink_slack`] keeps), not
            /// by doubling, and not exactly either — storage refilled every step at a size
            /// that creeps up would reallocate every step.
            pub fn reserve_with_slack(&mut self, n: usize) {
                $(
                    let need = self.$name.len() + n;
                    if self.$name.capacity() < need {
                        self.$name.reserve_exact(n + need / 16);
                    }
                )*
            }

            /// [`shrink_slack`] of every field.
            pub fn shrink_slack(&mut self) {
                $( shrink_slack(&mut self.$name); )*
            }

            /// Appends particles `range` of `other`.
            pub fn extend_from(&mut self, other: &Self, range: std::ops::Range<usize>) {
                $( self.$name.extend_from_slice(&other.$name[range.clone()]); )*
            }

            /// Fills `out` with `self` gathered through `order` (out[k] = self[order[k]]),
            /// reusing `out`'s capacity. Runs in parallel over fields and particles.
            pub fn gather_into(&self, order: &[u32], out: &mut Self) {
                $(
                    out.$name.clear();
                    out.$name.par_extend(order.par_iter().map(|&k| self.$name[k as usize]));
                )*
            }

            /// Permutes particles `start..start + order.len()` in place as [`Self::gather_into`]
            /// would (particle `start + k` becomes the one at `start + order[k]`), by the
            /// permutation's cycles: no second copy of the fields, one bit of `done` per
            /// particle. A sort of storage that is already nearly sorted moves little.
            pub fn permute_in_place(&mut self, start: usize, order: &[u32], done: &mut Vec<u64>) {
                done.clear();
                done.resize(order.len().div_ceil(64), 0);
                for k in 0..order.len() {
                    if done[k / 64] >> (k % 64) & 1 != 0 {
                        continue;
                    }
                    done[k / 64] |= 1 << (k % 64);
                    let mut src = order[k] as usize;
                    if src == k {
                        continue;
                    }
                    let first = self.get(start + k);
                    let mut at = k;
                    while src != k {
                        $( self.$name[start + at] = self.$name[start + src]; )*
                        at = src;
                        done[at / 64] |= 1 << (at % 64);
                        src = order[at] as usize;
                    }
                    $( self.$name[start + at] = first.$name; )*
                }
            }

            /// [`Self::permute_in_place`] with the fields in parallel: the cycles' leaders
            /// first (`scratch`: the done bits and a bit per leader), then each field
            /// follows them on a worker of its own. The same permutation.
            pub fn permute_in_place_par(&mut self, start: usize, order: &[u32], (done, leaders): (&mut Vec<u64>, &mut Vec<u64>)) {
                cycle_leaders(order, done, leaders);
                let leaders = &leaders[..];
                let Self { $($name),* } = self;
                rayon::scope(|s| {
                    $(
                        let field = &mut $name[start..start + order.len()];
                        s.spawn(move |_| follow_cycles(field, order, leaders));
                    )*
                });
            }

            /// Bytes of one particle's persistent state when packed.
            pub const PACKED_SIZE: usize = 0 $( + <$ty as Codec>::SIZE )*;

            /// Appends the persistent state of particles `indices` to `out`.
            pub fn pack(&self, indices: &[u32], out: &mut Vec<u8>) {
                out.reserve(indices.len() * Self::PACKED_SIZE);
                for &i in indices {
                    let i = i as usize;
                    $( self.$name[i].put(out); )*
                }
            }

            /// Appends the particles packed in `bytes`; returns how many.
            pub fn unpack_append(&mut self, bytes: &[u8]) -> Result<usize, PackError> {
                if bytes.len() % Self::PACKED_SIZE != 0 {
                    return Err(PackError::Length { bytes: bytes.len(), expected: bytes.len() / Self::PACKED_SIZE * Self::PACKED_SIZE });
                }
                let n = bytes.len() / Self::PACKED_SIZE;
                for rec in bytes.chunks_exact(Self::PACKED_SIZE) {
                    let mut at = 0;
                    $(
                        let v = <$ty as Codec>::get(&rec[at..at + <$ty as Codec>::SIZE]).ok_or(PackError::Invalid)?;
                        at += <$ty as Codec>::SIZE;
                        self.$name.push(v);
                    )*
                    debug_assert_eq!(at, Self::PACKED_SIZE);
                }
                Ok(n)
            }

            /// Every persistent field by name, in declaration order.
            pub fn fields(&self) -> Vec<(&'static str, FieldRef<'_>)> {
                vec![ $( (stringify!($name), <$ty as AsFieldRef>::field_ref(&self.$name)), )* ]
            }

            /// The bytes each field's allocation holds (capacity × element size), by name
            /// in declaration order: measured, so spare capacity counts.
            pub fn field_bytes(&self) -> Vec<(&'static str, usize)> {
                vec![ $( (stringify!($name), self.$name.capacity() * std::mem::size_of::<$ty>()), )* ]
            }

            /// Bytes of persistent storage per particle.
            pub const BYTES_PER_PARTICLE: usize = 0 $( + std::mem::size_of::<$ty>() )*;

            /// Checks that every field has the same length.
            pub fn is_consistent(&self) -> bool {
                let n = self.len();
                true $( && self.$name.len() == n )*
            }
        }
    };
}

particle_fields! {
    /// Global id, independent of the decomposition (lattice index for initial particles).
    id: u64,
    /// Fluid, wall or dummy.
    kind: Kind,
    /// Position [m].
    pos: Vector<D>,
    /// Velocity [m/s]; zero for the (fixed) walls.
    vel: Vector<D>,
    /// Summation density ⟨ρ⟩ of the last step [kg/m³].
    rho: f64,
    /// Pressure [Pa]; the first pressure sweep of a step starts from it.
    p: f64,
    /// For a dummy particle, the global id of the wall particle whose pressure it takes;
    /// for fluid and wall particles, the particle's own id.
    parent: u64,
}

impl<const D: usize> Particles<D> {
    /// Number of particles of each kind, indexed by `Kind as usize`.
    pub fn count_by_kind(&self) -> [usize; 4] {
        self.count_by_kind_of(self.len())
    }

    /// The same for the first `n` stored particles (a subdomain's owned ones).
    pub fn count_by_kind_of(&self, n: usize) -> [usize; 4] {
        let mut c = [0; 4];
        for k in &self.kind[..n] {
            c[*k as usize] += 1;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn particle(id: u64) -> Particle<2> {
        Particle {
            id,
            kind: Kind::Fluid,
            pos: Vector([id as f64, 0.0]),
            vel: Vector([0.0, id as f64]),
            rho: 1000.0,
            p: id as f64,
            parent: id,
        }
    }

    #[test]
    fn gather_permutes_every_field() {
        let mut ps = Particles::<2>::default();
        for id in 0..5 {
            ps.push(particle(id));
        }
        let mut out = Particles::default();
        ps.gather_into(&[4, 2, 0, 1, 3], &mut out);
        assert!(out.is_consistent());
        let ids: Vec<u64> = out.id.clone();
        assert_eq!(ids, vec![4, 2, 0, 1, 3]);
        for i in 0..5 {
            assert_eq!(out.get(i), particle(ids[i]));
        }
    }

    #[test]
    fn permute_in_place_is_the_gather() {
        let mut ps = Particles::<2>::default();
        for id in 0..200 {
            ps.push(particle(id));
        }
        // a permutation of particles 50..200 (37 is prime to 150) with cycles of several
        // lengths, then the same with fixed points
        for order in [
            (0..150u32).map(|k| (k * 37 + 11) % 150).collect::<Vec<u32>>(),
            (0..150u32).map(|k| if k < 100 { (k * 37) % 100 } else { k }).collect(),
        ] {
            let (mut part, mut gathered) = (Particles::default(), Particles::default());
            part.extend_from(&ps, 50..200);
            part.gather_into(&order, &mut gathered);
            let (mut whole, mut done) = (ps.clone(), Vec::new());
            whole.permute_in_place(50, &order, &mut done);
            assert_eq!(whole.id[..50], ps.id[..50]);
            for k in 0..150 {
                assert_eq!(whole.get(50 + k), gathered.get(k), "particle {k}");
            }
            let (mut by_fields, mut leaders) = (ps.clone(), Vec::new());
            by_fields.permute_in_place_par(50, &order, (&mut done, &mut leaders));
            assert_eq!(by_fields, whole, "the fields permuted in parallel");
        }
    }

    #[test]
    fn pack_unpack_round_trip() {
        let mut ps = Particles::<3>::default();
        for id in 0..6 {
            ps.push(Particle {
                id: 1 << 40 | id,
                kind: Kind::ALL[id as usize % 4],
                pos: Vector([id as f64 * 0.1, -1.0 / 3.0, 1e300]),
                vel: Vector([-0.0, f64::MIN_POSITIVE, 7.0]),
                rho: 999.5,
                p: id as f64 * 1e-7,
                parent: 77,
            });
        }
        let mut bytes = Vec::new();
        ps.pack(&[5, 0, 3], &mut bytes);
        assert_eq!(bytes.len(), 3 * Particles::<3>::PACKED_SIZE);
        let mut back = Particles::<3>::default();
        assert_eq!(back.unpack_append(&bytes), Ok(3));
        for (k, &i) in [5usize, 0, 3].iter().enumerate() {
            let (a, b) = (ps.get(i), back.get(k));
            assert_eq!(a.id, b.id);
            assert_eq!(a.kind, b.kind);
            assert_eq!(a.pos.0.map(f64::to_bits), b.pos.0.map(f64::to_bits));
            assert_eq!(a.vel.0.map(f64::to_bits), b.vel.0.map(f64::to_bits));
            assert_eq!((a.rho.to_bits(), a.p.to_bits(), a.parent), (b.rho.to_bits(), b.p.to_bits(), b.parent));
        }
        assert!(back.unpack_append(&bytes[1..]).is_err());
        let mut bad = bytes.clone();
        bad[8] = 9; // kind byte of the first record
        assert_eq!(Particles::<3>::default().unpack_append(&bad), Err(PackError::Invalid));

        let mut field = Vec::new();
        pack_values(&ps.p, &[4, 1], &mut field);
        let mut dest = vec![0.0; 3];
        unpack_values(&field, &mut dest, &[2, 0]).unwrap();
        assert_eq!(dest, vec![ps.p[1], 0.0, ps.p[4]]);
        assert!(unpack_values(&field, &mut dest, &[0]).is_err());
    }

    #[test]
    fn field_list_covers_all_fields() {
        let ps = Particles::<3>::default();
        let names: Vec<_> = ps.fields().iter().map(|f| f.0).collect();
        assert_eq!(names, Particles::<3>::FIELD_NAMES);
        assert_eq!(Particles::<3>::BYTES_PER_PARTICLE, 8 + 1 + 24 + 24 + 8 + 8 + 8);
    }

    #[test]
    fn field_bytes_are_capacities_of_every_field() {
        let mut ps = Particles::<2>::with_capacity(10);
        ps.push(particle(1));
        let bytes = ps.field_bytes();
        let names: Vec<_> = bytes.iter().map(|b| b.0).collect();
        assert_eq!(names, Particles::<2>::FIELD_NAMES);
        let total: usize = bytes.iter().map(|b| b.1).sum();
        assert!(ps.id.capacity() >= 10);
        assert_eq!(total, ps.id.capacity() * Particles::<2>::BYTES_PER_PARTICLE);
        assert_eq!(bytes[2], ("pos", ps.pos.capacity() * 16));
    }
}
