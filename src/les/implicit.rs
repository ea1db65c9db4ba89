//! The semi-implicit vertical sub-grid diffusion (`les.vertical_diffusion =
//! "semi-implicit"`, docs/model.md §5.6).
//!
//! Near the bed the explicit step limit of the vertical diffusion,
//! ν_T Δt · 4/Δz² ≤ 1, is the binding one: ν_T/Δz² grows as the first cell
//! shrinks, so refining the near-bed grid costs far more than its cells.
//! This module removes that limit with the stabilisation of Douglas & Dupont
//! (1971, "Alternating-direction Galerkin methods on rectangles", in
//! *Numerical Solution of PDE II*, Academic Press), in the form Smereka (2003,
//! J. Sci. Comput. 19, 439) uses for stiff variable-coefficient diffusion:
//! the whole right-hand side stays explicit (Adams–Bashforth 2, ∇·τ with the
//! local ν_T), and the increment is passed through the inverse of
//! I − Δt L_s, where L_s = ∂z(ν_s(z) ∂z ·) is a vertical diffusion whose
//! coefficient ν_s(z), the plane maximum of ν_T + ν, bounds the local one:
//!
//! (I − Δt L_s)(uⁿ⁺¹ − uⁿ) = Δt (a Rⁿ + b Rⁿ⁻¹).
//!
//! - A steady state (R = 0) is unchanged exactly: the operator acts on the
//!   increment only.
//! - For a vertical diffusion mode with rate λ ≤ σ (the rate of L_s on it),
//!   the effective AB2 step is Δt λ/(1 + Δt σ) < 1 whatever Δt, so only the
//!   horizontal diffusion and the CFL number bound the step.
//! - The price is a first-order error Δt² σ ∂R/∂t on the modes the
//!   stabiliser touches, the grid-scale vertical ones near the bed.
//!
//! Because ν_s depends on z only, one tridiagonal matrix serves every
//! Fourier mode: it is factored once per step (Thomas algorithm; the matrix
//! is an M-matrix, so no pivoting) and applied to whole planes at a time.
//! u and v live at the uvp nodes with zero flux through bed and top (the
//! wall stress stays explicit); w lives at the interior faces with w = 0 at
//! bed and top, and its operator carries the factor 2 of τ_33 = −2 ν_T ∂w/∂z.

use super::grid::Grid;
use rustfft::num_complex::Complex64;

/// Thomas factors of one tridiagonal system a_k x_{k−1} + b_k x_k + c_k x_{k+1} = d_k.
#[derive(Debug, Clone)]
struct Factors {
    /// Sub-diagonal a_k.
    lower: Vec<f64>,
    /// Modified super-diagonal c'_k = c_k / (b_k − a_k c'_{k−1}).
    upper: Vec<f64>,
    /// 1 / (b_k − a_k c'_{k−1}).
    inv_pivot: Vec<f64>,
}

impl Factors {
    fn new(n: usize) -> Factors {
        Factors {
            lower: vec![0.0; n],
            upper: vec![0.0; n],
            inv_pivot: vec![0.0; n],
        }
    }

    /// Factor the system with off-diagonals `off_lower[k]` (couples k to
    /// k − 1) and `off_upper[k]` (k to k + 1), both ≤ 0, and the diagonal
    /// 1 − off_lower[k] − off_upper[k] plus `extra_diagonal[k]` ≥ 0.
    fn factor(&mut self, off_lower: &[f64], off_upper: &[f64], extra_diagonal: &[f64]) {
        let n = self.lower.len();
        let mut prev_upper = 0.0;
        for k in 0..n {
            let a = if k > 0 { off_lower[k] } else { 0.0 };
            let c = if k + 1 < n { off_upper[k] } else { 0.0 };
            let b = 1.0 - off_lower[k] - off_upper[k] + extra_diagonal[k];
            let pivot = b - a * prev_upper;
            self.lower[k] = a;
            self.inv_pivot[k] = 1.0 / pivot;
            self.upper[k] = c / pivot;
            prev_upper = self.upper[k];
        }
    }

    /// Solve in place for `x`, `n` planes of `ns` modes each (plane k at
    /// `x[k ns..(k+1) ns]`): every mode is one right-hand side.
    fn solve(&self, x: &mut [Complex64], ns: usize) {
        let n = self.lower.len();
        for k in 0..n {
            let (done, rest) = x.split_at_mut(k * ns);
            let row = &mut rest[..ns];
            let s = self.inv_pivot[k];
            if k > 0 {
                let a = self.lower[k];
                let prev = &done[(k - 1) * ns..];
                for (r, p) in row.iter_mut().zip(prev) {
                    *r = (*r - p * a) * s;
                }
            } else {
                for r in row.iter_mut() {
                    *r *= s;
                }
            }
        }
        for k in (0..n.saturating_sub(1)).rev() {
            let (head, tail) = x.split_at_mut((k + 1) * ns);
            let row = &mut head[k * ns..];
            let c = self.upper[k];
            for (r, nx) in row.iter_mut().zip(&tail[..ns]) {
                *r -= nx * c;
            }
        }
    }
}

