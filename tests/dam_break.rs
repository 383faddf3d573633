//! Dam breaks against experiment and a converged reference.
//!
//! - cases/dam_break_2d (column a × 2a, a/40) against Martin & Moyce (1952), set A: front
//!   speed dZ/dT over 1.5 ≤ T ≤ 3 within 10 % of the measured slope and mean |ΔZ| ≤ 0.3 for
//!   T ≤ 3. The numerical front leads the experiment by its gate-opening delay; the test
//!   prints the offset.
//! - cases/dam_break_2d_marrone (H = 0.6 m) against the TrixiParticles WCSPH run at
//!   H/dx = 400: front x/H at t √(g/H) = 1 and 2 within 3 % at H/dx = 40, closer at 80; the
//!   far-wall pressure sensors against De Courcy et al. (2024): RMS, correlation and the
//!   first peak's value and time, the medians of three draws of the chaotic impact, each
//!   bound from the engine's spread over 18 draws (see [`sensor_bounds`]); and against a
//!   peer: the median draw's worst sensor below that of the better of TrixiParticles' own
//!   WCSPH and EDAC runs at the same H/dx = 40, by the same metric, which must see those
//!   runs converge from H/dx = 40 to 80 to 400.

mod common;

use common::*;
use eisph::pressure_error::{Peak, PeakRule, PressureError, Tolerance, pressure_error};
use eisph::reference;
use eisph::setup;
use eisph::study::{FrontError, front_error};
use eisph_physics::probes;

/// Front position x [m] against time [s] up to `end`, sampled every step, with checks that
/// nothing became non-finite or crossed a wall of the tank `[0, hi]`.
fn front_series<const D: usize>(scene: &eisph::scene::Scene, end: f64, tank_hi: &[f64]) -> Vec<(f64, f64)> {
    let dx = scene.simulation.dx_m;
    let (mut solver, _) = setup::solver::<D>(scene).expect("scene builds");
    let fluid = fluid_count(solver.particles());
    let mut series = vec![(0.0, probes::front(&solver.sub, None).expect("fluid"))];
    while solver.time() < end {
        solver.step().expect("stable");
        series.push((solver.time(), probes::front(&solver.sub, None).expect("fluid")));
    }
    let ps = solver.particles();
    assert!(all_finite(ps));
    assert_eq!(through_tank_walls(ps, &vec![0.0; D], tank_hi, dx), 0, "fluid went through a wall");
    assert_eq!(fluid_count(ps), fluid, "fluid not conserved");
    series
}

/// Against Martin & Moyce set A for cases/dam_break_2d at resolution a/`res`, run to the
/// case's end: mean ΔZ, mean |ΔZ| (T ≤ 3) and the front speed ratio, and the front's course
/// error as `eisph study --error front` takes it (lead removed, over the whole run).
fn martin_moyce(res: usize) -> (f64, f64, f64, FrontError) {
    let a = 0.146;
    let t_scale = (2.0 * 9.81f64 / a).sqrt();
    let dx = a / res as f64;
    let scene =
        case_with("dam_break_2d", &[("simulation.dx_m", &format!("{dx:?}")), ("simulation.snapshots", "false")]);
    let sim: Vec<(f64, f64)> = front_series::<2>(&scene, scene.simulation.end_time_s, &[0.73, 0.438])
        .into_iter()
        .map(|(t, x)| (t * t_scale, x / a))
        .collect();
    let exp = reference::read_front_table(&reference("martin_moyce_koshizuka_oka_front.txt"), "A").expect("reference");
    let offsets: Vec<f64> = exp
        .iter()
        .filter(|(t, _)| *t <= 3.0)
        .map(|&(t, z)| reference::interpolate(&sim, t).expect("in range") - z)
        .collect();
    let mean_abs = offsets.iter().map(|d| d.abs()).sum::<f64>() / offsets.len() as f64;
    let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
    let slope_sim = reference::least_squares_slope(&sim, 1.5..=3.0).expect("slope");
    let slope_exp = reference::least_squares_slope(&exp, 1.5..=3.0).expect("slope");
    let course = front_error(&sim, &exp);
    println!(
        "Martin & Moyce at a/{res}: mean ΔZ = {mean:+.3} (numerical front ahead), mean |ΔZ| = {mean_abs:.3} over {} points; \
         dZ/dT = {slope_sim:.3} vs {slope_exp:.3} measured ({:+.1} %); course error {:.4} with the lead {:.3} removed",
        offsets.len(),
        100.0 * (slope_sim / slope_exp - 1.0),
        course.shifted,
        course.lead
    );
    (mean, mean_abs, slope_sim / slope_exp, course)
}

