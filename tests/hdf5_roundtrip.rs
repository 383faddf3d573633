//! Snapshots written from a hand-made `Particles` read back exactly by h5py (the HDF5 C
//! library) and by hdf5-pure, and the XDMF index references exactly what the files hold.
//!
//! The h5py check runs the interpreter named by `EISPH_PYTHON` (default `python3`); it
//! fails, saying how to get one, when that interpreter or h5py is missing: there is no
//! switch to skip it (`scripts/test`, which CI runs, installs h5py into a venv and sets
//! `EISPH_PYTHON`).

use eisph::output::SnapshotWriter;
use eisph_physics::{Kind, Particle, Particles, Vector};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// Prints, as JSON, every root attribute and dataset of the file `argv[1]` with its dtype,
/// shape and values (floats as their IEEE bit patterns, so the comparison is exact), and
/// checks each DataItem of the index `argv[2]` against the dataset it names.
const READ_BACK: &str = r#"
import json, sys
import xml.etree.ElementTree as ET
import h5py, numpy as np

def enc(v):
    a = np.asarray(v)
    dtype = str(a.dtype)
    if a.dtype.kind == "f":
        a = a.astype("<f8").view("<u8")
    return {"dtype": dtype, "shape": list(a.shape), "values": a.ravel().tolist()}

# What each XDMF type may stand for: u64 ids are declared Int 8 (see src/output/xdmf.rs).
xdmf_types = {
    ("Float", "8"): ["float64"],
    ("Int", "8"): ["int64", "uint64"],
    ("UInt", "4"): ["uint32"],
    ("UChar", "1"): ["uint8"],
}
out = {"attrs": {}, "datasets": {}, "vertices": None, "index_problems": []}
with h5py.File(sys.argv[1], "r") as f:
    out["attrs"] = {k: enc(v) for k, v in f.attrs.items()}
    out["datasets"] = {k: enc(v[()]) for k, v in f.items() if isinstance(v, h5py.Dataset)}
    out["vertices"] = enc(f["xdmf/vertices"][()])
index = ET.parse(sys.argv[2]).getroot()
base = sys.argv[2].rsplit("/", 1)[0]
out["data_items"] = len(list(index.iter("DataItem")))
for item in index.iter("DataItem"):
    name, path = item.text.strip().split(":")
    with h5py.File(base + "/" + name, "r") as f:
        d = f[path]
        dims = [int(x) for x in item.get("Dimensions").split()]
        typ = (item.get("NumberType"), item.get("Precision"))
        if dims != list(d.shape) or str(d.dtype) not in xdmf_types.get(typ, []):
            out["index_problems"].append([item.text, dims, list(d.shape), typ, str(d.dtype)])
print(json.dumps(out))
"#;

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("eisph-hdf5-roundtrip-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn particles<const D: usize>() -> Particles<D> {
    let mut ps = Particles::default();
    // Values that a lossy path would change: non-terminating binaries, tiny, huge, −0.
    let odd = [0.1, 1.0 / 3.0, -2.5e-7, 1e300, -0.0];
    for i in 0..7u64 {
        let c = |k: usize| odd[(i as usize + k) % odd.len()] * (i + 1) as f64;
        let kind = Kind::ALL[i as usize % 3];
        ps.push(Particle {
            id: 1_000_000_000_007 * i,
            kind,
            pos: Vector(std::array::from_fn(c)),
            vel: Vector(std::array::from_fn(|k| -c(k + 1) * 1e-3)),
            rho: 1000.0 + c(2),
            p: 9810.0 * c(3),
            parent: if kind == Kind::Dummy { 1_000_000_000_007 * (i - 1) } else { 1_000_000_000_007 * i },
        });
    }
    ps
}

fn write<const D: usize>(dir: &Path, ps: &Particles<D>) -> (PathBuf, PathBuf) {
    let mut w = SnapshotWriter::new(dir, "run", D).unwrap();
    w.write(0, 0.0, &[("dx", 0.01), ("h", 0.013)], &ps.fields()).unwrap();
    let path = w.write(42, 0.1 + 0.2, &[("dx", 0.01), ("h", 0.013)], &ps.fields()).unwrap();
    (path, w.index_path())
}

