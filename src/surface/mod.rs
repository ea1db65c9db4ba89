//! Surface processes: aerodynamic entrainment, rebound and splash, one file per
//! published law, and [`Surface`], which applies them to the impacts of a step
//! and keeps the exact mass and momentum accounts of every launch and deposition.
//!
//! Parcel sizing: every entrained or ejected parcel carries the same number of
//! grains, `grains_per_parcel` = round(parcel_mass / ⟨m⟩) ≥ 1. An expected number
//! G of ejected (or entrained) grains becomes k parcels with k = ⌊G/n⌋ plus one
//! more with probability G/n − ⌊G/n⌋: unbiased (COMSALT, Kok & Renno 2009), and
//! the mass launched is exactly Σ n m(d_j) of the parcels made.

pub mod entrainment;
pub mod rebound;
pub mod splash;

use crate::bed::Bed;
use crate::flow::Flow;
use crate::grains::{Impact, Launch};
use crate::numerics::CompensatedSum;
use crate::random::{Draws, Purpose};
use crate::scene::{Scene, SceneError};
use rand::Rng;

pub use entrainment::Entrainment;
pub use rebound::Rebound;
pub use splash::Splash;

/// ⌊x⌋ plus one with probability x − ⌊x⌋: an unbiased integer draw of mean x ≥ 0.
pub fn stochastic_round<R: Rng + ?Sized>(x: f64, rng: &mut R) -> u64 {
    let base = x.floor();
    let extra = if rng.random::<f64>() < x - base { 1 } else { 0 };
    base as u64 + extra
}

/// Clip a launch angle [rad] from the horizontal to [min, π − min], so that
/// every launched grain moves upward (COMSALT clips to [1°, 179°]).
#[inline]
pub fn clip_launch_angle(angle: f64, min: f64) -> f64 {
    angle.clamp(min, std::f64::consts::PI - min)
}

/// Velocity of speed `speed`, vertical angle `alpha` from the horizontal and
/// horizontal direction `theta` from x.
#[inline]
pub fn launch_velocity(speed: f64, alpha: f64, theta: f64) -> [f64; 3] {
    let h = speed * alpha.cos();
    [h * theta.cos(), h * theta.sin(), speed * alpha.sin()]
}

/// Lognormal parameters (μ, s) of ln x from the mean and standard deviation of x.
pub fn lognormal_params(mean: f64, sd: f64) -> (f64, f64) {
    let s2 = (1.0 + (sd / mean).powi(2)).ln();
    (mean.ln() - 0.5 * s2, s2.sqrt())
}

/// Running accounts of what the surface exchanged with the air [kg] and
/// [kg m s⁻¹], compensated sums so budgets close to round-off.
#[derive(Debug, Default, Clone, serde::Serialize, serde::Deserialize)]
pub struct SurfaceTally {
    pub entrained_mass: CompensatedSum,
    pub splashed_mass: CompensatedSum,
    pub deposited_mass: CompensatedSum,
    /// Streamwise momentum brought to the bed by impacts.
    pub impact_momentum_x: CompensatedSum,
    /// Streamwise momentum given back to the air by launches (rebound, splash, entrainment).
    pub launch_momentum_x: CompensatedSum,
    pub impacts: u64,
    pub rebounds: u64,
    pub ejected_parcels: u64,
    pub entrained_parcels: u64,
}

/// The surface processes of a scene.
#[derive(Debug, Clone)]
pub struct Surface {
    pub entrainment: Entrainment,
    pub rebound: Rebound,
    pub splash: Splash,
    /// Smallest launch angle from the horizontal [rad].
    pub min_angle: f64,
    /// Grains in every entrained or ejected parcel.
    pub grains_per_parcel: f64,
}

impl Surface {
    pub fn from_scene(scene: &Scene, bed: &Bed) -> Result<Surface, SceneError> {
        let grains_per_parcel = (scene.numerics.parcel_mass / bed.mean_mass)
            .round()
            .max(1.0);
        Ok(Surface {
            entrainment: Entrainment::from_scene(scene, bed),
            rebound: Rebound::from_scene(scene),
            splash: Splash::from_scene(scene),
            min_angle: scene.splash.min_angle_deg.to_radians(),
            grains_per_parcel,
        })
    }

    fn record_launch(
        &self,
        l: &Launch,
        bed: &Bed,
        out: &mut Vec<Launch>,
        tally: &mut SurfaceTally,
    ) -> f64 {
        let mass = l.count * bed.grain_mass(l.diameter);
        tally.launch_momentum_x.add(mass * l.velocity[0]);
        out.push(*l);
        mass
    }

