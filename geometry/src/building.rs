//! Buildings as analytic solids, described in a scene's TOML ([`BuildingSpec`], checked and
//! built by [`Building::new`]).
//!
//! # Geometry model
//!
//! A building stands on the ground at `base_m`, `height_m` tall, with `floors` storeys of equal
//! height h = height / floors. Every element is a vertical prism; elements overlap where they
//! meet and only openings remove solid, so water enters a room through its openings only.
//!
//! * **Outer walls.** The footprint P is a simple polygon (either orientation); wall k runs along
//!   edge k, from vertex k to vertex k + 1 (wrapping). Its plan region is the band of points of P
//!   closer than `wall_thickness_m` to that edge, so the bands overlap at every corner and
//!   together fill exactly the points of P within a wall thickness of the outline (the inner
//!   face of a re-entrant corner is rounded, radius = thickness). Walls fill [base, base + height).
//! * **Slabs and roof** span the whole footprint, through the walls: storey k's floor slab
//!   [base + k·h, base + k·h + slab), the roof [base + height − slab, base + height). A door with
//!   sill 0 thus has its threshold on top of the ground slab.
//! * **Partitions** are the rectangle centred on `from_m` → `to_m`, `thickness_m` wide, extended
//!   by half its thickness past both ends, clipped to P; full height, or [base + f·h, base +
//!   (f + 1)·h) on storey f. An end on or inside a wall (at least on its inner face) overlaps it
//!   by thickness/2 · sin(angle) > 0, so the rooms either side are sealed; an end in a room is free.
//! * **Openings** span [offset, offset + width) along their element from its start (vertex k, or
//!   `from_m`) across its whole thickness, and remove [base + sill, base + head) from that
//!   element only. Validation keeps them within the element's clear span, so no other wall
//!   blocks them: the wall less what the walls at its ends overlap (thickness t at corners of
//!   interior angle θ in 90°..270°, t·cot(θ/2) at sharper convex and t/|sin θ| at sharper
//!   re-entrant ones; a partition's own length), clear of every partition, and within one
//!   storey: sill or head may cut into a slab (the slab stays), but not span two storeys. (A
//!   wall across a narrow part of the footprint is not checked: it could block, never leak.)

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::{Bounds, Interval, Solid};

type P2 = [f64; 2];

/// Tolerance of the validation's comparisons [m].
const EPS: f64 = 1e-9;

/// A building as a scene's TOML describes it (see the module documentation for the model).
#[derive(Deserialize, Serialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BuildingSpec {
    pub name: Option<String>,
    /// Outline in plan (x, y) [m]; outer wall k runs from vertex k to vertex k + 1.
    pub footprint_m: Vec<[f64; 2]>,
    /// z of the building's underside [m].
    pub base_m: f64,
    /// From `base_m` to the top of the roof [m].
    pub height_m: f64,
    /// Outer walls, measured inward from the footprint outline [m].
    pub wall_thickness_m: f64,
    #[serde(default = "one")]
    pub floors: usize,
    /// Floor slabs and roof [m]; default `wall_thickness_m`.
    pub slab_thickness_m: Option<f64>,
    #[serde(default = "yes")]
    pub roof: bool,
    #[serde(default, rename = "partition")]
    pub partitions: Vec<PartitionSpec>,
    #[serde(default, rename = "opening")]
    pub openings: Vec<OpeningSpec>,
}

fn one() -> usize {
    1
}

fn yes() -> bool {
    true
}

/// An inner wall along the segment `from_m` → `to_m`.
#[derive(Deserialize, Serialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PartitionSpec {
    pub from_m: [f64; 2],
    pub to_m: [f64; 2],
    /// Default: the building's `wall_thickness_m`.
    pub thickness_m: Option<f64>,
    /// Stands on this storey only (0 = ground floor); default: full height.
    pub floor: Option<usize>,
}

/// A door or window through outer wall `wall` or partition `partition` (exactly one).
#[derive(Deserialize, Serialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct OpeningSpec {
    pub wall: Option<usize>,
    pub partition: Option<usize>,
    /// Along the wall from its start point to the opening's near edge [m].
    pub offset_m: f64,
    pub width_m: f64,
    /// Bottom of the opening above `base_m` [m].
    pub sill_m: f64,
    /// Top of the opening above `base_m` [m].
    pub head_m: f64,
}

