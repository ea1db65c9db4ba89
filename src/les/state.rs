//! The state of the LES ([`LesFlow`]), its construction and its time step:
//! right-hand side (advection, sub-grid stresses, forcing), Adams–Bashforth
//! update with the particle source, projection, physical fields.

use super::diagnostics::{PhaseTimes, StressProfile};
use super::grid::Grid;
use super::pressure::Pressure;
use super::sgs::{PlaneStats, Sgs};
use super::spectral::{zero_nyquist, Spectral};
use super::wall::Wall;
use super::work::Pool;
use super::{advection, sgs, LesConfig};
use crate::flow::{log_law, FlowError};
use crate::scene::{Scene, SceneError};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;
use std::time::Instant;

/// The 3-D LES flow (see the module documentation).
pub struct LesFlow {
    pub(super) cfg: LesConfig,
    pub(super) grid: Grid,
    spec: Spectral,
    pub(super) pool: Pool,
    pressure: Pressure,
    pub(super) sgs: Sgs,
    pub(super) wall: Wall,
    /// Pressure-gradient forcing u*²/lz [m s⁻²].
    forcing: f64,
    // state (spectral)
    pub(super) u: Vec<Complex64>,
    pub(super) v: Vec<Complex64>,
    pub(super) w: Vec<Complex64>,
    pub(super) ru: Vec<Complex64>,
    pub(super) rv: Vec<Complex64>,
    pub(super) rw: Vec<Complex64>,
    pub(super) ru_old: Vec<Complex64>,
    pub(super) rv_old: Vec<Complex64>,
    pub(super) rw_old: Vec<Complex64>,
    phi: Vec<Complex64>,
    pub(super) dt_prev: f64,
    pub(super) have_history: bool,
    pub(super) steps: u64,
    pub(super) time: f64,
    // derived, physical
    pub(super) up: Vec<f64>,
    pub(super) vp: Vec<f64>,
    pub(super) wp: Vec<f64>,
    fine: Vec<f64>,
    strain: Vec<f64>,
    sabs: Vec<f64>,
    tau: Vec<Complex64>,
    pub(super) stats: Vec<PlaneStats>,
    diag: Vec<[f64; 4]>,
    pub(super) umean: Vec<f64>,
    pub(super) vmean: Vec<f64>,
    pub(super) stress: StressProfile,
    pub(super) rate: f64,
    pub(super) visc_rate: f64,
    pub(super) mean_ustar: f64,
    // particle source, physical bundle nz × 3 planes (u, v at uvp, w at faces)
    pub(super) src: Vec<f64>,
    /// The exact sums the parcels' forces are spread into before they enter
    /// `src` (made at the first spread, so a particle-free flow holds none).
    pub(super) force_sums: Option<super::coupling::ForceSums>,
    pub(super) pending: [f64; 3],
    pub(super) has_src: bool,
    /// The levels whose values this flow answers for (local indices): every
    /// level of a whole grid; a slab's own levels, without its halo planes
    /// (les::slab_flow), whose values the step's reductions must not see.
    pub(super) owned: std::ops::Range<usize>,
    /// The spread of the sampled velocity by height, kept up to date after
    /// each step when the grains get a sub-grid velocity
    /// (`les.grain_subgrid_turbulence`).
    pub(super) seen: Option<super::seen::SeenMoments>,
    // profiling
    pub(super) profiling: bool,
    pub(super) times: PhaseTimes,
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
        let mut f = LesFlow::allocate(cfg, g);
        f.initial_state();
        f
    }

    /// The LES's operators and zeroed fields on grid `g` (the whole grid or
    /// a slab of it, [`Grid::levels`]), owning every level, with no state.
    pub(super) fn allocate(cfg: LesConfig, g: Grid) -> LesFlow {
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
        LesFlow {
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
            force_sums: None,
            pending: [0.0; 3],
            has_src: false,
            owned: 0..nz,
            seen: cfg
                .grain_subgrid_turbulence
                .then(super::seen::SeenMoments::default),
            profiling: false,
            times: PhaseTimes::default(),
            cfg,
            grid: g,
            spec,
            pool,
            pressure,
            sgs,
            wall,
        }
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
            self.project();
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
    pub(super) fn refresh(&mut self) -> Option<String> {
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
                    if k == 0 && g.starts_at_bed() {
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
        for k in self.owned.clone() {
            let d = self.diag[k];
            if d[3] > 0.0 && bad.is_none() {
                bad = Some(format!(
                    "{} non-finite velocity values at level {} (z = {:.4} m) after step {}",
                    d[3],
                    g.first_level + k,
                    g.z_c[k],
                    self.steps
                ));
            }
            rate = rate.max(d[0] / g.dx).max(d[1] / g.dy);
            if k > 0 || !g.starts_at_bed() {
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
        // Grains that sample the mean air (`les.grain_air`) see no resolved
        // spread, so its moments would go unused.
        if let Some(seen) = self.seen.as_mut().filter(|_| !self.cfg.grains_see_mean_air) {
            seen.compute(&self.grid, &self.up, &self.vp, &self.wp, &self.wall);
        }
        if g.starts_at_bed() && !self.mean_ustar.is_finite() && bad.is_none() {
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
    pub(super) fn evaluate_stresses(&mut self) {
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

    pub(super) fn collect_stats(&mut self) {
        let g = &self.grid;
        let nz = g.nz;
        let mut vr: f64 = 0.0;
        for k in 0..nz {
            let st = self.stats[k];
            self.stress.resolved[k] = st.resolved;
            self.stress.sgs[k] = st.sgs;
            if self.owned.contains(&k) {
                let lim = std::f64::consts::PI.powi(2)
                    * (1.0 / (g.dx * g.dx) + 1.0 / (g.dy * g.dy))
                    + 4.0 / g.dz_level(k).powi(2);
                vr = vr.max(st.nu_max * lim);
            }
        }
        self.stress.resolved[nz] = [0.0; 2];
        self.stress.sgs[nz] = [0.0; 2];
        self.visc_rate = vr;
    }

    /// Advection term of the present state into `ru`, `rv`, `rw`.
    pub(super) fn advection(&mut self) {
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
        self.right_hand_side_with(|_| {});
    }

    /// [`LesFlow::right_hand_side`], calling `after_lasd` on the closure
    /// right after an update of its coefficients (a slab refreshes its halo
    /// planes of the Lagrangian averages there).
    pub(super) fn right_hand_side_with(&mut self, mut after_lasd: impl FnMut(&mut Sgs)) {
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
            after_lasd(&mut self.sgs);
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
        self.add_increment(dt);
        self.project();
        self.source_applied();
        if self.profiling {
            self.times.pressure += t0.elapsed().as_secs_f64();
        }
    }

    /// Make the velocity divergence-free (the serial projection, every level).
    fn project(&mut self) {
        self.pressure.project(
            &self.grid,
            &mut self.u,
            &mut self.v,
            &mut self.w,
            &mut self.phi,
        );
    }

    /// The particle source has entered the state: clear its bookkeeping.
    pub(super) fn source_applied(&mut self) {
        self.has_src = false;
        self.pending = [0.0; 3];
    }

    /// u* = uⁿ + Δt (a Rⁿ + b Rⁿ⁻¹) + Δt S on every level, before projection.
    pub(super) fn add_increment(&mut self, dt: f64) {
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
                            if c == 2 && k == 0 && g.starts_at_bed() {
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
    }

    /// One time step of `dt` ([`Flow::step`] of the LES): refused beyond the
    /// CFL and diffusion limits; then the right-hand side, the Adams–Bashforth
    /// update with the particle source, the projection and the physical fields
    /// of the new state.
    ///
    /// [`Flow::step`]: crate::flow::Flow::step
    pub(super) fn time_step(&mut self, dt: f64) -> Result<(), FlowError> {
        self.check_step(dt)?;
        self.right_hand_side();
        self.advance(dt);
        self.end_step(dt);
        if let Some(what) = self.refresh() {
            return Err(FlowError::Unstable {
                time: self.time,
                what,
            });
        }
        Ok(())
    }

    /// Refuse a step `dt` beyond the CFL and diffusion limits of the present
    /// state, or one that is not a positive number.
    pub(super) fn check_step(&self, dt: f64) -> Result<(), FlowError> {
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
        Ok(())
    }

    /// After the update of a step `dt`: the right-hand side becomes the
    /// history, the clocks advance.
    pub(super) fn end_step(&mut self, dt: f64) {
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
    }
}
