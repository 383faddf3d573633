//! Containment: which fluid particles have gone through a wall or left the domain.
//!
//! Walls are the scene's boxes: a tank is the solid around its inner box (floor and sides,
//! open at the top), an obstacle the solid inside its box. A fluid centre is *behind* a
//! face when it is on the solid side of it, and *through* the wall when it is more than
//! dx/2 behind, past the wall particle layer that sits at dx/2 behind the face: there it is
//! among the wall particles. A centre above a tank's rim is not behind its side walls (it
//! went over them). The deepest centre behind any face is also measured: a sliding sheet
//! may graze a wall's face without passing its particles.
//!
//! Every run surveys its owned fluid after each step ([`Walls::survey`]); the ranks'
//! surveys are combined in rank order ([`Survey::combine`]), so the reported particle is
//! the same on any decomposition: the deepest through a wall, the lowest id on ties.

use crate::scene::{Scene, WallKind};
use crate::setup::Domain;
use eisph_physics::boundary::SiteWalls;
use eisph_physics::geometry::Aabb;
use eisph_physics::{Kind, Params, Particles, Vector};
use eisph_runtime::pool::on_pool;
use eisph_runtime::{Comm, CommError};
use rayon::ThreadPool;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::fmt;
use std::sync::Arc;

/// A wall face a fluid particle can be behind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Face {
    /// The floor (vertical axis) or a side wall (`max`: the one on the axis's far side).
    Tank {
        tank: usize,
        axis: usize,
        max: bool,
    },
    Obstacle(usize),
    /// A polygon wall (2-D), by its index among the polygons.
    Polygon(usize),
    /// A solid of the scene's site (terrain, building, mesh, or its closed sides).
    Site,
}

impl Face {
    /// E.g. "floor of tank 0", "x-max wall of tank 0", "face of obstacle 1" (indices count
    /// tanks and obstacles separately, in scene order).
    pub fn name(self, dim: usize) -> String {
        match self {
            Face::Tank { tank, axis, .. } if axis == dim - 1 => format!("floor of tank {tank}"),
            Face::Tank { tank, axis, max } => {
                format!("{}-{} wall of tank {tank}", axis_name(axis, dim), if max { "max" } else { "min" })
            }
            Face::Obstacle(o) => format!("face of obstacle {o}"),
            Face::Polygon(o) => format!("face of polygon {o}"),
            Face::Site => "a wall of the site (terrain, building, mesh or its sides)".to_string(),
        }
    }

    fn encode(self) -> [f64; 4] {
        match self {
            Face::Tank { tank, axis, max } => [0.0, tank as f64, axis as f64, f64::from(u8::from(max))],
            Face::Obstacle(o) => [1.0, o as f64, 0.0, 0.0],
            Face::Site => [2.0, 0.0, 0.0, 0.0],
            Face::Polygon(o) => [3.0, o as f64, 0.0, 0.0],
        }
    }

    fn decode(v: &[f64]) -> Self {
        if v[0] == 0.0 {
            Face::Tank { tank: v[1] as usize, axis: v[2] as usize, max: v[3] != 0.0 }
        } else if v[0] == 1.0 {
            Face::Obstacle(v[1] as usize)
        } else if v[0] == 3.0 {
            Face::Polygon(v[1] as usize)
        } else {
            Face::Site
        }
    }
}

/// `axis` of a `D`-dimensional scene as a letter (the last is z).
pub fn axis_name(axis: usize, dim: usize) -> &'static str {
    match (axis, dim) {
        (0, _) => "x",
        (1, 3) => "y",
        _ => "z",
    }
}

/// Where a fluid centre is with respect to the walls.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Place {
    Inside,
    /// `depth` [m] behind `face`.
    Behind {
        depth: f64,
        face: Face,
    },
    /// Outside a tank beyond its side wall, below the rim: it went over the wall.
    Beyond,
}

/// The scene's walls and domain box, for containment checks.
#[derive(Clone, Debug)]
pub struct Walls<const D: usize> {
    dx: f64,
    /// How thick the walls are: boundary layers × dx.
    thickness: f64,
    /// Inner faces of the tanks.
    tanks: Vec<Aabb<D>>,
    obstacles: Vec<Aabb<D>>,
    /// Polygon walls (2-D).
    polygons: Vec<eisph_physics::boundary::PolygonWalls>,
    site: Option<Arc<SiteWalls>>,
    domain: Domain<D>,
}

