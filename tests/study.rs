//! `eisph study` as a user runs it: a grid of variants of a shipped case, each measured
//! against the case's reference, written to study.csv and pareto.png; bad `--vary`,
//! `--error`, `--window` or `--peak-smoothing` input exits with 2 before anything runs.

mod common;

use std::process::Command;

fn eisph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eisph")).args(args).current_dir(common::root()).output().expect("eisph runs")
}

/// Runs `eisph study CASE --vary VARY` into a fresh folder named after `tag`; returns the
/// folder (removed by the caller) after checking the command succeeded.
fn study(case: &str, vary: &str, tag: &str) -> std::path::PathBuf {
    study_with(case, vary, &[], tag)
}

/// [`study`] with more options (`--error`, `--window`).
fn study_with(case: &str, vary: &str, options: &[&str], tag: &str) -> std::path::PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-study-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let mut args = vec!["study", case, "--vary", vary, "--out", out.to_str().expect("utf-8"), "--quiet"];
    args.extend(options);
    let o = eisph(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    println!("{}", String::from_utf8_lossy(&o.stdout));
    out
}

/// Rows of study.csv as header → value maps.
fn read_csv(path: &std::path::Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(path).expect("study.csv");
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(String::from).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(String::from)).collect()).collect()
}

fn number(row: &std::collections::HashMap<String, String>, key: &str) -> f64 {
    row[key].parse().unwrap_or_else(|_| panic!("{key} = {:?} is not a number", row[key]))
}

/// Still water at dx = 0.1 and 0.05 after the 1 s gravity ramp and 0.5 s of settling, with
/// the three solvers. Measured: EISPH 1.70 % → 0.56 %, WCSPH 0.33 % → 0.38 % (its floor is
/// the compression of a weakly compressible fluid, ∝ 1/c0², not dx), ISPH 2.06 % → 1.67 %
/// (its surface sinks: see the README). Checks the hydrostatic error is what
/// tests/hydrostatic.rs would accept (≤ 2 %; ISPH ≤ 3 %), that EISPH's falls with dx, and
/// that the fixed Δt followed dx (Δt ∝ dx; WCSPH's is also held by its acoustic limit
/// 0.2 h/c0, just above it here).
#[test]
fn hydrostatic_study_writes_csv_and_plot() {
    let out = study("cases/hydrostatic_2d.toml", "dx=0.1,0.05,pressure=eisph,isph,wcsph,end_time=1.5", "hydro");
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 6);
    assert!(std::fs::metadata(out.join("pareto.png")).expect("pareto.png").len() > 10_000);
    for (solver, bound) in [("eisph", 0.02), ("isph", 0.03), ("wcsph", 0.02)] {
        let of: Vec<_> = rows.iter().filter(|r| r["pressure"] == solver).collect();
        let (coarse, fine) = (number(of[0], "error"), number(of[1], "error"));
        assert!(of.iter().all(|r| r["metric"] == "hydrostatic" && r["failure"] == "\"\""));
        assert!(coarse <= bound && fine <= bound, "{solver}: error {coarse} → {fine}");
        assert!(solver != "eisph" || fine < coarse, "{solver}: error {coarse} → {fine} should fall with dx");
        assert!(number(of[1], "wall_s") > 0.0 && number(of[1], "us_per_particle_step") > 0.0);
    }
    let dt = |solver: &str, dx: &str| {
        number(rows.iter().find(|r| r["pressure"] == solver && r["dx"] == dx).expect("row"), "mean_dt_s")
    };
    // hydrostatic_2d: Δt = 1.25e-4 s at dx = 0.02; WCSPH also ≤ 0.2 h/c0, c0 = 10 √(2 g H)
    assert!((dt("eisph", "0.05") - 3.125e-4).abs() < 1e-12);
    assert!((dt("eisph", "0.1") - 6.25e-4).abs() < 1e-12);
    let acoustic = 0.2 * 1.4 * 0.1 / (10.0 * (2.0 * 9.81 * 0.9f64).sqrt());
    for dx in ["0.1", "0.05"] {
        let limit = acoustic * dx.parse::<f64>().expect("dx") / 0.1;
        assert!(dt("wcsph", dx) <= limit.min(dt("eisph", dx)) * (1.0 + 1e-9), "WCSPH Δt at dx = {dx}");
    }
    std::fs::remove_dir_all(&out).ok();
}

