//! Closed triangle meshes from STL as solids: buildings or structures given as CAD.
//!
//! # Loading and validation
//!
//! [`Mesh::load`] reads binary or ASCII STL through `stl_io`; [`Mesh::from_triangles`] takes
//! vertices and index triples directly. Either way the mesh is then validated:
//!
//! 1. it has triangles, every index names a vertex and every coordinate is finite;
//! 2. vertices with identical coordinates are merged (`-0` and `0` are the same) and vertices no
//!    triangle uses are dropped;
//! 3. degenerate triangles, of zero area (a repeated vertex or three collinear vertices, decided
//!    exactly), are dropped if the mesh is closed without them; if it is closed only with them,
//!    that is an error ([`MeshError::Degenerate`]);
//! 4. the mesh must be closed and consistently oriented: every undirected edge, collected and
//!    sorted, must belong to exactly two triangles that traverse it in opposite directions.
//!    Edges of one triangle only ([`MeshError::Open`]), of more than two
//!    ([`MeshError::NonManifold`]) and edges both triangles traverse the same way
//!    ([`MeshError::Misoriented`]) are counted and reported with one example edge.
//!
//! Whether the normals point outward or inward does not matter: the queries count parity.
//!
//! # Column queries
//!
//! Triangles are binned by their plan (x, y) bounding box into a uniform 2-D grid of buckets
//! (about one bucket per triangle, coarsened if large triangles would make the buckets hold
//! more than 16 entries per triangle on average). Triangles vertical in plan (zero plan area)
//! are never binned: a vertical line cannot cross them.
//!
//! [`Solid::column`] looks up the bucket of (x, y) and tests each of its triangles for whether
//! the vertical line through (x, y) crosses it. The test uses the three plan edge functions
//! (the 2-D orientation of edge start, edge end and query point), decided exactly: a floating
//! point filter with Shewchuk's error bound, and, when that cannot decide, the determinant's
//! six products summed as an exact floating-point expansion. A line exactly on an edge or
//! vertex in plan, as on lattices, is decided by simulation of simplicity: the point is taken
//! as nudged to (x + ε, y + ε²) for an infinitesimal ε > 0, so a zero edge function counts as
//! inside exactly when the edge's inward normal n has n_x > 0, or n_x = 0 and n_y > 0 (the
//! "top-left" rule of rasterisers). Both triangles sharing an edge see the same exact sign with
//! opposite inward normals, so the nudged line, which meets no edge and no vertex, crosses
//! exactly one of them (or, at a silhouette, both or neither), and a vertex counts for exactly
//! one triangle of its fan. The line therefore crosses a closed mesh an even number of times.
//!
//! The crossing height is interpolated on the triangle's plane at (x, y) itself, exactly the
//! vertices' height on a horizontal face, and clamped to the triangle's height range. The
//! heights are sorted and paired from the bottom into inside stretches `[z_enter, z_exit)`; a
//! stretch of zero length (two surfaces touching) is dropped. An odd number of crossings cannot
//! happen with a validated mesh; should it, the topmost crossing is dropped.

use std::collections::HashMap;
use std::fmt;
use std::fs::File;
use std::io::{self, BufReader, Read, Seek};
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::{Bounds, Interval, Solid};

/// Why a triangle mesh could not be loaded or is not a closed solid.
#[derive(Debug, Error)]
pub enum MeshError {
    /// The file could not be opened.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// The file is not STL, or is cut short.
    #[error("cannot parse {} as STL: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The error `stl_io` reported.
        source: io::Error,
    },
    /// The file was read but its mesh is not a valid solid.
    #[error("{}: {source}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with the mesh.
        source: Box<MeshError>,
    },
    /// There are no triangles.
    #[error("mesh has no triangles")]
    Empty,
    /// More vertices or triangles than 32-bit indices can address.
    #[error("mesh has {count} {what}, more than the {} supported", u32::MAX)]
    TooLarge {
        /// `"vertices"` or `"triangles"`.
        what: &'static str,
        /// How many there are.
        count: usize,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {index} has a non-finite coordinate: {}", point(vertex))]
    NonFinite {
        /// Index of the vertex, counted from 0.
        index: usize,
        /// Its coordinates.
        vertex: [f64; 3],
    },
    /// A triangle names a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {index}, but there are only {count} vertices")]
    IndexOutOfRange {
        /// Index of the triangle, counted from 0.
        triangle: usize,
        /// The vertex index it names.
        index: u32,
        /// The number of vertices.
        count: usize,
    },
    /// Zero-area triangles that the mesh needs to be closed.
    #[error(
        "mesh has {count} zero-area {} and is not closed without them, e.g. {}, {}, {}",
        plural(*count, "triangle", "triangles"),
        point(&corners[0]),
        point(&corners[1]),
        point(&corners[2])
    )]
    Degenerate {
        /// Number of zero-area triangles.
        count: usize,
        /// The corners of one of them.
        corners: [[f64; 3]; 3],
    },
    /// Some edges belong to one triangle only: the mesh has holes.
    #[error(
        "mesh is not closed: {count} {} to one triangle only, e.g. {}–{}",
        plural(*count, "edge belongs", "edges belong"),
        point(a),
        point(b)
    )]
    Open {
        /// Number of such edges.
        count: usize,
        /// One end of an example edge.
        a: [f64; 3],
        /// Its other end.
        b: [f64; 3],
    },
    /// Some edges are shared by more than two triangles.
    #[error(
        "mesh is not a manifold surface: {count} {} by more than two triangles, e.g. {}–{}",
        plural(*count, "edge is shared", "edges are shared"),
        point(a),
        point(b)
    )]
    NonManifold {
        /// Number of such edges.
        count: usize,
        /// One end of an example edge.
        a: [f64; 3],
        /// Its other end.
        b: [f64; 3],
    },
    /// Some edges are traversed in the same direction by both their triangles: a triangle is
    /// flipped.
    #[error(
        "mesh is not consistently oriented: {count} {} in the same direction by both their triangles \
         (a triangle is flipped), e.g. {}–{}",
        plural(*count, "edge is traversed", "edges are traversed"),
        point(a),
        point(b)
    )]
    Misoriented {
        /// Number of such edges.
        count: usize,
        /// One end of an example edge.
        a: [f64; 3],
        /// Its other end.
        b: [f64; 3],
    },
}

