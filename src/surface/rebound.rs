//! Rebound of impacting grains (Anderson & Haff 1991 probability law; Comola &
//! Lehning 2017 energy fraction): P_r = P_m [1 − exp(−γ |u_I|)], rebound speed
//! √ε_r |u_I|, vertical angle exponential with mean 45°, horizontal direction
//! the local wind direction.

use super::{clip_launch_angle, launch_velocity};
use crate::grains::{Impact, Launch};
use crate::scene::Scene;
use rand::Rng;
use rand_distr::{Distribution, Exp};

#[derive(Debug, Clone)]
pub struct Rebound {
    pub max_probability: f64,
    /// γ [s m⁻¹].
    pub probability_rate: f64,
    /// ε_r: kinetic-energy fraction kept.
    pub energy_fraction: f64,
    /// Mean vertical rebound angle [rad].
    pub angle_mean: f64,
}

impl Rebound {
    pub fn from_scene(scene: &Scene) -> Rebound {
        let r = &scene.rebound;
        Rebound {
            max_probability: r.max_probability,
            probability_rate: r.probability_rate,
            energy_fraction: r.energy_fraction,
            angle_mean: r.angle_mean_deg.to_radians(),
        }
    }

    /// P_r(|u_I|).
    #[inline]
    pub fn probability(&self, impact_speed: f64) -> f64 {
        self.max_probability * (1.0 - (-self.probability_rate * impact_speed).exp())
    }

    /// The rebounding parcel, launched at height d/2 in direction `theta`.
    pub fn launch<R: Rng + ?Sized>(
        &self,
        imp: &Impact,
        theta: f64,
        min_angle: f64,
        rng: &mut R,
    ) -> Launch {
        let speed = self.energy_fraction.sqrt() * imp.speed();
        let alpha = clip_launch_angle(
            Exp::new(1.0 / self.angle_mean)
                .expect("mean > 0")
                .sample(rng),
            min_angle,
        );
        Launch {
            position: [imp.position[0], imp.position[1], 0.5 * imp.diameter],
            velocity: launch_velocity(speed, alpha, theta),
            diameter: imp.diameter,
            count: imp.count,
            // Set by the caller, which knows the parent or the patch.
            id: 0,
        }
    }
}
