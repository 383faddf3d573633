//! What a scaling study writes: scale.csv (one row per run), scale.md (the same as a
//! table, with the ping-pong and the model), scale.json (everything), scaling.png
//! (speed-up, efficiency and the step's time split against cores, measured and modelled)
//! and projection.md (the seed's run).

use super::{Row, ScaleError, Study};
use crate::output::write_atomic;
use crate::plot::{Figure, Series, write_panels};
use std::fmt::Write as _;
use std::path::Path;

/// The columns of scale.csv, in order.
pub const COLUMNS: [&str; 22] = [
    "label",
    "backend",
    "ranks",
    "threads",
    "cores",
    "particles",
    "particles_per_core",
    "steps",
    "wall_s",
    "s_per_step",
    "speedup",
    "efficiency",
    "compute_s",
    "halo_wait_s",
    "migration_s",
    "balance_s",
    "halo_over_owned",
    "bytes_per_step",
    "messages_per_step",
    "model_s_per_step",
    "model_error",
    "fitted",
];

fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, |x| format!("{x:.6e}"))
}

/// Writes every file of `study` into `out`.
pub(super) fn write(out: &Path, study: &Study) -> Result<(), ScaleError> {
    write_atomic(&out.join("scale.csv"), csv(study).as_bytes())?;
    write_atomic(&out.join("scale.md"), markdown(study).as_bytes())?;
    let json = serde_json::to_string_pretty(study).map_err(|e| ScaleError::Summary(format!("scale.json: {e}")))?;
    write_atomic(&out.join("scale.json"), json.as_bytes())?;
    write_atomic(&out.join("projection.md"), projection(study).as_bytes())?;
    plot(&out.join("scaling.png"), study)
}

/// scale.csv. Messages and bytes are the busiest rank's per step; the time split is the
/// run's (the most of any rank per part), empty where the run did not report it.
pub fn csv(study: &Study) -> String {
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for r in &study.rows {
        let f = &r.figures;
        let split = f.split;
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{:.1},{},{:.6},{:.6e},{:.4},{:.4},{},{},{},{},{},{:.1},{:.2},{:.6e},{:.4},{}",
            r.label,
            f.backend,
            f.ranks,
            f.threads,
            r.cores,
            f.particles,
            f.particles as f64 / r.cores as f64,
            f.steps,
            f.wall_s,
            f.s_per_step,
            r.speedup,
            r.efficiency,
            opt(split.map(|s| s.compute)),
            opt(split.map(|s| s.halo_wait)),
            opt(split.map(|s| s.migration)),
            opt(split.map(|s| s.balance)),
            opt(f.halo_over_owned),
            f.rank_bytes_per_step,
            f.rank_messages_per_step,
            r.model.total(),
            r.model_error,
            r.fitted,
        );
    }
    s
}

fn ms(s: f64) -> String {
    format!("{:.3}", s * 1e3)
}

/// scale.md: the runs, the ping-pong, the model.
pub fn markdown(study: &Study) -> String {
    let mut s = String::new();
    let kind = if study.weak { "weak" } else { "strong" };
    let _ = writeln!(s, "# Scaling of {} ({kind}, {})\n", study.scene, study.backend);
    let _ = writeln!(
        s,
        "| run | ranks × threads | particles | per core | ms/step | speed-up | efficiency | compute ms | halo wait ms | migration ms | balance ms | halo/owned | model ms | model error | fitted |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &study.rows {
        let f = &r.figures;
        let part = |g: fn(&super::runs::Split) -> f64| f.split.as_ref().map_or("–".into(), |x| ms(g(x)));
        let _ = writeln!(
            s,
            "| {} | {} × {} | {} | {:.0} | {} | {:.2} | {:.0} % | {} | {} | {} | {} | {} | {} | {:+.1} % | {} |",
            r.label,
            f.ranks,
            f.threads,
            f.particles,
            f.particles as f64 / r.cores as f64,
            ms(f.s_per_step),
            r.speedup,
            100.0 * r.efficiency,
            part(|x| x.compute),
            part(|x| x.halo_wait),
            part(|x| x.migration),
            part(|x| x.balance),
            f.halo_over_owned.map_or("–".into(), |h| format!("{h:.3}")),
            ms(r.model.total()),
            100.0 * r.model_error,
            if r.fitted { "yes" } else { "no" },
        );
    }
    let p = &study.pingpong;
    let _ = writeln!(
        s,
        "\nPing-pong ({}, median of {}): latency {:.2} µs, bandwidth {}, packing {:.3} ns/byte.",
        p.backend,
        p.repeats,
        p.latency_s * 1e6,
        p.bandwidth_bytes_per_s.map_or("unlimited (no copy)".into(), |b| format!("{:.2} GB/s", b * 1e-9)),
        p.pack_s_per_byte * 1e9
    );
    let m = &study.model;
    let origin = match &study.model_from {
        Some(dir) => format!("Model of the study in {dir} (fitted there to {} run(s), none of these)", m.fitted_on),
        None => format!("Model fitted to {} run(s) of 1 × T and 2 × 1", m.fitted_on),
    };
    let _ = writeln!(
        s,
        "{origin}: {:.4} µs per fluid-particle-step on one thread, thread efficiency {:.3} and rank efficiency {:.3} per doubling; {} cores on this machine. Largest error on runs it was not fitted to: {}.",
        m.particle_s * 1e6,
        m.thread_efficiency_per_doubling,
        m.rank_efficiency_per_doubling,
        study.machine_cores,
        study.worst_unfitted_error().map_or("none (no such run)".into(), |e| format!("{:.1} %", 100.0 * e.abs()))
    );
    s
}