/// A building description that cannot be built; each names the element and the numbers.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum BuildingError {
    #[error("min_thickness = {0} m is not a thickness (the caller's kernel support must be finite and ≥ 0)")]
    MinThickness(f64),
    #[error("{field} = {value} is not a finite number")]
    NotFinite { field: String, value: f64 },
    #[error("{field} = {value} m must be positive")]
    NotPositive { field: String, value: f64 },
    #[error("footprint_m has {count} vertices; a footprint needs at least 3")]
    TooFewVertices { count: usize },
    #[error(
        "footprint_m[{index}] and footprint_m[{next}] coincide: wall {index} has zero length (do not repeat the first vertex at the end)"
    )]
    ZeroLengthEdge { index: usize, next: usize },
    #[error("footprint_m crosses itself: wall {a} meets wall {b}")]
    SelfIntersecting { a: usize, b: usize },
    #[error("floors = 0: a building has at least one storey")]
    NoFloors,
    #[error("{field} = {value} m is thinner than the {min} m the kernel support needs at this resolution")]
    TooThin { field: String, value: f64, min: f64 },
    #[error(
        "wall_thickness_m = {thickness} m leaves no interior: no point of footprint_m is more than {inradius} m from its outline"
    )]
    NoInterior { thickness: f64, inradius: f64 },
    #[error(
        "slab_thickness_m = {slab} m leaves storey {storey} no clear height (storeys are {storey_height} m high{})",
        if *.roof { " and the top one holds the roof too" } else { "" }
    )]
    NoClearHeight { slab: f64, storey: usize, storey_height: f64, roof: bool },
    #[error("partition[{partition}]: {what} is outside footprint_m")]
    PartitionOutside { partition: usize, what: String },
    #[error("partition[{partition}].floor = {floor} but the building's storeys are 0 to {}", .floors - 1)]
    PartitionFloor { partition: usize, floor: usize, floors: usize },
    #[error("opening[{opening}] names {given}; give exactly one of wall and partition")]
    OpeningTarget { opening: usize, given: &'static str },
    #[error("opening[{opening}].{kind} = {index} but the building has {count} {kind}s")]
    NoSuchElement { opening: usize, kind: &'static str, index: usize, count: usize },
    #[error("opening[{opening}] (sill_m = {sill} m, head_m = {head} m): {problem}")]
    OpeningZ { opening: usize, sill: f64, head: f64, problem: String },
    #[error(
        "opening[{opening}] is {width} m wide but {element} has only {clear} m clear between the walls at its ends"
    )]
    OpeningTooWide { opening: usize, element: String, width: f64, clear: f64 },
    #[error(
        "opening[{opening}] spans {from}..{to} m along {element}, past its clear span {lo}..{hi} m (from its start; the walls at its ends take the rest)"
    )]
    OpeningPastEnd { opening: usize, element: String, from: f64, to: f64, lo: f64, hi: f64 },
    #[error("opening[{opening}] in {element} runs into partition[{partition}]: it must be clear of it in plan")]
    OpeningBlocked { opening: usize, element: String, partition: usize },
    #[error(
        "opening[{opening}] (sill_m = {sill} m, head_m = {head} m) spans storeys {lower} and {upper} across the floor slab at {slab} m above base_m; an opening must stay within one storey"
    )]
    OpeningAcrossSlab { opening: usize, sill: f64, head: f64, lower: usize, upper: usize, slab: f64 },
    #[error("opening[{opening}] (sill_m = {sill} m, head_m = {head} m) lies within a floor slab or the roof")]
    OpeningInSlab { opening: usize, sill: f64, head: f64 },
    #[error("opening[{opening}] opens onto storey {storey} but partition[{partition}] stands on storey {floor} only")]
    OpeningOffStorey { opening: usize, storey: usize, partition: usize, floor: usize },
}

use BuildingError as E;

/// A checked building, answering [`Solid::column`] analytically.
#[derive(Clone, Debug)]
pub struct Building {
    name: Option<String>,
    footprint: Vec<P2>,
    walls: Vec<Element>,
    partitions: Vec<Partition>,
    base: f64,
    height: f64,
    wall: f64,
    floors: usize,
    slab: f64,
    roof: bool,
    bounds: Bounds,
}

/// A wall's line (start point, unit direction) and its openings, sorted by z.
#[derive(Clone, Debug)]
struct Element {
    start: P2,
    dir: P2,
    len: f64,
    holes: Vec<Hole>,
}

#[derive(Clone, Debug)]
struct Partition {
    line: Element,
    rect: Rect,
    z: [f64; 2],
    floor: Option<usize>,
}

/// An opening: `along` from the element's start, `z` absolute.
#[derive(Clone, Copy, Debug)]
struct Hole {
    along: [f64; 2],
    z: [f64; 2],
}

enum Target {
    Wall(usize),
    Partition(usize),
}

