//! The command line as a user meets it: `check` on every shipped case, errors on bad input
//! (file:line:column, exit code 2, nothing written), and a short `run` that writes
//! snapshots, gauges, plots and the summary, also when nobody reads its stdout.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn eisph(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_eisph")).args(args).current_dir(common::root()).output().expect("eisph runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("eisph-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

#[test]
fn check_every_shipped_case() {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(common::root().join("cases"))
        .expect("cases/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    cases.sort();
    assert!(cases.len() >= 5, "{cases:?}");
    for case in cases {
        let out = eisph(&["check", case.to_str().expect("utf-8 path")]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{}: {}", case.display(), String::from_utf8_lossy(&out.stderr));
        for field in ["particles", "fluid", "wall", "dummy", "memory", "time step", "steps"] {
            assert!(text.contains(field), "{}: no `{field}` in\n{text}", case.display());
        }
        assert!(!text.contains("warning"), "{}: shipped cases should be warning-free:\n{text}", case.display());
    }
}

/// Writes `text` as a scene next to the shipped ones (so relative reference paths resolve)
/// and returns its path.
fn bad_scene(dir: &Path, text: &str) -> PathBuf {
    let path = dir.join("bad.toml");
    std::fs::write(&path, text).expect("write scene");
    path
}

#[test]
fn bad_input_is_located_and_exits_2() {
    let dir = scratch("bad");
    let good = std::fs::read_to_string(common::root().join("cases/dam_break_2d.toml")).expect("case");
    let cases = [
        (good.replace("dx_m = 0.00365", "dx_m = 0.00365\ndx_typo = 1"), "dx_typo", 12),
        (good.replace("cfl = 0.05", "cfl = -0.05"), "time_step.cfl", 36),
        (good.replace("sweep_tolerance = 1.0e-2", "sweep_tolerance = 2.0"), "pressure.sweep_tolerance", 31),
        (good.replace("type = \"tank\"", "type = \"bucket\""), "bucket", 44),
        // appended after the case's last line and a blank one
        (format!("{good}\n[parallel]\nbalance = \"fastest\"\n"), "fastest", good.lines().count() + 3),
        (format!("{good}\n[parallel]\nrebalance_every = 0\n"), "parallel.rebalance_every", good.lines().count() + 3),
    ];
    for (text, needle, line) in cases {
        let scene = bad_scene(&dir, &text);
        let out_dir = dir.join("out");
        for args in [
            vec!["check", scene.to_str().unwrap()],
            vec!["run", scene.to_str().unwrap(), "--out", out_dir.to_str().unwrap()],
        ] {
            let out = eisph(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
            assert!(err.contains(&format!("bad.toml:{line}:")), "{args:?}: want line {line}: {err}");
            assert!(err.contains(needle), "{args:?}: {err}");
            assert!(!out_dir.exists(), "nothing may be written for a bad scene");
        }
    }
    let out = eisph(&["check", "cases/no_such_case.toml"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no_such_case.toml: cannot read the scene"),
        "no position for a file that cannot be read: {err}"
    );
    let out = eisph(&["run", "cases/dam_break_2d.toml", "--end-time", "-1", "--out", dir.join("x").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    for bad in ["1", "1:0.5", "x:2"] {
        let out =
            eisph(&["run", "cases/dam_break_2d.toml", "--slow-rank", bad, "--out", dir.join("x").to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "--slow-rank {bad}: {err}");
        assert!(err.contains("--slow-rank"), "--slow-rank {bad}: {err}");
    }
    assert!(!dir.join("x").exists(), "nothing may be written for bad options");
}

#[test]
fn short_run_writes_every_output() {
    let dir = scratch("run");
    let out =
        eisph(&["run", "cases/dam_break_2d.toml", "--out", dir.to_str().unwrap(), "--end-time", "0.02", "--quiet"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("µs per particle per step"), "{stdout}");

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary")).expect("json");
    assert_eq!(summary["particles"]["fluid"], 3200);
    assert!(summary["steps"].as_u64().unwrap() > 10);
    assert!(summary["simulated_time_s"].as_f64().unwrap() >= 0.02 - 1e-9);
    assert!(summary["us_per_particle_step"].as_f64().unwrap() > 0.0);
    assert!(summary["peak_memory_bytes"].as_u64().unwrap() > 0);
    assert_eq!(summary["options"]["simulation"]["dx_m"], 0.00365);

    let csv = std::fs::read_to_string(dir.join("gauges.csv")).expect("gauges");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("time_s,front_m,H_x0_m"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect();
    assert_eq!(rows.len(), 11, "gauges every 0.002 s to 0.02 s, and t = 0");
    assert!(rows.windows(2).all(|w| w[1][1] >= w[0][1] - 1e-9), "the front does not go back");
    assert!((rows[0][1] - (0.146 - 0.00365 / 2.0)).abs() < 1e-9, "front starts at the last particle of the column");

    let snapshots: Vec<_> = std::fs::read_dir(dir.join("snapshots")).expect("snapshots").collect();
    assert_eq!(snapshots.len(), 3, "t = 0, 0.01, 0.02");
    let xdmf = std::fs::read_to_string(dir.join("eisph.xdmf")).expect("xdmf");
    assert_eq!(xdmf.matches("<Time ").count(), 3, "{xdmf}");
    for plot in ["front", "H_x0"] {
        let problems = common::plot_problems(&dir.join("plots").join(format!("{plot}.png")), 200);
        assert!(problems.is_empty(), "{plot}.png: {problems:?}");
    }
    assert!(!std::fs::read_dir(&dir).unwrap().any(|e| e.unwrap().file_name().to_string_lossy().ends_with(".tmp")));
}

/// The plot check of [`short_run_writes_every_output`] fails for what is not a plot: a
/// blank white image, one of a single series colour, and axes with no series drawn.
#[test]
fn the_plot_check_rejects_blank_and_one_colour_images() {
    let dir = scratch("blank-plot");
    let path = dir.join("blank.png");
    for colour in [[255u8, 255, 255], [31, 119, 180]] {
        let file = std::fs::File::create(&path).expect("create png");
        let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), 800, 500);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.write_header().expect("header").write_image_data(&colour.repeat(800 * 500)).expect("pixels");
        let problems = common::plot_problems(&path, 200);
        assert!(problems.iter().any(|p| p.starts_with("1 colours")), "{colour:?}: {problems:?}");
    }
    let axes = dir.join("axes.png");
    eisph::plot::write_png(&axes, &eisph::plot::Figure::new("no data", "t (s)", "x (m)")).expect("write png");
    let problems = common::plot_problems(&axes, 200);
    assert_eq!(problems.len(), 1, "{problems:?}");
    assert!(problems[0].contains("pixels of a series colour"), "{problems:?}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Nobody reads stdout any more (`eisph run … | head -1`): the run still finishes, writes
/// its files and exits 0, without a panic.
#[test]
fn a_closed_stdout_does_not_stop_a_run() {
    let dir = scratch("closed-pipe");
    let (reader, writer) = std::io::pipe().expect("pipe");
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_eisph"))
        .args(["run", "cases/dam_break_2d.toml", "--out", dir.to_str().unwrap(), "--steps", "3", "--quiet"])
        .current_dir(common::root())
        .stdout(writer)
        .output()
        .expect("eisph runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(dir.join("summary.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}
