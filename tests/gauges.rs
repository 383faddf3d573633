//! Every kind of gauge on still water (a 2-D tank 0.6 m wide, 0.4 m deep, dx = 0.02 m,
//! started hydrostatic and run for 0.3 s), each checked against what still water has:
//!
//! - water level 0.4 m within dx; a dry one reads its `bed_m`, or the domain's bottom;
//! - flow depth 0.4 m over the bed within dx, and 0.3 m under a ceiling at 0.3 m;
//! - the sensor-face pressure at z = 0.1 m on the left wall ρ g (H − z) within 3 %;
//! - velocity below 0.05 m/s;
//! - the force on the right wall ρ g H²/2 per metre within 3 %, pointing +x, and on the
//!   left wall the opposite;
//! - run-up the top fluid centre, H − dx/2, and the shoreline x = 0.6 − dx/2;
//! - inundation 0.6 m² (six 0.1 m cells wetted 0.4 m deep), and its map read back by
//!   eisph_geometry's terrain parser;
//! - gauges.csv is the same byte for byte on one and on two ranks.

use eisph::run::{RunOptions, run};
use eisph::scene::Scene;
use eisph_geometry::terrain::Terrain;
use std::path::{Path, PathBuf};

const H: f64 = 0.4;
const DX: f64 = 0.02;
const RHO_G: f64 = 1000.0 * 9.81;

const SCENE: &str = r#"
[simulation]
dimension = 2
dx_m = 0.02
h_over_dx = 1.4
kernel = "wendland_c2"
end_time_s = 0.3
output_interval_s = 0.3
gauge_interval_s = 0.05
snapshots = false

[fluid]
density_kg_m3 = 1000.0
viscosity_m2_s = 1.0e-6
gravity_m_s2 = 9.81

[pressure]
solver = "eisph"
alpha = 2.0e-5
beta = 0.95
sweeps = 1

[time_step]
mode = "fixed"
dt_s = 2.5e-4

[[fluid_block]]
min_m = [0.0, 0.0]
max_m = [0.6, 0.4]

[[wall]]
type = "tank"
min_m = [0.0, 0.0]
max_m = [0.6, 0.5]

[[gauge]]
type = "water_level"
name = "level"
position_m = [0.3]

[[gauge]]
type = "water_level"
name = "dry_bed"
position_m = [0.9]
bed_m = 0.25

[[gauge]]
type = "water_level"
name = "dry"
position_m = [0.9]

[[gauge]]
type = "flow_depth"
name = "depth"
position_m = [0.3]
bed_m = 0.0

[[gauge]]
type = "flow_depth"
name = "room"
position_m = [0.3]
bed_m = 0.0
max_height_m = 0.3

[[gauge]]
type = "pressure"
name = "sensor"
position_m = [0.0, 0.1]
sensor_diameter_m = 0.04
normal = [1.0, 0.0]

[[gauge]]
type = "velocity"
name = "u"
position_m = [0.3, 0.2]

[[gauge]]
type = "force"
name = "right"
min_m = [0.59, 0.0]
max_m = [0.7, 0.6]

[[gauge]]
type = "force"
name = "left"
min_m = [-0.1, 0.0]
max_m = [0.01, 0.6]

[[gauge]]
type = "runup"
name = "runup"
min_m = [0.0]
max_m = [0.6]
shoreline = true

[[gauge]]
type = "inundation"
name = "flood"
min_m = [0.0]
max_m = [0.6]
cell_m = 0.1
"#;

fn run_in(tag: &str, ranks: usize) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("eisph-gauges-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("out");
    let scene = Scene::parse(SCENE, &dir.join("still.toml")).unwrap_or_else(|e| panic!("{e}"));
    let opts = RunOptions { out: dir.clone(), ranks: Some(ranks), threads: Some(1), ..RunOptions::default() };
    run(&scene, &opts).expect("run");
    dir
}

