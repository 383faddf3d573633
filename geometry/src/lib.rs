//! Analytic geometry of eisph scenes: terrain from ESRI ASCII grids ([`terrain`]),
//! buildings with walls, floors, rooms and openings ([`building`]) and closed triangle
//! meshes from STL ([`mesh`]). Nothing here is made of particles: every solid answers one
//! question, which stretches of a vertical line it fills ([`Solid::column`]), and the
//! boundary-particle generator (`eisph_physics::boundary`) classifies lattice sites with it,
//! one column of sites at a time, only where and when water needs walls.
//!
//! Coordinates are the scene's, in metres, z up.

pub mod building;
pub mod mesh;
pub mod terrain;

/// A closed-open stretch `[lo, hi)` of a vertical line, in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

/// A box in plan and height: `min`, `max` as (x, y, z) [m].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// A solid region of space, kept analytic.
pub trait Solid: Send + Sync + std::fmt::Debug {
    /// Appends to `out` the stretches of the vertical line through (x, y) that lie inside
    /// the solid (any order; they may overlap). A point exactly on a face may go either way:
    /// lattice sites never sit on faces that are on the lattice's cell faces.
    fn column(&self, x: f64, y: f64, out: &mut Vec<Interval>);
    /// A box outside which the solid has nothing (terrain: its grid's extent, from its
    /// lowest point's z downward as far as the scene needs, see the implementation).
    fn bounds(&self) -> Bounds;
}
