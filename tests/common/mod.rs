//! Helpers shared by the integration tests: scenes from `cases/` with overrides, and
//! measurements on a solver's particles.
#![allow(dead_code)]

use eisph::scene::Scene;
use eisph_physics::geometry::Aabb;
use eisph_physics::{Kind, Particles, Vector};
use std::path::{Path, PathBuf};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped case with values replaced: `("simulation.dx_m", "0.01")`,
/// `("wall[0].max_m", "[3.0, 2.4]")`; each value is TOML.
pub fn case_with(name: &str, overrides: &[(&str, &str)]) -> Scene {
    case_without(name, &[], overrides)
}

/// [`case_with`] with the keys `removed` (`"pressure.sweep_tolerance"`) taken out first.
pub fn case_without(name: &str, removed: &[&str], overrides: &[(&str, &str)]) -> Scene {
    let path = root().join("cases").join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&path).expect("case file");
    let mut doc: toml_edit::DocumentMut = text.parse().expect("case parses");
    for key in removed {
        let (table, field) = key.rsplit_once('.').unwrap_or_else(|| panic!("{key}: want table.field"));
        doc[table].as_table_mut().and_then(|t| t.remove(field)).unwrap_or_else(|| panic!("{key}: not in {name}"));
    }
    for (key, value) in overrides {
        let value: toml_edit::Value = value.parse().unwrap_or_else(|e| panic!("{key} = {value}: {e}"));
        let (table, field) = key.rsplit_once('.').unwrap_or_else(|| panic!("{key}: want table.field"));
        let table = match table.split_once('[') {
            Some((array, index)) => {
                let i: usize = index.trim_end_matches(']').parse().expect("index");
                doc[array].as_array_of_tables_mut().and_then(|a| a.get_mut(i)).unwrap_or_else(|| panic!("{key}"))
            }
            None => doc[table].as_table_mut().unwrap_or_else(|| panic!("{key}")),
        };
        table[field] = toml_edit::value(value);
    }
    Scene::parse(&doc.to_string(), &path).unwrap_or_else(|e| panic!("{e}"))
}

/// Relative L2 error of pressure against ρ0 g (H − z) over fluid deeper than `min_depth`,
/// and the number of those particles ([`eisph::study::hydrostatic_error`]).
pub fn hydrostatic_error<const D: usize>(
    ps: &Particles<D>,
    rho0: f64,
    g: f64,
    surface: f64,
    min_depth: f64,
) -> (f64, usize) {
    let e = eisph::study::hydrostatic_error(ps, rho0, g, surface, min_depth);
    (e.l2, e.particles)
}

/// Fluid particles that went through a wall of the tank with inner faces `[lo, hi]` (open at
/// the top): whose centre passed the wall's first particle layer, dx/2 behind the face, and
/// so sits among the wall particles. Prints the first few.
pub fn through_tank_walls<const D: usize>(ps: &Particles<D>, lo: &[f64], hi: &[f64], dx: f64) -> usize {
    let out: Vec<usize> = (0..ps.len())
        .filter(|&i| {
            let x = ps.pos[i];
            ps.kind[i] == Kind::Fluid
                && (0..D).any(|k| x[k] < lo[k] - 0.5 * dx || (k < D - 1 && x[k] > hi[k] + 0.5 * dx))
        })
        .collect();
    for &i in out.iter().take(5) {
        println!("fluid particle {} outside the tank at {:?}, velocity {:?}", ps.id[i], ps.pos[i].0, ps.vel[i].0);
    }
    out.len()
}

/// The number of fluid particles, for the runs that check none was lost or made.
pub fn fluid_count<const D: usize>(ps: &Particles<D>) -> usize {
    ps.count_by_kind()[eisph_physics::Kind::Fluid as usize]
}

