//! Stochastic turbulent velocity fluctuations seen by grains, for flows that do
//! not resolve turbulence (the column model), and for the part an LES does
//! not resolve at the grains' heights (`les.grain_subgrid_turbulence`).
//!
//! Each parcel carries a fluctuation (u′, v′, w′) that follows an
//! Ornstein–Uhlenbeck process with the exact update
//! u′ ← u′ e^{−h/T} + σ √(1 − e^{−2h/T}) ξ, which keeps the variance σ² for any
//! h/T (Gillespie 1996). Variances of the neutral surface layer in units of the
//! local friction velocity u*,loc: σ_u = 2.5, σ_v = 1.9, σ_w = 1.4 (Panofsky &
//! Dutton 1984; docs/model.md §2.7); Lagrangian time scale T_L = κ z u*,loc / σ_w²,
//! shortened for crossing trajectories T = T_L / √(1 + (V_rel/σ_w)²)
//! (Csanady 1963).
//! `flow.turbulence_time_scale` γ_T multiplies T_L: 1 is 0.29 z/σ_w, and
//! Hanna (1982)'s neutral surface-layer 0.5 z/σ_w is γ_T = 1.75.
//!
//! Where the flow resolves part of the turbulence ([`Flow::resolved_velocity_sd`]:
//! the LES), a parcel gets the rest: σ_sub² = max(0, σ² − σ_res²) per
//! component, so that the resolved and the modelled fluctuation together have
//! the surface layer's variance (the sub-grid velocity of Lagrangian
//! dispersion in an LES, split by variance as in Weil, Sullivan & Moeng 2004,
//! with the surface layer's σ in place of their sub-grid energy, which this
//! LES's first cell, thicker than the whole saltation layer, cannot give).
//! The time scale stays the surface layer's T_L: at the grains' heights,
//! far below the first grid node, the energetic eddies are of size κz.
//! With `les.grain_subgrid_split = "flux"` each σ_sub² is also at most
//! (1 − f) σ², f the share of the plane-mean shear stress at the grain's
//! height that the resolved eddies carry ([`Flow::resolved_stress_share`]).
//! Why: the modelled part's eddy diffusivity is σ_sub² T_L, and a resolved
//! eddy moves grains by its flux, which lasts as long as the eddy, not by
//! its variance alone; where the grid's eddies outlive T_L along the grains'
//! paths (README, "How long the grains see an eddy"), the variance split
//! gives the grains more than the surface layer's diffusivity κ z u_τ,
//! the flux split about that (the Reynolds analogy between the momentum
//! and the grains' vertical flux, as for a passive scalar).

use super::Parcels;
use crate::flow::{Flow, KARMAN};
use crate::random::{Draws, Purpose};
use rand::Rng;
use rand_distr::StandardNormal;

pub const SIGMA_U: f64 = 2.5;
pub const SIGMA_V: f64 = 1.9;
pub const SIGMA_W: f64 = 1.4;

