//! The erodible bed: grain-size laws, grain-mass moments and the fluid threshold.
//!
//! A bed is uniform (every grain has diameter ⟨d⟩) or lognormal with arithmetic
//! mean ⟨d⟩ and standard deviation σ_d, truncated below d_min. The *same*
//! truncated law is used to sample grains and to compute ⟨m⟩ and σ_m for the
//! splash law, so the two cannot disagree.
//!
//! The law has no upper truncation: the spread σ_d/⟨d⟩ is bounded instead
//! ([`MAX_SIZE_SPREAD`]), which bounds its tail.

use crate::scene::{spec::fmt_num, Scene, SceneError};
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

/// Standard normal cumulative distribution function Φ.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// The widest bed accepted, as σ_d/⟨d⟩.
///
/// Measured snow size distributions are narrower: drifting snow is gamma
/// distributed with σ_d/⟨d⟩ ≈ 0.3–0.6 (Budd 1966; Nishimura & Nemoto 2005),
/// and snow beds reach about 1; the reference study's beds are 0.5 and 1
/// (σ_d = 100 and 200 µm around 200 µm). The lognormal's tail grows fast with
/// the spread, and the mass of a grain with d³: the fraction of the bed's
/// mass in grains above 10⟨d⟩, Φ((s²(3 − ½) − ln 10)/s) with
/// s² = ln(1 + (σ_d/⟨d⟩)²), is 10⁻⁴ at 0.5, 0.25 at 1, 0.72 at 1.5 and 0.99
/// at 3; at σ_d/⟨d⟩ = 50 the law reaches grains of centimetres to metres,
/// and a 200 µm bed ran 112 s to a Q of 95 kg m⁻¹ s⁻¹. 1.5 keeps a margin
/// above the widest measured bed for sensitivity studies (and the stability
/// matrix's widest 200 µm bed, σ_d = 300 µm); beyond it the bed is no snow
/// bed.
pub const MAX_SIZE_SPREAD: f64 = 1.5;

/// Refuse a spread σ_d/⟨d⟩ above [`MAX_SIZE_SPREAD`], naming both keys.
pub fn check_size_spread(mean_diameter: f64, diameter_sd: f64) -> Result<(), SceneError> {
    // A relative slack of 1e-12 so that a bound given in other decimal
    // digits (3e-4 against 2e-4) is not refused by its last bit.
    if diameter_sd <= MAX_SIZE_SPREAD * mean_diameter * (1.0 + 1e-12) {
        return Ok(());
    }
    Err(SceneError::Invalid {
        key: "bed.diameter_sd".into(),
        value: fmt_num(diameter_sd),
        expected: format!(
            "sigma_d/<d> <= {MAX_SIZE_SPREAD} with bed.mean_diameter = {} m, i.e. bed.diameter_sd <= {} m (this bed's ratio is {}; snow beds reach about 1)",
            fmt_num(mean_diameter),
            fmt_num(six_digits(MAX_SIZE_SPREAD * mean_diameter)),
            fmt_num(six_digits(diameter_sd / mean_diameter))
        ),
    })
}

/// `x` rounded to six significant digits, for messages (3e-4, not
/// 3.0000000000000003e-4).
fn six_digits(x: f64) -> f64 {
    format!("{x:.5e}").parse().unwrap_or(x)
}

/// Grain-size law of the bed.
#[derive(Debug, Clone, PartialEq)]
pub enum SizeLaw {
    /// Every grain has this diameter [m].
    Uniform { diameter: f64 },
    /// ln d ~ N(mu, s²), truncated to d ≥ d_min.
    TruncatedLognormal { mu: f64, s: f64, d_min: f64 },
}

impl SizeLaw {
    /// Lognormal law from the arithmetic mean and standard deviation of d
    /// (s² = ln(1 + (σ/⟨d⟩)²), μ = ln⟨d⟩ − s²/2), truncated below `d_min`.
    pub fn lognormal(mean: f64, sd: f64, d_min: f64) -> SizeLaw {
        let s2 = (1.0 + (sd / mean).powi(2)).ln();
        SizeLaw::TruncatedLognormal {
            mu: mean.ln() - 0.5 * s2,
            s: s2.sqrt(),
            d_min,
        }
    }

    /// Probability that an untruncated draw is kept (1 for a uniform bed).
    pub fn kept_fraction(&self) -> f64 {
        match *self {
            SizeLaw::Uniform { .. } => 1.0,
            SizeLaw::TruncatedLognormal { mu, s, d_min } => normal_cdf((mu - d_min.ln()) / s),
        }
    }

