//! Checkpoints: the whole state of a run on disk, so that a killed run continues where it
//! was, on the same or another number of ranks, and ends with the bits of an uninterrupted
//! one.
//!
//! A checkpoint of step N is a folder `OUT/checkpoints/step-<N>/` holding
//!
//! - `rank-<r>.bin` for every rank r: the particles it owns, packed field by field as a
//!   migration packs them ([`Particles::pack`]) behind a header (magic, dimension, rank,
//!   count);
//! - `state.cbor`, written by rank 0: the solver's scalars ([`SolverState`]: time, step,
//!   Δt of the next step, sweep counters, inlet progress), particle counts, traffic, wall
//!   time so far, the lazy walls' made tiles, the slice grid and the balancer's history,
//!   and each output's own state (snapshot index, gauge series, containment ids, …) by name.
//!
//! A restart checks every file against the manifest, reads the state, and then streams
//! the particle files a block at a time: each rank keeps the particles of its own
//! subdomain only ([`Loaded::read_particles`]) when the checkpoint's slice grid is kept;
//! on another split the cut weighs every particle, so each rank reads them all once.
//!
//! Every file is written to `NAME.tmp`, synced and renamed ([`write_atomic`]). Rank 0
//! writes `OUT/checkpoints/manifest.json` last, after every rank has reported its file's
//! size and CRC-32: a checkpoint is complete when the manifest names it, and a file whose
//! size or CRC differs from the manifest's is never read. The manifest lists the two
//! newest checkpoints; older folders, `*.tmp` leftovers and folders no manifest names
//! (a checkpoint killed half-way) are removed by the next checkpoint and at a restart.

use crate::balance::BalancerState;
use crate::output::{OutputError, write_atomic, write_atomic_with};
use eisph_physics::Particles;
use eisph_physics::Vector;
use eisph_physics::inflow::InflowTally;
use eisph_physics::resume::SolverState;
use eisph_runtime::CommStats;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// The folder of the checkpoints inside a run's output folder.
pub const FOLDER: &str = "checkpoints";
const MANIFEST: &str = "manifest.json";
const STATE: &str = "state.cbor";
const MAGIC: &[u8; 8] = b"EISPHCK1";
/// Manifest format; a restart refuses another. 2: the snapshot index lists per-rank
/// pieces (`crate::output`).
const FORMAT: u32 = 2;
/// Checkpoints kept: the newest and the one before, in case the newest is damaged later.
const KEEP: usize = 2;
/// Bytes of a particle file's header: magic, dimension, rank, count.
const HEADER: usize = 32;
/// Particles a particle file is written and read by at a time: 83 kB of a 3-D particle
/// file (1 << 14 held 1.3 MB, the largest allocation of a run's end on the 177 k-particle
/// peer case, above the steps' peak).
const BLOCK: u32 = 1 << 10;

/// When a run writes a checkpoint (besides on SIGTERM/SIGINT).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Policy {
    /// Every this many steps.
    pub every_steps: Option<u64>,
    /// Every this many seconds of wall-clock time (rank 0's clock decides for all).
    pub interval_s: Option<f64>,
}

impl Default for Policy {
    /// Once an hour of wall-clock time: a long production run loses at most an hour.
    fn default() -> Self {
        Self { every_steps: None, interval_s: Some(3600.0) }
    }
}

#[derive(Debug, Error)]
pub enum CheckpointError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("cannot read {}: {source}", path.display())]
    Read {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {why}", path.display())]
    Damaged { path: PathBuf, why: String },
    #[error("no complete checkpoint in {}: {why}", dir.display())]
    None { dir: PathBuf, why: String },
    #[error("the checkpoint in {} does not fit this run: {why}", dir.display())]
    Mismatch { dir: PathBuf, why: String },
}

impl CheckpointError {
    /// A mistake of the user's (a restart from the wrong folder or with another scene),
    /// not a fault of the run.
    pub fn bad_input(&self) -> bool {
        matches!(self, CheckpointError::None { .. } | CheckpointError::Mismatch { .. })
    }
}