/// The experiment's gate took time to open, so an instantaneous release leads it by a
/// constant time once the surge runs (the offset stops growing after T ≈ 1.2), and the lead
/// grows as resolution removes numerical damping of the front: ≈ 0.19 at a/20, ≈ 0.23 at
/// a/40 (the shipped case), both printed and checked.
///
/// With that lead removed, the front's course must not get worse as the resolution rises
/// and must stay within 0.035 (ISPH's 0.030–0.032) at a/10, a/20 and a/40. Measured with the
/// case's sweeps (τ = 10⁻², cap 32): 0.033 / 0.030 / 0.030, each within ±0.0005 over a ±4 %
/// change of the Courant number; fixed K = 2 gave 0.032 / 0.043 / 0.049 and K = 4
/// 0.031 / 0.033 / 0.040, which this fails.
#[test]
fn martin_moyce_front() {
    const NOISE: f64 = 0.002;
    let mut course = Vec::new();
    for res in [10, 20, 40] {
        let (mean, mean_abs, speed, error) = martin_moyce(res);
        assert!(mean > 0.0, "the front should lead the experiment at a/{res}");
        assert!((speed - 1.0).abs() <= 0.10, "front speed off by {:+.1} % at a/{res}", 100.0 * (speed - 1.0));
        assert!(mean_abs <= 0.3, "mean |ΔZ| = {mean_abs:.3} above 0.3 at a/{res}");
        assert!(error.shifted <= 0.035, "front course error {:.4} above 0.035 at a/{res}", error.shifted);
        course.push((res, error.shifted));
    }
    for pair in course.windows(2) {
        let ((coarse, e_coarse), (fine, e_fine)) = (pair[0], pair[1]);
        assert!(
            e_fine <= e_coarse + NOISE,
            "the front course error grows with resolution: {e_coarse:.4} at a/{coarse}, {e_fine:.4} at a/{fine}"
        );
    }
}

/// x/H of the front at t √(g/H) = 1 and 2 for H/dx = `res`.
fn marrone_front(res: usize) -> [f64; 2] {
    let h = 0.6;
    let dx = h / res as f64;
    let length = (5.366 * res as f64).floor() * dx;
    let scene = case_with(
        "dam_break_2d_marrone",
        &[
            ("simulation.dx_m", &format!("{dx:?}")),
            ("wall[0].max_m", &format!("[{length:?}, 2.4]")),
            ("simulation.snapshots", "false"),
        ],
    );
    let t_scale = (9.81 / h).sqrt();
    let sim: Vec<(f64, f64)> = front_series::<2>(&scene, 2.05 / t_scale, &[length, 2.4])
        .into_iter()
        .map(|(t, x)| (t * t_scale, x / h))
        .collect();
    [1.0, 2.0].map(|t| reference::interpolate(&sim, t).expect("in range"))
}

#[test]
fn marrone_front_converges_to_reference() {
    let h = 0.6;
    let t_scale = (9.81f64 / h).sqrt();
    let reference: Vec<(f64, f64)> =
        reference::read_trixi_series(&reference("validation_reference_wcsph_400.json"), "max_x_coord_fluid_1")
            .expect("reference")
            .into_iter()
            .map(|(t, x)| (t * t_scale, x / h))
            .collect();
    let want = [1.0, 2.0].map(|t| reference::interpolate(&reference, t).expect("in range"));
    let at40 = marrone_front(40);
    let at80 = marrone_front(80);
    for (k, t) in [1, 2].iter().enumerate() {
        let e40 = at40[k] / want[k] - 1.0;
        let e80 = at80[k] / want[k] - 1.0;
        println!(
            "Marrone front at t√(g/H) = {t}: reference {:.3}, H/dx = 40: {:.3} ({:+.2} %), H/dx = 80: {:.3} ({:+.2} %)",
            want[k],
            at40[k],
            100.0 * e40,
            at80[k],
            100.0 * e80
        );
        assert!(e40.abs() <= 0.03, "H/dx = 40 off by {:.2} %", 100.0 * e40);
        assert!(e80.abs() < e40.abs(), "H/dx = 80 is not closer than 40");
    }
}

