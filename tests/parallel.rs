//! Halos, migration and overlap of the rank runtime, on in-process ranks.
//!
//! - a particle crossing a column cut and a y-cut at once lands on the right rank exactly
//!   once, and every other particle stays where it was;
//! - in the trace of a 2-rank run, every exchanging stage sends after its border blocks,
//!   with interior tasks of the same stage and step (that these run while the messages
//!   travel is checked without timing in `physics::solver::tests`).
//!
//! (Particle counts are checked every step by the run loop itself; tests/determinism.rs
//! runs it on 2, 3 and 4 ranks.)

mod common;

use eisph::parallel::{Decomposed, layout};
use eisph::run::{RunOptions, run};
use eisph_decomposition::SliceGrid;
use eisph_physics::neighbours::CellGrid;
use eisph_physics::solver::Exchange;
use eisph_physics::subdomain::Subdomain;
use eisph_physics::{Kind, Particle, Particles, Vector};
use eisph_runtime::{Comm, run_ranks};

/// One fluid particle at the centre of every cell of a 4 × 4 × 2 grid of unit cells, the
/// particle with id 1000 at (1.9, 1.9, 0.5), just below both cuts at x = 2 and y = 2.
fn particles() -> Particles<3> {
    let mut ps = Particles::default();
    let mut id = 0;
    for x in 0..4 {
        for y in 0..4 {
            for z in 0..2 {
                let pos = Vector([x as f64 + 0.5, y as f64 + 0.5, z as f64 + 0.5]);
                ps.push(Particle { id, kind: Kind::Fluid, pos, vel: Vector::ZERO, rho: 1000.0, p: 0.0, parent: id });
                id += 1;
            }
        }
    }
    let pos = Vector([1.9, 1.9, 0.5]);
    ps.push(Particle { id: 1000, kind: Kind::Fluid, pos, vel: Vector::ZERO, rho: 1000.0, p: 0.0, parent: 1000 });
    ps
}

#[test]
fn particle_crossing_a_column_and_a_y_cut_lands_once() {
    let global = CellGrid::<3>::from_box(Vector::ZERO, 1.0, [0; 3], [4, 4, 2]);
    let slices = SliceGrid::from_cuts([4, 4, 2], vec![0, 2, 4], vec![vec![0, 2, 4], vec![0, 1, 4]]).unwrap();
    let owners = run_ranks(4, |mut comm| {
        let rank = comm.rank();
        let all = particles();
        let mine = eisph::parallel::owned_part(&all, &global, &slices, rank);
        let mut sub = Subdomain::new(mine, global.clone());
        let (grid, border) = layout(&global, &slices.plan(rank));
        sub.set_layout(grid, border);
        let mut ex = Decomposed::new(&mut comm, slices.clone(), global.clone());
        ex.redistribute(&mut sub).unwrap();
        let before: Vec<u64> = sub.particles.id[..sub.n_owned()].to_vec();
        // the halo holds the neighbours' border cells: the mover's cell (1, 1) is in every
        // other rank's halo, and owned by rank 0
        let in_halo = sub.particles.id[sub.n_owned()..].contains(&1000);
        assert_eq!(in_halo, rank != 0, "rank {rank}");
        // move it across both cuts, into cell (2, 2), owned by rank 3 (column 1, y 1..4)
        for i in 0..sub.n_owned() {
            if sub.particles.id[i] == 1000 {
                sub.particles.pos[i] = Vector([2.1, 2.1, 0.5]);
            }
        }
        ex.redistribute(&mut sub).unwrap();
        let after: Vec<u64> = sub.particles.id[..sub.n_owned()].to_vec();
        let mut kept: Vec<u64> = before.iter().copied().filter(|&id| id != 1000).collect();
        let mut now: Vec<u64> = after.iter().copied().filter(|&id| id != 1000).collect();
        kept.sort();
        now.sort();
        assert_eq!(kept, now, "rank {rank}: only the mover changes owner");
        (rank, after)
    });
    let holders: Vec<usize> = owners.iter().filter(|(_, ids)| ids.contains(&1000)).map(|(r, _)| *r).collect();
    assert_eq!(holders, vec![3], "exactly once, on the owner of cell (2, 2)");
    let total: usize = owners.iter().map(|(_, ids)| ids.len()).sum();
    assert_eq!(total, 4 * 4 * 2 + 1, "particle count conserved");
}

