//! `--error pressure[:NAME]`: the scene's pressure gauges against their references (see the
//! module docs of `study`). Here: which gauges, checked before anything runs; their
//! series, sampled as `eisph run` samples them; their figures and study.csv columns.

use super::{PressureOptions, StudyError};
use crate::gauges::{Gauges, Scale, read_reference};
use crate::pressure_error::{PeakRule, PressureError, pressure_error};
use crate::scene::{Gauge, GaugeKind, Scene};
use std::fmt::Write as _;
use std::path::Path;

/// A pressure gauge a study measures, with its reference in the reference's units.
pub(super) struct Target {
    pub(super) name: String,
    reference: Vec<(f64, f64)>,
    /// The gauge's SI series onto the reference's axes.
    scale: Scale,
    /// The asked window in the reference's time units (default: the reference's span).
    window: (f64, f64),
    /// How the first peaks are found (`--peak-smoothing`).
    peak: PeakRule,
    /// The reference's value axis, for the plot.
    pub(super) unit: String,
}

fn bad(option: &'static str, message: String) -> StudyError {
    StudyError::Input { option, message }
}

/// The gauges `--error pressure` (`gauge` None: every pressure gauge with a reference) or
/// `--error pressure:NAME` names in `scene`, with their references read; the window must
/// lie inside every reference and start before every variant in `variants` (label, scene)
/// ends.
pub(super) fn targets(
    scene: &Scene,
    gauge: Option<&str>,
    options: PressureOptions,
    variants: &[(String, &Scene)],
) -> Result<Vec<Target>, StudyError> {
    let window = options.window;
    let with_reference = |g: &&Gauge| g.kind == GaugeKind::Pressure && g.reference.is_some();
    let names = || {
        let names: Vec<&str> = scene.gauges.iter().filter(with_reference).map(|g| g.name.as_str()).collect();
        if names.is_empty() {
            "the scene has no pressure gauge with a reference".to_string()
        } else {
            format!("pressure gauges with a reference: {}", names.join(", "))
        }
    };
    let chosen: Vec<&Gauge> = match gauge {
        None => {
            let all: Vec<&Gauge> = scene.gauges.iter().filter(with_reference).collect();
            if all.is_empty() {
                let path = scene.path.display();
                return Err(bad("--error", format!("pressure: {path} has no pressure gauge with a reference")));
            }
            all
        }
        Some(name) => {
            let Some(g) = scene.gauges.iter().find(|g| g.name == name) else {
                return Err(bad("--error", format!("pressure:{name}: the scene has no gauge {name:?} ({})", names())));
            };
            if g.kind != GaugeKind::Pressure {
                return Err(bad(
                    "--error",
                    format!("pressure:{name}: gauge {name:?} is a {} gauge, not a pressure gauge", g.kind.name()),
                ));
            }
            if g.reference.is_none() {
                return Err(bad(
                    "--error",
                    format!("pressure:{name}: gauge {name:?} has no reference to compare with ({})", names()),
                ));
            }
            vec![g]
        }
    };
    if let Some((t0, t1)) = window
        && !(t0.is_finite() && t1.is_finite() && t0 < t1)
    {
        return Err(bad("--window", format!("{t0},{t1}: want finite T0 < T1")));
    }
    let peak = match options.peak_smoothing {
        None => PeakRule::default(),
        Some(w) if w.is_finite() && w >= 0.0 => PeakRule { smoothing: w, ..PeakRule::default() },
        Some(w) => return Err(bad("--peak-smoothing", format!("{w}: want a finite width ≥ 0"))),
    };
    let dir = scene.resolve(Path::new(""));
    let (rho0, g) = (scene.fluid.density_kg_m3, scene.fluid.gravity_m_s2);
    chosen
        .into_iter()
        .map(|gauge| {
            let r = gauge.reference.as_ref().expect("chosen with a reference");
            let reference = read_reference(&dir, r)?;
            let (r0, r1) = match (reference.first(), reference.last()) {
                (Some(a), Some(b)) => (a.0, b.0),
                _ => return Err(StudyError::Metric(format!("{}: the reference is empty", r.file.display()))),
            };
            let name = &gauge.name;
            let window = window.unwrap_or((r0, r1));
            if window.0 < r0 || window.1 > r1 {
                return Err(bad(
                    "--window",
                    format!(
                        "{},{} is outside gauge {name:?}'s reference {}, which spans {r0} to {r1}",
                        window.0,
                        window.1,
                        r.file.display()
                    ),
                ));
            }
            let scale = Scale::new(r, GaugeKind::Pressure, rho0, g);
            for (label, v) in variants {
                let end = scale.apply((v.simulation.end_time_s, 0.0)).0;
                if end <= window.0 {
                    return Err(bad(
                        "--window",
                        format!(
                            "gauge {name:?} is compared from {} on, but the variant {label} ends at {end:.4} in the reference's time units: run it longer (end_time) or move the window",
                            window.0
                        ),
                    ));
                }
            }
            let unit = match r.scaling.value_length_m {
                Some(l) => format!("p/(ρ0 g L), L = {l} m"),
                None => "Pa".to_string(),
            };
            Ok(Target { name: name.clone(), reference, scale, window, peak, unit })
        })
        .collect()
}

