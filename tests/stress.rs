//! Stability stress tests, shortened (`benches/stress.sh` runs the long versions): still water
//! over 20 000 steps keeps its pressure and stays still, the extremes of α and K survive a
//! short still-water run, and the dam break's Δt bisection brackets a finite stable limit,
//! above which the run stops with a diagnosis instead of NaNs. Figures quoted are from
//! `cargo test --release --test stress -- --nocapture`.

mod common;

use common::*;
use eisph::scene::Scene;
use eisph::stress::{self, Length, Limits, RunReport, StressOptions, Variant};
use eisph_physics::Particles;
use std::process::Command;

/// hydrostatic_2d at dx = 0.05 (720 fluid particles, H = 0.9 m) with a fixed Δt.
fn still_water(dt: f64) -> Scene {
    case_with("hydrostatic_2d", &[("simulation.dx_m", "0.05"), ("time_step.dt_s", &format!("{dt:?}"))])
}

/// dam_break_2d at a/20 (dx = 0.0073 m), to t = 0.3 s.
fn dam_break() -> Scene {
    case_with("dam_break_2d", &[("simulation.dx_m", "0.0073")])
}

fn steps(n: u64) -> Limits {
    Limits { length: Length::Steps(n), settle_time: None, max_ke: None }
}

/// Runs a 2-D variant, prints its line, and re-checks the final state of a stable run with
/// the shared helpers (the stress run checks every step itself).
fn run_2d(scene: &Scene, variant: Variant, limits: Limits) -> (RunReport, Particles<2>) {
    let (r, state) = stress::run_dim::<2>(scene, &variant, &limits, None).expect("the scene builds");
    println!("{r}");
    let f = &r.figures;
    for v in [f.ke_end, f.ke_max, f.energy_change, f.max_speed, f.dt_max] {
        assert!(v.is_finite(), "non-finite figure: {r}");
    }
    (r, state)
}

fn assert_sound(scene: &Scene, r: &RunReport, ps: &Particles<2>, tank_hi: &[f64]) {
    assert!(r.stable(), "{r}");
    assert_eq!((r.figures.through_walls, r.figures.lost), (0, 0), "{r}");
    assert!(all_finite(ps), "non-finite state: {r}");
    assert_eq!(through_tank_walls(ps, &[0.0, 0.0], tank_hi, scene.simulation.dx_m), 0, "{r}");
}

#[test]
fn still_water_20000_steps_keeps_its_pressure_and_stays_still() {
    // C = Δt √(2 g H)/dx = 0.026 (Δt = 3.125e-4 s), 6.25 s with a 1 s gravity ramp. Measured:
    // noise 0.30 % of ρ0 g H at the end, 0.49 % the largest sample after the ramp;
    // KE/(M g H) 6.3e-6 at the end, 2.0e-5 the largest after the ramp; pressure L2 error 0.48 %.
    // At C = 0.053 (Δt = 6.25e-4 s) the same water does not stay still: over 50 000 steps
    // its KE reaches 2e-3 M g H and the noise 1.2 % (benches/stress.sh; before the walls took
    // the fluid's pressure a particle crossed the side wall at step 10 122).
    let scene = still_water(3.125e-4);
    let (r, state) = run_2d(&scene, Variant::of(&scene), steps(20_000));
    assert_sound(&scene, &r, &state, &[2.0, 1.0]);
    assert_eq!(r.figures.steps, 20_000);
    let noise = r.figures.noise.expect("still water has a pressure noise");
    assert!(noise.particles > 500, "{} particles deeper than 3 dx", noise.particles);
    assert!(noise.relative < 0.01, "noise {:.3} % of ρ0 g H, bound 1 %", 100.0 * noise.relative);
    assert!(noise.max_relative < 0.015, "noise peaked at {:.3} % of ρ0 g H, bound 1.5 %", 100.0 * noise.max_relative);
    assert!(r.figures.ke_end < 5e-5, "KE/(M g H) {:.2e} at the end, bound 5e-5", r.figures.ke_end);
    assert!(r.figures.ke_max < 1e-4, "KE/(M g H) peaked at {:.2e} after the ramp, bound 1e-4", r.figures.ke_max);
    let dx = scene.simulation.dx_m;
    let (error, _) = hydrostatic_error(&state, 1000.0, 9.81, 0.9, 3.0 * dx);
    println!("pressure L2 error {:.3} %", 100.0 * error);
    assert!(error < 0.02, "pressure L2 error {:.3} %, bound 2 %", 100.0 * error);
}

