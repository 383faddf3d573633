//! `eisph study` and `eisph stress` run on the same driver as `eisph run`, so on several
//! ranks they give what one rank gives: the same errors (computed from the particles of
//! all ranks, gathered in id order) and the same stability limits, checks, steps and
//! particles in their diagnoses. The MPI versions are in tests/mpi.rs.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

pub fn eisph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_eisph")).args(args).current_dir(common::root()).output().expect("eisph runs")
}

fn scratch(tag: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-ranks-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

/// Rows of a CSV file as header → value maps.
fn rows(path: &Path) -> Vec<HashMap<String, String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(String::from).collect();
    // the diagnosis, last, is quoted and may hold commas
    lines
        .map(|l| {
            let mut cells: Vec<String> = l.splitn(header.len(), ',').map(String::from).collect();
            cells.resize(header.len(), String::new());
            header.iter().cloned().zip(cells).collect()
        })
        .collect()
}

fn run(args: &[&str]) -> String {
    let o = eisph(args);
    assert!(o.status.success(), "eisph {args:?}: {}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn study_on_two_ranks_gives_the_errors_of_one() {
    let (one, two) = (scratch("study-1"), scratch("study-2"));
    let vary = "dx=0.1,0.05";
    for (out, ranks) in [(&one, "1"), (&two, "2")] {
        let text = run(&[
            "study",
            "cases/hydrostatic_2d.toml",
            "--vary",
            vary,
            "--ranks",
            ranks,
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ]);
        println!("--ranks {ranks}:\n{text}");
    }
    let (a, b) = (rows(&one.join("study.csv")), rows(&two.join("study.csv")));
    assert_eq!(a.len(), 2);
    for (x, y) in a.iter().zip(&b) {
        for key in ["dx", "steps", "error", "secondary", "particles", "failure"] {
            assert_eq!(x[key], y[key], "{key} of dx = {} differs between 1 and 2 ranks", x["dx"]);
        }
    }
    std::fs::remove_dir_all(&one).ok();
    std::fs::remove_dir_all(&two).ok();
}

/// The dam break's Δt bisection on one and three in-process ranks: the same limit, and
/// every run passes or fails the same check at the same step on the same particle.
#[test]
fn stress_on_three_ranks_finds_the_limits_of_one() {
    let (one, three) = (scratch("stress-1"), scratch("stress-3"));
    for (out, ranks) in [(&one, "1"), (&three, "3")] {
        let text = run(&[
            "stress",
            "cases/dam_break_2d.toml",
            "--dt-search",
            "2e-4,8e-3",
            "--ranks",
            ranks,
            "--out",
            out.to_str().unwrap(),
        ]);
        println!("--ranks {ranks}:\n{text}");
    }
    same_stress(&one, &three);
    std::fs::remove_dir_all(&one).ok();
    std::fs::remove_dir_all(&three).ok();
}

/// stress.csv and dt_search.csv of two runs agree on what they decide.
pub fn same_stress(a: &Path, b: &Path) {
    let (ra, rb) = (rows(&a.join("stress.csv")), rows(&b.join("stress.csv")));
    assert_eq!(ra.len(), rb.len());
    assert!(ra.iter().any(|r| r["status"] == "unstable") && ra.iter().any(|r| r["status"] == "stable"));
    for (x, y) in ra.iter().zip(&rb) {
        for key in ["dt_max_s", "steps", "status", "check", "step", "diagnosis", "through_walls", "lost"] {
            assert_eq!(x[key], y[key], "{key} of Δt = {}", x["dt_max_s"]);
        }
    }
    let (sa, sb) = (rows(&a.join("dt_search.csv")), rows(&b.join("dt_search.csv")));
    assert_eq!(sa.len(), 1);
    for key in ["largest_stable_s", "smallest_unstable_s", "diagnosis"] {
        assert_eq!(sa[0][key], sb[0][key], "{key}");
    }
}