/// `dt_max` varies `time_step.max_s` of an adaptive scene: the dam break's first steps, at
/// rest, take the cap (the CFL bound needs speed), so the capped variant's mean Δt is at most
/// the cap and the other's clearly above it.
#[test]
fn dt_max_caps_the_adaptive_step() {
    let out = study("cases/dam_break_2d.toml", "dx=0.0146,dt_max=2e-4,1e-3,end_time=0.05", "dtmax");
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 2);
    let mean_dt = |cap: &str| number(rows.iter().find(|r| r["dt_max"] == cap).expect("row"), "mean_dt_s");
    assert!(mean_dt("2e-4") <= 2e-4 * (1.0 + 1e-9), "capped mean Δt {}", mean_dt("2e-4"));
    assert!(mean_dt("1e-3") > 3e-4, "uncapped mean Δt {}", mean_dt("1e-3"));
    std::fs::remove_dir_all(&out).ok();
}

/// A `--vary` axis of two values reaches the scene: the still-water errors of the two
/// variants differ, and each row names its value in the column `key`.
fn axis_is_applied(vary: &str, key: &str, values: [&str; 2], tag: &str) {
    let out = study("cases/hydrostatic_2d.toml", vary, tag);
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 2);
    let error = |v: &str| number(rows.iter().find(|r| r[key] == v).expect("row"), "error");
    let [a, b] = values;
    assert!(error(a).is_finite() && error(b).is_finite());
    assert_ne!(error(a), error(b), "{key} was not applied");
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn kernel_is_varied() {
    axis_is_applied(
        "dx=0.1,kernel=wendland_c2,cubic_spline,end_time=0.2",
        "kernel",
        ["wendland_c2", "cubic_spline"],
        "kernel",
    );
}

/// θ of the extrapolated walls.
#[test]
fn wall_damping_is_varied() {
    axis_is_applied("dx=0.1,end_time=0.2,wall_damping=0,0.1", "wall_damping", ["0", "0.1"], "wall-damping");
}

/// The corrected pressure gradient on the dam break at a/10: both forms keep the front course
/// within the test's 0.035 of Martin & Moyce (measured 0.0329 symmetric, 0.0326 corrected),
/// and the two runs differ. `eisph check` warns of the corrected form's still water.
#[test]
fn gradient_is_varied() {
    let out = study("cases/dam_break_2d.toml", "dx=0.0146,gradient=symmetric,corrected", "gradient");
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 2);
    let error = |v: &str| number(rows.iter().find(|r| r["gradient"] == v).expect("row"), "error");
    for form in ["symmetric", "corrected"] {
        assert!(error(form) <= 0.035, "{form}: front course error {}", error(form));
    }
    assert_ne!(error("symmetric"), error("corrected"), "gradient was not applied");
    std::fs::remove_dir_all(&out).ok();
    let warned = |form: &str| {
        let scene = common::case_with("dam_break_2d", &[("pressure.gradient", &format!("{form:?}"))]);
        eisph::check::warnings(&scene).iter().any(|w| w.contains("pressure.gradient"))
    };
    assert!(warned("corrected") && !warned("symmetric"));
}

