//! SPHERIC Test 2 (cases/spheric_test2: Kleefsman et al. 2005, 3-D dam break on a box) at
//! dx = 0.04 m, run to t = 2 s, against the measurements in
//! cases/reference/spheric_test2_exp_data.dat:
//!
//! - P1 (sensor face of 9 mm on the box's upstream face, 0.021 m above the floor): the
//!   impact onset, the first time P1 exceeds 10 % of the measured peak over 0–2 s (the
//!   same threshold for both series), within 0.03 s of the measured onset;
//! - H2 (in the tank, 0.992 m before the downstream wall) and H4 (in the reservoir): RMS
//!   error against the measurement, interpolated onto the gauge times, ≤ 0.03 m over 0–2 s;
//! - the last snapshot: every fluid particle still there, inside the tank (x, y within
//!   its walls, z above its floor: no centre past a wall layer, dx/2 behind a face, as
//!   every containment check counts), every field finite; no fluid centre through a wall
//!   in any snapshot.
//!
//! At dx = 0.04 m the scene's boxes round onto the lattice (`eisph check --dx 0.04`): the
//! tank is 3.24 m long (+0.02 m at its downstream end), the water 1.24 × 1.0 × 0.56 m, the
//! box 0.16 × 0.40 × 0.16 m with its upstream face where the experiment's is.

mod common;

use common::*;
use eisph::reference::{interpolate, read_spheric_test2};
use eisph::run::{RunOptions, run};
use eisph_physics::Kind;
use std::time::Instant;

const END: f64 = 2.0;

/// RMS of `sim` − `measured` (interpolated at the simulated times) over t ≤ END.
fn rms_against(sim: &[(f64, f64)], measured: &[(f64, f64)]) -> f64 {
    let d: Vec<f64> =
        sim.iter().filter(|(t, _)| *t <= END).filter_map(|(t, v)| interpolate(measured, *t).map(|m| v - m)).collect();
    (d.iter().map(|x| x * x).sum::<f64>() / d.len().max(1) as f64).sqrt()
}

// Measured 2026-12-21 (2 shared cores, 135 s wall, 2 829 steps): P1 onset 0.4203 s against
// 0.3940 s (+0.026 s, limit 0.03 s), P1 peak 29.9 kPa against 11.2 kPa (the impact spike,
// issue 13), H2 RMS 0.021 m and H4 0.010 m (limit 0.03 m); no centre past a wall layer in
// any step (the deepest 0.28 dx behind a face), 12 centres at the face in the last
// snapshot (at most 0.063 dx behind it: the wall guard's floor), 20 splashed over the
// 1 m tank's open top and out of the domain box (counted, not lost). The test was
// ignored while the checks took the scene's 3.22 m tank for the 3.24 m one the walls
// are built on at this dx, which counted fluid at the built face as through the wall.
#[test]
fn spheric_test2_at_dx_0_04_meets_the_measurements() {
    let scene = case_with(
        "spheric_test2",
        &[
            ("simulation.dx_m", "0.04"),
            ("simulation.output_interval_s", "0.5"),
            ("simulation.gauge_interval_s", "0.004"),
        ],
    );
    let dir = std::env::temp_dir().join(format!("eisph-spheric-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let started = Instant::now();
    let opts = RunOptions { out: dir.clone(), end_time: Some(END), ..RunOptions::default() };
    let summary = run(&scene, &opts).expect("run").expect("rank 0 summary");
    println!("dx = 0.04 m to t = {END} s: {} steps, {:.0} s wall", summary.steps, started.elapsed().as_secs_f64());
    let csv = std::fs::read_to_string(dir.join("gauges.csv")).expect("gauges.csv");
    let data = reference("spheric_test2_exp_data.dat");
    let measured = |s: &str| read_spheric_test2(&data, s).expect("reference");

    let (p1, p1_exp) = (gauge_column(&csv, "P1_Pa"), measured("P1"));
    let window = |s: &[(f64, f64)]| s.iter().filter(|(t, _)| *t <= END).copied().collect::<Vec<_>>();
    let peak = |s: &[(f64, f64)]| window(s).into_iter().fold((0.0, f64::MIN), |a, b| if b.1 > a.1 { b } else { a });
    let (t_peak_exp, peak_exp) = peak(&p1_exp);
    let (t_peak, peak_sim) = peak(&p1);
    let threshold = 0.1 * peak_exp;
    let (t_on, t_on_exp) = (onset(&p1, threshold), onset(&p1_exp, threshold).expect("measured onset"));
    println!(
        "P1: onset (> {threshold:.0} Pa) {t_on:?} s against {t_on_exp:.4} s; peak {peak_sim:.0} Pa at {t_peak:.3} s \
         against {peak_exp:.0} Pa at {t_peak_exp:.3} s; RMS {:.0} Pa",
        rms_against(&p1, &p1_exp)
    );
    let mut rms = Vec::new();
    for h in ["H1", "H2", "H3", "H4"] {
        let e = rms_against(&gauge_column(&csv, &format!("{h}_m")), &measured(h));
        println!("{h}: RMS {e:.4} m");
        rms.push((h, e));
    }

    let count = count_snapshots(&scene, &dir);
    let last = read_fluid(snapshots(&dir).last().expect("a snapshot"));
    let first = common::read_snapshot(snapshots(&dir).first().expect("a snapshot"));
    let fluid0 = first.kind().iter().filter(|&&k| k == Kind::Fluid as u64).count();
    let (lx, ly, layer) = (3.24, 1.0, 0.5 * 0.04);
    let beyond =
        |x: &&[f64; 3], by: f64| !(x[0] >= -by && x[0] <= lx + by && x[1] >= -by && x[1] <= ly + by && x[2] >= -by);
    let at_face = last.pos.iter().filter(|x| beyond(x, 0.0)).count();
    let outside = last.pos.iter().filter(|x| beyond(x, layer)).count();
    println!("last snapshot: {at_face} centres behind a face, {outside} past its wall layer");
    println!("{count:?}; last snapshot: {} fluid of {fluid0}, {outside} outside the tank", last.id.len());
    println!("output kept in {} unless the test passes", dir.display());

    assert!(last.finite && count.finite, "non-finite state");
    assert_eq!(last.id.len(), fluid0, "fluid lost");
    assert!(count.conserved, "fluid count changed between snapshots");
    assert_eq!(outside, 0, "fluid outside the tank");
    assert_eq!(count.through_max, 0, "fluid through a wall: {:?}", count.first_through);
    let t_on = t_on.expect("P1 never reached 10 % of the measured peak");
    assert!((t_on - t_on_exp).abs() <= 0.03, "P1 onset {t_on:.4} s against {t_on_exp:.4} s");
    for (h, e) in rms {
        if h == "H2" || h == "H4" {
            assert!(e <= 0.03, "{h} RMS {e:.4} m");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