/// Whether every particle's state is finite.
pub fn all_finite<const D: usize>(ps: &Particles<D>) -> bool {
    (0..ps.len())
        .all(|i| ps.pos[i].is_finite() && ps.vel[i].is_finite() && ps.p[i].is_finite() && ps.rho[i].is_finite())
}

/// Reads a shipped reference file path.
pub fn reference(name: &str) -> PathBuf {
    root().join("cases/reference").join(name)
}

/// One snapshot of a run read back from its files: every rank's piece
/// (`snapshots/eisph_<step>/rank-<r>.h5`) merged and sorted by id, as a user's script
/// would (see `benches/snapshots.py`).
pub struct Snapshot {
    /// The step's folder.
    pub path: PathBuf,
    /// The piece files read, in rank order.
    pub pieces: Vec<PathBuf>,
    /// The root attributes every piece carries alike (`time`, `step`, `dx`, `h`; not
    /// `rank`) as bits, by name.
    pub attrs: Vec<(String, u64)>,
    pub id: Vec<u64>,
    /// Every root dataset but `id`, by name, each value as its bits (f64 bit patterns,
    /// u64 and u8 widened) in id order; vectors flattened, `components` values a particle.
    pub fields: Vec<(String, usize, Vec<u64>)>,
}

impl Snapshot {
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// The values of `name` as bits (components per particle, values).
    pub fn bits(&self, name: &str) -> (usize, &[u64]) {
        let (_, per, v) = self.fields.iter().find(|f| f.0 == name).unwrap_or_else(|| panic!("no dataset {name}"));
        (*per, v)
    }

    /// The f64 values of `name`.
    pub fn f64s(&self, name: &str) -> Vec<f64> {
        self.bits(name).1.iter().map(|b| f64::from_bits(*b)).collect()
    }

    /// The `kind` codes (0 fluid, 1 wall, 2 dummy, 3 inlet).
    pub fn kind(&self) -> Vec<u64> {
        self.bits("kind").1.to_vec()
    }

    /// Root attribute `name` as an f64 (`time`, `dx`, `h`).
    pub fn attr_f64(&self, name: &str) -> f64 {
        f64::from_bits(self.attrs.iter().find(|a| a.0 == name).unwrap_or_else(|| panic!("no attribute {name}")).1)
    }
}

/// The piece files of a snapshot's folder, in rank order.
pub fn pieces(step_dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(step_dir)
        .unwrap_or_else(|e| panic!("{}: {e}", step_dir.display()))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "h5"))
        .collect();
    files.sort();
    files
}