/// `sweeps_per_step` counts the Jacobi sweeps: K of a fixed-K variant exactly, and at
/// least one and at most the cap with a tolerance.
#[test]
fn sweeps_per_step_is_the_sweep_count() {
    let out = study("cases/hydrostatic_2d.toml", "dx=0.1,end_time=0.2,sweeps=1,3,sweep_tolerance=1e-300,0.5", "sweeps");
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 4);
    for r in &rows {
        let (k, tolerance, per_step) =
            (number(r, "sweeps"), number(r, "sweep_tolerance"), number(r, "sweeps_per_step"));
        if tolerance < 1e-100 {
            assert_eq!(per_step, k, "τ = 0: K sweeps every step");
        } else {
            assert!((1.0..=k).contains(&per_step), "τ = {tolerance}, cap {k}: {per_step} sweeps a step");
        }
    }
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn bad_vary_exits_2_before_running() {
    let out = std::env::temp_dir().join(format!("eisph-study-bad-{}", std::process::id()));
    for (vary, needle) in [
        ("dxx=0.1", "unknown key \"dxx\""),
        ("dx=0.1,abc", "not a number"),
        ("pressure=eisph,fast", "pressure.solver"),
        ("dx=-0.1", "simulation.dx_m"),
        ("kernel=gaussian", "simulation.kernel"),
        ("wall_damping=1.5", "pressure.wall_damping"),
        ("gradient=steep", "pressure.gradient"),
        ("pressure=wcsph,gradient=corrected", "pressure.gradient"),
    ] {
        let o = eisph(&["study", "cases/hydrostatic_2d.toml", "--vary", vary, "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{vary}: {err}");
        assert!(err.contains(needle), "{vary}: want {needle:?} in {err}");
        assert!(!out.join("study.csv").exists(), "{vary}: nothing may be written");
    }
}

/// The reference solvers against experiment: cases/dam_break_2d at a/20 with ISPH and
/// WCSPH, front against Martin & Moyce. Measured: front course (lead removed) mean |ΔZ|
/// 0.030 (ISPH) and 0.032 (WCSPH), leads 0.19 and 0.185, unshifted 0.23 and 0.22 (EISPH:
/// 0.040, 0.225, 0.26). Bounds: course within 0.06, a positive lead below 0.4 (the gate
/// delay), raw mean |ΔZ| ≤ 0.3 as tests/dam_break.rs asks of EISPH.
#[test]
fn reference_solvers_follow_martin_moyce() {
    let out = study("cases/dam_break_2d.toml", "dx=0.0073,pressure=isph,wcsph", "db");
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 2);
    for r in &rows {
        let (course, raw, lead) = (number(r, "error"), number(r, "secondary"), number(r, "lead"));
        assert_eq!(r["metric"], "front");
        assert!(course <= 0.06, "{}: front course error {course}", r["pressure"]);
        assert!(lead > 0.0 && lead < 0.4, "{}: lead {lead}", r["pressure"]);
        assert!(raw <= 0.3, "{}: mean |ΔZ| {raw}", r["pressure"]);
    }
    let isph = rows.iter().find(|r| r["pressure"] == "isph").expect("isph row");
    assert!(number(isph, "isph_iterations_per_step") >= 1.0, "ISPH iterated");
    std::fs::remove_dir_all(&out).ok();
}

