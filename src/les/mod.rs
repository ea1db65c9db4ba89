//! The 3-D large-eddy simulation of the surface layer (docs/model.md §5).
//!
//! A pseudo-spectral (x, y) / finite-difference (z) LES on a staggered,
//! vertically stretched grid, in the lineage of Moeng (1984) and
//! Albertson & Parlange (1999):
//!
//! - advection in rotational form, dealiased by the 3/2 rule ([`advection`]);
//! - sub-grid stresses from the scale-dependent Lagrangian dynamic model of
//!   Bou-Zeid, Meneveau & Parlange (2005), or Smagorinsky with the wall
//!   damping of Mason & Thomson (1992) ([`sgs`]);
//! - the log-law wall model with test-filtered velocities (Moeng 1984,
//!   [`wall`]);
//! - Adams–Bashforth 2 with variable step (first step Euler), pressure by
//!   projection with a tridiagonal solve per wavenumber ([`pressure`]);
//! - driven by the pressure gradient u*²/lz per unit mass; stress-free,
//!   impermeable top; periodic sides.
//!
//! Grains see the air through [`crate::flow::Flow`]; the physical fields they
//! sample are recomputed after each step, so sampling takes `&self` and may
//! run from several threads. The particle momentum source is spread to the
//! staggered nodes with trilinear weights and applied by forward Euler over
//! the next step (not through the Adams–Bashforth history), so the air
//! receives exactly Σ F Δt.
//!
//! Every pass runs over horizontal planes with rayon; reductions are formed
//! per plane and summed in plane order, so results do not depend on the
//! number of threads. FFT plans and all scratch are made once; a step
//! allocates nothing (the bench counts allocations).
//!
//! References:
//! - Albertson, J. D. & Parlange, M. B. (1999), Surface length scales and shear
//!   stress: implications for land–atmosphere interaction over complex terrain,
//!   Water Resour. Res. 35, 2121–2132.
//! - Bou-Zeid, E., Meneveau, C. & Parlange, M. (2005), A scale-dependent
//!   Lagrangian dynamic model for large eddy simulation of complex turbulent
//!   flows, Phys. Fluids 17, 025105.
//! - Germano, M., Piomelli, U., Moin, P. & Cabot, W. H. (1991), A dynamic
//!   subgrid-scale eddy viscosity model, Phys. Fluids A 3, 1760–1765;
//!   Lilly, D. K. (1992), Phys. Fluids A 4, 633–635.
//! - Mason, P. J. & Thomson, D. J. (1992), Stochastic backscatter in
//!   large-eddy simulations of boundary layers, J. Fluid Mech. 242, 51–78.
//! - Meneveau, C., Lund, T. S. & Cabot, W. H. (1996), A Lagrangian dynamic
//!   subgrid-scale model of turbulence, J. Fluid Mech. 319, 353–385.
//! - Moeng, C.-H. (1984), A large-eddy-simulation model for the study of
//!   planetary boundary-layer turbulence, J. Atmos. Sci. 41, 2052–2062.
//! - Orszag, S. A. (1971), On the elimination of aliasing in finite-difference
//!   schemes by filtering high-wavenumber components, J. Atmos. Sci. 28, 1074.
//! - Smagorinsky, J. (1963), Mon. Weather Rev. 91, 99–164.

pub mod advection;
mod checkpoint;
pub mod grid;
pub mod precursor;
pub mod pressure;
pub mod sgs;
pub mod spectral;
mod start;
pub mod wall;
pub mod work;

use crate::flow::{log_law, BedPatches, Domain, Flow, FlowError};
use crate::scene::{Closure, Scene, SceneError};
use grid::Grid;
use pressure::Pressure;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use sgs::{PlaneStats, Sgs};
use spectral::{zero_nyquist, Spectral};
use std::time::Instant;
use wall::Wall;
use work::Pool;

/// Smallest ratio z₁/z₀ accepted: the first level must lie in the log layer.
pub const MIN_Z1_OVER_Z0: f64 = 10.0;

/// The parameters of an LES, as read from a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct LesConfig {
    pub nx: usize,
    pub ny: usize,
    pub nz: usize,
    pub lx: f64,
    pub ly: f64,
    pub lz: f64,
    pub stretching: f64,
    pub cfl: f64,
    /// Diffusion number ν_T,max dt (π²/dx² + π²/dy² + 4/dz²) the step may reach.
    pub diffusion_number: f64,
    pub closure: Closure,
    pub smagorinsky_constant: f64,
    pub closure_interval: u64,
    pub noise: f64,
    pub u_star: f64,
    pub z0: f64,
    pub density: f64,
    pub viscosity: f64,
    pub seed: u64,
}

