//! Bad input is refused up front (issue 15): every row of the table is a scene (a shipped
//! case with a mutation) and a command line that `eisph` must refuse with exit code 2, a
//! message naming the key (with its line, for scene keys) or the option, and nothing
//! written — no output folder, no file beside the scene, none in the working folder. Every
//! row fails before the first step, so the whole table runs in seconds. A property test
//! feeds random mutations of the shipped cases to the parser, the validator and the
//! up-front checks: errors are fine, panics are not.

mod common;

use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::process::Command;

/// One refusal: `args` with `SCENE` and `OUT` filled in, the scene `case` with `edits`
/// (text replaced, or appended when the pattern is empty), the environment, and what the
/// message must hold: every `needle`, and `bad.toml:LINE:` where LINE is the line of the
/// mutated scene holding `line_of`.
struct Row {
    case: &'static str,
    edits: &'static [(&'static str, &'static str)],
    args: &'static [&'static str],
    env: &'static [(&'static str, &'static str)],
    needles: &'static [&'static str],
    line_of: Option<&'static str>,
}

const fn row(
    case: &'static str,
    edits: &'static [(&'static str, &'static str)],
    args: &'static [&'static str],
    needles: &'static [&'static str],
    line_of: Option<&'static str>,
) -> Row {
    Row { case, edits, args, env: &[], needles, line_of }
}

const RUN: &[&str] = &["run", "SCENE", "--out", "OUT", "--quiet"];
const CHECK: &[&str] = &["check", "SCENE"];
const STRESS: &[&str] = &["stress", "SCENE", "--out", "OUT", "--steps", "5"];
const DB2: &str = "dam_break_2d";
const DB3: &str = "dam_break_3d";
const HS2: &str = "hydrostatic_2d";

/// A block the size of dam_break_2d's column appended after the scene.
const SECOND_COLUMN: &str = "\n[[fluid_block]]\nmin_m = [0.0, 0.0]\nmax_m = [0.146, 0.292]\n";

