//! Diagnostics of the LES: accessors, divergence, energy and momentum
//! budgets, mean and stress profiles, the physical fields, and the profiling
//! of the step's phases ([`PhaseTimes`]).

use super::grid::Grid;
use super::{pressure, LesConfig, LesFlow};
use rustfft::num_complex::Complex64;

/// Wall-clock time spent per phase of the step since the last reset [s]
/// (only measured after [`LesFlow::set_profiling`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Padded fields, products, dealiasing.
    pub advection: f64,
    /// Strain, LASD / Smagorinsky, stresses and their divergence.
    pub closure: f64,
    /// Of `closure`, the updates of the LASD coefficient.
    pub lasd_update: f64,
    /// Adams–Bashforth update and pressure projection.
    pub pressure: f64,
    /// Physical fields, wall model, diagnostics.
    pub other: f64,
    /// Of all the above, the time inside FFTs.
    pub fft: f64,
    pub steps: u64,
}

/// Horizontally averaged stresses at the faces (kinematic, m² s⁻²): the
/// resolved ⟨u'w'⟩, ⟨v'w'⟩ and the SGS ⟨τ13⟩, ⟨τ23⟩ (the wall stress at the bed).
#[derive(Debug, Clone, PartialEq)]
pub struct StressProfile {
    pub z: Vec<f64>,
    pub resolved: Vec<[f64; 2]>,
    pub sgs: Vec<[f64; 2]>,
}

impl StressProfile {
    /// Magnitude of the total (resolved + SGS) shear stress at each face.
    pub fn total(&self) -> Vec<f64> {
        self.resolved
            .iter()
            .zip(&self.sgs)
            .map(|(r, s)| ((r[0] + s[0]).powi(2) + (r[1] + s[1]).powi(2)).sqrt())
            .collect()
    }
}

impl LesFlow {
    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The parameters.
    pub fn config(&self) -> &LesConfig {
        &self.cfg
    }

    /// Simulated time [s].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The advective rate max(|u|/dx, |v|/dy, |w|/dz) of the present state [s⁻¹]
    /// (the CFL step is les.cfl over it).
    pub fn cfl_rate(&self) -> f64 {
        self.rate
    }

    /// The diffusive rate ν_T,max × (π²(1/dx² + 1/dy²) + 4/dz²) of the last
    /// stresses [s⁻¹] (the explicit-diffusion step limit is `les.diffusion_number` over it).
    pub fn diffusion_rate(&self) -> f64 {
        self.visc_rate
    }

    /// Largest SGS viscosity ν_T of each closure level from the last stresses [m² s⁻¹].
    pub fn max_eddy_viscosity_profile(&self) -> Vec<f64> {
        self.stats.iter().map(|s| s.nu_max).collect()
    }

    /// Relative max-norm divergence of the present velocity.
    pub fn divergence(&self) -> f64 {
        pressure::relative_divergence(&self.grid, &self.u, &self.v, &self.w)
    }

    /// Volume-weighted inner product Σ V (a·b) of two staggered spectral
    /// vector fields (Parseval), per unit density [m⁵ s⁻²].
    fn inner(&self, a: [&[Complex64]; 3], b: [&[Complex64]; 3]) -> f64 {
        (0..self.grid.nz).fold(0.0, |total, k| total + self.inner_level(a, b, k))
    }

    /// Level k's term of [`LesFlow::inner`]: its uvp cell's u and v and its
    /// lower face's w (none at the bed).
    pub(super) fn inner_level(&self, a: [&[Complex64]; 3], b: [&[Complex64]; 3], k: usize) -> f64 {
        let g = &self.grid;
        let (ns, ny) = (g.splane(), g.ny);
        let area = g.lx * g.ly;
        let mut plane = [0.0; 3];
        for (c, p) in plane.iter_mut().enumerate() {
            if c == 2 && k == 0 && g.starts_at_bed() {
                continue;
            }
            let (fa, fb) = (&a[c][k * ns..(k + 1) * ns], &b[c][k * ns..(k + 1) * ns]);
            for ix in 0..g.nxh() {
                let m = if ix == 0 { 1.0 } else { 2.0 };
                let mut s = 0.0;
                for jy in 0..ny {
                    let i = ix * ny + jy;
                    s += fa[i].re * fb[i].re + fa[i].im * fb[i].im;
                }
                *p += m * s;
            }
        }
        area * (g.dz_c[k] * (plane[0] + plane[1]) + g.dz_w[k] * plane[2])
    }