fn range_err(key: &str, value: impl std::fmt::Display, expected: &str) -> SceneError {
    SceneError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        expected: expected.to_string(),
    }
}

impl LesConfig {
    /// Read and check the LES parameters of a scene.
    pub fn from_scene(s: &Scene) -> Result<LesConfig, SceneError> {
        let l = &s.les;
        let cells = |key: &str, n: i64, even: bool| -> Result<usize, SceneError> {
            if !(4..=4096).contains(&n) || (even && n % 2 != 0) {
                let what = if even {
                    "an even number of cells in [4, 4096]"
                } else {
                    "a number of cells in [4, 4096]"
                };
                return Err(range_err(key, n, what));
            }
            Ok(n as usize)
        };
        let pos = |key: &str, x: f64, max: f64| -> Result<f64, SceneError> {
            if !(x.is_finite() && x > 0.0 && x <= max) {
                return Err(range_err(key, x, &format!("a number in (0, {max}]")));
            }
            Ok(x)
        };
        let c = LesConfig {
            nx: cells("les.nx", l.nx, true)?,
            ny: cells("les.ny", l.ny, true)?,
            nz: cells("les.nz", l.nz, false)?,
            lx: pos("domain.lx", s.domain.lx, 1e4)?,
            ly: pos("domain.ly", s.domain.ly, 1e4)?,
            lz: pos("domain.lz", s.domain.lz, 1e4)?,
            stretching: {
                if !(l.stretching.is_finite() && (0.0..=10.0).contains(&l.stretching)) {
                    return Err(range_err(
                        "les.stretching",
                        l.stretching,
                        "a number in [0, 10]",
                    ));
                }
                l.stretching
            },
            cfl: pos("les.cfl", l.cfl, 1.0)?,
            diffusion_number: pos("les.diffusion_number", l.diffusion_number, 1.0)?,
            closure: l.closure,
            smagorinsky_constant: pos("les.smagorinsky_constant", l.smagorinsky_constant, 1.0)?,
            closure_interval: {
                if !(1..=1000).contains(&l.closure_interval) {
                    return Err(range_err(
                        "les.closure_interval",
                        l.closure_interval,
                        "an integer in [1, 1000]",
                    ));
                }
                l.closure_interval as u64
            },
            noise: {
                if !(l.noise.is_finite() && (0.0..=1.0).contains(&l.noise)) {
                    return Err(range_err("les.noise", l.noise, "a number in [0, 1]"));
                }
                l.noise
            },
            u_star: pos("forcing.u_star", s.forcing.u_star, 5.0)?,
            z0: pos("bed.roughness_length", s.bed.roughness_length, 0.01)?,
            density: pos("fluid.density", s.fluid.density, 1e4)?,
            viscosity: pos(
                "fluid.kinematic_viscosity",
                s.fluid.kinematic_viscosity,
                1e-3,
            )?,
            seed: {
                if s.numerics.seed < 0 {
                    return Err(range_err(
                        "numerics.seed",
                        s.numerics.seed,
                        "an integer ≥ 0",
                    ));
                }
                s.numerics.seed as u64
            },
        };
        let g = Grid::new(c.nx, c.ny, c.nz, c.lx, c.ly, c.lz, c.stretching);
        let z1 = g.z_c[0];
        if z1 <= MIN_Z1_OVER_Z0 * c.z0 {
            return Err(SceneError::Invalid {
                key: "les.nz".into(),
                value: format!("{}, les.stretching = {}", c.nz, c.stretching),
                expected: format!(
                    "a first LES level z1 (here {z1:.3e} m) above {MIN_Z1_OVER_Z0} bed.roughness_length = {:.3e} m (use fewer cells, less stretching or a smaller z0)",
                    MIN_Z1_OVER_Z0 * c.z0
                ),
            });
        }
        Ok(c)
    }
}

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

