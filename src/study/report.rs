//! What a study writes: study.csv, one row per variant, and pareto.png, error against wall
//! time.

use super::{Measure, Outcome, StudyError, pressure};
use crate::output::write_atomic;
use crate::plot::{Figure, Series, write_png};
use std::fmt::Write as _;
use std::path::Path;

/// study.csv: the axes' values, the common columns, each pressure gauge's figures
/// (`gauges`), the failure.
pub(super) fn write_csv(
    path: &Path,
    axes: &[(String, Vec<String>)],
    gauges: &[String],
    outcomes: &[Outcome],
) -> Result<(), StudyError> {
    let mut s = String::new();
    for (name, _) in axes {
        let _ = write!(s, "{name},");
    }
    s.push_str(
        "solver,dx_m,particles,fluid,ranks,steps,mean_dt_s,wall_s,us_per_particle_step,bytes_per_particle,metric,error,\
         secondary,lead,isph_iterations_per_step,sweeps_per_step,compression,",
    );
    s.push_str(&pressure::header(gauges));
    s.push_str("failure\n");
    for o in outcomes {
        for (_, v) in &o.overrides {
            let _ = write!(s, "{v},");
        }
        let figures: Vec<_> = o.pressure.iter().map(|(_, f)| *f).collect();
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.6e},{:.3},{:.4},{:.0},{},{:.6e},{:.6e},{:.4},{:.2},{:.3},{:.5},{}\"{}\"",
            o.solver,
            o.dx,
            o.particles,
            o.fluid,
            o.ranks,
            o.steps,
            o.mean_dt,
            o.wall_s,
            o.us_per_particle_step,
            o.bytes_per_particle,
            o.metric,
            o.error,
            o.secondary,
            o.lead,
            o.isph_iterations_per_step,
            o.sweeps_per_step,
            o.compression,
            pressure::cells(&figures),
            o.failure.replace('"', "'")
        );
    }
    write_atomic(path, s.as_bytes())?;
    Ok(())
}

/// Error against wall time, one curve per setting of the keys other than dx.
pub(super) fn write_pareto(
    path: &Path,
    scene: &Path,
    axes: &[(String, Vec<String>)],
    measure: &Measure,
    outcomes: &[Outcome],
) -> Result<(), StudyError> {
    let curve_keys: Vec<&str> = axes.iter().map(|(n, _)| n.as_str()).filter(|n| *n != "dx").collect();
    let mut curves: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for o in outcomes.iter().filter(|o| o.failure.is_empty()) {
        let label: Vec<String> = o
            .overrides
            .iter()
            .filter(|(k, _)| curve_keys.contains(&k.as_str()))
            .map(|(k, v)| if k == "pressure" { v.clone() } else { format!("{k}={v}") })
            .collect();
        let label = if label.is_empty() { o.solver.clone() } else { label.join(" ") };
        match curves.iter_mut().find(|(l, _)| *l == label) {
            Some((_, pts)) => pts.push((o.wall_s, o.error)),
            None => curves.push((label, vec![(o.wall_s, o.error)])),
        }
    }
    let what = match measure {
        Measure::Front => "front error: mean |ΔZ| against the reference, lead removed".to_string(),
        Measure::Hydrostatic => "pressure error: relative L2 against ρ0 g (H − z)".to_string(),
        Measure::Pressure(targets) => {
            let names: Vec<&str> = targets.iter().map(|t| t.name.as_str()).collect();
            let unit = targets.first().map_or("", |t| t.unit.as_str());
            match names[..] {
                [one] => format!("{one}: RMS against the reference [{unit}]"),
                _ => format!("max RMS over {} [{unit}]", names.join(", ")),
            }
        }
    };
    let name = scene.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let mut fig = Figure::new(format!("{name}: error against run time"), "wall time of the run [s]", what).log_log();
    for (label, mut pts) in curves {
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        fig = fig.with_series(Series::line(label, pts));
    }
    write_png(path, &fig)?;
    Ok(())
}
