//! Durán et al. (2011): Q = C (ρ_f/g) u\*,it u\*² (1 − u\*,it²/u\*²).
//!
//! O. Durán, P. Claudin and B. Andreotti (2011), On aeolian transport:
//! grain-scale interactions, dynamical mechanisms and scaling laws, *Aeolian
//! Research* 3, 243–270: the flux is quadratic in u\* because the grain speed
//! at the bed is set by the threshold, Q ∝ (ρ/g) u\*,it (u\*² − u\*,it²);
//! C = 8.5 (docs/model.md §7.6).

use super::{excess, FluxConditions, MassFluxLaw};

/// Durán, Claudin & Andreotti's quadratic law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Duran {
    /// Dimensionless coefficient C.
    pub c: f64,
}

impl Duran {
    /// The published C = 8.5.
    pub const C: f64 = 8.5;

    /// A law with coefficient `c`.
    pub fn new(c: f64) -> Duran {
        Duran { c }
    }

    /// ∂Q/∂u\*,it at `u_star` (0 at or below the threshold), for fits that free
    /// the threshold: C (ρ/g)(u\*² − 3 u\*,it²).
    pub fn d_flux_d_threshold(&self, u_star: f64, c: &FluxConditions) -> f64 {
        match excess(u_star, c.u_star_it) {
            Some(_) => {
                self.c
                    * c.density_over_gravity()
                    * (u_star * u_star - 3.0 * c.u_star_it * c.u_star_it)
            }
            None => 0.0,
        }
    }
}

impl Default for Duran {
    fn default() -> Duran {
        Duran::new(Self::C)
    }
}

impl MassFluxLaw for Duran {
    fn name(&self) -> &str {
        "duran"
    }

    fn reference(&self) -> &str {
        "Duran, O., Claudin, P. and Andreotti, B. (2011). On aeolian transport: grain-scale \
         interactions, dynamical mechanisms and scaling laws. Aeolian Research 3, 243-270."
    }

    fn flux(&self, u_star: f64, c: &FluxConditions) -> f64 {
        match excess(u_star, c.u_star_it) {
            Some(e) => self.c * c.density_over_gravity() * c.u_star_it * u_star * u_star * e,
            None => 0.0,
        }
    }

    fn parameters(&self) -> Vec<(&str, f64)> {
        vec![("C", self.c)]
    }
}
