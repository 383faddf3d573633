//! Sites: terrain, buildings and meshes, with walls made lazily (DESIGN §7).
//!
//! - Lazy walls give the fluid of eager walls bit for bit after 300 steps, on one rank and
//!   on several (dam_break_2d, dam_break_3d, and site_flood_3d with a shallower reservoir to
//!   keep the suite short; MPI in tests/mpi.rs), while holding fewer wall particles.
//! - Still water in a building with two rooms joined by a door holds for 10 000 steps:
//!   no fluid centre in a wall, pressure within 2 % of ρ0 g (H − z).
//! - A surge floods a room through its door and never the closed room beside it.
//! - Bad geometry is an error naming the scene key and line, exit 2, nothing written.
//!
//! Everything is counted from the snapshots, as a user's script would.

mod common;

use common::{Fluid, read_fluid, snapshots};
use eisph::run::{RunOptions, Summary, run};
use eisph::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(tag: &str) -> PathBuf {
    let out = std::env::temp_dir().join(format!("eisph-site-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    out
}

/// Runs `scene` for `steps` steps (or to its end) on `ranks` in-process ranks; the summary
/// and the fluid of the last snapshot.
fn run_steps(scene: &Scene, tag: &str, steps: Option<u64>, ranks: usize) -> (Summary, Fluid, PathBuf) {
    let out = scratch(tag);
    let opts = RunOptions { out: out.clone(), max_steps: steps, ranks: Some(ranks), ..RunOptions::default() };
    let summary = run(scene, &opts).expect("run").expect("rank 0 summary");
    let fluid = read_fluid(snapshots(&out).last().expect("a snapshot"));
    (summary, fluid, out)
}

fn assert_same_fluid(a: &Fluid, b: &Fluid, what: &str) {
    assert_eq!(a.id, b.id, "{what}: fluid ids differ");
    for ((name, x), (_, y)) in a.bits.iter().zip(&b.bits) {
        let differing = x.iter().zip(y).filter(|(p, q)| p != q).count();
        assert_eq!(differing, 0, "{what}: {differing} values of fluid `{name}` differ from eager walls");
    }
}

/// Eager on one rank against lazy on one, two and three in-process ranks, fluid bit for
/// bit after 300 steps; lazy makes fewer walls and its tiles grew during the run.
fn lazy_equals_eager(name: &str, overrides: &[(&str, &str)], splits: &[usize]) {
    let with = |walls: &str| {
        let mut o: Vec<(&str, &str)> = overrides.to_vec();
        o.push(("simulation.walls", walls));
        common::case_with(name, &o)
    };
    let (eager_summary, eager, dir) = run_steps(&with("\"eager\""), &format!("{name}-eager"), Some(300), 1);
    std::fs::remove_dir_all(dir).ok();
    assert_eq!(eager_summary.steps, 300);
    for &ranks in splits {
        let (s, lazy, dir) = run_steps(&with("\"lazy\""), &format!("{name}-lazy-{ranks}"), Some(300), ranks);
        std::fs::remove_dir_all(dir).ok();
        let what = format!("{name}: lazy walls on {ranks} rank(s)");
        assert_same_fluid(&eager, &lazy, &what);
        assert!(lazy.finite);
        let w = &s.walls;
        assert_eq!(w.mode, "lazy");
        assert!(
            w.peak < eager_summary.walls.peak,
            "{what}: {} wall particles, eager {}",
            w.peak,
            eager_summary.walls.peak
        );
        assert!(w.peak > w.at_start, "{what}: the walls grew with the water ({} → {})", w.at_start, w.peak);
        println!(
            "{what}: fluid bitwise identical to eager after 300 steps; {} → {} wall + dummy particles (eager {}), {} of {} tiles",
            w.at_start,
            w.peak,
            eager_summary.walls.peak,
            w.tiles_made.unwrap_or(0),
            w.tiles_total.unwrap_or(0)
        );
    }
}

#[test]
fn lazy_walls_give_the_eager_fluid_in_dam_break_3d() {
    lazy_equals_eager("dam_break_3d", &[("simulation.output_interval_s", "1.0")], &[1, 3]);
}

#[test]
fn lazy_walls_give_the_eager_fluid_in_dam_break_2d() {
    lazy_equals_eager("dam_break_2d", &[("simulation.output_interval_s", "1.0")], &[1, 2]);
}

#[test]
fn lazy_walls_give_the_eager_fluid_in_site_flood_3d() {
    // a reservoir half as deep: the same geometry and growth, half the particles
    let overrides = [("simulation.output_interval_s", "100.0"), ("fluid_block[0].max_m", "[160.0, 160.0, 8.0]")];
    lazy_equals_eager("site_flood_3d", &overrides, &[1, 2]);
}

/// A scene of `body` (its [site] and fluid blocks) with the common sections of a 3-D case.
fn site_scene(dir: &Path, name: &str, dx: f64, time_step: &str, end: f64, body: &str) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let text = format!(
        r#"[simulation]
dimension = 3
dx_m = {dx:?}
end_time_s = {end:?}
output_interval_s = {every:?}
initial_pressure = "zero"
walls = "lazy"

[fluid]
density_kg_m3 = 1000.0
viscosity_m2_s = 1.0e-6
gravity_m_s2 = 9.81
gravity_ramp_s = 0.0

[time_step]
{time_step}

{body}
"#,
        every = end / 8.0
    );
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Two rooms of a building (walls, partition and floor slab 0.15 m = 3 dx thick, no roof)
/// joined by a door in the partition below the water line, water 0.5 m deep in both.
const TWO_ROOMS: &str = r#"
[site]
min_m = [-0.5, -0.5, 0.0]
max_m = [1.8, 1.2, 1.2]

[[site.building]]
name = "two rooms"
footprint_m = [[0.0, 0.0], [1.3, 0.0], [1.3, 0.7], [0.0, 0.7]]
base_m = 0.0
height_m = 1.0
wall_thickness_m = 0.15
roof = false

[[site.building.partition]]
from_m = [0.625, 0.15]
to_m = [0.625, 0.55]

[[site.building.opening]]
partition = 0
offset_m = 0.1
width_m = 0.2
sill_m = 0.15
head_m = 0.45

[[fluid_block]]
min_m = [0.15, 0.15, 0.15]
max_m = [0.55, 0.55, 0.65]

[[fluid_block]]
min_m = [0.70, 0.15, 0.15]
max_m = [1.15, 0.55, 0.65]

[[fluid_block]]
min_m = [0.55, 0.25, 0.15]
max_m = [0.70, 0.45, 0.45]
"#;

/// Whether `x` is in one of the open boxes, allowing `slack` past their faces.
fn in_any(x: [f64; 3], boxes: &[([f64; 3], [f64; 3])], slack: f64) -> bool {
    boxes.iter().any(|(lo, hi)| (0..3).all(|k| x[k] >= lo[k] - slack && x[k] <= hi[k] + slack))
}

#[test]
fn still_water_in_a_building_with_two_rooms_holds_10_000_steps() {
    let dir = scratch("two-rooms");
    // Δt as hydrostatic_3d at dx = 0.05 (C = 0.028), gravity ramped in over 1 s
    let path = site_scene(&dir, "two_rooms", 0.05, "mode = \"fixed\"\ndt_s = 3.125e-4", 3.125, TWO_ROOMS);
    let text = std::fs::read_to_string(&path).unwrap().replace("gravity_ramp_s = 0.0", "gravity_ramp_s = 1.0");
    std::fs::write(&path, text).unwrap();
    let scene = Scene::load(&path).expect("scene");
    let out = dir.join("out");
    let opts = RunOptions { out: out.clone(), ..RunOptions::default() };
    let summary = run(&scene, &opts).expect("run").expect("summary");
    assert!(summary.steps >= 10_000, "{} steps", summary.steps);
    let open = [
        ([0.15, 0.15, 0.15], [0.55, 0.55, 1.0]),
        ([0.70, 0.15, 0.15], [1.15, 0.55, 1.0]),
        ([0.55, 0.25, 0.15], [0.70, 0.45, 0.45]),
    ];
    let files = snapshots(&out);
    let n0 = read_fluid(&files[0]).id.len();
    for f in &files {
        let fluid = read_fluid(f);
        assert_eq!(fluid.id.len(), n0, "{}: fluid conserved", f.display());
        assert!(fluid.finite, "{}: finite", f.display());
        let outside: Vec<&[f64; 3]> = fluid.pos.iter().filter(|x| !in_any(**x, &open, 0.5 * 0.05)).collect();
        assert!(
            outside.is_empty(),
            "{}: {} fluid centres in a wall, e.g. {:?}",
            f.display(),
            outside.len(),
            outside[0]
        );
    }
    // pressure against ρ0 g (H − z), H = 0.65 m, deeper than 3 dx, from the last snapshot
    let fluid = read_fluid(files.last().unwrap());
    let p: Vec<f64> = fluid.bits.iter().find(|(n, _)| n == "p").unwrap().1.iter().map(|b| f64::from_bits(*b)).collect();
    let (mut num, mut den) = (0.0, 0.0);
    for (x, p) in fluid.pos.iter().zip(&p) {
        let depth = 0.65 - x[2];
        if depth > 3.0 * 0.05 {
            let exact = 1000.0 * 9.81 * depth;
            num += (p - exact) * (p - exact);
            den += exact * exact;
        }
    }
    let l2 = (num / den).sqrt();
    println!("two rooms: {n0} fluid, {} steps, pressure L2 error {:.3} %", summary.steps, 100.0 * l2);
    assert!(l2 <= 0.02, "pressure L2 error {:.4} above 2 %", l2);
    assert_eq!(summary.containment.fluid_through_walls, 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// A water column beside a building of two rooms: the seaward room has a door, the
/// landward one no opening.
const SURGE: &str = r#"
[site]
min_m = [0.0, 0.0, 0.0]
max_m = [3.0, 1.0, 1.5]

[[site.building]]
name = "one door"
footprint_m = [[1.4, 0.1], [2.6, 0.1], [2.6, 0.9], [1.4, 0.9]]
base_m = 0.0
height_m = 0.8
wall_thickness_m = 0.15

[[site.building.partition]]
from_m = [1.975, 0.25]
to_m = [1.975, 0.75]

# the door of the seaward room, in the seaward wall (wall 3 runs from (1.4, 0.9) to (1.4, 0.1))
[[site.building.opening]]
wall = 3
offset_m = 0.25
width_m = 0.3
sill_m = 0.15
head_m = 0.5

[[fluid_block]]
min_m = [0.0, 0.0, 0.0]
max_m = [0.8, 1.0, 0.6]
"#;

#[test]
fn a_surge_floods_a_room_through_its_door_and_never_the_closed_room() {
    let dir = scratch("surge");
    let adaptive = "mode = \"adaptive\"\ncfl = 0.05\nmax_s = 1.0e-3";
    let path = site_scene(&dir, "surge", 0.05, adaptive, 1.6, SURGE);
    let scene = Scene::load(&path).expect("scene");
    let out = dir.join("out");
    let summary =
        run(&scene, &RunOptions { out: out.clone(), ..RunOptions::default() }).expect("run").expect("summary");
    let seaward = ([1.55, 0.25, 0.15], [1.90, 0.75, 0.65]);
    let landward = ([2.05, 0.25, 0.15], [2.45, 0.75, 0.65]);
    let count = |fluid: &Fluid, b: &([f64; 3], [f64; 3])| fluid.pos.iter().filter(|x| in_any(**x, &[*b], 0.0)).count();
    let files = snapshots(&out);
    let n0 = read_fluid(&files[0]).id.len();
    let mut most_seaward = 0;
    for f in &files {
        let fluid = read_fluid(f);
        assert_eq!(fluid.id.len(), n0, "{}: fluid conserved", f.display());
        assert!(fluid.finite);
        assert_eq!(count(&fluid, &landward), 0, "{}: water in the closed room", f.display());
        // past a wall's particle layer (dx/2 into the solid): in the building's walls, slab
        // or roof (its footprint below the roof top, outside the rooms and the doorway),
        // or below the site's floor
        let half = 0.025;
        let open = [seaward, landward, ([1.4, 0.35, 0.15], [1.55, 0.65, 0.5])];
        let in_wall = fluid
            .pos
            .iter()
            .filter(|x| {
                let in_building = in_any(**x, &[([1.4, 0.1, 0.0], [2.6, 0.9, 0.8])], -half);
                x[2] < -half || (in_building && !in_any(**x, &open, half))
            })
            .count();
        assert_eq!(in_wall, 0, "{}: fluid centres in a wall", f.display());
        most_seaward = most_seaward.max(count(&fluid, &seaward));
    }
    println!(
        "surge: {n0} fluid, {} steps, up to {most_seaward} in the room with a door, none in the closed room; {} of {} tiles made",
        summary.steps,
        summary.walls.tiles_made.unwrap_or(0),
        summary.walls.tiles_total.unwrap_or(0)
    );
    assert!(most_seaward > 50, "the surge entered the room through its door ({most_seaward} particles)");
    assert_eq!(summary.containment.fluid_through_walls, 0);
    std::fs::remove_dir_all(&dir).ok();
}

/// `eisph run` on a bad site: exit 2, the message, and no output folder.
fn refused(dir: &Path, scene: &Path, want: &[&str]) {
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_eisph"))
        .args(["run", scene.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"])
        .output()
        .expect("eisph runs");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{}: {err}", scene.display());
    for w in want {
        assert!(err.contains(w), "`{w}` missing from: {err}");
    }
    assert!(!out.exists(), "a refused scene writes nothing");
    println!("{}: {}", scene.file_name().unwrap().to_string_lossy(), err.trim());
}

#[test]
fn bad_geometry_is_refused_with_its_key_and_line() {
    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let fixed = "mode = \"fixed\"\ndt_s = 1.0e-3";
    // an STL cube missing its top face
    let cube = "solid open\n".to_string()
        + &[
            [[0, 0, 0], [0, 1, 0], [1, 1, 0]],
            [[0, 0, 0], [1, 1, 0], [1, 0, 0]],
            [[0, 0, 0], [1, 0, 0], [1, 0, 1]],
            [[0, 0, 0], [1, 0, 1], [0, 0, 1]],
            [[0, 1, 0], [0, 1, 1], [1, 1, 1]],
            [[0, 1, 0], [1, 1, 1], [1, 1, 0]],
            [[0, 0, 0], [0, 0, 1], [0, 1, 1]],
            [[0, 0, 0], [0, 1, 1], [0, 1, 0]],
            [[1, 0, 0], [1, 1, 0], [1, 1, 1]],
            [[1, 0, 0], [1, 1, 1], [1, 0, 1]],
        ]
        .iter()
        .map(|t| {
            let v: Vec<String> = t.iter().map(|p| format!("vertex {} {} {}", p[0], p[1], p[2])).collect();
            format!("facet normal 0 0 0\nouter loop\n{}\nendloop\nendfacet\n", v.join("\n"))
        })
        .collect::<String>()
        + "endsolid open\n";
    std::fs::write(dir.join("open.stl"), cube).unwrap();
    let water = "[[fluid_block]]\nmin_m = [2.0, 2.0, 0.0]\nmax_m = [3.0, 3.0, 0.5]\n";
    let site = "[site]\nmin_m = [0.0, 0.0, 0.0]\nmax_m = [4.0, 4.0, 2.0]\n";
    let mesh = site_scene(
        &dir,
        "open_mesh",
        0.1,
        fixed,
        0.01,
        &format!("{site}\n[[site.mesh]]\nfile = \"open.stl\"\n\n{water}"),
    );
    refused(&dir, &mesh, &["site.mesh[0].file", "open.stl", "not closed", "open_mesh.toml:"]);

    // a terrain grid with a NODATA cell under the site
    let mut asc = "ncols 5\nnrows 5\nxllcorner -0.5\nyllcorner -0.5\ncellsize 1.0\nNODATA_value -9999\n".to_string();
    for r in 0..5 {
        let row: Vec<&str> = (0..5).map(|c| if (r, c) == (1, 3) { "-9999" } else { "0.2" }).collect();
        asc += &(row.join(" ") + "\n");
    }
    std::fs::write(dir.join("hole.asc"), asc).unwrap();
    let terrain =
        site_scene(&dir, "nodata", 0.1, fixed, 0.01, &format!("{site}terrain = {{ file = \"hole.asc\" }}\n\n{water}"));
    refused(&dir, &terrain, &["site.terrain.file", "hole.asc", "NODATA", "line 8"]);

    // a door wider than its wall
    let building = r#"
[[site.building]]
footprint_m = [[0.5, 0.5], [1.7, 0.5], [1.7, 1.7], [0.5, 1.7]]
base_m = 0.0
height_m = 1.0
wall_thickness_m = 0.3

[[site.building.opening]]
wall = 0
offset_m = 0.3
width_m = 2.0
sill_m = 0.3
head_m = 0.8
"#;
    let door = site_scene(&dir, "wide_door", 0.1, fixed, 0.01, &format!("{site}{building}\n{water}"));
    refused(&dir, &door, &["site.building[0].opening[0]", "wall 0 has only 0.6 m clear", "wide_door.toml:29:"]);

    // walls thinner than the kernel support needs (3 × 0.1 m)
    let thin =
        building.replace("wall_thickness_m = 0.3", "wall_thickness_m = 0.2").replace("width_m = 2.0", "width_m = 0.3");
    let thin = site_scene(&dir, "thin_wall", 0.1, fixed, 0.01, &format!("{site}{thin}\n{water}"));
    refused(&dir, &thin, &["site.building[0].wall_thickness_m", "thinner than the 0.3 m", "thin_wall.toml:27:"]);

    // water starting inside a building's wall
    let wet = building.replace("width_m = 2.0", "width_m = 0.3");
    let inside = "[[fluid_block]]\nmin_m = [0.4, 0.4, 0.3]\nmax_m = [1.0, 1.0, 0.6]\n";
    let wall = site_scene(&dir, "water_in_wall", 0.1, fixed, 0.01, &format!("{site}{wet}\n{inside}"));
    refused(&dir, &wall, &["fluid_block[0]", "inside building (site.building[0])", "water_in_wall.toml:"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// `eisph check` counts a site without building it: lazy walls at the start against every
/// tile, and site_flood_3d at the seed paper's 0.3 m (tens of millions of particles).
#[test]
fn check_counts_the_site_at_full_resolution_without_building_it() {
    let check = |extra: &[&str]| -> String {
        let o = Command::new(env!("CARGO_BIN_EXE_eisph"))
            .args(["check", "cases/site_flood_3d.toml"])
            .args(extra)
            .current_dir(common::root())
            .output()
            .expect("eisph runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    // "walls        lazy: A wall + dummy particles in … tiles at the start (…); B if every tile were made"
    let lazy = |text: &str| -> (usize, usize) {
        let line = text.lines().find(|l| l.starts_with("walls")).expect("a walls line");
        let words: Vec<&str> = line.split_whitespace().collect();
        let at_start = words[2].parse().expect("count at the start");
        let every = words[words.iter().position(|w| *w == "if").expect("if every tile") - 1].parse().expect("count");
        (at_start, every)
    };
    let coarse = check(&[]);
    let (start, every) = lazy(&coarse);
    assert!(start > 0 && 3 * start < every + every / 10, "{coarse}");
    let fine = check(&["--dx", "0.3"]);
    let total: usize = fine
        .lines()
        .find(|l| l.starts_with("particles"))
        .and_then(|l| l.split(", ").last())
        .and_then(|w| w.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .expect("a total");
    let (start, every) = lazy(&fine);
    println!("site_flood_3d at 0.3 m: {total} particles at the start, walls {start} of {every}");
    assert!(total > 15_000_000, "{fine}");
    assert!(10 * start < 3 * every, "lazy walls at the start {start} of {every}: {fine}");
}