fn table() -> Vec<Row> {
    let mut rows = vec![
        // 1. memory from particle counts, before any particle is built
        row(
            DB3,
            &[("dx_m = 0.0073", "dx_m = 0.0002")],
            CHECK,
            &["simulation.dx_m", "GiB", "MemAvailable"],
            Some("dx_m ="),
        ),
        row(DB3, &[("dx_m = 0.0073", "dx_m = 0.0002")], RUN, &["simulation.dx_m", "particles"], Some("dx_m =")),
        row(DB3, &[("dx_m = 0.0073", "dx_m = 0.0002")], STRESS, &["simulation.dx_m"], Some("dx_m =")),
        row(
            DB3,
            &[],
            &["study", "SCENE", "--vary", "dx=0.0073,0.0002", "--out", "OUT"],
            &["dx = 0.0002"],
            Some("dx_m ="),
        ),
        row(DB2, &[], &["check", "SCENE", "--dx", "1e-6"], &["simulation.dx_m", "GiB"], Some("dx_m =")),
        Row {
            env: &[("EISPH_MAX_MEMORY_GIB", "0.0001")],
            ..row(DB2, &[], RUN, &["EISPH_MAX_MEMORY_GIB = 0.0001"], Some("dx_m ="))
        },
        Row { env: &[("EISPH_MAX_MEMORY_GIB", "lots")], ..row(DB2, &[], RUN, &["EISPH_MAX_MEMORY_GIB", "lots"], None) },
        Row { env: &[("EISPH_MAX_MEMORY_GIB", "-1")], ..row(DB2, &[], CHECK, &["EISPH_MAX_MEMORY_GIB"], None) },
        // 2. threads and in-process ranks
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--threads", "10000"], &["--threads", "per core"], None),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--threads", "0"], &["--threads", "at least 1"], None),
        row(
            HS2,
            &[],
            &["study", "SCENE", "--vary", "dx=0.1", "--threads", "5000", "--out", "OUT"],
            &["--threads"],
            None,
        ),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--threads", "100000"], &["--threads"], None),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--ranks", "500"], &["--ranks", "in-process"], None),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--ranks", "100000"], &["--ranks"], None),
        row(HS2, &[], &["study", "SCENE", "--vary", "dx=0.1", "--ranks", "2000", "--out", "OUT"], &["--ranks"], None),
        // 3. stress options in the scene keys' ranges
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--alpha", "5"], &["--alpha", "0 … 1"], None),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--alpha", "0,-1e-3"], &["--alpha"], None),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--alpha", "NaN"], &["--alpha"], None),
        row(
            HS2,
            &[],
            &["stress", "SCENE", "--out", "OUT", "--dt-search", "1e-4,1e-3", "--bisections", "1000"],
            &["--bisections", "60"],
            None,
        ),
        row(
            HS2,
            &[],
            &["stress", "SCENE", "--out", "OUT", "--dt-search", "1e-300,1e-3"],
            &["--dt-search", "steps"],
            None,
        ),
        row(
            HS2,
            &[],
            &["stress", "SCENE", "--out", "OUT", "--dt-search", "1e-3,1e-4"],
            &["--dt-search", "LO < HI"],
            None,
        ),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--dump-failure", "0"], &["--dump-failure"], None),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--steps", "0"], &["--steps"], None),
        row(HS2, &[], &["stress", "SCENE", "--out", "OUT", "--max-ke=-1"], &["--max-ke"], None),
        // 4. step counts and a fixed Δt against the adaptive bound
        row(HS2, &[("dt_s = 1.25e-4", "dt_s = 1e-300")], CHECK, &["time_step.dt_s", "steps"], Some("dt_s =")),
        row(HS2, &[("dt_s = 1.25e-4", "dt_s = 1e-300")], RUN, &["time_step.dt_s"], Some("dt_s =")),
        row(HS2, &[("dt_s = 1.25e-4", "dt_s = 1.0")], CHECK, &["time_step.dt_s", "adaptive bound"], Some("dt_s =")),
        row(HS2, &[("dt_s = 1.25e-4", "dt_s = 1.0")], STRESS, &["time_step.dt_s", "adaptive bound"], Some("dt_s =")),
        row(DB2, &[("max_s = 1.0e-3", "max_s = 1.0e-300")], RUN, &["time_step.max_s"], Some("max_s =")),
        row(DB2, &[("cfl = 0.05", "cfl = 1e-20")], CHECK, &["time_step.cfl"], Some("cfl =")),
        row(
            HS2,
            &[],
            &["run", "SCENE", "--out", "OUT", "--end-time", "1e12"],
            &["time_step.dt_s", "1e9"],
            Some("dt_s ="),
        ),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--steps", "0"], &["--steps"], None),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--end-time=-1"], &["--end-time"], None),
        // 5. geometry
        row(
            DB2,
            &[("max_m = [0.146, 0.292]", "max_m = [1.0, 0.292]")],
            RUN,
            &["fluid_block[0]", "tank"],
            Some("[[fluid_block]]"),
        ),
        row(
            DB2,
            &[("min_m = [0.0, 0.0]\nmax_m = [0.146", "min_m = [0.0, -0.2]\nmax_m = [0.146")],
            CHECK,
            &["fluid_block[0]", "tank"],
            Some("[[fluid_block]]"),
        ),
        row(
            DB3,
            &[("max_m = [0.146, 0.073, 0.292]", "max_m = [0.146, 0.5, 0.292]")],
            RUN,
            &["fluid_block[0]"],
            Some("[[fluid_block]]"),
        ),
        row(DB2, &[("", SECOND_COLUMN)], RUN, &["fluid_block[1]", "overlaps fluid_block[0]"], Some("[[fluid_block]]")),
        row(
            DB2,
            &[("", "\n[[wall]]\ntype = \"obstacle\"\nmin_m = [0.0, 0.0]\nmax_m = [0.2, 0.3]\n")],
            RUN,
            &["fluid_block[0]", "wall[1]"],
            Some("[[fluid_block]]"),
        ),
        row(
            DB2,
            &[("", "\n[[wall]]\ntype = \"polygon\"\nvertices_m = [[0.0, 0.0], [0.5, 0.0], [0.5, 0.4], [0.0, 0.4]]\n")],
            CHECK,
            &["fluid_block[0]", "holds no water"],
            Some("[[fluid_block]]"),
        ),
        row(
            DB2,
            &[("position_m = [0.0183]", "position_m = [5.0]")],
            RUN,
            &["gauge[1].position_m", "H_x0", "outside the domain"],
            Some("position_m = [5.0]"),
        ),
        row(
            HS2,
            &[("position_m = [1.0, 0.05]", "position_m = [1.0, -3.0]")],
            CHECK,
            &["gauge[1].position_m", "p_bottom_centre"],
            Some("position_m = [1.0, -3.0]"),
        ),
        // 6. study measures and unusable solver settings
        row(
            DB2,
            &[],
            &["study", "SCENE", "--vary", "dx=0.0146", "--error", "hydrostatic", "--out", "OUT"],
            &["--error", "not still water"],
            None,
        ),
        row(
            "piston_solitary_2d",
            &[],
            &["study", "SCENE", "--vary", "dx=0.05", "--out", "OUT"],
            &["a piston", "thick"],
            None,
        ),
        row(
            DB2,
            &[("solver = \"eisph\"", "solver = \"isph\"\nmax_iterations = 1"), ("sweep_tolerance = 1.0e-2\n", "")],
            RUN,
            &["pressure.max_iterations", "BiCGStab"],
            Some("max_iterations ="),
        ),
        row(
            HS2,
            &[],
            &["study", "SCENE", "--vary", "dx=0.02,1e-6", "--out", "OUT"],
            &["simulation.dx_m", "GiB"],
            Some("dx_m ="),
        ),
        // 7. references and the trace file, before the run
        row(DB2, &[("series = \"A\"", "series = \"Z\"")], RUN, &["gauge[0].reference", "Z"], Some("series = \"Z\"")),
        row(DB2, &[("series = \"A\"", "series = \"Z\"")], STRESS, &["gauge[0].reference"], Some("series = \"Z\"")),
        row(
            "dam_break_2d_marrone",
            &[("series = \"P1\"", "series = \"P9\"")],
            CHECK,
            &["gauge[1].reference", "P9"],
            Some("series = \"P9\""),
        ),
        row(
            DB2,
            &[("file = \"reference/martin_moyce_koshizuka_oka_front.txt", "file = \"reference/no_such_front.txt")],
            RUN,
            &["reference.file", "no_such_front.txt"],
            Some("no_such_front"),
        ),
        row(
            DB2,
            &[],
            &["run", "SCENE", "--out", "OUT", "--trace", "/no/such/folder/trace.json"],
            &["--trace", "does not exist"],
            None,
        ),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--trace", "/"], &["--trace", "folder"], None),
        // 8. features that are not built in
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--pin"], &["--pin", "--features hwloc"], None),
        // what tests/cli.rs checks of scene syntax, here with every command
        row(DB2, &[("dx_m = 0.00365", "dx_m = 0.00365\ndx_typo = 1")], RUN, &["dx_typo"], Some("dx_typo")),
        row(DB2, &[("cfl = 0.05", "cfl = -0.05")], STRESS, &["time_step.cfl"], Some("cfl =")),
        row(DB2, &[("type = \"tank\"", "type = \"bucket\"")], CHECK, &["bucket"], Some("bucket")),
        row(
            DB2,
            &[("", "\n[parallel]\nrebalance_every = 0\n")],
            RUN,
            &["parallel.rebalance_every"],
            Some("rebalance_every ="),
        ),
        row(DB2, &[("alpha = 2.0e-5", "alpha = 5.0")], STRESS, &["pressure.alpha", "0 … 1"], Some("alpha = 5.0")),
        row(DB2, &[("alpha = 2.0e-5", "alpha = nan")], CHECK, &["pressure.alpha"], Some("alpha = nan")),
        row(
            DB2,
            &[("alpha = 2.0e-5", "alpha = 2.0e-5\nshifting_surface = 1.0")],
            CHECK,
            &["pressure.shifting_surface", "pressure.shifting > 0"],
            Some("shifting_surface ="),
        ),
        row(
            DB2,
            &[("alpha = 2.0e-5", "alpha = 2.0e-5\ndensity_error_diffusion = 1.5")],
            STRESS,
            &["pressure.density_error_diffusion", "0 … 1"],
            Some("density_error_diffusion ="),
        ),
        row(
            DB2,
            &[("alpha = 2.0e-5", "alpha = 2.0e-5\npasses = 4")],
            RUN,
            &["pressure.passes", "2 or 3"],
            Some("passes ="),
        ),
        row(
            DB2,
            &[("alpha = 2.0e-5", "alpha = 2.0e-5\npasses = 2\ndensity_error_diffusion = 0.5")],
            RUN,
            &["pressure.passes", "density_error_diffusion = 0"],
            Some("passes ="),
        ),
        row(DB2, &[("end_time_s = 0.3", "end_time_s = inf")], RUN, &["simulation.end_time_s"], Some("end_time_s =")),
        row(
            DB2,
            &[("", "\n[parallel]\ncolumns = 5000\n")],
            RUN,
            &["parallel.columns", "in-process ranks"],
            Some("columns ="),
        ),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--expect-ranks", "0"], &["--expect-ranks"], None),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--slow-rank", "1:0.5"], &["--slow-rank"], None),
        row(DB2, &[], &["run", "SCENE", "--out", "OUT", "--rebalance-every", "0"], &["--rebalance-every"], None),
        row(DB2, &[], &["check", "SCENE", "--dx=-1"], &["--dx"], None),
        row(
            HS2,
            &[],
            &["study", "SCENE", "--vary", "dx=0.1", "--error", "pressure", "--window", "1", "--out", "OUT"],
            &["--window"],
            None,
        ),
    ];
    // an unparsable reference file beside the scene (the row's fixture)
    rows.push(row(
        DB2,
        &[("\"reference/martin_moyce_koshizuka_oka_front.txt\", format", "\"FIXTURE\", format")],
        RUN,
        &["gauge[0].reference", "front"],
        Some("/front.txt"),
    ));
    rows
}

