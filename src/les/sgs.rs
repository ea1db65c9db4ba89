//! Sub-grid stresses τ_ij = −2 ν_T S_ij: the scale-dependent Lagrangian
//! dynamic model (LASD) of Bou-Zeid, Meneveau & Parlange (2005), built on the
//! Lagrangian averaging of Meneveau, Lund & Cabot (1996) and the dynamic
//! procedure of Germano et al. (1991) and Lilly (1992); and, as the cheap
//! option, the Smagorinsky (1963) model with the wall damping of
//! Mason & Thomson (1992). See docs/model.md §5.4.
//!
//! Placement. S_11, S_22, S_33, S_12 are formed at uvp nodes, S_13, S_23 at
//! w nodes. The closure is evaluated on "closure levels": level 0 is the first
//! uvp node z₁, where the wall model gives ∂u/∂z and ∂v/∂z (as in the JHU
//! code), and level k ≥ 1 is face k, where the uvp-node components are
//! interpolated linearly. τ_13, τ_23 use ν_T of their face; τ_11, τ_22, τ_33,
//! τ_12 at uvp node k use ½ (ν_T(k) + ν_T(k+1)) (ν_T(0) at k = 0, and the
//! value of the highest level at the top). At the bed τ_13, τ_23 are the
//! wall-model stresses, at the top zero (stress-free).
//!
//! The molecular viscosity of the air is added to ν_T.

use super::grid::Grid;
use super::spectral::{ik, zero_nyquist, Spectral, SpectralFilter};
use super::wall::Wall;
use super::work::Pool;
use crate::flow::KARMAN;
use crate::scene::Closure;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;

/// Components of a symmetric tensor bundle, in storage order.
pub const S11: usize = 0;
pub const S22: usize = 1;
pub const S33: usize = 2;
pub const S12: usize = 3;
pub const S13: usize = 4;
pub const S23: usize = 5;
/// Index pairs (i, j) of the six components (0 = x, 1 = y, 2 = z).
pub const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
/// Multiplicity of each component in a double contraction A:B.
pub const WEIGHT: [f64; 6] = [1.0, 1.0, 1.0, 2.0, 2.0, 2.0];

/// Per-plane statistics of a stress evaluation: resolved ⟨u'w'⟩, ⟨v'w'⟩ and
/// SGS ⟨τ13⟩, ⟨τ23⟩ at face k (the wall stress at k = 0), and max ν_T of level k.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlaneStats {
    pub resolved: [f64; 2],
    pub sgs: [f64; 2],
    pub nu_max: f64,
}

/// Initial coefficient of the Lagrangian averages, C² = 0.03 (docs/model.md §5.4; Bou-Zeid et al. 2005).
pub const LASD_INITIAL_C2: f64 = 0.03;
/// Time-scale coefficient θ of T = θ Δ (F_LM F_MM)^{−1/8} (Meneveau et al. 1996).
pub const LASD_THETA: f64 = 1.5;
/// Lower bound of β = C²_4Δ / C²_2Δ (Bou-Zeid et al. 2005).
pub const LASD_BETA_MIN: f64 = 0.125;

/// State and parameters of the sub-grid closure.
#[derive(Debug, Clone)]
pub struct Sgs {
    pub closure: Closure,
    /// Smagorinsky constant C_s.
    pub cs: f64,
    /// Steps between updates of the LASD coefficient.
    pub interval: u64,
    /// Mason–Thomson mixing length² per closure level (Smagorinsky).
    pub lambda2: Vec<f64>,
    /// C²_Δ per point of every closure level (LASD), `nz × plane`.
    pub c2: Vec<f64>,
    /// Lagrangian averages F_LM, F_MM, F_QN, F_NN, `nz × 4 × plane`.
    pub f_avg: Vec<f64>,
    /// Scratch of the next F values (same layout).
    f_next: Vec<f64>,
    /// Whether the Lagrangian averages have been initialised.
    pub initialized: bool,
    /// Time accumulated since the last coefficient update (Δt_L).
    pub lag_dt: f64,
    pub filter2: SpectralFilter,
    pub filter4: SpectralFilter,
    /// Heights of the closure levels.
    pub levels: Vec<f64>,
    /// Molecular kinematic viscosity [m² s⁻¹].
    pub nu_mol: f64,
    /// Δ² of every closure level.
    pub delta2: Vec<f64>,
}