/// Impact pressure on the far wall of the Marrone dam break at H/dx = 20, run to
/// t √(g/H) = 3.03 (past the first impact at 2.4): every sensor against De Courcy's series,
/// then P2 alone over a window. Checks the columns, that the figures are finite and in
/// range, that the reference's first peaks are De Courcy's (P1 2.53 at 2.43 as a 0.05 moving
/// average, the raw maximum being 2.59 at 2.416) and the error is the largest RMS.
/// Measured at dx = 0.03: RMS 1.23 (P1), 0.80, 0.78, 0.05 (P4, still dry but for its slow
/// rise); the first impact peaks at 2.51 for P1–P3, late by 0.08 on P1.
#[test]
fn pressure_study_measures_every_sensor_against_de_courcy() {
    let case = "cases/dam_break_2d_marrone.toml";
    let out = study_with(case, "dx=0.03,end_time=0.75", &["--error", "pressure"], "pressure");
    let rows = read_csv(&out.join("study.csv"));
    assert_eq!(rows.len(), 1);
    let r = &rows[0];
    assert_eq!((r["metric"].as_str(), r["failure"].as_str()), ("pressure", "\"\""));
    let end = 0.75 * (9.81f64 / 0.6).sqrt();
    let mut largest = 0.0f64;
    for (gauge, start) in [("P1", 2.36), ("P2", 2.36), ("P3", 2.388637359427487), ("P4", 2.4651329069933716)] {
        let x = |c: &str| number(r, &format!("{gauge}_{c}"));
        for c in ["rms", "peak", "ref_peak", "peak_time", "ref_peak_time", "correlation", "t0", "t1"] {
            assert!(x(c).is_finite(), "{gauge}_{c} = {}", x(c));
        }
        assert!(x("rms") > 0.0 && x("rms") < 3.0, "{gauge}: RMS {}", x("rms"));
        assert!(x("correlation").abs() <= 1.0, "{gauge}: correlation {}", x("correlation"));
        assert!((x("t0") - start).abs() < 1e-5, "{gauge}: the window starts with the reference, {}", x("t0"));
        assert!(x("t1") <= end && x("t1") > end - 0.02, "{gauge}: the window ends with the run, {}", x("t1"));
        for t in ["peak_time", "ref_peak_time"] {
            assert!((x("t0")..=x("t1")).contains(&x(t)), "{gauge}: {t} {} outside the window", x(t));
        }
        assert!(x("peak") >= 0.0 && x("peak") < 10.0, "{gauge}: peak {}", x("peak"));
        largest = largest.max(x("rms"));
    }
    assert!((number(r, "P1_ref_peak") - 2.53).abs() < 0.01 && (number(r, "P1_ref_peak_time") - 2.43).abs() < 0.01);
    assert!(number(r, "P1_peak") > 1.0, "the water reached P1: {}", number(r, "P1_peak"));
    assert!((number(r, "error") - largest).abs() <= 1e-6 * largest, "the error is the largest RMS");
    assert!(std::fs::metadata(out.join("pareto.png")).expect("pareto.png").len() > 10_000);
    let gauges = std::fs::read_to_string(out.join("variant-1/gauges.csv")).expect("the variant's gauges");
    assert!(gauges.starts_with("time_s,P1_Pa,P2_Pa,P3_Pa,P4_Pa\n"), "{}", &gauges[..60.min(gauges.len())]);
    assert!(out.join("variant-1/plots/P1.png").exists());
    std::fs::remove_dir_all(&out).ok();

    let out =
        study_with(case, "dx=0.03,end_time=0.75", &["--error", "pressure:P2", "--window", "2.4,2.9"], "pressure-p2");
    let rows = read_csv(&out.join("study.csv"));
    let r = &rows[0];
    assert_eq!(r["metric"], "pressure:P2");
    assert!(!r.contains_key("P1_rms"), "only P2 is measured");
    assert_eq!((number(r, "P2_t0"), number(r, "P2_t1")), (2.4, 2.9));
    assert_eq!(number(r, "error"), number(r, "P2_rms"));
    std::fs::remove_dir_all(&out).ok();

    // without the moving average the first peaks are the raw samples': De Courcy's P1
    // maximum, 2.590 at 2.416
    let out = study_with(case, "dx=0.03,end_time=0.75", &["--error", "pressure:P1", "--peak-smoothing", "0"], "raw");
    let r = &read_csv(&out.join("study.csv"))[0];
    let (peak, at) = (number(r, "P1_ref_peak"), number(r, "P1_ref_peak_time"));
    assert!((peak - 2.5903).abs() < 1e-3 && (at - 2.4163).abs() < 1e-3, "raw reference peak {peak} at {at}");
    assert!(number(r, "P1_peak").is_finite() && number(r, "P1_peak") > 1.0, "{}", number(r, "P1_peak"));
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn bad_pressure_error_or_window_exits_2_before_running() {
    let out = std::env::temp_dir().join(format!("eisph-study-bad-pressure-{}", std::process::id()));
    let out_arg = out.to_str().expect("utf-8");
    let marrone = "cases/dam_break_2d_marrone.toml";
    for (case, options, needles) in [
        (marrone, &["--error", "pressure:P9"][..], &["--error", "no gauge \"P9\"", "P1, P2, P3, P4"][..]),
        (marrone, &["--error", "pressure:front"], &["--error", "\"front\" is a front gauge, not a pressure gauge"]),
        (
            "cases/hydrostatic_2d.toml",
            &["--error", "pressure:p_bottom_centre"],
            &["\"p_bottom_centre\" has no reference"],
        ),
        ("cases/hydrostatic_2d.toml", &["--error", "pressure"], &["--error", "no pressure gauge with a reference"]),
        (marrone, &["--error", "pressure", "--window", "2.0,3.0"], &["--window", "outside gauge \"P1\"", "2.36"]),
        (marrone, &["--error", "pressure:P4", "--window", "2.4,3.0"], &["--window", "\"P4\"", "2.465"]),
        (marrone, &["--error", "pressure:P1", "--window", "2.9,2.5"], &["--window", "T0 < T1"]),
        (marrone, &["--error", "pressure:P1", "--window", "2.5"], &["--window", "T0,T1"]),
        (marrone, &["--error", "front", "--window", "2.5,2.9"], &["--window", "--error pressure only"]),
        (marrone, &["--error", "pressure:P1", "--peak-smoothing", "-0.01"], &["--peak-smoothing", "-0.01", "≥ 0"]),
        (marrone, &["--error", "front", "--peak-smoothing", "0.01"], &["--peak-smoothing", "--error pressure only"]),
        (marrone, &["--error", "pressure:"], &["--error", "gauge name"]),
    ] {
        let mut args = vec!["study", case, "--vary", "dx=0.03,end_time=0.75", "--out", out_arg];
        args.extend(options);
        let o = eisph(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{options:?}: {err}");
        for needle in needles {
            assert!(err.contains(needle), "{options:?}: want {needle:?} in {err}");
        }
        assert!(!out.exists(), "{options:?}: nothing may be written");
    }
    // a variant that ends before the reference starts has nothing to compare
    let o =
        eisph(&["study", marrone, "--vary", "dx=0.03,end_time=0.75,0.5", "--error", "pressure:P1", "--out", out_arg]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("--window") && err.contains("end_time=0.5") && err.contains("\"P1\""), "{err}");
    assert!(!out.exists(), "nothing may be written");
}