    /// ⟨d^k⟩ of the (truncated) law: exp(kμ + k²s²/2) Φ((μ + k s² − ln d_min)/s) / Φ((μ − ln d_min)/s).
    pub fn moment(&self, k: f64) -> f64 {
        match *self {
            SizeLaw::Uniform { diameter } => diameter.powf(k),
            SizeLaw::TruncatedLognormal { mu, s, d_min } => {
                let ln_min = d_min.ln();
                (k * mu + 0.5 * k * k * s * s).exp() * normal_cdf((mu + k * s * s - ln_min) / s)
                    / normal_cdf((mu - ln_min) / s)
            }
        }
    }

    /// Draw one diameter [m]. Truncation by rejection: the acceptance rate is
    /// [`SizeLaw::kept_fraction`], which scene validation keeps above 1 %.
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> f64 {
        match *self {
            SizeLaw::Uniform { diameter } => diameter,
            SizeLaw::TruncatedLognormal { mu, s, d_min } => loop {
                let z: f64 = rng.sample(StandardNormal);
                let d = (mu + s * z).exp();
                if d >= d_min {
                    return d;
                }
            },
        }
    }
}

/// The bed as the grain engine sees it.
#[derive(Debug, Clone)]
pub struct Bed {
    pub law: SizeLaw,
    /// Nominal mean diameter ⟨d⟩ of the scene [m] (sets thresholds and entrainment).
    pub mean_diameter: f64,
    /// Particle density ρ_p [kg m⁻³].
    pub grain_density: f64,
    /// Mean grain mass ⟨m⟩ over the truncated law [kg].
    pub mean_mass: f64,
    /// Standard deviation of grain mass σ_m [kg].
    pub mass_sd: f64,
    /// Fluid-threshold shear stress τ_ft = A²(ρ_p − ρ_f) g ⟨d⟩ [Pa].
    pub threshold_stress: f64,
    /// Fluid-threshold friction velocity u*,ft = √(τ_ft/ρ_f) [m s⁻¹].
    pub threshold_u_star: f64,
    /// Cohesive bond energy per ejected grain φ [J].
    pub cohesion_energy: f64,
    /// Aerodynamic roughness length z₀ [m].
    pub roughness_length: f64,
}

impl Bed {
    pub fn from_scene(scene: &Scene) -> Result<Bed, SceneError> {
        let b = &scene.bed;
        check_size_spread(b.mean_diameter, b.diameter_sd)?;
        let law = if b.diameter_sd > 0.0 {
            SizeLaw::lognormal(b.mean_diameter, b.diameter_sd, b.min_diameter)
        } else {
            SizeLaw::Uniform {
                diameter: b.mean_diameter,
            }
        };
        if law.kept_fraction() < 0.01 {
            return Err(SceneError::Invalid {
                key: "bed.min_diameter".into(),
                value: fmt_num(b.min_diameter),
                expected: format!(
                    "a truncation that keeps at least 1 % of the lognormal law (it keeps {:.2e})",
                    law.kept_fraction()
                ),
            });
        }
        let mass_factor = PI * b.grain_density / 6.0;
        let mean_mass = mass_factor * law.moment(3.0);
        let second = mass_factor * mass_factor * law.moment(6.0);
        let mass_sd = (second - mean_mass * mean_mass).max(0.0).sqrt();
        let rho_f = scene.fluid.density;
        let threshold_stress = b.threshold_coefficient.powi(2)
            * (b.grain_density - rho_f)
            * scene.fluid.gravity
            * b.mean_diameter;
        Ok(Bed {
            law,
            mean_diameter: b.mean_diameter,
            grain_density: b.grain_density,
            mean_mass,
            mass_sd,
            threshold_stress,
            threshold_u_star: (threshold_stress / rho_f).sqrt(),
            cohesion_energy: b.cohesion_energy,
            roughness_length: b.roughness_length,
        })
    }

    /// Mass of one grain of diameter `d` [kg].
    #[inline]
    pub fn grain_mass(&self, d: f64) -> f64 {
        PI * self.grain_density / 6.0 * d * d * d
    }

    /// Whether grains of more than one size exist.
    pub fn is_polydisperse(&self) -> bool {
        matches!(self.law, SizeLaw::TruncatedLognormal { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn untruncated_moments_are_the_lognormal_ones() {
        let law = SizeLaw::lognormal(200e-6, 100e-6, 1e-9);
        let mean = law.moment(1.0);
        let var = law.moment(2.0) - mean * mean;
        approx::assert_relative_eq!(mean, 200e-6, max_relative = 1e-9);
        approx::assert_relative_eq!(var.sqrt(), 100e-6, max_relative = 1e-7);
    }

    #[test]
    fn normal_cdf_known_values() {
        approx::assert_abs_diff_eq!(normal_cdf(0.0), 0.5, epsilon = 1e-15);
        approx::assert_abs_diff_eq!(normal_cdf(1.959963984540054), 0.975, epsilon = 1e-12);
    }
}