/// projection.md: the seed's run, its figures and assumptions.
pub fn projection(study: &Study) -> String {
    use super::projection as seed;
    let p = &study.projection;
    let mut s = String::new();
    let _ = writeln!(s, "# Projection to the seed's run\n");
    let _ = writeln!(
        s,
        "{} M particles (3-D), {} subdomains on {} nodes ({} ranks per node, {} threads each of {} cores per node), dx = {} m, dt = {} s ({:.0} steps per simulated second). Model fitted to {} ({}).\n",
        seed::PARTICLES * 1e-6,
        seed::SUBDOMAINS,
        seed::NODES,
        seed::SUBDOMAINS / seed::NODES,
        p.threads_per_rank,
        seed::CORES_PER_NODE,
        seed::DX_M,
        seed::DT_S,
        1.0 / seed::DT_S,
        study.scene,
        study.backend
    );
    let _ = writeln!(
        s,
        "| case | owned per rank | work per rank | halo per rank | compute ms | halo ms | collectives ms | ms per step | s per simulated s | memory per node | set-up transient per node |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|");
    for c in &p.cases {
        let _ = writeln!(
            s,
            "| {} | {:.0} | {:.0} | {:.0} | {} | {} | {} | {} | {:.1} | {} | {} |",
            c.name,
            c.owned_per_rank,
            c.load_per_rank,
            c.halo_per_rank,
            ms(c.model.compute),
            ms(c.model.halo + c.model.migration),
            ms(c.model.collective),
            ms(c.s_per_step),
            c.s_per_simulated_s,
            gib(c.memory_per_node_bytes),
            gib(c.setup_memory_per_node_bytes),
        );
    }
    let _ = writeln!(s, "\nAssumptions:\n");
    let lines = [
        format!(
            "Domain: the site's plan {} m × {} m cut {} × {} by the slice grid (subdomains {:.1} m × {:.1} m), particles spread evenly over the plan and the whole depth; {} neighbours per subdomain.",
            seed::PLAN_M[0],
            seed::PLAN_M[1],
            seed::SPLIT[0],
            seed::SPLIT[1],
            seed::PLAN_M[0] / seed::SPLIT[0] as f64,
            seed::PLAN_M[1] / seed::SPLIT[1] as f64,
            seed::NEIGHBOURS
        ),
        format!(
            "Halo: a layer r_c = 2h = {:.2} m thick along the faces (h = {:.3} m, the scene's h/dx at 0.30 m): {:.1} % of the owned particles.",
            2.0 * p.h_m,
            p.h_m,
            100.0 * p.halo_over_owned
        ),
        format!(
            "Traffic: {:.0} bytes per halo particle per step ({}), {:.1} messages per neighbour per step (measured).",
            p.bytes_per_halo_particle,
            if p.bytes_per_halo_measured { "measured" } else { "assumed: two packed particles, no halo count in the summaries" },
            p.messages_per_neighbour
        ),
        format!(
            "Network: InfiniBand HDR, {} µs latency, {} GB/s per link; packing {:.3} ns/byte as measured here.",
            seed::LATENCY_S * 1e6,
            seed::BANDWIDTH_BYTES_PER_S * 1e-9,
            study.model.network.pack_s_per_byte * 1e9
        ),
        format!(
            "Compute: {:.4} µs per fluid-particle-step on one core of this machine for this scene; thread efficiency {:.3} per doubling extrapolated to {} threads ({:.2}); two ranks sharing a node keep {:.3} (measured as 2 × 1 here).",
            study.model.particle_s * 1e6,
            study.model.thread_efficiency_per_doubling,
            p.threads_per_rank,
            p.thread_efficiency,
            study.model.rank_efficiency_per_doubling
        ),
        format!(
            "Memory: {} per particle (owned and halo), two ranks per node. At set-up every rank first builds the whole initial state ({} M particles, their fields at {} per particle) and then keeps its own: the set-up column is that transient, held once at the start besides the rank's own particles; a set-up that builds each rank's region only would remove it.",
            p.memory_per_particle_bytes.map_or("unknown".into(), |b| format!("{b:.0} bytes")),
            seed::PARTICLES_AT_START * 1e-6,
            p.field_bytes_per_particle.map_or("unknown".into(), |b| format!("{b:.0} bytes"))
        ),
        format!(
            "Particles: {} M fluid (assumed); the boundary particles one wall to two dummies, all wet; work per rank in fluid-particle equivalents (wet wall {:.2}, dummy {:.2}).",
            seed::FLUID * 1e-6,
            super::runs::work(0.0, 1.0, 0.0),
            super::runs::work(0.0, 0.0, 1.0)
        ),
        "Expanding grid: at the start 53 M particles (walls made only where the water arrives), the compute and memory of the slowest rank scale with its particles; the halo with the particles over the plan.".to_string(),
        format!(
            "Balancer: keeps the slowest rank at the mean; without it the water covers part of the plan and the slowest rank holds {} × the mean (assumed), which multiplies the compute.",
            seed::UNBALANCED
        ),
    ];
    for l in lines {
        let _ = writeln!(s, "- {l}");
    }
    s
}