fn point(p: &[f64; 3]) -> String {
    format!("({}, {}, {})", p[0], p[1], p[2])
}

fn plural(count: usize, one: &'static str, many: &'static str) -> &'static str {
    if count == 1 { one } else { many }
}

/// A closed, consistently oriented triangle mesh, with its triangles binned in plan for
/// column queries (see the [module documentation](self)).
#[derive(Clone)]
pub struct Mesh {
    vertices: Vec<[f64; 3]>,
    triangles: Vec<[u32; 3]>,
    /// Sign of each triangle's plan orientation: 1 counter-clockwise, -1 clockwise seen from
    /// above, 0 vertical in plan.
    plan_sign: Vec<i8>,
    bounds: Bounds,
    grid: Grid,
}

impl fmt::Debug for Mesh {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Mesh")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .field("bounds", &self.bounds)
            .finish_non_exhaustive()
    }
}

impl Mesh {
    /// Reads a binary or ASCII STL file and validates it as a closed solid. Errors name the
    /// file.
    pub fn load(path: &Path) -> Result<Mesh, MeshError> {
        let file = File::open(path).map_err(|source| MeshError::Io { path: path.to_path_buf(), source })?;
        Self::read(&mut BufReader::new(file), path)
    }

    /// Reads STL from `reader`; `path` only names the source in errors.
    fn read<R: Read + Seek>(reader: &mut R, path: &Path) -> Result<Mesh, MeshError> {
        let stl = stl_io::read_stl(reader).map_err(|source| MeshError::Parse { path: path.to_path_buf(), source })?;
        let invalid = |source| MeshError::Invalid { path: path.to_path_buf(), source: Box::new(source) };
        let vertices: Vec<[f64; 3]> = stl.vertices.iter().map(|v| v.0.map(f64::from)).collect();
        let too_large = || MeshError::TooLarge { what: "vertices", count: stl.vertices.len() };
        let triangles = stl
            .faces
            .iter()
            .map(|face| {
                let [a, b, c] = face.vertices.map(u32::try_from);
                Ok([a.map_err(|_| too_large())?, b.map_err(|_| too_large())?, c.map_err(|_| too_large())?])
            })
            .collect::<Result<Vec<_>, MeshError>>()
            .map_err(invalid)?;
        Self::from_triangles(vertices, triangles).map_err(invalid)
    }

    /// Validates vertices and index triples as a closed solid (see the
    /// [module documentation](self)) and bins them for column queries.
    pub fn from_triangles(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Result<Mesh, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if u32::try_from(triangles.len()).is_err() {
            return Err(MeshError::TooLarge { what: "triangles", count: triangles.len() });
        }
        if let Some((index, &vertex)) = vertices.iter().enumerate().find(|(_, v)| v.iter().any(|c| !c.is_finite())) {
            return Err(MeshError::NonFinite { index, vertex });
        }
        for (triangle, corners) in triangles.iter().enumerate() {
            if let Some(&index) = corners.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(MeshError::IndexOutOfRange { triangle, index, count: vertices.len() });
            }
        }
        let (vertices, triangles) = compact(&vertices, &triangles);
        let degenerate: Vec<bool> = triangles.iter().map(|t| is_degenerate(&vertices, t)).collect();
        let kept: Vec<[u32; 3]> = triangles.iter().zip(&degenerate).filter(|&(_, &d)| !d).map(|(&t, _)| t).collect();
        let dropped = triangles.len() - kept.len();
        let closed = check_closed(&vertices, &kept);
        if dropped > 0 && (kept.is_empty() || (closed.is_err() && check_closed(&vertices, &triangles).is_ok())) {
            let first = degenerate.iter().position(|&d| d).unwrap_or_default();
            let corners = triangles[first].map(|i| vertices[i as usize]);
            return Err(MeshError::Degenerate { count: dropped, corners });
        }
        closed?;
        let (vertices, triangles) = compact(&vertices, &kept);
        Ok(Self::assemble(vertices, triangles))
    }

    /// The mesh scaled about the origin and then shifted: x' = scale·x + offset. A negative
    /// scale mirrors the mesh through the origin, which keeps it closed; a zero or non-finite
    /// scale leaves a mesh that fills nothing.
    pub fn transformed(self, scale: f64, offset: [f64; 3]) -> Mesh {
        let vertices =
            self.vertices.iter().map(|v| [0, 1, 2].map(|k| positive_zero(scale * v[k] + offset[k]))).collect();
        Self::assemble(vertices, self.triangles)
    }

    /// The merged vertices, each used by some triangle.
    pub fn vertices(&self) -> &[[f64; 3]] {
        &self.vertices
    }

    /// The triangles as indices into [`Mesh::vertices`], degenerate ones dropped.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Builds the query structures of an already validated mesh.
    fn assemble(vertices: Vec<[f64; 3]>, triangles: Vec<[u32; 3]>) -> Mesh {
        let mut bounds = Bounds { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };
        for v in &vertices {
            for (k, &c) in v.iter().enumerate() {
                bounds.min[k] = bounds.min[k].min(c);
                bounds.max[k] = bounds.max[k].max(c);
            }
        }
        let plan_sign: Vec<i8> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| plan(vertices[i as usize]));
                orient2d(a, b, c)
            })
            .collect();
        let grid = Grid::new(&vertices, &triangles, &plan_sign, &bounds);
        Mesh { vertices, triangles, plan_sign, bounds, grid }
    }

    /// The height at which the vertical line through `p` crosses triangle `t`, if it does
    /// under the tie-breaking rule of the module documentation.
    fn crossing(&self, t: usize, p: [f64; 2]) -> Option<f64> {
        let s = self.plan_sign[t];
        let [a, b, c] = self.triangles[t].map(|i| self.vertices[i as usize]);
        for k in 0..2 {
            if p[k] < a[k].min(b[k]).min(c[k]) || p[k] > a[k].max(b[k]).max(c[k]) {
                return None;
            }
        }
        let (pa, pb, pc) = (plan(a), plan(b), plan(c));
        for (u, v) in [(pa, pb), (pb, pc), (pc, pa)] {
            let side = orient2d(u, v, p) * s;
            if side < 0 || (side == 0 && !owns_edge(u, v, s)) {
                return None;
            }
        }
        Some(height(a, b, c, p))
    }

    /// Number of buckets and of bucket entries (for tests of the acceleration structure).
    #[cfg(test)]
    fn bucket_load(&self) -> (usize, usize) {
        (self.grid.n[0] * self.grid.n[1], self.grid.items.len())
    }
}