/// Reads the snapshot in `step_dir` ([`Snapshot`]), checking that its pieces agree: the
/// same datasets and attributes, `ranks` alike, `rank` as the file name says, each piece
/// in id order and no id twice.
pub fn read_snapshot(step_dir: &Path) -> Snapshot {
    use hdf5_pure::{AttrValue, DType};
    let files = pieces(step_dir);
    let mut attrs: Option<Vec<(String, u64)>> = None;
    let mut ranks = None;
    let mut id: Vec<u64> = Vec::new();
    let mut fields: Vec<(String, usize, Vec<u64>)> = Vec::new();
    for path in &files {
        let what = path.display();
        let f = hdf5_pure::File::open(path).unwrap_or_else(|e| panic!("{what}: {e}"));
        let mut a: Vec<(String, u64)> = Vec::new();
        for (name, v) in f.root().attrs().expect("attributes") {
            match (name.as_str(), v) {
                ("rank", AttrValue::U64(r)) => {
                    assert_eq!(path.file_name().unwrap().to_string_lossy(), format!("rank-{r:05}.h5"), "{what}")
                }
                ("ranks", AttrValue::U64(n)) => assert_eq!(*ranks.get_or_insert(n), n, "{what}: ranks"),
                (_, AttrValue::F64(x)) => a.push((name.clone(), x.to_bits())),
                (_, AttrValue::U64(x)) => a.push((name.clone(), x)),
                (_, other) => panic!("{what}: attribute {name} = {other:?}"),
            }
        }
        a.sort();
        assert_eq!(attrs.get_or_insert_with(|| a.clone()), &a, "{what}: the pieces' attributes differ");
        let ids = f.dataset("id").unwrap().read_u64().unwrap();
        assert!(ids.windows(2).all(|w| w[0] < w[1]), "{what}: piece in id order");
        let n = ids.len();
        assert!(n > 0, "{what}: a piece without particles");
        id.extend(ids);
        let mut names = f.root().datasets().unwrap();
        names.retain(|d| d != "id");
        names.sort();
        if fields.is_empty() {
            fields = names.iter().map(|d| (d.clone(), 0, Vec::new())).collect();
        }
        assert_eq!(fields.iter().map(|f| &f.0).collect::<Vec<_>>(), names.iter().collect::<Vec<_>>(), "{what}");
        for (name, per, values) in fields.iter_mut() {
            let d = f.dataset(name).unwrap();
            let v: Vec<u64> = match d.dtype().unwrap() {
                DType::F64 => d.read_f64().unwrap().into_iter().map(f64::to_bits).collect(),
                DType::U64 => d.read_u64().unwrap(),
                DType::U8 => d.read_u8().unwrap().into_iter().map(u64::from).collect(),
                other => panic!("{what}: {name} is {other:?}"),
            };
            assert_eq!(v.len() % n, 0, "{what}: {name}");
            *per = v.len() / n;
            values.extend(v);
        }
    }
    let mut order: Vec<usize> = (0..id.len()).collect();
    order.sort_by_key(|&i| id[i]);
    let id: Vec<u64> = order.iter().map(|&i| id[i]).collect();
    assert!(id.windows(2).all(|w| w[0] < w[1]), "{}: an id in two pieces", step_dir.display());
    for (_, per, values) in fields.iter_mut() {
        let p = *per;
        *values = order.iter().flat_map(|&i| values[i * p..(i + 1) * p].to_vec()).collect();
    }
    Snapshot { path: step_dir.to_path_buf(), pieces: files, attrs: attrs.unwrap_or_default(), id, fields }
}

/// The final snapshot's fields, as raw bits, in id order: every dataset (`pos`, `vel`,
/// `p`, `rho`, `kind`, `parent`) and the root attributes (`time`, `step`, `dx`, `h`)
/// under `@NAME`.
pub struct State {
    pub id: Vec<u64>,
    pub bits: Vec<(String, Vec<u64>)>,
}

pub fn final_state(out: &Path) -> State {
    state_of(&read_snapshot(snapshots(out).last().expect("a snapshot")))
}

fn state_of(s: &Snapshot) -> State {
    let mut bits: Vec<(String, Vec<u64>)> = s.fields.iter().map(|(n, _, v)| (n.clone(), v.clone())).collect();
    bits.extend(s.attrs.iter().map(|(n, v)| (format!("@{n}"), vec![*v])));
    State { id: s.id.clone(), bits }
}

/// The fluid particles of one snapshot: ids, positions, every field as bits (`pos`,
/// `vel`, `p`, `rho`), and whether all of them are finite.
pub struct Fluid {
    pub id: Vec<u64>,
    pub pos: Vec<[f64; 3]>,
    pub bits: Vec<(String, Vec<u64>)>,
    pub finite: bool,
}

/// Reads the fluid of a snapshot's folder (runs whose walls were made lazily hold fewer
/// wall particles but the same fluid); `pos` is filled in 3-D only.
pub fn read_fluid(step_dir: &Path) -> Fluid {
    let s = read_snapshot(step_dir);
    let kind = s.kind();
    let keep: Vec<usize> = (0..kind.len()).filter(|&i| kind[i] == 0).collect();
    let mut out =
        Fluid { id: keep.iter().map(|&i| s.id[i]).collect(), pos: Vec::new(), bits: Vec::new(), finite: true };
    for name in ["pos", "vel", "p", "rho"] {
        let (per, v) = s.bits(name);
        let mine: Vec<u64> = keep.iter().flat_map(|&i| v[i * per..(i + 1) * per].to_vec()).collect();
        out.finite &= mine.iter().all(|x| f64::from_bits(*x).is_finite());
        if name == "pos" && per == 3 {
            out.pos = mine.chunks_exact(3).map(|c| [0, 1, 2].map(|k| f64::from_bits(c[k]))).collect();
        }
        out.bits.push((name.to_string(), mine));
    }
    out
}

