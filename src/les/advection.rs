//! The advection term in rotational form, u × ω, dealiased by the 3/2 rule
//! (Orszag 1971; the form and staggering of Moin & Kim 1982 and
//! Albertson & Parlange 1999, docs/model.md §5.3).
//!
//! With ω_z at uvp nodes and ω_x, ω_y at w nodes:
//! - x at uvp k: v ω_z − ½ (w_{k+1} ω_{y,k+1} + w_k ω_{y,k})
//! - y at uvp k: −u ω_z + ½ (w_{k+1} ω_{x,k+1} + w_k ω_{x,k})
//! - z at w node k: ū_k ω_{y,k} − v̄_k ω_{x,k}
//!
//! where ū_k = (dz_c[k−1] u_{k−1} + dz_c[k] u_k) / (2 dz_w[k]) (choice: on a
//! stretched grid this volume-weighted average, rather than linear
//! interpolation, makes the term conserve kinetic energy exactly in the
//! volume-weighted inner product; on a uniform grid both are ½ (u_{k−1} + u_k)).
//! Every product is formed on the padded 3nx/2 × 3ny/2 grid, so the discrete
//! term satisfies Σ u·(u × ω) = 0 to round-off (tested).

use super::grid::Grid;
use super::spectral::{ik, Spectral};
use super::work::Pool;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;

/// Number of padded physical fields per plane: u, v, w, ω_x, ω_y, ω_z.
pub const FINE_FIELDS: usize = 6;
const FU: usize = 0;
const FV: usize = 1;
const FW: usize = 2;
const FOX: usize = 3;
const FOY: usize = 4;
const FOZ: usize = 5;

/// Pass 1: velocities and vorticity of every plane on the padded grid.
/// `fine` is a bundle of `nz × FINE_FIELDS` padded planes.
pub fn padded_fields(
    g: &Grid,
    sp: &Spectral,
    pool: &Pool,
    u: &[Complex64],
    v: &[Complex64],
    w: &[Complex64],
    fine: &mut [f64],
) {
    let ns = g.splane();
    let pf = sp.pplane();
    let ny = g.ny;
    fine.par_chunks_mut(FINE_FIELDS * pf)
        .enumerate()
        .for_each(|(k, out)| {
            pool.with(|wk| {
                let (t, _) = wk.spec.split_at_mut(ns);
                let uk = &u[k * ns..(k + 1) * ns];
                let vk = &v[k * ns..(k + 1) * ns];
                let wkk = &w[k * ns..(k + 1) * ns];
                let (fu, rest) = out.split_at_mut(pf);
                let (fv, rest) = rest.split_at_mut(pf);
                let (fw, rest) = rest.split_at_mut(pf);
                let (fox, rest) = rest.split_at_mut(pf);
                let (foy, foz) = rest.split_at_mut(pf);
                wk.fx.to_padded(sp, uk, &mut wk.spad, fu);
                wk.fx.to_padded(sp, vk, &mut wk.spad, fv);
                // ω_z = ∂v/∂x − ∂u/∂y at the uvp node
                for ix in 0..g.nxh() {
                    let kx = g.kx[ix];
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        t[s] = ik(kx, vk[s]) - ik(g.ky[jy], uk[s]);
                    }
                }
                wk.fx.to_padded(sp, t, &mut wk.spad, foz);
                if k == 0 {
                    // w = 0 at the bed; ω_x, ω_y there only multiply w
                    fw.fill(0.0);
                    fox.fill(0.0);
                    foy.fill(0.0);
                    return;
                }
                wk.fx.to_padded(sp, wkk, &mut wk.spad, fw);
                let ul = &u[(k - 1) * ns..k * ns];
                let vl = &v[(k - 1) * ns..k * ns];
                let idz = 1.0 / g.dz_w[k];
                // ω_x = ∂w/∂y − ∂v/∂z at the w node
                for ix in 0..g.nxh() {
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        t[s] = ik(g.ky[jy], wkk[s]) - (vk[s] - vl[s]) * idz;
                    }
                }
                wk.fx.to_padded(sp, t, &mut wk.spad, fox);
                // ω_y = ∂u/∂z − ∂w/∂x at the w node
                for ix in 0..g.nxh() {
                    let kx = g.kx[ix];
                    for jy in 0..ny {
                        let s = ix * ny + jy;
                        t[s] = (uk[s] - ul[s]) * idz - ik(kx, wkk[s]);
                    }
                }
                wk.fx.to_padded(sp, t, &mut wk.spad, foy);
            })
        });
}

/// Pass 2: the products on the padded grid, transformed back and truncated
/// into `ru`, `rv` (uvp nodes) and `rw` (w nodes; plane 0 set to zero).
#[allow(clippy::too_many_arguments)]
pub fn products(
    g: &Grid,
    sp: &Spectral,
    pool: &Pool,
    fine: &[f64],
    ru: &mut [Complex64],
    rv: &mut [Complex64],
    rw: &mut [Complex64],
) {
    let ns = g.splane();
    let pf = sp.pplane();
    let nz = g.nz;
    let field =
        |k: usize, f: usize| &fine[(k * FINE_FIELDS + f) * pf..(k * FINE_FIELDS + f + 1) * pf];
    (
        ru.par_chunks_mut(ns),
        rv.par_chunks_mut(ns),
        rw.par_chunks_mut(ns),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(k, (ruk, rvk, rwk))| {
            pool.with(|wk| {
                let p = &mut wk.fine;
                let (u, v, oz) = (field(k, FU), field(k, FV), field(k, FOZ));
                let (w0, ox0, oy0) = (field(k, FW), field(k, FOX), field(k, FOY));
                let top = k + 1 == nz;
                // x: v ω_z − ½ (w ω_y)_k − ½ (w ω_y)_{k+1}
                if top {
                    for i in 0..pf {
                        p[i] = v[i] * oz[i] - 0.5 * w0[i] * oy0[i];
                    }
                } else {
                    let (w1, oy1) = (field(k + 1, FW), field(k + 1, FOY));
                    for i in 0..pf {
                        p[i] = v[i] * oz[i] - 0.5 * (w0[i] * oy0[i] + w1[i] * oy1[i]);
                    }
                }
                wk.fx.from_padded(sp, p, &mut wk.spad, ruk);
                // y: −u ω_z + ½ (w ω_x)_k + ½ (w ω_x)_{k+1}
                if top {
                    for i in 0..pf {
                        p[i] = -u[i] * oz[i] + 0.5 * w0[i] * ox0[i];
                    }
                } else {
                    let (w1, ox1) = (field(k + 1, FW), field(k + 1, FOX));
                    for i in 0..pf {
                        p[i] = -u[i] * oz[i] + 0.5 * (w0[i] * ox0[i] + w1[i] * ox1[i]);
                    }
                }
                wk.fx.from_padded(sp, p, &mut wk.spad, rvk);
                // z at w node k: ū ω_y − v̄ ω_x
                if k == 0 {
                    rwk.fill(Complex64::new(0.0, 0.0));
                    return;
                }
                let a = g.face_weight_lower_conservative(k);
                let b = 1.0 - a;
                let (ul, vl) = (field(k - 1, FU), field(k - 1, FV));
                for i in 0..pf {
                    let ub = a * ul[i] + b * u[i];
                    let vb = a * vl[i] + b * v[i];
                    p[i] = ub * oy0[i] - vb * ox0[i];
                }
                wk.fx.from_padded(sp, p, &mut wk.spad, rwk);
            })
        });
}