/// The last row of gauges.csv, by column name.
fn last_row(dir: &Path) -> Vec<(String, f64)> {
    let csv = std::fs::read_to_string(dir.join("gauges.csv")).expect("gauges.csv");
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().expect("header").split(',').map(String::from).collect();
    let last: Vec<f64> = lines.last().expect("rows").split(',').map(|v| v.parse().expect("number")).collect();
    header.into_iter().zip(last).collect()
}

#[test]
fn still_water_gauges_read_hydrostatics_on_any_decomposition() {
    let one = run_in("one", 1);
    let two = run_in("two", 2);
    let row = last_row(&one);
    let get = |name: &str| row.iter().find(|(c, _)| c == name).unwrap_or_else(|| panic!("no {name} in {row:?}")).1;
    for (c, v) in &row {
        println!("{c} = {v}");
    }
    assert!((get("time_s") - 0.3).abs() < 1e-9);
    assert!((get("level_m") - H).abs() < DX, "surface");
    assert_eq!(get("dry_bed_m"), 0.25, "a dry water level reads its bed");
    assert!(get("dry_m").is_finite() && get("dry_m") <= 0.0, "without a bed: the domain's bottom");
    assert!((get("depth_m") - H).abs() < DX, "flow depth");
    assert!((get("room_m") - 0.3).abs() < DX, "water above the ceiling does not count");
    let p = RHO_G * (H - 0.1);
    assert!((get("sensor_Pa") / p - 1.0).abs() < 0.03, "sensor {} against {p}", get("sensor_Pa"));
    assert!(get("u_u_m_s").hypot(get("u_w_m_s")) < 0.05, "still water moves");
    let f = 0.5 * RHO_G * H * H;
    assert!((get("right_Fx_N_m") / f - 1.0).abs() < 0.03, "right wall {} against {f}", get("right_Fx_N_m"));
    assert!((get("left_Fx_N_m") / -f - 1.0).abs() < 0.03, "left wall {} against {}", get("left_Fx_N_m"), -f);
    assert!((get("runup_m") - (H - 0.5 * DX)).abs() < 0.5 * DX, "run-up");
    assert!((get("runup_shoreline_m") - (0.6 - 0.5 * DX)).abs() < 0.5 * DX, "shoreline");
    assert!((get("flood_area_m2") - 0.6).abs() < 1e-9, "inundated length × 1 m");
    let map = Terrain::load(&one.join("inundation_flood.asc")).expect("the map parses");
    assert_eq!((map.ncols(), map.nrows(), map.cellsize()), (6, 2, 0.1));
    for x in [0.05, 0.25, 0.55] {
        let d = map.height(x, 0.1).expect("inside the map");
        assert!((d - H).abs() < DX, "largest depth {d} at x = {x}");
    }
    assert!(one.join("inundation_flood.png").is_file() && one.join("plots/right.png").is_file());
    let csv = |d: &Path| std::fs::read(d.join("gauges.csv")).expect("csv");
    assert!(csv(&one) == csv(&two), "gauges.csv differs between one and two ranks");
    let _ = std::fs::remove_dir_all(&one);
    let _ = std::fs::remove_dir_all(&two);
}

/// A dam break against the left wall of the still-water tank (the column 0.2 m wide, its
/// surge on the right wall by the end), with a sensor and a force gauge each read as the
/// interval's mean (`sampling = "mean"`) and at the row's time (the default).
fn surge_scene(gauge_interval_s: f64) -> String {
    let gauges = r#"
[[gauge]]
type = "pressure"
name = "mean"
position_m = [0.6, 0.02]
sensor_diameter_m = 0.02
normal = [-1.0, 0.0]
sampling = "mean"

[[gauge]]
type = "pressure"
name = "now"
position_m = [0.6, 0.02]
sensor_diameter_m = 0.02
normal = [-1.0, 0.0]

[[gauge]]
type = "force"
name = "wall"
min_m = [0.59, 0.0]
max_m = [0.7, 0.6]
sampling = "mean"

[[gauge]]
type = "force"
name = "wall_now"
min_m = [0.59, 0.0]
max_m = [0.7, 0.6]
"#;
    let head = &SCENE[..SCENE.find("[[gauge]]").expect("gauges")];
    head.replace("end_time_s = 0.3", "end_time_s = 0.4")
        .replace("gauge_interval_s = 0.05", &format!("gauge_interval_s = {gauge_interval_s:e}"))
        .replace("max_m = [0.6, 0.4]", "max_m = [0.2, 0.4]")
        .replace("[simulation]\n", "[simulation]\ninitial_pressure = \"zero\"\n")
        + gauges
}

