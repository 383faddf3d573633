//! The scene's gauges: evaluated at every gauge time (those that report their interval's
//! mean, [`Sampling::Mean`], after every step), written as one CSV row per gauge time
//! (`gauges.csv`), and plotted against their reference data.

use crate::output::write_atomic;
use crate::plot::{Figure, HeatMap, Series, write_heat_map, write_png};
use crate::reference;
use crate::scene::{Gauge, GaugeKind, ReferenceFormat, Sampling, Scene};
use crate::setup::Domain;
use eisph_physics::Kind;
use eisph_physics::particles::Codec;
use eisph_physics::probes::{self, PlanGrid, Region, Sample};
use eisph_physics::{Solver, Vector};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum GaugeError {
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error(transparent)]
    Reference(#[from] reference::ReferenceError),
}

/// One subdomain's contribution to the gauges at one time, one entry per gauge: the
/// particles near it (in no order), and the extrema that are reduced with max or min (NaN:
/// none here): `fronts` the largest x (front; run-up: the shoreline), `tops` the highest z
/// (run-up), `cells` per plan cell the highest fluid and lowest wall centre (inundation).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LocalPart<const D: usize> {
    pub samples: Vec<Vec<Sample<D>>>,
    pub fronts: Vec<f64>,
    pub tops: Vec<f64>,
    pub cells: Vec<Vec<(f64, f64)>>,
}

impl<const D: usize> LocalPart<D> {
    /// Bytes for gathering over ranks.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        (self.samples.len() as u64).put(&mut out);
        for (((s, f), t), cells) in self.samples.iter().zip(&self.fronts).zip(&self.tops).zip(&self.cells) {
            f.put(&mut out);
            t.put(&mut out);
            (s.len() as u64).put(&mut out);
            for x in s {
                x.id.put(&mut out);
                x.kind.put(&mut out);
                x.pos.put(&mut out);
                x.vel.put(&mut out);
                x.rho.put(&mut out);
                x.p.put(&mut out);
            }
            (cells.len() as u64).put(&mut out);
            for (a, b) in cells {
                a.put(&mut out);
                b.put(&mut out);
            }
        }
        out
    }

    pub fn decode(bytes: &[u8]) -> Option<Self> {
        let mut at = 0;
        let mut take = |n: usize| -> Option<&[u8]> {
            let s = bytes.get(at..at + n)?;
            at += n;
            Some(s)
        };
        let n = u64::get(take(8)?)? as usize;
        let mut part = LocalPart::default();
        for _ in 0..n {
            part.fronts.push(f64::get(take(8)?)?);
            part.tops.push(f64::get(take(8)?)?);
            let m = u64::get(take(8)?)? as usize;
            let mut s = Vec::with_capacity(m.min(bytes.len()));
            for _ in 0..m {
                let id = u64::get(take(8)?)?;
                let kind = Kind::get(take(1)?)?;
                let pos = Vector::<D>::get(take(8 * D)?)?;
                let vel = Vector::<D>::get(take(8 * D)?)?;
                let rho = f64::get(take(8)?)?;
                let p = f64::get(take(8)?)?;
                s.push(Sample { id, kind, pos, vel, rho, p });
            }
            part.samples.push(s);
            let m = u64::get(take(8)?)? as usize;
            let mut cells = Vec::with_capacity(m.min(bytes.len()));
            for _ in 0..m {
                cells.push((f64::get(take(8)?)?, f64::get(take(8)?)?));
            }
            part.cells.push(cells);
        }
        Some(part)
    }
}

/// One gauge, resolved for a dimension, with what it keeps over the run.
struct Probe<const D: usize> {
    def: Gauge,
    at: Vector<D>,
    /// Pressure: the sensor's face normal.
    normal: Option<Vector<D>>,
    /// Force: the box; run-up and inundation: the plan box (vertical entries 0).
    lo: Vector<D>,
    hi: Vector<D>,
    /// Inundation: the plan grid and the largest depth of every cell so far.
    plan: Option<PlanGrid<D>>,
    max_depth: Vec<f64>,
    /// Run-up: the highest fluid elevation so far (NaN before any fluid came).
    peak: f64,
    /// Gauges that report their interval's mean: the sums of the window now open.
    mean: Option<Mean>,
}