/// The snapshot folders of a run's output folder (`snapshots/eisph_<step>`), in step order.
pub fn snapshots(out: &Path) -> Vec<PathBuf> {
    let mut steps: Vec<PathBuf> = std::fs::read_dir(out.join("snapshots"))
        .expect("snapshots")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.is_dir())
        .collect();
    steps.sort();
    steps
}

/// [`final_state`] of the fluid particles only.
pub fn final_fluid_state(out: &Path) -> State {
    let f = read_fluid(snapshots(out).last().expect("a snapshot"));
    State { id: f.id, bits: f.bits }
}

/// What the snapshots of a run show of its fluid, counted as a user's script would (each
/// file read back, the walls taken from the scene's boxes, independently of the engine's
/// own check in `eisph::containment`).
#[derive(Debug, Default)]
pub struct SnapshotCount {
    pub snapshots: usize,
    /// Fluid particles of the first snapshot, and whether every snapshot has as many.
    pub fluid: usize,
    pub conserved: bool,
    pub finite: bool,
    /// The largest number of fluid centres past a wall's particle layer (dx/2 behind its
    /// face: behind a tank face below the rim, or more than dx/2 inside an obstacle) in
    /// any snapshot, and the first snapshot file with one.
    pub through_max: usize,
    pub first_through: Option<PathBuf>,
}

/// Counts the fluid of every snapshot in `out/snapshots` against the walls of `scene`.
pub fn count_snapshots(scene: &Scene, out: &Path) -> SnapshotCount {
    let d = scene.simulation.dimension;
    let half = 0.5 * scene.simulation.dx_m;
    // the boxes as the code builds them: far faces moved onto the lattice (the rule is per
    // axis: `Aabb::on_lattice` of each edge; `eisph check` warns of each face it moves)
    let dx = scene.simulation.dx_m;
    let on_lattice = |lo: &[f64], hi: &[f64]| -> Vec<f64> {
        let edge = |l: f64, h: f64| Aabb { min: Vector([l]), max: Vector([h]) }.on_lattice(dx).max[0];
        lo.iter().zip(hi).map(|(&l, &h)| edge(l, h)).collect()
    };
    let boxes = |kind| {
        scene
            .walls
            .iter()
            .filter(move |w| w.kind == kind)
            .map(|w| (w.min_m.clone(), on_lattice(&w.min_m, &w.max_m)))
            .collect::<Vec<_>>()
    };
    let (tanks, obstacles) = (boxes(eisph::scene::WallKind::Tank), boxes(eisph::scene::WallKind::Obstacle));
    let h = scene.simulation.h_over_dx * scene.simulation.dx_m;
    let thickness = eisph_physics::geometry::wall_layers(2.0 * h, scene.simulation.dx_m) as f64 * scene.simulation.dx_m;
    // in a tank's wall: below its floor, or beside it below the rim, past the side wall's
    // layer (behind its inner face and below its rim by more than dx/2) but not beyond the
    // wall's outer side (there it went over the rim)
    let in_wall = |x: &[f64], (lo, hi): &(Vec<f64>, Vec<f64>)| {
        let z = x[d - 1];
        let side = (0..d - 1).map(|k| (lo[k] - x[k]).max(x[k] - hi[k])).fold(f64::NEG_INFINITY, f64::max);
        let beyond = z <= hi[d - 1] && side > thickness;
        !beyond && (z < lo[d - 1] - half || (z <= hi[d - 1] && side.min(hi[d - 1] - z) > half))
    };
    let inside = |x: &[f64], (lo, hi): &(Vec<f64>, Vec<f64>)| {
        (0..d - 1).all(|k| x[k] >= lo[k] && x[k] <= hi[k]) && x[d - 1] >= lo[d - 1]
    };
    let through = |x: &[f64]| {
        let in_a_tank = tanks.iter().any(|t| inside(x, t));
        let inside_obstacle =
            |(lo, hi): &(Vec<f64>, Vec<f64>)| (0..d).all(|k| x[k] > lo[k] + half && x[k] < hi[k] - half);
        (!in_a_tank && tanks.iter().any(|t| in_wall(x, t))) || obstacles.iter().any(inside_obstacle)
    };
    let mut c = SnapshotCount { conserved: true, finite: true, ..Default::default() };
    for path in &snapshots(out) {
        let snapshot = read_snapshot(path);
        let kind = snapshot.kind();
        let pos = snapshot.f64s("pos");
        c.finite &= ["pos", "vel", "p", "rho"].iter().all(|k| snapshot.f64s(k).iter().all(|v| v.is_finite()));
        let fluid: Vec<&[f64]> = pos.chunks_exact(d).zip(&kind).filter(|(_, k)| **k == 0).map(|(x, _)| x).collect();
        if c.snapshots == 0 {
            c.fluid = fluid.len();
        }
        c.conserved &= fluid.len() == c.fluid;
        let n = fluid.iter().filter(|x| through(x)).count();
        if n > 0 && c.first_through.is_none() {
            c.first_through = Some(path.clone());
        }
        c.through_max = c.through_max.max(n);
        c.snapshots += 1;
    }
    c
}

