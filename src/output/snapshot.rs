//! One HDF5 file per rank and snapshot, written from the particle field list, and the
//! XDMF index over all of them, rewritten by rank 0 after each snapshot.

use super::OutputError;
use super::atomic::{write_atomic, write_atomic_with};
use super::h5write::{Attr, Chunk, Element, FileSpec, ROOT};
use super::xdmf::{self, DatasetDesc, Number, PieceDesc, SnapshotDesc, VERTICES};
use eisph_physics::particles::{FieldRef, Kind};
use std::io;
use std::path::{Path, PathBuf};

/// The field whose values are the particle positions, written as the XDMF Geometry.
pub const POSITION_FIELD: &str = "pos";

/// Root attributes every piece carries besides the caller's.
const RESERVED_ATTRS: [&str; 4] = ["time", "step", "rank", "ranks"];

/// The snapshots a writer has indexed, as a checkpoint keeps them ([`SnapshotWriter::index`]).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnapshotIndex(Vec<SnapshotDesc>);

impl SnapshotIndex {
    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// What one rank wrote of a snapshot ([`SnapshotWriter::write_piece`]): rank 0 indexes
/// the step with its own piece and every rank's length ([`SnapshotWriter::index_step`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    step: u64,
    time: f64,
    len: usize,
    datasets: Vec<DatasetDesc>,
}

impl Piece {
    /// Particles in the piece; 0 when the rank held none and wrote no file.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// One rank's writer of `DIR/snapshots/PREFIX_<step>/rank-<rank>.h5`; rank 0's also keeps
/// `DIR/PREFIX.xdmf` listing every piece of every snapshot.
#[derive(Debug)]
pub struct SnapshotWriter {
    dir: PathBuf,
    prefix: String,
    dim: usize,
    rank: usize,
    ranks: usize,
    /// Rank 0: the snapshots indexed so far, ordered by step.
    snapshots: Vec<SnapshotDesc>,
}

impl SnapshotWriter {
    /// The writer of a one-rank `dim`-D run (2 or 3) into `dir`, creating `dir/snapshots`.
    pub fn new(dir: &Path, prefix: &str, dim: usize) -> Result<Self, OutputError> {
        Self::for_rank(dir, prefix, dim, 0, 1)
    }

    /// The writer of rank `rank` of `ranks`. The index starts empty: it lists the
    /// snapshots this run writes.
    pub fn for_rank(dir: &Path, prefix: &str, dim: usize, rank: usize, ranks: usize) -> Result<Self, OutputError> {
        if dim != 2 && dim != 3 {
            return Err(OutputError::Dimension(dim));
        }
        check_name(prefix)?;
        let snapshots = dir.join("snapshots");
        std::fs::create_dir_all(&snapshots).map_err(|source| OutputError::Io { path: snapshots, source })?;
        Ok(Self { dir: dir.to_path_buf(), prefix: prefix.to_owned(), dim, rank, ranks, snapshots: Vec::new() })
    }

    /// `DIR/PREFIX.xdmf`, the file to open in ParaView.
    pub fn index_path(&self) -> PathBuf {
        self.dir.join(format!("{}.xdmf", self.prefix))
    }

    /// `DIR/snapshots/PREFIX_<step>`, the folder of a snapshot's pieces (the step
    /// zero-padded to six digits).
    pub fn step_dir(&self, step: u64) -> PathBuf {
        self.dir.join(self.relative_step_dir(step))
    }

    /// `DIR/snapshots/PREFIX_<step>/rank-<rank>.h5`, the rank zero-padded to five digits.
    pub fn piece_path(&self, step: u64, rank: usize) -> PathBuf {
        self.dir.join(self.relative_piece_path(step, rank))
    }

    fn relative_step_dir(&self, step: u64) -> String {
        format!("snapshots/{}_{step:06}", self.prefix)
    }

    fn relative_piece_path(&self, step: u64, rank: usize) -> String {
        format!("{}/rank-{rank:05}.h5", self.relative_step_dir(step))
    }