impl Solid for Mesh {
    fn column(&self, x: f64, y: f64, out: &mut Vec<Interval>) {
        let b = &self.bounds;
        if !(x >= b.min[0] && x <= b.max[0] && y >= b.min[1] && y <= b.max[1]) {
            return;
        }
        let start = out.len();
        for &t in self.grid.bucket(x, y) {
            if let Some(z) = self.crossing(t as usize, [x, y]) {
                out.push(Interval { lo: z, hi: z });
            }
        }
        pair_crossings(out, start);
    }

    fn bounds(&self) -> Bounds {
        self.bounds
    }
}

/// Sorts the crossing heights stored as `lo` of `out[start..]` and replaces them by the inside
/// stretches between consecutive pairs, dropping empty stretches and an unmatched top crossing.
fn pair_crossings(out: &mut Vec<Interval>, start: usize) {
    out[start..].sort_unstable_by(|a, b| a.lo.total_cmp(&b.lo));
    let paired = start + (out.len() - start) / 2 * 2;
    let mut write = start;
    for k in (start..paired).step_by(2) {
        let (lo, hi) = (out[k].lo, out[k + 1].lo);
        if lo < hi {
            out[write] = Interval { lo, hi };
            write += 1;
        }
    }
    out.truncate(write);
}

/// Triangles binned by plan bounding box into a uniform grid of buckets, stored compressed:
/// bucket `i + n[0]·j` holds `items[start[b]..start[b + 1]]`.
#[derive(Clone, Debug)]
struct Grid {
    origin: [f64; 2],
    /// Buckets per metre along x and y.
    inv_cell: [f64; 2],
    n: [usize; 2],
    start: Vec<usize>,
    items: Vec<u32>,
}

impl Grid {
    /// Average number of bucket entries per binned triangle above which the grid is coarsened.
    const ENTRIES_PER_TRIANGLE: usize = 16;

    fn new(vertices: &[[f64; 3]], triangles: &[[u32; 3]], plan_sign: &[i8], bounds: &Bounds) -> Grid {
        let boxes: Vec<(u32, [f64; 4])> = triangles
            .iter()
            .zip(plan_sign)
            .enumerate()
            .filter(|&(_, (_, &s))| s != 0)
            .map(|(t, (corners, _))| {
                let [a, b, c] = corners.map(|i| vertices[i as usize]);
                let lo = |k: usize| a[k].min(b[k]).min(c[k]);
                let hi = |k: usize| a[k].max(b[k]).max(c[k]);
                (t as u32, [lo(0), lo(1), hi(0), hi(1)])
            })
            .collect();
        let origin = [bounds.min[0], bounds.min[1]];
        let extent = [bounds.max[0] - origin[0], bounds.max[1] - origin[1]];
        let mut grid = Grid { origin, inv_cell: [0.0; 2], n: [1, 1], start: Vec::new(), items: Vec::new() };
        if !boxes.is_empty() && extent[0] > 0.0 && extent[1] > 0.0 && extent.iter().all(|e| e.is_finite()) {
            let target = boxes.len() as f64;
            let nx = (target * extent[0] / extent[1]).sqrt().round().clamp(1.0, target);
            let ny = (target / nx).round().clamp(1.0, target);
            grid.n = [nx as usize, ny as usize];
            let budget = Self::ENTRIES_PER_TRIANGLE * boxes.len();
            loop {
                grid.inv_cell = [grid.n[0] as f64 / extent[0], grid.n[1] as f64 / extent[1]];
                let entries: usize = boxes
                    .iter()
                    .map(|(_, r)| grid.cells(r).iter().map(|(lo, hi)| hi - lo + 1).product::<usize>())
                    .sum();
                if entries <= budget || grid.n == [1, 1] {
                    break;
                }
                grid.n = grid.n.map(|n| n.div_ceil(2));
            }
        }
        let buckets = grid.n[0] * grid.n[1];
        let mut count = vec![0usize; buckets + 1];
        for (_, r) in &boxes {
            grid.for_each_bucket(r, |b| count[b + 1] += 1);
        }
        for b in 0..buckets {
            count[b + 1] += count[b];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; count[buckets]];
        for (t, r) in &boxes {
            grid.for_each_bucket(r, |b| {
                items[fill[b]] = *t;
                fill[b] += 1;
            });
        }
        grid.start = count;
        grid.items = items;
        grid
    }

    /// The bucket index along `axis` of coordinate `x`, clamped to the grid.
    fn cell(&self, x: f64, axis: usize) -> usize {
        let t = ((x - self.origin[axis]) * self.inv_cell[axis]).floor();
        (t.max(0.0) as usize).min(self.n[axis] - 1)
    }

    /// The inclusive bucket ranges along x and y of a plan box `[x_lo, y_lo, x_hi, y_hi]`.
    fn cells(&self, r: &[f64; 4]) -> [(usize, usize); 2] {
        [(self.cell(r[0], 0), self.cell(r[2], 0)), (self.cell(r[1], 1), self.cell(r[3], 1))]
    }

    fn for_each_bucket(&self, r: &[f64; 4], mut f: impl FnMut(usize)) {
        let [(i0, i1), (j0, j1)] = self.cells(r);
        for j in j0..=j1 {
            for i in i0..=i1 {
                f(i + self.n[0] * j);
            }
        }
    }

