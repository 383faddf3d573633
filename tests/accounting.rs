//! Per-rank accounting in `summary.json` (`parallel.per_rank`): in-process runs of
//! dam_break_2d on three ranks and on one, checked against bookkeeping truths
//! (tests/checks/accounting.rs; the MPI runs are checked the same way in tests/mpi.rs).

#[path = "checks/accounting.rs"]
mod checks;
mod common;

use eisph::run::{RunOptions, run};
use eisph::scene::Balance;
use serde_json::Value;

/// The summary.json of `steps` steps of dam_break_2d on `ranks` in-process ranks.
fn summary(tag: &str, ranks: usize, steps: u64, rebalance: bool) -> Value {
    let scene = common::case_with("dam_break_2d", &[("simulation.output_interval_s", "1.0")]);
    let out = std::env::temp_dir().join(format!("eisph-acct-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let opts = RunOptions {
        out: out.clone(),
        max_steps: Some(steps),
        ranks: Some(ranks),
        threads: Some(1),
        balance: rebalance.then_some(Balance::ParticleCount),
        rebalance_every: rebalance.then_some(20),
        ..RunOptions::default()
    };
    run(&scene, &opts).expect("run").expect("rank 0 summary");
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    std::fs::remove_dir_all(&out).ok();
    serde_json::from_str(&text).unwrap()
}

#[test]
fn three_ranks_account_for_their_particles_messages_and_time() {
    let s = summary("3", 3, 100, true);
    let accounts = checks::check_accounts(&s, true);
    for a in &accounts {
        assert!(a["seconds_per_step"]["balance"].as_f64().unwrap() > 0.0, "rebalanced every 20 steps: {a}");
    }
    // a dam break moves water across the cuts
    let out: f64 = accounts.iter().map(|a| a["migrated_out_per_step"].as_f64().unwrap()).sum();
    assert!(out > 0.0, "no particle migrated in 100 steps");
    // the middle column has two neighbours, the outer ones one each (reductions and
    // gathers go through rank 0, so rank 2 talks to rank 0 too)
    let peers = |r: usize| accounts[r]["neighbours"].as_array().unwrap().len();
    assert_eq!(peers(1), 2);
    println!("{}", serde_json::to_string_pretty(&s["parallel"]["per_rank"]).unwrap());
}

#[test]
fn one_rank_has_no_halo_traffic_migration_or_balancing() {
    let s = summary("1", 1, 50, false);
    let a = &checks::check_accounts(&s, true)[0];
    for key in ["halo_mean", "halo_over_owned", "migrated_out_per_step", "migrated_in_per_step", "messages_per_step"] {
        assert_eq!(a[key].as_f64(), Some(0.0), "`{key}` of one rank: {a}");
    }
    let t = &a["seconds_per_step"];
    assert_eq!((t["halo_wait"].as_f64(), t["balance"].as_f64()), (Some(0.0), Some(0.0)), "{t}");
    assert_eq!(s["parallel"]["halo_over_owned"].as_f64(), Some(0.0));
}
