//! The scene's open boundaries for the solver: each inlet's forcing (a record read and
//! checked here), its buffer checked against the resolution and the basin, and the sinks
//! ([`crate::inflow_spec`] holds the scene's keys).

use crate::inflow_spec::{InflowSpec, SourceSpec, direction};
use crate::reference::read_csv_columns;
use crate::scene::{Scene, SceneError, WallKind};
use eisph_physics::inflow::{Forcing, Inflow, Inlet, MAX_SLOTS, Sink};
use eisph_physics::{Params, Vector};

/// The forcing of inlet `i` (a record is read and checked here: errors name its file and
/// line, located at the inlet's `source.file`).
fn forcing(scene: &Scene, i: usize, spec: &InflowSpec, g: f64) -> Result<Forcing, SceneError> {
    let err = |k: &str, m: String| scene.error_at(&format!("inflow[{i}].{k}"), m);
    Ok(match &spec.source {
        SourceSpec::Record { file, time_column, level_column, velocity_column, level_offset_m } => {
            let path = scene.resolve(file);
            let read =
                |col: &str| read_csv_columns(&path, time_column, col).map_err(|e| err("source.file", e.to_string()));
            let level = read(level_column)?;
            let speed = read(velocity_column)?;
            if level.len() < 2 {
                return Err(err("source.file", format!("{}: needs at least two rows", path.display())));
            }
            for (k, w) in level.windows(2).enumerate() {
                if w[1].0.partial_cmp(&w[0].0) != Some(std::cmp::Ordering::Greater) {
                    // header on line 1, rows from line 2 (blank lines aside)
                    return Err(err(
                        "source.file",
                        format!("{}: line {}: time {} does not increase", path.display(), k + 3, w[1].0),
                    ));
                }
            }
            if let Some((k, _)) =
                level.iter().zip(&speed).enumerate().find(|(_, (l, u))| !(l.1.is_finite() && u.1.is_finite()))
            {
                return Err(err(
                    "source.file",
                    format!("{}: line {}: a level or velocity is not finite", path.display(), k + 2),
                ));
            }
            Forcing::Table {
                time: level.iter().map(|r| r.0).collect(),
                level: level.iter().map(|r| r.1 + level_offset_m).collect(),
                speed: speed.iter().map(|r| r.1).collect(),
            }
        }
        SourceSpec::Solitary { height_m, depth_m, crest_time_s } => {
            let (h, d) = (*height_m, *depth_m);
            let kc = (3.0 * h / (4.0 * d * d * d)).sqrt() * (g * (d + h)).sqrt();
            // sech²(a) = 0.005 at a = acosh(√200)
            let crest_time = crest_time_s.unwrap_or_else(|| 200f64.sqrt().acosh() / kc);
            Forcing::Solitary { height: h, depth: d, crest_time }
        }
        SourceSpec::Bore { level_m, velocity_m_s, initial_level_m, start_s, ramp_s } => Forcing::Bore {
            level0: initial_level_m.unwrap_or(*level_m),
            level: *level_m,
            speed: *velocity_m_s,
            start: *start_s,
            ramp: *ramp_s,
        },
    })
}

/// The highest level a forcing reaches [m].
fn highest(f: &Forcing, bed: f64) -> f64 {
    match f {
        Forcing::Table { level, .. } => level.iter().copied().fold(bed, f64::max),
        Forcing::Solitary { height, depth, .. } => bed + depth + height,
        Forcing::Bore { level0, level, .. } => level0.max(*level),
    }
}

/// The scene's inlets and sinks for the solver, checked against the resolution: the
/// buffer (L columns behind the plane) inside the tank if there is one, at most
/// [`MAX_SLOTS`] slots per column.
pub fn build<const D: usize>(scene: &Scene, params: &Params) -> Result<Inflow<D>, SceneError> {
    let dx = params.dx;
    let g = params.gravity;
    let support = params.kernel(D).support();
    let mut inflow = Inflow::default();
    for (i, spec) in scene.inflows.iter().enumerate() {
        let err = |k: &str, m: String| scene.error_at(&format!("inflow[{i}].{k}"), m);
        let (axis, sign) = direction(&spec.direction, D).ok_or_else(|| err("direction", "bad direction".into()))?;
        let layers = spec.layers.unwrap_or((support / dx).ceil() as usize);
        if (layers as f64) * dx < support - 1e-9 * dx {
            return Err(err(
                "layers",
                format!("{layers} columns of {dx} m do not cover the kernel support r_c = {support:.4} m"),
            ));
        }
        let f = forcing(scene, i, spec, g)?;
        let span = spec.span_m.as_ref().map_or((0.0, 0.0), |s| (s[0], s[1]));
        let top = highest(&f, spec.bed_m) + dx;
        let inlet = Inlet::<D>::new(i, axis, sign, spec.plane_m, span, spec.bed_m, top, layers, f, dx, g);
        if inlet.transverse * inlet.levels > MAX_SLOTS {
            return Err(err(
                "span_m",
                format!("{} slots per column, more than {MAX_SLOTS}", inlet.transverse * inlet.levels),
            ));
        }
        let basin = scene
            .walls
            .iter()
            .find(|w| w.kind == WallKind::Tank)
            .map(|t| (t.min_m[axis], t.max_m[axis]))
            .or_else(|| scene.site.as_ref().map(|s| (s.min_m[axis], s.max_m[axis])));
        if let Some((lo, hi)) = basin {
            let back = spec.plane_m - sign * layers as f64 * dx;
            let inside = if sign > 0.0 { back >= lo - 1e-9 } else { back <= hi + 1e-9 };
            if !inside {
                return Err(err(
                    "plane_m",
                    format!(
                        "the buffer ({layers} columns of {dx} m behind the plane, to {back:.4} m) does not fit in the tank or site"
                    ),
                ));
            }
        }
        inflow.inlets.push(inlet);
    }
    for o in &scene.outflows {
        let corner = |v: &[f64]| Vector::from_slice(v).unwrap_or(Vector::ZERO);
        inflow.sinks.push(Sink { min: corner(&o.min_m), max: corner(&o.max_m) });
    }
    Ok(inflow)
}
