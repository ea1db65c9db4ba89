//! Pomeroy & Gray (1990): Q = C (ρ_f/g) u\*,it u\* (1 − u\*,it²/u\*²).
//!
//! J. W. Pomeroy and D. M. Gray (1990), Saltation of snow, *Water Resources
//! Research* 26(7), 1583–1594, their eq. for the saltation transport rate
//! Q = c ρ u\*,t (u\*² − u\*,t²)/(g u\*) with the empirical c = 0.68 m s⁻¹, which
//! is the form above (docs/model.md §7.6).

use super::{excess, FluxConditions, MassFluxLaw};

/// Pomeroy & Gray's snow-saltation law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PomeroyGray {
    /// Coefficient C [m s⁻¹] (dimensional: Q = C (ρ/g) u\*,it u\* (…) is in kg m⁻¹ s⁻¹).
    pub c: f64,
}

impl PomeroyGray {
    /// The published C = 0.68 m s⁻¹.
    pub const C: f64 = 0.68;

    /// A law with coefficient `c` [m s⁻¹].
    pub fn new(c: f64) -> PomeroyGray {
        PomeroyGray { c }
    }
}

impl Default for PomeroyGray {
    fn default() -> PomeroyGray {
        PomeroyGray::new(Self::C)
    }
}

impl MassFluxLaw for PomeroyGray {
    fn name(&self) -> &str {
        "pomeroy_gray"
    }

    fn reference(&self) -> &str {
        "Pomeroy, J. W. and Gray, D. M. (1990). Saltation of snow. Water Resources Research 26(7), 1583-1594."
    }

    fn flux(&self, u_star: f64, c: &FluxConditions) -> f64 {
        match excess(u_star, c.u_star_it) {
            Some(e) => self.c * c.density_over_gravity() * c.u_star_it * u_star * e,
            None => 0.0,
        }
    }

    fn parameters(&self) -> Vec<(&str, f64)> {
        vec![("C_m_s", self.c)]
    }
}