fn eisph(args: &[String], cwd: &Path, env: &[(&str, &str)]) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_eisph"));
    c.args(args).current_dir(cwd).env_remove("EISPH_MAX_MEMORY_GIB");
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("eisph runs")
}

/// The files of a folder, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into())
        .collect();
    names.sort();
    names
}

/// The shipped case with the row's edits, reference paths made absolute.
fn mutated(case: &str, edits: &[(&str, &str)], fixture: &Path) -> String {
    let root = common::root();
    let mut text = std::fs::read_to_string(root.join("cases").join(format!("{case}.toml"))).expect("case");
    for (from, to) in edits {
        if from.is_empty() {
            text.push_str(to);
        } else {
            assert!(text.contains(from), "{case}: no `{from}` to replace");
            text = text.replacen(from, to, 1);
        }
    }
    let refs = root.join("cases").join("reference");
    text.replace("file = \"reference/", &format!("file = \"{}/", refs.display()))
        .replace("FIXTURE", &fixture.display().to_string())
}

#[test]
fn every_bad_input_is_refused_up_front_with_its_key_and_nothing_written() {
    let base = std::env::temp_dir().join(format!("eisph-bad-input-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    // a build with hwloc (scripts/test's) pins: --pin is no mistake there
    let rows: Vec<Row> =
        table().into_iter().filter(|r| cfg!(not(feature = "hwloc")) || !r.args.contains(&"--pin")).collect();
    assert!(rows.len() >= 40, "{} rows", rows.len());
    let started = std::time::Instant::now();
    let mut wrong = Vec::new();
    for (n, r) in rows.iter().enumerate() {
        let dir = base.join(format!("row-{n}"));
        std::fs::create_dir_all(&dir).expect("scratch");
        let fixture = dir.join("front.txt");
        std::fs::write(&fixture, "this is no front table\n1 2 3\n").expect("fixture");
        let scene = dir.join("bad.toml");
        let text = mutated(r.case, r.edits, &fixture);
        std::fs::write(&scene, &text).expect("scene");
        let out = dir.join("out");
        let before = listing(&dir);
        let args: Vec<String> = r
            .args
            .iter()
            .map(|a| match *a {
                "SCENE" => scene.display().to_string(),
                "OUT" => out.display().to_string(),
                a => a.to_string(),
            })
            .collect();
        let o = eisph(&args, &dir, r.env);
        let err = String::from_utf8_lossy(&o.stderr);
        let what = format!("row {n} ({} {:?} {:?})", r.case, r.edits, r.args);
        let stdout = String::from_utf8_lossy(&o.stdout);
        println!("row {n}: {}", err.trim());
        if o.status.code() != Some(2) {
            wrong.push(format!("{what}: exit {:?}: {err}", o.status.code()));
        }
        for needle in r.needles.iter().filter(|&&nd| !err.contains(nd) && !stdout.contains(nd)) {
            wrong.push(format!("{what}: want {needle:?} in {err}{stdout}"));
        }
        if let Some(marker) = r.line_of {
            let at = text.rfind(marker).unwrap_or_else(|| panic!("{what}: no {marker:?} in the scene"));
            let line = text[..at].matches('\n').count() + 1;
            if !err.contains(&format!("bad.toml:{line}:")) {
                wrong.push(format!("{what}: want line {line}: {err}"));
            }
        }
        if out.exists() {
            wrong.push(format!("{what}: the output folder was created"));
        }
        if listing(&dir) != before {
            wrong.push(format!("{what}: files appeared beside the scene: {:?}", listing(&dir)));
        }
    }
    assert!(wrong.is_empty(), "{} of {} rows:\n{}", wrong.len(), rows.len(), wrong.join("\n"));
    std::fs::remove_dir_all(&base).expect("clean up");
    println!("{} rows in {:.1} s", rows.len(), started.elapsed().as_secs_f64());
}

#[test]
fn check_prints_the_estimate_of_a_scene_too_large_to_build() {
    let dir = std::env::temp_dir().join(format!("eisph-bad-input-estimate-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let args: Vec<String> =
        ["check", "cases/dam_break_3d.toml", "--dx", "0.0002"].iter().map(|s| s.to_string()).collect();
    let started = std::time::Instant::now();
    let o = eisph(&args, &common::root(), &[]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(2), "{}", String::from_utf8_lossy(&o.stderr));
    // 0.146 × 0.073 × 0.292 m³ at 0.2 mm: 730 × 365 × 1460 fluid sites, counted, not visited
    assert!(stdout.contains("3.890e8 fluid"), "{stdout}");
    assert!(stdout.contains("GiB"), "{stdout}");
    assert!(started.elapsed().as_secs_f64() < 5.0, "counted in closed form, not site by site");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A value swapped in by the fuzzer: the extremes, other types, random text.
fn wild_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("0".to_string()),
        Just("0.0".to_string()),
        Just("-1.0".to_string()),
        Just("1e308".to_string()),
        Just("1e-308".to_string()),
        Just("9223372036854775807".to_string()),
        Just("true".to_string()),
        Just("[]".to_string()),
        Just("[1.0]".to_string()),
        Just("[0.0, 0.0, 0.0, 0.0]".to_string()),
        Just("{}".to_string()),
        any::<f64>().prop_map(|x| format!("{x:?}").replace("NaN", "nan")),
        any::<i64>().prop_map(|x| x.to_string()),
        "[a-z_]{0,12}".prop_map(|s| format!("\"{s}\"")),
    ]
}

/// Shipped cases that take no terrain files (a site's files are read in full).
fn shipped() -> Vec<(PathBuf, String)> {
    let mut cases: Vec<PathBuf> = std::fs::read_dir(common::root().join("cases"))
        .expect("cases")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    cases.sort();
    cases.into_iter().map(|p| (p.clone(), std::fs::read_to_string(&p).expect("case"))).collect()
}

/// Every `key = value` line of the text (not tables, not comments).
fn key_lines(text: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let l = l.trim_start();
            !l.starts_with('#') && !l.starts_with('[') && l.contains('=')
        })
        .map(|(i, _)| i)
        .collect()
}

/// The numbers of a value (a number or an array of them) scaled by `factor`; other values
/// as they are.
fn scaled(value: &str, factor: f64) -> String {
    let mut out = String::new();
    let mut token = String::new();
    let flush = |token: &mut String, out: &mut String| {
        match token.trim().parse::<f64>() {
            Ok(x) if !token.trim().is_empty() => out.push_str(&format!("{:?}", x * factor).replace("NaN", "nan")),
            _ => out.push_str(token),
        }
        token.clear();
    };
    for c in value.chars() {
        if matches!(c, '[' | ']' | ',') {
            flush(&mut token, &mut out);
            out.push(c);
        } else {
            token.push(c);
        }
    }
    flush(&mut token, &mut out);
    out
}

/// Factors the fuzzer scales numbers by: kept in range, out of range, degenerate.
fn factor() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(-1.0),
        Just(1e-300),
        Just(1e-6),
        Just(0.01),
        Just(0.5),
        Just(1.5),
        Just(3.0),
        Just(100.0),
        Just(1e6),
        Just(1e300),
        Just(f64::NAN),
        Just(f64::INFINITY),
        0.1f64..10.0,
    ]
}