/// The far-wall sensors of cases/dam_break_2d_marrone: name and height above the floor [m].
const SENSORS: [(&str, f64); 4] = [("P1", 0.006), ("P2", 0.03), ("P3", 0.06), ("P4", 0.16)];

/// What a far-wall sensor's series (p/(ρ g H) against t √(g/H)) must meet against
/// De Courcy et al. (2024): RMS and correlation over 2.5 ≤ t√(g/H) ≤ 7, and the first peak's
/// value and time over the whole record up to 7 (for P1–P3 the first impact, De Courcy's
/// 2.5 at 2.42, 1.8 at 2.55, 1.25 at 2.73; P4 has none, its first peak is the plunging
/// wave's return, 1.0 at 6.43). Each bound is the engine's figure at H/dx = 40 (the shipped
/// case, with shifting) plus a margin, given with [`sensor_bounds`]; the targets
/// are [`Tolerance::IMPACT`] (RMS 0.10, peak 15 %, time 0.1).
#[derive(Clone, Copy, Debug)]
struct SensorBounds {
    rms: f64,
    correlation: f64,
    peak_relative: f64,
    peak_time: f64,
}

/// The bounds of sensor `name` on the median of three draws (see
/// [`marrone_pressure_sensors_against_de_courcy`]): RMS [ρgH], correlation, first peak
/// against De Courcy's and its delay [t√(g/H)].
///
/// From 18 draws at H/dx = 40 (2026-12-21; this solver and the one of branch `fused-pass`
/// (e11ab51, not kept; now `pressure.passes = 2`, README), whose EISPH step differs in where
/// the viscous term enters — each with θ = 0.1 (1 + k 10⁻⁶), k = −4 … 4; `eisph study cases/dam_break_2d_marrone.toml --error
/// pressure --window 2.5,7 --vary wall_damping=…`): the RMS and correlation bounds are
/// the worst single draw of the 18, the peak bounds cover both solvers' medians of the
/// test's three draws:
///
/// | sensor | RMS: mean ± sd, range | ρ range   | median peak, delay  | bounds                 |
/// |--------|-----------------------|-----------|---------------------|------------------------|
/// | P1     | 0.146 ± 0.024, 0.108–0.192 | 0.86–0.95 | +14 / +8 %, +0.008 | 0.19, 0.85, 25 %, 0.10 |
/// | P2     | 0.131 ± 0.016, 0.107–0.162 | 0.79–0.91 | +29 / +39 %, −0.10 / −0.11 | 0.17, 0.79, 50 %, 0.15 |
/// | P3     | 0.120 ± 0.017, 0.090–0.165 | 0.62–0.86 | +16 / +10 %, −0.02 / −0.10 | 0.16, 0.62, 30 %, 0.15 |
/// | P4     | 0.085 ± 0.011, 0.066–0.104 | 0.93–0.98 | +9 / +15 %, +0.09 / +0.11 | 0.11, 0.92, 25 %, 0.15 |
///
/// One draw was what these bounds used to be set from: it had RMS 0.108 / 0.107 / 0.116 /
/// 0.078 and passed bounds of 0.13 / 0.13 / 0.14 / 0.10, which 8 of the 9 draws of the same
/// solver miss. Against the targets (RMS 0.10, peak 15 %, time 0.1) every sensor
/// but P4 misses the RMS in the mean, by 0.02–0.05. A constant at each sensor's mean has
/// RMS 0.30 / 0.25 / 0.16 / 0.25 and no correlation; a copy of the measurement 0.05 s late
/// has its peak 0.2 late, 0.1 s late RMS 0.57 / 0.50 / 0.37 / 0.14: each fails
/// ([`de_courcy_check_rejects_a_constant_and_a_late_copy`]). The first peak is taken over the whole
/// record: over 2.5 ≤ t√(g/H) ≤ 7 alone, P1's impact (2.42) lies before the window, whose
/// first values then stand for both peaks and a late series could pass.
fn sensor_bounds(name: &str) -> SensorBounds {
    match name {
        "P1" => SensorBounds { rms: 0.19, correlation: 0.85, peak_relative: 0.25, peak_time: 0.10 },
        "P2" => SensorBounds { rms: 0.17, correlation: 0.79, peak_relative: 0.50, peak_time: 0.15 },
        "P3" => SensorBounds { rms: 0.16, correlation: 0.62, peak_relative: 0.30, peak_time: 0.15 },
        _ => SensorBounds { rms: 0.11, correlation: 0.92, peak_relative: 0.25, peak_time: 0.15 },
    }
}