    /// Horizontal wind direction [rad] at a point just above the bed, or
    /// `fallback` where the air is still.
    fn wind_direction<F: Flow>(flow: &F, x: f64, y: f64, z: f64, fallback: f64) -> f64 {
        let (mut u, mut v, mut w) = ([0.0], [0.0], [0.0]);
        flow.sample_velocity(&[x], &[y], &[z], &mut u, &mut v, &mut w);
        if u[0] * u[0] + v[0] * v[0] > 0.0 {
            v[0].atan2(u[0])
        } else {
            fallback
        }
    }

    /// Rebound or deposit each impacting parcel and eject its splash.
    /// Each impact draws from `draws`' stream of its parcel (keyed) or from
    /// the run's generator in impact order (sequential); its launches get the
    /// ids of (step, parent, index), the rebound first.
    pub fn process_impacts<F: Flow>(
        &self,
        flow: &F,
        impacts: &[Impact],
        bed: &Bed,
        draws: &mut Draws,
        out: &mut Vec<Launch>,
        tally: &mut SurfaceTally,
    ) {
        for imp in impacts {
            let first = out.len();
            let rng = draws.stream(Purpose::Impact, imp.id);
            tally.impacts += 1;
            tally.impact_momentum_x.add(imp.mass() * imp.velocity[0]);
            let speed = imp.speed();
            let p_rebound = self.rebound.probability(speed);
            let impact_direction = imp.velocity[1].atan2(imp.velocity[0]);
            if rng.random::<f64>() < p_rebound {
                tally.rebounds += 1;
                let z = 0.5 * imp.diameter;
                let theta = Self::wind_direction(
                    flow,
                    imp.position[0],
                    imp.position[1],
                    z,
                    impact_direction,
                );
                let l = self.rebound.launch(imp, theta, self.min_angle, rng);
                self.record_launch(&l, bed, out, tally);
            } else {
                tally.deposited_mass.add(imp.mass());
            }
            let per_grain =
                self.splash
                    .expected_ejections(imp, p_rebound, self.rebound.energy_fraction, bed);
            let expected_parcels = per_grain.count() * imp.count / self.grains_per_parcel;
            let k = stochastic_round(expected_parcels, rng);
            for _ in 0..k {
                let l = self.splash.eject(
                    imp,
                    impact_direction,
                    self.grains_per_parcel,
                    self.min_angle,
                    bed,
                    rng,
                );
                let m = self.record_launch(&l, bed, out, tally);
                tally.splashed_mass.add(m);
                tally.ejected_parcels += 1;
            }
            for (k, l) in out[first..].iter_mut().enumerate() {
                l.id = draws.child_id(imp.id, k as u64);
            }
        }
    }

    /// Aerodynamic entrainment over one step `dt` on every bed patch of `flow`.
    /// `u_star_scratch` is reused storage for the patches' friction velocities.
    #[allow(clippy::too_many_arguments)]
    /// Each patch draws from `draws`' stream of its index (keyed) or from the
    /// run's generator in patch order (sequential); its parcels get the ids of
    /// (step, patch, index).
    pub fn entrain<F: Flow>(
        &self,
        flow: &F,
        bed: &Bed,
        dt: f64,
        draws: &mut Draws,
        u_star_scratch: &mut Vec<f64>,
        out: &mut Vec<Launch>,
        tally: &mut SurfaceTally,
    ) {
        let patches = flow.bed_patches();
        let domain = flow.domain();
        u_star_scratch.resize(patches.count(), 0.0);
        flow.surface_friction_velocity(u_star_scratch);
        let (px, py) = (domain.lx / patches.nx as f64, domain.ly / patches.ny as f64);
        let rho = self.entrainment.fluid_density;
        for j in 0..patches.ny {
            for i in 0..patches.nx {
                let u_s = u_star_scratch[i + patches.nx * j];
                let rate = self.entrainment.rate(rho * u_s * u_s);
                if rate <= 0.0 {
                    continue;
                }
                let expected_parcels = rate * px * py * dt / self.grains_per_parcel;
                let patch = (i + patches.nx * j) as u64;
                let first = out.len();
                let rng = draws.stream(Purpose::Entrainment, patch);
                let k = stochastic_round(expected_parcels, rng);
                for _ in 0..k {
                    let x = (i as f64 + rng.random::<f64>()) * px;
                    let y = (j as f64 + rng.random::<f64>()) * py;
                    let z = self.entrainment.launch_height;
                    let theta = Self::wind_direction(flow, x, y, z, 0.0);
                    let l = self.entrainment.launch(
                        [x, y, z],
                        u_s,
                        theta,
                        self.grains_per_parcel,
                        self.min_angle,
                        bed,
                        rng,
                    );
                    let m = self.record_launch(&l, bed, out, tally);
                    tally.entrained_mass.add(m);
                    tally.entrained_parcels += 1;
                }
                for (k, l) in out[first..].iter_mut().enumerate() {
                    l.id = draws.entrained_id(patch, k as u64);
                }
            }
        }
    }
}
