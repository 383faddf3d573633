//! Prescribed rigid motion of wall particles: a piston wave maker that makes a solitary
//! wave by Goring's method (Goring 1978, *Tsunamis — the propagation of long waves onto a
//! shelf*, Caltech KH-R-38, §2.3; as used for SPH by Domínguez et al. 2019, Coastal Eng.
//! 153, 103560).
//!
//! A piston of water depth d moving at U = dX/dt pushes the water column in front of it
//! with the depth-averaged velocity of the wave it makes, so for the solitary wave
//! η(x, t) = H sech²(k (x − c t)) it moves at
//!
//! ```text
//! dX/dt = c η(X, t) / (d + η(X, t)),   k = √(3H / (4d³)),   c = √(g (d + H))
//! ```
//!
//! With the phase θ = k (c τ − X) − χ (τ = t − start; χ puts the crest χ/k ahead of the
//! paddle at τ = 0) this is dθ/dτ = k c d/(d + η) and dX/dθ = η/(k d), which integrate in
//! closed form. Goring's sech² never reaches zero, so the piston would start and stop at
//! sech²χ of its peak speed; here the tails are clipped, η = H (sech²θ − s0)/(1 − s0) with
//! s0 = sech²χ for |θ| ≤ χ, so that it starts and ends at rest (peak η still H):
//!
//! ```text
//! X(θ)  = H / (k d (1 − s0)) · (tanh θ + tanh χ − s0 (θ + χ))
//! k c τ = θ + χ + k X(θ)                 (the implicit relation, solved for θ by bisection)
//! U     = c η(θ) / (d + η(θ))
//! ```
//!
//! The motion lasts T = (2χ + k X(χ))/(k c) ≈ 2 (χ + H/d)/(k c) and its stroke X(χ) is
//! 0.993 of Goring's S = 2H/(k d) = √(16 H d / 3) for χ = 3.8. X(t) is a function of t
//! alone (no time stepping), so every rank computes the same bits.

use std::ops::Range;

/// χ: the crest starts 3.8/k ahead of the paddle (Goring's choice; sech²χ = 0.2 %).
pub const PHASE: f64 = 3.8;

/// Goring's solitary-wave piston motion along +x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PistonMotion {
    /// Wave height H and still-water depth d [m].
    pub height: f64,
    pub depth: f64,
    /// When the piston starts [s].
    pub start: f64,
    k: f64,
    c: f64,
    s0: f64,
}

impl PistonMotion {
    /// The motion making a solitary wave of height `height` in water `depth` deep under
    /// gravity `gravity`, starting at `start`.
    pub fn solitary(height: f64, depth: f64, gravity: f64, start: f64) -> Self {
        let k = (3.0 * height / (4.0 * depth.powi(3))).sqrt();
        let c = (gravity * (depth + height)).sqrt();
        let s0 = 1.0 / PHASE.cosh().powi(2);
        Self { height, depth, start, k, c, s0 }
    }

    /// Wave number k [1/m] and celerity c [m/s].
    pub fn wave(&self) -> (f64, f64) {
        (self.k, self.c)
    }

    /// Goring's stroke S = 2H/(k d) = √(16 H d / 3) [m].
    pub fn goring_stroke(&self) -> f64 {
        2.0 * self.height / (self.k * self.depth)
    }

    /// The stroke of this motion, X at its end [m].
    pub fn stroke(&self) -> f64 {
        self.x_of(PHASE)
    }

    /// How long the piston moves [s].
    pub fn duration(&self) -> f64 {
        (2.0 * PHASE + self.k * self.stroke()) / (self.k * self.c)
    }

    /// X(θ).
    fn x_of(&self, theta: f64) -> f64 {
        let a = self.height / (self.k * self.depth * (1.0 - self.s0));
        a * (theta.tanh() + PHASE.tanh() - self.s0 * (theta + PHASE))
    }

    /// η(θ), clipped tails.
    fn eta_of(&self, theta: f64) -> f64 {
        let sech = 1.0 / theta.cosh();
        (self.height * (sech * sech - self.s0) / (1.0 - self.s0)).max(0.0)
    }

    /// θ at `t`, or `None` before the start and after the end of the motion.
    fn phase(&self, t: f64) -> Option<f64> {
        let tau = t - self.start;
        if !(tau > 0.0 && tau < self.duration()) {
            return None;
        }
        let target = self.k * self.c * tau;
        let (mut lo, mut hi) = (-PHASE, PHASE);
        // θ + χ + k X(θ) grows with θ (its derivative is 1 + η/d): 64 halvings reach the
        // last bit of θ from any τ, the same on every rank
        for _ in 0..64 {
            let mid = 0.5 * (lo + hi);
            if mid + PHASE + self.k * self.x_of(mid) < target {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(0.5 * (lo + hi))
    }

    /// The displacement X(t) ≥ 0 from the rest position [m].
    pub fn displacement(&self, t: f64) -> f64 {
        match self.phase(t) {
            Some(theta) => self.x_of(theta),
            None if t > self.start => self.stroke(),
            None => 0.0,
        }
    }

    /// The velocity U(t) = dX/dt ≥ 0 [m/s].
    pub fn velocity(&self, t: f64) -> f64 {
        self.phase(t).map_or(0.0, |theta| {
            let eta = self.eta_of(theta);
            self.c * eta / (self.depth + eta)
        })
    }
}

/// The wall and dummy particles of one rigid body (ids `ids`) moving along +x by `motion`.
#[derive(Clone, Debug, PartialEq)]
pub struct MovingWalls {
    pub ids: Range<u64>,
    pub motion: PistonMotion,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocity_is_the_derivative_of_displacement() {
        let m = PistonMotion::solitary(0.04, 0.2, 9.81, 0.1);
        let (t_end, dt) = (m.start + m.duration(), 1e-6);
        for k in 1..200 {
            let t = m.start + k as f64 / 200.0 * m.duration();
            let fd = (m.displacement(t + dt) - m.displacement(t - dt)) / (2.0 * dt);
            assert!((fd - m.velocity(t)).abs() < 1e-6, "t = {t}: {fd} against {}", m.velocity(t));
        }
        assert_eq!((m.displacement(t_end + 1.0), m.velocity(t_end + 1.0)), (m.stroke(), 0.0));
    }

    #[test]
    fn the_paddle_follows_the_crest_relation() {
        // at the crest (θ = 0) the paddle moves at c H / (d + H), its fastest
        let m = PistonMotion::solitary(0.1, 0.5, 9.81, 0.0);
        let (k, c) = m.wave();
        let t_crest = (PHASE + k * m.x_of(0.0)) / (k * c);
        let peak = c * 0.1 / 0.6;
        assert!((m.velocity(t_crest) - peak).abs() < 1e-9 * peak);
        let fastest = (1..1000).map(|i| m.velocity(i as f64 / 1000.0 * m.duration())).fold(0.0, f64::max);
        assert!(fastest <= peak * (1.0 + 1e-12) && fastest > 0.999 * peak);
    }
}
