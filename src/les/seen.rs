//! The spread of the resolved velocity that grains sample, height by height
//! (`les.grain_subgrid_turbulence`): what [`crate::flow::Flow::resolved_velocity_sd`]
//! answers, so that the grains' stochastic sub-grid velocity
//! (`grains::turbulence`) supplies only the part of the surface layer's
//! variance that the grid does not resolve.
//!
//! The grains sample u and v linearly between centre levels, and below the
//! first centre as the wall model's filtered wind at z₁ times the log-law
//! factor; w linearly between faces, zero at the bed (`coupling::AirView`).
//! At a height z between levels k and k + 1, a linear interpolation
//! (1 − t) a + t b over a plane has the variance
//! (1 − t)² Var a + t² Var b + 2 t (1 − t) Cov(a, b), so the plane variances
//! of each level and the covariances of neighbouring levels give the
//! variance of the sampled field at every height exactly, for points at the
//! horizontal nodes. Between nodes the bilinear interpolation smooths the
//! field a little, and the variance there is slightly less.

use super::grid::Grid;
use super::wall::Wall;
use rayon::prelude::*;

/// Plane moments of the velocity the grains sample (module doc).
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct SeenMoments {
    /// Plane means of u, v at each centre level and of w at each face
    /// (scratch of [`SeenMoments::compute`]) [m s⁻¹].
    means: Vec<[f64; 3]>,
    /// Plane variance of u and v at each centre level, and of w at each
    /// face (w's face k; face 0, the bed, has none) [m² s⁻²].
    var: Vec<[f64; 3]>,
    /// Plane covariance of level k with level k + 1, the same fields; the
    /// last level's is zero [m² s⁻²].
    cov: Vec<[f64; 3]>,
    /// Plane variance of the wall model's filtered u and v at z₁ [m² s⁻²].
    wall_var: [f64; 2],
}

/// Plane mean of `f` on level `k`.
fn plane_mean(f: &[f64], k: usize, pp: usize) -> f64 {
    f[k * pp..(k + 1) * pp].iter().sum::<f64>() / pp as f64
}

/// Plane mean of the product of the deviations of `a` on level `ka` and `b`
/// on level `kb` from their means `ma`, `mb`.
fn plane_covariance(
    a: &[f64],
    ka: usize,
    ma: f64,
    b: &[f64],
    kb: usize,
    mb: f64,
    pp: usize,
) -> f64 {
    a[ka * pp..(ka + 1) * pp]
        .iter()
        .zip(&b[kb * pp..(kb + 1) * pp])
        .map(|(x, y)| (x - ma) * (y - mb))
        .sum::<f64>()
        / pp as f64
}

impl SeenMoments {
    /// The moments of the physical velocities `up`, `vp`, `wp` (levels ×
    /// planes of grid `g`) and of the wall model's filtered wind. Each level
    /// is summed in plane order on one thread, so the values do not depend
    /// on the thread count. Allocates only at the first call.
    pub fn compute(&mut self, g: &Grid, up: &[f64], vp: &[f64], wp: &[f64], wall: &Wall) {
        let (nz, pp) = (g.nz, g.plane());
        for v in [&mut self.means, &mut self.var, &mut self.cov] {
            v.resize(nz, [0.0; 3]);
        }
        let fields = [up, vp, wp];
        self.means
            .par_iter_mut()
            .enumerate()
            .for_each(|(k, m)| *m = fields.map(|f| plane_mean(f, k, pp)));
        let means = &self.means;
        (self.var.par_iter_mut(), self.cov.par_iter_mut())
            .into_par_iter()
            .enumerate()
            .for_each(|(k, (var, cov))| {
                for c in 0..3 {
                    let f = fields[c];
                    var[c] = plane_covariance(f, k, means[k][c], f, k, means[k][c], pp);
                    cov[c] = if k + 1 < nz {
                        plane_covariance(f, k, means[k][c], f, k + 1, means[k + 1][c], pp)
                    } else {
                        0.0
                    };
                }
            });
        let wall_var = |f: &[f64]| {
            let m = plane_mean(f, 0, pp);
            plane_covariance(f, 0, m, f, 0, m, pp)
        };
        self.wall_var = [wall_var(&wall.uf), wall_var(&wall.vf)];
    }

    /// The standard deviations (u, v, w) of the sampled velocity at height
    /// `z` (module doc); zero before the first [`SeenMoments::compute`].
    pub fn sd_at(&self, g: &Grid, wall: &Wall, z: f64) -> [f64; 3] {
        if self.var.len() != g.nz {
            return [0.0; 3];
        }
        let between = |k0: usize, k1: usize, t: f64, c: usize| -> f64 {
            let var0 = self.var[k0][c];
            if k1 == k0 {
                return var0;
            }
            let var1 = if k1 < g.nz { self.var[k1][c] } else { 0.0 };
            let cov = if k1 < g.nz { self.cov[k0][c] } else { 0.0 };
            (1.0 - t).powi(2) * var0 + t * t * var1 + 2.0 * t * (1.0 - t) * cov
        };
        let (var_u, var_v) = if z < g.z_c[0] {
            let f = wall.log_factor(z);
            (f * f * self.wall_var[0], f * f * self.wall_var[1])
        } else {
            let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_c, z);
            (between(k0, k1, t, 0), between(k0, k1, t, 1))
        };
        let (k0, k1, t) = Grid::locate_clamped_near_bed(&g.z_w, z.clamp(0.0, g.lz));
        // Face k0 = nz is the top, where w is zero (`coupling::AirView`).
        let var_w = if k0 >= g.nz {
            0.0
        } else {
            between(k0, k1, t, 2)
        };
        [var_u, var_v, var_w].map(|v| v.max(0.0).sqrt())
    }
}