/// One file of a checkpoint as the manifest names it.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    pub name: String,
    pub bytes: u64,
    pub crc32: u32,
}

/// One complete checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// Its folder, relative to `OUT/checkpoints`.
    pub folder: String,
    pub step: u64,
    pub time_s: f64,
    pub ranks: usize,
    pub files: Vec<FileEntry>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct Manifest {
    format: u32,
    /// Newest first.
    checkpoints: Vec<Entry>,
}

/// What rank 0 keeps of the run besides the particles (`state.cbor`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunState {
    /// The scene as parsed, without its end time and path ([`scene_key`]): a restart
    /// refuses another scene.
    pub scene: serde_json::Value,
    pub dimension: usize,
    pub solver: SolverState,
    /// Particles of all ranks by kind (fluid, wall, dummy, inlet).
    pub counts: [usize; 4],
    pub inflow: InflowTally,
    pub traffic: CommStats,
    /// Wall time in steps and in all, of the run up to the checkpoint [s].
    pub step_seconds: f64,
    pub wall_seconds: f64,
    /// Lazy walls: the tiles made.
    pub tiles: Option<Vec<u64>>,
    /// The split and the slice grid's x cuts and each column's y cuts.
    pub split: (usize, usize),
    pub x_cuts: Vec<usize>,
    pub y_cuts: Vec<Vec<usize>>,
    pub balancer: BalancerState,
    /// Each output's state by its name ([`crate::driver::Observer::key`]).
    pub observers: BTreeMap<String, Vec<u8>>,
}

/// A checkpoint found complete (every file's size and CRC as the manifest says) with rank
/// 0's state read; the particles stay on disk until [`Loaded::read_particles`] streams
/// them, so that a rank keeps only its own.
pub struct Loaded<const D: usize> {
    pub entry: Entry,
    pub state: RunState,
    /// The checkpoint's folder.
    folder: PathBuf,
}

impl<const D: usize> Loaded<D> {
    /// The particles of every rank's file for which `keep(position)` holds, in file order
    /// (files by rank, each in its stored order). The files are read a block of particles
    /// at a time: memory holds one block and the kept particles, never the others.
    pub fn read_particles(&self, mut keep: impl FnMut(Vector<D>) -> bool) -> Result<Particles<D>, CheckpointError> {
        let mut kept = Particles::default();
        let mut block = Particles::<D>::with_capacity(BLOCK as usize);
        for f in self.entry.files.iter().filter(|f| f.name != STATE) {
            let path = self.folder.join(&f.name);
            let read = |source| CheckpointError::Read { path: path.clone(), source };
            let mut file = std::io::BufReader::new(std::fs::File::open(&path).map_err(read)?);
            let mut header = [0u8; HEADER];
            file.read_exact(&mut header).map_err(read)?;
            let n = check_header::<D>(&header, &path)?;
            let mut bytes = vec![0u8; BLOCK as usize * Particles::<D>::PACKED_SIZE];
            let mut left = n;
            while left > 0 {
                let count = left.min(BLOCK as usize);
                let chunk = &mut bytes[..count * Particles::<D>::PACKED_SIZE];
                file.read_exact(chunk).map_err(read)?;
                block.clear();
                block.unpack_append(chunk).map_err(|e| damaged(&path, e.to_string()))?;
                for i in 0..count {
                    if keep(block.pos[i]) {
                        kept.push(block.get(i));
                    }
                }
                left -= count;
            }
            if file.read(&mut [0u8; 1]).map_err(read)? != 0 {
                return Err(damaged(&path, format!("more bytes than the header's {n} particles")));
            }
        }
        Ok(kept)
    }
}

/// The scene as a checkpoint compares it: what `summary.json` shows, without the end time
/// (a run may be continued further) and the file's path (it may have moved).
pub fn scene_key(scene: &crate::scene::Scene) -> serde_json::Value {
    let mut v = serde_json::to_value(scene).unwrap_or_default();
    if let Some(o) = v.as_object_mut() {
        o.remove("path");
        if let Some(s) = o.get_mut("simulation").and_then(|s| s.as_object_mut()) {
            s.remove("end_time_s");
        }
    }
    v
}

