//! SPH physics of eisph: particle storage, kernels, cell-linked neighbour search, the
//! stages of the stabilized explicit incompressible SPH step, boundaries, probes and
//! time-step control. Knows nothing of MPI or of the decomposition beyond "owned + halo".
//!
//! References: [A12] Asai, Aly, Sonoda, Sakai, J. Appl. Math. 2012, 139583;
//! [O17] Ogasawara, Asai, Furuichi, Nishiura, JSCE A2 73(2) I_397–I_404, 2017.

// Index loops over the D components of several vectors read more plainly than zips.
#![allow(clippy::needless_range_loop)]

pub mod boundary;
pub mod correction;
mod density_error;
pub mod error;
pub mod exchange;
pub mod fused;
pub mod geometry;
pub mod inflow;
pub mod isph;
pub mod kernel;
pub mod lattice;
pub(crate) mod masks;
pub mod neighbours;
pub mod outputs;
pub(crate) mod pairs;
pub mod params;
pub mod particles;
pub mod piston;
pub mod polygon;
pub mod probes;
pub mod resume;
pub mod shifting;
pub mod site;
pub mod solver;
pub mod stages;
pub mod subdomain;
pub mod sweeps;
mod tally;
pub mod tiles;
pub mod vector;
pub mod wcsph;

pub use error::{ExchangeError, SolverError};
pub use exchange::{Exchange, Field, Local};
pub use kernel::{Kernel, KernelKind};
pub use params::{Params, PressureModel, TimeStepPolicy};
pub use particles::{Kind, Particle, Particles};
pub use solver::{Solver, StepStats};
pub use stages::WallPressure;
pub use sweeps::{SweepCount, SweepPolicy};
pub use vector::Vector;
