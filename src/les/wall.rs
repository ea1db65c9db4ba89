//! The wall model: the log law applied locally at the first uvp level z₁
//! with horizontally test-filtered velocities (Moeng 1984; the filtered form
//! of Bou-Zeid, Meneveau & Parlange 2005, docs/model.md §5.5):
//!
//! û, v̂ filtered at 2Δ, Û = √(û² + v̂²), u*_loc = κ Û / ln(z₁/z₀),
//! τ_xz = −u*_loc² û/Û, τ_yz = −u*_loc² v̂/Û,
//! ∂u/∂z(z₁) = u*_loc/(κ z₁) · û/Û, ∂v/∂z(z₁) = u*_loc/(κ z₁) · v̂/Û.
//!
//! u*_loc is the local surface friction velocity u*,s = √|τ_w| of each bed
//! patch. Below z₁ the wind is the same log law,
//! (û, v̂)(z) = (û, v̂)(z₁) ln(z/z₀)/ln(z₁/z₀).

use super::grid::Grid;
use super::spectral::{Spectral, SpectralFilter};
use super::work::Work;
use crate::flow::KARMAN;
use rustfft::num_complex::Complex64;

/// Wall-model fields on the bed plane (physical, index i + nx j).
#[derive(Debug, Clone)]
pub struct Wall {
    /// Filtered velocities at z₁.
    pub uf: Vec<f64>,
    pub vf: Vec<f64>,
    /// Local friction velocity u*_loc.
    pub ustar: Vec<f64>,
    /// Wall stresses τ_xz, τ_yz (kinematic, m² s⁻²).
    pub tau13: Vec<f64>,
    pub tau23: Vec<f64>,
    /// Log-law gradients at z₁.
    pub dudz: Vec<f64>,
    pub dvdz: Vec<f64>,
    /// ln(z₁/z₀).
    pub log_z1: f64,
    pub z0: f64,
}

impl Wall {
    pub fn new(g: &Grid, z0: f64) -> Wall {
        let n = g.plane();
        Wall {
            uf: vec![0.0; n],
            vf: vec![0.0; n],
            ustar: vec![0.0; n],
            tau13: vec![0.0; n],
            tau23: vec![0.0; n],
            dudz: vec![0.0; n],
            dvdz: vec![0.0; n],
            log_z1: (g.z_c[0] / z0).ln(),
            z0,
        }
    }

    /// Evaluate the wall model from the spectral velocities of the first
    /// uvp plane.
    pub fn update(
        &mut self,
        g: &Grid,
        sp: &Spectral,
        filter: &SpectralFilter,
        u0: &[Complex64],
        v0: &[Complex64],
        wk: &mut Work,
    ) {
        let ns = g.splane();
        let t = &mut wk.spec[..ns];
        filter.apply(u0, t, g.ny);
        wk.fx.inv(&sp.fft, t, &mut self.uf, filter.ncols);
        filter.apply(v0, t, g.ny);
        wk.fx.inv(&sp.fft, t, &mut self.vf, filter.ncols);
        let z1 = g.z_c[0];
        let a = KARMAN / self.log_z1;
        for i in 0..g.plane() {
            let (uh, vh) = (self.uf[i], self.vf[i]);
            let big = (uh * uh + vh * vh).sqrt();
            let us = a * big;
            self.ustar[i] = us;
            if big > 0.0 {
                let (ex, ey) = (uh / big, vh / big);
                self.tau13[i] = -us * us * ex;
                self.tau23[i] = -us * us * ey;
                let grad = us / (KARMAN * z1);
                self.dudz[i] = grad * ex;
                self.dvdz[i] = grad * ey;
            } else {
                self.tau13[i] = 0.0;
                self.tau23[i] = 0.0;
                self.dudz[i] = 0.0;
                self.dvdz[i] = 0.0;
            }
        }
    }

    /// Log-law factor ln(z/z₀)/ln(z₁/z₀) below z₁ (0 at and below z₀).
    #[inline]
    pub fn log_factor(&self, z: f64) -> f64 {
        if z > self.z0 {
            (z / self.z0).ln() / self.log_z1
        } else {
            0.0
        }
    }
}