    /// One-rank runs: [`Self::write_piece`] then [`Self::index_step`]; returns the piece's
    /// path (not written if `fields` hold no particle).
    pub fn write(
        &mut self,
        step: u64,
        time: f64,
        attrs: &[(&str, f64)],
        fields: &[(&str, FieldRef)],
    ) -> Result<PathBuf, OutputError> {
        let piece = self.write_piece(step, time, attrs, fields)?;
        let len = piece.len;
        self.index_step(piece, &[len])?;
        Ok(self.piece_path(step, self.rank))
    }

    /// Writes this rank's piece of the snapshot of `step` at `time` [s]: root attributes
    /// `time`, `step`, `rank`, `ranks` and `attrs`, one dataset per field. `fields` are the
    /// rank's particles in id order. A rank without particles writes no file (and removes
    /// the one an earlier write of the step left).
    ///
    /// Vector fields are stored as `[N, dim]` f64, scalars as `[N]` f64, ids as `[N]` u64
    /// and kinds as `[N]` u8. Writing a step again replaces its piece.
    pub fn write_piece(
        &mut self,
        step: u64,
        time: f64,
        attrs: &[(&str, f64)],
        fields: &[(&str, FieldRef)],
    ) -> Result<Piece, OutputError> {
        self.write_piece_of(step, time, attrs, fields, None)
    }

    /// [`Self::write_piece`] of the particles `order[0]`, `order[1]`, … of `fields`
    /// (indices into the fields, e.g. a rank's owned particles in id order, while the
    /// fields also hold its halo). The file is streamed, each field gathered a bounded
    /// chunk at a time as it is written, so the write holds no copy of any field.
    pub fn write_piece_in_order(
        &mut self,
        step: u64,
        time: f64,
        attrs: &[(&str, f64)],
        fields: &[(&str, FieldRef)],
        order: &[u32],
    ) -> Result<Piece, OutputError> {
        self.write_piece_of(step, time, attrs, fields, Some(order))
    }

    fn write_piece_of(
        &mut self,
        step: u64,
        time: f64,
        attrs: &[(&str, f64)],
        fields: &[(&str, FieldRef)],
        order: Option<&[u32]>,
    ) -> Result<Piece, OutputError> {
        if !time.is_finite() {
            return Err(OutputError::Time(time));
        }
        check_attrs(attrs)?;
        let (stored, datasets) = self.layout(fields)?;
        let len = match order {
            Some(order) => {
                if let Some(&k) = order.iter().find(|&&k| k as usize >= stored) {
                    return Err(OutputError::Order { index: k as usize, len: stored });
                }
                order.len()
            }
            None => stored,
        };
        // the connectivity `xdmf/vertices` is u32
        if u32::try_from(len).is_err() {
            return Err(OutputError::TooManyParticles(len));
        }
        let path = self.piece_path(step, self.rank);
        if len == 0 {
            match std::fs::remove_file(&path) {
                Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(OutputError::Io { path, source: e }),
                _ => {}
            }
        } else {
            let whose = [("rank", self.rank as u64), ("ranks", self.ranks as u64)];
            let layout = spec(step, time, &whose, attrs, fields, len)
                .layout()
                .map_err(|source| OutputError::Io { path: path.clone(), source })?;
            let folder = self.step_dir(step);
            std::fs::create_dir_all(&folder).map_err(|source| OutputError::Io { path: folder, source })?;
            write_atomic_with(&path, |w| {
                layout.write(w, |dataset, first, chunk| gather(fields, order, dataset, first, chunk))
            })?;
        }
        Ok(Piece { step, time, len, datasets })
    }

