//! The parameters of a run and the time-step policy (DESIGN §3): what a scene sets, and the
//! stage constants derived from it.

use crate::kernel::{Kernel, KernelKind};
use crate::shifting::{ShiftConstants, Shifting};
use crate::stages::{self, Constants, PressureGradient, WallPressure, Wcsph};
use serde::{Deserialize, Serialize};

/// How Δt is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum TimeStepPolicy {
    Fixed {
        dt: f64,
    },
    /// Δt = min(C_cfl h/|u|max, C_ν h²/ν, C_a √(h/|a|max), Δt_max).
    Adaptive {
        cfl: f64,
        viscous: f64,
        force: f64,
        dt_max: f64,
    },
}

/// How the pressure is found each step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum PressureModel {
    /// Explicit Jacobi sweeps of the stabilised Poisson equation ([O17]), as many as
    /// [`crate::sweeps::SweepPolicy`] says.
    Eisph,
    /// The same equation solved to a relative residual by BiCGStab ([A12]).
    Isph { tolerance: f64, max_iterations: usize },
    /// Weakly compressible SPH: Tait equation of state p = B((ρ/ρ0)^γ − 1), B = c0² ρ0/γ,
    /// continuity density with δ-SPH diffusion (Molteni & Colagrossi 2009), Monaghan
    /// artificial viscosity; Δt also ≤ `acoustic_cfl` h/(c0 + |u|max).
    Wcsph { sound_speed: f64, gamma: f64, delta: f64, artificial_viscosity: f64, acoustic_cfl: f64 },
}

/// Physical and numerical parameters of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Particle spacing dx [m].
    pub dx: f64,
    /// Smoothing length over particle spacing.
    pub h_over_dx: f64,
    pub kernel: KernelKind,
    /// Reference density ρ0 [kg/m³].
    pub rho0: f64,
    /// Kinematic viscosity ν [m²/s].
    pub nu: f64,
    /// Gravity magnitude [m/s²], acting along −vertical.
    pub gravity: f64,
    /// Settling time over which gravity is ramped in [s] (0: none).
    pub gravity_ramp: f64,
    /// Density-invariance relaxation α.
    pub alpha: f64,
    /// Free-surface threshold β on ⟨ρ⟩/ρ0.
    pub beta: f64,
    /// Explicit pressure sweeps per step (K), or their cap under `sweep_tolerance`.
    pub sweeps: usize,
    /// EISPH: sweep until a sweep's max |Δp| over max |p| is at most this
    /// ([`crate::sweeps`]); none: always `sweeps`.
    #[serde(default)]
    pub sweep_tolerance: Option<f64>,
    pub pressure: PressureModel,
    pub wall_pressure: WallPressure,
    /// θ of extrapolated walls ([`stages::mirror_acceleration`]).
    pub wall_damping: f64,
    pub allow_negative_pressure: bool,
    /// Normalise W, ∇W and the Laplacian on the rest lattice ([`crate::lattice`]).
    pub lattice_normalisation: bool,
    /// Let missing kernel support at a free surface act as zero-pressure neighbours in the
    /// pressure sweep (denominator max(Σa, A0), see [`crate::stages`]).
    pub ghost_surface: bool,
    /// Particle shifting in the correction ([`crate::shifting`]; none: off).
    #[serde(default)]
    pub shifting: Option<Shifting>,
    /// The pressure gradient's form in the correction ([`crate::correction`]).
    #[serde(default)]
    pub gradient: PressureGradient,
    /// δ of the density error's diffusion in the source term ([`crate::stages`]; 0: off).
    #[serde(default)]
    pub density_error_diffusion: f64,
    /// EISPH without density-error diffusion: the two-pass step ([`crate::fused`]; the
    /// viscous term moves from the predictor to the correction).
    #[serde(default)]
    pub two_pass: bool,
    pub time_step: TimeStepPolicy,
}

