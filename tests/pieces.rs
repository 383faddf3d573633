//! Per-rank snapshots: a 3-rank in-process run of a coarse `dam_break_2d` writes one HDF5
//! piece per rank and snapshot, and an XDMF index that ParaView's readers take as one
//! dataset per time (Temporal > Spatial > Uniform per piece). Checked here: the index's
//! structure, read with a small XML reader, with every DataItem naming an existing
//! `file:/dataset` of the dimensions and number type it declares; every piece read back
//! by h5py through the index (as ParaView would find them) and by hdf5-pure; the pieces
//! of each step partition the particles (no id twice, none missing), and merged by id
//! they equal a 1-rank run's snapshot bit for bit, datasets and root attributes alike.
//!
//! The h5py read-back runs the interpreter named by `EISPH_PYTHON`, else
//! `target/pyenv/bin/python` (what `scripts/test` installs), else `python3`.

mod common;

use eisph::run::{RunOptions, run};
use eisph::scene::Scene;
use hdf5_pure::DType;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A coarse dam break (a few hundred fluid particles) for `STEPS` steps, several
/// snapshots on the way.
const STEPS: u64 = 40;

fn scene() -> Scene {
    common::case_with("dam_break_2d", &[("simulation.dx_m", "0.01"), ("simulation.output_interval_s", "0.01")])
}