/// Update every parcel's fluctuation over a step `h` [s], with the flow's
/// local friction velocity at each parcel's height setting the variances,
/// times `intensity` for u, v and w (`flow.turbulence_intensity` α, and
/// α β for w with `flow.turbulence_vertical_share` β: 1 for the surface
/// layer's σ; all three 0 draws nothing and leaves every fluctuation zero,
/// as no turbulence), and `time_scale` on the Lagrangian time scale
/// (`flow.turbulence_time_scale`: 1 for κ z u*,loc / σ_w²).
/// The Lagrangian time scale keeps the surface layer's σ_w. Each parcel draws
/// from `draws`' stream of its id (keyed), or from the run's generator in
/// parcel order (sequential); neither depends on thread count.
pub fn update_fluctuations<F: Flow>(
    flow: &F,
    parcels: &mut Parcels,
    h: f64,
    intensity: [f64; 3],
    time_scale: f64,
    draws: &mut Draws,
) {
    let none = intensity.iter().all(|&a| a <= 0.0);
    for i in 0..parcels.len() {
        let z = parcels.z[i].max(1e-6);
        let u_loc = flow.local_friction_velocity(z);
        let (su, sv, sw) = (SIGMA_U * u_loc, SIGMA_V * u_loc, SIGMA_W * u_loc);
        if sw <= 0.0 || none {
            parcels.turb_u[i] = 0.0;
            parcels.turb_v[i] = 0.0;
            parcels.turb_w[i] = 0.0;
            continue;
        }
        let t_l = KARMAN * z * u_loc / (sw * sw) * time_scale;
        // Relative velocity of grain and air seen (crossing-trajectory effect).
        let rel_w = parcels.w[i] - parcels.turb_w[i];
        let t = t_l / (1.0 + (rel_w / sw).powi(2)).sqrt();
        let decay = (-h / t).exp();
        let kick = (1.0 - decay * decay).max(0.0).sqrt();
        let rng = draws.stream(Purpose::Turbulence, parcels.id[i]);
        let (xu, xv, xw): (f64, f64, f64) = (
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        );
        match flow.resolved_velocity_sd(z) {
            None => {
                let [au, av, aw] = intensity.map(|a| a * kick);
                parcels.turb_u[i] = parcels.turb_u[i] * decay + su * au * xu;
                parcels.turb_v[i] = parcels.turb_v[i] * decay + sv * av * xv;
                parcels.turb_w[i] = parcels.turb_w[i] * decay + sw * aw * xw;
            }
            Some([ru, rv, rw]) => {
                // With the flux split, the share of the stress the resolved
                // eddies leave bounds the modelled variance too; 1 leaves
                // the variance split exactly as it is.
                let left = flow
                    .resolved_stress_share(z)
                    .map_or(1.0, |share| 1.0 - share);
                let rest = |sigma: f64, a: f64, resolved: f64| {
                    let whole = (a * sigma).powi(2);
                    (whole - resolved * resolved)
                        .max(0.0)
                        .min(whole * left)
                        .sqrt()
                        * kick
                };
                let [au, av, aw] = intensity;
                parcels.turb_u[i] = parcels.turb_u[i] * decay + rest(su, au, ru) * xu;
                parcels.turb_v[i] = parcels.turb_v[i] * decay + rest(sv, av, rv) * xv;
                parcels.turb_w[i] = parcels.turb_w[i] * decay + rest(sw, aw, rw) * xw;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flow::{Domain, PrescribedFlow};
    use crate::grains::{DragParams, Launch};
    use rand::SeedableRng;

    const U_STAR: f64 = 0.4;
    const Z: f64 = 0.01;

    /// `n` parcels at height `Z` in a prescribed log-law wind of `U_STAR`.
    fn parcels(n: usize) -> (PrescribedFlow, Parcels) {
        let flow = PrescribedFlow::new(
            Domain {
                lx: 1.0,
                ly: 1.0,
                lz: 1.0,
            },
            U_STAR,
            1e-5,
        );
        let drag = DragParams {
            fluid_density: 1.34,
            viscosity: 1.24e-5,
            grain_density: 918.4,
            gravity: 9.81,
        };
        let mut p = Parcels::default();
        for i in 0..n {
            let l = Launch {
                position: [i as f64 / n as f64, 0.5, Z],
                velocity: [0.0; 3],
                diameter: 200e-6,
                count: 1.0,
                id: crate::random::placed_id(i as u64),
            };
            p.push(&l, 1e-9, &drag);
        }
        (flow, p)
    }

    /// Steps of `h` = `ratio` T through [`update_fluctuations`], each parcel
    /// moving vertically with the air it sees (no crossing trajectory, so
    /// T = T_L = κ z u* / σ_w² exactly): after a burn-in of 10 T from rest,
    /// the variance of each component across the parcels must be σ² (σ_u,
    /// σ_v, σ_w = 2.5, 1.9, 1.4 u*) and the correlation of w′ over one step
    /// e^{−h/T}, with the run's generator and with keyed streams; with
    /// intensities α (u, v, w: `flow.turbulence_intensity`, and for w times
    /// `flow.turbulence_vertical_share`) the variance is (α σ)² and the time
    /// scale the same; with a factor `time_scale` on the time scale
    /// (`flow.turbulence_time_scale`) T = that factor times T_L, the
    /// variances unchanged. An update
    /// that is exact only for h ≪ T (Euler–Maruyama)
    /// grows without bound at h/T ≫ 1; one with the wrong time scale gets the
    /// correlation wrong at h/T ≪ 1.
    fn check(ratio: f64, keyed: bool, intensity: [f64; 3], time_scale: f64) {
        let n = 20_000;
        let (flow, mut p) = parcels(n);
        let sw = SIGMA_W * U_STAR;
        let t = KARMAN * Z * U_STAR / (sw * sw) * time_scale;
        let h = ratio * t;
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(3);
        let burn_in = (10.0 / ratio).ceil().max(2.0) as usize;
        let mut before = Vec::new();
        for step in 0..=burn_in {
            p.w.clone_from(&p.turb_w);
            if step == burn_in {
                before = p.turb_w.clone();
            }
            let mut draws = if keyed {
                Draws::keyed(&mut rng, 3, step as u64)
            } else {
                Draws::sequential(&mut rng, step as u64)
            };
            update_fluctuations(&flow, &mut p, h, intensity, time_scale, &mut draws);
        }
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let var = |x: &[f64]| {
            let m = mean(x);
            x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64
        };
        // The variance estimate of n Gaussian draws has relative SE √(2/n) = 1 %.
        for (name, x, sigma, a) in [
            ("u", &p.turb_u, SIGMA_U, intensity[0]),
            ("v", &p.turb_v, SIGMA_V, intensity[1]),
            ("w", &p.turb_w, SIGMA_W, intensity[2]),
        ] {
            let rel = var(x) / (a * sigma * U_STAR).powi(2);
            assert!(
                (rel - 1.0).abs() < 0.05,
                "h/T = {ratio}: var({name}') / sigma^2 = {rel}"
            );
        }
        let (mb, ma) = (mean(&before), mean(&p.turb_w));
        let cov = before
            .iter()
            .zip(&p.turb_w)
            .map(|(b, a)| (b - mb) * (a - ma))
            .sum::<f64>()
            / n as f64;
        let corr = cov / (var(&before) * var(&p.turb_w)).sqrt();
        let want = (-ratio).exp();
        // SE of a correlation ρ from n pairs: (1 − ρ²)/√n.
        let se = (1.0 - want * want).max(1e-3) / (n as f64).sqrt();
        assert!(
            (corr - want).abs() < 5.0 * se,
            "h/T = {ratio}: one-step correlation {corr}, want {want} ± {se}"
        );
    }

    /// The exact OU update keeps the stationary variance for any h/T.
    #[test]
    fn exact_update_keeps_variance_for_large_steps() {
        for ratio in [50.0, 1.0, 0.01] {
            check(ratio, false, [1.0; 3], 1.0);
            check(ratio, true, [1.0; 3], 1.0);
        }
        check(1.0, false, [0.5; 3], 1.0);
        // A vertical share of 0.3: w′ alone has 0.3 of the spread, with the
        // same time scale.
        check(1.0, true, [0.8, 0.8, 0.24], 1.0);
    }

    /// A factor on the time scale lengthens the correlation and leaves the
    /// variance: a step of 0.5 T_L correlates as e^{−0.5/3} at a factor of 3
    /// (0.846, against 0.607 at 1, over 100 standard errors apart), and as
    /// e^{−0.5/0.25} at 0.25.
    #[test]
    fn time_scale_factor_lengthens_the_correlation() {
        check(0.5 / 3.0, true, [1.0; 3], 3.0);
        check(0.5 / 0.25, false, [1.0; 3], 0.25);
    }
}