/// The last row, while its interval-mean columns wait for the rest of their window: the
/// row's index and the time its window ends.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
struct Pending {
    row: usize,
    ends: f64,
}

/// The Δt-weighted sums of an interval-mean gauge's values over the steps of the window
/// now open, column by column; a step whose value is NaN (no fluid to read) does not count.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
struct Mean {
    sums: Vec<f64>,
    weights: Vec<f64>,
}

impl Mean {
    fn add(&mut self, dt: f64, values: &[f64]) {
        if self.sums.len() != values.len() {
            (self.sums, self.weights) = (vec![0.0; values.len()], vec![0.0; values.len()]);
        }
        for ((s, w), v) in self.sums.iter_mut().zip(&mut self.weights).zip(values) {
            if !v.is_nan() {
                *s += dt * v;
                *w += dt;
            }
        }
    }

    /// Puts the means into `values` (a column without a counted step keeps its value) and
    /// starts the next window.
    fn close(&mut self, values: &mut [f64]) {
        for ((v, s), w) in values.iter_mut().zip(&self.sums).zip(&self.weights) {
            if *w > 0.0 {
                *v = s / w;
            }
        }
        *self = Mean::default();
    }
}

fn vector<const D: usize>(v: &[f64]) -> Vector<D> {
    let mut x = Vector::ZERO;
    for (k, c) in v.iter().enumerate().take(D) {
        x[k] = *c;
    }
    x
}

/// Names of the components of a D-vector: x, z in 2-D (the x–z plane); x, y, z in 3-D.
fn axes(d: usize) -> &'static [&'static str] {
    if d == 2 { &["x", "z"] } else { &["x", "y", "z"] }
}

/// What a checkpoint keeps of the gauges: every row so far, each gauge's running peak
/// (run-up) and largest depths (inundation), and the interval-mean gauges' sums.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct GaugeState {
    rows: Vec<(f64, Vec<f64>)>,
    peaks: Vec<f64>,
    max_depth: Vec<Vec<f64>>,
    /// The interval-mean gauges' sums of the open window, and the row waiting for it
    /// (absent in checkpoints of builds before them).
    #[serde(default)]
    means: Vec<Option<Mean>>,
    #[serde(default)]
    pending: Option<Pending>,
}

/// The gauges of a run and their recorded series.
pub struct Gauges<const D: usize> {
    probes: Vec<Probe<D>>,
    z_range: (f64, f64),
    /// (time, every column's value, in [`Gauges::columns`] order).
    rows: Vec<(f64, Vec<f64>)>,
    /// Rows already in `gauges.csv` ([`Gauges::append_csv`]).
    csv_rows: usize,
    /// The gauge interval Δ: an interval-mean row at t ≈ k Δ holds the steps that end in
    /// ((k − ½) Δ, (k + ½) Δ].
    interval: f64,
    pending: Option<Pending>,
    scene_dir: PathBuf,
    rho0: f64,
    gravity: f64,
}

