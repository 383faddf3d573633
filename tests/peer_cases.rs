//! The peer-comparison cases (`cases/peer_dam_break_2d`, `cases/peer_dam_break_3d`,
//! timed against PySPH and SPlisHSPlasH by `benches/peers.sh`):
//!
//! - `eisph check` counts within 5 % of the peers' fluid particles at the same dx (PySPH
//!   2-D: 20 301 at dx = 0.01 m; SPlisHSPlasH 3-D: 79 380 at dx = 0.02 m, PySPH 80 703;
//!   from ../shared/peers/README.md), so that µs per fluid particle per step compare like
//!   with like;
//! - the 3-D case at dx = 0.04 m (its boxes rounded to whole spacings) runs through the
//!   impact on the obstacle with a finite P1 series that is zero before the surge arrives
//!   and positive after, and no fluid through a wall after any step.

mod common;

use common::*;
use eisph::run::{RunOptions, run};
use std::process::Command;

/// Fluid particles that `eisph check` reports for a shipped case.
fn checked_fluid_count(case: &str) -> usize {
    let path = root().join("cases").join(format!("{case}.toml"));
    let out = Command::new(env!("CARGO_BIN_EXE_eisph")).arg("check").arg(&path).output().expect("eisph runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{case}: {}", String::from_utf8_lossy(&out.stderr));
    let line =
        text.lines().find(|l| l.starts_with("particles")).unwrap_or_else(|| panic!("no particles line in\n{text}"));
    let fluid = line.split_whitespace().nth(1).and_then(|n| n.parse().ok());
    fluid.unwrap_or_else(|| panic!("no fluid count in `{line}`"))
}

#[test]
fn peer_cases_match_the_peers_particle_counts() {
    for (case, peer, want) in [
        ("peer_dam_break_2d", "PySPH", 20_301),
        ("peer_dam_break_2d", "SPlisHSPlasH", 19_701),
        ("peer_dam_break_3d", "SPlisHSPlasH", 79_380),
        ("peer_dam_break_3d", "PySPH", 80_703),
    ] {
        let got = checked_fluid_count(case);
        let off = got as f64 / want as f64 - 1.0;
        println!("{case}: {got} fluid particles, {peer} {want} ({:+.1} %)", 100.0 * off);
        assert!(off.abs() <= 0.05, "{case}: {got} fluid particles, {peer} has {want}");
    }
}

#[test]
fn coarse_3d_dam_break_gives_a_finite_p1_series() {
    let scene = case_with(
        "peer_dam_break_3d",
        &[
            ("simulation.dx_m", "0.04"),
            ("simulation.snapshots", "false"),
            ("simulation.gauge_interval_s", "0.01"),
            ("fluid_block[0].max_m", "[1.24, 1.0, 0.56]"),
            ("wall[0].max_m", "[3.24, 1.0, 1.0]"),
        ],
    );
    let dir = std::env::temp_dir().join(format!("eisph-peer-cases-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions { out: dir.clone(), end_time: Some(0.5), ..RunOptions::default() };
    let summary = run(&scene, &opts).expect("run").expect("rank 0 summary");
    assert_eq!(summary.containment.fluid_through_walls, 0, "{:?}", summary.containment.first_through_wall);
    let csv = std::fs::read_to_string(dir.join("gauges.csv")).expect("gauges.csv");
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let p1 = header.iter().position(|c| *c == "P1_Pa").unwrap_or_else(|| panic!("no P1 column in {header:?}"));
    let series: Vec<(f64, f64)> = lines
        .map(|l| {
            let f: Vec<f64> = l.split(',').map(|v| v.parse().expect("number")).collect();
            (f[0], f[p1])
        })
        .collect();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(series.len() >= 50, "{} samples", series.len());
    assert!(series.iter().all(|(_, p)| p.is_finite()), "P1 not finite: {series:?}");
    // the surge front, 1.2 m from the obstacle, needs ~0.35 s (front speed ~2 √(g H))
    let before = series.iter().filter(|(t, _)| *t < 0.25).map(|(_, p)| p.abs()).fold(0.0, f64::max);
    let (t_peak, peak) = series.iter().copied().fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    println!("P1 at dx = 0.04 m: |p| ≤ {before:.1} Pa before t = 0.25 s, peak {peak:.0} Pa at t = {t_peak:.3} s");
    assert_eq!(before, 0.0, "P1 wet before the surge can arrive");
    assert!(peak > 0.0, "the surge never reached P1 by t = 0.5 s");
}