impl Building {
    /// Checks `spec` and builds it; `min_thickness` [m] is the thinnest wall, slab or partition
    /// the caller's particle boundary can represent (its kernel support).
    pub fn new(spec: &BuildingSpec, min_thickness: f64) -> Result<Building, BuildingError> {
        if !(min_thickness.is_finite() && min_thickness >= 0.0) {
            return Err(E::MinThickness(min_thickness));
        }
        let fp = &spec.footprint_m;
        let n = fp.len();
        if n < 3 {
            return Err(E::TooFewVertices { count: n });
        }
        for (i, v) in fp.iter().enumerate() {
            finite(&format!("footprint_m[{i}]"), v)?;
        }
        if let Some(index) = (0..n).find(|&i| fp[i] == fp[(i + 1) % n]) {
            return Err(E::ZeroLengthEdge { index, next: (index + 1) % n });
        }
        check_simple(fp)?;
        finite("base_m", &[spec.base_m])?;
        let height = spec.height_m;
        positive("height_m", height)?;
        if spec.floors == 0 {
            return Err(E::NoFloors);
        }
        let t = spec.wall_thickness_m;
        thickness("wall_thickness_m", t, min_thickness)?;
        let slab = spec.slab_thickness_m.unwrap_or(t);
        thickness("slab_thickness_m", slab, min_thickness)?;
        let floors = spec.floors;
        let storey = height / floors as f64;
        let top_storey_slabs = if spec.roof { 2.0 } else { 1.0 };
        let short = if storey - slab <= EPS {
            Some(0)
        } else if storey - top_storey_slabs * slab <= EPS {
            Some(floors - 1)
        } else {
            None
        };
        if let Some(storey_k) = short {
            let e = E::NoClearHeight { slab, storey: storey_k, storey_height: round(storey), roof: spec.roof };
            return Err(e);
        }
        let inradius = inradius_bound(fp);
        if inradius <= t {
            return Err(E::NoInterior { thickness: t, inradius: round(inradius) });
        }

        let base = spec.base_m;
        let mut partitions = Vec::with_capacity(spec.partitions.len());
        for (j, ps) in spec.partitions.iter().enumerate() {
            let field = |name: &str| format!("partition[{j}].{name}");
            finite(&field("from_m"), &ps.from_m)?;
            finite(&field("to_m"), &ps.to_m)?;
            let tp = ps.thickness_m.unwrap_or(t);
            thickness(&field("thickness_m"), tp, min_thickness)?;
            let (from, to) = (ps.from_m, ps.to_m);
            let len = norm(sub(to, from));
            positive(&format!("partition[{j}] length (from_m → to_m)"), len)?;
            let mid = scale(add(from, to), 0.5);
            for (end, point) in [("from_m", from), ("to_m", to), ("its midpoint", mid)] {
                if !inside(fp, point) && dist_outline(fp, point) > EPS {
                    return Err(E::PartitionOutside { partition: j, what: format!("{end} {point:?}") });
                }
            }
            if let Some(k) = (0..n).find(|&k| segs_cross(from, to, fp[k], fp[(k + 1) % n])) {
                return Err(E::PartitionOutside { partition: j, what: format!("the stretch across wall {k}") });
            }
            let z = match ps.floor {
                None => [base, base + height],
                Some(f) if f < floors => [base + f as f64 * storey, base + (f + 1) as f64 * storey],
                Some(floor) => return Err(E::PartitionFloor { partition: j, floor, floors }),
            };
            let dir = scale(sub(to, from), 1.0 / len);
            let rect = Rect { c: mid, u: dir, hu: (len + tp) / 2.0, hv: tp / 2.0 };
            partitions.push(Partition {
                line: Element { start: from, dir, len, holes: Vec::new() },
                rect,
                z,
                floor: ps.floor,
            });
        }

        let sigma = if (0..n).map(|k| cross(fp[k], fp[(k + 1) % n])).sum::<f64>() > 0.0 { 1.0 } else { -1.0 };
        let mut walls: Vec<Element> = (0..n)
            .map(|k| {
                let d = sub(fp[(k + 1) % n], fp[k]);
                Element { start: fp[k], dir: scale(d, 1.0 / norm(d)), len: norm(d), holes: Vec::new() }
            })
            .collect();
        for (i, os) in spec.openings.iter().enumerate() {
            let field = |name: &str| format!("opening[{i}].{name}");
            let (o, w, sill, head) = (os.offset_m, os.width_m, os.sill_m, os.head_m);
            for (name, v) in [("offset_m", o), ("width_m", w), ("sill_m", sill), ("head_m", head)] {
                finite(&field(name), &[v])?;
            }
            let missing = |kind, index, count| E::NoSuchElement { opening: i, kind, index, count };
            let target = match (os.wall, os.partition) {
                (Some(_), Some(_)) => {
                    return Err(E::OpeningTarget { opening: i, given: "both a wall and a partition" });
                }
                (None, None) => return Err(E::OpeningTarget { opening: i, given: "neither a wall nor a partition" }),
                (Some(k), None) if k >= n => return Err(missing("wall", k, n)),
                (None, Some(j)) if j >= partitions.len() => return Err(missing("partition", j, partitions.len())),
                (Some(k), None) => Target::Wall(k),
                (None, Some(j)) => Target::Partition(j),
            };
            positive(&field("width_m"), w)?;
            let problem = if sill < 0.0 {
                Some("sill_m is below base_m".to_string())
            } else if head <= sill {
                Some("head_m is not above sill_m".to_string())
            } else {
                (head > height + EPS).then(|| format!("head_m is above the building's height_m = {height} m"))
            };
            if let Some(problem) = problem {
                return Err(E::OpeningZ { opening: i, sill, head, problem });
            }
            // Clear span along the element, and the opening's plan rectangle.
            let (element, lo, hi, rect) = match target {
                Target::Wall(k) => {
                    let lo = corner_clearance(interior_angle(fp, k, sigma), t);
                    let hi = walls[k].len - corner_clearance(interior_angle(fp, (k + 1) % n, sigma), t);
                    let inward = scale([-walls[k].dir[1], walls[k].dir[0]], sigma);
                    let c = add(add(fp[k], scale(walls[k].dir, o + w / 2.0)), scale(inward, t / 2.0));
                    (format!("wall {k}"), lo, hi, Rect { c, u: walls[k].dir, hu: w / 2.0, hv: t / 2.0 })
                }
                Target::Partition(j) => {
                    let p = &partitions[j];
                    let c = add(p.line.start, scale(p.line.dir, o + w / 2.0));
                    (format!("partition[{j}]"), 0.0, p.line.len, Rect { c, u: p.line.dir, hu: w / 2.0, hv: p.rect.hv })
                }
            };
            if w > hi - lo + EPS {
                return Err(E::OpeningTooWide { opening: i, element, width: w, clear: round(hi - lo) });
            }
            if o < lo - EPS || o + w > hi + EPS {
                let (from, to, lo, hi) = (o, round(o + w), round(lo), round(hi));
                return Err(E::OpeningPastEnd { opening: i, element, from, to, lo, hi });
            }
            let own = |j: usize| matches!(target, Target::Partition(p) if p == j);
            if let Some(j) = (0..partitions.len()).find(|&j| !own(j) && rect.overlaps(&partitions[j].rect)) {
                return Err(E::OpeningBlocked { opening: i, element, partition: j });
            }
            // The storeys' clear ranges above base: exactly one may meet the opening.
            let mut hit = None;
            for k in 0..floors {
                let lo = k as f64 * storey + slab;
                let hi =
                    if k + 1 == floors { height - (top_storey_slabs - 1.0) * slab } else { (k + 1) as f64 * storey };
                if head.min(hi) - sill.max(lo) > EPS {
                    if let Some(lower) = hit {
                        let slab_z = round(k as f64 * storey);
                        return Err(E::OpeningAcrossSlab { opening: i, sill, head, lower, upper: k, slab: slab_z });
                    }
                    hit = Some(k);
                }
            }
            let storey_k = hit.ok_or(E::OpeningInSlab { opening: i, sill, head })?;
            let hole = Hole { along: [o, o + w], z: [base + sill, base + head] };
            match target {
                Target::Wall(k) => walls[k].holes.push(hole),
                Target::Partition(j) => {
                    if let Some(floor) = partitions[j].floor.filter(|&f| f != storey_k) {
                        return Err(E::OpeningOffStorey { opening: i, storey: storey_k, partition: j, floor });
                    }
                    partitions[j].line.holes.push(hole);
                }
            }
        }
        for e in walls.iter_mut().chain(partitions.iter_mut().map(|p| &mut p.line)) {
            e.holes.sort_by(|a, b| a.z[0].total_cmp(&b.z[0]));
        }
        let (lo, hi) = plan_box(fp);
        let bounds = Bounds { min: [lo[0], lo[1], base], max: [hi[0], hi[1], base + height] };
        Ok(Building {
            name: spec.name.clone(),
            footprint: fp.clone(),
            walls,
            partitions,
            base,
            height,
            wall: t,
            floors,
            slab,
            roof: spec.roof,
            bounds,
        })
    }

