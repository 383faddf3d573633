//! Snapshot output (HDF5 + XDMF).
//!
//! A run writes, into its output directory `DIR`:
//!
//! - `DIR/snapshots/PREFIX_000042.h5`, one HDF5 file per snapshot (the step zero-padded
//!   to six digits), with one dataset per particle field of
//!   [`Particles::fields`](eisph_physics::Particles::fields), named as the field:
//!   vectors (`pos`, `vel`) as `[N, dim]` f64, scalars (`rho`, `p`) as `[N]` f64, ids
//!   (`id`, `parent`) as `[N]` u64, and `kind` as `[N]` u8 (0 fluid, 1 wall, 2 dummy, also
//!   spelled out in its `values` attribute). The root group carries the attributes `time`
//!   [s] (f64), `step` (u64) and those the caller passes (`dx`, `h` [m], f64).
//!   A group `/xdmf` holds `vertices` ([N] u32 = 0..N-1), the Polyvertex connectivity
//!   the index needs, so that the root datasets are exactly the fields.
//! - `DIR/PREFIX.xdmf`, an XDMF 3 index over all snapshots written so far: a Temporal
//!   collection of Uniform grids, each with Polyvertex topology (one vertex cell per
//!   particle), `pos` as Geometry (`GeometryType="XY"` in 2-D, `"XYZ"` in 3-D) and every
//!   other field as a node-centred Scalar or Vector attribute. It is rewritten after every
//!   snapshot, and lists the snapshots of this writer only.
//!
//! Checked with ParaView 5.11: both XDMF readers accept `XY` and set z = 0, so no padded
//! copy of 2-D positions is stored; 2-D vectors keep 2 components in the Xdmf3 readers
//! (padded to 3 by "Xdmf Reader"). ids are declared to XDMF as 8-byte `Int`, as the
//! readers take 8-byte `UInt` for 32-bit (see `xdmf.rs`).
//!
//! To look at a run in ParaView: File > Open `DIR/PREFIX.xdmf`, pick "Xdmf3 Reader S"
//! (`Xdmf3ReaderS`) or "Xdmf Reader", Apply; the time steps are the snapshots. Render as
//! Points (or Point Gaussian) and colour by `p`, `vel` or `kind`. The HDF5 files open on
//! their own in h5py (`h5py.File(path)["pos"][:]`) or h5dump.
//!
//! Every file is replaced atomically ([`write_atomic`]): written to `NAME.tmp` in the same
//! directory, synced, then renamed over `NAME`, so a crash or a full disk never leaves a
//! half-written snapshot or index in place of a good one.

mod atomic;
mod snapshot;
mod xdmf;

pub use atomic::{write_atomic, write_atomic_with};
pub use snapshot::{POSITION_FIELD, SnapshotIndex, SnapshotWriter};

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
    #[error("{0} particles are more than one snapshot file can index")]
    TooManyParticles(usize),
    #[error("`{0}` is not a usable output name (letters, digits, `_`, `-`, `.` only)")]
    InvalidName(String),
    #[error("`{0}` is given twice, or is reserved (attributes `time`, `step`; group `xdmf`)")]
    DuplicateName(String),
}