/// The stabilising operator I − Δt L_s of one step, factored for the uvp
/// nodes (u, v) and the interior faces (w).
#[derive(Debug, Clone)]
pub(super) struct VerticalStabiliser {
    uvp: Factors,
    faces: Factors,
    // scratch for the coefficients, reused every step
    off_lower: Vec<f64>,
    off_upper: Vec<f64>,
    extra: Vec<f64>,
}

impl VerticalStabiliser {
    pub(super) fn new(nz: usize) -> VerticalStabiliser {
        VerticalStabiliser {
            uvp: Factors::new(nz),
            faces: Factors::new(nz.saturating_sub(1)),
            off_lower: vec![0.0; nz],
            off_upper: vec![0.0; nz],
            extra: vec![0.0; nz],
        }
    }

    /// Factor I − Δt L_s for the step `dt` [s], with `nu_level[k]` [m² s⁻¹]
    /// the plane maximum of ν_T + ν at closure level k (the first uvp node
    /// for k = 0, face k above; [`super::sgs::PlaneStats::nu_max`]).
    pub(super) fn factor(&mut self, g: &Grid, nu_level: impl Fn(usize) -> f64, dt: f64) {
        let nz = g.nz;
        // u, v at uvp node k: fluxes through faces k (k ≥ 1) and k + 1 (≤ nz − 1),
        // none through the bed (the wall stress is explicit) or the top.
        for k in 0..nz {
            self.off_lower[k] = if k > 0 {
                -dt * nu_level(k) / (g.dz_w[k] * g.dz_c[k])
            } else {
                0.0
            };
            self.off_upper[k] = if k + 1 < nz {
                -dt * nu_level(k + 1) / (g.dz_w[k + 1] * g.dz_c[k])
            } else {
                0.0
            };
            self.extra[k] = 0.0;
        }
        self.uvp
            .factor(&self.off_lower, &self.off_upper, &self.extra);
        // w at face k = 1..nz−1: fluxes 2 ν_c ∂w/∂z through the cell centres
        // k − 1 and k, ν_c bounded by the larger ν of the cell's two levels;
        // w = 0 at faces 0 and nz enters the diagonal only.
        let nu_cell = |c: usize| nu_level(c).max(nu_level((c + 1).min(nz - 1)));
        let nf = nz.saturating_sub(1);
        for i in 0..nf {
            let k = i + 1;
            let down = -dt * 2.0 * nu_cell(k - 1) / (g.dz_c[k - 1] * g.dz_w[k]);
            let up = -dt * 2.0 * nu_cell(k) / (g.dz_c[k] * g.dz_w[k]);
            self.off_lower[i] = if i > 0 { down } else { 0.0 };
            self.off_upper[i] = if i + 1 < nf { up } else { 0.0 };
            // the Dirichlet neighbours (w = 0 at the bed and at the top)
            self.extra[i] =
                (if i == 0 { -down } else { 0.0 }) + (if i + 1 == nf { -up } else { 0.0 });
        }
        self.faces.factor(
            &self.off_lower[..nf],
            &self.off_upper[..nf],
            &self.extra[..nf],
        );
    }

    /// Apply (I − Δt L_s)⁻¹ to the increment of u or v (`nz` planes of `ns` modes).
    pub(super) fn solve_uvp(&self, increment: &mut [Complex64], ns: usize) {
        self.uvp.solve(increment, ns);
    }