    /// Rank 0, once every rank's piece of a step is on disk: lists the step in the index
    /// with a piece for each rank whose length in `lens` (by rank) is not 0, and rewrites
    /// the index. `mine` is rank 0's own piece (the ranks write the same datasets).
    pub fn index_step(&mut self, mine: Piece, lens: &[usize]) -> Result<(), OutputError> {
        if lens.len() != self.ranks || lens.get(self.rank) != Some(&mine.len) {
            return Err(OutputError::Pieces { lens: lens.to_vec(), ranks: self.ranks, len: mine.len });
        }
        let pieces = (lens.iter().enumerate())
            .filter(|(_, len)| **len > 0)
            .map(|(rank, &len)| PieceDesc { file: self.relative_piece_path(mine.step, rank), rank, len })
            .collect();
        let entry = SnapshotDesc { step: mine.step, time: mine.time, pieces, datasets: mine.datasets };
        match self.snapshots.binary_search_by_key(&entry.step, |s| s.step) {
            Ok(i) => self.snapshots[i] = entry,
            Err(i) => self.snapshots.insert(i, entry),
        }
        let index = xdmf::index(&self.prefix, self.dim, POSITION_FIELD, &self.snapshots);
        write_atomic(&self.index_path(), index.as_bytes())
    }

    /// The snapshots indexed so far, for a checkpoint (rank 0's is the one kept).
    pub fn index(&self) -> SnapshotIndex {
        SnapshotIndex(self.snapshots.clone())
    }

    /// Rank 0, continuing a run from a checkpoint taken when `index` was this writer's:
    /// the snapshots the run wrote after it (still on disk when the run was killed later)
    /// and every file the index does not list are removed, and the index lists the
    /// checkpoint's again. The run then writes exactly the pieces an uninterrupted run
    /// on as many ranks writes. The other ranks must not write before this returns.
    pub fn resume(&mut self, index: SnapshotIndex) -> Result<(), OutputError> {
        self.snapshots = index.0;
        let listed: std::collections::BTreeSet<String> =
            self.snapshots.iter().flat_map(|s| s.pieces.iter().map(|p| p.file.clone())).collect();
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| OutputError::Io { path, source }
        };
        let prefix = format!("{}_", self.prefix);
        let snapshots = self.dir.join("snapshots");
        for e in std::fs::read_dir(&snapshots).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            if !name.starts_with(&prefix) {
                continue;
            }
            if !path.is_dir() {
                std::fs::remove_file(&path).map_err(io(&path))?;
                continue;
            }
            let mut kept = 0;
            for piece in std::fs::read_dir(&path).map_err(io(&path))?.flatten() {
                let file = format!("snapshots/{name}/{}", piece.file_name().to_string_lossy());
                if listed.contains(&file) {
                    kept += 1;
                } else {
                    std::fs::remove_file(piece.path()).map_err(io(&piece.path()))?;
                }
            }
            if kept == 0 {
                std::fs::remove_dir(&path).map_err(io(&path))?;
            }
        }
        let index = xdmf::index(&self.prefix, self.dim, POSITION_FIELD, &self.snapshots);
        write_atomic(&self.index_path(), index.as_bytes())
    }

    /// Checks `fields` against the run's dimension and each other; returns the number of
    /// particles and the datasets they become.
    fn layout(&self, fields: &[(&str, FieldRef)]) -> Result<(usize, Vec<DatasetDesc>), OutputError> {
        let len = match fields.iter().find(|(name, _)| *name == POSITION_FIELD) {
            Some((_, FieldRef::Vector { data, dim })) if *dim == self.dim => data.len() / dim,
            Some((_, field)) => {
                return Err(OutputError::FieldDimension {
                    name: POSITION_FIELD.into(),
                    components: components(field).unwrap_or(1),
                    dim: self.dim,
                });
            }
            None => return Err(OutputError::MissingPositions),
        };
        let mut datasets: Vec<DatasetDesc> = Vec::with_capacity(fields.len());
        for (name, field) in fields {
            check_name(name)?;
            if *name == VERTICES.0 || datasets.iter().any(|d| d.name == *name) {
                return Err(OutputError::DuplicateName((*name).into()));
            }
            let (values, number) = match field {
                FieldRef::F64(v) => (v.len(), Number::F64),
                FieldRef::Vector { data, .. } => (data.len(), Number::F64),
                FieldRef::U64(v) => (v.len(), Number::U64),
                FieldRef::Kind(v) => (v.len(), Number::U8),
            };
            let components = components(field);
            if let Some(c) = components
                && c != self.dim
            {
                return Err(OutputError::FieldDimension { name: (*name).into(), components: c, dim: self.dim });
            }
            if values != len * components.unwrap_or(1) {
                return Err(OutputError::FieldLength { name: (*name).into(), values, len });
            }
            datasets.push(DatasetDesc { name: (*name).into(), components, number });
        }
        Ok((len, datasets))
    }
}