/// The first key (dotted path) where `a` and `b` differ.
pub fn first_difference(a: &serde_json::Value, b: &serde_json::Value) -> Option<String> {
    use serde_json::Value::{Array, Object};
    match (a, b) {
        (Object(x), Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| match (x.get(k), y.get(k)) {
                (Some(p), Some(q)) => first_difference(p, q).map(|d| match d.chars().next() {
                    None => k.clone(),
                    Some('[') => format!("{k}{d}"),
                    Some(_) => format!("{k}.{d}"),
                }),
                _ => Some(k.clone()),
            })
        }
        (Array(x), Array(y)) if x.len() == y.len() => x.iter().zip(y).enumerate().find_map(|(i, (p, q))| {
            first_difference(p, q).map(|d| if d.is_empty() { format!("[{i}]") } else { format!("[{i}].{d}") })
        }),
        _ => (a != b).then(String::new),
    }
}

/// `OUT/checkpoints/step-<N>`.
pub fn folder_of(out: &Path, step: u64) -> PathBuf {
    out.join(FOLDER).join(format!("step-{step:010}"))
}

/// The name of rank `r`'s particle file.
pub fn rank_file(rank: usize) -> String {
    format!("rank-{rank:05}.bin")
}

/// The particle file of a rank: header, then its `n` owned particles packed.
pub fn encode_particles<const D: usize>(ps: &Particles<D>, n: usize, rank: usize) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER + n * Particles::<D>::PACKED_SIZE);
    stream_particles(ps, n, rank, &mut bytes).expect("writing to a Vec does not fail");
    bytes
}

/// Writes [`encode_particles`]'s bytes to `w` a block of particles at a time, so that a
/// rank's checkpoint costs no copy of its particles in memory.
fn stream_particles<const D: usize>(
    ps: &Particles<D>,
    n: usize,
    rank: usize,
    w: &mut dyn Write,
) -> std::io::Result<()> {
    w.write_all(MAGIC)?;
    for word in [D as u64, rank as u64, n as u64] {
        w.write_all(&word.to_le_bytes())?;
    }
    let mut buffer = Vec::with_capacity(BLOCK as usize * Particles::<D>::PACKED_SIZE);
    let mut indices = Vec::with_capacity(BLOCK as usize);
    for start in (0..n as u32).step_by(BLOCK as usize) {
        indices.clear();
        indices.extend(start..(start + BLOCK).min(n as u32));
        buffer.clear();
        ps.pack(&indices, &mut buffer);
        w.write_all(&buffer)?;
    }
    Ok(())
}

/// Writes rank `rank`'s particle file (its `n` owned particles) into `folder`, streamed,
/// atomically and synced; returns its manifest entry.
pub fn write_particles<const D: usize>(
    folder: &Path,
    ps: &Particles<D>,
    n: usize,
    rank: usize,
) -> Result<FileEntry, CheckpointError> {
    std::fs::create_dir_all(folder).map_err(|source| OutputError::Io { path: folder.to_path_buf(), source })?;
    let name = rank_file(rank);
    let (mut crc, mut bytes) = (crc32fast::Hasher::new(), 0u64);
    write_atomic_with(&folder.join(&name), |w| {
        stream_particles(ps, n, rank, &mut Tee { inner: w, crc: &mut crc, bytes: &mut bytes })
    })?;
    Ok(FileEntry { name, bytes, crc32: crc.finalize() })
}

/// A writer that passes bytes on and keeps their count and CRC-32.
struct Tee<'a> {
    inner: &'a mut dyn Write,
    crc: &'a mut crc32fast::Hasher,
    bytes: &'a mut u64,
}

impl Write for Tee<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let k = self.inner.write(buf)?;
        self.crc.update(&buf[..k]);
        *self.bytes += k as u64;
        Ok(k)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

fn damaged(path: &Path, why: String) -> CheckpointError {
    CheckpointError::Damaged { path: path.to_path_buf(), why }
}