/// The 3-D LES flow (see the module documentation).
pub struct LesFlow {
    cfg: LesConfig,
    grid: Grid,
    spec: Spectral,
    pool: Pool,
    pressure: Pressure,
    sgs: Sgs,
    wall: Wall,
    /// Pressure-gradient forcing u*²/lz [m s⁻²].
    forcing: f64,
    // state (spectral)
    u: Vec<Complex64>,
    v: Vec<Complex64>,
    w: Vec<Complex64>,
    ru: Vec<Complex64>,
    rv: Vec<Complex64>,
    rw: Vec<Complex64>,
    ru_old: Vec<Complex64>,
    rv_old: Vec<Complex64>,
    rw_old: Vec<Complex64>,
    phi: Vec<Complex64>,
    dt_prev: f64,
    have_history: bool,
    steps: u64,
    time: f64,
    // derived, physical
    up: Vec<f64>,
    vp: Vec<f64>,
    wp: Vec<f64>,
    fine: Vec<f64>,
    strain: Vec<f64>,
    sabs: Vec<f64>,
    tau: Vec<Complex64>,
    stats: Vec<PlaneStats>,
    diag: Vec<[f64; 4]>,
    umean: Vec<f64>,
    vmean: Vec<f64>,
    stress: StressProfile,
    rate: f64,
    visc_rate: f64,
    mean_ustar: f64,
    // particle source, physical bundle nz × 3 planes (u, v at uvp, w at faces)
    src: Vec<f64>,
    pending: [f64; 3],
    has_src: bool,
    // profiling
    profiling: bool,
    times: PhaseTimes,
}

impl std::fmt::Debug for LesFlow {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LesFlow")
            .field("grid", &(self.grid.nx, self.grid.ny, self.grid.nz))
            .field("closure", &self.cfg.closure)
            .field("steps", &self.steps)
            .field("time", &self.time)
            .finish()
    }
}

impl LesFlow {
    /// Build the LES of a scene, started from the log profile plus noise
    /// (docs/model.md §5.9), projected divergence-free. An error names the key, the
    /// value and what is accepted.
    pub fn from_scene(scene: &Scene) -> Result<LesFlow, SceneError> {
        Ok(LesFlow::new(LesConfig::from_scene(scene)?))
    }

    /// Build the LES from checked parameters.
    pub fn new(cfg: LesConfig) -> LesFlow {
        let g = Grid::new(
            cfg.nx,
            cfg.ny,
            cfg.nz,
            cfg.lx,
            cfg.ly,
            cfg.lz,
            cfg.stretching,
        );
        let spec = Spectral::new(&g);
        let pool = Pool::new(&g, &spec);
        let pressure = Pressure::new(&g);
        let sgs = Sgs::new(
            &g,
            cfg.closure,
            cfg.smagorinsky_constant,
            cfg.closure_interval,
            cfg.z0,
            cfg.viscosity,
        );
        let wall = Wall::new(&g, cfg.z0);
        let (nz, ns, pp) = (g.nz, g.splane(), g.plane());
        let zc = vec![Complex64::new(0.0, 0.0); nz * ns];
        let mut f = LesFlow {
            forcing: cfg.u_star * cfg.u_star / cfg.lz,
            u: zc.clone(),
            v: zc.clone(),
            w: zc.clone(),
            ru: zc.clone(),
            rv: zc.clone(),
            rw: zc.clone(),
            ru_old: zc.clone(),
            rv_old: zc.clone(),
            rw_old: zc.clone(),
            phi: zc,
            dt_prev: 0.0,
            have_history: false,
            steps: 0,
            time: 0.0,
            up: vec![0.0; nz * pp],
            vp: vec![0.0; nz * pp],
            wp: vec![0.0; nz * pp],
            fine: vec![0.0; nz * advection::FINE_FIELDS * spec.pplane()],
            strain: vec![0.0; nz * 6 * pp],
            sabs: vec![0.0; nz * pp],
            tau: vec![Complex64::new(0.0, 0.0); nz * 6 * ns],
            stats: vec![PlaneStats::default(); nz],
            diag: vec![[0.0; 4]; nz],
            umean: vec![0.0; nz],
            vmean: vec![0.0; nz],
            stress: StressProfile {
                z: g.z_w.clone(),
                resolved: vec![[0.0; 2]; nz + 1],
                sgs: vec![[0.0; 2]; nz + 1],
            },
            rate: 0.0,
            visc_rate: 0.0,
            mean_ustar: 0.0,
            src: vec![0.0; nz * 3 * pp],
            pending: [0.0; 3],
            has_src: false,
            profiling: false,
            times: PhaseTimes::default(),
            cfg,
            grid: g,
            spec,
            pool,
            pressure,
            sgs,
            wall,
        };
        f.initial_state();
        f
    }

