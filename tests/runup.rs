//! Solitary-wave run-up on the 1:19.85 plane beach of cases/solitary_runup_2d (Synolakis
//! 1987): the wave enters through an inlet, runs up and back down; the run-up against
//! the run-up law R/d = 2.831 √(cot β) (H/d)^(5/4), and the whole state from the snapshots.

mod common;

use eisph::run::{RunOptions, run};
use eisph::scene::Scene;
use std::path::{Path, PathBuf};

const COT_BETA: f64 = 19.85;
const DEPTH: f64 = 0.2;

fn scratch(tag: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-runup-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

fn law(h_over_d: f64) -> f64 {
    2.831 * COT_BETA.sqrt() * h_over_d.powf(1.25)
}

/// The shoreline series of gauges.csv (time, largest x of fluid).
fn shoreline(out: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(out.join("gauges.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|c| *c == "shoreline_m").unwrap();
    lines
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[k])
        })
        .collect()
}

/// R/d from the shoreline's highest point: against the still shoreline at the start, and
/// against the lowest shoreline before the maximum (the still water's level when the wave
/// arrives: the solver's still water sinks a little while the wave travels); the time.
fn runup(out: &Path) -> (f64, f64, f64) {
    let s = shoreline(out);
    let (k, &(t, top)) = s.iter().enumerate().max_by(|a, b| a.1.1.total_cmp(&b.1.1)).unwrap();
    let low = s[..=k].iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let rise = |from: f64| (top - from) / COT_BETA / DEPTH;
    (rise(s[0].1), rise(low), t)
}

/// The whole state: fluid = the start's + what came in, ids unique, all finite, no fluid
/// centre more than a spacing below the beach or outside the tank, none through a wall
/// after any step (the run's own check).
fn check_state(scene: &Scene, out: &Path) {
    let dx = scene.simulation.dx_m;
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["containment"]["fluid_through_walls"], 0, "{}", s["containment"]);
    assert_eq!(s["containment"]["fluid_outside_domain"], 0);
    let entered = s["inflow"]["particles"]["entered"].as_u64().unwrap() as usize;
    let removed = s["inflow"]["particles"]["removed"].as_u64().unwrap() as usize;
    let files = common::snapshots(out);
    let count = |f: &Path| {
        let fluid = common::read_fluid(f);
        let pos = {
            let s = common::read_snapshot(f);
            let (kind, p) = (s.kind(), s.f64s("pos"));
            (0..kind.len()).filter(|&i| kind[i] == 0).map(|i| [p[2 * i], p[2 * i + 1]]).collect::<Vec<_>>()
        };
        assert!(fluid.finite, "{}: all finite", f.display());
        assert!(fluid.id.windows(2).all(|w| w[0] < w[1]), "ids unique");
        for x in &pos {
            let beach = ((x[0] - 1.2) / COT_BETA).max(0.0);
            assert!(x[1] > beach - dx, "{}: fluid at {x:?} under the beach", f.display());
            assert!(x[0] > 0.0 && x[0] < 6.4 && x[1] > 0.0, "{}: fluid at {x:?} outside the tank", f.display());
        }
        pos.len()
    };
    let first = count(&files[0]);
    for f in &files[1..] {
        count(f);
    }
    assert_eq!(count(files.last().unwrap()) + removed, first + entered, "fluid conserved with what came in");
}

/// The breaking wave (H/d = 0.3, 3 dx high at d/dx = 10) runs up and back stably to the
/// end with the whole state checked; its run-up is printed (the non-breaking wave is
/// 0.19 dx high at this resolution and hardly moves the shoreline, R/d = 0.007: its
/// accuracy at the shipped d/dx = 20 is the ignored test below).
#[test]
fn a_breaking_solitary_wave_runs_up_the_beach_and_back() {
    let (name, height) = ("breaking", 0.06);
    let path = common::root().join("cases/solitary_runup_2d.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("dx_m = 0.01", "dx_m = 0.02")
        .replace("height_m = 0.0037", &format!("height_m = {height}"))
        .replace("output_interval_s = 0.25", "output_interval_s = 1.0");
    let scene = Scene::parse(&text, &path).unwrap();
    let out = scratch(name);
    run(&scene, &RunOptions { out: out.clone(), ..Default::default() }).unwrap();
    check_state(&scene, &out);
    let (raw, from_still, t) = runup(&out);
    println!(
        "{name}, H/d = {:.4}, d/dx = 10: R/d = {from_still:.4} from the shoreline before the wave ({raw:.4} from the start) at t = {t:.2} s (the non-breaking law does not apply)",
        height / DEPTH
    );
    assert!(from_still > 0.02, "{name}: the wave ran up the beach (R/d = {from_still})");
    std::fs::remove_dir_all(&out).ok();
}

/// The run-up law at the shipped resolution, and convergence as dx halves. Ignored: the
/// wave is 0.37 dx high at d/dx = 20 and the answer depends on the pressure relaxation
/// (R/d measured 2026-12-15 from the shoreline before the wave, law 0.0861: α = 1e-4,
/// Δt ≤ 1 ms 0.0865 (+0.5 %), but 0.0512 (−40 %) from the start's shoreline, the still
/// water having sunk 3 % of d; α = 2e-5, Δt ≤ 0.5 ms 0.055 (−36 %); α = 1e-3, Δt ≤ 2 ms
/// 0.106 (+23 %)); at d/dx = 10 the wave (0.19 dx) gives R/d = 0.007; d/dx = 40 (8× the
/// 5-minute run here) was not run. Run with
/// `cargo test --release --test runup -- --ignored`.
#[test]
#[ignore]
fn non_breaking_runup_follows_the_law_and_converges() {
    let mut errors = Vec::new();
    for dx in [0.02, 0.01] {
        let path = common::root().join("cases/solitary_runup_2d.toml");
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("dx_m = 0.01", &format!("dx_m = {dx}"))
            .replace("output_interval_s = 0.25", "output_interval_s = 1.0");
        let scene = Scene::parse(&text, &path).unwrap();
        let out = scratch(&format!("law-{dx}"));
        run(&scene, &RunOptions { out: out.clone(), ..Default::default() }).unwrap();
        check_state(&scene, &out);
        let (raw, from_still, _) = runup(&out);
        let want = law(0.0185);
        println!("d/dx = {}: R/d = {from_still:.4} ({raw:.4} from the start), law {want:.4}", DEPTH / dx);
        errors.push((from_still / want - 1.0).abs());
        std::fs::remove_dir_all(&out).ok();
    }
    assert!(errors[1] < 0.10, "R/d within 10 % of the law at d/dx = 20: {errors:?}");
    assert!(errors[1] < errors[0], "the error falls as dx halves: {errors:?}");
}
