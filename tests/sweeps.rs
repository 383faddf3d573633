//! Sweeps chosen per step from the residual (`[pressure] sweep_tolerance`,
//! `eisph_physics::sweeps`), checked against what they claim, on the a/10 dam break
//! (cases/dam_break_2d at dx = a/10, 200 fluid particles): the steps where the pressure
//! changes fast (the release, the front striking the far wall) take more sweeps than the
//! front's run-out along the floor, a step that stops before the cap has its residual under
//! the tolerance, and a tolerance no sweep reaches with cap K is fixed K bit for bit.

mod common;

use eisph::setup;
use eisph_physics::{Particles, StepStats, probes};

/// The far wall's inner face [m] and the spacing of the a/10 dam break.
const WALL_X: f64 = 0.73;
const DX: f64 = 0.0146;

/// Per step of the a/10 dam break up to `end` (or `max_steps`) with the given `[pressure]`
/// keys: time, front x and the step's figures; and the final particles.
fn dam_break(pressure: &[(&str, &str)], end: f64, max_steps: usize) -> (Vec<(f64, f64, StepStats)>, Particles<2>) {
    let mut keys = vec![("simulation.dx_m", "0.0146")];
    keys.extend_from_slice(pressure);
    // the case's own tolerance out, so that the keys alone choose the sweeps
    let scene = common::case_without("dam_break_2d", &["pressure.sweep_tolerance"], &keys);
    let (mut solver, _) = setup::solver::<2>(&scene).expect("scene builds");
    let mut steps = Vec::new();
    while solver.time() < end && steps.len() < max_steps {
        let s = solver.step().expect("stable");
        steps.push((solver.time(), probes::front(&solver.sub, None).expect("fluid"), s));
    }
    (steps, solver.particles().clone())
}

/// Mean sweeps per step of the steps ending in (a, b].
fn mean_sweeps(steps: &[(f64, f64, StepStats)], a: f64, b: f64) -> f64 {
    let w: Vec<f64> = steps.iter().filter(|(t, _, _)| *t > a && *t <= b).map(|(_, _, s)| s.sweeps as f64).collect();
    assert!(w.len() >= 10, "({a}, {b}]: {} steps", w.len());
    w.iter().sum::<f64>() / w.len() as f64
}

#[test]
fn fast_pressure_changes_take_more_sweeps_and_a_step_stops_under_the_tolerance() {
    let (tolerance, cap) = (1e-2, 32);
    let (steps, _) = dam_break(
        &[("pressure.sweeps", &cap.to_string()), ("pressure.sweep_tolerance", &tolerance.to_string())],
        0.4,
        usize::MAX,
    );
    // the front strikes the wall when it comes within dx of its face
    let hit = steps.iter().find(|(_, x, _)| *x >= WALL_X - DX).expect("the front reaches the far wall").0;
    let release = mean_sweeps(&steps, 0.0, 0.02);
    let run_out = mean_sweeps(&steps, hit - 0.15, hit);
    let impact = mean_sweeps(&steps, hit, hit + 0.05);
    println!(
        "front at the wall at t = {hit:.3} s; sweeps per step: release {release:.2}, run-out {run_out:.2}, impact {impact:.2}"
    );
    assert!(release > 1.5 * run_out, "release {release:.2} against run-out {run_out:.2}");
    assert!(impact > 1.2 * run_out, "impact {impact:.2} against run-out {run_out:.2}");
    let mut capped = 0;
    for (t, _, s) in &steps {
        assert!((1..=cap).contains(&s.sweeps), "t = {t:.4}: {} sweeps", s.sweeps);
        if s.sweeps < cap {
            assert!(
                s.sweep_residual <= tolerance,
                "t = {t:.4}: stopped at {} sweeps with ε = {:.3e}",
                s.sweeps,
                s.sweep_residual
            );
        } else {
            capped += 1;
        }
    }
    println!("{} steps, {capped} at the cap", steps.len());
    assert!(
        capped < steps.len() / 20,
        "{capped} of {} steps at the cap: the tolerance is not what stops them",
        steps.len()
    );
}

#[test]
fn an_unreachable_tolerance_with_cap_k_is_fixed_k_bit_for_bit() {
    let k = "3";
    let (fixed, a) = dam_break(&[("pressure.sweeps", k)], f64::INFINITY, 300);
    let (adaptive, b) =
        dam_break(&[("pressure.sweeps", k), ("pressure.sweep_tolerance", "1e-300")], f64::INFINITY, 300);
    for ((t, _, f), (_, _, s)) in fixed.iter().zip(&adaptive) {
        assert_eq!((f.sweeps, s.sweeps), (3, 3), "t = {t:.4}");
        assert_eq!(f, s, "t = {t:.4}: the step's figures differ");
    }
    assert_eq!(a.id, b.id);
    let bits = |ps: &Particles<2>| -> Vec<u64> {
        (0..ps.len())
            .flat_map(|i| ps.pos[i].0.into_iter().chain(ps.vel[i].0).chain([ps.p[i]]))
            .map(f64::to_bits)
            .collect()
    };
    assert_eq!(bits(&a), bits(&b), "positions, velocities or pressures differ from fixed K = {k}");
}
