//! The determinism contract under MPI (feature `mpi`): `mpirun -np 2` and `-np 3` runs of
//! dam_break_2d (fixed and adaptive sweeps) and dam_break_3d give the same particles, bit
//! for bit, as one in-process rank, and the runs really had 2 and 3 ranks
//! (`--expect-ranks`, and the summary says `mpi`): a binary linked to one MPI but launched
//! by another would run as separate size-1 processes. `eisph study` and `eisph stress` under `mpirun -np 2` give what one rank gives
//! (and say they ran on 2 ranks). The contract runs also check each rank's accounting in
//! `summary.json` (tests/checks/accounting.rs). scripts/test runs the suite with `--features mpi`.

#![cfg(feature = "mpi")]

#[path = "checks/accounting.rs"]
mod checks;
mod common;

use std::path::Path;
use std::process::Command;

use common::TempScene;

/// [`common::scene_file`] with `key=value` overrides.
fn scene_file(case: &str, overrides: &[&str]) -> TempScene {
    let pairs: Vec<(&str, &str)> = overrides.iter().map(|o| o.split_once('=').unwrap()).collect();
    common::scene_file(case, &pairs)
}

/// `mpirun -np N eisph ARGS…` from the repository root; its standard output.
fn mpirun_eisph(np: usize, args: &[&str]) -> String {
    let o = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-np", &np.to_string()])
        .arg(env!("CARGO_BIN_EXE_eisph"))
        .args(args)
        .current_dir(common::root())
        .output()
        .expect("mpirun (scripts/test installs openmpi-bin)");
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "mpirun -np {np} eisph {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    stdout
}

fn scratch(tag: &str) -> std::path::PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-mpi-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

#[test]
fn study_under_mpi_gives_the_errors_of_one_rank() {
    let (one, two) = (scratch("study-1"), scratch("study-2"));
    let args = |out: &Path| -> Vec<String> {
        ["study", "cases/hydrostatic_2d.toml", "--vary", "dx=0.1,end_time=1.5", "--threads", "1", "--quiet", "--out"]
            .iter()
            .map(|s| s.to_string())
            .chain([out.to_str().unwrap().to_string()])
            .collect()
    };
    let a = args(&one);
    let o = Command::new(env!("CARGO_BIN_EXE_eisph")).args(&a).current_dir(common::root()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = args(&two);
    let text = mpirun_eisph(2, &b.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(text.contains("(2 rank(s))"), "the study ran on 2 MPI ranks:\n{text}");
    let read = |p: &Path| std::fs::read_to_string(p.join("study.csv")).unwrap();
    let (ta, tb) = (read(&one), read(&two));
    // the same errors and steps; wall times and ranks differ
    let keep = |t: &str| -> Vec<Vec<String>> {
        let mut lines = t.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let cols: Vec<usize> = ["dx", "steps", "error", "secondary", "failure"]
            .iter()
            .map(|k| header.iter().position(|h| h == k).unwrap())
            .collect();
        lines
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                cols.iter().map(|&i| c[i].to_string()).collect()
            })
            .collect()
    };
    assert_eq!(keep(&ta), keep(&tb), "study.csv of one rank:\n{ta}\nof 2 MPI ranks:\n{tb}");
    std::fs::remove_dir_all(&one).ok();
    std::fs::remove_dir_all(&two).ok();
}

