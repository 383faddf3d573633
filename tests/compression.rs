//! The fluid's compression as a run reports it (`summary.json` → `compression`,
//! `src/compression.rs`): the mean ⟨ρ⟩/ρ0 of the fluid's interior (⟨ρ⟩ ≥ β ρ0), against
//! incompressibility and against the snapshots, counted as a user's script would.
//!
//! `dam_break_2d` at a/20 (dx = 0.0073) with the shipped steps (cfl 0.05, sweeps by the
//! residual) stays within −1.6 … +0.3 % of ρ0 (a/40); with steps six times longer and one
//! sweep a step the pressure lags the collapse and the interior is compressed by 26 % at
//! t = 0.23 s, and six sweeps at those steps hold it to 7 %.

mod common;

use common::*;
use eisph::compression::Compression;
use eisph::run::{RunOptions, run};
use std::path::PathBuf;

/// Runs `dam_break_2d` at a/20 with `overrides` (and `removed` keys) on `ranks` in-process
/// ranks; returns the compression record, the final snapshot's interior mean ⟨ρ⟩/ρ0 and
/// the simulated end time.
fn compression_of(tag: &str, removed: &[&str], overrides: &[(&str, &str)], ranks: usize) -> (Compression, f64, f64) {
    let mut all = vec![("simulation.dx_m", "0.0073"), ("simulation.output_interval_s", "0.3")];
    all.extend_from_slice(overrides);
    let scene = case_without("dam_break_2d", removed, &all);
    let dir: PathBuf = std::env::temp_dir().join(format!("eisph-compression-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions { out: dir.clone(), ranks: Some(ranks), ..RunOptions::default() };
    let summary = run(&scene, &opts).expect("run").expect("rank 0 summary");
    let count = count_snapshots(&scene, &dir);
    assert!(count.conserved && count.fluid == summary.particles.fluid, "{tag}: fluid not conserved");
    assert!(count.finite, "{tag}: non-finite values");
    let last = snapshots(&dir).pop().expect("a final snapshot");
    let snapshot = read_snapshot(&last);
    let (rho0, beta) = (scene.fluid.density_kg_m3, scene.pressure.beta);
    let (kind, rho) = (snapshot.kind(), snapshot.f64s("rho"));
    let interior: Vec<f64> =
        rho.iter().zip(&kind).filter(|(r, k)| **k == 0 && **r >= beta * rho0).map(|(r, _)| r / rho0).collect();
    let counted = interior.iter().sum::<f64>() / interior.len() as f64;
    let _ = std::fs::remove_dir_all(&dir);
    let c = summary.compression;
    println!(
        "{tag}: interior ⟨ρ⟩/ρ0 {:.4} → {:.4} (largest {:.4} at {:.3} s, smallest {:.4}), final snapshot {counted:.4}",
        c.start, c.end, c.largest, c.largest_at_s, c.smallest
    );
    (c, counted, summary.simulated_time_s)
}

/// Shipped steps: incompressible within 2 %, sampled at every gauge interval, the same
/// figures on two ranks, and the end value the final snapshot's.
#[test]
fn the_shipped_steps_keep_the_dam_break_incompressible() {
    let (one, counted, end) = compression_of("shipped", &[], &[], 1);
    assert!(one.samples as f64 >= end / 0.002, "{} samples over {end} s at 2 ms", one.samples);
    assert!((one.start - 1.0).abs() < 0.002, "the initial lattice: {}", one.start);
    assert!(one.worst() < 0.02, "the shipped steps compress or expand the interior by {:.2} %", 100.0 * one.worst());
    // the snapshot's ⟨ρ⟩ is refreshed at the final positions, the record's is a step older
    assert!((one.end - counted).abs() < 0.003, "record {} against snapshot {counted}", one.end);
    let (two, _, _) = compression_of("shipped-2", &[], &[], 2);
    assert_eq!(one, two, "one rank against two");
}

/// Steps six times longer with one sweep: the interior compresses by more than 15 %, which
/// the record and the final snapshot both show; six sweeps at the same steps take most of
/// it back (a record that did not follow the density would fail one of the two).
#[test]
fn steps_too_long_for_their_sweeps_compress_the_fluid() {
    let long = [("time_step.cfl", "0.3"), ("time_step.max_s", "5.0e-3")];
    let one_sweep = [long[0], long[1], ("pressure.sweeps", "1")];
    let (k1, counted, _) = compression_of("long-k1", &["pressure.sweep_tolerance"], &one_sweep, 1);
    assert!(k1.largest > 1.15, "one sweep at long steps: largest {:.4}", k1.largest);
    assert!(counted > 1.05 && (k1.end - counted).abs() < 0.01, "record {} against snapshot {counted}", k1.end);
    let six = [long[0], long[1], ("pressure.sweeps", "6")];
    let (k6, _, _) = compression_of("long-k6", &["pressure.sweep_tolerance"], &six, 1);
    assert!(k6.worst() < 0.5 * k1.worst(), "six sweeps {:.4} against one {:.4}", k6.worst(), k1.worst());
}
