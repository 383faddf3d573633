//! The cost model applied to the seed's run [M]: the Fukushima Daiichi site, 326 m × 537 m
//! in plan, 0.30 m particles, 100 M particles (53 M at the start, the rest walls made as
//! the water arrives), Δt = 0.0005 s, 100 subdomains on 50 nodes.
//!
//! Assumptions, stated in projection.md with the figures:
//! - the slice grid cuts the plan into 10 columns × 10 pieces, each 32.6 m × 53.7 m, every
//!   subdomain with 8 neighbours (4 faces, 4 corners) and a halo of thickness r_c = 2h
//!   (h = the measured scene's h/dx × 0.30 m) along its faces, the particles spread evenly
//!   over the plan (N / area per m² of plan, over the whole depth);
//! - nodes of 2 × 32 cores, 2 ranks per node of 32 threads each; InfiniBand HDR between
//!   nodes, 1.5 µs latency and 12 GB/s per link (the measured packing cost per byte kept);
//! - 50 M of the particles are fluid; the rest are boundary particles, one wall particle to
//!   two dummies (three layers, the surface one solved), all near water (made only where it
//!   arrives), so the work per rank is [`super::runs::work`] of those counts over the ranks;
//! - the per-particle cost, thread efficiency per doubling, bytes per halo particle,
//!   messages per neighbour and memory per particle are this study's measurements (of its
//!   scene on this machine), the thread efficiency extrapolated from its measured
//!   doublings to 32 threads, the measured efficiency of two ranks sharing a machine applied
//!   once (two ranks share a node);
//! - at set-up every rank builds the whole initial state (53 M particles, their fields
//!   only) before it keeps its own: that transient is reported beside the steady memory;
//! - the balancer keeps the slowest rank at the mean; without it the slowest rank holds
//!   twice the mean (the water covers part of the plan only).

use super::Row;
use super::model::{Breakdown, Model, Network, Point};
use serde::Serialize;

/// The seed's run.
pub const PARTICLES: f64 = 100e6;
pub const PARTICLES_AT_START: f64 = 53e6;
/// Fluid particles (assumed: the growth from 53 M to 100 M is walls).
pub const FLUID: f64 = 50e6;
pub const SUBDOMAINS: usize = 100;
pub const NODES: usize = 50;
pub const CORES_PER_NODE: usize = 64;
pub const DX_M: f64 = 0.30;
pub const DT_S: f64 = 0.0005;
/// Plan of the site [m].
pub const PLAN_M: [f64; 2] = [326.0, 537.0];
/// Columns × pieces of the slice grid.
pub const SPLIT: [usize; 2] = [10, 10];
pub const NEIGHBOURS: f64 = 8.0;
/// InfiniBand HDR.
pub const LATENCY_S: f64 = 1.5e-6;
pub const BANDWIDTH_BYTES_PER_S: f64 = 12e9;
/// Slowest rank over the mean without the balancer.
pub const UNBALANCED: f64 = 2.0;

/// One projected case.
#[derive(Clone, Debug, Serialize)]
pub struct Case {
    pub name: String,
    pub owned_per_rank: f64,
    /// The slowest rank's work in fluid-particle equivalents.
    pub load_per_rank: f64,
    pub halo_per_rank: f64,
    pub messages_per_step: f64,
    pub bytes_per_step: f64,
    pub model: Breakdown,
    pub s_per_step: f64,
    pub s_per_simulated_s: f64,
    pub memory_per_node_bytes: Option<f64>,
    /// Memory per node held for a moment while the run is set up, besides the rank's own
    /// particles: every rank builds the fields of the whole initial state
    /// ([`crate::setup::build`]) before it keeps its subdomain's particles.
    pub setup_memory_per_node_bytes: Option<f64>,
}

/// The projection and the measured figures it used.
#[derive(Clone, Debug, Serialize)]
pub struct Projection {
    pub threads_per_rank: usize,
    pub thread_efficiency: f64,
    pub h_m: f64,
    pub halo_over_owned: f64,
    pub bytes_per_halo_particle: f64,
    /// Whether bytes per halo particle came from measured halo counts (else assumed as
    /// two packed particles a step: a rebuild plus the field updates).
    pub bytes_per_halo_measured: bool,
    pub messages_per_neighbour: f64,
    pub memory_per_particle_bytes: Option<f64>,
    /// Bytes per particle of the particle fields alone (what the set-up holds of every
    /// particle of the scene, on every rank), from the same measurement.
    pub field_bytes_per_particle: Option<f64>,
    pub cases: Vec<Case>,
}