proptest! {
    // a fixed seed: the suite gives the same verdict on every run (more cases, and other
    // mutations, with PROPTEST_CASES and a change of the seed here)
    #![proptest_config(ProptestConfig {
        cases: 400,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20261220),
        ..ProptestConfig::default()
    })]

    /// Parse, validate and check a mutated case (keys deleted, values swapped for other
    /// types, extremes or text, numbers scaled): any error, no panic.
    #[test]
    fn mutated_cases_give_errors_not_panics(
        case in 0usize..64,
        edits in proptest::collection::vec((any::<prop::sample::Index>(), 0u8..8, wild_value(), factor()), 1..4),
    ) {
        let cases = shipped();
        let (path, text) = &cases[case % cases.len()];
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        for (at, how, value, f) in &edits {
            let keyed = key_lines(&lines.join("\n"));
            if keyed.is_empty() {
                break;
            }
            let i = keyed[at.index(keyed.len())];
            let (key, old) = lines[i].split_once('=').map(|(k, v)| (k.trim().to_string(), v.trim().to_string())).unwrap_or_default();
            match how {
                0 => { lines.remove(i); }
                1 => lines[i] = format!("{key} = {value}"),
                2 => lines.insert(i + 1, format!("{key}_x = {value}")),
                // most edits keep the types, so that validation and the checks see them
                _ => lines[i] = format!("{key} = {}", scaled(&old, *f)),
            }
        }
        let mutated = lines.join("\n");
        if let Ok(scene) = eisph::scene::Scene::parse(&mutated, path) {
            // the memory bound of a small machine: no mutation may build a large scene
            let limits = eisph::preflight::Limits { memory: Some((2.0e8, "test".into())) };
            let _ = eisph::preflight::scene(&scene, &limits, None);
            let _ = eisph::check::estimate(&scene);
        }
    }
}

#[test]
fn the_fuzzer_scales_numbers_and_keeps_the_rest() {
    assert_eq!(scaled("[0.5, 2.0]", 2.0), "[1.0,4.0]");
    assert_eq!(scaled(" 3 # comment", 2.0), " 3 # comment");
    assert_eq!(scaled("1e-3", f64::NAN), "nan");
    assert_eq!(scaled("\"eisph\"", 2.0), "\"eisph\"");
}