    /// Log profile (u*/κ) ln(z/z₀) plus uniform random noise in ±noise·U(z)
    /// on every component (w = 0 at bed and top), projected divergence-free.
    fn initial_state(&mut self) {
        let g = &self.grid;
        let (nx, ny, nz, pp) = (g.nx, g.ny, g.nz, g.plane());
        let (us, z0, a) = (self.cfg.u_star, self.cfg.z0, self.cfg.noise);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(self.cfg.seed);
        let mut draw = || -> f64 { 2.0 * rng.random::<f64>() - 1.0 };
        for k in 0..nz {
            let um = log_law(us, g.z_c[k], z0);
            for p in 0..nx * ny {
                self.up[k * pp + p] = um * (1.0 + a * draw());
            }
        }
        for k in 0..nz {
            let um = log_law(us, g.z_c[k], z0);
            for p in 0..nx * ny {
                self.vp[k * pp + p] = um * a * draw();
            }
        }
        for k in 1..nz {
            let um = log_law(us, g.z_w[k], z0);
            for p in 0..nx * ny {
                self.wp[k * pp + p] = um * a * draw();
            }
        }
        self.physical_to_state(true);
    }

    /// Transform `up`, `vp`, `wp` into the spectral state, zero Nyquist and
    /// (optionally) project; reset the time-stepping history; refresh.
    fn physical_to_state(&mut self, project: bool) {
        let g = &self.grid;
        let (ns, pp) = (g.splane(), g.plane());
        let nxh = g.nxh();
        for (phys, spec) in [
            (&mut self.up, &mut self.u),
            (&mut self.vp, &mut self.v),
            (&mut self.wp, &mut self.w),
        ] {
            let (sp, pool) = (&self.spec, &self.pool);
            (phys.par_chunks_mut(pp), spec.par_chunks_mut(ns))
                .into_par_iter()
                .for_each(|(p, s)| {
                    pool.with(|wk| wk.fx.fwd(&sp.fft, p, s, nxh));
                    zero_nyquist(g, s);
                });
        }
        self.w[..ns].fill(Complex64::new(0.0, 0.0));
        for k in 1..g.nz {
            self.w[k * ns] = Complex64::new(0.0, 0.0);
        }
        if project {
            self.pressure.project(
                &self.grid,
                &mut self.u,
                &mut self.v,
                &mut self.w,
                &mut self.phi,
            );
        }
        self.have_history = false;
        self.dt_prev = 0.0;
        if let Some(e) = self.refresh() {
            panic!("LES initial state is not finite: {e}");
        }
        self.evaluate_stresses();
    }