impl Sgs {
    pub fn new(g: &Grid, closure: Closure, cs: f64, interval: u64, z0: f64, nu_mol: f64) -> Sgs {
        let nz = g.nz;
        let pp = g.plane();
        let lambda2 = (0..nz)
            .map(|k| {
                let d = cs * g.filter_width(k);
                let l = KARMAN * (g.z_level(k) + z0);
                1.0 / (1.0 / (d * d) + 1.0 / (l * l))
            })
            .collect();
        let lasd = closure == Closure::Lasd;
        Sgs {
            closure,
            cs,
            interval: interval.max(1),
            lambda2,
            c2: vec![if lasd { LASD_INITIAL_C2 } else { 0.0 }; if lasd { nz * pp } else { 0 }],
            f_avg: vec![0.0; if lasd { 4 * nz * pp } else { 0 }],
            f_next: vec![0.0; if lasd { 4 * nz * pp } else { 0 }],
            initialized: false,
            lag_dt: 0.0,
            filter2: SpectralFilter::new(g, 2.0),
            filter4: SpectralFilter::new(g, 4.0),
            levels: (0..nz).map(|k| g.z_level(k)).collect(),
            nu_mol,
            delta2: (0..nz).map(|k| g.filter_width(k).powi(2)).collect(),
        }
    }

    /// Forget the Lagrangian averages (a new velocity field was imposed): the
    /// next update initialises them from the new field, as at a fresh start.
    pub fn reset_averages(&mut self) {
        self.initialized = false;
        self.lag_dt = 0.0;
        if self.closure == Closure::Lasd {
            self.c2.fill(LASD_INITIAL_C2);
            self.f_avg.fill(0.0);
        }
    }

    /// Whether the LASD coefficient is updated before the stresses of step `n`.
    pub fn due(&self, n: u64) -> bool {
        self.closure == Closure::Lasd && n.is_multiple_of(self.interval)
    }

    /// Plane mean of C²_Δ per closure level (for Smagorinsky λ²/Δ²).
    pub fn coefficient_profile(&self, g: &Grid) -> Vec<f64> {
        let pp = g.plane();
        (0..g.nz)
            .map(|k| match self.closure {
                Closure::Lasd => self.c2[k * pp..(k + 1) * pp].iter().sum::<f64>() / pp as f64,
                Closure::Smagorinsky => self.lambda2[k] / g.filter_width(k).powi(2),
            })
            .collect()
    }

    /// ν_T + ν (molecular) over the plane of level `k`, from |S|.
    fn viscosity_plane(&self, g: &Grid, k: usize, sabs: &[f64], out: &mut [f64]) {
        let mol = self.nu_mol;
        match self.closure {
            Closure::Smagorinsky => {
                let l2 = self.lambda2[k];
                for (o, &s) in out.iter_mut().zip(sabs) {
                    *o = l2 * s + mol;
                }
            }
            Closure::Lasd => {
                let d2 = self.delta2[k];
                let c2 = plane(&self.c2, k, g.plane());
                for ((o, &s), &c) in out.iter_mut().zip(sabs).zip(c2) {
                    *o = c * d2 * s + mol;
                }
            }
        }
    }

