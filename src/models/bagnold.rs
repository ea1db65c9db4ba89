//! Bagnold (1941): Q = C √(⟨d⟩/d_R) (ρ_f/g) u\*³.
//!
//! R. A. Bagnold (1941), *The Physics of Blown Sand and Desert Dunes*, Methuen,
//! London, chapter 6, with d_R = 250 µm and C = 1.5 for nearly uniform grains,
//! 2.8 for a highly non-uniform (poorly sorted) bed (docs/model.md §7.6).

use super::{FluxConditions, MassFluxLaw, REFERENCE_DIAMETER};

/// Bagnold's cubic law. It has no threshold: Q > 0 for every u\* > 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bagnold {
    /// Dimensionless coefficient C.
    pub c: f64,
}

impl Bagnold {
    /// C for nearly uniform grains.
    pub const C_UNIFORM: f64 = 1.5;
    /// C for a highly non-uniform bed.
    pub const C_NON_UNIFORM: f64 = 2.8;

    /// A law with coefficient `c`.
    pub fn new(c: f64) -> Bagnold {
        Bagnold { c }
    }

    /// C = 1.5, uniform grains.
    pub fn uniform() -> Bagnold {
        Bagnold::new(Self::C_UNIFORM)
    }

    /// C = 2.8, highly non-uniform grains.
    pub fn non_uniform() -> Bagnold {
        Bagnold::new(Self::C_NON_UNIFORM)
    }

    /// The literature C for a bed with diameter standard deviation `diameter_sd`
    /// \[m\]: uniform (1.5) when it is 0, non-uniform (2.8) when it is positive.
    /// Any spread counts as non-uniform: Bagnold gives no value in between.
    pub fn for_bed(diameter_sd: f64) -> Bagnold {
        if diameter_sd > 0.0 {
            Bagnold::non_uniform()
        } else {
            Bagnold::uniform()
        }
    }
}

impl Default for Bagnold {
    fn default() -> Bagnold {
        Bagnold::uniform()
    }
}

impl MassFluxLaw for Bagnold {
    fn name(&self) -> &str {
        "bagnold"
    }

    fn reference(&self) -> &str {
        "Bagnold, R. A. (1941). The Physics of Blown Sand and Desert Dunes. Methuen, London."
    }

    fn flux(&self, u_star: f64, c: &FluxConditions) -> f64 {
        if u_star <= 0.0 {
            return 0.0;
        }
        self.c
            * (c.diameter / REFERENCE_DIAMETER).sqrt()
            * c.density_over_gravity()
            * u_star.powi(3)
    }

    fn parameters(&self) -> Vec<(&str, f64)> {
        vec![("C", self.c)]
    }
}