    pub fn name(&self) -> Option<&str> {
        self.name.as_deref()
    }

    /// The outline in plan, as given.
    pub fn footprint(&self) -> &[[f64; 2]] {
        &self.footprint
    }

    /// Whether `p` lies in any of the building's solids.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let mut col = Vec::new();
        self.column(p[0], p[1], &mut col);
        col.iter().any(|i| i.lo <= p[2] && p[2] < i.hi)
    }

    /// Whether `p` is air inside the building: over the footprint, between base and top, in no
    /// solid (a doorway or window through a wall counts).
    pub fn interior_contains(&self, p: [f64; 3]) -> bool {
        let z = p[2];
        self.base <= z && z < self.base + self.height && self.over_footprint([p[0], p[1]]) && !self.contains(p)
    }

    fn over_footprint(&self, p: P2) -> bool {
        let (b, x, y) = (&self.bounds, p[0], p[1]);
        b.min[0] <= x && x <= b.max[0] && b.min[1] <= y && y <= b.max[1] && inside(&self.footprint, p)
    }
}

impl Solid for Building {
    fn column(&self, x: f64, y: f64, out: &mut Vec<Interval>) {
        let p = [x, y];
        if !self.over_footprint(p) {
            return;
        }
        let (base, top) = (self.base, self.base + self.height);
        let n = self.footprint.len();
        for (k, w) in self.walls.iter().enumerate() {
            if dist_seg(p, self.footprint[k], self.footprint[(k + 1) % n]) < self.wall {
                w.push_solid([base, top], p, out);
            }
        }
        for part in self.partitions.iter().filter(|part| part.rect.contains(p)) {
            part.line.push_solid(part.z, p, out);
        }
        let storey = self.height / self.floors as f64;
        for k in 0..self.floors {
            let lo = base + k as f64 * storey;
            out.push(Interval { lo, hi: lo + self.slab });
        }
        if self.roof {
            out.push(Interval { lo: top - self.slab, hi: top });
        }
    }

    fn bounds(&self) -> Bounds {
        self.bounds
    }
}

impl Element {
    /// Pushes `z` minus the openings whose span along the element holds `p`.
    fn push_solid(&self, z: [f64; 2], p: P2, out: &mut Vec<Interval>) {
        let s = dot(sub(p, self.start), self.dir);
        let mut lo = z[0];
        for h in self.holes.iter().filter(|h| h.along[0] <= s && s < h.along[1]) {
            if h.z[0] > lo && lo < z[1] {
                out.push(Interval { lo, hi: h.z[0].min(z[1]) });
            }
            lo = lo.max(h.z[1]);
        }
        if lo < z[1] {
            out.push(Interval { lo, hi: z[1] });
        }
    }
}

/// An oriented rectangle: centre, unit axis `u`, half extents along `u` and across it.
#[derive(Clone, Copy, Debug)]
struct Rect {
    c: P2,
    u: P2,
    hu: f64,
    hv: f64,
}

impl Rect {
    fn v(&self) -> P2 {
        [-self.u[1], self.u[0]]
    }

    fn contains(&self, p: P2) -> bool {
        let d = sub(p, self.c);
        dot(d, self.u).abs() < self.hu && dot(d, self.v()).abs() < self.hv
    }

    /// Half its extent along the unit vector `a`.
    fn radius(&self, a: P2) -> f64 {
        self.hu * dot(self.u, a).abs() + self.hv * dot(self.v(), a).abs()
    }

    /// Whether the two overlap by more than the tolerance (separating axes).
    fn overlaps(&self, o: &Rect) -> bool {
        [self.u, self.v(), o.u, o.v()]
            .iter()
            .all(|&a| dot(sub(o.c, self.c), a).abs() < self.radius(a) + o.radius(a) - EPS)
    }
}