fn aabb<const D: usize>(min: &[f64], max: &[f64]) -> Aabb<D> {
    Aabb { min: Vector::from_slice(min).unwrap_or(Vector::ZERO), max: Vector::from_slice(max).unwrap_or(Vector::ZERO) }
}

/// A fluid particle through a wall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Offender {
    pub id: u64,
    pub pos: Vec<f64>,
    /// Distance of its centre behind the face [m].
    pub depth_m: f64,
    pub face: Face,
    /// The face by name.
    pub wall: String,
}

/// What a survey of fluid particles found.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Survey {
    /// Fluid centres more than dx/2 behind a wall face.
    pub through: usize,
    /// Fluid centres outside the domain box.
    pub outside: usize,
    /// The deepest fluid centre behind any face [m] (0: none behind).
    pub deepest_m: f64,
    /// The deepest particle through a wall (lowest id on ties).
    pub worst: Option<Offender>,
    /// Fluid centres outside a tank beyond its side walls, below the rim: they went over.
    pub over: usize,
    /// Ids of the particles through a wall, outside the domain and over a wall (this
    /// subdomain's; not part of [`Self::encode`]).
    pub ids_through: Vec<u64>,
    pub ids_outside: Vec<u64>,
    pub ids_over: Vec<u64>,
}

impl<const D: usize> Walls<D> {
    pub fn new(scene: &Scene, params: &Params, domain: Domain<D>, site: Option<Arc<SiteWalls>>) -> Self {
        let dx = params.dx;
        // The faces as built: a box edge that is not a whole number of dx has its far face
        // moved onto the lattice (SPHERIC Test 2's 3.22 m tank at dx = 0.04 m is 3.24 m
        // long), and its wall particles sit dx/2 behind that face, not the scene's.
        let walls = move |kind| {
            scene
                .walls
                .iter()
                .filter(move |w| w.kind == kind)
                .map(move |w| aabb::<D>(&w.min_m, &w.max_m).on_lattice(dx))
        };
        let layers = eisph_physics::geometry::wall_layers(params.kernel(D).support(), dx);
        Self {
            dx,
            thickness: layers as f64 * dx,
            tanks: walls(WallKind::Tank).collect(),
            obstacles: walls(WallKind::Obstacle).collect(),
            polygons: scene
                .walls
                .iter()
                .filter(|w| w.kind == WallKind::Polygon)
                .map(|w| crate::setup::polygon_walls(scene, w, dx, layers, 0))
                .collect(),
            site,
            domain,
        }
    }

    /// Where the centre `x` is: inside (in front of every face), behind a wall face —
    /// if it is outside every tank (below its rim), the nearest tank's deepest face; else
    /// the obstacle it is deepest in — or beyond a tank's side wall, farther out than the
    /// wall is thick: there it came over the rim (a centre crossing the wall would have
    /// been inside it, checked every step, first).
    pub fn locate(&self, x: Vector<D>) -> Place {
        self.locate_with(x, &mut Vec::new())
    }