/// A sensor's figures against De Courcy's: RMS and correlation over 2.5 ≤ t√(g/H) ≤ 7,
/// and the first peak taken over the whole record.
#[derive(Clone, Copy, Debug)]
struct SensorFigures {
    whole: PressureError,
    first: PressureError,
}

fn sensor_figures(series: &[(f64, f64)], measured: &[(f64, f64)]) -> SensorFigures {
    let rule = PeakRule::default();
    SensorFigures {
        whole: pressure_error(series, measured, (2.5, 7.0), &rule).expect("overlap"),
        first: pressure_error(series, measured, (0.0, 7.0), &rule).expect("overlap"),
    }
}

/// Figures `f` of sensor `name` as a line, and the bounds of [`sensor_bounds`] they miss,
/// each as a sentence (none: they pass).
fn figures_failures(name: &str, f: &SensorFigures) -> (String, Vec<String>) {
    let (b, whole, first) = (sensor_bounds(name), &f.whole, &f.first);
    let mut out = Vec::new();
    if whole.rms.is_nan() || whole.rms > b.rms {
        out.push(format!("RMS {:.3} > {}", whole.rms, b.rms));
    }
    // NaN for a constant series
    if whole.correlation.is_nan() || whole.correlation < b.correlation {
        out.push(format!("correlation {:.3} < {}", whole.correlation, b.correlation));
    }
    out.extend(first.failures(&Tolerance {
        rms: f64::INFINITY,
        peak_relative: b.peak_relative,
        peak_time: b.peak_time,
    }));
    let line = format!(
        "{name}: RMS {:.3} ρgH and correlation {:.2} over 2.5 ≤ t√(g/H) ≤ 7; first peak {:.2} at {:.2} against \
         {:.2} at {:.2} ({:+.1} %, {:+.3}); beyond the issue's bounds: {:?}",
        whole.rms,
        whole.correlation,
        first.peak.value,
        first.peak.time,
        first.reference_peak.value,
        first.reference_peak.time,
        100.0 * first.peak_relative_error(),
        first.peak_delay(),
        whole
            .failures(&Tolerance { peak_relative: f64::INFINITY, peak_time: f64::INFINITY, ..Tolerance::IMPACT })
            .into_iter()
            .chain(first.failures(&Tolerance { rms: f64::INFINITY, ..Tolerance::IMPACT }))
            .collect::<Vec<_>>()
    );
    (line, out)
}

/// Sensor `name`'s `series` against De Courcy's `measured` ([`figures_failures`]).
fn de_courcy_failures(name: &str, series: &[(f64, f64)], measured: &[(f64, f64)]) -> (String, Vec<String>) {
    figures_failures(name, &sensor_figures(series, measured))
}

