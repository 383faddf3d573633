//! Tests of [`super`]: the probes of a subdomain against fields they must reproduce.

use super::*;
use crate::kernel::{Kernel, KernelKind};
use crate::neighbours::CellGrid;
use crate::particles::{Particle, Particles};
use crate::stages::WallPressure;

const DX: f64 = 0.01;
const RHO: f64 = 1000.0;
const G: f64 = 9.81;

fn constants(d: usize) -> Constants {
    let h = 1.4 * DX;
    Constants {
        kernel: Kernel::new(KernelKind::WendlandC2, h, d),
        mass: RHO * DX.powi(d as i32),
        rho0: RHO,
        nu: 1e-6,
        eta2: 0.01 * h * h,
        lap_scale: 1.0,
        a0: 0.0,
        alpha: 0.0,
        beta: 0.95,
        allow_negative_pressure: false,
        wall_pressure: WallPressure::Extrapolated,
        wall_gap: 0.5 * DX,
        wall_damping: 0.0,
        shifting: None,
        gradient: Default::default(),
        density_error_diffusion: 0.0,
        viscosity_in_correction: false,
        moving_walls: false,
    }
}

fn sample<const D: usize>(id: u64, kind: Kind, pos: Vector<D>, p: f64) -> Sample<D> {
    Sample { id, kind, pos, vel: Vector::ZERO, rho: RHO, p }
}

/// Still water of depth `h` in 2-D over x ∈ [0, w] (centres dx/2 inside), with a wall
/// at x = w made of `layers` columns of boundary particles behind it (the first a wall
/// layer at w + dx/2, dummies further out), every particle at ρ0 g (h − z).
fn still_water_against_wall(h: f64, w: f64, layers: usize) -> Vec<Sample<2>> {
    let mut out = Vec::new();
    let nz = (h / DX).round() as usize;
    let nx = (w / DX).round() as usize;
    let p = |z: f64| RHO * G * (h - z);
    for j in 0..nz {
        let z = (j as f64 + 0.5) * DX;
        for i in 0..nx {
            let x = (i as f64 + 0.5) * DX;
            out.push(sample(out.len() as u64, Kind::Fluid, Vector([x, z]), p(z)));
        }
        for l in 0..layers {
            let kind = if l == 0 { Kind::Wall } else { Kind::Dummy };
            let x = w + (l as f64 + 0.5) * DX;
            out.push(sample(out.len() as u64, kind, Vector([x, z]), p(z)));
        }
    }
    out
}

#[test]
fn hydrostatic_force_on_a_wall_is_rho_g_h2_over_2() {
    let c = constants(2);
    let h = 0.4;
    let s = canonical(still_water_against_wall(h, 0.3, 3));
    let f = structure_force(&s, &c);
    let want = 0.5 * RHO * G * h * h;
    println!("F = {:?} N/m, ρ g H²/2 = {want} N/m", f.0);
    assert!(f[0] > 0.0, "water on the wall's upstream face pushes +x");
    assert!((f[0] / want - 1.0).abs() < 0.03, "Fx = {} against {want}", f[0]);
    assert!(f[1].abs() < 0.03 * want, "Fz = {}", f[1]);
    // no fluid, no force; a structure without pressure feels none
    let dry: Vec<_> = s.iter().filter(|x| x.kind != Kind::Fluid).copied().collect();
    assert_eq!(structure_force(&dry, &c), Vector::ZERO);
    let calm: Vec<_> = s.iter().map(|x| Sample { p: 0.0, ..*x }).collect();
    assert_eq!(structure_force(&calm, &c), Vector::ZERO);
}

#[test]
fn force_of_a_mirrored_set_is_mirrored() {
    let c = constants(2);
    let s = still_water_against_wall(0.2, 0.2, 3);
    let mirrored: Vec<_> = s.iter().map(|x| Sample { pos: Vector([-x.pos[0], x.pos[1]]), ..*x }).collect();
    let (f, g) = (structure_force(&s, &c), structure_force(&mirrored, &c));
    assert!((f[0] + g[0]).abs() <= 1e-9 * f[0].abs(), "{f:?} against {g:?}");
    assert!(g[0] < 0.0);
}