fn finite(field: &str, values: &[f64]) -> Result<(), BuildingError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&value) => Err(E::NotFinite { field: field.to_string(), value }),
        None => Ok(()),
    }
}

fn positive(field: &str, value: f64) -> Result<(), BuildingError> {
    finite(field, &[value])?;
    if value > 0.0 { Ok(()) } else { Err(E::NotPositive { field: field.to_string(), value }) }
}

fn thickness(field: &str, value: f64, min: f64) -> Result<(), BuildingError> {
    positive(field, value)?;
    if value < min { Err(E::TooThin { field: field.to_string(), value, min }) } else { Ok(()) }
}

/// Rounds a computed length for a message (µm).
fn round(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// A footprint is simple if no two walls meet except neighbours at their shared vertex, and no
/// wall folds back onto the one before it.
fn check_simple(fp: &[P2]) -> Result<(), BuildingError> {
    let n = fp.len();
    for i in 0..n {
        for j in i + 1..n {
            let (a, b, c, d) = (fp[i], fp[(i + 1) % n], fp[j], fp[(j + 1) % n]);
            let bad = if j == i + 1 || (i == 0 && j == n - 1) {
                let (shared, p, q) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                orient(shared, p, q) == 0.0 && dot(sub(p, shared), sub(q, shared)) > 0.0
            } else {
                segs_touch(a, b, c, d)
            };
            if bad {
                return Err(E::SelfIntersecting { a: i, b: j });
            }
        }
    }
    Ok(())
}

/// An upper bound of the largest distance from a point of the footprint to its outline, from a
/// 128-cell grid: the distance is 1-Lipschitz, so it exceeds the best grid value by at most half
/// a cell diagonal.
fn inradius_bound(fp: &[P2]) -> f64 {
    let (lo, hi) = plan_box(fp);
    let cell = (hi[0] - lo[0]).max(hi[1] - lo[1]) / 128.0;
    let (nx, ny) = (((hi[0] - lo[0]) / cell).ceil() as usize, ((hi[1] - lo[1]) / cell).ceil() as usize);
    let mut best = 0.0_f64;
    for i in 0..=nx {
        for j in 0..=ny {
            let p = [lo[0] + i as f64 * cell, lo[1] + j as f64 * cell];
            if inside(fp, p) {
                best = best.max(dist_outline(fp, p));
            }
        }
    }
    best + cell * std::f64::consts::FRAC_1_SQRT_2
}

/// Interior angle of the footprint at vertex `i` [rad], for orientation `sigma` (+1 CCW).
fn interior_angle(fp: &[P2], i: usize, sigma: f64) -> f64 {
    let n = fp.len();
    let (e_in, e_out) = (sub(fp[i], fp[(i + n - 1) % n]), sub(fp[(i + 1) % n], fp[i]));
    std::f64::consts::PI - sigma * cross(e_in, e_out).atan2(dot(e_in, e_out))
}

/// How far along a wall the neighbouring wall's band reaches from their shared corner of
/// interior angle `theta`, both `t` thick.
fn corner_clearance(theta: f64, t: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    if theta <= FRAC_PI_2 {
        t / (theta / 2.0).tan()
    } else if theta <= 1.5 * PI {
        t
    } else {
        t / theta.sin().abs()
    }
}

fn plan_box(fp: &[P2]) -> (P2, P2) {
    fp.iter().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), v| {
        ([lo[0].min(v[0]), lo[1].min(v[1])], [hi[0].max(v[0]), hi[1].max(v[1])])
    })
}

/// Even-odd point-in-polygon test.
fn inside(fp: &[P2], p: P2) -> bool {
    let n = fp.len();
    let mut odd = false;
    for i in 0..n {
        let (a, b) = (fp[i], fp[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) && p[0] < a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]) {
            odd = !odd;
        }
    }
    odd
}

fn dist_outline(fp: &[P2], p: P2) -> f64 {
    (0..fp.len()).map(|k| dist_seg(p, fp[k], fp[(k + 1) % fp.len()])).fold(f64::INFINITY, f64::min)
}

fn sub(a: P2, b: P2) -> P2 {
    [a[0] - b[0], a[1] - b[1]]
}

fn add(a: P2, b: P2) -> P2 {
    [a[0] + b[0], a[1] + b[1]]
}

fn scale(a: P2, s: f64) -> P2 {
    [a[0] * s, a[1] * s]
}