    /// Replace the velocity by `f(x, y, z) = [u, v, w]` sampled at the
    /// staggered nodes (w at the faces; forced to zero at bed and top),
    /// optionally projected divergence-free; the time-stepping history is reset.
    pub fn set_velocity_with(&mut self, f: impl Fn(f64, f64, f64) -> [f64; 3], project: bool) {
        let g = &self.grid;
        let (nx, ny, nz, pp) = (g.nx, g.ny, g.nz, g.plane());
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let (x, y) = ((i as f64 + 0.5) * g.dx, (j as f64 + 0.5) * g.dy);
                    let a = f(x, y, g.z_c[k]);
                    self.up[k * pp + i + nx * j] = a[0];
                    self.vp[k * pp + i + nx * j] = a[1];
                    self.wp[k * pp + i + nx * j] = if k == 0 { 0.0 } else { f(x, y, g.z_w[k])[2] };
                }
            }
        }
        self.physical_to_state(project);
    }

    /// Recompute every physical field from the spectral state: velocities,
    /// wall model, means, CFL rate. Returns a diagnosis if a value is not finite.
    fn refresh(&mut self) -> Option<String> {
        let t0 = Instant::now();
        let g = &self.grid;
        let (ns, pp, nxh, nz) = (g.splane(), g.plane(), g.nxh(), g.nz);
        let (sp, pool) = (&self.spec, &self.pool);
        let (u, v, w) = (&self.u, &self.v, &self.w);
        (
            self.up.par_chunks_mut(pp),
            self.vp.par_chunks_mut(pp),
            self.wp.par_chunks_mut(pp),
            self.diag.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(k, (a, b, c, d))| {
                pool.with(|wk| {
                    let t = &mut wk.spec[..ns];
                    t.copy_from_slice(&u[k * ns..(k + 1) * ns]);
                    wk.fx.inv(&sp.fft, t, a, nxh);
                    t.copy_from_slice(&v[k * ns..(k + 1) * ns]);
                    wk.fx.inv(&sp.fft, t, b, nxh);
                    if k == 0 {
                        c.fill(0.0);
                    } else {
                        t.copy_from_slice(&w[k * ns..(k + 1) * ns]);
                        wk.fx.inv(&sp.fft, t, c, nxh);
                    }
                });
                let mut m = [0.0f64; 4];
                for ((&x, &y), &z) in a.iter().zip(b.iter()).zip(c.iter()) {
                    if !(x.is_finite() && y.is_finite() && z.is_finite()) {
                        m[3] += 1.0;
                    }
                    m[0] = m[0].max(x.abs());
                    m[1] = m[1].max(y.abs());
                    m[2] = m[2].max(z.abs());
                }
                *d = m;
            });
        let mut bad = None;
        let mut rate: f64 = 0.0;
        for k in 0..nz {
            let d = self.diag[k];
            if d[3] > 0.0 && bad.is_none() {
                bad = Some(format!(
                    "{} non-finite velocity values at level {k} (z = {:.4} m) after step {}",
                    d[3], g.z_c[k], self.steps
                ));
            }
            rate = rate.max(d[0] / g.dx).max(d[1] / g.dy);
            if k > 0 {
                rate = rate.max(d[2] / g.dz_w[k]);
            }
        }
        self.rate = rate;
        for k in 0..nz {
            self.umean[k] = self.u[k * ns].re;
            self.vmean[k] = self.v[k * ns].re;
        }
        self.pool.with(|wk| {
            self.wall.update(
                &self.grid,
                &self.spec,
                &self.sgs.filter2,
                &self.u[..ns],
                &self.v[..ns],
                wk,
            )
        });
        let s2: f64 = self.wall.ustar.iter().map(|x| x * x).sum();
        self.mean_ustar = (s2 / pp as f64).sqrt();
        if !self.mean_ustar.is_finite() && bad.is_none() {
            bad = Some(format!(
                "non-finite surface friction velocity after step {}",
                self.steps
            ));
        }
        if self.profiling {
            self.times.other += t0.elapsed().as_secs_f64();
        }
        bad
    }

    /// Strain, |S| and stresses of the present state (no coefficient update):
    /// fills the stress statistics.
    fn evaluate_stresses(&mut self) {
        self.strain_of_present_state();
        self.sgs_stresses();
        self.collect_stats();
    }

    /// Strain rate S_ij and |S| of the present velocity (wall model at z₁).
    fn strain_of_present_state(&mut self) {
        let g = &self.grid;
        sgs::strain_rate(
            g,
            &self.spec,
            &self.pool,
            &self.u,
            &self.v,
            &self.w,
            &self.wall,
            &mut self.strain,
        );
        sgs::strain_magnitude(g, &self.strain, &mut self.sabs);
    }

    /// Sub-grid stresses τ_ij from the present strain and coefficients.
    fn sgs_stresses(&mut self) {
        let g = &self.grid;
        self.sgs.stresses(
            g,
            &self.spec,
            &self.pool,
            &self.strain,
            &self.sabs,
            &self.wall,
            [&self.up, &self.vp, &self.wp],
            &mut self.tau,
            &mut self.stats,
        );
    }

    fn collect_stats(&mut self) {
        let g = &self.grid;
        let nz = g.nz;
        let mut vr: f64 = 0.0;
        for k in 0..nz {
            let st = self.stats[k];
            self.stress.resolved[k] = st.resolved;
            self.stress.sgs[k] = st.sgs;
            let lim = std::f64::consts::PI.powi(2) * (1.0 / (g.dx * g.dx) + 1.0 / (g.dy * g.dy))
                + 4.0 / g.dz_level(k).powi(2);
            vr = vr.max(st.nu_max * lim);
        }
        self.stress.resolved[nz] = [0.0; 2];
        self.stress.sgs[nz] = [0.0; 2];
        self.visc_rate = vr;
    }

    /// Advection term of the present state into `ru`, `rv`, `rw`.
    fn advection(&mut self) {
        let t0 = Instant::now();
        advection::padded_fields(
            &self.grid,
            &self.spec,
            &self.pool,
            &self.u,
            &self.v,
            &self.w,
            &mut self.fine,
        );
        advection::products(
            &self.grid,
            &self.spec,
            &self.pool,
            &self.fine,
            &mut self.ru,
            &mut self.rv,
            &mut self.rw,
        );
        if self.profiling {
            self.times.advection += t0.elapsed().as_secs_f64();
        }
    }

    /// The full right-hand side of the present state: advection − ∇·τ + forcing.
    fn right_hand_side(&mut self) {
        self.advection();
        let t0 = Instant::now();
        self.strain_of_present_state();
        let g = &self.grid;
        if self.sgs.due(self.steps) {
            let t1 = Instant::now();
            self.sgs.update_lasd(
                g,
                &self.spec,
                &self.pool,
                [&self.u, &self.v, &self.w],
                [&self.up, &self.vp, &self.wp],
                &self.strain,
                &self.sabs,
            );
            if self.profiling {
                self.times.lasd_update += t1.elapsed().as_secs_f64();
            }
        }
        self.sgs_stresses();
        let g = &self.grid;
        sgs::subtract_divergence(
            g,
            &self.tau,
            &mut self.ru,
            &mut self.rv,
            &mut self.rw,
            self.forcing,
        );
        self.collect_stats();
        if self.profiling {
            self.times.closure += t0.elapsed().as_secs_f64();
        }
    }

    /// u* = uⁿ + Δt (a Rⁿ + b Rⁿ⁻¹) + Δt S, then projection.
    fn advance(&mut self, dt: f64) {
        let t0 = Instant::now();
        let g = &self.grid;
        let (ns, pp, nxh) = (g.splane(), g.plane(), g.nxh());
        let (a, b) = if self.have_history {
            let r = dt / self.dt_prev;
            (1.0 + 0.5 * r, -0.5 * r)
        } else {
            (1.0, 0.0)
        };
        let has_src = self.has_src;
        let (sp, pool) = (&self.spec, &self.pool);
        (
            self.u.par_chunks_mut(ns),
            self.v.par_chunks_mut(ns),
            self.w.par_chunks_mut(ns),
            self.src.par_chunks_mut(3 * pp),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(k, (uk, vk, wk_, sk))| {
                let rng = k * ns..(k + 1) * ns;
                for (x, (r, q)) in [
                    (&mut *uk, (&self.ru[rng.clone()], &self.ru_old[rng.clone()])),
                    (&mut *vk, (&self.rv[rng.clone()], &self.rv_old[rng.clone()])),
                    (
                        &mut *wk_,
                        (&self.rw[rng.clone()], &self.rw_old[rng.clone()]),
                    ),
                ] {
                    for ((x, r), q) in x.iter_mut().zip(r).zip(q) {
                        *x += (r * a + q * b) * dt;
                    }
                }
                if has_src {
                    pool.with(|wk| {
                        let t = &mut wk.spec[..ns];
                        for (c, x) in [&mut *uk, &mut *vk, &mut *wk_].into_iter().enumerate() {
                            if c == 2 && k == 0 {
                                continue;
                            }
                            wk.fx.fwd(&sp.fft, &mut sk[c * pp..(c + 1) * pp], t, nxh);
                            zero_nyquist(g, t);
                            for (x, s) in x.iter_mut().zip(t.iter()) {
                                *x += s * dt;
                            }
                        }
                    });
                    sk.fill(0.0);
                }
            });
        self.pressure.project(
            &self.grid,
            &mut self.u,
            &mut self.v,
            &mut self.w,
            &mut self.phi,
        );
        self.has_src = false;
        self.pending = [0.0; 3];
        if self.profiling {
            self.times.pressure += t0.elapsed().as_secs_f64();
        }
    }

    // ---- diagnostics -------------------------------------------------------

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
        let g = &self.grid;
        let (ns, ny) = (g.splane(), g.ny);
        let area = g.lx * g.ly;
        let mut total = 0.0;
        for k in 0..g.nz {
            let mut plane = [0.0; 3];
            for (c, p) in plane.iter_mut().enumerate() {
                if c == 2 && k == 0 {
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
            total += area * (g.dz_c[k] * (plane[0] + plane[1]) + g.dz_w[k] * plane[2]);
        }
        total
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

    fn bilinear(&self, f: &[f64], k: usize, c: &Corner) -> f64 {
        let (nx, pp) = (self.grid.nx, self.grid.plane());
        let b = k * pp;
        (1.0 - c.ty) * ((1.0 - c.tx) * f[b + c.i0 + nx * c.j0] + c.tx * f[b + c.i1 + nx * c.j0])
            + c.ty * ((1.0 - c.tx) * f[b + c.i0 + nx * c.j1] + c.tx * f[b + c.i1 + nx * c.j1])
    }

    fn sample_point(&self, x: f64, y: f64, z: f64) -> [f64; 3] {
        let g = &self.grid;
        let c = Corner::new(g, x, y);
        let (u, v) = if z < g.z_c[0] {
            let f = self.wall.log_factor(z);
            (
                self.bilinear(&self.wall.uf, 0, &c) * f,
                self.bilinear(&self.wall.vf, 0, &c) * f,
            )
        } else {
            let (k0, k1, t) = Grid::locate_clamped(&g.z_c, z);
            (
                (1.0 - t) * self.bilinear(&self.up, k0, &c) + t * self.bilinear(&self.up, k1, &c),
                (1.0 - t) * self.bilinear(&self.vp, k0, &c) + t * self.bilinear(&self.vp, k1, &c),
            )
        };
        let (k0, k1, t) = Grid::locate_clamped(&g.z_w, z.clamp(0.0, g.lz));
        let wat = |k: usize| {
            if k >= g.nz {
                0.0
            } else {
                self.bilinear(&self.wp, k, &c)
            }
        };
        let w = (1.0 - t) * wat(k0) + t * wat(k1);
        [u, v, w]
    }
}

/// Horizontal interpolation corners of a point (nodes at cell centres).
struct Corner {
    i0: usize,
    i1: usize,
    j0: usize,
    j1: usize,
    tx: f64,
    ty: f64,
}

impl Corner {
    #[inline]
    fn new(g: &Grid, x: f64, y: f64) -> Corner {
        let (i0, i1, tx) = Grid::locate_periodic(x, g.dx, g.nx);
        let (j0, j1, ty) = Grid::locate_periodic(y, g.dy, g.ny);
        Corner {
            i0,
            i1,
            j0,
            j1,
            tx,
            ty,
        }
    }
}

impl Flow for LesFlow {
    fn domain(&self) -> Domain {
        Domain {
            lx: self.grid.lx,
            ly: self.grid.ly,
            lz: self.grid.lz,
        }
    }

    fn sample_velocity(
        &self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        u: &mut [f64],
        v: &mut [f64],
        w: &mut [f64],
    ) {
        for i in 0..x.len() {
            let s = self.sample_point(x[i], y[i], z[i]);
            u[i] = s[0];
            v[i] = s[1];
            w[i] = s[2];
        }
    }

    fn bed_patches(&self) -> BedPatches {
        BedPatches {
            nx: self.grid.nx,
            ny: self.grid.ny,
        }
    }

    fn surface_friction_velocity(&self, out: &mut [f64]) {
        out.copy_from_slice(&self.wall.ustar);
    }

    fn mean_surface_friction_velocity(&self) -> f64 {
        self.mean_ustar
    }

    fn local_friction_velocity(&self, z: f64) -> f64 {
        let g = &self.grid;
        let (k0, k1, t) = Grid::locate_clamped(&g.z_w, z);
        let at = |k: usize| {
            let (r, s) = (self.stress.resolved[k], self.stress.sgs[k]);
            ((r[0] + s[0]).powi(2) + (r[1] + s[1]).powi(2))
                .sqrt()
                .sqrt()
        };
        (1.0 - t) * at(k0) + t * at(k1)
    }

    fn mean_wind(&self, z: &[f64], out: &mut [f64]) {
        let g = &self.grid;
        for (o, &zi) in out.iter_mut().zip(z) {
            *o = if zi < g.z_c[0] {
                self.umean[0] * self.wall.log_factor(zi)
            } else {
                let (k0, k1, t) = Grid::locate_clamped(&g.z_c, zi);
                (1.0 - t) * self.umean[k0] + t * self.umean[k1]
            };
        }
    }

    fn add_particle_forces(
        &mut self,
        x: &[f64],
        y: &[f64],
        z: &[f64],
        fx: &[f64],
        fy: &[f64],
        fz: &[f64],
    ) {
        let g = &self.grid;
        let (nx, nz, pp) = (g.nx, g.nz, g.plane());
        let rho = self.cfg.density;
        for n in 0..x.len() {
            if !(x[n].is_finite() && y[n].is_finite() && z[n].is_finite()) {
                continue;
            }
            let c = Corner::new(g, x[n], y[n]);
            let corners = [
                (c.i0 + nx * c.j0, (1.0 - c.tx) * (1.0 - c.ty)),
                (c.i1 + nx * c.j0, c.tx * (1.0 - c.ty)),
                (c.i0 + nx * c.j1, (1.0 - c.tx) * c.ty),
                (c.i1 + nx * c.j1, c.tx * c.ty),
            ];
            let (k0, k1, t) = Grid::locate_clamped(&g.z_c, z[n]);
            for (k, wz) in [(k0, 1.0 - t), (k1, t)] {
                if wz == 0.0 {
                    continue;
                }
                let s = wz / (rho * g.volume_uvp(k));
                for &(p, wh) in &corners {
                    self.src[(k * 3) * pp + p] += fx[n] * wh * s;
                    self.src[(k * 3 + 1) * pp + p] += fy[n] * wh * s;
                }
            }
            // w: the interior faces 1..nz−1 (bed and top faces are fixed)
            let (a0, a1, t) = Grid::locate_clamped(&g.z_w[1..nz], z[n]);
            for (k, wz) in [(a0 + 1, 1.0 - t), (a1 + 1, t)] {
                if wz == 0.0 {
                    continue;
                }
                let s = wz / (rho * g.volume_w(k));
                for &(p, wh) in &corners {
                    self.src[(k * 3 + 2) * pp + p] += fz[n] * wh * s;
                }
            }
            self.pending[0] += fx[n];
            self.pending[1] += fy[n];
            self.pending[2] += fz[n];
            self.has_src = true;
        }
    }

    fn particle_force_total(&self) -> [f64; 3] {
        self.pending
    }

    fn max_stable_dt(&self) -> f64 {
        let adv = if self.rate > 0.0 {
            self.cfg.cfl / self.rate
        } else {
            f64::INFINITY
        };
        let visc = if self.visc_rate > 0.0 {
            self.cfg.diffusion_number / self.visc_rate
        } else {
            f64::INFINITY
        };
        adv.min(visc)
    }

    fn step(&mut self, dt: f64) -> Result<(), FlowError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(FlowError::Unstable {
                time: self.time,
                what: format!("time step dt = {dt} s is not a positive number"),
            });
        }
        let c = dt * self.rate;
        if c > 1.0 {
            return Err(FlowError::Unstable {
                time: self.time,
                what: format!(
                    "CFL number {c:.3} exceeds 1 for dt = {dt:.3e} s (max(|u|/dx, |v|/dy, |w|/dz) = {:.3e} s-1)",
                    self.rate
                ),
            });
        }
        let d = dt * self.visc_rate;
        if d > 1.0 {
            return Err(FlowError::Unstable {
                time: self.time,
                what: format!(
                    "diffusion number {d:.3} exceeds 1, the Adams-Bashforth 2 limit of the explicit sub-grid diffusion, for dt = {dt:.3e} s (nu_T,max (pi^2/dx^2 + pi^2/dy^2 + 4/dz^2) = {:.3e} s-1)",
                    self.visc_rate
                ),
            });
        }
        self.right_hand_side();
        self.advance(dt);
        std::mem::swap(&mut self.ru, &mut self.ru_old);
        std::mem::swap(&mut self.rv, &mut self.rv_old);
        std::mem::swap(&mut self.rw, &mut self.rw_old);
        self.have_history = true;
        self.dt_prev = dt;
        self.steps += 1;
        self.time += dt;
        self.sgs.lag_dt += dt;
        if self.profiling {
            self.times.steps += 1;
        }
        if let Some(what) = self.refresh() {
            return Err(FlowError::Unstable {
                time: self.time,
                what,
            });
        }
        Ok(())
    }

    fn model_name(&self) -> &'static str {
        "les"
    }

    fn two_way(&self) -> bool {
        true
    }

    fn needs_grain_turbulence_model(&self) -> bool {
        false
    }

    /// The physical velocities the grains sample (those of the last step).
    fn velocity_field(&self) -> Option<crate::flow::VelocityField> {
        let g = &self.grid;
        Some(crate::flow::VelocityField {
            x: (0..g.nx).map(|i| (i as f64 + 0.5) * g.dx).collect(),
            y: (0..g.ny).map(|j| (j as f64 + 0.5) * g.dy).collect(),
            z_centre: g.z_c.clone(),
            z_face: g.z_w[..g.nz].to_vec(),
            u: self.up.clone(),
            v: self.vp.clone(),
            w: self.wp.clone(),
        })
    }

    fn save_state(&self) -> Vec<u8> {
        LesFlow::save_state(self)
    }

    fn restore_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        LesFlow::restore_state(self, bytes)
    }
}