/// `scene` with only the targets' gauges, in the targets' order: what the study samples.
pub(super) fn sampled_scene(scene: &Scene, targets: &[Target]) -> Scene {
    let mut only = scene.clone();
    only.gauges = targets.iter().filter_map(|t| scene.gauges.iter().find(|g| g.name == t.name).cloned()).collect();
    only
}

/// Each target's figures from the recorded `gauges` of [`sampled_scene`] (column k is
/// target k); None where the run and the window share no time.
pub(super) fn figures<const D: usize>(targets: &[Target], gauges: &Gauges<D>) -> Vec<Option<PressureError>> {
    targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let sim: Vec<(f64, f64)> = gauges.series(k).into_iter().map(|p| t.scale.apply(p)).collect();
            pressure_error(&sim, &t.reference, t.window, &t.peak)
        })
        .collect()
}

/// The study's figures from the gauges': the largest RMS (the error), the largest
/// |peak/reference peak − 1| (secondary) and the reference's peak time minus the
/// simulation's of largest size (lead: positive when the simulation peaks early). NaN
/// when a gauge has none.
pub(super) fn summary(figures: &[Option<PressureError>]) -> (f64, f64, f64) {
    let all: Option<Vec<&PressureError>> = figures.iter().map(Option::as_ref).collect();
    let Some(all) = all.filter(|a| !a.is_empty()) else { return (f64::NAN, f64::NAN, f64::NAN) };
    let error = all.iter().map(|e| e.rms).fold(f64::NEG_INFINITY, f64::max);
    let secondary = all.iter().map(|e| e.peak_relative_error().abs()).fold(f64::NEG_INFINITY, f64::max);
    let lead = all.iter().map(|e| -e.peak_delay()).fold(0.0, |a: f64, b| if b.abs() > a.abs() { b } else { a });
    (error, secondary, lead)
}

/// Figures per gauge in study.csv, after the common columns.
const COLUMNS: [&str; 8] = ["rms", "peak", "ref_peak", "peak_time", "ref_peak_time", "correlation", "t0", "t1"];

/// The header cells of the gauges `names`, each followed by a comma.
pub(super) fn header(names: &[String]) -> String {
    let mut s = String::new();
    for name in names {
        for c in COLUMNS {
            let _ = write!(s, "{name}_{c},");
        }
    }
    s
}

/// The cells of one variant's figures (NaN where there are none), each followed by a comma.
pub(super) fn cells(figures: &[Option<PressureError>]) -> String {
    let mut s = String::new();
    for f in figures {
        let values = f.map_or([f64::NAN; 8], |e| {
            [
                e.rms,
                e.peak.value,
                e.reference_peak.value,
                e.peak.time,
                e.reference_peak.time,
                e.correlation,
                e.window.0,
                e.window.1,
            ]
        });
        for v in values {
            let _ = write!(s, "{v:.6e},");
        }
    }
    s
}