/// (cores, y) of the rows of one family: the threads of one rank, or the ranks of one
/// thread each; rows of both many ranks and threads form a third.
fn families(rows: &[Row]) -> Vec<(&'static str, Vec<&Row>)> {
    let pick = |f: fn(&Row) -> bool| rows.iter().filter(|r| f(r)).collect::<Vec<_>>();
    let out = vec![
        ("threads of 1 rank", pick(|r| r.figures.ranks == 1)),
        ("ranks of 1 thread", pick(|r| r.figures.threads == 1)),
        ("ranks × threads", pick(|r| r.figures.ranks > 1 && r.figures.threads > 1)),
    ];
    out.into_iter().filter(|(_, v)| !v.is_empty()).collect()
}

fn plot(path: &Path, study: &Study) -> Result<(), ScaleError> {
    let base = study.rows.iter().find(|r| r.figures.ranks == 1 && r.figures.threads == 1);
    let (t1, n1) = base.map_or((1.0, 1.0), |r| (r.figures.s_per_step, r.figures.particles as f64));
    // the model's speed-up of a row, defined as the measured one is
    let model_speedup = |r: &Row| {
        let n = r.cores as f64;
        if study.weak {
            n * (t1 / n1) / (n * r.model.total() / r.figures.particles as f64)
        } else {
            t1 / r.model.total()
        }
    };
    let kind = if study.weak { "weak" } else { "strong" };
    let name = Path::new(&study.scene).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let max_cores = study.rows.iter().map(|r| r.cores).max().unwrap_or(1) as f64;
    let mut speed =
        Figure::new(format!("{name}: {kind} scaling ({})", study.backend), "cores (ranks × threads)", "speed-up")
            .with_series(Series::line("ideal", vec![(1.0, 1.0), (max_cores, max_cores)]));
    let mut eff = Figure::new(format!("{name}: efficiency"), "cores (ranks × threads)", "efficiency")
        .with_series(Series::line("ideal", vec![(1.0, 1.0), (max_cores, 1.0)]));
    for (label, rows) in families(&study.rows) {
        let pts = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| (r.cores as f64, f(r))).collect::<Vec<_>>();
        speed = speed
            .with_series(Series::markers(format!("measured, {label}"), pts(&|r| r.speedup)))
            .with_series(Series::line(format!("model, {label}"), pts(&model_speedup)));
        eff = eff
            .with_series(Series::markers(format!("measured, {label}"), pts(&|r| r.efficiency)))
            .with_series(Series::line(format!("model, {label}"), pts(&|r| model_speedup(r) / r.cores as f64)));
    }
    // the time split of a step, one x per run in the order of the table
    let at = |f: &dyn Fn(&Row) -> Option<f64>| {
        study.rows.iter().enumerate().filter_map(|(k, r)| Some(((k + 1) as f64, 1e3 * f(r)?))).collect::<Vec<_>>()
    };
    let labels: Vec<&str> = study.rows.iter().map(|r| r.label.as_str()).collect();
    let mut split =
        Figure::new(format!("time per step by part, runs {} in order", labels.join(", ")), "run", "time per step [ms]")
            .with_series(Series::markers("measured step", at(&|r| Some(r.figures.s_per_step))))
            .with_series(Series::line("model step", at(&|r| Some(r.model.total()))))
            .with_series(Series::line("model compute", at(&|r| Some(r.model.compute))))
            .with_series(Series::line(
                "model halo + migration + collectives",
                at(&|r| Some(r.model.halo + r.model.migration + r.model.collective)),
            ));
    for (name, part) in [
        ("measured compute", (|s: &super::runs::Split| s.compute) as fn(&super::runs::Split) -> f64),
        ("measured halo wait", |s| s.halo_wait),
        ("measured migration", |s| s.migration),
        ("measured balance", |s| s.balance),
    ] {
        let pts = at(&|r| r.figures.split.as_ref().map(part));
        if !pts.is_empty() {
            split = split.with_series(Series::markers(name, pts));
        }
    }
    write_panels(path, &[speed, eff, split])?;
    Ok(())
}

/// `bytes` in GiB, or "unknown".
fn gib(bytes: Option<f64>) -> String {
    bytes.map_or("unknown".into(), |b| format!("{:.2} GiB", b / (1u64 << 30) as f64))
}