impl<const D: usize> Gauges<D> {
    pub fn new(scene: &Scene, domain: &Domain<D>) -> Self {
        let probes = scene
            .gauges
            .iter()
            .map(|g| {
                let lo = vector::<D>(g.min_m.as_deref().unwrap_or(&[]));
                let hi = vector::<D>(g.max_m.as_deref().unwrap_or(&[]));
                let plan =
                    (g.kind == GaugeKind::Inundation).then(|| PlanGrid::covering(lo, hi, g.cell_m.unwrap_or(1.0)));
                Probe {
                    def: g.clone(),
                    at: vector(&g.position_m),
                    normal: g.normal.as_deref().map(vector),
                    lo,
                    hi,
                    max_depth: plan.map_or(Vec::new(), |p| vec![0.0; p.n_cells()]),
                    plan,
                    peak: f64::NAN,
                    mean: (g.sampling() == Sampling::Mean).then(Mean::default),
                }
            })
            .collect();
        Self {
            probes,
            z_range: (domain.lo.z(), domain.hi.z()),
            rows: Vec::new(),
            csv_rows: 0,
            interval: scene.simulation.gauge_interval_s.unwrap_or(scene.simulation.output_interval_s),
            pending: None,
            scene_dir: scene.resolve(Path::new("")),
            rho0: scene.fluid.density_kg_m3,
            gravity: scene.fluid.gravity_m_s2,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.probes.is_empty()
    }

    /// The CSV columns of one gauge, with units (per metre of width in 2-D for forces).
    fn gauge_columns(&self, p: &Probe<D>) -> Vec<String> {
        let name = &p.def.name;
        match p.def.kind {
            GaugeKind::Pressure => vec![format!("{name}_Pa")],
            GaugeKind::WaterLevel | GaugeKind::FlowDepth | GaugeKind::Front => vec![format!("{name}_m")],
            GaugeKind::Velocity => {
                let comps: &[&str] = if D == 2 { &["u", "w"] } else { &["u", "v", "w"] };
                comps.iter().map(|c| format!("{name}_{c}_m_s")).collect()
            }
            GaugeKind::Force => {
                let unit = if D == 2 { "N_m" } else { "N" };
                axes(D).iter().map(|a| format!("{name}_F{a}_{unit}")).collect()
            }
            GaugeKind::Runup => {
                let mut c = vec![format!("{name}_m")];
                if p.def.shoreline {
                    c.push(format!("{name}_shoreline_m"));
                }
                c
            }
            GaugeKind::Inundation => vec![format!("{name}_area_m2")],
        }
    }

    /// Column names of the CSV, with units, gauge by gauge.
    pub fn columns(&self) -> Vec<String> {
        self.probes.iter().flat_map(|p| self.gauge_columns(p)).collect()
    }

    /// This subdomain's part of every gauge (see [`LocalPart`]).
    pub fn local_part(&self, solver: &Solver<D>) -> LocalPart<D> {
        self.part(solver, false)
    }

    /// This subdomain's part of every gauge, or (`means_only`) of the interval-mean ones.
    fn part(&self, solver: &Solver<D>, means_only: bool) -> LocalPart<D> {
        let c = solver.constants();
        let sub = &solver.sub;
        let mut part = LocalPart::default();
        for p in &self.probes {
            let (mut front, mut top) = (f64::NAN, f64::NAN);
            let mut samples = Vec::new();
            let mut cells = Vec::new();
            let kind = if means_only && p.mean.is_none() { None } else { Some(p.def.kind) };
            match kind {
                None => {}
                Some(GaugeKind::Front) => front = probes::front(sub, p.def.max_height_m).unwrap_or(f64::NAN),
                Some(GaugeKind::WaterLevel) | Some(GaugeKind::FlowDepth) => {
                    samples = probes::near(sub, c, Region::Vertical(p.at))
                }
                Some(GaugeKind::Velocity) => samples = probes::near(sub, c, Region::Point(p.at)),
                Some(GaugeKind::Pressure) => {
                    let region = match (p.normal, p.def.sensor_diameter_m) {
                        (Some(_), Some(d)) => Region::Ball(p.at, c.kernel.support() + 0.5 * d),
                        _ => Region::Point(p.at),
                    };
                    samples = probes::near(sub, c, region);
                }
                Some(GaugeKind::Force) => samples = probes::near(sub, c, Region::Box(p.lo, p.hi)),
                Some(GaugeKind::Runup) => {
                    if let Some((z, x)) = probes::highest_in(sub, p.lo, p.hi) {
                        (top, front) = (z, x);
                    }
                }
                Some(GaugeKind::Inundation) => {
                    cells = p.plan.as_ref().map_or(Vec::new(), |g| probes::plan_cells(sub, g));
                }
            }
            part.samples.push(samples);
            part.fronts.push(front);
            part.tops.push(top);
            part.cells.push(cells);
        }
        part
    }

    /// Evaluates every gauge from the parts of all subdomains (in any order) and records
    /// the row for `time`, the end of a step of `dt` (`None`: the start). Samples are put
    /// in id order first and the extrema are max/min reductions, so the values do not
    /// depend on the decomposition. A gauge that reports its interval's mean
    /// ([`Sampling::Mean`]) gets the mean over its window, centred on the row: the row waits
    /// until [`Self::accumulate`] sees a step past the window (or [`Self::finish`]).
    pub fn record(
        &mut self,
        time: f64,
        dt: Option<f64>,
        parts: Vec<LocalPart<D>>,
        c: &eisph_physics::stages::Constants,
        dx: f64,
    ) {
        let values = self.evaluate(parts, c, dx, false);
        if let Some(dt) = dt {
            self.count_step(time, dt, &values);
        }
        self.rows.push((time, values.concat()));
        if self.averages() {
            let k = (time / self.interval + 1e-9).floor();
            self.pending = Some(Pending { row: self.rows.len() - 1, ends: (k + 0.5) * self.interval });
        }
    }

    /// A step that ended at `time` with these values: first the waiting row's window closes
    /// if the step ends past it, then the step counts in the open window.
    fn count_step(&mut self, time: f64, dt: f64, values: &[Vec<f64>]) {
        if self.pending.is_some_and(|p| time > p.ends + 1e-9 * self.interval) {
            self.finish();
        }
        for (p, v) in self.probes.iter_mut().zip(values) {
            if let Some(mean) = p.mean.as_mut() {
                mean.add(dt, v);
            }
        }
    }

    /// Closes the waiting row's window with the steps it has (at the end of a run: the last
    /// row's window is cut at the run's end) and puts its means in the row.
    pub fn finish(&mut self) {
        let Some(pending) = self.pending.take() else { return };
        let widths: Vec<usize> = self.probes.iter().map(|p| self.gauge_columns(p).len()).collect();
        let (mut at, row) = (0, &mut self.rows[pending.row].1);
        for (p, width) in self.probes.iter_mut().zip(widths) {
            if let Some(mean) = p.mean.as_mut() {
                mean.close(&mut row[at..at + width]);
            }
            at += width;
        }
    }

    /// Rows whose every column is final (all but a row waiting for its window).
    fn complete_rows(&self) -> usize {
        self.pending.map_or(self.rows.len(), |p| p.row)
    }

    /// Whether any gauge reports its interval's mean: the run then evaluates those gauges
    /// after every step ([`Self::mean_part`], [`Self::accumulate`]).
    pub fn averages(&self) -> bool {
        self.probes.iter().any(|p| p.mean.is_some())
    }

    /// This subdomain's part of the gauges that report their interval's mean (the others'
    /// entries are empty).
    pub fn mean_part(&self, solver: &Solver<D>) -> LocalPart<D> {
        self.part(solver, true)
    }

    /// Counts the interval-mean gauges' values after a step of `dt` that ended at `time`
    /// and records no row (closing the waiting row's window first if the step is past it).
    pub fn accumulate(
        &mut self,
        time: f64,
        dt: f64,
        parts: Vec<LocalPart<D>>,
        c: &eisph_physics::stages::Constants,
        dx: f64,
    ) {
        let values = self.evaluate(parts, c, dx, true);
        self.count_step(time, dt, &values);
    }

    /// Every gauge's values from the parts of all subdomains, gauge by gauge (`means_only`:
    /// only those of the interval-mean gauges, the others empty, and no running peak or
    /// depth moves).
    fn evaluate(
        &mut self,
        parts: Vec<LocalPart<D>>,
        c: &eisph_physics::stages::Constants,
        dx: f64,
        means_only: bool,
    ) -> Vec<Vec<f64>> {
        let n = self.probes.len();
        let mut samples: Vec<Vec<probes::Sample<D>>> = vec![Vec::new(); n];
        let mut fronts = vec![f64::NAN; n];
        let mut tops = vec![f64::NAN; n];
        let mut cells: Vec<Vec<(f64, f64)>> =
            self.probes.iter().map(|p| vec![(f64::NAN, f64::NAN); p.plan.map_or(0, |g| g.n_cells())]).collect();
        for part in parts {
            for (k, s) in part.samples.into_iter().enumerate() {
                samples[k].extend(s);
            }
            for (k, f) in part.fronts.into_iter().enumerate() {
                fronts[k] = probes::max_defined(fronts[k], f);
            }
            for (k, t) in part.tops.into_iter().enumerate() {
                tops[k] = probes::max_defined(tops[k], t);
            }
            for (k, cs) in part.cells.into_iter().enumerate() {
                for (mine, (top, ground)) in cells[k].iter_mut().zip(cs) {
                    *mine = (probes::max_defined(mine.0, top), probes::min_defined(mine.1, ground));
                }
            }
        }
        let (z0, z1) = self.z_range;
        let mut all = Vec::with_capacity(n);
        for (k, p) in self.probes.iter_mut().enumerate() {
            let mut values = Vec::new();
            if means_only && p.mean.is_none() {
                all.push(values);
                continue;
            }
            let s = probes::canonical(std::mem::take(&mut samples[k]));
            match p.def.kind {
                GaugeKind::Front => values.push(fronts[k]),
                GaugeKind::WaterLevel => {
                    let level = probes::water_level(&s, c, p.at, self.z_range, dx / 4.0);
                    values.push(level.unwrap_or(p.def.bed_m.unwrap_or(z0)));
                }
                GaugeKind::FlowDepth => {
                    let bed = p.def.bed_m.unwrap_or(z0);
                    let top = p.def.max_height_m.unwrap_or(z1).min(z1);
                    values.push(probes::flow_depth(&s, c, p.at, (bed, top), dx / 4.0));
                }
                GaugeKind::Pressure => values.push(match p.normal {
                    Some(n) => probes::sensor_pressure(&s, c, p.at, n, p.def.sensor_diameter_m.unwrap_or(0.0)),
                    None => probes::pressure_at(&s, c, p.at),
                }),
                GaugeKind::Velocity => values.extend(probes::velocity_at(&s, c, p.at).0),
                GaugeKind::Force => values.extend(probes::structure_force(&s, c).0),
                GaugeKind::Runup => {
                    p.peak = probes::max_defined(p.peak, tops[k]);
                    values.push(p.peak);
                    if p.def.shoreline {
                        values.push(fronts[k]);
                    }
                }
                GaugeKind::Inundation => {
                    let cell_area = p.plan.map_or(0.0, |g| g.cell.powi(D as i32 - 1));
                    let mut wet = 0usize;
                    for (m, (top, ground)) in p.max_depth.iter_mut().zip(&cells[k]) {
                        let depth = inundation_depth(*top, *ground, dx, z0);
                        *m = m.max(depth);
                        wet += usize::from(depth > p.def.min_depth());
                    }
                    values.push(wet as f64 * cell_area);
                }
            }
            all.push(values);
        }
        all
    }

    /// The recorded series of CSV column `k`.
    pub fn series(&self, k: usize) -> Vec<(f64, f64)> {
        self.rows.iter().map(|(t, v)| (*t, v[k])).collect()
    }

    /// Latest value of every column, by gauge name (single-column gauges) or column name.
    pub fn latest(&self) -> Vec<(String, f64)> {
        let Some((_, v)) = self.rows.last() else { return Vec::new() };
        let mut names = Vec::new();
        for p in &self.probes {
            let cols = self.gauge_columns(p);
            if cols.len() == 1 {
                names.push(p.def.name.clone());
            } else {
                names.extend(cols);
            }
        }
        names.into_iter().zip(v.iter().copied()).collect()
    }

    /// Rewrites `gauges.csv` in `out` with every row so far (but one waiting for its
    /// window).
    pub fn write_csv(&self, out: &Path) -> Result<(), GaugeError> {
        let mut text = String::from("time_s");
        for c in self.columns() {
            let _ = write!(text, ",{c}");
        }
        text.push('\n');
        self.rows_as_csv(0, &mut text);
        write_atomic(&out.join("gauges.csv"), text.as_bytes())?;
        Ok(())
    }

    fn rows_as_csv(&self, from: usize, text: &mut String) {
        for (t, v) in &self.rows[from..self.complete_rows()] {
            let _ = write!(text, "{t:.9}");
            for x in v {
                let _ = write!(text, ",{x:.9e}");
            }
            text.push('\n');
        }
    }

    /// Appends the rows completed since the last call to `out/gauges.csv` (the first call
    /// writes the file whole, header included): a long run does not rewrite its series at
    /// every sample. A process killed mid-append can leave a cut last line; a restart
    /// writes the file again from the checkpoint's rows ([`Self::resume`]).
    pub fn append_csv(&mut self, out: &Path) -> Result<(), GaugeError> {
        if self.csv_rows > 0 && self.csv_rows == self.complete_rows() {
            return Ok(());
        }
        if self.csv_rows == 0 {
            self.write_csv(out)?;
            self.csv_rows = self.complete_rows();
            return Ok(());
        }
        let mut text = String::new();
        self.rows_as_csv(self.csv_rows, &mut text);
        let path = out.join("gauges.csv");
        let io = |source| crate::output::OutputError::Io { path: path.clone(), source };
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).map_err(io)?;
        std::io::Write::write_all(&mut f, text.as_bytes()).map_err(io)?;
        self.csv_rows = self.complete_rows();
        Ok(())
    }