#[test]
fn extremes_of_alpha_and_sweeps_survive_a_short_still_water_run() {
    // 4 000 steps (2.5 s, gravity ramped over the first 1 s) at C = 0.053, twice the shipped
    // one. Measured: α = 0: noise 0.27 %, KE 1.6e-5; K = 8: noise 0.35 %, KE 1.5e-5; α = 0.1
    // passes every check but boils: noise 29 % of ρ0 g H, KE 2.7e-3, |u| 0.7 m/s. (Without
    // the wall damping θ of extrapolated walls, α = 0 rang at 5.5 %.)
    let scene = still_water(6.25e-4);
    let base = Variant::of(&scene);
    for (variant, noise_bound) in [
        (Variant { alpha: 0.0, ..base }, 0.01),
        (Variant { sweeps: 8, ..base }, 0.01),
        (Variant { alpha: 0.1, ..base }, f64::INFINITY),
    ] {
        let (r, state) = run_2d(&scene, variant, steps(4_000));
        assert_sound(&scene, &r, &state, &[2.0, 1.0]);
        let noise = r.figures.noise.expect("still water").relative;
        assert!(noise < noise_bound, "α = {}, K = {}: noise {:.3} %", variant.alpha, variant.sweeps, 100.0 * noise);
    }
}

#[test]
fn dam_break_dt_bisection_finds_a_finite_stable_limit() {
    // Measured at a/20 with the case's sweeps (τ = 10⁻², cap 32): largest stable Δt 5.33e-3 s
    // (C = Δt √(2 g H)/dx = 1.75); at 5.73e-3 s (C = 1.88) the wall guard holds 11 of the 800
    // fluid particles at wall faces in one step (check `guard`, t = 0.22 s). With fixed K = 2
    // (shipped before): 2.09e-3 s (C = 0.69). (Before the walls took the fluid's pressure,
    // K = 1: 1.10e-3 s, C = 0.36, a particle through the left wall's layer.)
    let scene = dam_break();
    let mut opts = StressOptions::new(&scene);
    opts.dt_search = Some((1e-3, 1.3e-2));
    opts.bisections = 4;
    let report = stress::stress(&scene, &opts, |r| println!("{r}"), |_| {}).expect("runs").expect("rank 0");
    let search = &report.searches[0];
    println!("{search}");
    let stable = search.largest_stable.expect("the bracket's bottom is stable");
    let (unstable, diagnosis) = search.smallest_unstable.clone().expect("the bracket's top is unstable");
    assert!(1e-3 < stable && stable < unstable && unstable < 1.3e-2, "limit inside the bracket: {search}");
    assert!(unstable / stable < 1.2, "4 bisections of a 13× bracket leave a factor 1.18: {search}");
    assert!(diagnosis.step > 0 && diagnosis.pos.iter().all(|x| x.is_finite()), "{diagnosis}");
    assert_eq!(report.runs.len(), 6, "bottom, top and 4 bisections");
    for r in &report.runs {
        assert!(r.figures.ke_end.is_finite() && r.figures.ke_max.is_finite(), "{r}");
    }
}

