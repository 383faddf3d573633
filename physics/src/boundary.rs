//! Boundary particles from geometry, made where and when water needs them (DESIGN §7).
//!
//! **Sites.** Every boundary particle sits on a lattice site: box walls on their box's
//! lattice ([`BoxWalls`]), analytic solids — terrain, buildings, meshes, any
//! [`eisph_geometry::Solid`] — on the scene lattice x = (k + ½) dx ([`SiteWalls`]). A site
//! is *solid* when its centre lies inside a solid (the documented rule for faces off the
//! lattice: a face moves to the nearest cell face, never by more than dx/2). A solid site
//! at Chebyshev lattice distance d from the nearest open site is a wall particle for d = 1
//! and a dummy for 2 ≤ d ≤ L, the boundary thickness ([`crate::geometry::wall_layers`]);
//! deeper sites make nothing. So corners, partition junctions and the reveals of openings
//! are closed by construction: a gap would need an open site, and an open site is surrounded
//! by L layers of particles wherever solid is. A dummy's parent is the nearest wall particle
//! (fewest lattice steps squared; ties to the lowest axis, then the positive side: the box
//! rule's projection onto its nearest face).
//!
//! **Ids** are `base` + the site's linear index in its lattice box, so two runs, two
//! decompositions, or a lazy and an eager run make the same particle with the same id.
//!
//! **Tiles.** The plan of the global cell grid (x in 2-D; x, y in 3-D; depth never split)
//! is cut into tiles, one cell column each ([`tile_of`]). A tile's particles can be made on
//! their own ([`WallSet::generate_tiles`]) and are exactly the particles of the whole set that
//! lie in the tile ([`WallSet::generate_all`]): made lazily or eagerly, a wall is the same.
//!
//! **When.** A fluid particle's step reads boundary particles within r_c; their pressure
//! reads their parent wall particle (≤ √D (L−1) dx away) and their density reads their own
//! neighbours (r_c). So the fluid sees the same values with or without the boundary
//! particles farther than R = 2 r_c + √D (L−1) dx, and [`Growth`] makes every tile within
//! R plus the distance the fastest particle travels before the next check, and never
//! another. Wall particles with no fluid within r_c are idle: they take no neighbour list,
//! so no stage does work for them ([`crate::subdomain`]).
//!
//! **Pistons** ([`WallSource::Piston`]) are obstacle boxes that move ([`crate::piston`]):
//! their particles are made at the start, all of them, lazy walls or not, and never by
//! tiles (a tile's particles would sit where the piston was).

use crate::geometry::BoxWalls;
use crate::neighbours::CellGrid;
use crate::particles::Particles;
use crate::piston::{MovingWalls, PistonMotion};
use crate::vector::Vector;
use std::sync::Arc;

pub use crate::polygon::PolygonWalls;
pub use crate::site::SiteWalls;
pub use crate::tiles::{Growth, Tile, tile_of};

/// One source of boundary particles.
#[derive(Clone, Debug)]
pub enum WallSource<const D: usize> {
    Box(BoxWalls<D>),
    Site(Arc<SiteWalls>),
    /// A 2-D polygon (a beach, a shore's section).
    Polygon(Arc<PolygonWalls>),
    /// A box moving rigidly along +x by its motion (made eagerly, see the module doc).
    Piston(BoxWalls<D>, PistonMotion),
}

/// Every boundary particle of a scene, as rules that make any tile of them on demand.
#[derive(Clone, Debug, Default)]
pub struct WallSet<const D: usize> {
    pub sources: Vec<WallSource<D>>,
}

impl<const D: usize> WallSet<D> {
    /// Makes every boundary particle.
    pub fn generate_all(&self, grid: &CellGrid<D>, out: &mut Particles<D>) {
        for s in &self.sources {
            match s {
                WallSource::Box(b) | WallSource::Piston(b, _) => b.generate_all(out),
                WallSource::Site(site) => site.generate_tiles(grid, &site.tiles(grid), out),
                WallSource::Polygon(p) => p.generate_all(out),
            }
        }
    }