#[cfg(test)]
impl Params {
    /// The unit tests' parameters: water at dx = 0.01 m, Wendland C2 at h/dx = 1.4, one
    /// sweep, α = 0, lattice-normalised with the ghost surface, no shifting, the symmetric
    /// gradient, Δt = 1 ms.
    pub(crate) fn for_tests() -> Self {
        Params {
            dx: 0.01,
            h_over_dx: 1.4,
            kernel: KernelKind::WendlandC2,
            rho0: 1000.0,
            nu: 1e-6,
            gravity: 9.81,
            gravity_ramp: 0.0,
            alpha: 0.0,
            beta: 0.95,
            sweeps: 1,
            sweep_tolerance: None,
            pressure: PressureModel::Eisph,
            wall_pressure: WallPressure::Extrapolated,
            wall_damping: 0.1,
            allow_negative_pressure: false,
            lattice_normalisation: true,
            ghost_surface: true,
            shifting: None,
            gradient: PressureGradient::Symmetric,
            density_error_diffusion: 0.0,
            two_pass: false,
            time_step: TimeStepPolicy::Fixed { dt: 1e-3 },
        }
    }
}

impl Params {
    pub fn h(&self) -> f64 {
        self.h_over_dx * self.dx
    }

    pub fn kernel(&self, dim: usize) -> Kernel {
        Kernel::new(self.kernel, self.h(), dim)
    }

    /// Gravity at time t, ramped in as g·½(sin((t/t_s − ½)π) + 1) for t < t_s.
    pub fn gravity_at(&self, t: f64) -> f64 {
        let ts = self.gravity_ramp;
        if ts > 0.0 && t < ts {
            self.gravity * 0.5 * (((t / ts) - 0.5) * std::f64::consts::PI).sin() + self.gravity * 0.5
        } else {
            self.gravity
        }
    }

    pub fn constants(&self, dim: usize) -> Constants {
        let h = self.h();
        let (kernel, lattice) = stages::kernel_and_lattice(self.kernel(dim), self.dx, dim, self.lattice_normalisation);
        Constants {
            kernel,
            mass: self.rho0 * self.dx.powi(dim as i32),
            rho0: self.rho0,
            nu: self.nu,
            eta2: 0.01 * h * h,
            lap_scale: 1.0 / lattice.lambda,
            a0: if self.ghost_surface { lattice.a0 } else { 0.0 },
            alpha: self.alpha,
            beta: self.beta,
            allow_negative_pressure: self.allow_negative_pressure,
            wall_pressure: self.wall_pressure,
            wall_gap: 0.5 * self.dx,
            wall_damping: self.wall_damping,
            shifting: self.shifting.map(|s| ShiftConstants::new(&s, &kernel, self.dx, dim, self.rho0)),
            gradient: self.gradient,
            density_error_diffusion: self.density_error_diffusion,
            viscosity_in_correction: self.two_pass
                && self.pressure == PressureModel::Eisph
                && self.density_error_diffusion == 0.0,
            moving_walls: false,
        }
    }

    /// The weakly compressible constants, when that is the pressure model.
    pub fn wcsph(&self) -> Option<Wcsph> {
        match self.pressure {
            PressureModel::Wcsph { sound_speed, gamma, delta, artificial_viscosity, .. } => Some(Wcsph {
                c0: sound_speed,
                gamma,
                stiffness: sound_speed * sound_speed * self.rho0 / gamma,
                delta,
                alpha_av: artificial_viscosity,
            }),
            _ => None,
        }
    }

    /// Δt for the given maximum speed and acceleration.
    pub fn dt_for(&self, max_speed: f64, max_accel: f64) -> f64 {
        let acoustic = match self.pressure {
            PressureModel::Wcsph { sound_speed, acoustic_cfl, .. } => {
                acoustic_cfl * self.h() / (sound_speed + max_speed)
            }
            _ => f64::INFINITY,
        };
        self.dt_unlimited(max_speed, max_accel).min(acoustic)
    }

    fn dt_unlimited(&self, max_speed: f64, max_accel: f64) -> f64 {
        match self.time_step {
            TimeStepPolicy::Fixed { dt } => dt,
            TimeStepPolicy::Adaptive { cfl, viscous, force, dt_max } => {
                let h = self.h();
                let mut dt = dt_max;
                if max_speed > 0.0 {
                    dt = dt.min(cfl * h / max_speed);
                }
                if self.nu > 0.0 {
                    dt = dt.min(viscous * h * h / self.nu);
                }
                if max_accel > 0.0 {
                    dt = dt.min(force * (h / max_accel).sqrt());
                }
                dt
            }
        }
    }
}