/// The file as h5py sees it.
fn read_with_h5py(file: &Path, index: &Path) -> Value {
    let python = std::env::var("EISPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let help = "run scripts/test (it installs h5py into a venv and points EISPH_PYTHON at it), \
                or set EISPH_PYTHON to an interpreter with h5py and numpy \
                (python3 -m venv target/pyenv && target/pyenv/bin/pip install h5py numpy)";
    let out = Command::new(&python)
        .args(["-c", READ_BACK])
        .arg(file)
        .arg(index)
        .output()
        .unwrap_or_else(|e| panic!("cannot run the Python interpreter `{python}` ({e}): {help}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    if stderr.contains("ModuleNotFoundError") {
        panic!("`{python}` lacks h5py or numpy ({}): {help}", stderr.trim());
    }
    assert!(out.status.success(), "h5py read-back with `{python}` failed:\n{stderr}");
    serde_json::from_slice(&out.stdout).expect("read-back prints JSON")
}

fn f64_bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn check_dataset(json: &Value, name: &str, dtype: &str, shape: &[usize], values: &[u64]) {
    let d = &json["datasets"][name];
    assert_eq!(d["dtype"], dtype, "{name}");
    assert_eq!(d["shape"], serde_json::json!(shape), "{name}");
    assert_eq!(d["values"], serde_json::json!(values), "{name}");
}

fn check_attr(json: &Value, name: &str, dtype: &str, value: u64) {
    let a = &json["attrs"][name];
    assert_eq!(a["dtype"], dtype, "{name}");
    assert_eq!(a["values"], serde_json::json!([value]), "{name}");
}

fn roundtrip<const D: usize>() {
    let dir = scratch_dir(&format!("h5py-{D}d"));
    let ps = particles::<D>();
    let (file, index) = write(&dir, &ps);
    let json = read_with_h5py(&file, &index);
    let n = ps.len();

    let names: Vec<&str> = json["datasets"].as_object().unwrap().keys().map(String::as_str).collect();
    let mut expected = Particles::<D>::FIELD_NAMES.to_vec();
    expected.sort();
    assert_eq!(names, expected, "one dataset per particle field");

    let flat = |v: &[Vector<D>]| f64_bits(eisph_physics::vector::flatten(v));
    check_dataset(&json, "pos", "float64", &[n, D], &flat(&ps.pos));
    check_dataset(&json, "vel", "float64", &[n, D], &flat(&ps.vel));
    check_dataset(&json, "p", "float64", &[n], &f64_bits(&ps.p));
    check_dataset(&json, "rho", "float64", &[n], &f64_bits(&ps.rho));
    check_dataset(&json, "id", "uint64", &[n], &ps.id);
    check_dataset(&json, "parent", "uint64", &[n], &ps.parent);
    let kinds: Vec<u64> = ps.kind.iter().map(|k| *k as u64).collect();
    check_dataset(&json, "kind", "uint8", &[n], &kinds);

    check_attr(&json, "time", "float64", (0.1f64 + 0.2).to_bits());
    check_attr(&json, "step", "uint64", 42);
    check_attr(&json, "dx", "float64", 0.01f64.to_bits());
    check_attr(&json, "h", "float64", 0.013f64.to_bits());
    check_attr(&json, "rank", "uint64", 0);
    check_attr(&json, "ranks", "uint64", 1);
    assert_eq!(json["attrs"].as_object().unwrap().len(), 6, "{}", json["attrs"]);

    let vertices: Vec<u64> = (0..n as u64).collect();
    let v = &json["vertices"];
    assert_eq!((&v["dtype"], &v["values"]), (&"uint32".into(), &serde_json::json!(vertices)));
    let per_snapshot = 1 + Particles::<D>::FIELD_NAMES.len();
    assert_eq!(json["data_items"], 2 * per_snapshot, "two snapshots in the index");
    assert_eq!(json["index_problems"], serde_json::json!([]), "XDMF DataItems match the files");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn two_d_snapshot_reads_back_exactly_in_h5py() {
    roundtrip::<2>();
}

#[test]
fn three_d_snapshot_reads_back_exactly_in_h5py() {
    roundtrip::<3>();
}

#[test]
fn every_particle_field_is_a_dataset() {
    let dir = scratch_dir("fields");
    let ps = particles::<3>();
    let (file, _) = write(&dir, &ps);
    let file = hdf5_pure::File::open(file).unwrap();
    let mut datasets = file.root().datasets().unwrap();
    datasets.sort();
    let mut expected = Particles::<3>::FIELD_NAMES.to_vec();
    expected.sort();
    assert_eq!(datasets, expected);
    assert_eq!(file.dataset("parent").unwrap().read_u64().unwrap(), ps.parent);
    assert_eq!(file.dataset("rho").unwrap().read_f64().unwrap(), ps.rho);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Peak resident memory of this process [kB], from `/proc/self/status`.
fn vm_hwm_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Figures for a 2 M particle 3-D snapshot; run alone so that VmHWM is this test's:
/// `cargo test --release --test hdf5_roundtrip -- --ignored --nocapture`.
#[test]
#[ignore = "measurement: writes a ~160 MB file"]
fn two_million_particle_snapshot_figures() {
    const N: usize = 2_000_000;
    let dir = scratch_dir("large");
    let mut ps = Particles::<3>::with_capacity(N);
    for i in 0..N as u64 {
        let x = i as f64 * 1e-3;
        ps.push(Particle {
            id: i,
            kind: Kind::ALL[i as usize % 3],
            pos: Vector([x, 0.5 * x, 0.25 * x]),
            vel: Vector([1.0, -x, 0.0]),
            rho: 1000.0,
            p: 9810.0 * x,
            parent: i,
        });
    }
    let data_mb = (N * Particles::<3>::BYTES_PER_PARTICLE) as f64 / 1e6;
    let before = vm_hwm_kb();
    let mut w = SnapshotWriter::new(&dir, "large", 3).unwrap();
    let start = std::time::Instant::now();
    let path = w.write(0, 0.0, &[("dx", 0.01), ("h", 0.013)], &ps.fields()).unwrap();
    let seconds = start.elapsed().as_secs_f64();
    let file_mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
    println!(
        "{N} particles, 3-D: particle data {data_mb:.0} MB, file {file_mb:.0} MB, \
         write {seconds:.2} s ({:.0} MB/s), VmHWM {} kB before the write, {} kB after",
        file_mb / seconds,
        before.map_or("?".into(), |v| v.to_string()),
        vm_hwm_kb().map_or("?".into(), |v| v.to_string()),
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