    /// [`Self::locate`] with the scratch the site's point queries reuse.
    fn locate_with(&self, x: Vector<D>, scratch: &mut Vec<eisph_geometry::Interval>) -> Place {
        let mut nearest: Option<(f64, Face)> = None;
        let mut beyond = false;
        for (tank, b) in self.tanks.iter().enumerate() {
            let mut deepest = (b.min[D - 1] - x[D - 1], Face::Tank { tank, axis: D - 1, max: false });
            let mut side = f64::NEG_INFINITY;
            let below_rim = b.max[D - 1] - x[D - 1];
            if below_rim >= 0.0 {
                for axis in 0..D - 1 {
                    for (depth, max) in [(b.min[axis] - x[axis], false), (x[axis] - b.max[axis], true)] {
                        side = side.max(depth);
                        // in a side wall: behind its inner face or below its rim, the nearer
                        let depth = depth.min(below_rim);
                        if depth > deepest.0 {
                            deepest = (depth, Face::Tank { tank, axis, max });
                        }
                    }
                }
            }
            if deepest.0 <= 0.0 {
                nearest = None;
                beyond = false;
                break;
            }
            if side > self.thickness {
                beyond = true;
                continue;
            }
            if nearest.is_none_or(|n| deepest.0 < n.0) {
                nearest = Some(deepest);
            }
        }
        if let Some((depth, face)) = nearest {
            return Place::Behind { depth, face };
        }
        if beyond {
            return Place::Beyond;
        }
        let mut deepest: Option<(f64, Face)> = None;
        for (o, b) in self.obstacles.iter().enumerate() {
            let depth = (0..D).map(|k| (x[k] - b.min[k]).min(b.max[k] - x[k])).fold(f64::INFINITY, f64::min);
            if depth > 0.0 && deepest.is_none_or(|d| depth > d.0) {
                deepest = Some((depth, Face::Obstacle(o)));
            }
        }
        for (o, p) in self.polygons.iter().enumerate() {
            let depth = p.depth_inside([x[0], x[D - 1]], 2.0 * self.thickness);
            if depth > 0.0 && deepest.is_none_or(|d| depth > d.0) {
                deepest = Some((depth, Face::Polygon(o)));
            }
        }
        if deepest.is_none()
            && let Some(site) = &self.site
        {
            let depth = site.depth_inside([x[0], x[1], x[D - 1]], 2.0 * self.thickness, scratch);
            if depth > 0.0 {
                deepest = Some((depth, Face::Site));
            }
        }
        match deepest {
            Some((depth, face)) => Place::Behind { depth, face },
            None => Place::Inside,
        }
    }

    /// How far the centre `x` is behind a wall face [m], and which face ([`Self::locate`]).
    pub fn behind_face(&self, x: Vector<D>) -> Option<(f64, Face)> {
        match self.locate(x) {
            Place::Behind { depth, face } => Some((depth, face)),
            _ => None,
        }
    }

    /// How far beyond the wall layer (dx/2 behind the face) `x` is, and the face, if it is.
    pub fn through_wall(&self, x: Vector<D>) -> Option<(f64, Face)> {
        self.behind_face(x).filter(|(d, _)| *d > 0.5 * self.dx)
    }

    pub fn outside_domain(&self, x: Vector<D>) -> bool {
        (0..D).any(|k| x[k] < self.domain.lo[k] || x[k] > self.domain.hi[k])
    }

    /// Surveys the first `n` stored particles (a subdomain's owned ones); non-finite
    /// positions are left to the solver's own check.
    pub fn survey(&self, ps: &Particles<D>, n: usize) -> Survey {
        self.survey_range(ps, 0..n)
    }

    /// [`Self::survey`] in chunks on `pool`'s workers (the global pool without one), the
    /// chunks' surveys combined in storage order: the same survey, ids in the same order.
    pub fn survey_on(&self, ps: &Particles<D>, n: usize, pool: Option<&ThreadPool>) -> Survey {
        const CHUNK: usize = 8192;
        let survey = || {
            (0..n.div_ceil(CHUNK))
                .into_par_iter()
                .map(|k| self.survey_range(ps, k * CHUNK..((k + 1) * CHUNK).min(n)))
                .reduce(Survey::default, Survey::then)
        };
        on_pool((pool, true), |_| survey())
    }

    fn survey_range(&self, ps: &Particles<D>, range: std::ops::Range<usize>) -> Survey {
        let mut s = Survey::default();
        let mut scratch = Vec::new();
        for i in range {
            let x = ps.pos[i];
            if ps.kind[i] != Kind::Fluid || !x.is_finite() {
                continue;
            }
            if self.outside_domain(x) {
                s.outside += 1;
                s.ids_outside.push(ps.id[i]);
            }
            let (depth, face) = match self.locate_with(x, &mut scratch) {
                Place::Inside => continue,
                Place::Beyond => {
                    s.over += 1;
                    s.ids_over.push(ps.id[i]);
                    continue;
                }
                Place::Behind { depth, face } => (depth, face),
            };
            s.deepest_m = s.deepest_m.max(depth);
            if depth <= 0.5 * self.dx {
                continue;
            }
            s.through += 1;
            let id = ps.id[i];
            s.ids_through.push(id);
            let worse = s.worst.as_ref().is_none_or(|w| depth > w.depth_m || (depth == w.depth_m && id < w.id));
            if worse {
                s.worst = Some(Offender { id, pos: x.0.to_vec(), depth_m: depth, face, wall: face.name(D) });
            }
        }
        s
    }
}

