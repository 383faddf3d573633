//! The determinism contract (DESIGN §4): after 200 steps, positions, velocities and
//! pressures are bitwise identical for 1 rank × 1 thread, 1 × 2, and 2, 3 and 4 in-process
//! ranks (2-D: up to 4 columns; 3-D: 2 × 2 and a 3 × 1 split), with fixed and with adaptive
//! sweeps. Compared sorted by global id, from the final snapshot each run writes. The MPI runs of the same contract are in
//! tests/mpi.rs.

mod common;

use common::{State, final_state};
use eisph::run::{RunOptions, run};
use eisph::scene::{Balance, Scene};
use eisph_ranks::Split;

fn run_case(scene: &Scene, name: &str, ranks: usize, split: Option<Split>, threads: usize) -> State {
    run_balanced(scene, name, ranks, split, threads, None).0
}

/// The final state of a 200-step run, and how often its faces moved (`balance`: every 20
/// steps by that policy).
fn run_balanced(
    scene: &Scene,
    name: &str,
    ranks: usize,
    split: Option<Split>,
    threads: usize,
    balance: Option<Balance>,
) -> (State, usize) {
    let tag = format!("{}-{name}-{}-{balance:?}", std::process::id(), ranks * 10 + threads);
    let out = std::env::temp_dir().join(format!("eisph-det-{tag}"));
    let _ = std::fs::remove_dir_all(&out);
    let opts = RunOptions {
        out: out.clone(),
        max_steps: Some(200),
        ranks: Some(ranks),
        split,
        threads: Some(threads),
        balance,
        rebalance_every: balance.map(|_| 20),
        // measured times must move the faces even on a coarse grid: rank 0 takes twice its time
        slow_rank: (balance == Some(Balance::MeasuredTime)).then_some((0, 2.0)),
        ..RunOptions::default()
    };
    let summary = run(scene, &opts).expect("run").expect("rank 0 summary");
    assert_eq!(summary.steps, 200);
    assert_eq!(summary.parallel.ranks, ranks);
    assert_eq!(
        summary.parallel.particles_per_rank.iter().map(|c| c.total).sum::<usize>(),
        summary.particles.total,
        "particles conserved"
    );
    let state = final_state(&out);
    std::fs::remove_dir_all(&out).ok();
    (state, summary.parallel.balance.moves)
}

fn assert_identical(reference: &State, other: &State, what: &str) {
    assert_eq!(reference.id, other.id, "{what}: particle ids differ");
    for ((name, a), (_, b)) in reference.bits.iter().zip(&other.bits) {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "{what}: {differing} values of `{name}` differ from 1 rank × 1 thread");
    }
}

fn contract(name: &str, scene: Scene, splits: &[(usize, Option<Split>, usize)]) {
    let reference = run_case(&scene, name, 1, None, 1);
    for &(ranks, split, threads) in splits {
        let what = format!("{name}: {ranks} rank(s) × {threads} thread(s), split {split:?}");
        assert_identical(&reference, &run_case(&scene, name, ranks, split, threads), &what);
        println!("{what}: bitwise identical");
    }
}

#[test]
fn dam_break_2d_is_bitwise_identical_for_any_ranks_and_threads() {
    let scene = common::case_with("dam_break_2d", &[("simulation.output_interval_s", "1.0")]);
    contract("2d", scene, &[(1, None, 2), (2, None, 1), (3, None, 1), (4, Some(Split { columns: 4, pieces: 1 }), 1)]);
}

#[test]
fn dam_break_3d_is_bitwise_identical_for_any_ranks_and_threads() {
    // a/10 keeps 200 steps of six runs within a minute; the decomposition is what is tested
    let scene =
        common::case_with("dam_break_3d", &[("simulation.dx_m", "0.0146"), ("simulation.output_interval_s", "1.0")]);
    contract(
        "3d",
        scene,
        &[
            (1, None, 2),
            (2, None, 1),
            (3, Some(Split { columns: 3, pieces: 1 }), 1),
            (4, Some(Split { columns: 2, pieces: 2 }), 1),
        ],
    );
}

/// The reference solvers keep the contract too: ISPH's dot products are exact integer sums
/// (the Krylov iteration takes the same path on any decomposition) and WCSPH's half step
/// exchanges ρ and u. Coarse 2-D (a/20) with three ranks and with two threads.
#[test]
fn reference_solvers_are_bitwise_identical_for_any_ranks_and_threads() {
    for solver in ["isph", "wcsph"] {
        let scene = common::case_without(
            "dam_break_2d",
            &["pressure.sweep_tolerance"],
            &[
                ("simulation.dx_m", "0.0073"),
                ("simulation.output_interval_s", "1.0"),
                ("pressure.solver", &format!("{solver:?}")),
            ],
        );
        contract(&format!("2d-{solver}"), scene, &[(1, None, 2), (3, None, 1)]);
    }
}