/// Runs `scene` on `ranks` in-process ranks into a fresh folder; the particles of the run.
fn run_on(scene: &Scene, ranks: usize) -> (PathBuf, usize) {
    let out = std::env::temp_dir().join(format!("eisph-pieces-{}-{ranks}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let opts = RunOptions {
        out: out.clone(),
        max_steps: Some(STEPS),
        ranks: Some(ranks),
        threads: Some(1),
        ..RunOptions::default()
    };
    let summary = run(scene, &opts).expect("run").expect("rank 0's summary");
    assert_eq!(summary.parallel.ranks, ranks);
    (out, summary.particles.total)
}

/// An XML element: name, attributes, children and text, enough for an XDMF index.
#[derive(Debug, Default)]
struct Element {
    name: String,
    attrs: Vec<(String, String)>,
    children: Vec<Element>,
    text: String,
}

impl Element {
    fn attr(&self, key: &str) -> &str {
        self.attrs.iter().find(|(k, _)| k == key).map_or("", |(_, v)| v.as_str())
    }

    fn child(&self, name: &str) -> &Element {
        self.children.iter().find(|c| c.name == name).unwrap_or_else(|| panic!("<{}> without <{name}>", self.name))
    }

    fn all(&self, name: &str) -> Vec<&Element> {
        self.children.iter().filter(|c| c.name == name).collect()
    }
}

/// Parses the elements of `xml` (declaration skipped; no comments, CDATA or entities,
/// which the index does not use): every element closed by its own name.
fn parse_xml(xml: &str) -> Element {
    let mut stack = vec![Element::default()];
    let mut rest = xml.trim_start();
    if rest.starts_with("<?") {
        rest = &rest[rest.find("?>").expect("declaration closed") + 2..];
    }
    while let Some(open) = rest.find('<') {
        let text = rest[..open].trim();
        if !text.is_empty() {
            stack.last_mut().unwrap().text.push_str(text);
        }
        let close = rest[open..].find('>').expect("tag closed") + open;
        let tag = &rest[open + 1..close];
        rest = &rest[close + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            let done = stack.pop().expect("an open element");
            assert_eq!(done.name, name.trim(), "</{name}> closes <{}>", done.name);
            stack.last_mut().expect("a parent").children.push(done);
            continue;
        }
        let empty = tag.ends_with('/');
        let tag = tag.trim_end_matches('/');
        let (name, mut attrs_text) = tag.split_once(char::is_whitespace).unwrap_or((tag, ""));
        let mut e = Element { name: name.to_string(), ..Element::default() };
        while let Some(eq) = attrs_text.find("=\"") {
            let key = attrs_text[..eq].trim().to_string();
            let end = attrs_text[eq + 2..].find('"').expect("attribute closed") + eq + 2;
            e.attrs.push((key, attrs_text[eq + 2..end].to_string()));
            attrs_text = &attrs_text[end + 1..];
        }
        if empty {
            stack.last_mut().unwrap().children.push(e);
        } else {
            stack.push(e);
        }
    }
    assert_eq!(stack.len(), 1, "every element closed");
    stack.pop().unwrap().children.pop().expect("a root element")
}

/// Checks a DataItem against the dataset it names in a piece under `out`: the file
/// exists, the dataset has the item's dimensions, its type the item's number type.
fn check_item(out: &Path, item: &Element, len: usize) -> (PathBuf, String) {
    assert_eq!(item.attr("Format"), "HDF");
    let (file, dataset) = item.text.split_once(":/").unwrap_or_else(|| panic!("DataItem {}", item.text));
    let path = out.join(file);
    assert!(path.is_file(), "{} names a missing file", item.text);
    let f = hdf5_pure::File::open(&path).unwrap();
    let d = f.dataset(dataset).unwrap_or_else(|e| panic!("{}: {e}", item.text));
    let dims: Vec<u64> = item.attr("Dimensions").split_whitespace().map(|v| v.parse().unwrap()).collect();
    assert_eq!(d.shape().unwrap(), dims, "{}: dimensions", item.text);
    assert_eq!(dims[0], len as u64, "{}: as many values as the topology's elements", item.text);
    let want = match (item.attr("NumberType"), item.attr("Precision")) {
        ("Float", "8") => DType::F64,
        // u64 ids are declared Int 8 (see src/output/xdmf.rs)
        ("Int", "8") => DType::U64,
        ("UInt", "4") => DType::U32,
        ("UChar", "1") => DType::U8,
        other => panic!("{}: number type {other:?}", item.text),
    };
    assert_eq!(d.dtype().unwrap(), want, "{}: number type", item.text);
    (path, dataset.to_string())
}

/// Checks the index of a `ranks`-rank 2-D run in `out`: per step a Spatial collection
/// with its time, holding one Uniform Polyvertex grid per piece on disk; returns, per
/// step, the pieces' (rank, particles).
fn check_index(out: &Path, ranks: usize) -> Vec<Vec<(usize, usize)>> {
    let xdmf = parse_xml(&std::fs::read_to_string(out.join("eisph.xdmf")).unwrap());
    assert_eq!((xdmf.name.as_str(), xdmf.attr("Version")), ("Xdmf", "3.0"));
    let series = xdmf.child("Domain").child("Grid");
    assert_eq!((series.attr("GridType"), series.attr("CollectionType")), ("Collection", "Temporal"));
    let steps = series.all("Grid");
    assert_eq!(steps.len(), common::snapshots(out).len(), "one time per snapshot folder");
    let mut times = Vec::new();
    let mut all = Vec::new();
    for step in steps {
        assert_eq!((step.attr("GridType"), step.attr("CollectionType")), ("Collection", "Spatial"));
        let time: f64 = step.child("Time").attr("Value").parse().unwrap();
        times.push(time);
        let folder = out.join("snapshots").join(format!("eisph_{}", step.attr("Name").trim_start_matches("step_")));
        let on_disk = common::pieces(&folder);
        let grids = step.all("Grid");
        assert_eq!(grids.len(), on_disk.len(), "{}: a grid per piece file", step.attr("Name"));
        let mut pieces = Vec::new();
        for g in grids {
            assert_eq!(g.attr("GridType"), "Uniform");
            let rank: usize = g.attr("Name").rsplit('_').next().unwrap().parse().unwrap();
            assert!(rank < ranks, "{}", g.attr("Name"));
            let topology = g.child("Topology");
            assert_eq!((topology.attr("TopologyType"), topology.attr("NodesPerElement")), ("Polyvertex", "1"));
            let len: usize = topology.attr("NumberOfElements").parse().unwrap();
            assert!(len > 0, "a piece holds particles");
            let (file, _) = check_item(out, topology.child("DataItem"), len);
            assert_eq!(file, folder.join(format!("rank-{rank:05}.h5")), "the piece of rank {rank}");
            let geometry = g.child("Geometry");
            assert_eq!(geometry.attr("GeometryType"), "XY");
            let (_, pos) = check_item(out, geometry.child("DataItem"), len);
            assert_eq!(pos, "pos");
            let mut names: Vec<String> = g
                .all("Attribute")
                .iter()
                .map(|a| {
                    assert_eq!(a.attr("Center"), "Node");
                    let (f, name) = check_item(out, a.child("DataItem"), len);
                    assert_eq!(f, file, "one piece's attributes from its own file");
                    assert_eq!(a.attr("Name"), name);
                    name
                })
                .collect();
            names.push(pos);
            names.sort();
            let mut fields: Vec<String> =
                eisph_physics::Particles::<2>::FIELD_NAMES.iter().map(|s| s.to_string()).collect();
            fields.sort();
            assert_eq!(names, fields, "every field of the piece, once");
            pieces.push((rank, len));
        }
        all.push(pieces);
    }
    assert!(times.windows(2).all(|w| w[0] < w[1]), "times increase: {times:?}");
    all
}

/// Reads every step of the index `argv[1]` through its DataItems with h5py, each piece's
/// datasets merged and sorted by id; prints per step the time, the piece files and every
/// dataset's values (floats as their IEEE bit patterns, so the comparison is exact).
const READ_BACK: &str = r#"
import json, os, sys
import xml.etree.ElementTree as ET
import h5py, numpy as np

index = sys.argv[1]
base = os.path.dirname(index)
steps = []
for step in ET.parse(index).getroot().find("Domain").find("Grid").findall("Grid"):
    merged, files = {}, []
    for piece in step.findall("Grid"):
        items = [piece.find("Geometry").find("DataItem")] + [a.find("DataItem") for a in piece.findall("Attribute")]
        for item in items:
            name, path = item.text.strip().split(":")
            with h5py.File(os.path.join(base, name), "r") as f:
                merged.setdefault(path.lstrip("/"), []).append(f[path][()])
        files.append(name)
    ids = np.concatenate(merged["id"])
    order = np.argsort(ids, kind="stable")
    out = {}
    for k, parts in merged.items():
        a = np.concatenate(parts)[order]
        if a.dtype.kind == "f":
            a = a.astype("<f8").view("<u8")
        out[k] = [int(v) for v in a.ravel()]
    steps.append({"time": float(step.find("Time").get("Value")), "files": files, "datasets": out})
print(json.dumps(steps))
"#;

fn python() -> String {
    if let Ok(p) = std::env::var("EISPH_PYTHON") {
        return p;
    }
    let venv = common::root().join("target/pyenv/bin/python");
    if venv.exists() { venv.to_string_lossy().into_owned() } else { "python3".into() }
}

/// Every step of the run in `out` as h5py reads it through the index.
fn read_with_h5py(out: &Path) -> Value {
    let python = python();
    let help = "set EISPH_PYTHON to an interpreter with h5py and numpy \
                (python3 -m venv target/pyenv && target/pyenv/bin/pip install h5py numpy)";
    let o = Command::new(&python)
        .args(["-c", READ_BACK])
        .arg(out.join("eisph.xdmf"))
        .output()
        .unwrap_or_else(|e| panic!("cannot run the Python interpreter `{python}` ({e}): {help}"));
    let stderr = String::from_utf8_lossy(&o.stderr);
    if stderr.contains("ModuleNotFoundError") {
        panic!("`{python}` lacks h5py or numpy ({}): {help}", stderr.trim());
    }
    assert!(o.status.success(), "h5py read-back with `{python}` failed:\n{stderr}");
    serde_json::from_slice(&o.stdout).expect("read-back prints JSON")
}

#[test]
fn three_rank_pieces_open_as_one_dataset_and_merge_to_the_one_rank_snapshot() {
    let scene = scene();
    let (one, total) = run_on(&scene, 1);
    let (three, total_three) = run_on(&scene, 3);
    assert_eq!(total, total_three);

    let one_pieces = check_index(&one, 1);
    assert!(one_pieces.iter().all(|p| p.len() == 1), "a 1-rank run writes one piece a step");
    let pieces = check_index(&three, 3);
    println!("(rank, particles) of each step's pieces: {pieces:?}");
    assert!(pieces.len() >= 3, "{} snapshots", pieces.len());
    assert!(pieces.iter().any(|p| p.len() == 3), "some step has a piece on every rank: {pieces:?}");

    let (steps_one, steps_three) = (common::snapshots(&one), common::snapshots(&three));
    let names = |v: &[PathBuf]| v.iter().map(|p| p.file_name().unwrap().to_owned()).collect::<Vec<_>>();
    assert_eq!(names(&steps_one), names(&steps_three), "the same steps");
    for (k, (a, b)) in steps_one.iter().zip(&steps_three).enumerate() {
        let (s1, s3) = (common::read_snapshot(a), common::read_snapshot(b));
        let what = b.display();
        assert_eq!(s3.pieces.len(), pieces[k].len(), "{what}: the pieces the index lists");
        // read_snapshot fails on an id in two pieces; none missing:
        assert_eq!(s3.len(), total, "{what}: every particle in one piece");
        assert_eq!(s1.id, s3.id, "{what}: the same particles");
        assert_eq!(s1.attrs, s3.attrs, "{what}: time, step, dx, h");
        assert_eq!(s1.fields.len(), eisph_physics::Particles::<2>::FIELD_NAMES.len() - 1);
        for ((name, per, x), (name3, per3, y)) in s1.fields.iter().zip(&s3.fields) {
            assert_eq!((name, per), (name3, per3));
            let differing = x.iter().zip(y).filter(|(a, b)| a != b).count();
            assert_eq!(differing, 0, "{what}: {differing} values of `{name}` differ from the 1-rank run's");
        }
    }

    let h5py = read_with_h5py(&three);
    let h5py = h5py.as_array().expect("steps");
    assert_eq!(h5py.len(), steps_three.len(), "h5py finds every step through the index");
    for (step, path) in h5py.iter().zip(&steps_one) {
        let s1 = common::read_snapshot(path);
        let what = path.display();
        assert_eq!(step["time"].as_f64().unwrap().to_bits(), s1.attr_f64("time").to_bits(), "{what}");
        let files = step["files"].as_array().unwrap();
        assert_eq!(files.len(), common::pieces(&three.join("snapshots").join(path.file_name().unwrap())).len());
        let d = &step["datasets"];
        assert_eq!(d["id"], serde_json::json!(s1.id), "{what}: h5py's merged ids");
        for (name, _, bits) in &s1.fields {
            assert_eq!(d[name], serde_json::json!(bits), "{what}: h5py's merged `{name}`");
        }
        assert_eq!(d.as_object().unwrap().len(), s1.fields.len() + 1, "{what}: every dataset through the index");
    }
    std::fs::remove_dir_all(&one).ok();
    std::fs::remove_dir_all(&three).ok();
}

#[test]
fn xml_reader_sees_structure_and_refuses_misnested_tags() {
    let e = parse_xml(r#"<?xml version="1.0" ?><A x="1"><B y="2"/><C>text</C></A>"#);
    assert_eq!((e.name.as_str(), e.attr("x")), ("A", "1"));
    assert_eq!(e.child("B").attr("y"), "2");
    assert_eq!(e.child("C").text, "text");
    assert!(std::panic::catch_unwind(|| parse_xml("<A><B></A></B>")).is_err());
}
