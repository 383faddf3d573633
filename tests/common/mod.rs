//! Helpers shared by the integration tests: scenes from `cases/` with overrides, and
//! measurements on a solver's particles.
#![allow(dead_code)]

use eisph::scene::Scene;
use eisph_physics::{Kind, Particles};
use std::path::{Path, PathBuf};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A shipped case with values replaced: `("simulation.dx_m", "0.01")`,
/// `("wall[0].max_m", "[3.0, 2.4]")`; each value is TOML.
pub fn case_with(name: &str, overrides: &[(&str, &str)]) -> Scene {
    let path = root().join("cases").join(format!("{name}.toml"));
    let text = std::fs::read_to_string(&path).expect("case file");
    let mut doc: toml_edit::DocumentMut = text.parse().expect("case parses");
    for (key, value) in overrides {
        let value: toml_edit::Value = value.parse().unwrap_or_else(|e| panic!("{key} = {value}: {e}"));
        let (table, field) = key.rsplit_once('.').unwrap_or_else(|| panic!("{key}: want table.field"));
        let table = match table.split_once('[') {
            Some((array, index)) => {
                let i: usize = index.trim_end_matches(']').parse().expect("index");
                doc[array].as_array_of_tables_mut().and_then(|a| a.get_mut(i)).unwrap_or_else(|| panic!("{key}"))
            }
            None => doc[table].as_table_mut().unwrap_or_else(|| panic!("{key}")),
        };
        table[field] = toml_edit::value(value);
    }
    Scene::parse(&doc.to_string(), &path).unwrap_or_else(|e| panic!("{e}"))
}

/// Relative L2 error of pressure against ρ0 g (H − z) over fluid deeper than `min_depth`,
/// and the number of those particles ([`eisph::study::hydrostatic_error`]).
pub fn hydrostatic_error<const D: usize>(
    ps: &Particles<D>,
    rho0: f64,
    g: f64,
    surface: f64,
    min_depth: f64,
) -> (f64, usize) {
    let e = eisph::study::hydrostatic_error(ps, rho0, g, surface, min_depth);
    (e.l2, e.particles)
}

/// Fluid particles that went through a wall of the tank with inner faces `[lo, hi]` (open at
/// the top): whose centre passed the wall's first particle layer, dx/2 behind the face, and
/// so sits among the wall particles. Prints the first few.
pub fn through_tank_walls<const D: usize>(ps: &Particles<D>, lo: &[f64], hi: &[f64], dx: f64) -> usize {
    let out: Vec<usize> = (0..ps.len())
        .filter(|&i| {
            let x = ps.pos[i];
            ps.kind[i] == Kind::Fluid
                && (0..D).any(|k| x[k] < lo[k] - 0.5 * dx || (k < D - 1 && x[k] > hi[k] + 0.5 * dx))
        })
        .collect();
    for &i in out.iter().take(5) {
        println!("fluid particle {} outside the tank at {:?}, velocity {:?}", ps.id[i], ps.pos[i].0, ps.vel[i].0);
    }
    out.len()
}

/// Whether every particle's state is finite.
pub fn all_finite<const D: usize>(ps: &Particles<D>) -> bool {
    (0..ps.len())
        .all(|i| ps.pos[i].is_finite() && ps.vel[i].is_finite() && ps.p[i].is_finite() && ps.rho[i].is_finite())
}

/// Reads a shipped reference file path.
pub fn reference(name: &str) -> PathBuf {
    root().join("cases/reference").join(name)
}

/// The final snapshot's fields, as raw bits, in id order (snapshots are written in id order).
pub struct State {
    pub id: Vec<u64>,
    pub bits: Vec<(String, Vec<u64>)>,
}

pub fn final_state(out: &Path) -> State {
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(out.join("snapshots")).expect("snapshots").map(|e| e.expect("entry").path()).collect();
    files.sort();
    let file = hdf5_pure::File::open(files.last().expect("a snapshot")).expect("hdf5");
    let id = file.dataset("id").unwrap().read_u64().unwrap();
    assert!(id.windows(2).all(|w| w[0] < w[1]), "snapshot in id order");
    let bits = ["pos", "vel", "p", "rho"]
        .iter()
        .map(|k| (k.to_string(), file.dataset(k).unwrap().read_f64().unwrap().into_iter().map(f64::to_bits).collect()))
        .collect();
    State { id, bits }
}