fn dot(a: P2, b: P2) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn cross(a: P2, b: P2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

fn norm(a: P2) -> f64 {
    dot(a, a).sqrt()
}

fn orient(a: P2, b: P2, c: P2) -> f64 {
    cross(sub(b, a), sub(c, a))
}

fn dist_seg(p: P2, a: P2, b: P2) -> f64 {
    let d = sub(b, a);
    let l2 = dot(d, d);
    let s = if l2 > 0.0 { (dot(sub(p, a), d) / l2).clamp(0.0, 1.0) } else { 0.0 };
    norm(sub(p, add(a, scale(d, s))))
}

/// Whether segments ab and cd cross at a point interior to both.
fn segs_cross(a: P2, b: P2, c: P2, d: P2) -> bool {
    orient(c, d, a) * orient(c, d, b) < 0.0 && orient(a, b, c) * orient(a, b, d) < 0.0
}

/// Whether segments ab and cd have a point in common.
fn segs_touch(a: P2, b: P2, c: P2, d: P2) -> bool {
    let on = |p: P2, q: P2, r: P2| orient(p, q, r) == 0.0 && dot(sub(r, p), sub(r, q)) <= 0.0;
    segs_cross(a, b, c, d) || on(c, d, a) || on(c, d, b) || on(a, b, c) || on(a, b, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 × 8 m, 1 m walls, two 3.5 m storeys from z = 2 to 9, 0.3 m slabs and roof.
    const BOX: &str = "footprint_m = [[0, 0], [10, 0], [10, 8], [0, 8]]\nbase_m = 2\nheight_m = 7\n\
                       wall_thickness_m = 1\nfloors = 2\nslab_thickness_m = 0.3\n";
    const L: &str = "footprint_m = [[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]]\nbase_m = 0\n\
                     height_m = 3\nwall_thickness_m = 1\n";
    const FULL: [(f64, f64); 1] = [(2.0, 9.0)];
    const SLABS: [(f64, f64); 3] = [(2.0, 2.3), (5.5, 5.8), (8.7, 9.0)];
    const PART: &str = "[[partition]]\nfrom_m = [5, 1]\nto_m = [5, 7]\nthickness_m = 0.3\n";

    fn spec(base: &str, tables: &str) -> BuildingSpec {
        toml::from_str(&format!("{base}{tables}")).unwrap()
    }

    fn build(base: &str, tables: &str) -> Result<Building, BuildingError> {
        Building::new(&spec(base, tables), 0.25)
    }

    fn opening(target: &str, offset: f64, width: f64, sill: f64, head: f64) -> String {
        format!("[[opening]]\n{target}\noffset_m = {offset}\nwidth_m = {width}\nsill_m = {sill}\nhead_m = {head}\n")
    }

    /// Asserts the union of the column at (x, y) is `want`, as sorted disjoint stretches.
    fn assert_solid(b: &Building, x: f64, y: f64, want: &[(f64, f64)]) {
        let mut col = Vec::new();
        b.column(x, y, &mut col);
        col.sort_by(|a, b| a.lo.total_cmp(&b.lo));
        let mut got: Vec<(f64, f64)> = Vec::new();
        for i in col {
            match got.last_mut() {
                Some(last) if i.lo <= last.1 + 1e-12 => last.1 = last.1.max(i.hi),
                _ => got.push((i.lo, i.hi)),
            }
        }
        let close = |g: &(f64, f64), w: &(f64, f64)| (g.0 - w.0).abs() < 1e-9 && (g.1 - w.1).abs() < 1e-9;
        assert!(got.len() == want.len() && got.iter().zip(want).all(|(g, w)| close(g, w)), "({x}, {y}): {got:?}");
    }

    #[test]
    fn box_walls_slabs_door_and_windows() {
        let door = opening("wall = 0", 2.0, 1.2, 0.0, 2.2);
        let window = opening("wall = 1", 3.0, 2.0, 1.0, 2.5);
        let b = build(BOX, &format!("{door}{window}{}", opening("wall = 2", 4.0, 2.0, 4.5, 6.0))).unwrap();
        assert_solid(&b, 0.5, 4.0, &FULL);
        assert_solid(&b, 5.0, 4.0, &SLABS);
        for (x, y) in [(-0.5, 4.0), (10.5, 4.0), (5.0, 8.5), (5.0, -0.01)] {
            assert_solid(&b, x, y, &[]);
        }
        // The inner corner of walls 0 and 3 is solid full height right up to it.
        for (x, y) in [(0.99, 0.99), (0.5, 0.999), (0.999, 0.5), (0.01, 0.01)] {
            assert_solid(&b, x, y, &FULL);
        }
        assert_solid(&b, 1.01, 1.01, &SLABS);
        // Door x ∈ [2, 3.2) through the whole wall: ground slab, open up to its head at z 4.2.
        for y in [0.01, 0.5, 0.99] {
            assert_solid(&b, 2.6, y, &[(2.0, 2.3), (4.2, 9.0)]);
        }
        assert_solid(&b, 1.9, 0.5, &FULL);
        assert_solid(&b, 3.3, 0.5, &FULL);
        // Window in wall 1, y ∈ [3, 5): solid below its sill (z 3) and above its head (z 4.5).
        assert_solid(&b, 9.5, 4.0, &[(2.0, 3.0), (4.5, 9.0)]);
        // Wall 2 runs from (10, 8) to (0, 8): offset 4..6 is x ∈ (4, 6].
        assert_solid(&b, 5.0, 7.5, &[(2.0, 6.5), (8.0, 9.0)]);
        assert_solid(&b, 3.9, 7.5, &FULL);
        assert_eq!(b.bounds(), Bounds { min: [0.0, 0.0, 2.0], max: [10.0, 8.0, 9.0] });
        assert!(b.contains([0.5, 4.0, 3.0]) && b.contains([5.0, 4.0, 2.1]) && !b.contains([5.0, 4.0, 3.0]));
        assert!(b.interior_contains([5.0, 4.0, 3.0]) && b.interior_contains([2.6, 0.5, 3.0]));
        assert!(!b.interior_contains([5.0, 4.0, 2.1]) && !b.interior_contains([5.0, 4.0, 9.5]));
        assert!(!b.interior_contains([-1.0, 4.0, 3.0]) && !b.interior_contains([0.5, 4.0, 3.0]));
    }

    #[test]
    fn partitions_close_against_the_walls_they_meet() {
        let upper = "[[partition]]\nfrom_m = [1, 4]\nto_m = [4, 4]\nthickness_m = 0.3\nfloor = 1\n";
        let b = build(BOX, &format!("{PART}{upper}{}", opening("partition = 0", 2.0, 1.0, 0.0, 2.0))).unwrap();
        // Across both junctions of partition 0 with walls 0 and 2: wall or partition, never a gap.
        for i in 0..30 {
            for y in (0..160).map(|j| 0.005 + 0.05 * j as f64).filter(|y| !(1.6..6.4).contains(y)) {
                let x = 4.705 + 0.02 * i as f64;
                let walled = !(1.0..=7.0).contains(&y) || (x - 5.0).abs() < 0.15;
                assert_solid(&b, x, y, if walled { &FULL } else { &SLABS });
            }
        }
        // Its door y ∈ [3, 4) with head at z 4 stops at the partition's faces.
        assert_solid(&b, 5.1, 3.5, &[(2.0, 2.3), (4.0, 9.0)]);
        assert_solid(&b, 5.1, 2.9, &FULL);
        assert_solid(&b, 5.16, 3.5, &SLABS);
        // Partition 1 stands on storey 1 only, meets wall 3 and ends free at x = 4 + 0.15.
        assert_solid(&b, 4.1, 4.0, &[(2.0, 2.3), (5.5, 9.0)]);
        assert_solid(&b, 4.2, 4.0, &SLABS);
        assert_solid(&b, 0.99, 4.0, &FULL);
    }

    #[test]
    fn l_shaped_footprint_either_orientation() {
        let b = build(L, &opening("wall = 2", 2.0, 2.0, 1.2, 1.8)).unwrap();
        let (full, slabs, window) = ([(0.0, 3.0)], [(0.0, 1.0), (2.0, 3.0)], [(0.0, 1.2), (1.8, 3.0)]);
        // The re-entrant corner at (4, 4) is solid within a wall thickness of it.
        for (x, y) in [(3.5, 3.5), (3.9, 3.95), (4.5, 3.5), (3.5, 4.5), (4.0, 3.2), (3.5, 7.0), (2.0, 9.5)] {
            assert_solid(&b, x, y, &full);
        }
        assert_solid(&b, 3.2, 3.2, &slabs);
        for (x, y) in [(4.5, 4.5), (7.0, 7.0), (4.01, 9.0)] {
            assert_solid(&b, x, y, &[]);
        }
        // Wall 2 runs from (10, 4) to (4, 4): its window x ∈ (6, 8] cuts wall 2's band only.
        for y in [3.01, 3.5, 3.99] {
            assert_solid(&b, 7.0, y, &window);
        }
        assert_solid(&b, 7.0, 0.5, &full);
        assert!(b.interior_contains([2.0, 2.0, 1.5]) && b.interior_contains([7.0, 2.0, 1.5]));
        assert!(b.interior_contains([2.0, 7.0, 1.5]) && !b.interior_contains([7.0, 7.0, 1.5]));
        assert!(!b.interior_contains([3.5, 3.5, 1.5]));
        // The re-entrant end of wall 2 takes one thickness: clear span 1..5 m.
        let past = build(L, &opening("wall = 2", 4.5, 1.0, 1.2, 1.8)).unwrap_err().to_string();
        assert!(past.contains("spans 4.5..5.5 m along wall 2, past its clear span 1..5 m"), "{past}");
        // Clockwise, wall 2 runs from (4, 4) to (10, 4) and its clear span starts 1 m in.
        let cw = L.replace(
            "[0, 0], [10, 0], [10, 4], [4, 4], [4, 10], [0, 10]",
            "[0, 10], [4, 10], [4, 4], [10, 4], [10, 0], [0, 0]",
        );
        assert!(matches!(build(&cw, &opening("wall = 2", 0.5, 1.0, 1.2, 1.8)), Err(E::OpeningPastEnd { .. })));
        let b = build(&cw, &opening("wall = 2", 1.0, 1.0, 1.2, 1.8)).unwrap();
        for (x, y) in [(3.5, 3.5), (3.5, 4.5), (4.5, 3.5)] {
            assert_solid(&b, x, y, &full);
        }
        assert_solid(&b, 3.2, 3.2, &slabs);
        assert_solid(&b, 5.5, 3.5, &window);
    }

    #[test]
    fn validation_errors_name_the_element_and_the_numbers() {
        let check = |s: &BuildingSpec, want: &str| {
            let e = Building::new(s, 0.25).unwrap_err().to_string();
            assert!(e.contains(want), "{e:?} lacks {want:?}");
        };
        let upper = "[[partition]]\nfrom_m = [5, 1]\nto_m = [5, 7]\nfloor = 1\n";
        let wall0 = |offset, width, sill, head| opening("wall = 0", offset, width, sill, head);
        let cases = [
            (wall0(1.0, 9.0, 0.0, 2.0), "opening[0] is 9 m wide but wall 0 has only 8 m clear"),
            (wall0(8.5, 1.0, 0.0, 2.0), "opening[0] spans 8.5..9.5 m along wall 0, past its clear span 1..9 m"),
            (wall0(0.5, 1.0, 0.0, 2.0), "opening[0] spans 0.5..1.5 m along wall 0"),
            (opening("wall = 4", 2.0, 1.0, 0.0, 2.0), "opening[0].wall = 4 but the building has 4 walls"),
            (
                opening("partition = 0", 2.0, 1.0, 0.0, 2.0),
                "opening[0].partition = 0 but the building has 0 partitions",
            ),
            (opening("wall = 0\npartition = 0", 2.0, 1.0, 0.0, 2.0), "opening[0] names both a wall and a partition"),
            (opening("", 2.0, 1.0, 0.0, 2.0), "opening[0] names neither"),
            (
                wall0(2.0, 1.0, 0.0, 7.5),
                "(sill_m = 0 m, head_m = 7.5 m): head_m is above the building's height_m = 7 m",
            ),
            (wall0(2.0, 1.0, 1.0, 1.0), "opening[0] (sill_m = 1 m, head_m = 1 m): head_m is not above sill_m"),
            (wall0(2.0, 1.0, -0.1, 1.0), "sill_m is below base_m"),
            (wall0(2.0, 0.0, 0.0, 1.0), "opening[0].width_m = 0 m must be positive"),
            (wall0(2.0, 1.0, 3.0, 4.0), "spans storeys 0 and 1 across the floor slab at 3.5 m"),
            (wall0(2.0, 1.0, 3.5, 3.8), "opening[0] (sill_m = 3.5 m, head_m = 3.8 m) lies within a floor slab"),
            (format!("{PART}{}", wall0(4.5, 1.0, 0.0, 2.0)), "opening[0] in wall 0 runs into partition[0]"),
            (
                format!("{upper}{}", opening("partition = 0", 2.0, 1.0, 0.0, 2.0)),
                "onto storey 0 but partition[0] stands on storey 1",
            ),
            (
                "[[partition]]\nfrom_m = [5, 1]\nto_m = [5, 9]\n".into(),
                "partition[0]: to_m [5.0, 9.0] is outside footprint_m",
            ),
            (PART.replace("0.3", "0.1"), "partition[0].thickness_m = 0.1 m is thinner than the 0.25 m"),
            (upper.replace("floor = 1", "floor = 2"), "partition[0].floor = 2 but the building's storeys are 0 to 1"),
        ];
        for (tables, want) in cases {
            check(&spec(BOX, &tables), want);
        }
        let mutated = |f: &dyn Fn(&mut BuildingSpec)| {
            let mut s = spec(BOX, "");
            f(&mut s);
            s
        };
        let thin = Building::new(&mutated(&|s| s.wall_thickness_m = 0.2), 0.84).unwrap_err().to_string();
        assert_eq!(
            thin,
            "wall_thickness_m = 0.2 m is thinner than the 0.84 m the kernel support needs at this resolution"
        );
        let bowtie = |s: &mut BuildingSpec| s.footprint_m = vec![[0.0, 0.0], [10.0, 0.0], [0.0, 8.0], [10.0, 8.0]];
        check(&mutated(&bowtie), "footprint_m crosses itself: wall 1 meets wall 3");
        check(
            &mutated(&|s| s.footprint_m.push([0.0, 0.0])),
            "footprint_m[4] and footprint_m[0] coincide: wall 4 has zero",
        );
        check(&mutated(&|s| s.footprint_m.truncate(2)), "footprint_m has 2 vertices");
        check(&mutated(&|s| s.footprint_m[2][0] = f64::INFINITY), "footprint_m[2] = inf is not a finite number");
        check(&mutated(&|s| s.height_m = 0.0), "height_m = 0 m must be positive");
        check(&mutated(&|s| s.floors = 0), "floors = 0");
        check(&mutated(&|s| s.wall_thickness_m = 4.5), "wall_thickness_m = 4.5 m leaves no interior");
        check(
            &mutated(&|s| s.slab_thickness_m = Some(1.8)),
            "slab_thickness_m = 1.8 m leaves storey 1 no clear height",
        );
        assert!(Building::new(&mutated(&|s| s.wall_thickness_m = 3.9), 0.25).is_ok());
        assert!(matches!(Building::new(&spec(BOX, ""), f64::NAN), Err(E::MinThickness(_))));
    }

    #[test]
    fn deserialises_tables_and_rejects_unknown_keys() {
        let text = "name = \"school\"\nfootprint_m = [[0, 0], [20, 0], [20, 12], [0, 12]]\nbase_m = 1.5\n\
                    height_m = 8\nwall_thickness_m = 0.4\nfloors = 2\n\n\
                    [[partition]]\nfrom_m = [10, 0.4]\nto_m = [10, 11.6]\nthickness_m = 0.3\n\n\
                    [[opening]]\nwall = 0\noffset_m = 3\nwidth_m = 1.2\nsill_m = 0\nhead_m = 2.1\n\n\
                    [[opening]]\npartition = 0\noffset_m = 5\nwidth_m = 1\nsill_m = 0\nhead_m = 2.1\n";
        let s: BuildingSpec = toml::from_str(text).unwrap();
        assert_eq!((s.floors, s.roof, s.slab_thickness_m), (2, true, None));
        assert_eq!((s.partitions.len(), s.openings.len(), s.openings[1].partition), (1, 2, Some(0)));
        let b = Building::new(&s, 0.3).unwrap();
        assert_eq!(b.name(), Some("school"));
        assert!(!b.contains([10.0, 5.9, 3.0]) && b.contains([10.0, 4.9, 3.0]) && !b.contains([3.5, 0.2, 3.0]));
        let plain: BuildingSpec = toml::from_str(BOX).unwrap();
        assert!(plain.name.is_none() && plain.partitions.is_empty() && plain.openings.is_empty());
        for bad in [
            format!("colour = \"red\"\n{text}"),
            format!("{text}widht_m = 1\n"),
            text.replace("thickness_m = 0.3", "thick = 0.3"),
        ] {
            let e = toml::from_str::<BuildingSpec>(&bad).unwrap_err().to_string();
            assert!(e.contains("unknown field"), "{e}");
        }
    }
}
