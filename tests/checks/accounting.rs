//! Checks of `summary.json` → `parallel.per_rank` against bookkeeping truths, shared by the
//! in-process test (tests/accounting.rs) and the MPI runs (tests/mpi.rs).

use serde_json::Value;

/// `a` and `b` agree to rounding (they are sums of the same counts in another order).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn num(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or_else(|| panic!("`{key}` is not a number in {v}"))
}

/// The names every rank's memory report has: the particle fields and the structures.
pub const MEMORY_ENTRIES: [&str; 17] = [
    "id",
    "kind",
    "pos",
    "vel",
    "rho",
    "p",
    "parent",
    "sort buffer",
    "neighbour lists",
    "cell table",
    "sort scratch",
    "dummy links",
    "halo maps",
    "stage scratch",
    "isph solver",
    "exchange lists",
    "total",
];

/// Checks a summary's per-rank accounting; returns the ranks' accounts. `one_process`: all
/// ranks ran in the process whose peak memory the summary reports (in-process ranks), else
/// only rank 0 did (MPI).
pub fn check_accounts(summary: &Value, one_process: bool) -> Vec<Value> {
    let par = &summary["parallel"];
    let ranks = par["ranks"].as_u64().unwrap() as usize;
    let dim = summary["dimension"].as_u64().unwrap() as usize;
    let accounts = par["per_rank"].as_array().expect("parallel.per_rank").clone();
    assert_eq!(accounts.len(), ranks, "one account per rank");
    let total = summary["particles"]["total"].as_f64().unwrap();

    let owned: f64 = accounts.iter().map(|a| num(a, "owned_mean")).sum();
    assert!(close(owned, total), "owned particles of the ranks sum to {owned}, not the {total} of the run");
    let halo: f64 = accounts.iter().map(|a| num(a, "halo_mean")).sum();
    assert!(close(num(par, "halo_over_owned"), halo / owned), "run-wide halo over owned");

    let (mut messages, mut bytes, mut out, mut into) = (0.0, 0.0, 0.0, 0.0);
    for (r, a) in accounts.iter().enumerate() {
        assert_eq!(a["rank"], r, "accounts in rank order");
        let (owned, halo) = (num(a, "owned_mean"), num(a, "halo_mean"));
        if ranks > 1 {
            assert!(halo > 0.0, "rank {r} of {ranks} holds no halo: {a}");
            assert!(close(num(a, "halo_over_owned"), halo / owned), "rank {r}: halo over owned");
        } else {
            assert_eq!((halo, num(a, "halo_over_owned")), (0.0, 0.0), "one rank has no halo");
        }
        // what a rank sent is what it sent to each peer, and every peer sent back
        let peers = a["neighbours"].as_array().unwrap();
        let to: f64 = peers.iter().map(|n| num(n, "messages_per_step")).sum();
        let to_bytes: f64 = peers.iter().map(|n| num(n, "bytes_per_step")).sum();
        assert!(close(to, num(a, "messages_per_step")), "rank {r}: messages by peer sum to {to}");
        assert!(close(to_bytes, num(a, "bytes_per_step")), "rank {r}: bytes by peer sum to {to_bytes}");
        for n in peers {
            let q = n["rank"].as_u64().unwrap() as usize;
            assert!(q < ranks, "rank {r} sent to rank {q} of {ranks}");
            assert!(num(n, "messages_per_step") > 0.0 && num(n, "bytes_per_step") >= 0.0);
            let back = accounts[q]["neighbours"].as_array().unwrap().iter().any(|m| m["rank"] == r);
            assert!(back, "rank {r} sends to rank {q}, which sends nothing back");
        }
        assert_eq!(peers.is_empty(), ranks == 1, "rank {r}: neighbours {peers:?}");
        messages += num(a, "messages_per_step");
        bytes += num(a, "bytes_per_step");
        out += num(a, "migrated_out_per_step");
        into += num(a, "migrated_in_per_step");

        // the parts of the step time are its parts
        let s = &a["seconds_per_step"];
        let parts = ["compute", "halo_wait", "migration", "balance"].map(|k| num(s, k));
        assert!(parts.iter().all(|&p| p >= 0.0), "rank {r}: a negative part of the step: {s}");
        assert!(num(s, "step") > 0.0);
        assert!(close(parts.iter().sum(), num(s, "step")), "rank {r}: parts do not sum to the step: {s}");
        assert!(num(s, "migration") > 0.0, "every step searches neighbours");
        for k in ["step", "compute", "halo_wait", "migration", "balance"] {
            assert!(num(&par["seconds_per_step"], k) >= num(s, k), "run-wide `{k}` is the maximum over ranks");
        }

        // memory: every field and structure, each field at least its element size per
        // particle (capacity ≥ length), the total their sum
        let m = a["memory_bytes_per_particle"].as_object().unwrap();
        let mut names: Vec<&str> = m.keys().map(String::as_str).collect();
        names.sort();
        let mut want = MEMORY_ENTRIES.to_vec();
        want.sort();
        assert_eq!(names, want, "rank {r}: memory entries");
        let sum: f64 = m.iter().filter(|(k, _)| *k != "total").map(|(_, v)| v.as_f64().unwrap()).sum();
        assert!(close(sum, m["total"].as_f64().unwrap()), "rank {r}: memory total is not the sum of its entries");
        for (field, size) in [("id", 8), ("kind", 1), ("pos", 8 * dim), ("vel", 8 * dim), ("p", 8)] {
            let got = m[field].as_f64().unwrap();
            assert!(got >= size as f64, "rank {r}: `{field}` holds {got} bytes per particle, less than one value");
        }
        assert!(m["neighbour lists"].as_f64().unwrap() > 4.0, "rank {r}: a list holds at least one u32 per particle");
    }
    assert!(close(messages, num(par, "messages_per_step")), "run-wide messages are the ranks' sum");
    assert!(close(bytes, num(par, "bytes_per_step")), "run-wide bytes are the ranks' sum");
    assert!(close(out, into), "particles migrated out ({out}/step) are the particles migrated in ({into}/step)");

    // what the accounts hold is part of what the process held at its peak (which also has
    // the binary, stacks, the setup's copy of the scene and output buffers)
    let held: f64 = accounts
        .iter()
        .take(if one_process { ranks } else { 1 })
        .map(|a| {
            a["memory_bytes_per_particle"]["total"].as_f64().unwrap() * (num(a, "owned_mean") + num(a, "halo_mean"))
        })
        .sum();
    let peak = summary["peak_memory_bytes"].as_f64().expect("peak memory (Linux)");
    assert!(held > 0.0 && held < peak, "accounted {held} bytes against a peak of {peak}");
    accounts
}