#[test]
fn dam_break_far_above_the_limit_stops_with_a_diagnosis() {
    // Δt = 1.2e-2 s (C = 3.9, twice the limit found above) and 3e-2 s (C = 9.8). Measured: at
    // step 10 the wall guard holds more than 1 % of the fluid (check `guard`); at step 2 a particle
    // is behind the floor's wall layer (check `wall`).
    let scene = dam_break();
    for dt in [1.2e-2, 3e-2] {
        let (r, state) = run_2d(&scene, Variant { dt: Some(dt), ..Variant::of(&scene) }, steps(1_000));
        let d = r.failure.clone().unwrap_or_else(|| panic!("Δt = {dt} s must be unstable: {r}"));
        assert!(d.step >= 1 && d.step < 1_000 && d.time > 0.0, "{d}");
        assert_eq!(r.figures.steps, d.step - 1, "figures stop at the last step that passed: {r}");
        let ps = &state;
        let text = d.to_string();
        assert!(text.contains(&format!("check `{}` failed at step {}", d.check.name(), d.step)), "{text}");
        assert!(text.contains(&format!("particle id {}", d.id)), "{text}");
        let i = ps.id.iter().position(|&id| id == d.id).expect("the named particle exists");
        assert_eq!(ps.pos[i].0.to_vec(), d.pos, "the diagnosis gives the particle's position");
        if d.check == stress::Check::Wall {
            assert!(through_tank_walls(ps, &[0.0, 0.0], &[0.73, 0.438], scene.simulation.dx_m) > 0, "{d}");
        }
        // the replay reaches the same state: the dump's last particle row is the diagnosis
        let path = std::env::temp_dir().join(format!("eisph-stress-dump-{}-{dt}.csv", std::process::id()));
        stress::dump_failure(&scene, &r.variant, &d, 3, &path).expect("dump");
        let csv = std::fs::read_to_string(&path).expect("dump written");
        let _ = std::fs::remove_file(&path);
        let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
        let own: Vec<&Vec<&str>> = rows.iter().filter(|r| r[4] == "particle").collect();
        assert_eq!(own.len() as u64, d.step.min(3) + 1, "one row per step from 3 before the failure:\n{csv}");
        let last = own.last().expect("rows");
        assert_eq!(last[0].parse::<u64>().expect("step"), d.step);
        assert_eq!(last[5].parse::<u64>().expect("id"), d.id);
        let x: Vec<f64> = last[8..10].iter().map(|v| v.parse().expect("x")).collect();
        assert!(x.iter().zip(&d.pos).all(|(a, b)| (a - b).abs() <= 1e-8 * b.abs().max(1.0)), "{x:?} vs {:?}", d.pos);
        assert!(rows.iter().any(|r| r[4] == "neighbour"), "its neighbours are listed");
    }
}

#[test]
fn cli_writes_stress_csv_and_rejects_bad_options() {
    let out = std::env::temp_dir().join(format!("eisph-stress-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scene = root().join("cases/dam_break_2d.toml");
    let eisph = || {
        let mut c = Command::new(env!("CARGO_BIN_EXE_eisph"));
        c.arg("stress").arg(&scene).arg("--out").arg(&out);
        c
    };
    let ok = eisph().args(["--steps", "20", "--alpha", "0,1e-3", "--sweeps", "1,2"]).output().expect("runs");
    let stdout = String::from_utf8_lossy(&ok.stdout);
    println!("{stdout}");
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    assert_eq!(stdout.lines().filter(|l| l.ends_with(": stable")).count(), 4, "{stdout}");
    let csv = std::fs::read_to_string(out.join("stress.csv")).expect("stress.csv");
    assert_eq!(csv.lines().count(), 5, "header and one row per variant:\n{csv}");
    assert!(!csv.to_lowercase().contains("nan"), "{csv}");
    // C = 6.6 and above: the wall guard no longer holds the flow, the water falls through
    let unstable = eisph()
        .args(["--steps", "20", "--dt-search", "1e-2,5e-2", "--bisections", "1", "--dump-failure", "3"])
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&unstable.stdout);
    assert!(unstable.status.success(), "an unstable variant is a result, not an error");
    assert!(stdout.contains("largest stable Δt below the bracket's") && stdout.contains("check `"), "{stdout}");
    assert!(stdout.contains("failure-1.csv") && out.join("failure-1.csv").exists(), "{stdout}");
    for bad in [&["--dt-search", "1e-3,1e-4"][..], &["--dt-search", "1e-3"], &["--sweeps", "0"], &["--end-time", "0"]] {
        let o = eisph().args(bad).output().expect("runs");
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
    std::fs::remove_dir_all(&out).expect("clean up");
}