    /// Makes every particle of the moving walls (what lazy walls make at the start besides
    /// the tiles).
    pub fn generate_moving(&self, out: &mut Particles<D>) {
        for s in &self.sources {
            if let WallSource::Piston(b, _) = s {
                b.generate_all(out);
            }
        }
    }

    /// The moving walls, by id range, for the solver.
    pub fn moving(&self) -> Vec<MovingWalls> {
        let piston = |s: &WallSource<D>| match s {
            WallSource::Piston(b, motion) => Some(MovingWalls { ids: b.ids(), motion: *motion }),
            _ => None,
        };
        self.sources.iter().filter_map(piston).collect()
    }

    /// Makes the boundary particles that lie in `tiles` (pistons: none).
    pub fn generate_tiles(&self, grid: &CellGrid<D>, tiles: &[Tile], out: &mut Particles<D>) {
        for s in &self.sources {
            match s {
                WallSource::Box(b) => {
                    for &t in tiles {
                        b.generate_tile(grid, t, out);
                    }
                }
                WallSource::Site(site) => site.generate_tiles(grid, tiles, out),
                WallSource::Polygon(p) => p.generate_tiles(grid, tiles, out),
                WallSource::Piston(..) => {}
            }
        }
    }

    /// Counts by kind of the particles [`WallSet::generate_tiles`] and
    /// [`WallSet::generate_moving`] (`Some`) or [`WallSet::generate_all`] (`None`) would make, a batch of tiles at a time, holding
    /// none of them (`eisph check` on scenes too large to build).
    pub fn count(&self, grid: &CellGrid<D>, tiles: Option<&[Tile]>) -> [usize; 3] {
        let mut counts = [0usize; 3];
        let mut scratch = Particles::default();
        let mut add = |ps: &mut Particles<D>| {
            for (c, n) in counts.iter_mut().zip(ps.count_by_kind()) {
                *c += n;
            }
            ps.clear();
        };
        for s in &self.sources {
            let all;
            let tiles = match (tiles, s) {
                (_, WallSource::Piston(b, _)) | (None, WallSource::Box(b)) => {
                    b.generate_all(&mut scratch);
                    add(&mut scratch);
                    continue;
                }
                (None, WallSource::Polygon(p)) => {
                    p.generate_all(&mut scratch);
                    add(&mut scratch);
                    continue;
                }
                (None, WallSource::Site(site)) => {
                    all = site.tiles(grid);
                    &all[..]
                }
                (Some(t), _) => t,
            };
            for batch in tiles.chunks(4096) {
                match s {
                    WallSource::Box(b) => batch.iter().for_each(|&t| b.generate_tile(grid, t, &mut scratch)),
                    WallSource::Site(site) => site.generate_tiles(grid, batch, &mut scratch),
                    WallSource::Polygon(p) => p.generate_tiles(grid, batch, &mut scratch),
                    WallSource::Piston(..) => {}
                }
                add(&mut scratch);
            }
        }
        counts
    }

    /// The analytic site, if the scene has one.
    pub fn site(&self) -> Option<&SiteWalls> {
        self.sources.iter().find_map(|s| match s {
            WallSource::Site(s) => Some(&**s),
            WallSource::Box(_) | WallSource::Polygon(_) | WallSource::Piston(..) => None,
        })
    }

    /// The centres of the extreme sites any source can make a particle at, per axis.
    pub fn site_extremes(&self) -> Option<(Vector<D>, Vector<D>)> {
        self.union(|s| match s {
            WallSource::Box(b) | WallSource::Piston(b, _) => b.site_extremes(),
            WallSource::Site(site) => plan_box(site.site_extremes()),
            WallSource::Polygon(p) => section_box(p.site_extremes()),
        })
    }

    /// The box of every particle the set can make [m].
    pub fn bounds(&self) -> Option<(Vector<D>, Vector<D>)> {
        self.union(|s| match s {
            WallSource::Box(b) | WallSource::Piston(b, _) => {
                let bb = b.bounds();
                (bb.min, bb.max)
            }
            WallSource::Site(site) => plan_box(site.bounds()),
            WallSource::Polygon(p) => section_box(p.bounds()),
        })
    }