/// Checks a particle file's header (magic, dimension, rank, count); returns the count.
fn check_header<const D: usize>(header: &[u8; HEADER], path: &Path) -> Result<usize, CheckpointError> {
    let word = |k: usize| u64::from_le_bytes(header[8 * k..8 * k + 8].try_into().unwrap_or([0; 8]));
    if &header[..8] != MAGIC.as_slice() {
        return Err(damaged(path, "not an eisph checkpoint file".into()));
    }
    if word(1) != D as u64 {
        return Err(damaged(path, format!("holds {}-D particles, the scene is {D}-D", word(1))));
    }
    Ok(word(3) as usize)
}

/// The size and CRC-32 of the file at `path`, read a buffer at a time.
fn size_and_crc(path: &Path) -> Result<(u64, u32), CheckpointError> {
    let read = |source| CheckpointError::Read { path: path.to_path_buf(), source };
    let mut file = std::fs::File::open(path).map_err(read)?;
    let (mut crc, mut size) = (crc32fast::Hasher::new(), 0u64);
    let mut buffer = vec![0u8; 1 << 20];
    loop {
        let k = file.read(&mut buffer).map_err(read)?;
        if k == 0 {
            return Ok((size, crc.finalize()));
        }
        crc.update(&buffer[..k]);
        size += k as u64;
    }
}

/// Writes `bytes` as `folder/name` (atomically, synced) and returns its manifest entry.
pub fn write_file(folder: &Path, name: &str, bytes: &[u8]) -> Result<FileEntry, CheckpointError> {
    std::fs::create_dir_all(folder).map_err(|source| OutputError::Io { path: folder.to_path_buf(), source })?;
    write_atomic(&folder.join(name), bytes)?;
    Ok(FileEntry { name: name.into(), bytes: bytes.len() as u64, crc32: crc32fast::hash(bytes) })
}

/// Rank 0's state file.
pub fn encode_state(state: &RunState) -> Vec<u8> {
    let mut bytes = Vec::new();
    // writing CBOR into a Vec only fails on a serialiser bug
    ciborium::into_writer(state, &mut bytes).expect("a run state serialises");
    bytes
}

/// Rank 0, after every rank wrote its file: names the checkpoint `entry` (its files are
/// rank 0's state and the ranks' particle files) newest in the manifest, then removes
/// the checkpoints it no longer names.
pub fn commit(out: &Path, entry: Entry) -> Result<(), CheckpointError> {
    let dir = out.join(FOLDER);
    sync_folder(&dir.join(&entry.folder));
    let mut checkpoints = read_manifest(&dir).map(|m| m.checkpoints).unwrap_or_default();
    checkpoints.retain(|e| e.folder != entry.folder && e.step < entry.step);
    checkpoints.insert(0, entry);
    checkpoints.truncate(KEEP);
    let manifest = Manifest { format: FORMAT, checkpoints };
    let text = serde_json::to_vec_pretty(&manifest).expect("a manifest serialises");
    write_atomic(&dir.join(MANIFEST), &text)?;
    sync_folder(&dir);
    remove_unnamed(&dir, &manifest);
    Ok(())
}

/// Makes a rename in `dir` durable (best effort: not every filesystem syncs folders).
fn sync_folder(dir: &Path) {
    if let Ok(f) = std::fs::File::open(dir) {
        let _ = f.sync_all();
    }
}

fn read_manifest(dir: &Path) -> Result<Manifest, String> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let m: Manifest = serde_json::from_slice(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    if m.format != FORMAT {
        return Err(format!("{}: format {} where this eisph reads {FORMAT}", path.display(), m.format));
    }
    Ok(m)
}

/// Removes the checkpoint folders the manifest does not name and `*.tmp` leftovers.
fn remove_unnamed(dir: &Path, manifest: &Manifest) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path();
        if path.is_dir() && name.starts_with("step-") && !manifest.checkpoints.iter().any(|c| c.folder == name) {
            let _ = std::fs::remove_dir_all(&path);
        } else if path.is_dir() {
            remove_tmp(&path);
        } else if name.ends_with(".tmp") {
            let _ = std::fs::remove_file(&path);
        }
    }
}

