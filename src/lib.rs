//! eisph: stabilized explicit incompressible SPH for tsunami run-up and flooding.
//!
//! The binary (`src/main.rs`) is a thin CLI over this facade, which assembles a run from a
//! scene: scene → particles + geometry → solver → output, gauges and summary.

pub mod accounting;
pub mod balance;
pub mod check;
pub mod checkpoint;
pub mod compression;
pub mod containment;
pub mod driver;
pub mod faults;
pub mod gauges;
pub mod inflow;
pub mod inflow_spec;
pub mod output;
pub mod plot;
pub mod preflight;
pub mod pressure_error;
pub mod reference;
pub mod run;
pub mod scale;
pub mod scene;
pub mod setup;
pub mod signals;
pub mod stress;
pub mod study;