    /// The series and running extremes, for a checkpoint.
    pub fn saved(&self) -> GaugeState {
        GaugeState {
            rows: self.rows.clone(),
            peaks: self.probes.iter().map(|p| p.peak).collect(),
            max_depth: self.probes.iter().map(|p| p.max_depth.clone()).collect(),
            means: self.probes.iter().map(|p| p.mean.clone()).collect(),
            pending: self.pending,
        }
    }

    /// Continues from a checkpoint's [`Self::saved`] (false if it has other gauges); with
    /// `out`, `gauges.csv` is written again with the checkpoint's rows, dropping any the
    /// killed run appended after it.
    pub fn resume(&mut self, state: GaugeState, out: Option<&Path>) -> Result<bool, GaugeError> {
        let n = self.probes.len();
        let widths = self.columns().len();
        let fits = state.peaks.len() == n
            && state.max_depth.iter().zip(&self.probes).all(|(m, p)| m.len() == p.max_depth.len())
            && state.max_depth.len() == n
            && state.rows.iter().all(|(_, v)| v.len() == widths)
            && (state.means.is_empty()
                || state.means.len() == n
                    && state.means.iter().zip(&self.probes).all(|(m, p)| m.is_some() == p.mean.is_some()))
            && state.pending.is_none_or(|p| p.row < state.rows.len());
        if !fits {
            return Ok(false);
        }
        for (p, m) in self.probes.iter_mut().zip(state.means) {
            p.mean = m;
        }
        for ((p, peak), depth) in self.probes.iter_mut().zip(state.peaks).zip(state.max_depth) {
            (p.peak, p.max_depth) = (peak, depth);
        }
        (self.rows, self.pending) = (state.rows, state.pending);
        if let Some(out) = out
            && !self.rows.is_empty()
        {
            self.write_csv(out)?;
        }
        self.csv_rows = self.complete_rows();
        Ok(true)
    }