fn rows(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let csv = std::fs::read_to_string(dir.join("gauges.csv")).expect("gauges.csv");
    let mut lines = csv.lines();
    let header = lines.next().expect("header").split(',').map(String::from).collect();
    (header, lines.map(|l| l.split(',').map(|v| v.parse().expect("number")).collect()).collect())
}

fn run_text(tag: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("eisph-gauges-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("out");
    let scene = Scene::parse(text, &dir.join("surge.toml")).unwrap_or_else(|e| panic!("{e}"));
    run(&scene, &RunOptions { out: dir.clone(), ranks: Some(1), threads: Some(1), ..RunOptions::default() })
        .expect("run");
    dir
}

#[test]
fn interval_mean_gauges_hold_the_mean_of_the_steps_of_a_window_centred_on_the_row() {
    const DT: f64 = 2.5e-4;
    // rows every 20 steps (81 to 0.4 s, the first at the start), and (the same run) a row
    // after every step
    let (header, sparse) = rows(&run_text("sparse", &surge_scene(20.0 * DT)));
    let (every_header, every) = rows(&run_text("every", &surge_scene(0.1 * DT)));
    assert_eq!(header, every_header);
    let col = |name: &str| header.iter().position(|c| c == name).unwrap_or_else(|| panic!("no {name}"));
    let pairs = [(col("mean_Pa"), col("now_Pa")), (col("wall_Fx_N_m"), col("wall_now_Fx_N_m"))];
    assert!(every.len() > 1600 && sparse.len() == 81, "{} and {} rows", every.len(), sparse.len());
    for row in &every {
        for (mean, now) in pairs {
            assert_eq!(row[mean], row[now], "over one step the mean is the step's value, at t = {}", row[0]);
        }
    }
    // row k (at step 20 k) holds the steps 20 k − 9 … 20 k + 10, those that end in
    // ((k − ½) Δ, (k + ½) Δ]; the first row steps 1 … 10, the last its first half
    let step_of = |t: f64| (t / DT).round() as i64;
    let last = step_of(every.last().unwrap()[0]);
    let (mut largest_gap, mut largest) = (0.0f64, 0.0f64);
    for row in &sparse {
        let at = step_of(row[0]);
        let window = (at - 9).max(1)..=(at + 10).min(last);
        let steps: Vec<&Vec<f64>> = every.iter().filter(|r| window.contains(&step_of(r[0]))).collect();
        assert_eq!(steps.len() as i64, window.end() - window.start() + 1, "the steps around t = {}", row[0]);
        let now_row = every.iter().find(|r| step_of(r[0]) == at);
        for (mean, now) in pairs {
            let expected = steps.iter().map(|r| DT * r[now]).sum::<f64>() / (steps.len() as f64 * DT);
            let scale = steps.iter().map(|r| r[now].abs()).fold(1.0, f64::max);
            assert!(
                (row[mean] - expected).abs() <= 1e-8 * scale,
                "{}: {} at t = {}, the steps' mean {expected}",
                header[mean],
                row[mean],
                row[0]
            );
            if let Some(r) = now_row {
                assert_eq!(row[now], r[now], "the instant reading is the row's step's value");
            }
            largest_gap = largest_gap.max((row[mean] - row[now]).abs() / scale);
            largest = largest.max(scale);
        }
    }
    println!("largest reading {largest}, largest mean − instant {largest_gap} of it");
    assert!(largest > 100.0, "the surge loads the wall ({largest})");
    assert!(largest_gap > 0.05, "somewhere the mean and the instant value part ({largest_gap} of the values)");
}
