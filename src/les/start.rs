//! Ways to start an LES other than the log profile plus noise: a rescaled,
//! shifted turbulent field (a precursor) and a prescribed mean wind (the
//! column-primed start), with the diagnostics that measure how far from
//! equilibrium the turbulence is.

use super::grid::Grid;
use super::LesFlow;
use rustfft::num_complex::Complex64;
use thiserror::Error;

/// Why an imposed start field was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StartError {
    #[error("velocity field {field} holds {found} spectral values, this grid needs {expected}")]
    FieldSize {
        field: &'static str,
        found: usize,
        expected: usize,
    },
    #[error("mean wind {value} at z = {height:.4e} m is not a finite number")]
    MeanWind { value: f64, height: f64 },
    #[error("{what} is not finite: {detail}")]
    NotFinite { what: &'static str, detail: String },
}

impl LesFlow {
    /// The spectral velocity state (u, v at uvp levels, w at faces 0..nz;
    /// plane-major, index `ix * ny + jy` within a plane).
    pub fn spectral_velocity(&self) -> (&[Complex64], &[Complex64], &[Complex64]) {
        (&self.u, &self.v, &self.w)
    }

    /// Replace the velocity by `scale ×` the given spectral fields (same grid),
    /// shifted periodically by `shift = (sx, sy)` cells. Both operations keep a
    /// divergence-free field divergence-free exactly: scaling is linear, and a
    /// shift multiplies every mode by a phase e^{-i(kx sx dx + ky sy dy)},
    /// which commutes with the derivatives. The time-stepping history and the
    /// Lagrangian averages of the dynamic closure are reset (the first step is
    /// Euler, as at any start).
    pub fn set_spectral_velocity(
        &mut self,
        fields: [&[Complex64]; 3],
        scale: f64,
        shift: (usize, usize),
    ) -> Result<(), StartError> {
        let g = &self.grid;
        let n = g.nz * g.splane();
        for (name, f) in ["u", "v", "w"].into_iter().zip(fields.iter()) {
            if f.len() != n {
                return Err(StartError::FieldSize {
                    field: name,
                    found: f.len(),
                    expected: n,
                });
            }
        }
        let (ns, ny, nxh) = (g.splane(), g.ny, g.nxh());
        let (sx, sy) = (
            (shift.0 % g.nx) as f64 * g.dx,
            (shift.1 % g.ny) as f64 * g.dy,
        );
        let mut phase = vec![Complex64::new(0.0, 0.0); ns];
        for ix in 0..nxh {
            for jy in 0..ny {
                let a = -(g.kx[ix] * sx + g.ky[jy] * sy);
                phase[ix * ny + jy] = Complex64::new(a.cos(), a.sin()) * scale;
            }
        }
        for (dst, src) in [&mut self.u, &mut self.v, &mut self.w]
            .into_iter()
            .zip(fields)
        {
            for (d, s) in dst.chunks_mut(ns).zip(src.chunks(ns)) {
                for ((d, s), p) in d.iter_mut().zip(s).zip(&phase) {
                    *d = s * p;
                }
            }
        }
        self.reset_history();
        self.sgs.reset_averages();
        if let Some(e) = self.refresh() {
            return Err(StartError::NotFinite {
                what: "the new velocity field",
                detail: e,
            });
        }
        self.evaluate_stresses();
        Ok(())
    }

    /// Add `change(z_c[k])` to the horizontal mean of u at every uvp level,
    /// keeping the mean of v and every fluctuation. The mean modes do not
    /// enter the divergence, so a divergence-free field stays so. The
    /// Adams–Bashforth history, computed from the old state, is dropped.
    pub fn add_to_mean_wind(&mut self, change: impl Fn(f64) -> f64) -> Result<(), StartError> {
        let g = &self.grid;
        let ns = g.splane();
        for k in 0..g.nz {
            let u = self.u[k * ns].re + change(g.z_c[k]);
            if !u.is_finite() {
                return Err(StartError::MeanWind {
                    value: u,
                    height: g.z_c[k],
                });
            }
            self.u[k * ns] = Complex64::new(u, 0.0);
        }
        self.reset_history();
        if let Some(e) = self.refresh() {
            return Err(StartError::NotFinite {
                what: "the primed velocity field",
                detail: e,
            });
        }
        self.evaluate_stresses();
        Ok(())
    }

    fn reset_history(&mut self) {
        self.have_history = false;
        self.dt_prev = 0.0;
        for f in [&mut self.ru_old, &mut self.rv_old, &mut self.rw_old] {
            f.fill(Complex64::new(0.0, 0.0));
        }
    }

    /// Resolved turbulent kinetic energy, the volume mean of ½(u'² + v'² + w'²)
    /// over the domain (fluctuations about the horizontal means) [m² s⁻²]:
    /// the kinetic energy less that of the mean modes, per unit volume.
    pub fn resolved_tke(&self) -> f64 {
        let g = &self.grid;
        resolved_tke_of_levels(g, (0..g.nz).map(|k| self.tke_terms(k)))
    }

    /// Level k's terms of [`LesFlow::resolved_tke`]: its share of Σ V |u|²
    /// and of the mean modes' dz-weighted |ū|².
    pub(super) fn tke_terms(&self, k: usize) -> [f64; 2] {
        let g = &self.grid;
        let ns = g.splane();
        let (u, v) = (self.u[k * ns].norm_sqr(), self.v[k * ns].norm_sqr());
        let w = if k == 0 && g.starts_at_bed() {
            0.0
        } else {
            self.w[k * ns].norm_sqr()
        };
        let all = [&self.u[..], &self.v[..], &self.w[..]];
        [
            self.inner_level(all, all, k),
            g.dz_c[k] * (u + v) + g.dz_w[k] * w,
        ]
    }

    /// Root-mean-square relative deviation of the total (resolved + SGS) shear
    /// stress from its equilibrium u*²(1 − z/lz) over the faces in the lower
    /// half of the domain: zero for a boundary layer in equilibrium with the
    /// imposed pressure gradient (docs/model.md §1, eq. 1.1), large while it spins up.
    pub fn stress_deviation(&self) -> f64 {
        stress_deviation_of_faces(&self.grid, self.cfg.u_star, &self.stress.total())
    }
}

/// [`LesFlow::resolved_tke`] from every level's [`LesFlow::tke_terms`], in
/// level order (whichever rank computed them).
pub(super) fn resolved_tke_of_levels(g: &Grid, terms: impl Iterator<Item = [f64; 2]>) -> f64 {
    let (mut twice_ke, mut mean) = (0.0, 0.0);
    for [e, m] in terms {
        twice_ke += e;
        mean += m;
    }
    let area = g.lx * g.ly;
    (0.5 * twice_ke - 0.5 * area * mean) / (area * g.lz)
}

/// [`LesFlow::stress_deviation`] from the total shear stress at every face
/// of the whole grid `g` (faces 0..nz, as [`super::StressProfile::total`]).
pub(super) fn stress_deviation_of_faces(g: &Grid, u_star: f64, total: &[f64]) -> f64 {
    let us2 = u_star * u_star;
    let (mut s, mut n) = (0.0f64, 0.0f64);
    for (&z, &t) in g.z_w.iter().zip(total).skip(1).take(g.nz - 1) {
        if z > 0.5 * g.lz {
            break;
        }
        let target = us2 * (1.0 - z / g.lz);
        s += ((t - target) / target).powi(2);
        n += 1.0;
    }
    if n > 0.0 {
        (s / n).sqrt()
    } else {
        0.0
    }
}