impl Survey {
    /// Adds another subdomain's survey (counts add, the worse offender wins; ids are
    /// rank-local and stay out of it).
    pub fn combine(&mut self, other: Survey) {
        self.through += other.through;
        self.outside += other.outside;
        self.over += other.over;
        self.deepest_m = self.deepest_m.max(other.deepest_m);
        if let Some(o) = other.worst {
            let worse =
                self.worst.as_ref().is_none_or(|w| o.depth_m > w.depth_m || (o.depth_m == w.depth_m && o.id < w.id));
            if worse {
                self.worst = Some(o);
            }
        }
    }

    /// This survey followed by `later`'s, of the particles stored after this one's: as
    /// [`Self::combine`], with the ids appended.
    fn then(mut self, mut later: Survey) -> Survey {
        self.ids_through.append(&mut later.ids_through);
        self.ids_outside.append(&mut later.ids_outside);
        self.ids_over.append(&mut later.ids_over);
        self.combine(later);
        self
    }

    /// Flat encoding for a gather: counts, deepest, then the offender if any.
    pub fn encode(&self) -> Vec<u8> {
        let mut v = vec![self.through as f64, self.outside as f64, self.over as f64, self.deepest_m];
        if let Some(w) = &self.worst {
            v.push(f64::from_bits(w.id));
            v.push(w.depth_m);
            v.extend_from_slice(&w.face.encode());
            v.extend_from_slice(&w.pos);
        }
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    /// The inverse of [`Self::encode`] for a `dim`-dimensional scene.
    pub fn decode(bytes: &[u8], dim: usize) -> Option<Survey> {
        let v: Vec<f64> = bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        let mut s = Survey {
            through: *v.first()? as usize,
            outside: *v.get(1)? as usize,
            over: *v.get(2)? as usize,
            deepest_m: *v.get(3)?,
            ..Survey::default()
        };
        if v.len() > 4 {
            let rest = v.get(4..10 + dim)?;
            let face = Face::decode(&rest[2..6]);
            s.worst = Some(Offender {
                id: rest[0].to_bits(),
                depth_m: rest[1],
                face,
                wall: face.name(dim),
                pos: rest[6..].to_vec(),
            });
        }
        Some(s)
    }
}

/// The first step at which a fluid particle was through a wall.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FirstCrossing {
    pub step: u64,
    pub time_s: f64,
    pub particle: Offender,
}

/// What `summary.json` reports of a run's containment.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Containment {
    /// Distinct fluid particles that were through a wall after any step.
    pub fluid_through_walls: usize,
    /// Of them, still through at the end.
    pub fluid_through_walls_at_end: usize,
    /// Distinct fluid particles that were outside the domain box after any step.
    pub fluid_outside_domain: usize,
    /// Distinct fluid particles that went over a tank's side wall (outside it, farther
    /// than the wall is thick, below the rim) after any step.
    pub fluid_over_walls: usize,
    /// The deepest fluid centre behind any wall face over the run, in dx (through a wall
    /// beyond 0.5).
    pub deepest_behind_face_dx: f64,
    /// Particle-steps at which the wall guard limited a fluid particle's normal velocity
    /// (`eisph_physics::correction::pressure_acceleration`), and the largest count in one step.
    pub wall_guard_activations: u64,
    pub wall_guard_max_per_step: usize,
    pub first_through_wall: Option<FirstCrossing>,
}

/// A rank's running record of containment: its own ids, the combined figures.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct Tracker {
    ever_through: BTreeSet<u64>,
    ever_outside: BTreeSet<u64>,
    ever_over: BTreeSet<u64>,
    /// Combined over ranks: at the last step, deepest so far, the first crossing.
    pub last: Survey,
    pub deepest_m: f64,
    pub first: Option<FirstCrossing>,
    pub guarded: u64,
    pub guarded_max: usize,
}

impl Tracker {
    /// Notes this rank's `local` survey and the `combined` one of all ranks after `step`;
    /// true when this is the first step with a particle through a wall.
    pub fn record(&mut self, step: u64, time: f64, local: &Survey, combined: Survey, guarded: usize) -> bool {
        self.guarded += guarded as u64;
        self.guarded_max = self.guarded_max.max(guarded);
        self.ever_through.extend(&local.ids_through);
        self.ever_outside.extend(&local.ids_outside);
        self.ever_over.extend(&local.ids_over);
        self.deepest_m = self.deepest_m.max(combined.deepest_m);
        let first = self.first.is_none() && combined.worst.is_some();
        if first && let Some(particle) = combined.worst.clone() {
            self.first = Some(FirstCrossing { step, time_s: time, particle });
        }
        self.last = combined;
        first
    }