/// Of each snapshot in `out/snapshots` (in step order), the share of fluid particles whose
/// nearest fluid neighbour is closer than `distance` — particle clumping counted as a
/// user's script would, from the files alone (a cell grid of edge `distance`).
pub fn crowded_shares(out: &Path, dim: usize, distance: f64) -> Vec<(PathBuf, f64)> {
    let mut shares = Vec::new();
    for path in snapshots(out) {
        let snapshot = read_snapshot(&path);
        let (kind, pos) = (snapshot.kind(), snapshot.f64s("pos"));
        let fluid: Vec<&[f64]> = pos.chunks_exact(dim).zip(&kind).filter(|(_, k)| **k == 0).map(|(x, _)| x).collect();
        let cell = |x: &[f64]| -> Vec<i64> { x.iter().map(|v| (v / distance).floor() as i64).collect() };
        let mut cells: std::collections::HashMap<Vec<i64>, Vec<usize>> = std::collections::HashMap::new();
        for (i, x) in fluid.iter().enumerate() {
            cells.entry(cell(x)).or_default().push(i);
        }
        let offsets: Vec<Vec<i64>> =
            (0..3i64.pow(dim as u32)).map(|k| (0..dim).map(|a| (k / 3i64.pow(a as u32)) % 3 - 1).collect()).collect();
        let crowded = fluid
            .iter()
            .enumerate()
            .filter(|(i, x)| {
                let home = cell(x);
                offsets.iter().any(|o| {
                    let c: Vec<i64> = home.iter().zip(o).map(|(a, b)| a + b).collect();
                    cells.get(&c).is_some_and(|list| {
                        list.iter().any(|&j| {
                            j != *i
                                && fluid[j].iter().zip(x.iter()).map(|(a, b)| (a - b) * (a - b)).sum::<f64>()
                                    < distance * distance
                        })
                    })
                })
            })
            .count();
        shares.push((path, crowded as f64 / fluid.len().max(1) as f64));
    }
    shares
}