    /// Stresses of every plane into the spectral bundle `tau` (`nz × 6`
    /// planes, components in [`S11`].. order; τ13, τ23 at faces), and the
    /// per-plane statistics.
    #[allow(clippy::too_many_arguments)]
    pub fn stresses(
        &self,
        g: &Grid,
        sp: &Spectral,
        pool: &Pool,
        strain: &[f64],
        sabs: &[f64],
        wall: &Wall,
        vel: [&[f64]; 3],
        tau: &mut [Complex64],
        stats: &mut [PlaneStats],
    ) {
        let ns = g.splane();
        let pp = g.plane();
        let nz = g.nz;
        let nxh = g.nxh();
        let [up, vp, wp] = vel;
        (tau.par_chunks_mut(6 * ns), stats.par_iter_mut())
            .into_par_iter()
            .enumerate()
            .for_each(|(k, (tk, st))| {
                pool.with(|wk| {
                    let (nu0, rest) = wk.phys.split_at_mut(pp);
                    let (nu1, rest) = rest.split_at_mut(pp);
                    let tmp = &mut rest[..pp];
                    let sab = |l: usize| &sabs[l * pp..(l + 1) * pp];
                    self.viscosity_plane(g, k, sab(k), nu0);
                    let numax = nu0.iter().fold(0.0f64, |m, &x| m.max(x));
                    let kn = (k + 1).min(nz - 1);
                    if k > 0 && kn != k {
                        self.viscosity_plane(g, kn, sab(kn), nu1);
                        for (a, &b) in nu1.iter_mut().zip(nu0.iter()) {
                            *a = 0.5 * (*a + b);
                        }
                    } else {
                        nu1.copy_from_slice(nu0);
                    }
                    let s_of = |c: usize| &strain[(k * 6 + c) * pp..(k * 6 + c + 1) * pp];
                    for c in [S11, S22, S33, S12] {
                        for ((t, &n), &s) in tmp.iter_mut().zip(nu1.iter()).zip(s_of(c)) {
                            *t = -2.0 * n * s;
                        }
                        wk.fx.fwd(&sp.fft, tmp, &mut tk[c * ns..(c + 1) * ns], nxh);
                    }
                    for (c, wallt) in [(S13, &wall.tau13), (S23, &wall.tau23)] {
                        if k == 0 {
                            tmp.copy_from_slice(wallt);
                        } else {
                            for ((t, &n), &s) in tmp.iter_mut().zip(nu0.iter()).zip(s_of(c)) {
                                *t = -2.0 * n * s;
                            }
                        }
                        wk.fx.fwd(&sp.fft, tmp, &mut tk[c * ns..(c + 1) * ns], nxh);
                    }
                    st.sgs = [tk[S13 * ns].re, tk[S23 * ns].re];
                    st.nu_max = numax;
                    st.resolved = [0.0, 0.0];
                    if k > 0 {
                        let gw = g.face_weight_lower(k);
                        let (ul, uk) = (&up[(k - 1) * pp..k * pp], &up[k * pp..(k + 1) * pp]);
                        let (vl, vk) = (&vp[(k - 1) * pp..k * pp], &vp[k * pp..(k + 1) * pp]);
                        let wkk = &wp[k * pp..(k + 1) * pp];
                        let (mut su, mut sv, mut sw, mut suw, mut svw) = (0.0, 0.0, 0.0, 0.0, 0.0);
                        for i in 0..pp {
                            let ub = gw * ul[i] + (1.0 - gw) * uk[i];
                            let vb = gw * vl[i] + (1.0 - gw) * vk[i];
                            su += ub;
                            sv += vb;
                            sw += wkk[i];
                            suw += ub * wkk[i];
                            svw += vb * wkk[i];
                        }
                        let n = pp as f64;
                        st.resolved = [suw / n - su * sw / (n * n), svw / n - sv * sw / (n * n)];
                    }
                })
            });
    }

    /// Update the LASD coefficient C²_Δ of every level (docs/model.md §5.4), with
    /// Δt_L = the time accumulated since the previous update.
    #[allow(clippy::too_many_arguments)]
    pub fn update_lasd(
        &mut self,
        g: &Grid,
        sp: &Spectral,
        pool: &Pool,
        spec: [&[Complex64]; 3],
        vel: [&[f64]; 3],
        strain: &[f64],
        sabs: &[f64],
    ) {
        let pp = g.plane();
        let dtl = self.lag_dt;
        let init = !self.initialized;
        let mut f_next = std::mem::take(&mut self.f_next);
        let mut c2 = std::mem::take(&mut self.c2);
        {
            let this = &*self;
            (f_next.par_chunks_mut(4 * pp), c2.par_chunks_mut(pp))
                .into_par_iter()
                .enumerate()
                .for_each(|(k, (fk, ck))| {
                    pool.with(|wk| {
                        this.lasd_level(k, g, sp, wk, spec, vel, strain, sabs, dtl, init, fk, ck);
                    })
                });
        }
        std::mem::swap(&mut self.f_avg, &mut f_next);
        self.f_next = f_next;
        self.c2 = c2;
        self.initialized = true;
        self.lag_dt = 0.0;
    }