#[test]
fn velocity_is_the_shepard_mean_and_zero_when_dry() {
    let c = constants(3);
    let mut s = Vec::new();
    for (i, x) in [-0.5, 0.0, 0.5].iter().enumerate() {
        let mut a = sample(i as u64, Kind::Fluid, Vector([x * DX, 0.0, 0.0]), 0.0);
        a.vel = Vector([1.0, -2.0, 0.5]);
        s.push(a);
    }
    s.push(Sample { vel: Vector([9.0, 9.0, 9.0]), ..sample(7, Kind::Wall, Vector([0.0, 0.0, DX]), 0.0) });
    let u = velocity_at(&s, &c, Vector([0.1 * DX, 0.0, 0.0]));
    for (k, want) in [1.0, -2.0, 0.5].iter().enumerate() {
        assert!((u[k] - want).abs() < 1e-12, "{u:?}: wall particles are not fluid");
    }
    assert_eq!(velocity_at(&s, &c, Vector([1.0, 0.0, 0.0])), Vector::ZERO);
}

#[test]
fn sensor_face_points_are_on_the_face_and_centred() {
    let n = Vector([-1.0, 0.0, 0.0]);
    let x = Vector([2.0, 0.5, 0.1]);
    let face = sensor_face(x, n, 0.009);
    assert_eq!(face.len(), 19);
    let mut mean = Vector::ZERO;
    for &f in &face {
        assert!((f - x).dot(n).abs() < 1e-15, "{f:?} off the face");
        assert!((f - x).norm() <= 0.0045 + 1e-15);
        mean += f * (1.0 / 19.0);
    }
    assert!((mean - x).norm() < 1e-12, "{mean:?}");
    let line = sensor_face(Vector([0.0, 0.1]), Vector([0.0, 1.0]), 0.013);
    assert_eq!(line.len(), 13);
    assert!(line.iter().all(|p| p[1] == 0.1) && (line[0][0].abs() - 0.006).abs() < 1e-12);
}

#[test]
fn sensor_reads_only_the_fluid_in_front_and_averages_a_gradient() {
    let c = constants(2);
    // fluid left of x = 0 at 100 Pa, "fluid" right of it at 1 Pa behind the sensor
    let mut s = Vec::new();
    for i in -4..4 {
        for j in -4..=4 {
            let pos = Vector([(i as f64 + 0.5) * DX, j as f64 * DX]);
            s.push(sample(s.len() as u64, Kind::Fluid, pos, if i < 0 { 100.0 } else { 1.0 }));
        }
    }
    let n = Vector([-1.0, 0.0]);
    let p = sensor_pressure(&s, &c, Vector::ZERO, n, 0.0);
    assert!((p - 100.0).abs() < 1e-9, "{p}");
    assert!(pressure_at(&s, &c, Vector::ZERO) < 60.0, "the two-sided point value mixes both");
    // a linear pressure along the face averages to its centre value, a dry half reads 0
    let lin: Vec<_> = s.iter().map(|x| Sample { p: 50.0 + 1000.0 * x.pos[1], ..*x }).collect();
    let p = sensor_pressure(&lin, &c, Vector::ZERO, n, 0.02);
    assert!((p - 50.0).abs() < 1e-9, "{p}");
    let wet_below: Vec<_> = lin.iter().filter(|x| x.pos[1] < -0.5 * DX).copied().collect();
    let far = sensor_pressure(&wet_below, &c, Vector([0.0, 0.05]), n, 0.02);
    assert_eq!(far, 0.0);
}