    /// One PNG per gauge in `out/plots`, every column of the gauge a line, with its
    /// reference series against the first column where the scene names one (in the
    /// reference's nondimensional units when it has a scaling).
    pub fn write_plots(&self, out: &Path) -> Result<Vec<PathBuf>, GaugeError> {
        let dir = out.join("plots");
        std::fs::create_dir_all(&dir).map_err(|source| crate::output::OutputError::Io { path: dir.clone(), source })?;
        let mut written = Vec::new();
        let mut first = 0;
        for p in &self.probes {
            let cols = self.gauge_columns(p);
            let (unit, what) = match p.def.kind {
                GaugeKind::Pressure => ("Pa", "pressure"),
                GaugeKind::WaterLevel => ("m", "water level"),
                GaugeKind::FlowDepth => ("m", "flow depth"),
                GaugeKind::Front => ("m", "front position"),
                GaugeKind::Velocity => ("m/s", "velocity"),
                GaugeKind::Force if D == 2 => ("N/m", "force"),
                GaugeKind::Force => ("N", "force"),
                GaugeKind::Runup => ("m", "run-up"),
                GaugeKind::Inundation => ("m²", "inundated area"),
            };
            let mut fig = Figure::new(format!("{} ({what})", p.def.name), "t [s]", format!("{what} [{unit}]"));
            let scale = p.def.reference.as_ref().map(|r| Scale::new(r, p.def.kind, self.rho0, self.gravity));
            if let (Some(r), Some(scale)) = (&p.def.reference, &scale) {
                fig.x_label = scale.time_label();
                fig.y_label = scale.value_label(what, unit);
                let data = self.read_reference(r)?;
                fig = fig.with_series(Series::markers(r.label.clone(), data));
            }
            for (j, col) in cols.iter().enumerate() {
                let mut sim = self.series(first + j);
                if let Some(scale) = &scale {
                    for pt in sim.iter_mut() {
                        *pt = scale.apply(*pt);
                    }
                }
                let label = if cols.len() == 1 { "eisph".to_string() } else { format!("eisph {col}") };
                fig = fig.with_series(Series::line(label, sim));
            }
            first += cols.len();
            let path = dir.join(format!("{}.png", p.def.name));
            write_png(&path, &fig)?;
            written.push(path);
        }
        Ok(written)
    }