    #[allow(clippy::too_many_arguments)]
    fn lasd_level<'a>(
        &self,
        k: usize,
        g: &Grid,
        sp: &Spectral,
        wk: &mut super::work::Work,
        spec: [&'a [Complex64]; 3],
        vel: [&'a [f64]; 3],
        strain: &[f64],
        sabs: &'a [f64],
        dtl: f64,
        init: bool,
        fk: &mut [f64],
        ck: &mut [f64],
    ) {
        let (nx, ny, nz) = (g.nx, g.ny, g.nz);
        let pp = g.plane();
        let ns = g.splane();
        let nxh = g.nxh();
        let [u, v, w] = spec;
        let [up, vp, wp] = vel;
        let sl = |f: &'a [Complex64], l: usize| -> &'a [Complex64] { plane(f, l, ns) };
        let pl = |f: &'a [f64], l: usize| -> &'a [f64] { plane(f, l, pp) };
        let zero = Complex64::new(0.0, 0.0);

        let mut sit = wk.spec.chunks_mut(ns);
        let su: [&mut [Complex64]; 3] =
            std::array::from_fn(|_| sit.next().expect("spectral temps"));
        let ss: [&mut [Complex64]; 6] =
            std::array::from_fn(|_| sit.next().expect("spectral temps"));
        let st = sit.next().expect("spectral temps");
        let mut pit = wk.phys.chunks_mut(pp);
        let mut take = || pit.next().expect("physical temps");
        let lv: [&mut [f64]; 3] = std::array::from_fn(|_| take());
        let mut ls: [&mut [f64]; 6] = std::array::from_fn(|_| take());
        let vbar: [&mut [f64]; 3] = std::array::from_fn(|_| take());
        let vhat: [&mut [f64]; 3] = std::array::from_fn(|_| take());
        let sbar: [&mut [f64]; 6] = std::array::from_fn(|_| take());
        let shat: [&mut [f64]; 6] = std::array::from_fn(|_| take());
        let sbar_abs = take();
        let shat_abs = take();
        let mut acc: [&mut [f64]; 4] = std::array::from_fn(|_| take());
        let prod = take();
        let fb = take();
        let fh = take();
        let gb = take();
        let gh = take();
        let fx = &mut wk.fx;

        // 1. velocities at the level, spectral and physical
        if k == 0 {
            su[0].copy_from_slice(sl(u, 0));
            su[1].copy_from_slice(sl(v, 0));
            for (d, s) in su[2].iter_mut().zip(sl(w, 1)) {
                *d = s * 0.5;
            }
            lv[0].copy_from_slice(pl(up, 0));
            lv[1].copy_from_slice(pl(vp, 0));
            for (d, s) in lv[2].iter_mut().zip(pl(wp, 1)) {
                *d = 0.5 * s;
            }
        } else {
            let a = g.face_weight_lower(k);
            let b = 1.0 - a;
            for (f, d) in [(u, 0usize), (v, 1)] {
                let (lo, hi) = (sl(f, k - 1), sl(f, k));
                for ((o, l), h) in su[d].iter_mut().zip(lo).zip(hi) {
                    *o = l * a + h * b;
                }
            }
            su[2].copy_from_slice(sl(w, k));
            for (f, d) in [(up, 0usize), (vp, 1)] {
                let (lo, hi) = (pl(f, k - 1), pl(f, k));
                for ((o, l), h) in lv[d].iter_mut().zip(lo).zip(hi) {
                    *o = a * l + b * h;
                }
            }
            lv[2].copy_from_slice(pl(wp, k));
        }

        // 2. strain at the level, physical (from the strain bundle) and spectral
        let sb = |l: usize, c: usize| &strain[(l * 6 + c) * pp..(l * 6 + c + 1) * pp];
        if k == 0 {
            for (c, l) in ls.iter_mut().enumerate() {
                l.copy_from_slice(sb(0, c));
            }
        } else {
            let a = g.face_weight_lower(k);
            for c in [S11, S22, S33, S12] {
                for ((o, l), h) in ls[c].iter_mut().zip(sb(k - 1, c)).zip(sb(k, c)) {
                    *o = a * l + (1.0 - a) * h;
                }
            }
            ls[S13].copy_from_slice(sb(k, S13));
            ls[S23].copy_from_slice(sb(k, S23));
        }
        for ix in 0..nxh {
            let kx = g.kx[ix];
            for jy in 0..ny {
                let s = ix * ny + jy;
                let ky = g.ky[jy];
                ss[S11][s] = ik(kx, su[0][s]);
                ss[S22][s] = ik(ky, su[1][s]);
                ss[S12][s] = (ik(ky, su[0][s]) + ik(kx, su[1][s])) * 0.5;
            }
        }
        if k == 0 {
            let w1 = sl(w, 1);
            let inv = 1.0 / g.dz_c[0];
            for (o, a) in ss[S33].iter_mut().zip(w1) {
                *o = a * inv;
            }
            for c in [S13, S23] {
                prod.copy_from_slice(sb(0, c));
                fx.fwd(&sp.fft, prod, ss[c], nxh);
            }
        } else {
            let a = g.face_weight_lower(k);
            let (wl, wc) = (sl(w, k - 1), sl(w, k));
            // w at face k + 1 (zero at the top face)
            let wu = (k + 1 < nz).then(|| sl(w, k + 1));
            let (il, iu) = (a / g.dz_c[k - 1], (1.0 - a) / g.dz_c[k]);
            for s in 0..ns {
                let up_ = wu.map_or(zero, |x| x[s]);
                ss[S33][s] = (wc[s] - wl[s]) * il + (up_ - wc[s]) * iu;
            }
            let idz = 1.0 / g.dz_w[k];
            let (ul, uc) = (sl(u, k - 1), sl(u, k));
            let (vl, vc) = (sl(v, k - 1), sl(v, k));
            for ix in 0..nxh {
                let kx = g.kx[ix];
                for jy in 0..ny {
                    let s = ix * ny + jy;
                    ss[S13][s] = ((uc[s] - ul[s]) * idz + ik(kx, wc[s])) * 0.5;
                    ss[S23][s] = ((vc[s] - vl[s]) * idz + ik(g.ky[jy], wc[s])) * 0.5;
                }
            }
        }

        // 3. test-filtered velocities and strains at 2Δ (bar) and 4Δ (hat)
        let (f2, f4) = (&self.filter2, &self.filter4);
        for i in 0..3 {
            f2.apply(su[i], st, ny);
            fx.inv(&sp.fft, st, vbar[i], f2.ncols);
            f4.apply(su[i], st, ny);
            fx.inv(&sp.fft, st, vhat[i], f4.ncols);
        }
        for c in 0..6 {
            f2.apply(ss[c], st, ny);
            fx.inv(&sp.fft, st, sbar[c], f2.ncols);
            f4.apply(ss[c], st, ny);
            fx.inv(&sp.fft, st, shat[c], f4.ncols);
        }
        for i in 0..pp {
            let (mut a, mut b) = (0.0, 0.0);
            for c in 0..6 {
                a += WEIGHT[c] * sbar[c][i] * sbar[c][i];
                b += WEIGHT[c] * shat[c][i] * shat[c][i];
            }
            sbar_abs[i] = (2.0 * a).sqrt();
            shat_abs[i] = (2.0 * b).sqrt();
        }

        // 4. L:M, M:M, Q:N, N:N
        let delta = g.filter_width(k);
        let d2 = 2.0 * delta * delta;
        for a in acc.iter_mut() {
            a.fill(0.0);
        }
        let sabs_k = pl(sabs, k);
        let spare = &mut *su[0];
        for c in 0..6 {
            let (ci, cj) = PAIRS[c];
            for i in 0..pp {
                prod[i] = lv[ci][i] * lv[cj][i];
            }
            fx.fwd(&sp.fft, prod, st, f2.ncols);
            f2.apply(st, spare, ny);
            fx.inv(&sp.fft, spare, fb, f2.ncols);
            f4.apply(st, spare, ny);
            fx.inv(&sp.fft, spare, fh, f4.ncols);
            for i in 0..pp {
                prod[i] = sabs_k[i] * ls[c][i];
            }
            fx.fwd(&sp.fft, prod, st, f2.ncols);
            f2.apply(st, spare, ny);
            fx.inv(&sp.fft, spare, gb, f2.ncols);
            f4.apply(st, spare, ny);
            fx.inv(&sp.fft, spare, gh, f4.ncols);
            let wgt = WEIGHT[c];
            // Two passes, (L, M) then (Q, N), each over operands bound to
            // slices of length pp: no bounds checks, and few enough streams
            // that every pointer stays in a register (in one pass of 14
            // streams they were reloaded from the stack at every point).
            // The same operations per point in the same order: the same bits.
            let [a_lm, a_mm, a_qn, a_nn] = &mut acc;
            for (bar, f, gf, abs, s_c, scale, a_x, a_xx) in [
                (
                    &vbar,
                    &*fb,
                    &*gb,
                    &*sbar_abs,
                    &sbar[c],
                    4.0,
                    &mut **a_lm,
                    &mut **a_mm,
                ),
                (
                    &vhat,
                    &*fh,
                    &*gh,
                    &*shat_abs,
                    &shat[c],
                    16.0,
                    &mut **a_qn,
                    &mut **a_nn,
                ),
            ] {
                let (vi, vj) = (&bar[ci][..pp], &bar[cj][..pp]);
                let (f, gf, abs, s_c) = (&f[..pp], &gf[..pp], &abs[..pp], &s_c[..pp]);
                let (a_x, a_xx) = (&mut a_x[..pp], &mut a_xx[..pp]);
                for i in 0..pp {
                    let l = f[i] - vi[i] * vj[i];
                    let m = d2 * (gf[i] - scale * abs[i] * s_c[i]);
                    a_x[i] += wgt * l * m;
                    a_xx[i] += wgt * m * m;
                }
            }
        }

        // 5. Lagrangian averages along pathlines and the coefficient
        let (flm, rest) = fk.split_at_mut(pp);
        let (fmm, rest) = rest.split_at_mut(pp);
        let (fqn, fnn) = rest.split_at_mut(pp);
        let zk = self.levels[k];
        for j in 0..ny {
            for i in 0..nx {
                let p = i + nx * j;
                let (lm, mm, qn, nn) = (acc[0][p], acc[1][p], acc[2][p], acc[3][p]);
                let (a_lm, a_mm, a_qn, a_nn) = if init {
                    (LASD_INITIAL_C2 * mm, mm, LASD_INITIAL_C2 * nn, nn)
                } else {
                    let xi = i as f64 - lv[0][p] * dtl / g.dx;
                    let yj = j as f64 - lv[1][p] * dtl / g.dy;
                    let z = zk - lv[2][p] * dtl;
                    let f = self.upstream(g, xi, yj, z);
                    let t1 = LASD_THETA * delta * (f[0] * f[1]).max(1e-32).powf(-0.125);
                    let e1 = (dtl / t1) / (1.0 + dtl / t1);
                    let t2 = LASD_THETA * delta * (f[2] * f[3]).max(1e-32).powf(-0.125);
                    let e2 = (dtl / t2) / (1.0 + dtl / t2);
                    (
                        (e1 * lm + (1.0 - e1) * f[0]).max(0.0),
                        e1 * mm + (1.0 - e1) * f[1],
                        (e2 * qn + (1.0 - e2) * f[2]).max(0.0),
                        e2 * nn + (1.0 - e2) * f[3],
                    )
                };
                flm[p] = a_lm;
                fmm[p] = a_mm;
                fqn[p] = a_qn;
                fnn[p] = a_nn;
                ck[p] = lasd_coefficient(a_lm, a_mm, a_qn, a_nn);
            }
        }
    }

    /// F_LM, F_MM, F_QN, F_NN of the previous update at fractional node
    /// indices (xi, yj) (periodic) and height z (clamped to the levels),
    /// by trilinear interpolation.
    fn upstream(&self, g: &Grid, xi: f64, yj: f64, z: f64) -> [f64; 4] {
        let (nx, ny) = (g.nx, g.ny);
        let pp = g.plane();
        let fxi = crate::numerics::floor(xi);
        let tx = xi - fxi;
        let i0 = (fxi as i64).rem_euclid(nx as i64) as usize;
        let i1 = if i0 + 1 == nx { 0 } else { i0 + 1 };
        let fyj = crate::numerics::floor(yj);
        let ty = yj - fyj;
        let j0 = (fyj as i64).rem_euclid(ny as i64) as usize;
        let j1 = if j0 + 1 == ny { 0 } else { j0 + 1 };
        let (k0, k1, tz) = Grid::locate_clamped(&self.levels, z);
        let mut out = [0.0; 4];
        for (q, o) in out.iter_mut().enumerate() {
            let at = |k: usize, i: usize, j: usize| self.f_avg[(k * 4 + q) * pp + i + nx * j];
            let c0 = (1.0 - ty) * ((1.0 - tx) * at(k0, i0, j0) + tx * at(k0, i1, j0))
                + ty * ((1.0 - tx) * at(k0, i0, j1) + tx * at(k0, i1, j1));
            let c1 = (1.0 - ty) * ((1.0 - tx) * at(k1, i0, j0) + tx * at(k1, i1, j0))
                + ty * ((1.0 - tx) * at(k1, i0, j1) + tx * at(k1, i1, j1));
            *o = (1.0 - tz) * c0 + tz * c1;
        }
        out
    }
}

/// Plane `l` of a plane-major field with planes of `n` values.
#[inline]
pub fn plane<T>(f: &[T], l: usize, n: usize) -> &[T] {
    &f[l * n..(l + 1) * n]
}

/// C²_Δ from the Lagrangian averages (Bou-Zeid et al. 2005, eqs. 12–15):
/// C²_2Δ = F_LM/F_MM, C²_4Δ = F_QN/F_NN, β = C²_4Δ/C²_2Δ ≥ 1/8,
/// C²_Δ = C²_2Δ/β ≥ 0 (0 where the averages vanish).
#[inline]
pub fn lasd_coefficient(flm: f64, fmm: f64, fqn: f64, fnn: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let c2_2 = if fmm > TINY { flm / fmm } else { 0.0 };
    let c2_4 = if fnn > TINY { fqn / fnn } else { 0.0 };
    if c2_2 <= 0.0 {
        return 0.0;
    }
    let beta = (c2_4 / c2_2).max(LASD_BETA_MIN);
    (c2_2 / beta).max(0.0)
}

/// Strain rate of every plane into the physical bundle `strain` (`nz × 6`
/// planes): S11, S22, S33, S12 at uvp node k, S13, S23 at closure level k
/// (face k, or z₁ with the wall-model gradient at k = 0).
#[allow(clippy::too_many_arguments)]
pub fn strain_rate(
    g: &Grid,
    sp: &Spectral,
    pool: &Pool,
    u: &[Complex64],
    v: &[Complex64],
    w: &[Complex64],
    wall: &Wall,
    strain: &mut [f64],
) {
    let ns = g.splane();
    let pp = g.plane();
    let ny = g.ny;
    let nz = g.nz;
    let nxh = g.nxh();
    let zero = Complex64::new(0.0, 0.0);
    strain
        .par_chunks_mut(6 * pp)
        .enumerate()
        .for_each(|(k, out)| {
            pool.with(|wk| {
                let t = &mut wk.spec[..ns];
                let uk = &u[k * ns..(k + 1) * ns];
                let vk = &v[k * ns..(k + 1) * ns];
                let wc = &w[k * ns..(k + 1) * ns];
                let wu = if k + 1 < nz {
                    &w[(k + 1) * ns..(k + 2) * ns]
                } else {
                    &w[..0]
                };
                let put = |c: usize,
                           t: &mut [Complex64],
                           fx: &mut super::work::FftCtx,
                           out: &mut [f64]| {
                    fx.inv(&sp.fft, t, &mut out[c * pp..(c + 1) * pp], nxh);
                };
                for ix in 0..nxh {
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        t[s] = ik(g.kx[ix], uk[s]);
                    }
                }
                put(S11, t, &mut wk.fx, out);
                for ix in 0..nxh {
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        t[s] = ik(g.ky[jy], vk[s]);
                    }
                }
                put(S22, t, &mut wk.fx, out);
                let idz = 1.0 / g.dz_c[k];
                for s in 0..ns {
                    let a = if wu.is_empty() { zero } else { wu[s] };
                    t[s] = (a - wc[s]) * idz;
                }
                put(S33, t, &mut wk.fx, out);
                for ix in 0..nxh {
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        t[s] = (ik(g.ky[jy], uk[s]) + ik(g.kx[ix], vk[s])) * 0.5;
                    }
                }
                put(S12, t, &mut wk.fx, out);
                if k == 0 {
                    // z₁: ½ (∂u/∂z|wall model + ∂w/∂x), ∂w/∂x at z₁ = ½ ∂w/∂x at face 1
                    let w1 = &w[ns..2 * ns];
                    for (c, kk, grad) in [(S13, 0usize, &wall.dudz), (S23, 1, &wall.dvdz)] {
                        for ix in 0..nxh {
                            for jy in 0..ny {
                                let s = ix * ny + jy;
                                let kw = if kk == 0 { g.kx[ix] } else { g.ky[jy] };
                                t[s] = ik(kw, w1[s]) * 0.25;
                            }
                        }
                        put(c, t, &mut wk.fx, out);
                        for (o, gr) in out[c * pp..(c + 1) * pp].iter_mut().zip(grad.iter()) {
                            *o += 0.5 * gr;
                        }
                    }
                } else {
                    let ul = &u[(k - 1) * ns..k * ns];
                    let vl = &v[(k - 1) * ns..k * ns];
                    let idz = 1.0 / g.dz_w[k];
                    for ix in 0..nxh {
                        for jy in 0..ny {
                            let s = ix * ny + jy;
                            t[s] = ((uk[s] - ul[s]) * idz + ik(g.kx[ix], wc[s])) * 0.5;
                        }
                    }
                    put(S13, t, &mut wk.fx, out);
                    for ix in 0..nxh {
                        for jy in 0..ny {
                            let s = ix * ny + jy;
                            t[s] = ((vk[s] - vl[s]) * idz + ik(g.ky[jy], wc[s])) * 0.5;
                        }
                    }
                    put(S23, t, &mut wk.fx, out);
                }
            })
        });
}