    /// The triangles binned in the bucket of plan point (x, y).
    fn bucket(&self, x: f64, y: f64) -> &[u32] {
        let b = self.cell(x, 0) + self.n[0] * self.cell(y, 1);
        &self.items[self.start[b]..self.start[b + 1]]
    }
}

/// Merges vertices with identical coordinates and drops unused ones; vertices are renumbered
/// in order of first use.
fn compact(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let mut index: HashMap<[u64; 3], u32> = HashMap::with_capacity(triangles.len() / 2 + 3);
    let mut merged = Vec::new();
    let remapped = triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let v = vertices[i as usize].map(positive_zero);
                *index.entry(v.map(f64::to_bits)).or_insert_with(|| {
                    merged.push(v);
                    (merged.len() - 1) as u32
                })
            })
        })
        .collect();
    (merged, remapped)
}

fn positive_zero(c: f64) -> f64 {
    if c == 0.0 { 0.0 } else { c }
}

fn plan(v: [f64; 3]) -> [f64; 2] {
    [v[0], v[1]]
}

/// Whether a triangle has zero area: a repeated vertex or three collinear vertices, exactly.
fn is_degenerate(vertices: &[[f64; 3]], t: &[u32; 3]) -> bool {
    if t[0] == t[1] || t[1] == t[2] || t[2] == t[0] {
        return true;
    }
    let [a, b, c] = t.map(|i| vertices[i as usize]);
    (0..3).all(|k| {
        let (u, v) = (k, (k + 1) % 3);
        orient2d([a[u], a[v]], [b[u], b[v]], [c[u], c[v]]) == 0
    })
}

