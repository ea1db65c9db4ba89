//! Sørensen (2004): Q = (ρ_f/g) u\*³ (1 − r²)(α + β r² + γ r), r = u\*,it/u\*.
//!
//! M. Sørensen (2004), On the rate of aeolian sand migration, *Geomorphology*
//! 59, 53–62 (the form of the law). The constants α = 2.6, β = 2.5, γ = 2.0 are
//! those fitted for snow by Vionnet et al. (2014), *The Cryosphere* 8, 395–415,
//! as used in SNOWPACK (docs/model.md §7.6).

use super::{excess, FluxConditions, MassFluxLaw};

/// Sørensen's three-coefficient law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sorensen {
    /// Dimensionless α.
    pub alpha: f64,
    /// Dimensionless β (multiplies r²).
    pub beta: f64,
    /// Dimensionless γ (multiplies r).
    pub gamma: f64,
}

impl Sorensen {
    /// Published α.
    pub const ALPHA: f64 = 2.6;
    /// Published β.
    pub const BETA: f64 = 2.5;
    /// Published γ.
    pub const GAMMA: f64 = 2.0;

    /// A law with coefficients α, β, γ.
    pub fn new(alpha: f64, beta: f64, gamma: f64) -> Sorensen {
        Sorensen { alpha, beta, gamma }
    }
}

impl Default for Sorensen {
    fn default() -> Sorensen {
        Sorensen::new(Self::ALPHA, Self::BETA, Self::GAMMA)
    }
}

impl MassFluxLaw for Sorensen {
    fn name(&self) -> &str {
        "sorensen"
    }

    fn reference(&self) -> &str {
        "Sorensen, M. (2004). On the rate of aeolian sand migration. Geomorphology 59, 53-62; \
         constants of Vionnet, V. et al. (2014), The Cryosphere 8, 395-415."
    }

    fn flux(&self, u_star: f64, c: &FluxConditions) -> f64 {
        match excess(u_star, c.u_star_it) {
            Some(e) => {
                let r = c.u_star_it / u_star;
                c.density_over_gravity()
                    * u_star.powi(3)
                    * e
                    * (self.alpha + self.beta * r * r + self.gamma * r)
            }
            None => 0.0,
        }
    }

    fn parameters(&self) -> Vec<(&str, f64)> {
        vec![
            ("alpha", self.alpha),
            ("beta", self.beta),
            ("gamma", self.gamma),
        ]
    }
}
