//! A run never loses work: a run stopped at a checkpoint and continued with `--restart`
//! writes, byte for byte, the snapshots, gauge series and XDMF index of the same run never
//! stopped — on one rank, on three in-process ranks, from two ranks to three (with gauges
//! that report their interval's mean, checkpointed inside a window), with inlets and with
//! lazy walls; a run killed (SIGKILL) ten times at seeded random moments and
//! restarted each time ends the same; SIGTERM and SIGINT checkpoint, write the summary and
//! exit within 10 s with the shell's code for the signal; a restart with another scene, a
//! restart from a folder without checkpoints and a fresh run into a non-empty folder are
//! refused (exit 2) and change nothing.
//!
//! Every run goes through the binary, as a user's would. The MPI case (`mpirun -np 2`) is
//! in `tests/mpi.rs`.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("eisph-restart-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn eisph(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_eisph"));
    c.args(args).current_dir(common::root());
    c
}

fn ok(args: &[&str]) -> Output {
    let o = eisph(args).output().expect("eisph runs");
    assert!(o.status.success(), "eisph {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    o
}

fn assert_same_outputs(reference: &Path, continued: &Path, what: &str) {
    common::assert_same_outputs(reference, continued, what);
    let leftovers: Vec<String> = walk(continued).into_iter().filter(|p| p.ends_with(".tmp")).collect();
    assert!(leftovers.is_empty(), "{what}: leftovers {leftovers:?}");
}

/// Every snapshot's fluid and every gauge value of a run's output are finite.
fn assert_nothing_non_finite(out: &Path) {
    for s in common::snapshots(out) {
        assert!(common::read_fluid(&s).finite, "{}: nothing non-finite", s.display());
    }
    let gauges = std::fs::read_to_string(out.join("gauges.csv")).unwrap();
    assert!(!gauges.to_lowercase().contains("nan") && !gauges.contains("inf"), "no non-finite gauge value");
}

fn walk(dir: &Path) -> Vec<String> {
    let mut all = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            all.extend(walk(&p));
        } else {
            all.push(p.to_string_lossy().into_owned());
        }
    }
    all
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// `steps` straight on one rank against `half` on `ranks.0` ranks (a checkpoint every
/// `every` steps), then a restart to `steps` on `ranks.1`.
fn stopped_and_continued(
    scene: &Path,
    tag: &str,
    steps: u64,
    half: u64,
    every: u64,
    ranks: (usize, usize),
) -> serde_json::Value {
    let dir = scratch(tag);
    let (straight, split) = (dir.join("straight"), dir.join("split"));
    let s = scene.to_str().unwrap();
    let (steps_s, half_s, every_s) = (steps.to_string(), half.to_string(), every.to_string());
    let out = |p: &Path| p.to_str().unwrap().to_string();
    ok(&["run", s, "--out", &out(&straight), "--steps", &steps_s, "--ranks", "1", "--threads", "1", "--quiet"]);
    let (r0, r1) = (ranks.0.to_string(), ranks.1.to_string());
    ok(&["run", s, "--out", &out(&split), "--steps", &half_s, "--checkpoint-every", &every_s, "--ranks", &r0]
        .into_iter()
        .chain(["--threads", "1", "--quiet"])
        .collect::<Vec<_>>());
    let first = summary(&split);
    assert_eq!(first["steps"], half);
    ok(&["run", s, "--restart", &out(&split), "--steps", &steps_s, "--ranks", &r1, "--threads", "1", "--quiet"]);
    let second = summary(&split);
    assert_eq!(second["restarted_from_step"], half, "{tag}: continued from the end state");
    assert_eq!(second["steps"], steps);
    assert_eq!(second["parallel"]["ranks"], ranks.1);
    assert_eq!(second["particles"], summary(&straight)["particles"], "{tag}: the same particle counts");
    assert_eq!(second["snapshots"], summary(&straight)["snapshots"], "{tag}: the snapshots counted across the restart");
    assert_eq!(
        second["containment"],
        summary(&straight)["containment"],
        "{tag}: containment counted across the restart"
    );
    assert_same_outputs(&straight, &split, tag);
    std::fs::remove_dir_all(&dir).ok();
    second
}

#[test]
fn a_restart_on_one_rank_writes_the_bits_of_the_uninterrupted_run() {
    let f = common::scene_file("dam_break_2d", &[]);
    stopped_and_continued(&f.0, "one", 400, 200, 100, (1, 1));
}

