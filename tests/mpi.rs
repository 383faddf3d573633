//! The determinism contract under MPI (feature `mpi`): `mpirun -np 2` and `-np 3` runs of
//! dam_break_2d and dam_break_3d give the same particles, bit for bit, as one in-process
//! rank, and the runs really had 2 and 3 ranks (`--expect-ranks`, and the summary says
//! `mpi`): a binary linked to one MPI but launched by another would run as separate size-1
//! processes. scripts/test runs the suite with `--features mpi`.

#![cfg(feature = "mpi")]

mod common;

use std::path::Path;
use std::process::Command;

/// A scene written beside the shipped cases, removed when dropped (also when a test fails).
struct TempScene(std::path::PathBuf);

impl Drop for TempScene {
    fn drop(&mut self) {
        std::fs::remove_file(&self.0).ok();
    }
}

/// Writes `case` with `key=value` overrides beside the shipped cases (references resolve
/// against the scene's folder) and returns its path.
fn scene_file(case: &str, overrides: &[&str]) -> TempScene {
    let mut text = std::fs::read_to_string(common::root().join("cases").join(format!("{case}.toml"))).unwrap();
    for o in overrides {
        let (key, value) = o.split_once('=').unwrap();
        let line = text.lines().find(|l| l.starts_with(&format!("{key} ="))).unwrap().to_string();
        text = text.replacen(&line, &format!("{key} = {value}"), 1);
    }
    let path = common::root().join("cases").join(format!(".mpi-test-{}-{case}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    TempScene(path)
}

fn mpirun(np: usize, scene: &Path, out: &Path) -> serde_json::Value {
    let _ = std::fs::remove_dir_all(out);
    let status = Command::new("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "--bind-to", "none", "-np", &np.to_string()])
        .arg(env!("CARGO_BIN_EXE_eisph"))
        .args(["run", scene.to_str().unwrap(), "--steps", "200", "--threads", "1", "--quiet"])
        .args(["--expect-ranks", &np.to_string(), "--out", out.to_str().unwrap()])
        .status()
        .expect("mpirun (scripts/test installs openmpi-bin)");
    assert!(status.success(), "mpirun -np {np} {} failed", scene.display());
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn contract(case: &str, overrides: &[&str]) {
    let base = std::env::temp_dir().join(format!("eisph-mpi-{}-{case}", std::process::id()));
    let scene_file = scene_file(case, overrides);
    let scene_path = &scene_file.0;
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

#[test]
fn dam_break_2d_under_mpi() {
    contract("dam_break_2d", &["output_interval_s=1.0"]);
}

#[test]
fn dam_break_3d_under_mpi() {
    contract("dam_break_3d", &["dx_m=0.0146", "output_interval_s=1.0"]);
}
