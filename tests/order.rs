//! Particle order: how many fluid particles crowd a neighbour (closer than dx/2), counted
//! from the snapshots of a whole run as a user's script would ([`crowded_shares`]). The
//! target (issue 13): fewer than 0.5 % at every snapshot of the Marrone case (H/dx = 40
//! and 80) and of `dam_break_2d`, with the fluid's mean ⟨ρ⟩ kept near ρ0.
//!
//! On the initial lattice no particle is crowded. The interior shift (`pressure.shifting`,
//! A = 20, as the Marrone case ships) alone leaves 6.9 % of the Marrone fluid crowded
//! (3.1 % at H/dx = 80) and 3.6 % of dam_break_2d's, most of it in the unshifted
//! free-surface row, where p = 0 and nothing holds particles apart along the surface. With
//! the surface row's spacing shift (`pressure.shifting_surface = 1`,
//! `eisph_physics::shifting`) the worst snapshots measured 0.38 % (Marrone, H/dx = 40),
//! 0.27 % (H/dx = 80, not run here: minutes) and 0.19 % (dam_break_2d, A = 20); these tests
//! assert the target with that option on. The cases do not ship it: on the Marrone case it
//! raises the De Courcy sensors' RMS beyond the draws' scatter (nine θ draws each: P1
//! 0.149 ± 0.024 → 0.179 ± 0.027 ρgH, P2 0.129 ± 0.020 → 0.160 ± 0.018; README "Particle
//! shifting"). Every run must also keep the fluid's mean ⟨ρ⟩ near ρ0: a
//! shift that spreads or packs the fluid shows there first (twice the surface stiffness
//! packed the Marrone fluid by 13 %).

mod common;

use common::*;
use eisph::run::{RunOptions, run};

/// The largest crowded share of any snapshot of `case` run with `overrides`, after
/// checking that every particle stayed, finite and inside the walls, and that the fluid's
/// mean ⟨ρ⟩/ρ0 stayed within 0.95 … 1.02 (the surface rows' cut-off support alone takes
/// ~3 % once the flow has splashed).
fn worst_crowding(case: &str, tag: &str, overrides: &[(&str, &str)]) -> f64 {
    let scene = case_with(case, overrides);
    let dir = std::env::temp_dir().join(format!("eisph-order-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions { out: dir.clone(), ranks: Some(1), ..RunOptions::default() };
    let summary = run(&scene, &opts).expect("run").expect("rank 0 summary");
    let count = count_snapshots(&scene, &dir);
    assert!(count.snapshots >= 30, "{tag}: {} snapshots", count.snapshots);
    assert!(count.conserved && count.fluid == summary.particles.fluid, "{tag}: fluid not conserved");
    assert!(count.finite, "{tag}: non-finite values");
    assert_eq!(count.through_max, 0, "{tag}: fluid through a wall (first in {:?})", count.first_through);
    let dx = scene.simulation.dx_m;
    let shares = crowded_shares(&dir, 2, 0.5 * dx);
    for (file, rho) in mean_fluid_density(&dir) {
        let r = rho / scene.fluid.density_kg_m3;
        assert!((0.95..=1.02).contains(&r), "{tag}: mean ⟨ρ⟩/ρ0 = {r:.4} in {file:?}");
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(shares.first().map(|s| s.1), Some(0.0), "{tag}: the initial lattice is ordered");
    let (file, worst) = shares.iter().fold((None, 0.0), |a, (f, s)| if *s > a.1 { (Some(f), *s) } else { a });
    println!(
        "{tag}: worst {:.2} % of the fluid crowded ({file:?}), last {:.2} %",
        100.0 * worst,
        100.0 * shares.last().unwrap().1
    );
    worst
}

/// The target on the Marrone case (as shipped, A = 20) with the surface row's shift.
#[test]
fn the_marrone_particles_stay_apart_and_keep_their_density() {
    let ordered = worst_crowding("dam_break_2d_marrone", "marrone", &[("pressure.shifting_surface", "1.0")]);
    assert!(ordered < 0.005, "the target is < 0.5 % at every snapshot: {:.2} %", 100.0 * ordered);
}

/// The same target on dam_break_2d with A = 20 and B = 1; as shipped, unshifted, the same
/// measure sees its disorder (3.6 %), so the measure can fail.
#[test]
fn the_dam_break_particles_stay_apart_and_keep_their_density() {
    let shifted = [("pressure.shifting", "20.0"), ("pressure.shifting_surface", "1.0")];
    let ordered = worst_crowding("dam_break_2d", "dam-break", &shifted);
    assert!(ordered < 0.005, "the target is < 0.5 % at every snapshot: {:.2} %", 100.0 * ordered);
    let plain = worst_crowding("dam_break_2d", "dam-break-plain", &[]);
    assert!(plain > 0.02, "the unshifted run crowds ({:.2} %): the measure sees disorder", 100.0 * plain);
}