    /// At the end of a run: for every inundation gauge, its largest flow depth per cell as
    /// `inundation_<name>.asc` (ESRI ASCII grid as `eisph_geometry::terrain` reads it; in
    /// 2-D two equal rows from y = 0) and `inundation_<name>.png` (a colour map) in `out`.
    pub fn write_maps(&self, out: &Path) -> Result<Vec<PathBuf>, GaugeError> {
        let mut written = Vec::new();
        for p in &self.probes {
            let Some(g) = p.plan else { continue };
            // a 2-D scene is uniform across its width: its line is written as two equal rows
            // (the format, and the terrain reader, want at least two)
            let (nx, ny) = (g.dims[0], if D == 3 { g.dims[1] } else { 2 });
            let yll = if D == 3 { g.lo[1] } else { 0.0 };
            let mut text = format!(
                "ncols {nx}\nnrows {ny}\nxllcorner {:?}\nyllcorner {yll:?}\ncellsize {:?}\nNODATA_value -9999\n",
                g.lo[0], g.cell
            );
            for row in (0..ny).rev() {
                let row = if D == 3 { row } else { 0 };
                let line: Vec<String> = (0..nx).map(|i| format!("{:.6}", p.max_depth[row * nx + i])).collect();
                text.push_str(&line.join(" "));
                text.push('\n');
            }
            let asc = out.join(format!("inundation_{}.asc", p.def.name));
            write_atomic(&asc, text.as_bytes())?;
            let png = out.join(format!("inundation_{}.png", p.def.name));
            let map = HeatMap {
                title: format!("{}: largest flow depth [m]", p.def.name),
                origin: (g.lo[0], yll),
                cell: g.cell,
                dims: (nx, ny),
                values: (0..ny).flat_map(|j| p.max_depth[if D == 3 { j * nx } else { 0 }..][..nx].to_vec()).collect(),
            };
            write_heat_map(&png, &map)?;
            written.extend([asc, png]);
        }
        Ok(written)
    }