/// Of each snapshot in `out/snapshots` (in step order), the mean ⟨ρ⟩ of its fluid.
pub fn mean_fluid_density(out: &Path) -> Vec<(PathBuf, f64)> {
    snapshots(out)
        .into_iter()
        .map(|path| {
            let snapshot = read_snapshot(&path);
            let (kind, rho) = (snapshot.kind(), snapshot.f64s("rho"));
            let fluid: Vec<f64> = rho.iter().zip(&kind).filter(|(_, k)| **k == 0).map(|(r, _)| *r).collect();
            let mean = fluid.iter().sum::<f64>() / fluid.len().max(1) as f64;
            (path, mean)
        })
        .collect()
}

/// (time, value) of the column `name` of a gauges.csv text.
pub fn gauge_column(csv: &str, name: &str) -> Vec<(f64, f64)> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let k = header.iter().position(|c| *c == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().expect("number")).collect();
            (f[0], f[k])
        })
        .collect()
}

/// The time mean of `series` (its piecewise linear interpolant, held at its first and last
/// values outside its span) over [t0, t1]: trapezoids on 10 000 intervals.
pub fn time_mean(series: &[(f64, f64)], (t0, t1): (f64, f64)) -> f64 {
    let (first, last) = (series[0].0, series[series.len() - 1].0);
    let at = |t: f64| eisph::reference::interpolate(series, t.clamp(first, last)).expect("in range");
    let n = 10_000;
    let dt = (t1 - t0) / n as f64;
    (0..n).map(|k| 0.5 * (at(t0 + dt * k as f64) + at(t0 + dt * (k + 1) as f64))).sum::<f64>() / n as f64
}

/// The bad series an accuracy check must reject, made from a measured `series` and sampled
/// every `step` over [t0, t1] as a gauge would be: a copy `delay` late (the measurement's
/// first value before it starts), or, with `constant`, its [`time_mean`] over [t0, t1].
pub fn bad_copy(series: &[(f64, f64)], (t0, t1): (f64, f64), step: f64, delay: f64, constant: bool) -> Vec<(f64, f64)> {
    let (first, last) = (series[0].0, series[series.len() - 1].0);
    let at = |t: f64| eisph::reference::interpolate(series, t.clamp(first, last)).expect("in range");
    let mean = time_mean(series, (t0, t1));
    let n = ((t1 - t0) / step).floor() as usize;
    (0..=n).map(|k| t0 + step * k as f64).map(|t| (t, if constant { mean } else { at(t - delay) })).collect()
}

/// First time `series` exceeds `threshold`.
pub fn onset(series: &[(f64, f64)], threshold: f64) -> Option<f64> {
    series.iter().find(|(_, v)| *v > threshold).map(|(t, _)| *t)
}

/// Why the PNG file at `path` is not a plot with a series drawn on it (empty: it is one):
/// fewer than three colours (a blank or one-colour image), or fewer than `min_pixels`
/// pixels of a saturated colour (largest minus smallest channel at least 60: the palette's
/// series colours, not the white, black and greys of background, axes, grid and text).
pub fn plot_problems(path: &Path, min_pixels: usize) -> Vec<String> {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file)).read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png data");
    let channels = info.color_type.samples();
    assert!(info.bit_depth == png::BitDepth::Eight && channels >= 3, "{:?} {:?}", info.bit_depth, info.color_type);
    let pixels: Vec<[u8; 3]> = buf[..info.buffer_size()].chunks(channels).map(|c| [c[0], c[1], c[2]]).collect();
    let mut colours = pixels.clone();
    colours.sort_unstable();
    colours.dedup();
    let saturated = pixels.iter().filter(|p| p.iter().max().unwrap() - p.iter().min().unwrap() >= 60).count();
    let mut out = Vec::new();
    if colours.len() < 3 {
        out.push(format!("{} colours: {colours:?}", colours.len()));
    }
    if saturated < min_pixels {
        out.push(format!("{saturated} pixels of a series colour, fewer than {min_pixels}"));
    }
    out
}