/// The median of each figure over the draws (odd in number; one reference), as a line and
/// the bounds it misses. Each figure's median is taken on its own (the peak's value and
/// time of different draws): a bound on each is a bound on what half the draws reach.
fn median_failures(name: &str, draws: &[SensorFigures]) -> (String, Vec<String>) {
    let median = |of: &dyn Fn(&SensorFigures) -> f64| {
        let mut v: Vec<f64> = draws.iter().map(of).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (whole, first) = (draws[0].whole, draws[0].first);
    let f = SensorFigures {
        whole: PressureError { rms: median(&|f| f.whole.rms), correlation: median(&|f| f.whole.correlation), ..whole },
        first: PressureError {
            peak: Peak { value: median(&|f| f.first.peak.value), time: median(&|f| f.first.peak.time) },
            ..first
        },
    };
    let (line, failures) = figures_failures(name, &f);
    (format!("median of {}: {line}", draws.len()), failures)
}

fn de_courcy(name: &str) -> Vec<(f64, f64)> {
    let file = reference(&format!("decourcy_pressure_sensor_{name}.csv"));
    reference::read_csv_columns(&file, "time", name).expect("reference")
}

/// TrixiParticles.jl's own runs of this case (`cases/reference/validation_reference_{model}_{res}.json`:
/// WCSPH with δ-SPH density diffusion and Monaghan viscosity, or EDAC, at H/dx = `res`):
/// sensor `name` as p/(ρ g H) against t √(g/H).
fn trixi_sensor(model: &str, res: usize, name: &str) -> Vec<(f64, f64)> {
    let h = 0.6;
    let (rho_g_h, t_scale) = (1000.0 * 9.81 * h, (9.81f64 / h).sqrt());
    let file = reference(&format!("validation_reference_{model}_{res}.json"));
    let series = reference::read_trixi_series(&file, &format!("pressure_{name}_fluid_1")).expect("reference");
    series.into_iter().map(|(t, p)| (t * t_scale, p / rho_g_h)).collect()
}

/// The largest of the four sensors' RMS against De Courcy over 2.5 ≤ t√(g/H) ≤ 7, and
/// each sensor's line ([`figures_failures`]'s), for `draw`'s series in [`SENSORS`] order.
fn worst_rms(draw: &[Vec<(f64, f64)>]) -> (f64, Vec<String>) {
    let figures: Vec<(String, f64)> = SENSORS
        .iter()
        .zip(draw)
        .map(|((name, _), series)| {
            let f = sensor_figures(series, &de_courcy(name));
            (figures_failures(name, &f).0, f.whole.rms)
        })
        .collect();
    (figures.iter().map(|f| f.1).fold(0.0, f64::max), figures.into_iter().map(|f| f.0).collect())
}

/// The worst sensor's RMS of TrixiParticles' WCSPH and EDAC runs at H/dx = 40, the
/// engine's resolution in [`marrone_pressure_sensors_against_de_courcy`].
fn peers_worst_rms_at_40() -> [(&'static str, f64); 2] {
    ["wcsph", "edac"].map(|model| {
        let draw: Vec<_> = SENSORS.iter().map(|(name, _)| trixi_sensor(model, 40, name)).collect();
        (model, worst_rms(&draw).0)
    })
}

/// The metric sees a converging code converge: the worst sensor's RMS of each of
/// TrixiParticles' models falls from H/dx = 40 to 80 to 400 (the WCSPH run at 400 is also
/// the front's reference). Measured (2026-12-22), P1 / P2 / P3 / P4: WCSPH 0.232 /
/// 0.188 / 0.141 / 0.103 at 40, 0.163 / 0.137 / 0.117 / 0.096 at 80, 0.109 / 0.092 / 0.081 /
/// 0.075 at 400; EDAC 0.211 / 0.181 / 0.161 / 0.145, 0.131 / 0.118 / 0.110 / 0.108, 0.057 /
/// 0.045 / 0.047 / 0.045. Only EDAC at H/dx = 400 meets the 0.10 on every sensor.
#[test]
fn a_peer_s_runs_of_the_case_converge_on_de_courcy() {
    for (model, resolutions) in [("wcsph", &[40, 80, 400][..]), ("edac", &[40, 80, 400][..])] {
        let mut last = f64::INFINITY;
        for &res in resolutions {
            let draw: Vec<_> = SENSORS.iter().map(|(name, _)| trixi_sensor(model, res, name)).collect();
            let (worst, lines) = worst_rms(&draw);
            for line in lines {
                println!("TrixiParticles {model} H/dx = {res}: {line}");
            }
            assert!(worst < last, "{model}: worst sensor RMS {worst:.3} at H/dx = {res}, {last:.3} coarser");
            last = worst;
        }
    }
}

/// The far-wall sensors of one Marrone run (H/dx = 40) with θ = `wall_damping`, sampled
/// every 0.01 in t√(g/H) to 7, after checking that the fluid stayed finite and in the tank.
fn marrone_sensors(wall_damping: f64) -> Vec<Vec<(f64, f64)>> {
    let h = 0.6;
    let rho_g_h = 1000.0 * 9.81 * h;
    let t_scale = (9.81f64 / h).sqrt();
    let theta = format!("{wall_damping:?}");
    let scene =
        case_with("dam_break_2d_marrone", &[("simulation.snapshots", "false"), ("pressure.wall_damping", &theta)]);
    let (mut solver, _) = setup::solver::<2>(&scene).expect("scene builds");
    let fluid = fluid_count(solver.particles());
    let c = *solver.constants();
    let wall_x = 3.21;
    let mut series = vec![Vec::new(); SENSORS.len()];
    let mut next = 0.0;
    while solver.time() < 7.0 / t_scale {
        solver.step().expect("stable");
        if solver.time() >= next {
            next += 0.01 / t_scale;
            for (k, (_, z)) in SENSORS.iter().enumerate() {
                let p = probes::pressure_local(&solver.sub, &c, eisph_physics::Vector([wall_x, *z]));
                series[k].push((solver.time() * t_scale, p / rho_g_h));
            }
        }
    }
    assert!(all_finite(solver.particles()));
    assert_eq!(
        through_tank_walls(solver.particles(), &[0.0, 0.0], &[wall_x, 2.4], scene.simulation.dx_m),
        0,
        "θ = {theta}: fluid went through a wall"
    );
    assert_eq!(fluid_count(solver.particles()), fluid, "θ = {theta}: fluid not conserved");
    series
}

/// The flow after the impact is chaotic: a change of θ by one part in 10⁶, or any change
/// of the solver's rounding, moves a sensor's RMS by ±0.02–0.03 ρgH (P1 0.108–0.192 over
/// 18 draws, [`sensor_bounds`]). One run is one draw, so the figures checked are the
/// medians of three, θ = 0.1 and 0.1 (1 ± 10⁻⁶).
#[test]
fn marrone_pressure_sensors_against_de_courcy() {
    let draws: Vec<Vec<Vec<(f64, f64)>>> = [0.1, 0.1000001, 0.0999999].iter().map(|&t| marrone_sensors(t)).collect();
    let mut failed = Vec::new();
    // each draw's worst sensor's RMS
    let mut worst = vec![0.0f64; draws.len()];
    for (k, (name, _)) in SENSORS.iter().enumerate() {
        let measured = de_courcy(name);
        let figures: Vec<SensorFigures> = draws.iter().map(|draw| sensor_figures(&draw[k], &measured)).collect();
        for (d, f) in figures.iter().enumerate() {
            println!("draw {d}: {}", figures_failures(name, f).0);
            worst[d] = worst[d].max(f.whole.rms);
        }
        let (line, failures) = median_failures(name, &figures);
        println!("{line}");
        failed.extend(failures.into_iter().map(|f| format!("{name}: {f}")));
    }
    // against a peer at the same resolution: the median draw's worst sensor below the
    // better of TrixiParticles' WCSPH and EDAC runs' worst (0.232 and 0.211; this solver's
    // 0.150 ± 0.022 over nine draws)
    worst.sort_by(f64::total_cmp);
    let peers = peers_worst_rms_at_40();
    let best_peer = peers.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let median = worst[worst.len() / 2];
    println!("worst sensor's RMS, median of {}: {median:.3}; TrixiParticles at H/dx = 40: {peers:?}", worst.len());
    if median >= best_peer {
        failed.push(format!("worst sensor's RMS {median:.3}, not below a peer's at H/dx = 40, {best_peer:.3}"));
    }
    assert!(failed.is_empty(), "{failed:#?}");
}

/// The far-wall check can fail: De Courcy's own series at the gauge interval passes it; a
/// constant at each sensor's mean over 2.5 ≤ t√(g/H) ≤ 7 fails it on every sensor (no
/// correlation, RMS 0.16–0.30), and so does a copy of the measurement 0.05 s or 0.1 s late
/// (0.20 or 0.40 in t√(g/H): the first peak too late on every sensor; at 0.1 s the RMS too).
#[test]
fn de_courcy_check_rejects_a_constant_and_a_late_copy() {
    let t_scale = (9.81f64 / 0.6).sqrt();
    for (name, _) in SENSORS {
        let measured = de_courcy(name);
        let check = |what: &str, s: &[(f64, f64)]| {
            let (line, failures) = de_courcy_failures(name, s, &measured);
            println!("{what}: {line}\n    fails: {failures:?}");
            failures
        };
        let itself = check("measured", &bad_copy(&measured, (0.0, 7.0), 0.01, 0.0, false));
        assert!(itself.is_empty(), "{name}: the measurement fails its own check: {itself:?}");
        let constant = check("constant", &bad_copy(&measured, (2.5, 7.0), 0.01, 0.0, true));
        assert!(constant.iter().any(|f| f.starts_with("correlation NaN")), "{name}: {constant:?}");
        assert!(constant.iter().any(|f| f.starts_with("RMS")), "{name}: {constant:?}");
        for late in [0.05, 0.1] {
            let shifted =
                check(&format!("{late} s late"), &bad_copy(&measured, (0.0, 7.0), 0.01, late * t_scale, false));
            assert!(shifted.iter().any(|f| f.starts_with("first peak at")), "{name} {late} s late: {shifted:?}");
            if late == 0.1 {
                assert!(shifted.iter().any(|f| f.starts_with("RMS")), "{name} {late} s late: {shifted:?}");
            }
        }
    }
}