/// Projects `model`, with the measured `rows`' traffic and memory, to the seed's run.
pub fn project(model: &Model, rows: &[Row], h_over_dx: f64) -> Projection {
    let ranks_per_node = SUBDOMAINS / NODES;
    let threads = CORES_PER_NODE / ranks_per_node;
    let h = h_over_dx * DX_M;
    let rc = 2.0 * h;
    let multi: Vec<&Row> = rows.iter().filter(|r| r.figures.ranks > 1).collect();
    let measured_halo = multi
        .iter()
        .filter_map(|r| Some(r.figures.rank_bytes_per_step / r.figures.max_halo.filter(|h| *h > 0.0)?))
        .reduce(f64::max);
    let bytes_per_halo = measured_halo.unwrap_or(2.0 * model.network.particle_bytes);
    let messages_per_neighbour = multi
        .iter()
        .filter_map(|r| r.figures.messages_per_neighbour)
        .reduce(f64::max)
        .or_else(|| {
            multi.iter().filter(|r| r.figures.ranks == 2).map(|r| r.figures.rank_messages_per_step).reduce(f64::max)
        })
        .unwrap_or(20.0);
    let memory = rows.iter().filter(|r| r.figures.ranks == 1).find_map(|r| r.figures.bytes_per_particle());
    let fields = rows.iter().filter(|r| r.figures.ranks == 1).find_map(|r| r.figures.field_bytes_per_particle());
    // one subdomain's plan and the particles per m² of plan
    let (w, l) = (PLAN_M[0] / SPLIT[0] as f64, PLAN_M[1] / SPLIT[1] as f64);
    let halo_area = 2.0 * (w + l) * rc + 4.0 * rc * rc;
    let network = Network { latency_s: LATENCY_S, bandwidth_bytes_per_s: Some(BANDWIDTH_BYTES_PER_S), ..model.network };
    let seed = Model { network, ..model.clone() };
    let case = |name: &str, particles: f64, slowest: f64| {
        let owned = particles / SUBDOMAINS as f64 * slowest;
        let boundary = (particles - FLUID).max(0.0);
        let load = super::runs::work(FLUID, boundary / 3.0, 2.0 * boundary / 3.0) / SUBDOMAINS as f64 * slowest;
        let per_m2 = particles / (PLAN_M[0] * PLAN_M[1]);
        let halo = per_m2 * halo_area;
        let p = Point {
            ranks: SUBDOMAINS,
            ranks_per_node,
            threads,
            cores: CORES_PER_NODE,
            load,
            messages_per_step: NEIGHBOURS * messages_per_neighbour,
            bytes_per_step: halo * bytes_per_halo,
            migrated_per_step: 0.0,
            s_per_step: 0.0,
        };
        let b = seed.predict(&p);
        Case {
            name: name.to_string(),
            owned_per_rank: owned,
            load_per_rank: load,
            halo_per_rank: halo,
            messages_per_step: p.messages_per_step,
            bytes_per_step: p.bytes_per_step,
            model: b,
            s_per_step: b.total(),
            s_per_simulated_s: b.total() / DT_S,
            memory_per_node_bytes: memory.map(|m| ranks_per_node as f64 * (owned + halo) * m),
            setup_memory_per_node_bytes: fields.map(|f| ranks_per_node as f64 * PARTICLES_AT_START * f),
        }
    };
    let halo_over_owned = (PARTICLES / (PLAN_M[0] * PLAN_M[1])) * halo_area / (PARTICLES / SUBDOMAINS as f64);
    Projection {
        threads_per_rank: threads,
        thread_efficiency: model.thread_efficiency(threads),
        h_m: h,
        halo_over_owned,
        bytes_per_halo_particle: bytes_per_halo,
        bytes_per_halo_measured: measured_halo.is_some(),
        messages_per_neighbour,
        memory_per_particle_bytes: memory,
        field_bytes_per_particle: fields,
        cases: vec![
            case("100 M particles, balanced (slowest rank = mean)", PARTICLES, 1.0),
            case("53 M at the start: expanding grid, walls not yet made", PARTICLES_AT_START, 1.0),
            case("100 M, no balancer (slowest rank 2 × mean, assumed)", PARTICLES, UNBALANCED),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seed_projection_scales_with_particles_per_rank() {
        let network =
            Network { latency_s: 1e-5, bandwidth_bytes_per_s: None, pack_s_per_byte: 1e-10, particle_bytes: 81.0 };
        let model = Model {
            particle_s: 1e-6,
            thread_efficiency_per_doubling: 0.9,
            rank_efficiency_per_doubling: 0.8,
            network,
            fitted_on: 1,
        };
        let p = project(&model, &[], 1.3);
        assert_eq!(p.threads_per_rank, 32);
        assert!((p.thread_efficiency - 0.9f64.powi(5)).abs() < 1e-12);
        let [full, start, unbalanced] = &p.cases[..] else { panic!("three cases") };
        // compute: 0.5 M fluid, 166 667 wet walls, 333 333 dummies per rank, 1 µs per
        // fluid-particle-step over 32 threads at 0.9⁵, two ranks sharing a node at 0.8
        let load = 0.5e6 + 0.78 * 1e6 / 6.0 + 0.01 * 1e6 / 3.0;
        assert!((full.load_per_rank - load).abs() < 1e-6, "{full:?}");
        assert!((full.model.compute - load * 1e-6 / (32.0 * 0.9f64.powi(5) * 0.8)).abs() < 1e-9, "{full:?}");
        assert!((start.load_per_rank - (0.5e6 + 0.78 * 1e4 + 0.01 * 2e4)).abs() < 1e-6, "{start:?}");
        assert!((unbalanced.model.compute / full.model.compute - 2.0).abs() < 1e-9);
        // the halo of a 32.6 m × 53.7 m subdomain 0.78 m thick, over 1 M owned
        let rc = 0.78;
        let expected = 1e8 / (326.0 * 537.0) * (2.0 * (32.6 + 53.7) * rc + 4.0 * rc * rc) / 1e6;
        assert!((p.halo_over_owned - expected).abs() < 1e-12);
        assert!(full.s_per_simulated_s > 0.0 && (full.s_per_simulated_s - full.s_per_step * 2000.0).abs() < 1e-9);
    }
}
