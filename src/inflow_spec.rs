//! The scene's open boundaries as written: `[[inflow]]` inlets (a record of η and u from a
//! wide-area model, a solitary wave, a bore) and `[[outflow]]` sinks, and the checks that
//! need no other file ([`crate::inflow`] reads the records and builds the physics' inlets).
//!
//! ```toml
//! [[inflow]]
//! name = "offshore"
//! direction = "+x"          # the way the water flows in: +x, -x (3-D also +y, -y)
//! plane_m = 0.0             # where the inlet plane is along that axis
//! span_m = [0.0, 1.0]       # 3-D: the plane's extent along the other horizontal axis
//! bed_m = 0.0               # z of the ground under the inlet
//! layers = 4                # buffer columns (default: ⌈r_c/dx⌉)
//! source = { type = "record", file = "gauge.csv", time_column = "time_s",
//!            level_column = "eta_m", velocity_column = "u_m_s", level_offset_m = 0.0 }
//! # or { type = "solitary", height_m = 0.1, depth_m = 1.0, crest_time_s = 4.0 }
//! # or { type = "bore", level_m = 0.6, velocity_m_s = 1.0, initial_level_m = 0.5,
//! #      start_s = 0.0, ramp_s = 0.5 }
//!
//! [[outflow]]               # fluid entering this box leaves the domain
//! min_m = [9.5, 0.0]
//! max_m = [10.0, 2.0]
//! ```
//!
//! A record's level is the surface elevation in the scene's frame after adding
//! `level_offset_m` (a datum shift); its velocity is depth-averaged, positive into the
//! domain.

use eisph_physics::inflow::MAX_INLETS;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// An inlet as the scene gives it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InflowSpec {
    pub name: String,
    pub direction: String,
    pub plane_m: f64,
    #[serde(default)]
    pub span_m: Option<Vec<f64>>,
    pub bed_m: f64,
    #[serde(default)]
    pub layers: Option<usize>,
    pub source: SourceSpec,
}

/// What drives an inlet.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum SourceSpec {
    /// A CSV of time, surface elevation and depth-averaged velocity.
    Record {
        file: PathBuf,
        #[serde(default = "time_column")]
        time_column: String,
        #[serde(default = "level_column")]
        level_column: String,
        #[serde(default = "velocity_column")]
        velocity_column: String,
        #[serde(default)]
        level_offset_m: f64,
    },
    Solitary {
        height_m: f64,
        depth_m: f64,
        /// When the crest passes the plane (default: when η is 0.5 % of H at t = 0).
        #[serde(default)]
        crest_time_s: Option<f64>,
    },
    Bore {
        level_m: f64,
        velocity_m_s: f64,
        #[serde(default)]
        initial_level_m: Option<f64>,
        #[serde(default)]
        start_s: f64,
        #[serde(default)]
        ramp_s: f64,
    },
}

fn time_column() -> String {
    "time_s".into()
}
fn level_column() -> String {
    "eta_m".into()
}
fn velocity_column() -> String {
    "u_m_s".into()
}

/// A sink box.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutflowSpec {
    pub min_m: Vec<f64>,
    pub max_m: Vec<f64>,
}

/// (axis, sign) of a direction.
pub fn direction(s: &str, d: usize) -> Option<(usize, f64)> {
    match (s, d) {
        ("+x", _) => Some((0, 1.0)),
        ("-x", _) => Some((0, -1.0)),
        ("+y", 3) => Some((1, 1.0)),
        ("-y", 3) => Some((1, -1.0)),
        _ => None,
    }
}

/// Checks of a `d`-D scene's `[[inflow]]` and `[[outflow]]` that need no other file
/// (`eisph`: the scene's solver is EISPH; `resolve`: a path of the scene as a file): (key,
/// message) of the first failure.
pub fn validate(
    inflows: &[InflowSpec],
    outflows: &[OutflowSpec],
    d: usize,
    eisph: bool,
    resolve: &dyn Fn(&Path) -> PathBuf,
) -> Result<(), (String, String)> {
    let fail = |k: String, m: String| Err((k, m));
    if inflows.len() > MAX_INLETS {
        return fail("inflow".into(), format!("at most {MAX_INLETS} inlets, found {}", inflows.len()));
    }
    if (!inflows.is_empty() || !outflows.is_empty()) && !eisph {
        return fail(
            "pressure.solver".into(),
            "open boundaries ([[inflow]], [[outflow]]) need solver = \"eisph\" (ISPH and WCSPH have no inlet rows)"
                .into(),
        );
    }
    for (i, f) in inflows.iter().enumerate() {
        let key = |k: &str| format!("inflow[{i}].{k}");
        if direction(&f.direction, d).is_none() {
            let allowed = if d == 3 { "+x, -x, +y or -y" } else { "+x or -x" };
            return fail(key("direction"), format!("`{}` is not one of {allowed}", f.direction));
        }
        for (k, v) in [("plane_m", f.plane_m), ("bed_m", f.bed_m)] {
            if !v.is_finite() {
                return fail(key(k), format!("must be a finite number, not {v}"));
            }
        }
        match (&f.span_m, d) {
            (None, 3) => return fail(key("span_m"), "a 3-D inlet needs span_m = [from, to]".into()),
            (Some(_), 2) => return fail(key("span_m"), "a 2-D inlet has no span (the plane is a line)".into()),
            (Some(s), 3) if s.len() != 2 || !s.iter().all(|v| v.is_finite()) || s[1] <= s[0] => {
                return fail(key("span_m"), format!("must be two finite numbers, from < to, not {s:?}"));
            }
            _ => {}
        }
        if f.layers == Some(0) {
            return fail(key("layers"), "must be at least 1 (and cover r_c)".into());
        }
        let positive = |k: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err((key(k), format!("must be a positive number, not {v}"))) }
        };
        match &f.source {
            SourceSpec::Record { file, .. } => {
                let path = resolve(file);
                if !path.is_file() {
                    return fail(key("source.file"), format!("{} does not exist", path.display()));
                }
            }
            SourceSpec::Solitary { height_m, depth_m, crest_time_s } => {
                positive("source.height_m", *height_m)?;
                positive("source.depth_m", *depth_m)?;
                if let Some(t) = crest_time_s
                    && !t.is_finite()
                {
                    return fail(key("source.crest_time_s"), "must be a finite number".into());
                }
            }
            SourceSpec::Bore { level_m, velocity_m_s, initial_level_m, start_s, ramp_s } => {
                if level_m.is_nan() || !velocity_m_s.is_finite() || initial_level_m.is_some_and(|l| !l.is_finite()) {
                    return fail(key("source"), "levels and velocity must be finite numbers".into());
                }
                if *level_m <= f.bed_m {
                    return fail(key("source.level_m"), format!("{level_m} m is not above the bed ({} m)", f.bed_m));
                }
                if !(start_s.is_finite() && *start_s >= 0.0 && ramp_s.is_finite() && *ramp_s >= 0.0) {
                    return fail(key("source"), "start_s and ramp_s must be ≥ 0".into());
                }
            }
        }
    }
    for (i, o) in outflows.iter().enumerate() {
        for (k, v) in [("min_m", &o.min_m), ("max_m", &o.max_m)] {
            if v.len() != d || !v.iter().all(|x| x.is_finite()) {
                return fail(format!("outflow[{i}].{k}"), format!("needs {d} finite coordinates"));
            }
        }
        if (0..d).any(|k| o.max_m[k] <= o.min_m[k]) {
            return fail(format!("outflow[{i}].max_m"), "must exceed min_m on every axis".into());
        }
    }
    Ok(())
}