/// Checks that every undirected edge belongs to exactly two triangles traversing it in
/// opposite directions; reports the first failing kind with its count and the first such edge
/// in index order.
fn check_closed(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Result<(), MeshError> {
    let mut edges: Vec<(u32, u32, bool)> = Vec::with_capacity(3 * triangles.len());
    for t in triangles {
        for k in 0..3 {
            let (u, v) = (t[k], t[(k + 1) % 3]);
            if u != v {
                edges.push((u.min(v), u.max(v), u < v));
            }
        }
    }
    edges.sort_unstable();
    #[derive(Default)]
    struct Tally {
        count: usize,
        example: Option<(u32, u32)>,
    }
    impl Tally {
        fn add(&mut self, edge: &(u32, u32, bool)) {
            self.count += 1;
            self.example.get_or_insert((edge.0, edge.1));
        }
    }
    let (mut open, mut non_manifold, mut misoriented) = (Tally::default(), Tally::default(), Tally::default());
    for group in edges.chunk_by(|e, f| (e.0, e.1) == (f.0, f.1)) {
        match group.len() {
            1 => open.add(&group[0]),
            2 if group[0].2 == group[1].2 => misoriented.add(&group[0]),
            2 => {}
            _ => non_manifold.add(&group[0]),
        }
    }
    let ends = |(a, b): (u32, u32)| (vertices[a as usize], vertices[b as usize]);
    if let Some((a, b)) = open.example.map(ends) {
        return Err(MeshError::Open { count: open.count, a, b });
    }
    if let Some((a, b)) = non_manifold.example.map(ends) {
        return Err(MeshError::NonManifold { count: non_manifold.count, a, b });
    }
    if let Some((a, b)) = misoriented.example.map(ends) {
        return Err(MeshError::Misoriented { count: misoriented.count, a, b });
    }
    Ok(())
}

/// Whether a triangle of plan orientation `s` counts the query point when it lies exactly on
/// its edge `u → v`: when the point nudged by (ε, ε²) is on the inner side, that is when the
/// inward normal s·(u_y − v_y, v_x − u_x) has n_x > 0, or n_x = 0 and n_y > 0.
fn owns_edge(u: [f64; 2], v: [f64; 2], s: i8) -> bool {
    let normal_x = s * compare(u[1], v[1]);
    if normal_x != 0 {
        return normal_x > 0;
    }
    s * compare(v[0], u[0]) > 0
}

fn compare(a: f64, b: f64) -> i8 {
    if a > b {
        1
    } else if a < b {
        -1
    } else {
        0
    }
}

/// Height of triangle (a, b, c)'s plane above plan point `p`, by barycentric interpolation
/// relative to `a` (exact on a horizontal triangle), clamped to the triangle's height range.
fn height(a: [f64; 3], b: [f64; 3], c: [f64; 3], p: [f64; 2]) -> f64 {
    let area = |u: [f64; 3], v: [f64; 3]| (u[0] - p[0]) * (v[1] - p[1]) - (u[1] - p[1]) * (v[0] - p[0]);
    let (wa, wb, wc) = (area(b, c), area(c, a), area(a, b));
    let z = a[2] + (wb * (b[2] - a[2]) + wc * (c[2] - a[2])) / (wa + wb + wc);
    let (lo, hi) = (a[2].min(b[2]).min(c[2]), a[2].max(b[2]).max(c[2]));
    if z.is_finite() { z.clamp(lo, hi) } else { (a[2] + b[2] + c[2]) / 3.0 }
}

/// Relative error bound of the floating-point orientation determinant (Shewchuk's
/// `ccwerrboundA`, with ε = 2⁻⁵³).
const ORIENT_BOUND: f64 = (3.0 + 16.0 * (f64::EPSILON / 2.0)) * (f64::EPSILON / 2.0);

/// Sign of the orientation of plan points (a, b, c), exactly: 1 counter-clockwise, -1
/// clockwise, 0 collinear (also for non-finite input).
fn orient2d(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let left = (a[0] - c[0]) * (b[1] - c[1]);
    let right = (a[1] - c[1]) * (b[0] - c[0]);
    let det = left - right;
    let bound = ORIENT_BOUND * (left.abs() + right.abs());
    if det > bound {
        1
    } else if -det > bound {
        -1
    } else {
        orient2d_exact(a, b, c)
    }
}

/// The determinant a_x b_y − a_x c_y − c_x b_y − a_y b_x + a_y c_x + c_y b_x as an exact sum:
/// each product split into its rounded value and exact error (by a fused multiply-add), all
/// twelve summed into a nonoverlapping expansion whose largest component has the sign.
fn orient2d_exact(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> i8 {
    let products = [(a[0], b[1]), (-a[0], c[1]), (-c[0], b[1]), (-a[1], b[0]), (a[1], c[0]), (c[1], b[0])];
    let mut sum = Expansion { parts: [0.0; 12], len: 0 };
    for (p, q) in products {
        let x = p * q;
        sum.add(p.mul_add(q, -x));
        sum.add(x);
    }
    sum.sign()
}

/// An exact sum of floats: nonzero, nonoverlapping components in increasing magnitude.
struct Expansion {
    parts: [f64; 12],
    len: usize,
}

impl Expansion {
    /// Adds `b` exactly (Shewchuk's grow-expansion with zero elimination); at most twelve
    /// additions.
    fn add(&mut self, b: f64) {
        let mut q = b;
        let mut len = 0;
        for i in 0..self.len {
            let (s, e) = two_sum(q, self.parts[i]);
            q = s;
            if e != 0.0 {
                self.parts[len] = e;
                len += 1;
            }
        }
        if q != 0.0 {
            self.parts[len] = q;
            len += 1;
        }
        self.len = len;
    }

    fn sign(&self) -> i8 {
        match self.len {
            0 => 0,
            n => compare(self.parts[n - 1], 0.0),
        }
    }
}

/// `a + b` as its rounded value and exact error (Knuth).
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bv = s - a;
    let av = s - bv;
    (s, (a - av) + (b - bv))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fmt::Write as _;
    use std::io::Cursor;

    fn column(mesh: &Mesh, x: f64, y: f64) -> Vec<Interval> {
        let mut out = Vec::new();
        mesh.column(x, y, &mut out);
        out
    }

    fn iv(lo: f64, hi: f64) -> Interval {
        Interval { lo, hi }
    }

    /// `lo + (hi − lo)·i/n`, exactly `lo` and `hi` at the ends.
    fn lerp(lo: f64, hi: f64, i: usize, n: usize) -> f64 {
        match i {
            0 => lo,
            _ if i == n => hi,
            _ => lo + (hi - lo) * i as f64 / n as f64,
        }
    }

    type Soup = (Vec<[f64; 3]>, Vec<[u32; 3]>);

    /// The box [min, max], outward oriented, each face cut into n × n squares and each square
    /// into two triangles along the diagonal `diagonal()` picks (true: from its (0, 0) corner).
    /// Every triangle has its own three vertices; `from_triangles` merges them.
    fn box_soup(min: [f64; 3], max: [f64; 3], n: usize, mut diagonal: impl FnMut() -> bool) -> Soup {
        let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
        for k in 0..3 {
            let (u, v) = ((k + 1) % 3, (k + 2) % 3);
            for outward in [false, true] {
                for i in 0..n {
                    for j in 0..n {
                        let corner = |di: usize, dj: usize| {
                            let mut p = [0.0; 3];
                            p[k] = if outward { max[k] } else { min[k] };
                            p[u] = lerp(min[u], max[u], i + di, n);
                            p[v] = lerp(min[v], max[v], j + dj, n);
                            p
                        };
                        // Counter-clockwise about +e_k, since e_u × e_v = e_k.
                        let quad = [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)];
                        let halves = if diagonal() { [[0, 1, 2], [0, 2, 3]] } else { [[0, 1, 3], [1, 2, 3]] };
                        for h in halves {
                            let h = if outward { h } else { [h[0], h[2], h[1]] };
                            let base = vertices.len() as u32;
                            vertices.extend(h.map(|c| quad[c]));
                            triangles.push([base, base + 1, base + 2]);
                        }
                    }
                }
            }
        }
        (vertices, triangles)
    }

    fn unit_cube() -> Soup {
        box_soup([0.0; 3], [1.0; 3], 1, || true)
    }

    /// The unit cube with every face a fan of four triangles around the face's centre.
    fn fan_cube() -> Soup {
        let (mut vertices, mut triangles) = (Vec::new(), Vec::new());
        for k in 0..3 {
            let (u, v) = ((k + 1) % 3, (k + 2) % 3);
            for outward in [false, true] {
                let at = |pu: f64, pv: f64| {
                    let mut p = [0.0; 3];
                    p[k] = if outward { 1.0 } else { 0.0 };
                    p[u] = pu;
                    p[v] = pv;
                    p
                };
                let ring = [at(0.0, 0.0), at(1.0, 0.0), at(1.0, 1.0), at(0.0, 1.0)];
                for i in 0..4 {
                    let t = [ring[i], ring[(i + 1) % 4], at(0.5, 0.5)];
                    let t = if outward { t } else { [t[0], t[2], t[1]] };
                    let base = vertices.len() as u32;
                    vertices.extend(t);
                    triangles.push([base, base + 1, base + 2]);
                }
            }
        }
        (vertices, triangles)
    }

    /// The octahedron with vertices ±e_x, ±e_y, ±e_z, outward oriented.
    fn octahedron() -> Soup {
        let vertices = vec![
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        let mut triangles = Vec::new();
        for sx in [0, 1] {
            for sy in [2, 3] {
                for sz in [4, 5] {
                    let negatives = sx + (sy - 2) + (sz - 4);
                    triangles.push(if negatives % 2 == 0 { [sx, sy, sz] } else { [sx, sz, sy] });
                }
            }
        }
        (vertices, triangles)
    }

    fn mesh((vertices, triangles): Soup) -> Mesh {
        Mesh::from_triangles(vertices, triangles).expect("valid mesh")
    }

    fn concat((mut vertices, mut triangles): Soup, (more_vertices, more_triangles): Soup) -> Soup {
        let base = vertices.len() as u32;
        vertices.extend(more_vertices);
        triangles.extend(more_triangles.iter().map(|t| t.map(|i| i + base)));
        (vertices, triangles)
    }

    fn flipped((vertices, triangles): Soup) -> Soup {
        (vertices, triangles.iter().map(|t| [t[0], t[2], t[1]]).collect())
    }

    /// A small deterministic generator (xorshift64*).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }

        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    fn temp_path(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("eisph-mesh-{}-{name}", std::process::id()))
    }

    fn ascii_stl((vertices, triangles): &Soup) -> String {
        let mut text = String::from("solid cube\n");
        for t in triangles {
            text.push_str("  facet normal 0 0 0\n    outer loop\n");
            for &i in t {
                let v = vertices[i as usize];
                writeln!(text, "      vertex {} {} {}", v[0], v[1], v[2]).unwrap();
            }
            text.push_str("    endloop\n  endfacet\n");
        }
        text.push_str("endsolid cube\n");
        text
    }

    fn binary_stl((vertices, triangles): &Soup) -> Vec<u8> {
        let facets: Vec<stl_io::Triangle> = triangles
            .iter()
            .map(|t| stl_io::Triangle {
                normal: stl_io::Normal::new([0.0; 3]),
                vertices: t.map(|i| stl_io::Vertex::new(vertices[i as usize].map(|c| c as f32))),
            })
            .collect();
        let mut bytes = Vec::new();
        stl_io::write_stl(&mut bytes, facets.iter()).unwrap();
        bytes
    }

    fn assert_unit_cube(mesh: &Mesh) {
        assert_eq!(mesh.triangles().len(), 12);
        assert_eq!(mesh.vertices().len(), 8);
        assert_eq!(mesh.bounds(), Bounds { min: [0.0; 3], max: [1.0; 3] });
        assert_eq!(column(mesh, 0.5, 0.5), [iv(0.0, 1.0)]);
        assert_eq!(column(mesh, 0.25, 0.75), [iv(0.0, 1.0)]);
        assert!(column(mesh, 1.5, 0.5).is_empty());
        assert!(column(mesh, 0.5, -0.5).is_empty());
    }

    #[test]
    fn orientation_is_exact_where_floating_point_is_not() {
        // p = (0.5 + i·u, 0.5 + j·u) against the line y = x through (12, 12) and (24, 24):
        // the determinant is 12·(p_y − p_x), so its sign is that of j − i.
        let u = 0.5f64.next_up() - 0.5;
        let mut naive_wrong = 0;
        for i in -8i32..=8 {
            for j in -8i32..=8 {
                let p = [0.5 + i as f64 * u, 0.5 + j as f64 * u];
                let expected = (j - i).signum() as i8;
                assert_eq!(orient2d(p, [12.0, 12.0], [24.0, 24.0]), expected, "i = {i}, j = {j}");
                assert_eq!(orient2d([12.0, 12.0], [24.0, 24.0], p), expected);
                assert_eq!(orient2d([24.0, 24.0], [12.0, 12.0], p), -expected);
                let naive = (p[0] - 24.0) * (12.0 - 24.0) - (p[1] - 24.0) * (12.0 - 24.0);
                if compare(naive, 0.0) != expected {
                    naive_wrong += 1;
                }
            }
        }
        assert!(naive_wrong > 0, "the test points should defeat the naive determinant");
        assert_eq!(orient2d([0.0, 0.0], [1.0, 0.0], [0.0, 1.0]), 1);
        assert_eq!(orient2d([0.0, 0.0], [1.0, 0.0], [2.0, 0.0]), 0);
        assert_eq!(orient2d([0.0, 0.0], [f64::NAN, 0.0], [0.0, 1.0]), 0);
    }

    #[test]
    fn ascii_stl_file_loads_as_the_unit_cube() {
        let path = temp_path("ascii-cube.stl");
        std::fs::write(&path, ascii_stl(&unit_cube())).unwrap();
        let loaded = Mesh::load(&path);
        std::fs::remove_file(&path).unwrap();
        assert_unit_cube(&loaded.unwrap());
    }

    #[test]
    fn binary_stl_written_by_stl_io_reads_back_as_the_unit_cube() {
        let bytes = binary_stl(&unit_cube());
        let mesh = Mesh::read(&mut Cursor::new(bytes), Path::new("cube.stl")).unwrap();
        assert_unit_cube(&mesh);
    }

    #[test]
    fn file_errors_name_the_path() {
        let missing = temp_path("missing.stl");
        let error = Mesh::load(&missing).unwrap_err();
        assert!(matches!(error, MeshError::Io { .. }), "{error:?}");
        assert!(error.to_string().contains(&*missing.to_string_lossy()), "{error}");

        let garbage = temp_path("garbage.stl");
        std::fs::write(&garbage, b"not a mesh").unwrap();
        let error = Mesh::load(&garbage).unwrap_err();
        std::fs::remove_file(&garbage).unwrap();
        assert!(matches!(error, MeshError::Parse { .. }), "{error:?}");
        assert!(error.to_string().contains(&*garbage.to_string_lossy()), "{error}");

        let (vertices, mut triangles) = unit_cube();
        triangles.pop();
        let open = temp_path("open.stl");
        std::fs::write(&open, ascii_stl(&(vertices, triangles))).unwrap();
        let error = Mesh::load(&open).unwrap_err();
        std::fs::remove_file(&open).unwrap();
        let message = error.to_string();
        match error {
            MeshError::Invalid { path, source } => {
                assert_eq!(path, open);
                assert!(matches!(*source, MeshError::Open { count: 3, .. }), "{source:?}");
            }
            other => panic!("expected an invalid-mesh error, got {other:?}"),
        }
        assert!(message.contains(&*open.to_string_lossy()) && message.contains("not closed"), "{message}");
    }

    #[test]
    fn line_through_a_face_diagonal_crosses_once() {
        // Top and bottom faces are both split along x = y.
        let cube = mesh(unit_cube());
        assert_eq!(column(&cube, 0.5, 0.5), [iv(0.0, 1.0)]);
        assert_eq!(column(&cube, 0.125, 0.125), [iv(0.0, 1.0)]);
    }

    #[test]
    fn line_through_a_vertex_crosses_once() {
        // Every face a fan around its centre: (0.5, 0.5) is the top and bottom fans' hub.
        let cube = mesh(fan_cube());
        assert_eq!(column(&cube, 0.5, 0.5), [iv(0.0, 1.0)]);
        // (0.25, 0.25) lies on the fan's spokes towards the corners.
        assert_eq!(column(&cube, 0.25, 0.25), [iv(0.0, 1.0)]);

        let octahedron = mesh(octahedron());
        assert_eq!(column(&octahedron, 0.0, 0.0), [iv(-1.0, 1.0)]);
        // On the plan edges along the axes, shared by top and bottom fans alike.
        for (x, y) in [(0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)] {
            assert_eq!(column(&octahedron, x, y), [iv(-0.5, 0.5)], "({x}, {y})");
        }
        // The equator's vertices are the silhouette: the line touches, it does not enter.
        for (x, y) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
            assert!(column(&octahedron, x, y).is_empty(), "({x}, {y})");
        }
    }

    #[test]
    fn lattice_columns_through_edges_and_vertices_are_consistent() {
        for (name, cube) in [("diagonal", mesh(unit_cube())), ("fan", mesh(fan_cube()))] {
            for i in -2..=10 {
                for j in -2..=10 {
                    let (x, y) = (i as f64 / 8.0, j as f64 / 8.0);
                    let got = column(&cube, x, y);
                    if (1..8).contains(&i) && (1..8).contains(&j) {
                        assert_eq!(got, [iv(0.0, 1.0)], "{name} cube at ({x}, {y})");
                    } else if (0..=8).contains(&i) && (0..=8).contains(&j) {
                        assert!(got.is_empty() || got == [iv(0.0, 1.0)], "{name} cube at ({x}, {y}): {got:?}");
                    } else {
                        assert!(got.is_empty(), "{name} cube at ({x}, {y}): {got:?}");
                    }
                }
            }
        }
        let octahedron = mesh(octahedron());
        for i in -10..=10 {
            for j in -10..=10 {
                let (x, y) = (i as f64 / 8.0, j as f64 / 8.0);
                let half = 1.0 - x.abs() - y.abs();
                let got = column(&octahedron, x, y);
                if half > 0.0 {
                    assert_eq!(got.len(), 1, "octahedron at ({x}, {y}): {got:?}");
                    assert!((got[0].lo + half).abs() < 1e-14 && (got[0].hi - half).abs() < 1e-14, "{got:?}");
                } else {
                    assert!(got.is_empty(), "octahedron at ({x}, {y}): {got:?}");
                }
            }
        }
    }

    #[test]
    fn hollow_box_has_two_stretches_through_its_cavity() {
        let outer = box_soup([0.0; 3], [3.0; 3], 1, || true);
        let cavity = flipped(box_soup([1.0; 3], [2.0; 3], 1, || false));
        let hollow = mesh(concat(outer, cavity));
        assert_eq!(column(&hollow, 1.5, 1.5), [iv(0.0, 1.0), iv(2.0, 3.0)]);
        assert_eq!(column(&hollow, 0.5, 1.5), [iv(0.0, 3.0)]);
        let corner = column(&hollow, 1.0, 1.0);
        assert!(corner == [iv(0.0, 3.0)] || corner == [iv(0.0, 1.0), iv(2.0, 3.0)], "{corner:?}");
        assert!(column(&hollow, 3.5, 1.5).is_empty());
    }

    #[test]
    fn cube_without_a_face_is_not_closed() {
        let (vertices, mut triangles) = unit_cube();
        triangles.retain(|t| !t.iter().all(|&i| vertices[i as usize][2] == 1.0));
        assert_eq!(triangles.len(), 10);
        let error = Mesh::from_triangles(vertices, triangles).unwrap_err();
        let message = error.to_string();
        match error {
            MeshError::Open { count, a, b } => {
                assert_eq!(count, 4);
                assert!(a[2] == 1.0 && b[2] == 1.0, "{a:?}–{b:?} is not an edge of the missing top");
            }
            other => panic!("expected an open-mesh error, got {other:?}"),
        }
        assert!(message.starts_with("mesh is not closed: 4 edges belong to one triangle only, e.g. ("), "{message}");
    }

    #[test]
    fn cube_with_a_flipped_triangle_is_misoriented() {
        let (vertices, mut triangles) = unit_cube();
        triangles[5].swap(1, 2);
        let error = Mesh::from_triangles(vertices, triangles).unwrap_err();
        assert!(matches!(error, MeshError::Misoriented { count: 3, .. }), "{error:?}");
        assert!(error.to_string().contains("not consistently oriented: 3 edges"), "{error}");
    }

    #[test]
    fn cubes_sharing_an_edge_are_not_a_manifold() {
        let pair = concat(unit_cube(), box_soup([1.0, 1.0, 0.0], [2.0, 2.0, 1.0], 1, || true));
        let error = Mesh::from_triangles(pair.0, pair.1).unwrap_err();
        match error {
            MeshError::NonManifold { count: 1, a, b } => {
                let mut ends = [a, b];
                ends.sort_by(|p, q| p[2].total_cmp(&q[2]));
                assert_eq!(ends, [[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]);
            }
            other => panic!("expected a non-manifold error, got {other:?}"),
        }
    }

    #[test]
    fn input_mistakes_are_errors() {
        assert!(matches!(Mesh::from_triangles(vec![[0.0; 3]], vec![]), Err(MeshError::Empty)));
        let (mut vertices, triangles) = unit_cube();
        vertices[4][1] = f64::NAN;
        let error = Mesh::from_triangles(vertices, triangles.clone()).unwrap_err();
        assert!(matches!(error, MeshError::NonFinite { index: 4, .. }), "{error:?}");
        let error = Mesh::from_triangles(vec![[0.0; 3]; 3], vec![[0, 1, 3]]).unwrap_err();
        assert!(matches!(error, MeshError::IndexOutOfRange { triangle: 0, index: 3, count: 3 }), "{error:?}");
    }

    #[test]
    fn harmless_degenerate_triangles_are_dropped() {
        let (mut vertices, mut triangles) = unit_cube();
        // A repeated vertex, and three collinear vertices on the cube's edge from (0,0,0) to (1,0,0).
        triangles.push([0, 1, 0]);
        vertices.extend([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]);
        let n = vertices.len() as u32;
        triangles.push([n - 3, n - 2, n - 1]);
        let cube = Mesh::from_triangles(vertices, triangles).unwrap();
        assert_eq!(cube.triangles().len(), 12);
        assert_eq!(cube.vertices().len(), 8, "the collinear triangle's midpoint is unused");
        assert_eq!(column(&cube, 0.5, 0.5), [iv(0.0, 1.0)]);
    }

    #[test]
    fn needed_degenerate_triangle_is_an_error() {
        // The top face has a vertex M on its edge A–B that the side face y = 0 does not have:
        // only the sliver (B, M, A) closes the gap.
        let (vertices, triangles) = unit_cube();
        let mut triangles: Vec<[u32; 3]> =
            triangles.into_iter().filter(|t| !t.iter().all(|&i| vertices[i as usize][2] == 1.0)).collect();
        let mut vertices = vertices;
        let first = vertices.len() as u32;
        let [a, m, b, c, d] = [0, 1, 2, 3, 4].map(|k| first + k);
        vertices.extend([[0.0, 0.0, 1.0], [0.5, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0], [0.0, 1.0, 1.0]]);
        triangles.extend([[a, m, c], [m, b, c], [a, c, d]]);
        let error = Mesh::from_triangles(vertices.clone(), triangles.clone()).unwrap_err();
        assert!(matches!(error, MeshError::Open { count: 3, .. }), "{error:?}");
        triangles.push([b, m, a]);
        let error = Mesh::from_triangles(vertices, triangles).unwrap_err();
        assert!(matches!(error, MeshError::Degenerate { count: 1, .. }), "{error:?}");
        assert!(error.to_string().contains("1 zero-area triangle and is not closed without them"), "{error}");
    }

    #[test]
    fn transformed_scales_then_shifts() {
        let cube = mesh(unit_cube()).transformed(2.0, [10.0, -5.0, 3.0]);
        assert_eq!(cube.bounds(), Bounds { min: [10.0, -5.0, 3.0], max: [12.0, -3.0, 5.0] });
        assert_eq!(column(&cube, 11.0, -4.0), [iv(3.0, 5.0)]);
        assert_eq!(column(&cube, 11.0, -4.0 + 0.9), [iv(3.0, 5.0)]);
        assert!(column(&cube, 0.5, 0.5).is_empty());
        let mirrored = mesh(unit_cube()).transformed(-1.0, [0.0; 3]);
        assert_eq!(column(&mirrored, -0.5, -0.5), [iv(-1.0, 0.0)]);
        assert!(column(&mirrored, 0.5, 0.5).is_empty());
    }

    #[test]
    fn odd_crossings_drop_the_top_one() {
        let mut out = vec![iv(-7.0, -6.0), iv(3.0, 3.0), iv(1.0, 1.0), iv(2.0, 2.0)];
        pair_crossings(&mut out, 1);
        assert_eq!(out, [iv(-7.0, -6.0), iv(1.0, 2.0)]);
        let mut touching = vec![iv(1.0, 1.0), iv(0.0, 0.0), iv(1.0, 1.0), iv(2.0, 2.0)];
        pair_crossings(&mut touching, 0);
        assert_eq!(touching, [iv(0.0, 1.0), iv(1.0, 2.0)]);
    }

    /// Checks columns of the box [min, max] at random points and at the points of a lattice
    /// twice as fine as its subdivision `n` (its vertices, edge midpoints and square centres).
    fn check_box_columns(mesh: &Mesh, min: [f64; 3], max: [f64; 3], n: usize, rng: &mut Rng, samples: usize) {
        let size = [max[0] - min[0], max[1] - min[1]];
        for q in 0..samples {
            let (x, y) = if q % 2 == 0 {
                (
                    rng.uniform(min[0] - 0.2 * size[0], max[0] + 0.2 * size[0]),
                    rng.uniform(min[1] - 0.2 * size[1], max[1] + 0.2 * size[1]),
                )
            } else {
                let at = |k: usize, i: usize| lerp(min[k], max[k], i, 2 * n);
                (at(0, rng.below(2 * n + 1)), at(1, rng.below(2 * n + 1)))
            };
            let got = column(mesh, x, y);
            let full = [iv(min[2], max[2])];
            if x > min[0] && x < max[0] && y > min[1] && y < max[1] {
                assert_eq!(got, full, "inside at ({x}, {y})");
            } else if x >= min[0] && x <= max[0] && y >= min[1] && y <= max[1] {
                assert!(got.is_empty() || got == full, "on the boundary at ({x}, {y}): {got:?}");
            } else {
                assert!(got.is_empty(), "outside at ({x}, {y}): {got:?}");
            }
        }
    }

    #[test]
    fn random_boxes_agree_with_the_analytic_box() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        for case in 0..60 {
            let min = [0, 1, 2].map(|_| rng.uniform(-100.0, 100.0));
            let size = [0, 1, 2].map(|_| rng.uniform(0.01, 20.0));
            let max = [0, 1, 2].map(|k| min[k] + size[k]);
            let n = 1 + case % 5;
            let mut diagonals = Rng(case as u64 + 1);
            let solid = mesh(box_soup(min, max, n, || diagonals.next() & 1 == 0));
            assert_eq!(solid.bounds(), Bounds { min, max });
            check_box_columns(&solid, min, max, n, &mut rng, 400);
        }
    }

    #[test]
    fn large_mesh_is_binned_into_small_buckets() {
        let (min, max, n) = ([-3.0, 2.0, 0.5], [17.0, 12.0, 4.0], 90);
        let mut diagonals = Rng(7);
        let solid = mesh(box_soup(min, max, n, || diagonals.next() & 1 == 0));
        assert_eq!(solid.triangles().len(), 6 * 2 * n * n);
        let (buckets, entries) = solid.bucket_load();
        assert!(buckets >= 1000, "{buckets} buckets");
        assert!(entries <= 16 * buckets, "{entries} entries in {buckets} buckets");
        check_box_columns(&solid, min, max, n, &mut Rng(11), 4000);
    }
}
