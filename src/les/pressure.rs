//! Pressure projection: per horizontal wavenumber a tridiagonal Poisson
//! problem in z with Neumann conditions from w = 0 at the bed and the top
//! (docs/model.md §5.7; the fractional-step method of Chorin 1968 on the
//! staggered grid of Harlow & Welch 1965, as in Albertson & Parlange 1999).
//!
//! The discrete operator is exactly D G, the divergence of the discrete
//! gradient, so the projected field is divergence-free to round-off:
//! with φ = a Δt p and u ← u* − G φ,
//!   −|k|² φ_k + [(φ_{k+1} − φ_k)/dz_w[k+1] − (φ_k − φ_{k−1})/dz_w[k]] / dz_c[k]
//!     = i kx u*_k + i ky v*_k + (w*_{k+1} − w*_k)/dz_c[k],
//! the end terms dropped at k = 0 and k = nz − 1. The mean mode is singular
//! (pure Neumann) and is integrated directly: its projection sets the mean w
//! to zero and leaves the mean u and v alone. The Nyquist modes are zero.
//!
//! The Thomas factors are precomputed per (level, wavenumber), so a solve is
//! two sweeps without divisions.

use super::grid::Grid;
use super::spectral::ik;
use rayon::prelude::*;
use rustfft::num_complex::Complex64;

/// Precomputed LU factors of the per-wavenumber tridiagonal systems, for a
/// range of x-wavenumber columns (all of them on one rank; a rank's share in
/// the distributed solve, [`super::slab`]).
#[derive(Debug, Clone)]
pub struct Pressure {
    /// First x-wavenumber column and the number of them.
    ix0: usize,
    ncols: usize,
    /// Lower coefficient of row k (0 at k = 0).
    lo: Vec<f64>,
    /// 1 / pivot, per level and spectral index within the columns (0 for
    /// the mean and Nyquist modes).
    inv: Vec<f64>,
    /// Modified upper coefficient c'_k, per level and spectral index.
    cp: Vec<f64>,
}

impl Pressure {
    /// The factors of every mode.
    pub fn new(g: &Grid) -> Pressure {
        Pressure::for_columns(g, 0..g.nxh())
    }

    /// The factors of the x-wavenumber columns `cols` (every y wavenumber).
    pub fn for_columns(g: &Grid, cols: std::ops::Range<usize>) -> Pressure {
        let nz = g.nz;
        let (ix0, ncols) = (cols.start, cols.len());
        let stride = ncols * g.ny;
        let lo: Vec<f64> = (0..nz)
            .map(|k| {
                if k == 0 {
                    0.0
                } else {
                    1.0 / (g.dz_c[k] * g.dz_w[k])
                }
            })
            .collect();
        let up: Vec<f64> = (0..nz)
            .map(|k| {
                if k + 1 == nz {
                    0.0
                } else {
                    1.0 / (g.dz_c[k] * g.dz_w[k + 1])
                }
            })
            .collect();
        let mut inv = vec![0.0; nz * stride];
        let mut cp = vec![0.0; nz * stride];
        for ix in cols {
            for jy in 0..g.ny {
                let s = (ix - ix0) * g.ny + jy;
                if (ix == 0 && jy == 0) || g.is_nyquist(ix, jy) {
                    continue;
                }
                let k2 = g.kx[ix] * g.kx[ix] + g.ky[jy] * g.ky[jy];
                let mut cprev = 0.0;
                for k in 0..nz {
                    let diag = -lo[k] - up[k] - k2;
                    let den = diag - lo[k] * cprev;
                    let iv = 1.0 / den;
                    inv[k * stride + s] = iv;
                    let c = up[k] * iv;
                    cp[k * stride + s] = c;
                    cprev = c;
                }
            }
        }
        Pressure {
            ix0,
            ncols,
            lo,
            inv,
            cp,
        }
    }

