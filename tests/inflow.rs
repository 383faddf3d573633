//! Open boundaries from the CLI's run: an inlet driven by an offshore record lets in the
//! water the record says, still water at the inlet lets in nothing, ids never collide, and
//! a run with inflow and an outfall is bitwise identical on any number of ranks.

mod common;

use eisph::run::{RunOptions, run};
use eisph::scene::Scene;
use std::path::{Path, PathBuf};

fn scratch(tag: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-inflow-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

/// Per snapshot: (fluid particles, inlet particles, ids unique, every value finite), read
/// back as a user's script would.
fn snapshot_counts(out: &Path) -> Vec<(usize, usize, bool, bool)> {
    common::snapshots(out)
        .iter()
        .map(|step| {
            // read_snapshot checks that no id is in two pieces; the merge sorts by id
            let s = common::read_snapshot(step);
            let kind = s.kind();
            let unique = s.id.windows(2).all(|w| w[0] < w[1]);
            let finite = ["pos", "vel", "p", "rho"].iter().all(|k| s.f64s(k).iter().all(|x| x.is_finite()));
            let n = |k: u64| kind.iter().filter(|&&c| c == k).count();
            (n(0), n(3), unique, finite)
        })
        .collect()
}

/// The bore of cases/bore_channel_2d (η 0.30 → 0.36 m, u 0 → 0.3 m/s over 1 s, held to
/// 3 s): the water in is the record's ∫ u η dt within 2 %; every snapshot's fluid is the
/// start's plus what came in less what the outfall took, ids unique, all finite, none
/// through a wall.
#[test]
fn a_record_lets_in_the_water_it_says() {
    let scene = Scene::load(&common::root().join("cases/bore_channel_2d.toml")).unwrap();
    let out = scratch("record");
    run(&scene, &RunOptions { out: out.clone(), ..Default::default() }).unwrap();
    let s = summary(&out);
    let f = &s["inflow"];
    let (got, want) = (f["volume_in"].as_f64().unwrap(), f["volume_expected"].as_f64().unwrap());
    println!("water in {got:.4} m² against ∫ u η dt = {want:.4} m² ({:+.2} %)", 100.0 * (got / want - 1.0));
    assert!(want > 0.25, "the record lets in 0.27 m²: {want}");
    assert!((got / want - 1.0).abs() < 0.02, "water in {got} m² against the record's {want} m²");
    let counts = snapshot_counts(&out);
    assert!(counts.iter().all(|c| c.2 && c.3), "every snapshot: ids unique, all finite");
    let entered = f["particles"]["entered"].as_u64().unwrap() as usize;
    let removed = f["particles"]["removed"].as_u64().unwrap() as usize;
    let (first, last) = (counts[0].0, counts.last().unwrap().0);
    assert_eq!(last + removed, first + entered, "fluid at the end = at the start + in − out");
    assert!(removed > 0, "the outfall took water");
    // 3 buffer columns, 15 levels under η = 0.30 m at the start, 18 under 0.36 m at the end
    assert_eq!((counts[0].1, counts.last().unwrap().1), (3 * 15, 3 * 18), "the buffer follows η");
    assert_eq!(s["containment"]["fluid_through_walls"], 0);
    assert_eq!(s["containment"]["fluid_outside_domain"], 0);
    std::fs::remove_dir_all(&out).ok();
}

/// A scene text of bore_channel_2d with its source replaced and without the outfall.
fn still_channel(source: &str) -> Scene {
    let path = common::root().join("cases/bore_channel_2d.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let text = text.replace("source = { type = \"record\", file = \"inflow/bore_record.csv\" }", source);
    let cut = text.find("[[outflow]]").unwrap();
    let end = text[cut..].find("[[gauge]]").unwrap() + cut;
    let text = format!("{}{}", &text[..cut], &text[end..]);
    Scene::parse(&text, &path).unwrap()
}

/// u = 0 at the inlet (a bore that never starts): nothing is made, nothing enters, the
/// fluid count stays.
#[test]
fn still_water_at_the_inlet_lets_nothing_in() {
    let scene = still_channel("source = { type = \"bore\", level_m = 0.3, velocity_m_s = 0.0 }");
    let out = scratch("still");
    run(&scene, &RunOptions { out: out.clone(), end_time: Some(0.5), ..Default::default() }).unwrap();
    let s = summary(&out);
    for k in ["made", "entered", "dropped", "removed"] {
        assert_eq!(s["inflow"]["particles"][k], 0, "{k}");
    }
    let counts = snapshot_counts(&out);
    assert!(counts.windows(2).all(|w| w[0].0 == w[1].0 && w[0].1 == w[1].1), "{counts:?}");
    std::fs::remove_dir_all(&out).ok();
}

/// The same run with inflow and an outfall on 1 and 3 in-process ranks (the slice faces
/// cut the channel, so made, entering and removed particles cross them): the final
/// snapshots — every particle, inlet ones included — are bitwise identical.
#[test]
fn inflow_is_bitwise_identical_on_any_number_of_ranks() {
    let scene = Scene::load(&common::root().join("cases/bore_channel_2d.toml")).unwrap();
    let mut states = Vec::new();
    for ranks in [1, 3] {
        let out = scratch(&format!("ranks{ranks}"));
        let opts = RunOptions { out: out.clone(), ranks: Some(ranks), threads: Some(1), ..Default::default() };
        run(&scene, &RunOptions { end_time: Some(1.5), ..opts }).unwrap();
        assert!(summary(&out)["inflow"]["particles"]["entered"].as_u64().unwrap() > 100);
        states.push(common::final_state(&out));
        std::fs::remove_dir_all(&out).ok();
    }
    assert_eq!(states[0].id, states[1].id, "the same particles");
    for ((name, a), (_, b)) in states[0].bits.iter().zip(&states[1].bits) {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "{differing} values of `{name}` differ between 1 and 3 ranks");
    }
}

/// Bad open-boundary input is refused with the file, line and key, exit code 2: a 3-D
/// inlet without its span, an unknown direction, an inlet under another solver, a record
/// whose time goes back (named by its own file and line), a buffer that does not fit.
#[test]
fn bad_inflow_input_is_located_and_exits_2() {
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let shipped = common::root().join("cases/inflow/bore_record.csv");
    let source = "source = { type = \"record\", file = \"inflow/bore_record.csv\" }";
    let base = std::fs::read_to_string(common::root().join("cases/bore_channel_2d.toml"))
        .unwrap()
        .replace(source, &format!("source = {{ type = \"record\", file = \"{}\" }}", shipped.display()));
    let source = format!("source = {{ type = \"record\", file = \"{}\" }}", shipped.display());
    let record = dir.join("record.csv");
    std::fs::write(&record, "time_s,eta_m,u_m_s\n0.0,0.3,0.0\n1.0,0.31,0.1\n0.5,0.32,0.2\n").unwrap();
    let cases = [
        ("direction", base.replace("direction = \"+x\"", "direction = \"+y\""), "inflow[0].direction"),
        ("solver", base.replace("solver = \"eisph\"", "solver = \"wcsph\""), "pressure.solver"),
        ("span", base.replace("bed_m = 0.0", "bed_m = 0.0\nspan_m = [0.0, 1.0]"), "inflow[0].span_m"),
        ("fit", base.replace("plane_m = 0.1", "plane_m = 0.02"), "inflow[0].plane_m"),
        (
            "record",
            base.replace(&source, &format!("source = {{ type = \"record\", file = \"{}\" }}", record.display())),
            "record.csv: line 4",
        ),
    ];
    for (name, text, want) in cases {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, text).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_eisph"))
            .args(["check", file.to_str().unwrap()])
            .current_dir(common::root())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(want), "{name}: `{want}` not in: {err}");
        assert!(err.contains(&format!("{name}.toml:")), "{name}: the scene file and line: {err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The tsunami of cases/building_flood_3d for 150 steps on 1 rank and on 1 × 2 in-process
/// ranks cut in y (the inlet's span, its buffer and the new water cross the cut): every
/// particle and every gauge value bitwise the same; the inundation map is written as an
/// ESRI grid that the terrain reader takes back.
#[test]
fn a_site_tsunami_is_bitwise_identical_across_ranks() {
    let scene = Scene::load(&common::root().join("cases/building_flood_3d.toml")).unwrap();
    let mut states = Vec::new();
    let mut gauges = Vec::new();
    for (ranks, split) in [(1, None), (2, Some(eisph_ranks::Split { columns: 1, pieces: 2 }))] {
        let out = scratch(&format!("site{ranks}"));
        let opts = RunOptions { out: out.clone(), ranks: Some(ranks), split, threads: Some(1), ..Default::default() };
        run(&scene, &RunOptions { max_steps: Some(150), ..opts }).unwrap();
        let s = summary(&out);
        assert!(s["inflow"]["particles"]["made"].as_u64().unwrap() > 0, "the record let water in");
        states.push(common::final_state(&out));
        gauges.push(std::fs::read_to_string(out.join("gauges.csv")).unwrap());
        let map = eisph_geometry::terrain::Terrain::load(&out.join("inundation_land.asc")).expect("an ESRI grid");
        assert!(map.height(120.0, 12.0).is_some_and(|d| d.is_finite() && d >= 0.0));
        std::fs::remove_dir_all(&out).ok();
    }
    assert_eq!(states[0].id, states[1].id, "the same particles");
    for ((name, a), (_, b)) in states[0].bits.iter().zip(&states[1].bits) {
        let differing = a.iter().zip(b).filter(|(x, y)| x != y).count();
        assert_eq!(differing, 0, "{differing} values of `{name}` differ between 1 and 1 × 2 ranks");
    }
    assert_eq!(gauges[0], gauges[1], "gauges.csv bitwise the same");
}