    fn read_reference(&self, r: &crate::scene::Reference) -> Result<Vec<(f64, f64)>, GaugeError> {
        Ok(read_reference(&self.scene_dir, r)?)
    }
}

/// A gauge's reference series in its own units (file relative to `scene_dir`).
pub fn read_reference(
    scene_dir: &Path,
    r: &crate::scene::Reference,
) -> Result<Vec<(f64, f64)>, reference::ReferenceError> {
    let file = if r.file.is_absolute() { r.file.clone() } else { scene_dir.join(&r.file) };
    let time = r.time_column.clone().unwrap_or_else(|| "time".into());
    match r.format {
        ReferenceFormat::FrontTable => reference::read_front_table(&file, &r.series),
        ReferenceFormat::Csv => reference::read_csv_columns(&file, &time, &r.series),
        ReferenceFormat::TrixiJson => reference::read_trixi_series(&file, &r.series),
        ReferenceFormat::SphericTest2 => reference::read_spheric_test2(&file, &r.series),
    }
}

/// Flow depth of a plan cell: the top of its highest fluid particle (centre + dx/2) minus
/// the ground, the top of its lowest wall particle (centre + dx/2; the domain's bottom
/// when the cell holds none); 0 without fluid.
fn inundation_depth(top: f64, ground: f64, dx: f64, bottom: f64) -> f64 {
    if top.is_nan() {
        return 0.0;
    }
    let ground = if ground.is_nan() { bottom } else { ground + 0.5 * dx };
    (top + 0.5 * dx - ground).max(0.0)
}

