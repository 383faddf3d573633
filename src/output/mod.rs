//! Snapshot output (HDF5 + XDMF), written by every rank for its own particles.
//!
//! A run writes, into its output directory `DIR`:
//!
//! - `DIR/snapshots/PREFIX_000042/rank-00003.h5`: one HDF5 file per snapshot (the step
//!   zero-padded to six digits) and per rank that holds particles (the rank to five), the
//!   rank's owned particles in id order. Every rank writes its own piece, so no particle
//!   data passes through rank 0 and rank 0's memory does not grow with the run's particle
//!   count; a one-rank run writes one piece the same way. A rank without particles writes
//!   no file. Each piece has one dataset per particle field of
//!   [`Particles::fields`](eisph_physics::Particles::fields), named as the field:
//!   vectors (`pos`, `vel`) as `[N, dim]` f64, scalars (`rho`, `p`) as `[N]` f64, ids
//!   (`id`, `parent`) as `[N]` u64, and `kind` as `[N]` u8 (0 fluid, 1 wall, 2 dummy, also
//!   spelled out in its `values` attribute). The root group carries the attributes `time`
//!   [s] (f64), `step`, `rank` and `ranks` (u64) and those the caller passes (`dx`, `h`
//!   [m], f64). A group `/xdmf` holds `vertices` ([N] u32 = 0..N-1), the Polyvertex
//!   connectivity the index needs, so that the root datasets are exactly the fields.
//!   The pieces of a step partition its particles: merged and sorted by id they are the
//!   snapshot, the same for any number of ranks (DESIGN §4).
//! - `DIR/PREFIX.xdmf`, an XDMF 3 index over all snapshots written so far: a Temporal
//!   collection whose grid per time is a Spatial collection of the step's pieces, each a
//!   Uniform grid with Polyvertex topology (one vertex cell per particle), `pos` as
//!   Geometry (`GeometryType="XY"` in 2-D, `"XYZ"` in 3-D) and every other field as a
//!   node-centred Scalar or Vector attribute. Rank 0 rewrites it after every snapshot,
//!   from the pieces' lengths gathered from the ranks (no particle data), and it lists the
//!   snapshots of this run only.
//!
//! Checked with ParaView 5.11: both XDMF readers accept `XY` and set z = 0, so no padded
//! copy of 2-D positions is stored; 2-D vectors keep 2 components in the Xdmf3 readers
//! (padded to 3 by "Xdmf Reader"). ids are declared to XDMF as 8-byte `Int`, as the
//! readers take 8-byte `UInt` for 32-bit (see `xdmf.rs`).
//!
//! To look at a run in ParaView: File > Open `DIR/PREFIX.xdmf`, pick "Xdmf3 Reader S"
//! (`Xdmf3ReaderS`) or "Xdmf Reader", Apply; the time steps are the snapshots, and the
//! pieces of a time form one multi-block dataset (Merge Blocks makes it one point set).
//! Render as Points (or Point Gaussian) and colour by `p`, `vel` or `kind`. The pieces
//! open on their own in h5py (`h5py.File(path)["pos"][:]`) or h5dump;
//! `benches/snapshots.py` lists a run's steps and reads a step's pieces merged by id.
//!
//! The pieces are written by our own streaming HDF5 writer (`h5write.rs`): the file's
//! layout is fixed from the fields' shapes first, then each field is gathered into id
//! order a bounded chunk at a time as it is written, so writing a piece holds no copy of
//! the particle data (`hdf5_pure` reads the pieces back in the tests).
//!
//! Every file is replaced atomically ([`write_atomic`]): written to `NAME.tmp` in the same
//! directory, synced, then renamed over `NAME`, so a crash or a full disk never leaves a
//! half-written piece or index in place of a good one; the index lists a step only after
//! every rank's piece of it is in place.

mod atomic;
mod h5write;
mod snapshot;
mod xdmf;

pub use atomic::{write_atomic, write_atomic_with};
pub use snapshot::{POSITION_FIELD, Piece, SnapshotIndex, SnapshotWriter};

use std::path::PathBuf;

/// What can go wrong writing output.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write {}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("snapshots are 2-D or 3-D, not {0}-D")]
    Dimension(usize),
    #[error("snapshot time {0} is not finite")]
    Time(f64),
    #[error("no `{POSITION_FIELD}` field among the snapshot fields")]
    MissingPositions,
    #[error("field `{name}` has {components} components per particle in a {dim}-D run")]
    FieldDimension { name: String, components: usize, dim: usize },
    #[error("field `{name}` has {values} values, which does not fit {len} particles")]
    FieldLength { name: String, values: usize, len: usize },
    #[error("particle {index} is asked for in a snapshot of fields that hold {len}")]
    Order { index: usize, len: usize },
    #[error("{0} particles are more than one snapshot file can index")]
    TooManyParticles(usize),
    #[error("`{0}` is not a usable output name (letters, digits, `_`, `-`, `.` only)")]
    InvalidName(String),
    #[error("`{0}` is given twice, or is reserved (attributes `time`, `step`, `rank`, `ranks`; group `xdmf`)")]
    DuplicateName(String),
    #[error("piece lengths {lens:?} do not fit {ranks} ranks and this rank's piece of {len} particles")]
    Pieces { lens: Vec<usize>, ranks: usize, len: usize },
}
