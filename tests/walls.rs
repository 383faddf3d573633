//! Walls that hold: no fluid particle goes through a wall, in any impact case, counted from
//! the snapshots of a whole run as a user's script would ([`count_snapshots`]: every
//! snapshot, the scene's boxes, a centre past a wall's particle layer at dx/2 behind its
//! face is through it), and by the run's own per-step check (`summary.json`).
//!
//! Before the walls took the fluid's pressure (main at 2925e70), 73 of the 3 200 fluid
//! particles of cases/dam_break_2d_marrone had left the tank by its end, the first at
//! t = 0.65 s through the floor at the foot of the impacted wall; 2–4 % of every impact
//! case leaked the same way (`benches/walls.sh` runs the long ones).

mod common;

use common::*;
use eisph::run::{RunOptions, Summary, run};
use eisph::scene::Scene;
use std::path::PathBuf;

/// Runs `scene` to its end (or `end`) on `ranks` in-process ranks into a fresh folder and
/// counts its snapshots; the folder is removed.
fn run_and_count(name: &str, scene: &Scene, end: Option<f64>, ranks: usize) -> (SnapshotCount, Summary) {
    let dir: PathBuf = std::env::temp_dir().join(format!("eisph-walls-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions { out: dir.clone(), end_time: end, ranks: Some(ranks), ..RunOptions::default() };
    let summary = run(scene, &opts).expect("run").expect("rank 0 summary");
    let count = count_snapshots(scene, &dir);
    let _ = std::fs::remove_dir_all(&dir);
    let c = &summary.containment;
    println!(
        "{name}: {} fluid in {} snapshots, {} past a wall layer (first: {:?}); per step: {} through walls, \
         {} outside the domain, deepest {:.3} dx behind a face, wall guard {} particle-steps in {} steps",
        count.fluid,
        count.snapshots,
        count.through_max,
        count.first_through,
        c.fluid_through_walls,
        c.fluid_outside_domain,
        c.deepest_behind_face_dx,
        c.wall_guard_activations,
        summary.steps
    );
    (count, summary)
}

fn assert_contained(name: &str, count: &SnapshotCount, summary: &Summary) {
    assert!(count.snapshots >= 2, "{name}: {} snapshots", count.snapshots);
    assert!(count.conserved && count.fluid == summary.particles.fluid, "{name}: fluid not conserved");
    assert!(count.finite, "{name}: non-finite values in a snapshot");
    assert_eq!(
        count.through_max, 0,
        "{name}: fluid through a wall in the snapshots (first in {:?})",
        count.first_through
    );
    assert_eq!(summary.containment.fluid_through_walls, 0, "{name}: {:?}", summary.containment.first_through_wall);
    assert_eq!(summary.containment.first_through_wall, None);
}

/// The shipped Marrone case (H/dx = 40) to t √(g/H) = 7, through the far-wall impact and
/// the run-up and plunge that follow.
#[test]
fn regression_fluid_leaked_through_walls_under_impact() {
    let scene = case_with("dam_break_2d_marrone", &[]);
    let (count, summary) = run_and_count("marrone", &scene, None, 1);
    assert_contained("dam_break_2d_marrone", &count, &summary);
    assert!(summary.simulated_time_s * (9.81f64 / 0.6).sqrt() >= 7.0 - 1e-6);
}

/// The other shipped impact cases at their shipped resolution to their end, and coarser
/// twins of the two peer cases (the shipped ones take minutes; `benches/walls.sh` runs
/// them, the 3-D one to t = 2 s). Two in-process ranks: the halo carries the walls' and
/// the guard's neighbours.
#[test]
fn shipped_impact_cases_keep_their_fluid() {
    let cases: [(&str, Scene, Option<f64>); 4] = [
        ("dam_break_2d", case_with("dam_break_2d", &[]), None),
        ("dam_break_3d", case_with("dam_break_3d", &[]), None),
        ("peer_dam_break_2d at dx = 0.02", case_with("peer_dam_break_2d", &[("simulation.dx_m", "0.02")]), None),
        (
            "peer_dam_break_3d at dx = 0.04 to 1 s",
            case_with(
                "peer_dam_break_3d",
                &[
                    ("simulation.dx_m", "0.04"),
                    ("fluid_block[0].max_m", "[1.24, 1.0, 0.56]"),
                    ("wall[0].max_m", "[3.24, 1.0, 1.0]"),
                    ("simulation.output_interval_s", "0.1"),
                ],
            ),
            None,
        ),
    ];
    for (name, scene, end) in cases {
        let (count, summary) = run_and_count(&name.replace(' ', "_"), &scene, end, 2);
        assert_contained(name, &count, &summary);
    }
}

/// `pressure.gradient = "corrected"` (not shipped: still water does not hold, README
/// "Pressure gradient") on the shipped dam break to its end, on two in-process ranks: the
/// corrected gradient reads the halo's pressures and the walls' extrapolated ones, and
/// must hold the fluid as the symmetric form does.
#[test]
fn the_corrected_gradient_keeps_the_dam_break_fluid() {
    let scene = case_with("dam_break_2d", &[("pressure.gradient", "\"corrected\"")]);
    let (count, summary) = run_and_count("dam_break_2d_corrected", &scene, None, 2);
    assert_contained("dam_break_2d, corrected gradient", &count, &summary);
}