    /// Solve D G φ = r for every wavenumber of the columns: `phi` holds r on
    /// entry and φ on return, all `nz` levels of the columns (level k at
    /// offset k·ncols·ny, column ix at (ix − ix0)·ny within it; for all
    /// columns, the spectral field itself). The mean and Nyquist modes give
    /// φ = 0. Parallel over the columns; each column's sweeps are sequential
    /// in z, so the result does not depend on the number of threads, nor on
    /// how the columns are shared between ranks.
    pub fn solve(&self, g: &Grid, phi: &mut [Complex64]) {
        let (nz, ny) = (g.nz, g.ny);
        let stride = self.ncols * ny;
        assert_eq!(phi.len(), nz * stride);
        let base = SharedMut(phi.as_mut_ptr());
        (0..self.ncols).into_par_iter().for_each(|ix| {
            let base = &base;
            // SAFETY: the task for column `ix` touches only the `ny` values
            // at offsets k·stride + ix·ny (k = 0..nz) of `phi`, which no other
            // task touches, and `phi` is borrowed mutably for the whole call.
            // Within the task no two live slices overlap (planes k and k ± 1
            // differ).
            let seg = |k: usize| unsafe {
                std::slice::from_raw_parts_mut(base.0.add(k * stride + ix * ny), ny)
            };
            let col = |k: usize| k * stride + ix * ny..k * stride + (ix + 1) * ny;
            // forward sweep: d_k = (r_k − lo_k d_{k−1}) / pivot_k
            for (d, &iv) in seg(0).iter_mut().zip(&self.inv[col(0)]) {
                *d *= iv;
            }
            for k in 1..nz {
                let lo = self.lo[k];
                let (dk, dp) = (seg(k), seg(k - 1));
                for ((d, &iv), p) in dk.iter_mut().zip(&self.inv[col(k)]).zip(dp.iter()) {
                    *d = (*d - p * lo) * iv;
                }
            }
            // back substitution: φ_k = d_k − c'_k φ_{k+1}
            for k in (0..nz - 1).rev() {
                let (pk, pn) = (seg(k), seg(k + 1));
                for ((p, &c), n) in pk.iter_mut().zip(&self.cp[col(k)]).zip(pn.iter()) {
                    *p -= n * c;
                }
            }
        });
    }

    /// The x-wavenumber columns these factors cover.
    pub fn columns(&self) -> std::ops::Range<usize> {
        self.ix0..self.ix0 + self.ncols
    }

    /// Make (u, v, w) divergence-free in place; `phi` is scratch of the same
    /// size (on return it holds φ = a Δt p). Factors of every column.
    pub fn project(
        &self,
        g: &Grid,
        u: &mut [Complex64],
        v: &mut [Complex64],
        w: &mut [Complex64],
        phi: &mut [Complex64],
    ) {
        assert_eq!(
            self.columns(),
            0..g.nxh(),
            "the serial projection needs every column"
        );
        divergence_levels(g, 0, u, v, w, None, phi);
        self.solve(g, phi);
        correct_levels(g, 0, u, v, w, phi, None);
    }
}

/// [`divergence_level`] of every level of `u`, `v`, `w` (planes of levels
/// `first..`, all of the grid or one rank's slab) into `phi`, in parallel
/// over the levels; `w_top` is w of the face above the last level, from the
/// next rank (`None` when the last level is the grid's, under the top).
pub fn divergence_levels(
    g: &Grid,
    first: usize,
    u: &[Complex64],
    v: &[Complex64],
    w: &[Complex64],
    w_top: Option<&[Complex64]>,
    phi: &mut [Complex64],
) {
    let ns = g.splane();
    let levels = phi.len() / ns;
    let plane = |k: usize| k * ns..(k + 1) * ns;
    phi.par_chunks_mut(ns).enumerate().for_each(|(k, rk)| {
        let w_above = if k + 1 < levels {
            Some(&w[plane(k + 1)])
        } else {
            w_top
        };
        divergence_level(
            g,
            first + k,
            &u[plane(k)],
            &v[plane(k)],
            &w[plane(k)],
            w_above,
            rk,
        );
    });
}

/// [`correct_level`] of every level (planes of levels `first..`), in
/// parallel over the levels; `phi_below` is φ of the level below the first,
/// from the previous rank (`None` when the first level is the bed's).
pub fn correct_levels(
    g: &Grid,
    first: usize,
    u: &mut [Complex64],
    v: &mut [Complex64],
    w: &mut [Complex64],
    phi: &[Complex64],
    phi_below: Option<&[Complex64]>,
) {
    let ns = g.splane();
    (
        u.par_chunks_mut(ns),
        v.par_chunks_mut(ns),
        w.par_chunks_mut(ns),
    )
        .into_par_iter()
        .enumerate()
        .for_each(|(k, (uk, vk, wk))| {
            let p_below = if k > 0 {
                Some(&phi[(k - 1) * ns..k * ns])
            } else {
                phi_below
            };
            correct_level(
                g,
                first + k,
                uk,
                vk,
                wk,
                &phi[k * ns..(k + 1) * ns],
                p_below,
            );
        });
}