#[test]
fn stress_under_mpi_finds_the_limits_of_one_rank() {
    // a/20 and three bisections: the in-process test (tests/ranks.rs) runs the shipped a/40
    let (one, two) = (scratch("stress-1"), scratch("stress-2"));
    let scene = scene_file("dam_break_2d", &["dx_m=0.0073"]);
    let path = scene.0.to_str().unwrap().to_string();
    let base = ["stress", &path, "--dt-search", "1e-3,1.3e-2", "--bisections", "3", "--threads", "1", "--out"];
    let o =
        Command::new(env!("CARGO_BIN_EXE_eisph")).args(base).arg(&one).current_dir(common::root()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut args: Vec<&str> = base.to_vec();
    args.push(two.to_str().unwrap());
    let text = mpirun_eisph(2, &args);
    assert!(text.contains("(2 rank(s))"), "the stress runs ran on 2 MPI ranks:\n{text}");
    let read = |p: &Path, f: &str| std::fs::read_to_string(p.join(f)).unwrap();
    assert_eq!(read(&one, "dt_search.csv"), read(&two, "dt_search.csv"), "the same limit, check, step and particle");
    let decided =
        |t: String| -> Vec<String> { t.lines().map(|l| l.split(',').skip(19).collect::<Vec<_>>().join(",")).collect() };
    assert_eq!(
        decided(read(&one, "stress.csv")),
        decided(read(&two, "stress.csv")),
        "status, check, step, diagnosis of every run"
    );
    std::fs::remove_dir_all(&one).ok();
    std::fs::remove_dir_all(&two).ok();
}

fn mpirun(np: usize, scene: &Path, out: &Path) -> serde_json::Value {
    mpirun_with(np, scene, out, &[])
}

fn mpirun_with(np: usize, scene: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let _ = std::fs::remove_dir_all(out);
    let status = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-np", &np.to_string()])
        .arg(env!("CARGO_BIN_EXE_eisph"))
        .args(["run", scene.to_str().unwrap(), "--steps", "200", "--threads", "1", "--quiet"])
        .args(["--expect-ranks", &np.to_string(), "--out", out.to_str().unwrap()])
        .args(extra)
        .status()
        .expect("mpirun (scripts/test installs openmpi-bin)");
    assert!(status.success(), "mpirun -np {np} {} failed", scene.display());
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn contract(case: &str, overrides: &[&str]) {
    let scene_file = scene_file(case, overrides);
    let scene_path = &scene_file.0;
    // the scene file's name is unique per call: two contracts on one case run concurrently
    let stem = scene_path.file_stem().unwrap().to_string_lossy();
    let base = std::env::temp_dir().join(format!("eisph-mpi-{}-{stem}", std::process::id()));
    let scene = eisph::scene::Scene::load(scene_path).unwrap();
    let reference = {
        let out = base.join("in-process");
        let opts =
            eisph::run::RunOptions { out: out.clone(), max_steps: Some(200), threads: Some(1), ..Default::default() };
        eisph::run::run(&scene, &opts).unwrap();
        common::final_state(&out)
    };
    for np in [2, 3] {
        let out = base.join(format!("np{np}"));
        let s = mpirun(np, scene_path, &out);
        assert_eq!(s["parallel"]["backend"], "mpi");
        assert_eq!(s["parallel"]["ranks"], np);
        // each process accounts for its rank: particles, messages both ways, time, memory
        checks::check_accounts(&s, false);
        let state = common::final_state(&out);
        assert_eq!(reference.id, state.id);
        for ((name, a), (_, b)) in reference.bits.iter().zip(&state.bits) {
            let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
            assert_eq!(
                differing, 0,
                "{case}: -np {np}: {differing} values of `{name}` differ from one in-process rank"
            );
        }
        println!("{case}: mpirun -np {np} bitwise identical to one in-process rank");
    }
    std::fs::remove_dir_all(&base).ok();
}

/// The case sweeps until its residual is under τ = 10⁻² (1 to 32 sweeps a step): ε is
/// reduced over the MPI ranks before each decision, so they sweep alike.
#[test]
fn dam_break_2d_under_mpi() {
    contract("dam_break_2d", &["output_interval_s=1.0"]);
}

#[test]
fn dam_break_3d_under_mpi() {
    contract("dam_break_3d", &["dx_m=0.0146", "output_interval_s=1.0"]);
}

/// Faces that move every 20 steps under MPI (by the modelled cost; by the measured time
/// with rank 0 slowed twofold) leave the particles as one in-process rank has them; the
/// modelled cost moves the faces exactly as it does on two in-process ranks.
#[test]
fn rebalanced_dam_break_2d_under_mpi() {
    let scene_file = scene_file("dam_break_2d", &["output_interval_s=1.0"]);
    let scene_path = &scene_file.0;
    let scene = eisph::scene::Scene::load(scene_path).unwrap();
    let base = std::env::temp_dir().join(format!("eisph-mpi-{}-balanced", std::process::id()));
    let in_process = |ranks: usize, balance: Option<eisph::scene::Balance>| {
        let out = base.join(format!("in-process-{ranks}"));
        let opts = eisph::run::RunOptions {
            out: out.clone(),
            max_steps: Some(200),
            threads: Some(1),
            ranks: Some(ranks),
            balance,
            rebalance_every: Some(20),
            ..Default::default()
        };
        eisph::run::run(&scene, &opts).unwrap();
        out
    };
    let reference = common::final_state(&in_process(1, None));
    let local_faces =
        std::fs::read_to_string(in_process(2, Some(eisph::scene::Balance::CostModel)).join("balance.csv"));
    let faces = |csv: &str| csv.lines().map(|l| l.split(',').nth(6).unwrap_or("").to_string()).collect::<Vec<_>>();
    for extra in [
        &["--balance", "cost_model", "--rebalance-every", "20"][..],
        &["--balance", "measured_time", "--rebalance-every", "20", "--slow-rank", "0:2"][..],
    ] {
        let out = base.join(format!("np2-{}", extra[1]));
        let s = mpirun_with(2, scene_path, &out, extra);
        assert_eq!(s["parallel"]["backend"], "mpi");
        let moves = s["parallel"]["balance"]["moves"].as_u64().unwrap();
        assert!(moves > 0, "{extra:?}: the faces never moved");
        let state = common::final_state(&out);
        assert_eq!(reference.id, state.id);
        for ((name, a), (_, b)) in reference.bits.iter().zip(&state.bits) {
            let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
            assert_eq!(differing, 0, "{extra:?}: {differing} values of `{name}` differ from one in-process rank");
        }
        if extra[1] == "cost_model" {
            let mpi_faces = std::fs::read_to_string(out.join("balance.csv")).unwrap();
            assert_eq!(faces(&mpi_faces), faces(local_faces.as_ref().unwrap()), "cost-model faces differ by backend");
        }
        println!("mpirun -np 2 {extra:?}: {moves} moves, bitwise identical to one in-process rank");
    }
    std::fs::remove_dir_all(&base).ok();
}

/// Inflow under MPI: cases/bore_channel_2d (an offshore record in, an outfall out) on
/// `mpirun -np 3` gives, after 1 000 steps, every particle of one in-process rank bit for bit.
#[test]
fn inflow_under_mpi_gives_the_particles_of_one_rank() {
    let base = scratch("inflow");
    let file = scene_file("bore_channel_2d", &["output_interval_s=10.0"]);
    let scene = eisph::scene::Scene::load(&file.0).unwrap();
    let out = base.join("one");
    let opts = eisph::run::RunOptions { out: out.clone(), max_steps: Some(1000), ..Default::default() };
    eisph::run::run(&scene, &opts).unwrap();
    let one = common::final_state(&out);
    let out = base.join("mpi");
    let text = mpirun_eisph(
        3,
        &["run", file.0.to_str().unwrap(), "--steps", "1000", "--threads", "1", "--quiet", "--expect-ranks", "3"]
            .into_iter()
            .chain(["--out", out.to_str().unwrap()])
            .collect::<Vec<_>>(),
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["parallel"]["backend"], "mpi", "{text}");
    assert!(summary["inflow"]["particles"]["entered"].as_u64().unwrap() > 100);
    let mpi = common::final_state(&out);
    assert_eq!(one.id, mpi.id, "the same particles");
    for ((name, a), (_, b)) in one.bits.iter().zip(&mpi.bits) {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "{differing} values of `{name}` differ between 1 rank and mpirun -np 3");
    }
    std::fs::remove_dir_all(&base).ok();
}

/// Lazy walls under MPI: site_flood_3d (its reservoir half as deep) on `mpirun -np 2`
/// and dam_break_3d on `-np 3` give, after 300 steps, the fluid of one in-process rank with
/// every wall made up front, bit for bit.
#[test]
fn lazy_walls_under_mpi_give_the_eager_fluid() {
    for (case, np, overrides) in [
        ("site_flood_3d", 2, vec!["max_m=[160.0, 160.0, 8.0]", "output_interval_s=100.0"]),
        ("dam_break_3d", 3, vec!["output_interval_s=1.0"]),
    ] {
        let base = scratch(&format!("lazy-{case}"));
        let mut eager_overrides = overrides.clone();
        eager_overrides.push("walls=\"eager\"");
        let eager_file = scene_file(case, &eager_overrides);
        let scene = eisph::scene::Scene::load(&eager_file.0).unwrap();
        let out = base.join("eager");
        let opts = eisph::run::RunOptions { out: out.clone(), max_steps: Some(300), ..Default::default() };
        eisph::run::run(&scene, &opts).unwrap();
        let eager = common::final_fluid_state(&out);
        let mut lazy_overrides = overrides.clone();
        lazy_overrides.push("walls=\"lazy\"");
        let lazy_file = scene_file(case, &lazy_overrides);
        let out = base.join("lazy");
        let text = mpirun_eisph(
            np,
            &["run", lazy_file.0.to_str().unwrap(), "--steps", "300", "--threads", "1", "--quiet"]
                .into_iter()
                .chain(["--expect-ranks", &np.to_string(), "--out", out.to_str().unwrap()])
                .collect::<Vec<_>>(),
        );
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["parallel"]["backend"], "mpi", "{text}");
        assert_eq!(summary["walls"]["mode"], "lazy");
        let lazy = common::final_fluid_state(&out);
        assert_eq!(eager.id, lazy.id);
        for ((name, a), (_, b)) in eager.bits.iter().zip(&lazy.bits) {
            let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
            assert_eq!(differing, 0, "{case}: -np {np} lazy: {differing} fluid values of `{name}` differ from eager");
        }
        println!(
            "{case}: mpirun -np {np} with lazy walls ({} wall + dummy particles) bitwise identical to eager in-process",
            summary["walls"]["peak"]
        );
        std::fs::remove_dir_all(&base).ok();
    }
}