/// |S| = √(2 S_ij S_ij) at every closure level into `sabs` (`nz` planes).
pub fn strain_magnitude(g: &Grid, strain: &[f64], sabs: &mut [f64]) {
    let pp = g.plane();
    sabs.par_chunks_mut(pp).enumerate().for_each(|(k, out)| {
        let sb = |l: usize, c: usize| &strain[(l * 6 + c) * pp..(l * 6 + c + 1) * pp];
        if k == 0 {
            for (i, o) in out.iter_mut().enumerate() {
                let mut a = 0.0;
                for (c, w) in WEIGHT.iter().enumerate() {
                    let s = sb(0, c)[i];
                    a += w * s * s;
                }
                *o = (2.0 * a).sqrt();
            }
        } else {
            let gw = g.face_weight_lower(k);
            let hw = 1.0 - gw;
            let (l11, l22, l33, l12) = (
                sb(k - 1, S11),
                sb(k - 1, S22),
                sb(k - 1, S33),
                sb(k - 1, S12),
            );
            let (h11, h22, h33, h12) = (sb(k, S11), sb(k, S22), sb(k, S33), sb(k, S12));
            let (s13, s23) = (sb(k, S13), sb(k, S23));
            for (i, o) in out.iter_mut().enumerate() {
                let a11 = gw * l11[i] + hw * h11[i];
                let a22 = gw * l22[i] + hw * h22[i];
                let a33 = gw * l33[i] + hw * h33[i];
                let a12 = gw * l12[i] + hw * h12[i];
                let a = a11 * a11
                    + a22 * a22
                    + a33 * a33
                    + 2.0 * (a12 * a12 + s13[i] * s13[i] + s23[i] * s23[i]);
                *o = (2.0 * a).sqrt();
            }
        }
    });
}