    /// The smallest box holding `each` source's box.
    fn union(&self, each: impl Fn(&WallSource<D>) -> (Vector<D>, Vector<D>)) -> Option<(Vector<D>, Vector<D>)> {
        self.sources.iter().map(each).reduce(|(mut a, mut b), (lo, hi)| {
            for k in 0..D {
                a[k] = a[k].min(lo[k]);
                b[k] = b[k].max(hi[k]);
            }
            (a, b)
        })
    }
}

/// A polygon's 2-D box as a `D`-vector box (polygons exist in 2-D scenes only).
fn section_box<const D: usize>((lo, hi): ([f64; 2], [f64; 2])) -> (Vector<D>, Vector<D>) {
    (
        Vector::from_slice(&lo[..D.min(2)]).unwrap_or(Vector::ZERO),
        Vector::from_slice(&hi[..D.min(2)]).unwrap_or(Vector::ZERO),
    )
}

/// A site's 3-D box as a `D`-vector box (sites exist in 3-D scenes only).
fn plan_box<const D: usize>((lo, hi): ([f64; 3], [f64; 3])) -> (Vector<D>, Vector<D>) {
    (Vector::from_slice(&lo[..D]).unwrap_or(Vector::ZERO), Vector::from_slice(&hi[..D]).unwrap_or(Vector::ZERO))
}

/// The distance beyond r_c at which boundary particles can still change what a fluid
/// particle computes: R = 2 r_c + √D (L − 1) dx (module doc).
pub fn dependency_reach(support: f64, dx: f64, layers: usize, dim: usize) -> f64 {
    2.0 * support + (dim as f64).sqrt() * (layers.saturating_sub(1)) as f64 * dx
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Aabb;
    use crate::particles::Kind;
    use crate::site::tests::SolidBox;
    use eisph_geometry::{Bounds, Solid};
    use std::collections::HashMap;

    fn by_id(ps: &Particles<3>) -> HashMap<u64, (Kind, [f64; 3], u64)> {
        (0..ps.len()).map(|i| (ps.id[i], (ps.kind[i], ps.pos[i].0, ps.parent[i]))).collect()
    }

    fn grid(dx: f64) -> CellGrid<3> {
        let e = 2.8 * dx;
        CellGrid::covering(Vector::ZERO, e, Vector([-1.0; 3]), Vector([2.0; 3]))
    }

    #[test]
    fn tiles_make_exactly_the_whole_set() {
        let dx = 0.1;
        let layers = 3;
        let solids: Vec<Arc<dyn Solid>> = vec![
            Arc::new(SolidBox(Bounds { min: [0.2, 0.3, -0.2], max: [0.9, 0.8, 0.6] })),
            Arc::new(SolidBox(Bounds { min: [-0.5, -0.5, -1.0], max: [1.5, 1.5, 0.05] })),
        ];
        let site = Arc::new(SiteWalls::new(solids, dx, layers, [-0.3; 3], [1.2, 1.1, 1.0], 7));
        let tank = BoxWalls::tank(
            &Aabb { min: Vector([0.0, 0.0, 0.0]), max: Vector([1.0, 0.6, 0.5]) },
            dx,
            layers,
            site.end_id(),
        )
        .unwrap();
        let set = WallSet { sources: vec![WallSource::Site(site), WallSource::Box(tank)] };
        let g = grid(dx);
        let mut all = Particles::default();
        set.generate_all(&g, &mut all);
        let growth = Growth::new(&g, set.bounds());
        let mut tiles: Vec<Tile> = Vec::new();
        for i in 0..growth.dims()[0] {
            for j in 0..growth.dims()[1] {
                tiles.push([growth.t0()[0] + i as i64, growth.t0()[1] + j as i64]);
            }
        }
        let mut pieces = Particles::default();
        for chunk in tiles.chunks(5) {
            set.generate_tiles(&g, chunk, &mut pieces);
        }
        let (a, b) = (by_id(&all), by_id(&pieces));
        assert_eq!(all.len(), a.len(), "ids unique");
        assert_eq!(pieces.len(), b.len(), "no tile made twice");
        assert_eq!(a, b);
        assert!(all.len() > 1000);
    }
}