    /// This rank's ids ever through a wall, outside the domain and over a wall, for a
    /// gather.
    pub fn encode_ids(&self) -> Vec<u8> {
        let mut v = vec![self.ever_through.len() as u64, self.ever_outside.len() as u64];
        v.extend(&self.ever_through);
        v.extend(&self.ever_outside);
        v.extend(&self.ever_over);
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    /// The summary from every rank's [`Self::encode_ids`] (a particle that crossed on two
    /// ranks counts once).
    pub fn summary(&self, parts: &[Vec<u8>], dx: f64) -> Option<Containment> {
        let (through, outside, over) = union_of_ids(parts)?;
        Some(Containment {
            fluid_through_walls: through.len(),
            fluid_through_walls_at_end: self.last.through,
            fluid_outside_domain: outside.len(),
            fluid_over_walls: over.len(),
            deepest_behind_face_dx: self.deepest_m / dx,
            wall_guard_activations: self.guarded,
            wall_guard_max_per_step: self.guarded_max,
            first_through_wall: self.first.clone(),
        })
    }

    /// This tracker holding the ids of every rank's (`parts`, from [`Self::encode_ids`]):
    /// what rank 0 keeps in a checkpoint, so that a run continued on any number of ranks
    /// counts each particle once.
    pub fn merged(&self, parts: &[Vec<u8>]) -> Option<Tracker> {
        let (ever_through, ever_outside, ever_over) = union_of_ids(parts)?;
        Some(Tracker { ever_through, ever_outside, ever_over, ..self.clone() })
    }

    /// A tracker continued from a checkpoint's [`Self::merged`] on rank 0; the other ranks
    /// start with no ids of their own but the same combined figures.
    pub fn resumed(saved: Tracker, root: bool) -> Tracker {
        if root {
            saved
        } else {
            Tracker {
                ever_through: BTreeSet::new(),
                ever_outside: BTreeSet::new(),
                ever_over: BTreeSet::new(),
                ..saved
            }
        }
    }
}

/// The ids through walls, outside the domain and over walls of every rank's
/// [`Tracker::encode_ids`] (a particle that crossed on two ranks counts once).
fn union_of_ids(parts: &[Vec<u8>]) -> Option<(BTreeSet<u64>, BTreeSet<u64>, BTreeSet<u64>)> {
    let (mut through, mut outside, mut over) = (BTreeSet::new(), BTreeSet::new(), BTreeSet::new());
    for p in parts {
        let v: Vec<u64> = p.chunks_exact(8).map(|c| u64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        let (n, m) = (*v.first()? as usize, *v.get(1)? as usize);
        through.extend(v.get(2..2 + n)?);
        outside.extend(v.get(2 + n..2 + n + m)?);
        over.extend(v.get(2 + n + m..)?);
    }
    Some((through, outside, over))
}

/// Every rank's containment survey combined in rank order, on every rank (a gather and a
/// broadcast).
pub fn combine_surveys<C: Comm + ?Sized>(comm: &mut C, local: &Survey, dim: usize) -> Result<Survey, CommError> {
    if comm.size() == 1 {
        return Ok(local.clone());
    }
    let rank = comm.rank();
    let bad = || CommError::Other { rank, message: "combining containment surveys: bad message".into() };
    let combined = match comm.gather(local.encode())? {
        Some(parts) => {
            let mut all = Survey::default();
            for p in &parts {
                all.combine(Survey::decode(p, dim).ok_or_else(bad)?);
            }
            all.encode()
        }
        None => Vec::new(),
    };
    Survey::decode(&comm.broadcast(combined)?, dim).ok_or_else(bad)
}

impl fmt::Display for Offender {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let parts: Vec<String> = self.pos.iter().map(|v| format!("{v:.4}")).collect();
        write!(
            f,
            "fluid particle id {} at x = [{}], {:.4} m behind the {}",
            self.id,
            parts.join(", "),
            self.depth_m,
            self.wall
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn walls() -> Walls<2> {
        Walls {
            dx: 0.01,
            thickness: 0.03,
            tanks: vec![Aabb { min: Vector([0.0, 0.0]), max: Vector([0.73, 0.438]) }],
            obstacles: vec![Aabb { min: Vector([0.4, 0.0]), max: Vector([0.5, 0.1]) }],
            polygons: Vec::new(),
            site: None,
            domain: Domain { lo: Vector([-0.1, -0.1]), hi: Vector([0.83, 0.6]) },
        }
    }

    #[test]
    fn wall_layers_are_dx_half_behind_the_shipped_tank_faces() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/dam_break_2d.toml");
        let scene = Scene::load(&path).expect("shipped case");
        let dx = scene.simulation.dx_m;
        let domain = Domain { lo: Vector([-1.0, -1.0]), hi: Vector([2.0, 2.0]) };
        let walls = Walls::<2>::new(&scene, &crate::setup::params(&scene), domain, None);
        let at = |x: f64, z: f64| walls.through_wall(Vector([x, z]));
        assert_eq!(at(0.1, 0.1), None);
        assert_eq!(at(-0.49 * dx, 0.1), None, "in front of the wall layer");
        assert_eq!(at(0.1, 0.5), None, "above the tank is open");
        let (d, face) = at(-0.75 * dx, 0.1).expect("behind the x-min wall layer");
        assert!((d - 0.75 * dx).abs() < 1e-12 && face == Face::Tank { tank: 0, axis: 0, max: false });
        assert_eq!(face.name(2), "x-min wall of tank 0");
        let (_, face) = at(0.73 + 0.6 * dx, 0.1).expect("behind the x-max wall layer");
        assert_eq!(face.name(2), "x-max wall of tank 0");
        let (_, face) = at(-0.55 * dx, -2.0 * dx).expect("in the corner, deeper below the floor");
        assert_eq!(face.name(2), "floor of tank 0");
        assert!(walls.outside_domain(Vector([0.1, -1.5])) && !walls.outside_domain(Vector([0.1, 0.1])));
    }

    /// At a dx the tank's length is no whole multiple of (SPHERIC Test 2's 3.22 m at
    /// dx = 0.04 m: built 3.24 m long), the faces are where the code built the walls: every
    /// wall particle below the rim row (wall across the thickness, z = 0.98 m) sits dx/2
    /// behind a face (to rounding), and a
    /// fluid centre at the built face is in front of its wall layer.
    #[test]
    fn faces_follow_the_lattice_the_walls_are_built_on() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("cases/spheric_test2.toml");
        let mut scene = Scene::load(&path).expect("shipped case");
        scene.simulation.dx_m = 0.04;
        let dx = 0.04;
        let setup = crate::setup::build::<3>(&scene).expect("set-up");
        let walls = Walls::<3>::new(&scene, &setup.params, setup.domain, None);
        let ps = &setup.particles;
        // the x-max wall below its rim row (the rim is wall particles across the thickness)
        let x_max_wall =
            (0..ps.len()).filter(|&i| ps.kind[i] == Kind::Wall && ps.pos[i][0] > 3.0 && ps.pos[i][2] < 0.9);
        let wall_x = x_max_wall.map(|i| ps.pos[i][0]).fold(f64::MIN, f64::max);
        assert!((wall_x - (3.24 + 0.5 * dx)).abs() < 1e-9, "x-max wall layer at {wall_x}");
        let mut behind = 0;
        for i in (0..ps.len()).filter(|&i| ps.kind[i] == Kind::Wall && ps.pos[i][2] < 0.96) {
            if let Some((d, _)) = walls.behind_face(ps.pos[i]) {
                assert!(d <= 0.5 * dx + 1e-9, "wall particle {i} {d} m behind a face");
                behind += 1;
            }
        }
        assert!(behind > 0, "the wall particles are behind the faces");
        assert_eq!(walls.through_wall(Vector([3.24 + 0.45 * dx, 0.5, 0.3])), None, "in front of the wall layer");
        let (_, face) = walls.through_wall(Vector([3.24 + 0.55 * dx, 0.5, 0.3])).expect("behind the x-max wall layer");
        assert_eq!(face.name(3), "x-max wall of tank 0");
    }

    #[test]
    fn faces_and_wall_layers() {
        let w = walls();
        let dx = 0.01;
        assert_eq!(w.behind_face(Vector([0.1, 0.1])), None, "inside the tank");
        let (d, face) = w.behind_face(Vector([-0.3 * dx, 0.1])).expect("behind the x-min face");
        assert!((d - 0.3 * dx).abs() < 1e-12);
        assert_eq!(face.name(2), "x-min wall of tank 0");
        assert_eq!(w.through_wall(Vector([-0.3 * dx, 0.1])), None, "in front of the wall layer");
        let (_, face) = w.through_wall(Vector([0.73 + 0.6 * dx, 0.1])).expect("past the x-max wall layer");
        assert_eq!(face.name(2), "x-max wall of tank 0");
        let (_, face) = w.through_wall(Vector([0.3, -0.6 * dx])).expect("past the floor's wall layer");
        assert_eq!(face.name(2), "floor of tank 0");
        assert_eq!(w.behind_face(Vector([0.8, 0.5])), None, "over the rim, not through the wall");
        let Place::Behind { depth, face } = w.locate(Vector([0.73 + 0.02, 0.3])) else { panic!("in the x-max wall") };
        assert!((depth - 0.02).abs() < 1e-12 && face == Face::Tank { tank: 0, axis: 0, max: true });
        assert_eq!(
            w.locate(Vector([0.73 + 0.05, 0.3])),
            Place::Beyond,
            "outside the tank beyond its wall: it went over"
        );
        assert!(
            matches!(w.locate(Vector([0.3, -0.05])), Place::Behind { .. }),
            "below the floor is through it, however deep"
        );
        assert_eq!(w.locate(Vector([0.8, -0.05])), Place::Beyond, "fallen beside the tank, below its floor");
        let (d, face) = w.behind_face(Vector([0.45, 0.05])).expect("inside the obstacle");
        assert_eq!(face, Face::Obstacle(0));
        assert!((d - 0.05).abs() < 1e-12);
    }

    fn fluid(points: &[(u64, [f64; 2])]) -> Particles<2> {
        let mut ps = Particles::<2>::default();
        for &(id, x) in points {
            ps.push(eisph_physics::Particle {
                id,
                kind: Kind::Fluid,
                pos: Vector(x),
                vel: Vector::ZERO,
                rho: 1000.0,
                p: 0.0,
                parent: id,
            });
        }
        ps
    }

    #[test]
    fn surveys_combine_to_the_same_offender_in_any_order() {
        let w = walls();
        let points = [(7u64, [0.1, 0.1]), (5, [0.3, -0.02]), (3, [-0.02, 0.1]), (9, [0.3, -0.5])];
        let all = fluid(&points);
        let whole = w.survey(&all, all.len());
        assert_eq!((whole.through, whole.outside), (3, 1));
        assert_eq!(whole.worst.as_ref().map(|o| o.id), Some(9));
        // ids 3 and 5 are equally deep: the lower id is reported, whoever surveys it
        let shallow = fluid(&points[..3]);
        assert_eq!(w.survey(&shallow, 3).worst.map(|o| o.id), Some(3));
        let (a, b) = (fluid(&points[..2]), fluid(&points[2..]));
        for (first, second) in [(&a, &b), (&b, &a)] {
            let mut s = w.survey(first, first.len());
            let other = Survey::decode(&w.survey(second, second.len()).encode(), 2).expect("decodes");
            s.combine(other);
            assert_eq!(
                (s.through, s.outside, s.deepest_m, &s.worst),
                (whole.through, whole.outside, whole.deepest_m, &whole.worst)
            );
        }
    }

    #[test]
    fn a_survey_in_chunks_on_a_pool_is_the_serial_survey() {
        let w = walls();
        // 20 000 particles (three chunks), a few through, outside or over a wall, and
        // equally deep offenders in different chunks
        let points: Vec<(u64, [f64; 2])> = (0..20_000u64)
            .map(|k| {
                let x = match k % 997 {
                    0 => [0.3, -0.02],
                    1 => [-0.02, 0.1],
                    2 => [0.3, -0.5],
                    _ => [0.01 + 0.9 * (k as f64 / 20_000.0), 0.1],
                };
                (20_000 - k, x)
            })
            .collect();
        let all = fluid(&points);
        let serial = w.survey(&all, all.len());
        assert!(serial.through > 20 && serial.outside > 0, "the case has offenders: {serial:?}");
        let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().expect("pool");
        assert_eq!(w.survey_on(&all, all.len(), Some(&pool)), serial);
        assert_eq!(w.survey_on(&all, 5, None), w.survey(&all, 5));
    }
}