/// Removes `*.tmp` files (left by a process killed while writing) directly in `dir`.
pub fn remove_tmp(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().ends_with(".tmp") && e.path().is_file() {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// At a restart, rank 0: removes what a killed run left half-done (checkpoints the
/// manifest does not name, `*.tmp` files).
pub fn clean(out: &Path) {
    let dir = out.join(FOLDER);
    if let Ok(m) = read_manifest(&dir) {
        remove_unnamed(&dir, &m);
    }
}

/// Reads the newest checkpoint in `out` whose files all match the manifest (the one before
/// if the newest is damaged, with a warning on stderr).
pub fn load<const D: usize>(out: &Path) -> Result<Loaded<D>, CheckpointError> {
    let dir = out.join(FOLDER);
    let manifest = read_manifest(&dir).map_err(|why| CheckpointError::None { dir: out.to_path_buf(), why })?;
    let mut first_error = None;
    for entry in &manifest.checkpoints {
        match load_entry::<D>(&dir, entry) {
            Ok(l) => {
                if let Some(e) = &first_error {
                    eprintln!("warning: the newest checkpoint is damaged ({e}); continuing from step {}", entry.step);
                }
                return Ok(l);
            }
            Err(e) => {
                if first_error.is_none() {
                    first_error = Some(e);
                }
            }
        }
    }
    Err(first_error.unwrap_or_else(|| CheckpointError::None {
        dir: out.to_path_buf(),
        why: "the manifest names no checkpoint".into(),
    }))
}

/// Checks every file of `entry` against the manifest (streamed: no file is held in
/// memory) and reads rank 0's state.
fn load_entry<const D: usize>(dir: &Path, entry: &Entry) -> Result<Loaded<D>, CheckpointError> {
    let folder = dir.join(&entry.folder);
    let mut state = None;
    for f in &entry.files {
        let path = folder.join(&f.name);
        let (bytes, crc) = size_and_crc(&path)?;
        if bytes != f.bytes || crc != f.crc32 {
            return Err(damaged(
                &path,
                format!("{bytes} bytes and CRC {crc:08x} where the manifest says {} and {:08x}", f.bytes, f.crc32),
            ));
        }
        if f.name == STATE {
            let text = std::fs::read(&path).map_err(|source| CheckpointError::Read { path: path.clone(), source })?;
            let s: RunState = ciborium::from_reader(text.as_slice()).map_err(|e| damaged(&path, e.to_string()))?;
            state = Some(s);
        } else {
            let mut header = [0u8; HEADER];
            let read = |source| CheckpointError::Read { path: path.clone(), source };
            std::fs::File::open(&path).and_then(|mut r| r.read_exact(&mut header)).map_err(read)?;
            let n = check_header::<D>(&header, &path)?;
            if bytes != (HEADER + n * Particles::<D>::PACKED_SIZE) as u64 {
                return Err(damaged(&path, format!("{bytes} bytes do not hold the header's {n} particles")));
            }
        }
    }
    let state = state.ok_or_else(|| damaged(&folder, format!("no {STATE}")))?;
    if state.dimension != D {
        return Err(CheckpointError::Mismatch {
            dir: dir.to_path_buf(),
            why: format!("it is of a {}-D run, the scene is {D}-D", state.dimension),
        });
    }
    Ok(Loaded { entry: entry.clone(), state, folder })
}

/// The name of rank 0's state file in a checkpoint.
pub fn state_file() -> &'static str {
    STATE
}

#[cfg(test)]
mod tests {
    use super::*;
    use eisph_physics::{Kind, Particle, Vector};

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("eisph-checkpoint-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn particles(n: usize) -> Particles<2> {
        let mut ps = Particles::default();
        for i in 0..n {
            let x = i as f64 * 0.1;
            ps.push(Particle {
                id: i as u64,
                kind: Kind::Fluid,
                pos: Vector([x, -x]),
                vel: Vector([f64::NAN, 1e-300]),
                rho: 1000.0 + x,
                p: -0.0,
                parent: i as u64,
            });
        }
        ps
    }

    fn state() -> RunState {
        RunState {
            scene: serde_json::json!({"a": 1}),
            dimension: 2,
            solver: SolverState {
                time: 0.1,
                steps: 7,
                dt_next: 1.0 / 3.0,
                last_dt: 1e-4,
                last_sweeps: 1,
                last_sweep_residual: f64::NAN,
                sweeps: eisph_physics::resume::SweepTotals { last: 1, total: 7, fewest: 1, most: 1, steps: 7 },
                solve_iterations: 0,
                last_solve_iterations: 0,
                last_solve_residual: 0.0,
                wcsph_ready: false,
                inlets: Vec::new(),
            },
            counts: [3, 0, 0, 0],
            inflow: InflowTally::default(),
            traffic: CommStats::default(),
            step_seconds: 1.5,
            wall_seconds: 2.5,
            tiles: None,
            split: (1, 1),
            x_cuts: vec![0, 4],
            y_cuts: vec![vec![0, 1]],
            balancer: BalancerState::default(),
            observers: BTreeMap::from([("gauges".into(), vec![1, 2, 3])]),
        }
    }

    fn write(out: &Path, step: u64, ps: &Particles<2>) -> Entry {
        let folder = folder_of(out, step);
        let files = vec![
            write_file(&folder, &rank_file(0), &encode_particles(ps, ps.len(), 0)).unwrap(),
            write_file(
                &folder,
                STATE,
                &encode_state(&RunState { solver: SolverState { steps: step, ..state().solver }, ..state() }),
            )
            .unwrap(),
        ];
        let entry =
            Entry { folder: folder.file_name().unwrap().to_string_lossy().into(), step, time_s: 0.1, ranks: 1, files };
        commit(out, entry.clone()).unwrap();
        entry
    }

    #[test]
    fn reads_back_bit_for_bit_and_keeps_the_two_newest() {
        let out = scratch("roundtrip");
        let ps = particles(5);
        for step in [10, 20, 30] {
            write(&out, step, &ps);
        }
        let l = load::<2>(&out).unwrap();
        assert_eq!(l.entry.step, 30);
        let back = l.read_particles(|_| true).unwrap();
        assert_eq!(back.len(), 5);
        for i in 0..5 {
            let (a, b) = (back.get(i), ps.get(i));
            assert_eq!(a.pos.0.map(f64::to_bits), b.pos.0.map(f64::to_bits));
            assert_eq!(a.vel.0.map(f64::to_bits), b.vel.0.map(f64::to_bits));
            assert_eq!((a.rho.to_bits(), a.p.to_bits(), a.id), (b.rho.to_bits(), b.p.to_bits(), b.id));
        }
        assert_eq!(l.state.solver.dt_next.to_bits(), (1.0f64 / 3.0).to_bits());
        assert!(l.state.solver.last_sweep_residual.is_nan());
        assert_eq!(l.state.observers["gauges"], vec![1, 2, 3]);
        let mut folders: Vec<String> = std::fs::read_dir(out.join(FOLDER))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        folders.sort();
        assert_eq!(folders, ["manifest.json", "step-0000000020", "step-0000000030"]);
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn the_streamed_particle_file_is_the_encoded_one() {
        let out = scratch("streamed");
        let ps = particles(40_000); // more than one block
        let folder = folder_of(&out, 1);
        let streamed = write_particles(&folder, &ps, 39_999, 3).unwrap();
        let bytes = encode_particles(&ps, 39_999, 3);
        assert_eq!(std::fs::read(folder.join(rank_file(3))).unwrap(), bytes);
        assert_eq!(
            streamed,
            FileEntry { name: rank_file(3), bytes: bytes.len() as u64, crc32: crc32fast::hash(&bytes) }
        );
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_rank_keeps_the_particles_it_asks_for_in_file_order() {
        let out = scratch("filtered");
        let ps = particles(40_000); // more than two blocks
        let folder = folder_of(&out, 5);
        let (a, b) = (ps.len() / 3, ps.len());
        let files = vec![
            write_particles(&folder, &ps, a, 0).unwrap(),
            write_file(&folder, &rank_file(1), &{
                let mut rest = Particles::default();
                rest.extend_from(&ps, a..b);
                encode_particles(&rest, b - a, 1)
            })
            .unwrap(),
            write_file(&folder, STATE, &encode_state(&state())).unwrap(),
        ];
        commit(&out, Entry { folder: "step-0000000005".into(), step: 5, time_s: 0.1, ranks: 2, files }).unwrap();
        let l = load::<2>(&out).unwrap();
        let mine = l.read_particles(|x| x[0] >= 1000.0 && x[0] < 3000.0).unwrap();
        let want: Vec<u64> = (10_000..30_000).collect();
        assert_eq!(mine.id, want, "the particles of x in [1000, 3000) m, across both files, in order");
        assert_eq!(mine.get(0).rho.to_bits(), ps.get(10_000).rho.to_bits());
        let all = l.read_particles(|_| true).unwrap();
        assert_eq!(all.id, ps.id, "all of them (vel holds NaN: compared by bits)");
        assert!(all.vel.iter().zip(&ps.vel).all(|(a, b)| a.0.map(f64::to_bits) == b.0.map(f64::to_bits)));
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_damaged_newest_falls_back_to_the_one_before() {
        let out = scratch("damaged");
        let ps = particles(4);
        write(&out, 10, &ps);
        write(&out, 20, &ps);
        let f = folder_of(&out, 20).join(rank_file(0));
        let mut bytes = std::fs::read(&f).unwrap();
        bytes[40] ^= 1;
        std::fs::write(&f, &bytes).unwrap();
        assert_eq!(load::<2>(&out).unwrap().entry.step, 10);
        // both damaged: an error naming the file, never a half-read state
        let f = folder_of(&out, 10).join(rank_file(0));
        std::fs::write(&f, &bytes[..bytes.len() - 8]).unwrap();
        let err = load::<2>(&out).err().unwrap();
        assert!(err.to_string().contains("rank-00000.bin"), "{err}");
        assert!(load::<3>(&out).is_err());
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_folder_the_manifest_does_not_name_is_never_read_and_is_cleaned() {
        let out = scratch("unnamed");
        let ps = particles(3);
        write(&out, 10, &ps);
        // a checkpoint killed before its manifest: files written, not named
        let half = folder_of(&out, 20);
        write_file(&half, &rank_file(0), &encode_particles(&ps, 2, 0)).unwrap();
        std::fs::write(half.join("state.cbor.tmp"), b"half").unwrap();
        std::fs::write(out.join(FOLDER).join("manifest.json.tmp"), b"{").unwrap();
        assert_eq!(load::<2>(&out).unwrap().entry.step, 10);
        clean(&out);
        assert!(!half.exists());
        assert!(!out.join(FOLDER).join("manifest.json.tmp").exists());
        assert!(folder_of(&out, 10).exists());
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn no_manifest_is_an_error_of_the_input() {
        let out = scratch("none");
        let err = load::<2>(&out).err().unwrap();
        assert!(err.bad_input(), "{err}");
        assert!(err.to_string().contains("no complete checkpoint"), "{err}");
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn the_first_difference_of_two_scenes_is_named() {
        let a = serde_json::json!({"fluid": {"density": 1000.0}, "gauges": [{"x": 1}, {"x": 2}]});
        let b = serde_json::json!({"fluid": {"density": 1000.0}, "gauges": [{"x": 1}, {"x": 3}]});
        assert_eq!(first_difference(&a, &b).as_deref(), Some("gauges[1].x"));
        assert_eq!(first_difference(&a, &a), None);
        let c = serde_json::json!({"fluid": {"density": 999.0}});
        assert_eq!(first_difference(&a, &c).as_deref(), Some("fluid.density"));
    }
}