/// Components per particle of a vector field, `None` for a scalar one.
fn components(field: &FieldRef) -> Option<usize> {
    match field {
        FieldRef::Vector { dim, .. } => Some(*dim),
        FieldRef::F64(_) | FieldRef::U64(_) | FieldRef::Kind(_) => None,
    }
}

/// The piece's file: root attributes, one dataset per field of `len` particles (dataset
/// number `i` is field `i`) and the XDMF connectivity `0..len` (dataset `fields.len()`);
/// `fields` are checked already.
fn spec(
    step: u64,
    time: f64,
    whose: &[(&str, u64)],
    attrs: &[(&str, f64)],
    fields: &[(&str, FieldRef)],
    len: usize,
) -> FileSpec {
    let n = len as u64;
    let mut f = FileSpec::new();
    f.group_attr(ROOT, "time", Attr::F64(time));
    f.group_attr(ROOT, "step", Attr::U64(step));
    for (name, value) in whose {
        f.group_attr(ROOT, name, Attr::U64(*value));
    }
    for (name, value) in attrs {
        f.group_attr(ROOT, name, Attr::F64(*value));
    }
    for (name, field) in fields {
        match field {
            FieldRef::F64(_) => f.dataset(ROOT, name, Element::F64, &[n]),
            FieldRef::Vector { dim, .. } => f.dataset(ROOT, name, Element::F64, &[n, *dim as u64]),
            FieldRef::U64(_) => f.dataset(ROOT, name, Element::U64, &[n]),
            FieldRef::Kind(_) => {
                let d = f.dataset(ROOT, name, Element::U8, &[n]);
                f.dataset_attr(d, "values", Attr::Ascii(kind_legend()));
                d
            }
        };
    }
    let g = f.group(ROOT, VERTICES.0);
    f.dataset(g, VERTICES.1, Element::U32, &[n]);
    f
}

/// Fills `chunk` with rows `first..` of dataset number `dataset` of [`spec`]: the values
/// of the particles `order[first..]` (or `first..` without an order) of field `dataset`,
/// or the connectivity.
fn gather(fields: &[(&str, FieldRef)], order: Option<&[u32]>, dataset: usize, first: usize, chunk: Chunk<'_>) {
    match (fields.get(dataset).map(|f| &f.1), chunk) {
        (Some(FieldRef::F64(v)), Chunk::F64(out)) => rows(v, 1, order, first, out, |x| x),
        (Some(FieldRef::Vector { data, dim }), Chunk::F64(out)) => rows(data, *dim, order, first, out, |x| x),
        (Some(FieldRef::U64(v)), Chunk::U64(out)) => rows(v, 1, order, first, out, |x| x),
        (Some(FieldRef::Kind(v)), Chunk::U8(out)) => rows(v, 1, order, first, out, |k| k as u8),
        (None, Chunk::U32(out)) => out.iter_mut().zip(first as u32..).for_each(|(o, i)| *o = i),
        _ => unreachable!("dataset {dataset} is asked for in another type than its field's"),
    }
}