/// A scene file written beside the shipped cases, removed when dropped (also when a test
/// fails).
pub struct TempScene(pub PathBuf);

impl Drop for TempScene {
    fn drop(&mut self) {
        std::fs::remove_file(&self.0).ok();
    }
}

/// Writes `case` with `(key, value)` overrides beside the shipped cases (references
/// resolve against the scene's folder) and returns its path. An override replaces the
/// first line setting `key`; a key the case does not set goes into its `[simulation]`
/// table. One file per call: tests run concurrently, and a scene rewritten while another
/// test's processes read it would give them other particles.
pub fn scene_file(case: &str, overrides: &[(&str, &str)]) -> TempScene {
    let mut text = std::fs::read_to_string(root().join("cases").join(format!("{case}.toml"))).unwrap();
    for (key, value) in overrides {
        match text.lines().find(|l| l.starts_with(&format!("{key} ="))).map(str::to_string) {
            Some(line) => text = text.replacen(&line, &format!("{key} = {value}"), 1),
            None => text = text.replacen("[simulation]\n", &format!("[simulation]\n{key} = {value}\n"), 1),
        }
    }
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path = root().join("cases").join(format!(".test-{}-{n}-{case}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    TempScene(path)
}

/// What a continued run (on any number of ranks) must write the same, by name: every
/// snapshot's content ([`read_snapshot`]: all datasets and the root attributes, as bits by
/// id), the XDMF index's times (each step's name, time and particle count over its
/// pieces), and the bytes of `gauges.csv` and (lazy walls) `walls.csv`.
pub fn outputs(out: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = Vec::new();
    for path in snapshots(out) {
        let state = state_of(&read_snapshot(&path));
        let mut bytes: Vec<u8> = state.id.iter().flat_map(|v| v.to_le_bytes()).collect();
        for (name, values) in &state.bits {
            bytes.extend(name.as_bytes());
            bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        }
        files.push((path.file_name().unwrap().to_string_lossy().into_owned(), bytes));
    }
    if let Ok(xdmf) = std::fs::read_to_string(out.join("eisph.xdmf")) {
        files.push(("eisph.xdmf times".into(), xdmf_times(&xdmf).into_bytes()));
    }
    for name in ["gauges.csv", "walls.csv"] {
        if let Ok(bytes) = std::fs::read(out.join(name)) {
            files.push((name.into(), bytes));
        }
    }
    files
}

/// Of an XDMF index, one line per step: the step's grid name, its time and the particles
/// of its pieces summed.
pub fn xdmf_times(xdmf: &str) -> String {
    let attr = |line: &str, key: &str| -> Option<String> {
        Some(line.split(&format!("{key}=\"")).nth(1)?.split('"').next()?.to_string())
    };
    let mut lines: Vec<(String, String, usize)> = Vec::new();
    for l in xdmf.lines() {
        if l.contains(r#"CollectionType="Spatial""#) {
            lines.push((attr(l, "Name").expect("step name"), String::new(), 0));
        } else if l.contains("<Time ") {
            lines.last_mut().expect("a time inside a step").1 = attr(l, "Value").expect("time");
        } else if l.contains("<Topology ") {
            lines.last_mut().expect("a piece inside a step").2 +=
                attr(l, "NumberOfElements").unwrap().parse::<usize>().unwrap();
        }
    }
    lines.iter().map(|(n, t, len)| format!("{n} {t} {len}\n")).collect()
}

/// The same content in both outputs ([`outputs`]), snapshots and gauges among them.
pub fn assert_same_outputs(reference: &Path, other: &Path, what: &str) {
    let (a, b) = (outputs(reference), outputs(other));
    let names = |v: &[(String, Vec<u8>)]| v.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&a), names(&b), "{what}: the same files");
    assert!(a.len() > 3, "{what}: snapshots and gauges were written");
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(x == y, "{what}: {name} differs from the uninterrupted run's");
    }
}
