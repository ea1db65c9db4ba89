//! Stochastic turbulent velocity fluctuations seen by grains, for flows that do
//! not resolve turbulence (the column model).
//!
//! Each parcel carries a fluctuation (u′, v′, w′) that follows an
//! Ornstein–Uhlenbeck process with the exact update
//! u′ ← u′ e^{−h/T} + σ √(1 − e^{−2h/T}) ξ, which keeps the variance σ² for any
//! h/T (Gillespie 1996). Variances of the neutral surface layer in units of the
//! local friction velocity u*,loc: σ_u = 2.5, σ_v = 1.9, σ_w = 1.4 (Panofsky &
//! Dutton 1984; NUMERICS §D); Lagrangian time scale T_L = κ z u*,loc / σ_w²,
//! shortened for crossing trajectories T = T_L / √(1 + (V_rel/σ_w)²)
//! (Csanady 1963).

use super::Parcels;
use crate::flow::{Flow, KARMAN};
use rand::Rng;
use rand_distr::StandardNormal;

pub const SIGMA_U: f64 = 2.5;
pub const SIGMA_V: f64 = 1.9;
pub const SIGMA_W: f64 = 1.4;

/// Update every parcel's fluctuation over a step `h` [s]. `fluid_*` are the
/// mean air velocities at the parcels (from the last sample). Draws come from
/// `rng` in parcel order, so the result does not depend on thread count.
#[allow(clippy::too_many_arguments)]
pub fn update_fluctuations<F: Flow, R: Rng + ?Sized>(
    flow: &F,
    parcels: &mut Parcels,
    h: f64,
    rng: &mut R,
) {
    for i in 0..parcels.len() {
        let z = parcels.z[i].max(1e-6);
        let u_loc = flow.local_friction_velocity(z);
        let (su, sv, sw) = (SIGMA_U * u_loc, SIGMA_V * u_loc, SIGMA_W * u_loc);
        if sw <= 0.0 {
            parcels.turb_u[i] = 0.0;
            parcels.turb_v[i] = 0.0;
            parcels.turb_w[i] = 0.0;
            continue;
        }
        let t_l = KARMAN * z * u_loc / (sw * sw);
        // Relative velocity of grain and air seen (crossing-trajectory effect).
        let rel_w = parcels.w[i] - parcels.turb_w[i];
        let t = t_l / (1.0 + (rel_w / sw).powi(2)).sqrt();
        let decay = (-h / t).exp();
        let kick = (1.0 - decay * decay).max(0.0).sqrt();
        let (xu, xv, xw): (f64, f64, f64) = (
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        parcels.turb_u[i] = parcels.turb_u[i] * decay + su * kick * xu;
        parcels.turb_v[i] = parcels.turb_v[i] * decay + sv * kick * xv;
        parcels.turb_w[i] = parcels.turb_w[i] * decay + sw * kick * xw;
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;

    /// The exact OU update keeps the stationary variance for any h/T.
    #[test]
    fn exact_update_keeps_variance_for_large_steps() {
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        for ratio in [0.1f64, 1.0, 50.0] {
            let decay: f64 = (-ratio).exp();
            let kick = (1.0 - decay * decay).sqrt();
            let mut x = 0.0;
            let (mut s, mut s2, mut n) = (0.0, 0.0, 0.0);
            for i in 0..200_000 {
                let xi: f64 = rand::Rng::sample(&mut rng, rand_distr::StandardNormal);
                x = x * decay + kick * xi;
                if i > 1000 {
                    s += x;
                    s2 += x * x;
                    n += 1.0;
                }
            }
            let var = s2 / n - (s / n).powi(2);
            assert!((var - 1.0).abs() < 0.05, "h/T = {ratio}: variance {var}");
        }
    }
}