    /// Apply (I − Δt L_s)⁻¹ to the increment of w (`nz` planes; plane 0, the
    /// bed, is left as it is).
    pub(super) fn solve_w(&self, increment: &mut [Complex64], ns: usize) {
        self.faces.solve(&mut increment[ns..], ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dense matrix I − Δt L_s of the uvp nodes, for checking the factors.
    fn dense_uvp(g: &Grid, nu: &[f64], dt: f64) -> Vec<Vec<f64>> {
        let nz = g.nz;
        let mut m = vec![vec![0.0; nz]; nz];
        for k in 0..nz {
            m[k][k] = 1.0;
            for (face, other) in [(k, k.wrapping_sub(1)), (k + 1, k + 1)] {
                if face == 0 || face >= nz {
                    continue;
                }
                let r = dt * nu[face] / (g.dz_w[face] * g.dz_c[k]);
                m[k][k] += r;
                m[k][other] -= r;
            }
        }
        m
    }

    fn residual(m: &[Vec<f64>], x: &[Complex64], d: &[Complex64], ns: usize) -> f64 {
        let n = m.len();
        let mut worst: f64 = 0.0;
        for s in 0..ns {
            for i in 0..n {
                let mut acc = Complex64::new(0.0, 0.0);
                for (j, mij) in m[i].iter().enumerate() {
                    acc += x[j * ns + s] * *mij;
                }
                worst = worst.max((acc - d[i * ns + s]).norm() / d[i * ns + s].norm().max(1e-300));
            }
        }
        worst
    }

    #[test]
    fn the_plane_solve_inverts_the_stabiliser_for_every_mode() {
        // a stretched grid and a stiff Δt: Δt ν 4/Δz² ≈ 10⁴ at the bed
        let g = Grid::new(4, 4, 12, 1.0, 1.0, 2.0, 2.0);
        let nu: Vec<f64> = (0..g.nz).map(|k| 1e-3 * (1.0 + k as f64)).collect();
        let dt = 1e4 * g.dz_c[0].powi(2) / (4.0 * nu[1]);
        let mut st = VerticalStabiliser::new(g.nz);
        st.factor(&g, |k| nu[k], dt);
        let ns = 3;
        let d: Vec<Complex64> = (0..g.nz * ns)
            .map(|i| Complex64::new((i as f64 * 0.37).sin(), (i as f64 * 0.11).cos()))
            .collect();
        let mut x = d.clone();
        st.solve_uvp(&mut x, ns);
        let r = residual(&dense_uvp(&g, &nu, dt), &x, &d, ns);
        assert!(r < 1e-12, "relative residual {r:e}");
    }

    #[test]
    fn the_w_solve_inverts_its_dirichlet_operator_and_leaves_the_bed_plane() {
        let g = Grid::new(4, 4, 10, 1.0, 1.0, 2.0, 1.5);
        let nz = g.nz;
        let nu: Vec<f64> = (0..nz).map(|k| 2e-3 / (1.0 + k as f64)).collect();
        let dt = 50.0;
        let mut st = VerticalStabiliser::new(nz);
        st.factor(&g, |k| nu[k], dt);
        let nu_cell = |c: usize| nu[c].max(nu[(c + 1).min(nz - 1)]);
        // dense operator over the full faces 0..=nz with w_0 = w_nz = 0
        let nf = nz - 1;
        let mut m = vec![vec![0.0; nf]; nf];
        for i in 0..nf {
            let k = i + 1;
            m[i][i] = 1.0;
            for (cell, neighbour) in [(k - 1, k - 1), (k, k + 1)] {
                let r = dt * 2.0 * nu_cell(cell) / (g.dz_c[cell] * g.dz_w[k]);
                m[i][i] += r;
                if (1..nz).contains(&neighbour) {
                    m[i][neighbour - 1] -= r;
                }
            }
        }
        let ns = 2;
        let d: Vec<Complex64> = (0..nz * ns)
            .map(|i| Complex64::new(1.0 + i as f64, -(i as f64).sqrt()))
            .collect();
        let mut x = d.clone();
        st.solve_w(&mut x, ns);
        assert_eq!(&x[..ns], &d[..ns], "the bed plane is not an unknown");
        let r = residual(&m, &x[ns..], &d[ns..], ns);
        assert!(r < 1e-12, "relative residual {r:e}");
    }

    #[test]
    fn a_vanishing_step_leaves_the_increment_unchanged_and_a_uniform_one_is_kept() {
        let g = Grid::new(4, 4, 8, 1.0, 1.0, 1.0, 1.0);
        let mut st = VerticalStabiliser::new(g.nz);
        // zero flux at bed and top: a z-uniform increment is an eigenvector with
        // eigenvalue 1, however large Δt ν is
        st.factor(&g, |_| 1.0, 1e6);
        let mut x = vec![Complex64::new(2.5, -1.0); g.nz];
        st.solve_uvp(&mut x, 1);
        for v in &x {
            assert!((v - Complex64::new(2.5, -1.0)).norm() < 1e-9, "{v}");
        }
        st.factor(&g, |_| 1.0, 0.0);
        let d: Vec<Complex64> = (0..g.nz).map(|k| Complex64::new(k as f64, 1.0)).collect();
        let mut x = d.clone();
        st.solve_uvp(&mut x, 1);
        assert_eq!(x, d);
    }
}