/// The map from a gauge's SI series to its reference's axes.
pub struct Scale {
    time: Option<f64>,
    value: Option<f64>,
    origin: f64,
    time_length: Option<f64>,
    value_length: Option<f64>,
    kind: GaugeKind,
}

impl Scale {
    pub fn new(r: &crate::scene::Reference, kind: GaugeKind, rho0: f64, gravity: f64) -> Self {
        let time = r.scaling.time_length_m.map(|l| (gravity / l).sqrt());
        let value = r.scaling.value_length_m.map(|l| match kind {
            GaugeKind::Pressure => rho0 * gravity * l,
            _ => l,
        });
        Self {
            time,
            value,
            origin: r.scaling.value_origin,
            time_length: r.scaling.time_length_m,
            value_length: r.scaling.value_length_m,
            kind,
        }
    }

    pub fn apply(&self, (t, v): (f64, f64)) -> (f64, f64) {
        (self.time.map_or(t, |s| t * s), self.value.map_or(v, |s| (v - self.origin) / s))
    }

    fn time_label(&self) -> String {
        match self.time_length {
            Some(l) => format!("t √(g/L), L = {l} m"),
            None => "t [s]".into(),
        }
    }

    fn value_label(&self, what: &str, unit: &str) -> String {
        match (self.value_length, self.kind) {
            (Some(l), GaugeKind::Pressure) => format!("p / (ρ0 g L), L = {l} m"),
            (Some(l), _) if self.origin != 0.0 => format!("({what} − {}) / L, L = {l} m", self.origin),
            (Some(l), _) => format!("{what} / L, L = {l} m"),
            (None, _) => format!("{what} [{unit}]"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn local_parts_round_trip_through_bytes() {
        let s = |id: u64, kind| Sample {
            id,
            kind,
            pos: Vector([0.1 * id as f64, -2.0, 3.5]),
            vel: Vector([1.0, f64::MIN_POSITIVE, -0.25]),
            rho: 998.5,
            p: 1.0e3 / id as f64,
        };
        let part = LocalPart::<3> {
            samples: vec![vec![s(3, Kind::Fluid), s(1, Kind::Dummy)], vec![], vec![s(2, Kind::Wall)]],
            fronts: vec![f64::NAN, 2.5, -1.0],
            tops: vec![0.5, f64::NAN, 7.0],
            cells: vec![vec![], vec![(0.25, f64::NAN), (f64::NAN, -0.5)], vec![]],
        };
        let back = LocalPart::<3>::decode(&part.encode()).expect("decodes");
        assert_eq!(format!("{back:?}"), format!("{part:?}"), "NaN compares by its text");
        let bytes = part.encode();
        assert_eq!(LocalPart::<3>::decode(&bytes[..bytes.len() - 1]), None, "a short message is rejected");
    }

    #[test]
    fn inundation_depth_is_fluid_top_over_ground_top() {
        assert_eq!(inundation_depth(f64::NAN, 0.0, 0.02, -1.0), 0.0);
        assert!((inundation_depth(0.39, -0.01, 0.02, -1.0) - 0.4).abs() < 1e-12);
        assert!((inundation_depth(0.39, f64::NAN, 0.02, -0.06) - 0.46).abs() < 1e-12, "no ground: the bottom");
        assert_eq!(inundation_depth(0.1, 0.5, 0.02, -1.0), 0.0, "fluid below the ground is no depth");
    }
}
