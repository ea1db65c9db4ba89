//! Splash: the number and launch of grains ejected by an impact, from the energy
//! and momentum balances of Comola & Lehning (2017), with cohesion φ entering
//! the energy bound only.
//!
//! Per impacting grain of mass m_I, speed u_I and angle α_I:
//!
//! N_E = (1 − P_r ε_r − ε_f) m_I u_I² / (⟨m⟩⟨u_o²⟩ + r_E σ_m σ_{u_o²} + 2φ)
//! N_M = (1 − P_r μ_r − μ_f) m_I u_I cos α_I / (⟨m⟩⟨u_o⟩⟨cos α⟩⟨cos β⟩ + r_M σ_m σ_{u_o})
//! N = min(N_E, N_M),
//!
//! with ε_f = factor (1 − P_r ε_r), μ_r = √ε_r, and the ejection speed
//! exponential with mean ⟨u_o⟩ = a |u_I|^b, so ⟨u_o²⟩ = 2⟨u_o⟩², σ_{u_o} = ⟨u_o⟩,
//! σ_{u_o²} = √20 ⟨u_o⟩². Ejection angle exponential (mean 50°), horizontal
//! angle normal around the impact direction (sd 15°).

use super::{clip_launch_angle, launch_velocity};
use crate::bed::Bed;
use crate::grains::{Impact, Launch};
use crate::scene::Scene;
use rand::Rng;
use rand_distr::{Distribution, Exp, Normal};

#[derive(Debug, Clone)]
pub struct Splash {
    pub friction_energy_factor: f64,
    pub friction_momentum_fraction: f64,
    pub mass_energy_correlation: f64,
    pub mass_speed_correlation: f64,
    pub mean_cos_vertical: f64,
    pub mean_cos_horizontal: f64,
    pub speed_coefficient: f64,
    pub speed_exponent: f64,
    /// Mean vertical ejection angle [rad].
    pub angle_mean: f64,
    /// Standard deviation of the horizontal ejection angle [rad].
    pub horizontal_sd: f64,
}

/// The two bounds on the number of grains ejected per impacting grain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EjectionBounds {
    pub energy: f64,
    pub momentum: f64,
}

impl EjectionBounds {
    /// N = min(N_E, N_M).
    pub fn count(&self) -> f64 {
        self.energy.min(self.momentum)
    }
    /// Whether energy (rather than momentum) limits the splash.
    pub fn energy_limited(&self) -> bool {
        self.energy < self.momentum
    }
}

impl Splash {
    pub fn from_scene(scene: &Scene) -> Splash {
        let s = &scene.splash;
        Splash {
            friction_energy_factor: s.friction_energy_factor,
            friction_momentum_fraction: s.friction_momentum_fraction,
            mass_energy_correlation: s.mass_energy_correlation,
            mass_speed_correlation: s.mass_speed_correlation,
            mean_cos_vertical: s.mean_cos_vertical,
            mean_cos_horizontal: s.mean_cos_horizontal,
            speed_coefficient: s.speed_coefficient,
            speed_exponent: s.speed_exponent,
            angle_mean: s.angle_mean_deg.to_radians(),
            horizontal_sd: s.horizontal_angle_sd_deg.to_radians(),
        }
    }

    /// Mean ejection speed ⟨u_o⟩ = a |u_I|^b [m s⁻¹].
    #[inline]
    pub fn mean_ejection_speed(&self, impact_speed: f64) -> f64 {
        self.speed_coefficient * impact_speed.powf(self.speed_exponent)
    }

    /// Energy available to ejecta per impacting grain: the fraction
    /// (1 − P_r ε_r − ε_f) of the impact kinetic energy [J].
    pub fn available_energy(&self, imp: &Impact, p_rebound: f64, energy_fraction: f64) -> f64 {
        let kept = 1.0 - p_rebound * energy_fraction;
        let fraction = (kept * (1.0 - self.friction_energy_factor)).max(0.0);
        0.5 * fraction * imp.grain_mass * imp.speed().powi(2)
    }

    /// Streamwise (impact-direction) momentum available to ejecta per impacting
    /// grain: (1 − P_r μ_r − μ_f) m_I u_I cos α_I [kg m s⁻¹].
    pub fn available_momentum(&self, imp: &Impact, p_rebound: f64, energy_fraction: f64) -> f64 {
        let fraction =
            (1.0 - p_rebound * energy_fraction.sqrt() - self.friction_momentum_fraction).max(0.0);
        fraction * imp.grain_mass * imp.speed() * imp.angle().cos().max(0.0)
    }

    /// N_E and N_M per impacting grain.
    pub fn expected_ejections(
        &self,
        imp: &Impact,
        p_rebound: f64,
        energy_fraction: f64,
        bed: &Bed,
    ) -> EjectionBounds {
        let u_o = self.mean_ejection_speed(imp.speed());
        if u_o <= 0.0 {
            return EjectionBounds {
                energy: 0.0,
                momentum: 0.0,
            };
        }
        let energy_per_grain = bed.mean_mass * 2.0 * u_o * u_o
            + self.mass_energy_correlation * bed.mass_sd * 20f64.sqrt() * u_o * u_o
            + 2.0 * bed.cohesion_energy;
        let momentum_per_grain =
            bed.mean_mass * u_o * self.mean_cos_vertical * self.mean_cos_horizontal
                + self.mass_speed_correlation * bed.mass_sd * u_o;
        let energy =
            2.0 * self.available_energy(imp, p_rebound, energy_fraction) / energy_per_grain;
        let momentum =
            self.available_momentum(imp, p_rebound, energy_fraction) / momentum_per_grain;
        EjectionBounds {
            energy: energy.max(0.0),
            momentum: momentum.max(0.0),
        }
    }

    /// One ejected parcel of `count` grains, diameter drawn from the bed.
    pub fn eject<R: Rng + ?Sized>(
        &self,
        imp: &Impact,
        impact_direction: f64,
        count: f64,
        min_angle: f64,
        bed: &Bed,
        rng: &mut R,
    ) -> Launch {
        let u_o = self.mean_ejection_speed(imp.speed());
        let speed = Exp::new(1.0 / u_o).expect("mean speed > 0").sample(rng);
        let alpha = clip_launch_angle(
            Exp::new(1.0 / self.angle_mean)
                .expect("mean > 0")
                .sample(rng),
            min_angle,
        );
        let theta = if self.horizontal_sd > 0.0 {
            Normal::new(impact_direction, self.horizontal_sd)
                .expect("sd > 0")
                .sample(rng)
        } else {
            impact_direction
        };
        let diameter = bed.law.sample(rng);
        Launch {
            position: [imp.position[0], imp.position[1], 0.5 * diameter],
            velocity: launch_velocity(speed, alpha, theta),
            diameter,
            count,
            // Set by the caller, which knows the parent or the patch.
            id: 0,
        }
    }
}