/// The right-hand side of level `k`: r = i kx u* + i ky v* + (w*_{k+1} − w*_k)/dz_c[k]
/// (`w_above` is face k + 1, `None` at the top, where w = 0).
pub fn divergence_level(
    g: &Grid,
    k: usize,
    uk: &[Complex64],
    vk: &[Complex64],
    wk: &[Complex64],
    w_above: Option<&[Complex64]>,
    rk: &mut [Complex64],
) {
    let ny = g.ny;
    let inv_dz = 1.0 / g.dz_c[k];
    let zero = Complex64::new(0.0, 0.0);
    for ix in 0..g.nxh() {
        let kx = g.kx[ix];
        for jy in 0..ny {
            let s = ix * ny + jy;
            let wup = w_above.map_or(zero, |a| a[s]);
            rk[s] = ik(kx, uk[s]) + ik(g.ky[jy], vk[s]) + (wup - wk[s]) * inv_dz;
        }
    }
}

/// The correction u ← u* − G φ at level `k` (`p_below` is φ at level k − 1,
/// `None` at the bed, where w = 0).
pub fn correct_level(
    g: &Grid,
    k: usize,
    uk: &mut [Complex64],
    vk: &mut [Complex64],
    wk: &mut [Complex64],
    pk: &[Complex64],
    p_below: Option<&[Complex64]>,
) {
    let ny = g.ny;
    for ix in 0..g.nxh() {
        let kx = g.kx[ix];
        for jy in 0..ny {
            let s = ix * ny + jy;
            uk[s] -= ik(kx, pk[s]);
            vk[s] -= ik(g.ky[jy], pk[s]);
        }
    }
    let zero = Complex64::new(0.0, 0.0);
    let Some(pl) = p_below else {
        wk.fill(zero);
        return;
    };
    let inv_dz = 1.0 / g.dz_w[k];
    for s in 0..wk.len() {
        wk[s] -= (pk[s] - pl[s]) * inv_dz;
    }
    // the mean mode: impermeable walls and continuity give ⟨w⟩ = 0
    wk[0] = zero;
}

/// A raw pointer shared by the column tasks of [`Pressure::solve`].
struct SharedMut(*mut Complex64);
// SAFETY: the tasks that share it write disjoint elements (see `solve`).
unsafe impl Sync for SharedMut {}

/// Relative max-norm divergence of a spectral field: max |D u| over
/// max |∂u_i/∂x_i| terms (so a constant factor in u does not change it).
pub fn relative_divergence(g: &Grid, u: &[Complex64], v: &[Complex64], w: &[Complex64]) -> f64 {
    let nz = g.nz;
    let ns = g.splane();
    let ny = g.ny;
    let mut num: f64 = 0.0;
    let mut den: f64 = 0.0;
    for k in 0..nz {
        let inv_dz = 1.0 / g.dz_c[k];
        for ix in 0..g.nxh() {
            for jy in 0..ny {
                let s = ix * ny + jy;
                let wup = if k + 1 < nz {
                    w[(k + 1) * ns + s]
                } else {
                    Complex64::new(0.0, 0.0)
                };
                let a = ik(g.kx[ix], u[k * ns + s]);
                let b = ik(g.ky[jy], v[k * ns + s]);
                let c = (wup - w[k * ns + s]) * inv_dz;
                num = num.max((a + b + c).norm());
                den = den.max(a.norm()).max(b.norm()).max(c.norm());
            }
        }
    }
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_of_random_field_is_divergence_free() {
        let g = Grid::new(8, 6, 10, 1.0, 0.7, 1.3, 2.5);
        let ns = g.splane();
        let f = |seed: u64, zero_w: bool| {
            super::super::spectral::random_spectral_field(&g, seed, zero_w)
        };
        let mut u = f(12345, false);
        let mut v = f(12346, false);
        let mut w = f(12347, true);
        let mut phi = vec![Complex64::new(0.0, 0.0); g.nz * ns];
        assert!(relative_divergence(&g, &u, &v, &w) > 0.1);
        let p = Pressure::new(&g);
        p.project(&g, &mut u, &mut v, &mut w, &mut phi);
        let d = relative_divergence(&g, &u, &v, &w);
        assert!(d < 1e-12, "divergence {d}");
    }
}