/// In a real 2-rank run, every stage that exchanges does so in the overlapped form: its
/// border blocks are finished before the exchange starts and its interior blocks are tasks
/// of the same stage and step (that they run while the messages travel, whatever the
/// scheduler does, is `physics::solver::tests`). The share of message wait actually hidden
/// depends on the machine's load and is printed, not asserted.
#[test]
fn stages_exchange_after_their_border_blocks_with_interior_tasks_pending() {
    let out = std::env::temp_dir().join(format!("eisph-overlap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let trace = out.join("trace.json");
    let scene = common::case_with("hydrostatic_2d", &[("simulation.snapshots", "false")]);
    let steps = 20;
    let opts = RunOptions {
        out: out.clone(),
        max_steps: Some(steps),
        ranks: Some(2),
        threads: Some(1),
        trace: Some(trace.clone()),
        ..RunOptions::default()
    };
    let summary = run(&scene, &opts).expect("run").expect("summary");
    let events: serde_json::Value = serde_json::from_slice(&std::fs::read(&trace).expect("trace")).expect("json");
    let events = events["traceEvents"].as_array().expect("events");
    let of = |cat: &str| -> Vec<&serde_json::Value> { events.iter().filter(|e| e["cat"] == cat).collect() };
    let (exchanges, interior, border) = (of("exchange"), of("interior"), of("border"));
    let same = |t: &serde_json::Value, x: &serde_json::Value, stage: &str| {
        t["pid"] == x["pid"] && t["args"]["step"] == x["args"]["step"] && t["name"].as_str().unwrap().starts_with(stage)
    };
    let start = |e: &serde_json::Value| e["ts"].as_f64().unwrap();
    let end = |e: &serde_json::Value| start(e) + e["dur"].as_f64().unwrap();
    let mut stages = std::collections::BTreeMap::<(u64, String), usize>::new();
    for x in exchanges.iter().filter(|e| e["name"] != "exchange neighbours") {
        let stage = x["name"].as_str().unwrap().trim_start_matches("exchange ");
        let step = x["args"]["step"].as_u64().unwrap();
        *stages.entry((x["pid"].as_u64().unwrap(), stage.to_string())).or_default() += 1;
        let mine: Vec<_> = border.iter().filter(|t| same(t, x, stage)).collect();
        assert!(!mine.is_empty(), "rank {} step {step}: exchange {stage} without border tasks", x["pid"]);
        for t in mine {
            assert!(
                end(t) <= start(x),
                "rank {} step {step}: {stage} border block still running at its exchange",
                x["pid"]
            );
        }
        assert!(
            interior.iter().any(|t| same(t, x, stage)),
            "rank {} step {step}: exchange {stage} without interior tasks of its stage",
            x["pid"]
        );
    }
    // ρ and u* after density + predict (one message), p after the first sweep (K = 1)
    for rank in 0..2u64 {
        for stage in ["density_predict", "source_sweep"] {
            let n = stages.get(&(rank, stage.to_string())).copied().unwrap_or(0);
            assert!(n as u64 >= steps, "rank {rank}: {n} {stage} exchanges in {steps} steps: {stages:?}");
        }
    }
    let overlap = summary.parallel.overlap.expect("overlap figures");
    println!("stage exchanges {stages:?}; {:.0} % of message wait hidden", 100.0 * overlap.hidden_share());
    std::fs::remove_dir_all(&out).ok();
}
