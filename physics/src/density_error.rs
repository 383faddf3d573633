//! The density error of the source term, diffused over a row's neighbours
//! (`pressure.density_error_diffusion`, issue 13: less pressure noise at its source).

/// The density error of a fluid row's source term, diffused over its neighbours when
/// `pressure.density_error_diffusion` = δ > 0:
///
/// ```text
/// ε̃_i = (1 − δ) ε_i + δ ε̄_i,   ε = ρ0 − ⟨ρ⟩,
/// ε̄_i = Σ_j a_ij ε_j / Σ_j a_ij   over the water neighbours j off the free surface (⟨ρ_j⟩ ≥ β ρ0)
/// ```
///
/// one explicit step of the a-weighted Laplacian's diffusion, ε̃ − ε = δ (ε̄ − ε). The
/// summation density of a disordered neighbourhood scatters from particle to particle, and
/// α ε/Δt² passes that scatter straight into the pressure; the diffused error keeps the
/// neighbourhood's mean. Free-surface neighbours stay out: their deficit is the cut-off
/// support's, not compression, and would lower the interior's pressure beneath them. Walls
/// and dummies stay out: their ⟨ρ⟩ is the boundary's. Without such neighbours ε̃_i = ε_i.
#[derive(Clone, Copy)]
pub(crate) struct DensityError {
    /// ρ0, β ρ0 (below it a neighbour is on the free surface) and δ.
    rho0: f64,
    surface_rho: f64,
    delta: f64,
    /// Σ_j a_ij ε_j and Σ_j a_ij over the neighbours that count.
    weighted: f64,
    weights: f64,
}

impl DensityError {
    /// A row's sums, empty, for reference density `rho0`, free-surface threshold β and δ.
    #[inline]
    pub(crate) fn new(rho0: f64, beta: f64, delta: f64) -> Self {
        Self { rho0, surface_rho: beta * rho0, delta, weighted: 0.0, weights: 0.0 }
    }

    /// Water neighbour j with weight a_ij and ⟨ρ_j⟩.
    #[inline]
    pub(crate) fn add(&mut self, a: f64, rho_j: f64) {
        if rho_j >= self.surface_rho {
            self.weighted += a * (self.rho0 - rho_j);
            self.weights += a;
        }
    }

    /// ε̃_i of a row with ⟨ρ_i⟩ = `rho`.
    #[inline]
    pub(crate) fn of(&self, rho: f64) -> f64 {
        let own = self.rho0 - rho;
        if self.weights > 0.0 { (1.0 - self.delta) * own + self.delta * (self.weighted / self.weights) } else { own }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RHO0: f64 = 1000.0;
    const BETA: f64 = 0.95;

    /// ε̃ of a row with ⟨ρ_i⟩ = `rho` over neighbours (a_ij, ⟨ρ_j⟩).
    fn diffused(delta: f64, rho: f64, neighbours: &[(f64, f64)]) -> f64 {
        let mut e = DensityError::new(RHO0, BETA, delta);
        for &(a, rho_j) in neighbours {
            e.add(a, rho_j);
        }
        e.of(rho)
    }

    #[test]
    fn the_density_error_diffuses_towards_the_neighbours_mean() {
        let rho0 = RHO0;
        // a particle 1 % dense among neighbours 1 % and 3 % light, weighted 3 : 1
        let near = [(3.0, 0.99 * rho0), (1.0, 0.97 * rho0)];
        let mean = (3.0 * 10.0 + 30.0) / 4.0;
        for (delta, want) in [(0.0, -10.0), (0.5, 0.5 * (-10.0 + mean)), (1.0, mean)] {
            let got = diffused(delta, 1.01 * rho0, &near);
            assert!((got - want).abs() < 1e-9, "δ = {delta}: {got} against {want}");
        }
        // δ = 0 is the source term's own error, to the bit
        assert_eq!(diffused(0.0, 1003.7, &near).to_bits(), (rho0 - 1003.7f64).to_bits());
    }

    #[test]
    fn free_surface_neighbours_and_a_lone_particle_keep_their_own_error() {
        let surface = BETA * RHO0 - 1.0;
        // the surface's deficit is the cut-off support's: it does not lower the row's error
        assert_eq!(diffused(1.0, 1005.0, &[(2.0, surface), (1.0, 1002.0)]), -2.0);
        assert_eq!(diffused(1.0, 1005.0, &[(2.0, surface)]), -5.0);
        assert_eq!(diffused(1.0, 1005.0, &[]), -5.0);
    }
}