#[test]
fn a_restart_under_mpirun_writes_the_bits_of_the_uninterrupted_run() {
    let base = scratch("restart");
    let file = scene_file("dam_break_2d", &[]);
    let scene = eisph::scene::Scene::load(&file.0).unwrap();
    let straight = base.join("straight");
    let opts =
        eisph::run::RunOptions { out: straight.clone(), max_steps: Some(400), threads: Some(1), ..Default::default() };
    eisph::run::run(&scene, &opts).unwrap();
    let split = base.join("mpi");
    let (f, o) = (file.0.to_str().unwrap(), split.to_str().unwrap());
    let common_args = ["--threads", "1", "--quiet", "--expect-ranks", "2"];
    let first: Vec<&str> =
        ["run", f, "--out", o, "--steps", "200", "--checkpoint-every", "100"].into_iter().chain(common_args).collect();
    mpirun_eisph(2, &first);
    let files = std::fs::read_dir(split.join("checkpoints").join("step-0000000200")).unwrap().count();
    assert_eq!(files, 3, "two ranks' particle files and rank 0's state");
    let second: Vec<&str> = ["run", f, "--restart", o, "--steps", "400"].into_iter().chain(common_args).collect();
    mpirun_eisph(2, &second);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(split.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["parallel"]["backend"], "mpi");
    assert_eq!(summary["restarted_from_step"], 200);
    assert_eq!(summary["steps"], 400);
    common::assert_same_outputs(&straight, &split, "mpirun -np 2, stopped at 200 and continued");
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn sigterm_to_mpirun_checkpoints_every_rank_and_the_restart_goes_on_with_the_same_bits() {
    let base = scratch("sigterm");
    let file = scene_file("dam_break_2d", &[]);
    let scene = eisph::scene::Scene::load(&file.0).unwrap();
    let straight = base.join("straight");
    let opts =
        eisph::run::RunOptions { out: straight.clone(), max_steps: Some(1500), threads: Some(1), ..Default::default() };
    eisph::run::run(&scene, &opts).unwrap();
    let out = base.join("mpi");
    let (f, o) = (file.0.to_str().unwrap(), out.to_str().unwrap());
    let args = ["run", f, "--out", o, "--steps", "1500", "--threads", "1", "--quiet", "--expect-ranks", "2"];
    let mut child = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-np", "2"])
        .arg(env!("CARGO_BIN_EXE_eisph"))
        .args(args)
        .current_dir(common::root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("mpirun (scripts/test installs openmpi-bin)");
    let started = std::time::Instant::now();
    let written = || std::fs::read_dir(out.join("snapshots")).map_or(0, |d| d.count());
    while written() < 3 {
        assert!(started.elapsed() < std::time::Duration::from_secs(120), "no snapshots after 120 s");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    // SAFETY: kill(2) on a child we own
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGTERM) }, 0);
    let sent = std::time::Instant::now();
    child.wait().unwrap();
    assert!(sent.elapsed() < std::time::Duration::from_secs(10), "mpirun ended {:?} after SIGTERM", sent.elapsed());
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], "SIGTERM");
    assert_eq!(summary["parallel"]["ranks"], 2);
    let step = summary["steps"].as_u64().unwrap();
    assert!(step > 0 && step < 1500, "stopped early, at step {step}");
    let folder = out.join("checkpoints").join(format!("step-{step:010}"));
    assert_eq!(std::fs::read_dir(&folder).unwrap().count(), 3, "both ranks' particles and rank 0's state");
    let again = ["run", f, "--restart", o, "--steps", "1500", "--threads", "1", "--quiet", "--expect-ranks", "2"];
    mpirun_eisph(2, &again);
    common::assert_same_outputs(&straight, &out, "stopped by SIGTERM under mpirun and continued");
    std::fs::remove_dir_all(&base).ok();
}