/// Gauges that report their interval's mean (a sensor and the force on the wall the column
/// stands against): what the window had summed when the checkpoint was written goes on,
/// and the row waiting for it (a finished run's last row, cut at its end, is taken
/// further whole).
const MEAN_GAUGES: &str = r#"
[[gauge]]
type = "pressure"
name = "P_left"
position_m = [0.0, 0.02]
sensor_diameter_m = 0.01
normal = [1.0, 0.0]
sampling = "mean"

[[gauge]]
type = "force"
name = "left"
min_m = [-0.1, 0.0]
max_m = [0.005, 0.5]
sampling = "mean"
"#;

#[test]
fn a_restart_on_three_ranks_and_from_two_ranks_to_three_writes_the_same_bits() {
    let f = common::scene_file("dam_break_2d", &[]);
    let text = std::fs::read_to_string(&f.0).unwrap() + MEAN_GAUGES;
    std::fs::write(&f.0, text).unwrap();
    stopped_and_continued(&f.0, "three", 400, 200, 200, (3, 3));
    stopped_and_continued(&f.0, "two-to-three", 400, 200, 70, (2, 3));
}

#[test]
fn a_finished_run_is_taken_further_with_the_bits_of_a_longer_one() {
    let f = common::scene_file("dam_break_2d", &[]);
    let text = std::fs::read_to_string(&f.0).unwrap() + MEAN_GAUGES;
    std::fs::write(&f.0, text).unwrap();
    let s = f.0.to_str().unwrap();
    let dir = scratch("further");
    let (long, short) = (dir.join("long"), dir.join("short"));
    ok(&["run", s, "--out", long.to_str().unwrap(), "--end-time", "0.06", "--threads", "1", "--quiet"]);
    ok(&["run", s, "--out", short.to_str().unwrap(), "--end-time", "0.03", "--threads", "1", "--quiet"]);
    let at = summary(&short)["steps"].as_u64().unwrap();
    let o = short.to_str().unwrap();
    ok(&["run", s, "--restart", o, "--end-time", "0.06", "--ranks", "2", "--threads", "1", "--quiet"]);
    assert_eq!(summary(&short)["restarted_from_step"], at, "from the end state of the shorter run");
    assert_same_outputs(&long, &short, "taken further");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_restart_keeps_the_inlets_and_the_lazy_walls_where_they_were() {
    let inflow = common::scene_file("bore_channel_2d", &[("output_interval_s", "0.05")]);
    let s = stopped_and_continued(&inflow.0, "inflow", 400, 250, 250, (1, 2));
    let entered = s["inflow"]["particles"]["entered"].as_u64().unwrap();
    assert!(entered > 20, "water came in through the inlet ({entered} particles)");
    let lazy = common::scene_file("dam_break_2d", &[("walls", "\"lazy\"")]);
    let s = stopped_and_continued(&lazy.0, "lazy", 600, 300, 300, (2, 1));
    assert_eq!(s["walls"]["mode"], "lazy");
    let (start, peak) = (s["walls"]["at_start"].as_u64().unwrap(), s["walls"]["peak"].as_u64().unwrap());
    assert!(peak > start, "walls grew after the restart too ({start} → {peak})");
}

/// A small LCG: the kill times are random but the same on every run of the test.
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn spawn(args: &[&str]) -> Child {
    eisph(args).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().expect("eisph starts")
}

/// The newest checkpoint's step in `out`, if a manifest names one.
fn newest_checkpoint(out: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(out.join("checkpoints").join("manifest.json")).ok()?;
    let m: serde_json::Value = serde_json::from_str(&text).ok()?;
    m["checkpoints"][0]["step"].as_u64()
}

#[test]
fn a_run_killed_ten_times_ends_with_the_bits_of_one_never_killed() {
    let f = common::scene_file("dam_break_2d", &[("end_time_s", "0.6")]);
    let s = f.0.to_str().unwrap();
    let dir = scratch("kill");
    let (straight, killed) = (dir.join("straight"), dir.join("killed"));
    let steps = "2500";
    ok(&["run", s, "--out", straight.to_str().unwrap(), "--steps", steps, "--threads", "1", "--quiet"]);
    let k = killed.to_str().unwrap();
    let mut rng = Lcg(20261215);
    let (mut kills, mut restarts) = (0, 0);
    while kills < 10 {
        let from = newest_checkpoint(&killed);
        let mode = if from.is_some() { ["--restart", k] } else { ["--out", k] };
        let fresh = if from.is_some() { None } else { Some("--overwrite") };
        let args: Vec<&str> = ["run", s, "--steps", steps, "--checkpoint-every", "40", "--threads", "1", "--quiet"]
            .into_iter()
            .chain(mode)
            .chain(fresh)
            .collect();
        let mut child = spawn(&args);
        // a random moment: the first kill within the set-up or the first steps; then after
        // 1–3 more checkpoints (whatever the machine's speed) and a random 0–80 ms, which
        // falls in a step, a snapshot or a checkpoint being written
        if kills == 0 {
            std::thread::sleep(Duration::from_secs_f64(0.05 + 0.3 * rng.next()));
        } else {
            let wanted = from.unwrap_or(0) + 40 * (1 + (3.0 * rng.next()) as u64);
            let started = Instant::now();
            while newest_checkpoint(&killed).is_none_or(|s| s < wanted) && child.try_wait().unwrap().is_none() {
                assert!(started.elapsed() < Duration::from_secs(120), "no checkpoint at step {wanted}");
                std::thread::sleep(Duration::from_millis(5));
            }
            std::thread::sleep(Duration::from_secs_f64(0.08 * rng.next()));
        }
        match child.try_wait().unwrap() {
            Some(status) => panic!("the run ended ({status}) before its kill: make it longer"),
            None => {
                child.kill().unwrap(); // SIGKILL
                child.wait().unwrap();
                kills += 1;
                restarts += usize::from(from.is_some());
            }
        }
    }
    assert!(restarts >= 5, "most kills hit a restarted run ({restarts} of {kills})");
    let before = newest_checkpoint(&killed);
    ok(&["run", s, "--restart", k, "--steps", steps, "--threads", "1", "--quiet"]);
    assert!(before.is_some_and(|b| b > 200), "the killed runs got on ({before:?})");
    assert_eq!(summary(&killed)["steps"], 2500);
    assert_same_outputs(&straight, &killed, "killed ten times");
    std::fs::remove_dir_all(&dir).ok();
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on a child we own
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

#[test]
fn sigterm_and_sigint_checkpoint_write_the_summary_and_exit_within_10_s() {
    let f = common::scene_file("dam_break_2d", &[]);
    let s = f.0.to_str().unwrap();
    let dir = scratch("signals");
    let straight = dir.join("straight");
    ok(&["run", s, "--out", straight.to_str().unwrap(), "--steps", "1500", "--threads", "1", "--quiet"]);
    for (sig, code, name) in [(libc::SIGTERM, 143, "SIGTERM"), (libc::SIGINT, 130, "SIGINT")] {
        let out = dir.join(name);
        let o = out.to_str().unwrap();
        let child = eisph(&["run", s, "--out", o, "--steps", "1500", "--threads", "1", "--quiet"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        // stepping: a few snapshots are out
        let started = Instant::now();
        let written = |out: &Path| std::fs::read_dir(out.join("snapshots")).map_or(0, |d| d.count());
        while written(&out) < 3 {
            assert!(started.elapsed() < Duration::from_secs(60), "{name}: no snapshots after 60 s");
            std::thread::sleep(Duration::from_millis(20));
        }
        signal(&child, sig);
        let sent = Instant::now();
        let o = child.wait_with_output().unwrap();
        let took = sent.elapsed();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{name}: {err}");
        assert!(took < Duration::from_secs(10), "{name}: exited {took:?} after the signal");
        assert!(err.contains(name) && err.contains("--restart"), "{name}: the message says what to do: {err}");
        let first = summary(&out);
        assert_eq!(first["interrupted"], name);
        let step = first["steps"].as_u64().unwrap();
        assert!(step > 0 && step < 1500, "{name}: stopped early, at step {step}");
        assert!(first["last_checkpoint"].as_str().unwrap().ends_with(&format!("step-{step:010}")));
        ok(&["run", s, "--restart", out.to_str().unwrap(), "--steps", "1500", "--threads", "1", "--quiet"]);
        assert_eq!(summary(&out)["restarted_from_step"], step);
        assert_same_outputs(&straight, &out, name);
    }
    std::fs::remove_dir_all(&dir).ok();
}

fn refused(args: &[&str], want: &[&str]) {
    let o = eisph(args).output().expect("eisph runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    for w in want {
        assert!(err.contains(w), "`{w}` missing from: {err}");
    }
}

#[test]
fn bad_restarts_and_a_used_folder_are_refused_and_change_nothing() {
    let f = common::scene_file("dam_break_2d", &[]);
    let s = f.0.to_str().unwrap();
    let dir = scratch("refused");
    let out = dir.join("run");
    let o = out.to_str().unwrap();
    ok(&["run", s, "--out", o, "--steps", "60", "--checkpoint-every", "30", "--quiet"]);
    let before = common::outputs(&out);
    let listing = walk(&out);

    // a fresh run into it
    refused(&["run", s, "--out", o, "--steps", "10", "--quiet"], &["--out", "not empty", "--overwrite"]);
    // a restart with another scene
    let other = common::scene_file("dam_break_2d", &[("alpha", "3.0e-5")]);
    refused(&["run", other.0.to_str().unwrap(), "--restart", o, "--quiet"], &["checkpoint", "pressure.alpha"]);
    // a restart from a folder with no checkpoint, and a --out that is not the restart's
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    refused(&["run", s, "--restart", empty.to_str().unwrap(), "--quiet"], &["--restart", "checkpoints"]);
    refused(&["run", s, "--restart", o, "--out", empty.to_str().unwrap(), "--quiet"], &["--out"]);
    assert_eq!(common::outputs(&out), before, "nothing the refusals touched");
    assert_eq!(walk(&out), listing);
    assert!(walk(&empty).is_empty());

    // --overwrite clears eisph's files and keeps the user's
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    ok(&["run", s, "--out", o, "--steps", "10", "--overwrite", "--quiet"]);
    assert_eq!(std::fs::read_to_string(out.join("notes.txt")).unwrap(), "mine");
    assert_eq!(summary(&out)["steps"], 10);
    let kept: Vec<String> = std::fs::read_dir(out.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(kept.len(), 2, "the old run's checkpoints are gone: {kept:?}");
    assert!(kept.contains(&"step-0000000010".to_string()), "the new run's end state: {kept:?}");
    assert_eq!(common::snapshots(&out).len(), 2, "the new run's snapshots only (start and end)");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_isph_solve_that_never_converges_is_warned_about_then_stops_the_run_keeping_its_checkpoint() {
    let f = common::scene_file(
        "dam_break_2d",
        &[("solver", "\"isph\"\ntolerance = 1.0e-14\nmax_iterations = 10"), ("sweeps", "1")],
    );
    // the case's sweep tolerance is eisph's
    let text = std::fs::read_to_string(&f.0).unwrap();
    std::fs::write(&f.0, text.replace("sweep_tolerance = 1.0e-2\n", "")).unwrap();
    let dir = scratch("faults");
    let out = dir.join("run");
    let o =
        eisph(&["run", f.0.to_str().unwrap(), "--out", out.to_str().unwrap(), "--checkpoint-every", "20", "--quiet"])
            .output()
            .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let warnings = err.lines().filter(|l| l.starts_with("warning:") && l.contains("ISPH solve stopped")).count();
    assert_eq!(warnings, 3, "the first unconverged steps are each warned about: {err}");
    assert!(err.contains("step 50 ") && err.contains("max_iterations = 10"), "what and where: {err}");
    assert!(err.contains("checkpoint is kept") && err.contains("--restart"), "{err}");
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("checkpoints/manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["checkpoints"][0]["step"], 40, "the last checkpoint before the fault");
    assert_nothing_non_finite(&out);
    assert!(!out.join("summary.json").exists(), "a failed run writes no summary of a finished one");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_unstable_scene_stops_with_its_diagnosis_and_no_nan_in_any_file() {
    // WCSPH at four times its acoustic Courant limit: the state blows up within 200 steps
    let f = common::scene_file(
        "dam_break_2d",
        &[("solver", "\"wcsph\"\nacoustic_cfl = 4.0"), ("sweeps", "1"), ("cfl", "1.0"), ("max_s", "1.0e-2")],
    );
    let text = std::fs::read_to_string(&f.0).unwrap();
    std::fs::write(
        &f.0,
        text.replace("sweeps = 1", "")
            .replace("sweep_tolerance = 1.0e-2", "")
            .replace("alpha = 2.0e-5", "")
            .replace("beta = 0.95", ""),
    )
    .unwrap();
    let dir = scratch("unstable");
    let out = dir.join("run");
    let o =
        eisph(&["run", f.0.to_str().unwrap(), "--out", out.to_str().unwrap(), "--checkpoint-every", "20", "--quiet"])
            .output()
            .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let line = err.lines().find(|l| l.starts_with("error:")).unwrap_or_else(|| panic!("no error line: {err}"));
    assert!(
        (line.contains("time step collapsed") && line.contains("fastest particle")) || line.contains("non-finite"),
        "what went wrong and where: {line}"
    );
    assert!(err.contains("checkpoint is kept"), "{err}");
    assert_nothing_non_finite(&out);
    let kept = eisph::checkpoint::load::<2>(&out).expect("the newest checkpoint reads back");
    assert!(kept.entry.step >= 20, "a checkpoint before the failure");
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let ps = &kept.read_particles(|_| true).expect("its particles read back");
    assert!(ps.pos.iter().chain(&ps.vel).all(|x| finite(&x.0)) && finite(&ps.p) && finite(&ps.rho));
    std::fs::remove_dir_all(&dir).ok();
}
