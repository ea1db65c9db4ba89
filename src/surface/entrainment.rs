//! Aerodynamic entrainment (Comola & Lehning 2017; Groot Zwaaftink et al. 2014):
//! N_ae = η (τ_s − τ_ft) grains m⁻² s⁻¹ where τ_s > τ_ft, η = C_ae / (8π⟨d⟩²).
//! Grains start at 4⟨d⟩ with a lognormal speed (mean 3.5 u*,s, sd 2.5 u*,s; the
//! local surface friction velocity) and a lognormal vertical angle of mean
//! 75° − 55°[1 − exp(−d/175 µm)] and sd 15° (Clifton & Lehning 2008), in the
//! local horizontal wind direction.

use super::{clip_launch_angle, launch_velocity, lognormal_params};
use crate::bed::Bed;
use crate::grains::Launch;
use crate::scene::Scene;
use rand::Rng;
use rand_distr::StandardNormal;
use std::f64::consts::PI;

#[derive(Debug, Clone)]
pub struct Entrainment {
    /// η = C_ae / (8π⟨d⟩²) [grains N⁻¹ s⁻¹].
    pub efficiency: f64,
    /// τ_ft [Pa].
    pub threshold_stress: f64,
    /// Launch height 4⟨d⟩ [m].
    pub launch_height: f64,
    pub speed_mean_ustar: f64,
    pub speed_sd_ustar: f64,
    /// Standard deviation of the launch angle [deg].
    pub angle_sd_deg: f64,
    /// ρ_f [kg m⁻³], to turn u*,s into τ_s.
    pub fluid_density: f64,
}

impl Entrainment {
    pub fn from_scene(scene: &Scene, bed: &Bed) -> Entrainment {
        let e = &scene.entrainment;
        Entrainment {
            efficiency: e.coefficient / (8.0 * PI * bed.mean_diameter.powi(2)),
            threshold_stress: bed.threshold_stress,
            launch_height: e.launch_height_diameters * bed.mean_diameter,
            speed_mean_ustar: e.speed_mean_ustar,
            speed_sd_ustar: e.speed_sd_ustar,
            angle_sd_deg: e.angle_sd_deg,
            fluid_density: scene.fluid.density,
        }
    }

    /// N_ae(τ_s) [grains m⁻² s⁻¹]; zero at or below the fluid threshold.
    #[inline]
    pub fn rate(&self, surface_stress: f64) -> f64 {
        if surface_stress > self.threshold_stress {
            self.efficiency * (surface_stress - self.threshold_stress)
        } else {
            0.0
        }
    }

    /// Mean launch angle [deg] of an entrained grain of diameter `d`.
    pub fn mean_angle_deg(d: f64) -> f64 {
        75.0 - 55.0 * (1.0 - (-d / 175e-6).exp())
    }

    /// One entrained parcel at `position` under local friction velocity `u_star_s`.
    #[allow(clippy::too_many_arguments)]
    pub fn launch<R: Rng + ?Sized>(
        &self,
        position: [f64; 3],
        u_star_s: f64,
        theta: f64,
        count: f64,
        min_angle: f64,
        bed: &Bed,
        rng: &mut R,
    ) -> Launch {
        let diameter = bed.law.sample(rng);
        let (mu_s, s_s) = lognormal_params(
            self.speed_mean_ustar * u_star_s,
            self.speed_sd_ustar * u_star_s,
        );
        let z1: f64 = rng.sample(StandardNormal);
        let speed = (mu_s + s_s * z1).exp();
        let (mu_a, s_a) = lognormal_params(Self::mean_angle_deg(diameter), self.angle_sd_deg);
        let z2: f64 = rng.sample(StandardNormal);
        let alpha = clip_launch_angle((mu_a + s_a * z2).exp().to_radians(), min_angle);
        Launch {
            position,
            velocity: launch_velocity(speed, alpha, theta),
            diameter,
            count,
            // Set by the caller, which knows the parent or the patch.
            id: 0,
        }
    }
}