/// Fills `out` with rows `first..` of `values` (`components` a row), converted by `to`:
/// the rows `order[first..]` when there is an order.
fn rows<T: Copy, U>(
    values: &[T],
    components: usize,
    order: Option<&[u32]>,
    first: usize,
    out: &mut [U],
    to: impl Fn(T) -> U,
) {
    for (j, row) in out.chunks_exact_mut(components).enumerate() {
        let k = order.map_or(first + j, |order| order[first + j] as usize);
        for (o, v) in row.iter_mut().zip(&values[k * components..(k + 1) * components]) {
            *o = to(*v);
        }
    }
}

/// `"0=fluid 1=wall 2=dummy 3=inlet"`, stored beside the kind codes.
fn kind_legend() -> String {
    Kind::ALL.iter().map(|k| format!("{}={}", *k as u8, k.name())).collect::<Vec<_>>().join(" ")
}

/// Names become file names, HDF5 dataset names and XML attribute values: keep them plain.
fn check_name(name: &str) -> Result<(), OutputError> {
    let plain = |c: char| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.');
    if name.is_empty() || name.starts_with('.') || !name.chars().all(plain) {
        return Err(OutputError::InvalidName(name.into()));
    }
    Ok(())
}

fn check_attrs(attrs: &[(&str, f64)]) -> Result<(), OutputError> {
    for (i, (name, _)) in attrs.iter().enumerate() {
        check_name(name)?;
        if RESERVED_ATTRS.contains(name) || attrs[..i].iter().any(|(n, _)| n == name) {
            return Err(OutputError::DuplicateName((*name).into()));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use hdf5_pure::{AttrValue, DType, File};

    fn scratch_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("eisph-snapshot-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    struct Fields {
        id: Vec<u64>,
        kind: Vec<Kind>,
        pos: Vec<f64>,
        vel: Vec<f64>,
        p: Vec<f64>,
        dim: usize,
    }

    impl Fields {
        fn new(len: usize, dim: usize) -> Self {
            let f = |i: usize, c: usize| 0.1 * i as f64 + 1.0 / (c + 3) as f64;
            Self {
                id: (0..len as u64).map(|i| 1000 + i).collect(),
                kind: (0..len).map(|i| Kind::ALL[i % 3]).collect(),
                pos: (0..len * dim).map(|j| f(j / dim, j % dim)).collect(),
                vel: (0..len * dim).map(|j| -f(j / dim, j % dim) * 1e-3).collect(),
                p: (0..len).map(|i| 9.81e3 * i as f64 / 7.0).collect(),
                dim,
            }
        }

        fn refs(&self) -> Vec<(&'static str, FieldRef<'_>)> {
            vec![
                ("id", FieldRef::U64(&self.id)),
                ("kind", FieldRef::Kind(&self.kind)),
                ("pos", FieldRef::Vector { data: &self.pos, dim: self.dim }),
                ("vel", FieldRef::Vector { data: &self.vel, dim: self.dim }),
                ("p", FieldRef::F64(&self.p)),
            ]
        }
    }

    #[test]
    fn hdf5_file_reads_back_exactly() {
        for dim in [2, 3] {
            let dir = scratch_dir(&format!("read-{dim}"));
            let fields = Fields::new(5, dim);
            let mut w = SnapshotWriter::new(&dir, "run", dim).unwrap();
            let path = w.write(42, 0.125, &[("dx", 0.01), ("h", 0.013)], &fields.refs()).unwrap();
            assert_eq!(path, dir.join("snapshots/run_000042/rank-00000.h5"));

            let file = File::open(&path).unwrap();
            let root = file.root().attrs().unwrap();
            assert_eq!(root["time"], AttrValue::F64(0.125));
            assert_eq!(root["step"], AttrValue::U64(42));
            assert_eq!((&root["rank"], &root["ranks"]), (&AttrValue::U64(0), &AttrValue::U64(1)));
            assert_eq!(root["dx"], AttrValue::F64(0.01));
            assert_eq!(root["h"], AttrValue::F64(0.013));

            let pos = file.dataset("pos").unwrap();
            assert_eq!(pos.shape().unwrap(), [5, dim as u64]);
            assert_eq!(pos.dtype().unwrap(), DType::F64);
            assert_eq!(pos.read_f64().unwrap(), fields.pos);
            assert_eq!(file.dataset("vel").unwrap().read_f64().unwrap(), fields.vel);
            let p = file.dataset("p").unwrap();
            assert_eq!(p.shape().unwrap(), [5]);
            assert_eq!(p.read_f64().unwrap(), fields.p);
            let id = file.dataset("id").unwrap();
            assert_eq!(id.dtype().unwrap(), DType::U64);
            assert_eq!(id.read_u64().unwrap(), fields.id);
            let kind = file.dataset("kind").unwrap();
            assert_eq!(kind.dtype().unwrap(), DType::U8);
            assert_eq!(kind.read_u8().unwrap(), [0, 1, 2, 0, 1]);
            assert_eq!(
                kind.attrs().unwrap()["values"],
                AttrValue::AsciiString("0=fluid 1=wall 2=dummy 3=inlet".into())
            );
            let mut names = file.root().datasets().unwrap();
            names.sort();
            assert_eq!(names, ["id", "kind", "p", "pos", "vel"], "one dataset per field");
            assert_eq!(file.dataset("xdmf/vertices").unwrap().read_u32().unwrap(), [0, 1, 2, 3, 4]);
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }

    /// The names in `dir`, sorted.
    fn names(dir: &Path) -> Vec<String> {
        let mut names: Vec<_> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
        names.sort();
        names
    }

    #[test]
    fn index_lists_every_step_once_in_order() {
        let dir = scratch_dir("index");
        let fields = Fields::new(4, 3);
        let mut w = SnapshotWriter::new(&dir, "run", 3).unwrap();
        for (step, time) in [(10, 1.0), (0, 0.0), (10, 1.0), (20, 2.0)] {
            w.write(step, time, &[], &fields.refs()).unwrap();
        }
        let x = std::fs::read_to_string(w.index_path()).unwrap();
        let files: Vec<&str> =
            x.lines().filter_map(|l| l.split(">snapshots/").nth(1)).filter(|l| l.contains(":/pos<")).collect();
        assert_eq!(
            files,
            [
                "run_000000/rank-00000.h5:/pos</DataItem>",
                "run_000010/rank-00000.h5:/pos</DataItem>",
                "run_000020/rank-00000.h5:/pos</DataItem>"
            ]
        );
        assert_eq!(names(&dir.join("snapshots")), ["run_000000", "run_000010", "run_000020"]);
        assert_eq!(names(&dir.join("snapshots/run_000010")), ["rank-00000.h5"]);
        assert!(!dir.join("run.xdmf.tmp").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn ranks_write_their_pieces_and_rank_0_indexes_them() {
        let dir = scratch_dir("ranks");
        let mut writers: Vec<_> = (0..3).map(|r| SnapshotWriter::for_rank(&dir, "run", 2, r, 3).unwrap()).collect();
        let parts = [Fields::new(3, 2), Fields::new(0, 2), Fields::new(5, 2)];
        let pieces: Vec<Piece> = (writers.iter_mut().zip(&parts))
            .map(|(w, f)| w.write_piece(7, 0.5, &[("dx", 0.01)], &f.refs()).unwrap())
            .collect();
        let lens: Vec<usize> = pieces.iter().map(Piece::len).collect();
        assert_eq!(lens, [3, 0, 5]);
        assert_eq!(names(&dir.join("snapshots/run_000007")), ["rank-00000.h5", "rank-00002.h5"], "none for rank 1");
        let piece = File::open(writers[2].piece_path(7, 2)).unwrap();
        let attrs = piece.root().attrs().unwrap();
        assert_eq!((&attrs["rank"], &attrs["ranks"]), (&AttrValue::U64(2), &AttrValue::U64(3)));
        assert_eq!(piece.dataset("id").unwrap().read_u64().unwrap(), parts[2].id);

        let mine = pieces[0].clone();
        assert!(matches!(writers[0].index_step(mine.clone(), &[3, 5]), Err(OutputError::Pieces { .. })));
        assert!(matches!(writers[0].index_step(mine.clone(), &[4, 0, 5]), Err(OutputError::Pieces { .. })));
        assert!(!writers[0].index_path().exists(), "no index from lengths that do not fit");
        writers[0].index_step(mine, &lens).unwrap();
        let x = std::fs::read_to_string(writers[0].index_path()).unwrap();
        assert!(x.contains(r#"<Grid Name="step_000007_rank_00000" GridType="Uniform">"#));
        assert!(x.contains(r#"<Grid Name="step_000007_rank_00002" GridType="Uniform">"#));
        assert!(x.contains(r#"NumberOfElements="5""#) && !x.contains("rank-00001"));
        assert_eq!(writers[0].index().len(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn empty_piece_writes_no_file_and_removes_an_earlier_one() {
        let dir = scratch_dir("empty");
        let mut w = SnapshotWriter::new(&dir, "run", 2).unwrap();
        let path = w.write(0, 0.0, &[], &Fields::new(2, 2).refs()).unwrap();
        assert!(path.exists());
        let piece = w.write_piece(0, 0.0, &[], &Fields::new(0, 2).refs()).unwrap();
        assert!(piece.is_empty());
        assert!(!path.exists(), "an empty piece replaces the step's earlier one by nothing");
        w.index_step(piece, &[0]).unwrap();
        let x = std::fs::read_to_string(w.index_path()).unwrap();
        assert!(x.contains(r#"CollectionType="Spatial""#) && !x.contains(r#"GridType="Uniform""#));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resume_removes_what_the_index_does_not_list() {
        let dir = scratch_dir("resume");
        let fields = Fields::new(3, 2);
        let mut w = SnapshotWriter::new(&dir, "run", 2).unwrap();
        w.write(0, 0.0, &[], &fields.refs()).unwrap();
        let index = w.index();
        w.write(5, 0.5, &[], &fields.refs()).unwrap();
        std::fs::write(dir.join("snapshots/run_000000/rank-00001.h5.tmp"), b"half").unwrap();
        std::fs::write(dir.join("snapshots/run_000000/rank-00004.h5"), b"stale").unwrap();

        let mut again = SnapshotWriter::new(&dir, "run", 2).unwrap();
        again.resume(index).unwrap();
        assert_eq!(names(&dir.join("snapshots")), ["run_000000"]);
        assert_eq!(names(&dir.join("snapshots/run_000000")), ["rank-00000.h5"]);
        let x = std::fs::read_to_string(again.index_path()).unwrap();
        assert!(x.contains("run_000000/rank-00000.h5") && !x.contains("run_000005"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_piece_in_order_is_the_file_of_the_gathered_fields() {
        for dim in [2, 3] {
            let (dir_a, dir_b) = (scratch_dir(&format!("order-a-{dim}")), scratch_dir(&format!("order-b-{dim}")));
            let stored = Fields::new(7, dim);
            let order = [5u32, 0, 3, 6];
            let mut picked = Fields::new(order.len(), dim);
            for (k, &i) in order.iter().enumerate() {
                let i = i as usize;
                (picked.id[k], picked.kind[k], picked.p[k]) = (stored.id[i], stored.kind[i], stored.p[i]);
                picked.pos[k * dim..(k + 1) * dim].copy_from_slice(&stored.pos[i * dim..(i + 1) * dim]);
                picked.vel[k * dim..(k + 1) * dim].copy_from_slice(&stored.vel[i * dim..(i + 1) * dim]);
            }
            let mut a = SnapshotWriter::new(&dir_a, "run", dim).unwrap();
            let piece = a.write_piece_in_order(3, 0.25, &[("dx", 0.01)], &stored.refs(), &order).unwrap();
            assert_eq!(piece.len(), order.len());
            let mut b = SnapshotWriter::new(&dir_b, "run", dim).unwrap();
            b.write_piece(3, 0.25, &[("dx", 0.01)], &picked.refs()).unwrap();
            let bytes = |w: &SnapshotWriter| std::fs::read(w.piece_path(3, 0)).unwrap();
            assert_eq!(bytes(&a), bytes(&b));

            let err = a.write_piece_in_order(4, 0.5, &[], &stored.refs(), &[1, 7]).unwrap_err();
            assert!(matches!(err, OutputError::Order { index: 7, len: 7 }), "{err}");
            assert!(!a.piece_path(4, 0).exists());
            for dir in [dir_a, dir_b] {
                std::fs::remove_dir_all(&dir).unwrap();
            }
        }
    }

    #[test]
    fn mistakes_are_errors_and_write_nothing() {
        let dir = scratch_dir("mistakes");
        assert!(matches!(SnapshotWriter::new(&dir, "run", 1), Err(OutputError::Dimension(1))));
        assert!(matches!(SnapshotWriter::new(&dir, "a/b", 2), Err(OutputError::InvalidName(_))));
        let mut w = SnapshotWriter::new(&dir, "run", 2).unwrap();
        let two = Fields::new(3, 2);
        let three = Fields::new(3, 3);
        let short = [0.0; 2];

        let mut no_pos = two.refs();
        no_pos.retain(|f| f.0 != "pos");
        assert!(matches!(w.write(0, 0.0, &[], &no_pos), Err(OutputError::MissingPositions)));
        assert!(matches!(
            w.write(0, 0.0, &[], &three.refs()),
            Err(OutputError::FieldDimension { dim: 2, components: 3, .. })
        ));
        let mut bad_len = two.refs();
        bad_len.push(("rho", FieldRef::F64(&short)));
        assert!(matches!(w.write(0, 0.0, &[], &bad_len), Err(OutputError::FieldLength { values: 2, len: 3, .. })));
        let mut twice = two.refs();
        twice.push(("p", FieldRef::F64(&two.p)));
        assert!(matches!(w.write(0, 0.0, &[], &twice), Err(OutputError::DuplicateName(_))));
        let mut group = two.refs();
        group.push(("xdmf", FieldRef::F64(&two.p)));
        assert!(matches!(w.write(0, 0.0, &[], &group), Err(OutputError::DuplicateName(_))));
        assert!(matches!(w.write(0, 0.0, &[("time", 1.0)], &two.refs()), Err(OutputError::DuplicateName(_))));
        assert!(matches!(w.write(0, f64::NAN, &[], &two.refs()), Err(OutputError::Time(_))));

        assert_eq!(std::fs::read_dir(dir.join("snapshots")).unwrap().count(), 0);
        assert!(!w.index_path().exists());
        for reserved in ["rank", "ranks"] {
            assert!(matches!(w.write(0, 0.0, &[(reserved, 1.0)], &two.refs()), Err(OutputError::DuplicateName(_))));
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn failed_snapshot_keeps_the_previous_index() {
        let dir = scratch_dir("failed");
        let fields = Fields::new(3, 2);
        let mut w = SnapshotWriter::new(&dir, "run", 2).unwrap();
        w.write(7, 0.5, &[], &fields.refs()).unwrap();
        let index = std::fs::read(w.index_path()).unwrap();

        // a file where the step's folder should be: the piece cannot be written
        std::fs::write(dir.join("snapshots/run_000008"), b"in the way").unwrap();
        let err = w.write(8, 0.6, &[], &fields.refs()).unwrap_err();
        assert!(err.to_string().contains("run_000008"), "{err}");
        assert_eq!(std::fs::read(w.index_path()).unwrap(), index);

        w.write(9, 0.7, &[], &fields.refs()).unwrap();
        let x = std::fs::read_to_string(w.index_path()).unwrap();
        assert!(x.contains("run_000007/rank-00000.h5") && x.contains("run_000009/rank-00000.h5"));
        assert!(!x.contains("run_000008"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
