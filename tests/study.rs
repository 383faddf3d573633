//! `eisph study` as a user runs it: a grid of variants of a shipped case, each measured
//! against the case's reference, written to study.csv and pareto.png; bad `--vary` input
//! exits with 2 before anything runs.

mod common;

use std::process::Command;

fn eisph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eisph")).args(args).current_dir(common::root()).output().expect("eisph runs")
}

/// Runs `eisph study CASE --vary VARY` into a fresh folder named after `tag`; returns the
/// folder (removed by the caller) after checking the command succeeded.
fn study(case: &str, vary: &str, tag: &str) -> std::path::PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-study-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = eisph(&["study", case, "--vary", vary, "--out", out.to_str().expect("utf-8"), "--quiet"]);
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

#[test]
fn bad_vary_exits_2_before_running() {
    let out = std::env::temp_dir().join(format!("eisph-study-bad-{}", std::process::id()));
    for (vary, needle) in [
        ("dxx=0.1", "unknown key \"dxx\""),
        ("dx=0.1,abc", "not a number"),
        ("pressure=eisph,fast", "pressure.solver"),
        ("dx=-0.1", "simulation.dx_m"),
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