/// Subtract ∇·τ from the right-hand sides (spectral), and add the
/// streamwise pressure-gradient forcing `forcing` [m s⁻²] to the mean of u.
pub fn subtract_divergence(
    g: &Grid,
    tau: &[Complex64],
    ru: &mut [Complex64],
    rv: &mut [Complex64],
    rw: &mut [Complex64],
    forcing: f64,
) {
    let ns = g.splane();
    let ny = g.ny;
    let nz = g.nz;
    let nxh = g.nxh();
    let t = |k: usize, c: usize| &tau[(k * 6 + c) * ns..(k * 6 + c + 1) * ns];
    (
        ru.par_chunks_mut(ns),
        rv.par_chunks_mut(ns),
        rw.par_chunks_mut(ns),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(k, (ruk, rvk, rwk))| {
            let (t11, t22, t12, t13, t23) = (t(k, S11), t(k, S22), t(k, S12), t(k, S13), t(k, S23));
            let top = k + 1 == nz;
            let idz = 1.0 / g.dz_c[k];
            let zero = Complex64::new(0.0, 0.0);
            for ix in 0..nxh {
                let kx = g.kx[ix];
                for jy in 0..ny {
                    let s = ix * ny + jy;
                    let ky = g.ky[jy];
                    let (a13, a23) = if top {
                        (zero, zero)
                    } else {
                        (t(k + 1, S13)[s], t(k + 1, S23)[s])
                    };
                    ruk[s] -= ik(kx, t11[s]) + ik(ky, t12[s]) + (a13 - t13[s]) * idz;
                    rvk[s] -= ik(kx, t12[s]) + ik(ky, t22[s]) + (a23 - t23[s]) * idz;
                }
            }
            ruk[0].re += forcing;
            if k > 0 {
                let t33 = t(k, S33);
                let t33l = t(k - 1, S33);
                let idz = 1.0 / g.dz_w[k];
                for ix in 0..nxh {
                    let kx = g.kx[ix];
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        rwk[s] -= ik(kx, t13[s]) + ik(g.ky[jy], t23[s]) + (t33[s] - t33l[s]) * idz;
                    }
                }
                rwk[0] = zero;
            }
            zero_nyquist(g, ruk);
            zero_nyquist(g, rvk);
            zero_nyquist(g, rwk);
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lasd_coefficient_limits() {
        // scale invariance: β = 1, C²_Δ = C²_2Δ
        assert!((lasd_coefficient(0.03, 1.0, 0.03, 1.0) - 0.03).abs() < 1e-15);
        // β clipped at 1/8: C²_Δ = 8 C²_2Δ
        assert!((lasd_coefficient(0.01, 1.0, 0.0, 1.0) - 0.08).abs() < 1e-15);
        // β = 0.5: C²_Δ = 2 C²_2Δ
        assert!((lasd_coefficient(0.02, 1.0, 0.01, 1.0) - 0.04).abs() < 1e-15);
        assert_eq!(lasd_coefficient(0.0, 0.0, 0.0, 0.0), 0.0);
        assert_eq!(lasd_coefficient(-1.0, 1.0, 0.1, 1.0), 0.0);
    }

    #[test]
    fn mason_thomson_length_tends_to_both_limits() {
        let g = Grid::new(8, 8, 32, 1.0, 1.0, 10.0, 2.0);
        let s = Sgs::new(&g, Closure::Smagorinsky, 0.16, 1, 1e-4, 0.0);
        let d0 = 0.16 * g.filter_width(0);
        let l0 = KARMAN * (g.z_level(0) + 1e-4);
        assert!(s.lambda2[0].sqrt() < d0.min(l0));
        let top = g.nz - 1;
        let dt = 0.16 * g.filter_width(top);
        assert!((s.lambda2[top].sqrt() - dt).abs() / dt < 0.05);
    }
}