/// Particle shifting reads only what the step has exchanged (positions, ⟨ρ⟩): the same
/// shift on any decomposition, the surface row's spacing shift included (its pairs are the
/// list's, in list order). So does the density error's diffusion in the source term (the
/// neighbours' ⟨ρ⟩, exchanged with u*), on here too. Coarse 2-D (a/20), 2 threads, 3 and 4
/// ranks.
#[test]
fn shifted_runs_are_bitwise_identical_for_any_ranks_and_threads() {
    let scene = common::case_with(
        "dam_break_2d",
        &[
            ("simulation.dx_m", "0.0073"),
            ("simulation.output_interval_s", "1.0"),
            ("pressure.shifting", "20.0"),
            ("pressure.shifting_surface", "1.0"),
            ("pressure.density_error_diffusion", "1.0"),
        ],
    );
    contract("2d-shifted", scene, &[(1, None, 2), (3, None, 1), (4, Some(Split { columns: 4, pieces: 1 }), 1)]);
}

/// The two-pass step (`pressure.passes = 2`, eisph_physics::fused) computes u* of the halo
/// from the halo's own state and exchanges ⟨ρ⟩ and p in one message: the same bits on any
/// decomposition, with a second sweep after its first pass and shifting reading the ⟨ρ⟩ it
/// exchanged. Coarse 2-D (a/20), 2 threads, 3 and 4 ranks.
#[test]
fn two_pass_runs_are_bitwise_identical_for_any_ranks_and_threads() {
    let scene = common::case_with(
        "dam_break_2d",
        &[
            ("simulation.dx_m", "0.0073"),
            ("simulation.output_interval_s", "1.0"),
            ("pressure.passes", "2"),
            ("pressure.sweeps", "2"),
            ("pressure.shifting", "20.0"),
        ],
    );
    contract("2d-two-pass", scene, &[(1, None, 2), (3, None, 1), (4, Some(Split { columns: 4, pieces: 1 }), 1)]);
}

/// Sweeps chosen per step by the residual (`sweep_tolerance`) keep the contract: ε is reduced
/// with `max` before the step decides, so every decomposition sweeps alike. a/20, where the
/// 200 steps take between 1 and the cap of 32 sweeps (checked, so the choice is tested).
#[test]
fn adaptive_sweeps_are_bitwise_identical_for_any_ranks_and_threads() {
    let scene = common::case_with(
        "dam_break_2d",
        &[
            ("simulation.dx_m", "0.0073"),
            ("simulation.output_interval_s", "1.0"),
            ("pressure.sweeps", "32"),
            ("pressure.sweep_tolerance", "1e-2"),
        ],
    );
    let out = std::env::temp_dir().join(format!("eisph-det-{}-sweeps", std::process::id()));
    let opts = RunOptions { out: out.clone(), max_steps: Some(200), ranks: Some(1), ..RunOptions::default() };
    let sweeps = run(&scene, &opts).expect("run").expect("rank 0 summary").eisph_sweeps.expect("eisph");
    std::fs::remove_dir_all(&out).ok();
    println!(
        "sweeps per step: {:.2} (fewest {}, most {})",
        sweeps.mean_per_step, sweeps.min_per_step, sweeps.max_per_step
    );
    assert!(sweeps.min_per_step < sweeps.max_per_step, "every step took {} sweeps", sweeps.min_per_step);
    contract("2d-sweeps", scene, &[(1, None, 2), (3, None, 1), (4, Some(Split { columns: 4, pieces: 1 }), 1)]);
}

/// Runs whose faces move every 20 steps (by the modelled cost, and by the measured time —
/// with rank 0 slowed twofold, so that the faces move on these coarse grids — which
/// differs from run to run) end in the same state as 1 rank × 1 thread: a rebalance
/// changes who computes a particle, never what. Each run must have moved its faces.
fn rebalanced_contract(name: &str, scene: Scene, ranks: usize, split: Option<Split>) {
    let reference = run_case(&scene, name, 1, None, 1);
    for balance in [Balance::CostModel, Balance::MeasuredTime] {
        let (state, moves) = run_balanced(&scene, name, ranks, split, 1, Some(balance));
        let what = format!("{name}: {ranks} ranks, split {split:?}, balance {balance:?} ({moves} moves)");
        assert!(moves > 0, "{what}: the faces never moved, so nothing was tested");
        assert_identical(&reference, &state, &what);
        println!("{what}: bitwise identical");
    }
}

#[test]
fn rebalanced_2d_runs_are_bitwise_identical_to_one_rank() {
    let scene = common::case_with("dam_break_2d", &[("simulation.output_interval_s", "1.0")]);
    rebalanced_contract("2d-balanced", scene, 3, None);
}

#[test]
fn rebalanced_3d_runs_are_bitwise_identical_to_one_rank() {
    let scene =
        common::case_with("dam_break_3d", &[("simulation.dx_m", "0.0146"), ("simulation.output_interval_s", "1.0")]);
    rebalanced_contract("3d-balanced", scene, 4, Some(Split { columns: 2, pieces: 2 }));
}