#[test]
fn flow_depth_stops_at_the_ceiling_and_is_zero_when_dry() {
    let c = constants(2);
    let mut s = Vec::new();
    // a layer 0.1 m deep on a bed at z = 0.2, and water on a slab from 0.5 to 0.6
    for (z0, z1) in [(0.2, 0.3), (0.5, 0.6)] {
        let n = ((z1 - z0) / DX).round() as usize;
        for j in 0..n {
            for i in -3..=3 {
                let pos = Vector([i as f64 * DX, z0 + (j as f64 + 0.5) * DX]);
                s.push(sample(s.len() as u64, Kind::Fluid, pos, 0.0));
            }
        }
    }
    let d = flow_depth(&s, &c, Vector::ZERO, (0.2, 0.45), DX / 4.0);
    assert!((d - 0.1).abs() < 0.5 * DX, "depth {d}");
    let whole = flow_depth(&s, &c, Vector::ZERO, (0.2, 1.0), DX / 4.0);
    assert!((whole - 0.4).abs() < 0.5 * DX, "without a ceiling the slab's water counts: {whole}");
    assert_eq!(flow_depth(&s, &c, Vector([1.0, 0.0]), (0.2, 0.45), DX / 4.0), 0.0);
}

fn subdomain(raw: &[(Kind, [f64; 2])]) -> Subdomain<2> {
    let mut ps = Particles::default();
    for (id, (kind, x)) in raw.iter().enumerate() {
        let id = id as u64;
        ps.push(Particle { id, kind: *kind, pos: Vector(*x), vel: Vector::ZERO, rho: RHO, p: 0.0, parent: id });
    }
    let grid = CellGrid::covering(Vector::ZERO, 0.1, Vector([-0.2, -0.2]), Vector([1.0, 1.0]));
    let mut s = Subdomain::new(ps, grid);
    s.rebuild(0.01);
    s
}

#[test]
fn run_up_and_plan_cells_reduce_over_their_region() {
    let raw = [
        (Kind::Fluid, [0.15, 0.30]),
        (Kind::Fluid, [0.35, 0.42]),
        (Kind::Fluid, [0.55, 0.60]),
        (Kind::Wall, [0.35, 0.20]),
        (Kind::Wall, [0.31, 0.25]),
        (Kind::Dummy, [0.33, 0.10]),
    ];
    let sub = subdomain(&raw);
    let (lo, hi) = (Vector([0.1, 0.0]), Vector([0.5, 0.0]));
    assert_eq!(highest_in(&sub, lo, hi), Some((0.42, 0.35)));
    assert_eq!(highest_in(&sub, Vector([0.7, 0.0]), Vector([0.9, 0.0])), None);
    let grid = PlanGrid::covering(Vector([0.1, 0.0]), Vector([0.45, 0.0]), 0.1);
    assert_eq!(grid.dims, [4, 1]);
    let cells = plan_cells(&sub, &grid);
    assert_eq!(cells[0].0, 0.30);
    assert!(cells[0].1.is_nan() && cells[1].0.is_nan() && cells[1].1.is_nan());
    assert_eq!(cells[2], (0.42, 0.20), "the dummy is not ground");
    assert_eq!(grid.index(Vector([0.55, 0.0])), None);
}

#[test]
fn box_region_takes_the_structure_and_the_fluid_near_it() {
    let raw = [
        (Kind::Wall, [0.50, 0.05]),
        (Kind::Dummy, [0.52, 0.05]),
        (Kind::Wall, [0.70, 0.05]),
        (Kind::Fluid, [0.48, 0.05]),
        (Kind::Fluid, [0.30, 0.05]),
    ];
    let sub = subdomain(&raw);
    let c = constants(2);
    let got = canonical(near(&sub, &c, Region::Box(Vector([0.495, 0.0]), Vector([0.6, 0.1]))));
    assert_eq!(got.iter().map(|s| s.id).collect::<Vec<_>>(), [0, 1, 3]);
    let ball = canonical(near(&sub, &c, Region::Ball(Vector([0.3, 0.05]), 0.15)));
    assert_eq!(ball.iter().map(|s| s.id).collect::<Vec<_>>(), [4], "fluid only");
}