    /// Resolved kinetic energy per unit density, ½ Σ V |u|² [m⁵ s⁻²].
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.inner([&self.u, &self.v, &self.w], [&self.u, &self.v, &self.w])
    }

    /// Kinetic-energy budget of one evaluation of the advection term on the
    /// present state: (Σ V u·N(u), ‖u‖ ‖N(u)‖) in the volume-weighted inner
    /// product. The first vanishes to round-off for the discrete rotational form.
    pub fn advection_energy_balance(&mut self) -> (f64, f64) {
        self.advection();
        let (u, v, w) = (&self.u, &self.v, &self.w);
        let (ru, rv, rw) = (&self.ru, &self.rv, &self.rw);
        let un = self.inner([u, v, w], [u, v, w]).sqrt();
        let nn = self.inner([ru, rv, rw], [ru, rv, rw]).sqrt();
        (self.inner([u, v, w], [ru, rv, rw]), un * nn)
    }

    /// Momentum of the air in the domain, ρ Σ V u [kg m s⁻¹].
    pub fn air_momentum(&self) -> [f64; 3] {
        let g = &self.grid;
        let ns = g.splane();
        let area = g.lx * g.ly * self.cfg.density;
        let mut m = [0.0; 3];
        for k in 0..g.nz {
            m[0] += area * g.dz_c[k] * self.u[k * ns].re;
            m[1] += area * g.dz_c[k] * self.v[k * ns].re;
            if k > 0 {
                m[2] += area * g.dz_w[k] * self.w[k * ns].re;
            }
        }
        m
    }

    /// The pending particle source integrated over the domain, Σ ρ V S [N]:
    /// equals [`Flow::particle_force_total`] to round-off.
    ///
    /// [`Flow::particle_force_total`]: crate::flow::Flow::particle_force_total
    pub fn particle_source_integral(&self) -> [f64; 3] {
        let g = &self.grid;
        let pp = g.plane();
        let rho = self.cfg.density;
        let mut m = [0.0; 3];
        for k in 0..g.nz {
            for (c, mc) in m.iter_mut().enumerate() {
                let vol = if c == 2 {
                    if k == 0 {
                        continue;
                    }
                    g.volume_w(k)
                } else {
                    g.volume_uvp(k)
                };
                let s: f64 = self.src[(k * 3 + c) * pp..(k * 3 + c + 1) * pp]
                    .iter()
                    .sum();
                *mc += rho * vol * s;
            }
        }
        m
    }

    /// Horizontal means ⟨u⟩, ⟨v⟩ at the uvp levels, with their heights.
    pub fn mean_velocity_profile(&self) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        (
            self.grid.z_c.clone(),
            self.umean.clone(),
            self.vmean.clone(),
        )
    }

    /// Horizontally averaged resolved and SGS stresses at the faces, from the
    /// last right-hand-side evaluation (the state before the last step).
    pub fn stress_profile(&self) -> &StressProfile {
        &self.stress
    }

    /// Plane mean of the closure coefficient C²_Δ at each closure level
    /// (z₁, then the faces 1..nz); for Smagorinsky λ²/Δ².
    pub fn closure_coefficient_profile(&self) -> (Vec<f64>, Vec<f64>) {
        (
            self.sgs.levels.clone(),
            self.sgs.coefficient_profile(&self.grid),
        )
    }

    /// The streamwise stress at the interior faces 1..nz−1 from the last
    /// right-hand side (resolved −⟨u′w′⟩ and subgrid −⟨τ₁₃⟩), the shear of the
    /// mean wind between the uvp levels around each face, and the closure's
    /// length C_Δ Δ there (√ of the plane mean of C²_Δ times the filter width):
    /// how far the subgrid mixing near the bed is from κz (Porté-Agel et al.
    /// 2000 and Bou-Zeid et al. 2005 on the near-wall excess of a constant
    /// Smagorinsky coefficient that the dynamic closures were built to cure).
    pub fn stress_and_closure_profile(&self) -> crate::flow::FlowProfile {
        let g = &self.grid;
        let (_, c2) = self.closure_coefficient_profile();
        let mut p = crate::flow::FlowProfile::default();
        for k in 1..g.nz {
            p.z.push(g.z_w[k]);
            p.resolved_stress.push(-self.stress.resolved[k][0]);
            p.modelled_stress.push(-self.stress.sgs[k][0]);
            p.wind_shear
                .push((self.umean[k] - self.umean[k - 1]) / (g.z_c[k] - g.z_c[k - 1]));
            p.mixing_length
                .push(c2.get(k).copied().unwrap_or(0.0).max(0.0).sqrt() * g.filter_width(k));
        }
        p
    }

    /// Physical velocity fields after the last step (u, v at uvp nodes, w at
    /// faces 0..nz; plane-major, index i + nx j within a plane).
    pub fn physical_velocity(&self) -> (&[f64], &[f64], &[f64]) {
        (&self.up, &self.vp, &self.wp)
    }

    /// Start (or stop) measuring the time per phase; resets the counters.
    pub fn set_profiling(&mut self, on: bool) {
        self.profiling = on;
        self.times = PhaseTimes::default();
        self.pool.set_profiling(on);
    }

    /// Time per phase since [`LesFlow::set_profiling`].
    pub fn phase_times(&self) -> PhaseTimes {
        PhaseTimes {
            fft: self.pool.fft_ns() as f64 * 1e-9,
            ..self.times
        }
    }
}
